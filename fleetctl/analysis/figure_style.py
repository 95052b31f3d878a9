"""How ``fleetctl report``'s figures look, one rule for all: colours, line styles, time axis, files.

- The body's truth is always solid black, its estimate dashed vermillion; vehicles and pairs take
  six colours (Okabe-Ito's and Paul Tol's, safe for colour-blind readers) chosen for the distance
  between them: any two of them, or one of them and the truth or the estimate, are at least 40
  apart in CIELAB (Okabe-Ito's blue and sky blue were 26; ``tests/test_figure_style.py``), each with
  its own line style too, so that curves stay apart in greyscale print.
- Vehicle ids are drawn through :func:`~fleetctl.analysis.drawable_text.drawable_text`: a
  character matplotlib's fonts lack (an emoji) is written as its name, never a box and a warning.
- Time axes span the mission phase (``mission time [s]``, 0 at its start): the climb and the
  landing would set the scale and flatten what the figure is about. ``whole_flight`` shows every
  phase on ``flight time [s]`` with the phases other than the mission shaded and named.
- Titles are short; what flight it was (mode, backend, scenario, seed, log file, start time) goes
  into the file's metadata (PNG ``Description``, PDF ``Subject``, SVG ``Description``).
- Legends sit outside the axes, to the right, where they cover nothing. Beyond
  :data:`MAX_LEGEND_SERIES` vehicles (or pairs) a legend entry each would run off the figure and
  twelve colours no longer tell them apart: the curves then take a colour map by index (viridis,
  first dark to last light), solid and thin, and the legend has one entry for all of them
  (``64 vehicles, v0 (dark) to v63 (light)``).

matplotlib's object API on the Agg canvas: no pyplot, no global backend switch, no display.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from matplotlib import colormaps
from matplotlib.axes import Axes
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from numpy.typing import NDArray

from fleetctl import __version__
from fleetctl.analysis.drawable_text import drawable_text
from fleetctl.analysis.flight_report import FlightReport

__all__ = [
    "ESTIMATE",
    "FORMATS",
    "MAX_LEGEND_SERIES",
    "SERIES_COLOURS",
    "TRUTH",
    "Timeline",
    "legend_outside",
    "many_vehicles",
    "new_figure",
    "new_mosaic",
    "save_figure",
    "series_label",
    "series_style",
    "shade_phases",
    "timeline",
]

FORMATS = ("png", "pdf", "svg")
WIDTH_IN = 7.0  # a two-column page's text width; fonts at matplotlib's 10 pt read well at that size
PANEL_HEIGHT_IN = 2.9
TRUTH: dict[str, Any] = {"color": "black", "ls": "-", "lw": 1.3, "zorder": 4}
ESTIMATE: dict[str, Any] = {"color": "#D55E00", "ls": "--", "lw": 1.6, "zorder": 3}
SERIES_COLOURS = ("#0072B2", "#009E73", "#882255", "#999933", "#332288", "#7F7F7F")  # blue green wine olive indigo grey
_DASHES = ("-", "--", "-.", ":")
_PHASE_NAMES = {"climb": "climb", "held": "hold", "land": "landing"}
MAX_LEGEND_SERIES = 12  # distinct colour and dash pairs; beyond, one legend entry and a colour map
_MANY = colormaps["viridis"]
_MANY_SPAN = 0.9  # viridis' last tenth is a yellow too pale on white


def _many(k: int, n: int) -> Any:
    return _MANY(_MANY_SPAN * k / max(n - 1, 1))


def series_style(k: int, stacked: bool = False, n: int = 0) -> dict[str, Any]:
    """Colour and line style of the ``k``-th of ``n`` vehicles or pairs (distinct up to 12; beyond
    :data:`MAX_LEGEND_SERIES`, a colour map by index). ``stacked``: the first curves are drawn wider,
    so that curves lying on each other still all show."""
    if n > MAX_LEGEND_SERIES:
        return {"color": _many(k, n), "ls": "-", "lw": 0.7}
    width = 2.8 - 0.6 * (k % 4) if stacked else 1.2
    return {"color": SERIES_COLOURS[k % len(SERIES_COLOURS)], "ls": _DASHES[k % len(_DASHES)], "lw": width}


def series_label(label: str, n: int) -> str:
    """The curve's legend label, drawable; none of its own beyond :data:`MAX_LEGEND_SERIES`
    (matplotlib leaves labels starting with ``_`` out of legends)."""
    label = drawable_text(label)
    return f"_{label}" if n > MAX_LEGEND_SERIES else label


def new_figure(rows: int = 1, height_in: float = PANEL_HEIGHT_IN, sharex: bool = True) -> tuple[Figure, list[Axes]]:
    fig = Figure(figsize=(WIDTH_IN, height_in * rows), layout="constrained")
    FigureCanvasAgg(fig)
    first = fig.add_subplot(rows, 1, 1)
    axes = [first] + [fig.add_subplot(rows, 1, k + 1, sharex=first if sharex else None) for k in range(1, rows)]
    for ax in axes:
        ax.grid(True, alpha=0.3)
    return fig, axes


def new_mosaic(layout: list[list[str]], height_in: float) -> tuple[Figure, dict[str, Axes]]:
    """A figure of named panels (matplotlib's ``subplot_mosaic``), gridded as :func:`new_figure`'s."""
    fig = Figure(figsize=(WIDTH_IN, height_in), layout="constrained")
    FigureCanvasAgg(fig)
    axes = fig.subplot_mosaic(layout)
    for ax in axes.values():
        ax.grid(True, alpha=0.3)
    return fig, axes


def many_vehicles(ids: list[str]) -> str:
    """What the one legend entry of many vehicles says they are."""
    if not ids:
        return "vehicles"
    return f"{len(ids)} vehicles,\n{drawable_text(ids[0])} (dark) to {drawable_text(ids[-1])} (light)"


def legend_outside(ax: Axes, many: tuple[int, str] | None = None, **kwargs: Any) -> None:
    """The legend to the right of the axes, outside them (the constrained layout makes room).
    ``many``: (n, their one label) of the n series drawn with :func:`series_style`; beyond
    :data:`MAX_LEGEND_SERIES` they get that one entry, first in the legend."""
    if many is not None and many[0] > MAX_LEGEND_SERIES:
        handles, labels = kwargs.pop("handles", None), kwargs.pop("labels", None)
        if handles is None or labels is None:
            handles, labels = ax.get_legend_handles_labels()
        proxy = Line2D([], [], color=_many(many[0] // 2, many[0]), lw=2.0)
        kwargs["handles"], kwargs["labels"] = [proxy, *handles], [many[1], *labels]
    ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), borderaxespad=0.0, fontsize="small", frameon=False,
              **kwargs)


@dataclass(frozen=True)
class Timeline:
    """The time axis of a report's time figures, over the ticks of ``report.whole``."""

    x_s: NDArray[np.float64]  # every tick's abscissa
    keep: NDArray[np.bool_]  # the ticks drawn
    label: str
    lim: tuple[float, float]
    whole_flight: bool


def timeline(report: FlightReport, whole_flight: bool = False) -> Timeline:
    t, mission = report.whole.t_s, report.mission.t_s
    if whole_flight:
        return Timeline(t, np.ones(len(t), bool), "flight time [s]", (float(t[0]), float(t[-1])), True)
    t0 = float(mission[0])
    return Timeline(t - t0, report.in_mission, "mission time [s]", (0.0, float(mission[-1]) - t0), False)


def shade_phases(ax: Axes, report: FlightReport, tl: Timeline) -> None:
    """Whole flight: shade and name each phase other than the mission (climb, hold, landing)."""
    if not tl.whole_flight:
        return
    phases = [str(tick.get("phase", "mission")) for tick in report.log.ticks]
    start = 0
    for k in range(1, len(phases) + 1):
        if k == len(phases) or phases[k] != phases[start]:
            if phases[start] != "mission":
                a, b = float(tl.x_s[start]), float(tl.x_s[k - 1])
                ax.axvspan(a, b, color="0.9", zorder=0, lw=0)
                # clipped: a name outside a zoomed panel's x range (pair_errors' steady window)
                # would otherwise count in the constrained layout and collapse the axes
                ax.text((a + b) / 2, 0.97, _PHASE_NAMES.get(phases[start], phases[start]), ha="center", va="top",
                        fontsize="x-small", color="0.35", transform=ax.get_xaxis_transform(), clip_on=True)
            start = k


def save_figure(fig: Figure, path: Path, title: str, description: str, dpi: int) -> Path:
    """Write ``fig`` to ``path`` (its suffix is the format), with the run's details in the metadata."""
    fmt = path.suffix.lstrip(".")
    creator = f"fleetctl {__version__}"
    metadata: dict[str, Any] = {
        "png": {"Title": title, "Description": description, "Software": creator},
        "pdf": {"Title": title, "Subject": description, "Creator": creator},
        "svg": {"Title": title, "Description": description, "Creator": creator},
    }[fmt]
    fig.savefig(path, format=fmt, dpi=dpi, metadata=metadata)
    return path
