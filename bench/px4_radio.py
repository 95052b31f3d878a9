"""fleetctl through a radio: hover flights of four PX4 v1.15.4 SITL (SIH) vehicles through the
simulated radio relay (``fleetctl/sim/radio``), one table row per flight.

    python -m bench radio [--flights 20] [--duration 30] [--cases lossy,baud,bursts] [--write]

One ``fleetctl sitl -n 4 --base-instance 4`` fleet in its own network namespace
(``bench/px4_fleet.py``; instances 4-7, the PX4 tests use 0-3), ``fleetctl params apply`` once on
loopback. Each flight: the relay (``bench/radio_proc.py``) stands on the fleet file's udpin ports
inside the namespace and delivers 10000 ports above them, where the relayed fleet file has
fleetctl listen; then ``fleetctl hover --yes --json --duration D`` with preflight, as a user flies
it. A row says whether the mission started, the square's pair error mean over the last 10 s (the
flight's own summary), whether PX4 reports every vehicle landed and disarmed after the flight, the
exit code, what the radio lost each way, what each link was offered a second in the mission (mean of
the vehicles, ``bench/radio_traffic.py``), and the first line preflight or the flight failed with.
Between flights the fleet is tidied (land, Hold) and waited for until PX4 says it is armable; a
fleet that is not is booted anew, and a flight PX4 refused as not armable at preflight is flown
again (both said in the block). ``--write`` replaces bench/RESULTS.md's ``radio-px4`` block.

The cases (:data:`CASES`): ``loopback`` a perfect relay (the reference); ``lossy`` 50 +- 20 ms, 5 %
loss, reordering (flown ``--flights`` times); ``inorder`` the same in order; ``baud`` one 57,600
baud radio shared by the four (the fleet file declares it: ``[preflight] radio_baud = 57600``,
``radio_shared = true``); ``bursts`` 150 +- 50 ms, 20 % loss in bursts of 4. The last two must be
refused before arming, naming the vehicle and what preflight measured.
"""

from __future__ import annotations

import argparse
import json
import os
import re
import signal
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

from bench.px4_fleet import SitlFleet, mission_started, not_armable_at_preflight, wait_for
from bench.radio_traffic import link_rates, mission_window
from bench.results_blocks import write_block
from fleetctl.preflight.radio_demand import vehicle_demand_b_s
from fleetctl.sim.radio import relayed_fleet_text

__all__ = ["CASES", "RadioFlight", "add_arguments", "main"]

RESULTS = Path(__file__).resolve().parent / "RESULTS.md"
BASE_INSTANCE = 4
OFFSET = 10000
CASES = {
    "loopback": "",
    "lossy": "delay=50ms,jitter=20ms,loss=5%,reorder,seed={seed}",
    "inorder": "delay=50ms,jitter=20ms,loss=5%,seed={seed}",
    "baud": "baud=57600,shared,seed={seed}",
    "bursts": "delay=150ms,jitter=50ms,loss=20%,burst=4,seed={seed}",
}
SLACK_S = 150.0  # preflight, the arm, the climb and the landing beyond --duration
# the fleet file declares the radio where the case has one: preflight's radio check holds the fleet to it
DECLARED = {"baud": {"preflight": {"radio_baud": 57600, "radio_shared": True}}}


@dataclass
class RadioFlight:
    """One flight through the radio, as the table shows it."""

    case: str
    seed: int
    spec: str
    started: bool
    pair_error_mean_m: float | None
    landed: bool
    exit_code: int
    radio: str  # what the radio lost, each way
    said: str  # the first failed check or error line, '' if none
    wall_s: float
    link_b_s: tuple[float, float] | None = None  # offered down, up in the mission, B/s, mean of the vehicles

    def row(self) -> str:
        pair = "-" if self.pair_error_mean_m is None else f"{self.pair_error_mean_m:.2f} m"
        link = "-" if self.link_b_s is None else f"{self.link_b_s[0]:.0f} / {self.link_b_s[1]:.0f}"
        return (f"| {self.case} | {self.seed} | {'yes' if self.started else 'no'} | {pair} | "
                f"{'yes' if self.landed else 'NO'} | {self.exit_code} | {self.radio} | {link} | {self.said or '-'} | "
                f"{self.wall_s:.0f} s |")


HEADER = ("| case | seed | started | square held (pair error mean) | landed | exit | radio lost (down / up) "
          "| link B/s (down / up) | said | wall |\n|---|---|---|---|---|---|---|---|---|---|")


def _link_b_s(counts: Path, log: Path) -> tuple[float, float] | None:
    """What PX4 and fleetctl offered the radio a second in the mission, each way, mean of the vehicles."""
    window = mission_window(log)
    if window is None or not counts.exists():
        return None
    rates = list(link_rates(counts, window).values())
    return (sum(r[0] for r in rates) / len(rates), sum(r[1] for r in rates) / len(rates)) if rates else None


def _radio_text(counts_path: Path) -> str:
    try:
        counts = json.loads(counts_path.read_text())["counts"]
    except (OSError, ValueError, KeyError):
        return "no counts"
    parts = []
    for name, both in counts.items():
        down, up = both["down"], both["up"]
        loss = [(d["lost"] + d["overflowed"]) / d["received"] if d["received"] else 0.0 for d in (down, up)]
        parts.append(f"{name.removeprefix('px4-')}: {100 * loss[0]:.0f}/{100 * loss[1]:.0f} %")
    return ", ".join(parts)


def _said(stderr: str, exit_code: int) -> str:
    """What fleetctl failed with: the failed preflight checks' rows (a wrapped row's lines joined),
    else its first error line."""
    if exit_code == 0:
        return ""
    rows: list[list[str]] = []
    for line in stderr.splitlines():
        if not line.startswith("│"):
            continue
        cells = [c.strip() for c in line.strip("│").split("│")]
        if len(cells) != 4:
            continue
        if cells[0] or cells[1]:
            rows.append(cells)
        elif rows:  # a wrapped row goes on
            rows[-1][3] += " " + cells[3]
    failed = [f"{vehicle} {check}: {detail}" for vehicle, check, status, detail in rows if status == "fail"]
    if failed:
        return "; ".join(failed)
    for line in stderr.splitlines():
        if re.search(r"failed|denied|error|refused|lost", line, re.I):
            return line.strip()[:300]
    return ""


def fly(fleet: SitlFleet, case: str, seed: int, duration_s: float, directory: Path) -> RadioFlight:
    """One hover through the radio ``case`` (seeded ``seed``)."""
    spec = CASES[case].format(seed=seed)
    name = f"{case}-{seed}"
    plain = fleet.fleet_file(f"{name}-px4", **DECLARED.get(case, {}))
    relayed = directory / f"{name}.toml"
    relayed.write_text(relayed_fleet_text(plain.read_text(), OFFSET))
    counts, log = directory / f"{name}.radio.json", directory / f"{name}.jsonl"
    t0 = time.monotonic()
    with (directory / f"{name}.radio.err").open("w") as err:
        radio = subprocess.Popen(
            fleet.inside(sys.executable, "-m", "bench.radio_proc", "--fleet", str(plain), "--spec", spec,
                         "--offset", str(OFFSET), "--out", str(counts)),
            stdout=subprocess.PIPE, stderr=err, text=True, stdin=subprocess.DEVNULL,
        )
    try:
        if radio.stdout is None or radio.stdout.readline().strip() != "ready":
            raise RuntimeError(f"the radio did not start: {(directory / f'{name}.radio.err').read_text()[-1000:]}")
        process = fleet.popen("hover", "--config", str(relayed), "--yes", "--json", "--no-status",
                              "--duration", f"{duration_s:g}", "--log", str(log), name=name)
        try:
            process.wait(timeout=duration_s + SLACK_S)
        except subprocess.TimeoutExpired:
            process.send_signal(signal.SIGINT)
            process.wait(timeout=30)
    finally:
        radio.send_signal(signal.SIGTERM)
        radio.wait(timeout=15)
    out, err_text = fleet.output(name)
    pair = None
    try:
        outcome: dict[str, Any] = json.loads(out.strip().splitlines()[-1])
        pair = (outcome.get("summary") or {}).get("distance_error_mean_m")
    except (ValueError, IndexError):
        outcome = {}
    down = fleet.wait_down(timeout_s=60.0)
    landed = bool(down) and all(s.down for s in down.values())
    return RadioFlight(case, seed, spec or "perfect", mission_started(log), pair, landed, process.returncode,
                       _radio_text(counts), _said(err_text, process.returncode), time.monotonic() - t0,
                       _link_b_s(counts, log))


def _ready(fleet: SitlFleet) -> str:
    """'' once the fleet is landed, disarmed and armable by PX4's account (tidied first), else why not."""
    try:
        if fleet.untidy()[0]:
            fleet.tidy()
    except RuntimeError as exc:  # a PX4 whose shell no longer answers
        return str(exc)
    return fleet.not_ready(60.0)


def _boot(directory: Path, boots: int, old: SitlFleet | None = None) -> SitlFleet:
    """A fleet booted in a folder of its own (``fleetctl sitl`` wants an empty --workdir, and the
    last boot's fleet file must not be taken for this one's), ``params apply``'d."""
    if old is not None:
        old.stop()
    fleet = SitlFleet(directory / f"fleet-{boots}", base_instance=BASE_INSTANCE, uwb=False)
    fleet.start()
    applied = fleet.fleetctl("params", "apply", "-c", str(fleet.config), "--yes", timeout_s=120)
    if applied.returncode != 0:
        fleet.stop()
        raise RuntimeError(f"fleetctl params apply failed: {(applied.stderr or applied.stdout)[-2000:]}")
    return fleet


def campaign(args: argparse.Namespace, directory: Path) -> tuple[list[RadioFlight], list[str]]:
    """The flights, and what was flown again or booted anew on the way."""
    flights: list[RadioFlight] = []
    notes: list[str] = []
    plan = [(case, seed) for case in args.cases.split(",")
            for seed in range(1, (args.flights if case == "lossy" else 1) + 1)]
    boots = 1
    fleet = _boot(directory, boots)
    try:
        for case, seed in plan:
            if why := _ready(fleet):  # SIH stalled on a starved machine once ("No valid data from Baro 0")
                notes.append(f"{case} {seed}: the fleet was not ready ({why[:200]}): booted again")
                print(notes[-1], file=sys.stderr, flush=True)
                boots += 1
                fleet = _boot(directory, boots, fleet)
            flight = fly(fleet, case, seed, args.duration, directory)
            if flight.exit_code == 1 and not_armable_at_preflight(1, fleet.output(f"{case}-{seed}")[1]) \
                    and case in ("loopback", "lossy", "inorder"):
                note = f"{case} {seed}: PX4 not armable at preflight ({flight.said[:200]}); flown again"
                print(note, file=sys.stderr, flush=True)
                if not wait_for(lambda: not _ready(fleet), 60.0, 5.0):
                    boots += 1
                    fleet = _boot(directory, boots, fleet)
                    note += " on a fleet booted anew"
                notes.append(note)
                flight = fly(fleet, case, seed, args.duration, directory)
            flights.append(flight)
            print(flight.row(), flush=True)
    finally:
        fleet.stop()
    return flights, notes


def _link_summary(flights: list[RadioFlight]) -> str:
    measured = [f.link_b_s for f in flights if f.link_b_s is not None and f.case in ("loopback", "lossy", "inorder")]
    if not measured:
        return ""
    down, up = [m[0] for m in measured], [m[1] for m in measured]
    up_b, down_b = vehicle_demand_b_s(20.0, 10.0)  # sitl's fleet: 20 Hz, PX4's laser at 10 Hz
    return (f" What each vehicle's link was offered in the mission (`fleetctl.sim.radio.traffic`, per flight "
            f"`python -m bench.radio_traffic DIR NAME`): {min(down):.0f} .. {max(down):.0f} B/s down, "
            f"{min(up):.0f} .. {max(up):.0f} B/s up; the radio budget at 20 Hz "
            f"(`radio_demand.vehicle_demand_b_s`): {down_b:.0f} down, {up_b:.0f} up.")


def block(flights: list[RadioFlight], args: argparse.Namespace, started: datetime, commit: str,
          notes: list[str] | None = None) -> str:
    """The ``radio-px4`` block of bench/RESULTS.md."""
    lossy = [f for f in flights if f.case == "lossy"]
    held = [f.pair_error_mean_m for f in lossy if f.pair_error_mean_m is not None]
    verdict = (f"lossy: {sum(f.exit_code == 0 for f in lossy)} of {len(lossy)} flights exit 0, "
               f"{sum(f.started for f in lossy)} started, {sum(f.landed for f in lossy)} landed; pair error mean "
               + (f"{min(held):.2f} .. {max(held):.2f} m" if held else "-"))
    specs = "; ".join(f"{c}: `{CASES[c].format(seed='S') or 'perfect'}`" for c in args.cases.split(","))
    title = f"fleetctl through a radio: hover of four PX4 SITL through the relay ({started:%Y-%m-%d %H:%M} UTC)"
    command = f"python -m bench radio --flights {args.flights} --duration {args.duration:g} --cases {args.cases}"
    again = ("\n\nFlown again or booted anew on the way (PX4 SITL itself, not the link): "
             + "; ".join(notes) + ".") if notes else ""
    return (f"<!-- radio-px4: {command} -->\n## {title}\n\n"
            f"`{command}` at {commit}; radio specs {specs} (S = the row's seed). {verdict}.{_link_summary(flights)}"
            f"{again}\n\n{HEADER}\n" + "\n".join(f.row() for f in flights) + "\n<!-- /radio-px4 -->\n")


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--flights", type=int, default=20, help="flights of the lossy case")
    parser.add_argument("--duration", type=float, default=30.0, help="mission seconds per flight")
    parser.add_argument("--cases", default="loopback,lossy,inorder,baud,bursts", help="comma-separated, of CASES")
    parser.add_argument("--write", action="store_true",
                        help="write the table into bench/RESULTS.md (its radio-px4 block)")
    parser.add_argument("--keep", type=Path, default=None, help="keep every file of the flights in this folder")


def main(args: argparse.Namespace) -> int:
    unknown = [c for c in args.cases.split(",") if c not in CASES]
    if unknown:
        print(f"--cases: unknown {', '.join(unknown)} (known: {', '.join(CASES)})", file=sys.stderr)
        return 2
    started = datetime.now(UTC)
    commit = os.environ.get("BENCH_COMMIT") or subprocess.run(  # a snapshot without .git says it in BENCH_COMMIT
        ["git", "rev-parse", "--short", "HEAD"], capture_output=True, text=True, cwd=Path(__file__).parent,
        check=False).stdout.strip() or "?"
    with tempfile.TemporaryDirectory(prefix="bench-radio-") as tmp:
        directory = args.keep or Path(tmp)
        directory.mkdir(parents=True, exist_ok=True)
        print(HEADER, flush=True)
        flights, notes = campaign(args, directory)
    text = block(flights, args, started, commit, notes)
    print(text)
    if args.write:
        write_block(RESULTS, text)
    return 0
