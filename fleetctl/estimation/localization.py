"""Where the reference body is, from the vehicles' UWB ranges to its tag.

Each tick: a fix by multilateration with outlier gating (thesis eq. 3.1-3.4,
:mod:`fleetctl.estimation.multilateration`), then a constant-velocity Kalman filter that smooths the
fixes and estimates the body's velocity; beside it, on the same accepted fixes, two IMM filters
(:mod:`fleetctl.estimation.manoeuvre`): one whose weights say whether the body manoeuvres, one whose
velocity the feed-forward tracker uses. Pure: arrays
and a frozen state in, an estimate and the new state out; no I/O, no clock (the caller passes the
time).

Frames and units: anchors are the vehicles' horizontal positions in a local frame, ``(north,
east)`` metres (the caller converts GNSS with :class:`fleetctl.geo.LocalFrame`); heights are
above the ground (the lasers); ranges are the 3-D UWB distances vehicle -> tag, NaN where stale.

A fix whose horizontal dilution of precision exceeds ``max_hdop`` is not used (anchors nearly on
one line). The filter gates a fix on its Mahalanobis innovation; after ``max_rejections``
rejections in a row it is re-seeded from the fix. Without an accepted fix for ``max_coast_s`` the
estimate is ``None`` and the filter starts afresh.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import ArrayLike, NDArray

from fleetctl.estimation.manoeuvre import FEEDFORWARD_VELOCITY, ManoeuvreParams, ManoeuvreState, imm_step
from fleetctl.estimation.multilateration import Fix, multilaterate
from fleetctl.flightlog import rounded

if TYPE_CHECKING:
    from fleetctl.config import FleetConfig
    from fleetctl.geo import LocalFrame

__all__ = [
    "LocalizerParams",
    "LocalizerState",
    "TargetEstimate",
    "estimate_record",
    "estimate_target",
]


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
    manoeuvre: ManoeuvreParams = field(default_factory=ManoeuvreParams)  # the IMM whose weights say "manoeuvring"
    feedforward: ManoeuvreParams = FEEDFORWARD_VELOCITY  # the IMM whose velocity the feed-forward tracker uses

    @classmethod
    def for_fleet(cls, target_altitude_m: float, min_vehicles: int) -> LocalizerParams:
        """The fleet file's two settings: the body's altitude, and the ranges a fix needs (at least 3)."""
        return cls(target_altitude_m=float(target_altitude_m), min_ranges=max(3, int(min_vehicles)))

    @classmethod
    def from_config(cls, config: FleetConfig) -> LocalizerParams:
        return cls.for_fleet(config.target.altitude_m, config.track.min_vehicles)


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
    manoeuvre: ManoeuvreState = field(default_factory=ManoeuvreState)  # the detector IMM (estimation/manoeuvre.py)
    velocity: ManoeuvreState = field(default_factory=ManoeuvreState)  # the feed-forward's velocity IMM

    @property
    def started(self) -> bool:
        return self.pos_ne_m is not None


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
    ff_vel_ne_m_s: tuple[float, float] = (math.nan, math.nan)  # the velocity IMM's (estimation/manoeuvre.py)
    ff_accel_ne_m_s2: tuple[float, float] = (0.0, 0.0)  # the velocity IMM's acceleration
    manoeuvre_prob: float = math.nan  # the detector IMM's weight on its manoeuvre model


# the 4 x 4 process noise is the 2 x 2 per-axis one times the 2 x 2 identity, built by indexing
_AXIS = np.array([0, 0, 1, 1])
_SAME_AXIS = np.kron(np.ones((2, 2)), np.eye(2))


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

    accepted, seeded = False, False
    last_fix, rejections = state.last_fix_t_s, state.rejections
    if fix is not None:
        if pos is None or vel is None or cov is None:
            pos, vel, cov, accepted, seeded = *_seed(fix, params), True, True
        else:
            corrected = _gated_update(pos, vel, cov, fix, params.innovation_gate)
            if corrected is not None:
                (pos, vel, cov), accepted = corrected, True
            elif rejections + 1 >= params.max_rejections:
                pos, vel, cov, accepted, seeded = *_seed(fix, params), True, True
            else:
                rejections += 1
        if accepted:
            last_fix, rejections = t_s, 0

    if pos is None or vel is None or cov is None or not t_s - last_fix <= params.max_coast_s:
        return None, LocalizerState()
    # the IMMs start with the filter, and then take no fix from which a range was dropped
    clean = fix if accepted and fix is not None and (seeded or not fix.rejected) else None
    manoeuvre = imm_step(ManoeuvreState() if seeded else state.manoeuvre, clean, t_s, params.manoeuvre)
    velocity = imm_step(ManoeuvreState() if seeded else state.velocity, clean, t_s, params.feedforward)
    ff_vel, ff_acc = velocity.velocity_ne, velocity.accel_ne
    new_state = LocalizerState(t_s, pos, vel, cov, last_fix, rejections, manoeuvre, velocity)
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
        ff_vel_ne_m_s=(math.nan, math.nan) if ff_vel is None else (float(ff_vel[0]), float(ff_vel[1])),
        ff_accel_ne_m_s2=(0.0, 0.0) if ff_acc is None else (float(ff_acc[0]), float(ff_acc[1])),
        manoeuvre_prob=manoeuvre.manoeuvre_prob,
    )
    return estimate, new_state


def _gated_update(
    pos: NDArray[np.float64], vel: NDArray[np.float64], cov: NDArray[np.float64], fix: Fix, gate: float
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]] | None:
    """The Kalman update of position, velocity and covariance with the fix (a position measurement),
    or None when the fix's squared Mahalanobis innovation is above ``gate``."""
    innovation = fix.pos_ne_m - pos
    s = cov[:2, :2] + fix.cov_ne_m2
    if float(innovation @ np.linalg.solve(s, innovation)) > gate:
        return None
    gain = np.linalg.solve(s, cov[:2, :]).T  # 4 x 2: P H^T S^-1 (S symmetric)
    x = np.concatenate([pos, vel]) + gain @ innovation
    cov = cov - gain @ cov[:2, :]
    return x[:2], x[2:], 0.5 * (cov + cov.T)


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
    q = q1[_AXIS][:, _AXIS] * _SAME_AXIS  # np.kron(q1, np.eye(2)), the same products: order (n, e, vn, ve)
    cov = f @ state.cov_m @ f.T + q
    return state.pos_ne_m + dt * state.vel_ne_m_s, state.vel_ne_m_s.copy(), cov


def _seed(
    fix: Fix, params: LocalizerParams
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    cov = np.zeros((4, 4))
    cov[:2, :2] = fix.cov_ne_m2
    cov[2:, 2:] = np.eye(2) * params.initial_speed_sigma_m_s**2
    return fix.pos_ne_m.copy(), np.zeros(2), cov


def estimate_record(estimate: TargetEstimate | None, frame: LocalFrame) -> dict[str, float | None] | None:
    """The flight log's ``target_estimate``: ``{"lat", "lon", "sigma_m", "vn", "ve", "imm_vn", "imm_ve",
    "manoeuvre"}`` (deg, m, m/s; ``vn``/``ve`` the Kalman filter's, ``imm_*`` the velocity IMM's, which
    the feed-forward tracker uses, ``manoeuvre`` the detector IMM's manoeuvre probability; null when not run)."""
    if estimate is None:
        return None
    lat, lon, _ = frame.to_geodetic(estimate.north_m, estimate.east_m, 0.0)
    return {
        "lat": round(float(lat), 8),
        "lon": round(float(lon), 8),
        "sigma_m": round(estimate.sigma_m, 3),
        "vn": round(estimate.vn_m_s, 3),
        "ve": round(estimate.ve_m_s, 3),
        "imm_vn": rounded(estimate.ff_vel_ne_m_s[0], 3),
        "imm_ve": rounded(estimate.ff_vel_ne_m_s[1], 3),
        "manoeuvre": rounded(estimate.manoeuvre_prob, 3),
    }
