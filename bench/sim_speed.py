"""How fast the built-in simulator flies: simulated seconds per wall second.

    python -m bench sim [--duration 30] [--repeats 3]      (also: python -m bench.sim_speed)

Flies the whole ``Mission`` in lockstep (``fleetctl track --sim`` / ``hover --sim`` without
``--realtime``: connect, arm, climb, mission, landing) for every case in ``CASES``, writing the
flight log as the CLI does, and prints the wall time of each flight. Start ``square`` (a regular
polygon of 10 m sides around the body, any N).

N >= 16: with the table 5.1 parameters the potential law packs 16 or more vehicles closer than
the 1 m separation floor (its equilibrium polygon has sides of 3.0 m at N = 16 and 0.76 m at
N = 64; the filled disc it tends to is denser still), so every vehicle would hold within seconds
and the laws would stop running. Those flights are flown with ``[safety] min_separation_m = 0.0002``
and ``separation_floor_m = 0.0001`` (the simulator has no collisions); the table shows the closest
pair, which says what the law itself does.
"""

from __future__ import annotations

import argparse
import asyncio
import statistics
import sys
import tempfile
import time
from dataclasses import dataclass, replace
from pathlib import Path

from bench.common import Section, fmt, machine, markdown_table
from fleetctl.analysis.metrics import summarize
from fleetctl.config import FleetConfig, default_config
from fleetctl.control.step import Goal
from fleetctl.drivers.sim import build_sim_fleet
from fleetctl.flight.mission import FleetHandle, FlightPlan, Mission
from fleetctl.flightlog import FlightLogWriter, read_flight_log


@dataclass(frozen=True)
class Case:
    vehicles: int
    mode: str  # hover | track
    scenario: str  # the body's motion (hover: none)
    repeats: int | None = None  # None: --repeats


CASES = (
    Case(4, "track", "line"),
    Case(16, "track", "line"),
    Case(16, "hover", "hover"),
    Case(64, "track", "line", repeats=1),
    Case(64, "hover", "hover", repeats=1),
)

RELAXED_FROM_N = 16


@dataclass(frozen=True)
class Flight:
    wall_s: float
    cpu_s: float  # this process's CPU time (user + system): what a busy machine's other work does not inflate
    sim_s: float
    mission_s: float
    reason: str
    ticks: int
    min_separation_m: float
    log_mb: float


def bench_config(n: int) -> FleetConfig:
    config = default_config()
    config = replace(config, sim=replace(config.sim, vehicles=n))
    if n >= RELAXED_FROM_N:
        config = replace(config, safety=replace(config.safety, min_separation_m=2e-4, separation_floor_m=1e-4))
    return config


def fly_once(case: Case, duration_s: float, seed: int, directory: Path) -> Flight:
    config = bench_config(case.vehicles)
    fleet = build_sim_fleet(config, case.scenario, "square", seed)
    path = directory / f"n{case.vehicles}-{case.mode}-s{seed}.jsonl"
    start, cpu_start = time.perf_counter(), time.process_time()
    with FlightLogWriter(path) as log:
        handle = FleetHandle(fleet.vehicles, fleet.sensors, fleet.clock, "sim", truth=fleet.truth)
        mission = Mission(handle, config, FlightPlan(Goal(case.mode), duration_s), log)
        result = asyncio.run(mission.run())
    wall, cpu = time.perf_counter() - start, time.process_time() - cpu_start
    summary = summarize(read_flight_log(path))
    return Flight(wall, cpu, fleet.world.t_s, summary.mission_s, result.reason, result.ticks,
                  summary.min_separation_m, path.stat().st_size / 1e6)


def run(args: argparse.Namespace) -> Section:
    columns = ["N", "mode", "flights", "simulated s", "mission s", "wall s (median)", "simulated s per wall s",
               "wall ms per tick", "CPU s (median)", "simulated s per CPU s", "end", "closest pair m", "log MB"]
    rows, data = [], {}
    with tempfile.TemporaryDirectory() as tmp:
        for case in CASES:
            repeats = case.repeats or args.repeats
            flights = [fly_once(case, args.duration, seed, Path(tmp)) for seed in range(1, repeats + 1)]
            wall = statistics.median(f.wall_s for f in flights)
            cpu = statistics.median(f.cpu_s for f in flights)
            sim = statistics.median(f.sim_s for f in flights)
            ticks = statistics.median(f.ticks for f in flights)
            reasons = sorted({f.reason for f in flights})
            data[f"{case.vehicles}-{case.mode}"] = {"speed": sim / wall, "wall_ms_per_tick": 1000 * wall / ticks,
                                                "speed_cpu": sim / cpu}
            rows.append([
                str(case.vehicles), case.mode, str(repeats), fmt(sim, 1),
                fmt(statistics.median(f.mission_s for f in flights), 1), fmt(wall, 2), fmt(sim / wall, 1),
                fmt(1000 * wall / ticks, 2), fmt(cpu, 2), fmt(sim / cpu, 1), ", ".join(reasons),
                fmt(min(f.min_separation_m for f in flights), 2), fmt(max(f.log_mb for f in flights), 1),
            ])
            print(f"sim: N={case.vehicles} {case.mode} done ({wall:.1f} s wall)", file=sys.stderr, flush=True)
    body = (
        f"Lockstep `Mission` flights (what `fleetctl {{track,hover}} --sim` runs), mission {args.duration:g} s "
        "plus climb and landing, start `square`, seeds 1..flights, the flight log written as by the CLI. "
        "`wall ms per tick` includes the World, the simulated sensors and the log; `CPU s` is the process's "
        "CPU time over the same span, which other work on a shared machine inflates far less than the wall time.\n\n"
        + markdown_table(columns, rows, left=2)
    )
    notes = [
        f"N >= {RELAXED_FROM_N} fly with `[safety] min_separation_m = 0.0002`, `separation_floor_m = 0.0001` "
        "(effectively off): with the "
        "default 2 m / 1 m every vehicle holds a few seconds into the mission (the law's equilibrium is denser "
        "than the floor at these N; see the closest pair), and the laws would stop running.",
    ]
    return Section("Simulator speed (lockstep)", "python -m bench sim", body, notes, data)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--duration", type=float, default=30.0, help="mission seconds per flight")
    parser.add_argument("--repeats", type=int, default=3, help="flights per case (N = 64: one)")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    add_arguments(parser)
    args = parser.parse_args()
    info = machine()
    print(f"# simulator speed ({info['CPU']}, Python {info['Python']}, numpy {info['numpy']})\n")
    print(run(args).markdown())


if __name__ == "__main__":
    main()
