"""A sweep's results as a reader takes them: a table per setting (rich), one CSV row per flight,
and the rows with the aggregate as one JSON object, for pandas."""

from __future__ import annotations

import csv
import math
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from rich.markup import escape
from rich.table import Table

from fleetctl.flightlog import json_ready
from fleetctl.sweep.aggregate import FlightRow, MetricStats, setting_stats

__all__ = ["setting_tables", "sweep_json", "write_csv"]


def _number(value: float) -> str:
    return f"{value:.3f}" if math.isfinite(value) else "-"


def setting_tables(rows: Sequence[FlightRow]) -> list[Table]:
    """One table per setting: each metric's mean, std and worst with the worst flight, over the
    flights flown (the title counts the failed ones)."""
    tables = []
    for name, stats in setting_stats(rows).items():
        mine = [r for r in rows if r.setting == name]
        failed = sum(1 for r in mine if r.failed)
        title = f"{name}: {len(mine) - failed} flights" + (f", {failed} failed" if failed else "")
        table = Table(title=title, title_justify="left")
        for column in ("metric", "n", "mean", "std", "worst", "worst flight"):
            table.add_column(column, justify="left" if column in ("metric", "worst flight") else "right")
        for s in stats:
            table.add_row(escape(f"{s.metric.title} [{s.metric.column}]"), str(s.n), _number(s.mean), _number(s.std),
                          _number(s.worst), s.worst_flight or "-")
        tables.append(table)
    return tables


def _columns(rows: Sequence[FlightRow]) -> list[str]:
    columns: list[str] = []
    for row in rows:
        columns.extend(c for c in row.record() if c not in columns)
    return columns


def write_csv(path: Path, rows: Sequence[FlightRow]) -> None:
    """One row per flight; floats as Python writes them (``repr``: they read back exactly), NaN empty."""
    path.parent.mkdir(parents=True, exist_ok=True)
    with path.open("w", newline="", encoding="utf-8") as f:
        writer = csv.DictWriter(f, fieldnames=_columns(rows))
        writer.writeheader()
        for row in rows:
            writer.writerow({k: ("" if isinstance(v, float) and math.isnan(v) else v) for k, v in row.record().items()})


def _aggregate(stats: MetricStats) -> dict[str, Any]:
    return {"n": stats.n, "mean": stats.mean, "std": stats.std, "worst": stats.worst,
            "worst_seed": stats.worst_seed, "worst_flight": stats.worst_flight}


def sweep_json(rows: Sequence[FlightRow], interrupted: bool) -> dict[str, Any]:
    """``{"rows": [...], "aggregate": {setting: {metric column: {mean, std, worst, ...}}}}``, NaN as null."""
    aggregate = {name: {s.metric.column: _aggregate(s) for s in stats} for name, stats in setting_stats(rows).items()}
    return json_ready({"rows": [r.record() for r in rows], "aggregate": aggregate, "interrupted": interrupted})
