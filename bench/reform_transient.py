"""How long a formation takes to re-form after a vehicle leaves: the number behind
``fleetctl/analysis/formation_error.py``'s ``REFORM_S`` (docs/report.md, "A formation that changed").

    python -m bench.reform_transient [--leave-at 20] [--duration 60] [--tau 0.3 1.1]

Flies the built-in simulator (lockstep): four vehicles hovering in the square, v2's battery empty
``--leave-at`` seconds into the mission (the low-battery failsafe lands it; the others re-form as
the triangle), once per ``[sim] velocity_tau_s`` in ``--tau`` (0.3 s: the simulator's default;
1.1 s: PX4 SIH's measured velocity response, docs/report.md). For each it prints how long after v2
left the three's worst pair error (against the triangle's equilibrium) stays below 0.1 and 0.05 m
for good, and the summary's pair distance and altitude errors: as judged now, and as they were
judged before (every pair against the square, every vehicle's altitude). Then a track flight
(body on the line) whose v1 PX4 restarts 25 s after the first arm (``sim/faults.py``
``autopilot_reboot``, 5 s of boot): the summary's numbers with and without the second before the
change left out (``before_change_s``). Not a timing benchmark: the numbers are simulated seconds
and metres, the same on any machine.
"""

from __future__ import annotations

import argparse
import asyncio
import tempfile
from dataclasses import replace
from pathlib import Path

import numpy as np

from fleetctl.analysis.arrays import flight_arrays
from fleetctl.analysis.formation_error import expected_pair_distances_m
from fleetctl.analysis.logged_config import logged_config
from fleetctl.analysis.metrics import SummaryWindows, summarize
from fleetctl.config import default_config
from fleetctl.control.step import Goal
from fleetctl.drivers.sim import build_sim_fleet
from fleetctl.flight.mission import FleetHandle, FlightPlan, Mission
from fleetctl.flightlog import FlightLog, FlightLogWriter, read_flight_log
from fleetctl.sim.faults import Fault, FaultKind, FaultSchedule, WorldFaults

__all__ = ["fly_with_a_restart", "fly_with_one_leaving", "main", "settled_after_s"]

LEAVER = 2  # v2
THRESHOLDS_M = (0.1, 0.05)


def fly_with_one_leaving(path: Path, leave_at_s: float, duration_s: float, tau_s: float) -> FlightLog:
    """The simulated hover flight, v2's battery empty from ``leave_at_s`` into the mission."""
    config = default_config()
    config = replace(config, sim=replace(config.sim, battery_drain_pct_s=0.0001, velocity_tau_s=tau_s))
    fleet = build_sim_fleet(config, "hover", "square", seed=5)
    start: dict[str, float] = {}

    def on_tick(record: dict) -> None:
        if record["phase"] == "mission":
            start.setdefault("t", record["t"])
            if record["t"] - start["t"] >= leave_at_s:
                fleet.world.airborne_s[LEAVER] = 1e6

    with FlightLogWriter(path) as log:
        handle = FleetHandle(fleet.vehicles, fleet.sensors, fleet.clock, "sim", truth=fleet.truth)
        asyncio.run(Mission(handle, config, FlightPlan(Goal("hover"), duration_s), log, on_tick=on_tick).run())
    return read_flight_log(path)


def fly_with_a_restart(path: Path, restart_at_s: float = 25.0, duration_s: float = 60.0) -> FlightLog:
    """A simulated track flight (body on the line) whose v1 PX4 restarts ``restart_at_s`` after
    the first arm, with 5 s of boot (the link-lost failsafe then holds the fleet)."""
    config = default_config()
    fleet = build_sim_fleet(config, "line", "square", seed=5)
    restart = Fault(FaultKind.AUTOPILOT_REBOOT, 1, restart_at_s, value=5.0)
    fleet.world.set_faults(WorldFaults(FaultSchedule((restart,))))
    with FlightLogWriter(path) as log:
        handle = FleetHandle(fleet.vehicles, fleet.sensors, fleet.clock, "sim", truth=fleet.truth)
        asyncio.run(Mission(handle, config, FlightPlan(Goal("track"), duration_s), log).run())
    return read_flight_log(path)


def settled_after_s(log: FlightLog, threshold_m: float) -> float:
    """Seconds from the leaver's first tick out to the last mission tick at which the others' worst
    pair error (against the equilibrium of their number) was above ``threshold_m``."""
    arr = flight_arrays(log)
    assert arr.active is not None
    out = int(np.argmax(~arr.active[:, LEAVER]))
    keep = np.flatnonzero(arr.active[out])
    i, j = np.triu_indices(len(keep), 1)
    ne = arr.pos_ned_m[:, keep, :2]
    dist = np.sort(np.linalg.norm(ne[:, i] - ne[:, j], axis=-1), axis=1)
    worst = np.abs(dist - expected_pair_distances_m(len(keep), logged_config(log).swarm)).max(axis=1)
    above = np.flatnonzero((worst > threshold_m) & (np.arange(len(worst)) >= out))
    return float(arr.t_s[above[-1]] - arr.t_s[out]) if len(above) else 0.0


def _as_before(log: FlightLog, window_s: float = 10.0) -> tuple[float, float]:
    """(worst pair error, worst altitude error) judged as before: every pair against the square,
    every vehicle, over the last ``window_s`` of the mission."""
    arr = flight_arrays(log)
    steady = arr.t_s >= arr.t_s[-1] - window_s
    n = arr.pos_ned_m.shape[1]
    i, j = np.triu_indices(n, 1)
    dist = np.sort(np.linalg.norm(arr.pos_ned_m[:, i, :2] - arr.pos_ned_m[:, j, :2], axis=-1), axis=1)
    swarm = logged_config(log).swarm
    err = np.abs(dist - expected_pair_distances_m(n, swarm))[steady]
    alt = np.abs(-arr.pos_ned_m[steady, :, 2] - swarm.h_des)
    return float(err.max()), float(alt.max())


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(prog="python -m bench.reform_transient", description=__doc__.splitlines()[0])
    parser.add_argument("--leave-at", type=float, default=20.0, help="mission seconds when v2 leaves")
    parser.add_argument("--duration", type=float, default=60.0, help="mission seconds")
    parser.add_argument("--tau", type=float, nargs="+", default=[0.3, 1.1], help="[sim] velocity_tau_s values")
    args = parser.parse_args(argv)
    print("| velocity_tau_s | worst < 0.1 m after | worst < 0.05 m after | pair error worst / mean (now) "
          "| altitude max (now) | pair error worst, altitude max (as before) |")
    print("|---|---|---|---|---|---|")
    with tempfile.TemporaryDirectory() as tmp:
        for tau in args.tau:
            log = fly_with_one_leaving(Path(tmp) / f"tau-{tau:g}.jsonl", args.leave_at, args.duration, tau)
            s = summarize(log)
            settled = [settled_after_s(log, m) for m in THRESHOLDS_M]
            worst_before, alt_before = _as_before(log)
            print(f"| {tau:g} s | {settled[0]:.2f} s | {settled[1]:.2f} s | {s.distance_error_max_m:.3f} / "
                  f"{s.distance_error_mean_m:.3f} m | {s.altitude_error_max_m:.3f} m | "
                  f"{worst_before:.3f} m, {alt_before:.3f} m |")
        log = fly_with_a_restart(Path(tmp) / "restart.jsonl")
        print("\n| v1's PX4 restarts | pair error worst | altitude max |\n|---|---|---|")
        for before_s in (0.0, None):
            s = summarize(log, SummaryWindows(before_change_s=before_s))
            print(f"| {s.before_change_s:g} s before the change not judged | {s.distance_error_max_m:.3f} m "
                  f"| {s.altitude_error_max_m:.3f} m |")


if __name__ == "__main__":
    main()
