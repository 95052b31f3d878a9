"""The separation guard's decisions: a pair closer than ``min_separation_m`` (a warning; the laws'
repulsive override pushes them apart: control/separation.py), closer than ``separation_floor_m``
(every vehicle holds), and a pair whose GNSS and UWB distances disagree (a warning). Each pair is
judged on the smaller of its two distances (DESIGN.md: separation must not trust one sensor)."""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from fleetctl.config import SafetyConfig
from fleetctl.config.actions import FleetAction
from fleetctl.control.geometry import pair_indices
from fleetctl.flight.failsafe_decision import Failsafe

__all__ = ["SeparationGuard"]


@dataclass
class SeparationGuard:
    safety: SafetyConfig
    ids: list[str]
    _latched: set[tuple[str, int, int]] = field(default_factory=set)

    def _once(self, kind: str, i: int, j: int) -> bool:
        key = (kind, i, j)
        if key in self._latched:
            return False
        self._latched.add(key)
        return True

    def check(
        self, active: NDArray[np.bool_], gnss: NDArray[np.float64], uwb: NDArray[np.float64]
    ) -> list[Failsafe]:
        s = self.safety
        out = []
        guarded = np.fmin(gnss, uwb)
        relaxed = [k for k in self._latched if k[0] == "close" and active[k[1]] and active[k[2]]
                   and guarded[k[1], k[2]] >= s.min_separation_m * 1.5]
        self._latched.difference_update(relaxed)
        # N (N - 1) / 2 pairs (2016 at N = 64): only the ones close or in disagreement, one by one
        i_idx, j_idx = pair_indices(len(self.ids))
        with np.errstate(invalid="ignore"):
            near = guarded[i_idx, j_idx] < max(s.separation_floor_m, s.min_separation_m)
            apart = np.abs(gnss - uwb)[i_idx, j_idx] > s.uwb_gnss_margin_m  # False where UWB is NaN
        for k in np.flatnonzero(active[i_idx] & active[j_idx] & (near | apart)):
            i, j = int(i_idx[k]), int(j_idx[k])
            d = guarded[i, j]
            pair = f"{self.ids[i]} and {self.ids[j]}"
            if d < s.separation_floor_m and self._once("floor", i, j):
                out.append(
                    Failsafe(
                        "separation_floor",
                        f"{pair} are {d:.2f} m apart, below the floor "
                        f"of {s.separation_floor_m:g} m: every vehicle holds",
                        fleet_action=FleetAction.HOLD,
                    )
                )
            elif d < s.min_separation_m and self._once("close", i, j):
                out.append(
                    Failsafe(
                        "separation",
                        f"{pair} are {d:.2f} m apart (min {s.min_separation_m:g} m): pushing them apart",
                        level="warning",
                    )
                )
            if math.isfinite(uwb[i, j]) and abs(gnss[i, j] - uwb[i, j]) > s.uwb_gnss_margin_m:
                if self._once("disagree", i, j):
                    out.append(
                        Failsafe(
                            "sensor_disagreement",
                            f"{pair}: GNSS says {gnss[i, j]:.2f} m, "
                            f"UWB {uwb[i, j]:.2f} m (margin {s.uwb_gnss_margin_m:g} m); the guard uses "
                            "the smaller",
                            level="warning",
                        )
                    )
        return out
