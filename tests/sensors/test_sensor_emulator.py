"""The byte-level sensor emulators, read back through the real decoders over TCP loopback."""

from __future__ import annotations

import asyncio
import math
import time

import numpy as np
import pytest

from fleetctl.sensors.base import LaserStatus
from fleetctl.sensors.linktrack import LinkTrackDecoder, LinkTrackRole
from fleetctl.sensors.serial_port import ReaderOptions, SerialReader, evo_reader, linktrack_reader
from fleetctl.sensors.teraranger import CMD_STOP_STREAMING, CMD_TEXT_MODE, EvoDecoder, EvoMode
from fleetctl.sim.emulate.sensor_emulator import SensorEmulator, SensorEmulatorOptions, run_sensor_emulator
from fleetctl.sim.emulate.uwb_stream import default_node_ids
from tests.sensors.emulated import (
    BODY_NED_M,
    config_of,
    step_for,
    still_sensors,
    true_ranges_m,
    wait_connected,
    wait_until,
)

FAST = ReaderOptions(read_timeout_s=0.01, backoff_initial_s=0.02, backoff_max_s=0.1)
NO_JUNK = SensorEmulatorOptions(junk_prob=0.0)


def clock() -> float:
    return time.monotonic()


async def test_streams_decode_to_the_worlds_truth_within_noise() -> None:
    sensors = still_sensors(3, nlos_prob=0.0)
    world = sensors.world
    async with SensorEmulator(sensors, laser_base_port=0, node_ids=[4, 7, 2], options=NO_JUNK) as emu:
        lasers = [evo_reader(emu.laser_url(i), now=clock, options=FAST) for i in range(3)]
        modules = [linktrack_reader(emu.uwb_url(i), now=clock, options=FAST) for i in range(3)]
        for reader in [*lasers, *modules]:
            await reader.start()
        try:
            await wait_connected(emu, [*lasers, *modules])
            await step_for(emu, 40)
            await wait_until(lambda: all(r.counters.frames >= 40 for r in [*lasers, *modules]))
            truth = true_ranges_m(world)
            for i in range(3):
                heights = [r.distance_m for r in lasers[i].drain()]
                assert len(heights) == 40 and lasers[i].counters.frames == emu.laser_ports[i].frames_sent
                assert np.all(np.abs(np.array(heights) - 5.0) < 0.1)
                assert heights[-1] == pytest.approx(emu.last_sent_laser[i], abs=0.0005)
                frames = modules[i].drain()
                assert len(frames) == 40
                assert {f.local_node for f in frames} == {[4, 7, 2][i]}
                others = {4: 0, 7: 1, 2: 2, 9: 3}
                for f in frames:
                    by_node = {r.remote_node: r for r in f.ranges}
                    assert set(by_node) == set(others) - {[4, 7, 2][i]}
                    assert by_node[9].remote_role == LinkTrackRole.TAG
                    for node, r in by_node.items():
                        assert abs(r.distance_m - truth[i, others[node]]) < 0.2
                last = {r.remote_node: r.distance_m for r in frames[-1].ranges}
                for node, k in others.items():
                    if k != i:
                        assert last[node] == pytest.approx(emu.last_sent_uwb_m[i, k], abs=0.0005)
            assert truth[0, 3] == pytest.approx(np.linalg.norm(world.pos_ned_m[0] - BODY_NED_M))
            assert np.all(np.abs(world.pos_ned_m[:, 2] + 5.0) < 1e-9)  # held at 5 m, nothing flown
        finally:  # concurrently: pyserial's socket:// close sleeps 0.3 s
            await asyncio.gather(*(reader.close() for reader in [*lasers, *modules]))


async def test_junk_bytes_are_counted_as_resyncs_and_do_not_break_decoding() -> None:
    sensors = still_sensors(2, nlos_prob=0.0)
    options = SensorEmulatorOptions(junk_prob=0.3, junk_max_bytes=12)
    async with SensorEmulator(sensors, laser_base_port=0, options=options, rng=np.random.default_rng(5)) as emu:
        laser = evo_reader(emu.laser_url(1), now=clock, options=FAST)
        module = linktrack_reader(emu.uwb_url(1), now=clock, options=FAST)
        async with laser, module:
            await wait_connected(emu, [laser, module])
            await step_for(emu, 60)
            await wait_until(lambda: laser.counters.frames == 60 and module.counters.frames == 60)
            for reader, port in ((laser, emu.laser_ports[1]), (module, emu.uwb_ports[1])):
                c = reader.counters
                assert 8 <= port.junk_runs <= 30  # about 0.3 * 60
                assert (c.frames, c.resyncs, c.checksum_errors) == (60, port.junk_runs, 0)
                frame_bytes = 4 if reader is laser else 21 + 2 * 7 + 1  # Evo; NodeFrame3 with two nodes
                assert c.bytes == port.junk_bytes + 60 * frame_bytes
            assert all(abs(r.distance_m - 5.0) < 0.1 for r in laser.drain())
            truth = true_ranges_m(sensors.world)
            for f in module.drain():
                assert {r.remote_node for r in f.ranges} == {1, 9}
                assert all(abs(r.distance_m - truth[1, 0 if r.remote_node == 1 else 2]) < 0.2 for r in f.ranges)


async def test_nlos_readings_come_from_the_simulator_model() -> None:
    sensors = still_sensors(2, nlos_prob=1.0)  # every range through an obstruction: biased long 0.3-1.5 m
    emu = SensorEmulator(sensors, laser_base_port=0, options=NO_JUNK)
    async with emu, linktrack_reader(emu.uwb_url(0), now=clock, options=FAST) as module:
        await wait_connected(emu, [module])
        await step_for(emu, 20)
        await wait_until(lambda: module.counters.frames == 20)
        truth = true_ranges_m(sensors.world)
        bias = [r.distance_m - truth[0, 1 if r.remote_node == 2 else 2] for f in module.drain() for r in f.ranges]
        assert len(bias) == 40
        assert min(bias) > 0.3 - 0.25 and max(bias) < 1.5 + 0.25 and np.mean(bias) > 0.5


async def test_evo_commands_text_mode_and_stop_streaming_and_too_close_on_the_ground() -> None:
    sensors = still_sensors(1, height_m=0.0)  # on the ground: the Evo reads "too close"
    async with SensorEmulator(sensors, laser_base_port=0, options=NO_JUNK) as emu:
        reader, writer = await asyncio.open_connection("127.0.0.1", emu.laser_ports[0].port)
        await wait_until(lambda: len(emu.laser_ports[0].clients) == 1)
        await step_for(emu, 3)
        binary = await reader.readexactly(12)
        readings = EvoDecoder(EvoMode.BINARY).feed(binary, 0.0)
        assert [r.status for r in readings] == [LaserStatus.TOO_CLOSE] * 3
        assert all(math.isnan(r.distance_m) for r in readings)

        writer.write(CMD_TEXT_MODE)
        await wait_until(lambda: emu.laser_ports[0].clients[0].text_mode)
        await step_for(emu, 2)
        assert await reader.readexactly(10) == b"-Inf\n-Inf\n"

        writer.write(CMD_STOP_STREAMING[:2])  # a command split across writes still counts
        await asyncio.sleep(0.02)
        writer.write(CMD_STOP_STREAMING[2:])
        await wait_until(lambda: not emu.laser_ports[0].clients[0].streaming)
        await step_for(emu, 3)
        with pytest.raises(TimeoutError):
            await asyncio.wait_for(reader.read(1), timeout=0.1)
        writer.close()


async def test_nodeframe2_option_and_a_text_mode_reader() -> None:
    sensors = still_sensors(2)
    options = SensorEmulatorOptions(junk_prob=0.0, uwb_frame_id=0x04)
    async with SensorEmulator(sensors, laser_base_port=0, options=options) as emu:
        url = emu.laser_url(0)
        text = SerialReader(url, EvoDecoder(EvoMode.TEXT), now=clock, init_bytes=CMD_TEXT_MODE, options=FAST)
        async with text, SerialReader(emu.uwb_url(0), LinkTrackDecoder(), now=clock, options=FAST) as module:
            await wait_connected(emu, [text, module])
            await wait_until(lambda: emu.laser_ports[0].clients[0].text_mode)
            await step_for(emu, 10)
            await wait_until(lambda: text.counters.frames >= 9 and module.counters.frames == 10)
            assert all(abs(r.distance_m - 5.0) < 0.1 for r in text.drain())
            frames = module.drain()
            assert {f.frame_id for f in frames} == {0x04} and {f.local_node for f in frames} == {1}


def test_simulated_sensors_keep_their_rate_however_often_they_are_sampled() -> None:
    # The sensor emulator samples the World every few ms; a reading must still come every 1/rate
    # on the sensor's own clock (20 Hz here), not at the first sample after each due time.
    sensors = still_sensors(3)
    stamps = []
    for k in range(1, 1431):  # 10 s, sampled every 7 ms (50 ms is no multiple of it)
        sensors.world.t_s = 0.007 * k
        stamp = float(sensors.frame().laser_stamp_s[0])
        if not stamps or stamp != stamps[-1]:
            stamps.append(stamp)
    assert len(stamps) == 201  # due at 0, 0.05, ..., 10.0 s, each read at the first sample after
    assert max(np.diff(stamps)) < 0.057 and min(np.diff(stamps)) > 0.043
    sensors.world.t_s = 20.0  # a stall of 10 s: the next reading now, the one after 50 ms later
    assert float(sensors.frame().laser_stamp_s[0]) == 20.0
    sensors.world.t_s = 20.049
    assert float(sensors.frame().laser_stamp_s[0]) == 20.0
    sensors.world.t_s = 20.05
    assert float(sensors.frame().laser_stamp_s[0]) == 20.05


def test_node_ids_and_port_layout() -> None:
    assert default_node_ids(4, 9) == [1, 2, 3, 4]
    assert default_node_ids(3, 2) == [1, 3, 4]
    sensors = still_sensors(2)
    emu = SensorEmulator(sensors, laser_base_port=7001)
    assert [p.port for p in emu.laser_ports] == [7001, 7002] and [p.port for p in emu.uwb_ports] == [7101, 7102]
    assert emu.vehicle_toml_lines(1) == [
        'laser = "socket://127.0.0.1:7002"',
        'uwb = "socket://127.0.0.1:7102"',
        "uwb_node = 2",
    ]
    config = config_of(emu.fleet_toml())
    assert [(v.id, v.laser, v.uwb, v.uwb_node) for v in config.vehicles] == [
        ("v0", "socket://127.0.0.1:7001", "socket://127.0.0.1:7101", 1),
        ("v1", "socket://127.0.0.1:7002", "socket://127.0.0.1:7102", 2),
    ]
    assert config.target.uwb_node == 9
    with pytest.raises(ValueError, match="node_ids"):
        SensorEmulator(sensors, laser_base_port=0, node_ids=[1, 9])


async def test_run_sensor_emulator_standalone_steps_its_own_world() -> None:
    stop = asyncio.Event()
    started: list[SensorEmulator] = []
    task = asyncio.create_task(run_sensor_emulator(2, 0, "line", 3, stop, on_start=started.append))
    await wait_until(lambda: bool(started))
    emu = started[0]
    config = config_of(emu.fleet_toml())
    assert len(config.vehicles) == 2
    async with evo_reader(config.vehicles[1].laser, now=clock, options=FAST) as laser:
        await wait_until(lambda: laser.counters.frames >= 10)  # 20 Hz in real time: about half a second
        assert all(abs(r.distance_m - 5.0) < 0.1 for r in laser.drain() if r.status is LaserStatus.OK)
    assert emu.world.t_s > 0.4 and emu.world.body_pos_ned_m is not None
    assert np.linalg.norm(emu.world.body_pos_ned_m[:2]) > 0.3  # the "line" body moves at 1 m/s
    stop.set()
    await asyncio.wait_for(task, timeout=2.0)
    with pytest.raises(OSError):
        await asyncio.open_connection("127.0.0.1", emu.laser_ports[1].port)
    with pytest.raises(ValueError, match="vehicles"):
        await run_sensor_emulator(0, 0, "line", 3, stop)
