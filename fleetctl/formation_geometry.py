"""The shape of a formation at rest, for either ``[swarm] law``: the one solver every layer uses.

On the bottom floor (beside ``config/``, below ``control/``) so that the fleet file's load-time
checks, the laws, preflight and the analysis of a flight log all read one geometry:

- the potential (thesis eq. 4.5-4.8): the regular N-gon at equilibrium, the numeric generalisation
  of eq. 4.9-4.10 (:func:`polygon_equilibrium_m`);
- the lattice law (``control/lattice.py``): its template, the N points of a triangular lattice of
  side ``spacing_m`` (:func:`lattice_template_m`).

:func:`rest_slots_ne_m` gives either shape as points, :func:`rest_pair_distances_m` its sorted
pair distances and :func:`formation_extent_m` its nearest-neighbour distance and radius.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

__all__ = [
    "formation_extent_m",
    "lattice_template_m",
    "polygon_equilibrium_m",
    "rest_pair_distances_m",
    "rest_slots_ne_m",
]

# centres of rotational symmetry of the triangular lattice (unit side), and the orders used there
_CENTRES = (((0.0, 0.0), (2, 3)), ((0.5, 0.0), (2,)), ((0.5, math.sqrt(3) / 6), (3,)))


def polygon_equilibrium_m(n: int, a: float, b: float, c: float) -> tuple[float, float]:
    """(side, circumradius) in metres of the regular ``n``-gon at the potential's equilibrium
    (eq. 4.9 for n = 2, 4.10 for n = 4); (0, 0) for one vehicle.

    On a circle of radius R the vehicles at chords d_k = 2 R s_k, s_k = sin(pi k / n), pull vehicle 0
    inward with sum_k f(d_k) s_k, f(d) = d (a - b exp(-d^2 / c)) (eq. 4.6). It vanishes where
    g(x) = sum_k s_k^2 (a - b exp(-4 x s_k^2 / c)) = 0, x = R^2; g rises with x, g(0) < 0 as b > a,
    and g >= 0 from x = c ln(b / a) / (4 min s_k^2) on: bisection on that bracket.
    """
    if n < 2:
        return 0.0, 0.0
    s2 = np.sin(np.pi * np.arange(1, n) / n) ** 2
    lo, hi = 0.0, c * math.log(b / a) / (4.0 * float(s2.min()))
    for _ in range(200):
        mid = 0.5 * (lo + hi)
        if float(np.sum(s2 * (a - b * np.exp(-4.0 * mid * s2 / c)))) < 0.0:
            lo = mid
        else:
            hi = mid
    radius = math.sqrt(0.5 * (lo + hi))
    return 2.0 * radius * math.sin(math.pi / n), radius


def lattice_template_m(n: int, spacing_m: float) -> NDArray[np.float64]:
    """The lattice law's template: ``n`` points (north, east metres) of a triangular lattice of side
    ``spacing_m`` nearest a centre of rotational symmetry (a lattice point, an edge's midpoint or a
    triangle's centre, whichever gives the most compact patch), the outermost partial shell taken
    in whole orbits of a rotation by 180 or 120 degrees; centred on their mean."""
    if n <= 1:
        return np.zeros((max(n, 0), 2))
    best: tuple[float, NDArray[np.float64]] | None = None
    for centre, orders in _CENTRES:
        for order in orders:
            patch = _symmetric_patch(n, np.array(centre), order)
            if patch is None:
                continue
            moment = float(np.sum(patch * patch))
            if best is None or moment < best[0] - 1e-9:
                best = (moment, patch)
    assert best is not None  # odd n around a lattice point, even n around an edge's midpoint
    return best[1] * spacing_m


def _symmetric_patch(n: int, centre: NDArray[np.float64], order: int) -> NDArray[np.float64] | None:
    """The ``n`` lattice points nearest ``centre`` with whole shells, and the last shell's points in
    whole orbits of the rotation by 360 / ``order`` degrees; None if ``n`` does not allow it."""
    m = math.ceil(math.sqrt(n)) + 3
    i, j = np.meshgrid(np.arange(-m, m + 1), np.arange(-m, m + 1))
    points = np.stack([i + 0.5 * j, (math.sqrt(3) / 2) * j], axis=-1).reshape(-1, 2) - centre
    radius = np.round(np.hypot(points[:, 0], points[:, 1]), 9)
    chosen: list[int] = []
    for r in np.unique(radius):
        shell = np.flatnonzero(radius == r)
        need = n - len(chosen)
        if len(shell) <= need:
            chosen.extend(int(k) for k in shell)
            if len(chosen) == n:
                break
            continue
        if need % order:
            return None
        step = 2 * math.pi / order
        angle = np.arctan2(points[shell, 1], points[shell, 0]) % (2 * math.pi)
        reps = shell[angle < step - 1e-9]
        reps = reps[np.argsort(angle[angle < step - 1e-9])]
        picks = reps[np.round(np.linspace(0, len(reps) - 1, need // order)).astype(int)]
        for q in picks:
            for t in range(order):
                c, s = math.cos(t * step), math.sin(t * step)
                turned = np.array([c * points[q, 0] - s * points[q, 1], s * points[q, 0] + c * points[q, 1]])
                chosen.append(int(shell[np.argmin(np.hypot(*(points[shell] - turned).T))]))
        break
    patch = points[chosen]
    return patch - patch.mean(axis=0)


def rest_slots_ne_m(n: int, law: str, a: float, b: float, c: float, spacing_m: float) -> NDArray[np.float64]:
    """Where ``n`` vehicles stand at rest (north, east metres about their centre): the lattice
    law's template (``law == "lattice"``), else the potential's regular n-gon at equilibrium."""
    if law == "lattice":
        return lattice_template_m(n, spacing_m)
    _, radius = polygon_equilibrium_m(n, a, b, c)
    angle = 2.0 * np.pi * np.arange(n) / max(n, 1)
    return radius * np.column_stack([np.cos(angle), np.sin(angle)])


def rest_pair_distances_m(n: int, law: str, a: float, b: float, c: float, spacing_m: float) -> NDArray[np.float64]:
    """The formation's pair distances at rest, sorted ascending (n (n - 1) / 2 values)."""
    slots = rest_slots_ne_m(n, law, a, b, c, spacing_m)
    i, j = np.triu_indices(n, 1)
    return np.sort(np.linalg.norm(slots[i] - slots[j], axis=-1))


def formation_extent_m(n: int, law: str, a: float, b: float, c: float, spacing_m: float) -> tuple[float, float]:
    """(nearest-neighbour distance, radius) of the formation at rest, metres; (0, 0) for one vehicle.
    The potential's are the n-gon's side and circumradius, the lattice's ``spacing_m`` and the
    template's farthest point from its centre."""
    if n < 2:
        return 0.0, 0.0
    if law == "lattice":
        slots = lattice_template_m(n, spacing_m)
        return spacing_m, float(np.linalg.norm(slots, axis=1).max())
    return polygon_equilibrium_m(n, a, b, c)
