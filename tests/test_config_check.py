"""One validation at load: the rules across sections, the URL forms,
and ``fleetctl config check`` on every shipped fleet file and on one with each broken rule."""

import json
import tomllib
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

from fleetctl.cli import app
from fleetctl.config import ConfigError, config_from_mapping, load_config
from fleetctl.control.swarm import equilibrium_polygon_distances
from fleetctl.formation_geometry import polygon_equilibrium_m as formation_geometry_m

CONFIGS = sorted((Path(__file__).parent.parent / "configs").glob("*.toml"))
VEHICLE = '[[vehicles]]\nid = "a1"\nurl = "udpin://0.0.0.0:14541"\n'


def run(*args):
    return CliRunner().invoke(app, list(args), prog_name="fleetctl")


def one_line(result):
    lines = [line for line in result.output.splitlines() if line.strip()]
    assert len(lines) == 1, result.output
    return lines[0]


# the rule broken, the key it is reported on, and what the message says of the rule
CROSS_FIELD = [
    ("[swarm]\nh_des = 40\n", "[swarm] h_des: expected h_des + [mission] climb_tolerance_m (0.3 m) below [safety] "
     "max_altitude_m (30 m)"),
    ("[safety]\nmax_altitude_m = 5.2\n", "[swarm] h_des: expected h_des + [mission] climb_tolerance_m"),
    ("[safety]\ngeofence_radius_m = 7\n", "[safety] geofence_radius_m: expected more than the radius of the "
     "4-vehicle formation at equilibrium ([swarm] a, b, c: side 10.31 m, radius 7.29 m); got 7"),
    ("[sim]\nvehicles = 7\n[safety]\ngeofence_radius_m = 7.5\n", "radius of the 7-vehicle formation"),
    ("[safety]\nmin_separation_m = 10.5\n", "[swarm] law: the potential (a = 0.1, b = 1.5, c = 50) packs 4 "
     "vehicles to 10.31 m (the 4-gon at equilibrium, eq. 4.10), below [safety] min_separation_m = 10.5 m"),
    ("[safety]\nseparation_floor_m = 2.5\n", "[safety] separation_floor_m: expected < min_separation_m"),
    ("[safety]\nwatchdog_timeout_s = 0.04\n", "[safety] watchdog_timeout_s: expected > one control period "
     "(1 / [mission] rate_hz = 0.05 s)"),
    ("[yaw]\nv_th = 5\n", "[yaw] v_th: expected < [track] v_max (5 m/s)"),
    ("[mission]\nclimb_tolerance_m = 5\n", "[mission] climb_tolerance_m: expected < [swarm] h_des (5 m)"),
]


@pytest.mark.parametrize(("text", "message"), CROSS_FIELD)
def test_a_rule_across_sections_is_refused_at_load_naming_the_file_the_key_and_the_rule(tmp_path, text, message):
    path = tmp_path / "fleet.toml"
    path.write_text(text)
    with pytest.raises(ConfigError) as err:
        load_config(path)
    assert str(err.value).startswith(f"{path}: ") and message in str(err.value) and "\n" not in str(err.value)


def test_an_altitude_above_the_ceiling_is_refused_before_anything_flies(tmp_path):
    """Finding 1: h_des = 40 m with max_altitude_m = 30 m armed, climbed to 40 m, and was held there."""
    path, log = tmp_path / "high.toml", tmp_path / "f.jsonl"
    path.write_text("[swarm]\nh_des = 40\n")
    logged = ["--log", str(log)]
    for command in (["hover", "--sim", *logged], ["track", "--sim", *logged], ["preflight", "--sim"], ["sensors"]):
        result = run(*command, "--config", str(path))
        assert result.exit_code == 2, (command, result.output)
        assert one_line(result) == (f"fleetctl: error: {path}: [swarm] h_des: expected h_des + [mission] "
                                    "climb_tolerance_m (0.3 m) below [safety] max_altitude_m (30 m), or the climb "
                                    "flies into the geofence's ceiling; got 40")
    assert not log.exists()


@pytest.mark.parametrize("n", range(2, 13))
@pytest.mark.parametrize(("a", "b", "c"), [(0.1, 1.5, 50.0), (0.3, 1.0, 20.0), (0.01, 5.0, 200.0)])
def test_the_loaders_formation_is_the_laws_equilibrium(n, a, b, c):
    side, radius = formation_geometry_m(n, a, b, c)
    assert side == pytest.approx(float(equilibrium_polygon_distances(n, a, b, c)[0]), abs=1e-9)
    assert radius == pytest.approx(side / (2 * np.sin(np.pi / n)), abs=1e-12)


def test_table_5_1_gives_the_square_of_eq_4_10():
    assert formation_geometry_m(4, 0.1, 1.5, 50.0)[0] == pytest.approx(10.314, abs=5e-4)
    assert formation_geometry_m(1, 0.1, 1.5, 50.0) == (0.0, 0.0)


BAD_URLS = [
    ('url = "udp:/127.0.0.1:14540"', "url: expected a MAVSDK connection URL (udpin://HOST:PORT, udpout://HOST:PORT, "
     "tcpin://HOST:PORT, tcpout://HOST:PORT or serial://PATH:BAUD), got 'udp:/127.0.0.1:14540'"),
    ('url = "udp://:14540"', "url: udp:// is deprecated in MAVSDK"),
    ('url = "udpin://:14540"', "url: 'udpin://:14540': udpin needs the interface to listen on"),
    ('url = "udpin://0.0.0.0:70000"', "url: 'udpin://0.0.0.0:70000': the port '70000' is not a number in 1..65535"),
    ('url = "udpout://0.0.0.0:14550"', "udpout needs the address to send to"),
    ('url = "tcpout://10.0.0.2"', "url: expected tcpout://HOST:PORT, got 'tcpout://10.0.0.2'"),
    ('url = "serial://ttyUSB0:57600"', "the serial device must be a path starting with /"),
    ('url = "serial:///dev/ttyUSB0:fast"', "the baud rate 'fast' is not a number"),
    ('url = "udpin://0.0.0.0:14541"\nlaser = "sokcet:/127.0.0.1:7001"', "laser: expected a device path (/dev/ttyUSB0, "
     "COM3) or a pyserial URL (socket://HOST:PORT, rfc2217://HOST:PORT, loop://, spy://PORT, hwgrep://REGEXP, "
     "alt://PORT?class=NAME, cp2110://BUS:DEV:IF) or mavlink, got 'sokcet:/127.0.0.1:7001'"),
    ('url = "udpin://0.0.0.0:14541"\nlaser = "sokcet://127.0.0.1:7001"', "laser: 'sokcet://127.0.0.1:7001': pyserial "
     "has no 'sokcet' URLs"),
    ('url = "udpin://0.0.0.0:14541"\nuwb = "socket://127.0.0.1"', "uwb: 'socket://127.0.0.1': expected HOST:PORT"),
    ('url = "udpin://0.0.0.0:14541"\nuwb = "mavlink"', "uwb: expected a device path"),
    ('url = "udpin://0.0.0.0:14541"\nuwb = "ttyUSB1"', "uwb: expected a device path"),
    ('url = "udpin://0.0.0.0:14541"\nlaser = "loop://x"', "loop:// takes only options"),
    ('url = "udpin://0.0.0.0:14541"\nlaser = "hwgrep://USB["', "the regular expression 'USB[' does not compile"),
    ('url = "udpin://0.0.0.0:14541"\nlaser = "alt:///dev/ttyS0"', "alt:// needs ?class=NAME"),
]


@pytest.mark.parametrize(("line", "message"), BAD_URLS)
def test_a_url_of_a_form_mavsdk_or_pyserial_refuses_is_refused_naming_the_key(tmp_path, line, message):
    """Finding 3: these loaded; preflight then failed on them with pyserial's or MAVSDK's own words."""
    path = tmp_path / "fleet.toml"
    path.write_text(f'[[vehicles]]\nid = "a1"\n{line}\n')
    result = run("config", "check", str(path))
    assert result.exit_code == 2
    assert one_line(result).startswith(f"fleetctl: error: {path}: [[vehicles]] #1 (a1): ")
    assert message in one_line(result)


@pytest.mark.parametrize("url", ["udpin://0.0.0.0:14540", "udpin://192.168.1.42:14540", "udpout://10.0.0.2:14550",
                                 "tcpin://:5760", "tcpin://0.0.0.0:5760", "tcpout://10.0.0.2:5760",
                                 "serial:///dev/ttyACM0:921600", "serial_flowcontrol:///dev/ttyUSB0:57600",
                                 "serial://COM3:57600"])
def test_every_mavsdk_form_loads(url):
    assert config_from_mapping({"vehicles": [{"id": "a", "url": url}]}, "t").vehicles[0].url == url


@pytest.mark.parametrize("port", ["", "mavlink", "/dev/ttyUSB0", "/dev/serial/by-id/usb-Terabee", "COM7",
                                  "socket://127.0.0.1:7001", "socket://[::1]:7001", "socket://evo.local:4000",
                                  "rfc2217://10.0.0.5:4001?timeout=5", "loop://", "loop://?logging=debug",
                                  "spy:///dev/ttyUSB0?file=trace.txt&color", "hwgrep://0403:6001&n=1",
                                  "alt:///dev/ttyS0?class=PosixPollSerial", "cp2110://0001:0004:00"])
def test_every_pyserial_form_loads_for_a_laser(port):
    config = config_from_mapping({"vehicles": [{"id": "a", "url": "udpin://0.0.0.0:1", "laser": port}]}, "t")
    assert config.vehicles[0].laser == port


@pytest.mark.parametrize("path", CONFIGS, ids=[p.name for p in CONFIGS])
def test_config_check_passes_every_shipped_fleet_file_and_prints_it_whole(path, tmp_path):
    result = run("config", "check", str(path))
    assert result.exit_code == 0, result.output
    first, _, body = result.output.partition("\n")
    config = load_config(path)
    side = expected_side(config)
    assert first.startswith(f"# {path}: valid. {len(config.vehicle_ids)} vehicles")
    assert f"{config.swarm.law} formation side {side:.2f} m" in first
    again = tmp_path / "resolved.toml"
    again.write_text(body)
    resolved, original = load_config(again), load_config(path)
    assert resolved.as_dict() == original.as_dict()  # every key, the defaults filled in
    assert set(tomllib.loads(body)) >= {"mission", "swarm", "safety", "sim", "preflight"}


@pytest.mark.parametrize("path", CONFIGS, ids=[p.name for p in CONFIGS])
def test_config_check_json_is_the_configuration_and_what_follows_from_it(path):
    result = run("config", "check", str(path), "--json")
    assert result.exit_code == 0, result.output
    out = json.loads(result.output)
    assert out["valid"] is True and out["file"] == str(path)
    assert out["config"] == json.loads(json.dumps(load_config(path).as_dict()))
    config = load_config(path)
    assert out["derived"]["formation_side_m"] == pytest.approx(expected_side(config), abs=5e-4)
    assert out["derived"]["control_period_s"] == 1 / config.mission.rate_hz
    assert out["derived"]["vehicles"] == list(config.vehicle_ids) and out["derived"]["law"] == config.swarm.law
    if config.swarm.law == "potential" and len(config.vehicle_ids) == 4:
        assert (out["derived"]["formation_side_m"], out["derived"]["formation_radius_m"]) == (10.314, 7.293)


def expected_side(config):
    """The formation's nearest-neighbour distance, from the laws' own equilibrium (or the lattice's spacing)."""
    sw, n = config.swarm, len(config.vehicle_ids)
    return sw.spacing_m if sw.law == "lattice" else float(equilibrium_polygon_distances(n, sw.a, sw.b, sw.c)[0])


@pytest.mark.parametrize(("text", "message"), CROSS_FIELD)
def test_config_check_refuses_a_file_with_each_cross_field_error(tmp_path, text, message):
    path = tmp_path / "fleet.toml"
    path.write_text(text)
    result = run("config", "check", str(path))
    assert result.exit_code == 2 and one_line(result).startswith(f"fleetctl: error: {path}: ")
    assert message in one_line(result)
    as_json = run("config", "check", str(path), "--json")
    assert as_json.exit_code == 2
    out = json.loads(as_json.output)
    assert out["valid"] is False and message in out["error"]


def test_config_check_of_a_file_with_vehicles_lists_them(tmp_path):
    path = tmp_path / "fleet.toml"
    path.write_text(VEHICLE + '[[vehicles]]\nid = "a2"\nurl = "udpin://0.0.0.0:14542"\nlaser = "/dev/ttyUSB0"\n')
    result = run("config", "check", str(path))
    assert result.exit_code == 0
    assert "2 vehicles from [[vehicles]] (a1, a2)" in result.output
    assert result.output.count("[[vehicles]]\n") == 2 and 'laser = "/dev/ttyUSB0"' in result.output


def test_config_check_of_a_missing_file_is_one_line():
    result = run("config", "check", "/nonexistent/fleet.toml")
    assert result.exit_code == 2
    assert one_line(result) == "fleetctl: error: /nonexistent/fleet.toml: no such file"

