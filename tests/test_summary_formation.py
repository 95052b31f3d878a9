"""The summary of a formation that changed: judged on the vehicles still in it, against the
equilibrium of that many, the re-forming skipped; who left, when and why."""

import asyncio
import io
import json
import math
from dataclasses import replace

import numpy as np
import pytest
from rich.console import Console

from fleetctl.analysis.arrays import flight_arrays
from fleetctl.analysis.departures import DepartureReason, departures, reason_of
from fleetctl.analysis.flight_report import analyze
from fleetctl.analysis.formation_error import REFORM_S, judged_ticks
from fleetctl.analysis.metrics import SummaryWindows, summarize
from fleetctl.analysis.report_tables import metric_rows
from fleetctl.analysis.summary import summary_rows, summary_table
from fleetctl.config import default_config
from fleetctl.control.step import Goal
from fleetctl.drivers.sim import build_sim_fleet
from fleetctl.flight.mission import FleetHandle, FlightPlan, Mission
from fleetctl.flight.outcome import outcome_json, summary_fields
from fleetctl.flightlog import FlightLogWriter, read_flight_log
from fleetctl.formation_geometry import polygon_equilibrium_m
from fleetctl.geo import LocalFrame

SQUARE_SIDE_M, SQUARE_DIAGONAL_M, TRIANGLE_SIDE_M = 10.314, 14.586, 11.636  # eq. 4.10; the 3-gon


def fly_sim(path, leave_at_mission_s=None, duration_s=60.0):
    """Four simulated vehicles hovering in the square; with ``leave_at_mission_s``, v2's battery is
    empty from then on (the low-battery failsafe lands it, the others re-form without it)."""
    config = default_config()
    config = replace(config, sim=replace(config.sim, battery_drain_pct_s=0.0001))
    fleet = build_sim_fleet(config, "hover", "square", seed=5)
    box = {}

    def on_tick(record):
        if record["phase"] == "mission" and leave_at_mission_s is not None:
            box.setdefault("t0", record["t"])
            if record["t"] - box["t0"] >= leave_at_mission_s:
                fleet.world.airborne_s[2] = 1e6

    with FlightLogWriter(path) as log:
        handle = FleetHandle(fleet.vehicles, fleet.sensors, fleet.clock, "sim", truth=fleet.truth)
        asyncio.run(Mission(handle, config, FlightPlan(Goal("hover"), duration_s), log, on_tick=on_tick).run())
    return read_flight_log(path)


@pytest.fixture(scope="module")
def left_at_20(tmp_path_factory):
    return fly_sim(tmp_path_factory.mktemp("leave") / "flight.jsonl", leave_at_mission_s=20.0)


def rendered(table) -> str:
    console = Console(file=io.StringIO(), width=200, highlight=False)
    console.print(table)
    return console.file.getvalue()


def test_three_left_of_four_are_judged_against_the_triangle_and_the_one_that_left_is_named(left_at_20):
    s = summarize(left_at_20)
    # judged against the square, as before, the same flight gave worst 2.955 m, altitude 5.000 m
    assert s.distance_error_max_m < 0.05  # measured 0.017 m
    assert s.distance_error_mean_m < 0.01  # measured 0.005 m
    assert s.altitude_error_max_m < 0.05  # measured 0.008 m (v2, landed, is not counted)
    assert TRIANGLE_SIDE_M - 0.05 < s.side_range_m[0] <= s.side_range_m[1] < TRIANGLE_SIDE_M + 0.05
    (stretch,) = s.formation_stretches
    assert stretch.vehicles == ("v0", "v1", "v3")
    np.testing.assert_allclose(stretch.expected_distances_m, [TRIANGLE_SIDE_M] * 3, atol=1e-3)
    assert (stretch.start_s, stretch.end_s) == (50.0, 60.0)
    (d,) = s.departures
    assert (d.vehicle, d.reason, d.phase) == ("v2", DepartureReason.LOW_BATTERY, "mission")
    assert d.mission_t_s == pytest.approx(20.05, abs=0.06)  # its first tick out of the formation
    assert d.event_text.startswith("battery 0 % below 25 %: landing it")
    assert s.formation_changed

    text = rendered(summary_table(s, "summary"))
    assert "v2 left the formation" in text and "at 20.1 s: low battery" in text
    assert "equilibrium side / diagonal (3 vehicles)" in text and "11.636 m / 11.636 m" in text
    assert ("v0, v1, v3 (3 vehicles) 50.0 .. 60.0 s; 10 s after each change (re-forming) and 1 s before it "
            "not judged") in text


def test_the_json_summary_names_the_vehicle_that_left_and_the_stretch_judged(left_at_20):
    fields = json.loads(outcome_json({"summary": summary_fields(summarize(left_at_20))}))["summary"]
    (d,) = fields["departures"]
    assert (d["vehicle"], d["reason"], d["phase"]) == ("v2", "low battery", "mission")
    assert d["mission_t_s"] == pytest.approx(20.05, abs=0.06)
    assert fields["formation_stretches"][0]["vehicles"] == ["v0", "v1", "v3"]
    assert fields["reform_s"] == REFORM_S
    assert fields["distance_error_max_m"] < 0.05


def test_the_report_judges_the_triangle_pair_by_pair(left_at_20):
    report = analyze(left_at_20)
    rows = dict(metric_rows(report))
    assert rows["v2 left the formation"] == "at 20.1 s: low battery"
    assert rows["equilibrium side / diagonal (3 vehicles)"] == "11.636 m / 11.636 m"
    assert [(p.a, p.b, p.role) for p in report.pairs] == [("v0", "v1", "side"), ("v0", "v3", "side"),
                                                         ("v1", "v3", "side")]
    assert all(abs(p.expected_m - TRIANGLE_SIDE_M) < 1e-3 and p.worst_error_m < 0.05 for p in report.pairs)


def old_formation_numbers(log, expected, window_s=10.0):
    """The summary's formation numbers as they were computed before a formation could change:
    every pair against ``expected`` (the N-gon's), every vehicle's altitude, over the last ``window_s``."""
    arr = flight_arrays(log)
    steady = arr.t_s >= arr.t_s[-1] - window_s
    i, j = np.triu_indices(4, 1)
    pair = np.linalg.norm(arr.pos_ned_m[:, i, :2] - arr.pos_ned_m[:, j, :2], axis=-1)
    err = np.abs(np.sort(pair, axis=1) - expected)
    sides = np.sort(pair, axis=1)[:, :4]
    height = -arr.pos_ned_m[:, :, 2]
    return {
        "distance_error_mean_m": float(err[steady].mean()),
        "distance_error_max_m": float(err[steady].max()),
        "side_range_m": (float(sides[steady].min()), float(sides[steady].max())),
        "altitude_error_max_m": float(np.abs(height[steady] - 5.0).max()),
        "altitude_error_mean_m": float(np.abs(height[steady] - 5.0).mean()),
    }


def test_a_flight_where_nobody_leaves_gives_exactly_the_numbers_it_gave_before(tmp_path):
    log = fly_sim(tmp_path / "steady.jsonl", duration_s=30.0)
    s = summarize(log)
    np.testing.assert_allclose(s.expected_distances_m, [SQUARE_SIDE_M] * 4 + [SQUARE_DIAGONAL_M] * 2, atol=1e-3)
    for name, before in old_formation_numbers(log, s.expected_distances_m).items():
        assert getattr(s, name) == before, name  # exactly: the same ticks, pairs and equilibrium
    assert s.distance_error_max_m < 0.05 and not s.departures and not s.formation_changed
    rows = dict(summary_rows(s))
    assert rows["equilibrium side / diagonal (eq. 4.10)"] == f"{SQUARE_SIDE_M:.3f} m / {SQUARE_DIAGONAL_M:.3f} m"
    assert not any("left the formation" in name or name.startswith("formation judged") for name in rows)


# --- a synthetic log: the square, one leaves inside the steady window, the triangle ------------

MISSION_T0_S, LEAVE_S, REFORMED_S, END_S, RATE_HZ = 2.0, 55.0, 58.0, 80.0, 20.0


def slots_ne_m(n):
    _, radius = polygon_equilibrium_m(n, 0.1, 1.5, 50.0)
    angle = 2 * np.pi * np.arange(n) / n
    return radius * np.column_stack([np.cos(angle), np.sin(angle)])


def write_changing_log(path, events):
    """Ticks at 20 Hz: climb for 2 s, then 80 s of mission in which the four sit exactly in the
    square until mission time 55 s; then v2 is out (on the ground, where it was) and v0, v1, v3 move
    in a straight line to the triangle, where they sit exactly from 58 s on."""
    config = default_config()
    frame = LocalFrame(config.sim.origin_lat, config.sim.origin_lon)
    square, triangle = slots_ne_m(4), slots_ne_m(3)
    with FlightLogWriter(path) as log:
        log.header(mode="hover", backend="sim", config=config.as_dict(),
                   origin={"lat": config.sim.origin_lat, "lon": config.sim.origin_lon},
                   vehicles=["v0", "v1", "v2", "v3"])
        for k in range(int((MISSION_T0_S + END_S) * RATE_HZ) + 1):
            t = k / RATE_HZ
            m = t - MISSION_T0_S
            ne, down = square.copy(), np.full(4, -5.0)
            active = [True] * 4
            if m >= LEAVE_S:
                w = min(1.0, (m - LEAVE_S) / (REFORMED_S - LEAVE_S))
                ne[[0, 1, 3]] = (1 - w) * square[[0, 1, 3]] + w * triangle
                down[2], active[2] = 0.0, False
            lat, lon, _ = frame.to_geodetic(ne[:, 0], ne[:, 1], down)
            log.tick({
                "t": round(t, 3), "phase": "climb" if t < MISSION_T0_S else "mission",
                "vehicles": [{"id": f"v{i}", "lat": float(lat[i]), "lon": float(lon[i]), "alt": float(-down[i]),
                              "laser": float(-down[i]), "heading": 0.0, "vn": 0.0, "ve": 0.0, "vd": 0.0,
                              "cmd": None} for i in range(4)],
                "active": active,
                "truth": {"vehicles": [{"n": float(ne[i, 0]), "e": float(ne[i, 1]), "d": float(down[i])}
                                       for i in range(4)], "target": None},
                "loop": {"late_ms": 0.0, "compute_ms": 0.1},
            })
        for event in events:
            log.event(event)
    return read_flight_log(path)


NO_FIX = {"t": MISSION_T0_S + LEAVE_S - 0.05, "level": "error", "vehicle": "v2", "kind": "no_position",
          "text": "GNSS position invalid: left the formation"}


def test_a_change_inside_the_steady_window_judges_each_stretch_against_its_own_equilibrium(tmp_path):
    log = write_changing_log(tmp_path / "changing.jsonl", [NO_FIX])
    s = summarize(log, SummaryWindows(window_s=30.0))  # the steady window: its last third, 53.4 .. 80 s
    square, triangle = s.formation_stretches
    # not the [safety] link_timeout_s (1 s) before the change: the log may hold a stale position then
    assert (square.vehicles, square.start_s, square.end_s) == (("v0", "v1", "v2", "v3"), 53.4, 53.95)
    np.testing.assert_allclose(square.expected_distances_m, [SQUARE_SIDE_M] * 4 + [SQUARE_DIAGONAL_M] * 2, atol=1e-3)
    assert (triangle.vehicles, triangle.start_s, triangle.end_s) == (("v0", "v1", "v3"), LEAVE_S + REFORM_S, 80.0)
    np.testing.assert_allclose(triangle.expected_distances_m, [TRIANGLE_SIDE_M] * 3, atol=1e-3)
    assert s.distance_error_max_m < 1e-6 and s.altitude_error_max_m < 1e-6  # both stretches at rest
    assert max(square.distance_error_max_m, triangle.distance_error_max_m) < 1e-6
    (d,) = s.departures
    assert (d.vehicle, d.mission_t_s, d.reason) == ("v2", LEAVE_S, DepartureReason.NO_POSITION)
    assert d.event_text == NO_FIX["text"]
    assert ("v2 left the formation", "at 55.0 s: no position") in summary_rows(s)
    # the transient, if judged, is metres off either equilibrium
    short = summarize(log, SummaryWindows(window_s=30.0, reform_s=2.0))
    assert short.formation_stretches[1].start_s == LEAVE_S + 2.0
    assert short.distance_error_max_m > 0.1


def test_a_formation_still_re_forming_at_the_end_has_no_pair_error_and_says_why(tmp_path):
    log = write_changing_log(tmp_path / "changing.jsonl", [NO_FIX])
    s = summarize(log, SummaryWindows(window_s=30.0, reform_s=40.0))  # nothing of the triangle is judged
    assert [st.vehicles for st in s.formation_stretches] == [("v0", "v1", "v2", "v3")]
    # the mission cut at 62 s, its last 5 s all in the 10 s after v2 left
    cut = replace(log, ticks=[t for t in log.ticks if t["t"] <= MISSION_T0_S + 62.0])
    late = summarize(cut, SummaryWindows(window_s=5.0))
    assert late.formation_stretches == () and math.isnan(late.distance_error_max_m)
    rows = dict(summary_rows(late))
    assert rows["pair distance error, last 5 s"].startswith("- (no tick of the steady state with two vehicles")
    assert rows["sides, last 5 s"] == "-" and rows["altitude error, last 5 s"] == "mean -, max -"
    assert rows["v2 left the formation"] == "at 55.0 s: no position"


def test_why_a_vehicle_left_is_read_from_the_event_that_released_it(tmp_path):
    log = write_changing_log(tmp_path / "changing.jsonl", [
        {"t": 10.0, "level": "warning", "vehicle": "v2", "text": "link lost; last seen offboard, 5.0 m high"},
        {"t": MISSION_T0_S + LEAVE_S, "level": "error", "vehicle": "v1", "text": "link lost (no telemetry for 1 s)"},
        {"t": MISSION_T0_S + LEAVE_S - 0.05, "level": "warning", "vehicle": "v2", "kind": "geofence",
         "text": "outside the geofence (40 m from the start, 5.0 m high): every vehicle holds; then land"},
        {"t": MISSION_T0_S + LEAVE_S - 0.05, "level": "error", "vehicle": "v2",
         "text": "battery 20 % below 25 %: landing it; fleet: re-form without it"},
    ])
    (d,) = departures(log, ["v0", "v1", "v2", "v3"], MISSION_T0_S)
    # not v1's link (another vehicle), not v2's old event (45 s before), not the geofence (a known
    # reason first; an unknown kind only when nothing else says why)
    assert (d.reason, d.event_t_s) == (DepartureReason.LOW_BATTERY, MISSION_T0_S + LEAVE_S - 0.05)
    distrust = {"t": MISSION_T0_S + LEAVE_S - 0.05, "level": "warning", "vehicle": "v2", "kind": "laser_distrusted",
                "text": "laser 3.1 m against PX4's 5.0 m: distrusted"}
    lost = {"t": MISSION_T0_S + LEAVE_S - 0.1, "level": "error", "vehicle": "v2", "kind": "link_lost",
            "text": "link lost (no telemetry for 1 s): left the formation; fleet: hold"}
    (released,) = departures(replace(log, events=[lost, distrust]), ["v0", "v1", "v2", "v3"], MISSION_T0_S)
    assert released.reason is DepartureReason.LINK_LOST  # the failsafe (an error), not the later warning
    quiet = departures(replace(log, events=[]), ["v0", "v1", "v2", "v3"], MISSION_T0_S)
    assert [(q.vehicle, q.reason, q.event_text) for q in quiet] == [("v2", DepartureReason.NOT_LOGGED, "")]
    no_fix = replace(log, events=[], ticks=[{**t, "vehicles": [{**v, "lat": None} if i == 2 and not t["active"][2]
                                                                else v for i, v in enumerate(t["vehicles"])]}
                                            for t in log.ticks])
    (unsaid,) = departures(no_fix, ["v0", "v1", "v2", "v3"], MISSION_T0_S)
    assert (unsaid.reason, unsaid.event_text) == (DepartureReason.NO_POSITION, "")  # its position null
    new_kind = {"t": MISSION_T0_S + LEAVE_S, "vehicle": "v2", "kind": "gnss_jammed", "text": "GNSS jammed: out"}
    (other,) = departures(replace(log, events=[new_kind]), ["v0", "v1", "v2", "v3"], MISSION_T0_S)
    assert (other.reason, other.event_text) == (DepartureReason.OTHER, "GNSS jammed: out")
    assert dict(summary_rows(replace(summarize(log), departures=(other,))))["v2 left the formation"] == (
        "at 55.0 s: GNSS jammed: out")


@pytest.mark.parametrize(("event", "reason"), [
    ({"text": "link lost (no telemetry for 1 s): left the formation; fleet: hold"}, DepartureReason.LINK_LOST),
    ({"text": "left offboard (now hold): released, the others hold"}, DepartureReason.LEFT_OFFBOARD),
    ({"text": "battery 0 % below 25 %: landing it; fleet: re-form without it"}, DepartureReason.LOW_BATTERY),
    ({"kind": "link_lost", "text": "anything"}, DepartureReason.LINK_LOST),
    ({"kind": "mode_change", "text": "anything"}, DepartureReason.LEFT_OFFBOARD),
    ({"kind": "low_battery", "text": "anything"}, DepartureReason.LOW_BATTERY),
    ({"kind": "no_position", "text": "anything"}, DepartureReason.NO_POSITION),
    ({"kind": "laser_distrusted", "text": "anything"}, DepartureReason.LASER_DISTRUSTED),
    ({"kind": "ground_contact", "text": "anything"}, DepartureReason.ON_GROUND),
    ({"kind": "below_floor", "text": "0.80 m high by the lower of its laser and PX4's altitude"},
     DepartureReason.BELOW_FLOOR),
    ({"text": "0.80 m high by the lower of its laser and PX4's altitude"}, None),
    ({"kind": "something_new", "text": "anything"}, DepartureReason.OTHER),
    ({"text": "PX4: Landing detected"}, None),
    ({"text": "laser readings back"}, None),
])
def test_the_reason_table_maps_kinds_and_failsafe_texts(event, reason):
    assert reason_of(event) is reason


def test_a_change_restarts_the_re_forming_transient():
    t = np.arange(0.0, 30.0, 0.5)
    judged = judged_ticks(t, np.array([5.0, 12.0]), 10.0)
    assert t[~judged].min() == 5.0 and t[~judged].max() == 21.5  # 5 .. 22 s: the second change restarted it
    assert judged_ticks(t, np.array([]), 10.0).all()
    before = judged_ticks(t, np.array([5.0, 12.0]), 3.0, before_s=1.0)
    # [4, 5) before the first, [5, 8) after it, [11, 12) before the second, [12, 15) after it
    assert list(t[~before]) == [4.0, 4.5, 5.0, 5.5, 6.0, 6.5, 7.0, 7.5, 11.0, 11.5, 12.0, 12.5, 13.0, 13.5, 14.0, 14.5]
