"""Conversions between WGS84 geodetic coordinates and a local NED frame at an origin.

Ellipsoidal (pymap3d's formulas), not a flat sphere: over 100 m pymap3d agrees with the WGS84
geodesic to about 1e-8 m, while a 6371 km sphere is off by up to 0.5 % (SENSORS.md, "Geodesy").

The simulator converts every vehicle's position twice a tick, and pymap3d's general functions
spend most of that on checks for points at the poles or the Earth's centre (``numpy.isclose``,
boolean masks) and on the origin's sines and cosines. :meth:`LocalFrame.to_geodetic` and
:meth:`LocalFrame.to_ned` run pymap3d 3.2's own steps (``ecef.py``: ``enu2uvw``,
``ecef2geodetic`` (You 2000, eq. 4a-4c, 7, 13), ``geodetic2ecef``, ``uvw2enu``), the same numpy
operations in the same order, so their results are pymap3d's to the last bit
(tests/test_geo.py); a point pymap3d treats specially (on the axis, at the centre) goes to
pymap3d itself.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import pymap3d
from numpy.typing import ArrayLike, NDArray

__all__ = ["LocalFrame"]

_WGS84 = pymap3d.Ellipsoid.from_name("wgs84")  # pymap3d's default, which it would otherwise build on every call
_A = _WGS84.semimajor_axis
_B = _WGS84.semiminor_axis
_E = np.sqrt(_A**2 - _B**2)  # linear eccentricity, as ecef2geodetic computes it
_E2 = _E**2
_A_OVER_B = _A / _B
_B_OVER_A_SQ = (_B / _A) ** 2
_NEAR_ZERO = 1e-8  # numpy.isclose(x, 0)'s absolute tolerance, pymap3d's test for the special points
_LIM_PI2 = np.pi / 2 - np.finfo(np.float64).eps  # ecef2geodetic's latitude patch near the poles

Arrays3 = tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]


@dataclass(frozen=True, slots=True)
class LocalFrame:
    """A local north-east-down frame with its origin at (lat0, lon0, alt0)."""

    lat0_deg: float
    lon0_deg: float
    alt0_m: float = 0.0
    # The origin in ECEF and its sines and cosines, once (pymap3d recomputes them on every call).
    _origin_ecef_m: tuple[float, float, float] = field(init=False, repr=False, compare=False)
    _trig: tuple[np.float64, np.float64, np.float64, np.float64] = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        lat0, lon0 = np.radians(self.lat0_deg), np.radians(self.lon0_deg)
        trig = (np.cos(lat0), np.sin(lat0), np.cos(lon0), np.sin(lon0))
        x, y, z = _geodetic2ecef(trig, self.alt0_m)
        object.__setattr__(self, "_origin_ecef_m", (float(x), float(y), float(z)))
        object.__setattr__(self, "_trig", trig)

    def to_geodetic(self, north_m: ArrayLike, east_m: ArrayLike, down_m: ArrayLike) -> Arrays3:
        """NED metres -> (latitude deg, longitude deg, ellipsoidal height m)."""
        east, north = np.asarray(east_m, float), np.asarray(north_m, float)
        up = -np.asarray(down_m, float)
        clat, slat, clon, slon = self._trig
        t = clat * up - slat * north  # pymap3d enu2uvw
        w = slat * up + clat * north
        u = clon * t - slon * east
        v = slon * t + clon * east
        x0, y0, z0 = self._origin_ecef_m
        return _ecef2geodetic(x0 + u, y0 + v, z0 + w)

    def to_ned(self, lat_deg: ArrayLike, lon_deg: ArrayLike, alt_m: ArrayLike | None = None) -> NDArray[np.float64]:
        """(latitude, longitude[, height]) -> NED metres, shape (..., 3)."""
        lat = np.asarray(lat_deg, float)
        h = np.full_like(lat, self.alt0_m) if alt_m is None else np.asarray(alt_m, float)
        lat, lon = np.radians(lat), np.radians(np.asarray(lon_deg, float))
        x, y, z = _geodetic2ecef((np.cos(lat), np.sin(lat), np.cos(lon), np.sin(lon)), h)
        x0, y0, z0 = self._origin_ecef_m
        u, v, w = x - x0, y - y0, z - z0
        clat, slat, clon, slon = self._trig
        t = clon * u + slon * v  # pymap3d uvw2enu
        east = -slon * u + clon * v
        up = clat * t + slat * w
        north = -slat * t + clat * w
        return np.stack([np.asarray(north, float), np.asarray(east, float), -np.asarray(up, float)], axis=-1)


def _geodetic2ecef(trig: tuple[ArrayLike, ArrayLike, ArrayLike, ArrayLike], h: ArrayLike) -> Arrays3:
    """pymap3d 3.2 ``geodetic2ecef`` (WGS84) from the cosine and sine of latitude and longitude."""
    cos_lat, sin_lat, cos_lon, sin_lon = trig
    n = _A**2 / np.hypot(_A * cos_lat, _B * sin_lat)  # radius of curvature in the prime vertical
    x = (n + h) * cos_lat * cos_lon
    y = (n + h) * cos_lat * sin_lon
    z = (n * _B_OVER_A_SQ + h) * sin_lat
    return x, y, z


def _ecef2geodetic(x: NDArray[np.float64], y: NDArray[np.float64], z: NDArray[np.float64]) -> Arrays3:
    """pymap3d 3.2 ``ecef2geodetic`` (WGS84, degrees), its steps without its special cases."""
    x2, y2, z2 = x**2, y**2, z**2
    r = np.sqrt(x2 + y2 + z2)
    r2_e2 = r**2 - _E2
    u = np.sqrt(0.5 * r2_e2 + 0.5 * np.hypot(r2_e2, 2 * _E * z))  # eq. 4a
    hxy = np.hypot(x, y)
    if np.any(np.abs(u) <= _NEAR_ZERO) or np.any(np.abs(hxy) <= _NEAR_ZERO):  # the centre, the axis
        lat, lon, alt = pymap3d.ecef2geodetic(x, y, z, _WGS84)
        return np.asarray(lat, float), np.asarray(lon, float), np.asarray(alt, float)
    hue = np.hypot(u, _E)
    beta = np.arctan(hue / u * z / hxy)  # eq. 4b
    beta += ((_B * u - _A * hue + _E2) * np.sin(beta)) / (_A * hue * 1 / np.cos(beta) - _E2 * np.cos(beta))  # eq. 13
    lat = np.arctan(_A_OVER_B * np.tan(beta))  # eq. 4c
    polar = (beta >= _LIM_PI2) | (beta <= -_LIM_PI2)
    lat = np.where(beta >= _LIM_PI2, np.pi / 2, lat)
    lat = np.where(beta <= -_LIM_PI2, -np.pi / 2, lat)
    lon = np.arctan2(y, x)
    cos_beta = np.where(polar, 0, np.cos(beta))
    alt = np.hypot(z - _B * np.sin(beta), hxy - _A * cos_beta)  # eq. 7
    inside = x2 / _A**2 + y2 / _A**2 + z2 / _B**2 < 1
    alt = np.where(inside, -alt, alt)
    return np.asarray(np.degrees(lat), float), np.asarray(np.degrees(lon), float), np.asarray(alt, float)
