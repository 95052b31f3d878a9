"""The stamped telemetry cache of one MAVSDK vehicle: latest value of each stream, with its time.

Subscriptions write into it as messages arrive, on MAVSDK's callback thread (``link.subscribe``:
no event loop is woken per message); the mission loop reads one
:class:`~fleetctl.vehicle.Telemetry` snapshot a tick. A value is replaced whole, so a reader sees
the old value or the new one; the status texts are kept under a lock. A stream never received has infinite
age and its fields are NaN, so the snapshot is not valid (``Telemetry.is_valid``) until position,
velocity and heading have all arrived (SENSORS.md: MAVSDK's getters return NaN before the first
message). MAVSDK itself reports an unknown heading (GLOBAL_POSITION_INT.hdg = UINT16_MAX) as
NaN, which keeps the snapshot invalid as well.
"""

from __future__ import annotations

import math
import threading
from collections import deque
from collections.abc import Callable
from typing import Any

from mavsdk.plugins.telemetry import FlightMode as MavsdkMode

from fleetctl.vehicle import FlightMode, Severity, StatusText, Telemetry

__all__ = ["ESSENTIAL", "TelemetryCache", "fleet_mode", "severity"]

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


def severity(text_type: Any) -> Severity:
    """mavsdk's ``StatusTextType`` as a MAVLink :class:`Severity` (the names are MAV_SEVERITY's)."""
    return Severity.__members__.get(getattr(text_type, "name", ""), Severity.INFO)


class TelemetryCache:
    """Latest value and arrival time of each telemetry stream of one vehicle.

    Status texts are kept, newest last, in :attr:`status_texts` (the last :attr:`MAX_TEXTS`);
    :attr:`texts_received` counts every one ever put, so a reader keeps its own cursor
    (:meth:`texts_after`) and nobody's reading takes a text away from another.
    """

    MAX_TEXTS = 200
    MAX_ARRIVALS = 1500  # position arrivals kept: 60 s at 25 Hz, the link meter's longest window
    MAX_ROUND_TRIPS = 20

    def __init__(self, now: Callable[[], float]) -> None:
        self._now = now
        self.position_arrivals: deque[float] = deque(maxlen=self.MAX_ARRIVALS)  # link_quality.py
        self.round_trips_s: deque[float] = deque(maxlen=self.MAX_ROUND_TRIPS)  # commands' answers
        self._values: dict[str, Any] = {}
        self._stamps: dict[str, float] = {}
        self.status_texts: deque[StatusText] = deque(maxlen=self.MAX_TEXTS)
        self.texts_received = 0
        self._texts_lock = threading.Lock()

    def put(self, stream: str, value: Any) -> None:
        """Any thread."""
        if stream == "status_text":
            text = StatusText(severity(value.type), value.text, self._now())
            with self._texts_lock:
                self.status_texts.append(text)
                self.texts_received += 1
            return
        now = self._now()
        self._values[stream] = value
        self._stamps[stream] = now
        if stream == "position":
            self.position_arrivals.append(now)

    def now(self) -> float:
        """The clock the stamps are on."""
        return self._now()

    def texts_after(self, cursor: int) -> tuple[list[StatusText], int]:
        """The texts put after the first ``cursor`` ever received (those still kept), and the new cursor."""
        with self._texts_lock:
            kept, received = list(self.status_texts), self.texts_received
        new = min(received - cursor, len(kept))
        return (kept[len(kept) - new :] if new > 0 else []), received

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

    def warnings(self, since_s: float) -> list[StatusText]:
        """The texts of warning severity or worse that arrived at or after clock time ``since_s``, oldest first."""
        recent = []
        with self._texts_lock:
            kept = list(self.status_texts)
        for st in reversed(kept):
            if st.stamp_s < since_s:
                break
            if st.severity.is_warning:
                recent.append(st)
        return recent[::-1]

    def last_text(self, within_s: float) -> str:
        """The newest status text of warning severity or worse from the last ``within_s``."""
        recent = self.warnings(self._now() - within_s)
        return recent[-1].text if recent else ""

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
            distance_sensor_stamp_s=self._stamps.get("distance_sensor", -math.inf),
            heartbeat_stamp_s=self._stamps.get("armed", -math.inf),  # ``armed``: one a HEARTBEAT (status.py)
        )
