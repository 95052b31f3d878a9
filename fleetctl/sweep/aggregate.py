"""A sweep's numbers: each flight's row (the metrics ``fleetctl report`` computes, from
``summarize``), and per setting each metric's mean, spread (std) and worst, with the worst's seed.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from enum import Enum
from typing import Any

import numpy as np

from fleetctl.analysis.metrics import FlightSummary

__all__ = ["FlightRow", "Metric", "MetricStats", "Worst", "metric_values", "setting_stats"]


class Worst(Enum):
    """Which end of a metric is the bad one."""

    HIGHEST = "highest"
    LOWEST = "lowest"


def _arrival_s(summary: FlightSummary) -> float:
    return summary.goto.time_to_arrive_s if summary.goto is not None else math.nan


class Metric(Enum):
    """A metric of one flight: its column (unit in the name), what it is, its bad end."""

    TRACKING_MEAN = ("tracking_error_mean_m", "tracking error, mean (steady)", Worst.HIGHEST)
    TRACKING_RMS = ("tracking_error_rms_m", "tracking error, RMS (steady)", Worst.HIGHEST)
    TRACKING_MAX = ("tracking_error_max_after_m", "tracking error, max after settling", Worst.HIGHEST)
    DISTANCE_MEAN = ("distance_error_mean_m", "pair distance error, mean (steady)", Worst.HIGHEST)
    DISTANCE_MAX = ("distance_error_max_m", "pair distance error, max (steady)", Worst.HIGHEST)
    MIN_SEPARATION = ("min_separation_m", "min separation (whole flight)", Worst.LOWEST)
    HEADING_MEAN = ("heading_error_mean_deg", "heading error, mean (steady)", Worst.HIGHEST)
    HEADING_MAX = ("heading_error_max_deg", "heading error, max (steady)", Worst.HIGHEST)
    ARRIVAL = ("time_to_arrive_s", "goto: time to arrive", Worst.HIGHEST)

    def __init__(self, column: str, title: str, worst: Worst) -> None:
        self.column = column
        self.title = title
        self.worst = worst

    def of(self, summary: FlightSummary) -> float:
        """This metric of ``summary`` (NaN: the flight has none, e.g. no body to track)."""
        if self is Metric.ARRIVAL:
            return float(_arrival_s(summary))
        return float(getattr(summary, self.column))


def metric_values(summary: FlightSummary) -> dict[str, float]:
    """Every :class:`Metric` of one flight, by column."""
    return {metric.column: metric.of(summary) for metric in Metric}


@dataclass(frozen=True, slots=True, kw_only=True)
class FlightRow:
    """One flight of the sweep: which (setting, its ``--set`` values, scenario, start, seed), its
    log, its exit code, and its metrics or why it failed (``failed`` is empty for a flight flown)."""

    setting: str
    values: dict[str, Any]  # "track.law" -> "thesis"
    scenario: str
    start: str
    seed: int
    log: str
    exit_code: int | None
    metrics: dict[str, float]
    failed: str = ""

    def record(self) -> dict[str, Any]:
        """The flat row of ``--csv`` and ``--json``: setting columns, scenario, start, seed, metrics."""
        row: dict[str, Any] = {"setting": self.setting, **self.values, "scenario": self.scenario,
                               "start": self.start, "seed": self.seed}
        row.update({m.column: self.metrics.get(m.column, math.nan) for m in Metric})
        row.update({"exit_code": self.exit_code, "failed": self.failed, "log": self.log})
        return row


@dataclass(frozen=True, slots=True)
class MetricStats:
    """One metric over one setting's flights flown: mean, spread (std, ddof 0), worst and its seed
    (and scenario, start), over the flights that have a value; ``n`` of them."""

    metric: Metric
    n: int
    mean: float
    std: float
    worst: float
    worst_seed: int | None
    worst_flight: str


def _stats(metric: Metric, rows: Sequence[FlightRow]) -> MetricStats:
    valued = [(r.metrics[metric.column], r) for r in rows if math.isfinite(r.metrics.get(metric.column, math.nan))]
    if not valued:
        return MetricStats(metric, 0, math.nan, math.nan, math.nan, None, "")
    values = np.array([v for v, _ in valued])
    pick = max if metric.worst is Worst.HIGHEST else min
    worst_value, worst_row = pick(valued, key=lambda pair: pair[0])
    return MetricStats(metric, len(valued), float(values.mean()), float(values.std()), float(worst_value),
                       worst_row.seed, f"{worst_row.scenario}-{worst_row.start}-s{worst_row.seed}")


def setting_stats(rows: Sequence[FlightRow]) -> dict[str, list[MetricStats]]:
    """Per setting (in the rows' order), every metric's statistics over its flights that did not fail."""
    by_setting: dict[str, list[FlightRow]] = {}
    for row in rows:
        by_setting.setdefault(row.setting, [])
        if not row.failed:
            by_setting[row.setting].append(row)
    return {name: [_stats(metric, flown) for metric in Metric] for name, flown in by_setting.items()}
