"""Acceleration and velocity saturation of the commands (thesis eq. 2.19-2.21)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

__all__ = ["CommandLimits", "limit_velocity_command", "saturate_norm"]


@dataclass(frozen=True, slots=True)
class CommandLimits:
    """Eq. 2.19-2.21: the horizontal and vertical speed limits (m/s), the acceleration limit (m/s^2)."""

    max_speed_h_m_s: float
    max_speed_v_m_s: float
    max_accel_m_s2: float


def saturate_norm(v: ArrayLike, max_norm: float) -> NDArray[np.float64]:
    """Scale vectors (last axis) longer than ``max_norm`` down to it (eq. 2.19 / 2.21)."""
    v = np.asarray(v, float)
    norm = np.linalg.norm(v, axis=-1, keepdims=True)
    scale = max_norm / np.where(norm > max_norm, norm, max_norm)
    return v * scale


def limit_velocity_command(
    desired_ned_m_s: NDArray[np.float64], previous_ned_m_s: NDArray[np.float64], dt_s: float, limits: CommandLimits
) -> NDArray[np.float64]:
    """The command actually sent, per vehicle (N x 3, NED m/s).

    The change from the previous command is saturated to a_max * dt (eq. 2.19) and added to it
    (eq. 2.20); the result is saturated horizontally and vertically (eq. 2.21).
    """
    dv = saturate_norm(desired_ned_m_s - previous_ned_m_s, limits.max_accel_m_s2 * dt_s)
    v = previous_ned_m_s + dv
    out = np.empty_like(v)
    out[..., :2] = saturate_norm(v[..., :2], limits.max_speed_h_m_s)
    out[..., 2] = np.clip(v[..., 2], -limits.max_speed_v_m_s, limits.max_speed_v_m_s)
    return out
