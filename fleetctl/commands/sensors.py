"""``fleetctl sensors``: the live readings of every laser and UWB link (``monitor.py``), once or live.

Exit codes: 0 every port connected; 1 a port unreachable (at the end, live); 2 a fleet file without
``[[vehicles]]``.
"""

from __future__ import annotations

import asyncio
import contextlib
import json
from pathlib import Path
from typing import TYPE_CHECKING, Annotated, Any

import typer
from rich.console import Console
from rich.live import Live
from rich.text import Text

from fleetctl.commands.options import ConfigOpt
from fleetctl.config import ConfigError, default_config, load_config

if TYPE_CHECKING:
    from fleetctl.config import FleetConfig

__all__ = ["run_sensors_command", "sensors", "sensors_command"]


def sensors(
    *,
    config: ConfigOpt = None,
    once: Annotated[bool, typer.Option("--once", help="Listen briefly, print once, exit.")] = False,
    as_json: Annotated[bool, typer.Option("--json", help="JSON instead of a table.")] = False,
) -> int:
    """Live readings of every laser and UWB link (is my hardware talking?)."""
    return sensors_command(config, once, as_json)


def sensors_command(config_path: Path | None, once: bool, as_json: bool) -> int:
    """``fleetctl sensors [--config F]``: a fleet file without ``[[vehicles]]`` (or none: the built-in
    defaults) has no sensor to read, a :class:`ConfigError` (exit code 2); else :func:`run_sensors_command`."""
    config = load_config(config_path) if config_path else default_config()
    if not config.vehicles:
        raise ConfigError(
            f"{config.source}: no [[vehicles]], so no laser or UWB module to read; give a fleet file with "
            "--config (`fleetctl emulate --write-config F` writes one to rehearse with)"
        )
    return run_sensors_command(config, once, as_json)


def run_sensors_command(
    config: FleetConfig,
    once: bool,
    as_json: bool,
    *,
    seconds: float | None = None,
    console: Console | None = None,
) -> int:
    """``fleetctl sensors``: the exit code, 0, or 1 if a port is unreachable (at the end, live).

    ``once``: listen ``seconds`` (None: :data:`~fleetctl.monitor.ONCE_LISTEN_S`), then print one
    snapshot (JSON with ``as_json``, else the table).
    Otherwise a live table refreshed about 4 Hz (with ``as_json``: one JSON snapshot a line each
    second) until Ctrl-C. JSON goes to stdout, the table to ``console``.
    """
    from fleetctl.monitor import (  # pyserial: only when it runs
        JSON_LINES_PERIOD_S,
        ONCE_LISTEN_S,
        REFRESH_PERIOD_S,
        render_table,
        sensor_snapshot,
        watch_sensors,
    )

    # not a terminal: no width to fit, so no line broken mid-sentence (rich would wrap at 80)
    console = console or (Console() if Console().is_terminal else Console(width=10_000))
    if once:
        snapshot = asyncio.run(sensor_snapshot(config, ONCE_LISTEN_S if seconds is None else seconds))
        if as_json:
            print(json.dumps(snapshot), flush=True)
        else:
            console.print(render_table(snapshot))
        return 1 if snapshot["errors"] else 0
    latest: list[dict[str, Any]] = []  # the newest snapshot, for the exit code after Ctrl-C

    async def live() -> None:
        if as_json:

            def print_line(snapshot: dict[str, Any]) -> None:
                latest[:] = [snapshot]
                print(json.dumps(snapshot), flush=True)

            await watch_sensors(config, print_line, JSON_LINES_PERIOD_S)
            return
        with Live(Text("opening ports..."), console=console, refresh_per_second=1 / REFRESH_PERIOD_S) as view:

            def show(snapshot: dict[str, Any]) -> None:
                latest[:] = [snapshot]
                view.update(render_table(snapshot))

            await watch_sensors(config, show)

    with contextlib.suppress(KeyboardInterrupt):  # Ctrl-C ends the live view; the ports are closed
        asyncio.run(live())
    return 1 if latest and latest[0]["errors"] else 0
