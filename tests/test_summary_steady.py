"""The summary's steady state: the last 10 s of the mission, or its last third when shorter, none
for a mission under 10 s; a heading error only from MIN_HEADING_S of ticks above v_th, and how many it had."""

import math
from dataclasses import replace

import numpy as np
import pytest

from fleetctl.analysis.metrics import MIN_HEADING_S, SummaryWindows, steady_span_s, summarize


@pytest.mark.parametrize(("mission_s", "span_s"), [(60.0, 10.0), (30.0, 10.0), (25.0, 8.3), (10.0, 3.3),
                                                   (9.9, 0.0), (5.8, 0.0)])
def test_the_steady_window_is_the_last_10_s_or_the_last_third_and_none_under_10_s(mission_s, span_s):
    assert steady_span_s(mission_s, 10.0) == pytest.approx(span_s)


def test_a_10_s_mission_is_judged_on_its_last_third_not_on_the_formation_forming(fly):
    log = fly("hover", "--duration", "10")
    s = summarize(log)
    assert s.mission_s == pytest.approx(10.0, abs=0.06)
    assert (s.steady_s, s.window_s, s.window_asked_s) == (3.3, 3.3, 10.0)
    assert s.steady_label("last 3.3 s") == "last 3.3 s"
    assert s.distance_error_max_m < 0.05  # the last 10 s, the whole mission, had the square start's 0.56 m
    # asking a longer window changes nothing: the third is shorter
    assert summarize(log, SummaryWindows(window_s=30.0)).distance_error_max_m == s.distance_error_max_m


def test_a_mission_under_10_s_has_no_steady_state_and_says_so(fly):
    log = fly("hover", "--duration", "10")
    first = next(k for k, t in enumerate(log.ticks) if t["phase"] == "mission")
    end_s = log.ticks[first]["t"] + 7.52
    short = replace(log, ticks=[t for t in log.ticks if t["phase"] != "mission" or t["t"] < end_s])
    s = summarize(short)
    assert s.steady_s == 0.0 and not s.has_steady_state
    assert math.isnan(s.distance_error_max_m) and math.isnan(s.altitude_error_max_m)
    assert s.steady_label() == "no steady state: the mission lasted 7.5 s < 10 s"


def with_tracking_velocity(log, moving_ticks):
    """The log with the tracking velocity zero but in its last ``moving_ticks`` mission ticks (1 m/s north)."""
    mission = [k for k, t in enumerate(log.ticks) if t["phase"] == "mission"]
    moving = set(mission[-moving_ticks:]) if moving_ticks else set()
    ticks = [{**t, "track": {"vn": 1.0 if k in moving else 0.0, "ve": 0.0}} for k, t in enumerate(log.ticks)]
    return replace(log, ticks=ticks)


def test_a_heading_error_needs_a_second_of_ticks_above_v_th_and_counts_them(fly):
    log = fly("track", "--duration", "30")
    rate = log.header["config"]["mission"]["rate_hz"]
    n = len(log.ticks[0]["vehicles"])
    few = summarize(with_tracking_velocity(log, 5))
    assert few.heading_error_ticks == 5 * n and math.isnan(few.heading_error_mean_deg)
    enough = int(MIN_HEADING_S * rate)
    s = summarize(with_tracking_velocity(log, enough))
    assert s.heading_error_ticks == enough * n
    mission = [t for t in log.ticks if t["phase"] == "mission"][-enough:]
    heading = np.array([[v["heading"] for v in t["vehicles"]] for t in mission])
    expected = np.abs((heading - 0.0 + 180.0) % 360.0 - 180.0)  # against due north
    assert s.heading_error_mean_deg == pytest.approx(expected.mean(), abs=1e-6)
    assert s.heading_error_max_deg == pytest.approx(expected.max(), abs=1e-6)


def test_the_tables_label_the_steady_rows_with_what_they_cover(fly):
    from fleetctl.analysis.summary import summary_rows

    rows = dict(summary_rows(summarize(fly("hover", "--duration", "10"))))
    assert "pair distance error, last 3.3 s" in rows  # not "last 10 s": the mission's last third
    short = fly("track", "--duration", "6")
    labels = dict(summary_rows(summarize(short)))
    # no steady state, but the body's truth is logged: the tracking rows stay, the final error a number
    assert "tracking error, no steady state: the mission lasted 6.0 s < 10 s" in labels
    assert float(labels["tracking error, final"].split()[0]) >= 0.0
