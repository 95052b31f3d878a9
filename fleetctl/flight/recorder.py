"""Each tick to the flight log: what the loop saw and sent, the body's estimated position (track:
the estimate ``inputs.py`` made for the laws this tick), the truth (simulator), the loop's timing."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from fleetctl.control.goal import Goal, Mode
from fleetctl.control.step import ControlOutput, LawState
from fleetctl.estimation.localization import estimate_record
from fleetctl.flight.inputs import TickInputs
from fleetctl.flight.tick_record import tick_record
from fleetctl.flightlog import FlightLogWriter, rounded

__all__ = ["TickRecorder"]


class TickRecorder:
    def __init__(
        self,
        log: FlightLogWriter,
        ids: list[str],
        goal: Goal,
        truth: Callable[[], dict[str, Any]] | None = None,
        on_tick: Callable[[dict[str, Any]], None] | None = None,
    ) -> None:
        self.log = log
        self.ids = ids
        self.goal = goal
        self.truth = truth
        self.on_tick = on_tick

    def record(
        self,
        t_s: float,
        phase: str,
        inputs: TickInputs,
        output: ControlOutput | None,
        sent: LawState | None,
        *,
        late_ms: float,
        compute_ms: float,
    ) -> None:
        """``sent``: the laws' state whose commands went out this tick, None when none did."""
        record = tick_record(
            t_s=t_s,
            phase=phase,
            ids=self.ids,
            telemetry=inputs.telemetry,
            state=inputs.state,
            output=output,
            commands=sent,
            target_estimate=self._estimate(inputs),
            late_ms=late_ms,
            compute_ms=compute_ms,
        )
        if output is not None and self.goal.mode is Mode.GOTO:
            record["goal_distance"] = rounded(output.goal_distance_m, 3)
        if self.goal.mode is Mode.TRACK:
            record["track_law"] = output.tracking_law if output is not None else None
            record["track_distrust"] = (output.tracking_distrust or None) if output is not None else None
        if self.truth is not None:
            record["truth"] = self.truth()
        self.log.tick(record)
        if self.on_tick is not None:
            self.on_tick(record)

    def _estimate(self, inputs: TickInputs) -> dict[str, float | None] | None:
        """The body's estimate the laws saw this tick, as the log's ``target_estimate``."""
        if inputs.origin_frame is None or self.goal.mode is not Mode.TRACK:
            return None
        return estimate_record(inputs.target_estimate, inputs.origin_frame)
