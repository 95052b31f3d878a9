"""``fleetctl report``: the table's numbers against the raw log, the figures, the CSV, bad files."""

import csv
import json
import math
import re
import struct

import numpy as np
import pytest

from fleetctl.analysis.flightcsv import CSV_COLUMNS
from fleetctl.analysis.report import run_report
from fleetctl.estimation.localization import LocalizerParams, LocalizerState, estimate_target
from fleetctl.flightlog import FlightLogError, read_flight_log
from fleetctl.geo import LocalFrame

CIRCLE = ("track", "--scenario", "circle", "--duration", "60")  # as in test_flights.py: flown once
HOVER = ("hover", "--start", "far", "--duration", "60")
FIGURES = ("trajectories", "pair_distances", "tracking_error", "heading_error", "localization")
NUMBER = re.compile(r"-?\d+(?:\.\d+)?")


def value_cell(output: str, name: str) -> str:
    """The value cell of the metrics-table row whose name cell is ``name``."""
    for line in output.splitlines():
        cells = [c.strip() for c in line.split("│")]
        if len(cells) >= 3 and cells[1] == name:
            return cells[2]
    raise AssertionError(f"no row {name!r} in:\n{output}")


def numbers(text: str) -> list[float]:
    return [float(x) for x in NUMBER.findall(text)]


def png_size(path):
    data = path.read_bytes()
    assert data[:8] == b"\x89PNG\r\n\x1a\n"
    return struct.unpack(">II", data[16:24])


@pytest.fixture(scope="module")
def circle_report(fly, tmp_path_factory):
    log = fly(*CIRCLE)
    out = tmp_path_factory.mktemp("report")
    import io
    from contextlib import redirect_stdout

    buffer = io.StringIO()
    with redirect_stdout(buffer):
        code = run_report(log.path, out, csv=True)
    return log, out, buffer.getvalue(), code


def raw(log):
    """The log's ticks as plain arrays, straight from the JSON (not through fleetctl.analysis.arrays)."""
    ticks = log.ticks
    mission = np.array([t["phase"] == "mission" for t in ticks])
    t = np.array([x["t"] for x in ticks])
    truth = np.array([[[v["n"], v["e"], v["d"]] for v in x["truth"]["vehicles"]] for x in ticks])
    body = np.array([[x["truth"]["target"][k] for k in "ned"] for x in ticks])
    return ticks, mission, t, truth, body


def test_the_report_writes_every_figure_kind(circle_report):
    _, out, output, code = circle_report
    assert code == 0
    for name in FIGURES:
        path = out / f"{name}.png"
        assert path.stat().st_size > 20_000, name  # a drawn figure, not an empty canvas
        width, height = png_size(path)
        assert width == 880 and height >= 495  # 8 in at 110 dpi
        assert f"figure: {path}" in output


def test_the_printed_numbers_are_those_of_the_log(circle_report):
    log, _, output, _ = circle_report
    ticks, mission, t, truth, body = raw(log)
    tm = t[mission]
    steady = mission & (t >= tm[-1] - 10.0)

    assert value_cell(output, "mission time").startswith(f"{tm[-1] - tm[0]:.1f} s")
    assert numbers(value_cell(output, "equilibrium side / diagonal (eq. 4.10)")) == [10.314, 14.586]

    # tracking error: swarm centre (truth) to the body (truth)
    err = np.linalg.norm(truth[:, :, :2].mean(axis=1) - body[:, :2], axis=1)
    mean, rms = numbers(value_cell(output, "tracking error, last 10 s"))
    assert mean == pytest.approx(err[steady].mean(), abs=6e-4)
    assert rms == pytest.approx(np.sqrt(np.mean(err[steady] ** 2)), abs=6e-4)
    after = mission & (t - tm[0] >= 15.0)
    max_after = numbers(value_cell(output, "tracking error, max after 15 s"))[-1]
    assert max_after == pytest.approx(err[after].max(), abs=6e-4)
    assert numbers(value_cell(output, "tracking error, final"))[0] == pytest.approx(err[mission][-1], abs=6e-4)

    # min separation over the whole flight, and when
    i, j = np.triu_indices(4, 1)
    pair = np.linalg.norm(truth[:, i, :2] - truth[:, j, :2], axis=-1)
    k = int(np.argmin(pair.min(axis=1)))
    sep = value_cell(output, "min separation, whole flight")
    assert numbers(sep)[:2] == pytest.approx([pair[k].min(), t[k]], abs=6e-3)
    p = int(np.argmin(pair[k]))
    assert sep.endswith(f"(v{i[p]}-v{j[p]})")

    # altitude against h_des = 5 m
    alt = np.abs(-truth[steady, :, 2] - 5.0)
    assert numbers(value_cell(output, "altitude error vs 5 m, last 10 s")) == pytest.approx(
        [alt.mean(), alt.max()], abs=6e-4)

    # heading against the direction of the tracking velocity, when it is at least v_th = 0.5 m/s
    track = np.array([[x["track"]["vn"], x["track"]["ve"]] if x["track"] else [0.0, 0.0] for x in ticks])
    use = steady & (np.hypot(track[:, 0], track[:, 1]) >= 0.5)
    desired = np.degrees(np.arctan2(track[use, 1], track[use, 0]))
    heading = np.array([[v["heading"] for v in x["vehicles"]] for x in ticks])[use]
    h_err = np.abs((heading - desired[:, None] + 180.0) % 360.0 - 180.0)
    assert numbers(value_cell(output, "heading error, last 10 s")) == pytest.approx(
        [h_err.mean(), h_err.max()], abs=6e-3)

    # loop timing: every tick
    late = np.array([x["loop"]["late_ms"] for x in ticks])
    assert numbers(value_cell(output, "loop late p50 / p99 / max")) == pytest.approx(
        [np.percentile(late, 50), np.percentile(late, 99), late.max()], abs=6e-4)
    assert value_cell(output, "missed ticks") == f"0 of {len(ticks)}"

    # the formation table: each pair's mean over the last 10 s against its equilibrium value
    for a, b in zip(i, j, strict=True):
        d = pair[steady][:, list(zip(i, j, strict=True)).index((a, b))]
        line = next(x for x in output.splitlines() if f"│ v{a}-v{b} " in x)
        role, expected, pair_mean, worst = [c.strip() for c in line.split("│")[2:6]]
        assert role in ("side", "diagonal")
        assert float(expected) == (10.314 if role == "side" else 14.586)
        assert float(pair_mean) == pytest.approx(d.mean(), abs=6e-4)
        assert float(worst) == pytest.approx(np.abs(d - float(expected)).max(), abs=2e-3)

    # every event, in full
    for e in log.events:
        assert e["text"] in output


def test_the_localization_error_is_the_estimators_against_the_truth(circle_report, tmp_path):
    """A log without target_estimate (an older fleetctl's): the report runs the estimator over the
    log's ranges. Here the same estimator, driven directly from the raw ticks, must give the printed
    numbers."""
    logged, _, _, _ = circle_report
    assert all(x["target_estimate"] is not None for x in logged.ticks if x["phase"] == "mission")
    stripped = tmp_path / "no-estimate.jsonl"
    with stripped.open("w") as f:
        for line in logged.path.read_text().splitlines():
            rec = json.loads(line)
            if rec["type"] == "tick":
                rec["target_estimate"] = None
            f.write(json.dumps(rec) + "\n")
    import io
    from contextlib import redirect_stdout

    buffer = io.StringIO()
    with redirect_stdout(buffer):
        assert run_report(stripped, tmp_path / "out", csv=False) == 0
    output = buffer.getvalue()
    log = read_flight_log(stripped)
    ticks, mission, t, _, body = raw(log)
    frame = LocalFrame(log.header["origin"]["lat"], log.header["origin"]["lon"])
    state, err = LocalizerState(), []
    for x in ticks:
        ne = frame.to_ned([v["lat"] for v in x["vehicles"]], [v["lon"] for v in x["vehicles"]])[:, :2]
        heights = [v["laser"] for v in x["vehicles"]]
        ranges = [math.nan if r is None else r for r in x["uwb"]["target"]]
        est, state = estimate_target(state, ne, heights, ranges, x["t"], LocalizerParams())
        k = len(err)
        err.append(math.nan if est is None else math.hypot(est.north_m - body[k, 0], est.east_m - body[k, 1]))
    err = np.array(err)[mission & (t - t[mission][0] >= 20.0)]
    assert value_cell(output, "target estimate") == "computed from the log's ranges (none logged)"
    assert numbers(value_cell(output, "localization error, after 20 s")) == pytest.approx(
        [np.mean(err), 95, np.percentile(err, 95), np.max(err)], abs=6e-4)
    assert numbers(value_cell(output, "localization within 0.5 m"))[0] == pytest.approx(
        100 * np.mean(err <= 0.5), abs=0.06)
    assert np.max(err) < 0.5


def test_a_logged_target_estimate_is_reported_as_logged(fly, tmp_path, capsys):
    log = fly(*CIRCLE)
    frame = LocalFrame(log.header["origin"]["lat"], log.header["origin"]["lon"])
    lines = log.path.read_text().splitlines()
    out_lines = []
    for line in lines:
        rec = json.loads(line)
        if rec["type"] == "tick":  # an estimate 0.2 m north of the truth, every tick
            b = rec["truth"]["target"]
            lat, lon, _ = frame.to_geodetic(b["n"] + 0.2, b["e"], 0.0)
            rec["target_estimate"] = {"lat": float(lat), "lon": float(lon), "sigma_m": 0.1, "vn": 0.0, "ve": 0.0}
        out_lines.append(json.dumps(rec))
    path = tmp_path / "estimated.jsonl"
    path.write_text("\n".join(out_lines) + "\n")
    assert run_report(path, tmp_path / "out", csv=False) == 0
    output = capsys.readouterr().out
    assert value_cell(output, "target estimate") == "logged"
    assert numbers(value_cell(output, "localization error, after 20 s")) == pytest.approx([0.2, 95, 0.2, 0.2], abs=1e-3)


def test_the_csv_has_one_row_per_tick_and_vehicle(circle_report):
    log, out, output, _ = circle_report
    path = out / f"{log.path.stem}.csv"
    with path.open(newline="") as f:
        rows = list(csv.DictReader(f))
    assert len(rows) == len(log.ticks) * 4
    assert tuple(rows[0]) == CSV_COLUMNS
    assert f"({len(rows)} rows" in output
    k = 700  # tick 700, vehicle v2
    row, tick = rows[4 * k + 2], log.ticks[700]
    assert row["vehicle"] == "v2" and float(row["t"]) == tick["t"] and row["phase"] == tick["phase"]
    assert float(row["laser"]) == tick["vehicles"][2]["laser"]
    assert float(row["truth_n"]) == tick["truth"]["vehicles"][2]["n"]
    assert float(row["uwb_target_m"]) == tick["uwb"]["target"][2]
    assert float(row["body_e"]) == tick["truth"]["target"]["e"]
    # the GNSS fix in the local frame lies within a few RTK sigmas of the truth
    assert math.hypot(float(row["north_m"]) - float(row["truth_n"]), float(row["east_m"]) - float(row["truth_e"])) < 0.3
    assert float(row["estimate_lat"]) == tick["target_estimate"]["lat"]


def test_a_truncated_log_is_read_to_its_last_complete_line(fly, tmp_path, capsys):
    log = fly(*CIRCLE)
    text = log.path.read_text()
    cut = text[: len(text) * 2 // 3]
    cut = cut[: cut.rindex("\n") + 40]  # 40 characters into a line: a crash mid-write
    path = tmp_path / "crashed.jsonl"
    path.write_text(cut)
    complete = cut.count("\n") - 1  # lines after the header
    assert run_report(path, tmp_path / "out", csv=True) == 0
    output = capsys.readouterr().out
    assert "log truncated: its last line is incomplete" in output
    ticks = sum(1 for line in cut.splitlines()[1:complete + 1] if '"type":"tick"' in line)
    assert f"; {ticks} ticks" in output
    assert (tmp_path / "out" / "trajectories.png").exists()
    with (tmp_path / "out" / "crashed.csv").open() as f:
        assert sum(1 for _ in f) == ticks * 4 + 1


def test_a_log_cut_before_the_mission_reports_its_events(fly, tmp_path, capsys):
    log = fly(*CIRCLE)
    path = tmp_path / "early.jsonl"
    path.write_text("\n".join(log.path.read_text().splitlines()[:30]) + "\n{\"type\": \"ti")
    assert run_report(path, tmp_path / "out", csv=False) == 0
    output = capsys.readouterr().out
    assert "no mission phase in this log" in output and "log truncated" in output
    assert "armed and in offboard; climbing" in output


@pytest.mark.parametrize(
    ("content", "message"),
    [
        ("t,lat,lon\n0,45,7\n", "line 1 is not JSON; not a fleetctl flight log"),
        ('{"type": "tick", "t": 0}\n', "line 1 is not a flight log header"),
        ("", "empty file, not a flight log"),
        (b"\x89PNG\r\n\x1a\n\x00\xff", "cannot read"),
    ],
)
def test_a_file_that_is_not_a_flight_log_is_one_clear_error(tmp_path, content, message):
    path = tmp_path / "not-a-log.jsonl"
    if isinstance(content, bytes):
        path.write_bytes(content)
    else:
        path.write_text(content)
    with pytest.raises(FlightLogError) as info:
        run_report(path, tmp_path / "out", csv=False)
    text = str(info.value)
    assert text.startswith(str(path)) and message in text and "\n" not in text
    assert not (tmp_path / "out").exists()  # nothing written for a file that is not a log


def test_a_missing_file_is_one_clear_error(tmp_path):
    with pytest.raises(FlightLogError, match="no such file"):
        run_report(tmp_path / "nope.jsonl", None, csv=False)


def test_a_hover_flight_has_no_tracking_rows_and_no_body_figures(fly, tmp_path, capsys):
    log = fly(*HOVER)
    assert run_report(log.path, tmp_path, csv=False) == 0
    output = capsys.readouterr().out
    assert "tracking error" not in output and "localization" not in output
    assert sorted(p.name for p in tmp_path.glob("*.png")) == ["pair_distances.png", "trajectories.png"]
    exp = numbers(value_cell(output, "equilibrium side / diagonal (eq. 4.10)"))
    assert exp == [10.314, 14.586]
