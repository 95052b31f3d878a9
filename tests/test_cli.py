"""The command line as a user meets it: exit codes and one-line errors."""

import json

import pytest
from typer.testing import CliRunner

from fleetctl.cli import app
from tests.shared_flights import SHARED_FLIGHTS, TRACK


def run(*args):
    return CliRunner().invoke(app, list(args), prog_name="fleetctl")


@pytest.mark.parametrize(
    "args, message",
    [
        (["track", "--sim", "--scenario", "hover"], "--scenario hover has no reference body to track"),
        (["track", "--sim", "--scenario", "spiral"], "Invalid value for '--scenario'"),
        (["hover", "--sim", "--start", "nowhere"], "Invalid value for '--start'"),
        (["hover", "--sim", "--duration", "-3"], "Invalid value for '--duration'"),
        (["goto", "45.0628", "--sim"], "Missing argument 'lon'"),
        (["goto", "95", "7", "--sim"], "Invalid value for 'lat': expected a latitude in -90..90 degrees, got 95.0"),
        (["goto", "46", "8", "--sim"], "outside the geofence radius of 200 m"),
        (["hover", "--sim", "--bogus"], "No such option: --bogus"),
        (["hover"], "built-in defaults: no [[vehicles]] to fly; give a fleet file with --config, or use --sim"),
    ],
)
def test_bad_arguments_give_one_clear_line_and_exit_code_2(args, message):
    result = run(*args)
    assert result.exit_code == 2
    lines = [line for line in result.output.splitlines() if line.strip()]
    assert len(lines) == 1, result.output
    assert lines[0].startswith("fleetctl: error: ")
    assert message in lines[0]
    assert "Traceback" not in result.output


def test_bad_config_gives_one_line_and_exit_code_2(tmp_path):
    path = tmp_path / "fleet.toml"
    path.write_text("[yaw]\nrho = -1\n")
    result = run("hover", "--sim", "--config", str(path))
    assert result.exit_code == 2
    assert result.output.strip() == f"fleetctl: error: {path}: [yaw] rho: expected a number >= 0, got -1.0"


def test_track_needs_three_vehicles(tmp_path):
    path = tmp_path / "two.toml"
    path.write_text("[sim]\nvehicles = 2\n")
    result = run("track", "--sim", "--config", str(path))
    assert result.exit_code == 2
    assert "track needs at least 3 vehicles, the fleet has 2" in result.output


def test_an_existing_log_is_never_overwritten(tmp_path):
    path = tmp_path / "f.jsonl"
    path.write_text("precious\n")
    result = run("hover", "--sim", "--duration", "1", "--log", str(path))
    assert result.exit_code == 2 and "already exists" in result.output
    assert path.read_text() == "precious\n"


def test_an_existing_log_is_refused_before_connecting_to_real_vehicles(tmp_path):
    path = tmp_path / "f.jsonl"
    path.write_text("precious\n")
    fleet = tmp_path / "fleet.toml"  # nobody sends there: connecting would wait out the timeout
    fleet.write_text('[mission]\nconnect_timeout_s = 2\n\n[[vehicles]]\nid = "a"\nurl = "udpin://127.0.0.1:9"\n')
    result = run("hover", "-c", str(fleet), "--yes", "--log", str(path))
    assert result.exit_code == 2
    assert result.output.strip() == f"fleetctl: error: {path}: the flight log already exists; choose another --log"
    assert path.read_text() == "precious\n"


def test_a_flight_prints_its_summary_and_log_path(tmp_path):
    path = tmp_path / "f.jsonl"
    result = run("hover", "--sim", "--duration", "20", "--log", str(path), "--end-action", "hold")
    assert result.exit_code == 0, result.output
    assert "equilibrium side / diagonal" in result.output and "10.314 m / 14.586 m" in result.output
    assert f"flight log: {path}" in result.output
    header = json.loads(path.read_text().splitlines()[0])
    assert header["config"]["mission"]["end_action"] == "hold" and header["sim"]["start"] == "square"


def test_python_dash_m_runs_the_cli():
    import subprocess
    import sys

    out = subprocess.run([sys.executable, "-m", "fleetctl", "version"], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "0.1.0"


def test_version_is_an_option_too():
    """Finding 7: ``fleetctl --version`` was an error."""
    result = run("--version")
    assert result.exit_code == 0 and result.output.strip() == "0.1.0"


@pytest.mark.parametrize(
    ("command", "shown"),
    [
        ("hover", ["[default: (60; goto: 600, a limit)]", "[default: (flights/<UTC time>-<mode>.jsonl)]",
                   "[default: (the fleet file's, land)]", "[default: (the built-in defaults)]", "[default: square]"]),
        ("report", ["[default: (<log>-report/)]", "[default: png]", "[default: 200]"]),
        ("preflight", ["[default: (line for track, else hover)]", "[default: hover]"]),
        ("emulate", ["[default: 4]", "[default: 14540]", "[default: 7001]"]),
    ],
)
def test_help_shows_every_default_and_no_bool_type_on_flags(command, shown):
    """Finding 7: ``after the climb .`` where the default should be (rich read it as markup), flags as ``<bool>``."""
    result = run(command, "--help")
    assert result.exit_code == 0
    flat = " ".join(result.output.replace("│", " ").split())  # the panel's cells, wrapped lines joined
    for text in shown:
        assert text in flat, (text, result.output)
    assert "<bool>" not in result.output and " ." not in flat


def test_the_root_help_has_no_bool_type_and_offers_completion():
    result = run("--help")
    assert result.exit_code == 0
    assert "<bool>" not in result.output
    assert "--version" in result.output and "--install-completion" in result.output and "config" in result.output


def test_sensors_without_vehicles_is_a_clear_error():
    """Finding 7: ``fleetctl sensors`` with no fleet file printed an empty table and exit 0."""
    result = run("sensors", "--once")
    assert result.exit_code == 2
    lines = [line for line in result.output.splitlines() if line.strip()]
    assert lines == ["fleetctl: error: built-in defaults: no [[vehicles]], so no laser or UWB module to read; give a "
                     "fleet file with --config (`fleetctl emulate --write-config F` writes one to rehearse with)"]


@SHARED_FLIGHTS
def test_report_output_that_is_not_a_terminal_is_not_wrapped(fly, tmp_path):
    """Finding 7: output to a pipe or a file wrapped at 80 (or 120) columns, mid-sentence."""
    log = fly(*TRACK["circle"])
    result = run("report", str(log.path), "--out", str(tmp_path))
    assert result.exit_code == 0, result.output
    first = result.output.splitlines()[0]
    assert first.startswith(str(log.path)) and first.endswith(f"; {len(log.ticks)} ticks")
    for event in log.events:
        assert any(f"│ {event['text']}" in line for line in result.output.splitlines()), event["text"]
