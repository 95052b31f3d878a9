"""One tick's control computation against the fleet size: median and p99 per part, and the curve.

    python -m bench control [--ticks 600] [--sizes 4,16,64,256]

For each N a simulated World (``build_sim_fleet``, scenario ``line``, start ``square``) is put at
h_des in formation, in offboard, and flown tick by tick at 20 Hz: the World, the simulated GNSS
and sensors are stepped outside the timed region; inside it, per tick, exactly what the mission
loop computes from one snapshot in mode track (``mission.py`` ``_gather`` and the laws):

- ``ranging``: the UWB innovation gate over the N x (N+1) streams, freshness, pair fusion
  (``fleetctl/estimation/ranging.py``);
- ``gnss``: the N x N GNSS distance matrix (``control/geometry.py``);
- ``laws``: ``control_step`` (swarm, tracking, yaw, limits, separation guard; ``control/step.py``);
- ``localize``: anchors to local NED and ``estimate_target`` (multilateration with outlier gating,
  Kalman filter; ``fleetctl/estimation/localization.py``).

The commands are fed back to the World, so the states are those of a flight. Times are
``time.perf_counter`` around each part; the total is the sum, tick by tick.
"""

from __future__ import annotations

import argparse
import math
import time
from dataclasses import replace

import numpy as np

from bench.common import Section, fmt, markdown_table, percentile, text_curve
from fleetctl.config import default_config
from fleetctl.control.geometry import gnss_distance_matrix_m
from fleetctl.control.step import FleetState, Goal, LawState, control_step
from fleetctl.drivers.sim import build_sim_fleet
from fleetctl.estimation.localization import LocalizerParams, LocalizerState, estimate_target
from fleetctl.estimation.ranging import RangeGate, fused_pair_ranges
from fleetctl.flight.control_params import control_params
from fleetctl.geo import LocalFrame
from fleetctl.vehicle import FlightMode

SIZES = (4, 16, 64, 256)
PARTS = ("ranging", "gnss", "laws", "localize")
WARMUP_TICKS = 20
TIME_BUDGET_S = 25.0  # per fleet size, at most: N = 256 is slow (see the notes)


def measure(n: int, ticks: int, seed: int = 1) -> dict[str, np.ndarray]:
    """Per-tick milliseconds of every part (and ``total``) for an N-vehicle fleet."""
    config = default_config()
    config = replace(config, sim=replace(config.sim, vehicles=n))
    fleet = build_sim_fleet(config, "line", "square", seed)
    world = fleet.world
    h_des = config.swarm.h_des
    world.pos_ned_m[:, 2] = -h_des
    for i, ap in enumerate(world.autopilots):
        ap.arm(0.0, world.pos_ned_m[i])
        ap.has_taken_off = True
        ap.set_setpoint(0.0, (0.0, 0.0, 0.0), float(world.heading_deg[i]))
        ap.start_offboard(0.0)
    for v in fleet.vehicles:
        v.connected = True
    period = 1.0 / config.mission.rate_hz
    goal = Goal("track")
    gate = RangeGate((n, n + 1), gate_m=config.safety.uwb_gate_m)
    laws = LawState.initial(world.heading_deg.copy())
    params = control_params(config)
    loc_params = LocalizerParams.from_config(config)
    loc_state = LocalizerState()
    frame = LocalFrame(config.sim.origin_lat, config.sim.origin_lon)
    timeout = config.safety.sensor_timeout_s
    times = {p: np.zeros(ticks) for p in PARTS}
    for k in range(-WARMUP_TICKS, ticks):
        now = world.t_s
        tel = [v.telemetry() for v in fleet.vehicles]
        sensors = fleet.sensors.frame()
        lat = np.array([t.lat_deg for t in tel])
        lon = np.array([t.lon_deg for t in tel])
        laser = np.where(now - sensors.laser_stamp_s <= timeout, sensors.laser_m, np.nan)
        height = np.nan_to_num(np.where(np.isfinite(laser), laser, np.array([t.alt_rel_m for t in tel])))
        heading = np.array([t.heading_deg for t in tel])

        t0 = time.perf_counter()
        gate.update(sensors.uwb_m, sensors.uwb_stamp_s)
        fresh = gate.fresh(now, timeout)
        pair = fused_pair_ranges(fresh[:, :n])
        t1 = time.perf_counter()
        gnss = gnss_distance_matrix_m(lat, lon)
        t2 = time.perf_counter()
        state = FleetState(lat, lon, height, heading, pair, gnss, fresh[:, n], np.ones(n, bool))
        output, laws = control_step(state, laws, params, goal, period)
        t3 = time.perf_counter()
        anchors = frame.to_ned(lat, lon)[:, :2]
        _, loc_state = estimate_target(loc_state, anchors, height, state.target_range_m, now, loc_params)
        t4 = time.perf_counter()

        if k >= 0:
            for part, dt in zip(PARTS, (t1 - t0, t2 - t1, t3 - t2, t4 - t3), strict=True):
                times[part][k] = dt * 1000.0
        for i, ap in enumerate(world.autopilots):
            c = output.command_ned_m_s[i]
            ap.set_setpoint(now, (float(c[0]), float(c[1]), float(c[2])), float(output.yaw_deg[i]))
        world.step_to(now + period)
    assert all(ap.mode is FlightMode.OFFBOARD for ap in world.autopilots), "a vehicle left offboard"
    times["total"] = np.sum([times[p] for p in PARTS], axis=0)
    return times


def _ticks_for(n: int, ticks: int) -> int:
    """Fewer ticks where one tick is slow, so every size stays within TIME_BUDGET_S."""
    probe = measure(n, 10)
    per_tick_s = max(float(np.median(probe["total"])) / 1000.0, 1e-6) * 3  # the World and sensors too
    return max(100, min(ticks, int(TIME_BUDGET_S / per_tick_s)))


def run(args: argparse.Namespace) -> Section:
    sizes = tuple(int(s) for s in args.sizes.split(",")) if args.sizes else SIZES
    columns = ["N", "ticks", *[f"{p} p50 / p99 ms" for p in PARTS], "total p50 ms", "total p99 ms",
               "share of a 50 ms tick (p99)"]
    rows, medians, data = [], [], {}
    measure(sizes[0], 100)  # warm up: imports, caches, the CPU's clock
    for n in sizes:
        ticks = _ticks_for(n, args.ticks)
        times = measure(n, ticks)
        total = times["total"]
        medians.append(percentile(total, 50))
        data[n] = {p: {"p50": percentile(times[p], 50), "p99": percentile(times[p], 99)} for p in (*PARTS, "total")}
        rows.append([
            str(n), str(ticks),
            *[f"{fmt(percentile(times[p], 50), 3)} / {fmt(percentile(times[p], 99), 3)}" for p in PARTS],
            fmt(percentile(total, 50), 3), fmt(percentile(total, 99), 3),
            f"{percentile(total, 99) / 50.0:.0%}",
        ])
        print(f"control: N={n} done ({ticks} ticks)", flush=True)
    growth = []
    for (n0, m0), (n1, m1) in zip(zip(sizes, medians, strict=True), list(zip(sizes, medians, strict=True))[1:],
                                  strict=False):
        exponent = math.log(m1 / m0) / math.log(n1 / n0) if m0 > 0 and m1 > 0 else math.nan
        growth.append(f"N {n0} -> {n1}: median x{m1 / m0:.1f} (~ N^{exponent:.2f})")
    curve = text_curve([f"N={n}" for n in sizes], medians, "ms (median total)")
    parts_growth = []
    for p in PARTS:
        a, b = data[sizes[0]][p]["p50"], data[sizes[-1]][p]["p50"]
        if a > 0 and b > 0 and len(sizes) > 1:
            parts_growth.append(f"{p} ~ N^{math.log(b / a) / math.log(sizes[-1] / sizes[0]):.2f}")
    body = (
        "Per tick, mode track, one snapshot of a flying fleet (scenario line, start square, seed 1); "
        "p50 / p99 over the ticks shown, after "
        f"{WARMUP_TICKS} warm-up ticks. Parts: `ranging` = UWB gate + freshness + pair fusion, "
        "`gnss` = GNSS distance matrix, `laws` = `control_step`, `localize` = `estimate_target`.\n\n"
        + markdown_table(columns, rows)
        + "\n\nGrowth of the median total: " + "; ".join(growth)
        + f".\nPer part, N {sizes[0]} -> {sizes[-1]}: " + ", ".join(parts_growth) + ".\n\n" + curve
    )
    section = Section("Control step (one tick's computation)", "python -m bench control", body, data={"sizes": data})
    return section


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--ticks", type=int, default=600, help="timed ticks per fleet size (fewer if slow)")
    parser.add_argument("--sizes", default="", help="comma-separated fleet sizes [default: 4,16,64,256]")
