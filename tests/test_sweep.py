"""``--set`` and ``fleetctl sweep`` as a researcher uses them: the parser's types and one-line
errors, a sweep's rows equal to the same flights flown one by one, a bad setting refused before
anything flies, a failed flight kept as a row, Ctrl-C keeping what finished."""

import asyncio
import csv
import json
import math
import os
import signal
import subprocess
import sys
from pathlib import Path

import pytest
from typer.testing import CliRunner

from fleetctl.analysis.metrics import summarize
from fleetctl.cli import app
from fleetctl.config import ConfigError
from fleetctl.control.step import Goal
from fleetctl.flight.run import Screen, SimFlight, fly_sim
from fleetctl.flightlog import read_flight_log
from fleetctl.sim.scenarios import Scenario, Start
from fleetctl.sweep.aggregate import Metric, metric_values
from fleetctl.sweep.grid import parse_seeds, settings_grid
from fleetctl.sweep.settings import config_with_settings, parse_assignment, parse_choices, split_values

REPO = Path(__file__).resolve().parent.parent


def run(*args):
    return CliRunner().invoke(app, list(args), prog_name="fleetctl")


def _fleetctl(*args, timeout=300.0):
    return subprocess.run([sys.executable, "-m", "fleetctl", *args], cwd=REPO, capture_output=True, text=True,
                          timeout=timeout)


@pytest.mark.parametrize(
    "text, section, key, value",
    [
        ("track.law=thesis", "track", "law", "thesis"),
        ("swarm.h_des=4", "swarm", "h_des", 4),
        ("swarm.h_des=4.5", "swarm", "h_des", 4.5),
        ("preflight.nav_dll_act=[0,1]", "preflight", "nav_dll_act", [0, 1]),
        ("mission.forward_url=\"udpout://127.0.0.1:14550\"", "mission", "forward_url", "udpout://127.0.0.1:14550"),
        ("safety.fence_enabled=true", "safety", "fence_enabled", True),
    ],
)
def test_set_values_are_toml(text, section, key, value):
    a = parse_assignment(text)
    assert (a.section, a.key, a.value) == (section, key, value)
    assert type(a.value) is type(value)


def test_set_values_reach_the_config_with_the_schema_types():
    config = config_with_settings(None, [parse_assignment("swarm.h_des=4"), parse_assignment("track.law=feedforward"),
                                         parse_assignment("preflight.nav_dll_act=[0,1]")])
    assert config.swarm.h_des == 4.0 and isinstance(config.swarm.h_des, float)
    assert config.track.law == "feedforward"
    assert config.source == "built-in defaults"


def test_set_overrides_the_fleet_file_key_by_key(tmp_path):
    path = tmp_path / "fleet.toml"
    path.write_text("[swarm]\nh_des = 3.0\n[track]\nbeta = 2.0\n")
    config = config_with_settings(path, [parse_assignment("track.beta=5")])
    assert (config.swarm.h_des, config.track.beta, config.source) == (3.0, 5.0, str(path))


@pytest.mark.parametrize(
    "text, message",
    [
        ("swarm.h_des=abc",
         "built-in defaults with --set swarm.h_des=abc: [swarm] h_des: expected a number, got 'abc'"),
        ("swarm.nope=1", "built-in defaults with --set swarm.nope=1: [swarm]: unknown key 'nope'"),
        ("nope.x=1", "--set nope.x=1: unknown section [nope]; expected one of mission, preflight, safety, sim"),
        ("swarm", "--set swarm: expected SECTION.KEY=VALUE, e.g. swarm.h_des=4"),
        ("swarm.h_des=", "--set swarm.h_des=: expected SECTION.KEY=VALUE, e.g. swarm.h_des=4"),
        ("track.law=spiral", "[track] law: expected one of feedforward, thesis, got 'spiral'"),
        ("preflight.nav_dll_act=[0,1", "--set preflight.nav_dll_act=[0,1: not a TOML value: [0,1"),
        ("vehicles.id=x", "--set vehicles.id=x: [[vehicles]] are set in the fleet file, not with --set"),
    ],
)
def test_a_bad_set_is_one_line_naming_the_key_and_exit_2(text, message):
    result = run("hover", "--sim", "--duration", "1", "--set", text)
    assert result.exit_code == 2
    lines = [line for line in result.output.splitlines() if line.strip()]
    assert len(lines) == 1 and lines[0].startswith("fleetctl: error: "), result.output
    assert message in lines[0]


def test_sweep_values_split_at_top_level_commas_only():
    assert split_values("thesis,feedforward") == ["thesis", "feedforward"]
    assert split_values("[0,1],[1,1]") == ["[0,1]", "[1,1]"]
    assert split_values("\"a,b\",c") == ["\"a,b\"", "c"]
    assert [a.value for a in parse_choices("preflight.nav_dll_act=[0,1],[1,1]")] == [[0, 1], [1, 1]]


def test_seeds_are_ranges_or_lists():
    assert parse_seeds("1-4") == (1, 2, 3, 4)
    assert parse_seeds("1,3,5") == (1, 3, 5)
    assert parse_seeds("1-3,2,7") == (1, 2, 3, 7)
    with pytest.raises(ConfigError, match=r"--seeds 5-2: '5-2' has no seeds"):
        parse_seeds("5-2")
    with pytest.raises(ConfigError, match=r"--seeds a: expected seeds as 1-20 or 1,3,5; 'a' is not"):
        parse_seeds("a")


def test_the_settings_grid_is_every_combination_in_order():
    grid = settings_grid(None, ["track.law=thesis,feedforward", "track.beta=3,4"])
    assert [s.name for s in grid] == ["law=thesis_beta=3", "law=thesis_beta=4", "law=feedforward_beta=3",
                                      "law=feedforward_beta=4"]
    assert [(s.config.track.law, s.config.track.beta) for s in grid][-1] == ("feedforward", 4.0)


def test_set_on_hover_changes_what_flew(tmp_path):
    log = tmp_path / "h.jsonl"
    result = run("hover", "--sim", "--duration", "2", "--no-status", "--log", str(log), "--set", "swarm.h_des=4",
                 "--set", "yaw.rho=0.5")
    assert result.exit_code == 0, result.output
    header = read_flight_log(log).header
    assert header["config"]["swarm"]["h_des"] == 4.0
    assert header["config"]["yaw"]["rho"] == 0.5


def test_a_bad_setting_is_refused_before_anything_flies(tmp_path):
    out = tmp_path / "sweep"
    result = _fleetctl("sweep", "--set", "track.beta=3,-1", "--seeds", "1-2", "--duration", "1", "--out", str(out))
    assert result.returncode == 2
    assert result.stderr.strip() == ("fleetctl: error: built-in defaults with --set track.beta=-1: [track] beta: "
                                     "expected a number > 0, got -1.0")
    assert not out.exists()  # not even beta=3's flights


def _flown_one_by_one(tmp_path: Path, law: str, seed: int) -> dict[str, float]:
    config = config_with_settings(None, [parse_assignment(f"track.law={law}")])
    log = tmp_path / f"single-{law}-{seed}.jsonl"
    flight = SimFlight(Goal("track"), 10.0, log, scenario=Scenario.line, start=Start.square, seed=seed)
    assert asyncio.run(fly_sim(config, flight, Screen(status=False))) == 0
    return metric_values(summarize(read_flight_log(log)))


def test_a_sweeps_rows_equal_the_same_flights_flown_one_by_one(tmp_path):
    out, table = tmp_path / "sweep", tmp_path / "rows.csv"
    result = _fleetctl("sweep", "--set", "track.law=thesis,feedforward", "--scenario", "line", "--seeds", "1-2",
                       "--duration", "10", "--jobs", "2", "--out", str(out), "--csv", str(table))
    assert result.returncode == 0, result.stderr
    assert "sweep: 4/4 flights" in result.stderr
    assert "law=thesis: 2 flights" in result.stdout and "law=feedforward: 2 flights" in result.stdout
    rows = list(csv.DictReader(table.open()))
    assert [(r["track.law"], r["scenario"], r["start"], r["seed"]) for r in rows] == [
        ("thesis", "line", "square", "1"), ("thesis", "line", "square", "2"),
        ("feedforward", "line", "square", "1"), ("feedforward", "line", "square", "2"),
    ]
    assert sorted(p.name for p in out.iterdir()) == sorted(f"law={law}-line-square-s{seed}.jsonl"
                                                           for law in ("thesis", "feedforward") for seed in (1, 2))
    for row in rows:
        alone = _flown_one_by_one(tmp_path, row["track.law"], int(row["seed"]))
        for metric in Metric:
            written = float(row[metric.column]) if row[metric.column] else math.nan
            assert written == alone[metric.column] or (math.isnan(written) and math.isnan(alone[metric.column])), (
                row["setting"], row["seed"], metric.column)
        assert math.isfinite(alone["tracking_error_mean_m"]) and alone["min_separation_m"] > 1.0


def test_sweep_json_has_the_rows_and_the_aggregate(tmp_path):
    result = _fleetctl("sweep", "--mode", "hover", "--seeds", "3,4", "--duration", "3", "--jobs", "2", "--json",
                       "--out", str(tmp_path / "s"))
    assert result.returncode == 0, result.stderr
    data = json.loads(result.stdout)
    assert [(r["setting"], r["scenario"], r["seed"], r["failed"]) for r in data["rows"]] == [
        ("defaults", "hover", 3, ""), ("defaults", "hover", 4, "")]
    separation = data["aggregate"]["defaults"]["min_separation_m"]
    values = [r["min_separation_m"] for r in data["rows"]]
    assert separation["n"] == 2 and separation["worst"] == min(values)
    assert separation["worst_seed"] == data["rows"][values.index(min(values))]["seed"]
    assert math.isclose(separation["mean"], sum(values) / 2)
    assert data["aggregate"]["defaults"]["tracking_error_mean_m"]["n"] == 0  # hover: no body to track
    assert data["interrupted"] is False


def test_a_failed_flight_is_a_row_and_the_sweep_goes_on(tmp_path):
    table = tmp_path / "rows.csv"
    result = _fleetctl("sweep", "--mode", "goto", "--seeds", "1-2", "--duration", "2", "--jobs", "2",
                       "--out", str(tmp_path / "s"), "--csv", str(table))
    assert result.returncode == 1, result.stderr  # a goto of 50 m cannot arrive in 2 s
    rows = list(csv.DictReader(table.open()))
    assert [(r["seed"], r["exit_code"]) for r in rows] == [("1", "1"), ("2", "1")]
    assert all(r["failed"].startswith("exit 1 (not_as_planned)") for r in rows)
    assert "defaults: 0 flights, 2 failed" in result.stdout


def test_ctrl_c_keeps_the_finished_rows_and_exits_130(tmp_path):
    table = tmp_path / "rows.csv"
    sweep = subprocess.Popen(
        [sys.executable, "-m", "fleetctl", "sweep", "--mode", "hover", "--seeds", "1-6", "--duration", "3",
         "--jobs", "1", "--out", str(tmp_path / "s"), "--csv", str(table)],
        cwd=REPO, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, start_new_session=True,
    )
    assert sweep.stderr is not None
    for line in sweep.stderr:  # the first flight finished: Ctrl-C, as a terminal sends it, to the group
        if line.startswith("sweep: 1/6 flights"):
            os.killpg(sweep.pid, signal.SIGINT)
            break
    _, err = sweep.communicate(timeout=120)
    assert sweep.returncode == 130, err
    rows = list(csv.DictReader(table.open()))
    assert 1 <= len(rows) < 6
    assert all(r["failed"] == "" for r in rows), rows
    assert "of 6 flights finished" in err


@pytest.mark.parametrize(
    "args, message",
    [
        (["--scenario", "spiral"], "--scenario spiral: 'spiral' is not one of hover, line, broken, random, circle"),
        (["--start", "line,moon"], "--start line,moon: 'moon' is not one of square, line, far"),
        (["--seeds", "x"], "--seeds x: expected seeds as 1-20 or 1,3,5; 'x' is not"),
        (["--scenario", "line,hover"], "--scenario hover has no reference body to track"),
        (["--set", "track.beta=3", "--set", "track.beta=4"], "--set track.beta is given 2 times"),
        (["--goal", "45.06,7.66"], "--goal is for --mode goto"),
        (["--mode", "goto", "--goal", "46,8"], "outside the geofence radius of 200 m"),
        (["--mode", "goto", "--goal", "46"], "--goal 46: expected LAT,LON in degrees"),
    ],
)
def test_a_bad_sweep_request_is_one_line_and_exit_2(tmp_path, args, message):
    result = run("sweep", "--duration", "1", "--out", str(tmp_path / "s"), *args)
    assert result.exit_code == 2
    lines = [line for line in result.output.splitlines() if line.strip()]
    assert len(lines) == 1 and lines[0].startswith("fleetctl: error: "), result.output
    assert message in lines[0]
    assert not (tmp_path / "s").exists()


def test_an_existing_log_refuses_the_sweep(tmp_path):
    out = tmp_path / "s"
    out.mkdir()
    (out / "defaults-hover-square-s2.jsonl").write_text("precious\n")
    result = run("sweep", "--mode", "hover", "--seeds", "1-2", "--duration", "1", "--out", str(out))
    assert result.exit_code == 2
    assert "defaults-hover-square-s2.jsonl: the flight log already exists; choose another --out" in result.output
    assert sorted(p.name for p in out.iterdir()) == ["defaults-hover-square-s2.jsonl"]
