"""One tick of control for the whole fleet: the laws of this package composed (eq. 4.1).

Pure: the fleet's state and the laws' state in, the commands and the next laws' state out. No I/O,
no clock, no asyncio; ``mission.py`` gathers the state and sends the commands.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np
from numpy.typing import NDArray

from fleetctl.control.feedforward import (
    FEEDFORWARD,
    BodyEstimate,
    FeedforwardGains,
    FeedforwardState,
    correction_ranges,
    feedforward_tracking_ne,
)
from fleetctl.control.finite import nan_to_zero
from fleetctl.control.gains import ControlParams, SwarmGains, TrackGains, YawGains, formation_pair_distances_m
from fleetctl.control.geometry import bearing_matrix_deg, horizontal_distance_m, unit_vectors_ne
from fleetctl.control.goal import Goal, Mode
from fleetctl.control.goto import goto_velocity_ne, swarm_centre_deg
from fleetctl.control.lattice import LatticeGains, LatticeState, lattice_velocity_ne
from fleetctl.control.limits import CommandLimits, limit_velocity_command
from fleetctl.control.separation import guarded_distance_m, separation_override_ne
from fleetctl.control.swarm import altitude_velocity_up, swarm_velocity_horizontal
from fleetctl.control.tracking import (
    TrackingState,
    tracking_pair_scale,
    tracking_proportional_ne,
    tracking_velocity_ne,
)
from fleetctl.control.yaw import YawState, yaw_rate_deg_s, yaw_setpoints_deg

__all__ = [
    "BodyEstimate",
    "CommandLimits",
    "ControlOutput",
    "ControlParams",
    "FeedforwardGains",
    "FleetState",
    "Goal",
    "LatticeGains",
    "LawState",
    "Mode",
    "SwarmGains",
    "TrackGains",
    "YawGains",
    "climb_step",
    "control_step",
    "formation_pair_distances_m",
]


@dataclass(frozen=True, slots=True)
class FleetState:
    """What the laws see of the fleet in one tick; arrays indexed by vehicle (formation order).

    ``height_m``: height above the ground (laser, or the autopilot's relative altitude where the
    laser has no valid reading). ``pair_range_m[i, j]``: fused UWB range of the pair, NaN where
    none is fresh. ``gnss_distance_m[i, j]``: horizontal distance from GNSS. ``target_range_m[i]``:
    UWB range from vehicle i to the body's tag, NaN where stale. ``active``: vehicles that take
    part in the laws this tick (linked, in offboard). ``target_estimate``: the body's estimate
    this tick (track; None without one), for the feed-forward tracker.
    """

    lat_deg: NDArray[np.float64]
    lon_deg: NDArray[np.float64]
    height_m: NDArray[np.float64]
    heading_deg: NDArray[np.float64]
    pair_range_m: NDArray[np.float64]
    gnss_distance_m: NDArray[np.float64]
    target_range_m: NDArray[np.float64]
    active: NDArray[np.bool_]
    target_estimate: BodyEstimate | None = None


@dataclass(frozen=True, slots=True)
class LawState:
    tracking: TrackingState
    yaw: YawState
    command_ned_m_s: NDArray[np.float64]  # the previous tick's commands, for eq. 2.19-2.20
    formation: LatticeState = field(default_factory=LatticeState)  # the lattice law's slots
    feedforward: FeedforwardState = field(default_factory=FeedforwardState)  # the feed-forward tracker's

    @classmethod
    def initial(cls, heading_deg: NDArray[np.float64]) -> LawState:
        n = len(heading_deg)
        return cls(TrackingState(), YawState(tuple(float(h) for h in heading_deg)), np.zeros((n, 3)))


@dataclass(frozen=True, slots=True)
class ControlOutput:
    command_ned_m_s: NDArray[np.float64]  # N x 3, after saturation
    yaw_deg: NDArray[np.float64]  # N absolute yaw setpoints
    track_ne_m_s: NDArray[np.float64]  # the common tracking velocity (goto or track), 2
    horizontal_distance_m: NDArray[np.float64]  # N x N, what the swarm law used
    gnss_fallback: NDArray[np.bool_]  # N x N, pairs that used the GNSS distance
    uwb_distance_m: NDArray[np.float64]  # N x N, horizontal UWB distance (eq. 4.4), NaN where none
    separation_override: NDArray[np.bool_]  # N, vehicles whose command the separation guard replaced
    goal_distance_m: float  # goto: distance from the centre to the goal; NaN otherwise
    tracking_ranges_ok: bool  # track: enough fresh tag ranges to track
    tracking_law: str = ""  # track: the law that acted this tick ("thesis" or "feedforward"); "" otherwise
    tracking_distrust: str = ""  # track, feedforward law: why the thesis law acted this tick; "" otherwise


def pair_distances_m(state: FleetState) -> tuple[NDArray[np.float64], NDArray[np.bool_]]:
    """Horizontal pair distances from UWB and lasers (eq. 4.4), GNSS where no UWB is fresh or
    where the range is shorter than the height difference allows."""
    h = state.height_m
    uwb = horizontal_distance_m(state.pair_range_m, h[:, None], h[None, :])
    fallback = ~np.isfinite(uwb)
    np.fill_diagonal(fallback, False)
    return np.where(fallback, state.gnss_distance_m, nan_to_zero(uwb)), fallback


def control_step(
    state: FleetState, laws: LawState, params: ControlParams, goal: Goal, dt_s: float
) -> tuple[ControlOutput, LawState]:
    """v_i = v_swarm,i + v_track (eq. 4.1), saturated (eq. 2.19-2.21), with the yaw law."""
    sw, tr, yw, sf = params.swarm, params.track, params.yaw, params.limits
    active = state.active
    unit = unit_vectors_ne(bearing_matrix_deg(state.lat_deg, state.lon_deg))
    distance, fallback = pair_distances_m(state)

    tracking, feedforward, law, distrust = laws.tracking, laws.feedforward, "", ""
    goal_distance = float("nan")
    ranges_ok = True
    if goal.mode is Mode.GOTO and active.any():
        lat_c, lon_c = swarm_centre_deg(state.lat_deg[active], state.lon_deg[active])
        track, goal_distance = goto_velocity_ne(lat_c, lon_c, goal.lat_deg, goal.lon_deg, tr.k_p, tr.v_max)
    elif goal.mode is Mode.TRACK:
        valid = active & np.isfinite(state.target_range_m)
        ranges_ok = int(valid.sum()) >= tr.min_vehicles
        if tr.law == FEEDFORWARD:
            valid = correction_ranges(valid, state.target_estimate, tr.feedforward.min_ranges)
        p = tracking_proportional_ne(state.target_range_m, unit, tr.beta, valid)
        p = p * tracking_pair_scale(int(active.sum()))
        if tr.law == FEEDFORWARD:
            track, tracking, feedforward = feedforward_tracking_ne(
                p, tracking, feedforward, state.target_estimate, tr.feedforward,
                gamma=tr.gamma, v_max=tr.v_max, ranges_ok=ranges_ok, dt_s=dt_s,
            )  # fmt: skip
            law, distrust = feedforward.law, feedforward.distrust
        else:
            track, tracking = tracking_velocity_ne(p, laws.tracking, tr.gamma, tr.v_max, ranges_ok)
            law = "thesis"
    else:
        track = np.zeros(2)

    horizontal, formation = _formation_velocity_ne(state, laws.formation, params, track, distance, unit)
    swarm = np.column_stack([horizontal, -altitude_velocity_up(state.height_m, sw.h_des, sw.k_h)])  # eq. 4.8

    desired = swarm + np.append(track, 0.0)[None, :]
    command = limit_velocity_command(desired, laws.command_ned_m_s, dt_s, sf)
    uwb, pushed = _keep_apart(command, state, distance, fallback, unit, params)
    heading_from = track  # eq. 4.16; the feed-forward tracker: the smoothed body velocity it used
    if law == FEEDFORWARD and feedforward.velocity_ne is not None:
        heading_from = np.array(feedforward.velocity_ne)
    rate = yaw_rate_deg_s(heading_from, state.heading_deg, yw.rho, yw.v_th)
    yaw = yaw_setpoints_deg(laws.yaw, np.where(active, rate, 0.0), dt_s)
    output = ControlOutput(
        command_ned_m_s=command,
        yaw_deg=np.array(yaw.setpoint_deg),
        track_ne_m_s=track,
        horizontal_distance_m=distance,
        gnss_fallback=fallback,
        uwb_distance_m=uwb,
        separation_override=pushed,
        goal_distance_m=goal_distance,
        tracking_ranges_ok=ranges_ok,
        tracking_law=law,
        tracking_distrust=distrust,
    )
    return output, LawState(tracking, yaw, command, formation, feedforward)


def _formation_velocity_ne(
    state: FleetState,
    formation: LatticeState,
    params: ControlParams,
    track: NDArray[np.float64],
    distance: NDArray[np.float64],
    unit: NDArray[np.float64],
) -> tuple[NDArray[np.float64], LatticeState]:
    """The formation law's horizontal velocity, N x 2, from the pair distances (eq. 4.4) and unit
    vectors (eq. 4.3): the potential (eq. 4.6) or the lattice, which forms within the speed that
    ``track`` (go-to or tracking) leaves it."""
    sw, sf = params.swarm, params.limits
    if sw.law == "lattice" and sw.lattice is not None:
        room = max(sf.max_speed_h_m_s - float(np.linalg.norm(track)), 0.2 * sf.max_speed_h_m_s)
        return lattice_velocity_ne(
            distance, unit, state.lat_deg, state.lon_deg, state.active, gains=sw.lattice, state=formation,
            max_speed_m_s=room,
        )  # fmt: skip
    return swarm_velocity_horizontal(distance, unit, sw.a, sw.b, sw.c, state.active), formation


def climb_step(state: FleetState, laws: LawState, params: ControlParams, dt_s: float) -> tuple[ControlOutput, LawState]:
    """Takeoff: only the altitude law (eq. 4.7), headings held, and the separation guard (vehicles
    that started close are pushed apart on the way up, as in the mission)."""
    sf, sw = params.limits, params.swarm
    desired = np.zeros((len(state.height_m), 3))
    desired[:, 2] = -altitude_velocity_up(state.height_m, sw.h_des, sw.k_h)
    command = limit_velocity_command(desired, laws.command_ned_m_s, dt_s, sf)
    unit = unit_vectors_ne(bearing_matrix_deg(state.lat_deg, state.lon_deg))
    distance, fallback = pair_distances_m(state)
    uwb, pushed = _keep_apart(command, state, distance, fallback, unit, params)
    output = ControlOutput(
        command_ned_m_s=command,
        yaw_deg=np.array(laws.yaw.setpoint_deg),
        track_ne_m_s=np.zeros(2),
        horizontal_distance_m=distance,
        gnss_fallback=fallback,
        uwb_distance_m=uwb,
        separation_override=pushed,
        goal_distance_m=float("nan"),
        tracking_ranges_ok=True,
    )
    return output, replace(laws, command_ned_m_s=command)


def _keep_apart(
    command: NDArray[np.float64],
    state: FleetState,
    distance: NDArray[np.float64],
    fallback: NDArray[np.bool_],
    unit: NDArray[np.float64],
    params: ControlParams,
) -> tuple[NDArray[np.float64], NDArray[np.bool_]]:
    """The separation guard on ``command`` (in place): pairs closer than ``min_separation_m`` by
    either GNSS or UWB are pushed apart; inactive vehicles get zero. Returns the UWB-derived pair
    distances (NaN where GNSS stood in) and the vehicles whose command was replaced."""
    active = state.active
    uwb = np.where(fallback, np.nan, distance)
    np.fill_diagonal(uwb, np.nan)
    push, pushed = separation_override_ne(
        guarded_distance_m(state.gnss_distance_m, uwb),
        unit,
        params.min_separation_m,
        params.limits.max_speed_h_m_s,
        active,
    )
    command[pushed, :2] = push[pushed]
    command[~active] = 0.0
    return uwb, pushed
