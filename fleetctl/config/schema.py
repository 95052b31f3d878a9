"""The fleet file's shape: one frozen dataclass a section, and :class:`FleetConfig` holding them all.

Defaults are the thesis's table 5.1 where the thesis gives one; the README documents every key and
``configs/sim.toml`` spells out the built-in defaults. Each field says what a value must satisfy
(``fields.opt``), so :func:`~fleetctl.config.fields.build` validates every section alike; the
``[preflight]`` section is ``preflight.py``'s, loading ``loading.py``'s.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, fields
from typing import Any

from fleetctl.config.actions import BatteryAction, FleetAction
from fleetctl.config.fields import (
    FRACTION,
    LATITUDE,
    LONGITUDE,
    NON_NEGATIVE,
    PERCENTAGE,
    POSITIVE,
    PROBABILITY,
    at_least,
    opt,
)
from fleetctl.config.preflight import PreflightConfig

__all__ = [  # the whole file, then its sections in the order of SECTIONS
    "SECTIONS", "FleetConfig", "MissionConfig", "VehicleConfig", "TargetConfig", "SwarmConfig", "TrackConfig",
    "YawConfig", "SafetyConfig", "SimConfig", "ACTIONS", "PX4_FENCE_ACTIONS", "SIM_VEHICLES", "TRACK_LAWS",
]


ACTIONS = (FleetAction.HOLD, FleetAction.LAND)  # a fleet action that is not "continue"


@dataclass(frozen=True, slots=True)
class MissionConfig:
    """``[mission]``: the loop's rate, the end action, and how long each phase may take."""

    rate_hz: float = opt(20.0, POSITIVE)
    end_action: FleetAction = opt(FleetAction.LAND, choices=ACTIONS)
    connect_timeout_s: float = opt(60.0, POSITIVE)
    climb_timeout_s: float = opt(40.0, POSITIVE)
    climb_tolerance_m: float = opt(0.3, POSITIVE)  # every vehicle this close to h_des ends the climb
    arrival_radius_m: float = opt(1.0, POSITIVE)  # goto: the centre within this of the goal ...
    arrival_hold_s: float = opt(3.0, NON_NEGATIVE)  # ... for this long means "arrived"
    landed_timeout_s: float = opt(60.0, POSITIVE)  # how long the end action may take
    forward_url: str = opt("")  # a ground station every vehicle's MAVLink is forwarded to ("": none); --forward


@dataclass(frozen=True, slots=True)
class VehicleConfig:
    """One ``[[vehicles]]`` entry: id, MAVSDK URL, laser and UWB module (pyserial URLs), UWB node id."""

    id: str = opt("")
    url: str = opt("")
    laser: str = opt("mavlink")
    uwb: str = opt("")
    uwb_node: int = opt(-1)


@dataclass(frozen=True, slots=True)
class TargetConfig:
    """``[target]``: the reference body's UWB tag."""

    uwb_node: int = opt(9)
    altitude_m: float = opt(0.0, NON_NEGATIVE)  # the body's height above the ground


SWARM_LAWS = ("potential", "lattice")  # [swarm] law: the thesis's (eq. 4.5-4.8), or control/lattice.py


@dataclass(frozen=True, slots=True)
class SwarmConfig:
    """``[swarm]``: the formation law; the potential's a, b, c (eq. 4.6-4.10) and the altitude law's
    k_h, h_des (eq. 4.7), thesis table 5.1; the lattice law's spacing_m and k_s (control/lattice.py)."""

    law: str = opt("potential", choices=SWARM_LAWS)
    a: float = opt(0.1, POSITIVE)
    b: float = opt(1.5, POSITIVE)
    c: float = opt(50.0, POSITIVE)
    k_h: float = opt(1.0, POSITIVE)
    h_des: float = opt(5.0, POSITIVE)
    spacing_m: float = opt(5.0, POSITIVE)  # lattice: every vehicle's nearest-neighbour distance
    k_s: float = opt(0.15, POSITIVE)  # lattice: speed per metre of an edge's length error, 1/s


SIM_VEHICLES = ("first-order", "px4-sih", "px4-generic")  # sim/px4_vehicle.py SimVehicle's values
TRACK_LAWS = ("thesis", "feedforward")  # [track] law: eq. 4.14-4.15, or control/feedforward.py


@dataclass(frozen=True, slots=True)
class TrackConfig:
    """``[track]``: the goto gain k_p (eq. 4.13), UWB tracking's beta, gamma (eq. 4.14, 4.15), v_max;
    the tracking law, and when the feed-forward tracker trusts the body's estimate (docs/control.md)."""

    k_p: float = opt(0.05, POSITIVE)
    beta: float = opt(4.0, POSITIVE)
    gamma: float = opt(50.0, POSITIVE)
    v_max: float = opt(5.0, POSITIVE)
    min_vehicles: int = opt(3, at_least(3))
    law: str = opt("thesis", choices=TRACK_LAWS)
    ff_max_sigma_m: float = opt(0.15, POSITIVE)  # feedforward: a less certain estimate is not used
    ff_nlos_holdoff_s: float = opt(0.5, NON_NEGATIVE)  # ... nor for this long after signs of NLOS ranges
    ff_smoothing_s: float = opt(0.0, NON_NEGATIVE)  # low-pass on the estimated velocity and acceleration (0: none)
    ff_accel_lead_s: float = opt(0.0, NON_NEGATIVE)  # times the estimated acceleration, added (0: none)
    ff_manoeuvre_s: float = opt(5.0, POSITIVE)  # low-pass on the IMM's manoeuvre probability
    ff_max_manoeuvre: float = opt(0.3, PROBABILITY)  # above it (low-passed) the body is unpredictable: thesis law
    ff_handover_ticks: int = opt(5, at_least(1))  # the thesis law takes over with the feed-forward this many ticks old
    ff_hold_integral_above: float = opt(0.5, PROBABILITY)  # the integral holds while the manoeuvre probability is above
    ff_noise_gain: float = opt(0.5, FRACTION)  # the correction's gain at zero error, a fraction of eq. 4.14's
    ff_noise_band_m_s: float = opt(0.4, NON_NEGATIVE)  # |P| from which it has its full gain (0: always full)


@dataclass(frozen=True, slots=True)
class YawConfig:
    """``[yaw]``: the yaw law's gain rho and speed threshold v_th (eq. 4.16-4.18)."""

    rho: float = opt(1.0, NON_NEGATIVE)
    v_th: float = opt(0.5, NON_NEGATIVE)


# GF_ACTION 2 Hold or 5 Land; not Return: RTL climbs to RTL_RETURN_ALT
PX4_FENCE_ACTIONS = (FleetAction.HOLD, FleetAction.LAND)


@dataclass(frozen=True, slots=True)
class SafetyConfig:
    """``[safety]``: limits and failsafe actions (DESIGN.md "Safety")."""

    max_speed_h_m_s: float = opt(5.0, POSITIVE)
    max_speed_v_m_s: float = opt(2.0, POSITIVE)
    max_accel_m_s2: float = opt(3.0, POSITIVE)
    min_separation_m: float = opt(2.0, POSITIVE)  # closer: repulsive override and a warning
    separation_floor_m: float = opt(1.0, POSITIVE)  # closer: every vehicle holds
    uwb_gnss_margin_m: float = opt(1.0, POSITIVE)
    geofence_radius_m: float = opt(200.0, POSITIVE)
    max_altitude_m: float = opt(30.0, POSITIVE)
    min_altitude_m: float = opt(1.0, POSITIVE)  # the mission's floor: lower (by laser or PX4), the vehicle holds
    laser_alt_margin_m: float = opt(3.5, POSITIVE)  # laser and PX4's altitude apart by more: the laser is distrusted
    min_battery_pct: float = opt(25.0, PERCENTAGE)
    link_timeout_s: float = opt(1.0, POSITIVE)
    watchdog_timeout_s: float = opt(0.3, POSITIVE)  # no completed tick this long: zero velocity, then Hold
    sensor_timeout_s: float = opt(0.5, POSITIVE)
    uwb_gate_m: float = opt(0.25, POSITIVE)  # innovation gate of the UWB outlier filter
    target_lost_timeout_s: float = opt(5.0, POSITIVE)  # track: no target ranges this long -> on_sensor_loss
    on_link_loss: FleetAction = opt(FleetAction.HOLD)  # what the rest of the fleet does
    on_sensor_loss: FleetAction = opt(FleetAction.HOLD, choices=ACTIONS)  # when the target ranges are lost
    on_low_battery: BatteryAction = opt(BatteryAction.LAND)  # land that vehicle, or all
    on_geofence: FleetAction = opt(FleetAction.HOLD, choices=ACTIONS)  # after every vehicle held at the fence
    # PX4's own fence (GF_ACTION, config/px4_fence.py): what PX4 does when fleetctl's fence did not hold
    px4_fence_action: FleetAction = opt(FleetAction.HOLD, choices=PX4_FENCE_ACTIONS)
    # a fleet-wide Hold (a failsafe, the first Ctrl-C) lasts this long, then every vehicle lands:
    # time to look and to take over with a radio, not an open-ended hover on a draining battery
    held_timeout_s: float = opt(30.0, POSITIVE)


@dataclass(frozen=True, slots=True)
class SimConfig:
    """The built-in simulator: where it flies, and its vehicle and sensor models."""

    origin_lat: float = opt(45.0628, LATITUDE)  # Politecnico di Torino, where the thesis was done
    origin_lon: float = opt(7.6621, LONGITUDE)
    origin_alt_m: float = opt(240.0)
    vehicles: int = opt(4, at_least(1))  # when [[vehicles]] is absent
    gnss: str = opt("rtk", choices=("rtk", "standard"))
    gnss_sigma_h_m: float = opt(math.nan, NON_NEGATIVE)  # NaN: 0.05 for rtk, 1.0 for standard
    gnss_sigma_v_m: float = opt(math.nan, NON_NEGATIVE)  # NaN: 0.1 for rtk, 2.0 for standard
    gnss_tau_s: float = opt(math.nan, NON_NEGATIVE)  # error correlation time; NaN: 0 (white) rtk, 30 standard
    laser_sigma_m: float = opt(0.02, NON_NEGATIVE)
    laser_rate_hz: float = opt(20.0, POSITIVE)
    uwb_sigma_m: float = opt(0.05, NON_NEGATIVE)
    uwb_rate_hz: float = opt(20.0, POSITIVE)
    uwb_nlos_prob: float = opt(0.02, PROBABILITY)
    uwb_nlos_bias_min_m: float = opt(0.3, NON_NEGATIVE)
    uwb_nlos_bias_max_m: float = opt(1.5, NON_NEGATIVE)
    uwb_dropout_prob: float = opt(0.0, PROBABILITY)
    uwb_max_range_m: float = opt(100.0, POSITIVE)  # no UWB reading between nodes farther apart (sim/sensors.py)
    # the vehicles' law (sim/px4_vehicle.py SimVehicle): first-order (velocity_tau_s, max_accel_m_s2),
    # or PX4's velocity loop on SIH's body (px4-sih) or a generic quad's (px4-generic)
    vehicle: str = opt("first-order", choices=SIM_VEHICLES)
    velocity_tau_s: float = opt(0.3, POSITIVE)
    max_accel_m_s2: float = opt(4.0, POSITIVE)
    # The PX4 vehicle's parameters by PX4's names; NaN: the vehicle's preset (sim/px4_vehicle.py PRESETS)
    mpc_xy_vel_p_acc: float = opt(math.nan, POSITIVE)
    mpc_xy_vel_i_acc: float = opt(math.nan, NON_NEGATIVE)
    mpc_xy_vel_d_acc: float = opt(math.nan, NON_NEGATIVE)
    mpc_z_vel_p_acc: float = opt(math.nan, POSITIVE)
    mpc_z_vel_i_acc: float = opt(math.nan, NON_NEGATIVE)
    mpc_z_vel_d_acc: float = opt(math.nan, NON_NEGATIVE)
    mpc_tiltmax_air: float = opt(math.nan, (lambda v: 0 < v <= 89, "an angle in (0, 89] degrees"))
    mpc_thr_min: float = opt(math.nan, (lambda v: 0 <= v < 1, "a thrust fraction in [0, 1)"))
    mpc_thr_max: float = opt(math.nan, FRACTION)
    mpc_thr_hover: float = opt(math.nan, (lambda v: 0 < v < 1, "a thrust fraction in (0, 1)"))
    mpc_thr_xy_marg: float = opt(math.nan, (lambda v: 0 <= v < 1, "a thrust fraction in [0, 1)"))
    mpc_veld_lp: float = opt(math.nan, NON_NEGATIVE)  # Hz, 0: no filter
    attitude_tau_s: float = opt(math.nan, POSITIVE)  # the tilt's lag behind the controller's
    thrust_tau_s: float = opt(math.nan, POSITIVE)  # the collective thrust's (SIH_T_TAU)
    sih_mass: float = opt(math.nan, POSITIVE)  # kg
    sih_kdv: float = opt(math.nan, NON_NEGATIVE)  # linear drag, N/(m/s)
    yaw_tau_s: float = opt(0.3, POSITIVE)
    max_yaw_rate_deg_s: float = opt(90.0, POSITIVE)
    physics_dt_s: float = opt(0.01, POSITIVE)
    battery_start_pct: float = opt(100.0, PERCENTAGE)
    battery_drain_pct_s: float = opt(0.05, NON_NEGATIVE)  # while airborne

    @property
    def gnss_sigma_h(self) -> float:
        return _or(self.gnss_sigma_h_m, 0.05 if self.gnss == "rtk" else 1.0)

    @property
    def gnss_sigma_v(self) -> float:
        return _or(self.gnss_sigma_v_m, 0.1 if self.gnss == "rtk" else 2.0)

    @property
    def gnss_tau(self) -> float:
        return _or(self.gnss_tau_s, 0.0 if self.gnss == "rtk" else 30.0)


def _or(value: float, default: float) -> float:
    return default if math.isnan(value) else value


@dataclass(frozen=True, slots=True)
class FleetConfig:
    mission: MissionConfig = field(default_factory=MissionConfig)
    vehicles: tuple[VehicleConfig, ...] = ()
    target: TargetConfig = field(default_factory=TargetConfig)
    swarm: SwarmConfig = field(default_factory=SwarmConfig)
    track: TrackConfig = field(default_factory=TrackConfig)
    yaw: YawConfig = field(default_factory=YawConfig)
    safety: SafetyConfig = field(default_factory=SafetyConfig)
    sim: SimConfig = field(default_factory=SimConfig)
    preflight: PreflightConfig = field(default_factory=PreflightConfig)
    source: str = "built-in defaults"

    @property
    def vehicle_ids(self) -> tuple[str, ...]:
        if self.vehicles:
            return tuple(v.id for v in self.vehicles)
        return tuple(f"v{i}" for i in range(self.sim.vehicles))

    def as_dict(self) -> dict[str, Any]:
        """Plain data for the flight log header."""
        out: dict[str, Any] = {}
        for name in SECTIONS:
            section = getattr(self, name)
            out[name] = {f.name: _json_value(getattr(section, f.name)) for f in fields(section)}
        out["vehicles"] = [{f.name: getattr(v, f.name) for f in fields(v)} for v in self.vehicles]
        return out


def _json_value(value: Any) -> Any:
    return None if isinstance(value, float) and math.isnan(value) else value


SECTIONS: dict[str, type] = {
    "mission": MissionConfig,
    "target": TargetConfig,
    "swarm": SwarmConfig,
    "track": TrackConfig,
    "yaw": YawConfig,
    "safety": SafetyConfig,
    "sim": SimConfig,
    "preflight": PreflightConfig,
}
