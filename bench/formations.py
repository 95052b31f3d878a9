"""Formations for any N, flown in the simulator: the "any N" section of ``docs/results.md``.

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
import math
import sys
import tempfile
import time
from pathlib import Path

from bench.formation_candidates import compare
from bench.formation_emulated import run_emulated
from bench.formation_flights import (
    ROOT,
    SimFlight,
    fly,
    formation_metrics,
    goal_ned,
    many_config,
    markdown,
    tracking_error_m,
)
from bench.results_blocks import write_block
from fleetctl.analysis.arrays import flight_arrays
from fleetctl.config import config_from_mapping
from fleetctl.control.goal import Goal, Mode

BEGIN, END = "<!-- any-N: python -m bench.formations -->", "<!-- /any-N -->"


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
            flight = SimFlight(Goal(Mode.HOVER), seed=seed, duration_s=duration_s)
            log = fly(raw, flight, tmp / f"hover-{n}-{seed}.jsonl")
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
            flight = SimFlight(Goal(Mode.TRACK), scenario, seed=seed, duration_s=duration)
            log = fly(raw, flight, tmp / f"{scenario}-{seed}.jsonl")
            t, err = tracking_error_m(flight_arrays(log))
            m = formation_metrics(log, 5.0)
            rows.append([f"track {scenario}", "16", str(seed), f"steady mean {_f(err[t >= t[-1] - 10].mean(), 3)} m, "
                         f"max after 30 s {_f(err[t >= 30].max(), 3)} m", _f(m.min_pair_m), _f(m.nn_min_m),
                         _f(100 * m.nn_error_max, 1)])
    raw = many_config(32)
    for seed in seeds:
        log = fly(raw, SimFlight(goal_ned(50.0, 0.0, raw), seed=seed, duration_s=300.0), tmp / f"goto-{seed}.jsonl")
        mission = [t for t in log.ticks if t["phase"] == "mission"]
        m = formation_metrics(log, 5.0, window_s=3.0)
        arrived = any(e["text"].startswith("mission ended (arrived)") for e in log.events)
        rows.append(["goto 50 m", "32", str(seed), f"{'arrived' if arrived else '**not arrived**'} after "
                     f"{mission[-1]['t'] - mission[0]['t']:.1f} s, {mission[-1]['goal_distance']:.2f} m left",
                     _f(m.min_pair_m), _f(m.nn_min_m), _f(100 * m.nn_error_max, 1)])
    return rows


HOVER_COLUMNS = ["N", "seed", "min pair, whole flight m", "nearest neighbour, last 30 s m", "worst nn error %",
                 "within 10 % from s", "separation events", "target holds", "wall s"]
MOTION_COLUMNS = ["flight", "N", "seed", "result", "min pair, whole flight m", "closest pair at the end m",
                  "worst nn error at the end %"]


def section(hover: str, motion: str, figures: dict[int, Path], duration_s: float, seeds: list[int]) -> str:
    figure_lines = "\n".join(f"![N = {n} from above](figures/{p.name})" for n, p in sorted(figures.items()))
    return f"""{BEGIN}
## Any N: the lattice law (`configs/sim-many.toml`, only `[sim] vehicles` changed)

Regenerate with `python -m bench.formations`. `[swarm] law = "lattice"`, `spacing_m = 5`, every
other key the default; hover from the `far` start, {duration_s:g} s of mission after the climb, seeds
{", ".join(map(str, seeds))}, from the simulator's truth. The columns and the target are those of
[control.md](control.md#the-candidates-measured), with the flight's wall-clock time (lockstep).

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
        block = run_emulated(args.emulate, args.duration)
        print(block)
        write_block(args.out / "results.md", block, inside="any-N")
        print(f"updated {args.out / 'results.md'}", file=sys.stderr)
        return 0
    if args.compare:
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
