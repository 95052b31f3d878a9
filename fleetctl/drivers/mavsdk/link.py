"""Opening one vehicle's MAVSDK link: its own ``Mavsdk``, the first autopilot at the URL, the plugins,
the telemetry streams and their rates.

Built against mavsdk 4.1 (the native ctypes binding; no gRPC, no mavsdk_server):
``mavsdk.asyncio.Mavsdk`` / ``System`` and the plugins ``mavsdk.asyncio.plugins.{action,
offboard,telemetry,param}``. Every blocking call of those wrappers runs in the event loop's
default executor; every subscription is an async generator fed from MAVSDK's callback thread.

One ``Mavsdk`` instance per vehicle: each link is its own MAVLink network, so two vehicles that
report the same system id are seen (and refused by ``connect_fleet``) instead of merged.
"""

from __future__ import annotations

import asyncio
from collections.abc import AsyncIterator
from dataclasses import dataclass
from typing import Any

from mavsdk.asyncio import ComponentType, Configuration, Mavsdk, MavsdkConnectionError
from mavsdk.asyncio.plugins.action import ActionAsync
from mavsdk.asyncio.plugins.offboard import OffboardAsync
from mavsdk.asyncio.plugins.param import ParamAsync
from mavsdk.asyncio.plugins.telemetry import TelemetryAsync, TelemetryError

from fleetctl.vehicle import ConnectError

__all__ = ["STREAMS", "MavsdkLink", "open_link", "raise_rates"]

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

    def subscriptions(self) -> list[tuple[str, AsyncIterator[Any]]]:
        """(cache stream name, async generator of its values) for every stream of :data:`STREAMS`."""
        return [
            (stream, self.system.is_connected_state() if method is None else getattr(self.telemetry, method)())
            for stream, method in STREAMS
        ]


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
