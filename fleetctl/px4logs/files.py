"""Where a flight's PX4 logs (ULog files, pulled by ``fleetctl logs pull``) are kept beside its
flight log, and how they are named: ``<log stem>-ulog/<vehicle id>-<UTC start>.ulg``
(``flights/20260504T101112Z-track-ulog/a1-20260504T101130Z.ulg``). ``fleetctl report`` lists
them; Flight Review (review.px4.io) and pyulog read them.
"""

from __future__ import annotations

from datetime import datetime
from pathlib import Path

__all__ = ["ULOG_SUFFIX", "linked_ulogs", "ulog_dir", "ulog_name"]

ULOG_SUFFIX = ".ulg"


def ulog_dir(flight_log: Path) -> Path:
    """The folder of a flight's ULogs, beside its flight log."""
    return flight_log.with_name(f"{flight_log.stem}-ulog")


def ulog_name(vehicle_id: str, started: datetime | None, log_id: int) -> str:
    """``<vehicle id>-<UTC start, basic ISO 8601>.ulg``; the log's id when it has no time."""
    when = started.strftime("%Y%m%dT%H%M%SZ") if started is not None else f"log{log_id}"
    return f"{vehicle_id}-{when}{ULOG_SUFFIX}"


def linked_ulogs(flight_log: Path) -> list[Path]:
    """The ULogs pulled for a flight, sorted by name (vehicle, then time); none: an empty list."""
    folder = ulog_dir(flight_log)
    if not folder.is_dir():
        return []
    return sorted(p for p in folder.iterdir() if p.suffix == ULOG_SUFFIX and p.is_file())
