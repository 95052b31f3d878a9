"""N vehicles of ``fleetctl emulate`` flown by ``fleetctl hover`` through the real MAVSDK path.

    python -m bench.formations --emulate 16 [--duration 60] [--out docs]

Starts ``fleetctl emulate -n N --write-config F`` (MAVLink 2 over UDP, the lasers and UWB modules
over TCP, ports free at the start; the emulator's ``square`` start, body scenario ``hover``), applies
the PX4 parameter profile (``fleetctl params apply -c F --yes``, as a user's first step), and flies
``fleetctl hover -c F --yes`` in real time. ``fleetctl emulate`` writes ``[swarm] law = "lattice"``
for more than 7 vehicles (``config/formation.py``), so this is the law and spacing of
``configs/sim-many.toml``. The log has no truth (a mavsdk flight): its positions are the vehicles'
GNSS fixes (RTK-class, sigma 0.05 m). It writes its table into the ``any-N-emulated`` block, inside
the "any N" block of ``<out>/results.md``. About the duration plus 40 s of wall time.
"""

from __future__ import annotations

import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from bench.formation_flights import FormationMetrics, formation_metrics
from bench.procs import Started, started, stop
from fleetctl.flightlog import FlightLog, read_flight_log
from fleetctl.sim.emulate.ports import free_base_port

__all__ = ["EMULATED_BEGIN", "EMULATED_END", "emulated_block", "fly_emulated"]

EMULATED_BEGIN = "<!-- any-N-emulated: python -m bench.formations --emulate 16 -->"
EMULATED_END = "<!-- /any-N-emulated -->"
SPACING_M = 5.0  # configs/sim-many.toml's, which fleetctl emulate's fleet file flies for N > 7
WINDOW_S = 30.0
HEADER = ("| N | law | spacing_m | min pair, whole flight m | nearest neighbour, last 30 s m | worst nn error % "
          "| within 10 % from s | separation events | target holds | end | wall s |\n"
          "|---:|---|---:|---:|---:|---:|---:|---:|---|---|---:|")


def _fleetctl(*args: str) -> list[str]:
    return [sys.executable, "-m", "fleetctl", *args]


def _wait_for_file(p: Started, path: Path, timeout_s: float) -> None:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if path.exists() and path.read_text().strip():
            return
        if p.proc.poll() is not None:
            raise RuntimeError(f"fleetctl emulate exited ({p.proc.returncode}): {p.stderr()[-2000:]}")
        time.sleep(0.1)
    raise RuntimeError(f"fleetctl emulate wrote no fleet file within {timeout_s:g} s: {p.stderr()[-2000:]}")


def fly_emulated(n: int, duration_s: float, directory: Path) -> tuple[FlightLog, float]:
    """Fly ``n`` emulated vehicles for ``duration_s`` of mission; the flight log and its wall time."""
    base = free_base_port(n)
    sensor = free_base_port(n, kind=socket.SOCK_STREAM, also_at=(100,))
    fleet, log_path = directory / "emulated.toml", directory / "emulated.jsonl"
    argv = _fleetctl("emulate", "-n", str(n), "--base-port", str(base), "--sensor-port", str(sensor),
                     "--scenario", "hover", "--write-config", str(fleet))
    with started("emulate", argv, directory) as emu:
        _wait_for_file(emu, fleet, 60.0)
        subprocess.run(_fleetctl("params", "apply", "-c", str(fleet), "--yes"), check=True, timeout=180,
                       stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
        t0 = time.perf_counter()
        hover = subprocess.run(_fleetctl("hover", "-c", str(fleet), "--yes", "--duration", f"{duration_s:g}",
                                         "--log", str(log_path)), capture_output=True, text=True,
                               timeout=duration_s + 240)
        wall = time.perf_counter() - t0
        stop(emu, first=2)  # SIGINT, as Ctrl-C
    if hover.returncode != 0:
        raise RuntimeError(f"fleetctl hover exited {hover.returncode}: {hover.stdout[-2000:]}{hover.stderr[-2000:]}")
    return read_flight_log(log_path), wall


def emulated_block(n: int, m: FormationMetrics, log: FlightLog, wall_s: float, duration_s: float) -> str:
    law = log.header["config"]["swarm"]
    fallback = sum(1 for e in log.events if "using the GNSS distance" in e["text"])
    holds = "yes" if m.holds(SPACING_M, float(log.header["config"]["safety"]["min_separation_m"])) else "**no**"
    row = (f"| {n} | {law['law']} | {law['spacing_m']:g} | {m.min_pair_m:.2f} | {m.nn_min_m:.2f} .. {m.nn_max_m:.2f} | "
           f"{100 * m.nn_error_max:.1f} | {m.settled_s:.1f} | {m.separation_events} | {holds} | {m.reason} | "
           f"{wall_s:.0f} |")
    return f"""{EMULATED_BEGIN}
The same formation through the real MAVSDK path: `fleetctl emulate -n {n}` (MAVLink 2 over UDP,
lasers and UWB modules over TCP, the emulator's `square` start) flown by `fleetctl hover` for
{duration_s:g} s of mission in real time, after `fleetctl params apply`; `fleetctl emulate` writes
`[swarm] law = "lattice"` for more than 7 vehicles. Positions from the log's GNSS fixes (a mavsdk
flight has no truth; RTK-class, sigma 0.05 m); {fallback} events of pairs falling back to GNSS. Regenerate with
`python -m bench.formations --emulate {n}`.

{HEADER}
{row}
{EMULATED_END}"""


def run_emulated(n: int, duration_s: float) -> str:
    """Fly, measure, and return the block's text."""
    with tempfile.TemporaryDirectory() as tmp:
        log, wall = fly_emulated(n, duration_s, Path(tmp))
        m = formation_metrics(log, SPACING_M, window_s=WINDOW_S)
    return emulated_block(n, m, log, wall, duration_s)
