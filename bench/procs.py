"""Processes a benchmark starts: started with their output in files, sampled through /proc, and
always stopped by their own handle (SIGINT or SIGTERM first, then SIGKILL), never by name.
"""

from __future__ import annotations

import contextlib
import os
import signal
import subprocess
import sys
import time
from collections.abc import Iterator, Sequence
from pathlib import Path

from bench.common import ProcSample, proc_sample

__all__ = ["REPO", "Started", "emulator", "python_module", "started", "stop", "wait_for_line"]

REPO = Path(__file__).resolve().parent.parent


class Started:
    """A started process: its handle, and where its stdout / stderr go."""

    def __init__(self, name: str, argv: Sequence[str], directory: Path) -> None:
        self.name = name
        self.stdout_path = directory / f"{name}.out"
        self.stderr_path = directory / f"{name}.err"
        env = dict(os.environ)
        env["PYTHONPATH"] = os.pathsep.join(filter(None, [str(REPO), env.get("PYTHONPATH", "")]))
        env["PYTHONUNBUFFERED"] = "1"
        env.setdefault("COLUMNS", "120")
        with self.stdout_path.open("w") as out, self.stderr_path.open("w") as err:
            self.proc = subprocess.Popen(list(argv), stdout=out, stderr=err, stdin=subprocess.DEVNULL,
                                         cwd=REPO, env=env)
        self.samples: list[ProcSample] = []

    @property
    def pid(self) -> int:
        return self.proc.pid

    def sample(self) -> ProcSample | None:
        s = proc_sample(self.pid) if self.proc.poll() is None else None
        if s is not None:
            self.samples.append(s)
        return s

    def stdout(self) -> str:
        return self.stdout_path.read_text(errors="replace")

    def stderr(self) -> str:
        return self.stderr_path.read_text(errors="replace")


def stop(p: Started, first: int = signal.SIGTERM, grace_s: float = 10.0) -> int:
    """Signal ``first``, wait up to ``grace_s``, then SIGKILL; returns the exit code."""
    if p.proc.poll() is None:
        with contextlib.suppress(ProcessLookupError):
            p.proc.send_signal(first)
        try:
            p.proc.wait(grace_s)
        except subprocess.TimeoutExpired:
            p.proc.kill()
            p.proc.wait(5.0)
    return p.proc.returncode


@contextlib.contextmanager
def started(name: str, argv: Sequence[str], directory: Path, first: int = signal.SIGTERM) -> Iterator[Started]:
    """Start a process; on leaving the block it is stopped, whatever happened."""
    p = Started(name, argv, directory)
    try:
        yield p
    finally:
        stop(p, first)


def python_module(module: str, *args: str) -> list[str]:
    return [sys.executable, "-m", module, *args]


def wait_for_line(p: Started, token: str, timeout_s: float) -> None:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if token in p.stdout():
            return
        if p.proc.poll() is not None:
            raise RuntimeError(f"{p.name} exited ({p.proc.returncode}) before '{token}': {p.stderr()[-2000:]}")
        time.sleep(0.05)
    raise RuntimeError(f"{p.name}: no '{token}' within {timeout_s:g} s: {p.stderr()[-2000:]}")


def emulator(n: int, base_port: int, out: Path, directory: Path, sensors_toml: Path | None = None,
             sensor_rate_hz: float | None = None) -> contextlib.AbstractContextManager[Started]:
    """The emulator process of ``bench/emulator_proc.py`` (stopped with SIGTERM: it then writes ``out``);
    with ``sensors_toml`` it serves lasers and UWB too (at ``sensor_rate_hz``, else ``[sim]``'s) and
    writes the fleet file there."""
    argv = python_module("bench.emulator_proc", "--vehicles", str(n), "--base-port", str(base_port), "--out", str(out))
    if sensors_toml is not None:
        argv += ["--sensors", str(sensors_toml)]
    if sensor_rate_hz is not None:
        argv += ["--sensor-rate-hz", f"{sensor_rate_hz:g}"]
    return started(f"emulator-{out.stem}", argv, directory)
