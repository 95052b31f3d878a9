"""What the formation is asked to do: the mission's mode, and the point of a go-to."""

from __future__ import annotations

from dataclasses import dataclass
from enum import StrEnum

__all__ = ["Goal", "Mode"]


class Mode(StrEnum):
    """The mission: hold the formation (``hover``), fly its centre to a point (``goto``, eq. 4.13)
    or follow the UWB-tagged body (``track``, eq. 4.14-4.15). A string enum: the flight log's
    header says ``"mode": "goto"`` as before."""

    HOVER = "hover"
    GOTO = "goto"
    TRACK = "track"


@dataclass(frozen=True, slots=True)
class Goal:
    """``mode`` (a :class:`Mode` or its string; kept as the member) and, for ``goto``, the point."""

    mode: Mode
    lat_deg: float = float("nan")
    lon_deg: float = float("nan")

    def __post_init__(self) -> None:
        object.__setattr__(self, "mode", Mode(self.mode))  # ValueError names a mode that is none
