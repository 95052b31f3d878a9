"""``fleetctl goto`` with negative coordinates, as a user types them (no ``--``)."""

import pytest
from typer.testing import CliRunner

from fleetctl.cli import app
from fleetctl.flightlog import read_flight_log


@pytest.mark.parametrize(
    "origin, goal",
    [
        (("-33.8600", "151.2100"), ("-33.8599", "151.2101")),  # Sydney: a negative latitude, 14 m away
        (("45.4671160", "-73.7578370"), ("45.467206", "-73.757737")),  # SIH's home: a negative longitude, 13 m
    ],
)
def test_goto_takes_negative_coordinates_without_a_double_dash(tmp_path, origin, goal):
    fleet = tmp_path / "fleet.toml"
    fleet.write_text(f"[sim]\norigin_lat = {origin[0]}\norigin_lon = {origin[1]}\n")
    log = tmp_path / "goto.jsonl"
    result = CliRunner().invoke(app, ["goto", *goal, "--sim", "-c", str(fleet), "--log", str(log)])
    assert result.exit_code == 0, result.output
    flight = read_flight_log(log)
    assert flight.header["goal"] == {"lat": float(goal[0]), "lon": float(goal[1])}
    assert any(e["text"].startswith("mission ended (arrived)") for e in flight.events)


def test_an_unknown_option_after_the_point_is_still_refused():
    result = CliRunner().invoke(app, ["goto", "45.0632", "7.6625", "--sim", "--bogus"], prog_name="fleetctl")
    assert result.exit_code == 2
    assert "--bogus" in result.output
