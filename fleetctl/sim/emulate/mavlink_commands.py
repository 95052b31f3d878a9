"""What one emulated PX4 does with the messages a ground station sends it: commands, setpoints, parameters.

Commands go to the vehicle's :class:`~fleetctl.sim.autopilot.SimAutopilot` (the same mode model
as ``--sim``); its refusals come back as COMMAND_ACK ``MAV_RESULT_TEMPORARILY_REJECTED``, their
reason kept by the autopilot model as a CRITICAL status text, which the link sends as STATUSTEXT
before the ACK, as PX4's commander does for a denied arm or mode change (Commander.cpp,
VEHICLE_CMD_DO_SET_MODE: ``cmd_result = VEHICLE_CMD_RESULT_TEMPORARILY_REJECTED``). Stream rates
through MAV_CMD_SET_MESSAGE_INTERVAL; parameters through PARAM_REQUEST_READ / _LIST and PARAM_SET,
answered with PARAM_VALUE.
"""

from __future__ import annotations

import math
from collections.abc import Callable

from pymavlink.dialects.v20 import common as mavlink

from fleetctl.sim.autopilot import AutopilotRejection
from fleetctl.sim.emulate import px4_link
from fleetctl.sim.emulate.mavlink_telemetry import StreamSchedule, TelemetryBuilder
from fleetctl.sim.emulate.px4_state import Px4State
from fleetctl.vehicle import FlightMode

__all__ = ["CommandHandler"]

ACCEPTED = mavlink.MAV_RESULT_ACCEPTED
REJECTED = mavlink.MAV_RESULT_TEMPORARILY_REJECTED
UNSUPPORTED = mavlink.MAV_RESULT_UNSUPPORTED
FORCE_MAGIC = 21196  # MAV_CMD_COMPONENT_ARM_DISARM param2: force (MAVLink common.xml)
IGNORE_VELOCITY = 0b111 << 3  # SET_POSITION_TARGET_LOCAL_NED type_mask bits 3-5
IGNORE_YAW = 1 << 10


def _int(param: float) -> int:
    """A command parameter as an integer; unused parameters may arrive as NaN."""
    return int(param) if math.isfinite(param) else 0


class CommandHandler:
    """Answers one vehicle's incoming messages; replies other than COMMAND_ACK go out through ``send``."""

    def __init__(
        self,
        px4: Px4State,
        telemetry: TelemetryBuilder,
        streams: StreamSchedule,
        send: Callable[[mavlink.MAVLink_message], None],
    ) -> None:
        self.px4 = px4
        self.telemetry = telemetry
        self.streams = streams
        self.send = send

    def command(self, command: int, params: tuple[float, ...], t_s: float) -> int:
        """A COMMAND_LONG / COMMAND_INT (params 1-7); returns its MAV_RESULT."""
        try:
            return self._command(command, params, t_s)
        except AutopilotRejection:  # its reason is the autopilot's status text, sent before the ACK
            return REJECTED

    def setpoint(self, msg: mavlink.MAVLink_message, t_s: float) -> tuple[tuple[float, float, float], float] | None:
        """SET_POSITION_TARGET_LOCAL_NED: the velocity (NED m/s) and yaw (deg, NaN = none) taken, if any."""
        if msg.coordinate_frame != mavlink.MAV_FRAME_LOCAL_NED or msg.type_mask & IGNORE_VELOCITY:
            return None  # only velocity setpoints in the local NED frame are emulated
        yaw = math.nan if msg.type_mask & IGNORE_YAW else math.degrees(msg.yaw) % 360.0
        velocity = (msg.vx, msg.vy, msg.vz)
        self.px4.autopilot.set_setpoint(t_s, velocity, yaw)
        return velocity, yaw

    # --- commands ------------------------------------------------------------------------

    def _command(self, command: int, p: tuple[float, ...], t_s: float) -> int:
        ap = self.px4.autopilot
        if command == mavlink.MAV_CMD_COMPONENT_ARM_DISARM:
            if p[0] >= 0.5:
                self._arm(t_s)
            else:
                ap.disarm(t_s, self.px4.in_air() and _int(p[1]) != FORCE_MAGIC)
            return ACCEPTED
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
            return ACCEPTED if self.streams.set_interval(_int(p[0]), p[1], t_s) else UNSUPPORTED
        if command == mavlink.MAV_CMD_GET_MESSAGE_INTERVAL:
            mid = _int(p[0])
            self.send(mavlink.MAVLink_message_interval_message(mid, self.streams.interval_us(mid)))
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

    def _arm(self, t_s: float) -> None:
        px4 = self.px4
        ap = px4.autopilot
        if not px4.settled(t_s):
            raise ap.refuse(t_s, "Arming denied: estimator not ready")
        if px4.arm_denials_left > 0 and not ap.armed:
            px4.arm_denials_left -= 1
            raise ap.refuse(t_s, "Preflight Fail: horizontal velocity unstable")
        ap.arm(t_s, px4.pos_ned_m)

    def _set_mode(self, mode: FlightMode, t_s: float, takeoff_amsl_m: float = math.nan) -> int:
        ap, pos = self.px4.autopilot, self.px4.pos_ned_m
        if mode is FlightMode.OFFBOARD:
            if self.px4.faults.deny_offboard:
                raise ap.refuse(t_s, "Switching to Offboard is currently not available")
            ap.start_offboard(t_s)
        elif mode is FlightMode.HOLD:
            ap.hold(pos)
        elif mode is FlightMode.LAND:
            ap.land(pos)
        elif mode is FlightMode.RETURN:
            ap.return_to_launch()
        elif mode is FlightMode.TAKEOFF:
            if not ap.armed:
                raise ap.refuse(t_s, "Takeoff denied: disarmed")
            sim = self.px4.world.sim
            alt = px4_link.param_value("MIS_TAKEOFF_ALT", ap.params, self.px4.params_extra)
            if math.isfinite(takeoff_amsl_m) and takeoff_amsl_m > sim.origin_alt_m:
                alt = takeoff_amsl_m - sim.origin_alt_m
            # PX4's Takeoff climbs to MIS_TAKEOFF_ALT above the ground, then holds there: the
            # autopilot model's hold target, placed at that height (see Px4State.apply_time_rules)
            ap.hold(pos)
            ap.hold_pos_ned_m[2] = -alt
            ap.mode = FlightMode.TAKEOFF
        else:
            ap.hold(pos)  # Position / Altitude / Manual: a pilot's mode, modelled as holding still
            ap.mode = FlightMode.MANUAL
        return ACCEPTED

    # --- parameters ----------------------------------------------------------------------

    def param_read(self, name: str, index: int) -> None:
        """PARAM_REQUEST_READ: by index when ``index >= 0``, else by name."""
        names = px4_link.PARAM_NAMES
        if index >= 0:
            if index < len(names):
                self._send_param(index)
        elif name in names:
            self._send_param(names.index(name))

    def param_list(self) -> None:
        """PARAM_REQUEST_LIST: every parameter, in order."""
        for i in range(len(px4_link.PARAM_NAMES)):
            self._send_param(i)

    def param_set(self, name: str, wire_value: float) -> None:
        """PARAM_SET, answered with the PARAM_VALUE now in force; MAV_SYS_ID is read-only here."""
        if name not in px4_link.PARAM_NAMES or name == "MAV_SYS_ID":
            return
        ap = self.px4.autopilot
        value = px4_link.decode_param(wire_value, px4_link.param_type(name))
        ap.params = px4_link.set_param(name, value, ap.params, self.px4.params_extra)
        self._send_param(px4_link.PARAM_NAMES.index(name))

    def _send_param(self, index: int) -> None:
        name = px4_link.PARAM_NAMES[index]
        ptype = px4_link.param_type(name)
        value = px4_link.param_value(name, self.px4.autopilot.params, self.px4.params_extra)
        self.send(mavlink.MAVLink_param_value_message(
            name.encode(), px4_link.encode_param(value, ptype), ptype, len(px4_link.PARAM_NAMES), index
        ))
