"""The airframe's own readiness, as other fleet tools check it before arming: vibration, heading, Remote ID.

- ``vibration``: PX4's VIBRATION message (``Vibration``: z is the accelerometer's high-frequency
  vibration metric, m/s^2). Thresholds: PX4 Flight Review's "Vibration Metrics" plot bands, green
  below 4.905 m/s^2 (0.5 g), red above 9.81 (1 g) (PX4/flight_review app/plot_app/configured_plots.py,
  ``add_horizontal_background_boxes(['green', 'orange', 'red'], [4.905, 9.81])``): ``[preflight]
  vibration_warn_m_s2`` / ``vibration_max_m_s2``. A clipping count that rises while the vehicle sits on
  the ground fails (an accelerometer at the end of its range: a loose or broken IMU, a knock); counts
  from before (a hard landing since boot) warn. Nothing heard: warn.
- ``heading``: the magnetometer's SYS_STATUS bits (present, enabled, healthy) and a heading at all;
  PX4's recent warnings about the compass, heading or yaw are shown (they also stop it arming).
- ``remote id``: ``COM_ARM_ODID`` and the transmitter's OPEN_DRONE_ID_ARM_STATUS. Required (2 and up)
  and not working: fail; not required: a failing transmitter warns, none at all is skipped (pass).
"""

from __future__ import annotations

import math
import re

from fleetctl.config import PreflightConfig
from fleetctl.preflight.checks import MAG, Check, Status, VehicleSnapshot, sensor_state
from fleetctl.preflight.params import VALUE_NAMES

__all__ = ["airframe_checks", "heading_check", "remote_id_check", "vibration_check"]

_HEADING_WORDS = re.compile(r"\bmag|compass|heading|\byaw", re.IGNORECASE)
_REMOTE_ID_WORDS = re.compile(r"drone ?id|remote ?id", re.IGNORECASE)


def airframe_checks(snap: VehicleSnapshot, pf: PreflightConfig) -> list[Check]:
    return [vibration_check(snap, pf), heading_check(snap), remote_id_check(snap)]


def vibration_check(snap: VehicleSnapshot, pf: PreflightConfig) -> Check:
    def check(status: Status, detail: str) -> Check:
        return Check(snap.id, "vibration", status, detail)

    heard = snap.heard_vibrations()
    if not heard:
        return check("warn", "no VIBRATION message heard while listening: vibration and accelerometer clipping unknown")
    peak = max(heard, key=lambda v: v.accel_m_s2)
    first, last = heard[0], heard[-1]
    levels = (
        f"accelerometer {peak.accel_m_s2:.2f} m/s^2, gyro {peak.gyro_rad_s:.3f} rad/s at most; "
        f"clipping {'/'.join(str(c) for c in last.clipping)} since boot"
    )
    limits = (
        f"warn above {pf.vibration_warn_m_s2:g}, fail above {pf.vibration_max_m_s2:g} m/s^2 "
        "([preflight] vibration_warn_m_s2/max_m_s2; PX4 Flight Review's bands)"
    )
    rising = [(i, b - a) for i, (a, b) in enumerate(zip(first.clipping, last.clipping, strict=True)) if b > a]
    if rising:
        which = ", ".join(f"accelerometer {i} {n} times" for i, n in rising)
        return check("fail", f"{levels}: clipped while listening ({which}): a loose or broken IMU, or a knock")
    if peak.accel_m_s2 > pf.vibration_max_m_s2:
        return check("fail", f"{levels}; {limits}")
    if peak.accel_m_s2 > pf.vibration_warn_m_s2:
        return check("warn", f"{levels}; {limits}")
    if any(last.clipping):
        return check("warn", f"{levels}: the accelerometers clipped since boot (a hard landing, a knock?), "
                             "not while listening")
    return check("pass", f"{levels}; {limits}")


def heading_check(snap: VehicleSnapshot) -> Check:
    def check(status: Status, detail: str) -> Check:
        return Check(snap.id, "heading", status, detail)

    st = snap.status
    said = [t.text for t in st.warnings if _HEADING_WORDS.search(t.text)]
    says = f"; PX4 says: {' | '.join(said[-3:])}" if said else ""
    heading = st.telemetry.heading_deg
    mag = sensor_state(st.sensors, MAG)
    if not math.isfinite(heading):
        return check("fail", f"no heading reported (magnetometer: {mag}){says}")
    if mag == "unhealthy":
        return check("fail", f"magnetometer unhealthy (SYS_STATUS){says}")
    if mag != "ok":
        where = "no SYS_STATUS report" if mag == "not reported" else f"SYS_STATUS: {mag}"
        return check("warn", f"heading {heading:.1f} deg, but no healthy magnetometer ({where}): the heading comes "
                             f"from elsewhere (GNSS yaw, vision) or drifts; the yaw law needs it{says}")
    if said:
        return check("warn", f"magnetometer healthy (SYS_STATUS), heading {heading:.1f} deg{says}")
    return check("pass", f"magnetometer healthy (SYS_STATUS), heading {heading:.1f} deg")


def remote_id_check(snap: VehicleSnapshot) -> Check:
    def check(status: Status, detail: str) -> Check:
        return Check(snap.id, "remote id", status, detail)

    st = snap.status
    odid = snap.params.get("COM_ARM_ODID")
    if isinstance(odid, str) or odid is None:
        level, policy = None, f"COM_ARM_ODID unreadable: {odid or 'not asked'}"
    else:
        level = int(odid)
        policy = f"COM_ARM_ODID = {level} {VALUE_NAMES['COM_ARM_ODID'].get(level, '(unknown value)')}"
    said = [t.text for t in st.warnings if _REMOTE_ID_WORDS.search(t.text)]
    problem = f"PX4 says: {' | '.join(said[-3:])}" if said else None
    if st.remote_id is not None:
        status, error = st.remote_id
        if status != 0:
            problem = f"the Remote ID transmitter reports not ready to arm ({error or f'status {status}'})"
        elif problem is None:
            return check("pass", f"the Remote ID transmitter reports ready to arm; {policy}")
    if level is not None and level >= 2:
        if problem:
            return check("fail", f"{policy}: PX4 requires a working Remote ID; {problem}")
        if st.health is not None and st.health.armable:
            return check("pass", f"{policy}: required, and PX4's pre-arm checks (its Remote ID check among them) "
                                 "pass; the transmitter's own status does not reach this link")
        return check("fail", f"{policy}: PX4 requires a working Remote ID; no transmitter heard and not armable")
    if problem:
        return check("warn", f"{problem} ({policy}: not required)")
    if level == 1:
        return check("warn", f"{policy}: no Remote ID transmitter heard; PX4 only warns about it")
    return check("pass", f"skipped: the vehicle reports no Remote ID and does not require one ({policy})")
