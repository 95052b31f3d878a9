"""Ctrl-C as the operator presses it: a real SIGINT to a real fleetctl process (simulator, real time)."""

import json
import signal
import subprocess
import sys
import time


def wait_for(predicate, timeout_s):
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if predicate():
            return True
        time.sleep(0.1)
    return False


def phases(path):
    try:
        lines = path.read_text().splitlines()
    except FileNotFoundError:
        return []
    return [json.loads(line).get("phase") for line in lines[1:] if line.endswith("}")]


def test_ctrl_c_once_holds_and_then_sigterm_lands(tmp_path):
    log = tmp_path / "f.jsonl"
    proc = subprocess.Popen(
        [sys.executable, "-m", "fleetctl", "hover", "--sim", "--realtime", "--duration", "60", "--log", str(log)],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
    )
    try:
        assert wait_for(lambda: "mission" in phases(log), 30), "the mission never started"
        proc.send_signal(signal.SIGINT)
        assert wait_for(lambda: "held" in phases(log), 5), "the first Ctrl-C did not hold the fleet"
        proc.send_signal(signal.SIGTERM)  # SIGTERM counts as a Ctrl-C: the second lands
        out, err = proc.communicate(timeout=30)
    finally:
        proc.kill()
    assert proc.returncode == 130, err
    assert "operator interrupt: every vehicle holds" in err and "landing every vehicle" in err
    records = [json.loads(line) for line in log.read_text().splitlines()]
    last_tick = [r for r in records if r["type"] == "tick"][-1]
    assert last_tick["phase"] == "land" and all(not v["armed"] for v in last_tick["vehicles"])
    assert "Traceback" not in err
