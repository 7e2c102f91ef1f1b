"""Background AIS traffic: vessels on straight courses at constant speed in the scenario's local frame.

Frame: x East, y North in metres of the scenario's local tangent plane (the same frame as the simulated
boats); a vessel with compass course ``cog_deg`` and speed ``sog_mps`` moves with velocity
``(sog sin(cog), sog cos(cog))`` (East, North) — obtained through :func:`common.frames.heading_velocity_mps`
so the compass/paper conversion lives in one place. Position at simulation time ``t`` (seconds)::

    p(t) = p0 + v t

"Straight" is straight in that plane (a grid course). Over 25 km at 48° N the grid North differs from the
local true North by under 0.3°, far below AIS's own course noise; the truth key and the AIS sentences both
use the same grid course, so consumers see one consistent world.

Pure: time is an argument.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Literal

import numpy as np
from numpy.typing import NDArray

from common.frames import heading_velocity_mps
from common.validate import finite_float

__all__ = ["TrafficFleet", "TrafficVessel"]

Array = NDArray[np.float64]


@dataclass(frozen=True, kw_only=True)
class TrafficVessel:
    """One background vessel: identity, start position (local metres), compass course (deg), speed (m/s)."""

    mmsi: int
    name: str = ""
    start_xy_m: tuple[float, float]
    cog_deg: float
    sog_mps: float
    ais_class: Literal["A", "B"] = "A"
    length_m: float = 20.0
    beam_m: float = 6.0


class TrafficFleet:
    """Vectorised kinematics of ``M`` traffic vessels (constant velocity)."""

    def __init__(self, vessels: Sequence[TrafficVessel]) -> None:
        self.vessels: tuple[TrafficVessel, ...] = tuple(vessels)
        m = len(self.vessels)
        self._start: Array = np.zeros((m, 2))
        self._vel: Array = np.zeros((m, 2))
        for i, v in enumerate(self.vessels):
            self._start[i] = (
                finite_float("start_xy_m[0]", v.start_xy_m[0]),
                finite_float("start_xy_m[1]", v.start_xy_m[1]),
            )
            self._vel[i] = heading_velocity_mps(v.cog_deg, v.sog_mps)

    def __len__(self) -> int:
        return len(self.vessels)

    @property
    def velocities_mps(self) -> Array:
        """(M, 2) velocities (East, North) in m/s; a copy."""
        return self._vel.copy()

    def positions_m(self, t_s: float) -> Array:
        """(M, 2) positions (East, North) in metres at simulation time ``t_s`` (seconds)."""
        return self._start + self._vel * finite_float("t_s", t_s)
