"""One PX4-like vehicle on a MAVLink 2 UDP link, driving one vehicle of the shared World.

Commands go to the vehicle's :class:`~fleetctl.sim.autopilot.SimAutopilot` (the same mode model
as ``--sim``); its refusals come back as COMMAND_ACK ``MAV_RESULT_TEMPORARILY_REJECTED`` with a
STATUSTEXT saying why, as PX4's commander does for a denied arm or mode change (Commander.cpp,
VEHICLE_CMD_DO_SET_MODE: ``cmd_result = VEHICLE_CMD_RESULT_TEMPORARILY_REJECTED``).

What MAVSDK reads, and from which message (MAVSDK src/mavsdk/plugins/telemetry/telemetry_impl.cpp):
position, velocity NED and heading from GLOBAL_POSITION_INT; armed and flight mode from
HEARTBEAT; in-air and landed state from EXTENDED_SYS_STATE; battery from BATTERY_STATUS;
GPS info from GPS_RAW_INT; health from SYS_STATUS (global position = GPS bit present and
healthy, armable = MAV_SYS_STATUS_PREARM_CHECK healthy) and from HOME_POSITION (home ok once
received; MAVSDK asks for it with MAV_CMD_REQUEST_MESSAGE every 2 s until then); stream rates
through MAV_CMD_SET_MESSAGE_INTERVAL.

Start-up as real PX4 shows it (SENSORS.md): until ``settle_s`` has passed the estimator has no
global position (no GLOBAL_POSITION_INT, no home, GPS and pre-arm bits unhealthy) and arming is
denied; the first arm request after that is denied once more ("horizontal velocity unstable").
"""

from __future__ import annotations

import contextlib
import math
import socket
from collections import Counter
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from pymavlink.dialects.v20 import common as mavlink

from fleetctl.sim.autopilot import AutopilotRejection, SimAutopilot
from fleetctl.sim.emulate import px4_link
from fleetctl.sim.emulate.mavlink_telemetry import TelemetryBuilder
from fleetctl.sim.sensors import SimGnss
from fleetctl.sim.world import World
from fleetctl.vehicle import FlightMode

__all__ = ["MavlinkVehicle", "StartupModel", "VehicleFaults"]

ACCEPTED = mavlink.MAV_RESULT_ACCEPTED
REJECTED = mavlink.MAV_RESULT_TEMPORARILY_REJECTED
UNSUPPORTED = mavlink.MAV_RESULT_UNSUPPORTED
FORCE_MAGIC = 21196  # MAV_CMD_COMPONENT_ARM_DISARM param2: force (MAVLink common.xml)
IGNORE_VELOCITY = 0b111 << 3  # SET_POSITION_TARGET_LOCAL_NED type_mask bits 3-5
IGNORE_YAW = 1 << 10
TAKEOFF_REACHED_M = 0.2


@dataclass(frozen=True, slots=True)
class StartupModel:
    """How the emulated PX4 boots: estimator settling time and the first-arm denial."""

    settle_s: float = 3.0
    first_arm_denied: bool = True


@dataclass(frozen=True, slots=True)
class VehicleFaults:
    """Fault injection for one vehicle; times are emulator seconds since start."""

    silent_at_s: float = math.inf  # from then on the vehicle neither sends nor listens
    deny_offboard: bool = False  # every switch to offboard is rejected
    battery_pct: float | None = None  # a fixed battery level (low-battery tests)
    rc_takeover_at_s: float = math.inf  # a pilot switches to Position mode with the sticks
    sys_id: int | None = None  # MAV_SYS_ID other than index + 1 (duplicate-id tests)


def _int(param: float) -> int:
    """A command parameter as an integer; unused parameters may arrive as NaN."""
    return int(param) if math.isfinite(param) else 0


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
        self.index = index
        self.world = world
        self.remote = remote
        self.startup = startup
        self.faults = faults
        self.sys_id = faults.sys_id if faults.sys_id is not None else index + 1
        self.origin_ned_m = world.pos_ned_m[index].copy()  # where it booted: local frame, home
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", 0))  # loopback only, never other addresses
        self.sock.setblocking(False)
        self.mav = mavlink.MAVLink(None, srcSystem=self.sys_id, srcComponent=1)
        self.mav.robust_parsing = True
        self.params_extra: dict[str, float] = {"MAV_SYS_ID": float(self.sys_id)}
        self.telemetry = TelemetryBuilder(self, gnss)
        self.interval_s = {mid: 1.0 / hz for mid, hz in px4_link.DEFAULT_RATES_HZ.items()}
        self.next_s = dict.fromkeys(self.interval_s, 0.0)
        self.received: Counter[str] = Counter()  # message types seen, for tests and debugging
        # called with (emulator time s, (vn, ve, vd) m/s, yaw deg or NaN) for every velocity
        # setpoint taken, on the emulator's thread with its lock held (benchmarks record arrivals)
        self.on_setpoint: Callable[[float, tuple[float, float, float], float], None] | None = None
        self._arm_denials_left = 1 if startup.first_arm_denied else 0
        self._events_sent = 0
        self._rc_taken = False

    # --- state ---------------------------------------------------------------------------

    @property
    def autopilot(self) -> SimAutopilot:
        return self.world.autopilots[self.index]

    @property
    def pos_ned_m(self) -> np.ndarray:
        return self.world.pos_ned_m[self.index]

    def home_ned_m(self) -> np.ndarray:
        """PX4 sets home at boot and again at each arming."""
        ap = self.autopilot
        return ap.home_ned_m if math.isfinite(ap.armed_at_s) else self.origin_ned_m

    def settled(self, t_s: float) -> bool:
        return t_s >= self.startup.settle_s

    def silent(self, t_s: float) -> bool:
        return t_s >= self.faults.silent_at_s

    def statustext(self, severity: int, text: str) -> None:
        """Send a STATUSTEXT now (before the COMMAND_ACK it explains, as PX4's log comes first)."""
        self.send(mavlink.MAVLink_statustext_message(severity, text[:50].encode()))

    # --- I/O -----------------------------------------------------------------------------

    def send(self, msg: mavlink.MAVLink_message) -> None:
        buf = msg.pack(self.mav)
        self.mav.seq = (self.mav.seq + 1) % 256
        with contextlib.suppress(OSError):  # nobody listening (ICMP unreachable): dropped, as by radio
            self.sock.sendto(buf, self.remote)

    def receive(self, t_s: float) -> None:
        """Handle every datagram waiting on the socket."""
        while True:
            try:
                data = self.sock.recv(65535)
            except BlockingIOError:
                return
            except OSError:  # ICMP errors of earlier sends surface here on Linux
                continue
            if self.silent(t_s):
                continue
            for msg in self.mav.parse_buffer(data) or []:
                self.received[msg.get_type()] += 1
                self._handle(msg, t_s)

    def tick(self, t_s: float) -> None:
        """Time-driven behaviour and the telemetry streams that are due at ``t_s``."""
        if self.silent(t_s):
            return
        self._time_rules(t_s)
        events = self.autopilot.events
        for text in events[self._events_sent :]:
            self.statustext(mavlink.MAV_SEVERITY_WARNING, text)
        self._events_sent = len(events)
        for mid, interval in self.interval_s.items():
            if t_s >= self.next_s[mid]:
                msg = self.telemetry.build(mid, t_s)
                if msg is not None:
                    self.send(msg)
                self.next_s[mid] = max(self.next_s[mid] + interval, t_s)

    def next_due_s(self) -> float:
        return min(self.next_s.values(), default=math.inf)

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
            result = self._command(msg.command, params, t_s)
            self.send(mavlink.MAVLink_command_ack_message(
                msg.command, result, 0, 0, msg.get_srcSystem(), msg.get_srcComponent()
            ))
        elif kind == "SET_POSITION_TARGET_LOCAL_NED":
            self._setpoint(msg, t_s)
        elif kind == "PARAM_REQUEST_READ":
            self._param_read(msg.param_id, msg.param_index)
        elif kind == "PARAM_REQUEST_LIST":
            for i in range(len(px4_link.PARAM_NAMES)):
                self._send_param(i)
        elif kind == "PARAM_SET":
            self._param_set(msg.param_id, msg.param_value)
        elif kind == "PING" and msg.target_system == 0:  # a request: answer it (common.xml PING)
            self.send(mavlink.MAVLink_ping_message(
                msg.time_usec, msg.seq, msg.get_srcSystem(), msg.get_srcComponent()
            ))

    def _setpoint(self, msg: mavlink.MAVLink_message, t_s: float) -> None:
        if msg.coordinate_frame != mavlink.MAV_FRAME_LOCAL_NED or msg.type_mask & IGNORE_VELOCITY:
            return  # only velocity setpoints in the local NED frame are emulated
        yaw = math.nan if msg.type_mask & IGNORE_YAW else math.degrees(msg.yaw) % 360.0
        self.autopilot.set_setpoint(t_s, (msg.vx, msg.vy, msg.vz), yaw)
        if self.on_setpoint is not None:
            self.on_setpoint(t_s, (msg.vx, msg.vy, msg.vz), yaw)

    # --- commands ------------------------------------------------------------------------

    def _command(self, command: int, p: tuple[float, ...], t_s: float) -> int:
        if command == mavlink.MAV_CMD_COMPONENT_ARM_DISARM:
            if p[0] >= 0.5:
                return self._arm(t_s)
            return self._run(lambda ap: ap.disarm(self._in_air() and _int(p[1]) != FORCE_MAGIC))
        if command == mavlink.MAV_CMD_DO_SET_MODE:
            mode = px4_link.flight_mode_of(_int(p[1]), _int(p[2]))
            return REJECTED if mode is None else self._set_mode(mode, t_s)
        if command == mavlink.MAV_CMD_NAV_TAKEOFF:  # param7: altitude AMSL, NaN = default
            return self._set_mode(FlightMode.TAKEOFF, t_s, takeoff_amsl_m=p[6])
        if command == mavlink.MAV_CMD_NAV_LAND:
            return self._set_mode(FlightMode.LAND, t_s)
        if command == mavlink.MAV_CMD_NAV_RETURN_TO_LAUNCH:
            return self._set_mode(FlightMode.RETURN, t_s)
        if command == mavlink.MAV_CMD_SET_MESSAGE_INTERVAL:
            return self._set_interval(_int(p[0]), p[1], t_s)
        if command == mavlink.MAV_CMD_GET_MESSAGE_INTERVAL:
            mid = _int(p[0])
            interval = self.interval_s.get(mid, math.inf)
            us = -1 if not math.isfinite(interval) else round(interval * 1e6)
            self.send(mavlink.MAVLink_message_interval_message(mid, us if mid in self.interval_s else 0))
            return ACCEPTED
        if command == mavlink.MAV_CMD_REQUEST_MESSAGE:
            msg = self.telemetry.build(_int(p[0]), t_s)
            if msg is None:
                return UNSUPPORTED if _int(p[0]) not in self.telemetry.known else REJECTED
            self.send(msg)
            return ACCEPTED
        if command == mavlink.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES:
            self.send(self.telemetry.build(mavlink.MAVLINK_MSG_ID_AUTOPILOT_VERSION, t_s))
            return ACCEPTED
        return UNSUPPORTED

    def _arm(self, t_s: float) -> int:
        if not self.settled(t_s):
            self.statustext(mavlink.MAV_SEVERITY_CRITICAL, "Arming denied: estimator not ready")
            return REJECTED
        if self._arm_denials_left > 0 and not self.autopilot.armed:
            self._arm_denials_left -= 1
            self.statustext(mavlink.MAV_SEVERITY_CRITICAL, "Preflight Fail: horizontal velocity unstable")
            return REJECTED
        return self._run(lambda ap: ap.arm(t_s, self.pos_ned_m))

    def _set_mode(self, mode: FlightMode, t_s: float, takeoff_amsl_m: float = math.nan) -> int:
        ap, pos = self.autopilot, self.pos_ned_m
        if mode is FlightMode.OFFBOARD:
            if self.faults.deny_offboard:
                self.statustext(mavlink.MAV_SEVERITY_CRITICAL, "Switching to Offboard is currently not available")
                return REJECTED
            return self._run(lambda ap: ap.start_offboard(t_s))
        if mode is FlightMode.HOLD:
            return self._run(lambda ap: ap.hold(pos))
        if mode is FlightMode.LAND:
            return self._run(lambda ap: ap.land(pos))
        if mode is FlightMode.RETURN:
            return self._run(lambda ap: ap.return_to_launch())
        if mode is FlightMode.TAKEOFF:
            if not ap.armed:
                self.statustext(mavlink.MAV_SEVERITY_CRITICAL, "Takeoff denied: disarmed")
                return REJECTED
            alt = px4_link.param_value("MIS_TAKEOFF_ALT", ap.params, self.params_extra)
            if math.isfinite(takeoff_amsl_m) and takeoff_amsl_m > self.world.sim.origin_alt_m:
                alt = takeoff_amsl_m - self.world.sim.origin_alt_m
            # PX4's Takeoff climbs to MIS_TAKEOFF_ALT above the ground, then holds there: the
            # autopilot model's hold target, placed at that height (see _time_rules)
            ap.hold(pos)
            ap.hold_pos_ned_m[2] = -alt
            ap.mode = FlightMode.TAKEOFF
            return ACCEPTED
        ap.hold(pos)  # Position / Altitude / Manual: a pilot's mode, modelled as holding still
        ap.mode = FlightMode.MANUAL
        return ACCEPTED

    def _run(self, command) -> int:  # noqa: ANN001
        try:
            command(self.autopilot)
        except AutopilotRejection as exc:
            self.statustext(mavlink.MAV_SEVERITY_CRITICAL, str(exc))
            return REJECTED
        return ACCEPTED

    def _set_interval(self, mid: int, interval_us: float, t_s: float) -> int:
        if mid not in self.interval_s:
            return UNSUPPORTED
        if interval_us < 0:  # -1: stop the stream (common.xml MAV_CMD_SET_MESSAGE_INTERVAL)
            self.interval_s[mid] = math.inf
        elif interval_us == 0:  # 0: back to the default rate
            self.interval_s[mid] = 1.0 / px4_link.DEFAULT_RATES_HZ[mid]
        else:
            self.interval_s[mid] = interval_us * 1e-6
        self.next_s[mid] = t_s if math.isfinite(self.interval_s[mid]) else math.inf
        return ACCEPTED

    def _in_air(self) -> bool:
        return not self.world.on_ground(self.index)

    def _time_rules(self, t_s: float) -> None:
        ap = self.autopilot
        if ap.mode is FlightMode.TAKEOFF and abs(self.pos_ned_m[2] - ap.hold_pos_ned_m[2]) < TAKEOFF_REACHED_M:
            ap.hold(self.pos_ned_m)  # PX4 switches to Hold when the takeoff altitude is reached
        if t_s >= self.faults.rc_takeover_at_s and not self._rc_taken:
            self._rc_taken = True
            ap.hold(self.pos_ned_m)
            ap.mode = FlightMode.MANUAL
            self.statustext(mavlink.MAV_SEVERITY_WARNING, "Pilot took over: Position mode")

    # --- parameters ----------------------------------------------------------------------

    def _param_read(self, name: str, index: int) -> None:
        names = px4_link.PARAM_NAMES
        if index >= 0:
            if index < len(names):
                self._send_param(index)
        elif name in names:
            self._send_param(names.index(name))

    def _param_set(self, name: str, wire_value: float) -> None:
        if name not in px4_link.PARAM_NAMES or name == "MAV_SYS_ID":
            return
        ptype = px4_link.param_type(name)
        value = px4_link.decode_param(wire_value, ptype)
        self.autopilot.params = px4_link.set_param(name, value, self.autopilot.params, self.params_extra)
        self._send_param(px4_link.PARAM_NAMES.index(name))

    def _send_param(self, index: int) -> None:
        name = px4_link.PARAM_NAMES[index]
        ptype = px4_link.param_type(name)
        value = px4_link.param_value(name, self.autopilot.params, self.params_extra)
        self.send(mavlink.MAVLink_param_value_message(
            name.encode(), px4_link.encode_param(value, ptype), ptype, len(px4_link.PARAM_NAMES), index
        ))
