"""The tick schedule: ticks on the absolute times t0 + k * period, so lateness never accumulates;
ticks already missed are skipped (and counted), not run in a burst to catch up."""

from __future__ import annotations

from fleetctl.clock import Clock

__all__ = ["TickSchedule"]


class TickSchedule:
    def __init__(self, clock: Clock, period_s: float) -> None:
        self.clock = clock
        self.period_s = period_s
        self.t0 = clock.now()
        self.k = 0
        self.ticks = 0  # ticks run
        self.missed = 0  # ticks skipped because the loop was more than a period behind

    @property
    def scheduled_s(self) -> float:
        """When the current tick was due."""
        return self.t0 + self.k * self.period_s

    async def next(self) -> None:
        """Wait for the next tick's time, skipping the ones already missed."""
        self.ticks += 1
        self.k += 1
        behind = self.clock.now() - self.scheduled_s
        if behind > self.period_s:
            skipped = int(behind // self.period_s)
            self.k += skipped
            self.missed += skipped
        await self.clock.sleep_until(self.scheduled_s)
