"""Nooploop LinkTrack NodeFrame2/3: layouts, round trip, resync, bounded length."""

from __future__ import annotations

import struct
from collections.abc import Callable
from functools import partial

import pytest
from hypothesis import given
from hypothesis import strategies as st

from fleetctl.sensors.base import UwbRange
from fleetctl.sensors.linktrack import (
    NODEFRAME2_ID,
    NODEFRAME3_ID,
    LinkTrackDecoder,
    LinkTrackRole,
    NodeRange,
    encode_nodeframe,
    to_uwb_ranges,
)

# The NodeFrame1 sample of Nooploop's nlink_unpack/example.c: a valid frame of a type we do not
# parse, so it must be skipped as foreign bytes.
NODEFRAME1_SAMPLE = bytes.fromhex(
    "55 03 44 00 03 00 e8 80 00 00 00 86 00 00 01 51 01 e8 01 f2 02 02 92 09 48 13 02 02 00 5f"
    " 0b 00 86 09 00 9b ff ff c9 37 8a 34 06 ee 37 3f aa 02 02 93 09 00 45 09 00 c4 fc ff 8d"
    " 09 00 66 09 00 c4 fc ff 8e"
)


def int24(mm: int) -> bytes:
    return mm.to_bytes(3, "little", signed=True)


def checksummed(body: bytes) -> bytes:
    return body + bytes([sum(body) & 0xFF])


def hand_nodeframe3() -> bytes:
    """A NodeFrame3 packed from the nlt_nodeframe3_raw_t struct, not with our encoder."""
    nodes = [(0, 2, 10314, 180, 170), (2, 9, -250, 200, 190)]
    length = 21 + 7 * len(nodes) + 1
    body = struct.pack("<2sHBBII4sHB", b"\x55\x05", length, 0, 7, 123456, 987654, b"\0" * 4, 4980, len(nodes))
    for role, node_id, mm, fp, rx in nodes:
        body += struct.pack("<BB3sBB", role, node_id, int24(mm), fp, rx)
    return checksummed(body)


def hand_nodeframe2() -> bytes:
    """A NodeFrame2 packed from the nlt_nodeframe2_raw_t struct (fields as in the .c file)."""
    length = 119 + 13 + 1
    body = struct.pack(
        "<2sHBBI3s9s9s9s12s12s12s6s16s4sI10sHB",
        b"\x55\x04",
        length,
        0,
        3,
        5555,
        b"\x01\x02\x03",
        int24(1000) * 3,
        int24(-5) * 3,
        b"\xaa" * 9,
        b"\x11" * 12,
        b"\x22" * 12,
        b"\xbb" * 12,
        b"\x33" * 6,
        b"\x44" * 16,
        b"\xcc" * 4,
        4444,
        b"\xdd" * 10,
        3300,
        1,
    )
    body += struct.pack("<BB3sBBI2s", 0, 4, int24(7500), 160, 150, 5550, b"\xee\xee")
    return checksummed(body)


def test_nodeframe3_layout_from_nlink_struct() -> None:
    (f,) = LinkTrackDecoder().feed(hand_nodeframe3(), 9.0)
    assert (f.frame_id, f.local_node, f.role) == (NODEFRAME3_ID, 7, LinkTrackRole.NODE)
    assert (f.local_time_ms, f.system_time_ms, f.voltage_v) == (123456, 987654, 4.98)
    assert f.ranges == (
        NodeRange(remote_node=2, distance_m=10.314, fp_rssi_dbm=-90.0, rx_rssi_dbm=-85.0, remote_role=0),
        NodeRange(remote_node=9, distance_m=-0.25, fp_rssi_dbm=-100.0, rx_rssi_dbm=-95.0, remote_role=2),
    )
    assert f.stamp_s == 9.0


def test_nodeframe2_layout_from_nlink_struct() -> None:
    (f,) = LinkTrackDecoder().feed(hand_nodeframe2(), 1.0)
    assert (f.frame_id, f.local_node, f.system_time_ms, f.local_time_ms) == (
        NODEFRAME2_ID,
        3,
        5555,
        4444,
    )
    assert f.voltage_v == 3.3
    assert f.ranges == (NodeRange(4, 7.5, -80.0, -75.0, 0),)


def test_to_uwb_ranges() -> None:
    (f,) = LinkTrackDecoder().feed(hand_nodeframe3(), 4.0)
    assert to_uwb_ranges(f) == [UwbRange(7, 2, 10.314, 4.0), UwbRange(7, 9, -0.25, 4.0)]


def test_encoders_reproduce_the_hand_packed_frames() -> None:
    (f3,) = LinkTrackDecoder().feed(hand_nodeframe3(), 0.0)
    assert (
        encode_nodeframe(7, f3.ranges, system_time_ms=987654, local_time_ms=123456, voltage_v=4.98)
        == hand_nodeframe3()
    )


ranges_strategy = st.lists(
    st.builds(
        NodeRange,
        remote_node=st.integers(0, 255),
        distance_m=st.floats(min_value=-8388.6, max_value=8388.6),
        fp_rssi_dbm=st.integers(0, 255).map(lambda raw: raw / -2.0),
        rx_rssi_dbm=st.integers(0, 255).map(lambda raw: raw / -2.0),
        remote_role=st.integers(0, 6),
    ),
    max_size=12,
)


@pytest.mark.parametrize("encode", [partial(encode_nodeframe, frame_id=f) for f in (NODEFRAME2_ID, NODEFRAME3_ID)])
@given(local_id=st.integers(0, 255), ranges=ranges_strategy, system_time_ms=st.integers(0, 2**32 - 1))
def test_round_trip_within_1_mm(
    encode: Callable[..., bytes], local_id: int, ranges: list[NodeRange], system_time_ms: int
) -> None:
    data = encode(local_id, ranges, system_time_ms=system_time_ms, voltage_v=5.1)
    (f,) = LinkTrackDecoder().feed(data, 2.0)
    assert (f.local_node, f.system_time_ms, f.voltage_v) == (local_id, system_time_ms, 5.1)
    assert len(f.ranges) == len(ranges)
    for got, sent in zip(f.ranges, ranges, strict=True):
        assert got.remote_node == sent.remote_node
        assert abs(got.distance_m - sent.distance_m) <= 0.0005 + 1e-9
        assert (got.fp_rssi_dbm, got.rx_rssi_dbm) == (sent.fp_rssi_dbm, sent.rx_rssi_dbm)
        assert got.remote_role == sent.remote_role


def counters(d: LinkTrackDecoder) -> tuple[int, int, int, int]:
    return d.frames, d.checksum_errors, d.length_errors, d.resyncs


def a(local_id: int, *distances_m: float) -> bytes:
    return encode_nodeframe(local_id, [NodeRange(k, x) for k, x in enumerate(distances_m)])


def bad_checksum(frame: bytes) -> bytes:
    return frame[:-1] + bytes([frame[-1] ^ 0xFF])


def mixed_stream() -> bytes:
    return (
        b"\x00\x55\x13"  # junk with a stray header byte
        + a(1, 3.0, 4.0)
        + bad_checksum(a(2, 5.0))
        + hand_nodeframe2()
        + b"\x55\x05\x60\xea"  # a header claiming 60,000 bytes
        + a(3, 6.0)
        + a(4, 7.0)[:15]  # truncated
        + NODEFRAME1_SAMPLE
        + a(5, 8.0, 9.0, 10.0)
        + b"\x55"
    )


def test_mixed_stream_concrete_result() -> None:
    d = LinkTrackDecoder()
    frames = d.feed(mixed_stream(), 0.5)
    assert [(f.local_node, [r.distance_m for r in f.ranges]) for f in frames] == [
        (1, [3.0, 4.0]),
        (3, [7.5]),
        (3, [6.0]),
        (5, [8.0, 9.0, 10.0]),
    ]
    # frames, checksum errors (bad frame, truncated frame), length errors (60,000), resyncs
    # (leading junk, bad frame, 60,000, truncated + NodeFrame1 sample, the trailing 0x55 waits).
    assert counters(d) == (4, 2, 1, 4)
    assert d.buffered_bytes == 1


def test_split_at_every_byte_boundary_decodes_identically() -> None:
    stream = mixed_stream()
    whole = LinkTrackDecoder()
    expected = whole.feed(stream, 0.5)
    for cut in range(len(stream) + 1):
        d = LinkTrackDecoder()
        assert d.feed(stream[:cut], 0.5) + d.feed(stream[cut:], 0.5) == expected, cut
        assert counters(d) == counters(whole), cut
    bytewise = LinkTrackDecoder()
    got = [f for i in range(len(stream)) for f in bytewise.feed(stream[i : i + 1], 0.5)]
    assert got == expected
    assert counters(bytewise) == counters(whole)


def test_many_frames_in_one_read() -> None:
    stream = b"".join(a(k % 256, k / 10) for k in range(500))
    frames = LinkTrackDecoder().feed(stream, 0.0)
    assert [f.ranges[0].distance_m for f in frames] == [k / 10 for k in range(500)]


@pytest.mark.parametrize("length", [60000, 21 + 8568 * 7 + 1, 119 + 256 * 13 + 1, 21, 0])
def test_absurd_length_is_rejected_at_once_and_does_not_stall(length: int) -> None:
    d = LinkTrackDecoder()
    frame_id = NODEFRAME2_ID if length == 119 + 256 * 13 + 1 else NODEFRAME3_ID
    assert d.feed(bytes([0x55, frame_id]) + length.to_bytes(2, "little"), 0.0) == []
    assert (d.length_errors, d.resyncs, d.buffered_bytes) == (1, 1, 0)
    (f,) = d.feed(a(6, 1.25), 0.0)
    assert f.ranges[0].distance_m == 1.25


def test_length_that_disagrees_with_node_count_is_rejected() -> None:
    frame = bytearray(a(6, 1.0, 2.0))
    frame[20] = 1  # claims one node in a two-node-long frame
    frame[-1] = sum(frame[:-1]) & 0xFF
    d = LinkTrackDecoder()
    assert d.feed(bytes(frame) + a(7, 3.0), 0.0)[0].local_node == 7
    assert (d.frames, d.length_errors) == (1, 1)


def test_buffer_stays_bounded_under_junk() -> None:
    d = LinkTrackDecoder()
    junk = bytes(range(256)) * 400 + b"\x55\x04" * 1000
    assert d.feed(junk, 0.0) == []
    assert d.buffered_bytes <= 119 + 255 * 13 + 1
    d.reset()
    (f,) = d.feed(a(1, 2.0), 0.0)
    assert f.local_node == 1


@pytest.mark.parametrize(
    "call",
    [
        lambda: encode_nodeframe(1, [NodeRange(2, 9000.0)]),  # beyond int24 mm
        lambda: encode_nodeframe(1, [NodeRange(2, float("nan"))]),
        lambda: encode_nodeframe(256, []),
        lambda: encode_nodeframe(1, [NodeRange(2, 1.0, fp_rssi_dbm=-130.0)]),
        lambda: encode_nodeframe(1, [NodeRange(k % 256, 1.0) for k in range(256)], frame_id=NODEFRAME2_ID),
    ],
)
def test_encoders_refuse_unencodable_values(call: Callable[[], bytes]) -> None:
    with pytest.raises(ValueError):
        call()
