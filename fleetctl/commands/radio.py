"""``fleetctl radio FLEET.toml --link SPEC``: a simulated radio between each vehicle's PX4 and
fleetctl (``sim/radio/``), to rehearse a flight over a poor link: delay, jitter, bursty loss,
reordering, a shared baud limit. It prints the fleet file fleetctl flies through it (and with
``--write-config`` writes it), then relays until Ctrl-C or SIGTERM, and says what it did.
"""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer
from rich.console import Console

from fleetctl.commands.serving import serve_until_stopped
from fleetctl.config import ConfigError

__all__ = ["radio"]

SPEC_HELP = (
    "The link, one line: delay=50ms,jitter=20ms,loss=5%,burst=4,reorder,baud=57600,shared,queue=500ms,seed=1 "
    "(any of them; up. or down. before a field sets one direction)."
)


def radio(
    *,
    fleet: Annotated[Path, typer.Argument(help="The fleet file whose vehicles' udpin urls PX4 sends to.",
                                          dir_okay=False, exists=True)],
    link: Annotated[str, typer.Option("--link", help=SPEC_HELP)],
    offset: Annotated[int, typer.Option("--offset", min=1, max=60000,
                                        help="fleetctl listens this many ports above each vehicle's.")] = 10000,
    write_config: Annotated[
        Path | None, typer.Option("--write-config", dir_okay=False, help="Also write the relayed fleet file here.")
    ] = None,
    report_every: Annotated[float, typer.Option("--report-every", min=0.0,
                                                help="Say the counts every this many seconds (0: at the end).")] = 0.0,
) -> int:
    """A simulated radio between PX4 and fleetctl, for rehearsing a poor link; Ctrl-C stops it."""
    from fleetctl.sim.radio.session import RadioRouteError, fleet_routes, relayed_fleet_text, run_radio
    from fleetctl.sim.radio.spec import RadioSpecError, parse_radio_spec

    text = fleet.read_text(encoding="utf-8")
    try:
        spec = parse_radio_spec(link)
        routes = fleet_routes(text, offset)
        relayed = relayed_fleet_text(text, offset)
    except (RadioSpecError, RadioRouteError) as exc:
        raise ConfigError(f"{fleet}: {exc}") from None
    if write_config is not None:
        write_config.write_text(relayed, encoding="utf-8")
    out = Console(highlight=False)
    out.print(relayed, markup=False, soft_wrap=True, end="")
    say = Console(stderr=True, highlight=False, soft_wrap=True)

    serve_until_stopped(lambda stop: run_radio(spec, routes, report_every_s=report_every, stop=stop,
                                               say=lambda line: say.print(line, markup=False)), "radio")
    return 0
