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

from fleetctl.analysis.arrays import pair_distances_m
from fleetctl.analysis.figure_style import Timeline, legend_outside, new_figure, series_style, shade_phases
from fleetctl.analysis.flight_report import FlightReport
from fleetctl.control.yaw import desired_heading_deg, wrap_deg

__all__ = ["heading_error_deg", "heading_error_figure", "pair_distance_figure", "pair_error_figure",
           "tracking_error_figure", "unwrap_deg"]


def _time_axes(fig: Figure, report: FlightReport, tl: Timeline) -> None:
    for ax in fig.axes:
        ax.set_xlim(*tl.lim)
        shade_phases(ax, report, tl)
    fig.axes[-1].set_xlabel(tl.label)


def _pair_label(report: FlightReport, k: int) -> str:
    p = report.pairs[k]
    return f"{p.a}-{p.b}"


def pair_distance_figure(report: FlightReport, tl: Timeline) -> Figure:
    """One panel per equilibrium length (sides, diagonals), each on its own scale."""
    _, _, dist = pair_distances_m(report.whole)
    roles = list(dict.fromkeys(p.role for p in report.pairs))
    fig, axes = new_figure(rows=len(roles), height_in=2.3)
    for ax, role in zip(axes, roles, strict=True):
        ks = [k for k, p in enumerate(report.pairs) if p.role == role]
        for k in ks:
            ax.plot(tl.x_s[tl.keep], dist[tl.keep, k], label=_pair_label(report, k), **series_style(k))
        expected = report.pairs[ks[0]].expected_m
        ax.axhline(expected, color="black", ls="--", lw=0.9, label=f"equilibrium {expected:.3f} m")
        ax.set_ylabel(f"{role} [m]")
        legend_outside(ax)
    axes[0].set_title("Pair distances")
    _time_axes(fig, report, tl)
    return fig


def pair_error_figure(report: FlightReport, tl: Timeline) -> Figure:
    """d - d_eq for every pair: over the drawn ticks, and below, zoomed, over the steady-state window
    (the last ``WINDOW_S`` of the mission), where centimetres show."""
    _, _, dist = pair_distances_m(report.whole)
    err = dist - np.array([p.expected_m for p in report.pairs])
    t_end = float(report.mission.t_s[-1])
    window = report.summary.steady_s
    steady = report.in_mission & (report.whole.t_s >= t_end - window)
    fig, axes = new_figure(rows=2, height_in=2.4, sharex=False)
    for ax, keep in zip(axes, (tl.keep, steady), strict=True):
        for k in range(err.shape[1]):
            ax.plot(tl.x_s[keep], err[keep, k], label=_pair_label(report, k), **series_style(k))
        ax.axhline(0.0, color="black", lw=0.8)
        shown = np.abs(err[keep])
        span = float(np.nanmax(shown)) * 1.1 if np.isfinite(shown).any() else 1.0
        ax.set_ylim(-max(span, 0.005), max(span, 0.005))
    axes[0].set_ylabel("d - d_eq [m]")
    axes[0].set_title("Formation error of every pair")
    legend_outside(axes[0])
    _time_axes(fig, report, tl)
    axes[1].set_xlim(float(tl.x_s[steady][0]), float(tl.x_s[steady][-1]))
    axes[1].set_ylabel(f"last {window:.3g} s [m]")
    return fig


def tracking_error_figure(report: FlightReport, tl: Timeline) -> Figure | None:
    arr = report.whole
    centre = arr.pos_ned_m[:, :, :2].mean(axis=1)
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
    for k, vid in enumerate(report.ids):
        ax.plot(tl.x_s[tl.keep], err[tl.keep, k], label=vid, **series_style(k, stacked=True))
    ax.axhline(0.0, color="black", lw=0.8)
    ax.set_ylabel("heading error [deg]")
    ax.set_title("Heading against the tracking direction")
    legend_outside(ax)
    _time_axes(fig, report, tl)
    return fig
