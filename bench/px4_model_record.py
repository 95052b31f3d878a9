"""Fly bench/px4_model_sequences.py's commands on one PX4 SITL (SIH) vehicle and record them.

``python -m bench.px4_model_record OUT.json [--instance 8]``, run inside a network namespace of
its own (``bench/px4_model.py`` starts it under ``unshare --net``). PX4 is started with
``fleetctl/sitl/launcher.py`` as instance 8 by default, connected with fleetctl's own MAVSDK
vehicle (``drivers/mavsdk/vehicle.py``: MAVSDK's offboard ``set_velocity_ned``, as a flight sends
it) at 20 Hz, the velocity read from MAVSDK's telemetry (GLOBAL_POSITION_INT, 50 Hz asked) at each
tick. Recorded: the PX4 parameters the model uses (``px4-param show`` on the running instance),
PX4's hover thrust estimate at the end, and per tick the time, the command sent and the velocity.
"""

from __future__ import annotations

import argparse
import asyncio
import json
import re
import sys
import tempfile
import time
from pathlib import Path

from bench.px4_model_sequences import CLIMB_S, segments
from fleetctl.drivers.mavsdk.vehicle import MavsdkVehicle
from fleetctl.sitl.launcher import SitlVehicle, find_px4_build, start_vehicles, stop_vehicles

__all__ = ["PARAMS", "main", "read_params"]

RATE_HZ = 20.0
PARAMS = (
    "MPC_XY_VEL_P_ACC", "MPC_XY_VEL_I_ACC", "MPC_XY_VEL_D_ACC", "MPC_Z_VEL_P_ACC", "MPC_Z_VEL_I_ACC",
    "MPC_Z_VEL_D_ACC", "MPC_TILTMAX_AIR", "MPC_THR_MIN", "MPC_THR_MAX", "MPC_THR_HOVER", "MPC_THR_XY_MARG",
    "MPC_VEL_LP", "MPC_VELD_LP", "MPC_VEL_NF_FRQ", "MPC_ACC_DECOUPLE", "MPC_USE_HTE", "MPC_XY_VEL_MAX",
    "MPC_Z_VEL_MAX_UP", "MPC_Z_VEL_MAX_DN", "MC_ROLL_P", "MC_PITCH_P", "MC_ROLLRATE_P", "MC_ROLLRATE_I",
    "MC_ROLLRATE_D", "MC_ROLLRATE_K", "SIH_MASS", "SIH_KDV", "SIH_T_MAX", "SIH_T_TAU", "SIH_IXX", "SIH_L_ROLL",
    "IMU_GYRO_CUTOFF", "IMU_DGYRO_CUTOFF", "MC_DTERM_CUTOFF",
)


def read_params(vehicle: SitlVehicle, names: tuple[str, ...]) -> dict[str, float | None]:
    """Each parameter's value on the running instance (None: PX4 has no such parameter)."""
    out: dict[str, float | None] = {}
    for name in names:
        text = vehicle.client("param", "show", name).stdout
        match = re.search(rf"{name}\s*\[[^\]]*\]\s*:\s*(-?[0-9.eE+-]+)", text)
        out[name] = float(match.group(1)) if match else None
    return out


async def _tick_until(vehicle: MavsdkVehicle, t0: float, rows: list[list[float]], end_s: float,
                      command: tuple[float, float, float] | None = None) -> None:
    """Send ``command`` (None: the segment's) every tick until ``end_s`` after ``t0``, recording each tick."""
    segs = segments()
    starts = [0.0]
    for s in segs:
        starts.append(starts[-1] + s.duration_s)
    k = len(rows)
    while True:
        t = time.monotonic() - t0
        if t >= end_s:
            return
        if command is None:
            index = max(i for i, start in enumerate(starts[:-1]) if start <= t)
            cmd = segs[index].command(t - starts[index])
        else:
            cmd = command
        await vehicle.set_velocity_ned(cmd[0], cmd[1], cmd[2], 0.0)
        tel = vehicle.telemetry()
        rows.append([round(t, 4), *cmd, *tel.vel_ned_m_s, round(tel.stamp_s - t0, 4), tel.alt_rel_m])
        k += 1
        await asyncio.sleep(max(0.0, t0 + k / RATE_HZ - time.monotonic()) if command is None else 1 / RATE_HZ)


async def _fly(px4: SitlVehicle) -> dict[str, object]:
    vehicle = MavsdkVehicle("px4", f"udpin://127.0.0.1:{px4.api_port}", time.monotonic, position_rate_hz=50.0,
                            ready_timeout_s=120.0, arm_attempts=5, arm_retry_delay_s=3.0)
    await vehicle.connect(60.0)
    try:
        await vehicle.arm()
        await vehicle.set_velocity_ned(0.0, 0.0, 0.0, 0.0)
        await vehicle.start_offboard()
        climb: list[list[float]] = []
        t0 = time.monotonic()
        await _tick_until(vehicle, t0, climb, CLIMB_S - 2.0, (0.0, 0.0, -1.25))
        await _tick_until(vehicle, t0, climb, CLIMB_S, (0.0, 0.0, 0.0))
        rows: list[list[float]] = []
        total = sum(s.duration_s for s in segments())
        await _tick_until(vehicle, time.monotonic(), rows, total)
        await vehicle.land()
        return {"rows": rows, "climb_alt_m": climb[-1][-1]}
    finally:
        await vehicle.close()


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m bench.px4_model_record")
    parser.add_argument("out", type=Path)
    parser.add_argument("--instance", type=int, default=8)
    args = parser.parse_args(argv)
    build = find_px4_build()
    with tempfile.TemporaryDirectory(prefix="px4model-") as root:
        vehicles = start_vehicles(build, [args.instance], Path(root))
        try:
            time.sleep(5.0)
            params = read_params(vehicles[0], PARAMS)
            flight = asyncio.run(_fly(vehicles[0]))
            hover = vehicles[0].client("listener", "hover_thrust_estimate", "-n", "1").stdout
        finally:
            stop_vehicles(vehicles)
    columns = ["t", "cmd_n", "cmd_e", "cmd_d", "vn", "ve", "vd", "stamp", "alt"]
    record = {"px4": "v1.15.4 SIH sihsim_quadx", "params": params, "hover_thrust_estimate": hover,
              "rate_hz": RATE_HZ, "columns": columns, **flight}
    args.out.write_text(json.dumps(record), encoding="utf-8")
    print(f"wrote {args.out}: {len(flight['rows'])} ticks")  # type: ignore[arg-type]
    return 0


if __name__ == "__main__":
    sys.exit(main())
