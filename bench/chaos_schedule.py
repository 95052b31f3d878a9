"""One chaos run, drawn from a seed: a mission (hover, goto or track, 20-40 s) and 1-3 faults of
``fleetctl/sim/faults.py``'s catalogue on random vehicles, at random times and with random values.

The same seed gives the same :class:`ChaosRun` (and in the lockstep simulator the same flight):
every draw comes from ``random.Random(seed)``, in a fixed order.

Times are seconds after the fleet's first arm (the schedule's zero, ``sim/faults.py``); the climb
to 5 m takes about 6 s, so a fault begins between :data:`EARLIEST_S` and 80 % of the mission. Values
are drawn where a fault can be told from the truth: a stuck laser reads 0.6-2.5 m (short) or
8-25 m (long), an offset is 1.5-4 m either way, noise 0.5-2 m; UWB stuck 1-6 m or 16-40 m (away
from the 10.3 m of the formation), offsets 2-6 m, noise 1.5-3 m; a battery drains to 5-35 %
(above the 25 % minimum: nothing to tell); a frozen link lasts 0.5-5 s, a reboot's boot 3-8 s, a
stall of the control loop 0.5-3 s; a GNSS offset 1.5-6 m horizontally, any bearing.

Kinds added to the catalogue after its first campaigns (:data:`ADDED_KINDS`) are drawn from a
stream of their own, ``random.Random(f"added:{seed}")``, each with the chance of any other kind
(:func:`_added_chance`), as one more fault: every earlier seed keeps the mission and the faults it drew
(the recorded campaigns and the seeds of ``tests/test_chaos.py`` stay the runs they were), and a
run has 1-3 faults of the first catalogue and at most one of each added kind.

The px4 backend (real PX4 SITL, ``bench/chaos_px4.py``) draws from its own, smaller catalogue and
mission space: hover or goto (no UWB on SIH, so no track), 20-35 s, a goal 15-40 m from the centre
of ``fleetctl sitl``'s homes; a frozen autopilot 1-5 s; in about a third of the runs a second
``fleetctl hover`` on the same fleet file; and its times count from the mission's first tick
(:data:`PX4_EARLIEST_S` on), since only the flight log says when the mission began.
The simulator's and the emulator's draws are unchanged by it: the same random calls in the same order.
"""

from __future__ import annotations

import math
import random
from dataclasses import dataclass, field
from enum import StrEnum
from typing import Any

from fleetctl.sim.faults import Fault, FaultKind, FaultSchedule
from fleetctl.sitl.launcher import home_e7

__all__ = ["CATALOGUE", "EARLIEST_S", "MISSIONS", "Backend", "ChaosRun", "MissionSpace", "draw_run"]

EARLIEST_S = 6.0  # the climb's usual length: faults begin in the mission
PX4_EARLIEST_S = 2.0  # PX4: times count from the mission's first tick, the climb is behind it
SECOND_HOVER_P = 0.3  # px4: how often a run also starts a second fleetctl on its fleet file
ORIGIN = (45.0628, 7.6621)  # the simulator's origin ([sim] origin_lat, origin_lon)
M_PER_DEG_LAT = 111_132.0


class Backend(StrEnum):
    SIM = "sim"
    EMULATOR = "emulator"
    PX4 = "px4"


ADDED_KINDS = (FaultKind.GNSS_OFFSET,)
CATALOGUE: dict[Backend, tuple[FaultKind, ...]] = {
    Backend.SIM: tuple(FaultKind),
    # the emulator's fleetctl is another process: its control loop cannot be stalled from here
    Backend.EMULATOR: tuple(k for k in FaultKind if k is not FaultKind.LOOP_STALL),
    # what PX4 SITL's own knobs make (../shared/px4-sitl/README.md, bench/chaos_px4_faults.py):
    # SIH_DISTSNSR_OVR, SIM_GPS_USED, SIM_BAT_DRAIN / SIM_BAT_MIN_PCT, SIGSTOP, px4-commander
    Backend.PX4: (FaultKind.LASER_STUCK, FaultKind.GNSS_LOST, FaultKind.BATTERY_DRAIN, FaultKind.LINK_FREEZE,
                  FaultKind.PILOT_TAKEOVER),
}


@dataclass(frozen=True, slots=True)
class MissionSpace:
    """What a backend's missions are drawn from: modes, length (s), a goto goal's distance (m)
    from ``centre`` (lat, lon)."""

    modes: tuple[str, ...]
    duration_s: tuple[int, int]
    goal_m: tuple[float, float]
    centre: tuple[float, float]


def _px4_homes_centre(n: int = 4) -> tuple[float, float]:
    """The centre of ``fleetctl sitl -n n``'s homes (``fleetctl/sitl/launcher.py``), where a
    fleet of PX4 SITL starts."""
    homes = [home_e7(k, n) for k in range(n)]
    return sum(h[0] for h in homes) * 1e-7 / n, sum(h[1] for h in homes) * 1e-7 / n


MISSIONS: dict[Backend, MissionSpace] = {
    Backend.SIM: MissionSpace(("hover", "goto", "track"), (20, 40), (15.0, 50.0), ORIGIN),
    Backend.EMULATOR: MissionSpace(("hover", "goto", "track"), (20, 40), (15.0, 50.0), ORIGIN),
    # no UWB on PX4 SITL (its README): no track; shorter flights, goals well inside the 200 m fence
    Backend.PX4: MissionSpace(("hover", "goto"), (20, 35), (15.0, 40.0), _px4_homes_centre()),
}


@dataclass(frozen=True, slots=True)
class ChaosRun:
    """What one seed flies: the mission and its faults."""

    seed: int
    mode: str  # hover | goto | track
    duration_s: float
    scenario: str  # the body's motion (track), else "hover"
    goal: tuple[float, float] | None  # goto: lat, lon
    schedule: FaultSchedule = field(default_factory=FaultSchedule)
    # px4: a second ``fleetctl hover`` on the same fleet file this long after the mission began
    # (it must be refused, exit 1, the first flying on); None: none
    second_hover_s: float | None = None

    def as_dict(self) -> dict[str, Any]:
        d = {"seed": self.seed, "mode": self.mode, "duration_s": self.duration_s, "scenario": self.scenario,
             "goal": list(self.goal) if self.goal else None, "schedule": self.schedule.as_dict()}
        return d if self.second_hover_s is None else {**d, "second_hover_s": self.second_hover_s}

    def describe(self) -> str:
        faults = ", ".join(f"{f.kind}@v{f.vehicle} {f.start_s:.1f}s" for f in self.schedule.faults)
        second = "" if self.second_hover_s is None else f", second hover {self.second_hover_s:.1f}s"
        return f"{self.mode} {self.duration_s:.0f}s: {faults}{second}"


def draw_run(seed: int, backend: Backend = Backend.SIM, vehicles: int = 4) -> ChaosRun:
    """The run of ``seed``: its mission, then 1-3 faults of ``backend``'s catalogue."""
    rng = random.Random(seed)
    space = MISSIONS[backend]
    mode = rng.choice(space.modes)
    duration = float(rng.randint(*space.duration_s))
    scenario = rng.choice(("line", "broken", "random", "circle")) if mode == "track" else "hover"
    goal = None
    if mode == "goto":
        bearing, dist = rng.uniform(0.0, 2 * math.pi), rng.uniform(*space.goal_m)
        centre = space.centre
        lat = centre[0] + dist * math.cos(bearing) / M_PER_DEG_LAT
        lon = centre[1] + dist * math.sin(bearing) / (M_PER_DEG_LAT * math.cos(math.radians(centre[0])))
        goal = (round(lat, 7), round(lon, 7))
    kinds = tuple(k for k in CATALOGUE[backend] if k not in ADDED_KINDS)
    faults = tuple(_draw_fault(rng, rng.choice(kinds), vehicles, duration, backend)
                   for _ in range(rng.randint(1, 3)))
    added = random.Random(f"added:{seed}")
    for kind in (k for k in CATALOGUE[backend] if k in ADDED_KINDS):
        if added.random() < _added_chance(len(kinds)):
            faults += (_draw_fault(added, kind, vehicles, duration, backend),)
    second = None
    if backend is Backend.PX4 and rng.random() < SECOND_HOVER_P:  # drawn last: the faults' draws stay as they were
        second = round(rng.uniform(PX4_EARLIEST_S, PX4_EARLIEST_S + 0.8 * duration), 2)
    return ChaosRun(seed, mode, duration, scenario, goal, FaultSchedule(faults, seed=seed), second)


def _added_chance(first_kinds: int) -> float:
    """An added kind's chance in a run: that of one kind of the first catalogue (2 faults a run on average)."""
    return 2.0 / first_kinds


def _draw_fault(rng: random.Random, kind: FaultKind, vehicles: int, duration_s: float,
                backend: Backend = Backend.SIM) -> Fault:
    vehicle = rng.randrange(vehicles)
    earliest = PX4_EARLIEST_S if backend is Backend.PX4 else EARLIEST_S
    start = round(rng.uniform(earliest, earliest + 0.8 * duration_s), 2)
    lasting = round(start + rng.uniform(3.0, 15.0), 2) if rng.random() < 0.5 else math.inf
    K = FaultKind
    if kind is K.LASER_STUCK:
        value = rng.uniform(0.6, 2.5) if rng.random() < 0.5 else rng.uniform(8.0, 25.0)
    elif kind in (K.LASER_OFFSET, K.UWB_OFFSET):
        low, high = (1.5, 4.0) if kind is K.LASER_OFFSET else (2.0, 6.0)
        value = rng.choice((-1.0, 1.0)) * rng.uniform(low, high)
    elif kind is K.LASER_NOISE:
        value = rng.uniform(0.5, 2.0)
    elif kind is K.UWB_STUCK:
        value = rng.uniform(1.0, 6.0) if rng.random() < 0.5 else rng.uniform(16.0, 40.0)
    elif kind is K.UWB_NOISE:
        value = rng.uniform(1.5, 3.0)
    elif kind is K.BATTERY_DRAIN:
        value, lasting = rng.uniform(5.0, 35.0), math.inf
    elif kind is K.LINK_FREEZE:  # PX4: SIGSTOP of the whole autopilot, 1-5 s
        value = math.nan
        lasting = round(start + rng.uniform(*((1.0, 5.0) if backend is Backend.PX4 else (0.5, 5.0))), 2)
    elif kind is K.AUTOPILOT_REBOOT:
        value, lasting = rng.uniform(3.0, 8.0), math.inf
    elif kind is K.LOOP_STALL:
        value, lasting = rng.uniform(0.5, 3.0), math.inf
    elif kind is K.GNSS_OFFSET:
        value = rng.uniform(1.5, 6.0)
        return Fault(kind, vehicle, start, lasting, round(value, 3), round(rng.uniform(0.0, 360.0), 1))
    else:  # laser / UWB silent, GNSS lost, takeover, refusals, link lost: no value
        value = math.nan
        if kind in (K.LINK_LOST, K.PILOT_TAKEOVER, K.DENY_ARM, K.DENY_OFFBOARD):
            lasting = math.inf
    if kind in (K.DENY_ARM, K.DENY_OFFBOARD):
        start = 0.0
    return Fault(kind, vehicle, start, lasting, round(value, 3) if math.isfinite(value) else value)
