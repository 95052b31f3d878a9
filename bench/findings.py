"""The summary at the top of RESULTS.md, written from the run's numbers (no figure typed by hand).

Which explanation is given depends on what the run shows (a watchdog trip, a burst of fallback
events, the CPU of both processes against the cores); the explanations themselves come from
profiling these flights with py-spy and reading ``mission.py`` / ``cli.py``.
"""

from __future__ import annotations

import math
import os

from bench.common import Section, fmt
from bench.flight_result import Flight, holds_20hz


def _by_title(sections: list[Section], word: str) -> Section | None:
    return next((s for s in sections if word in s.title), None)


def _why(f: Flight) -> str:
    text = " ".join(f.events)
    parts = []
    pairs = f.n * (f.n - 1) // 2
    burst = not f.sensors and f.fallback_events >= max(2, pairs // 2)  # one event per pair (before 857763a)
    if burst and "watchdog" in text and f.mission_ticks < 100:
        parts.append(
            f"at the first mission tick the loop reports every pair without a fresh UWB range as its own event "
            f"({pairs} at N = {f.n}: `Mission._note_fallbacks`), each written to the log and printed through rich "
            "to stderr (`cli.py` `print_event`); that tick runs longer than the watchdog's 0.3 s, the watchdog "
            "halts every vehicle (zero velocity, Hold), the failsafes see them leave offboard and hold the fleet, "
            "and a real-path flight then waits in `held` for the operator")
    elif burst and f.missed_at_s and all(abs(t - f.first_mission_t_s) < 0.5 for t in f.missed_at_s):
        parts.append(
            f"every missed tick (at t = {', '.join(f'{t:.2f}' for t in f.missed_at_s)} s) and the worst late "
            f"({fmt(f.late_max_ms, 1)} ms at t = {f.worst_late_t_s:.2f} s) are at the first mission tick, where the "
            f"loop emits {pairs} 'no fresh UWB range' events, one per pair (`Mission._note_fallbacks`), each logged "
            "and printed through rich; outside that tick the loop keeps its schedule")
    elif "watchdog" in text:
        parts.append("ticks stalled past the watchdog's 0.3 s (each trip sends zero velocity and Hold to every "
                     "vehicle, and the failsafes then hold the fleet)")
    if "climb timed out" in text or "climb not done" in f.error:
        parts.append("the climb never completed")
    if "below the floor" in text:
        parts.append("the separation floor held the fleet (the potential law packs this many vehicles together)")
    if f.missed_at_s and not parts:
        more = " ..." if len(f.missed_at_s) > 5 else ""
        parts.append(f"{f.missed_ticks} missed ticks (after the ticks at t = "
                     f"{', '.join(f'{t:.2f}' for t in f.missed_at_s[:5])}{more} s), late p99 {fmt(f.late_p99_ms)} ms")
    elif f.late_p99_ms >= 5.0 and not any("late" in x for x in parts):
        parts.append(f"late p99 {fmt(f.late_p99_ms)} ms")
    if f.died:
        parts.append(f"fleetctl was {f.died}")
    if f.error and not parts:
        parts.append(f.error)
    load = f.cpu_per_s + f.emulator_cpu_per_s
    if math.isfinite(load):
        parts.append(f"fleetctl and the emulator used {load:.2f} of the {os.cpu_count()} cores "
                     f"(fleetctl {f.cpu_per_s:.2f}, in {f.threads} threads)")
    elif math.isfinite(f.cpu_whole_per_s):
        parts.append(f"fleetctl used {f.cpu_whole_per_s:.2f} CPU s/s over its run")
    return "; ".join(parts) if parts else "see the table"


def _real_path_targets(mav: list[Flight], sensors_4: Flight | None, floor: dict[int, float]) -> list[str]:
    """What must hold for the MAVLink-only flights (CPU per vehicle against the floor, lateness,
    memory), each rule with its verdict."""
    def ratio(f: Flight) -> float:
        per = floor.get(f.n, math.nan)
        return f.cpu_per_vehicle_ms_s / per if per and per > 0 else math.nan

    def ok(good: bool) -> str:
        return "yes" if good else "**no**"

    rules = []
    by_n = {f.n: f for f in mav}
    if (f := by_n.get(4)) is not None:
        rules.append(f"N = 4: CPU per vehicle x{ratio(f):.1f} the floor's (<= 2: {ok(ratio(f) <= 2)}), late p99 "
                     f"{fmt(f.late_p99_ms)} ms (< 2: {ok(f.late_p99_ms < 2)}), peak RSS {fmt(f.peak_rss_mb, 0)} MB "
                     f"(< 120: {ok(f.peak_rss_mb < 120)})")
    if sensors_4 is not None:
        r = ratio(sensors_4)
        rules.append(f"N = 4 with lasers and UWB over TCP: x{r:.1f} the MAVLink floor's (<= 2.5: {ok(r <= 2.5)})")
    if (f := by_n.get(16)) is not None:
        rules.append(f"N = 16: 20 Hz held {ok(holds_20hz(f))} ({f.missed_ticks} missed, late p99 {fmt(f.late_p99_ms)} "
                     f"ms), CPU per vehicle x{ratio(f):.1f} the floor's (<= 2.5: {ok(ratio(f) <= 2.5)})")
    for n in (32, 64):
        if (f := by_n.get(n)) is not None:
            held = f.mission_ticks > 0 and f.missed_ticks == 0 and f.late_p99_ms < 10 and f.tick_rate_hz >= 19.9
            rules.append(f"N = {n}: 20 Hz with late p99 < 10 ms {ok(held)} ({f.missed_ticks} missed, late p99 "
                         f"{fmt(f.late_p99_ms)} ms), exit code {f.exit_code}")
    return [f"- The real path's targets: {'; '.join(rules)}."] if rules else []


def _mavsdk_floor(mav: list[Flight], section: Section | None, floor: dict[int, float]) -> list[str]:
    """How far fleetctl's MAVSDK backend alone is from the pymavlink floor, and fleetctl from it."""
    if section is None:
        return []
    steps: dict[int, dict[str, float]] = section.data["per_vehicle_ms_s"]
    by_n = {f.n: f for f in mav}
    parts = []
    for n, ms in steps.items():
        text = (f"N = {n}: {fmt(ms['links'], 2)} / {fmt(ms['subscribed'], 2)} / {fmt(ms['setpoints'], 2)} ms/s "
                f"per vehicle")
        if floor.get(n, 0) > 0:
            text += f" (setpoints x{ms['setpoints'] / floor[n]:.1f} the pymavlink floor)"
        if (f := by_n.get(n)) is not None and math.isfinite(f.cpu_per_vehicle_ms_s) and ms["setpoints"] > 0:
            text += f", fleetctl x{f.cpu_per_vehicle_ms_s / ms['setpoints']:.1f} it"
        parts.append(text)
    return ["- fleetctl's MAVSDK links without the laws (`python -m bench mavsdk-floor`: connections and stream "
            "rates only / with fleetctl's subscriptions / and a setpoint per vehicle at 20 Hz): " + "; ".join(parts)
            + "."] if parts else []


def findings(sections: list[Section]) -> str:
    lines = ["## Findings", ""]
    real = _by_title(sections, "Real path")
    if real is not None:
        lines += _real_path(real, sections)
    lines += _repeated(_by_title(sections, "Repeated"))
    lines += _control(_by_title(sections, "Control"))
    sim = _by_title(sections, "Simulator")
    if sim is not None:
        speeds = ", ".join(f"{k.replace('-', ' ')}: {v['speed']:.1f}x" for k, v in sim.data.items())
        lines.append(f"- Simulator (lockstep) speed, simulated s per wall s: {speeds}. At N = 64 the flight log is "
                     "a large part of the wall time (2016 pair ranges a tick in the log).")
    return "\n".join(lines) + "\n"


def _real_path(real: Section, sections: list[Section]) -> list[str]:
    """The real path's findings: N = 4, where 20 Hz held, CPU against the floor, the profile, the
    targets, the MAVSDK floor, and what ``--forward`` costs."""
    flights: list[Flight] = real.data["flights"]
    mav = [f for f in flights if not f.sensors and not math.isfinite(f.forwarded_per_s)]
    with_sensors = [f for f in flights if f.sensors]
    floor = _by_title(sections, "Floor")
    per_vehicle = floor.data["per_vehicle_ms_s"] if floor is not None else {}
    lines = _four_vehicles(next((f for f in mav if f.n == 4), None))
    for label, group in (("MAVLink only", mav), ("with lasers and UWB over TCP", with_sensors)):
        if not group:
            continue
        held = [f.n for f in group if holds_20hz(f)]
        failed = [f for f in group if not holds_20hz(f)]
        text = f"- {label}: 20 Hz held at N = {', '.join(map(str, held)) or 'none'}"
        for k, f in enumerate(failed[:3]):
            text += f"; **not held at N = {f.n}**: {_why(f)}" if k == 0 else f"; N = {f.n}: {_why(f)}"
        lines.append(text + ".")
    ratios = [f"N = {f.n}: {fmt(f.cpu_per_vehicle_ms_s, 1)} vs {fmt(per_vehicle[f.n], 2)} ms/s "
              f"(x{f.cpu_per_vehicle_ms_s / per_vehicle[f.n]:.0f})"
              for f in mav
              if f.n in per_vehicle and math.isfinite(f.cpu_per_vehicle_ms_s) and per_vehicle[f.n] > 0
              and f.mission_ticks >= 100]
    if ratios:
        lines.append("- CPU per vehicle, fleetctl vs the pymavlink floor (MAVLink only, per second of flight): "
                     + "; ".join(ratios) + ".")
    lines += _profile(real.data.get("profile") or {})
    lines += _real_path_targets(mav, next((f for f in with_sensors if f.n == 4), None), per_vehicle)
    lines += _mavsdk_floor(mav, _by_title(sections, "MAVSDK floor"), per_vehicle)
    return lines + _forwarding([f for f in flights if math.isfinite(f.forwarded_per_s)], mav)


def _four_vehicles(four: Flight | None) -> list[str]:
    if four is None:
        return []
    verdict = "holds" if holds_20hz(four) else "does **not** hold"
    return [
        f"- **4 vehicles against the emulator: 20 Hz {verdict}**: {fmt(four.tick_rate_hz, 2)} Hz, late_ms "
        f"p50 / p99 / max {fmt(four.late_p50_ms)} / {fmt(four.late_p99_ms)} / {fmt(four.late_max_ms)} ms, "
        f"{four.missed_ticks} missed ticks; fleetctl used {fmt(four.cpu_per_s, 3)} CPU s per s of flight "
        f"and peaked at {fmt(four.peak_rss_mb, 0)} MB RSS; changed setpoints reached each vehicle every "
        f"{fmt(four.setpoints.changed_gap_p50_ms, 1) if four.setpoints else '-'} ms (p99 "
        f"{fmt(four.setpoints.changed_gap_p99_ms, 1) if four.setpoints else '-'} ms)."]


def _profile(prof: dict) -> list[str]:
    if not prof.get("threads"):
        return []
    total = prof["total"]
    parts = [f"{name} {cpu:.3f} ({100 * cpu / total:.0f}%)" for name, _, cpu in prof["threads"][:4]]
    return [
        f"- Where fleetctl's CPU goes at N = {prof['n']} ({total:.3f} CPU s/s): " + "; ".join(parts)
        + ". The fleet shares one `Mavsdk` (docs/mavsdk-fleet.md): its C++ threads (a receiver per "
        "connection) parse every message, and every message of a subscribed stream is a ctypes callback "
        "into Python on its one callback thread, which writes the telemetry cache; the streams the laws "
        "read (position with velocity and heading, the distance sensor) come at the loop's 20 Hz."]


def _forwarding(forwarded: list[Flight], mav: list[Flight]) -> list[str]:
    costs = []
    for f in forwarded:
        plain = next((m for m in mav if m.n == f.n), None)
        if plain is not None and math.isfinite(plain.cpu_per_s) and math.isfinite(f.cpu_per_s):
            costs.append(f"N = {f.n}: {fmt(f.cpu_per_s, 3)} vs {fmt(plain.cpu_per_s, 3)} CPU s/s without "
                         f"({f.forwarded_per_s:.0f} datagrams/s forwarded, 20 Hz held: {holds_20hz(f)})")
    if not costs:
        return []
    return ["- `--forward` to a ground station (every vehicle's MAVLink, one way): " + "; ".join(costs) + "."]


def _repeated(repeated: Section | None) -> list[str]:
    if repeated is None:
        return []
    d = repeated.data
    return [f"- **Repeated flights, N = {d['n']}: {d['passed']} of {len(d['flights'])} passed, "
            f"{d['crashes']} crashed** (exit 0, 20 Hz, late p99 < 10 ms; `python -m bench repeat`)."]


def _control(control: Section | None) -> list[str]:
    if control is None:
        return []
    d = control.data["sizes"]
    ns = sorted(d)
    lo, hi = ns[0], ns[-1]
    slowest = max(ns, key=lambda n: d[n]["localize"]["p50"])
    busiest = max(ns, key=lambda n: d[n]["total"]["p99"])
    return [
        "- Control computation per tick (laws + ranging + localization): median "
        f"{fmt(d[lo]['total']['p50'], 2)} ms "
        f"at N = {lo}, {fmt(d[hi]['total']['p50'], 2)} ms at N = {hi} (p99 {fmt(d[hi]['total']['p99'], 1)} ms); "
        f"localization is slowest at N = {slowest} (median {fmt(d[slowest]['localize']['p50'], 2)} ms: ranges "
        "gated as long, one solve each above 8 ranges, docs/localization.md); the most a tick took, p99 "
        f"{fmt(d[busiest]['total']['p99'], 1)} ms at N = {busiest}, is {d[busiest]['total']['p99'] / 50.0:.0%} "
        "of the 50 ms tick."]
