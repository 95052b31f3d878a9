"""The options of ``fleetctl sitl`` (``cli.py`` registers :func:`sitl`; the body is ``command.py``).

They live here rather than in ``cli.py``, which is held to the module size limit; the function
only turns options into :class:`~fleetctl.sitl.command.SitlOptions`, and imports the command
(pymavlink and all) only when it runs, so every other command starts as fast as before.
"""

from __future__ import annotations

from enum import StrEnum
from pathlib import Path
from typing import Annotated

import typer

from fleetctl.sim.scenarios import SCENARIOS

__all__ = ["sitl"]

TagScenario = StrEnum("TagScenario", SCENARIOS)  # type: ignore[misc]


def sitl(
    vehicles: Annotated[int, typer.Option("--vehicles", "-n", min=1, max=10, help="How many PX4 vehicles.")] = 4,
    px4: Annotated[
        Path | None,
        typer.Option(
            "--px4", file_okay=False, help="PX4 SITL build folder (bin/px4 and etc/).",
            show_default="$FLEETCTL_PX4_SITL, else ../shared/px4-sitl",
        ),
    ] = None,
    write_config: Annotated[
        Path | None, typer.Option("--write-config", dir_okay=False, help="Also write the fleet file here.")
    ] = None,
    uwb: Annotated[
        bool, typer.Option("--uwb", help="Serve each vehicle's UWB ranges (LinkTrack on TCP), to fly track.")
    ] = False,
    base_instance: Annotated[
        int | None,
        typer.Option("--base-instance", min=0, max=9, help="First PX4 instance (-i).", show_default="the lowest free"),
    ] = None,
    uwb_port: Annotated[
        int, typer.Option("--uwb-port", min=1024, max=65000, help="UWB module i on TCP port+i.")
    ] = 7101,
    scenario: Annotated[
        TagScenario, typer.Option("--scenario", help="With --uwb: the tag's motion (thesis 5.2).")
    ] = TagScenario.line,  # type: ignore[attr-defined]
    seed: Annotated[int, typer.Option("--seed", help="With --uwb: the tag's and the ranges' random seed.")] = 1,
    timeout: Annotated[
        float, typer.Option("--timeout", min=1.0, help="Seconds for every vehicle to become armable.")
    ] = 120.0,
    px4_logs: Annotated[
        bool,
        typer.Option(
            "--px4-logs/--no-px4-logs", help="Keep PX4's own ULog logging (--no-px4-logs: stop it once armable)."
        ),
    ] = True,
    workdir: Annotated[
        Path | None,
        typer.Option(
            "--workdir", file_okay=False, help="Keep PX4's working folders here.", show_default="a temporary folder"
        ),
    ] = None,
) -> int:
    """N real PX4 SITL (SIH) vehicles on loopback, for rehearsal and tests; Ctrl-C stops them."""
    from fleetctl.sitl.command import SitlOptions, run_sitl_command

    return run_sitl_command(
        SitlOptions(
            vehicles=vehicles, px4=px4, write_config=write_config, uwb=uwb, base_instance=base_instance,
            uwb_port=uwb_port, scenario=str(scenario.value), seed=seed, timeout_s=timeout, workdir=workdir,
            px4_logs=px4_logs,
        )
    )
