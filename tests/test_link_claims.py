"""One process per vehicle link: the claims of ``drivers/mavsdk/link_claims.py``, across real processes.

Each test claims in a folder of its own (``XDG_RUNTIME_DIR`` = the test's tmp_path), so that
nothing it holds meets another test's or a flight's claims.
"""

from __future__ import annotations

import fcntl
import json
import os
import re
import signal
import subprocess
import sys
import textwrap
from dataclasses import replace
from pathlib import Path

import pytest
from typer.testing import CliRunner

from fleetctl.cli import app
from fleetctl.config import ConfigError, FleetConfig, config_from_mapping
from fleetctl.drivers.mavsdk.link_claims import LinkHeld, LinkKey, Transport, claim_links, claims_folder, link_key
from fleetctl.flightlog import read_flight_log
from tests.child_process import REPO_ROOT

HOLDER = textwrap.dedent(
    """
    import sys, json
    from fleetctl.config import config_from_mapping
    from fleetctl.drivers.mavsdk.link_claims import claim_links
    urls = json.loads(sys.argv[1])
    config = config_from_mapping({"vehicles": [{"id": f"h{i}", "url": u} for i, u in enumerate(urls)]}, "held.toml")
    with claim_links(config, "fleetctl hover"):
        print("held", flush=True)
        sys.stdin.read()
    """
)


def fleet(*urls: str) -> FleetConfig:
    return config_from_mapping(
        {"vehicles": [{"id": f"px4-{i}", "url": u} for i, u in enumerate(urls)]}, "fleet.toml"
    )


class HoldingChild:
    """A python process that claims ``urls`` as ``fleetctl hover``, held until its stdin ends or it is killed."""

    def __init__(self, runtime: Path, *urls: str) -> None:
        import json

        env = {**os.environ, "XDG_RUNTIME_DIR": str(runtime)}
        self.proc = subprocess.Popen(
            [sys.executable, "-c", HOLDER, json.dumps(list(urls))],
            cwd=REPO_ROOT, env=env, stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True,
        )
        assert self.proc.stdout is not None
        assert self.proc.stdout.readline().strip() == "held"

    def kill(self) -> None:
        self.proc.send_signal(signal.SIGKILL)
        assert self.proc.wait(timeout=10) == -signal.SIGKILL

    def stop(self) -> None:
        if self.proc.poll() is None:
            assert self.proc.stdin is not None
            self.proc.stdin.close()
            self.proc.wait(timeout=10)


@pytest.fixture
def runtime(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Path:
    monkeypatch.setenv("XDG_RUNTIME_DIR", str(tmp_path))
    return tmp_path


def locked_elsewhere(path: Path) -> bool:
    """Whether ``path`` is flocked by any open file description other than a fresh one of ours."""
    fd = os.open(path, os.O_RDWR)
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except BlockingIOError:
        return True
    finally:
        os.close(fd)
    return False


def test_the_key_is_what_mavsdk_opens(tmp_path: Path) -> None:
    assert link_key("udpin://0.0.0.0:14541") == link_key("udpin://127.0.0.1:14541") == LinkKey(Transport.UDP, "14541")
    assert link_key("udpin://0.0.0.0:14541") != link_key("tcpin://0.0.0.0:14541")
    assert link_key("udpout://10.0.0.7:14550") == LinkKey(Transport.UDP_TO, "10.0.0.7:14550")
    assert link_key("udpout://10.0.0.7:14550").label == "udp to 10.0.0.7:14550"
    device = tmp_path / "ttyACM0"
    device.touch()
    (tmp_path / "by-id").symlink_to(device)
    assert link_key(f"serial://{tmp_path / 'by-id'}:57600") == LinkKey(Transport.SERIAL, str(device))
    with pytest.raises(ValueError, match="not a MAVSDK connection URL"):
        link_key("socket://127.0.0.1:7001")


def test_the_folder_is_the_runtime_dir_else_tmp_per_user(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("XDG_RUNTIME_DIR", "/run/user/1000")
    assert claims_folder() == Path("/run/user/1000/fleetctl")
    monkeypatch.delenv("XDG_RUNTIME_DIR")
    assert claims_folder() == Path(f"/tmp/fleetctl-{os.getuid()}")


def test_a_link_held_by_another_process_is_refused_naming_it_until_that_process_is_killed(runtime: Path) -> None:
    child = HoldingChild(runtime, "udpin://0.0.0.0:14540")
    try:
        with pytest.raises(LinkHeld) as refused, claim_links(fleet("udpin://127.0.0.1:14540"), "fleetctl goto"):
            pytest.fail("claimed a link another process holds")
        text = str(refused.value)
        assert re.fullmatch(
            rf"px4-0: its link udp 14540 is held by fleetctl hover \(pid {child.proc.pid}\), started "
            r"\d\d:\d\d:\d\d; one fleetctl per fleet",
            text,
        ), text
        child.kill()  # no clean exit: the kernel drops its flock with the process
        with claim_links(fleet("udpin://127.0.0.1:14540"), "fleetctl goto") as keys:
            assert keys == [LinkKey(Transport.UDP, "14540")]
            assert locked_elsewhere(runtime / "fleetctl" / "udp-14540.lock")
    finally:
        child.stop()


def test_claims_are_all_or_none_and_name_every_held_vehicle(runtime: Path) -> None:
    child = HoldingChild(runtime, "udpin://0.0.0.0:14542", "udpin://0.0.0.0:14543")
    try:
        config = fleet("udpin://0.0.0.0:14541", "udpin://0.0.0.0:14542", "udpin://0.0.0.0:14543")
        refused = pytest.raises(LinkHeld, match=r"^px4-1: its link udp 14542 .* \(so are the links of px4-2\); one")
        with refused, claim_links(config, "fleetctl preflight"):
            pytest.fail("claimed a link another process holds")
        assert not locked_elsewhere(runtime / "fleetctl" / "udp-14541.lock")  # px4-0's claim was given back
    finally:
        child.stop()


def test_claims_are_reentrant_in_one_process_and_released_by_the_last_holder(runtime: Path) -> None:
    config = fleet("udpin://0.0.0.0:14550")
    lock = runtime / "fleetctl" / "udp-14550.lock"
    with claim_links(config, "fleetctl hover"):
        with claim_links(config, "fleetctl logs pull"):  # the flight's --pull-logs
            assert locked_elsewhere(lock)
        assert locked_elsewhere(lock)
    assert not locked_elsewhere(lock)


def test_two_vehicles_on_one_port_are_a_fleet_file_error(runtime: Path) -> None:
    with pytest.raises(ConfigError, match="px4-1: url 'udpin://127.0.0.1:14541' is px4-0's url too"):
        fleet("udpin://0.0.0.0:14541", "udpin://127.0.0.1:14541")  # the loader refuses the file
    one = fleet("udpin://0.0.0.0:14541", "udpin://0.0.0.0:14542")  # and the claims a config made otherwise
    shared = replace(one, vehicles=(one.vehicles[0], replace(one.vehicles[1], url="udpin://127.0.0.1:14541")))
    refused = pytest.raises(ConfigError, match="fleet.toml: vehicles px4-0 and px4-1 share the link udp 14541")
    with refused, claim_links(shared, "fleetctl hover"):
        pytest.fail("claimed one port for two vehicles")


@pytest.mark.parametrize(
    "command",
    [["hover", "--yes", "--no-status"], ["preflight"], ["params", "apply", "--yes"], ["logs", "pull"]],
    ids=["hover", "preflight", "params-apply", "logs-pull"],
)
def test_every_command_that_connects_is_refused_at_once_with_exit_1(runtime: Path, command: list[str]) -> None:
    """Nothing listens on these ports: had any command tried to connect, it would wait its
    connect timeout (60 s) and fail otherwise."""
    path = runtime / "fleet.toml"
    path.write_text('[[vehicles]]\nid = "px4-0"\nurl = "udpin://0.0.0.0:14561"\n', encoding="utf-8")
    child = HoldingChild(runtime, "udpin://0.0.0.0:14561")
    try:
        tail = ["--since", "2026-01-01T00:00:00Z"] if command[0] == "logs" else []
        where = [str(path)] if command[0] == "logs" else ["-c", str(path)]
        log = ["--log", str(runtime / "f.jsonl")] if command[0] == "hover" else []
        result = CliRunner().invoke(app, [*command, *where, *tail, *log])
        assert result.exit_code == 1, result.output
        line = f"px4-0: its link udp 14561 is held by fleetctl hover (pid {child.proc.pid})"
        assert sum(line in row for row in result.output.splitlines()) == 1, result.output
        assert "connecting to" not in result.output and "Traceback" not in result.output
    finally:
        child.stop()


def test_a_json_flight_refused_for_a_held_link_prints_its_outcome_and_logs_the_attempt(runtime: Path) -> None:
    path = runtime / "fleet.toml"
    path.write_text('[[vehicles]]\nid = "px4-0"\nurl = "udpin://0.0.0.0:14562"\n', encoding="utf-8")
    child = HoldingChild(runtime, "udpin://0.0.0.0:14562")
    try:
        log = runtime / "f.jsonl"
        flight = ["hover", "--yes", "--no-status", "--json", "-c", str(path), "--log", str(log)]
        result = CliRunner().invoke(app, flight)
        assert result.exit_code == 1, result.output
        out = json.loads(result.stdout)
        held = f"px4-0: its link udp 14562 is held by fleetctl hover (pid {child.proc.pid})"
        assert (out["end_reason"], out["refused"], out["flight_log"]) == ("link held", True, str(log))
        assert out["message"].startswith(held) and out["message"].endswith("one fleetctl per fleet")
        assert f"fleetctl: error: {held}" in result.stderr
        (event,) = read_flight_log(log).events
        assert event["text"] == f"refused before arming (link held): {out['message']}"
    finally:
        child.stop()
