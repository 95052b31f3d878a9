"""The MAVSDK floor: what fleetctl's MAVSDK links cost before any law runs.

    python -m bench mavsdk-floor [--duration 15] [--sizes 4,8,16,32,64]

The real path's targets compare fleetctl's CPU with a bare pymavlink ground station (``bench/floor.py``). This
measures, against the same emulator, how much of fleetctl's CPU its MAVSDK backend spends with
no laws, no log and no console, in three steps, each a process of its own
(``python -m bench.mavsdk_floor --client``):

- ``links``: the fleet's one ``Mavsdk`` with a connection per vehicle, each system's plugins and
  the stream rates fleetctl asks for (``open_link``, ``raise_rates``), and no subscription:
  MAVSDK's own receive path (its threads parse every message; docs/mavsdk-fleet.md);
- ``subscribed``: ``connect_fleet`` as a flight connects, so also every telemetry subscription
  into the cache, each message a callback into Python on MAVSDK's callback thread;
- ``setpoints``: as ``subscribed``, and a velocity setpoint to every vehicle at 20 Hz through
  ``MavsdkVehicle.set_velocity_ned`` on the loop's schedule (its value changing each tick): what
  the pymavlink floor does, done through fleetctl's backend.

CPU = ``time.process_time()`` of the process (every thread, MAVSDK's included) over the window.
"""

from __future__ import annotations

import argparse
import asyncio
import json
import math
import os
import sys
import tempfile
import time
from pathlib import Path

from bench import floor
from bench.common import Section, fmt, free_udp_base_port, markdown_table, proc_sample
from bench.emulated_hover import fleet_file
from bench.procs import emulator, python_module, started, wait_for_line
from fleetctl.clock import WallClock
from fleetctl.config import FleetConfig, load_config
from fleetctl.drivers.mavsdk.connect import connect_fleet, distance_sensor_hz
from fleetctl.drivers.mavsdk.link import MavsdkLink, open_link, raise_rates
from fleetctl.drivers.mavsdk.network import MavsdkNetwork

VARIANTS = ("links", "subscribed", "setpoints")
RATE_HZ = 20.0
CONNECT_TIMEOUT_S = 60.0
WARM_S = 1.0  # after connecting, before the window: the rates asked for take effect


async def _links(config: FleetConfig) -> tuple[list[MavsdkLink], MavsdkNetwork]:
    """Variant ``links``: connections, plugins and rates, no subscription."""
    network = MavsdkNetwork()
    network.acquire()
    links = []
    for v in config.vehicles:
        links.append(await open_link(v.id, v.url, CONNECT_TIMEOUT_S, network))
    rate, laser_rate = config.mission.rate_hz, distance_sensor_hz(config)
    for v, link in zip(config.vehicles, links, strict=True):
        await raise_rates(v.id, v.url, link.telemetry, rate, laser_rate if v.laser == "mavlink" else 0.0)
    return links, network


async def _client(config_path: Path, variant: str, duration_s: float) -> dict:
    config = load_config(config_path)
    clock = WallClock()
    vehicles: list = []
    links: list[MavsdkLink] = []
    network: MavsdkNetwork | None = None
    if variant == "links":
        links, network = await _links(config)
    else:
        vehicles = await connect_fleet(config, clock.now, timeout_s=CONNECT_TIMEOUT_S)
    await asyncio.sleep(WARM_S)
    period = 1.0 / RATE_HZ
    cpu0, t0 = time.process_time(), clock.now()
    k = 0
    while (scheduled := t0 + k * period) < t0 + duration_s:
        await clock.sleep_until(scheduled)
        if variant == "setpoints":
            value = 0.001 * (k % 10)
            for v in vehicles:
                await v.set_velocity_ned(value, 0.0, 0.0, 0.0)
        k += 1
    wall = clock.now() - t0
    cpu = time.process_time() - cpu0
    valid = sum(v.telemetry().is_valid for v in vehicles)
    peak = proc_sample(os.getpid())
    for v in vehicles:
        await v.close()
    for link in links:
        link.close()
    if network is not None:
        network.release()
    return {"n": len(config.vehicles), "variant": variant, "wall_s": wall, "cpu_s": cpu, "ticks": k,
            "valid_telemetry": valid, "peak_rss_mb": peak.peak_rss_mb if peak else math.nan}


def fly(n: int, variant: str, duration_s: float, directory: Path) -> dict:
    base = free_udp_base_port(n)
    config = fleet_file(n, base, directory / f"mavsdk-floor-n{n}.toml")
    with emulator(n, base, directory / f"mavsdk-floor-arrivals-n{n}-{variant}.npz", directory) as emu:
        wait_for_line(emu, "ready", 30.0)
        argv = python_module("bench.mavsdk_floor", "--client", "--config", str(config), "--variant", variant,
                             "--duration", f"{duration_s:g}")
        with started(f"mavsdk-floor-n{n}-{variant}", argv, directory) as cl:
            code = cl.proc.wait(CONNECT_TIMEOUT_S + 30.0 + duration_s)
            out, err = cl.stdout(), cl.stderr()
    if code != 0 or not out.strip():
        raise RuntimeError(f"mavsdk floor N = {n} {variant}: exit {code}: {err[-2000:]}")
    return json.loads(out.strip().splitlines()[-1])


def run(args: argparse.Namespace, pymavlink_floor: dict[int, float] | None = None) -> Section:
    """``pymavlink_floor``: its CPU per vehicle (ms/s) by N, for the ratio column."""
    sizes = tuple(int(s) for s in args.sizes.split(",")) if args.sizes else floor.SIZES
    columns = ["N", *(f"{v} ms/s per vehicle" for v in VARIANTS), "setpoints x pymavlink floor",
               "peak RSS MB (setpoints)"]
    rows, per_vehicle = [], {}
    with tempfile.TemporaryDirectory(prefix="bench-mavsdk-floor-") as tmp:
        for n in sizes:
            results = {v: fly(n, v, args.duration, Path(tmp)) for v in VARIANTS}
            ms = {v: 1000.0 * r["cpu_s"] / r["wall_s"] / n for v, r in results.items()}
            per_vehicle[n] = ms
            ratio = ms["setpoints"] / pymavlink_floor[n] if pymavlink_floor and n in pymavlink_floor else math.nan
            rows.append([str(n), *(fmt(ms[v], 2) for v in VARIANTS), fmt(ratio, 1),
                         fmt(results["setpoints"]["peak_rss_mb"], 0)])
            print(f"mavsdk floor: N={n}: " + ", ".join(f"{v} {ms[v]:.2f}" for v in VARIANTS) + " ms/s per vehicle",
                  file=sys.stderr, flush=True)
    body = (
        f"fleetctl's MAVSDK backend with no laws, no log and no console (`bench/mavsdk_floor.py`), {args.duration:g} s "
        "per N and step against the same emulator process, each step a process of its own: `links` = the fleet's "
        "one `Mavsdk`, a connection per vehicle and the stream rates fleetctl asks for, no subscription (MAVSDK's "
        "own receive path); `subscribed` = `connect_fleet` as a flight connects (every telemetry subscription into "
        "the cache: a ctypes callback into Python per message); `setpoints` = that and a velocity setpoint to every "
        "vehicle at 20 Hz through `MavsdkVehicle.set_velocity_ned` (what the pymavlink floor does). CPU = "
        "`time.process_time()` of the process over the window, per vehicle; 'x pymavlink floor' = the `setpoints` "
        "step over the floor below at the same N.\n\n" + markdown_table(columns, rows)
    )
    return Section("MAVSDK floor: fleetctl's links without the laws", "python -m bench mavsdk-floor", body,
                   data={"per_vehicle_ms_s": per_vehicle})


add_arguments = floor.add_arguments  # the same sizes, and seconds per size (here: per step)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--client", action="store_true", help="be the ground station (the benchmark runs this)")
    parser.add_argument("--config", type=Path)
    parser.add_argument("--variant", choices=VARIANTS, default="setpoints")
    add_arguments(parser)
    args = parser.parse_args(argv)
    if args.client:
        print(json.dumps(asyncio.run(_client(args.config, args.variant, args.duration))), flush=True)
        return 0
    print(run(args).markdown())
    return 0


if __name__ == "__main__":
    sys.exit(main())
