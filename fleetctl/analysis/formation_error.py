"""The formation's error in the steady state, over the vehicles in the formation at each tick.

A vehicle that left the formation (its link lost, landed on low battery, taken by a pilot: the
tick's ``active``) no longer counts: the laws re-form the rest into the equilibrium of that many
(``control/step.py``; the regular polygon of n' vehicles, eq. 4.9-4.10, or the lattice law's
template of n'), and that is what they are judged against. Pair distance errors are taken over
the pairs whose two vehicles are in the formation, the altitude error over its vehicles.

Each change of the formation is followed by a re-forming transient, :data:`REFORM_S`, that is
not judged: measured in the simulator (``python -m bench.reform_transient``: 4 vehicles hovering,
one landed on low battery at 20 s of the mission, the three re-forming into the triangle), the
triangle's worst pair error stays below 0.05 m from 4.5 s after the change with the simulator's
``[sim] velocity_tau_s`` = 0.3 s, and from 9.45 s with 1.1 s (PX4 SIH's measured 1.02-1.15 s,
docs/report.md "How the vehicles followed their setpoints"). A change during the transient
starts it again. Nor is the ``[safety] link_timeout_s`` before a change judged: a vehicle whose
link froze, or whose autopilot restarted, leaves the laws only when its position is that old
(``flight/inputs.py``), and until then the log holds its last position while it flies on or falls
(a PX4 restarted in the simulator fell to the ground in that second: altitude error 5 m). The
steady window's ticks left are cut into stretches of one set of vehicles, each judged against
its own equilibrium (:class:`FormationStretch`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from fleetctl.analysis.arrays import FlightArrays
from fleetctl.config import SwarmConfig
from fleetctl.formation_geometry import rest_pair_distances_m

__all__ = [
    "REFORM_S",
    "FormationErrors",
    "FormationStretch",
    "change_times_s",
    "expected_pair_distances_m",
    "formation_errors",
    "judged_ticks",
]

REFORM_S = 10.0  # not judged after each change of the formation: the re-forming transient


@dataclass(frozen=True)
class FormationStretch:
    """A run of judged steady-state ticks with one set of vehicles in the formation."""

    vehicles: tuple[str, ...]  # their ids, in formation order
    start_s: float  # mission time of its first tick
    end_s: float  # ... of its last tick
    expected_distances_m: tuple[float, ...]  # that many vehicles' sorted pair distances at rest
    distance_error_mean_m: float  # mean |sorted pair distance - expected| (NaN: fewer than 2 vehicles)
    distance_error_max_m: float


@dataclass(frozen=True)
class FormationErrors:
    """The steady state's formation numbers over the judged ticks (NaN where none was judged)."""

    distance_error_mean_m: float
    distance_error_max_m: float
    side_range_m: tuple[float, float]  # min and max of the n' shortest pairs of each tick
    altitude_error_max_m: float
    altitude_error_mean_m: float
    stretches: tuple[FormationStretch, ...]


def expected_pair_distances_m(n: int, swarm: SwarmConfig) -> NDArray[np.float64]:
    """The sorted pair distances of ``n`` vehicles at rest under the flight's ``[swarm]`` law
    (``analysis/logged_config.py``): the potential's N-gon at equilibrium (eq. 4.9-4.10), or the
    lattice law's template (a log written before ``law`` existed takes its default, the potential)."""
    return rest_pair_distances_m(n, swarm.law, swarm.a, swarm.b, swarm.c, swarm.spacing_m)


def change_times_s(t_s: NDArray[np.float64], active: NDArray[np.bool_]) -> NDArray[np.float64]:
    """The times of the ticks at which the set of vehicles in the formation differs from the tick before."""
    changed = np.any(active[1:] != active[:-1], axis=1)
    return t_s[1:][changed]


def judged_ticks(
    t_s: NDArray[np.float64], changes_s: NDArray[np.float64], reform_s: float, before_s: float = 0.0
) -> NDArray[np.bool_]:
    """Per tick: at least ``reform_s`` after the latest change at or before it (or no change
    before it), and not within ``before_s`` before the next change."""
    if not len(changes_s):
        return np.ones(len(t_s), bool)
    k = np.searchsorted(changes_s, t_s, side="right") - 1
    since = t_s - changes_s[np.maximum(k, 0)]
    nxt = np.minimum(k + 1, len(changes_s) - 1)
    until = np.where(k + 1 < len(changes_s), changes_s[nxt] - t_s, np.inf)
    return ((k < 0) | (since >= reform_s - 1e-9)) & (until > before_s + 1e-9)


def formation_errors(
    arr: FlightArrays, judged: NDArray[np.bool_], swarm: SwarmConfig, ids: list[str], mission_start_s: float
) -> FormationErrors:
    """Pair distance, side and altitude errors over ``arr``'s ``judged`` ticks, each tick over its
    vehicles in the formation against the equilibrium of that many (``swarm``: the flight's
    ``[swarm]`` section). A fleet of one has no pairs: its pair errors are 0, as before.
    Stretches' times are mission times (``mission_start_s``: the mission's first tick), to the ms."""
    pos = arr.pos_ned_m
    active = arr.active if arr.active is not None else np.ones(pos.shape[:2], bool)
    none = 0.0 if pos.shape[1] < 2 else math.nan
    errors: list[NDArray[np.float64]] = []
    sides: list[NDArray[np.float64]] = []
    heights: list[NDArray[np.float64]] = []
    stretches = []
    for run in _runs(judged, active):
        members = np.flatnonzero(active[run[0]])
        n = len(members)
        expected = expected_pair_distances_m(n, swarm)
        mean = worst = math.nan
        if n >= 2:
            i, j = np.triu_indices(n, 1)
            ne = pos[run][:, members, :2]
            dist = np.sort(np.linalg.norm(ne[:, i] - ne[:, j], axis=-1), axis=1)
            err = np.abs(dist - expected)
            errors.append(err.ravel())
            sides.append(dist[:, :n].ravel())
            mean, worst = float(err.mean()), float(err.max())
        heights.append(np.abs(-pos[run][:, members, 2] - swarm.h_des).ravel())
        stretches.append(
            FormationStretch(
                vehicles=tuple(ids[m] for m in members),
                start_s=round(float(arr.t_s[run[0]] - mission_start_s), 3),
                end_s=round(float(arr.t_s[run[-1]] - mission_start_s), 3),
                expected_distances_m=tuple(float(x) for x in expected),
                distance_error_mean_m=mean,
                distance_error_max_m=worst,
            )
        )
    err_all = np.concatenate(errors) if errors else np.zeros(0)
    side_all = np.concatenate(sides) if sides else np.zeros(0)
    height_all = np.concatenate(heights) if heights else np.zeros(0)
    return FormationErrors(
        distance_error_mean_m=float(err_all.mean()) if err_all.size else none,
        distance_error_max_m=float(err_all.max()) if err_all.size else none,
        side_range_m=(float(side_all.min()), float(side_all.max())) if side_all.size else (none, none),
        altitude_error_max_m=float(height_all.max()) if height_all.size else math.nan,
        altitude_error_mean_m=float(height_all.mean()) if height_all.size else math.nan,
        stretches=tuple(stretches),
    )


def _runs(judged: NDArray[np.bool_], active: NDArray[np.bool_]) -> list[NDArray[np.intp]]:
    """The judged ticks as runs of consecutive ticks with one set of vehicles in the formation."""
    idx = np.flatnonzero(judged)
    if not len(idx):
        return []
    cut = (np.diff(idx) > 1) | np.any(active[idx[1:]] != active[idx[:-1]], axis=1)
    return np.split(idx, np.flatnonzero(cut) + 1)
