"""fleetctl against real PX4 v1.15 SITL (SIH): the flights and the fault rows.

Each test flies the shared fleet of four (conftest.py) with ``fleetctl`` as a user runs it, then
asserts from the flight log and from PX4's own state (``px4-listener``: armed, landed, mode,
position), never from fleetctl's opinion of itself alone. Every test leaves the fleet landed and
disarmed; the fixture tidies it (land, Hold) or boots a new one when a test did not, and says so.
The order matters for time only, with one exception: the preflight that follows the hover sees
the fleet as the hover left it, untidied. The test that kills a PX4 runs last, so no other test
pays for a reboot.

Fleet-file changes the tests make, and why: ``[safety] watchdog_timeout_s = 1.0`` (the machine is
shared: a busy core must not trip the dead-man watchdog, which has tests of its own), and for the
fault rows ``[swarm] h_des = 4`` (shorter climbs and landings; ``min_altitude_m`` 0.5 m) and a short ``held_timeout_s``.
The fault rows fly with ``--skip-preflight``: preflight has its tests above, and the arming step
waits for PX4 to be armable by itself, where preflight fails a vehicle whose EKF2 checks flap for a
moment after the previous landing.

Over 300 lines: the flights share one booted PX4 fleet (conftest.py) in an order that matters (the killed PX4 last), which one module keeps.
"""

from __future__ import annotations

import contextlib
import itertools
import json
import math
import os
import select
import signal
import subprocess
import sys
import time
import warnings
from collections.abc import Iterator
from datetime import datetime
from pathlib import Path

import numpy as np
import pytest
from geographiclib.geodesic import Geodesic
from px4_support import (
    NAV_LAND,
    NAV_LOITER,
    NAV_OFFBOARD,
    SitlFleet,
    log_records,
    mission_started,
    not_armable_at_preflight,
    wait_for,
)

from fleetctl.analysis.arrays import flight_arrays, tracking_error_m
from fleetctl.analysis.body_path import read_body_path
from fleetctl.analysis.response import velocity_response
from fleetctl.analysis.target_estimates import localization_error_m, target_track
from fleetctl.config import MissionConfig, SafetyConfig
from fleetctl.config.px4_fence import px4_fence_bands
from fleetctl.flightlog import FlightLog, read_flight_log
from fleetctl.geo import LocalFrame
from fleetctl.sitl.launcher import home_e7
from fleetctl.sitl.px4_links import API_PORT_BASE

RADIO_OFFSET = 10000  # fleetctl listens this far above each vehicle's port, behind the radio
LOSSY_LINK = "delay=50ms,jitter=20ms,loss=5%,reorder,seed=1"
SIH_STALLED = r"No valid data from"  # PX4's own words when its simulated sensors stop (conftest.py)
pytestmark = [pytest.mark.px4, pytest.mark.xdist_group("px4"), pytest.mark.flaky(reruns=1, only_rerun=[SIH_STALLED])]

SIDE_M, DIAGONAL_M = 10.314, 14.586  # eq. 4.10, thesis table 5.1
# PX4 SIH's own EKF2 velocity is off by 0.2-0.35 m/s on average (0.6 at worst), measured against its
# ground truth (docs/sitl.md); the square's slowest mode, the rhombus, relaxes at 0.36/s (eq. 4.6
# linearised), so it holds the corners off 90 deg by about 12 deg per 0.28 m/s of velocity error.
CORNER_DEG = 12.0
SIDE_TOL_M = 0.6
SAFETY = {"watchdog_timeout_s": 1.0}
# at 4 m, the floor at 0.5 m: PX4 SITL's altitude wanders up to 2.6 m from the laser (docs/safety.md)
FAULT = {"safety": {**SAFETY, "held_timeout_s": 5.0, "min_altitude_m": 0.5}, "swarm": {"h_des": 4.0}}
ALL_DOWN = "every vehicle landed and disarmed"


def homes_centre() -> LocalFrame:
    homes = [home_e7(k, 4) for k in range(4)]
    return LocalFrame(np.mean([h[0] for h in homes]) * 1e-7, np.mean([h[1] for h in homes]) * 1e-7)


def ned(frame: LocalFrame, vehicles: list[dict]) -> np.ndarray:
    return frame.to_ned([v["lat"] for v in vehicles], [v["lon"] for v in vehicles])[:, :2]


def corner_deg(mean: dict[frozenset[int], float], i: int, diagonals: list[frozenset[int]]) -> float:
    """The formation's angle at vehicle ``i`` from the mean pair distances (law of cosines)."""
    j, k = (m for m in range(4) if m != i and frozenset((i, m)) not in diagonals)  # its two sides' ends
    a, b, across = mean[frozenset((i, j))], mean[frozenset((i, k))], mean[frozenset((j, k))]
    return math.degrees(math.acos(max(-1.0, min(1.0, (a * a + b * b - across * across) / (2 * a * b)))))


def mission_ticks(flight: FlightLog) -> list[dict]:
    return [t for t in flight.ticks if t.get("phase") == "mission"]


def event_times(flight: FlightLog, vehicle: str | None, *words: str) -> list[float]:
    return [
        e["t"] for e in flight.events
        if (vehicle is None or e.get("vehicle") == vehicle) and all(w.lower() in e["text"].lower() for w in words)
    ]


def wall_to_log_s(flight: FlightLog, wall_s: float) -> float:
    """A ``time.time()`` instant in the flight log's seconds (``t`` counts from the header's start)."""
    return wall_s - datetime.fromisoformat(flight.header["started"]).timestamp()


def finish(process: subprocess.Popen, timeout_s: float) -> int:
    """fleetctl's exit code; it must end by itself within ``timeout_s`` (else two Ctrl-Cs land it)."""
    try:
        return process.wait(timeout=timeout_s)
    except subprocess.TimeoutExpired:
        for _ in range(2):
            process.send_signal(signal.SIGINT)
            time.sleep(1.0)
        process.wait(timeout=60)
        pytest.fail(f"fleetctl did not end by itself within {timeout_s:.0f} s (two Ctrl-Cs sent)")


def retry_note(px4: SitlFleet, stderr: str) -> None:
    warnings.warn("PX4 was not armable at preflight or at the arm; flying again: " + stderr[-600:], stacklevel=2)
    assert not (why := px4.not_ready(60)), why


def fly(px4: SitlFleet, log: Path, *args: str) -> subprocess.CompletedProcess[str]:
    """``fleetctl <args> --log LOG`` in the fleet's namespace (once more after a flapping preflight)."""
    result = px4.fleetctl(*args, "--log", str(log), timeout_s=300)
    if not_armable_at_preflight(result.returncode, result.stderr):
        retry_note(px4, result.stderr)
        log.unlink(missing_ok=True)
        result = px4.fleetctl(*args, "--log", str(log), timeout_s=300)
    return result


def start_checked_hover(px4: SitlFleet, config: Path, log: Path) -> subprocess.Popen:
    """``fleetctl hover --yes --duration 30`` with its preflight, in the background (as ``hover``);
    returns once its mission has begun (once more after a flapping preflight, as :func:`fly`)."""
    for attempt in (1, 2):
        log.unlink(missing_ok=True)
        process = px4.popen("hover", "-c", str(config), "--yes", "--duration", "30", "--log", str(log), name="hover")
        if not wait_for(lambda p=process: mission_started(log) or p.poll() is not None, 180):
            process.kill()
            pytest.fail(f"the mission never started:\n{px4.output('hover')[1][-2000:]}")
        if process.poll() is None:
            return process
        err = px4.output("hover")[1]
        if attempt == 2 or not not_armable_at_preflight(process.returncode, err):
            pytest.fail(f"fleetctl exited ({process.returncode}) before the mission:\n{err[-3000:]}")
        retry_note(px4, err)
    raise AssertionError("unreachable")


def start_flight(px4: SitlFleet, name: str, config: Path, log: Path, *args: str) -> subprocess.Popen:
    """``fleetctl hover`` started in the background; returns once its mission has begun."""
    for attempt in (1, 2):
        log.unlink(missing_ok=True)
        flags = ("--yes", "--skip-preflight", "--log", str(log))
        process = px4.popen("hover", "-c", str(config), *flags, *args, name=name)
        if not wait_for(lambda p=process: mission_started(log) or p.poll() is not None, 60):
            process.kill()
            pytest.fail(f"the mission never started:\n{px4.output(name)[1][-2000:]}")
        if process.poll() is None:
            return process
        err = px4.output(name)[1]
        if attempt == 2 or not not_armable_at_preflight(process.returncode, err):
            pytest.fail(f"fleetctl exited ({process.returncode}) before the mission:\n{err[-3000:]}")
        retry_note(px4, err)
    raise AssertionError("unreachable")


# --- the fleet as PX4 boots it ---------------------------------------------------------------------


def test_stock_px4_fails_preflight_only_for_its_offboard_loss_action_and_params_apply_fixes_it(px4):
    stock = px4.records["stock preflight"]
    assert stock.returncode == 1, stock.stdout + stock.stderr
    checks = json.loads(stock.stdout)["checks"]
    failed = {(c["vehicle"], c["name"]) for c in checks if c["status"] == "fail"}
    # 0 Position with no RC; PX4's own fence off (GF_MAX_HOR_DIST = GF_MAX_VER_DIST = 0): fail
    params = ("param COM_OBL_RC_ACT", "param GF_MAX_HOR_DIST", "param GF_MAX_VER_DIST")
    assert failed == {(f"px4-{k}", name) for k in range(4) for name in params}
    assert all(c["status"] == "pass" for c in checks if c["name"] == "param COM_RC_IN_MODE")  # 1: no pilot RC
    assert all(c["status"] == "pass" for c in checks if c["name"] == "param GF_ACTION")  # 2 Hold, PX4's default
    applied = px4.records["params apply"]
    assert applied.returncode == 0, applied.stdout + applied.stderr
    assert {px4.param(k, "COM_OBL_RC_ACT") for k in range(4)} <= {4.0, 5.0}  # PX4 says: Land or Hold
    # PX4's fence as [safety] says (the defaults): each home 11.0 m from the centre of the 15.6 m square
    fence = px4_fence_bands(SafetyConfig(), MissionConfig(), 15.6 / math.sqrt(2))
    for k in range(4):
        assert fence.horizontal.low <= px4.param(k, "GF_MAX_HOR_DIST") <= fence.horizontal.high  # 218.1-223 m
        assert px4.param(k, "GF_MAX_VER_DIST") == fence.vertical.apply == 33.0
        assert px4.param(k, "GF_ACTION") == 2.0  # Hold


def test_sitl_leaves_each_px4_its_ground_station_and_api_links_only(px4):
    """PX4's script starts five MAVLink links; fleetctl sitl stops the payload's, the gimbal's and the
    SIH display's once the fleet is up (fleetctl/sitl/launcher.py): two sender threads are left."""
    for k in range(px4.n):
        names = []
        for task in Path(f"/proc/{px4.pids[k]}/task").iterdir():
            with contextlib.suppress(OSError):
                names.append((task / "comm").read_text().strip())
        assert sorted(n for n in names if n.startswith("mavlink_if")) == ["mavlink_if0", "mavlink_if1"], names


# Counts what arrives on each API port (fleetctl's, free between flights) for 3 s: {port: {type: n}}.
API_LINK_COUNTER = """
import collections, json, sys, time
from pymavlink import mavutil
links = {p: mavutil.mavlink_connection(f"udpin:127.0.0.1:{p}", source_system=247) for p in map(int, sys.argv[1:])}
counts = {p: collections.Counter() for p in links}
end = time.monotonic() + 3.0
while time.monotonic() < end:
    for p, link in links.items():
        while (msg := link.recv_msg()) is not None:
            counts[p][msg.get_type()] += 1
    time.sleep(0.01)
print(json.dumps(counts))
"""


def test_sitl_turns_off_the_api_link_streams_fleetctl_does_not_read(px4):
    """PX4's API link runs in onboard mode, about 400 messages a second; fleetctl sitl turns off the
    ones fleetctl never reads (fleetctl/sitl/px4_links.py, UNREAD_API_STREAMS), and PX4 stops them."""
    ports = [str(API_PORT_BASE + i) for i in px4.instances]
    done = subprocess.run(px4.inside(sys.executable, "-c", API_LINK_COUNTER, *ports),
                          capture_output=True, text=True, timeout=60, check=False)
    assert done.returncode == 0, done.stderr
    for port, counts in json.loads(done.stdout).items():
        assert counts.get("GLOBAL_POSITION_INT", 0) >= 30, (port, counts)  # the link is alive: >= 10 Hz
        for name in ("ATTITUDE", "ATTITUDE_QUATERNION", "HIGHRES_IMU", "LOCAL_POSITION_NED", "ODOMETRY",
                     "ALTITUDE", "ATTITUDE_TARGET", "POSITION_TARGET_LOCAL_NED", "SERVO_OUTPUT_RAW", "VFR_HUD"):
            assert name not in counts, (port, name, counts)
        assert sum(counts.values()) < 3 * 150, (port, counts)  # from about 400 a second, before


# --- flights ------------------------------------------------------------------------------------------


@contextlib.contextmanager
def through_a_radio(px4: SitlFleet, config: Path, link: str) -> Iterator[tuple[Path, list[str]]]:
    """``fleetctl radio`` between PX4 and fleetctl, as an operator rehearses a field link: yields
    the fleet file that flies through it and, once stopped (SIGTERM), the lines of what it did."""
    relayed = config.with_name(config.stem + "-radio.toml")
    said: list[str] = []
    radio = subprocess.Popen(px4.command("radio", str(config), "--link", link, "--offset", str(RADIO_OFFSET),
                                         "--write-config", str(relayed)),
                             stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    try:
        assert radio.stderr is not None
        ready, _, _ = select.select([radio.stderr], [], [], 60.0)  # a radio that hangs fails this test, not CI
        first = radio.stderr.readline() if ready else ""  # "radio ...: px4-0 14540 -> 24540, ..."
        assert first.startswith("radio "), f"fleetctl radio did not start within 60 s: {first!r}"
        yield relayed, said
    finally:
        radio.send_signal(signal.SIGTERM)
        err = radio.communicate(timeout=30)[1]
        said += err.splitlines()


def test_hover_with_preflight_forms_the_square_from_gnss_and_px4_lands_every_vehicle(px4, tmp_path):
    """Through a field-like radio link (50 +- 20 ms, 5 % lost, datagrams overtaking each other:
    docs/radio.md): while it flies, a second ``fleetctl hover`` on the same fleet file is refused
    before it connects, naming the first (link_claims.py), and the first flies on to land every vehicle."""
    log = tmp_path / "hover.jsonl"
    # through 5 % loss with reordering, preflight's meter has read 9-10 % lost (CI, 2026-12-25), at the
    # default link_loss_max of 10 %: this test judges the flight, the meter has tests of its own
    config = px4.fleet_file("hover", safety=SAFETY, preflight={"link_loss_max": 0.2})
    with through_a_radio(px4, config, LOSSY_LINK) as (config, radio_said):
        first = start_checked_hover(px4, config, log)
        hover(px4, first, config, log, tmp_path)
    lost = [line for line in radio_said if " down:" in line]
    assert len(lost) == 4 and all(" 0 lost" not in line for line in lost), radio_said  # the link did lose


def hover(px4: SitlFleet, first: subprocess.Popen, config: Path, log: Path, tmp_path: Path) -> None:
    """The hover test's flight, second fleetctl and judgement, ``first`` flying ``config``."""
    second = px4.fleetctl("hover", "-c", str(config), "--yes", "--log", str(tmp_path / "second.jsonl"), timeout_s=60)
    assert second.returncode == 1, second.stderr[-3000:]
    named = [line for line in second.stderr.splitlines() if f"is held by fleetctl hover (pid {first.pid})" in line]
    assert len(named) == 1 and "one fleetctl per fleet" in named[0], second.stderr[-3000:]
    assert "connecting to" not in second.stderr
    refused = read_flight_log(tmp_path / "second.jsonl")  # the attempt's log: its refusal, no tick
    assert refused.header.get("refused") and not refused.ticks, refused.header
    first.wait(timeout=300)
    result = subprocess.CompletedProcess(first.args, first.returncode, *px4.output("hover"))
    assert result.returncode == 0, result.stderr[-3000:]
    flight = read_flight_log(log)
    assert flight.header["preflight"].startswith("passed"), flight.header["preflight"]  # not skipped
    ticks = mission_ticks(flight)
    # PX4's laser, asked for at 10 Hz, stays fresh, and the laws use it, not PX4's altitude above home
    assert not [e for e in flight.events if e["text"].startswith("laser stale")], flight.events
    assert all(np.mean([t["vehicles"][i]["laser"] != t["vehicles"][i]["alt"] for t in ticks]) > 0.9 for i in range(4))
    frame = LocalFrame(flight.header["origin"]["lat"], flight.header["origin"]["lon"])
    last = [ned(frame, t["vehicles"]) for t in ticks if t["t"] >= ticks[-1]["t"] - 10.0]
    mean = {
        frozenset(pair): float(np.mean([np.linalg.norm(p[pair[0]] - p[pair[1]]) for p in last]))
        for pair in itertools.combinations(range(4), 2)
    }
    diagonals = sorted(mean, key=mean.get)[4:]
    assert not diagonals[0] & diagonals[1], mean  # the two longest pairs cross: a quadrilateral, not a triangle
    print("hover pair means over the last 10 s:", sorted(round(d, 3) for d in mean.values()))
    # SIH's velocity estimate wanders the rhombus mode (docs/sitl.md): sides 9.89-10.82 m seen in 8 hovers
    assert all(abs(d - SIDE_M) <= SIDE_TOL_M for pair, d in mean.items() if pair not in diagonals), mean
    assert abs(np.mean([mean[pair] for pair in diagonals]) - DIAGONAL_M) <= 0.5, mean  # the square's size
    corners = [corner_deg(mean, i, diagonals) for i in range(4)]
    print("hover corners over the last 10 s:", [round(c, 1) for c in corners])
    assert all(abs(c - 90.0) <= CORNER_DEG for c in corners), corners
    states = px4.wait_down(timeout_s=5)
    assert all(s.down for s in states.values()), states
    assert ALL_DOWN in result.stderr
    px4.records["hover"] = result.stderr


def test_a_fleet_that_landed_passes_preflight_again(px4_keeper):
    """Right after the hover above, as it left PX4 (not tidied by the fixture): an operator flies again."""
    px4 = px4_keeper.fleet
    if px4 is None or ALL_DOWN not in px4.records.get("hover", ""):
        pytest.skip("the hover test above did not end with every vehicle landed")
    states = px4.states()
    result = px4.fleetctl("preflight", "-c", str(px4.dir / "hover.toml"), timeout_s=60)
    assert result.returncode == 0, f"{states}\n{result.stdout[-3000:]}"


def test_goto_40_m_north_with_a_negative_longitude_arrives_and_lands_there(px4, tmp_path):
    centre = homes_centre()
    goal = Geodesic.WGS84.Direct(centre.lat0_deg, centre.lon0_deg, 0.0, 40.0)
    lat, lon = f"{goal['lat2']:.7f}", f"{goal['lon2']:.7f}"
    assert lon.startswith("-")  # typed as a user types it, no "--" before it
    log = tmp_path / "goto.jsonl"
    config = px4.fleet_file("goto", safety=SAFETY, track={"k_p": 0.2})  # 40 m in about 20 s, not 80
    result = fly(px4, log, "goto", lat, lon, "-c", str(config), "--yes")
    assert result.returncode == 0, result.stderr[-3000:]
    flight = read_flight_log(log)
    assert event_times(flight, None, "mission ended (arrived)"), [e["text"] for e in flight.events]
    here = LocalFrame(goal["lat2"], goal["lon2"])
    end = ned(here, mission_ticks(flight)[-1]["vehicles"]).mean(axis=0)
    assert np.hypot(*end) <= 1.5, end
    states = px4.wait_down(timeout_s=5)
    assert all(s.down for s in states.values()), states
    landed = here.to_ned([s.lat for s in states.values()], [s.lon for s in states.values()])[:, :2].mean(axis=0)
    assert np.hypot(*landed) <= 2.5, landed  # PX4's own positions: the fleet came down at the goal


def test_track_follows_the_uwb_tag_with_ranges_from_px4s_positions(px4, tmp_path):
    """The feed-forward law, which reads PX4's own velocity estimate; the thesis law on PX4 flies in
    ``python -m bench.px4_tracking`` (both laws, three scenarios), not here: CI's 15 minutes."""
    law = "feedforward"
    log = tmp_path / "track.jsonl"
    config = px4.fleet_file("track", uwb=True, safety=SAFETY, track={"law": law})
    result = fly(px4, log, "track", "-c", str(config), "--yes", "--duration", "20")
    assert result.returncode == 0, result.stderr[-3000:]
    flight = read_flight_log(log)
    ticks = mission_ticks(flight)
    ranged = [sum(r is not None for r in t["uwb"]["target"]) >= 3 for t in ticks]
    assert np.mean(ranged) >= 0.9
    assert all(len(t["uwb"]["pairs"]) == 6 for t in ticks[-20:])
    # judged by the tag's true path (fleetctl sitl's tag.jsonl: line, 1 m/s toward north-east, from
    # the fleet's centre as it armed), at each tick's wall-clock time started + t
    judged = flight_arrays(flight, body=read_body_path(px4.workdir / "tag.jsonl"))
    t, centre = judged.t_s - judged.t_s[0], tracking_error_m(judged)
    last = t >= t[-1] - 5.0
    assert np.mean(centre[last]) <= 1.0, centre[last]  # 0.1-0.2 m seen with both laws
    # ranges from SIH's true heights (fleetctl/sitl/readiness.py): an estimate every tick, within a few
    # centimetres of the tag (with PX4's EKF heights: 12 % of the ticks without one, 0.6-1.1 m off; with
    # the log's started taken after connecting, not at t = 0: 0.26 m behind it)
    assert np.mean([t["target_estimate"] is not None for t in ticks]) >= 0.95
    estimate = localization_error_m(judged, target_track(flight))
    assert np.nanmean(estimate[t >= 10.0]) <= 0.15, estimate
    laws = [t["track_law"] for t in ticks if t["t"] >= ticks[-1]["t"] - 10.0]
    assert laws.count(law) >= 0.8 * len(laws), laws  # the feed-forward law trusts PX4's estimate
    response = velocity_response(flight)  # PX4 follows setpoints slower than the simulator (0.3 s); docs/sitl.md
    assert response is not None and np.all((response.tau_s > 0.5) & (response.tau_s < 2.5)), response
    states = px4.wait_down(timeout_s=5)
    assert all(s.down for s in states.values()), states


def test_track_without_uwb_fails_preflight_and_arms_nothing(px4, tmp_path):
    config = px4.fleet_file("track-no-uwb", safety=SAFETY)
    result = px4.fleetctl("track", "-c", str(config), "--yes", "--log", str(tmp_path / "t.jsonl"), timeout_s=60)
    assert result.returncode == 1, result.stderr[-3000:]
    assert "uwb" in result.stderr.lower()
    assert not any(s.armed for s in px4.states().values())


# --- the fault rows -----------------------------------------------------------------------------------


def test_sigterm_holds_at_once_then_sigint_lands_and_exits_130(px4, tmp_path):
    log = tmp_path / "sig.jsonl"
    config = px4.fleet_file("sig", **FAULT)
    process = start_flight(px4, "sig", config, log, "--duration", "60")
    process.send_signal(signal.SIGTERM)
    assert wait_for(lambda: any(r.get("phase") == "held" for r in log_records(log)), 3), "SIGTERM did not hold"
    held = wait_for(lambda: all(s.nav_state == NAV_LOITER for s in px4.states().values()), 5, 0.3)
    assert held, px4.states()  # PX4 itself: every vehicle in Hold
    process.send_signal(signal.SIGINT)
    assert finish(process, 60) == 130
    states = px4.wait_down(timeout_s=10)
    assert all(s.down for s in states.values()), states
    assert "Traceback" not in px4.output("sig")[1]


def test_a_pilot_takeover_releases_that_vehicle_the_rest_hold_then_land_and_the_end_is_told_true(px4, tmp_path):
    log = tmp_path / "takeover.jsonl"
    config = px4.fleet_file("takeover", **FAULT)
    process = start_flight(px4, "takeover", config, log, "--duration", "20")
    taken = time.time()
    assert px4.client(1, "commander", "mode", "auto:loiter").returncode == 0
    assert finish(process, 90) == 1
    flight = read_flight_log(log)
    at = wall_to_log_s(flight, taken)
    released = [t for t in event_times(flight, "px4-1", "offboard") if t >= at - 0.5]
    assert released and released[0] <= at + 2.0, [e["text"] for e in flight.events]
    others = px4.wait_down([0, 2, 3], timeout_s=10)
    assert all(s.down for s in others.values()), others
    pilot = px4.state(1)
    err = px4.output("takeover")[1]
    if not pilot.down:  # the pilot's vehicle may fly on, in the pilot's mode, and then fleetctl says so
        assert pilot.nav_state != NAV_OFFBOARD, pilot
        assert ALL_DOWN not in err
        assert "px4-1" in "\n".join(err.strip().splitlines()[-8:]), err[-2000:]
        assert any(e.get("vehicle") == "px4-1" for e in flight.events if e["t"] >= flight.events[-1]["t"] - 5)
    assert px4.land_everyone()


def test_a_frozen_then_resumed_px4_is_commanded_to_hold_and_does_not_fly_away(px4, tmp_path):
    log = tmp_path / "freeze.jsonl"
    config = px4.fleet_file("freeze", **FAULT)
    process = start_flight(px4, "freeze", config, log, "--duration", "30")
    time.sleep(1.0)
    frozen_at = time.time()
    px4.freeze(2)
    try:
        time.sleep(4.0)
    finally:
        px4.resume(2)
    resumed_at = time.time()
    modes: list[tuple[float, int]] = []
    while process.poll() is None and time.time() < resumed_at + 90:
        modes.append((time.time(), px4.state(2, where=False).nav_state))
        time.sleep(0.3)
    finish(process, 5)
    flight = read_flight_log(log)
    assert event_times(flight, "px4-2", "link")[0] <= wall_to_log_s(flight, frozen_at) + 2.0
    back = [t for t in event_times(flight, "px4-2", "back") if t >= wall_to_log_s(flight, resumed_at) - 0.5]
    assert back, [e["text"] for e in flight.events if e.get("vehicle") == "px4-2"]
    assert all(mode != NAV_OFFBOARD for t, mode in modes if t >= resumed_at + 3.0), modes  # PX4: out of offboard
    before = [t for t in flight.ticks if t["t"] <= wall_to_log_s(flight, frozen_at)][-1]
    states = px4.wait_down(timeout_s=20)
    assert all(s.down for s in states.values()), states  # every vehicle, the returned one too
    start = LocalFrame(before["vehicles"][2]["lat"], before["vehicles"][2]["lon"])
    assert np.hypot(*start.to_ned(states[2].lat, states[2].lon)[:2]) <= 3.0  # landed where it froze
    assert ALL_DOWN in px4.output("freeze")[1]


def test_when_fleetctl_is_killed_px4_leaves_offboard_on_its_own_and_acts_on_com_obl_rc_act(px4, tmp_path):
    log = tmp_path / "killed.jsonl"
    config = px4.fleet_file("killed", **FAULT)
    process = start_flight(px4, "killed", config, log, "--duration", "60")
    time.sleep(1.0)
    process.kill()
    killed = time.monotonic()
    process.wait()
    flight = read_flight_log(log)  # readable to the kill
    assert mission_ticks(flight)
    left = wait_for(lambda: all(s.nav_state != NAV_OFFBOARD for s in px4.states().values()), 4, 0.3)
    assert left and time.monotonic() - killed <= 4.5, px4.states()  # COM_OF_LOSS_T = 1 s
    action = {px4.param(k, "COM_OBL_RC_ACT") for k in range(4)}
    if action == {4.0}:  # Land: PX4 brings them down by itself
        assert all(s.nav_state == NAV_LAND or s.down for s in px4.states().values())
        states = px4.wait_down(timeout_s=30)
        assert all(s.down for s in states.values()), states
    else:  # Hold: they hover where they were until someone lands them
        assert action == {5.0}, action
        assert all(s.nav_state == NAV_LOITER and s.armed for s in px4.states().values())
        assert px4.land_everyone()


def test_lying_lasers_are_distrusted_and_a_lost_gnss_is_no_position_not_a_lost_link(px4, tmp_path):
    """The faults of the 70.6 m finding, at its height (5 m): px4-1's distance sensor stuck short
    (1.2 m) and px4-2's stuck long (9 m), 8 s into the mission; px4-3's GNSS lost (SIM_GPS_USED 2)
    at 22 s. Before the cross-check the short one climbed to 70.6 m through a 30 m ceiling and the
    long one was flown into the ground."""
    log = tmp_path / "liars.jsonl"
    h_des = 5.0
    config = px4.fleet_file("liars", **{**FAULT, "swarm": {"h_des": h_des}})
    process = start_flight(px4, "liars", config, log, "--duration", "35", "--json")
    healthy = {0, 3}
    try:
        time.sleep(8.0)
        lied = time.time()
        assert px4.client(1, "param", "set", "SIH_DISTSNSR_OVR", "1.2").returncode == 0
        assert px4.client(2, "param", "set", "SIH_DISTSNSR_OVR", "9").returncode == 0
        time.sleep(14.0)
        for k in (1, 2):  # PX4's own land detector reads the distance sensor too: true again for the landing
            assert px4.client(k, "param", "set", "SIH_DISTSNSR_OVR", "-1").returncode == 0
        gnss_lost = time.time()
        assert px4.client(3, "param", "set", "SIM_GPS_USED", "2").returncode == 0
        code = finish(process, 120)
        states = px4.wait_down(timeout_s=30)
    finally:
        for k in (1, 2):
            px4.client(k, "param", "set", "SIH_DISTSNSR_OVR", "-1")
        px4.client(3, "param", "set", "SIM_GPS_USED", "10")
    flight = read_flight_log(log)
    at = wall_to_log_s(flight, lied)
    flown = [t for t in flight.ticks if t["t"] >= at and t.get("phase") in ("mission", "held")]
    for k in (1, 2):
        alts = [t["vehicles"][k]["alt"] for t in flown if t["vehicles"][k]["alt"] is not None]
        assert alts and h_des - 1.5 <= min(alts) and max(alts) <= h_des + 1.5, (k, min(alts), max(alts))
        told = [e["t"] for e in flight.events if e.get("vehicle") == f"px4-{k}" and e.get("kind") == "laser_distrusted"]
        assert told and at - 0.5 <= told[0] <= at + 2.0, [e["text"] for e in flight.events]
    assert not any(e.get("kind") == "laser_distrusted" and e["vehicle"] in {f"px4-{k}" for k in healthy}
                   for e in flight.events), [e["text"] for e in flight.events]
    lost_at = wall_to_log_s(flight, gnss_lost)
    px4_3 = [e for e in flight.events if e.get("vehicle") == "px4-3"]
    assert any(e.get("kind") == "no_position" and e["t"] >= lost_at - 0.5 for e in px4_3), [e["text"] for e in px4_3]
    assert not any("link lost" in e["text"] or "no link" in e["text"] for e in px4_3), [e["text"] for e in px4_3]
    outcome = json.loads(px4.output("liars")[0])
    assert outcome["exit_code"] == code
    ends = {v["id"]: v for v in outcome["vehicles"]}
    for k, state in states.items():  # the end report agrees with PX4's own account
        assert (ends[f"px4-{k}"]["armed"], ends[f"px4-{k}"]["in_air"]) == (state.armed, not state.landed), (k, state)
    assert code == (1 if all(s.down for s in states.values()) else 3), (code, states)


def test_a_killed_px4_leaves_the_fleet_the_rest_hold_and_duration_ends_the_flight(px4, tmp_path):
    """Last: the fleet is one PX4 short after it. ``held_timeout_s`` is longer than the flight, so
    it is ``--duration`` (a limit on the whole flight, failsafes included) that lands the rest."""
    log = tmp_path / "gone.jsonl"
    config = px4.fleet_file("gone", safety={**SAFETY, "held_timeout_s": 120.0, "min_altitude_m": 0.5},
                            swarm={"h_des": FAULT["swarm"]["h_des"]})
    process = start_flight(px4, "gone", config, log, "--duration", "10")
    time.sleep(2.0)
    killed = time.time()
    os.kill(px4.pids[3], signal.SIGKILL)
    assert finish(process, 60) == 3  # a vehicle unknown at the end outranks the failsafe's 1
    flight = read_flight_log(log)
    lost = event_times(flight, "px4-3", "link")
    assert lost and lost[0] <= wall_to_log_s(flight, killed) + 2.0, [e["text"] for e in flight.events]
    mission_start = mission_ticks(flight)[0]["t"]
    landing = [t["t"] for t in flight.ticks if t.get("phase") == "land"]
    assert landing and landing[0] <= mission_start + 10.0 + 1.5, (mission_start, landing[:1])
    states = px4.wait_down([0, 1, 2], timeout_s=10)
    assert all(s.down for s in states.values()), states
    err = px4.output("gone")[1]
    assert ALL_DOWN not in err  # px4-3's state is unknown: fleetctl must not say it landed
    assert "px4-3" in "\n".join(err.strip().splitlines()[-8:]), err[-2000:]
    assert err.count("Sending message failed") <= 10, err.count("Sending message failed")  # rate-limited
