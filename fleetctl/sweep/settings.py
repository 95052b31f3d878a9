"""``--set section.key=value``: fleet-file keys from the command line, validated exactly as the
fleet file is (``config_from_mapping``), so a bad one is the loader's one-line ConfigError naming it.

A value is read as a TOML value (``4``, ``4.5``, ``true``, ``[0, 1]``, ``"text"``); a bare word that
TOML does not read (``thesis``) is that word as a string, for the loader to accept or refuse.
"""

from __future__ import annotations

import tomllib
from collections.abc import Sequence
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

from fleetctl.config import ConfigError, FleetConfig, config_from_mapping, load_config
from fleetctl.config.schema import SECTIONS

__all__ = [
    "Assignment",
    "config_with_settings",
    "parse_assignment",
    "parse_choices",
    "split_values",
]

_USAGE = "expected SECTION.KEY=VALUE, e.g. swarm.h_des=4"


@dataclass(frozen=True, slots=True)
class Assignment:
    """One ``--set``: ``section.key`` = ``value`` (a TOML value), and how it was written."""

    section: str
    key: str
    value: Any
    text: str

    @property
    def label(self) -> str:
        """``beta=3``: the key and the value as written, for a setting's name."""
        return f"{self.key}={self.text.partition('=')[2].strip()}"


def _split_key(text: str) -> tuple[str, str, str]:
    """``section``, ``key``, the value's text of ``section.key=value``; ConfigError naming ``text``."""
    name, equals, value = text.partition("=")
    section, dot, key = name.strip().partition(".")
    if not equals or not dot or not section or not key or "." in key or not value.strip():
        raise ConfigError(f"--set {text}: {_USAGE}")
    if section == "vehicles":
        raise ConfigError(f"--set {text}: [[vehicles]] are set in the fleet file, not with --set")
    if section not in SECTIONS:
        known = ", ".join(sorted(SECTIONS))
        raise ConfigError(f"--set {text}: unknown section [{section}]; expected one of {known}")
    return section, key, value.strip()


def toml_value(text: str) -> Any:
    """``text`` as a TOML value; a bare word TOML does not read is that word as a string."""
    try:
        return tomllib.loads(f"v = {text}")["v"]
    except tomllib.TOMLDecodeError:
        if text[:1] in "[{\"'":
            raise ConfigError(f"not a TOML value: {text}") from None
        return text


def parse_assignment(text: str) -> Assignment:
    """``section.key=value`` (one ``--set`` of a flying command) as an :class:`Assignment`."""
    section, key, value = _split_key(text)
    try:
        parsed = toml_value(value)
    except ConfigError as exc:
        raise ConfigError(f"--set {text}: {exc}") from None
    return Assignment(section, key, parsed, text)


def split_values(text: str) -> list[str]:
    """The comma-separated values of a sweep's ``--set``: commas inside ``[...]`` or quotes are the
    value's own (``[0,1],[1,1]`` is two arrays)."""
    values, depth, quote, current = [], 0, "", []
    for char in text:
        if quote:
            quote = "" if char == quote else quote
        elif char in "\"'":
            quote = char
        elif char in "[{":
            depth += 1
        elif char in "]}":
            depth -= 1
        elif char == "," and depth == 0:
            values.append("".join(current).strip())
            current = []
            continue
        current.append(char)
    values.append("".join(current).strip())
    return values


def parse_choices(text: str) -> list[Assignment]:
    """A sweep's ``--set section.key=v1,v2,...``: one :class:`Assignment` per value."""
    section, key, values = _split_key(text)
    choices = []
    for value in split_values(values):
        if not value:
            raise ConfigError(f"--set {text}: an empty value in the list")
        choices.append(parse_assignment(f"{section}.{key}={value}"))
    return choices


def _raw_file(path: Path | None) -> tuple[dict[str, Any], FleetConfig]:
    """The fleet file's TOML (after ``load_config`` checked it, with its errors) and the file's config."""
    if path is None:
        return {}, FleetConfig()
    config = load_config(path)
    return tomllib.loads(Path(path).read_text(encoding="utf-8")), config


def config_with_settings(path: Path | None, settings: Sequence[Assignment]) -> FleetConfig:
    """The fleet file (None: the built-in defaults) with ``settings`` over its keys, validated as one
    fleet file; an error names the file, the ``--set`` and the key."""
    raw, config = _raw_file(path)
    if not settings:
        return config
    for setting in settings:
        table = raw.setdefault(setting.section, {})
        if not isinstance(table, dict):  # pragma: no cover - load_config refused it already
            raise ConfigError(f"{config.source}: [{setting.section}] must be a table")
        table[setting.key] = setting.value
    where = f"{config.source} with --set {' '.join(s.text for s in settings)}"
    return replace(config_from_mapping(raw, source=where), source=config.source)
