"""The radio budget (fleetctl/preflight/radio_demand.py) against MAVLink's definitions and against
what PX4 SITL sent through the simulated radio (bench/data/radio_traffic_px4.json, written by
``python -m bench.radio_traffic DIR loopback-1 --json``)."""

import json
from pathlib import Path

import pytest
from pymavlink.dialects.v20 import all as mavlink2

from fleetctl.preflight.radio_demand import (
    FRAME_OVERHEAD_B,
    PAYLOAD_B,
    down_messages,
    frame_b,
    up_messages,
    vehicle_demand_b_s,
)

MEASURED = json.loads((Path(__file__).parent.parent / "bench" / "data" / "radio_traffic_px4.json").read_text())


def _key(name: str) -> str | int:
    return int(name.removeprefix("id ")) if name.startswith("id ") else name


def test_payload_sizes_are_mavlinks():
    for name, size in PAYLOAD_B.items():
        cls = mavlink2.mavlink_map[getattr(mavlink2, f"MAVLINK_MSG_ID_{name}")]
        assert cls.unpacker.size == size, name
    assert frame_b("SET_POSITION_TARGET_LOCAL_NED") == 65 and frame_b("HEARTBEAT") == 21  # SENSORS.md "Links"
    assert FRAME_OVERHEAD_B == 12


@pytest.mark.parametrize(("direction", "model"), [("down", down_messages(20.0, 10.0)), ("up", up_messages(20.0))])
def test_the_model_has_every_message_pX4_and_fleetctl_sent_at_its_rate(direction, model):
    measured = {_key(name): (hz, size) for name, (hz, size) in MEASURED[direction].items()}
    assert set(measured) == set(model)
    for message, (hz, size) in measured.items():
        assert model[message] == pytest.approx(hz, rel=0.1, abs=0.1), message
        assert size <= frame_b(message), message  # MAVLink 2 trims a payload's zero tail: never longer


def test_the_budget_agrees_with_what_the_links_carried():
    up, down = vehicle_demand_b_s(20.0, 10.0)
    assert (up, down) == pytest.approx((1893.0, 2547.8), abs=0.5)
    measured_down = sum(hz * size for hz, size in MEASURED["down"].values())
    measured_up = sum(hz * size for hz, size in MEASURED["up"].values())
    assert measured_down == pytest.approx(2143, abs=5) and measured_up == pytest.approx(1862, abs=5)
    assert up == pytest.approx(measured_up, rel=0.03)
    # the model counts every frame whole: 405 B/s above what SIH's zero-tailed payloads took, 262 of
    # them DISTANCE_SENSOR's fields of view, orientation and signal quality
    assert down - measured_down == pytest.approx(405, abs=10)
    laser_hz, laser_b = MEASURED["down"]["DISTANCE_SENSOR"]
    assert 10 * frame_b("DISTANCE_SENSOR") - laser_hz * laser_b == pytest.approx(262, abs=5)


def test_the_demand_follows_the_loop_rate_and_the_laser():
    up20, down20 = vehicle_demand_b_s(20.0, 10.0)
    assert vehicle_demand_b_s(20.0, 0.0)[1] == pytest.approx(down20 - 10 * 51)  # no PX4 laser asked
    up50, down50 = vehicle_demand_b_s(50.0, 10.0)
    assert down50 - down20 == pytest.approx(30 * 40)  # GLOBAL_POSITION_INT, 40 bytes, 30 Hz more
    assert up50 == pytest.approx(1.4 * 50 * 65 + 21 + 2 * 26)
    assert vehicle_demand_b_s(10.0, 5.0)[0] == up20  # below 20 Hz MAVSDK's resend sets the pace
