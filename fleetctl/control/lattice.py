"""Formation keeping for any N: a triangular lattice held edge by edge (``[swarm] law = "lattice"``).

The thesis's potential (eq. 4.5-4.8) makes every vehicle attract every other one; with N vehicles
the attraction of N - 1 neighbours outgrows the repulsion and the fleet packs itself together
(docs/control.md "Formations for any N"). This law is distance-based formation control
over a rigid graph (Anderson, Yu, Fidan, Hendrickx, IEEE Control Systems 2008; Oh, Park, Ahn,
Automatica 2015), in four parts:

1. The template (:func:`~fleetctl.formation_geometry.lattice_template_m`, beside the potential's
   N-gon, so that the fleet file's checks read the same shape): the N points of a triangular lattice of side
   ``spacing_m`` nearest a centre of rotational symmetry (a lattice point, an edge's midpoint or a
   triangle's centre, whichever gives the most compact patch), taking the outermost partial shell
   in whole orbits of a rotation by 180 or 120 degrees. Rotational symmetry about its centroid
   makes UWB tracking's eq. 4.14 vanish at the centroid, so tracking keeps the centre (the mean of
   all vehicles, eq. 4.11-4.12) on the body.
2. The slots (:func:`assign_slots`): the vehicles go to the template's points by the assignment of
   least total squared distance (``scipy.optimize.linear_sum_assignment``), the template centred
   on the fleet's mean GNSS position and turned to the best of 18 headings; once when the formation
   starts, again whenever a vehicle leaves or rejoins it.
3. Forming (after each assignment): every vehicle flies straight to its slot by GNSS position,
   v_i = k_f (c + s_i - p_i) about the fleet's centre c, all scaled by one factor so that the
   fastest stays within the speed limit: synchronous straight paths. With the assignment of least
   squared distance two such paths never close in on each other below a b / sqrt(a^2 + b^2), a
   and b the pair's distance at the start and at the slots (Turpin, Michael, Kumar, IJRR 2014):
   3.1 m for vehicles 4 m apart going to a 5 m lattice. Once every vehicle is within a quarter
   spacing of its slot, the formation holds by UWB:
4. Holding (:func:`lattice_velocity_ne`): every pair of slots at most two spacings apart is an edge
   (lengths spacing, sqrt(3) spacing and 2 spacing: a rigid graph for every N, checked by
   tests/test_formations.py), and each edge is a spring, v_i = k_s sum_j (d_ij - d*_ij) u_ij, with
   the distances d_ij from UWB and the lasers (eq. 4.4, GNSS where no UWB range is fresh) and the
   unit vectors u_ij from GNSS (eq. 4.2, 4.3): the inputs of eq. 4.6, with the pair force
   f(d) = k_s (d - d*) on the graph's edges instead of the potential's on every pair. A pair that
   is no edge but closer than ``spacing_m`` is pushed apart the same way. In both phases the sum
   over i of v_i is zero: the law moves no centre, and go-to (eq. 4.13) and tracking (eq.
   4.14-4.15) add to it.
"""

from __future__ import annotations

import importlib
import math
from dataclasses import dataclass, replace

import numpy as np
from numpy.typing import NDArray

from fleetctl.formation_geometry import lattice_template_m
from fleetctl.geo import LocalFrame

__all__ = [
    "EDGE_REACH",
    "LatticeGains",
    "LatticeState",
    "assign_slots",
    "edge_lengths_m",
    "lattice_template_m",
    "lattice_velocity_ne",
    "load_assignment_solver",
]

EDGE_REACH = 2.0  # template pairs at most this many spacings apart are edges
FORMING_GAIN = 0.5  # 1/s: forming, the speed toward the slot per metre from it
FORMED_WITHIN = 0.25  # spacings: every vehicle this close to its slot ends forming
# template headings tried by the assignment: every template is symmetric under a half or a third
# of a turn, so half a turn covers them all
_HEADINGS_DEG = np.arange(0.0, 180.0, 10.0)


@dataclass(frozen=True, slots=True)
class LatticeGains:
    """``spacing_m``: the lattice's side, every vehicle's nearest-neighbour distance at rest;
    ``k_s`` (1/s): the speed per metre of an edge's length error."""

    spacing_m: float
    k_s: float


@dataclass(frozen=True, slots=True)
class LatticeState:
    """The slot assignment: for which vehicles (``members``), each one's slot (north, east metres
    from the template's centre; NaN for non-members), the N x N edge lengths (NaN: no edge), and
    whether the fleet is still ``forming`` (flying to its slots) or holds the lattice."""

    members: tuple[bool, ...] = ()
    slot_ne_m: NDArray[np.float64] | None = None
    edge_m: NDArray[np.float64] | None = None
    forming: bool = True


def edge_lengths_m(slot_ne_m: NDArray[np.float64], spacing_m: float) -> NDArray[np.float64]:
    """N x N: the length of the edge between two slots at most ``EDGE_REACH`` spacings apart, NaN
    for other pairs, for non-slots (NaN rows) and on the diagonal."""
    d = np.linalg.norm(slot_ne_m[:, None, :] - slot_ne_m[None, :, :], axis=-1)
    edge = (d <= EDGE_REACH * spacing_m * (1 + 1e-6)) & (d > 0)
    return np.where(edge, d, np.nan)


def load_assignment_solver() -> None:
    """Import scipy's assignment solver now, before arming: ``scipy.optimize`` costs about 24 MB and
    0.25 s, which the first lattice tick must not wait for, and which a fleet flying the potential
    law never needs (``bench/RESULTS.md``'s memory column)."""
    importlib.import_module("scipy.optimize")


def assign_slots(pos_ne_m: NDArray[np.float64], template_ne_m: NDArray[np.float64]) -> NDArray[np.float64]:
    """Each vehicle's slot (rows as ``pos_ne_m``): the template centred on the vehicles' mean,
    turned to the heading and assigned by the matching of least total squared distance."""
    from scipy.optimize import linear_sum_assignment  # a flight loads it before arming: load_assignment_solver

    centred = pos_ne_m - pos_ne_m.mean(axis=0)
    best_cost, best = math.inf, template_ne_m
    for heading in np.radians(_HEADINGS_DEG):
        c, s = math.cos(heading), math.sin(heading)
        turned = template_ne_m @ np.array([[c, s], [-s, c]])
        cost = np.sum((centred[:, None, :] - turned[None, :, :]) ** 2, axis=-1)
        rows, cols = linear_sum_assignment(cost)
        total = float(cost[rows, cols].sum())
        if total < best_cost - 1e-9:
            best_cost, best = total, turned[cols[np.argsort(rows)]]
    return best


def _centred_ne_m(
    lat_deg: NDArray[np.float64], lon_deg: NDArray[np.float64], members: NDArray[np.intp]
) -> NDArray[np.float64]:
    """The members' horizontal GNSS positions about their mean, metres (north, east)."""
    frame = LocalFrame(float(np.mean(lat_deg[members])), float(np.mean(lon_deg[members])))
    pos = frame.to_ned(lat_deg[members], lon_deg[members])[:, :2]
    return pos - pos.mean(axis=0)


def _assigned(
    lat_deg: NDArray[np.float64], lon_deg: NDArray[np.float64], active: NDArray[np.bool_], gains: LatticeGains
) -> LatticeState:
    n = len(active)
    slots = np.full((n, 2), np.nan)
    members = np.flatnonzero(active)
    if len(members):
        template = lattice_template_m(len(members), gains.spacing_m)
        slots[members] = assign_slots(_centred_ne_m(lat_deg, lon_deg, members), template)
    return LatticeState(tuple(bool(a) for a in active), slots, edge_lengths_m(slots, gains.spacing_m))


def _forming_ne(state: LatticeState, centred_ne_m: NDArray[np.float64], members: NDArray[np.intp],
                spacing_m: float, max_speed_m_s: float) -> NDArray[np.float64] | None:
    """Forming: every member (at ``centred_ne_m`` about their mean) straight to its slot,
    synchronously; None once all are within ``FORMED_WITHIN`` spacings of their slots."""
    assert state.slot_ne_m is not None
    error = state.slot_ne_m[members] - centred_ne_m
    worst = float(np.max(np.linalg.norm(error, axis=1)))
    if worst < FORMED_WITHIN * spacing_m:
        return None
    velocity = np.zeros((len(state.members), 2))
    velocity[members] = FORMING_GAIN * error * min(1.0, max_speed_m_s / (FORMING_GAIN * worst))
    return velocity


def lattice_velocity_ne(
    dist_m: NDArray[np.float64],
    unit_ne: NDArray[np.float64],
    lat_deg: NDArray[np.float64],
    lon_deg: NDArray[np.float64],
    active: NDArray[np.bool_],
    *,
    gains: LatticeGains,
    state: LatticeState,
    max_speed_m_s: float = math.inf,
) -> tuple[NDArray[np.float64], LatticeState]:
    """Horizontal formation velocity (north, east) of every vehicle, N x 2, and the law's state.

    ``dist_m[i, j]``: the pair's horizontal distance (eq. 4.4, GNSS fallback); ``unit_ne[i, j]``:
    unit vector from i toward j (eq. 4.3); positions (GNSS) place the slots and steer the forming.
    The slots are assigned again, and the fleet forms again, when the ``active`` vehicles change;
    inactive vehicles get zero. ``max_speed_m_s``: the fastest forming speed (the speed limit less
    what go-to or tracking adds), so that the limits do not bend the forming paths.
    """
    act = np.asarray(active, bool)
    lat, lon = np.asarray(lat_deg, float), np.asarray(lon_deg, float)
    if state.members != tuple(bool(a) for a in act) or state.edge_m is None:
        state = _assigned(lat, lon, act, gains)
    members = np.flatnonzero(act)
    if state.forming and len(members):
        centred = _centred_ne_m(lat, lon, members)
        forming = _forming_ne(state, centred, members, gains.spacing_m, max_speed_m_s)
        if forming is not None:
            return forming, state
    if state.forming:
        state = replace(state, forming=False)
    assert state.edge_m is not None
    n = len(act)
    pair = act[:, None] & act[None, :] & ~np.eye(n, dtype=bool)
    d = np.nan_to_num(np.asarray(dist_m, float))
    edge = pair & np.isfinite(state.edge_m)
    crowding = pair & ~edge & (d < gains.spacing_m)
    error = np.where(edge, d - np.nan_to_num(state.edge_m), 0.0) + np.where(crowding, d - gains.spacing_m, 0.0)
    velocity = gains.k_s * np.einsum("ij,ijk->ik", error, unit_ne)
    return np.where(act[:, None], velocity, 0.0), state
