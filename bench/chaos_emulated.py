"""One chaos run against the emulator, in real time: an emulator process of its own on free
loopback ports (``bench/chaos_emulator_proc.py``: MAVLink vehicles and their sensors' bytes, the
run's faults on its World, the truth recorded), ``fleetctl params apply`` and then
``fleetctl <mode> --config F --yes --json`` flying it through mavsdk, as a user would. The flight
is judged by ``bench/chaos_invariants.py`` with the emulator's truth put on the flight log's clock
(both stamp wall time).
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from datetime import datetime
from pathlib import Path
from typing import Any

import numpy as np

from bench.chaos_invariants import Limits, RunRecord, judged_kinds, violations
from bench.chaos_schedule import ChaosRun
from bench.chaos_result import RunResult, outcome_or_result
from fleetctl.flightlog import FlightLog, read_flight_log
from fleetctl.sim.emulate.ports import free_base_port

__all__ = ["fleetctl_command", "fly_emulated_run", "judged_run"]

VEHICLES = 4
READY_TIMEOUT_S = 30.0
SLACK_S = 150.0  # connect, preflight, climb, landing and the held timeout beyond --duration


def fleetctl_command(run: ChaosRun, fleet_toml: Path, log_path: Path) -> list[str]:
    goal = [f"{run.goal[0]:.7f}", f"{run.goal[1]:.7f}"] if run.goal else []
    return [sys.executable, "-m", "fleetctl", run.mode, *goal, "--config", str(fleet_toml), "--yes", "--json",
            "--no-status", "--duration", f"{run.duration_s:g}", "--log", str(log_path)]


def fly_emulated_run(run: ChaosRun, log_dir: Path) -> RunResult:
    log_path = log_dir / f"chaos-emulator-{run.seed}.jsonl"
    fleet_toml, truth_path = log_dir / f"chaos-emulator-{run.seed}.toml", log_dir / f"chaos-emulator-{run.seed}.truth"
    for p in (log_path, fleet_toml, truth_path):
        p.unlink(missing_ok=True)
    spec = {"vehicles": VEHICLES, "base_port": free_base_port(VEHICLES), "scenario": run.scenario, "seed": run.seed,
            "schedule": run.schedule.as_dict(), "fleet_toml": str(fleet_toml), "truth": str(truth_path)}
    env = {**os.environ, "PYTHONUNBUFFERED": "1"}
    emulator = subprocess.Popen([sys.executable, "-m", "bench.chaos_emulator_proc", json.dumps(spec)],
                                stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True, env=env)
    try:
        if emulator.stdout is None or emulator.stdout.readline().strip() != "ready":
            return RunResult(run, log_path, -1, "emulator failed", (), error="the emulator did not start")
        # as a user would: the fleet's PX4 parameter profile first (preflight checks it), then the flight
        subprocess.run([sys.executable, "-m", "fleetctl", "params", "apply", "-c", str(fleet_toml), "--yes"],
                       capture_output=True, text=True, timeout=60.0, env=env)
        flight = subprocess.run(fleetctl_command(run, fleet_toml, log_path), capture_output=True, text=True,
                                timeout=run.duration_s + SLACK_S, env=env)
    except subprocess.TimeoutExpired:
        return RunResult(run, log_path, -1, "hung", (), error=f"fleetctl ran past --duration + {SLACK_S:g} s")
    finally:
        emulator.terminate()
        try:
            emulator.wait(10.0)
        except subprocess.TimeoutExpired:
            emulator.kill()
            emulator.wait()
    return judged_run(run, log_path, flight, truth_path)


def judged_run(run: ChaosRun, log_path: Path, flight: subprocess.CompletedProcess[str], truth_path: Path) -> RunResult:
    """The flight judged from fleetctl's outcome (its last stdout line), its log and the emulator's
    truth; a refusal or a missing log as ``bench/chaos_result.py`` says."""
    outcome = outcome_or_result(run, log_path, flight.returncode, flight.stdout, flight.stderr)
    if isinstance(outcome, RunResult):
        return outcome
    record = _record(run, read_flight_log(log_path), outcome, truth_path)
    return RunResult(run, log_path, outcome["exit_code"], outcome["end_reason"], tuple(violations(record)),
                     judged=tuple(judged_kinds(record)))


def world_down_speed_m_s(ned_m: np.ndarray, world_s: np.ndarray) -> np.ndarray:
    """(K, N) down speeds of the truth samples over the World's own clock (0 for the first): the
    wall stamps jitter by tens of milliseconds against it, which read a 0.7 m/s landing as 1.1 m/s
    (chaos emulator seed 22)."""
    vd = np.zeros(ned_m.shape[:2])
    if len(world_s) > 1:
        vd[1:] = np.diff(ned_m[:, :, 2], axis=0) / np.maximum(np.diff(world_s), 1e-6)[:, None]
    return vd


def _record(run: ChaosRun, log: FlightLog, outcome: dict[str, Any], truth_path: Path) -> RunRecord:
    """The emulator's truth on the log's clock: ``t = wall - started``; each sample's phase is
    that of the last tick before it (``connect`` before the first). The flight ended with the log
    (its last tick or event): the truth runs on until the bench stops the emulator."""
    started = datetime.fromisoformat(log.header["started"]).timestamp()
    lines = [json.loads(line) for line in truth_path.read_text(encoding="utf-8").splitlines() if line.strip()]
    samples = [x for x in lines if "wall" in x]
    onsets = next((x["onsets"] for x in lines if "onsets" in x), {})
    t = np.array([x["wall"] - started for x in samples], float)
    ned = np.array([x["ned"] for x in samples], float).reshape(len(samples), VEHICLES, 3)
    tick_t = np.array([tk["t"] for tk in log.ticks], float)
    phases = [tk.get("phase", "") for tk in log.ticks]
    k = np.searchsorted(tick_t, t, side="right") - 1
    phase = [phases[j] if j >= 0 else "connect" for j in k]
    keep = t >= (tick_t[0] - 1.0 if len(tick_t) else 0.0)  # from the climb on: before it the fleet sits on the ground
    faults = [(f, onsets[str(i)] - started if str(i) in onsets else None) for i, f in enumerate(run.schedule.faults)]
    vd = world_down_speed_m_s(ned, np.array([x["world"] for x in samples], float)) if samples and all(
        "world" in x for x in samples) else None
    log_end = max([tk["t"] for tk in log.ticks[-1:]] + [e["t"] for e in log.events], default=None)
    return RunRecord(
        ids=list(log.header["vehicles"]), mode=log.header["mode"], t_s=t[keep], ned_m=ned[keep],
        phase=[p for p, kept in zip(phase, keep, strict=True) if kept], events=log.events, outcome=outcome,
        limits=Limits.from_config(log.header["config"]), faults=faults,
        fallbacks=[(tk["t"], tk.get("gnss_fallback") or []) for tk in log.ticks],
        vd_m_s=None if vd is None else vd[keep], log_end_s=log_end,
    )
