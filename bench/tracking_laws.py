"""The two tracking laws side by side: ``docs/results.md``, between its tracking-laws markers.

    python -m bench.tracking_laws [--seeds 1,2,3] [--duration 60] [--out docs]

Flies every tracking scenario (line, broken, random, circle; ``hover`` has no body) from every
start with ``[track] law = "thesis"`` and ``law = "feedforward"``, default sensors, and from the
``square`` start with ``[sim] uwb_nlos_prob = 0.1`` and with ``uwb_dropout_prob = 0.2``; every
number from the flight log's truth. About 10 minutes on 2 cores for three seeds.
"""

from __future__ import annotations

import argparse
import asyncio
import dataclasses
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from bench.results_blocks import write_block
from fleetctl.analysis.arrays import FlightArrays, flight_arrays, tracking_error_m
from fleetctl.analysis.body_path import BodyPath
from fleetctl.config import FleetConfig, default_config
from fleetctl.control.step import Goal
from fleetctl.drivers.sim import SimFleet, build_sim_fleet
from fleetctl.flight.mission import FleetHandle, FlightPlan, Mission
from fleetctl.flightlog import FlightLog, FlightLogWriter, read_flight_log

ROOT = Path(__file__).resolve().parent.parent
BEGIN, END = "<!-- tracking-laws:begin -->", "<!-- tracking-laws:end -->"
SCENARIOS = ("line", "broken", "random", "circle")
STARTS = ("square", "line", "far")
LAWS = ("thesis", "feedforward")
SENSORS: dict[str, dict[str, Any]] = {
    "default": {},
    "nlos 0.1": {"uwb_nlos_prob": 0.1},
    "dropout 0.2": {"uwb_dropout_prob": 0.2},
}
AFTER_S = 30.0  # the "after the first 30 s" of the mission
STEADY_S = 10.0  # "steady": the last 10 s, as fleetctl report
NOISE_M = 0.001  # "no worse" comparisons closer than this are listed apart: a millimetre is a flight's noise


@dataclass(frozen=True)
class Errors:
    steady_mean_m: float
    rms_after_m: float
    max_after_m: float
    feedforward_pct: float  # mission ticks on which the feed-forward law acted


def config_for(law: str, sensors: dict[str, Any]) -> FleetConfig:
    c = default_config()
    return dataclasses.replace(
        c, track=dataclasses.replace(c.track, law=law), sim=dataclasses.replace(c.sim, **sensors)
    )


def fly(config: FleetConfig, scenario: str, start: str, seed: int, duration_s: float, path: Path) -> Errors:
    """One lockstep flight; the tracking error (swarm centre to body, truth) from its log."""
    fleet = build_sim_fleet(config, scenario, start, seed)
    return fly_fleet(fleet, config, path, scenario=scenario, start=start, seed=seed, duration_s=duration_s)


def fly_fleet(
    fleet: SimFleet, config: FleetConfig, path: Path, *, scenario: str, start: str, seed: int, duration_s: float
) -> Errors:
    """:func:`fly` on a fleet already built from the same arguments (they go into the log's header)."""
    origin = {"lat": config.sim.origin_lat, "lon": config.sim.origin_lon}
    extra = {"sim": {"scenario": scenario, "start": start, "seed": seed, "realtime": False}}
    with FlightLogWriter(path) as log:
        handle = FleetHandle(fleet.vehicles, fleet.sensors, fleet.clock, "sim", origin=origin, truth=fleet.truth)
        asyncio.run(Mission(handle, config, FlightPlan(Goal("track"), duration_s, header=extra), log).run())
    return errors(path)


def errors(path: Path, body: BodyPath | None = None) -> Errors:
    """The flight's tracking errors against the simulator's truth, or ``body``'s path (PX4 SITL's
    tag: ticks it does not cover are left out)."""
    log = read_flight_log(path)
    return errors_of(log, flight_arrays(log, body=body))


def errors_of(log: FlightLog, arr: FlightArrays) -> Errors:
    """:func:`errors` of a log already read, and its arrays (with the body's truth)."""
    t = arr.t_s - arr.t_s[0]
    err = tracking_error_m(arr)
    late, steady = t >= AFTER_S, t >= t[-1] - STEADY_S
    laws = [x.get("track_law") for x in log.ticks if x["phase"] == "mission"]
    return Errors(
        steady_mean_m=float(np.nanmean(err[steady])),
        rms_after_m=float(np.sqrt(np.nanmean(err[late] ** 2))),
        max_after_m=float(np.nanmax(err[late])),
        feedforward_pct=100.0 * float(np.mean([law == "feedforward" for law in laws])),
    )


def cases(seeds: list[int]) -> list[tuple[str, str, str, int]]:
    """(sensors, scenario, start, seed): every scenario and start with default sensors, then the square
    start with the degraded ones."""
    out = [("default", s, st, seed) for s in SCENARIOS for st in STARTS for seed in seeds]
    out += [(sn, s, "square", seed) for sn in SENSORS if sn != "default" for s in SCENARIOS for seed in seeds]
    return out


COLUMNS = [
    "sensors",
    "scenario",
    "start",
    "seed",
    "thesis steady mean m",
    "ff steady mean m",
    "thesis RMS 30 s+ m",
    "ff RMS 30 s+ m",
    "thesis max 30 s+ m",
    "ff max 30 s+ m",
    "ff acted %",
]


def row(case: tuple[str, str, str, int], th: Errors, ff: Errors) -> list[str]:
    sensors, scenario, start, seed = case
    return [
        sensors,
        scenario,
        start,
        str(seed),
        f"{th.steady_mean_m:.3f}",
        f"{ff.steady_mean_m:.3f}",
        f"{th.rms_after_m:.3f}",
        f"{ff.rms_after_m:.3f}",
        f"{th.max_after_m:.3f}",
        f"{ff.max_after_m:.3f}",
        f"{ff.feedforward_pct:.1f}",
    ]


def criteria_checks(results: dict[tuple[str, str, str, int], dict[str, Errors]]) -> list[str]:
    """The tracking criteria on the square start, every seed: one line each, held or not, with the worst case."""

    def by_seed(sensors: str, scenario: str) -> dict[int, dict[str, Errors]]:
        return {seed: r for (sn, s, st, seed), r in results.items() if (sn, s, st) == (sensors, scenario, "square")}

    def over(sensors: str, scenario: str) -> list[dict[str, Errors]]:
        return list(by_seed(sensors, scenario).values())

    lines = []

    def say(text: str, ok: bool) -> None:
        lines.append(f"- {'holds' if ok else '**does not hold**'}: {text}")

    circle = max(r["feedforward"].steady_mean_m for r in over("default", "circle"))
    say(f"circle steady mean < 0.03 m (worst seed {circle:.4f} m)", circle < 0.03)
    line = max(r["feedforward"].steady_mean_m for r in over("default", "line"))
    say(f"line steady mean < 0.02 m (worst seed {line:.4f} m)", line < 0.02)
    broken = over("default", "broken")
    ratio = max(r["feedforward"].rms_after_m / r["thesis"].rms_after_m for r in broken)
    say(f"broken RMS after 30 s below half the thesis law's (worst seed: {ratio:.2f} of it)", ratio < 0.5)
    peak = max(r["feedforward"].max_after_m - r["thesis"].max_after_m for r in broken)
    say(f"broken max after 30 s no worse than the thesis law's (worst seed: {peak:+.3f} m)", peak <= 0.0)
    rnd = max(r["feedforward"].rms_after_m for r in over("default", "random"))
    say(f"random RMS after 30 s < 0.10 m (worst seed {rnd:.3f} m)", rnd < 0.10)
    for sensors in ("nlos 0.1", "dropout 0.2"):
        worse = [
            (f"{s} seed {seed} {label}", getattr(r["feedforward"], m) - getattr(r["thesis"], m))
            for s in SCENARIOS
            for seed, r in by_seed(sensors, s).items()
            for m, label in (("rms_after_m", "RMS"), ("max_after_m", "max"))
            if getattr(r["feedforward"], m) > getattr(r["thesis"], m)
        ]
        clear = [f"{what} +{1000 * by:.0f} mm" for what, by in worse if by > NOISE_M]
        listed = ": " + ", ".join(clear) if clear else ""
        say(f"{sensors}: no worse than the thesis law (RMS and max after 30 s; worse in {len(worse)} of "
            f"{2 * len(SCENARIOS) * len(over(sensors, 'line'))} comparisons, by more than "
            f"{1000 * NOISE_M:.0f} mm in {len(clear)}{listed})", not worse)  # fmt: skip
    return lines


def section(rows: list[list[str]], checks: list[str], seeds: list[int], duration_s: float) -> str:
    table = ["| " + " | ".join(COLUMNS) + " |", "|" + "|".join(["---"] * 4 + ["---:"] * (len(COLUMNS) - 4)) + "|"]
    table += ["| " + " | ".join(r) + " |" for r in rows]
    return f"""{BEGIN}
## The two tracking laws side by side

Regenerate with `python -m bench.tracking_laws`. Every tracking scenario from every start, seeds
{", ".join(map(str, seeds))}, {duration_s:g} s of mission, table 5.1 parameters, default sensors,
then from the square start with `[sim] uwb_nlos_prob = 0.1` and with `uwb_dropout_prob = 0.2`,
flown with `[track] law = "thesis"` and `"feedforward"`
([control.md](control.md#the-feed-forward-tracker)). Tracking error
from the simulator's truth, as `fleetctl report`'s: steady mean (the last {STEADY_S:g} s), RMS and max
after the first {AFTER_S:g} s; "ff acted" = the share of mission ticks on which the feed-forward law
acted (the log's `track_law`).

The tracking targets (square start, every seed):

{chr(10).join(checks)}

{chr(10).join(table)}
{END}"""


def flight_arguments(doc: str, argv: list[str] | None) -> tuple[list[int], float, Path]:
    """The seeds, mission seconds and output folder of a tracking bench's command line."""
    parser = argparse.ArgumentParser(description=doc.splitlines()[0])
    parser.add_argument("--seeds", default="1,2,3")
    parser.add_argument("--duration", type=float, default=60.0, help="mission seconds per flight")
    parser.add_argument("--out", type=Path, default=ROOT / "docs", help="updates OUT/results.md")
    args = parser.parse_args(argv)
    if not args.duration > AFTER_S:
        parser.error(f"--duration {args.duration:g}: the errors are taken after the first {AFTER_S:g} s of the mission")
    return [int(s) for s in args.seeds.split(",")], args.duration, args.out


def publish(text: str, out: Path, started: float) -> None:
    """Print a block, write it into OUT/results.md, and say so with the time it took."""
    print(text)
    write_block(out / "results.md", text)
    print(f"updated {out / 'results.md'} ({time.perf_counter() - started:.0f} s)", file=sys.stderr)


def main(argv: list[str] | None = None) -> int:
    seeds, duration_s, out = flight_arguments(__doc__, argv)
    started = time.perf_counter()
    results: dict[tuple[str, str, str, int], dict[str, Errors]] = {}
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for case in cases(seeds):
            sensors, scenario, start, seed = case
            results[case] = {
                law: fly(config_for(law, SENSORS[sensors]), scenario, start, seed, duration_s, Path(tmp) / name)
                for law in LAWS
                if (name := f"{sensors.replace(' ', '-')}-{scenario}-{start}-{seed}-{law}.jsonl")
            }
            rows.append(row(case, results[case]["thesis"], results[case]["feedforward"]))
            print(" | ".join(rows[-1]), file=sys.stderr, flush=True)
    text = section(rows, criteria_checks(results), seeds, duration_s)
    publish(text, out, started)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
