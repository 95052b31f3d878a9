"""Fleet actions: one command fanned out to every vehicle, a result per vehicle, errors included.

Written against the :class:`~fleetctl.vehicle.Vehicle` protocol only, so every backend
shares them (skybrush-server's fleet commands do the same, model/uav.py). One rule for partial
failure, pinned by tests:

- :func:`arm_all`: if any vehicle fails to arm, every vehicle that did arm is disarmed again;
  each of those results says which vehicle failed and why.
- :func:`start_offboard_all`: each vehicle first gets a zero-velocity setpoint at its current
  heading (PX4 refuses offboard without a setpoint stream), then offboard is started; if any
  vehicle fails, every vehicle is sent to Hold, again with the reason.
- :func:`hold_all`, :func:`land_all`, :func:`disarm_all`, :func:`stop_offboard_all`: no undo,
  a result per vehicle.

Every per-vehicle call is bounded by ``timeout_s`` (a :class:`CommandTimeout` if it runs out).
"""

from __future__ import annotations

import asyncio
import math
from collections.abc import Awaitable, Callable, Sequence
from dataclasses import dataclass

from fleetctl.vehicle import CommandTimeout, Vehicle, VehicleError

__all__ = [
    "FleetResult",
    "VehicleResult",
    "arm_all",
    "disarm_all",
    "hold_all",
    "land_all",
    "start_offboard_all",
    "stop_offboard_all",
]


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

    @property
    def ok(self) -> bool:
        return all(r.ok for r in self.results)

    @property
    def failed(self) -> tuple[VehicleResult, ...]:
        return tuple(r for r in self.results if not r.ok)

    def summary(self) -> str:
        """One line per vehicle, for the screen and the flight log."""
        return "\n".join(r.text for r in self.results)


async def _each(
    vehicles: Sequence[Vehicle],
    action: str,
    call: Callable[[Vehicle], Awaitable[None]],
    timeout_s: float,
) -> list[VehicleResult]:
    async def one(v: Vehicle) -> VehicleResult:
        try:
            await asyncio.wait_for(call(v), timeout_s)
        except TimeoutError:
            error = CommandTimeout(v.id, f"{action}: no result within {timeout_s:g} s")
            return VehicleResult(v.id, action, False, error)
        except VehicleError as exc:
            return VehicleResult(v.id, action, False, exc)
        return VehicleResult(v.id, action, True)

    return list(await asyncio.gather(*(one(v) for v in vehicles)))


def _blame(failed: Sequence[VehicleResult]) -> str:
    return "; ".join(f"{r.vehicle_id}: {r.error.reason if r.error else '?'}" for r in failed)


async def arm_all(vehicles: Sequence[Vehicle], timeout_s: float = 90.0) -> FleetResult:
    """Arm every vehicle; if one fails, disarm the ones that armed (see module docstring)."""
    results = await _each(vehicles, "arm", lambda v: v.arm(), timeout_s)
    failed = [r for r in results if not r.ok]
    if not failed:
        return FleetResult("arm", tuple(results))
    why = f"{', '.join(r.vehicle_id for r in failed)} failed to arm ({_blame(failed)})"
    armed = [v for v, r in zip(vehicles, results, strict=True) if r.ok]
    undo = {r.vehicle_id: r for r in await _each(armed, "disarm", lambda v: v.disarm(), 10.0)}
    out = []
    for r in results:
        if r.ok:
            u = undo[r.vehicle_id]
            note = f"disarmed because {why}" if u.ok else f"disarm FAILED ({_blame([u])}) after {why}"
            out.append(VehicleResult(r.vehicle_id, "arm", True, None, note))
        else:
            out.append(r)
    return FleetResult("arm", tuple(out))


async def start_offboard_all(vehicles: Sequence[Vehicle], timeout_s: float = 10.0) -> FleetResult:
    """Zero setpoint then offboard for every vehicle; if one fails, Hold for all."""

    async def start(v: Vehicle) -> None:
        heading = v.telemetry().heading_deg
        await v.set_velocity_ned(0.0, 0.0, 0.0, heading if math.isfinite(heading) else 0.0)
        await v.start_offboard()

    results = await _each(vehicles, "start offboard", start, timeout_s)
    failed = [r for r in results if not r.ok]
    if not failed:
        return FleetResult("start offboard", tuple(results))
    why = f"{', '.join(r.vehicle_id for r in failed)} did not enter offboard ({_blame(failed)})"
    held = {r.vehicle_id: r for r in await _each(vehicles, "hold", lambda v: v.hold(), 10.0)}
    out = []
    for r in results:
        h = held[r.vehicle_id]
        note = f"Hold because {why}" if h.ok else f"Hold FAILED ({_blame([h])}) after {why}"
        out.append(VehicleResult(r.vehicle_id, r.action, r.ok, r.error, note))
    return FleetResult("start offboard", tuple(out))


async def hold_all(vehicles: Sequence[Vehicle], timeout_s: float = 10.0) -> FleetResult:
    return FleetResult("hold", tuple(await _each(vehicles, "hold", lambda v: v.hold(), timeout_s)))


async def land_all(vehicles: Sequence[Vehicle], timeout_s: float = 10.0) -> FleetResult:
    return FleetResult("land", tuple(await _each(vehicles, "land", lambda v: v.land(), timeout_s)))


async def disarm_all(vehicles: Sequence[Vehicle], timeout_s: float = 10.0) -> FleetResult:
    results = await _each(vehicles, "disarm", lambda v: v.disarm(), timeout_s)
    return FleetResult("disarm", tuple(results))


async def stop_offboard_all(vehicles: Sequence[Vehicle], timeout_s: float = 10.0) -> FleetResult:
    results = await _each(vehicles, "stop offboard", lambda v: v.stop_offboard(), timeout_s)
    return FleetResult("stop offboard", tuple(results))
