"""``fleetctl preflight``: is every vehicle and sensor ready? A table of checks and an exit code.

- :func:`run_preflight` checks vehicles that are already connected, of any backend (the
  :class:`~fleetctl.vehicle.Vehicle` protocol's ``status`` and ``get_param``), and their sensors (a
  started :class:`SerialSensors`, the simulator's sensors, or None): it listens ``[preflight]
  listen_s`` on the given clock (``listening.py``), reading the PX4 parameters meanwhile, then
  judges (``vehicle_checks``, ``sensor_checks``, ``fleet_checks``).
- :func:`preflight_fleet` connects a real fleet (the MAVSDK backend's ``connect_fleet``, imported
  only here, + ``SerialSensors``), runs the checks, and either closes everything or, with
  ``keep=True`` and nothing failed, hands the connections back as :class:`FleetLinks` so that
  ``hover``/``goto``/``track`` fly on them::

      checks, links = await preflight_fleet(config, "hover", clock.now, keep=True)
      print(render_checks(checks))
      if links is None:          # something failed: everything is closed already
          return 1
      async with links:          # closes the sensors and every vehicle on the way out
          ...                    # ask about warnings (or --yes), then fly links.vehicles, links.sensors

- :func:`render_checks` (a rich Table), :func:`checks_json` (the ``--json`` output) and
  :func:`preflight_exit_code` (0 when nothing failed, 1 otherwise); the commands are ``command.py``,
  the simulator's fleet ``simulated.py``.

``connect_fleet`` is all or none: when one vehicle does not connect (or clashes), it closes every
link. Preflight then reconnects the others, only to check them too, so that one report names
everything that is wrong; those links are closed at the end whatever ``keep`` says.
"""

from __future__ import annotations

import asyncio
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, replace
from types import TracebackType

from fleetctl.clock import Clock, WallClock
from fleetctl.config import FleetConfig, PreflightConfig
from fleetctl.control.goal import Goal, Mode
from fleetctl.drivers.system_ids import system_id_clashes
from fleetctl.preflight.fence_checks import px4_fence_checks
from fleetctl.preflight.fleet_checks import fleet_checks
from fleetctl.preflight.link_checks import link_checks
from fleetctl.preflight.listening import listen
from fleetctl.preflight.report import (
    checks_json,
    preflight_exit_code,
    preflight_verdict,
    preflight_view,
    render_checks,
)
from fleetctl.preflight.sensor_checks import sensor_checks
from fleetctl.preflight.vehicle_checks import Check, vehicle_checks
from fleetctl.sensors.base import SensorSource
from fleetctl.sensors.fleet_sensors import SerialSensors
from fleetctl.sensors.serial_port import ReaderOptions
from fleetctl.vehicle import ConnectError, Vehicle

__all__ = [
    "MODES",
    "Check",
    "FleetLinks",
    "PreflightConfig",
    "checks_json",
    "preflight_exit_code",
    "preflight_fleet",
    "preflight_verdict",
    "preflight_view",
    "render_checks",
    "run_preflight",
]

MODES = tuple(Mode)  # the strings the CLI takes: "hover", "goto", "track"


@dataclass
class FleetLinks:
    """Connections handed back by :func:`preflight_fleet` for a flight; close them (or ``async with``)."""

    vehicles: Sequence[Vehicle]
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
    vehicles: Sequence[Vehicle],
    sensors: SensorSource | None,
    mode: Mode,
    *,
    clock: Clock | None = None,
    preflight: PreflightConfig | None = None,
    connect_errors: Mapping[str, str] | None = None,
    on_settle: Callable[[str], None] | None = None,
    take_over: bool = False,
    goal: Goal | None = None,
) -> list[Check]:
    """Every check, for connected ``vehicles`` (a subset of ``config.vehicles``, by id).

    Listens on ``clock`` (the wall clock by default; the simulator's for a simulated fleet). A
    configured vehicle that is not in ``vehicles`` fails its link check with its
    ``connect_errors`` entry (or "not connected"). ``goal``: a goto's, held against each vehicle's
    PX4 fence (``fence_checks.py``). Checks come in fleet-file order, vehicle by
    vehicle, then the fleet-wide ones. ``take_over`` (``--take-over``): a vehicle found armed, in
    the air or in Offboard is a warning, not a failure (``vehicle_checks.at_rest_check``).
    """
    if mode not in MODES:
        raise ValueError(f"mode: expected one of {', '.join(MODES)}, got {mode!r}")
    mode = Mode(mode)
    pf = preflight or config.preflight
    ids = [v.id for v in config.vehicles]
    strangers = [v.id for v in vehicles if v.id not in ids]
    if strangers:
        raise ValueError(f"vehicles {strangers} are not in {config.source}")
    errors = dict(connect_errors or {})
    heard = await listen(config, vehicles, sensors, clock or WallClock(), pf, on_settle)
    snaps = heard.snaps
    clashes = system_id_clashes((i, snaps[i].status.link, snaps[i].status.system_id) for i in ids if i in snaps)
    checks: list[Check] = []
    for vid in ids:
        if vid in snaps:
            checks += vehicle_checks(snaps[vid], config, pf, clashes.get(vid), take_over=take_over)
        else:
            checks.append(Check(vid, "link", "fail", errors.pop(vid, "not connected")))
    checks += [Check(None, "link", "fail", text) for text in errors.values()]  # errors of no one vehicle
    checks += px4_fence_checks(config, snaps, goal)  # PX4's own fence against fleetctl's and a goto's goal
    checks += sensor_checks(config, pf, mode, snaps, heard.ports, heard.sampler)
    checks += fleet_checks(config, mode, [i for i in ids if i in snaps], snaps)
    checks += link_checks(config, snaps)  # the link as heard: loss, gaps, the radio's budget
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
    on_settle: Callable[[str], None] | None = None,
    take_over: bool = False,
    goal: Goal | None = None,
) -> tuple[list[Check], FleetLinks | None]:
    """Connect the fleet and its sensors, run every check, close; see the module docstring.

    ``now`` stamps telemetry and sensor readings (the flight's clock); ``timeout_s`` defaults to
    ``[mission] connect_timeout_s``. With ``keep`` and no failed check, the open connections are
    returned for the flight (the caller closes them); otherwise the second element is None and
    everything is closed. ``on_settle``: see :func:`~fleetctl.preflight.listening.listen`;
    ``take_over``: see :func:`run_preflight`. The caller holds the links' claims
    (``drivers/mavsdk/link_claims.py``) around this call and the flight.
    """
    from fleetctl.drivers.mavsdk.connect import connect_fleet  # the one way in to the MAVSDK backend

    pf = preflight or config.preflight
    sensors = SerialSensors(config, now=now, options=sensor_options)
    vehicles: Sequence[Vehicle] = []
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
        checks = await run_preflight(
            config, vehicles, sensors, mode, preflight=pf, connect_errors=errors, on_settle=on_settle,
            take_over=take_over, goal=goal,
        )
    except BaseException:
        await FleetLinks(vehicles, sensors).close()
        raise
    links = FleetLinks(vehicles, sensors)
    if keep and not errors and preflight_exit_code(checks) == 0:
        return checks, links
    await links.close()
    return checks, None


def _connect_errors(exc: ConnectError) -> dict[str, str]:
    """Vehicle id -> why it did not connect; a fleet's error (``connect_fleet``) carries one per vehicle."""
    errors = getattr(exc, "errors", None) or (exc,)
    return {e.vehicle_id: e.reason for e in errors}
