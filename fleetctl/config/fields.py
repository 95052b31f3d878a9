"""How a fleet-file section is declared and validated: one helper for every section, [preflight] included.

A section is a frozen dataclass whose fields are declared with :func:`opt`: a default, and
optionally a :data:`Check` (a predicate and what it expects, for the message) or the string
``choices``; a field typed by a ``StrEnum`` takes one of its values (or of ``choices``, a subset).
:func:`build` makes a section from a TOML table and refuses unknown keys, missing keys, wrong types
and values that fail their check, with a :class:`ConfigError` naming the file, the key and what was
expected. Types come from the field annotations: ``float`` (an integer is
accepted), ``int``, ``str``, a ``StrEnum`` (a TOML string, kept as the enum's member), ``bool`` and
``tuple[int, ...]`` (a TOML array of integers).
"""

from __future__ import annotations

import math
import types
import typing
from collections.abc import Callable, Iterable, Mapping
from dataclasses import MISSING, field, fields
from enum import StrEnum
from typing import Any

__all__ = [
    "FRACTION",
    "LATITUDE",
    "LONGITUDE",
    "NON_NEGATIVE",
    "PERCENTAGE",
    "POSITIVE",
    "PROBABILITY",
    "Check",
    "ConfigError",
    "at_least",
    "build",
    "ints_in",
    "listing",
    "opt",
]


class ConfigError(ValueError):
    """A fleet file, or a value given on the command line, is not acceptable."""


Check = tuple[Callable[[Any], bool], str]  # (predicate, what is expected)
POSITIVE: Check = (lambda v: v > 0, "a number > 0")
NON_NEGATIVE: Check = (lambda v: v >= 0, "a number >= 0")
PROBABILITY: Check = (lambda v: 0 <= v <= 1, "a probability in [0, 1]")
FRACTION: Check = (lambda v: 0 < v <= 1, "a number in (0, 1]")
PERCENTAGE: Check = (lambda v: 0 <= v <= 100, "a percentage in [0, 100]")
LATITUDE: Check = (lambda v: -90 <= v <= 90, "a latitude in [-90, 90] degrees")
LONGITUDE: Check = (lambda v: -180 <= v <= 180, "a longitude in [-180, 180] degrees")


def at_least(minimum: int) -> Check:
    """An integer of at least ``minimum``."""
    return (lambda v: v >= minimum, f"an integer >= {minimum}")


def ints_in(lo: int, hi: int, what: str) -> Check:
    """A list of integers, each in ``lo..hi`` (``what``: whose range, for the message)."""
    return (lambda v: all(lo <= x <= hi for x in v), f"a list of integers in {lo}..{hi} ({what})")


def opt(default: Any, check: Check | None = None, choices: tuple[str, ...] = ()) -> Any:
    """A section field: its default, and what a value given in the file must satisfy."""
    return field(default=default, metadata={"check": check, "choices": choices})


def build(cls: type, table: Any, source: str, where: str) -> Any:
    """The section ``cls`` from a TOML ``table`` found at ``where`` (``[swarm]``) of ``source``."""
    if not isinstance(table, dict):
        raise ConfigError(f"{source}: {where} must be a table")
    hints = typing.get_type_hints(cls)
    by_name = {f.name: f for f in fields(cls)}
    for key in table:
        if key not in by_name:
            raise ConfigError(f"{source}: {where}: unknown key {key!r}; expected one of {listing(by_name)}")
    values = {}
    for name, value in table.items():
        f = by_name[name]
        values[name] = _checked(value, hints[name], f.metadata, f"{source}: {where} {name}")
    for name, f in by_name.items():
        if name not in values and f.default is MISSING and f.default_factory is MISSING:
            raise ConfigError(f"{source}: {where}: missing key {name!r}")
    return cls(**values)


def listing(names: Iterable[str]) -> str:
    return ", ".join(sorted(names))


_EXPECTED = {float: "a number", int: "an integer", str: "a string", bool: "true or false"}


def _checked(value: Any, hint: Any, meta: Mapping[str, Any], key: str) -> Any:
    kind = hint if isinstance(hint, type) else typing.get_origin(hint) or hint
    if isinstance(kind, types.UnionType):  # pragma: no cover - no optional fields yet
        kind = float
    shown = value
    if isinstance(kind, type) and issubclass(kind, StrEnum):
        return _member(kind, value, meta.get("choices") or tuple(kind), key)
    if kind is tuple:  # tuple[int, ...]: a TOML array of integers ([preflight] parameter profiles)
        if not isinstance(value, list) or not all(_is_int(x) for x in value):
            raise ConfigError(f"{key}: expected a list of integers, got {value!r}")
        value = tuple(value)
    elif not _is_a(kind, value):
        raise ConfigError(f"{key}: expected {_EXPECTED.get(kind, kind)}, got {value!r}")
    elif kind is float:
        value = shown = float(value)
        if not math.isfinite(value):
            raise ConfigError(f"{key}: expected a finite number, got {value!r}")
    choices = meta.get("choices") or ()
    if choices and value not in choices:
        raise ConfigError(f"{key}: expected one of {listing(choices)}, got {value!r}")
    check = meta.get("check")
    if check is not None and not check[0](value):
        raise ConfigError(f"{key}: expected {check[1]}, got {shown!r}")
    return value


def _member(kind: type[StrEnum], value: Any, choices: Iterable[str], key: str) -> StrEnum:
    """The member of ``kind`` a TOML string names, if it is one of ``choices``."""
    if not isinstance(value, str):
        raise ConfigError(f"{key}: expected a string, got {value!r}")
    if value not in choices:
        raise ConfigError(f"{key}: expected one of {listing(choices)}, got {value!r}")
    return kind(value)


def _is_int(value: Any) -> bool:
    return isinstance(value, int) and not isinstance(value, bool)


def _is_a(kind: Any, value: Any) -> bool:
    if kind is float:
        return isinstance(value, int | float) and not isinstance(value, bool)
    if kind is int:
        return _is_int(value)
    return kind in (str, bool) and isinstance(value, kind)
