"""``python -m bench chaos``: random fault campaigns. Each seed draws a mission and 1-3 faults
(``bench/chaos_schedule.py``), flies them, and judges the flight (``bench/chaos_invariants.py``).

    python -m bench chaos --runs 200 [--seed 1] [--jobs 2] [--backend sim|emulator|px4] [--base-instance 4] [--write]
    python -m bench chaos --replay SEED [--backend sim|emulator|px4]   # one seed: its faults, violations, log

Prints the runs, the faults by kind, the violations by invariant with their seeds, and one line
per violation with the command that replays it; ``--write`` also puts the table into
``bench/RESULTS.md`` (its ``chaos-<backend>`` block). ``--backend sim`` flies the lockstep
simulator in ``--jobs`` processes (a 30 s flight in about 1 s); ``emulator`` flies ``fleetctl``
through mavsdk against an emulator process of its own per run, in real time (``bench/chaos_emulated.py``);
``px4`` flies ``fleetctl`` against one fleet of real PX4 SITL booted for the whole campaign, one
run at a time (``bench/chaos_px4.py``; ``--jobs`` must be 1), and stops it by its own handle at
the end, on Ctrl-C or on any error.
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import time
from collections import Counter
from collections.abc import Sequence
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


def fly_one(seed: int, backend: Backend, log_dir: Path, base_instance: int = 4) -> RunResult:
    """Draw and fly one seed on ``backend`` (px4: on instances ``base_instance`` .. + 3)."""
    run = draw_run(seed, backend)
    if backend is Backend.SIM:
        from bench.chaos_sim import fly_sim_run

        return fly_sim_run(run, log_dir)
    if backend is Backend.EMULATOR:
        from bench.chaos_emulated import fly_emulated_run

        return fly_emulated_run(run, log_dir)
    return px4_campaign([seed], log_dir, base_instance=base_instance)[0]


def px4_campaign(seeds: list[int], log_dir: Path, notes: list[str] | None = None, *,
                 base_instance: int = 4) -> list[RunResult]:
    """The seeds flown one by one on one PX4 SITL fleet, stopped by its handle whatever happens;
    how often the fleet was tidied and booted goes to ``notes``."""
    from bench.chaos_px4 import Px4Campaign

    results: list[RunResult] = []
    with Px4Campaign(log_dir / "px4-fleet", base_instance) as px4:
        for k, seed in enumerate(seeds, 1):
            result = px4.fly(draw_run(seed, Backend.PX4), log_dir)
            results.append(result)
            _progress(k, len(seeds), result)
        for note in px4.notes:
            print(f"px4: {note}", file=sys.stderr)
        line = (f"One PX4 SITL fleet (instances {base_instance}-{base_instance + 3}) booted {px4.boots} time(s) for the campaign, "
                f"tidied (land, Hold) before {px4.tidied} of the runs.")
        print(f"px4: {line}", file=sys.stderr)
        if notes is not None:
            notes.append(line)
    return results


def _progress(k: int, n: int, result: RunResult) -> None:
    mark = "ok" if not result.violations and not result.error else f"{len(result.violations)} violations"
    if result.error:
        mark += f" ({result.error})"
    print(f"[{k}/{n}] seed {result.run.seed}: {result.end_reason} exit {result.exit_code}: {mark}",
          file=sys.stderr, flush=True)
    for v in result.violations:
        print(f"    {v}", file=sys.stderr, flush=True)


def _fly_task(task: tuple[int, Backend, Path]) -> RunResult:
    return fly_one(*task)


def campaign(seeds: list[int], backend: Backend, jobs: int, log_dir: Path,
             notes: list[str] | None = None, base_instance: int = 4) -> list[RunResult]:
    if backend is Backend.PX4:
        if jobs != 1:
            raise SystemExit("--backend px4 --jobs: 1 only (one fleet of PX4 SITL flies one run at a time)")
        return px4_campaign(seeds, log_dir, notes, base_instance=base_instance)
    results: list[RunResult] = []
    # a fresh process every few runs: each flight freezes its objects (gc.freeze in mission.py)
    with get_context("spawn").Pool(jobs, maxtasksperchild=20) as pool:
        tasks = [(seed, backend, log_dir) for seed in seeds]
        for k, result in enumerate(pool.imap(_fly_task, tasks), 1):
            results.append(result)
            _progress(k, len(seeds), result)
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


def section(results: list[RunResult], backend: Backend, command: str, elapsed_s: float,
            notes: Sequence[str] = ()) -> Section:
    faults = Counter(str(f.kind) for r in results for f in r.run.schedule.faults)
    faults.update("second_hover" for r in results if r.run.second_hover_s is not None)
    by_inv: dict[str, list[int]] = {}
    for r in results:
        for v in r.violations:
            by_inv.setdefault(str(v.invariant), []).append(r.run.seed)
        if r.error:
            by_inv.setdefault("fleetctl raised", []).append(r.run.seed)
    clean = sum(1 for r in results if not r.violations and not r.error)
    body = [f"{len(results)} runs on `{backend}` in {elapsed_s:.0f} s, {clean} without a violation "
            f"(fleetctl at {revision()}).", *notes, ""]
    untold = Counter(v.fault for r in results for v in r.violations if v.fault)
    # runs, not faults: a run with two faults of a kind judged counts once
    judged = Counter(k for r in results for k in set(r.judged))
    kinds = [[k, str(n), str(judged.get(k, 0)), str(untold.get(k, 0))] for k, n in sorted(faults.items())]
    body.append(markdown_table(["fault", "drawn", "judged in runs", "not told in time"], kinds, left=1))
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


def replay(seed: int, backend: Backend, log_dir: Path, base_instance: int = 4) -> int:
    result = fly_one(seed, backend, log_dir, base_instance)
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
    notes: list[str] = []
    results = campaign(seeds, backend, args.jobs, args.log_dir, notes, args.base_instance)
    command = f"python -m bench chaos --runs {args.runs} --seed {args.seed} --backend {backend} --jobs {args.jobs}"
    if backend is Backend.PX4 and args.base_instance != 4:
        command += f" --base-instance {args.base_instance}"
    sec = section(results, backend, command, time.monotonic() - t0, notes)
    if args.write:
        block = f"<!-- chaos-{backend}: {command} -->\n{sec.markdown()}\n<!-- /chaos-{backend} -->\n"
        write_block(RESULTS, block)
        print(f"wrote the chaos-{backend} block of {RESULTS}", file=sys.stderr)
    return sec


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--runs", type=int, default=50, help="how many seeds")
    parser.add_argument("--seed", type=int, default=1, help="the first seed (seeds SEED .. SEED+RUNS-1)")
    parser.add_argument("--jobs", type=int, default=2, help="flights at once (processes)")
    parser.add_argument("--backend", choices=[b.value for b in Backend], default="sim")
    parser.add_argument("--write", action="store_true", help="put the table into bench/RESULTS.md")
    parser.add_argument("--replay", type=int, default=None, metavar="SEED", help="fly one seed and explain it")
    parser.add_argument("--base-instance", type=int, default=4, metavar="I",
                        help="px4: the fleet's PX4 instances I .. I+3 (default 4; the PX4 tests use 0-3)")
    parser.add_argument("--log-dir", type=Path, default=Path("flights/chaos"), help="where the flight logs go")


def main(args: argparse.Namespace) -> int:
    if args.replay is not None:
        args.log_dir.mkdir(parents=True, exist_ok=True)
        return replay(args.replay, Backend(args.backend), args.log_dir, args.base_instance)
    print(run(args).markdown())
    return 0
