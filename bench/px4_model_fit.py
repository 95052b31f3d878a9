"""``python -m bench px4-model-fit LOG [--out FILE]``: identify each vehicle of a flight log as the
simulator's PX4 vehicle (fleetctl/analysis/vehicle_fit.py), print the fitted parameters with the
RMS of the fit, and write them as a ``[sim]`` section (``--out``; default: printed only).

A file that is not a flight log, or a log without a vehicle commanded for MIN_TICKS ticks, is one
line on stderr and exit code 2.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from bench.common import markdown_table
from fleetctl.analysis.vehicle_fit import FIT_COLUMNS, MIN_TICKS, fit_flight, fit_rows, sim_section
from fleetctl.flightlog import FlightLogError, read_flight_log

__all__ = ["add_arguments", "main", "run"]


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("log", type=Path, help="a flight log (flights/*.jsonl)")
    parser.add_argument("--out", type=Path, default=None, help="write the [sim] section to this file")


def run(args: argparse.Namespace) -> int:
    try:
        log = read_flight_log(args.log)
    except FlightLogError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    fits = fit_flight(log)
    if not fits:
        print(f"error: {args.log}: no vehicle was sent commands for {MIN_TICKS} consecutive ticks", file=sys.stderr)
        return 2
    print(markdown_table([c.replace("\n", " ") for c in FIT_COLUMNS], fit_rows(fits), left=1))
    section = sim_section(fits, str(args.log))
    print()
    print(section, end="")
    if args.out is not None:
        args.out.write_text(section, encoding="utf-8")
        print(f"wrote {args.out}", file=sys.stderr)
    return 0


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m bench px4-model-fit", description=__doc__.splitlines()[0])
    add_arguments(parser)
    return run(parser.parse_args(argv))


if __name__ == "__main__":
    sys.exit(main())
