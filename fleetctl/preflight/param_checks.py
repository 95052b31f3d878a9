"""The PX4 parameter profile's checks: each parameter of ``[preflight]`` against its accepted values,
and PX4's real offboard-loss behaviour (``params.py`` holds the meanings and the sources).

``COM_OBL_RC_ACT`` 0-2 (Position, Altitude, Stabilized) hand the vehicle to a pilot's sticks when
offboard is lost, that is when fleetctl dies or its link does. Without one PX4 v1.15 descends
without position control ("Matching flight task was not able to run", measured on PX4
SITL). So those values fail, whatever the profile lists, unless a pilot's stick input is live:
SYS_STATUS reports the RC receiver healthy (PX4 does so for an RC radio or a MAVLink joystick)
and ``COM_RC_IN_MODE`` is not 4 (PX4 ignores every stick). With a pilot, a value outside the
list only warns: every vehicle then needs its pilot at once.
"""

from __future__ import annotations

from collections.abc import Mapping

from fleetctl.config import PreflightConfig
from fleetctl.preflight.checks import RC_RECEIVER, Check, VehicleSnapshot, sensor_state
from fleetctl.preflight.params import PILOT_MODES, VALUE_NAMES, accepted, profiled

__all__ = ["param_checks", "pilot_input"]


def param_checks(snap: VehicleSnapshot, pf: PreflightConfig) -> list[Check]:
    """One check per parameter the profile checks, in :data:`~fleetctl.preflight.params.PARAMS` order."""
    out = []
    for name in profiled(pf):
        value = snap.params.get(name, "not read")
        if isinstance(value, str):
            out.append(Check(snap.id, f"param {name}", "fail", f"cannot read {name}: {value}"))
        elif name == "COM_OF_LOSS_T":
            out.append(_loss_time_check(snap.id, float(value), pf))
        elif name == "COM_OBL_RC_ACT":
            out.append(_offboard_loss_check(snap, int(value), pf))
        else:
            out.append(_enum_check(snap.id, name, int(value), pf))
    return out


def pilot_input(snap: VehicleSnapshot) -> tuple[bool, str]:
    """Whether a pilot's stick input is live on the vehicle, and what says so (or why not)."""
    mode = snap.params.get("COM_RC_IN_MODE")
    if mode == 4:
        return False, "COM_RC_IN_MODE = 4: PX4 ignores every stick input"
    state = sensor_state(snap.status.sensors, RC_RECEIVER)
    if state == "ok":
        return True, "stick input is live (SYS_STATUS: RC receiver healthy)"
    seen = f"no RC or joystick input seen (SYS_STATUS RC receiver: {state})"
    return False, ("COM_RC_IN_MODE = 1: an RC radio is ignored, and " + seen) if mode == 1 else seen


def _offboard_loss_check(snap: VehicleSnapshot, value: int, pf: PreflightConfig) -> Check:
    check = _enum_check(snap.id, "COM_OBL_RC_ACT", value, pf)
    if value not in PILOT_MODES:
        return check
    mode = VALUE_NAMES["COM_OBL_RC_ACT"][value]
    pilot, why = pilot_input(snap)
    if not pilot:
        return Check(
            snap.id,
            check.name,
            "fail",
            f"{check.detail}: when offboard is lost (fleetctl killed, its link lost) PX4 switches to {mode} mode, "
            f"which needs a pilot on the sticks, but {why}: PX4 would descend without position control. "
            "Set 4 Land or 5 Hold (`fleetctl params apply`)",
        )
    if check.status == "pass":
        return Check(snap.id, check.name, "pass", f"{check.detail}; {why}")
    return Check(
        snap.id,
        check.name,
        "warn",
        f"{check.detail}: on offboard loss PX4 switches to {mode} mode and every vehicle needs its pilot on the "
        f"sticks at once ({why}); a fleet flown without RC should use 4 Land or 5 Hold",
    )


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


def _enum_check(vehicle: str, name: str, value: int, pf: PreflightConfig) -> Check:
    names: Mapping[int, str] = VALUE_NAMES[name]
    key = name.lower()

    def label(v: int) -> str:
        return f"{v} {names.get(v, '(unknown value)')}"

    allowed: tuple[int, ...] = getattr(pf, key)
    labels = [label(v) for v in allowed]
    expected = labels[0] if len(labels) == 1 else f"{', '.join(labels[:-1])} or {labels[-1]}"
    if set(names) <= set(allowed):
        expected = f"any of {min(names)}-{max(names)}"
    found = f"{name} = {label(value)}, expected {expected} ([preflight] {key})"
    return Check(vehicle, f"param {name}", "pass" if accepted(name, value, pf) else "fail", found)
