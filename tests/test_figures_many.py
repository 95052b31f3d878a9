"""Figures of a large fleet: beyond 12 vehicles (or pairs) one legend entry for all of them and a
colour map by index, a legend inside the figure, at most four pair-distance panels."""

import pytest
from typer.testing import CliRunner

from fleetctl.analysis.figure_style import MAX_LEGEND_SERIES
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
    result = CliRunner().invoke(app, ["track", "--sim", "-c", str(fleet), "--duration", "8", "--log", str(log)])
    assert result.exit_code == 0, result.output
    return build_figures(analyze(read_flight_log(log)))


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
    pairs = N * (N - 1) // 2
    assert labels(many_figures["pair_errors"].axes[0]) == [f"{pairs} pairs,\nv0-v1 (dark) to v11-v12 (light)"]
    assert labels(many_figures["heading_error"].axes[0])[0] == f"{N} vehicles,\nv0 (dark) to v{N - 1} (light)"


def test_every_legend_fits_inside_its_figure_and_outside_its_axes(many_figures):
    for name, fig in many_figures.items():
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
