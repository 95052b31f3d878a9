"""The emulator side of the real-path benchmarks: ``fleetctl emulate``'s MAVLink vehicles in a
process of their own, recording when every velocity setpoint arrived and what it said.

    python -m bench.emulator_proc --vehicles N --base-port P --out arrivals.npz [--seed 1]
                                  [--sensors FLEET_TOML] [--sensor-rate-hz R]

Runs :class:`fleetctl.sim.emulate.emulator.Emulator` (the same World and MAVLink vehicles as ``fleetctl
emulate``; start ``square``, scenario ``hover``). Without ``--sensors`` as ``fleetctl emulate
--no-sensors``: lasers come from PX4's DISTANCE_SENSOR (``laser = "mavlink"``), no UWB. With
``--sensors`` also the lasers and UWB modules on TCP loopback (``SensorEmulator``, ports the OS
picks), as ``fleetctl emulate`` does by default, and the fleet file for them is written to
FLEET_TOML before ``ready``; ``--sensor-rate-hz`` streams every laser and UWB module at R Hz
instead of ``[sim] laser_rate_hz`` / ``uwb_rate_hz`` (at most 200: the World and the sensor
emulator's pump step every 5 ms). Each vehicle's ``on_setpoint`` hook records
(monotonic arrival time, vn, ve, vd, yaw). Prints ``ready`` once it runs; on SIGTERM / SIGINT it
stops and writes ``--out``: per vehicle ``t_<i>`` (seconds, ``time.monotonic()``, the clock the
benchmark driver shares) and ``v_<i>`` (K x 4); ``cpu_s`` (this process, user + system); and the
stream rates the ground station left vehicle 0 at (``rates_msg_id``, ``rates_hz``) with the
message counts it received from it (``received_type``, ``received_count``).
"""

from __future__ import annotations

import argparse
import asyncio
import signal
import sys
import threading
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

from fleetctl.config import FleetConfig
from fleetctl.sim.emulate.emulator import Emulator
from fleetctl.sim.emulate.sensor_emulator import SensorEmulator


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--vehicles", type=int, required=True)
    parser.add_argument("--base-port", type=int, required=True)
    parser.add_argument("--seed", type=int, default=1)
    parser.add_argument("--out", type=Path, required=True)
    parser.add_argument("--sensors", type=Path, default=None, help="also serve lasers and UWB; fleet file here")
    parser.add_argument("--sensor-rate-hz", type=float, default=None, help="every sensor's rate (default: [sim])")
    args = parser.parse_args(argv)

    stop = threading.Event()
    signal.signal(signal.SIGTERM, lambda *_: stop.set())
    signal.signal(signal.SIGINT, lambda *_: stop.set())
    config = FleetConfig()
    if args.sensor_rate_hz is not None:
        config = replace(config, sim=replace(config.sim, laser_rate_hz=args.sensor_rate_hz,
                                             uwb_rate_hz=args.sensor_rate_hz))
    emulator = Emulator(args.vehicles, args.base_port, "hover", args.seed, start="square", config=config)
    arrivals: list[list[tuple[float, float, float, float, float]]] = [[] for _ in emulator.vehicles]
    offset = {"s": 0.0}

    def recorder(index: int):  # noqa: ANN202 - a closure per vehicle
        log = arrivals[index]

        def record(t_s: float, vel: tuple[float, float, float], yaw_deg: float) -> None:
            log.append((t_s + offset["s"], vel[0], vel[1], vel[2], yaw_deg))

        return record

    for i, vehicle in enumerate(emulator.vehicles):
        vehicle.on_setpoint = recorder(i)
    emulator.start()
    offset["s"] = time.monotonic() - emulator.now_s()  # emulator time -> monotonic
    try:
        if args.sensors is not None:
            return asyncio.run(serve_sensors(emulator, args.base_port, args.sensors, stop))
        print("ready", flush=True)
        while not stop.wait(0.2):
            if not emulator.running:
                print(f"emulator thread stopped: {emulator.error!r}", file=sys.stderr)
                return 1
        return 0
    finally:
        emulator.stop()
        data: dict[str, np.ndarray] = {}
        for i, log in enumerate(arrivals):
            arr = np.array(log, float).reshape(-1, 5)
            data[f"t_{i}"] = arr[:, 0]
            data[f"v_{i}"] = arr[:, 1:]
        v0 = emulator.vehicles[0]
        rates = sorted((mid, 1.0 / s) for mid, s in v0.interval_s.items() if s > 0)
        data.update(
            vehicles=np.array(len(arrivals)), cpu_s=np.array(time.process_time()),
            rates_msg_id=np.array([m for m, _ in rates]), rates_hz=np.array([h for _, h in rates]),
            received_type=np.array(list(v0.received)), received_count=np.array(list(v0.received.values())),
        )
        np.savez(args.out, **data)  # type: ignore[arg-type]  # numpy's stub reads **kwds as allow_pickle


async def serve_sensors(emulator: Emulator, base_port: int, fleet_toml: Path, stop: threading.Event) -> int:
    """Serve the emulator's sensors' bytes, write the fleet file, say "ready", and watch the emulator
    thread until ``stop``; 1 if that thread stopped on an error."""
    serving = SensorEmulator(emulator.fleet.sensors, laser_base_port=0, lock=emulator.lock)
    async with serving:
        fleet_toml.write_text(serving.fleet_toml(base_port) + "\n", encoding="utf-8")
        print("ready", flush=True)
        while not stop.is_set():
            if not emulator.running:
                print(f"emulator thread stopped: {emulator.error!r}", file=sys.stderr)
                return 1
            serving.check()
            await asyncio.sleep(0.2)
    return 0


if __name__ == "__main__":
    sys.exit(main())
