"""PX4's own flight logs: the ULog an emulated vehicle records, its LOG_ENTRY / LOG_DATA serving, and
the pull through the real MAVSDK log_files plugin (``fleetctl logs pull``, ``--pull-logs``), byte for
byte; ``fleetctl report`` lists what was pulled."""

import json
import struct
import time
from datetime import UTC, datetime
from pathlib import Path
from types import SimpleNamespace

import numpy as np
from emulator_support import emulated_fleet, free_base_port
from pymavlink.dialects.v20 import common as mavlink
from typer.testing import CliRunner

from fleetctl.cli import app
from fleetctl.sim.emulate.px4_logs import Px4Logs
from fleetctl.sim.emulate.ulog import MAGIC, POSITION_FORMAT, ulog_file


def run(*args):
    return CliRunner().invoke(app, [str(a) for a in args], prog_name="fleetctl")


def ulog_messages(data: bytes) -> tuple[int, list[tuple[str, bytes]]]:
    """A reader written from the spec, independent of the writer: (header timestamp, [(type, payload)])."""
    assert data[:7] == MAGIC and data[7] == 1
    (stamp,) = struct.unpack_from("<Q", data, 8)
    messages, at = [], 16
    while at < len(data):
        size, kind = struct.unpack_from("<HB", data, at)
        messages.append((chr(kind), data[at + 3 : at + 3 + size]))
        at += 3 + size
    assert at == len(data)  # no byte left over, none missing
    return stamp, messages


def test_a_ulog_file_has_the_header_definitions_and_every_sample():
    samples = [(1_000_000 + 200_000 * k, 1.0 * k, 2.0, -5.0, 0.5, 0.0, 0.0, 0.25) for k in range(3)]
    data = ulog_file(1_000_000, {"sys_name": "PX4"}, {"MAV_SYS_ID": 3, "X": 0.5}, samples, [(1_000_000, "Armed")])
    stamp, messages = ulog_messages(data)
    assert stamp == 1_000_000
    kinds = [k for k, _ in messages]
    assert kinds[0] == "B" and len(messages[0][1]) == 40  # flag bits first: 8 + 8 bytes, 3 uint64 offsets
    assert (b"F", POSITION_FORMAT.encode()) == (kinds[1].encode(), messages[1][1])
    infos = {p[1 : 1 + p[0]].decode(): p[1 + p[0] :] for k, p in messages if k in "IP"}
    assert infos == {"char[3] sys_name": b"PX4", "int32_t MAV_SYS_ID": struct.pack("<i", 3),
                     "float X": struct.pack("<f", 0.5)}
    assert kinds.index("A") < kinds.index("D")  # subscribed before it is logged
    data_rows = [struct.unpack("<HQ7f", p) for k, p in messages if k == "D"]
    assert [r[1] for r in data_rows] == [1_000_000, 1_200_000, 1_400_000]
    assert data_rows[2][2:5] == (2.0, 2.0, -5.0)
    assert [p[9:] for k, p in messages if k == "L"] == [b"Armed"]


def _fake_px4(armed: list[bool]):
    world = SimpleNamespace(pos_ned_m=np.array([[1.0, 2.0, -5.0]]), vel_ned_m_s=np.zeros((1, 3)),
                            heading_deg=np.array([90.0]))
    return SimpleNamespace(autopilot=SimpleNamespace(armed=armed[0]), world=world, index=0, sys_id=7), armed


def test_a_log_is_recorded_from_arming_to_disarming_at_5_hz():
    px4, _ = _fake_px4([False])
    logs = Px4Logs(px4, utc_now=lambda: 1_800_000_000.0)
    for k in range(5):  # on the ground, disarmed: nothing
        logs.record(0.05 * k)
    px4.autopilot.armed = True
    for k in range(41):  # t = 1.00 .. 3.00 s armed, every 50 ms
        logs.record(1.0 + 0.05 * k)
    assert logs.logs == []  # still open: only closed logs are listed
    px4.autopilot.armed = False
    logs.record(3.05)
    [log] = logs.logs
    assert log.time_utc_s == 1_800_000_000
    stamp, messages = ulog_messages(log.data)
    assert stamp == 1_000_000
    rows = [struct.unpack("<HQ7f", p) for k, p in messages if k == "D"]
    assert len(rows) == 11  # 2 s at 5 Hz, both ends
    assert rows[0][2:5] == (1.0, 2.0, -5.0) and abs(rows[0][8] - np.pi / 2) < 1e-6


def test_log_requests_are_answered_as_px4_does():
    px4, _ = _fake_px4([False])
    logs = Px4Logs(px4)
    [none] = logs.answer(mavlink.MAVLink_log_request_list_message(1, 1, 0, 0xFFFF))
    assert (none.id, none.num_logs, none.size) == (0, 0, 0)  # "no logs", as MAVSDK reads it
    data = bytes(range(150))
    logs.add(b"first", 100)
    logs.add(data, 200)
    entries = logs.answer(mavlink.MAVLink_log_request_list_message(1, 1, 0, 0xFFFF))
    assert [(e.id, e.num_logs, e.last_log_num, e.time_utc, e.size) for e in entries] == [
        (0, 2, 1, 100, 5), (1, 2, 1, 200, 150)]
    pieces = logs.answer(mavlink.MAVLink_log_request_data_message(1, 1, 1, 0, 1000))
    assert [(p.ofs, p.count) for p in pieces] == [(0, 90), (90, 60)]  # up to the file's end
    assert b"".join(bytes(p.data[: p.count]) for p in pieces) == data
    assert logs.answer(mavlink.MAVLink_log_request_data_message(1, 1, 5, 0, 90)) == []  # no such log


def _flight_log(path, started: datetime, backend: str = "mavsdk") -> None:
    header = {"type": "header", "version": 1, "started": started.isoformat(), "mode": "hover",
              "backend": backend, "vehicles": ["v0", "v1"]}
    event = {"type": "event", "t": 20.0, "level": "info", "vehicle": None, "text": "every vehicle landed"}
    path.write_text(json.dumps(header) + "\n" + json.dumps(event) + "\n")


def test_logs_pull_downloads_each_vehicles_ulog_through_mavsdk_byte_for_byte(tmp_path):
    now = int(time.time())
    with emulated_fleet(2) as (emu, config):
        fleet_file = tmp_path / "emulated.toml"
        fleet_file.write_text(emu.fleet_toml())
        # v0 records a flight of its own: armed, then disarmed, in the emulator's World
        emu.with_world(lambda f: f.world.autopilots[0].arm(emu.now_s(), f.world.pos_ned_m[0]))
        time.sleep(0.6)
        emu.with_world(lambda f: f.world.autopilots[0].disarm(emu.now_s(), False))
        time.sleep(0.1)
        # v1 holds an older log (another flight) and a long one of this flight: several 11 520-byte chunks
        emu.vehicles[1].logs.add(b"an older flight", now - 3600)
        long_log = ulog_file(0, {"sys_name": "PX4"}, {}, [(k * 1000, k, 0, 0, 0, 0, 0, 0) for k in range(900)])
        emu.vehicles[1].logs.add(long_log, now)
        served = {"v0": emu.vehicles[0].logs.logs[-1], "v1": emu.vehicles[1].logs.logs[-1]}
        flight = tmp_path / "flight.jsonl"
        _flight_log(flight, datetime.fromtimestamp(now - 5, UTC))
        result = run("logs", "pull", fleet_file, "--flight", flight)
        assert result.exit_code == 0, result.output
        pulled = sorted((tmp_path / "flight-ulog").iterdir())
        assert [p.name for p in pulled] == [
            f"{vid}-{datetime.fromtimestamp(served[vid].time_utc_s, UTC):%Y%m%dT%H%M%SZ}.ulg" for vid in ("v0", "v1")
        ]
        assert [p.read_bytes() for p in pulled] == [served["v0"].data, served["v1"].data]
        assert len(served["v1"].data) > 3 * 11_520
        assert ulog_messages(served["v0"].data)[1][0][0] == "B"  # a recorded ULog, not random bytes
        assert "2 logs in" in result.output
        # a second pull keeps what is there
        again = run("logs", "pull", fleet_file, "--flight", flight)
        assert again.exit_code == 0 and again.output.count("is already at") == 2
    report = run("report", flight, "--out", tmp_path / "r")
    assert report.exit_code == 0, report.output
    assert [line for line in report.output.splitlines() if line.startswith("PX4 log (ULog): ")] == [
        f"PX4 log (ULog): {p}" for p in pulled]


def test_logs_pull_says_which_vehicle_had_no_log_of_the_window(tmp_path):
    with emulated_fleet(1) as (emu, _):
        fleet_file = tmp_path / "emulated.toml"
        fleet_file.write_text(emu.fleet_toml())
        result = run("logs", "pull", fleet_file, "--since", "2020-01-01T00:00:00Z")
    assert result.exit_code == 1
    assert "v0: none of its 0 logs began 2020-01-01T00:00:00+00:00 .. now" in result.output


def test_logs_pull_says_how_long_it_waits_for_a_silent_vehicle(tmp_path):
    fleet_file = tmp_path / "silent.toml"  # nothing sends to this port
    fleet_file.write_text(f'[mission]\nconnect_timeout_s = 0.5\n\n[[vehicles]]\nid = "a1"\n'
                          f'url = "udpin://127.0.0.1:{free_base_port(1)}"\nlaser = "mavlink"\n')
    result = run("logs", "pull", fleet_file, "--since", "2026-01-01T00:00:00Z", "--out", tmp_path / "ulogs")
    assert result.exit_code == 1
    assert "(connecting: up to 0.5 s, [mission] connect_timeout_s) ..." in result.output
    assert "fleetctl: a1: no autopilot appeared on udpin://127.0.0.1:" in result.output
    assert "0 logs in" in result.output


def test_logs_pull_refuses_a_bad_time_and_a_missing_window_in_one_line(tmp_path):
    fleet_file = tmp_path / "f.toml"
    fleet_file.write_text('[[vehicles]]\nid = "a"\nurl = "udpin://127.0.0.1:14999"\n')
    bad = run("logs", "pull", fleet_file, "--since", "yesterday")
    assert bad.exit_code == 2
    assert bad.output.strip() == (
        "fleetctl: error: --since: expected an ISO 8601 time such as 2026-05-04T10:11:12Z, got 'yesterday'")
    none = run("logs", "pull", fleet_file)
    assert none.exit_code == 2
    assert none.output.strip() == "fleetctl: error: logs pull needs --since START (a UTC time) or --flight FLIGHT.jsonl"


def test_report_of_a_real_flight_without_pulled_logs_says_how_to_pull_them(tmp_path):
    flight = tmp_path / "flight.jsonl"
    _flight_log(flight, datetime.now(UTC))
    report = run("report", flight, "--out", tmp_path / "r")
    assert report.exit_code == 0, report.output
    assert f"PX4 logs: none pulled into {tmp_path / 'flight-ulog'}/ (fleetctl logs pull FLEET.toml --flight {flight})" \
        in report.output


def test_a_real_flight_with_json_and_pull_logs_gives_its_outcome_and_each_vehicles_ulog(tmp_path):
    with emulated_fleet(2, mission={"end_action": "land"}) as (emu, _):
        fleet_file = tmp_path / "emulated.toml"
        fleet_file.write_text(emu.fleet_toml() + '\n[swarm]\nh_des = 2.0\n')
        log = tmp_path / "real.jsonl"
        result = run("hover", "-c", fleet_file, "--yes", "--skip-preflight", "--duration", "1", "--log", log,
                     "--json", "--pull-logs")
        served = [v.logs.logs for v in emu.vehicles]
    assert result.exit_code == 0, result.stderr
    [line] = result.stdout.splitlines()
    out = json.loads(line)
    assert (out["backend"], out["end_reason"], out["flight_log"]) == ("mavsdk", "duration", str(log))
    assert [v["id"] for v in out["vehicles"]] == ["v0", "v1"]
    assert out["every_vehicle_landed_and_disarmed"] is True
    assert all(v["linked"] and not v["armed"] and not v["in_air"] for v in out["vehicles"])
    assert [len(s) for s in served] == [1, 1]  # one log each: from arming to disarming
    names = [f"{vid}-{datetime.fromtimestamp(s[0].time_utc_s, UTC):%Y%m%dT%H%M%SZ}.ulg"
             for vid, s in zip(("v0", "v1"), served, strict=True)]
    assert out["ulogs"] == [str(tmp_path / "real-ulog" / name) for name in names]
    assert [Path(p).read_bytes() for p in out["ulogs"]] == [s[0].data for s in served]
    heights = [struct.unpack("<HQ7f", p)[4] for k, p in ulog_messages(served[0][0].data)[1] if k == "D"]
    assert min(heights) < -1.5  # the vehicle's own record of the climb to h_des = 2 m (NED: z up is negative)
