"""Does the simulator still fly the same flights? Fixed-seed lockstep flights, their logs compared.

    python -m bench.sim_logs --out DIR                  fly every flight of FLIGHTS, keep its log in DIR
    python -m bench.sim_logs --out DIR2 --against DIR   fly them again and compare each log with DIR's

Each flight is the CLI itself (``python -m fleetctl ... --sim --seed S --log FILE``) run with the
``fleetctl`` package beside this ``bench/`` folder, so the same command run from a second checkout
(``git worktree add`` of an older commit) records that tree's logs. A speed-up of the simulator,
the laws or the log must leave them unchanged in content: every line the same, field for field,
except what measures the wall clock (the header's ``started``, a tick's ``loop`` timing), which no
two runs share. A field that differs is printed with its line and path, at most a few a flight.
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import orjson

ROOT = Path(__file__).resolve().parents[1]

MANY = ("--config", "configs/sim-many.toml")  # 16 vehicles, the lattice law (the potential keeps no spacing at 16)
FLIGHTS: dict[str, tuple[str, ...]] = {
    **{f"track-{s}-n4": ("track", "--scenario", s, "--duration", "60") for s in ("line", "broken", "circle", "random")},
    **{f"track-{s}-n16": ("track", "--scenario", s, "--duration", "30", *MANY)
       for s in ("line", "broken", "circle", "random")},
    "hover-far-n4": ("hover", "--start", "far", "--duration", "40"),
    "hover-far-n16": ("hover", "--start", "far", "--duration", "30", *MANY),
    "goto-n4": ("goto", "45.0631", "7.6625", "--duration", "120"),
    "goto-n16": ("goto", "45.0631", "7.6625", "--duration", "120", *MANY),
}
SEED = "3"
WALL_CLOCK = {("header", "started"), ("tick", "loop")}  # what measures the wall clock, not the flight
MAX_SHOWN = 5


def fly(name: str, out: Path) -> tuple[Path, float]:
    path = out / f"{name}.jsonl"
    path.unlink(missing_ok=True)
    args = [sys.executable, "-m", "fleetctl", *FLIGHTS[name], "--sim", "--seed", SEED, "--log", str(path),
            "--no-status", "--yes"]
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    start = time.perf_counter()
    done = subprocess.run(args, env=env, cwd=ROOT, capture_output=True, text=True, check=False)
    if not path.exists():
        raise SystemExit(f"{name}: no flight log (exit {done.returncode}): {done.stderr.strip()[-400:]}")
    return path, time.perf_counter() - start


def content(line: bytes) -> dict[str, Any]:
    record = orjson.loads(line)
    for kind, key in WALL_CLOCK:
        if record.get("type") == kind:
            record.pop(key, None)
    return record


def differences(a: Any, b: Any, where: str = "") -> list[str]:
    """Where ``a`` and ``b`` differ, as ``path: a != b``, walking dicts and lists."""
    if isinstance(a, dict) and isinstance(b, dict):
        out = [f"{where}.{k}: missing on one side" for k in sorted(set(a) ^ set(b))]
        for k in a.keys() & b.keys():
            out += differences(a[k], b[k], f"{where}.{k}")
        return out
    if isinstance(a, list) and isinstance(b, list) and len(a) == len(b):
        return [d for i, (x, y) in enumerate(zip(a, b, strict=True)) for d in differences(x, y, f"{where}[{i}]")]
    return [] if a == b and type(a) is type(b) else [f"{where}: {a!r} != {b!r}"]


def compare(before: Path, after: Path) -> list[str]:
    """Every difference of content between two flight logs, ``line N path: ...``."""
    old, new = before.read_bytes().splitlines(), after.read_bytes().splitlines()
    out = [] if len(old) == len(new) else [f"{len(old)} lines before, {len(new)} after"]
    for number, (x, y) in enumerate(zip(old, new, strict=False), start=1):
        if x != y:
            out += [f"line {number} {d}" for d in differences(content(x), content(y))]
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, required=True, help="folder for this run's logs")
    parser.add_argument("--against", type=Path, help="a folder of logs to compare with, from an earlier run")
    parser.add_argument("--only", help="comma-separated flight names (default: all)")
    args = parser.parse_args()
    args.out.mkdir(parents=True, exist_ok=True)
    names = args.only.split(",") if args.only else list(FLIGHTS)
    failed = 0
    for name in names:
        path, wall = fly(name, args.out)
        lines = len(path.read_bytes().splitlines())
        verdict = ""
        if args.against is not None:
            diffs = compare(args.against / path.name, path)
            failed += bool(diffs)
            verdict = "same content" if not diffs else f"{len(diffs)} differences"
            for d in diffs[:MAX_SHOWN]:
                print(f"    {d}")
        print(f"{name}: {lines} lines, {wall:.1f} s wall {verdict}", flush=True)
    if failed:
        raise SystemExit(f"{failed} of {len(names)} flights differ")


if __name__ == "__main__":
    main()
