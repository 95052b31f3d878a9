"""Each tick to the flight log: what the loop saw and sent, the body's estimated position (track),
the truth (simulator), the loop's timing."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np

from fleetctl.config import FleetConfig
from fleetctl.control.step import ControlOutput, Goal, LawState
from fleetctl.estimation.localization import LocalizerParams, LocalizerState, estimate_record, estimate_target
from fleetctl.flight.inputs import TickInputs
from fleetctl.flight.tick_record import rounded, tick_record
from fleetctl.flightlog import FlightLogWriter
from fleetctl.geo import LocalFrame

__all__ = ["TickRecorder"]


class TickRecorder:
    def __init__(
        self,
        log: FlightLogWriter,
        ids: list[str],
        config: FleetConfig,
        goal: Goal,
        truth: Callable[[], dict[str, Any]] | None = None,
        on_tick: Callable[[dict[str, Any]], None] | None = None,
    ) -> None:
        self.log = log
        self.ids = ids
        self.goal = goal
        self.truth = truth
        self.on_tick = on_tick
        self.origin_frame: LocalFrame | None = None  # set once the origin is known
        self._loc_params = LocalizerParams.from_config(config)
        self._loc_state = LocalizerState()

    def record(
        self,
        t_s: float,
        phase: str,
        inputs: TickInputs,
        output: ControlOutput | None,
        sent: LawState | None,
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
            target_estimate=self._estimate_target(t_s, inputs),
            late_ms=late_ms,
            compute_ms=compute_ms,
        )
        if output is not None and self.goal.mode == "goto":
            record["goal_distance"] = rounded(output.goal_distance_m, 3)
        if self.truth is not None:
            record["truth"] = self.truth()
        self.log.tick(record)
        if self.on_tick is not None:
            self.on_tick(record)

    def _estimate_target(self, t_s: float, inputs: TickInputs) -> dict[str, float] | None:
        """The body's position from the UWB ranges (``estimation/localization.py``), for the log."""
        if self.origin_frame is None or self.goal.mode != "track":
            return None
        state = inputs.state
        anchors = self.origin_frame.to_ned(state.lat_deg, state.lon_deg)[:, :2]
        ranges = np.where(state.active, state.target_range_m, np.nan)
        estimate, self._loc_state = estimate_target(
            self._loc_state, anchors, state.height_m, ranges, t_s, self._loc_params
        )
        return estimate_record(estimate, self.origin_frame)
