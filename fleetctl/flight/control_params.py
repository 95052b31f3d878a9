"""The fleet file's sections as the control laws' own parameters: ``control/`` never reads the
TOML schema, so a law's inputs are exactly what it uses."""

from __future__ import annotations

from fleetctl.config import FleetConfig
from fleetctl.control.limits import CommandLimits
from fleetctl.control.step import ControlParams, FeedforwardGains, LatticeGains, SwarmGains, TrackGains, YawGains

__all__ = ["control_params", "swarm_gains", "track_gains"]


def swarm_gains(config: FleetConfig) -> SwarmGains:
    """``[swarm]``: the potential's gains always; the lattice's when ``law = "lattice"``."""
    sw = config.swarm
    lattice = LatticeGains(spacing_m=sw.spacing_m, k_s=sw.k_s) if sw.law == "lattice" else None
    return SwarmGains(a=sw.a, b=sw.b, c=sw.c, k_h=sw.k_h, h_des=sw.h_des, law=sw.law, lattice=lattice)


def track_gains(config: FleetConfig) -> TrackGains:
    """``[track]``: the thesis law's gains, the law, and the feed-forward tracker's trust and smoothing."""
    tr = config.track
    feedforward = FeedforwardGains(
        max_sigma_m=tr.ff_max_sigma_m,
        nlos_holdoff_s=tr.ff_nlos_holdoff_s,
        smoothing_s=tr.ff_smoothing_s,
        lead_s=tr.ff_accel_lead_s,
        min_ranges=max(3, tr.min_vehicles),
        manoeuvre_s=tr.ff_manoeuvre_s,
        handover_ticks=tr.ff_handover_ticks,
        max_manoeuvre=tr.ff_max_manoeuvre,
        hold_integral_above=tr.ff_hold_integral_above,
        noise_gain=tr.ff_noise_gain,
        noise_band_m_s=tr.ff_noise_band_m_s,
    )
    return TrackGains(tr.k_p, tr.beta, tr.gamma, tr.v_max, tr.min_vehicles, law=tr.law, feedforward=feedforward)


def control_params(config: FleetConfig) -> ControlParams:
    yw, sf = config.yaw, config.safety
    return ControlParams(
        swarm=swarm_gains(config),
        track=track_gains(config),
        yaw=YawGains(rho=yw.rho, v_th=yw.v_th),
        limits=CommandLimits(sf.max_speed_h_m_s, sf.max_speed_v_m_s, sf.max_accel_m_s2),
        min_separation_m=sf.min_separation_m,
    )
