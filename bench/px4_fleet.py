"""One ``fleetctl sitl`` fleet of real PX4 SITL (SIH), as a user starts it, in a private network
namespace; the fleetctl commands run inside it, and PX4's own state read back through its
``px4-listener`` client (PX4's shell socket, ``/tmp/px4-sock-<i>``, so no network is needed and
nothing competes with fleetctl for PX4's MAVLink links). Shared by the PX4 tests
(tests/px4/px4_support.py re-exports it) and ``python -m bench chaos --backend px4``.

The fleet: ``unshare --net sh -c 'ip link set lo up && exec "$@"' sh python -m fleetctl sitl ...``
(``unshare`` execs, so its PID is fleetctl sitl's, the namespace's holder); each fleetctl command
runs under ``nsenter --net=/proc/<that PID>/ns/net`` (which execs too, so a signal to the PID held
reaches fleetctl itself). Without ``unshare`` (not root) everything runs on the machine's
loopback, on the ports of the PX4 instances this fleet holds.

The machine is shared: PX4 runs its threads SCHED_FIFO when it may (as root), and the fleetctl
processes get nice -5 (when allowed), so that a busy core delays neither the autopilots nor the
ground station that talks to them.

Over 300 lines: the class is one handle, the fleet's lifecycle, the commands run inside its
namespace and PX4's own state read back.
"""

from __future__ import annotations

import contextlib
import ctypes
import json
import os
import re
import signal
import subprocess
import sys
import time
from collections.abc import Callable, Iterable, Mapping
from pathlib import Path
from typing import Any

from bench.px4_state import NAV_LOITER, Px4State, listener_fields

__all__ = ["BOOT_TIMEOUT_S", "PRIORITY", "SitlFleet", "append_sections", "log_records", "mission_started",
           "not_armable_at_preflight", "unshare_works", "wait_for", "without_uwb"]

BOOT_TIMEOUT_S = 150.0
PRIORITY = -5  # nice value of fleetctl sitl, its PX4s and what talks to them (root only; else as started)


def _priority() -> None:  # runs in the child before exec
    with contextlib.suppress(OSError):
        os.setpriority(os.PRIO_PROCESS, 0, PRIORITY)


def unshare_works() -> bool:
    try:
        return subprocess.run(["unshare", "--net", "true"], capture_output=True, timeout=10).returncode == 0
    except (OSError, subprocess.TimeoutExpired):
        return False


def append_sections(toml: str, sections: Mapping[str, Mapping[str, Any]]) -> str:
    out = [toml.rstrip(), ""]
    for name, values in sections.items():
        out.append(f"[{name}]")
        out += [f"{key} = {json.dumps(value)}" for key, value in values.items()]
        out.append("")
    return "\n".join(out)


def without_uwb(toml: str) -> str:
    """The fleet file with no UWB module: lasers via PX4, distances from GNSS."""
    lines, skip = [], False
    for line in toml.splitlines():
        if line.startswith("["):
            skip = line.strip() == "[target]"
        if skip or line.startswith(("uwb =", "uwb_node =")):
            continue
        lines.append(line)
    return "\n".join(lines)


def log_records(path: Path) -> list[dict[str, Any]]:
    """Every complete line of a flight log being written (a missing file: none)."""
    try:
        text = path.read_text()
    except FileNotFoundError:
        return []
    return [json.loads(line) for line in text.split("\n")[:-1] if line.strip()]


def wait_for(predicate: Callable[[], Any], timeout_s: float, every_s: float = 0.2) -> Any:
    deadline = time.monotonic() + timeout_s
    while True:
        value = predicate()
        if value or time.monotonic() > deadline:
            return value
        time.sleep(every_s)


def mission_started(path: Path) -> bool:
    return any(r.get("type") == "tick" and r.get("phase") == "mission" for r in log_records(path))


def not_armable_at_preflight(code: int | None, stderr: str) -> bool:
    """PX4 said "not armable" when preflight looked, or denied the arm for its own checks: EKF2's
    checks ("horizontal velocity unstable") flap for a moment now and then on a busy machine, and
    a flight with ``--skip-preflight`` meets that at the arm; the operator tries again."""
    flat = re.sub(r"[│\s]+", " ", stderr)  # a table cell wraps "not" and "armable" onto two rows
    at_preflight = "preflight failed" in flat and "not armable" in flat
    at_arm = "arming failed" in flat and "COMMAND_DENIED" in flat and "PX4: Preflight Fail: " in flat
    return code == 1 and (at_preflight or at_arm)


class SitlFleet:
    """``fleetctl sitl -n N [--uwb] [--base-instance B]``; see the module docstring. The tests take
    the defaults (UWB served, the lowest free instances); the chaos campaign flies instances 4-7
    without UWB (``base_instance=4, uwb=False``), leaving 0-3 to the tests."""

    def __init__(self, directory: Path, n: int = 4, *, base_instance: int | None = None, uwb: bool = True) -> None:
        self.dir, self.n = directory, n
        self.base_instance, self.uwb = base_instance, uwb
        self.dir.mkdir(parents=True, exist_ok=True)
        self.netns = unshare_works()
        self.instances: list[int] = []  # PX4's -i of each vehicle, as fleetctl sitl chose them
        self.config = self.dir / "sitl.toml"
        self.workdir = self.dir / "px4"
        self.process: subprocess.Popen[bytes] | None = None
        self.pids: list[int] = []
        self.boot_s = 0.0
        self.records: dict[str, Any] = {}  # what the session learnt on the way (conftest.py, the tests)

    # --- lifecycle ---------------------------------------------------------------------------

    def start(self) -> None:
        command = [
            sys.executable, "-m", "fleetctl", "sitl", "-n", str(self.n), *(["--uwb"] if self.uwb else []),
            "--no-px4-logs", "--workdir", str(self.workdir), "--write-config", str(self.config),
        ]
        if self.base_instance is not None:
            command += ["--base-instance", str(self.base_instance)]
        if self.netns:
            command = ["unshare", "--net", "sh", "-c", 'ip link set lo up && exec "$@"', "sh", *command]
        t0 = time.monotonic()
        with (self.dir / "sitl.out").open("wb") as out, (self.dir / "sitl.err").open("wb") as err:
            process = self.process = subprocess.Popen(
                command, stdout=out, stderr=err, stdin=subprocess.DEVNULL, preexec_fn=_priority
            )
        booted = wait_for(lambda: self.config.exists() or process.poll() is not None, BOOT_TIMEOUT_S, 0.5)
        if not booted or not self.config.exists():
            self.stop()
            raise RuntimeError(f"fleetctl sitl did not bring the fleet up:\n{self.stderr()[-3000:]}")
        self.boot_s = time.monotonic() - t0
        found = re.findall(r"^# px4-\d+: instance (\d+), pid (\d+)", self.config.read_text(), re.M)
        assert len(found) == self.n, self.config.read_text()
        self.instances = [int(i) for i, _ in found]
        self.pids = [int(p) for _, p in found]

    def stop(self) -> None:
        """SIGTERM fleetctl sitl (it stops its PX4s), SIGKILL it if it lingers (its PX4s die with it)."""
        if self.process is None or self.process.poll() is not None:
            return
        self.process.send_signal(signal.SIGTERM)
        try:
            self.process.wait(timeout=15)
        except subprocess.TimeoutExpired:
            self.process.kill()
            self.process.wait()

    def stderr(self) -> str:
        return (self.dir / "sitl.err").read_text(errors="replace")

    def freeze(self, k: int) -> None:
        """Stop PX4 ``k`` whole (SIGSTOP): a frozen autopilot; :meth:`resume` brings it back."""
        os.kill(self.pids[k], signal.SIGSTOP)

    def resume(self, k: int) -> None:
        """SIGCONT to PX4 ``k``'s main thread (tgkill), not to the process.

        PX4 catches SIGCONT (``SigCgt`` in /proc/<pid>/status has signal 18), and a signal sent
        to the process runs its handler on whichever thread the kernel picks. When that is the
        shell server's thread, its ``poll()`` returns EINTR, on which ``Server::_server_main``
        (platforms/posix/src/px4/common/px4_daemon/server.cpp) leaves its loop and closes the
        socket: the shell never answers again, though the autopilot flies on. The main thread
        sleeps in a loop that an EINTR does not end. A SIGCONT to any one thread continues the
        whole process. Measured in docs/sitl.md: kill() lost the shell in 2 of 4 runs of 60
        stop/continue rounds; tgkill() to the main thread kept it through 160 rounds."""
        if ctypes.CDLL(None, use_errno=True).tgkill(self.pids[k], self.pids[k], signal.SIGCONT) != 0:
            raise OSError(ctypes.get_errno(), f"tgkill SIGCONT to px4-{k} (pid {self.pids[k]})")

    def px4_alive(self, k: int) -> bool:
        try:
            os.kill(self.pids[k], 0)
        except ProcessLookupError:
            return False
        stat = Path(f"/proc/{self.pids[k]}/stat").read_text()
        return stat.rpartition(")")[2].split()[0] not in ("Z", "X")

    # --- fleetctl inside the namespace --------------------------------------------------------

    def inside(self, *argv: str) -> list[str]:
        """``argv`` run in the fleet's network namespace (as it is, when the fleet has none)."""
        assert self.process is not None, "the fleet is not started"
        prefix = ["nsenter", f"--net=/proc/{self.process.pid}/ns/net", "--"] if self.netns else []
        return [*prefix, *argv]

    def command(self, *args: str) -> list[str]:
        return self.inside(sys.executable, "-m", "fleetctl", *args)

    def fleetctl(self, *args: str, timeout_s: float = 180.0) -> subprocess.CompletedProcess[str]:
        return subprocess.run(
            self.command(*args), capture_output=True, text=True, timeout=timeout_s, check=False, preexec_fn=_priority
        )

    def popen(self, *args: str, name: str) -> subprocess.Popen[str]:
        with (self.dir / f"{name}.out").open("w") as out, (self.dir / f"{name}.err").open("w") as err:
            return subprocess.Popen(
                self.command(*args), stdout=out, stderr=err, stdin=subprocess.DEVNULL, text=True, preexec_fn=_priority
            )

    def output(self, name: str) -> tuple[str, str]:
        return (self.dir / f"{name}.out").read_text(), (self.dir / f"{name}.err").read_text()

    def fleet_file(self, name: str, *, uwb: bool = False, **sections: Mapping[str, Any]) -> Path:
        """sitl's fleet file (without its UWB modules unless ``uwb``) plus ``sections`` (tables)."""
        toml = self.config.read_text()
        path = self.dir / f"{name}.toml"
        path.write_text(append_sections(toml if uwb else without_uwb(toml), sections) + "\n")
        return path

    # --- PX4's own state ---------------------------------------------------------------------

    def client(self, k: int, module: str, *args: str) -> subprocess.CompletedProcess[str]:
        command = [str(self.workdir / "bin" / f"px4-{module}"), "--instance", str(self.instances[k]), *args]
        return subprocess.run(command, capture_output=True, text=True, timeout=15, check=False, preexec_fn=_priority)

    def _topic(self, k: int, topic: str, needed: str) -> dict[str, str]:
        for _ in range(3):  # PX4's shell answers one client at a time; a busy moment returns nothing
            fields = listener_fields(self.client(k, "listener", topic, "-n", "1").stdout)
            if needed in fields:
                return fields
            time.sleep(0.2)
        raise RuntimeError(f"px4-{k} (instance {self.instances[k]}) did not answer px4-listener {topic}")

    def state(self, k: int, where: bool = True) -> Px4State:
        """Vehicle ``k`` now; without ``where``, no position (NaN): one client call fewer."""
        status = self._topic(k, "vehicle_status", "arming_state")
        land = self._topic(k, "vehicle_land_detected", "landed")
        position = listener_fields(self.client(k, "listener", "vehicle_global_position", "-n", "1").stdout) \
            if where else {}
        return Px4State(
            armed=status["arming_state"] == "2",  # vehicle_status ARMING_STATE_ARMED
            nav_state=int(status["nav_state"]),
            landed=land["landed"] == "True",
            preflight_ok=status.get("pre_flight_checks_pass") == "True",
            lat=float(position.get("lat", "nan")),
            lon=float(position.get("lon", "nan")),
            alt_m=float(position.get("alt", "nan")),
        )

    def states(self, ks: Iterable[int] | None = None, where: bool = False) -> dict[int, Px4State]:
        return {k: self.state(k, where) for k in (range(self.n) if ks is None else ks)}

    def param(self, k: int, name: str) -> float:
        shown = self.client(k, "param", "show", name).stdout
        match = re.search(rf"{name} \[\d+,\d+\] : (\S+)", shown)
        assert match, shown
        return float(match.group(1))

    def wait_down(self, ks: Iterable[int] | None = None, timeout_s: float = 45.0) -> dict[int, Px4State]:
        """Wait until each vehicle is landed and disarmed by PX4's account; the last states read."""
        ks = list(range(self.n) if ks is None else ks)
        last: dict[int, Px4State] = {}

        def down() -> bool:
            last.update(self.states(ks))
            return all(s.down for s in last.values())

        if wait_for(down, timeout_s, 1.0):
            last.update(self.states(ks, where=True))
        return last

    def land_everyone(self, timeout_s: float = 45.0) -> bool:
        """Command Land (px4-commander) to every armed vehicle and wait until all are down."""
        for k in range(self.n):
            if self.px4_alive(k):
                with contextlib.suppress(RuntimeError):
                    if self.state(k, where=False).armed:
                        self.client(k, "commander", "mode", "auto:land")
        alive = [k for k in range(self.n) if self.px4_alive(k)]
        return all(s.down for s in self.wait_down(alive, timeout_s).values())

    def tidy(self) -> bool:
        """What a pilot does between flights: land what flies, then put every vehicle left on the
        ground in a mode other than Hold (Offboard, Land) into Hold, where PX4 allows arming."""
        if not self.land_everyone():
            return False
        try:
            for k, state in self.states(k for k in range(self.n) if self.px4_alive(k)).items():
                if state.nav_state != NAV_LOITER:
                    self.client(k, "commander", "mode", "auto:loiter")
        except RuntimeError:
            return False
        return True

    def not_ready(self, timeout_s: float = 30.0, stable_s: float = 3.0) -> str:
        """'' once every PX4 is alive, landed, disarmed and passing its own arming checks, and has
        stayed so for ``stable_s`` (waiting up to ``timeout_s``); else why not."""
        if self.process is None or self.process.poll() is not None:
            return "fleetctl sitl is not running"
        if dead := [k for k in range(self.n) if not self.px4_alive(k)]:
            return f"PX4 gone: {dead}"
        why: list[str] = ["never checked"]
        since: list[float | None] = [None]

        def check() -> bool:
            try:
                states = self.states()
            except RuntimeError as exc:
                why[0], since[0] = str(exc), None
                return False
            bad = {k: f"{s}, arming checks {'pass' if s.preflight_ok else 'fail'}" for k, s in states.items()
                   if not (s.down and s.preflight_ok)}
            why[0] = f"not ready: {bad}"
            since[0] = None if bad else (since[0] or time.monotonic())
            return since[0] is not None and time.monotonic() - since[0] >= stable_s

        return "" if wait_for(check, timeout_s + stable_s, 0.5) else why[0]

    def untidy(self) -> tuple[str, bool]:
        """('', False) when every PX4 is on the ground, disarmed, in Hold; else what is not (a
        snapshot), and whether that is more than a mode: a vehicle flying or armed, or no answer.

        A vehicle that Land disarmed is back in Offboard: on disarm PX4 returns to the last mode
        the user chose that does not prevent arming (``UserModeIntention::onDisarm``,
        src/modules/commander/UserModeIntention.cpp), and Land prevents arming. That is how a
        flight ends, not a test leaving the fleet untidy."""
        try:
            states = self.states()
        except RuntimeError as exc:
            return str(exc), True
        off = {k: s for k, s in states.items() if not s.down or s.nav_state != NAV_LOITER}
        return ", ".join(f"px4-{k}: {s}" for k, s in off.items()), any(not s.down for s in off.values())
