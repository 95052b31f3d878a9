"""LocalFrame's conversions are pymap3d's, to the last bit, over the ranges the simulator flies."""

import numpy as np
import pymap3d
import pytest

from fleetctl.geo import _WGS84, LocalFrame

ORIGINS = [(45.0628, 7.6621, 240.0), (-33.9, 151.2, 0.0), (0.0, -179.99, 12.0), (89.9, 10.0, 0.0)]


def pymap3d_to_geodetic(frame: LocalFrame, n, e, d):
    x0, y0, z0 = pymap3d.geodetic2ecef(frame.lat0_deg, frame.lon0_deg, frame.alt0_m, _WGS84)
    u, v, w = pymap3d.enu2uvw(e, n, -np.asarray(d), frame.lat0_deg, frame.lon0_deg)
    return pymap3d.ecef2geodetic(x0 + u, y0 + v, z0 + w, _WGS84)


def pymap3d_to_ned(frame: LocalFrame, lat, lon, h):
    n, e, d = pymap3d.geodetic2ned(lat, lon, h, frame.lat0_deg, frame.lon0_deg, frame.alt0_m, _WGS84)
    return np.stack([n, e, d], axis=-1)


@pytest.mark.parametrize("origin", ORIGINS)
def test_to_geodetic_and_back_are_pymap3d_bit_for_bit(origin: tuple[float, float, float]) -> None:
    frame = LocalFrame(*origin)
    rng = np.random.default_rng(7)
    n, e = rng.uniform(-5000.0, 5000.0, (2, 2000))  # a fleet's area and far beyond it
    d = rng.uniform(-1000.0, 300.0, 2000)
    lat, lon, h = frame.to_geodetic(n, e, d)
    expected = pymap3d_to_geodetic(frame, n, e, d)
    for got, want in zip((lat, lon, h), expected, strict=True):
        assert np.array_equal(got, want)
    ned = frame.to_ned(lat, lon, h)
    assert np.array_equal(ned, pymap3d_to_ned(frame, lat, lon, h))
    assert np.max(np.abs(ned - np.stack([n, e, d], axis=-1))) < 1e-6  # the round trip, well under a mm


def test_scalars_nan_and_the_height_default() -> None:
    frame = LocalFrame(45.0628, 7.6621, 240.0)
    lat, lon, h = frame.to_geodetic(10.0, -20.0, 0.0)
    assert lat.shape == () and np.array_equal([lat, lon, h], pymap3d_to_geodetic(frame, 10.0, -20.0, 0.0))
    assert h == pytest.approx(240.0, abs=1e-4)  # 22 m from the origin the ellipsoid drops 0.04 mm
    lat, lon, h = frame.to_geodetic(np.array([1.0, np.nan]), np.array([2.0, np.nan]), np.array([-5.0, np.nan]))
    assert np.isfinite(lat[0]) and np.isnan([lat[1], lon[1], h[1]]).all()
    ned = frame.to_ned(45.0629, 7.6622)  # no height: the origin's
    assert np.array_equal(ned, pymap3d_to_ned(frame, 45.0629, 7.6622, 240.0))
    assert ned[0] == pytest.approx(11.114, abs=1e-3) and ned[1] == pytest.approx(7.876, abs=1e-3)


def test_points_pymap3d_treats_apart_go_to_pymap3d() -> None:
    frame = LocalFrame(90.0, 0.0, 0.0)  # at the pole: the point is on the Earth's axis
    lat, lon, h = frame.to_geodetic(np.zeros(2), np.zeros(2), np.array([0.0, -100.0]))
    assert np.array_equal(lat, [90.0, 90.0]) and h == pytest.approx([0.0, 100.0], abs=1e-6)
