"""The simulator's ground truth: an extension key of the key space, for tests and tools.

Key: ``{prefix}/@v1/sim/truth`` (:func:`truth_key`), JSON (``application/json``), one :class:`SimTruth` per
second of simulation time (every ``truth_period_s``). It is **not** part of docs/contract.md §4: only test harnesses,
the bench and visualisers read it (e.g. the traffic-service tests check their safety verdicts against the real
trajectories). Services that sail must never use it.

Conventions are the wire conventions (docs/contract.md §1) plus the scenario's local frame: ``x_m``/``y_m`` are metres
East/North of the scenario origin in its azimuthal-equidistant tangent plane (:func:`common.geodesy.
enu_from_lonlat`), ``vx_mps``/``vy_mps`` the velocity over ground in that plane (the frame's grid axes);
``cog_deg``/``heading_deg`` are degrees clockwise from the *true* North at the vessel (corrected for the
plane's meridian convergence). Boats report their exact state (no sensor noise) and the actuators applied;
traffic vessels report their straight-line state.
"""

from __future__ import annotations

from typing import Annotated, ClassVar, Final, Literal

from pydantic import Field, StrictFloat

from common.keys import KeySpace
from common.messages import WireModel, WirePart

__all__ = ["TRUTH_MAX_BYTES", "SimTruth", "TruthBoat", "TruthTraffic", "truth_key"]

#: Truth payloads grow with the fleet (about 330 bytes per boat): allow 100,000 boats.
TRUTH_MAX_BYTES: Final = 64 * 1024 * 1024

Deg = Annotated[StrictFloat, Field(ge=0.0, lt=360.0)]


def truth_key(keys: KeySpace) -> str:
    """``{prefix}/@v1/sim/truth``."""
    return f"{keys.root}/sim/truth"


class _Vessel(WirePart):
    lat_deg: float
    lon_deg: float
    x_m: float
    y_m: float
    vx_mps: float
    vy_mps: float
    sog_mps: float
    cog_deg: Deg
    heading_deg: Deg


class TruthBoat(_Vessel):
    """A fleet boat: exact state, the actuators applied during the last tick and why."""

    boat_id: str
    mmsi: int | None
    speed_mps: float  # through the water, along the hull (the model's v)
    rudder_rad: float
    sail_max_rad: float
    command: Literal["fresh", "none", "stale"]


class TruthTraffic(_Vessel):
    """A background vessel on its straight course."""

    mmsi: int
    name: str


class SimTruth(WireModel):
    """Everything the simulator knows at simulation time ``t`` (seconds from the start of the run)."""

    max_payload_bytes: ClassVar[int] = TRUTH_MAX_BYTES

    t: StrictFloat
    origin_lat_deg: float
    origin_lon_deg: float
    wind_from_deg: Deg
    wind_speed_mps: float
    boats: tuple[TruthBoat, ...]
    traffic: tuple[TruthTraffic, ...]
