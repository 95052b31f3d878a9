"""The body's velocity for the feed-forward tracker: an interacting multiple model (IMM) filter of
two motion models on the localizer's accepted fixes (docs/localization.md).

A "quiet" constant-acceleration model with little process noise gives a smooth velocity on a line
or a steady turn; a "manoeuvre" constant-velocity model with much gives a fast one after a break;
optionally a "steady" one, constant acceleration with less jerk still, a smoother one while the
body holds its course.
The IMM (Mazor, Averbuch, Bar-Shalom and Dayan, IEEE Trans. AES 34(1), 1998) mixes the two each
step through a Markov chain, runs each model's Kalman filter, and weighs the models by the fix's
likelihood under each, so the velocity is smooth while the body holds its course and follows a
break within a few tenths of a second. ``manoeuvre_prob`` (the manoeuvre model's weight) says which
one the fixes believe. The localizer runs two: ``ManoeuvreParams()`` as the detector whose weight
the tracker reads, ``FEEDFORWARD_VELOCITY`` for the velocity it feeds forward. Pure: a frozen state
in, the new state out; no I/O, no clock.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from fleetctl.estimation.multilateration import Fix

__all__ = ["FEEDFORWARD_VELOCITY", "ManoeuvreParams", "ManoeuvreState", "imm_step"]


@dataclass(frozen=True, slots=True)
class ManoeuvreParams:
    quiet_jerk_m_s3: float = 0.003  # quiet model (constant acceleration): sqrt of the white jerk PSD, per sqrt(Hz)
    manoeuvre_accel_m_s2: float = 1.0  # manoeuvre model (constant velocity): sqrt of the white acceleration PSD
    stay_prob: float = 0.999  # a model's probability of holding from one fix to the next
    fix_sigma_m: float = 0.06  # the fix's 1-sigma per axis: its covariance is scaled to it
    initial_speed_sigma_m_s: float = 2.0
    initial_accel_sigma_m_s2: float = 0.5
    gate: float = 13.82  # a fix that even the manoeuvre model finds this unlikely (chi-square, 2 dof, 1e-3) is
    max_gated: int = 3  # skipped (a long range seen through an obstacle), unless this many in a row were
    steady_jerk_m_s3: float | None = None  # a third, "steady" model: constant acceleration with this jerk


# The same filter tuned for the velocity it feeds forward rather than for telling a manoeuvre: more
# jerk for the quiet model (the 10 m circle at 1 m/s turns its acceleration at 0.01 m/s^3) and a
# fix trusted less, so a smoother velocity that follows a steady turn, and a steady model for the
# straight line, where the quiet model's jerk is noise. Its weights tell a break from the random
# walk less well (docs/localization.md), so the defaults above stay the detector's.
FEEDFORWARD_VELOCITY = ManoeuvreParams(quiet_jerk_m_s3=0.005, fix_sigma_m=0.075, steady_jerk_m_s3=0.0002)


@dataclass(frozen=True, slots=True, eq=False)
class ManoeuvreState:
    """Per model ([steady,] quiet, manoeuvre: the manoeuvre model last): the state (north, east,
    v_north, v_east, a_north, a_east) in m, m/s and m/s^2, its covariance, and the model's
    probability; ``None``: not started."""

    t_s: float = math.nan
    x: NDArray[np.float64] | None = None  # models x 6
    cov: NDArray[np.float64] | None = None  # models x 6 x 6
    prob: NDArray[np.float64] | None = None  # models
    gated: int = 0  # fixes skipped in a row by the gate

    @property
    def velocity_ne(self) -> NDArray[np.float64] | None:
        """The mixed velocity (north, east), m/s."""
        return None if self.x is None or self.prob is None else self.prob @ self.x[:, 2:4]

    @property
    def accel_ne(self) -> NDArray[np.float64] | None:
        """The mixed acceleration (north, east), m/s^2."""
        return None if self.x is None or self.prob is None else self.prob @ self.x[:, 4:]

    @property
    def manoeuvre_prob(self) -> float:
        return math.nan if self.prob is None else float(self.prob[-1])


# The state is (north, east) per derivative: the 6 x 6 matrices are the 3 x 3 per-axis ones times the
# 2 x 2 identity (np.kron(a, np.eye(2))), built by indexing: kron made 20 small arrays a call, twice a tick.
_AXIS = np.array([0, 0, 1, 1, 2, 2])
_SAME_AXIS = np.kron(np.ones((3, 3)), np.eye(2))


def _per_axis(blocks: NDArray[np.float64]) -> NDArray[np.float64]:
    """``np.kron(b, np.eye(2))`` of each 3 x 3 ``b`` in ``blocks`` (m x 3 x 3 -> m x 6 x 6)."""
    return blocks[:, _AXIS][:, :, _AXIS] * _SAME_AXIS


@functools.lru_cache(maxsize=16)  # fixes come a tick apart: the same dt, and the same two params, nearly always
def _models(dt: float, params: ManoeuvreParams) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Transition matrices and process noises of the models ([steady,] quiet, manoeuvre; models x 6 x 6
    each), per axis pair; read-only, as they are shared between calls."""
    dt2, dt3 = dt * dt, dt * dt * dt
    ca = np.array([[1.0, dt, dt2 / 2], [0.0, 1.0, dt], [0.0, 0.0, 1.0]])  # constant acceleration
    cv = np.array([[1.0, dt, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 0.0]])  # constant velocity, the acceleration dropped
    ca_q = np.array(
        [[dt2 * dt3 / 20, dt2 * dt2 / 8, dt3 / 6], [dt2 * dt2 / 8, dt3 / 3, dt2 / 2], [dt3 / 6, dt2 / 2, dt]]
    )  # per unit of white jerk; the constant velocity's per unit of white acceleration, with a tiny
    cv_q = np.array([[dt3 / 3, dt2 / 2, 0.0], [dt2 / 2, dt, 0.0], [0.0, 0.0, 1e-6]])  # acceleration noise that
    f, q = [ca, cv], [ca_q * params.quiet_jerk_m_s3**2, cv_q * params.manoeuvre_accel_m_s2**2]  # keeps the
    if params.steady_jerk_m_s3 is not None:  # covariance positive definite
        f, q = [ca, *f], [ca_q * params.steady_jerk_m_s3**2, *q]
    f_all, q_all = _per_axis(np.array(f)), _per_axis(np.array(q))
    f_all.flags.writeable = q_all.flags.writeable = False
    return f_all, q_all


@functools.lru_cache(maxsize=8)
def _transitions(models: int, stay_prob: float) -> NDArray[np.float64]:
    """The Markov chain's matrix: stay with ``stay_prob``, else any other model alike; read-only, shared."""
    trans = np.full((models, models), (1 - stay_prob) / (models - 1))
    np.fill_diagonal(trans, stay_prob)
    trans.flags.writeable = False
    return trans


def imm_step(state: ManoeuvreState, fix: Fix | None, t_s: float, params: ManoeuvreParams) -> ManoeuvreState:
    """One step: mix, predict to ``t_s``, and update with the fix (``None``: predict only)."""
    if state.x is None or state.cov is None or state.prob is None:
        if fix is None:
            return state
        cov = np.zeros((6, 6))
        cov[:2, :2] = _scaled(fix.cov_ne_m2, params)
        cov[2:4, 2:4] = np.eye(2) * params.initial_speed_sigma_m_s**2
        cov[4:, 4:] = np.eye(2) * params.initial_accel_sigma_m_s2**2
        x = np.concatenate([fix.pos_ne_m, np.zeros(4)])
        m = len(_models(0.0, params)[0])
        return ManoeuvreState(t_s, np.stack([x] * m), np.stack([cov] * m), np.full(m, 1.0 / m))
    mu = state.prob
    trans = _transitions(len(mu), params.stay_prob)  # trans[i, j]: from model i to model j
    c = mu @ trans
    w = trans * mu[:, None] / c[None, :]  # w[i, j]: weight of model i in model j's mixed start
    x0 = w.T @ state.x
    d = state.x[:, None, :] - x0[None, :, :]  # d[i, j]
    cov0 = np.einsum("ij,ikl->jkl", w, state.cov) + np.einsum("ij,ijk,ijl->jkl", w, d, d)
    f, q = _models(max(0.0, t_s - state.t_s), params)
    x = np.einsum("mij,mj->mi", f, x0)
    cov = f @ cov0 @ f.transpose(0, 2, 1) + q
    if fix is None:
        return ManoeuvreState(t_s, x, cov, c, state.gated)
    innovation = fix.pos_ne_m[None, :] - x[:, :2]
    s = cov[:, :2, :2] + _scaled(fix.cov_ne_m2, params)[None]
    s_inv = np.linalg.inv(s)
    nis = np.einsum("mi,mij,mj->m", innovation, s_inv, innovation)
    if nis.min() > params.gate and state.gated < params.max_gated:
        return ManoeuvreState(t_s, x, cov, c, state.gated + 1)
    gain = np.einsum("mij,mjk->mik", cov[:, :, :2], s_inv)
    x = x + np.einsum("mij,mj->mi", gain, innovation)
    cov = cov - np.einsum("mij,mjk->mik", gain, cov[:, :2, :])
    likelihood = np.exp(-0.5 * (nis - nis.min())) / np.sqrt(np.linalg.det(s))
    prob = c * likelihood
    return ManoeuvreState(t_s, x, 0.5 * (cov + cov.transpose(0, 2, 1)), prob / prob.sum())


def _scaled(cov_ne_m2: NDArray[np.float64], params: ManoeuvreParams) -> NDArray[np.float64]:
    """The fix's covariance scaled so its mean variance per axis is ``fix_sigma_m`` squared."""
    return cov_ne_m2 * (params.fix_sigma_m**2 / max(0.5 * float(np.trace(cov_ne_m2)), 1e-12))
