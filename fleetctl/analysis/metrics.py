"""Numbers that say how a flight went, computed from its flight log.

Positions come from the simulator's ``truth`` when the log has it, else from the vehicles' GNSS
fixes in the local frame of the log's origin. "Steady state" is the last ``window_s`` seconds of
the mission phase. The end-of-flight summary, ``fleetctl report`` and the tests use these.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from fleetctl.control.swarm import equilibrium_polygon_distances
from fleetctl.control.yaw import desired_heading_deg, wrap_deg
from fleetctl.estimation.localization import LocalizerParams, LocalizerState, estimate_target
from fleetctl.flightlog import FlightLog
from fleetctl.geo import LocalFrame

__all__ = [
    "FlightArrays",
    "FlightSummary",
    "TargetTrack",
    "flight_arrays",
    "localization_error_m",
    "localizer_params",
    "log_frame",
    "missed_ticks",
    "replay_target_estimates",
    "summarize",
    "target_track",
]


@dataclass(frozen=True)
class FlightArrays:
    """The mission-phase ticks of a flight log as arrays."""

    t_s: NDArray[np.float64]  # T, seconds since the log started
    pos_ned_m: NDArray[np.float64]  # T x N x 3
    target_ned_m: NDArray[np.float64] | None  # T x 3, truth only
    heading_deg: NDArray[np.float64]  # T x N
    track_ne_m_s: NDArray[np.float64]  # T x 2 (zeros when the mode has no tracking)
    late_ms: NDArray[np.float64]
    compute_ms: NDArray[np.float64]
    from_truth: bool
    # what the vehicles measured (never the truth): what the laws and the localization see
    gnss_ne_m: NDArray[np.float64] | None = None  # T x N x 2, GNSS fixes in the origin's local frame
    height_m: NDArray[np.float64] | None = None  # T x N, the logged laser height (NaN: none)
    target_range_m: NDArray[np.float64] | None = None  # T x N, UWB range to the body's tag (NaN: stale)
    active: NDArray[np.bool_] | None = None  # T x N, vehicles in the formation
    estimate_ne_m: NDArray[np.float64] | None = None  # T x 2, the logged target_estimate (NaN: null); None: never
    estimate_sigma_m: NDArray[np.float64] | None = None  # T


def flight_arrays(log: FlightLog, phase: str | None = "mission") -> FlightArrays:
    """Arrays of the ticks of one phase (``None``: every tick)."""
    ticks = [t for t in log.ticks if phase is None or t.get("phase", "mission") == phase]
    if not ticks:
        raise ValueError(f"{log.path}: no ticks in the {phase or 'any'} phase")
    from_truth = all("truth" in t for t in ticks)
    if from_truth:
        pos = np.array([[[v["n"], v["e"], v["d"]] for v in t["truth"]["vehicles"]] for t in ticks], float)
        target = None
        if all(t["truth"].get("target") for t in ticks):
            target = np.array([[t["truth"]["target"][k] for k in "ned"] for t in ticks], float)
    frame = log_frame(log)
    lat = np.array([[_f(v["lat"]) for v in t["vehicles"]] for t in ticks])
    lon = np.array([[_f(v["lon"]) for v in t["vehicles"]] for t in ticks])
    gnss = frame.to_ned(lat, lon)
    if not from_truth:
        alt = np.array([[_f(v["alt"]) for v in t["vehicles"]] for t in ticks])
        pos = gnss.copy()
        pos[..., 2] = -alt
        target = None
    est_ne, est_sigma = _logged_estimates(ticks, frame)
    track = np.array(
        [[_f((t.get("track") or {}).get("vn", 0.0)), _f((t.get("track") or {}).get("ve", 0.0))] for t in ticks]
    )
    return FlightArrays(
        t_s=np.array([t["t"] for t in ticks], float),
        pos_ned_m=pos,
        target_ned_m=target,
        heading_deg=np.array([[_f(v["heading"]) for v in t["vehicles"]] for t in ticks]),
        track_ne_m_s=track,
        late_ms=np.array([t["loop"]["late_ms"] for t in log.ticks], float),
        compute_ms=np.array([t["loop"]["compute_ms"] for t in log.ticks], float),
        from_truth=from_truth,
        gnss_ne_m=gnss[..., :2],
        height_m=np.array([[_f(v.get("laser")) for v in t["vehicles"]] for t in ticks]),
        target_range_m=np.array(
            [[_f(r) for r in (t.get("uwb") or {}).get("target") or [None] * len(t["vehicles"])] for t in ticks]
        ),
        active=np.array([t.get("active") or [True] * len(t["vehicles"]) for t in ticks], bool),
        estimate_ne_m=est_ne,
        estimate_sigma_m=est_sigma,
    )


def log_frame(log: FlightLog) -> LocalFrame:
    """The local frame of the log's origin (or, without one, of the first tick's mean GNSS fix)."""
    origin = log.header.get("origin") or {}
    lat0, lon0 = _f(origin.get("lat")), _f(origin.get("lon"))
    if not (math.isfinite(lat0) and math.isfinite(lon0)):
        for t in log.ticks:
            lat = np.array([_f(v["lat"]) for v in t["vehicles"]])
            lon = np.array([_f(v["lon"]) for v in t["vehicles"]])
            if np.isfinite(lat).any() and np.isfinite(lon).any():
                lat0, lon0 = float(np.nanmean(lat)), float(np.nanmean(lon))
                break
        else:
            raise ValueError(f"{log.path}: no origin and no GNSS fix in the log")
    return LocalFrame(lat0, lon0)


def _logged_estimates(
    ticks: list[dict[str, Any]], frame: LocalFrame
) -> tuple[NDArray[np.float64] | None, NDArray[np.float64] | None]:
    est = [t.get("target_estimate") for t in ticks]
    if not any(est):
        return None, None
    lat = np.array([_f(e.get("lat")) if e else math.nan for e in est])
    lon = np.array([_f(e.get("lon")) if e else math.nan for e in est])
    sigma = np.array([_f(e.get("sigma_m")) if e else math.nan for e in est])
    return frame.to_ned(lat, lon)[:, :2], sigma


@dataclass(frozen=True)
class TargetTrack:
    """The body's estimated track, one row per tick of a :class:`FlightArrays` (NaN: no estimate)."""

    t_s: NDArray[np.float64]
    ne_m: NDArray[np.float64]  # T x 2, local frame of the log's origin
    vel_ne_m_s: NDArray[np.float64]  # T x 2 (NaN when read from a log without velocities)
    sigma_m: NDArray[np.float64]  # T, 1-sigma position uncertainty
    source: str  # "log": the flight logged it; "offline": computed from the log's ranges now


def replay_target_estimates(arr: FlightArrays, params: LocalizerParams) -> TargetTrack:
    """Run the localization over the logged GNSS, laser heights and target ranges, tick by tick,
    as the mission loop does (``arr`` should hold every tick, from the first)."""
    assert arr.gnss_ne_m is not None and arr.height_m is not None and arr.target_range_m is not None
    t_count = len(arr.t_s)
    ne, vel, sigma = np.full((t_count, 2), np.nan), np.full((t_count, 2), np.nan), np.full(t_count, np.nan)
    active = arr.active if arr.active is not None else np.ones(arr.target_range_m.shape, bool)
    state = LocalizerState()
    for k in range(t_count):
        ranges = np.where(active[k], arr.target_range_m[k], np.nan)
        est, state = estimate_target(state, arr.gnss_ne_m[k], arr.height_m[k], ranges, float(arr.t_s[k]), params)
        if est is not None:
            ne[k] = est.north_m, est.east_m
            vel[k] = est.vn_m_s, est.ve_m_s
            sigma[k] = est.sigma_m
    return TargetTrack(arr.t_s, ne, vel, sigma, "offline")


def localizer_params(log: FlightLog) -> LocalizerParams:
    cfg = log.header.get("config") or {}
    return LocalizerParams(
        target_altitude_m=float((cfg.get("target") or {}).get("altitude_m", 0.0)),
        min_ranges=max(3, int((cfg.get("track") or {}).get("min_vehicles", 3))),
    )


def target_track(log: FlightLog, phase: str | None = "mission", offline: bool = True) -> TargetTrack | None:
    """The body's estimated track over one phase's ticks: the logged ``target_estimate`` if the log
    has any, else (``offline``) replayed from the log's ranges; ``None`` without either."""
    whole = flight_arrays(log, phase=None)
    keep = np.array([phase is None or t.get("phase", "mission") == phase for t in log.ticks])
    if whole.estimate_ne_m is not None and whole.estimate_sigma_m is not None:
        logged = [t.get("target_estimate") or {} for t in log.ticks]
        vel = np.array([[_f(e.get("vn")), _f(e.get("ve"))] for e in logged]).reshape(-1, 2)
        track = TargetTrack(whole.t_s, whole.estimate_ne_m, vel, whole.estimate_sigma_m, "log")
    elif offline and whole.target_range_m is not None and np.isfinite(whole.target_range_m).any():
        track = replay_target_estimates(whole, localizer_params(log))
    else:
        return None
    return TargetTrack(track.t_s[keep], track.ne_m[keep], track.vel_ne_m_s[keep], track.sigma_m[keep], track.source)


def localization_error_m(arr: FlightArrays, track: TargetTrack) -> NDArray[np.float64]:
    """Horizontal distance estimate -> true body, per tick (NaN without an estimate or a truth)."""
    if arr.target_ned_m is None:
        return np.full(len(arr.t_s), np.nan)
    return np.linalg.norm(track.ne_m - arr.target_ned_m[:, :2], axis=1)


def missed_ticks(log: FlightLog) -> int:
    """Ticks the loop skipped to keep its schedule, from the gaps between logged tick times."""
    rate = float(((log.header.get("config") or {}).get("mission") or {}).get("rate_hz", 20.0))
    t = np.array([tick["t"] for tick in log.ticks], float)
    if len(t) < 2:
        return 0
    steps = np.rint(np.diff(t) * rate).astype(int)
    return int(np.sum(np.maximum(steps - 1, 0)))


def _f(x: Any) -> float:
    return math.nan if x is None else float(x)


@dataclass(frozen=True)
class FlightSummary:
    mission_s: float
    expected_distances_m: NDArray[np.float64]  # sorted pair distances of the equilibrium polygon
    distance_error_mean_m: float  # steady state: mean |sorted pair distance - expected|
    distance_error_max_m: float
    side_range_m: tuple[float, float]  # steady state: min and max of the N shortest pairs
    min_separation_m: float  # whole flight, horizontal
    min_separation_t_s: float
    altitude_error_max_m: float  # steady state, |h - h_des|
    tracking_error_mean_m: float  # steady state, centre to body (truth); NaN without a body
    tracking_error_max_after_m: float  # after the settling time
    tracking_error_final_m: float
    heading_error_mean_deg: float  # steady state, against the tracking velocity, when above v_th
    late_ms_p50: float
    late_ms_p99: float
    late_ms_max: float
    compute_ms_p99: float
    # added for fleetctl report; defaults keep older constructions valid
    tracking_error_rms_m: float = math.nan  # steady state
    altitude_error_mean_m: float = math.nan  # steady state
    heading_error_max_deg: float = math.nan  # steady state, when above v_th
    missed_ticks: int = 0
    localization_source: str = ""  # "log", "offline" or "" (no estimate or no truth)
    localization_error_mean_m: float = math.nan  # after localization_settle_s of the mission, vs the truth
    localization_error_p95_m: float = math.nan
    localization_error_max_m: float = math.nan
    localization_within_05_pct: float = math.nan  # ticks with an estimate within 0.5 m of the truth, %

    def as_rows(self) -> list[tuple[str, str]]:
        """(metric, value) rows for the end-of-flight table."""
        exp = self.expected_distances_m
        rows = [
            ("mission time", f"{self.mission_s:.1f} s"),
            ("equilibrium side / diagonal", f"{exp[0]:.3f} m / {exp[-1]:.3f} m" if len(exp) else "-"),
            (
                "pair distance error (steady)",
                f"mean {self.distance_error_mean_m:.3f} m, worst {self.distance_error_max_m:.3f} m",
            ),
            ("sides (steady)", f"{self.side_range_m[0]:.3f} .. {self.side_range_m[1]:.3f} m"),
            ("min separation", f"{self.min_separation_m:.2f} m at t={self.min_separation_t_s:.1f} s"),
            ("altitude error (steady, max)", f"{self.altitude_error_max_m:.3f} m"),
        ]
        if math.isfinite(self.tracking_error_mean_m):
            rows += [
                ("tracking error (steady, mean)", f"{self.tracking_error_mean_m:.3f} m"),
                ("tracking error (max after settling)", _m(self.tracking_error_max_after_m)),
                ("tracking error (final)", f"{self.tracking_error_final_m:.3f} m"),
            ]
        if math.isfinite(self.heading_error_mean_deg):
            rows.append(("heading error (steady, mean)", f"{self.heading_error_mean_deg:.1f} deg"))
        if self.localization_source:
            rows.append(
                (
                    "target localization error",
                    f"mean {self.localization_error_mean_m:.3f} m, p95 {self.localization_error_p95_m:.3f} m, "
                    f"max {self.localization_error_max_m:.3f} m; {self.localization_within_05_pct:.1f} % within 0.5 m",
                )
            )
        rows.append(
            (
                "loop late p50 / p99 / max",
                f"{self.late_ms_p50:.2f} / {self.late_ms_p99:.2f} / {self.late_ms_max:.2f} ms",
            )
        )
        rows.append(("compute p99", f"{self.compute_ms_p99:.2f} ms"))
        return rows


def _m(x: float) -> str:
    return f"{x:.3f} m" if math.isfinite(x) else "-"


def summarize(
    log: FlightLog,
    window_s: float = 10.0,
    settle_s: float = 15.0,
    localization_settle_s: float = 20.0,
    offline_localization: bool = False,
) -> FlightSummary:
    """The flight's numbers. Localization error: from the logged ``target_estimate``, or with
    ``offline_localization`` replayed from the log's ranges when it has none (needs the truth)."""
    arr = flight_arrays(log)
    cfg = log.header["config"]
    sw, yaw = cfg["swarm"], cfg["yaw"]
    n = arr.pos_ned_m.shape[1]
    expected = equilibrium_polygon_distances(n, sw["a"], sw["b"], sw["c"])
    t = arr.t_s
    steady = t >= t[-1] - window_s
    i, j = np.triu_indices(n, 1)
    pair = np.linalg.norm(arr.pos_ned_m[:, i, :2] - arr.pos_ned_m[:, j, :2], axis=-1)
    err = np.abs(np.sort(pair, axis=1) - expected) if n > 1 else np.zeros((len(t), 0))
    sides = np.sort(pair, axis=1)[:, :n] if n > 1 else np.zeros((len(t), 0))
    whole = flight_arrays(log, phase=None)
    whole_pair = np.linalg.norm(whole.pos_ned_m[:, i, :2] - whole.pos_ned_m[:, j, :2], axis=-1)
    sep = whole_pair.min(axis=1) if n > 1 else np.full(len(whole.t_s), math.inf)
    k = int(np.argmin(sep))
    height = -arr.pos_ned_m[:, :, 2]

    track_mean = track_max = track_final = track_rms = math.nan
    if arr.target_ned_m is not None:
        centre = arr.pos_ned_m[:, :, :2].mean(axis=1)
        track_err = np.linalg.norm(centre - arr.target_ned_m[:, :2], axis=1)
        after = t - t[0] >= settle_s
        track_mean = float(track_err[steady].mean())
        track_rms = float(np.sqrt(np.mean(track_err[steady] ** 2)))
        track_max = float(track_err[after].max()) if after.any() else math.nan
        track_final = float(track_err[-1])

    loc: dict[str, Any] = {}
    target = target_track(log, offline=offline_localization) if arr.target_ned_m is not None else None
    late = t - t[0] >= localization_settle_s
    if target is not None and late.any():
        loc_err = localization_error_m(arr, target)[late]
        seen = loc_err[np.isfinite(loc_err)]
        if seen.size:
            loc = {
                "localization_source": target.source,
                "localization_error_mean_m": float(seen.mean()),
                "localization_error_p95_m": float(np.percentile(seen, 95)),
                "localization_error_max_m": float(seen.max()),
                "localization_within_05_pct": 100.0 * float(np.mean(np.nan_to_num(loc_err, nan=np.inf) <= 0.5)),
            }

    speed = np.linalg.norm(arr.track_ne_m_s, axis=1)
    turning = steady & (speed >= yaw["v_th"])
    heading_mean = heading_max = math.nan
    if turning.any():
        desired = np.array([desired_heading_deg(v) for v in arr.track_ne_m_s[turning]])
        heading_err = np.abs(wrap_deg(arr.heading_deg[turning] - desired[:, None]))
        heading_mean = float(heading_err.mean())
        heading_max = float(heading_err.max())

    return FlightSummary(
        mission_s=float(t[-1] - t[0]),
        expected_distances_m=expected,
        distance_error_mean_m=float(err[steady].mean()) if err.size else 0.0,
        distance_error_max_m=float(err[steady].max()) if err.size else 0.0,
        side_range_m=(float(sides[steady].min()), float(sides[steady].max())) if sides.size else (0.0, 0.0),
        min_separation_m=float(sep[k]),
        min_separation_t_s=float(whole.t_s[k]),
        altitude_error_max_m=float(np.abs(height[steady] - sw["h_des"]).max()),
        tracking_error_mean_m=track_mean,
        tracking_error_max_after_m=track_max,
        tracking_error_final_m=track_final,
        heading_error_mean_deg=heading_mean,
        late_ms_p50=float(np.percentile(arr.late_ms, 50)),
        late_ms_p99=float(np.percentile(arr.late_ms, 99)),
        late_ms_max=float(arr.late_ms.max()),
        compute_ms_p99=float(np.percentile(arr.compute_ms, 99)),
        tracking_error_rms_m=track_rms,
        altitude_error_mean_m=float(np.abs(height[steady] - sw["h_des"]).mean()),
        heading_error_max_deg=heading_max,
        missed_ticks=missed_ticks(log),
        **loc,
    )
