"""A thin threaded reader: a pyserial URL in, a sans-I/O decoder's readings out.

Any ``serial.serial_for_url`` URL works: ``/dev/ttyUSB0``, ``socket://host:port`` (ser2net, the
emulators), ``rfc2217://host:port``, ``loop://``.

pyserial is blocking, so each port gets a dedicated reader thread, not ``run_in_executor`` calls
(a parked read would hold a pool worker, and cannot be cancelled). The thread owns the pyserial
object and the decoder (neither is thread-safe) and appends each reading to a bounded deque that
the loop empties once a tick with :meth:`SerialReader.drain`; the loop is not woken per chunk.
A read waits up to ``read_timeout_s`` for the first byte of a burst, then takes what else has
arrived without waiting: the thread wakes about once a frame, not on a polling period, and a
chunk is stamped when its first byte came. ``close()`` sets a stop event, which the thread sees
within one read timeout (or one connect attempt: pyserial's ``socket://`` connect times out
after 5 s).

When the port goes away (USB unplug, ser2net restart, the server closing the socket) the thread
closes it and reopens with exponential backoff; ``init_bytes`` are sent again after every open,
and the decoder's partial input is dropped. Note that pyserial's ``socket://`` open discards
whatever the server sent before the open returned (``reset_input_buffer``): a sensor stream loses
its first few milliseconds, and a server that sends once on connect may be read as silent.
"""

from __future__ import annotations

import asyncio
import contextlib
import select
import threading
import time
from collections import deque
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Generic, Protocol, TypeVar

import serial
from serial.urlhandler import protocol_socket

from fleetctl.sensors.base import LaserReading
from fleetctl.sensors.linktrack import LINKTRACK_BAUDRATE, LinkTrackDecoder, NodeFrame
from fleetctl.sensors.teraranger import EVO_BAUDRATE, EVO_INIT_SEQUENCE, EvoDecoder, EvoMode

__all__ = ["Decoder", "PortCounters", "ReaderOptions", "SerialReader", "evo_reader", "linktrack_reader"]

R = TypeVar("R")
R_co = TypeVar("R_co", covariant=True)
_READ_CHUNK_BYTES = 4096
_WRITE_TIMEOUT_S = 1.0  # the init bytes; pyserial's rfc2217:// refuses any (NotImplementedError at open)


class Decoder(Protocol[R_co]):
    """What :class:`SerialReader` needs of a sans-I/O decoder (EvoDecoder, LinkTrackDecoder)."""

    frames: int
    checksum_errors: int
    resyncs: int

    def feed(self, data: bytes, stamp_s: float) -> Sequence[R_co]: ...

    def reset(self) -> None: ...


@dataclass(frozen=True, slots=True)
class PortCounters:
    """Cumulative counts for one port since the reader was created."""

    bytes: int
    frames: int
    checksum_errors: int
    resyncs: int
    reconnects: int  # successful opens after the first one
    open_failures: int


@dataclass(frozen=True, slots=True)
class ReaderOptions:
    """Timing of a :class:`SerialReader`, in seconds.

    ``read_timeout_s``: how long one read waits for the first byte of a burst; ``close()`` waits
    about this long for the thread to notice.
    ``idle_reconnect_s``: reopen a port that delivered nothing for this long (``None``: never;
    useful for ``socket://`` links whose far end can vanish without closing).
    """

    read_timeout_s: float = 0.1
    backoff_initial_s: float = 0.1
    backoff_max_s: float = 5.0
    idle_reconnect_s: float | None = None
    history: int = 256  # readings kept for drain(); the oldest are dropped beyond this


class SerialReader(Generic[R]):
    """Reads one port in a background thread and feeds ``decoder``; use ``async with``. One-shot.

    ``now() -> float`` stamps every chunk when its first byte arrived; it is called from the
    reader thread, so it must be safe to call there (a monotonic clock is). The thread writes
    ``latest`` and the readings :meth:`drain` returns; the loop only reads them (a deque's append
    and popleft are atomic, and the newest reading and its stamp are replaced as one tuple).
    """

    def __init__(
        self,
        url: str,
        decoder: Decoder[R],
        *,
        now: Callable[[], float],
        baudrate: int = 115200,
        init_bytes: bytes = b"",
        options: ReaderOptions | None = None,
    ) -> None:
        self.url = url
        self.decoder = decoder
        self.baudrate = baudrate
        self.init_bytes = init_bytes
        self.options = options or ReaderOptions()
        self._now = now
        self._latest: tuple[R, float] | None = None
        self._history: deque[R] = deque(maxlen=self.options.history)
        self._bytes = 0
        self._reconnects = 0
        self._open_failures = 0
        self._connected = False
        self._last_error: str | None = None
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None

    @property
    def latest(self) -> R | None:
        """The newest reading decoded, ``None`` before the first."""
        latest = self._latest
        return None if latest is None else latest[0]

    @property
    def latest_stamp_s(self) -> float:
        """When the chunk of the newest reading arrived; ``-inf`` before the first."""
        latest = self._latest
        return -float("inf") if latest is None else latest[1]

    @property
    def connected(self) -> bool:
        """True while the port is open."""
        return self._connected

    @property
    def last_error(self) -> str | None:
        """The latest open/read failure, naming the URL; ``None`` if there was none."""
        return self._last_error

    @property
    def counters(self) -> PortCounters:
        return PortCounters(
            bytes=self._bytes,
            frames=self.decoder.frames,
            checksum_errors=self.decoder.checksum_errors,
            resyncs=self.decoder.resyncs,
            reconnects=self._reconnects,
            open_failures=self._open_failures,
        )

    def drain(self) -> list[R]:
        """Readings decoded since the last call, oldest first (at most ``options.history``)."""
        history = self._history
        out: list[R] = []
        while history:  # popleft, not list() then clear(): the thread may append in between
            out.append(history.popleft())
        return out

    async def start(self) -> None:
        """Start the reader thread; it keeps (re)opening the port until :meth:`close`."""
        if self._thread is not None:
            raise RuntimeError(f"reader for {self.url} already started")
        self._thread = threading.Thread(target=self._run, name=f"serial-reader {self.url}", daemon=True)
        self._thread.start()

    async def close(self) -> None:
        """Stop the thread, close the port and wait for both. Safe to call twice."""
        self._stop.set()
        if self._thread is not None and self._thread.is_alive():
            await asyncio.to_thread(self._thread.join)

    async def __aenter__(self) -> SerialReader[R]:
        await self.start()
        return self

    async def __aexit__(self, *exc_info: object) -> None:
        await self.close()

    # --- reader thread -----------------------------------------------------------------------

    def _ingest(self, data: bytes, stamp_s: float) -> None:
        self._bytes += len(data)
        readings = self.decoder.feed(data, stamp_s)
        if readings:
            self._history.extend(readings)
            self._latest = (readings[-1], stamp_s)

    def _run(self) -> None:
        delay_s = self.options.backoff_initial_s
        opened_before = False
        while not self._stop.is_set():
            try:
                port = serial.serial_for_url(
                    self.url,
                    baudrate=self.baudrate,
                    timeout=self.options.read_timeout_s,
                    write_timeout=None if self.url.startswith("rfc2217://") else _WRITE_TIMEOUT_S,
                )
            except Exception as exc:  # a vanished device, a refused socket, a malformed URL
                self._open_failures += 1
                self._last_error = f"cannot open {self.url}: {exc}"
            else:
                if opened_before:
                    self._reconnects += 1
                opened_before = True
                if self._serve(port):
                    delay_s = self.options.backoff_initial_s
            if self._stop.wait(delay_s):
                break
            delay_s = min(2.0 * delay_s, self.options.backoff_max_s)

    def _serve(self, port: serial.SerialBase) -> bool:
        """Read ``port`` until it fails, goes idle or we are stopped; True if bytes came."""
        got_bytes = False
        try:
            self.decoder.reset()  # a partial frame from the previous connection is not continued
            self._connected = True
            if self.init_bytes:
                port.write(self.init_bytes)
                port.flush()
            last_rx_s = time.monotonic()
            idle_s = self.options.idle_reconnect_s
            while not self._stop.is_set():
                data = _read_burst(port, self.options.read_timeout_s)
                if data:
                    self._ingest(data, self._now())
                    got_bytes = True
                    last_rx_s = time.monotonic()
                elif idle_s is not None and time.monotonic() - last_rx_s > idle_s:
                    self._last_error = f"{self.url}: no data for {idle_s:g} s, reopening"
                    break
        except (serial.SerialException, OSError) as exc:
            self._last_error = f"{self.url}: {exc}"
        except Exception as exc:  # keep the thread alive; the error is reported, then we reopen
            self._last_error = f"{self.url}: unexpected {exc!r}"
        finally:
            self._connected = False
            with contextlib.suppress(serial.SerialException, OSError):
                port.close()
        return got_bytes


def _read_burst(port: serial.SerialBase, wait_s: float) -> bytes:
    """Wait up to ``wait_s`` for a first byte, then take what else has arrived without waiting.

    ``in_waiting`` is exact on a POSIX port (TIOCINQ), ``rfc2217://`` and ``loop://``: there one
    byte is read with the port's timeout (``wait_s``), then ``in_waiting`` more. On ``socket://``
    it is a ``select``, 0 or 1; there the port is made non-blocking once (a free setter there; a read
    is one ``select`` and one ``recv``, pyserial 3.5 protocol_socket.py) and waited on with ``select``
    on its ``fileno()``. Elsewhere the timeout is never changed: ``rfc2217://`` renegotiates the port
    (0.2 s measured) on every change (serial/rfc2217.py)."""
    if isinstance(port, protocol_socket.Serial):
        if port.timeout != 0:
            port.timeout = 0
        ready, _, _ = select.select([port], [], [], wait_s)
        return port.read(_READ_CHUNK_BYTES) if ready else b""
    first = port.read(1)
    if not first:
        return first
    waiting = port.in_waiting
    return first + port.read(waiting) if waiting else first


def evo_reader(
    url: str,
    *,
    now: Callable[[], float],
    send_init: bool = True,
    mode: EvoMode = EvoMode.AUTO,
    baudrate: int = EVO_BAUDRATE,
    options: ReaderOptions | None = None,
) -> SerialReader[LaserReading]:
    """A TeraRanger Evo reader; ``send_init`` writes "start streaming" then "binary mode"."""
    return SerialReader(
        url,
        EvoDecoder(mode),
        now=now,
        baudrate=baudrate,
        init_bytes=EVO_INIT_SEQUENCE if send_init else b"",
        options=options,
    )


def linktrack_reader(
    url: str,
    *,
    now: Callable[[], float],
    baudrate: int = LINKTRACK_BAUDRATE,
    options: ReaderOptions | None = None,
) -> SerialReader[NodeFrame]:
    """A Nooploop LinkTrack reader (NodeFrame2 and NodeFrame3)."""
    return SerialReader(url, LinkTrackDecoder(), now=now, baudrate=baudrate, options=options)
