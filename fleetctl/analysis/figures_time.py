"""The report's figures over time, after thesis chapter 5 (styles: :mod:`figure_style`).

    pair_distances   every pair's distance, one panel per equilibrium length (fig. 5.2, 5.4)
    pair_errors      every pair's distance minus its equilibrium distance (d - d_eq)
    tracking_error   swarm centre to body (fig. 5.5, 5.9); with no truth, to the estimate
    heading_error    each vehicle's heading against the tracking direction, unwrapped (fig. 5.6)
"""

from __future__ import annotations

import numpy as np
from matplotlib.axes import Axes
from matplotlib.figure import Figure
from numpy.typing import NDArray

from fleetctl.analysis.arrays import formation_centre_ne_m, pair_distances_m
from fleetctl.analysis.departures import DepartureReason
from fleetctl.analysis.drawable_text import drawable_text
from fleetctl.analysis.figure_style import (
    MAX_LEGEND_SERIES,
    Timeline,
    legend_outside,
    many_vehicles,
    new_figure,
    series_label,
    series_style,
    shade_phases,
)
from fleetctl.analysis.flight_report import FlightReport
from fleetctl.analysis.logged_config import logged_config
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
    return pair_distances_m(report.whole)[2][:, [p.k for p in report.drawn_pairs]]


def _pair_name(report: FlightReport, k: int) -> str:
    p = report.drawn_pairs[k]
    return drawable_text(f"{p.a}-{p.b}")


def _pair_label(report: FlightReport, k: int) -> str:
    return series_label(_pair_name(report, k), len(report.drawn_pairs))


def pair_distance_figure(report: FlightReport, tl: Timeline) -> Figure:
    """One panel per equilibrium length (sides, diagonals), each on its own scale; with more than
    :data:`MAX_PANELS` lengths (a large formation), the shortest ones: the neighbours, whose
    spacing is what keeps the fleet apart (every pair's error is in the pair-error figure)."""
    dist = _report_pair_distances_m(report)
    lengths = {p.role: p.expected_m for p in report.drawn_pairs}
    roles = sorted(lengths, key=lengths.__getitem__)
    shown = roles[:MAX_PANELS]
    fig, axes = new_figure(rows=len(shown), height_in=2.3)
    for ax, role in zip(axes, shown, strict=True):
        ks = [k for k, p in enumerate(report.drawn_pairs) if p.role == role]
        for k in ks:
            ax.plot(tl.x_s[tl.keep], dist[tl.keep, k], label=_pair_label(report, k),
                    **series_style(k, n=len(report.drawn_pairs)))
        expected = report.drawn_pairs[ks[0]].expected_m
        ax.axhline(expected, color="black", ls="--", lw=0.9, label=f"equilibrium {expected:.3f} m")
        ax.set_ylabel(f"{role} [m]")
        legend_outside(ax, many=(len(report.drawn_pairs), f"{len(ks)} {role} pairs"))
    more = f" (the {len(shown)} shortest of {len(roles)} equilibrium lengths)" if len(roles) > len(shown) else ""
    axes[0].set_title(f"Pair distances{more}")
    _time_axes(fig, report, tl)
    return fig


WORST_PAIRS = 3  # named in the pair-error figure of a large formation


def pair_error_figure(report: FlightReport, tl: Timeline) -> Figure:
    """d - d_eq for every pair: over the drawn ticks, and below, zoomed, over the steady state
    (the summary's window), where centimetres show; no second panel for a mission with no steady
    state. Beyond :data:`MAX_LEGEND_SERIES` pairs (120 at N = 16) their distribution: the median,
    the middle half and the range of the pairs at each tick, and the :data:`WORST_PAIRS` pairs
    worst in the steady state drawn and named."""
    err = _report_pair_distances_m(report) - np.array([p.expected_m for p in report.drawn_pairs])
    s = report.summary
    t_end = float(report.mission.t_s[-1])
    steady = report.in_mission & (report.whole.t_s >= t_end - s.steady_s) if s.has_steady_state else None
    fig, axes = new_figure(rows=1 if steady is None else 2, height_in=2.4, sharex=False)
    panels = [tl.keep] if steady is None else [tl.keep, steady]
    worst = _worst_pairs(err[steady if steady is not None else tl.keep])
    for ax, keep in zip(axes, panels, strict=True):
        if len(report.drawn_pairs) > MAX_LEGEND_SERIES:
            _pair_error_distribution(ax, tl.x_s[keep], err[keep])
            for q, k in enumerate(worst):
                ax.plot(tl.x_s[keep], err[keep, k], label=f"{_pair_name(report, k)} (worst {q + 1})",
                        **series_style(q + 1, n=len(worst) + 1))
        else:
            for k in range(err.shape[1]):
                ax.plot(tl.x_s[keep], err[keep, k], label=_pair_label(report, k), **series_style(k, n=err.shape[1]))
        ax.axhline(0.0, color="black", lw=0.8)
        shown = np.abs(err[keep])
        span = float(np.nanmax(shown)) * 1.1 if np.isfinite(shown).any() else 1.0
        ax.set_ylim(-max(span, 0.005), max(span, 0.005))
        ax.set_ylabel("d - d_eq [m]")
    axes[0].set_title("Formation error of every pair")
    legend_outside(axes[0])
    _time_axes(fig, report, tl)
    if steady is not None:
        axes[1].set_xlim(float(tl.x_s[steady][0]), float(tl.x_s[steady][-1]))
        axes[1].set_title(f"steady state: the last {s.steady_s:g} s of the mission", fontsize="small")
    return fig


def _worst_pairs(err: NDArray[np.float64]) -> list[int]:
    """The columns of the :data:`WORST_PAIRS` largest max |error| (NaN columns last)."""
    worst = np.full(err.shape[1], -1.0)
    seen = np.isfinite(err).any(axis=0)
    worst[seen] = np.nanmax(np.abs(err[:, seen]), axis=0)
    return [int(k) for k in np.argsort(-worst, kind="stable")[:WORST_PAIRS] if worst[k] >= 0]


def _pair_error_distribution(ax: Axes, x: NDArray[np.float64], err: NDArray[np.float64]) -> None:
    """Per tick, over the pairs: the range (min to max), the middle half (25 to 75 %) and the median."""
    q = np.full((len(x), 5), np.nan)
    rows = np.isfinite(err).any(axis=1)  # a tick with no pair at all would warn "All-NaN slice"
    q[rows] = np.nanpercentile(err[rows], [0, 25, 50, 75, 100], axis=1).T
    n = err.shape[1]
    ax.fill_between(x, q[:, 0], q[:, 4], color="0.82", lw=0, label=f"all {n} pairs, min to max")
    ax.fill_between(x, q[:, 1], q[:, 3], color="0.55", lw=0, label="middle half of the pairs")
    ax.plot(x, q[:, 2], color="black", lw=1.0, label="median pair")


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
    """T x N over every tick: heading minus the tracking direction (eq. 4.16), wrapped; NaN below
    v_th (the yaw law holds the heading there, eq. 4.18) and for a vehicle out of the formation."""
    arr = report.whole
    err = wrap_deg(arr.heading_deg - _desired_deg(arr.track_ne_m_s)[:, None])
    counted = _moving(report)[:, None] & (arr.active if arr.active is not None else True)
    return np.where(counted, err, np.nan)


def _desired_deg(track_ne_m_s: NDArray[np.float64]) -> NDArray[np.float64]:
    return np.array([desired_heading_deg(v) for v in track_ne_m_s])


def _moving(report: FlightReport) -> NDArray[np.bool_]:
    """Per tick of ``report.whole``: the tracking speed is v_th or more, there is a direction to face."""
    return np.linalg.norm(report.whole.track_ne_m_s, axis=1) >= logged_config(report.log).yaw.v_th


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
    """Each vehicle's heading error (the vehicles turn alike, so their curves lie on one another),
    and below, each one's difference from the fleet's median, which tells them apart. Shaded: the
    ticks below v_th, where the heading is held and there is no error to draw (the gaps of a body
    that stops and turns); a vehicle that left the formation has its curve end at a cross, named."""
    wrapped = heading_error_deg(report)
    err = unwrap_deg(wrapped)
    if not np.isfinite(err[tl.keep]).any():
        return None  # no tracking velocity above v_th: headings are held, nothing to compare
    fig, axes = new_figure(rows=2, height_in=2.4)
    n = len(report.ids)
    x = tl.x_s[tl.keep]
    spread = _from_median_deg(wrapped)
    for ax, values in zip(axes, (err, spread), strict=True):
        for k, vid in enumerate(report.ids):
            ax.plot(x, values[tl.keep, k], label=series_label(vid, n), **series_style(k, stacked=True, n=n))
        ax.fill_between(x, 0, 1, where=~_moving(report)[tl.keep], transform=ax.get_xaxis_transform(),
                        color="#E8E0C8", lw=0, zorder=0, label="below v_th: heading held")
        ax.axhline(0.0, color="black", lw=0.8)
    _mark_departures(axes[0], report, tl, err)
    axes[0].set_ylabel("heading error [deg]")
    axes[1].set_ylabel("minus fleet median [deg]")
    towards = "the direction to the goal" if report.log.header.get("mode") == "goto" else "the tracking direction"
    axes[0].set_title(f"Heading against {towards}")
    legend_outside(axes[0], many=(n, many_vehicles(list(report.ids))))
    _time_axes(fig, report, tl)
    return fig


def _from_median_deg(err: NDArray[np.float64]) -> NDArray[np.float64]:
    """Each vehicle's heading error minus the fleet's median at that tick, wrapped (NaN where none)."""
    out = np.full(err.shape, np.nan)
    rows = np.isfinite(err).any(axis=1)  # a tick with no vehicle at all would warn "All-NaN slice"
    out[rows] = wrap_deg(err[rows] - np.nanmedian(err[rows], axis=1)[:, None])
    return out


def _mark_departures(ax: Axes, report: FlightReport, tl: Timeline, err: NDArray[np.float64]) -> None:
    """A cross where a vehicle's curve ends because it left the formation, and its id and why."""
    ids = list(report.ids)
    labelled = False
    for d in report.summary.departures:
        k = ids.index(d.vehicle)
        before = np.flatnonzero(tl.keep & np.isfinite(err[:, k]) & (report.whole.t_s < d.t_s))
        if not len(before):
            continue
        x, y = float(tl.x_s[before[-1]]), float(err[before[-1], k])
        ax.plot(x, y, "x", color="black", ms=7, mew=1.5, zorder=6,
                label="" if labelled else "left the formation")
        labelled = True
        why = d.event_text if d.reason is DepartureReason.OTHER else d.reason.value
        ax.annotate(drawable_text(f"{d.vehicle} left: {why}"), (x, y), xytext=(4, 6), textcoords="offset points",
                    fontsize="x-small", clip_on=True)
