"""The reference body's motions and the vehicles' starting layouts of thesis chapter 5.2.

Positions are local NED metres from the simulation origin; the body starts at the origin on the
ground. Every random choice draws from the ``numpy.random.Generator`` passed in.

Scenarios (the body's motion):
    hover   no body at all (thesis 5.2.1: formation keeping only)
    line    1 m/s on a constant heading of 45 deg (north-east) (5.2.2)
    broken  a straight line that breaks every 10 s: the heading turns by up to 90 deg either way
            and the speed is redrawn in [0.5, 1.5] m/s (5.2.3)
    random  heading and speed redrawn every control tick (1/20 s), speed in [0, 1.5] m/s (5.2.4)
    circle  radius 10 m at 1 m/s, clockwise seen from above, starting northbound (5.2.5)

Starts (the vehicles on the ground before takeoff):
    square  a regular polygon of 10 m sides around the body (near equilibrium), jittered 0.3 m
    line    a row 4 m apart, 3 m south of the body
    far     scattered in a 12 m disc whose centre is 30 m north, 20 m east of the body,
            at least 4 m apart: not in formation
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from enum import StrEnum

import numpy as np
from numpy.typing import NDArray

__all__ = ["SCENARIOS", "STARTS", "BodyMotion", "Scenario", "Start", "make_body_motion", "start_positions"]

SCENARIOS = ("hover", "line", "broken", "random", "circle")
STARTS = ("square", "line", "far")
Scenario = StrEnum("Scenario", SCENARIOS)  # type: ignore[misc]
Start = StrEnum("Start", STARTS)  # type: ignore[misc]


@dataclass
class BodyMotion:
    """Piecewise velocity of the body: ``velocity_ned_m_s(t)`` is what it moves at, at time t."""

    kind: str
    rng: np.random.Generator
    segment_s: float = math.inf  # how often the velocity is redrawn (broken, random)
    _segments: list[NDArray[np.float64]] = field(default_factory=list)
    _heading_rad: float = math.radians(45.0)

    circle_radius_m: float = 10.0
    circle_speed_m_s: float = 1.0

    def velocity_ned_m_s(self, t_s: float) -> NDArray[np.float64]:
        if self.kind == "line":
            return _horizontal(1.0, self._heading_rad)
        if self.kind == "circle":
            omega = self.circle_speed_m_s / self.circle_radius_m
            phase = -math.pi / 2 + omega * t_s  # starts west of the centre, moving north
            return self.circle_speed_m_s * np.array([-math.sin(phase), math.cos(phase), 0.0])
        index = max(0, int(math.floor(t_s / self.segment_s + 1e-9)))
        while len(self._segments) <= index:
            self._segments.append(self._draw())
        return self._segments[index]

    def _draw(self) -> NDArray[np.float64]:
        if self.kind == "broken":
            if self._segments:
                self._heading_rad += self.rng.uniform(-math.pi / 2, math.pi / 2)
            else:
                self._heading_rad = self.rng.uniform(0, 2 * math.pi)
            return _horizontal(self.rng.uniform(0.5, 1.5), self._heading_rad)
        return _horizontal(self.rng.uniform(0.0, 1.5), self.rng.uniform(0, 2 * math.pi))


def _horizontal(speed_m_s: float, heading_rad: float) -> NDArray[np.float64]:
    return np.array([speed_m_s * math.cos(heading_rad), speed_m_s * math.sin(heading_rad), 0.0])


def make_body_motion(scenario: str, rng: np.random.Generator, tick_s: float) -> BodyMotion | None:
    """The body's motion for a scenario name; ``None`` for ``hover`` (no body)."""
    if scenario not in SCENARIOS:
        raise ValueError(f"unknown scenario {scenario!r}; expected one of {', '.join(SCENARIOS)}")
    if scenario == "hover":
        return None
    segment = {"broken": 10.0, "random": tick_s}.get(scenario, math.inf)
    return BodyMotion(kind=scenario, rng=rng, segment_s=segment)


def start_positions(start: str, n_vehicles: int, rng: np.random.Generator) -> NDArray[np.float64]:
    """Ground positions (N x 3, NED metres) of the vehicles for a start name."""
    n = n_vehicles
    if start == "square":
        if n == 1:
            return np.zeros((1, 3))
        radius = 10.0 / (2 * math.sin(math.pi / n))
        angles = 2 * math.pi * np.arange(n) / n + math.pi / n
        pos = np.stack([radius * np.cos(angles), radius * np.sin(angles), np.zeros(n)], axis=1)
        pos[:, :2] += rng.normal(0.0, 0.3, size=(n, 2))
        return pos
    if start == "line":
        east = 4.0 * (np.arange(n) - (n - 1) / 2)
        return np.stack([np.full(n, -3.0), east, np.zeros(n)], axis=1)
    if start == "far":
        centre = np.array([30.0, 20.0])
        radius = max(12.0, 3.0 * math.sqrt(n))
        points: list[NDArray[np.float64]] = []
        while len(points) < n:
            r, a = radius * math.sqrt(rng.uniform()), rng.uniform(0, 2 * math.pi)
            p = centre + r * np.array([math.cos(a), math.sin(a)])
            if all(np.hypot(*(p - q)) >= 4.0 for q in points):
                points.append(p)
        return np.column_stack([np.array(points), np.zeros(n)])
    raise ValueError(f"unknown start {start!r}; expected one of {', '.join(STARTS)}")
