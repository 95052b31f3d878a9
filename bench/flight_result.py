"""One real-time flight's numbers (tick rate, lateness, missed ticks, CPU, memory, setpoints) from
its log, its processes' samples and the emulator's record, and the table of them."""

from __future__ import annotations

import math
import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from bench.arrivals import SetpointStats, setpoint_stats
from bench.common import fmt, markdown_table, percentile
from bench.log_tail import LogTail
from bench.procs import Started
from fleetctl.flightlog import read_flight_log

__all__ = ["SETTLE_S", "Flight", "FlightRun", "cpu_rate", "flight_result", "flights_table", "holds_20hz"]

SETTLE_S = 1.0  # setpoints are counted from this long after the mission starts


@dataclass
class Flight:
    n: int
    exit_code: int
    wall_s: float  # whole process
    mission_ticks: int
    tick_rate_hz: float
    late_p50_ms: float
    late_p99_ms: float
    late_max_ms: float
    missed_ticks: int
    compute_p99_ms: float
    cpu_per_s: float  # fleetctl CPU seconds per second of mission
    emulator_cpu_per_s: float
    peak_rss_mb: float
    threads: int
    setpoints: SetpointStats | None
    events: list[str]
    error: str = ""
    sensors: bool = False  # lasers and UWB from the sensor emulator (TCP) too
    missed_at_s: tuple[float, ...] = ()  # log times of the ticks after which ticks were skipped
    worst_late_t_s: float = math.nan  # log time of the latest tick
    first_mission_t_s: float = math.nan
    cpu_whole_per_s: float = math.nan  # fleetctl CPU per wall second over the whole process
    died: str = ""  # the last line of stderr of a process killed by a signal
    fallback_events: int = 0  # 'no fresh UWB range' events in the log
    forwarded_per_s: float = math.nan  # --forward: datagrams the ground station received per wall second

    @property
    def cpu_per_vehicle_ms_s(self) -> float:
        return 1000.0 * self.cpu_per_s / self.n


def cpu_rate(samples: list, t0: float, t1: float) -> float:
    """CPU seconds per wall second between the samples nearest t0 and t1."""
    inside = [s for s in samples if t0 <= s.t_s <= t1]
    if len(inside) < 2:
        return math.nan
    a, b = inside[0], inside[-1]
    return (b.cpu_s - a.cpu_s) / max(b.t_s - a.t_s, 1e-9)


@dataclass(frozen=True)
class FlightRun:
    """What one flight of fleetctl left behind: its size, exit code, wall time, why the driver
    stopped it ("" if it ended on its own), the fleetctl and emulator (or PX4) processes with their
    samples, the log's tail, the log, and the emulator's record of setpoint arrivals."""

    n: int
    code: int
    wall_s: float
    why: str
    fleetctl: Started
    emulator: Started
    tail: LogTail
    log: Path
    arrivals: Path


def flight_result(run: FlightRun) -> Flight:
    """The numbers of one flight, from its log, its processes' samples and the emulator's record."""
    n, code, wall, why, fc, emu, tail = run.n, run.code, run.wall_s, run.why, run.fleetctl, run.emulator, run.tail
    log, arrivals = run.log, run.arrivals
    events: list[str] = []
    error = why or ("" if code == 0 else f"exit code {code}")
    ticks: list[dict] = []
    if log.exists():
        flight = read_flight_log(log)
        ticks = [t for t in flight.ticks if t.get("phase") == "mission"]
        fallback = [e for e in flight.events if "no fresh UWB range" in e.get("text", "")]
        if fallback:
            first_t = fallback[0]["t"]
            same = sum(1 for e in fallback if abs(e["t"] - first_t) < 0.2)
            events.append(f"{len(fallback)} 'no fresh UWB range, using the GNSS distance' event(s), "
                          f"{same} of them within 0.2 s at t = {first_t:.2f} s")
        seen: set[str] = set()
        for e in flight.events:
            text = re.sub(r"\bv\d+\b", "vX", e.get("text", ""))
            if e.get("level") in ("warning", "error") and "UWB" not in text and text not in seen:
                seen.add(text)
                count = sum(1 for x in flight.events if re.sub(r"\bv\d+\b", "vX", x.get("text", "")) == text)
                events.append(f"{e['level']} at t = {e['t']:.2f} s: {text}" + (f" (x{count})" if count > 1 else ""))
    died = ""
    if code < 0 and not why:  # died on its own, not stopped by us
        table = ("[", "\u2502", "\u2514", "\u250c", "\u2503", "\u2517", "\u250f", "\u2521", "\u2500")
        lines = [x for x in fc.stderr().splitlines() if x.strip() and not x.startswith(table)]
        died = f"killed by signal {-code}" + (f" after: {lines[-1].strip()[:160]}" if lines else "")
    whole = cpu_rate(fc.samples, -math.inf, math.inf)
    if not ticks:
        return Flight(n, code, wall, 0, math.nan, math.nan, math.nan, math.nan, 0, math.nan, math.nan, math.nan,
                      max((s.peak_rss_mb for s in fc.samples), default=math.nan),
                      max((s.threads for s in fc.samples), default=0), None, events,
                      error or "no mission ticks", cpu_whole_per_s=whole, died=died)
    t = np.array([k["t"] for k in ticks], float)
    late = np.array([k["loop"]["late_ms"] for k in ticks], float)
    compute = np.array([k["loop"]["compute_ms"] for k in ticks], float)
    steps = np.rint(np.diff(t) * 20.0).astype(int)
    m0, m1 = tail.mission_first_s, tail.mission_last_s
    enough = m1 - m0 > SETTLE_S + 2.0
    stats = setpoint_stats(arrivals, m0 + SETTLE_S, m1) if arrivals.exists() and enough else None
    return Flight(
        n=n, exit_code=code, wall_s=wall, mission_ticks=len(t),
        tick_rate_hz=(len(t) - 1) / (t[-1] - t[0]) if len(t) > 1 else math.nan,
        late_p50_ms=percentile(late, 50), late_p99_ms=percentile(late, 99), late_max_ms=float(late.max()),
        missed_ticks=int(np.sum(np.maximum(steps - 1, 0))), compute_p99_ms=percentile(compute, 99),
        cpu_per_s=cpu_rate(fc.samples, m0, m1), emulator_cpu_per_s=cpu_rate(emu.samples, m0, m1),
        peak_rss_mb=max(s.peak_rss_mb for s in fc.samples), threads=max(s.threads for s in fc.samples),
        setpoints=stats, events=events[:6], error=error,
        missed_at_s=tuple(float(x) for x in t[:-1][steps > 1]), worst_late_t_s=float(t[int(np.argmax(late))]),
        first_mission_t_s=float(t[0]), cpu_whole_per_s=whole, died=died,
    )


def holds_20hz(f: Flight) -> bool:
    return f.mission_ticks > 0 and f.tick_rate_hz >= 19.9 and f.missed_ticks == 0 and f.late_p99_ms < 5.0


def flights_table(flights: list[Flight], floor: dict[int, float] | None) -> str:
    columns = ["N", "sensors", "tick rate Hz", "late p50 / p99 / max ms", "missed ticks", "compute p99 ms",
               "fleetctl CPU s/s", "per vehicle ms/s", "x floor", "peak RSS MB", "threads",
               "emulator CPU s/s", "setpoints /vehicle/s (changed)", "changed gap p50 / p99 ms", "20 Hz held"]
    rows = []
    for f in flights:
        sp = f.setpoints
        ratio = "-"
        if floor and f.n in floor and floor[f.n] > 0 and math.isfinite(f.cpu_per_vehicle_ms_s):
            ratio = f"{f.cpu_per_vehicle_ms_s / floor[f.n]:.1f}"
        rows.append([
            str(f.n), _sensors_label(f), fmt(f.tick_rate_hz, 2),
            f"{fmt(f.late_p50_ms)} / {fmt(f.late_p99_ms)} / {fmt(f.late_max_ms)}", str(f.missed_ticks),
            fmt(f.compute_p99_ms),
            fmt(f.cpu_per_s, 3) if math.isfinite(f.cpu_per_s) else f"({fmt(f.cpu_whole_per_s, 3)})",
            fmt(f.cpu_per_vehicle_ms_s, 1), ratio,
            fmt(f.peak_rss_mb, 0), str(f.threads), fmt(f.emulator_cpu_per_s, 3),
            "-" if sp is None else f"{fmt(sp.per_vehicle_hz, 1)} ({fmt(sp.changed_hz, 1)})",
            "-" if sp is None else f"{fmt(sp.changed_gap_p50_ms, 1)} / {fmt(sp.changed_gap_p99_ms, 1)}",
            ("yes" if holds_20hz(f) else "**no**") + (f" ({f.error})" if f.error else "")
            + (f"; {f.died}" if f.died else ""),
        ])
    return markdown_table(columns, rows, left=2)


def _sensors_label(f: Flight) -> str:
    if f.sensors:
        return "laser + UWB (TCP)"
    if math.isfinite(f.forwarded_per_s):
        return f"MAVLink + `--forward` ({f.forwarded_per_s:.0f} datagrams/s to the ground station)"
    return "MAVLink only"
