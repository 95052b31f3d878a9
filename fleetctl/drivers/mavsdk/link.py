"""Opening one vehicle's MAVSDK link: its own ``Mavsdk``, the first autopilot at the URL, the plugins,
the telemetry streams and their rates.

Built against mavsdk 4.1 (the native ctypes binding; no gRPC, no mavsdk_server):
``mavsdk.asyncio.Mavsdk`` / ``System`` and the plugins ``mavsdk.asyncio.plugins.{action,
offboard,telemetry,param,mavlink_direct}``. Every blocking call of those wrappers runs in the event
loop's default executor; every subscription is an async generator fed from MAVSDK's callback thread.
The messages no telemetry subscription carries (:data:`RAW_MESSAGES`: SYS_STATUS's sensor bits,
VIBRATION, the Remote ID transmitter's OPEN_DRONE_ID_ARM_STATUS) come through ``mavlink_direct``,
each as a dict of its fields (its ``fields_json``).

One ``Mavsdk`` instance per vehicle: each link is its own MAVLink network, so two vehicles that
report the same system id are seen (and refused by ``connect_fleet``) instead of merged.
"""

from __future__ import annotations

import asyncio
import json
from collections.abc import AsyncIterator
from dataclasses import dataclass
from typing import Any

from mavsdk.asyncio import ComponentType, Configuration, Mavsdk, MavsdkConnectionError
from mavsdk.asyncio.plugins.action import ActionAsync
from mavsdk.asyncio.plugins.mavlink_direct import MavlinkDirectAsync, MavlinkDirectError, MavlinkMessage
from mavsdk.asyncio.plugins.offboard import OffboardAsync
from mavsdk.asyncio.plugins.param import ParamAsync
from mavsdk.asyncio.plugins.telemetry import TelemetryAsync, TelemetryError

from fleetctl.vehicle import ConnectError

__all__ = [
    "RAW_MESSAGES",
    "STREAMS",
    "VIBRATION_HZ",
    "VIBRATION_ID",
    "MavsdkLink",
    "open_link",
    "raise_rates",
    "set_message_rate",
]

STREAMS = (  # cache name -> TelemetryAsync subscription
    ("position", "subscribe_position"),
    ("velocity_ned", "subscribe_velocity_ned"),
    ("heading", "subscribe_heading"),
    ("armed", "subscribe_armed"),
    ("flight_mode", "subscribe_flight_mode"),
    ("in_air", "subscribe_in_air"),
    ("landed_state", "subscribe_landed_state"),
    ("battery", "subscribe_battery"),
    ("health", "subscribe_health"),
    ("gps_info", "subscribe_gps_info"),
    ("status_text", "subscribe_status_text"),
    ("distance_sensor", "subscribe_distance_sensor"),
    ("connected", None),  # System.is_connected_state()
)
RAW_MESSAGES = (  # cache name -> MAVLink message, through mavlink_direct
    ("sys_status", "SYS_STATUS"),
    ("vibration", "VIBRATION"),
    ("odid_arm_status", "OPEN_DRONE_ID_ARM_STATUS"),
)
MAV_CMD_SET_MESSAGE_INTERVAL = 511  # common.xml
VIBRATION_ID, VIBRATION_HZ = 241, 1.0  # PX4 SITL's onboard link sends it at 0.5 Hz (measured)


@dataclass
class MavsdkLink:
    """An open link to one autopilot: the ``Mavsdk`` instance, the system and its plugins."""

    mavsdk: Mavsdk
    system: Any
    system_id: int
    autopilot: str  # from the heartbeat: "PX4", "ARDUPILOT", "GENERIC", "UNKNOWN"
    telemetry: TelemetryAsync
    action: ActionAsync
    offboard: OffboardAsync
    param: ParamAsync
    direct: MavlinkDirectAsync

    def subscriptions(self) -> list[tuple[str, AsyncIterator[Any]]]:
        """(cache stream name, async generator of its values) for every stream of :data:`STREAMS` and
        :data:`RAW_MESSAGES`."""
        return [
            (stream, self.system.is_connected_state() if method is None else getattr(self.telemetry, method)())
            for stream, method in STREAMS
        ] + [(stream, _fields(self.direct.subscribe_message(message))) for stream, message in RAW_MESSAGES]


async def _fields(messages: AsyncIterator[MavlinkMessage]) -> AsyncIterator[dict[str, Any]]:
    async for message in messages:
        yield json.loads(message.fields_json)


async def open_link(vehicle_id: str, url: str, timeout_s: float) -> MavsdkLink:
    """Connect to the first autopilot at ``url`` within ``timeout_s``; :class:`ConnectError` if none."""
    mavsdk = Mavsdk(Configuration.create_with_component_type(ComponentType.GROUND_STATION))
    try:
        try:
            await mavsdk.add_any_connection(url)
        except MavsdkConnectionError as exc:
            raise ConnectError(vehicle_id, f"cannot open {url}: {exc}") from exc
        system = await mavsdk.first_autopilot(timeout_s=timeout_s)
        if system is None:
            raise ConnectError(vehicle_id, f"no autopilot appeared on {url} within {timeout_s:g} s")
        autopilot = await system.autopilot_type()
        link = MavsdkLink(
            mavsdk,
            system,
            await system.get_system_id(),
            getattr(autopilot, "name", str(autopilot)),
            TelemetryAsync(system),
            ActionAsync(system),
            OffboardAsync(system),
            ParamAsync(system),
            MavlinkDirectAsync(system),
        )
        for wrapper in (link.action, link.offboard):  # the dead-man path needs them
            if getattr(wrapper, "_plugin", None) is None:
                raise ConnectError(vehicle_id, f"mavsdk {type(wrapper).__name__} has no sync plugin")
    except BaseException:
        mavsdk.destroy()
        raise
    return link


async def raise_rates(
    vehicle_id: str, url: str, telemetry: TelemetryAsync, position_rate_hz: float, distance_sensor_rate_hz: float
) -> list[str]:
    """Position/velocity (GLOBAL_POSITION_INT) at the loop's rate or more; the rest modest.

    A refused position or velocity rate is a :class:`ConnectError`; the other refusals are
    returned as warnings.
    """
    t = telemetry
    rates: list[tuple[str, Any, float]] = [
        ("position", t.set_rate_position, position_rate_hz),
        ("velocity", t.set_rate_velocity_ned, position_rate_hz),
        ("landed state", t.set_rate_landed_state, 5.0),
        ("battery", t.set_rate_battery, 1.0),
        ("GPS info", t.set_rate_gps_info, 1.0),
    ]
    if distance_sensor_rate_hz > 0:
        rates.append(("distance sensor", t.set_rate_distance_sensor, distance_sensor_rate_hz))
    results = await asyncio.gather(*(f(hz) for _, f, hz in rates), return_exceptions=True)
    warnings = []
    for (name, _, hz), result in zip(rates, results, strict=True):
        if isinstance(result, TelemetryError):
            if name in ("position", "velocity"):
                raise ConnectError(vehicle_id, f"{url}: {name} rate {hz:g} Hz refused: {result}") from result
            warnings.append(f"{name} rate {hz:g} Hz refused: {result}")
        elif isinstance(result, BaseException):
            raise result
    return warnings


async def set_message_rate(link: MavsdkLink, message_id: int, hz: float) -> str | None:
    """Ask for ``message_id`` at ``hz`` (MAV_CMD_SET_MESSAGE_INTERVAL); None if accepted, else why not."""
    fields = {"target_system": link.system_id, "target_component": 1, "command": MAV_CMD_SET_MESSAGE_INTERVAL,
              "confirmation": 0, "param1": message_id, "param2": round(1e6 / hz)}
    fields |= {f"param{i}": 0 for i in range(3, 8)}
    command = MavlinkMessage(message_name="COMMAND_LONG", target_system_id=link.system_id, target_component_id=1,
                             fields_json=json.dumps(fields))
    try:
        ack = json.loads((await link.direct.send_command(command)).fields_json or "{}")
    except MavlinkDirectError as exc:
        return f"message {message_id} at {hz:g} Hz: {exc}"
    result = ack.get("result")
    return None if result == 0 else f"message {message_id} at {hz:g} Hz refused (MAV_RESULT {result})"
