"""Each vehicle's UWB module held against GNSS: which modules the laws may still range with.

The swarm law takes pair distances from UWB (eq. 4.4) and the tracker the target ranges; GNSS
gives every pair distance too, but not the target's. A single pair that disagrees with GNSS is most
likely a non-line-of-sight reading (biased long by 0.3-1.5 m, SENSORS.md): the range gate
(``estimation/ranging.py``) takes most of those out, the separation guard reads the smaller of the
two, and the pair is a warning (``failsafe.py``). A module that lies (stuck, offset, noisy) makes
every pair it is part of disagree: two-way ranging needs both ends. So a vehicle whose fresh pairs
disagree with GNSS by more than ``[safety] uwb_gnss_margin_m``, more of them than agree and more
than any other vehicle's, on most of the last ticks (a smoothed share above :data:`DISTRUST_SHARE`),
has its module distrusted for the rest of the flight: its pair ranges give way to GNSS and its
target range is left out of the body's estimate. With RTK GNSS (pair error about 0.07 m, 1 sigma)
the default margin of 1 m is 14 sigma; with a metre-class receiver raise the margin (docs).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

__all__ = ["DISTRUST_SHARE", "UwbCrossCheck", "UwbDistrust"]

SMOOTHING = 0.1  # the share's weight of this tick: about the last ten ticks (0.5 s at 20 Hz)
DISTRUST_SHARE = 0.5  # a module suspect on about 7 ticks in a row, or on most ticks of a noisy stretch


@dataclass(frozen=True, slots=True)
class UwbDistrust:
    vehicle: int
    reason: str


class UwbCrossCheck:
    def __init__(self, n: int, margin_m: float) -> None:
        self.margin_m = margin_m
        self.distrusted = np.zeros(n, bool)
        self._share = np.zeros(n)

    def update(
        self, pair_range_m: NDArray[np.float64], gnss_distance_m: NDArray[np.float64], height_m: NDArray[np.float64]
    ) -> list[UwbDistrust]:
        """``pair_range_m``: fused N x N UWB ranges (NaN: none); ``gnss_distance_m`` the horizontal
        GNSS distances; ``height_m`` each vehicle's height (the 3-D GNSS distance is compared)."""
        dh = height_m[:, None] - height_m[None, :]
        gnss_3d = np.hypot(gnss_distance_m, dh)
        trusted = ~self.distrusted
        with np.errstate(invalid="ignore"):
            fresh = np.isfinite(pair_range_m) & np.isfinite(gnss_3d) & trusted[:, None] & trusted[None, :]
            apart = fresh & (np.abs(pair_range_m - gnss_3d) > self.margin_m)
        n_fresh, n_apart = fresh.sum(axis=1), apart.sum(axis=1)
        suspect = (n_fresh >= 2) & (2 * n_apart > n_fresh) & (n_apart == n_apart.max())
        self._share = (1.0 - SMOOTHING) * self._share + SMOOTHING * suspect
        found = []
        for i in np.flatnonzero(trusted & (self._share > DISTRUST_SHARE)):
            j = np.flatnonzero(apart[i])
            worst = j[np.argmax(np.abs(pair_range_m[i, j] - gnss_3d[i, j]))]
            found.append(UwbDistrust(int(i), (
                f"UWB disagrees with GNSS on {n_apart[i]} of its {n_fresh[i]} pairs "
                f"(e.g. {pair_range_m[i, worst]:.2f} m "
                f"against {gnss_3d[i, worst]:.2f} m; margin {self.margin_m:g} m)"
            )))
            self.distrusted[i] = True
        return found
