"""Every in-flight failsafe in the simulator: its event, its action, and what the fleet does."""

import math
from dataclasses import replace

import numpy as np
import pytest

from fleetctl.config import default_config
from fleetctl.control.step import Goal
from fleetctl.drivers.sim import build_sim_fleet
from fleetctl.flight.mission import FleetHandle, FlightPlan, Mission, MissionAborted
from fleetctl.flightlog import FlightLogWriter, read_flight_log
from fleetctl.geo import LocalFrame
from fleetctl.sensors.base import SensorFrame
from fleetctl.vehicle import FlightMode


def config_with(safety=None, sim=None):
    """The defaults, with a short fleet-wide hold (2 s, then land) unless ``safety`` says otherwise."""
    c = default_config()
    c = replace(c, safety=replace(c.safety, **{"held_timeout_s": 2.0, **(safety or {})}))
    if sim:
        c = replace(c, sim=replace(c.sim, **sim))
    return c


HOVER = Goal("hover")


async def fly(
    tmp_path, config, *, goal=HOVER, scenario="hover", start="square", duration=40.0, sensors=None, on_tick=None
):
    fleet = build_sim_fleet(config, scenario, start, seed=5)
    path = tmp_path / "f.jsonl"
    with FlightLogWriter(path) as log:
        handle = FleetHandle(
            fleet.vehicles, sensors(fleet) if sensors else fleet.sensors, fleet.clock, "sim", truth=fleet.truth
        )
        plan = FlightPlan(goal, duration)
        mission = Mission(handle, config, plan, log, on_tick=(lambda r: on_tick(fleet, r)) if on_tick else None)
        result = await mission.run()
    return result, fleet, read_flight_log(path)


def texts(log, kind=None):
    return [e["text"] for e in log.events if kind is None or kind in e["text"]]


async def test_low_battery_lands_that_vehicle_and_the_rest_reform(tmp_path):
    def drain(fleet, record):
        if record["t"] > 10.0:  # v2's battery sags: as if it had flown for ever
            fleet.world.airborne_s[2] = 1e6

    config = config_with(sim={"battery_drain_pct_s": 0.0001})
    result, fleet, log = await fly(tmp_path, config, duration=60.0, on_tick=drain)
    event = next(e for e in log.events if e["vehicle"] == "v2")
    assert event["text"].startswith("battery 0 % below 25 %: landing it; fleet: re-form without it")
    assert result.reason == "duration"
    late = [t for t in log.ticks if t["phase"] == "mission"][-1]
    assert late["active"] == [True, True, False, True]
    pos = np.array([[p["n"], p["e"]] for i, p in enumerate(late["truth"]["vehicles"]) if i != 2])
    i, j = np.triu_indices(3, 1)
    np.testing.assert_allclose(np.linalg.norm(pos[i] - pos[j], axis=1), 11.636, atol=0.3)
    assert late["truth"]["vehicles"][2]["d"] == 0.0  # v2 is down


async def test_geofence_holds_every_vehicle(tmp_path):
    # following the body north-east at 1 m/s, the formation's corner reaches a 25 m fence
    config = config_with(safety={"geofence_radius_m": 25.0})
    result, fleet, log = await fly(tmp_path, config, goal=Goal("track"), scenario="line", duration=120.0)
    assert result.reason == "failsafe: geofence"
    fence = [t for t in texts(log) if t.startswith("outside the geofence (")]
    assert fence and fence[0].endswith("high): every vehicle holds")  # not "every vehicle holds, then hold"
    assert all(ap.mode is FlightMode.HOLD for ap in fleet.world.autopilots)
    reach = np.hypot(fleet.world.pos_ned_m[:, 0], fleet.world.pos_ned_m[:, 1]).max()
    assert 25.0 < reach < 28.0  # stopped at the fence


async def test_geofence_with_on_geofence_land_says_every_vehicle_lands_and_lands_them(tmp_path):
    config = config_with(safety={"geofence_radius_m": 25.0, "on_geofence": "land"})
    result, fleet, log = await fly(tmp_path, config, goal=Goal("track"), scenario="line", duration=120.0)
    assert result.reason == "failsafe: geofence"
    fence = [t for t in texts(log) if t.startswith("outside the geofence (")]
    assert fence and fence[0].endswith("high): every vehicle lands")
    assert "failsafe (geofence): landing every vehicle" in texts(log)


async def test_a_goto_goal_outside_the_geofence_is_refused_before_arming(tmp_path):
    config = config_with(safety={"geofence_radius_m": 25.0})
    frame = LocalFrame(config.sim.origin_lat, config.sim.origin_lon)
    lat, lon, _ = frame.to_geodetic(60.0, 0.0, 0.0)
    with pytest.raises(MissionAborted, match="the goal is 60 m from the fleet, outside the geofence radius of 25 m"):
        await fly(tmp_path, config, goal=Goal("goto", float(lat), float(lon)))
    log = read_flight_log(tmp_path / "f.jsonl")
    assert log.events[-1]["text"].endswith("; not arming") and not log.ticks


async def test_a_mode_change_releases_the_vehicle_and_the_others_hold(tmp_path):
    def takeover(fleet, record):
        ap = fleet.world.autopilots[1]
        if record["t"] > 15.0 and ap.mode is FlightMode.OFFBOARD:
            ap.hold(fleet.world.pos_ned_m[1])  # a pilot flips the mode switch

    result, fleet, log = await fly(tmp_path, default_config(), on_tick=takeover)
    assert result.reason == "failsafe: mode_change"
    event = next(e for e in log.events if e["vehicle"] == "v1")
    assert event["text"] == "left offboard (now hold): released, the others hold"
    assert all(ap.mode is FlightMode.HOLD for ap in fleet.world.autopilots)


class Scaled:
    """Sensors with a fault injected from ``after_s`` on."""

    def __init__(self, fleet, after_s, drop_target=False, stretch_pair=0.0):
        self.inner, self.world, self.after_s = fleet.sensors, fleet.world, after_s
        self.drop_target, self.stretch_pair = drop_target, stretch_pair

    def frame(self):
        f = self.inner.frame()
        if self.world.t_s < self.after_s:
            return f
        m, s = f.uwb_m.copy(), f.uwb_stamp_s.copy()
        n = len(m)
        if self.drop_target:
            m[:, n] = np.nan
            s[:, n] = -np.inf
        m[0, 1] += self.stretch_pair
        m[1, 0] += self.stretch_pair
        return SensorFrame(f.laser_m, f.laser_stamp_s, m, s)


async def test_target_lost_zeroes_tracking_then_holds(tmp_path):
    result, fleet, log = await fly(
        tmp_path,
        default_config(),
        goal=Goal("track"),
        scenario="line",
        duration=60.0,
        sensors=lambda f: Scaled(f, after_s=25.0, drop_target=True),
    )
    assert result.reason == "failsafe: target_lost"
    assert "too few fresh target ranges: tracking velocity zero, integral frozen" in texts(log)
    assert "no fresh target ranges for 5 s: fleet: hold" in texts(log)
    lost = next(e["t"] for e in log.events if e["text"].startswith("too few"))
    held = next(e["t"] for e in log.events if e["text"].startswith("no fresh target"))
    assert 4.9 <= held - lost <= 5.1  # counted from the last tick that had fresh ranges
    frozen = [t for t in log.ticks if t["phase"] == "mission" and t["t"] > lost + 0.1]
    assert all(t["track"] == {"vn": 0.0, "ve": 0.0} for t in frozen)


async def test_gnss_and_uwb_disagreeing_is_a_warning(tmp_path):
    config = config_with(safety={"uwb_gnss_margin_m": 1.0})
    result, fleet, log = await fly(
        tmp_path, config, duration=30.0, sensors=lambda f: Scaled(f, after_s=12.0, stretch_pair=2.0)
    )
    warning = next(e for e in log.events if e["text"].startswith("v0 and v1: GNSS says"))
    assert warning["level"] == "warning" and "the guard uses the smaller" in warning["text"]
    assert result.reason == "duration"


async def test_too_close_pushes_apart_and_below_the_floor_holds(tmp_path):
    # a line start 4 m apart, with a 6 m minimum: the guard fires on the first tick of the climb
    config = config_with(safety={"min_separation_m": 6.0, "separation_floor_m": 4.5})
    result, fleet, log = await fly(tmp_path, config, start="line", duration=20.0)
    assert result.reason == "failsafe: separation_floor"
    floor = [t for t in texts(log) if "below the floor of 4.5 m: every vehicle holds" in t]
    assert floor and all(ap.mode is FlightMode.HOLD for ap in fleet.world.autopilots)
    config = config_with(safety={"min_separation_m": 6.0, "separation_floor_m": 3.0})
    result, fleet, log = await fly(tmp_path / "b", config, start="line", duration=20.0)
    assert result.reason == "duration"
    pushing = [e for e in log.events if "pushing them apart" in e["text"]]
    climb = [t for t in log.ticks if t["phase"] == "climb"]
    assert pushing and pushing[0]["t"] <= climb[1]["t"]  # on the way up already, not at the mission
    # the guard's override: the outer vehicles' commands point away from their neighbours (east-west row)
    east = [v["cmd"]["ve"] for v in climb[1]["vehicles"]]
    assert east[0] < 0 < east[3]
    assert not math.isnan(east[1])
    frame = LocalFrame(log.header["origin"]["lat"], log.header["origin"]["lon"])

    def row_gaps(tick: dict) -> np.ndarray:
        east_m = frame.to_ned([v["lat"] for v in tick["vehicles"]], [v["lon"] for v in tick["vehicles"]])[:, 1]
        return np.diff(np.sort(east_m))

    assert row_gaps(climb[0]).min() < 4.5 and row_gaps(climb[-1]).min() > row_gaps(climb[0]).min() + 0.3
