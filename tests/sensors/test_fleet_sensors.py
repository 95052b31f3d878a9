"""SerialSensors: a whole fleet's serial sensors as one SensorFrame, end to end over the emulator."""

from __future__ import annotations

import math
import time

import numpy as np

from fleetctl.sensors.base import LaserStatus
from fleetctl.sensors.fleet_sensors import SerialSensors
from fleetctl.sensors.serial_port import ReaderOptions
from fleetctl.sim.emulate.sensor_emulator import SensorEmulator, SensorEmulatorOptions
from tests.sensors.emulated import closed_port, config_of, step_for, still_sensors, true_ranges_m, wait_until

FAST = ReaderOptions(read_timeout_s=0.01, backoff_initial_s=0.02, backoff_max_s=0.1)


async def wait_all_connected(emu: SensorEmulator, sensors: SerialSensors, ports: int) -> None:
    """Every port connected and accepted by the emulator (see ``emulated.wait_connected``)."""
    accepted = [*emu.laser_ports, *emu.uwb_ports]
    await wait_until(
        lambda: sum(p.connected for p in sensors.ports()) == ports and sum(bool(p.clients) for p in accepted) == ports
    )


async def test_frame_holds_every_laser_and_range_in_its_vehicles_column() -> None:
    sim_sensors = still_sensors(3, nlos_prob=0.0)
    world = sim_sensors.world
    options = SensorEmulatorOptions(junk_prob=0.05)
    # node ids out of vehicle order, so a column taken from the index instead of the id would show
    emu = SensorEmulator(sim_sensors, laser_base_port=0, node_ids=[7, 3, 5], target_node=12, options=options)
    async with emu:
        config = config_of(emu.fleet_toml())
        assert [v.uwb_node for v in config.vehicles] == [7, 3, 5] and config.target.uwb_node == 12
        async with SerialSensors(config, options=FAST) as sensors:
            assert sensors.column_of_node == {7: 0, 3: 1, 5: 2, 12: 3}
            empty = sensors.frame()
            assert np.all(np.isnan(empty.laser_m)) and np.all(empty.uwb_stamp_s == -np.inf)
            await wait_all_connected(emu, sensors, 6)
            t0 = time.monotonic()
            await step_for(emu, 20)
            await wait_until(lambda: all(p.counters.frames == 20 for p in sensors.ports()))
            frame = sensors.frame()
            truth = true_ranges_m(world)

            assert frame.laser_m.shape == (3,) and frame.uwb_m.shape == (3, 4)
            assert np.all(np.abs(frame.laser_m - 5.0) < 0.1)
            assert np.all(frame.laser_stamp_s > t0) and np.all(frame.laser_stamp_s <= time.monotonic())
            off_diagonal = ~np.eye(3, 4, dtype=bool)
            assert np.all(np.isnan(frame.uwb_m[~off_diagonal])) and np.all(frame.uwb_stamp_s[~off_diagonal] == -np.inf)
            assert np.all(np.abs(frame.uwb_m - truth)[off_diagonal] < 0.2)
            assert np.all(frame.uwb_stamp_s[off_diagonal] > t0)
            # the last range sent by vehicle 1's module to the tag is in row 1, column N, to the millimetre
            assert abs(frame.uwb_m[1, 3] - emu.last_sent_uwb_m[1, 3]) < 0.0005
            assert abs(frame.uwb_m[2, 0] - emu.last_sent_uwb_m[2, 0]) < 0.0005

            frame.laser_m[0] = -1.0  # a copy: the caller cannot corrupt the source
            assert sensors.frame().laser_m[0] != -1.0
            for port in sensors.ports():
                assert port.connected and port.last_error is None
                assert port.counters.checksum_errors == 0
                sent = (emu.laser_ports if port.kind == "laser" else emu.uwb_ports)[port.vehicle_index]
                assert port.counters.resyncs == sent.junk_runs
                assert (port.unknown_nodes, port.invalid_ranges, port.local_node_mismatches) == (0, 0, 0)
            uwb1 = next(p for p in sensors.ports() if p.kind == "uwb" and p.vehicle_id == "v1")
            assert [r.remote_node for r in uwb1.ranges] == [5, 7, 12]
            assert {r.local_node for r in uwb1.ranges} == {3}


async def test_unknown_node_ids_are_ignored_and_counted_and_mavlink_lasers_are_not_read() -> None:
    sim_sensors = still_sensors(2, nlos_prob=0.0)
    async with SensorEmulator(sim_sensors, laser_base_port=0, options=SensorEmulatorOptions(junk_prob=0.0)) as emu:
        text = emu.fleet_toml()
        text = text.replace("[target]\nuwb_node = 9", "[target]\nuwb_node = 8")  # the tag is really node 9
        text = text.replace(f'laser = "{emu.laser_url(1)}"', 'laser = "mavlink"')
        config = config_of(text)
        async with SerialSensors(config, options=FAST) as sensors:
            assert [(p.kind, p.vehicle_id) for p in sensors.ports()] == [("laser", "v0"), ("uwb", "v0"), ("uwb", "v1")]
            await wait_all_connected(emu, sensors, 3)
            await step_for(emu, 10)
            await wait_until(lambda: all(p.counters.frames == 10 for p in sensors.ports()))
            frame = sensors.frame()
            truth = true_ranges_m(sim_sensors.world)
            assert abs(frame.laser_m[0] - 5.0) < 0.1
            assert math.isnan(frame.laser_m[1]) and frame.laser_stamp_s[1] == -np.inf  # PX4's, not ours
            assert np.all(np.isnan(frame.uwb_m[:, 2]))  # the configured tag (node 8) never answered
            assert abs(frame.uwb_m[0, 1] - truth[0, 1]) < 0.2 and abs(frame.uwb_m[1, 0] - truth[1, 0]) < 0.2
            for port in sensors.ports()[1:]:
                assert (port.unknown_nodes, port.unknown_node_ids) == (10, (9,))
                assert {r.remote_node for r in port.ranges} == {1 if port.vehicle_id == "v1" else 2, 9}
            laser = sensors.ports()[0].latest_laser
            assert laser is not None and laser.status is LaserStatus.OK


async def test_an_unreachable_port_is_reported_and_the_others_still_read() -> None:
    sim_sensors = still_sensors(2, nlos_prob=0.0)
    async with SensorEmulator(sim_sensors, laser_base_port=0, options=SensorEmulatorOptions(junk_prob=0.0)) as emu:
        dead = f"socket://127.0.0.1:{closed_port()}"
        config = config_of(emu.fleet_toml().replace(emu.laser_url(0), dead))
        async with SerialSensors(config, options=FAST) as sensors:
            await wait_until(lambda: sensors.ports()[0].counters.open_failures >= 2)
            live_ports = emu.laser_ports[1:] + emu.uwb_ports
            await wait_until(
                lambda: sum(p.connected for p in sensors.ports()) == 3 and all(p.clients for p in live_ports)
            )
            await step_for(emu, 10)
            await wait_until(lambda: all(p.counters.frames == 10 for p in sensors.ports()[1:]))
            dead_port = sensors.ports()[0]
            assert (dead_port.vehicle_id, dead_port.kind, dead_port.url) == ("v0", "laser", dead)
            assert not dead_port.connected
            assert dead_port.last_error is not None and dead in dead_port.last_error
            assert dead_port.counters.frames == 0 and dead_port.rate_hz == 0.0 and dead_port.age_s == math.inf
            frame = sensors.frame()
            assert math.isnan(frame.laser_m[0]) and abs(frame.laser_m[1] - 5.0) < 0.1
            assert np.isfinite(frame.uwb_m[0, 1]) and np.isfinite(frame.uwb_m[1, 0])
