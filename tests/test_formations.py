"""Formations for any N: the lattice law, its template and slots, the load-time check,
and simulated flights of configs/sim-many.toml with only ``vehicles`` changed, judged from the
flight log's truth. The full sweep (every N, three seeds) is ``python -m bench.formations``.

Over 300 lines: the lattice law for any N, from its template to the flights, sharing the flight helper.
"""

import asyncio
import math
import tomllib
from dataclasses import fields
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

from fleetctl.analysis.arrays import flight_arrays, tracking_error_m
from fleetctl.analysis.logged_config import logged_config
from fleetctl.analysis.metrics import SummaryWindows, expected_pair_distances_m, summarize
from fleetctl.cli import app
from fleetctl.config import ConfigError, SwarmConfig, config_from_mapping, default_config, load_config
from fleetctl.config.formation import POTENTIAL_MAX_N
from fleetctl.config.resolved import derived_values
from fleetctl.control.geometry import gnss_distance_matrix_m
from fleetctl.control.lattice import (
    LatticeGains,
    LatticeState,
    assign_slots,
    edge_lengths_m,
    lattice_template_m,
    lattice_velocity_ne,
)
from fleetctl.control.step import FleetState, Goal, SwarmGains, formation_pair_distances_m, pair_distances_m
from fleetctl.control.tracking import tracking_pair_scale, tracking_proportional_ne
from fleetctl.drivers.sim import build_sim_fleet
from fleetctl.flight.control_params import control_params
from fleetctl.flight.mission import FleetHandle, FlightPlan, Mission
from fleetctl.flightlog import FlightLog, FlightLogWriter, read_flight_log
from fleetctl.geo import LocalFrame
from fleetctl.preflight.fleet_checks import formation_check
from fleetctl.sim.emulate.emulator import emulated_fleet_toml

ROOT = Path(__file__).resolve().parent.parent
MANY = ROOT / "configs" / "sim-many.toml"
SPACING, MIN_SEP = 5.0, 2.0
FRAME = LocalFrame(45.0628, 7.6621)


# --- the template, the slots, the law ------------------------------------------------------------


def rotation(points, turn):
    c, s = math.cos(turn), math.sin(turn)
    return points @ np.array([[c, s], [-s, c]])


def rigidity_rank(points, edges):
    i, j = np.nonzero(np.triu(np.isfinite(edges)))
    matrix = np.zeros((len(i), 2 * len(points)))
    for row, (a, b) in enumerate(zip(i, j, strict=True)):
        matrix[row, 2 * a : 2 * a + 2] = points[a] - points[b]
        matrix[row, 2 * b : 2 * b + 2] = points[b] - points[a]
    return np.linalg.matrix_rank(matrix)


def unit_and_distance(points):
    diff = points[None, :, :] - points[:, None, :]
    dist = np.linalg.norm(diff, axis=-1)
    return diff / np.where(dist > 0, dist, 1.0)[..., None], dist


@pytest.mark.parametrize("n", range(1, 65))
def test_the_template_is_a_symmetric_rigid_lattice_patch_for_every_n(n):
    slots = lattice_template_m(n, SPACING)
    assert slots.shape == (n, 2)
    np.testing.assert_allclose(slots.mean(axis=0), 0.0, atol=1e-9)
    if n == 1:
        return
    _, dist = unit_and_distance(slots)
    np.fill_diagonal(dist, np.inf)
    np.testing.assert_allclose(dist.min(axis=1), SPACING, rtol=1e-9)  # every slot's nearest neighbour
    # symmetric under a half or a third of a turn about the centre: tracking's eq. 4.14 is 0 there
    turned = [np.abs(unit_and_distance(np.vstack([slots, rotation(slots, 2 * math.pi / k)]))[1][:n, n:]).min(axis=1)
              for k in (2, 3)]
    assert min(t.max() for t in turned) < 1e-6
    ranges = np.hypot(np.linalg.norm(slots, axis=1), 5.0)
    unit, _ = unit_and_distance(slots)
    np.testing.assert_allclose(tracking_proportional_ne(ranges, unit, 4.0), 0.0, atol=1e-9)
    # the edges (pairs at most two spacings apart) make an infinitesimally rigid framework
    assert rigidity_rank(slots, edge_lengths_m(slots, SPACING)) == 2 * n - 3


def test_the_fleet_file_preflight_and_the_report_read_the_laws_own_formation(tmp_path):
    """One geometry (fleetctl/formation_geometry.py) for the loader's fence rule, config check,
    preflight and the flight summary: the lattice's template, not the potential's N-gon."""
    config = load_config(MANY)
    slots = lattice_template_m(16, SPACING)
    radius = float(np.linalg.norm(slots, axis=1).max())
    assert radius == pytest.approx(10.0)
    derived = derived_values(config)
    assert (derived["law"], derived["formation_side_m"], derived["formation_radius_m"]) == ("lattice", 5.0, 10.0)
    check = formation_check(config)
    assert check.status == "pass" and "the 16-vehicle lattice at rest: spacing 5.00 m, radius 10.00 m" in check.detail
    fence = '[swarm]\nlaw = "lattice"\n[sim]\nvehicles = 16\n[safety]\ngeofence_radius_m = '
    with pytest.raises(ConfigError, match=r"geofence_radius_m: expected more than the radius of the 16-vehicle "
                       r'formation at rest \(\[swarm\] law = "lattice", spacing_m = 5: radius 10.00 m\); got 10$'):
        load_config(write(tmp_path, fence + "10\n"))
    assert load_config(write(tmp_path, fence + "10.5\n")).swarm.law == "lattice"
    i, j = np.triu_indices(16, 1)
    logged = SwarmConfig(law="lattice", spacing_m=SPACING)
    np.testing.assert_allclose(expected_pair_distances_m(16, logged),
                               np.sort(np.linalg.norm(slots[i] - slots[j], axis=1)), atol=1e-9)
    before_law = {"config": {"swarm": {"a": 0.1, "b": 1.5, "c": 50.0}}}  # a log written before [swarm] law existed
    swarm = logged_config(FlightLog(Path("old.jsonl"), before_law, [], [])).swarm
    np.testing.assert_allclose(expected_pair_distances_m(4, swarm), [10.314] * 4 + [14.586] * 2, atol=1e-3)


def test_the_slots_of_a_shuffled_turned_and_moved_template_are_found_again():
    rng = np.random.default_rng(3)
    template = lattice_template_m(32, SPACING)
    order = rng.permutation(32)
    placed = rotation(template, math.radians(40.0))[order] + [120.0, -35.0]
    slots = assign_slots(placed, template)
    np.testing.assert_allclose(slots, placed - placed.mean(axis=0), atol=1e-6)


def lattice_ne(points, active=None, state=None, max_speed=math.inf):
    n = len(points)
    lat, lon, _ = FRAME.to_geodetic(points[:, 0], points[:, 1], np.zeros(n))
    unit, dist = unit_and_distance(np.asarray(points, float))
    act = np.ones(n, bool) if active is None else np.asarray(active)
    gains = LatticeGains(SPACING, 0.15)
    return lattice_velocity_ne(
        dist, unit, lat, lon, act, gains=gains, state=state or LatticeState(), max_speed_m_s=max_speed
    )


def test_the_lattice_at_rest_does_not_move_a_stretched_one_contracts_and_the_centre_stays():
    rest = rotation(lattice_template_m(16, SPACING), 0.3) + [10.0, 20.0]
    v, state = lattice_ne(rest)
    np.testing.assert_allclose(v, 0.0, atol=1e-6)
    stretched = 1.2 * (rest - rest.mean(axis=0))
    v, _ = lattice_ne(stretched, state=state)
    assert np.all(np.einsum("ij,ij->i", v, stretched) <= 1e-9)  # inward, or not at all (the centre)
    assert np.einsum("ij,ij->i", v, stretched).sum() < -1.0
    np.testing.assert_allclose(v.sum(axis=0), 0.0, atol=1e-9)  # no centre motion: goto/track add to it


def test_two_vehicles_that_are_no_edge_but_too_close_are_pushed_apart():
    rest = lattice_template_m(8, SPACING)
    _, state = lattice_ne(rest)
    i, j = (int(k) for k in np.argwhere(~np.isfinite(state.edge_m) & ~np.eye(8, dtype=bool))[0])  # no edge
    crowded = rest.copy()
    crowded[j] = crowded[i] + [-3.0, 0.0]  # j 3 m south of i: only the i-j term of i's velocity changes
    v, _ = lattice_ne(crowded, state=state)
    np.testing.assert_allclose(v[i], [0.15 * (SPACING - 3.0), 0.0], atol=1e-6)  # i pushed north, away


def test_the_slots_are_assigned_again_when_a_vehicle_leaves():
    rest = lattice_template_m(7, SPACING)
    _, state = lattice_ne(rest)
    assert state.members == (True,) * 7
    active = np.array([True] * 6 + [False])
    v, again = lattice_ne(rest, active=active, state=state)
    assert again.members == tuple(active) and np.isnan(again.slot_ne_m[6]).all()
    assert np.all(v[6] == 0.0)
    six = again.slot_ne_m[:6]
    assert np.allclose(np.sort(np.linalg.norm(six[:, None] - six[None], axis=-1).ravel())[6:],
                       np.sort(np.linalg.norm(lattice_template_m(6, SPACING)[:, None]
                                              - lattice_template_m(6, SPACING)[None], axis=-1).ravel())[6:])


def test_forming_flies_straight_synchronous_paths_that_keep_their_distance():
    """From a row 4 m apart to the 5 m lattice: no pair closer than a b / sqrt(a^2 + b^2) = 3.12 m
    (Turpin et al. 2014), every vehicle on a straight line to its slot, the fastest at the limit."""
    points = np.column_stack([np.zeros(16), 4.0 * np.arange(16)])
    v, state = lattice_ne(points, max_speed=5.0)
    assert state.forming
    goal = state.slot_ne_m + points.mean(axis=0)
    closest, steps = np.inf, 0
    while state.forming and steps < 2000:
        to_slot = goal - points
        cross = to_slot[:, 0] * v[:, 1] - to_slot[:, 1] * v[:, 0]
        sine = cross / np.maximum(np.linalg.norm(to_slot, axis=1) * np.linalg.norm(v, axis=1), 1e-9)
        assert np.abs(sine).max() < 1e-4 and np.all(np.einsum("ij,ij->i", to_slot, v) >= 0)  # straight at it
        assert np.linalg.norm(v, axis=1).max() <= 5.0 + 1e-9
        points = points + 0.05 * v
        closest = min(closest, unit_and_distance(points)[1][np.triu_indices(16, 1)].min())
        v, state = lattice_ne(points, state=state, max_speed=5.0)
        steps += 1
    assert not state.forming and closest >= 4 * 5 / math.hypot(4, 5)
    assert np.abs(points - goal).max() < 0.25 * SPACING


def test_the_formations_pair_distances_at_rest_by_law():
    potential = SwarmGains(0.1, 1.5, 50.0, 1.0, 5.0)
    square = formation_pair_distances_m(4, potential)
    np.testing.assert_allclose(square, [10.314] * 4 + [14.586] * 2, atol=1e-3)
    lattice = control_params(load_config(MANY)).swarm
    d = formation_pair_distances_m(16, lattice)
    assert len(d) == 120 and d[0] == pytest.approx(SPACING)


@pytest.mark.parametrize("n", [4, 8, 16, 32, 64])
def test_tracking_keeps_the_thesis_gain_for_any_n(n):
    """Eq. 4.14's double sum scaled by 12 / (N (N - 1)): the gain at the centre stays ~2 /s."""
    slots = lattice_template_m(n, SPACING) if n > 4 else np.array([[1, 1], [1, -1], [-1, -1], [-1, 1]]) * 5.157
    unit, _ = unit_and_distance(slots)

    def p(body):
        ranges = np.hypot(np.linalg.norm(slots - body, axis=1), 5.0)
        return tracking_proportional_ne(ranges, unit, 4.0) * tracking_pair_scale(n)

    gain = (p(np.array([0.01, 0.0])) - p(np.array([-0.01, 0.0])))[0] / 0.02
    assert 1.4 < gain < 2.1
    assert tracking_pair_scale(4) == tracking_pair_scale(3) == 1.0


def test_a_pair_beyond_uwb_range_uses_gnss_and_a_near_one_uwb():
    points = np.array([[0.0, 0.0], [0.0, 5.0], [0.0, 150.0]])
    lat, lon, _ = FRAME.to_geodetic(points[:, 0], points[:, 1], np.zeros(3))
    uwb = np.full((3, 3), np.nan)
    uwb[0, 1] = uwb[1, 0] = 5.3  # UWB says 5.3 m; GNSS 5.0 m
    state = FleetState(lat, lon, np.full(3, 5.0), np.zeros(3), uwb, gnss_distance_matrix_m(lat, lon),
                       np.full(3, np.nan), np.ones(3, bool))
    distance, fallback = pair_distances_m(state)
    assert distance[0, 1] == pytest.approx(5.3) and not fallback[0, 1]
    assert distance[0, 2] == pytest.approx(150.0, abs=1e-3) and fallback[0, 2] and fallback[1, 2]


def test_the_simulated_uwb_does_not_reach_beyond_its_range():
    """[sim] uwb_max_range_m, 100 m by default (an assumed reach: fleetctl/sim/sensors.py says why)."""
    assert default_config().sim.uwb_max_range_m == 100.0
    assert "uwb_max_range_m = 100.0" in (ROOT / "configs" / "sim.toml").read_text(encoding="utf-8")
    raw = {"swarm": {"law": "lattice"}, "sim": {"vehicles": 8, "uwb_max_range_m": 12.0}}
    fleet = build_sim_fleet(config_from_mapping(raw, "t"), "line", "far", 1)
    frame = fleet.sensors.frame()
    pos = fleet.world.pos_ned_m
    true = np.linalg.norm(pos[:, None] - np.vstack([pos, fleet.world.body_pos_ned_m])[None], axis=-1)
    measured = np.isfinite(frame.uwb_m[:, : true.shape[1]])
    assert measured[true <= 12.0].sum() > 8 and not measured[true > 12.0].any()


def test_gnss_pair_distances_leave_out_a_vehicle_without_a_position():
    """One GNSS distance matrix for the laws and preflight (control.geometry): NaN for a vehicle
    with no fix, the others' distances unchanged."""
    points = np.array([[0.0, 0.0], [0.0, 5.0], [30.0, 0.0]])
    lat, lon, _ = FRAME.to_geodetic(points[:, 0], points[:, 1], np.zeros(3))
    full = gnss_distance_matrix_m(lat, lon)
    lat[1] = np.nan
    part = gnss_distance_matrix_m(lat, lon)
    assert np.isnan(part[1]).all() and np.isnan(part[:, 1]).all()
    assert part[0, 2] == pytest.approx(full[0, 2], abs=1e-6) == pytest.approx(30.0, abs=1e-3)


# --- the fleet file ----------------------------------------------------------------------------


def test_the_default_is_still_the_thesis_potential():
    config = default_config()
    assert config.swarm.law == "potential"
    swarm = control_params(config).swarm
    assert swarm.law == "potential" and swarm.lattice is None and (swarm.a, swarm.b, swarm.c) == (0.1, 1.5, 50.0)


def test_sim_many_differs_from_the_defaults_only_in_law_spacing_and_vehicles():
    raw = tomllib.loads(MANY.read_text(encoding="utf-8"))
    assert raw == {"swarm": {"law": "lattice", "spacing_m": 5.0}, "sim": {"vehicles": 16}}
    config, built_in = load_config(MANY), default_config()
    for section in ("mission", "target", "track", "yaw", "safety"):
        assert getattr(config, section) == getattr(built_in, section)
    mine, theirs = config.swarm, built_in.swarm
    different = {f.name for f in fields(mine) if getattr(mine, f.name) != getattr(theirs, f.name)}
    assert different == {"law"} and config.swarm.spacing_m == built_in.swarm.spacing_m == SPACING


@pytest.mark.parametrize("n", range(2, 65))
def test_sim_many_loads_for_any_n(n):
    raw = tomllib.loads(MANY.read_text(encoding="utf-8"))
    raw["sim"]["vehicles"] = n
    config = config_from_mapping(raw, "sim-many.toml")
    assert len(config.vehicle_ids) == n and 0.8 * config.swarm.spacing_m >= config.safety.min_separation_m


def write(tmp_path, text):
    path = tmp_path / "fleet.toml"
    path.write_text(text, encoding="utf-8")
    return path


def test_a_potential_beyond_seven_vehicles_is_refused_at_load_with_the_fix(tmp_path):
    """Beyond 7 vehicles the potential's N-gon is not what flies (config/formation.py: measured,
    8 pack one inside the ring, 10 come to 1.39 m, 16 collapse onto the floor): refused, whatever
    min_separation_m says, with the fix."""
    assert POTENTIAL_MAX_N == 7
    for n, safety in ((8, ""), (32, ""), (16, "[safety]\nmin_separation_m = 0.0002\nseparation_floor_m = 0.0001\n")):
        path = write(tmp_path, f"[sim]\nvehicles = {n}\n{safety}")
        with pytest.raises(ConfigError) as err:
            load_config(path)
        text = str(err.value)
        assert text.startswith(f"{path}: [swarm] law: the potential (a = 0.1, b = 1.5, c = 50) keeps no spacing "
                               f"with {n} vehicles: beyond 7 it packs vehicles inside its ring") and "\n" not in text
        assert "10 vehicles come to 1.39 m, 16 collapse onto the 1 m separation floor" in text
        assert text.endswith("; fly law = \"lattice\" with spacing_m >= " + ("2.5" if not safety else "0.00025")
                             + " (as configs/sim-many.toml), or at most 7 vehicles with the potential")
    assert load_config(write(tmp_path, "[sim]\nvehicles = 7\n")).swarm.law == "potential"


def test_a_potential_whose_n_gon_is_tighter_than_the_separation_is_refused_with_the_n_that_fits(tmp_path):
    path = write(tmp_path, "[sim]\nvehicles = 7\n[safety]\nmin_separation_m = 7\n")  # the 7-gon's side: 6.75 m
    with pytest.raises(ConfigError) as err:
        load_config(path)
    assert str(err.value) == (
        f"{path}: [swarm] law: the potential (a = 0.1, b = 1.5, c = 50) packs 7 vehicles to 6.75 m (the 7-gon at "
        "equilibrium, eq. 4.10), below [safety] min_separation_m = 7 m; fly law = \"lattice\" with spacing_m >= "
        "8.75 (as configs/sim-many.toml), or at most 6 vehicles with this potential")


def test_generated_fleet_files_fly_the_lattice_beyond_seven_vehicles():
    """fleetctl emulate (and fleetctl sitl) write the fleet file: for more than 7 vehicles it must
    load, so it names the lattice law; up to 7 it stays the thesis's default."""
    for n, law in ((4, "potential"), (7, "potential"), (8, "lattice"), (16, "lattice")):
        config = config_from_mapping(tomllib.loads(emulated_fleet_toml(n, 14540)), "emulate")
        assert (len(config.vehicles), config.swarm.law, config.swarm.spacing_m) == (n, law, SPACING)


def test_a_lattice_too_tight_for_the_separation_guard_is_refused(tmp_path):
    path = write(tmp_path, '[swarm]\nlaw = "lattice"\nspacing_m = 2.4\n[sim]\nvehicles = 16\n')
    tight = (r"\[swarm\] spacing_m: the lattice holds pairs down to 0.8 x spacing_m = 1.92 m, "
             r"below \[safety\] min_separation_m = 2 m; expected spacing_m >= 2.5")
    with pytest.raises(ConfigError, match=tight):
        load_config(path)
    fence = write(tmp_path, '[swarm]\nlaw = "lattice"\nspacing_m = 30\n[safety]\ngeofence_radius_m = 100\n'
                            '[sim]\nvehicles = 64\n')
    with pytest.raises(ConfigError, match=r"geofence_radius_m: expected more than the radius of the 64-vehicle"):
        load_config(fence)
    with pytest.raises(ConfigError, match="law: expected one of lattice, potential, got 'flock'"):
        load_config(write(tmp_path, '[swarm]\nlaw = "flock"\n'))


def test_the_command_line_exits_2_on_a_packing_fleet_file(tmp_path):
    path = write(tmp_path, "[sim]\nvehicles = 40\n")
    result = CliRunner().invoke(app, ["hover", "--sim", "-c", str(path), "--log", str(tmp_path / "f.jsonl")])
    assert result.exit_code == 2
    assert "[swarm] law: the potential" in result.output and "keeps no spacing with 40 vehicles" in result.output
    assert not (tmp_path / "f.jsonl").exists()


# --- flights -----------------------------------------------------------------------------------


def many(n, **sections):
    raw = tomllib.loads(MANY.read_text(encoding="utf-8"))
    raw["sim"]["vehicles"] = n
    for name, keys in sections.items():
        raw[name] = {**raw.get(name, {}), **keys}
    return raw


def flight(tmp_path_factory, n, mode="hover", scenario="hover", *, seed=1, duration_s=60.0, goal=None, start="far",
           **sections):
    """Fly configs/sim-many.toml with ``n`` vehicles (and ``sections`` replaced); the log."""
    config = config_from_mapping(many(n, **sections), "sim-many.toml")
    fleet = build_sim_fleet(config, scenario, start, seed)
    path = tmp_path_factory.mktemp("formation") / "flight.jsonl"
    origin = {"lat": config.sim.origin_lat, "lon": config.sim.origin_lon}
    with FlightLogWriter(path) as log:
        handle = FleetHandle(fleet.vehicles, fleet.sensors, fleet.clock, "sim", origin=origin, truth=fleet.truth)
        asyncio.run(Mission(handle, config, FlightPlan(goal or Goal(mode), duration_s), log).run())
    return read_flight_log(path)


def distances(arr):
    pos = arr.pos_ned_m[:, :, :2]
    d = np.linalg.norm(pos[:, :, None] - pos[:, None], axis=-1)
    n = pos.shape[1]
    d[:, np.arange(n), np.arange(n)] = np.inf
    return d


def assert_formation_held(log, window_s=30.0):
    texts = [e["text"] for e in log.events]
    assert not [t for t in texts if "apart" in t or "floor" in t], texts  # no separation event, ever
    assert distances(flight_arrays(log, phase=None)).min() >= MIN_SEP
    arr = flight_arrays(log)
    nn = distances(arr)[arr.t_s >= arr.t_s[-1] - window_s].min(axis=2)
    assert np.abs(nn / SPACING - 1).max() <= 0.10  # every vehicle's nearest neighbour within 10 %
    assert nn.min() >= 0.8 * SPACING


# one seed a size here; seeds 1-3 of every size fly in ``python -m bench.formations`` (docs/results.md, "any N")
@pytest.mark.parametrize(("n", "seed"), [(8, 1), (16, 2), (32, 2), (64, 3)])
def test_hover_from_far_holds_the_spacing(tmp_path_factory, n, seed):
    log = flight(tmp_path_factory, n, seed=seed, duration_s=45.0 if n == 64 else 60.0)  # 64: ~0.7 s a second
    assert len(log.ticks[0]["vehicles"]) == n
    assert any(e["text"] == "mission ended (duration); end action: land" for e in log.events)
    assert_formation_held(log)
    summary = summarize(log, SummaryWindows(window_s=30.0))  # fleetctl report judges the pairs against the lattice
    assert summary.expected_distances_m[0] == pytest.approx(SPACING) and summary.distance_error_max_m < 0.3


@pytest.mark.parametrize(("start", "n"), [("square", 16), ("line", 16), ("line", 3)])
def test_hover_from_the_other_starts_holds_the_spacing(tmp_path_factory, start, n):
    """From a ring (the default start) or a row, every vehicle must cross the fleet to its slot:
    the forming phase's straight synchronous paths keep them apart (control/lattice.py)."""
    log = flight(tmp_path_factory, n, start=start)
    assert len(log.ticks[0]["vehicles"]) == n
    assert any(e["text"] == "mission ended (duration); end action: land" for e in log.events)
    assert_formation_held(log)


def test_hover_with_a_short_uwb_reach_ranges_near_pairs_and_falls_back_to_gnss_for_far_ones(tmp_path_factory):
    # the 16-lattice is ~19 m across
    log = flight(tmp_path_factory, 16, seed=4, duration_s=50.0, sim={"uwb_dropout_prob": 0.0, "uwb_max_range_m": 12.0})
    assert_formation_held(log)
    last = [t for t in log.ticks if t["phase"] == "mission"][-1]
    ranged = {(i, j) for i, j, _ in last["uwb"]["pairs"]}
    pos = np.array([[v["n"], v["e"]] for v in last["truth"]["vehicles"]])
    d = np.linalg.norm(pos[:, None] - pos[None], axis=-1)
    near = {(i, j) for i in range(16) for j in range(i + 1, 16) if d[i, j] < 11.0}
    far = {(i, j) for i in range(16) for j in range(i + 1, 16) if d[i, j] > 13.0}
    assert near <= ranged and not (far & ranged) and far


def test_sixteen_track_the_line_with_no_steady_error(tmp_path_factory):
    log = flight(tmp_path_factory, 16, "track", "line", duration_s=90.0)
    arr = flight_arrays(log)
    assert tracking_error_m(arr)[arr.t_s >= arr.t_s[-1] - 10.0].mean() < 0.1
    assert_formation_held(log)


def test_sixteen_track_the_circle_with_a_bounded_error(tmp_path_factory):
    log = flight(tmp_path_factory, 16, "track", "circle", duration_s=60.0)
    arr = flight_arrays(log)
    err = tracking_error_m(arr)[arr.t_s - arr.t_s[0] >= 30.0]
    assert err.max() < 0.5 and err.mean() > 0.02  # bounded, and (no derivative term) not zero
    assert_formation_held(log)


def test_thirty_two_go_to_a_point_50_m_away(tmp_path_factory):
    lat, lon, _ = FRAME.to_geodetic(50.0, 0.0, 0.0)
    log = flight(tmp_path_factory, 32, "goto", duration_s=300.0, goal=Goal("goto", float(lat), float(lon)))
    texts = [e["text"] for e in log.events]
    assert "mission ended (arrived); end action: land" in texts
    arr = flight_arrays(log)
    assert np.linalg.norm(arr.pos_ned_m[-1, :, :2].mean(axis=0) - [50.0, 0.0]) < 1.2
    assert not [t for t in texts if "apart" in t or "floor" in t]
    d = distances(arr)
    assert d.min() >= MIN_SEP
    formed = arr.t_s - arr.t_s[0] >= 20.0  # on the way, once formed: no pair below 0.8 x spacing
    assert d[formed].min() >= 0.8 * SPACING


def test_sim_many_as_shipped_through_the_command_line(fly):
    log = fly("hover", "-c", str(MANY), "--start", "far", "--seed", "5", "--duration", "45")
    assert log.header["config"]["swarm"]["law"] == "lattice" and len(log.ticks[0]["vehicles"]) == 16
    assert_formation_held(log)
