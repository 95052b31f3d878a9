"""``fleetctl sitl``'s parts that need no PX4: finding a build, instance locks, the fleet file, the
GCS link's reading of PX4's messages, and the UWB modules computed from PX4's positions.

Over 300 lines: one command's parts without PX4, sharing the fake build and the PX4 message helpers.
"""

from __future__ import annotations

import asyncio
import json
import math
import re
import subprocess
import sys
import tomllib
from pathlib import Path

import numpy as np
import pytest
from pymavlink.dialects.v20 import common as mavlink

from fleetctl.config import config_from_mapping
from fleetctl.sensors.linktrack import LinkTrackDecoder
from fleetctl.sitl import launcher, px4_links
from fleetctl.sitl.fleet_file import fleet_toml
from fleetctl.sitl.launcher import SitlError, SitlVehicle, find_px4_build, home_e7, pick_instances
from fleetctl.sitl.readiness import TRIMMED_STREAMS, UWB_STREAMS, GcsLink, Position
from fleetctl.sitl.uwb import UwbServer


def fake_build(root):
    (root / "bin").mkdir(parents=True)
    (root / "etc" / "init.d-posix").mkdir(parents=True)
    (root / "bin" / "px4").write_text("#!/bin/sh\n")
    (root / "bin" / "px4").chmod(0o755)
    (root / "bin" / "px4-param").write_text("px4")  # a link that lost its linkness
    (root / "etc" / "init.d-posix" / "rcS").write_text("")
    return root


def test_the_build_comes_from_the_option_then_the_environment_and_must_hold_px4_and_its_romfs(tmp_path, monkeypatch):
    build = fake_build(tmp_path / "px4_sitl_default")
    monkeypatch.setenv(launcher.ENV_VAR, str(build))
    assert find_px4_build() == build.resolve()
    with pytest.raises(SitlError, match="no executable bin/px4"):
        find_px4_build(tmp_path)
    (build / "etc" / "init.d-posix" / "rcS").unlink()
    with pytest.raises(SitlError, match="etc/init.d-posix/rcS"):
        find_px4_build(build)


def test_every_client_gets_a_real_link_to_px4(tmp_path):
    build = fake_build(tmp_path / "build")
    bin_dir = launcher.client_links(build, tmp_path / "fleet")
    assert (bin_dir / "px4-param").is_symlink() and (bin_dir / "px4-param").resolve() == build / "bin" / "px4"


def test_the_links_sitl_stops_are_the_payload_gimbal_and_display_links_of_px4s_own_script():
    """PX4's px4-rc.mavlink starts five links; fleetctl sitl keeps the ground station's and the API's
    and stops the rest by the port each listens on: those must be the ports the script gives them."""
    try:
        script = (find_px4_build() / "etc" / "init.d-posix" / "px4-rc.mavlink").read_text()
    except SitlError as exc:
        pytest.skip(f"no PX4 SITL build ({exc})")
    local = dict(re.findall(r"^\s*(udp_\w+_port_local)=\$\(\((\d+)\+px4_instance\)\)", script, re.M))
    started = re.findall(r"^\s*mavlink start -x -u \$(\w+)", script, re.M)
    assert sorted(int(local[name]) for name in started) == sorted(
        [px4_links.GCS_PORT_BASE, px4_links.API_LINK_PORT_BASE, *px4_links.UNUSED_LINK_PORT_BASES]
    ), (local, started)
    api = re.search(r"^\s*mavlink start -x -u \$(\w+).* -m onboard -o \$(\w+)", script, re.M)
    assert api and int(local[api[1]]) == px4_links.API_LINK_PORT_BASE, api  # the link fleetctl's MAVSDK talks to
    vehicle = SitlVehicle(index=0, instance=3, home_lat_e7=0, home_lon_e7=0, workdir=Path("w"), bin_dir=Path("b"))
    assert vehicle.unused_link_ports == (14283, 13033, 19453)
    assert vehicle.api_link_port == 14583


def test_a_locked_instance_is_skipped_or_refused(tmp_path, monkeypatch):
    monkeypatch.setattr(launcher, "_LOCK", str(tmp_path / "px4_lock-{}"))
    holder = subprocess.Popen(  # PX4's lock is a POSIX record lock, held by another process
        [sys.executable, "-c", "import fcntl,os,sys,time\n"
         f"fd=os.open({str(tmp_path / 'px4_lock-1')!r}, os.O_RDWR|os.O_CREAT)\n"
         "fcntl.lockf(fd, fcntl.LOCK_EX); print('locked', flush=True); time.sleep(30)"],
        stdout=subprocess.PIPE, text=True,
    )
    try:
        assert holder.stdout.readline().strip() == "locked"
        assert launcher.instance_in_use(1) and not launcher.instance_in_use(2)
        assert pick_instances(4) == [0, 2, 3, 4]
        with pytest.raises(SitlError, match="instance 1 is running already"):
            pick_instances(2, base=0)
        assert pick_instances(4, base=8) == [8, 9, 10, 11]  # from 10 on, with a ROMFS of their own (romfs.py)
        with pytest.raises(SitlError, match="must lie in 0..39"):
            pick_instances(4, base=37)
    finally:
        holder.kill()
        holder.wait()


# PX4 v1.15.4's etc/init.d-posix/px4-rc.mavlink, its first lines (the API link's ports), verbatim
STOCK_MAVLINK_RC = """#!/bin/sh
udp_offboard_port_local=$((14580+px4_instance))
udp_offboard_port_remote=$((14540+px4_instance))
[ "$px4_instance" -gt 9 ] && udp_offboard_port_remote=14549 # use the same ports for more than 10 instances to avoid port overlaps
echo "$udp_offboard_port_local $udp_offboard_port_remote"
"""


def test_instances_from_10_on_get_a_romfs_copy_whose_api_link_keeps_its_own_port(tmp_path):
    from fleetctl.sitl.romfs import romfs_for

    build = tmp_path / "build"
    rc_dir = build / "etc" / "init.d-posix"
    rc_dir.mkdir(parents=True)
    (rc_dir / "px4-rc.mavlink").write_text(STOCK_MAVLINK_RC)
    (rc_dir / "rcS").write_text("# rcS\n")
    for path in (rc_dir / "px4-rc.mavlink", rc_dir / "rcS", rc_dir, build / "etc"):
        path.chmod(0o444 if path.is_file() else 0o555)  # read-only, as ../shared/px4-sitl is

    def ports(etc, instance):
        out = subprocess.run(["sh", str(etc / "init.d-posix" / "px4-rc.mavlink")], capture_output=True, text=True,
                             env={"px4_instance": str(instance), "PATH": "/usr/bin:/bin"}, check=True).stdout
        return tuple(int(x) for x in out.split())

    try:
        assert romfs_for(build, [4, 5, 6, 7], tmp_path / "a") == build / "etc"  # below 10: the build's own
        assert [ports(build / "etc", i) for i in (9, 10, 11)] == [(14589, 14549), (14590, 14549), (14591, 14549)]
        own = romfs_for(build, [8, 9, 10, 11], tmp_path / "fleet")
        assert own == tmp_path / "fleet" / "etc" and (own / "init.d-posix" / "rcS").read_text() == "# rcS\n"
        assert [ports(own, i) for i in (8, 9, 10, 11)] == [(14588, 14548), (14589, 14549), (14590, 14550),
                                                          (14591, 14551)]
        assert romfs_for(build, [10], tmp_path / "fleet") == own  # made once, used again
    finally:
        for path in (rc_dir, build / "etc"):
            path.chmod(0o755)


def vehicles(tmp_path, n=4):
    out = []
    for k in range(n):
        lat, lon = home_e7(k, n)
        out.append(SitlVehicle(k, 3 + k, lat, lon, tmp_path / f"px4-{k}", tmp_path / "bin"))
    return out


def test_the_fleet_file_flies_each_instance_on_its_api_port_with_its_uwb_module(tmp_path):
    server = UwbServer([(lat * 1e-7, lon * 1e-7) for lat, lon in (home_e7(k, 4) for k in range(4))], 7101)
    raw = tomllib.loads(fleet_toml(vehicles(tmp_path), server))
    config = config_from_mapping(raw, source="sitl.toml")
    assert [v.id for v in config.vehicles] == ["px4-0", "px4-1", "px4-2", "px4-3"]
    assert [v.url for v in config.vehicles] == [f"udpin://127.0.0.1:{14543 + k}" for k in range(4)]
    assert [v.uwb for v in config.vehicles] == [f"socket://127.0.0.1:{7101 + k}" for k in range(4)]
    assert [v.uwb_node for v in config.vehicles] == [1, 2, 3, 4] and config.target.uwb_node == 9
    assert all(v.laser == "mavlink" for v in config.vehicles)
    plain = config_from_mapping(tomllib.loads(fleet_toml(vehicles(tmp_path))), source="sitl.toml")
    assert all(v.uwb == "" for v in plain.vehicles)
    # four homes: a 15.6 m square north-east of SIH's own home, row by row
    (lat0, lon0), (lat1, lon1), (lat2, lon2), (lat3, lon3) = (home_e7(k, 4) for k in range(4))
    assert (lat0, lon0) == (454671160, -737578370)
    steps = (lat1 - lat0, lon1 - lon0, lat2 - lat0, lon2 - lon0, lat3 - lat0, lon3 - lon0)
    assert steps == (0, 2000, 1407, 0, 1407, 2000)
    assert home_e7(8, 9) == (lat0 + 2 * 1407, lon0 + 2 * 2000)  # nine: three rows of three


class FakeTransport:
    def __init__(self):
        self.sent = []

    def sendto(self, data, addr=None):
        self.sent.append(data)

    def is_closing(self):
        return False

    def close(self):
        pass


def px4_bytes(*messages, system=2):
    mav = mavlink.MAVLink(None, srcSystem=system, srcComponent=1)
    return b"".join(m.pack(mav) for m in messages)


def test_the_gcs_link_reads_armable_from_px4s_prearm_bit_and_trims_the_fast_streams():
    clock = [100.0]
    link = GcsLink(system_id=2, clock=lambda: clock[0])
    transport = FakeTransport()
    link.connection_made(transport)
    asked = [m for m in mavlink.MAVLink(None).parse_buffer(b"".join(transport.sent))]
    assert {int(m.param1) for m in asked} == set(TRIMMED_STREAMS) and all(m.param2 == -1 for m in asked)
    assert all(m.command == mavlink.MAV_CMD_SET_MESSAGE_INTERVAL and m.target_system == 2 for m in asked)
    assert not any(m.get_type() == "HEARTBEAT" for m in asked)  # never seen as a ground station

    heartbeat = mavlink.MAVLink_heartbeat_message(2, 12, mavlink.MAV_MODE_FLAG_SAFETY_ARMED, 0, 3, 3)
    status = mavlink.MAVLink_sys_status_message(0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0)
    link.datagram_received(px4_bytes(heartbeat, status), ("127.0.0.1", 18571))
    assert link.state.armed and not link.state.armable(clock[0])
    assert link.state.waiting_for(clock[0]) == "arming checks and home"
    ready = mavlink.MAVLink_sys_status_message(0, 0, mavlink.MAV_SYS_STATUS_PREARM_CHECK, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0)
    home = mavlink.MAVLink_home_position_message(0, 0, 0, 0, 0, 0, [1, 0, 0, 0], 0, 0, 0)
    position = mavlink.MAVLink_global_position_int_message(0, 454671160, -737578370, 30000, 5000, 0, 0, 0, 0)
    attitude = mavlink.MAVLink_attitude_message(0, 0, 0, 0, 0, 0, 0)
    link.datagram_received(px4_bytes(ready, home, position, attitude), ("127.0.0.1", 18571))
    assert link.state.armable(clock[0])
    assert link.state.position == Position(45.467116, -73.757837, 5.0, 100.0)
    other = px4_bytes(mavlink.MAVLink_heartbeat_message(2, 12, 0, 0, 3, 3), system=3)
    link.datagram_received(other, ("127.0.0.1", 18571))
    assert link.state.armed  # another system's heartbeat is not this vehicle's
    clock[0] += 5.0
    assert not link.state.armable(clock[0]) and link.state.waiting_for(clock[0]) == "heartbeat lost"
    transport.sent.clear()
    link.poll()  # ATTITUDE was still heard: asked for again, and only it
    again = mavlink.MAVLink(None).parse_buffer(b"".join(transport.sent))
    assert [int(m.param1) for m in again] == [mavlink.MAVLINK_MSG_ID_ATTITUDE]


def test_with_uwb_the_gcs_link_asks_for_heights_at_20_hz_until_they_come_so():
    clock = [100.0]
    link = GcsLink(system_id=2, streams={**TRIMMED_STREAMS, **UWB_STREAMS}, clock=lambda: clock[0])
    transport = FakeTransport()
    link.connection_made(transport)
    asked = {int(m.param1): m.param2 for m in mavlink.MAVLink(None).parse_buffer(b"".join(transport.sent))}
    assert asked[mavlink.MAVLINK_MSG_ID_DISTANCE_SENSOR] == 50_000
    assert mavlink.MAVLINK_MSG_ID_GLOBAL_POSITION_INT not in asked  # the link's own 50 Hz is left alone

    def distance(cm):  # as SIH's rangefinder: 0.1 .. 100 m
        return mavlink.MAVLink_distance_sensor_message(0, 10, 10_000, cm, 0, 0, 25, 0)

    def position(up_mm):
        return mavlink.MAVLink_global_position_int_message(0, 454671160, -737578370, 30000, up_mm, 0, 0, 0, 0)

    def asked_again():
        transport.sent.clear()
        link.poll()
        return [int(m.param1) for m in mavlink.MAVLink(None).parse_buffer(b"".join(transport.sent)) or []]

    link.datagram_received(px4_bytes(distance(512), position(3400)), ("127.0.0.1", 18572))
    assert link.state.position.relative_alt_m == 3.4 and link.state.position.ground_m == 5.12  # SIH's true height
    clock[0] += 0.3  # the reading is 0.3 s old: no height but the EKF's
    link.datagram_received(px4_bytes(position(3500)), ("127.0.0.1", 18572))
    assert link.state.position.ground_m is None
    link.datagram_received(px4_bytes(distance(65535), position(3500)), ("127.0.0.1", 18572))
    assert link.state.position.ground_m is None  # 655.35 m: SIH's "out of range"
    clock[0] += 0.8
    assert asked_again() == [mavlink.MAVLINK_MSG_ID_DISTANCE_SENSOR]  # 2 in 1.1 s, as at the link's 0.5 Hz
    link.datagram_received(px4_bytes(*[distance(500)] * 20), ("127.0.0.1", 18572))
    clock[0] += 1.0
    assert asked_again() == []  # 20 in the second: as asked


HOMES = [(lat * 1e-7, lon * 1e-7) for lat, lon in (home_e7(k, 3) for k in range(3))]


def positions(server, now, up_m=5.0):
    frame = server.frame
    out = []
    for lat, lon in HOMES:
        out.append(Position(lat, lon, up_m, now))
    return out, np.array([[*frame.to_ned(lat, lon)[:2], -up_m] for lat, lon in HOMES])


def test_uwb_ranges_are_the_distances_between_px4s_positions_and_to_the_moving_tag():
    server = UwbServer(HOMES, 0, scenario="line", seed=3)
    where, ned = positions(server, 10.0)
    frame = server.ranges(where, 10.0)
    true = np.linalg.norm(ned[:, None] - ned[None], axis=-1)
    off = ~np.eye(3, dtype=bool)
    assert np.allclose(frame.uwb_m[:, :3][off], true[off], atol=0.25)
    assert np.all(np.isnan(np.diag(frame.uwb_m[:, :3])))
    assert np.allclose(frame.uwb_m[:, 3], np.linalg.norm(ned, axis=1), atol=0.25)  # the tag: at the centre
    stale = [where[0], Position(*HOMES[1], 5.0, 9.0), where[2]]  # px4-1 silent for 1 s
    frame = server.ranges(stale, 10.0)
    assert np.all(np.isnan(frame.uwb_m[1])) and np.all(np.isnan(frame.uwb_m[:, 1]))
    assert np.isfinite(frame.uwb_m[0, 2]) and np.isfinite(frame.uwb_m[2, 3])


def test_uwb_heights_are_the_distance_sensors_where_one_came_else_px4s_height_above_home():
    server = UwbServer(HOMES, 0, scenario="line", seed=3)
    frame_ned = [server.frame.to_ned(lat, lon)[:2] for lat, lon in HOMES]
    heights = [5.0, 4.0, None]  # SIH's true heights; px4-2 without a reading
    where = [Position(lat, lon, 3.0, 10.0, ground) for (lat, lon), ground in zip(HOMES, heights, strict=True)]
    server.sigma_m = 0.0
    ranges = server.ranges(where, 10.0).uwb_m
    up = np.array([5.0, 4.0, 3.0])
    to_tag = [math.hypot(np.linalg.norm(ne), h) for ne, h in zip(frame_ned, up, strict=True)]  # the tag: at the centre
    assert ranges[:, 3] == pytest.approx(to_tag)
    assert ranges[0, 1] == pytest.approx(math.hypot(np.linalg.norm(frame_ned[0] - frame_ned[1]), 1.0))


async def test_the_tag_waits_for_the_takeoff_moves_while_armed_and_meets_the_next_flight_amid_the_fleet(tmp_path):
    truth = tmp_path / "tag.jsonl"
    server = UwbServer(HOMES, 0, scenario="line", seed=3, truth_path=truth)
    await server.start()
    try:
        where, ned = positions(server, 0.0)
        server.update(where, [False] * 3, 0.0)
        server.update(where, [False] * 3, 5.0)
        assert np.allclose(server.tag.pos_ned_m, 0.0)
        server.update(where, [True, False, False], 6.0)
        server.update(where, [True, False, False], 16.0)
        ahead = 10.0 * np.array([math.cos(math.pi / 4)] * 2)  # line: 1 m/s toward north-east
        assert np.allclose(server.tag.pos_ned_m[:2], ahead, atol=1e-6)
        # the fleet lands 30 m north of the homes: the next flight's tag starts amid it, clock at zero
        landed = [Position(*server.frame.to_geodetic(n + 30.0, e, 0.0)[:2], 0.0, 17.0) for n, e, _ in ned]
        server.update(landed, [False] * 3, 17.0)
        assert server.tag.t_s == 0.0
        assert server.tag.pos_ned_m == pytest.approx([30.0 + ned[:, 0].mean(), ned[:, 1].mean(), 0.0], abs=1e-6)
    finally:
        await server.stop()
    lines = [json.loads(line) for line in truth.read_text().splitlines()]
    assert len(lines) == 2  # a line per range frame while armed: at 6 s and 16 s
    north, east = server.frame.to_ned(lines[-1]["lat"], lines[-1]["lon"])[:2]
    assert (north, east) == pytest.approx(ahead, abs=1e-3)
    assert lines[-1]["t_s"] == pytest.approx(10.0) and lines[-1]["vn"] == pytest.approx(math.cos(math.pi / 4), abs=1e-3)
    assert not UwbServer(HOMES, 0, scenario="hover").tag.present


async def test_each_module_serves_linktrack_frames_a_decoder_reads_back():
    server = UwbServer(HOMES, 0, scenario="circle", seed=1)
    await server.start()
    try:
        port = int(server.url(1).rsplit(":", 1)[1])
        reader, writer = await asyncio.open_connection("127.0.0.1", port)
        await asyncio.sleep(0.05)
        loop = asyncio.get_running_loop()
        for step in range(6):
            now = loop.time()
            where, ned = positions(server, now)
            server.update(where, [True] * 3, now + 0.06 * step)
            await asyncio.sleep(0.06)
        data = await asyncio.wait_for(reader.read(4096), 2.0)
        frames = LinkTrackDecoder().feed(data, 0.0)
        assert frames and all(f.local_node == server.streams.node_ids[1] for f in frames)
        ranges = {r.remote_node: r.distance_m for r in frames[-1].ranges}
        assert set(ranges) == {server.streams.node_ids[0], server.streams.node_ids[2], server.streams.target_node}
        assert ranges[server.streams.node_ids[0]] == pytest.approx(np.linalg.norm(ned[1] - ned[0]), abs=0.25)
        writer.close()
    finally:
        await server.stop()
