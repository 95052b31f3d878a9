"""The one interface between the mission loop and a vehicle backend.

Backends (``drivers.sim`` onto the simulated World, ``drivers.mavsdk`` onto real PX4) are peers that
implement :class:`Vehicle`; ``mission.py`` receives objects of this shape and never imports a backend.
Library errors stop at the backend edge and become the hierarchy below, raised ``from`` the original:

    VehicleError                 anything a vehicle backend reports
    ├── ConnectError             the vehicle did not appear, or appeared twice
    ├── CommandRejected          the autopilot answered "no" (arm denied, offboard refused, ...)
    ├── CommandTimeout           no answer in time
    └── LinkLost                 the link went away while a command was under way

Frames and units: positions are WGS84 latitude / longitude in degrees and altitude above the
takeoff point in metres; velocities are NED (north, east, down) in m/s; headings are compass
degrees, clockwise from north, in [0, 360).
"""

from __future__ import annotations

import math
from concurrent.futures import Future
from dataclasses import dataclass
from enum import IntEnum, StrEnum
from typing import Protocol, runtime_checkable

from fleetctl.link_quality import LinkQuality

__all__ = [
    "RECENT_TEXTS_S", "CommandRejected", "CommandTimeout", "ConnectError", "FixType", "FlightMode", "GnssStatus",
    "Health", "LinkLost", "Severity", "StatusText", "Telemetry", "Vehicle", "VehicleError", "VehicleStatus",
    "Vibration",
]


class VehicleError(Exception):
    """A vehicle backend reported a failure; ``vehicle_id`` names the vehicle."""

    def __init__(self, vehicle_id: str, message: str) -> None:
        super().__init__(f"{vehicle_id}: {message}")
        self.vehicle_id = vehicle_id
        self.reason = message


class ConnectError(VehicleError):
    """The vehicle did not appear within the timeout, or its system id is already taken."""


class CommandRejected(VehicleError):
    """The autopilot refused a command (arm denied, offboard rejected, ...)."""


class CommandTimeout(VehicleError):
    """A command got no answer within its timeout."""


class LinkLost(VehicleError):
    """The link to the vehicle went away."""


class FlightMode(StrEnum):
    """The autopilot modes fleetctl cares about (PX4 names); anything else is ``OTHER``."""

    UNKNOWN = "unknown"
    MANUAL = "manual"
    HOLD = "hold"
    TAKEOFF = "takeoff"
    OFFBOARD = "offboard"
    LAND = "land"
    RETURN = "return"
    OTHER = "other"


class Severity(IntEnum):
    """MAVLink ``MAV_SEVERITY`` (common.xml): lower is worse. PX4 sends its commander's and
    failsafe's explanations as STATUSTEXT with these levels."""

    EMERGENCY = 0
    ALERT = 1
    CRITICAL = 2
    ERROR = 3
    WARNING = 4
    NOTICE = 5
    INFO = 6
    DEBUG = 7

    @property
    def is_warning(self) -> bool:
        """Warning or worse: what an operator must see."""
        return self <= Severity.WARNING

    @property
    def log_level(self) -> str:
        """The flight log's event level for a text of this severity."""
        if self <= Severity.ERROR:
            return "error"
        return "warning" if self is Severity.WARNING else "info"


@dataclass(frozen=True, slots=True)
class StatusText:
    """A text the autopilot sent (STATUSTEXT): its severity, the text, the clock time it arrived."""

    severity: Severity
    text: str
    stamp_s: float


@dataclass(frozen=True, slots=True)
class Telemetry:
    """One vehicle's latest telemetry, as the mission loop reads it once a tick.

    ``stamp_s`` is the clock time at which the newest position message arrived (``-inf`` when none
    ever did), ``heartbeat_stamp_s`` for HEARTBEAT (the link lives while they come, a position may not:
    GNSS lost), ``distance_sensor_stamp_s`` for DISTANCE_SENSOR. Fields not yet received are NaN."""

    lat_deg: float
    lon_deg: float
    alt_rel_m: float
    heading_deg: float
    vel_ned_m_s: tuple[float, float, float]
    armed: bool
    in_air: bool
    mode: FlightMode
    battery_pct: float
    stamp_s: float
    distance_sensor_m: float = math.nan  # PX4 DISTANCE_SENSOR (laser = "mavlink"), NaN if none
    distance_sensor_stamp_s: float = -math.inf  # PX4 sends DISTANCE_SENSOR only while its laser reads
    heartbeat_stamp_s: float = -math.inf

    @property
    def is_valid(self) -> bool:
        values = (self.lat_deg, self.lon_deg, self.alt_rel_m, self.heading_deg, *self.vel_ned_m_s)
        return all(math.isfinite(v) for v in values)


class FixType(IntEnum):
    """MAVLink ``GPS_FIX_TYPE`` (common.xml), the GNSS fix's quality; higher is better."""

    NO_GPS = 0
    NO_FIX = 1
    FIX_2D = 2
    FIX_3D = 3
    DGPS = 4
    RTK_FLOAT = 5
    RTK_FIXED = 6

    @property
    def label(self) -> str:
        """As an operator says it: "3D fix", "RTK fixed", ..."""
        return ("no GPS", "no fix", "2D fix", "3D fix", "DGPS", "RTK float", "RTK fixed")[self]


@dataclass(frozen=True, slots=True)
class GnssStatus:
    """The GNSS receiver's fix and how many satellites it uses."""

    fix: FixType
    satellites: int

    def __str__(self) -> str:
        return f"{self.fix.label}, {self.satellites} satellites"


@dataclass(frozen=True, slots=True)
class Health:
    """What the autopilot reports of itself (PX4: SYS_STATUS sensor bits, HOME_POSITION)."""

    gyro_calibrated: bool
    accel_calibrated: bool
    mag_calibrated: bool
    local_position_ok: bool
    global_position_ok: bool
    home_position_set: bool
    armable: bool  # PX4's pre-arm checks pass


@dataclass(frozen=True, slots=True)
class Vibration:
    """PX4's VIBRATION (mavlink/streams/VIBRATION.hpp; not common.xml's per-axis levels): gyro coning (rad^2),
    gyro (rad/s) and accelerometer (m/s^2) high-frequency vibration, clipping of accels 0-2 since boot."""

    gyro_coning: float
    gyro_rad_s: float
    accel_m_s2: float
    clipping: tuple[int, int, int]


RECENT_TEXTS_S = 30.0  # VehicleStatus.warnings: texts this recent (before the newest position)


@dataclass(frozen=True, slots=True)
class VehicleStatus:
    """One vehicle's readiness as preflight judges it, whatever the backend; never blocks to take.

    Ages are seconds since the newest message of the stream (``inf``: never received). ``link``
    says where the vehicle is reached (a MAVSDK URL, or the simulator's vehicle). ``health`` and
    ``gnss`` are None until the autopilot reported them. ``waiting_for``: what the vehicle still
    waits for before it can arm (empty when ready). ``warnings``: the autopilot's texts of warning
    severity or worse from the last :data:`RECENT_TEXTS_S` seconds, oldest first.
    """

    telemetry: Telemetry
    link: str
    system_id: int | None
    autopilot: str | None  # "PX4", "ARDUPILOT", "GENERIC", "UNKNOWN"; None if not reported
    position_age_s: float
    heartbeat_age_s: float
    distance_sensor_age_s: float
    health: Health | None
    gnss: GnssStatus | None
    waiting_for: tuple[str, ...] = ()
    warnings: tuple[StatusText, ...] = ()
    sensors: tuple[int, int, int] | None = None  # SYS_STATUS sensor bitmasks: present, enabled, healthy
    vibration: Vibration | None = None  # the latest VIBRATION; None (here and around): not reported
    remote_id: tuple[int, str] | None = None  # the transmitter's OPEN_DRONE_ID_ARM_STATUS: status, error text
    link_quality: LinkQuality | None = None  # what the link carried lately (link_quality.py); None: not measured


@runtime_checkable
class Vehicle(Protocol):
    """One vehicle behind any backend. Every command raises a :class:`VehicleError` on failure."""

    @property
    def id(self) -> str:
        """The vehicle's id in the fleet file."""
        ...

    async def connect(self, timeout_s: float) -> None:
        """Open the link and wait until valid telemetry arrives; :class:`ConnectError` if not."""
        ...

    def telemetry(self) -> Telemetry:
        """The latest telemetry snapshot; never blocks."""
        ...

    def drain_status_texts(self) -> list[StatusText]:
        """The autopilot's status texts that arrived since the last call, oldest first."""
        ...

    def status(self) -> VehicleStatus:
        """Link, GNSS, health, readiness and recent warnings, for preflight; never blocks."""
        ...

    async def get_param(self, name: str) -> int | float:
        """An autopilot parameter by name (PX4's: ``COM_OF_LOSS_T``, ...); a VehicleError if it cannot be read."""
        ...

    async def set_param(self, name: str, value: int | float) -> None:
        """Set a parameter; returns once the autopilot acknowledged it (PX4: PARAM_VALUE), else a VehicleError."""

    async def arm(self) -> None:
        """Arm; the backend owns the wait for readiness and its own timeouts."""
        ...

    async def disarm(self) -> None: ...

    async def set_velocity_ned(self, north_m_s: float, east_m_s: float, down_m_s: float, yaw_deg: float) -> None:
        """Set the offboard velocity setpoint (NED, m/s) and yaw (compass degrees); return once it is
        queued, not waiting for the vehicle (the mission awaits the fleet's sends in turn)."""
        ...

    async def start_offboard(self) -> None:
        """Enter offboard mode; a setpoint must have been set first (PX4 rejects it otherwise)."""
        ...

    async def stop_offboard(self) -> None:
        """Leave offboard mode (the vehicle holds position)."""
        ...

    async def hold(self) -> None:
        """Switch to Hold (PX4 Loiter): stop and keep position and altitude."""
        ...

    async def land(self) -> None:
        """Land where the vehicle is; it disarms on touchdown."""
        ...

    async def close(self) -> None:
        """Release the link; safe to call more than once."""
        ...

    def emergency_halt(self) -> Future[bool]:
        """Dead-man stop: zero velocity, then Hold, if the vehicle is in offboard.

        Thread-safe and quick: the watchdog calls it from its own thread while the event loop may
        be stalled, so it must not use the loop, and it sends without waiting: the future is done
        with the autopilot's answer, True (it acted), False (not in offboard: Hold, Land, Return
        fly on their own and are left alone), or a :class:`VehicleError` if a step failed.
        """
        ...
