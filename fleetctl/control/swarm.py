"""Formation keeping by artificial potential (thesis eq. 4.5-4.10).

The potential of vehicle i, J_i = sum_j (a d_ij^2 / 2 + (b c / 2) exp(-d_ij^2 / c)) (eq. 4.5), has
a quadratic attraction and an exponential repulsion; its negative gradient is the pair force
f(d) = d (a - b exp(-d^2 / c)), positive (toward j) when far, negative (away) when close.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from fleetctl.control.finite import nan_to_zero
from fleetctl.formation_geometry import rest_pair_distances_m

__all__ = [
    "altitude_velocity_up",
    "equilibrium_distance_pair",
    "equilibrium_polygon_distances",
    "equilibrium_side_square",
    "pair_force",
    "swarm_velocity_horizontal",
    "swarm_velocity_ned",
]


def pair_force(d_m: NDArray[np.float64], a: float, b: float, c: float) -> NDArray[np.float64]:
    """f(d) = d (a - b exp(-d^2/c)): the speed (m/s) toward the other vehicle (eq. 4.6)."""
    return d_m * (a - b * np.exp(-(d_m * d_m) / c))


def swarm_velocity_horizontal(
    dist_m: NDArray[np.float64],
    unit_ne: NDArray[np.float64],
    a: float,
    b: float,
    c: float,
    active: NDArray[np.bool_] | None = None,
) -> NDArray[np.float64]:
    """Horizontal swarm velocity (north, east) of every vehicle, shape (N, 2) (eq. 4.6).

    ``dist_m[i, j]``: horizontal distance of the pair; ``unit_ne[i, j]``: unit vector from i toward
    j. Only pairs of ``active`` vehicles count; inactive vehicles get zero.
    """
    n = len(dist_m)
    act = np.ones(n, bool) if active is None else np.asarray(active, bool)
    mask = act[:, None] & act[None, :] & ~np.eye(n, dtype=bool)
    force = np.where(mask, pair_force(nan_to_zero(dist_m), a, b, c), 0.0)
    return np.einsum("ij,ijk->ik", force, unit_ne)


def altitude_velocity_up(height_m: NDArray[np.float64], h_des: float, k_h: float) -> NDArray[np.float64]:
    """Climb rate (m/s, up positive) holding the swarm altitude: k_h (h_des - h) (eq. 4.7)."""
    return k_h * (h_des - np.asarray(height_m, float))


def swarm_velocity_ned(
    dist_m: NDArray[np.float64],
    unit_ne: NDArray[np.float64],
    height_m: NDArray[np.float64],
    a: float,
    b: float,
    c: float,
    *,
    k_h: float,
    h_des: float,
    active: NDArray[np.bool_] | None = None,
) -> NDArray[np.float64]:
    """The full swarm velocity (north, east, down), shape (N, 3) (eq. 4.8): the potential's
    (``a``, ``b``, ``c``) horizontal part and the altitude law's (``k_h``, ``h_des``) vertical one."""
    horizontal = swarm_velocity_horizontal(dist_m, unit_ne, a, b, c, active)
    down = -altitude_velocity_up(height_m, h_des, k_h)
    return np.column_stack([horizontal, down])


def equilibrium_distance_pair(a: float, b: float, c: float) -> float:
    """Equilibrium distance of two vehicles: sqrt(c ln(b / a)) (eq. 4.9)."""
    return math.sqrt(c * math.log(b / a))


def equilibrium_side_square(a: float, b: float, c: float) -> float:
    """Side of the four-vehicle square at equilibrium (eq. 4.10)."""
    return math.sqrt(c * math.log(2 * b / (math.sqrt(b * b + 8 * a * b) - b)))


def equilibrium_polygon_distances(n: int, a: float, b: float, c: float) -> NDArray[np.float64]:
    """Pair distances of the regular n-gon at equilibrium, sorted ascending (n (n - 1) / 2 values):
    the numeric generalisation of eq. 4.9-4.10, solved by
    :func:`fleetctl.formation_geometry.polygon_equilibrium_m` (one solver for every layer)."""
    return rest_pair_distances_m(n, "potential", a, b, c, 0.0)
