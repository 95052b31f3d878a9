"""The chaos campaign against real PX4 v1.15 SITL (SIH): ``python -m bench chaos --backend px4``.

One fleet for the whole campaign, as a user starts it: ``fleetctl sitl -n 4 --base-instance 4
--write-config F`` in a private network namespace (instances 4-7 unless ``--base-instance``
says otherwise; the PX4 tests use 0-3), then
``fleetctl params apply -c F --yes`` once (``bench/px4_fleet.py``). Before each run the fleet must
be landed, disarmed and armable by PX4's own account: what is not is tidied as a pilot would
(land, Hold), and a fleet still not ready is booted anew, counted in :attr:`Px4Campaign.boots`.

A run flies ``fleetctl hover|goto --yes --json --skip-preflight`` in the namespace with the fault
rows' fleet file (:data:`SECTIONS`), applies its faults from the mission's first tick on
(``bench/chaos_px4_faults.py``), reads PX4's own state the moment fleetctl exits, restores every
knob, and judges the flight (``bench/chaos_px4_record.py``, ``bench/chaos_invariants.py``).
Flown with ``--skip-preflight`` as the PX4 tests' fault rows are: the arm waits for PX4 to be
armable, where preflight fails a vehicle whose EKF2 checks flap for a moment after a landing; a
flight whose arm PX4 denied for its own checks is flown once more, as an operator would.
"""

from __future__ import annotations

import contextlib
import math
import shutil
import signal
import subprocess
import time
from dataclasses import dataclass, field
from datetime import datetime
from pathlib import Path
from typing import Any

from bench.chaos_invariants import judged_kinds, violations
from bench.chaos_px4_faults import KNOBS, Px4Faults
from bench.chaos_px4_record import px4_record
from bench.chaos_schedule import ChaosRun
from bench.chaos_result import RunResult, outcome_or_result
from bench.px4_fleet import SitlFleet, not_armable_at_preflight
from bench.px4_state import Px4State
from bench.realpath import LogTail
from fleetctl.config import load_config
from fleetctl.flightlog import read_flight_log

__all__ = ["BASE_INSTANCE", "SECTIONS", "Px4Campaign", "Px4Ending", "SecondFleetctl", "flight_argv", "judged_run"]

BASE_INSTANCE = 4
# the PX4 tests' fault rows (tests/px4/test_px4_flights.py): a busy machine must not trip the
# dead-man watchdog; at 4 m with the floor at 0.5 m, PX4 SITL's altitude wanders up to 2.6 m
SECTIONS: dict[str, dict[str, Any]] = {
    "swarm": {"h_des": 4.0},
    "safety": {"min_altitude_m": 0.5, "watchdog_timeout_s": 1.0, "held_timeout_s": 5.0},
}
GOTO_TRACK = {"k_p": 0.2}  # goto: 40 m in about 20 s, not 80 (as the PX4 goto test)
MISSION_WAIT_S = 90.0  # connect, arm and climb
SLACK_S = 150.0  # the climb, the held timeout, the landing beyond --duration
POLL_S = 0.05
READY_TIMEOUT_S = 60.0  # after GNSS comes back EKF2 wants its checks passing for a while before arming
SECOND_TIMEOUT_S = 20.0  # a second fleetctl is refused before it connects: seconds, not a flight


def flight_argv(run: ChaosRun, fleet_toml: Path, log_path: Path) -> list[str]:
    """fleetctl's arguments for ``run``, as an operator types them."""
    goal = [f"{run.goal[0]:.7f}", f"{run.goal[1]:.7f}"] if run.goal else []
    return [run.mode, *goal, "--config", str(fleet_toml), "--yes", "--json", "--no-status", "--skip-preflight",
            "--duration", f"{run.duration_s:g}", "--log", str(log_path)]


@dataclass
class Px4Campaign:
    """The campaign's fleet: booted on entering, stopped by its own handle on leaving (any exit)."""

    directory: Path
    base_instance: int = BASE_INSTANCE  # PX4's -i of the first vehicle (--base-instance of fleetctl sitl)
    boots: int = 0
    tidied: int = 0
    notes: list[str] = field(default_factory=list)
    fleet: SitlFleet | None = None
    baseline: dict[int, dict[str, float]] = field(default_factory=dict)

    def __enter__(self) -> Px4Campaign:
        self._boot()
        return self

    def __exit__(self, *exc: object) -> None:
        if self.fleet is not None:
            self.fleet.stop()

    def _boot(self) -> None:
        if self.fleet is not None:
            self.fleet.stop()
        self.boots += 1
        directory = self.directory / f"fleet-{self.boots}"
        shutil.rmtree(directory, ignore_errors=True)  # a fleet file left by an earlier campaign is not this fleet's
        fleet = self.fleet = SitlFleet(directory, base_instance=self.base_instance, uwb=False)
        fleet.start()
        applied = fleet.fleetctl("params", "apply", "-c", str(fleet.config), "--yes", timeout_s=120)
        if applied.returncode != 0:
            raise RuntimeError(f"fleetctl params apply failed: {applied.stderr[-2000:]}")
        self.baseline = {k: {name: fleet.param(k, name) for name in KNOBS} for k in range(fleet.n)}

    def ready(self) -> SitlFleet:
        """The fleet landed, disarmed and armable by PX4's account: tidied, or booted anew."""
        fleet = self.fleet
        assert fleet is not None
        untidy, _ = fleet.untidy() if fleet.process and fleet.process.poll() is None else ("gone", True)
        try:
            if untidy and fleet.tidy():
                self.tidied += 1
        except RuntimeError as exc:  # a PX4 whose shell stopped answering (docs/sitl.md)
            untidy = f"{untidy}; tidying failed: {exc}"
        if why := fleet.not_ready(READY_TIMEOUT_S):
            self.notes.append(f"booted again: {why} (before tidying: {untidy or 'tidy'})")
            self._boot()
            if why := self.fleet.not_ready(60):  # type: ignore[union-attr]
                raise RuntimeError(f"a fleet booted anew is not ready: {why}")
        return self.fleet  # type: ignore[return-value]

    def fly(self, run: ChaosRun, log_dir: Path) -> RunResult:
        """Fly ``run`` on the fleet (once more when PX4 denied the arm for its own checks)."""
        log_path = log_dir / f"chaos-px4-{run.seed}.jsonl"
        for attempt in (1, 2):
            fleet = self.ready()
            result, retry = self._fly_once(fleet, run, log_path)
            if not retry or attempt == 2:
                return result
            self.notes.append(f"seed {run.seed}: PX4 denied the arm for its own checks; flown again")
        raise AssertionError("unreachable")

    def _fly_once(self, fleet: SitlFleet, run: ChaosRun, log_path: Path) -> tuple[RunResult, bool]:
        log_path.unlink(missing_ok=True)
        sections = {**SECTIONS, **({"track": GOTO_TRACK} if run.mode == "goto" else {})}
        config = fleet.fleet_file(f"chaos-px4-{run.seed}", **sections)
        name = f"chaos-px4-{run.seed}"
        process = fleet.popen(*flight_argv(run, config, log_path), name=name)
        faults = Px4Faults(fleet, run.schedule.faults, self.baseline, load_config(config).safety.min_battery_pct)
        second = SecondFleetctl(fleet, config, log_path.with_suffix(".second.jsonl"), run.second_hover_s)
        px4_end = {}
        try:
            hung = _fly_faults(process, faults, second, LogTail(log_path), run.duration_s)
            faults.thaw()  # a frozen PX4's state cannot be read: back first
            try:
                px4_end = fleet.states(where=False) if not hung else {}
            except RuntimeError as exc:
                self.notes.append(f"seed {run.seed}: PX4's state after the flight: {exc}")
        finally:
            if process.poll() is None:  # hung: two Ctrl-Cs land it, then it is killed
                _interrupt(process)
            second_end = second.finish()
            wrong = faults.restore()
        self.notes += [f"seed {run.seed}: {n}" for n in faults.notes + wrong]
        out, err = fleet.output(name)
        if hung:
            why = f"fleetctl ran past --duration + {SLACK_S:g} s"
            return RunResult(run, log_path, -1, "hung", (), error=why), False
        if not faults.onsets_wall and not_armable_at_preflight(process.returncode, err):
            return RunResult(run, log_path, process.returncode, "arm denied", ()), True
        ended = Px4Ending(process.returncode, out, err, px4_end, second_end)
        return judged_run(run, log_path, ended, faults), False


@dataclass(frozen=True, slots=True)
class Px4Ending:
    """How a PX4 run's fleetctl ended: its exit code, stdout and stderr; PX4's own state read after
    it (``SitlFleet.states``; empty when unread) and the second fleetctl's end (None: none)."""

    returncode: int
    stdout: str
    stderr: str
    px4_end: dict[int, Px4State]
    second: tuple[int, str] | None = None


def judged_run(run: ChaosRun, log_path: Path, ended: Px4Ending, faults: Px4Faults) -> RunResult:
    """The flight judged from fleetctl's outcome (its last stdout line), its log and PX4's state
    after it; a refusal or a missing log as ``bench/chaos_result.py`` says."""
    outcome = outcome_or_result(run, log_path, ended.returncode, ended.stdout, ended.stderr)
    if isinstance(outcome, RunResult):
        return outcome
    log = read_flight_log(log_path)
    record = px4_record(log, outcome, faults.as_flown(_started_wall(log.header)), ended.px4_end)
    record.second_fleetctl = ended.second
    return RunResult(run, log_path, outcome["exit_code"], outcome["end_reason"], tuple(violations(record)),
                     judged=tuple(judged_kinds(record)))


def _started_wall(header: dict[str, Any]) -> float:
    return datetime.fromisoformat(header["started"]).timestamp()


@dataclass
class SecondFleetctl:
    """A second ``fleetctl hover`` on the fleet file while the first flies (``at_s`` after the
    mission began; None: none), as an operator who forgot the first would start it."""

    fleet: SitlFleet
    config: Path
    log_path: Path
    at_s: float | None
    process: subprocess.Popen[str] | None = None

    def step(self, mission_s: float, landing: bool) -> None:
        if self.at_s is None or self.process is not None or landing or mission_s < self.at_s:
            return
        self.log_path.unlink(missing_ok=True)
        argv = ["hover", "--config", str(self.config), "--yes", "--json", "--no-status", "--skip-preflight",
                "--duration", "5", "--log", str(self.log_path)]
        self.process = self.fleet.popen(*argv, name=self.log_path.stem)

    def finish(self) -> tuple[int, str] | None:
        """Its exit code and stderr (None: never started); stopped by its handle if still running."""
        if self.process is None:
            return None
        try:
            self.process.wait(timeout=SECOND_TIMEOUT_S)
        except subprocess.TimeoutExpired:
            _interrupt(self.process)
        return self.process.returncode, self.fleet.output(self.log_path.stem)[1]


def _fly_faults(process: subprocess.Popen[str], faults: Px4Faults, second: SecondFleetctl, tail: LogTail,
                duration_s: float) -> bool:
    """Apply the run's faults until fleetctl exits; True if it ran past its time (hung)."""
    t0 = time.monotonic()
    landing = False
    while process.poll() is None:
        tail.poll()
        now = time.monotonic()
        if now - t0 > MISSION_WAIT_S + duration_s + SLACK_S:
            return True
        if not math.isnan(tail.mission_first_s):  # the mission has begun
            if tail.phase == "land" and not landing:
                landing = True
                faults.undo_sensors()
            faults.step(now - tail.mission_first_s, landing)
            second.step(now - tail.mission_first_s, landing)
        elif now - t0 > MISSION_WAIT_S + duration_s:
            return True
        time.sleep(POLL_S)
    return False


def _interrupt(process: subprocess.Popen[str]) -> None:
    for _ in range(2):
        with contextlib.suppress(ProcessLookupError):
            process.send_signal(signal.SIGINT)
        time.sleep(1.0)
    try:
        process.wait(timeout=60)
    except subprocess.TimeoutExpired:
        process.kill()
        process.wait()
