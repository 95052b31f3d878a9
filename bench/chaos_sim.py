"""One chaos run in the built-in simulator: the run's faults put on the World, the mission flown
by fleetctl's own ``run_mission`` (what ``fleetctl hover|goto|track --sim --json`` runs), and the
flight judged by ``bench/chaos_invariants.py``.

The simulator is lockstep, so a run is deterministic: the same seed flies the same flight.
"""

from __future__ import annotations

import asyncio
import contextlib
import io
import math
from pathlib import Path
from typing import Any

import numpy as np

from bench.chaos_invariants import Limits, RunRecord, judged_kinds, violations
from bench.chaos_result import RunResult, unflown_result
from bench.chaos_schedule import ChaosRun
from fleetctl.config import default_config
from fleetctl.control.step import Goal
from fleetctl.flightlog import FlightLog, read_flight_log
from fleetctl.sim.faults import Fault, WorldFaults

__all__ = ["RunResult", "fly_sim_run", "record_from_log"]


def record_from_log(log: FlightLog, outcome: dict[str, Any], faults: list[tuple[Fault, float | None]]) -> RunRecord:
    """The run as the invariants read it, from a simulator log (its ticks carry the truth)."""
    ticks = [t for t in log.ticks if t.get("truth")]
    ids = list(log.header["vehicles"])
    ned = np.array([[[v["n"], v["e"], v["d"]] for v in t["truth"]["vehicles"]] for t in ticks], float)
    return RunRecord(
        ids=ids,
        mode=log.header["mode"],
        t_s=np.array([t["t"] for t in ticks], float),
        ned_m=ned.reshape(len(ticks), len(ids), 3),
        phase=[t.get("phase", "") for t in ticks],
        events=log.events,
        outcome=outcome,
        limits=Limits.from_config(log.header["config"]),
        faults=faults,
        fallbacks=[(t["t"], t.get("gnss_fallback") or []) for t in ticks],
    )


def fly_sim_run(run: ChaosRun, log_dir: Path) -> RunResult:
    """Fly ``run`` in the simulator, its log in ``log_dir``; stdout and stderr are swallowed."""
    log_path = log_dir / f"chaos-sim-{run.seed}.jsonl"
    log_path.unlink(missing_ok=True)
    sink = io.StringIO()
    with contextlib.redirect_stdout(sink), contextlib.redirect_stderr(sink):
        try:
            outcome, faults = asyncio.run(_fly(run, log_path))
        except Exception as exc:  # noqa: BLE001 - a crash of fleetctl is what this bench is for
            return RunResult(run, log_path, -1, "crashed", (), error=f"{type(exc).__name__}: {exc}")
    if (unflown := unflown_result(run, log_path, outcome)) is not None:
        return unflown
    record = record_from_log(read_flight_log(log_path), outcome, faults)
    return RunResult(run, log_path, outcome["exit_code"], outcome["end_reason"], tuple(violations(record)),
                     judged=tuple(judged_kinds(record)))


async def _fly(run: ChaosRun, log_path: Path) -> tuple[dict[str, Any], list[tuple[Fault, float | None]]]:
    from fleetctl.drivers.sim import build_sim_fleet
    from fleetctl.flight.plan import FleetHandle, FlightPlan
    from fleetctl.flight.run import Screen, run_mission

    config = default_config()
    fleet = build_sim_fleet(config, run.scenario, "square", run.seed)
    faults = WorldFaults(run.schedule)
    fleet.world.set_faults(faults)
    origin = {"lat": config.sim.origin_lat, "lon": config.sim.origin_lon}
    handle = FleetHandle(fleet.vehicles, fleet.sensors, fleet.clock, "sim", origin=origin, truth=fleet.truth)
    goal = Goal(run.mode, *run.goal) if run.goal else Goal(run.mode)
    header = {"sim": {"scenario": run.scenario, "start": "square", "seed": run.seed, "realtime": False},
              "chaos": run.as_dict()}
    t0 = fleet.clock.now()  # the log's t = 0 (the mission's EventLog starts at once)
    _, outcome = await run_mission(config, handle, FlightPlan(goal, run.duration_s, header=header), log_path,
                                   Screen(as_json=True, status=False), lockstep=True)
    onsets = [(f, faults.onsets_s[k] - t0 if k in faults.onsets_s else None)
              for k, f in enumerate(run.schedule.faults)]
    return outcome, [(f, None if t is None or not math.isfinite(t) else t) for f, t in onsets]
