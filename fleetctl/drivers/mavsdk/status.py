"""A MAVSDK vehicle's readiness in fleetctl's words: mavsdk's ``Health`` and ``GpsInfo`` (from the
telemetry cache) become a backend-neutral :class:`~fleetctl.vehicle.VehicleStatus`.

mavsdk >= 4 ``telemetry.Health`` fields (from SYS_STATUS and HOME_POSITION) and their names here:
``is_gyrometer_calibration_ok`` -> ``gyro_calibrated``, ``is_accelerometer_calibration_ok`` ->
``accel_calibrated``, ``is_magnetometer_calibration_ok`` -> ``mag_calibrated``,
``is_local_position_ok`` / ``is_global_position_ok`` -> ``local_/global_position_ok``,
``is_home_position_ok`` -> ``home_position_set``, ``is_armable`` -> ``armable``. mavsdk's
``FixType`` uses MAVLink's GPS_FIX_TYPE numbers. SYS_STATUS, VIBRATION and OPEN_DRONE_ID_ARM_STATUS
arrive as dicts of their MAVLink fields (``link.RAW_MESSAGES``) and become ``VehicleStatus.sensors``
(present, enabled, healthy bitmasks), ``.vibration`` and ``.remote_id`` (status, error text).
"""

from __future__ import annotations

from typing import Any

from fleetctl.drivers.mavsdk.cache import TelemetryCache
from fleetctl.link_quality import LinkQuality
from fleetctl.vehicle import RECENT_TEXTS_S, FixType, GnssStatus, Health, VehicleStatus, Vibration

__all__ = ["READY_CHECKS", "gnss_status", "health", "readiness", "remote_id", "sensors", "vehicle_status",
           "vibration"]

READY_CHECKS = (  # Health field -> what the vehicle is waiting for
    ("global_position_ok", "global position"),
    ("home_position_set", "home position"),
    ("armable", "armable (pre-arm checks)"),
)


def health(report: Any) -> Health:
    """mavsdk's ``Health`` as fleetctl's (a field mavsdk left unset counts as not ok)."""
    return Health(
        gyro_calibrated=bool(report.is_gyrometer_calibration_ok),
        accel_calibrated=bool(report.is_accelerometer_calibration_ok),
        mag_calibrated=bool(report.is_magnetometer_calibration_ok),
        local_position_ok=bool(report.is_local_position_ok),
        global_position_ok=bool(report.is_global_position_ok),
        home_position_set=bool(report.is_home_position_ok),
        armable=bool(report.is_armable),
    )


def gnss_status(info: Any) -> GnssStatus:
    """mavsdk's ``GpsInfo``; a fix type beyond RTK fixed (none in mavsdk 4) would count as no fix."""
    value = int(info.fix_type)
    fix = FixType(value) if value in FixType._value2member_map_ else FixType.NO_FIX
    return GnssStatus(fix, int(info.num_satellites))


def sensors(fields: dict[str, Any] | None) -> tuple[int, int, int] | None:
    """SYS_STATUS's onboard_control_sensors_present, _enabled, _health."""
    if fields is None:
        return None
    present, enabled, health_ = (int(fields[f"onboard_control_sensors_{k}"]) for k in ("present", "enabled", "health"))
    return present, enabled, health_


def vibration(fields: dict[str, Any] | None) -> Vibration | None:
    if fields is None:
        return None
    clipping = (int(fields["clipping_0"]), int(fields["clipping_1"]), int(fields["clipping_2"]))
    return Vibration(float(fields["vibration_x"]), float(fields["vibration_y"]), float(fields["vibration_z"]), clipping)


def remote_id(fields: dict[str, Any] | None) -> tuple[int, str] | None:
    """OPEN_DRONE_ID_ARM_STATUS: status (0 good to arm) and error (char[50]: a string, or its codes)."""
    if fields is None:
        return None
    error = fields.get("error", "")
    if not isinstance(error, str):
        error = bytes(int(c) for c in error).split(b"\0", 1)[0].decode(errors="replace")
    return int(fields["status"]), error.rstrip("\0")


def readiness(cache: TelemetryCache) -> list[str]:
    """What the vehicle still waits for before it can arm (empty when ready)."""
    waiting = cache.missing()
    report = cache.get("health")
    if report is None:
        return [*waiting, "health report"]
    flags = health(report)
    return waiting + [text for attr, text in READY_CHECKS if not getattr(flags, attr)]


def vehicle_status(
    cache: TelemetryCache, link: str, system_id: int | None, autopilot: str | None, quality: LinkQuality | None = None
) -> VehicleStatus:
    tel = cache.snapshot()
    report, info = cache.get("health"), cache.get("gps_info")
    return VehicleStatus(
        telemetry=tel,
        link=link,
        system_id=system_id,
        autopilot=autopilot,
        position_age_s=cache.age_s("position"),
        heartbeat_age_s=cache.age_s("armed"),  # ``armed`` comes from HEARTBEAT alone, one per heartbeat
        distance_sensor_age_s=cache.age_s("distance_sensor"),
        health=None if report is None else health(report),
        gnss=None if info is None else gnss_status(info),
        waiting_for=tuple(readiness(cache)),
        warnings=tuple(cache.warnings(tel.stamp_s - RECENT_TEXTS_S)),
        sensors=sensors(cache.get("sys_status")),
        vibration=vibration(cache.get("vibration")),
        remote_id=remote_id(cache.get("odid_arm_status")),
        link_quality=quality,
    )
