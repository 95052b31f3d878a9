"""Listening to a connected fleet before judging it, whatever its backend.

:func:`listen` samples every vehicle's :meth:`~fleetctl.vehicle.Vehicle.status` and the sensors'
frame every :data:`SAMPLE_PERIOD_S` on the given clock for ``[preflight] listen_s``, then up to
``settle_s`` longer while a vehicle still reports what it waits for (a moment of "not armable" is
waited out, not failed), and reads the PX4 parameters meanwhile
(``get_param``: the profile's, PX4's fence, then COM_ARM_ODID; a PX4 without it fails only after MAVSDK's
retries, about 3 s). A vehicle whose link the driver measures is listened to until that
measure spans ``link_checks.LINK_JUDGE_S`` (within ``settle_s``). Each new VIBRATION a vehicle
reports is kept. On the wall clock that is
real listening; on the simulator's clock each sleep steps the World, so the simulated fleet is heard
as it would be, at the CPU's pace.
"""

from __future__ import annotations

import asyncio
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, replace

import numpy as np

from fleetctl.clock import Clock
from fleetctl.config import FleetConfig, PreflightConfig
from fleetctl.preflight.frame_ports import frame_ports
from fleetctl.preflight.link_checks import LINK_JUDGE_S, measuring
from fleetctl.preflight.params import FENCE_PARAMS, PARAMS, READ_ONLY
from fleetctl.preflight.sampling import SensorSampler
from fleetctl.preflight.vehicle_checks import VehicleSnapshot
from fleetctl.sensors.base import SensorSource
from fleetctl.sensors.fleet_sensors import PortStatus, SerialSensors
from fleetctl.vehicle import Vehicle, VehicleError, VehicleStatus, Vibration

__all__ = ["SAMPLE_PERIOD_S", "Heard", "listen", "read_params"]

SAMPLE_PERIOD_S = 0.05


@dataclass
class Heard:
    """What :func:`listen` heard: a snapshot of every vehicle, the sensors' samples and port rows.

    ``ports`` is None when there was no sensor source at all.
    """

    snaps: dict[str, VehicleSnapshot]
    sampler: SensorSampler
    ports: list[PortStatus] | None


async def listen(
    config: FleetConfig,
    vehicles: Sequence[Vehicle],
    sensors: SensorSource | None,
    clock: Clock,
    pf: PreflightConfig,
    on_settle: Callable[[str], None] | None = None,
) -> Heard:
    """Listen to ``vehicles`` (a subset of ``config.vehicles``) and ``sensors``; see the module docstring.

    ``on_settle`` is told, once, which vehicles are still waited for when ``listen_s`` is up.
    """
    params_task = asyncio.ensure_future(asyncio.gather(*(read_params(v) for v in vehicles)))
    try:
        if isinstance(sensors, SerialSensors):  # the readers (re)connect in the background: give them a moment
            serial = sensors
            await _until(clock, lambda: all(p.connected for p in serial.ports()), clock.now() + pf.listen_s)
        sampler = SensorSampler(len(config.vehicles))
        heard: dict[str, VehicleStatus] = {}
        shaken: dict[str, list[Vibration]] = {v.id: [] for v in vehicles}
        start = clock.now()
        while True:
            t = clock.now()
            _sample(t, config, vehicles, sensors, sampler, heard)
            for vid, status in heard.items():
                if status.vibration is not None and status.vibration not in shaken[vid][-1:]:
                    shaken[vid].append(status.vibration)
            settling = {vid: s.waiting_for for vid, s in heard.items() if s.waiting_for}  # a report may be on its way
            measured = (f"{LINK_JUDGE_S:g} s of its link",)  # the link is judged over LINK_JUDGE_S
            for vid in (vid for vid, s in heard.items() if measuring(s.link_quality)):
                settling[vid] = (*settling.get(vid, ()), *measured)
            if t >= start + pf.listen_s and (not settling or t >= start + pf.listen_s + pf.settle_s):
                break
            if t >= start + pf.listen_s and on_settle is not None:
                waited = "; ".join(f"{vid} ({', '.join(what)})" for vid, what in settling.items())
                on_settle(f"waiting up to {pf.settle_s:g} s for {waited}")
                on_settle = None
            await clock.sleep_until(t + SAMPLE_PERIOD_S)
        params = await params_task
    finally:
        params_task.cancel()
    snaps = {
        v.id: VehicleSnapshot(v.id, heard[v.id], p, tuple(shaken[v.id])) for v, p in zip(vehicles, params, strict=True)
    }
    if sensors is None:
        ports = None
    elif isinstance(sensors, SerialSensors):
        ports = sensors.ports()
    else:
        ports = frame_ports(config, sampler, {vid: not s.telemetry.in_air for vid, s in snaps.items()})
    return Heard(snaps, sampler, ports)


async def read_params(
    vehicle: Vehicle, names: Sequence[str] = PARAMS + FENCE_PARAMS + READ_ONLY
) -> dict[str, int | float | str]:
    """Each parameter of ``names``: its value, or why it could not be read."""
    values: dict[str, int | float | str] = {}
    for name in names:
        try:
            values[name] = await vehicle.get_param(name)
        except VehicleError as exc:
            values[name] = exc.reason
    return values


async def _until(clock: Clock, condition: Callable[[], bool], deadline: float) -> None:
    while not condition() and clock.now() < deadline:
        await clock.sleep_until(clock.now() + SAMPLE_PERIOD_S)


def _sample(
    t: float,
    config: FleetConfig,
    vehicles: Sequence[Vehicle],
    sensors: SensorSource | None,
    sampler: SensorSampler,
    heard: dict[str, VehicleStatus],
) -> None:
    """One sample: each vehicle's status (keeping the worst age of each stream) and the sensors' frame."""
    lat = [math.nan] * len(config.vehicles)
    lon = list(lat)
    index = {v.id: k for k, v in enumerate(config.vehicles)}
    for v in vehicles:
        status = v.status()
        if (before := heard.get(v.id)) is not None:
            status = replace(
                status,
                position_age_s=max(before.position_age_s, status.position_age_s),
                heartbeat_age_s=max(before.heartbeat_age_s, status.heartbeat_age_s),
                distance_sensor_age_s=max(before.distance_sensor_age_s, status.distance_sensor_age_s),
            )
        heard[v.id] = status
        if status.telemetry.is_valid:
            lat[index[v.id]], lon[index[v.id]] = status.telemetry.lat_deg, status.telemetry.lon_deg
    sampler.add(t, sensors.frame() if sensors is not None else None, np.array(lat), np.array(lon))
