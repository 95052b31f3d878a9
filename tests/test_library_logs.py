"""MAVSDK's warnings during a flight: into the flight log at a bounded rate, not onto the screen."""

import logging

from fleetctl.flight.library_logs import LibraryLine, captured_library_logs


class Clock:
    def __init__(self):
        self.t = 0.0

    def __call__(self):
        return self.t


def test_a_flood_of_one_warning_becomes_one_line_now_and_one_count_per_window(caplog):
    clock = Clock()
    with captured_library_logs(("mavsdk",), window_s=10.0) as logs:
        logs._clock = clock
        log = logging.getLogger("mavsdk")
        for k in range(200):  # 20 a second for 10 s, as MAVSDK did with one PX4 killed
            clock.t = k * 0.05
            log.warning("Sending message failed")
        log.error("Connection timed out")
        assert logs.drain() == [
            LibraryLine("mavsdk", "warning", "Sending message failed"),
            LibraryLine("mavsdk", "error", "Connection timed out"),
        ]
        assert logs.drain() == []  # the window is still open
        clock.t = 10.0
        assert logs.drain() == [LibraryLine("mavsdk", "warning", "Sending message failed", repeats=199)]
        log.debug("Discovered component")  # below WARNING: not kept
        assert logs.drain() == []
    assert caplog.records == []  # nothing went on to the root logger (the screen)
    logger = logging.getLogger("mavsdk")
    assert logger.propagate and not logger.handlers  # the logger is as it was
    logger.warning("after the flight")
    assert [r.getMessage() for r in caplog.records] == ["after the flight"]
