"""Random fault campaigns (bench/chaos*.py, fleetctl/sim/faults.py): the generator, the fault model,
each invariant on a synthetic flight, and a fixed handful of seeds flown in the simulator.

A seed that violates an invariant today is marked ``xfail(strict=True)`` with the violation: when
the flight loop is mended it passes, the strict mark fails, and the mark comes off.

Over 300 lines: the generator, the fault model, each invariant and the seeds flown share the campaign's schedule and judging helpers.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from bench.chaos import section
from bench.chaos_invariants import Invariant, Limits, RunRecord, judged_kinds, notice_bound_s, violations
from bench.chaos_schedule import ADDED_KINDS, CATALOGUE, EARLIEST_S, Backend, ChaosRun, draw_run
from bench.chaos_sim import RunResult, fly_sim_run
from fleetctl.config import default_config
from fleetctl.drivers.sim import build_sim_fleet
from fleetctl.sim.faults import Fault, FaultKind, FaultSchedule, WorldFaults
from fleetctl.vehicle import CommandTimeout, FlightMode

IDS = ["v0", "v1", "v2", "v3"]

# --- the generator ---------------------------------------------------------------------------


def test_the_same_seed_draws_the_same_run_and_another_seed_another() -> None:
    assert draw_run(17) == draw_run(17)
    assert draw_run(17).as_dict() != draw_run(18).as_dict()


def test_a_run_has_one_to_three_faults_in_the_mission_and_a_mission_of_20_to_40_s() -> None:
    for seed in range(60):
        run = draw_run(seed)
        assert 20 <= run.duration_s <= 40 and run.mode in ("hover", "goto", "track")
        first = [f for f in run.schedule.faults if f.kind not in ADDED_KINDS]
        assert 1 <= len(first) <= 3 and run.schedule.faults[:len(first)] == tuple(first)
        assert len(run.schedule.faults) - len(first) <= len(ADDED_KINDS)
        for f in run.schedule.faults:
            assert 0 <= f.vehicle < 4
            if f.kind not in (FaultKind.DENY_ARM, FaultKind.DENY_OFFBOARD):
                assert EARLIEST_S <= f.start_s <= EARLIEST_S + 0.8 * run.duration_s
                assert f.end_s > f.start_s


def test_the_emulator_catalogue_has_no_loop_stall_and_its_runs_draw_none() -> None:
    assert FaultKind.LOOP_STALL not in CATALOGUE[Backend.EMULATOR]
    kinds = {f.kind for s in range(80) for f in draw_run(s, Backend.EMULATOR).schedule.faults}
    assert FaultKind.LOOP_STALL not in kinds and len(kinds) >= 10


def test_an_added_kind_leaves_every_earlier_seed_its_run_and_is_drawn_as_often_as_another() -> None:
    """Seed 30 as recorded (tests/test_safety_net.py: its laser stuck at 21.874 m from 6.6 s)."""
    assert [(str(f.kind), f.vehicle, f.start_s) for f in draw_run(30).schedule.faults] == [
        ("uwb_noise", 2, 7.12), ("laser_stuck", 1, 6.6), ("loop_stall", 3, 28.55)]
    assert draw_run(30).schedule.faults[1].value == 21.874
    offsets = [f for s in range(1, 401) for f in draw_run(s).schedule.faults if f.kind is FaultKind.GNSS_OFFSET]
    assert 25 <= len(offsets) <= 70  # 2/17 of 400 runs: 47
    assert all(1.5 <= f.value <= 6.0 and 0.0 <= f.bearing_deg <= 360.0 for f in offsets)
    px4_kinds = {f.kind for s in range(100) for f in draw_run(s, Backend.PX4).schedule.faults}
    assert FaultKind.GNSS_OFFSET not in px4_kinds


def test_a_schedule_survives_json() -> None:
    schedule = draw_run(5).schedule
    assert FaultSchedule.from_dict(schedule.as_dict()) == schedule


# --- the fault model -------------------------------------------------------------------------


def _fleet(*faults: Fault):  # noqa: ANN202
    fleet = build_sim_fleet(default_config(), "hover", "square", 3)
    fleet.world.set_faults(WorldFaults(FaultSchedule(faults, seed=1)))
    return fleet


def _arm_and_lift(fleet, height_m: float = 5.0) -> None:  # noqa: ANN001
    for ap, pos in zip(fleet.world.autopilots, fleet.world.pos_ned_m, strict=True):
        ap.arm(0.0, pos)
    fleet.world.pos_ned_m[:, 2] = -height_m
    for ap, pos in zip(fleet.world.autopilots, fleet.world.pos_ned_m, strict=True):
        ap.hold(pos)


def test_a_stuck_laser_lies_while_the_world_keeps_the_true_height() -> None:
    fleet = _fleet(Fault(FaultKind.LASER_STUCK, 1, 1.0, math.inf, 1.2))
    _arm_and_lift(fleet)
    fleet.world.step_to(2.0)
    frame = fleet.sensors.frame()
    assert frame.laser_m[1] == pytest.approx(1.2)
    assert frame.laser_m[0] == pytest.approx(5.0, abs=0.1)
    assert -fleet.world.pos_ned_m[1, 2] == pytest.approx(5.0, abs=0.05)


def test_a_silent_laser_keeps_its_last_stamp_and_a_silent_uwb_module_its_ranges() -> None:
    fleet = _fleet(Fault(FaultKind.LASER_SILENT, 2, 1.0), Fault(FaultKind.UWB_SILENT, 0, 1.0))
    _arm_and_lift(fleet)
    fleet.world.step_to(0.5)
    fleet.sensors.frame()
    fleet.world.step_to(3.0)
    frame = fleet.sensors.frame()
    assert frame.laser_stamp_s[2] < 1.0 + 0.1 and frame.laser_stamp_s[1] == pytest.approx(3.0)
    assert (frame.uwb_stamp_s[0, 1:] < 1.1).all() and (frame.uwb_stamp_s[1:, 0] < 1.1).all()
    assert frame.uwb_stamp_s[1, 2] == pytest.approx(3.0)


def test_gnss_lost_gives_no_position_and_descends_without_holding_its_place() -> None:
    fleet = _fleet(Fault(FaultKind.GNSS_LOST, 3, 1.0))
    _arm_and_lift(fleet)
    fleet.world.step_to(3.0)
    tel = fleet.vehicles[3].telemetry()
    assert math.isnan(tel.lat_deg) and not tel.is_valid
    assert tel.mode is FlightMode.LAND and fleet.vehicles[0].telemetry().mode is FlightMode.HOLD
    assert -fleet.world.pos_ned_m[3, 2] == pytest.approx(5.0 - 0.7 * 2.0, abs=0.4)  # MPC_LAND_SPEED 0.7 m/s


async def test_a_frozen_link_shows_the_last_telemetry_and_answers_no_command() -> None:
    fleet = _fleet(Fault(FaultKind.LINK_FREEZE, 0, 1.0, 3.0))
    _arm_and_lift(fleet)
    fleet.vehicles[0].connected = True
    fleet.world.step_to(0.5)
    stamp = fleet.vehicles[0].telemetry().stamp_s
    fleet.world.step_to(2.0)
    assert fleet.vehicles[0].telemetry().stamp_s == stamp
    with pytest.raises(CommandTimeout):
        await fleet.vehicles[0].land()
    fleet.world.step_to(3.5)
    assert fleet.vehicles[0].telemetry().stamp_s == pytest.approx(3.5)


async def test_refusals_hold_from_the_first_command() -> None:
    fleet = _fleet(Fault(FaultKind.DENY_ARM, 2, 0.0))
    with pytest.raises(Exception, match="Arming denied"):
        await fleet.vehicles[2].arm()
    await fleet.vehicles[1].arm()
    assert fleet.world.autopilots[1].armed and not fleet.world.autopilots[2].armed


def test_a_gnss_offset_moves_that_vehicles_fix_by_its_vector_from_its_start_and_the_world_stays_true() -> None:
    offset = Fault(FaultKind.GNSS_OFFSET, 2, 1.0, 4.0, 3.0, 90.0)  # 3 m east
    assert Fault.from_dict(offset.as_dict()) == offset
    fleet = _fleet(offset)
    _arm_and_lift(fleet)
    fleet.world.step_to(0.5)
    before = [fleet.vehicles[i].telemetry() for i in (1, 2)]
    true_before = fleet.world.pos_ned_m[2].copy()
    fleet.world.step_to(2.0)
    during = [fleet.vehicles[i].telemetry() for i in (1, 2)]
    m_per_deg_lon = 111_320.0 * math.cos(math.radians(during[1].lat_deg))
    assert (during[1].lon_deg - before[1].lon_deg) * m_per_deg_lon == pytest.approx(3.0, abs=0.3)
    assert (during[1].lat_deg - before[1].lat_deg) * 111_132.0 == pytest.approx(0.0, abs=0.3)
    assert during[1].alt_rel_m == pytest.approx(before[1].alt_rel_m, abs=0.6)  # horizontal: GNSS noise only
    assert (during[0].lon_deg - before[0].lon_deg) * m_per_deg_lon == pytest.approx(0.0, abs=0.3)
    assert np.allclose(fleet.world.pos_ned_m[2], true_before, atol=0.05)
    fleet.world.step_to(4.5)
    after = fleet.vehicles[2].telemetry()
    assert (after.lon_deg - before[1].lon_deg) * m_per_deg_lon == pytest.approx(0.0, abs=0.3)  # ended at 4 s


def test_a_battery_fault_drains_to_its_level_and_a_reboot_leaves_it_disarmed_on_the_ground() -> None:
    fleet = _fleet(Fault(FaultKind.BATTERY_DRAIN, 0, 1.0, math.inf, 12.0),
                   Fault(FaultKind.AUTOPILOT_REBOOT, 1, 1.0, math.inf, 4.0))
    _arm_and_lift(fleet)
    fleet.world.step_to(10.0)
    assert fleet.world.battery_pct(0) == pytest.approx(12.0)
    assert fleet.world.battery_pct(2) > 99.0
    assert not fleet.world.autopilots[1].armed and fleet.world.on_ground(1)
    assert fleet.world.faults.link_silent(1, 4.0) and not fleet.world.faults.link_silent(1, 5.5)


# --- each invariant, on a synthetic flight ---------------------------------------------------


def _record(ned: np.ndarray, **kw) -> RunRecord:  # noqa: ANN003
    k = len(ned)
    t = np.arange(k) * 0.1
    base = dict(ids=IDS, mode="hover", t_s=t, ned_m=ned, phase=["mission"] * (k - 3) + ["land"] * 3, events=[],
                outcome=_outcome(), limits=Limits())
    base.update(kw)
    return RunRecord(**base)


def _outcome(exit_code: int = 0, reason: str = "duration", armed: bool = False, in_air: bool = False) -> dict:
    vehicles = [{"id": v, "linked": True, "armed": armed, "in_air": in_air, "mode": "hold"} for v in IDS]
    return {"exit_code": exit_code, "end_reason": reason, "vehicles": vehicles, "summary": None}


def _square(height_m: float = 5.0, k: int = 50) -> np.ndarray:
    corners = np.array([[5.0, 5.0], [5.0, -5.0], [-5.0, -5.0], [-5.0, 5.0]])
    ned = np.zeros((k, 4, 3))
    ned[:, :, :2] = corners
    ned[:, :, 2] = -height_m
    ned[-1, :, 2] = 0.0  # landed at the end
    ned[-2, :, 2] = -0.05
    return ned


def _kinds(record: RunRecord) -> set[Invariant]:
    return {v.invariant for v in violations(record)}


def test_a_clean_synthetic_flight_breaks_nothing() -> None:
    assert violations(_record(_square())) == []


def test_the_ceiling_and_the_fence_are_judged_by_the_truth() -> None:
    ned = _square()
    ned[20:25, 1, 2] = -33.0  # 30 m ceiling + 2 m margin
    ned[30:32, 2, 0] = 300.0  # 200 m fence
    found = {(v.invariant, v.vehicle) for v in violations(_record(ned))}
    assert (Invariant.CEILING, "v1") in found and (Invariant.GEOFENCE, "v2") in found


def test_a_hard_landing_is_caught_outside_the_landing_phase_only() -> None:
    ned = _square()
    ned[20:, 0, 2] = 0.0  # from 5 m to the ground in 0.1 s
    assert Invariant.HARD_LANDING in _kinds(_record(ned))
    phase = ["mission"] * 20 + ["land"] * 30
    assert Invariant.HARD_LANDING not in _kinds(_record(ned, phase=phase))


def test_a_pair_under_the_separation_floor_is_caught() -> None:
    ned = _square()
    ned[10:12, 1] = ned[10:12, 0] + [0.5, 0.0, 0.0]
    found = [v for v in violations(_record(ned)) if v.invariant is Invariant.SEPARATION]
    assert [v.vehicle for v in found] == ["v0+v1"] and found[0].t_s == pytest.approx(1.0)


def test_a_vehicle_left_in_the_air_must_be_named_and_the_exit_code_must_say_so() -> None:
    ned = _square()
    ned[-2:, 3, 2] = -5.0  # v3 still up
    outcome = _outcome()
    outcome["vehicles"][3].update(armed=True, in_air=True)
    found = violations(_record(ned, outcome=outcome))
    assert {(v.invariant, v.vehicle) for v in found} == {(Invariant.END_STATE, "v3"), (Invariant.EXIT_CODE, None)}
    named = [{"t": 4.9, "level": "warning", "vehicle": "v3", "text": "v3 still in the air (hold, 5.0 m): land it"}]
    outcome["exit_code"] = 1
    assert violations(_record(ned, outcome=outcome, events=named)) == []


def test_an_outcome_that_says_landed_of_a_vehicle_the_truth_has_in_the_air_is_caught() -> None:
    ned = _square()
    ned[-1, 2, 2] = -4.0
    found = [v for v in violations(_record(ned)) if v.invariant is Invariant.END_STATE]
    assert [v.vehicle for v in found] == ["v2"] and "truth says 4.0 m up" in found[0].detail


def test_a_goto_ended_by_its_duration_is_not_exit_0() -> None:
    outcome = _outcome()
    outcome["summary"] = {"goto": {"time_to_arrive_s": None}}
    assert Invariant.EXIT_CODE in _kinds(_record(_square(), mode="goto", outcome=outcome))


def test_a_fault_must_be_an_event_naming_its_vehicle_within_its_bound() -> None:
    stuck = Fault(FaultKind.LASER_STUCK, 2, 1.0, math.inf, 1.2)
    record = _record(_square(), faults=[(stuck, 1.0)])
    assert [(v.invariant, v.vehicle) for v in violations(record)] == [(Invariant.FAULT_UNTOLD, "v2")]
    late = [{"t": 3.5, "level": "warning", "vehicle": "v2", "text": "laser disagrees with PX4's altitude"}]
    assert Invariant.FAULT_UNTOLD in _kinds(_record(_square(), faults=[(stuck, 1.0)], events=late))
    told = [{"t": 2.5, "level": "warning", "vehicle": "v2", "text": "laser disagrees with PX4's altitude"}]
    assert violations(_record(_square(), faults=[(stuck, 1.0)], events=told)) == []
    px4_only = [{**told[0], "px4_severity": "WARNING"}]  # PX4's text passed on is not fleetctl telling
    assert Invariant.FAULT_UNTOLD in _kinds(_record(_square(), faults=[(stuck, 1.0)], events=px4_only))


def test_short_or_harmless_faults_need_no_event() -> None:
    limits = Limits()
    assert notice_bound_s(Fault(FaultKind.LINK_FREEZE, 0, 5.0, 5.8), limits) is None  # under the link timeout
    assert notice_bound_s(Fault(FaultKind.BATTERY_DRAIN, 0, 5.0, math.inf, 40.0), limits) is None  # above 25 %
    assert notice_bound_s(Fault(FaultKind.LASER_STUCK, 0, 5.0, math.inf, 9.0), limits) == 2.0
    # inside [safety] laser_alt_margin_m (2.5 m) of PX4's altitude a laser's lie cannot be told
    assert notice_bound_s(Fault(FaultKind.LASER_OFFSET, 0, 5.0, math.inf, -2.0), limits) is None
    # a stuck laser is named within 2 s from 0.6 m off h_des (5 m), nearer once PX4's altitude moved
    # 1 m under the law's k_h * off m/s, and a second; under 0.1 m off, not within a mission
    assert notice_bound_s(Fault(FaultKind.LASER_STUCK, 0, 5.0, math.inf, 6.5), limits) == 2.0
    assert notice_bound_s(Fault(FaultKind.LASER_STUCK, 0, 5.0, math.inf, 5.25), limits) == pytest.approx(5.0)
    assert notice_bound_s(Fault(FaultKind.LASER_STUCK, 0, 5.0, 9.0, 5.25), limits) is None  # 4 s: shorter
    assert notice_bound_s(Fault(FaultKind.LASER_STUCK, 0, 5.0, math.inf, 5.05), limits) is None
    assert notice_bound_s(Fault(FaultKind.LASER_NOISE, 0, 5.0, math.inf, 1.0), limits) is None
    assert notice_bound_s(Fault(FaultKind.LASER_NOISE, 0, 5.0, math.inf, 1.5), limits) == 3.0


def test_a_gnss_offset_is_judged_when_most_of_its_pairs_move_past_the_margin_and_must_name_its_vehicle() -> None:
    along = Fault(FaultKind.GNSS_OFFSET, 0, 1.0, math.inf, 4.0, 45.0)  # v0 at (5, 5): away from all three
    told = [{"t": 2.0, "level": "warning", "vehicle": "v0", "kind": "uwb_distrusted", "text": "UWB disagrees"}]
    assert [(v.invariant, v.vehicle) for v in violations(_record(_square(), faults=[(along, 1.0)]))] == [
        (Invariant.FAULT_UNTOLD, "v0")]
    assert violations(_record(_square(), faults=[(along, 1.0)], events=told)) == []
    assert judged_kinds(_record(_square(), faults=[(along, 1.0)], events=told)) == ["gnss_offset"]
    # 1.2 m: past the 1 m margin on one pair at most, GNSS's noise and the gate aside: not tellable
    small = Fault(FaultKind.GNSS_OFFSET, 0, 1.0, math.inf, 1.2, 45.0)
    assert violations(_record(_square(), faults=[(small, 1.0)])) == []
    assert judged_kinds(_record(_square(), faults=[(small, 1.0)])) == []
    silent = Fault(FaultKind.UWB_SILENT, 0, 0.5, 9.0)  # chaos sim seed 14: its own module silent since before
    assert judged_kinds(_record(_square(), faults=[(along, 1.0), (silent, 0.5)])) == ["uwb_silent"]
    wrong = [{**told[0], "vehicle": "v1"}]
    found = violations(_record(_square(), faults=[(along, 1.0)], events=told + wrong))
    assert [(v.invariant, v.vehicle) for v in found] == [(Invariant.WRONG_MODULE, "v1")]
    own = Fault(FaultKind.UWB_NOISE, 1, 1.5, math.inf, 2.0)  # v1's module has a fault of its own
    assert violations(_record(_square(), faults=[(along, 1.0), (own, 1.5)], events=told + wrong)) == []


def test_emulator_seed_22_a_landing_at_0_7_m_s_on_jittery_wall_stamps_and_an_end_report_after_the_last_tick() -> None:
    """Chaos emulator seed 22: v1's link lost for good; PX4's model landed it at 0.7 m/s, which the
    truth's wall stamps (a step up to 20 ms off the World's) read as 1.1 m/s at the
    ground; fleetctl named it at 41.69 s and exited, the emulator stopped 1.03 s later (seed 28:
    1.13 s after a pilot's takeover was named at the end)."""
    from bench.chaos_emulated import world_down_speed_m_s

    k = 60
    world = np.arange(k) * 0.05
    wall = world + np.tile([0.0, 0.012, -0.008, 0.01], k // 4)
    ned = _square(k=k)
    ned[:, 1, 2] = np.minimum(-1.4 + 0.7 * world, 0.0)  # v1 lands at 0.7 m/s, on the ground from 2 s
    phase = ["held"] * (k - 3) + ["land"] * 3  # the others land at the end
    end = [{"t": float(wall[-1]) - 1.03, "level": "error", "vehicle": "v1", "text": "at the end: no link"}]
    outcome = _outcome(exit_code=3, reason="failsafe: link_lost")
    outcome["vehicles"][1].update(armed=True, in_air=True, linked=False, mode="offboard")
    by_wall = _record(ned, t_s=wall, phase=phase, events=end, outcome=outcome)
    assert _kinds(by_wall) == {Invariant.HARD_LANDING, Invariant.END_STATE}
    by_world = _record(ned, t_s=wall, phase=phase, events=end, outcome=outcome,
                       vd_m_s=world_down_speed_m_s(ned, world), log_end_s=end[0]["t"])
    assert violations(by_world) == []
    assert world_down_speed_m_s(ned, world)[10, 1] == pytest.approx(0.7)


def test_the_campaign_table_says_how_many_runs_judged_each_kind() -> None:
    stuck = Fault(FaultKind.LASER_STUCK, 0, 30.0, math.inf, 1.2)
    reboot = Fault(FaultKind.AUTOPILOT_REBOOT, 1, 8.0, math.inf, 4.0)
    runs = [ChaosRun(s, "hover", 30.0, "hover", None, FaultSchedule((stuck, reboot), s)) for s in (1, 2)]
    results = [RunResult(runs[0], Path("a"), 0, "duration", (), judged=("autopilot_reboot",)),
               RunResult(runs[1], Path("b"), 0, "duration", (), judged=("autopilot_reboot", "autopilot_reboot"))]
    table = section(results, Backend.SIM, "cmd", 1.0).markdown()
    assert "| fault | drawn | judged in runs | not told in time |" in table
    assert "| autopilot_reboot | 2 | 2 | 0 |" in table and "| laser_stuck | 2 | 0 | 0 |" in table


def test_a_simulator_run_says_which_of_its_faults_were_judged_as_the_other_backends_do(tmp_path: Path) -> None:
    """Seed 30: a track with a noisy UWB module at 7.1 s, a laser stuck at 6.6 s and a stalled loop
    at 28.6 s; each judged, so the chaos-sim table counts it under "judged in runs"."""
    result = fly_sim_run(draw_run(30), tmp_path)
    assert result.judged == ("uwb_noise", "laser_stuck", "loop_stall") and result.violations == ()
    table = section([result], Backend.SIM, "cmd", 1.0).markdown()
    assert "| laser_stuck | 1 | 1 | 0 |" in table and "| loop_stall | 1 | 1 | 0 |" in table


# --- seeds flown in the simulator ------------------------------------------------------------

SEEDS = [
    1, 2, 3, 4, 5, 6, 7, 8, 19, 20, 28,
    37, 137,  # a stalled control loop (0.77 s, 1.8 s): said at once
    125,  # v1's battery drained to 23 % while the fleet held: it lands
    30,  # a laser stuck at 21.9 m (it once made every pair of its vehicle "0 m apart": test_safety_net.py)
]


@pytest.mark.parametrize("seed", SEEDS)
def test_a_chaos_seed_breaks_no_invariant(seed: int, tmp_path: Path) -> None:
    result = fly_sim_run(draw_run(seed), tmp_path)
    assert result.error == ""
    assert [str(v) for v in result.violations] == []


def test_the_same_seed_flies_the_same_simulator_flight(tmp_path: Path) -> None:
    from fleetctl.flightlog import read_flight_log

    (tmp_path / "a").mkdir()
    (tmp_path / "b").mkdir()
    first, second = fly_sim_run(draw_run(3), tmp_path / "a"), fly_sim_run(draw_run(3), tmp_path / "b")
    truth = [[t["truth"] for t in read_flight_log(r.log_path).ticks] for r in (first, second)]
    assert len(truth[0]) > 400 and truth[0] == truth[1]
    assert (first.exit_code, first.end_reason) == (second.exit_code, second.end_reason)


def test_a_fault_that_changes_nothing_need_not_be_told() -> None:
    first = Fault(FaultKind.PILOT_TAKEOVER, 1, 1.0)
    again = Fault(FaultKind.PILOT_TAKEOVER, 1, 2.0)  # the pilot has it already
    told = [{"t": 1.5, "level": "warning", "vehicle": "v1", "text": "left offboard (now manual): released"}]
    assert violations(_record(_square(), faults=[(first, 1.0), (again, 2.0)], events=told)) == []
    lost = Fault(FaultKind.LINK_LOST, 3, 1.0)
    drained = Fault(FaultKind.BATTERY_DRAIN, 3, 2.0, math.inf, 10.0)  # behind a lost link: unseen
    lost_told = [{"t": 2.5, "level": "error", "vehicle": "v3", "text": "link lost (no telemetry for 1 s)"}]
    assert violations(_record(_square(), faults=[(lost, 1.0), (drained, 2.0)], events=lost_told)) == []
    stuck = Fault(FaultKind.LASER_STUCK, 2, 1.0, math.inf, 1.2)
    held = ["held"] * 47 + ["land"] * 3  # the laws do not run: a laser's lie moves nothing
    assert violations(_record(_square(), faults=[(stuck, 1.0)], phase=held)) == []


# --- the px4 backend (real PX4 SITL): its draw, its knobs, its record --------------------------


def test_the_px4_catalogue_draws_only_what_px4_sitl_can_make_hover_or_goto_of_20_to_35_s() -> None:
    from bench.chaos_schedule import MISSIONS, PX4_EARLIEST_S
    from fleetctl.geo import LocalFrame

    allowed = {FaultKind.LASER_STUCK, FaultKind.GNSS_LOST, FaultKind.BATTERY_DRAIN, FaultKind.LINK_FREEZE,
               FaultKind.PILOT_TAKEOVER}
    assert set(CATALOGUE[Backend.PX4]) == allowed
    centre = LocalFrame(*MISSIONS[Backend.PX4].centre)
    kinds, modes = set(), set()
    for seed in range(200):
        run = draw_run(seed, Backend.PX4)
        modes.add(run.mode)
        assert 20 <= run.duration_s <= 35 and run.scenario == "hover"
        if run.goal:
            d = float(np.hypot(*centre.to_ned(*run.goal)[:2]))
            assert 15.0 - 0.01 <= d <= 40.0 + 0.01, (seed, d)
        for f in run.schedule.faults:
            kinds.add(f.kind)
            assert PX4_EARLIEST_S <= f.start_s <= PX4_EARLIEST_S + 0.8 * run.duration_s
            if f.kind is FaultKind.LINK_FREEZE:
                assert 1.0 <= f.end_s - f.start_s <= 5.0 + 0.01
    assert kinds == allowed and modes == {"hover", "goto"}
    assert draw_run(7, Backend.PX4) == draw_run(7, Backend.PX4)


def test_the_px4_homes_centre_is_the_centre_of_fleetctl_sitls_four_homes() -> None:
    from bench.chaos_schedule import MISSIONS

    lat, lon = MISSIONS[Backend.PX4].centre
    assert lat == pytest.approx(45.4671160 + 0.5 * 0.00014, abs=2e-5)  # SIH's home and a 15.6 m grid
    assert lon == pytest.approx(-73.7578370 + 0.0001, abs=1e-6)


def test_each_px4_fault_is_the_knob_its_readme_names() -> None:
    from bench.chaos_px4_faults import knob_settings

    assert knob_settings(Fault(FaultKind.LASER_STUCK, 1, 3.0, math.inf, 1.2)) == [("SIH_DISTSNSR_OVR", 1.2)]
    assert knob_settings(Fault(FaultKind.GNSS_LOST, 0, 3.0)) == [("SIM_GPS_USED", 2.0)]
    # the floor first (PX4's default floor is 50 %), then the drain: 100 % in 5 s, 20 %/s as the simulator's
    assert knob_settings(Fault(FaultKind.BATTERY_DRAIN, 2, 3.0, math.inf, 14.2)) == [
        ("SIM_BAT_MIN_PCT", 14.2), ("SIM_BAT_DRAIN", 5.0)]
    assert knob_settings(Fault(FaultKind.LINK_FREEZE, 2, 3.0, 5.0)) == []


class _FakePx4:
    """What Px4Faults asks of a SitlFleet, recorded: param sets, freezes, resumes, commander modes."""

    def __init__(self) -> None:
        self.calls: list[tuple] = []
        self.params = {k: {"SIH_DISTSNSR_OVR": -1.0, "SIM_GPS_USED": 10.0, "SIM_BAT_DRAIN": 60.0,
                           "SIM_BAT_MIN_PCT": 50.0} for k in range(4)}

    remaining = 0.6  # battery_status.remaining, as px4-listener prints it
    nav_state = 14  # Offboard

    def client(self, k: int, module: str, *args: str):  # noqa: ANN201
        import subprocess

        if module == "listener":
            return subprocess.CompletedProcess([module], 0, f"    remaining: {self.remaining}\n", "")
        self.calls.append((k, module, *args))
        if module == "param" and args[0] == "set":
            self.params[k][args[1]] = float(args[2])
        if module == "commander":
            self.nav_state = {"posctl": self.nav_state, "auto:loiter": 4}[args[1]]  # no stick: posctl refused
        return subprocess.CompletedProcess([module], 0, "", "")

    def state(self, k: int, where: bool = True):  # noqa: ANN201
        from bench.px4_state import Px4State

        return Px4State(True, self.nav_state, False, True, math.nan, math.nan, math.nan)

    def param(self, k: int, name: str) -> float:
        return self.params[k][name]

    def freeze(self, k: int) -> None:
        self.calls.append((k, "SIGSTOP"))

    def resume(self, k: int) -> None:
        self.calls.append((k, "SIGCONT"))


def test_px4_faults_are_made_at_their_time_undone_at_their_end_and_every_knob_restored() -> None:
    from bench.chaos_px4_faults import Px4Faults

    fake = _FakePx4()
    faults = (Fault(FaultKind.LASER_STUCK, 1, 2.0, 5.0, 9.0), Fault(FaultKind.LINK_FREEZE, 2, 3.0, 4.5),
              Fault(FaultKind.GNSS_LOST, 2, 3.5, math.inf), Fault(FaultKind.BATTERY_DRAIN, 0, 4.0, math.inf, 20.0))
    px4 = Px4Faults(fake, faults, {k: dict(p) for k, p in fake.params.items()})  # type: ignore[arg-type]
    px4.step(1.9, landing=False)
    assert fake.calls == []
    px4.step(3.6, landing=False)  # the laser lies, px4-2 frozen: its GNSS waits for its return
    assert fake.calls == [(1, "param", "set", "SIH_DISTSNSR_OVR", "9"), (2, "SIGSTOP")]
    assert set(px4.onsets_wall) == {0, 1}
    px4.step(4.6, landing=False)  # px4-2 back, then its GNSS lost; the battery drains; the laser goes on
    assert fake.calls[2:] == [(2, "SIGCONT"), (2, "param", "set", "SIM_GPS_USED", "2"),
                              (0, "param", "set", "SIM_BAT_MIN_PCT", "20"), (0, "param", "set", "SIM_BAT_DRAIN", "5")]
    px4.step(5.0, landing=False)
    assert fake.params[1]["SIH_DISTSNSR_OVR"] == -1.0
    px4.undo_sensors()  # the landing: GNSS back, the battery stays drained
    assert fake.params[2]["SIM_GPS_USED"] == 10.0 and fake.params[0]["SIM_BAT_DRAIN"] == 5.0
    assert px4.restore() == []
    assert all(fake.params[k] == {"SIH_DISTSNSR_OVR": -1.0, "SIM_GPS_USED": 10.0, "SIM_BAT_DRAIN": 60.0,
                                  "SIM_BAT_MIN_PCT": 50.0} for k in range(4))
    assert set(px4.onsets_wall) == {0, 1, 2, 3} and not px4.notes


def test_a_pilot_takeover_is_the_mode_px4_follows_and_none_of_a_vehicle_not_in_offboard() -> None:
    from bench.chaos_px4_faults import Px4Faults

    fake = _FakePx4()
    px4 = Px4Faults(fake, (Fault(FaultKind.PILOT_TAKEOVER, 3, 2.0),), {})  # type: ignore[arg-type]
    px4.step(2.5, landing=False)  # PX4 refuses Position without a stick: Hold, as a pilot's switch
    assert fake.calls == [(3, "commander", "mode", "posctl"), (3, "commander", "mode", "auto:loiter")]
    assert set(px4.onsets_wall) == {0} and px4.notes == ["px4-3 did not follow mode posctl"]
    fake.calls.clear()
    px4 = Px4Faults(fake, (Fault(FaultKind.PILOT_TAKEOVER, 3, 2.0),), {})  # type: ignore[arg-type]
    px4.step(2.5, landing=False)  # in Hold already (the fleet holds): no takeover of fleetctl's to tell
    assert fake.calls == [] and px4.onsets_wall == {}
    assert px4.notes == ["px4-3 not in Offboard at the takeover's posctl: not made"]


def test_a_takeover_is_not_made_once_fleetctl_holds_the_vehicle_during_the_refused_position() -> None:
    """Chaos px4 seed 19: PX4 refused Position for a second, fleetctl held the fleet meanwhile (another
    vehicle's failsafe), and the pilot's Hold 20 ms later changed nothing to tell."""
    from bench.chaos_px4_faults import Px4Faults

    class HeldMeanwhile(_FakePx4):
        def client(self, k: int, module: str, *args: str):  # noqa: ANN202
            done = super().client(k, module, *args)
            if args[:2] == ("mode", "posctl"):
                self.nav_state = 4  # fleetctl's own Hold came while PX4 refused Position
            return done

    fake = HeldMeanwhile()
    px4 = Px4Faults(fake, (Fault(FaultKind.PILOT_TAKEOVER, 1, 2.0),), {})  # type: ignore[arg-type]
    px4.step(2.5, landing=False)
    assert fake.calls == [(1, "commander", "mode", "posctl")] and px4.onsets_wall == {}
    assert px4.notes == ["px4-1 did not follow mode posctl", "px4-1 not in Offboard at the takeover's auto:loiter: "
                                                             "not made"]


def test_on_px4_a_takeover_of_a_vehicle_fleetctl_holds_already_is_not_judged() -> None:
    """The records of chaos px4 seed 19: the pilot's Hold at 2.0 s and the fleet held by fleetctl
    from 1.9 s (its first flight) or from 2.1 s (its replay, before PX4's HEARTBEAT could show the
    pilot's switch): nothing to tell. The same takeover in the mission must be told within 2 s."""
    takeover = Fault(FaultKind.PILOT_TAKEOVER, 1, 2.0)
    down = {v: (False, True) for v in IDS}
    ned = _square(4.0)
    held = ["mission"] * 19 + ["held"] * 28 + ["land"] * 3
    assert violations(_record(ned, phase=held, px4_end=down, faults=[(takeover, 2.0)])) == []
    assert judged_kinds(_record(ned, phase=held, px4_end=down, faults=[(takeover, 2.0)])) == []
    held_after = ["mission"] * 21 + ["held"] * 26 + ["land"] * 3
    assert violations(_record(ned, phase=held_after, px4_end=down, faults=[(takeover, 2.0)])) == []
    held_late = ["mission"] * 36 + ["held"] * 11 + ["land"] * 3  # held 1.6 s after: it could have been told
    assert [v.invariant for v in violations(_record(ned, phase=held_late, px4_end=down, faults=[(takeover, 2.0)]))] \
        == [Invariant.FAULT_UNTOLD]
    found = violations(_record(ned, px4_end=down, faults=[(takeover, 2.0)]))
    assert [(v.invariant, v.vehicle) for v in found] == [(Invariant.FAULT_UNTOLD, "v1")]


def test_a_drain_begins_for_the_invariants_when_px4_reads_the_charge_under_the_minimum() -> None:
    from bench.chaos_px4_faults import Px4Faults

    fake = _FakePx4()
    drain = Fault(FaultKind.BATTERY_DRAIN, 1, 2.0, math.inf, 10.0)
    px4 = Px4Faults(fake, (drain,), {k: dict(p) for k, p in fake.params.items()}, 25.0)  # type: ignore[arg-type]
    px4.step(2.1, landing=False)
    assert 0 in px4.onsets_wall and px4.onset_wall(0) is None  # the knobs set, PX4 reads 60 %
    fake.remaining = 0.2
    px4._battery_read = 0.0  # the next reading is due
    px4.step(3.0, landing=False)
    assert px4.onset_wall(0) == px4.low_wall[0] >= px4.onsets_wall[0]
    (flown, onset), = px4.as_flown(px4.onsets_wall[0] - 10.0)
    assert flown.start_s == onset == pytest.approx(px4.low_wall[0] - px4.onsets_wall[0] + 10.0)
    assert flown.end_s == math.inf and flown.value == 10.0


def test_on_px4_a_drain_is_told_from_its_making_and_not_judged_when_the_fleet_lands_before_it_could_be() -> None:
    """Chaos px4 seed 15: fleetctl said low_battery 1.6 s before the bench's own reading of PX4's
    charge (its onset); seed 14: the held fleet began its landing 0.1 s after the onset."""
    drain = Fault(FaultKind.BATTERY_DRAIN, 1, 2.0, math.inf, 16.8)
    down = {v: (False, True) for v in IDS}
    ned = _square(4.0)
    early = [{"t": 0.4, "level": "error", "vehicle": "v1", "kind": "low_battery", "text": "battery 23 % below 25 %"}]
    assert violations(_record(ned, px4_end=down, faults=[(drain, 2.0)], events=early)) == []
    found = violations(_record(ned, px4_end=down, faults=[(drain, 2.0)]))
    assert [(v.invariant, v.fault) for v in found] == [(Invariant.FAULT_UNTOLD, "battery_drain")]
    before = [{**early[0], "t": -2.0}]  # before the drain could have been read low: not its telling
    assert [v.invariant for v in violations(_record(ned, px4_end=down, faults=[(drain, 2.0)], events=before))] == [
        Invariant.FAULT_UNTOLD]
    landing = ["mission"] * 21 + ["land"] * 29
    assert violations(_record(ned, phase=landing, px4_end=down, faults=[(drain, 2.0)])) == []
    assert judged_kinds(_record(ned, phase=landing, px4_end=down, faults=[(drain, 2.0)])) == []


def test_on_px4_a_stuck_laser_is_told_within_1_25_s_unless_within_half_a_metre_of_h_des() -> None:
    limits = Limits(h_des_m=4.0)
    assert notice_bound_s(Fault(FaultKind.LASER_STUCK, 0, 5.0, math.inf, 1.2), limits, px4=True) == 1.25
    assert notice_bound_s(Fault(FaultKind.LASER_STUCK, 0, 5.0, math.inf, 4.4), limits, px4=True) is None
    # the simulator: named once PX4's altitude moved 1 m under the law's 0.4 m/s, and a second
    assert notice_bound_s(Fault(FaultKind.LASER_STUCK, 0, 5.0, math.inf, 4.4), limits) == pytest.approx(3.5)
    assert notice_bound_s(Fault(FaultKind.LASER_STUCK, 0, 5.0, math.inf, 6.0), limits, px4=True) == 1.25
    assert notice_bound_s(Fault(FaultKind.GNSS_LOST, 0, 5.0, math.inf), limits, px4=True) == 7.0  # EKF2 5 s
    # a warning that is not laser_distrusted does not tell a stuck laser on PX4
    ned = _square(4.0)
    events = [{"t": 3.0, "level": "warning", "vehicle": "v1", "text": "laser of v1 disagrees", "kind": "x"}]
    end = {v: (False, True) for v in IDS}
    record = _record(ned, events=events, limits=limits, faults=[(Fault(FaultKind.LASER_STUCK, 1, 2.0, math.inf, 1.2),
                                                                 2.5)], px4_end=end)
    assert _kinds(record) == {Invariant.FAULT_UNTOLD}
    events[0]["kind"] = "laser_distrusted"
    assert violations(record) == []


def test_on_px4_the_end_is_judged_against_px4s_own_state() -> None:
    ned = _square(4.0)
    ned[-1, :, 2] = 0.6  # PX4's altitude above home after landing is off (-0.67 m measured, docs/safety.md)
    down = {v: (False, True) for v in IDS}
    assert violations(_record(ned, px4_end=down)) == []
    armed = {**down, "v2": (True, True)}  # the outcome says disarmed, PX4 says armed
    found = [v for v in violations(_record(ned, px4_end=armed)) if v.invariant is Invariant.END_STATE]
    assert [v.vehicle for v in found] == ["v2"] and "PX4 says armed, landed" in found[0].detail
    assert Invariant.EXIT_CODE in _kinds(_record(ned, px4_end=armed))  # exit 0 with a vehicle armed


def test_a_px4_record_takes_positions_from_the_ticks_and_an_unknown_one_as_nan() -> None:
    from bench.chaos_px4_record import px4_record
    from bench.px4_state import Px4State
    from fleetctl.flightlog import FlightLog

    def vehicle(lat: float | None, alt: float) -> dict:
        return {"id": "x", "lat": lat, "lon": None if lat is None else 7.0, "alt": alt}

    safety = {"max_altitude_m": 30.0, "geofence_radius_m": 200.0, "separation_floor_m": 1.0, "link_timeout_s": 1.0,
              "min_battery_pct": 25.0, "laser_alt_margin_m": 3.5}
    config = {"safety": safety, "mission": {"end_action": "land"}, "swarm": {"h_des": 4.0}}
    header = {"type": "header", "mode": "hover", "vehicles": ["a", "b"], "origin": {"lat": 45.0, "lon": 7.0},
              "config": config}
    ticks = [{"type": "tick", "t": 0.0, "phase": "climb", "vehicles": [vehicle(45.0, 0.1), vehicle(45.0001, 0.2)]},
             {"type": "tick", "t": 0.05, "phase": "mission", "vehicles": [vehicle(45.0, 4.0), vehicle(None, 3.9)]}]
    log = FlightLog(path=Path("synthetic.jsonl"), header=header, ticks=ticks, events=[])
    state = Px4State(armed=False, nav_state=4, landed=True, preflight_ok=True, lat=math.nan, lon=math.nan,
                     alt_m=math.nan)
    record = px4_record(log, {"exit_code": 0}, [], {0: state, 1: state})
    assert record.ned_m.shape == (2, 2, 3)
    assert record.ned_m[1, 0, 2] == pytest.approx(-4.0) and record.ned_m[0, 1, 0] == pytest.approx(11.1, abs=0.1)
    assert np.isnan(record.ned_m[1, 1, :2]).all() and record.ned_m[1, 1, 2] == pytest.approx(-3.9)
    assert record.px4_end == {"a": (False, True), "b": (False, True)} and record.phase == ["climb", "mission"]
    assert record.limits.h_des_m == 4.0 and record.limits.laser_alt_margin_m == 3.5


def test_a_second_fleetctl_is_drawn_on_px4_only_and_must_be_refused_naming_why() -> None:
    assert all(draw_run(s, b).second_hover_s is None for s in range(100) for b in (Backend.SIM, Backend.EMULATOR))
    drawn = [r for r in (draw_run(s, Backend.PX4) for s in range(100)) if r.second_hover_s is not None]
    assert 15 <= len(drawn) <= 45 and all(2.0 <= r.second_hover_s <= 2.0 + 0.8 * r.duration_s for r in drawn)
    refused = "error: px4-1: its link udpin://127.0.0.1:14545 is held by fleetctl hover (pid 7); one fleetctl per fleet"
    assert violations(_record(_square(), second_fleetctl=(1, refused))) == []
    found = violations(_record(_square(), second_fleetctl=(0, "every vehicle landed and disarmed")))
    assert [(v.invariant, v.fault) for v in found] == [(Invariant.SECOND_FLEETCTL, "second_hover")]
    assert "exit 0: every vehicle landed" in found[0].detail


def test_on_px4_exit_3_is_said_exactly_when_px4_has_a_vehicle_armed_or_in_the_air() -> None:
    ned = _square(4.0)
    down = {v: (False, True) for v in IDS}
    up = {**down, "v1": (True, False)}
    outcome_up = _outcome(exit_code=3, reason="duration")
    outcome_up["vehicles"][1].update(armed=True, in_air=True)
    assert violations(_record(ned, px4_end=up, outcome=outcome_up, events=[
        {"t": 4.8, "level": "error", "vehicle": "v1", "text": "v1 still in the air"}])) == []
    outcome_1 = _outcome(exit_code=1, reason="failsafe: low battery")
    outcome_1["vehicles"][1].update(armed=True, in_air=True)
    found = [v for v in violations(_record(ned, px4_end=up, outcome=outcome_1)) if v.invariant is Invariant.EXIT_CODE]
    assert len(found) == 1 and "not down by PX4's account: v1" in found[0].detail
    found = violations(_record(ned, px4_end=down, outcome=_outcome(exit_code=3, reason="failsafe: x")))
    assert [v.invariant for v in found] == [Invariant.EXIT_CODE] and "account: none" in found[0].detail


# --- a refusal's log, and no log at all -------------------------------------------------------


def _refused(path: Path, reason: str = "preflight failed") -> dict:
    """A refusal as fleetctl writes it (fleetctl/flight/refusal.py): its log at ``path``, its outcome."""
    from fleetctl.control.step import Goal
    from fleetctl.flight.refusal import Refusal, refused_flight

    code, outcome = refused_flight(default_config(), Goal("hover"), path, Refusal(reason, "v1 armable: not armable"))
    assert code == 1
    return outcome


def test_a_refusal_is_a_log_saying_refused_and_no_log_at_all_is_a_violation_on_every_backend(tmp_path: Path) -> None:
    """The old rule read a missing log as a refusal: no violation. A refusal now writes a log whose
    header says ``refused``; a run with no log is fleetctl's or the harness's failure, named."""
    import json
    import subprocess

    from bench.chaos_emulated import judged_run as judged_emulated
    from bench.chaos_px4 import Px4Ending
    from bench.chaos_px4 import judged_run as judged_px4
    from bench.chaos_px4_faults import Px4Faults
    from bench.chaos_result import unflown_result

    run = draw_run(3, Backend.EMULATOR)
    refused_log = tmp_path / "refused.jsonl"
    outcome = _refused(refused_log)
    missing = tmp_path / "never-written.jsonl"
    faults = Px4Faults(_FakePx4(), (), {})  # type: ignore[arg-type]
    truth = tmp_path / "no-truth"  # a refusal is judged without the emulator's truth

    def judge(path: Path, said: dict) -> list:
        stdout = json.dumps(said) + "\n"
        results = [unflown_result(run, path, said),
                   judged_emulated(run, path, subprocess.CompletedProcess(["fleetctl"], said["exit_code"], stdout, ""),
                                   truth),
                   judged_px4(run, path, Px4Ending(said["exit_code"], stdout, "", {}), faults)]
        assert all(r is not None for r in results)
        return results  # type: ignore[return-value]

    for result in judge(refused_log, outcome):
        assert (result.exit_code, result.end_reason, result.violations) == (1, "preflight failed", ())
    for result in judge(missing, {**outcome, "flight_log": None}):
        assert [v.invariant for v in result.violations] == [Invariant.NO_FLIGHT_LOG]
        assert f"{missing} was not written (exit 1, 'preflight failed'" in str(result.violations[0])
    for result in judge(refused_log, {**outcome, "exit_code": 0}):  # a refusal must exit 1
        assert [v.invariant for v in result.violations] == [Invariant.EXIT_CODE]
        assert "a refusal ('preflight failed' by its log) ended exit 0" in result.violations[0].detail
    table = section(judge(missing, outcome)[:1], Backend.EMULATOR, "cmd", 1.0).markdown()
    assert "| no flight log | 1 | 3 |" in table
