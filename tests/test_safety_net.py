"""The safety net reads what the laws do not: lasers held against PX4's altitude, UWB modules
against GNSS, link apart from position, and exit codes that say how a flight ended."""

from __future__ import annotations

import asyncio
import math

import numpy as np
import pytest

from fleetctl.config import default_config
from fleetctl.control.step import Goal
from fleetctl.drivers.sim import build_sim_fleet
from fleetctl.flight.exit_codes import ExitCode, flight_exit_code
from fleetctl.flight.height_check import DISAGREE_PERSIST_S, HeightCrossCheck, VerticalMotion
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
