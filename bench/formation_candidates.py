"""The formation laws measured against the lattice law before choosing it (docs/control.md
"Formations for any N"): ``python -m bench.formations --compare``.

Not part of fleetctl. Each candidate replaces ``control/lattice.py``'s law in ``control_step`` for
the flights of :func:`compare` (the configuration says ``law = "lattice"``, so the composition with
go-to, tracking, limits and the separation guard is the real one); only the horizontal formation
velocity differs:

- ``potential``: the thesis's law as it is (eq. 4.6, table 5.1), no patch (``law = "potential"``).
- ``potential scaled``: eq. 4.6 with the attraction scaled to the fleet, a_N = a 3 / (N - 1)
  (the four vehicles' total attraction), and the range c_N chosen so that the relaxed
  equilibrium's median nearest-neighbour distance is ``spacing_m``.
- ``alpha-lattice``: Olfati-Saber's flocking (IEEE TAC 51(3), 2006, algorithm 1 in velocity form):
  sigma-norm (epsilon 0.1), bump function (h 0.2), neighbours within r = 1.2 d, the uneven
  sigmoid phi with b / a = 10, the action phi_alpha scaled to a bond stiffness of 0.8 /s at d; a
  navigation term toward the fleet's centre for vehicles outside 0.7 of the packed disc's radius
  (0.3 /s), without which a scattered start stays in fragments.
- ``GNSS slots``: the lattice law's template and slots, each vehicle flown to its slot by GNSS
  position (v = k_p (centre + slot - p), k_p 0.4 /s): displacement-based, no UWB.
- ``lattice``: fleetctl's law, no patch.
"""

from __future__ import annotations

import math
import tempfile
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray
from scipy.optimize import minimize

import fleetctl.control.step as step
from bench.formation_flights import FormationMetrics, SimFlight, fly, formation_metrics, many_config, markdown
from fleetctl.config import config_from_mapping
from fleetctl.control.goal import Goal, Mode
from fleetctl.control.lattice import LatticeGains, LatticeState, lattice_velocity_ne
from fleetctl.control.swarm import swarm_velocity_horizontal
from fleetctl.geo import LocalFrame

Law = Callable[..., tuple[NDArray[np.float64], LatticeState]]
LAWS = ("potential", "potential scaled", "alpha-lattice", "GNSS slots", "lattice")


def _positions(lat: NDArray[np.float64], lon: NDArray[np.float64], active: NDArray[np.bool_]) -> NDArray[np.float64]:
    frame = LocalFrame(float(np.mean(lat[active])), float(np.mean(lon[active])))
    return frame.to_ned(lat, lon)[:, :2]


def scaled_range_m2(n: int, spacing_m: float, a: float = 0.1, b: float = 1.5) -> float:
    """c_N: the potential's range for which N vehicles relax to a median nearest neighbour of ``spacing_m``."""
    a_n = a * 3.0 / max(n - 1, 1)

    def energy(x: NDArray[np.float64]) -> tuple[float, NDArray[np.float64]]:
        p = x.reshape(-1, 2)
        diff = p[:, None] - p[None]
        d2 = np.sum(diff * diff, axis=-1)
        weight = a_n - b * np.exp(-d2)  # c = 1: lengths scale with sqrt(c)
        np.fill_diagonal(weight, 0.0)
        e = float(np.sum(np.triu(a_n * d2 / 2 + b / 2 * np.exp(-d2), 1)))
        return e, np.einsum("ij,ijk->ik", weight, diff).ravel()

    x0 = np.random.default_rng(0).uniform(-1, 1, (n, 2)) * math.sqrt(n)
    p = minimize(energy, x0.ravel(), jac=True, method="L-BFGS-B", options={"maxiter": 5000}).x.reshape(-1, 2)
    d = np.linalg.norm(p[:, None] - p[None], axis=-1)
    np.fill_diagonal(d, np.inf)
    return (spacing_m / float(np.median(d.min(axis=1)))) ** 2


def potential_scaled(n: int, spacing_m: float) -> Law:
    a_n, c_n = 0.1 * 3.0 / max(n - 1, 1), scaled_range_m2(n, spacing_m)

    def law(dist, unit, lat, lon, active, *, gains, state, max_speed_m_s=math.inf):
        return swarm_velocity_horizontal(dist, unit, a_n, 1.5, c_n, active), state

    return law


def _sigma(z: NDArray[np.float64], eps: float = 0.1) -> NDArray[np.float64]:
    return (np.sqrt(1 + eps * z * z) - 1) / eps


def _bump(z: NDArray[np.float64], h: float = 0.2) -> NDArray[np.float64]:
    return np.where(z < h, 1.0, np.where(z <= 1, 0.5 * (1 + np.cos(np.pi * (z - h) / (1 - h))), 0.0))


def alpha_lattice(n: int, spacing_m: float) -> Law:
    d, eps, ratio, stiffness = spacing_m, 0.1, 10.0, 0.8
    r_alpha, d_alpha = _sigma(np.array(1.2 * d)), _sigma(np.array(d))
    c = abs(1 - ratio) / math.sqrt(4 * ratio)
    slope = 0.5 * (1 + ratio) * (1 + c * c) ** -1.5  # phi'(0) with a = 1, b = ratio
    scale = stiffness / (slope * d * d / (1 + eps * d * d))  # bond stiffness at d

    def law(dist, unit, lat, lon, active, *, gains, state, max_speed_m_s=math.inf):
        z = _sigma(dist)
        y = z - d_alpha + c
        phi = 0.5 * ((1 + ratio) * y / np.sqrt(1 + y * y) + (1 - ratio))
        weight = scale * _bump(z / r_alpha) * phi * dist / np.sqrt(1 + eps * dist * dist)
        pair = active[:, None] & active[None, :] & ~np.eye(len(active), dtype=bool)
        v = np.einsum("ij,ijk->ik", np.where(pair, weight, 0.0), unit)
        q = _positions(lat, lon, active)
        q = q - q[active].mean(axis=0)
        radius = np.linalg.norm(q, axis=1)
        packed = d * math.sqrt(math.sqrt(3) * int(active.sum()) / (2 * math.pi))
        pull = -0.3 * np.maximum(radius - 0.7 * packed, 0.0)[:, None] * q / np.maximum(radius, 1e-9)[:, None]
        return np.where(active[:, None], v + pull, 0.0), state

    return law


def gnss_slots(n: int, spacing_m: float) -> Law:
    def law(dist, unit, lat, lon, active, *, gains, state, max_speed_m_s=math.inf):
        _, state = lattice_velocity_ne(dist, unit, lat, lon, active, gains=gains, state=state)  # the template and slots
        p = _positions(lat, lon, active)
        v = 0.4 * (p[active].mean(axis=0) + np.nan_to_num(state.slot_ne_m) - p)
        return np.where(active[:, None], v, 0.0), state

    return law


CANDIDATES: dict[str, Callable[[int, float], Law]] = {
    "potential scaled": potential_scaled, "alpha-lattice": alpha_lattice, "GNSS slots": gnss_slots,
}


@contextmanager
def candidate(name: str, n: int, spacing_m: float) -> Iterator[None]:
    """Fly ``name`` in place of the lattice law inside ``control_step``."""
    real = step.lattice_velocity_ne
    if name in CANDIDATES:
        step.lattice_velocity_ne = CANDIDATES[name](n, spacing_m)  # type: ignore[assignment]
    try:
        yield
    finally:
        step.lattice_velocity_ne = real


def fly_candidate(name: str, n: int, seed: int, duration_s: float, tmp: Path, **sections: Any) -> FormationMetrics:
    config = config_from_mapping(many_config(n, **sections), "bench.formations")
    if name == "potential":  # the default law as it is: past the load-time check, which refuses it from N = 25
        config = replace(config, swarm=replace(config.swarm, law="potential"))
    with candidate(name, n, config.swarm.spacing_m):
        flight = SimFlight(Goal(Mode.HOVER), seed=seed, duration_s=duration_s)
        log = fly(config, flight, tmp / f"{name}-{n}-{seed}.jsonl")
    (tmp / f"{name}-{n}-{seed}.jsonl").unlink()
    return formation_metrics(log, config.swarm.spacing_m)


def _settled(t_s: float) -> str:
    return f"{t_s:.1f}" if math.isfinite(t_s) else "never"


def _row(name: str, n: int, runs: list[FormationMetrics]) -> list[str]:
    held = sum(m.holds(5.0, 2.0) for m in runs)
    return [
        name, str(n), f"{min(m.min_pair_m for m in runs):.2f}",
        f"{min(m.nn_min_m for m in runs):.2f} .. {max(m.nn_max_m for m in runs):.2f}",
        f"{100 * max(m.nn_error_max for m in runs):.1f}", _settled(max(m.settled_s for m in runs)),
        str(sum(m.separation_events for m in runs)),
        f"{held}/{len(runs)}",
    ]


COLUMNS = ["law", "N", "min pair, whole flight m", "nearest neighbour, last 30 s m", "worst nn error %",
           "within 10 % from s (worst)", "separation events", "any-N criteria hold"]


def compare(sizes: list[int], seeds: list[int], duration_s: float, laws: tuple[str, ...] = LAWS) -> str:
    """The markdown tables of docs/control.md: every law, size and seed from the far start (RTK
    GNSS), then the lattice and GNSS slots with standard GNSS (1 m, correlated over 30 s), N = 16."""
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for name in laws:
            for n in sizes:
                runs = [fly_candidate(name, n, seed, duration_s, Path(tmp)) for seed in seeds]
                rows.append(_row(name, n, runs))
                print(" | ".join(rows[-1]), flush=True)
        gnss_rows = standard_gnss_rows(seeds, duration_s, Path(tmp))
    standard = ('\n\nWith standard GNSS (`[sim] gnss = "standard"`, 1 m, correlated over 30 s; the guard '
                "relaxed to `min_separation_m = 1`, `separation_floor_m = 0.3`, see below):\n\n")
    return markdown(COLUMNS, rows) + standard + markdown(COLUMNS, gnss_rows)


def standard_gnss_rows(seeds: list[int], duration_s: float, tmp: Path) -> list[list[str]]:
    """GNSS slots and the lattice, N = 16, with standard GNSS. The separation guard takes the
    smaller of the GNSS and UWB distances; with 1 m GNSS it trips on vehicles that start 4 m apart,
    on the ground, so it is relaxed here: these flights compare the laws, not the guard."""
    safety = {"min_separation_m": 1.0, "separation_floor_m": 0.3}
    rows = []
    for name in ("GNSS slots", "lattice"):
        runs = [fly_candidate(name, 16, seed, duration_s, tmp, sim={"gnss": "standard"}, safety=safety)
                for seed in seeds]
        rows.append(_row(name, 16, runs))
        print(" | ".join(rows[-1]), "(standard GNSS)", flush=True)
    return rows


__all__ = ["CANDIDATES", "LAWS", "LatticeGains", "compare", "fly_candidate"]
