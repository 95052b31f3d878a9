"""How long ``fleetctl sweep`` takes: 2 tracking laws x 4 scenarios x 10 seeds of 60 s flights.

    python -m bench sweep [--seeds 1-10] [--duration 60] [--jobs N]

Runs the command as a user does (``python -m fleetctl sweep``, a process of its own, every flight
in a worker process), into a temporary folder, and prints the wall time, flights per minute and
simulated mission seconds per wall second over the sweep; the target is under 2 minutes on a
2-core machine. Also reports the flights that failed, from the sweep's CSV.
"""

from __future__ import annotations

import argparse
import csv
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from bench.common import Section, markdown_table
from fleetctl.sweep.grid import parse_seeds

LAWS = "track.law=thesis,feedforward"
SCENARIOS = "line,broken,random,circle"
TARGET_S = 120.0
REPO = Path(__file__).resolve().parent.parent


def _command(args: argparse.Namespace, out: Path) -> list[str]:
    return [sys.executable, "-m", "fleetctl", "sweep", "--set", LAWS, "--scenario", SCENARIOS,
            "--seeds", args.seeds, "--duration", f"{args.duration:g}", "--jobs", str(args.jobs),
            "--out", str(out / "logs"), "--csv", str(out / "rows.csv")]


def run(args: argparse.Namespace) -> Section:
    flights = 2 * len(SCENARIOS.split(",")) * len(parse_seeds(args.seeds))
    with tempfile.TemporaryDirectory() as tmp:
        command = _command(args, Path(tmp))
        load_before = os.getloadavg()[0]
        t0 = time.monotonic()
        done = subprocess.run(command, cwd=REPO, capture_output=True, text=True,
                              env={**os.environ, "PYTHONPATH": str(REPO)})
        wall_s = time.monotonic() - t0
        load_after = os.getloadavg()[0]
        rows = list(csv.DictReader((Path(tmp) / "rows.csv").open())) if (Path(tmp) / "rows.csv").exists() else []
    failed = sum(1 for r in rows if r["failed"])
    table = markdown_table(
        ["flights", "jobs", "mission s each", "wall s", "flights per min", "mission s per wall s", "failed",
         f"under {TARGET_S:g} s"],
        [[str(flights), str(args.jobs), f"{args.duration:g}", f"{wall_s:.1f}", f"{flights / wall_s * 60:.1f}",
          f"{flights * args.duration / wall_s:.1f}", str(failed), "yes" if wall_s < TARGET_S else "no"]],
    )
    shown = " ".join(c if " " not in c else repr(c) for c in command[1:])
    notes = [f"exit code {done.returncode}; {len(rows)} rows in the CSV",
             f"1-minute load average {load_before:.1f} before, {load_after:.1f} after (the sweep itself adds "
             f"{args.jobs}: more means other work shared the cores)",
             f"the sweep as run: `python {shown.replace(tmp, 'TMP')}`"]
    data = {"wall_s": wall_s, "flights": flights, "failed": failed, "exit_code": done.returncode}
    return Section("fleetctl sweep (2 laws x 4 scenarios x seeds)", "python -m bench sweep", table, notes, data)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--seeds", default="1-10", help="the sweep's --seeds")
    parser.add_argument("--duration", type=float, default=60.0, help="mission seconds per flight")
    parser.add_argument("--jobs", type=int, default=os.cpu_count() or 1, help="flights at once")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    add_arguments(parser)
    print(run(parser.parse_args()).markdown())


if __name__ == "__main__":
    main()
