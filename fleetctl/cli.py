"""The ``fleetctl`` command line.

Exit codes: 0 the flight ended as planned; 1 it was aborted (a vehicle refused, a failsafe, another
fleetctl holds a vehicle's link: ``drivers/mavsdk/link_claims.py``); 2 bad
arguments or a bad fleet file (one line naming what is wrong, never a traceback); 130 the
operator interrupted it.
"""

from __future__ import annotations

import sys
from pathlib import Path
from typing import Annotated, Any, Literal

import typer
from rich.console import Console
from typer.core import TyperGroup

try:  # typer >= 0.26 carries its own copy of click; older typer uses click itself
    from typer._click import exceptions as click_exceptions
except ImportError:  # pragma: no cover
    from click import exceptions as click_exceptions  # type: ignore[no-redef]

from fleetctl import __version__
from fleetctl.config import ConfigError
from fleetctl.drivers.mavsdk.link_claims import ClaimError
from fleetctl.flight import logs_command
from fleetctl.flight.options import (
    ConfigOpt,
    Scenario,
    SeedOpt,
    Start,
    StartOpt,
    TakeOverOpt,
    flight_command,
    scenario_opt,
)
from fleetctl.flightlog import FlightLogError
from fleetctl.sitl import options as sitl_options

__all__ = ["app", "main"]


class QuietFlags(TyperGroup):
    """Its commands' flags (``--sim``, ``--help``, ...) show no ``<bool>`` type in the help."""

    def get_params(self, ctx: Any) -> Any:
        return _quiet_flags(super().get_params(ctx))

    def get_command(self, ctx: Any, cmd_name: str) -> Any:
        command = super().get_command(ctx, cmd_name)
        _quiet_flags(command.get_params(ctx) if command is not None else ())
        return command


def _quiet_flags(params: Any) -> Any:
    for param in params:
        if getattr(param, "is_flag", False) and param.metavar is None:
            param.metavar = ""
    return params


class OneLineErrors(QuietFlags):
    """Usage errors and bad fleet files as one line and exit code 2, never a traceback."""

    def main(self, *args: Any, **kwargs: Any) -> Any:
        kwargs["standalone_mode"] = False
        try:
            result = super().main(*args, **kwargs)
        except click_exceptions.NoArgsIsHelpError:
            sys.exit(2)  # the help was printed already
        except click_exceptions.UsageError as exc:
            _fail(f"{exc.format_message()}", code=2, hint=exc.ctx.command_path if exc.ctx else None)
        except typer.Abort:
            _fail("aborted", code=130)
        except (ConfigError, FlightLogError) as exc:
            _fail(str(exc), code=2)
        except ClaimError as exc:  # another fleetctl holds a vehicle's link: a refusal of the moment
            _fail(str(exc), code=1)
        sys.exit(result if isinstance(result, int) else 0)


def _fail(message: str, code: int, hint: str | None = None) -> None:
    err = Console(stderr=True, highlight=False, soft_wrap=True)
    suffix = f" (see '{hint} --help')" if hint else ""
    err.print(f"fleetctl: error: {message}{suffix}", markup=False)
    sys.exit(code)


app = typer.Typer(cls=OneLineErrors, no_args_is_help=True, pretty_exceptions_enable=False)
config_app = typer.Typer(cls=QuietFlags, no_args_is_help=True, help="The fleet file, without vehicles.")
app.add_typer(config_app, name="config")
app.add_typer(params_app := typer.Typer(cls=QuietFlags, no_args_is_help=True, help="PX4 parameters."), name="params")
logs_app = typer.Typer(cls=QuietFlags, no_args_is_help=True, help="PX4's own flight logs (ULog).")
app.add_typer(logs_app, name="logs")


def _print_version(value: bool) -> None:
    if value:
        typer.echo(__version__)
        raise typer.Exit()


@app.callback()
def _root(
    version: Annotated[
        bool, typer.Option("--version", callback=_print_version, is_eager=True, help="Print the version and exit.")
    ] = False,
) -> None:
    """Fly a small fleet of PX4 quadcopters as one formation (thesis: UWB swarm tracking)."""


app.command("hover")(flight_command("hover", Scenario.hover, "Take off, form the swarm at h_des and hold it."))
# a negative latitude or longitude ("goto 45.46 -73.75") is not an option: click then passes it on
app.command("goto", context_settings={"ignore_unknown_options": True})(
    flight_command("goto", Scenario.hover, "Fly the formation's centre to a GNSS point, then the end action.")
)
app.command("track")(flight_command("track", Scenario.line, "Follow the UWB-tagged reference body, from ranges alone."))


@app.command()
def preflight(
    config: ConfigOpt = None,
    sim: Annotated[bool, typer.Option("--sim", help="Check the built-in simulator's fleet, no hardware.")] = False,
    mode: Annotated[str, typer.Option("--mode", help="The mission to check for: hover, goto or track.")] = "hover",
    as_json: Annotated[bool, typer.Option("--json", help="JSON instead of a table.")] = False,
    scenario: Annotated[
        Scenario | None,
        typer.Option("--scenario", help="Simulator: the body's motion.", show_default="line for track, else hover"),
    ] = None,
    start: StartOpt = Start.square,
    seed: SeedOpt = 1,
    take_over: TakeOverOpt = False,
) -> int:
    """Is every vehicle and sensor ready? A table (or JSON); exit 0 when nothing failed, 1 otherwise."""
    from fleetctl.preflight.command import preflight_command

    body = scenario.value if scenario else None
    return preflight_command(
        config, mode, as_json, sim=sim, scenario=body, start=start.value, seed=seed, take_over=take_over
    )


@app.command()
def report(
    flight: Annotated[Path, typer.Argument(help="A flight log (JSON Lines).", dir_okay=False)],
    out: Annotated[
        Path | None, typer.Option("--out", file_okay=False, help="Figures/CSV directory.", show_default="<log>-report/")
    ] = None,
    csv: Annotated[bool, typer.Option("--csv", help="Also write one CSV row per tick and vehicle.")] = False,
    fmt: Annotated[Literal["png", "pdf", "svg"], typer.Option("--format", help="The figures' file format.")] = "png",
    dpi: Annotated[int, typer.Option("--dpi", min=50, max=1200, help="Raster resolution, dots per inch.")] = 200,
    whole: Annotated[bool, typer.Option("--whole-flight", help="Time axes over every phase, not the mission.")] = False,
    body_path: Annotated[
        Path | None,
        typer.Option("--body-path", dir_okay=False,
                     help="The body's true path (fleetctl sitl --uwb's tag.jsonl): tracking errors against it."),
    ] = None,
) -> int:
    """Metrics, paper-ready figures and CSV of a recorded flight."""
    from fleetctl.analysis.report import run_report

    return run_report(flight, out, csv, fmt=fmt, dpi=dpi, whole_flight=whole, body_path=body_path)


@app.command()
def sensors(
    config: ConfigOpt = None,
    once: Annotated[bool, typer.Option("--once", help="Listen briefly, print once, exit.")] = False,
    as_json: Annotated[bool, typer.Option("--json", help="JSON instead of a table.")] = False,
) -> int:
    """Live readings of every laser and UWB link (is my hardware talking?)."""
    from fleetctl.monitor import sensors_command

    return sensors_command(config, once, as_json)


@config_app.command("check")
def config_check(
    path: Annotated[Path, typer.Argument(help="The fleet file (TOML).", dir_okay=False)],
    as_json: Annotated[bool, typer.Option("--json", help="JSON instead of TOML.")] = False,
) -> int:
    """Load a fleet file as every command does, without vehicles; print every key as a flight uses it."""
    from fleetctl.config.check import run_config_check

    return run_config_check(path, as_json)


@params_app.command("apply")
def params_apply(config: ConfigOpt = None, yes: Annotated[bool, typer.Option("--yes", "-y")] = False) -> int:
    """Set the fleet file's PX4 parameter profile on every vehicle (old -> new shown; asks unless --yes)."""
    from fleetctl.preflight.params_apply import params_apply_command
    return params_apply_command(config, yes)


@app.command()
def emulate(
    vehicles: Annotated[int, typer.Option("--vehicles", "-n", min=1, max=100, help="How many vehicles.")] = 4,
    base_port: Annotated[
        int, typer.Option("--base-port", min=1024, max=65000, help="Vehicle i sends MAVLink to UDP base+i.")
    ] = 14540,
    sensor_port: Annotated[
        int, typer.Option("--sensor-port", min=1024, max=65000, help="Laser i on TCP port+i, UWB i on port+100+i.")
    ] = 7001,
    scenario: Annotated[Scenario, scenario_opt()] = Scenario.line,
    seed: SeedOpt = 1,
    no_sensors: Annotated[bool, typer.Option("--no-sensors", help="MAVLink only; lasers via PX4.")] = False,
    sensors_only: Annotated[bool, typer.Option("--sensors-only", help="Lasers and UWB only, no MAVLink.")] = False,
    write_config: Annotated[
        Path | None, typer.Option("--write-config", dir_okay=False, help="Also write the fleet file here.")
    ] = None,
) -> int:
    """N PX4-like vehicles and their sensors on loopback, for rehearsal; Ctrl-C stops them."""
    from fleetctl.sim.emulate.rehearsal import run_emulate_command

    return run_emulate_command(vehicles, base_port, sensor_port, scenario.value, seed, no_sensors=no_sensors,
                               sensors_only=sensors_only, write_config=write_config)


app.command("sitl")(sitl_options.sitl)  # N real PX4 SITL vehicles; options in fleetctl/sitl/options.py
logs_app.command("pull")(logs_command.pull)  # options in fleetctl/flight/logs_command.py
app.command("version", help="Print fleetctl's version.")(lambda: typer.echo(__version__))


def main() -> None:
    app()


if __name__ == "__main__":  # pragma: no cover
    main()
