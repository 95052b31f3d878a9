"""Figures of a large fleet: beyond 12 vehicles (or pairs) one legend entry for all of them and a
colour map by index, a legend inside the figure, at most four pair-distance panels."""

import numpy as np
import pytest
from typer.testing import CliRunner

from fleetctl.analysis.arrays import pair_distances_m
from fleetctl.analysis.figure_style import MAX_LEGEND_SERIES
from fleetctl.analysis.figures_time import WORST_PAIRS
from fleetctl.analysis.flight_report import analyze
from fleetctl.cli import app
from fleetctl.flightlog import read_flight_log

pytestmark = pytest.mark.xdist_group("figures-many")  # one worker renders the module's fleet once

N = 13  # the first fleet size past MAX_LEGEND_SERIES; 64 renders the same way (docs/report.md)


@pytest.fixture(scope="module")
def many_figures(tmp_path_factory):
    from fleetctl.analysis.figures import build_figures

    folder = tmp_path_factory.mktemp("many")
    fleet = folder / "many.toml"
    fleet.write_text(f'[swarm]\nlaw = "lattice"\nspacing_m = 5.0\n\n[sim]\nvehicles = {N}\n')
    log = folder / "many.jsonl"
    result = CliRunner().invoke(app, ["track", "--sim", "-c", str(fleet), "--duration", "12", "--log", str(log)])
    assert result.exit_code == 0, result.output
    report = analyze(read_flight_log(log))
    return build_figures(report) | {"report": report}


def labels(ax):
    legend = ax.get_legend()
    return [t.get_text() for t in legend.get_texts()] if legend else []


def test_many_vehicles_share_one_legend_entry_and_a_colour_map(many_figures):
    assert N > MAX_LEGEND_SERIES
    ax = many_figures["trajectories"].axes[0]
    assert labels(ax) == [f"{N} vehicles,\nv0 (dark) to v{N - 1} (light)", "body (estimate)", "body (truth)",
                          "start", "end"]
    paths = [line for line in ax.get_lines() if len(line.get_xdata()) > 1 and line.get_label().startswith("_v")]
    assert [line.get_label() for line in paths] == [f"_v{k}" for k in range(N)]
    colours = {tuple(line.get_color()) for line in paths}
    assert len(colours) == N  # every vehicle its own colour of the map
    assert labels(many_figures["heading_error"].axes[0])[0] == f"{N} vehicles,\nv0 (dark) to v{N - 1} (light)"


def test_many_pairs_errors_are_a_distribution_and_the_worst_pairs_named(many_figures):
    report, fig = many_figures["report"], many_figures["pair_errors"]
    pairs = N * (N - 1) // 2
    assert len(report.drawn_pairs) == pairs
    named = labels(fig.axes[0])
    assert named[:3] == [f"all {pairs} pairs, min to max", "middle half of the pairs", "median pair"]
    # the worst pairs: those of the largest |d - d_eq| in the steady state, in that order
    dist = pair_distances_m(report.mission)[2][:, [p.k for p in report.drawn_pairs]]
    err = np.abs(dist - [p.expected_m for p in report.drawn_pairs])[report.mission.t_s >= report.mission.t_s[-1]
                                                                    - report.summary.steady_s]
    worst = np.argsort(-err.max(axis=0))[:WORST_PAIRS]
    pair = report.drawn_pairs
    assert named[3:] == [f"{pair[k].a}-{pair[k].b} (worst {q + 1})" for q, k in enumerate(worst)]
    assert len(fig.axes[0].get_lines()) == 1 + WORST_PAIRS + 1  # the median, the worst, the zero line


def test_every_legend_fits_inside_its_figure_and_outside_its_axes(many_figures):
    for name, fig in many_figures.items():
        if name == "report":
            continue
        fig.canvas.draw()  # the constrained layout places the legends at drawing, as when saved
        renderer = fig.canvas.get_renderer()
        page = fig.bbox
        for ax in fig.axes:
            legend = ax.get_legend()
            if legend is None:
                continue
            box = legend.get_window_extent(renderer)
            assert page.x0 <= box.x0 and box.x1 <= page.x1 and page.y0 <= box.y0 and box.y1 <= page.y1, name
            assert box.x0 >= ax.get_window_extent(renderer).x1, name


def test_a_large_formation_shows_its_four_shortest_pair_lengths(many_figures):
    axes = many_figures["pair_distances"].axes
    assert [ax.get_ylabel() for ax in axes] == ["side [m]", "diagonal 1 [m]", "diagonal 2 [m]", "diagonal 3 [m]"]
    assert axes[0].get_title().startswith("Pair distances (the 4 shortest of ")
    assert labels(axes[0])[1] == "equilibrium 5.000 m"  # the lattice's spacing
