"""What the operator is told when many vehicles say the same at once, and when a refusal repeats:
one line on the terminal, every event in the flight log."""

import asyncio
import json

from fleetctl.flight import fanout
from fleetctl.flight.display import folded_events
from fleetctl.flight.events import EventLog
from fleetctl.flight.orders import FleetOrders
from fleetctl.flightlog import FlightLogWriter
from fleetctl.vehicle import CommandRejected, Severity, StatusText

DISARMED = "Disarmed: no takeoff (COM_DISARM_PRFLT)"


class StillClock:
    def now(self) -> float:
        return 7.5

    async def sleep_until(self, t_s: float) -> None:
        await asyncio.sleep(0)


def event_log(tmp_path, shown):
    return EventLog(StillClock(), FlightLogWriter(tmp_path / "f.jsonl"), on_event=shown.append)


def test_two_hundred_vehicles_saying_the_same_in_a_batch_are_one_line_and_two_hundred_log_events(tmp_path):
    shown = []
    events = event_log(tmp_path, shown)
    with events.batch():
        for k in range(200):
            events.status_text(f"v{k}", StatusText(Severity.WARNING, DISARMED, 7.5))
        events("warning", "v7 only: something else", "v7")
    events.log.close()
    assert [(e["vehicle"], e["text"]) for e in shown] == [
        (None, f"200 vehicles: PX4: {DISARMED}"),
        ("v7", "v7 only: something else"),
    ]
    assert shown[0]["vehicles"] == [f"v{k}" for k in range(200)] and shown[0]["px4_severity"] == "WARNING"
    logged = [json.loads(line) for line in (tmp_path / "f.jsonl").read_text().splitlines()]
    assert len(logged) == 201 and {e["type"] for e in logged} == {"event"}
    assert {e["vehicle"] for e in logged[:200]} == {f"v{k}" for k in range(200)}


def test_four_vehicles_alike_are_shown_one_by_one_and_outside_a_batch_nothing_waits(tmp_path):
    shown = []
    events = event_log(tmp_path, shown)
    with events.batch():
        for k in range(4):
            events("warning", "at the end: in Hold", f"v{k}")
        assert shown == []  # held until the batch ends
    assert [e["vehicle"] for e in shown] == ["v0", "v1", "v2", "v3"]
    events("info", "every vehicle landed and disarmed")
    assert shown[-1]["text"] == "every vehicle landed and disarmed"
    events.log.close()


def test_folding_keeps_the_order_of_first_appearance_and_leaves_fleet_events_alone():
    records = [{"level": "warning", "vehicle": f"v{k}", "text": "link lost"} for k in range(5)]
    records.insert(2, {"level": "warning", "vehicle": None, "text": "link lost"})
    shown = folded_events(records)
    assert [(r["vehicle"], r["text"]) for r in shown] == [(None, "5 vehicles: link lost"), (None, "link lost")]


def test_px4_refusing_hold_without_a_position_is_said_once_as_that(tmp_path):
    shown = []
    events = event_log(tmp_path, shown)
    orders = FleetOrders([], events)
    refused = CommandRejected("v3", "COMMAND_DENIED: Switching to Hold is currently not available")
    for _ in range(3):  # the supervisor asks again every 2 s
        orders.report(fanout.FleetResult("hold", (fanout.VehicleResult("v3", "hold", False, refused),)))
    orders.report(fanout.FleetResult("land", (fanout.VehicleResult("v3", "land", False, refused),)))
    events.log.close()
    assert [(e["level"], e["vehicle"], e["text"]) for e in shown] == [
        ("warning", "v3", "PX4 refuses Hold without a position (GNSS lost?): PX4's own failsafe flies it; "
                          "Hold is asked again while it stays in Offboard"),
        ("error", "v3", "land failed: COMMAND_DENIED: Switching to Hold is currently not available"),
    ]
