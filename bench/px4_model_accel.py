"""Does PX4 v1.15.4 use an offboard acceleration as feed-forward when a velocity is given too?

``python -m bench.px4_model_accel OUT.json [--instance 8]``, inside a network namespace of its own
(``unshare --net sh -c 'ip link set lo up && exec "$@"' sh python -m bench.px4_model_accel ...``).
One PX4 SITL (SIH) vehicle flies the same ramp north, 0 to 4 m/s at 2 m/s^2, 3 s at 4 m/s and
back, twice: with MAVSDK's ``set_velocity_ned`` (what fleetctl sends), then with
``set_position_velocity_acceleration_ned``, NaN positions, the same velocity and the ramp's
acceleration (+-2 m/s^2). Midway through the second ramp PX4's ``trajectory_setpoint`` and
``vehicle_local_position_setpoint`` are read with ``px4-listener``: the acceleration PX4 was given,
and the one its position controller asked for. Written: the ticks (time, variant, command
velocity and acceleration, velocity), the two listener outputs, and per variant the RMS of
|command - velocity| over the ramp and the time the velocity took to pass 63 % of 4 m/s after
the command did. ``python -m bench.px4_model_accel bench/data/px4_accel_ff.json --replay`` compares
that recording with the PX4 model (no flight).
"""

from __future__ import annotations

import argparse
import asyncio
import json
import math
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
from mavsdk.asyncio.plugins.offboard import AccelerationNed, PositionNedYaw, VelocityNedYaw

from bench.px4_model import RECORDING, sih_params
from bench.px4_model_sequences import CLIMB_S
from fleetctl.drivers.mavsdk.vehicle import MavsdkVehicle
from fleetctl.sim.px4_vehicle import Px4Params
from fleetctl.sim.vehicle_replay import Replay, replay_velocity
from fleetctl.sitl.launcher import SitlVehicle, find_px4_build, start_vehicles, stop_vehicles

__all__ = ["RAMP_S", "main", "model_rows", "ramp", "summary"]

RATE_HZ = 20.0
ACCEL = 2.0
PEAK = 4.0
RAMP_S = 2 * PEAK / ACCEL + 3.0 + 5.0  # up, 3 s at the peak, down, 5 s still


def ramp(t: float) -> tuple[float, float]:
    """The ramp's velocity and acceleration north ``t`` s after it began."""
    rise = PEAK / ACCEL
    if t < rise:
        return ACCEL * t, ACCEL
    if t < rise + 3.0:
        return PEAK, 0.0
    if t < 2 * rise + 3.0:
        return PEAK - ACCEL * (t - rise - 3.0), -ACCEL
    return 0.0, 0.0


async def _fly_ramp(vehicle: MavsdkVehicle, px4: SitlVehicle, feed_forward: bool, rows: list) -> dict[str, str]:
    offboard = vehicle._connected().offboard  # noqa: SLF001 - fleetctl's vehicle has no acceleration setpoint
    t0, k, listened = time.monotonic(), 0, {}
    while (t := time.monotonic() - t0) < RAMP_S:
        v, a = ramp(t)
        if feed_forward:
            await offboard.set_position_velocity_acceleration_ned(
                PositionNedYaw(math.nan, math.nan, math.nan, 0.0), VelocityNedYaw(v, 0.0, 0.0, 0.0),
                AccelerationNed(a, 0.0, 0.0))
        else:
            await vehicle.set_velocity_ned(v, 0.0, 0.0, 0.0)
        tel = vehicle.telemetry()
        rows.append([round(t, 4), int(feed_forward), v, a, *tel.vel_ned_m_s])
        if feed_forward and not listened and t > 1.0:
            for topic in ("trajectory_setpoint", "vehicle_local_position_setpoint"):
                out = await asyncio.to_thread(px4.client, "listener", topic, "-n", "1")
                listened[topic] = out.stdout
        k += 1
        await asyncio.sleep(max(0.0, t0 + k / RATE_HZ - time.monotonic()))
    return listened


async def _fly(px4: SitlVehicle) -> dict[str, object]:
    vehicle = MavsdkVehicle("px4", f"udpin://127.0.0.1:{px4.api_port}", time.monotonic, position_rate_hz=50.0,
                            ready_timeout_s=120.0, arm_attempts=5, arm_retry_delay_s=3.0)
    await vehicle.connect(60.0)
    rows: list[list[float]] = []
    try:
        await vehicle.arm()
        await vehicle.set_velocity_ned(0.0, 0.0, 0.0, 0.0)
        await vehicle.start_offboard()
        t0 = time.monotonic()
        while time.monotonic() - t0 < CLIMB_S + 4.0:
            await vehicle.set_velocity_ned(0.0, 0.0, -1.25 if time.monotonic() - t0 < CLIMB_S - 2.0 else 0.0, 0.0)
            await asyncio.sleep(1 / RATE_HZ)
        await _fly_ramp(vehicle, px4, False, rows)
        listened = await _fly_ramp(vehicle, px4, True, rows)
        await vehicle.land()
    finally:
        await vehicle.close()
    return {"rows": rows, "listener": listened}


def summary(rows: list[list[float]]) -> dict[str, dict[str, float]]:
    """Per variant: RMS |command - velocity| (north) over the ramp, and the 63 % lag behind the command."""
    a = np.array(rows)
    out = {}
    for variant, name in ((0, "velocity only"), (1, "velocity + acceleration")):
        r = a[a[:, 1] == variant]
        t, cmd, vn = r[:, 0], r[:, 2], r[:, 4]
        level = (1.0 - math.exp(-1.0)) * PEAK
        t_cmd = level / ACCEL
        k = int(np.argmax(vn >= level))
        t_vel = t[k - 1] + (level - vn[k - 1]) / (vn[k] - vn[k - 1]) * (t[k] - t[k - 1])
        out[name] = {"rms_m_s": float(np.sqrt(np.mean((cmd - vn) ** 2))), "lag_63_s": float(t_vel - t_cmd),
                     "peak_m_s": float(vn.max())}
    return out


def model_rows(rows: list[list[float]], params: Px4Params) -> list[list[float]]:
    """``rows`` with the velocity the PX4 model flies for them: both ramps in one replay, as flown
    (the second starts with the integral the first left), the acceleration fed forward in the second."""
    a = np.array(rows)
    t = a[:, 0] + RAMP_S * a[:, 1]
    zero = np.zeros_like(t)
    ff = np.column_stack([np.where(a[:, 1] == 1, a[:, 3], np.nan), zero, zero])
    replay = Replay(t, np.column_stack([a[:, 2], zero, zero]), t, a[0, 4:7], acc_ff_ned_m_s2=ff)
    out = a.copy()
    out[:, 4:7] = replay_velocity(params, replay)
    return out.tolist()


def replayed(path: Path) -> int:
    """Print PX4's summary of a recording beside the model's, and their RMS difference per variant."""
    record = json.loads(path.read_text())
    flown = model_rows(record["rows"], sih_params(json.loads(RECORDING.read_text())))
    a, m = np.array(record["rows"]), np.array(flown)
    print(json.dumps({"PX4": summary(record["rows"]), "model": summary(flown)}, indent=1))
    for variant in (0, 1):
        d = a[:, 1] == variant
        rms = np.sqrt(np.mean(np.sum((m[d, 4:7] - a[d, 4:7]) ** 2, axis=1)))
        print(f"variant {variant}: model - PX4 RMS {rms:.3f} m/s")
    return 0


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m bench.px4_model_accel")
    parser.add_argument("out", type=Path, help="where to write the recording (with --replay: the one to read)")
    parser.add_argument("--instance", type=int, default=8)
    parser.add_argument("--replay", action="store_true", help="no flight: compare the model with the recording")
    args = parser.parse_args(argv)
    if args.replay:
        return replayed(args.out)
    with tempfile.TemporaryDirectory(prefix="px4accel-") as root:
        vehicles = start_vehicles(find_px4_build(), [args.instance], Path(root))
        try:
            flight = asyncio.run(_fly(vehicles[0]))
        finally:
            stop_vehicles(vehicles)
    flight["summary"] = summary(flight["rows"])  # type: ignore[arg-type]
    args.out.write_text(json.dumps(flight), encoding="utf-8")
    print(json.dumps(flight["summary"], indent=1))
    for topic, text in flight["listener"].items():  # type: ignore[union-attr]
        print(topic, text, sep="\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
