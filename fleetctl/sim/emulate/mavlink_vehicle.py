"""One PX4-like vehicle on a MAVLink 2 UDP link, driving one vehicle of the shared World.

The link: a loopback UDP socket, MAVLink 2 framing, the telemetry streams when they are due
(``mavlink_telemetry.py``), incoming messages handed to ``mavlink_commands.py`` and answered, and
the autopilot model's status texts sent as STATUSTEXT. The vehicle's state, boot and faults are
``px4_state.py``.

What MAVSDK reads, and from which message (MAVSDK src/mavsdk/plugins/telemetry/telemetry_impl.cpp):
position, velocity NED and heading from GLOBAL_POSITION_INT; armed and flight mode from
HEARTBEAT; in-air and landed state from EXTENDED_SYS_STATE; battery from BATTERY_STATUS;
GPS info from GPS_RAW_INT; health from SYS_STATUS (global position = GPS bit present and
healthy, armable = MAV_SYS_STATUS_PREARM_CHECK healthy) and from HOME_POSITION (home ok once
received; MAVSDK asks for it with MAV_CMD_REQUEST_MESSAGE every 2 s until then); stream rates
through MAV_CMD_SET_MESSAGE_INTERVAL. PX4's flight logs (ULog) through LOG_REQUEST_LIST and
LOG_REQUEST_DATA: ``px4_logs.py``.
"""

from __future__ import annotations

import contextlib
import socket
from collections import Counter
from collections.abc import Callable

from pymavlink.dialects.v20 import common as mavlink

from fleetctl.sim.emulate.mavlink_commands import CommandHandler
from fleetctl.sim.emulate.mavlink_telemetry import StreamSchedule, TelemetryBuilder
from fleetctl.sim.emulate.px4_logs import Px4Logs
from fleetctl.sim.emulate.px4_state import Px4State, StartupModel, VehicleFaults
from fleetctl.sim.sensors import SimGnss
from fleetctl.sim.world import World

__all__ = ["MavlinkVehicle", "StartupModel", "VehicleFaults"]

STATUSTEXT_MAX_CHARS = 50  # STATUSTEXT.text is char[50] (common.xml)


class MavlinkVehicle:
    """Vehicle ``index`` of the World, sending to ``remote`` from a loopback UDP socket."""

    def __init__(
        self,
        index: int,
        world: World,
        gnss: SimGnss,
        remote: tuple[str, int],
        startup: StartupModel,
        faults: VehicleFaults,
    ) -> None:
        self.px4 = Px4State(index, world, gnss, startup, faults)
        self.index = index
        self.remote = remote
        self.sys_id = self.px4.sys_id
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", 0))  # loopback only, never other addresses
        self.sock.setblocking(False)
        self.mav = mavlink.MAVLink(None, srcSystem=self.sys_id, srcComponent=1)
        self.mav.robust_parsing = True
        self.telemetry = TelemetryBuilder(self.px4)
        self.streams = StreamSchedule()
        self.commands = CommandHandler(self.px4, self.telemetry, self.streams, self.send)
        self.logs = Px4Logs(self.px4)  # its ULogs, one per armed period, served over LOG_* messages
        self.received: Counter[str] = Counter()  # message types seen, for tests and debugging
        # called with (emulator time s, (vn, ve, vd) m/s, yaw deg or NaN) for every velocity
        # setpoint taken, on the emulator's thread with its lock held (benchmarks record arrivals)
        self.on_setpoint: Callable[[float, tuple[float, float, float], float], None] | None = None

    @property
    def params_extra(self) -> dict[str, float]:
        """The parameters the autopilot model does not hold (NAV_DLL_ACT, ...), by name; mutable."""
        return self.px4.params_extra

    @property
    def interval_s(self) -> dict[int, float]:
        """Each stream's interval in seconds by message id (``inf`` = stopped)."""
        return self.streams.interval_s

    # --- I/O -----------------------------------------------------------------------------

    def send(self, msg: mavlink.MAVLink_message) -> None:
        buf = msg.pack(self.mav)
        self.mav.seq = (self.mav.seq + 1) % 256
        with contextlib.suppress(OSError):  # nobody listening (ICMP unreachable): dropped, as by radio
            self.sock.sendto(buf, self.remote)

    def send_status_texts(self) -> None:
        """Send what the autopilot model said since the last call, as STATUSTEXT with its severity."""
        for status in self.px4.autopilot.drain_status_texts():
            text = status.text[:STATUSTEXT_MAX_CHARS].encode()
            self.send(mavlink.MAVLink_statustext_message(int(status.severity), text))

    def receive(self, t_s: float) -> None:
        """Handle every datagram waiting on the socket."""
        while True:
            try:
                data = self.sock.recv(65535)
            except BlockingIOError:
                return
            except OSError:  # ICMP errors of earlier sends surface here on Linux
                continue
            if self.px4.silent(t_s):
                continue
            for msg in self.mav.parse_buffer(data) or []:
                self.received[msg.get_type()] += 1
                self._handle(msg, t_s)

    def tick(self, t_s: float) -> None:
        """Time-driven behaviour and the telemetry streams that are due at ``t_s``."""
        if self.px4.silent(t_s):
            return
        self.px4.apply_time_rules(t_s)
        self.logs.record(t_s)
        self.send_status_texts()
        for mid in self.streams.due(t_s):
            msg = self.telemetry.build(mid, t_s)
            if msg is not None:
                self.send(msg)

    def next_due_s(self) -> float:
        return self.streams.next_due_s()

    def close(self) -> None:
        self.sock.close()

    # --- incoming messages ---------------------------------------------------------------

    def _handle(self, msg: mavlink.MAVLink_message, t_s: float) -> None:
        kind = msg.get_type()
        if getattr(msg, "target_system", 0) not in (0, self.sys_id):
            return  # addressed to another vehicle
        if kind in ("COMMAND_LONG", "COMMAND_INT"):
            last = (msg.param5, msg.param6, msg.param7) if kind == "COMMAND_LONG" else (msg.x, msg.y, msg.z)
            params = (msg.param1, msg.param2, msg.param3, msg.param4, *last)
            result = self.commands.command(msg.command, params, t_s)
            self.send_status_texts()  # before the COMMAND_ACK they explain, as PX4's log comes first
            self.send(mavlink.MAVLink_command_ack_message(
                msg.command, result, 0, 0, msg.get_srcSystem(), msg.get_srcComponent()
            ))
        elif kind == "SET_POSITION_TARGET_LOCAL_NED":
            taken = self.commands.setpoint(msg, t_s)
            if taken is not None and self.on_setpoint is not None:
                self.on_setpoint(t_s, *taken)
        elif kind == "PARAM_REQUEST_READ":
            self.commands.param_read(msg.param_id, msg.param_index)
        elif kind == "PARAM_REQUEST_LIST":
            self.commands.param_list()
        elif kind == "PARAM_SET":
            self.commands.param_set(msg.param_id, msg.param_value)
        elif kind in ("LOG_REQUEST_LIST", "LOG_REQUEST_DATA"):
            for answer in self.logs.answer(msg):
                self.send(answer)
        elif kind == "PING" and msg.target_system == 0:  # a request: answer it (common.xml PING)
            self.send(mavlink.MAVLink_ping_message(
                msg.time_usec, msg.seq, msg.get_srcSystem(), msg.get_srcComponent()
            ))
