"""What a flying command prints: ``--json`` (one object on stdout, the rest on stderr), the progress
bar of a lockstep flight and the live table of a real one on a terminal, nothing drawn otherwise."""

import io
import json
import re
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

from fleetctl.cli import app
from fleetctl.flight.display import FlightProgress, flight_display
from fleetctl.flight.status import LiveStatus
from fleetctl.flightlog import read_flight_log


def run(*args, env=None):
    return CliRunner(env=env).invoke(app, [str(a) for a in args], prog_name="fleetctl")


def test_hover_json_is_one_object_on_stdout_with_the_end_and_every_vehicle(tmp_path):
    log = tmp_path / "h.jsonl"
    result = run("hover", "--sim", "--duration", "5", "--log", log, "--json")
    assert result.exit_code == 0, result.stderr
    [line] = result.stdout.splitlines()  # nothing else on stdout
    out = json.loads(line)
    assert (out["command"], out["backend"], out["end_reason"], out["exit_code"]) == ("hover", "sim", "duration", 0)
    assert out["flight_log"] == str(log)
    assert [v["id"] for v in out["vehicles"]] == ["v0", "v1", "v2", "v3"]
    assert all(v["linked"] and not v["armed"] and not v["in_air"] for v in out["vehicles"])
    assert out["every_vehicle_landed_and_disarmed"] is True
    assert out["summary"]["expected_distances_m"][0] == pytest.approx(10.314, abs=1e-3)
    assert out["summary"]["mission_s"] == pytest.approx(5.0, abs=0.1)
    assert out["summary"]["goto"] is None
    assert "fleetctl hover: summary" in result.stderr and f"flight log: {log}" in result.stderr


def test_goto_json_carries_the_goto_result(tmp_path):
    result = run("goto", "45.0632", "7.6625", "--sim", "--log", tmp_path / "g.jsonl", "--json")
    assert result.exit_code == 0, result.stderr
    out = json.loads(result.stdout)
    assert out["end_reason"] == "arrived"
    goto = out["summary"]["goto"]
    assert goto["arrived"] is True and goto["goal_lat_deg"] == 45.0632 and goto["goal_lon_deg"] == 7.6625
    assert goto["final_distance_m"] <= goto["arrival_radius_m"] == 1.0
    assert 0 < goto["time_to_arrive_s"] < out["summary"]["mission_s"]
    assert goto["path_length_m"] == pytest.approx(goto["start_distance_m"], rel=0.1)  # about the straight line


def test_track_json_with_hold_says_the_fleet_is_left_in_the_air(tmp_path):
    result = run("track", "--sim", "--duration", "5", "--end-action", "hold", "--log", tmp_path / "t.jsonl", "--json")
    assert result.exit_code == 0, result.stderr
    out = json.loads(result.stdout)
    assert out["end_reason"] == "duration" and out["every_vehicle_landed_and_disarmed"] is False
    assert all(v["armed"] and v["in_air"] and v["mode"] == "hold" for v in out["vehicles"])
    assert all(v["alt_rel_m"] == pytest.approx(5.0, abs=0.3) for v in out["vehicles"])
    assert out["summary"]["tracking_error_final_m"] is not None  # a body, with the simulator's truth
    assert "fleetctl leaves it so" in result.stderr  # the honest end, on stderr


def test_a_lockstep_flight_on_a_terminal_shows_a_progress_bar_and_not_elsewhere(tmp_path):
    tty = run("hover", "--sim", "--duration", "3", "--log", tmp_path / "a.jsonl", env={"TTY_COMPATIBLE": "1"})
    assert tty.exit_code == 0, tty.stderr
    # the bar's last frame (rich redraws on the wall clock, so the phases it showed on the way vary)
    assert re.search(r"hover: \w+ .*mission +3\.0 / 3 s", tty.stderr) and "\r" in tty.stderr, tty.stderr
    piped = run("hover", "--sim", "--duration", "3", "--log", tmp_path / "b.jsonl")
    assert piped.exit_code == 0
    assert "/ 3 s" not in piped.stderr and "\r" not in piped.stderr
    off = run("hover", "--sim", "--duration", "3", "--log", tmp_path / "c.jsonl", "--no-status",
              env={"TTY_COMPATIBLE": "1"})
    assert "/ 3 s" not in off.stderr


def _console(terminal: bool):
    return __import__("rich.console", fromlist=["Console"]).Console(
        file=io.StringIO(), force_terminal=terminal, width=120)


@pytest.mark.parametrize(
    "terminal, lockstep, enabled, kind",
    [
        (True, True, True, FlightProgress),  # --sim, lockstep
        (True, False, True, LiveStatus),  # real vehicles, or --realtime: the live table by default
        (True, False, False, type(None)),  # --no-status
        (False, False, True, type(None)),  # not a terminal: nothing drawn
        (False, True, True, type(None)),
    ],
)
def test_the_display_is_chosen_by_terminal_flight_kind_and_option(terminal, lockstep, enabled, kind):
    display = flight_display(_console(terminal), lockstep=lockstep, enabled=enabled, mode="hover", duration_s=60.0,
                             expected_m=np.array([10.0]))
    assert type(display) is kind


def test_the_progress_bar_counts_mission_seconds_of_the_duration():
    console = _console(True)
    with FlightProgress(console, "goto", 600.0, refresh_hz=1e9) as bar:
        bar.update({"t": 1.0, "phase": "climb"})
        bar.update({"t": 4.0, "phase": "mission", "goal_distance": 54.7})
        bar.update({"t": 34.0, "phase": "mission", "goal_distance": 20.25})
    text = console.file.getvalue()
    assert "goto: climb" in text and "mission   0.0 / 600 s" in text
    assert "goto: mission" in text and "mission  30.0 / 600 s   (flight t = 34.0 s)   20.2 m to the goal" in text


def test_a_real_flight_refused_before_it_began_is_still_one_json_object(tmp_path):
    fleet = tmp_path / "none.toml"  # nobody listens there
    fleet.write_text('[mission]\nconnect_timeout_s = 0.5\n\n[[vehicles]]\nid = "a1"\nurl = "udpin://127.0.0.1:15999"\n'
                     'laser = "mavlink"\n')
    result = run("hover", "-c", fleet, "--yes", "--skip-preflight", "--json", "--log", tmp_path / "x.jsonl")
    assert result.exit_code == 1
    out = json.loads(result.stdout)
    log = tmp_path / "x.jsonl"
    assert (out["end_reason"], out["exit_code"], out["flight_log"], out["vehicles"]) == (
        "connect failed", 1, str(log), [])
    assert out["refused"] is True and out["every_vehicle_landed_and_disarmed"] is None  # nothing known, not False
    assert "no autopilot appeared on udpin://127.0.0.1:15999 within 0.5 s" in out["message"]
    recorded = read_flight_log(log)  # the attempt and its refusal
    assert (recorded.header["refused"], recorded.header["vehicles"], recorded.ticks) == ("connect failed", ["a1"], [])
    (event,) = recorded.events
    assert (event["kind"], event["level"]) == ("refused", "error")
    assert event["text"] == f"refused before arming (connect failed): {out['message']}"
    report = run("report", log, "--out", tmp_path / "r")
    assert report.exit_code == 0 and "no mission phase in this log" in report.stdout, report.output
    assert "refused before arming (connect failed)" in report.stdout


def test_pull_logs_is_refused_for_the_simulator(tmp_path):
    result = run("hover", "--sim", "--pull-logs", "--log", tmp_path / "x.jsonl")
    assert result.exit_code == 2
    assert result.output.strip() == "fleetctl: error: --pull-logs is for real vehicles: the simulator keeps no PX4 logs"


def test_forward_is_refused_for_the_simulator_and_a_bad_url_is_named(tmp_path):
    result = run("hover", "--sim", "--forward", "udpout://127.0.0.1:14550", "--log", tmp_path / "x.jsonl")
    assert (result.exit_code, result.output.strip()) == (
        2, "fleetctl: error: --forward is for real vehicles: the simulator speaks no MAVLink")
    fleet = Path(__file__).resolve().parent.parent / "configs" / "emulated.toml"
    result = run("hover", "-c", fleet, "--forward", "udpout://127.0.0.1", "--log", tmp_path / "x.jsonl")
    assert (result.exit_code, result.output.strip()) == (
        2, "fleetctl: error: --forward: expected udpout://HOST:PORT, got 'udpout://127.0.0.1'")
    assert not (tmp_path / "x.jsonl").exists()


@pytest.mark.parametrize(("args", "line"), [
    (("hover", "--sim", "--seed", "-1"), "Invalid value for '--seed': Input should be greater than or equal to 0"),
    (("hover", "--sim", "--duration", "inf"), "Invalid value for '--duration': expected a finite number, got inf"),
    (("goto", "nan", "7.66", "--sim"), "Invalid value for 'lat': expected a latitude in -90..90 degrees, got nan"),
    (("goto", "45.06", "181", "--sim"),
     "Invalid value for 'lon': expected a longitude in -180..180 degrees, got 181.0"),
])
def test_bad_numbers_get_one_line_naming_the_option_and_exit_2(args, line, tmp_path):
    result = run(*args, "--log", tmp_path / "x.jsonl")
    assert result.exit_code == 2 and line in result.output, result.output
    assert "Traceback" not in result.output and not (tmp_path / "x.jsonl").exists()


def test_report_on_a_picture_names_the_byte_that_is_not_text(tmp_path):
    picture = tmp_path / "figure.png"
    picture.write_bytes(b"\x89PNG\r\n\x1a\n" + bytes(64))
    result = run("report", picture)
    assert result.exit_code == 2, result.output
    not_text = "byte 0x89 at offset 0 is not UTF-8 text; not a fleetctl flight log"
    assert result.output.strip() == f"fleetctl: error: {picture}: {not_text}"
