"""What a radio link does to datagrams, as a parameter object, and the one-line spec a user types.

A spec is ``key=value`` fields separated by commas or spaces; a bare ``reorder`` or ``shared``
is a flag. Every field applies to both directions unless prefixed ``up.`` (fleetctl to PX4) or
``down.`` (PX4 to fleetctl)::

    delay=50ms,jitter=20ms,loss=5%,reorder
    delay=150ms jitter=50ms loss=20% burst=4
    baud=57600,shared                      (one 57,600 baud radio that every vehicle shares)
    delay=50ms,down.loss=10%,up.loss=1%,seed=7

Fields: ``delay`` and ``jitter`` in ms (a bare number is ms; ``s`` suffix for seconds), each
datagram's delay drawn uniformly from delay +- jitter; ``loss`` a fraction (0.05) or percentage
(5%); ``burst`` k: losses come in runs of k datagrams; ``reorder``: a datagram may overtake
another when their delays allow it (off: every datagram leaves in the order it came);
``baud``: the radio's serial rate, 10 bits a byte on air (8N1: 57,600 baud carries 5,760 B/s),
both directions through one air as a half-duplex SiK radio's time slots; ``shared``: one air for
every vehicle of the relay; ``queue`` (ms): the most a datagram waits for air before the radio
drops it (default 500 ms); ``seed``: the random draws, the same every run with the same seed.
"""

from __future__ import annotations

import enum
from dataclasses import dataclass, fields

__all__ = ["BITS_PER_BYTE", "Direction", "RadioLink", "RadioSpec", "RadioSpecError", "parse_radio_spec"]

BITS_PER_BYTE = 10  # 8N1 serial: a start and a stop bit around each byte
QUEUE_MS = 500.0  # a datagram waits at most this long for air before the radio drops it


class RadioSpecError(ValueError):
    """A spec the parser refused; the message names the field."""


class Direction(enum.Enum):
    UP = "up"  # fleetctl to PX4
    DOWN = "down"  # PX4 to fleetctl


@dataclass(frozen=True, slots=True)
class RadioLink:
    """One direction of a link: what happens to each datagram sent through it."""

    delay_ms: float = 0.0
    jitter_ms: float = 0.0
    loss: float = 0.0  # fraction of datagrams lost, in the long run
    burst: int = 1  # losses come in runs of this many datagrams
    reorder: bool = False
    seed: int = 1

    def __post_init__(self) -> None:
        if not self.delay_ms >= 0:
            raise RadioSpecError(f"delay: must be >= 0 ms, got {self.delay_ms:g}")
        if not 0 <= self.jitter_ms <= self.delay_ms:
            raise RadioSpecError(f"jitter: must be within 0 .. delay ({self.delay_ms:g} ms), got {self.jitter_ms:g}")
        if not 0 <= self.loss < 1:
            raise RadioSpecError(f"loss: must be within 0 .. 1 (0 % .. 100 %), got {self.loss:g}")
        if self.burst < 1:
            raise RadioSpecError(f"burst: must be >= 1 datagram, got {self.burst}")


@dataclass(frozen=True, slots=True)
class RadioSpec:
    """Both directions of a link and the radio's air: ``baud`` None is no bandwidth limit."""

    up: RadioLink = RadioLink()
    down: RadioLink = RadioLink()
    baud: int | None = None
    shared: bool = False  # one air for every vehicle of the relay
    queue_ms: float = QUEUE_MS

    @property
    def bytes_per_s(self) -> float | None:
        return None if self.baud is None else self.baud / BITS_PER_BYTE

    def link(self, direction: Direction) -> RadioLink:
        return self.up if direction is Direction.UP else self.down

    def text(self) -> str:
        """The spec back as one line (what a log or a table shows)."""
        parts = []
        for name in (f.name for f in fields(RadioLink)):
            up, down = getattr(self.up, name), getattr(self.down, name)
            if up == down:
                if up != getattr(RadioLink(), name):
                    parts.append(_field_text(name, up))
            else:
                parts += [f"up.{_field_text(name, up)}", f"down.{_field_text(name, down)}"]
        if self.baud is not None:
            parts.append(f"baud={self.baud}")
        if self.shared:
            parts.append("shared")
        if self.queue_ms != QUEUE_MS:
            parts.append(f"queue={self.queue_ms:g}ms")
        return ",".join(parts) or "perfect"


def _field_text(name: str, value: object) -> str:
    if name == "reorder":
        return "reorder" if value else "reorder=no"
    if name in ("delay_ms", "jitter_ms"):
        return f"{name[:-3]}={value:g}ms"
    if name == "loss":
        return f"loss={100 * float(value):g}%"  # type: ignore[arg-type]
    return f"{name}={value}"


_LINK_KEYS = {"delay": "delay_ms", "jitter": "jitter_ms", "loss": "loss", "burst": "burst", "reorder": "reorder"}


def parse_radio_spec(text: str) -> RadioSpec:
    """A :class:`RadioSpec` from its one-line form (module docstring); :class:`RadioSpecError`
    names the field it could not read."""
    up: dict[str, object] = {}
    down: dict[str, object] = {}
    radio: dict[str, object] = {}
    for token in text.replace(",", " ").split():
        key, _, value = token.partition("=")
        directions = (up, down)
        if key.startswith(("up.", "down.")):
            prefix, _, key = key.partition(".")
            directions = (up,) if prefix == "up" else (down,)
        if key in _LINK_KEYS:
            parsed = _value(key, value, token)
            for d in directions:
                d[_LINK_KEYS[key]] = parsed
        elif key == "seed":
            seed = _integer(key, value)
            up["seed"], down["seed"] = seed, seed
        elif len(directions) == 2 and key in ("baud", "shared", "queue"):
            radio[{"queue": "queue_ms"}.get(key, key)] = _value(key, value, token)
        else:
            raise RadioSpecError(f"radio spec: unknown field {key!r} in {token!r} (fields: delay, jitter, loss, "
                                 "burst, reorder, baud, shared, queue, seed; up./down. before a link field)")
    try:
        spec = RadioSpec(RadioLink(**up), RadioLink(**down), **radio)  # type: ignore[arg-type]
    except RadioSpecError as exc:
        raise RadioSpecError(f"radio spec: {exc}") from None
    if spec.baud is not None and spec.baud <= 0:
        raise RadioSpecError(f"radio spec: baud: must be > 0, got {spec.baud}")
    if spec.queue_ms < 0:
        raise RadioSpecError(f"radio spec: queue: must be >= 0 ms, got {spec.queue_ms:g}")
    return spec


def _value(key: str, value: str, token: str) -> object:
    if key in ("reorder", "shared"):
        if value in ("", "yes", "on", "true", "1"):
            return True
        if value in ("no", "off", "false", "0"):
            return False
        raise RadioSpecError(f"radio spec: {key}: expected a bare flag or yes/no, got {token!r}")
    if key in ("burst", "baud"):
        return _integer(key, value)
    if key == "loss":
        number = _number(key, value.removesuffix("%"))
        return number / 100 if value.endswith("%") else number
    return _milliseconds(key, value)


def _milliseconds(key: str, value: str) -> float:
    if value.endswith("ms"):
        return _number(key, value[:-2])
    if value.endswith("s"):
        return 1000 * _number(key, value[:-1])
    return _number(key, value)


def _number(key: str, value: str) -> float:
    try:
        number = float(value)
    except ValueError:
        raise RadioSpecError(f"radio spec: {key}: expected a number, got {value!r}") from None
    if number != number or number in (float("inf"), float("-inf")):
        raise RadioSpecError(f"radio spec: {key}: expected a finite number, got {value!r}")
    return number


def _integer(key: str, value: str) -> int:
    try:
        return int(value)
    except ValueError:
        raise RadioSpecError(f"radio spec: {key}: expected a whole number, got {value!r}") from None
