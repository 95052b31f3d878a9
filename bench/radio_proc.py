"""The radio side of ``python -m bench radio``: fleetctl's simulated radio in a process of its own.

    python -m bench.radio_proc --fleet F --spec SPEC --offset K --out counts.json

Relays each vehicle of fleet file F (``fleetctl.sim.radio.run_radio``: PX4 keeps sending to F's
udpin port, fleetctl listens K ports above it). Prints ``ready`` once it listens; on SIGTERM /
SIGINT it stops and writes what it did per vehicle and direction to ``--out`` (JSON): its counts, and the
MAVLink frames offered each wall-clock second by message id (``fleetctl.sim.radio.traffic``).
"""

from __future__ import annotations

import argparse
import asyncio
import json
import signal
import sys
from dataclasses import asdict
from pathlib import Path

from fleetctl.sim.radio import Direction, fleet_routes, parse_radio_spec, run_radio


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--fleet", type=Path, required=True)
    parser.add_argument("--spec", required=True)
    parser.add_argument("--offset", type=int, default=10000)
    parser.add_argument("--out", type=Path, required=True)
    args = parser.parse_args(argv)
    spec = parse_radio_spec(args.spec)
    routes = fleet_routes(args.fleet.read_text(), args.offset)

    async def relay() -> None:
        stop = asyncio.Event()
        loop = asyncio.get_running_loop()
        for sig in (signal.SIGTERM, signal.SIGINT):
            loop.add_signal_handler(sig, stop.set)
        said = {"first": True}

        def say(text: str) -> None:
            if said.pop("first", False):
                print("ready", flush=True)
            print(text, file=sys.stderr, flush=True)

        done = await run_radio(spec, routes, say=say, stop=stop)
        counts = {r.name: {d.value: asdict(done.counts(r.name, d)) for d in Direction} for r in done.routes}
        traffic = {r.name: {d.value: done.traffic[(r.name, d)].to_json() for d in Direction} for r in done.routes}
        args.out.write_text(json.dumps({"spec": spec.text(), "counts": counts, "traffic": traffic}, indent=1))

    asyncio.run(relay())
    return 0


if __name__ == "__main__":
    sys.exit(main())
