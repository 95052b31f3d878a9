"""The preflight report: a rich table for the terminal, a JSON document for ``--json``, an exit code.

``--json`` prints ``{"ok": bool, "checks": [{"vehicle": "v0" or null, "name": ..., "status":
"pass|warn|fail", "detail": ...}]}``; ``ok`` and the exit code say whether anything failed
(warnings do not fail a preflight; the flying commands ask about them, or take ``--yes``).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

from rich.table import Table
from rich.text import Text

from fleetctl.preflight.vehicle_checks import Check

__all__ = ["checks_json", "preflight_exit_code", "preflight_verdict", "preflight_view", "render_checks"]

_STYLE = {"pass": "green", "warn": "yellow", "fail": "bold red"}


def render_checks(
    checks: Sequence[Check], title: str = "fleetctl preflight", rows: Sequence[Check] | None = None
) -> Table:
    """The checks as a table titled with their counts; ``rows``: only these rows (the counts
    still of every check, so that a table of the warnings does not say "0 pass")."""
    counts = {s: sum(c.status == s for c in checks) for s in ("pass", "warn", "fail")}
    heading = f"{title}: {counts['pass']} pass, {counts['warn']} warn, {counts['fail']} fail"
    table = Table(title=heading, min_width=len(heading))  # the counts on one line, also over few rows
    table.add_column("vehicle", no_wrap=True)
    table.add_column("check", no_wrap=True)
    table.add_column("status", no_wrap=True)
    table.add_column("detail", overflow="fold")
    for c in checks if rows is None else rows:
        table.add_row(c.vehicle or "fleet", c.name, Text(c.status, style=_STYLE[c.status]), Text(c.detail))
    return table


def checks_json(checks: Sequence[Check]) -> dict[str, Any]:
    return {
        "ok": preflight_exit_code(checks) == 0,
        "checks": [{"vehicle": c.vehicle, "name": c.name, "status": c.status, "detail": c.detail} for c in checks],
    }


def preflight_exit_code(checks: Sequence[Check]) -> int:
    return 1 if any(c.status == "fail" for c in checks) else 0


def preflight_view(checks: Sequence[Check], every: str = "fleetctl preflight") -> Table | str:
    """What a flight shows of its preflight: the checks that did not pass (``every``: the command that
    lists them all), or one line if all did."""
    shown = [c for c in checks if c.status != "pass"]
    if not shown:
        return f"preflight: all {len(checks)} checks pass"
    return render_checks(checks, f"preflight (`{every}` lists every check)", rows=shown)


def preflight_verdict(checks: Sequence[Check]) -> str:
    """``passed``, ``passed with 2 warnings`` or ``failed``: the flight log's header says it."""
    if preflight_exit_code(checks):
        return "failed"
    warnings = sum(c.status == "warn" for c in checks)
    return f"passed with {warnings} warnings" if warnings else "passed"
