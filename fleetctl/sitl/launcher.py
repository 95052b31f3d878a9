"""Start and stop N PX4 SITL (SIH) processes from a PX4 build folder, each in its own working directory.

A build folder holds ``bin/px4`` and ``etc/`` (the ROMFS): ``../shared/px4-sitl`` and a PX4 tree's
``build/px4_sitl_default`` both do. Found as: ``--px4 DIR``, else ``$FLEETCTL_PX4_SITL``, else
``../shared/px4-sitl`` beside the repository (:func:`find_px4_build`).

Instance ``i`` (PX4's ``-i``; facts from ``../shared/px4-sitl/README.md`` and PX4's
``etc/init.d-posix/px4-rc.mavlink``): MAV_SYS_ID ``i + 1``; its MAVLink links' ports are in
:mod:`fleetctl.sitl.px4_links` (MAVSDK: ``udpin://127.0.0.1:<14540 + i>``). From ``i = 10`` on PX4's
script sends every API link to 14549; a fleet with such instances starts from a copy of the ROMFS
that gives each its own port (:mod:`fleetctl.sitl.romfs`). A fleet's instances need not be
consecutive. Instance numbers are machine-wide: PX4 holds a lock on ``/tmp/px4_lock-<i>`` while it
runs (:func:`instance_in_use` probes it), network namespaces or not.

Homes: ``PX4_HOME_LAT/LON`` in 1e-7 degree (SIH's ``SIH_LOC_LAT0/LON0``). The default, 45.4671160 N
73.7578370 W, is where SIH's simulated magnetic field (``SIH_MU_X/Y/Z``) belongs, so it is kept
and the fleet's homes form a grid 15.6 m apart north-east of it (:func:`home_e7`).

The ``bin/px4-<module>`` clients (``px4-param``, ``px4-commander``, ...) are links to ``px4`` in a
PX4 build; a copy that lost its symbolic links has small text files there, and PX4's startup
script, which runs them from ``PATH``, then fails. So every fleet gets a ``bin/`` of its own with
real links (:func:`client_links`), first on each instance's ``PATH``; :meth:`SitlVehicle.client`
runs them.

Each PX4 runs in a session of its own (a terminal's Ctrl-C reaches fleetctl only, which stops
them in order) and dies with its parent (Linux ``PR_SET_PDEATHSIG``): killing ``fleetctl sitl``
with SIGKILL leaves no PX4 behind. :func:`stop_vehicles` sends SIGTERM, then SIGKILL to those
still running after ``grace_s``, each by its PID.
"""

from __future__ import annotations

import contextlib
import ctypes
import fcntl
import math
import os
import signal
import subprocess
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from fleetctl.sitl.px4_links import API_LINK_PORT_BASE, API_PORT_BASE, GCS_PORT_BASE, UNUSED_LINK_PORT_BASES
from fleetctl.sitl.romfs import MAX_INSTANCE, RomfsError, romfs_for

__all__ = [
    "ENV_VAR",
    "HOME_LAT_E7",
    "HOME_LON_E7",
    "HOME_SPACING_E7",
    "MAX_INSTANCE",
    "SitlError",
    "SitlVehicle",
    "client_links",
    "find_px4_build",
    "home_e7",
    "instance_in_use",
    "pick_instances",
    "start_vehicles",
    "stop_vehicles",
]

ENV_VAR = "FLEETCTL_PX4_SITL"
HOME_LAT_E7 = 454671160  # SIH's default home: its magnetic model is this place's
HOME_LON_E7 = -737578370
HOME_SPACING_E7 = 2000  # 0.0002 deg of longitude: 15.6 m at 45.47 N
HOME_SPACING_LAT_E7 = 1407  # 0.0001407 deg of latitude: the same 15.6 m, north (WGS84 at 45.47 N)
_LOCK = "/tmp/px4_lock-{}"  # PX4's per-instance lock (posix main.cpp), machine-wide
_PR_SET_PDEATHSIG = 1


class SitlError(RuntimeError):
    """PX4 SITL cannot be started as asked (no build, an instance in use, PX4 exited)."""


def find_px4_build(px4: Path | None = None) -> Path:
    """The PX4 build folder: ``px4``, else ``$FLEETCTL_PX4_SITL``, else ``../shared/px4-sitl``."""
    if px4 is None and os.environ.get(ENV_VAR):
        px4 = Path(os.environ[ENV_VAR])
    if px4 is None:
        px4 = Path(__file__).resolve().parents[2].parent / "shared" / "px4-sitl"
        if not px4.is_dir():
            raise SitlError(f"no PX4 build: give --px4 DIR (a folder with bin/px4 and etc/) or set {ENV_VAR}")
    px4 = px4.expanduser().resolve()
    binary, rcs = px4 / "bin" / "px4", px4 / "etc" / "init.d-posix" / "rcS"
    if not (binary.is_file() and os.access(binary, os.X_OK)):
        raise SitlError(f"{px4}: no executable bin/px4 (expected a PX4 SITL build, e.g. build/px4_sitl_default)")
    if not rcs.is_file():
        raise SitlError(f"{px4}: no etc/init.d-posix/rcS (expected a PX4 SITL build with its ROMFS in etc/)")
    return px4


def home_e7(index: int, n: int) -> tuple[int, int]:
    """Vehicle ``index``'s home (latitude, longitude) in 1e-7 degree, of a fleet of ``n``: a grid
    of ceil(sqrt(n)) columns 15.6 m apart, north and east of SIH's default home, row by row (four
    vehicles: a 15.6 m square, so the formation's square forms by shrinking it, with no slow
    rhombus mode to wait out as from a line)."""
    columns = math.ceil(math.sqrt(n))
    row, column = divmod(index, columns)
    return HOME_LAT_E7 + row * HOME_SPACING_LAT_E7, HOME_LON_E7 + column * HOME_SPACING_E7


def instance_in_use(instance: int) -> bool:
    """Whether a PX4 holds instance ``instance``'s lock now (a free instance's lock is taken and released)."""
    try:
        fd = os.open(_LOCK.format(instance), os.O_RDWR | os.O_CREAT, 0o666)
    except OSError:
        return True
    try:
        fcntl.lockf(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except OSError:
        return True
    else:
        fcntl.lockf(fd, fcntl.LOCK_UN)
        return False
    finally:
        os.close(fd)


def pick_instances(n: int, base: int | None = None) -> list[int]:
    """``base .. base+n-1`` if they are all free, else (no ``base``) the ``n`` lowest free instances."""
    if not 1 <= n <= MAX_INSTANCE + 1:
        raise SitlError(f"-n {n}: PX4 SITL runs 1..{MAX_INSTANCE + 1} vehicles here (instances 0..{MAX_INSTANCE})")
    if base is not None:
        if base < 0 or base + n - 1 > MAX_INSTANCE:
            raise SitlError(f"--base-instance {base}: instances {base}..{base + n - 1} must lie in 0..{MAX_INSTANCE}")
        busy = [i for i in range(base, base + n) if instance_in_use(i)]
        if busy:
            raise SitlError(
                f"PX4 instance {busy[0]} is running already ({_LOCK.format(busy[0])} is locked); "
                "choose another --base-instance, or leave it out"
            )
        return list(range(base, base + n))
    free = [i for i in range(MAX_INSTANCE + 1) if not instance_in_use(i)]
    if len(free) < n:
        raise SitlError(f"{n} PX4 instances wanted, {len(free)} free in 0..{MAX_INSTANCE}: the others are running")
    return free[:n]


def client_links(build: Path, directory: Path) -> Path:
    """``directory/bin`` with a ``px4-<module>`` link to ``build/bin/px4`` for every client of the build."""
    bin_dir = directory / "bin"
    bin_dir.mkdir(parents=True, exist_ok=True)
    for entry in (build / "bin").iterdir():
        name = entry.name
        if name.startswith("px4-") and not name.endswith(".sh") and not (bin_dir / name).exists():
            (bin_dir / name).symlink_to(build / "bin" / "px4")
    return bin_dir


@dataclass(eq=False)
class SitlVehicle:
    """One running PX4 SITL instance of the fleet."""

    index: int  # in the fleet (px4-<index>)
    instance: int  # PX4's -i
    home_lat_e7: int
    home_lon_e7: int
    workdir: Path
    bin_dir: Path
    process: subprocess.Popen[bytes] | None = None

    @property
    def vehicle_id(self) -> str:
        return f"px4-{self.index}"

    @property
    def system_id(self) -> int:
        return self.instance + 1

    @property
    def api_port(self) -> int:
        """Where PX4 sends its API link: the port fleetctl's MAVSDK listens on (the fleet file's url)."""
        return API_PORT_BASE + self.instance

    @property
    def api_link_port(self) -> int:
        """The port PX4's API link listens on (and sends from): how PX4's shell names that link."""
        return API_LINK_PORT_BASE + self.instance

    @property
    def gcs_port(self) -> int:
        return GCS_PORT_BASE + self.instance

    @property
    def unused_link_ports(self) -> tuple[int, ...]:
        return tuple(base + self.instance for base in UNUSED_LINK_PORT_BASES)

    @property
    def pid(self) -> int:
        return self.process.pid if self.process is not None else -1

    @property
    def log_path(self) -> Path:
        return self.workdir / "px4.log"

    def exit_code(self) -> int | None:
        """None while running."""
        return None if self.process is None else self.process.poll()

    def client(self, module: str, *args: str, timeout_s: float = 10.0) -> subprocess.CompletedProcess[str]:
        """Run ``px4-<module> --instance i args`` against this instance (e.g. ``"param", "set", ...``)."""
        command = [str(self.bin_dir / f"px4-{module}"), "--instance", str(self.instance), *args]
        return subprocess.run(command, capture_output=True, text=True, timeout=timeout_s, check=False)

    def log_tail(self, lines: int = 8) -> str:
        try:
            return "\n".join(self.log_path.read_text(errors="replace").splitlines()[-lines:])
        except OSError:
            return ""


def _die_with_parent() -> None:  # pragma: no cover (runs in the child between fork and exec)
    _prctl(_PR_SET_PDEATHSIG, signal.SIGKILL)


_prctl: Any
try:
    _prctl = ctypes.CDLL(None, use_errno=True).prctl  # resolved before fork: the child only calls it
except (OSError, AttributeError):  # pragma: no cover (not Linux)
    _prctl = None


def start_vehicles(build: Path, instances: list[int], root: Path) -> list[SitlVehicle]:
    """Start PX4 SITL (SIH quadrotor) vehicle ``k`` as instance ``instances[k]`` under ``root`` (a folder each).

    Returns at once (PX4 boots in the background); an instance that cannot start stops the others.
    """
    bin_dir = client_links(build, root)
    try:
        etc = romfs_for(build, instances, root)
    except RomfsError as exc:
        raise SitlError(str(exc)) from None
    vehicles: list[SitlVehicle] = []
    try:
        for k, instance in enumerate(instances):
            lat_e7, lon_e7 = home_e7(k, len(instances))
            vehicle = SitlVehicle(
                index=k,
                instance=instance,
                home_lat_e7=lat_e7,
                home_lon_e7=lon_e7,
                workdir=root / f"px4-{k}",
                bin_dir=bin_dir,
            )
            vehicle.workdir.mkdir(parents=True, exist_ok=False)
            _launch(build, etc, vehicle)
            vehicles.append(vehicle)
    except BaseException:
        stop_vehicles(vehicles)
        raise
    return vehicles


def _launch(build: Path, etc: Path, vehicle: SitlVehicle) -> None:
    env = dict(
        os.environ,
        PATH=f"{vehicle.bin_dir}{os.pathsep}{os.environ.get('PATH', '')}",
        PX4_SYS_AUTOSTART="10040",  # sihsim_quadx
        PX4_SIM_MODEL="sihsim_quadx",
        PX4_SIMULATOR="sihsim",
        PX4_HOME_LAT=str(vehicle.home_lat_e7),
        PX4_HOME_LON=str(vehicle.home_lon_e7),
    )
    env.pop("PX4_SIM_SPEED_FACTOR", None)  # fleetctl runs on the wall clock
    with vehicle.log_path.open("wb") as log:
        vehicle.process = subprocess.Popen(
            [str(build / "bin" / "px4"), "-i", str(vehicle.instance), "-d", str(etc)],
            cwd=vehicle.workdir,
            env=env,
            stdin=subprocess.DEVNULL,
            stdout=log,
            stderr=subprocess.STDOUT,
            start_new_session=True,
            preexec_fn=_die_with_parent if _prctl is not None else None,
        )


def stop_vehicles(vehicles: list[SitlVehicle], grace_s: float = 1.5) -> None:
    """SIGTERM every running instance, then SIGKILL those alive after ``grace_s``; reap them all."""
    running = [v.process for v in vehicles if v.process is not None and v.process.poll() is None]
    for process in running:
        with contextlib.suppress(ProcessLookupError):
            process.send_signal(signal.SIGTERM)
    deadline = time.monotonic() + grace_s
    for process in running:
        try:
            process.wait(timeout=max(0.0, deadline - time.monotonic()))
        except subprocess.TimeoutExpired:
            with contextlib.suppress(ProcessLookupError):
                process.kill()
            process.wait()
