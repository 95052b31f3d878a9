"""What each vehicle's emulated TeraRanger Evo sends: its readings as Evo frames, and its commands.

A reading is sent once, when the SimSensors takes it (``[sim] laser_rate_hz``), encoded with
``sensors/teraranger.py``; a reading outside the Evo's 0.5-60 m range goes out as "too close"
(true height below the middle of the range) or "too far". Each client may send the Evo's
commands: text mode, binary mode, start and stop streaming are honoured per connection.
"""

from __future__ import annotations

import numpy as np

from fleetctl.sensors.base import LaserStatus, SensorFrame
from fleetctl.sensors.teraranger import (
    CMD_BINARY_MODE,
    CMD_START_STREAMING,
    CMD_STOP_STREAMING,
    CMD_TEXT_MODE,
    encode_binary,
    encode_text,
)
from fleetctl.sim.emulate.sensor_ports import PortClient
from fleetctl.sim.sensors import EVO_MAX_M, EVO_MIN_M

__all__ = ["LaserStreams", "apply_evo_commands", "evo_value"]

_EVO_COMMANDS = (CMD_TEXT_MODE, CMD_BINARY_MODE, CMD_START_STREAMING, CMD_STOP_STREAMING)
_EVO_TOO_CLOSE_BELOW_M = (EVO_MIN_M + EVO_MAX_M) / 2


def evo_value(reading_m: float, true_height_m: float) -> float | LaserStatus:
    """What the Evo reports for a reading: the distance, or "too close" / "too far" out of range."""
    if np.isfinite(reading_m):
        return reading_m
    return LaserStatus.TOO_CLOSE if true_height_m < _EVO_TOO_CLOSE_BELOW_M else LaserStatus.TOO_FAR


class LaserStreams:
    """The Evo frames of ``n`` vehicles not yet sent, and what each one last sent."""

    def __init__(self, n: int) -> None:
        self._sent_stamp_s = np.full(n, -np.inf)
        self.last_sent: list[float | LaserStatus | None] = [None] * n

    def new_frames(self, frame: SensorFrame, height_m: np.ndarray) -> list[tuple[int, bytes, bytes]]:
        """``(vehicle, binary frame, text frame)`` for each laser reading taken since the last call."""
        out = []
        for i in map(int, np.flatnonzero(frame.laser_stamp_s > self._sent_stamp_s)):
            self._sent_stamp_s[i] = frame.laser_stamp_s[i]
            value = evo_value(float(frame.laser_m[i]), float(height_m[i]))
            self.last_sent[i] = value
            out.append((i, encode_binary(value), encode_text(value)))
        return out


def apply_evo_commands(client: PortClient, pending: bytearray) -> None:
    """Apply the Evo commands in ``pending`` in order; keep only a tail that may begin one."""
    while True:
        found = [(at, cmd) for cmd in _EVO_COMMANDS if (at := pending.find(cmd)) >= 0]
        if not found:
            break
        at, cmd = min(found)
        if cmd in (CMD_TEXT_MODE, CMD_BINARY_MODE):
            client.text_mode = cmd == CMD_TEXT_MODE
        else:
            client.streaming = cmd == CMD_START_STREAMING
        del pending[: at + len(cmd)]
    longest = max(len(cmd) for cmd in _EVO_COMMANDS)
    del pending[: max(0, len(pending) - (longest - 1))]
