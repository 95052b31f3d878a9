"""The body's horizontal position from one tick's UWB ranges: multilateration (thesis eq. 3.1-3.4)
with outlier gating. Pure: arrays in, a :class:`Fix` out; :mod:`fleetctl.estimation.localization`
filters the fixes over time.

Frames and units: anchors are the vehicles' horizontal positions in a local frame, ``(north,
east)`` metres; ``dz`` is each anchor's height above the body; ranges are the 3-D UWB distances
vehicle -> tag, NaN where stale.

Why 2-D: the anchors fly in one horizontal plane, so the 3-D system of eq. 3.3 is rank-deficient
in z. The body's altitude is known instead (``[target] altitude_m``, 0 on the ground), so each
anchor's vertical offset is ``dz_i = height_i - altitude``, and eq. 3.2 with z known reads, for
anchors 0 and j,

    (n_j - n_0) n_t + (e_j - e_0) e_t = 1/2 [r_0^2 - r_j^2 + (n_j^2 + e_j^2 + dz_j^2) - (n_0^2 + e_0^2 + dz_0^2)]

solved by eq. 3.4, ``x = (A^T A)^-1 A^T b``. That linear solution weights anchor 0's error into
every row, so it only seeds a few Gauss-Newton steps on the range residuals
``sqrt(|p - a_i|^2 + dz_i^2) - r_i`` (the least-squares solution of eq. 3.1 itself). With the
anchors (nearly) on one line the linear system is singular and the position has a mirror image:
the Gauss-Newton steps then start from the caller's guess (the filter's prediction).

Outliers (non-line-of-sight ranges come out long): with the ranges' sigma known, the sum of the
squared normalised residuals is chi-square with m - 2 degrees of freedom; above its
``1 - gate_false_alarm`` quantile the fix is inconsistent. With four or more ranges the one whose
removal makes the rest most consistent is dropped and the test repeated (at least three stay);
with three, an inconsistent fix is dropped whole. Above :data:`TRIAL_REMOVAL_MAX` ranges the one
with the largest residual is dropped instead: with many ranges the good ones hold the solution and
the long one stands out, while trying every removal costs m solves per rejection (`python -m bench
control` at N = 64, about 30 stale ranges rejected a tick: localization 230 ms a tick before, 5 ms
after, bench/RESULTS.md). With few, one long range drags the solution toward itself and the largest
residual may be a good range's. tests/test_localization.py checks that above the limit both choices
drop the same ranges (149 of 150 seeded sets).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Protocol

import numpy as np
from numpy.typing import ArrayLike, NDArray

from fleetctl.estimation.chi_square import chi2_isf

__all__ = ["Fix", "RangeModel", "load_gate_limits", "multilaterate"]

_GN_ITERATIONS = 8
_GN_STEP_TOL_M = 1e-6
_MIN_RANGE_M = 1e-6
TRIAL_REMOVAL_MAX = 8  # ranges: above it, drop the largest residual rather than try every removal


class RangeModel(Protocol):
    """What multilateration needs to know of the ranges; ``LocalizerParams`` has it."""

    @property
    def range_sigma_m(self) -> float: ...  # one range's 1-sigma error

    @property
    def min_ranges(self) -> int: ...  # fewer usable ranges: no fix (never fewer than 3)

    @property
    def gate_false_alarm(self) -> float: ...  # residual chi-square test: probability of rejecting a good fix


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


def multilaterate(
    anchors_ne_m: ArrayLike,
    dz_m: ArrayLike,
    ranges_m: ArrayLike,
    params: RangeModel,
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
        worst = _worst_range(anchors, dz, ranges, used, residuals, initial=initial, sigma_m=params.range_sigma_m)
        if worst < 0:
            return None
        used = used.copy()
        used[worst] = False
        rejected.append(worst)
    return None


def _worst_range(
    anchors: NDArray[np.float64],
    dz: NDArray[np.float64],
    ranges: NDArray[np.float64],
    used: NDArray[np.bool_],
    residuals: NDArray[np.float64],
    *,
    initial: NDArray[np.float64] | None,
    sigma_m: float,
) -> int:
    """The range to drop from an inconsistent fix: the largest residual's above TRIAL_REMOVAL_MAX
    ranges, else the one whose removal makes the rest most consistent; -1 if no removal solves."""
    if used.sum() > TRIAL_REMOVAL_MAX:
        return int(np.argmax(np.where(used, np.abs(residuals), -1.0)))
    worst, best_score = -1, math.inf
    for i in np.flatnonzero(used):
        trial = used.copy()
        trial[i] = False
        again = _solve(anchors, dz, ranges, trial, initial)
        if again is not None:
            trial_score = float(np.sum((again[2][trial] / sigma_m) ** 2))
            if trial_score < best_score:
                worst, best_score = int(i), trial_score
    return worst


def load_gate_limits(params: RangeModel, max_ranges: int) -> None:
    """Compute the gate's limits for fixes of up to ``max_ranges`` ranges now, before the flight
    (``estimation/chi_square.py``, a few ms for N = 64), so that no tick waits for them."""
    for ranges in range(3, max(3, max_ranges) + 1):
        _chi2_quantile(ranges - 2, params.gate_false_alarm)


def _chi2_quantile(dof: int, tail: float) -> float:
    """x with P(chi-square(dof) > x) = tail (cached by ``chi2_isf``)."""
    return chi2_isf(dof, tail)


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
