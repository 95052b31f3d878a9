"""Sensor models of the simulated World: GNSS, downward laser, UWB ranging.

Values (all under ``[sim]`` in the fleet file):
- GNSS: horizontal sigma 0.05 m and vertical 0.1 m, white (``gnss = "rtk"``, RTK-fixed class), or
  1 m / 2 m with a 30 s correlation time (``gnss = "standard"``); a first-order Gauss-Markov error.
- Laser: the height above the flat ground plus sigma 0.02 m; below 0.5 m the TeraRanger Evo
  reports "too close" and beyond 60 m "too far" (SENSORS.md), never a distance.
- UWB: every module ranges to every other vehicle and to the body's tag: true 3-D distance plus
  sigma 0.05 m, and with probability 0.02 a non-line-of-sight reading biased long by
  U(0.3, 1.5) m (SENSORS.md; MDPI Sensors 25(21):6555); optional dropouts. A pair farther apart
  than ``uwb_max_range_m`` gets no reading at all, so a wide fleet ranges its near pairs and the
  laws fall back to GNSS for the far ones (control/step.py ``pair_distances_m``). Its default,
  100 m, is an assumption: SENSORS.md gives no reach for LinkTrack, and DW1000-class UWB systems
  quote "up to 100 m" in clear line of sight, 20-50 m in practice (Loci, "Limitations",
  developer.loconiq.com/docs/limitations); lower it to rehearse a shorter reach.
Each sensor samples at its own rate; a reading is stamped with the World time it was taken.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from fleetctl.config import SimConfig
from fleetctl.geo import LocalFrame
from fleetctl.sensors.base import SensorFrame
from fleetctl.sim.world import World

__all__ = ["EVO_MAX_M", "EVO_MIN_M", "SimGnss", "SimSensors"]

EVO_MIN_M = 0.5
EVO_MAX_M = 60.0


class SimGnss:
    """Noisy geodetic fixes of every vehicle, one draw per World time."""

    def __init__(self, world: World, frame: LocalFrame, rng: np.random.Generator) -> None:
        self.world = world
        self.frame = frame
        self.rng = rng
        sim = world.sim
        self.sigma = np.array([sim.gnss_sigma_h, sim.gnss_sigma_h, sim.gnss_sigma_v])
        self.tau_s = sim.gnss_tau
        self.error_ned_m = rng.normal(0.0, 1.0, size=(world.n_vehicles, 3)) * self.sigma
        self._stamp_s = -math.inf
        self._fix: tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]] | None = None
        self._fix_floats: tuple[list[float], list[float], list[float]] | None = None

    def fix(self) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
        """(lat deg, lon deg, altitude above the origin m) of every vehicle, now."""
        t = self.world.t_s
        if self._fix is None or t != self._stamp_s:
            dt = t - self._stamp_s if math.isfinite(self._stamp_s) else math.inf
            phi = math.exp(-dt / self.tau_s) if self.tau_s > 0 else 0.0
            white = self.rng.normal(0.0, 1.0, size=self.error_ned_m.shape) * self.sigma
            self.error_ned_m = phi * self.error_ned_m + math.sqrt(1 - phi * phi) * white
            noisy = self.world.pos_ned_m + self.error_ned_m
            if self.world.faults.any:  # a GNSS offset, or lost: no position (sim/faults.py)
                noisy = noisy + self.world.faults.gnss_offset_ned_m(len(noisy), t)
                noisy[self.world.faults.gnss_lost(len(noisy), t)] = np.nan
            lat, lon, h = self.frame.to_geodetic(noisy[:, 0], noisy[:, 1], noisy[:, 2])
            self._fix = (lat, lon, h - self.frame.alt0_m)
            self._fix_floats = None
            self._stamp_s = t
        return self._fix

    def fix_floats(self) -> tuple[list[float], list[float], list[float]]:
        """:meth:`fix` as Python floats (the same numbers), converted once per World time for
        every vehicle's telemetry."""
        fix = self.fix()
        if self._fix_floats is None:
            self._fix_floats = (fix[0].tolist(), fix[1].tolist(), fix[2].tolist())
        return self._fix_floats


def _next_due_s(due_s: float, t_s: float, period_s: float) -> float:
    """A free-running sensor's next reading: one period after the last one was due, so that it
    keeps its rate however late it is read (the sensor emulator samples every few ms, and
    ``t + period`` made 20 Hz into 18.8); after a stall longer than a period, one period from now."""
    due_s += period_s
    return due_s if due_s > t_s else t_s + period_s


class SimSensors:
    """The lasers and UWB modules of the simulated fleet, as one :class:`SensorSource`."""

    def __init__(self, world: World, rng: np.random.Generator, uwb_max_range_m: float | None = None) -> None:
        self.world = world
        self.sim: SimConfig = world.sim
        self.rng = rng
        self.uwb_max_range_m = self.sim.uwb_max_range_m if uwb_max_range_m is None else uwb_max_range_m
        self._frame = SensorFrame.empty(world.n_vehicles)
        self._next_laser_s = 0.0
        self._next_uwb_s = 0.0

    def frame(self) -> SensorFrame:
        t = self.world.t_s
        laser_m, laser_stamp = self._frame.laser_m, self._frame.laser_stamp_s
        uwb_m, uwb_stamp = self._frame.uwb_m, self._frame.uwb_stamp_s
        if t >= self._next_laser_s - 1e-9:
            new_m, new_stamp = self._laser(t), np.full(self.world.n_vehicles, t)
            if self.world.faults.any:  # a silent laser keeps its last reading and stamp (sim/faults.py)
                new_m, silent = self.world.faults.lasers(t, new_m)
                new_m = np.where(silent, laser_m, new_m)
                new_stamp = np.where(silent, laser_stamp, new_stamp)
            laser_m, laser_stamp = new_m, new_stamp
            self._next_laser_s = _next_due_s(self._next_laser_s, t, 1.0 / self.sim.laser_rate_hz)
        if t >= self._next_uwb_s - 1e-9:
            uwb_m, uwb_stamp = self._uwb(t, uwb_m, uwb_stamp)
            self._next_uwb_s = _next_due_s(self._next_uwb_s, t, 1.0 / self.sim.uwb_rate_hz)
        self._frame = SensorFrame(laser_m, laser_stamp, uwb_m, uwb_stamp)
        return self._frame

    def _laser(self, t: float) -> NDArray[np.float64]:
        height = -self.world.pos_ned_m[:, 2]
        reading = height + self.rng.normal(0.0, self.sim.laser_sigma_m, size=height.shape)
        return np.where((reading >= EVO_MIN_M) & (reading <= EVO_MAX_M), reading, np.nan)

    def _uwb(
        self, t: float, last_m: NDArray[np.float64], last_stamp: NDArray[np.float64]
    ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        pos = self.world.pos_ned_m
        nodes = pos if self.world.body_pos_ned_m is None else np.vstack([pos, self.world.body_pos_ned_m])
        n, m = len(pos), len(nodes)
        true = np.linalg.norm(pos[:, None, :] - nodes[None, :, :], axis=-1)
        sim, rng = self.sim, self.rng
        noisy = true + rng.normal(0.0, sim.uwb_sigma_m, size=true.shape)
        nlos = rng.uniform(size=true.shape) < sim.uwb_nlos_prob
        bias = rng.uniform(sim.uwb_nlos_bias_min_m, sim.uwb_nlos_bias_max_m, size=true.shape)
        noisy = np.abs(np.where(nlos, noisy + bias, noisy))
        fresh = (rng.uniform(size=true.shape) >= sim.uwb_dropout_prob) & (true <= self.uwb_max_range_m)
        if self.world.faults.any:  # stuck, offset, noisy or silent modules (sim/faults.py)
            self.world.faults.uwb(t, noisy, fresh)
        fresh[np.arange(n), np.arange(n)] = False  # a module does not range to itself
        out_m, out_stamp = last_m.copy(), last_stamp.copy()
        out_m[:, :m] = np.where(fresh, noisy, last_m[:, :m])
        out_stamp[:, :m] = np.where(fresh, t, last_stamp[:, :m])
        return out_m, out_stamp
