"""``fleetctl preflight``: is every vehicle and sensor ready? A table of checks and an exit code.

- :func:`run_preflight` checks vehicles that are already connected (MAVSDK vehicles) and a
  started :class:`SerialSensors` (or None): it listens ``[preflight] listen_s`` seconds, reads the
  PX4 parameters meanwhile, then judges (``preflight_checks``, ``preflight_sensors``,
  ``preflight_fleet_checks``).
- :func:`preflight_fleet` connects (``connect_fleet`` + ``SerialSensors``), runs the checks, and
  either closes everything or, with ``keep=True`` and nothing failed, hands the connections back
  as :class:`FleetLinks` so that ``hover``/``goto``/``track`` fly on them::

      checks, links = await preflight_fleet(config, "hover", clock.now, keep=True)
      print(render_checks(checks))
      if links is None:          # something failed: everything is closed already
          return 1
      async with links:          # closes the sensors and every vehicle on the way out
          ...                    # ask about warnings (or --yes), then fly links.vehicles, links.sensors

- :func:`render_checks` (a rich Table), :func:`checks_json` (the ``--json`` output) and
  :func:`preflight_exit_code` (0 when nothing failed, 1 otherwise).

``connect_fleet`` is all or none: when one vehicle does not connect (or clashes), it closes every
link. Preflight then reconnects the others, only to check them too, so that one report names
everything that is wrong; those links are closed at the end whatever ``keep`` says.
"""

from __future__ import annotations

import asyncio
import json
import math
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, replace
from types import TracebackType

import numpy as np
from rich.console import Console

from fleetctl.config import FleetConfig
from fleetctl.config.preflight import PreflightConfig
from fleetctl.drivers.mavsdk.connect import FleetConnectError, MavsdkVehicle, connect_fleet
from fleetctl.preflight.fleet_checks import fleet_checks
from fleetctl.preflight.report import checks_json, preflight_exit_code, render_checks
from fleetctl.preflight.sampling import SensorSampler
from fleetctl.preflight.sensor_checks import sensor_checks
from fleetctl.preflight.vehicle_checks import PARAMS, Check, VehicleSnapshot, system_id_clashes, vehicle_checks
from fleetctl.sensors.fleet_sensors import SerialSensors
from fleetctl.sensors.serial_port import ReaderOptions
from fleetctl.vehicle import ConnectError, VehicleError

__all__ = [
    "MODES",
    "Check",
    "FleetLinks",
    "PreflightConfig",
    "checks_json",
    "preflight_exit_code",
    "preflight_fleet",
    "render_checks",
    "run_preflight",
    "run_preflight_command",
]

MODES = ("hover", "goto", "track")
SAMPLE_PERIOD_S = 0.05
_SEVERE = ("WARNING", "ERROR", "CRITICAL", "ALERT", "EMERGENCY")
_TEXTS_WITHIN_S = 30.0  # status texts this recent (before the last position) explain a health failure
_HEALTH_FIELDS = (
    "is_gyrometer_calibration_ok",
    "is_accelerometer_calibration_ok",
    "is_magnetometer_calibration_ok",
    "is_local_position_ok",
    "is_global_position_ok",
    "is_home_position_ok",
    "is_armable",
)


@dataclass
class FleetLinks:
    """Connections handed back by :func:`preflight_fleet` for a flight; close them (or ``async with``)."""

    vehicles: list[MavsdkVehicle]
    sensors: SerialSensors

    async def close(self) -> None:
        await self.sensors.close()
        await asyncio.gather(*(v.close() for v in self.vehicles), return_exceptions=True)

    async def __aenter__(self) -> FleetLinks:
        return self

    async def __aexit__(
        self, exc_type: type[BaseException] | None, exc: BaseException | None, tb: TracebackType | None
    ) -> None:
        await self.close()


async def run_preflight(
    config: FleetConfig,
    vehicles: Sequence[MavsdkVehicle],
    sensors: SerialSensors | None,
    mode: str,
    *,
    preflight: PreflightConfig | None = None,
    connect_errors: Mapping[str, str] | None = None,
) -> list[Check]:
    """Every check, for connected ``vehicles`` (a subset of ``config.vehicles``, by id).

    Listens ``listen_s``, and up to as long again while a vehicle still reports what it waits for.

    A configured vehicle that is not in ``vehicles`` fails its link check with its
    ``connect_errors`` entry (or "not connected"). Checks come in fleet-file order, vehicle by
    vehicle, then the fleet-wide ones.
    """
    if mode not in MODES:
        raise ValueError(f"mode: expected one of {', '.join(MODES)}, got {mode!r}")
    pf = preflight or config.preflight
    ids = [v.id for v in config.vehicles]
    strangers = [v.id for v in vehicles if v.id not in ids]
    if strangers:
        raise ValueError(f"vehicles {strangers} are not in {config.source}")
    errors = dict(connect_errors or {})
    loop = asyncio.get_running_loop()
    params_task = asyncio.ensure_future(asyncio.gather(*(_read_params(v) for v in vehicles)))
    try:
        if sensors is not None:  # the readers (re)connect in the background: give them a moment
            await _until(lambda: all(p.connected for p in sensors.ports()), loop.time() + pf.listen_s)
        worst_age = {v.id: {"position": 0.0, "armed": 0.0, "distance_sensor": 0.0} for v in vehicles}
        sampler = SensorSampler(len(ids))
        start = loop.time()
        while True:
            t = loop.time()
            _sample(t, config, vehicles, sensors, sampler, worst_age)
            settling = any(v.readiness() for v in vehicles)  # a health report may be on its way
            if t >= start + pf.listen_s and (not settling or t >= start + 2 * pf.listen_s):
                break
            await asyncio.sleep(SAMPLE_PERIOD_S)
        params = await params_task
    finally:
        params_task.cancel()
    snaps = {v.id: _snapshot(v, worst_age[v.id], p) for v, p in zip(vehicles, params, strict=True)}
    clashes = system_id_clashes([snaps[i] for i in ids if i in snaps])
    checks: list[Check] = []
    for vid in ids:
        if vid in snaps:
            checks += vehicle_checks(snaps[vid], config, pf, clashes.get(vid))
        else:
            checks.append(Check(vid, "link", "fail", errors.pop(vid, "not connected")))
    checks += [Check(None, "link", "fail", text) for text in errors.values()]  # errors of no one vehicle
    checks += sensor_checks(config, pf, mode, snaps, sensors.ports() if sensors is not None else None, sampler)
    checks += fleet_checks(config, mode, [i for i in ids if i in snaps], snaps)
    order = {vid: k for k, vid in enumerate(ids)}
    return sorted(checks, key=lambda c: order.get(c.vehicle, len(ids)) if c.vehicle else len(ids))


async def preflight_fleet(
    config: FleetConfig,
    mode: str,
    now: Callable[[], float],
    *,
    keep: bool = False,
    timeout_s: float | None = None,
    preflight: PreflightConfig | None = None,
    sensor_options: ReaderOptions | None = None,
) -> tuple[list[Check], FleetLinks | None]:
    """Connect the fleet and its sensors, run every check, close; see the module docstring.

    ``now`` stamps telemetry and sensor readings (the flight's clock); ``timeout_s`` defaults to
    ``[mission] connect_timeout_s``. With ``keep`` and no failed check, the open connections are
    returned for the flight (the caller closes them); otherwise the second element is None and
    everything is closed.
    """
    pf = preflight or config.preflight
    sensors = SerialSensors(config, now=now, options=sensor_options)
    vehicles: list[MavsdkVehicle] = []
    errors: dict[str, str] = {}
    await sensors.start()  # the readers connect while the vehicles do
    try:
        try:
            vehicles = await connect_fleet(config, now, timeout_s=timeout_s)
        except ConnectError as exc:
            errors = _connect_errors(exc)
            reachable = tuple(v for v in config.vehicles if v.id not in errors)
            if reachable:  # connect the rest again, only to check them as well
                try:
                    vehicles = await connect_fleet(replace(config, vehicles=reachable), now, timeout_s=timeout_s)
                except ConnectError as again:
                    errors.update(_connect_errors(again))
        checks = await run_preflight(config, vehicles, sensors, mode, preflight=pf, connect_errors=errors)
    except BaseException:
        await FleetLinks(vehicles, sensors).close()
        raise
    links = FleetLinks(vehicles, sensors)
    if keep and not errors and preflight_exit_code(checks) == 0:
        return checks, links
    await links.close()
    return checks, None


def run_preflight_command(
    config: FleetConfig,
    mode: str = "hover",
    as_json: bool = False,
    *,
    console: Console | None = None,
    preflight: PreflightConfig | None = None,
) -> int:
    """``fleetctl preflight [--mode M] [--json]``: connect, check, print the table or the JSON, close.

    Returns the exit code (0 nothing failed, 1 something did). Runs its own event loop.
    """
    out = console or Console(highlight=False)
    checks, _ = asyncio.run(preflight_fleet(config, mode, time.monotonic, preflight=preflight))
    if as_json:
        out.print_json(json.dumps(checks_json(checks)))
    else:
        out.print(render_checks(checks))
    return preflight_exit_code(checks)


# --- reading the vehicles ------------------------------------------------------------------


def _connect_errors(exc: ConnectError) -> dict[str, str]:
    errors = exc.errors if isinstance(exc, FleetConnectError) else (exc,)
    return {e.vehicle_id: e.reason for e in errors}


async def _until(condition: Callable[[], bool], deadline: float) -> None:
    loop = asyncio.get_running_loop()
    while not condition() and loop.time() < deadline:
        await asyncio.sleep(SAMPLE_PERIOD_S)


async def _read_params(vehicle: MavsdkVehicle) -> dict[str, int | float | str]:
    values: dict[str, int | float | str] = {}
    for name in PARAMS:
        try:
            values[name] = await vehicle.get_param(name)
        except VehicleError as exc:
            values[name] = exc.reason
    return values


def _sample(
    t: float,
    config: FleetConfig,
    vehicles: Sequence[MavsdkVehicle],
    sensors: SerialSensors | None,
    sampler: SensorSampler,
    worst_age: dict[str, dict[str, float]],
) -> None:
    lat = [math.nan] * len(config.vehicles)
    lon = list(lat)
    index = {v.id: k for k, v in enumerate(config.vehicles)}
    for v in vehicles:
        for stream, age in worst_age[v.id].items():
            worst_age[v.id][stream] = max(age, v.cache.age_s(stream))
        tel = v.telemetry()
        if tel.is_valid:
            lat[index[v.id]], lon[index[v.id]] = tel.lat_deg, tel.lon_deg
    sampler.add(t, sensors.frame() if sensors is not None else None, np.array(lat), np.array(lon))


def _snapshot(v: MavsdkVehicle, ages: Mapping[str, float], params: Mapping[str, int | float | str]) -> VehicleSnapshot:
    tel = v.telemetry()
    health = v.cache.get("health")
    gps = v.cache.get("gps_info")
    texts = tuple(
        s.text for s in v.cache.status_texts if s.severity in _SEVERE and s.stamp_s >= tel.stamp_s - _TEXTS_WITHIN_S
    )
    return VehicleSnapshot(
        id=v.id,
        url=v.url,
        system_id=v.system_id,
        autopilot=getattr(v, "autopilot", None),
        telemetry=tel,
        position_age_s=ages["position"],
        heartbeat_age_s=ages["armed"],  # ``armed`` comes from HEARTBEAT alone, one per heartbeat
        distance_sensor_age_s=ages["distance_sensor"],
        health=None if health is None else {f: bool(getattr(health, f, False)) for f in _HEALTH_FIELDS},
        fix_type=None if gps is None else int(gps.fix_type),
        satellites=None if gps is None else int(gps.num_satellites),
        readiness=tuple(v.readiness()),
        status_texts=texts,
        params=dict(params),
    )
