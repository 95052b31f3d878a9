"""Preflight checks of one vehicle: pure functions of what was read from it (a :class:`VehicleSnapshot`).

``fleetctl/preflight/listening.py`` reads the snapshots (I/O) from any backend's
:meth:`~fleetctl.vehicle.Vehicle.status` and ``get_param``; these functions judge them, so every
rule is testable without a vehicle. Each returns :class:`Check` objects: ``pass``, ``warn`` (fly only if the
operator agrees) or ``fail`` (fleetctl refuses to arm).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Literal

from fleetctl.config import FleetConfig, PreflightConfig
from fleetctl.preflight.params import MIN_FIX, PARAMS, VALUE_NAMES
from fleetctl.vehicle import FixType, Telemetry, VehicleStatus

__all__ = ["PARAMS", "Check", "Status", "VehicleSnapshot", "vehicle_checks", "worst"]

Status = Literal["pass", "warn", "fail"]
_RANK = {"pass": 0, "warn": 1, "fail": 2}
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


@dataclass(frozen=True)
class Check:
    """One line of the preflight report; ``vehicle`` is None for a fleet-wide check."""

    vehicle: str | None
    name: str
    status: Status
    detail: str


def worst(checks: Sequence[Check]) -> Status:
    return max((c.status for c in checks), key=_RANK.__getitem__, default="pass")


@dataclass(frozen=True)
class VehicleSnapshot:
    """What preflight read from one connected vehicle over its listening window.

    ``status`` is the last one taken, with each age replaced by the largest seen while listening
    (a stream that paused shows its gap). ``params`` holds a value, or the error text when it
    could not be read.
    """

    id: str
    status: VehicleStatus
    params: Mapping[str, int | float | str] = field(default_factory=dict)

    @property
    def telemetry(self) -> Telemetry:
        return self.status.telemetry


def vehicle_checks(
    snap: VehicleSnapshot, config: FleetConfig, pf: PreflightConfig, clash: str | None = None
) -> list[Check]:
    """Every per-vehicle check except the sensors': link, GNSS, position, health, battery, parameters.

    ``clash``: why its system id clashes with another vehicle's
    (:func:`~fleetctl.drivers.system_ids.system_id_clashes`).
    """
    return [
        link_check(snap, config, pf, clash),
        gnss_check(snap, pf),
        position_check(snap),
        health_check(snap),
        battery_check(snap, config.safety.min_battery_pct, pf.battery_margin_pct),
        *param_checks(snap, pf),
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


def param_checks(snap: VehicleSnapshot, pf: PreflightConfig) -> list[Check]:
    out = []
    for name in PARAMS:
        key = name.lower()  # the [preflight] key of an enumerated parameter's accepted values
        if name in VALUE_NAMES and not getattr(pf, key):
            continue  # an empty list in the profile: not checked
        value = snap.params.get(name, "not read")
        if isinstance(value, str):
            out.append(Check(snap.id, f"param {name}", "fail", f"cannot read {name}: {value}"))
        elif name == "COM_OF_LOSS_T":
            out.append(_loss_time_check(snap.id, float(value), pf))
        else:
            out.append(_enum_check(snap.id, name, int(value), getattr(pf, key), VALUE_NAMES[name], key))
    return out


def _loss_time_check(vehicle: str, value: float, pf: PreflightConfig) -> Check:
    lo, hi = pf.com_of_loss_t_min_s, pf.com_of_loss_t_max_s
    found = f"COM_OF_LOSS_T = {value:g} s, expected {lo:g}-{hi:g} s ([preflight] com_of_loss_t_min_s/max_s)"
    if value > hi:
        return Check(
            vehicle,
            "param COM_OF_LOSS_T",
            "fail",
            f"{found}: after a link loss the vehicle keeps its last velocity this long",
        )
    if value < lo:
        return Check(vehicle, "param COM_OF_LOSS_T", "fail", f"{found}: setpoint jitter would trip the failsafe")
    return Check(vehicle, "param COM_OF_LOSS_T", "pass", found)


def _enum_check(
    vehicle: str, name: str, value: int, allowed: tuple[int, ...], names: Mapping[int, str], key: str
) -> Check:
    def label(v: int) -> str:
        return f"{v} {names.get(v, '(unknown value)')}"

    labels = [label(v) for v in allowed]
    expected = labels[0] if len(labels) == 1 else f"{', '.join(labels[:-1])} or {labels[-1]}"
    found = f"{name} = {label(value)}, expected {expected} ([preflight] {key})"
    if value in allowed:
        return Check(vehicle, f"param {name}", "pass", found)
    if name == "COM_OBL_RC_ACT" and value == 0:
        return Check(
            vehicle,
            f"param {name}",
            "warn",
            f"{found}: on offboard loss PX4 switches to Position mode, which needs a pilot on the RC "
            "sticks; a fleet flown without RC should use 4 Land or 5 Hold",
        )
    return Check(vehicle, f"param {name}", "fail", found)


def _age(age_s: float, limit_s: float) -> str:
    if math.isinf(age_s):
        return "never received"
    return f"{age_s:.1f} s old at worst, more than {limit_s:g} s"
