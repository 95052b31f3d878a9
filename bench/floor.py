"""The floor: the least a ground station must do to fly N vehicles at 20 Hz, doing no control.

    python -m bench floor [--duration 15] [--sizes 4,8,16,32,64]

A minimal pymavlink ground station (:func:`client`, run as ``python -m bench.floor --client``)
against the same emulator process as ``python -m bench realpath``: one UDP socket per vehicle,
listening where the vehicle sends (as MAVSDK's ``udpin://``); it asks for the stream rates that
fleetctl's MAVSDK backend leaves the vehicles at (GLOBAL_POSITION_INT and DISTANCE_SENSOR
20 Hz, EXTENDED_SYS_STATE 5 Hz: the same traffic in), sends a HEARTBEAT a second, decodes every
message and keeps each vehicle's latest position, and sends every vehicle a velocity
SET_POSITION_TARGET_LOCAL_NED at 20 Hz on the schedule t0 + k / 20 (its value changes every
tick, so the emulator's record counts each). One thread, ``select``. Its CPU per vehicle
(``time.process_time`` over the measured window) is the floor fleetctl's is compared with.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import select
import socket
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
from pymavlink.dialects.v20 import common as mavlink

from bench.arrivals import setpoint_stats
from bench.common import Section, fmt, free_udp_base_port, markdown_table, percentile, proc_sample
from bench.procs import emulator, python_module, started, wait_for_line

SIZES = (4, 8, 16, 32, 64)
RATE_HZ = 20.0
# what fleetctl's MAVSDK backend leaves each emulated vehicle at (the emulator's record of its
# stream intervals after a fleetctl flight); the other streams keep their defaults in both cases
STREAMS_HZ = {
    mavlink.MAVLINK_MSG_ID_GLOBAL_POSITION_INT: 20.0,
    mavlink.MAVLINK_MSG_ID_DISTANCE_SENSOR: 20.0,
    mavlink.MAVLINK_MSG_ID_EXTENDED_SYS_STATE: 5.0,
}
VELOCITY_ONLY = 0b111 | (0b111 << 6) | (1 << 10) | (1 << 11)  # type_mask: ignore position, accel, yaw, yaw rate


class _Link:
    def __init__(self, port: int) -> None:
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", port))
        self.sock.setblocking(False)
        self.mav = mavlink.MAVLink(None, srcSystem=245, srcComponent=190)
        self.mav.robust_parsing = True
        self.peer: tuple[str, int] | None = None
        self.sys_id = 0
        self.position: tuple[float, float, float] | None = None
        self.positions = 0

    def receive(self) -> None:
        while True:
            try:
                data, self.peer = self.sock.recvfrom(65535)
            except (BlockingIOError, InterruptedError):
                return
            for msg in self.mav.parse_buffer(data) or []:
                self.sys_id = msg.get_srcSystem()
                if msg.get_type() == "GLOBAL_POSITION_INT":
                    self.position = (msg.lat * 1e-7, msg.lon * 1e-7, msg.relative_alt * 1e-3)
                    self.positions += 1

    def send(self, msg: mavlink.MAVLink_message) -> None:
        if self.peer is None:
            return
        buf = msg.pack(self.mav)
        self.mav.seq = (self.mav.seq + 1) % 256
        self.sock.sendto(buf, self.peer)


def _receive(by_fd: dict[int, _Link], timeout_s: float) -> None:
    """What arrives on any link within ``timeout_s``."""
    readable, _, _ = select.select(list(by_fd), [], [], timeout_s)
    for fd in readable:
        by_fd[fd].receive()


def _connect(links: list[_Link], heartbeat: mavlink.MAVLink_message) -> None:
    """Wait for every vehicle's position, set its streams, and let them run for a second."""
    by_fd = {link.sock.fileno(): link for link in links}
    deadline = time.monotonic() + 30.0
    while not all(link.position is not None for link in links):  # positions flow once the estimator settled
        if time.monotonic() > deadline:
            raise RuntimeError("floor: not every vehicle sent a position within 30 s")
        _receive(by_fd, 0.05)
    for link in links:
        link.send(heartbeat)
        for mid, hz in STREAMS_HZ.items():
            link.send(mavlink.MAVLink_command_long_message(
                link.sys_id, 1, mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, 0, mid, 1e6 / hz, 0, 0, 0, 0, 0))
    warm_until = time.monotonic() + 1.0
    while time.monotonic() < warm_until:
        _receive(by_fd, 0.05)
    for link in links:
        link.positions = 0


def client(base_port: int, n: int, duration_s: float) -> dict:
    """Connect to N vehicles, set the streams, then fly the measured window; the numbers as a dict."""
    links = [_Link(base_port + i) for i in range(n)]
    by_fd = {link.sock.fileno(): link for link in links}
    heartbeat = mavlink.MAVLink_heartbeat_message(mavlink.MAV_TYPE_GCS, mavlink.MAV_AUTOPILOT_INVALID, 0, 0, 0, 3)
    _connect(links, heartbeat)
    period = 1.0 / RATE_HZ
    cpu0, t0 = time.process_time(), time.monotonic()
    late_ms: list[float] = []
    k = 0
    missed = 0
    next_heartbeat = t0
    while True:
        scheduled = t0 + k * period
        now = time.monotonic()
        if now >= scheduled:
            late_ms.append((now - scheduled) * 1000.0)
            value = 0.001 * (k % 10)
            for link in links:
                link.send(mavlink.MAVLink_set_position_target_local_ned_message(
                    int((now - t0) * 1000), link.sys_id, 1, mavlink.MAV_FRAME_LOCAL_NED, VELOCITY_ONLY,
                    0, 0, 0, value, 0.0, 0.0, 0, 0, 0, 0, 0))
            if now >= next_heartbeat:
                for link in links:
                    link.send(heartbeat)
                next_heartbeat += 1.0
            k += 1
            behind = time.monotonic() - (t0 + k * period)
            if behind > period:
                skipped = int(behind // period)
                k += skipped
                missed += skipped
            if t0 + k * period > t0 + duration_s:
                break
            continue
        _receive(by_fd, max(0.0, scheduled - time.monotonic()))
    wall = time.monotonic() - t0
    cpu = time.process_time() - cpu0
    for link in links:
        link.sock.close()
    peak = proc_sample(os.getpid())
    return {
        "n": n, "wall_s": wall, "cpu_s": cpu, "window": [t0, t0 + wall], "ticks": len(late_ms), "missed": missed,
        "late_p50_ms": percentile(late_ms, 50), "late_p99_ms": percentile(late_ms, 99),
        "late_max_ms": max(late_ms), "positions_hz": float(np.mean([x.positions for x in links])) / wall,
        "peak_rss_mb": peak.peak_rss_mb if peak else math.nan,  # VmHWM (ru_maxrss keeps the parent's over exec)
    }


def fly(n: int, duration_s: float, directory: Path) -> dict:
    base = free_udp_base_port(n)
    arrivals = directory / f"floor-arrivals-n{n}.npz"
    with emulator(n, base, arrivals, directory) as emu:
        wait_for_line(emu, "ready", 30.0)
        argv = python_module("bench.floor", "--client", "--base-port", str(base), "--vehicles", str(n),
                             "--duration", f"{duration_s:g}")
        with started(f"floor-n{n}", argv, directory) as fl:
            fl.proc.wait(60.0 + duration_s)
            out = fl.stdout()
    result = json.loads(out.strip().splitlines()[-1])
    stats = setpoint_stats(arrivals, result["window"][0] + 1.0, result["window"][1])
    result["setpoints"] = stats
    return result


def run(args: argparse.Namespace) -> Section:
    sizes = tuple(int(s) for s in args.sizes.split(",")) if args.sizes else SIZES
    columns = ["N", "ticks", "late p50 / p99 / max ms", "missed", "CPU s/s", "per vehicle ms/s", "peak RSS MB",
               "positions /vehicle/s", "setpoints /vehicle/s (changed)", "changed gap p50 / p99 ms"]
    rows, per_vehicle = [], {}
    with tempfile.TemporaryDirectory(prefix="bench-floor-") as tmp:
        for n in sizes:
            r = fly(n, args.duration, Path(tmp))
            cpu_per_s = r["cpu_s"] / r["wall_s"]
            per_vehicle[n] = 1000.0 * cpu_per_s / n
            sp = r["setpoints"]
            rows.append([
                str(n), str(r["ticks"]), f"{fmt(r['late_p50_ms'])} / {fmt(r['late_p99_ms'])} / {fmt(r['late_max_ms'])}",
                str(r["missed"]), fmt(cpu_per_s, 3), fmt(per_vehicle[n], 2), fmt(r["peak_rss_mb"], 0),
                fmt(r["positions_hz"], 1), f"{fmt(sp.per_vehicle_hz, 1)} ({fmt(sp.changed_hz, 1)})",
                f"{fmt(sp.changed_gap_p50_ms, 1)} / {fmt(sp.changed_gap_p99_ms, 1)}",
            ])
            print(f"floor: N={n}: {cpu_per_s:.3f} CPU s/s", file=sys.stderr, flush=True)
    body = (
        f"A minimal pymavlink ground station (`bench/floor.py`, one thread, `select`), {args.duration:g} s per N "
        "against the same emulator process: the same stream rates as fleetctl asks for, every message decoded, "
        "a velocity setpoint to every vehicle at 20 Hz, no control, no log. CPU = `time.process_time()` of the "
        "process over the window.\n\n" + markdown_table(columns, rows)
    )
    return Section("Floor: a minimal pymavlink ground station", "python -m bench floor", body,
                   data={"per_vehicle_ms_s": per_vehicle})


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--duration", type=float, default=15.0, help="measured seconds per fleet size")
    parser.add_argument("--sizes", default="", help="comma-separated fleet sizes [default: 4,8,16,32,64]")


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--client", action="store_true", help="be the ground station (the benchmark runs this)")
    parser.add_argument("--base-port", type=int)
    parser.add_argument("--vehicles", type=int)
    add_arguments(parser)
    args = parser.parse_args(argv)
    if args.client:
        print(json.dumps(client(args.base_port, args.vehicles, args.duration)), flush=True)
        return 0
    print(run(args).markdown())
    return 0


if __name__ == "__main__":
    sys.exit(main())
