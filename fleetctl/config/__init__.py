"""The fleet file: its sections, and loading them from TOML (see the README for every key)."""

from fleetctl.config.schema import (
    ConfigError,
    FleetConfig,
    MissionConfig,
    PreflightConfig,
    SafetyConfig,
    SimConfig,
    SwarmConfig,
    TargetConfig,
    TrackConfig,
    VehicleConfig,
    YawConfig,
    config_from_mapping,
    default_config,
    load_config,
)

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
    "config_from_mapping",
    "default_config",
    "load_config",
]
