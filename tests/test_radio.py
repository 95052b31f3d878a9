"""The simulated radio (fleetctl/sim/radio): its spec, its model, and the relay over real loopback sockets.

Over 300 lines: the relay's every impairment, seeded, and its command, sharing the relay helpers.
"""

from __future__ import annotations

import asyncio
import socket
import struct

import numpy as np
import pytest
from pymavlink.dialects.v20 import common as mavlink2

from fleetctl.sim.emulate.ports import free_base_port
from fleetctl.sim.radio import (
    Air,
    Channel,
    Direction,
    RadioLink,
    RadioRouteError,
    RadioSpec,
    RadioSpecError,
    Route,
    Traffic,
    fleet_routes,
    mavlink_frames,
    open_relay,
    parse_radio_spec,
    relayed_fleet_text,
)

# --- the spec -------------------------------------------------------------------------------


def test_spec_parses_both_directions_and_one_direction():
    spec = parse_radio_spec("delay=50ms,jitter=20ms loss=5% reorder seed=3 down.burst=4 baud=57600 shared")
    assert spec.up == RadioLink(delay_ms=50, jitter_ms=20, loss=0.05, burst=1, reorder=True, seed=3)
    assert spec.down == RadioLink(delay_ms=50, jitter_ms=20, loss=0.05, burst=4, reorder=True, seed=3)
    assert (spec.baud, spec.shared, spec.bytes_per_s) == (57600, True, 5760.0)
    assert parse_radio_spec("delay=0.15s,loss=0.2").up.delay_ms == pytest.approx(150)
    assert parse_radio_spec("").text() == "perfect"
    assert parse_radio_spec(spec.text()) == spec  # the line a log shows reads back the same


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("loss=120%", "radio spec: loss: must be within 0 .. 1"),
        ("delay=fast", "radio spec: delay: expected a number, got 'fast'"),
        ("delay=10,jitter=30", "radio spec: jitter: must be within 0 .. delay (10 ms), got 30"),
        ("burst=0", "radio spec: burst: must be >= 1 datagram, got 0"),
        ("lag=5", "radio spec: unknown field 'lag'"),
        ("up.baud=9600", "radio spec: unknown field 'baud' in 'up.baud=9600'"),
        ("reorder=maybe", "radio spec: reorder: expected a bare flag or yes/no"),
        ("baud=0", "radio spec: baud: must be > 0, got 0"),
    ],
)
def test_spec_errors_name_the_field(text, message):
    with pytest.raises(RadioSpecError, match="^" + message.replace("(", r"\(").replace(")", r"\)").replace(".", r"\.")):
        parse_radio_spec(text)


# --- the model, sans I/O ----------------------------------------------------------------------


def _lost_runs(delivered: list[bool]) -> list[int]:
    runs, n = [], 0
    for ok in delivered:
        if not ok:
            n += 1
        elif n:
            runs.append(n)
            n = 0
    return runs + ([n] if n else [])


def test_burst_loss_rate_and_run_lengths():
    channel = Channel.seeded(RadioLink(loss=0.2, burst=4, seed=5), 0)
    delivered = [channel.admit(0.001 * k, 100) is not None for k in range(40_000)]
    assert 1 - np.mean(delivered) == pytest.approx(0.2, abs=0.01)
    runs = _lost_runs(delivered)
    assert all(r % 4 == 0 for r in runs)
    assert np.mean([r == 4 for r in runs]) > 0.75  # two bursts back to back are the exception (p = 6 %)


def test_independent_loss_when_burst_is_one():
    channel = Channel.seeded(RadioLink(loss=0.05, seed=2), 0)
    delivered = [channel.admit(0.001 * k, 100) is not None for k in range(40_000)]
    assert 1 - np.mean(delivered) == pytest.approx(0.05, abs=0.005)
    assert np.mean(_lost_runs(delivered)) == pytest.approx(1 / 0.95, abs=0.03)  # geometric runs of mean 1/(1-L)


def test_air_carries_its_bytes_per_second_and_drops_past_its_queue():
    air = Air(bytes_per_s=5760, queue_s=0.5)
    sent = [air.transmit(0.0, 288) for _ in range(20)]  # 0.05 s each on air
    assert sent[:11] == pytest.approx([0.05 * (k + 1) for k in range(11)])
    assert sent[11:] == [None] * 9  # the twelfth would wait 0.55 s
    assert air.bytes_sent == 11 * 288


def test_same_seed_same_draws_other_stream_other_draws():
    link = RadioLink(delay_ms=50, jitter_ms=20, loss=0.1, seed=9)

    def draws(stream):
        channel = Channel.seeded(link, stream)
        return [channel.admit(0.01 * k, 60) for k in range(500)]

    assert draws(0) == draws(0)
    assert draws(0) != draws(1)


# --- the relay, over loopback sockets ---------------------------------------------------------


class Ends:
    """A fake PX4 (sends to the route's vehicle address) and a fake fleetctl (listens at its ground address)."""

    def __init__(self) -> None:
        base = free_base_port(2)
        self.route = Route("px4-0", ("127.0.0.1", base), ("127.0.0.1", base + 1))
        self.px4 = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.px4.bind(("127.0.0.1", 0))
        self.ground = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.ground.bind(self.route.ground)
        for s in (self.px4, self.ground):
            s.setblocking(False)
            s.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 1 << 21)

    def close(self) -> None:
        self.px4.close()
        self.ground.close()


async def _receive(sock: socket.socket, until_s: float | list[float], into: list[tuple[float, bytes]]) -> None:
    """Until loop time ``until_s`` (a list: its one element, which may move)."""
    loop = asyncio.get_running_loop()
    end = until_s if isinstance(until_s, list) else [until_s]
    while loop.time() < end[0]:
        try:
            data = sock.recv(4096)
        except BlockingIOError:
            await asyncio.sleep(0.001)
            continue
        into.append((loop.time(), data))


async def _through(spec: RadioSpec, n: int, size: int = 32, every_s: float = 0.002, tail_s: float = 0.5):
    """``n`` numbered datagrams of ``size`` bytes from the fake PX4, ``every_s`` apart: what reached
    fleetctl (arrival time, number, send time) and the relay's counts."""
    ends = Ends()
    relay = await open_relay(spec, [ends.route])
    loop = asyncio.get_running_loop()
    got: list[tuple[float, bytes]] = []
    try:
        end = [float("inf")]
        receiver = asyncio.ensure_future(_receive(ends.ground, end, got))
        for k in range(n):
            ends.px4.sendto(struct.pack("<Id", k, loop.time()).ljust(size, b"x"), ends.route.vehicle)
            await asyncio.sleep(every_s)
        end[0] = loop.time() + tail_s
        await receiver
    finally:
        relay.close()
        ends.close()
    arrivals = [(t, *struct.unpack("<Id", data[:12])) for t, data in got]
    return arrivals, relay.counts("px4-0", Direction.DOWN)


def test_relay_delays_within_delay_plus_minus_jitter():
    arrivals, counts = asyncio.run(_through(parse_radio_spec("delay=40ms,jitter=15ms,reorder"), 300))
    delays_ms = np.array([1000 * (t - sent) for t, _, sent in arrivals])
    assert len(arrivals) == 300 == counts.delivered
    assert delays_ms.min() >= 24.0  # never sooner than delay - jitter (less a millisecond of timer)
    assert np.percentile(delays_ms, 95) <= 60.0  # the tail: a busy machine may add a few ms to a timer
    assert delays_ms.mean() == pytest.approx(40.0, abs=5.0)


def test_relay_keeps_order_unless_reordering():
    in_order, _ = asyncio.run(_through(parse_radio_spec("delay=30ms,jitter=25ms"), 300, every_s=0.001))
    numbers = [k for _, k, _ in in_order]
    assert numbers == sorted(numbers) and len(numbers) == 300
    shuffled, counts = asyncio.run(_through(parse_radio_spec("delay=30ms,jitter=25ms,reorder"), 300, every_s=0.001))
    numbers = [k for _, k, _ in shuffled]
    assert sorted(numbers) == list(range(300))
    assert numbers != sorted(numbers) and counts.overtaken > 30


def test_relay_loses_in_bursts_and_the_seed_repeats_them():
    spec = parse_radio_spec("loss=20%,burst=4,seed=11")
    first, counts = asyncio.run(_through(spec, 1500, every_s=0.0005))
    second, _ = asyncio.run(_through(spec, 1500, every_s=0.0005))
    got = {k for _, k, _ in first}
    assert got == {k for _, k, _ in second}  # the same datagrams lost
    assert counts.lost == 1500 - len(got)
    assert counts.lost / 1500 == pytest.approx(0.2, abs=0.04)
    assert all(r % 4 == 0 for r in _lost_runs([k in got for k in range(1500)]))


def test_relay_holds_the_bandwidth_in_bytes_per_second():
    # 576,000 baud: 57,600 B/s; 150 datagrams of 288 bytes at once take 0.75 s of air
    arrivals, counts = asyncio.run(
        _through(parse_radio_spec("baud=576000,queue=2s"), 150, size=288, every_s=0.0, tail_s=1.5))
    times = sorted(t for t, _, _ in arrivals)
    rate = 288 * (len(times) - 1) / (times[-1] - times[0])
    assert len(times) == 150 and counts.overflowed == 0
    assert rate == pytest.approx(57_600, rel=0.1)


def test_shared_radio_splits_one_budget_between_vehicles():
    async def two_vehicles():
        ends = [Ends(), Ends()]
        routes = [Route(f"px4-{k}", e.route.vehicle, e.route.ground) for k, e in enumerate(ends)]
        relay = await open_relay(parse_radio_spec("baud=57600,shared,queue=0.5s"), routes)
        try:
            for _ in range(40):  # 2 x 40 x 144 bytes offered at once: 2 s of air, 0.5 s of queue
                for e, r in zip(ends, routes, strict=True):
                    e.px4.sendto(b"m" * 144, r.vehicle)
            await asyncio.sleep(0.8)
        finally:
            relay.close()
            for e in ends:
                e.close()
        return [relay.counts(r.name, Direction.DOWN) for r in routes]

    counts = asyncio.run(two_vehicles())
    carried = sum(c.delivered for c in counts)
    assert carried == 21  # 0.5 s of queue at 5,760 B/s: 20 datagrams waiting and the one on air
    assert all(c.delivered >= 9 for c in counts)  # first come, first served: both vehicles get through
    assert sum(c.overflowed for c in counts) == 80 - 21


def test_relay_answers_px4_at_the_address_it_sends_from():
    async def round_trip():
        ends = Ends()
        relay = await open_relay(parse_radio_spec("delay=5ms"), [ends.route])
        loop = asyncio.get_running_loop()
        try:
            ends.px4.sendto(b"heartbeat", ends.route.vehicle)
            down: list[tuple[float, bytes]] = []
            await _receive(ends.ground, loop.time() + 0.2, down)
            ends.ground.sendto(b"setpoint", ("127.0.0.1", relay_port(relay)))
            up: list[tuple[float, bytes]] = []
            await _receive(ends.px4, loop.time() + 0.2, up)
        finally:
            relay.close()
            ends.close()
        return [d for _, d in down], [d for _, d in up], relay.counts("px4-0", Direction.UP)

    def relay_port(relay):
        return relay._sides["px4-0"][1].get_extra_info("sockname")[1]  # noqa: SLF001 - the ground side's port

    down, up, counts = asyncio.run(round_trip())
    assert (down, up, counts.delivered) == ([b"heartbeat"], [b"setpoint"], 1)


# --- the tally of MAVLink frames -------------------------------------------------------------


def _px4_frames() -> tuple[bytes, bytes]:
    """A HEARTBEAT and a GLOBAL_POSITION_INT as PX4 sends them (MAVLink 2, pymavlink's encoder)."""
    mav = mavlink2.MAVLink(None, srcSystem=1, srcComponent=1)
    heartbeat = mav.heartbeat_encode(2, 12, 157, 0, 4).pack(mav)
    position = mav.global_position_int_encode(1000, 454671160, -737578370, 240000, 5000, 1, 2, 3, 9000).pack(mav)
    return heartbeat, position


def test_frames_of_a_datagram_by_message_and_wire_size():
    heartbeat, position = _px4_frames()
    assert (len(heartbeat), len(position)) == (21, 40)  # 10 + payload + 2: 9 and 28 bytes of payload
    assert list(mavlink_frames(b"\x00" + heartbeat + position)) == [(0, 21), (33, 40)]  # a stray byte skipped
    signed = bytearray(position)
    signed[2] |= 0x01  # MAVLINK_IFLAG_SIGNED: 13 bytes of signature follow the CRC
    assert list(mavlink_frames(bytes(signed) + b"s" * 13)) == [(33, 53)]
    assert list(mavlink_frames(heartbeat + position[:20])) == [(0, 21)]  # a frame cut short is not counted
    v1 = bytes([0xFE, 9, 0, 1, 1, 0]) + b"p" * 9 + b"cc"  # MAVLink 1 HEARTBEAT: 6 + 9 + 2
    assert list(mavlink_frames(v1)) == [(0, 17)]


def test_traffic_by_second_and_message():
    heartbeat, position = _px4_frames()
    traffic = Traffic()
    for k in range(40):  # 20 positions a second for 2 s, a heartbeat a second
        t = 100.0 + 0.05 * k
        traffic.add(t, position + (heartbeat if k % 20 == 0 else b""))
    assert traffic.window(100, 102) == {33: (40, 1600), 0: (2, 42)}
    assert traffic.bytes_per_s(100, 102) == pytest.approx(821.0)
    assert traffic.bytes_per_s(101, 102) == pytest.approx(821.0)
    assert traffic.bytes_per_s(102, 110) == 0.0
    assert Traffic.from_json(traffic.to_json()).window(100, 102) == traffic.window(100, 102)


def test_relay_tallies_what_is_offered_lost_or_not():
    heartbeat, position = _px4_frames()

    async def offered():
        ends = Ends()
        relay = await open_relay(parse_radio_spec("loss=50%,seed=4"), [ends.route])
        try:
            for _ in range(100):
                ends.px4.sendto(heartbeat + position, ends.route.vehicle)
                await asyncio.sleep(0.001)
            await asyncio.sleep(0.1)
        finally:
            relay.close()
            ends.close()
        return relay

    relay = asyncio.run(offered())
    traffic = relay.traffic[("px4-0", Direction.DOWN)]
    counts = relay.counts("px4-0", Direction.DOWN)
    assert counts.lost > 20  # the loss draw took some ...
    seconds = sorted(traffic.seconds)
    assert traffic.window(seconds[0], seconds[-1] + 1) == {0: (100, 2100), 33: (100, 4000)}  # ... the tally all


# --- routes from a fleet file ------------------------------------------------------------------

FLEET = '''[[vehicles]]
id = "px4-0"
url = "udpin://127.0.0.1:14544"

[[vehicles]]
id = "px4-1"
url = "udpin://0.0.0.0:14545"
'''


def test_fleet_routes_and_the_relayed_fleet_file():
    assert fleet_routes(FLEET, 10000) == [
        Route("px4-0", ("127.0.0.1", 14544), ("127.0.0.1", 24544)),
        Route("px4-1", ("127.0.0.1", 14545), ("127.0.0.1", 24545)),
    ]
    relayed = relayed_fleet_text(FLEET, 10000)
    assert 'url = "udpin://127.0.0.1:24544"' in relayed and 'url = "udpin://127.0.0.1:24545"' in relayed


def test_fleet_routes_refuse_a_vehicle_not_on_udpin():
    with pytest.raises(RadioRouteError, match="every vehicle's url must be udpin"):
        fleet_routes(FLEET.replace("udpin://0.0.0.0:14545", "serial:///dev/ttyUSB0:57600"), 10000)
    with pytest.raises(RadioRouteError, match="px4-0: url port 14544 \\+ offset 60000 is not a port"):
        fleet_routes(FLEET, 60000)
