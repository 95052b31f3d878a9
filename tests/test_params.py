"""``fleetctl params apply``: the [preflight] profile set on every vehicle, end to end through the real
mavsdk against the MAVLink emulator (PARAM_SET answered with PARAM_VALUE, as PX4 does); the plan's
rules on data; the simulator's backend."""

from __future__ import annotations

import asyncio
import tomllib
from dataclasses import replace

import pytest
from emulator_support import free_base_port
from rich.console import Console
from typer.testing import CliRunner

from fleetctl.cli import app
from fleetctl.commands.preflight import run_preflight_command
from fleetctl.config import FleetConfig, PreflightConfig, config_from_mapping
from fleetctl.drivers.sim import build_sim_fleet
from fleetctl.preflight.checks import VehicleSnapshot
from fleetctl.preflight.param_checks import param_checks
from fleetctl.preflight.params import PARAMS, accepted, expected
from fleetctl.preflight.params_apply import Change, apply_profile, params_apply, plan_changes
from fleetctl.sim.emulate.emulator import Emulator, StartupModel, emulated_fleet_toml
from fleetctl.vehicle import CommandRejected, CommandTimeout
from tests.test_preflight import snapshot

STOCK_SITL = {"COM_OF_LOSS_T": 1.0, "COM_OBL_RC_ACT": 0, "NAV_DLL_ACT": 0, "COM_RC_IN_MODE": 1}  # PX4 v1.15.4 SITL
FAST = StartupModel(settle_s=0.3, first_arm_denied=False)
LISTEN = PreflightConfig(listen_s=1.0, settle_s=1.0)


@pytest.fixture
def emulator():
    made: list[Emulator] = []

    def make(n: int, **kwargs) -> Emulator:
        emu = Emulator(n, free_base_port(n), startup=FAST, **kwargs).start()
        made.append(emu)
        return emu

    yield make
    for emu in made:
        emu.stop()


def fleet(emu: Emulator, extra: str = "") -> FleetConfig:
    text = emulated_fleet_toml(len(emu.vehicles), emu.base_port) + extra
    return config_from_mapping(tomllib.loads(text), "emulated.toml")


def px4_params(emu: Emulator, i: int) -> dict[str, float]:
    """What emulated PX4 ``i`` holds now (its autopilot model and its other parameters)."""

    def read(world) -> dict[str, float]:  # noqa: ANN001
        ap = world.world.autopilots[i].params
        return {"COM_OF_LOSS_T": ap.com_of_loss_t_s, "COM_OBL_RC_ACT": ap.com_obl_rc_act} | emu.vehicles[i].params_extra

    return emu.with_world(read)  # type: ignore[return-value]


# --- the plan, on data ---------------------------------------------------------------------------


def test_stock_px4_needs_one_change_and_then_passes_the_parameter_checks_without_rc():
    pf = PreflightConfig()
    plan = plan_changes("px4-1", STOCK_SITL, pf)
    assert [(c.name, c.old, c.new) for c in plan if c.needed] == [("COM_OBL_RC_ACT", 0, 4)]
    assert [c.result for c in plan if not c.needed] == ["as the profile expects"] * 3
    before = param_checks(snapshot(params=STOCK_SITL), pf)
    assert [c.status for c in before] == ["pass", "fail", "pass", "pass"]  # no RC: Position would descend blind
    after = STOCK_SITL | {c.name: c.new for c in plan if c.needed}
    assert [c.status for c in param_checks(snapshot(params=after), pf)] == ["pass"] * 4


@pytest.mark.parametrize("name", PARAMS)
def test_what_apply_sets_is_what_the_default_profile_accepts(name: str):
    pf = PreflightConfig()
    values = [0.0, 0.1, 0.2, 0.5, 1.0, 1.5, 5.0, 60.0] if name == "COM_OF_LOSS_T" else list(range(8))
    for value in values:
        target = expected(name, value, pf)
        assert accepted(name, target, pf), (name, value, target)
        assert target == value or not accepted(name, value, pf)  # an accepted value is left alone
    assert expected("COM_OF_LOSS_T", 5.0, pf) == 1.0 and expected("COM_OF_LOSS_T", 0.05, pf) == 0.2
    assert expected("COM_OBL_RC_ACT", 0, pf) == 4 == pf.com_obl_rc_act[0]
    assert expected("NAV_DLL_ACT", 2, replace(pf, nav_dll_act=(3, 1))) == 3  # the profile's first value


def test_unreadable_and_armed_vehicles_are_not_changed():
    pf = PreflightConfig()
    unread = plan_changes("a1", STOCK_SITL | {"COM_OF_LOSS_T": "get parameter COM_OF_LOSS_T: TIMEOUT"}, pf)
    assert (unread[0].ok, unread[0].needed) == (False, False)
    assert unread[0].result == "cannot read it: get parameter COM_OF_LOSS_T: TIMEOUT"
    (armed,) = [c for c in plan_changes("a1", STOCK_SITL, pf, armed=True) if c.needed]
    assert armed.ok is False and armed.result == "armed: not changed (land and disarm first)"
    assert [c.name for c in plan_changes("a1", STOCK_SITL, replace(pf, nav_dll_act=()))] == [
        "COM_OF_LOSS_T", "COM_OBL_RC_ACT", "COM_RC_IN_MODE"  # an empty list: neither checked nor set
    ]


class Stubborn:
    """A vehicle that acknowledges nothing, or reads back something else."""

    def __init__(self, answer: str) -> None:
        self.id, self.answer = "s1", answer

    async def set_param(self, name: str, value: float) -> None:
        if self.answer == "timeout":
            raise CommandTimeout(self.id, f"set parameter {name} to {value:g}: TIMEOUT")

    async def get_param(self, name: str) -> float:
        return 0


async def test_a_set_that_is_not_acknowledged_or_read_back_is_a_failure():
    change = Change("s1", "COM_OBL_RC_ACT", 0, 4)
    (timeout,) = await apply_profile([Stubborn("timeout")], [change])  # type: ignore[list-item]
    assert (timeout.ok, timeout.result) == (False, "not set: set parameter COM_OBL_RC_ACT to 4: TIMEOUT")
    (ignored,) = await apply_profile([Stubborn("ignore")], [change])  # type: ignore[list-item]
    assert (ignored.ok, ignored.result) == (False, "acknowledged, but reads back 0 Position")


# --- end to end: real mavsdk, emulated PX4 -------------------------------------------------------


async def test_params_apply_sets_the_profile_on_every_emulated_px4_and_preflight_passes(emulator):
    emu = emulator(3)  # PX4's defaults: COM_OBL_RC_ACT 0, COM_RC_IN_MODE 3

    def wrong(world) -> None:  # noqa: ANN001 - vehicle 2 set up by someone else
        ap = world.world.autopilots[2]
        ap.params = replace(ap.params, com_of_loss_t_s=5.0)
        emu.vehicles[2].params_extra.update(NAV_DLL_ACT=2.0, COM_RC_IN_MODE=1.0)

    emu.with_world(wrong)
    asked: list[list[Change]] = []
    console = Console(width=160, record=True)
    code = await params_apply(fleet(emu), lambda needed: asked.append(needed) or True, console, timeout_s=10)
    text = console.export_text()
    assert code == 0, text
    (needed,) = asked
    # PX4's fence, off in stock PX4: 200 m about the centre + 5.8 m from it to each home (the emulated
    # triangle's circumradius) + 9 m of margin, rounded up; 30 m ceiling + 2.8 m; GF_ACTION 2 Hold already
    fence = [("GF_MAX_HOR_DIST", 0.0, 215.0), ("GF_MAX_VER_DIST", 0.0, 33.0)]
    assert [(c.vehicle, c.name, c.old, c.new) for c in needed] == [
        ("v0", "COM_OBL_RC_ACT", 0, 4),
        *(("v0", *f) for f in fence),
        ("v1", "COM_OBL_RC_ACT", 0, 4),
        *(("v1", *f) for f in fence),
        ("v2", "COM_OF_LOSS_T", 5.0, 1.0),
        ("v2", "COM_OBL_RC_ACT", 0, 4),
        ("v2", "NAV_DLL_ACT", 2, 0),
        *(("v2", *f) for f in fence),
    ]
    assert "fleetctl params apply: done" in text and text.count("set, read back") == 11
    assert "│ v2      │ COM_OF_LOSS_T   │ 5 s" in text and "│ 1 s" in text and "0 Position" in text
    for i in range(3):  # what emulated PX4 itself now holds
        held = px4_params(emu, i)
        assert held["COM_OBL_RC_ACT"] == 4 and held["COM_OF_LOSS_T"] == pytest.approx(1.0)
        assert (held["GF_MAX_HOR_DIST"], held["GF_MAX_VER_DIST"], held.get("GF_ACTION", 2)) == (215, 33, 2)
    assert px4_params(emu, 2)["NAV_DLL_ACT"] == 0 and px4_params(emu, 2)["COM_RC_IN_MODE"] == 1  # 1: accepted

    again = Console(width=160, record=True)
    assert await params_apply(fleet(emu), lambda needed: pytest.fail("nothing to ask"), again, timeout_s=10) == 0
    assert "nothing to set: every vehicle has the profile" in again.export_text()


def test_preflight_passes_the_parameters_after_params_apply_on_the_command_line(emulator, tmp_path):
    emu = emulator(2)
    path = tmp_path / "fleet.toml"
    path.write_text(emulated_fleet_toml(2, emu.base_port))
    runner = CliRunner(env={"COLUMNS": "160"})  # rich's console width
    refused = runner.invoke(app, ["params", "apply", "-c", str(path)], prog_name="fleetctl")
    assert refused.exit_code == 1, refused.output  # no terminal to confirm on, no --yes
    assert "refusing to change parameters without --yes" in refused.output and "nothing changed" in refused.output
    assert px4_params(emu, 0)["COM_OBL_RC_ACT"] == 0
    done = runner.invoke(app, ["params", "apply", "-c", str(path), "--yes"], prog_name="fleetctl")
    assert done.exit_code == 0, done.output
    assert done.output.count("set, read back") == 2 * 3  # COM_OBL_RC_ACT, GF_MAX_HOR_DIST, GF_MAX_VER_DIST
    console = Console(width=200, record=True)
    config = config_from_mapping(tomllib.loads(path.read_text()), str(path))
    assert run_preflight_command(config, "hover", console=console, preflight=LISTEN) == 0, console.export_text()


async def test_no_confirmation_changes_nothing(emulator):
    emu = emulator(1)
    console = Console(width=160, record=True)
    assert await params_apply(fleet(emu), lambda needed: False, console, timeout_s=10) == 1
    assert console.export_text().rstrip().endswith("nothing changed")
    assert px4_params(emu, 0)["COM_OBL_RC_ACT"] == 0


async def test_a_vehicle_that_does_not_connect_changes_nothing_anywhere(emulator):
    emu = emulator(1)
    ghost = f'[[vehicles]]\nid = "ghost"\nurl = "udpin://127.0.0.1:{free_base_port(1)}"\n'
    console = Console(width=200, record=True)
    assert await params_apply(fleet(emu, ghost), lambda needed: True, console, timeout_s=3) == 1
    text = console.export_text()
    assert "1 of 2 vehicles failed to connect" in text and "ghost: no autopilot appeared" in text
    assert text.rstrip().endswith("nothing changed")
    assert px4_params(emu, 0)["COM_OBL_RC_ACT"] == 0


# --- the simulator's backend -----------------------------------------------------------------------


def test_sim_vehicle_keeps_what_set_param_sets_and_its_autopilot_model_acts_on_it():
    sim = build_sim_fleet(FleetConfig(), "hover", "square", seed=1)
    v = sim.vehicles[0]

    async def run() -> None:
        await v.connect(1.0)
        assert await v.get_param("COM_OBL_RC_ACT") == 5  # the model holds with no pilot to hand over to
        await v.set_param("COM_OBL_RC_ACT", 4)
        await v.set_param("COM_OF_LOSS_T", 0.5)
        await v.set_param("NAV_DLL_ACT", 1)
        assert [await v.get_param(n) for n in ("COM_OBL_RC_ACT", "COM_OF_LOSS_T", "NAV_DLL_ACT")] == [4, 0.5, 1]
        assert await sim.vehicles[1].get_param("NAV_DLL_ACT") == 0  # one vehicle's parameters
        with pytest.raises(CommandRejected, match="MAV_SYS_ID"):
            await v.set_param("MAV_SYS_ID", 7)
        with pytest.raises(CommandRejected, match="NOT_A_PARAM"):
            await v.set_param("NOT_A_PARAM", 1)

    asyncio.run(run())
    params = sim.world.autopilots[0].params
    assert (params.com_obl_rc_act, params.com_of_loss_t_s) == (4, 0.5)
    status = v.status()
    assert status.vibration is not None and status.vibration.clipping == (0, 0, 0)
    checks = param_checks(VehicleSnapshot("v0", status, {"COM_OBL_RC_ACT": 0, "COM_RC_IN_MODE": 4}), PreflightConfig())
    assert [c.status for c in checks if "OBL" in c.name] == ["fail"]  # set to a pilot mode: the simulator has no RC
