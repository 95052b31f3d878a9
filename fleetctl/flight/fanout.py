"""Fleet actions: one command fanned out to every vehicle at once, a result per vehicle.

Written against the :class:`~fleetctl.vehicle.Vehicle` protocol only, so every backend shares
them (skybrush-server's fleet commands do the same, model/uav.py), and the mission flies exactly
these. One rule per action for partial failure:

- :func:`arm_all`: if any vehicle fails to arm, every vehicle that did arm is disarmed again;
  each of those results says which vehicle failed and why.
- :func:`start_offboard_all`: zero-velocity setpoints at each vehicle's heading stream for
  :data:`OFFBOARD_STREAM_S` at 20 Hz, then offboard is started; a vehicle whose switch PX4 refused
  or whose switch went unanswered gets another stretch of the stream and another try,
  :data:`OFFBOARD_TRIES` in all (a field link loses and reorders datagrams: one lost setpoint, or
  one overtaken by the mode command, and PX4 refuses). PX4 v1.15 takes Offboard only while a
  setpoint came within ``COM_OF_LOSS_T`` as its last health check saw it (commander's
  ``offboardCheck.cpp``), and it runs those checks every 100 ms (``Commander::run``, "Run arming
  checks @ 10Hz"): the first setpoint must arrive a check before the mode command does. Through a
  link of delay d +- j the command trails the first setpoint by the stream's 0.3 s less up to 2j;
  at 50 +- 20 ms that leaves 0.16 s beyond the check, three setpoints lost in a row (docs/radio.md).
  If a vehicle still fails, every vehicle is sent to Hold (in the air that
  stops it where it is), and every vehicle still on the ground is then disarmed (no spinning
  propellers left beside the operator).
- :func:`connect_all`, :func:`hold_all`, :func:`land_all`, :func:`disarm_all`,
  :func:`close_all`: no undo, a result per vehicle.

Timeouts belong to the driver: a backend bounds each of its commands (``MavsdkVehicle.arm`` waits
up to ``ready_timeout_s`` for PX4's readiness and retries a denied first arm), so a fan-out adds
no bound of its own unless a caller asks for one with ``timeout_s``.
"""

from __future__ import annotations

import asyncio
import math
from collections.abc import Awaitable, Callable, Sequence
from dataclasses import dataclass

from fleetctl.clock import Clock
from fleetctl.vehicle import CommandRejected, CommandTimeout, Vehicle, VehicleError

__all__ = [
    "FleetResult",
    "VehicleResult",
    "arm_all",
    "close_all",
    "connect_all",
    "disarm_all",
    "fan_out",
    "hold_all",
    "land_all",
    "start_offboard_all",
    "stream_zero_setpoints",
]

OFFBOARD_STREAM_S = 0.3  # of setpoints before each switch: six at 20 Hz, and several of PX4's health checks
OFFBOARD_TRIES = 3
STREAM_PERIOD_S = 0.05  # 20 Hz, the loop's rate


@dataclass(frozen=True, slots=True)
class VehicleResult:
    """The outcome of a fleet action for one vehicle."""

    vehicle_id: str
    action: str
    ok: bool
    error: VehicleError | None = None  # why it failed
    undone: str = ""  # what was done to this vehicle because another one failed, and why

    @property
    def text(self) -> str:
        if not self.ok:
            return f"{self.vehicle_id}: {self.action} failed: {self.error.reason if self.error else ''}"
        if self.undone:
            return f"{self.vehicle_id}: {self.action} ok, then {self.undone}"
        return f"{self.vehicle_id}: {self.action} ok"


@dataclass(frozen=True, slots=True)
class FleetResult:
    """A result per vehicle, in fleet order; ``ok`` only if every vehicle succeeded."""

    action: str
    results: tuple[VehicleResult, ...]
    consequence: str = ""  # what the rule did to the fleet after a failure

    @property
    def ok(self) -> bool:
        return all(r.ok for r in self.results)

    @property
    def failed(self) -> tuple[VehicleResult, ...]:
        return tuple(r for r in self.results if not r.ok)

    def blame(self) -> str:
        """Which vehicles failed and why, in one line."""
        return "; ".join(f"{r.vehicle_id}: {r.error.reason if r.error else '?'}" for r in self.failed)

    def summary(self) -> str:
        """One line per vehicle, for the screen and the flight log."""
        return "\n".join(r.text for r in self.results)


async def fan_out(
    vehicles: Sequence[Vehicle],
    action: str,
    call: Callable[[Vehicle], Awaitable[None]],
    timeout_s: float | None = None,
) -> FleetResult:
    """``call`` on every vehicle at once; an error (any ``Exception``) becomes that vehicle's result."""

    async def one(v: Vehicle) -> VehicleResult:
        try:
            if timeout_s is None:
                await call(v)
            else:
                await asyncio.wait_for(call(v), timeout_s)
        except TimeoutError:
            error = CommandTimeout(v.id, f"{action}: no result within {timeout_s:g} s")
            return VehicleResult(v.id, action, False, error)
        except VehicleError as exc:
            return VehicleResult(v.id, action, False, exc)
        except Exception as exc:  # a backend's bug must not stop the others' Hold or Land
            return VehicleResult(v.id, action, False, VehicleError(v.id, f"{type(exc).__name__}: {exc}"))
        return VehicleResult(v.id, action, True)

    return FleetResult(action, tuple(await asyncio.gather(*(one(v) for v in vehicles))))


async def arm_all(vehicles: Sequence[Vehicle], timeout_s: float | None = None) -> FleetResult:
    """Arm every vehicle; if one fails, disarm the ones that armed (see module docstring)."""
    armed = await fan_out(vehicles, "arm", lambda v: v.arm(), timeout_s)
    if armed.ok:
        return armed
    why = f"{', '.join(r.vehicle_id for r in armed.failed)} failed to arm ({armed.blame()})"
    ok = [v for v, r in zip(vehicles, armed.results, strict=True) if r.ok]
    undo = {r.vehicle_id: r for r in (await disarm_all(ok)).results}
    out = []
    for r in armed.results:
        if r.ok:
            u = undo[r.vehicle_id]
            note = f"disarmed because {why}" if u.ok else f"disarm FAILED ({u.text}) after {why}"
            r = VehicleResult(r.vehicle_id, r.action, True, None, note)
        out.append(r)
    return FleetResult("arm", tuple(out), "every vehicle disarmed")


async def stream_zero_setpoints(vehicles: Sequence[Vehicle], clock: Clock, duration_s: float) -> None:
    """Zero-velocity setpoints at each vehicle's heading, every :data:`STREAM_PERIOD_S` for ``duration_s``."""
    end = clock.now() + duration_s
    while True:
        for v in vehicles:
            heading = v.telemetry().heading_deg
            await v.set_velocity_ned(0.0, 0.0, 0.0, heading if math.isfinite(heading) else 0.0)
        if clock.now() >= end - 1e-9:
            return
        await clock.sleep_until(clock.now() + STREAM_PERIOD_S)


async def start_offboard_all(vehicles: Sequence[Vehicle], clock: Clock, timeout_s: float | None = None) -> FleetResult:
    """The setpoint stream, then offboard for every vehicle, a refused one tried again after more
    of the stream; if one still fails, Hold for all, and those on the ground disarmed."""
    results: dict[str, VehicleResult] = {}
    pending = list(vehicles)
    for _ in range(OFFBOARD_TRIES):
        await stream_zero_setpoints(pending, clock, OFFBOARD_STREAM_S)
        tried = await fan_out(pending, "start offboard", lambda v: v.start_offboard(), timeout_s)
        results.update((r.vehicle_id, r) for r in tried.results)
        refused = {r.vehicle_id for r in tried.failed if isinstance(r.error, CommandRejected | CommandTimeout)}
        pending = [v for v in pending if v.id in refused]
        if not pending:
            break
    started = FleetResult("start offboard", tuple(results[v.id] for v in vehicles))
    if started.ok:
        return started
    why = f"{', '.join(r.vehicle_id for r in started.failed)} did not enter offboard ({started.blame()})"
    held = {r.vehicle_id: r for r in (await hold_all(vehicles)).results}
    grounded = [v for v in vehicles if not v.telemetry().in_air]
    disarmed = {r.vehicle_id: r for r in (await disarm_all(grounded)).results}
    out = []
    for r in started.results:
        h = held[r.vehicle_id]
        note = f"Hold because {why}" if h.ok else f"Hold FAILED ({h.text}) after {why}"
        if (d := disarmed.get(r.vehicle_id)) is not None:
            note += ", then disarmed on the ground" if d.ok else f", then disarm FAILED ({d.text})"
        out.append(VehicleResult(r.vehicle_id, r.action, r.ok, r.error, note))
    return FleetResult("start offboard", tuple(out), "every vehicle to Hold, those on the ground disarmed")


async def connect_all(vehicles: Sequence[Vehicle], timeout_s: float) -> FleetResult:
    """Connect every vehicle; ``timeout_s`` is the driver's wait for valid telemetry."""
    return await fan_out(vehicles, "connect", lambda v: v.connect(timeout_s))


async def hold_all(vehicles: Sequence[Vehicle], timeout_s: float | None = None) -> FleetResult:
    return await fan_out(vehicles, "hold", lambda v: v.hold(), timeout_s)


async def land_all(vehicles: Sequence[Vehicle], timeout_s: float | None = None) -> FleetResult:
    return await fan_out(vehicles, "land", lambda v: v.land(), timeout_s)


async def disarm_all(vehicles: Sequence[Vehicle], timeout_s: float | None = None) -> FleetResult:
    return await fan_out(vehicles, "disarm", lambda v: v.disarm(), timeout_s)


async def close_all(vehicles: Sequence[Vehicle]) -> FleetResult:
    return await fan_out(vehicles, "close", lambda v: v.close())
