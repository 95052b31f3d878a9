"""The rules across sections of a fleet file: values each fine alone that cannot be flown together.

:func:`check_rules` runs when a fleet file loads (every command), after each key has been checked
on its own; the first broken rule is a :class:`ConfigError` naming the file, the key and the rule.
Each rule is a function of the whole :class:`FleetConfig` in :data:`RULES`, in the order the
README lists them.

The formation's size comes from :func:`formation_shape`: the regular N-gon at the potential's
equilibrium (thesis eq. 4.9-4.10) or the lattice law's template, from
:mod:`fleetctl.formation_geometry`, the one solver the laws (``control/``) use too. The formation
against ``[safety] min_separation_m`` is ``formation.py``'s (``check_swarm``, run just before
these rules).
"""

from __future__ import annotations

from collections.abc import Callable

from fleetctl.config.fields import ConfigError
from fleetctl.config.schema import FleetConfig
from fleetctl.formation_geometry import formation_extent_m

__all__ = ["RULES", "check_rules", "formation_shape"]


def formation_shape(config: FleetConfig) -> tuple[int, float, float, str]:
    """(vehicles, nearest-neighbour distance m, radius m, what the shape is) of the fleet's
    formation at rest, for either ``[swarm] law`` (:mod:`fleetctl.formation_geometry`)."""
    n, sw = len(config.vehicle_ids), config.swarm
    side, radius = formation_extent_m(n, sw.law, sw.a, sw.b, sw.c, sw.spacing_m)
    if sw.law == "lattice":
        lattice = f'[swarm] law = "lattice", spacing_m = {sw.spacing_m:g}'
        return n, side, radius, f"at rest ({lattice}: radius {radius:.2f} m)"
    return n, side, radius, f"at equilibrium ([swarm] a, b, c: side {side:.2f} m, radius {radius:.2f} m)"


def _unless(ok: bool, problem: str) -> str | None:
    return None if ok else problem


def _ceiling(config: FleetConfig) -> str | None:
    sw, top, tol = config.swarm, config.safety.max_altitude_m, config.mission.climb_tolerance_m
    return _unless(sw.h_des + tol < top, f"[swarm] h_des: expected h_des + [mission] climb_tolerance_m ({tol:g} m) "
                   f"below [safety] max_altitude_m ({top:g} m), or the climb flies into the geofence's ceiling; "
                   f"got {sw.h_des:g}")


def _climb_tolerance(config: FleetConfig) -> str | None:
    tol, h_des = config.mission.climb_tolerance_m, config.swarm.h_des
    return _unless(tol < h_des, f"[mission] climb_tolerance_m: expected < [swarm] h_des ({h_des:g} m), or the "
                   f"climb ends on the ground; got {tol:g}")


def _floor_below_the_mission(config: FleetConfig) -> str | None:
    floor, h_des, tol = config.safety.min_altitude_m, config.swarm.h_des, config.mission.climb_tolerance_m
    return _unless(floor < h_des - tol, f"[safety] min_altitude_m: expected below [swarm] h_des - [mission] "
                   f"climb_tolerance_m ({h_des - tol:g} m), or the mission begins under its own floor; got {floor:g}")


def _fence_holds_the_formation(config: FleetConfig) -> str | None:
    n, _, radius, shape = formation_shape(config)
    fence = config.safety.geofence_radius_m
    return _unless(radius < fence, f"[safety] geofence_radius_m: expected more than the radius of the {n}-vehicle "
                   f"formation {shape}; got {fence:g}")


def _watchdog_after_a_tick(config: FleetConfig) -> str | None:
    period, dog = 1.0 / config.mission.rate_hz, config.safety.watchdog_timeout_s
    return _unless(dog > period, f"[safety] watchdog_timeout_s: expected > one control period (1 / [mission] "
                   f"rate_hz = {period:g} s), or the watchdog trips on every tick; got {dog:g}")


def _yaw_threshold_reachable(config: FleetConfig) -> str | None:
    v_th, v_max = config.yaw.v_th, config.track.v_max
    return _unless(v_th < v_max, f"[yaw] v_th: expected < [track] v_max ({v_max:g} m/s), or the headings never "
                   f"follow the tracking direction; got {v_th:g}")


Rule = Callable[[FleetConfig], "str | None"]
RULES: tuple[Rule, ...] = (
    _ceiling,
    _climb_tolerance,
    _floor_below_the_mission,
    _fence_holds_the_formation,
    _watchdog_after_a_tick,
    _yaw_threshold_reachable,
)


def check_rules(config: FleetConfig, source: str) -> None:
    """Raise :class:`ConfigError` for the first rule ``config`` breaks."""
    for rule in RULES:
        if (problem := rule(config)) is not None:
            raise ConfigError(f"{source}: {problem}")
