"""The mission loop's exits: interrupts, exceptions, refusals, a lost link, a missing UWB pair.

Over 300 lines: the mission loop's exits, each a fault wrapper of the same simulated fleet (make_mission).
"""

import asyncio
import math
from dataclasses import replace
from datetime import UTC, datetime

import numpy as np
import pytest

from fleetctl.config import default_config
from fleetctl.control.step import Goal
from fleetctl.drivers.sim import build_sim_fleet
from fleetctl.flight.mission import FleetHandle, FlightPlan, Mission, MissionAborted
from fleetctl.flight.orders import FleetOrders
from fleetctl.flightlog import FlightLogWriter, read_flight_log
from fleetctl.sensors.base import SensorFrame
from fleetctl.vehicle import CommandRejected, FlightMode


def make_mission(
    tmp_path,
    *,
    mode="hover",
    scenario="hover",
    duration=30.0,
    vehicles=None,
    sensors=None,
    config=None,
    on_tick=None,
    held_timeout_s=None,
):
    """A simulated flight; ``vehicles`` / ``sensors`` (functions of the fleet) wrap its own."""
    config = config or default_config()
    if held_timeout_s is not None:
        config = replace(config, safety=replace(config.safety, held_timeout_s=held_timeout_s))
    fleet = build_sim_fleet(config, scenario, "square", seed=3)
    log = FlightLogWriter(tmp_path / "f.jsonl")
    handle = FleetHandle(
        vehicles(fleet) if vehicles else fleet.vehicles,
        sensors(fleet) if sensors else fleet.sensors,
        fleet.clock,
        "sim",
        truth=fleet.truth,
    )
    mission = Mission(handle, config, FlightPlan(Goal(mode), duration), log, on_tick=on_tick)
    return mission, fleet, log


def one_failing(index, **failure):
    """The fleet's vehicles with vehicle ``index`` wrapped in :class:`Failing`."""

    def wrap(fleet):
        vehicles = list(fleet.vehicles)
        vehicles[index] = Failing(vehicles[index], fleet.world, **failure)
        return vehicles

    return wrap


async def test_first_interrupt_holds_every_vehicle_second_lands(tmp_path):
    box = {}

    def on_tick(record):
        if record["phase"] == "mission" and record["t"] >= 12.0 and box["m"].interrupts == 0:
            box["m"].interrupt()
        if record["phase"] == "held" and record["t"] >= 15.0 and box["m"].interrupts == 1:
            assert all(v["mode"] == "hold" for v in record["vehicles"])
            box["m"].interrupt()

    mission, fleet, log = make_mission(tmp_path, on_tick=on_tick)
    box["m"] = mission
    result = await mission.run()
    log.close()
    assert result.reason == "interrupted"
    flight = read_flight_log(tmp_path / "f.jsonl")
    phases = [t["phase"] for t in flight.ticks]
    assert "held" in phases and phases[-1] == "land"
    held = [t for t in flight.ticks if t["phase"] == "held"]
    assert all(v["cmd"] is None for t in held for v in t["vehicles"])  # no setpoints while held
    assert all(not ap.armed for ap in fleet.world.autopilots)
    assert np.all(fleet.world.pos_ned_m[:, 2] == 0.0)


async def test_one_interrupt_holds_then_lands_after_the_held_timeout_and_says_so(tmp_path):
    """On the commit before this one, the simulator ended the flight 10 s later with every
    vehicle armed in Hold in the air, and nothing said so."""
    box = {}

    def on_tick(record):
        if record["phase"] == "mission" and box["m"].interrupts == 0:
            box["m"].interrupt()

    mission, fleet, log = make_mission(tmp_path, on_tick=on_tick, held_timeout_s=4.0)
    box["m"] = mission
    assert (await mission.run()).reason == "interrupted"
    log.close()
    assert not any(ap.armed for ap in fleet.world.autopilots)
    flight = read_flight_log(tmp_path / "f.jsonl")
    texts = [e["text"] for e in flight.events]
    held = texts.index("operator interrupt: every vehicle holds; Ctrl-C lands them now, or they land in 4 s")
    assert texts[held + 1] == "held for 4 s: landing every vehicle"
    assert texts[-1] == "every vehicle landed and disarmed"
    held_ticks = [t["t"] for t in flight.ticks if t["phase"] == "held"]
    assert 3.9 <= held_ticks[-1] - held_ticks[0] <= 4.1


class Wrapped:
    """A simulated vehicle seen through a test's wrapper: everything not overridden is the inner one's."""

    def __init__(self, inner, world):
        self.inner, self.world = inner, world
        self._frozen = None

    def __getattr__(self, name):
        return getattr(self.inner, name)

    @property
    def id(self):
        return self.inner.id


class SlowToConnect(Wrapped):
    """A vehicle whose link takes ``delay_s`` of wall-clock time to come up (a radio, a busy network)."""

    def __init__(self, inner, world, delay_s):
        super().__init__(inner, world)
        self.delay_s = delay_s

    async def connect(self, timeout_s):
        await asyncio.sleep(self.delay_s)
        await self.inner.connect(timeout_s)


async def test_the_logs_started_is_the_wall_clock_time_of_t_zero_not_of_the_header_after_connecting(tmp_path):
    # started + t is a tick's wall-clock time (docs/flight-log.md), what outside truth such as
    # fleetctl sitl's tag path is matched by; the header is written after connecting, 0.5 s later here
    before = datetime.now(UTC)
    mission, _, log = make_mission(
        tmp_path, duration=1.0, vehicles=lambda f: [SlowToConnect(v, f.world, 0.5) for v in f.vehicles]
    )
    with log:
        await mission.run()
    started = datetime.fromisoformat(read_flight_log(tmp_path / "f.jsonl").header["started"])
    assert 0.0 <= (started - before).total_seconds() < 0.25


class Failing(Wrapped):
    """A vehicle that behaves until ``after_s`` of simulated time, then fails as told."""

    def __init__(self, inner, world, *, after_s=math.inf, arm=None, offboard=None, crash=False, freeze=False):
        super().__init__(inner, world)
        self.after_s = after_s
        self.arm_error, self.offboard_error, self.crash, self.freeze = arm, offboard, crash, freeze

    async def arm(self):
        if self.arm_error:
            raise CommandRejected(self.id, self.arm_error)
        await self.inner.arm()

    async def start_offboard(self):
        if self.offboard_error:
            raise CommandRejected(self.id, self.offboard_error)
        await self.inner.start_offboard()

    async def set_velocity_ned(self, *args):
        if self.crash and self.world.t_s > self.after_s:
            raise RuntimeError("simulated bug in a backend")
        await self.inner.set_velocity_ned(*args)

    def telemetry(self):
        t = self.inner.telemetry()
        if self.freeze and self.world.t_s > self.after_s:
            self._frozen = self._frozen or t
            return self._frozen
        return t


async def test_an_exception_holds_every_vehicle_and_the_log_survives(tmp_path):
    mission, fleet, log = make_mission(tmp_path, vehicles=one_failing(2, after_s=15.0, crash=True))
    with pytest.raises(RuntimeError, match="simulated bug"):
        await mission.run()
    log.close()
    assert all(ap.mode is FlightMode.HOLD for ap in fleet.world.autopilots)
    flight = read_flight_log(tmp_path / "f.jsonl")
    assert not flight.truncated
    assert any("flight aborted: simulated bug" in e["text"] and e["level"] == "error" for e in flight.events)


async def test_a_failing_setpoint_does_not_keep_the_others_from_theirs():
    """The sends are awaited in turn (flight/orders.py): the first failure is raised after the
    rest of the fleet got its setpoint, as when they ran side by side."""

    class Recording:
        def __init__(self, fails: bool) -> None:
            self.fails, self.setpoints = fails, []

        async def set_velocity_ned(self, *setpoint):
            if self.fails:
                raise RuntimeError("simulated bug in a backend")
            self.setpoints.append(setpoint)

    vehicles = [Recording(fails=i == 1) for i in range(4)]
    orders = FleetOrders(vehicles, events=None)
    command = np.arange(12.0).reshape(4, 3)
    with pytest.raises(RuntimeError, match="simulated bug"):
        await orders.send(command, np.array([10.0, 20.0, 30.0, 40.0]), np.array([True, True, True, False]))
    assert [v.setpoints for v in vehicles] == [[(0.0, 1.0, 2.0, 10.0)], [], [(6.0, 7.0, 8.0, 30.0)], []]


async def test_a_vehicle_that_refuses_to_arm_leaves_the_fleet_disarmed(tmp_path):
    mission, fleet, _ = make_mission(
        tmp_path, duration=10.0, vehicles=one_failing(1, arm="arming denied: preflight checks failed")
    )
    with pytest.raises(MissionAborted, match="v1: arming denied: preflight checks failed; every vehicle disarmed"):
        await mission.run()
    assert not any(ap.armed for ap in fleet.world.autopilots)


async def test_offboard_refused_holds_every_vehicle_and_disarms_them_on_the_ground(tmp_path):
    """The fan-out's rule (flight/fanout.py), flown by the mission: Hold for all, then disarm on
    the ground. On the commit before this one the mission disarmed without Hold."""
    mission, fleet, log = make_mission(
        tmp_path, duration=10.0, vehicles=one_failing(3, offboard="offboard rejected: no setpoint stream")
    )
    with pytest.raises(MissionAborted) as aborted:
        await mission.run()
    log.close()
    assert str(aborted.value) == (
        "offboard refused: v3: offboard rejected: no setpoint stream; "
        "every vehicle to Hold, those on the ground disarmed"
    )
    assert [ap.mode for ap in fleet.world.autopilots] == [FlightMode.HOLD] * 4
    assert not any(ap.armed for ap in fleet.world.autopilots)
    events = read_flight_log(tmp_path / "f.jsonl").events
    assert [(e["vehicle"], e["text"]) for e in events if e["level"] == "error"] == [
        ("v3", "start offboard failed: offboard rejected: no setpoint stream")
    ]


async def test_the_simulated_autopilot_refuses_offboard_without_setpoints():
    fleet = build_sim_fleet(default_config(), "hover", "square", seed=3)
    v = fleet.vehicles[0]
    await v.connect(1.0)
    await v.arm()
    with pytest.raises(CommandRejected, match="v0: offboard rejected: no setpoint stream"):
        await v.start_offboard()


async def test_a_lost_link_takes_the_vehicle_out_and_by_default_the_rest_hold(tmp_path):
    mission, fleet, _ = make_mission(
        tmp_path, duration=60.0, vehicles=one_failing(0, after_s=10.0, freeze=True), held_timeout_s=2.0
    )
    result = await mission.run()
    mission.log.close()
    assert result.reason == "failsafe: link_lost"
    flight = read_flight_log(tmp_path / "f.jsonl")
    held = [t for t in flight.ticks if t["phase"] == "held"]
    assert held and all([v["mode"] for v in t["vehicles"][1:]] == ["hold"] * 3 for t in held[5:])
    assert not any(ap.armed for ap in fleet.world.autopilots[1:])  # then they landed
    lost = [e["text"] for e in flight.events if e["vehicle"] == "v0"]
    assert lost[0].startswith("link lost (no telemetry for 1 s): left the formation; fleet: hold")
    # the end says the truth about the vehicle fleetctl lost, not "every vehicle landed"
    assert lost[-1].startswith("at the end: no link (last seen ") and lost[-1].endswith("check it and land it")
    assert "every vehicle landed and disarmed" not in [e["text"] for e in flight.events]


async def test_a_lost_link_takes_the_vehicle_out_and_the_rest_reform(tmp_path):
    config = default_config()
    config = replace(config, safety=replace(config.safety, on_link_loss="continue"))
    mission, fleet, _ = make_mission(
        tmp_path, duration=60.0, vehicles=one_failing(0, after_s=10.0, freeze=True), config=config
    )
    await mission.run()
    mission.log.close()
    flight = read_flight_log(tmp_path / "f.jsonl")
    assert any(e["vehicle"] == "v0" and e["text"].startswith("link lost") for e in flight.events)
    final = flight.ticks[-200]  # late in the mission, before landing
    assert final["active"] == [False, True, True, True]
    pos = np.array([[p["n"], p["e"]] for p in final["truth"]["vehicles"][1:]])
    i, j = np.triu_indices(3, 1)
    d = np.linalg.norm(pos[i] - pos[j], axis=1)
    np.testing.assert_allclose(d, 11.636, atol=0.3)  # three vehicles: the eq. 4.9 triangle


class WithoutPair:
    """Sensors whose UWB pair (0, 1) never reports, both ways."""

    def __init__(self, inner):
        self.inner = inner

    def frame(self):
        f = self.inner.frame()
        m, s = f.uwb_m.copy(), f.uwb_stamp_s.copy()
        m[0, 1] = m[1, 0] = np.nan
        s[0, 1] = s[1, 0] = -np.inf
        return SensorFrame(f.laser_m, f.laser_stamp_s, m, s)


async def test_a_pair_without_uwb_falls_back_to_gnss_and_says_so(tmp_path):
    mission, fleet, _ = make_mission(tmp_path, duration=40.0, sensors=lambda fleet: WithoutPair(fleet.sensors))
    await mission.run()
    mission.log.close()
    flight = read_flight_log(tmp_path / "f.jsonl")
    assert any(e["text"] == "pair v0-v1: no fresh UWB range, using the GNSS distance" for e in flight.events)
    mission_ticks = [t for t in flight.ticks if t["phase"] == "mission"]
    assert all(t["gnss_fallback"] == [[0, 1]] for t in mission_ticks)
    p = mission_ticks[-1]["truth"]["vehicles"]
    d01 = math.hypot(p[0]["n"] - p[1]["n"], p[0]["e"] - p[1]["e"])
    assert min(abs(d01 - 10.314), abs(d01 - 14.586)) < 0.3


class LaserGoesFar:
    """The laser of vehicle 2 reports "too far" (no distance) from ``after_s`` on."""

    def __init__(self, fleet, after_s):
        self.inner, self.world, self.after_s = fleet.sensors, fleet.world, after_s

    def frame(self):
        f = self.inner.frame()
        if self.world.t_s < self.after_s:
            return f
        laser = f.laser_m.copy()
        laser[2] = np.nan
        return SensorFrame(laser, f.laser_stamp_s, f.uwb_m, f.uwb_stamp_s)


async def test_an_invalid_laser_falls_back_to_relative_altitude_and_says_so(tmp_path):
    mission, fleet, _ = make_mission(tmp_path, sensors=lambda fleet: LaserGoesFar(fleet, 15.0))
    await mission.run()
    mission.log.close()
    flight = read_flight_log(tmp_path / "f.jsonl")
    events = [e for e in flight.events if e["vehicle"] == "v2"]
    assert events[0]["text"] == "laser stale or invalid: height from PX4's relative altitude"
    assert 15.0 <= events[0]["t"] <= 15.1
    late = [t for t in flight.ticks if t["phase"] == "mission"][-1]
    assert late["vehicles"][2]["laser"] == late["vehicles"][2]["alt"]  # the height the laws used
    assert abs(-late["truth"]["vehicles"][2]["d"] - 5.0) < 0.3  # still holding h_des


async def test_a_laser_lost_in_the_climb_is_told_when_the_mission_begins(tmp_path):
    mission, fleet, _ = make_mission(tmp_path, sensors=lambda fleet: LaserGoesFar(fleet, 2.0))
    await mission.run()
    mission.log.close()
    flight = read_flight_log(tmp_path / "f.jsonl")
    first = next(t for t in flight.ticks if t["phase"] == "mission")
    assert first["t"] > 2.5  # the laser was lost in the climb, before the mission
    said = [(e["t"], e["text"]) for e in flight.events if e["vehicle"] == "v2"]
    assert said[0] == (first["t"], "laser stale or invalid: height from PX4's relative altitude")


async def test_the_autopilots_status_texts_reach_the_log_naming_vehicle_and_severity(tmp_path):
    """PX4's STATUSTEXTs become events (on the commit before this one nothing drained them)."""
    mission, fleet, log = make_mission(tmp_path, duration=5.0)
    await mission.run()
    log.close()
    events = read_flight_log(tmp_path / "f.jsonl").events
    landed = [e for e in events if e.get("px4_severity")]
    assert sorted(e["vehicle"] for e in landed) == ["v0", "v1", "v2", "v3"]
    assert {(e["level"], e["px4_severity"], e["text"]) for e in landed} == {("info", "INFO", "PX4: Landing detected")}


def test_the_console_shows_px4_warnings_but_not_its_info_texts():
    import io

    from rich.console import Console

    from fleetctl.flight.run import _show

    out = io.StringIO()
    console = Console(file=out, width=200)
    base = {"type": "event", "t": 1.0, "vehicle": "v2"}
    _show(console, {**base, "level": "info", "text": "PX4: Landing detected", "px4_severity": "INFO"})
    _show(console, {**base, "level": "warning", "text": "PX4: Failsafe: offboard lost", "px4_severity": "WARNING"})
    _show(console, {**base, "level": "info", "text": "at 5 m; hover begins"})
    assert out.getvalue().splitlines() == [
        "[   1.00 s] warning v2: PX4: Failsafe: offboard lost",
        "[   1.00 s] info    v2: at 5 m; hover begins",
    ]


class FrozenLink(Wrapped):
    """A vehicle whose link freezes in each ``(at_s, until_s)`` window (PX4 SIGSTOPped, then SIGCONT)
    while, as MAVSDK does, the last offboard setpoint keeps reaching its autopilot."""

    def __init__(self, inner, world, *windows):
        super().__init__(inner, world)
        self.windows = windows
        self.setpoints = []  # (time, setpoint) of every setpoint fleetctl sent

    async def set_velocity_ned(self, *setpoint):
        self.setpoints.append((self.world.t_s, setpoint))
        await self.inner.set_velocity_ned(*setpoint)

    def telemetry(self):
        if self.setpoints and self.inner.telemetry().mode is FlightMode.OFFBOARD:  # MAVSDK's resend
            vn, ve, vd, yaw = self.setpoints[-1][1]
            self.world.autopilots[self.inner.index].set_setpoint(self.world.t_s, (vn, ve, vd), yaw)
        t = self.inner.telemetry()
        if any(at < self.world.t_s < until for at, until in self.windows):
            self._frozen = self._frozen or t
            return self._frozen
        self._frozen = None
        return t


async def test_a_vehicle_back_from_a_frozen_link_in_offboard_is_held_then_landed_with_the_fleet(tmp_path):
    """After SIGCONT a frozen PX4 flew MAVSDK's resent setpoint on, unsupervised, and
    fleetctl said "every vehicle landed and disarmed". Now it gets a zero setpoint when released,
    Hold when its link returns, and lands with the fleet."""
    frozen = {}

    def freeze(fleet):
        vehicles = list(fleet.vehicles)
        vehicles[2] = frozen["v2"] = FrozenLink(vehicles[2], fleet.world, (12.0, 16.0))
        return vehicles

    mission, fleet, log = make_mission(tmp_path, duration=60.0, vehicles=freeze, held_timeout_s=10.0)
    result = await mission.run()
    log.close()
    assert result.reason == "failsafe: link_lost"
    released_at = next(e["t"] for e in mission.events if e["text"].startswith("link lost"))
    after = [sp for t, sp in frozen["v2"].setpoints if t >= released_at - 0.05]
    assert after and all(sp[:3] == (0.0, 0.0, 0.0) for sp in after)  # what MAVSDK resends is harmless
    texts = [(e["vehicle"], e["text"]) for e in read_flight_log(tmp_path / "f.jsonl").events]
    assert ("v2", "link back, in Offboard without fleetctl's setpoints: commanding Hold") in texts
    assert texts[-1] == (None, "every vehicle landed and disarmed")
    assert not any(ap.armed for ap in fleet.world.autopilots)
    assert np.all(fleet.world.pos_ned_m[:, 2] == 0.0)


async def test_a_released_vehicle_that_loses_its_link_again_is_announced_each_time(tmp_path):
    """The failsafe monitor announces the loss that releases a vehicle; its later losses (the link
    came back, then went again) are announced too, and its return each time."""

    def twice(fleet):
        vehicles = list(fleet.vehicles)
        vehicles[2] = FrozenLink(vehicles[2], fleet.world, (12.0, 16.0), (18.0, 22.0))
        return vehicles

    mission, fleet, log = make_mission(tmp_path, duration=60.0, vehicles=twice, held_timeout_s=15.0)
    await mission.run()
    log.close()
    v2 = [(e["t"], e["text"]) for e in read_flight_log(tmp_path / "f.jsonl").events if e.get("vehicle") == "v2"]
    lost = [t for t, text in v2 if text.startswith("link lost")]
    back = [t for t, text in v2 if text.startswith("link back:")]
    assert len(lost) == 2 and len(back) == 2, v2
    assert lost[0] < back[0] < lost[1] < back[1]
    assert any(text.startswith("link lost; last seen") for _, text in v2), v2  # the second, said by the supervisor


class LateMode(Wrapped):
    """A vehicle whose reported mode lags PX4's by ``lag_s`` (HEARTBEAT at 1 Hz on a MAVSDK link)."""

    def __init__(self, inner, world, lag_s):
        super().__init__(inner, world)
        self.lag_s = lag_s
        self._mode, self._before, self._changed = None, None, -math.inf  # PX4's mode, the one before, when

    def telemetry(self):
        t = self.inner.telemetry()
        if t.mode is not self._mode:
            self._before, self._mode, self._changed = self._mode, t.mode, self.world.t_s
        if self._before is not None and self.world.t_s - self._changed < self.lag_s:
            return replace(t, mode=self._before)
        return t


async def test_the_end_reports_the_mode_px4_is_in_not_the_offboard_a_late_heartbeat_still_shows(tmp_path):
    """Against PX4 SITL with end action hold, the end said "in offboard" of vehicles PX4 had in Hold."""

    def late(fleet):
        return [LateMode(v, fleet.world, lag_s=1.0) for v in fleet.vehicles]

    config = default_config()
    config = replace(config, mission=replace(config.mission, end_action="hold"))
    mission, fleet, log = make_mission(tmp_path, duration=3.0, vehicles=late, config=config)
    await mission.run()
    log.close()
    ends = [e["text"] for e in read_flight_log(tmp_path / "f.jsonl").events if e["text"].startswith("at the end")]
    assert len(ends) == 4 and all(", in hold; fleetctl leaves it so" in text for text in ends), ends
