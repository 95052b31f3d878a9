"""Nooploop LinkTrack NodeFrame2 (0x04) and NodeFrame3 (0x05), sans-I/O: bytes in, frames out.

Layouts checked against Nooploop's ``nlink_unpack`` (repository ``nooploop-dev/nlink_parser``,
``src/utils/nlink_unpack/``): ``nlink_linktrack_nodeframe2.c`` (fixed part 119 bytes, 13-byte
nodes), ``nlink_linktrack_nodeframe3.c`` (fixed part 21 bytes, 7-byte nodes), ``nlink_utils.c``
(sum checksum over all bytes before the last; signed 24-bit little-endian distances),
``nlink_utils.h`` (frame length = bytes 2-3 little-endian; distance / 1000 -> m; RSSI / -2 ->
dBm; voltage / 1000 -> V) and ``nlink_typedef.h`` (roles). All multi-byte fields little-endian.

The frame length must equal ``fixed + nodes * node_size + 1`` (checksum) with ``nodes`` the valid
node count byte. ``nlink_unpack`` does not check this; it holds for the NodeFrame1 sample in
``nlink_unpack/example.c`` (length 68 = 27 + 2 * 20 + 1) and is assumed for NodeFrame2/3. It
lets an absurd or inconsistent length be rejected from the first four bytes.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from enum import IntEnum

from fleetctl.sensors.base import UwbRange

__all__ = [
    "LINKTRACK_BAUDRATE",
    "NODEFRAME2_ID",
    "NODEFRAME3_ID",
    "LinkTrackDecoder",
    "LinkTrackRole",
    "NodeFrame",
    "NodeRange",
    "encode_nodeframe",
    "to_uwb_ranges",
]

LINKTRACK_BAUDRATE = 921600
FRAME_HEADER = 0x55
NODEFRAME2_ID = 0x04
NODEFRAME3_ID = 0x05
_MAX_NODES = 255  # the valid node count is one byte
_INT24_MIN, _INT24_MAX = -(1 << 23), (1 << 23) - 1


class LinkTrackRole(IntEnum):
    """Role byte values (``linktrack_role_e`` in nlink_typedef.h)."""

    NODE = 0
    ANCHOR = 1
    TAG = 2
    CONSOLE = 3
    DT_MASTER = 4
    DT_SLAVE = 5
    MONITOR = 6


@dataclass(frozen=True, slots=True)
class NodeRange:
    """One remote node as a NodeFrame reports it; RSSI in dBm (raw byte / -2)."""

    remote_node: int
    distance_m: float
    fp_rssi_dbm: float = -80.0
    rx_rssi_dbm: float = -80.0
    remote_role: int = LinkTrackRole.NODE


@dataclass(frozen=True, slots=True)
class NodeFrame:
    """One decoded NodeFrame2/3 of the module whose node id is ``local_node``.

    ``system_time_ms`` / ``local_time_ms`` are the module's raw uint32 clocks (milliseconds per
    Nooploop's documentation); ``stamp_s`` is our arrival time on the caller's clock.
    """

    frame_id: int
    local_node: int
    role: int
    system_time_ms: int
    local_time_ms: int
    voltage_v: float
    ranges: tuple[NodeRange, ...]
    stamp_s: float


@dataclass(frozen=True, slots=True)
class _Layout:
    fixed_bytes: int  # through the valid node count byte, which is the last fixed byte
    node_bytes: int
    local_time_at: int
    system_time_at: int
    voltage_at: int

    def nodes_for_length(self, length: int) -> int | None:
        body = length - self.fixed_bytes - 1
        nodes, extra = divmod(body, self.node_bytes)
        return nodes if body >= 0 and extra == 0 and nodes <= _MAX_NODES else None


_LAYOUTS = {
    NODEFRAME2_ID: _Layout(119, 13, local_time_at=102, system_time_at=6, voltage_at=116),
    NODEFRAME3_ID: _Layout(21, 7, local_time_at=6, system_time_at=10, voltage_at=18),
}


def _u32(data: bytes, at: int) -> int:
    return int.from_bytes(data[at : at + 4], "little")


def _parse(frame_id: int, layout: _Layout, frame: bytes, stamp_s: float) -> NodeFrame:
    ranges = []
    for k in range(frame[layout.fixed_bytes - 1]):
        at = layout.fixed_bytes + k * layout.node_bytes
        ranges.append(
            NodeRange(
                remote_node=frame[at + 1],
                distance_m=int.from_bytes(frame[at + 2 : at + 5], "little", signed=True) / 1000.0,
                fp_rssi_dbm=frame[at + 5] / -2.0,
                rx_rssi_dbm=frame[at + 6] / -2.0,
                remote_role=frame[at],
            )
        )
    return NodeFrame(
        frame_id=frame_id,
        local_node=frame[5],
        role=frame[4],
        system_time_ms=_u32(frame, layout.system_time_at),
        local_time_ms=_u32(frame, layout.local_time_at),
        voltage_v=int.from_bytes(frame[layout.voltage_at : layout.voltage_at + 2], "little") / 1000,
        ranges=tuple(ranges),
        stamp_s=stamp_s,
    )


class LinkTrackDecoder:
    """Incremental NodeFrame2/NodeFrame3 decoder: ``feed(bytes, stamp_s) -> list[NodeFrame]``.

    Counters: ``frames`` decoded, ``checksum_errors`` frames whose sum failed, ``length_errors``
    headers whose length field (or node count) was impossible, ``resyncs`` runs of discarded
    bytes. Other Nooploop frames on the line are not parsed: they count as discarded bytes.
    """

    def __init__(self) -> None:
        self.frames = 0
        self.checksum_errors = 0
        self.length_errors = 0
        self.resyncs = 0
        # Capped: junk is dropped as soon as it is seen, so the buffer only ever holds one
        # candidate frame from its header on, and a header is believed only with a length that
        # fits its layout (at most 119 + 255 * 13 + 1 = 3435 bytes). A length field claiming
        # 60,000 bytes is rejected from the first four bytes instead of stalling the stream.
        self._buf = bytearray()
        self._discarding = False

    @property
    def buffered_bytes(self) -> int:
        """Bytes held back waiting for the rest of a frame (at most one NodeFrame2, 3435)."""
        return len(self._buf)

    def reset(self) -> None:
        """Forget partial input (call when the byte stream restarts, e.g. after a reconnect)."""
        self._buf.clear()
        self._discarding = False

    def feed(self, data: bytes, stamp_s: float) -> list[NodeFrame]:
        """Consume ``data``; return the frames it completed, stamped ``stamp_s`` (seconds)."""
        buf = self._buf
        buf += data
        out: list[NodeFrame] = []
        i = 0
        while i < len(buf):
            if buf[i] != FRAME_HEADER:
                j = buf.find(FRAME_HEADER, i)
                i = len(buf) if j < 0 else j
                self._discard()
                continue
            if len(buf) - i < 4:
                break
            layout = _LAYOUTS.get(buf[i + 1])
            if layout is None:
                self._discard()
                i += 1
                continue
            length = buf[i + 2] | buf[i + 3] << 8
            nodes = layout.nodes_for_length(length)
            if nodes is None:
                self.length_errors += 1
                self._discard()
                i += 1
                continue
            if len(buf) - i < length:
                break  # wait for the rest of a plausible frame
            frame = bytes(buf[i : i + length])
            if sum(frame[:-1]) & 0xFF != frame[-1]:
                self.checksum_errors += 1
                self._discard()
                i += 1
                continue
            if frame[layout.fixed_bytes - 1] != nodes:
                self.length_errors += 1
                self._discard()
                i += 1
                continue
            out.append(_parse(buf[i + 1], layout, frame, stamp_s))
            self.frames += 1
            self._discarding = False
            i += length
        del buf[:i]
        return out

    def _discard(self) -> None:
        if not self._discarding:
            self.resyncs += 1
            self._discarding = True


def to_uwb_ranges(frame: NodeFrame) -> list[UwbRange]:
    """The frame's ranges as :class:`UwbRange` (metres, as measured; no outlier gating here)."""
    return [UwbRange(frame.local_node, r.remote_node, r.distance_m, frame.stamp_s) for r in frame.ranges]


def _byte(value: int, what: str) -> int:
    if not 0 <= value <= 0xFF:
        raise ValueError(f"{what} must fit one byte, got {value}")
    return value


def _int24(distance_m: float) -> bytes:
    if not math.isfinite(distance_m):
        raise ValueError(f"distance must be finite, got {distance_m!r}")
    mm = round(distance_m * 1000.0)
    if not _INT24_MIN <= mm <= _INT24_MAX:
        raise ValueError(f"{distance_m} m does not fit a signed 24-bit millimetre count")
    return mm.to_bytes(3, "little", signed=True)


def _rssi(dbm: float) -> int:
    return _byte(round(dbm * -2.0), f"RSSI {dbm} dBm as raw / -2")


def encode_nodeframe(
    local_id: int,
    ranges: Sequence[NodeRange],
    *,
    frame_id: int = NODEFRAME3_ID,
    role: int = LinkTrackRole.NODE,
    system_time_ms: int = 0,
    local_time_ms: int = 0,
    voltage_v: float = 5.0,
) -> bytes:
    """A NodeFrame3 (0x05, the default) or NodeFrame2 (0x04) as the module sends it: distances
    rounded to whole millimetres; NodeFrame2's position, velocity, IMU and quaternion fields zero."""
    layout = _LAYOUTS[frame_id]
    if len(ranges) > _MAX_NODES:
        raise ValueError(f"at most {_MAX_NODES} nodes a frame, got {len(ranges)}")
    length = layout.fixed_bytes + len(ranges) * layout.node_bytes + 1
    out = bytearray(layout.fixed_bytes)
    out[0:4] = bytes([FRAME_HEADER, frame_id]) + length.to_bytes(2, "little")
    out[4] = _byte(role, "role")
    out[5] = _byte(local_id, "local node id")
    out[layout.system_time_at : layout.system_time_at + 4] = system_time_ms.to_bytes(4, "little")
    out[layout.local_time_at : layout.local_time_at + 4] = local_time_ms.to_bytes(4, "little")
    out[layout.voltage_at : layout.voltage_at + 2] = round(voltage_v * 1000).to_bytes(2, "little")
    out[layout.fixed_bytes - 1] = len(ranges)
    for r in ranges:
        node = bytearray([_byte(r.remote_role, "role"), _byte(r.remote_node, "remote node id")])
        node += _int24(r.distance_m) + bytes([_rssi(r.fp_rssi_dbm), _rssi(r.rx_rssi_dbm)])
        node += b"\x00" * (layout.node_bytes - len(node))
        if frame_id == NODEFRAME2_ID:  # the node's system time, then 2 reserved bytes
            node[7:11] = system_time_ms.to_bytes(4, "little")
        out += node
    out.append(sum(out) & 0xFF)
    return bytes(out)
