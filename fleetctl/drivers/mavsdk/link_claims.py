"""One process per vehicle link on this computer: an exclusive claim on each link, held for a command.

A second ``fleetctl hover`` on the fleet of a first one that flies used to pass preflight and take
the fleet: MAVSDK's UDP socket shares its port (measured on four PX4 v1.15.4 SITL vehicles: the
later process received the datagrams, and the first lost every link at once). So every command
that connects to a fleet's vehicles (hover/goto/track, preflight, params apply, logs pull) first
claims each vehicle's link with :func:`claim_links`, and holds the claims until it is done::

    with claim_links(config, "fleetctl hover"):   # LinkHeld (a ClaimError) before anything connects
        ...                                        # connect, check, fly, close

A claim is an exclusive ``fcntl.flock`` on one lock file per link in :func:`claims_folder`
(``$XDG_RUNTIME_DIR/fleetctl``, else ``/tmp/fleetctl-<uid>``); the holder's pid, command, command
line and start time are written inside, so that a refusal names it. The kernel drops a flock with
the last descriptor of its process, so a crashed or killed holder leaves no stale claim: the file
stays, the lock does not. The descriptors are close-on-exec, so a program the holder starts does
not inherit its claims.

The key is what MAVSDK opens (:func:`link_key`): the port of a listening URL, whatever the
interface (``udpin://0.0.0.0:14541`` and ``udpin://127.0.0.1:14541`` bind the same port), the
peer of a sending one, the device of a serial one. Claims are reentrant in one process (the
flight's own ``--pull-logs`` claims what the flight holds), counted, and released by the last
holder. They are per user (the folder is), and per computer: a ground station on another
computer is not seen (docs/one-controller.md).
"""

from __future__ import annotations

import contextlib
import fcntl
import json
import os
import sys
import threading
import time
from collections.abc import Iterator
from dataclasses import dataclass, field
from datetime import datetime
from enum import StrEnum
from pathlib import Path

from fleetctl.config import ConfigError, FleetConfig
from fleetctl.vehicle import VehicleError

__all__ = ["ClaimError", "Holder", "LinkHeld", "LinkKey", "Transport", "claim_links", "claims_folder", "link_key"]

RECORD_WAIT_S = 0.5  # a holder writes its record just after it locks: how long a refusal waits to read it


class Transport(StrEnum):
    """What MAVSDK opens for a URL: a local port it binds (``udp``, ``tcp``), a peer it sends to or
    connects to (``udp-to``, ``tcp-to``), or a serial device."""

    UDP = "udp"
    TCP = "tcp"
    UDP_TO = "udp-to"
    TCP_TO = "tcp-to"
    SERIAL = "serial"


@dataclass(frozen=True, slots=True)
class LinkKey:
    """One link as this computer's kernel sees it: ``where`` is a port, ``host:port`` or a device path."""

    transport: Transport
    where: str

    @property
    def label(self) -> str:
        """As the refusal says it: ``udp 14540``, ``udp to 10.0.0.7:14550``, ``serial /dev/ttyACM0``."""
        return f"{self.transport.value.replace('-', ' ')} {self.where}"

    @property
    def file_name(self) -> str:
        safe = "".join(c if c.isalnum() or c in ".-" else "_" for c in self.where.strip("/"))
        return f"{self.transport.value}-{safe}.lock"


def link_key(url: str) -> LinkKey:
    """The key of a MAVSDK connection URL (the forms of ``config/urls.py``); ValueError otherwise."""
    scheme, sep, rest = url.partition("://")
    host, colon, tail = rest.rpartition(":")
    if not sep or not colon:
        raise ValueError(f"{url!r}: not a MAVSDK connection URL")
    if scheme in ("serial", "serial_flowcontrol"):
        return LinkKey(Transport.SERIAL, os.path.realpath(host))  # a /dev/serial/by-id link is its device
    if not tail.isdigit():
        raise ValueError(f"{url!r}: the port {tail!r} is not a number")
    port = str(int(tail))
    kinds = {"udpin": Transport.UDP, "tcpin": Transport.TCP, "udpout": Transport.UDP_TO, "tcpout": Transport.TCP_TO}
    if scheme not in kinds:
        raise ValueError(f"{url!r}: not a MAVSDK connection URL")
    kind = kinds[scheme]
    return LinkKey(kind, port if kind in (Transport.UDP, Transport.TCP) else f"{host}:{port}")


def claims_folder() -> Path:
    """Where the lock files are: ``$XDG_RUNTIME_DIR/fleetctl``, else ``/tmp/fleetctl-<uid>``."""
    runtime = os.environ.get("XDG_RUNTIME_DIR")
    return Path(runtime) / "fleetctl" if runtime else Path("/tmp") / f"fleetctl-{os.getuid()}"


@dataclass(frozen=True, slots=True)
class Holder:
    """The process that holds a claim, as it wrote itself into the lock file."""

    pid: int
    command: str
    argv: tuple[str, ...]
    started_unix: float

    def describe(self) -> str:
        """``fleetctl hover (pid 1234), started 06:50:12`` (the date too if not today)."""
        started = datetime.fromtimestamp(self.started_unix)
        when = started.strftime("%H:%M:%S" if started.date() == datetime.now().date() else "%Y-%m-%d %H:%M:%S")
        return f"{self.command} (pid {self.pid}), started {when}"


class ClaimError(VehicleError):
    """The links could not be claimed, so nothing was connected: the command ends, exit code 1
    (``cli.py``: a refusal of the moment, as a vehicle's, not a wrong argument)."""


class LinkHeld(ClaimError):
    """A vehicle's link is claimed by another live process."""

    def __init__(self, vehicle_id: str, key: LinkKey, holder: Holder | None, others: tuple[str, ...] = ()) -> None:
        self.key = key
        self.holder = holder
        by = holder.describe() if holder else "another process (its record could not be read)"
        also = f" (so are the links of {', '.join(others)})" if others else ""
        super().__init__(vehicle_id, f"its link {key.label} is held by {by}{also}; one fleetctl per fleet")


@dataclass(slots=True)
class _Claim:
    fd: int
    count: int = 1


@dataclass(slots=True)
class _Registry:
    """This process's claims by key (reentrant), under a lock: claims may be taken from threads."""

    claims: dict[tuple[Path, LinkKey], _Claim] = field(default_factory=dict)
    lock: threading.Lock = field(default_factory=threading.Lock)


_HELD = _Registry()


@contextlib.contextmanager
def claim_links(config: FleetConfig, command: str, *, folder: Path | None = None) -> Iterator[list[LinkKey]]:
    """Claim every vehicle's link of ``config`` for ``command`` (``"fleetctl hover"``), all or none;
    yields the keys. :class:`LinkHeld` when another process holds one (the claims taken are given
    back first); :class:`ConfigError` when two vehicles share a link; :class:`ClaimError` when
    the folder cannot be used."""
    where = folder or claims_folder()
    keys: dict[LinkKey, str] = {}
    for v in config.vehicles:
        key = link_key(v.url)
        if key in keys:
            raise ConfigError(f"{config.source}: vehicles {keys[key]} and {v.id} share the link {key.label}")
        keys[key] = v.id
    _make_folder(where)
    taken: list[LinkKey] = []
    held: list[tuple[str, LinkKey, Holder | None]] = []
    try:
        for key, vid in keys.items():
            if _take(where, key, command):
                taken.append(key)
            else:
                held.append((vid, key, _holder(where / key.file_name)))
        if held:
            vid, key, holder = held[0]
            raise LinkHeld(vid, key, holder, tuple(h[0] for h in held[1:]))
        yield list(keys)
    finally:
        for key in taken:
            _give_back(where, key)


def _make_folder(folder: Path) -> None:
    try:
        folder.mkdir(mode=0o700, parents=True, exist_ok=True)
        owner = folder.stat().st_uid
    except OSError as exc:
        raise ClaimError("fleet", f"cannot claim the vehicles' links in {folder}: {exc.strerror}") from None
    if owner != os.getuid():  # another user's folder in /tmp: its lock files are not ours to trust
        raise ClaimError("fleet", f"cannot claim the vehicles' links in {folder}: it belongs to uid {owner}")


def _take(folder: Path, key: LinkKey, command: str) -> bool:
    """Lock ``key``'s file and write this process into it; False if another process holds it."""
    with _HELD.lock:
        mine = _HELD.claims.get((folder, key))
        if mine is not None:
            mine.count += 1
            return True
        path = folder / key.file_name
        try:
            fd = os.open(path, os.O_RDWR | os.O_CREAT | os.O_CLOEXEC, 0o600)
        except OSError as exc:
            raise ClaimError("fleet", f"cannot claim the link {key.label}: {path}: {exc.strerror}") from None
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            os.close(fd)
            return False
        record = {"pid": os.getpid(), "command": command, "argv": sys.argv, "started_unix": time.time()}
        os.ftruncate(fd, 0)
        os.pwrite(fd, json.dumps(record).encode(), 0)
        _HELD.claims[(folder, key)] = _Claim(fd)
        return True


def _give_back(folder: Path, key: LinkKey) -> None:
    with _HELD.lock:
        mine = _HELD.claims[(folder, key)]
        mine.count -= 1
        if mine.count == 0:
            del _HELD.claims[(folder, key)]
            os.close(mine.fd)  # the last descriptor: the kernel drops the flock (the file stays, unlocked)


def _holder(path: Path) -> Holder | None:
    """The live holder written in ``path``; None if no readable record of a live process appears in
    :data:`RECORD_WAIT_S` (it has just locked and not yet written, or its record is of a dead one)."""
    deadline = time.monotonic() + RECORD_WAIT_S
    while True:
        holder = _read_record(path)
        if holder is not None and _alive(holder.pid):
            return holder
        if time.monotonic() >= deadline:
            return holder
        time.sleep(0.02)


def _read_record(path: Path) -> Holder | None:
    try:
        raw = json.loads(path.read_text(encoding="utf-8"))
        return Holder(int(raw["pid"]), str(raw["command"]), tuple(map(str, raw["argv"])), float(raw["started_unix"]))
    except (OSError, ValueError, KeyError, TypeError):
        return None


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True
