"""The figures of ``fleetctl report``, after thesis chapter 5, one file each:

    trajectories     vehicles and body in local north / east, a goto's goal (fig. 5.3, 5.15)
    pair_distances   every pair's distance, one panel per equilibrium length (5.2, 5.4)
    pair_errors      every pair's distance minus its equilibrium distance
    tracking_error   swarm centre to body (5.5, 5.9); with no truth, to the estimate
    heading_error    each vehicle's heading against the tracking direction, unwrapped (5.6)
    localization     the estimated against the true body track, the error as a cloud and over time
                     with its 1 sigma

How they look (colours, the mission-phase time axis, legends, metadata) is :mod:`figure_style`'s;
the time figures are :mod:`figures_time`'s. :func:`build_figures` makes them (the tests read
them), :func:`write_figures` writes them as PNG, PDF or SVG.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
from matplotlib.artist import Artist
from matplotlib.axes import Axes
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from matplotlib.patches import Circle
from numpy.typing import NDArray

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
    new_mosaic,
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
        "pair_distances": lambda: pair_distance_figure(report, tl) if report.drawn_pairs else None,
        "pair_errors": lambda: pair_error_figure(report, tl) if report.drawn_pairs else None,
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


BODY_BAND: dict[str, Any] = {**TRUTH, "lw": 4.0, "alpha": 0.3, "zorder": 2, "solid_capstyle": "butt"}
VEHICLE_ZORDER = 5  # over the body's band and its estimate: a vehicle flying on the body's line stays seen


def _trajectories(report: FlightReport, tl: Timeline) -> Figure:
    """Vehicles over the body: the body's truth a wide pale band beneath them (a square formation
    flies two of its vehicles along the body's line, which a black line on top hid), its start and
    end marked as the vehicles' are, hollow."""
    arr, keep = report.whole, tl.keep
    fig, (ax,) = new_figure(height_in=5.2)
    n = len(report.ids)
    mark = 4 if n <= MAX_LEGEND_SERIES else 2
    for k, vid in enumerate(report.ids):
        style = {**series_style(k, n=n), "zorder": VEHICLE_ZORDER}
        north, east = arr.pos_ned_m[keep, k, 0], arr.pos_ned_m[keep, k, 1]
        ax.plot(east, north, label=series_label(vid, n), **style)
        ax.plot(east[0], north[0], "o", color=style["color"], ms=mark, zorder=VEHICLE_ZORDER)
        ax.plot(east[-1], north[-1], "s", color=style["color"], ms=mark, zorder=VEHICLE_ZORDER)
    if report.target is not None:
        ax.plot(report.target.ne_m[keep, 1], report.target.ne_m[keep, 0], label="body (estimate)", **ESTIMATE)
    if arr.target_ned_m is not None:
        body = arr.target_ned_m[keep]
        ax.plot(body[:, 1], body[:, 0], label="body (truth)", **BODY_BAND)
        _mark_ends(ax, body[:, 1], body[:, 0])
    goto = report.summary.goto
    if goto is not None:
        centre = formation_centre_ne_m(arr)[keep]
        ax.plot(centre[:, 1], centre[:, 0], color="0.25", lw=1.0, ls=(0, (1, 1)), label="centre")
        north, east = goto.goal_ne_m
        ax.plot(east, north, "*", color="black", ms=12, label="goal", zorder=6)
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


def _mark_ends(ax: Axes, east: NDArray[np.float64], north: NDArray[np.float64]) -> None:
    """The body's first and last known position: a hollow circle and a hollow square, in black."""
    known = np.flatnonzero(np.isfinite(east) & np.isfinite(north))
    if not len(known):
        return
    for k, marker in ((known[0], "o"), (known[-1], "s")):
        ax.plot(east[k], north[k], marker, color="black", mfc="white", mew=1.3, ms=7, zorder=VEHICLE_ZORDER + 1)


def _localization(report: FlightReport, tl: Timeline) -> Figure:
    """The estimated and the true track; with the truth, beside it the estimate's error as a cloud
    (estimate minus truth, north and east, on a scale of centimetres where the track's is tens of
    metres and the two tracks lie on one another), and below, its size over time with the 1 sigma
    the estimator reported."""
    assert report.target is not None
    arr, target, keep = report.whole, report.target, tl.keep
    source = "logged" if target.source == "log" else "computed from the log's ranges"
    has_truth = arr.target_ned_m is not None
    layout = [["track", "error"], ["time", "time"]] if has_truth else [["track"]]
    fig, ax_of = new_mosaic(layout, height_in=6.8 if has_truth else 3.4)
    ax = ax_of["track"]
    ax.plot(target.ne_m[keep, 1], target.ne_m[keep, 0], label=f"estimate ({source})", **ESTIMATE)
    if arr.target_ned_m is not None:
        ax.plot(arr.target_ned_m[keep, 1], arr.target_ned_m[keep, 0], label="truth", **TRUTH)
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_xlabel("east [m]")
    ax.set_ylabel("north [m]")
    ax.set_title("Reference body track")
    if not has_truth:
        legend_outside(ax)
        return fig
    assert arr.target_ned_m is not None
    err = localization_error_m(arr, target)
    _error_cloud(ax_of["error"], target.ne_m[keep] - arr.target_ned_m[keep, :2])
    handles, labels = ax.get_legend_handles_labels()
    more, more_labels = ax_of["error"].get_legend_handles_labels()
    legend_outside(ax_of["error"], handles=[*handles, *more], labels=[*labels, *more_labels])
    ax = ax_of["time"]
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


def _error_cloud(ax: Axes, diff_ne: NDArray[np.float64]) -> None:
    """Estimate minus truth of each tick, east against north, around a 0.5 m circle; the scale of
    the 99th percentile of the error, so that a few outliers (the first estimates) do not flatten it."""
    known = np.isfinite(diff_ne).all(axis=1)
    d = diff_ne[known]
    ax.plot(d[:, 1], d[:, 0], ".", color=ESTIMATE["color"], ms=1.5, alpha=0.5, label="estimate - truth")
    ax.plot(0.0, 0.0, "+", color="black", ms=9, mew=1.2, zorder=5)
    ax.add_patch(Circle((0.0, 0.0), 0.5, fill=False, ls=":", color="black", lw=0.9))
    r = float(np.percentile(np.hypot(d[:, 0], d[:, 1]), 99)) * 1.15 if len(d) else 0.6
    lim = max(r, 0.05)
    ax.set_xlim(-lim, lim)
    ax.set_ylim(-lim, lim)
    ax.set_aspect("equal", adjustable="box")
    ax.set_xlabel("east error [m]")
    ax.set_ylabel("north error [m]")
    ax.set_title("its error", fontsize="small")
