"""Pulling PX4's own flight logs (ULog) off every vehicle of a fleet file, for a time window.

A PX4 log begins when its vehicle arms (``SDLOG_MODE`` 0) and its LOG_ENTRY says when, in UTC
from the autopilot's clock (GNSS time). The logs of one flight are those that began inside its
window: ``--since`` (and ``--until``), or a flight log's own span (its header's ``started`` to its
last line) widened by :data:`CLOCK_MARGIN_S` on each side for the difference between the
computer's clock and the autopilot's. A log with no UTC time (an autopilot that never had GNSS
time) cannot be placed and is named, not pulled. Files are written whole or not at all (a
``.part`` file renamed at the end); one already there is kept.

The download itself is the MAVSDK backend's (``drivers/mavsdk/logs.py``); the vehicles are
pulled concurrently, each on a link of its own.
"""

from __future__ import annotations

import asyncio
from collections.abc import Callable
from dataclasses import dataclass
from datetime import UTC, datetime, timedelta
from pathlib import Path
from typing import Any

from rich.console import Console

from fleetctl.px4logs.files import ulog_dir, ulog_name
from fleetctl.config import ConfigError, FleetConfig
from fleetctl.flightlog import read_flight_log
from fleetctl.vehicle import VehicleError

__all__ = [
    "CLOCK_MARGIN_S", "PullWindow", "VehiclePull", "default_out_dir", "flight_window", "parse_utc",
    "pull_after_flight", "pull_fleet_logs",
]

CLOCK_MARGIN_S = 30.0


@dataclass(frozen=True, slots=True)
class PullWindow:
    since: datetime
    until: datetime | None  # None: up to now

    def holds(self, when: datetime) -> bool:
        return when >= self.since and (self.until is None or when <= self.until)

    def describe(self) -> str:
        end = self.until.isoformat(timespec="seconds") if self.until else "now"
        return f"{self.since.isoformat(timespec='seconds')} .. {end}"


@dataclass
class VehiclePull:
    """What one vehicle gave: the files written (or kept), the logs it could not place, or its error."""

    vehicle_id: str
    files: list[Path]
    undated: list[int]
    listed: int = 0
    error: str = ""


def parse_utc(text: str, what: str) -> datetime:
    """An ISO 8601 time; without a zone it is UTC. A bad one is a :class:`ConfigError` (exit 2)."""
    try:
        when = datetime.fromisoformat(text.strip().replace("Z", "+00:00"))
    except ValueError:
        raise ConfigError(f"{what}: expected an ISO 8601 time such as 2026-05-04T10:11:12Z, got {text!r}") from None
    return when if when.tzinfo is not None else when.replace(tzinfo=UTC)


def flight_window(flight_log: Path) -> PullWindow:
    """A flight's span from its log, widened by :data:`CLOCK_MARGIN_S` each side."""
    log = read_flight_log(flight_log)
    started = parse_utc(str(log.header.get("started", "")), f"{flight_log}: header 'started'")
    times = [float(r["t"]) for r in (*log.ticks, *log.events) if isinstance(r.get("t"), int | float)]
    margin = timedelta(seconds=CLOCK_MARGIN_S)
    return PullWindow(started - margin, started + timedelta(seconds=max(times, default=0.0)) + margin)


async def _pull_one(
    vehicle_id: str, url: str, timeout_s: float, window: PullWindow, out_dir: Path,
    say: Callable[[str], None],
) -> VehiclePull:
    from fleetctl.drivers.mavsdk.logs import VehicleLogs  # the one way in to the MAVSDK backend

    pulled = VehiclePull(vehicle_id, [], [])
    try:
        async with VehicleLogs(vehicle_id, url, timeout_s) as logs:
            entries = await logs.entries()
            pulled.listed = len(entries)
            for entry in entries:
                if entry.started is None:
                    pulled.undated.append(entry.id)
                    continue
                if not window.holds(entry.started):
                    continue
                path = out_dir / ulog_name(vehicle_id, entry.started, entry.id)
                if path.exists() and path.stat().st_size == entry.size_bytes:
                    say(f"{vehicle_id}: log {entry.id} is already at {path}")
                    pulled.files.append(path)
                    continue
                part = path.with_name(path.name + ".part")
                part.unlink(missing_ok=True)
                await logs.download(entry, part)
                part.replace(path)
                say(f"{vehicle_id}: log {entry.id} ({entry.started:%Y-%m-%dT%H:%M:%SZ}, "
                    f"{entry.size_bytes} bytes) -> {path}")
                pulled.files.append(path)
    except VehicleError as exc:
        pulled.error = str(exc)
    except OSError as exc:
        pulled.error = f"{vehicle_id}: cannot write to {out_dir}: {exc.strerror}"
    return pulled


async def pull_fleet_logs(
    config: FleetConfig, window: PullWindow, out_dir: Path, say: Callable[[str], None]
) -> list[VehiclePull]:
    """Every vehicle's logs that began in ``window``, into ``out_dir``; one result per vehicle."""
    if not config.vehicles:
        raise ConfigError(f"{config.source}: no [[vehicles]] to pull logs from")
    try:
        out_dir.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise ConfigError(f"{out_dir}: cannot write the logs there: {exc.strerror}") from None
    timeout = config.mission.connect_timeout_s
    return list(await asyncio.gather(*(
        _pull_one(v.id, v.url, timeout, window, out_dir, say) for v in config.vehicles
    )))


def default_out_dir(flight_log: Path | None) -> Path:
    """Beside the flight log, where ``fleetctl report`` finds them; else ``flights/ulog/``."""
    return ulog_dir(flight_log) if flight_log is not None else Path("flights") / "ulog"


async def pull_after_flight(
    config: FleetConfig, flight_log: Path, outcome: dict[str, Any], say: Callable[[str], None] | None = None
) -> list[Path]:
    """``--pull-logs``: the flight's logs into ``<log>-ulog/``, once the flight's links are closed.
    Only when every vehicle is down and disarmed: PX4 closes a log at disarming."""
    tell = say or Console(stderr=True, highlight=False, soft_wrap=True).print
    later = f"later: fleetctl logs pull {config.source} --flight {flight_log}"
    if not outcome["every_vehicle_landed_and_disarmed"]:
        tell(f"--pull-logs: not every vehicle is down and disarmed, so PX4's logs are still open; pull them {later}")
        return []
    results = await pull_fleet_logs(config, flight_window(flight_log), ulog_dir(flight_log), tell)
    for r in results:
        if r.error or not r.files:
            tell(f"--pull-logs: {r.error or r.vehicle_id + ': no log of this flight'}; try again {later}")
    return [p for r in results for p in r.files]
