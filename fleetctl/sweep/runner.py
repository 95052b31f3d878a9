"""Flying a sweep's grid: each flight in a worker process of its own (a fresh process state,
``max_tasks_per_child=1``), quiet (no live status, its output discarded), its log in the sweep's
folder; the rows as they finish, for the progress line and for a Ctrl-C that keeps them.
"""

from __future__ import annotations

import asyncio
import contextlib
import multiprocessing
import os
import signal
from collections.abc import Callable, Iterator, Sequence
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from dataclasses import dataclass
from pathlib import Path

from fleetctl.analysis.metrics import summarize
from fleetctl.control.step import Goal
from fleetctl.flight.exit_codes import ExitCode
from fleetctl.flight.run import Screen, SimFlight, fly_sim
from fleetctl.flightlog import FlightLogError, read_flight_log
from fleetctl.sweep.aggregate import FlightRow, metric_values
from fleetctl.sweep.grid import SweepCell

__all__ = ["FlightJob", "SweepRun", "fly_cell", "fly_grid", "sweep_jobs"]


@dataclass(frozen=True, slots=True)
class FlightJob:
    """One flight to fly: the grid's cell, the goal, the mission's length, the log's path."""

    cell: SweepCell
    goal: Goal
    duration_s: float
    log_path: Path


@dataclass(frozen=True, slots=True)
class SweepRun:
    """How to fly the jobs: ``jobs`` worker processes; ``on_row`` after each flight."""

    jobs: int
    on_row: Callable[[FlightRow], None]


def sweep_jobs(cells: Sequence[SweepCell], goal: Goal, duration_s: float, out: Path) -> list[FlightJob]:
    return [FlightJob(cell, goal, duration_s, out / f"{cell.name}.jsonl") for cell in cells]


def _last_warning(path: Path) -> str:
    """The flight log's last event of level warning or worse: why a flight did not end as planned."""
    with contextlib.suppress(FlightLogError):
        for event in reversed(read_flight_log(path).events):
            if event.get("level") in ("warning", "error", "critical"):
                return str(event.get("text", ""))
    return ""


def _failure(code: int, path: Path) -> str:
    if code == ExitCode.PLANNED:
        return ""
    why = _last_warning(path)
    return f"exit {code} ({ExitCode(code).name.lower()})" + (f": {why}" if why else "")


def _values(cell: SweepCell) -> dict[str, object]:
    """The cell's ``--set`` values by key (``track.law``), the CSV's setting columns."""
    return {f"{a.section}.{a.key}": a.value for a in cell.setting.assignments}


def fly_cell(job: FlightJob) -> FlightRow:
    """Fly ``job`` in this process, its output discarded: its row, failed with the reason when the
    flight raised, exited non-zero or left no mission to summarize."""
    cell = job.cell
    flight = SimFlight(job.goal, job.duration_s, job.log_path, scenario=cell.scenario, start=cell.start,
                       seed=cell.seed)
    row = {"setting": cell.setting.name, "values": _values(cell), "scenario": str(cell.scenario),
           "start": str(cell.start), "seed": cell.seed, "log": str(job.log_path)}
    with open(os.devnull, "w") as quiet, contextlib.redirect_stdout(quiet), contextlib.redirect_stderr(quiet):
        try:
            code = asyncio.run(fly_sim(cell.setting.config, flight, Screen(status=False)))
        except Exception as exc:  # any failure of one flight is its row's, the sweep goes on
            return FlightRow(**row, exit_code=None, metrics={}, failed=f"{type(exc).__name__}: {exc}")
    try:
        metrics = metric_values(summarize(read_flight_log(job.log_path)))
    except (ValueError, FlightLogError) as exc:
        return FlightRow(**row, exit_code=code, metrics={}, failed=_failure(code, job.log_path) or str(exc))
    return FlightRow(**row, exit_code=code, metrics=metrics, failed=_failure(code, job.log_path))


def _worker_start() -> None:
    """A worker leaves Ctrl-C to the sweep: a flight in the air still ends on it (run_mission's
    own handler), but no worker dies with a traceback between flights."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)


@contextlib.contextmanager
def _pool(jobs: int) -> Iterator[ProcessPoolExecutor]:
    context = multiprocessing.get_context("forkserver")
    context.set_forkserver_preload(["fleetctl.sweep.runner"])  # each worker forks with the imports done
    pool = ProcessPoolExecutor(jobs, mp_context=context, initializer=_worker_start, max_tasks_per_child=1)
    try:
        yield pool
    finally:
        pool.shutdown(wait=True, cancel_futures=True)


def fly_grid(jobs: Sequence[FlightJob], run: SweepRun) -> list[FlightRow]:
    """Fly every job, ``run.jobs`` at a time, rows in the grid's order; a KeyboardInterrupt stops
    the sweep (flights in the air end as interrupted, unstarted ones are cancelled) and is raised
    again with the finished rows on it (``exc.rows``)."""
    finished: dict[int, FlightRow] = {}
    with _pool(run.jobs) as pool:
        pending: dict[Future[FlightRow], int] = {pool.submit(fly_cell, job): i for i, job in enumerate(jobs)}
        try:
            while pending:
                done, _ = wait(pending, return_when=FIRST_COMPLETED)
                for future in done:
                    index = pending.pop(future)
                    finished[index] = _row_of(future, jobs[index])
                    run.on_row(finished[index])
        except KeyboardInterrupt as exc:
            for future in pending:
                future.cancel()
            exc.rows = [finished[i] for i in sorted(finished)]  # type: ignore[attr-defined]
            raise
    return [finished[i] for i in sorted(finished)]


def _row_of(future: Future[FlightRow], job: FlightJob) -> FlightRow:
    """The worker's row, or a failed row when the worker itself died (killed, out of memory)."""
    try:
        return future.result()
    except Exception as exc:  # the process, not the flight: BrokenProcessPool and the like
        cell = job.cell
        return FlightRow(setting=cell.setting.name, values=_values(cell), scenario=str(cell.scenario),
                         start=str(cell.start), seed=cell.seed, log=str(job.log_path), exit_code=None, metrics={},
                         failed=f"worker: {type(exc).__name__}: {exc}")
