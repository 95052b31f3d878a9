"""An emulated PX4's flight logs: one ULog per armed period, served over MAVLink's log protocol.

Recording: as PX4's logger with its default ``SDLOG_MODE`` 0 ("from arming until disarm"), a log
begins when the vehicle arms and is closed when it disarms; while open it holds the vehicle's
local position and velocity at :data:`SAMPLE_HZ` (``ulog.py``). Only closed logs are listed. Tests
may add logs of their own with :meth:`Px4Logs.add`.

Serving (MAVLink common.xml, messages 117-122; pymavlink's ``common`` dialect for the fields):
LOG_REQUEST_LIST(start, end) is answered with one LOG_ENTRY(id, num_logs, last_log_num, time_utc,
size) per log in the range, ids counted from 0 as PX4 does, and a single LOG_ENTRY with
``num_logs = 0`` when there is none (MAVSDK's log_files_impl.cpp reads that as "no logs");
LOG_REQUEST_DATA(id, ofs, count) with LOG_DATA(id, ofs, count, data[90]) messages covering the
bytes asked for, up to the file's end; LOG_REQUEST_END needs no answer (every request is served at
once). MAVSDK asks for 128 x 90 bytes at a time (log_files_impl.hpp, CHUNK_SIZE).
"""

from __future__ import annotations

import math
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field

from pymavlink.dialects.v20 import common as mavlink

from fleetctl.sim.emulate.px4_state import Px4State
from fleetctl.sim.emulate.ulog import ulog_file

__all__ = ["DATA_LEN", "Px4Logs", "ServedLog"]

DATA_LEN = 90  # LOG_DATA.data is uint8_t[90]
SAMPLE_HZ = 5.0


@dataclass(frozen=True, slots=True)
class ServedLog:
    time_utc_s: int  # LOG_ENTRY.time_utc: when the log began, seconds since 1970 (0: unknown)
    data: bytes


@dataclass
class _Recording:
    start_s: float
    time_utc_s: int
    samples: list[tuple[float, ...]] = field(default_factory=list)
    next_sample_s: float = -math.inf  # the first sample at the start


class Px4Logs:
    """The logs of one emulated vehicle; ``answer`` turns a log request into the messages to send."""

    def __init__(self, px4: Px4State, utc_now: Callable[[], float] = time.time) -> None:
        self.px4 = px4
        self.utc_now = utc_now
        self._logs: list[ServedLog] = []
        self._open: _Recording | None = None
        self._lock = threading.Lock()

    @property
    def logs(self) -> list[ServedLog]:
        """The closed logs, by id (a copy)."""
        with self._lock:
            return list(self._logs)

    def add(self, data: bytes, time_utc_s: int) -> int:
        """Keep ``data`` as a closed log that began at ``time_utc_s``; returns its id."""
        with self._lock:
            self._logs.append(ServedLog(int(time_utc_s), bytes(data)))
            return len(self._logs) - 1

    # --- recording -----------------------------------------------------------------------

    def record(self, t_s: float) -> None:
        """Called every emulator tick: open a log at arming, sample it, close it at disarming."""
        armed = self.px4.autopilot.armed
        if armed and self._open is None:
            self._open = _Recording(t_s, int(self.utc_now()), next_sample_s=t_s)
        rec = self._open
        if rec is None:
            return
        if not armed:
            self._close(rec, t_s)
            return
        if t_s >= rec.next_sample_s - 1e-6:
            rec.next_sample_s = max(rec.next_sample_s + 1.0 / SAMPLE_HZ, t_s)  # on start + k / SAMPLE_HZ
            world, i = self.px4.world, self.px4.index
            pos, vel = world.pos_ned_m[i], world.vel_ned_m_s[i]
            rec.samples.append((t_s * 1e6, *pos, *vel, math.radians(float(world.heading_deg[i]))))

    def _close(self, rec: _Recording, t_s: float) -> None:
        self._open = None
        data = ulog_file(
            start_us=int(rec.start_s * 1e6),
            info={"sys_name": "PX4", "ver_hw": "FLEETCTL_EMULATOR", "sys_os_name": "fleetctl emulate"},
            params={"MAV_SYS_ID": self.px4.sys_id, "SDLOG_MODE": 0},
            samples=rec.samples,
            messages=[(int(rec.start_s * 1e6), "Armed"), (int(t_s * 1e6), "Disarmed")],
        )
        self.add(data, rec.time_utc_s)

    # --- serving -------------------------------------------------------------------------

    def answer(self, msg: mavlink.MAVLink_message) -> list[mavlink.MAVLink_message]:
        """The messages that answer LOG_REQUEST_LIST / LOG_REQUEST_DATA (none for the rest)."""
        kind = msg.get_type()
        if kind == "LOG_REQUEST_LIST":
            return self._entries(msg.start, msg.end)
        if kind == "LOG_REQUEST_DATA":
            return self._data(msg.id, msg.ofs, msg.count)
        return []

    def _entries(self, start: int, end: int) -> list[mavlink.MAVLink_message]:
        logs = self.logs
        if not logs:
            return [mavlink.MAVLink_log_entry_message(0, 0, 0, 0, 0)]
        last = len(logs) - 1
        return [
            mavlink.MAVLink_log_entry_message(i, len(logs), last, logs[i].time_utc_s, len(logs[i].data))
            for i in range(start, min(end, last) + 1)
        ]

    def _data(self, log_id: int, ofs: int, count: int) -> list[mavlink.MAVLink_message]:
        logs = self.logs
        if not 0 <= log_id < len(logs):
            return []
        data = logs[log_id].data
        stop = min(len(data), ofs + count)
        out = []
        for at in range(ofs, stop, DATA_LEN):
            piece = data[at : min(at + DATA_LEN, stop)]
            out.append(mavlink.MAVLink_log_data_message(log_id, at, len(piece), piece.ljust(DATA_LEN, b"\0")))
        return out
