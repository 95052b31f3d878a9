"""Fleet actions: a result per vehicle, and the partial-failure rule (against the sim backend)."""

from __future__ import annotations

from fleetctl.config import FleetConfig, SimConfig
from fleetctl.drivers.sim import build_sim_fleet
from fleetctl.flight.fanout import OFFBOARD_STREAM_S, arm_all, hold_all, start_offboard_all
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
    result = await start_offboard_all(fleet.vehicles, fleet.clock)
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
    result = await start_offboard_all(fleet.vehicles, fleet.clock)
    assert [r.vehicle_id for r in result.failed] == ["v0"]
    assert all("Hold because v0 did not enter offboard" in r.undone for r in result.results)
    assert all(ap.mode is FlightMode.HOLD for ap in fleet.world.autopilots)


class RefusesFirstSwitch:
    """A vehicle whose first switch to Offboard PX4 refuses (its setpoint lost on the link)."""

    def __init__(self, inner):
        self.inner, self.tries = inner, 0

    def __getattr__(self, name):
        return getattr(self.inner, name)

    @property
    def id(self):
        return self.inner.id

    async def start_offboard(self):
        self.tries += 1
        if self.tries == 1:
            raise CommandRejected(self.id, "start offboard: COMMAND_DENIED (Switching to Offboard is currently not "
                                           "available)")
        await self.inner.start_offboard()


async def test_a_refused_switch_is_tried_again_after_more_of_the_stream():
    fleet = sim_fleet(2)
    await arm_all(fleet.vehicles)
    flaky = RefusesFirstSwitch(fleet.vehicles[1])
    t0 = fleet.clock.now()
    result = await start_offboard_all([fleet.vehicles[0], flaky], fleet.clock)
    assert result.ok and flaky.tries == 2
    assert all(ap.mode is FlightMode.OFFBOARD for ap in fleet.world.autopilots)
    assert fleet.clock.now() - t0 >= 2 * OFFBOARD_STREAM_S - 1e-9  # a stream before each try
