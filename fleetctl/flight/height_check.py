"""Each vehicle's laser held against PX4's altitude: which height the laws fly by, and which the
ceiling and the floor are judged on.

The altitude law flies by the laser (eq. 4.7), so no check that guards the laser's consequences may
read the laser alone: seen on real PX4, a laser stuck at 1.2 m climbed a vehicle through a 30 m
ceiling judged on that laser, and one stuck at 9 m flew it into the ground. PX4's relative altitude
(EKF2: barometer, GNSS, accelerometers) is the second source. A laser is distrusted, for the rest of
the flight, when

- it disagrees with PX4's altitude by more than ``[safety] laser_alt_margin_m`` for
  :data:`DISAGREE_PERSIST_S` (a single stray reading, a person walking under the vehicle, is not
  enough), or
- its reading stays within :data:`STUCK_TOLERANCE_M` of one value for :data:`STUCK_AFTER_S` while
  the vehicle climbed or descended more than :data:`STUCK_CLIMB_M` by its own vertical velocity
  (a laser stuck near the true height, which no margin would catch).

Then the laws take PX4's altitude for that vehicle. The ceiling reads the higher and the floor the
lower of PX4's altitude and a laser still trusted and fresh: the worse of the two. A laser that is
disagreeing but not yet distrusted is left out of the floor, so that the short reading that is about
to be distrusted does not hold the fleet first.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

__all__ = ["DISAGREE_PERSIST_S", "STUCK_AFTER_S", "HeightCrossCheck", "Heights", "LaserDistrust", "Px4Altitude"]

DISAGREE_PERSIST_S = 0.25  # five ticks at 20 Hz, a reading and a half of PX4's 5 Hz DISTANCE_SENSOR
STUCK_TOLERANCE_M = 0.01  # PX4's DISTANCE_SENSOR is in whole centimetres (MAVLink common.xml)
STUCK_AFTER_S = 1.0
STUCK_CLIMB_M = 0.3


@dataclass(frozen=True, slots=True)
class LaserDistrust:
    """A laser distrusted this tick: its vehicle's index, and why, for the event."""

    vehicle: int
    reason: str


@dataclass(frozen=True, slots=True)
class Px4Altitude:
    """PX4's own height of each vehicle: relative altitude (m above home) and vertical velocity (m/s, down)."""

    alt_rel_m: NDArray[np.float64]
    vel_down_m_s: NDArray[np.float64]


@dataclass(frozen=True, slots=True)
class Heights:
    """One tick's heights (m above the ground or home): ``laws_m`` what the altitude law flies by;
    ``highest_m`` and ``lowest_m`` the worse of the two sources for the ceiling and the floor (NaN
    where neither has a value); ``laser_used`` where ``laws_m`` is the laser's."""

    laws_m: NDArray[np.float64]
    highest_m: NDArray[np.float64]
    lowest_m: NDArray[np.float64]
    laser_used: NDArray[np.bool_]
    distrusted_now: tuple[LaserDistrust, ...]


class HeightCrossCheck:
    """The per-vehicle state of the two tests above; ``margin_m`` is ``laser_alt_margin_m``."""

    def __init__(self, n: int, margin_m: float) -> None:
        self.margin_m = margin_m
        self.distrusted = np.zeros(n, bool)
        self._disagree_since_s = np.full(n, np.nan)
        self._steady_value_m = np.full(n, np.nan)  # the raw reading the laser has stayed at
        self._steady_since_s = np.full(n, np.nan)
        self._climb_m = np.zeros(n)  # vertical travel by PX4's velocity since the laser stayed there
        self._last_s = np.nan

    def update(
        self, now_s: float, laser_m: NDArray[np.float64], raw_m: NDArray[np.float64], px4: Px4Altitude
    ) -> Heights:
        """``laser_m``: each laser's height this tick, NaN when stale or invalid; ``raw_m`` its latest
        reading as it came (not carried to the tick); ``px4``: PX4's altitude and vertical velocity."""
        alt_m, climb_rate = px4.alt_rel_m, -px4.vel_down_m_s
        dt = 0.0 if np.isnan(self._last_s) else now_s - self._last_s
        self._last_s = now_s
        both = np.isfinite(laser_m) & np.isfinite(alt_m) & ~self.distrusted
        with np.errstate(invalid="ignore"):
            apart = both & (np.abs(laser_m - alt_m) > self.margin_m)
        self._disagree_since_s = np.where(apart, np.fmin(self._disagree_since_s, now_s), np.nan)
        found: list[LaserDistrust] = []
        for i in np.flatnonzero(apart & (now_s - self._disagree_since_s >= DISAGREE_PERSIST_S - 1e-9)):
            found.append(LaserDistrust(int(i), (
                f"laser reads {laser_m[i]:.2f} m, PX4's altitude {alt_m[i]:.2f} m (margin {self.margin_m:g} m)"
            )))
        found += self._stuck(now_s, np.where(np.isfinite(laser_m), raw_m, np.nan), climb_rate * dt)
        for d in found:
            self.distrusted[d.vehicle] = True
        trusted = np.isfinite(laser_m) & ~self.distrusted
        suspect = np.isfinite(self._disagree_since_s)
        laws = np.where(trusted, laser_m, alt_m)
        return Heights(
            laws_m=laws,
            highest_m=np.fmax(alt_m, np.where(trusted, laser_m, np.nan)),
            lowest_m=np.fmin(alt_m, np.where(trusted & ~suspect, laser_m, np.nan)),
            laser_used=trusted,
            distrusted_now=tuple(found),
        )

    def _stuck(self, now_s: float, reading_m: NDArray[np.float64], climbed_m: NDArray[np.float64]) -> list[LaserDistrust]:
        """Lasers whose reading has not moved while the vehicle did."""
        with np.errstate(invalid="ignore"):
            moved = ~(np.abs(reading_m - self._steady_value_m) <= STUCK_TOLERANCE_M)  # NaN on either side: moved
        self._steady_value_m = np.where(moved, reading_m, self._steady_value_m)
        self._steady_since_s = np.where(moved, now_s, self._steady_since_s)
        self._climb_m = np.where(moved, 0.0, self._climb_m + np.nan_to_num(climbed_m))
        held_s = now_s - self._steady_since_s
        stuck = ~self.distrusted & (held_s >= STUCK_AFTER_S) & (np.abs(self._climb_m) > STUCK_CLIMB_M)
        return [
            LaserDistrust(int(i), (
                f"laser reads {self._steady_value_m[i]:.2f} m unchanged for {held_s[i]:.1f} s while PX4 "
                f"{'climbed' if self._climb_m[i] > 0 else 'descended'} {abs(self._climb_m[i]):.2f} m"
            ))
            for i in np.flatnonzero(stuck)
        ]
