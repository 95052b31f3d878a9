"""Following the reference body from UWB ranges alone (thesis eq. 4.14, 4.15).

The proportional term compares, for every pair, which anchor is nearer the body:
P = (1/beta) sum_i sum_{j != i} (d_ri - d_rj) u_ij, with u_ij the unit vector from i toward j
(eq. 4.14; the thesis's "u_ji" in its own orientation convention, see control/geometry.py). If
the body is nearer i (d_ri < d_rj) the term points from j toward i: the centre moves toward the
body.

The integral term sums P, not the whole output (DESIGN.md): eq. 4.15 read literally,
v(t) = P(t) + (1/gamma) sum_{tau<t} v(tau), feeds its own output back and has no steady state for a
body at constant velocity; summing P gives a PI controller on the position error, whose integral
settles at the body's velocity: zero steady-state error on a straight line (thesis 5.2.2).
:func:`literal_tracking_velocity` keeps the literal reading for the test that shows the difference.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from fleetctl.control.limits import saturate_norm

__all__ = [
    "LiteralTrackingState",
    "TrackingState",
    "literal_tracking_velocity",
    "tracking_pair_scale",
    "tracking_proportional_ne",
    "tracking_velocity_ne",
]


def tracking_proportional_ne(
    range_m: NDArray[np.float64],
    unit_ne: NDArray[np.float64],
    beta: float,
    valid: NDArray[np.bool_] | None = None,
) -> NDArray[np.float64]:
    """The proportional tracking velocity P (north, east) (eq. 4.14).

    ``range_m[i]``: the range from vehicle i to the body's tag; ``unit_ne[i, j]``: unit vector from
    i toward j. Only vehicles with a ``valid`` range take part.
    """
    n = len(range_m)
    ok = np.isfinite(range_m) if valid is None else (np.asarray(valid, bool) & np.isfinite(range_m))
    r = np.where(ok, range_m, 0.0)
    diff = r[:, None] - r[None, :]
    diff = np.where(ok[:, None] & ok[None, :] & ~np.eye(n, dtype=bool), diff, 0.0)
    return np.einsum("ij,ijk->k", diff, unit_ne) / beta


THESIS_PAIRS = 12  # ordered pairs of the thesis's four vehicles: the sum of eq. 4.14 at table 5.1


def tracking_pair_scale(n_vehicles: int) -> float:
    """The factor on eq. 4.14 for a fleet of ``n_vehicles``: 1 up to four vehicles (the thesis),
    12 / (N (N - 1)) beyond.

    The double sum of eq. 4.14 has N (N - 1) terms, so at table 5.1's beta its loop gain grows as
    N^2: 16 vehicles would track with 20 times the gain of four and chatter between +-v_max.
    Scaled by 12 / (N (N - 1)) the sum is the mean over the pairs times the four vehicles' 12, and
    the gain near the centre stays about 2 /s for any N (tests/test_formations.py).
    """
    pairs = n_vehicles * (n_vehicles - 1)
    return 1.0 if pairs <= THESIS_PAIRS else THESIS_PAIRS / pairs


@dataclass(frozen=True, slots=True)
class TrackingState:
    """The integral term (1/gamma) sum_{tau<t} P(tau), north and east, in m/s."""

    integral_n_m_s: float = 0.0
    integral_e_m_s: float = 0.0

    @property
    def integral_ne(self) -> NDArray[np.float64]:
        return np.array([self.integral_n_m_s, self.integral_e_m_s])


def tracking_velocity_ne(
    proportional_ne: NDArray[np.float64],
    state: TrackingState,
    gamma: float,
    v_max: float,
    ranges_fresh: bool = True,
    *,
    feedforward_ne: NDArray[np.float64] | None = None,
    integrate: bool = True,
) -> tuple[NDArray[np.float64], TrackingState]:
    """v_track(t) = P(t) + (1/gamma) sum_{tau<t} P(tau) (eq. 4.15 on P), and the next state.

    Anti-windup: the integral is clamped to ``v_max`` and does not grow while the output is
    saturated. With stale tag ranges the output is zero and the integral is frozen.
    ``feedforward_ne``: added to the output (control/feedforward.py); None for the thesis law.
    ``integrate``: False holds the integral (the feed-forward tracker, while the body manoeuvres).
    """
    if not ranges_fresh:
        return np.zeros(2), state
    integral = state.integral_ne
    output = proportional_ne + integral
    if feedforward_ne is not None:
        output = output + feedforward_ne
    saturated = np.linalg.norm(output) > v_max
    if integrate and not saturated:
        integral = saturate_norm(integral + proportional_ne / gamma, v_max)
    return saturate_norm(output, v_max), TrackingState(float(integral[0]), float(integral[1]))


@dataclass(frozen=True, slots=True)
class LiteralTrackingState:
    """Sum of all past outputs, for the literal reading of eq. 4.15."""

    output_sum_n_m_s: float = 0.0
    output_sum_e_m_s: float = 0.0


def literal_tracking_velocity(
    proportional_ne: NDArray[np.float64], state: LiteralTrackingState, gamma: float
) -> tuple[NDArray[np.float64], LiteralTrackingState]:
    """Eq. 4.15 read literally: v(t) = P(t) + (1/gamma) sum_{tau<t} v(tau). Not used in flight."""
    past = np.array([state.output_sum_n_m_s, state.output_sum_e_m_s])
    v = proportional_ne + past / gamma
    total = past + v
    return v, LiteralTrackingState(float(total[0]), float(total[1]))
