"""The ``[swarm]`` law's formation as far as the fleet file can tell it, and its load-time check.

``control/`` holds the laws, above the fleet file in the layers; what a rule needs of them is here:
the lattice law's radius (a bound on the template of ``control/lattice.py``, held to it for
N = 1..200 by tests/test_formations.py) and the law's checks. A fleet file is refused if its law
would hold the fleet closer than ``[safety] min_separation_m``: the potential by its N-gon at
equilibrium (eq. 4.9-4.10, :func:`~fleetctl.config.rules.formation_geometry_m`), the lattice by its
worst steady pair, 0.8 x ``spacing_m`` (issue 13); and the lattice if it does not fit inside the
geofence (``rules.py`` checks the potential's N-gon against it).
"""

from __future__ import annotations

import math

from fleetctl.config.fields import ConfigError
from fleetctl.config.rules import formation_geometry_m
from fleetctl.config.schema import FleetConfig

__all__ = ["LATTICE_WORST_PAIR", "check_swarm", "lattice_radius_m"]

LATTICE_WORST_PAIR = 0.8  # the lattice law keeps every pair at least this many spacings apart at rest
MANY_FLEET_FILE = "configs/sim-many.toml"


def lattice_radius_m(n: int, spacing_m: float) -> float:
    """At least the circumradius of the lattice law's ``n``-vehicle template: a disc of ``n``
    triangles' worth of area, sqrt(sqrt(3) n / (2 pi)) spacings, plus half a spacing."""
    if n < 2:
        return 0.0
    return spacing_m * (math.sqrt(math.sqrt(3) * n / (2 * math.pi)) + 0.5)


def check_swarm(config: FleetConfig, source: str) -> None:
    """Raise :class:`ConfigError` if the ``[swarm]`` law would pack the fleet below
    ``[safety] min_separation_m`` (with the spacing it predicts and the fix), or if the lattice
    does not fit inside ``[safety] geofence_radius_m``."""
    n, sw, sep = len(config.vehicle_ids), config.swarm, config.safety.min_separation_m
    fix = f'law = "lattice" with spacing_m >= {sep / LATTICE_WORST_PAIR:g} (as {MANY_FLEET_FILE})'
    if n < 2:
        return
    if sw.law == "lattice":
        worst = LATTICE_WORST_PAIR * sw.spacing_m
        if worst < sep:
            raise ConfigError(
                f"{source}: [swarm] spacing_m: the lattice holds pairs down to {LATTICE_WORST_PAIR:g} x spacing_m "
                f"= {worst:.2f} m, below [safety] min_separation_m = {sep:g} m; expected spacing_m >= "
                f"{sep / LATTICE_WORST_PAIR:g}, got {sw.spacing_m:g}"
            )
        radius, fence = lattice_radius_m(n, sw.spacing_m), config.safety.geofence_radius_m
        if radius >= fence:
            raise ConfigError(
                f"{source}: [safety] geofence_radius_m: expected more than the radius of the {n}-vehicle lattice "
                f"([swarm] spacing_m = {sw.spacing_m:g}: up to {radius:.1f} m); got {fence:g}"
            )
        return
    side, _ = formation_geometry_m(n, sw.a, sw.b, sw.c)
    if side >= sep:
        return
    most = 2
    while most < n and formation_geometry_m(most + 1, sw.a, sw.b, sw.c)[0] >= sep:
        most += 1
    raise ConfigError(
        f"{source}: [swarm] law: the potential (a = {sw.a:g}, b = {sw.b:g}, c = {sw.c:g}) packs {n} vehicles to "
        f"{side:.2f} m (the {n}-gon at equilibrium, eq. 4.10), below [safety] min_separation_m = {sep:g} m; "
        f"fly {fix}, or at most {most} vehicles with this potential"
    )
