"""The feed-forward tracker (``[track] law = "feedforward"``): the body's estimated velocity plus
the thesis's PI on the range-derived error (eq. 4.14-4.15, docs/control.md "The feed-forward
tracker").

    v_track = v_ff + P + I,   v_ff = smoothed v_body_estimated (+ lead_s * its smoothed derivative)

P is eq. 4.14, I the integral of P with the thesis law's anti-windup (control/tracking.py): the
loop is the thesis's, and the feed-forward only removes what the PI must otherwise build up, so
the integral settles near zero instead of at the body's velocity and a turn no longer waits for it.

The estimate is trusted only when it is good: a fix with at least 3 ranges accepted by the filter
this tick, sigma at most ``max_sigma_m``, enough fresh ranges for tracking, and no sign of
non-line-of-sight readings (a range dropped from the fix, a fix gated by the filter, a range
stream rejected twice in a row) for ``nlos_holdoff_s``. Otherwise the thesis law acts that tick.
The switch is bumpless: the feed-forward in the last command moves into the integral (and back),
so the command does not jump; the thesis law then acts with an integral that holds the body's
velocity, which is what its own integral converges to. Pure: no I/O, no clock.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from fleetctl.control.tracking import TrackingState, tracking_velocity_ne

__all__ = [
    "BodyEstimate",
    "FeedforwardGains",
    "FeedforwardState",
    "distrust_reason",
    "feedforward_tracking_ne",
    "smoothed_velocity_ne",
]

THESIS, FEEDFORWARD = "thesis", "feedforward"


@dataclass(frozen=True, slots=True)
class BodyEstimate:
    """What the laws see of this tick's body estimate (``estimation/localization.py``)."""

    vn_m_s: float
    ve_m_s: float
    sigma_m: float  # 1-sigma position uncertainty
    ranges_used: int  # ranges in this tick's fix (0: the filter coasted)
    fix_accepted: bool  # this tick's fix went into the filter
    nlos_suspect: bool  # a range dropped from the fix, the fix gated, or a range stream rejected twice in a row

    @property
    def velocity_ne(self) -> NDArray[np.float64]:
        return np.array([self.vn_m_s, self.ve_m_s])


@dataclass(frozen=True, slots=True)
class FeedforwardGains:
    """When the estimate is trusted, and how its velocity is smoothed."""

    max_sigma_m: float = 0.15
    nlos_holdoff_s: float = 0.5
    smoothing_s: float = 2.0  # first-order low-pass on the estimated velocity
    lead_s: float = 2.0  # times the smoothed estimated acceleration, added to the feed-forward
    min_ranges: int = 3


@dataclass(frozen=True, slots=True)
class FeedforwardState:
    """Between ticks: the smoothed velocity and acceleration (None: not started), the feed-forward
    in the last command (zero when the thesis law acted), the hold-off left after NLOS signs."""

    velocity_ne: tuple[float, float] | None = None
    accel_ne: tuple[float, float] = (0.0, 0.0)
    feedforward_ne: tuple[float, float] = (0.0, 0.0)
    law: str = ""  # the law of the last tick; "" before the first
    holdoff_s: float = 0.0


def distrust_reason(estimate: BodyEstimate | None, ranges_ok: bool, holdoff_s: float, gains: FeedforwardGains) -> str:
    """Why the estimate is not used this tick; "" when it is."""
    if not ranges_ok:
        return "too few fresh ranges"
    if estimate is None:
        return "no estimate"
    if estimate.nlos_suspect or holdoff_s > 1e-9:  # (1e-9: ticks of dt_s sum to the hold-off inexactly)
        return "NLOS"
    if estimate.ranges_used < gains.min_ranges or not estimate.fix_accepted:
        return "no fix"
    if not estimate.sigma_m <= gains.max_sigma_m:
        return "sigma"
    return ""


def smoothed_velocity_ne(
    state: FeedforwardState, estimate: BodyEstimate, gains: FeedforwardGains, dt_s: float
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """The estimated velocity and acceleration through a first-order low-pass of time constant
    ``smoothing_s`` (exact discretisation, k = 1 - exp(-dt / tau)); seeded by the first estimate."""
    v_new = estimate.velocity_ne
    if state.velocity_ne is None:
        return v_new, np.zeros(2)
    k = 1.0 - float(np.exp(-dt_s / gains.smoothing_s)) if gains.smoothing_s > 0 else 1.0
    v_old = np.array(state.velocity_ne)
    v = v_old + k * (v_new - v_old)
    a_old = np.array(state.accel_ne)
    a = a_old + k * ((v - v_old) / dt_s - a_old)
    return v, a


def feedforward_tracking_ne(
    proportional_ne: NDArray[np.float64],
    tracking: TrackingState,
    state: FeedforwardState,
    estimate: BodyEstimate | None,
    gains: FeedforwardGains,
    gamma: float,
    v_max: float,
    ranges_ok: bool,
    dt_s: float,
) -> tuple[NDArray[np.float64], TrackingState, FeedforwardState]:
    """v_track = v_ff + P + I with a trusted estimate, else the thesis law (eq. 4.15 on P);
    the next states. ``state.law`` of the returned state: the law that acted this tick."""
    suspect = estimate is not None and estimate.nlos_suspect
    holdoff = gains.nlos_holdoff_s if suspect else max(0.0, state.holdoff_s - dt_s)
    velocity, accel = None, (0.0, 0.0)
    if estimate is not None:  # smoothed whenever there is an estimate, used only when trusted
        v, a = smoothed_velocity_ne(state, estimate, gains, dt_s)
        velocity, accel = (float(v[0]), float(v[1])), (float(a[0]), float(a[1]))
    if distrust_reason(estimate, ranges_ok, holdoff, gains) or velocity is None:
        law, ff = THESIS, np.zeros(2)
    else:
        law, ff = FEEDFORWARD, np.array(velocity) + gains.lead_s * np.array(accel)
    integral = tracking.integral_ne
    if state.law and law != state.law:  # bumpless: the sum feed-forward + integral carries on
        integral = integral + np.array(state.feedforward_ne) - ff
    track, tracking = tracking_velocity_ne(
        proportional_ne, TrackingState(float(integral[0]), float(integral[1])), gamma, v_max, ranges_ok,
        feedforward_ne=ff if law == FEEDFORWARD else None,
    )  # fmt: skip
    sent_ff = (float(ff[0]), float(ff[1])) if law == FEEDFORWARD else (0.0, 0.0)
    return track, tracking, FeedforwardState(velocity, accel, sent_ff, law, holdoff)
