"""Preflight checks of one vehicle: pure functions of what was read from it (a :class:`VehicleSnapshot`).

``fleetctl/preflight/listening.py`` reads the snapshots (I/O) from any backend's
:meth:`~fleetctl.vehicle.Vehicle.status` and ``get_param``; these functions judge them, so every
rule is testable without a vehicle. Each returns :class:`Check` objects: ``pass``, ``warn`` (fly only if the
operator agrees) or ``fail`` (fleetctl refuses to arm).
"""

from __future__ import annotations

import math

from fleetctl.config import FleetConfig, PreflightConfig
from fleetctl.preflight.airframe_checks import airframe_checks
from fleetctl.preflight.checks import Check, Status, VehicleSnapshot, worst
from fleetctl.preflight.param_checks import param_checks
from fleetctl.preflight.params import MIN_FIX, PARAMS
from fleetctl.vehicle import FixType, FlightMode

__all__ = ["PARAMS", "Check", "Status", "VehicleSnapshot", "at_rest_check", "param_checks", "vehicle_checks", "worst"]

_CALIBRATION = (  # Health field -> what it means when false
    ("gyro_calibrated", "gyroscope not calibrated"),
    ("accel_calibrated", "accelerometer not calibrated"),
    ("mag_calibrated", "magnetometer not calibrated"),
)
_POSITION = (
    ("global_position_ok", "global position not valid"),
    ("local_position_ok", "local position not valid"),
    ("home_position_set", "home position not set"),
)


def vehicle_checks(
    snap: VehicleSnapshot,
    config: FleetConfig,
    pf: PreflightConfig,
    clash: str | None = None,
    *,
    take_over: bool = False,
) -> list[Check]:
    """Every per-vehicle check except the sensors': link, at rest, GNSS, position, health, battery,
    parameters, vibration, heading, Remote ID.

    ``clash``: why its system id clashes with another vehicle's
    (:func:`~fleetctl.drivers.system_ids.system_id_clashes`); ``take_over``: see :func:`at_rest_check`.
    """
    return [
        link_check(snap, config, pf, clash),
        at_rest_check(snap, take_over),
        gnss_check(snap, pf),
        position_check(snap),
        health_check(snap),
        battery_check(snap, config.safety.min_battery_pct, pf.battery_margin_pct),
        *param_checks(snap, pf),
        *airframe_checks(snap, pf),
    ]


def link_check(snap: VehicleSnapshot, config: FleetConfig, pf: PreflightConfig, clash: str | None = None) -> Check:
    def check(status: Status, detail: str) -> Check:
        return Check(snap.id, "link", status, detail)

    st = snap.status
    where = f"{st.link}, system id {st.system_id}"
    if clash:
        return check("fail", clash)
    if st.autopilot is not None and st.autopilot != "PX4":
        return check("fail", f"{where}: the autopilot is {st.autopilot}, not PX4 (fleetctl speaks PX4's modes)")
    timeout = config.safety.link_timeout_s
    if st.position_age_s > timeout:
        return check(
            "fail", f"{where}: position telemetry {_age(st.position_age_s, timeout)} ([safety] link_timeout_s)"
        )
    beat = st.heartbeat_age_s
    if beat > pf.heartbeat_timeout_s:
        return check("fail", f"{where}: heartbeat {_age(beat, pf.heartbeat_timeout_s)}")
    detail = f"{where}, heartbeat {beat:.1f} s, position {st.position_age_s:.2f} s old at worst"
    if st.autopilot is None:
        return check("warn", f"{detail}; autopilot type not reported")
    if beat > pf.heartbeat_timeout_s / 2:
        return check("warn", f"{detail}: heartbeats irregular (PX4 sends 1 Hz), a lossy link?")
    return check("pass", f"{detail}, PX4")


def at_rest_check(snap: VehicleSnapshot, take_over: bool = False) -> Check:
    """A vehicle armed, in the air or in Offboard before fleetctl commanded it (preflight commands
    nothing) is someone else's: a fail, or with ``take_over`` (``--take-over``) a warning, which a
    flight still asks about (or needs ``--yes``). MAVLink has no ownership to ask PX4 about.
    """
    tel = snap.telemetry
    states = [text for text, on in (("armed", tel.armed), ("in the air", tel.in_air)) if on]
    if not states and tel.mode is not FlightMode.OFFBOARD:
        return Check(snap.id, "at rest", "pass", f"disarmed, on the ground, in {_mode(tel.mode)}")
    doing = " and ".join(states) + (" " if states else "") + f"in {_mode(tel.mode)}"
    if take_over:
        return Check(snap.id, "at rest", "warn", f"{snap.id} is {doing}: taking it over (--take-over)")
    return Check(
        snap.id,
        "at rest",
        "fail",
        f"{snap.id} is {doing}: another ground station may be flying it (--take-over to fly it all the same)",
    )


def _mode(mode: FlightMode) -> str:
    if mode is FlightMode.UNKNOWN:
        return "an unreported mode"
    return "a mode fleetctl does not fly" if mode is FlightMode.OTHER else mode.name.title()


def gnss_check(snap: VehicleSnapshot, pf: PreflightConfig) -> Check:
    def check(status: Status, detail: str) -> Check:
        return Check(snap.id, "gnss", status, detail)

    gnss = snap.status.gnss
    if gnss is None:
        return check("fail", "no GPS info received")
    detail = str(gnss)  # "RTK fixed, 18 satellites"
    needed = MIN_FIX[pf.min_fix]
    if gnss.fix < needed:
        return check("fail", f"{detail}; needs at least {needed.label} ([preflight] min_fix)")
    if gnss.satellites < pf.min_satellites:
        return check("fail", f"{detail}; needs at least {pf.min_satellites} ([preflight] min_satellites)")
    if gnss.fix < FixType.RTK_FIXED:
        return check("warn", f"{detail}: not RTK fixed; GNSS distances are good to a metre or so, not centimetres")
    return check("pass", detail)


def position_check(snap: VehicleSnapshot) -> Check:
    tel, health = snap.telemetry, snap.status.health
    problems = []
    if not tel.is_valid:
        problems.append("no valid position/velocity/heading telemetry")
    if health is None:
        problems.append("no health report")
    else:
        problems += [text for attr, text in _POSITION if not getattr(health, attr)]
    if problems:
        return Check(snap.id, "position", "fail", "; ".join(problems))
    return Check(
        snap.id,
        "position",
        "pass",
        f"global and local position valid, home set; at {tel.lat_deg:.7f}, {tel.lon_deg:.7f}",
    )


def health_check(snap: VehicleSnapshot) -> Check:
    st = snap.status
    if st.health is None:
        return Check(snap.id, "health", "fail", "no health report (SYS_STATUS) received")
    problems = [text for attr, text in _CALIBRATION if not getattr(st.health, attr)]
    if not st.health.armable:
        waiting = [w for w in st.waiting_for if not w.startswith("armable")]
        problems.append("not armable" + (f" (waiting for {', '.join(waiting)})" if waiting else ""))
    if problems:
        said = [t.text for t in st.warnings[-3:]]
        reasons = f"; PX4 says: {' | '.join(said)}" if said else ""
        return Check(snap.id, "health", "fail", "; ".join(problems) + reasons)
    return Check(snap.id, "health", "pass", "sensors calibrated, armable")


def battery_check(snap: VehicleSnapshot, min_pct: float, margin_pct: float) -> Check:
    pct = snap.telemetry.battery_pct
    if not math.isfinite(pct):
        return Check(snap.id, "battery", "fail", "no battery level reported")
    if pct < min_pct:
        return Check(
            snap.id, "battery", "fail", f"{pct:.0f}%, below the minimum {min_pct:g}% ([safety] min_battery_pct)"
        )
    if pct < min_pct + margin_pct:
        return Check(
            snap.id,
            "battery",
            "warn",
            f"{pct:.0f}%, within {margin_pct:g} points of the minimum {min_pct:g}%: a short flight at best",
        )
    return Check(snap.id, "battery", "pass", f"{pct:.0f}% (minimum {min_pct:g}%)")


def _age(age_s: float, limit_s: float) -> str:
    if math.isinf(age_s):
        return "never received"
    return f"{age_s:.1f} s old at worst, more than {limit_s:g} s"
