"""The preflight of a simulated flight (``hover|goto|track --sim``, and every flight of a sweep):
what it runs before it arms, unless ``--skip-preflight``, and a failure refuses it as a real
flight's does (``flight/refusal.py``).

Only the checks that judge the fleet file and where the simulator put the vehicles, none that
listens: the simulator's links, GNSS, batteries and sensors are what it models, and listening
would cost ``[preflight] listen_s`` of simulated time in each of the hundreds of flights a sweep
flies (``fleetctl preflight --sim`` runs every check). They are the formation at rest against the
fence (``formation``), the start area (every vehicle inside the fence about the fleet's centre, no
pair closer than the separation limits: a 200-vehicle ``square`` start is a polygon of 318 m
radius, outside the default 200 m fence) and a goto's goal inside the fence (``goal``), from
``fleet_checks.py``. Their cost: about 1.2 ms a flight, for 4 vehicles as for 200, most of it the
formation's equilibrium (``formation_extent_m``; ``timeit`` of
:func:`sim_flight_checks` on the built fleet, 2026-12-25).
"""

from __future__ import annotations

from fleetctl.config import FleetConfig
from fleetctl.control.goal import Goal
from fleetctl.drivers.sim import SimFleet
from fleetctl.preflight.fleet_checks import formation_check, goal_check, start_area_checks
from fleetctl.preflight.vehicle_checks import Check

__all__ = ["sim_flight_checks"]


def sim_flight_checks(config: FleetConfig, fleet: SimFleet, goal: Goal) -> list[Check]:
    """The checks of a simulated flight (the module docstring), on ``fleet`` as built, before it flies."""
    pos = fleet.world.pos_ned_m
    lat, lon, _ = fleet.frame.to_geodetic(pos[:, 0], pos[:, 1], pos[:, 2])
    where = {vid: (float(la), float(lo)) for vid, la, lo in zip(config.vehicle_ids, lat, lon, strict=True)}
    return [formation_check(config), *start_area_checks(config, where), *goal_check(config, goal, where)]
