"""The report's figures as a new user reads them: no warning on the terminal, any vehicle id
drawable, colours apart, a vehicle that left marked, the body beneath the vehicles, the estimate's
error visible."""

import itertools
import json
import warnings
from dataclasses import replace

import numpy as np
import pytest
from matplotlib.colors import to_rgb

from fleetctl.analysis.drawable_text import drawable_text
from fleetctl.analysis.figure_style import ESTIMATE, SERIES_COLOURS, TRUTH
from fleetctl.analysis.figures import build_figures
from fleetctl.analysis.flight_report import analyze
from fleetctl.commands.report import FigureFormat, ReportRequest, run_report
from fleetctl.flightlog import read_flight_log

TRACK_30 = ("track", "--duration", "30")
IDS = ["🚁 alpha", "b$2", "v2", "drone-é"]


def legend_labels(ax):
    legend = ax.get_legend()
    return [t.get_text() for t in legend.get_texts()] if legend else []


def with_ids(log, path, ids):
    """The log written again with the vehicles renamed ``ids``."""
    lines = [{**log.header, "vehicles": ids}]
    for tick in log.ticks:
        lines.append({**tick, "vehicles": [{**v, "id": ids[k]} for k, v in enumerate(tick["vehicles"])]})
    lines += log.events
    path.write_text("".join(json.dumps(x, ensure_ascii=False) + "\n" for x in lines), encoding="utf-8")
    return read_flight_log(path)


def test_the_report_of_emoji_ids_over_the_whole_flight_warns_nothing(fly, tmp_path, capsys):
    log = with_ids(fly(*TRACK_30), tmp_path / "emoji.jsonl", IDS)
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # a matplotlib warning (a glyph, the layout) fails the test
        assert run_report(ReportRequest(log.path, tmp_path / "out", csv=True, whole_flight=True)) == 0
        assert run_report(ReportRequest(log.path, tmp_path / "svg", fmt=FigureFormat.svg)) == 0
    assert "Warning" not in capsys.readouterr().err
    ax = build_figures(analyze(log))["trajectories"].axes[0]
    assert legend_labels(ax)[:4] == ["<helicopter> alpha", r"b\$2", "v2", "drone-é"]


def test_an_id_is_drawn_as_is_when_the_font_has_it_and_by_name_when_not():
    assert drawable_text("v0") == "v0" and drawable_text("drone-é") == "drone-é"
    assert drawable_text("v🚁1") == "v<helicopter>1"
    assert drawable_text("cost $5") == r"cost \$5"  # not mathtext


def lab(colour):
    """CIELAB (D65) of a matplotlib colour."""
    rgb = np.array(to_rgb(colour))
    rgb = np.where(rgb > 0.04045, ((rgb + 0.055) / 1.055) ** 2.4, rgb / 12.92)
    xyz = np.array([[0.4124, 0.3576, 0.1805], [0.2126, 0.7152, 0.0722], [0.0193, 0.1192, 0.9505]]) @ rgb
    f = np.cbrt(xyz / [0.95047, 1.0, 1.08883])
    f = np.where(xyz / [0.95047, 1.0, 1.08883] > 0.008856, f, 7.787 * xyz / [0.95047, 1.0, 1.08883] + 16 / 116)
    return np.array([116 * f[1] - 16, 500 * (f[0] - f[1]), 200 * (f[1] - f[2])])


def test_the_series_colours_are_apart_from_each_other_and_from_truth_and_estimate():
    apart = [np.linalg.norm(lab(a) - lab(b)) for a, b in itertools.combinations(SERIES_COLOURS, 2)]
    assert len(SERIES_COLOURS) == 6 and min(apart) > 40.0
    for colour in SERIES_COLOURS:
        assert np.linalg.norm(lab(colour) - lab(ESTIMATE["color"])) > 40.0
        assert np.linalg.norm(lab(colour) - lab(TRUTH["color"])) > 40.0


def leaving_at(log, vehicle, mission_s):
    """The log with ``vehicle`` out of the formation from ``mission_s`` of the mission on."""
    t0 = next(t["t"] for t in log.ticks if t["phase"] == "mission")
    ticks = []
    for tick in log.ticks:
        active = list(tick.get("active") or [True] * len(tick["vehicles"]))
        if tick["t"] >= t0 + mission_s:
            active[vehicle] = False
        ticks.append({**tick, "active": active})
    return replace(log, ticks=ticks)


def test_a_heading_curve_that_ends_because_its_vehicle_left_is_marked_and_named(fly):
    log = leaving_at(fly(*TRACK_30), 2, 20.0)
    report = analyze(log)
    fig = build_figures(report)["heading_error"]
    ax = fig.axes[0]
    v2 = next(line for line in ax.get_lines() if line.get_label() == "v2")
    x, y = np.asarray(v2.get_xdata(), float), np.asarray(v2.get_ydata(), float)
    assert np.isnan(y[x >= 20.0 - 1e-6]).all() and np.isfinite(y[(x > 19.0) & (x < 19.9)]).any()
    cross = next(line for line in ax.get_lines() if line.get_label() == "left the formation")
    last = np.flatnonzero(np.isfinite(y))[-1]
    assert cross.get_marker() == "x" and (cross.get_xdata()[0], cross.get_ydata()[0]) == (x[last], y[last])
    assert [t.get_text() for t in ax.texts if "left" in t.get_text()] == ["v2 left: no event says why"]
    assert "left the formation" in legend_labels(ax)


def test_vehicles_are_drawn_over_the_bodys_band_which_has_its_start_and_end(fly):
    log = fly(*TRACK_30)
    report = analyze(log)
    ax = build_figures(report)["trajectories"].axes[0]
    lines = ax.get_lines()
    body = next(line for line in lines if line.get_label() == "body (truth)")
    ends = [line for line in lines if line.get_markerfacecolor() == "white" and line.get_color() == "black"]
    assert [line.get_marker() for line in ends] == ["o", "s"]
    body_ned = report.whole.target_ned_m[report.in_mission]  # the mission's, as the figure's time axes
    north, east = body_ned[:, 0], body_ned[:, 1]
    assert (ends[0].get_xdata()[0], ends[0].get_ydata()[0]) == (east[0], north[0])
    assert (ends[1].get_xdata()[0], ends[1].get_ydata()[0]) == (east[-1], north[-1])
    vehicles = [line for line in lines if line.get_label() in ("v0", "v1", "v2", "v3")]
    assert len(vehicles) == 4 and min(v.get_zorder() for v in vehicles) > body.get_zorder()


def test_the_localization_figure_shows_the_estimates_error_on_its_own_scale(fly):
    log = fly(*TRACK_30)
    report = analyze(log)
    fig = build_figures(report)["localization"]
    cloud = next(ax for ax in fig.axes if ax.get_xlabel() == "east error [m]")
    dots = next(line for line in cloud.get_lines() if line.get_label() == "estimate - truth")
    keep = report.in_mission
    diff = report.target.ne_m[keep] - report.whole.target_ned_m[keep, :2]
    diff = diff[np.isfinite(diff).all(axis=1)]
    np.testing.assert_allclose(dots.get_xdata(), diff[:, 1])
    np.testing.assert_allclose(dots.get_ydata(), diff[:, 0])
    low, high = cloud.get_xlim()
    track = fig.axes[0]
    assert high - low < 1.0 < np.ptp(track.get_xlim())  # centimetres beside the track's metres
    assert high == pytest.approx(np.percentile(np.hypot(diff[:, 0], diff[:, 1]), 99) * 1.15)
