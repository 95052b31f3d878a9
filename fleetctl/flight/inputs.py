"""One tick's inputs: every vehicle's telemetry and the sensor frame, turned into the
:class:`~fleetctl.control.step.FleetState` the laws see.

Heights come from each vehicle's laser (its serial TeraRanger, or PX4's DISTANCE_SENSOR where the
fleet file says ``laser = "mavlink"``), held against PX4's relative altitude (``height_check.py``),
and fall back to that altitude where the laser has no fresh valid reading or is distrusted. UWB
ranges pass the outlier gate (``estimation/ranging.py``), pairs are fused from both directions,
a module that GNSS shows to lie is left out (``uwb_check.py``), and a vehicle takes part in the
laws while it is linked, has a position, and has not been released.

Link and position are two things. A vehicle is linked while its messages come: a position within
``link_timeout_s``, or a HEARTBEAT (PX4 sends one a second) within :func:`heartbeat_timeout_s`
(1.5 s by default). Its position is fresh while a valid one came within ``link_timeout_s``;
a position gone stale while heartbeats still come is "no position" (GNSS lost), not a lost link.

In track mode, once the log's origin is known, the body's estimate (``estimation/localization.py``)
is made here, once a tick, before the laws: the feed-forward tracker uses it and the recorder logs
the same estimate.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, replace

import numpy as np
from numpy.typing import NDArray

from fleetctl.config import FleetConfig
from fleetctl.control.finite import nan_to_zero
from fleetctl.control.geometry import gnss_distance_matrix_m, horizontal_distance_m
from fleetctl.control.step import BodyEstimate, FleetState
from fleetctl.estimation.localization import LocalizerParams, LocalizerState, TargetEstimate, estimate_target
from fleetctl.estimation.multilateration import load_gate_limits
from fleetctl.estimation.ranging import RangeGate, fused_pair_ranges
from fleetctl.flight.height_check import HeightCrossCheck, Heights, VerticalMotion
from fleetctl.flight.uwb_check import GATED_IN_A_ROW, PairRanges, UwbCrossCheck, UwbDistrust
from fleetctl.geo import LocalFrame
from fleetctl.sensors.base import SensorSource
from fleetctl.vehicle import Telemetry, Vehicle

__all__ = ["HEARTBEAT_PERIOD_S", "FleetInputs", "TickInputs", "heartbeat_timeout_s", "is_linked", "mean_position_deg"]

HEARTBEAT_PERIOD_S = 1.0  # PX4's HEARTBEAT rate on every MAVLink link (mavlink_main.cpp: 1 Hz)


def heartbeat_timeout_s(link_timeout_s: float) -> float:
    """No heartbeat this long: the link is lost. Half a period more than a heartbeat's interval,
    so that one late heartbeat is not a loss (on loopback PX4's come within milliseconds of 1 s)."""
    return max(link_timeout_s, HEARTBEAT_PERIOD_S) + 0.5 * HEARTBEAT_PERIOD_S


def is_linked(t: Telemetry, now_s: float, link_timeout_s: float) -> bool:
    """The link lives: a position within ``link_timeout_s``, or a heartbeat within :func:`heartbeat_timeout_s`."""
    return now_s - t.stamp_s <= link_timeout_s or now_s - t.heartbeat_stamp_s <= heartbeat_timeout_s(link_timeout_s)


@dataclass(frozen=True, slots=True)
class TickInputs:
    state: FleetState
    telemetry: list[Telemetry]
    linked: NDArray[np.bool_]  # messages still come (a position, or a heartbeat): see the module's docstring
    positioned: NDArray[np.bool_]  # a valid position fresher than link_timeout_s
    heard_without_position: NDArray[np.bool_]  # a heartbeat came after the last position: the link lives
    heights: Heights  # the laws' height and the worse of the two sources, for the ceiling and the floor
    laser_failed: NDArray[np.bool_]  # no fresh valid laser reading this tick, the laser's fault
    target_estimate: TargetEstimate | None = None  # track: the body's estimate, in origin_frame
    origin_frame: LocalFrame | None = None  # the log's origin, once known
    uwb_distrusted_now: tuple[UwbDistrust, ...] = ()  # modules the check against GNSS distrusted this tick
    # the fused pair ranges with distrusted modules kept: the separation guard reads the smaller of
    # these and GNSS, so a lying GNSS that got a module distrusted still has UWB to be held against
    guard_pair_range_m: NDArray[np.float64] | None = None

    @property
    def guard_distance_m(self) -> NDArray[np.float64]:
        """The separation guard's horizontal UWB distances (eq. 4.4), distrusted modules kept."""
        pairs = self.state.pair_range_m if self.guard_pair_range_m is None else self.guard_pair_range_m
        h = self.state.height_m
        return horizontal_distance_m(pairs, h[:, None], h[None, :])

    @property
    def unresolved(self) -> NDArray[np.bool_]:
        """Linked, without a position, and no heartbeat since it stopped: a frozen link or a lost
        position, not yet told apart (for one heartbeat period at most)."""
        return self.linked & ~self.positioned & ~self.heard_without_position


BURST_REJECTIONS = 2  # a target range stream gated this many times in a row: NLOS, not one stray reading


class FleetInputs:
    """``locate_target``: estimate the body each tick (track), once ``origin_frame`` is set."""

    def __init__(
        self, vehicles: list[Vehicle], sensors: SensorSource, config: FleetConfig, locate_target: bool = False
    ) -> None:
        n = len(vehicles)
        self.vehicles = vehicles
        self.sensors = sensors
        self.safety = config.safety
        self.gate = RangeGate((n, n + 1), gate_m=config.safety.uwb_gate_m)
        self._laser_from_px4 = (
            np.array([v.laser == "mavlink" for v in config.vehicles]) if config.vehicles else np.zeros(n, bool)
        )
        self.heights = HeightCrossCheck(n, config.safety.laser_alt_margin_m)
        self.uwb = UwbCrossCheck(n, config.safety.uwb_gnss_margin_m)
        self.locate_target = locate_target
        self.origin_frame: LocalFrame | None = None  # the log's origin, set once known
        self._loc_params = LocalizerParams.from_config(config)
        self._loc_state = LocalizerState()
        if locate_target:
            load_gate_limits(self._loc_params, n)

    def gather(self, now: float, released: NDArray[np.bool_], commanded_down_m_s: NDArray[np.float64]) -> TickInputs:
        """``commanded_down_m_s``: the vertical velocity fleetctl last sent each vehicle (0: none)."""
        tel = [v.telemetry() for v in self.vehicles]
        sf = self.safety
        frame = self.sensors.frame()
        laser, raw_m, laser_stamp_s = self._laser_heights(tel, frame.laser_m, frame.laser_stamp_s, now)
        fallback = ~np.isfinite(laser)
        position_stamp_s = np.array([t.stamp_s for t in tel])
        heartbeat_stamp_s = np.array([t.heartbeat_stamp_s for t in tel])
        arriving = now - position_stamp_s <= sf.link_timeout_s  # position messages come, valid or not
        positioned = np.array([t.is_valid for t in tel]) & arriving
        linked = np.array([is_linked(t, now, sf.link_timeout_s) for t in tel])
        # the link is heard without a position: invalid positions arrive, or a heartbeat came after the last one
        heard = arriving | (heartbeat_stamp_s > position_stamp_s + 0.5 * HEARTBEAT_PERIOD_S)
        # A PX4 laser goes quiet with the whole link, and that is the link's loss to tell, not the
        # laser's: its reading is stale yet no position came later than the timeout after it either.
        # (Comparing the two stamps, not each one's age with the timeout: the two streams' last
        # messages arrive a period apart, so ages would race.)
        link_quiet = (
            self._laser_from_px4
            & (now - laser_stamp_s > sf.sensor_timeout_s)
            & (position_stamp_s - laser_stamp_s <= sf.sensor_timeout_s)
        )
        motion = VerticalMotion(  # PX4's altitude only while its position comes: a stale one is no second source
            np.where(positioned, [t.alt_rel_m for t in tel], np.nan),
            np.where(positioned, [t.vel_ned_m_s[2] for t in tel], np.nan),
            commanded_down_m_s,
        )
        heights = self.heights.update(now, laser, raw_m, motion)
        self.gate.update(frame.uwb_m, frame.uwb_stamp_s)
        lat = np.array([t.lat_deg for t in tel])
        lon = np.array([t.lon_deg for t in tel])
        gnss_m = gnss_distance_matrix_m(lat, lon)
        all_pairs_m, pairs_m, target_m, uwb_distrusted = self._uwb_ranges(now, gnss_m, heights.laws_m)
        state = FleetState(
            lat_deg=lat,
            lon_deg=lon,
            height_m=nan_to_zero(heights.laws_m),
            heading_deg=np.array([t.heading_deg for t in tel]),
            pair_range_m=pairs_m,
            gnss_distance_m=gnss_m,
            target_range_m=target_m,
            active=linked & positioned & ~released,
        )
        estimate = self._estimate_target(now, state)
        if estimate is not None:
            state = replace(state, target_estimate=self._body_estimate(estimate, state.active))
        return TickInputs(
            state, tel, linked, positioned, heard & ~positioned, heights, fallback & ~link_quiet, estimate,
            self.origin_frame, uwb_distrusted, all_pairs_m,
        )

    def _uwb_ranges(
        self, now: float, gnss_m: NDArray[np.float64], height_m: NDArray[np.float64]
    ) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64], tuple[UwbDistrust, ...]]:
        """The gated, fused pair ranges (all, for the guard; and without the modules the check
        against GNSS distrusts, ``uwb_check.py``, for the laws), the target ranges for the laws, and
        the modules distrusted this tick."""
        n = len(gnss_m)
        fresh = self.gate.fresh(now, self.safety.sensor_timeout_s)
        pairs_m = fused_pair_ranges(fresh[:, :n])
        gated = self.gate.rejections[:, :n] >= GATED_IN_A_ROW
        found = tuple(self.uwb.update(PairRanges(pairs_m, gated | gated.T), gnss_m, nan_to_zero(height_m)))
        out = self.uwb.distrusted
        laws_m = np.where(out[:, None] | out[None, :], np.nan, pairs_m) if out.any() else pairs_m
        return pairs_m, laws_m, np.where(out, np.nan, fresh[:, n]), found

    def _estimate_target(self, now: float, state: FleetState) -> TargetEstimate | None:
        """The body's position and velocity from the UWB ranges of the vehicles taking part."""
        if self.origin_frame is None or not self.locate_target:
            return None
        anchors = self.origin_frame.to_ned(state.lat_deg, state.lon_deg)[:, :2]
        ranges = np.where(state.active, state.target_range_m, np.nan)
        estimate, self._loc_state = estimate_target(
            self._loc_state, anchors, state.height_m, ranges, now, self._loc_params
        )
        return estimate

    def _body_estimate(self, e: TargetEstimate, active: NDArray[np.bool_]) -> BodyEstimate:
        """The estimate as the laws see it (the velocity: the velocity IMM's, for the feed-forward), with the
        signs of non-line-of-sight ranges: a range the fix dropped, a fix the filter gated, a target
        stream the range gate rejected twice in a row."""
        n = len(active)
        burst = bool((self.gate.rejections[:, n][active] >= BURST_REJECTIONS).any())
        gated = e.ranges_used > 0 and not e.fix_accepted
        return BodyEstimate(
            vn_m_s=e.ff_vel_ne_m_s[0],
            ve_m_s=e.ff_vel_ne_m_s[1],
            sigma_m=e.sigma_m,
            ranges_used=e.ranges_used,
            fix_accepted=e.fix_accepted,
            nlos_suspect=bool(e.rejected) or gated or burst,
            an_m_s2=e.ff_accel_ne_m_s2[0],
            ae_m_s2=e.ff_accel_ne_m_s2[1],
            manoeuvre_prob=e.manoeuvre_prob,
            dropped=e.rejected,
        )

    def _laser_heights(
        self, tel: list[Telemetry], laser_m: np.ndarray, stamp_s: np.ndarray, now: float
    ) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
        """Each vehicle's laser height, from its serial reader or PX4's DISTANCE_SENSOR (NaN when
        stale or invalid: the caller falls back), that reading as it came, and its time.

        PX4's comes below the loop's rate (``telemetry_rates.distance_sensor_hz``: 10 Hz at the
        default ``sensor_timeout_s``): its height is carried to this tick by
        the climb since it arrived at the vertical velocity (GLOBAL_POSITION_INT's, 20 Hz). Not by
        the relative altitude's change, whose noise from one message to the next would be added."""
        px4, timeout_s = self._laser_from_px4, self.safety.sensor_timeout_s
        laser_m = np.where(px4, [t.distance_sensor_m for t in tel], laser_m)
        stamp_s = np.where(px4, [t.distance_sensor_stamp_s for t in tel], stamp_s)
        age_s = now - stamp_s
        climb_m = -np.array([t.vel_ned_m_s[2] for t in tel]) * np.clip(age_s, 0.0, timeout_s)
        height_m = np.where(px4, laser_m + climb_m, laser_m)
        return np.where(age_s <= timeout_s, height_m, np.nan), laser_m, stamp_s


def mean_position_deg(telemetry: Sequence[Telemetry]) -> tuple[float, float]:
    """Mean latitude and longitude of the vehicles whose telemetry is valid; NaN if none is."""
    valid = [t for t in telemetry if t.is_valid]
    if not valid:
        return math.nan, math.nan
    return float(np.mean([t.lat_deg for t in valid])), float(np.mean([t.lon_deg for t in valid]))
