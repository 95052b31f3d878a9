"""Opening one vehicle's MAVSDK link: its own ``Mavsdk``, the first autopilot at the URL, the plugins,
the telemetry streams and their rates.

Built against mavsdk 4.1 (the native ctypes binding; no gRPC, no mavsdk_server):
``mavsdk.asyncio.Mavsdk`` / ``System`` and the plugins ``mavsdk.asyncio.plugins.{action,
offboard,telemetry,param,mavlink_direct}``. Every blocking call of those wrappers runs in the event
loop's default executor; subscriptions use the sync plugins those wrappers hold, whose callbacks
run on MAVSDK's callback thread (:meth:`MavsdkLink.subscribe`).
The messages no telemetry subscription carries (:data:`RAW_MESSAGES`: SYS_STATUS's sensor bits,
VIBRATION, the Remote ID transmitter's OPEN_DRONE_ID_ARM_STATUS) come through ``mavlink_direct``,
each as a dict of its fields (its ``fields_json``).

The links of a fleet share one ``Mavsdk`` (``network.py``); a link opened alone has its own.
"""

from __future__ import annotations

import asyncio
import ctypes
import json
import threading
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from mavsdk.asyncio.plugins.action import ActionAsync
from mavsdk.asyncio.plugins.mavlink_direct import MavlinkDirectAsync, MavlinkDirectError, MavlinkMessage
from mavsdk.asyncio.plugins.offboard import OffboardAsync
from mavsdk.asyncio.plugins.param import ParamAsync
from mavsdk.asyncio.plugins.telemetry import TelemetryAsync, TelemetryError

from fleetctl.drivers.mavsdk.network import MavsdkNetwork
from fleetctl.vehicle import ConnectError
from fleetctl.telemetry_rates import BATTERY_HZ, GPS_INFO_HZ, LANDED_STATE_HZ

__all__ = [
    "RAW_MESSAGES",
    "STREAMS",
    "VIBRATION_HZ",
    "VIBRATION_ID",
    "MavsdkLink",
    "keep_thread_state",
    "open_link",
    "raise_rates",
    "set_message_rate",
]

STREAMS = (  # cache names = the sync Telemetry plugin's subscribe_<name>
    "position",  # GLOBAL_POSITION_INT: MAVSDK sets velocity_ned and heading from it too, before this callback
    "armed",
    "flight_mode",
    "in_air",
    "battery",
    "health",
    "gps_info",
    "status_text",
    "distance_sensor",
)
RAW_MESSAGES = (  # cache name -> MAVLink message, through mavlink_direct
    ("sys_status", "SYS_STATUS"),
    ("vibration", "VIBRATION"),
    ("odid_arm_status", "OPEN_DRONE_ID_ARM_STATUS"),
)
MAV_CMD_SET_MESSAGE_INTERVAL = 511  # common.xml
VIBRATION_ID, VIBRATION_HZ = 241, 1.0  # PX4 SITL's onboard link sends it at 0.5 Hz (measured)

_thread_state = threading.local()


def keep_thread_state() -> None:
    """Keep the calling thread's Python thread state after the callback returns.

    MAVSDK's callback thread is not Python's: ctypes makes a thread state for each callback
    (``PyGILState_Ensure``) and deletes it after (``PyGILState_Release``), and in CPython 3.11 each
    new state maps and unmaps its frame stack, an mmap and a munmap (with its TLB shootdown on the
    other core) per callback, counted with ``strace -c`` (docs/mavsdk-fleet.md). One unmatched
    ``PyGILState_Ensure`` on that thread keeps its state for the life of the thread."""
    if not getattr(_thread_state, "kept", False):
        ctypes.pythonapi.PyGILState_Ensure()
        _thread_state.kept = True


@dataclass
class MavsdkLink:
    """An open link to one autopilot: the ``Mavsdk`` instance it is on, the system and its plugins."""

    network: MavsdkNetwork
    system: Any
    system_id: int
    autopilot: str  # from the heartbeat: "PX4", "ARDUPILOT", "GENERIC", "UNKNOWN"
    telemetry: TelemetryAsync
    action: ActionAsync
    offboard: OffboardAsync
    param: ParamAsync
    direct: MavlinkDirectAsync

    def subscribe(self, put: Callable[[str, Any], None]) -> Callable[[], None]:
        """Every stream of :data:`STREAMS` and :data:`RAW_MESSAGES` (and the link state, as
        ``connected``) into ``put(name, value)``, called on MAVSDK's callback thread: no message wakes
        the event loop. Velocity and heading are read with each position (one message brings all
        three; mavsdk telemetry_impl.cpp ``process_global_position_int``). Returns the unsubscriber."""
        telemetry, direct, system = self.telemetry._plugin, self.direct._plugin, self.system._system  # noqa: SLF001

        def on_value(name: str, value: Any) -> None:
            keep_thread_state()
            put(name, value)

        def on_position(position: Any, _: Any) -> None:
            keep_thread_state()
            put("velocity_ned", telemetry.velocity_ned())
            put("heading", telemetry.heading())
            put("position", position)

        handles: list[tuple[Callable[[Any], None], Any]] = [
            (telemetry.unsubscribe_position, telemetry.subscribe_position(on_position)),
            (system.unsubscribe_is_connected, system.subscribe_is_connected(lambda up, _: on_value("connected", up))),
        ]
        for name in STREAMS[1:]:
            handle = getattr(telemetry, f"subscribe_{name}")(lambda value, _, name=name: on_value(name, value))
            handles.append((getattr(telemetry, f"unsubscribe_{name}"), handle))
        for name, message in RAW_MESSAGES:
            handle = direct.subscribe_message(message, lambda m, _, n=name: on_value(n, json.loads(m.fields_json)))
            handles.append((direct.unsubscribe_message, handle))

        def unsubscribe() -> None:
            for release, handle in reversed(handles):
                release(handle)

        return unsubscribe

    def close(self) -> None:
        """Release the network (the last link on it destroys the ``Mavsdk``): after unsubscribing."""
        self.network.release()


async def open_link(
    vehicle_id: str, url: str, timeout_s: float, network: MavsdkNetwork | None = None, system_id: int | None = None
) -> MavsdkLink:
    """Connect to the autopilot with ``system_id`` (None: the first one) at ``url`` within
    ``timeout_s``, on ``network`` (None: a network of its own); :class:`ConnectError` if none.
    :meth:`MavsdkLink.close` releases it."""
    net = network if network is not None else MavsdkNetwork()
    net.acquire()
    try:
        await net.add(vehicle_id, url)
        system = await net.system(vehicle_id, url, system_id, timeout_s)
        autopilot = await system.autopilot_type()
        link = MavsdkLink(
            net,
            system,
            await system.get_system_id(),
            getattr(autopilot, "name", str(autopilot)),
            TelemetryAsync(system),
            ActionAsync(system),
            OffboardAsync(system),
            ParamAsync(system),
            MavlinkDirectAsync(system),
        )
        # the sync plugins behind the wrappers: subscriptions, setpoints and the dead-man path use them
        for wrapper in (link.telemetry, link.direct, link.action, link.offboard):
            if getattr(wrapper, "_plugin", None) is None:
                raise ConnectError(vehicle_id, f"mavsdk {type(wrapper).__name__} has no sync plugin")
    except BaseException:
        net.release()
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
        ("landed state", t.set_rate_landed_state, LANDED_STATE_HZ),
        ("battery", t.set_rate_battery, BATTERY_HZ),
        ("GPS info", t.set_rate_gps_info, GPS_INFO_HZ),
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
