"""A ``fleetctl sitl`` session (``commands/sitl.py``): N real PX4 SITL (SIH) vehicles on loopback,
until Ctrl-C or SIGTERM.

It is what a PX4 user does with PX4's ``Tools/simulation/sitl_multiple_run.sh``, made for fleetctl:
start the instances (``launcher.py``), show each one's boot until it is armable
(``readiness.py``), print the fleet file that flies them (and write it with ``--write-config``, only
once every vehicle is armable, so a script may wait for the file), then keep them running. With
``--uwb``, each vehicle's UWB module is served from PX4's positions (``uwb.py``).

Progress goes to stderr, one line a change; the fleet file to stdout. Exit codes: 0 stopped by
the operator after the fleet was up; 1 a PX4 exited or did not become armable within
``--timeout``; 2 bad arguments (no PX4 build, an instance or port in use); 130 stopped during boot.
A PX4 that exits after the fleet is up is reported and the rest run on: they may be flying.
"""

from __future__ import annotations

import asyncio
import contextlib
import os
import signal
import sys
import time
from dataclasses import dataclass
from pathlib import Path

from fleetctl.config import ConfigError
from fleetctl.sim.scenarios import Scenario
from fleetctl.sitl.fleet_file import fleet_toml
from fleetctl.sitl.launcher import SitlVehicle, home_e7, start_vehicles, stop_vehicles
from fleetctl.sitl.px4_links import UNREAD_API_STREAMS
from fleetctl.sitl.readiness import TRIMMED_STREAMS, UWB_STREAMS, GcsLink, open_gcs_link
from fleetctl.sitl.uwb import UwbServer

__all__ = ["SitlOptions", "SitlSession", "Say"]

SUMMARY_EVERY_S = 10.0
TAG_TRUTH = "tag.jsonl"  # in the working folder: the UWB tag's path while armed (sitl/uwb.py)
SETTLE_S = 3.0  # armable this long without a break: EKF2's checks flap for a while after they first pass


@dataclass(frozen=True, slots=True)
class SitlOptions:
    """What ``fleetctl sitl`` was asked for (its options, ``commands/sitl.py``)."""

    vehicles: int = 4
    px4: Path | None = None
    write_config: Path | None = None
    uwb: bool = False
    base_instance: int | None = None  # None: the lowest free instances
    uwb_port: int = 7101
    scenario: Scenario = Scenario.line  # type: ignore[attr-defined]  # the UWB tag's motion
    seed: int = 1
    timeout_s: float = 120.0  # for every vehicle to become armable
    workdir: Path | None = None  # kept; default a temporary folder, removed at the end
    px4_logs: bool = True  # False: stop PX4's logger once armable (about 0.25 MB/s of ULog each)


class Say:
    """One progress line on stderr, stamped with the time since the start."""

    def __init__(self) -> None:
        self.t0 = time.monotonic()

    def __call__(self, text: str) -> None:
        print(f"[{time.monotonic() - self.t0:6.1f} s] {text}", file=sys.stderr, flush=True)


class SitlSession:
    """The fleet from its start to its stop: boot, publish its fleet file, serve its UWB ranges."""

    def __init__(self, options: SitlOptions, build: Path, instances: list[int], root: Path, say: Say) -> None:
        self.options, self.build, self.instances, self.root, self.say = options, build, instances, root, say
        self.vehicles: list[SitlVehicle] = []
        self.links: list[GcsLink] = []
        self.uwb: UwbServer | None = None
        self.stop = asyncio.Event()
        self._reported: set[int] = set()

    async def run(self) -> int:
        loop = asyncio.get_running_loop()
        for sig in (signal.SIGINT, signal.SIGTERM, signal.SIGHUP):
            with contextlib.suppress(NotImplementedError, RuntimeError):
                loop.add_signal_handler(sig, self.stop.set)
        try:
            if self.options.uwb:
                self.uwb = await self._start_uwb()
            self.vehicles = start_vehicles(self.build, self.instances, self.root)
            for v in self.vehicles:
                self.say(f"{v.vehicle_id}: PX4 instance {v.instance} started (pid {v.pid}, system id {v.system_id})")
                streams = {**TRIMMED_STREAMS, **UWB_STREAMS} if self.uwb is not None else TRIMMED_STREAMS
                link = await open_gcs_link(v.gcs_port, v.system_id, streams)
                link.on_text = self._texter(v)
                self.links.append(link)
            code = await self._boot()
            if code is not None:
                return code
            for v in self.vehicles:
                for port in v.unused_link_ports:
                    v.client("mavlink", "stop", "-u", str(port))
                for stream in UNREAD_API_STREAMS:
                    v.client("mavlink", "stream", "-u", str(v.api_link_port), "-s", stream, "-r", "0")
                if not self.options.px4_logs:
                    v.client("logger", "stop")
            self._publish()
            if self.uwb is None:
                for link in self.links:
                    link.close()
            await self._serve()
            self.say(f"stopping {len(self.vehicles)} PX4 instances")
            return 0
        finally:
            for link in self.links:
                link.close()
            if self.uwb is not None:
                await self.uwb.stop()
            stop_vehicles(self.vehicles)

    async def _start_uwb(self) -> UwbServer:
        n = self.options.vehicles
        homes = [(lat * 1e-7, lon * 1e-7) for lat, lon in (home_e7(k, n) for k in range(n))]
        server = UwbServer(homes, self.options.uwb_port, scenario=self.options.scenario, seed=self.options.seed,
                           truth_path=self.root / TAG_TRUTH)
        try:
            return await server.start()
        except OSError as exc:
            raise ConfigError(f"sitl: {exc} (choose another --uwb-port)") from None

    def _texter(self, vehicle: SitlVehicle):  # noqa: ANN202
        seen: set[str] = set()

        def on_text(severity: int, text: str) -> None:
            if severity <= 4 and text not in seen and not self.stop.is_set():  # warning or worse, once each
                seen.add(text)
                self.say(f"{vehicle.vehicle_id}: PX4: {text}")

        return on_text

    async def _boot(self) -> int | None:
        """Wait until every vehicle is armable; an exit code if not (None: all armable)."""
        t0 = time.monotonic()
        heard = [False] * len(self.vehicles)
        armable = [False] * len(self.vehicles)
        since: list[float | None] = [None] * len(self.vehicles)  # armable without a break since
        next_summary = t0 + SUMMARY_EVERY_S
        while not all(armable):
            if self.stop.is_set():
                self.say("interrupted before every vehicle was armable")
                return 130
            now = time.monotonic()
            for k, (v, link) in enumerate(zip(self.vehicles, self.links, strict=True)):
                if v.exit_code() is not None:
                    self.say(f"{v.vehicle_id}: PX4 exited with code {v.exit_code()} while booting; its log:")
                    print(v.log_tail(12), file=sys.stderr, flush=True)
                    return 1
                link.poll()
                if not heard[k] and link.state.heartbeat_fresh(now):
                    heard[k] = True
                    self.say(f"{v.vehicle_id}: heartbeat; waiting for PX4's arming checks (EKF2, GPS: 30-40 s)")
                since[k] = (since[k] if since[k] is not None else now) if link.state.armable(now) else None
                settled_since = since[k]
                if not armable[k] and settled_since is not None and now - settled_since >= SETTLE_S:
                    armable[k] = True
                    self.say(f"{v.vehicle_id}: armable after {now - t0:.1f} s ({sum(armable)}/{len(armable)})")
            if now >= t0 + self.options.timeout_s:
                self.say(f"not armable after {self.options.timeout_s:.0f} s: {self._waiting(now)}")
                return 1
            if now >= next_summary:
                next_summary += SUMMARY_EVERY_S
                self.say(f"waiting for {len(armable) - sum(armable)}: {self._waiting(now)}")
            with contextlib.suppress(TimeoutError):
                await asyncio.wait_for(self.stop.wait(), timeout=0.2)
        self.say(f"every vehicle armable after {time.monotonic() - t0:.1f} s")
        return None

    def _waiting(self, now: float) -> str:
        parts = []
        for v, link in zip(self.vehicles, self.links, strict=True):
            if not link.state.armable(now):
                last = link.state.texts[-1][1] if link.state.texts else ""
                parts.append(f"{v.vehicle_id} ({link.state.waiting_for(now)}{'; PX4: ' + last if last else ''})")
        return ", ".join(parts)

    def _publish(self) -> None:
        toml = fleet_toml(self.vehicles, self.uwb)
        print(toml, flush=True)
        target = self.options.write_config
        if target is not None:
            partial = target.with_name(target.name + ".part")
            partial.write_text(toml + "\n")
            os.replace(partial, target)  # complete or absent: a script may wait for the file
        name = str(target) if target is not None else "FILE"
        self.say(f"fly them: `fleetctl params apply -c {name} --yes`, then `fleetctl hover -c {name} --yes`"
                 f"{' (or track)' if self.uwb is not None else ''}. Ctrl-C stops every PX4.")
        if self.uwb is not None and self.uwb.truth_path is not None:
            kept = "" if self.options.workdir is not None else " (removed at the end: keep it with --workdir)"
            self.say(f"the UWB tag's true path, while any vehicle is armed: {self.uwb.truth_path}{kept}")

    async def _serve(self) -> None:
        period = 1.0 / self.uwb.rate_hz / 2 if self.uwb is not None else 0.5
        while not self.stop.is_set():
            now = time.monotonic()
            for v in self.vehicles:
                code = v.exit_code()
                if code is not None and v.index not in self._reported:
                    self._reported.add(v.index)
                    how = f"signal {-code}" if code < 0 else f"code {code}"
                    self.say(f"{v.vehicle_id}: PX4 (pid {v.pid}) exited ({how}); the others run on")
            if len(self._reported) == len(self.vehicles):
                self.say("every PX4 has exited")
                return
            if self.uwb is not None:
                positions = [link.state.position for link in self.links]
                armed = [link.state.armed and link.state.heartbeat_fresh(now) for link in self.links]
                self.uwb.update(positions, armed, now)
            with contextlib.suppress(TimeoutError):
                await asyncio.wait_for(self.stop.wait(), timeout=period)
