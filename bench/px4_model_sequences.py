"""The command sequences ``python -m bench px4-model`` sends to PX4 SITL and to the simulator's
PX4 model: velocity steps of several sizes on each axis, ramps, a turn, and the setpoints one
vehicle of a PX4 tracking flight was sent (``bench/data/px4_track_setpoints.json``).

Each :class:`Segment` is a named stretch of one continuous flight (at 10 m, after the climb), its
command a function of the time since the segment began; a step segment also says which axis
stepped, for the 63 % time.
"""

from __future__ import annotations

import json
import math
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

__all__ = ["CLIMB_S", "Segment", "commands_at", "segments"]

TRACK_SETPOINTS = Path(__file__).resolve().parent / "data" / "px4_track_setpoints.json"
CLIMB_S = 8.0  # up at 1.25 m/s from the ground, then 2 s still: the sequences start at about 7.5 m
Command = Callable[[float], tuple[float, float, float]]


@dataclass(frozen=True)
class Segment:
    name: str
    duration_s: float
    command: Command
    step_axis: int = -1  # 0 north, 1 east, 2 down: a step from 0 at the segment's start; -1 not a step
    step_size_m_s: float = 0.0


def _const(vn: float, ve: float, vd: float) -> Command:
    return lambda _t: (vn, ve, vd)


def _step(axis: int, size: float, hold_s: float, rest_s: float) -> list[Segment]:
    v = [0.0, 0.0, 0.0]
    v[axis] = size
    name = f"step {'NED'[axis]} {size:+g} m/s"
    return [Segment(name, hold_s, _const(*v), axis, size), Segment(f"{name}: back to 0", rest_s, _const(0, 0, 0),
                                                                    axis, -size)]


def _ramp(peak: float, accel: float, hold_s: float) -> Segment:
    rise = peak / accel

    def command(t: float) -> tuple[float, float, float]:
        if t < rise:
            v = accel * t
        elif t < rise + hold_s:
            v = peak
        else:
            v = max(0.0, peak - accel * (t - rise - hold_s))
        return (v, 0.0, 0.0)

    return Segment(f"ramp N 0-{peak:g}-0 m/s at {accel:g} m/s2", 2 * rise + hold_s + 4.0, command)


def _turn(speed: float, rate_deg_s: float, duration_s: float) -> Segment:
    def command(t: float) -> tuple[float, float, float]:
        a = math.radians(rate_deg_s * t)
        return (speed * math.cos(a), speed * math.sin(a), 0.0)

    return Segment(f"turn {speed:g} m/s at {rate_deg_s:g} deg/s", duration_s, command)


def _track() -> Segment:
    data = json.loads(TRACK_SETPOINTS.read_text())
    rows = np.array(data["t_vn_ve_vd"], float)

    def command(t: float) -> tuple[float, float, float]:
        k = min(int(np.searchsorted(rows[:, 0], t, side="right")) - 1, len(rows) - 1)
        return tuple(float(x) for x in rows[max(k, 0), 1:])  # type: ignore[return-value]

    return Segment("PX4 tracking flight's setpoints", float(rows[-1, 0]) + 4.0, command)


def segments() -> list[Segment]:
    """Every segment, in flight order (about 190 s); the vehicle is back at rest between them."""
    out = [Segment("hover", 3.0, _const(0, 0, 0))]
    out += _step(0, 1.0, 6.0, 6.0) + _step(0, 3.0, 7.0, 7.0) + _step(0, 5.0, 8.0, 8.0)
    out += _step(1, 2.0, 6.0, 6.0) + _step(1, -4.0, 8.0, 8.0)
    out += _step(2, -1.0, 5.0, 5.0) + _step(2, 1.0, 5.0, 5.0)
    out.append(_ramp(4.0, 1.0, 4.0))
    out.append(_ramp(4.0, 3.0, 4.0))
    out.append(_turn(3.0, 30.0, 14.0))
    out.append(Segment("after the turn", 5.0, _const(0, 0, 0)))
    out.append(_track())
    return out


def commands_at(t_s: np.ndarray, segs: list[Segment]) -> tuple[np.ndarray, np.ndarray]:
    """The (n, 3) command at each time since the first segment began, and each time's segment index."""
    starts = np.cumsum([0.0] + [s.duration_s for s in segs])
    index = np.clip(np.searchsorted(starts, t_s, side="right") - 1, 0, len(segs) - 1)
    cmd = np.array([segs[k].command(float(t - starts[k])) for t, k in zip(t_s, index, strict=True)])
    return cmd, index
