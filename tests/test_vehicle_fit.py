"""Identifying a vehicle from its flight log (fleetctl/analysis/vehicle_fit.py, bench/px4_model_fit.py):
a simulator flight with known PX4-vehicle parameters is fitted back to them."""

from __future__ import annotations

import tomllib
from dataclasses import replace

import pytest
from typer.testing import CliRunner

from bench.px4_model_fit import main
from fleetctl.analysis.vehicle_fit import FITTED, VehicleFit, fit_flight, sim_section
from fleetctl.cli import app
from fleetctl.config import config_from_mapping
from fleetctl.flightlog import read_flight_log
from fleetctl.sim.px4_vehicle import PRESETS, SimVehicle

KNOWN = {"mpc_xy_vel_p_acc": 2.4, "mpc_xy_vel_i_acc": 0.6, "sih_kdv": 0.6, "attitude_tau_s": 0.25}


@pytest.fixture(scope="module")
def known_flight(tmp_path_factory):
    """A 40 s simulator tracking flight (random scenario) of vehicles with KNOWN parameters."""
    root = tmp_path_factory.mktemp("fit")
    fleet = root / "fleet.toml"
    fleet.write_text('[sim]\nvehicle = "px4-sih"\n' + "".join(f"{k} = {v}\n" for k, v in KNOWN.items()))
    log = root / "track.jsonl"
    result = CliRunner().invoke(app, ["track", "--scenario", "random", "--duration", "40", "--sim",
                                      "--config", str(fleet), "--log", str(log)])
    assert result.exit_code == 0, result.output
    return log


def test_the_fit_recovers_the_parameters_the_simulator_flew(known_flight):
    (fit,) = fit_flight(read_flight_log(known_flight), only=(0,))
    for key, value in KNOWN.items():
        assert getattr(fit.params, key) == pytest.approx(value, rel=0.05), key
    assert fit.rms_m_s < 0.02  # the log's velocities are rounded to 0.01 m/s
    assert fit.start_rms_m_s > 0.08  # the px4-sih preset it started from is off by more
    assert fit.ticks > 600


def test_the_written_section_is_a_fleet_file_that_flies_the_fit(known_flight, tmp_path, capsys):
    out = tmp_path / "sim.toml"
    assert main([str(known_flight), "--out", str(out)]) == 0
    printed = capsys.readouterr().out
    assert "| vehicle | vel P 1/s | vel I 1/s² | drag kg/s | tilt lag s |" in printed
    sim = config_from_mapping(tomllib.loads(out.read_text()), str(out)).sim
    assert sim.vehicle == "px4-sih"
    for key in FITTED:
        assert getattr(sim, key) == pytest.approx(KNOWN[key], rel=0.05), key


def test_a_file_that_is_not_a_flight_log_is_one_line_and_exit_2(tmp_path, capsys):
    bad = tmp_path / "bad.jsonl"
    bad.write_text("not json\n")
    assert main([str(bad)]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith(f"error: {bad}") and "\n" not in err


def test_a_log_without_enough_commanded_ticks_is_refused(tmp_path, capsys):
    log = tmp_path / "short.jsonl"
    log.write_text('{"type":"header","version":1,"mode":"hover","config":{}}\n'
                   '{"type":"tick","t":0.0,"vehicles":[{"id":"a","vn":0,"ve":0,"vd":0,"cmd":null}],"loop":{}}\n')
    assert main([str(log)]) == 2
    assert "no vehicle was sent commands for 100 consecutive ticks" in capsys.readouterr().err


def test_the_section_names_each_vehicle_and_the_fleet_median():
    base = PRESETS[SimVehicle.PX4_SIH]
    fits = [VehicleFit(f"v{i}", replace(base, sih_kdv=kdv), 0.1, 0.2, 200, 10.0)
            for i, kdv in enumerate((0.5, 0.7, 2.0))]
    text = sim_section(fits, "flight.jsonl")
    assert "# v2: mpc_xy_vel_p_acc 1.8, mpc_xy_vel_i_acc 0.4,\n#   sih_kdv 2, attitude_tau_s 0.154; RMS 0.100 m/s" in text
    assert max(len(line) for line in text.splitlines()) <= 80
    assert "sih_kdv = 0.7\n" in text


def test_the_fit_uses_the_longest_run_of_consecutive_commanded_ticks():
    from fleetctl.analysis.vehicle_fit import _longest_commanded_run

    def tick(t: float, commanded: bool) -> dict:
        cmd = {"vn": 1.0, "ve": 0.0, "vd": 0.0} if commanded else None
        return {"t": t, "vehicles": [{"vn": 0.0, "ve": 0.0, "vd": 0.0, "cmd": cmd}]}

    no_command_between = [tick(0.05 * k, c) for k, c in enumerate([1, 1, 0, 1, 1, 1, 1, 0, 1])]
    assert _longest_commanded_run(no_command_between, 0).t.tolist() == pytest.approx([0.15, 0.2, 0.25, 0.3])
    missed_ticks = [tick(0.05 * k, True) for k in range(5)] + [tick(1.0 + 0.05 * k, True) for k in range(3)]
    assert len(_longest_commanded_run(missed_ticks, 0).t) == 5
    assert _longest_commanded_run([tick(0.05 * k, False) for k in range(5)], 0) is None
