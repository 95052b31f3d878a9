"""The scenarios of thesis chapter 5.2 flown through the CLI; every number from the log's truth."""

import math

import numpy as np
import pytest

from fleetctl.analysis.arrays import flight_arrays
from fleetctl.control.yaw import desired_heading_deg, wrap_deg
from tests.shared_flights import SHARED_FLIGHTS, TRACK, broken_from, hover_from

pytestmark = SHARED_FLIGHTS

SIDE, DIAGONAL = 10.314, 14.586


def pair_distances(pos):
    i, j = np.triu_indices(pos.shape[1], 1)
    return np.sort(np.linalg.norm(pos[:, i, :2] - pos[:, j, :2], axis=-1), axis=1)


def last(arr, seconds=10.0):
    return arr.t_s >= arr.t_s[-1] - seconds


def tracking_error(arr):
    return np.linalg.norm(arr.pos_ned_m[:, :, :2].mean(axis=1) - arr.target_ned_m[:, :2], axis=1)


def after(arr, seconds):
    return arr.t_s - arr.t_s[0] >= seconds


@pytest.mark.parametrize("start", ["far", "line", "square"])
def test_hover_forms_the_equilibrium_square(fly, start):
    log = fly(*hover_from(start))
    arr = flight_arrays(log)
    assert arr.t_s[-1] - arr.t_s[0] == pytest.approx(60.0, abs=0.06)
    d = pair_distances(arr.pos_ned_m)[last(arr)]
    assert np.abs(d[:, :4] - SIDE).max() < 0.3
    assert np.abs(d[:, 4:] - DIAGONAL).max() < 0.4
    height = -arr.pos_ned_m[last(arr), :, 2]
    assert np.abs(height - 5.0).max() < 0.2
    whole = flight_arrays(log, phase=None)
    assert pair_distances(whole.pos_ned_m)[:, 0].min() > 2.0  # no pair ever closer than 2 m


def test_track_line_has_zero_steady_state_error(fly):
    arr = flight_arrays(fly(*TRACK["line"]))
    assert tracking_error(arr)[last(arr)].mean() < 0.1


def test_headings_converge_to_the_tracking_direction_on_the_line(fly):
    arr = flight_arrays(fly(*TRACK["line"]))
    steady = last(arr)
    desired = np.array([desired_heading_deg(v) for v in arr.track_ne_m_s[steady]])
    err = np.abs(wrap_deg(arr.heading_deg[steady] - desired[:, None]))
    assert err.mean() < 5.0
    # and to the body's own direction (the line runs north-east, 45 deg)
    assert np.abs(wrap_deg(arr.heading_deg[steady] - 45.0)).mean() < 3.0
    # they started far from it: random initial headings
    assert np.abs(wrap_deg(arr.heading_deg[0] - 45.0)).max() > 20.0


@pytest.mark.parametrize("start", ["square", "line"])
def test_track_broken_line_stays_within_one_metre(fly, start):
    arr = flight_arrays(fly(*broken_from(start)))
    assert tracking_error(arr)[after(arr, 15.0)].max() < 1.0


def test_track_random_stays_within_two_metres(fly):
    arr = flight_arrays(fly(*TRACK["random"]))
    assert tracking_error(arr)[after(arr, 15.0)].max() < 2.0


def test_track_circle_error_is_bounded(fly):
    arr = flight_arrays(fly(*TRACK["circle"]))
    err = tracking_error(arr)[after(arr, 15.0)]
    assert err.max() < 1.0  # small against the 14.6 m diagonal (thesis 5.2.5)
    assert err.mean() > 0.02  # and, without a derivative term, not zero


def test_goto_arrives_then_lands(fly):
    from fleetctl.geo import LocalFrame

    frame = LocalFrame(45.0628, 7.6621)
    lat, lon, _ = frame.to_geodetic(40.0, -30.0, 0.0)
    log = fly("goto", f"{float(lat):.7f}", f"{float(lon):.7f}")
    mission = [t for t in log.ticks if t["phase"] == "mission"]
    assert mission[-1]["goal_distance"] <= 1.0
    arr = flight_arrays(log)
    centre = arr.pos_ned_m[-1, :, :2].mean(axis=0)
    assert np.linalg.norm(centre - [40.0, -30.0]) < 1.2
    texts = [e["text"] for e in log.events]
    assert "mission ended (arrived); end action: land" in texts
    assert texts[-1] == "every vehicle landed and disarmed"
    assert all(not v["armed"] for v in log.ticks[-1]["vehicles"])


def test_the_flight_log_has_the_documented_shape(fly):
    log = fly(*TRACK["line"])
    h = log.header
    assert h["type"] == "header" and h["version"] == 1 and h["mode"] == "track" and h["backend"] == "sim"
    assert set(h["origin"]) == {"lat", "lon"} and h["config"]["swarm"]["a"] == 0.1
    tick = next(t for t in log.ticks if t["phase"] == "mission")
    assert {"t", "vehicles", "uwb", "track", "target_estimate", "truth", "loop"} <= set(tick)
    v = tick["vehicles"][0]
    assert {"id", "lat", "lon", "alt", "laser", "heading", "vn", "ve", "vd", "cmd"} <= set(v)
    assert set(v["cmd"]) == {"vn", "ve", "vd", "yaw"}
    assert len(tick["uwb"]["target"]) == 4 and all(len(p) == 3 for p in tick["uwb"]["pairs"])
    assert set(tick["truth"]["target"]) == {"n", "e", "d"} and len(tick["truth"]["vehicles"]) == 4
    assert set(tick["loop"]) == {"late_ms", "compute_ms"}
    # 20 Hz on the absolute schedule
    t = np.array([x["t"] for x in log.ticks])
    np.testing.assert_allclose(np.diff(t), 0.05, atol=1.5e-3)
    assert math.isclose(t[-1] - t[0], 0.05 * (len(t) - 1), abs_tol=1e-3)
