"""The flight log: JSON Lines, one object a line, flushed every line (format in DESIGN.md).

Lines are encoded with ``orjson`` (non-finite floats become null, numpy arrays and scalars lists
and numbers, as :func:`json_ready` does for the standard library's encoder): at N = 64 a tick is
about 30 kB, and the standard encoder after ``json_ready`` took a large part of the loop's tick.

Line 1 is the header; then ``tick`` lines (one per control tick) and ``event`` lines (failsafes,
mode changes, warnings). A flight cut short by a crash or a power loss leaves a file whose last
line may be incomplete: :func:`read_flight_log` reads up to the last complete line and says so.
A line in the middle that is not a well-formed record (not JSON, an unknown type, a tick without
its time, vehicles or loop timing) is skipped and counted (``FlightLog.skipped``), not fatal: the
rest of the flight is still worth reading. Only a file whose first line is not a header is refused.
"""

from __future__ import annotations

import json
import math
import os
from collections.abc import Mapping
from dataclasses import dataclass, field
from datetime import UTC, datetime
from pathlib import Path
from typing import IO, Any

import numpy as np
import orjson

__all__ = [
    "FLIGHT_LOG_VERSION",
    "FlightLog",
    "FlightLogError",
    "FlightLogWriter",
    "default_log_path",
    "json_ready",
    "read_flight_log",
    "rounded",
]

FLIGHT_LOG_VERSION = 1
ORJSON_OPTIONS = orjson.OPT_SERIALIZE_NUMPY | orjson.OPT_NON_STR_KEYS


class FlightLogError(ValueError):
    """The file is not a readable flight log."""


def default_log_path(mode: str, directory: str | Path = "flights", now: datetime | None = None) -> Path:
    """``flights/<UTC timestamp>-<mode>.jsonl``."""
    stamp = (now or datetime.now(UTC)).strftime("%Y%m%dT%H%M%SZ")
    return Path(directory) / f"{stamp}-{mode}.jsonl"


def rounded(x: float, digits: int) -> float | None:
    """``x`` rounded for the log or a JSON snapshot; None (JSON null) when not finite."""
    return round(x, digits) if math.isfinite(x) else None


def json_ready(value: Any) -> Any:
    """JSON has no NaN: non-finite floats become null, numpy arrays and scalars lists and numbers,
    everywhere in the object (floats first: they are most of a tick record)."""
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    if isinstance(value, Mapping):
        return {k: json_ready(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [json_ready(v) for v in value]
    if isinstance(value, np.ndarray):
        return json_ready(value.tolist())
    if isinstance(value, np.generic):
        return json_ready(value.item())
    return value


class FlightLogWriter:
    """Writes a flight log; every line is flushed to the OS as it is written.

    Use as a context manager; ``close`` is idempotent and also runs on exceptions, so a flight
    that crashes leaves every line it wrote.
    """

    def __init__(self, path: str | Path) -> None:
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._file: IO[bytes] | None = self.path.open("xb")

    def header(
        self, *, mode: str, backend: str, config: Mapping[str, Any], origin: Mapping[str, float],
        started: datetime | None = None, **extra: Any,
    ) -> None:
        """``started``: the wall-clock time of the ticks' t = 0 (default: now)."""
        self._write(
            {
                "type": "header",
                "version": FLIGHT_LOG_VERSION,
                "started": (started or datetime.now(UTC)).isoformat(),
                "mode": mode,
                "backend": backend,
                "config": config,
                "origin": origin,
                **extra,
            }
        )

    def tick(self, record: Mapping[str, Any]) -> None:
        self._write({"type": "tick", **record})

    def event(self, record: Mapping[str, Any]) -> None:
        """An ``event`` line: ``t``, ``level``, ``vehicle``, ``text`` and any further fields."""
        self._write({"type": "event", **record})

    def _write(self, obj: Mapping[str, Any]) -> None:
        if self._file is None:
            raise FlightLogError(f"{self.path}: the flight log is closed")
        try:
            line = orjson.dumps(obj, option=ORJSON_OPTIONS)
        except TypeError:  # what orjson does not take (a non-string key, an object array): the long way
            line = json.dumps(json_ready(obj), separators=(",", ":"), allow_nan=False).encode()
        self._file.write(line + b"\n")
        self._file.flush()

    def close(self) -> None:
        if self._file is not None:
            self._file.flush()
            os.fsync(self._file.fileno())
            self._file.close()
            self._file = None

    def __enter__(self) -> FlightLogWriter:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


@dataclass
class FlightLog:
    """A flight log read back: the header, the ticks and the events, in file order."""

    path: Path
    header: dict[str, Any]
    ticks: list[dict[str, Any]] = field(default_factory=list)
    events: list[dict[str, Any]] = field(default_factory=list)
    truncated: bool = False  # the last line was incomplete (the flight was cut short)
    skipped: list[tuple[int, str]] = field(default_factory=list)  # (line number, why) of lines not read


def read_flight_log(path: str | Path) -> FlightLog:
    path = Path(path)
    try:
        data = path.read_bytes()
    except FileNotFoundError:
        raise FlightLogError(f"{path}: no such file") from None
    except OSError as exc:
        raise FlightLogError(f"{path}: cannot read: {exc.strerror}") from None
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError as exc:
        if exc.start < len(data) - 3:  # not a character cut by a crash at the very end
            byte = f"byte 0x{data[exc.start]:02x} at offset {exc.start}"
            raise FlightLogError(f"{path}: {byte} is not UTF-8 text; not a fleetctl flight log") from None
        text = data[: exc.start].decode("utf-8")
    lines = text.split("\n")
    truncated = bool(lines and lines[-1].strip())  # no newline after the last line
    complete = lines[:-1]
    if not complete and not truncated:
        raise FlightLogError(f"{path}: empty file, not a flight log")
    try:
        header = orjson.loads(complete[0] if complete else lines[0])
    except (json.JSONDecodeError, IndexError):
        raise FlightLogError(f"{path}: line 1 is not JSON; not a fleetctl flight log") from None
    if not isinstance(header, dict) or header.get("type") != "header":
        raise FlightLogError(f"{path}: line 1 is not a flight log header")
    if header.get("version") != FLIGHT_LOG_VERSION:
        raise FlightLogError(
            f"{path}: flight log version {header.get('version')!r}; this fleetctl reads {FLIGHT_LOG_VERSION}"
        )
    log = FlightLog(path=path, header=header, truncated=truncated)
    width = len(header["vehicles"]) if isinstance(header.get("vehicles"), list) else None
    for number, line in enumerate(complete[1:], start=2):
        if not line.strip():
            continue
        try:
            record = orjson.loads(line)  # what json.loads returns, twice as fast; its error is json's
        except json.JSONDecodeError:
            log.skipped.append((number, "not JSON"))
            continue
        kind = record.get("type") if isinstance(record, dict) else None
        if kind == "tick" and (why := _bad_tick(record, width)) is None:
            if width is None and "vehicles" in record:
                width = len(record["vehicles"])
            log.ticks.append(record)
        elif kind == "tick":
            log.skipped.append((number, why or ""))
        elif kind == "event" and _is_number(record.get("t")):
            log.events.append(record)
        else:
            log.skipped.append((number, f"not a tick or an event: type {kind!r}" if kind != "event" else "no time"))
    return log


def _is_number(x: Any) -> bool:
    return isinstance(x, int | float) and not isinstance(x, bool)


def _bad_tick(record: dict[str, Any], width: int | None) -> str | None:
    """Why a tick line cannot be read as one (or ``None``): its time, and the fields every reader
    relies on when the line has them (a vehicle per column, the loop's timing)."""
    if not _is_number(record.get("t")):
        return "a tick without its time"
    vehicles = record.get("vehicles", [])
    if not isinstance(vehicles, list) or not all(isinstance(v, dict) for v in vehicles):
        return "a tick whose vehicles are not a list of objects"
    if width is not None and "vehicles" in record and len(vehicles) != width:
        return f"a tick with {len(vehicles)} vehicles, not {width}"
    loop = record.get("loop", {})
    if not isinstance(loop, dict) or not all(_is_number(v) or v is None for v in loop.values()):
        return "a tick whose loop timing is not numbers"
    return None
