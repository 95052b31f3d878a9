"""The simulated flights the formation benchmarks share, and the formation numbers of a flight.

``fly`` flies one fleet file in the lockstep simulator and returns its log; ``formation_metrics``
reads a log's truth into :class:`FormationMetrics`. ``bench/formations.py`` (the any-N sweep),
``bench/formation_candidates.py`` (the candidate laws) and ``bench/formation_emulated.py`` (the
emulated fleet) use them.
"""

from __future__ import annotations

import asyncio
import math
import tomllib
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from fleetctl.analysis.arrays import FlightArrays, flight_arrays
from fleetctl.config import FleetConfig, config_from_mapping
from fleetctl.control.goal import Goal, Mode
from fleetctl.drivers.sim import build_sim_fleet
from fleetctl.flight.mission import FleetHandle, FlightPlan, Mission
from fleetctl.flightlog import FlightLog, FlightLogWriter, read_flight_log
from fleetctl.geo import LocalFrame

__all__ = [
    "MANY",
    "ROOT",
    "WINDOW_S",
    "FormationMetrics",
    "SimFlight",
    "fly",
    "formation_metrics",
    "goal_ned",
    "many_config",
    "markdown",
    "pair_distances",
    "tracking_error_m",
]

ROOT = Path(__file__).resolve().parent.parent
MANY = ROOT / "configs" / "sim-many.toml"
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
    return Goal(Mode.GOTO, float(lat), float(lon))


@dataclass(frozen=True, slots=True)
class SimFlight:
    """How one simulated flight flies: the goal, the body's scenario, the start, the seed, the
    mission's length."""

    goal: Goal
    scenario: str = "hover"
    start: str = "far"
    seed: int = 1
    duration_s: float = 60.0


def fly(raw: Mapping[str, Any] | FleetConfig, flight: SimFlight, path: Path) -> FlightLog:
    """One simulated flight of the fleet file ``raw`` (or of a configuration as is); its log."""
    config = raw if isinstance(raw, FleetConfig) else config_from_mapping(raw, source="bench.formations")
    fleet = build_sim_fleet(config, flight.scenario, flight.start, flight.seed)
    origin = {"lat": config.sim.origin_lat, "lon": config.sim.origin_lon}
    extra = {"sim": {"scenario": flight.scenario, "start": flight.start, "seed": flight.seed, "realtime": False}}
    with FlightLogWriter(path) as log:
        handle = FleetHandle(fleet.vehicles, fleet.sensors, fleet.clock, "sim", origin=origin, truth=fleet.truth)
        asyncio.run(Mission(handle, config, FlightPlan(flight.goal, flight.duration_s, header=extra), log).run())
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
        """The any-N criteria: never below min_separation_m, steady within 10 %, no pair < 0.8 x."""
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


def markdown(columns: list[str], rows: list[list[str]]) -> str:
    lines = ["| " + " | ".join(columns) + " |", "|" + "|".join("---:" for _ in columns) + "|"]
    return "\n".join(lines + ["| " + " | ".join(r) + " |" for r in rows])
