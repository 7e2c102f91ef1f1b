"""Line following on a spherical Earth: the paper's Section 3 ("Earth is not flat"), re-derived.

Points are ``(lon_rad, lat_rad)`` on the sphere of radius :data:`RHO_M` (docs/contract.md §1); local frames are
East-North in metres; angles of directions are radians from East, counter-clockwise (the paper's frame).

What the paper prints, and what this module computes instead (derivations in docs/geodesy.md)::

    eq. (1)  T(lx, ly) = rho (cos ly cos lx, cos ly sin lx, sin ly)          correct, :func:`to_ecef`
    J, R     the third column lost its separator: it is (cos ly cos lx, cos ly sin lx, sin ly), the radial
             unit vector U; R = [E N U] with E = (-sin lx, cos lx, 0), N = (-sin ly cos lx, -sin ly sin lx,
             cos ly)                                                            :func:`enu_rotation`
    M        the first two rows of R^T, i.e. E^T and N^T at m (correct once the separators are restored)
    Step 2   e = m^T (a ^ b)/(|a||b|) is WRONG: that vector has norm sin(aob), not 1, so e is shrunk by
             sin(aob) (a factor 1.6e-4 for a 1 km line). With the unit normal n = a^b/|a^b|, m^T n is
             rho sin(delta), delta the angle from m to the great circle; we use the arc length rho delta.
    Step 5   phi = atan2(M (b - a)) uses the chord b - a; we use the direction at m of the circle parallel to
             the great circle (t = n ^ m); the two agree on the line and differ by
             atan(sin(delta) tan(s - L/2)) off it (s: along-track angle, L: angle aob).

Why ``e = rho delta`` and ``phi = angle(n ^ m)`` (docs/geodesy.md §3): for a boat at speed v and heading
theta they give exactly ``de/dt = v sin(theta - phi)``, the flat kinematics the controller of Section 2 was
designed for, for any line length and distance. Step 1 and Step 3 are the only steps that change; Steps 2, 4-12
are :func:`common.controller.decide`.

Numerics: every quantity is computed from the East/North/Up components of one point in the tangent frame of
another, with half-angle forms (``1 - cos x = 2 sin^2(x/2)``) that keep full relative precision for points a
millimetre apart as well as for points nearly antipodal.

Each public function has a scalar path (``math`` only, a few microseconds) for points given as pairs, and a
numpy path, with broadcasting, for arrays of shape (N, 2). Both give the same numbers to rounding.

Raises, everywhere: :class:`common.errors.InvalidArgumentError` naming the argument (with the index for
arrays) for NaN/inf, a latitude beyond +-pi/2, a longitude beyond +-2 pi (radians expected: larger values are
most likely degrees), or a wrong shape; :class:`common.errors.DegenerateLineError` naming ``b`` when a and b are
closer than :data:`MIN_LINE_M`, or that close to antipodal (the great circle through them is undefined).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Final, overload

import numpy as np
from numpy.typing import ArrayLike, NDArray

from common.controller import ControllerParams, decide
from common.errors import DegenerateLineError, InvalidArgumentError
from common.frames import wrap_pi_array_unchecked, wrap_pi_unchecked
from common.validate import finite_array, finite_float, finite_point

__all__ = [
    "GEODETIC",
    "MIN_LINE_M",
    "RHO_M",
    "GeodeticGeometry",
    "course_rad",
    "cross_track_m",
    "destination",
    "distance_m",
    "enu_from_lonlat",
    "enu_rotation",
    "follow_line_geodetic",
    "grid_convergence_rad",
    "line_frame",
    "lonlat_from_enu",
    "remaining_m",
    "to_ecef",
]

Array = NDArray[np.float64]
LonLat = tuple[float, float]

RHO_M = 6_371_000.0
"""Radius of the Earth sphere in metres (the paper's rho, docs/contract.md §1)."""

MIN_LINE_M = 1e-3
"""A line whose ends are closer than this (in metres of rho sin(aob)) has no usable great circle."""

_PI = math.pi
_HALF_PI = 0.5 * math.pi
_TWO_PI = 2.0 * math.pi
_LON_LIMIT_RAD = _TWO_PI


# ----------------------------------------------------------------------------------------------------------
# Argument checks


def _check_lonlat(name: str, lon: float, lat: float) -> None:
    if not -_HALF_PI <= lat <= _HALF_PI:
        raise InvalidArgumentError(
            f"{name}[1]", f"latitude must lie in [-pi/2, pi/2] rad, got {lat!r} (degrees given as radians?)"
        )
    if not -_LON_LIMIT_RAD <= lon <= _LON_LIMIT_RAD:
        raise InvalidArgumentError(
            f"{name}[0]", f"longitude must lie in [-2 pi, 2 pi] rad, got {lon!r} (degrees given as radians?)"
        )


def _check_lonlat_array(name: str, arr: Array) -> None:
    lat = arr[..., 1]
    bad = ~((lat >= -_HALF_PI) & (lat <= _HALF_PI))
    if np.any(bad):
        idx = tuple(int(i) for i in np.argwhere(bad)[0])
        raise InvalidArgumentError(
            f"{name}[{', '.join(map(str, idx))}, 1]",
            f"latitude must lie in [-pi/2, pi/2] rad, got {float(lat[idx])!r} (degrees given as radians?)",
        )
    lon = arr[..., 0]
    bad = ~((lon >= -_LON_LIMIT_RAD) & (lon <= _LON_LIMIT_RAD))
    if np.any(bad):
        idx = tuple(int(i) for i in np.argwhere(bad)[0])
        raise InvalidArgumentError(
            f"{name}[{', '.join(map(str, idx))}, 0]",
            f"longitude must lie in [-2 pi, 2 pi] rad, got {float(lon[idx])!r} (degrees given as radians?)",
        )


def _is_pair(value: Any) -> bool:
    """A plain pair of numbers (the scalar fast path), as opposed to something numpy must look at."""
    return (
        isinstance(value, tuple | list)
        and len(value) == 2
        and not isinstance(value[0], tuple | list | np.ndarray)
        and not isinstance(value[1], tuple | list | np.ndarray)
    )


def _parse(name: str, value: Any) -> LonLat | Array:
    """A validated point: a (lon, lat) tuple for shape (2,), else a float64 array of shape (..., 2)."""
    if _is_pair(value):
        lon, lat = finite_point(name, value)
        _check_lonlat(name, lon, lat)
        return lon, lat
    arr = finite_array(name, value, last_dims=(2,))
    if arr.ndim == 1:
        lon, lat = float(arr[0]), float(arr[1])
        _check_lonlat(name, lon, lat)
        return lon, lat
    _check_lonlat_array(name, arr)
    return arr


_REALS = frozenset({float, int, np.float64})


def _fast_points(*values: Any) -> list[LonLat] | None:
    """Plain in-range pairs of floats as they are (the per-boat hot path), else None: then :func:`_parse` runs
    and names whatever is wrong. NaN and inf fail the range tests, so they always take the checked path."""
    out = []
    for value in values:
        try:
            lon, lat = value
        except (TypeError, ValueError):
            return None
        if not (
            type(lon) in _REALS
            and type(lat) in _REALS
            and -_LON_LIMIT_RAD <= lon <= _LON_LIMIT_RAD
            and -_HALF_PI <= lat <= _HALF_PI
        ):
            return None
        out.append((float(lon), float(lat)))
    return out


def _point(name: str, value: Any) -> LonLat:
    """One validated point; raises InvalidArgumentError for a batch (N, 2)."""
    p = _parse(name, value)
    if isinstance(p, np.ndarray):
        raise InvalidArgumentError(name, f"expected one point of shape (2,), got shape {p.shape}")
    return p


def _as_array(p: LonLat | Array) -> Array:
    return p if isinstance(p, np.ndarray) else np.array(p, dtype=np.float64)


def _broadcast(**arrays: Array) -> tuple[Array, ...]:
    """Broadcast point arrays (..., k) against each other over the leading dimensions, naming a misfit."""
    lead = [a.shape[:-1] for a in arrays.values()]
    try:
        shape = np.broadcast_shapes(*lead)
    except ValueError:
        desc = ", ".join(f"{n}: {a.shape}" for n, a in arrays.items())
        name = next(iter(arrays))
        raise InvalidArgumentError(name, f"shapes do not broadcast ({desc})") from None
    return tuple(np.broadcast_to(a, (*shape, a.shape[-1])) for a in arrays.values())


# ----------------------------------------------------------------------------------------------------------
# Scalar kernels (math only). Frame: ECEF (x toward lon 0 on the equator, z toward the North pole).


def _enu_scalar(o_lon: float, o_lat: float, p_lon: float, p_lat: float) -> tuple[float, float, float]:
    """East, North, Up components of the unit vector of p in the tangent frame of o.

    E.p = cos(lat_p) sin(dlon); N.p = sin(lat_p - lat_o) + 2 sin(lat_o) cos(lat_p) sin^2(dlon/2);
    U.p = cos(lat_p - lat_o) - 2 cos(lat_o) cos(lat_p) sin^2(dlon/2). These are E^T p, N^T p, U^T p with the
    columns of R (docs/geodesy.md §1), rewritten so that nothing cancels for nearby points.
    """
    dlon = wrap_pi_unchecked(p_lon - o_lon)
    cp = math.cos(p_lat)
    h = 2.0 * cp * math.sin(0.5 * dlon) ** 2
    dlat = p_lat - o_lat
    return cp * math.sin(dlon), math.sin(dlat) + math.sin(o_lat) * h, math.cos(dlat) - math.cos(o_lat) * h


def _basis_scalar(lon: float, lat: float) -> tuple[tuple[float, float, float], ...]:
    """The columns E, N, U of R at (lon, lat), in ECEF (docs/geodesy.md §1)."""
    sl, cl = math.sin(lon), math.cos(lon)
    sp, cp = math.sin(lat), math.cos(lat)
    return (-sl, cl, 0.0), (-sp * cl, -sp * sl, cp), (cp * cl, cp * sl, sp)


def _normal_scalar(a: LonLat, b: LonLat) -> tuple[float, float, float]:
    """Unit normal n = a^b/|a^b| of the great circle a->b, ECEF; n points to the left of a->b.

    In the tangent frame of a, b = cos(L) U + sin(L) (sin(alpha) E + cos(alpha) N) (alpha the azimuth of b,
    L the angle aob), so a^b/|a^b| = U ^ (sin(alpha) E + cos(alpha) N) = sin(alpha) N - cos(alpha) E.
    """
    eb, nb, ub = _enu_scalar(a[0], a[1], b[0], b[1])
    s = math.hypot(eb, nb)  # sin(L) = |a^b|/rho^2
    if s * RHO_M < MIN_LINE_M:
        where = "coincides with a" if ub > 0.0 else "is antipodal to a"
        raise DegenerateLineError("b", f"{where} (within {MIN_LINE_M} m): the great circle a->b is undefined")
    ea, na, _ = _basis_scalar(a[0], a[1])
    sa, ca = eb / s, nb / s
    return sa * na[0] - ca * ea[0], sa * na[1] - ca * ea[1], sa * na[2] - ca * ea[2]


def _line_frame_scalar(m: LonLat, a: LonLat, b: LonLat) -> tuple[float, float]:
    n = _normal_scalar(a, b)
    em, nm, um = _basis_scalar(m[0], m[1])
    ne = n[0] * em[0] + n[1] * em[1] + n[2] * em[2]
    nn = n[0] * nm[0] + n[1] * nm[1] + n[2] * nm[2]
    nu = n[0] * um[0] + n[1] * um[1] + n[2] * um[2]
    # Step 2 (corrected): m^T n / rho = sin(delta) and the horizontal part of n at m has norm cos(delta);
    # e = rho delta, the arc from m to the great circle (atan2 keeps full precision up to delta = pi/2).
    e = RHO_M * math.atan2(nu, math.hypot(ne, nn))
    # Step 5 (corrected): t = n ^ U_m is horizontal at m; t.E = n.(U ^ E) = n.N and t.N = n.(U ^ N) = -n.E.
    return e, math.atan2(-ne, nn)


Vec3 = tuple[float, float, float]
#: (n, w) of every line measured so far, by (a, b); only :func:`_line_vectors` adds to it, after its points
#: were validated, so a hit also says that a and b are valid (:meth:`GeodeticGeometry.measure`).
_LINES: dict[tuple[LonLat, LonLat], tuple[Vec3, Vec3]] = {}
#: A few thousand lines: one per boat of a large simulation, and their next legs.
_MAX_LINES: Final = 8192


def _line_vectors(a: LonLat, b: LonLat) -> tuple[Vec3, Vec3]:
    """(n, w) of the line a->b, ECEF unit vectors: n as :func:`_normal_scalar`, w = U_b ^ n as in
    :func:`_remaining_scalar`. Cached: a boat measures itself against the same leg at every frame, and these
    two vectors are most of the trigonometry. Raises DegenerateLineError as :func:`_normal_scalar`."""
    key = (a, b)
    vectors = _LINES.get(key)
    if vectors is None:
        n = _normal_scalar(a, b)
        ub = _basis_scalar(b[0], b[1])[2]
        vectors = n, (ub[1] * n[2] - ub[2] * n[1], ub[2] * n[0] - ub[0] * n[2], ub[0] * n[1] - ub[1] * n[0])
        if len(_LINES) >= _MAX_LINES:
            _LINES.clear()  # rarely: cheaper than an LRU's bookkeeping at every frame
        _LINES[key] = vectors
    return vectors


def _measure_scalar(m: LonLat, a: LonLat, b: LonLat) -> tuple[float, float, float]:
    """(e_m, phi_rad, remaining_m): :func:`_line_frame_scalar` and :func:`_remaining_scalar` in one pass, with
    the line's vectors from the cache. The same operations in the same order, so the same floats."""
    n, w = _line_vectors(a, b)
    return _measure_with(n, w, m[0], m[1])


def _measure_with(n: Vec3, w: Vec3, lon: float, lat: float) -> tuple[float, float, float]:
    em, nm, um = _basis_scalar(lon, lat)
    ne = n[0] * em[0] + n[1] * em[1] + n[2] * em[2]
    nn = n[0] * nm[0] + n[1] * nm[1] + n[2] * nm[2]
    nu = n[0] * um[0] + n[1] * um[1] + n[2] * um[2]
    we = w[0] * em[0] + w[1] * em[1] + w[2] * em[2]
    wn = w[0] * nm[0] + w[1] * nm[1] + w[2] * nm[2]
    wu = w[0] * um[0] + w[1] * um[1] + w[2] * um[2]
    return (
        RHO_M * math.atan2(nu, math.hypot(ne, nn)),
        math.atan2(-ne, nn),
        RHO_M * math.atan2(wu, math.hypot(we, wn)),
    )


def _remaining_scalar(m: LonLat, a: LonLat, b: LonLat) -> float:
    n = _normal_scalar(a, b)
    ub = _basis_scalar(b[0], b[1])[2]
    em, nm, um = _basis_scalar(m[0], m[1])
    # w = U_b ^ n = (a - (a.b) b)/|a^b|: the horizontal unit vector at b pointing back toward a, i.e. the unit
    # normal of the great circle through b perpendicular to a->b; w.m > 0 on a's side (b still ahead).
    w = (ub[1] * n[2] - ub[2] * n[1], ub[2] * n[0] - ub[0] * n[2], ub[0] * n[1] - ub[1] * n[0])
    we = w[0] * em[0] + w[1] * em[1] + w[2] * em[2]
    wn = w[0] * nm[0] + w[1] * nm[1] + w[2] * nm[2]
    return RHO_M * math.atan2(w[0] * um[0] + w[1] * um[1] + w[2] * um[2], math.hypot(we, wn))


# ----------------------------------------------------------------------------------------------------------
# numpy kernels: the same formulas on arrays of shape (..., 2)


def _enu_np(o: Array, p: Array) -> tuple[Array, Array, Array]:
    dlon = wrap_pi_array_unchecked(p[..., 0] - o[..., 0])
    cp = np.cos(p[..., 1])
    h = 2.0 * cp * np.sin(0.5 * dlon) ** 2
    dlat = p[..., 1] - o[..., 1]
    return cp * np.sin(dlon), np.sin(dlat) + np.sin(o[..., 1]) * h, np.cos(dlat) - np.cos(o[..., 1]) * h


def _basis_np(p: Array) -> tuple[Array, Array, Array]:
    sl, cl = np.sin(p[..., 0]), np.cos(p[..., 0])
    sp, cp = np.sin(p[..., 1]), np.cos(p[..., 1])
    east = np.stack([-sl, cl, np.zeros_like(sl)], axis=-1)
    north = np.stack([-sp * cl, -sp * sl, cp], axis=-1)
    up = np.stack([cp * cl, cp * sl, sp], axis=-1)
    return east, north, up


def _normal_np(a: Array, b: Array) -> Array:
    eb, nb, ub = _enu_np(a, b)
    s = np.hypot(eb, nb)
    bad = s * RHO_M < MIN_LINE_M
    if np.any(bad):
        idx = tuple(int(i) for i in np.argwhere(bad)[0])
        where = "coincides with a" if ub[idx] > 0.0 else "is antipodal to a"
        raise DegenerateLineError(
            "b", f"{where} at index {idx} (within {MIN_LINE_M} m): the great circle a->b is undefined"
        )
    ea, na, _ = _basis_np(a)
    out: Array = (eb / s)[..., None] * na - (nb / s)[..., None] * ea
    return out


def _dot(u: Array, v: Array) -> Array:
    out: Array = np.einsum("...i,...i->...", u, v)
    return out


def _line_frame_np(m: Array, a: Array, b: Array) -> tuple[Array, Array]:
    m, a, b = _broadcast(m=m, a=a, b=b)
    n = _normal_np(a, b)
    em, nm, um = _basis_np(m)
    ne, nn = _dot(n, em), _dot(n, nm)
    return RHO_M * np.arctan2(_dot(n, um), np.hypot(ne, nn)), np.arctan2(-ne, nn)


def _remaining_np(m: Array, a: Array, b: Array) -> Array:
    m, a, b = _broadcast(m=m, a=a, b=b)
    n = _normal_np(a, b)
    w = np.cross(_basis_np(b)[2], n)
    em, nm, um = _basis_np(m)
    out: Array = RHO_M * np.arctan2(_dot(w, um), np.hypot(_dot(w, em), _dot(w, nm)))
    return out


# ----------------------------------------------------------------------------------------------------------
# Public API


def to_ecef(lonlat: ArrayLike) -> Array:
    """The paper's eq. (1): ``(lon_rad, lat_rad)`` -> Earth-centred Cartesian (x, y, z) in metres on the sphere.

    x points to (lon 0, lat 0), z to the North pole. Accepts shape (2,) or (..., 2); returns (3,) or (..., 3).
    """
    p = _as_array(_parse("lonlat", lonlat))
    lon, lat = p[..., 0], p[..., 1]
    cp = np.cos(lat)
    out: Array = RHO_M * np.stack([cp * np.cos(lon), cp * np.sin(lon), np.sin(lat)], axis=-1)
    return out


def enu_rotation(lonlat: ArrayLike) -> Array:
    """The paper's rotation R at one point: a (3, 3) array whose columns are East, North, Up (ECEF unit vectors).

    R is J (the Jacobian of eq. (1) with respect to (lon, lat, rho)) with each column normalised; the
    paper's M is ``R.T[:2]``. At a pole, East and North are those of the given longitude.
    """
    lon, lat = _point("lonlat", lonlat)
    return np.array(_basis_scalar(lon, lat), dtype=np.float64).T


@overload
def cross_track_m(m: LonLat, a: LonLat, b: LonLat) -> float: ...
@overload
def cross_track_m(m: ArrayLike, a: ArrayLike, b: ArrayLike) -> float | Array: ...
def cross_track_m(m: Any, a: Any, b: Any) -> float | Array:
    """Signed distance in metres, along the sphere, from m to the great circle through a and b (docs/contract.md §2).

    ``e = rho * asin(m_hat . n)``, n = a^b/|a^b| (the paper's Step 2 with the normal made unit, docs §2),
    evaluated as ``rho * atan2(m_hat . n, |n ^ m_hat|)`` so that it stays exact up to the poles of the circle.
    > 0 when m is left of a->b, 0 on the great circle, +-rho pi/2 at its poles.

    Args:
        m, a, b: ``(lon_rad, lat_rad)``, shape (2,) or (N, 2) (broadcast against each other).

    Returns:
        A float when all three are single points, else an array of the broadcast shape.

    Raises:
        InvalidArgumentError, DegenerateLineError: see the module docstring.
    """
    fast = _fast_points(m, a, b)
    if fast is not None:
        return _line_frame_scalar(*fast)[0]
    mp, ap, bp = _parse("m", m), _parse("a", a), _parse("b", b)
    if isinstance(mp, tuple) and isinstance(ap, tuple) and isinstance(bp, tuple):
        return _line_frame_scalar(mp, ap, bp)[0]
    return _line_frame_np(_as_array(mp), _as_array(ap), _as_array(bp))[0]


@overload
def line_frame(m: LonLat, a: LonLat, b: LonLat) -> tuple[float, float]: ...
@overload
def line_frame(m: ArrayLike, a: ArrayLike, b: ArrayLike) -> tuple[float, float] | tuple[Array, Array]: ...
def line_frame(m: Any, a: Any, b: Any) -> tuple[float, float] | tuple[Array, Array]:
    """Steps 2 and 5 of the paper's Section 3 (corrected): ``(e_m, phi_rad)`` of boat m for the line a->b.

    e_m is :func:`cross_track_m`. phi_rad is the direction, in the East-North frame at m (radians from East,
    counter-clockwise, in [-pi, pi]), of the circle through m parallel to the great circle a->b, i.e. of
    ``n ^ m``: on the line it is the course of the great circle a->b at m; off the line it is that course at
    the foot of the perpendicular, carried to m along the perpendicular. With these two,
    ``de/dt = v sin(theta - phi)`` exactly (docs/geodesy.md §3), as for the flat controller.

    phi is undefined at the two poles of the great circle (``|e| = rho pi/2``); it is then returned as
    atan2 of two rounding errors.

    Args:
        m, a, b: ``(lon_rad, lat_rad)``, shape (2,) or (N, 2) (broadcast).

    Returns:
        Two floats for single points, else two arrays of the broadcast shape.

    Raises:
        InvalidArgumentError, DegenerateLineError: see the module docstring.
    """
    fast = _fast_points(m, a, b)
    if fast is not None:
        return _line_frame_scalar(*fast)
    mp, ap, bp = _parse("m", m), _parse("a", a), _parse("b", b)
    if isinstance(mp, tuple) and isinstance(ap, tuple) and isinstance(bp, tuple):
        return _line_frame_scalar(mp, ap, bp)
    return _line_frame_np(_as_array(mp), _as_array(ap), _as_array(bp))


@overload
def remaining_m(m: LonLat, a: LonLat, b: LonLat) -> float: ...
@overload
def remaining_m(m: ArrayLike, a: ArrayLike, b: ArrayLike) -> float | Array: ...
def remaining_m(m: Any, a: Any, b: Any) -> float | Array:
    """Signed distance in metres from m to the great circle through b perpendicular to a->b.

    > 0 while b is still ahead (m on a's side), 0 on that circle, < 0 once b is passed. For m = a it is
    ``rho * L`` (L the angle aob) when L <= pi/2; like any distance to a great circle it never exceeds
    ``rho pi/2`` in magnitude (so for lines longer than a quarter of the Earth it is not the along-track
    distance, only its sign is).

    Raises:
        InvalidArgumentError, DegenerateLineError: see the module docstring.
    """
    fast = _fast_points(m, a, b)
    if fast is not None:
        return _remaining_scalar(*fast)
    mp, ap, bp = _parse("m", m), _parse("a", a), _parse("b", b)
    if isinstance(mp, tuple) and isinstance(ap, tuple) and isinstance(bp, tuple):
        return _remaining_scalar(mp, ap, bp)
    return _remaining_np(_as_array(mp), _as_array(ap), _as_array(bp))


@overload
def distance_m(p: LonLat, q: LonLat) -> float: ...
@overload
def distance_m(p: ArrayLike, q: ArrayLike) -> float | Array: ...
def distance_m(p: Any, q: Any) -> float | Array:
    """Great-circle distance in metres between p and q on the sphere of radius :data:`RHO_M`.

    ``rho * atan2(|(E, N)|, U)`` with (E, N, U) the components of q in p's tangent frame (Vincenty's form):
    accurate from millimetres to antipodes, unlike acos (near 0) or haversine (near pi).
    """
    fast = _fast_points(p, q)
    pp, qp = (fast[0], fast[1]) if fast is not None else (_parse("p", p), _parse("q", q))
    if isinstance(pp, tuple) and isinstance(qp, tuple):
        e, n, u = _enu_scalar(pp[0], pp[1], qp[0], qp[1])
        return RHO_M * math.atan2(math.hypot(e, n), u)
    pa, qa = _broadcast(p=_as_array(pp), q=_as_array(qp))
    e_, n_, u_ = _enu_np(pa, qa)
    out: Array = RHO_M * np.arctan2(np.hypot(e_, n_), u_)
    return out


def course_rad(p: ArrayLike, q: ArrayLike) -> float:
    """Initial course of the great circle from p to q, radians from East counter-clockwise, in [-pi, pi] (atan2).

    (The compass azimuth is pi/2 minus this; see :mod:`common.frames`.)

    Raises:
        DegenerateLineError: naming ``q`` when q is within :data:`MIN_LINE_M` of p or of its antipode.
    """
    pp, qp = _point("p", p), _point("q", q)
    e, n, u = _enu_scalar(pp[0], pp[1], qp[0], qp[1])
    if math.hypot(e, n) * RHO_M < MIN_LINE_M:
        where = "coincides with p" if u > 0.0 else "is antipodal to p"
        raise DegenerateLineError("q", f"{where} (within {MIN_LINE_M} m): the course is undefined")
    return math.atan2(n, e)


def _destination_unit(lon: float, lat: float, de: float, dn: float, c: float) -> LonLat:
    """Point at angle c along the great circle leaving (lon, lat) in the horizontal direction (de, dn) (unit)."""
    east, north, up = _basis_scalar(lon, lat)
    cc, sc = math.cos(c), math.sin(c)
    x = cc * up[0] + sc * (de * east[0] + dn * north[0])
    y = cc * up[1] + sc * (de * east[1] + dn * north[1])
    z = cc * up[2] + sc * (de * east[2] + dn * north[2])
    return math.atan2(y, x), math.atan2(z, math.hypot(x, y))


def destination(p: ArrayLike, theta_rad: float, distance_m: float) -> LonLat:
    """The point reached from p after ``distance_m`` metres along the great circle of initial course theta_rad.

    theta_rad: radians from East, counter-clockwise (the paper's frame). A negative distance goes backwards.
    Returns ``(lon_rad, lat_rad)`` with the longitude in [-pi, pi]. This is :func:`lonlat_from_enu` at
    origin p of ``distance_m (cos theta, sin theta)``; the simulator converts a step of local motion with it.

    Raises:
        InvalidArgumentError: naming the argument for a bad p or a non-finite angle or distance.
    """
    lon, lat = _point("p", p)
    theta = finite_float("theta_rad", theta_rad)
    d = finite_float("distance_m", distance_m)
    return _destination_unit(lon, lat, math.cos(theta), math.sin(theta), d / RHO_M)


def enu_from_lonlat(origin: ArrayLike, points: ArrayLike) -> Array:
    """Azimuthal equidistant coordinates (x East, y North, metres) of points in the tangent plane at origin.

    A point at great-circle distance d and initial course beta (from East, CCW) from the origin maps to
    ``d (cos beta, sin beta)``: distances and courses from the origin are exact; the frame at the origin is
    the local East-North frame (so headings measured there need no change). Other distances are stretched
    across the radius by at most d/(rho sin(d/rho)) - 1 ~ (d/rho)^2/6: 4.1e-5 (4 m per 100 km) at
    d = 100 km from the origin, 4.1e-7 at 10 km (docs/geodesy.md §5 has the measured numbers).

    Args:
        origin: ``(lon_rad, lat_rad)``, shape (2,) or (..., 2).
        points: ``(lon_rad, lat_rad)``, shape (2,) or (..., 2), broadcast against origin.

    Returns:
        float64 array of shape (..., 2).

    Raises:
        InvalidArgumentError: naming ``points`` for a point within :data:`MIN_LINE_M` of the antipode of the
            origin (where the projection is not defined), and for bad input as in the module docstring.
    """
    o = _as_array(_parse("origin", origin))
    p = _as_array(_parse("points", points))
    o, p = _broadcast(origin=o, points=p)
    e, n, u = _enu_np(o, p)
    s = np.hypot(e, n)  # sin(d / rho)
    bad = (u < 0.0) & (s * RHO_M < MIN_LINE_M)
    if np.any(bad):
        raise InvalidArgumentError("points", "antipodal to origin: the azimuthal equidistant map is undefined there")
    c = np.arctan2(s, u)  # d / rho
    with np.errstate(divide="ignore", invalid="ignore"):
        # c/s -> 1 as s -> 0 (u > 0 there); c/s is accurate for small s since atan2(s, u) ~ s.
        scale = np.where(s > 0.0, c / np.where(s > 0.0, s, 1.0), 1.0) * RHO_M
    out: Array = np.stack([scale * e, scale * n], axis=-1)
    return out


def lonlat_from_enu(origin: ArrayLike, xy_m: ArrayLike) -> Array:
    """Inverse of :func:`enu_from_lonlat`: azimuthal equidistant (x East, y North, metres) -> (lon_rad, lat_rad).

    The point at distance |xy| along the great circle leaving the origin with course atan2(y, x). Longitudes
    are returned in [-pi, pi]. Any finite xy is accepted (beyond rho pi the circle wraps around).

    Returns:
        float64 array of shape (..., 2).

    Raises:
        InvalidArgumentError: naming the argument, for bad input as in the module docstring.
    """
    o = _as_array(_parse("origin", origin))
    xy = finite_array("xy_m", xy_m, last_dims=(2,))
    o, xy = _broadcast(origin=o, xy_m=xy)
    east, north, up = _basis_np(o)
    d = np.hypot(xy[..., 0], xy[..., 1])
    c = d / RHO_M
    # sin(c)/c times xy/rho: the horizontal part of the unit vector; np.sinc(x) = sin(pi x)/(pi x).
    k = np.sinc(c / _PI) / RHO_M
    vec = np.cos(c)[..., None] * up + (k * xy[..., 0])[..., None] * east + (k * xy[..., 1])[..., None] * north
    lon = np.arctan2(vec[..., 1], vec[..., 0])
    lat = np.arctan2(vec[..., 2], np.hypot(vec[..., 0], vec[..., 1]))
    out: Array = np.stack([lon, lat], axis=-1)
    return out


@overload
def grid_convergence_rad(origin: LonLat, points: LonLat) -> float: ...
@overload
def grid_convergence_rad(origin: ArrayLike, points: ArrayLike) -> float | Array: ...
def grid_convergence_rad(origin: Any, points: Any) -> float | Array:
    """Angle gamma (radians, counter-clockwise) by which the local East-North frame at each point is turned in
    the :func:`enu_from_lonlat` grid of ``origin``: ``theta_grid = theta_true + gamma`` for headings, courses
    and wind directions.

    Great circles through the origin map to straight radial lines, so the course beta2 at p of the great circle
    from the origin maps to the grid course beta of p: gamma = beta2 - beta (azimuths, clockwise), about
    (d/rho) tan(lat) sin(beta) (0.09 deg at 10 km East of the origin at 45 deg N, 0.9 deg at 100 km). The grid is
    not conformal away from the origin: a direction at angle A from the radial one also turns by up to
    (c/sin(c) - 1) sin(2 A)/2 ~ (d/rho)^2/12 (2e-5 rad at 100 km), which gamma leaves out. 0 at the origin.

    Returns:
        gamma in (-pi, pi] (:func:`common.frames.wrap_pi`): a float for single points, else an array of the
        broadcast shape.
    """
    fast = _fast_points(origin, points)
    if fast is not None:
        (o_lon, o_lat), (p_lon, p_lat) = fast
        e, n, _ = _enu_scalar(o_lon, o_lat, p_lon, p_lat)
        if e == 0.0 and n == 0.0:
            return 0.0
        e2, n2, _ = _enu_scalar(p_lon, p_lat, o_lon, o_lat)
        # beta2 = azimuth at p back toward the origin + pi; the pi cancels in the paper's CCW angles.
        return wrap_pi_unchecked(math.atan2(-e2, -n2) - math.atan2(e, n))
    o = _as_array(_parse("origin", origin))
    p = _as_array(_parse("points", points))
    o, p = _broadcast(origin=o, points=p)
    e_, n_, _ = _enu_np(o, p)
    e2_, n2_, _ = _enu_np(p, o)
    gamma = wrap_pi_array_unchecked(np.arctan2(-e2_, -n2_) - np.arctan2(e_, n_))
    out: Array = np.where((e_ == 0.0) & (n_ == 0.0), 0.0, gamma)
    return out


def _q_values(q: Any, n: int) -> NDArray[np.int64]:
    if isinstance(q, bool):
        raise InvalidArgumentError("q", "expected +1 or -1, got bool")
    arr = np.asarray(q)
    if arr.dtype == np.bool_ or not (np.issubdtype(arr.dtype, np.integer) or np.issubdtype(arr.dtype, np.floating)):
        raise InvalidArgumentError("q", f"expected +1/-1 values, got dtype {arr.dtype}")
    if arr.ndim > 1 or (arr.ndim == 1 and arr.shape[0] != n):
        raise InvalidArgumentError("q", f"expected shape () or ({n},), got shape {arr.shape}")
    ok = (arr == 1) | (arr == -1)
    if not np.all(ok):
        raise InvalidArgumentError("q", "must be +1 or -1")
    return np.broadcast_to(arr, (n,)).astype(np.int64)


def _angles(name: str, value: Any, n: int) -> Array:
    arr = finite_array(name, value)
    if arr.ndim > 1 or (arr.ndim == 1 and arr.shape[0] != n):
        raise InvalidArgumentError(name, f"expected shape () or ({n},), got shape {arr.shape}")
    return np.broadcast_to(arr, (n,))


def follow_line_geodetic(  # noqa: PLR0917 - docs/contract.md §2 fixes this positional order
    theta: Any,
    psi: Any,
    a: Any,
    b: Any,
    m: Any,
    q: Any,
    params: ControllerParams = ControllerParams(),  # noqa: B008 - frozen, shared, the contract's default
) -> tuple[Any, Any, Any]:
    """The paper's Section 3 controller: ``rudder, sail_max, q = follow_line_geodetic(theta, psi, a, b, m, q)``.

    docs/contract.md §2; note the paper's argument order (theta, psi, a, b, m). Steps 1-2 and 4-5 are
    :func:`line_frame` (corrected, see the module docstring), Steps 3 and 6-14 are
    :func:`common.controller.decide` (Steps 2 and 4-12 of Section 2). Pure: q goes in and comes out.

    Args:
        theta: heading, radians from East counter-clockwise in the local East-North frame at m: float or (N,).
        psi: direction the wind blows toward, same frame: float or (N,).
        a, b: the line a->b, ``(lon_rad, lat_rad)``: shape (2,) or (N, 2).
        m: the boat, ``(lon_rad, lat_rad)``: shape (2,) or (N, 2).
        q: the favoured tack, +1 or -1: int or (N,).
        params: controller parameters (the integrator needs state and is not used here).

    Returns:
        ``(rudder_rad, sail_max_rad, q)``: floats and an int for one boat; arrays of shape (N,) (float64,
        float64, int64) as soon as one argument carries N boats.

    Raises:
        InvalidArgumentError: naming the argument (NaN/inf, latitude out of range, wrong shape, q not +-1).
        DegenerateLineError: naming ``b`` when a and b coincide or are antipodal.
    """
    fast = _fast_points(m, a, b)
    # decide checks theta and psi too, but would name them theta_rad/psi_rad: non-finite ones go the long way.
    if (
        fast is not None
        and type(theta) in _REALS
        and type(psi) in _REALS
        and math.isfinite(theta)
        and math.isfinite(psi)
    ):
        e, phi = _line_frame_scalar(*fast)
        d = decide(e, phi, theta, psi, q, params)
        return d.rudder_rad, d.sail_max_rad, d.q
    mp, ap, bp = _parse("m", m), _parse("a", a), _parse("b", b)
    if (
        isinstance(mp, tuple)
        and isinstance(ap, tuple)
        and isinstance(bp, tuple)
        and np.ndim(theta) == 0
        and np.ndim(psi) == 0
        and np.ndim(q) == 0
    ):
        e, phi = _line_frame_scalar(mp, ap, bp)
        d = decide(e, phi, finite_float("theta", theta), finite_float("psi", psi), q, params)
        return d.rudder_rad, d.sail_max_rad, d.q
    e_arr, phi_arr = _line_frame_np(_as_array(mp), _as_array(ap), _as_array(bp))
    if e_arr.ndim > 1:
        raise InvalidArgumentError("m", f"expected shape (2,) or (N, 2) for m, a and b, got {e_arr.shape} boats")
    n = int(e_arr.shape[0]) if e_arr.ndim == 1 else max(np.size(theta), np.size(psi), np.size(q))
    e_arr = np.broadcast_to(e_arr, (n,))
    phi_arr = np.broadcast_to(phi_arr, (n,))
    theta_arr = _angles("theta", theta, n)
    psi_arr = _angles("psi", psi, n)
    q_arr = _q_values(q, n)
    rudder = np.empty(n)
    sail = np.empty(n)
    q_out = np.empty(n, dtype=np.int64)
    # decide is the scalar shared core; a fleet is tens of boats, so a loop costs microseconds per boat.
    for i in range(n):
        d = decide(float(e_arr[i]), float(phi_arr[i]), float(theta_arr[i]), float(psi_arr[i]), int(q_arr[i]), params)
        rudder[i], sail[i], q_out[i] = d.rudder_rad, d.sail_max_rad, d.q
    return rudder, sail, q_out


@dataclass(frozen=True, slots=True)
class GeodeticGeometry:
    """The :class:`common.follower.LineGeometry` of the sphere: points are ``(lon_rad, lat_rad)``.

    ``line_error`` is :func:`line_frame` and ``remaining_m`` is :func:`remaining_m`, for single points.
    """

    def line_error(self, m: Any, a: Any, b: Any) -> tuple[float, float]:
        """(e_m, phi_rad) of boat m for the great circle a->b; see :func:`line_frame`."""
        fast = _fast_points(m, a, b)
        if fast is not None:
            return _line_frame_scalar(*fast)
        return _line_frame_scalar(_point("m", m), _point("a", a), _point("b", b))

    def remaining_m(self, m: Any, a: Any, b: Any) -> float:
        """Signed distance from m to the great circle through b perpendicular to a->b; see :func:`remaining_m`."""
        fast = _fast_points(m, a, b)
        if fast is not None:
            return _remaining_scalar(*fast)
        return _remaining_scalar(_point("m", m), _point("a", a), _point("b", b))

    def measure(self, m: Any, a: Any, b: Any) -> tuple[float, float, float]:
        """``(e_m, phi_rad, remaining_m)`` in one pass: :meth:`line_error` and :meth:`remaining_m` (the same
        numbers), with the line's normal vectors cached per (a, b). Raises as they do."""
        if type(a) is tuple and type(b) is tuple and type(m) is tuple and len(m) == 2:
            # A line already measured was validated then: only m is checked (the per-frame path).
            vectors = _LINES.get((a, b))
            lon, lat = m
            if (
                vectors is not None
                and type(lon) is float
                and type(lat) is float
                and -_LON_LIMIT_RAD <= lon <= _LON_LIMIT_RAD
                and -_HALF_PI <= lat <= _HALF_PI
            ):
                return _measure_with(vectors[0], vectors[1], lon, lat)
        fast = _fast_points(m, a, b)
        if fast is not None:
            return _measure_scalar(*fast)
        return _measure_scalar(_point("m", m), _point("a", a), _point("b", b))


GEODETIC = GeodeticGeometry()
"""The geometry to give :class:`common.follower.LineFollower` for waypoints in ``(lon_rad, lat_rad)``."""
