"""Fleet actions: a result per vehicle, and the partial-failure rule (against the sim backend)."""

from __future__ import annotations

from fleetctl.config import FleetConfig, SimConfig
from fleetctl.drivers.sim import build_sim_fleet
from fleetctl.flight.fanout import arm_all, hold_all, start_offboard_all
from fleetctl.vehicle import CommandRejected, FlightMode


def sim_fleet(n: int = 3):
    return build_sim_fleet(FleetConfig(sim=SimConfig(vehicles=n)), "hover", "square", seed=2)


async def test_one_vehicle_fails_to_arm_so_the_rest_are_disarmed_and_told_why():
    fleet = sim_fleet(3)
    fleet.world.autopilots[1].mode = FlightMode.LAND  # the model denies arming while landing
    result = await arm_all(fleet.vehicles)
    assert not result.ok
    assert [r.vehicle_id for r in result.failed] == ["v1"]
    assert isinstance(result.failed[0].error, CommandRejected)
    assert [ap.armed for ap in fleet.world.autopilots] == [False, False, False]
    for r in (result.results[0], result.results[2]):
        assert r.ok and r.undone.startswith("disarmed because v1 failed to arm")
        assert "arming denied: landing" in r.undone
    assert "v1: arm failed: arming denied: landing" in result.summary()


async def test_all_arm_and_enter_offboard_with_a_zero_setpoint():
    fleet = sim_fleet(3)
    assert (await arm_all(fleet.vehicles)).ok
    result = await start_offboard_all(fleet.vehicles)
    assert result.ok and all(not r.undone for r in result.results)
    for ap, heading in zip(fleet.world.autopilots, fleet.world.heading_deg, strict=True):
        assert ap.mode is FlightMode.OFFBOARD and ap.setpoint_ned_m_s == (0.0, 0.0, 0.0)
        assert ap.setpoint_yaw_deg == heading
    assert (await hold_all(fleet.vehicles)).ok
    assert all(ap.mode is FlightMode.HOLD for ap in fleet.world.autopilots)


async def test_one_vehicle_refuses_offboard_so_all_hold():
    fleet = sim_fleet(2)
    await arm_all(fleet.vehicles)
    fleet.world.autopilots[0].params = fleet.world.autopilots[0].params.__class__(
        offboard_accept_window_s=-1.0  # this vehicle never sees a fresh enough stream
    )
    result = await start_offboard_all(fleet.vehicles)
    assert [r.vehicle_id for r in result.failed] == ["v0"]
    assert all("Hold because v0 did not enter offboard" in r.undone for r in result.results)
    assert all(ap.mode is FlightMode.HOLD for ap in fleet.world.autopilots)
