"""The fleet file (TOML), validated once at start into frozen objects.

Every section is a frozen dataclass whose defaults are the thesis's table 5.1 where the thesis
gives one. Loading refuses unknown keys, wrong types and impossible values with a
:class:`ConfigError` that names the file, the key and what was expected. The README documents
every key; ``configs/sim.toml`` spells out the built-in defaults.
"""

from __future__ import annotations

import math
import tomllib
import types
import typing
from collections.abc import Callable, Mapping
from dataclasses import MISSING, dataclass, field, fields
from pathlib import Path
from typing import Any

from fleetctl.config.preflight import PreflightConfig

__all__ = [
    "ConfigError",
    "FleetConfig",
    "MissionConfig",
    "PreflightConfig",
    "SafetyConfig",
    "SimConfig",
    "SwarmConfig",
    "TargetConfig",
    "TrackConfig",
    "VehicleConfig",
    "YawConfig",
    "default_config",
    "load_config",
]


class ConfigError(ValueError):
    """A fleet file, or a value given on the command line, is not acceptable."""


Check = tuple[Callable[[Any], bool], str]
POSITIVE: Check = (lambda v: v > 0, "a number > 0")
NON_NEGATIVE: Check = (lambda v: v >= 0, "a number >= 0")
PROBABILITY: Check = (lambda v: 0 <= v <= 1, "a probability in [0, 1]")
LATITUDE: Check = (lambda v: -90 <= v <= 90, "a latitude in [-90, 90] degrees")
LONGITUDE: Check = (lambda v: -180 <= v <= 180, "a longitude in [-180, 180] degrees")


def _opt(default: Any, check: Check | None = None, choices: tuple[str, ...] = ()) -> Any:
    return field(default=default, metadata={"check": check, "choices": choices})


@dataclass(frozen=True, slots=True)
class MissionConfig:
    rate_hz: float = _opt(20.0, POSITIVE)
    end_action: str = _opt("land", choices=("land", "hold"))
    connect_timeout_s: float = _opt(60.0, POSITIVE)
    climb_timeout_s: float = _opt(40.0, POSITIVE)
    climb_tolerance_m: float = _opt(0.3, POSITIVE)  # every vehicle this close to h_des ends the climb
    arrival_radius_m: float = _opt(1.0, POSITIVE)  # goto: the centre within this of the goal ...
    arrival_hold_s: float = _opt(3.0, NON_NEGATIVE)  # ... for this long means "arrived"
    landed_timeout_s: float = _opt(60.0, POSITIVE)  # how long the end action may take


@dataclass(frozen=True, slots=True)
class VehicleConfig:
    id: str = _opt("")
    url: str = _opt("")
    laser: str = _opt("mavlink")
    uwb: str = _opt("")
    uwb_node: int = _opt(-1)


@dataclass(frozen=True, slots=True)
class TargetConfig:
    uwb_node: int = _opt(9)
    altitude_m: float = _opt(0.0, NON_NEGATIVE)  # the body's height above the ground


@dataclass(frozen=True, slots=True)
class SwarmConfig:
    a: float = _opt(0.1, POSITIVE)
    b: float = _opt(1.5, POSITIVE)
    c: float = _opt(50.0, POSITIVE)
    k_h: float = _opt(1.0, POSITIVE)
    h_des: float = _opt(5.0, POSITIVE)


@dataclass(frozen=True, slots=True)
class TrackConfig:
    k_p: float = _opt(0.05, POSITIVE)
    beta: float = _opt(4.0, POSITIVE)
    gamma: float = _opt(50.0, POSITIVE)
    v_max: float = _opt(5.0, POSITIVE)
    min_vehicles: int = _opt(3, (lambda v: v >= 3, "an integer >= 3"))


@dataclass(frozen=True, slots=True)
class YawConfig:
    rho: float = _opt(1.0, NON_NEGATIVE)
    v_th: float = _opt(0.5, NON_NEGATIVE)


ACTIONS = ("hold", "land")


@dataclass(frozen=True, slots=True)
class SafetyConfig:
    max_speed_h_m_s: float = _opt(5.0, POSITIVE)
    max_speed_v_m_s: float = _opt(2.0, POSITIVE)
    max_accel_m_s2: float = _opt(3.0, POSITIVE)
    min_separation_m: float = _opt(2.0, POSITIVE)  # closer: repulsive override and a warning
    separation_floor_m: float = _opt(1.0, POSITIVE)  # closer: every vehicle holds
    uwb_gnss_margin_m: float = _opt(1.0, POSITIVE)
    geofence_radius_m: float = _opt(200.0, POSITIVE)
    max_altitude_m: float = _opt(30.0, POSITIVE)
    min_battery_pct: float = _opt(25.0, (lambda v: 0 <= v <= 100, "a percentage in [0, 100]"))
    link_timeout_s: float = _opt(1.0, POSITIVE)
    watchdog_timeout_s: float = _opt(0.3, POSITIVE)  # no completed tick this long: zero velocity, then Hold
    sensor_timeout_s: float = _opt(0.5, POSITIVE)
    uwb_gate_m: float = _opt(0.25, POSITIVE)  # innovation gate of the UWB outlier filter
    target_lost_timeout_s: float = _opt(5.0, POSITIVE)  # track: no target ranges this long -> on_sensor_loss
    on_link_loss: str = _opt("hold", choices=("continue", "hold", "land"))  # what the rest of the fleet does
    on_sensor_loss: str = _opt("hold", choices=ACTIONS)  # the fleet, when the target ranges are lost
    on_low_battery: str = _opt("land", choices=("land", "land_all"))  # land that vehicle, or all
    on_geofence: str = _opt("hold", choices=ACTIONS)  # after every vehicle held at the fence


@dataclass(frozen=True, slots=True)
class SimConfig:
    """The built-in simulator: where it flies, and its vehicle and sensor models."""

    origin_lat: float = _opt(45.0628, LATITUDE)  # Politecnico di Torino, where the thesis was done
    origin_lon: float = _opt(7.6621, LONGITUDE)
    origin_alt_m: float = _opt(240.0)
    vehicles: int = _opt(4, (lambda v: v >= 1, "an integer >= 1"))  # when [[vehicles]] is absent
    gnss: str = _opt("rtk", choices=("rtk", "standard"))
    gnss_sigma_h_m: float = _opt(math.nan, NON_NEGATIVE)  # NaN: 0.05 for rtk, 1.0 for standard
    gnss_sigma_v_m: float = _opt(math.nan, NON_NEGATIVE)  # NaN: 0.1 for rtk, 2.0 for standard
    gnss_tau_s: float = _opt(math.nan, NON_NEGATIVE)  # error correlation time; NaN: 0 (white) rtk, 30 standard
    laser_sigma_m: float = _opt(0.02, NON_NEGATIVE)
    laser_rate_hz: float = _opt(20.0, POSITIVE)
    uwb_sigma_m: float = _opt(0.05, NON_NEGATIVE)
    uwb_rate_hz: float = _opt(20.0, POSITIVE)
    uwb_nlos_prob: float = _opt(0.02, PROBABILITY)
    uwb_nlos_bias_min_m: float = _opt(0.3, NON_NEGATIVE)
    uwb_nlos_bias_max_m: float = _opt(1.5, NON_NEGATIVE)
    uwb_dropout_prob: float = _opt(0.0, PROBABILITY)
    velocity_tau_s: float = _opt(0.3, POSITIVE)
    max_accel_m_s2: float = _opt(4.0, POSITIVE)
    yaw_tau_s: float = _opt(0.3, POSITIVE)
    max_yaw_rate_deg_s: float = _opt(90.0, POSITIVE)
    physics_dt_s: float = _opt(0.01, POSITIVE)
    battery_start_pct: float = _opt(100.0, (lambda v: 0 <= v <= 100, "a percentage in [0, 100]"))
    battery_drain_pct_s: float = _opt(0.05, NON_NEGATIVE)  # while airborne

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


def default_config() -> FleetConfig:
    return FleetConfig()


def load_config(path: str | Path) -> FleetConfig:
    """Read and validate a fleet file; :class:`ConfigError` names the file and key if it is wrong."""
    path = Path(path)
    try:
        raw = tomllib.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise ConfigError(f"{path}: no such file") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise ConfigError(f"{path}: cannot read: {exc}") from None
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"{path}: not valid TOML: {exc}") from None
    return config_from_mapping(raw, source=str(path))


def config_from_mapping(raw: Mapping[str, Any], source: str) -> FleetConfig:
    known = set(SECTIONS) | {"vehicles"}
    for key in raw:
        if key not in known:
            raise ConfigError(f"{source}: unknown section [{key}]; expected one of {_listing(known)}")
    sections = {name: _build(cls, raw.get(name, {}), source, f"[{name}]") for name, cls in SECTIONS.items()}
    vehicles = _vehicles(raw.get("vehicles", []), source)
    config = FleetConfig(vehicles=vehicles, source=source, **sections)
    _check_fleet(config, source)
    return config


def _vehicles(items: Any, source: str) -> tuple[VehicleConfig, ...]:
    if not isinstance(items, list) or not all(isinstance(t, dict) for t in items):
        raise ConfigError(f"{source}: [[vehicles]] must be an array of tables, one per vehicle")
    vehicles = []
    for index, table in enumerate(items):
        where = f"[[vehicles]] #{index + 1}"
        vehicle = _build(VehicleConfig, table, source, where)
        if not vehicle.id:
            raise ConfigError(f"{source}: {where}: id: expected a non-empty string")
        if not vehicle.url:
            raise ConfigError(f"{source}: {where} ({vehicle.id}): url: expected a MAVSDK connection URL")
        vehicles.append(vehicle)
    ids = [v.id for v in vehicles]
    for vid in ids:
        if ids.count(vid) > 1:
            raise ConfigError(f"{source}: [[vehicles]]: id {vid!r} appears {ids.count(vid)} times")
    return tuple(vehicles)


def _check_fleet(config: FleetConfig, source: str) -> None:
    if config.swarm.b <= config.swarm.a:
        raise ConfigError(
            f"{source}: [swarm] b: expected b > a (= {config.swarm.a:g}), or the potential has no repulsion "
            f"and no equilibrium distance; got {config.swarm.b:g}"
        )
    if config.safety.separation_floor_m >= config.safety.min_separation_m:
        raise ConfigError(f"{source}: [safety] separation_floor_m: expected < min_separation_m")
    sim = config.sim
    if sim.uwb_nlos_bias_max_m < sim.uwb_nlos_bias_min_m:
        raise ConfigError(f"{source}: [sim] uwb_nlos_bias_max_m: expected >= uwb_nlos_bias_min_m")
    nodes = [v.uwb_node for v in config.vehicles if v.uwb_node >= 0]
    if config.target.uwb_node in nodes:
        raise ConfigError(f"{source}: [target] uwb_node: {config.target.uwb_node} is also a vehicle's uwb_node")
    if len(set(nodes)) != len(nodes):
        raise ConfigError(f"{source}: [[vehicles]] uwb_node: two vehicles share a node id")
    pf = config.preflight
    if pf.com_of_loss_t_min_s > pf.com_of_loss_t_max_s:
        raise ConfigError(f"{source}: [preflight] com_of_loss_t_min_s: expected <= com_of_loss_t_max_s")


def _build(cls: type, table: Any, source: str, where: str) -> Any:
    if not isinstance(table, dict):
        raise ConfigError(f"{source}: {where} must be a table")
    hints = typing.get_type_hints(cls)
    by_name = {f.name: f for f in fields(cls)}
    for key in table:
        if key not in by_name:
            raise ConfigError(f"{source}: {where}: unknown key {key!r}; expected one of {_listing(by_name)}")
    values = {}
    for name, value in table.items():
        f = by_name[name]
        values[name] = _checked(value, hints[name], f.metadata, source, f"{where} {name}")
    for name, f in by_name.items():
        if name not in values and f.default is MISSING and f.default_factory is MISSING:
            raise ConfigError(f"{source}: {where}: missing key {name!r}")
    return cls(**values)


def _checked(value: Any, hint: Any, meta: Mapping[str, Any], source: str, key: str) -> Any:
    expected = {float: "a number", int: "an integer", str: "a string", bool: "true or false"}
    kind = hint if isinstance(hint, type) else typing.get_origin(hint) or hint
    if isinstance(kind, types.UnionType):  # pragma: no cover - no optional fields yet
        kind = float
    if kind is tuple:  # tuple[int, ...]: a TOML array of integers ([preflight] parameter profiles)
        if not isinstance(value, list) or not all(isinstance(x, int) and not isinstance(x, bool) for x in value):
            raise ConfigError(f"{source}: {key}: expected a list of integers, got {value!r}")
        value = tuple(value)
        check = meta.get("check")
        if check is not None and not check[0](value):
            raise ConfigError(f"{source}: {key}: expected {check[1]}, got {list(value)!r}")
        return value
    ok = (
        (kind is float and isinstance(value, int | float) and not isinstance(value, bool))
        or (kind is int and isinstance(value, int) and not isinstance(value, bool))
        or (kind is str and isinstance(value, str))
        or (kind is bool and isinstance(value, bool))
    )
    if not ok:
        raise ConfigError(f"{source}: {key}: expected {expected.get(kind, kind)}, got {value!r}")
    if kind is float:
        value = float(value)
        if not math.isfinite(value):
            raise ConfigError(f"{source}: {key}: expected a finite number, got {value!r}")
    choices = meta.get("choices") or ()
    if choices and value not in choices:
        raise ConfigError(f"{source}: {key}: expected one of {_listing(choices)}, got {value!r}")
    check = meta.get("check")
    if check is not None and not check[0](value):
        raise ConfigError(f"{source}: {key}: expected {check[1]}, got {value!r}")
    return value


def _listing(names: Any) -> str:
    return ", ".join(sorted(names))
