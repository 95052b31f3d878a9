"""``fleetctl preflight``: the real mavsdk against the MAVLink emulator, the real serial readers against
the sensor emulator, both on loopback; plus the pure rules where a fault cannot be injected cheaply.

Over 300 lines: every preflight check, against the emulators and on data, sharing the emulator fixture and the check helpers.
"""

from __future__ import annotations

import asyncio
import json
import math
import time
import tomllib
from dataclasses import replace

import pytest
from emulator_support import free_base_port
from fence_support import apply_px4_fence
from rich.console import Console
from typer.testing import CliRunner

from fleetctl.cli import app
from fleetctl.commands.preflight import _report, run_preflight_command
from fleetctl.config import ConfigError, FleetConfig, SafetyConfig, VehicleConfig, config_from_mapping
from fleetctl.drivers.mavsdk.connect import MavsdkVehicle
from fleetctl.drivers.sim import build_sim_fleet
from fleetctl.preflight.airframe_checks import heading_check, remote_id_check, vibration_check
from fleetctl.preflight.fleet_checks import formation_check, link_budget_checks, vehicles_check
from fleetctl.preflight.runner import (
    Check,
    FleetLinks,
    PreflightConfig,
    checks_json,
    preflight_exit_code,
    preflight_fleet,
    render_checks,
    run_preflight,
)
from fleetctl.preflight.simulated import preflight_sim, sim_vehicle_configs
from fleetctl.preflight.vehicle_checks import VehicleSnapshot, at_rest_check, gnss_check, health_check, param_checks
from fleetctl.sensors.serial_port import ReaderOptions
from fleetctl.sim.autopilot import AutopilotParams
from fleetctl.sim.emulate.emulator import Emulator, StartupModel, VehicleFaults, emulated_fleet_toml
from fleetctl.sim.emulate.sensor_emulator import SensorEmulator, SensorEmulatorOptions
from fleetctl.vehicle import (
    FixType,
    FlightMode,
    GnssStatus,
    Health,
    Severity,
    StatusText,
    Telemetry,
    VehicleStatus,
    Vibration,
)
from tests.sensors.emulated import closed_port

FAST = StartupModel(settle_s=0.3, first_arm_denied=True)
# rate floors at 5 Hz: the sensor emulator paces its 20 Hz streams from the test's event loop, which a
# loaded machine starves (seen at 8-9 Hz with two cores under load); the code under test is not the limit
LISTEN = PreflightConfig(listen_s=1.0, settle_s=1.0, laser_min_rate_hz=5.0, uwb_min_rate_hz=5.0)
READERS = ReaderOptions(read_timeout_s=0.01, backoff_initial_s=0.02, backoff_max_s=0.1)
HOLD = AutopilotParams(com_obl_rc_act=5)  # what a fleet flown without RC should set (and PX4's fence: below)


@pytest.fixture
def emulator():
    made: list[Emulator] = []

    def make(n: int, **kwargs) -> Emulator:
        kwargs.setdefault("startup", FAST)
        emu = Emulator(n, free_base_port(n), **kwargs).start()
        made.append(emu)
        if kwargs.get("autopilot") is HOLD:  # a fleet as `params apply` leaves it: PX4's fence set too
            apply_px4_fence(emu)
        return emu

    yield make
    for emu in made:
        emu.stop()


def config_of(text: str) -> FleetConfig:
    return config_from_mapping(tomllib.loads(text), "test fleet file")


def sensor_emulator(emu: Emulator) -> SensorEmulator:
    """Lasers and UWB modules of the emulator's World (the emulator's thread steps it)."""
    return SensorEmulator(emu.fleet.sensors, laser_base_port=0, lock=emu.lock, options=SensorEmulatorOptions(0.0))


async def preflight(config: FleetConfig, mode: str, **kwargs) -> tuple[list[Check], FleetLinks | None]:
    kwargs.setdefault("timeout_s", 10)
    return await preflight_fleet(config, mode, time.monotonic, preflight=LISTEN, sensor_options=READERS, **kwargs)


def by(checks: list[Check], vehicle: str | None, name: str) -> Check:
    (found,) = [c for c in checks if c.vehicle == vehicle and c.name == name]
    return found


def statuses(checks: list[Check], status: str) -> list[tuple[str | None, str]]:
    return [(c.vehicle, c.name) for c in checks if c.status == status]


def problems(checks: list[Check]) -> str:
    """The non-passing checks in full, for assertion messages."""
    return "\n".join(f"{c.vehicle} {c.name} {c.status}: {c.detail}" for c in checks if c.status != "pass")


VEHICLE_CHECKS = (
    "link",
    "at rest",
    "gnss",
    "position",
    "health",
    "battery",
    "param COM_OF_LOSS_T",
    "param COM_OBL_RC_ACT",
    "param NAV_DLL_ACT",
    "param COM_RC_IN_MODE",
    "vibration",
    "heading",
    "remote id",
    "param GF_MAX_HOR_DIST",
    "param GF_MAX_VER_DIST",
    "param GF_ACTION",
    "laser",
)


# --- against the emulators -------------------------------------------------------------------


async def test_healthy_fleet_with_serial_sensors_passes_track_and_hands_back_its_links(emulator):
    emu = emulator(4, scenario="circle", autopilot=HOLD)  # circle: a reference body, so a tag to range to
    async with sensor_emulator(emu) as sensors_emu:
        config = config_of(sensors_emu.fleet_toml(emu.base_port))
        checks, links = await preflight(config, "track", keep=True)
        assert links is not None, problems(checks)
        try:
            assert [v.id for v in links.vehicles] == ["v0", "v1", "v2", "v3"]
            assert all(v.telemetry().is_valid for v in links.vehicles)  # still connected, ready to fly
            assert sum(p.connected for p in links.sensors.ports()) == 8
        finally:
            await links.close()
    assert statuses(checks, "fail") == [] and statuses(checks, "warn") == [], problems(checks)
    assert preflight_exit_code(checks) == 0
    for i in range(4):
        vid = f"v{i}"
        assert [c.name for c in checks if c.vehicle == vid] == [*VEHICLE_CHECKS, "uwb", "uwb tag", "link quality"]
        assert by(checks, vid, "link").detail.endswith("PX4") and f"system id {i + 1}" in by(checks, vid, "link").detail
        assert by(checks, vid, "gnss").detail == "RTK fixed, 18 satellites"
        assert by(checks, vid, "param COM_OBL_RC_ACT").detail.startswith(
            "COM_OBL_RC_ACT = 5 Hold, expected 4 Land or 5"
        )
        assert "reads too close (on the ground)" in by(checks, vid, "laser").detail
        assert "tag (node 9) at" in by(checks, vid, "uwb tag").detail
    assert [c.name for c in checks if c.vehicle is None] == [
        "uwb symmetry",
        "uwb vs gnss",
        "vehicles",
        "formation",
        "start area",
        "link budget",
    ]
    assert "6 pairs agree" in by(checks, None, "uwb vs gnss").detail
    assert "side 10.31 m, radius 7.29 m" in by(checks, None, "formation").detail

    report = checks_json(checks)
    assert report["ok"] is True and len(report["checks"]) == len(checks)
    assert report["checks"][0] == {"vehicle": "v0", "name": "link", "status": "pass", "detail": checks[0].detail}
    assert report["checks"][-1]["vehicle"] is None
    json.dumps(report)  # plain JSON
    console = Console(width=200, record=True)
    console.print(render_checks(checks))
    text = console.export_text()
    assert f"fleetctl preflight: {len(checks)} pass, 0 warn, 0 fail" in text and "uwb vs gnss" in text


async def test_px4_default_offboard_loss_action_without_rc_fails_on_every_vehicle(emulator):
    emu = emulator(4)  # PX4's defaults: COM_OBL_RC_ACT = 0 (Position), no RC; lasers via PX4, no UWB
    checks, links = await preflight(config_of(emulated_fleet_toml(4, emu.base_port)), "hover", keep=True)
    assert links is None  # PX4 descended blind when fleetctl was killed; --yes must not fly this
    fence_off = ("param GF_MAX_HOR_DIST", "param GF_MAX_VER_DIST")  # stock PX4: its own fence off
    expected = [(f"v{i}", name) for i in range(4) for name in ("param COM_OBL_RC_ACT", *fence_off)]
    assert statuses(checks, "fail") == expected, problems(checks)
    assert statuses(checks, "warn") == [(None, "uwb")], problems(checks)
    for i in range(4):
        detail = by(checks, f"v{i}", "param COM_OBL_RC_ACT").detail
        assert detail.startswith("COM_OBL_RC_ACT = 0 Position, expected 4 Land or 5 Hold")
        assert "no RC or joystick input seen (SYS_STATUS RC receiver: absent)" in detail
        assert "PX4 would descend without position control" in detail and "fleetctl params apply" in detail
        assert by(checks, f"v{i}", "laser").detail.startswith("PX4 DISTANCE_SENSOR 0.00 m, fresh")
        # the emulator's VIBRATION, SYS_STATUS and no Remote ID, through mavsdk
        assert by(checks, f"v{i}", "vibration").detail.startswith(
            "accelerometer 0.20 m/s^2, gyro 0.003 rad/s at most; clipping 0/0/0 since boot; warn above 4.905"
        )
        assert by(checks, f"v{i}", "heading").detail.startswith("magnetometer healthy (SYS_STATUS), heading ")
        assert by(checks, f"v{i}", "remote id").detail.startswith("skipped: the vehicle reports no Remote ID")
    assert "formation distances from GNSS only" in by(checks, None, "uwb").detail
    assert preflight_exit_code(checks) == 1 and checks_json(checks)["ok"] is False


async def test_low_battery_and_wrong_params_fail_naming_the_vehicle_and_the_values(emulator):
    emu = emulator(3, autopilot=HOLD, faults={1: VehicleFaults(battery_pct=12.0)})

    def wrong_params(fleet) -> None:  # noqa: ANN001 - vehicle 2 set up by someone else
        ap = fleet.world.autopilots[2]
        ap.params = replace(ap.params, com_obl_rc_act=6, com_of_loss_t_s=5.0)
        emu.vehicles[2].params_extra.update(NAV_DLL_ACT=2.0, COM_RC_IN_MODE=1.0)

    emu.with_world(wrong_params)
    checks, links = await preflight(config_of(emulated_fleet_toml(3, emu.base_port)), "hover", keep=True)
    assert links is None  # a failure: nothing handed back for a flight
    assert statuses(checks, "fail") == [
        ("v1", "battery"),
        ("v2", "param COM_OF_LOSS_T"),
        ("v2", "param COM_OBL_RC_ACT"),
        ("v2", "param NAV_DLL_ACT"),
    ], problems(checks)
    assert by(checks, "v1", "battery").detail == "12%, below the minimum 25% ([safety] min_battery_pct)"
    assert by(checks, "v0", "battery").detail == "100% (minimum 25%)"
    assert by(checks, "v2", "param COM_OF_LOSS_T").detail.startswith("COM_OF_LOSS_T = 5 s, expected 0.2-1 s")
    assert by(checks, "v2", "param COM_OBL_RC_ACT").detail.startswith(
        "COM_OBL_RC_ACT = 6 Terminate, expected 4 Land or 5 Hold"
    )
    assert by(checks, "v2", "param NAV_DLL_ACT").detail.startswith(
        "NAV_DLL_ACT = 2 Return, expected 0 Disabled, 1 Hold or 3 Land"
    )
    # PX4 SITL's own setting (no RC radio), and a fleet without RC pilots: not a fault in itself
    assert by(checks, "v2", "param COM_RC_IN_MODE").status == "pass"
    assert by(checks, "v2", "param COM_RC_IN_MODE").detail.startswith("COM_RC_IN_MODE = 1 Joystick only, expected any")
    assert by(checks, "v1", "param COM_OBL_RC_ACT").status == "pass"
    assert preflight_exit_code(checks) == 1 and checks_json(checks)["ok"] is False


async def test_missing_vehicle_fails_by_name_and_the_others_are_still_checked(emulator):
    emu = emulator(4, autopilot=HOLD)
    ghost_url = f"udpin://127.0.0.1:{free_base_port(1)}"
    text = emulated_fleet_toml(4, emu.base_port) + f'[[vehicles]]\nid = "ghost"\nurl = "{ghost_url}"\n'
    # the ghost costs the whole timeout; the real vehicles need ~2 s (1 Hz heartbeat and EXTENDED_SYS_STATE)
    checks, links = await preflight(config_of(text), "hover", keep=True, timeout_s=5)
    assert links is None
    assert statuses(checks, "fail") == [("ghost", "link"), (None, "vehicles")], problems(checks)
    assert by(checks, "ghost", "link").detail == f"no autopilot appeared on {ghost_url} within 5 s"
    assert by(checks, None, "vehicles").detail.startswith("4 of 5 configured vehicles connected (missing: ghost)")
    for i in range(4):  # reconnected, only to be checked too
        assert by(checks, f"v{i}", "battery").status == "pass" and by(checks, f"v{i}", "link").status == "pass"
    assert [c.name for c in checks if c.vehicle == "ghost"] == ["link"]
    assert preflight_exit_code(checks) == 1


async def test_duplicate_system_id_fails_the_second_vehicle(emulator):
    emu = emulator(2, autopilot=HOLD, faults={1: VehicleFaults(sys_id=1)})
    config = config_of(emulated_fleet_toml(2, emu.base_port))
    checks, links = await preflight(config, "hover", keep=True)  # connect_fleet refuses the clash
    assert links is None
    assert statuses(checks, "fail") == [("v1", "link"), (None, "vehicles")], problems(checks)
    assert "reports MAVLink system id 1, already taken by v0" in by(checks, "v1", "link").detail

    # vehicles connected some other way (one Mavsdk each, so both appear): run_preflight sees the clash itself
    vehicles = [MavsdkVehicle(v.id, v.url, time.monotonic) for v in config.vehicles]
    await asyncio.gather(*(v.connect(10) for v in vehicles))
    try:
        checks = await run_preflight(config, vehicles, None, "hover", preflight=LISTEN)
    finally:
        await asyncio.gather(*(v.close() for v in vehicles))
    assert by(checks, "v0", "link").status == "pass"
    clash = by(checks, "v1", "link")
    assert clash.status == "fail"
    assert clash.detail == (  # the same words as connect_fleet's refusal: one rule, one message
        f"{config.vehicles[1].url} reports MAVLink system id 1, already taken by v0 ({config.vehicles[0].url}); "
        "give every vehicle its own MAV_SYS_ID"
    )


async def test_unreachable_and_silent_sensor_ports_fail_naming_vehicle_and_url(emulator):
    emu = emulator(2, autopilot=HOLD)
    silent = await asyncio.start_server(lambda r, w: None, "127.0.0.1", 0)  # accepts, never sends
    silent_url = f"socket://127.0.0.1:{silent.sockets[0].getsockname()[1]}"
    unreachable_url = f"socket://127.0.0.1:{closed_port()}"
    try:
        async with sensor_emulator(emu) as sensors_emu:
            text = sensors_emu.fleet_toml(emu.base_port)
            text = text.replace(sensors_emu.laser_url(0), unreachable_url).replace(sensors_emu.uwb_url(1), silent_url)
            checks, _ = await preflight(config_of(text), "hover")
    finally:
        silent.close()
        await silent.wait_closed()
    assert statuses(checks, "fail") == [("v0", "laser"), ("v1", "uwb")], problems(checks)
    laser = by(checks, "v0", "laser").detail
    assert laser.startswith(f"{unreachable_url}: not connected (") and "refused" in laser.lower()
    assert by(checks, "v1", "uwb").detail == f"{silent_url}: connected but silent: nothing received (bytes 0)"
    assert by(checks, "v1", "laser").status == "pass"  # its laser still talks
    assert by(checks, "v0", "uwb").status == "pass" and "ranges to v1" in by(checks, "v0", "uwb").detail
    assert preflight_exit_code(checks) == 1


async def test_track_with_too_few_vehicles_fails(emulator):
    emu = emulator(2, scenario="circle", autopilot=HOLD)
    async with sensor_emulator(emu) as sensors_emu:
        checks, _ = await preflight(config_of(sensors_emu.fleet_toml(emu.base_port)), "track")
    assert statuses(checks, "fail") == [(None, "vehicles")], problems(checks)
    assert by(checks, None, "vehicles").detail == (
        "track needs at least 3 vehicles ([track] min_vehicles); 2 of 2 configured vehicles connected"
    )
    assert by(checks, "v0", "uwb tag").status == "pass"


def test_preflight_command_prints_json_and_exits_0_for_a_healthy_emulated_fleet(emulator):
    emu = emulator(4, autopilot=HOLD)  # no asyncio loop here: the command runs its own
    console = Console(width=200, record=True)
    config = config_of(emulated_fleet_toml(4, emu.base_port))
    code = run_preflight_command(config, "hover", as_json=True, console=console, preflight=LISTEN)
    report = json.loads(console.export_text())
    assert code == 0 and report["ok"] is True, [c for c in report["checks"] if c["status"] != "pass"]
    assert {c["status"] for c in report["checks"]} == {"pass", "warn"}
    assert [(c["vehicle"], c["name"]) for c in report["checks"] if c["status"] == "warn"] == [(None, "uwb")]
    assert {c["vehicle"] for c in report["checks"]} == {"v0", "v1", "v2", "v3", None}


# --- on the simulator: the same checks, the sim backend's status ---------------------------------


def test_fleetctl_preflight_sim_passes_every_check_on_the_simulated_fleet_and_exits_0():
    table = CliRunner().invoke(app, ["preflight", "--sim"], prog_name="fleetctl", terminal_width=200)
    assert table.exit_code == 0, table.output
    assert "fleetctl preflight: 77 pass, 0 warn, 0 fail" in table.output  # "at rest" and GF_* of v0-v3 among them
    result = CliRunner().invoke(app, ["preflight", "--sim", "--mode", "track", "--json"], prog_name="fleetctl")
    assert result.exit_code == 0, result.output
    report = json.loads(result.output)
    assert report["ok"] is True and {c["status"] for c in report["checks"]} == {"pass"}, report
    checks = [Check(**c) for c in report["checks"]]
    for i in range(4):
        vid = f"v{i}"
        assert [c.name for c in checks if c.vehicle == vid] == [*VEHICLE_CHECKS, "uwb", "uwb tag"]
        assert by(checks, vid, "link").detail.startswith(f"simulated vehicle {i}, system id {i + 1}, heartbeat 0.0 s")
        assert by(checks, vid, "gnss").detail == "RTK fixed, 18 satellites"  # [sim] gnss = "rtk"
        assert by(checks, vid, "battery").detail == "100% (minimum 25%)"
        assert by(checks, vid, "param COM_OBL_RC_ACT").detail.startswith("COM_OBL_RC_ACT = 5 Hold")
        assert by(checks, vid, "laser").detail == f"sim://laser/{vid}: 20 Hz, reads too close (on the ground)"
        assert by(checks, vid, "uwb").detail.startswith(f"sim://uwb/{vid}: 20 Hz; ranges to ")
    assert "6 pairs agree" in by(checks, None, "uwb vs gnss").detail
    assert [c.name for c in checks if c.vehicle is None] == [
        "uwb symmetry",
        "uwb vs gnss",
        "vehicles",
        "formation",
        "start area",  # no radio link to budget
    ]


async def test_preflight_on_the_simulator_fails_what_its_fleet_file_gets_wrong():
    config = config_of('[sim]\nvehicles = 2\ngnss = "standard"\nbattery_start_pct = 20.0\n')
    checks = await preflight_sim(config, "track", scenario="line", preflight=LISTEN)
    assert preflight_exit_code(checks) == 1
    failed = [("v0", "battery"), ("v1", "battery"), (None, "uwb vs gnss"), (None, "vehicles")]
    assert statuses(checks, "fail") == failed, problems(checks)
    assert statuses(checks, "warn") == [("v0", "gnss"), ("v1", "gnss")], problems(checks)
    assert by(checks, "v0", "battery").detail == "20%, below the minimum 25% ([safety] min_battery_pct)"
    assert by(checks, "v1", "gnss").detail.startswith("3D fix, 18 satellites: not RTK fixed")
    assert by(checks, None, "vehicles").detail.startswith("track needs at least 3 vehicles")


def test_preflight_failures_shows_only_the_checks_that_warn_or_fail():
    """200 vehicles were 8,537 lines of mostly "pass"; ``--failures`` shows what needs a look."""
    table = CliRunner().invoke(app, ["preflight", "--sim", "--failures"], prog_name="fleetctl", terminal_width=200)
    assert table.exit_code == 0, table.output
    assert "fleetctl preflight: 77 pass, 0 warn, 0 fail" in table.output  # the title still counts every check
    assert " pass " not in table.output.replace("77 pass,", "")  # no row
    assert "77 passing checks not shown (--failures)" in table.output
    checks = [Check("v0", "link", "pass", "ok"), Check("v1", "gnss", "warn", "8 satellites"),
              Check(None, "formation", "fail", "outside the geofence")]
    console = Console(width=200, record=True)
    assert _report(checks, as_json=False, console=console, failures=True) == 1
    text = console.export_text()
    assert "8 satellites" in text and "outside the geofence" in text and "│ link" not in text
    assert "1 pass, 1 warn, 1 fail" in text and "1 passing check not shown (--failures)" in text
    console = Console(width=200, record=True)
    _report(checks, as_json=True, console=console, failures=True)
    report = json.loads(console.export_text())
    assert report["ok"] is False and [c["name"] for c in report["checks"]] == ["gnss", "formation"]


def test_the_simulated_fleet_keeps_the_fleet_files_ids_and_px4_lasers():
    config = config_of(
        '[[vehicles]]\nid = "a1"\nurl = "udpin://0.0.0.0:14541"\n'
        '[[vehicles]]\nid = "a2"\nurl = "udpin://0.0.0.0:14542"\nlaser = "socket://x:1"\nuwb_node = 7\n'
    )
    a1, a2 = sim_vehicle_configs(config)
    assert (a1.id, a1.url, a1.laser, a1.uwb, a1.uwb_node) == ("a1", "sim://a1", "mavlink", "sim://uwb/a1", 1)
    assert (a2.id, a2.laser, a2.uwb_node) == ("a2", "sim://laser/a2", 7)


# --- the rules, on data ------------------------------------------------------------------------


def test_the_formation_against_the_geofence_is_a_load_time_rule_and_preflight_tells_the_room():
    config = FleetConfig(vehicles=tuple(VehicleConfig(f"v{i}", f"udpin://127.0.0.1:{14540 + i}") for i in range(4)))
    assert formation_check(config).status == "pass"
    vehicles = {"vehicles": [{"id": f"v{i}", "url": f"udpin://0.0.0.0:{14540 + i}"} for i in range(6)]}
    with pytest.raises(ConfigError, match=r"geofence_radius_m: expected more than the radius of the 6-vehicle "
                       r"formation at equilibrium \(\[swarm\] a, b, c: side 7.74 m, radius 7.74 m\); got 7.5"):
        config_from_mapping({**vehicles, "safety": {"geofence_radius_m": 7.5}}, "f.toml")  # the 6-gon's 7.74 m
    with pytest.raises(ConfigError, match=r"h_des: expected h_des \+ \[mission\] climb_tolerance_m"):
        config_from_mapping({**vehicles, "swarm": {"h_des": 40.0}}, "f.toml")
    fence = SafetyConfig(geofence_radius_m=7.5)  # the square's radius is 7.29 m: inside, with little room
    check = formation_check(replace(config, safety=fence))
    assert check.status == "warn" and check.detail == (
        "the 4-vehicle formation at equilibrium (eq. 4.10): side 10.31 m, radius 7.29 m, inside [safety] "
        "geofence_radius_m = 7.5 m; h_des 5 m below max altitude 30 m: little room inside the fence"
    )


def test_vehicle_count_rules():
    config = FleetConfig(vehicles=tuple(VehicleConfig(f"v{i}", f"udp://:{14540 + i}") for i in range(3)))
    assert vehicles_check(config, "track", ["v0", "v1", "v2"]).status == "pass"
    assert vehicles_check(config, "track", ["v0", "v2"]).detail == (
        "track needs at least 3 vehicles ([track] min_vehicles); 2 of 3 configured vehicles connected (missing: v1)"
    )
    assert vehicles_check(config, "hover", ["v0", "v2"]).status == "fail"


def test_link_budget_warns_on_a_shared_sik_link_and_fails_beyond_its_capacity():
    def fleet(urls: list[str], rate_hz: float = 20.0) -> FleetConfig:
        config = FleetConfig(vehicles=tuple(VehicleConfig(f"v{i}", u) for i, u in enumerate(urls)))
        return replace(config, mission=replace(config.mission, rate_hz=rate_hz))

    (one,) = link_budget_checks(fleet(["serial:///dev/ttyUSB0:57600"]))
    assert one.status == "pass"
    assert one.detail == (
        "v0 on /dev/ttyUSB0 (57600 baud): at 20 Hz 1 vehicle(s) need about 4.4 kB/s (1.89 up + 2.55 down each) "
        "of the ~7 kB/s a SiK-class radio carries (SENSORS.md 'Links')"
    )
    (shared,) = link_budget_checks(fleet(["serial:///dev/ttyUSB0:57600", "serial:///dev/ttyUSB0"]))
    assert shared.status == "fail"  # two need 8.9 kB/s of a SiK radio's 7
    assert shared.detail.startswith("v0, v1 on /dev/ttyUSB0 (57600 baud): at 20 Hz 2 vehicle(s) need about 8.9 kB/s")
    assert shared.detail.endswith("too much")
    (fast_shared,) = link_budget_checks(fleet(["serial:///dev/ttyUSB0:921600", "serial:///dev/ttyUSB0:921600"]))
    assert fast_shared.status == "warn"
    assert fast_shared.detail.startswith(
        "v0, v1 share /dev/ttyUSB0 (921600 baud): at 20 Hz 2 vehicle(s) need about 8.9")
    assert "do not share a channel without multipoint firmware" in fast_shared.detail
    (fast,) = link_budget_checks(fleet(["serial:///dev/ttyUSB0:57600"], rate_hz=100.0))
    assert fast.status == "fail" and "at 100 Hz" in fast.detail
    wired, net = link_budget_checks(fleet(["serial:///dev/ttyACM0:921600", "udpin://0.0.0.0:14541"]))
    assert wired.status == "pass" and "a fast serial link" in wired.detail
    assert net.detail == "v1 over UDP/TCP: no SiK budget applies"


def snapshot(params=None, **kwargs) -> VehicleSnapshot:  # noqa: ANN001
    """A healthy PX4 vehicle's snapshot; ``kwargs`` replace fields of its VehicleStatus."""
    tel = Telemetry(45.0, 7.0, 0.0, 10.0, (0.0, 0.0, 0.0), False, False, FlightMode.HOLD, 90.0, 100.0)
    values = {
        "telemetry": tel,
        "link": "udpin://0.0.0.0:14541",
        "system_id": 1,
        "autopilot": "PX4",
        "position_age_s": 0.05,
        "heartbeat_age_s": 1.0,
        "distance_sensor_age_s": 0.05,
        "health": Health(True, True, True, True, True, True, True),
        "gnss": GnssStatus(FixType.RTK_FIXED, 20),
    }
    return VehicleSnapshot("a1", VehicleStatus(**(values | kwargs)), params or {})


def test_gnss_health_and_param_profile_rules():
    pf = PreflightConfig()
    float_fix = snapshot(gnss=GnssStatus(FixType.RTK_FLOAT, 12))
    assert gnss_check(float_fix, pf).status == "warn"
    assert gnss_check(float_fix, replace(pf, min_fix="rtk_fixed")).detail == (
        "RTK float, 12 satellites; needs at least RTK fixed ([preflight] min_fix)"
    )
    assert gnss_check(snapshot(gnss=GnssStatus(FixType.FIX_2D, 12)), pf).status == "fail"
    assert (
        gnss_check(snapshot(gnss=GnssStatus(FixType.RTK_FIXED, 4)), pf).detail == "RTK fixed, 4 satellites; "
        "needs at least 6 ([preflight] min_satellites)"
    )
    assert gnss_check(snapshot(gnss=None), pf).detail == "no GPS info received"
    not_armable = snapshot(
        health=replace(snapshot().status.health, armable=False, mag_calibrated=False),
        warnings=(StatusText(Severity.CRITICAL, "Preflight Fail: Compass Sensor 0 missing", 99.0),),
    )
    assert health_check(not_armable).detail == (
        "magnetometer not calibrated; not armable; PX4 says: Preflight Fail: Compass Sensor 0 missing"
    )
    params = {
        "COM_OF_LOSS_T": 0.1,
        "COM_OBL_RC_ACT": 4,
        "NAV_DLL_ACT": 0,
        "COM_RC_IN_MODE": "get parameter COM_RC_IN_MODE: TIMEOUT",
    }
    checks = param_checks(snapshot(params=params), pf)
    assert [(c.name, c.status) for c in checks] == [
        ("param COM_OF_LOSS_T", "fail"),
        ("param COM_OBL_RC_ACT", "pass"),
        ("param NAV_DLL_ACT", "pass"),
        ("param COM_RC_IN_MODE", "fail"),
    ]
    assert checks[0].detail.endswith("setpoint jitter would trip the failsafe")
    assert checks[3].detail == "cannot read COM_RC_IN_MODE: get parameter COM_RC_IN_MODE: TIMEOUT"
    unchecked = param_checks(snapshot(params=params), replace(pf, com_rc_in_mode=()))
    assert [c.name for c in unchecked] == ["param COM_OF_LOSS_T", "param COM_OBL_RC_ACT", "param NAV_DLL_ACT"]
    assert math.isclose(pf.com_of_loss_t_max_s, 1.0)


def test_exit_code_and_json_shape():
    checks = [Check("v0", "battery", "warn", "30%"), Check(None, "vehicles", "pass", "4 of 4")]
    assert preflight_exit_code(checks) == 0
    assert checks_json(checks) == {
        "ok": True,
        "checks": [
            {"vehicle": "v0", "name": "battery", "status": "warn", "detail": "30%"},
            {"vehicle": None, "name": "vehicles", "status": "pass", "detail": "4 of 4"},
        ],
    }
    assert preflight_exit_code([*checks, Check("v1", "link", "fail", "gone")]) == 1
    assert preflight_exit_code([]) == 0


# --- PX4's real failsafe behaviour, and the airframe checks ---------------------------

NO_RC = (0x2F, 0x2F, 0x2F)  # SYS_STATUS: gyro, accel, mag, baro, GPS present, enabled, healthy; no RC receiver
WITH_RC = tuple(bits | 0x10000 for bits in NO_RC)  # a live RC receiver or MAVLink joystick
STOCK_SITL = {"COM_OF_LOSS_T": 1.0, "COM_OBL_RC_ACT": 0, "NAV_DLL_ACT": 0, "COM_RC_IN_MODE": 1}


def test_offboard_loss_to_a_pilot_mode_fails_without_a_pilot_on_the_sticks():
    pf = PreflightConfig()

    def rc_act(value: int, sensors=NO_RC, rc_mode: int = 1, profile=pf) -> Check:  # noqa: ANN001
        params = STOCK_SITL | {"COM_OBL_RC_ACT": value, "COM_RC_IN_MODE": rc_mode}
        (check,) = [c for c in param_checks(snapshot(params=params, sensors=sensors), profile) if "OBL" in c.name]
        return check

    for value, mode in ((0, "Position"), (1, "Altitude"), (2, "Stabilized")):
        check = rc_act(value)  # stock PX4 SITL: COM_RC_IN_MODE 1, no RC
        assert check.status == "fail", check
        assert f"PX4 switches to {mode} mode, which needs a pilot on the sticks" in check.detail
        assert "COM_RC_IN_MODE = 1: an RC radio is ignored, and no RC or joystick input seen" in check.detail
    assert "SYS_STATUS RC receiver: not reported" in rc_act(0, sensors=None, rc_mode=3).detail
    assert rc_act(0, sensors=WITH_RC, rc_mode=4).detail.count("COM_RC_IN_MODE = 4: PX4 ignores every stick input")
    assert rc_act(0, sensors=WITH_RC, rc_mode=4).status == "fail"
    # even where the profile lists it: without a pilot, Position mode is a blind descent
    assert rc_act(0, profile=replace(pf, com_obl_rc_act=(0, 4))).status == "fail"
    with_pilot = rc_act(0, sensors=WITH_RC, rc_mode=3)
    assert with_pilot.status == "warn" and "every vehicle needs its pilot on the sticks at once" in with_pilot.detail
    listed = rc_act(0, sensors=WITH_RC, rc_mode=3, profile=replace(pf, com_obl_rc_act=(0, 4)))
    assert listed.status == "pass" and listed.detail.endswith("stick input is live (SYS_STATUS: RC receiver healthy)")
    assert rc_act(4).status == "pass" and rc_act(5).status == "pass" and rc_act(3).status == "fail"


def test_com_rc_in_mode_1_passes_the_default_profile_and_an_empty_list_is_unchecked():
    pf = PreflightConfig()
    assert 1 in pf.com_rc_in_mode
    checks = {c.name: c for c in param_checks(snapshot(params=STOCK_SITL | {"COM_OBL_RC_ACT": 4}), pf)}
    assert [c.status for c in checks.values()] == ["pass"] * 4
    assert checks["param COM_RC_IN_MODE"].detail == (
        "COM_RC_IN_MODE = 1 Joystick only, expected any of 0-4 ([preflight] com_rc_in_mode)"
    )
    strict = param_checks(snapshot(params=STOCK_SITL | {"COM_OBL_RC_ACT": 4}), replace(pf, com_rc_in_mode=(0, 3)))
    assert strict[3].status == "fail" and strict[3].detail.startswith("COM_RC_IN_MODE = 1 Joystick only, expected 0")


def shaking(*levels_and_clips: tuple[float, tuple[int, int, int]]) -> VehicleSnapshot:
    heard = tuple(Vibration(0.0, 0.01, level, clips) for level, clips in levels_and_clips)
    return replace(snapshot(sensors=NO_RC), vibrations=heard)


def test_vibration_thresholds_are_flight_reviews_and_clipping_on_the_ground_fails():
    pf = PreflightConfig()
    assert (pf.vibration_warn_m_s2, pf.vibration_max_m_s2) == (4.905, 9.81)  # 0.5 g, 1 g
    quiet = vibration_check(shaking((0.3, (0, 0, 0)), (0.4, (0, 0, 0))), pf)
    assert quiet.status == "pass" and quiet.detail.startswith(
        "accelerometer 0.40 m/s^2, gyro 0.010 rad/s at most; clipping 0/0/0 since boot; warn above 4.905, "
        "fail above 9.81"
    )
    assert vibration_check(shaking((6.0, (0, 0, 0))), pf).status == "warn"
    assert vibration_check(shaking((0.3, (0, 0, 0)), (12.0, (0, 0, 0))), pf).status == "fail"
    rising = vibration_check(shaking((0.3, (2, 0, 0)), (0.3, (5, 0, 1))), pf)
    assert rising.status == "fail"
    assert "clipped while listening (accelerometer 0 3 times, accelerometer 2 1 times)" in rising.detail
    before = vibration_check(shaking((0.3, (7, 0, 0)), (0.3, (7, 0, 0))), pf)
    assert before.status == "warn"
    assert "clipped since boot (a hard landing, a knock?), not while listening" in before.detail
    silent = vibration_check(snapshot(), pf)
    assert silent.status == "warn" and silent.detail.startswith("no VIBRATION message heard while listening")
    latest = snapshot(vibration=Vibration(0.0, 0.01, 0.2, (0, 0, 0)))  # a status alone, nothing collected
    assert vibration_check(latest, pf).status == "pass"


def test_heading_needs_a_healthy_magnetometer_and_a_heading():
    assert heading_check(snapshot(sensors=NO_RC)).detail == "magnetometer healthy (SYS_STATUS), heading 10.0 deg"
    sick = heading_check(snapshot(sensors=(0x2F, 0x2F, 0x2F & ~0x4)))
    assert (sick.status, sick.detail) == ("fail", "magnetometer unhealthy (SYS_STATUS)")
    absent = heading_check(snapshot(sensors=(0x2B, 0x2B, 0x2B)))
    assert absent.status == "warn" and "no healthy magnetometer (SYS_STATUS: absent)" in absent.detail
    assert heading_check(snapshot()).status == "warn"  # no SYS_STATUS at all
    nan_heading = replace(snapshot().telemetry, heading_deg=math.nan)
    assert heading_check(snapshot(sensors=NO_RC, telemetry=nan_heading)).status == "fail"
    texts = (StatusText(Severity.CRITICAL, "Preflight Fail: heading estimate not stable", 99.0),)
    said = heading_check(snapshot(sensors=NO_RC, warnings=texts))
    assert said.status == "warn" and said.detail.endswith("PX4 says: Preflight Fail: heading estimate not stable")


def test_remote_id_fails_only_where_the_vehicle_requires_it():
    def rid(odid, remote_id=None, armable: bool = True, texts=()):  # noqa: ANN001, ANN202
        health = replace(snapshot().status.health, armable=armable)
        params = {} if odid is None else {"COM_ARM_ODID": odid}
        return remote_id_check(snapshot(params=params, remote_id=remote_id, health=health, warnings=texts))

    broken = (1, "Operator ID not set")
    assert rid(2, broken).status == "fail"
    assert rid(2, broken).detail == (
        "COM_ARM_ODID = 2 Required: PX4 requires a working Remote ID; "
        "the Remote ID transmitter reports not ready to arm (Operator ID not set)"
    )
    assert rid(2, armable=False).detail.endswith("no transmitter heard and not armable")
    missing = (StatusText(Severity.CRITICAL, "Preflight Fail: Open Drone ID system missing", 99.0),)
    assert rid(4, texts=missing).status == "fail"
    assert "PX4 says: Preflight Fail: Open Drone ID system missing" in rid(4, texts=missing).detail
    assert rid(2).status == "pass" and "PX4's pre-arm checks (its Remote ID check among them) pass" in rid(2).detail
    assert rid(2, (0, "")).detail == "the Remote ID transmitter reports ready to arm; COM_ARM_ODID = 2 Required"
    assert rid(0, broken).status == "warn"
    assert rid(0, broken).detail.endswith("(COM_ARM_ODID = 0 Disabled: not required)")
    assert rid(1).status == "warn"
    assert rid(0).detail == (
        "skipped: the vehicle reports no Remote ID and does not require one (COM_ARM_ODID = 0 Disabled)"
    )
    unread = rid("get parameter COM_ARM_ODID: TIMEOUT")
    assert unread.status == "pass" and "COM_ARM_ODID unreadable: get parameter COM_ARM_ODID: TIMEOUT" in unread.detail


async def test_a_vehicle_not_armable_for_a_moment_is_waited_out_up_to_settle_s(emulator):
    """PX4's EKF2 checks flap "not armable" for a few seconds now and then (seen on PX4 SITL right
    after a landing): preflight waits up to ``[preflight] settle_s`` for them, saying so, then judges."""
    late = StartupModel(settle_s=7.0, first_arm_denied=False, position_s=0.3)  # armable 7 s after start
    waited, impatient = emulator(2, autopilot=HOLD, startup=late), emulator(2, autopilot=HOLD, startup=late)
    notes: list[str] = []
    patient = replace(LISTEN, settle_s=15.0)
    (checks, _), (hasty, _) = await asyncio.gather(
        preflight_fleet(
            config_of(emulated_fleet_toml(2, waited.base_port)),
            "hover",
            time.monotonic,
            preflight=patient,
            sensor_options=READERS,
            timeout_s=10,
            on_settle=notes.append,
        ),
        preflight_fleet(
            config_of(emulated_fleet_toml(2, impatient.base_port)),
            "hover",
            time.monotonic,
            preflight=replace(LISTEN, settle_s=0.0),
            sensor_options=READERS,
            timeout_s=10,
        ),
    )
    assert [by(checks, f"v{i}", "health").detail for i in range(2)] == ["sensors calibrated, armable"] * 2
    assert len(notes) == 1 and notes[0].startswith("waiting up to 15 s for v0 (") and "armable" in notes[0], notes
    assert [by(hasty, f"v{i}", "health").status for i in range(2)] == ["fail", "fail"]
    assert by(hasty, "v0", "health").detail.startswith("not armable"), problems(hasty)


# --- a vehicle already flying: someone else's (one controller per fleet) -------------------------


def test_a_vehicle_armed_in_the_air_or_in_offboard_fails_unless_taken_over():
    def flying(armed: bool, in_air: bool, mode: FlightMode) -> VehicleSnapshot:
        tel = Telemetry(45.0, 7.0, 5.0, 10.0, (0.0, 0.0, 0.0), armed, in_air, mode, 90.0, 100.0)
        return replace(snapshot(), id="px4-2", status=replace(snapshot().status, telemetry=tel))

    busy = flying(True, True, FlightMode.OFFBOARD)
    assert at_rest_check(busy) == Check(
        "px4-2", "at rest", "fail",
        "px4-2 is armed and in the air in Offboard: another ground station may be flying it "
        "(--take-over to fly it all the same)",
    )
    assert at_rest_check(busy, take_over=True) == Check(
        "px4-2", "at rest", "warn", "px4-2 is armed and in the air in Offboard: taking it over (--take-over)"
    )
    assert at_rest_check(flying(True, False, FlightMode.HOLD)).detail.startswith("px4-2 is armed in Hold: another")
    assert at_rest_check(flying(False, False, FlightMode.OFFBOARD)).detail.startswith("px4-2 is in Offboard: another")
    assert at_rest_check(flying(False, True, FlightMode.OTHER)).detail.startswith(
        "px4-2 is in the air in a mode fleetctl does not fly: another"
    )
    assert at_rest_check(snapshot()) == Check("a1", "at rest", "pass", "disarmed, on the ground, in Hold")


async def test_an_emulated_vehicle_found_armed_in_the_air_fails_preflight_or_warns_with_take_over(emulator):
    """Over real MAVLink: the emulated PX4 v1 boots armed and hovering 5 m up in Hold, as if another
    ground station had flown it there; v0 is on the ground."""
    emu = emulator(2, autopilot=HOLD, faults={1: VehicleFaults(start_in_air_m=5.0)})
    config = config_of(emulated_fleet_toml(2, emu.base_port))
    refused, links = await preflight(config, "hover", keep=True)
    taken, _ = await preflight(config, "hover", take_over=True)
    assert links is None, "a fleet with a vehicle in the air was handed over to fly"
    assert by(refused, "v1", "at rest").detail == (
        "v1 is armed and in the air in Hold: another ground station may be flying it "
        "(--take-over to fly it all the same)"
    )
    assert by(refused, "v1", "at rest").status == "fail"
    assert by(refused, "v0", "at rest").status == "pass"
    taken_over = "v1 is armed and in the air in Hold: taking it over (--take-over)"
    assert by(taken, "v1", "at rest") == Check("v1", "at rest", "warn", taken_over)

    def failed(vid: str) -> list[str]:
        return [name for v, name in statuses(taken, "fail") if v == vid]

    assert failed("v1") == failed("v0"), problems(taken)  # in the air, it fails nothing the grounded one passes


async def test_a_simulated_vehicle_found_flying_fails_preflight_on_the_simulator_backend():
    config = FleetConfig()
    fleet = build_sim_fleet(config, "hover", "square", 1)
    world, ap = fleet.world, fleet.world.autopilots[2]
    world.pos_ned_m[2, 2] = -4.0  # someone flew v2 up and left it in Offboard
    ap.arm(world.t_s, world.pos_ned_m[2].copy())
    ap.mode = FlightMode.OFFBOARD
    ap.set_setpoint(world.t_s, (0.0, 0.0, 0.0), 0.0)
    checked = replace(config, vehicles=sim_vehicle_configs(config))
    await asyncio.gather(*(v.connect(1.0) for v in fleet.vehicles))
    try:
        checks = await run_preflight(
            checked, fleet.vehicles, fleet.sensors, "hover", clock=fleet.clock, preflight=LISTEN
        )
    finally:
        await asyncio.gather(*(v.close() for v in fleet.vehicles))
    assert [c.vehicle for c in checks if c.name == "at rest" and c.status == "fail"] == ["v2"], problems(checks)
    assert by(checks, "v2", "at rest").detail.startswith("v2 is armed and in the air in "), problems(checks)


def test_take_over_is_for_real_vehicles_and_preflight_takes_it(tmp_path):
    runner = CliRunner()
    flown = runner.invoke(app, ["hover", "--sim", "--take-over", "--log", str(tmp_path / "f.jsonl")])
    assert flown.exit_code == 2
    assert "--take-over is for real vehicles: the simulator's are never flown by anyone else" in flown.output
    checked = runner.invoke(app, ["preflight", "--sim", "--take-over", "--json"])
    assert checked.exit_code == 0, checked.output
    rest = [c for c in json.loads(checked.output)["checks"] if c["name"] == "at rest"]
    assert [c["status"] for c in rest] == ["pass"] * 4
