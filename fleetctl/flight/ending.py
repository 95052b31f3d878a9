"""What is true at the end of a flight, said plainly: "every vehicle landed and disarmed" only when
every vehicle is; otherwise each vehicle that is not, with its last known state and who must land
it (issue 11: fleetctl once said so while a vehicle hovered armed at 5 m)."""

from __future__ import annotations

from collections.abc import Sequence

from fleetctl.clock import Clock
from fleetctl.flight.events import EventLog
from fleetctl.vehicle import FlightMode, Telemetry, Vehicle

__all__ = ["MODE_SETTLE_S", "landed_and_disarmed", "report_final_states", "vehicle_state", "wait_out_of_offboard"]

# PX4 reports its mode in HEARTBEAT, at 1 Hz on a MAVSDK link: a Hold acknowledged at the end is
# still "offboard" in telemetry for up to a second (seen against PX4 SITL, end action hold)
MODE_SETTLE_S = 2.0
POLL_S = 0.1


async def wait_out_of_offboard(vehicles: Sequence[Vehicle], clock: Clock, timeout_s: float = MODE_SETTLE_S) -> None:
    """After the flight nobody flies Offboard: wait (up to ``timeout_s``) until no armed vehicle
    reports it, so that the final report says the mode PX4 is in, not the one it was in."""
    deadline = clock.now() + timeout_s
    while clock.now() < deadline and any(
        (t := v.telemetry()).armed and t.mode is FlightMode.OFFBOARD for v in vehicles
    ):
        await clock.sleep_until(clock.now() + POLL_S)


def vehicle_state(t: Telemetry) -> str:
    """ "armed, in the air at 5.0 m, in hold" and the like."""
    armed = "armed" if t.armed else "disarmed"
    where = f"in the air at {t.alt_rel_m:.1f} m" if t.in_air else "on the ground"
    return f"{armed}, {where}, in {t.mode}"


def landed_and_disarmed(linked: bool, armed: bool, in_air: bool) -> bool:
    """The rule behind "every vehicle landed and disarmed", for the end's events and ``--json``: a
    vehicle counts only if its telemetry is fresh (a silent one may be anywhere)."""
    return linked and not armed and not in_air


def report_final_states(vehicles: Sequence[Vehicle], events: EventLog, link_timeout_s: float) -> bool:
    """An event for every vehicle not down and disarmed; True (and one event saying so) if none."""
    now = events.clock.now()
    left = []
    for v in vehicles:
        t = v.telemetry()
        age = now - t.stamp_s
        if landed_and_disarmed(age <= link_timeout_s, t.armed, t.in_air):
            continue
        if age > link_timeout_s:
            seen = "never seen" if t.stamp_s == float("-inf") else f"last seen {age:.0f} s ago {vehicle_state(t)}"
            left.append((v.id, "error", f"no link ({seen}): PX4's own failsafe flies it now; check it and land it"))
        else:
            if t.mode is FlightMode.MANUAL:
                owner = "in a pilot's mode: the pilot must land it"
            else:
                owner = "fleetctl leaves it so: land it from a ground station or its radio"
            left.append((v.id, "warning", f"{vehicle_state(t)}; {owner}"))
    if not left:
        events("info", "every vehicle landed and disarmed")
        return True
    for vid, level, text in left:
        events(level, f"at the end: {text}", vid)
    return False
