"""``python -m bench laser-stuck``: how soon a laser stuck near ``h_des`` is named, how far its
vehicle strays first, and what a healthy laser on PX4 SITL does that a test must not call stuck.

    python -m bench laser-stuck [--offsets -3,-1,...] [--modes hover,goto] [--seeds 1] [--jobs 2] [--write]
    python -m bench laser-stuck --healthy LOG [LOG ...]   # the healthy lasers of PX4 SITL flight logs

Stuck flights: the simulator with PX4's vehicle (``[sim] vehicle = "px4-sih"``,
``fleetctl/sim/px4_vehicle.py``), v1's laser stuck (the simulator's ``laser_stuck`` fault,
``fleetctl/sim/faults.py``) at ``h_des + d`` from 14 s after the first arm (10 s into the mission,
as ``tests/test_safety_net.py``), a hover or a goto 20 m north, 30 s missions. Per flight: the
time from the onset to the ``laser_distrusted`` event naming v1 and which test named it; v1's
PX4 altitude (the simulator's: its GNSS height, RTK) at its farthest from ``h_des`` after the
onset; and how far v1 truly moved from the onset to its naming or 2 s, the sooner (what any test
has, by the 2 s bound, to tell the stuck laser from a healthy one).

Healthy lasers (``--healthy``): each vehicle of a real PX4 flight log (``backend = mavsdk``) with no
``laser_distrusted`` event, its ticks above 1 m: every stretch of raw readings within
``STUCK_TOLERANCE_M`` of one value (a hold, as ``fleetctl/flight/height_check.py`` sees it; the
log's ``laser`` is carried by ``vd`` to the tick, so up to a tick's carry is allowed too, and the
holds found are at least fleetctl's), the longest hold, and the farthest PX4's altitude moved from
where it was when a hold began, within it. The drift test fires on a healthy laser when such a
movement reaches its threshold, ``STUCK_DRIFT_M``.
"""

from __future__ import annotations

import argparse
import asyncio
import contextlib
import io
import math
import sys
from dataclasses import dataclass
from multiprocessing import get_context
from pathlib import Path
from typing import Any

import numpy as np

from bench.chaos import revision
from bench.common import Section, markdown_table
from bench.results_blocks import write_block
from fleetctl.flight.height_check import CHECKED_ABOVE_M, STUCK_TOLERANCE_M
from fleetctl.flightlog import FlightLog, read_flight_log

__all__ = ["HealthyHolds", "StuckFlight", "add_arguments", "fly_stuck", "healthy_holds", "main", "raw_readings", "run"]

RESULTS = Path(__file__).resolve().parent / "RESULTS.md"
OFFSETS_M = (-3.0, -1.0, -0.6, -0.5, -0.4, -0.3, -0.1, 0.0, 0.1, 0.3, 0.4, 0.5, 0.6, 1.0, 3.0)
ONSET_S = 14.0  # after the first arm: the climb to h_des takes about 4 s
MISSION_S = 30.0
GOTO_NORTH_M = 20.0
EARLY_S = 2.0  # the bound an event must name the laser within
TICK_S = 0.05  # the loop's 20 Hz: a new reading is carried at most this long to its first tick
CARRIED_M = 0.0015  # the log's 3 decimals of laser and vd: a value within this of the last carried is the same reading


@dataclass(frozen=True, slots=True)
class StuckFlight:
    """One flight's numbers (NaN: none)."""

    offset_m: float
    mode: str
    seed: int
    told_s: float  # onset to the laser_distrusted event naming v1
    how: str  # which test: margin, commanded (a climb commanded and followed), drift (PX4's altitude moved);
    # and the phase it was named in when not the mission's (the landing moves PX4's altitude too)
    px4_worst_m: float  # v1's PX4 altitude minus h_des at its farthest, from the onset to the landing
    true_worst_m: float  # the same by the World's truth
    moved_early_m: float  # v1's true height change from the onset to its naming or EARLY_S, the sooner
    ceiling_ok: bool  # PX4's altitude never above max_altitude_m


def _config() -> Any:
    from fleetctl.sweep.settings import config_with_settings, parse_assignment

    return config_with_settings(None, [parse_assignment('sim.vehicle="px4-sih"')])


def fly_stuck(offset_m: float, mode: str, seed: int, log_path: Path) -> StuckFlight:
    """Fly v1's laser stuck at ``h_des + offset_m``; stdout and stderr swallowed."""
    from fleetctl.control.step import Goal
    from fleetctl.drivers.sim import build_sim_fleet
    from fleetctl.flight.plan import FleetHandle, FlightPlan
    from fleetctl.flight.run import Screen, run_mission
    from fleetctl.sim.faults import Fault, FaultKind, FaultSchedule, WorldFaults

    config = _config()
    h_des = config.swarm.h_des
    faults = WorldFaults(FaultSchedule((Fault(FaultKind.LASER_STUCK, 1, ONSET_S, value=h_des + offset_m),)))
    fleet = build_sim_fleet(config, "hover", "square", seed)
    fleet.world.set_faults(faults)
    origin = {"lat": config.sim.origin_lat, "lon": config.sim.origin_lon}
    handle = FleetHandle(fleet.vehicles, fleet.sensors, fleet.clock, "sim", origin=origin, truth=fleet.truth)
    north = config.sim.origin_lat + GOTO_NORTH_M / 111_132.0
    goal = Goal(mode, north, config.sim.origin_lon) if mode == "goto" else Goal(mode)
    t0 = fleet.clock.now()
    log_path.unlink(missing_ok=True)
    with contextlib.redirect_stdout(io.StringIO()), contextlib.redirect_stderr(io.StringIO()):
        asyncio.run(run_mission(config, handle, FlightPlan(goal, MISSION_S), log_path, Screen(status=False),
                                lockstep=True))
    return _measured(read_flight_log(log_path), faults.onsets_s[0] - t0, offset_m, mode, seed)


def _measured(log: FlightLog, onset_s: float, offset_m: float, mode: str, seed: int) -> StuckFlight:
    config = log.header["config"]
    h_des, ceiling = config["swarm"]["h_des"], config["safety"]["max_altitude_m"]
    after = [t for t in log.ticks if t["t"] >= onset_s and t["phase"] == "mission"]
    t = np.array([x["t"] for x in after])
    alt = np.array([x["vehicles"][1]["alt"] for x in after], float)
    true_h = np.array([-x["truth"]["vehicles"][1]["d"] for x in after], float)
    told = [e for e in log.events if e.get("kind") == "laser_distrusted" and e["vehicle"] == "v1"]
    text = told[0]["text"] if told else ""
    how = "margin" if "margin" in text else "commanded" if "as commanded" in text else "drift" if text else "none"
    phase = next((x["phase"] for x in reversed(log.ticks) if told and x["t"] <= told[0]["t"]), "mission")
    how += "" if phase == "mission" else f", in the {phase} phase"
    early = true_h[t <= onset_s + min(EARLY_S, told[0]["t"] - onset_s if told else EARLY_S)]
    return StuckFlight(
        offset_m, mode, seed,
        told_s=told[0]["t"] - onset_s if told else math.nan, how=how,
        px4_worst_m=float((alt - h_des)[np.argmax(np.abs(alt - h_des))]),
        true_worst_m=float((true_h - h_des)[np.argmax(np.abs(true_h - h_des))]),
        moved_early_m=float(early[-1] - early[0]) if len(early) else math.nan,
        ceiling_ok=bool(np.all(alt <= ceiling)),
    )


@dataclass(frozen=True, slots=True)
class HealthyHolds:
    """One healthy laser of a PX4 flight log: its vehicle, its holds and their worst."""

    log: str
    vehicle: str
    holds: int  # stretches of readings within STUCK_TOLERANCE_M of their first, 2 ticks or more
    longest_s: float
    worst_drift_m: float  # PX4's altitude's farthest move from the hold's start, within a hold
    worst_rate_m_s: float  # that move over the hold's length at that moment, of holds of 0.5 s or more


def healthy_holds(log: FlightLog) -> list[HealthyHolds]:
    """Every vehicle of ``log`` whose laser fleetctl never distrusted, judged over its ticks above
    ``CHECKED_ABOVE_M`` by PX4's altitude, every phase (where the stuck tests run), on its raw
    readings as :func:`raw_readings` recovers them."""
    told = {e["vehicle"] for e in log.events if e.get("kind") == "laser_distrusted"}
    ticks = log.ticks
    out = []
    for i, vid in enumerate(log.header["vehicles"]):
        if vid in told or not ticks:
            continue
        t = np.array([x["t"] for x in ticks], float)
        laser, alt, vd = (np.array([_num(x["vehicles"][i].get(key)) for x in ticks]) for key in ("laser", "alt", "vd"))
        vd = np.nan_to_num(vd)
        raw = raw_readings(t, laser, vd)
        slack = TICK_S * np.abs(vd)  # a new reading's own carry to its tick, at most a tick's
        holds, longest, drift, rate = 0, 0.0, 0.0, 0.0
        k = 0
        while k < len(t):
            if not (np.isfinite(raw[k]) and alt[k] > CHECKED_ABOVE_M):
                k += 1
                continue
            j = k + 1
            while (j < len(t) and abs(raw[j] - raw[k]) <= STUCK_TOLERANCE_M + slack[j] + slack[k]
                   and alt[j] > CHECKED_ABOVE_M):
                j += 1
            if j - k >= 2:
                moved, held = np.abs(alt[k:j] - alt[k]), t[k:j] - t[k]
                holds, longest, drift = holds + 1, max(longest, float(held[-1])), max(drift, float(moved.max()))
                long_enough = held >= 0.5
                if long_enough.any():
                    rate = max(rate, float((moved[long_enough] / held[long_enough]).max()))
            k = j
        out.append(HealthyHolds(str(log.path.name), vid, holds, longest, drift, rate))
    return out


def raw_readings(t: np.ndarray, laser: np.ndarray, vd: np.ndarray) -> np.ndarray:
    """Each tick's raw reading, from the log's ``laser``: the reading carried by PX4's climb
    (``-vd``) from tick to tick until a new one comes (docs/flight-log.md); a tick whose value is
    not its predecessor's carried starts a reading (NaN: no laser)."""
    raw = np.full(len(t), np.nan)
    for j in range(len(t)):
        if not np.isfinite(laser[j]):
            continue
        carried = laser[j - 1] - vd[j] * (t[j] - t[j - 1]) if j else np.nan
        same = np.isfinite(carried) and abs(laser[j] - carried) <= CARRIED_M and np.isfinite(raw[j - 1])
        raw[j] = raw[j - 1] if same else laser[j]
    return raw


def _num(x: Any) -> float:
    return math.nan if x is None else float(x)


def _fly_task(task: tuple[float, str, int, Path]) -> StuckFlight:
    offset, mode, seed, log_dir = task
    return fly_stuck(offset, mode, seed, log_dir / f"laser-stuck-{mode}-{offset:+g}-s{seed}.jsonl")


def _floats(text: str) -> list[float]:
    return [float(x) for x in text.split(",") if x.strip()]


def stuck_section(flights: list[StuckFlight], command: str) -> Section:
    rows = [[f"{f.offset_m:+g}", f.mode, str(f.seed), "never" if math.isnan(f.told_s) else f"{f.told_s:.2f}", f.how,
             f"{f.px4_worst_m:+.2f}", f"{f.true_worst_m:+.2f}", f"{f.moved_early_m:+.2f}",
             "yes" if f.ceiling_ok else "NO"] for f in flights]
    table = markdown_table(["d (m)", "mission", "seed", "named after (s)", "by", "PX4 alt - h_des, worst (m)",
                            "true height - h_des, worst (m)", f"moved until named or {EARLY_S:g} s (m)",
                            "under the ceiling"], rows, left=2)
    within = all(abs(f.px4_worst_m) <= 1.5 for f in flights)
    late = [f"{f.offset_m:+g} ({f.mode})" for f in flights if not f.told_s <= EARLY_S or "phase" in f.how]
    body = (f"v1's laser stuck at h_des + d from {ONSET_S:g} s after the first arm, `[sim] vehicle = \"px4-sih\"`, "
            f"{MISSION_S:g} s missions (hover; goto {GOTO_NORTH_M:g} m north). PX4's altitude within h_des +- 1.5 m "
            f"in every flight: {'yes' if within else 'NO'}. Not named within {EARLY_S:g} s: "
            f"{', '.join(late) or 'none'} (fleetctl at {revision()}).\n\n{table}")
    return Section("A laser stuck near h_des (simulator, PX4's vehicle)", command, body)


def healthy_section(found: list[HealthyHolds], command: str) -> Section:
    rows = [[h.log, h.vehicle, str(h.holds), f"{h.longest_s:.2f}", f"{h.worst_drift_m:.2f}",
             f"{h.worst_rate_m_s:.2f}"] for h in found]
    table = markdown_table(["log", "vehicle", "holds", "longest hold (s)", "PX4's altitude moved within a hold, "
                            "worst (m)", "... per second of the hold, holds >= 0.5 s (m/s)"], rows, left=2)
    worst = max((h.worst_drift_m for h in found), default=math.nan)
    body = (f"Healthy lasers of PX4 flight logs (no `laser_distrusted`), ticks above {CHECKED_ABOVE_M:g} m: a hold "
            f"is raw readings (the log's carried `laser` undone) within {STUCK_TOLERANCE_M:g} m of its first, and "
            f"{TICK_S:g} s of carry at `vd` each (a new reading's own carry to its tick): holds at least as long as "
            "fleetctl's. "
            "Worst movement of PX4's altitude "
            f"under a held reading: {worst:.2f} m.\n\n{table}")
    return Section("Healthy lasers on PX4 SITL: holds and PX4's altitude under them", command, body)


def run(args: argparse.Namespace) -> Section:
    if args.healthy:
        found = [h for p in args.healthy for h in healthy_holds(read_flight_log(p))]
        return healthy_section(found, "python -m bench laser-stuck --healthy " + " ".join(map(str, args.healthy)))
    args.log_dir.mkdir(parents=True, exist_ok=True)
    tasks = [(d, m, s, args.log_dir) for m in args.modes.split(",") for d in _floats(args.offsets)
             for s in (int(x) for x in _floats(args.seeds))]
    with get_context("spawn").Pool(args.jobs) as pool:
        flights = pool.map(_fly_task, tasks)
    command = "python -m bench laser-stuck" + ("" if args.offsets == _DEFAULT_OFFSETS else f" --offsets={args.offsets}")
    command += "" if args.modes == "hover,goto" else f" --modes {args.modes}"
    command += "" if args.seeds == "1" else f" --seeds {args.seeds}"
    return stuck_section(flights, command)


_DEFAULT_OFFSETS = ",".join(f"{d:g}" for d in OFFSETS_M)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--offsets", default=_DEFAULT_OFFSETS, help="d values (m), the laser stuck at h_des + d")
    parser.add_argument("--modes", default="hover,goto", help="missions: hover, goto or both")
    parser.add_argument("--seeds", default="1", help="simulator seeds, comma separated")
    parser.add_argument("--jobs", type=int, default=2, help="flights at once (processes)")
    parser.add_argument("--healthy", type=Path, nargs="+", default=None, metavar="LOG",
                        help="judge the healthy lasers of these PX4 flight logs instead")
    parser.add_argument("--write", action="store_true", help="put the table into bench/RESULTS.md")
    parser.add_argument("--log-dir", type=Path, default=Path("flights/laser-stuck"), help="where the flight logs go")


def main(args: argparse.Namespace) -> int:
    section = run(args)
    if args.write:
        name = "laser-healthy" if args.healthy else "laser-stuck"
        write_block(RESULTS, f"<!-- {name}: {section.command} -->\n{section.markdown()}\n<!-- /{name} -->\n")
        print(f"wrote the {name} block of {RESULTS}", file=sys.stderr)
    print(section.markdown())
    return 0
