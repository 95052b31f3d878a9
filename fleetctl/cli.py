"""The ``fleetctl`` command line.

Exit codes: 0 the flight ended as planned; 1 it was aborted (a vehicle refused, a failsafe, another
fleetctl holds a vehicle's link: ``drivers/mavsdk/link_claims.py``); 2 bad
arguments or a bad fleet file (one line naming what is wrong, never a traceback); 130 the
operator interrupted it.
"""

from __future__ import annotations

import contextlib
import io
import os
import sys
from typing import Any

import typer
from rich.console import Console
from typer import rich_utils
from typer.core import TyperCommand, TyperGroup

try:  # typer >= 0.26 carries its own copy of click; older typer uses click itself
    from typer._click import exceptions as click_exceptions
except ImportError:  # pragma: no cover
    from click import exceptions as click_exceptions  # type: ignore[no-redef]

from fleetctl.commands import (
    config_check,
    emulate,
    fly,
    identify,
    logs,
    params,
    preflight,
    radio,
    report,
    sensors,
    sitl,
    sweep,
    version,
)
from fleetctl.config import ConfigError
from fleetctl.drivers.mavsdk.link_claims import ClaimError
from fleetctl.flightlog import FlightLogError

__all__ = ["app", "main"]


HELP_MIN_WIDTH = 80  # rich's width off a terminal, kept for a help narrower than it
UNWRAPPED_WIDTH = 10_000
_BOX_EDGE = " │╮╯─"


class HelpAtTextWidth:
    """Off a terminal (a pipe, a file, ``| less``) rich wraps the help at 80 columns, its width when
    no standard stream is a terminal and COLUMNS is unset (rich/console.py, ``Console.size``): the
    help is then rendered as wide as its longest line, measured by rendering it once unwrapped,
    through typer's own width setting (``rich_utils.MAX_WIDTH``, its TERMINAL_WIDTH variable).
    A terminal, COLUMNS or TERMINAL_WIDTH keep their width."""

    def format_help(self, ctx: Any, formatter: Any) -> None:
        if rich_utils.MAX_WIDTH is not None or "COLUMNS" in os.environ or sys.stdout.isatty():
            return super().format_help(ctx, formatter)  # type: ignore[misc]
        try:
            rich_utils.MAX_WIDTH = UNWRAPPED_WIDTH
            with contextlib.redirect_stdout(io.StringIO()) as trial:
                super().format_help(ctx, formatter)  # type: ignore[misc]
            rich_utils.MAX_WIDTH = help_width(trial.getvalue())
            return super().format_help(ctx, formatter)  # type: ignore[misc]
        finally:
            rich_utils.MAX_WIDTH = None


def help_width(unwrapped: str) -> int:
    """The width that wraps none of ``unwrapped``'s lines: its longest, less the panels' padding,
    with their right edge (space and border) back; never under :data:`HELP_MIN_WIDTH`."""
    longest = max((len(line.rstrip(_BOX_EDGE)) for line in unwrapped.splitlines()), default=0)
    return max(HELP_MIN_WIDTH, longest + 2)


class Command(HelpAtTextWidth, TyperCommand):
    """Every command's help at the width of its text off a terminal."""


class QuietFlags(HelpAtTextWidth, TyperGroup):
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
params_app = typer.Typer(cls=QuietFlags, no_args_is_help=True, help="PX4 parameters.")
logs_app = typer.Typer(cls=QuietFlags, no_args_is_help=True, help="PX4's own flight logs (ULog).")


@app.callback()
def _root(version: version.VersionOpt = False) -> None:
    """Fly a small fleet of PX4 quadcopters as one formation (thesis: UWB swarm tracking)."""


app.command("hover", cls=Command)(fly.hover)
# a negative latitude or longitude ("goto 45.46 -73.75") is not an option: click then passes it on
app.command("goto", cls=Command, context_settings={"ignore_unknown_options": True})(fly.goto)
app.command("track", cls=Command)(fly.track)
app.command("sweep", cls=Command)(sweep.sweep)
app.command("preflight", cls=Command)(preflight.preflight)
app.command("report", cls=Command)(report.report)
app.command("sensors", cls=Command)(sensors.sensors)
app.command("emulate", cls=Command)(emulate.emulate)
app.command("sitl", cls=Command)(sitl.sitl)
app.command("radio", cls=Command)(radio.radio)
app.command("identify", cls=Command)(identify.identify)
app.command("version", cls=Command)(version.version)
app.add_typer(config_app, name="config")
app.add_typer(params_app, name="params")
app.add_typer(logs_app, name="logs")
config_app.command("check", cls=Command)(config_check.config_check)
params_app.command("apply", cls=Command)(params.apply)
logs_app.command("pull", cls=Command)(logs.pull)


def main() -> None:
    app()


if __name__ == "__main__":  # pragma: no cover
    main()
