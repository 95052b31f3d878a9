"""PX4's multicopter as the simulator's vehicle: PX4 v1.15's velocity loop, attitude lag, mass and drag.

An offboard velocity setpoint reaches PX4's ``trajectory_setpoint`` unchanged (position and
acceleration NaN) and the velocity controller of ``mc_pos_control`` turns it into a thrust vector
(PX4-Autopilot v1.15.4, ``src/modules/mc_pos_control/PositionControl/PositionControl.cpp``,
``PositionControl::_velocityControl`` and ``_accelerationControl``). Per vehicle, vectorised:

- the controller's velocity is PX4's estimate, its acceleration the velocity's derivative
  low-passed at ``MPC_VELD_LP`` Hz (``MulticopterPositionControl::set_vehicle_states``; v1.15.4
  has no ``MPC_VEL_LP``: `px4-param show` on its SITL knows no such parameter);
- ``acc_sp = P (v_sp - v) + I - D dv/dt`` per axis (``MPC_XY_VEL_*_ACC``, ``MPC_Z_VEL_*_ACC``);
- the acceleration to a thrust direction ``(-a_n, -a_e, g)`` tilted at most ``MPC_TILTMAX_AIR``
  (``ControlMath::limitTilt``), the collective thrust ``(a_d h/g - h) / cos(tilt)`` with hover
  thrust ``h`` = ``MPC_THR_HOVER``, at least ``MPC_THR_MIN``;
- vertical thrust first, leaving ``MPC_THR_XY_MARG`` for the horizontal, all within ``MPC_THR_MAX``;
- anti-windup as PositionControl does it: the vertical integral stops while the thrust is at a
  limit in the error's direction and stays within +-g; the horizontal integral is fed back the
  acceleration the saturation removed, times ``2 / MPC_XY_VEL_P_ACC`` (tracking anti-windup,
  only while saturated).

The body: the thrust's direction follows the controller's with a first-order lag
(``attitude_tau_s``: the attitude and rate loops), its length with ``thrust_tau_s`` (SIH's motor
constant ``SIH_T_TAU``), hover thrust balances gravity (PX4's hover thrust estimator has
converged), and SIH's linear drag ``SIH_KDV`` N/(m/s) acts on ``SIH_MASS`` kg
(``src/modules/simulation/simulator_sih/sih.cpp``, ``Sih::generate_force_and_torques``).

Where these facts come from: the PX4 source as stored by the project's code search (several
versions of these files; the v1.15.4 tag itself was too large to fetch whole), checked against
the installed v1.15.4 SITL. Its `px4-param show` gives every value of the px4-sih preset, and
`px4-listener` shows the setpoints (bench/px4_model_accel.py). The model is judged against that
SITL by ``python -m bench px4-model`` (docs/sitl.md, "PX4's vehicle in the simulator").
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields, replace
from enum import StrEnum

import numpy as np
from numpy.typing import NDArray

from fleetctl.config import SimConfig

__all__ = ["G", "PRESETS", "Px4Params", "Px4Vehicle", "SimVehicle", "px4_params", "sim_px4_params"]

G = 9.80665  # CONSTANTS_ONE_G


class SimVehicle(StrEnum):
    """``[sim] vehicle``: which law the simulated vehicles follow."""

    FIRST_ORDER = "first-order"  # the velocity a first-order lag of the target (sim/world.py)
    PX4_SIH = "px4-sih"  # PX4's velocity loop on SIH's quadrotor
    PX4_GENERIC = "px4-generic"  # PX4's velocity loop with its defaults on a generic quad, little drag


@dataclass(frozen=True, slots=True)
class Px4Params:
    """PX4's parameters of the velocity loop (PX4's names, lower case) and the body's."""

    mpc_xy_vel_p_acc: float = 1.8
    mpc_xy_vel_i_acc: float = 0.4
    mpc_xy_vel_d_acc: float = 0.2
    mpc_z_vel_p_acc: float = 4.0
    mpc_z_vel_i_acc: float = 2.0
    mpc_z_vel_d_acc: float = 0.0
    mpc_tiltmax_air: float = 45.0  # deg
    mpc_thr_min: float = 0.12
    mpc_thr_max: float = 1.0
    mpc_thr_hover: float = 0.5
    mpc_thr_xy_marg: float = 0.3
    mpc_veld_lp: float = 5.0  # Hz
    attitude_tau_s: float = 1 / 6.5  # 1 / MC_ROLL_P (= MC_PITCH_P): the angle loop's, its rate loop taken as fast
    thrust_tau_s: float = 0.05
    sih_mass: float = 1.0  # kg
    sih_kdv: float = 1.0  # N/(m/s)


# px4-sih: the values PX4 v1.15.4 SITL (sihsim_quadx) reports with `px4-param show` (bench/px4_model.py
# records them); px4-generic: PX4's defaults on a 1.5 kg quad whose drag is a tenth of SIH's per kg.
PRESETS: dict[SimVehicle, Px4Params] = {
    SimVehicle.PX4_SIH: Px4Params(),
    SimVehicle.PX4_GENERIC: Px4Params(sih_mass=1.5, sih_kdv=0.15),
}


def px4_params(vehicle: SimVehicle, overrides: dict[str, float]) -> Px4Params:
    """The preset of ``vehicle`` with the finite values of ``overrides`` (``[sim]`` keys) in its place."""
    names = {f.name for f in fields(Px4Params)}
    given = {k: v for k, v in overrides.items() if k in names and math.isfinite(v)}
    return replace(PRESETS[vehicle], **given)


def sim_px4_params(sim: SimConfig) -> Px4Params | None:
    """The PX4 vehicle ``[sim]`` asks for; None for ``first-order``."""
    vehicle = SimVehicle(sim.vehicle)
    if vehicle is SimVehicle.FIRST_ORDER:
        return None
    return px4_params(vehicle, {f.name: getattr(sim, f.name) for f in fields(Px4Params)})


class Px4Vehicle:
    """The velocity of ``n`` vehicles under PX4's velocity control, one ``step`` at a time."""

    def __init__(self, params: Px4Params, n: int) -> None:
        self.p = params
        self.vel_prev = np.zeros((n, 3))
        self.acc_lp = np.zeros((n, 3))
        self.vel_int = np.zeros((n, 3))
        self.thrust = np.tile([0.0, 0.0, -params.mpc_thr_hover], (n, 1))  # NED, fractions of full thrust
        self.axis = np.tile([0.0, 0.0, -1.0], (n, 1))  # the thrust's direction (minus the body's z axis)
        self.collective = np.full(n, params.mpc_thr_hover)
        self.gain_p = np.array([params.mpc_xy_vel_p_acc] * 2 + [params.mpc_z_vel_p_acc])
        self.gain_i = np.array([params.mpc_xy_vel_i_acc] * 2 + [params.mpc_z_vel_i_acc])
        self.gain_d = np.array([params.mpc_xy_vel_d_acc] * 2 + [params.mpc_z_vel_d_acc])

    def reset(self, mask: NDArray[np.bool_], vel: NDArray[np.float64]) -> None:
        """Vehicles ``mask`` start over (disarmed, on the ground): no integral, hover thrust."""
        self.vel_prev[mask] = vel[mask]
        self.acc_lp[mask] = 0.0
        self.vel_int[mask] = 0.0
        self.thrust[mask] = [0.0, 0.0, -self.p.mpc_thr_hover]
        self.axis[mask] = [0.0, 0.0, -1.0]
        self.collective[mask] = self.p.mpc_thr_hover

    def step(self, vel: NDArray[np.float64], vel_sp: NDArray[np.float64], dt: float,
             acc_ff: NDArray[np.float64] | None = None) -> NDArray[np.float64]:
        """The (n, 3) NED velocity after ``dt`` s of following ``vel_sp`` from ``vel``; ``acc_ff``: a
        trajectory_setpoint acceleration (NaN or None: none), added to the PID's as PositionControl does."""
        self._estimate(vel, dt)
        thr_sp = self._velocity_control(vel_sp, dt, acc_ff)
        self._actuate(thr_sp, dt)
        p = self.p
        acc = self.thrust * (G / p.mpc_thr_hover) - (p.sih_kdv / p.sih_mass) * vel
        acc[:, 2] += G
        return vel + acc * dt

    def _estimate(self, vel: NDArray[np.float64], dt: float) -> None:
        a_d = _lowpass_alpha(self.p.mpc_veld_lp, dt)
        self.acc_lp += a_d * ((vel - self.vel_prev) / dt - self.acc_lp)
        self.vel_prev = vel.copy()

    def _velocity_control(self, vel_sp: NDArray[np.float64], dt: float,
                          acc_ff: NDArray[np.float64] | None) -> NDArray[np.float64]:
        """PositionControl::_velocityControl: the thrust setpoint; updates the integral."""
        p = self.p
        self.vel_int[:, 2] = np.clip(self.vel_int[:, 2], -G, G)
        err = vel_sp - self.vel_prev
        acc_sp = err * self.gain_p + self.vel_int - self.acc_lp * self.gain_d
        if acc_ff is not None:  # ControlMath::addIfNotNanVector3f(_acc_sp, acc_sp_velocity)
            acc_sp = np.where(np.isfinite(acc_ff), acc_ff + acc_sp, acc_sp)
        thr = _acceleration_control(acc_sp, p)
        thr_z = thr[:, 2]
        stop_z = ((thr_z >= -p.mpc_thr_min) & (err[:, 2] >= 0)) | ((thr_z <= -p.mpc_thr_max) & (err[:, 2] <= 0))
        err[:, 2] = np.where(stop_z, 0.0, err[:, 2])
        xy_norm = np.hypot(thr[:, 0], thr[:, 1])
        allocated = np.minimum(xy_norm, p.mpc_thr_xy_marg)
        thr[:, 2] = np.maximum(thr_z, -np.sqrt(p.mpc_thr_max**2 - allocated**2))
        xy_max = np.sqrt(np.maximum(p.mpc_thr_max**2 - thr[:, 2] ** 2, 0.0))
        scale = np.where(xy_norm > xy_max, xy_max / np.maximum(xy_norm, 1e-12), 1.0)
        thr[:, :2] *= scale[:, None]
        produced = thr[:, :2] * (G / p.mpc_thr_hover)
        saturated = np.sum(acc_sp[:, :2] ** 2, axis=1) > np.sum(produced**2, axis=1)
        arw = (2.0 / p.mpc_xy_vel_p_acc) * (acc_sp[:, :2] - produced)
        err[:, :2] -= np.where(saturated[:, None], arw, 0.0)
        self.vel_int += err * self.gain_i * dt
        return thr

    def _actuate(self, thr_sp: NDArray[np.float64], dt: float) -> None:
        """The attitude setpoint is the thrust's direction, its collective the thrust's length
        (ControlMath::thrustToAttitude); the body turns to the direction with ``attitude_tau_s``, the
        motors reach the collective with ``thrust_tau_s``: while it turns, a tilt is met with the
        collective already raised for it, and the vehicle rises (as PX4 SIH does at a step)."""
        a_att = 1.0 - math.exp(-dt / self.p.attitude_tau_s)
        a_thr = 1.0 - math.exp(-dt / self.p.thrust_tau_s)
        collective_sp = np.linalg.norm(thr_sp, axis=1)
        axis_sp = thr_sp / np.maximum(collective_sp, 1e-12)[:, None]
        axis = self.axis + a_att * (axis_sp - self.axis)
        self.axis = axis / np.linalg.norm(axis, axis=1)[:, None]
        self.collective += a_thr * (collective_sp - self.collective)
        self.thrust = self.axis * self.collective[:, None]


def _acceleration_control(acc_sp: NDArray[np.float64], p: Px4Params) -> NDArray[np.float64]:
    """PositionControl::_accelerationControl (MPC_ACC_DECOUPLE on): the thrust vector for ``acc_sp``."""
    body_z = np.column_stack([-acc_sp[:, 0], -acc_sp[:, 1], np.full(len(acc_sp), G)])
    body_z /= np.linalg.norm(body_z, axis=1)[:, None]
    body_z = _limit_tilt(body_z, math.radians(p.mpc_tiltmax_air))
    thrust_ned_z = acc_sp[:, 2] * (p.mpc_thr_hover / G) - p.mpc_thr_hover
    collective = np.minimum(thrust_ned_z / body_z[:, 2], -p.mpc_thr_min)
    return body_z * collective[:, None]


def _limit_tilt(body_z: NDArray[np.float64], max_rad: float) -> NDArray[np.float64]:
    """ControlMath::limitTilt: unit vectors ``body_z`` at most ``max_rad`` from straight up (0, 0, 1)."""
    cos_tilt = np.clip(body_z[:, 2], -1.0, 1.0)
    too_far = np.arccos(cos_tilt) > max_rad
    if not too_far.any():
        return body_z
    rejection = body_z.copy()
    rejection[:, 2] = 0.0
    norm = np.maximum(np.linalg.norm(rejection, axis=1), 1e-12)
    limited = rejection * (math.sin(max_rad) / norm)[:, None]
    limited[:, 2] = math.cos(max_rad)
    return np.where(too_far[:, None], limited, body_z)


def _lowpass_alpha(cutoff_hz: float, dt: float) -> float:
    """The discrete first-order low-pass's gain at ``cutoff_hz`` for a step of ``dt`` (0 Hz: no filter)."""
    if cutoff_hz <= 0:
        return 1.0
    return 1.0 - math.exp(-2.0 * math.pi * cutoff_hz * dt)
