"""Running the radio: routes read from a fleet file, the relayed fleet file, and :func:`run_radio`,
the entry the ``fleetctl radio`` command calls."""

from __future__ import annotations

import asyncio
import re
from collections.abc import Callable, Sequence

from fleetctl.sim.radio.relay import RadioRelay, Route, open_relay
from fleetctl.sim.radio.spec import Direction, RadioSpec

__all__ = ["RadioRouteError", "counts_text", "fleet_routes", "relayed_fleet_text", "run_radio"]

_URL = re.compile(r'^(\s*url\s*=\s*")udpin://([0-9.]+):(\d+)(".*)$', re.M)
_ID = re.compile(r'^\s*id\s*=\s*"([^"]+)"', re.M)


class RadioRouteError(ValueError):
    """A fleet file the radio cannot stand in front of; the message names the vehicle and field."""


def fleet_routes(toml: str, ground_offset: int) -> list[Route]:
    """A route per vehicle of a fleet file's text: PX4 sends to the vehicle's ``udpin`` address, and
    fleetctl is to listen ``ground_offset`` ports above it (:func:`relayed_fleet_text`)."""
    ids = _ID.findall(toml)
    urls = _URL.findall(toml)
    if len(urls) != len(ids):
        raise RadioRouteError(f"radio: every vehicle's url must be udpin://HOST:PORT ({len(ids)} vehicles, "
                              f"{len(urls)} such urls)")
    routes = []
    for vid, (_, host, port, _) in zip(ids, urls, strict=True):
        ground = int(port) + ground_offset
        if not 1 <= ground <= 65535:
            raise RadioRouteError(f"radio: {vid}: url port {port} + offset {ground_offset} is not a port")
        routes.append(Route(vid, (host if host != "0.0.0.0" else "127.0.0.1", int(port)), ("127.0.0.1", ground)))
    return routes


def relayed_fleet_text(toml: str, ground_offset: int) -> str:
    """The fleet file with each vehicle's url moved to the port the radio delivers to."""
    fleet_routes(toml, ground_offset)  # the same refusals
    return _URL.sub(lambda m: f"{m[1]}udpin://127.0.0.1:{int(m[3]) + ground_offset}{m[4]}", toml)


def counts_text(relay: RadioRelay) -> str:
    """A line per route and direction: what the radio did."""
    lines = []
    for route in relay.routes:
        for direction in Direction:
            c = relay.counts(route.name, direction)
            lines.append(
                f"{route.name} {direction.value:>4}: {c.received} in, {c.delivered} out, {c.lost} lost, "
                f"{c.overflowed} overflowed ({100 * c.loss:.1f} %), {c.overtaken} overtaken, "
                f"delay mean {c.delay_mean_ms:.0f} ms max {1000 * c.delay_max_s:.0f} ms"
            )
    return "\n".join(lines)


async def run_radio(
    spec: RadioSpec,
    routes: Sequence[Route],
    *,
    duration_s: float | None = None,
    report_every_s: float = 0.0,
    say: Callable[[str], None] = print,
    stop: asyncio.Event | None = None,
) -> RadioRelay:
    """Relay every route through a radio as ``spec`` says until ``stop`` is set, ``duration_s``
    passes or the task is cancelled; says the counts every ``report_every_s`` (0: only at the end).

    Help text of ``fleetctl radio FLEET.toml --link SPEC [--offset 10000] [--write-config OUT]``:
    stand a simulated radio between each vehicle's PX4 and fleetctl. PX4 keeps sending to the
    fleet file's udpin port; the radio listens there, and delivers to the port ``--offset`` above
    it, where the fleet file written by ``--write-config`` has fleetctl listen. SPEC is one line,
    e.g. ``delay=50ms,jitter=20ms,loss=5%,reorder`` or ``baud=57600,shared``: fields delay,
    jitter (ms), loss (5% or 0.05), burst (losses in runs of k), reorder (off unless given), baud
    (10 bits a byte; both directions share the air), shared (one radio for every vehicle),
    queue (ms a datagram may wait for air), seed; ``up.`` or ``down.`` before a field sets one
    direction. Ctrl-C stops it and prints what it did per vehicle and direction.
    """
    relay = await open_relay(spec, routes)
    loop = asyncio.get_running_loop()
    end = None if duration_s is None else loop.time() + duration_s
    stop = stop or asyncio.Event()
    say(f"radio {spec.text()}: " + ", ".join(f"{r.name} {r.vehicle[1]} -> {r.ground[1]}" for r in relay.routes))
    try:
        while not stop.is_set() and (end is None or loop.time() < end):
            wait = report_every_s or 1.0
            if end is not None:
                wait = min(wait, max(0.0, end - loop.time()))
            try:
                await asyncio.wait_for(stop.wait(), wait)
            except TimeoutError:
                if report_every_s:
                    say(counts_text(relay))
    finally:
        relay.close()
        say(counts_text(relay))
    return relay
