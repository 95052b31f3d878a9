"""Log lines of the libraries under the flight (MAVSDK's, routed to the ``mavsdk`` logger by
``drivers/mavsdk/log_routing.py``), into the flight log at a bounded rate instead of onto the
operator's screen.

Against real PX4 with one vehicle killed, MAVSDK printed "Sending message failed" about 20 times a
second (2,106 lines): the first line of each kind becomes an event at once, repeats
within ``window_s`` are counted and reported in one event when the window closes. Records arrive
on the library's own threads, so the handler only appends to a lock-guarded buffer; the mission
loop drains it once a tick.
"""

from __future__ import annotations

import logging
import threading
import time
from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager
from dataclasses import dataclass

__all__ = ["LibraryLine", "LibraryLogs", "captured_library_logs"]


@dataclass(frozen=True, slots=True)
class LibraryLine:
    logger: str
    level: str  # the flight log's event level: "warning" or "error"
    text: str
    repeats: int = 0  # further lines like it in the window before this report


class LibraryLogs(logging.Handler):
    def __init__(self, window_s: float = 10.0, clock: Callable[[], float] = time.monotonic) -> None:
        super().__init__(level=logging.WARNING)
        self.window_s = window_s
        self._clock = clock
        self._lock = threading.Lock()
        self._out: list[LibraryLine] = []
        self._seen: dict[tuple[str, str], tuple[float, int, str]] = {}  # -> window start, repeats, level

    def emit(self, record: logging.LogRecord) -> None:
        text = record.getMessage()
        level = "error" if record.levelno >= logging.ERROR else "warning"
        key = (record.name, text)
        now = self._clock()
        with self._lock:
            start, repeats, _ = self._seen.get(key, (-float("inf"), 0, level))
            if now - start < self.window_s:
                self._seen[key] = (start, repeats + 1, level)
                return
            if repeats:
                self._out.append(LibraryLine(record.name, level, text, repeats))
            self._out.append(LibraryLine(record.name, level, text))
            self._seen[key] = (now, 0, level)

    def drain(self) -> list[LibraryLine]:
        """Lines to report now, oldest first: new kinds, and the counts of windows that closed."""
        now = self._clock()
        with self._lock:
            for (name, text), (start, repeats, level) in list(self._seen.items()):
                if repeats and now - start >= self.window_s:
                    self._out.append(LibraryLine(name, level, text, repeats))
                    self._seen[(name, text)] = (now, 0, level)
            out, self._out = self._out, []
        return out


@contextmanager
def captured_library_logs(names: Sequence[str] = ("mavsdk",), window_s: float = 10.0) -> Iterator[LibraryLogs]:
    """While inside, the named loggers' records go to a :class:`LibraryLogs` only (not to the
    screen through logging's last-resort handler)."""
    handler = LibraryLogs(window_s)
    loggers = [logging.getLogger(name) for name in names]
    saved = [logger.propagate for logger in loggers]
    for logger in loggers:
        logger.addHandler(handler)
        logger.propagate = False
    try:
        yield handler
    finally:
        for logger, propagate in zip(loggers, saved, strict=True):
            logger.removeHandler(handler)
            logger.propagate = propagate
