"""The stamped telemetry cache of one MAVSDK vehicle: latest value of each stream, with its time.

Subscriptions write into it as messages arrive; the mission loop reads one
:class:`~fleetctl.vehicle.Telemetry` snapshot a tick. A stream never received has infinite
age and its fields are NaN, so the snapshot is not valid (``Telemetry.is_valid``) until position,
velocity and heading have all arrived (SENSORS.md: MAVSDK's getters return NaN before the first
message). MAVSDK itself reports an unknown heading (GLOBAL_POSITION_INT.hdg = UINT16_MAX) as
NaN, which keeps the snapshot invalid as well.
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from mavsdk.plugins.telemetry import FlightMode as MavsdkMode

from fleetctl.vehicle import FlightMode, Telemetry

__all__ = ["ESSENTIAL", "StatusText", "TelemetryCache", "fleet_mode"]

# The streams a control law needs before a vehicle counts as ready to fly.
ESSENTIAL = ("position", "velocity_ned", "heading", "armed", "flight_mode", "in_air")

_MODES = {
    MavsdkMode.HOLD: FlightMode.HOLD,
    MavsdkMode.TAKEOFF: FlightMode.TAKEOFF,
    MavsdkMode.OFFBOARD: FlightMode.OFFBOARD,
    MavsdkMode.LAND: FlightMode.LAND,
    MavsdkMode.RETURN_TO_LAUNCH: FlightMode.RETURN,
    MavsdkMode.MANUAL: FlightMode.MANUAL,
    MavsdkMode.ALTCTL: FlightMode.MANUAL,
    MavsdkMode.POSCTL: FlightMode.MANUAL,
    MavsdkMode.STABILIZED: FlightMode.MANUAL,
    MavsdkMode.ACRO: FlightMode.MANUAL,
    MavsdkMode.RATTITUDE: FlightMode.MANUAL,
    MavsdkMode.UNKNOWN: FlightMode.UNKNOWN,
}


def fleet_mode(mode: Any) -> FlightMode:
    """MAVSDK's telemetry flight mode as a fleetctl :class:`FlightMode` (PX4 names)."""
    return _MODES.get(mode, FlightMode.OTHER)


@dataclass(frozen=True, slots=True)
class StatusText:
    """A STATUSTEXT from the autopilot: severity name (``WARNING``, ...), text, arrival time."""

    severity: str
    text: str
    stamp_s: float


class TelemetryCache:
    """Latest value and arrival time of each telemetry stream of one vehicle."""

    MAX_TEXTS = 200  # status texts kept for the log; older ones are dropped

    def __init__(self, now: Callable[[], float]) -> None:
        self._now = now
        self._values: dict[str, Any] = {}
        self._stamps: dict[str, float] = {}
        self.status_texts: deque[StatusText] = deque(maxlen=self.MAX_TEXTS)

    def put(self, stream: str, value: Any) -> None:
        if stream == "status_text":
            self.status_texts.append(StatusText(value.type.name, value.text, self._now()))
            return
        self._values[stream] = value
        self._stamps[stream] = self._now()

    def get(self, stream: str, default: Any = None) -> Any:
        return self._values.get(stream, default)

    def age_s(self, stream: str) -> float:
        """Seconds since the stream's latest message; infinite if none arrived."""
        stamp = self._stamps.get(stream)
        return math.inf if stamp is None else self._now() - stamp

    def missing(self) -> list[str]:
        """The essential streams not received yet, or received without a usable value."""
        missing = [s for s in ESSENTIAL if s not in self._values]
        heading = self._values.get("heading")
        if heading is not None and not math.isfinite(heading.heading_deg):
            missing.append("heading (unknown)")
        return missing

    def last_text(self, within_s: float) -> str:
        """The newest status text of warning severity or worse from the last ``within_s``."""
        now = self._now()
        for st in reversed(self.status_texts):
            if now - st.stamp_s > within_s:
                break
            if st.severity in ("WARNING", "ERROR", "CRITICAL", "ALERT", "EMERGENCY"):
                return st.text
        return ""

    def snapshot(self) -> Telemetry:
        pos = self._values.get("position")
        vel = self._values.get("velocity_ned")
        heading = self._values.get("heading")
        battery = self._values.get("battery")
        distance = self._values.get("distance_sensor")
        nan = math.nan
        pct = nan if battery is None else float(battery.remaining_percent)
        return Telemetry(
            lat_deg=nan if pos is None else float(pos.latitude_deg),
            lon_deg=nan if pos is None else float(pos.longitude_deg),
            alt_rel_m=nan if pos is None else float(pos.relative_altitude_m),
            heading_deg=nan if heading is None else float(heading.heading_deg) % 360.0,
            vel_ned_m_s=(nan, nan, nan) if vel is None else (
                float(vel.north_m_s), float(vel.east_m_s), float(vel.down_m_s)
            ),
            armed=bool(self._values.get("armed", False)),
            in_air=bool(self._values.get("in_air", False)),
            mode=fleet_mode(self._values.get("flight_mode", MavsdkMode.UNKNOWN)),
            battery_pct=pct if pct >= 0 else nan,  # MAVLink: -1 = unknown
            stamp_s=self._stamps.get("position", -math.inf),
            distance_sensor_m=nan if distance is None else float(distance.current_distance_m),
        )
