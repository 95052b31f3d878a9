"""``fleetctl sensors``: the snapshot against the emulator, its JSON shape, unreachable ports, the table."""

from __future__ import annotations

import asyncio
import json
import re
from typing import Any

import pytest
from rich.console import Console

from fleetctl.commands.sensors import run_sensors_command
from fleetctl.config import default_config
from fleetctl.config.preflight import PreflightConfig
from fleetctl.monitor import MAVLINK_NOTE, render_table, watch_sensors
from tests.sensors.emulated import SensorEmulatorProcess, closed_port, config_of, true_ranges_m

LASER_MIN_HZ, UWB_MIN_HZ = PreflightConfig().laser_min_rate_hz, PreflightConfig().uwb_min_rate_hz  # preflight's pass
LISTEN_S = 1.2
PORT_KEYS = {"url", "connected", "rate_hz", "age_s", "counters", "error"}


@pytest.fixture(scope="module")
def emulated() -> Any:
    """Three vehicles at 5 m (nodes 1-3) and the tag (node 9) at rest, served in real time (20 Hz)."""
    with SensorEmulatorProcess(3, nlos_prob=0.0) as emu:
        yield emu


def fleet_file(emu: Any, dead_url: str) -> str:
    """The emulator's fleet file with v1's laser unreachable and v2's laser read by PX4."""
    text = emu.fleet_toml().replace(emu.laser_url(1), dead_url)
    return text.replace(f'laser = "{emu.laser_url(2)}"', 'laser = "mavlink"')


def test_once_json_prints_the_emulators_values_and_names_the_unreachable_port(emulated, capsys) -> None:
    dead = f"socket://127.0.0.1:{closed_port()}"
    config = config_of(fleet_file(emulated, dead))
    code = run_sensors_command(config, once=True, as_json=True, seconds=LISTEN_S)
    out = json.loads(capsys.readouterr().out)
    truth = true_ranges_m(emulated.world)

    assert code == 1
    assert set(out) == {"vehicles", "errors", "warnings"}
    assert [v["id"] for v in out["vehicles"]] == ["v0", "v1", "v2"]
    v0, v1, v2 = out["vehicles"]
    assert set(v0) == {"id", "laser", "uwb"}
    assert set(v0["laser"]) == {"distance_m", "status"} | PORT_KEYS
    assert set(v0["uwb"]) == {"node", "ranges"} | PORT_KEYS

    laser = v0["laser"]
    assert laser["status"] == "ok" and abs(laser["distance_m"] - 5.0) < 0.1
    # The simulator's 20 Hz laser, paced by the wall clock: on a busy machine it falls behind
    # (14.8 Hz seen), so the floor is the preflight's minimum.
    assert LASER_MIN_HZ <= laser["rate_hz"] <= 21.0
    assert 0.0 <= laser["age_s"] < 0.2
    assert laser["connected"] is True and laser["error"] is None
    assert laser["counters"]["checksum_errors"] == 0 and laser["counters"]["frames"] >= LASER_MIN_HZ * LISTEN_S

    for i, v in enumerate(out["vehicles"]):
        uwb = v["uwb"]
        assert uwb["node"] == i + 1 and uwb["error"] is None and UWB_MIN_HZ <= uwb["rate_hz"] <= 21.0
        nodes = {1: 0, 2: 1, 3: 2, 9: 3}
        expected = {str(node) for node in nodes if node != i + 1}
        assert set(uwb["ranges"]) == expected
        for node, metres in uwb["ranges"].items():
            assert abs(metres - truth[i, nodes[int(node)]]) < 0.2

    assert v1["laser"]["connected"] is False and v1["laser"]["distance_m"] is None
    assert v1["laser"]["age_s"] is None and v1["laser"]["rate_hz"] == 0.0
    assert v1["laser"]["error"].startswith(f"vehicle v1 laser: cannot open {dead}: ")
    assert "Connection refused" in v1["laser"]["error"]
    assert out["errors"] == [v1["laser"]["error"]]
    assert v2["laser"] == {"url": "mavlink", "distance_m": None, "status": "mavlink", "note": MAVLINK_NOTE}
    assert out["warnings"] == []


def test_all_ports_up_exits_0_and_the_table_shows_every_vehicle(emulated, capsys) -> None:
    config = config_of(fleet_file(emulated, emulated.laser_url(1)))
    console = Console(record=True, width=100)
    assert run_sensors_command(config, once=True, as_json=False, seconds=1.5, console=console) == 0
    text = console.export_text()
    assert "fleetctl sensors" in text and MAVLINK_NOTE in text
    heights = [float(m) for m in re.findall(r"(\d+\.\d{3}) m\b", text)]
    assert heights and all(abs(h - 5.0) < 0.1 for h in heights)  # the lasers at h_des (4.99x or 5.0xx)
    assert "9: " in text and "Hz" in text
    assert "unreachable" not in text and "cannot open" not in text


def test_table_of_an_unreachable_port_and_a_fleet_without_vehicles() -> None:
    snapshot = {
        "vehicles": [{"id": "a1", "laser": {"distance_m": None, "status": "none", "url": "socket://h:1",
                                            "connected": False, "rate_hz": 0.0, "age_s": None,
                                            "counters": {"checksum_errors": 0, "resyncs": 0, "reconnects": 0},
                                            "error": "vehicle a1 laser: cannot open socket://h:1: refused"},
                      "uwb": None}],
        "errors": ["vehicle a1 laser: cannot open socket://h:1: refused"],
        "warnings": [],
    }
    console = Console(record=True, width=100)
    console.print(render_table(snapshot))
    text = console.export_text()
    assert "unreachable" in text and "vehicle a1 laser: cannot open socket://h:1: refused" in text

    code = run_sensors_command(default_config(), once=True, as_json=False, seconds=0.0, console=console)
    assert code == 0 and "no [[vehicles]]" in console.export_text()


async def test_watch_sensors_refreshes_until_cancelled(emulated) -> None:
    config = config_of(fleet_file(emulated, emulated.laser_url(1)))
    snapshots: list[dict[str, Any]] = []
    with pytest.raises(TimeoutError):
        await asyncio.wait_for(watch_sensors(config, snapshots.append, period_s=0.1), timeout=0.75)
    assert 5 <= len(snapshots) <= 7
    last = snapshots[-1]
    assert last["errors"] == []
    assert abs(last["vehicles"][1]["laser"]["distance_m"] - 5.0) < 0.1
    assert last["vehicles"][0]["uwb"]["ranges"].keys() == {"2", "3", "9"}
