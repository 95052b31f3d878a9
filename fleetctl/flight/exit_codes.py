"""The exit codes of the flying commands (``hover``, ``goto``, ``track``), one rule for all.

0 is said only of a flight that ended as planned: the mission ran its course (a goto arrived), and
every vehicle is landed and disarmed, or holding for ``end_action = "hold"``. A vehicle left in the
air, armed or unknown outranks every other ending: the operator must see it first.
"""

from __future__ import annotations

from enum import IntEnum

__all__ = ["ExitCode", "flight_exit_code"]


class ExitCode(IntEnum):
    PLANNED = 0  # the flight ended as planned
    NOT_AS_PLANNED = 1  # refused or aborted (arm, offboard, preflight), a failsafe, a timeout, a goto not arrived
    BAD_INPUT = 2  # bad arguments or fleet file (typer's usage errors are 2 too)
    NOT_DOWN = 3  # at the end a vehicle is in the air, armed, or unknown: see the end report
    INTERRUPTED = 130  # the operator's Ctrl-C or SIGTERM, every vehicle down


def flight_exit_code(reason: str, goto: bool, vehicles_as_planned: bool) -> ExitCode:
    """The code for a flight that began: ``reason`` is the mission's end reason (``"aborted"`` when
    it could not start or go on), ``vehicles_as_planned`` what the end report found."""
    if not vehicles_as_planned:
        return ExitCode.NOT_DOWN
    if reason == "interrupted":
        return ExitCode.INTERRUPTED
    if reason == "arrived" or (reason == "duration" and not goto):
        return ExitCode.PLANNED
    return ExitCode.NOT_AS_PLANNED
