"""The real path against real PX4: ``fleetctl hover`` flying N = 4 PX4 v1.15 SITL (SIH) autopilots.

    python -m bench px4 [--duration 30] [--px4 DIR]

As a PX4 user would: ``fleetctl sitl -n 4 --write-config F`` boots the fleet (in a private network
namespace, ``unshare --net``, when this runs as root), ``fleetctl params apply -c F --yes`` sets the
failsafe profile, then

    fleetctl hover -c F --yes --duration 30 --log <log> --end-action hold

is measured exactly as ``bench/realpath.py`` measures it against the emulator (the same
:class:`~bench.flight_result.Flight` and table): tick rate, ``late_ms``, missed ticks, ``compute_ms``,
fleetctl's CPU from ``/proc``; the "emulator CPU" column holds the four PX4 processes' CPU here.
There are no setpoint arrival records (PX4 keeps none we can read). Every process is stopped by its
handle. The section replaces its own in ``bench/RESULTS.md`` (``python -m bench all`` includes it).
"""

from __future__ import annotations

import argparse
import contextlib
import math
import re
import signal
import subprocess
import sys
import tempfile
import time
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path

from bench.common import ProcSample, Section, proc_sample
from bench.emulated_hover import fleetctl_argv
from bench.flight_result import Flight, FlightRun, flight_result, flights_table
from bench.log_tail import POLL_S, LogTail, stuck_reason
from bench.procs import python_module, started, stop
from fleetctl.sitl.launcher import SitlError, find_px4_build

RESULTS = Path(__file__).resolve().parent / "RESULTS.md"
TITLE = "Real path: N = 4 against real PX4 SITL"
BOOT_TIMEOUT_S = 180.0
NETNS = ["unshare", "--net", "sh", "-c", 'ip link set lo up && exec "$@"', "sh"]


@dataclass
class PidGroup:
    """Processes we did not start ourselves (the PX4s ``fleetctl sitl`` started), sampled as one."""

    pids: list[int]
    samples: list[ProcSample] = field(default_factory=list)

    def sample(self) -> None:
        each = [proc_sample(p) for p in self.pids]
        alive = [s for s in each if s is not None]
        if alive:
            self.samples.append(ProcSample(alive[0].t_s, sum(s.cpu_s for s in alive),
                                           sum(s.peak_rss_mb for s in alive), sum(s.threads for s in alive)))


def _netns_works() -> bool:
    try:
        return subprocess.run(["unshare", "--net", "true"], capture_output=True, timeout=10).returncode == 0
    except (OSError, subprocess.TimeoutExpired):
        return False


@dataclass(frozen=True)
class SitlFleet:
    """A booted ``fleetctl sitl`` fleet with its failsafe params applied."""

    config: Path  # its fleet file
    inside: list[str]  # the prefix that runs a command in its network namespace ([] without one)
    pids: list[int]  # the PX4 processes
    workdir: Path  # ``fleetctl sitl --workdir`` (the UWB tag's path is tag.jsonl there)


@contextlib.contextmanager
def sitl_fleet(directory: Path, px4: Path, *sitl_args: str) -> Iterator[SitlFleet]:
    """``fleetctl sitl -n 4 [sitl_args]`` booted (in its own network namespace when it can be) and
    ``fleetctl params apply``'d; stopped by its handle on leaving the block."""
    config, workdir = directory / "sitl.toml", directory / "px4"
    netns = _netns_works()
    sitl_argv = python_module("fleetctl", "sitl", "-n", "4", "--px4", str(px4), "--no-px4-logs",
                              "--workdir", str(workdir), "--write-config", str(config), *sitl_args)
    with started("fleetctl-sitl", [*NETNS, *sitl_argv] if netns else sitl_argv, directory) as sitl:
        inside = ["nsenter", f"--net=/proc/{sitl.pid}/ns/net", "--"] if netns else []
        deadline = time.monotonic() + BOOT_TIMEOUT_S
        while not config.exists():
            if sitl.proc.poll() is not None or time.monotonic() > deadline:
                raise RuntimeError(f"fleetctl sitl did not bring the fleet up: {sitl.stderr()[-2000:]}")
            time.sleep(0.5)
        pids = [int(p) for p in re.findall(r"^# px4-\d+: instance \d+, pid (\d+)", config.read_text(), re.M)]
        applied = subprocess.run([*inside, *python_module("fleetctl", "params", "apply", "-c", str(config), "--yes")],
                                 capture_output=True, text=True, timeout=120)
        if applied.returncode != 0:
            raise RuntimeError(f"params apply failed: {applied.stderr[-2000:]}")
        yield SitlFleet(config, inside, pids, workdir)


def fly_px4(duration_s: float, directory: Path, px4: Path) -> Flight:
    with sitl_fleet(directory, px4) as fleet:
        config, inside, pids = fleet.config, fleet.inside, fleet.pids
        px4s = PidGroup(pids)
        log = directory / "hover-px4.jsonl"
        tail = LogTail(log)
        start = time.monotonic()
        why = ""
        argv = [*inside, *fleetctl_argv(config, duration_s, log)]
        with started("fleetctl-px4", argv, directory, signal.SIGINT) as fc:
            while fc.proc.poll() is None:
                fc.sample()
                px4s.sample()
                tail.poll()
                if why := stuck_reason(tail, start, duration_s):
                    break
                time.sleep(POLL_S)
            code = stop(fc, signal.SIGINT, grace_s=5.0)
        wall = time.monotonic() - start
        tail.poll()
    return flight_result(FlightRun(4, code, wall, why, fc, px4s, tail, log, directory / "no-arrivals.npz"))  # type: ignore[arg-type]


def section(flight: Flight, duration_s: float, floor: dict[int, float] | None) -> Section:
    body = (
        f"`fleetctl hover` (real MAVSDK path) against four PX4 v1.15.4 SITL (SIH) autopilots started by "
        f"`fleetctl sitl -n 4` on this machine, after `fleetctl params apply`; mission {duration_s:g} s, end "
        "action hold. Columns as in the emulator's table above; 'emulator CPU s/s' is the four PX4 processes' "
        "CPU here (SIH's physics included), and there are no setpoint arrival records.\n\n"
        + flights_table([flight], floor)
    )
    notes = [f"the flight's warnings: {'; '.join(flight.events)}"] if flight.events else []
    return Section(TITLE, "python -m bench px4", body, notes, {"flight": flight})


def write_section(sec: Section, results: Path = RESULTS) -> None:
    """Replace this benchmark's section of ``results`` (or append it)."""
    text = results.read_text(encoding="utf-8") if results.exists() else ""
    pattern = re.compile(rf"^## {re.escape(TITLE)}\n.*?(?=^## |\Z)", re.M | re.S)
    new = sec.markdown() + "\n"
    text = pattern.sub(lambda _: new, text) if pattern.search(text) else text.rstrip("\n") + "\n\n" + new
    results.write_text(text, encoding="utf-8")


def run(args: argparse.Namespace, floor: dict[int, float] | None = None) -> Section:
    try:
        px4 = find_px4_build(args.px4)
    except SitlError as exc:
        return Section(TITLE, "python -m bench px4", f"Not run: no PX4 SITL build ({exc}).")
    with tempfile.TemporaryDirectory(prefix="bench-px4-") as tmp:
        flight = fly_px4(args.duration, Path(tmp), px4)
    print(f"px4: N=4: {flight.tick_rate_hz:.2f} Hz, late p99 {flight.late_p99_ms:.2f} ms, compute p99 "
          f"{flight.compute_p99_ms:.2f} ms, CPU {flight.cpu_per_s:.3f} s/s{' ' + flight.error if flight.error else ''}",
          file=sys.stderr, flush=True)
    return section(flight, args.duration, floor)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--duration", type=float, default=30.0, help="mission seconds")
    parser.add_argument("--px4", type=Path, default=None,
                        help="PX4 SITL build [default: $FLEETCTL_PX4_SITL, else ../shared/px4-sitl]")


def floor_at_4(results: Path = RESULTS) -> dict[int, float] | None:
    """The pymavlink floor's CPU per vehicle at N = 4 from the last ``python -m bench all`` (for 'x floor')."""
    text = results.read_text(encoding="utf-8") if results.exists() else ""
    m = re.search(r"N = 4: [\d.]+ vs ([\d.]+) ms/s", text)
    return {4: float(m.group(1))} if m and math.isfinite(float(m.group(1))) else None
