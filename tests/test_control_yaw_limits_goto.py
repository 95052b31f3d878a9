import numpy as np
import pytest

from fleetctl.control.goto import goto_velocity_ne, swarm_centre_deg
from fleetctl.control.limits import CommandLimits, limit_velocity_command, saturate_norm
from fleetctl.control.yaw import YawState, desired_heading_deg, wrap_deg, yaw_rate_deg_s, yaw_setpoints_deg
from fleetctl.geo import LocalFrame


def test_wrap_to_half_open_interval():
    np.testing.assert_allclose(wrap_deg([180, -180, 190, -190, 540, 0]), [180, 180, -170, 170, 180, 0])


def test_desired_heading_is_the_compass_direction_of_the_tracking_velocity():
    assert desired_heading_deg([1, 0]) == pytest.approx(0.0)
    assert desired_heading_deg([0, 1]) == pytest.approx(90.0)
    assert desired_heading_deg([-1, -1]) == pytest.approx(225.0)


def test_yaw_rate_turns_the_short_way_and_respects_the_threshold():
    # heading 350, want 10: +20 deg error, turn clockwise
    assert yaw_rate_deg_s([1.0, 0.18], [350.0], rho=1.0, v_th=0.5)[0] == pytest.approx(20.2, abs=0.2)
    assert yaw_rate_deg_s([0.0, -1.0], [10.0], rho=1.0, v_th=0.5)[0] == pytest.approx(-100.0)
    assert yaw_rate_deg_s([0.3, 0.0], [90.0], rho=1.0, v_th=0.5)[0] == 0.0  # below v_th


def test_yaw_setpoint_integrates_the_rate():
    s = yaw_setpoints_deg(YawState((359.0, 10.0)), [40.0, -40.0], 0.05)
    np.testing.assert_allclose(s.setpoint_deg, [1.0, 8.0])


def test_saturation_eq_2_19_to_2_21():
    np.testing.assert_allclose(saturate_norm([3.0, 4.0], 1.0), [0.6, 0.8])
    np.testing.assert_allclose(saturate_norm([0.3, 0.4], 1.0), [0.3, 0.4])
    prev = np.zeros((1, 3))
    cmd = limit_velocity_command(np.array([[10.0, 0, 0]]), prev, 0.05, CommandLimits(5.0, 2.0, 3.0))
    np.testing.assert_allclose(cmd, [[0.15, 0, 0]])  # a_max * dt
    fast = CommandLimits(5.0, 2.0, 100.0)
    cmd = limit_velocity_command(np.array([[10.0, 0, -9]]), np.array([[9.9, 0, -9]]), 0.05, fast)
    np.testing.assert_allclose(cmd, [[5.0, 0, -2.0]])


def test_goto_toward_a_goal_to_the_north_points_north():
    frame = LocalFrame(45.0, 7.0)
    lat, lon, _ = frame.to_geodetic(40.0, 0.0, 0.0)
    v, d = goto_velocity_ne(45.0, 7.0, float(lat), float(lon), k_p=0.05, v_max=5.0)
    assert d == pytest.approx(40.0, abs=1e-3)
    np.testing.assert_allclose(v, [2.0, 0.0], atol=1e-4)  # k_p * d
    lat, lon, _ = frame.to_geodetic(0.0, -500.0, 0.0)
    v, _ = goto_velocity_ne(45.0, 7.0, float(lat), float(lon), k_p=0.05, v_max=5.0)
    np.testing.assert_allclose(v, [0.0, -5.0], atol=1e-3)  # saturated, west


def test_swarm_centre_is_the_mean_eq_4_11_4_12():
    assert swarm_centre_deg([45.0, 45.002], [7.0, 7.004]) == pytest.approx((45.001, 7.002))
