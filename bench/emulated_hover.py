"""``fleetctl hover`` as a subprocess against the emulated fleet: its fleet file, its command line,
the PX4 parameter profile applied first, and the ground station ``--forward`` sends to."""

from __future__ import annotations

import contextlib
import shutil
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path

from fleetctl.sim.emulate.emulator import emulated_fleet_toml

__all__ = ["RELAXED_FROM_N", "RELAXED_SAFETY", "GroundStation", "apply_profile", "fleet_file", "fleetctl_argv"]

RELAXED_FROM_N = 16
RELAXED_SAFETY = "\n[safety]\nmin_separation_m = 0.0002\nseparation_floor_m = 0.0001\n"


def fleet_file(n: int, base_port: int, path: Path) -> Path:
    text = emulated_fleet_toml(n, base_port)
    if n >= RELAXED_FROM_N:
        text += RELAXED_SAFETY
    path.write_text(text)
    return path


def _fleetctl() -> list[str]:
    exe = shutil.which("fleetctl")
    return [exe] if exe else [sys.executable, "-m", "fleetctl"]


def fleetctl_argv(config: Path, duration_s: float, log: Path, forward: str = "") -> list[str]:
    return [*_fleetctl(), "hover", "--config", str(config), "--yes", "--duration", f"{duration_s:g}",
            "--log", str(log), "--end-action", "hold", *(("--forward", forward) if forward else ())]


class GroundStation:
    """Where ``--forward`` sends: a UDP socket on loopback, drained by a thread that counts what arrives."""

    def __init__(self) -> None:
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", 0))
        self.sock.settimeout(0.2)
        self.url = f"udpout://127.0.0.1:{self.sock.getsockname()[1]}"
        self.datagrams = 0
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._drain, name="bench-ground-station", daemon=True)

    def _drain(self) -> None:
        while not self._stop.is_set():
            with contextlib.suppress(TimeoutError):
                self.sock.recv(65536)
                self.datagrams += 1

    def __enter__(self) -> GroundStation:
        self._thread.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self._stop.set()
        self._thread.join()
        self.sock.close()


def apply_profile(config: Path) -> None:
    """``fleetctl params apply``: the emulator boots with stock PX4's failsafe params, which
    preflight refuses (COM_OBL_RC_ACT = 0 with no RC), as a user's first step would be."""
    argv = [*_fleetctl(), "params", "apply", "-c", str(config), "--yes"]
    done = subprocess.run(argv, capture_output=True, text=True, timeout=120)
    if done.returncode != 0:  # seen twice in many runs, never reproduced alone: say it, try once more
        print(f"bench: params apply exited {done.returncode}, trying once more:\n"
              f"{done.stdout[-1500:]}{done.stderr[-1500:]}", file=sys.stderr, flush=True)
        time.sleep(2.0)
        done = subprocess.run(argv, capture_output=True, text=True, timeout=120)
    if done.returncode != 0:
        raise RuntimeError(f"fleetctl params apply -c {config} exited {done.returncode}: "
                           f"{done.stdout[-2000:]}{done.stderr[-2000:]}")
