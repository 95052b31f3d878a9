"""bench/px4_model.py's measures: the 63 % step time and the comparison of models with a recording."""

from __future__ import annotations

import math

import numpy as np
import pytest

from bench.px4_model import compare, step_time_s
from bench.px4_model_sequences import segments
from fleetctl.sim.px4_vehicle import PRESETS, SimVehicle
from fleetctl.sim.vehicle_replay import FirstOrder, Replay, replay_velocity


def test_step_time_of_a_first_order_response_is_its_time_constant():
    t = np.arange(0.0, 5.0, 0.05)
    v = 2.0 * (1.0 - np.exp(-t / 0.7))
    assert step_time_s(t, v, 0.0, 2.0) == pytest.approx(0.7, abs=0.005)
    assert step_time_s(t, 2.0 - v, 2.0, 0.0) == pytest.approx(0.7, abs=0.005)
    assert math.isnan(step_time_s(t, v, 0.0, 5.0))


def test_a_recording_the_model_made_compares_as_identical_to_it():
    segs = segments()
    t = np.arange(0.0, sum(s.duration_s for s in segs), 0.05)
    starts = np.cumsum([0.0] + [s.duration_s for s in segs])
    index = np.clip(np.searchsorted(starts, t, side="right") - 1, 0, len(segs) - 1)
    cmd = np.array([segs[k].command(float(x - starts[k])) for x, k in zip(t, index, strict=True)])
    sih = PRESETS[SimVehicle.PX4_SIH]
    vel = replay_velocity(sih, Replay(t, cmd, t, np.zeros(3)))
    rows = np.column_stack([t, cmd, vel, t, np.full(len(t), 10.0)]).tolist()
    result = compare({"rows": rows}, {"px4-sih": sih, "first-order": FirstOrder()})
    assert result.overall_m_s["px4-sih"] < 1e-9
    assert result.overall_m_s["first-order"] > 0.3
    assert result.step_s["PX4"] == pytest.approx(result.step_s["px4-sih"], abs=1e-9)
    assert len(result.step_s["PX4"]) == 14  # 7 steps and their returns to 0


def test_the_feed_forward_summary_measures_the_ramp_lag():
    from bench.px4_model_accel import RAMP_S, ramp, summary

    rows = []
    for variant, delay in ((0, 0.5), (1, 0.2)):
        for t in np.arange(0.0, RAMP_S, 0.05):
            v, a = ramp(t)
            rows.append([t, variant, v, a, ramp(max(0.0, t - delay))[0], 0.0, 0.0])
    result = summary(rows)
    assert result["velocity only"]["lag_63_s"] == pytest.approx(0.5, abs=1e-6)
    assert result["velocity + acceleration"]["lag_63_s"] == pytest.approx(0.2, abs=1e-6)
    assert result["velocity only"]["peak_m_s"] == pytest.approx(4.0)


def test_the_feed_forward_replay_flies_both_ramps_in_one_and_feeds_the_second():
    from bench.px4_model_accel import RAMP_S, model_rows, ramp, summary

    rows = [[t, variant, *ramp(t), 0.0, 0.0, 0.0] for variant in (0, 1) for t in np.arange(0.0, RAMP_S, 0.05)]
    sih = PRESETS[SimVehicle.PX4_SIH]
    flown = model_rows(rows, sih)
    assert np.array(model_rows(flown, sih)) == pytest.approx(np.array(flown))  # only the velocities are the model's
    lag = {k: v["lag_63_s"] for k, v in summary(flown).items()}
    assert lag["velocity + acceleration"] < 0.6 * lag["velocity only"]
