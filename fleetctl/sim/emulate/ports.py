"""Free loopback port ranges, for emulators started by tests and benchmarks on ports they choose."""

from __future__ import annotations

import random
import socket
from collections.abc import Sequence

__all__ = ["free_base_port"]


def free_base_port(
    n: int,
    *,
    kind: int = socket.SOCK_DGRAM,
    also_at: Sequence[int] = (),
    rng: random.Random | None = None,
) -> int:
    """A base port such that base .. base+n-1 (and base+k .. base+k+n-1 for each k in ``also_at``)
    are free on 127.0.0.1 right now, for ``kind`` (UDP by default; ``socket.SOCK_STREAM`` for TCP).

    Free now, not reserved: another process may take one before the caller binds it."""
    rng = rng or random.Random()
    span = max((0, *also_at)) + n
    for _ in range(200):
        base = rng.randint(20000, 60000 - span)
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
