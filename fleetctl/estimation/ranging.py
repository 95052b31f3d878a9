"""From raw UWB ranges to what the control laws use: outliers out, stale readings aged out.

Outlier rejection: non-line-of-sight ranges come out biased long by tens of centimetres to metres
(SENSORS.md). Each stream (vehicle i's module to node k) keeps an alpha-beta tracker of the range
and its rate; a new reading whose innovation (reading minus the tracker's prediction) exceeds
``gate_m`` is rejected. A tracker follows a steadily changing range without lag, which a gate on the
jump from a recent median does not (a median lags by half its window when vehicles move).
After ``max_rejections`` rejections in a row the stream is re-seeded from the reading: a real jump
(a module re-placed) must not be locked out forever.

Pair fusion (DESIGN.md): pair (i, j) uses the mean of the fresh, accepted i->j and j->i ranges;
with neither, it falls back to the GNSS distance, and the caller is told which pairs did.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

__all__ = ["RangeGate", "fused_pair_ranges"]

ALPHA = 0.5
BETA = ALPHA * ALPHA / (2 - ALPHA)  # critically damped alpha-beta tracker


@dataclass
class RangeGate:
    """Alpha-beta innovation gate over an array of range streams (any shape)."""

    shape: tuple[int, ...]
    gate_m: float = 0.25
    max_rejections: int = 4

    def __post_init__(self) -> None:
        self.range_m = np.full(self.shape, np.nan)
        self.rate_m_s = np.zeros(self.shape)
        self.stamp_s = np.full(self.shape, -np.inf)  # time of the last reading seen
        self.accepted_stamp_s = np.full(self.shape, -np.inf)  # time of the last accepted one
        self.accepted_m = np.full(self.shape, np.nan)
        self.rejections = np.zeros(self.shape, int)
        self.rejected_total = 0

    def update(self, reading_m: NDArray[np.float64], stamp_s: NDArray[np.float64]) -> None:
        """Take the newest reading of every stream; streams whose stamp did not change are skipped."""
        new = np.isfinite(reading_m) & (stamp_s > self.stamp_s)
        if not new.any():
            return
        seen = np.isfinite(self.stamp_s) & np.isfinite(stamp_s)
        dt = np.where(seen, stamp_s - np.where(seen, self.stamp_s, 0.0), 0.0)
        predicted = self.range_m + self.rate_m_s * dt
        seeded = np.isfinite(self.range_m)
        innovation = reading_m - predicted
        outlier = new & seeded & (np.abs(innovation) > self.gate_m) & (self.rejections < self.max_rejections)
        accept = new & ~outlier
        reseed = accept & (~seeded | (self.rejections >= self.max_rejections))
        track = accept & ~reseed

        safe_dt = np.maximum(dt, 1e-6)
        self.range_m = np.where(track, predicted + ALPHA * innovation, self.range_m)
        self.rate_m_s = np.where(track, self.rate_m_s + BETA * innovation / safe_dt, self.rate_m_s)
        self.range_m = np.where(reseed, reading_m, self.range_m)
        self.rate_m_s = np.where(reseed, 0.0, self.rate_m_s)
        # a rejected reading still moves the prediction on in time (the stamp advances)
        self.range_m = np.where(outlier, predicted, self.range_m)
        self.stamp_s = np.where(new, stamp_s, self.stamp_s)
        self.accepted_m = np.where(accept, reading_m, self.accepted_m)
        self.accepted_stamp_s = np.where(accept, stamp_s, self.accepted_stamp_s)
        self.rejections = np.where(outlier, self.rejections + 1, np.where(accept, 0, self.rejections))
        self.rejected_total += int(outlier.sum())

    def fresh(self, now_s: float, timeout_s: float) -> NDArray[np.float64]:
        """The last accepted reading of every stream, NaN where none is younger than ``timeout_s``."""
        return np.where(now_s - self.accepted_stamp_s <= timeout_s, self.accepted_m, np.nan)


def fused_pair_ranges(ranges_m: NDArray[np.float64]) -> NDArray[np.float64]:
    """Symmetric N x N pair ranges: the mean of i->j and j->i where both exist, else the one that
    does, else NaN. ``ranges_m[i, j]`` is the range vehicle i's module measured to vehicle j."""
    both = np.stack([ranges_m, ranges_m.T])
    count = np.isfinite(both).sum(axis=0)
    total = np.nansum(both, axis=0)
    fused = np.where(count > 0, total / np.maximum(count, 1), np.nan)
    np.fill_diagonal(fused, np.nan)
    return fused
