"""The fleet file: its sections, and loading them from TOML (see the README for every key).

``fields.py`` declares and validates a section's keys, ``schema.py`` holds the sections and
:class:`FleetConfig` (``preflight.py`` the ``[preflight]`` one), ``actions.py`` the action keys'
enums, ``loading.py`` reads a file.
"""

from fleetctl.config.actions import BatteryAction, FleetAction, VehicleAction
from fleetctl.config.fields import ConfigError
from fleetctl.config.loading import config_from_mapping, default_config, load_config
from fleetctl.config.preflight import PreflightConfig
from fleetctl.config.schema import (
    FleetConfig,
    MissionConfig,
    SafetyConfig,
    SimConfig,
    SwarmConfig,
    TargetConfig,
    TrackConfig,
    VehicleConfig,
    YawConfig,
)

__all__ = [
    "BatteryAction",
    "ConfigError",
    "FleetAction",
    "FleetConfig",
    "MissionConfig",
    "PreflightConfig",
    "SafetyConfig",
    "SimConfig",
    "SwarmConfig",
    "TargetConfig",
    "TrackConfig",
    "VehicleAction",
    "VehicleConfig",
    "YawConfig",
    "config_from_mapping",
    "default_config",
    "load_config",
]
