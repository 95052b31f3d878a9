"""PX4 parameters through mavsdk's param plugin (``mavsdk.asyncio.plugins.param.ParamAsync``, mavsdk >= 4).

The plugin has one getter and one setter per type (``get_param_int`` / ``get_param_float``,
``set_param_int`` / ``set_param_float``) and answers ``ParamResult.WRONG_TYPE`` when the type does
not match the parameter's (INT32 or REAL32 in PX4): each call here tries the type its value
suggests, then the other. A set returns once PX4 answered the PARAM_SET with the PARAM_VALUE now
in force (MAVSDK resends until then, or gives up with TIMEOUT). PX4 saves a set parameter itself.
"""

from __future__ import annotations

from collections.abc import Awaitable, Callable
from typing import Any

from mavsdk.asyncio.plugins.param import ParamAsync, ParamError

from fleetctl.drivers.mavsdk.errors import translate

__all__ = ["get_param", "set_param"]

Bounded = Callable[[Awaitable[Any]], Awaitable[Any]]  # a call under the vehicle's command timeout


def _wrong_type(exc: ParamError) -> bool:
    return getattr(exc.result, "name", "") == "WRONG_TYPE"


async def get_param(param: ParamAsync, vehicle_id: str, name: str, bounded: Bounded) -> int | float:
    """A parameter by name: an int for INT32 parameters, a float for REAL32 ones."""
    try:
        return int(await bounded(param.get_param_int(name)))
    except ParamError as exc:
        if not _wrong_type(exc):
            raise translate(vehicle_id, f"get parameter {name}", exc) from exc
    try:
        return float(await bounded(param.get_param_float(name)))
    except ParamError as exc:
        raise translate(vehicle_id, f"get parameter {name}", exc) from exc


async def set_param(param: ParamAsync, vehicle_id: str, name: str, value: int | float, bounded: Bounded) -> None:
    """Set ``name`` to ``value``: as INT32 for an int (or a whole float PX4 holds as INT32), else REAL32."""
    whole = isinstance(value, int) or float(value).is_integer()
    attempts: list[tuple[Callable[[str, Any], Awaitable[Any]], int | float]] = [
        (param.set_param_float, float(value)),
    ]
    if whole:
        attempts.insert(0 if isinstance(value, int) else 1, (param.set_param_int, int(value)))
    for k, (setter, typed) in enumerate(attempts):
        try:
            await bounded(setter(name, typed))
            return
        except ParamError as exc:
            if not _wrong_type(exc) or k == len(attempts) - 1:
                raise translate(vehicle_id, f"set parameter {name} to {value:g}", exc) from exc
