"""How closely the vehicles followed their velocity setpoints: a first-order lag fitted per vehicle.

Over the mission's consecutive ticks that sent a vehicle a command, its horizontal velocity is
fitted to the exact discretisation of ``dv/dt = (cmd - v) / tau`` over a tick of ``dt``:

    v[k+1] - v[k] = a (cmd[k] - v[k]),   a = 1 - exp(-dt / tau)

(least squares on both axes; the velocity is what the vehicle reported). The simulator's vehicles
follow exactly this law with ``[sim] velocity_tau_s`` (``sim/world.py``); PX4's velocity control
is not first order, and its ``tau`` is the one that fits best. A ``tau`` far above the
simulator's says that the laws, tuned in the simulator, drive a slower vehicle in the field.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from fleetctl.analysis.arrays import as_float
from fleetctl.flightlog import FlightLog

__all__ = ["MIN_SAMPLES", "VelocityResponse", "velocity_response"]

MIN_SAMPLES = 40  # tick pairs a vehicle needs for a fit (2 s at 20 Hz)


@dataclass(frozen=True)
class VelocityResponse:
    """Per vehicle, in the log's order (NaN: too few commanded ticks, or no lag fits)."""

    tau_s: NDArray[np.float64]  # the first-order time constant that fits best
    gap_rms_m_s: NDArray[np.float64]  # |command - velocity|, horizontal, RMS over the commanded ticks


def velocity_response(log: FlightLog) -> VelocityResponse | None:
    """The fit over the mission's ticks; None when the log has fewer than two of them."""
    ticks = [t for t in log.ticks if t.get("phase") == "mission"]
    if len(ticks) < 2:
        return None
    t = np.array([x["t"] for x in ticks], float)
    dt = float(np.median(np.diff(t)))
    consecutive = np.abs(np.diff(t) - dt) <= 0.5 * dt  # pair k, k + 1 (no missed tick between)
    n = len(ticks[0]["vehicles"])
    tau, gap = np.full(n, math.nan), np.full(n, math.nan)
    for i in range(n):
        vel = np.array([[as_float(x["vehicles"][i]["vn"]), as_float(x["vehicles"][i]["ve"])] for x in ticks])
        cmd = np.array([_command(x["vehicles"][i].get("cmd")) for x in ticks])
        ok = np.isfinite(cmd).all(axis=1) & np.isfinite(vel).all(axis=1)
        if ok.any():
            gap[i] = float(np.sqrt(np.mean(np.sum((cmd[ok] - vel[ok]) ** 2, axis=1))))
        pair = consecutive & ok[:-1] & np.isfinite(vel[1:]).all(axis=1)
        if pair.sum() < MIN_SAMPLES:
            continue
        x = (cmd[:-1] - vel[:-1])[pair].ravel()
        y = (vel[1:] - vel[:-1])[pair].ravel()
        a = float(x @ y / (x @ x)) if x @ x > 0 else math.nan
        if 0.0 < a < 1.0:
            tau[i] = -dt / math.log(1.0 - a)
    return VelocityResponse(tau, gap)


def _command(cmd: dict[str, float] | None) -> tuple[float, float]:
    return (math.nan, math.nan) if not cmd else (as_float(cmd.get("vn")), as_float(cmd.get("ve")))
