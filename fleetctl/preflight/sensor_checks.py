"""Preflight checks of the lasers and UWB modules, from what was heard while preflight listened.

:func:`sensor_checks` judges what a :class:`~fleetctl.preflight.sampling.SensorSampler` collected
(median ranges, fresh streams, GNSS distances) with the ports' status (:meth:`SerialSensors.ports`:
connected, rate, age, latest laser reading, strange node ids).

Lasers on the ground: a TeraRanger Evo's range starts at 0.5 m, so a vehicle standing on its legs
reads "too close" (or a few decimetres); "too far", "unable to measure" or metres mean the laser
does not look at the ground. A ``laser = "mavlink"`` is PX4's DISTANCE_SENSOR, judged by its age.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence

import numpy as np
from numpy.typing import NDArray

from fleetctl.config import FleetConfig, PreflightConfig
from fleetctl.control.goal import Mode
from fleetctl.preflight.sampling import SensorSampler
from fleetctl.preflight.vehicle_checks import Check, Status, VehicleSnapshot, worst
from fleetctl.sensors.base import LaserReading, LaserStatus
from fleetctl.sensors.fleet_sensors import MAVLINK_LASER, PortStatus

__all__ = ["sensor_checks"]


def sensor_checks(
    config: FleetConfig,
    pf: PreflightConfig,
    mode: Mode,
    snaps: Mapping[str, VehicleSnapshot],
    ports: Sequence[PortStatus] | None,
    sampler: SensorSampler,
) -> list[Check]:
    """Per vehicle: laser, uwb, and (track) uwb tag; then the fleet's UWB pair agreement checks."""
    timeout = config.safety.sensor_timeout_s
    by_port = {(p.kind, p.vehicle_index): p for p in ports or ()}
    ids = config.vehicle_ids
    fresh = sampler.fresh(timeout)
    medians = sampler.median_ranges_m()
    out: list[Check] = []
    for i, v in enumerate(config.vehicles):
        snap = snaps.get(v.id)
        on_ground = snap is None or not snap.telemetry.in_air
        if v.laser == MAVLINK_LASER:
            if snap is not None:
                out.append(_px4_laser_check(snap, timeout, pf))
        elif not v.laser:
            out.append(
                Check(v.id, "laser", "warn", "no laser configured: the altitude law uses PX4's relative altitude")
            )
        else:
            out.append(
                _serial_laser_check(
                    v.id, v.laser, by_port.get(("laser", i)), ports is None, on_ground, pf=pf, timeout_s=timeout
                )
            )
        if v.uwb:
            port = by_port.get(("uwb", i))
            unopened = ports is None
            out.append(_uwb_check(config, i, port, unopened, fresh=fresh, medians=medians, pf=pf, timeout_s=timeout))
            if mode == Mode.TRACK:
                out.append(_tag_check(config, i, fresh, medians))
    if not any(v.uwb for v in config.vehicles):
        tracking = mode == Mode.TRACK
        status: Status = "fail" if tracking else "warn"
        why = "track needs every vehicle's range to the tag" if tracking else "formation distances from GNSS only"
        out.append(Check(None, "uwb", status, f"no UWB module configured (uwb = URL): {why}"))
    else:
        out += _pair_checks(config, ids, medians, sampler.median_gnss_m(), pf)
    return out


def _port_problem(url: str, port: PortStatus | None, unopened: bool, min_rate_hz: float, timeout_s: float) -> str:
    if unopened or port is None:
        return f"{url}: not opened (no serial sensor source)"
    if not port.connected:
        return f"{url}: not connected" + (f" ({port.last_error})" if port.last_error else "")
    if math.isinf(port.age_s):
        return f"{url}: connected but silent: nothing received (bytes {port.counters.bytes})"
    if port.age_s > timeout_s:
        return (
            f"{url}: last reading {port.age_s:.1f} s ago, stale (more than [safety] sensor_timeout_s = {timeout_s:g} s)"
        )
    if port.rate_hz < min_rate_hz:
        return f"{url}: {port.rate_hz:.1f} Hz, expected at least {min_rate_hz:g} Hz"
    return ""


def _serial_laser_check(
    vid: str,
    url: str,
    port: PortStatus | None,
    unopened: bool,
    on_ground: bool,
    *,
    pf: PreflightConfig,
    timeout_s: float,
) -> Check:
    if problem := _port_problem(url, port, unopened, pf.laser_min_rate_hz, timeout_s):
        return Check(vid, "laser", "fail", problem)
    assert port is not None
    reading = port.latest_laser
    value = _laser_text(reading)
    if on_ground and not _plausible_on_ground(reading, pf.laser_ground_max_m):
        return Check(
            vid,
            "laser",
            "fail",
            f"{url}: reads {value} while the vehicle is on the ground (expected "
            f"too close or <= {pf.laser_ground_max_m:g} m): is it looking down, lens clear?",
        )
    if not on_ground and (reading is None or not reading.is_distance):
        return Check(vid, "laser", "warn", f"{url}: reads {value} in the air")
    return Check(
        vid, "laser", "pass", f"{url}: {port.rate_hz:.0f} Hz, reads {value}" + (" (on the ground)" * on_ground)
    )


def _px4_laser_check(snap: VehicleSnapshot, timeout_s: float, pf: PreflightConfig) -> Check:
    age, value = snap.status.distance_sensor_age_s, snap.telemetry.distance_sensor_m
    if age > timeout_s:
        seen = "never received" if math.isinf(age) else f"{age:.1f} s old at worst"
        return Check(
            snap.id,
            "laser",
            "fail",
            f"PX4 DISTANCE_SENSOR {seen} (more than [safety] sensor_timeout_s = "
            f"{timeout_s:g} s): is the rate raised, the sensor wired?",
        )
    on_ground = not snap.telemetry.in_air
    if not math.isfinite(value) or (on_ground and value > pf.laser_ground_max_m):
        return Check(
            snap.id,
            "laser",
            "fail",
            f"PX4 DISTANCE_SENSOR reads {value:.2f} m while the vehicle is "
            f"{'on the ground' if on_ground else 'in the air'}",
        )
    return Check(snap.id, "laser", "pass", f"PX4 DISTANCE_SENSOR {value:.2f} m, fresh (worst age {age:.2f} s)")


def _uwb_check(
    config: FleetConfig,
    i: int,
    port: PortStatus | None,
    unopened: bool,
    *,
    fresh: NDArray[np.bool_],
    medians: NDArray[np.float64],
    pf: PreflightConfig,
    timeout_s: float,
) -> Check:
    """Vehicle ``i``'s UWB module: its port, and a fresh range to every peer (``fresh``, ``medians``:
    the sampler's, N x N+1, the tag last)."""
    v = config.vehicles[i]
    if problem := _port_problem(v.uwb, port, unopened, pf.uwb_min_rate_hz, timeout_s):
        return Check(v.id, "uwb", "fail", problem)
    assert port is not None
    peers = [j for j, w in enumerate(config.vehicles) if j != i and w.uwb_node >= 0]
    stale = [j for j in peers if not fresh[i, j]]
    checks = []
    if stale:
        names = ", ".join(f"{config.vehicles[j].id} (node {config.vehicles[j].uwb_node})" for j in stale)
        checks.append(Check(v.id, "uwb", "fail", f"{v.uwb}: no fresh range to {names}"))
    if port.unknown_node_ids:
        checks.append(
            Check(
                v.id,
                "uwb",
                "warn",
                f"{v.uwb}: ranges to node ids {list(port.unknown_node_ids)} that the "
                "fleet file does not know (a module with another uwb_node?)",
            )
        )
    if port.local_node_mismatches:
        checks.append(
            Check(v.id, "uwb", "warn", f"{v.uwb}: the module reports another node id than uwb_node = {v.uwb_node}")
        )
    if checks:
        return Check(v.id, "uwb", worst(checks), "; ".join(c.detail for c in checks))
    ranges = ", ".join(f"{config.vehicles[j].id} {medians[i, j]:.2f} m" for j in peers)
    return Check(v.id, "uwb", "pass", f"{v.uwb}: {port.rate_hz:.0f} Hz" + (f"; ranges to {ranges}" if peers else ""))


def _tag_check(config: FleetConfig, i: int, fresh: NDArray[np.bool_], medians: NDArray[np.float64]) -> Check:
    v, n, node = config.vehicles[i], len(config.vehicles), config.target.uwb_node
    if not fresh[i, n]:
        return Check(
            v.id, "uwb tag", "fail", f"no fresh range to the reference body's tag (node {node}): track needs it"
        )
    return Check(v.id, "uwb tag", "pass", f"tag (node {node}) at {medians[i, n]:.2f} m")


def _pair_checks(
    config: FleetConfig,
    ids: Sequence[str],
    medians: NDArray[np.float64],
    gnss_m: NDArray[np.float64],
    pf: PreflightConfig,
) -> list[Check]:
    n = len(ids)
    uwb = medians[:, :n]
    margin = config.safety.uwb_gnss_margin_m
    asym, disagree, worst_asym, worst_gap = [], [], 0.0, 0.0
    pairs = 0
    for i in range(n):
        for j in range(i + 1, n):
            ij, ji = uwb[i, j], uwb[j, i]
            if math.isfinite(ij) and math.isfinite(ji):
                worst_asym = max(worst_asym, abs(ij - ji))
                if abs(ij - ji) > pf.uwb_symmetry_m:
                    asym.append(f"{ids[i]}->{ids[j]} {ij:.2f} m but {ids[j]}->{ids[i]} {ji:.2f} m")
            fused = float(np.nanmean([ij, ji])) if math.isfinite(ij) or math.isfinite(ji) else math.nan
            if math.isfinite(fused) and math.isfinite(gnss_m[i, j]):
                pairs += 1
                gap = abs(fused - gnss_m[i, j])
                worst_gap = max(worst_gap, gap)
                if gap > margin:
                    disagree.append(f"{ids[i]}-{ids[j]} UWB {fused:.2f} m, GNSS {gnss_m[i, j]:.2f} m")
    out = []
    if asym:
        out.append(
            Check(
                None,
                "uwb symmetry",
                "fail",
                "; ".join(asym) + f" (more than [preflight] uwb_symmetry_m = {pf.uwb_symmetry_m:g} m apart)",
            )
        )
    elif np.isfinite(uwb).any():
        out.append(Check(None, "uwb symmetry", "pass", f"i->j and j->i agree within {worst_asym:.2f} m"))
    if disagree:
        out.append(
            Check(
                None,
                "uwb vs gnss",
                "fail",
                "; ".join(disagree) + f": more than [safety] uwb_gnss_margin_m "
                f"= {margin:g} m apart (swapped uwb_node ids? GNSS fix?)",
            )
        )
    elif pairs:
        out.append(
            Check(None, "uwb vs gnss", "pass", f"{pairs} pairs agree within {worst_gap:.2f} m (margin {margin:g} m)")
        )
    return out


def _laser_text(reading: LaserReading | None) -> str:
    if reading is None:
        return "nothing"
    if reading.is_distance:
        return f"{reading.distance_m:.2f} m"
    return {
        LaserStatus.TOO_CLOSE: "too close",
        LaserStatus.TOO_FAR: "too far",
        LaserStatus.UNABLE: "unable to measure",
    }.get(reading.status, str(reading.status))


def _plausible_on_ground(reading: LaserReading | None, max_m: float) -> bool:
    if reading is None:
        return False
    return reading.status is LaserStatus.TOO_CLOSE or (reading.is_distance and reading.distance_m <= max_m)
