"""The vehicles fleetctl is not flying this tick, watched until they are down, held, or a pilot's.

MAVSDK resends the last offboard setpoint by itself at 20 Hz (SENSORS.md; MAVSDK
``offboard_impl.cpp``), so a vehicle still in Offboard that gets no new setpoints flies the old one
on, unsupervised: after its release from the formation, or when its link comes back from a freeze
that swallowed the Hold (real PX4 SITL, SIGSTOP then SIGCONT). So every vehicle that is
linked, in Offboard and not flown by fleetctl this tick gets a zero-velocity setpoint and Hold (or
Land while the fleet lands), again every ``RETRY_S`` while it stays in Offboard (said once); while
the fleet lands, every vehicle in the air and not in a pilot's mode is told to land with it.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from numpy.typing import NDArray

from fleetctl.flight.events import EventLog
from fleetctl.flight.inputs import TickInputs
from fleetctl.flight.orders import FleetOrders
from fleetctl.vehicle import FlightMode, Vehicle

__all__ = ["OffboardSupervisor", "commandable"]

RETRY_S = 2.0  # a Hold or Land that did not take is sent again after this long


def commandable(inputs: TickInputs) -> NDArray[np.bool_]:
    """Vehicles fleetctl can command now: linked, and not in a pilot's mode."""
    return inputs.linked & np.array([t.mode is not FlightMode.MANUAL for t in inputs.telemetry])


class OffboardSupervisor:
    def __init__(self, vehicles: Sequence[Vehicle], orders: FleetOrders, events: EventLog) -> None:
        n = len(vehicles)
        self.vehicles = list(vehicles)
        self.orders = orders
        self.events = events
        self._was_lost = np.zeros(n, bool)
        self._pilot_said = np.zeros(n, bool)
        self._no_position_said = np.zeros(n, bool)
        self._released_before = np.zeros(n, bool)  # released on an earlier tick than this one
        self._unflown_said = [""] * n  # the action "in Offboard without fleetctl's setpoints" was said with

    async def watch(self, now: float, inputs: TickInputs, flown: NDArray[np.bool_], fleet_landing: bool) -> None:
        """``flown``: the vehicles that got fleetctl's setpoints this tick. A link lost from the
        formation is the failsafe monitor's to announce (it releases the vehicle this tick); every
        other loss (while the fleet holds or lands, or of a vehicle released before, whose link
        came back) is announced here."""
        released_now = self.orders.released & ~self._released_before
        self._released_before = self.orders.released.copy()
        for i, (v, t) in enumerate(zip(self.vehicles, inputs.telemetry, strict=True)):
            if not inputs.linked[i]:
                if not self._was_lost[i] and not released_now[i]:
                    self.events("warning", f"link lost; last seen {t.mode}, {t.alt_rel_m:.1f} m high", v.id)
                self._was_lost[i] = True
                self._unflown_said[i] = ""
                continue
            self._tell_position(i, inputs, released_now[i])
            back = "link back, " if self._was_lost[i] else ""
            if back:
                self.events("info", f"link back: {t.mode}, {'armed' if t.armed else 'disarmed'}", v.id)
                self._was_lost[i] = False
            if t.mode is not FlightMode.OFFBOARD:
                self._unflown_said[i] = ""
            if flown[i] or now - self.orders.commanded_s[i] < RETRY_S:
                continue
            if t.mode is FlightMode.MANUAL:
                if not self._pilot_said[i] and t.armed:
                    self.events("warning", "in a pilot's mode: the pilot flies it, fleetctl leaves it alone", v.id)
                    self._pilot_said[i] = True
            elif t.mode is FlightMode.OFFBOARD and t.armed:  # disarmed in Offboard: PX4 after a landing
                action = "Land" if fleet_landing else "Hold"
                if self._unflown_said[i] != action:  # the retries every RETRY_S are not said again
                    self.events("warning", f"{back}in Offboard without fleetctl's setpoints: commanding {action}", v.id)
                    self._unflown_said[i] = action
                await (self.orders.land if fleet_landing else self.orders.hold)([v])
            elif fleet_landing and t.armed and t.in_air and t.mode is not FlightMode.LAND:
                self.events("info", f"in {t.mode}, in the air: landing it with the fleet", v.id)
                await self.orders.land([v])


    def _tell_position(self, i: int, inputs: TickInputs, released_now: bool) -> None:
        """A position lost while heartbeats come, and its return, said once each; a loss that
        released the vehicle from the formation this tick the failsafe monitor tells."""
        lost = bool(inputs.heard_without_position[i])
        if lost and not self._no_position_said[i]:
            if not released_now:
                self.events("warning", "no position from PX4 while its heartbeats come (GNSS lost?)",
                            self.vehicles[i].id, kind="no_position")
            self._no_position_said[i] = True
        elif inputs.positioned[i] and self._no_position_said[i]:
            self.events("info", "position back", self.vehicles[i].id)
            self._no_position_said[i] = False


async def out_of_offboard_on_the_ground(vehicles: Sequence[Vehicle], orders: FleetOrders) -> None:
    """After landing and disarming, PX4 goes back to the mode last asked for, Offboard, where it
    reports itself not armable: the next flight's preflight would fail (real PX4 SITL). Hold."""
    grounded = [v for v in vehicles if (t := v.telemetry()).mode is FlightMode.OFFBOARD and not t.armed]
    if grounded:
        await orders.hold(grounded)
