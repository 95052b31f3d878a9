"""PX4's own fence under fleetctl's: the margins (config/px4_fence.py), preflight's verdicts
(preflight/fence_checks.py), what ``params apply`` plans (params_apply.py), PX4's violation texts
(flight/px4_fence.py), and a goto refused before arming against the MAVLink emulator.

Over 300 lines: PX4's fence from the margins to a refused goto: one concern across four modules, one emulator helper.
"""

from __future__ import annotations

import math
import time
import tomllib
from dataclasses import replace

import numpy as np
import pytest
from emulator_support import free_base_port
from fence_support import apply_px4_fence
from geographiclib.geodesic import Geodesic
from typer.testing import CliRunner

from fleetctl.cli import app
from fleetctl.config import ConfigError, FleetConfig, MissionConfig, PreflightConfig, SafetyConfig, config_from_mapping
from fleetctl.config.px4_fence import (
    PX4_ACC_HOR_M_S2,
    PX4_GEOFENCE_PERIOD_S,
    PX4_JERK_AUTO_M_S3,
    GfAction,
    braking_distance_m,
    fences_at_rest,
    px4_fence_bands,
    reaction_time_s,
)
from fleetctl.control.step import Goal
from fleetctl.flight.px4_fence import Px4FenceLimit, px4_fence_violation
from fleetctl.flightlog import read_flight_log
from fleetctl.preflight.fence_checks import home_offsets_m, px4_fence_checks
from fleetctl.preflight.params_apply import plan_fence_changes
from fleetctl.preflight.runner import preflight_fleet
from fleetctl.sim.autopilot import AutopilotParams
from fleetctl.sim.emulate.emulator import Emulator, StartupModel, emulated_fleet_toml
from fleetctl.vehicle import Severity, StatusText
from tests.test_preflight import snapshot

DEFAULT = FleetConfig()
STOCK = {"GF_MAX_HOR_DIST": 0.0, "GF_MAX_VER_DIST": 0.0, "GF_ACTION": 2}  # PX4 v1.15.4: both off, Hold


# --- the margins ---------------------------------------------------------------------------------


def test_braking_distance_is_the_jerk_limited_stop_and_continuous_where_the_profile_changes():
    assert braking_distance_m(5.0, 3.0, 4.0) == pytest.approx(25 / 6 + 15 / 8)  # trapezoid: 6.04 m
    assert braking_distance_m(2.0, 3.0, 4.0) == pytest.approx(2 * math.sqrt(0.5))  # triangle: 1.41 m
    edge = 3.0**2 / 4.0  # the speed at which the acceleration just reaches its limit
    assert braking_distance_m(edge - 1e-9, 3.0, 4.0) == pytest.approx(braking_distance_m(edge, 3.0, 4.0))
    assert braking_distance_m(0.0, 3.0, 4.0) == 0.0


def test_default_fence_sits_above_fleetctls_by_its_stopping_distance_and_a_tolerance():
    bands = px4_fence_bands(DEFAULT.safety, DEFAULT.mission, 7.29)  # a vehicle of the 10.3 m square
    assert reaction_time_s(DEFAULT.mission) == pytest.approx(0.2)  # two 20 Hz ticks + 0.1 s of link
    hor, ver = bands.horizontal, bands.vertical
    assert (hor.fleetctl_m, hor.stop_m) == (pytest.approx(207.29), pytest.approx(5 * 0.2 + 25 / 6 + 15 / 8))
    assert (hor.low, hor.apply, hor.high) == (pytest.approx(214.33, abs=0.01), 217.0, 219.0)
    assert (ver.low, ver.apply, ver.high) == (pytest.approx(31.81, abs=0.01), 33.0, 34.0)
    assert bands.applied() == {"GF_MAX_HOR_DIST": 217.0, "GF_MAX_VER_DIST": 33.0, "GF_ACTION": 2}
    land = px4_fence_bands(replace(DEFAULT.safety, px4_fence_action="land"), DEFAULT.mission, 0.0)
    assert land.action is GfAction.LAND and land.applied()["GF_ACTION"] == 5
    slow = px4_fence_bands(DEFAULT.safety, MissionConfig(rate_hz=5.0), 0.0)  # a slower loop reacts later
    assert slow.horizontal.stop_m == pytest.approx(hor.stop_m + 5 * (0.5 - 0.2))  # 2 / 5 Hz + 0.1 s


def _flight_out_and_stop(v: float, fleetctl_trip_m: float, reaction_s: float, dt: float = 1e-3):
    """Distance from home over time of a vehicle flying straight out at ``v``: fleetctl trips at
    ``fleetctl_trip_m``, and ``reaction_s`` later PX4 brakes (jerk to PX4_ACC_HOR, held, to a stop)."""
    x, speed, a, t, t_trip = 0.0, v, 0.0, 0.0, None
    path = []
    while speed > 0:
        if t_trip is None and x >= fleetctl_trip_m:
            t_trip = t
        if t_trip is not None and t >= t_trip + reaction_s:
            a = min(a + PX4_JERK_AUTO_M_S3 * dt, PX4_ACC_HOR_M_S2)
        speed = max(speed - a * dt, 0.0)
        x += speed * dt
        t += dt
        path.append((t, x))
    return path


def test_fleetctl_trips_first_and_its_stop_stays_inside_the_fence_px4_checks_every_200_ms():
    s = DEFAULT.safety
    r = 11.03  # a vehicle of PX4 SITL's 15.6 m square, from the centre
    applied = px4_fence_bands(s, DEFAULT.mission, r).horizontal.apply
    # worst case: flying away from the centre through its own home, so home is r nearer the fence
    path = _flight_out_and_stop(s.max_speed_h_m_s, s.geofence_radius_m + r, reaction_time_s(DEFAULT.mission))
    farthest = max(x for _, x in path)
    assert s.geofence_radius_m + r < farthest < applied - 2.0  # PX4's fence is never reached
    px4_samples = [x for t, x in path if math.fmod(t, PX4_GEOFENCE_PERIOD_S) < 1e-3]
    assert max(px4_samples) < applied


# --- preflight's verdicts ------------------------------------------------------------------------


def at(lat: float, lon: float, params: dict) -> object:
    snap = snapshot(params=params)
    return replace(snap, status=replace(snap.status, telemetry=replace(snap.telemetry, lat_deg=lat, lon_deg=lon)))


def square_fleet(params_of) -> dict:  # noqa: ANN001
    """Four vehicles on a 10 m square about 45.0 N 7.0 E; ``params_of(vid)`` their parameters."""
    out = {}
    for k, (dn, de) in enumerate([(5, 5), (5, -5), (-5, -5), (-5, 5)]):
        g = Geodesic.WGS84.Direct(45.0, 7.0, math.degrees(math.atan2(de, dn)), math.hypot(dn, de))
        out[f"a{k}"] = replace(at(g["lat2"], g["lon2"], params_of(f"a{k}")), id=f"a{k}")
    return out


def by_name(checks, vid: str) -> dict:  # noqa: ANN001
    return {c.name.removeprefix("param "): c for c in checks if c.vehicle == vid}


def test_stock_px4_fails_both_distances_and_the_values_params_apply_sets_pass():
    fleet = square_fleet(lambda vid: STOCK)
    assert home_offsets_m({vid: s.telemetry for vid, s in fleet.items()})["a0"] == pytest.approx(7.07, abs=0.01)
    checks = by_name(px4_fence_checks(DEFAULT, fleet), "a0")
    assert [(n, c.status) for n, c in checks.items()] == [
        ("GF_MAX_HOR_DIST", "fail"),
        ("GF_MAX_VER_DIST", "fail"),
        ("GF_ACTION", "pass"),
    ]
    assert checks["GF_MAX_HOR_DIST"].detail == (
        "GF_MAX_HOR_DIST = 0 m: PX4's own fence is off, nothing holds the vehicle when fleetctl is wrong or "
        "gone; set GF_MAX_HOR_DIST = 217 m (`fleetctl params apply`)"
    )
    assert checks["GF_MAX_VER_DIST"].detail.endswith("set GF_MAX_VER_DIST = 33 m (`fleetctl params apply`)")
    assert checks["GF_ACTION"].detail == "GF_ACTION = 2 Hold, expected 2 Hold ([safety] px4_fence_action)"
    applied = square_fleet(lambda vid: {"GF_MAX_HOR_DIST": 217.0, "GF_MAX_VER_DIST": 33.0, "GF_ACTION": 2})
    assert {c.status for c in px4_fence_checks(DEFAULT, applied)} == {"pass"}


@pytest.mark.parametrize(
    ("params", "status", "words"),
    [
        ({"GF_MAX_HOR_DIST": 210.0}, "warn", "tighter than fleetctl's limit plus its stopping distance (214.1 m)"),
        ({"GF_MAX_HOR_DIST": 500.0}, "warn", "wider than fleetctl's limit by more than the margin (at most 219 m)"),
        ({"GF_MAX_VER_DIST": 31.0}, "warn", "tighter than fleetctl's limit plus its stopping distance (31.8 m)"),
        ({"GF_MAX_VER_DIST": 120.0}, "warn", "wider than fleetctl's limit by more than the margin (at most 34 m)"),
        ({"GF_MAX_VER_DIST": 5.0}, "fail", "not above [swarm] h_des = 5 m, PX4 would stop the climb"),
        ({"GF_ACTION": 1}, "fail", "on a breach of its fence PX4 would only warn"),
        ({"GF_ACTION": 0}, "fail", "on a breach of its fence PX4 would do nothing"),
        ({"GF_ACTION": 5}, "warn", "GF_ACTION = 5 Land, expected 2 Hold"),
        ({"GF_ACTION": "get parameter GF_ACTION: TIMEOUT"}, "fail", "cannot read GF_ACTION"),
    ],
)
def test_a_fence_outside_its_band_or_a_weak_action_is_reported_with_the_value_to_set(params, status, words):
    good = {"GF_MAX_HOR_DIST": 217.0, "GF_MAX_VER_DIST": 33.0, "GF_ACTION": 2}
    checks = px4_fence_checks(DEFAULT, square_fleet(lambda vid: good | params if vid == "a1" else good))
    (odd,) = [c for c in checks if c.status != "pass"]
    assert (odd.vehicle, odd.status) == ("a1", status)
    assert words in odd.detail and "`fleetctl params apply`" in odd.detail or odd.detail.startswith("cannot read")


def test_land_as_px4_fence_action_passes_land_and_warns_on_hold():
    land = replace(DEFAULT, safety=replace(DEFAULT.safety, px4_fence_action="land"))
    good = {"GF_MAX_HOR_DIST": 217.0, "GF_MAX_VER_DIST": 33.0}
    landing = by_name(px4_fence_checks(land, square_fleet(lambda v: good | {"GF_ACTION": 5})), "a0")["GF_ACTION"]
    assert landing.status == "pass"
    hold = by_name(px4_fence_checks(land, square_fleet(lambda v: good | {"GF_ACTION": 2})), "a0")["GF_ACTION"]
    assert (hold.status, hold.detail) == ("warn", "GF_ACTION = 2 Hold, expected 5 Land ([safety] px4_fence_action); "
                                          "set GF_ACTION = 5 (`fleetctl params apply`)")  # fmt: skip


def test_a_goto_goal_beyond_a_vehicles_px4_fence_fails_naming_the_parameter():
    fleet = square_fleet(lambda vid: {"GF_MAX_HOR_DIST": 217.0 if vid != "a2" else 120.0, "GF_MAX_VER_DIST": 33.0,
                                      "GF_ACTION": 2})  # fmt: skip
    east = Geodesic.WGS84.Direct(45.0, 7.0, 90.0, 150.0)  # 150 m east of the centre, inside fleetctl's 200 m
    goal = Goal("goto", east["lat2"], east["lon2"])
    checks = px4_fence_checks(DEFAULT, fleet, goal)
    failed = [c for c in checks if c.status == "fail"]
    assert [(c.vehicle, c.name) for c in failed] == [("a2", "param GF_MAX_HOR_DIST")]
    # a2 stands 5 m west of the centre: 155 m from the goal, + 7.29 m, its place in the formation about it
    assert failed[0].detail == (
        "GF_MAX_HOR_DIST = 120 m: the goal and the vehicle's place in the formation about it are 162 m from its "
        "home, beyond PX4's fence: PX4 would hold it on the way; set GF_MAX_HOR_DIST = 217 m "
        "(`fleetctl params apply`) or choose a nearer goal"
    )
    assert by_name(px4_fence_checks(DEFAULT, fleet), "a2")["GF_MAX_HOR_DIST"].status == "warn"  # hover: tight only


def test_a_vehicle_without_a_position_cannot_have_its_horizontal_fence_judged():
    fleet = square_fleet(lambda vid: STOCK | {"GF_MAX_HOR_DIST": 217.0, "GF_MAX_VER_DIST": 33.0})
    lost = fleet["a3"]
    fleet["a3"] = replace(lost, status=replace(lost.status, telemetry=replace(lost.telemetry, lat_deg=math.nan)))
    checks = by_name(px4_fence_checks(DEFAULT, fleet), "a3")
    assert checks["GF_MAX_HOR_DIST"].status == "fail" and "no valid position" in checks["GF_MAX_HOR_DIST"].detail
    assert checks["GF_MAX_VER_DIST"].status == "pass"
    assert by_name(px4_fence_checks(DEFAULT, fleet), "a0")["GF_MAX_HOR_DIST"].status == "pass"  # centre of the 3


# --- what params apply plans ---------------------------------------------------------------------


def test_params_apply_plans_the_middle_of_the_band_and_leaves_a_value_inside_it():
    bands = px4_fence_bands(DEFAULT.safety, DEFAULT.mission, 7.07)
    plan = plan_fence_changes("a0", STOCK, bands, GfAction.HOLD)
    assert [(c.name, c.old, c.new, c.ok) for c in plan] == [
        ("GF_MAX_HOR_DIST", 0.0, 217.0, True),
        ("GF_MAX_VER_DIST", 0.0, 33.0, True),
        ("GF_ACTION", 2, None, True),
    ]
    inside = plan_fence_changes("a0", {"GF_MAX_HOR_DIST": 215.0, "GF_MAX_VER_DIST": 34.0, "GF_ACTION": 1}, bands,
                                GfAction.HOLD)  # fmt: skip
    assert [(c.name, c.new) for c in inside] == [("GF_MAX_HOR_DIST", None), ("GF_MAX_VER_DIST", None), ("GF_ACTION", 2)]
    armed = plan_fence_changes("a0", STOCK, bands, GfAction.HOLD, armed=True)
    assert [c.ok for c in armed] == [False, False, True] and armed[0].result.startswith("armed: not changed")
    lost = plan_fence_changes("a0", STOCK, None, GfAction.LAND)
    assert [(c.name, c.new, c.ok) for c in lost] == [
        ("GF_MAX_HOR_DIST", None, False),
        ("GF_MAX_VER_DIST", None, False),
        ("GF_ACTION", 5, True),
    ]
    assert lost[0].result == "no valid position: its home is unknown"


def test_fences_at_rest_take_the_centre_as_the_mean_of_the_homes():
    fences = fences_at_rest(DEFAULT.safety, DEFAULT.mission, np.array([[0.0, 0.0], [0.0, 30.0], [0.0, 15.0]]))
    assert [f.horizontal.fleetctl_m for f in fences] == [pytest.approx(215.0), pytest.approx(215.0), 200.0]


# --- the fleet file --------------------------------------------------------------------------------


def test_px4_fence_action_is_hold_or_land_and_anything_else_is_refused_naming_the_key():
    assert SafetyConfig().px4_fence_action == "hold"
    config = config_from_mapping(tomllib.loads('[safety]\npx4_fence_action = "land"\n'), "f.toml")
    assert config.safety.px4_fence_action == "land"
    with pytest.raises(ConfigError, match=r"f\.toml.*px4_fence_action.*'return'"):
        config_from_mapping(tomllib.loads('[safety]\npx4_fence_action = "return"\n'), "f.toml")


# --- PX4's own words ----------------------------------------------------------------------------


def test_px4_fence_violation_reads_px4_v1_15s_geofence_texts_and_names_the_limit():
    def said(text: str, t: float) -> StatusText:
        return StatusText(Severity.CRITICAL, text, t)

    altitude = said("Geofence violation: exceeding maximum altitude above Home", 12.0)
    distance = said("Geofence violation: exceeding maximum distance to Home\t", 13.5)  # PX4's events tab
    other = said("Failsafe activated: entering Hold for 5 seconds", 14.0)
    found = px4_fence_violation([altitude, other])
    assert found is not None and (found.limit, found.text) == (Px4FenceLimit.MAX_ALTITUDE, altitude)
    assert found.limit.value == "GF_MAX_VER_DIST"
    latest = px4_fence_violation([distance, altitude, other])  # any order: the latest counts
    assert latest is not None and latest.limit is Px4FenceLimit.MAX_DISTANCE and latest.text.stamp_s == 13.5
    polygon = px4_fence_violation([said("Geofence violation: approaching or outside geofence", 1.0)])
    assert polygon is not None and polygon.limit is Px4FenceLimit.GEOFENCE
    assert px4_fence_violation([other, said("Geofence violation for waypoint 3", 2.0)]) is None
    assert px4_fence_violation([]) is None


# --- against the emulator ------------------------------------------------------------------------


@pytest.fixture
def emulator():
    made: list[Emulator] = []

    def make(n: int) -> Emulator:
        fast = StartupModel(settle_s=0.3, first_arm_denied=False)
        emu = Emulator(n, free_base_port(n), startup=fast, autopilot=AutopilotParams(com_obl_rc_act=5)).start()
        made.append(emu)
        return emu

    yield make
    for emu in made:
        emu.stop()


async def test_preflight_refuses_a_goto_beyond_one_vehicles_px4_fence_naming_the_parameter(emulator):
    emu = emulator(2)
    apply_px4_fence(emu)
    emu.with_world(lambda fleet: emu.vehicles[1].params_extra.update(GF_MAX_HOR_DIST=60.0))  # set by someone else
    config = config_from_mapping(tomllib.loads(emulated_fleet_toml(2, emu.base_port)), "emulated.toml")
    north = Geodesic.WGS84.Direct(config.sim.origin_lat, config.sim.origin_lon, 0.0, 100.0)
    goal = Goal("goto", north["lat2"], north["lon2"])
    listen = PreflightConfig(listen_s=1.0, settle_s=1.0)
    checks, links = await preflight_fleet(config, "goto", time.monotonic, keep=True, preflight=listen, timeout_s=10,
                                          goal=goal)  # fmt: skip
    assert links is None  # refused: nothing is handed over to fly
    failed = [(c.vehicle, c.name) for c in checks if c.status == "fail"]
    assert failed == [("v1", "param GF_MAX_HOR_DIST")], [c for c in checks if c.status != "pass"]
    (v1,) = [c for c in checks if c.vehicle == "v1" and c.name == "param GF_MAX_HOR_DIST"]
    assert v1.detail.startswith("GF_MAX_HOR_DIST = 60 m: the goal and the vehicle's place in the formation")
    hover, kept = await preflight_fleet(config, "hover", time.monotonic, keep=True, preflight=listen, timeout_s=10)
    assert kept is not None  # the same fleet hovers: a tight fence only warns
    await kept.close()
    horizontal = [(c.vehicle, c.status) for c in hover if c.name == "param GF_MAX_HOR_DIST"]
    assert horizontal == [("v0", "pass"), ("v1", "warn")]


def test_fleetctl_goto_beyond_px4s_fence_is_refused_before_arming(emulator, tmp_path):
    emu = emulator(2)
    apply_px4_fence(emu)
    emu.with_world(lambda fleet: [v.params_extra.update(GF_MAX_HOR_DIST=60.0) for v in emu.vehicles])
    path = tmp_path / "fleet.toml"
    path.write_text(emulated_fleet_toml(2, emu.base_port) + "[preflight]\nlisten_s = 1.0\nsettle_s = 1.0\n")
    config = config_from_mapping(tomllib.loads(path.read_text()), str(path))
    north = Geodesic.WGS84.Direct(config.sim.origin_lat, config.sim.origin_lon, 0.0, 100.0)
    result = CliRunner(env={"COLUMNS": "200"}).invoke(
        app, ["goto", f"{north['lat2']:.7f}", f"{north['lon2']:.7f}", "-c", str(path), "--yes",
              "--log", str(tmp_path / "goto.jsonl")],  # fmt: skip
        prog_name="fleetctl",
    )
    assert result.exit_code == 1, result.output
    assert "preflight failed: not arming" in result.output and "GF_MAX_HOR_DIST" in result.output
    assert emu.with_world(lambda fleet: [ap.armed for ap in fleet.world.autopilots]) == [False, False]
    attempt = read_flight_log(tmp_path / "goto.jsonl")  # the refusal is recorded, with the checks that failed
    assert (attempt.header["refused"], attempt.header["goal"]["lat"], attempt.ticks) == (
        "preflight failed", pytest.approx(north["lat2"], abs=1e-7), [])
    failed = [e for e in attempt.events if e["kind"] == "preflight" and e["level"] == "error"]
    assert failed and all("GF_MAX_HOR_DIST" in e["text"] or "fence" in e["text"] for e in failed), failed
    assert attempt.events[-1]["text"].startswith("refused before arming (preflight failed): ")
