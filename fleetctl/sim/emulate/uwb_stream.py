"""What each vehicle's emulated LinkTrack module sends: its ranges as NodeFrame3 (or NodeFrame2).

A range is sent once, when the SimSensors takes it (``[sim] uwb_rate_hz``), encoded with
``sensors/linktrack.py``: every new range of vehicle i's module (to the other vehicles' nodes and
the target's tag) in one frame, stamped with the World's clock in milliseconds.
"""

from __future__ import annotations

from collections.abc import Sequence
from functools import partial

import numpy as np

from fleetctl.sensors.base import SensorFrame
from fleetctl.sensors.linktrack import (
    NODEFRAME2_ID,
    NODEFRAME3_ID,
    LinkTrackRole,
    NodeRange,
    encode_nodeframe,
)

__all__ = ["UwbStreams", "default_node_ids"]


def default_node_ids(n_vehicles: int, target_node: int) -> list[int]:
    """UWB node ids 1, 2, ... for the vehicles, skipping the target's id."""
    return [node for node in range(1, n_vehicles + 2) if node != target_node][:n_vehicles]


class UwbStreams:
    """The LinkTrack frames of ``n`` vehicles not yet sent, and the range each module last sent."""

    def __init__(self, n: int, node_ids: Sequence[int] | None, target_node: int, frame_id: int) -> None:
        nodes = list(node_ids) if node_ids is not None else default_node_ids(n, target_node)
        if len(nodes) != n or len(set(nodes) | {target_node}) != n + 1 or not all(0 <= v <= 255 for v in nodes):
            raise ValueError(f"node_ids: expected {n} distinct ids in 0..255 other than the target's {target_node}")
        if frame_id not in (NODEFRAME2_ID, NODEFRAME3_ID):
            raise ValueError(f"uwb_frame_id: expected 0x04 or 0x05, got {frame_id:#x}")
        self.node_ids = nodes
        self.target_node = target_node
        self._encode = partial(encode_nodeframe, frame_id=frame_id)
        self._sent_stamp_s = np.full((n, n + 1), -np.inf)
        self.last_sent_m = np.full((n, n + 1), np.nan)  # what each module last sent, by column

    def new_frames(self, frame: SensorFrame, t_s: float) -> list[tuple[int, bytes]]:
        """``(vehicle, frame)`` for each module that took a range since the last call."""
        n = len(self.node_ids)
        clock_ms = int(t_s * 1000.0) & 0xFFFFFFFF
        out = []
        for i in range(n):
            new = (frame.uwb_stamp_s[i] > self._sent_stamp_s[i]) & np.isfinite(frame.uwb_m[i])
            new[i] = False
            if not new.any():
                continue
            columns = np.flatnonzero(new)
            self._sent_stamp_s[i, columns] = frame.uwb_stamp_s[i, columns]
            self.last_sent_m[i, columns] = frame.uwb_m[i, columns]
            ranges = [self._node_range(int(k), float(frame.uwb_m[i, k]), n) for k in columns]
            out.append((i, self._encode(self.node_ids[i], ranges, system_time_ms=clock_ms, local_time_ms=clock_ms)))
        return out

    def _node_range(self, column: int, distance_m: float, n: int) -> NodeRange:
        if column == n:
            return NodeRange(self.target_node, distance_m, remote_role=LinkTrackRole.TAG)
        return NodeRange(self.node_ids[column], distance_m)
