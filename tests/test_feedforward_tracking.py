"""The feed-forward tracker (control/feedforward.py): what it feeds forward, when it does
not trust the estimate, the bumpless switch, the noise band, the yaw reference, the fleet file, and flights;
the IMM velocity filter it feeds forward (estimation/manoeuvre.py).

Over 300 lines: one law, from its pure steps to the flights that judge it, sharing the fleet file fixture.
"""

import math

import numpy as np
import pytest

from fleetctl.analysis.report_tables import tracking_law_rows
from fleetctl.config import ConfigError, default_config, load_config
from fleetctl.control.feedforward import (
    BodyEstimate,
    FeedforwardGains,
    FeedforwardState,
    correction_ranges,
    distrust_reason,
    feedforward_tracking_ne,
    noise_band_scaled,
    returned_feedforward_ne,
)
from fleetctl.control.tracking import TrackingState, tracking_velocity_ne
from fleetctl.flight.control_params import control_params

DT, GAMMA, V_MAX = 0.05, 50.0, 5.0
GAINS = FeedforwardGains(max_sigma_m=0.15, nlos_holdoff_s=0.5, noise_gain=1.0)  # P as eq. 4.14 gives it: the
# noise band has tests of its own


def estimate(*, vn=1.0, ve=0.5, sigma=0.05, ranges=4, accepted=True, nlos=False, an=0.0, manoeuvre=0.0):
    return BodyEstimate(vn, ve, sigma, ranges, accepted, nlos, an_m_s2=an, manoeuvre_prob=manoeuvre)


def step(p, tracking, state, est, ranges_ok=True, gains=GAINS):
    return feedforward_tracking_ne(
        np.asarray(p, float), tracking, state, est, gains, gamma=GAMMA, v_max=V_MAX, ranges_ok=ranges_ok, dt_s=DT
    )


def test_a_trusted_estimate_is_fed_forward_on_top_of_the_pi():
    p = np.array([0.2, -0.1])
    v, tracking, state = step(p, TrackingState(0.3, 0.0), FeedforwardState(), estimate())
    assert state.law == "feedforward"
    np.testing.assert_allclose(v, [1.0 + 0.2 + 0.3, 0.5 - 0.1])  # v_ff (the first estimate) + P + I
    np.testing.assert_allclose(tracking.integral_ne, [0.3 + 0.2 / GAMMA, -0.1 / GAMMA])  # eq. 4.15 on P


def test_the_feed_forward_can_be_smoothed_and_lead_by_the_estimated_acceleration():
    smooth = FeedforwardGains(smoothing_s=2.0, lead_s=0.5)
    first = estimate(vn=1.0, ve=0.0, an=0.2)
    _, tracking, state = step([0, 0], TrackingState(), FeedforwardState(), first, gains=smooth)
    v, _, state = step([0, 0], tracking, state, estimate(vn=2.0, ve=0.0, an=0.4), gains=smooth)
    k = 1 - np.exp(-DT / 2.0)
    assert state.velocity_ne == pytest.approx((1.0 + k * 1.0, 0.0))
    assert state.accel_ne == pytest.approx((0.2 + k * 0.2, 0.0))
    assert v[0] == pytest.approx(1.0 + k + 0.5 * (0.2 + k * 0.2))
    # the defaults: the IMM's velocity as it is, no lead
    v, _, _ = step([0, 0], TrackingState(), FeedforwardState(), estimate(vn=2.0, ve=0.0, an=0.4))
    np.testing.assert_allclose(v, [2.0, 0.0])


def test_inside_the_noise_band_the_correction_has_less_gain_and_beyond_it_all():
    band = FeedforwardGains()  # the defaults: half the gain at zero error, the full gain from |P| = 0.4 m/s
    np.testing.assert_allclose(noise_band_scaled(np.array([0.1, 0.0]), band), [0.1 * (0.5 + 0.5 * 0.25), 0.0])
    np.testing.assert_allclose(noise_band_scaled(np.array([0.0, -0.2]), band), [0.0, -0.2 * 0.75])
    np.testing.assert_array_equal(noise_band_scaled(np.array([0.3, 0.4]), band), [0.3, 0.4])  # |P| = 0.5
    np.testing.assert_array_equal(noise_band_scaled(np.zeros(2), band), [0.0, 0.0])
    sizes = np.linspace(0.0, 1.0, 101)
    scaled = [noise_band_scaled(np.array([m, 0.0]), band)[0] for m in sizes]
    assert np.all(np.diff(scaled) > 0)  # a bigger error always gets a bigger correction
    for off in (FeedforwardGains(noise_gain=1.0), FeedforwardGains(noise_band_m_s=0.0)):
        np.testing.assert_array_equal(noise_band_scaled(np.array([0.1, 0.0]), off), [0.1, 0.0])


def test_the_noise_band_acts_on_the_feed_forward_laws_p_and_integral_not_on_the_thesis_laws():
    band = FeedforwardGains()
    p, integral = np.array([0.1, 0.0]), TrackingState(0.3, 0.0)
    v, tracking, state = step(p, integral, FeedforwardState(), estimate(vn=1.0, ve=0.0), gains=band)
    assert state.law == "feedforward"
    np.testing.assert_allclose(v, [1.0 + 0.0625 + 0.3, 0.0])  # v_ff + P' + I
    np.testing.assert_allclose(tracking.integral_ne, [0.3 + 0.0625 / GAMMA, 0.0])
    v, tracking, state = step(p, integral, FeedforwardState(), estimate(sigma=0.5), gains=band)  # not trusted
    assert state.law == "thesis"
    np.testing.assert_allclose(v, [0.1 + 0.3, 0.0])  # eq. 4.14-4.15 as they are
    np.testing.assert_allclose(tracking.integral_ne, [0.3 + 0.1 / GAMMA, 0.0])


def test_the_correction_leaves_out_the_ranges_the_localizer_dropped_while_three_remain():
    valid = np.array([True, True, True, True])
    dropped = BodyEstimate(1.0, 0.0, 0.05, 3, True, True, dropped=(2,))
    np.testing.assert_array_equal(correction_ranges(valid, dropped, 3), [True, True, False, True])
    np.testing.assert_array_equal(correction_ranges(valid, None, 3), valid)
    np.testing.assert_array_equal(correction_ranges(valid, estimate(), 3), valid)  # nothing dropped
    stale = np.array([True, False, True, True])  # with one range stale, dropping another leaves 2: all kept
    np.testing.assert_array_equal(correction_ranges(stale, dropped, 3), stale)


@pytest.mark.parametrize(
    "est, ranges_ok, reason",
    [
        (estimate(sigma=0.2), True, "sigma"),
        (estimate(ranges=0, accepted=False), True, "no fix"),
        (estimate(nlos=True), True, "NLOS"),
        (None, True, "no estimate"),
        (estimate(vn=float("nan")), True, "no estimate"),  # the IMM not started
        (estimate(), False, "too few fresh ranges"),
        (estimate(manoeuvre=1.0), True, "manoeuvring"),
    ],
)
def test_a_bad_estimate_hands_the_tick_to_the_thesis_law(est, ranges_ok, reason):
    manoeuvre = 0.0 if est is None else est.manoeuvre_prob  # as if it had been so for long
    assert distrust_reason(est, ranges_ok, 0.0, GAINS, manoeuvre) == reason
    p, integral = np.array([0.2, -0.1]), TrackingState(0.3, 0.1)
    v, tracking, state = step(p, integral, FeedforwardState(manoeuvre=manoeuvre), est, ranges_ok)
    thesis_v, thesis_tracking = tracking_velocity_ne(p, integral, GAMMA, V_MAX, ranges_ok)
    assert state.law == "thesis"
    np.testing.assert_array_equal(v, thesis_v)  # too few ranges: zero, the integral frozen
    assert tracking == thesis_tracking


def test_after_nlos_signs_the_thesis_law_acts_for_the_hold_off():
    tracking, state = TrackingState(), FeedforwardState()
    laws = []
    for k in range(20):
        _, tracking, state = step([0, 0], tracking, state, estimate(nlos=k == 0))
        laws.append(state.law)
    assert laws[:10] == ["thesis"] * 10  # 0.5 s at 20 Hz
    assert laws[10:] == ["feedforward"] * 10


def test_the_switch_between_laws_is_bumpless_both_ways():
    p = np.array([0.1, 0.0])
    v1, tracking, state = step(p, TrackingState(), FeedforwardState(), estimate(vn=1.0, ve=0.0))
    v2, tracking2, state2 = step(p, tracking, state, estimate(vn=1.0, ve=0.0, sigma=0.5))  # not trusted
    assert state2.law == "thesis"
    # the thesis law's integral took the feed-forward in: the command moves only by P / gamma
    np.testing.assert_allclose(v2 - v1, [0.1 / GAMMA, 0.0], atol=1e-12)
    np.testing.assert_allclose(tracking2.integral_ne, tracking.integral_ne + [1.0 + 0.1 / GAMMA, 0.0])
    v3, tracking3, state3 = step(p, tracking2, state2, estimate(vn=1.0, ve=0.0))
    assert state3.law == "feedforward"
    np.testing.assert_allclose(v3 - v2, [0.1 / GAMMA, 0.0], atol=1e-3)
    assert tracking3.integral_n_m_s == pytest.approx(tracking.integral_n_m_s + 0.2 / GAMMA, abs=1e-3)


def test_the_thesis_law_takes_over_with_the_feed_forward_of_a_few_ticks_before():
    # the last ticks' estimates ran away (ranges seen through an obstacle, not yet flagged): the
    # integral takes the feed-forward sent handover_ticks (5) ticks before, not the last one
    tracking, state = TrackingState(), FeedforwardState()
    for vn in (1.0, 1.0, 1.0, 1.2, 1.4, 1.6, 1.8):
        _, tracking, state = step([0, 0], tracking, state, estimate(vn=vn, ve=0.0))
    assert state.recent_ne == ((1.0, 0.0), (1.2, 0.0), (1.4, 0.0), (1.6, 0.0), (1.8, 0.0))
    v, tracking, state = step([0, 0], tracking, state, estimate(vn=2.0, ve=0.0, nlos=True))
    assert state.law == "thesis" and state.recent_ne == ()
    np.testing.assert_allclose(tracking.integral_ne, [1.0, 0.0])
    np.testing.assert_allclose(v, [1.0, 0.0])


def test_back_from_a_short_spell_of_the_thesis_law_in_a_manoeuvre_the_integral_gives_back_what_it_took():
    # a break the estimate did not trust for a tick: the integral took in the old velocity (1, 0);
    # the feed-forward comes back with the new one (0, -1) while the IMM still sees the manoeuvre, so
    # the integral is held: moving the new velocity out would leave the jump (1, 1) in it
    tracking, state = TrackingState(), FeedforwardState()
    for _ in range(6):
        _, tracking, state = step([0, 0], tracking, state, estimate(vn=1.0, ve=0.0))
    _, tracking, state = step([0, 0], tracking, state, estimate(vn=1.0, ve=0.0, sigma=0.5))
    assert state.law == "thesis" and state.moved_ne == (1.0, 0.0) and state.thesis_s == pytest.approx(DT)
    np.testing.assert_allclose(tracking.integral_ne, [1.0, 0.0])
    back = estimate(vn=0.0, ve=-1.0, manoeuvre=0.9)
    v, held, after = step([0, 0], tracking, state, back)
    w = 1 - np.exp(-DT / (GAMMA * DT))  # the share of the change the integral could have learnt in a tick
    assert after.law == "feedforward" and after.thesis_s == 0.0
    np.testing.assert_allclose(held.integral_ne, [w, w])  # (1, 0) - (w (0, -1) + (1 - w) (1, 0))
    np.testing.assert_allclose(v, [w, -1.0 + w])  # the new velocity, nearly all of it
    # with a body that does not manoeuvre the switch stays bumpless: the command carries on
    v, smooth, _ = step([0, 0], tracking, state, estimate(vn=0.0, ve=-1.0))
    np.testing.assert_allclose(smooth.integral_ne, [1.0, 1.0])
    np.testing.assert_allclose(v, [1.0, 0.0])


def test_after_a_long_spell_the_thesis_laws_integral_has_learnt_the_velocity_and_all_of_the_new_one_moves_out():
    ff, moved = np.array([0.0, -1.0]), (1.0, 0.0)
    for seconds, share in ((GAMMA * DT, 1 - np.exp(-1)), (5 * GAMMA * DT, 1 - np.exp(-5))):
        state = FeedforwardState(law="thesis", moved_ne=moved, thesis_s=seconds)
        out = returned_feedforward_ne(state, ff, True, GAMMA, DT)
        np.testing.assert_allclose(out, share * ff + (1 - share) * np.array(moved))
        np.testing.assert_array_equal(returned_feedforward_ne(state, ff, False, GAMMA, DT), ff)


def test_while_the_body_manoeuvres_the_feed_forward_law_holds_its_integral():
    # a break in the path: P is large for a second, and an integral that summed it would wind up
    # (about 0.2 m/s at the broken line's breaks) and overshoot after; the feed-forward covers the
    # new velocity, so the integral holds while the IMM's manoeuvre model has most of the weight
    p, integral = np.array([0.6, 0.0]), TrackingState(0.05, 0.0)
    quiet = FeedforwardState(manoeuvre=0.0)  # the body was quiet until this tick (the low-passed weight)
    v, held, state = step(p, integral, quiet, estimate(vn=1.0, ve=0.0, manoeuvre=0.9))
    assert state.law == "feedforward" and held == integral
    np.testing.assert_allclose(v, [1.0 + 0.6 + 0.05, 0.0])
    _, summed, _ = step(p, integral, quiet, estimate(vn=1.0, ve=0.0, manoeuvre=0.1))
    np.testing.assert_allclose(summed.integral_ne, [0.05 + 0.6 / GAMMA, 0.0])


def test_the_manoeuvre_low_pass_starts_at_the_detectors_first_weight_not_at_quiet():
    # a body that moves at random from the start: its first estimate already says "manoeuvre", and
    # a low-pass started at 0 ("quiet") let the feed-forward act for 2.3 s (5 s to pass 0.3 from 0)
    _, _, state = step([0.1, 0.0], TrackingState(), FeedforwardState(), estimate(manoeuvre=0.8))
    assert state.law == "thesis" and state.distrust == "manoeuvring" and state.manoeuvre == pytest.approx(0.8)
    _, _, state = step([0.1, 0.0], TrackingState(), FeedforwardState(), estimate(manoeuvre=0.02))
    assert state.law == "feedforward" and state.manoeuvre == pytest.approx(0.02)
    _, _, state = step([0.1, 0.0], TrackingState(), FeedforwardState(), None)  # no estimate: nothing to start from
    assert state.law == "thesis" and math.isnan(state.manoeuvre)


def test_control_step_steers_yaw_along_the_smoothed_body_velocity():
    from dataclasses import replace

    from fleetctl.control.geometry import gnss_distance_matrix_m
    from fleetctl.control.limits import CommandLimits
    from fleetctl.control.step import (
        ControlParams,
        FleetState,
        Goal,
        LawState,
        SwarmGains,
        TrackGains,
        YawGains,
        control_step,
    )  # fmt: skip
    from fleetctl.geo import LocalFrame

    side = 10.314 / 2
    lat, lon, _ = LocalFrame(45.0, 7.0).to_geodetic(np.array([side, side, -side, -side]),
                                                    np.array([side, -side, -side, side]), np.zeros(4))  # fmt: skip
    gnss = gnss_distance_matrix_m(lat, lon)
    body_range = np.full(4, np.hypot(side * np.sqrt(2), 5.0))  # the body at the centre
    state = FleetState(lat, lon, np.full(4, 5.0), np.zeros(4), gnss.copy(), gnss, body_range, np.ones(4, bool),
                       target_estimate=estimate(vn=0.0, ve=1.0))  # fmt: skip  # the body runs east
    track = TrackGains(0.05, 4.0, GAMMA, V_MAX, 3, law="feedforward", feedforward=GAINS)
    params = ControlParams(SwarmGains(0.1, 1.5, 50.0, 1.0, 5.0), track, YawGains(1.0, 0.5),
                           CommandLimits(5.0, 2.0, 100.0), 2.0)  # fmt: skip
    out, laws = control_step(state, LawState.initial(np.zeros(4)), params, Goal("track"), DT)
    assert out.tracking_law == "feedforward"
    np.testing.assert_allclose(out.track_ne_m_s, [0.0, 1.0], atol=1e-6)  # P = 0 at the centre, I = 0
    np.testing.assert_allclose(out.yaw_deg, 90.0 * DT)  # rho * 90 deg error, integrated over one tick
    thesis = replace(params, track=replace(params.track, law="thesis"))
    out, _ = control_step(state, LawState.initial(np.zeros(4)), thesis, Goal("track"), DT)
    assert out.tracking_law == "thesis" and np.allclose(out.track_ne_m_s, 0.0)


def test_the_fleet_file_chooses_the_law_and_refuses_others(tmp_path):
    good = tmp_path / "ff.toml"
    good.write_text('[track]\nlaw = "feedforward"\nff_max_sigma_m = 0.2\n')
    c = load_config(good)
    assert c.track.law == "feedforward" and c.track.ff_max_sigma_m == 0.2
    bad = tmp_path / "bad.toml"
    bad.write_text('[track]\nlaw = "kalman"\n')
    with pytest.raises(ConfigError) as err:
        load_config(bad)
    assert str(err.value) == f"{bad}: [track] law: expected one of feedforward, thesis, got 'kalman'"


def test_the_handover_and_manoeuvre_gains_come_from_the_fleet_file(tmp_path):
    path = tmp_path / "ff.toml"
    path.write_text(
        '[track]\nlaw = "feedforward"\nff_manoeuvre_s = 2.0\nff_max_manoeuvre = 0.6\n'
        "ff_handover_ticks = 3\nff_hold_integral_above = 0.8\nff_noise_gain = 0.7\nff_noise_band_m_s = 0.2\n"
    )
    ff = control_params(load_config(path)).track.feedforward
    assert (ff.manoeuvre_s, ff.max_manoeuvre, ff.handover_ticks, ff.hold_integral_above) == (2.0, 0.6, 3, 0.8)
    assert (ff.noise_gain, ff.noise_band_m_s) == (0.7, 0.2)
    assert control_params(default_config()).track.feedforward == FeedforwardGains(min_ranges=3)  # same defaults
    path.write_text("[track]\nff_handover_ticks = 0\n")
    with pytest.raises(ConfigError, match=r"\[track\] ff_handover_ticks: .*1"):
        load_config(path)
    path.write_text("[track]\nff_noise_gain = 0\n")
    with pytest.raises(ConfigError, match=r"\[track\] ff_noise_gain: expected a number in \(0, 1\], got 0"):
        load_config(path)


@pytest.fixture(scope="module")
def ff_config(tmp_path_factory):
    path = tmp_path_factory.mktemp("ff") / "ff.toml"
    path.write_text('[track]\nlaw = "feedforward"\n')
    return str(path)


def tracking_error(log):
    """(mission time, swarm centre to true body per tick), as ``fleetctl report`` measures it."""
    from fleetctl.analysis.arrays import flight_arrays, tracking_error_m

    arr = flight_arrays(log)
    return arr.t_s - arr.t_s[0], tracking_error_m(arr)


def test_on_the_circle_the_feed_forward_removes_most_of_the_thesis_lag(fly, ff_config):
    log = fly("track", "--scenario", "circle", "--duration", "40", "--config", ff_config)
    t, err = tracking_error(log)
    # the thesis law: 0.119 m on this flight (docs/results.md, seed 1); the criterion is < 0.03 m
    assert err[t >= t[-1] - 10].mean() < 0.04
    mission = [x for x in log.ticks if x["phase"] == "mission"]
    assert {x["track_law"] for x in mission} <= {"thesis", "feedforward"}
    assert np.mean([x["track_law"] == "feedforward" for x in mission]) > 0.95
    assert all(x["target_estimate"] is not None for x in mission)
    late = [x for x in mission if x["t"] >= mission[-1]["t"] - 10]
    speeds = [np.hypot(x["target_estimate"]["imm_vn"], x["target_estimate"]["imm_ve"]) for x in late]
    assert np.mean(speeds) == pytest.approx(1.0, abs=0.05)  # the IMM's velocity, logged: the circle's 1 m/s
    assert all(x["track_distrust"] is None for x in late if x["track_law"] == "feedforward")


def test_on_the_line_the_noise_band_flies_less_of_the_ranges_noise(fly, ff_config, tmp_path_factory):
    # the ranges' 0.05 m of noise through eq. 4.14's 2 /s is what is left of the error on a line once
    # the feed-forward carries the body's velocity; half that gain inside the band flies less of it
    full = tmp_path_factory.mktemp("ff-full") / "ff.toml"
    full.write_text('[track]\nlaw = "feedforward"\nff_noise_gain = 1.0\n')
    args = ("track", "--scenario", "line", "--duration", "60")
    t, err = tracking_error(fly(*args, "--config", ff_config))
    t_full, err_full = tracking_error(fly(*args, "--config", str(full)))
    rms, rms_full = (np.sqrt(np.mean(e[tt >= 30] ** 2)) for tt, e in ((t, err), (t_full, err_full)))
    assert rms < 0.93 * rms_full, (rms, rms_full)
    assert err[t >= 30].max() < 0.05


def test_a_body_that_moves_at_random_is_left_to_the_thesis_law(fly, ff_config):
    # random: the velocity is redrawn every tick, the IMM stays in its manoeuvre model and the
    # thesis law acts, after the first seconds, on every tick: the error is the thesis law's
    log = fly("track", "--scenario", "random", "--duration", "30", "--config", ff_config)
    laws = [x["track_law"] for x in log.ticks if x["phase"] == "mission"]
    assert set(laws[200:]) == {"thesis"}  # after 10 s
    why = [x["track_distrust"] for x in log.ticks if x["phase"] == "mission"][200:]
    assert why.count("manoeuvring") > 0.9 * len(why), set(why)
    thesis = fly("track", "--scenario", "random", "--duration", "30")
    t, err = tracking_error(log)
    t_thesis, err_thesis = tracking_error(thesis)
    assert len(err) == len(err_thesis)
    late = t >= 15
    assert np.sqrt(np.mean(err[late] ** 2)) == pytest.approx(np.sqrt(np.mean(err_thesis[late] ** 2)), rel=0.05)


def test_with_many_nlos_readings_the_thesis_law_takes_the_suspect_ticks(fly, tmp_path_factory):
    path = tmp_path_factory.mktemp("ff-nlos") / "ff.toml"
    path.write_text('[track]\nlaw = "feedforward"\n[sim]\nuwb_nlos_prob = 0.1\n')
    log = fly("track", "--scenario", "line", "--duration", "30", "--config", str(path))
    laws = [x["track_law"] for x in log.ticks if x["phase"] == "mission"]
    share = np.mean([law == "feedforward" for law in laws])
    assert 0.2 < share < 0.95  # both laws act, tick by tick
    why = {x["track_distrust"] for x in log.ticks if x["phase"] == "mission" and x["track_law"] == "thesis"}
    assert "NLOS" in why, why
    row = dict(tracking_law_rows(log))["tracking law"]  # what `fleetctl report` prints of it
    assert row.startswith(f"feed-forward {100 * share:.1f} % of mission ticks; thesis: NLOS "), row
    t, err = tracking_error(log)
    assert err[t >= 15].max() < 0.2


def errors_after_30_s_with_nlos(fly, tmp_path_factory, scenario, seed):
    """Both laws' tracking errors after the first 30 s of a 60 s mission with uwb_nlos_prob = 0.1."""
    directory = tmp_path_factory.mktemp(f"ff-nlos-{scenario}")
    errors = {}
    for law in ("thesis", "feedforward"):
        (directory / f"{law}.toml").write_text(f'[track]\nlaw = "{law}"\n[sim]\nuwb_nlos_prob = 0.1\n')
        args = ("track", "--scenario", scenario, "--seed", str(seed), "--duration", "60")
        t, err = tracking_error(fly(*args, "--config", str(directory / f"{law}.toml")))
        errors[law] = err[t >= 30]
    return errors


def test_with_nlos_readings_at_the_breaks_the_feed_forward_law_recovers_at_least_as_well_as_the_thesis_law(
    fly, tmp_path_factory
):
    # seed 3's broken line: ranges seen through obstacles at a break hand a few ticks to the thesis
    # law; coming back during the manoeuvre the integral gives back what it took in
    # (returned_feedforward_ne). Moving the new velocity out instead left the break's jump in the
    # held integral: RMS 0.228 m after 30 s against the thesis law's 0.208 m (0.153 m with the fix)
    errors = errors_after_30_s_with_nlos(fly, tmp_path_factory, "broken", 3)
    rms = {law: np.sqrt(np.mean(err**2)) for law, err in errors.items()}
    assert rms["feedforward"] < 0.9 * rms["thesis"], rms


def test_a_range_the_localizer_drops_as_nlos_does_not_pull_the_feed_forward_trackers_correction(fly, tmp_path_factory):
    # seed 3's line: the thesis law flies the long ranges' bias (max 0.447 m after 30 s); eq. 4.14
    # without the ranges the residual test dropped peaks at 0.072 m (0.450 m with them)
    peak = {law: err.max() for law, err in errors_after_30_s_with_nlos(fly, tmp_path_factory, "line", 3).items()}
    assert peak["feedforward"] < 0.5 * peak["thesis"], peak
