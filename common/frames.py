"""Where wire conventions meet the paper's frame: the conversions, defined once.

(``common.boat.node`` repeats the scalar operations on frames the wire schema validated, without the checks;
a property test shows its commands equal to those made with these functions.)

Paper frame (inside ``common``): angles in radians from East, counter-clockwise; ``theta`` the heading,
``psi`` the direction the wind blows **toward**; geodetic points as ``(lon_rad, lat_rad)``; local positions
in metres, x East, y North.

Wire frame (messages, files, people): headings and courses in degrees clockwise from true North in
[0, 360); wind as the direction it comes **from**, degrees true; positions ``lat_deg``/``lon_deg``.

Every function accepts a float (returns a float) or a numpy array (returns an array of the same shape).
Non-finite input raises :class:`common.errors.InvalidArgumentError` naming the argument: a NaN heading
must never become a NaN rudder command.
"""

from __future__ import annotations

import math
from typing import overload

import numpy as np
from numpy.typing import NDArray

from common.errors import InvalidArgumentError
from common.validate import finite_array, finite_float

__all__ = [
    "compass_deg_to_theta",
    "heading_velocity_mps",
    "latlon_deg_to_lonlat_rad",
    "lonlat_rad_to_latlon_deg",
    "psi_to_wind_from_deg",
    "theta_to_compass_deg",
    "wind_from_deg_to_psi",
    "wrap_360",
    "wrap_lon_deg",
    "wrap_pi",
    "wrap_pi_array_unchecked",
    "wrap_pi_unchecked",
]

Array = NDArray[np.float64]
_TWO_PI = 2.0 * math.pi


def wrap_pi_unchecked(angle_rad: float) -> float:
    """:func:`wrap_pi` of a float without the finiteness check, for hot paths whose input is already validated.

    The one scalar angle wrap of the project: the result is in (-pi, pi] and equals ``angle_rad`` minus an exact
    multiple of the float ``2 pi`` (``math.remainder`` is exact). ``nan`` gives ``nan``; an infinity raises
    ValueError (from ``math.remainder``).
    """
    # math.remainder gives a result in [-pi, pi]; fold -pi onto +pi so the range is (-pi, pi].
    out = math.remainder(angle_rad, _TWO_PI)
    return math.pi if out <= -math.pi else out


def wrap_pi_array_unchecked(angle_rad: Array) -> Array:
    """:func:`wrap_pi` of an array without the finiteness check (``nan`` stays ``nan``), result in (-pi, pi].

    Element by element the same float as :func:`wrap_pi_unchecked`: ``fmod`` is exact, and shifting its result,
    which lies in (-2 pi, 2 pi), by the float ``2 pi`` into (-pi, pi] is exact too (Sterbenz's lemma). The shifts
    are masked assignments in place: on the few boats of a simulation as cheap as one ``np.where``, on 10,000
    three times faster than ``np.remainder``.
    """
    out: Array = np.asarray(np.fmod(angle_rad, _TWO_PI))
    out[out > math.pi] -= _TWO_PI
    out[out <= -math.pi] += _TWO_PI
    return out


def _wrap_360_scalar(deg: float) -> float:
    out = deg % 360.0
    # A tiny negative input gives 360.0 after rounding; and -0.0 % 360 is 0.0 already.
    return 0.0 if out >= 360.0 else out + 0.0


def _wrap_360_array(deg: Array) -> Array:
    # np.remainder is Python's float % element by element (fmod, then one add of 360): the same floats.
    out = np.remainder(deg, 360.0)
    return np.where(out >= 360.0, 0.0, out) + 0.0


@overload
def wrap_pi(angle_rad: float) -> float: ...
@overload
def wrap_pi(angle_rad: Array) -> Array: ...
def wrap_pi(angle_rad: float | Array) -> float | Array:
    """Wrap an angle in radians to (-pi, pi]. Raises InvalidArgumentError for non-finite input."""
    if isinstance(angle_rad, np.ndarray):
        return wrap_pi_array_unchecked(finite_array("angle_rad", angle_rad))
    return wrap_pi_unchecked(finite_float("angle_rad", angle_rad))


@overload
def wrap_360(angle_deg: float) -> float: ...
@overload
def wrap_360(angle_deg: Array) -> Array: ...
def wrap_360(angle_deg: float | Array) -> float | Array:
    """Wrap an angle in degrees to [0, 360). Raises InvalidArgumentError for non-finite input."""
    if isinstance(angle_deg, np.ndarray):
        return _wrap_360_array(finite_array("angle_deg", angle_deg))
    return _wrap_360_scalar(finite_float("angle_deg", angle_deg))


@overload
def wrap_lon_deg(lon_deg: float) -> float: ...
@overload
def wrap_lon_deg(lon_deg: Array) -> Array: ...
def wrap_lon_deg(lon_deg: float | Array) -> float | Array:
    """Wrap a longitude in degrees to [-180, 180) (``-0.0`` becomes ``0.0``; 180 becomes -180).

    A longitude already in range is returned unchanged, to the last bit. Raises InvalidArgumentError naming
    ``lon_deg`` for non-finite input.
    """
    if isinstance(lon_deg, np.ndarray):
        arr = finite_array("lon_deg", lon_deg)
        inside = (arr >= -180.0) & (arr < 180.0)
        if inside.all():  # the usual case (lonlat_from_enu's output), at half the cost of the wrap
            return arr + 0.0
        return np.where(inside, arr, _wrap_360_array(arr + 180.0) - 180.0) + 0.0
    lon = finite_float("lon_deg", lon_deg)
    if -180.0 <= lon < 180.0:
        return lon + 0.0
    # wrap_360 gives [0, 360); minus 180 that is below 180 (exact from 180 up, by Sterbenz's lemma) and >= -180.
    return _wrap_360_scalar(lon + 180.0) - 180.0


@overload
def compass_deg_to_theta(heading_deg: float) -> float: ...
@overload
def compass_deg_to_theta(heading_deg: Array) -> Array: ...
def compass_deg_to_theta(heading_deg: float | Array) -> float | Array:
    """Compass heading or course (degrees clockwise from North) to theta (radians from East, CCW), in (-pi, pi].

    North (0 deg) is pi/2, East (90 deg) is 0, South is -pi/2, West (270 deg) is pi.
    """
    if isinstance(heading_deg, np.ndarray):
        return wrap_pi(math.pi / 2 - np.radians(finite_array("heading_deg", heading_deg)))
    return wrap_pi_unchecked(math.pi / 2 - math.radians(finite_float("heading_deg", heading_deg)))


@overload
def theta_to_compass_deg(theta_rad: float) -> float: ...
@overload
def theta_to_compass_deg(theta_rad: Array) -> Array: ...
def theta_to_compass_deg(theta_rad: float | Array) -> float | Array:
    """theta (radians from East, CCW) to a compass heading in degrees clockwise from North, in [0, 360)."""
    if isinstance(theta_rad, np.ndarray):
        return wrap_360(90.0 - np.degrees(finite_array("theta_rad", theta_rad)))
    return _wrap_360_scalar(90.0 - math.degrees(finite_float("theta_rad", theta_rad)))


@overload
def wind_from_deg_to_psi(wind_from_deg: float) -> float: ...
@overload
def wind_from_deg_to_psi(wind_from_deg: Array) -> Array: ...
def wind_from_deg_to_psi(wind_from_deg: float | Array) -> float | Array:
    """Wind direction "from" (degrees true) to psi, the direction the wind blows toward (radians, East, CCW).

    A wind from the North (0 deg) blows toward the South: psi = -pi/2. A wind from the West (270 deg)
    blows toward the East: psi = 0.
    """
    if isinstance(wind_from_deg, np.ndarray):
        return compass_deg_to_theta(finite_array("wind_from_deg", wind_from_deg) + 180.0)
    return compass_deg_to_theta(finite_float("wind_from_deg", wind_from_deg) + 180.0)


@overload
def psi_to_wind_from_deg(psi_rad: float) -> float: ...
@overload
def psi_to_wind_from_deg(psi_rad: Array) -> Array: ...
def psi_to_wind_from_deg(psi_rad: float | Array) -> float | Array:
    """psi (direction the wind blows toward, radians from East, CCW) to "from" degrees true in [0, 360)."""
    if isinstance(psi_rad, np.ndarray):
        return wrap_360(theta_to_compass_deg(finite_array("psi_rad", psi_rad)) + 180.0)
    return _wrap_360_scalar(theta_to_compass_deg(finite_float("psi_rad", psi_rad)) + 180.0)


def heading_velocity_mps(course_deg: float, speed_mps: float) -> tuple[float, float]:
    """Velocity (vx East, vy North) in m/s of a course over ground (degrees clockwise from North) and speed."""
    theta = compass_deg_to_theta(course_deg)
    speed = finite_float("speed_mps", speed_mps)
    return speed * math.cos(theta), speed * math.sin(theta)


def latlon_deg_to_lonlat_rad(lat_deg: float, lon_deg: float) -> tuple[float, float]:
    """Wire (lat_deg, lon_deg) to the paper's geodetic point (lon_rad, lat_rad).

    Raises InvalidArgumentError if a value is not finite, a latitude lies beyond +-90 deg or a longitude
    beyond +-180 deg (wrap longitudes before sending them; 180 and -180 are both accepted).
    """
    lat = finite_float("lat_deg", lat_deg)
    lon = finite_float("lon_deg", lon_deg)
    if not -90.0 <= lat <= 90.0:
        raise InvalidArgumentError("lat_deg", f"must lie in [-90, 90], got {lat!r}")
    if not -180.0 <= lon <= 180.0:
        raise InvalidArgumentError("lon_deg", f"must lie in [-180, 180], got {lon!r}")
    return math.radians(lon), math.radians(lat)


def lonlat_rad_to_latlon_deg(lon_rad: float, lat_rad: float) -> tuple[float, float]:
    """The paper's (lon_rad, lat_rad) to wire (lat_deg, lon_deg), the longitude wrapped to [-180, 180)."""
    lon = math.degrees(finite_float("lon_rad", lon_rad))
    lat = math.degrees(finite_float("lat_rad", lat_rad))
    if not -90.0 - 1e-9 <= lat <= 90.0 + 1e-9:
        raise InvalidArgumentError("lat_rad", f"must lie in [-pi/2, pi/2], got {lat_rad!r}")
    return max(-90.0, min(90.0, lat)), wrap_lon_deg(lon)
