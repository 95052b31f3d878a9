"""The simulator flights that several test modules judge, and the xdist group that flies each once.

``fly`` (conftest.py) caches a flight per argument list, but per process: under pytest-xdist every
worker has its own cache, and a flight judged by tests on three workers was flown three times.
The tests that judge these flights are one ``xdist_group``, so one worker flies each of them once.
"""

import pytest

SHARED_FLIGHTS = pytest.mark.xdist_group("shared-sim-flights")


def hover_from(start: str) -> tuple[str, ...]:
    return ("hover", "--start", start, "--duration", "60")


def broken_from(start: str) -> tuple[str, ...]:
    return ("track", "--scenario", "broken", "--start", start, "--duration", "60")


TRACK = {  # thesis chapter 5.2's tracking scenarios, from the square start unless named
    "line": ("track", "--scenario", "line", "--duration", "90"),
    "broken": broken_from("square"),
    "circle": ("track", "--scenario", "circle", "--duration", "60"),
    "random": ("track", "--scenario", "random", "--duration", "60"),
    "broken-far": broken_from("far"),
}
HOVER_FAR = hover_from("far")
