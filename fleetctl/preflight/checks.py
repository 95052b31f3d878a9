"""What every preflight rule returns (:class:`Check`), what the per-vehicle rules judge (:class:`VehicleSnapshot`)."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Literal

from fleetctl.vehicle import Telemetry, VehicleStatus, Vibration

__all__ = ["MAG", "RC_RECEIVER", "Check", "Status", "VehicleSnapshot", "sensor_state", "worst"]

Status = Literal["pass", "warn", "fail"]
_RANK = {"pass": 0, "warn": 1, "fail": 2}
# MAV_SYS_STATUS_SENSOR bits (common.xml). PX4 reports RC_RECEIVER present only while it has valid stick
# input, from an RC receiver or a MAVLink joystick (commander HealthAndArmingChecks/rcAndDataLinkCheck.cpp)
MAG = 0x4
RC_RECEIVER = 0x10000


@dataclass(frozen=True)
class Check:
    """One line of the preflight report; ``vehicle`` is None for a fleet-wide check."""

    vehicle: str | None
    name: str
    status: Status
    detail: str


def worst(checks: Sequence[Check]) -> Status:
    return max((c.status for c in checks), key=_RANK.__getitem__, default="pass")


def sensor_state(sensors: tuple[int, int, int] | None, bit: int) -> str:
    """A SYS_STATUS sensor (present, enabled, healthy bitmasks): "absent", "disabled", "unhealthy", "ok",
    or "not reported"."""
    if sensors is None:
        return "not reported"
    present, enabled, healthy = sensors
    if not present & bit:
        return "absent"
    return "disabled" if not enabled & bit else "ok" if healthy & bit else "unhealthy"


@dataclass(frozen=True)
class VehicleSnapshot:
    """What preflight read from one connected vehicle over its listening window.

    ``status`` is the last one taken, with each age replaced by the largest seen while listening
    (a stream that paused shows its gap). ``params`` holds a value, or the error text when it
    could not be read. ``vibrations``: each VIBRATION heard while listening, oldest first.
    """

    id: str
    status: VehicleStatus
    params: Mapping[str, int | float | str] = field(default_factory=dict)
    vibrations: tuple[Vibration, ...] = ()

    @property
    def telemetry(self) -> Telemetry:
        return self.status.telemetry

    def heard_vibrations(self) -> tuple[Vibration, ...]:
        """:attr:`vibrations`, or the status's latest one when nothing was collected."""
        latest = self.status.vibration
        return self.vibrations or ((latest,) if latest is not None else ())
