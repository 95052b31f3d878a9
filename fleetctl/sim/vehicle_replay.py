"""A vehicle model's velocity for a recorded command sequence, as the World would fly it.

The commands are held from each command time to the next (fleetctl sends one a tick); the model
is stepped at ``dt_s`` from the first command on, starting at the velocity ``v0`` with its
integrals empty, and its velocity is read at the times asked (linear between steps). Used by
``python -m bench px4-model`` (model against PX4 SITL) and by the identification of a vehicle
from a flight log (``fleetctl/analysis/vehicle_fit.py``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from fleetctl.sim.px4_vehicle import Px4Params, Px4Vehicle

__all__ = ["FirstOrder", "Replay", "replay_velocity"]


@dataclass(frozen=True, slots=True)
class FirstOrder:
    """The simulator's first-order law (sim/world.py): ``[sim] velocity_tau_s``, ``max_accel_m_s2``."""

    velocity_tau_s: float = 0.3
    max_accel_m_s2: float = 4.0


@dataclass(frozen=True)
class Replay:
    """A command sequence: (k,) times, (k, 3) NED commands; the velocity is read at ``t_out_s``."""

    t_cmd_s: NDArray[np.float64]
    cmd_ned_m_s: NDArray[np.float64]
    t_out_s: NDArray[np.float64]
    v0_ned_m_s: NDArray[np.float64]
    dt_s: float = 0.01
    acc_ff_ned_m_s2: NDArray[np.float64] | None = None  # (k, 3) acceleration sent with each command (PX4 model only)


def replay_velocity(model: Px4Params | FirstOrder, replay: Replay) -> NDArray[np.float64]:
    """The (len(t_out_s), 3) velocity ``model`` flies for ``replay``'s commands."""
    t0, t1 = float(replay.t_cmd_s[0]), float(max(replay.t_out_s[-1], replay.t_cmd_s[-1]))
    steps = math.ceil((t1 - t0) / replay.dt_s) + 1
    t = t0 + replay.dt_s * np.arange(steps)
    index = np.clip(np.searchsorted(replay.t_cmd_s, t, side="right") - 1, 0, len(replay.t_cmd_s) - 1)
    targets = replay.cmd_ned_m_s[index]
    ff = None if replay.acc_ff_ned_m_s2 is None else replay.acc_ff_ned_m_s2[index]
    vel = np.empty((steps, 3))
    v = np.array(replay.v0_ned_m_s, float).reshape(1, 3)
    px4 = Px4Vehicle(model, 1) if isinstance(model, Px4Params) else None
    if px4 is not None:
        px4.reset(np.array([True]), v)
    for k in range(steps):
        vel[k] = v[0]
        if px4 is not None:
            v = px4.step(v, targets[k : k + 1], replay.dt_s, None if ff is None else ff[k : k + 1])
        else:
            v = v + _first_order_change(model, v, targets[k : k + 1], replay.dt_s)  # type: ignore[arg-type]
    return np.column_stack([np.interp(replay.t_out_s, t, vel[:, j]) for j in range(3)])


def _first_order_change(model: FirstOrder, v: NDArray[np.float64], target: NDArray[np.float64],
                        dt: float) -> NDArray[np.float64]:
    dv = (1.0 - math.exp(-dt / model.velocity_tau_s)) * (target - v)
    max_dv = model.max_accel_m_s2 * dt
    h = float(np.hypot(dv[0, 0], dv[0, 1]))
    if h > max_dv:
        dv[0, :2] *= max_dv / h
    dv[0, 2] = min(max(dv[0, 2], -max_dv), max_dv)
    return dv
