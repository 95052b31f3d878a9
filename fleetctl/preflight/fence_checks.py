"""PX4's own fence against fleetctl's: ``GF_MAX_HOR_DIST``, ``GF_MAX_VER_DIST``, ``GF_ACTION`` per vehicle.

What each should be comes from ``[safety]`` and where the vehicle stands (``config/px4_fence.py``:
PX4's fence is about the vehicle's home, fleetctl's about the fleet's centre at takeoff). Verdicts:

- a distance of 0 (PX4's fence off, stock PX4): fail, nothing holds the vehicle when fleetctl is
  wrong or gone;
- tighter than the mission needs (a goto goal, plus the vehicle's place in the formation, beyond
  ``GF_MAX_HOR_DIST`` from its home; ``h_des`` at or above ``GF_MAX_VER_DIST``): fail, PX4 would
  stop the vehicle on its way;
- tighter than fleetctl's limit plus the stopping distance: warn, PX4 may act before fleetctl's
  Hold has stopped the vehicle; wider than the band: warn, the second net sits further out than it
  needs to;
- ``GF_ACTION`` 0 None or 1 Warning: fail (PX4 would do nothing); another action than
  ``[safety] px4_fence_action`` asks: warn.

Every verdict but a pass names the value ``fleetctl params apply`` sets.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import replace

from fleetctl.config import FleetConfig
from fleetctl.config.px4_fence import FenceBand, GfAction, Px4FenceBands, px4_fence_bands
from fleetctl.control.goal import Goal, Mode
from fleetctl.control.goto import distance_to_goal_m, swarm_centre_deg
from fleetctl.formation_geometry import formation_extent_m
from fleetctl.preflight.checks import Check, VehicleSnapshot
from fleetctl.vehicle import Telemetry

__all__ = ["home_offsets_m", "px4_fence_checks", "vehicle_fence_bands"]

APPLY = "(`fleetctl params apply`)"


def home_offsets_m(telemetry: Mapping[str, Telemetry]) -> dict[str, float]:
    """Each vehicle's distance from the fleet's centre (the mean position of the vehicles with a
    valid one, as the takeoff centre is taken); NaN for a vehicle without a position."""
    valid = {vid: t for vid, t in telemetry.items() if t.is_valid}
    if not valid:
        return {vid: math.nan for vid in telemetry}
    lat_c, lon_c = swarm_centre_deg([t.lat_deg for t in valid.values()], [t.lon_deg for t in valid.values()])
    return {
        vid: distance_to_goal_m(lat_c, lon_c, t.lat_deg, t.lon_deg) if vid in valid else math.nan
        for vid, t in telemetry.items()
    }


def vehicle_fence_bands(config: FleetConfig, telemetry: Mapping[str, Telemetry]) -> dict[str, Px4FenceBands | None]:
    """Each vehicle's PX4 fence as ``[safety]`` asks it (None for a vehicle without a position)."""
    offsets = home_offsets_m(telemetry)
    return {
        vid: None if math.isnan(r) else px4_fence_bands(config.safety, config.mission, r) for vid, r in offsets.items()
    }


def px4_fence_checks(
    config: FleetConfig, snaps: Mapping[str, VehicleSnapshot], goal: Goal | None = None
) -> list[Check]:
    """Three checks a vehicle: ``param GF_MAX_HOR_DIST``, ``param GF_MAX_VER_DIST``, ``param GF_ACTION``."""
    bands = vehicle_fence_bands(config, {vid: s.telemetry for vid, s in snaps.items()})
    vertical = px4_fence_bands(config.safety, config.mission, 0.0).vertical  # the same for every vehicle
    out: list[Check] = []
    for vid, snap in snaps.items():
        band = bands[vid]
        hor, ver, action = (snap.params.get(n, "not read") for n in ("GF_MAX_HOR_DIST", "GF_MAX_VER_DIST", "GF_ACTION"))
        if isinstance(hor, str):
            out.append(Check(vid, "param GF_MAX_HOR_DIST", "fail", f"cannot read GF_MAX_HOR_DIST: {hor}"))
        elif band is None:
            unknown = "no valid position: its home, and so the fence PX4 needs about it, is unknown"
            out.append(Check(vid, "param GF_MAX_HOR_DIST", "fail", f"GF_MAX_HOR_DIST = {float(hor):g} m; {unknown}"))
        else:
            out.append(_horizontal_check(vid, float(hor), band.horizontal, _goal_need_m(config, snap.telemetry, goal)))
        if isinstance(ver, str):
            out.append(Check(vid, "param GF_MAX_VER_DIST", "fail", f"cannot read GF_MAX_VER_DIST: {ver}"))
        else:
            out.append(_vertical_check(vid, float(ver), vertical, config.swarm.h_des))
        if isinstance(action, str):
            out.append(Check(vid, "param GF_ACTION", "fail", f"cannot read GF_ACTION: {action}"))
        else:
            out.append(_action_check(vid, int(action), GfAction[config.safety.px4_fence_action.upper()]))
    return out


def _goal_need_m(config: FleetConfig, telemetry: Telemetry, goal: Goal | None) -> float:
    """How far from its home a goto takes the vehicle: to the goal, plus its place in the formation
    about it (the formation's radius at rest); 0 for other missions or without a position."""
    if goal is None or goal.mode is not Mode.GOTO or not telemetry.is_valid:
        return 0.0
    sw = config.swarm
    _, radius = formation_extent_m(len(config.vehicle_ids), sw.law, sw.a, sw.b, sw.c, sw.spacing_m)
    return distance_to_goal_m(telemetry.lat_deg, telemetry.lon_deg, goal.lat_deg, goal.lon_deg) + radius


def _horizontal_check(vid: str, value: float, band: FenceBand, goal_need_m: float) -> Check:
    name, found = "param GF_MAX_HOR_DIST", f"GF_MAX_HOR_DIST = {value:g} m"
    fix = f"set GF_MAX_HOR_DIST = {band.apply:g} m {APPLY}"
    if value <= 0:
        why = "PX4's own fence is off, nothing holds the vehicle when fleetctl is wrong or gone"
        return Check(vid, name, "fail", f"{found}: {why}; {fix}")
    if value < goal_need_m:
        why = (
            f"the goal and the vehicle's place in the formation about it are {goal_need_m:.0f} m from its "
            "home, beyond PX4's fence: PX4 would hold it on the way"
        )
        return Check(vid, name, "fail", f"{found}: {why}; {fix} or choose a nearer goal")
    seen = f"fleetctl's fence, seen from its home, {band.fleetctl_m:.1f} m; the stopping distance {band.stop_m:.1f} m"
    return _band_check(Check(vid, name, "pass", found), value, band, f"{seen}; {fix}")


def _vertical_check(vid: str, value: float, band: FenceBand, h_des: float) -> Check:
    name, found = "param GF_MAX_VER_DIST", f"GF_MAX_VER_DIST = {value:g} m"
    fix = f"set GF_MAX_VER_DIST = {band.apply:g} m {APPLY}"
    if value <= 0:
        why = "PX4's own ceiling is off, nothing holds the vehicle when fleetctl's height is wrong or fleetctl is gone"
        return Check(vid, name, "fail", f"{found}: {why}; {fix}")
    if value <= h_des:
        why = f"not above [swarm] h_des = {h_des:g} m, PX4 would stop the climb"
        return Check(vid, name, "fail", f"{found}: {why}; {fix}")
    seen = f"fleetctl's ceiling {band.fleetctl_m:g} m; the stopping distance {band.stop_m:.1f} m"
    return _band_check(Check(vid, name, "pass", found), value, band, f"{seen}; {fix}")


def _band_check(found: Check, value: float, band: FenceBand, why: str) -> Check:
    """``found`` (a pass naming the value) judged against the band: a pass inside it, a warn outside."""
    if value < band.low:
        verdict = (
            f"tighter than fleetctl's limit plus its stopping distance ({band.low:.1f} m): PX4 may act "
            "before fleetctl's Hold has stopped the vehicle"
        )
    elif value > band.high:
        verdict = f"wider than fleetctl's limit by more than the margin (at most {band.high:g} m)"
    else:
        inside = f"in {band.low:.1f}-{band.high:g} m: PX4 acts only where fleetctl's limit did not hold"
        return replace(found, detail=f"{found.detail}, {inside}")
    return replace(found, status="warn", detail=f"{found.detail}: {verdict}; {why}")


def _action_check(vid: str, value: int, want: GfAction) -> Check:
    label = GfAction(value).name.capitalize() if value in GfAction._value2member_map_ else "(unknown value)"
    found = f"GF_ACTION = {value} {label}, expected {int(want)} {want.name.capitalize()} ([safety] px4_fence_action)"
    fix = f"set GF_ACTION = {int(want)} {APPLY}"
    if value in (GfAction.NONE, GfAction.WARNING):
        does = "only warn" if value == GfAction.WARNING else "do nothing"
        return Check(vid, "param GF_ACTION", "fail", f"{found}: on a breach of its fence PX4 would {does}; {fix}")
    if value != want:
        return Check(vid, "param GF_ACTION", "warn", f"{found}; {fix}")
    return Check(vid, "param GF_ACTION", "pass", found)
