"""The dead-man watchdog: a blocked event loop leads to zero velocity, then Hold, within 0.5 s."""

from __future__ import annotations

import asyncio
import time
import tomllib
from concurrent.futures import Future

import numpy as np
from emulator_support import free_base_port

from fleetctl.clock import WallClock
from fleetctl.config import FleetConfig, SimConfig, config_from_mapping
from fleetctl.drivers.mavsdk.connect import connect_fleet
from fleetctl.drivers.sim import build_sim_fleet
from fleetctl.flight import watchdog as watchdog_module
from fleetctl.flight.fanout import arm_all, start_offboard_all
from fleetctl.flight.watchdog import Watchdog
from fleetctl.sim.emulate.emulator import Emulator, StartupModel, emulated_fleet_toml
from fleetctl.vehicle import CommandRejected, FlightMode


async def test_blocked_event_loop_stops_every_emulated_vehicle():
    base = free_base_port(2)
    with Emulator(2, base, startup=StartupModel(settle_s=0.3, first_arm_denied=False)) as emu:
        config = config_from_mapping(tomllib.loads(emulated_fleet_toml(2, base)), "test")
        vehicles = await connect_fleet(config, time.monotonic, timeout_s=10)
        try:
            assert (await arm_all(vehicles)).ok
            assert (await start_offboard_all(vehicles, WallClock())).ok
            trips = []
            with Watchdog(vehicles, timeout_s=0.3, on_trip=trips.append) as watchdog:
                for _ in range(30):  # the mission loop: north at 2 m/s, a kick per tick
                    for v in vehicles:
                        await v.set_velocity_ned(2.0, 0.0, -0.5, 0.0)
                    watchdog.kick()
                    await asyncio.sleep(0.05)
                assert np.all(emu.truth().vel_ned_m_s[:, 0] > 1.5)
                last_kick = time.monotonic()
                time.sleep(1.5)  # the loop is blocked: no tick, no task runs, MAVSDK resends 2 m/s
                truth = emu.truth()
                assert truth.modes == (FlightMode.HOLD, FlightMode.HOLD)
                assert np.all(np.linalg.norm(truth.vel_ned_m_s[:, :2], axis=1) < 0.5)
                assert [ap.setpoint_ned_m_s for ap in emu.world.autopilots] == [(0.0, 0.0, 0.0)] * 2
                assert [t.vehicle_id for t in trips] == ["v0", "v1"]
                assert all(t.halted and "zero velocity, then Hold" in t.text for t in trips)
                assert all(t.stamp_s - last_kick < 0.5 for t in trips)
                assert watchdog.tripped and watchdog.drain() == trips and watchdog.drain() == []
        finally:
            for v in vehicles:
                await v.close()


def sim_fleet(n: int = 2):
    return build_sim_fleet(FleetConfig(sim=SimConfig(vehicles=n)), "hover", "square", seed=1)


async def test_sim_backend_halts_offboard_vehicles_only_and_rearms_on_kick():
    fleet = sim_fleet(2)
    v0, v1 = fleet.vehicles
    for v in fleet.vehicles:
        await v.arm()
    await v0.set_velocity_ned(1.0, 0.0, 0.0, 90.0)
    await v0.start_offboard()  # v1 stays in Hold
    with Watchdog(fleet.vehicles, timeout_s=0.1) as watchdog:
        time.sleep(0.3)
        first = watchdog.drain()
        assert [(t.vehicle_id, t.halted) for t in first] == [("v0", True), ("v1", False)]
        assert "not in offboard, left alone" in first[1].text
        ap0 = fleet.world.autopilots[0]
        assert ap0.mode is FlightMode.HOLD and ap0.setpoint_ned_m_s == (0.0, 0.0, 0.0)
        time.sleep(0.3)
        assert watchdog.drain() == []  # tripped once per stall
        await v0.set_velocity_ned(1.0, 0.0, 0.0, 90.0)
        await v0.start_offboard()
        watchdog.kick()  # the loop is back: re-armed
        assert not watchdog.tripped
        time.sleep(0.3)
        assert [t.vehicle_id for t in watchdog.drain() if t.halted] == ["v0"]


async def test_no_trip_while_kicked_and_a_failing_vehicle_does_not_stop_the_others():
    fleet = sim_fleet(2)

    class Broken:
        id = "broken"

        def emergency_halt(self) -> bool:
            raise CommandRejected("broken", "hold: COMMAND_DENIED")

    for v in fleet.vehicles:
        await v.arm()
        await v.set_velocity_ned(0.0, 1.0, 0.0, 0.0)
        await v.start_offboard()
    with Watchdog([Broken(), *fleet.vehicles], timeout_s=0.1) as watchdog:
        for _ in range(20):
            watchdog.kick()
            time.sleep(0.02)
        assert watchdog.trips == []
        time.sleep(0.3)
        trips = watchdog.drain()
    assert [(t.vehicle_id, t.halted) for t in trips] == [("broken", False), ("v0", True), ("v1", True)]
    assert "halt failed" in trips[0].text and "COMMAND_DENIED" in trips[0].text
    assert trips[0].level == "error"


async def test_a_hold_left_unanswered_does_not_hold_back_the_others(monkeypatch):
    monkeypatch.setattr(watchdog_module, "HALT_ANSWER_S", 1.0)
    fleet = sim_fleet(2)

    class Silent:  # sends, and PX4 never answers its Hold
        id = "silent"

        def emergency_halt(self) -> Future[bool]:
            return Future()

    for v in fleet.vehicles:
        await v.arm()
        await v.set_velocity_ned(0.0, 1.0, 0.0, 0.0)
        await v.start_offboard()
    modes = lambda: [ap.mode for ap in fleet.world.autopilots]  # noqa: E731
    with Watchdog([Silent(), *fleet.vehicles], timeout_s=0.1) as watchdog:
        deadline = time.monotonic() + 5.0
        while modes() != [FlightMode.HOLD, FlightMode.HOLD] and time.monotonic() < deadline:
            time.sleep(0.01)
        assert modes() == [FlightMode.HOLD, FlightMode.HOLD]  # tripped: held, the silent one still awaited
        assert watchdog.trips == []
        while not watchdog.trips and time.monotonic() < deadline:
            time.sleep(0.05)
        trips = watchdog.drain()
    assert [(t.vehicle_id, t.halted) for t in trips] == [("silent", False), ("v0", True), ("v1", True)]
    assert trips[0].text.endswith("halt failed: no answer to Hold within 1 s")
