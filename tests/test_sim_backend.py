"""The in-process sim backend (``drivers/sim.py``): PX4's status texts and the one battery model."""

from __future__ import annotations

import math

import numpy as np
import pytest

from fleetctl.config import FleetConfig, SimConfig
from fleetctl.drivers.sim import build_sim_fleet
from fleetctl.sim.autopilot import SimAutopilot
from fleetctl.sim.emulate.mavlink_telemetry import TelemetryBuilder
from fleetctl.sim.emulate.px4_state import Px4State, StartupModel, VehicleFaults
from fleetctl.vehicle import CommandRejected, FlightMode, Severity, StatusText


def sim_fleet(n: int = 2, **sim: float):
    return build_sim_fleet(FleetConfig(sim=SimConfig(vehicles=n, **sim)), "hover", "square", seed=4)


async def test_a_denied_command_says_why_once_at_critical_in_world_time() -> None:
    fleet = sim_fleet()
    vehicle, other = fleet.vehicles
    await vehicle.connect(1.0)
    fleet.world.step_to(2.5)
    assert vehicle.drain_status_texts() == []
    with pytest.raises(CommandRejected, match="offboard rejected: no setpoint stream"):
        await vehicle.start_offboard()  # no setpoint stream yet
    assert vehicle.drain_status_texts() == [
        StatusText(Severity.CRITICAL, "offboard rejected: no setpoint stream", fleet.world.t_s)
    ]
    assert vehicle.drain_status_texts() == []  # drained: said once
    assert other.drain_status_texts() == []  # the other vehicle's autopilot said nothing


async def test_the_offboard_loss_failsafe_is_a_warning() -> None:
    fleet = sim_fleet()
    vehicle = fleet.vehicles[0]
    await vehicle.arm()
    await vehicle.set_velocity_ned(0.0, 0.0, -1.0, 0.0)
    await vehicle.start_offboard()
    fleet.world.step_to(3.0)  # no setpoint for COM_OF_LOSS_T = 1 s
    (text,) = vehicle.drain_status_texts()
    assert text.severity is Severity.WARNING and text.text.startswith("Offboard lost")
    assert 1.0 < text.stamp_s < 1.1  # when the failsafe fired, not when drained


def test_the_sim_backend_and_the_emulator_read_one_battery_model() -> None:
    fleet = sim_fleet(battery_drain_pct_s=2.0)
    world = fleet.world
    world.airborne_s[:] = [10.0, 60.0]  # 20 % and 120 % (emptied) drained
    px4 = [Px4State(i, world, fleet.gnss, StartupModel(), VehicleFaults()) for i in range(2)]
    for i, vehicle in enumerate(fleet.vehicles):
        assert vehicle.telemetry().battery_pct == world.battery_pct(i) == [80.0, 0.0][i]
        message = TelemetryBuilder(px4[i]).battery_status(world.t_s)
        assert message.battery_remaining == round(world.battery_pct(i))
    fixed = Px4State(0, world, fleet.gnss, StartupModel(), VehicleFaults(battery_pct=12.0))
    assert fixed.battery_pct() == 12.0 and math.isclose(px4[0].battery_pct(), 80.0)


def test_autopilot_texts_are_bounded_until_drained() -> None:
    fleet = sim_fleet(1)
    autopilot = fleet.world.autopilots[0]
    for k in range(500):
        autopilot.say(float(k), Severity.INFO, f"text {k}")
    texts = fleet.vehicles[0].drain_status_texts()
    assert len(texts) < 500 and texts[-1].text == "text 499"


def test_a_vehicle_landed_from_offboard_is_in_offboard_for_a_second_after_its_disarm() -> None:
    """PX4 returns on disarm to the last commanded mode that allows arming (UserModeIntention::onDisarm):
    Offboard after an offboard flight ended by Land, then Hold about COM_OF_LOSS_T later without
    setpoints (PX4 SITL's ULog: Offboard at the disarm, Loiter 0.9 s later, the last setpoint 14 s
    before); Hold when Hold was the last such command (docs/sitl.md, "The mode after Land")."""
    ap = SimAutopilot()
    ground, air = np.zeros(3), np.array([0.0, 0.0, -5.0])
    ap.arm(0.0, ground)
    ap.set_setpoint(0.0, (0.0, 0.0, -1.0), 0.0)
    ap.start_offboard(0.0)
    ap.set_setpoint(0.5, (0.0, 0.0, 0.0), 0.0)  # the last one: MAVSDK stops resending in Land
    ap.update(1.0, air, on_ground=False)
    ap.land(air)
    ap.update(15.0, ground, on_ground=True)  # touchdown: disarmed
    assert not ap.armed and ap.mode is FlightMode.OFFBOARD
    ap.update(15.9, ground, on_ground=True)
    assert ap.mode is FlightMode.OFFBOARD
    ap.update(16.1, ground, on_ground=True)
    assert ap.mode is FlightMode.HOLD
    ap.arm(20.0, ground)
    ap.hold(air)
    ap.update(21.0, air, on_ground=False)
    ap.land(air)
    ap.update(30.0, ground, on_ground=True)
    assert not ap.armed and ap.mode is FlightMode.HOLD
