"""The dead-man path of one MAVSDK vehicle: zero velocity, then Hold, from any thread.

It must not need the event loop (the watchdog calls it when the loop is stuck), so it calls the
synchronous plugins that the asyncio wrappers hold (their ``_plugin`` attribute: the same C++
plugin instances, so the zero setpoint replaces the one MAVSDK keeps resending).
"""

from __future__ import annotations

import math
from concurrent.futures import Future
from typing import Any

from mavsdk.asyncio.plugins.action import ActionError, ActionResult
from mavsdk.asyncio.plugins.offboard import OffboardError, VelocityNedYaw

from fleetctl.drivers.mavsdk.errors import translate
from fleetctl.drivers.mavsdk.link import MavsdkLink
from fleetctl.vehicle import FlightMode, Telemetry

__all__ = ["emergency_halt"]


def emergency_halt(
    vehicle_id: str, link: MavsdkLink | None, telemetry: Telemetry, setpoint: VelocityNedYaw | None
) -> tuple[Future[bool], VelocityNedYaw | None]:
    """The Hold's answer, and the zero setpoint now resent (None if none was set).

    Acts only on a vehicle in offboard (or whose MAVSDK offboard stream is active): a vehicle
    in Hold, Land or Return is flying on its own and is left alone. Sends both at once
    (``hold_async``): the future is done when PX4 answers the Hold, True, or a VehicleError.
    """
    answer: Future[bool] = Future()
    if link is None:
        answer.set_result(False)
        return answer, None
    offboard_sync, action_sync = link.offboard._plugin, link.action._plugin  # noqa: SLF001 - see module doc
    try:
        active = offboard_sync.is_active()
    except (OffboardError, RuntimeError):
        active = False
    if not active and telemetry.mode is not FlightMode.OFFBOARD:
        answer.set_result(False)
        return answer, None
    heading = telemetry.heading_deg
    yaw = setpoint.yaw_deg if setpoint is not None else heading
    zero = VelocityNedYaw(0.0, 0.0, 0.0, yaw if math.isfinite(yaw) else 0.0)
    try:
        offboard_sync.set_velocity_ned(zero)
    except (OffboardError, RuntimeError) as exc:
        answer.set_exception(translate(vehicle_id, "emergency zero velocity", exc))
        return answer, None

    def on_hold(result: ActionResult, _: Any) -> None:
        if result is ActionResult.SUCCESS:
            answer.set_result(True)
        else:
            answer.set_exception(translate(vehicle_id, "emergency hold", ActionError(result, "hold()")))

    action_sync.hold_async(on_hold)
    return answer, zero
