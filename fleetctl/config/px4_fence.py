"""PX4's own fence, derived from ``[safety]``: the second net under fleetctl's ceiling and geofence.

fleetctl's fence is a circle of ``geofence_radius_m`` about the fleet's centre at takeoff and a
ceiling of ``max_altitude_m`` (judged on the worse of the laser and PX4's altitude). PX4's is
``GF_MAX_HOR_DIST`` about each vehicle's *home* (where it arms: ``COM_HOME_EN`` 1, PX4's default)
and ``GF_MAX_VER_DIST`` above it, judged on PX4's own position estimate, with ``GF_ACTION`` on a
breach (PX4 v1.15 navigator ``Geofence::isCloserThanMaxDistToHome`` / ``isBelowMaxAltitude``).

The margins make fleetctl's check trip first and PX4's only when fleetctl did not:

- fleetctl sees a breach at most two loop periods late (the tick's telemetry is up to a period
  old, and the check runs once a tick), and its Hold takes :data:`LINK_LATENCY_S` to reach PX4;
- the vehicle, at most at ``max_speed_*``, then brakes at PX4's limits (Hold is PX4's auto
  mode: ``MPC_ACC_HOR`` 3 m/s^2 and ``MPC_JERK_AUTO`` 4 m/s^3 horizontally, ``MPC_ACC_DOWN_MAX``
  3 m/s^2 to stop a climb: PX4 v1.15 defaults, mc_pos_control_params), or at fleetctl's own
  ``max_accel_m_s2`` if that is lower;
- a tolerance covers what moves between ``params apply`` and the takeoff (a vehicle set down
  again, GNSS drift): :data:`HORIZONTAL_TOLERANCE_M`, :data:`VERTICAL_TOLERANCE_M`.

Horizontally PX4's fence is about home, fleetctl's about the centre: a vehicle whose home is r
from the centre is at most ``geofence_radius_m + r`` from its home while inside fleetctl's fence
(triangle inequality), so ``GF_MAX_HOR_DIST`` is that plus the margin. ``params apply`` sets the
middle of the band preflight accepts, rounded up to whole metres (:func:`px4_fence_band`).

PX4 checks its fence every 0.2 s on the current position (navigator ``geofence_breach_check``,
``GEOFENCE_CHECK_INTERVAL_US`` 200000; ``GF_PREDICT`` 0, the v1.15 default, predicts nothing), so
when fleetctl is gone a climbing vehicle stops about ``v * 0.2 s`` plus its braking distance above
``GF_MAX_VER_DIST``: measured on PX4 v1.15.4 SITL, 13.8 m with ``GF_MAX_VER_DIST = 12`` (1.8 m;
this model says 1.8 m at 2 m/s).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from enum import IntEnum

import numpy as np
from numpy.typing import ArrayLike

from fleetctl.config.actions import FleetAction
from fleetctl.config.schema import MissionConfig, SafetyConfig

__all__ = [
    "FENCE_ACTION_OF",
    "HORIZONTAL_TOLERANCE_M",
    "LINK_LATENCY_S",
    "PX4_ACC_DOWN_MAX_M_S2",
    "PX4_ACC_HOR_M_S2",
    "PX4_GEOFENCE_PERIOD_S",
    "PX4_JERK_AUTO_M_S3",
    "VERTICAL_TOLERANCE_M",
    "FenceBand",
    "GfAction",
    "Px4FenceBands",
    "braking_distance_m",
    "fences_at_rest",
    "px4_fence_bands",
    "reaction_time_s",
]

LINK_LATENCY_S = 0.1  # fleetctl's Hold on its way to PX4 over a telemetry radio, and PX4's mode switch
PX4_ACC_HOR_M_S2 = 3.0  # MPC_ACC_HOR: PX4's horizontal acceleration in auto modes (Hold)
PX4_JERK_AUTO_M_S3 = 4.0  # MPC_JERK_AUTO
PX4_ACC_DOWN_MAX_M_S2 = 3.0  # MPC_ACC_DOWN_MAX: the downward acceleration that stops a climb
PX4_GEOFENCE_PERIOD_S = 0.2  # navigator: GEOFENCE_CHECK_INTERVAL_US
HORIZONTAL_TOLERANCE_M = 2.0  # a vehicle set down again, or GNSS drift, between params apply and takeoff
VERTICAL_TOLERANCE_M = 1.0  # PX4's altitude estimate moving while fleetctl's sample travels


class GfAction(IntEnum):
    """PX4's ``GF_ACTION`` (geofence_params.c, v1.15; default 2 Hold)."""

    NONE = 0
    WARNING = 1
    HOLD = 2
    RETURN = 3
    TERMINATE = 4
    LAND = 5


# [safety] px4_fence_action -> GF_ACTION
FENCE_ACTION_OF = {FleetAction.HOLD: GfAction.HOLD, FleetAction.LAND: GfAction.LAND}


@dataclass(frozen=True, slots=True)
class FenceBand:
    """One PX4 fence distance: ``low`` and ``high`` bound what preflight accepts (metres), ``apply``
    is what ``params apply`` sets, ``fleetctl_m`` fleetctl's own limit as seen from home, ``stop_m``
    the stopping distance past it."""

    fleetctl_m: float
    stop_m: float
    tolerance_m: float

    @property
    def low(self) -> float:
        return self.fleetctl_m + self.stop_m

    @property
    def apply(self) -> float:
        return float(math.ceil(self.low + self.tolerance_m))

    @property
    def high(self) -> float:
        return self.apply + self.tolerance_m


@dataclass(frozen=True, slots=True)
class Px4FenceBands:
    """What one vehicle's PX4 fence should be: ``GF_MAX_HOR_DIST``, ``GF_MAX_VER_DIST``, ``GF_ACTION``."""

    horizontal: FenceBand
    vertical: FenceBand
    action: GfAction

    def applied(self) -> dict[str, int | float]:
        """The values ``params apply`` sets, by parameter name."""
        return {
            "GF_MAX_HOR_DIST": self.horizontal.apply,
            "GF_MAX_VER_DIST": self.vertical.apply,
            "GF_ACTION": int(self.action),
        }


def reaction_time_s(mission: MissionConfig) -> float:
    """From a breach to PX4 braking on fleetctl's Hold: two loop periods and the link's latency."""
    return 2.0 / mission.rate_hz + LINK_LATENCY_S


def braking_distance_m(speed_m_s: float, accel_m_s2: float, jerk_m_s3: float) -> float:
    """Distance to stop from ``speed_m_s`` with acceleration and jerk limited (PX4's jerk-limited
    trajectory): a trapezoidal acceleration profile, or a triangular one when the speed is too
    low to reach ``accel_m_s2`` (``speed < accel^2 / jerk``)."""
    if speed_m_s <= 0:
        return 0.0
    if speed_m_s >= accel_m_s2**2 / jerk_m_s3:
        return speed_m_s**2 / (2.0 * accel_m_s2) + speed_m_s * accel_m_s2 / (2.0 * jerk_m_s3)
    return speed_m_s * math.sqrt(speed_m_s / jerk_m_s3)


def px4_fence_bands(safety: SafetyConfig, mission: MissionConfig, home_from_centre_m: float) -> Px4FenceBands:
    """The fence for a vehicle whose home is ``home_from_centre_m`` from the fleet's centre."""
    reaction = reaction_time_s(mission)
    a_h = min(safety.max_accel_m_s2, PX4_ACC_HOR_M_S2)
    a_v = min(safety.max_accel_m_s2, PX4_ACC_DOWN_MAX_M_S2)
    stop_h = safety.max_speed_h_m_s * reaction + braking_distance_m(safety.max_speed_h_m_s, a_h, PX4_JERK_AUTO_M_S3)
    stop_v = safety.max_speed_v_m_s * reaction + braking_distance_m(safety.max_speed_v_m_s, a_v, PX4_JERK_AUTO_M_S3)
    return Px4FenceBands(
        horizontal=FenceBand(safety.geofence_radius_m + home_from_centre_m, stop_h, HORIZONTAL_TOLERANCE_M),
        vertical=FenceBand(safety.max_altitude_m, stop_v, VERTICAL_TOLERANCE_M),
        action=FENCE_ACTION_OF[safety.px4_fence_action],
    )


def fences_at_rest(safety: SafetyConfig, mission: MissionConfig, positions_ne_m: ArrayLike) -> list[Px4FenceBands]:
    """Each vehicle's fence with its home where it stands, ``positions_ne_m`` (N x 2, metres north and
    east in any local frame), and the fleet's centre their mean: the simulator's and the tests' way
    to a fleet as ``params apply`` leaves it."""
    ne = np.asarray(positions_ne_m, dtype=float).reshape(-1, 2)
    offsets = np.hypot(*(ne - ne.mean(axis=0)).T)
    return [px4_fence_bands(safety, mission, float(r)) for r in offsets]
