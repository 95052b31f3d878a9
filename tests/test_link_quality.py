"""The link meter (fleetctl/link_quality.py) and preflight's link checks (fleetctl/preflight/link_checks.py)."""

from __future__ import annotations

import math
from dataclasses import replace
from types import SimpleNamespace

import numpy as np
import pytest

from fleetctl.config import FleetConfig
from fleetctl.config.schema import VehicleConfig
from fleetctl.flight.events import EventLog
from fleetctl.flight.link_watch import LinkWatch, degraded
from fleetctl.link_quality import LinkQuality, link_quality
from fleetctl.preflight.link_checks import link_quality_check, radio_capacity, radio_check
from fleetctl.sim.radio import Channel, RadioLink


def _arrivals(link: RadioLink, seconds: float = 10.0, hz: float = 25.0) -> list[float]:
    """When PX4's position messages (sent every 1/hz s) reach fleetctl through ``link``."""
    channel = Channel.seeded(link, 0)
    sent = np.arange(0.0, seconds, 1 / hz)
    return sorted(at for t in sent if (at := channel.admit(float(t), 40)) is not None)


def test_a_perfect_link_loses_nothing():
    q = link_quality(_arrivals(RadioLink()), 25.0, 10.0, 10.0)
    assert q is not None
    assert q.loss == pytest.approx(0.0, abs=0.005)
    assert q.rate_hz == pytest.approx(25.0, rel=0.01)
    assert q.worst_gap_s == pytest.approx(0.04, abs=0.001)


def test_loss_measured_through_jitter_and_reordering():
    q = link_quality(_arrivals(RadioLink(delay_ms=50, jitter_ms=20, loss=0.05, reorder=True, seed=4), 60), 25.0,
                     60.0, 60.0)
    assert q is not None and 0.02 <= q.loss <= 0.08  # the median interval: a little under, never over 10 %


def test_bursts_of_four_show_as_loss_and_gaps():
    q = link_quality(_arrivals(RadioLink(delay_ms=150, jitter_ms=50, loss=0.2, burst=4, seed=3), 30), 25.0,
                     30.0, 30.0)
    assert q is not None
    assert q.loss == pytest.approx(0.2, abs=0.05)
    assert q.worst_gap_s >= 0.2  # four lost in a row: five intervals of silence


def test_a_late_sender_is_slow_not_lossy():
    late = list(np.arange(0.0, 10.0, 1 / 20.0))  # asked 25 Hz, sent at 20 Hz on time
    q = link_quality(late, 25.0, 10.0, 10.0)
    assert q is not None and q.loss == pytest.approx(0.0, abs=0.005) and q.rate_hz == pytest.approx(20.0, rel=0.01)


def test_too_few_messages_are_not_judged():
    assert link_quality([0.0, 0.04, 0.08], 25.0, 1.0, 10.0) is None


def _q(loss=0.0, rate=25.0, gap=0.04, rtt=math.nan, silent=0.01) -> LinkQuality:
    return LinkQuality(10.0, 250, rate, 25.0, loss, gap, rtt, silent)


@pytest.mark.parametrize(
    ("quality", "status", "says"),
    [
        (_q(), "pass", "position 25.0 Hz of 25 asked, 0.0 % lost"),
        (_q(loss=0.05), "warn", "more than [preflight] link_loss_warn = 2 % lost"),
        (_q(rtt=0.6), "warn", "commands answered only after MAVSDK resent them (500 ms)"),
        (_q(gap=0.6), "warn", "silent for half of [safety] link_timeout_s = 1 s"),
        (_q(loss=0.2, gap=0.3), "fail", "more than [preflight] link_loss_max = 10 % lost; 20 Hz offboard needs better"),
        (_q(rate=14.0), "fail", "under 75% of the loop's 20 Hz"),
        (_q(rate=17.7), "pass", "position 17.7 Hz of 25 asked"),  # PX4 SITL on a loaded machine
        (_q(gap=1.2), "fail", "silent for [safety] link_timeout_s = 1 s"),
        (None, "fail", "too few position messages heard to judge the link"),
    ],
)
def test_link_quality_check(quality, status, says):
    check = link_quality_check("px4-3", quality, FleetConfig())
    assert (check.vehicle, check.name, check.status) == ("px4-3", "link quality", status)
    assert says in check.detail


def test_a_57600_baud_radio_carries_one_vehicle_at_20_hz():
    assert radio_capacity(57600, 1893.0 + 2547.8) == 1  # 5.76 kB/s over 4.44 kB/s a vehicle (radio_demand.py)
    assert radio_capacity(115200, 1893.0 + 2547.8) == 2
    vehicles = tuple(VehicleConfig(f"px4-{k}", f"udpin://127.0.0.1:{24544 + k}") for k in range(4))
    config = replace(FleetConfig(), vehicles=vehicles)
    shared = replace(config, preflight=replace(config.preflight, radio_baud=57600, radio_shared=True))
    check = radio_check(shared, {"px4-0": _q(loss=0.4), "px4-1": None})
    assert check.status == "fail"
    assert check.detail.startswith("4 vehicles share it: a 57600 baud radio (5.76 kB/s) carries 1 vehicle(s) at "
                                   "20 Hz (4.44 kB/s each: 1.89 up, 2.55 down); fly at most 1")
    assert check.detail.endswith("(heard: px4-0 40 % lost, px4-1 not measured)")
    two = replace(shared, vehicles=shared.vehicles[:2])
    assert radio_check(two, {}).status == "fail"
    one = replace(shared, vehicles=shared.vehicles[:1])
    assert radio_check(one, {}).status == "pass"
    fast = replace(two, preflight=replace(two.preflight, radio_baud=115200))
    assert radio_check(fast, {}).status == "pass"  # 11.52 kB/s carries two
    own = replace(config, preflight=replace(config.preflight, radio_baud=57600))
    assert radio_check(own, {}).detail.startswith("each vehicle on its own radio")
    assert radio_check(own, {}).status == "pass"


# --- in flight: the link watch (fleetctl/flight/link_watch.py) -----------------------------------


class _Metered:
    """A vehicle whose status carries a link measurement the test sets."""

    def __init__(self, vid: str) -> None:
        self.id, self.quality = vid, _q()

    def status(self):
        return SimpleNamespace(link_quality=self.quality)


class _Clock:
    def __init__(self) -> None:
        self.t = 0.0

    def now(self) -> float:
        return self.t


def test_link_watch_reports_and_tells_a_degrading_link_before_it_is_lost():
    clock, written = _Clock(), []
    events = EventLog(clock, SimpleNamespace(event=written.append))  # type: ignore[arg-type]
    vehicles = [_Metered("px4-0"), _Metered("px4-1")]
    watch = LinkWatch(vehicles, events, FleetConfig())  # type: ignore[arg-type]
    watch.watch(0.0)
    assert [e["kind"] for e in events.events] == ["link"]
    assert events.events[0]["links"]["px4-1"] == {"loss": 0.0, "rate_hz": 25.0, "worst_gap_s": 0.04,
                                                  "round_trip_ms": None}
    vehicles[0].quality = _q(gap=0.6)  # a gap earlier in the window: not now
    vehicles[1].quality = _q(gap=0.6, rtt=0.12, silent=0.6)  # half the 1 s link timeout silent now: not lost yet
    clock.t = 1.0
    watch.watch(1.0)
    watch.watch(1.1)  # within CHECK_S: not judged again
    clock.t = 2.0
    watch.watch(2.0)  # still degraded: said once
    degraded = [e for e in events.events if e["kind"] == "link_degraded"]
    assert [(e["vehicle"], e["level"], e["t"]) for e in degraded] == [("px4-1", "warning", 1.0)]
    assert degraded[0]["text"].endswith("silent for half of [safety] link_timeout_s = 1 s")
    vehicles[1].quality = _q()
    clock.t = 3.0
    watch.watch(3.0)
    assert [(e["kind"], e["vehicle"]) for e in events.events[-1:]] == [("link_recovered", "px4-1")]
    clock.t = 10.0
    watch.watch(10.0)
    assert [e["kind"] for e in events.events].count("link") == 2  # every REPORT_S
    assert written[-1]["kind"] == "link" and written[-1]["t"] == 10.0  # the flight log has every event


def test_a_backend_that_measures_nothing_is_not_watched():
    clock = _Clock()
    events = EventLog(clock, SimpleNamespace(event=lambda r: None))  # type: ignore[arg-type]
    unmetered = SimpleNamespace(id="sim-0", status=lambda: SimpleNamespace(link_quality=None))
    LinkWatch([unmetered], events, FleetConfig()).watch(0.0)  # type: ignore[list-item]
    assert events.events == []


@pytest.mark.parametrize(
    ("quality", "why"),
    [(_q(loss=0.12), "more than [preflight] link_loss_max = 10 % lost"),
     (_q(rate=14.0), "position under 75% of the loop's 20 Hz"),
     (_q(loss=0.05), "")],
)
def test_degraded(quality, why):
    assert degraded(quality, FleetConfig()) == why


def test_a_sender_late_on_its_schedule_is_not_a_lossy_link():
    rng = np.random.default_rng(1)
    t, sent = 0.0, []
    while t < 10.0:  # the emulator's schedule: each message an interval after the last one sent, 0-8 ms late
        sent.append(t)
        t += 0.04 + rng.uniform(0.0, 0.008)
    q = link_quality(sent, 25.0, 10.0, 10.0)
    assert q is not None and q.loss < 0.01 and q.rate_hz < 23.5  # 10 % slow
