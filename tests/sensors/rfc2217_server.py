"""An RFC 2217 server on a loopback port it chose, for the reader's tests: pyserial's
``serial.rfc2217.PortManager`` in front of a ``loop://`` port, as pyserial's examples/rfc2217_server.py
does. What the client writes comes back (the loop), and :meth:`Rfc2217Server.send` plays a sensor."""

from __future__ import annotations

import contextlib
import socket
import threading

import serial
import serial.rfc2217


class _Connection:
    """What PortManager writes telnet answers to."""

    def __init__(self, sock: socket.socket) -> None:
        self.sock = sock

    def write(self, data: bytes) -> None:
        self.sock.sendall(data)


class Rfc2217Server:
    """One client at a time; ``with Rfc2217Server() as server: ... server.url``."""

    def __init__(self) -> None:
        self._listener = socket.create_server(("127.0.0.1", 0))
        self.port = self._listener.getsockname()[1]
        self._loop = serial.serial_for_url("loop://", timeout=0.05)
        self._stop = threading.Event()
        self._client: socket.socket | None = None
        self._manager: serial.rfc2217.PortManager | None = None
        self._threads = [threading.Thread(target=self._accept), threading.Thread(target=self._to_client)]

    @property
    def url(self) -> str:
        return f"rfc2217://127.0.0.1:{self.port}"

    def send(self, data: bytes) -> None:
        """Bytes from the 'sensor': into the loop, out to the client."""
        self._loop.write(data)

    def __enter__(self) -> Rfc2217Server:
        for t in self._threads:
            t.start()
        return self

    def __exit__(self, *exc_info: object) -> None:
        self._stop.set()
        with contextlib.suppress(OSError):
            self._listener.close()
        if self._client is not None:
            with contextlib.suppress(OSError):
                self._client.shutdown(socket.SHUT_RDWR)
        for t in self._threads:
            t.join(timeout=5.0)
        self._loop.close()

    def _accept(self) -> None:
        self._listener.settimeout(0.1)
        while not self._stop.is_set():
            try:
                client, _ = self._listener.accept()
            except (TimeoutError, OSError):
                continue
            self._client = client
            self._manager = serial.rfc2217.PortManager(self._loop, _Connection(client))
            with contextlib.suppress(OSError):
                while data := client.recv(1024):
                    self._loop.write(b"".join(self._manager.filter(data)))
            client.close()
            self._client = self._manager = None

    def _to_client(self) -> None:
        while not self._stop.is_set():
            data = self._loop.read(self._loop.in_waiting or 1)
            client, manager = self._client, self._manager
            if data and client is not None and manager is not None:
                with contextlib.suppress(OSError):
                    client.sendall(b"".join(manager.escape(data)))
