"""The rules across sections of a fleet file: values each fine alone that cannot be flown together.

:func:`check_rules` runs when a fleet file loads (every command), after each key has been checked
on its own; the first broken rule is a :class:`ConfigError` naming the file, the key and the rule.
Each rule is a function of the whole :class:`FleetConfig` in :data:`RULES`, in the order the
README lists them.

The formation's size comes from :func:`formation_geometry_m`: the regular N-gon at the
potential's equilibrium (thesis eq. 4.9-4.10). ``control/`` solves the same equilibrium for the
laws (``control.swarm.equilibrium_polygon_distances``); the fleet file sits below ``control/`` in
the layers, so it solves it here in its own way, and a test holds the two to 1e-9 m. The formation
against ``[safety] min_separation_m``, and the lattice law's size, are ``formation.py``'s
(``check_swarm``, run just before these rules).
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np

from fleetctl.config.fields import ConfigError
from fleetctl.config.schema import FleetConfig

__all__ = ["RULES", "check_rules", "formation_geometry_m"]


def formation_geometry_m(n: int, a: float, b: float, c: float) -> tuple[float, float]:
    """(side, circumradius) in metres of the regular ``n``-gon at equilibrium; (0, 0) for one vehicle.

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


def _formation(config: FleetConfig) -> tuple[int, float, float]:
    n = len(config.vehicle_ids)
    sw = config.swarm
    return (n, *formation_geometry_m(n, sw.a, sw.b, sw.c))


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


def _fence_holds_the_formation(config: FleetConfig) -> str | None:
    if config.swarm.law != "potential":
        return None  # the lattice's radius: config/formation.py
    n, side, radius = _formation(config)
    fence = config.safety.geofence_radius_m
    return _unless(radius < fence, f"[safety] geofence_radius_m: expected more than the radius of the {n}-vehicle "
                   f"formation at equilibrium ([swarm] a, b, c: side {side:.2f} m, radius {radius:.2f} m); "
                   f"got {fence:g}")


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
    _fence_holds_the_formation,
    _watchdog_after_a_tick,
    _yaw_threshold_reachable,
)


def check_rules(config: FleetConfig, source: str) -> None:
    """Raise :class:`ConfigError` for the first rule ``config`` breaks."""
    for rule in RULES:
        if (problem := rule(config)) is not None:
            raise ConfigError(f"{source}: {problem}")
