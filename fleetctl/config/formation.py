"""The ``[swarm]`` law's load-time check: would it hold the fleet apart?

A fleet file is refused (exit 2, with the spacing it predicts and the fix) if its law would hold
the fleet closer than ``[safety] min_separation_m``:

- the lattice law by its worst steady pair, 0.8 x ``spacing_m`` (the bound measured by
  ``python -m bench.formations``);
- the potential up to ``POTENTIAL_MAX_N`` vehicles by the side of its N-gon at equilibrium
  (eq. 4.9-4.10, :func:`fleetctl.formation_geometry.polygon_equilibrium_m`);
- the potential with more vehicles always: there the N-gon is not what flies. Measured in the
  simulator (table 5.1 gains, ``fleetctl hover --sim``, 40 s, seeds 1-3 from the ``far`` and the
  ``square`` start; docs/control.md "Formations for any N"): up to 7 vehicles every nearest
  neighbour stays at least the N-gon's side apart (from ``far``, 5 to 7 vehicles fly a ring around
  one vehicle in the centre, 8.6-8.7 m apart); with 8 it packs vehicles inside the ring, nearest
  neighbours down to 5.71 m against the 8-gon's 5.96 m side; with 10 pairs come to 1.39 m and 12 to
  1.32 m, below the default 2 m ``min_separation_m`` (the guard fires), and 16 collapse to 0.55 m,
  every vehicle held by the 1 m separation floor. The repulsion of eq. 4.6,
  f(d) = d (a - b exp(-d^2 / c)), fades as d -> 0, so inside a crowd nothing keeps a pair apart:
  no spacing can be promised, whatever ``min_separation_m`` says.

The formation's size against ``[safety] geofence_radius_m`` is ``rules.py``'s.
"""

from __future__ import annotations

from fleetctl.config.fields import ConfigError
from fleetctl.config.schema import FleetConfig
from fleetctl.formation_geometry import polygon_equilibrium_m

__all__ = ["LATTICE_WORST_PAIR", "POTENTIAL_MAX_N", "check_swarm", "swarm_toml_lines"]

LATTICE_WORST_PAIR = 0.8  # the lattice law keeps every pair at least this many spacings apart at rest
POTENTIAL_MAX_N = 7  # the potential keeps its vehicles at least its N-gon's side apart up to this many
MANY_FLEET_FILE = "configs/sim-many.toml"


def check_swarm(config: FleetConfig, source: str) -> None:
    """Raise :class:`ConfigError` if the ``[swarm]`` law would pack the fleet below
    ``[safety] min_separation_m``, with the spacing it predicts and the fix."""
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
        return
    potential = f"the potential (a = {sw.a:g}, b = {sw.b:g}, c = {sw.c:g})"
    if n > POTENTIAL_MAX_N:
        raise ConfigError(
            f"{source}: [swarm] law: {potential} keeps no spacing with {n} vehicles: beyond {POTENTIAL_MAX_N} it "
            f"packs vehicles inside its ring, and its repulsion fades as two close in (measured with table 5.1's "
            f"gains: 10 vehicles come to 1.39 m, 16 collapse onto the 1 m separation floor; docs/control.md); "
            f"fly {fix}, or at most {POTENTIAL_MAX_N} vehicles with the potential"
        )
    side, _ = polygon_equilibrium_m(n, sw.a, sw.b, sw.c)
    if side >= sep:
        return
    most = 2
    while most < n and polygon_equilibrium_m(most + 1, sw.a, sw.b, sw.c)[0] >= sep:
        most += 1
    raise ConfigError(
        f"{source}: [swarm] law: {potential} packs {n} vehicles to "
        f"{side:.2f} m (the {n}-gon at equilibrium, eq. 4.10), below [safety] min_separation_m = {sep:g} m; "
        f"fly {fix}, or at most {most} vehicles with this potential"
    )


def swarm_toml_lines(n: int) -> list[str]:
    """The ``[swarm]`` lines a generated fleet file of ``n`` vehicles (``fleetctl emulate``,
    ``fleetctl sitl``) needs: none up to ``POTENTIAL_MAX_N`` (the thesis's potential, the
    default), else the lattice law with its default spacing (as ``configs/sim-many.toml``)."""
    if n <= POTENTIAL_MAX_N:
        return []
    comment = f"# more than {POTENTIAL_MAX_N} vehicles: the lattice law (docs/control.md)"
    return [f"[swarm]  {comment}", 'law = "lattice"', ""]
