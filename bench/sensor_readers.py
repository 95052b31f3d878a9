"""What reading the lasers and UWB modules costs, and where: fleetctl's readers against bare ones.

    python -m bench sensor-readers [--vehicles 4] [--duration 10] [--rate-hz 20]

The real path's target allows fleetctl 0.5x the pymavlink floor more with lasers and UWB over TCP
than without.
Against the sensor emulator of ``python -m bench realpath`` (``bench/emulator_proc.py
--sensors``: every vehicle's TeraRanger Evo and LinkTrack on TCP loopback, at ``--rate-hz``
each, in a process of its own), this process reads every port for ``--duration`` seconds while a
20 Hz asyncio loop takes what came, in five steps one after the other:

- ``fleetctl``: ``SerialSensors`` as a flight opens it (a pyserial reader thread per port,
  decoding in the thread), ``frame()`` every tick;
- ``recv, decode in the thread``: a thread per port doing blocking ``socket.recv`` and feeding
  the same sans-I/O decoder: fleetctl's design without pyserial;
- ``recv, decode at the tick``: the threads only receive and stamp the chunks; the loop feeds
  the decoders every tick;
- ``recv only``: no decoding at all;
- ``idle``: the 20 Hz loop alone, no port open.

CPU = ``time.process_time()`` (every thread) over the window; "per frame" is the CPU above
``idle`` over the frames decoded (``recv only``: over those ``recv, decode at the tick`` decoded).
"""

from __future__ import annotations

import argparse
import asyncio
import socket
import tempfile
import threading
import time
from collections import deque
from collections.abc import Callable
from pathlib import Path
from urllib.parse import urlsplit

from bench.common import Section, fmt, free_udp_base_port, markdown_table
from bench.procs import emulator, wait_for_line
from fleetctl.config import FleetConfig, load_config
from fleetctl.sensors.fleet_sensors import SerialSensors
from fleetctl.sensors.linktrack import LinkTrackDecoder
from fleetctl.sensors.serial_port import Decoder
from fleetctl.sensors.teraranger import EvoDecoder

STEPS = ("fleetctl", "recv, decode in the thread", "recv, decode at the tick", "recv only", "idle")
TICK_S = 0.05
WARM_S = 1.0  # connected, before the window: the first chunks, the decoders' first resync
_RECV_BYTES = 4096


def _ports(config: FleetConfig) -> list[tuple[int, Callable[[], Decoder]]]:
    """Every sensor port of the fleet file, with a fresh decoder for its wire format."""
    ports: list[tuple[int, Callable[[], Decoder]]] = []
    for v in config.vehicles:
        ports.append((urlsplit(v.laser).port, EvoDecoder))
        ports.append((urlsplit(v.uwb).port, LinkTrackDecoder))
    return ports


class _BareReaders:
    """A thread per port: ``socket.recv`` and, with ``decode_in_thread``, the decoder's ``feed``."""

    def __init__(self, ports: list[tuple[int, Callable[[], Decoder]]], decode_in_thread: bool, decode: bool) -> None:
        self.decoders = [make() for _, make in ports]
        self.decode_in_thread, self.decode = decode_in_thread, decode
        self.out: list[deque] = [deque() for _ in ports]
        self.frames = 0  # decoded so far
        self._stop = threading.Event()
        self._sockets = [socket.create_connection(("127.0.0.1", port), timeout=5.0) for port, _ in ports]
        self._threads = [threading.Thread(target=self._run, args=(k,), daemon=True) for k in range(len(ports))]
        for t in self._threads:
            t.start()

    def _run(self, k: int) -> None:
        sock, out, decoder = self._sockets[k], self.out[k], self.decoders[k]
        sock.settimeout(0.1)
        while not self._stop.is_set():
            try:
                data = sock.recv(_RECV_BYTES)
            except TimeoutError:
                continue
            if self.decode_in_thread:
                out.extend(decoder.feed(data, time.monotonic()))
            else:
                out.append((data, time.monotonic()))

    def take(self) -> None:
        """What came since the last tick, decoded here where the threads did not."""
        for k, out in enumerate(self.out):
            items = [out.popleft() for _ in range(len(out))]
            if self.decode_in_thread:
                self.frames += len(items)
            elif self.decode:
                self.frames += sum(len(self.decoders[k].feed(data, stamp)) for data, stamp in items)

    def close(self) -> None:
        self._stop.set()
        for t in self._threads:
            t.join()
        for s in self._sockets:
            s.close()


async def _window(take: Callable[[], object], frames: Callable[[], int], duration_s: float) -> tuple[float, int, float]:
    """(CPU s, frames decoded, wall s) of a 20 Hz loop calling ``take`` every tick, after WARM_S."""
    deadline = time.monotonic() + WARM_S
    while time.monotonic() < deadline:
        take()
        await asyncio.sleep(TICK_S)
    cpu0, t0, frames0 = time.process_time(), time.monotonic(), frames()
    while time.monotonic() - t0 < duration_s:
        take()
        await asyncio.sleep(TICK_S)
    return time.process_time() - cpu0, frames() - frames0, time.monotonic() - t0


async def _step(step: str, config: FleetConfig, duration_s: float) -> tuple[float, int, float]:
    if step == "idle":
        return await _window(lambda: None, lambda: 0, duration_s)
    if step == "fleetctl":
        async with SerialSensors(config, send_evo_init=False) as sensors:
            return await _window(sensors.frame, lambda: sum(p.counters.frames for p in sensors.ports()), duration_s)
    readers = _BareReaders(_ports(config), step == STEPS[1], step != "recv only")
    try:
        return await _window(readers.take, lambda: readers.frames, duration_s)
    finally:
        readers.close()


def run(args: argparse.Namespace) -> Section:
    n, duration_s = args.vehicles, args.duration
    with tempfile.TemporaryDirectory(prefix="bench-sensors-") as tmp:
        directory = Path(tmp)
        fleet_toml = directory / "fleet.toml"
        with emulator(n, free_udp_base_port(n), directory / "arrivals.npz", directory, fleet_toml,
                      args.rate_hz) as emu:
            wait_for_line(emu, "ready", 30.0)
            config = load_config(fleet_toml)
            results = {step: asyncio.run(_step(step, config, duration_s)) for step in STEPS}
    idle_cpu_s_per_s = results["idle"][0] / results["idle"][2]
    decoded_per_s = results[STEPS[2]][1] / results[STEPS[2]][2]  # what "recv only" received, undecoded
    rows = []
    for step in STEPS:
        cpu_s, frames, wall_s = results[step]
        frames_per_s = decoded_per_s if step == "recv only" else frames / wall_s
        above_s_per_s = cpu_s / wall_s - idle_cpu_s_per_s
        per_frame = "-" if step == "idle" else fmt(1e6 * above_s_per_s / frames_per_s, 0)
        rows.append([step, fmt(1e3 * cpu_s / wall_s), fmt(1e3 * above_s_per_s / n),
                     "-" if step == "idle" else fmt(frames_per_s, 0), per_frame])
    body = markdown_table(
        ["step", "CPU ms/s", "above idle, per vehicle ms/s", "frames/s", "us per frame above idle"], rows)
    return Section(
        f"Sensor readers: {n} lasers and {n} UWB modules over TCP, {args.rate_hz:g} Hz each",
        f"python -m bench sensor-readers --vehicles {n} --duration {duration_s:g} --rate-hz {args.rate_hz:g}",
        body,
        data={step: results[step] for step in STEPS},
    )


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--vehicles", type=int, default=4, help="how many vehicles' sensors (2 ports each)")
    parser.add_argument("--duration", type=float, default=10.0, help="seconds of each step's window")
    parser.add_argument("--rate-hz", type=float, default=20.0, help="every sensor's rate, at most 200 (the emulator's)")
