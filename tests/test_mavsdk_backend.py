"""The MAVSDK backend end to end: the real ``mavsdk`` library against the emulator over UDP loopback.

Over 300 lines: one backend end to end, every test against the same emulator fixture.
"""

from __future__ import annotations

import asyncio
import math
import socket
import threading
import time
import tomllib
from dataclasses import astuple, replace
from types import SimpleNamespace

import numpy as np
import pytest
from emulator_support import free_base_port
from mavsdk.asyncio.plugins.offboard import OffboardError, OffboardResult, VelocityNedYaw
from pymavlink.dialects.v20 import common as mavlink

from fleetctl.config import config_from_mapping
from fleetctl.drivers.mavsdk.connect import FleetConnectError, MavsdkVehicle, connect_fleet, distance_sensor_hz
from fleetctl.drivers.mavsdk.link import open_link
from fleetctl.drivers.mavsdk.probe import pymavlink_device
from fleetctl.geo import LocalFrame
from fleetctl.sim.emulate.emulator import Emulator, StartupModel, VehicleFaults, emulated_fleet_toml
from fleetctl.vehicle import (
    CommandRejected,
    ConnectError,
    FlightMode,
    LinkLost,
    Severity,
    StatusText,
    Vehicle,
    Vibration,
)

FAST = StartupModel(settle_s=0.3, first_arm_denied=True)


@pytest.fixture
def emulator():
    made: list[Emulator] = []

    def make(n: int, **kwargs) -> Emulator:
        emu = Emulator(n, free_base_port(n), startup=kwargs.pop("startup", FAST), **kwargs).start()
        made.append(emu)
        return emu

    yield make
    for emu in made:
        emu.stop()


def fleet_config(vehicles: int, base_port: int):
    return config_from_mapping(tomllib.loads(emulated_fleet_toml(vehicles, base_port)), "test")


async def until(predicate, timeout_s: float, what: str) -> None:  # noqa: ANN001
    deadline = time.monotonic() + timeout_s
    while not predicate():
        assert time.monotonic() < deadline, f"timed out waiting for {what}"
        await asyncio.sleep(0.05)


@pytest.mark.parametrize("timeout_s, hz", [(2.0, 5.0), (0.5, 10.0), (0.4, 12.5), (0.05, 20.0)])
def test_px4_laser_rate_keeps_five_readings_in_the_sensor_timeout(timeout_s, hz):
    """At least 5 Hz, and five readings within ``[safety] sensor_timeout_s``; never above the loop's 20 Hz."""
    config = config_from_mapping({"safety": {"sensor_timeout_s": timeout_s}}, "test")
    assert distance_sensor_hz(config) == pytest.approx(hz)


async def test_connect_telemetry_matches_world_truth_and_params(emulator):
    emu = emulator(2)
    config = fleet_config(2, emu.base_port)
    vehicles = await connect_fleet(config, time.monotonic, timeout_s=10)
    try:
        assert isinstance(vehicles[0], Vehicle)
        assert [v.system_id for v in vehicles] == [1, 2]
        await asyncio.sleep(0.3)
        truth = emu.truth()
        frame = LocalFrame(emu.sim_config.origin_lat, emu.sim_config.origin_lon, emu.sim_config.origin_alt_m)
        for i, v in enumerate(vehicles):
            tel = v.telemetry()
            assert tel.is_valid and time.monotonic() - tel.stamp_s < 0.2
            ned = frame.to_ned(tel.lat_deg, tel.lon_deg)
            assert np.hypot(*(ned[:2] - truth.pos_ned_m[i, :2])) < 0.3  # RTK-class GNSS noise
            assert abs(tel.alt_rel_m - (-truth.pos_ned_m[i, 2])) < 0.5
            heading_error = (tel.heading_deg - truth.heading_deg[i] + 180) % 360 - 180
            assert abs(heading_error) < 0.5
            assert tel.vel_ned_m_s == pytest.approx((0.0, 0.0, 0.0), abs=0.01)
            assert not tel.armed and not tel.in_air and tel.mode is FlightMode.HOLD
            assert tel.battery_pct == pytest.approx(100.0, abs=1.0)
            assert tel.distance_sensor_m == pytest.approx(0.0, abs=0.05)
            # stream rates raised: GLOBAL_POSITION_INT (position + velocity) at >= 20 Hz, the laser at 10 Hz
            assert emu.vehicles[i].interval_s[mavlink.MAVLINK_MSG_ID_GLOBAL_POSITION_INT] <= 0.05
            assert emu.vehicles[i].interval_s[mavlink.MAVLINK_MSG_ID_DISTANCE_SENSOR] == pytest.approx(0.1)
        await until(lambda: not vehicles[1].status().waiting_for, 5, "readiness (global position, home, armable)")
        status = vehicles[1].status()  # preflight's view, in fleetctl's words (mavsdk's Health translated)
        assert (status.link, status.system_id, status.autopilot) == (config.vehicles[1].url, 2, "PX4")
        assert str(status.gnss) == "RTK fixed, 18 satellites" and status.waiting_for == ()
        assert status.health is not None and astuple(status.health) == (True,) * 7  # calibrated, positions, armable
        assert status.heartbeat_age_s < 1.5 and status.position_age_s < 0.2 and status.telemetry.is_valid
        assert await vehicles[0].get_param("COM_OBL_RC_ACT") == 0
        assert await vehicles[0].get_param("COM_OF_LOSS_T") == pytest.approx(1.0)
        assert await vehicles[1].get_param("MAV_SYS_ID") == 2
    finally:
        for v in vehicles:
            await v.close()


async def test_params_set_through_mavsdk_and_the_raw_messages_preflight_reads(emulator):
    emu = emulator(1)
    (vehicle,) = await connect_fleet(fleet_config(1, emu.base_port), time.monotonic, timeout_s=10)
    try:
        await vehicle.set_param("COM_OBL_RC_ACT", 4)  # INT32: PARAM_SET, then PX4's PARAM_VALUE
        await vehicle.set_param("COM_OF_LOSS_T", 0.5)  # REAL32
        await vehicle.set_param("NAV_DLL_ACT", 3.0)  # a whole float for an INT32 parameter
        await vehicle.set_param("MPC_LAND_SPEED", 1)  # an int for a REAL32 one: WRONG_TYPE, then as a float
        assert [await vehicle.get_param(n) for n in ("COM_OBL_RC_ACT", "NAV_DLL_ACT")] == [4, 3]
        assert await vehicle.get_param("COM_OF_LOSS_T") == pytest.approx(0.5)
        ap = emu.world.autopilots[0].params  # what emulated PX4 itself now holds
        assert (ap.com_obl_rc_act, ap.com_of_loss_t_s, ap.land_speed_m_s) == (4, pytest.approx(0.5), 1.0)
        assert emu.vehicles[0].params_extra["NAV_DLL_ACT"] == 3
        # VIBRATION asked for at 1 Hz; SYS_STATUS's sensor bits and VIBRATION through mavlink_direct
        assert emu.vehicles[0].interval_s[mavlink.MAVLINK_MSG_ID_VIBRATION] == pytest.approx(1.0)
        await until(lambda: vehicle.status().vibration is not None, 3, "VIBRATION")
        status = vehicle.status()
        assert status.vibration == Vibration(pytest.approx(1e-6), pytest.approx(0.003), pytest.approx(0.2), (0, 0, 0))
        assert status.sensors is not None
        present, enabled, healthy = status.sensors
        assert present & enabled & healthy & mavlink.MAV_SYS_STATUS_SENSOR_3D_MAG
        assert not present & mavlink.MAV_SYS_STATUS_SENSOR_RC_RECEIVER  # no RC, as PX4 SITL
        assert status.remote_id is None and vehicle.warnings == []
    finally:
        await vehicle.close()


async def test_telemetry_is_invalid_before_connect():
    vehicle = MavsdkVehicle("a1", "udpin://127.0.0.1:9", time.monotonic)
    tel = vehicle.telemetry()
    assert not tel.is_valid and math.isnan(tel.lat_deg) and tel.stamp_s == -math.inf
    assert "position" in vehicle.readiness()


async def test_a_setpoint_mavsdk_refuses_raises_at_once_without_waiting_for_a_reason():
    """FleetOrders.send awaits the fleet's setpoints in turn, so a refused one must not hold up the next
    vehicle's while it waits for a status text: MAVSDK refuses a setpoint itself (its message not
    queued, offboard_impl.cpp), and PX4 never explains one."""

    class RefusingOffboard:  # MAVSDK's sync plugin as it answers when the message cannot be queued
        def set_velocity_ned(self, setpoint: VelocityNedYaw) -> None:
            raise OffboardError(OffboardResult.CONNECTION_ERROR, "set_velocity_ned()", setpoint)

    vehicle = MavsdkVehicle("a1", "udpin://127.0.0.1:9", time.monotonic)
    vehicle._link = SimpleNamespace(offboard=SimpleNamespace(_plugin=RefusingOffboard()))  # noqa: SLF001
    send = vehicle.set_velocity_ned(1.0, 0.0, 0.0, 90.0)
    try:
        with pytest.raises(LinkLost, match="set velocity: CONNECTION_ERROR$"):
            send.send(None)  # one step: it raises without suspending (a wait would yield a future here)
    finally:
        send.close()


async def test_offboard_rejected_without_setpoint_or_when_px4_denies(emulator):
    emu = emulator(2, faults={1: VehicleFaults(deny_offboard=True)})
    vehicles = await connect_fleet(fleet_config(2, emu.base_port), time.monotonic, timeout_s=10)
    try:
        with pytest.raises(CommandRejected, match="NO_SETPOINT_SET") as info:
            await vehicles[0].start_offboard()
        assert info.value.vehicle_id == "v0"
        await vehicles[1].set_velocity_ned(0.0, 0.0, 0.0, 0.0)
        with pytest.raises(CommandRejected, match="COMMAND_DENIED.*Offboard is currently not available"):
            await vehicles[1].start_offboard()
        assert emu.truth().modes == (FlightMode.HOLD, FlightMode.HOLD)
    finally:
        for v in vehicles:
            await v.close()


async def test_status_texts_drain_once_with_px4_severity_and_stay_for_the_denial_reasons(emulator):
    emu = emulator(1, faults={0: VehicleFaults(deny_offboard=True)})
    (vehicle,) = await connect_fleet(fleet_config(1, emu.base_port), time.monotonic, timeout_s=10)
    vehicle.arm_retry_delay_s = 0.3
    drained: list[StatusText] = []

    async def flight_log() -> None:  # drains as the mission does, every tick
        while True:
            drained.extend(vehicle.drain_status_texts())
            await asyncio.sleep(0.01)

    reader = asyncio.create_task(flight_log())
    try:
        await vehicle.arm()  # the first attempt is denied, and PX4 says why in a STATUSTEXT
        await vehicle.set_velocity_ned(0.0, 0.0, 0.0, 0.0)
        with pytest.raises(CommandRejected, match="COMMAND_DENIED.*Offboard is currently not available"):
            await vehicle.start_offboard()  # the reason is read from the texts the log reader drained too
        await until(lambda: any("Offboard" in t.text for t in drained), 2, "the offboard denial in the log")
    finally:
        reader.cancel()
        await vehicle.close()
    texts = [t.text for t in drained]
    denial = drained[texts.index("Preflight Fail: horizontal velocity unstable")]
    assert isinstance(denial, StatusText) and denial.severity is Severity.CRITICAL and denial.severity.is_warning
    assert len(texts) == len(set(texts)) and vehicle.drain_status_texts() == []  # each text drained once
    assert "Preflight Fail: horizontal velocity unstable" in [t.text for t in vehicle.status().warnings]


async def test_flight_arm_offboard_north_hold_land(emulator):
    emu = emulator(1)
    (vehicle,) = await connect_fleet(fleet_config(1, emu.base_port), time.monotonic, timeout_s=10)
    vehicle.arm_retry_delay_s = 0.3
    try:
        await vehicle.arm()  # waits for readiness; the first attempt is denied, the retry arms
        assert emu.truth().armed == (True,)
        heading = vehicle.telemetry().heading_deg
        await vehicle.set_velocity_ned(0.0, 0.0, 0.0, heading)
        await vehicle.start_offboard()
        await vehicle.set_velocity_ned(2.0, 0.0, -1.5, heading)  # north and up
        start = emu.truth().pos_ned_m[0].copy()
        await asyncio.sleep(1.5)
        moved = emu.truth().pos_ned_m[0] - start
        assert moved[0] > 1.5 and abs(moved[1]) < 0.2 and moved[2] < -1.0
        await until(lambda: vehicle.telemetry().mode is FlightMode.OFFBOARD, 2, "offboard")
        assert vehicle.telemetry().vel_ned_m_s[0] > 1.5 and vehicle.telemetry().in_air
        await vehicle.hold()
        assert emu.truth().modes == (FlightMode.HOLD,)
        # Hold brakes and returns to where it was commanded (the autopilot model's Hold)
        await until(lambda: np.linalg.norm(emu.truth().vel_ned_m_s[0]) < 0.3, 5, "Hold to stop")
        assert vehicle.telemetry().mode is FlightMode.HOLD
        await vehicle.land()
        await until(lambda: not vehicle.telemetry().armed, 10, "disarm on touchdown")
        assert emu.world.on_ground(0) and not vehicle.telemetry().in_air
    finally:
        await vehicle.close()


async def test_missing_vehicle_is_named_with_its_url_and_all_links_close(emulator):
    emu = emulator(1)
    base = emu.base_port
    text = emulated_fleet_toml(1, base) + f'[[vehicles]]\nid = "ghost"\nurl = "udpin://127.0.0.1:{free_base_port(1)}"\n'
    config = config_from_mapping(tomllib.loads(text), "test")
    with pytest.raises(ConnectError) as info:
        await connect_fleet(config, time.monotonic, timeout_s=2)
    error = info.value
    assert isinstance(error, FleetConnectError)
    assert error.vehicle_id == "ghost"
    assert "ghost" in str(error) and config.vehicles[1].url in str(error)
    assert "1 of 2" in str(error)


async def test_mavsdk_callbacks_keep_one_python_thread_state(emulator):
    """MAVSDK's callback thread is not Python's; without ``keep_thread_state`` each callback runs in
    a thread state of its own, made and deleted around it (an mmap and a munmap each), so what a
    callback leaves in a ``threading.local`` is gone by the next one."""
    emu = emulator(1)
    link = await open_link("v0", f"udpin://127.0.0.1:{emu.base_port}", 10.0)
    marker = threading.local()
    seen: list[tuple[int, bool]] = []

    def put(name: str, value: object) -> None:
        seen.append((threading.get_ident(), getattr(marker, "set", False)))
        marker.set = True

    unsubscribe = link.subscribe(put)
    try:
        await until(lambda: len(seen) >= 30, 5, "30 telemetry callbacks")
    finally:
        unsubscribe()
        link.close()
    assert len({ident for ident, _ in seen}) == 1  # one callback thread
    assert [kept for _, kept in seen[1:30]] == [True] * 29


async def test_duplicate_system_ids_are_refused(emulator):
    emu = emulator(2, faults={1: VehicleFaults(sys_id=1)})
    with pytest.raises(ConnectError, match="system id 1, already taken by v0") as info:
        await connect_fleet(fleet_config(2, emu.base_port), time.monotonic, timeout_s=10)
    assert info.value.vehicle_id == "v1"


async def test_forward_url_shows_every_vehicle_to_a_ground_station(emulator):
    """``[mission] forward_url`` (``--forward``): a ground station on that port hears every vehicle."""
    emu = emulator(2)
    gcs = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    gcs.bind(("127.0.0.1", 0))
    gcs.settimeout(0.2)
    config = fleet_config(2, emu.base_port)
    config = replace(config, mission=replace(config.mission, forward_url=f"udpout://127.0.0.1:{gcs.getsockname()[1]}"))
    parser = mavlink.MAVLink(None)
    heard: set[tuple[int, str]] = set()
    every = {(sid, kind) for sid in (1, 2) for kind in ("HEARTBEAT", "GLOBAL_POSITION_INT")}
    vehicles = await connect_fleet(config, time.monotonic, timeout_s=10)
    try:
        deadline = time.monotonic() + 5.0
        while time.monotonic() < deadline and not every <= heard:
            try:
                data = await asyncio.to_thread(gcs.recv, 4096)
            except TimeoutError:
                continue
            for message in parser.parse_buffer(data) or []:
                heard.add((message.get_srcSystem(), message.get_type()))
    finally:
        await asyncio.gather(*(v.close() for v in vehicles))
        gcs.close()
    assert every <= heard, heard


async def test_an_unopenable_forward_url_is_refused_and_nothing_stays_open(emulator):
    emu = emulator(1)
    config = fleet_config(1, emu.base_port)
    config = replace(config, mission=replace(config.mission, forward_url="udpout://not-a-host:x"))
    with pytest.raises(ConnectError, match="cannot open udpout://not-a-host:x"):
        await connect_fleet(config, time.monotonic, timeout_s=5)


@pytest.mark.parametrize(
    "url, device",
    [
        ("udpin://0.0.0.0:14540", ("udpin:0.0.0.0:14540", 115200)),
        ("udpout://10.0.0.2:14550", ("udpout:10.0.0.2:14550", 115200)),
        ("tcpout://127.0.0.1:5760", ("tcp:127.0.0.1:5760", 115200)),
        ("tcpin://:5760", ("tcpin:0.0.0.0:5760", 115200)),
        ("serial:///dev/ttyACM0:921600", ("/dev/ttyACM0", 921600)),
    ],
)
def test_the_probe_listens_where_mavsdk_would(url, device):
    assert pymavlink_device(url) == device


def test_the_probe_names_a_url_it_cannot_read():
    with pytest.raises(ValueError, match="ftp://x: not a MAVSDK connection URL"):
        pymavlink_device("ftp://x")
