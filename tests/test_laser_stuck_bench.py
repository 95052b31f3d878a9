"""bench/laser_stuck.py's measures: a stuck flight's numbers, and the holds of a healthy PX4 laser."""

from __future__ import annotations

from pathlib import Path

import pytest

from bench.laser_stuck import fly_stuck, healthy_holds, stuck_section
from fleetctl.flightlog import FlightLog


def _tick(t: float, lasers: list[float | None], alts: list[float]) -> dict:
    vehicles = [{"id": f"v{i}", "laser": laser, "alt": alt} for i, (laser, alt) in enumerate(zip(lasers, alts,
                                                                                                 strict=True))]
    return {"type": "tick", "t": t, "phase": "mission", "vehicles": vehicles}


def test_a_healthy_lasers_holds_and_px4s_altitude_moving_under_them_are_measured() -> None:
    """v0 holds 4.00 m for 1.0 s (11 ticks) while PX4's altitude moves 0.30 m, then reads on; v1
    was distrusted (left out); v2's readings move every tick (no hold)."""
    ticks = []
    for k in range(30):
        t = k * 0.1
        laser0 = 4.0 if k <= 10 else 4.0 + 0.05 * (k - 10)
        ticks.append(_tick(t, [laser0, 1.2, 4.0 + 0.02 * k], [4.0 + 0.03 * min(k, 10), 4.0, 4.0]))
    header = {"type": "header", "vehicles": ["v0", "v1", "v2"]}
    events = [{"t": 1.0, "level": "error", "vehicle": "v1", "kind": "laser_distrusted", "text": "x"}]
    found = healthy_holds(FlightLog(path=Path("h.jsonl"), header=header, ticks=ticks, events=events))
    assert [h.vehicle for h in found] == ["v0", "v2"]
    v0, v2 = found
    assert v0.holds == 1 and v0.longest_s == pytest.approx(1.0) and v0.worst_drift_m == pytest.approx(0.30)
    assert v0.worst_rate_m_s == pytest.approx(0.30)  # 0.15 m over 0.5 s .. 0.30 m over 1.0 s
    assert (v2.holds, v2.longest_s, v2.worst_drift_m) == (0, 0.0, 0.0)


def test_a_reading_carried_by_px4s_vd_between_readings_is_still_one_hold() -> None:
    """The log's laser is the reading carried by vd to the tick (docs/flight-log.md): a raw 4.00 m
    held 1 s at vd = 0.2 m/s down logs 4.00, 3.99, 3.98, 4.00, ... (a new reading every 3 ticks)."""
    ticks = []
    for k in range(21):
        tick = _tick(k * 0.05, [4.0 - 0.01 * (k % 3)], [4.0 - 0.2 * 0.05 * k])
        tick["vehicles"][0]["vd"] = 0.2
        ticks.append(tick)
    found = healthy_holds(FlightLog(path=Path("c.jsonl"), header={"vehicles": ["v0"]}, ticks=ticks, events=[]))
    assert found[0].holds == 1 and found[0].longest_s == pytest.approx(1.0)
    assert found[0].worst_drift_m == pytest.approx(0.2)


def test_a_laser_stuck_1_m_long_is_named_in_2_s_by_the_commanded_descent_and_stuck_at_h_des_never(
        tmp_path: Path) -> None:
    long = fly_stuck(1.0, "hover", 1, tmp_path / "long.jsonl")
    assert long.how == "commanded" and long.told_s <= 2.0, long
    assert abs(long.px4_worst_m) <= 1.5 and long.ceiling_ok and -0.74 < long.moved_early_m < -0.2, long  # 1 m/s down, PX4's lag
    at = fly_stuck(0.0, "hover", 1, tmp_path / "at.jsonl")
    assert abs(at.true_worst_m) < 0.05 and abs(at.px4_worst_m) < 0.5, at  # nothing commanded, nothing moved
    assert at.how == "drift, in the land phase" and at.told_s > 19.0, at  # 20 s of mission left: the landing tells
    table = stuck_section([long, at], "cmd").markdown()
    assert "Not named within 2 s: +0 (hover) (fleetctl at " in table and "| +1 | hover | 1 |" in table


@pytest.mark.parametrize("offset_m", [-0.5, -0.1, 0.1, 0.3])
def test_a_laser_stuck_near_h_des_keeps_px4s_altitude_within_1_5_m_and_is_named_once_it_moved_1_m(
        tmp_path: Path, offset_m: float) -> None:
    """PX4's vehicle in the simulator: stuck 0.5 m or less off h_des, the law commands k_h |d| m/s
    (eq. 4.7), too slow for the commanded test; the drift test names it once PX4's altitude moved
    STUCK_DRIFT_M (1 m), within 1 / (k_h |d|) s and a second (bench/chaos_invariants.py's bound),
    and PX4's altitude stays within h_des +- 1.5 m (docs/safety.md, "A laser stuck near h_des")."""
    from fleetctl.flight.height_check import STUCK_DRIFT_M

    flight = fly_stuck(offset_m, "hover", 1, tmp_path / "f.jsonl")
    assert flight.how == "drift" and flight.told_s <= STUCK_DRIFT_M / abs(offset_m) + 1.0, flight
    assert abs(flight.px4_worst_m) <= 1.5 and flight.ceiling_ok, flight
    assert flight.px4_worst_m * offset_m < 0  # the law flew it away from the stuck value's side
