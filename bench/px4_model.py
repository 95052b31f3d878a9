"""``python -m bench px4-model``: the simulator's PX4 vehicle (fleetctl/sim/px4_vehicle.py) against
PX4 v1.15.4 SITL (SIH), on the same velocity commands (bench/px4_model_sequences.py).

With ``--fly`` (or no recording yet) one PX4 SITL vehicle, instance 8, flies the sequences inside
``unshare --net`` (bench/px4_model_record.py) and the recording is written to ``--recording``
(default bench/data/px4_model_sih.json); otherwise that recording is replayed. Each model is then
flown on the recorded commands (fleetctl/sim/vehicle_replay.py) and compared with PX4's reported
velocity: per segment the RMS of |v_PX4 - v_model| (3-D), and for each step the 63 % time of PX4
and of the model (from the step to where the velocity on the step's axis has made 63 % of the
change from its own velocity at the step to the command).
"""

from __future__ import annotations

import argparse
import json
import math
import os
import subprocess
import sys
from dataclasses import dataclass, fields, replace
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from bench.common import Section, markdown_table
from bench.px4_model_sequences import segments
from fleetctl.sim.px4_vehicle import PRESETS, Px4Params, SimVehicle
from fleetctl.sim.vehicle_replay import FirstOrder, Replay, replay_velocity

__all__ = ["RECORDING", "Comparison", "add_arguments", "compare", "run", "step_time_s"]

RECORDING = Path(__file__).resolve().parent / "data" / "px4_model_sih.json"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--fly", action="store_true", help="fly PX4 SITL again (about 4 min) before comparing")
    parser.add_argument("--recording", type=Path, default=RECORDING)
    parser.add_argument("--instance", type=int, default=8, help="PX4 instance to fly (--fly)")


@dataclass(frozen=True)
class Comparison:
    """Per segment: the RMS difference of each model from PX4; per step, the 63 % times."""

    rms_m_s: dict[str, list[float]]  # model name -> per segment
    step_s: dict[str, list[float]]  # "PX4" and model name -> per step segment
    overall_m_s: dict[str, float]


def fly(recording: Path, instance: int) -> None:
    """Record PX4's flight of the sequences (bench/px4_model_record.py) in a network namespace of its own."""
    env = dict(os.environ, PYTHONPATH=str(Path(__file__).resolve().parents[1]))  # PX4 found as fleetctl sitl finds it
    argv = ["unshare", "--net", "sh", "-c", 'ip link set lo up && exec "$@"', "sh", sys.executable, "-m",
            "bench.px4_model_record", str(recording), "--instance", str(instance)]
    subprocess.run(argv, env=env, check=True, timeout=900)


def step_time_s(t: NDArray[np.float64], v: NDArray[np.float64], v_from: float, v_to: float) -> float:
    """From ``t[0]`` to where ``v`` first crosses 63 % of the way from ``v_from`` to ``v_to``, linear
    between the samples (NaN: never)."""
    level = v_from + (1.0 - math.exp(-1.0)) * (v_to - v_from)
    past = (v - level) * np.sign(v_to - v_from) >= 0
    if not past.any():
        return math.nan
    k = int(np.argmax(past))
    if k == 0:
        return 0.0
    frac = (level - v[k - 1]) / (v[k] - v[k - 1])
    return float(t[k - 1] + frac * (t[k] - t[k - 1]) - t[0])


def compare(record: dict, models: dict[str, Px4Params | FirstOrder]) -> Comparison:
    rows = np.array(record["rows"], float)
    t, cmd, vel, stamp = rows[:, 0], rows[:, 1:4], rows[:, 4:7], rows[:, 7]
    segs = segments()
    starts = np.cumsum([0.0] + [s.duration_s for s in segs])
    which = np.clip(np.searchsorted(starts, stamp, side="right") - 1, 0, len(segs) - 1)
    replay = Replay(t_cmd_s=t, cmd_ned_m_s=cmd, t_out_s=stamp, v0_ned_m_s=vel[0])
    flown = {name: replay_velocity(model, replay) for name, model in models.items()}
    rms = {name: [_rms(vel[which == k] - v[which == k]) for k in range(len(segs))] for name, v in flown.items()}
    steps: dict[str, list[float]] = {"PX4": []}
    steps.update({name: [] for name in models})
    for k, seg in enumerate(segs):
        if seg.step_axis < 0:
            continue
        mask = which == k
        ax = seg.step_axis
        v_to = float(cmd[np.searchsorted(t, stamp[mask][0]), ax])  # each from its own velocity at the step
        steps["PX4"].append(step_time_s(stamp[mask], vel[mask, ax], float(vel[mask][0, ax]), v_to))
        for name, v in flown.items():
            steps[name].append(step_time_s(stamp[mask], v[mask, ax], float(v[mask][0, ax]), v_to))
    overall = {name: _rms(vel - v) for name, v in flown.items()}
    return Comparison(rms, steps, overall)


def _rms(d: NDArray[np.float64]) -> float:
    return float(np.sqrt(np.mean(np.sum(d * d, axis=1)))) if len(d) else math.nan


def sih_params(record: dict) -> Px4Params:
    """The px4-sih preset with the values the recorded PX4 reported (its `px4-param show`), the
    attitude lag 1 / MC_ROLL_P."""
    reported = record.get("params", {})
    given = {f.name: float(reported[f.name.upper()]) for f in fields(Px4Params)
             if reported.get(f.name.upper()) is not None}
    if reported.get("MC_ROLL_P"):
        given["attitude_tau_s"] = 1.0 / float(reported["MC_ROLL_P"])
    return replace(PRESETS[SimVehicle.PX4_SIH], **given)


def run(args: argparse.Namespace) -> Section:
    if args.fly or not args.recording.exists():
        fly(args.recording, args.instance)
    record = json.loads(args.recording.read_text())
    models: dict[str, Px4Params | FirstOrder] = {"px4-sih": sih_params(record), "first-order": FirstOrder()}
    result = compare(record, models)
    segs = segments()
    names = list(models)
    rows = [[s.name] + [f"{result.rms_m_s[n][k]:.3f}" for n in names] for k, s in enumerate(segs)]
    rows.append(["all"] + [f"{result.overall_m_s[n]:.3f}" for n in names])
    step_rows = []
    for j, s in enumerate(s for s in segs if s.step_axis >= 0):
        px4 = result.step_s["PX4"][j]
        cells = [s.name, f"{px4:.2f}"]
        for n in names:
            m = result.step_s[n][j]
            cells.append(f"{m:.2f} ({100 * (m - px4) / px4:+.0f} %)")
        step_rows.append(cells)
    body = (markdown_table(["segment"] + [f"RMS vs PX4, {n} (m/s)" for n in names], rows, left=1) + "\n\n"
            + markdown_table(["step", "PX4 63 % (s)"] + [f"{n} 63 % (s)" for n in names], step_rows, left=1))
    return Section(
        title="The simulator's PX4 vehicle against PX4 SITL",
        command="python -m bench px4-model" + (" --fly" if args.fly else ""),
        body=body,
        data={"overall_m_s": result.overall_m_s, "params": {f.name: getattr(models["px4-sih"], f.name)
                                                            for f in fields(Px4Params)}},
    )
