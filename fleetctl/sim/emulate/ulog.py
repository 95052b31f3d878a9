"""A small, valid ULog file, as PX4's logger writes one: what an emulated vehicle keeps of a flight.

The format (PX4 user guide, "ULog File Format", docs.px4.io/main/en/dev_log/ulog_file_format;
little-endian throughout): a 16-byte header (magic ``55 4c 6f 67 01 12 35``, version 1, uint64
timestamp in microseconds), then messages of ``uint16 msg_size, uint8 msg_type`` (``msg_size``
excludes those 3 bytes). The definitions section starts with the flag bits ('B': 8 compat, 8
incompat bytes, three uint64 appended offsets) and carries formats ('F': ``name:type field;...``),
infos ('I': ``uint8 key_len``, the key ``"type name"``, the value) and parameters ('P', as 'I');
the data section subscribes a format under a message id ('A': ``uint8 multi_id, uint16 msg_id,
name``) and logs it ('D': ``uint16 msg_id``, the fields packed in the format's order, the first
``uint64_t timestamp``) and strings ('L': ``uint8 level, uint64 timestamp, text``).
Flight Review and pyulog read such a file.
"""

from __future__ import annotations

import struct
from collections.abc import Iterable, Sequence

__all__ = ["MAGIC", "POSITION_FORMAT", "ulog_file"]

MAGIC = b"\x55\x4c\x6f\x67\x01\x12\x35"
VERSION = 1
POSITION_TOPIC = "vehicle_local_position"
POSITION_FIELDS = ("x", "y", "z", "vx", "vy", "vz", "heading")  # metres NED, m/s, radians
POSITION_FORMAT = f"{POSITION_TOPIC}:uint64_t timestamp;" + "".join(f"float {f};" for f in POSITION_FIELDS)
LOG_LEVEL_INFO = ord("6")  # 'L' levels are the syslog digits as characters ('6' = INFO)


def _message(kind: str, payload: bytes) -> bytes:
    return struct.pack("<HB", len(payload), ord(kind)) + payload


def _info(kind: str, key: str, value: bytes) -> bytes:
    encoded = key.encode()
    return _message(kind, struct.pack("<B", len(encoded)) + encoded + value)


def ulog_file(
    start_us: int,
    info: dict[str, str],
    params: dict[str, int | float],
    samples: Iterable[Sequence[float]],
    messages: Iterable[tuple[int, str]] = (),
) -> bytes:
    """A ULog file: ``info`` strings, ``params`` (int -> int32_t, float -> float), ``samples`` of
    ``(timestamp_us, x, y, z, vx, vy, vz, heading)`` logged as ``vehicle_local_position``, and
    ``messages`` of ``(timestamp_us, text)`` logged at INFO level."""
    out = [MAGIC, struct.pack("<BQ", VERSION, start_us)]
    out.append(_message("B", bytes(16) + struct.pack("<3Q", 0, 0, 0)))
    out.append(_message("F", POSITION_FORMAT.encode()))
    for key, value in info.items():
        text = value.encode()
        out.append(_info("I", f"char[{len(text)}] {key}", text))
    for name, number in params.items():
        if isinstance(number, int):
            out.append(_info("P", f"int32_t {name}", struct.pack("<i", number)))
        else:
            out.append(_info("P", f"float {name}", struct.pack("<f", number)))
    out.append(_message("A", struct.pack("<BH", 0, 0) + POSITION_TOPIC.encode()))
    events = sorted(
        [(int(s[0]), 0, struct.pack("<HQ7f", 0, int(s[0]), *s[1:])) for s in samples]
        + [(t, 1, struct.pack("<BQ", LOG_LEVEL_INFO, t) + text.encode()) for t, text in messages]
    )
    out += [_message("D" if kind == 0 else "L", body) for _, kind, body in events]
    return b"".join(out)
