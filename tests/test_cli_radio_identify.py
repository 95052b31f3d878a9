"""``fleetctl radio`` and ``fleetctl identify`` as an operator runs them: the relayed fleet file,
datagrams through the radio both ways, what it did on SIGTERM; a fit written as a [sim] section the
fleet file loader takes, its table within 80 columns; bad input as one line and exit 2."""

import io
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest
from rich.console import Console

from fleetctl.analysis.vehicle_fit import FITTED, VehicleFit, sim_section
from fleetctl.commands.identify import fit_table
from fleetctl.config import load_config
from fleetctl.sim.px4_vehicle import Px4Params

REPO = Path(__file__).resolve().parent.parent


def _free_udp_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _fleetctl(*args: str, timeout: float = 120.0) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", "fleetctl", *args], cwd=REPO, capture_output=True, text=True,
                          timeout=timeout)


def test_radio_relays_both_ways_and_says_what_it_did(tmp_path):
    port = _free_udp_port()
    fleet = tmp_path / "fleet.toml"
    fleet.write_text(f'[[vehicles]]\nid = "a"\nurl = "udpin://127.0.0.1:{port}"\n')
    relayed = tmp_path / "relayed.toml"
    radio = subprocess.Popen([sys.executable, "-m", "fleetctl", "radio", str(fleet), "--link", "delay=20ms,seed=3",
                              "--offset", "7", "--write-config", str(relayed)], cwd=REPO,
                             stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        deadline = time.monotonic() + 60.0
        while not relayed.exists() and time.monotonic() < deadline:
            time.sleep(0.1)
        assert f'url = "udpin://127.0.0.1:{port + 7}"' in relayed.read_text()
        ground = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)  # fleetctl's side: listens 7 ports above
        ground.bind(("127.0.0.1", port + 7))
        px4 = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)  # PX4's side: sends to the fleet file's port
        px4.bind(("127.0.0.1", 0))
        ground.settimeout(5.0)
        px4.settimeout(5.0)
        for _ in range(100):  # the radio may still be binding: send until it answers
            px4.sendto(b"heartbeat", ("127.0.0.1", port))
            try:
                data, radio_side = ground.recvfrom(100)
                break
            except TimeoutError:
                continue
        else:
            pytest.fail("nothing came through the radio")
        assert data == b"heartbeat"
        ground.sendto(b"setpoint", radio_side)  # fleetctl answers the address it heard from
        assert px4.recvfrom(100)[0] == b"setpoint"
    finally:
        radio.send_signal(signal.SIGTERM)
        out, err = radio.communicate(timeout=30)
    assert radio.returncode == 0, err
    assert "a   up:" in err and "a down:" in err and "0 lost" in err


def test_radio_refuses_a_bad_link_in_one_line(tmp_path):
    fleet = tmp_path / "fleet.toml"
    fleet.write_text('[[vehicles]]\nid = "a"\nurl = "udpin://127.0.0.1:14540"\n')
    result = _fleetctl("radio", str(fleet), "--link", "loss=120%")
    assert result.returncode == 2
    assert result.stderr.strip().splitlines() == [
        f"fleetctl: error: {fleet}: radio spec: loss: must be within 0 .. 1 (0 % .. 100 %), got 1.2"]


def test_identify_writes_a_sim_section_the_fleet_file_takes(tmp_path):
    log = tmp_path / "hover.jsonl"
    flown = _fleetctl("hover", "--sim", "--set", "sim.vehicles=1", "--duration", "5", "--json", "--log", str(log))
    assert flown.returncode == 0, flown.stderr
    out = tmp_path / "sim.toml"
    result = _fleetctl("identify", str(log), "--out", str(out), timeout=600.0)  # a fit per vehicle: slow when busy
    assert result.returncode == 0, result.stderr
    assert "[sim]" in result.stdout and 'vehicle = "px4-sih"' in out.read_text()
    config = load_config(out)
    assert config.sim.vehicle == "px4-sih"
    assert 0.3 <= config.sim.mpc_xy_vel_p_acc <= 10.0  # within the fit's bounds, a number the loader took


def test_identify_fits_80_columns_with_units_in_the_header(tmp_path):
    params = Px4Params(mpc_xy_vel_p_acc=4.063, mpc_xy_vel_i_acc=0.0698, sih_kdv=0.001, attitude_tau_s=0.02)
    fits = [VehicleFit(f"px4-{i}", params, 0.002, 0.022, 471, 23.6) for i in range(4)]  # as a 20 s hover's
    out = io.StringIO()
    Console(file=out, width=80, highlight=False).print(fit_table(fits, "20261225T130904Z-hover.jsonl"))
    table = out.getvalue().splitlines()
    assert max(len(line) for line in table) <= 80 and "…" not in out.getvalue()  # nothing cut
    header = " ".join(table[2:4])
    assert all(unit in header for unit in ("1/s", "1/s²", "kg/s", "lag", "m/s", "RMS"))
    assert "│ px4-0   │ 4.063 │ 0.070 │ 0.001 │    0.020 │   0.002 │   0.022 │     24 │" in table
    assert all(key in out.getvalue().replace("\n", " ") for key in FITTED)  # the legend names the [sim] keys
    section = sim_section(fits, "f.jsonl")
    assert max(len(line) for line in section.splitlines()) <= 80
    (tmp_path / "sim.toml").write_text(section)
    assert load_config(tmp_path / "sim.toml").sim.mpc_xy_vel_p_acc == pytest.approx(4.063)


def test_identify_refuses_what_is_not_a_flight_log(tmp_path):
    bogus = tmp_path / "notes.txt"
    bogus.write_text("not a log\n")
    result = _fleetctl("identify", str(bogus))
    assert result.returncode == 2
    assert result.stderr.startswith(f"fleetctl: error: {bogus}: line 1 is not JSON")
