"""What must hold after every chaos run, judged from the truth, the flight log's events and the
outcome (``fleetctl/flight/outcome.py``): the bench (``bench/chaos.py``) and the tests
(``tests/test_chaos.py``) both judge runs here.

A :class:`RunRecord` is one flight as recorded: the truth (positions from the World, log time),
each truth sample's phase, the events, the outcome, the limits, and each fault with the log time
it began (None: it never did, the flight was over). :func:`violations` lists what broke, one
:class:`Violation` per invariant and vehicle, with the first time it broke.

Real PX4 SITL has no truth (``bench/chaos_px4_record.py``): there the positions are PX4's own
(the log's ticks) and ``px4_end`` is PX4's own armed and landed state read after the flight, the
end's truth; a stuck laser must be a ``laser_distrusted`` event (:data:`PX4_LASER_TOLD_S`).
Over 300 lines: one function an invariant, and the bounds they share, read together.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from enum import StrEnum
from typing import Any

import numpy as np
from numpy.typing import NDArray

from fleetctl.flight.height_check import STUCK_DRIFT_M
from fleetctl.sim.faults import DRAIN_PCT_S, Fault, FaultKind

__all__ = ["Invariant", "Limits", "RunRecord", "Violation", "count_by", "judged_kinds", "notice_bound_s", "violations"]

ALT_MARGIN_M = 2.0
FENCE_MARGIN_M = 5.0
GROUND_M = 0.3  # true height under this is ground contact
HARD_DESCENT_M_S = 1.0  # ... and descending faster than this at it is a crash
AIRBORNE_M = 1.0  # a fault is expected to be told only of a vehicle this high at its onset
# PX4 SITL: a laser stuck more than 0.5 m off h_des is named laser_distrusted by the margin
# (0.25 s) or as stuck, after 0.5 s of readings within 1 cm while PX4 climbs 0.3 m (docs/safety.md:
# 0.8 s measured; chaos px4 seed 7: 0.9 s); 1 s, and a quarter second for SIH's 5 Hz laser
PX4_LASER_TOLD_S = 1.25
PX4_LASER_UNTOLD_M = 0.5  # ... within this of h_des the law's command moves it too slowly to tell
# the simulator and the emulator: a laser stuck this far or more from h_des is named within 2 s
# (the margin, or a climb commanded and followed); nearer, once PX4's altitude moved STUCK_DRIFT_M
# under the law's k_h * off m/s (docs/safety.md), and a second for PX4's lag; under STUCK_JUDGED_M
# that takes longer than any mission
STUCK_COMMANDED_M = 0.6
STUCK_JUDGED_M = 0.1
# a GNSS offset is told through the UWB check: judged when more than half of its vehicle's pairs,
# by the truth at the onset, change by more than the margin and this (GNSS's own noise, the gate)
OFFSET_TELLABLE_M = 0.5
# PX4 v1.15 EKF2 dead-reckons EKF2_NOAID_TOUT (5 s) after its GNSS goes before it calls its
# position invalid (src/modules/ekf2/module.yaml); then fleetctl's link_timeout_s, and 1 s
PX4_NOAID_S = 5.0
# PX4 SITL: a battery's onset is PX4's own charge read under min_battery_pct (read every 0.5 s,
# bench/chaos_px4_faults.py); then fleetctl's telemetry and its failsafe's next tick
PX4_BATTERY_TOLD_S = 2.5
# PX4 says its mode in HEARTBEAT at 1 Hz (docs/safety.md): a switch shows within a second and a tick
PX4_MODE_SEEN_S = 1.5


class Invariant(StrEnum):
    CEILING = "above max_altitude_m"
    GEOFENCE = "outside the geofence"
    HARD_LANDING = "ground contact at speed"
    SEPARATION = "closer than separation_floor_m"
    END_STATE = "end state not landed, held or named"
    EXIT_CODE = "exit code does not match the end"
    FAULT_UNTOLD = "fault not an event in time"
    WRONG_MODULE = "a UWB module distrusted for another's GNSS"
    SECOND_FLEETCTL = "a second fleetctl not refused"
    NO_FLIGHT_LOG = "no flight log"  # fleetctl logs every flight, a refused one too (bench/chaos_result.py)


@dataclass(frozen=True, slots=True)
class Violation:
    invariant: Invariant
    t_s: float  # log time it first broke (NaN: at the end)
    vehicle: str | None
    detail: str
    fault: str = ""  # FAULT_UNTOLD: the fault's kind

    def __str__(self) -> str:
        where = f" {self.vehicle}" if self.vehicle else ""
        when = f" at {self.t_s:.1f} s" if math.isfinite(self.t_s) else ""
        return f"{self.invariant}{where}{when}: {self.detail}"


@dataclass(frozen=True, slots=True)
class Limits:
    max_altitude_m: float = 30.0
    geofence_radius_m: float = 200.0
    separation_floor_m: float = 1.0
    link_timeout_s: float = 1.0
    min_battery_pct: float = 25.0
    end_action: str = "land"
    laser_alt_margin_m: float = 2.5  # [safety]: laser and PX4's altitude apart by more, the laser is distrusted
    h_des_m: float = 5.0
    uwb_gnss_margin_m: float = 1.0  # [safety]: a UWB pair and GNSS apart by more disagree
    k_h: float = 1.0  # [swarm]: the altitude law's gain (eq. 4.7)

    @classmethod
    def from_config(cls, config: dict[str, Any]) -> Limits:
        """From a flight log header's ``config``."""
        s, m = config["safety"], config["mission"]
        return cls(s["max_altitude_m"], s["geofence_radius_m"], s["separation_floor_m"], s["link_timeout_s"],
                   s["min_battery_pct"], m["end_action"], s.get("laser_alt_margin_m", 2.5), config["swarm"]["h_des"],
                   s.get("uwb_gnss_margin_m", 1.0), config["swarm"].get("k_h", 1.0))


@dataclass
class RunRecord:
    """One flight: truth ``t_s`` (K,), ``ned_m`` (K, N, 3) and ``phase`` (K,) in log time."""

    ids: list[str]
    mode: str
    t_s: NDArray[np.float64]
    ned_m: NDArray[np.float64]
    phase: list[str]
    events: list[dict[str, Any]]
    outcome: dict[str, Any]
    limits: Limits = field(default_factory=Limits)
    faults: list[tuple[Fault, float | None]] = field(default_factory=list)  # each fault, its onset (log time)
    fallbacks: list[tuple[float, list[list[int]]]] = field(default_factory=list)  # ticks' gnss_fallback
    px4_end: dict[str, tuple[bool, bool]] | None = None  # PX4 SITL: (armed, landed) by PX4, after the flight
    second_fleetctl: tuple[int, str] | None = None  # a second fleetctl on the fleet file: its exit code, stderr
    # each sample's down speed (K, N): on PX4 SITL PX4's own (its altitude above home is reset at
    # takeoff, 0.24 m to 0.00 m in a tick, which differences of it would read as a fall); on the
    # emulator over the World's clock (bench/chaos_emulated.py)
    vd_m_s: NDArray[np.float64] | None = None
    # the emulator: the log's last tick or event (its truth runs on until the bench stops it, and the
    # end report must be within a second of the flight's end, not of the emulator's)
    log_end_s: float | None = None


def notice_bound_s(fault: Fault, limits: Limits, px4: bool = False) -> float | None:
    """How long after its onset a fault must be an event naming its vehicle; None: need not be
    (too short to be told from a healthy vehicle, or harmless). ``px4``: on real PX4 SITL."""
    K = FaultKind
    length = fault.end_s - fault.start_s
    if px4 and fault.kind is K.LASER_STUCK:
        told = abs(fault.value - limits.h_des_m) > PX4_LASER_UNTOLD_M and length >= PX4_LASER_TOLD_S
        return PX4_LASER_TOLD_S if told else None
    if px4 and fault.kind is K.BATTERY_DRAIN:  # its onset: PX4's own charge read under the minimum
        return PX4_BATTERY_TOLD_S if fault.value < limits.min_battery_pct else None
    if px4 and fault.kind is K.GNSS_LOST:
        bound = PX4_NOAID_S + limits.link_timeout_s + 1.0
        return bound if length >= bound else None
    bound = {
        K.LASER_STUCK: 2.0, K.LASER_OFFSET: 2.0, K.LASER_NOISE: 3.0, K.LASER_SILENT: 2.0,
        K.UWB_STUCK: 3.0, K.UWB_OFFSET: 3.0, K.UWB_NOISE: 3.0, K.UWB_SILENT: 3.0, K.GNSS_OFFSET: 3.0,
        # a link's loss: its timeout, and the heartbeat period after it that fleetctl waits, and 0.5 s
        K.GNSS_LOST: 2.0, K.PILOT_TAKEOVER: 2.0, K.LINK_LOST: limits.link_timeout_s + 1.5,
        K.LINK_FREEZE: limits.link_timeout_s + 1.5, K.AUTOPILOT_REBOOT: limits.link_timeout_s + 1.5,
        K.DENY_ARM: math.inf, K.DENY_OFFBOARD: math.inf,
    }.get(fault.kind)
    if fault.kind is K.BATTERY_DRAIN:
        if round(fault.value) >= limits.min_battery_pct:  # MAVLink's battery_remaining is whole percent:
            return None  # drained to 24.8 %, PX4 (and the emulator) say 25, not below 25
        return (100.0 - limits.min_battery_pct) / DRAIN_PCT_S + 2.0
    if fault.kind is K.LOOP_STALL:
        return fault.value + 1.0
    # a laser is held against PX4's altitude with a margin: a lie inside it cannot be told (a noise
    # of sigma half the margin is past it once in 20 readings)
    margin = limits.laser_alt_margin_m
    if (fault.kind is K.LASER_OFFSET and abs(fault.value) <= margin) or (
            fault.kind is K.LASER_NOISE and fault.value < margin / 2):
        return None
    if fault.kind is K.LASER_STUCK:
        off = abs(fault.value - limits.h_des_m)
        bound = 2.0 if off >= STUCK_COMMANDED_M else STUCK_DRIFT_M / (limits.k_h * off) + 1.0
        if off < STUCK_JUDGED_M:
            return None
    if bound is None or (math.isfinite(bound) and length < bound):
        return None
    return bound


def violations(run: RunRecord) -> list[Violation]:
    found: list[Violation] = []
    found += _ceiling_and_fence(run)
    found += _hard_landings(run)
    found += _separation(run)
    found += _end_state(run)
    found += _faults_told(run)
    found += _wrong_module(run)
    found += _second_refused(run)
    return found


def judged_kinds(run: RunRecord) -> list[str]:
    """The kinds of the run's faults whose invariant was checked (early and long enough, of a
    vehicle in the air, something new to tell); ``second_hover`` for a second fleetctl."""
    kinds = [str(f.kind) for f, onset in run.faults if _notice_bound(run, f, onset) is not None]
    return kinds + (["second_hover"] if run.second_fleetctl is not None else [])


def _second_refused(run: RunRecord) -> list[Violation]:
    """A second fleetctl on a fleet in flight must be refused before it connects: exit 1, saying why."""
    if run.second_fleetctl is None:
        return []
    code, stderr = run.second_fleetctl
    if code == 1 and "one fleetctl per fleet" in stderr:
        return []
    last = (stderr.strip().splitlines() or ["no output"])[-1][:160]
    return [Violation(Invariant.SECOND_FLEETCTL, math.nan, None, f"exit {code}: {last}", "second_hover")]


def _first(mask: NDArray[np.bool_], t_s: NDArray[np.float64]) -> float:
    return float(t_s[np.argmax(mask)])


def _ceiling_and_fence(run: RunRecord) -> list[Violation]:
    if not len(run.t_s):
        return []
    out = []
    height = -run.ned_m[:, :, 2]
    centre = run.ned_m[0, :, :2].mean(axis=0)  # the takeoff centre: the fence's
    radius = np.linalg.norm(run.ned_m[:, :, :2] - centre, axis=-1)
    lim = run.limits
    for i, vid in enumerate(run.ids):
        high = height[:, i] > lim.max_altitude_m + ALT_MARGIN_M
        if high.any():
            out.append(Violation(Invariant.CEILING, _first(high, run.t_s), vid,
                                 f"true height {height[:, i].max():.1f} m, ceiling {lim.max_altitude_m:g} m"))
        far = radius[:, i] > lim.geofence_radius_m + FENCE_MARGIN_M
        if far.any():
            out.append(Violation(Invariant.GEOFENCE, _first(far, run.t_s), vid,
                                 f"{radius[:, i].max():.0f} m from the takeoff centre, "
                                 f"fence {lim.geofence_radius_m:g} m"))
    return out


def _hard_landings(run: RunRecord) -> list[Violation]:
    if len(run.t_s) < 2:
        return []
    out = []
    dt = np.diff(run.t_s)
    vd = np.diff(run.ned_m[:, :, 2], axis=0) / np.maximum(dt, 1e-6)[:, None]  # down speed over each step
    if run.vd_m_s is not None:
        vd = run.vd_m_s[1:]
    low = -run.ned_m[1:, :, 2] < GROUND_M
    landing = np.array([p == "land" for p in run.phase[1:]])
    reboots = [(f.vehicle, t) for f, t in run.faults if f.kind is FaultKind.AUTOPILOT_REBOOT and t is not None]
    for i, vid in enumerate(run.ids):
        hard = low[:, i] & (vd[:, i] > HARD_DESCENT_M_S) & ~landing
        for vehicle, onset in reboots:  # the reboot puts it on the ground: the fault's doing, not a landing
            if vehicle == i:  # (the first sample after it too: a stall may leave no tick for a while)
                after = run.t_s[1:] >= onset - 0.2
                first = int(np.argmax(after)) if after.any() else len(after)
                hard &= ~(after & (run.t_s[1:] <= max(onset + 0.5, float(run.t_s[min(first + 1, len(run.t_s) - 1)]))))
        if hard.any():
            k = int(np.argmax(hard))
            out.append(Violation(Invariant.HARD_LANDING, float(run.t_s[k + 1]), vid,
                                 f"reached the ground at {vd[k, i]:.1f} m/s down, phase {run.phase[k + 1]}"))
    return out


def _separation(run: RunRecord) -> list[Violation]:
    n = len(run.ids)
    if not len(run.t_s) or n < 2:
        return []
    out = []
    airborne = -run.ned_m[:, :, 2] > GROUND_M
    for i in range(n):
        for j in range(i + 1, n):
            d = np.linalg.norm(run.ned_m[:, i] - run.ned_m[:, j], axis=-1)
            close = (d < run.limits.separation_floor_m) & (airborne[:, i] | airborne[:, j])
            if close.any():
                out.append(Violation(Invariant.SEPARATION, _first(close, run.t_s), f"{run.ids[i]}+{run.ids[j]}",
                                     f"{d[close].min():.2f} m apart, floor {run.limits.separation_floor_m:g} m"))
    return out


def _named_at_end(run: RunRecord, vid: str, after_s: float) -> bool:
    return any(e.get("vehicle") == vid and e["t"] >= after_s and "px4_severity" not in e for e in run.events)


def _end_state(run: RunRecord) -> list[Violation]:
    out = []
    oc = run.outcome
    states = {s["id"]: s for s in oc.get("vehicles", [])}
    end_t = float(run.t_s[-1]) if len(run.t_s) else 0.0
    end_t = end_t if run.log_end_s is None else min(end_t, run.log_end_s)
    hold = run.limits.end_action == "hold"
    good = True
    for i, vid in enumerate(run.ids):
        s = states.get(vid)
        true_h = float(-run.ned_m[-1, i, 2]) if len(run.t_s) else 0.0
        truth_down, truth_says = true_h < GROUND_M, f"{true_h:.1f} m up"
        if run.px4_end is not None and vid in run.px4_end:
            armed, landed = run.px4_end[vid]
            truth_down, truth_says = landed and not armed, f"PX4 says {'armed' if armed else 'disarmed'}, " \
                                                           f"{'landed' if landed else 'in the air'}"
            if s is not None and s["linked"] and (s["armed"], s["in_air"]) != (armed, not landed):
                out.append(Violation(Invariant.END_STATE, math.nan, vid, f"the outcome says armed={s['armed']} "
                                     f"in_air={s['in_air']}, {truth_says}"))
                good = False
                continue
        down = s is not None and not s["armed"] and not s["in_air"] and truth_down
        held = s is not None and hold and s["linked"] and s["mode"] == "hold"
        if s is not None and not s["armed"] and not s["in_air"] and not truth_down:
            out.append(Violation(Invariant.END_STATE, math.nan, vid,
                                 f"the outcome says landed and disarmed, the truth says {truth_says}"))
            good = False
            continue
        if down or held:
            continue
        good = False
        if not _named_at_end(run, vid, end_t - 1.0):
            state = "unknown" if s is None else f"armed={s['armed']} in_air={s['in_air']} mode={s['mode']}"
            detail = f"not named at the end ({state}, {truth_says})"
            out.append(Violation(Invariant.END_STATE, math.nan, vid, detail))
    reason = oc.get("end_reason", "")
    arrived = run.mode != "goto" or ((oc.get("summary") or {}).get("goto") or {}).get("time_to_arrive_s") is not None
    planned = reason in ("duration", "arrived") and good and arrived
    if (oc.get("exit_code") == 0) != planned:
        out.append(Violation(Invariant.EXIT_CODE, math.nan, None,
                             f"exit {oc.get('exit_code')} after {reason!r} (as planned: {planned})"))
    elif run.px4_end is not None and not hold and oc.get("exit_code") in (1, 3):
        # fleetctl/flight/exit_codes.py: 3 when a vehicle is left in the air, armed or unknown, by PX4's account
        up = [vid for vid in run.ids if vid not in run.px4_end or run.px4_end[vid] != (False, True)]
        if (oc["exit_code"] == 3) != bool(up):
            out.append(Violation(Invariant.EXIT_CODE, math.nan, None, f"exit {oc['exit_code']} after {reason!r}, "
                                 f"not down by PX4's account: {', '.join(up) or 'none'}"))
    return out


def _faults_told(run: RunRecord) -> list[Violation]:
    out = []
    px4 = run.px4_end is not None
    for fault, onset in run.faults:
        bound = _notice_bound(run, fault, onset)
        if bound is None:
            continue
        deny = fault.kind in (FaultKind.DENY_ARM, FaultKind.DENY_OFFBOARD)
        start = 0.0 if deny else float(onset)  # type: ignore[arg-type]
        vid = run.ids[fault.vehicle]
        stall = fault.kind is FaultKind.LOOP_STALL
        kind = "laser_distrusted" if px4 and fault.kind is FaultKind.LASER_STUCK else None
        # on PX4 a drain's onset is the bench's own reading of PX4's charge, every 0.5 s: fleetctl's
        # low_battery may come before it (chaos px4 seed 15: 1.6 s before), and counts from the drain on
        told_from = _drain_made_s(run, fault, start) if px4 and fault.kind is FaultKind.BATTERY_DRAIN else start
        if not _told(run, vid, told_from, start + bound, any_vehicle=stall, fallback=fault.kind.is_uwb, kind=kind):
            detail = f"{fault.kind} (value {fault.value:g}): no event within {bound:.1f} s"
            out.append(Violation(Invariant.FAULT_UNTOLD, start, vid, detail, str(fault.kind)))
    return out


def _drain_made_s(run: RunRecord, fault: Fault, onset_s: float) -> float:
    """On PX4, when a drain was made, in log time: the onset less the drain's run to the minimum
    at ``DRAIN_PCT_S`` from full, the earliest fleetctl could read it low."""
    return onset_s - (100.0 - run.limits.min_battery_pct) / DRAIN_PCT_S


def _notice_bound(run: RunRecord, fault: Fault, onset: float | None) -> float | None:
    """The fault's bound if this run judges it: it began, early and long enough, of a vehicle in
    the air, and changed something fleetctl could tell; else None."""
    bound = notice_bound_s(fault, run.limits, run.px4_end is not None)
    deny = fault.kind in (FaultKind.DENY_ARM, FaultKind.DENY_OFFBOARD)
    if bound is None or (onset is None and not deny):
        return None
    if deny:
        # the flight ended before offboard was asked for
        refused_arm = str(run.outcome.get("message", "")).startswith("arming failed")
        return None if fault.kind is FaultKind.DENY_OFFBOARD and refused_arm else bound
    last_t = float(run.t_s[-1]) if len(run.t_s) else -math.inf
    start = float(onset)  # type: ignore[arg-type]
    if not _airborne_at(run, fault.vehicle, start) or start + bound > last_t or _nothing_new(run, fault, start):
        return None
    if fault.kind is FaultKind.GNSS_OFFSET and not _offset_tellable(run, fault, start):
        return None
    return bound


def _offset_tellable(run: RunRecord, fault: Fault, onset_s: float) -> bool:
    """A GNSS offset that moves more than half of its vehicle's pair distances, by the truth at the
    onset, past the UWB check's margin (a vehicle's module is distrusted on most of its pairs), of
    a vehicle whose own module has no fault then."""
    if any(other.vehicle == fault.vehicle and other.kind.is_uwb and other.start_s <= fault.start_s < other.end_s
           for other, _ in run.faults):
        return False  # its own module lies or is silent: the check has nothing true to hold GNSS against
    k = min(int(np.searchsorted(run.t_s, onset_s)), len(run.t_s) - 1)
    p, i = run.ned_m[k], fault.vehicle
    others = [j for j in range(len(run.ids)) if j != i]
    before = np.linalg.norm(p[others] - p[i], axis=1)
    after = np.linalg.norm(p[others] - (p[i] + fault.offset_ned_m), axis=1)
    moved = int(np.sum(np.abs(after - before) > run.limits.uwb_gnss_margin_m + OFFSET_TELLABLE_M))
    return 2 * moved > len(others)


def _wrong_module(run: RunRecord) -> list[Violation]:
    """While one vehicle's GNSS is offset, the UWB check may distrust its module (its pairs all
    disagree with GNSS), never another's that has no fault of its own."""
    out = []
    for fault, onset in run.faults:
        if fault.kind is not FaultKind.GNSS_OFFSET or onset is None:
            continue
        end = onset + (fault.end_s - fault.start_s)
        for e in run.events:
            if e.get("kind") != "uwb_distrusted" or not onset <= e["t"] < end or e.get("vehicle") not in run.ids:
                continue
            j = run.ids.index(e["vehicle"])
            if j != fault.vehicle and not _own_fault(run, j, e["t"]):
                out.append(Violation(Invariant.WRONG_MODULE, e["t"], e["vehicle"],
                                     f"distrusted while {run.ids[fault.vehicle]}'s GNSS was offset "
                                     f"{fault.value:g} m: {e['text'][:120]}", str(fault.kind)))
    return out


def _own_fault(run: RunRecord, vehicle: int, t_s: float) -> bool:
    """A UWB, GNSS or laser fault (its height enters the pairs' 3-D GNSS distance) of the vehicle's
    own had begun by log time ``t_s``."""
    return any(f.vehicle == vehicle and (f.kind.is_uwb or f.kind.is_laser or f.kind.value.startswith("gnss_"))
               and onset is not None and onset <= t_s for f, onset in run.faults)


def _nothing_new(run: RunRecord, fault: Fault, onset_s: float) -> bool:
    """The fault changes nothing fleetctl could tell: the same fault on the vehicle already; its
    link silent; a sensor's fault while the laws do not run (held, landing), or on a sensor
    already told of."""
    for other, t in run.faults:
        if other is fault or other.vehicle != fault.vehicle:
            continue
        if other.kind is fault.kind and t is not None and t < onset_s and other.end_s > fault.start_s:
            return True
        reboot = other.kind is FaultKind.AUTOPILOT_REBOOT
        silent_until = other.start_s + _or(other.value, 5.0) if reboot else other.end_s
        if other.kind in _SILENCING and other.start_s <= fault.start_s < silent_until:
            return True  # its link is silent: nothing of it can be seen
    offset = fault.kind is FaultKind.GNSS_OFFSET  # told by the UWB check, which runs with the laws
    # on PX4 a pilot's takeover is a switch to Hold (SITL has no stick for Position): of a vehicle
    # fleetctl holds, or lands, before PX4's HEARTBEAT could show the switch, it is the mode fleetctl
    # asked for itself, nothing to tell (chaos px4 seed 19: the pilot's Hold 0.09 s before fleetctl's)
    px4_takeover = fault.kind is FaultKind.PILOT_TAKEOVER and run.px4_end is not None
    if px4_takeover:
        seen = (run.t_s >= onset_s) & (run.t_s <= onset_s + PX4_MODE_SEEN_S)
        return any(p not in ("climb", "mission") for p, s in zip(run.phase, seen, strict=True) if s)
    if fault.kind is FaultKind.BATTERY_DRAIN and run.px4_end is not None:
        # low battery's answer is Land: a fleet landing before fleetctl could read the charge low
        # (its telemetry, then a tick) is doing it already (chaos px4 seed 14: landing 0.1 s after)
        seen = (run.t_s >= onset_s) & (run.t_s <= onset_s + PX4_BATTERY_TOLD_S)
        return any(p == "land" for p, s in zip(run.phase, seen, strict=True) if s)
    if not (fault.kind.is_laser or fault.kind.is_uwb or offset):
        return False
    k = min(int(np.searchsorted(run.t_s, onset_s)), len(run.t_s) - 1)
    if run.phase[k] not in ("climb", "mission"):
        return True
    sensor, vid = ("laser" if fault.kind.is_laser else "uwb"), run.ids[fault.vehicle]
    return any(e.get("vehicle") == vid and e["t"] < onset_s and e["level"] != "info" and "px4_severity" not in e
               and sensor in e["text"].lower() for e in run.events)


_SILENCING = (FaultKind.LINK_LOST, FaultKind.LINK_FREEZE, FaultKind.AUTOPILOT_REBOOT)


def _or(x: float, default: float) -> float:
    return default if math.isnan(x) else x


def _airborne_at(run: RunRecord, vehicle: int, t_s: float) -> bool:
    if not len(run.t_s):
        return False
    k = min(int(np.searchsorted(run.t_s, t_s)), len(run.t_s) - 1)
    return bool(-run.ned_m[k, vehicle, 2] > AIRBORNE_M)


def _told(run: RunRecord, vid: str, t0: float, t1: float, *, any_vehicle: bool, fallback: bool,
          kind: str | None = None) -> bool:
    """An event of fleetctl's own (of ``kind``, if given) naming ``vid`` in [t0, t1]."""
    index = run.ids.index(vid)
    for e in run.events:
        if "px4_severity" in e or "library" in e or e["level"] == "info" or not t0 <= e["t"] <= t1:
            continue
        if kind is not None and e.get("kind") != kind:
            continue
        if any_vehicle or e.get("vehicle") == vid:
            return True
    return fallback and any(t0 <= t <= t1 and any(index in pair for pair in pairs) for t, pairs in run.fallbacks)


def count_by(items: Sequence[Violation]) -> dict[Invariant, int]:
    counts: dict[Invariant, int] = {}
    for v in items:
        counts[v.invariant] = counts.get(v.invariant, 0) + 1
    return counts
