"""One PX4 vehicle over MAVSDK: a :class:`~fleetctl.vehicle.Vehicle` onto real PX4 over ``mavsdk`` >= 4.

Built against mavsdk 4.1 (the native ctypes binding; no gRPC, no mavsdk_server):
``mavsdk.asyncio.Mavsdk`` / ``System`` and the plugins ``mavsdk.asyncio.plugins.{action,
offboard,telemetry,param}``. Every blocking call of those wrappers runs in the event loop's
default executor; every subscription is an async generator fed from MAVSDK's callback thread.

One ``Mavsdk`` instance per vehicle: each link is its own MAVLink network, so two vehicles that
report the same system id are seen (and refused by :func:`connect_fleet`) instead of merged.

PX4 and MAVSDK facts this relies on (SENSORS.md "PX4 offboard and MAVSDK"; MAVSDK
src/mavsdk/plugins/offboard/offboard_impl.cpp):
- ``offboard.start()`` returns NO_SETPOINT_SET unless a setpoint was set; MAVSDK then resends
  the last setpoint at 20 Hz by itself, and stops resending once heartbeats show the vehicle out
  of offboard for more than 3 s after a start. :meth:`MavsdkVehicle.start_offboard` therefore
  sets the latest setpoint again right before ``start()``.
- ``offboard.stop()`` and ``action.hold()`` put PX4 in Hold.
- A freshly booted PX4 is not armable for a while and may deny the first arm: :meth:`arm` waits
  for readiness (``health``: global position, home position, armable) and retries.

The dead-man path (:meth:`MavsdkVehicle.emergency_halt`) must not need the event loop, so it
calls the synchronous plugins that the asyncio wrappers hold (their ``_plugin`` attribute: the
same C++ plugin instances, so the zero setpoint replaces the one MAVSDK keeps resending).
"""

from __future__ import annotations

import asyncio
import math
from collections.abc import Callable
from typing import Any

from mavsdk.asyncio import ComponentType, Configuration, Mavsdk, MavsdkConnectionError
from mavsdk.asyncio.plugins.action import ActionAsync, ActionError
from mavsdk.asyncio.plugins.offboard import OffboardAsync, OffboardError, VelocityNedYaw
from mavsdk.asyncio.plugins.param import ParamAsync, ParamError
from mavsdk.asyncio.plugins.telemetry import TelemetryAsync, TelemetryError

from fleetctl.drivers.mavsdk.cache import StatusText, TelemetryCache
from fleetctl.drivers.mavsdk.errors import translate
from fleetctl.vehicle import (
    CommandRejected,
    CommandTimeout,
    ConnectError,
    FlightMode,
    Telemetry,
)

__all__ = ["MavsdkVehicle"]

MAVSDK_ERRORS = (ActionError, OffboardError, ParamError, TelemetryError)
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
READY_CHECKS = (  # Health field -> what the vehicle is waiting for
    ("is_global_position_ok", "global position"),
    ("is_home_position_ok", "home position"),
    ("is_armable", "armable (pre-arm checks)"),
)


class MavsdkVehicle:
    """One PX4 vehicle at a MAVSDK connection URL. Commands raise fleetctl's VehicleErrors."""

    def __init__(
        self,
        vehicle_id: str,
        url: str,
        now: Callable[[], float],
        *,
        position_rate_hz: float = 25.0,
        distance_sensor_rate_hz: float = 0.0,
        ready_timeout_s: float = 60.0,
        arm_attempts: int = 3,
        arm_retry_delay_s: float = 1.0,
        command_timeout_s: float = 10.0,
    ) -> None:
        self._id = vehicle_id
        self.url = url
        self.system_id: int | None = None
        self.autopilot: str | None = None  # from the heartbeat at connect: "PX4", "ARDUPILOT", "GENERIC", "UNKNOWN"
        self.cache = TelemetryCache(now)
        self.warnings: list[str] = []  # non-fatal problems at connect (a stream rate refused, ...)
        self.position_rate_hz = position_rate_hz
        self.distance_sensor_rate_hz = distance_sensor_rate_hz
        self.ready_timeout_s = ready_timeout_s
        self.arm_attempts = arm_attempts
        self.arm_retry_delay_s = arm_retry_delay_s
        self.command_timeout_s = command_timeout_s
        self._mavsdk: Mavsdk | None = None
        self._system: Any = None
        self._telemetry: TelemetryAsync | None = None
        self._action: ActionAsync | None = None
        self._offboard: OffboardAsync | None = None
        self._param: ParamAsync | None = None
        self._tasks: list[asyncio.Task[None]] = []
        self._setpoint: VelocityNedYaw | None = None

    @property
    def id(self) -> str:
        return self._id

    def __repr__(self) -> str:
        return f"MavsdkVehicle({self._id!r}, {self.url!r}, system_id={self.system_id})"

    # --- connection ----------------------------------------------------------------------

    async def connect(self, timeout_s: float) -> None:
        loop = asyncio.get_running_loop()
        deadline = loop.time() + timeout_s
        try:
            await self._open(timeout_s)
            await self._raise_rates()
            while missing := self.cache.missing():
                if loop.time() > deadline:
                    raise ConnectError(
                        self._id,
                        f"{self.url}: system id {self.system_id} connected but no valid "
                        f"telemetry within {timeout_s:g} s; waiting for {', '.join(missing)}",
                    )
                await asyncio.sleep(0.05)
        except BaseException:
            await self.close()
            raise

    async def _open(self, timeout_s: float) -> None:
        config = Configuration.create_with_component_type(ComponentType.GROUND_STATION)
        self._mavsdk = Mavsdk(config)
        try:
            await self._mavsdk.add_any_connection(self.url)
        except MavsdkConnectionError as exc:
            raise ConnectError(self._id, f"cannot open {self.url}: {exc}") from exc
        system = await self._mavsdk.first_autopilot(timeout_s=timeout_s)
        if system is None:
            raise ConnectError(
                self._id, f"no autopilot appeared on {self.url} within {timeout_s:g} s"
            )
        self._system = system
        self.system_id = await system.get_system_id()
        autopilot = await system.autopilot_type()
        self.autopilot = getattr(autopilot, "name", str(autopilot))
        self._telemetry = TelemetryAsync(system)
        self._action = ActionAsync(system)
        self._offboard = OffboardAsync(system)
        self._param = ParamAsync(system)
        for wrapper in (self._action, self._offboard):  # the dead-man path needs them
            if getattr(wrapper, "_plugin", None) is None:
                raise ConnectError(self._id, f"mavsdk {type(wrapper).__name__} has no sync plugin")
        for stream, method in STREAMS:
            source = (
                system.is_connected_state() if method is None
                else getattr(self._telemetry, method)()
            )
            self._tasks.append(asyncio.create_task(self._follow(stream, source)))

    async def _follow(self, stream: str, source: Any) -> None:
        async for value in source:
            self.cache.put(stream, value)

    async def _raise_rates(self) -> None:
        """Position/velocity (GLOBAL_POSITION_INT) at the loop's rate or more; the rest modest."""
        t = self._telemetry
        assert t is not None
        rates: list[tuple[str, Any, float]] = [
            ("position", t.set_rate_position, self.position_rate_hz),
            ("velocity", t.set_rate_velocity_ned, self.position_rate_hz),
            ("landed state", t.set_rate_landed_state, 5.0),
            ("battery", t.set_rate_battery, 1.0),
            ("GPS info", t.set_rate_gps_info, 1.0),
        ]
        if self.distance_sensor_rate_hz > 0:
            rates.append(("distance sensor", t.set_rate_distance_sensor, self.distance_sensor_rate_hz))
        results = await asyncio.gather(*(f(hz) for _, f, hz in rates), return_exceptions=True)
        for (name, _, hz), result in zip(rates, results, strict=True):
            if isinstance(result, TelemetryError):
                if name in ("position", "velocity"):
                    raise ConnectError(
                        self._id, f"{self.url}: {name} rate {hz:g} Hz refused: {result}"
                    ) from result
                self.warnings.append(f"{name} rate {hz:g} Hz refused: {result}")
            elif isinstance(result, BaseException):
                raise result

    async def close(self) -> None:
        tasks, self._tasks = self._tasks, []
        for task in tasks:
            task.cancel()
        await asyncio.gather(*tasks, return_exceptions=True)
        mavsdk, self._mavsdk = self._mavsdk, None
        self._action = self._offboard = self._telemetry = self._param = None
        self._system = None
        if mavsdk is not None:
            mavsdk.destroy()

    # --- telemetry -----------------------------------------------------------------------

    def telemetry(self) -> Telemetry:
        return self.cache.snapshot()

    def readiness(self) -> list[str]:
        """What the vehicle still waits for before it can arm (empty when ready)."""
        waiting = list(self.cache.missing())
        health = self.cache.get("health")
        if health is None:
            return [*waiting, "health report"]
        return waiting + [text for attr, text in READY_CHECKS if not getattr(health, attr)]

    def drain_status_texts(self) -> list[StatusText]:
        """Status texts received since the last call, oldest first (for the flight log)."""
        texts = list(self.cache.status_texts)
        self.cache.status_texts.clear()
        return texts

    async def wait_ready(self, timeout_s: float) -> None:
        """Wait until :meth:`readiness` is empty; :class:`CommandTimeout` says what is missing."""
        loop = asyncio.get_running_loop()
        deadline = loop.time() + timeout_s
        while waiting := self.readiness():
            if loop.time() > deadline:
                raise CommandTimeout(
                    self._id, f"not ready to arm after {timeout_s:g} s: waiting for {', '.join(waiting)}"
                )
            await asyncio.sleep(0.1)

    async def get_param(self, name: str) -> int | float:
        """A PX4 parameter by name: an int for INT32 parameters, a float for REAL32 ones."""
        param = self._plugin(self._param)
        try:
            return int(await self._bounded(param.get_param_int(name)))
        except ParamError as exc:
            if getattr(exc.result, "name", "") != "WRONG_TYPE":
                raise translate(self._id, f"get parameter {name}", exc) from exc
        try:
            return float(await self._bounded(param.get_param_float(name)))
        except ParamError as exc:
            raise translate(self._id, f"get parameter {name}", exc) from exc

    # --- commands ------------------------------------------------------------------------

    async def arm(self) -> None:
        await self.wait_ready(self.ready_timeout_s)
        action = self._plugin(self._action)
        for attempt in range(1, self.arm_attempts + 1):
            try:
                await self._bounded(action.arm())
                return
            except ActionError as exc:
                error = translate(self._id, "arm", exc, await self._reason())
                if not isinstance(error, CommandRejected) or attempt == self.arm_attempts:
                    if attempt > 1:
                        error.args = (f"{error.args[0]} (after {attempt} attempts)",)
                    raise error from exc
            await asyncio.sleep(self.arm_retry_delay_s)

    async def disarm(self) -> None:
        await self._call("disarm", self._plugin(self._action).disarm())

    async def set_velocity_ned(
        self, north_m_s: float, east_m_s: float, down_m_s: float, yaw_deg: float
    ) -> None:
        values = (north_m_s, east_m_s, down_m_s, yaw_deg)
        if not all(math.isfinite(v) for v in values):
            raise ValueError(f"{self._id}: refusing a non-finite setpoint {values}")
        setpoint = VelocityNedYaw(*(float(v) for v in values))
        self._setpoint = setpoint
        await self._call("set velocity", self._plugin(self._offboard).set_velocity_ned(setpoint))

    async def start_offboard(self) -> None:
        offboard = self._plugin(self._offboard)
        if self._setpoint is not None:  # MAVSDK may have stopped resending it: set it again
            await self._call("set velocity", offboard.set_velocity_ned(self._setpoint))
        await self._call("start offboard", offboard.start())

    async def stop_offboard(self) -> None:
        await self._call("stop offboard", self._plugin(self._offboard).stop())

    async def hold(self) -> None:
        await self._call("hold", self._plugin(self._action).hold())

    async def land(self) -> None:
        await self._call("land", self._plugin(self._action).land())

    def emergency_halt(self) -> bool:
        """Zero velocity, then Hold, from any thread, without the event loop (the watchdog).

        Acts only on a vehicle in offboard (or whose MAVSDK offboard stream is active): a vehicle
        in Hold, Land or Return is flying on its own and is left alone. Returns whether it acted.
        Blocks for the Hold command's round trip; raises a VehicleError if either step failed.
        """
        offboard, action = self._offboard, self._action
        if offboard is None or action is None:
            return False
        offboard_sync, action_sync = offboard._plugin, action._plugin  # noqa: SLF001 - see module doc
        try:
            active = offboard_sync.is_active()
        except (OffboardError, RuntimeError):
            active = False
        if not active and self.telemetry().mode is not FlightMode.OFFBOARD:
            return False
        heading = self.telemetry().heading_deg
        yaw = self._setpoint.yaw_deg if self._setpoint is not None else heading
        zero = VelocityNedYaw(0.0, 0.0, 0.0, yaw if math.isfinite(yaw) else 0.0)
        errors: list[tuple[str, BaseException]] = []
        try:
            offboard_sync.set_velocity_ned(zero)
            self._setpoint = zero
        except (OffboardError, RuntimeError) as exc:
            errors.append(("emergency zero velocity", exc))
        try:
            action_sync.hold()
        except (ActionError, RuntimeError) as exc:
            errors.append(("emergency hold", exc))
        if errors:
            what, cause = errors[-1]
            raise translate(self._id, what, cause) from cause
        return True

    # --- helpers -------------------------------------------------------------------------

    def _plugin(self, plugin: Any) -> Any:
        if plugin is None:
            raise ConnectError(self._id, f"{self.url}: not connected")
        return plugin

    async def _bounded(self, call: Any) -> Any:
        try:
            return await asyncio.wait_for(call, self.command_timeout_s)
        except TimeoutError as exc:
            raise CommandTimeout(self._id, f"no answer within {self.command_timeout_s:g} s") from exc

    async def _call(self, what: str, call: Any) -> None:
        try:
            await self._bounded(call)
        except MAVSDK_ERRORS as exc:
            raise translate(self._id, what, exc, await self._reason()) from exc

    async def _reason(self) -> str:
        """The autopilot's latest warning text: PX4 explains a denial in a STATUSTEXT, which
        may be handed to us just after the command's result."""
        for _ in range(3):
            if text := self.cache.last_text(2.0):
                return text
            await asyncio.sleep(0.05)
        return ""

