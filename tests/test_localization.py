"""The reference body's position from UWB ranges: multilateration (thesis eq. 3.1-3.4), outlier
gating, the constant-velocity filter, and its accuracy over simulated flights.

Over 300 lines: one estimator, from the multilateration to its accuracy in flight, sharing the range helpers.
"""

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from numpy.typing import NDArray

from fleetctl.analysis.arrays import flight_arrays
from fleetctl.analysis.target_estimates import localization_error_m, target_track
from fleetctl.estimation import multilateration
from fleetctl.estimation.localization import LocalizerParams, LocalizerState, estimate_record, estimate_target
from fleetctl.estimation.multilateration import multilaterate
from fleetctl.geo import LocalFrame
from tests.shared_flights import SHARED_FLIGHTS, TRACK

# the equilibrium square of table 5.1 (side 10.314 m) at h_des = 5 m, centred on (2, -1)
HALF = 10.314 / 2
SQUARE = np.array([[HALF, HALF], [-HALF, HALF], [-HALF, -HALF], [HALF, -HALF]]) + [2.0, -1.0]
HEIGHTS = np.array([5.0, 5.1, 4.9, 5.05])
P = LocalizerParams()


def ranges_to(body_ne, anchors=SQUARE, heights=HEIGHTS, body_alt=0.0):
    horizontal = np.linalg.norm(anchors - np.asarray(body_ne), axis=1)
    return np.hypot(horizontal, heights - body_alt)


def test_exact_ranges_give_the_body_exactly():
    body = np.array([3.5, -2.25])
    fix = multilaterate(SQUARE, HEIGHTS, ranges_to(body), P)
    assert fix is not None
    np.testing.assert_allclose(fix.pos_ne_m, body, atol=1e-9)
    assert fix.rejected == () and fix.used.all() and fix.chi2 < 1e-12
    # a body north-east of the centre comes out north-east: (north, east), not (x, y)
    est, state = estimate_target(LocalizerState(), SQUARE, HEIGHTS, ranges_to(body), 0.0, P)
    assert est is not None and state.started
    assert (est.north_m, est.east_m) == pytest.approx((3.5, -2.25), abs=1e-9)
    assert (est.vn_m_s, est.ve_m_s) == (0.0, 0.0) and est.ranges_used == 4 and est.fix_accepted
    # sigma: range_sigma_m times the geometry's dilution, sqrt of the largest eigenvalue of (J^T J)^-1
    diff = body - SQUARE
    jac = diff / ranges_to(body)[:, None]
    expected = 0.1 * math.sqrt(np.linalg.eigvalsh(np.linalg.inv(jac.T @ jac))[-1])
    assert est.sigma_m == pytest.approx(expected, rel=1e-9)
    assert est.sigma_m == pytest.approx(0.0875, abs=1e-4)


def test_a_body_above_the_ground_uses_the_configured_altitude():
    body = np.array([-1.0, 4.0])
    ranges = ranges_to(body, body_alt=1.5)
    up = LocalizerParams(target_altitude_m=1.5)
    est, _ = estimate_target(LocalizerState(), SQUARE, HEIGHTS, ranges, 0.0, up)
    assert (est.north_m, est.east_m) == pytest.approx((-1.0, 4.0), abs=1e-9)
    # assuming it on the ground instead is wrong by decimetres, and the residuals say so
    fix = multilaterate(SQUARE, HEIGHTS, ranges, P)
    assert fix is None or np.linalg.norm(fix.pos_ne_m - body) > 0.05


@settings(max_examples=60, deadline=None)
@given(
    anchors=st.lists(st.tuples(st.floats(-30, 30), st.floats(-30, 30)), min_size=3, max_size=8),
    body=st.tuples(st.floats(-20, 20), st.floats(-20, 20)),
    height=st.floats(1.0, 20.0),
)
def test_any_well_conditioned_layout_recovers_the_body(anchors, body, height):
    a = np.array(anchors)
    h = np.full(len(a), height)
    fix = multilaterate(a, h, ranges_to(body, a, h), LocalizerParams(max_hdop=math.inf))
    if fix is None or fix.hdop > 20:  # collinear or nearly so: nothing to recover
        return
    np.testing.assert_allclose(fix.pos_ne_m, body, atol=1e-5)


def test_collinear_anchors_give_no_fix():
    row = np.array([[-3.0, x] for x in (-6.0, -2.0, 2.0, 6.0)])
    assert multilaterate(row, np.full(4, 5.0), ranges_to([0.0, 0.0], row, np.full(4, 5.0)), P) is None
    est, state = estimate_target(LocalizerState(), row, np.full(4, 5.0), ranges_to([0.0, 0.0], row), 0.0, P)
    assert est is None and not state.started


def test_fewer_than_three_ranges_give_no_fix():
    ranges = ranges_to([0.0, 0.0])
    ranges[[1, 3]] = np.nan
    assert multilaterate(SQUARE, HEIGHTS, ranges, P) is None
    est, state = estimate_target(LocalizerState(), SQUARE, HEIGHTS, ranges, 0.0, P)
    assert est is None and not state.started
    # a lost GNSS fix counts as a missing range
    anchors = SQUARE.copy()
    anchors[0] = np.nan
    ranges = ranges_to([0.0, 0.0])
    ranges[1] = np.nan
    assert multilaterate(anchors, HEIGHTS, ranges, P) is None


def test_noisy_fixes_scatter_as_their_covariance_says():
    rng = np.random.default_rng(7)
    sigma = 0.05
    params = LocalizerParams(range_sigma_m=sigma)
    body = np.array([1.0, 1.5])
    fixes, covs = [], []
    for _ in range(2000):
        fix = multilaterate(SQUARE, HEIGHTS, ranges_to(body) + rng.normal(0, sigma, 4), params)
        assert fix is not None
        fixes.append(fix.pos_ne_m)
        covs.append(fix.cov_ne_m2)
    err = np.array(fixes) - body
    assert np.abs(err.mean(axis=0)).max() < 0.005  # unbiased
    np.testing.assert_allclose(np.cov(err.T), np.mean(covs, axis=0), rtol=0.15, atol=2e-5)
    assert 0.05 < np.sqrt(np.mean(np.sum(err**2, axis=1))) < 0.1  # about 0.087 m for this square


def test_the_filter_follows_a_moving_body_and_estimates_its_velocity():
    rng = np.random.default_rng(3)
    state, velocity = LocalizerState(), np.array([1.0, -0.5])
    errors, velocities = [], []
    for k in range(600):  # 30 s at 20 Hz; the anchors fly along with the body
        t = 0.05 * k
        body = np.array([-1.0, 2.0]) + velocity * t
        anchors = SQUARE + velocity * t + rng.normal(0, 0.05, SQUARE.shape)
        heights = HEIGHTS + rng.normal(0, 0.02, 4)
        est, state = estimate_target(state, anchors, heights, ranges_to(body, SQUARE + velocity * t) +
                                     rng.normal(0, 0.05, 4), t, P)
        errors.append(math.hypot(est.north_m - body[0], est.east_m - body[1]))
        velocities.append((est.vn_m_s, est.ve_m_s))
    assert np.mean(errors[200:]) < 0.06  # each raw fix is off by about 0.1 m (ranges and GNSS)
    v = np.array(velocities[200:])
    np.testing.assert_allclose(v.mean(axis=0), [1.0, -0.5], atol=0.03)
    assert np.sqrt(np.mean(np.sum((v - [1.0, -0.5]) ** 2, axis=1))) < 0.15
    assert 0.02 < est.sigma_m < 0.1


def test_a_long_range_is_gated_and_the_fix_made_of_the_rest():
    body = np.array([0.5, -3.0])
    ranges = ranges_to(body)
    ranges[2] += 0.8  # non-line-of-sight: biased long
    fix = multilaterate(SQUARE, HEIGHTS, ranges, P)
    assert fix is not None and fix.rejected == (2,) and list(fix.used) == [True, True, False, True]
    np.testing.assert_allclose(fix.pos_ne_m, body, atol=1e-9)
    # without the gate the same ranges put the body 0.5 m off
    ungated = multilaterate(SQUARE, HEIGHTS, ranges, LocalizerParams(gate_false_alarm=1e-300))
    assert np.linalg.norm(ungated.pos_ne_m - body) > 0.3
    est, _ = estimate_target(LocalizerState(), SQUARE, HEIGHTS, ranges, 0.0, P)
    assert est.rejected == (2,) and est.ranges_used == 3
    assert math.hypot(est.north_m - body[0], est.east_m - body[1]) < 1e-9


def test_many_long_ranges_are_gated_one_solve_each(monkeypatch):
    # A fleet of 48 around the body, 12 of its ranges long (stale or non-line-of-sight). Above
    # TRIAL_REMOVAL_MAX ranges the largest residual goes: one solve per rejection, not one per
    # remaining range (trying every removal: 523 solves).
    rng = np.random.default_rng(4)
    angle = np.linspace(0.0, 2.0 * np.pi, 48, endpoint=False)
    anchors = np.c_[30.0 * np.cos(angle), 30.0 * np.sin(angle)] + rng.normal(0.0, 3.0, (48, 2))
    heights = np.full(48, 5.0)
    body = np.array([1.5, -2.0])
    ranges = ranges_to(body, anchors, heights) + rng.normal(0.0, 0.05, 48)
    long = rng.choice(48, 12, replace=False)
    ranges[long] += rng.uniform(0.6, 1.5, 12)
    solves = []
    real_solve = multilateration._solve
    monkeypatch.setattr(multilateration, "_solve", lambda *a: solves.append(1) or real_solve(*a))
    fix = multilaterate(anchors, heights, ranges, P)
    assert fix is not None and sorted(fix.rejected) == sorted(long.tolist())
    assert np.linalg.norm(fix.pos_ne_m - body) < 0.05
    assert len(solves) == 13


@pytest.mark.parametrize("m", [9, 16, 32])
def test_above_the_trial_limit_the_largest_residual_drops_what_trying_every_removal_would(m, monkeypatch):
    # The shortcut must choose as the exact search does: the same ranges rejected, the same fix.
    rng = np.random.default_rng(m)
    chosen = []
    for _ in range(50):
        angle = rng.uniform(0.0, 2.0 * np.pi, m)
        anchors = np.c_[np.cos(angle), np.sin(angle)] * rng.uniform(5.0, 15.0, (m, 1))
        heights = np.full(m, 5.0)
        body = rng.uniform(-2.0, 2.0, 2)
        ranges = ranges_to(body, anchors, heights) + rng.normal(0.0, 0.07, m)
        long = rng.choice(m, rng.integers(1, m // 4 + 1), replace=False)
        ranges[long] += rng.uniform(0.3, 1.5, len(long))
        fixes = []
        for limit in (multilateration.TRIAL_REMOVAL_MAX, m):  # m: try every removal at every size
            monkeypatch.setattr(multilateration, "TRIAL_REMOVAL_MAX", limit)
            fixes.append(multilaterate(anchors, heights, ranges, P, body))
        shortcut, exact = fixes
        monkeypatch.undo()
        assert shortcut is not None and exact is not None
        chosen.append(sorted(shortcut.rejected) == sorted(exact.rejected))
        if chosen[-1]:
            np.testing.assert_allclose(shortcut.pos_ne_m, exact.pos_ne_m, atol=1e-9)
    assert sum(chosen) >= 49


def test_with_three_ranges_an_inconsistent_fix_is_dropped_and_the_filter_coasts():
    body = np.array([0.0, 0.0])
    state = LocalizerState()
    for k in range(20):
        _, state = estimate_target(state, SQUARE, HEIGHTS, ranges_to(body), 0.05 * k, P)
    ranges = ranges_to(body)
    ranges[3] = np.nan
    ranges[0] += 1.0
    assert multilaterate(SQUARE, HEIGHTS, ranges, P) is None
    est, state = estimate_target(state, SQUARE, HEIGHTS, ranges, 1.0, P)
    assert est is not None and not est.fix_accepted and est.ranges_used == 0
    assert math.hypot(est.north_m, est.east_m) < 1e-6  # the prediction, not the bad fix


def test_a_jump_is_gated_then_accepted_after_max_rejections():
    state = LocalizerState()
    for k in range(40):
        _, state = estimate_target(state, SQUARE, HEIGHTS, ranges_to([0.0, 0.0]), 0.05 * k, P)
    accepted = []
    for k in range(40, 40 + P.max_rejections):
        est, state = estimate_target(state, SQUARE, HEIGHTS, ranges_to([3.0, 0.0]), 0.05 * k, P)
        accepted.append(est.fix_accepted)
    assert accepted == [False] * (P.max_rejections - 1) + [True]  # re-seeded from the fix
    assert est.north_m == pytest.approx(3.0, abs=1e-9)


def test_without_fixes_the_estimate_ends_after_max_coast():
    state = LocalizerState()
    for k in range(20):
        _, state = estimate_target(state, SQUARE, HEIGHTS, ranges_to([1.0, 0.0]), 0.05 * k, P)
    stale = np.full(4, np.nan)
    est, state = estimate_target(state, SQUARE, HEIGHTS, stale, 0.95 + 1.0, P)
    assert est is not None and not est.fix_accepted and est.sigma_m > 0.05  # coasting: less sure
    est, state = estimate_target(state, SQUARE, HEIGHTS, stale, 0.95 + P.max_coast_s + 0.05, P)
    assert est is None and not state.started


def test_the_log_record_round_trips_through_the_local_frame():
    frame = LocalFrame(45.0628, 7.6621)
    est, _ = estimate_target(LocalizerState(), SQUARE, HEIGHTS, ranges_to([12.0, -7.5]), 0.0, P)
    record = estimate_record(est, frame)
    assert set(record) == {"lat", "lon", "sigma_m", "vn", "ve", "imm_vn", "imm_ve", "manoeuvre"}
    assert (record["imm_vn"], record["imm_ve"], record["manoeuvre"]) == (0.0, 0.0, 0.5)  # the IMM seeded at rest
    back = frame.to_ned(record["lat"], record["lon"])
    assert back[:2] == pytest.approx([12.0, -7.5], abs=2e-3)  # 1e-8 deg is about 1 mm
    assert estimate_record(None, frame) is None


@SHARED_FLIGHTS
@pytest.mark.parametrize("flight", list(TRACK))
def test_in_the_simulator_the_estimate_is_within_half_a_metre_95_percent_of_the_time(fly, flight):
    """The estimate the mission logs or, while it logs none, the same estimator run over the
    log's GNSS, lasers and ranges tick by tick."""
    log = fly(*TRACK[flight])
    arr = flight_arrays(log)
    track = target_track(log)
    err = localization_error_m(arr, track)
    late = arr.t_s - arr.t_s[0] >= 20.0
    within = np.nan_to_num(err[late], nan=np.inf) <= 0.5  # no estimate counts as a miss
    assert within.mean() >= 0.95
    assert np.nanmax(err[late]) < 0.5 and np.nanmean(err[late]) < 0.1
    # the uncertainty it reports is honest: errors over sigma have an RMS near 1
    z = err[late] / track.sigma_m[late]
    assert 0.5 < np.sqrt(np.nanmean(z**2)) < 1.5


def _follow(velocity_of, seed: int, ticks: int, start=(0.0, 0.0), params=P):  # noqa: ANN001, ANN202
    """Per tick: (the body's true velocity, the estimate, the localizer's state), for a body that
    starts at ``start`` and moves at ``velocity_of(t, rng)`` from the second tick; the anchors fly
    along, GNSS, lasers and ranges noisy."""
    rng = np.random.default_rng(seed)
    state, pos, out = LocalizerState(), np.array(start, float), []
    for k in range(ticks):
        t = 0.05 * k
        v = velocity_of(t, rng)
        pos = pos + (0.05 * v if k else 0.0)
        anchors = SQUARE + pos + rng.normal(0, 0.05, SQUARE.shape)
        ranges = ranges_to(pos, SQUARE + pos) + rng.normal(0, 0.05, 4)
        est, state = estimate_target(state, anchors, HEIGHTS + rng.normal(0, 0.02, 4), ranges, t, params)
        assert est is not None
        out.append((v, est, state))
    return out


def test_the_imm_velocity_is_smooth_on_a_line_and_turns_with_the_body():
    """The feed-forward tracker's velocity (estimation/manoeuvre.py): on a straight line its error
    is a tenth of the constant-velocity filter's; at a 90 deg turn its manoeuvre model takes over
    within a quarter of a second and hands back within two seconds."""

    def north_then_east(t: float, rng: np.random.Generator) -> NDArray[np.float64]:  # 20 s north at 1 m/s, then east
        return np.array([1.0, 0.0] if t < 20 else [0.0, 1.0])

    ticks = _follow(north_then_east, seed=3, ticks=500, start=(-1.0, 2.0))
    r = np.array([(*est.ff_vel_ne_m_s, est.vn_m_s, est.ve_m_s, est.manoeuvre_prob) for _, est, _ in ticks])
    line = r[200:400]  # 10-20 s
    imm_rms = np.sqrt(np.mean(np.sum((line[:, :2] - [1.0, 0.0]) ** 2, axis=1)))
    kf_rms = np.sqrt(np.mean(np.sum((line[:, 2:4] - [1.0, 0.0]) ** 2, axis=1)))
    assert imm_rms < 0.02 and imm_rms < kf_rms / 5  # 0.0047 against 0.136 m/s (the velocity IMM)
    assert line[:, 4].max() < 0.1  # the quiet model holds
    assert r[405, 4] > 0.9  # 0.25 s after the turn: manoeuvring
    assert r[440, 4] < 0.5  # 2 s after: quiet again,
    np.testing.assert_allclose(r[440, :2], [0.0, 1.0], atol=0.15)  # on the new course


def test_the_velocity_imms_steady_model_smooths_a_line_and_leaves_a_steady_turn_alone():
    """The third model (estimation/manoeuvre.py: constant acceleration with a jerk of 0.0002 m/s^3):
    on a straight line the fed-forward velocity's error falls by two thirds (0.0042 against 0.0120
    m/s, seed 3); on the 10 m circle it is no worse (0.0461 against 0.0464: the quiet model carries
    the turn)."""
    from dataclasses import replace

    from fleetctl.estimation.manoeuvre import FEEDFORWARD_VELOCITY

    assert FEEDFORWARD_VELOCITY.steady_jerk_m_s3 == 0.0002
    two_models = replace(P, feedforward=replace(FEEDFORWARD_VELOCITY, steady_jerk_m_s3=None))

    def error_rms(velocity_of, params):  # noqa: ANN001, ANN202
        rows = np.array([(*est.ff_vel_ne_m_s, *v) for v, est, _ in _follow(velocity_of, 3, 800, params=params)])[200:]
        return float(np.sqrt(np.mean(np.sum((rows[:, :2] - rows[:, 2:]) ** 2, axis=1))))

    def north(t, rng):  # noqa: ANN001, ANN202
        return np.array([1.0, 0.0])

    def circle(t, rng):  # noqa: ANN001, ANN202
        return np.array([-np.sin(0.1 * t), np.cos(0.1 * t)])

    assert error_rms(north, P) < 0.5 * error_rms(north, two_models)
    assert error_rms(circle, P) < 1.05 * error_rms(circle, two_models)


def test_a_fix_with_a_rejected_range_does_not_enter_the_imm():
    from fleetctl.estimation.manoeuvre import imm_step

    body, state = np.array([0.0, 0.0]), LocalizerState()
    for k in range(20):
        _, state = estimate_target(state, SQUARE, HEIGHTS, ranges_to(body), 0.05 * k, P)
    ranges = ranges_to(body + [0.1, 0.0])
    ranges[2] += 0.8  # the body moved 0.1 m north, and one range is seen through an obstacle
    est, after = estimate_target(state, SQUARE, HEIGHTS, ranges, 1.0, P)
    assert est is not None and est.fix_accepted and est.rejected == (2,)
    predicted = imm_step(state.velocity, None, 1.0, P.feedforward)  # both IMMs only predicted
    np.testing.assert_array_equal(after.velocity.x, predicted.x)
    assert est.ff_vel_ne_m_s == pytest.approx(tuple(predicted.velocity_ne))
    detector = imm_step(state.manoeuvre, None, 1.0, P.manoeuvre)
    np.testing.assert_array_equal(after.manoeuvre.x, detector.x)
    assert est.manoeuvre_prob == pytest.approx(detector.manoeuvre_prob)


def _imm_rows(velocity_of, seed: int):  # noqa: ANN001, ANN202
    """After 10 s of 40: the velocity IMM's velocity, the detector IMM's velocity, the true velocity,
    and the detector's and the velocity IMM's manoeuvre weights."""
    rows = [
        (*est.ff_vel_ne_m_s, *state.manoeuvre.velocity_ne, *v, est.manoeuvre_prob, state.velocity.manoeuvre_prob)
        for v, est, state in _follow(velocity_of, seed, ticks=800)
    ]
    return np.array(rows)[200:]


def test_the_velocity_imm_follows_a_steady_turn_and_the_detector_tells_a_random_walk():
    """Two IMMs on the same fixes (docs/localization.md): the one tuned for the velocity follows the
    10 m circle at 1 m/s with about half the detector's velocity error (0.046 against 0.082 m/s),
    while the detector's manoeuvre weight on a velocity redrawn every tick stays higher (0.79
    against 0.66 on average): the feed-forward tracker's manoeuvre test reads the detector."""
    circle = _imm_rows(lambda t, rng: np.array([-np.sin(0.1 * t), np.cos(0.1 * t)]), seed=3)
    rms = [np.sqrt(np.mean(np.sum((circle[:, i : i + 2] - circle[:, 4:6]) ** 2, axis=1))) for i in (0, 2)]
    assert rms[0] < 0.06 and rms[0] < 0.7 * rms[1]

    def redrawn(t: float, rng: np.random.Generator) -> NDArray[np.float64]:
        speed, heading = rng.uniform(0.0, 1.5), rng.uniform(0.0, 2 * np.pi)  # sim/scenarios.py's random
        return speed * np.array([np.cos(heading), np.sin(heading)])

    walk = _imm_rows(redrawn, seed=3)
    assert walk[:, 6].mean() > 0.7 and walk[:, 6].mean() > walk[:, 7].mean() + 0.08
