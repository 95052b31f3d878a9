"""Bearings, unit vectors and distances between vehicles (thesis eq. 4.2-4.4).

Conventions, pinned here and by tests/test_control_geometry.py:
- a bearing is a compass angle in degrees, clockwise from north;
- horizontal vectors are (north, east) pairs, the order of NED;
- ``unit[i, j]`` is the unit vector at vehicle i pointing *toward* vehicle j.
The thesis's eq. 4.2 as printed takes (lambda_i - lambda_j), which is the bearing from j to i; its
eq. 4.6 then pushes i along -u_ij. Written with "from i toward j" vectors the same law reads
v_i = +sum_j f(d_ij) u_ij: attraction toward j when f > 0. Both say the same; this one is the one
the code uses.
"""

from __future__ import annotations

from functools import lru_cache

import numpy as np
from numpy.typing import ArrayLike, NDArray

from fleetctl.geo import LocalFrame

WGS84_F = 1 / 298.257223563
WGS84_E = np.sqrt(WGS84_F * (2 - WGS84_F))  # first eccentricity

__all__ = [
    "bearing_matrix_deg",
    "gnss_distance_matrix_m",
    "horizontal_distance_m",
    "isometric_latitude",
    "pair_indices",
    "rhumb_bearing_deg",
    "unit_vectors_ne",
]


@lru_cache(maxsize=8)
def pair_indices(n: int) -> tuple[NDArray[np.intp], NDArray[np.intp]]:
    """``(i, j)`` of every pair i < j of ``n`` vehicles, in ``np.triu_indices(n, 1)`` order; made
    once per fleet size (read-only), not every tick."""
    i, j = np.triu_indices(n, 1)
    i.flags.writeable = j.flags.writeable = False
    return i, j


def rhumb_bearing_deg(
    lat1_deg: ArrayLike, lon1_deg: ArrayLike, lat2_deg: ArrayLike, lon2_deg: ArrayLike
) -> NDArray[np.float64]:
    """Rhumb-line bearing from point 1 to point 2, compass degrees in [0, 360) (eq. 4.2).

    theta = atan2(dlon, psi2 - psi1), dlon wrapped to +-pi, psi the isometric latitude. Eq. 4.2
    writes the sphere's psi = ln(tan(lat/2 + pi/4)); on the WGS84 ellipsoid that form is off by up
    to 0.1 deg at mid latitudes (tests/test_control_geometry.py compares with the geodesic), so
    this uses the ellipsoid's psi = asinh(tan lat) - e atanh(e sin lat).
    """
    lat1, lat2 = np.radians(lat1_deg), np.radians(lat2_deg)
    dlon = np.radians(np.asarray(lon2_deg, float) - np.asarray(lon1_deg, float))
    dlon = (dlon + np.pi) % (2 * np.pi) - np.pi
    dpsi = isometric_latitude(lat2) - isometric_latitude(lat1)
    return np.degrees(np.arctan2(dlon, dpsi)) % 360.0


def isometric_latitude(lat_rad: ArrayLike) -> NDArray[np.float64]:
    """Isometric latitude on the WGS84 ellipsoid, radians."""
    lat = np.asarray(lat_rad, float)
    return np.arcsinh(np.tan(lat)) - WGS84_E * np.arctanh(WGS84_E * np.sin(lat))


def bearing_matrix_deg(lat_deg: ArrayLike, lon_deg: ArrayLike) -> NDArray[np.float64]:
    """``B[i, j]``: rhumb bearing from vehicle i to vehicle j (eq. 4.2); the diagonal is 0."""
    lat, lon = np.asarray(lat_deg, float), np.asarray(lon_deg, float)
    bearings = rhumb_bearing_deg(lat[:, None], lon[:, None], lat[None, :], lon[None, :])
    np.fill_diagonal(bearings, 0.0)
    return bearings


def unit_vectors_ne(bearing_deg: ArrayLike) -> NDArray[np.float64]:
    """Horizontal unit vectors (north, east) of compass bearings, shape (..., 2) (eq. 4.3).

    The thesis writes u = (sin theta, cos theta) as (east, north); in (north, east) order that is
    (cos theta, sin theta).
    """
    theta = np.radians(np.asarray(bearing_deg, float))
    return np.stack([np.cos(theta), np.sin(theta)], axis=-1)


RANGE_SLACK_M = 0.5  # a UWB range may fall short of the height difference by this much (noise), no more


def horizontal_distance_m(uwb_range_m: ArrayLike, height_i_m: ArrayLike, height_j_m: ArrayLike) -> NDArray[np.float64]:
    """Horizontal distance from a UWB range and the two laser heights (eq. 4.4).

    d_hor = sqrt(d_uwb^2 - (h_i - h_j)^2), assuming flat ground; a range shorter than the height
    difference by noise (up to :data:`RANGE_SLACK_M`) gives 0; shorter by more, the range and the
    heights cannot all be true (a laser stuck long made every pair of its vehicle 0 m apart and
    held the fleet at the separation floor), so NaN: the pair falls back to GNSS.
    """
    d = np.asarray(uwb_range_m, float)
    dh = np.abs(np.asarray(height_i_m, float) - np.asarray(height_j_m, float))
    with np.errstate(invalid="ignore"):
        return np.where(d < dh - RANGE_SLACK_M, np.nan, np.sqrt(np.maximum(d * d - dh * dh, 0.0)))


def gnss_distance_matrix_m(lat_deg: ArrayLike, lon_deg: ArrayLike) -> NDArray[np.float64]:
    """``D[i, j]``: horizontal distance of vehicles i and j from their GNSS positions, metres; NaN in
    the rows and columns of a vehicle without a position (a NaN latitude or longitude).

    Through a local NED frame at the mean position of the vehicles that have one (pymap3d,
    ellipsoidal): over a fleet's extent this agrees with the WGS84 geodesic to well under a
    millimetre, and it is vectorised.
    """
    lat, lon = np.asarray(lat_deg, float), np.asarray(lon_deg, float)
    n = len(lat)
    ok = np.isfinite(lat) & np.isfinite(lon)
    if n and ok.all():  # every vehicle placed: the same numbers as below, without the selections
        ned = LocalFrame(float(lat.mean()), float(lon.mean())).to_ned(lat, lon)
        return np.linalg.norm(ned[:, None, :2] - ned[None, :, :2], axis=-1)
    out = np.full((n, n), np.nan)
    if ok.any():
        ned = LocalFrame(float(lat[ok].mean()), float(lon[ok].mean())).to_ned(lat[ok], lon[ok])
        placed = np.flatnonzero(ok)
        out[np.ix_(placed, placed)] = np.linalg.norm(ned[:, None, :2] - ned[None, :, :2], axis=-1)
    return out
