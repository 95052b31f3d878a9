"""Frames and signs: a vehicle east of another gets a unit vector pointing east, and so on."""

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from fleetctl.control.geometry import (
    bearing_matrix_deg,
    gnss_distance_matrix_m,
    horizontal_distance_m,
    rhumb_bearing_deg,
    unit_vectors_ne,
)
from fleetctl.geo import LocalFrame

FRAME = LocalFrame(45.0628, 7.6621)


def fleet_at(points_ne):
    pts = np.asarray(points_ne, float)
    lat, lon, _ = FRAME.to_geodetic(pts[:, 0], pts[:, 1], np.zeros(len(pts)))
    return lat, lon


def test_bearings_of_the_four_compass_points():
    lat, lon = fleet_at([[0, 0], [10, 0], [0, 10], [-10, 0], [0, -10]])
    b = bearing_matrix_deg(lat, lon)
    assert b[0, 1] == pytest.approx(0.0, abs=1e-3) or b[0, 1] == pytest.approx(360.0, abs=1e-3)
    assert b[0, 2] == pytest.approx(90.0, abs=1e-3)
    assert b[0, 3] == pytest.approx(180.0, abs=1e-3)
    assert b[0, 4] == pytest.approx(270.0, abs=1e-3)


def test_a_vehicle_east_of_another_gets_a_unit_vector_pointing_east():
    lat, lon = fleet_at([[0, 0], [0, 12]])
    u = unit_vectors_ne(bearing_matrix_deg(lat, lon))
    np.testing.assert_allclose(u[0, 1], [0.0, 1.0], atol=1e-6)  # from 0 toward 1: east
    np.testing.assert_allclose(u[1, 0], [0.0, -1.0], atol=1e-6)  # from 1 toward 0: west


def test_rhumb_bearing_matches_the_geodesic_azimuth_over_a_field():
    from geographiclib.geodesic import Geodesic

    lat, lon = fleet_at([[0, 0], [37, -52]])
    azi = Geodesic.WGS84.Inverse(lat[0], lon[0], lat[1], lon[1])["azi1"] % 360
    assert float(rhumb_bearing_deg(lat[0], lon[0], lat[1], lon[1])) == pytest.approx(azi, abs=0.01)


@given(st.floats(-80, 80), st.floats(-179, 179), st.floats(-1e-3, 1e-3), st.floats(-1e-3, 1e-3))
def test_reverse_bearing_is_opposite(lat, lon, dlat, dlon):
    if abs(dlat) < 1e-7 and abs(dlon) < 1e-7:
        return
    there = rhumb_bearing_deg(lat, lon, lat + dlat, lon + dlon)
    back = rhumb_bearing_deg(lat + dlat, lon + dlon, lat, lon)
    assert abs(((there - back) % 360.0) - 180.0) < 1e-6


def test_horizontal_distance_from_uwb_and_lasers_eq_4_4():
    assert horizontal_distance_m(5.0, 7.0, 3.0) == pytest.approx(3.0)
    assert horizontal_distance_m(1.8, 5.0, 3.0) == 0.0  # noise shorter than the height difference
    assert np.isnan(horizontal_distance_m(1.0, 5.0, 3.0))  # shorter by more: a height or the range lies


def test_gnss_distance_matrix():
    lat, lon = fleet_at([[0, 0], [30, 40]])
    d = gnss_distance_matrix_m(lat, lon)
    assert d[0, 1] == pytest.approx(50.0, abs=1e-3)
    assert d[1, 0] == pytest.approx(50.0, abs=1e-3)


@pytest.mark.parametrize("alt0_m", [0.0, 312.5])
def test_the_local_frame_is_pymap3ds_ned_at_its_origin(alt0_m):
    # LocalFrame composes pymap3d's steps itself with the origin's ECEF kept (fleetctl/geo.py): it must
    # stay pymap3d's ned2geodetic / geodetic2ned, north, east and down the right way round
    import pymap3d

    frame = LocalFrame(45.0628, -7.6621, alt0_m)
    north, east, down = np.array([0.0, 35.2, -80.0]), np.array([0.0, -12.5, 140.0]), np.array([0.0, -5.0, 2.5])
    lat, lon, h = frame.to_geodetic(north, east, down)
    lat_p, lon_p, h_p = pymap3d.ned2geodetic(north, east, down, 45.0628, -7.6621, alt0_m)
    np.testing.assert_allclose(lat, lat_p, rtol=0, atol=1e-12)
    np.testing.assert_allclose(lon, lon_p, rtol=0, atol=1e-12)
    np.testing.assert_allclose(h, h_p, rtol=0, atol=1e-6)
    assert lat[1] > 45.0628 and lon[1] < -7.6621 and h[1] == pytest.approx(alt0_m + 5.0, abs=1e-3)
    ned = frame.to_ned(lat, lon, h)
    np.testing.assert_allclose(ned, np.stack([north, east, down], axis=-1), rtol=0, atol=1e-6)
    n_p, e_p, d_p = pymap3d.geodetic2ned(lat, lon, np.full(3, alt0_m), 45.0628, -7.6621, alt0_m)
    np.testing.assert_allclose(frame.to_ned(lat, lon), np.stack([n_p, e_p, d_p], axis=-1), rtol=0, atol=1e-6)
