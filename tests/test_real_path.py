"""The real path as an operator rehearses it: `fleetctl emulate` in one process, `fleetctl track
--config` in another, through mavsdk, MAVLink over UDP, pyserial and the sensor decoders, then
`fleetctl report --body-path` against the tag's true path the emulator wrote."""

import json
import re
import signal
import socket
import subprocess
import sys
import time

import numpy as np
import pytest
from emulator_support import free_base_port

from fleetctl.analysis.arrays import tracking_error_m
from fleetctl.analysis.body_path import read_body_path
from fleetctl.analysis.flight_report import analyze
from fleetctl.config import load_config
from fleetctl.flightlog import read_flight_log


def free_tcp_base(n: int) -> int:
    """Lasers on base + i, UWB modules on base + 100 + i (fleetctl emulate's layout)."""
    return free_base_port(n, kind=socket.SOCK_STREAM, also_at=(100,))


@pytest.fixture
def emulated_fleet(tmp_path):
    fleet_file = tmp_path / "emulated.toml"
    proc = subprocess.Popen(
        [sys.executable, "-m", "fleetctl", "emulate", "--base-port", str(free_base_port(4)),
         "--sensor-port", str(free_tcp_base(4)), "--scenario", "line", "--write-config", str(fleet_file)],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
    )
    deadline = time.monotonic() + 20
    while not fleet_file.exists() and time.monotonic() < deadline and proc.poll() is None:
        time.sleep(0.1)
    assert fleet_file.exists(), proc.stderr.read() if proc.poll() is not None else "emulator did not start"
    # the emulator boots with stock PX4's failsafe params, which preflight refuses: a user's first step
    applied = subprocess.run([sys.executable, "-m", "fleetctl", "params", "apply", "-c", str(fleet_file), "--yes"],
                             capture_output=True, text=True, timeout=120)
    assert applied.returncode == 0, applied.stdout + applied.stderr
    yield fleet_file, proc
    proc.send_signal(signal.SIGINT)
    try:
        proc.wait(timeout=10)
    finally:
        proc.kill()


def test_track_an_emulated_fleet_through_the_real_drivers(emulated_fleet, tmp_path):
    fleet_file, emulator = emulated_fleet
    log = tmp_path / "real.jsonl"
    out = subprocess.run(
        [sys.executable, "-m", "fleetctl", "track", "--config", str(fleet_file), "--yes", "--duration", "20",
         "--log", str(log)],
        capture_output=True, text=True, timeout=120,
    )
    assert out.returncode == 0, out.stderr
    assert "Discovered component" not in out.stderr  # mavsdk's chatter goes to logging, not the screen
    assert "connecting to 4 vehicles ..." in out.stderr
    # the counts are said once, of every check: not "46 pass" and then a table titled "0 pass"
    counts = re.findall(r"(\d+) pass, (\d+) warn, (\d+) fail", out.stderr)
    assert len(counts) <= 1 and all(int(p) > 0 for p, _, _ in counts)
    records = [json.loads(line) for line in log.read_text().splitlines()]
    header = records[0]
    assert header["backend"] == "mavsdk" and header["vehicles"] == ["v0", "v1", "v2", "v3"]
    ticks = [r for r in records if r["type"] == "tick"]
    mission = [t for t in ticks if t["phase"] == "mission"]
    # the loop ran the whole mission and setpoints never paused as long as the watchdog allows; a
    # busy machine may cost it ticks (the schedule skips them rather than falling behind: 141 of 240
    # seen with the suite and a busy core on a slow machine), and the rate is measured in bench/
    times = np.array([t["t"] for t in mission])
    assert times[-1] - times[0] >= 20.0 - 0.5
    assert np.diff(times).max() < load_config(fleet_file).safety.watchdog_timeout_s
    last = mission[-1]
    assert len(last["uwb"]["pairs"]) == 6 and all(r is not None for r in last["uwb"]["target"])
    assert last["target_estimate"] is not None and last["target_estimate"]["sigma_m"] < 0.5
    assert all(v["laser"] == pytest.approx(5.0, abs=0.5) for v in last["vehicles"])  # from the serial lasers
    pairs = np.sort([p[2] for p in last["uwb"]["pairs"]])
    np.testing.assert_allclose(pairs[:4], 10.314, atol=0.3)  # same heights: UWB range = side
    np.testing.assert_allclose(pairs[4:], 14.586, atol=0.3)
    assert ticks[-1]["phase"] == "land" and all(not v["armed"] for v in ticks[-1]["vehicles"])
    late = np.array([t["loop"]["late_ms"] for t in ticks])
    assert np.median(late) < 25.0  # on schedule (timing itself is measured in bench/, not here)
    assert emulator.poll() is None
    _judged_by_the_tags_true_path(log, fleet_file.with_name("emulated-tag.jsonl"), tmp_path)


def _judged_by_the_tags_true_path(log, truth, tmp_path):
    """The tag waited for the takeoff amid the fleet, and the flight followed it: the README's
    `fleetctl report LOG --body-path emulated-tag.jsonl` (the file `emulate --write-config
    emulated.toml` writes beside it)."""
    out = subprocess.run(
        [sys.executable, "-m", "fleetctl", "report", str(log), "--body-path", str(truth), "--out",
         str(tmp_path / "report")], capture_output=True, text=True, timeout=120,
    )
    assert out.returncode == 0, out.stderr
    assert f"the path in {truth} (at started + t)" in out.stdout
    assert "tracking error, last 6.6 s" in out.stdout  # the steady state: a 20 s mission's last third
    report = analyze(read_flight_log(log), body=read_body_path(truth))
    first = tracking_error_m(report.whole)[0]
    # the tag starts moving (1 m/s, "line") as the fleet arms, amid it: the first tick, about 1 s
    # later, finds it 1.2-1.4 m from the centre (2026-12-25, two flights); it was 56 m before the
    # tag waited for the takeoff
    assert first < 2.5
    # 4.7-4.9 m behind at the mission's start (it walked on through the 3.5 s climb), caught up
    # within 13 s; measured over the last 6.6 s: mean 0.040 m, final 0.060 m (2026-12-25)
    assert report.summary.tracking_error_mean_m < 0.5
    assert report.summary.tracking_error_final_m < 0.5


def test_real_vehicles_are_not_armed_without_yes_or_a_terminal(emulated_fleet, tmp_path):
    fleet_file, _ = emulated_fleet
    out = subprocess.run(
        [sys.executable, "-m", "fleetctl", "hover", "--config", str(fleet_file), "--log", str(tmp_path / "x.jsonl")],
        capture_output=True, text=True, timeout=60, stdin=subprocess.DEVNULL,
    )
    assert out.returncode == 1
    assert "refusing to arm real vehicles without --yes" in out.stderr
    attempt = read_flight_log(tmp_path / "x.jsonl")  # no tick flown: the attempt and its refusal
    assert (attempt.header["refused"], attempt.ticks) == ("not armed", [])
    assert attempt.events[-1]["text"] == (
        "refused before arming (not armed): arming not confirmed (--yes, or 'arm' typed on a terminal)")


def test_preflight_from_the_command_line(emulated_fleet, tmp_path):
    fleet_file, _ = emulated_fleet
    out = subprocess.run([sys.executable, "-m", "fleetctl", "preflight", "-c", str(fleet_file), "--json"],
                         capture_output=True, text=True, timeout=90)
    assert out.returncode == 0, out.stdout + out.stderr
    report = json.loads(out.stdout)
    assert report["ok"] is True
    rc_act = [c for c in report["checks"] if c["name"] == "param COM_OBL_RC_ACT"]
    assert [c["vehicle"] for c in rc_act] == ["v0", "v1", "v2", "v3"]
    assert all(c["status"] == "pass" for c in rc_act)  # params apply set it (the fixture)

    ghost = tmp_path / "with-ghost.toml"
    port = free_base_port(1)
    ghost.write_text(fleet_file.read_text() + f'\n[[vehicles]]\nid = "ghost"\nurl = "udpin://127.0.0.1:{port}"\n'
                     "uwb_node = 7\n\n[mission]\nconnect_timeout_s = 4.0\n")
    out = subprocess.run([sys.executable, "-m", "fleetctl", "preflight", "-c", str(ghost), "--json"],
                         capture_output=True, text=True, timeout=120)
    assert out.returncode == 1
    report = json.loads(out.stdout)
    failed = [c for c in report["checks"] if c["status"] == "fail"]
    assert any(c["vehicle"] == "ghost" and f"udpin://127.0.0.1:{port}" in c["detail"] for c in failed)
