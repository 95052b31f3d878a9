"""The simulated World: N multicopters, the reference body (``sim/tag.py``), and time.

Vehicle model (per vehicle, vectorised), ``[sim] vehicle``: ``first-order`` (the default), the
velocity follows the autopilot's velocity target as a first-order lag with time constant
``velocity_tau_s``, its change limited to ``max_accel_m_s2``; ``px4-sih`` or ``px4-generic``, PX4's
velocity loop on a body with mass and drag (``sim/px4_vehicle.py``), stepped at ``physics_dt_s``;
the heading follows the yaw target the same way, rate-limited; the ground is at down = 0 and a
vehicle on it cannot sink. Positions are local NED metres from the simulation origin.

The World only moves when asked to: ``step_to(t)`` integrates up to time ``t`` in steps of
``physics_dt_s``. The simulated clock calls it, so simulated time runs as fast as the CPU allows
(lockstep) or paced to the wall clock (``--realtime``); the MAVLink emulator drives the same World.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from fleetctl.config import SimConfig
from fleetctl.sim.autopilot import AutopilotParams, SimAutopilot
from fleetctl.sim.faults import WorldFaults
from fleetctl.sim.px4_vehicle import Px4Vehicle, sim_px4_params
from fleetctl.sim.tag import Tag

__all__ = ["GROUND_EPS_M", "World"]

GROUND_EPS_M = 0.02


class World:
    """Ground truth of a simulated flight."""

    def __init__(
        self,
        sim: SimConfig,
        start_pos_ned_m: NDArray[np.float64],
        start_heading_deg: NDArray[np.float64],
        tag: Tag | None,
        autopilot: AutopilotParams | None = None,
    ) -> None:
        """``tag``: the reference body (None, or one not :attr:`~Tag.present`: none), moved with the
        World on its own clock (:meth:`Tag.follow_fleet`)."""
        self.sim = sim
        self.t_s = 0.0
        self.pos_ned_m = np.array(start_pos_ned_m, dtype=float)
        self.vel_ned_m_s = np.zeros_like(self.pos_ned_m)
        self.heading_deg = np.mod(np.array(start_heading_deg, dtype=float), 360.0)
        n = len(self.pos_ned_m)
        self.autopilots = [SimAutopilot(params=autopilot or AutopilotParams()) for _ in range(n)]
        self.tag = tag if tag is not None and tag.present else None
        self.airborne_s = np.zeros(n)
        self.faults = WorldFaults()  # injected faults (sim/faults.py); none unless a schedule is given
        px4 = sim_px4_params(sim)
        self.px4 = Px4Vehicle(px4, n) if px4 is not None else None  # None: the first-order law

    def set_faults(self, faults: WorldFaults) -> None:
        """Fly ``faults`` from now on (its refusals already hold for the next command)."""
        self.faults = faults
        faults.apply(self)

    @property
    def body_pos_ned_m(self) -> NDArray[np.float64] | None:
        """Where the reference body is (NED metres), None without one."""
        return None if self.tag is None else self.tag.pos_ned_m

    def fleet_centre_ne_m(self) -> NDArray[np.float64]:
        """The vehicles' mean north and east."""
        return self.pos_ned_m[:, :2].mean(axis=0)

    @property
    def n_vehicles(self) -> int:
        return len(self.pos_ned_m)

    def on_ground(self, index: int) -> bool:
        return bool(-self.pos_ned_m[index, 2] < GROUND_EPS_M)

    def battery_pct(self, index: int) -> float:
        """Vehicle ``index``'s battery in percent: ``[sim] battery_start_pct``, drained at
        ``battery_drain_pct_s`` per second airborne, never below 0. The one battery model of the
        simulator: the sim backend and the MAVLink emulator both read it here."""
        drained = self.sim.battery_drain_pct_s * float(self.airborne_s[index])
        pct = max(0.0, self.sim.battery_start_pct - drained)
        return self.faults.battery_pct(index, pct, self.t_s) if self.faults.any else pct

    def step_to(self, t_s: float) -> None:
        """Integrate the World forward to time ``t_s`` (never backward)."""
        while self.t_s < t_s - 1e-12:
            dt = min(self.sim.physics_dt_s, t_s - self.t_s)
            self._step(dt)

    def _step(self, dt: float) -> None:
        # Several steps a tick (physics_dt_s), each a few small-array numpy calls, written for their
        # per-call cost (np.where over fancy-indexed assignment, minimum/maximum over np.clip, the
        # targets as one array of the autopilots' answers, and the ground's and the yaw's masks
        # skipped while no vehicle needs them: the same arithmetic on the vehicles that do).
        if self.faults.any:
            self.faults.apply(self)
        pos, t = self.pos_ned_m, self.t_s
        on_ground_before = (-pos[:, 2] < GROUND_EPS_M).tolist()  # on_ground(i) of every vehicle
        answers = []
        for ap, p, ground in zip(self.autopilots, pos, on_ground_before, strict=True):
            ap.update(t, p, ground)
            answers.append(ap.velocity_target(p))
        targets = np.array([a[0] for a in answers], dtype=float).reshape(-1, 3)
        yaw_targets = np.array([a[1] for a in answers], dtype=float)
        armed_list = [ap.armed for ap in self.autopilots]
        armed = np.array(armed_list, dtype=bool)
        every_armed = all(armed_list)

        if self.px4 is not None:
            self.px4.reset(~armed, self.vel_ned_m_s)
            vel = self.px4.step(self.vel_ned_m_s, targets, dt)
        else:
            vel = self.vel_ned_m_s + self._first_order_change(targets, dt)
        if not every_armed:
            vel = np.where(armed[:, None], vel, 0.0)

        new_pos = pos + vel * dt
        down = new_pos[:, 2] if every_armed else np.where(armed, new_pos[:, 2], 0.0)
        grounded = down >= 0.0  # a disarmed vehicle rests on the ground (disarm in air is refused)
        if every_armed and not grounded.any():  # all flying: nothing below touches them
            self.airborne_s += dt
        else:
            new_pos[:, 2] = np.where(grounded, 0.0, down)
            vel[:, 2] = np.where(grounded, np.minimum(vel[:, 2], 0.0), vel[:, 2])
            at_rest = grounded & (vel[:, 2] >= 0) & ~armed
            vel[:, :2] = np.where(at_rest[:, None], 0.0, vel[:, :2])
            self.airborne_s += dt * (armed & ~grounded)
        self.pos_ned_m, self.vel_ned_m_s = new_pos, vel
        self._steer(dt, armed, every_armed, yaw_targets)

        if self.tag is not None:
            self.tag.follow_fleet(dt, armed, self.fleet_centre_ne_m)
        self.t_s += dt

    def _steer(
        self, dt: float, armed: NDArray[np.bool_], every_armed: bool, yaw_targets: NDArray[np.float64]
    ) -> None:
        """The heading toward each armed vehicle's yaw target (NaN: keep it), first-order, rate-limited."""
        finite = np.isfinite(yaw_targets)
        steer = finite if every_armed else armed & finite
        every = bool(steer.all())
        if not every and not steer.any():
            return
        beta = 1.0 - math.exp(-dt / self.sim.yaw_tau_s)
        max_step = self.sim.max_yaw_rate_deg_s * dt
        if every:  # the same operations as below, without the masks
            err = (yaw_targets - self.heading_deg + 180.0) % 360.0 - 180.0
            np.mod(self.heading_deg + _clip(beta * err, max_step), 360.0, out=self.heading_deg)
            return
        err = (yaw_targets[steer] - self.heading_deg[steer] + 180.0) % 360.0 - 180.0
        self.heading_deg[steer] = np.mod(self.heading_deg[steer] + _clip(beta * err, max_step), 360.0)

    def _first_order_change(self, targets: NDArray[np.float64], dt: float) -> NDArray[np.float64]:
        # first-order velocity response (1 - e^{-dt/tau} is exact for a constant target) with
        # the acceleration limit applied to the horizontal and vertical change separately
        alpha = 1.0 - math.exp(-dt / self.sim.velocity_tau_s)
        dv = alpha * (targets - self.vel_ned_m_s)
        max_dv = self.sim.max_accel_m_s2 * dt
        dv[:, :2] = _clip_norm(dv[:, :2], max_dv)
        dv[:, 2] = _clip(dv[:, 2], max_dv)
        return dv


def _clip_norm(v: NDArray[np.float64], max_norm: float) -> NDArray[np.float64]:
    """Rows of the (n, 2) ``v`` scaled down to at most ``max_norm`` long."""
    norm = np.sqrt(v[:, 0] * v[:, 0] + v[:, 1] * v[:, 1])  # np.linalg.norm's sum, without its overhead
    scale = np.minimum(1.0, max_norm / np.maximum(norm, 1e-12))
    return v * scale[:, None]


def _clip(x: NDArray[np.float64], limit: float) -> NDArray[np.float64]:
    """``x`` limited to [-limit, limit] (np.clip's result, at a third of its cost on small arrays)."""
    return np.minimum(np.maximum(x, -limit), limit)
