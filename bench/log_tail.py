"""Following a flight log as fleetctl writes it: when the climb and the mission were first seen, and
whether a flight should be stopped (held by a failsafe, or far over its time)."""

from __future__ import annotations

import math
import re
import time
from pathlib import Path

__all__ = ["CLIMB_LIMIT_S", "CONNECT_CLIMB_LIMIT_S", "POLL_S", "LogTail", "stuck_reason"]

POLL_S = 0.1
CONNECT_CLIMB_LIMIT_S = 90.0  # from start to the first mission tick, at most
CLIMB_LIMIT_S = 25.0  # the climb to h_des takes ~3 s; fleetctl's own limit is 40 s
PHASE = re.compile(r'"phase":"(\w+)"')


class LogTail:
    """Follows a flight log as it is written: monotonic times of the first and last mission tick seen."""

    def __init__(self, path: Path) -> None:
        self.path = path
        self.offset = 0
        self.partial = ""
        self.mission_first_s = math.nan
        self.mission_last_s = math.nan
        self.climb_first_s = math.nan
        self.phase = ""

    def poll(self) -> None:
        try:
            with self.path.open("r", encoding="utf-8") as f:
                f.seek(self.offset)
                chunk = f.read()
                self.offset = f.tell()
        except FileNotFoundError:
            return
        now = time.monotonic()
        lines = (self.partial + chunk).split("\n")
        self.partial = lines.pop()
        for line in lines:
            if not line.startswith('{"type":"tick"'):
                continue
            m = PHASE.search(line, 0, 120)
            if m is None:
                continue
            self.phase = m.group(1)
            if self.phase == "climb" and math.isnan(self.climb_first_s):
                self.climb_first_s = now
            if self.phase == "mission":
                if math.isnan(self.mission_first_s):
                    self.mission_first_s = now
                self.mission_last_s = now


def stuck_reason(tail: LogTail, start_s: float, duration_s: float) -> str:
    """Why to stop the flight now ("" to let it go on): held by a failsafe (a real flight then
    waits for the operator, forever), or far over its time."""
    now = time.monotonic()
    if tail.phase == "held":
        return "held by a failsafe, stopped"
    if tail.phase == "climb" and now - tail.climb_first_s > CLIMB_LIMIT_S:
        return f"climb not done in {CLIMB_LIMIT_S:g} s, stopped"
    if math.isnan(tail.mission_first_s) and now - start_s > CONNECT_CLIMB_LIMIT_S:
        return f"no mission within {CONNECT_CLIMB_LIMIT_S:g} s, stopped"
    if not math.isnan(tail.mission_first_s) and now - tail.mission_first_s > duration_s + 20.0:
        return "mission overran, stopped"
    return ""
