"""Where fleetctl's time goes: py-spy on the fleetctl process during one real-time flight against the
emulator, and the CPU of each of its threads (``python -m bench realpath --profile N``)."""

from __future__ import annotations

import math
import re
import shutil
import signal
import time
from pathlib import Path

from bench.common import fmt, free_udp_base_port, markdown_table, thread_cpu, thread_cpu_by_name
from bench.emulated_hover import apply_profile, fleet_file, fleetctl_argv
from bench.flight_result import SETTLE_S
from bench.log_tail import POLL_S, LogTail
from bench.procs import emulator, started, stop, wait_for_line

__all__ = ["PROFILE_DATA", "profile"]

PROFILE_S = 10.0
PROFILE_DATA: dict = {}  # the last profile's CPU by thread, for the findings
CATEGORIES = (  # (label, substrings of a frame); a sample counts once per category it touches
    ("waiting in epoll (idle)", ("EpollSelector.select",)),
    ("mavsdk telemetry subscriptions -> cache", ("MavsdkVehicle._follow",)),
    ("sends: set_velocity_ned via the executor", ("set_velocity_ned",)),
    ("control laws (control_step / climb_step)", ("control_step", "climb_step")),
    ("gather (telemetry snapshots, ranging)", ("Mission._gather",)),
    ("failsafes", ("_apply_failsafes",)),
    ("flight log record + JSON write", ("Mission._record",)),
    ("events printed to the console (rich)", ("print_event",)),
    ("serial sensor readers (UWB / laser decoders)", ("SerialReader", "serial_port.py", "linktrack", "teraranger")),
)


def profile(n: int, duration_s: float, directory: Path, sensors: bool = False) -> str:
    """Fly once more with py-spy sampling fleetctl for PROFILE_S seconds of mission; a markdown summary."""
    py_spy = shutil.which("py-spy")
    if py_spy is None:
        return "py-spy is not installed: no profile."
    raw = directory / f"profile-n{n}.txt"
    base = free_udp_base_port(n)
    tag = f"profile-n{n}"
    config = fleet_file(n, base, directory / f"fleet-{tag}.toml")
    log = directory / f"hover-{tag}.jsonl"
    with emulator(n, base, directory / f"arrivals-{tag}.npz", directory) as emu:
        wait_for_line(emu, "ready", 30.0)
        apply_profile(config)
        tail = LogTail(log)
        with started(f"fleetctl-{tag}", fleetctl_argv(config, duration_s, log), directory, signal.SIGINT) as fc:
            start = time.monotonic()
            while math.isnan(tail.mission_first_s) and fc.proc.poll() is None and time.monotonic() - start < 90:
                tail.poll()
                time.sleep(POLL_S)
            time.sleep(SETTLE_S)
            argv = [py_spy, "record", "--pid", str(fc.pid), "--duration", f"{PROFILE_S:g}", "--rate", "100",
                    "--format", "raw", "--threads", "--idle", "--nonblocking", "--output", str(raw)]
            before, t0 = thread_cpu(fc.pid), time.monotonic()
            with started(f"py-spy-{tag}", argv, directory) as spy:
                spy.proc.wait(PROFILE_S + 30)
            after, t1 = thread_cpu(fc.pid), time.monotonic()
            stop(fc, signal.SIGINT, grace_s=3.0)
    if not raw.exists():
        return "py-spy wrote no profile."
    kinds = _thread_kinds(raw)
    native = "native only (mavsdk C++: never ran Python)"
    named = {tid: (kinds.get(tid, native), cpu) for tid, (_, cpu) in after.items()}
    named_before = {tid: (named[tid][0], cpu) for tid, (_, cpu) in before.items() if tid in named}
    by_thread = thread_cpu_by_name(named_before, named, t1 - t0)
    total = sum(r[2] for r in by_thread)
    rows = [[name, str(count), fmt(cpu, 3), f"{100 * cpu / total:.0f}%" if total > 0 else "-"]
            for name, count, cpu in by_thread]
    threads = (
        f"CPU by thread over the same {t1 - t0:.1f} s (`/proc/<pid>/task/*/stat`; which thread is which from "
        f"py-spy's samples), {total:.3f} CPU s/s in all:\n\n"
        + markdown_table(["thread", "threads", "CPU s/s", "share"], rows, left=1)
    )
    PROFILE_DATA.update(n=n, threads=by_thread, total=total)
    return _summarise(raw, n) + "\n\n" + threads


def _thread_kinds(raw: Path) -> dict[int, str]:
    """tid -> what the thread is, from py-spy's ``thread (tid): name`` frames."""
    kinds: dict[int, str] = {}
    for line in raw.read_text().splitlines():
        m = re.match(r"thread \((\d+)\)(?::\s*([^;]+))?;", line)
        if m is None:
            continue
        name = (m.group(2) or "").strip()
        if name == "MainThread":
            kind = "MainThread (asyncio event loop)"
        elif name.startswith("asyncio_"):
            kind = "asyncio executor workers (mavsdk's blocking calls)"
        elif name:
            kind = re.sub(r"[_-]?\d+$", "", name)
        else:
            kind = "unnamed threads running Python (mavsdk callbacks into the loop)"
        kinds[int(m.group(1))] = kind
    return kinds


def _summarise(raw: Path, n: int) -> str:
    main_total = 0
    counts = dict.fromkeys((label for label, _ in CATEGORIES), 0)
    for line in raw.read_text().splitlines():
        stack, _, count = line.rpartition(" ")
        if not stack:
            continue
        k = int(count)
        frames = stack.split(";")
        if "MainThread" not in frames[0]:
            continue
        main_total += k
        joined = ";".join(frames[1:])
        for label, needles in CATEGORIES:
            if any(x in joined for x in needles):
                counts[label] += k
    if main_total == 0:
        return "py-spy saw no main thread."
    rows = [[label, f"{100.0 * c / main_total:.1f}%"] for label, c in counts.items()]
    return (
        f"py-spy (`record --threads --idle --nonblocking`, {PROFILE_S:g} s at 100 Hz) on the fleetctl process "
        f"during an N = {n} mission, MAVLink only: share of the event loop thread's samples (idle included; "
        "a sample counts in every row it touches). mavsdk's own C++ threads are not sampled (no `--native`); "
        "see the CPU by thread below.\n\n"
        + markdown_table(["main thread (asyncio event loop)", "samples"], rows, left=1)
    )
