"""A simulated flight's preflight (``fleetctl/preflight/sim_flight.py``): a fleet that cannot be flown
where the simulator puts it is refused before arming, its failing check named once, as a real
flight's; a normal fleet flies with ``preflight = "passed"`` in its log; ``--skip-preflight`` skips."""

import json

from typer.testing import CliRunner

from fleetctl.cli import app
from fleetctl.config import default_config
from fleetctl.control.goal import Goal, Mode
from fleetctl.drivers.sim import build_sim_fleet
from fleetctl.flightlog import read_flight_log
from fleetctl.preflight.sim_flight import sim_flight_checks


def run(*args):
    return CliRunner().invoke(app, [str(a) for a in args], prog_name="fleetctl")


def test_200_vehicles_on_the_square_start_are_refused_before_arming(tmp_path):
    fleet = tmp_path / "many.toml"  # the lattice fits the 200 m fence; the start's 10 m-sided polygon does not
    fleet.write_text('[sim]\nvehicles = 200\n\n[swarm]\nlaw = "lattice"\n')
    log = tmp_path / "many.jsonl"
    result = run("hover", "--sim", "-c", fleet, "--log", log, "--json")
    assert result.exit_code == 1
    out = json.loads(result.stdout)
    assert (out["end_reason"], out["refused"], out["backend"], out["vehicles"]) == ("preflight failed", True, "sim", [])
    assert out["message"].startswith("fleet start area: outside [safety] geofence_radius_m = 200 m of the start "
                                     "centre: v0 318.2 m, v1 318.3 m,")
    assert out["message"].endswith(" and 194 more (200 of 200)")
    assert result.stderr.count("start area") == 1  # named once, not once a vehicle
    assert "fleetctl: preflight failed: not arming" in result.stderr
    assert "geofence" not in result.stderr.replace("geofence_radius_m", "")  # no "outside the geofence" failsafes
    recorded = read_flight_log(log)
    assert (recorded.header["refused"], recorded.header["backend"], recorded.ticks) == ("preflight failed", "sim", [])
    assert len(recorded.header["vehicles"]) == 200
    assert [e["kind"] for e in recorded.events] == ["preflight", "refused"]


def test_a_normal_fleet_passes_and_says_so_in_its_log(tmp_path):
    log = tmp_path / "h.jsonl"
    result = run("hover", "--sim", "--duration", "2", "--log", log)
    assert result.exit_code == 0, result.output
    assert "preflight" not in result.stderr  # all passed: nothing to say
    assert read_flight_log(log).header["preflight"] == "passed"


def test_skip_preflight_flies_a_fleet_the_checks_would_refuse(tmp_path):
    fleet = tmp_path / "tight.toml"  # the "far" start, seed 2: v0 12.3 m from the centre, outside a 10 m fence
    fleet.write_text("[safety]\ngeofence_radius_m = 10.0\nheld_timeout_s = 1.0\n")
    refused = run("hover", "--sim", "-c", fleet, "--start", "far", "--seed", 2, "--log", tmp_path / "r.jsonl")
    assert refused.exit_code == 1 and "v0 12.3 m" in refused.stderr
    log = tmp_path / "s.jsonl"
    skipped = run("hover", "--sim", "-c", fleet, "--start", "far", "--seed", 2, "--log", log, "--skip-preflight")
    assert skipped.exit_code == 1  # flown, and held by the geofence failsafe in the climb
    flown = read_flight_log(log)
    assert flown.header["preflight"] == "skipped" and "refused" not in flown.header
    assert any(v["armed"] for t in flown.ticks for v in t["vehicles"])
    assert any(e["text"].startswith("outside the geofence") for e in flown.events)


def test_a_goal_outside_the_fence_about_the_fleet_where_it_stands_fails():
    config = default_config()
    fleet = build_sim_fleet(config, "hover", "far", 1)  # 36 m north-east of the origin
    goal = Goal(Mode.GOTO, 45.061591, 7.660393)  # 190 m south-west of the origin
    checks = {c.name: c for c in sim_flight_checks(config, fleet, goal)}
    assert list(checks) == ["formation", "start area", "goal"]
    detail = checks["goal"].detail
    assert checks["goal"].status == "fail"
    assert detail.startswith("the goal is 23") and "outside the geofence radius of 200 m" in detail
    near = {c.name: c for c in sim_flight_checks(config, fleet, Goal(Mode.GOTO, 45.0632, 7.6625))}
    assert near["goal"].status == "pass"
    assert [c.name for c in sim_flight_checks(config, fleet, Goal(Mode.HOVER))] == ["formation", "start area"]
