"""Failsafes and operator actions against emulated PX4 vehicles: real mavsdk, real MAVLink bytes.

Each test starts its own emulator on free loopback ports, in a process of its own
(``Px4EmulatorProcess``: one in the test's process starved beside the flight on a busy machine), and
stops it by its handle. The target-lost test shares the emulator's World with a sensor emulator, so
that one runs in the test's process."""

import math
import tomllib

import numpy as np
import pytest
from emulator_support import Px4EmulatorProcess, free_base_port

from fleetctl.clock import WallClock
from fleetctl.config import config_from_mapping
from fleetctl.control.step import Goal
from fleetctl.drivers.mavsdk.connect import connect_fleet
from fleetctl.flight.link_watch import KINDS as LINK_WATCH_KINDS
from fleetctl.flight.mission import FleetHandle, FlightPlan, Mission, MissionAborted
from fleetctl.flight.watchdog import Watchdog
from fleetctl.flightlog import FlightLogWriter, read_flight_log
from fleetctl.geo import LocalFrame
from fleetctl.sensors.base import SensorFrame
from fleetctl.sensors.fleet_sensors import SerialSensors
from fleetctl.sim.emulate.emulator import Emulator, StartupModel, VehicleFaults
from fleetctl.vehicle import FlightMode


@pytest.fixture
def emulator(request):
    faults = getattr(request, "param", {})
    with Px4EmulatorProcess(4, "hover", seed=2, faults=faults) as emu:
        yield emu


async def fly(emu, tmp_path, *, duration_s=8.0, on_tick=None, safety=None, end_action="land", connect_timeout_s=15.0):
    raw = tomllib.loads(emu.fleet_toml())
    raw["safety"] = {"held_timeout_s": 1.0, **(safety or {})}  # a fleet-wide hold lands after 1 s
    raw["mission"] = {"end_action": end_action}
    config = config_from_mapping(raw, source="emulated.toml")
    clock = WallClock()
    vehicles = await connect_fleet(config, clock.now, timeout_s=connect_timeout_s)
    sensors = SerialSensors(config, now=clock.now)  # laser = "mavlink", no UWB: nothing serial
    box = {}
    try:
        with FlightLogWriter(tmp_path / "f.jsonl") as log:
            handle = FleetHandle(vehicles, sensors, clock, "mavsdk", watchdog=Watchdog(vehicles), connected=True)
            mission = Mission(
                handle, config, FlightPlan(Goal("hover"), duration_s), log,
                on_tick=(lambda r: on_tick(box["m"], r)) if on_tick else None,
            )
            box["m"] = mission
            try:
                result = await mission.run()
            except MissionAborted as exc:
                result = exc
    finally:
        for v in vehicles:
            await v.close()
    return result, read_flight_log(tmp_path / "f.jsonl")


def watched(event) -> bool:  # noqa: ANN001
    """The link watch's events (flight/link_watch.py): a busy machine's emulator may be told degrading."""
    return event.get("kind") in LINK_WATCH_KINDS


def modes(emu):
    state = emu.state()
    return state.modes, state.armed


@pytest.mark.parametrize("emulator", [{1: VehicleFaults(silent_at_s=9.0)}], indirect=True)
async def test_a_vehicle_that_goes_silent_leaves_and_the_others_hold(emulator, tmp_path):
    result, log = await fly(emulator, tmp_path, duration_s=30.0)
    assert result.reason == "failsafe: link_lost"
    told = [e for e in log.events if e["vehicle"] == "v1" and not watched(e)]
    lost = told[0]  # not its PX4 laser, quiet with the rest
    assert lost["text"].startswith("link lost (no telemetry for 1 s): left the formation; fleet: hold")
    degrading = [e for e in log.events if e["vehicle"] == "v1" and e.get("kind") == "link_degraded"]
    assert degrading and degrading[0]["t"] < lost["t"], degrading  # told as it went quiet, before it was lost
    mode, armed = modes(emulator)
    assert mode[0] == mode[2] == mode[3] == FlightMode.HOLD
    # the silent one gets no setpoints: PX4's own offboard-loss failsafe (COM_OBL_RC_ACT) took it
    assert mode[1] is not FlightMode.OFFBOARD
    assert not log.truncated


# timed from the vehicle's Offboard, not from the emulator's boot: 9 s after boot was 0.6 s into
# the mission on a quiet machine, so a loaded one's slower connect and arm could bring it before
# Offboard (whose switch then takes the vehicle back: no takeover for fleetctl to see). 8 s after
# Offboard is in the mission here (it begins 3.6 s after Offboard), in the climb on a starved machine
@pytest.mark.parametrize("emulator", [{3: VehicleFaults(rc_takeover_in_offboard_s=8.0)}], indirect=True)
async def test_a_pilot_takeover_releases_that_vehicle_and_the_others_hold(emulator, tmp_path):
    result, log = await fly(emulator, tmp_path, duration_s=30.0)
    assert result.reason == "failsafe: mode_change"
    # fleetctl's own word on v3 (PX4's status text "Pilot took over" comes first: it is v3's too)
    told = [e["text"] for e in log.events if e["vehicle"] == "v3" and "px4_severity" not in e and not watched(e)]
    left = [t for t in told if t.startswith("left offboard")]
    assert left == ["left offboard (now manual): released, the others hold"], told
    mode, _ = modes(emulator)
    assert mode[:3] == [FlightMode.HOLD] * 3 and mode[3] is not FlightMode.OFFBOARD


@pytest.mark.parametrize("emulator", [{2: VehicleFaults(deny_offboard=True)}], indirect=True)
async def test_an_offboard_denial_holds_the_fleet_and_disarms_it_on_the_ground(emulator, tmp_path):
    result, log = await fly(emulator, tmp_path)
    assert isinstance(result, MissionAborted)
    assert str(result).startswith("offboard refused: v2: ")
    assert str(result).endswith("every vehicle to Hold, those on the ground disarmed")
    _, armed = modes(emulator)
    assert armed == [False] * 4


async def test_ctrl_c_during_an_emulated_flight_holds_every_vehicle_at_once(emulator, tmp_path):
    def interrupt(mission, record):
        if record["phase"] == "mission" and mission.interrupts == 0 and record["t"] > 7.0:
            mission.interrupt()

    result, log = await fly(emulator, tmp_path, duration_s=30.0, on_tick=interrupt)
    assert result.reason == "interrupted"
    held = [t for t in log.ticks if t["phase"] == "held"]
    assert held and all(v["cmd"] is None for t in held for v in t["vehicles"])
    assert all(v["mode"] == "hold" and v["armed"] for v in held[-1]["vehicles"])
    texts = [e["text"] for e in log.events if "px4_severity" not in e and not watched(e)]  # fleetctl's own
    assert "operator interrupt: every vehicle holds; Ctrl-C lands them now, or they land in 1 s" in texts
    assert texts[-2:] == ["held for 1 s: landing every vehicle", "every vehicle landed and disarmed"]
    assert modes(emulator)[1] == [False] * 4  # PX4's own word: disarmed
    assert not log.truncated and math.isfinite(log.ticks[-1]["t"])


@pytest.mark.parametrize("emulator", [{2: VehicleFaults(battery_pct=12.0)}], indirect=True)
async def test_low_battery_lands_that_vehicle_the_rest_fly_on(emulator, tmp_path):
    result, log = await fly(emulator, tmp_path, duration_s=6.0, end_action="hold")
    assert result.reason == "duration"
    event = next(e for e in log.events if e["vehicle"] == "v2" and not watched(e))
    assert event["text"].startswith("battery 12 % below 25 %: landing it")
    landed = [t for t in log.ticks if t["phase"] == "mission"][-1]
    assert landed["active"] == [True, True, False, True]


def started(start):
    """An emulated fleet that starts ``start`` (sim/scenarios.py), booted fast."""
    return Px4EmulatorProcess(4, "hover", seed=2, start=start)


async def test_the_geofence_holds_an_emulated_fleet_already_in_the_climb(tmp_path):
    # scattered ("far", seed 2): v0 starts 12.3 m from the fleet's centre, outside a 10 m fence
    # (which the 7.3 m equilibrium square fits in); the climb is fenced like the mission
    with started("far") as emu:
        result, log = await fly(emu, tmp_path, duration_s=20.0, safety={"geofence_radius_m": 10.0})
    assert result.reason == "failsafe: geofence"
    climbing = next(e for e in log.events if e["text"] == "armed and in offboard; climbing")
    fence = next(e for e in log.events if e["text"].startswith("outside the geofence"))
    assert fence["vehicle"] == "v0" and fence["t"] - climbing["t"] < 1.0
    assert "mission" not in {t["phase"] for t in log.ticks}
    assert log.events[-1]["text"] == "every vehicle landed and disarmed"


async def test_the_separation_guard_warns_and_pushes_an_emulated_fleet(tmp_path):
    # a row 4 m apart ("line"): the three neighbouring pairs are inside min_separation_m = 6
    with started("line") as emu:
        result, log = await fly(emu, tmp_path, duration_s=3.0, safety={"min_separation_m": 6.0}, end_action="hold")
    assert result.reason == "duration"
    warnings = [e for e in log.events if "pushing them apart" in e["text"]]
    assert {e["text"].split(" are ")[0] for e in warnings} == {"v0 and v1", "v1 and v2", "v2 and v3"}
    assert all(e["level"] == "warning" for e in warnings)


async def test_hover_with_px4_lasers_and_no_uwb_forms_the_square_then_lands(emulator, tmp_path):
    """configs/emulated.toml's kind of fleet: lasers through PX4's DISTANCE_SENSOR, no UWB modules,
    so every pair falls back to its GNSS distance, and the log says so."""
    result, log = await fly(emulator, tmp_path, duration_s=8.0)
    assert result.reason == "duration"
    assert log.header["backend"] == "mavsdk"
    assert any(e["text"].startswith("pairs v0-v1, v0-v2, v0-v3, v1-v2, v1-v3, v2-v3: no fresh UWB range")
               for e in log.events)
    last = [t for t in log.ticks if t["phase"] == "mission"][-1]
    assert last["gnss_fallback"] == [[0, 1], [0, 2], [0, 3], [1, 2], [1, 3], [2, 3]]
    assert all(abs(v["laser"] - 5.0) < 0.3 for v in last["vehicles"])  # PX4 DISTANCE_SENSOR
    frame = LocalFrame(log.header["origin"]["lat"], log.header["origin"]["lon"])
    ne = frame.to_ned([v["lat"] for v in last["vehicles"]], [v["lon"] for v in last["vehicles"]])[:, :2]
    i, j = np.triu_indices(4, 1)
    d = np.sort(np.linalg.norm(ne[i] - ne[j], axis=1))
    np.testing.assert_allclose(d[:4], 10.314, atol=0.5)
    np.testing.assert_allclose(d[4:], 14.586, atol=0.5)
    assert log.ticks[-1]["phase"] == "land" and all(not v["armed"] for v in log.ticks[-1]["vehicles"])
    assert log.events[-1]["text"] == "every vehicle landed and disarmed"


@pytest.mark.parametrize("emulator", [{2: VehicleFaults(laser_lost_at_s=9.0)}], indirect=True)
async def test_a_px4_laser_that_stops_reporting_falls_back_to_relative_altitude(emulator, tmp_path):
    """PX4 sends DISTANCE_SENSOR only while its laser reads: the last height it sent must go stale
    after ``[safety] sensor_timeout_s`` like a serial laser's, not stay the height for the rest of the flight."""
    result, log = await fly(emulator, tmp_path, duration_s=20.0)
    assert result.reason == "duration"
    stale = [e for e in log.events if e["text"] == "laser stale or invalid: height from PX4's relative altitude"]
    assert [(e["vehicle"], e["level"]) for e in stale] == [("v2", "warning")]
    after = [t for t in log.ticks if t["phase"] == "mission" and t["t"] > stale[0]["t"] + 0.5]
    assert len(after) > 40
    assert all(t["vehicles"][2]["laser"] == t["vehicles"][2]["alt"] for t in after)  # the height the laws used
    assert all(abs(t["vehicles"][0]["laser"] - 5.0) < 0.5 for t in after)  # the others' lasers still read


class TagGoesQuiet:
    """The emulated UWB modules' ranges to the tag stop arriving from ``after_s`` (flight clock)."""

    def __init__(self, inner, now, after_s):
        self.inner, self.now, self.after_s = inner, now, after_s

    def frame(self):
        f = self.inner.frame()
        if self.now() < self.after_s:
            return f
        m, s = f.uwb_m.copy(), f.uwb_stamp_s.copy()
        m[:, -1], s[:, -1] = np.nan, -np.inf
        return SensorFrame(f.laser_m, f.laser_stamp_s, m, s)


async def test_target_lost_over_the_real_uwb_decoders_holds_the_fleet(tmp_path):
    from fleetctl.sim.emulate.sensor_emulator import SensorEmulator

    emu = Emulator(4, free_base_port(4), "line", seed=2, startup=StartupModel(settle_s=0.5, first_arm_denied=False))
    emu.start()
    try:
        async with SensorEmulator(emu.fleet.sensors, laser_base_port=0, lock=emu.lock) as serving:
            raw = tomllib.loads(serving.fleet_toml(emu.base_port))
            raw["safety"] = {"target_lost_timeout_s": 2.0, "held_timeout_s": 1.0}
            raw["mission"] = {"end_action": "hold"}
            config = config_from_mapping(raw, source="emulated.toml")
            clock = WallClock()
            vehicles = await connect_fleet(config, clock.now, timeout_s=15.0)
            sensors = SerialSensors(config, now=clock.now)
            await sensors.start()
            t0 = clock.now()
            try:
                with FlightLogWriter(tmp_path / "f.jsonl") as log:
                    handle = FleetHandle(
                        vehicles, TagGoesQuiet(sensors, clock.now, t0 + 9.0), clock, "mavsdk", connected=True
                    )
                    mission = Mission(handle, config, FlightPlan(Goal("track"), 30.0), log)
                    result = await mission.run()
            finally:
                await sensors.close()
                for v in vehicles:
                    await v.close()
    finally:
        emu.stop()
    assert result.reason == "failsafe: target_lost"
    log = read_flight_log(tmp_path / "f.jsonl")
    texts = [e["text"] for e in log.events]
    assert "too few fresh target ranges: tracking velocity zero, integral frozen" in texts
    assert "no fresh target ranges for 2 s: fleet: hold" in texts
    tracked = [t for t in log.ticks if t["phase"] == "mission" and t["uwb"]["target"][0] is not None]
    assert tracked and tracked[-1]["target_estimate"] is not None  # the tag was heard before
    assert [ap.mode for ap in emu.world.autopilots] == [FlightMode.HOLD] * 4


async def test_the_mission_waits_for_px4_to_become_armable_and_survives_a_denied_first_arm(tmp_path):
    """Real PX4 has a position long before it is armable (30-40 s after boot) and may deny the
    first arm: the driver waits for readiness and retries (``ready_timeout_s``). Armable
    10 s after start, the first arm denied; before its fix the mission cut arming short at 5 s."""
    startup = StartupModel(settle_s=10.0, first_arm_denied=True, position_s=0.5)
    with Px4EmulatorProcess(4, "hover", seed=2, startup=startup) as emu:
        result, log = await fly(emu, tmp_path, duration_s=3.0)
        waited_s = emu.state().t_s
    assert not isinstance(result, MissionAborted), result
    assert result.reason == "duration"
    texts = [e["text"] for e in log.events]
    assert "armed and in offboard; climbing" in texts
    assert log.events[-1]["text"] == "every vehicle landed and disarmed"
    assert waited_s > 10.0  # it did wait for the estimator
