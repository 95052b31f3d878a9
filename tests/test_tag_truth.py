"""Judging a flight by a tag's true path (``fleetctl sitl --uwb``'s ``tag.jsonl``), checked on a
simulated flight whose log holds the truth: the path written from that truth at ``started + t``
must give the truth's own tracking error."""

from __future__ import annotations

import json
from datetime import datetime

import numpy as np
import pytest

from fleetctl.analysis.arrays import flight_arrays, log_frame
from fleetctl.analysis.tag_truth import read_tag_path, tag_tracking


def write_tag_path(flight, path, shift_s=0.0):
    """The simulator's body as fleetctl sitl writes its tag: wall-clock time, lat, lon."""
    arr = flight_arrays(flight)
    started = datetime.fromisoformat(flight.header["started"]).timestamp()
    lat, lon, _ = log_frame(flight).to_geodetic(*arr.target_ned_m.T)
    with path.open("w") as f:
        for t, la, lo in zip(arr.t_s, lat, lon, strict=True):
            f.write(json.dumps({"wall_s": started + t + shift_s, "t_s": t, "lat": la, "lon": lo}) + "\n")
    centre = arr.pos_ned_m[..., :2].mean(axis=1)
    return np.linalg.norm(centre - arr.target_ned_m[:, :2], axis=1)


def test_the_tag_path_at_started_plus_t_gives_the_truths_tracking_error(fly, tmp_path):
    flight = fly("track", "--scenario", "line", "--duration", "15")
    truth_error = write_tag_path(flight, tmp_path / "tag.jsonl")
    tracked = tag_tracking(flight, read_tag_path(tmp_path / "tag.jsonl"))
    assert tracked.t_s[0] == 0.0 and tracked.t_s[-1] == pytest.approx(15.0, abs=0.1)
    assert tracked.centre_m == pytest.approx(truth_error, abs=1e-3)
    assert np.nanmean(tracked.estimate_m[tracked.t_s >= 10.0]) < 0.1  # the localizer's estimate is on the body
    # a path 0.25 s late (the log's clock off by that much) puts the body 0.25 m off at 1 m/s
    write_tag_path(flight, tmp_path / "late.jsonl", shift_s=0.25)
    late = tag_tracking(flight, read_tag_path(tmp_path / "late.jsonl"))
    assert np.nanmean(late.estimate_m[late.t_s >= 10.0]) == pytest.approx(0.25, abs=0.05)


def test_ticks_the_path_does_not_cover_have_no_error_and_a_bad_line_is_named(fly, tmp_path):
    flight = fly("track", "--scenario", "line", "--duration", "15")
    write_tag_path(flight, tmp_path / "tag.jsonl")
    lines = (tmp_path / "tag.jsonl").read_text().splitlines()
    (tmp_path / "half.jsonl").write_text("\n".join(lines[: len(lines) // 2]) + "\n")
    tracked = tag_tracking(flight, read_tag_path(tmp_path / "half.jsonl"))
    assert np.isfinite(tracked.centre_m[: len(lines) // 2 - 5]).all()
    assert np.isnan(tracked.centre_m[len(lines) // 2 + 5 :]).all()
    (tmp_path / "bad.jsonl").write_text(lines[0] + "\n" + '{"wall_s": 1.0, "lat": 45.0}\n')
    with pytest.raises(ValueError, match=r"bad\.jsonl:2: not a tag record"):
        read_tag_path(tmp_path / "bad.jsonl")
