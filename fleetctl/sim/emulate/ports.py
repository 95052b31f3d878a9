"""Free loopback port ranges, for emulators started by tests and benchmarks on ports they choose."""

from __future__ import annotations

import random
import socket
from collections.abc import Sequence
from pathlib import Path

__all__ = ["free_base_port"]

LOWEST_PORT = 20000  # above the registered ports most services use
EPHEMERAL_PORT_RANGE = Path("/proc/sys/net/ipv4/ip_local_port_range")  # Linux; its default 32768 60999


def _ephemeral_ports() -> tuple[int, int]:
    """The kernel's range for ports a socket gets without binding (Linux's default elsewhere)."""
    try:
        low, high = (int(v) for v in EPHEMERAL_PORT_RANGE.read_text().split())
    except (OSError, ValueError):
        return 32768, 60999
    return low, high


def free_base_port(
    n: int,
    *,
    kind: int = socket.SOCK_DGRAM,
    also_at: Sequence[int] = (),
    rng: random.Random | None = None,
) -> int:
    """A base port such that base .. base+n-1 (and base+k .. base+k+n-1 for each k in ``also_at``)
    are free on 127.0.0.1 right now, for ``kind`` (UDP by default; ``socket.SOCK_STREAM`` for TCP).

    Free now, not reserved: another process may take one before the caller binds it. The range
    is chosen below the kernel's ephemeral ports, where nothing is handed out unasked: a socket
    that sends without binding (MAVSDK's, an emulator's, PX4's) gets its port from the ephemeral
    range, and once took a port of a range chosen inside it between the choice and the bind."""
    rng = rng or random.Random()
    span = max((0, *also_at)) + n
    low, high = LOWEST_PORT, _ephemeral_ports()[0] - 1
    if high - span < low:  # an unusual ephemeral range leaves no room below it: anywhere, as before
        high = 60000
    for _ in range(200):
        base = rng.randint(low, high - span)
        socks: list[socket.socket] = []
        try:
            for offset in (0, *also_at):
                for i in range(n):
                    s = socket.socket(socket.AF_INET, kind)
                    socks.append(s)
                    s.bind(("127.0.0.1", base + offset + i))
            return base
        except OSError:
            continue
        finally:
            for s in socks:
                s.close()
    raise RuntimeError("no free port range found on 127.0.0.1")
