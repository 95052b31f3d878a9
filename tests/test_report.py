"""``fleetctl report``: the table's numbers against the raw log, the figures, the CSV, bad files.

Over 300 lines: the report's table, figures and CSV judged on module-scoped flights (circle_report and the rest).
"""

import csv
import json
import math
import re
import struct
from dataclasses import replace

import numpy as np
import pytest

from fleetctl.analysis.arrays import FlightArrays, formation_centre_ne_m, tracking_error_m
from fleetctl.analysis.flight_report import analyze
from fleetctl.analysis.flightcsv import CSV_COLUMNS
from fleetctl.commands.report import FigureFormat, ReportRequest, run_report
from fleetctl.estimation.localization import LocalizerParams, LocalizerState, estimate_target
from fleetctl.flightlog import FlightLogError, read_flight_log
from fleetctl.geo import LocalFrame
from tests.shared_flights import HOVER_FAR, SHARED_FLIGHTS, TRACK

pytestmark = SHARED_FLIGHTS

CIRCLE, HOVER = TRACK["circle"], HOVER_FAR
FIGURES = ("trajectories", "pair_distances", "pair_errors", "tracking_error", "heading_error", "localization")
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
        code = run_report(ReportRequest(log.path, out, csv=True))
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
        assert width == 1400 and height >= 480  # 7 in at the default 200 dpi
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
        [h_err.mean(), h_err.max(), h_err.size], abs=6e-3)  # the last: its samples, vehicle ticks

    # loop timing: every tick
    late = np.array([x["loop"]["late_ms"] for x in ticks])
    assert late.max() == 0.0  # the lockstep simulator's ticks are never late, and the row says so
    assert value_cell(output, "loop late p50 / p99 / max") == "none late"
    assert value_cell(output, "missed ticks") == f"0 of {len(ticks)}"


def test_the_formation_table_and_the_events_are_those_of_the_log(circle_report):
    log, _, output, _ = circle_report
    _, mission, t, truth, _ = raw(log)
    steady = mission & (t >= t[mission][-1] - 10.0)
    i, j = np.triu_indices(4, 1)
    pair = np.linalg.norm(truth[:, i, :2] - truth[:, j, :2], axis=-1)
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
        assert run_report(ReportRequest(stripped, tmp_path / "out", csv=False)) == 0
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
    assert run_report(ReportRequest(path, tmp_path / "out", csv=False)) == 0
    output = capsys.readouterr().out
    assert value_cell(output, "target estimate") == "logged"
    assert numbers(value_cell(output, "localization error, after 20 s")) == pytest.approx([0.2, 95, 0.2, 0.2], abs=1e-3)


def test_the_csv_has_one_row_per_tick_and_vehicle_units_in_its_header_and_the_pair_distances(circle_report):
    log, out, output, _ = circle_report
    path = out / f"{log.path.stem}.csv"
    with path.open(newline="") as f:
        rows = list(csv.DictReader(f))
    assert len(rows) == len(log.ticks) * 4
    assert tuple(rows[0]) == (*CSV_COLUMNS, "distance_to_v0_m", "distance_to_v1_m", "distance_to_v2_m",
                              "distance_to_v3_m")
    unitless = {"phase", "vehicle", "mode", "armed", "active"}
    assert all(name in unitless or name.endswith(("_s", "_m", "_deg", "_m_s", "_ms")) for name in rows[0])
    assert f"({len(rows)} rows" in output
    k = 700  # tick 700, vehicle v2
    row, tick = rows[4 * k + 2], log.ticks[700]
    assert row["vehicle"] == "v2" and float(row["t_s"]) == tick["t"] and row["phase"] == tick["phase"]
    assert float(row["laser_m"]) == tick["vehicles"][2]["laser"]
    assert float(row["truth_n_m"]) == tick["truth"]["vehicles"][2]["n"]
    assert float(row["uwb_target_m"]) == tick["uwb"]["target"][2]
    assert float(row["body_e_m"]) == tick["truth"]["target"]["e"]
    # the GNSS fix in the local frame lies within a few RTK sigmas of the truth
    assert math.hypot(float(row["north_m"]) - float(row["truth_n_m"]),
                      float(row["east_m"]) - float(row["truth_e_m"])) < 0.3
    assert float(row["estimate_lat_deg"]) == tick["target_estimate"]["lat"]
    # the horizontal distance between the two vehicles' truths, empty to itself
    v2, v0 = tick["truth"]["vehicles"][2], tick["truth"]["vehicles"][0]
    assert float(row["distance_to_v0_m"]) == pytest.approx(math.hypot(v2["n"] - v0["n"], v2["e"] - v0["e"]), abs=1e-4)
    assert row["distance_to_v2_m"] == "" and rows[4 * k]["distance_to_v2_m"] == row["distance_to_v0_m"]


def test_a_truncated_log_is_read_to_its_last_complete_line(fly, tmp_path, capsys):
    log = fly(*CIRCLE)
    text = log.path.read_text()
    cut = text[: len(text) * 2 // 3]
    cut = cut[: cut.rindex("\n") + 40]  # 40 characters into a line: a crash mid-write
    path = tmp_path / "crashed.jsonl"
    path.write_text(cut)
    complete = cut.count("\n") - 1  # lines after the header
    assert run_report(ReportRequest(path, tmp_path / "out", csv=True)) == 0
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
    assert run_report(ReportRequest(path, tmp_path / "out", csv=False)) == 0
    output = capsys.readouterr().out
    assert "no mission phase in this log" in output and "log truncated" in output
    assert "armed and in offboard; climbing" in output


@pytest.mark.parametrize(
    ("content", "message"),
    [
        ("t,lat,lon\n0,45,7\n", "line 1 is not JSON; not a fleetctl flight log"),
        ('{"type": "tick", "t": 0}\n', "line 1 is not a flight log header"),
        ("", "empty file, not a flight log"),
        (b"\x89PNG\r\n\x1a\n\x00\xff", "byte 0x89 at offset 0 is not UTF-8 text"),
    ],
)
def test_a_file_that_is_not_a_flight_log_is_one_clear_error(tmp_path, content, message):
    path = tmp_path / "not-a-log.jsonl"
    if isinstance(content, bytes):
        path.write_bytes(content)
    else:
        path.write_text(content)
    with pytest.raises(FlightLogError) as info:
        run_report(ReportRequest(path, tmp_path / "out", csv=False))
    text = str(info.value)
    assert text.startswith(str(path)) and message in text and "\n" not in text
    assert not (tmp_path / "out").exists()  # nothing written for a file that is not a log


def test_a_missing_file_is_one_clear_error(tmp_path):
    with pytest.raises(FlightLogError, match="no such file"):
        run_report(ReportRequest(tmp_path / "nope.jsonl", None, csv=False))


def test_a_hover_flight_has_no_tracking_rows_and_no_body_figures(fly, tmp_path, capsys):
    log = fly(*HOVER)
    assert run_report(ReportRequest(log.path, tmp_path, csv=False)) == 0
    output = capsys.readouterr().out
    assert "tracking error" not in output and "localization" not in output
    assert sorted(p.name for p in tmp_path.glob("*.png")) == [
        "pair_distances.png", "pair_errors.png", "trajectories.png"]
    exp = numbers(value_cell(output, "equilibrium side / diagonal (eq. 4.10)"))
    assert exp == [10.314, 14.586]


# --- finding 5: report reads what it can ------------------------------------------------------


def interrupted_track_log(path, mission_s=5.8):
    """A track flight (simulator, lockstep) interrupted once ``mission_s`` into the mission, as one
    Ctrl-C does: every vehicle held, until the fleet-wide hold's timeout (10 s here) lands them."""
    import asyncio
    from dataclasses import replace

    from fleetctl.config import default_config
    from fleetctl.control.step import Goal
    from fleetctl.drivers.sim import build_sim_fleet
    from fleetctl.flight.mission import FleetHandle, FlightPlan, Mission
    from fleetctl.flightlog import FlightLogWriter

    config = default_config()
    config = replace(config, safety=replace(config.safety, held_timeout_s=10.0))
    fleet = build_sim_fleet(config, "line", "square", seed=1)
    origin = {"lat": config.sim.origin_lat, "lon": config.sim.origin_lon}
    handle = FleetHandle(fleet.vehicles, fleet.sensors, fleet.clock, "sim", origin=origin, truth=fleet.truth)
    box = {}

    def on_tick(record):
        if record["phase"] == "mission":
            box.setdefault("t0", record["t"])
            if record["t"] - box["t0"] >= mission_s and box["m"].interrupts == 0:
                box["m"].interrupt()

    with FlightLogWriter(path) as log:
        header = {"sim": {"scenario": "line", "start": "square", "seed": 1, "realtime": False}}
        box["m"] = Mission(handle, config, FlightPlan(Goal("track"), 60.0, header=header), log, on_tick=on_tick)
        asyncio.run(box["m"].run())
    return read_flight_log(path)


def test_an_interrupted_flight_has_its_localization_error_and_says_its_windows_are_short(tmp_path, capsys):
    """Finding 5: "no truth in the log: error unknown" after an interrupted flight, although every tick
    carries truth and an estimate: the 20 s settling window was longer than the 5.8 s mission. And
    "last 10 s" metrics for a 5.8 s mission, without a caveat."""
    log = interrupted_track_log(tmp_path / "interrupted.jsonl")
    assert any(t["phase"] == "held" for t in log.ticks)
    assert all(t["truth"]["target"] and t["target_estimate"] for t in log.ticks if t["phase"] == "mission")
    assert run_report(ReportRequest(log.path, tmp_path / "out", csv=False)) == 0
    output = capsys.readouterr().out
    assert "no truth" not in output and "error unknown" not in output
    assert value_cell(output, "target estimate") == "logged"
    ticks, mission, t, truth, body = raw(log)
    frame = LocalFrame(log.header["origin"]["lat"], log.header["origin"]["lon"])
    est = np.array([frame.to_ned(x["target_estimate"]["lat"], x["target_estimate"]["lon"])[:2] for x in ticks])
    err = np.hypot(*(est[mission] - body[mission, :2]).T)
    mission_s = t[mission][-1] - t[mission][0]
    assert mission_s == pytest.approx(5.8, abs=0.06)
    name = f"localization error, whole mission ({mission_s:.1f} s < 21 s)"
    assert numbers(value_cell(output, name)) == pytest.approx([err.mean(), 95, np.percentile(err, 95), err.max()],
                                                             abs=6e-4)
    # a mission under 10 s has no steady state (analysis/metrics.py): no steady number is printed
    assert analyze(log).summary.steady_label() == f"no steady state: the mission lasted {mission_s:.1f} s < 10 s"
    rows = [line for line in output.splitlines() if "pair distance error" in line or "altitude error vs" in line]
    assert len(rows) == 2 and all(not numbers(row.split("│")[2]) for row in rows), rows
    assert "tracking error, last" not in output and "heading error" not in output
    assert "last 10 s" not in output
    summary = analyze(log).summary
    assert not summary.settled and math.isnan(summary.tracking_error_max_after_m)
    assert summary.tracking_error_final_m == pytest.approx(float(np.hypot(*(truth[mission][-1, :, :2].mean(axis=0)
                                                                            - body[mission][-1, :2]))), abs=1e-9)
    assert f"phases: climb 3.5 s, mission {mission_s:.1f} s, held 10.0 s" in output  # then it lands


def test_a_mission_as_long_as_the_settling_time_measures_the_whole_mission_not_its_last_tick(fly):
    """``track --duration 20`` printed "localization error mean 0.044 m, p95 0.044 m, max 0.044 m": the
    one tick at 20 s, the only one "after 20 s" of a 20.0 s mission."""
    from fleetctl.analysis.metrics import SummaryWindows, summarize

    log = fly("track", "--duration", "20")
    s = summarize(log, SummaryWindows(settle_s=15.0, localization_settle_s=20.0))
    ticks, mission, t, truth, body = raw(log)
    assert s.mission_s == pytest.approx(20.0, abs=0.06)
    frame = LocalFrame(log.header["origin"]["lat"], log.header["origin"]["lon"])
    est = np.array([frame.to_ned(x["target_estimate"]["lat"], x["target_estimate"]["lon"])[:2]
                    if x["target_estimate"] else [np.nan, np.nan] for x in ticks])
    err = np.hypot(*(est[mission] - body[mission, :2]).T)
    err = err[np.isfinite(err)]
    assert not s.localization_settled
    assert [s.localization_error_mean_m, s.localization_error_max_m] == pytest.approx([err.mean(), err.max()])
    assert s.localization_error_max_m > s.localization_error_mean_m  # many ticks, not one
    assert s.settled  # 5 s after the tracking error's 15 s
    longer = summarize(fly("track", "--duration", "22"), SummaryWindows(localization_settle_s=20.0))
    assert longer.localization_settled


def test_a_corrupt_line_in_the_middle_is_skipped_and_counted(fly, tmp_path, capsys):
    """Finding 5: one corrupt line made the whole log unreadable (exit 2)."""
    log = fly(*CIRCLE)
    lines = log.path.read_text().splitlines()
    lines[400] = lines[400][:37] + "\x00\x00" + lines[400][60:]  # a torn write
    lines[700] = '{"type": "tick", "t": 17.3, "vehicles": "garbled", "loop": {}}'
    lines[900] = "[1, 2, 3]"
    path = tmp_path / "corrupt.jsonl"
    path.write_text("\n".join(lines) + "\n")
    back = read_flight_log(path)
    assert [n for n, _ in back.skipped] == [401, 701, 901]
    assert len(back.ticks) + len(back.events) == len(log.ticks) + len(log.events) - 3
    assert run_report(ReportRequest(path, tmp_path / "out", csv=False)) == 0
    output = capsys.readouterr().out
    assert "3 corrupt lines skipped: 401 (not JSON), 701 (a tick whose vehicles are not a list of objects), " \
           "901 (not a tick or an event: type None)" in output
    assert value_cell(output, "mission time").startswith("60.0 s")


def test_a_log_cut_during_the_climb_is_reported_as_cut_not_as_a_climb_that_failed(fly, tmp_path, capsys):
    """Finding 5: a log cut during the climb said the flight "never reached h_des"."""
    log = fly(*CIRCLE)
    lines = log.path.read_text().splitlines()
    path = tmp_path / "climb.jsonl"
    path.write_text("\n".join(lines[:41]) + "\n" + lines[41][:30])
    assert run_report(ReportRequest(path, tmp_path / "out", csv=False)) == 0
    output = " ".join(capsys.readouterr().out.split())
    assert "never reached" not in output
    last = read_flight_log(path).ticks[-1]
    assert last["phase"] == "climb"
    assert (f"log truncated: its last line is incomplete (the flight was cut short, or is still being written); "
            f"read up to its last complete line, t = {last['t']:.2f} s, in the climb phase") in output
    assert f"the log ends at t = {last['t']:.2f} s, in the climb phase" in output


@pytest.mark.parametrize("partial", [0, 25])
def test_a_log_cut_in_the_mission_is_reported_with_exit_code_0(fly, tmp_path, capsys, partial):
    log = fly(*CIRCLE)
    lines = log.path.read_text().splitlines()
    path = tmp_path / "cut.jsonl"
    path.write_text("\n".join(lines[:500]) + "\n" + lines[500][:partial])
    assert run_report(ReportRequest(path, tmp_path / "out", csv=False)) == 0
    output = capsys.readouterr().out
    assert ("log truncated" in output) == bool(partial)
    assert "in the mission phase" in output and value_cell(output, "mission time")


# --- finding 6: goto results ----------------------------------------------------------------

GOTO = ("goto", "45.0632", "7.6625")


def goto_truth(log):
    """Time to arrive, final distance and path length of the centre, from the raw log (truth)."""
    ticks, mission, t, truth, _ = raw_vehicles(log)
    frame = LocalFrame(log.header["origin"]["lat"], log.header["origin"]["lon"])
    goal = frame.to_ned(log.header["goal"]["lat"], log.header["goal"]["lon"])[:2]
    centre = truth[mission, :, :2].mean(axis=1)
    dist = np.hypot(*(centre - goal).T)
    tm = t[mission] - t[mission][0]
    return first_arrival(tm, dist <= 1.0), dist[-1], np.hypot(*np.diff(centre, axis=0).T).sum(), dist[0]


def first_arrival(tm, inside, hold_s=3.0):
    """The start of the first run of ticks inside the arrival radius that lasts ``hold_s``."""
    for k in np.flatnonzero(inside):
        outside = np.flatnonzero(~inside[k:])
        last = k + (outside[0] - 1 if len(outside) else len(inside) - k - 1)
        if tm[last] - tm[k] >= hold_s - 1e-3:
            return tm[k]
    return math.nan


def raw_vehicles(log):
    ticks = log.ticks
    mission = np.array([x["phase"] == "mission" for x in ticks])
    t = np.array([x["t"] for x in ticks])
    truth = np.array([[[v["n"], v["e"], v["d"]] for v in x["truth"]["vehicles"]] for x in ticks])
    return ticks, mission, t, truth, None


def test_goto_reports_its_arrival_final_distance_and_path(fly, tmp_path, capsys):
    """Finding 6: no time to arrive, no final distance, and "goto on sim, scenario hover"."""
    log = fly(*GOTO)
    arrive, final, path_m, straight = goto_truth(log)
    assert run_report(ReportRequest(log.path, tmp_path, csv=False)) == 0
    output = capsys.readouterr().out
    assert output.splitlines()[0].startswith(f"{log.path}: goto to 45.0632000, 7.6625000 on sim, start square, seed 1;")
    assert "scenario" not in output.splitlines()[0]
    assert numbers(value_cell(output, "time to arrive"))[0] == pytest.approx(arrive, abs=0.06)
    assert numbers(value_cell(output, "final distance to the goal"))[0] == pytest.approx(final, abs=6e-4)
    assert numbers(value_cell(output, "path length of the centre")) == pytest.approx([path_m, straight], abs=0.06)
    assert final <= 1.0 and path_m >= straight - 1.0


def test_the_goto_summary_after_the_flight_has_its_result(fly):
    output = fly.output(*GOTO)  # what the flight printed at its end
    arrive, final, path_m, _ = goto_truth(fly(*GOTO))
    assert numbers(value_cell(output, "time to arrive"))[0] == pytest.approx(arrive, abs=0.06)
    assert numbers(value_cell(output, "final distance to the goal"))[0] == pytest.approx(final, abs=6e-4)
    assert numbers(value_cell(output, "path length of the centre"))[0] == pytest.approx(path_m, abs=0.06)


def test_the_tracking_error_is_measured_from_the_centre_of_the_vehicles_still_in_the_formation():
    # three ticks of three vehicles about a body at the origin; v2 left the formation in the second,
    # landed 30 m away (low battery, tests/test_failsafes.py): the laws steer the centre of v0 and v1 alone; in
    # the third v1 has no position (no fix): the centre is v0's
    pos = np.array([[[1.0, 0.0, -5.0], [-1.0, 0.0, -5.0], [0.0, 0.3, -5.0]],
                    [[1.0, 0.2, -5.0], [-1.0, 0.2, -5.0], [30.0, 0.0, 0.0]],
                    [[0.4, 0.0, -5.0], [np.nan, np.nan, np.nan], [30.0, 0.0, 0.0]]])
    active = np.array([[True, True, True], [True, True, False], [True, True, False]])
    arr = FlightArrays(t_s=np.array([0.0, 0.05, 0.1]), pos_ned_m=pos, target_ned_m=np.zeros((3, 3)),
                       heading_deg=np.zeros((3, 3)), track_ne_m_s=np.zeros((3, 2)), late_ms=np.zeros(3),
                       compute_ms=np.zeros(3), from_truth=True, active=active)
    np.testing.assert_allclose(formation_centre_ne_m(arr), [[0.0, 0.1], [0.0, 0.2], [0.4, 0.0]])
    np.testing.assert_allclose(tracking_error_m(arr), [0.1, 0.2, 0.4])  # not 10.0 m in the second tick
    nobody = replace(arr, active=np.zeros((3, 3), bool))
    assert np.isnan(tracking_error_m(nobody)).all()


def test_the_goto_trajectory_figure_marks_the_goal(fly):
    from fleetctl.analysis.figures import build_figures

    log = fly(*GOTO)
    report = analyze(log)
    ax = build_figures(report)["trajectories"].axes[0]
    goal = next(line for line in ax.get_lines() if line.get_label() == "goal")
    frame = LocalFrame(log.header["origin"]["lat"], log.header["origin"]["lon"])
    north, east, _ = frame.to_ned(log.header["goal"]["lat"], log.header["goal"]["lon"])
    assert goal.get_marker() == "*"
    assert (goal.get_xdata()[0], goal.get_ydata()[0]) == pytest.approx((east, north), abs=1e-6)
    assert "centre" in legend_labels(ax)


def legend_labels(ax):
    legend = ax.get_legend()
    return [t.get_text() for t in legend.get_texts()] if legend else []


# --- finding 8: figures a researcher can put in a paper ---------------------------------------

UNITS = {  # figure: (x label, y labels, panel by panel)
    "trajectories": ("east [m]", ["north [m]"]),
    "pair_distances": ("mission time [s]", ["side [m]", "diagonal [m]"]),
    "pair_errors": ("mission time [s]", ["d - d_eq [m]", "d - d_eq [m]"]),
    "tracking_error": ("mission time [s]", ["tracking error [m]"]),
    "heading_error": ("mission time [s]", ["heading error [deg]", "minus fleet median [deg]"]),
    "localization": ("mission time [s]", ["north [m]", "north error [m]", "localization error [m]"]),
}
LEGENDS = {
    "trajectories": ["v0", "v1", "v2", "v3", "body (estimate)", "body (truth)", "start", "end"],
    "pair_distances": ["v0-v1", "v0-v3", "v1-v2", "v2-v3", "equilibrium 10.314 m"],
    "pair_errors": ["v0-v1", "v0-v2", "v0-v3", "v1-v2", "v1-v3", "v2-v3"],
    "tracking_error": ["|swarm centre - true body|"],
    "heading_error": ["v0", "v1", "v2", "v3", "below v_th: heading held"],
    "localization": ["estimate (logged)", "truth", "estimate - truth"],  # beside the error cloud
}


@pytest.fixture(scope="module")
def circle_figures(circle_report):
    from fleetctl.analysis.figures import build_figures

    log = circle_report[0]
    report = analyze(log)
    return log, report, build_figures(report), build_figures(report, whole_flight=True)


def test_each_figure_kind_shows_its_units_its_legend_and_the_mission(circle_figures):
    log, report, figures, _ = circle_figures
    assert list(figures) == list(FIGURES)
    mission_s = report.mission.t_s[-1] - report.mission.t_s[0]
    for name, fig in figures.items():
        xlabel, ylabels = UNITS[name]
        axes = fig.axes
        assert axes[-1].get_xlabel() == xlabel or axes[0].get_xlabel() == xlabel, name
        assert [ax.get_ylabel() for ax in axes] == ylabels, name
        assert legend_labels(next(ax for ax in axes if ax.get_legend())) == LEGENDS[name], name
        title = axes[0].get_title()
        assert title and len(title) <= 45 and "(" not in title and "circle" not in title, title  # short
        for ax in axes:
            legend = ax.get_legend()
            if legend is not None:  # outside the axes: it covers no curve
                box = legend.get_window_extent(fig.canvas.get_renderer())
                assert box.x0 >= ax.get_window_extent(fig.canvas.get_renderer()).x1, name
        if xlabel == "mission time [s]":  # climb and landing cut; pair_errors' second panel: the last 10 s
            timed = axes[2] if name == "localization" else axes[0]
            assert timed.get_xlim() == pytest.approx((0.0, mission_s)), name
    diagonals = figures["pair_distances"].axes[1]
    assert legend_labels(diagonals) == ["v0-v2", "v1-v3", "equilibrium 14.586 m"]


def test_whole_flight_figures_shade_and_name_the_other_phases(circle_figures):
    log, report, _, whole = circle_figures
    ax = whole["tracking_error"].axes[0]
    assert ax.get_xlabel() == "flight time [s]"
    assert ax.get_xlim() == pytest.approx((log.ticks[0]["t"], log.ticks[-1]["t"]))
    assert {t.get_text() for t in ax.texts} == {"climb", "landing"}
    mission = report.mission.t_s
    shaded = sorted((p.get_x(), p.get_x() + p.get_width()) for p in ax.patches)
    assert shaded[0][1] == pytest.approx(log.ticks[int(np.argmax(report.in_mission)) - 1]["t"])
    assert shaded[1][0] == pytest.approx(mission[-1] + 0.05, abs=1e-6)


def test_truth_estimate_and_each_vehicle_have_their_own_colour_and_line_style(circle_figures):
    _, _, figures, _ = circle_figures
    lines = {line.get_label(): line for line in figures["trajectories"].axes[0].get_lines()}
    truth, estimate = lines["body (truth)"], lines["body (estimate)"]
    assert truth.get_color() == "black" and truth.get_linestyle() == "-"
    vehicles = [lines[v] for v in ("v0", "v1", "v2", "v3")]
    # the body's truth a wide band beneath the vehicles: two of the square fly along its line
    assert estimate.get_linestyle() == "--" and truth.get_linewidth() > 3 * vehicles[0].get_linewidth()
    assert min(v.get_zorder() for v in vehicles) > max(truth.get_zorder(), estimate.get_zorder())
    styles = {(line.get_color(), line.get_linestyle()) for line in vehicles}
    assert len({c for c, _ in styles}) == 4 and len({s for _, s in styles}) == 4
    assert estimate.get_color() not in {c for c, _ in styles} | {truth.get_color()}


def test_the_pair_error_figure_is_distance_minus_equilibrium_on_a_centimetre_scale(circle_figures):
    log, report, figures, _ = circle_figures
    ticks, mission, t, truth, _ = raw(log)
    fig = figures["pair_errors"]
    line = next(x for x in fig.axes[0].get_lines() if x.get_label() == "v0-v2")  # a diagonal
    d = np.hypot(*(truth[mission, 0, :2] - truth[mission, 2, :2]).T)
    np.testing.assert_allclose(line.get_ydata(), d - 14.586, atol=5e-4)
    steady = fig.axes[1]
    low, high = steady.get_ylim()
    assert high - low < 0.1 and steady.get_xlim()[0] == pytest.approx(t[mission][-1] - t[mission][0] - 10.0,
                                                                       abs=0.06)


def test_headings_are_unwrapped():
    from fleetctl.analysis.figures_time import unwrap_deg

    err = np.array([[170.0], [179.0], [-179.0], [-170.0], [np.nan], [-175.0], [178.0]])
    out = unwrap_deg(err)[:, 0]
    np.testing.assert_allclose(out[:4], [170.0, 179.0, 181.0, 190.0])
    assert np.isnan(out[4]) and abs(out[6] - out[5]) == pytest.approx(7.0)


def test_no_plotted_heading_jumps_by_a_turn(circle_figures):
    _, _, figures, _ = circle_figures
    for line in figures["heading_error"].axes[0].get_lines()[:4]:
        y = np.asarray(line.get_ydata(), float)
        steps = np.abs(np.diff(y))
        assert np.nanmax(steps) < 90.0, line.get_label()


@pytest.mark.parametrize(("fmt", "magic"), [("pdf", b"%PDF"), ("svg", b"<?xml")])
def test_figures_as_pdf_and_svg_carry_the_runs_details_in_their_metadata(circle_report, tmp_path, fmt, magic):
    log = circle_report[0]
    assert run_report(ReportRequest(log.path, tmp_path, csv=False, fmt=FigureFormat(fmt))) == 0
    written = sorted(p.stem for p in tmp_path.glob(f"*.{fmt}"))
    assert written == sorted(FIGURES) and not list(tmp_path.glob("*.png"))
    data = (tmp_path / f"trajectories.{fmt}").read_bytes()
    assert data.startswith(magic)
    if fmt == "svg":
        text = data.decode()
        assert "<title>Trajectories</title>" in text
        assert f"fleetctl report of {log.path.name}: track on sim, body circle, start square, seed 1" in text


def test_png_resolution_follows_dpi_and_the_caption_is_in_the_metadata(circle_report, tmp_path):
    from PIL import Image

    log = circle_report[0]
    assert run_report(ReportRequest(log.path, tmp_path, csv=False, dpi=300)) == 0
    width, _ = png_size(tmp_path / "tracking_error.png")
    assert width == 2100  # 7 in at 300 dpi
    info = Image.open(tmp_path / "tracking_error.png").info
    assert info["Title"] == "Tracking error, horizontal"
    assert info["Description"].startswith(f"fleetctl report of {log.path.name}: track on sim, body circle")


def test_the_velocity_response_fit_finds_the_simulators_time_constant_and_the_report_prints_it(
    fly, tmp_path, capsys
):
    """The simulator's vehicles follow a first-order lag of ``[sim] velocity_tau_s`` exactly; PX4
    SITL's fit 1.0-1.15 s in a track flight (docs/sitl.md)."""
    from fleetctl.analysis.response import velocity_response

    slow = tmp_path / "slow.toml"
    slow.write_text("[sim]\nvelocity_tau_s = 1.0\n")
    default = velocity_response(fly("track", "--duration", "20"))
    sluggish_log = fly("track", "--duration", "20", "--config", str(slow))
    sluggish = velocity_response(sluggish_log)
    assert default is not None and sluggish is not None
    assert default.tau_s == pytest.approx([0.3] * 4, abs=0.01)
    assert sluggish.tau_s == pytest.approx([1.0] * 4, abs=0.03)
    assert np.all(sluggish.gap_rms_m_s > default.gap_rms_m_s)  # a slower vehicle lags its commands more
    assert run_report(ReportRequest(sluggish_log.path, tmp_path / "out", csv=False)) == 0
    row = value_cell(capsys.readouterr().out, "velocity response, first-order fit")
    assert row.startswith("tau 1.00 s (1.00 .. 1.00 over the vehicles); |command - velocity| RMS ")
