"""UWB for PX4 SITL (SIH has none): each vehicle's LinkTrack module, computed from where PX4 says it is.

Vehicle i's module serves NodeFrame3 bytes on TCP ``127.0.0.1:(base_port + i)`` (pyserial
``socket://127.0.0.1:P``), at ``[sim] uwb_rate_hz`` (20 Hz): its ranges to every other vehicle and
to the reference body's tag, each the 3-D distance between the positions plus Gaussian noise of
``[sim] uwb_sigma_m`` (0.05 m). Positions are PX4's own GLOBAL_POSITION_INT (latitude, longitude,
50 Hz), heights SIH's distance sensor (20 Hz), its true height over the flat ground every home is on
(``fleetctl/sitl/readiness.py``; PX4's height above home where no reading came: the EKF's, which
drifts from the truth by up to a metre or two, and the ranges then disagree with the geometry a
real module would see); a vehicle whose position is older than ``STALE_S`` (PX4 killed or frozen)
sends nothing and is not ranged to.

The tag (``sim/tag.py``, the simulator's) starts on the ground at the centre of the homes and moves
as a simulator scenario's body does (line, broken, random, circle; ``hover``: no tag), on the clock
of a rehearsal: it runs while any vehicle is armed, so it waits for the fleet's takeoff, and once
every vehicle is disarmed again the tag goes back to its first tick at the centre of the fleet as
it landed (a fleet that landed 60 m down the line does not have to fly back to the homes first).

With ``truth_path`` the tag's path is written there while any vehicle is armed, a JSON line per
range frame (``sim/tag.py``'s :class:`TagTruthFile`: ``wall_s``, ``t_s``, ``lat``, ``lon``, ``vn``,
``ve``). It is the truth a track flight against PX4 is judged by (``fleetctl report --body-path``,
``python -m bench.px4_tracking``, ``tests/px4``).

The bytes are ``sensors/linktrack.py``'s encoder (through ``sim/emulate/uwb_stream.py``), served
by ``sim/emulate/sensor_ports.py``, as ``fleetctl emulate`` serves its modules.
"""

from __future__ import annotations

import asyncio
import math
import time
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from fleetctl.config import default_config
from fleetctl.geo import LocalFrame
from fleetctl.sensors.base import SensorFrame
from fleetctl.sensors.linktrack import NODEFRAME3_ID
from fleetctl.sim.emulate.sensor_ports import EmulatedPort, close_ports, deliver, open_ports
from fleetctl.sim.emulate.uwb_stream import UwbStreams
from fleetctl.sim.tag import Tag, TagTruthFile
from fleetctl.sitl.readiness import Position

__all__ = ["STALE_S", "UwbServer"]

STALE_S = 0.5
LOOPBACK = "127.0.0.1"


class UwbServer:
    """Every vehicle's emulated LinkTrack module on TCP; ``await start()``, :meth:`update`, ``await stop()``."""

    def __init__(
        self,
        homes: Sequence[tuple[float, float]],
        base_port: int,
        *,
        scenario: str = "line",
        seed: int = 1,
        target_node: int = 9,
        node_ids: Sequence[int] | None = None,
        host: str = LOOPBACK,
        truth_path: Path | None = None,
    ) -> None:
        config = default_config()
        self.n = len(homes)
        self.host = host
        self.rate_hz = config.sim.uwb_rate_hz
        self.sigma_m = config.sim.uwb_sigma_m
        lat0 = float(np.mean([h[0] for h in homes]))
        lon0 = float(np.mean([h[1] for h in homes]))
        self.frame = LocalFrame(lat0, lon0)
        self.streams = UwbStreams(self.n, node_ids, target_node, NODEFRAME3_ID)
        self.ports = [EmulatedPort("uwb", i, base_port + i if base_port else 0) for i in range(self.n)]
        self.tag = Tag(scenario, seed, 1.0 / config.mission.rate_hz, altitude_m=config.target.altitude_m,
                       waits_for_fleet=True)
        self._rng = np.random.default_rng([seed, 0x55574221])
        self._servers: list[asyncio.Server] = []
        self._last_s: float | None = None
        self._next_s = -math.inf
        self.truth_path = truth_path
        self._truth: TagTruthFile | None = None

    def url(self, index: int) -> str:
        return f"socket://{self.host}:{self.ports[index].port}"

    async def start(self) -> UwbServer:
        """Bind every port; one that cannot be bound closes the others and raises OSError naming it."""
        self._servers = await open_ports(self.ports, self.host)
        if self.truth_path is not None:
            self._truth = TagTruthFile(self.truth_path, self.frame)
        return self

    async def stop(self) -> None:
        await close_ports(self._servers, self.ports)
        self._servers = []
        if self._truth is not None:
            self._truth.close()
            self._truth = None

    def update(self, positions: Sequence[Position | None], armed: Sequence[bool], now_s: float) -> int:
        """Move the tag to ``now_s`` and, once per ``1 / rate_hz``, send every module's ranges; frames sent."""
        dt_s = 0.0 if self._last_s is None else now_s - self._last_s
        self.tag.follow_fleet(dt_s, armed, lambda: self.fleet_centre_ne_m(positions, now_s))
        self._last_s = now_s
        if now_s < self._next_s:
            return 0
        self._next_s = max(self._next_s + 1.0 / self.rate_hz, now_s)
        sent = 0
        for i, payload in self.streams.new_frames(self.ranges(positions, now_s), now_s):
            sent += deliver(self.ports[i], b"", payload, payload)
        if any(armed) and self._truth is not None:
            self._truth.write(self.tag, time.time())
        return sent

    def fleet_centre_ne_m(self, positions: Sequence[Position | None], now_s: float) -> tuple[float, float]:
        """The mean north/east of the fresh vehicles (the server's frame); the homes' centre if none is."""
        fresh = [p for p in positions if p is not None and now_s - p.stamp_s <= STALE_S]
        if not fresh:
            return (0.0, 0.0)
        ned = self.frame.to_ned([p.lat_deg for p in fresh], [p.lon_deg for p in fresh])
        return (float(np.mean(ned[:, 0])), float(np.mean(ned[:, 1])))

    def ranges(self, positions: Sequence[Position | None], now_s: float) -> SensorFrame:
        """Every fresh vehicle's ranges to the other fresh vehicles and to the tag, stamped ``now_s``."""
        frame = SensorFrame.empty(self.n)
        fresh = np.array([p is not None and now_s - p.stamp_s <= STALE_S for p in positions])
        if not fresh.any():
            return frame
        pos = np.full((self.n + 1, 3), np.nan)
        known = [p for p in positions if p is not None]
        ned = self.frame.to_ned([p.lat_deg for p in known], [p.lon_deg for p in known])
        rows = [i for i, p in enumerate(positions) if p is not None]
        pos[rows, :2] = ned[:, :2]
        pos[rows, 2] = [-(p.relative_alt_m if p.ground_m is None else p.ground_m) for p in known]
        pos[self.n] = self.tag.pos_ned_m
        reachable = np.append(fresh, self.tag.present)
        true = np.linalg.norm(pos[:, None, :] - pos[None, :, :], axis=-1)[: self.n]
        noisy = np.abs(true + self._rng.normal(0.0, self.sigma_m, size=true.shape))
        ok = fresh[:, None] & reachable[None, :]
        ok[np.arange(self.n), np.arange(self.n)] = False
        frame.uwb_m[ok] = noisy[ok]
        frame.uwb_stamp_s[ok] = now_s
        return frame
