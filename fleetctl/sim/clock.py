"""The simulated clock: sleeping advances the World.

In lockstep (the default for ``--sim``) ``sleep_until(t)`` integrates the World to ``t`` and
returns at once, so simulated time runs as fast as the CPU allows. With ``realtime=True`` it also
waits until the same amount of wall time has passed since the start, for watching a flight.
"""

from __future__ import annotations

import asyncio
import time

from fleetctl.sim.world import World

__all__ = ["SimClock"]


class SimClock:
    def __init__(self, world: World, realtime: bool = False) -> None:
        self.world = world
        self.realtime = realtime
        self._wall0 = time.monotonic() - world.t_s

    def now(self) -> float:
        return self.world.t_s

    async def sleep_until(self, t_s: float) -> None:
        self.world.step_to(t_s)
        if self.world.faults.any:  # a control-loop stall (sim/faults.py): the World runs on without us
            self.world.faults.stall(self.world)
        if self.realtime:
            delay = self._wall0 + t_s - time.monotonic()
            if delay > 0:
                await asyncio.sleep(delay)
                return
        await asyncio.sleep(0)
