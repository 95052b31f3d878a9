"""``fleetctl emulate``: one simulated World served as a real fleet on loopback.

Its vehicles speak MAVLink 2 over UDP like PX4 SITL instances (``sim/emulator.py``) and, unless
``sensors=False``, their lasers and UWB modules stream their real wire formats over TCP
(``sim/sensor_emulator.py``), both fed by the same World, so that a fleet file pointing at these
ports flies through fleetctl's real drivers: mavsdk, pyserial, the decoders.
"""

from __future__ import annotations

import asyncio
import contextlib
import signal
from collections.abc import Callable
from pathlib import Path

from rich.console import Console

from fleetctl.config import ConfigError
from fleetctl.sim.emulate.emulator import Emulator, run_emulator
from fleetctl.sim.emulate.sensor_emulator import SensorEmulator, run_sensor_emulator

__all__ = ["run_emulate_command", "run_rehearsal"]


async def run_rehearsal(
    vehicles: int,
    base_port: int,
    sensor_port: int,
    scenario: str,
    seed: int,
    stop: asyncio.Event,
    on_start: Callable[[str], None],
    sensors: bool = True,
    sensors_only: bool = False,
) -> None:
    """Serve the emulated fleet until ``stop`` is set; ``on_start`` gets the fleet file's text."""
    if sensors_only:
        await run_sensor_emulator(
            vehicles, sensor_port, scenario, seed, stop, on_start=lambda emu: on_start(emu.fleet_toml(base_port))
        )
        return
    if not sensors:
        await run_emulator(vehicles, base_port, scenario, seed, stop, on_start=lambda emu: on_start(emu.fleet_toml()))
        return
    emulator = Emulator(vehicles, base_port, scenario, seed)
    emulator.start()
    try:
        serving = SensorEmulator(emulator.fleet.sensors, laser_base_port=sensor_port, lock=emulator.lock)
        async with serving:
            on_start(serving.fleet_toml(base_port))
            while not stop.is_set():
                if not emulator.running:
                    raise RuntimeError("emulator thread stopped") from emulator.error
                serving.check()
                with contextlib.suppress(TimeoutError):
                    await asyncio.wait_for(stop.wait(), timeout=0.5)
    finally:
        emulator.stop()


def run_emulate_command(
    vehicles: int,
    base_port: int,
    sensor_port: int,
    scenario: str,
    seed: int,
    *,
    no_sensors: bool,
    sensors_only: bool,
    write_config: Path | None,
) -> int:
    """``fleetctl emulate``: serve until Ctrl-C (or SIGTERM); print the fleet file (and write it to
    ``write_config``) once the fleet is up. Returns the exit code; a port in use is a ConfigError."""
    if no_sensors and sensors_only:
        raise ConfigError("--no-sensors and --sensors-only exclude each other")
    out = Console(highlight=False)

    def started(toml: str) -> None:
        if write_config is not None:
            write_config.write_text(toml + "\n")
        out.print(toml, markup=False, soft_wrap=True)  # never wrapped: a pasted copy must be the TOML
        Console(stderr=True).print(
            f"emulating {vehicles} vehicles; fly them with `fleetctl hover --config FILE --yes`. Ctrl-C stops.",
            markup=False,
        )

    async def serve() -> None:
        stop = asyncio.Event()
        loop = asyncio.get_running_loop()
        with contextlib.suppress(NotImplementedError, RuntimeError):
            loop.add_signal_handler(signal.SIGINT, stop.set)
            loop.add_signal_handler(signal.SIGTERM, stop.set)
        await run_rehearsal(
            vehicles, base_port, sensor_port, scenario, seed, stop, started,
            sensors=not no_sensors, sensors_only=sensors_only,
        )

    try:
        asyncio.run(serve())
    except OSError as exc:
        raise ConfigError(f"emulate: {exc}") from None
    return 0
