"""``fleetctl sitl``: N real PX4 SITL (SIH) vehicles on loopback, until Ctrl-C or SIGTERM
(``sitl/session.py``).

The options become a :class:`~fleetctl.sitl.session.SitlOptions`; the session (pymavlink and all)
is imported only when the command runs, so every other command starts as fast as before. Exit
codes: 0 stopped by the operator after the fleet was up; 1 a PX4 exited or did not become armable
within ``--timeout``; 2 bad arguments (no PX4 build, an instance or port in use); 130 stopped
during boot.
"""

from __future__ import annotations

import asyncio
import shutil
import socket
import tempfile
from pathlib import Path
from typing import TYPE_CHECKING, Annotated

import typer

from fleetctl.commands.options import Scenario
from fleetctl.config import ConfigError

if TYPE_CHECKING:
    from fleetctl.sitl.session import SitlOptions

__all__ = ["run_sitl_command", "sitl"]


def sitl(
    *,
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
        Scenario, typer.Option("--scenario", help="With --uwb: the tag's motion (thesis 5.2).")
    ] = Scenario.line,  # type: ignore[attr-defined]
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
    from fleetctl.sitl.session import SitlOptions

    return run_sitl_command(
        SitlOptions(
            vehicles=vehicles, px4=px4, write_config=write_config, uwb=uwb, base_instance=base_instance,
            uwb_port=uwb_port, scenario=scenario, seed=seed, timeout_s=timeout, workdir=workdir,
            px4_logs=px4_logs,
        )
    )


def run_sitl_command(options: SitlOptions) -> int:
    """Start the fleet, keep it until Ctrl-C or SIGTERM, stop it: the exit code (the module docstring's)."""
    from fleetctl.sitl.launcher import SitlError, find_px4_build, pick_instances
    from fleetctl.sitl.session import Say, SitlSession

    try:
        build = find_px4_build(options.px4)
        instances = pick_instances(options.vehicles, options.base_instance)
    except SitlError as exc:
        raise ConfigError(f"sitl: {exc}") from None
    target = options.write_config
    if target is not None and not target.expanduser().resolve().parent.is_dir():
        raise ConfigError(f"sitl: --write-config {target}: its folder does not exist")
    say = Say()
    for instance in instances:
        if not _udp_free(14540 + instance):
            say(f"warning: UDP 127.0.0.1:{14540 + instance} is taken (another ground station or emulator?); "
                "run fleetctl sitl and fleetctl inside one `unshare --net` to keep fleets apart")
    if options.workdir is not None:
        root = options.workdir.expanduser().resolve()
        if root.exists() and any(root.iterdir()):
            raise ConfigError(f"sitl: --workdir {root}: expected an empty or new folder")
        root.mkdir(parents=True, exist_ok=True)
    else:
        root = Path(tempfile.mkdtemp(prefix="fleetctl-sitl-"))
    plural = "s" if options.vehicles > 1 else ""
    say(f"starting {options.vehicles} PX4 SITL (SIH) vehicle{plural} from {build}, "
        f"instance{plural} {', '.join(map(str, instances))}, in {root}")
    code: int | None = None
    try:
        code = asyncio.run(SitlSession(options, build, instances, root, say).run())
        return code
    finally:
        if code == 1:
            say(f"PX4's working directories (px4.log, parameters, flight logs) are kept in {root}")
        elif options.workdir is None:
            shutil.rmtree(root, ignore_errors=True)


def _udp_free(port: int) -> bool:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        try:
            s.bind(("127.0.0.1", port))
        except OSError:
            return False
    return True
