"""What is true at the end of a flight, said plainly: "every vehicle landed and disarmed" only when
every vehicle is; otherwise each vehicle that is not, with its last known state and who must land
it (issue 11: fleetctl once said so while a vehicle hovered armed at 5 m)."""

from __future__ import annotations

from collections.abc import Sequence

from fleetctl.flight.events import EventLog
from fleetctl.vehicle import FlightMode, Telemetry, Vehicle

__all__ = ["report_final_states", "vehicle_state"]


def vehicle_state(t: Telemetry) -> str:
    """"armed, in the air at 5.0 m, in hold" and the like."""
    armed = "armed" if t.armed else "disarmed"
    where = f"in the air at {t.alt_rel_m:.1f} m" if t.in_air else "on the ground"
    return f"{armed}, {where}, in {t.mode}"


def report_final_states(vehicles: Sequence[Vehicle], events: EventLog, link_timeout_s: float) -> bool:
    """An event for every vehicle not down and disarmed; True (and one event saying so) if none."""
    now = events.clock.now()
    left = []
    for v in vehicles:
        t = v.telemetry()
        age = now - t.stamp_s
        if age > link_timeout_s:
            seen = "never seen" if t.stamp_s == float("-inf") else f"last seen {age:.0f} s ago {vehicle_state(t)}"
            left.append((v.id, "error", f"no link ({seen}): PX4's own failsafe flies it now; check it and land it"))
        elif t.armed or t.in_air:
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
