"""Formations for any N (issue 13), flown in the simulator: the "any N" section of ``docs/results.md``.

    python -m bench.formations [--duration 60] [--seeds 1,2,3] [--sizes 2,4,8,16,32,64] [--out docs]
    python -m bench.formations --compare      # the candidate laws side by side (docs/control.md)
    python -m bench.formations --emulate 16   # fleetctl emulate -n 16 through MAVSDK (bench/formation_emulated.py)

The sweep flies ``configs/sim-many.toml`` with only ``[sim] vehicles`` changed: hover from the
``far`` start for every size and seed, tracking the ``line`` and ``circle`` bodies with 16
vehicles, and a 50 m go-to with 32; every number from the log's truth. It writes its table and one
top-view figure per size (the ``fleetctl report`` trajectories of the first seed) between the
``any-N`` markers of ``<out>/results.md`` (keeping the ``--emulate`` block inside them), leaving the
rest of the file (``python -m bench.scenarios``) as it is. About 15 minutes on 2 cores, most of it
N = 64 (the flight log's writing, not the laws).

``--compare`` flies the candidates of docs/control.md "Formations for any N" from the far start,
N = 8, 16, 32, 64, three seeds each: the thesis potential (table 5.1), the potential with its
gains scaled to N, Olfati-Saber's alpha-lattice, slots held by GNSS position, and the lattice law.
The candidates that are not fleetctl's live in ``bench/formation_candidates.py``.
"""

from __future__ import annotations

import argparse
import asyncio
import math
import sys
import tempfile
import time
import tomllib
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from bench.results_blocks import write_block
from fleetctl.analysis.arrays import FlightArrays, flight_arrays
from fleetctl.config import FleetConfig, config_from_mapping
from fleetctl.control.step import Goal
from fleetctl.drivers.sim import build_sim_fleet
from fleetctl.flight.mission import FleetHandle, FlightPlan, Mission
from fleetctl.flightlog import FlightLog, FlightLogWriter, read_flight_log
from fleetctl.geo import LocalFrame

ROOT = Path(__file__).resolve().parent.parent
MANY = ROOT / "configs" / "sim-many.toml"
BEGIN, END = "<!-- any-N: python -m bench.formations -->", "<!-- /any-N -->"
WINDOW_S = 30.0  # "steady": the last 30 s of the mission


def many_config(n: int, **sections: Mapping[str, Any]) -> dict[str, Any]:
    """``configs/sim-many.toml`` with ``n`` vehicles, and any section's keys replaced."""
    raw = tomllib.loads(MANY.read_text(encoding="utf-8"))
    raw["sim"] = {**raw.get("sim", {}), "vehicles": n}
    for name, keys in sections.items():
        raw[name] = {**raw.get(name, {}), **keys}
    return raw


def goal_ned(north_m: float, east_m: float, raw: Mapping[str, Any]) -> Goal:
    """A goto goal ``north_m``, ``east_m`` from the simulator's origin."""
    sim = config_from_mapping(raw, "goal").sim
    lat, lon, _ = LocalFrame(sim.origin_lat, sim.origin_lon).to_geodetic(north_m, east_m, 0.0)
    return Goal("goto", float(lat), float(lon))


def fly(raw: Mapping[str, Any] | FleetConfig, goal: Goal, scenario: str, start: str, seed: int, duration_s: float,
        path: Path) -> FlightLog:
    """One simulated flight of the fleet file ``raw`` (or of a configuration as is); its log."""
    config = raw if isinstance(raw, FleetConfig) else config_from_mapping(raw, source="bench.formations")
    fleet = build_sim_fleet(config, scenario, start, seed)
    origin = {"lat": config.sim.origin_lat, "lon": config.sim.origin_lon}
    extra = {"sim": {"scenario": scenario, "start": start, "seed": seed, "realtime": False}}
    with FlightLogWriter(path) as log:
        handle = FleetHandle(fleet.vehicles, fleet.sensors, fleet.clock, "sim", origin=origin, truth=fleet.truth)
        asyncio.run(Mission(handle, config, FlightPlan(goal, duration_s, header=extra), log).run())
    return read_flight_log(path)


@dataclass(frozen=True)
class FormationMetrics:
    """A flight's formation numbers, from the log's truth (horizontal distances)."""

    n: int
    min_pair_m: float  # the closest any pair came, whole flight (climb and landing included)
    nn_min_m: float  # steady: the smallest and largest nearest-neighbour distance of any vehicle
    nn_max_m: float
    nn_error_max: float  # steady: max |nearest-neighbour distance / spacing - 1|
    separation_events: int  # the guard's warnings and floor failsafes
    reason: str  # why the mission ended
    settled_s: float  # mission time from which every nearest neighbour stays within 10 % of spacing

    def holds(self, spacing_m: float, min_separation_m: float) -> bool:
        """Issue 13's criteria: never below min_separation_m, steady within 10 %, no pair < 0.8 x."""
        return (self.min_pair_m >= min_separation_m and self.nn_error_max <= 0.1
                and self.nn_min_m >= 0.8 * spacing_m and self.separation_events == 0)


def pair_distances(pos_ned_m: np.ndarray) -> np.ndarray:
    """T x N x N horizontal distances, the diagonal infinite."""
    d = np.linalg.norm(pos_ned_m[:, :, None, :2] - pos_ned_m[:, None, :, :2], axis=-1)
    n = pos_ned_m.shape[1]
    d[:, np.arange(n), np.arange(n)] = np.inf
    return d


def formation_metrics(log: FlightLog, spacing_m: float, window_s: float = WINDOW_S) -> FormationMetrics:
    whole = flight_arrays(log, phase=None)
    mission = flight_arrays(log)
    steady = mission.t_s >= mission.t_s[-1] - window_s
    all_nn = np.concatenate([pair_distances(mission.pos_ned_m[k : k + 200]).min(axis=2)
                             for k in range(0, len(mission.t_s), 200)])
    nn = all_nn[steady]
    off = np.flatnonzero(np.abs(all_nn / spacing_m - 1).max(axis=1) > 0.1)
    t = mission.t_s - mission.t_s[0]
    settled = 0.0 if not len(off) else (float(t[off[-1] + 1]) if off[-1] + 1 < len(t) else math.inf)
    closest = min(float(pair_distances(whole.pos_ned_m[k : k + 200]).min()) for k in range(0, len(whole.t_s), 200))
    events = [e for e in log.events if "apart" in e["text"] or "floor" in e["text"]]
    ended = next((e["text"] for e in log.events if e["text"].startswith("mission ended")), "no end")
    return FormationMetrics(
        n=mission.pos_ned_m.shape[1],
        min_pair_m=closest,
        nn_min_m=float(nn.min()),
        nn_max_m=float(nn.max()),
        nn_error_max=float(np.abs(nn / spacing_m - 1).max()),
        separation_events=len(events),
        reason=ended,
        settled_s=settled,
    )


def tracking_error_m(arr: FlightArrays) -> tuple[np.ndarray, np.ndarray]:
    """(mission time s, |centre - body| m): the centre is the mean of all vehicles (truth)."""
    assert arr.target_ned_m is not None
    err = np.linalg.norm(arr.pos_ned_m[:, :, :2].mean(axis=1) - arr.target_ned_m[:, :2], axis=1)
    return arr.t_s - arr.t_s[0], err


# --- the sweep ---------------------------------------------------------------------------------


def _f(x: float, digits: int = 2) -> str:
    return f"{x:.{digits}f}" if math.isfinite(x) else "-"


def hover_rows(sizes: list[int], seeds: list[int], duration_s: float, tmp: Path,
               figures: dict[int, Path] | None) -> list[list[str]]:
    from fleetctl.analysis.figures import write_figures
    from fleetctl.analysis.flight_report import analyze

    rows = []
    for n in sizes:
        raw = many_config(n)
        config = config_from_mapping(raw, "sim-many")
        spacing, sep = config.swarm.spacing_m, config.safety.min_separation_m
        for seed in seeds:
            started = time.perf_counter()
            log = fly(raw, Goal("hover"), "hover", "far", seed, duration_s, tmp / f"hover-{n}-{seed}.jsonl")
            wall = time.perf_counter() - started
            m = formation_metrics(log, spacing)
            rows.append([
                str(n), str(seed), _f(m.min_pair_m), f"{_f(m.nn_min_m)} .. {_f(m.nn_max_m)}",
                _f(100 * m.nn_error_max, 1), _f(m.settled_s, 1), str(m.separation_events),
                "yes" if m.holds(spacing, sep) else "**no**", _f(wall, 1),
            ])
            print(f"hover N={n:<3} seed {seed}: {rows[-1]}", file=sys.stderr)
            if figures is not None and seed == seeds[0]:
                with tempfile.TemporaryDirectory() as figs:
                    made = write_figures(analyze(log), Path(figs))
                    top = next(p for p in made if p.stem.endswith("trajectories"))
                    figures[n] = tmp / f"any-n-{n}-trajectories.png"
                    figures[n].write_bytes(top.read_bytes())
            (tmp / f"hover-{n}-{seed}.jsonl").unlink()
    return rows


def motion_rows(seeds: list[int], tmp: Path) -> list[list[str]]:
    rows = []
    for scenario, duration in (("line", 90.0), ("circle", 60.0)):
        raw = many_config(16)
        for seed in seeds:
            log = fly(raw, Goal("track"), scenario, "far", seed, duration, tmp / f"{scenario}-{seed}.jsonl")
            t, err = tracking_error_m(flight_arrays(log))
            m = formation_metrics(log, 5.0)
            rows.append([f"track {scenario}", "16", str(seed), f"steady mean {_f(err[t >= t[-1] - 10].mean(), 3)} m, "
                         f"max after 30 s {_f(err[t >= 30].max(), 3)} m", _f(m.min_pair_m), _f(m.nn_min_m),
                         _f(100 * m.nn_error_max, 1)])
    raw = many_config(32)
    for seed in seeds:
        log = fly(raw, goal_ned(50.0, 0.0, raw), "hover", "far", seed, 300.0, tmp / f"goto-{seed}.jsonl")
        mission = [t for t in log.ticks if t["phase"] == "mission"]
        m = formation_metrics(log, 5.0, window_s=3.0)
        arrived = any(e["text"].startswith("mission ended (arrived)") for e in log.events)
        rows.append(["goto 50 m", "32", str(seed), f"{'arrived' if arrived else '**not arrived**'} after "
                     f"{mission[-1]['t'] - mission[0]['t']:.1f} s, {mission[-1]['goal_distance']:.2f} m left",
                     _f(m.min_pair_m), _f(m.nn_min_m), _f(100 * m.nn_error_max, 1)])
    return rows


def markdown(columns: list[str], rows: list[list[str]]) -> str:
    lines = ["| " + " | ".join(columns) + " |", "|" + "|".join("---:" for _ in columns) + "|"]
    return "\n".join(lines + ["| " + " | ".join(r) + " |" for r in rows])


HOVER_COLUMNS = ["N", "seed", "min pair, whole flight m", "nearest neighbour, last 30 s m", "worst nn error %",
                 "within 10 % from s", "separation events", "issue 13 holds", "wall s"]
MOTION_COLUMNS = ["flight", "N", "seed", "result", "min pair, whole flight m", "closest pair at the end m",
                  "worst nn error at the end %"]


def section(hover: str, motion: str, figures: dict[int, Path], duration_s: float, seeds: list[int]) -> str:
    figure_lines = "\n".join(f"![N = {n} from above](figures/{p.name})" for n, p in sorted(figures.items()))
    return f"""{BEGIN}
## Any N: the lattice law (`configs/sim-many.toml`, only `[sim] vehicles` changed)

Regenerate with `python -m bench.formations`. `[swarm] law = "lattice"`, `spacing_m = 5`, every
other key the default (`[safety] min_separation_m = 2`); hover from the `far` start (scattered,
vehicles at least 4 m apart on the ground), {duration_s:g} s of mission after the climb, seeds
{", ".join(map(str, seeds))}. From the simulator's truth: the closest any pair came over the whole
flight, every vehicle's nearest-neighbour distance over the last 30 s and its worst error against
`spacing_m`, the mission time from which every nearest neighbour stays within 10 % of `spacing_m`,
the separation guard's events, and the wall-clock time of the flight (lockstep). Issue 13 asks
for: never closer than `min_separation_m`, nearest neighbours within 10 % of `spacing_m`, no pair
under 0.8 x `spacing_m`, no separation failsafe. Why this law, and the candidates it was measured
against: [control.md](control.md#formations-for-any-n).

{hover}

Tracking with 16 vehicles and a 50 m go-to with 32 (from the `far` start; the tracking error is the
distance from the mean of all vehicles to the body; "at the end" = the last 30 s, or for go-to the
last 3 s before arriving):

{motion}

One flight per N seen from above (seed {seeds[0]}; the `fleetctl report` trajectories figure):

{figure_lines}
{END}
"""


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--duration", type=float, default=60.0, help="mission seconds per hover")
    parser.add_argument("--seeds", default="1,2,3")
    parser.add_argument("--sizes", default="2,4,8,16,32,64")
    parser.add_argument("--out", type=Path, default=ROOT / "docs", help="updates OUT/results.md, OUT/figures/")
    parser.add_argument("--compare", action="store_true", help="the candidate laws side by side instead")
    parser.add_argument("--emulate", type=int, metavar="N", default=0,
                        help="instead: N vehicles of fleetctl emulate through the real MAVSDK path, in real time")
    args = parser.parse_args(argv)
    seeds = [int(s) for s in args.seeds.split(",")]
    sizes = [int(s) for s in args.sizes.split(",")]
    if args.emulate:
        from bench.formation_emulated import run_emulated

        block = run_emulated(args.emulate, args.duration)
        print(block)
        write_block(args.out / "results.md", block, inside="any-N")
        print(f"updated {args.out / 'results.md'}", file=sys.stderr)
        return 0
    if args.compare:
        from bench.formation_candidates import compare

        print(compare(sizes=[n for n in sizes if n >= 8] or sizes, seeds=seeds, duration_s=args.duration))
        return 0
    started = time.perf_counter()
    figures: dict[int, Path] = {}
    with tempfile.TemporaryDirectory() as tmp:
        hover = markdown(HOVER_COLUMNS, hover_rows(sizes, seeds, args.duration, Path(tmp), figures))
        motion = markdown(MOTION_COLUMNS, motion_rows(seeds, Path(tmp)))
        fig_dir = args.out / "figures"
        fig_dir.mkdir(parents=True, exist_ok=True)
        for n, p in figures.items():
            figures[n] = fig_dir / p.name
            figures[n].write_bytes(p.read_bytes())
    text = section(hover, motion, figures, args.duration, seeds)
    print(text)
    write_block(args.out / "results.md", text)
    print(f"updated {args.out / 'results.md'} ({time.perf_counter() - started:.0f} s)", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
