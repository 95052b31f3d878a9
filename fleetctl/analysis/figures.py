"""The figures of ``fleetctl report``, after thesis chapter 5, one file each:

    trajectories     vehicles and body in local north / east, a goto's goal (fig. 5.3, 5.15)
    pair_distances   every pair's distance, one panel per equilibrium length (5.2, 5.4)
    pair_errors      every pair's distance minus its equilibrium distance
    tracking_error   swarm centre to body (5.5, 5.9); with no truth, to the estimate
    heading_error    each vehicle's heading against the tracking direction, unwrapped (5.6)
    localization     the estimated against the true body track, and the error with its 1 sigma

How they look (colours, the mission-phase time axis, legends, metadata) is :mod:`figure_style`'s;
the time figures are :mod:`figures_time`'s. :func:`build_figures` makes them (the tests read
them), :func:`write_figures` writes them as PNG, PDF or SVG.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import numpy as np
from matplotlib.artist import Artist
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from matplotlib.patches import Circle

from fleetctl.analysis.arrays import formation_centre_ne_m
from fleetctl.analysis.figure_style import (
    ESTIMATE,
    FORMATS,
    MAX_LEGEND_SERIES,
    TRUTH,
    Timeline,
    legend_outside,
    many_vehicles,
    new_figure,
    save_figure,
    series_label,
    series_style,
    timeline,
)
from fleetctl.analysis.figures_time import (
    heading_error_deg,
    heading_error_figure,
    pair_distance_figure,
    pair_error_figure,
    tracking_error_figure,
)
from fleetctl.analysis.flight_report import FlightReport, describe_flight
from fleetctl.analysis.target_estimates import localization_error_m

__all__ = ["FIGURES", "build_figures", "heading_error_deg", "write_figures"]

FIGURES = ("trajectories", "pair_distances", "pair_errors", "tracking_error", "heading_error", "localization")


def build_figures(report: FlightReport, whole_flight: bool = False) -> dict[str, Figure]:
    """Every figure the log has data for, by name (in :data:`FIGURES` order)."""
    tl = timeline(report, whole_flight)
    makers: dict[str, Callable[[], Figure | None]] = {
        "trajectories": lambda: _trajectories(report, tl),
        "pair_distances": lambda: pair_distance_figure(report, tl) if report.pairs else None,
        "pair_errors": lambda: pair_error_figure(report, tl) if report.pairs else None,
        "tracking_error": lambda: tracking_error_figure(report, tl),
        "heading_error": lambda: heading_error_figure(report, tl),
        "localization": lambda: _localization(report, tl) if report.target is not None else None,
    }
    built = {name: make() for name, make in makers.items()}
    return {name: fig for name, fig in built.items() if fig is not None}


def write_figures(
    report: FlightReport, out_dir: Path, fmt: str = "png", dpi: int = 200, whole_flight: bool = False
) -> list[Path]:
    """Write every figure the log has data for as ``<name>.<fmt>``; returns their paths."""
    if fmt not in FORMATS:
        raise ValueError(f"figure format {fmt!r}: expected one of {', '.join(FORMATS)}")
    out_dir.mkdir(parents=True, exist_ok=True)
    about = f"fleetctl report of {report.log.path.name}: {describe_flight(report.log)}"
    written = []
    for name, fig in build_figures(report, whole_flight).items():
        title = fig.axes[0].get_title() or name
        written.append(save_figure(fig, out_dir / f"{name}.{fmt}", title, about, dpi))
    return written


def _trajectories(report: FlightReport, tl: Timeline) -> Figure:
    arr, keep = report.whole, tl.keep
    fig, (ax,) = new_figure(height_in=5.2)
    n = len(report.ids)
    mark = 4 if n <= MAX_LEGEND_SERIES else 2
    for k, vid in enumerate(report.ids):
        style = series_style(k, n=n)
        north, east = arr.pos_ned_m[keep, k, 0], arr.pos_ned_m[keep, k, 1]
        ax.plot(east, north, label=series_label(vid, n), **style)
        ax.plot(east[0], north[0], "o", color=style["color"], ms=mark)
        ax.plot(east[-1], north[-1], "s", color=style["color"], ms=mark)
    if report.target is not None:
        ax.plot(report.target.ne_m[keep, 1], report.target.ne_m[keep, 0], label="body (estimate)", **ESTIMATE)
    if arr.target_ned_m is not None:
        ax.plot(arr.target_ned_m[keep, 1], arr.target_ned_m[keep, 0], label="body (truth)", **TRUTH)
    goto = report.summary.goto
    if goto is not None:
        centre = formation_centre_ne_m(arr)[keep]
        ax.plot(centre[:, 1], centre[:, 0], color="0.25", lw=1.0, ls=(0, (1, 1)), label="centre")
        north, east = goto.goal_ne_m
        ax.plot(east, north, "*", color="black", ms=12, label="goal", zorder=5)
        ax.add_patch(Circle((east, north), goto.arrival_radius_m, fill=False, ls=":", color="black", lw=0.9))
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_xlabel("east [m]")
    ax.set_ylabel("north [m]")
    ax.set_title("Trajectories")
    handles, labels = ax.get_legend_handles_labels()
    marks: list[Artist] = [Line2D([], [], ls="", marker=m, color="0.3", ms=4) for m in "os"]
    legend_outside(ax, many=(n, many_vehicles(report.ids)), handles=[*handles, *marks],
                   labels=[*labels, "start", "end"])
    return fig


def _localization(report: FlightReport, tl: Timeline) -> Figure:
    assert report.target is not None
    arr, target, keep = report.whole, report.target, tl.keep
    source = "logged" if target.source == "log" else "computed from the log's ranges"
    has_truth = arr.target_ned_m is not None
    fig, axes = new_figure(rows=2 if has_truth else 1, height_in=3.4, sharex=False)
    ax = axes[0]
    ax.plot(target.ne_m[keep, 1], target.ne_m[keep, 0], label=f"estimate ({source})", **ESTIMATE)
    if arr.target_ned_m is not None:
        ax.plot(arr.target_ned_m[keep, 1], arr.target_ned_m[keep, 0], label="truth", **TRUTH)
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_xlabel("east [m]")
    ax.set_ylabel("north [m]")
    ax.set_title("Reference body: estimated and true track")
    legend_outside(ax)
    if has_truth:
        ax = axes[1]
        err = localization_error_m(arr, target)
        ax.plot(tl.x_s[keep], err[keep], color=ESTIMATE["color"], lw=1.0, label="|estimate - truth|")
        ax.plot(tl.x_s[keep], target.sigma_m[keep], color="#0072B2", ls="--", lw=1.0, label="reported 1 sigma")
        ax.axhline(0.5, color="black", ls=":", lw=0.9, label="0.5 m")
        ax.set_xlim(*tl.lim)
        ax.set_xlabel(tl.label)
        ax.set_ylabel("localization error [m]")
        shown = err[keep]
        top = float(np.nanpercentile(shown, 99)) * 1.2 if np.isfinite(shown).any() else 1.0
        ax.set_ylim(0, max(0.6, top))
        legend_outside(ax)
    return fig
