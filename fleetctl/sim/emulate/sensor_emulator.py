"""Byte-level sensor emulators: every vehicle's TeraRanger Evo and LinkTrack module on TCP loopback.

For vehicle i of a World, a TCP server on ``laser_base_port + i`` streams its Evo's binary frames
and one on ``uwb_base_port + i`` its LinkTrack NodeFrame3 (or NodeFrame2) frames, encoded with the
encoders of ``sensors/teraranger.py`` and ``sensors/linktrack.py``. Read them with pyserial URLs
``socket://127.0.0.1:P`` (:meth:`SensorEmulator.vehicle_toml_lines`). Base port 0 lets the OS pick
every port (tests); the ports bound are in :attr:`SensorEmulator.laser_ports` / ``uwb_ports``.

Values: the emulator does not model noise itself. It samples a :class:`SimSensors` on the same
World, so the readings carry exactly the simulator's laser noise, UWB noise, non-line-of-sight
bias and dropouts, at its rates (``[sim] laser_rate_hz``, ``uwb_rate_hz``). A reading is sent once,
when the SimSensors takes it; a laser reading outside the Evo's 0.5-60 m range goes out as "too
close" (true height below the middle of the range) or "too far". Before a frame, with probability
``junk_prob``, comes a run of 1..``junk_max_bytes`` junk bytes. Junk never contains a frame header
(``T``, ``0x55``), a newline or a text-mode character, so it exercises resync and cannot be read as
a plausible frame.

The emulator drives nothing: the World is stepped by whoever owns it (the MAVLink emulator's
thread, a test, or :meth:`SensorEmulator.step`); the streaming task samples it every
``pump_period_s`` under ``lock`` (pass the owner's lock when another thread steps the World). Only
run standalone (``fleetctl emulate --sensors-only``, :func:`run_sensor_emulator`) does
``step_world_realtime`` make the streaming task step the World to the wall clock. The stream is
continuous while the World moves, as pyserial's ``socket://`` open drops what was sent before it
returned. Each Evo client may send the Evo's commands: text mode, binary mode, start and stop
streaming are honoured per connection.
"""

from __future__ import annotations

import asyncio
import contextlib
import time
from collections.abc import Callable, Sequence
from contextlib import AbstractContextManager
from dataclasses import dataclass, field, replace
from functools import partial

import numpy as np

from fleetctl.config import default_config
from fleetctl.sensors.base import LaserStatus
from fleetctl.sensors.linktrack import (
    NODEFRAME2_ID,
    NODEFRAME3_ID,
    LinkTrackRole,
    NodeRange,
    encode_nodeframe2,
    encode_nodeframe3,
)
from fleetctl.sensors.teraranger import (
    CMD_BINARY_MODE,
    CMD_START_STREAMING,
    CMD_STOP_STREAMING,
    CMD_TEXT_MODE,
    encode_binary,
    encode_text,
)
from fleetctl.sim.fleet import build_sim_fleet
from fleetctl.sim.sensors import EVO_MAX_M, EVO_MIN_M, SimSensors
from fleetctl.sim.world import World

__all__ = [
    "LOOPBACK",
    "UWB_PORT_OFFSET",
    "EmulatedPort",
    "SensorEmulator",
    "SensorEmulatorOptions",
    "default_node_ids",
    "hold_in_air",
    "run_sensor_emulator",
]

LOOPBACK = "127.0.0.1"
UWB_PORT_OFFSET = 100  # uwb_base_port defaults to laser_base_port + 100 (DESIGN.md: 7001 / 7101)
# A client that stops reading loses frames beyond this, as a UART would; the buffer stays bounded.
_MAX_CLIENT_BUFFER_BYTES = 64 * 1024
_JUNK_ALPHABET = bytes(b for b in range(256) if b not in b"TU\n0123456789+-Inf\r")
_EVO_COMMANDS = (CMD_TEXT_MODE, CMD_BINARY_MODE, CMD_START_STREAMING, CMD_STOP_STREAMING)
_EVO_TOO_CLOSE_BELOW_M = (EVO_MIN_M + EVO_MAX_M) / 2


@dataclass(frozen=True, slots=True)
class SensorEmulatorOptions:
    junk_prob: float = 0.01  # per frame: probability of a junk run before it
    junk_max_bytes: int = 8
    pump_period_s: float = 0.005  # how often the World is sampled for new readings
    uwb_frame_id: int = NODEFRAME3_ID  # or NODEFRAME2_ID
    step_world_realtime: bool = False  # standalone only: step the World to the wall clock
    host: str = LOOPBACK


@dataclass(eq=False)
class EmulatedPort:
    """One emulated sensor port and what it sent; counts cover frames that reached a client."""

    kind: str  # "laser" or "uwb"
    vehicle_index: int
    port: int
    frames_sent: int = 0
    junk_runs: int = 0
    junk_bytes: int = 0
    dropped_frames: int = 0  # not written to a client whose buffer was full
    connections: int = 0
    clients: list[_Client] = field(default_factory=list)


@dataclass(eq=False)
class _Client:
    writer: asyncio.StreamWriter
    text_mode: bool = False
    streaming: bool = True


def default_node_ids(n_vehicles: int, target_node: int) -> list[int]:
    """UWB node ids 1, 2, ... for the vehicles, skipping the target's id."""
    return [node for node in range(1, n_vehicles + 2) if node != target_node][:n_vehicles]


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
        nodes = list(node_ids) if node_ids is not None else default_node_ids(n, target_node)
        if len(nodes) != n or len(set(nodes) | {target_node}) != n + 1 or not all(0 <= v <= 255 for v in nodes):
            raise ValueError(f"node_ids: expected {n} distinct ids in 0..255 other than the target's {target_node}")
        if self.options.uwb_frame_id not in (NODEFRAME2_ID, NODEFRAME3_ID):
            raise ValueError(f"uwb_frame_id: expected 0x04 or 0x05, got {self.options.uwb_frame_id:#x}")
        self.node_ids = nodes
        self.target_node = target_node
        if uwb_base_port is None:
            uwb_base_port = laser_base_port + UWB_PORT_OFFSET if laser_base_port else 0
        self.laser_ports = [EmulatedPort("laser", i, laser_base_port + i if laser_base_port else 0) for i in range(n)]
        self.uwb_ports = [EmulatedPort("uwb", i, uwb_base_port + i if uwb_base_port else 0) for i in range(n)]
        self._rng = rng if rng is not None else np.random.default_rng(0)
        self._lock: AbstractContextManager[object] = lock if lock is not None else contextlib.nullcontext()
        self._laser_sent_stamp_s = np.full(n, -np.inf)
        self._uwb_sent_stamp_s = np.full((n, n + 1), -np.inf)
        self.last_sent_laser: list[float | LaserStatus | None] = [None] * n
        self.last_sent_uwb_m = np.full((n, n + 1), np.nan)  # what each module last sent, by column
        self._servers: list[asyncio.Server] = []
        self._task: asyncio.Task[None] | None = None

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
        lines += ["[target]", f"uwb_node = {self.target_node}", ""]
        return "\n".join(lines)

    # --- lifecycle -------------------------------------------------------------------------

    async def start(self) -> SensorEmulator:
        """Bind every port and start streaming; an unbindable port closes the others and raises."""
        if self._task is not None:
            raise RuntimeError("sensor emulator already started")
        try:
            for port in [*self.laser_ports, *self.uwb_ports]:
                try:
                    server = await asyncio.start_server(partial(self._serve, port), self.options.host, port.port)
                except OSError as exc:
                    raise OSError(f"sensor emulator: cannot bind {self.options.host}:{port.port}: {exc}") from exc
                self._servers.append(server)
                port.port = server.sockets[0].getsockname()[1]
        except OSError:
            await self._close_servers()
            raise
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
        sent = 0
        for i, port in enumerate(self.laser_ports):
            if frame.laser_stamp_s[i] > self._laser_sent_stamp_s[i]:
                self._laser_sent_stamp_s[i] = frame.laser_stamp_s[i]
                value = self._laser_value(float(frame.laser_m[i]), float(height_m[i]))
                self.last_sent_laser[i] = value
                sent += self._send(port, encode_binary(value), encode_text(value))
        n = self.world.n_vehicles
        for i, port in enumerate(self.uwb_ports):
            new = (frame.uwb_stamp_s[i] > self._uwb_sent_stamp_s[i]) & np.isfinite(frame.uwb_m[i])
            new[i] = False
            if not new.any():
                continue
            columns = np.flatnonzero(new)
            self._uwb_sent_stamp_s[i, columns] = frame.uwb_stamp_s[i, columns]
            self.last_sent_uwb_m[i, columns] = frame.uwb_m[i, columns]
            ranges = [self._node_range(int(k), float(frame.uwb_m[i, k]), n) for k in columns]
            encode = encode_nodeframe3 if self.options.uwb_frame_id == NODEFRAME3_ID else encode_nodeframe2
            clock_ms = int(t_s * 1000.0) & 0xFFFFFFFF
            payload = encode(self.node_ids[i], ranges, system_time_ms=clock_ms, local_time_ms=clock_ms)
            sent += self._send(port, payload, payload)
        return sent

    # --- internals -----------------------------------------------------------------------

    @staticmethod
    def _laser_value(reading_m: float, true_height_m: float) -> float | LaserStatus:
        if np.isfinite(reading_m):
            return reading_m
        return LaserStatus.TOO_CLOSE if true_height_m < _EVO_TOO_CLOSE_BELOW_M else LaserStatus.TOO_FAR

    def _node_range(self, column: int, distance_m: float, n: int) -> NodeRange:
        if column == n:
            return NodeRange(self.target_node, distance_m, remote_role=LinkTrackRole.TAG)
        return NodeRange(self.node_ids[column], distance_m)

    def _junk(self) -> bytes:
        o = self.options
        if o.junk_prob <= 0.0 or self._rng.uniform() >= o.junk_prob:
            return b""
        count = int(self._rng.integers(1, o.junk_max_bytes + 1))
        return bytes(_JUNK_ALPHABET[int(j)] for j in self._rng.integers(0, len(_JUNK_ALPHABET), size=count))

    def _send(self, port: EmulatedPort, binary: bytes, text: bytes) -> int:
        junk = self._junk()  # drawn for every frame, so the junk stream does not depend on clients
        delivered = False
        for client in port.clients:
            if not client.streaming or client.writer.is_closing():
                continue
            if client.writer.transport.get_write_buffer_size() > _MAX_CLIENT_BUFFER_BYTES:
                port.dropped_frames += 1
                continue
            client.writer.write(junk + (text if client.text_mode else binary))
            delivered = True
        if delivered:
            port.frames_sent += 1
            port.junk_runs += bool(junk)
            port.junk_bytes += len(junk)
        return int(delivered)

    async def _serve(self, port: EmulatedPort, reader: asyncio.StreamReader, writer: asyncio.StreamWriter) -> None:
        client = _Client(writer)
        port.clients.append(client)
        port.connections += 1
        pending = bytearray()
        try:
            while data := await reader.read(256):
                if port.kind == "laser":
                    pending += data
                    _apply_evo_commands(client, pending)
        except ConnectionError:
            pass
        finally:
            port.clients.remove(client)
            writer.close()

    async def _stream(self) -> None:
        wall0_s, t0_s = time.monotonic(), self.world.t_s
        while True:
            if self.options.step_world_realtime:
                self.step(t0_s + time.monotonic() - wall0_s)
            else:
                self.pump()
            await asyncio.sleep(self.options.pump_period_s)

    async def _close_servers(self) -> None:
        for server in self._servers:
            server.close()
        for port in [*self.laser_ports, *self.uwb_ports]:
            for client in list(port.clients):
                client.writer.close()
        for server in self._servers:
            await server.wait_closed()
        self._servers.clear()


def _apply_evo_commands(client: _Client, pending: bytearray) -> None:
    """Apply the Evo commands in ``pending`` in order; keep only a tail that may begin one."""
    while True:
        found = [(at, cmd) for cmd in _EVO_COMMANDS if (at := pending.find(cmd)) >= 0]
        if not found:
            break
        at, cmd = min(found)
        if cmd in (CMD_TEXT_MODE, CMD_BINARY_MODE):
            client.text_mode = cmd == CMD_TEXT_MODE
        else:
            client.streaming = cmd == CMD_START_STREAMING
        del pending[: at + len(cmd)]
    longest = max(len(cmd) for cmd in _EVO_COMMANDS)
    del pending[: max(0, len(pending) - (longest - 1))]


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

    The World is the ``--sim`` one (``build_sim_fleet(default config, scenario, "square", seed)``)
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
    fleet = build_sim_fleet(config, scenario, "square", seed)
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
