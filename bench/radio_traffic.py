"""What each vehicle's link carried during a flight's mission, from the radio's tally
(``fleetctl.sim.radio.traffic``, written by ``bench/radio_proc.py``) cut to the mission phase of the
flight's log (its header's ``started`` plus the first and last ``mission`` tick's ``t``).

    python -m bench.radio_traffic DIR NAME [--json OUT]   # e.g. a `python -m bench radio --keep DIR` flight, loopback-1

prints, per direction, each MAVLink message's rate and wire size averaged over the vehicles, and each
vehicle's bytes a second: the measurement ``fleetctl/preflight/radio_demand.py`` is held to
(``--json``: the same as ``bench/data/radio_traffic_px4.json``, which tests/test_radio_demand.py reads).
"""

from __future__ import annotations

import argparse
import json
import sys
from dataclasses import dataclass
from datetime import datetime
from pathlib import Path

from pymavlink.dialects.v20 import all as mavlink2

from bench.px4_fleet import log_records
from fleetctl.sim.radio import Traffic

__all__ = ["MessageRate", "link_rates", "main", "message_rates", "mission_window", "traffic_of"]

SETTLE_S = 2.0  # the mission's first seconds left out: the streams fleetctl asked for are running by then


@dataclass(frozen=True)
class MessageRate:
    name: str
    hz: float  # per vehicle
    frame_b: float  # mean bytes on the wire per frame
    b_s: float  # per vehicle


def mission_window(log: Path) -> tuple[float, float] | None:
    """The wall-clock (Unix) seconds the flight's mission phase spans, its first ``SETTLE_S`` left out."""
    records = log_records(log)
    header = next((r for r in records if r.get("type") == "header"), None)
    ticks = [r["t"] for r in records if r.get("type") == "tick" and r.get("phase") == "mission"]
    if header is None or len(ticks) < 2:
        return None
    started = datetime.fromisoformat(header["started"]).timestamp()
    return started + ticks[0] + SETTLE_S, started + ticks[-1]


def traffic_of(counts: Path) -> dict[str, dict[str, Traffic]]:
    """vehicle -> direction ('down', 'up') -> its :class:`Traffic`."""
    data = json.loads(counts.read_text()).get("traffic", {})
    return {name: {d: Traffic.from_json(t) for d, t in both.items()} for name, both in data.items()}


def link_rates(counts: Path, window: tuple[float, float]) -> dict[str, tuple[float, float]]:
    """vehicle -> (down, up) bytes a second over ``window``."""
    return {name: (both["down"].bytes_per_s(*window), both["up"].bytes_per_s(*window))
            for name, both in traffic_of(counts).items()}


def _name(msgid: int) -> str:
    cls = mavlink2.mavlink_map.get(msgid)
    return cls.msgname if cls is not None else f"id {msgid}"


def message_rates(counts: Path, window: tuple[float, float], direction: str) -> list[MessageRate]:
    """Each message's rate and size in ``direction``, averaged over the vehicles, largest share first."""
    traffic = traffic_of(counts)
    seconds = int(window[1]) - int(window[0])
    totals: dict[int, list[int]] = {}
    for both in traffic.values():
        for msgid, (frames, size) in both[direction].window(*window).items():
            tally = totals.setdefault(msgid, [0, 0])
            tally[0] += frames
            tally[1] += size
    n = max(1, len(traffic)) * max(1, seconds)
    rates = [MessageRate(_name(m), f / n, b / f, b / n) for m, (f, b) in totals.items() if f]
    return sorted(rates, key=lambda r: -r.b_s)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("directory", type=Path)
    parser.add_argument("name", help="the flight's name: its NAME.jsonl and NAME.radio.json")
    parser.add_argument("--json", type=Path, default=None, help="also write the rates here")
    parser.add_argument("--commit", default="", help="the commit it was flown at, for --json")
    args = parser.parse_args(argv)
    log, counts = args.directory / f"{args.name}.jsonl", args.directory / f"{args.name}.radio.json"
    window = mission_window(log) if log.exists() else None
    if window is None or not counts.exists():
        print(f"{log}: no mission phase (or no {counts.name}) to measure", file=sys.stderr)
        return 2
    print(f"{args.name}: mission from {window[0]:.0f} to {window[1]:.0f} (Unix s), {window[1] - window[0]:.0f} s")
    for direction in ("down", "up"):
        rates = message_rates(counts, window, direction)
        print(f"\n{direction}: message | Hz | bytes a frame | B/s (per vehicle)")
        for r in rates:
            print(f"  {r.name} | {r.hz:.1f} | {r.frame_b:.1f} | {r.b_s:.0f}")
        print(f"  all | {sum(r.hz for r in rates):.1f} | | {sum(r.b_s for r in rates):.0f}")
    per_vehicle = link_rates(counts, window)
    print("\nper vehicle (down / up B/s): " + ", ".join(
        f"{name}: {down:.0f} / {up:.0f}" for name, (down, up) in per_vehicle.items()))
    if args.json:
        rates = {d: {r.name: [round(r.hz, 2), round(r.frame_b, 1)] for r in message_rates(counts, window, d)}
                 for d in ("down", "up")}
        args.json.write_text(json.dumps({
            "flight": args.name, "commit": args.commit, "mission_s": round(window[1] - window[0]),
            "per_vehicle_b_s": {n: [round(d), round(u)] for n, (d, u) in per_vehicle.items()}, **rates,
        }, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
