"""Identify each vehicle of a flight as the simulator's PX4 vehicle: fit its parameters to the log.

For each vehicle, the longest run of consecutive ticks that sent it a command (the flight log's
``cmd``, docs/flight-log.md) is replayed through ``fleetctl/sim/px4_vehicle.py`` (the commands
held from tick to tick, ``fleetctl/sim/vehicle_replay.py``), and the parameters that shape its
horizontal response are fitted by least squares to the velocity the vehicle reported at each
tick: the velocity loop's P and I gains (``MPC_XY_VEL_P_ACC``, ``MPC_XY_VEL_I_ACC``), the drag per
kilogram (``SIH_KDV`` with ``SIH_MASS`` 1) and the attitude lag. The others keep the starting
preset's values (``px4-sih``: PX4 v1.15.4's defaults as its SITL reports them). The fit's quality
is the RMS of |v_log - v_model| (horizontal) over those ticks, beside that of the preset it started
from. :func:`sim_section` writes the fleet's fit as a ``[sim]`` section of a fleet file.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np
from numpy.typing import NDArray
from scipy.optimize import least_squares

from fleetctl.analysis.arrays import as_float
from fleetctl.flightlog import FlightLog
from fleetctl.sim.px4_vehicle import PRESETS, Px4Params, SimVehicle
from fleetctl.sim.vehicle_replay import Replay, replay_velocity

__all__ = [
    "FITTED", "FIT_COLUMNS", "FIT_LEGEND", "MIN_TICKS", "VehicleFit", "fit_flight", "fit_rows", "fit_vehicle",
    "sim_section",
]

FITTED = ("mpc_xy_vel_p_acc", "mpc_xy_vel_i_acc", "sih_kdv", "attitude_tau_s")
BOUNDS = {"mpc_xy_vel_p_acc": (0.3, 10.0), "mpc_xy_vel_i_acc": (0.01, 5.0), "sih_kdv": (0.001, 5.0),
          "attitude_tau_s": (0.02, 1.0)}
MIN_TICKS = 100  # 5 s at 20 Hz
FIT_DT_S = 0.02  # the replay's step: PX4's velocity loop runs at 50-100 Hz


@dataclass(frozen=True)
class VehicleFit:
    vehicle_id: str
    params: Px4Params
    rms_m_s: float  # horizontal |v_log - v_model| RMS with the fitted parameters
    start_rms_m_s: float  # ... with the preset the fit started from
    ticks: int
    duration_s: float


@dataclass(frozen=True)
class _Run:
    t: NDArray[np.float64]
    cmd: NDArray[np.float64]
    vel: NDArray[np.float64]


def fit_vehicle(vehicle_id: str, run: _Run, start: Px4Params) -> VehicleFit:
    """The fit of one vehicle's run of commanded ticks, from the parameters ``start``."""
    replay = Replay(run.t, run.cmd, run.t, run.vel[0], dt_s=FIT_DT_S)

    def params_of(x: NDArray[np.float64]) -> Px4Params:
        return replace(start, **{k: float(math.exp(v)) for k, v in zip(FITTED, x, strict=True)})

    def residual(x: NDArray[np.float64]) -> NDArray[np.float64]:
        return (replay_velocity(params_of(x), replay)[:, :2] - run.vel[:, :2]).ravel()

    lo = np.log([BOUNDS[k][0] for k in FITTED])
    hi = np.log([BOUNDS[k][1] for k in FITTED])
    x0 = np.clip(np.log([getattr(start, k) for k in FITTED]), lo + 1e-9, hi - 1e-9)
    result = least_squares(residual, x0, bounds=(lo, hi), diff_step=0.02, xtol=1e-4, ftol=1e-5, max_nfev=60)
    n = len(run.t)
    return VehicleFit(vehicle_id, params_of(result.x), _rms(result.fun, n), _rms(residual(x0), n), n,
                      float(run.t[-1] - run.t[0]))


def _rms(residual: NDArray[np.float64], ticks: int) -> float:
    return float(math.sqrt(float(residual @ residual) / ticks))


def fit_flight(log: FlightLog, start: Px4Params | None = None, only: tuple[int, ...] = ()) -> list[VehicleFit]:
    """Every vehicle's fit (``only``: those indices), skipping vehicles with fewer than MIN_TICKS commanded ticks."""
    start = start or PRESETS[SimVehicle.PX4_SIH]
    ticks = [x for x in log.ticks if x.get("vehicles")]
    if len(ticks) < 2:
        return []
    ids = [v.get("id", f"v{i}") for i, v in enumerate(ticks[0]["vehicles"])]
    fits = []
    for i, vehicle_id in enumerate(ids):
        if only and i not in only:
            continue
        run = _longest_commanded_run(ticks, i)
        if run is not None and len(run.t) >= MIN_TICKS:
            fits.append(fit_vehicle(vehicle_id, run, start))
    return fits


def _longest_commanded_run(ticks: list[dict], i: int) -> _Run | None:
    """Vehicle ``i``'s longest stretch of consecutive ticks (no tick missed) with a command and a velocity."""
    t = np.array([as_float(x["t"]) for x in ticks])
    dt = float(np.median(np.diff(t)))
    cmd = np.array([_vector(_vehicle(x, i).get("cmd") or {}) for x in ticks])
    vel = np.array([_vector(_vehicle(x, i)) for x in ticks])
    ok = np.isfinite(cmd).all(axis=1) & np.isfinite(vel).all(axis=1)
    continues = ok & np.r_[False, ok[:-1]] & np.r_[False, np.diff(t) <= 1.5 * dt]  # tick k extends k - 1's run
    starts = np.flatnonzero(ok & ~continues)
    if not len(starts):
        return None
    ends = [int(k + np.argmin(np.r_[continues[k + 1 :], False])) + 1 for k in starts]  # one past each run's end
    a, b = max(zip(starts, ends, strict=True), key=lambda run: run[1] - run[0])
    return _Run(t[a:b], cmd[a:b], vel[a:b]) if b - a >= 2 else None


def _vehicle(tick: dict, i: int) -> dict:
    vehicles = tick["vehicles"]
    return vehicles[i] if i < len(vehicles) and vehicles[i] else {}


def _vector(values: dict) -> tuple[float, float, float]:
    return (as_float(values.get("vn")), as_float(values.get("ve")), as_float(values.get("vd")))


# Short, with their units (PX4's own: src/modules/mc_pos_control/multicopter_position_control_gain_params.c,
# "corrective acceleration in m/s^2 per m/s velocity error" and "per m velocity integral"), so that the
# table fits 80 columns; FIT_LEGEND names the [sim] keys below it
FIT_COLUMNS = ("vehicle", "vel P\n1/s", "vel I\n1/s²", "drag\nkg/s", "tilt lag\ns", "fit RMS\nm/s",
               "preset\nRMS m/s", "fitted\ns")
FIT_LEGEND = (
    "vel P, vel I: mpc_xy_vel_p_acc, mpc_xy_vel_i_acc; drag: sih_kdv (N/(m/s), sih_mass 1 kg); tilt lag: "
    "attitude_tau_s; RMS: |logged - modelled velocity|, horizontal, with the fit and with the px4-sih preset"
)


def fit_rows(fits: list[VehicleFit]) -> list[list[str]]:
    """A row of :data:`FIT_COLUMNS` per vehicle: its fitted parameters and how well they fit."""
    return [[f.vehicle_id, *(f"{getattr(f.params, k):.3f}" for k in FITTED), f"{f.rms_m_s:.3f}",
             f"{f.start_rms_m_s:.3f}", f"{f.duration_s:.0f}"] for f in fits]


def sim_section(fits: list[VehicleFit], source: str) -> str:
    """A ``[sim]`` section flying the fleet's median fit, each vehicle's fit in a comment above it."""
    lines = [f"# fitted by fleetctl/analysis/vehicle_fit.py to {source}"]
    for f in fits:  # two lines a vehicle: each within 80 columns for an id of up to 8 characters
        p, i, kdv, tau = (f"{k} {getattr(f.params, k):.3g}" for k in FITTED)
        lines += [f"# {f.vehicle_id}: {p}, {i},", f"#   {kdv}, {tau}; RMS {f.rms_m_s:.3f} m/s over {f.ticks} ticks"]
    lines += ["[sim]", f'vehicle = "{SimVehicle.PX4_SIH}"']
    for k in FITTED:
        lines.append(f"{k} = {float(np.median([getattr(f.params, k) for f in fits])):.4g}")
    return "\n".join(lines) + "\n"
