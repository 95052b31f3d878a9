"""Loading the fleet file (TOML), validated once at start into one frozen :class:`FleetConfig`.

Loading refuses unknown sections and keys, wrong types and impossible values with a
:class:`~fleetctl.config.fields.ConfigError` that names the file, the key and what was expected:
each section's keys by their declarations (``fields.build``), the rules across sections and
vehicles here.
"""

from __future__ import annotations

import tomllib
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from fleetctl.config.fields import ConfigError, build, listing
from fleetctl.config.formation import check_swarm
from fleetctl.config.rules import check_rules
from fleetctl.config.schema import SECTIONS, FleetConfig, VehicleConfig
from fleetctl.config.urls import mavsdk_url_problem, serial_url_problem

__all__ = ["config_from_mapping", "default_config", "load_config"]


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
            raise ConfigError(f"{source}: unknown section [{key}]; expected one of {listing(known)}")
    sections = {name: build(cls, raw.get(name, {}), source, f"[{name}]") for name, cls in SECTIONS.items()}
    vehicles = _vehicles(raw.get("vehicles", []), source)
    config = FleetConfig(vehicles=vehicles, source=source, **sections)
    _check_fleet(config, source)
    check_swarm(config, source)
    check_rules(config, source)
    return config


def _vehicles(items: Any, source: str) -> tuple[VehicleConfig, ...]:
    if not isinstance(items, list) or not all(isinstance(t, dict) for t in items):
        raise ConfigError(f"{source}: [[vehicles]] must be an array of tables, one per vehicle")
    vehicles = []
    for index, table in enumerate(items):
        where = f"[[vehicles]] #{index + 1}"
        vehicle = build(VehicleConfig, table, source, where)
        if not vehicle.id:
            raise ConfigError(f"{source}: {where}: id: expected a non-empty string")
        if not vehicle.url:
            raise ConfigError(f"{source}: {where} ({vehicle.id}): url: expected a MAVSDK connection URL")
        _check_urls(vehicle, source, where)
        vehicles.append(vehicle)
    ids = [v.id for v in vehicles]
    for vid in ids:
        if ids.count(vid) > 1:
            raise ConfigError(f"{source}: [[vehicles]]: id {vid!r} appears {ids.count(vid)} times")
    _check_shared_ports(vehicles, source)
    return tuple(vehicles)


def _port_of(url: str) -> str:
    """What two URLs must not share: a listening MAVSDK URL's transport and port (``udpin://0.0.0.0:14541``
    and ``udpin://127.0.0.1:14541`` bind the same port), else the URL itself."""
    scheme, _, rest = url.partition("://")
    if scheme in ("udpin", "tcpin") and rest.rpartition(":")[2].isdigit():
        return f"{scheme[:3]} port {rest.rpartition(':')[2]}"
    return url


def _check_shared_ports(vehicles: list[VehicleConfig], source: str) -> None:
    """Each vehicle its own MAVLink link, laser and UWB module: a shared one would read one
    vehicle's data as two vehicles' (seen: two vehicles with one url passed config check)."""
    seen: dict[str, tuple[str, str]] = {}  # port -> (vehicle, key)
    for v in vehicles:
        for key, url in (("url", v.url), ("laser", v.laser), ("uwb", v.uwb)):
            if not url or url == "mavlink":
                continue
            port = _port_of(url)
            if port in seen:
                other, its = seen[port]
                raise ConfigError(f"{source}: [[vehicles]] {v.id}: {key} {url!r} is {other}'s {its} too; "
                                  "each vehicle needs its own")
            seen[port] = (v.id, key)



def _check_urls(vehicle: VehicleConfig, source: str, where: str) -> None:
    for key, problem in (
        ("url", mavsdk_url_problem(vehicle.url)),
        ("laser", serial_url_problem(vehicle.laser, mavlink_ok=True)),
        ("uwb", serial_url_problem(vehicle.uwb, mavlink_ok=False)),
    ):
        if problem:
            raise ConfigError(f"{source}: {where} ({vehicle.id}): {key}: {problem}")


def _check_fleet(config: FleetConfig, source: str) -> None:
    forward = config.mission.forward_url
    if forward and (problem := mavsdk_url_problem(forward)):
        raise ConfigError(f"{source}: [mission] forward_url: {problem}")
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
