"""Helpers for the sensor emulator tests: a World that stands still, its true ranges, an emulator in a process."""

from __future__ import annotations

import asyncio
import json
import socket
import sys
import time
import tomllib
from collections.abc import Callable, Sequence
from dataclasses import replace
from typing import Any

import numpy as np

from fleetctl.config import FleetConfig, SimConfig, config_from_mapping
from fleetctl.sensors.serial_port import SerialReader
from fleetctl.sim.emulate.sensor_emulator import SensorEmulator, SensorEmulatorOptions, hold_in_air
from fleetctl.sim.scenarios import BodyMotion, start_positions
from fleetctl.sim.sensors import SimSensors
from fleetctl.sim.tag import Tag
from fleetctl.sim.world import World
from tests.child_process import ServedChild

BODY_NED_M = np.array([1.0, 2.0, 0.0])  # the tag, standing still on the ground


def still_sensors(n: int = 3, *, nlos_prob: float = 0.0, height_m: float = 5.0, seed: int = 0) -> SimSensors:
    """SimSensors on a World of ``n`` vehicles held at ``height_m`` in a 10 m polygon and a tag at rest.

    The tag is a circle scenario at 0 m/s, so every true range is constant while the World runs.
    """
    rng = np.random.default_rng(seed)
    sim = replace(SimConfig(), uwb_nlos_prob=nlos_prob)
    tag = Tag("circle", seed, 0.05)
    tag.motion = BodyMotion("circle", rng, circle_speed_m_s=0.0)
    tag.pos_ned_m = BODY_NED_M.copy()
    world = World(sim, start_positions("square", n, rng), np.zeros(n), tag)
    hold_in_air(world, height_m)
    return SimSensors(world, np.random.default_rng(seed + 1))


def true_ranges_m(world: World) -> np.ndarray:
    """``[i, k]``: the 3-D distance from vehicle i to vehicle k (k < N) or to the tag (k == N)."""
    assert world.body_pos_ned_m is not None
    nodes = np.vstack([world.pos_ned_m, world.body_pos_ned_m])
    return np.linalg.norm(world.pos_ned_m[:, None, :] - nodes[None, :, :], axis=-1)


def closed_port() -> int:
    """A loopback port nothing listens on (bound, then released)."""
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def config_of(toml_text: str) -> FleetConfig:
    return config_from_mapping(tomllib.loads(toml_text), source="test fleet file")


async def wait_until(condition: Callable[[], bool], timeout_s: float = 3.0) -> None:
    deadline = time.monotonic() + timeout_s
    while not condition():
        assert time.monotonic() < deadline, "condition not met in time"
        await asyncio.sleep(0.005)


async def wait_connected(emulator: SensorEmulator, readers: Sequence[SerialReader[Any]]) -> None:
    """Until every reader's open returned and the emulator accepted every one of them.

    The kernel completes a loopback connect before the emulator's loop accepts it, so a reader can
    be connected while the emulator does not yet know the client (and would send it nothing).
    """
    urls = {r.url for r in readers}
    ports = [p for i, p in enumerate(emulator.laser_ports) if emulator.laser_url(i) in urls]
    ports += [p for i, p in enumerate(emulator.uwb_ports) if emulator.uwb_url(i) in urls]
    await wait_until(lambda: all(r.connected for r in readers) and all(p.clients for p in ports))


async def step_for(emulator: SensorEmulator, steps: int, dt_s: float = 0.05, pause_s: float = 0.005) -> None:
    """Step the World ``steps`` times by ``dt_s`` (one sensor sample each at 20 Hz), faster than real time."""
    t0 = emulator.world.t_s
    for k in range(1, steps + 1):
        emulator.step(t0 + k * dt_s)
        await asyncio.sleep(pause_s)


class SensorEmulatorProcess:
    """:func:`still_sensors` served in real time by a :class:`SensorEmulator` in a process of its own
    (:class:`~tests.child_process.ServedChild`).

    A thread of the test process would starve with it on a busy machine and stop sending, so the
    readings would go stale; from its own process it keeps streaming while the test is stalled, and
    a stall only delays reading frames that are stamped when read. The World stands still, so this
    process's copy of it (``world``, same seed) holds the served World's true ranges.
    """

    def __init__(self, n: int = 3, *, nlos_prob: float = 0.0) -> None:
        self.world = still_sensors(n, nlos_prob=nlos_prob).world
        self._child = ServedChild("tests.sensors.emulated", str(n), str(nlos_prob), what="the sensor emulator")
        self._served: dict[str, Any] = {}

    def __enter__(self) -> SensorEmulatorProcess:
        self._served = self._child.start()  # once every port is bound
        return self

    def __exit__(self, exc_type: type[BaseException] | None, *exc: object) -> None:
        self._child.stop(check=exc_type is None)  # it fails the test if the emulator stopped streaming

    def laser_url(self, index: int) -> str:
        return str(self._served["laser_urls"][index])

    def fleet_toml(self) -> str:
        return str(self._served["fleet_toml"])


async def _serve_until_stdin_ends(n: int, nlos_prob: float) -> None:
    options = SensorEmulatorOptions(junk_prob=0.0, step_world_realtime=True)
    emulator = SensorEmulator(still_sensors(n, nlos_prob=nlos_prob), laser_base_port=0, options=options)
    async with emulator:
        urls = [emulator.laser_url(i) for i in range(n)]
        print(json.dumps({"fleet_toml": emulator.fleet_toml(), "laser_urls": urls}), flush=True)
        await asyncio.to_thread(sys.stdin.read)
        emulator.check()


if __name__ == "__main__":
    asyncio.run(_serve_until_stdin_ends(int(sys.argv[1]), float(sys.argv[2])))
