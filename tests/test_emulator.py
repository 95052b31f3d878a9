"""The MAVLink emulator, checked byte-level with raw pymavlink (no MAVSDK): PX4's conventions."""

from __future__ import annotations

import struct
import time
import tomllib
from pathlib import Path

import pytest
from emulator_support import RawGcs, emulated_fleet, free_base_port
from pymavlink import mavutil
from pymavlink.dialects.v20 import common as mavlink

from fleetctl.config import config_from_mapping
from fleetctl.sim.autopilot import AutopilotParams
from fleetctl.sim.emulate import ports
from fleetctl.sim.emulate.emulator import Emulator, StartupModel, VehicleFaults, emulated_fleet_toml
from fleetctl.vehicle import FlightMode

FAST = StartupModel(settle_s=0.2, first_arm_denied=False)
REJECTED = mavlink.MAV_RESULT_TEMPORARILY_REJECTED
ACCEPTED = mavlink.MAV_RESULT_ACCEPTED


@pytest.fixture
def emulated():
    """An emulator of 2 vehicles and a raw ground station on each vehicle's port."""
    made: list[tuple[Emulator, list[RawGcs]]] = []

    def make(n: int = 2, **kwargs) -> tuple[Emulator, list[RawGcs]]:
        base = free_base_port(n)
        gcs = [RawGcs(base + i) for i in range(n)]
        emu = Emulator(n, base, startup=kwargs.pop("startup", FAST), **kwargs).start()
        made.append((emu, gcs))
        return emu, gcs

    yield make
    for emu, gcs in made:
        emu.stop()
        for g in gcs:
            g.close()


def test_vehicle_i_sends_px4_heartbeats_to_base_port_plus_i(emulated):
    emu, gcs = emulated(2)
    for i, g in enumerate(gcs):
        hb = g.recv("HEARTBEAT")
        assert hb is not None, f"no heartbeat on port {emu.base_port + i}"
        assert hb.get_srcSystem() == i + 1 and hb.get_srcComponent() == 1
        assert hb.autopilot == mavlink.MAV_AUTOPILOT_PX4 and hb.type == mavlink.MAV_TYPE_QUADROTOR
        # Hold = AUTO (4) / LOITER (3), packed as main << 16 | sub << 24 (px4_custom_mode.h)
        assert hb.custom_mode == (4 << 16) | (3 << 24)
        assert mavutil.interpret_px4_mode(hb.base_mode, hb.custom_mode) == "LOITER"
        assert g.peer is not None and g.peer[0] == "127.0.0.1"  # loopback only


def test_offboard_needs_a_setpoint_stream_and_setpoints_act_only_in_offboard(emulated):
    emu, (g,) = emulated(1)
    g.recv("HEARTBEAT")
    time.sleep(0.3)  # past settle_s
    assert g.command(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1).result == ACCEPTED
    offboard = (mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, 6, 0)
    ack = g.command(mavlink.MAV_CMD_DO_SET_MODE, *offboard)
    assert ack.result == REJECTED  # no setpoint in the last 0.5 s
    text = g.recv("STATUSTEXT", where=lambda m: "offboard" in m.text.lower())
    assert text is not None and text.severity == mavlink.MAV_SEVERITY_CRITICAL
    for _ in range(5):  # a setpoint stream, but not in offboard: no motion
        g.velocity(1.0, 0.0, -1.0)
        time.sleep(0.05)
    assert abs(emu.truth().vel_ned_m_s[0]).max() < 1e-6
    assert g.command(mavlink.MAV_CMD_DO_SET_MODE, *offboard).result == ACCEPTED
    for _ in range(20):
        g.velocity(1.0, 0.0, -1.0)
        time.sleep(0.05)
    truth = emu.truth()
    assert truth.modes[0] is FlightMode.OFFBOARD
    assert truth.vel_ned_m_s[0, 0] > 0.8 and truth.vel_ned_m_s[0, 2] < -0.8  # north and up
    hb = g.recv("HEARTBEAT", where=lambda m: m.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED)
    assert mavutil.interpret_px4_mode(hb.base_mode, hb.custom_mode) == "OFFBOARD"


def test_offboard_loss_does_com_obl_rc_act(emulated):
    emu, (g,) = emulated(1, autopilot=AutopilotParams(com_of_loss_t_s=0.3, com_obl_rc_act=4))
    g.recv("HEARTBEAT")
    time.sleep(0.3)
    g.command(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1)
    g.velocity(0.0, 0.0, -1.0)
    assert g.command(mavlink.MAV_CMD_DO_SET_MODE, 1, 6, 0).result == ACCEPTED
    text = g.recv("STATUSTEXT", where=lambda m: "Offboard lost" in m.text, timeout_s=2.0)
    assert text is not None and text.severity == mavlink.MAV_SEVERITY_WARNING  # a failsafe of its own
    assert emu.truth().modes[0] is FlightMode.LAND  # COM_OBL_RC_ACT 4 = Land


def test_params_are_px4s_with_integers_bytewise(emulated):
    _, (g,) = emulated(1)
    g.recv("HEARTBEAT")
    values = {}
    for name in ("COM_OF_LOSS_T", "COM_OBL_RC_ACT", "NAV_DLL_ACT", "COM_RC_IN_MODE", "MAV_SYS_ID"):
        g.send(mavlink.MAVLink_param_request_read_message(1, 1, name.encode(), -1))
        pv = g.recv("PARAM_VALUE", where=lambda m, n=name: m.param_id == n)
        assert pv is not None, name
        if pv.param_type == mavlink.MAV_PARAM_TYPE_INT32:
            values[name] = struct.unpack("<i", struct.pack("<f", pv.param_value))[0]
        else:
            values[name] = pv.param_value
    assert values == {
        "COM_OF_LOSS_T": pytest.approx(1.0), "COM_OBL_RC_ACT": 0, "NAV_DLL_ACT": 0,
        "COM_RC_IN_MODE": 3, "MAV_SYS_ID": 1,
    }
    # PARAM_SET changes the autopilot model's behaviour, echoed as PARAM_VALUE
    wire = struct.unpack("<f", struct.pack("<i", 5))[0]
    g.send(mavlink.MAVLink_param_set_message(1, 1, b"COM_OBL_RC_ACT", wire, mavlink.MAV_PARAM_TYPE_INT32))
    pv = g.recv("PARAM_VALUE", where=lambda m: m.param_id == "COM_OBL_RC_ACT")
    assert struct.unpack("<i", struct.pack("<f", pv.param_value))[0] == 5


def test_set_message_interval_is_honoured(emulated):
    _, (g,) = emulated(1)
    g.recv("GLOBAL_POSITION_INT")
    ack = g.command(mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, mavlink.MAVLINK_MSG_ID_GLOBAL_POSITION_INT, 20_000)
    assert ack.result == ACCEPTED
    assert 40 <= g.count("GLOBAL_POSITION_INT", 1.0) <= 60  # 50 Hz
    g.command(mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, mavlink.MAVLINK_MSG_ID_GLOBAL_POSITION_INT, -1)
    time.sleep(0.05)
    assert g.count("GLOBAL_POSITION_INT", 0.5) == 0  # -1: stream off
    ack = g.command(mavlink.MAV_CMD_GET_MESSAGE_INTERVAL, mavlink.MAVLINK_MSG_ID_HEARTBEAT)
    assert ack.result == ACCEPTED


def test_not_armable_until_settled_then_first_arm_denied(emulated):
    emu, (g,) = emulated(1, startup=StartupModel(settle_s=1.0, first_arm_denied=True))
    status = g.recv("SYS_STATUS")
    assert not status.onboard_control_sensors_health & mavlink.MAV_SYS_STATUS_PREARM_CHECK
    assert g.command(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1).result == REJECTED
    time.sleep(1.0)
    status = g.recv("SYS_STATUS")
    assert status.onboard_control_sensors_health & mavlink.MAV_SYS_STATUS_PREARM_CHECK
    assert g.command(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1).result == REJECTED
    text = g.recv("STATUSTEXT", where=lambda m: "unstable" in m.text)
    assert text is not None and text.severity == mavlink.MAV_SEVERITY_CRITICAL
    assert g.command(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1).result == ACCEPTED
    assert emu.truth().armed == (True,)


def test_an_emulated_fleet_boots_every_vehicle_as_told():
    boot = StartupModel(settle_s=20.0, first_arm_denied=True)
    with emulated_fleet(3, startup=boot, mission={"end_action": "hold"}) as (emu, config):
        assert [v.px4.startup for v in emu.vehicles] == [boot] * 3
        assert [v.url for v in config.vehicles] == emu.urls() and config.mission.end_action == "hold"
        g = RawGcs(emu.base_port + 2)
        try:
            assert g.recv("HEARTBEAT") is not None
            assert g.command(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1).result == REJECTED  # not settled
            text = g.recv("STATUSTEXT", where=lambda m: "estimator not ready" in m.text)
            assert text is not None and text.severity == mavlink.MAV_SEVERITY_CRITICAL
        finally:
            g.close()
    assert not emu.running


def test_faults_silent_vehicle_and_rc_takeover(emulated):
    faults = {0: VehicleFaults(silent_at_s=0.5), 1: VehicleFaults(rc_takeover_at_s=0.5)}
    emu, (g0, g1) = emulated(2, faults=faults)
    assert g0.recv("HEARTBEAT") is not None
    time.sleep(0.6)
    g0.count("HEARTBEAT", 0.1)  # drain what was in flight
    assert g0.count("HEARTBEAT", 1.2) == 0
    hb = g1.recv("HEARTBEAT", where=lambda m: (m.custom_mode >> 16) & 0xFF == 3)  # POSCTL
    assert hb is not None
    assert emu.truth().modes[1] is FlightMode.MANUAL


def test_fleet_file_of_the_emulator(emulated):
    text = emulated_fleet_toml(4, 14540)
    config = config_from_mapping(tomllib.loads(text), "emulated")
    assert [v.url for v in config.vehicles] == [f"udpin://127.0.0.1:{14540 + i}" for i in range(4)]
    shipped = Path(__file__).parent.parent / "configs" / "emulated.toml"
    assert shipped.read_text(encoding="utf-8") == text
    with pytest.raises(ValueError, match="base_port"):
        Emulator(4, 80)


def test_free_port_ranges_are_chosen_below_the_ephemeral_ports(tmp_path, monkeypatch) -> None:
    # A socket that sends without binding gets an ephemeral port; a range chosen among them was
    # once taken between the choice and the bind (bench repeat: "Address already in use").
    range_file = tmp_path / "ip_local_port_range"
    range_file.write_text("30000\t60999\n")
    monkeypatch.setattr(ports, "EPHEMERAL_PORT_RANGE", range_file)
    bases = [ports.free_base_port(64, also_at=(100,)) for _ in range(100)]
    assert min(bases) >= ports.LOWEST_PORT and max(bases) + 100 + 64 <= 30000
    range_file.write_text("20050 60999\n")  # no room below: anywhere from 20000, as before
    assert all(ports.LOWEST_PORT <= ports.free_base_port(4) <= 60000 - 4 for _ in range(20))
