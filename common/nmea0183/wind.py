"""Apparent wind <-> true wind with the boat's velocity over ground, in wire conventions (compass degrees).

Derivation (no formula taken from a printed source; tested against an independent complex-number computation
and against a B&G instrument system's own true wind in tests/unit/test_instruments.py):

Let ``u(b) = (sin b, cos b)`` be the unit vector (East, North) of the compass bearing ``b``. A wind vane on a
boat heading ``h`` that reads the angle ``a`` (clockwise from the bow, NMEA MWV reference ``R``) and an
anemometer that reads ``s`` see the air come **from** the bearing ``h + a``: relative to the boat the air moves
with velocity ``w_rel = -s u(h + a)``. The boat moves over ground with ``v = sog u(cog)``. The air's velocity over
ground is ``w = w_rel + v`` (velocities add; the vane measures the air relative to the masthead). The true wind
therefore comes from the bearing of ``-w``, ``atan2(-w_E, -w_N)``, with speed ``|w|``. Inversely, from a true
wind from ``f`` at speed ``S``: ``w = -S u(f)``, ``w_rel = w - v``, and the apparent angle is the bearing of
``-w_rel`` minus the heading.

This is the wind over ground (the one the controller and the simulator's wind model use: no current). Instrument
systems often compute their "true" wind (MWV ``T``, MWD) from the speed through water instead; the two agree
when there is no current and no leeway.
"""

from __future__ import annotations

import math

from common.frames import wrap_360
from common.validate import finite_float

__all__ = ["apparent_wind", "true_wind"]

#: Below this speed (m/s) a wind's direction is meaningless: the input direction is kept rather than noise.
CALM_MPS = 1e-9


def _bearing_deg(east: float, north: float) -> float:
    return wrap_360(math.degrees(math.atan2(east, north)))


def true_wind(
    apparent_angle_deg: float, apparent_speed_mps: float, heading_deg: float, cog_deg: float, sog_mps: float
) -> tuple[float, float]:
    """True wind (``wind_from_deg`` in [0, 360), ``wind_speed_mps``) from the apparent wind and the boat's motion.

    apparent_angle_deg: clockwise from the bow (MWV ``R``; 90 = wind from starboard); heading_deg, cog_deg:
    compass degrees; speeds in m/s. Raises InvalidArgumentError for non-finite input.
    """
    a = math.radians(finite_float("apparent_angle_deg", apparent_angle_deg))
    s = finite_float("apparent_speed_mps", apparent_speed_mps)
    h = math.radians(finite_float("heading_deg", heading_deg))
    c = math.radians(finite_float("cog_deg", cog_deg))
    v = finite_float("sog_mps", sog_mps)
    east = -s * math.sin(h + a) + v * math.sin(c)
    north = -s * math.cos(h + a) + v * math.cos(c)
    speed = math.hypot(east, north)
    if speed < CALM_MPS:
        return _bearing_deg(math.sin(h + a), math.cos(h + a)), 0.0
    return _bearing_deg(-east, -north), speed


def apparent_wind(
    wind_from_deg: float, wind_speed_mps: float, heading_deg: float, cog_deg: float, sog_mps: float
) -> tuple[float, float]:
    """Apparent wind (angle clockwise from the bow in [0, 360), speed m/s) seen by a boat in a true wind.

    The inverse of :func:`true_wind` (what a masthead unit would read). Raises InvalidArgumentError.
    """
    f = math.radians(finite_float("wind_from_deg", wind_from_deg))
    s = finite_float("wind_speed_mps", wind_speed_mps)
    h = finite_float("heading_deg", heading_deg)
    c = math.radians(finite_float("cog_deg", cog_deg))
    v = finite_float("sog_mps", sog_mps)
    east = -s * math.sin(f) - v * math.sin(c)
    north = -s * math.cos(f) - v * math.cos(c)
    speed = math.hypot(east, north)
    if speed < CALM_MPS:
        return wrap_360(math.degrees(f) - h), 0.0
    return wrap_360(_bearing_deg(-east, -north) - h), speed
