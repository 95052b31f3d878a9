"""Where the reference body is, from the vehicles' UWB ranges to its tag.

Each tick: least-squares multilateration (thesis eq. 3.1-3.4) for the body's horizontal position,
residual gating of outlier ranges, then a constant-velocity Kalman filter that smooths the fixes
and estimates the body's velocity. Pure: arrays and a frozen state in, an estimate and the new
state out; no I/O, no clock (the caller passes the time).

Frames and units: anchors are the vehicles' horizontal positions in a local frame, ``(north,
east)`` metres (the caller converts GNSS with :class:`fleetctl.geo.LocalFrame`); heights are
above the ground (the lasers); ranges are the 3-D UWB distances vehicle -> tag, NaN where stale.

Why 2-D: the anchors fly in one horizontal plane, so the 3-D system of eq. 3.3 is rank-deficient
in z. The body's altitude is known instead (``[target] altitude_m``, 0 on the ground), so each
anchor's vertical offset is ``dz_i = height_i - altitude``, and eq. 3.2 with z known reads, for
anchors 0 and j,

    (n_j - n_0) n_t + (e_j - e_0) e_t = 1/2 [r_0^2 - r_j^2 + (n_j^2 + e_j^2 + dz_j^2) - (n_0^2 + e_0^2 + dz_0^2)]

solved by eq. 3.4, ``x = (A^T A)^-1 A^T b``. That linear solution weights anchor 0's error into
every row, so it only seeds a few Gauss-Newton steps on the range residuals
``sqrt(|p - a_i|^2 + dz_i^2) - r_i`` (the least-squares solution of eq. 3.1 itself). With the
anchors (nearly) on one line the linear system is singular and the position has a mirror image:
the Gauss-Newton steps then start from the filter's prediction, and a fix whose horizontal
dilution of precision exceeds ``max_hdop`` is not used.

Outliers (non-line-of-sight ranges come out long): with the ranges' sigma known, the sum of the
squared normalised residuals is chi-square with m - 2 degrees of freedom; above its
``1 - gate_false_alarm`` quantile the fix is inconsistent. With four or more ranges the one whose
removal makes the rest most consistent is dropped and the test repeated (at least three stay);
with three, an inconsistent fix is dropped whole. The filter then gates the fix on its Mahalanobis
innovation; after ``max_rejections`` rejections in a row it is re-seeded from the fix.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from functools import lru_cache
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.special import chdtri

if TYPE_CHECKING:
    from fleetctl.config import FleetConfig
    from fleetctl.geo import LocalFrame

__all__ = [
    "Fix",
    "LocalizerParams",
    "LocalizerState",
    "TargetEstimate",
    "estimate_record",
    "estimate_target",
    "multilaterate",
]

_GN_ITERATIONS = 8
_GN_STEP_TOL_M = 1e-6
_MIN_RANGE_M = 1e-6


@dataclass(frozen=True, slots=True)
class LocalizerParams:
    target_altitude_m: float = 0.0  # the body's height above the ground ([target] altitude_m)
    range_sigma_m: float = 0.1  # one range's 1-sigma error: UWB (LinkTrack spec) plus anchor GNSS and laser
    min_ranges: int = 3  # fewer fresh ranges: no fix this tick
    gate_false_alarm: float = 1e-3  # residual chi-square test: probability of rejecting a good fix
    max_hdop: float = 10.0  # fixes with a worse horizontal dilution of precision are not used
    accel_sigma_m_s2: float = 0.5  # filter process noise: sqrt of the white acceleration PSD, m/s^2 per sqrt(Hz)
    innovation_gate: float = 18.42  # filter: Mahalanobis^2 gate on a fix (chi-square, 2 dof, 1e-4)
    max_rejections: int = 10  # filter: this many gated fixes in a row re-seed it from the fix
    max_coast_s: float = 2.0  # no accepted fix for this long: no estimate, the filter restarts
    initial_speed_sigma_m_s: float = 2.0  # filter: the velocity's sigma when it starts

    @classmethod
    def from_config(cls, config: FleetConfig) -> LocalizerParams:
        return cls(target_altitude_m=config.target.altitude_m, min_ranges=max(3, config.track.min_vehicles))


@dataclass(frozen=True, slots=True, eq=False)
class LocalizerState:
    """The filter between ticks. ``cov_m`` is the 4 x 4 covariance of (north, east, v_north,
    v_east) in m and m/s; ``None`` fields: not started (no fix yet, or restarted)."""

    t_s: float = math.nan  # time of the state
    pos_ne_m: NDArray[np.float64] | None = None
    vel_ne_m_s: NDArray[np.float64] | None = None
    cov_m: NDArray[np.float64] | None = None
    last_fix_t_s: float = math.nan  # time of the last fix the filter accepted
    rejections: int = 0  # fixes gated by the filter in a row

    @property
    def started(self) -> bool:
        return self.pos_ne_m is not None


@dataclass(frozen=True, slots=True)
class Fix:
    """One tick's multilateration: where, how well, and from which ranges."""

    pos_ne_m: NDArray[np.float64]  # (north, east)
    cov_ne_m2: NDArray[np.float64]  # 2 x 2, from the geometry and range_sigma_m
    residuals_m: NDArray[np.float64]  # one per anchor, NaN where the range was not used
    used: NDArray[np.bool_]  # the ranges the fix is made of
    rejected: tuple[int, ...]  # anchors whose range was gated as an outlier
    hdop: float
    chi2: float  # sum of squared normalised residuals


@dataclass(frozen=True, slots=True)
class TargetEstimate:
    t_s: float
    north_m: float
    east_m: float
    vn_m_s: float
    ve_m_s: float
    sigma_m: float  # 1-sigma position uncertainty: the semi-major axis of the filter's 1-sigma ellipse
    ranges_used: int  # ranges in this tick's fix (0: no fix, the filter coasted)
    rejected: tuple[int, ...] = field(default=())  # anchors whose range was gated this tick
    fix_accepted: bool = False  # this tick's fix went into the filter


def estimate_target(
    state: LocalizerState,
    anchors_ne_m: ArrayLike,
    heights_m: ArrayLike,
    ranges_m: ArrayLike,
    t_s: float,
    params: LocalizerParams,
) -> tuple[TargetEstimate | None, LocalizerState]:
    """One tick: fix, gate, filter. ``None`` until the first usable fix, and after ``max_coast_s``
    without one (the filter then starts afresh)."""
    anchors = np.asarray(anchors_ne_m, float).reshape(-1, 2)
    dz = np.asarray(heights_m, float) - params.target_altitude_m
    ranges = np.asarray(ranges_m, float)
    pos, vel, cov = _predict(state, t_s, params)
    fix = multilaterate(anchors, dz, ranges, params, initial_ne_m=pos)
    if fix is not None and fix.hdop > params.max_hdop:
        fix = None

    accepted = False
    last_fix, rejections = state.last_fix_t_s, state.rejections
    if fix is not None:
        if pos is None or vel is None or cov is None:
            pos, vel, cov, accepted = *_seed(fix, params), True
        else:
            innovation = fix.pos_ne_m - pos
            s = cov[:2, :2] + fix.cov_ne_m2
            if float(innovation @ np.linalg.solve(s, innovation)) <= params.innovation_gate:
                gain = np.linalg.solve(s, cov[:2, :]).T  # 4 x 2: P H^T S^-1 (S symmetric)
                x = np.concatenate([pos, vel]) + gain @ innovation
                cov = cov - gain @ cov[:2, :]
                cov = 0.5 * (cov + cov.T)
                pos, vel, accepted = x[:2], x[2:], True
            elif rejections + 1 >= params.max_rejections:
                pos, vel, cov, accepted = *_seed(fix, params), True
            else:
                rejections += 1
        if accepted:
            last_fix, rejections = t_s, 0

    if pos is None or vel is None or cov is None or not t_s - last_fix <= params.max_coast_s:
        return None, LocalizerState()
    new_state = LocalizerState(t_s, pos, vel, cov, last_fix, rejections)
    estimate = TargetEstimate(
        t_s=t_s,
        north_m=float(pos[0]),
        east_m=float(pos[1]),
        vn_m_s=float(vel[0]),
        ve_m_s=float(vel[1]),
        sigma_m=float(math.sqrt(max(np.linalg.eigvalsh(cov[:2, :2])[-1], 0.0))),
        ranges_used=0 if fix is None else int(fix.used.sum()),
        rejected=() if fix is None else fix.rejected,
        fix_accepted=accepted,
    )
    return estimate, new_state


def _predict(
    state: LocalizerState, t_s: float, params: LocalizerParams
) -> tuple[NDArray[np.float64] | None, NDArray[np.float64] | None, NDArray[np.float64] | None]:
    """The constant-velocity model moved on to ``t_s`` (white-acceleration process noise)."""
    if state.pos_ne_m is None or state.vel_ne_m_s is None or state.cov_m is None:
        return None, None, None
    dt = max(0.0, t_s - state.t_s)
    f = np.eye(4)
    f[0, 2] = f[1, 3] = dt
    q1 = params.accel_sigma_m_s2**2 * np.array([[dt**3 / 3, dt**2 / 2], [dt**2 / 2, dt]])
    q = np.kron(q1, np.eye(2))  # order (n, e, vn, ve)
    cov = f @ state.cov_m @ f.T + q
    return state.pos_ne_m + dt * state.vel_ne_m_s, state.vel_ne_m_s.copy(), cov


def _seed(
    fix: Fix, params: LocalizerParams
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    cov = np.zeros((4, 4))
    cov[:2, :2] = fix.cov_ne_m2
    cov[2:, 2:] = np.eye(2) * params.initial_speed_sigma_m_s**2
    return fix.pos_ne_m.copy(), np.zeros(2), cov


def multilaterate(
    anchors_ne_m: ArrayLike,
    dz_m: ArrayLike,
    ranges_m: ArrayLike,
    params: LocalizerParams,
    initial_ne_m: ArrayLike | None = None,
) -> Fix | None:
    """The body's horizontal position from the ranges with outliers gated; ``None`` with fewer
    than ``min_ranges`` usable ranges, a singular geometry, or an inconsistent set that cannot be
    repaired. ``dz_m`` is each anchor's height above the body."""
    anchors = np.asarray(anchors_ne_m, float).reshape(-1, 2)
    dz = np.asarray(dz_m, float)
    ranges = np.asarray(ranges_m, float)
    initial = None if initial_ne_m is None else np.asarray(initial_ne_m, float)
    used = np.isfinite(ranges) & np.isfinite(dz) & np.all(np.isfinite(anchors), axis=1) & (ranges > 0)
    minimum = max(3, params.min_ranges)
    rejected: list[int] = []
    while used.sum() >= minimum:
        solved = _solve(anchors, dz, ranges, used, initial)
        if solved is None:
            return None
        pos, cov_unit, residuals = solved
        dof = int(used.sum()) - 2
        limit = _chi2_quantile(dof, params.gate_false_alarm)
        score = float(np.sum((residuals[used] / params.range_sigma_m) ** 2))
        if score <= limit:
            return Fix(
                pos_ne_m=pos,
                cov_ne_m2=cov_unit * params.range_sigma_m**2,
                residuals_m=np.where(used, residuals, np.nan),
                used=used,
                rejected=tuple(rejected),
                hdop=float(math.sqrt(np.trace(cov_unit))),
                chi2=score,
            )
        if used.sum() - 1 < minimum:
            return None  # inconsistent, and no range can be spared to find out which one
        worst, best_score = -1, math.inf
        for i in np.flatnonzero(used):
            trial = used.copy()
            trial[i] = False
            again = _solve(anchors, dz, ranges, trial, initial)
            if again is not None:
                trial_score = float(np.sum((again[2][trial] / params.range_sigma_m) ** 2))
                if trial_score < best_score:
                    worst, best_score = int(i), trial_score
        if worst < 0:
            return None
        used = used.copy()
        used[worst] = False
        rejected.append(worst)
    return None


@lru_cache(maxsize=64)
def _chi2_quantile(dof: int, tail: float) -> float:
    """x with P(chi-square(dof) > x) = tail."""
    return float(chdtri(dof, tail))


def _solve(
    anchors: NDArray[np.float64],
    dz: NDArray[np.float64],
    ranges: NDArray[np.float64],
    used: NDArray[np.bool_],
    initial: NDArray[np.float64] | None,
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]] | None:
    """Least squares on the used ranges: (position, (J^T J)^-1, residuals of every anchor)."""
    a, h, r = anchors[used], dz[used], ranges[used]
    centre = a.mean(axis=0)  # work about the anchors' centre: better conditioned sums of squares
    a0 = a - centre
    pos = _linear(a0, h, r)
    if pos is None:
        if initial is None or not np.all(np.isfinite(initial)):
            return None
        pos = initial - centre
    for _ in range(_GN_ITERATIONS):
        diff = pos - a0
        predicted = np.sqrt(np.sum(diff**2, axis=1) + h**2)
        jac = diff / np.maximum(predicted, _MIN_RANGE_M)[:, None]
        step, *_ = np.linalg.lstsq(jac, predicted - r, rcond=None)
        pos = pos - step
        if float(np.hypot(*step)) < _GN_STEP_TOL_M:
            break
    diff = pos - a0
    predicted = np.sqrt(np.sum(diff**2, axis=1) + h**2)
    jac = diff / np.maximum(predicted, _MIN_RANGE_M)[:, None]
    info = jac.T @ jac
    if np.linalg.cond(info) > 1e12:
        return None
    residuals = np.full(len(anchors), np.nan)
    residuals[used] = predicted - r
    return pos + centre, np.linalg.inv(info), residuals


def _linear(a0: NDArray[np.float64], h: NDArray[np.float64], r: NDArray[np.float64]) -> NDArray[np.float64] | None:
    """Eq. 3.2-3.4 with the vertical offsets known: None when the anchors are (nearly) collinear."""
    big_a = a0[1:] - a0[0]
    sq = np.sum(a0**2, axis=1) + h**2
    b = 0.5 * (r[0] ** 2 - r[1:] ** 2 + sq[1:] - sq[0])
    s = np.linalg.svd(big_a, compute_uv=False)
    if len(s) < 2 or s[-1] < 1e-3 * max(s[0], 1e-9):
        return None
    x, *_ = np.linalg.lstsq(big_a, b, rcond=None)  # (A^T A)^-1 A^T b, eq. 3.4
    return np.asarray(x, float)


def estimate_record(estimate: TargetEstimate | None, frame: LocalFrame) -> dict[str, float] | None:
    """The flight log's ``target_estimate``: ``{"lat", "lon", "sigma_m", "vn", "ve"}`` (deg, m, m/s)."""
    if estimate is None:
        return None
    lat, lon, _ = frame.to_geodetic(estimate.north_m, estimate.east_m, 0.0)
    return {
        "lat": round(float(lat), 8),
        "lon": round(float(lon), 8),
        "sigma_m": round(estimate.sigma_m, 3),
        "vn": round(estimate.vn_m_s, 3),
        "ve": round(estimate.ve_m_s, 3),
    }
