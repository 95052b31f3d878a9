"""Each vehicle's UWB module held against GNSS: which modules the laws may still range with.

The swarm law takes pair distances from UWB (eq. 4.4) and the tracker the target ranges; GNSS
gives every pair distance too, but not the target's. A single pair that disagrees with GNSS is most
likely a non-line-of-sight reading (biased long by 0.3-1.5 m, SENSORS.md): the range gate
(``estimation/ranging.py``) takes most of those out, the separation guard reads the smaller of the
two, and the pair is a warning (``failsafe.py``). A module that lies (stuck, offset, noisy) makes
every pair it is part of disagree: two-way ranging needs both ends. So a vehicle whose fresh pairs
disagree with GNSS by more than ``[safety] uwb_gnss_margin_m`` or that the range gate keeps
rejecting (a noisy module: most of its readings never pass the gate), more of them than agree and
more than any other vehicle's, on most of the last ticks (a smoothed share above :data:`DISTRUST_SHARE`),
has its module distrusted for the rest of the flight: its pair ranges give way to GNSS and its
target range is left out of the body's estimate. With RTK GNSS (pair error about 0.07 m, 1 sigma)
the default margin of 1 m is 14 sigma; with a metre-class receiver raise the margin (docs).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

__all__ = ["DISTRUST_SHARE", "GATED_IN_A_ROW", "PairRanges", "UwbCrossCheck", "UwbDistrust"]

SMOOTHING = 0.2  # the share's weight of this tick: about the last five ticks (a quarter second at 20 Hz)
GATED_IN_A_ROW = 2  # rejections of a pair's stream in a row that count it as disagreeing (a noisy module)
DISTRUST_SHARE = 0.5  # a module suspect on 4 ticks in a row, or on most ticks of a noisy stretch


@dataclass(frozen=True, slots=True)
class PairRanges:
    """One tick's UWB pairs: ``range_m`` the fused N x N ranges (NaN: none fresh), ``gated`` the
    pairs whose ranges the range gate rejected :data:`GATED_IN_A_ROW` times in a row, either way."""

    range_m: NDArray[np.float64]
    gated: NDArray[np.bool_]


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
        self, pairs: PairRanges, gnss_distance_m: NDArray[np.float64], height_m: NDArray[np.float64]
    ) -> list[UwbDistrust]:
        """``pairs``: this tick's fused ranges and the pairs the range gate keeps rejecting;
        ``gnss_distance_m`` the horizontal GNSS distances; ``height_m`` each vehicle's height (the
        3-D GNSS distance is compared)."""
        dh = height_m[:, None] - height_m[None, :]
        gnss_3d = np.hypot(gnss_distance_m, dh)
        trusted = ~self.distrusted
        both = trusted[:, None] & trusted[None, :]
        with np.errstate(invalid="ignore"):
            fresh = np.isfinite(pairs.range_m) & np.isfinite(gnss_3d) & both
            apart = fresh & (np.abs(pairs.range_m - gnss_3d) > self.margin_m)
        gated = pairs.gated & ~fresh & both
        judged, bad = (fresh | gated).sum(axis=1), (apart | gated).sum(axis=1)
        suspect = (judged >= 2) & (2 * bad > judged) & (bad == bad.max())
        self._share = (1.0 - SMOOTHING) * self._share + SMOOTHING * suspect
        found = []
        for i in np.flatnonzero(trusted & (self._share > DISTRUST_SHARE)):
            off = np.flatnonzero(apart[i])
            example = ""
            if off.size:
                k = off[np.argmax(np.abs(pairs.range_m[i, off] - gnss_3d[i, off]))]
                example = f" (e.g. {pairs.range_m[i, k]:.2f} m against {gnss_3d[i, k]:.2f} m)"
            found.append(UwbDistrust(int(i), (
                f"UWB disagrees with GNSS, or is rejected by the range gate, on {bad[i]} of its {judged[i]} "
                f"pairs{example}; margin {self.margin_m:g} m"
            )))
            self.distrusted[i] = True
        return found
