"""The safety net reads what the laws do not: lasers held against PX4's altitude, UWB modules
against GNSS, link apart from position, and exit codes that say how a flight ended.

Over 300 lines: each check of the safety net against the source it reads, sharing the simulated-fault helpers.
"""

from __future__ import annotations

import asyncio
import math

import numpy as np
import pytest

from fleetctl.config import default_config
from fleetctl.control.step import Goal
from fleetctl.drivers.sim import build_sim_fleet
from fleetctl.flight.exit_codes import ExitCode, flight_exit_code
from fleetctl.flight.height_check import DISAGREE_PERSIST_S, STUCK_DRIFT_M, HeightCrossCheck, VerticalMotion
from fleetctl.flight.plan import FleetHandle, FlightPlan
from fleetctl.flight.run import Screen, run_mission
from fleetctl.flight.uwb_check import PairRanges, UwbCrossCheck
from fleetctl.flightlog import read_flight_log
from fleetctl.sim.faults import Fault, FaultKind, FaultSchedule, WorldFaults
from fleetctl.vehicle import Severity, StatusText

DT = 0.05


def px4(alt, vd=0.0, n=2, commanded=None):
    """PX4's altitude and vertical velocity (down), and what fleetctl commanded (down; default: vd)."""
    cmd = vd if commanded is None else commanded
    return VerticalMotion(np.full(n, alt, float), np.full(n, vd, float), np.full(n, cmd, float))


def test_a_laser_apart_from_px4s_altitude_is_distrusted_after_its_persistence_and_the_laws_take_px4s():
    check = HeightCrossCheck(2, margin_m=2.5)
    laser = np.array([5.0, 1.2])  # vehicle 1's laser stuck short at 5 m by PX4
    found = []
    t = 0.0
    while t < DISAGREE_PERSIST_S - DT / 2:
        heights = check.update(t, laser, laser, px4(5.0))
        found += heights.distrusted_now
        assert heights.laws_m[1] == 5.0  # not flown by while it disagrees, before it is distrusted
        t += DT
    assert found == []  # a stray reading is not enough
    heights = check.update(t, laser, laser, px4(5.0))
    assert [d.vehicle for d in heights.distrusted_now] == [1]
    assert "laser reads 1.20 m, PX4's altitude 5.00 m (margin 2.5 m)" in heights.distrusted_now[0].reason
    assert heights.laws_m.tolist() == [5.0, 5.0]  # vehicle 1 flies by PX4's altitude now
    later = check.update(t + DT, np.array([5.0, 9.0]), np.array([5.0, 9.0]), px4(5.0))
    assert later.distrusted_now == () and later.laws_m[1] == 5.0  # distrusted for good: no second event


def test_the_ceiling_reads_the_higher_and_the_floor_the_lower_of_the_two_heights():
    check = HeightCrossCheck(2, margin_m=1.0)
    heights = check.update(0.0, np.array([5.6, math.nan]), np.array([5.6, math.nan]), VerticalMotion(
        np.array([5.0, 4.0]), np.zeros(2), np.zeros(2)))
    assert heights.highest_m.tolist() == [5.6, 4.0] and heights.lowest_m.tolist() == [5.0, 4.0]
    assert heights.laws_m.tolist() == [5.6, 4.0]  # vehicle 0 flies its laser, vehicle 1 (none) PX4's altitude


def test_a_laser_that_does_not_move_while_px4_climbs_as_commanded_is_stuck_even_inside_the_margin():
    check = HeightCrossCheck(1, margin_m=2.5)
    found, t, alt = [], 0.0, 5.0
    while not found and t < 3.0:
        alt += 0.8 * DT  # the law climbs at 0.8 m/s on a laser stuck at 4.2 m, and PX4 follows
        found = list(check.update(t, np.array([4.2]), np.array([4.2]), px4(alt, vd=-0.8, n=1)).distrusted_now)
        t += DT
    assert found and "unchanged" in found[0].reason and "climbed" in found[0].reason
    assert 0.45 <= t <= 0.6  # half a second unchanged, 0.3 m climbed
    assert alt - 5.0 < 0.5  # caught long before the margin would have


@pytest.mark.parametrize("commanded", [0.0, 0.27])
def test_px4s_velocity_bias_does_not_make_a_steady_laser_stuck(commanded):
    """PX4 SITL: SIH's laser held 3.29 m for 1.9 s, the law commanding 0.27 m/s down on it and PX4
    flying its biased estimate at that (0.3 m/s down by its velocity, the vehicle truly hovering)."""
    check = HeightCrossCheck(1, margin_m=2.5)
    for k in range(200):  # ten seconds
        motion = px4(3.0, vd=0.3, n=1, commanded=commanded)
        assert check.update(k * DT, np.array([3.29]), np.array([3.29]), motion).distrusted_now == ()


def test_a_laser_stuck_near_h_des_is_named_once_px4s_altitude_moved_a_metre_under_it_whatever_was_commanded():
    check = HeightCrossCheck(1, margin_m=3.5)
    found, t, alt = [], 0.0, 5.0
    while not found and t < 10.0:
        alt -= 0.2 * DT  # stuck at 5.2 m with h_des = 5: the law descends at 0.2 m/s, PX4 follows
        found = list(check.update(t, np.array([5.2]), np.array([5.2]), px4(alt, vd=0.2, n=1)).distrusted_now)
        t += DT
    assert found and "laser reads 5.20 m unchanged for 5.0 s while PX4's altitude moved -1.01 m" in found[0].reason
    frozen_at = 5.0 - 0.2 * DT  # PX4's altitude at the first reading
    assert STUCK_DRIFT_M <= frozen_at - alt <= STUCK_DRIFT_M + 0.2 * DT + 1e-9


def test_a_healthy_sih_laser_held_2_2_s_while_px4s_biased_altitude_moved_0_66_m_is_not_stuck():
    """The longest healthy hold measured on SIH (2.2 s) at PX4's largest velocity bias (0.3 m/s):
    PX4's altitude moves 0.66 m, under STUCK_DRIFT_M; then the reading moves and the hold restarts."""
    check = HeightCrossCheck(1, margin_m=3.5)
    alt = 5.0
    for hold in range(3):
        for k in range(44):
            alt -= 0.3 * DT
            reading = np.array([5.0 + 0.02 * hold])
            motion = px4(alt, vd=0.3, n=1, commanded=0.0)
            assert check.update((hold * 44 + k) * DT, reading, reading, motion).distrusted_now == (), (hold, k)


def test_near_the_ground_neither_test_runs():
    check = HeightCrossCheck(1, margin_m=2.5)
    for k in range(60):  # three seconds on the ground, the laser at its minimum, PX4 drifting
        heights = check.update(k * DT, np.array([0.1]), np.array([0.1]), px4(0.6, vd=0.2, n=1))
        assert heights.distrusted_now == ()


def test_a_uwb_module_that_lies_on_every_pair_is_distrusted_and_one_nlos_pair_is_not():
    check = UwbCrossCheck(4, margin_m=1.0)
    corners = np.array([[0, 0], [10, 0], [10, 10], [0, 10]], float)
    gnss = np.linalg.norm(corners[:, None] - corners[None, :], axis=2)
    uwb = gnss.copy()
    np.fill_diagonal(uwb, np.nan)
    uwb[0, 1] = uwb[1, 0] = gnss[0, 1] + 1.4  # one pair non-line-of-sight
    none = np.zeros((4, 4), bool)
    assert all(check.update(PairRanges(uwb, none), gnss, np.full(4, 5.0)) == [] for _ in range(40))
    uwb[2, :] = uwb[:, 2] = 3.0  # vehicle 2's module stuck at 3 m
    np.fill_diagonal(uwb, np.nan)
    found, ticks = [], 0
    while not found and ticks < 20:
        found += check.update(PairRanges(uwb, none), gnss, np.full(4, 5.0))
        ticks += 1
    assert [d.vehicle for d in found] == [2] and "on 3 of its 3 pairs (e.g. 3.00 m against 14.14 m)" in found[0].reason
    assert ticks == 4  # four ticks in a row: a fifth of a second at 20 Hz
    assert check.distrusted.tolist() == [False, False, True, False]


@pytest.mark.parametrize(("reason", "goto", "as_planned", "code"), [
    ("duration", False, True, ExitCode.PLANNED),
    ("arrived", True, True, ExitCode.PLANNED),
    ("duration", True, True, ExitCode.NOT_AS_PLANNED),  # a goto that did not arrive
    ("failsafe: geofence", False, True, ExitCode.NOT_AS_PLANNED),
    ("climb timeout", False, True, ExitCode.NOT_AS_PLANNED),
    ("aborted", False, True, ExitCode.NOT_AS_PLANNED),
    ("interrupted", False, True, ExitCode.INTERRUPTED),
    ("duration", False, False, ExitCode.NOT_DOWN),  # a vehicle left in the air outranks the rest
    ("interrupted", False, False, ExitCode.NOT_DOWN),
])
def test_exit_codes(reason, goto, as_planned, code):
    assert flight_exit_code(reason, goto, as_planned) is code


def fly_with_faults(tmp_path, *faults, duration_s=30.0, mode="hover"):
    config = default_config()
    fleet = build_sim_fleet(config, "hover", "square", 1)
    fleet.world.set_faults(WorldFaults(FaultSchedule(tuple(faults))))
    origin = {"lat": config.sim.origin_lat, "lon": config.sim.origin_lon}
    handle = FleetHandle(fleet.vehicles, fleet.sensors, fleet.clock, "sim", origin=origin, truth=fleet.truth)
    log = tmp_path / "f.jsonl"
    code, outcome = asyncio.run(run_mission(
        config, handle, FlightPlan(Goal(mode), duration_s), log, Screen(status=False), lockstep=True))
    return code, outcome, read_flight_log(log)


def test_lasers_stuck_short_and_long_in_the_simulator_keep_their_vehicles_at_h_des_and_are_named(tmp_path):
    """The two lasers of the PX4 SITL finding: stuck at 1.2 m climbed a vehicle to 70 m; at 9 m it was
    flown into the ground. Times are seconds after the first arm (sim/faults.py)."""
    code, outcome, flight = fly_with_faults(
        tmp_path, Fault(FaultKind.LASER_STUCK, 1, 15.0, value=1.2), Fault(FaultKind.LASER_STUCK, 2, 15.0, value=9.0))
    assert code == 0 and outcome["every_vehicle_landed_and_disarmed"], outcome
    mission = [t for t in flight.ticks if t["phase"] == "mission"]
    true_h = np.array([[-v["d"] for v in t["truth"]["vehicles"]] for t in mission])
    h_des = default_config().swarm.h_des
    assert np.all(np.abs(true_h[:, 1:3] - h_des) < 1.5), (true_h[:, 1:3].min(), true_h[:, 1:3].max())
    told = {e["vehicle"]: e["t"] for e in flight.events if e.get("kind") == "laser_distrusted"}
    assert set(told) == {"v1", "v2"}, [e["text"] for e in flight.events]


def test_gnss_lost_is_no_position_never_a_lost_link_and_the_end_agrees(tmp_path):
    code, outcome, flight = fly_with_faults(tmp_path, Fault(FaultKind.GNSS_LOST, 3, 12.0))
    v3 = [e for e in flight.events if e["vehicle"] == "v3"]
    assert any(e.get("kind") == "no_position" for e in v3), [e["text"] for e in v3]
    assert not any("link lost" in e["text"] or "no link" in e["text"] for e in v3), [e["text"] for e in v3]
    end = {v["id"]: v for v in outcome["vehicles"]}["v3"]
    assert end["linked"] and not end["position"]
    assert (code, outcome["every_vehicle_landed_and_disarmed"]) == (1, True), outcome  # a failsafe, all down


def test_a_stale_px4_altitude_is_no_second_source():
    """PX4 SITL, GNSS lost: PX4's altitude froze at 4.00 m while the laser followed PX4's own Land."""
    check = HeightCrossCheck(1, margin_m=2.5)
    stale = VerticalMotion(np.array([np.nan]), np.array([np.nan]), np.zeros(1))  # inputs.py blanks a stale one
    for k in range(40):
        heights = check.update(k * DT, np.array([1.24]), np.array([1.24]), stale)
        assert heights.distrusted_now == () and heights.highest_m[0] == heights.lowest_m[0] == 1.24


class FencedByPx4:
    """A simulated vehicle whose PX4 breaks its own GF_MAX_VER_DIST at ``at_s`` and holds, as PX4 v1.15 does."""

    TEXT = "Geofence violation: exceeding maximum altitude above Home\t"

    def __init__(self, inner, world, at_s):
        self.inner, self.world, self.at_s, self.said = inner, world, at_s, False

    def __getattr__(self, name):
        return getattr(self.inner, name)

    @property
    def id(self):
        return self.inner.id

    def drain_status_texts(self):
        texts = self.inner.drain_status_texts()
        if not self.said and self.world.t_s >= self.at_s:
            self.said = True
            self.world.autopilots[int(self.inner.index)].hold(self.world.pos_ned_m[self.inner.index])
            texts.append(StatusText(Severity.CRITICAL, self.TEXT, self.world.t_s))
        return texts


def test_px4s_own_fence_is_told_for_what_it_is_and_the_rest_hold(tmp_path):
    config = default_config()
    fleet = build_sim_fleet(config, "hover", "square", 1)
    vehicles = list(fleet.vehicles)
    vehicles[1] = FencedByPx4(vehicles[1], fleet.world, at_s=15.0)
    handle = FleetHandle(vehicles, fleet.sensors, fleet.clock, "sim", truth=fleet.truth)
    log = tmp_path / "f.jsonl"
    code, _ = asyncio.run(run_mission(config, handle, FlightPlan(Goal("hover"), 30.0), log, Screen(status=False),
                                      lockstep=True))
    flight = read_flight_log(log)
    told = [e for e in flight.events if e.get("kind") == "px4_fence"]
    assert len(told) == 1 and told[0]["vehicle"] == "v1", [e["text"] for e in flight.events]
    assert told[0]["text"].startswith("PX4's own fence: above its GF_MAX_VER_DIST at 5.")
    assert "PX4 flies it in hold: released, every vehicle holds" in told[0]["text"]
    assert any(t["phase"] == "held" for t in flight.ticks) and code == 1


def test_a_noisy_laser_is_distrusted_and_a_steady_one_with_a_step_is_not():
    rng = np.random.default_rng(4)
    check = HeightCrossCheck(2, margin_m=2.5)
    found, k = [], 0
    while not found and k < 40:
        laser = np.array([5.0 + rng.normal(0, 0.03), 5.0 + rng.normal(0, 1.0)])  # an Evo; a laser gone noisy
        if k == 10:
            laser[0] = 3.8  # one reading off a person's head under vehicle 0
        found = list(check.update(k * DT, laser, laser, px4(5.0)).distrusted_now)
        k += 1
    assert [d.vehicle for d in found] == [1] and "noisy" in found[0].reason
    assert k <= 12  # judged from the fifth reading on


def test_a_laser_following_a_climb_is_not_noisy():
    check = HeightCrossCheck(1, margin_m=2.5)
    for k in range(100):  # climbing at 2 m/s, PX4's 5 Hz laser: a new reading every fourth tick
        alt = 2.0 + 2.0 * k * DT
        reading = 2.0 + 2.0 * (k // 4) * 4 * DT
        heights = check.update(k * DT, np.array([reading]), np.array([reading]), px4(alt, vd=-2.0, n=1))
        assert heights.distrusted_now == ()


def test_a_laser_stuck_far_long_does_not_make_its_pairs_zero_metres_apart(tmp_path):
    """Chaos seed 30: a laser stuck at 21.9 m made eq. 4.4 give 0 m for every pair of its vehicle
    (a range shorter than the height difference), and the separation floor held the fleet."""
    code, outcome, flight = fly_with_faults(tmp_path, Fault(FaultKind.LASER_STUCK, 1, 6.6, value=21.874))
    kinds = [e.get("kind") for e in flight.events]
    assert "separation_floor" not in kinds and "laser_distrusted" in kinds, [e["text"] for e in flight.events]
    assert code == 0, outcome


def test_a_uwb_module_whose_ranges_the_gate_keeps_rejecting_is_distrusted():
    """Chaos seed 30: a module gone noisy (sigma 1.6 m) had most readings gated out, so few were
    fresh to compare with GNSS; the gate's rejections count against it."""
    check = UwbCrossCheck(4, margin_m=1.0)
    corners = np.array([[0, 0], [10, 0], [10, 10], [0, 10]], float)
    gnss = np.linalg.norm(corners[:, None] - corners[None, :], axis=2)
    uwb = gnss.copy()
    np.fill_diagonal(uwb, np.nan)
    uwb[1, :] = uwb[:, 1] = np.nan  # no reading of vehicle 1's pairs passed the gate
    gated = np.zeros((4, 4), bool)
    gated[1, [0, 2, 3]] = gated[[0, 2, 3], 1] = True
    found, ticks = [], 0
    while not found and ticks < 20:
        found += check.update(PairRanges(uwb, gated), gnss, np.full(4, 5.0))
        ticks += 1
    assert [d.vehicle for d in found] == [1] and "rejected by the range gate, on 3 of its 3 pairs;" in found[0].reason


# h_des and 0.5, 1, 2 and 3 m either side (docs/safety.md's numbers are of 0.5 m steps), and the PX4 finding's
STUCK_AT_M = [5.0 + d for d in (-3.0, -2.0, -1.0, -0.5, 0.0, 0.5, 1.0, 2.0, 3.0)] + [1.2, 9.0]


def _stuck_flight(tmp_path, value_m, mode):
    """v1's laser stuck at ``value_m`` from 14 s after the first arm (about 10 s into the mission):
    the onset (log time), v1's PX4 altitude at each mission tick from it, and the laser events."""
    faults = WorldFaults(FaultSchedule((Fault(FaultKind.LASER_STUCK, 1, 14.0, value=value_m),)))
    config = default_config()
    fleet = build_sim_fleet(config, "hover", "square", 1)
    fleet.world.set_faults(faults)
    origin = {"lat": config.sim.origin_lat, "lon": config.sim.origin_lon}
    handle = FleetHandle(fleet.vehicles, fleet.sensors, fleet.clock, "sim", origin=origin, truth=fleet.truth)
    goal = Goal(mode, config.sim.origin_lat + 20.0 / 111_132.0, config.sim.origin_lon) if mode == "goto" else Goal(mode)
    t0 = fleet.clock.now()
    asyncio.run(run_mission(config, handle, FlightPlan(goal, 25.0), tmp_path / "f.jsonl", Screen(status=False),
                            lockstep=True))
    onset = faults.onsets_s[0] - t0
    flight = read_flight_log(tmp_path / "f.jsonl")
    assert [t["phase"] for t in flight.ticks if t["t"] >= onset][0] == "mission"
    alt = np.array([t["vehicles"][1]["alt"] for t in flight.ticks if t["t"] >= onset and t["phase"] == "mission"])
    told = [e["t"] - onset for e in flight.events if e.get("kind") == "laser_distrusted" and e["vehicle"] == "v1"]
    return alt, told, flight


@pytest.mark.parametrize("mode", ["hover", "goto"])
@pytest.mark.parametrize("value_m", STUCK_AT_M)
def test_a_laser_stuck_at_any_value_keeps_px4s_altitude_within_1_5_m_of_h_des_and_is_named(tmp_path, value_m, mode):
    """By PX4's altitude (the simulator's: GNSS height, RTK, 0.1 m white) v1 stays within 1.5 m of
    h_des; it is named within 2 s when it is 0.6 m or more off h_des (the margin, or a commanded
    climb PX4 follows), else once PX4's altitude moved STUCK_DRIFT_M under the law's k_h |off| m/s
    command (eq. 4.7), and 1 s for PX4's lag and noise; stuck at h_des itself it moves nothing."""
    config = default_config()
    h_des, k_h = config.swarm.h_des, config.swarm.k_h
    alt, told, flight = _stuck_flight(tmp_path, value_m, mode)
    assert np.all(np.abs(alt - h_des) <= 1.5) and alt.max() <= config.safety.max_altitude_m, (alt.min(), alt.max())
    off = abs(value_m - h_des)
    if off == 0.0:
        assert np.all(np.abs(alt - h_des) < 0.5), (alt.min(), alt.max())
        assert told == [] or told[0] > 10.0, told  # at most once the landing moves PX4's altitude
        return
    bound_s = 2.0 if off >= 0.6 else STUCK_DRIFT_M / (k_h * off) + 1.0
    assert told and told[0] <= bound_s, (told, bound_s, [e["text"] for e in flight.events])


def test_a_gnss_offset_distrusts_that_vehicles_module_alone_and_the_guard_still_reads_uwb(tmp_path):
    """v1's GNSS offset 9.5 m away from v0 from 12 s: its module disagrees on all three pairs and is
    distrusted (the laws then steer its pairs by GNSS, pulling it 9.5 m towards v0 truly); the
    separation guard keeps UWB's range, the smaller, and pushes the pair apart at 2 m."""
    config = default_config()
    fleet = build_sim_fleet(config, "hover", "square", 1)
    away = fleet.world.pos_ned_m[1, :2] - fleet.world.pos_ned_m[0, :2]
    bearing = math.degrees(math.atan2(away[1], away[0]))
    code, outcome, flight = fly_with_faults(tmp_path, Fault(FaultKind.GNSS_OFFSET, 1, 12.0, math.inf, 9.5, bearing))
    distrusted = [e["vehicle"] for e in flight.events if e.get("kind") == "uwb_distrusted"]
    assert distrusted == ["v1"], [e["text"] for e in flight.events]
    pushed = [e for e in flight.events if e.get("kind") == "separation"]
    assert pushed and "v0 and v1 are 1.9" in pushed[0]["text"], [e["text"] for e in flight.events]
    tick = next(t for t in flight.ticks if t["t"] >= pushed[0]["t"])
    gnss = [np.array([v["lat"] * 111_132.0, v["lon"] * 111_132.0 * math.cos(math.radians(v["lat"]))])
            for v in tick["vehicles"][:2]]
    assert np.linalg.norm(gnss[0] - gnss[1]) > 8.0  # GNSS alone would have seen no one near
    truth = np.array([[[v["n"], v["e"], v["d"]] for v in t["truth"]["vehicles"][:2]] for t in flight.ticks])
    assert np.linalg.norm(truth[:, 0] - truth[:, 1], axis=-1).min() > config.safety.separation_floor_m
    assert code == 0, outcome
