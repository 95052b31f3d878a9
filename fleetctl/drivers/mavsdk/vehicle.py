"""One PX4 vehicle over MAVSDK: a :class:`~fleetctl.vehicle.Vehicle` onto real PX4 over ``mavsdk`` >= 4.

The link (on the fleet's one ``Mavsdk``, ``network.py``: its plugins and telemetry streams) is
opened by ``link.py``; the streams fill a :class:`~fleetctl.drivers.mavsdk.cache.TelemetryCache`, which
:meth:`MavsdkVehicle.telemetry` and :meth:`MavsdkVehicle.status` (``status.py``) read.

PX4 and MAVSDK facts this relies on (SENSORS.md "PX4 offboard and MAVSDK"; MAVSDK
src/mavsdk/plugins/offboard/offboard_impl.cpp):
- ``offboard.start()`` returns NO_SETPOINT_SET unless a setpoint was set; MAVSDK then resends
  the last setpoint at 20 Hz by itself, and stops resending once heartbeats show the vehicle out
  of offboard for more than 3 s after a start. :meth:`MavsdkVehicle.start_offboard` therefore
  sets the latest setpoint again right before ``start()``.
- ``offboard.stop()`` and ``action.hold()`` put PX4 in Hold.
- A freshly booted PX4 is not armable for a while and may deny the first arm: :meth:`arm` waits
  for readiness (``health``: global position, home position, armable) and retries.
- MAVSDK sends a command again after 0.5 s without its answer, three times; a denial is final:
  ``commands.py`` says when fleetctl tries again on top of that, and when a lost answer is done.

The dead-man path (:meth:`MavsdkVehicle.emergency_halt`, ``halt.py``) must not need the event loop.
Setpoints and subscriptions use the synchronous plugins that the asyncio wrappers hold (their
``_plugin`` attribute: the same C++ plugin instances).
"""

from __future__ import annotations

import asyncio
import math
from collections.abc import Callable
from concurrent.futures import Future
from typing import Any

from mavsdk.asyncio.plugins.action import ActionError
from mavsdk.asyncio.plugins.offboard import OffboardError, VelocityNedYaw
from mavsdk.asyncio.plugins.param import ParamError
from mavsdk.asyncio.plugins.telemetry import TelemetryError

from fleetctl.drivers.mavsdk import params
from fleetctl.drivers.mavsdk.cache import TelemetryCache
from fleetctl.drivers.mavsdk.commands import Retry, command_until
from fleetctl.drivers.mavsdk.errors import translate
from fleetctl.drivers.mavsdk.halt import emergency_halt
from fleetctl.drivers.mavsdk.link import (
    VIBRATION_HZ,
    VIBRATION_ID,
    MavsdkLink,
    open_link,
    raise_rates,
    set_message_rate,
)
from fleetctl.drivers.mavsdk.network import MavsdkNetwork
from fleetctl.drivers.mavsdk.status import readiness, vehicle_status
from fleetctl.link_quality import LinkQuality, link_quality
from fleetctl.vehicle import (
    CommandTimeout,
    ConnectError,
    FlightMode,
    StatusText,
    Telemetry,
    VehicleStatus,
)

__all__ = ["MavsdkVehicle"]

MAVSDK_ERRORS = (ActionError, OffboardError, ParamError, TelemetryError)
LINK_WINDOW_S = 10.0  # the link meter's window: preflight's connect and listen, or the last 10 s of a flight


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
        network: MavsdkNetwork | None = None,
        system_id: int | None = None,
    ) -> None:
        """``network``: the fleet's one ``Mavsdk`` (None: one of its own); ``system_id``: the one
        heard at ``url`` beforehand (``probe.py``; None: the first autopilot there)."""
        self._id = vehicle_id
        self.url = url
        self.system_id = system_id
        self._network = network
        self.autopilot: str | None = None  # from the heartbeat at connect: "PX4", "ARDUPILOT", "GENERIC", "UNKNOWN"
        self.cache = TelemetryCache(now)
        self.warnings: list[str] = []  # non-fatal problems at connect (a stream rate refused, ...)
        self.position_rate_hz, self.distance_sensor_rate_hz = position_rate_hz, distance_sensor_rate_hz
        self.ready_timeout_s = ready_timeout_s  # arm: how long to wait for readiness ...
        self.arm_attempts, self.arm_retry_delay_s = arm_attempts, arm_retry_delay_s  # ... and retry a denial
        self.command_timeout_s = command_timeout_s
        self._link: MavsdkLink | None = None
        self._unsubscribe: Callable[[], None] | None = None
        self._setpoint: VelocityNedYaw | None = None
        self._texts_cursor = 0  # drain_status_texts' place in the cache's texts
        self._metered_from = math.inf  # position arrivals count for the link meter from here (rates raised)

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
            link = self._link = await open_link(self._id, self.url, timeout_s, self._network, self.system_id)
            self.system_id, self.autopilot = link.system_id, link.autopilot
            self._unsubscribe = link.subscribe(self.cache.put)
            self.warnings += await raise_rates(
                self._id, self.url, link.telemetry, self.position_rate_hz, self.distance_sensor_rate_hz
            )
            if (refused := await set_message_rate(link, VIBRATION_ID, VIBRATION_HZ)) is not None:
                self.warnings.append(refused)  # preflight then hears VIBRATION at PX4's own rate, or not
            self._metered_from = self.cache.now()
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

    async def close(self) -> None:
        unsubscribe, self._unsubscribe = self._unsubscribe, None
        if unsubscribe is not None:  # before destroy: no callback may outlive the cache's owner
            unsubscribe()
        link, self._link = self._link, None
        if link is not None:
            link.close()

    # --- telemetry -----------------------------------------------------------------------

    def telemetry(self) -> Telemetry:
        return self.cache.snapshot()

    def link_quality(self, window_s: float = LINK_WINDOW_S) -> LinkQuality | None:
        """The link over the last ``window_s`` (since the position rate was raised, at most), from
        the position arrivals and the commands' answers (``fleetctl/link_quality.py``)."""
        now = self.cache.now()
        return link_quality(tuple(self.cache.position_arrivals), self.position_rate_hz, now,
                            min(window_s, now - self._metered_from), tuple(self.cache.round_trips_s))

    def readiness(self) -> list[str]:
        """What the vehicle still waits for before it can arm (empty when ready)."""
        return readiness(self.cache)

    def status(self) -> VehicleStatus:
        return vehicle_status(self.cache, self.url, self.system_id, self.autopilot, self.link_quality())

    def drain_status_texts(self) -> list[StatusText]:
        """Status texts received since the last call, oldest first (for the flight log).

        The cache keeps them: :meth:`status` and a denied command's reason still read them.
        """
        texts, self._texts_cursor = self.cache.texts_after(self._texts_cursor)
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
        return await params.get_param(self._connected().param, self._id, name, self._bounded)

    async def set_param(self, name: str, value: int | float) -> None:
        """Set a PX4 parameter; returns once PX4 answered with its new value (``params.py``)."""
        await params.set_param(self._connected().param, self._id, name, value, self._bounded)

    # --- commands ------------------------------------------------------------------------

    async def arm(self) -> None:
        await self.wait_ready(self.ready_timeout_s)
        action = self._connected().action
        retry = Retry(self.arm_attempts, refusals=True, delay_s=self.arm_retry_delay_s)
        await command_until(lambda: self._call("arm", action.arm()), lambda: self.telemetry().armed, retry)

    async def disarm(self) -> None:
        action = self._connected().action
        await command_until(lambda: self._call("disarm", action.disarm()), lambda: not self.telemetry().armed, Retry())

    async def set_velocity_ned(
        self, north_m_s: float, east_m_s: float, down_m_s: float, yaw_deg: float
    ) -> None:
        values = (north_m_s, east_m_s, down_m_s, yaw_deg)
        if not all(math.isfinite(v) for v in values):
            raise ValueError(f"{self._id}: refusing a non-finite setpoint {values}")
        setpoint = VelocityNedYaw(*(float(v) for v in values))
        self._setpoint = setpoint
        try:  # no executor: MAVSDK stores it and queues the message (offboard_impl.cpp set_velocity_ned)
            self._connected().offboard._plugin.set_velocity_ned(setpoint)  # noqa: SLF001 - see module doc
        except OffboardError as exc:  # MAVSDK's own refusal: no status text explains it, none is awaited
            raise translate(self._id, "set velocity", exc) from exc  # (the next vehicle's send waits on this one)

    async def start_offboard(self) -> None:
        offboard = self._connected().offboard

        async def start() -> None:
            if self._setpoint is not None:  # MAVSDK may have stopped resending it: set it again
                await self._call("set velocity", offboard.set_velocity_ned(self._setpoint))
            await self._call("start offboard", offboard.start())

        await command_until(start, lambda: self._in(FlightMode.OFFBOARD), Retry())

    async def stop_offboard(self) -> None:
        offboard = self._connected().offboard
        await command_until(lambda: self._call("stop offboard", offboard.stop()), lambda: self._in(FlightMode.HOLD),
                            Retry())

    async def hold(self) -> None:
        action = self._connected().action
        await command_until(lambda: self._call("hold", action.hold()), lambda: self._in(FlightMode.HOLD), Retry())

    async def land(self) -> None:
        action = self._connected().action
        await command_until(lambda: self._call("land", action.land()), lambda: self._in(FlightMode.LAND), Retry())

    def emergency_halt(self) -> Future[bool]:
        """Zero velocity, then Hold, from any thread, without the event loop (the watchdog):
        ``halt.py``, on a vehicle in offboard only; done when PX4 answers the Hold."""
        answer, zero = emergency_halt(self._id, self._link, self.telemetry(), self._setpoint)
        if zero is not None:
            self._setpoint = zero
        return answer

    # --- helpers -------------------------------------------------------------------------

    def _in(self, mode: FlightMode) -> bool:
        return self.telemetry().mode is mode

    def _connected(self) -> MavsdkLink:
        if self._link is None:
            raise ConnectError(self._id, f"{self.url}: not connected")
        return self._link

    async def _bounded(self, call: Any) -> Any:
        """``call`` within the command timeout; the time an answer took is the link meter's."""
        loop = asyncio.get_running_loop()
        sent = loop.time()
        try:
            answer = await asyncio.wait_for(call, self.command_timeout_s)
        except TimeoutError as exc:
            raise CommandTimeout(self._id, f"no answer within {self.command_timeout_s:g} s") from exc
        self.cache.round_trips_s.append(loop.time() - sent)
        return answer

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

