"""What crosses one direction of the radio, by MAVLink message and by wall-clock second, sans I/O:
the measure of what a link must carry (docs/radio.md, "What a vehicle needs of a radio").

Each datagram offered to the radio (before any loss: what PX4 or fleetctl asked the air to carry)
is split into its MAVLink frames: MAVLink 2 starts 0xFD, a 10-byte header (payload length at byte
1, incompatibility flags at 2, the 24-bit message id at 7-9), the payload, a 2-byte CRC, and 13
bytes of signature when flag 0x01 is set; MAVLink 1 starts 0xFE, a 6-byte header (message id at
byte 5), the payload and the CRC (mavlink.io, "Packet Serialization"). A byte that starts no frame
is skipped. Counts are kept per whole second of the clock the caller gives (the relay gives the
wall clock, so a flight log's mission phase can be cut out of them) and per message id.
"""

from __future__ import annotations

from collections import defaultdict
from collections.abc import Iterator, Mapping
from dataclasses import dataclass, field
from typing import Any

__all__ = ["Traffic", "mavlink_frames"]

STX_V2, STX_V1 = 0xFD, 0xFE
V2_OVERHEAD, V1_OVERHEAD, SIGNATURE = 12, 8, 13  # header + CRC; a signed frame's tail
SIGNED = 0x01  # MAVLINK_IFLAG_SIGNED


def mavlink_frames(data: bytes) -> Iterator[tuple[int, int]]:
    """(message id, bytes on the wire) of each whole MAVLink frame in ``data``, in order."""
    i, n = 0, len(data)
    while i < n:
        stx = data[i]
        if stx == STX_V2 and i + 10 <= n:
            size = V2_OVERHEAD + data[i + 1] + (SIGNATURE if data[i + 2] & SIGNED else 0)
            msgid = data[i + 7] | data[i + 8] << 8 | data[i + 9] << 16
        elif stx == STX_V1 and i + 6 <= n:
            size, msgid = V1_OVERHEAD + data[i + 1], data[i + 5]
        else:
            i += 1
            continue
        if i + size > n:  # a frame cut short: not counted
            return
        yield msgid, size
        i += size


@dataclass
class Traffic:
    """One direction's frames: ``seconds[s][msgid] = [frames, bytes]`` for each whole second ``s``."""

    seconds: dict[int, dict[int, list[int]]] = field(default_factory=lambda: defaultdict(dict))

    def add(self, t_s: float, data: bytes) -> None:
        second = self.seconds[int(t_s)]
        for msgid, size in mavlink_frames(data):
            tally = second.setdefault(msgid, [0, 0])
            tally[0] += 1
            tally[1] += size

    def window(self, start_s: float, end_s: float) -> dict[int, tuple[int, int]]:
        """msgid -> (frames, bytes) over the whole seconds from ``start_s`` up to ``end_s``."""
        out: dict[int, list[int]] = {}
        for s in range(int(start_s), int(end_s)):
            for msgid, (frames, size) in self.seconds.get(s, {}).items():
                tally = out.setdefault(msgid, [0, 0])
                tally[0] += frames
                tally[1] += size
        return {k: (v[0], v[1]) for k, v in out.items()}

    def bytes_per_s(self, start_s: float, end_s: float) -> float:
        """The mean bytes a second over the whole seconds from ``start_s`` up to ``end_s``."""
        seconds = int(end_s) - int(start_s)
        return sum(b for _, b in self.window(start_s, end_s).values()) / seconds if seconds > 0 else 0.0

    def to_json(self) -> dict[str, dict[str, list[int]]]:
        return {str(s): {str(m): list(v) for m, v in ids.items()} for s, ids in sorted(self.seconds.items())}

    @classmethod
    def from_json(cls, data: Mapping[str, Mapping[str, Any]]) -> Traffic:
        traffic = cls()
        for s, ids in data.items():
            traffic.seconds[int(s)] = {int(m): [int(v[0]), int(v[1])] for m, v in ids.items()}
        return traffic
