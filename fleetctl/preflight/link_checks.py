"""Is each vehicle's link good enough for 20 Hz offboard, as heard while preflight listened? And can
the declared radio carry the fleet?

``link quality``, per vehicle (what the driver measured, ``fleetctl/link_quality.py``): the laws
fly by PX4's position at ``[mission] rate_hz`` and fleetctl calls a vehicle lost when its position
is older than ``[safety] link_timeout_s``; PX4 leaves Offboard when no setpoint came for
``COM_OF_LOSS_T``. So a link fails when it loses more than ``[preflight] link_loss_max`` of the
position messages, delivers fewer than :data:`MIN_RATE_SHARE` of the loop's rate (a saturated
radio, whose losses stretch the gaps the loss is counted by), or fell silent for
``link_timeout_s`` while listening: the flight would fly on stale positions, or stop. (PX4 SITL
asked for 20 Hz sends 17.7-18 Hz on a loaded machine, losing none: bench radio at 0d5cc48.) It warns
above ``link_loss_warn``, at a silence of half ``link_timeout_s``, and when commands were answered
only after MAVSDK's resend (0.5 s: drivers/mavsdk/vehicle.py): every mode change then costs that.

``radio``, fleet-wide, when ``[preflight] radio_baud`` declares the telemetry radio: 10 bits a
byte on air (8N1), and each vehicle needs its setpoints up and PX4's telemetry down
(``radio_demand.fleet_vehicle_demand_b_s``, message by message as measured through the simulated
radio: at 20 Hz with PX4's laser 1.89 kB/s up and 2.55 kB/s down, so a 57,600 baud radio carries
one vehicle). With ``radio_shared`` the fleet shares one budget: more vehicles than it carries
fail, naming how many it carries; each on its own radio is held to the budget alone.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence

from fleetctl.config import FleetConfig, PreflightConfig
from fleetctl.link_quality import LinkQuality
from fleetctl.preflight.checks import Check, VehicleSnapshot
from fleetctl.preflight.radio_demand import fleet_vehicle_demand_b_s

__all__ = [
    "BITS_PER_BYTE", "COMMAND_RESEND_S", "LINK_JUDGE_S", "MIN_RATE_SHARE", "link_checks", "link_quality_check",
    "measuring", "radio_capacity", "radio_check",
]

BITS_PER_BYTE = 10  # 8N1 serial: a start and a stop bit around each byte
COMMAND_RESEND_S = 0.5  # MAVSDK resends a command unanswered this long (MavsdkImpl::DEFAULT_TIMEOUT_S)
MIN_RATE_SHARE = 0.75  # of [mission] rate_hz: a fresh position at least three ticks in four
# judged over at least this much: over 3 s a 5 % link read above 10 % lost one time in 25 per
# vehicle (a fleet of four refused one time in seven), over 5 s none in 200 (link_quality.py)
LINK_JUDGE_S = 5.0


def link_checks(config: FleetConfig, snaps: Mapping[str, VehicleSnapshot]) -> list[Check]:
    """The ``link quality`` of every vehicle the driver measured, and the ``radio`` check."""
    checks = [link_quality_check(vid, s.status.link_quality, config) for vid, s in snaps.items()
              if s.status.link_quality is not None or s.status.link.startswith(("udp", "tcp", "serial"))]
    if config.preflight.radio_baud:
        checks.append(radio_check(config, {vid: s.status.link_quality for vid, s in snaps.items()}))
    return checks


def measuring(q: LinkQuality | None) -> bool:
    """The link is measured but not yet over :data:`LINK_JUDGE_S`: preflight listens on."""
    return q is not None and q.window_s < LINK_JUDGE_S


def link_quality_check(vehicle_id: str, q: LinkQuality | None, config: FleetConfig) -> Check:
    pf, rate, timeout = config.preflight, config.mission.rate_hz, config.safety.link_timeout_s
    if q is None:
        return Check(vehicle_id, "link quality", "fail", "too few position messages heard to judge the link")
    heard = q.text()
    slow = q.rate_hz < rate * MIN_RATE_SHARE
    if q.loss > pf.link_loss_max or slow or q.worst_gap_s >= timeout:
        why = (f"more than [preflight] link_loss_max = {100 * pf.link_loss_max:g} % lost" if q.loss > pf.link_loss_max
               else f"under {MIN_RATE_SHARE:.0%} of the loop's {rate:g} Hz" if slow
               else f"silent for [safety] link_timeout_s = {timeout:g} s")
        return Check(vehicle_id, "link quality", "fail", f"{heard}: {why}; {rate:g} Hz offboard needs better")
    warnings = _link_warnings(q, pf, timeout)
    if warnings:
        return Check(vehicle_id, "link quality", "warn", f"{heard}: {'; '.join(warnings)}")
    return Check(vehicle_id, "link quality", "pass", heard)


def _link_warnings(q: LinkQuality, pf: PreflightConfig, timeout_s: float) -> list[str]:
    warnings = []
    if q.loss > pf.link_loss_warn:
        warnings.append(f"more than [preflight] link_loss_warn = {100 * pf.link_loss_warn:g} % lost: a lossy link")
    if q.worst_gap_s >= timeout_s / 2:
        warnings.append(f"silent for half of [safety] link_timeout_s = {timeout_s:g} s")
    if q.round_trip_s > COMMAND_RESEND_S:
        warnings.append(f"commands answered only after MAVSDK resent them ({1000 * COMMAND_RESEND_S:.0f} ms)")
    return warnings


def radio_capacity(baud: int, vehicle_b_s: float) -> int:
    """How many vehicles, each needing ``vehicle_b_s`` (both ways), one radio at ``baud`` carries."""
    return math.floor(baud / BITS_PER_BYTE / vehicle_b_s)


def radio_check(config: FleetConfig, measured: Mapping[str, LinkQuality | None]) -> Check:
    pf, rate, n = config.preflight, config.mission.rate_hz, len(config.vehicles)
    up, down = fleet_vehicle_demand_b_s(config)
    carries = radio_capacity(pf.radio_baud, up + down)
    budget = (f"a {pf.radio_baud} baud radio ({pf.radio_baud / BITS_PER_BYTE / 1000:.2f} kB/s) carries {carries} "
              f"vehicle(s) at {rate:g} Hz ({(up + down) / 1000:.2f} kB/s each: {up / 1000:.2f} up, "
              f"{down / 1000:.2f} down)")
    heard = _heard(measured)
    if pf.radio_shared and n > carries:
        return Check(None, "radio", "fail", f"{n} vehicles share it: {budget}; fly at most {carries}, or give the "
                     f"others their own radio{heard}")
    if carries < 1:
        return Check(None, "radio", "fail", f"each vehicle on its own radio: {budget}{heard}")
    shared = f"{n} vehicles share it" if pf.radio_shared else "each vehicle on its own radio"
    return Check(None, "radio", "pass", f"{shared}: {budget}{heard}")


def _heard(measured: Mapping[str, LinkQuality | None]) -> str:
    parts: Sequence[str] = [f"{vid} {'not measured' if q is None else f'{100 * q.loss:.0f} % lost'}"
                            for vid, q in measured.items()]
    return f" (heard: {', '.join(parts)})" if parts else ""
