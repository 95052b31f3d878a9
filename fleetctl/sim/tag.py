"""The reference body (its UWB tag): a scenario's motion from a start point, on a clock of its own.

One concept for every place a body moves: the simulator's World (``--sim``, ``fleetctl emulate``)
and the UWB served beside PX4 SITL (``fleetctl sitl --uwb``, ``sitl/uwb.py``). Its motion is the
scenario's (``sim/scenarios.py``; ``hover``: no tag, :attr:`Tag.present` False), drawn from
``seed`` again at every :meth:`Tag.reset`, so every flight meets the same path. It moves by the
midpoint rule in steps of at most one control tick, the World's own integration.

Two clocks (:meth:`Tag.follow_fleet`):

- ``waits_for_fleet=False`` (``--sim``): it moves from the World's t = 0, as the thesis's body does;
- ``waits_for_fleet=True`` (a rehearsal, where a fleet file is flown minutes after its vehicles
  came up): its clock runs only while any vehicle is armed, so it waits for the takeoff; once every
  vehicle is disarmed again it goes back to its first tick, standing at the fleet's centre as it
  landed, so the next flight meets the same tag amid the fleet, as the first one did.

:class:`TagTruthFile` writes where the tag is, a JSON line per :meth:`TagTruthFile.write`: the
truth a flight against a fleet that logs none (``backend = "mavsdk"``) is judged by
(``fleetctl report --body-path``, ``analysis/body_path.py``).
"""

from __future__ import annotations

import json
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import TextIO

import numpy as np
from numpy.typing import NDArray

from fleetctl.geo import LocalFrame
from fleetctl.sim.scenarios import BodyMotion, make_body_motion

__all__ = ["Tag", "TagTruthFile"]


class Tag:
    """The reference body: ``pos_ned_m`` (its down the body's ``-altitude_m``), ``t_s`` its clock."""

    def __init__(
        self,
        scenario: str,
        seed: int | np.random.SeedSequence,
        tick_s: float,
        *,
        altitude_m: float = 0.0,
        waits_for_fleet: bool = False,
    ) -> None:
        self.scenario, self.seed, self.tick_s = scenario, seed, tick_s
        self.altitude_m = altitude_m
        self.waits_for_fleet = waits_for_fleet
        self.motion: BodyMotion | None = None
        self.t_s = 0.0
        self.pos_ned_m = np.zeros(3)
        self._was_armed = False
        self.reset()

    @property
    def present(self) -> bool:
        return self.motion is not None

    def reset(self, start_ne_m: Sequence[float] = (0.0, 0.0)) -> None:
        """Back to the scenario's first tick, standing at ``start_ne_m``."""
        self.motion = make_body_motion(self.scenario, np.random.default_rng(self.seed), self.tick_s)
        self.t_s = 0.0
        self.pos_ned_m = np.array([float(start_ne_m[0]), float(start_ne_m[1]), -self.altitude_m])

    def advance(self, dt_s: float) -> None:
        """Move for ``dt_s``, in steps of at most one tick, each at its midpoint's velocity."""
        motion = self.motion
        while motion is not None and dt_s > 1e-12:
            step = dt_s if dt_s <= self.tick_s else self.tick_s
            self.pos_ned_m = self.pos_ned_m + motion.velocity_ned_m_s(self.t_s + step / 2) * step
            self.t_s += step
            dt_s -= step

    def follow_fleet(
        self, dt_s: float, armed: Sequence[bool] | NDArray[np.bool_], centre_ne_m: Callable[[], Sequence[float]]
    ) -> None:
        """``dt_s`` of the fleet's time has passed, ``armed`` each vehicle's arming now; ``centre_ne_m()``
        where the fleet is (asked only when the tag goes back to its start)."""
        if not self.waits_for_fleet:
            self.advance(dt_s)
            return
        any_armed = bool(np.any(armed))
        if self._was_armed and not any_armed:
            self.reset(centre_ne_m())
        elif any_armed and self._was_armed:  # from the first armed moment on
            self.advance(dt_s)
        self._was_armed = any_armed

    def velocity_ned_m_s(self) -> NDArray[np.float64]:
        """What it moves at now (zero without a motion)."""
        return np.zeros(3) if self.motion is None else self.motion.velocity_ned_m_s(self.t_s)


class TagTruthFile:
    """The tag's path, appended to ``path``: a JSON line per :meth:`write`, flushed as written, with
    ``wall_s`` (``time.time()``, the flight log's clock), the tag's clock ``t_s``, ``lat``, ``lon``
    (degrees, through ``frame``) and ``vn``, ``ve`` (m/s)."""

    def __init__(self, path: Path, frame: LocalFrame) -> None:
        self.path, self.frame = path, frame
        self._file: TextIO | None = path.open("a", encoding="utf-8")

    def write(self, tag: Tag, wall_s: float) -> None:
        if self._file is None or not tag.present:
            return
        lat, lon, _ = self.frame.to_geodetic(*tag.pos_ned_m)
        v = tag.velocity_ned_m_s()
        record = {"wall_s": round(wall_s, 4), "t_s": round(tag.t_s, 4), "lat": round(float(lat), 8),
                  "lon": round(float(lon), 8), "vn": round(float(v[0]), 4), "ve": round(float(v[1]), 4)}
        self._file.write(json.dumps(record) + "\n")
        self._file.flush()

    def close(self) -> None:
        if self._file is not None:
            self._file.close()
            self._file = None
