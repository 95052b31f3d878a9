"""``python -m bench chaos``: random fault campaigns. Each seed draws a mission and 1-3 faults
(``bench/chaos_schedule.py``), flies them, and judges the flight (``bench/chaos_invariants.py``).

    python -m bench chaos --runs 200 [--seed 1] [--jobs 2] [--backend sim|emulator] [--write]
    python -m bench chaos --replay SEED [--backend sim|emulator]   # one seed: its faults, violations, log

Prints the runs, the faults by kind, the violations by invariant with their seeds, and one line
per violation with the command that replays it; ``--write`` also puts the table into
``bench/RESULTS.md`` (its ``chaos-<backend>`` block). ``--backend sim`` flies the lockstep
simulator in ``--jobs`` processes (a 30 s flight in about 1 s); ``emulator`` flies ``fleetctl``
through mavsdk against an emulator process of its own per run, in real time (``bench/chaos_emulated.py``).
The px4 backend is not built.
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import time
from collections import Counter
from multiprocessing import get_context
from pathlib import Path

from bench.chaos_schedule import Backend, ChaosRun, draw_run
from bench.chaos_sim import RunResult
from bench.common import Section, markdown_table
from bench.results_blocks import write_block

__all__ = ["add_arguments", "fly_one", "main", "run"]

RESULTS = Path(__file__).resolve().parent / "RESULTS.md"
TITLE = "Chaos: random fault campaigns"


def replay_command(seed: int, backend: Backend) -> str:
    extra = "" if backend is Backend.SIM else f" --backend {backend}"
    return f"python -m bench chaos --replay {seed}{extra}"


def fly_one(seed: int, backend: Backend, log_dir: Path) -> RunResult:
    """Draw and fly one seed on ``backend``."""
    run = draw_run(seed, backend)
    if backend is Backend.SIM:
        from bench.chaos_sim import fly_sim_run

        return fly_sim_run(run, log_dir)
    if backend is Backend.EMULATOR:
        from bench.chaos_emulated import fly_emulated_run

        return fly_emulated_run(run, log_dir)
    raise SystemExit(f"--backend {backend}: not built (sim and emulator are)")


def _fly_task(task: tuple[int, Backend, Path]) -> RunResult:
    return fly_one(*task)


def campaign(seeds: list[int], backend: Backend, jobs: int, log_dir: Path) -> list[RunResult]:
    results: list[RunResult] = []
    # a fresh process every few runs: each flight freezes its objects (gc.freeze in mission.py)
    with get_context("spawn").Pool(jobs, maxtasksperchild=20) as pool:
        tasks = [(seed, backend, log_dir) for seed in seeds]
        for k, result in enumerate(pool.imap(_fly_task, tasks), 1):
            results.append(result)
            mark = "ok" if not result.violations and not result.error else f"{len(result.violations)} violations"
            print(f"[{k}/{len(seeds)}] seed {result.run.seed}: {result.end_reason} exit {result.exit_code}: {mark}",
                  file=sys.stderr, flush=True)
    return results


def revision() -> str:
    """The fleetctl flown: its commit, and whether fleetctl/ had uncommitted changes
    (``$FLEETCTL_REVISION`` where there is no git, e.g. a snapshot of the tree)."""
    if os.environ.get("FLEETCTL_REVISION"):
        return os.environ["FLEETCTL_REVISION"]
    root = Path(__file__).resolve().parent.parent
    try:
        head = subprocess.run(["git", "-C", str(root), "rev-parse", "--short", "HEAD"], capture_output=True,
                              text=True, check=True).stdout.strip()
        dirty = subprocess.run(["git", "-C", str(root), "status", "--porcelain", "--", "fleetctl"],
                               capture_output=True, text=True, check=True).stdout.strip()
    except (OSError, subprocess.CalledProcessError):
        return "unknown"
    return head + (" with uncommitted changes in fleetctl/" if dirty else "")


def section(results: list[RunResult], backend: Backend, command: str, elapsed_s: float) -> Section:
    faults = Counter(str(f.kind) for r in results for f in r.run.schedule.faults)
    by_inv: dict[str, list[int]] = {}
    for r in results:
        for v in r.violations:
            by_inv.setdefault(str(v.invariant), []).append(r.run.seed)
        if r.error:
            by_inv.setdefault("fleetctl raised", []).append(r.run.seed)
    clean = sum(1 for r in results if not r.violations and not r.error)
    body = [f"{len(results)} runs on `{backend}` in {elapsed_s:.0f} s, {clean} without a violation "
            f"(fleetctl at {revision()}).", ""]
    untold = Counter(v.fault for r in results for v in r.violations if v.fault)
    kinds = [[k, str(n), str(untold.get(k, 0))] for k, n in sorted(faults.items())]
    body.append(markdown_table(["fault", "drawn", "not told in time"], kinds, left=1))
    body.append("")
    rows = [[inv, str(len(seeds)), " ".join(str(s) for s in sorted(set(seeds)))]
            for inv, seeds in sorted(by_inv.items())]
    body.append(markdown_table(["invariant violated", "violations", "seeds"], rows or [["none", "0", ""]], left=1))
    body.append("")
    lines = []
    for r in results:
        items = [str(v) for v in r.violations] + ([f"fleetctl raised: {r.error}"] if r.error else [])
        for item in items:
            lines.append([str(r.run.seed), r.run.describe(), item, f"`{replay_command(r.run.seed, backend)}`"])
    if lines:
        body.append(markdown_table(["seed", "run", "violation", "replay"], lines, left=4))
    return Section(f"{TITLE} ({backend})", command, "\n".join(body))


def replay(seed: int, backend: Backend, log_dir: Path) -> int:
    result = fly_one(seed, backend, log_dir)
    run: ChaosRun = result.run
    print(f"seed {seed} on {backend}: {run.describe()}")
    for f in run.schedule.faults:
        print(f"  fault {f.as_dict()}")
    print(f"  end: {result.end_reason}, exit {result.exit_code}; flight log {result.log_path}")
    for v in result.violations:
        print(f"  VIOLATION {v}")
    if result.error:
        print(f"  fleetctl raised: {result.error}")
    return 1 if result.violations or result.error else 0


def run(args: argparse.Namespace) -> Section:
    backend = Backend(args.backend)
    seeds = list(range(args.seed, args.seed + args.runs))
    args.log_dir.mkdir(parents=True, exist_ok=True)
    t0 = time.monotonic()
    results = campaign(seeds, backend, args.jobs, args.log_dir)
    command = f"python -m bench chaos --runs {args.runs} --seed {args.seed} --backend {backend} --jobs {args.jobs}"
    sec = section(results, backend, command, time.monotonic() - t0)
    if args.write:
        block = f"<!-- chaos-{backend}: {command} -->\n{sec.markdown()}\n<!-- /chaos-{backend} -->\n"
        write_block(RESULTS, block)
        print(f"wrote the chaos-{backend} block of {RESULTS}", file=sys.stderr)
    return sec


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--runs", type=int, default=50, help="how many seeds")
    parser.add_argument("--seed", type=int, default=1, help="the first seed (seeds SEED .. SEED+RUNS-1)")
    parser.add_argument("--jobs", type=int, default=2, help="flights at once (processes)")
    parser.add_argument("--backend", choices=[b.value for b in Backend if b is not Backend.PX4], default="sim")
    parser.add_argument("--write", action="store_true", help="put the table into bench/RESULTS.md")
    parser.add_argument("--replay", type=int, default=None, metavar="SEED", help="fly one seed and explain it")
    parser.add_argument("--log-dir", type=Path, default=Path("flights/chaos"), help="where the flight logs go")


def main(args: argparse.Namespace) -> int:
    if args.replay is not None:
        args.log_dir.mkdir(parents=True, exist_ok=True)
        return replay(args.replay, Backend(args.backend), args.log_dir)
    print(run(args).markdown())
    return 0
