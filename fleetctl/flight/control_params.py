"""The fleet file's sections as the control laws' own parameters: ``control/`` never reads the
TOML schema, so a law's inputs are exactly what it uses."""

from __future__ import annotations

from fleetctl.config import FleetConfig
from fleetctl.control.limits import CommandLimits
from fleetctl.control.step import ControlParams, SwarmGains, TrackGains, YawGains

__all__ = ["control_params"]


def control_params(config: FleetConfig) -> ControlParams:
    sw, tr, yw, sf = config.swarm, config.track, config.yaw, config.safety
    return ControlParams(
        swarm=SwarmGains(a=sw.a, b=sw.b, c=sw.c, k_h=sw.k_h, h_des=sw.h_des),
        track=TrackGains(k_p=tr.k_p, beta=tr.beta, gamma=tr.gamma, v_max=tr.v_max, min_vehicles=tr.min_vehicles),
        yaw=YawGains(rho=yw.rho, v_th=yw.v_th),
        limits=CommandLimits(sf.max_speed_h_m_s, sf.max_speed_v_m_s, sf.max_accel_m_s2),
        min_separation_m=sf.min_separation_m,
    )
