import contextlib
import os
from pathlib import Path

import pytest
from typer.testing import CliRunner

from fleetctl.cli import app
from fleetctl.flightlog import FlightLog, read_flight_log

SUITE_NICE = 10


def pytest_configure(config):
    """The suite runs at nice 10: pytest, its xdist workers and what they start. fleetctl sitl, the
    fleetctl flights that talk to PX4 and PX4's shell clients are raised to -5 where that is allowed
    (root: tests/px4/px4_support.py ``PRIORITY``; PX4's own threads are SCHED_FIFO there already,
    docs/sitl.md). They run in real time beside two workers of lockstep simulator flights that take
    every cycle they are given; a ``px4-listener`` that did not answer in time failed a test's setup.
    Without root every process stays at 10, as even as before."""
    with contextlib.suppress(OSError):
        os.setpriority(os.PRIO_PROCESS, 0, max(SUITE_NICE, os.getpriority(os.PRIO_PROCESS, 0)))


@pytest.fixture(scope="session")
def fly(tmp_path_factory):
    """Fly ``fleetctl <args> --sim`` once per argument list and return its flight log."""
    cache: dict[tuple[str, ...], FlightLog] = {}

    def run(*args: str) -> FlightLog:
        if args not in cache:
            path: Path = tmp_path_factory.mktemp("flight") / "flight.jsonl"
            result = CliRunner().invoke(app, [*args, "--sim", "--log", str(path)])
            assert result.exit_code == 0, result.output
            cache[args] = read_flight_log(path)
        return cache[args]

    return run
