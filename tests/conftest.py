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


class Flights:
    """``fleetctl <args> --sim``, flown once per argument list (per worker: tests/shared_flights.py)."""

    def __init__(self, tmp_path_factory: pytest.TempPathFactory) -> None:
        self._factory = tmp_path_factory
        self._flown: dict[tuple[str, ...], tuple[FlightLog, str]] = {}

    def __call__(self, *args: str) -> FlightLog:
        """The flight log."""
        return self._fly(args)[0]

    def output(self, *args: str) -> str:
        """What the command printed (stdout and stderr)."""
        return self._fly(args)[1]

    def _fly(self, args: tuple[str, ...]) -> tuple[FlightLog, str]:
        if args not in self._flown:
            path: Path = self._factory.mktemp("flight") / "flight.jsonl"
            result = CliRunner().invoke(app, [*args, "--sim", "--log", str(path)])
            assert result.exit_code == 0, result.output
            self._flown[args] = read_flight_log(path), result.output
        return self._flown[args]


@pytest.fixture(scope="session")
def fly(tmp_path_factory) -> Flights:
    """Fly ``fleetctl <args> --sim`` once per argument list: ``fly(*args)`` is its flight log,
    ``fly.output(*args)`` what it printed."""
    return Flights(tmp_path_factory)
