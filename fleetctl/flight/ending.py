"""What is true at the end of a flight, said plainly: "every vehicle landed and disarmed" only when
every vehicle is; otherwise each vehicle that is not, with what PX4 last said of it (armed, in the
air or landed, its mode) and who must land it. A vehicle counts as down only while its link lives
(a silent one may be anywhere); one whose position is lost but whose heartbeats come is judged on
those (GNSS lost: PX4 landed it and says so).

A flight ended as planned when every vehicle is landed and disarmed, or, for ``end_action =
"hold"``, holding in the air (or down) under fleetctl's command."""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass

from fleetctl.clock import Clock
from fleetctl.flight.events import EventLog
from fleetctl.flight.inputs import is_linked
from fleetctl.vehicle import FlightMode, Telemetry, Vehicle

__all__ = [
    "MODE_SETTLE_S",
    "VehicleEnd",
    "landed_and_disarmed",
    "report_final_states",
    "vehicle_end",
    "vehicle_state",
    "wait_disarmed_on_the_ground",
    "wait_out_of_offboard",
    "wait_until",
]

# PX4 reports its mode in HEARTBEAT, at 1 Hz on a MAVSDK link: a Hold acknowledged at the end is
# still "offboard" in telemetry for up to a second (seen against PX4 SITL, end action hold)
MODE_SETTLE_S = 2.0
POLL_S = 0.1


async def wait_until(
    vehicles: Sequence[Vehicle], clock: Clock, settled: Callable[[Telemetry], bool], timeout_s: float = MODE_SETTLE_S
) -> None:
    """Wait (up to ``timeout_s``) until every vehicle's telemetry is ``settled``: PX4 tells its mode
    and arming state in HEARTBEAT, once a second, so the end's report waits for what PX4 is now."""
    deadline = clock.now() + timeout_s
    while clock.now() < deadline and not all(settled(v.telemetry()) for v in vehicles):
        await clock.sleep_until(clock.now() + POLL_S)


async def wait_out_of_offboard(vehicles: Sequence[Vehicle], clock: Clock, timeout_s: float = MODE_SETTLE_S) -> None:
    """After the flight nobody flies Offboard: no armed vehicle reports it."""
    await wait_until(vehicles, clock, lambda t: not (t.armed and t.mode is FlightMode.OFFBOARD), timeout_s)


async def wait_disarmed_on_the_ground(vehicles: Sequence[Vehicle], clock: Clock) -> None:
    """After a refused arm, the ones disarmed again say so (seen: the outcome read them armed)."""
    await wait_until(vehicles, clock, lambda t: t.in_air or not t.armed)


def vehicle_state(t: Telemetry) -> str:
    """ "armed, in the air at 5.0 m, in hold" and the like."""
    armed = "armed" if t.armed else "disarmed"
    where = f"in the air at {t.alt_rel_m:.1f} m" if t.in_air else "on the ground"
    return f"{armed}, {where}, in {t.mode}"


def landed_and_disarmed(linked: bool, armed: bool, in_air: bool) -> bool:
    """The rule behind "every vehicle landed and disarmed", for the end's events and ``--json``: a
    vehicle counts only if its link lives (a silent one may be anywhere)."""
    return linked and not armed and not in_air


@dataclass(frozen=True, slots=True)
class VehicleEnd:
    """One vehicle at the end: ``as_planned`` (down, or holding for a hold end); else the event's
    level and text."""

    as_planned: bool
    level: str = "info"
    text: str = ""


def vehicle_end(t: Telemetry, now_s: float, link_timeout_s: float, hold_end: bool) -> VehicleEnd:
    linked = is_linked(t, now_s, link_timeout_s)
    if landed_and_disarmed(linked, t.armed, t.in_air):
        return VehicleEnd(True)
    if not linked:
        last = max(t.stamp_s, t.heartbeat_stamp_s)
        seen = "never seen" if last == float("-inf") else f"last seen {now_s - last:.0f} s ago {vehicle_state(t)}"
        return VehicleEnd(False, "error", f"no link ({seen}): PX4's own failsafe flies it now; check it and land it")
    no_position = "" if now_s - t.stamp_s <= link_timeout_s else "no position, "
    if t.mode is FlightMode.MANUAL:
        owner = "in a pilot's mode: the pilot must land it"
    else:
        owner = "fleetctl leaves it so: land it from a ground station or its radio"
    held = hold_end and t.armed and t.in_air and t.mode is FlightMode.HOLD
    return VehicleEnd(held, "info" if held else "warning", f"{no_position}{vehicle_state(t)}; {owner}")


def report_final_states(vehicles: Sequence[Vehicle], events: EventLog, link_timeout_s: float, hold_end: bool) -> bool:
    """An event for every vehicle not as planned; True (and one event saying so) if every one is."""
    now = events.clock.now()
    ends = [(v.id, vehicle_end(v.telemetry(), now, link_timeout_s, hold_end)) for v in vehicles]
    told = [(vid, e) for vid, e in ends if e.text]  # every vehicle not down, held ones too
    if not told:
        events("info", "every vehicle landed and disarmed")
    with events.batch():
        for vid, e in told:
            events(e.level, f"at the end: {e.text}", vid)
    return all(e.as_planned for _, e in ends)
