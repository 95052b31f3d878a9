"""Byte-level sensor emulators: every vehicle's TeraRanger Evo and LinkTrack module on TCP loopback.

For vehicle i of a World, a TCP server on ``laser_base_port + i`` streams its Evo's binary frames
(``laser_stream.py``) and one on ``uwb_base_port + i`` its LinkTrack NodeFrame3 (or NodeFrame2)
frames (``uwb_stream.py``), encoded with the encoders of ``sensors/teraranger.py`` and
``sensors/linktrack.py``; the ports, their clients and the junk between frames are
``sensor_ports.py``. Read them with pyserial URLs ``socket://127.0.0.1:P``
(:meth:`SensorEmulator.vehicle_toml_lines`). Base port 0 lets the OS pick every port (tests); the
ports bound are in :attr:`SensorEmulator.laser_ports` / ``uwb_ports``.

Values: the emulator does not model noise itself. It samples a :class:`SimSensors` on the same
World, so the readings carry exactly the simulator's laser noise, UWB noise, non-line-of-sight
bias and dropouts, at its rates (``[sim] laser_rate_hz``, ``uwb_rate_hz``). A reading is sent once,
when the SimSensors takes it. Before a frame, with probability ``junk_prob``, comes a run of
1..``junk_max_bytes`` junk bytes that cannot be read as a frame.

The emulator drives nothing: the World is stepped by whoever owns it (the MAVLink emulator's
thread, a test, or :meth:`SensorEmulator.step`); the streaming task samples it every
``pump_period_s`` under ``lock`` (pass the owner's lock when another thread steps the World). Only
run standalone (``fleetctl emulate --sensors-only``, :func:`run_sensor_emulator`) does
``step_world_realtime`` make the streaming task step the World to the wall clock. The stream is
continuous while the World moves, as pyserial's ``socket://`` open drops what was sent before it
returned.
"""

from __future__ import annotations

import asyncio
import contextlib
import time
from collections.abc import Callable, Sequence
from contextlib import AbstractContextManager
from dataclasses import dataclass, replace

import numpy as np

from fleetctl.config import default_config
from fleetctl.config.formation import swarm_toml_lines
from fleetctl.sensors.base import LaserStatus
from fleetctl.sensors.linktrack import NODEFRAME3_ID
from fleetctl.sim.emulate.laser_stream import LaserStreams, apply_evo_commands
from fleetctl.sim.emulate.sensor_ports import EmulatedPort, JunkSource, close_ports, deliver, open_ports
from fleetctl.sim.emulate.uwb_stream import UwbStreams
from fleetctl.sim.fleet import build_sim_world
from fleetctl.sim.sensors import SimSensors
from fleetctl.sim.world import World

__all__ = [
    "LOOPBACK",
    "UWB_PORT_OFFSET",
    "SensorEmulator",
    "SensorEmulatorOptions",
    "hold_in_air",
    "run_sensor_emulator",
]

LOOPBACK = "127.0.0.1"
UWB_PORT_OFFSET = 100  # uwb_base_port defaults to laser_base_port + 100 (DESIGN.md: 7001 / 7101)


@dataclass(frozen=True, slots=True)
class SensorEmulatorOptions:
    junk_prob: float = 0.01  # per frame: probability of a junk run before it
    junk_max_bytes: int = 8
    pump_period_s: float = 0.005  # how often the World is sampled for new readings
    uwb_frame_id: int = NODEFRAME3_ID  # or NODEFRAME2_ID
    step_world_realtime: bool = False  # standalone only: step the World to the wall clock
    host: str = LOOPBACK


def hold_in_air(world: World, height_m: float) -> None:
    """Put every vehicle ``height_m`` above its spot, armed in Hold there, so the World keeps it there.

    A disarmed vehicle rests on the ground when the World is stepped, so lifting it alone does not
    last; armed in Hold, the simulated autopilot holds the position and nothing is flown.
    ``height_m = 0`` leaves the fleet on the ground (its lasers then read "too close").
    """
    if height_m <= 0:
        return
    world.pos_ned_m[:, 2] = -height_m
    world.vel_ned_m_s[:] = 0.0
    for i, autopilot in enumerate(world.autopilots):
        autopilot.arm(world.t_s, world.pos_ned_m[i])


class SensorEmulator:
    """The lasers and UWB modules of a World on TCP; ``await start()``, ``await stop()``."""

    def __init__(
        self,
        sensors: SimSensors,
        *,
        laser_base_port: int,
        uwb_base_port: int | None = None,
        node_ids: Sequence[int] | None = None,
        target_node: int = 9,
        options: SensorEmulatorOptions | None = None,
        rng: np.random.Generator | None = None,
        lock: AbstractContextManager[object] | None = None,
    ) -> None:
        self.sensors = sensors
        self.world = sensors.world
        self.options = options or SensorEmulatorOptions()
        n = self.world.n_vehicles
        self.uwb = UwbStreams(n, node_ids, target_node, self.options.uwb_frame_id)
        self.lasers = LaserStreams(n)
        if uwb_base_port is None:
            uwb_base_port = laser_base_port + UWB_PORT_OFFSET if laser_base_port else 0
        self.laser_ports = [EmulatedPort("laser", i, laser_base_port + i if laser_base_port else 0) for i in range(n)]
        self.uwb_ports = [EmulatedPort("uwb", i, uwb_base_port + i if uwb_base_port else 0) for i in range(n)]
        rng = rng if rng is not None else np.random.default_rng(0)
        self._junk = JunkSource(self.options.junk_prob, self.options.junk_max_bytes, rng)
        self._lock: AbstractContextManager[object] = lock if lock is not None else contextlib.nullcontext()
        self._servers: list[asyncio.Server] = []
        self._task: asyncio.Task[None] | None = None

    @property
    def node_ids(self) -> list[int]:
        return self.uwb.node_ids

    @property
    def target_node(self) -> int:
        return self.uwb.target_node

    @property
    def last_sent_laser(self) -> list[float | LaserStatus | None]:
        """What each Evo last sent (None before its first frame)."""
        return self.lasers.last_sent

    @property
    def last_sent_uwb_m(self) -> np.ndarray:
        """``[i, k]``: the range vehicle i's module last sent to node column k (NaN if none)."""
        return self.uwb.last_sent_m

    # --- addresses -------------------------------------------------------------------------

    def laser_url(self, index: int) -> str:
        return f"socket://{self.options.host}:{self.laser_ports[index].port}"

    def uwb_url(self, index: int) -> str:
        return f"socket://{self.options.host}:{self.uwb_ports[index].port}"

    def vehicle_toml_lines(self, index: int) -> list[str]:
        """The ``[[vehicles]]`` lines that read vehicle ``index``'s emulated sensors (ports bound)."""
        return [
            f'laser = "{self.laser_url(index)}"',
            f'uwb = "{self.uwb_url(index)}"',
            f"uwb_node = {self.node_ids[index]}",
        ]

    def fleet_toml(self, mavlink_base_port: int = 14540) -> str:
        """A whole fleet file for these sensors; ``url`` is where the MAVLink emulator would be."""
        lines = ["# Fleet file for the sensor emulator: laser and UWB of vehicle i on TCP loopback.", ""]
        for i in range(self.world.n_vehicles):
            lines += ["[[vehicles]]", f'id = "v{i}"', f'url = "udpin://{LOOPBACK}:{mavlink_base_port + i}"']
            lines += [*self.vehicle_toml_lines(i), ""]
        lines += ["[target]", f"uwb_node = {self.target_node}", "", *swarm_toml_lines(self.world.n_vehicles)]
        return "\n".join(lines)

    # --- lifecycle -------------------------------------------------------------------------

    async def start(self) -> SensorEmulator:
        """Bind every port and start streaming; an unbindable port closes the others and raises."""
        if self._task is not None:
            raise RuntimeError("sensor emulator already started")
        on_data = {"laser": apply_evo_commands, "uwb": None}
        try:
            ports = [*self.laser_ports, *self.uwb_ports]
            self._servers = await open_ports(ports, self.options.host, lambda port: on_data[port.kind])
        except OSError as exc:
            raise OSError(f"sensor emulator: {exc}") from exc
        self._task = asyncio.create_task(self._stream(), name="sensor-emulator")
        return self

    async def stop(self) -> None:
        """Stop streaming and close every connection and port; re-raises a streaming failure."""
        task, self._task = self._task, None
        try:
            if task is not None:
                task.cancel()
                with contextlib.suppress(asyncio.CancelledError):
                    await task
        finally:
            await self._close_servers()

    def check(self) -> None:
        """Raise if the streaming task died (its exception is chained)."""
        if self._task is not None and self._task.done() and not self._task.cancelled():
            raise RuntimeError("sensor emulator stopped streaming") from self._task.exception()

    async def __aenter__(self) -> SensorEmulator:
        return await self.start()

    async def __aexit__(self, *exc: object) -> None:
        await self.stop()

    # --- driving -------------------------------------------------------------------------

    def step(self, t_s: float) -> int:
        """Step the World to ``t_s`` (for a caller that owns it), then :meth:`pump`."""
        with self._lock:
            self.world.step_to(t_s)
        return self.pump()

    def pump(self) -> int:
        """Send every reading the SimSensors took since the last call; returns the frames sent."""
        with self._lock:
            frame = self.sensors.frame()
            t_s = self.world.t_s
            height_m = -self.world.pos_ned_m[:, 2].copy()
        sent = 0  # junk is drawn for every frame, so the junk stream does not depend on clients
        for i, binary, text in self.lasers.new_frames(frame, height_m):
            sent += deliver(self.laser_ports[i], self._junk.draw(), binary, text)
        for i, payload in self.uwb.new_frames(frame, t_s):
            sent += deliver(self.uwb_ports[i], self._junk.draw(), payload, payload)
        return sent

    # --- internals -----------------------------------------------------------------------

    async def _stream(self) -> None:
        wall0_s, t0_s = time.monotonic(), self.world.t_s
        while True:
            if self.options.step_world_realtime:
                self.step(t0_s + time.monotonic() - wall0_s)
            else:
                self.pump()
            await asyncio.sleep(self.options.pump_period_s)

    async def _close_servers(self) -> None:
        await close_ports(self._servers, [*self.laser_ports, *self.uwb_ports])
        self._servers = []


async def run_sensor_emulator(
    vehicles: int,
    base_port: int,
    scenario: str,
    seed: int,
    stop: asyncio.Event | None = None,
    *,
    height_m: float = 5.0,
    junk_prob: float = 0.01,
    on_start: Callable[[SensorEmulator], None] | None = None,
) -> None:
    """``fleetctl emulate --sensors-only``: the sensors of a World of its own, until ``stop`` is set.

    The World is the ``--sim`` one (``build_sim_world(default config, scenario, "square", seed)``)
    with nothing flown: :func:`hold_in_air` puts every vehicle at ``height_m`` (5 m, ``h_des``),
    armed in Hold, so the lasers read a useful height; the reference body moves per ``scenario``.
    The World is stepped to the wall clock. Lasers on ``base_port + i``, UWB modules on
    ``base_port + 100 + i``; ``on_start`` is called once every port is bound (print
    ``emulator.fleet_toml()`` there). A streaming failure is re-raised here.
    """
    if vehicles < 1 or vehicles > UWB_PORT_OFFSET:
        raise ValueError(f"vehicles: expected 1..{UWB_PORT_OFFSET}, got {vehicles}")
    if base_port != 0 and not 1024 <= base_port <= 65535 - UWB_PORT_OFFSET - vehicles + 1:
        raise ValueError(f"base_port: expected 0 or 1024..{65536 - UWB_PORT_OFFSET - vehicles}, got {base_port}")
    config = default_config()
    config = replace(config, sim=replace(config.sim, vehicles=vehicles))
    fleet = build_sim_world(config, scenario, "square", seed)
    hold_in_air(fleet.world, height_m)
    emulator = SensorEmulator(
        fleet.sensors,
        laser_base_port=base_port,
        target_node=config.target.uwb_node,
        options=SensorEmulatorOptions(junk_prob=junk_prob, step_world_realtime=True),
        rng=np.random.default_rng([seed, 0x4A554E4B]),  # junk: its own stream, apart from the sim's
    )
    await emulator.start()
    try:
        if on_start is not None:
            on_start(emulator)
        stop = stop or asyncio.Event()
        while not stop.is_set():
            emulator.check()
            with contextlib.suppress(TimeoutError):
                await asyncio.wait_for(stop.wait(), timeout=0.2)
    finally:
        await emulator.stop()
