"""The async serial reader against real bytes: a loopback TCP server and pyserial's loop://."""

from __future__ import annotations

import asyncio
import math
import os
import threading
import time
from collections.abc import Callable

import pytest

from fleetctl.sensors.base import LaserStatus
from fleetctl.sensors.linktrack import NodeRange, encode_nodeframe
from fleetctl.sensors.serial_port import ReaderOptions, evo_reader, linktrack_reader
from fleetctl.sensors.teraranger import EVO_INIT_SEQUENCE, encode_binary
from tests.sensors.rfc2217_server import Rfc2217Server

FAST = ReaderOptions(read_timeout_s=0.01, backoff_initial_s=0.02, backoff_max_s=0.1)


def fixed_clock(value_s: float) -> Callable[[], float]:
    return lambda: value_s


async def wait_until(condition: Callable[[], bool], timeout_s: float = 3.0) -> None:
    deadline = time.monotonic() + timeout_s
    while not condition():
        assert time.monotonic() < deadline, "condition not met in time"
        await asyncio.sleep(0.005)


class Server:
    """A loopback TCP server on a port the OS picks; sends ``payload`` once to each client.

    pyserial's socket:// open discards whatever arrived before it returned
    (``reset_input_buffer``), so the payload goes out once the client has written ``trigger``
    (the Evo init sequence), or ``delay_s`` after the connection when there is no trigger.
    """

    def __init__(self, payload: bytes, port: int = 0, trigger: bytes = b"", delay_s: float = 0.1) -> None:
        self.payload = payload
        self.port = port
        self.trigger = trigger
        self.delay_s = delay_s
        self.received: list[bytes] = []  # what each client sent, one entry a connection
        self.clients: list[asyncio.StreamWriter] = []
        self._server: asyncio.Server | None = None

    async def start(self) -> Server:
        self._server = await asyncio.start_server(self._client, "127.0.0.1", self.port)
        self.port = self._server.sockets[0].getsockname()[1]
        return self

    async def _client(self, reader: asyncio.StreamReader, writer: asyncio.StreamWriter) -> None:
        self.clients.append(writer)
        self.received.append(b"")
        index = len(self.received) - 1
        if not self.trigger:
            await asyncio.sleep(self.delay_s)
            writer.write(self.payload)
        try:
            while data := await reader.read(1024):
                self.received[index] += data
                if self.trigger and self.received[index] == self.trigger:
                    writer.write(self.payload)
        except ConnectionError:
            pass

    async def stop(self) -> None:
        assert self._server is not None
        self._server.close()
        for writer in self.clients:
            writer.close()
        await self._server.wait_closed()
        self.clients.clear()

    @property
    def url(self) -> str:
        return f"socket://127.0.0.1:{self.port}"


def reader_threads() -> list[threading.Thread]:
    return [t for t in threading.enumerate() if t.name.startswith("serial-reader")]


async def test_evo_reader_reads_a_tcp_server_and_sends_init() -> None:
    payload = encode_binary(1.5) + b"\x00\x13" + encode_binary(2.5)
    payload += encode_binary(LaserStatus.TOO_FAR)
    server = await Server(payload, trigger=EVO_INIT_SEQUENCE).start()
    async with evo_reader(server.url, now=fixed_clock(42.0), options=FAST) as reader:
        await wait_until(lambda: reader.counters.frames == 3)
        await wait_until(lambda: server.received[0] == EVO_INIT_SEQUENCE)
        readings = reader.drain()
        assert [r.distance_m for r in readings[:2]] == [1.5, 2.5]
        assert readings[2].status is LaserStatus.TOO_FAR and math.isnan(readings[2].distance_m)
        assert {r.stamp_s for r in readings} == {42.0}
        assert reader.latest == readings[2] and reader.latest_stamp_s == 42.0
        assert reader.drain() == []
        c = reader.counters
        assert (c.bytes, c.frames, c.checksum_errors, c.resyncs, c.reconnects) == (14, 3, 0, 1, 0)
        assert reader.connected
    assert reader_threads() == []
    assert not reader.connected
    await server.stop()


async def test_a_socket_burst_is_read_as_one_chunk_with_one_stamp() -> None:
    # socket:// has no exact in_waiting; the reader must not take a burst a byte (and a stamp) at a time.
    calls = iter(range(1_000_000))
    payload = b"".join(encode_binary(1.0 + 0.01 * k) for k in range(40))
    server = await Server(payload).start()
    async with evo_reader(server.url, now=lambda: float(next(calls)), send_init=False, options=FAST) as reader:
        await wait_until(lambda: reader.counters.frames == 40)
        readings = reader.drain()
        assert [r.distance_m for r in readings] == pytest.approx([1.0 + 0.01 * k for k in range(40)])
        assert len({r.stamp_s for r in readings}) == 1
    await server.stop()


async def test_reader_reconnects_after_the_server_goes_away_and_returns() -> None:
    # The first server dies in the middle of a frame: the reader must not glue that partial
    # frame to the next connection's bytes (which would cost a checksum error and a resync).
    partial = encode_nodeframe(1, [NodeRange(2, 9.0)])[:10]
    first = await Server(encode_nodeframe(1, [NodeRange(2, 3.25)]) + partial).start()
    reader = linktrack_reader(first.url, now=fixed_clock(1.0), options=FAST)
    await reader.start()
    try:
        await wait_until(lambda: reader.counters.frames == 1)
        await first.stop()  # a ser2net restart: the connection and the listener go away
        await wait_until(lambda: reader.counters.open_failures >= 1)
        assert not reader.connected
        assert reader.last_error is not None and first.url in reader.last_error
        assert reader.counters.reconnects == 0

        second = await Server(encode_nodeframe(1, [NodeRange(2, 4.5)]), port=first.port).start()
        await wait_until(lambda: reader.counters.frames == 2)
        assert reader.latest is not None and reader.latest.ranges[0].distance_m == 4.5
        assert [f.ranges[0].distance_m for f in reader.drain()] == [3.25, 4.5]
        c = reader.counters
        assert (c.frames, c.checksum_errors, c.resyncs, c.reconnects) == (2, 0, 0, 1)
        assert reader.connected
        await second.stop()
    finally:
        await reader.close()
    assert reader_threads() == []


async def test_blocking_reads_do_not_block_the_event_loop() -> None:
    server = await Server(b"").start()
    options = ReaderOptions(read_timeout_s=0.4)  # each pyserial read blocks 0.4 s
    async with evo_reader(server.url, now=fixed_clock(0.0), options=options) as reader:
        await wait_until(lambda: server.received == [EVO_INIT_SEQUENCE])
        t0 = time.monotonic()
        for _ in range(10):
            await asyncio.sleep(0.01)
        assert time.monotonic() - t0 < 0.3
        assert reader.connected
    await server.stop()
    assert reader_threads() == []


async def test_readings_are_decoded_on_the_reader_thread_while_the_loop_is_busy() -> None:
    # 150 frames in bursts of 30, drained as they come (a drain racing the thread's appends must
    # lose none), then 150 more while the event loop computes (blocks): the reader decodes those
    # on its own thread, so they are there before the loop runs again.
    frames = [encode_binary(1.0 + 0.01 * k) for k in range(300)]
    server = await Server(b"", trigger=EVO_INIT_SEQUENCE).start()
    async with evo_reader(server.url, now=time.monotonic, options=FAST) as reader:
        await wait_until(lambda: server.received == [EVO_INIT_SEQUENCE])
        client = server.clients[0]
        drained = []
        for k in range(0, 150, 30):
            client.write(b"".join(frames[k : k + 30]))
            for _ in range(20):
                drained += reader.drain()
                await asyncio.sleep(0.001)
        await wait_until(lambda: reader.counters.frames == 150)
        client.write(b"".join(frames[150:]))  # an idle transport sends at once, not on the loop
        time.sleep(0.5)  # the loop is blocked from here to the next await
        assert reader.counters.frames == 300
        drained += reader.drain()
        assert [round(r.distance_m, 3) for r in drained] == [round(1.0 + 0.01 * k, 3) for k in range(300)]
    await server.stop()
    assert reader_threads() == []


@pytest.mark.filterwarnings("ignore:set(Daemon|Name)\\(\\) is deprecated:DeprecationWarning")  # pyserial's own
async def test_an_rfc2217_port_opens_and_reads_bursts() -> None:
    # pyserial's rfc2217:// refuses a write timeout at open and renegotiates the port with the
    # server on every timeout change (0.2 s): the reader must do neither there.
    with Rfc2217Server() as server:
        async with evo_reader(server.url, now=time.monotonic, options=FAST) as reader:
            await wait_until(lambda: reader.counters.bytes == len(EVO_INIT_SEQUENCE))  # the loop's echo
            assert reader.connected and reader.last_error is None
            server.send(b"".join(encode_binary(2.0 + 0.5 * k) for k in range(40)))
            await wait_until(lambda: reader.counters.frames == 40)
            assert [r.distance_m for r in reader.drain()] == [2.0 + 0.5 * k for k in range(40)]
    assert reader_threads() == []


async def test_a_pty_is_read_as_a_serial_port_would_be() -> None:
    # A pseudo-terminal is a POSIX serial port to pyserial (termios, TIOCINQ): the path a USB
    # adapter takes. The Evo's init sequence must reach the far end, and frames written there in
    # bursts must all come out.
    controller, device = os.openpty()
    try:
        async with evo_reader(os.ttyname(device), now=time.monotonic, options=FAST) as reader:
            await wait_until(lambda: reader.connected)
            got = b""
            while len(got) < len(EVO_INIT_SEQUENCE):
                await asyncio.sleep(0.01)
                got += os.read(controller, 64)
            assert got == EVO_INIT_SEQUENCE
            for k in range(0, 60, 20):
                os.write(controller, b"".join(encode_binary(1.0 + 0.25 * j) for j in range(k, k + 20)))
                await asyncio.sleep(0.02)
            await wait_until(lambda: reader.counters.frames == 60)
            assert [r.distance_m for r in reader.drain()] == [1.0 + 0.25 * j for j in range(60)]
            assert reader.counters.checksum_errors == 0
    finally:
        os.close(controller)
        os.close(device)
    assert reader_threads() == []


async def test_idle_port_is_reopened() -> None:
    server = await Server(b"").start()
    options = ReaderOptions(read_timeout_s=0.01, backoff_initial_s=0.02, idle_reconnect_s=0.15)
    async with evo_reader(server.url, now=fixed_clock(0.0), send_init=False, options=options) as r:
        # the server counts the second connection before the reader thread counts its reopen
        await wait_until(lambda: len(server.received) >= 2 and r.counters.reconnects >= 1)
        assert server.received[0] == b""  # send_init=False wrote nothing
        assert r.last_error is not None and "no data" in r.last_error
    await server.stop()
    assert reader_threads() == []


async def test_loop_url_echoes_the_init_bytes_into_the_decoder() -> None:
    # loop:// returns what is written: the Evo init sequence comes back as 9 junk bytes.
    async with evo_reader("loop://", now=fixed_clock(0.0), options=FAST) as reader:
        await wait_until(lambda: reader.counters.bytes == len(EVO_INIT_SEQUENCE))
        c = reader.counters
        assert (c.bytes, c.frames, c.resyncs) == (9, 0, 1)
        assert reader.latest is None and reader.latest_stamp_s == -math.inf
    assert reader_threads() == []


async def test_unreachable_port_is_reported_and_close_is_prompt() -> None:
    server = await Server(b"").start()
    url = server.url
    await server.stop()  # nothing listens on this port now
    reader = evo_reader(url, now=fixed_clock(0.0), options=FAST)
    await reader.start()
    await wait_until(lambda: reader.counters.open_failures >= 2)
    assert reader.last_error is not None and reader.last_error.startswith(f"cannot open {url}")
    t0 = time.monotonic()
    await reader.close()
    assert time.monotonic() - t0 < 0.5
    assert reader_threads() == []
    await reader.close()  # twice is fine
