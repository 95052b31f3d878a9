"""A chaos run's result, and what its flight log says before the flight is judged: a flight, a
refusal, or nothing at all. One rule for every backend (``bench/chaos_sim.py``,
``chaos_emulated.py``, ``chaos_px4.py``).

fleetctl writes a flight log for every flight it begins, and one for every flight it refuses before
arming (``fleetctl/flight/refusal.py``): that log's header says ``refused`` and why (``link held``,
``connect failed``, ``preflight failed``, ``not armed``). So a refusal is a log with ``refused`` in
its header, judged as a refusal: exit 1, the outcome ``refused`` with the header's reason. No log
at all is fleetctl's failure or the harness's (a crash before the header, a path it could not
write), a :data:`~bench.chaos_invariants.Invariant.NO_FLIGHT_LOG` violation the table names, never
a refusal.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from bench.chaos_invariants import Invariant, Violation
from bench.chaos_schedule import ChaosRun
from fleetctl.flightlog import FlightLogError, read_flight_log

__all__ = ["RunResult", "outcome_or_result", "unflown_result"]


@dataclass(frozen=True, slots=True)
class RunResult:
    run: ChaosRun
    log_path: Path
    exit_code: int
    end_reason: str
    violations: tuple[Violation, ...]
    error: str = ""  # fleetctl raised: the run's own violation, of the worst kind
    judged: tuple[str, ...] = ()  # the kinds of its faults whose invariant was checked (chaos_invariants.judged_kinds)


def unflown_result(run: ChaosRun, log_path: Path, outcome: dict[str, Any]) -> RunResult | None:
    """The result of a run that flew no flight to judge: its log missing or unreadable (a violation),
    or a refusal (judged as one); None when the log records a flight."""
    code, reason = int(outcome.get("exit_code", -1)), str(outcome.get("end_reason", ""))
    if not log_path.exists():
        said = outcome.get("flight_log")
        detail = f"{log_path} was not written (exit {code}, {reason!r}; the outcome's flight_log: {said})"
        return RunResult(run, log_path, code, reason, (Violation(Invariant.NO_FLIGHT_LOG, math.nan, None, detail),))
    try:
        header = read_flight_log(log_path).header
    except FlightLogError as exc:
        detail = f"{log_path} has no readable header: {exc}"
        return RunResult(run, log_path, code, reason, (Violation(Invariant.NO_FLIGHT_LOG, math.nan, None, detail),))
    if "refused" not in header:
        return None
    found = []
    if code != 1 or outcome.get("refused") is not True or reason != header["refused"]:
        found.append(Violation(Invariant.EXIT_CODE, math.nan, None,
                               f"a refusal ({header['refused']!r} by its log) ended exit {code}, {reason!r}, "
                               f"refused={outcome.get('refused')}"))
    return RunResult(run, log_path, code, reason, tuple(found))


def outcome_or_result(run: ChaosRun, log_path: Path, returncode: int, stdout: str,
                      stderr: str) -> dict[str, Any] | RunResult:
    """fleetctl's ``--json`` outcome (its last stdout line) of a flight to judge, or the run's result
    when there is none to judge: a crash (no outcome), a refusal or a missing log (:func:`unflown_result`)."""
    try:
        outcome = json.loads(stdout.strip().splitlines()[-1])
    except (json.JSONDecodeError, IndexError):
        tail = stderr.strip().splitlines()[-1:] or ["no output"]
        return RunResult(run, log_path, returncode, "crashed", (), error=f"exit {returncode}: {tail[0]}")
    return unflown_result(run, log_path, outcome) or outcome
