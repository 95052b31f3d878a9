"""The reference body's tag (``fleetctl/sim/tag.py``) on the World: ``--sim``'s clock runs from t = 0,
a rehearsal's (``fleetctl emulate``) only while any vehicle is armed, back amid the fleet after it
landed; its truth file has a line per write, at the tag's place."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from fleetctl.config import FleetConfig
from fleetctl.sim.emulate.sensor_emulator import hold_in_air
from fleetctl.sim.fleet import build_sim_world
from fleetctl.sim.tag import Tag, TagTruthFile

NORTH_EAST = np.array([math.cos(math.pi / 4), math.sin(math.pi / 4)])  # "line": 1 m/s toward north-east


def test_the_simulators_tag_walks_from_the_worlds_start():
    fleet = build_sim_world(FleetConfig(), "line", "square", 1)
    fleet.world.step_to(5.0)  # nobody armed
    assert fleet.world.body_pos_ned_m[:2] == pytest.approx(5.0 * NORTH_EAST, abs=1e-9)


def test_the_emulators_tag_waits_for_the_takeoff_and_meets_the_next_flight_amid_the_fleet():
    fleet = build_sim_world(FleetConfig(), "line", "square", 1, tag_waits_for_fleet=True)
    world, tag = fleet.world, fleet.world.tag
    world.step_to(30.0)  # the emulator up, nobody armed yet: the tag stands at the fleet's centre
    assert (tag.t_s, *tag.pos_ned_m) == (0.0, 0.0, 0.0, 0.0)
    hold_in_air(world, 5.0)  # every vehicle armed
    world.step_to(40.0)
    assert tag.t_s == pytest.approx(10.0 - world.sim.physics_dt_s, abs=1e-6)  # from the first armed step on
    assert tag.pos_ned_m[:2] == pytest.approx(tag.t_s * NORTH_EAST, abs=1e-6)
    world.pos_ned_m[:, :2] += [30.0, -20.0]  # the fleet lands 36 m away, and disarms
    world.pos_ned_m[:, 2] = 0.0
    for ap in world.autopilots:
        ap.disarm(world.t_s, in_air=False)
    world.step_to(41.0)
    centre = world.pos_ned_m[:, :2].mean(axis=0)
    assert tag.t_s == 0.0 and tag.pos_ned_m[:2] == pytest.approx(centre, abs=1e-9)
    assert np.linalg.norm(centre) > 35.0


def test_the_truth_file_holds_where_the_tag_was(tmp_path):
    fleet = build_sim_world(FleetConfig(), "line", "square", 1)
    truth = TagTruthFile(tmp_path / "tag.jsonl", fleet.frame)
    for t in (1.0, 2.0):
        fleet.world.step_to(t)
        truth.write(fleet.world.tag, 1000.0 + t)
    truth.close()
    truth.write(fleet.world.tag, 1003.0)  # closed: nothing more
    lines = [json.loads(line) for line in (tmp_path / "tag.jsonl").read_text().splitlines()]
    assert [line["wall_s"] for line in lines] == [1001.0, 1002.0]
    north, east = fleet.frame.to_ned(lines[-1]["lat"], lines[-1]["lon"])[:2]
    assert (north, east) == pytest.approx(2.0 * NORTH_EAST, abs=1e-3)
    assert (lines[-1]["t_s"], lines[-1]["vn"]) == pytest.approx((2.0, NORTH_EAST[0]), abs=1e-4)


def test_a_hover_scenario_has_no_tag():
    assert not Tag("hover", 1, 0.05).present
    assert build_sim_world(FleetConfig(), "hover", "square", 1).world.body_pos_ned_m is None
