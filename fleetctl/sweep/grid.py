"""The sweep's grid: every combination of the ``--set`` choices (a *setting*), each flown for
every scenario, start and seed; each combination validated as a fleet file before anything flies.
"""

from __future__ import annotations

import itertools
import re
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

from fleetctl.config import ConfigError, FleetConfig
from fleetctl.control.goal import Mode
from fleetctl.sim.scenarios import Scenario, Start
from fleetctl.sweep.settings import Assignment, config_with_settings, parse_choices

__all__ = ["GridRequest", "Setting", "SweepCell", "parse_seeds", "settings_grid", "sweep_cells"]

DEFAULT_SETTING = "defaults"
_UNSAFE = re.compile(r"[^A-Za-z0-9.=_+-]")


@dataclass(frozen=True, slots=True)
class Setting:
    """One combination of the ``--set`` choices, its name (``law=thesis_beta=3``) and its config."""

    name: str
    assignments: tuple[Assignment, ...]
    config: FleetConfig


@dataclass(frozen=True, slots=True)
class SweepCell:
    """One flight of the sweep: a setting, the body's motion, the vehicles' start, a seed."""

    setting: Setting
    scenario: Scenario
    start: Start
    seed: int

    @property
    def name(self) -> str:
        """``<setting>-<scenario>-<start>-s<seed>``: the flight log's name, without ``.jsonl``."""
        return f"{self.setting.name}-{self.scenario}-{self.start}-s{self.seed}"


@dataclass(frozen=True, slots=True)
class GridRequest:
    """The sweep's axes as given: the fleet file, each ``--set``'s text, scenarios, starts, seeds."""

    config: Path | None
    choices: tuple[str, ...]
    scenarios: tuple[Scenario, ...]
    starts: tuple[Start, ...]
    seeds: tuple[int, ...]
    mode: Mode


def parse_seeds(text: str) -> tuple[int, ...]:
    """``1-20`` or ``1,3,5`` (or both, ``1-3,7``): the seeds, in order, each once."""
    seeds: list[int] = []
    for part in (p.strip() for p in text.split(",")):
        low, dash, high = part.partition("-")
        try:
            span = range(int(low), int(high) + 1) if dash else range(int(low), int(low) + 1)
        except ValueError:
            raise ConfigError(f"--seeds {text}: expected seeds as 1-20 or 1,3,5; {part!r} is not") from None
        if not span or int(low) < 0:
            raise ConfigError(f"--seeds {text}: {part!r} has no seeds (a range goes up, seeds are >= 0)")
        seeds.extend(s for s in span if s not in seeds)
    return tuple(seeds)


def _setting_name(assignments: Sequence[Assignment]) -> str:
    if not assignments:
        return DEFAULT_SETTING
    return _UNSAFE.sub("_", "_".join(a.label for a in assignments))


def settings_grid(config: Path | None, choices: Sequence[str]) -> list[Setting]:
    """Every combination of ``choices`` (``track.law=thesis,feedforward``), each validated with the
    fleet file: the first bad one's ConfigError names its ``--set`` values and key."""
    axes = [parse_choices(text) for text in choices]
    keys = [(axis[0].section, axis[0].key) for axis in axes]
    for key in set(keys):
        if keys.count(key) > 1:
            raise ConfigError(f"--set {key[0]}.{key[1]} is given {keys.count(key)} times; list its values in one")
    settings = []
    for combination in itertools.product(*axes):
        settings.append(Setting(_setting_name(combination), combination, config_with_settings(config, combination)))
    names = [s.name for s in settings]
    if len(set(names)) != len(names):
        raise ConfigError("--set: two settings would share a log name; give each value once")
    return settings


def sweep_cells(request: GridRequest) -> list[SweepCell]:
    """The grid, settings outermost, seeds innermost; refused whole if any setting is bad."""
    settings = settings_grid(request.config, request.choices)
    if request.mode is Mode.TRACK and Scenario.hover in request.scenarios:  # type: ignore[attr-defined]
        raise ConfigError("--scenario hover has no reference body to track; use line, broken, random or circle")
    for setting in settings:
        n, least = len(setting.config.vehicle_ids), setting.config.track.min_vehicles
        if request.mode is Mode.TRACK and n < least:
            raise ConfigError(f"{setting.name}: track needs at least {least} vehicles, the fleet has {n}")
    return [
        SweepCell(setting, scenario, start, seed)
        for setting in settings
        for scenario in request.scenarios
        for start in request.starts
        for seed in request.seeds
    ]
