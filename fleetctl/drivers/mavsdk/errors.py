"""mavsdk's errors become fleetctl's at the driver edge (the hierarchy is in ``vehicle.py``).

``ActionError``, ``OffboardError``, ``ParamError`` and ``TelemetryError`` (mavsdk >= 4,
``mavsdk/plugins/*/``) each carry a ``result`` enum. Mapping by the result's name:

    COMMAND_DENIED*, NO_SETPOINT_SET, BUSY, FAILED, UNSUPPORTED,
    WRONG_TYPE, DOES_NOT_EXIST, ... (the autopilot said no)      -> CommandRejected
    TIMEOUT                                                       -> CommandTimeout
    NO_SYSTEM, CONNECTION_ERROR                                   -> LinkLost
    anything else (UNKNOWN, ...)                                  -> VehicleError

MAVSDK maps PX4's MAV_RESULT_TEMPORARILY_REJECTED (what PX4 answers to a denied arm or mode
switch) to COMMAND_DENIED (offboard_impl.cpp, action_impl.cpp), so a denial is a CommandRejected.
"""

from __future__ import annotations

from fleetctl.vehicle import (
    CommandRejected,
    CommandTimeout,
    LinkLost,
    VehicleError,
)

__all__ = ["translate"]

REJECTED = frozenset({
    "BUSY",
    "COMMAND_DENIED",
    "COMMAND_DENIED_LANDED_STATE_UNKNOWN",
    "COMMAND_DENIED_NOT_LANDED",
    "DOES_NOT_EXIST",
    "FAILED",
    "INVALID_ARGUMENT",
    "NO_SETPOINT_SET",
    "PARAMETER_ERROR",
    "PARAM_NAME_TOO_LONG",
    "PARAM_VALUE_TOO_LONG",
    "PERMISSION_DENIED",
    "UNSUPPORTED",
    "VALUE_OUT_OF_RANGE",
    "WRONG_TYPE",
})
TIMED_OUT = frozenset({"TIMEOUT"})
LINK_LOST = frozenset({"NO_SYSTEM", "CONNECTION_ERROR"})


def translate(vehicle_id: str, what: str, exc: BaseException, detail: str = "") -> VehicleError:
    """The fleetctl error for mavsdk's ``exc`` raised by ``what``; raise it ``from exc``.

    ``detail`` (e.g. the autopilot's last status text) is appended to the message.
    """
    result = getattr(exc, "result", None)
    name = getattr(result, "name", None) or type(exc).__name__
    message = f"{what}: {name}" + (f" ({detail})" if detail else "")
    if name in REJECTED:
        return CommandRejected(vehicle_id, message)
    if name in TIMED_OUT:
        return CommandTimeout(vehicle_id, message)
    if name in LINK_LOST:
        return LinkLost(vehicle_id, message)
    return VehicleError(vehicle_id, message)
