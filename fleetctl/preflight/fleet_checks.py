"""Fleet-wide preflight checks: enough vehicles, the formation inside the geofence, where the vehicles
stand, a goto's goal inside the geofence, the links' budget.

Formation: the shape of ``[swarm] law`` at rest (:func:`fleetctl.formation_geometry.formation_extent_m`):
the potential's regular N-gon at equilibrium (eq. 4.9/4.10), circumradius R = d_1 / (2 sin(pi / N))
(d_1 its side), or the lattice law's template; it is flown around the start centre. That its radius
is inside ``[safety] geofence_radius_m`` and ``[swarm] h_des`` below ``[safety] max_altitude_m`` are
load-time rules (``config/rules.py``: a fleet file that breaks them does not load); preflight says
how much room the formation has, and warns when it fills more than 80 % of the fence.

Link budget: what one vehicle needs each way is ``radio_demand.vehicle_demand_b_s`` (message by
message, measured on PX4 SITL's API link: 1.9 kB/s up and 2.5 kB/s down at 20 Hz with PX4's laser).
A default SiK 433 MHz pair (57600 baud serial, 64 kbit/s air; SENSORS.md "Links") carries roughly
7 kB/s in all: one vehicle a link at 20 Hz, and SiK pairs do not share a channel without
multipoint firmware. A ``serial://`` URL at 115200 baud or less (or
with no baud) is taken as a SiK-class radio; faster serial (USB to the autopilot, a companion
UART) and UDP/TCP (Wi-Fi, Ethernet) links are not held to that budget.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence

import numpy as np

from fleetctl.config import FleetConfig
from fleetctl.control.geometry import gnss_distance_matrix_m
from fleetctl.control.goal import Goal, Mode
from fleetctl.control.goto import distance_to_goal_m, goal_outside_fence, swarm_centre_deg
from fleetctl.formation_geometry import formation_extent_m
from fleetctl.geo import LocalFrame
from fleetctl.preflight.radio_demand import fleet_vehicle_demand_b_s
from fleetctl.preflight.vehicle_checks import Check, Status, VehicleSnapshot

__all__ = [
    "SIK_BUDGET_B_S",
    "fleet_checks",
    "goal_check",
    "start_area_checks",
    "link_budget_checks",
    "serial_link",
]

SIK_BUDGET_B_S = 7000.0  # a default SiK 433 MHz pair, both directions together
SIK_MAX_BAUD = 115200
SERIAL_SCHEMES = ("serial", "serial_flowcontrol")
NETWORK_SCHEMES = ("udp", "tcp")  # MAVSDK's udpin://, udpout://, tcpin://, tcpout:// (and udp://, tcp://)


def fleet_checks(
    config: FleetConfig, mode: Mode, connected: Sequence[str], snaps: Mapping[str, VehicleSnapshot]
) -> list[Check]:
    return [
        vehicles_check(config, mode, connected),
        formation_check(config),
        *start_area_checks(config, {vid: (sn.telemetry.lat_deg, sn.telemetry.lon_deg)
                                    for vid, sn in snaps.items() if sn.telemetry.is_valid}),
        *link_budget_checks(config),
    ]


def vehicles_check(config: FleetConfig, mode: Mode, connected: Sequence[str]) -> Check:
    n, total = len(connected), len(config.vehicles)
    have = f"{n} of {total} configured vehicles connected"
    missing = [v.id for v in config.vehicles if v.id not in connected]
    if missing:
        have += f" (missing: {', '.join(missing)})"
    if mode == Mode.TRACK and n < config.track.min_vehicles:
        return Check(
            None,
            "vehicles",
            "fail",
            f"track needs at least {config.track.min_vehicles} vehicles ([track] min_vehicles); {have}",
        )
    if n == 0:
        return Check(None, "vehicles", "fail", have)
    if missing:
        return Check(None, "vehicles", "fail", f"{have}: fleetctl flies the whole fleet or none")
    if n == 1:
        return Check(None, "vehicles", "warn", f"{have}: a single vehicle, no formation")
    return Check(None, "vehicles", "pass", f"{have}, enough for {mode}")


def formation_check(config: FleetConfig) -> Check:
    n = len(config.vehicles) or config.sim.vehicles
    s, sw = config.safety, config.swarm
    side, radius = formation_extent_m(n, sw.law, sw.a, sw.b, sw.c, sw.spacing_m)
    if sw.law == "lattice":
        shape = f"the {n}-vehicle lattice at rest: spacing {side:.2f} m, radius {radius:.2f} m"
    else:
        shape = f"the {n}-vehicle formation at equilibrium (eq. 4.10): side {side:.2f} m, radius {radius:.2f} m"
    fence = f"[safety] geofence_radius_m = {s.geofence_radius_m:g} m"
    status: Status = "warn" if radius > 0.8 * s.geofence_radius_m else "pass"
    room = ": little room inside the fence" if status == "warn" else ""
    return Check(
        None,
        "formation",
        status,
        f"{shape}, inside {fence}; h_des {sw.h_des:g} m below max altitude {s.max_altitude_m:g} m{room}",
    )


def start_area_checks(config: FleetConfig, positions: Mapping[str, tuple[float, float]]) -> list[Check]:
    """The vehicles where they stand (``positions``: latitude and longitude of each one with a valid
    position): inside the fence around their centre, not too close together."""
    if not positions:
        return []
    ids = list(positions)
    lat = np.array([positions[vid][0] for vid in ids])
    lon = np.array([positions[vid][1] for vid in ids])
    ne = LocalFrame(float(lat.mean()), float(lon.mean())).to_ned(lat, lon)[:, :2]
    s = config.safety
    radii = np.linalg.norm(ne, axis=1)
    far = [f"{vid} {r:.1f} m" for vid, r in zip(ids, radii, strict=True) if r > s.geofence_radius_m]
    if far:
        return [Check(None, "start area", "fail",
                      f"outside [safety] geofence_radius_m = {s.geofence_radius_m:g} m of the start centre: "
                      f"{_some(far, len(ids))}")]
    pair = gnss_distance_matrix_m(lat, lon)
    i, j = np.triu_indices(len(ids), 1)
    closest = float(pair[i, j].min()) if len(i) else math.inf
    close = [(float(pair[a, b]), f"{ids[a]}-{ids[b]} {pair[a, b]:.2f} m")
             for a, b in zip(i, j, strict=True) if pair[a, b] < s.min_separation_m]
    if any(d < s.separation_floor_m for d, _ in close):
        return [Check(None, "start area", "fail",
                      f"closer than [safety] separation_floor_m = {s.separation_floor_m:g} m: "
                      f"{_some([t for _, t in close], len(i))}")]
    if close:
        return [Check(None, "start area", "warn",
                      f"closer than [safety] min_separation_m = {s.min_separation_m:g} m: "
                      f"{_some([t for _, t in close], len(i))}")]
    spread = f"closest pair {closest:.1f} m apart" if math.isfinite(closest) else "one vehicle"
    return [Check(None, "start area", "pass", f"every vehicle inside the fence of the start centre; {spread}")]


def _some(named: Sequence[str], of: int, shown: int = 6) -> str:
    """``named``, or at a fleet's scale its first few and how many more (of ``of``)."""
    if len(named) <= shown:
        return ", ".join(named)
    return f"{', '.join(named[:shown])} and {len(named) - shown} more ({len(named)} of {of})"


def goal_check(config: FleetConfig, goal: Goal, positions: Mapping[str, tuple[float, float]]) -> list[Check]:
    """A goto's goal against ``[safety] geofence_radius_m`` about the fleet's centre where it stands
    (``control/goto.py``'s rule, as the flight applies it before arming); none for other missions."""
    if goal.mode is not Mode.GOTO or not positions:
        return []
    centre = swarm_centre_deg([p[0] for p in positions.values()], [p[1] for p in positions.values()])
    fence_m = config.safety.geofence_radius_m
    if message := goal_outside_fence(centre, (goal.lat_deg, goal.lon_deg), fence_m):
        return [Check(None, "goal", "fail", f"{message} ([safety] geofence_radius_m)")]
    distance = distance_to_goal_m(centre[0], centre[1], goal.lat_deg, goal.lon_deg)
    return [Check(None, "goal", "pass", f"the goal is {distance:.0f} m from the fleet, inside the geofence "
                                        f"radius of {fence_m:g} m")]


def serial_link(url: str) -> tuple[str, int | None] | None:
    """(device, baud or None) of a MAVSDK ``serial://`` URL, None for other links."""
    scheme, sep, rest = url.partition("://")
    if not sep or scheme not in SERIAL_SCHEMES:
        return None
    device, colon, baud = rest.rpartition(":")
    if colon and baud.isdigit() and device:
        return device, int(baud)
    return rest, None


def link_budget_checks(config: FleetConfig) -> list[Check]:
    rate = config.mission.rate_hz
    up, down = fleet_vehicle_demand_b_s(config)
    groups: dict[str, list[tuple[str, int | None]]] = {}
    network = []
    for v in config.vehicles:
        link = serial_link(v.url)
        if link is not None:
            groups.setdefault(link[0], []).append((v.id, link[1]))
        elif v.url.startswith(NETWORK_SCHEMES):  # the simulator's vehicles (sim://) have no link to budget
            network.append(v.id)
    out = []
    for device, members in groups.items():
        bauds = [b for _, b in members if b is not None]
        baud = min(bauds) if bauds else None
        ids = ", ".join(vid for vid, _ in members)
        need = len(members) * (up + down)
        speed = f"{baud} baud" if baud else "default baud"
        if baud is not None and baud > SIK_MAX_BAUD:
            capacity, kind = 2 * baud / 10.0, "a fast serial link"
        else:
            capacity, kind = SIK_BUDGET_B_S, "a SiK-class radio"
        budget = (
            f"at {rate:g} Hz {len(members)} vehicle(s) need about {need / 1000:.1f} kB/s "
            f"({up / 1000:.2f} up + {down / 1000:.2f} down each) of the ~{capacity / 1000:.0f} kB/s {kind} carries "
            "(SENSORS.md 'Links')"
        )
        if need > capacity:
            out.append(Check(None, "link budget", "fail", f"{ids} on {device} ({speed}): {budget}: too much"))
        elif len(members) > 1:
            out.append(
                Check(
                    None,
                    "link budget",
                    "warn",
                    f"{ids} share {device} ({speed}): {budget}; SiK pairs do not share a channel without "
                    "multipoint firmware: give each vehicle its own radio pair, or Wi-Fi",
                )
            )
        else:
            out.append(Check(None, "link budget", "pass", f"{ids} on {device} ({speed}): {budget}"))
    if network:
        out.append(Check(None, "link budget", "pass", f"{', '.join(network)} over UDP/TCP: no SiK budget applies"))
    return out
