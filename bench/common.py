"""What every benchmark shares: the machine, percentiles, markdown tables, free loopback ports and
the CPU / memory of a process read from ``/proc`` (Linux; no psutil needed).

A benchmark module exposes ``run(args) -> Section``; ``python -m bench <name>`` prints the
section's markdown, ``python -m bench all`` writes every section to ``bench/RESULTS.md``.
"""

from __future__ import annotations

import math
import os
import platform
import random
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from importlib import metadata
from pathlib import Path

import numpy as np

from fleetctl.sim.emulate.ports import free_base_port

__all__ = [
    "ProcSample",
    "Section",
    "fmt",
    "free_udp_base_port",
    "machine",
    "markdown_table",
    "percentile",
    "proc_sample",
    "text_curve",
    "thread_cpu",
    "thread_cpu_by_name",
]

CLK_TCK = os.sysconf("SC_CLK_TCK")


@dataclass
class Section:
    """One benchmark's part of RESULTS.md: a title, the command, markdown, and notes."""

    title: str
    command: str
    body: str
    notes: list[str] = field(default_factory=list)
    data: dict = field(default_factory=dict)  # the numbers, for other sections (the floor ratio)

    def markdown(self) -> str:
        notes = "\n".join(f"- {n}" for n in self.notes)
        return f"## {self.title}\n\nCommand: `{self.command}`\n\n{self.body}\n" + (f"\n{notes}\n" if notes else "")


def _version(package: str) -> str:
    try:
        return metadata.version(package)
    except metadata.PackageNotFoundError:
        return "not installed"


def machine() -> dict[str, str]:
    """CPU model, cores, OS and the versions the numbers depend on."""
    model = platform.processor() or platform.machine()
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                model = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    return {
        "CPU": model,
        "cores (logical)": str(os.cpu_count()),
        "OS": f"{platform.system()} {platform.release()}",
        "Python": platform.python_version(),
        "numpy": _version("numpy"),
        "scipy": _version("scipy"),
        "mavsdk": _version("mavsdk"),
        "pymavlink": _version("pymavlink"),
    }


def percentile(values: Sequence[float] | np.ndarray, q: float) -> float:
    arr = np.asarray(values, float)
    return float(np.percentile(arr, q)) if arr.size else math.nan


def fmt(x: float | None, digits: int = 2) -> str:
    if x is None or not math.isfinite(x):
        return "-"
    return f"{x:.{digits}f}"


def markdown_table(columns: Sequence[str], rows: Sequence[Sequence[str]], left: int = 0) -> str:
    """A markdown table; the first ``left`` columns are left-aligned, the rest right-aligned."""
    align = ["---" if k < left else "---:" for k in range(len(columns))]
    lines = ["| " + " | ".join(columns) + " |", "|" + "|".join(align) + "|"]
    lines += ["| " + " | ".join(r) + " |" for r in rows]
    return "\n".join(lines)


def text_curve(labels: Sequence[str], values: Sequence[float], unit: str, width: int = 50) -> str:
    """A horizontal bar chart on a log scale, as a fenced block (readable in a terminal too)."""
    finite = [v for v in values if v > 0 and math.isfinite(v)]
    if not finite:
        return ""
    lo, hi = math.log10(min(finite)), math.log10(max(finite))
    span = max(hi - lo, 1e-9)
    lines = []
    for label, v in zip(labels, values, strict=True):
        bar = 1 + round((width - 1) * (math.log10(v) - lo) / span) if v > 0 else 0
        lines.append(f"{label:>8} | {'#' * bar:<{width}} {v:.3g} {unit}")
    return "```\n" + "\n".join(lines) + f"\n{'':>8}   (bar length: log scale)\n```"


def free_udp_base_port(n: int, rng: random.Random | None = None) -> int:
    """A base port such that base .. base+n-1 are all free UDP ports on 127.0.0.1 right now."""
    return free_base_port(n, rng=rng)


@dataclass(frozen=True, slots=True)
class ProcSample:
    """A process as /proc shows it at ``t_s`` (monotonic): CPU seconds of all its threads
    (user + system, its waited-for children included), peak RSS so far, and its thread count."""

    t_s: float
    cpu_s: float
    peak_rss_mb: float
    threads: int


def proc_sample(pid: int) -> ProcSample | None:
    """None once the process is gone."""
    t = time.monotonic()
    try:
        stat = Path(f"/proc/{pid}/stat").read_text()
        status = Path(f"/proc/{pid}/status").read_text()
    except OSError:
        return None
    fields = stat.rsplit(")", 1)[1].split()  # after "pid (comm)": field 3 is fields[0]
    utime, stime, cutime, cstime = (int(x) for x in fields[11:15])
    peak_kb = 0
    threads = 0
    for line in status.splitlines():
        if line.startswith("VmHWM:"):
            peak_kb = int(line.split()[1])
        elif line.startswith("Threads:"):
            threads = int(line.split()[1])
    return ProcSample(t, (utime + stime + cutime + cstime) / CLK_TCK, peak_kb / 1024.0, threads)


def thread_cpu(pid: int) -> dict[int, tuple[str, float]]:
    """Every thread of a process: tid -> (name, CPU seconds user + system so far); {} if it is gone."""
    out: dict[int, tuple[str, float]] = {}
    try:
        tids = os.listdir(f"/proc/{pid}/task")
    except OSError:
        return out
    for tid in tids:
        try:
            stat = Path(f"/proc/{pid}/task/{tid}/stat").read_text()
        except OSError:
            continue
        name = stat[stat.index("(") + 1 : stat.rindex(")")]
        fields = stat.rsplit(")", 1)[1].split()
        out[int(tid)] = (name, (int(fields[11]) + int(fields[12])) / CLK_TCK)
    return out


def thread_cpu_by_name(before: dict[int, tuple[str, float]], after: dict[int, tuple[str, float]],
                       wall_s: float) -> list[tuple[str, int, float]]:
    """(thread name, threads, CPU seconds per wall second) between two :func:`thread_cpu` readings,
    most CPU first; names that differ only by a trailing number are one group."""
    import re

    groups: dict[str, list[float]] = {}
    for tid, (name, cpu) in after.items():
        start = before.get(tid, (name, 0.0))[1]
        key = re.sub(r"[_-]?\d+$", "", name)
        groups.setdefault(key, []).append(cpu - start)
    rows = [(k, len(v), sum(v) / max(wall_s, 1e-9)) for k, v in groups.items()]
    return sorted(rows, key=lambda r: -r[2])
