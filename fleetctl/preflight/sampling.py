"""What preflight hears while it listens: every new UWB range and laser reading, and the GNSS
distance of every pair.

Sans-I/O: :meth:`SensorSampler.add` takes one sample (the listener's time, a
:class:`~fleetctl.sensors.base.SensorFrame`, the vehicles' positions); the judge
(``sensor_checks.py``) reads medians over the window and which streams stayed fresh. Medians,
not one reading, because UWB modules give occasional non-line-of-sight outliers (SENSORS.md).
The counts of new readings give a source without serial ports (the simulator) its rates
(``frame_ports.py``).
"""

from __future__ import annotations

import math
import warnings

import numpy as np
from numpy.typing import NDArray

from fleetctl.control.geometry import gnss_distance_matrix_m
from fleetctl.sensors.base import SensorFrame

__all__ = ["Arrivals", "SensorSampler"]


class SensorSampler:
    """Every new UWB range (median per stream) and every GNSS distance matrix seen while listening.

    ``add(t_s, frame, lat, lon)`` once a sample; ``t_s`` is the listener's clock, so freshness does
    not depend on the clock the readings were stamped with.
    """

    def __init__(self, n_vehicles: int) -> None:
        n = n_vehicles
        self.n = n
        self._ranges: list[list[list[float]]] = [[[] for _ in range(n + 1)] for _ in range(n)]
        self._stamp_s = np.full((n, n + 1), -np.inf)
        self.last_new_s = np.full((n, n + 1), -np.inf)  # listener time a new reading of the stream was seen
        self._gnss: list[NDArray[np.float64]] = []
        self.t_s = -math.inf  # time of the latest sample
        self.laser_stamp_s = np.full(n, -np.inf)  # the newest laser reading's stamp
        self.laser_m = np.full(n, np.nan)  # the newest laser reading of each vehicle (NaN: not a distance)
        self.laser = Arrivals(n)  # new laser readings, by vehicle
        self.uwb = Arrivals(n)  # samples in which a vehicle's UWB module had a new range

    def add(
        self, t_s: float, frame: SensorFrame | None, lat_deg: NDArray[np.float64], lon_deg: NDArray[np.float64]
    ) -> None:
        self.t_s = t_s
        self._gnss.append(gnss_distance_matrix_m(lat_deg, lon_deg))
        if frame is None:
            return
        new = (frame.uwb_stamp_s > self._stamp_s) & np.isfinite(frame.uwb_m)
        for i, k in zip(*np.nonzero(new), strict=True):
            self._ranges[i][k].append(float(frame.uwb_m[i, k]))
        self._stamp_s = np.where(new, frame.uwb_stamp_s, self._stamp_s)
        self.last_new_s = np.where(new, t_s, self.last_new_s)
        self.uwb.add(t_s, np.asarray(new.any(axis=1)))
        laser_new = frame.laser_stamp_s > self.laser_stamp_s
        self.laser_stamp_s = np.where(laser_new, frame.laser_stamp_s, self.laser_stamp_s)
        self.laser_m = np.where(laser_new, frame.laser_m, self.laser_m)
        self.laser.add(t_s, laser_new)

    def median_ranges_m(self) -> NDArray[np.float64]:
        """``[i, k]``: the median range from vehicle i's module to vehicle k (k == N: the tag); NaN if none."""
        return np.array([[float(np.median(r)) if r else math.nan for r in row] for row in self._ranges]).reshape(
            self.n, self.n + 1
        )

    def median_gnss_m(self) -> NDArray[np.float64]:
        if not self._gnss:
            return np.full((self.n, self.n), np.nan)
        with warnings.catch_warnings():  # an all-NaN pair (a vehicle without position) stays NaN
            warnings.simplefilter("ignore", RuntimeWarning)
            return np.nanmedian(np.stack(self._gnss), axis=0)

    def fresh(self, timeout_s: float) -> NDArray[np.bool_]:
        """Streams whose newest reading arrived within ``timeout_s`` of the last sample."""
        return self.t_s - self.last_new_s <= timeout_s


class Arrivals:
    """How many new readings each of ``n`` streams had while listening, the first and the last when."""

    def __init__(self, n: int) -> None:
        self.count = np.zeros(n, dtype=int)
        self.first_s = np.full(n, np.inf)
        self.last_s = np.full(n, -np.inf)

    def add(self, t_s: float, new: NDArray[np.bool_]) -> None:
        self.count += new
        self.first_s = np.where(new & np.isinf(self.first_s), t_s, self.first_s)
        self.last_s = np.where(new, t_s, self.last_s)

    def rate_hz(self, i: int) -> float:
        """Readings per second of stream ``i`` (0 with fewer than two)."""
        span = self.last_s[i] - self.first_s[i]
        return float((self.count[i] - 1) / span) if self.count[i] >= 2 and span > 0 else 0.0
