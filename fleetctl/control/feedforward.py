"""The feed-forward tracker (``[track] law = "feedforward"``): the body's estimated velocity plus
the thesis's PI on the range-derived error (eq. 4.14-4.15, docs/control.md "The feed-forward
tracker").

    v_track = v_ff + P' + I,   v_ff = v_imm (+ lead_s * a_imm; both low-passed over smoothing_s)

P is eq. 4.14, I the integral of P' with the thesis law's anti-windup (control/tracking.py): the
loop is the thesis's, and the feed-forward only removes what the PI must otherwise build up, so
the integral settles near zero instead of at the body's velocity and a turn no longer waits for it.
P' is P with less gain inside the ranges' noise (:func:`noise_band_scaled`): once the feed-forward
carries the body's velocity, a small P is mostly the ranges' noise, which the full gain would fly.
P itself leaves out the ranges the localizer dropped as non-line-of-sight (:func:`correction_ranges`).
v_imm and a_imm are the body's velocity and acceleration from the velocity IMM of
``estimation/manoeuvre.py``; the manoeuvre probability below is the detector IMM's (the localizer
runs both on the same fixes, docs/localization.md).

The estimate is trusted only when it is good: a fix with at least 3 ranges accepted by the filter
this tick, sigma at most ``max_sigma_m``, enough fresh ranges for tracking, no sign of
non-line-of-sight readings (a range dropped from the fix, a fix gated by the filter, a range
stream rejected twice in a row) for ``nlos_holdoff_s``, and a body that moves predictably (the
detector's manoeuvre probability, low-passed over ``manoeuvre_s``, at most ``max_manoeuvre``: a body
whose velocity is redrawn at random has no velocity worth feeding forward). Otherwise the thesis
law acts that tick. The switch is bumpless: going to the thesis law, the feed-forward moves into
the integral, which then holds the body's velocity as the thesis law's own integral would; the
value moved is the one sent ``handover_ticks`` ticks before, so that the ranges that raised the
suspicion (seen a tick or two late) do not leave their mark in the integral. Coming back, the new
feed-forward moves out of the integral (:func:`returned_feedforward_ne`): all of it after a long
spell of the thesis law, whose integral has learnt the body's velocity by then, but after a short
one during a manoeuvre mostly the value moved in, since the velocity change the new one carries is
not in the integral yet. Pure: no I/O, no clock.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from fleetctl.control.tracking import TrackingState, tracking_velocity_ne

__all__ = [
    "FEEDFORWARD",
    "THESIS",
    "BodyEstimate",
    "FeedforwardGains",
    "FeedforwardState",
    "correction_ranges",
    "distrust_reason",
    "feedforward_tracking_ne",
    "noise_band_scaled",
    "returned_feedforward_ne",
    "smoothed_velocity_ne",
]

THESIS, FEEDFORWARD = "thesis", "feedforward"


@dataclass(frozen=True, slots=True)
class BodyEstimate:
    """What the laws see of this tick's body estimate (``estimation/localization.py``); the velocity,
    acceleration are the velocity IMM's, the manoeuvre probability the detector IMM's
    (``estimation/manoeuvre.py``)."""

    vn_m_s: float
    ve_m_s: float
    sigma_m: float  # 1-sigma position uncertainty
    ranges_used: int  # ranges in this tick's fix (0: the filter coasted)
    fix_accepted: bool  # this tick's fix went into the filter
    nlos_suspect: bool  # a range dropped from the fix, the fix gated, or a range stream rejected twice in a row
    an_m_s2: float = 0.0
    ae_m_s2: float = 0.0
    manoeuvre_prob: float = 0.0  # the detector IMM's weight on its manoeuvre model
    dropped: tuple[int, ...] = ()  # the vehicles whose range the localizer's residual test dropped from this fix

    @property
    def velocity_ne(self) -> NDArray[np.float64]:
        return np.array([self.vn_m_s, self.ve_m_s])

    @property
    def accel_ne(self) -> NDArray[np.float64]:
        return np.array([self.an_m_s2, self.ae_m_s2])


@dataclass(frozen=True, slots=True)
class FeedforwardGains:
    """When the estimate is trusted, how its velocity is smoothed, and how the laws hand over."""

    max_sigma_m: float = 0.15
    nlos_holdoff_s: float = 0.5
    smoothing_s: float = 0.0  # first-order low-pass on the estimated velocity and acceleration (0: none)
    lead_s: float = 0.0  # times the estimated acceleration, added to the feed-forward
    min_ranges: int = 3
    manoeuvre_s: float = 5.0  # time constant of the low-pass on the detector's manoeuvre probability
    handover_ticks: int = 5  # the thesis law takes over with the feed-forward of this many ticks before
    max_manoeuvre: float = 0.3  # above it (low-passed) the body moves unpredictably: the thesis law acts
    hold_integral_above: float = 0.5  # the integral holds while the (raw) manoeuvre probability is above it
    noise_gain: float = 0.5  # P's gain at zero error, as a fraction of eq. 4.14's (1: P as it is)
    noise_band_m_s: float = 0.4  # |P| from which P has its full gain (about 0.2 m of error at 2 /s)


@dataclass(frozen=True, slots=True)
class FeedforwardState:
    """Between ticks: the smoothed velocity and acceleration (None: not started), the law of the
    last tick, the hold-off left after NLOS signs, the low-passed manoeuvre probability, the
    feed-forward sent on the last ticks (empty while the thesis law acts), and the one moved into the
    integral when the thesis law last took over, with how long it has acted since."""

    velocity_ne: tuple[float, float] | None = None
    accel_ne: tuple[float, float] = (0.0, 0.0)
    law: str = ""  # the law of the last tick; "" before the first
    holdoff_s: float = 0.0
    manoeuvre: float = math.nan  # the low-passed manoeuvre probability; NaN: no estimate yet
    recent_ne: tuple[tuple[float, float], ...] = ()  # the feed-forward of the last handover_ticks ticks, oldest first
    distrust: str = ""  # why the thesis law acted on the last tick (distrust_reason); "" when the feed-forward did
    moved_ne: tuple[float, float] = (0.0, 0.0)  # the feed-forward moved into the integral at the last handover
    thesis_s: float = 0.0  # how long the thesis law has acted since (0 while the feed-forward acts)


def distrust_reason(
    estimate: BodyEstimate | None, ranges_ok: bool, holdoff_s: float, gains: FeedforwardGains, manoeuvre: float = 0.0
) -> str:
    """Why the estimate is not used this tick; "" when it is."""
    if not ranges_ok:
        return "too few fresh ranges"
    if estimate is None or not np.isfinite(estimate.velocity_ne).all():
        return "no estimate"
    if estimate.nlos_suspect or holdoff_s > 1e-9:  # (1e-9: ticks of dt_s sum to the hold-off inexactly)
        return "NLOS"
    if estimate.ranges_used < gains.min_ranges or not estimate.fix_accepted:
        return "no fix"
    if not estimate.sigma_m <= gains.max_sigma_m:
        return "sigma"
    if not manoeuvre <= gains.max_manoeuvre:  # NaN (no estimate seen yet) included
        return "manoeuvring"
    return ""


def correction_ranges(
    valid: NDArray[np.bool_], estimate: BodyEstimate | None, min_ranges: int
) -> NDArray[np.bool_]:
    """The ranges eq. 4.14 takes under the feed-forward tracker: the ``valid`` ones without those the
    localizer's residual test dropped from this tick's fix (a range seen through an obstacle, longer
    than the geometry of the rest allows), as long as ``min_ranges`` remain. On every tick, whichever
    law acts: the thesis law would fly such a range's bias (docs/control.md)."""
    if estimate is None or not estimate.dropped:
        return valid
    kept = valid.copy()
    kept[list(estimate.dropped)] = False
    return kept if int(kept.sum()) >= min_ranges else valid


def smoothed_velocity_ne(
    state: FeedforwardState, estimate: BodyEstimate, gains: FeedforwardGains, dt_s: float
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """The estimated velocity and acceleration through a first-order low-pass of time constant
    ``smoothing_s`` (exact discretisation, k = 1 - exp(-dt / tau)); seeded by the first estimate."""
    v_new, a_new = estimate.velocity_ne, estimate.accel_ne
    if state.velocity_ne is None:
        return v_new, a_new
    k = 1.0 - float(np.exp(-dt_s / gains.smoothing_s)) if gains.smoothing_s > 0 else 1.0
    v_old, a_old = np.array(state.velocity_ne), np.array(state.accel_ne)
    return v_old + k * (v_new - v_old), a_old + k * (a_new - a_old)


def noise_band_scaled(proportional_ne: NDArray[np.float64], gains: FeedforwardGains) -> NDArray[np.float64]:
    """P times g0 + (1 - g0) min(1, |P| / band): gain ``noise_gain`` (g0) at zero error, rising
    linearly with |P| to eq. 4.14's full gain at ``noise_band_m_s`` and beyond. |P'| grows with |P|
    everywhere (its slope is g0 + 2 (1 - g0) |P| / band > 0), so the correction keeps its sign and
    order; it is the thesis loop with a gain in [g0, 1] times eq. 4.14's (docs/control.md)."""
    if gains.noise_band_m_s <= 0 or gains.noise_gain >= 1:
        return proportional_ne
    share = min(1.0, float(np.hypot(proportional_ne[0], proportional_ne[1])) / gains.noise_band_m_s)
    return proportional_ne * (gains.noise_gain + (1.0 - gains.noise_gain) * share)


def returned_feedforward_ne(
    state: FeedforwardState, ff: NDArray[np.float64], manoeuvring: bool, gamma: float, dt_s: float
) -> NDArray[np.float64]:
    """What moves out of the integral when the feed-forward law takes over again with ``ff``.

    The integral took in ``state.moved_ne`` at the handover and has since learnt a change of the
    body's velocity at the pace of eq. 4.15's integral, a time constant of about gamma ticks; the
    share w = 1 - exp(-t / (gamma dt)) of the change ``ff - moved`` is in it after t s of the thesis
    law. Moving out w ff + (1 - w) moved leaves the integral what it held before the handover plus
    what the thesis law learnt besides. Only while the body manoeuvres: then the integral is held
    (:class:`FeedforwardGains` ``hold_integral_above``), and moving out the whole new ``ff`` after a
    break would leave the break's velocity jump in it, frozen for as long as the manoeuvre lasts
    (docs/control.md). Otherwise ``ff``: the command carries on unchanged (bumpless)."""
    if not manoeuvring:
        return ff
    w = 1.0 - float(np.exp(-state.thesis_s / (gamma * dt_s)))
    return w * ff + (1.0 - w) * np.array(state.moved_ne)


def feedforward_tracking_ne(
    proportional_ne: NDArray[np.float64],
    tracking: TrackingState,
    state: FeedforwardState,
    estimate: BodyEstimate | None,
    gains: FeedforwardGains,
    *,
    gamma: float,
    v_max: float,
    ranges_ok: bool,
    dt_s: float,
) -> tuple[NDArray[np.float64], TrackingState, FeedforwardState]:
    """v_track = v_ff + P' + I with a trusted estimate, else the thesis law (eq. 4.15 on P);
    the next states. ``state.law`` of the returned state: the law that acted this tick. ``gamma``
    and ``v_max``: the thesis law's (eq. 4.15); ``ranges_ok``: enough fresh tag ranges this tick."""
    suspect = estimate is not None and estimate.nlos_suspect
    holdoff = gains.nlos_holdoff_s if suspect else max(0.0, state.holdoff_s - dt_s)
    velocity, accel, manoeuvre = None, (0.0, 0.0), state.manoeuvre
    if estimate is not None and np.isfinite(estimate.velocity_ne).all():  # smoothed always, used when trusted
        if not math.isfinite(manoeuvre):  # the low-pass starts at the detector's first word, not at "quiet"
            manoeuvre = estimate.manoeuvre_prob
        manoeuvre += (1.0 - float(np.exp(-dt_s / gains.manoeuvre_s))) * (estimate.manoeuvre_prob - manoeuvre)
        v, a = smoothed_velocity_ne(state, estimate, gains, dt_s)
        velocity, accel = (float(v[0]), float(v[1])), (float(a[0]), float(a[1]))
    distrust = distrust_reason(estimate, ranges_ok, holdoff, gains, manoeuvre)  # "no estimate" when velocity is None
    if distrust or velocity is None:
        law, ff = THESIS, np.zeros(2)
    else:
        law, ff = FEEDFORWARD, np.array(velocity) + gains.lead_s * np.array(accel)
    integral = tracking.integral_ne
    manoeuvring = estimate is not None and estimate.manoeuvre_prob > gains.hold_integral_above
    moved, thesis_s = state.moved_ne, state.thesis_s + dt_s if law == THESIS else 0.0  # (0 while ff acts)
    if state.law and law != state.law:  # the sum feed-forward + integral carries on (see returned_feedforward_ne)
        if law == THESIS:
            moved = state.recent_ne[0]
            integral = integral + np.array(moved)
        else:
            integral = integral - returned_feedforward_ne(state, ff, manoeuvring, gamma, dt_s)
    sent = (float(ff[0]), float(ff[1]))
    recent = () if law == THESIS else (state.recent_ne + (sent,))[-gains.handover_ticks :]
    correction = noise_band_scaled(proportional_ne, gains) if law == FEEDFORWARD else proportional_ne
    track, tracking = tracking_velocity_ne(
        correction, TrackingState(float(integral[0]), float(integral[1])), gamma, v_max, ranges_ok,
        feedforward_ne=ff if law == FEEDFORWARD else None,
        integrate=law == THESIS or not manoeuvring,
    )  # fmt: skip
    next_state = FeedforwardState(velocity, accel, law, holdoff, manoeuvre, recent, distrust, moved, thesis_s)
    return track, tracking, next_state
