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
stall of the control loop 0.5-3 s.
"""

from __future__ import annotations

import math
import random
from dataclasses import dataclass, field
from enum import StrEnum
from typing import Any

from fleetctl.sim.faults import Fault, FaultKind, FaultSchedule

__all__ = ["CATALOGUE", "EARLIEST_S", "Backend", "ChaosRun", "draw_run"]

EARLIEST_S = 6.0  # the climb's usual length: faults begin in the mission
ORIGIN = (45.0628, 7.6621)  # the simulator's origin ([sim] origin_lat, origin_lon)
M_PER_DEG_LAT = 111_132.0


class Backend(StrEnum):
    SIM = "sim"
    EMULATOR = "emulator"
    PX4 = "px4"


CATALOGUE: dict[Backend, tuple[FaultKind, ...]] = {
    Backend.SIM: tuple(FaultKind),
    # the emulator's fleetctl is another process: its control loop cannot be stalled from here
    Backend.EMULATOR: tuple(k for k in FaultKind if k is not FaultKind.LOOP_STALL),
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

    def as_dict(self) -> dict[str, Any]:
        return {"seed": self.seed, "mode": self.mode, "duration_s": self.duration_s, "scenario": self.scenario,
                "goal": list(self.goal) if self.goal else None, "schedule": self.schedule.as_dict()}

    def describe(self) -> str:
        faults = ", ".join(f"{f.kind}@v{f.vehicle} {f.start_s:.1f}s" for f in self.schedule.faults)
        return f"{self.mode} {self.duration_s:.0f}s: {faults}"


def draw_run(seed: int, backend: Backend = Backend.SIM, vehicles: int = 4) -> ChaosRun:
    """The run of ``seed``: its mission, then 1-3 faults of ``backend``'s catalogue."""
    rng = random.Random(seed)
    mode = rng.choice(("hover", "goto", "track"))
    duration = float(rng.randint(20, 40))
    scenario = rng.choice(("line", "broken", "random", "circle")) if mode == "track" else "hover"
    goal = None
    if mode == "goto":
        bearing, dist = rng.uniform(0.0, 2 * math.pi), rng.uniform(15.0, 50.0)
        lat = ORIGIN[0] + dist * math.cos(bearing) / M_PER_DEG_LAT
        lon = ORIGIN[1] + dist * math.sin(bearing) / (M_PER_DEG_LAT * math.cos(math.radians(ORIGIN[0])))
        goal = (round(lat, 7), round(lon, 7))
    kinds = CATALOGUE[backend]
    faults = tuple(_draw_fault(rng, rng.choice(kinds), vehicles, duration) for _ in range(rng.randint(1, 3)))
    return ChaosRun(seed, mode, duration, scenario, goal, FaultSchedule(faults, seed=seed))


def _draw_fault(rng: random.Random, kind: FaultKind, vehicles: int, duration_s: float) -> Fault:
    vehicle = rng.randrange(vehicles)
    start = round(rng.uniform(EARLIEST_S, EARLIEST_S + 0.8 * duration_s), 2)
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
    elif kind is K.LINK_FREEZE:
        value = math.nan
        lasting = round(start + rng.uniform(0.5, 5.0), 2)
    elif kind is K.AUTOPILOT_REBOOT:
        value, lasting = rng.uniform(3.0, 8.0), math.inf
    elif kind is K.LOOP_STALL:
        value, lasting = rng.uniform(0.5, 3.0), math.inf
    else:  # laser / UWB silent, GNSS lost, takeover, refusals, link lost: no value
        value = math.nan
        if kind in (K.LINK_LOST, K.PILOT_TAKEOVER, K.DENY_ARM, K.DENY_OFFBOARD):
            lasting = math.inf
    if kind in (K.DENY_ARM, K.DENY_OFFBOARD):
        start = 0.0
    return Fault(kind, vehicle, start, lasting, round(value, 3) if math.isfinite(value) else value)
