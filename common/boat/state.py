"""The boat's persisted state: the records a restarted boat resumes from (schema only; the files are written
by :class:`services.boat.state.StateStore`, see its module docstring for the layout and why it is local).
"""

from __future__ import annotations

from typing import Annotated, Final, Literal

from pydantic import BaseModel, ConfigDict, Field, StrictFloat, StrictInt

from common.messages import Mission, SafetyVerdict

__all__ = ["STATE_FORMAT", "AnchorRecord", "BoatState"]

#: Version of the file layout; a file of another version is refused (and set aside), never misread.
STATE_FORMAT: Final = 1


class _Record(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False)


class AnchorRecord(_Record):
    """The virtual anchor in use: its point (WGS84 degrees) and the beam-reach line's direction and tack."""

    lat_deg: Annotated[StrictFloat, Field(ge=-90.0, le=90.0)]
    lon_deg: Annotated[StrictFloat, Field(ge=-180.0, le=180.0)]
    line_rad: Annotated[StrictFloat, Field(ge=-10.0, le=10.0)]
    q: Literal[-1, 1]


class BoatState(_Record):
    """Everything a boat needs to resume: see the module docstring.

    Attributes:
        boat_id: the boat this state belongs to.
        saved_t: the sensor time (``t`` of the last frame seen, seconds) when saved, None before any frame.
        mission: the mission being followed, None if the boat had none.
        follower: :class:`common.follower.FollowerState` as a dict of its fields, None before any step.
        verdict: the newest safety verdict, None if none was received.
        anchor: the virtual anchor in use, None when not anchored.
        mode: the wire mode the boat was in (for the log and the shore; the mode is recomputed on restart).
    """

    format: Literal[1] = STATE_FORMAT
    boat_id: str
    saved_t: Annotated[StrictFloat, Field(ge=0.0)] | None = None
    mission: Mission | None = None
    follower: dict[str, StrictInt | StrictFloat | bool | str | None] | None = None
    verdict: SafetyVerdict | None = None
    anchor: AnchorRecord | None = None
    mode: Literal["follow", "anchor", "evade", "hold", "done"] = "hold"
