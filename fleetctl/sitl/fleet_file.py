"""The fleet file that flies a ``fleetctl sitl`` fleet: one ``[[vehicles]]`` table per PX4 instance."""

from __future__ import annotations

from collections.abc import Sequence
from datetime import UTC, datetime

from fleetctl.config.formation import swarm_toml_lines
from fleetctl.sitl.launcher import SitlVehicle
from fleetctl.sitl.uwb import UwbServer

__all__ = ["fleet_toml"]


def fleet_toml(vehicles: Sequence[SitlVehicle], uwb: UwbServer | None = None) -> str:
    """``px4-<k>`` at ``udpin://127.0.0.1:1454<i>``, laser = PX4's DISTANCE_SENSOR, and with ``uwb``
    its emulated LinkTrack module; comments name each instance, its PID and working directory."""
    stamp = datetime.now(UTC).strftime("%Y-%m-%d %H:%M:%S UTC")
    instances = ", ".join(str(v.instance) for v in vehicles)
    lines = [
        f"# Fleet file for `fleetctl sitl`: {len(vehicles)} PX4 SITL (SIH) vehicles, "
        f"instances {instances}, started {stamp}.",
        "# Each vehicle's MAVSDK link is PX4's API link (UDP 14540 + instance); docs/sitl.md.",
    ]
    for v in vehicles:
        lines.append(
            f"# {v.vehicle_id}: instance {v.instance}, pid {v.pid}, system id {v.system_id}, "
            f"home {v.home_lat_e7 * 1e-7:.7f} {v.home_lon_e7 * 1e-7:.7f}, "
            f"GCS link udp 127.0.0.1:{v.gcs_port}, in {v.workdir}"
        )
    if uwb is not None and uwb.tag.present:
        lines.append(f"# UWB: computed from PX4's positions; the tag ({uwb.tag.scenario}) moves while any is armed.")
    lines.append("")
    for v in vehicles:
        lines += ["[[vehicles]]", f'id = "{v.vehicle_id}"', f'url = "udpin://127.0.0.1:{v.api_port}"']
        lines.append('laser = "mavlink"')
        if uwb is not None:
            lines += [f'uwb = "{uwb.url(v.index)}"', f"uwb_node = {uwb.streams.node_ids[v.index]}"]
        lines.append("")
    if uwb is not None:
        lines += ["[target]", f"uwb_node = {uwb.streams.target_node}", ""]
    return "\n".join(lines + swarm_toml_lines(len(vehicles)))
