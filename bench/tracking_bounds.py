"""How far the tracking criteria are from what the loop can do: ``docs/results.md``, between
its tracking-bounds markers.

    python -m bench.tracking_bounds [--seeds 1,2,3] [--duration 60] [--out docs]

Two measurements, both with the limits of eq. 2.19-2.21 as the fleet file sets them:

1. **The body's true velocity as the feed-forward.** The feed-forward law flown with the IMM's
   velocity replaced by the simulator's (acceleration 0): the best any velocity estimator could
   give this loop. On ``random`` this oracle knows the velocity the body will move at during the
   coming tick, which no causal estimator can; it is flown once with the law's manoeuvre test (it
   then leaves ``random`` to the thesis law) and once trusting every tick. On ``broken`` it is also
   flown with the true velocity of ``DELAYS_S`` seconds before (the velocity at t - d, acceleration
   0, the manoeuvre test on): an otherwise perfect estimate that sees each break d s late.
2. **The random walk's floor in an idealised loop.** No ranges, no swarm law: one point with the
   simulator's vehicle model (first-order velocity lag ``velocity_tau_s``, ``max_accel_m_s2``)
   follows the body of ``random`` from its position measured with ``uwb_sigma_m`` of white noise
   per axis, a tick late, by the best full-state linear feedback on (error, velocity, last
   command) found on a grid, its command limited as fleetctl limits it (``[safety]
   max_accel_m_s2`` per tick, ``max_speed_h_m_s``); and once without the rate limit.

About 4 minutes on 2 cores.
"""

from __future__ import annotations

import contextlib
import dataclasses
import itertools
import sys
import tempfile
import time
from collections.abc import Iterator
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from bench.tracking_laws import AFTER_S, Errors, config_for, flight_arguments, fly, fly_fleet, publish
from fleetctl.config import FleetConfig, default_config
from fleetctl.drivers.sim import build_sim_fleet
from fleetctl.flight.inputs import FleetInputs
from fleetctl.sim.world import World

BEGIN, END = "<!-- tracking-bounds:begin -->", "<!-- tracking-bounds:end -->"
SCENARIOS = ("line", "circle", "broken", "random")
DELAYS_S = (0.1, 0.2, 0.3)  # the late true velocities flown on ``broken``


@contextlib.contextmanager
def true_body_velocity(world: World, delay_s: float = 0.0) -> Iterator[None]:
    """Every tick's estimate gets the body's true velocity ``delay_s`` before the world's time
    (acceleration 0); before the world's start, its first velocity."""
    body, body_estimate = world.tag.motion if world.tag is not None else None, FleetInputs._body_estimate
    assert body is not None

    def with_truth(self: FleetInputs, estimate, active):  # noqa: ANN001, ANN202
        v = body.velocity_ned_m_s(max(0.0, world.t_s - delay_s))
        return dataclasses.replace(
            body_estimate(self, estimate, active), vn_m_s=float(v[0]), ve_m_s=float(v[1]), an_m_s2=0.0, ae_m_s2=0.0
        )

    FleetInputs._body_estimate = with_truth  # type: ignore[method-assign,assignment]
    try:
        yield
    finally:
        FleetInputs._body_estimate = body_estimate  # type: ignore[method-assign,assignment]


def fly_with_true_velocity(
    config: FleetConfig, scenario: str, seed: int, duration_s: float, path: Path, delay_s: float = 0.0
) -> Errors:
    fleet = build_sim_fleet(config, scenario, "square", seed)
    with true_body_velocity(fleet.world, delay_s):
        return fly_fleet(fleet, config, path, scenario=scenario, start="square", seed=seed, duration_s=duration_s)


def trusting(config: FleetConfig) -> FleetConfig:
    """The manoeuvre test and the integral's hold off: a probability never exceeds 1."""
    return dataclasses.replace(
        config, track=dataclasses.replace(config.track, ff_max_manoeuvre=1.1, ff_hold_integral_above=1.1)
    )


@dataclasses.dataclass(frozen=True)
class LoopLimits:
    """The idealised loop's plant and limits, from a fleet file."""

    dt_s: float
    tau_s: float  # the vehicle's velocity lag
    vehicle_accel_m_s2: float  # what the simulated airframe can do
    command_accel_m_s2: float  # what fleetctl lets the command change by (eq. 2.19)
    v_max_m_s: float
    fix_sigma_m: float

    @classmethod
    def from_config(cls, config: FleetConfig) -> LoopLimits:
        return cls(
            dt_s=1.0 / config.mission.rate_hz,
            tau_s=config.sim.velocity_tau_s,
            vehicle_accel_m_s2=config.sim.max_accel_m_s2,
            command_accel_m_s2=config.safety.max_accel_m_s2,
            v_max_m_s=config.safety.max_speed_h_m_s,
            fix_sigma_m=config.sim.uwb_sigma_m,
        )


def _clip_norm(x: NDArray[np.float64], limit: float) -> NDArray[np.float64]:
    n = np.linalg.norm(x, axis=-1, keepdims=True)
    return x * np.minimum(1.0, limit / np.maximum(n, 1e-12))


def idealised_random_rms(
    gains: NDArray[np.float64], limits: LoopLimits, seed: int, ticks: int = 4000, rate_limited: bool = True
) -> NDArray[np.float64]:
    """RMS horizontal error of the idealised loop for each row (a, b, c) of ``gains``:
    u_k = a (z_{k-1} - p_{k-1}) + b v_k + c u_{k-1}, then limited; after the first 500 ticks."""
    rng = np.random.default_rng(seed)
    speed, heading = rng.uniform(0.0, 1.5, ticks), rng.uniform(0.0, 2 * np.pi, ticks)  # sim/scenarios.py random
    body = np.cumsum(np.c_[speed * np.cos(heading), speed * np.sin(heading)] * limits.dt_s, axis=0)
    seen = body + rng.normal(0.0, limits.fix_sigma_m, body.shape)
    a, b, c = (gains[:, i : i + 1] for i in range(3))
    g = len(gains)
    p, v, u, p_last = np.zeros((g, 2)), np.zeros((g, 2)), np.zeros((g, 2)), np.zeros((g, 2))
    lag = 1.0 - np.exp(-limits.dt_s / limits.tau_s)
    squared = np.zeros(g)
    for k in range(1, ticks):
        wanted = a * (seen[k - 1] - p_last) + b * v + c * u
        step = wanted - u
        if rate_limited:
            step = _clip_norm(step, limits.command_accel_m_s2 * limits.dt_s)
        u = _clip_norm(u + step, limits.v_max_m_s)
        p_last = p
        v = v + _clip_norm(lag * (u - v), limits.vehicle_accel_m_s2 * limits.dt_s)
        p = p + v * limits.dt_s
        if k >= 500:
            squared += ((body[k] - p) ** 2).sum(axis=1)
    rms = np.sqrt(squared / (ticks - 500))
    return np.where(np.isfinite(rms), rms, np.inf)


GAIN_GRID = np.array(
    list(itertools.product([1, 2, 3, 4, 5, 6, 8, 10, 12, 15], [-3, -2.5, -2, -1.5, -1, -0.5, 0], [-0.3, 0, 0.3, 0.6])),
    dtype=float,
)
THESIS_GAIN = np.array([[2.0, 0.0, 0.0]])  # P alone at eq. 4.14's gain near the centre, about 2 /s


def best_idealised(limits: LoopLimits, seeds: list[int], rate_limited: bool) -> tuple[float, tuple[float, ...]]:
    """The grid's best mean RMS over ``seeds`` and its gains (a, b, c)."""
    rms = np.mean([idealised_random_rms(GAIN_GRID, limits, s, rate_limited=rate_limited) for s in seeds], axis=0)
    best = int(np.argmin(rms))
    return float(rms[best]), tuple(float(x) for x in GAIN_GRID[best])


def section(rows: list[str], late: list[str], ideal: list[str], seeds: list[int], duration_s: float) -> str:
    delays = " | ".join(f"{d:g} s late" for d in DELAYS_S)
    return f"""{BEGIN}
## What the loop can do at best

Regenerate with `python -m bench.tracking_bounds`. Square start, seeds {", ".join(map(str, seeds))},
{duration_s:g} s of mission, default sensors, table 5.1 parameters and the limits of eq. 2.19-2.21
(`max_accel_m_s2` = 3). "true velocity": the feed-forward law with the IMM's velocity replaced by
the simulator's, the best any estimator could feed forward (on `random` it even knows the velocity
of the coming tick); "trusting": the same without the manoeuvre test. Errors as in the table
above, after the first {AFTER_S:g} s.

| scenario | seed | thesis law | feed-forward law (IMM) | true velocity | true velocity, trusting | target |
|---|---|---:|---:|---:|---:|---|
{chr(10).join(rows)}

`broken` with the true velocity fed forward d s late (the velocity of t - d, acceleration 0, the
manoeuvre test on): an otherwise perfect estimate that sees each break d s after it happens. RMS
after {AFTER_S:g} s, in brackets its ratio to the thesis law's:

| seed | thesis law | feed-forward law (IMM) | true velocity | {delays} |
|---|---:|---:|---:|{"---:|" * len(DELAYS_S)}
{chr(10).join(late)}

The random walk in an idealised loop (one point, the simulator's vehicle model, its position seen
with `uwb_sigma_m` of noise a tick late, the best full-state linear feedback of a
{len(GAIN_GRID)}-point grid; RMS over 4000 ticks, mean of the seeds):

{chr(10).join(ideal)}
{END}"""


def main(argv: list[str] | None = None) -> int:
    seeds, duration_s, out = flight_arguments(__doc__, argv)
    started = time.perf_counter()
    rows, late = [], []
    asks = {"line": "steady mean < 0.02", "circle": "steady mean < 0.03", "broken": "RMS < half the thesis law's",
            "random": "RMS < 0.10"}  # fmt: skip
    with tempfile.TemporaryDirectory() as tmp:
        for scenario, seed in itertools.product(SCENARIOS, seeds):
            path = iter(Path(tmp) / f"{scenario}-{seed}-{i}.jsonl" for i in itertools.count())
            thesis = fly(config_for("thesis", {}), scenario, "square", seed, duration_s, next(path))
            imm = fly(config_for("feedforward", {}), scenario, "square", seed, duration_s, next(path))
            ff = config_for("feedforward", {})
            truth = fly_with_true_velocity(ff, scenario, seed, duration_s, next(path))
            trust = fly_with_true_velocity(trusting(ff), scenario, seed, duration_s, next(path))
            pick = (lambda e: e.steady_mean_m) if scenario in ("line", "circle") else (lambda e: e.rms_after_m)
            what = "steady mean" if scenario in ("line", "circle") else "RMS"
            cells = [f"{what} {pick(e):.3f}" for e in (thesis, imm, truth, trust)]
            if scenario == "broken":
                ratios = [e.rms_after_m / thesis.rms_after_m for e in (imm, truth, trust)]
                cells[1:] = [f"{c} ({r:.2f})" for c, r in zip(cells[1:], ratios, strict=True)]
                delayed = [fly_with_true_velocity(ff, scenario, seed, duration_s, next(path), d) for d in DELAYS_S]
                late.append(f"| {seed} | {thesis.rms_after_m:.3f} | " + " | ".join(
                    f"{e.rms_after_m:.3f} ({e.rms_after_m / thesis.rms_after_m:.2f})" for e in (imm, truth, *delayed)
                ) + " |")  # fmt: skip
                print(late[-1], file=sys.stderr, flush=True)
            rows.append(f"| {scenario} | {seed} | " + " | ".join(cells) + f" | {asks[scenario]} |")
            print(rows[-1], file=sys.stderr, flush=True)
    limits = LoopLimits.from_config(default_config())
    thesis_like = np.mean([idealised_random_rms(THESIS_GAIN, limits, s)[0] for s in seeds])
    ideal = [f"- the thesis's gain alone (a = 2 /s, b = c = 0), limited: RMS {thesis_like:.3f} m"]
    for rate_limited in (True, False):
        rms, (a, b, c) = best_idealised(limits, seeds, rate_limited)
        label = (f"command change limited to {limits.command_accel_m_s2:g} m/s^2 (fleetctl's)" if rate_limited
                 else "no limit on the command's change")  # fmt: skip
        ideal.append(f"- {label}: best RMS {rms:.3f} m (a = {a:g} /s, b = {b:g}, c = {c:g})")
        print(ideal[-1], file=sys.stderr, flush=True)
    text = section(rows, late, ideal, seeds, duration_s)
    publish(text, out, started)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
