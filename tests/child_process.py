"""A helper process that serves a test until its stdin ends, with JSON lines for what it says.

The emulators tests run beside a flight (MAVLink PX4s, lasers and UWB modules) keep their own time
in a process of their own: as a thread of the test's process they starved beside the flight on a
busy machine. The child prints one JSON line when it is up, and one per request line it reads;
closing its stdin stops it, and an exit code other than 0 fails the test (its traceback is above).
"""

from __future__ import annotations

import json
import select
import subprocess
import sys
from pathlib import Path
from typing import Any

__all__ = ["REPO_ROOT", "ServedChild"]

REPO_ROOT = Path(__file__).resolve().parents[1]


class ServedChild:
    """``python -m <module> <args>`` from the repository's root; see the module docstring."""

    def __init__(self, module: str, *args: str, what: str, reply_timeout_s: float = 60.0) -> None:
        self.what = what  # "the sensor emulator": how failures name it
        self.reply_timeout_s = reply_timeout_s  # a child that hangs fails the test, not the suite
        self._argv = [sys.executable, "-m", module, *args]
        self._proc: subprocess.Popen[str] | None = None

    def start(self) -> dict[str, Any]:
        """Start it; what it printed once up."""
        self._proc = subprocess.Popen(
            self._argv, cwd=REPO_ROOT, stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True
        )
        return self.reply()

    def ask(self, request: str) -> dict[str, Any]:
        assert self._proc is not None and self._proc.stdin is not None
        self._proc.stdin.write(request + "\n")
        self._proc.stdin.flush()
        return self.reply()

    def reply(self) -> dict[str, Any]:
        assert self._proc is not None and self._proc.stdout is not None
        ready, _, _ = select.select([self._proc.stdout], [], [], self.reply_timeout_s)
        line = self._proc.stdout.readline() if ready else ""
        if not line:
            self._proc.kill()
            code = self._proc.wait()
            raise AssertionError(f"{self.what} did not answer within {self.reply_timeout_s:.0f} s (exit code {code})")
        return json.loads(line)

    def stop(self, timeout_s: float = 10.0, *, check: bool = True) -> None:
        """End its stdin and reap it; safe to call more than once. ``check``: fail on an exit code
        other than 0 (a test that has already failed passes False: its own failure is the news)."""
        if self._proc is None or self._proc.stdin is None or self._proc.stdin.closed:
            return
        self._proc.stdin.close()
        try:
            code = self._proc.wait(timeout_s)
        finally:
            self._proc.kill()
            self._proc.wait()
        assert code == 0 or not check, f"{self.what} exited with {code} (its traceback is above)"
