"""Each vehicle's laser held against PX4's altitude: which height the laws fly by, and which the
ceiling and the floor are judged on.

The altitude law flies by the laser (eq. 4.7), so no check that guards the laser's consequences may
read the laser alone: seen on real PX4, a laser stuck at 1.2 m climbed a vehicle through a 30 m
ceiling judged on that laser, and one stuck at 9 m flew it into the ground. PX4's relative altitude
(EKF2) is the second source, and not a precise one: in healthy hovers on PX4 v1.15 SITL (SIH) it
wandered up to 2.6 m from the laser within 20 s, and PX4's vertical velocity carried a bias of
0.1-0.3 m/s while SIH's laser held one centimetre value for seconds (docs/safety.md). So a laser
is distrusted, for the rest of the flight, when

- it disagrees with PX4's altitude by more than ``[safety] laser_alt_margin_m`` (3.5 m: above that
  wander) for :data:`DISAGREE_PERSIST_S` (a stray reading, a person under the vehicle, is not
  enough), or
- it is stuck: its reading stays within :data:`STUCK_TOLERANCE_M` of one value for
  :data:`STUCK_AFTER_S` while fleetctl commanded a climb or descent of at least
  :data:`STUCK_COMMAND_M_S` on average and PX4's own vertical velocity says the vehicle moved more
  than :data:`STUCK_CLIMB_M` that way. A laser stuck off ``h_des`` makes the altitude law command
  that climb, which PX4 flies and a working laser would see. PX4's velocity bias alone never makes
  a steady laser stuck: on SITL it reached 0.3 m/s, with the law commanding as much (the vehicle,
  truly hovering, kept its laser at one value while PX4 flew its biased estimate at the command).
  A laser stuck within ``STUCK_COMMAND_M_S / k_h`` (0.5 m) of ``h_des`` commands too slow a climb
  for that, so also
- it is stuck when its reading stays within :data:`STUCK_TOLERANCE_M` of one value for
  :data:`STUCK_AFTER_S` while PX4's altitude moved :data:`STUCK_DRIFT_M` or more since the
  reading froze, whatever was commanded. SIH's healthy laser held one value for up to 2.2 s,
  while PX4's velocity bias (0.3 m/s) can move PX4's altitude 0.66 m in that time: 1 m is above
  it. The laser stuck near ``h_des`` makes the law command a slow climb or descent, and the
  vehicle drifts at most that metre (and PX4's velocity lag after) by PX4's altitude before it is
  named (docs/safety.md); or
- it is noisy: from one reading to the next it jumps, beyond what PX4's vertical velocity explains,
  by more than :data:`NOISE_M` on a running average (a TeraRanger Evo's noise is a few centimetres,
  SENSORS.md; one step off a kerb or a person's head moves the average by a fifth of the step).

While a laser disagrees beyond the margin, before it is distrusted, the laws already take PX4's
altitude: a laser stuck at 9 m at 4 m was flown down at 2 m/s for the 0.25 s before, and PX4's
velocity lag took the vehicle 1.5 m under ``h_des``.

The tests run only above :data:`CHECKED_ABOVE_M` by PX4's altitude: nearer the ground a laser reads
"too close", and there the floor and the ground-contact failsafes watch. Once distrusted, the laws
take PX4's altitude for that vehicle. The ceiling reads the higher and the floor the lower of PX4's
altitude and the laser while it is fresh, distrusted or not: the worse of the two, always (a laser
wrongly distrusted, PX4's altitude wandering, still guards them).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from fleetctl.control.finite import nan_to_zero

__all__ = [
    "DISAGREE_PERSIST_S",
    "STUCK_AFTER_S",
    "HeightCrossCheck",
    "Heights",
    "LaserDistrust",
    "VerticalMotion",
]

DISAGREE_PERSIST_S = 0.25  # five ticks at 20 Hz, a reading and a half of PX4's 5 Hz DISTANCE_SENSOR
STUCK_TOLERANCE_M = 0.01  # PX4's DISTANCE_SENSOR is in whole centimetres (MAVLink common.xml)
STUCK_AFTER_S = 0.5  # two or three of PX4's 5 Hz readings, ten of a serial Evo's at 20 Hz
STUCK_CLIMB_M = 0.3  # 0.3 s and 0.15 m judged a healthy SIH laser stuck right after the climb (docs/safety.md)
STUCK_COMMAND_M_S = 0.5  # above PX4 SITL's vertical velocity bias (0.3 m/s), measured (docs/safety.md)
STUCK_DRIFT_M = 1.0  # PX4's altitude moved this much under a steady reading: 0.3 m/s bias x 2.2 s hold = 0.66 m
CHECKED_ABOVE_M = 1.0
NOISE_M = 0.4  # the running mean of a reading's unexplained jump that makes a laser noisy
NOISE_JUMP_CAP_M = 1.0  # one jump counts at most this much: a single step (a wall, a stuck laser's first) is no noise
NOISE_WEIGHT = 0.2  # of each new reading in that mean: about the last five
NOISE_READINGS = 5  # judged after this many readings


@dataclass(frozen=True, slots=True)
class LaserDistrust:
    """A laser distrusted this tick: its vehicle's index, and why, for the event."""

    vehicle: int
    reason: str


@dataclass(frozen=True, slots=True)
class VerticalMotion:
    """What says each vehicle moved vertically: PX4's relative altitude (m above home) and vertical
    velocity (m/s, down), and the vertical velocity fleetctl last commanded (m/s, down; 0 when none)."""

    alt_rel_m: NDArray[np.float64]
    vel_down_m_s: NDArray[np.float64]
    commanded_down_m_s: NDArray[np.float64]


@dataclass(frozen=True, slots=True)
class Heights:
    """One tick's heights (m above the ground or home): ``laws_m`` what the altitude law flies by;
    ``highest_m`` and ``lowest_m`` the worse of the two sources for the ceiling and the floor (NaN
    where neither has a value)."""

    laws_m: NDArray[np.float64]
    highest_m: NDArray[np.float64]
    lowest_m: NDArray[np.float64]
    distrusted_now: tuple[LaserDistrust, ...]


class HeightCrossCheck:
    """The per-vehicle state of the two tests above; ``margin_m`` is ``laser_alt_margin_m``."""

    def __init__(self, n: int, margin_m: float) -> None:
        self.margin_m = margin_m
        self.distrusted = np.zeros(n, bool)
        self._disagree_since_s = np.full(n, np.nan)
        self._steady_value_m = np.full(n, np.nan)  # the raw reading the laser has stayed at
        self._steady_since_s = np.full(n, np.nan)
        self._steady_alt_m = np.full(n, np.nan)  # PX4's altitude when the reading froze
        self._moved_m = np.zeros((2, n))  # climb since then: by PX4's velocity, and as commanded
        self._last_reading_m = np.full(n, np.nan)
        self._climb_since_reading_m = np.zeros(n)  # by PX4's velocity
        self._jump_m = np.zeros(n)  # running mean of the readings' unexplained jumps
        self._readings = np.zeros(n, int)
        self._last_s = np.nan

    def update(
        self, now_s: float, laser_m: NDArray[np.float64], raw_m: NDArray[np.float64], motion: VerticalMotion
    ) -> Heights:
        """``laser_m``: each laser's height this tick, NaN when stale or invalid; ``raw_m`` its latest
        reading as it came (not carried to the tick)."""
        alt_m = motion.alt_rel_m
        dt = 0.0 if np.isnan(self._last_s) else now_s - self._last_s
        self._last_s = now_s
        with np.errstate(invalid="ignore"):
            checked = np.isfinite(laser_m) & (alt_m > CHECKED_ABOVE_M) & ~self.distrusted
            apart = checked & (np.abs(laser_m - alt_m) > self.margin_m)
        self._disagree_since_s = np.where(apart, np.fmin(self._disagree_since_s, now_s), np.nan)
        found: list[LaserDistrust] = []
        for i in np.flatnonzero(apart & (now_s - self._disagree_since_s >= DISAGREE_PERSIST_S - 1e-9)):
            found.append(LaserDistrust(int(i), (
                f"laser reads {laser_m[i]:.2f} m, PX4's altitude {alt_m[i]:.2f} m (margin {self.margin_m:g} m)"
            )))
        climbed = -np.stack([motion.vel_down_m_s, motion.commanded_down_m_s]) * dt
        found += self._stuck(now_s, np.where(checked, raw_m, np.nan), climbed, alt_m)
        found += self._noisy(np.where(checked, raw_m, np.nan), climbed[0], {d.vehicle for d in found})
        for d in found:
            self.distrusted[d.vehicle] = True
        trusted = np.isfinite(laser_m) & ~self.distrusted
        flown = trusted & ~apart  # a reading past the margin is not flown by, not even before it is distrusted
        return Heights(
            laws_m=np.where(flown, laser_m, alt_m),
            highest_m=np.fmax(alt_m, laser_m),
            lowest_m=np.fmin(alt_m, laser_m),
            distrusted_now=tuple(found),
        )

    def _noisy(
        self, reading_m: NDArray[np.float64], climbed_m: NDArray[np.float64], told: set[int]
    ) -> list[LaserDistrust]:
        """Lasers whose readings jump more than the vehicle moves (each new reading against the last)."""
        self._climb_since_reading_m += nan_to_zero(climbed_m)
        with np.errstate(invalid="ignore"):
            new = np.isfinite(reading_m) & (reading_m != self._last_reading_m)
            jump = np.minimum(np.abs(reading_m - self._last_reading_m - self._climb_since_reading_m), NOISE_JUMP_CAP_M)
        counted = new & np.isfinite(jump)
        self._jump_m = np.where(counted, (1 - NOISE_WEIGHT) * self._jump_m + NOISE_WEIGHT * jump, self._jump_m)
        self._readings += counted
        self._last_reading_m = np.where(np.isfinite(reading_m), np.where(new, reading_m, self._last_reading_m), np.nan)
        self._climb_since_reading_m = np.where(new | ~np.isfinite(reading_m), 0.0, self._climb_since_reading_m)
        noisy = ~self.distrusted & (self._readings >= NOISE_READINGS) & (self._jump_m > NOISE_M)
        return [
            LaserDistrust(int(i), f"laser noisy: its readings jump {self._jump_m[i]:.2f} m on average beyond "
                                  "PX4's own climb")
            for i in np.flatnonzero(noisy) if int(i) not in told
        ]

    def _stuck(
        self, now_s: float, reading_m: NDArray[np.float64], climbed_m: NDArray[np.float64],
        alt_m: NDArray[np.float64],
    ) -> list[LaserDistrust]:
        """Lasers whose reading has not moved while the vehicle did: by PX4's velocity as commanded,
        or by PX4's altitude whatever was commanded."""
        with np.errstate(invalid="ignore"):
            moved = ~(np.abs(reading_m - self._steady_value_m) <= STUCK_TOLERANCE_M)  # NaN on either side: moved
        self._steady_value_m = np.where(moved, reading_m, self._steady_value_m)
        self._steady_since_s = np.where(moved, now_s, self._steady_since_s)
        self._steady_alt_m = np.where(moved, alt_m, self._steady_alt_m)
        self._moved_m = np.where(moved, 0.0, self._moved_m + nan_to_zero(climbed_m))
        px4_m, commanded_m = self._moved_m
        held_s = now_s - self._steady_since_s
        drift_m = alt_m - self._steady_alt_m
        with np.errstate(invalid="ignore"):
            commanded = np.abs(commanded_m) >= STUCK_COMMAND_M_S * held_s
            followed = (np.sign(px4_m) == np.sign(commanded_m)) & (np.abs(px4_m) > STUCK_CLIMB_M)
            drifted = np.abs(drift_m) >= STUCK_DRIFT_M
            stuck = ~self.distrusted & (held_s >= STUCK_AFTER_S) & ((commanded & followed) | drifted)
        out = []
        for i in np.flatnonzero(stuck):
            if commanded[i] and followed[i]:
                how = f"PX4 {'climbed' if px4_m[i] > 0 else 'descended'} {abs(px4_m[i]):.2f} m as commanded"
            else:
                how = f"PX4's altitude moved {drift_m[i]:+.2f} m"
            out.append(LaserDistrust(int(i), (
                f"laser reads {self._steady_value_m[i]:.2f} m unchanged for {held_s[i]:.1f} s while {how}"
            )))
        return out
