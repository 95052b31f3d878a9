"""The live readings of every laser and UWB link of a fleet file (``fleetctl sensors``, ``commands/sensors.py``).

It reads the serial ports only (:class:`SerialSensors`) and connects to no vehicle: a
``laser = "mavlink"`` shows as "via PX4, not read here". A snapshot is one JSON-ready dict::

    {"vehicles": [{"id": "v0",
                   "laser": {"distance_m": 4.321, "status": "ok", "rate_hz": 49.8, "age_s": 0.01, ...},
                   "uwb": {"ranges": {"2": 10.314, "9": 7.9}, "rate_hz": 20.0, ...}}],
     "errors": [...], "warnings": [...]}

Besides the keys above, each port has ``url``, ``connected``, ``counters`` (checksum errors,
resyncs, reconnects, open failures; for UWB also ranges to unknown node ids, invalid ranges and
local node id mismatches) and ``error``: ``null``, or a line naming the vehicle and the URL when
the port is not connected. ``laser``/``uwb`` is ``null`` for a vehicle without that sensor. UWB
``ranges`` are keyed by remote node id as a string (unknown ids included, so a misconfigured node
shows up) and hold the newest range to each node younger than :data:`RANGE_SHOWN_FOR_S`. Ages are
``null`` before the first reading. ``errors`` collects the ports that are not connected (exit
code 1); ``warnings`` the ports that are connected but silent, and ignored node ids.
"""

from __future__ import annotations

import asyncio
import time
from collections.abc import Callable
from typing import Any

from rich.console import Group
from rich.table import Table
from rich.text import Text

from fleetctl.config import FleetConfig
from fleetctl.flightlog import rounded
from fleetctl.sensors.fleet_sensors import MAVLINK_LASER, PortStatus, SerialSensors

__all__ = [
    "MAVLINK_NOTE",
    "JSON_LINES_PERIOD_S",
    "ONCE_LISTEN_S",
    "REFRESH_PERIOD_S",
    "RANGE_SHOWN_FOR_S",
    "build_snapshot",
    "render_table",
    "sensor_snapshot",
    "watch_sensors",
]

MAVLINK_NOTE = "via PX4, not read here"
ONCE_LISTEN_S = 1.5  # --once: listen this long, so that rates cover about a second of readings
RANGE_SHOWN_FOR_S = 2.0
REFRESH_PERIOD_S = 0.25  # the live table, about 4 Hz
JSON_LINES_PERIOD_S = 1.0  # --json without --once: one snapshot a line, this often


def _port_error(status: PortStatus, listened_s: float) -> str | None:
    if status.connected:
        return None
    where = f"vehicle {status.vehicle_id} {status.kind}"
    detail = status.last_error
    if detail is not None:  # pyserial repeats the URL: "cannot open URL: Could not open port URL: why"
        detail = detail.replace(f"Could not open port {status.url}: ", "")
    if detail is None:
        return f"{where}: {status.url}: not connected after {listened_s:.1f} s"
    return f"{where}: {detail}" if status.url in detail else f"{where}: {status.url}: {detail}"


def _counters(status: PortStatus) -> dict[str, int]:
    c = status.counters
    out = {
        "bytes": c.bytes,
        "frames": c.frames,
        "checksum_errors": c.checksum_errors,
        "resyncs": c.resyncs,
        "reconnects": c.reconnects,
        "open_failures": c.open_failures,
    }
    if status.kind == "uwb":
        out |= {
            "unknown_nodes": status.unknown_nodes,
            "invalid_ranges": status.invalid_ranges,
            "local_node_mismatches": status.local_node_mismatches,
        }
    return out


def _port_common(status: PortStatus, listened_s: float) -> dict[str, Any]:
    return {
        "url": status.url,
        "connected": status.connected,
        "rate_hz": round(status.rate_hz, 1),
        "age_s": rounded(status.age_s, 3),
        "counters": _counters(status),
        "error": _port_error(status, listened_s),
    }


def _laser(status: PortStatus, listened_s: float) -> dict[str, Any]:
    reading = status.latest_laser
    return {
        "distance_m": rounded(reading.distance_m, 3) if reading is not None else None,
        "status": reading.status.value if reading is not None else "none",
        **_port_common(status, listened_s),
    }


def _uwb(status: PortStatus, node: int, now_s: float, listened_s: float) -> dict[str, Any]:
    ranges = {str(r.remote_node): round(r.range_m, 3) for r in status.ranges if now_s - r.stamp_s <= RANGE_SHOWN_FOR_S}
    return {"node": node, "ranges": ranges, **_port_common(status, listened_s)}


def build_snapshot(config: FleetConfig, sensors: SerialSensors, listened_s: float) -> dict[str, Any]:
    """The snapshot of every ``[[vehicles]]`` sensor, as described in the module docstring."""
    ports = {(p.vehicle_index, p.kind): p for p in sensors.ports()}
    now_s = time.monotonic()
    vehicles, errors, warnings = [], [], []
    if not config.vehicles:
        warnings.append(f"{config.source}: no [[vehicles]], so no sensor to read (give a fleet file with --config)")
    for i, v in enumerate(config.vehicles):
        entry: dict[str, Any] = {"id": v.id, "laser": None, "uwb": None}
        if v.laser == MAVLINK_LASER:
            entry["laser"] = {"url": MAVLINK_LASER, "distance_m": None, "status": "mavlink", "note": MAVLINK_NOTE}
        for kind in ("laser", "uwb"):
            status = ports.get((i, kind))
            if status is None:
                continue
            port = _laser(status, listened_s) if kind == "laser" else _uwb(status, v.uwb_node, now_s, listened_s)
            entry[kind] = port
            if port["error"] is not None:
                errors.append(port["error"])
            elif status.counters.bytes == 0:
                warnings.append(f"vehicle {v.id} {kind}: {status.url}: connected, no data yet")
            if status.unknown_node_ids:
                ids = ", ".join(map(str, status.unknown_node_ids))
                warnings.append(f"vehicle {v.id} uwb: ranges to node ids not in the fleet file ignored: {ids}")
        vehicles.append(entry)
    return {"vehicles": vehicles, "errors": errors, "warnings": warnings}


async def sensor_snapshot(config: FleetConfig, seconds: float) -> dict[str, Any]:
    """Open every sensor port of ``config``, listen ``seconds``, return one snapshot, close them."""
    sensors = SerialSensors(config)
    await sensors.start()
    try:
        start_s = time.monotonic()
        while (left_s := start_s + seconds - time.monotonic()) > 0:
            sensors.ports()  # drain the readers often, so that no reading is lost to their history cap
            await asyncio.sleep(min(0.1, left_s))
        return build_snapshot(config, sensors, time.monotonic() - start_s)
    finally:
        await sensors.close()


def _fmt(value: float | None, unit: str, digits: int) -> str:
    return "-" if value is None else f"{value:.{digits}f}{unit}"


def _laser_cell(laser: dict[str, Any] | None) -> Text:
    if laser is None:
        return Text("none", style="dim")
    if laser["status"] == "mavlink":
        return Text(MAVLINK_NOTE, style="dim")
    if laser["error"] is not None:
        return Text("unreachable", style="bold red")
    if laser["status"] == "ok":
        return Text(f"{laser['distance_m']:.3f} m")
    return Text(laser["status"].replace("_", " "), style="yellow")


def _errors_cell(port: dict[str, Any] | None) -> str:
    if port is None or "counters" not in port:
        return ""
    c = port["counters"]
    text = f"{c['checksum_errors']}/{c['resyncs']}/{c['reconnects']}"
    return text + f"/{c['unknown_nodes']}" if "unknown_nodes" in c else text


def _rate_age(port: dict[str, Any] | None) -> str:
    if port is None or "counters" not in port:
        return ""
    return f"{_fmt(port['rate_hz'], ' Hz', 1)}\n{_fmt(port['age_s'], ' s', 2)}"


def render_table(snapshot: dict[str, Any]) -> Group:
    """The live view of a snapshot: one row a vehicle, then the error and warning lines."""
    table = Table(title="fleetctl sensors")
    table.add_column("id", no_wrap=True)
    table.add_column("laser", min_width=12)
    table.add_column("rate\nage", no_wrap=True)
    table.add_column("err", no_wrap=True)
    table.add_column("UWB node: m", no_wrap=True)
    table.add_column("rate\nage", no_wrap=True)
    table.add_column("err", no_wrap=True)
    for v in snapshot["vehicles"]:
        laser, uwb = v["laser"], v["uwb"]
        if uwb is None:
            ranges = Text("none", style="dim")
        elif uwb["error"] is not None:
            ranges = Text("unreachable", style="bold red")
        else:
            ranges = Text("\n".join(f"{node}: {m:.3f}" for node, m in uwb["ranges"].items()) or "no ranges")
        table.add_row(
            v["id"], _laser_cell(laser), _rate_age(laser), _errors_cell(laser),
            ranges, _rate_age(uwb), _errors_cell(uwb),
        )
    legend = Text("err: checksum errors/resyncs/reconnects, and for UWB /ranges to unknown node ids", style="dim")
    lines = [Text(e, style="red") for e in snapshot["errors"]] + [Text(w, style="yellow") for w in snapshot["warnings"]]
    return Group(table, legend, *lines)


async def watch_sensors(
    config: FleetConfig, on_snapshot: Callable[[dict[str, Any]], None], period_s: float = REFRESH_PERIOD_S
) -> None:
    """Open every sensor port and call ``on_snapshot`` every ``period_s`` until cancelled; then close them."""
    async with SerialSensors(config) as sensors:
        start_s = time.monotonic()
        while True:
            await asyncio.sleep(period_s)
            on_snapshot(build_snapshot(config, sensors, time.monotonic() - start_s))
