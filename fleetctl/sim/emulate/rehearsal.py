"""One simulated World (``fleetctl emulate``, ``commands/emulate.py``) served as a real fleet on loopback.

Its vehicles speak MAVLink 2 over UDP like PX4 SITL instances (``sim/emulator.py``) and, unless
``sensors=False``, their lasers and UWB modules stream their real wire formats over TCP
(``sim/sensor_emulator.py``), both fed by the same World, so that a fleet file pointing at these
ports flies through fleetctl's real drivers: mavsdk, pyserial, the decoders. The reference body's
tag waits for the takeoff (``sim/tag.py``); with ``tag_truth`` its true path is written there.
"""

from __future__ import annotations

import asyncio
import contextlib
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

from fleetctl.sim.emulate.emulator import Emulator, run_emulator
from fleetctl.sim.emulate.sensor_emulator import SensorEmulator, run_sensor_emulator
from fleetctl.sim.scenarios import Scenario

__all__ = ["Rehearsal", "run_rehearsal"]


@dataclass(frozen=True, slots=True)
class Rehearsal:
    """The emulated fleet: ``vehicles`` sending MAVLink to UDP ``base_port + i``, their lasers on TCP
    ``sensor_port + i`` and UWB modules on ``sensor_port + 100 + i``, the body's ``scenario`` and the
    ``seed``; ``sensors`` False: MAVLink only; ``sensors_only``: the sensors without MAVLink;
    ``tag_truth``: where the tag's true path goes while any vehicle is armed (none with ``sensors_only``)."""

    vehicles: int = 4
    base_port: int = 14540
    sensor_port: int = 7001
    scenario: Scenario = Scenario.line  # type: ignore[attr-defined]
    seed: int = 1
    sensors: bool = True
    sensors_only: bool = False
    tag_truth: Path | None = None


async def run_rehearsal(rehearsal: Rehearsal, stop: asyncio.Event, on_start: Callable[[str], None]) -> None:
    """Serve the emulated fleet until ``stop`` is set; ``on_start`` gets the fleet file's text."""
    r = rehearsal
    if r.sensors_only:
        await run_sensor_emulator(
            r.vehicles, r.sensor_port, r.scenario, r.seed, stop,
            on_start=lambda emu: on_start(emu.fleet_toml(r.base_port)),
        )
        return
    if not r.sensors:
        await run_emulator(r.vehicles, r.base_port, r.scenario, r.seed, stop,
                           on_start=lambda emu: on_start(emu.fleet_toml()), tag_truth=r.tag_truth)
        return
    emulator = Emulator(r.vehicles, r.base_port, r.scenario, r.seed, tag_truth=r.tag_truth)
    emulator.start()
    try:
        serving = SensorEmulator(emulator.fleet.sensors, laser_base_port=r.sensor_port, lock=emulator.lock)
        async with serving:
            on_start(serving.fleet_toml(r.base_port))
            while not stop.is_set():
                if not emulator.running:
                    raise RuntimeError("emulator thread stopped") from emulator.error
                serving.check()
                with contextlib.suppress(TimeoutError):
                    await asyncio.wait_for(stop.wait(), timeout=0.5)
    finally:
        emulator.stop()
