"""The real path in real time: ``fleetctl hover`` (MAVSDK, wall clock, watchdog) against the
emulated PX4 fleet on UDP loopback, N = 4, 8, 16, 32, 64.

    python -m bench realpath [--duration 30] [--sizes 4,8,16,32,64]

Per N: loopback ports it picks free, the emulator in a process of its own
(``bench/emulator_proc.py``: ``fleetctl emulate``'s MAVLink vehicles, recording every setpoint's
arrival), a fleet file for it (``emulated_fleet_toml``), then, as a subprocess,

    fleetctl hover --config <fleet.toml> --yes --duration 30 --log <log> --end-action hold

(``hold`` rather than ``land``: the landing adds nothing to the measurement and ~8 s per N.)
While it flies, the driver samples ``/proc/<pid>`` of the fleetctl process (CPU user + system of
all its threads, mavsdk's included; peak RSS ``VmHWM``; threads) and tails the flight log to see
when the mission phase starts and ends. Reported over the mission phase: the achieved tick rate,
``late_ms`` p50 / p99 / max and missed ticks (from the log), fleetctl's CPU seconds per second of
flight (also per vehicle), its peak RSS, and, from the emulator's record (from 1 s into the
mission), how often each vehicle received a setpoint and the inter-arrival time of the setpoints
whose value changed. Every process is stopped by its handle when a size is done.

N >= 16 fly with the separation failsafes effectively off (see ``bench/sim_speed.py``: the law
packs that many vehicles closer than the 1 m floor and every vehicle would hold).
"""

from __future__ import annotations

import argparse
import math
import signal
import sys
import tempfile
import time
from pathlib import Path

from bench.common import Section, free_udp_base_port
from bench.emulated_hover import RELAXED_FROM_N, RELAXED_SAFETY, GroundStation, apply_profile, fleet_file, fleetctl_argv
from bench.flight_result import Flight, FlightRun, flight_result, flights_table
from bench.log_tail import POLL_S, LogTail, stuck_reason
from bench.procs import emulator, started, stop, wait_for_line
from bench.realpath_profile import PROFILE_DATA, profile
from fleetctl.flightlog import read_flight_log

__all__ = ["Flight", "LogTail", "add_arguments", "fly", "run", "run_flights", "section"]

SIZES = (4, 8, 16, 32, 64)
# flown again with the sensor emulator: UWB ranges, so no GNSS fallback. Not N = 32: its start spans
# more than the UWB's reach ([sim] uwb_max_range_m = 100), preflight fails "no fresh range" and refuses
SENSOR_SIZES = (4, 8, 16)
FORWARD_SIZES = (4, 16)  # flown again with --forward to a ground station's socket: what forwarding costs


def fly(n: int, duration_s: float, directory: Path, sensors: bool = False, forward: bool = False) -> Flight:
    base = free_udp_base_port(n)
    tag = f"n{n}-sensors" if sensors else f"n{n}-forward" if forward else f"n{n}"
    config = directory / f"fleet-{tag}.toml"
    if not sensors:
        fleet_file(n, base, config)
    log = directory / f"hover-{tag}.jsonl"
    arrivals = directory / f"arrivals-{tag}.npz"
    with emulator(n, base, arrivals, directory, config if sensors else None) as emu:
        wait_for_line(emu, "ready", 30.0)
        if sensors and n >= RELAXED_FROM_N:
            config.write_text(config.read_text() + RELAXED_SAFETY)
        apply_profile(config)
        tail = LogTail(log)
        start = time.monotonic()
        why = ""
        with GroundStation() as gcs, started(
            f"fleetctl-{tag}", fleetctl_argv(config, duration_s, log, gcs.url if forward else ""), directory,
            signal.SIGINT,
        ) as fc:
            while fc.proc.poll() is None:
                fc.sample()
                emu.sample()
                tail.poll()
                why = stuck_reason(tail, start, duration_s)
                if why:
                    break
                time.sleep(POLL_S)
            code = stop(fc, signal.SIGINT, grace_s=3.0)
        wall = time.monotonic() - start
        tail.poll()
    # the emulator has written its record now (stopped with SIGTERM on leaving the block)
    flight = flight_result(FlightRun(n, code, wall, why, fc, emu, tail, log, arrivals))
    flight.sensors = sensors
    flight.forwarded_per_s = gcs.datagrams / wall if forward else math.nan
    if log.exists():
        events = read_flight_log(log).events
        flight.fallback_events = sum(1 for e in events if "no fresh UWB range" in e.get("text", ""))
    return flight


def run_flights(sizes: tuple[int, ...], sensor_sizes: tuple[int, ...], duration_s: float,
                forward_sizes: tuple[int, ...] = ()) -> list[Flight]:
    flights = []
    with tempfile.TemporaryDirectory(prefix="bench-realpath-") as tmp:
        runs = [(n, False, False) for n in sizes] + [(n, True, False) for n in sensor_sizes]
        for n, sensors, forward in runs + [(n, False, True) for n in forward_sizes]:
            f = fly(n, duration_s, Path(tmp), sensors, forward)
            flights.append(f)
            kind = " sensors" if sensors else " forward" if forward else ""
            print(f"realpath: N={n}{kind}: {f.tick_rate_hz:.2f} Hz, late p99 "
                  f"{f.late_p99_ms:.2f} ms, CPU {f.cpu_per_s:.3f} s/s{' ' + f.error if f.error else ''} "
                  f"({f.wall_s:.0f} s)", file=sys.stderr, flush=True)
    return flights


def section(flights: list[Flight], duration_s: float, floor: dict[int, float] | None) -> Section:
    body = (
        f"`fleetctl hover` (real MAVSDK path, wall clock, watchdog) against the emulated fleet, mission "
        f"{duration_s:g} s per N (plus connect and climb), end action hold. Over the mission phase: tick rate, "
        "`late_ms` and missed ticks from the flight log; `compute` = the log's `compute_ms` (gather, laws and the "
        "awaited sends of one tick); CPU = user + system of every thread of the fleetctl process from "
        "`/proc/<pid>/stat`, per second of mission (in brackets: over the whole run, when no mission was flown); "
        "`x floor` = fleetctl's CPU per vehicle over the floor's (below) at the same N; peak RSS = `VmHWM`; "
        "threads = the most seen. Emulator side (from 1 s into the mission): "
        "velocity setpoints taken per vehicle per second, all and (in brackets) those whose value changed, and "
        "the inter-arrival time of the changed ones, pooled over the vehicles. '20 Hz held' = tick rate >= "
        "19.9 Hz, no missed tick, late p99 < 5 ms.\n\n" + flights_table(flights, floor)
    )
    notes = []
    for f in flights:
        if f.events:
            notes.append(f"N = {f.n}, the flight's warnings: " + "; ".join(f.events))
    notes.append(f"N >= {RELAXED_FROM_N} fly with `[safety] min_separation_m = 0.0002`, `separation_floor_m = "
                 "0.0001` in their fleet file (see the simulator section).")
    data = {"flights": flights}
    return Section("Real path: fleetctl hover against the emulator (real time)", "python -m bench realpath",
                   body, notes, data)


def _sizes(text: str, default: tuple[int, ...]) -> tuple[int, ...]:
    if text == "none":
        return ()
    return tuple(int(s) for s in text.split(",")) if text else default


def run(args: argparse.Namespace, floor: dict[int, float] | None = None) -> Section:
    flights = run_flights(_sizes(args.sizes, SIZES), _sizes(args.sensor_sizes, SENSOR_SIZES), args.duration,
                          _sizes(getattr(args, "forward_sizes", ""), FORWARD_SIZES))
    result = section(flights, args.duration, floor)
    if args.profile:
        with tempfile.TemporaryDirectory(prefix="bench-profile-") as tmp:
            result.body += "\n\n### Where fleetctl's time goes\n\n" + profile(args.profile, args.duration, Path(tmp))
        result.data["profile"] = dict(PROFILE_DATA)
    return result


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--duration", type=float, default=30.0, help="mission seconds per fleet size")
    parser.add_argument("--sizes", default="", help="comma-separated fleet sizes [default: 4,8,16,32,64]")
    parser.add_argument("--profile", type=int, default=32, help="profile one more flight of this N with py-spy "
                        "[default: 32; 0: none]")
    parser.add_argument("--forward-sizes", default="", help="sizes flown with --forward to a ground station too "
                        "[default: 4,16; none: no such flight]")
    parser.add_argument("--sensor-sizes", default="", help="sizes flown with lasers and UWB over TCP too "
                        "[default: 4,8,16; 'none': none]")
