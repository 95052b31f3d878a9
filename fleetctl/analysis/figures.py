"""The PNG figures of ``fleetctl report``, after thesis chapter 5.

    trajectories.png     vehicles and body in local north / east (fig. 5.3, 5.15)
    pair_distances.png   every pair's distance over time, equilibrium side and diagonal (5.2, 5.4)
    tracking_error.png   swarm centre to body over time (5.5, 5.9); with no truth, to the estimate
    heading_error.png    each vehicle's heading against the tracking direction (5.6)
    localization.png     the estimated against the true body track, and the error with its 1 sigma

matplotlib's object API on the Agg canvas: no pyplot, no global backend switch, no display.
Times are seconds since the log started; the mission phase is marked.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from matplotlib.axes import Axes
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from numpy.typing import NDArray

from fleetctl.analysis.arrays import pair_distances_m
from fleetctl.analysis.flight_report import FlightReport
from fleetctl.analysis.target_estimates import localization_error_m
from fleetctl.control.yaw import desired_heading_deg, wrap_deg

__all__ = ["FIGURES", "heading_error_deg", "write_figures"]

FIGURES = ("trajectories", "pair_distances", "tracking_error", "heading_error", "localization")
DPI = 110


def _figure(rows: int = 1, height_in: float = 4.5) -> tuple[Figure, list[Axes]]:
    fig = Figure(figsize=(8.0, height_in * rows), dpi=DPI, layout="constrained")
    FigureCanvasAgg(fig)
    axes = [fig.add_subplot(rows, 1, k + 1) for k in range(rows)]
    return fig, axes


def _save(fig: Figure, path: Path) -> Path:
    fig.savefig(path)
    return path


def _mission_span(ax: Axes, report: FlightReport) -> None:
    t = report.mission.t_s
    ax.axvspan(float(t[0]), float(t[-1]), color="0.93", zorder=0, label="mission phase")


def _title(report: FlightReport, what: str) -> str:
    sim = report.log.header.get("sim") or {}
    case = f" - {sim.get('scenario')}, start {sim.get('start')}" if sim else ""
    return f"{what} ({report.log.header.get('mode')}{case})"


def heading_error_deg(report: FlightReport) -> NDArray[np.float64]:
    """T x N over every tick: heading minus the tracking direction, wrapped; NaN below v_th."""
    arr = report.whole
    v_th = float(report.log.header["config"]["yaw"]["v_th"])
    speed = np.linalg.norm(arr.track_ne_m_s, axis=1)
    desired = np.array([desired_heading_deg(v) for v in arr.track_ne_m_s])
    err = wrap_deg(arr.heading_deg - desired[:, None])
    return np.where((speed >= v_th)[:, None], err, np.nan)


def write_figures(report: FlightReport, out_dir: Path) -> list[Path]:
    """Write every figure the log has data for; returns their paths."""
    out_dir.mkdir(parents=True, exist_ok=True)
    written = [_trajectories(report, out_dir / "trajectories.png")]
    if report.pairs:
        written.append(_pair_distances(report, out_dir / "pair_distances.png"))
    tracking = _tracking_error(report, out_dir / "tracking_error.png")
    if tracking is not None:
        written.append(tracking)
    heading = _heading_error(report, out_dir / "heading_error.png")
    if heading is not None:
        written.append(heading)
    if report.target is not None:
        written.append(_localization(report, out_dir / "localization.png"))
    return written


def _trajectories(report: FlightReport, path: Path) -> Path:
    arr = report.whole
    fig, (ax,) = _figure(height_in=6.5)
    for k, vid in enumerate(report.ids):
        line = ax.plot(arr.pos_ned_m[:, k, 1], arr.pos_ned_m[:, k, 0], lw=1.2, label=vid)[0]
        ax.plot(arr.pos_ned_m[0, k, 1], arr.pos_ned_m[0, k, 0], "o", color=line.get_color(), ms=4)
        ax.plot(arr.pos_ned_m[-1, k, 1], arr.pos_ned_m[-1, k, 0], "s", color=line.get_color(), ms=4)
    if arr.target_ned_m is not None:
        ax.plot(arr.target_ned_m[:, 1], arr.target_ned_m[:, 0], "k--", lw=1.5, label="body (truth)")
    if report.target is not None:
        ax.plot(report.target.ne_m[:, 1], report.target.ne_m[:, 0], ":", color="tab:red", lw=1.2,
                label="body (estimate)")
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_xlabel("east [m]")
    ax.set_ylabel("north [m]")
    source = "truth" if arr.from_truth else "GNSS"
    ax.set_title(_title(report, f"Trajectories in the local frame ({source}; o start, s end)"))
    ax.grid(True, alpha=0.3)
    ax.legend(loc="best", fontsize="small")
    return _save(fig, path)


def _pair_distances(report: FlightReport, path: Path) -> Path:
    i, j, dist = pair_distances_m(report.whole)
    fig, (ax,) = _figure()
    _mission_span(ax, report)
    ids = report.ids
    for k in range(len(i)):
        ax.plot(report.whole.t_s, dist[:, k], lw=1.0, label=f"{ids[i[k]]}-{ids[j[k]]}")
    exp = report.expected_m
    lengths = np.unique(np.round(exp, 6))
    for n, length in enumerate(lengths):
        name = "equilibrium side" if n == 0 else "equilibrium diagonal"
        ax.axhline(length, color="k", ls="--", lw=0.9)
        ax.annotate(f"{name} {length:.3f} m", (report.whole.t_s[0], length), ha="left", va="bottom", fontsize="small")
    ax.set_xlabel("time [s]")
    ax.set_ylabel("horizontal distance [m]")
    ax.set_title(_title(report, "Distance of every pair"))
    ax.grid(True, alpha=0.3)
    ax.legend(loc="center right", fontsize="small", ncols=2)
    return _save(fig, path)


def _tracking_error(report: FlightReport, path: Path) -> Path | None:
    arr = report.whole
    centre = arr.pos_ned_m[:, :, :2].mean(axis=1)
    if arr.target_ned_m is not None:
        body, what = arr.target_ned_m[:, :2], "true body"
    elif report.target is not None:
        body, what = report.target.ne_m, "estimated body"
    else:
        return None
    err = np.linalg.norm(centre - body, axis=1)
    fig, (ax,) = _figure()
    _mission_span(ax, report)
    ax.plot(arr.t_s, err, lw=1.2, label=f"|swarm centre - {what}|")
    ax.set_xlabel("time [s]")
    ax.set_ylabel("tracking error [m]")
    ax.set_ylim(bottom=0)
    ax.set_title(_title(report, "Tracking error, horizontal"))
    ax.grid(True, alpha=0.3)
    ax.legend(loc="upper right", fontsize="small")
    return _save(fig, path)


def _heading_error(report: FlightReport, path: Path) -> Path | None:
    err = heading_error_deg(report)
    if not np.isfinite(err).any():
        return None  # no tracking velocity above v_th: headings are held, nothing to compare
    fig, (ax,) = _figure()
    _mission_span(ax, report)
    for k, vid in enumerate(report.ids):
        ax.plot(report.whole.t_s, err[:, k], lw=1.0, label=vid)
    ax.axhline(0.0, color="k", lw=0.8)
    ax.set_xlabel("time [s]")
    ax.set_ylabel("heading error [deg]")
    ax.set_title(_title(report, "Heading error against the tracking direction (eq. 4.16-4.18)"))
    ax.grid(True, alpha=0.3)
    ax.legend(loc="upper right", fontsize="small")
    return _save(fig, path)


def _localization(report: FlightReport, path: Path) -> Path:
    assert report.target is not None
    arr, target = report.whole, report.target
    source = "logged" if target.source == "log" else "computed from the log's ranges"
    has_truth = arr.target_ned_m is not None
    fig, axes = _figure(rows=2 if has_truth else 1)
    ax = axes[0]
    if arr.target_ned_m is not None:
        ax.plot(arr.target_ned_m[:, 1], arr.target_ned_m[:, 0], "k-", lw=1.5, label="true body")
    ax.plot(target.ne_m[:, 1], target.ne_m[:, 0], ".", color="tab:red", ms=1.5, label=f"estimate ({source})")
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_xlabel("east [m]")
    ax.set_ylabel("north [m]")
    ax.set_title(_title(report, "Reference body: estimated and true track"))
    ax.grid(True, alpha=0.3)
    ax.legend(loc="best", fontsize="small")
    if has_truth:
        ax = axes[1]
        _mission_span(ax, report)
        err = localization_error_m(arr, target)
        ax.plot(arr.t_s, err, lw=1.0, color="tab:red", label="|estimate - truth|")
        ax.plot(arr.t_s, target.sigma_m, lw=1.0, color="tab:blue", ls="--", label="reported 1 sigma")
        ax.axhline(0.5, color="k", ls=":", lw=0.9, label="0.5 m")
        ax.set_xlabel("time [s]")
        ax.set_ylabel("localization error [m]")
        ax.set_ylim(0, max(0.6, float(np.nanpercentile(err, 99)) * 1.2) if np.isfinite(err).any() else 1.0)
        ax.set_title("Localization error")
        ax.grid(True, alpha=0.3)
        ax.legend(loc="upper right", fontsize="small")
    return _save(fig, path)
