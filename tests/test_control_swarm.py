import math

import numpy as np

from fleetctl.control.swarm import (
    equilibrium_distance_pair,
    equilibrium_polygon_distances,
    equilibrium_side_square,
    pair_force,
    swarm_velocity_ned,
)

A, B, C = 0.1, 1.5, 50.0


def test_equilibrium_distances_of_table_5_1():
    side = equilibrium_side_square(A, B, C)
    assert round(side, 3) == 10.314  # eq. 4.10
    assert round(math.sqrt(2) * side, 3) == 14.586
    assert round(equilibrium_distance_pair(A, B, C), 3) == 11.636  # eq. 4.9


def test_polygon_solver_agrees_with_the_closed_forms():
    square = equilibrium_polygon_distances(4, A, B, C)
    np.testing.assert_allclose(square[:4], equilibrium_side_square(A, B, C), rtol=1e-9)
    np.testing.assert_allclose(square[4:], math.sqrt(2) * equilibrium_side_square(A, B, C), rtol=1e-9)
    np.testing.assert_allclose(equilibrium_polygon_distances(2, A, B, C), [equilibrium_distance_pair(A, B, C)])
    hexagon = equilibrium_polygon_distances(6, A, B, C)
    assert len(hexagon) == 15 and hexagon[0] < hexagon[-1]


def square(side):
    h = side / 2
    return np.array([[h, h], [h, -h], [-h, -h], [-h, h]])


def swarm_of(points, heights=None):
    pts = np.asarray(points, float)
    diff = pts[None, :, :] - pts[:, None, :]
    dist = np.linalg.norm(diff, axis=-1)
    unit = diff / np.where(dist > 0, dist, 1.0)[..., None]
    h = np.full(len(pts), 5.0) if heights is None else np.asarray(heights, float)
    return swarm_velocity_ned(dist, unit, h, A, B, C, k_h=1.0, h_des=5.0)


def test_the_equilibrium_square_does_not_move():
    v = swarm_of(square(equilibrium_side_square(A, B, C)))
    np.testing.assert_allclose(v, 0.0, atol=1e-9)


def test_too_small_a_square_expands_and_too_large_contracts():
    small = square(6.0)
    v = swarm_of(small)
    assert np.all(np.einsum("ij,ij->i", v[:, :2], small) > 0)  # outward
    large = square(20.0)
    v = swarm_of(large)
    assert np.all(np.einsum("ij,ij->i", v[:, :2], large) < 0)  # inward


def test_pair_force_signs():
    assert pair_force(np.array(3.0), A, B, C) < 0  # close: repel
    assert pair_force(np.array(20.0), A, B, C) > 0  # far: attract


def test_altitude_law_eq_4_7_in_ned():
    v = swarm_of(square(10.314), heights=[3.0, 5.0, 6.0, 5.0])
    np.testing.assert_allclose(v[:, 2], [-2.0, 0.0, 1.0, 0.0])  # down positive: low climbs


def test_the_potential_packs_a_growing_fleet_below_the_separation_guard():
    """The N-gon side at equilibrium (eq. 4.10 generalised) shrinks as N grows; from 25
    vehicles it is below the default min_separation_m of 2 m, and the fleet file is refused."""
    sides = {n: equilibrium_polygon_distances(n, A, B, C)[0] for n in (4, 8, 16, 24, 25, 64)}
    assert sides[4] > sides[8] > sides[16] > sides[24] >= 2.0 > sides[25] > sides[64]
    assert round(sides[64], 3) == 0.765


def fleet_state(points):
    from fleetctl.control.geometry import gnss_distance_matrix_m
    from fleetctl.control.step import FleetState
    from fleetctl.geo import LocalFrame

    pts = np.asarray(points, float)
    n = len(pts)
    lat, lon, _ = LocalFrame(45.0, 7.0).to_geodetic(pts[:, 0], pts[:, 1], np.zeros(n))
    gnss = gnss_distance_matrix_m(lat, lon)
    return FleetState(lat, lon, np.full(n, 5.0), np.zeros(n), gnss.copy(), gnss, np.full(n, np.nan), np.ones(n, bool))


def lattice_params(law="lattice"):
    from fleetctl.control.limits import CommandLimits
    from fleetctl.control.step import ControlParams, LatticeGains, SwarmGains, TrackGains, YawGains

    swarm = SwarmGains(A, B, C, 1.0, 5.0, law=law, lattice=LatticeGains(5.0, 0.15) if law == "lattice" else None)
    return ControlParams(swarm, TrackGains(0.05, 4.0, 50.0, 5.0, 3), YawGains(1.0, 0.5), CommandLimits(5.0, 2.0, 100.0),
                         2.0)


def test_the_lattice_composes_with_goto_and_the_separation_guard():
    from fleetctl.control.lattice import lattice_template_m
    from fleetctl.control.step import Goal, LawState, control_step
    from fleetctl.geo import LocalFrame

    rest = lattice_template_m(9, 5.0)
    lat, lon, _ = LocalFrame(45.0, 7.0).to_geodetic(30.0, 0.0, 0.0)  # 30 m north of the centre
    goal = Goal("goto", float(lat), float(lon))
    laws = LawState.initial(np.zeros(9))
    out, laws = control_step(fleet_state(rest), laws, lattice_params(), goal, 0.05)
    np.testing.assert_allclose(out.command_ned_m_s[:, :2], [[0.05 * 30.0, 0.0]] * 9, atol=1e-3)  # at rest + goto
    assert laws.formation.members == (True,) * 9
    close = rest.copy()
    close[1] = close[0] + [0.0, 1.0]  # a pair 1 m apart: the guard's override replaces both commands
    out, _ = control_step(fleet_state(close), laws, lattice_params(), goal, 0.05)
    assert out.separation_override[0] and out.separation_override[1]
    assert out.command_ned_m_s[0, 1] < 0 < out.command_ned_m_s[1, 1]  # pushed apart, east-west


def test_the_default_law_is_the_potential_in_control_step_too():
    from fleetctl.control.step import Goal, LawState, control_step

    side = equilibrium_side_square(A, B, C)
    out, laws = control_step(fleet_state(square(side)), LawState.initial(np.zeros(4)), lattice_params("potential"),
                             Goal("hover"), 0.05)
    np.testing.assert_allclose(out.command_ned_m_s, 0.0, atol=1e-6)
    assert laws.formation.members == ()  # the lattice's state is never made
