"""Build the simulated world of a fleet from a fleet file: World, frame, GNSS, sensors and clock.

The vehicles a mission flies are not made here: ``drivers/sim.py`` puts its backend onto this
world (``build_sim_fleet``), and the MAVLink emulator puts its PX4-like peers onto it.

Randomness: one seed gives one flight. The seed's ``SeedSequence`` is split into independent
streams for the start layout, the body's motion, GNSS, and the laser/UWB models, so changing a
sensor setting does not change the body's path.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from fleetctl.config import FleetConfig
from fleetctl.geo import LocalFrame
from fleetctl.sim.clock import SimClock
from fleetctl.sim.scenarios import start_positions
from fleetctl.sim.sensors import SimGnss, SimSensors
from fleetctl.sim.tag import Tag
from fleetctl.sim.world import World

__all__ = ["SimWorld", "build_sim_world"]


@dataclass
class SimWorld:
    """One simulated flight's world: vehicle ``i`` of the World is the fleet file's ``i``-th."""

    world: World
    frame: LocalFrame
    gnss: SimGnss
    sensors: SimSensors
    clock: SimClock

    def truth(self) -> dict:
        """Ground truth for the flight log: metres from the origin, NED."""
        w = self.world
        body = w.body_pos_ned_m
        return {
            "vehicles": [_ned(p) for p in w.pos_ned_m.tolist()],  # Python floats, converted at once
            "target": None if body is None else _ned(body.tolist()),
        }


def _ned(p: list[float]) -> dict[str, float]:
    return {"n": round(p[0], 4), "e": round(p[1], 4), "d": round(p[2], 4)}


def build_sim_world(
    config: FleetConfig, scenario: str, start: str, seed: int, realtime: bool = False, *,
    tag_waits_for_fleet: bool = False,
) -> SimWorld:
    """``tag_waits_for_fleet``: the body's clock runs only while any vehicle is armed (``sim/tag.py``;
    the emulator's), else from t = 0 (``--sim``'s)."""
    start_seed, body_seed, gnss_seed, sensor_seed = np.random.SeedSequence(seed).spawn(4)
    start_rng, gnss_rng, sensor_rng = (np.random.default_rng(s) for s in (start_seed, gnss_seed, sensor_seed))
    n = len(config.vehicle_ids)
    pos = start_positions(start, n, start_rng)
    headings = start_rng.uniform(0.0, 360.0, size=n)
    tag = Tag(scenario, body_seed, 1.0 / config.mission.rate_hz, altitude_m=config.target.altitude_m,
              waits_for_fleet=tag_waits_for_fleet)
    world = World(config.sim, pos, headings, tag)
    sim = config.sim
    frame = LocalFrame(sim.origin_lat, sim.origin_lon, sim.origin_alt_m)
    return SimWorld(
        world=world,
        frame=frame,
        gnss=SimGnss(world, frame, gnss_rng),
        sensors=SimSensors(world, sensor_rng),
        clock=SimClock(world, realtime=realtime),
    )
