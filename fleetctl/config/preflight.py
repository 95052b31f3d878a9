"""The ``[preflight]`` section of the fleet file: how long preflight listens, and the PX4 profile.

The parameters' meanings (what each value of COM_OBL_RC_ACT does, ...) are preflight's
(``fleetctl/preflight/params.py``); here each profile list is only held to the parameter's range
in PX4's parameter metadata (commander_params.yaml, navigator_params.c).
"""

from __future__ import annotations

from dataclasses import dataclass

from fleetctl.config.fields import NON_NEGATIVE, POSITIVE, PROBABILITY, at_least, ints_in, opt

__all__ = ["MIN_FIX_CHOICES", "PreflightConfig"]

MIN_FIX_CHOICES = ("3d", "dgps", "rtk_float", "rtk_fixed")  # GNSS fix qualities, worst first


@dataclass(frozen=True, slots=True)
class PreflightConfig:
    """``[preflight]``. An empty list for a parameter means "not checked"; a vehicle value outside a list
    fails, and ``fleetctl params apply`` sets the list's first value (COM_OF_LOSS_T: into its range)."""

    listen_s: float = opt(2.0, POSITIVE)  # listen this long before judging
    # then, while a vehicle still waits for something (PX4's EKF2 checks flap "not armable" for a few
    # seconds now and then, e.g. right after a landing), listen up to this much longer
    settle_s: float = opt(10.0, NON_NEGATIVE)
    heartbeat_timeout_s: float = opt(3.0, POSITIVE)  # older: fail (MAVSDK drops the link at 3 s); half: warn
    min_fix: str = opt("3d", choices=MIN_FIX_CHOICES)  # below: fail; from it up to RTK fixed: warn
    min_satellites: int = opt(6, at_least(0))  # PX4's EKF2_REQ_NSATS default
    battery_margin_pct: float = opt(10.0, NON_NEGATIVE)  # within this above [safety] min_battery_pct: warn
    com_of_loss_t_min_s: float = opt(0.2, NON_NEGATIVE)  # COM_OF_LOSS_T accepted range, seconds
    com_of_loss_t_max_s: float = opt(1.0, POSITIVE)
    # the accepted values of each enumerated parameter; the first is what `fleetctl params apply` sets
    com_obl_rc_act: tuple[int, ...] = opt((4, 5), ints_in(0, 7, "COM_OBL_RC_ACT"))  # 0-2 without a pilot: fail
    nav_dll_act: tuple[int, ...] = opt((0, 1, 3), ints_in(0, 6, "NAV_DLL_ACT"))
    com_rc_in_mode: tuple[int, ...] = opt((0, 1, 2, 3, 4), ints_in(0, 4, "COM_RC_IN_MODE"))  # 1: PX4 SITL's
    vibration_warn_m_s2: float = opt(4.905, POSITIVE)  # VIBRATION accelerometer metric: PX4 Flight Review's
    vibration_max_m_s2: float = opt(9.81, POSITIVE)  # green band ends at 0.5 g, red starts at 1 g
    laser_min_rate_hz: float = opt(10.0, POSITIVE)  # serial lasers: slower is a fail
    laser_ground_max_m: float = opt(1.0, POSITIVE)  # on the ground a laser reads "too close" or at most this
    uwb_min_rate_hz: float = opt(10.0, POSITIVE)  # UWB modules: NodeFrames per second
    uwb_symmetry_m: float = opt(0.3, POSITIVE)  # i->j and j->i ranges (medians) may differ by this much
    # the link as heard while listening (preflight/link_checks.py): position messages lost
    link_loss_warn: float = opt(0.02, PROBABILITY)  # above: warn
    link_loss_max: float = opt(0.10, PROBABILITY)  # above: fail
    radio_baud: int = opt(0, at_least(0))  # the vehicles' telemetry radio's serial rate; 0: none declared
    radio_shared: bool = opt(False)  # one radio carries every vehicle (a multipoint SiK network, a relay)
