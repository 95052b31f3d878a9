"""``fleetctl emulate``: N PX4-like vehicles and their sensors on loopback (``sim/emulate/rehearsal.py``)
until Ctrl-C or SIGTERM; the fleet file that flies them on stdout, never wrapped. The reference body's
true path (its UWB tag, which waits for the takeoff) goes to ``--tag-truth``, by default beside
``--write-config``'s file (``emulated.toml``: ``emulated-tag.jsonl``), for ``fleetctl report --body-path``.
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Annotated

import typer
from rich.console import Console

from fleetctl.commands.options import Scenario, SeedOpt, scenario_opt
from fleetctl.commands.serving import serve_until_stopped
from fleetctl.config import ConfigError

if TYPE_CHECKING:
    from fleetctl.sim.emulate.rehearsal import Rehearsal

__all__ = ["default_tag_truth", "emulate", "run_emulate_command"]


def emulate(
    *,
    vehicles: Annotated[int, typer.Option("--vehicles", "-n", min=1, max=100, help="How many vehicles.")] = 4,
    base_port: Annotated[
        int, typer.Option("--base-port", min=1024, max=65000, help="Vehicle i sends MAVLink to UDP base+i.")
    ] = 14540,
    sensor_port: Annotated[
        int, typer.Option("--sensor-port", min=1024, max=65000, help="Laser i on TCP port+i, UWB i on port+100+i.")
    ] = 7001,
    scenario: Annotated[Scenario, scenario_opt()] = Scenario.line,  # type: ignore[attr-defined]
    seed: SeedOpt = 1,
    no_sensors: Annotated[bool, typer.Option("--no-sensors", help="MAVLink only; lasers via PX4.")] = False,
    sensors_only: Annotated[bool, typer.Option("--sensors-only", help="Lasers and UWB only, no MAVLink.")] = False,
    write_config: Annotated[
        Path | None, typer.Option("--write-config", dir_okay=False, help="Also write the fleet file here.")
    ] = None,
    tag_truth: Annotated[
        Path | None,
        typer.Option("--tag-truth", dir_okay=False,
                     help="Append the tag's true path here while any vehicle is armed (for fleetctl report "
                          "--body-path); default: beside --write-config's file, F-tag.jsonl."),
    ] = None,
) -> int:
    """N PX4-like vehicles and their sensors on loopback, for rehearsal; Ctrl-C stops them.

    The reference body (the UWB tag, --scenario) waits on the ground amid the fleet until a vehicle
    arms, moves while any is armed, and is back amid the fleet once every vehicle is disarmed.
    """
    if no_sensors and sensors_only:
        raise ConfigError("--no-sensors and --sensors-only exclude each other")
    if sensors_only and tag_truth is not None:
        raise ConfigError("--tag-truth: --sensors-only has no vehicles to arm, so no flight to judge")
    from fleetctl.sim.emulate.rehearsal import Rehearsal  # pymavlink: only when it runs

    truth = None if sensors_only else tag_truth or default_tag_truth(write_config, str(scenario))
    rehearsal = Rehearsal(vehicles, base_port, sensor_port, scenario, seed, sensors=not no_sensors,
                          sensors_only=sensors_only, tag_truth=truth)
    return run_emulate_command(rehearsal, write_config)


def default_tag_truth(write_config: Path | None, scenario: str) -> Path | None:
    """``F-tag.jsonl`` beside the fleet file ``F.toml``; none without one, or without a tag (``hover``)."""
    if write_config is None or scenario == "hover":
        return None
    return write_config.with_name(f"{write_config.stem}-tag.jsonl")


def run_emulate_command(rehearsal: Rehearsal, write_config: Path | None) -> int:
    """Serve until Ctrl-C (or SIGTERM); print the fleet file (and write it to ``write_config``) once
    the fleet is up. Returns the exit code; a port in use is a ConfigError."""
    from fleetctl.sim.emulate.rehearsal import run_rehearsal

    out = Console(highlight=False)

    def started(toml: str) -> None:
        if write_config is not None:
            write_config.write_text(toml + "\n")
        out.print(toml, markup=False, soft_wrap=True)  # never wrapped: a pasted copy must be the TOML
        err = Console(stderr=True)
        err.print(
            f"emulating {rehearsal.vehicles} vehicles; fly them with `fleetctl hover --config FILE --yes`. "
            "Ctrl-C stops.",
            markup=False, soft_wrap=True,
        )
        if rehearsal.tag_truth is not None:
            err.print(f"the tag's true path, while any vehicle is armed: {rehearsal.tag_truth} "
                      f"(fleetctl report LOG --body-path {rehearsal.tag_truth})", markup=False, soft_wrap=True)

    serve_until_stopped(lambda stop: run_rehearsal(rehearsal, stop, started), "emulate")
    return 0
