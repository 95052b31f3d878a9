"""The two tracking laws on real PX4: ``docs/results.md``, between its px4-tracking markers.

    python -m bench.px4_tracking [--scenarios line,circle,broken] [--duration 60] [--px4 DIR] [--out docs]

For each scenario, as a PX4 user would: ``fleetctl sitl -n 4 --uwb --scenario S --seed 1`` boots
four PX4 v1.15.4 SITL (SIH) vehicles with an emulated UWB tag moving as the simulator's body does
(in a private network namespace when this runs as root), ``fleetctl params apply`` sets the
failsafe profile, then

    fleetctl track -c F --yes --duration 60 --log <log>

flies it with ``[track] law = "thesis"``, lands, and flies it again with ``law = "feedforward"``.
Each flight meets the same tag amid the fleet (the tag restarts at the landed fleet's centre,
``fleetctl/sitl/uwb.py``). The errors come from the tag's true path (``tag.jsonl``, judged by
``fleetctl/analysis/body_path.py``) against PX4's own positions: steady mean (the last 10 s), RMS and
max after the first 30 s, as in the simulator's table. One seed: each flight takes about 90 s and
each boot about a minute, so about 12 minutes for three scenarios on 2 cores.
"""

from __future__ import annotations

import argparse
import math
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from bench.procs import python_module
from bench.px4_sitl import SitlFleet, sitl_fleet
from bench.tracking_laws import AFTER_S, LAWS, ROOT, STEADY_S, Errors, errors_of, publish
from fleetctl.analysis.arrays import flight_arrays
from fleetctl.analysis.body_path import read_body_path
from fleetctl.analysis.response import velocity_response
from fleetctl.analysis.target_estimates import localization_error_m, target_track
from fleetctl.flightlog import read_flight_log
from fleetctl.sitl.launcher import SitlError, find_px4_build

BEGIN, END = "<!-- px4-tracking:begin -->", "<!-- px4-tracking:end -->"
SCENARIOS = ("line", "circle", "broken")
NOT_ARMABLE = "not armable"  # EKF2's checks flap for a moment after a landing (tests/px4): fly again once


@dataclass(frozen=True)
class Px4Errors:
    errors: Errors  # as the simulator's table has them, against the tag's path
    estimate_mean_m: float  # the logged target estimate to the tag, after 30 s
    tau_s: float  # the vehicles' velocity response (fleetctl report's first-order fit), median


def fly_track(fleet: SitlFleet, law: str, duration_s: float, directory: Path) -> Px4Errors:
    config = directory / f"{law}.toml"
    config.write_text(fleet.config.read_text() + f'\n[track]\nlaw = "{law}"\n')
    log = directory / f"{law}.jsonl"
    argv = [
        *fleet.inside,
        *python_module(
            "fleetctl", "track", "-c", str(config), "--yes", "--duration", f"{duration_s:g}", "--log", str(log)
        ),
    ]
    for attempt in (1, 2):
        log.unlink(missing_ok=True)
        done = subprocess.run(argv, capture_output=True, text=True, timeout=duration_s + 240)
        if done.returncode == 0:
            break
        if attempt == 2 or NOT_ARMABLE not in done.stderr:
            raise RuntimeError(f"fleetctl track ({law}) exited {done.returncode}: {done.stderr[-2000:]}")
        time.sleep(10.0)
    tag = read_body_path(fleet.workdir / "tag.jsonl")
    flight = read_flight_log(log)
    arr = flight_arrays(flight, body=tag)
    after = arr.t_s - arr.t_s[0] >= AFTER_S
    response, track = velocity_response(flight), target_track(flight)
    return Px4Errors(
        errors=errors_of(flight, arr),
        estimate_mean_m=float(np.nanmean(localization_error_m(arr, track)[after])) if track is not None else math.nan,
        tau_s=float(np.nanmedian(response.tau_s)) if response is not None else math.nan,
    )


def section(rows: list[str], duration_s: float) -> str:
    return f"""{BEGIN}
## The two tracking laws on real PX4

Regenerate with `python -m bench.px4_tracking`. Four PX4 v1.15.4 SITL (SIH) vehicles booted by
`fleetctl sitl -n 4 --uwb --scenario S --seed 1`, `fleetctl params apply`, then `fleetctl track
--duration {duration_s:g}` with `[track] law = "thesis"`, and again with `law = "feedforward"`; each
flight meets the same tag amid the fleet. Errors from the tag's true path (`fleetctl sitl`'s
`tag.jsonl`) against PX4's own positions, horizontal: steady mean (the last {STEADY_S:g} s), RMS and
max after the first {AFTER_S:g} s of the mission; "estimate" = the logged target estimate to the tag
(mean after {AFTER_S:g} s); tau = the vehicles' velocity response (`fleetctl report`'s fit, median of
the four; the simulator's `velocity_tau_s` is 0.3 s).

| scenario | law | steady mean m | RMS 30 s+ m | max 30 s+ m | estimate m | ff acted % | tau s |
|---|---|---:|---:|---:|---:|---:|---:|
{chr(10).join(rows)}
{END}"""


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scenarios", default=",".join(SCENARIOS))
    parser.add_argument("--duration", type=float, default=60.0, help="mission seconds per flight")
    parser.add_argument("--px4", type=Path, default=None, help="PX4 SITL build (default: as fleetctl sitl finds it)")
    parser.add_argument("--out", type=Path, default=ROOT / "docs", help="updates OUT/results.md")
    args = parser.parse_args(argv)
    if not args.duration > AFTER_S + STEADY_S:
        parser.error(f"--duration {args.duration:g}: the errors are taken after the first {AFTER_S:g} s")
    try:
        px4 = find_px4_build(args.px4)
    except SitlError as exc:
        print(f"bench.px4_tracking: {exc}", file=sys.stderr)
        return 2
    started = time.perf_counter()
    rows = []
    for scenario in args.scenarios.split(","):
        rows += scenario_rows(scenario, px4, args.duration)
    publish(section(rows, args.duration), args.out, started)
    return 0


def scenario_rows(scenario: str, px4: Path, duration_s: float) -> list[str]:
    """Both laws on one boot; a boot whose flight fails (a SIH stall under load) is tried once more
    from a fresh boot, and a second failure is a row that says why."""
    for attempt in (1, 2):
        rows = []
        try:
            with (
                tempfile.TemporaryDirectory() as tmp,
                sitl_fleet(Path(tmp), px4, "--uwb", "--scenario", scenario, "--seed", "1") as fleet,
            ):
                for law in LAWS:
                    f = fly_track(fleet, law, duration_s, Path(tmp))
                    e = f.errors
                    rows.append(
                        f"| {scenario} | {law} | {e.steady_mean_m:.3f} | {e.rms_after_m:.3f} | {e.max_after_m:.3f} "
                        f"| {f.estimate_mean_m:.3f} | {e.feedforward_pct:.1f} | {f.tau_s:.2f} |"
                    )
                    print(rows[-1], file=sys.stderr, flush=True)
            return rows
        except RuntimeError as exc:
            why = str(exc).strip().splitlines()[-1]
            print(f"bench.px4_tracking: {scenario}, boot {attempt}: {why}", file=sys.stderr, flush=True)
    return [f"| {scenario} | - | failed twice: {why} | | | | | |"]


if __name__ == "__main__":
    raise SystemExit(main())
