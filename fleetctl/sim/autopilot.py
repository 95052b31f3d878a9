"""A PX4-like flight-mode model of one simulated vehicle.

It decides, from the mode and the latest offboard setpoint, what velocity and yaw the vehicle's
low-level controller is asked to follow. The World owns the physics; this owns the rules PX4
applies that fleetctl must live with:

- offboard is accepted only while setpoints arrived within ``offboard_accept_window_s`` (PX4 needs
  a running stream of at least 2 Hz before it switches; docs flight_modes/offboard.md);
- in offboard, no setpoint for ``COM_OF_LOSS_T`` seconds (default 1.0) triggers ``COM_OBL_RC_ACT``
  (commander_params.yaml: 0 Position, 1 Altitude, 2 Stabilized, 3 Return, 4 Land, 5 Hold,
  6 Terminate, 7 Disarm; 0-2 are modelled as Hold, 3 as Return, 6-7 as disarm);
- a vehicle armed but not taken off is disarmed after ``COM_DISARM_PRFLT`` seconds (default 10);
- Land descends at ``MPC_LAND_SPEED`` (default 0.7 m/s) and disarms on touchdown;
- on disarm the mode goes back to the last one commanded that allows arming (Offboard or Hold; Land
  and Return prevent arming: PX4 ``UserModeIntention::onDisarm``), and a disarmed Offboard becomes
  Hold ``COM_OF_LOSS_T`` after the disarm once no setpoint came for as long (docs/sitl.md, "The
  mode after Land": measured in PX4 SITL's ULog).

It also keeps the status texts PX4's commander would send (STATUSTEXT, MAVLink ``MAV_SEVERITY``):
the reason of every refusal at CRITICAL (as ``mavlink_log_critical`` does for a denied arm or mode
switch), a mode or arming change it makes on its own (a failsafe) at WARNING, and landing at INFO,
each stamped with the World's time; the backend that owns the vehicle drains them.

The same model serves the in-process sim backend and the MAVLink emulator, so the two cannot
behave differently.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from fleetctl.vehicle import FlightMode, Severity, StatusText

__all__ = ["AutopilotParams", "AutopilotRejection", "SimAutopilot"]

MAX_STATUS_TEXTS = 100  # kept until drained; older ones are dropped, as a full link would


class AutopilotRejection(Exception):
    """The simulated autopilot refused a command; the text says why, as PX4 would."""


@dataclass(frozen=True, slots=True)
class AutopilotParams:
    com_of_loss_t_s: float = 1.0
    com_obl_rc_act: int = 0
    com_disarm_prflt_s: float = 10.0
    land_speed_m_s: float = 0.7
    hold_gain_1_s: float = 1.0  # position-hold P gain of Hold mode
    hold_max_speed_m_s: float = 2.0
    return_speed_m_s: float = 5.0
    offboard_accept_window_s: float = 0.5


@dataclass(slots=True)
class SimAutopilot:
    """Mode logic of one vehicle. Times are the World's clock in seconds."""

    params: AutopilotParams = field(default_factory=AutopilotParams)
    armed: bool = False
    mode: FlightMode = FlightMode.HOLD
    mode_after_disarm: FlightMode = FlightMode.HOLD  # PX4's _nav_state_after_disarming
    setpoint_ned_m_s: tuple[float, float, float] = (0.0, 0.0, 0.0)
    setpoint_yaw_deg: float = math.nan
    setpoint_stamp_s: float = -math.inf
    hold_pos_ned_m: NDArray[np.float64] = field(default_factory=lambda: np.zeros(3))
    home_ned_m: NDArray[np.float64] = field(default_factory=lambda: np.zeros(3))
    armed_at_s: float = -math.inf
    disarmed_at_s: float = -math.inf
    has_taken_off: bool = False
    status_texts: list[StatusText] = field(default_factory=list)  # not yet drained, oldest first
    # injected faults (sim/faults.py): PX4 refuses arming / offboard; no position estimate (GNSS
    # lost), in which PX4 refuses the modes that need one and lands by Descend, without holding
    # its horizontal place (``descending``)
    deny_arm: bool = False
    deny_offboard: bool = False
    position_valid: bool = True
    descending: bool = False
    now_s: float = 0.0  # the time of the last update(), for the texts of refusals that carry none

    # --- status texts ---------------------------------------------------------------------

    def say(self, t_s: float, severity: Severity, text: str) -> None:
        """Keep a status text, as PX4 sends one, stamped with the World's time ``t_s``."""
        self.status_texts.append(StatusText(severity, text, t_s))
        del self.status_texts[:-MAX_STATUS_TEXTS]

    def refuse(self, t_s: float, text: str) -> AutopilotRejection:
        """Keep ``text`` as a CRITICAL status text and return the rejection to raise."""
        self.say(t_s, Severity.CRITICAL, text)
        return AutopilotRejection(text)

    def drain_status_texts(self) -> list[StatusText]:
        """The status texts kept since the last call, oldest first."""
        texts, self.status_texts = self.status_texts, []
        return texts

    # --- commands -------------------------------------------------------------------------

    def arm(self, t_s: float, pos_ned_m: NDArray[np.float64]) -> None:
        if self.mode is FlightMode.LAND:
            raise self.refuse(t_s, "arming denied: landing")
        if self.deny_arm:
            raise self.refuse(t_s, "Arming denied: Resolve system health failures first")
        if not self.armed:
            self.armed = True
            self.armed_at_s = t_s
            self.has_taken_off = False
            self.home_ned_m = pos_ned_m.copy()
            self.hold_pos_ned_m = pos_ned_m.copy()
            self.mode = FlightMode.HOLD

    def disarm(self, t_s: float, in_air: bool) -> None:
        if in_air:
            raise self.refuse(t_s, "disarming denied: vehicle in air")
        self._disarm(t_s)

    def set_setpoint(self, t_s: float, vel_ned_m_s: tuple[float, float, float], yaw_deg: float) -> None:
        self.setpoint_ned_m_s = vel_ned_m_s
        self.setpoint_yaw_deg = yaw_deg
        self.setpoint_stamp_s = t_s

    def start_offboard(self, t_s: float) -> None:
        if t_s - self.setpoint_stamp_s > self.params.offboard_accept_window_s:
            raise self.refuse(t_s, "offboard rejected: no setpoint stream")
        if self.deny_offboard or not self.position_valid:
            raise self.refuse(t_s, "Switching to Offboard is currently not available")
        self.mode = self.mode_after_disarm = FlightMode.OFFBOARD
        self.descending = False

    def hold(self, pos_ned_m: NDArray[np.float64]) -> None:
        if not self.position_valid and self.armed:
            raise self.refuse(self.now_s, "Switching to Hold is currently not available")
        self.mode = self.mode_after_disarm = FlightMode.HOLD
        self.hold_pos_ned_m = pos_ned_m.copy()
        self.descending = False

    def land(self, pos_ned_m: NDArray[np.float64]) -> None:
        self.mode = FlightMode.LAND
        self.hold_pos_ned_m = pos_ned_m.copy()
        self.descending = not self.position_valid  # Land without a position is Descend

    def descend(self, t_s: float) -> None:
        """PX4's failsafe without a position: down at the land speed, drifting (reported as Land)."""
        self.say(t_s, Severity.WARNING, "Failsafe: no local position, descending")
        self.mode = FlightMode.LAND
        self.descending = True

    def reset(self, t_s: float, pos_ned_m: NDArray[np.float64]) -> None:
        """A reboot: disarmed in Hold, home where it stands, every setpoint and text forgotten."""
        self.armed, self.has_taken_off, self.descending = False, False, False
        self.mode = self.mode_after_disarm = FlightMode.HOLD
        self.setpoint_stamp_s, self.armed_at_s, self.disarmed_at_s = -math.inf, -math.inf, t_s
        self.home_ned_m, self.hold_pos_ned_m = pos_ned_m.copy(), pos_ned_m.copy()
        self.status_texts = []

    def return_to_launch(self) -> None:
        if not self.position_valid:
            raise self.refuse(self.now_s, "Switching to Return is currently not available")
        self.mode = FlightMode.RETURN

    # --- what the low-level controller follows --------------------------------------------

    def update(self, t_s: float, pos_ned_m: NDArray[np.float64], on_ground: bool) -> None:
        """Apply the time-driven rules (offboard loss, preflight disarm, touchdown)."""
        self.now_s = t_s
        if not self.armed:
            quiet_s = t_s - max(self.setpoint_stamp_s, self.disarmed_at_s)
            if self.mode is FlightMode.OFFBOARD and quiet_s > self.params.com_of_loss_t_s:
                self.mode = FlightMode.HOLD  # disarmed, so no failsafe text
            return
        if not on_ground:
            self.has_taken_off = True
        if (
            on_ground
            and not self.has_taken_off
            and self.mode is not FlightMode.OFFBOARD
            and t_s - self.armed_at_s > self.params.com_disarm_prflt_s
        ):
            self.say(t_s, Severity.WARNING, "Disarmed: no takeoff (COM_DISARM_PRFLT)")
            self._disarm(t_s)
            return
        if self.mode is FlightMode.OFFBOARD and t_s - self.setpoint_stamp_s > self.params.com_of_loss_t_s:
            self.say(t_s, Severity.WARNING, "Offboard lost: failsafe (COM_OBL_RC_ACT)")
            self._offboard_loss_action(t_s, pos_ned_m)
        if self.mode in (FlightMode.LAND, FlightMode.RETURN) and on_ground and self.has_taken_off:
            self.say(t_s, Severity.INFO, "Landing detected")
            self._disarm(t_s)

    def velocity_target(self, pos_ned_m: NDArray[np.float64]) -> tuple[NDArray[np.float64], float]:
        """The velocity (NED, m/s) and yaw (deg, NaN = keep heading) the vehicle should follow."""
        if not self.armed:
            return np.zeros(3), math.nan
        if self.mode is FlightMode.OFFBOARD:
            return np.array(self.setpoint_ned_m_s, dtype=float), self.setpoint_yaw_deg
        if self.mode is FlightMode.LAND:
            v = np.zeros(3) if self.descending else self._toward(self.hold_pos_ned_m, pos_ned_m, horizontal_only=True)
            v[2] = self.params.land_speed_m_s
            return v, math.nan
        if self.mode is FlightMode.RETURN:
            v = self._toward(self.home_ned_m, pos_ned_m, horizontal_only=True)
            horizontal_left = float(np.hypot(*(self.home_ned_m[:2] - pos_ned_m[:2])))
            v[2] = self.params.land_speed_m_s if horizontal_left < 0.5 else 0.0
            return v, math.nan
        return self._toward(self.hold_pos_ned_m, pos_ned_m, horizontal_only=False), math.nan

    # --- internals ------------------------------------------------------------------------

    def _toward(
        self, goal: NDArray[np.float64], pos: NDArray[np.float64], horizontal_only: bool
    ) -> NDArray[np.float64]:
        v = self.params.hold_gain_1_s * (goal - pos)
        if horizontal_only:
            v[2] = 0.0
        speed = math.sqrt(v.dot(v))  # np.linalg.norm's own sum and root, without its checks
        if speed > self.params.hold_max_speed_m_s:
            v *= self.params.hold_max_speed_m_s / speed
        return v

    def _offboard_loss_action(self, t_s: float, pos_ned_m: NDArray[np.float64]) -> None:
        action = self.params.com_obl_rc_act
        if not self.position_valid and action not in (6, 7):
            self.descend(t_s)
        elif action == 3:
            self.return_to_launch()
        elif action == 4:
            self.land(pos_ned_m)
        elif action in (6, 7):
            self._disarm(t_s)
        else:
            self.hold(pos_ned_m)

    def _disarm(self, t_s: float) -> None:
        self.armed = False
        self.disarmed_at_s = t_s
        self.mode = self.mode_after_disarm
