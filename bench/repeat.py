"""The same flight again and again: does fleetctl ever crash? (ten N = 32 runs in a row)

    python -m bench repeat [--n 32] [--runs 10] [--duration 10]

Each run is ``python -m bench realpath``'s flight (``fleetctl hover`` against the emulated fleet,
loopback ports of its own, ``params apply`` first, end action hold), a short mission. A run passes
when every vehicle armed and flew the mission (mission ticks in the log), 20 Hz held with
``holds_20hz``'s rule relaxed to late p99 < 10 ms (the issue's rule at N = 32 and 64), and
fleetctl exited 0; a native crash shows as a negative exit code (the signal) with its last words.
"""

from __future__ import annotations

import argparse
import sys
import tempfile
from pathlib import Path

from bench.common import Section, fmt, markdown_table
from bench.flight_result import Flight
from bench.realpath import fly

LATE_P99_LIMIT_MS = 10.0


def passed(f: Flight) -> bool:
    return (f.exit_code == 0 and f.mission_ticks > 0 and f.tick_rate_hz >= 19.9 and f.missed_ticks == 0
            and f.late_p99_ms < LATE_P99_LIMIT_MS)


def why_failed(f: Flight) -> str:
    """What broke the rule of :func:`passed` (the flight's own error first)."""
    if f.died or f.error:
        return f.died or f.error
    if f.exit_code != 0:
        return f"exit code {f.exit_code}"
    if f.mission_ticks == 0:
        return "no mission tick"
    if f.missed_ticks:
        return f"{f.missed_ticks} missed tick{'s' if f.missed_ticks > 1 else ''} (late max {f.late_max_ms:.1f} ms)"
    if f.tick_rate_hz < 19.9:
        return f"{f.tick_rate_hz:.2f} Hz"
    return f"late p99 {f.late_p99_ms:.2f} ms"


def run(args: argparse.Namespace) -> Section:
    flights: list[Flight] = []
    with tempfile.TemporaryDirectory(prefix="bench-repeat-") as tmp:
        for k in range(1, args.runs + 1):
            directory = Path(tmp) / f"run{k}"
            directory.mkdir()
            f = fly(args.n, args.duration, directory)
            flights.append(f)
            print(f"repeat: N={args.n} run {k}/{args.runs}: exit {f.exit_code}, {f.tick_rate_hz:.2f} Hz, "
                  f"late p99 {f.late_p99_ms:.2f} ms, {'pass' if passed(f) else 'FAIL: ' + why_failed(f)} "
                  f"({f.wall_s:.0f} s)", file=sys.stderr, flush=True)
    rows = [[str(k), str(f.exit_code), fmt(f.tick_rate_hz, 2), f"{fmt(f.late_p99_ms, 2)} / {fmt(f.late_max_ms, 2)}",
             str(f.missed_ticks), fmt(f.cpu_per_s, 3), str(f.threads), "pass" if passed(f) else
             f"**fail**: {why_failed(f)}"] for k, f in enumerate(flights, start=1)]
    crashes = sum(1 for f in flights if f.exit_code < 0)
    body = (
        f"`fleetctl hover` against the emulated fleet, N = {args.n}, {args.runs} runs in a row, mission "
        f"{args.duration:g} s each (plus connect and climb), end action hold. A run passes when fleetctl exits 0 "
        f"after a mission at 20 Hz (no missed tick, late p99 < {LATE_P99_LIMIT_MS:g} ms). "
        f"**{sum(passed(f) for f in flights)} of {args.runs} passed; {crashes} crashed.**\n\n"
        + markdown_table(["run", "exit code", "tick rate Hz", "late p99 / max ms", "missed ticks",
                          "fleetctl CPU s/s", "threads", "result"], rows, left=1)
    )
    return Section(f"Repeated flights: N = {args.n}, {args.runs} in a row", "python -m bench repeat", body, [],
                   {"flights": flights, "n": args.n, "passed": sum(passed(f) for f in flights), "crashes": crashes})


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--n", type=int, default=32, help="fleet size")
    parser.add_argument("--runs", type=int, default=10, help="flights in a row")
    parser.add_argument("--duration", type=float, default=10.0, help="mission seconds per flight")
