"""In-flight failsafes: what is wrong this tick, and what fleetctl does about it.

:class:`FailsafeMonitor` looks at one tick's telemetry and fleet state and returns the
:class:`Failsafe` decisions to carry out; each condition fires once (it is latched per vehicle or
pair), so the log gets one event per incident, not one per tick. ``mission.py`` carries the
actions out. The rules (``[safety]`` in the fleet file):

=================  ================================================  ==========================
condition          vehicle                                           the fleet
=================  ================================================  ==========================
link lost          leaves the formation (no more setpoints)          ``on_link_loss``: continue,
                                                                     hold (default) or land
mode changed       released: a pilot or PX4 took it (no setpoints)   the others hold
low battery        lands, leaves the formation                       ``on_low_battery``: land
                                                                     (the rest re-form) or
                                                                     land_all
closer than        repulsive override (control/separation.py), and   -
min_separation     a warning
closer than        -                                                 hold
separation_floor
GNSS and UWB       a warning                                         -
disagree
geofence           -                                                 hold, then ``on_geofence``
target lost        -                                                 after ``target_lost_timeout_s``
                                                                     ``on_sensor_loss``
=================  ================================================  ==========================
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from fleetctl.config import SafetyConfig
from fleetctl.control.geometry import pair_indices
from fleetctl.vehicle import FlightMode, Telemetry

__all__ = ["Failsafe", "FailsafeMonitor"]

OFFBOARD_GRACE_S = 3.0  # from the climb's start, a vehicle not yet reported in Offboard is not "left"


@dataclass(frozen=True, slots=True)
class Failsafe:
    """One decision. ``vehicle`` is an index or None; ``release`` takes it out of the formation;
    ``vehicle_action`` is "land" or "" for that vehicle; ``fleet_action`` is "hold", "land" or ""."""

    kind: str
    text: str
    level: str = "error"
    vehicle: int | None = None
    release: bool = False
    vehicle_action: str = ""
    fleet_action: str = ""


@dataclass
class FailsafeMonitor:
    safety: SafetyConfig
    ids: list[str]  # vehicle ids in formation order: every message names vehicles by id
    _latched: set[tuple[str, int, int]] = field(default_factory=set)
    _target_ok_s: float = math.nan
    _seen_offboard: set[int] = field(default_factory=set)
    _first_check_s: float = math.nan

    def _once(self, kind: str, i: int = -1, j: int = -1) -> bool:
        key = (kind, i, j)
        if key in self._latched:
            return False
        self._latched.add(key)
        return True

    def check(
        self,
        now_s: float,
        telemetry: list[Telemetry],
        linked: NDArray[np.bool_],
        released: NDArray[np.bool_],
        horizontal_from_start_m: NDArray[np.float64],
        height_m: NDArray[np.float64],
        gnss_distance_m: NDArray[np.float64],
        uwb_distance_m: NDArray[np.float64],
        target_ranges_ok: bool | None,
    ) -> list[Failsafe]:
        """Decisions for this tick of the climb or the mission (in both the separation guard pushes
        close pairs apart); ``target_ranges_ok`` is None when not tracking. A released vehicle stays under the battery,
        separation and fence checks while its link is up; one in a pilot's mode only gets warnings."""
        s = self.safety
        out: list[Failsafe] = []
        self._first_check_s = now_s if math.isnan(self._first_check_s) else self._first_check_s
        self._seen_offboard.update(i for i, t in enumerate(telemetry) if t.mode is FlightMode.OFFBOARD)
        for i, t in enumerate(telemetry):
            if released[i]:
                if linked[i]:
                    out += self._released_battery(i, t)
                continue
            if not linked[i]:
                if self._once("link", i):
                    act = "" if s.on_link_loss == "continue" else s.on_link_loss
                    out.append(
                        Failsafe(
                            "link_lost",
                            f"link lost (no telemetry for {s.link_timeout_s:g} s): "
                            f"left the formation; fleet: {s.on_link_loss}",
                            vehicle=i,
                            release=True,
                            fleet_action=act,
                        )
                    )
            elif t.mode is not FlightMode.OFFBOARD and self._left_offboard(i, now_s):
                if self._once("mode", i):
                    out.append(
                        Failsafe(
                            "mode_change",
                            f"left offboard (now {t.mode}): released, the others hold",
                            vehicle=i,
                            release=True,
                            fleet_action="hold",
                        )
                    )
            elif math.isfinite(t.battery_pct) and t.battery_pct < s.min_battery_pct:
                if self._once("battery", i):
                    fleet = "land" if s.on_low_battery == "land_all" else ""
                    out.append(
                        Failsafe(
                            "low_battery",
                            f"battery {t.battery_pct:.0f} % below {s.min_battery_pct:g} %: "
                            f"landing it; fleet: {'land' if fleet else 're-form without it'}",
                            vehicle=i,
                            release=True,
                            vehicle_action="land",
                            fleet_action=fleet,
                        )
                    )
        out += self._separation(linked, gnss_distance_m, uwb_distance_m)
        outside = linked & ((horizontal_from_start_m > s.geofence_radius_m) | (height_m > s.max_altitude_m))
        for index in np.flatnonzero(outside):
            i = int(index)
            if self._once("fence", i):
                away, high = horizontal_from_start_m[i], height_m[i]
                where = f"outside the geofence ({away:.0f} m from the start, {high:.1f} m high)"
                if telemetry[i].mode is FlightMode.MANUAL:
                    out.append(
                        Failsafe(
                            "geofence",
                            f"{where}, in a pilot's mode: the pilot must bring it back",
                            level="warning",
                            vehicle=i,
                        )
                    )
                else:
                    out.append(
                        Failsafe(
                            "geofence",
                            f"{where}: every vehicle holds; then {s.on_geofence}",
                            vehicle=i,
                            fleet_action=s.on_geofence,
                        )
                    )
        if target_ranges_ok is not None:
            out += self._target(now_s, target_ranges_ok)
        return out

    def _left_offboard(self, i: int, now_s: float) -> bool:
        """Seen in Offboard before, or not yet after the grace for the mode's telemetry to
        catch up with the switch (MAVSDK reports the mode from the next HEARTBEAT)."""
        return i in self._seen_offboard or now_s - self._first_check_s > OFFBOARD_GRACE_S

    def _released_battery(self, i: int, t: Telemetry) -> list[Failsafe]:
        s = self.safety
        if not (math.isfinite(t.battery_pct) and t.battery_pct < s.min_battery_pct and self._once("battery", i)):
            return []
        low = f"battery {t.battery_pct:.0f} % below {s.min_battery_pct:g} %"
        if t.mode is FlightMode.MANUAL:
            return [Failsafe("low_battery", f"{low}, in a pilot's mode: the pilot must land it", "warning", i)]
        return [Failsafe("low_battery", f"{low}: landing it", vehicle=i, vehicle_action="land")]

    def _separation(
        self, active: NDArray[np.bool_], gnss: NDArray[np.float64], uwb: NDArray[np.float64]
    ) -> list[Failsafe]:
        s = self.safety
        out = []
        guarded = np.fmin(gnss, uwb)
        relaxed = [k for k in self._latched if k[0] == "close" and active[k[1]] and active[k[2]]
                   and guarded[k[1], k[2]] >= s.min_separation_m * 1.5]
        self._latched.difference_update(relaxed)
        # N (N - 1) / 2 pairs (2016 at N = 64): only the ones close or in disagreement, one by one
        i_idx, j_idx = pair_indices(len(self.ids))
        with np.errstate(invalid="ignore"):
            near = guarded[i_idx, j_idx] < max(s.separation_floor_m, s.min_separation_m)
            apart = np.abs(gnss - uwb)[i_idx, j_idx] > s.uwb_gnss_margin_m  # False where UWB is NaN
        for k in np.flatnonzero(active[i_idx] & active[j_idx] & (near | apart)):
            i, j = int(i_idx[k]), int(j_idx[k])
            d = guarded[i, j]
            pair = f"{self.ids[i]} and {self.ids[j]}"
            if d < s.separation_floor_m and self._once("floor", i, j):
                out.append(
                    Failsafe(
                        "separation_floor",
                        f"{pair} are {d:.2f} m apart, below the floor "
                        f"of {s.separation_floor_m:g} m: every vehicle holds",
                        fleet_action="hold",
                    )
                )
            elif d < s.min_separation_m and self._once("close", i, j):
                out.append(
                    Failsafe(
                        "separation",
                        f"{pair} are {d:.2f} m apart (min {s.min_separation_m:g} m): pushing them apart",
                        level="warning",
                    )
                )
            if math.isfinite(uwb[i, j]) and abs(gnss[i, j] - uwb[i, j]) > s.uwb_gnss_margin_m:
                if self._once("disagree", i, j):
                    out.append(
                        Failsafe(
                            "sensor_disagreement",
                            f"{pair}: GNSS says {gnss[i, j]:.2f} m, "
                            f"UWB {uwb[i, j]:.2f} m (margin {s.uwb_gnss_margin_m:g} m); the guard uses "
                            "the smaller",
                            level="warning",
                        )
                    )
        return out

    def _target(self, now_s: float, ok: bool) -> list[Failsafe]:
        s = self.safety
        if ok or math.isnan(self._target_ok_s):
            self._target_ok_s = now_s if ok or math.isnan(self._target_ok_s) else self._target_ok_s
            if ok:
                self._latched.discard(("target", -1, -1))
            return []
        if now_s - self._target_ok_s >= s.target_lost_timeout_s and self._once("target"):
            return [
                Failsafe(
                    "target_lost",
                    f"no fresh target ranges for {s.target_lost_timeout_s:g} s: fleet: {s.on_sensor_loss}",
                    fleet_action=s.on_sensor_loss,
                )
            ]
        return []
