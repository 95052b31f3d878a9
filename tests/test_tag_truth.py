"""Judging a flight by the body's true path from outside its log (``fleetctl sitl --uwb``'s
``tag.jsonl``), checked on a simulated flight whose log holds the truth: the path written from that
truth at ``started + t`` must give the truth's own tracking error, in ``flight_arrays(log, body=...)``
and in ``fleetctl report --body-path`` of the same log with its truth taken out."""

from __future__ import annotations

import json
from datetime import datetime

import numpy as np
import pytest
from typer.testing import CliRunner

from fleetctl.analysis.arrays import flight_arrays, log_frame, tracking_error_m
from fleetctl.analysis.body_path import read_body_path
from fleetctl.analysis.metrics import SummaryWindows, summarize
from fleetctl.analysis.target_estimates import localization_error_m, target_track
from fleetctl.cli import app
from fleetctl.config import ConfigError

pytestmark = pytest.mark.xdist_group("tag-truth")  # one worker flies the line they share once


def write_tag_path(flight, path, shift_s=0.0):
    """The simulator's body as fleetctl sitl writes its tag: wall-clock time, lat, lon."""
    arr = flight_arrays(flight)
    started = datetime.fromisoformat(flight.header["started"]).timestamp()
    lat, lon, _ = log_frame(flight).to_geodetic(*arr.target_ned_m.T)
    with path.open("w") as f:
        for t, la, lo in zip(arr.t_s, lat, lon, strict=True):
            f.write(json.dumps({"wall_s": started + t + shift_s, "t_s": t, "lat": la, "lon": lo}) + "\n")
    return tracking_error_m(arr)


def judged(flight, path):
    """(mission seconds, centre -> body, estimate -> body) against the path in ``path``."""
    arr = flight_arrays(flight, body=read_body_path(path))
    return arr.t_s - arr.t_s[0], tracking_error_m(arr), localization_error_m(arr, target_track(flight))


def test_the_tag_path_at_started_plus_t_gives_the_truths_tracking_error(fly, tmp_path):
    flight = fly("track", "--scenario", "line", "--duration", "15")
    truth_error = write_tag_path(flight, tmp_path / "tag.jsonl")
    t, centre, estimate = judged(flight, tmp_path / "tag.jsonl")
    assert t[0] == 0.0 and t[-1] == pytest.approx(15.0, abs=0.1)
    assert centre == pytest.approx(truth_error, abs=1e-3)
    assert np.nanmean(estimate[t >= 10.0]) < 0.1  # the localizer's estimate is on the body
    # a path 0.25 s late (the log's clock off by that much) puts the body 0.25 m off at 1 m/s
    write_tag_path(flight, tmp_path / "late.jsonl", shift_s=0.25)
    t, _, late = judged(flight, tmp_path / "late.jsonl")
    assert np.nanmean(late[t >= 10.0]) == pytest.approx(0.25, abs=0.05)


def test_ticks_the_path_does_not_cover_have_no_error_and_a_bad_line_is_named(fly, tmp_path):
    flight = fly("track", "--scenario", "line", "--duration", "15")
    write_tag_path(flight, tmp_path / "tag.jsonl")
    lines = (tmp_path / "tag.jsonl").read_text().splitlines()
    (tmp_path / "half.jsonl").write_text("\n".join(lines[: len(lines) // 2]) + "\n")
    _, centre, _ = judged(flight, tmp_path / "half.jsonl")
    assert np.isfinite(centre[: len(lines) // 2 - 5]).all()
    assert np.isnan(centre[len(lines) // 2 + 5 :]).all()
    (tmp_path / "bad.jsonl").write_text(lines[0] + "\n" + '{"wall_s": 1.0, "lat": 45.0}\n')
    with pytest.raises(ConfigError, match=r"bad\.jsonl:2: not a body path record \(KeyError: 'lon'\)"):
        read_body_path(tmp_path / "bad.jsonl")


def test_report_with_a_body_path_gives_the_tracking_error_of_a_log_without_truth(fly, tmp_path):
    flight = fly("track", "--scenario", "circle", "--duration", "25")
    write_tag_path(flight, tmp_path / "tag.jsonl")
    with_truth = summarize(flight, SummaryWindows(settle_s=15.0))
    bare = tmp_path / "bare.jsonl"  # as a flight on PX4 logs it: no simulator truth
    lines = [json.loads(line) for line in flight.path.read_text().splitlines()]
    bare.write_text("".join(json.dumps({k: v for k, v in r.items() if k != "truth"}) + "\n" for r in lines))
    runner = CliRunner()
    plain = runner.invoke(app, ["report", str(bare), "--out", str(tmp_path / "r0")])
    assert plain.exit_code == 0, plain.output
    assert "tracking error, " not in plain.output and "no truth of the body in the log" in plain.output
    # no number, and the way to one (an emulated or PX4 flight's end-of-flight table says the same)
    assert "unknown: no truth of the body in the log (fleetctl report LOG --body-path TRUTH.jsonl" in plain.output
    judged = runner.invoke(
        app, ["report", str(bare), "--out", str(tmp_path / "r1"), "--body-path", str(tmp_path / "tag.jsonl")]
    )
    assert judged.exit_code == 0, judged.output
    assert f"the path in {tmp_path / 'tag.jsonl'}" in judged.output
    # a 25 s mission's steady state is its last third
    row = next(line for line in judged.output.splitlines() if "tracking error, last 8.3 s" in line)
    mean = float(row.split("mean ")[1].split(" m")[0])
    # the centre from the vehicles' RTK fixes instead of their truth: within a few centimetres
    assert mean == pytest.approx(with_truth.tracking_error_mean_m, abs=0.03)
    missing = runner.invoke(app, ["report", str(bare), "--body-path", str(tmp_path / "none.jsonl")])
    assert missing.exit_code == 2 and "none.jsonl: cannot read the body's path" in missing.output
