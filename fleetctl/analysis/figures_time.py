"""The report's figures over time, after thesis chapter 5 (styles: :mod:`figure_style`).

    pair_distances   every pair's distance, one panel per equilibrium length (fig. 5.2, 5.4)
    pair_errors      every pair's distance minus its equilibrium distance (d - d_eq)
    tracking_error   swarm centre to body (fig. 5.5, 5.9); with no truth, to the estimate
    heading_error    each vehicle's heading against the tracking direction, unwrapped (fig. 5.6)
"""

from __future__ import annotations

import numpy as np
from matplotlib.figure import Figure
from numpy.typing import NDArray

from fleetctl.analysis.arrays import formation_centre_ne_m, pair_distances_m
from fleetctl.analysis.figure_style import (
    Timeline,
    legend_outside,
    many_vehicles,
    new_figure,
    series_label,
    series_style,
    shade_phases,
)
from fleetctl.analysis.flight_report import FlightReport
from fleetctl.control.yaw import desired_heading_deg, wrap_deg

__all__ = ["heading_error_deg", "heading_error_figure", "pair_distance_figure", "pair_error_figure",
           "tracking_error_figure", "unwrap_deg"]


def _time_axes(fig: Figure, report: FlightReport, tl: Timeline) -> None:
    for ax in fig.axes:
        ax.set_xlim(*tl.lim)
        shade_phases(ax, report, tl)
    fig.axes[-1].set_xlabel(tl.label)


MAX_PANELS = 4  # pair-distance panels, one per equilibrium length; the shortest when there are more


def _report_pair_distances_m(report: FlightReport) -> NDArray[np.float64]:
    """Every tick's distance of each of the report's pairs (those of the formation it judged), T x P."""
    return pair_distances_m(report.whole)[2][:, [p.k for p in report.pairs]]


def _pair_label(report: FlightReport, k: int) -> str:
    p = report.pairs[k]
    return series_label(f"{p.a}-{p.b}", len(report.pairs))


def _many_pairs(report: FlightReport) -> tuple[int, str]:
    pairs = report.pairs
    return len(pairs), (f"{len(pairs)} pairs,\n{pairs[0].a}-{pairs[0].b} (dark) to {pairs[-1].a}-{pairs[-1].b} (light)"
                        if pairs else "pairs")


def pair_distance_figure(report: FlightReport, tl: Timeline) -> Figure:
    """One panel per equilibrium length (sides, diagonals), each on its own scale; with more than
    :data:`MAX_PANELS` lengths (a large formation), the shortest ones: the neighbours, whose
    spacing is what keeps the fleet apart (every pair's error is in the pair-error figure)."""
    dist = _report_pair_distances_m(report)
    lengths = {p.role: p.expected_m for p in report.pairs}
    roles = sorted(lengths, key=lengths.__getitem__)
    shown = roles[:MAX_PANELS]
    fig, axes = new_figure(rows=len(shown), height_in=2.3)
    for ax, role in zip(axes, shown, strict=True):
        ks = [k for k, p in enumerate(report.pairs) if p.role == role]
        for k in ks:
            ax.plot(tl.x_s[tl.keep], dist[tl.keep, k], label=_pair_label(report, k),
                    **series_style(k, n=len(report.pairs)))
        expected = report.pairs[ks[0]].expected_m
        ax.axhline(expected, color="black", ls="--", lw=0.9, label=f"equilibrium {expected:.3f} m")
        ax.set_ylabel(f"{role} [m]")
        legend_outside(ax, many=(len(report.pairs), f"{len(ks)} {role} pairs"))
    more = f" (the {len(shown)} shortest of {len(roles)} equilibrium lengths)" if len(roles) > len(shown) else ""
    axes[0].set_title(f"Pair distances{more}")
    _time_axes(fig, report, tl)
    return fig


def pair_error_figure(report: FlightReport, tl: Timeline) -> Figure:
    """d - d_eq for every pair: over the drawn ticks, and below, zoomed, over the steady-state window
    (the last ``WINDOW_S`` of the mission), where centimetres show."""
    dist = _report_pair_distances_m(report)
    err = dist - np.array([p.expected_m for p in report.pairs])
    t_end = float(report.mission.t_s[-1])
    window = report.summary.steady_s
    steady = report.in_mission & (report.whole.t_s >= t_end - window)
    fig, axes = new_figure(rows=2, height_in=2.4, sharex=False)
    for ax, keep in zip(axes, (tl.keep, steady), strict=True):
        for k in range(err.shape[1]):
            ax.plot(tl.x_s[keep], err[keep, k], label=_pair_label(report, k), **series_style(k, n=err.shape[1]))
        ax.axhline(0.0, color="black", lw=0.8)
        shown = np.abs(err[keep])
        span = float(np.nanmax(shown)) * 1.1 if np.isfinite(shown).any() else 1.0
        ax.set_ylim(-max(span, 0.005), max(span, 0.005))
    axes[0].set_ylabel("d - d_eq [m]")
    axes[0].set_title("Formation error of every pair")
    legend_outside(axes[0], many=_many_pairs(report))
    _time_axes(fig, report, tl)
    axes[1].set_xlim(float(tl.x_s[steady][0]), float(tl.x_s[steady][-1]))
    axes[1].set_ylabel(f"last {window:.3g} s [m]")
    return fig


def tracking_error_figure(report: FlightReport, tl: Timeline) -> Figure | None:
    arr = report.whole
    centre = formation_centre_ne_m(arr)
    if arr.target_ned_m is not None:
        body, what = arr.target_ned_m[:, :2], "true body"
    elif report.target is not None:
        body, what = report.target.ne_m, "estimated body"
    else:
        return None
    err = np.linalg.norm(centre - body, axis=1)
    fig, (ax,) = new_figure()
    ax.plot(tl.x_s[tl.keep], err[tl.keep], color="black", lw=1.2, label=f"|swarm centre - {what}|")
    top = float(np.nanmax(err[tl.keep])) if np.isfinite(err[tl.keep]).any() else 1.0
    ax.set_ylim(0.0, top * 1.1 or 1.0)
    ax.set_ylabel("tracking error [m]")
    ax.set_title("Tracking error, horizontal")
    legend_outside(ax)
    _time_axes(fig, report, tl)
    return fig


def heading_error_deg(report: FlightReport) -> NDArray[np.float64]:
    """T x N over every tick: heading minus the tracking direction, wrapped; NaN below v_th."""
    arr = report.whole
    v_th = float(report.log.header["config"]["yaw"]["v_th"])
    speed = np.linalg.norm(arr.track_ne_m_s, axis=1)
    desired = np.array([desired_heading_deg(v) for v in arr.track_ne_m_s])
    err = wrap_deg(arr.heading_deg - desired[:, None])
    return np.where((speed >= v_th)[:, None], err, np.nan)


def unwrap_deg(values: NDArray[np.float64]) -> NDArray[np.float64]:
    """Each column unwrapped over time (no jump of 360 deg at +-180), within its runs of finite values;
    a run that unwraps away from zero is shifted back by whole turns."""
    out = np.array(values, dtype=float, copy=True)
    for col in out.T:
        finite = np.isfinite(col)
        edges = np.flatnonzero(np.diff(np.concatenate([[0], finite.astype(int), [0]])))
        for a, b in zip(edges[::2], edges[1::2], strict=True):
            run = np.unwrap(col[a:b], period=360.0)
            col[a:b] = run - 360.0 * np.round(np.median(run) / 360.0)
    return out


def heading_error_figure(report: FlightReport, tl: Timeline) -> Figure | None:
    err = unwrap_deg(heading_error_deg(report))
    if not np.isfinite(err[tl.keep]).any():
        return None  # no tracking velocity above v_th: headings are held, nothing to compare
    fig, (ax,) = new_figure()
    n = len(report.ids)
    for k, vid in enumerate(report.ids):
        ax.plot(tl.x_s[tl.keep], err[tl.keep, k], label=series_label(vid, n), **series_style(k, stacked=True, n=n))
    ax.axhline(0.0, color="black", lw=0.8)
    ax.set_ylabel("heading error [deg]")
    ax.set_title("Heading against the tracking direction")
    legend_outside(ax, many=(n, many_vehicles(list(report.ids))))
    _time_axes(fig, report, tl)
    return fig
