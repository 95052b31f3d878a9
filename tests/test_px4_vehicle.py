"""The simulator's PX4 vehicle (fleetctl/sim/px4_vehicle.py): PX4's velocity loop, its limits and
anti-windup, the [sim] keys that choose and tune it, and the World flying it."""

from __future__ import annotations

import math
import tomllib
from dataclasses import replace

import numpy as np
import pytest

from fleetctl.config import ConfigError, SimConfig, config_from_mapping
from fleetctl.sim.px4_vehicle import PRESETS, G, Px4Params, Px4Vehicle, SimVehicle, sim_px4_params
from fleetctl.sim.vehicle_replay import FirstOrder, Replay, replay_velocity
from fleetctl.sim.world import World

SIH = PRESETS[SimVehicle.PX4_SIH]
GENERIC = PRESETS[SimVehicle.PX4_GENERIC]


def _fly(params: Px4Params | FirstOrder, cmd: tuple[float, float, float], seconds: float, dt: float = 0.05):
    t = np.arange(0.0, seconds, dt)
    commands = np.tile(cmd, (len(t), 1))
    return t, replay_velocity(params, Replay(t, commands, t, np.zeros(3)))


def test_a_hovering_vehicle_stays_still():
    _, v = _fly(SIH, (0.0, 0.0, 0.0), 10.0)
    assert np.abs(v).max() < 1e-9


def test_sih_drag_makes_the_integral_do_the_last_part_of_a_step():
    t, v = _fly(SIH, (3.0, 0.0, 0.0), 40.0)
    at = {s: v[np.searchsorted(t, s), 0] for s in (1.0, 5.0, 39.9)}
    # P alone against SIH's drag (1 N/(m/s) on 1 kg) stops at 1.8 / (1.8 + 1) of the step: the rest is the integral's
    assert 1.6 < at[1.0] < 2.2
    assert at[5.0] < 2.8
    assert abs(at[39.9] - 3.0) < 0.02
    _, first_order = _fly(FirstOrder(), (3.0, 0.0, 0.0), 40.0)
    assert first_order[np.searchsorted(t, 1.0), 0] > 2.75  # 3 (1 - e^(-1/0.3)), after 0.75 s at 4 m/s2


def test_a_generic_quad_with_little_drag_follows_faster():
    t, v = _fly(GENERIC, (3.0, 0.0, 0.0), 10.0)
    assert v[np.searchsorted(t, 1.5), 0] > 2.9


def test_the_tilt_limit_bounds_the_horizontal_acceleration():
    limited = replace(GENERIC, mpc_tiltmax_air=20.0, sih_kdv=0.0)
    t, v = _fly(limited, (10.0, 0.0, 0.0), 6.0, dt=0.01)
    accel = np.diff(v[:, 0]) / 0.01
    assert accel.max() == pytest.approx(G * math.tan(math.radians(20.0)), rel=0.02)
    # the collective rises for the tilt at once, the body tilts over 1 / MC_ROLL_P: a brief climb, then the height holds
    assert -0.1 < v[:, 2].min() < -0.02
    assert abs(v[-1, 2]) < 0.01


def test_tracking_anti_windup_keeps_a_saturated_step_from_overshooting():
    limited = replace(GENERIC, mpc_tiltmax_air=15.0, sih_kdv=0.0)
    dt = 0.01
    vehicle = Px4Vehicle(limited, 1)
    v = np.zeros((1, 3))
    peak = 0.0
    for _ in range(int(8.0 / dt)):
        v = vehicle.step(v, np.array([[8.0, 0.0, 0.0]]), dt)
        peak = max(peak, float(v[0, 0]))
    # saturated for about 3 s: a plain integral would hold about I * e * t = 0.4 * 4 * 3 m/s2 of windup
    assert peak < 8.3
    assert vehicle.vel_int[0, 0] < 1.0


def test_vertical_steps_follow_mpc_z_gains():
    t, v = _fly(SIH, (0.0, 0.0, -1.0), 5.0, dt=0.01)
    assert v[np.searchsorted(t, 1.0), 2] == pytest.approx(-1.0, abs=0.15)


def test_sim_section_chooses_and_overrides_the_vehicle():
    config = config_from_mapping(tomllib.loads('[sim]\nvehicle = "px4-sih"\nsih_kdv = 0.5\nmpc_xy_vel_p_acc = 3\n'),
                                 "fleet.toml")
    params = sim_px4_params(config.sim)
    assert params is not None
    assert (params.sih_kdv, params.mpc_xy_vel_p_acc, params.mpc_xy_vel_i_acc) == (0.5, 3.0, SIH.mpc_xy_vel_i_acc)
    assert sim_px4_params(SimConfig()) is None  # first-order, the default


@pytest.mark.parametrize(
    ("toml", "message"),
    [
        ('vehicle = "px4"', "fleet.toml: [sim] vehicle: expected one of first-order, px4-generic, px4-sih, got 'px4'"),
        ("mpc_thr_hover = 1.5", "fleet.toml: [sim] mpc_thr_hover: expected a thrust fraction in (0, 1), got 1.5"),
        ("mpc_tiltmax_air = 0", "fleet.toml: [sim] mpc_tiltmax_air: expected an angle in (0, 89] degrees, got 0.0"),
        ("sih_kdv = -1", "fleet.toml: [sim] sih_kdv: expected a number >= 0, got -1.0"),
    ],
)
def test_bad_px4_vehicle_keys_are_refused_by_name(toml, message):
    with pytest.raises(ConfigError) as err:
        config_from_mapping(tomllib.loads(f"[sim]\n{toml}\n"), "fleet.toml")
    assert str(err.value) == message


def _climb_and_go_north(vehicle: str) -> World:
    """6 s up at 1 m/s, then 1 s north at 2 m/s, the setpoint sent at 20 Hz as a flight does."""
    world = World(replace(SimConfig(), vehicle=vehicle), np.zeros((2, 3)), np.zeros(2), None)
    for ap in world.autopilots:
        ap.arm(0.0, np.zeros(3))
        ap.set_setpoint(0.0, (0.0, 0.0, -1.0), 0.0)
        ap.start_offboard(0.0)
    for k in range(1, 141):
        t = 0.05 * k
        for ap in world.autopilots:
            ap.set_setpoint(t, (0.0, 0.0, -1.0) if t < 6.0 else (2.0, 0.0, 0.0), 0.0)
        world.step_to(t)
    return world


def test_the_world_flies_the_px4_vehicle_slower_than_the_first_order_one():
    px4, first = _climb_and_go_north("px4-sih"), _climb_and_go_north("first-order")
    assert -px4.pos_ned_m[:, 2] == pytest.approx([6.0, 6.0], abs=0.6)  # climbed off the ground at 1 m/s
    assert first.vel_ned_m_s[:, 0] == pytest.approx([1.93, 1.93], abs=0.02)  # 2 (1 - e^(-1/0.3))
    assert np.all(px4.vel_ned_m_s[:, 0] < 1.85)
    assert np.all(px4.vel_ned_m_s[:, 0] > 1.0)


def _ramp_gap(acc_ff: bool | None) -> float:
    """|command - velocity| RMS over a 0-4-0 m/s ramp at 2 m/s2 north; acc_ff None: NaN accelerations sent."""
    t = np.arange(0.0, 12.0, 0.05)
    v = np.clip(np.minimum(2.0 * t, 4.0 - 2.0 * (t - 5.0)), 0.0, 4.0)
    cmd = np.column_stack([v, np.zeros_like(t), np.zeros_like(t)])
    a = np.gradient(v, t)
    ff = np.column_stack([a, np.zeros_like(t), np.zeros_like(t)]) if acc_ff else np.full((len(t), 3), np.nan)
    flown = replay_velocity(SIH, Replay(t, cmd, t, np.zeros(3), acc_ff_ned_m_s2=ff if acc_ff is not False else None))
    return float(np.sqrt(np.mean((flown[:, 0] - v) ** 2)))


def test_an_acceleration_feed_forward_is_added_and_nan_is_none():
    without, nan, fed = _ramp_gap(False), _ramp_gap(None), _ramp_gap(True)
    assert nan == without
    # 0.88 -> 0.71 m/s: the ramp's acceleration is fed forward, SIH's drag (4 m/s2 at 4 m/s) is still the integral's
    assert 0.75 * without < fed < 0.85 * without
