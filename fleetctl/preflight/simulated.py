"""``fleetctl preflight --sim``: the same checks on the built-in simulator's fleet.

The fleet is built as ``--sim`` flies it (``drivers/sim.py``'s ``build_sim_fleet``: the World, a
:class:`~fleetctl.drivers.sim.SimVehicle` onto each vehicle, the simulated sensors, the simulated
clock), and preflight listens on the simulated clock, which steps the World (in lockstep: at the
CPU's pace).

What the checks are given for each vehicle (:func:`sim_vehicle_configs`): the fleet file's entry
if it has ``[[vehicles]]`` (else ``v0``, ``v1``, ... of ``[sim] vehicles``), with a simulated laser
(``sim://laser/<id>``; a ``laser = "mavlink"`` stays PX4's DISTANCE_SENSOR, as the mission reads
it) and a simulated UWB module (``sim://uwb/<id>``, node ids 1, 2, ... skipping the tag's unless
given), because the simulator gives every vehicle both.

A simulated flight (``hover|goto|track --sim``) runs fewer checks, and none of them listens:
``sim_flight.py``.
"""

from __future__ import annotations

import asyncio
from dataclasses import replace

from fleetctl.config import FleetConfig, PreflightConfig, VehicleConfig
from fleetctl.drivers.sim import build_sim_fleet
from fleetctl.preflight.runner import run_preflight
from fleetctl.preflight.vehicle_checks import Check
from fleetctl.sensors.fleet_sensors import MAVLINK_LASER

__all__ = ["preflight_sim", "sim_vehicle_configs"]

SIM_URL = "sim://"


def sim_vehicle_configs(config: FleetConfig) -> tuple[VehicleConfig, ...]:
    """The ``[[vehicles]]`` of the simulated fleet, as preflight checks it (see the module docstring)."""
    ids = config.vehicle_ids
    given = {v.id: v for v in config.vehicles}
    nodes = iter(node for node in range(1, len(ids) + 2) if node != config.target.uwb_node)
    out = []
    for vid in ids:
        v = given.get(vid, VehicleConfig(vid, f"{SIM_URL}{vid}"))
        node = next(nodes)
        out.append(
            replace(
                v,
                url=f"{SIM_URL}{vid}",
                laser=v.laser if v.laser == MAVLINK_LASER and vid in given else f"{SIM_URL}laser/{vid}",
                uwb=f"{SIM_URL}uwb/{vid}",
                uwb_node=v.uwb_node if v.uwb_node >= 0 else node,
            )
        )
    return tuple(out)


async def preflight_sim(
    config: FleetConfig,
    mode: str,
    *,
    scenario: str = "hover",
    start: str = "square",
    seed: int = 1,
    preflight: PreflightConfig | None = None,
    take_over: bool = False,
) -> list[Check]:
    """Build the simulated fleet, connect it, run every check on it, close it; ``take_over``: as
    :func:`~fleetctl.preflight.runner.run_preflight`'s."""
    fleet = build_sim_fleet(config, scenario, start, seed)
    checked = replace(config, vehicles=sim_vehicle_configs(config))
    try:
        await asyncio.gather(*(v.connect(config.mission.connect_timeout_s) for v in fleet.vehicles))
        return await run_preflight(
            checked, fleet.vehicles, fleet.sensors, mode, clock=fleet.clock, preflight=preflight, take_over=take_over
        )
    finally:
        await asyncio.gather(*(v.close() for v in fleet.vehicles))
