"""``fleetctl emulate``: N PX4-like vehicles on MAVLink 2 over UDP loopback, one World behind them.

Vehicle i sends from a loopback socket to ``127.0.0.1:(base_port + i)``, as PX4 SITL instance i
sends its offboard-API link to UDP 14540 + i (SENSORS.md), with MAV_SYS_ID i + 1. A ground
station listens on that port (MAVSDK ``udpin://127.0.0.1:<port>``) and is answered from
wherever it replies from, as PX4 does. The emulator binds to 127.0.0.1 only.

The World is the one ``--sim`` uses (``build_sim_world``), stepped to the wall clock by one
thread that also serves every vehicle's socket, so the emulator keeps running while the caller's
asyncio loop is blocked (the watchdog test relies on it). Its reference body (the UWB tag,
``sim/tag.py``) keeps a rehearsal's clock: it waits for the takeoff, moves while any vehicle is
armed and, once every one is disarmed, goes back to its start amid the fleet, as ``fleetctl sitl
--uwb``'s does; with ``tag_truth`` its path is written there while any vehicle is armed, at the
control rate (20 Hz), for ``fleetctl report --body-path``. Start it in-process with
``Emulator(...).start()`` (or ``with Emulator(...) as emu:``), stop it with ``stop()``; the
CLI runs :func:`run_emulator`.
"""

from __future__ import annotations

import asyncio
import contextlib
import math
import select
import threading
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from fleetctl.config import FleetConfig, SimConfig
from fleetctl.config.formation import swarm_toml_lines
from fleetctl.sim.autopilot import AutopilotParams
from fleetctl.sim.emulate.mavlink_vehicle import MavlinkVehicle
from fleetctl.sim.emulate.px4_state import StartupModel, VehicleFaults
from fleetctl.sim.faults import FaultSchedule, WorldFaults
from fleetctl.sim.fleet import SimWorld, build_sim_world
from fleetctl.sim.tag import TagTruthFile
from fleetctl.vehicle import FlightMode

__all__ = [
    "Emulator",
    "EmulatorTruth",
    "StartupModel",
    "VehicleFaults",
    "emulated_fleet_toml",
    "run_emulator",
]

LOOPBACK = "127.0.0.1"
MAX_WAIT_S = 0.005  # the thread wakes at least this often to step the World


@dataclass(frozen=True, slots=True)
class EmulatorTruth:
    """A consistent copy of the World's state, for tests and rehearsal displays."""

    t_s: float
    pos_ned_m: np.ndarray
    vel_ned_m_s: np.ndarray
    heading_deg: np.ndarray
    armed: tuple[bool, ...]
    modes: tuple[FlightMode, ...]
    lat_deg: np.ndarray
    lon_deg: np.ndarray


class Emulator:
    """The emulated fleet: ``start()`` it, connect MAVSDK to :meth:`urls`, ``stop()`` it."""

    def __init__(
        self,
        vehicles: int = 4,
        base_port: int = 14540,
        scenario: str = "hover",
        seed: int = 0,
        *,
        start: str = "square",
        startup: StartupModel | None = None,
        faults: Mapping[int, VehicleFaults] | None = None,
        autopilot: AutopilotParams | None = None,
        config: FleetConfig | None = None,
        schedule: FaultSchedule | None = None,
        tag_truth: Path | None = None,
    ) -> None:
        """``faults``: per-vehicle link faults of the emulator's own; ``schedule``: the World's
        faults (``sim/faults.py``), as ``--sim`` flies them; ``tag_truth``: where the tag's path goes."""
        if vehicles < 1:
            raise ValueError(f"vehicles: expected an integer >= 1, got {vehicles}")
        if not 1024 <= base_port <= 65535 - vehicles + 1:
            raise ValueError(f"base_port: expected 1024..{65536 - vehicles}, got {base_port}")
        config = config or FleetConfig()
        config = replace(config, vehicles=(), sim=replace(config.sim, vehicles=vehicles))
        self.base_port = base_port
        self.fleet: SimWorld = build_sim_world(config, scenario, start, seed, tag_waits_for_fleet=True)
        self.tag_truth = tag_truth
        self._truth: TagTruthFile | None = None
        self._truth_period_s = 1.0 / config.mission.rate_hz
        self._next_truth_s = -math.inf
        if schedule is not None:
            self.fleet.world.set_faults(WorldFaults(schedule))
        if autopilot is not None:
            for ap in self.fleet.world.autopilots:
                ap.params = autopilot
        startup = startup or StartupModel()
        faults = dict(faults or {})
        self.vehicles = [
            MavlinkVehicle(
                i, self.fleet.world, self.fleet.gnss, (LOOPBACK, base_port + i), startup,
                faults.get(i, VehicleFaults()),
            )
            for i in range(vehicles)
        ]
        self.lock = threading.Lock()  # held while the World changes; take it to read it
        self.error: BaseException | None = None
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._wall0 = math.nan

    @property
    def world(self):  # noqa: ANN201 - the World; read it under ``lock`` or use truth()
        return self.fleet.world

    @property
    def sim_config(self) -> SimConfig:
        return self.fleet.world.sim

    def urls(self) -> list[str]:
        """The MAVSDK connection URL of each vehicle (a ground station listening on its port)."""
        return [f"udpin://{LOOPBACK}:{self.base_port + i}" for i in range(len(self.vehicles))]

    def fleet_toml(self) -> str:
        return emulated_fleet_toml(len(self.vehicles), self.base_port)

    # --- lifecycle -----------------------------------------------------------------------

    def start(self) -> Emulator:
        if self._thread is not None:
            raise RuntimeError("emulator already started")
        self._wall0 = time.monotonic() - self.world.t_s
        if self.tag_truth is not None and self.world.tag is not None:
            self._truth = TagTruthFile(self.tag_truth, self.fleet.frame)
        self._thread = threading.Thread(target=self._run, name="fleetctl-emulator", daemon=True)
        self._thread.start()
        return self

    def stop(self, timeout_s: float = 2.0) -> None:
        """Stop the thread and close every socket; safe to call more than once."""
        self._stop.set()
        if self._thread is not None and self._thread is not threading.current_thread():
            self._thread.join(timeout_s)
        for v in self.vehicles:
            v.close()
        if self._truth is not None and not self.running:
            self._truth.close()

    @property
    def running(self) -> bool:
        return self._thread is not None and self._thread.is_alive()

    def __enter__(self) -> Emulator:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.stop()

    def now_s(self) -> float:
        """Emulator time: seconds since start, the World's clock."""
        return time.monotonic() - self._wall0

    def truth(self) -> EmulatorTruth:
        with self.lock:
            w = self.world
            lat, lon, _ = self.fleet.frame.to_geodetic(
                w.pos_ned_m[:, 0], w.pos_ned_m[:, 1], w.pos_ned_m[:, 2]
            )
            return EmulatorTruth(
                t_s=w.t_s,
                pos_ned_m=w.pos_ned_m.copy(),
                vel_ned_m_s=w.vel_ned_m_s.copy(),
                heading_deg=w.heading_deg.copy(),
                armed=tuple(ap.armed for ap in w.autopilots),
                modes=tuple(ap.mode for ap in w.autopilots),
                lat_deg=np.asarray(lat, float),
                lon_deg=np.asarray(lon, float),
            )

    def with_world(self, action: Callable[[SimWorld], object]) -> object:
        """Run ``action(fleet)`` with the World held still (fault injection from a test)."""
        with self.lock:
            return action(self.fleet)

    # --- the thread ----------------------------------------------------------------------

    def _run(self) -> None:
        socks = {v.sock.fileno(): v for v in self.vehicles}
        try:
            while not self._stop.is_set():
                t = self.now_s()
                with self.lock:
                    self.world.step_to(t)
                    for v in self.vehicles:
                        v.tick(t)
                    self._record_tag(t)
                due = min(v.next_due_s() for v in self.vehicles)
                wait = min(MAX_WAIT_S, max(0.0, due - self.now_s()))
                readable, _, _ = select.select(list(socks), [], [], wait)
                if readable:
                    t = self.now_s()
                    with self.lock:
                        self.world.step_to(t)
                        for fd in readable:
                            socks[fd].receive(t)
        except BaseException as exc:  # noqa: BLE001 - kept for the owner, which re-raises it
            self.error = exc
        finally:
            self._stop.set()

    def _record_tag(self, t_s: float) -> None:
        """The tag's truth line, once a control period while any vehicle is armed."""
        if self._truth is None or t_s < self._next_truth_s or self.world.tag is None:
            return
        if any(ap.armed for ap in self.world.autopilots):
            self._next_truth_s = max(self._next_truth_s + self._truth_period_s, t_s)
            self._truth.write(self.world.tag, time.time())


def emulated_fleet_toml(vehicles: int, base_port: int) -> str:
    """The fleet file that connects to an emulator of ``vehicles`` vehicles at ``base_port``."""
    lines = [
        "# Fleet file for `fleetctl emulate`: vehicle i listens where emulated PX4 instance i sends",
        f"# (UDP 127.0.0.1:{base_port} + i, MAV_SYS_ID i + 1), as for PX4 SITL instance i and 14540 + i.",
        "",
    ]
    for i in range(vehicles):
        lines += [
            "[[vehicles]]",
            f'id = "v{i}"',
            f'url = "udpin://{LOOPBACK}:{base_port + i}"',
            'laser = "mavlink"',
            "",
        ]
    return "\n".join(lines + swarm_toml_lines(vehicles))


async def run_emulator(
    vehicles: int,
    base_port: int,
    scenario: str,
    seed: int,
    stop: asyncio.Event | None = None,
    *,
    start: str = "square",
    startup: StartupModel | None = None,
    faults: Mapping[int, VehicleFaults] | None = None,
    config: FleetConfig | None = None,
    on_start: Callable[[Emulator], None] | None = None,
    tag_truth: Path | None = None,
) -> None:
    """Run an emulator until ``stop`` is set (or the task is cancelled), then stop it.

    ``on_start`` is called once it runs (the CLI prints ``emulator.fleet_toml()`` there). An
    exception inside the emulator thread is re-raised here.
    """
    emulator = Emulator(
        vehicles, base_port, scenario, seed, start=start, startup=startup, faults=faults,
        config=config, tag_truth=tag_truth,
    )
    emulator.start()
    try:
        if on_start is not None:
            on_start(emulator)
        stop = stop or asyncio.Event()
        while not stop.is_set():
            if not emulator.running:
                raise RuntimeError("emulator thread stopped") from emulator.error
            with contextlib.suppress(TimeoutError):
                await asyncio.wait_for(stop.wait(), timeout=0.5)
    finally:
        emulator.stop()
