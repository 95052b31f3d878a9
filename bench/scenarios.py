"""The scenario results of thesis chapter 5.2, flown in the simulator: ``docs/results.md``.

    python -m bench.scenarios [--duration 60] [--seed 1] [--out docs] [--any-n] [--tracking-laws]

Flies every scenario (hover, line, broken, random, circle) from every start (square, line, far)
with one fixed seed (``hover`` in mode hover, the others in mode track), computes each flight's
numbers with ``fleetctl report``'s engine (:func:`fleetctl.analysis.flight_report.analyze`), prints
the table and writes it to ``<out>/results.md`` beside what the thesis reports for the case, with
the figures of the ``square`` run of each scenario under ``<out>/figures/``. About a minute on a
laptop.

The marked blocks other benches own in ``results.md`` (``<!-- NAME: ... -->`` ... ``<!-- /NAME -->``
or ``<!-- NAME:begin -->`` ... ``<!-- NAME:end -->``: the "any N" block of ``bench.formations``,
the ``tracking-laws`` and ``tracking-bounds`` blocks of ``bench.tracking_laws`` and
``bench.tracking_bounds``) are kept as they are, after the scenarios' part
(``bench/results_blocks.py``).
``--any-n`` then reruns ``python -m bench.formations`` as well, and ``--tracking-laws``
``python -m bench.tracking_laws`` (about 15 and 10 minutes more on 2 cores), so that one command
regenerates every table and figure of the file.
"""

from __future__ import annotations

import argparse
import asyncio
import math
import platform
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from bench.results_blocks import keep_marked_blocks, marked_blocks
from fleetctl.analysis.flight_report import FlightReport, analyze
from fleetctl.config import default_config
from fleetctl.control.step import Goal
from fleetctl.drivers.sim import build_sim_fleet
from fleetctl.flight.mission import FleetHandle, FlightPlan, Mission
from fleetctl.flightlog import FlightLogWriter, read_flight_log
from fleetctl.sim.scenarios import SCENARIOS, STARTS

FIGURE_START = "square"
APPROACH_S = 30.0  # the thesis's claims are about the steady state; from "far" the swarm needs ~18 s to get there

# thesis ch. 5.2: what it reports for each scenario (from its figures and text; it gives no table)
THESIS = {
    "hover": "5.2.1: pair distances reach and keep 10.31 m (sides) / 14.59 m (diagonals); slight drift",
    "line": "5.2.2: equilibrium distances; tracking error goes to 0 at steady state; heading error to 0",
    "broken": "5.2.3: tracking error rises at each turn, always below 1 m",
    "random": "5.2.4: tracking error not 0 but small against the formation (diagonal 14.59 m); headings swing",
    "circle": "5.2.5: tracking error bounded, not 0 (no derivative term), small against 14.59 m",
}




@dataclass(frozen=True)
class Check:
    text: str  # what is checked, as it reads in the table
    ok: bool


def fly(scenario: str, start: str, seed: int, duration_s: float, path: Path) -> None:
    config = default_config()
    fleet = build_sim_fleet(config, scenario, start, seed)
    goal = Goal("hover" if scenario == "hover" else "track")
    origin = {"lat": config.sim.origin_lat, "lon": config.sim.origin_lon}
    extra = {"sim": {"scenario": scenario, "start": start, "seed": seed, "realtime": False}}
    with FlightLogWriter(path) as log:
        handle = FleetHandle(fleet.vehicles, fleet.sensors, fleet.clock, "sim", origin=origin, truth=fleet.truth)
        mission = Mission(handle, config, FlightPlan(goal, duration_s, header=extra), log)
        asyncio.run(mission.run())


def tracking_error_m(r: FlightReport) -> tuple[np.ndarray, np.ndarray]:
    """(mission time s, swarm centre to body m), over the mission."""
    arr = r.mission
    assert arr.target_ned_m is not None
    err = np.linalg.norm(arr.pos_ned_m[:, :, :2].mean(axis=1) - arr.target_ned_m[:, :2], axis=1)
    return arr.t_s - arr.t_s[0], err


def approach(r: FlightReport) -> tuple[float, float]:
    """(max tracking error after APPROACH_S, mission time from which it stays below 1 m)."""
    if r.mission.target_ned_m is None:
        return math.nan, math.nan
    t, err = tracking_error_m(r)
    above = np.flatnonzero(err >= 1.0)
    settled = 0.0 if not len(above) else (float(t[above[-1] + 1]) if above[-1] + 1 < len(t) else math.inf)
    return float(err[t >= APPROACH_S].max()), settled


def check(scenario: str, r: FlightReport) -> Check:
    """The thesis's claim for the scenario, tested on this flight."""
    s = r.summary
    late_max, _ = approach(r)
    if scenario == "hover":
        return Check(f"worst pair error {s.distance_error_max_m:.3f} m < 0.3 m", s.distance_error_max_m < 0.3)
    if scenario == "line":
        return Check(f"steady error {s.tracking_error_mean_m:.3f} m < 0.1 m", s.tracking_error_mean_m < 0.1)
    if scenario == "broken":
        return Check(f"max after {APPROACH_S:g} s {late_max:.3f} m < 1 m", late_max < 1.0)
    diagonal = float(s.expected_distances_m[-1])
    limit = diagonal / 4
    return Check(f"max after {APPROACH_S:g} s {late_max:.3f} m < diagonal / 4 = {limit:.2f} m", late_max < limit)


def _f(x: float, digits: int = 3) -> str:
    return f"{x:.{digits}f}" if math.isfinite(x) else "-"


def row(scenario: str, start: str, seed: int, r: FlightReport) -> list[str]:
    s = r.summary
    sides = [p for p in r.pairs if p.role == "side"]
    diagonals = [p for p in r.pairs if p.role != "side"]
    c = check(scenario, r)
    late_max, settled = approach(r)
    return [
        scenario, start, str(seed),
        _f(float(np.mean([p.mean_m for p in sides]))), _f(max(p.worst_error_m for p in sides)),
        _f(float(np.mean([p.mean_m for p in diagonals]))), _f(max(p.worst_error_m for p in diagonals)),
        f"{_f(s.min_separation_m, 2)} @ {s.min_separation_t_s:.1f} s",
        _f(s.altitude_error_max_m),
        _f(s.tracking_error_mean_m), _f(s.tracking_error_rms_m), _f(s.tracking_error_max_after_m),
        _f(late_max), _f(settled, 1), _f(s.tracking_error_final_m),
        _f(s.heading_error_mean_deg, 1),
        _f(s.localization_error_p95_m), _f(s.localization_error_max_m), _f(s.localization_within_05_pct, 1),
        _f(s.late_ms_p99, 2), str(s.missed_ticks),
        THESIS[scenario], f"{'yes' if c.ok else '**no**'}: {c.text}",
    ]


COLUMNS = [
    "scenario", "start", "seed", "side mean m", "side worst err m", "diag mean m", "diag worst err m",
    "min sep m", "alt err max m", "track mean m", "track RMS m", "track max m", "track max 30 s+ m",
    "track < 1 m from s", "track final m",
    "heading mean deg", "loc p95 m", "loc max m", "loc <= 0.5 m %", "late p99 ms", "missed",
    "thesis reports", "thesis claim holds",
]


def markdown_table(rows: list[list[str]]) -> str:
    align = ["---" if k < 3 or k >= len(COLUMNS) - 2 else "---:" for k in range(len(COLUMNS))]
    lines = ["| " + " | ".join(COLUMNS) + " |", "|" + "|".join(align) + "|"]
    lines += ["| " + " | ".join(r) + " |" for r in rows]
    return "\n".join(lines)


def document(table: str, duration_s: float, seed: int, figures: dict[str, list[Path]], out: Path) -> str:
    cfg = default_config()
    figure_lines = []
    for scenario, paths in figures.items():
        figure_lines.append(f"### {scenario} (start {FIGURE_START})\n")
        figure_lines += [f"![{scenario} {p.stem.split('-', 1)[1]}]({p.relative_to(out).as_posix()})" for p in paths]
        figure_lines.append("")
    return f"""# Scenario results (thesis chapter 5.2, in the simulator)

Regenerate with `python -m bench.scenarios` (it prints the same table). Every scenario from every
start, one fixed seed ({seed}), mission {duration_s:g} s after the climb, table 5.1 parameters, the
simulator's default sensors (RTK-class GNSS sigma {cfg.sim.gnss_sigma_h} m horizontal, UWB sigma
{cfg.sim.uwb_sigma_m} m with {cfg.sim.uwb_nlos_prob:.0%} non-line-of-sight readings, laser sigma
{cfg.sim.laser_sigma_m} m). `hover` flies mode hover (no body); the others mode track.

Columns as [`fleetctl report`](report.md#the-metrics-table) defines them ("steady" = the last 10 s
of the mission; positions the simulator's truth; min sep over the whole flight, climb included),
and: track max {APPROACH_S:g} s+ = the tracking error's max after the first {APPROACH_S:g} s; track < 1 m from =
the mission time from which it stays below 1 m; loc = the localization error after the first 20 s:
p95, max and the share of ticks within 0.5 m (a tick without an estimate counts as a miss); late p99
(lockstep: 0) and missed ticks.

{table}

"Thesis claim holds" tests the thesis's statement for the scenario on that flight; the thresholds
are ours where the thesis gives only a figure: hover worst pair error < 0.3 m; line steady tracking
error < 0.1 m ("goes to 0"); broken max < 1 m (the thesis's own number); random and circle max
below a quarter of the diagonal ("small compared with the formation"). The tracking claims are
about the steady state, so they are checked after the first {APPROACH_S:g} s of the mission: from
the `line` and `far` starts the swarm first has to reach the body, which takes it 10-18 s (the
"track < 1 m from" column); from `square` it starts around it. The thesis shows each case from
one start (it names the square for hovering, and "an advantageous configuration" for the circle).

The mean heading error is large on `random`: the body's velocity is redrawn every tick, so the
direction of v_track changes from tick to tick faster than the yaw law (rho = 1 (deg/s)/deg) turns
the vehicles; the thesis says only that the headings "swing around" the desired value there.

## Figures (one run per scenario)

{chr(10).join(figure_lines)}"""


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--duration", type=float, default=60.0, help="mission seconds per flight")
    parser.add_argument("--seed", type=int, default=1)
    parser.add_argument("--out", type=Path, default=Path("docs"), help="writes OUT/results.md and OUT/figures/")
    parser.add_argument("--any-n", action="store_true",
                        help="then regenerate the any-N block too (python -m bench.formations, ~15 min)")
    parser.add_argument("--tracking-laws", action="store_true",
                        help="then rerun python -m bench.tracking_laws (the two tracking laws, about 10 minutes more)")
    args = parser.parse_args(argv)
    from fleetctl.analysis.figures import write_figures

    out: Path = args.out
    fig_dir = out / "figures"
    fig_dir.mkdir(parents=True, exist_ok=True)
    rows: list[list[str]] = []
    figures: dict[str, list[Path]] = {}
    started = time.perf_counter()
    with tempfile.TemporaryDirectory() as tmp:
        for scenario in SCENARIOS:
            for start in STARTS:
                path = Path(tmp) / f"{scenario}-{start}.jsonl"
                fly(scenario, start, args.seed, args.duration, path)
                report = analyze(read_flight_log(path))
                rows.append(row(scenario, start, args.seed, report))
                print(f"flew {scenario:<6} from {start:<6} ({time.perf_counter() - started:5.1f} s)", file=sys.stderr)
                if start == FIGURE_START:
                    with tempfile.TemporaryDirectory() as figs:
                        paths = write_figures(report, Path(figs))
                        figures[scenario] = []
                        for p in paths:
                            target = fig_dir / f"{scenario}-{p.name}"
                            target.write_bytes(p.read_bytes())
                            figures[scenario].append(target)
    table = markdown_table(rows)
    print(f"# scenario results ({platform.python_version()}, {time.perf_counter() - started:.0f} s)\n")
    print(table)
    results = out / "results.md"
    old = results.read_text(encoding="utf-8") if results.exists() else ""
    results.write_text(keep_marked_blocks(document(table, args.duration, args.seed, figures, out), old),
                       encoding="utf-8")
    kept = ", ".join(name for name, _ in marked_blocks(old)) or "none"
    print(f"\nwrote {results} and {len(sum(figures.values(), []))} figures under {fig_dir} (kept blocks: {kept})")
    if args.any_n:
        from bench.formations import main as formations

        if formations(["--out", str(out)]):
            return 1
    if args.tracking_laws:
        from bench.tracking_laws import main as tracking_laws

        return tracking_laws(["--out", str(out)])
    return 0


if __name__ == "__main__":
    sys.exit(main())
