"""What ``fleetctl params apply -c FLEET.toml [--yes]`` does (``commands/params.py``): set the
``[preflight]`` profile and PX4's fence on every vehicle.

For each vehicle of the fleet file and each parameter the profile checks
(:func:`~fleetctl.preflight.params.profiled`), the value PX4 holds now and the one the profile
expects (:func:`~fleetctl.preflight.params.expected`: the same rule preflight judges by, so a vehicle
passes those checks afterwards) are shown as a table, old -> new; so is PX4's own fence,
``GF_MAX_HOR_DIST``, ``GF_MAX_VER_DIST`` and ``GF_ACTION``, from ``[safety]`` and where each vehicle
stands now, its home (:func:`plan_fence_changes`, ``config/px4_fence.py``). After a typed confirmation (or
``--yes``; with neither and no terminal to ask on, nothing is changed) each change is sent
(``Vehicle.set_param``: PX4 answers PARAM_SET with PARAM_VALUE, and saves it) and read back.

Exit code: 0 when every change was acknowledged and read back (or none was needed), 1 otherwise
(a vehicle that did not connect, a parameter that could not be read, set or read back, an armed
vehicle, which is left alone, or no confirmation).
"""

from __future__ import annotations

import asyncio
import math
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, replace

from rich.console import Console
from rich.table import Table
from rich.text import Text

from fleetctl.config import FleetConfig, PreflightConfig
from fleetctl.config.px4_fence import FENCE_ACTION_OF, FenceBand, GfAction, Px4FenceBands
from fleetctl.preflight.fence_checks import vehicle_fence_bands
from fleetctl.preflight.listening import read_params
from fleetctl.preflight.params import FENCE_PARAMS, VALUE_NAMES, expected, profiled
from fleetctl.vehicle import ConnectError, Vehicle, VehicleError

__all__ = [
    "Change", "apply_profile", "params_apply", "plan_changes", "plan_fence_changes",
    "render_changes",
]


@dataclass(frozen=True)
class Change:
    """One vehicle's parameter: ``old`` its value (or why it could not be read), ``new`` the profile's
    (None: nothing to set); after applying, ``result`` says what happened and ``ok`` whether it worked."""

    vehicle: str
    name: str
    old: int | float | str
    new: int | float | None
    result: str = ""
    ok: bool = True

    @property
    def needed(self) -> bool:
        return self.new is not None


def plan_changes(
    vehicle_id: str, values: Mapping[str, int | float | str], pf: PreflightConfig, armed: bool = False
) -> list[Change]:
    """What the profile changes on one vehicle whose parameters read ``values``."""
    out = []
    for name in profiled(pf):
        old = values.get(name, "not read")
        if isinstance(old, str):
            out.append(Change(vehicle_id, name, old, None, f"cannot read it: {old}", ok=False))
            continue
        new = expected(name, old, pf)
        if new == old:
            out.append(Change(vehicle_id, name, old, None, "as the profile expects"))
        elif armed:
            out.append(Change(vehicle_id, name, old, new, "armed: not changed (land and disarm first)", ok=False))
        else:
            out.append(Change(vehicle_id, name, old, new))
    return out


def plan_fence_changes(
    vehicle_id: str,
    values: Mapping[str, int | float | str],
    fence: Px4FenceBands | None,
    action: GfAction,
    armed: bool = False,
) -> list[Change]:
    """What ``[safety]`` changes of PX4's fence on one vehicle: a distance outside the band preflight
    accepts is set to the band's ``apply`` (``config/px4_fence.py``; ``fence`` None: the vehicle has
    no position, so its home and its horizontal fence are unknown), GF_ACTION to ``action``."""
    bands: dict[str, FenceBand | None] = {
        "GF_MAX_HOR_DIST": fence.horizontal if fence else None,
        "GF_MAX_VER_DIST": fence.vertical if fence else None,
    }
    out = []
    for name in FENCE_PARAMS:
        old = values.get(name, "not read")
        band = bands.get(name)
        if isinstance(old, str):
            out.append(Change(vehicle_id, name, old, None, f"cannot read it: {old}", ok=False))
            continue
        if name == "GF_ACTION":
            new: int | float | None = None if int(old) == action else int(action)
        elif band is None:
            out.append(Change(vehicle_id, name, old, None, "no valid position: its home is unknown", ok=False))
            continue
        else:
            new = None if band.low <= old <= band.high else band.apply
        if new is None:
            out.append(Change(vehicle_id, name, old, None, "as [safety] asks"))
        elif armed:
            out.append(Change(vehicle_id, name, old, new, "armed: not changed (land and disarm first)", ok=False))
        else:
            out.append(Change(vehicle_id, name, old, new))
    return out


async def apply_profile(vehicles: Sequence[Vehicle], changes: Sequence[Change]) -> list[Change]:
    """Set every needed change (each vehicle's in turn, the vehicles at once) and read it back."""
    by_id = {v.id: v for v in vehicles}

    async def one(change: Change) -> Change:
        if not change.needed or not change.ok:
            return change
        assert change.new is not None
        vehicle = by_id[change.vehicle]
        try:
            await vehicle.set_param(change.name, change.new)
            back = await vehicle.get_param(change.name)
        except VehicleError as exc:
            return replace(change, result=f"not set: {exc.reason}", ok=False)
        if not math.isclose(float(back), float(change.new), rel_tol=1e-6, abs_tol=1e-6):
            return replace(change, result=f"acknowledged, but reads back {_value(change.name, back)}", ok=False)
        return replace(change, result="set, read back")

    async def vehicle_changes(vid: str) -> list[Change]:
        return [await one(c) for c in changes if c.vehicle == vid]

    done = await asyncio.gather(*(vehicle_changes(v.id) for v in vehicles))
    return [c for per_vehicle in done for c in per_vehicle]


def render_changes(changes: Sequence[Change], title: str) -> Table:
    table = Table(title=Text(title))
    for column in ("vehicle", "parameter", "old", "new", "result"):
        table.add_column(column, no_wrap=column != "result", overflow="fold")
    for c in changes:
        old = "?" if isinstance(c.old, str) else _value(c.name, c.old)
        new = "(unchanged)" if c.new is None else _value(c.name, c.new)
        style = "bold red" if not c.ok else "green" if c.result == "set, read back" else ""
        table.add_row(c.vehicle, c.name, Text(old), Text(new), Text(c.result or "to set", style=style))
    return table


async def params_apply(
    config: FleetConfig,
    confirm: Callable[[list[Change]], bool],
    console: Console,
    *,
    now: Callable[[], float] = time.monotonic,
    timeout_s: float | None = None,
) -> int:
    """Connect the fleet, show the plan, ``confirm(needed changes)`` unless none is needed, apply, show."""
    from fleetctl.drivers.mavsdk.connect import connect_fleet  # preflight's other way in to the backend

    pf = config.preflight
    try:
        vehicles = await connect_fleet(config, now, timeout_s=timeout_s)
    except ConnectError as exc:
        console.print(f"fleetctl: params apply: {exc}; nothing changed", markup=False)
        return 1
    try:
        values = await asyncio.gather(*(read_params(v, profiled(pf) + FENCE_PARAMS) for v in vehicles))
        fences = vehicle_fence_bands(config, {v.id: v.telemetry() for v in vehicles})  # homes: where they stand
        action = FENCE_ACTION_OF[config.safety.px4_fence_action]
        changes: list[Change] = []
        for v, vals in zip(vehicles, values, strict=True):
            armed = v.telemetry().armed
            changes += plan_changes(v.id, vals, pf, armed) + plan_fence_changes(v.id, vals, fences[v.id], action, armed)
        title = f"fleetctl params apply: the [preflight] profile and PX4's fence from [safety] of {config.source}"
        console.print(render_changes(changes, title))
        needed = [c for c in changes if c.needed and c.ok]
        failed = any(not c.ok for c in changes)
        if not needed:
            console.print("nothing to set" + ("" if failed else ": every vehicle has the profile"), markup=False)
            return 1 if failed else 0
        if not confirm(needed):
            console.print("nothing changed", markup=False)
            return 1
        changes = await apply_profile(vehicles, changes)
        console.print(render_changes(changes, "fleetctl params apply: done"))
        return 1 if any(not c.ok for c in changes) else 0
    finally:
        await asyncio.gather(*(v.close() for v in vehicles), return_exceptions=True)


def _value(name: str, value: int | float | str) -> str:
    if isinstance(value, str):
        return value
    if name in VALUE_NAMES:
        return f"{int(value)} {VALUE_NAMES[name].get(int(value), '(unknown value)')}"
    if name.startswith("GF_MAX_"):
        return f"{value:g} m"
    return f"{value:g} s" if name == "COM_OF_LOSS_T" else f"{value:g}"
