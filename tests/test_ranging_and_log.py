import json
import math
from dataclasses import replace

import numpy as np
import pytest

from fleetctl.config import default_config
from fleetctl.config.schema import VehicleConfig
from fleetctl.drivers.sim import build_sim_fleet
from fleetctl.estimation.ranging import RangeGate, fused_pair_ranges
from fleetctl.flight.inputs import FleetInputs
from fleetctl.flightlog import FlightLogError, FlightLogWriter, read_flight_log


def test_gate_follows_a_moving_range_and_rejects_long_outliers():
    gate = RangeGate((1,), gate_m=0.25)
    rng = np.random.default_rng(0)
    accepted = rejected = 0
    for k in range(400):
        t = k * 0.05
        truth = 10.0 + 3.0 * t  # closing at 3 m/s: a median gate would lag 0.15 m a sample
        outlier = k % 25 == 12
        reading = truth + rng.normal(0, 0.05) + (0.8 if outlier else 0.0)
        before = gate.rejected_total
        gate.update(np.array([reading]), np.array([t]))
        if gate.rejected_total > before:
            rejected += 1
            assert outlier, f"good reading rejected at t={t}"
        else:
            accepted += 1
    assert rejected == 16  # every outlier (k = 12, 37, ..., 387)
    assert accepted == 384


def test_gate_reseeds_after_a_persistent_jump():
    gate = RangeGate((1,), gate_m=0.25, max_rejections=4)
    for k in range(20):
        gate.update(np.array([5.0]), np.array([k * 0.05]))
    for k in range(20, 30):
        gate.update(np.array([8.0]), np.array([k * 0.05]))
    assert gate.fresh(30 * 0.05, 0.5)[0] == 8.0


def test_stale_readings_age_out():
    gate = RangeGate((2,))
    gate.update(np.array([3.0, 4.0]), np.array([0.0, 1.0]))
    np.testing.assert_array_equal(gate.fresh(1.2, 0.5), [np.nan, 4.0])


def test_pair_fusion_uses_the_mean_of_both_directions_or_the_one_there_is():
    r = np.array([[np.nan, 10.0, np.nan], [10.2, np.nan, np.nan], [7.0, np.nan, np.nan]])
    fused = fused_pair_ranges(r)
    assert fused[0, 1] == pytest.approx(10.1) and fused[1, 0] == pytest.approx(10.1)
    assert fused[0, 2] == 7.0 and fused[2, 0] == 7.0
    assert np.isnan(fused[1, 2]) and np.isnan(fused[0, 0])


def test_log_round_trip_and_nan_becomes_null(tmp_path):
    path = tmp_path / "f.jsonl"
    with FlightLogWriter(path) as log:
        log.header(mode="hover", backend="sim", config={"a": 1}, origin={"lat": 45.0, "lon": 7.0})
        log.tick({"t": 0.0, "x": float("nan")})
        log.event({"t": 0.05, "level": "warning", "vehicle": "v1", "text": "something"})
    back = read_flight_log(path)
    assert back.header["mode"] == "hover" and back.ticks[0]["x"] is None
    assert back.events[0] == {"type": "event", "t": 0.05, "level": "warning", "vehicle": "v1", "text": "something"}
    assert not back.truncated


def test_a_log_cut_short_is_read_to_its_last_complete_line(tmp_path):
    path = tmp_path / "f.jsonl"
    with FlightLogWriter(path) as log:
        log.header(mode="hover", backend="sim", config={}, origin={"lat": 45.0, "lon": 7.0})
        log.tick({"t": 0.0})
    with path.open("a") as f:
        f.write('{"type": "tick", "t": 0.0')  # the crash
    back = read_flight_log(path)
    assert back.truncated and len(back.ticks) == 1


def test_every_line_is_on_disk_before_the_writer_closes(tmp_path):
    path = tmp_path / "f.jsonl"
    log = FlightLogWriter(path)
    log.header(mode="track", backend="sim", config={}, origin={"lat": 1.0, "lon": 2.0})
    log.tick({"t": 0.0})
    assert [json.loads(line)["type"] for line in path.read_text().splitlines()] == ["header", "tick"]
    log.close()


@pytest.mark.parametrize("text, message", [("", "empty file"), ("hello\n", "line 1 is not JSON"),
                                           ('{"type": "tick"}\n', "not a flight log header")])
def test_not_a_flight_log(tmp_path, text, message):
    path = tmp_path / "x.jsonl"
    path.write_text(text)
    with pytest.raises(FlightLogError, match=message):
        read_flight_log(path)


async def test_a_vehicle_without_a_position_leaves_the_others_gnss_distances_alone():
    """Its row and column are NaN (``gnss_distance_matrix_m``); it is not placed at 0 N 0 E, which
    moved the frame the others' distances were taken in by thousands of kilometres."""
    config = default_config()
    fleet = build_sim_fleet(config, "hover", "square", seed=3)
    for v in fleet.vehicles:
        await v.connect(1.0)
    inputs = FleetInputs(fleet.vehicles, fleet.sensors, config)
    now, released = fleet.clock.now(), np.zeros(4, bool)
    every = inputs.gather(now, released, np.zeros(len(released))).state.gnss_distance_m
    with_position = fleet.vehicles[3].telemetry
    fleet.vehicles[3].telemetry = lambda: replace(with_position(), lat_deg=math.nan, lon_deg=math.nan)
    three = inputs.gather(now, released, np.zeros(len(released))).state.gnss_distance_m
    assert np.isnan(three[3]).all() and np.isnan(three[:, 3]).all()
    np.testing.assert_allclose(three[:3, :3], every[:3, :3], atol=1e-6)
    assert every[0, 1] > 1.0


@pytest.mark.parametrize("position_after_laser_s, told", [(0.09, False), (0.52, True)])
async def test_a_px4_laser_is_blamed_only_when_positions_outlive_it(position_after_laser_s, told):
    """Both of v1's streams stop, the position's last message 90 ms after the laser's: at 0.55 s the
    laser is stale but the position is not yet (0.46 s), and the link's loss is what to tell. A
    position that kept coming more than the timeout after the laser's last reading blames the laser."""
    config = default_config()
    config = replace(config, vehicles=tuple(VehicleConfig(id=f"v{i}", url="udpin://0.0.0.0:1") for i in range(4)))
    fleet = build_sim_fleet(config, "hover", "square", seed=3)
    for v in fleet.vehicles:
        await v.connect(1.0)
    inputs = FleetInputs(fleet.vehicles, fleet.sensors, config)
    now = fleet.clock.now()
    laser_s = now - 0.55
    position_s = laser_s + position_after_laser_s
    t = replace(fleet.vehicles[1].telemetry(), distance_sensor_stamp_s=laser_s, stamp_s=position_s)
    fleet.vehicles[1].telemetry = lambda: t
    gathered = inputs.gather(now, np.zeros(4, bool), np.zeros(4))
    assert gathered.laser_failed.tolist() == [False, told, False, False]
    assert gathered.state.height_m[1] == t.alt_rel_m  # stale either way: the height falls back


async def test_a_px4_laser_height_follows_the_climb_since_its_reading():
    """PX4's DISTANCE_SENSOR comes at 5 Hz, the position and velocity at 20: the laser's 5.0 m that
    arrived 0.1 s ago is 5.2 m now, climbing at 2 m/s; 4.9 m descending at 1 m/s."""
    config = replace(default_config(), vehicles=(VehicleConfig(id="v0", url="udpin://0.0.0.0:1"),))
    fleet = build_sim_fleet(config, "hover", "line", seed=3)
    await fleet.vehicles[0].connect(1.0)
    inputs = FleetInputs(fleet.vehicles, fleet.sensors, config)
    now = fleet.clock.now()
    read = replace(fleet.vehicles[0].telemetry(), distance_sensor_m=5.0, distance_sensor_stamp_s=now - 0.1)
    for down_m_s, height_m in ((-2.0, 5.2), (1.0, 4.9)):
        fleet.vehicles[0].telemetry = lambda d=down_m_s: replace(read, vel_ned_m_s=(0.0, 0.0, d))
        assert inputs.gather(now, np.zeros(1, bool), np.zeros(1)).state.height_m[0] == pytest.approx(height_m)


async def test_a_distrusted_uwb_module_leaves_the_laws_but_not_the_separation_guard():
    """Were a vehicle's GNSS the liar, its module would be the one distrusted: the guard must still
    hold that GNSS against UWB (the smaller of the two), so it keeps the module's ranges."""
    config = default_config()
    fleet = build_sim_fleet(config, "hover", "square", seed=3)
    for v in fleet.vehicles:
        await v.connect(1.0)
    inputs = FleetInputs(fleet.vehicles, fleet.sensors, config)
    inputs.uwb.distrusted[1] = True
    gathered = inputs.gather(fleet.clock.now(), np.zeros(4, bool), np.zeros(4))
    assert np.isnan(gathered.state.pair_range_m[0, 1]) and np.isnan(gathered.state.target_range_m[1])
    assert gathered.guard_pair_range_m is not None and np.isfinite(gathered.guard_pair_range_m[0, 1])
    assert np.isfinite(gathered.state.pair_range_m[0, 2])
