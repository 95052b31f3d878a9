"""The laws' parameters: the thesis's gains (table 5.1) and the limits, one frozen object for a flight."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from fleetctl.control.feedforward import FeedforwardGains
from fleetctl.control.lattice import LatticeGains, lattice_template_m
from fleetctl.control.limits import CommandLimits
from fleetctl.control.swarm import equilibrium_polygon_distances

__all__ = ["ControlParams", "SwarmGains", "TrackGains", "YawGains", "formation_pair_distances_m"]


@dataclass(frozen=True, slots=True)
class SwarmGains:
    """Eq. 4.5-4.7: attraction ``a``, repulsion ``b`` (> a), range ``c`` (m^2), altitude gain
    ``k_h`` (1/s) toward ``h_des`` (m). ``law``: the horizontal formation law, ``"potential"``
    (eq. 4.6 with a, b, c) or ``"lattice"`` (control/lattice.py, with ``lattice``)."""

    a: float
    b: float
    c: float
    k_h: float
    h_des: float
    law: str = "potential"
    lattice: LatticeGains | None = None


def formation_pair_distances_m(n: int, gains: SwarmGains) -> NDArray[np.float64]:
    """The pair distances of ``n`` vehicles in formation at rest, sorted ascending (n (n - 1) / 2):
    the potential's regular n-gon at equilibrium (eq. 4.9-4.10), or the lattice law's template."""
    if gains.law == "lattice" and gains.lattice is not None:
        slots = lattice_template_m(n, gains.lattice.spacing_m)
        i, j = np.triu_indices(n, 1)
        return np.sort(np.linalg.norm(slots[i] - slots[j], axis=-1))
    return equilibrium_polygon_distances(n, gains.a, gains.b, gains.c)


@dataclass(frozen=True, slots=True)
class TrackGains:
    """Eq. 4.13-4.15: goto gain ``k_p``; UWB tracking ``beta``, ``gamma``; limit ``v_max``; and
    how many fresh tag ranges tracking needs. ``law``: ``"thesis"`` (eq. 4.14-4.15) or
    ``"feedforward"`` (control/feedforward.py, with ``feedforward``)."""

    k_p: float
    beta: float
    gamma: float
    v_max: float
    min_vehicles: int
    law: str = "thesis"
    feedforward: FeedforwardGains = field(default_factory=FeedforwardGains)


@dataclass(frozen=True, slots=True)
class YawGains:
    """Eq. 4.16-4.18: gain ``rho`` ((deg/s)/deg); below ``v_th`` (m/s) headings are held."""

    rho: float
    v_th: float


@dataclass(frozen=True, slots=True)
class ControlParams:
    swarm: SwarmGains
    track: TrackGains
    yaw: YawGains
    limits: CommandLimits
    min_separation_m: float  # the separation guard pushes closer pairs apart
