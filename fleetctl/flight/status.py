"""What the operator sees while a flight runs (rich, on stderr); the table at its end is
:func:`fleetctl.analysis.summary.summary_table`.

The live table shows, per vehicle, its mode, height, speed and command, and for the fleet the
formation error (worst |pair distance - equilibrium|, from the ranges the laws used) and, in the
simulator, the tracking error from the truth. It is redrawn at most ``refresh_hz`` times a
second of wall time, so a lockstep simulation is not slowed by drawing.
"""

from __future__ import annotations

import math
import time
from typing import Any

import numpy as np
from rich.console import Console, Group
from rich.live import Live
from rich.table import Table
from rich.text import Text

from fleetctl.analysis.summary import LEVEL_STYLE, summary_table

__all__ = ["LiveStatus", "print_event", "summary_table"]  # summary_table: analysis's, for flight/run.py


def print_event(console: Console, record: dict[str, Any]) -> None:
    who = f"{record['vehicle']}: " if record.get("vehicle") else ""
    style = LEVEL_STYLE.get(record["level"], "")
    console.print(Text(f"[{record['t']:7.2f} s] {record['level']:<7} {who}{record['text']}", style=style))


class LiveStatus:
    def __init__(self, console: Console, expected_distances_m: np.ndarray, refresh_hz: float = 4.0) -> None:
        self.console = console
        self.expected = np.asarray(expected_distances_m)
        self.min_interval_s = 1.0 / refresh_hz
        self._last_draw = -math.inf
        self._live = Live(console=console, auto_refresh=False, transient=False)

    def __enter__(self) -> LiveStatus:
        self._live.__enter__()
        return self

    def __exit__(self, *exc: object) -> None:
        self._live.__exit__(None, None, None)

    def update(self, record: dict[str, Any], force: bool = False) -> None:
        now = time.monotonic()
        if not force and now - self._last_draw < self.min_interval_s:
            return
        self._last_draw = now
        self._live.update(self._render(record), refresh=True)

    def _render(self, record: dict[str, Any]) -> Group:
        table = Table(title=f"t = {record['t']:.1f} s   phase: {record['phase']}", expand=False)
        for col in ("vehicle", "mode", "height m", "speed m/s", "heading", "cmd n/e/d m/s"):
            table.add_column(col, justify="right")
        for v in record["vehicles"]:
            speed = math.hypot(v["vn"] or 0.0, v["ve"] or 0.0)
            cmd = v.get("cmd")
            cmd_text = f"{cmd['vn']:+.2f} {cmd['ve']:+.2f} {cmd['vd']:+.2f}" if cmd else "-"
            table.add_row(v["id"], v["mode"], _num(v["laser"], 2), f"{speed:.2f}", _num(v["heading"], 0), cmd_text)
        lines: list[Table | Text] = [table]
        pairs = [p[2] for p in record["uwb"]["pairs"] if p[2] is not None]
        if len(pairs) == len(self.expected) and len(pairs):
            worst = float(np.max(np.abs(np.sort(pairs) - self.expected)))
            lines.append(Text(f"formation error (worst pair, UWB): {worst:.2f} m"))
        estimate = record.get("target_estimate")
        if estimate:
            lines.append(
                Text(
                    f"target estimate: {estimate['lat']:.7f}, {estimate['lon']:.7f} "
                    f"(+-{estimate['sigma_m']:.2f} m), moving {math.hypot(estimate['vn'], estimate['ve']):.2f} m/s"
                )
            )
        truth = record.get("truth")
        if truth and truth.get("target"):
            pos = np.array([[p["n"], p["e"]] for p in truth["vehicles"]])
            body = np.array([truth["target"]["n"], truth["target"]["e"]])
            lines.append(Text(f"tracking error (truth): {np.linalg.norm(pos.mean(axis=0) - body):.2f} m"))
        return Group(*lines)


def _num(x: float | None, digits: int) -> str:
    return "-" if x is None else f"{x:.{digits}f}"
