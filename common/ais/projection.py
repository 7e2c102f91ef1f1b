"""The local flat frame of the collision check, and bounds on the errors of treating the Earth as flat there.

Section 4 of the paper assumes a plane with a Cartesian frame. We use the plane of
:func:`common.geodesy.enu_from_lonlat` (the azimuthal equidistant map of the sphere of radius rho around an
origin, x East, y North, metres) so that our boat (projected by the traffic service with the same function)
and the AIS contacts live in one frame. Three facts about that map make boxes drawn in it sound; each is
derived in docs/ais.md §3 and tested against an independent computation:

1. **Lengths.** The map keeps radial lengths and stretches tangential ones by ``k(d) = (d/rho)/sin(d/rho)``
   at distance d from the origin; it never shrinks a length. So a disc of radius r on the sphere around a
   point within R of the origin maps into the disc of radius ``k(R) r`` around its image, and two points
   within s of each other on the sphere are within ``k(R) s`` in the map (:func:`length_scale`).
2. **Velocities.** A velocity v given in the local East/North frame of a point P (as AIS SOG/COG are) has
   the map velocity ``D v`` with ``D = R(beta) diag(1, k) R(-beta')``: beta the direction of P seen from the
   origin in the map, beta' the direction of the same great circle at P. So
   ``|D v - v| <= ((k - 1) + |beta - beta'|) |v|``, and ``beta - beta'`` (the convergence of the meridians,
   ``integral of sin(lat) d lon`` along the great circle) is at most ``|dlon| sin(max |lat|)``; within a cap of
   angular radius sigma around an origin at latitude phi0, ``sin |dlon| <= sin(sigma)/cos(phi0)``
   (:func:`velocity_distortion`).
3. **The sphere for the ellipsoid.** Positions are WGS84 latitudes and longitudes placed on the sphere;
   a small displacement of true length L (metres on the ellipsoid) becomes ``rho dlat`` North and
   ``rho cos(lat) dlon`` East on the sphere: between ``rho/N_max`` and ``rho/M_min`` times L, with the
   meridian and prime-vertical radii of curvature of WGS84 (``M_min = 6 335 439 m`` at the equator,
   ``N_max = 6 399 594 m`` at the poles). So true metres (GNSS accuracy, SOG, ship dimensions) become sphere
   metres after a factor in [:data:`SPHERE_SCALE_LO`, :data:`SPHERE_SCALE_HI`] = [0.99553, 1.00562].
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from common.errors import InvalidArgumentError
from common.geodesy import RHO_M, enu_from_lonlat
from common.validate import finite_array, finite_point

__all__ = [
    "SPHERE_SCALE_HI",
    "SPHERE_SCALE_LO",
    "LocalFrame",
    "frame_distortion",
    "length_scale",
    "velocity_distortion",
]

Array = NDArray[np.float64]

# WGS84: a = 6 378 137 m, f = 1/298.257223563; M(0) = a (1 - e^2) and N(90 deg) = a / sqrt(1 - e^2).
_WGS84_A = 6_378_137.0
_WGS84_E2 = (1.0 / 298.257223563) * (2.0 - 1.0 / 298.257223563)
_M_MIN_M = _WGS84_A * (1.0 - _WGS84_E2)
_N_MAX_M = _WGS84_A / math.sqrt(1.0 - _WGS84_E2)
# Rounded outward in the 6th digit so that the bound stays a bound after float rounding.
SPHERE_SCALE_LO = math.floor(RHO_M / _N_MAX_M * 1e5) / 1e5
"""Smallest (sphere metres) / (true WGS84 metres) ratio of a short displacement: 0.99553."""
SPHERE_SCALE_HI = math.ceil(RHO_M / _M_MIN_M * 1e5) / 1e5
"""Largest (sphere metres) / (true WGS84 metres) ratio of a short displacement: 1.00562."""


def length_scale(radius_m: ArrayLike) -> Array:
    """Largest stretch ``k = (d/rho)/sin(d/rho)`` of the map within ``radius_m`` of the origin (>= 1).

    Beyond a quarter of the Earth's circumference the bound is meaningless and ``inf`` is returned.
    """
    r = np.abs(finite_array("radius_m", radius_m))
    sigma = r / RHO_M
    with np.errstate(divide="ignore", invalid="ignore"):
        k = np.where(sigma > 1e-4, sigma / np.sin(np.minimum(sigma, math.pi / 2)), 1.0 + sigma * sigma / 6.0 * 1.001)
    out: Array = np.where(sigma >= math.pi / 2, np.inf, k)
    return out


def velocity_distortion(radius_m: ArrayLike, origin_lat_rad: float) -> Array:
    """Bound eps on ``|D v - v| / |v|`` for map velocities of points within ``radius_m`` of the origin.

    ``eps = (k - 1) + Lambda sin(Phi)`` with ``sin Lambda = sin(sigma)/cos(phi0)`` (the longitude span of
    the cap), ``Phi = min(pi/2, |phi0| + sigma)`` (its largest |latitude|) and ``k`` from :func:`length_scale`.
    Returns ``inf`` where the cap reaches a pole (no bound then).
    """
    return frame_distortion(radius_m, origin_lat_rad)[0]


def frame_distortion(radius_m: ArrayLike, origin_lat_rad: float) -> tuple[Array, Array]:
    """``(velocity_distortion(radius_m, origin_lat_rad), length_scale(radius_m))``, the scale computed once."""
    r = np.abs(finite_array("radius_m", radius_m))
    phi0 = abs(float(origin_lat_rad))
    sigma = r / RHO_M
    cos0 = math.cos(phi0)
    s = np.sin(np.minimum(sigma, math.pi / 2)) / cos0 if cos0 > 0 else np.full_like(sigma, np.inf)
    with np.errstate(invalid="ignore"):
        lam = np.arcsin(np.minimum(s, 1.0))
    big_phi = np.minimum(math.pi / 2, phi0 + sigma)
    k = length_scale(r)
    eps = (k - 1.0) + lam * np.sin(big_phi)
    out: Array = np.where((s >= 1.0) | (phi0 + sigma >= math.pi / 2), np.inf, eps * (1.0 + 1e-9) + 1e-15)
    return out, k


@dataclass(frozen=True)
class LocalFrame:
    """The flat frame (x East, y North, metres) around ``origin`` = ``(lon_rad, lat_rad)`` (the paper's frame).

    Raises:
        InvalidArgumentError: naming ``origin`` for non-finite or out-of-range values.
    """

    origin: tuple[float, float]

    def __post_init__(self) -> None:
        lon, lat = finite_point("origin", self.origin)
        if not -math.pi / 2 <= lat <= math.pi / 2:
            raise InvalidArgumentError("origin[1]", f"latitude must lie in [-pi/2, pi/2] rad, got {lat!r}")
        if not -2 * math.pi <= lon <= 2 * math.pi:
            raise InvalidArgumentError("origin[0]", f"longitude must lie in [-2 pi, 2 pi] rad, got {lon!r}")
        object.__setattr__(self, "origin", (lon, lat))

    @classmethod
    def from_deg(cls, lat_deg: float, lon_deg: float) -> LocalFrame:
        """A frame around a wire position (WGS84 degrees)."""
        from common.frames import latlon_deg_to_lonlat_rad

        return cls(latlon_deg_to_lonlat_rad(lat_deg, lon_deg))

    def project_rad(self, lonlat_rad: ArrayLike) -> Array:
        """Map ``(lon_rad, lat_rad)`` points, shape (2,) or (..., 2), to (x, y) metres, same leading shape."""
        return enu_from_lonlat(self.origin, lonlat_rad)

    def project_deg(self, lat_deg: ArrayLike, lon_deg: ArrayLike) -> Array:
        """Map wire positions (WGS84 degrees, arrays of one shape) to (x, y) metres, shape (..., 2).

        Raises:
            InvalidArgumentError: naming ``lat_deg``/``lon_deg`` for NaN or out-of-range values.
        """
        lat = finite_array("lat_deg", lat_deg)
        lon = finite_array("lon_deg", lon_deg)
        if np.any(np.abs(lat) > 90.0):
            raise InvalidArgumentError("lat_deg", "must lie in [-90, 90]")
        if np.any(np.abs(lon) > 180.0):
            raise InvalidArgumentError("lon_deg", "must lie in [-180, 180]")
        # Degrees to radians is a unit change, not a frame change: the axes (lon, lat) stay as they are.
        return enu_from_lonlat(self.origin, np.stack(np.broadcast_arrays(np.radians(lon), np.radians(lat)), axis=-1))

    def length_scale(self, radius_m: ArrayLike) -> Array:
        """See :func:`length_scale`."""
        return length_scale(radius_m)

    def velocity_distortion(self, radius_m: ArrayLike) -> Array:
        """See :func:`velocity_distortion` (for this frame's origin latitude)."""
        return velocity_distortion(radius_m, self.origin[1])
