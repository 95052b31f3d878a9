"""Conversions between WGS84 geodetic coordinates and a local NED frame at an origin.

Ellipsoidal (pymap3d), not a flat sphere: over 100 m pymap3d agrees with the WGS84 geodesic to
about 1e-8 m, while a 6371 km sphere is off by up to 0.5 % (SENSORS.md, "Geodesy").
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import pymap3d
from numpy.typing import ArrayLike, NDArray

__all__ = ["LocalFrame"]

_WGS84 = pymap3d.Ellipsoid.from_name("wgs84")  # pymap3d's default, which it would otherwise build on every call


@dataclass(frozen=True, slots=True)
class LocalFrame:
    """A local north-east-down frame with its origin at (lat0, lon0, alt0)."""

    lat0_deg: float
    lon0_deg: float
    alt0_m: float = 0.0
    # The origin in ECEF, once. pymap3d's ned2geodetic / geodetic2ned (pymap3d 3.2: ned.py -> enu.py
    # -> ecef.py) are enu2uvw + geodetic2ecef(origin) + ecef2geodetic and geodetic2ecef - geodetic2ecef
    # (origin) + uvw2enu; to_geodetic and to_ned call those same steps, less the origin's on every call.
    _origin_ecef_m: tuple[float, float, float] = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        x, y, z = pymap3d.geodetic2ecef(self.lat0_deg, self.lon0_deg, self.alt0_m, _WGS84)
        object.__setattr__(self, "_origin_ecef_m", (float(x), float(y), float(z)))

    def to_geodetic(
        self, north_m: ArrayLike, east_m: ArrayLike, down_m: ArrayLike
    ) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
        """NED metres -> (latitude deg, longitude deg, ellipsoidal height m)."""
        u, v, w = pymap3d.enu2uvw(
            np.asarray(east_m, float), np.asarray(north_m, float), -np.asarray(down_m, float),
            self.lat0_deg, self.lon0_deg,
        )
        x0, y0, z0 = self._origin_ecef_m
        lat, lon, h = pymap3d.ecef2geodetic(x0 + u, y0 + v, z0 + w, _WGS84)
        return np.asarray(lat, float), np.asarray(lon, float), np.asarray(h, float)

    def to_ned(
        self, lat_deg: ArrayLike, lon_deg: ArrayLike, alt_m: ArrayLike | None = None
    ) -> NDArray[np.float64]:
        """(latitude, longitude[, height]) -> NED metres, shape (..., 3)."""
        lat = np.asarray(lat_deg, float)
        h = np.full_like(lat, self.alt0_m) if alt_m is None else np.asarray(alt_m, float)
        x, y, z = pymap3d.geodetic2ecef(lat, np.asarray(lon_deg, float), h, _WGS84)
        x0, y0, z0 = self._origin_ecef_m
        e, n, u = pymap3d.uvw2enu(x - x0, y - y0, z - z0, self.lat0_deg, self.lon0_deg)
        return np.stack([np.asarray(n, float), np.asarray(e, float), -np.asarray(u, float)], axis=-1)
