"""The emulated sensor ports: one TCP server per sensor, its clients, and the bytes each one gets.

A frame goes to every client of its port that is streaming, in the client's mode (binary or, for
an Evo switched to it, text). A client that stops reading loses frames beyond
``MAX_CLIENT_BUFFER_BYTES``, as a UART would, so the buffer stays bounded. Before a frame, with
probability ``junk_prob``, comes a run of 1..``junk_max_bytes`` junk bytes. Junk never contains a
frame header (``T``, ``0x55``), a newline or a text-mode character, so it exercises resync and
cannot be read as a plausible frame.
"""

from __future__ import annotations

import asyncio
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from functools import partial

import numpy as np

__all__ = [
    "MAX_CLIENT_BUFFER_BYTES",
    "EmulatedPort",
    "JunkSource",
    "PortClient",
    "close_ports",
    "deliver",
    "open_ports",
    "serve_client",
]

MAX_CLIENT_BUFFER_BYTES = 64 * 1024
_JUNK_ALPHABET = bytes(b for b in range(256) if b not in b"TU\n0123456789+-Inf\r")


@dataclass(eq=False)
class PortClient:
    """One connection to an emulated port, and the Evo modes it asked for."""

    writer: asyncio.StreamWriter
    text_mode: bool = False
    streaming: bool = True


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
    clients: list[PortClient] = field(default_factory=list)


class JunkSource:
    """The junk runs put before frames, drawn from ``rng``."""

    def __init__(self, prob: float, max_bytes: int, rng: np.random.Generator) -> None:
        self.prob = prob
        self.max_bytes = max_bytes
        self._rng = rng

    def draw(self) -> bytes:
        """The junk before the next frame (empty most of the time)."""
        if self.prob <= 0.0 or self._rng.uniform() >= self.prob:
            return b""
        count = int(self._rng.integers(1, self.max_bytes + 1))
        return bytes(_JUNK_ALPHABET[int(j)] for j in self._rng.integers(0, len(_JUNK_ALPHABET), size=count))


def deliver(port: EmulatedPort, junk: bytes, binary: bytes, text: bytes) -> int:
    """Write one frame (after ``junk``) to every streaming client of ``port``; 1 if any got it."""
    delivered = False
    for client in port.clients:
        if not client.streaming or client.writer.is_closing():
            continue
        if client.writer.transport.get_write_buffer_size() > MAX_CLIENT_BUFFER_BYTES:
            port.dropped_frames += 1
            continue
        client.writer.write(junk + (text if client.text_mode else binary))
        delivered = True
    if delivered:
        port.frames_sent += 1
        port.junk_runs += bool(junk)
        port.junk_bytes += len(junk)
    return int(delivered)


async def serve_client(
    port: EmulatedPort,
    on_data: Callable[[PortClient, bytearray], None] | None,
    reader: asyncio.StreamReader,
    writer: asyncio.StreamWriter,
) -> None:
    """One connection to ``port`` until it closes; what the client sends goes to ``on_data``.

    ``on_data`` gets the bytes not yet consumed and removes those it used (the Evo's commands).
    """
    client = PortClient(writer)
    port.clients.append(client)
    port.connections += 1
    pending = bytearray()
    try:
        while data := await reader.read(256):
            if on_data is not None:
                pending += data
                on_data(client, pending)
    except ConnectionError:
        pass
    finally:
        port.clients.remove(client)
        writer.close()


async def open_ports(
    ports: Sequence[EmulatedPort],
    host: str,
    on_data: Callable[[EmulatedPort], Callable[[PortClient, bytearray], None] | None] = lambda port: None,
) -> list[asyncio.Server]:
    """A TCP server on every port (port 0: one the OS picks, written back to ``port.port``), its
    clients served by :func:`serve_client` with ``on_data(port)``. A port that cannot be bound
    closes the others and raises OSError naming it."""
    servers: list[asyncio.Server] = []
    try:
        for port in ports:
            try:
                server = await asyncio.start_server(partial(serve_client, port, on_data(port)), host, port.port)
            except OSError as exc:
                raise OSError(f"cannot bind {host}:{port.port} ({port.kind} {port.vehicle_index}): {exc}") from exc
            servers.append(server)
            port.port = server.sockets[0].getsockname()[1]
    except OSError:
        await close_ports(servers, ports)
        raise
    return servers


async def close_ports(servers: Sequence[asyncio.Server], ports: Sequence[EmulatedPort]) -> None:
    """Stop listening and close every client connection of ``ports``."""
    for server in servers:
        server.close()
    for port in ports:
        for client in list(port.clients):
            client.writer.close()
    for server in servers:
        await server.wait_closed()
