"""Uncertainty boxes of AIS contacts and of our own boat for the paper's Proposition 1 (Section 4).

Layout (docs/contract.md §2): a box is a float array of shape (..., 2, 2); ``[..., k, 0]`` is the lower and
``[..., k, 1]`` the upper bound of coordinate k (0 = x East, 1 = y North) of the local flat frame
(:class:`common.ais.projection.LocalFrame`), in m/s for the velocity boxes ``[a]`` and metres for the
position boxes ``[b]`` at the reference time ``t_s`` (the paper's t = 0).

What the boxes promise (docs/ais.md has the derivations): if every assumption below holds, the vessel's map
position at every ``t`` in ``[0, horizon_s]`` after ``t_s`` lies in ``[b] + t [a]``. That is all Proposition 1
needs: its proof fixes one instant t, and at that instant the mean velocity since ``t_s`` lies in ``[a]`` when
the velocity did at all times (a box is convex), so a vessel that changes course *within* its velocity box
is covered, not only one on a straight line.

Assumptions (each a documented parameter of :class:`BoxParams`): the vessel's true velocity stays within
the SOG/COG allowances of its last report (or, unknown or stale, within its class's maximum speed); its GNSS
position is within the accuracy radius of the reported one; a fix is dated as in :mod:`common.ais.contacts`.
A vessel too slow for its COG (below ``cog_min_sog_kn``) takes its course from its track instead
(:func:`track_course`), under the same course allowance held over no longer a time.

Other stations (docs/ais.md §3): a SAR aircraft (type 9) may fly any direction (aircraft turn fast) at its
speed allowance, or up to ``max_speed_sar_mps`` (above the 1022 kn top of its SOG field) when unknown or
stale; an aid to navigation (type 21) does not move (velocity box [0, 0], no allowance): a fixed one at all,
a floating one within ``aton_swing_m`` of where it reported, unless it says it is off position (adrift: any
direction up to ``aton_drift_mps``) or is stale (it may have broken loose since).

Functions here never raise on contact data (that was validated when decoded); they raise
:class:`common.errors.InvalidArgumentError` naming the argument for bad arguments (NaN times, shapes).
"""

from __future__ import annotations

import functools
import math
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass, fields
from operator import attrgetter
from typing import ClassVar, NamedTuple, Protocol, Self, runtime_checkable

import numpy as np
from numpy.typing import ArrayLike, NDArray

from common.ais.decode import FLOATING_AID_TYPES, MPS_PER_KNOT, PositionReport
from common.ais.projection import SPHERE_SCALE_HI, SPHERE_SCALE_LO, LocalFrame, frame_distortion, length_scale
from common.ais.records import Contact, Fix
from common.box import meet
from common.errors import InvalidArgumentError
from common.frames import compass_deg_to_theta, wrap_pi
from common.geodesy import RHO_M, enu_from_lonlat
from common.intervals import (
    add_down,
    add_up,
    fast_add_down,
    fast_add_up,
    fast_div_up,
    fast_mul_down,
    fast_mul_up,
    fast_scale,
    fast_sub_down,
    fast_sub_up,
    mul_bounds,
    mul_down,
    mul_down_by,
    mul_up,
    mul_up_by,
    next_down,
    sub_down,
    sub_up,
)
from common.validate import check_fields, finite_array, finite_float

__all__ = [
    "TRACK_FIXES",
    "BoxParams",
    "ContactBoxes",
    "FixColumns",
    "FixSource",
    "FixTable",
    "FrameFixes",
    "TrackPair",
    "contact_boxes",
    "contact_extent_m",
    "course_sector",
    "fix_rows",
    "fix_table",
    "frame_boxes",
    "frame_fixes",
    "own_boxes",
    "own_support",
    "reporting_interval_s",
    "safety_distance_m",
    "sector_box",
    "track_course",
    "track_pair_bounds",
]

Array = NDArray[np.float64]
_TWO_PI = 2.0 * math.pi
_NAV_AT_ANCHOR, _NAV_MOORED = 1, 5
_MAX_RANGE_M = 5.0e6
# True metres to map metres anywhere within _MAX_RANGE_M of the origin (the map's length scale there).
_RANGE_SCALE = SPHERE_SCALE_HI * float(length_scale(_MAX_RANGE_M))
_LARGE_AIDS = frozenset({3, 31})  # fixed structure off shore; light vessel / LANBY / rig (ITU-R M.1371-5 Table 74)
TRACK_FIXES = 8  # earlier fine fixes a contact's track holds at most (common.ais.contacts.TableParams.track_fixes)
# The largest angle between a true (WGS84) East/North velocity and its image on the sphere: a diagonal map
# diag(a, b) turns a direction by at most asin(|a - b| / (a + b)), a and b in [SPHERE_SCALE_LO, SPHERE_SCALE_HI].
_ANISO_RAD = math.asin((SPHERE_SCALE_HI - SPHERE_SCALE_LO) / (SPHERE_SCALE_HI + SPHERE_SCALE_LO)) * (1.0 + 1e-9)


@dataclass(frozen=True, kw_only=True)
class BoxParams:
    """Allowances of the contact boxes (docs/ais.md §2 justifies each value).

    Attributes:
        sog_abs_kn, sog_rel: SOG allowance ``+-(resolution + sog_abs_kn + sog_rel * SOG)``: GNSS speed
            noise and the speed changes of a vessel in a seaway between two reports.
        cog_allowance_deg: COG allowance ``+-(resolution + this)``: GNSS course noise, yaw in waves, gentle
            course changes between reports.
        cog_min_sog_kn: below this SOG the COG of a GNSS is noise: the whole circle of directions is used.
        accuracy_high_m, accuracy_low_m: position radius for the accuracy flag 1 ("better than 10 m",
            DGNSS) and 0 ("worse than 10 m", autonomous GNSS): 10 m and 30 m.
        max_speed_a_mps, max_speed_b_mps: speed bound when SOG is unknown or the contact is stale: 25 m/s
            (48.6 kn, above the service speed of high-speed craft) for class A (and type 27 / unknown
            class), 15 m/s (29 kn) for class B (leisure and small craft).
        stale_factor, stale_min_s, stale_after_s: a fix is stale once older than
            ``min(stale_after_s, max(stale_min_s, stale_factor * reporting interval))``; a stale fix gets
            the maximal boxes (any direction at up to the class's maximum speed since the fix).
        drop_after_s: fixes older than this are left out (chart plotters drop targets after ~10 min).
        max_range_m: fixes farther than this from the frame's origin are left out: no vessel covers that
            distance within a collision horizon, and the flat frame's error bounds stay small (a global feed
            may carry vessels on the other side of the Earth).
        extent_a_along_m, extent_a_across_m, extent_b_along_m, extent_b_across_m: distances from the
            position reference point to the hull's ends when the dimensions are unknown.
        min_extent_m: the smallest hull radius used, whatever the dimensions say.
        max_speed_sar_mps: speed bound of a SAR aircraft (type 9) whose SOG is unknown, "1022 kn or more",
            or stale: 530 m/s, above the field's 1022 kn (525.8 m/s). An area that sees only helicopters
            may lower it (80 m/s covers them); every stale aircraft otherwise makes a disc of hundreds of km.
        aton_drift_mps: speed of a floating aid to navigation adrift (off position) or stale: 6.5 m/s
            (12.6 kn), above the strongest tidal streams of European coasts (Raz Blanchard, about 12 kn at
            springs) plus the windage of a buoy; a fixed or virtual aid never moves.
        aton_swing_m: how far a floating aid on position may be from where it reported: a buoy swings on a
            chain of about three times the depth, and its off-position alarm's guard zone is set around its
            charted position, so 100 m (a 50 m guard zone's diameter) from any reported point.
        extent_aton_m: along and across extent of an aid without dimensions (a large buoy is 3-5 m across);
            aid types 3 (fixed structure off shore) and 31 (light vessel, LANBY, rig) take class A's instead.
        extent_sar_m: along and across extent of a SAR aircraft (type 9 has no dimensions; a C-130's
            wingspan is 40 m).
        track_course: below ``cog_min_sog_kn``, the course arc from the contact's track (its successive fine
            fixes, :attr:`common.ais.records.Contact.track`) where that is tighter than every direction
            (:func:`track_course`: the COG's assumption, the course within ``+-(res + cog_allowance_deg)``
            of a fixed one, held from the oldest fix used, which must not be stale, to the horizon's end).
    """

    sog_abs_kn: float = 0.5
    sog_rel: float = 0.05
    cog_allowance_deg: float = 5.0
    cog_min_sog_kn: float = 2.0
    accuracy_high_m: float = 10.0
    accuracy_low_m: float = 30.0
    max_speed_a_mps: float = 25.0
    max_speed_b_mps: float = 15.0
    stale_factor: float = 3.0
    stale_min_s: float = 60.0
    stale_after_s: float = 360.0
    drop_after_s: float = 600.0
    max_range_m: float = 500_000.0
    extent_a_along_m: float = 100.0
    extent_a_across_m: float = 20.0
    extent_b_along_m: float = 15.0
    extent_b_across_m: float = 4.0
    min_extent_m: float = 2.0
    max_speed_sar_mps: float = 530.0
    aton_drift_mps: float = 6.5
    aton_swing_m: float = 100.0
    extent_aton_m: float = 10.0
    extent_sar_m: float = 30.0
    track_course: bool = True

    def __post_init__(self) -> None:
        check_fields(self, non_negative=[f for f in self.__dataclass_fields__ if f != "track_course"])
        if self.drop_after_s < self.stale_after_s:
            raise InvalidArgumentError("drop_after_s", "must be >= stale_after_s")
        if self.max_range_m > _MAX_RANGE_M:
            raise InvalidArgumentError(
                "max_range_m", f"must be <= {_MAX_RANGE_M:g} (the frame's bounds degrade beyond)"
            )


def sector_box(speed_lo: ArrayLike, speed_hi: ArrayLike, theta_lo_rad: ArrayLike, width_rad: ArrayLike) -> Array:
    """Exact bounding box of the annular sector ``{s (cos t, sin t) : s in [lo, hi], t in [t_lo, t_lo + w]}``.

    Angles in the paper's frame (radians from East, counter-clockwise); ``0 <= speed_lo <= speed_hi``;
    ``width_rad >= 2 pi`` means every direction. Returns shape (..., 2, 2) (docs/contract.md §2 layout).

    Derivation: s and t are independent, so the x-range is the interval product ``[lo, hi] * cos([t])``
    and the y-range ``[lo, hi] * sin([t])``; ``cos`` over the arc reaches +1 (-1) only if the arc contains
    0 (pi) mod 2 pi, ``sin`` +1 (-1) only if it contains pi/2 (3 pi/2), else its extremes are at the arc's
    ends. With ``s >= 0`` the product's bounds are ``hi * min`` or ``lo * min`` by the sign of ``min``
    (likewise for max). The result is widened by 1e-12 (1 + hi) against rounding of cos/sin.

    From :data:`SECTOR_MANY_MIN` entries on (a fix table's 10,000 contacts) the arcs' extremes are those of
    :func:`_arc_extremes_many`: the same floats, fewer passes.
    """
    s_lo, s_hi, t0, w = np.broadcast_arrays(
        *(np.asarray(v, dtype=np.float64) for v in (speed_lo, speed_hi, theta_lo_rad, width_rad))
    )
    many = _arc_extremes_many if t0.size >= SECTOR_MANY_MIN else _arc_extremes
    cos_lo, cos_hi, sin_lo, sin_hi = many(t0, w)
    out = np.empty((*s_lo.shape, 2, 2))
    with np.errstate(over="ignore", under="ignore"):
        # The pad covers cos and sin (within 1e-16 relative); the products and the widening round outward.
        pad = fast_mul_up(1e-12, fast_add_up(1.0, s_hi))
        out[..., 0, 0] = fast_sub_down(fast_mul_down(np.where(cos_lo < 0, s_hi, s_lo), cos_lo), pad)
        out[..., 0, 1] = fast_add_up(fast_mul_up(np.where(cos_hi > 0, s_hi, s_lo), cos_hi), pad)
        out[..., 1, 0] = fast_sub_down(fast_mul_down(np.where(sin_lo < 0, s_hi, s_lo), sin_lo), pad)
        out[..., 1, 1] = fast_add_up(fast_mul_up(np.where(sin_hi > 0, s_hi, s_lo), sin_hi), pad)
    return out


#: From this many arcs on, :func:`sector_box` takes :func:`_arc_extremes_many` (below, its few extra passes
#: cost more than they save).
SECTOR_MANY_MIN = 512
# The axis directions an arc may contain: cos is 1 at 0 and -1 at pi, sin 1 at pi/2 and -1 at 3 pi/2.
_AXES = (0.0, math.pi, 0.5 * math.pi, 1.5 * math.pi)


def _arc_extremes(
    t0: Array, w: Array, mod: Callable[[Array], Array] | None = None
) -> tuple[Array, Array, Array, Array]:
    """``(cos_lo, cos_hi, sin_lo, sin_hi)`` over each arc ``[t0, t0 + w]`` (:func:`sector_box`): -1 or 1 where
    the arc contains the axis direction (``(angle - t0) mod 2 pi <= w``, the modulo ``mod``, numpy's remainder
    if None), else the extreme of the arc's ends."""
    full = w >= _TWO_PI
    t1 = t0 + w
    c0, c1, n0, n1 = np.cos(t0), np.cos(t1), np.sin(t0), np.sin(t1)

    def contains(angle: float) -> NDArray[np.bool_]:
        d = angle - t0
        out: NDArray[np.bool_] = full | ((np.remainder(d, _TWO_PI) if mod is None else mod(d)) <= w)
        return out

    zero, pi, north, south = _AXES
    cos_hi = np.where(contains(zero), 1.0, np.maximum(c0, c1))
    cos_lo = np.where(contains(pi), -1.0, np.minimum(c0, c1))
    sin_hi = np.where(contains(north), 1.0, np.maximum(n0, n1))
    sin_lo = np.where(contains(south), -1.0, np.minimum(n0, n1))
    return cos_lo, cos_hi, sin_lo, sin_hi


def _mod_2pi_near(d: Array) -> Array:
    """``np.remainder(d, 2 pi)`` (the float ``2 pi``) for ``d`` in ``[-2 pi, 4 pi)``, up to the sign of a zero
    result: numpy takes ``fmod(d, 2 pi)`` (exact), then adds ``2 pi`` to a negative one. ``fmod`` is ``d`` itself
    for ``|d| < 2 pi`` and the exact difference ``d - 2 pi`` for ``d`` in ``[2 pi, 4 pi)`` (Sterbenz's lemma), a
    zero at ``d = -2 pi`` or ``2 pi``; so one rounded addition below 0, one exact subtraction at or above 2 pi,
    else ``d``: the same floats without fmod (a quarter of its cost)."""
    out: Array = np.where(d < 0.0, d + _TWO_PI, np.where(d >= _TWO_PI, d - _TWO_PI, d))
    return out


def _arc_extremes_many(t0: Array, w: Array) -> tuple[Array, Array, Array, Array]:
    """:func:`_arc_extremes`, the same floats: cos and sin only of the arcs short of the full circle (a full one
    contains every axis direction: its extremes are -1 and 1 whatever its ends), and for ``|t0| <= 4`` (the
    differences ``angle - t0`` of the axis directions in ``[-4, 4 + 3 pi / 2]``) the modulo of
    :func:`_mod_2pi_near`. cos and sin are elementwise: an entry's float does not depend on the array around it."""
    shape = t0.shape
    t0, w = t0.reshape(-1), w.reshape(-1)
    part = np.flatnonzero(~(w >= _TWO_PI))  # NaN widths too: their ends decide (NaN), as in _arc_extremes
    if part.size == t0.size:
        tp, wp = t0, w
    else:
        tp, wp = t0[part], w[part]
    mod = _mod_2pi_near if bool((np.abs(tp) <= 4.0).all()) else None
    got = _arc_extremes(tp, wp, mod)
    if part.size == t0.size:
        return tuple(x.reshape(shape) for x in got)  # type: ignore[return-value]  # four arrays
    out = []
    for x, full_value in zip(got, (-1.0, 1.0, -1.0, 1.0), strict=True):
        y = np.full(t0.size, full_value)
        y[part] = x
        out.append(y.reshape(shape))
    return out[0], out[1], out[2], out[3]


def course_sector(cog_deg: ArrayLike, half_width_deg: ArrayLike) -> tuple[Array, Array]:
    """A course arc ``cog +- half_width`` (degrees clockwise from North) as ``(theta_lo_rad, width_rad)``.

    theta_lo is the paper-frame angle of ``cog + half_width`` (clockwise courses are counter-clockwise
    angles reversed), converted by :func:`common.frames.compass_deg_to_theta`.
    """
    cog = finite_array("cog_deg", cog_deg)
    half = finite_array("half_width_deg", half_width_deg)
    theta_lo = compass_deg_to_theta(np.asarray(cog + half, dtype=np.float64))
    return np.asarray(theta_lo, dtype=np.float64), np.radians(2.0 * half)


def _local_distortion(radius_m: Array, lat_rad: Array) -> tuple[Array, Array]:
    """:func:`common.ais.projection.frame_distortion` per row (each row's own origin latitude): the same bound."""
    sigma = np.abs(radius_m) / RHO_M
    phi0 = np.abs(lat_rad)
    cos0 = np.cos(phi0)
    with np.errstate(divide="ignore", invalid="ignore"):
        s = np.where(cos0 > 0.0, np.sin(np.minimum(sigma, math.pi / 2)) / np.where(cos0 > 0.0, cos0, 1.0), np.inf)
        lam = np.arcsin(np.minimum(s, 1.0))
    k = length_scale(np.abs(radius_m))
    eps = (k - 1.0) + lam * np.sin(np.minimum(math.pi / 2, phi0 + sigma))
    out: Array = np.where((s >= 1.0) | (phi0 + sigma >= math.pi / 2), np.inf, eps * (1.0 + 1e-9) + 1e-15)
    return out, k


class TrackPair(NamedTuple):
    """What :func:`track_pair_bounds` gives per pair of fixes (i before j), every bound rounded outward.

    Attributes:
        span_s: >= ``t_hi_j - t_lo_i``, the longest time between the two instants.
        reach_m: >= ``vmax SPHERE_SCALE_HI span + r_i + r_j``: how far from j's reported point the path
            between them and i's reported point may be (sphere metres).
        scale, distortion: the map's length scale k and velocity distortion eps over ``reach_m`` (grown by
            1e-6 relative and 1 m) around j's point (:func:`common.ais.projection.frame_distortion`).
        error_m: >= ``k (r_i + r_j) + 1e-6``: how far the reported displacement may be from the true one (map
            metres).
        dist_m: <= ``|D|``, the reported displacement's length (two steps below ``hypot``, at least 0).
        ratio: >= ``error_m / dist_m``.
        eta_rad: >= ``asin(eps) + asin((HI - LO) / (HI + LO))``: how far a map velocity's direction may be from
            the true course (eps the map's velocity distortion over ``reach_m``).
        half_rad: >= ``asin(ratio) + 2 turn + eta`` (+ 1e-12 rad for ``asin``): the half-width of the arc of
            courses around D's direction.
        good: whether the pair gives an arc: ``dist_m > error_m``, ``|D|`` within what vmax covers between them
            (``k reach + error``), the map's bound finite and below 1, and ``half_rad < pi``.
    """

    span_s: Array
    reach_m: Array
    scale: Array
    distortion: Array
    error_m: Array
    dist_m: Array
    ratio: Array
    eta_rad: Array
    half_rad: Array
    good: NDArray[np.bool_]


def track_pair_bounds(
    d_xy_m: ArrayLike,
    *,
    t_lo_i_s: ArrayLike,
    t_hi_j_s: ArrayLike,
    radius_i_m: ArrayLike,
    radius_j_m: ArrayLike,
    vmax_mps: ArrayLike,
    turn_rad: ArrayLike,
    lat_j_rad: ArrayLike,
) -> TrackPair:
    """The arithmetic of :func:`track_course` for pairs of fixes (P, one per entry): ``d_xy_m`` (P, 2) the
    reported displacement from i to j in the map centred at j's reported point, the rest (P,) as there."""
    d_xy = np.asarray(d_xy_m, dtype=np.float64)
    t_lo_i, t_hi_j, r_i, r_j, vmax, turn, lat_j = (
        np.asarray(x, dtype=np.float64)
        for x in (t_lo_i_s, t_hi_j_s, radius_i_m, radius_j_m, vmax_mps, turn_rad, lat_j_rad)
    )
    with np.errstate(over="ignore", invalid="ignore"):
        span = sub_up(t_hi_j, t_lo_i)
        r_sum = add_up(r_i, r_j)
        reach = add_up(mul_up(mul_up(vmax, SPHERE_SCALE_HI), span), r_sum)
        eps, k = _local_distortion(reach * (1.0 + 1e-6) + 1.0, lat_j)
        error = add_up(mul_up(k, r_sum), 1e-6)
        dist = np.maximum(next_down(next_down(np.hypot(d_xy[..., 0], d_xy[..., 1]))), 0.0)
        ratio = fast_div_up(error, np.where(dist > 0.0, dist, 1.0))
        eta = add_up(np.arcsin(np.minimum(eps, 1.0)), _ANISO_RAD)
        half = add_up(add_up(add_up(np.arcsin(np.minimum(ratio, 1.0)), mul_up(2.0, turn)), eta), 1e-12)
        good = (
            (dist > error)
            & (ratio < 1.0)
            & (dist <= add_up(mul_up(k, reach), error))
            & np.isfinite(eps)
            & (eps < 1.0)
            & (half < math.pi)
        )
    return TrackPair(span, reach, k, eps, error, dist, ratio, eta, half, good)


def track_course(
    lonlat_rad: ArrayLike,
    *,
    t_lo_s: ArrayLike,
    t_hi_s: ArrayLike,
    radius_m: ArrayLike,
    usable: ArrayLike,
    vmax_mps: ArrayLike,
    turn_rad: ArrayLike,
) -> tuple[Array, Array]:
    """The arc that holds a vessel's course from now on, from its successive fixes: ``(cog_deg, half_deg)``.

    Per vessel (first axis, S) its fixes (second axis, n, any order): ``lonlat_rad`` (S, n, 2) the reported
    (lon, lat), ``[t_lo_s, t_hi_s]`` their dating intervals, ``radius_m`` the sphere distance within which each
    reported point lies of the true one (``SPHERE_SCALE_HI`` accuracy + quantum, as step 3 of
    :func:`contact_boxes`), ``usable`` which fixes may be used; ``vmax_mps`` (S,) the vessel's speed bound and
    ``turn_rad`` (S,) ``h``. Returns per vessel the compass course (degrees) and the half-width (degrees) of
    the arc, NaN where no pair of usable fixes gives one narrower than a half circle.

    The assumption is the COG's (step 2 of :func:`contact_boxes`): from the oldest fix used to the horizon's
    end the vessel's true course stays within ``+-h`` of a fixed course c (unknown here; a reported COG would
    be it), its speed below vmax. Then for two fixes i, j with ``t_hi_i <= t_lo_j``:

    1. every true velocity has a course in ``[c - h, c + h]``; on the sphere (East and North scaled by factors
       in [SPHERE_SCALE_LO, SPHERE_SCALE_HI]) its direction turns by at most ``asin((HI - LO) / (HI + LO))``,
       and in the map centred at fix j's reported point, within ``rho_j = vmax (t_hi_j - t_lo_i) + r_i + r_j``
       of which the path stays, by at most ``asin(eps(rho_j))`` (:func:`common.ais.projection.frame_distortion`,
       step 5's bound: ``|D v - v| <= eps |v|``): every map velocity lies in the cone of half-angle
       ``h + eta`` around c, eta the sum of the two, and so does their integral, the true map displacement d
       from the instant of i to that of j (a cone is convex);
    2. the reported displacement D (j's point seen from i's, in that map) is within ``R = k (r_i + r_j)``
       (+ 1e-6 m for the projection's rounding) of d, k the map's length scale over ``rho_j``; so if
       ``|D| > R`` the direction of d is within ``delta = asin(R / |D|)`` of D's, c within
       ``delta + h + eta`` of it, and the courses from now on within ``delta + 2 h + eta``.

    The narrowest arc over all ordered pairs is returned (each holds c, so each is sound). A pair is left out
    when its fixes' dating intervals overlap or are reversed, when ``|D|`` exceeds what vmax covers between
    them (``k rho_j + R``: the reports contradict the speed bound), when the fixes are more than a quarter of
    the Earth apart, or where the map's bound fails (eps not below 1, near a pole). Rounding: ``R`` and the
    reach round up, ``|D|`` down (two steps below ``hypot``), ``R / |D|`` up, the half-width's sum up, and the
    half-width gains 1e-12 rad for ``asin``, ``atan2`` and the degrees' rounding.

    Raises:
        InvalidArgumentError: naming the argument for shapes that do not match or non-finite values.
    """
    ll = finite_array("lonlat_rad", lonlat_rad)
    t_lo = finite_array("t_lo_s", t_lo_s)
    t_hi = finite_array("t_hi_s", t_hi_s)
    r = finite_array("radius_m", radius_m)
    ok = np.asarray(usable, dtype=bool)
    vmax = finite_array("vmax_mps", vmax_mps)
    turn = finite_array("turn_rad", turn_rad)
    if ll.ndim != 3 or ll.shape[2] != 2:
        raise InvalidArgumentError("lonlat_rad", f"must have shape (S, n, 2), got {ll.shape}")
    n_s, n = ll.shape[:2]
    for name, arr, shape in (
        ("t_lo_s", t_lo, (n_s, n)),
        ("t_hi_s", t_hi, (n_s, n)),
        ("radius_m", r, (n_s, n)),
        ("usable", ok, (n_s, n)),
        ("vmax_mps", vmax, (n_s,)),
        ("turn_rad", turn, (n_s,)),
    ):
        if arr.shape != shape:
            raise InvalidArgumentError(name, f"must have shape {shape}, got {arr.shape}")
    cog = np.full(n_s, np.nan)
    half = np.full(n_s, np.nan)
    ii, jj = np.nonzero(~np.eye(n, dtype=bool))  # every ordered pair (i earlier, j later)
    row, pi, pj = (np.broadcast_to(x, (n_s, ii.size)).reshape(-1) for x in (np.arange(n_s)[:, None], ii, jj))
    lon, lat = ll[..., 0], ll[..., 1]
    unit = np.stack([np.cos(lat) * np.cos(lon), np.cos(lat) * np.sin(lon), np.sin(lat)], axis=-1)
    near = np.einsum("pk,pk->p", unit[row, pi], unit[row, pj]) > 0.0  # within a quarter of the Earth
    keep = ok[row, pi] & ok[row, pj] & (t_hi[row, pi] <= t_lo[row, pj]) & near & (np.abs(lat[row, pj]) < math.pi / 2)
    row, pi, pj = row[keep], pi[keep], pj[keep]
    if row.size == 0:
        return cog, half
    # The reported displacement from i to j in the map centred at j (enu_from_lonlat: i as seen from j).
    d_xy = -enu_from_lonlat(ll[row, pj], ll[row, pi])
    pair = track_pair_bounds(
        d_xy,
        t_lo_i_s=t_lo[row, pi],
        t_hi_j_s=t_hi[row, pj],
        radius_i_m=r[row, pi],
        radius_j_m=r[row, pj],
        vmax_mps=vmax[row],
        turn_rad=turn[row],
        lat_j_rad=lat[row, pj],
    )
    good, width = pair.good, pair.half_rad
    if not good.any():
        return cog, half
    row, width, d_xy = row[good], width[good], d_xy[good]
    # The narrowest arc per vessel: sort by (vessel, width), the first of each vessel's run.
    order = np.lexsort((width, row))
    row, width, d_xy = row[order], width[order], d_xy[order]
    first = np.ones(row.size, dtype=bool)
    first[1:] = row[1:] != row[:-1]
    at = row[first]
    cog[at] = np.remainder(np.degrees(np.arctan2(d_xy[first, 0], d_xy[first, 1])), 360.0)
    half[at] = np.degrees(width[first])
    return cog, half


# ----------------------------------------------------------------------------------------------------------
# Contacts


def reporting_interval_s(ais_class: str | None, msg_type: int, sog_mps: float | None, nav_status: int | None) -> float:
    """Nominal AIS reporting interval (ITU-R M.1371-5 Annex 1, Tables 1 and 2), seconds.

    Class A: 3 min at anchor or moored below 3 kn, 10 s below 14 kn, 6 s below 23 kn, 2 s above.
    Class B "CS": 3 min below 2 kn, 30 s above. Type 27 (long range): 3 min. Unknown SOG: as moving.
    SAR aircraft (type 9): 10 s. Aids to navigation (type 21): 3 min.
    """
    if msg_type in (21, 27):
        return 180.0
    if msg_type == 9:
        return 10.0
    kn = None if sog_mps is None else sog_mps / MPS_PER_KNOT
    if ais_class == "B":
        return 180.0 if kn is not None and kn <= 2.0 else 30.0
    if kn is not None and kn <= 3.0 and nav_status in (_NAV_AT_ANCHOR, _NAV_MOORED):
        return 180.0
    if kn is None or kn < 14.0:
        return 10.0
    return 6.0 if kn < 23.0 else 2.0


def contact_extent_m(contact: Contact, params: BoxParams | None = None) -> float:
    """Radius (true metres) around the reported position that contains the whole hull.

    The position is that of the GNSS antenna, not of the hull's centre, so the radius is
    ``hypot(max(to_bow, to_stern), max(to_port, to_starboard))`` (a hull point is at most that far from the
    antenna, whatever the heading), with the class's default along/across extent for an unknown pair, and
    at least ``min_extent_m``. Defaults by kind: SAR aircraft ``extent_sar_m``, aids to navigation
    ``extent_aton_m`` (class A's for structures and light vessels), class B, else class A.
    """
    p = params if params is not None else BoxParams()
    bow, stern = contact.to_bow_m, contact.to_stern_m
    port, stbd = contact.to_port_m, contact.to_starboard_m
    if contact.kind == "sar":
        default_along = default_across = p.extent_sar_m
    elif contact.kind == "aton" and contact.aid_type not in _LARGE_AIDS:
        default_along = default_across = p.extent_aton_m
    elif contact.ais_class == "B":
        default_along, default_across = p.extent_b_along_m, p.extent_b_across_m
    else:
        default_along, default_across = p.extent_a_along_m, p.extent_a_across_m
    along = default_along if bow is None and stern is None else float(max(bow or 0, stern or 0))
    across = default_across if port is None and stbd is None else float(max(port or 0, stbd or 0))
    return max(p.min_extent_m, math.hypot(along, across))


def safety_distance_m(extent_m: ArrayLike, own_extent_m: float, margin_m: float, radius_m: ArrayLike = 0.0) -> Array:
    """Per-pair ``safety_m`` for :func:`common.collision.collision_free`, in map metres.

    ``(contact extent + own extent + margin)`` true metres, scaled to the map: by :data:`SPHERE_SCALE_HI`
    (WGS84 to the sphere) and by :func:`common.ais.projection.length_scale` of ``radius_m`` (the largest
    distance from the frame's origin of either vessel over the horizon, e.g. ``ContactBoxes.radius_m``).
    Two hulls that touch have reference points within this distance of each other in the map, hence within
    it per coordinate.
    """
    ext = finite_array("extent_m", extent_m)
    own = finite_float("own_extent_m", own_extent_m)
    margin = finite_float("margin_m", margin_m)
    # Rounded up: the distance widens a box (docs/traffic.md §3.9).
    out: Array = mul_up(mul_up(add_up(add_up(ext, own), margin), SPHERE_SCALE_HI), length_scale(radius_m))
    return out


@dataclass(frozen=True)
class ContactBoxes:
    """Boxes of M contacts at ``t_s`` (arrays of length M, the same order everywhere).

    Attributes:
        t_s: the reference time (the paper's t = 0), seconds.
        mmsi: (M,) int64.
        a, b: (M, 2, 2) velocity (m/s) and position (m) boxes in the frame (docs/contract.md §2 layout).
        position_m: (M, 2) map position of the latest fix (not dead-reckoned).
        lat_deg, lon_deg, sog_mps, cog_deg, heading_deg: (M,) of the latest fix (NaN where not available).
        age_s: (M,) seconds from the newest possible instant of the latest fix to ``t_s``.
        stale: (M,) True when every fix of the contact is stale (its boxes are the maximal ones).
        extent_m: (M,) hull radius around the reference point, true metres (:func:`contact_extent_m`).
        radius_m: (M,) largest map distance from the origin the contact can reach before ``t_s + horizon_s``.
    """

    t_s: float
    mmsi: NDArray[np.int64]
    a: Array
    b: Array
    position_m: Array
    lat_deg: Array
    lon_deg: Array
    sog_mps: Array
    cog_deg: Array
    heading_deg: Array
    age_s: Array
    stale: NDArray[np.bool_]
    extent_m: Array
    radius_m: Array

    def __len__(self) -> int:
        return len(self.mmsi)

    def safety_m(self, own_extent_m: float = 3.0, margin_m: float = 10.0, own_radius_m: float = 0.0) -> Array:
        """Per-contact ``safety_m`` with our boat (:func:`safety_distance_m`); ``own_radius_m`` as radius_m."""
        return safety_distance_m(self.extent_m, own_extent_m, margin_m, np.maximum(self.radius_m, own_radius_m))

    def b_with_safety(self, own_extent_m: float = 3.0, margin_m: float = 10.0, own_radius_m: float = 0.0) -> Array:
        """``[b]`` grown by each contact's :meth:`safety_m`: use with ``collision_free(..., safety_m=0)``.

        Coming within s per coordinate is ``m0(t) - mi(t) = w`` for some w in ``[-s, s]^2``, i.e. meeting a
        contact whose position box is wider by s on every side, so per-pair safety distances need no
        per-pair argument.
        """
        grow = self.safety_m(own_extent_m, margin_m, own_radius_m)
        out = self.b.copy()
        out[..., 0] = sub_down(out[..., 0], grow[:, None])
        out[..., 1] = add_up(out[..., 1], grow[:, None])
        return out


def contact_boxes(
    contacts: Iterable[Contact],
    *,
    t_s: float,
    frame: LocalFrame,
    horizon_s: float,
    params: BoxParams | None = None,
) -> ContactBoxes:
    """Velocity and position boxes at ``t_s`` of every contact with a fix not older than ``drop_after_s``.

    Per fix (docs/ais.md §2):

    1. speed interval ``SOG +- (res + sog_abs + sog_rel SOG)`` (clipped at 0), or ``[0, vmax]`` when SOG is
       unknown; course arc ``COG +- (res + cog_allowance)``, or every direction when COG is unknown or SOG
       below ``cog_min_sog_kn``; a stale fix takes ``[0, max(vmax, upper SOG)]`` in every direction;
    2. true m/s to sphere m/s (x [SPHERE_SCALE_LO, SPHERE_SCALE_HI]); the exact box of that annular sector
       (:func:`sector_box`), widened by ``eps * vmax`` for the map's velocity distortion over the region the
       vessel can reach (:func:`common.ais.projection.velocity_distortion`);
    3. position: the map image of the reported point, +- ``k (SPHERE_SCALE_HI accuracy + resolution)``
       (resolution: the lat/lon quantum as sphere metres; ``k`` the map's length scale);
    4. dead reckoning: ``[b] = [p] + [a] * [t_s - t_hi, t_s - t_lo]`` (interval product; the fix's instant
       lies in ``[t_lo, t_hi]``).

    A contact with both a fine and a coarse (type 27) fix gets the intersection of their boxes (each is
    sound, so is their intersection), or their hull if they do not meet (inconsistent reports).

    The same as :func:`frame_boxes` of :func:`fix_table` (steps 1 and 2 without the map's distortion are
    frame-independent: one :class:`FixTable` serves many frames).

    Raises:
        InvalidArgumentError: naming ``t_s`` or ``horizon_s`` (non-finite, negative horizon).
    """
    return frame_boxes(fix_table(contacts, t_s=t_s, params=params), frame=frame, horizon_s=horizon_s)


@dataclass(frozen=True)
class FixTable:
    """The frame-independent part of :func:`contact_boxes` at ``t_s`` (:func:`fix_table`), per fix (R rows,
    a contact's fine fix before its coarse one) and per contact (C, the order of the contacts given).

    Attributes:
        t_s, params: the reference time and the allowances.
        contacts: (C,) the contacts with a fix not older than ``drop_after_s``; ``mmsi``, ``extent_m`` theirs.
        owner: (R,) the row's contact (index into ``contacts``).
        lonlat: (R, 2) the reported position, radians (longitude, latitude).
        unit: (R, 3) the same as a unit vector (for :meth:`within`).
        afar: (R,) whether the fix may be kept beyond ``max_range_m`` (a speed bound above a vessel's).
        top: (R,) the upper speed of step 1 (true m/s, the range test's).
        lat, lon, sog, cog, heading, t_lo, t_hi, age, stale: (R,) the fix's values (NaN where unknown).
        a0: (R, 2, 2) the velocity box of step 2 before the map's distortion (sphere m/s).
        s_hi_map: (R,) its upper speed (sphere m/s).
        swing2: (R,) ``2 (accuracy + swing)`` (true metres, the reach of step 2).
        r_pos0: (R,) the position radius of step 3 before the map's length scale.
        track_half_deg: (R,) the half-width of the course arc a slow fix takes from its contact's track
            (:func:`track_course`), NaN where its own COG (or no direction) is used.
    """

    t_s: float
    params: BoxParams
    contacts: tuple[Contact, ...]
    mmsi: NDArray[np.int64]
    extent_m: Array
    owner: NDArray[np.intp]
    lonlat: Array
    unit: Array
    afar: NDArray[np.bool_]
    top: Array
    lat: Array
    lon: Array
    sog: Array
    cog: Array
    heading: Array
    t_lo: Array
    t_hi: Array
    age: Array
    stale: NDArray[np.bool_]
    a0: Array
    s_hi_map: Array
    swing2: Array
    r_pos0: Array
    track_half_deg: Array

    def __len__(self) -> int:
        return len(self.contacts)

    def within(self, origin: tuple[float, float], range_m: float) -> NDArray[np.bool_]:
        """(C,) the contacts with a fix within ``range_m`` (great-circle) of ``origin`` (lon, lat radians) or
        one that may come from beyond it (``afar``): a superset of those :func:`frame_boxes` keeps in a frame
        at ``origin`` with that range (the map's radial distance is the great-circle one).

        One dot product per fix: within ``d`` exactly when ``u . u0 >= cos(d / rho)``. The test is widened
        far beyond its rounding (a dot product of unit vectors is within 1e-15 of the exact one, a few cm of
        distance near 0): the range times ``1 + 1e-6`` plus 100 m; a contact slightly beyond is boxed and
        then left out by the exact range test of :func:`frame_boxes`."""
        lon0, lat0 = origin
        u0 = np.array([math.cos(lat0) * math.cos(lon0), math.cos(lat0) * math.sin(lon0), math.sin(lat0)])
        angle = (range_m * (1.0 + 1e-6) + 100.0) / RHO_M
        near = self.unit @ u0 >= (math.cos(angle) if angle < math.pi else -2.0)
        out = np.zeros(len(self.contacts), dtype=bool)
        out[self.owner[near | self.afar]] = True
        return out


@runtime_checkable
class FixSource(Protocol):
    """What keeps its contacts' :class:`FixColumns` from call to call, e.g.
    :class:`common.ais.contacts.ContactTable`: :func:`fix_table` of it reuses them."""

    def fix_columns(self) -> FixColumns:
        """The columns of every contact, up to date."""
        ...


def fix_table(contacts: Iterable[Contact] | FixSource, *, t_s: float, params: BoxParams | None = None) -> FixTable:
    """The frame-independent part of :func:`contact_boxes` (steps 1 and 2 before the map, the position's
    radius before the length scale, the range test's speeds), once for many frames (:func:`frame_boxes`).

    ``contacts`` is either the contacts (their columns are computed here) or a :class:`FixSource` (a contact
    table), whose columns are kept from call to call: only what changed since the last call is computed.
    The same floats either way.

    Raises:
        InvalidArgumentError: naming ``t_s`` (non-finite).
    """
    p = params if params is not None else BoxParams()
    now = finite_float("t_s", t_s)
    if isinstance(contacts, FixSource):
        return contacts.fix_columns().table(now, p)
    chosen = list(contacts)
    columns = FixColumns()
    columns.set(np.arange(len(chosen)), chosen)
    return columns.table(now, p)


# One list per field (no tuple per contact: allocating 10,000 containers can start the garbage collector's
# full pass over a large heap, tens of ms).
_STATIC_FIELDS = tuple(
    attrgetter(name)
    for name in (
        "mmsi",
        "ais_class",
        "kind",
        "aid_type",
        "virtual",
        "to_bow_m",
        "to_stern_m",
        "to_port_m",
        "to_starboard_m",
    )
)
_FIX_FIELDS = (attrgetter("fine"), attrgetter("coarse"), attrgetter("t_last_s"), attrgetter("track"))
_REPORT_FIELDS = (
    "lat_deg",
    "lon_deg",
    "position_res_deg",
    "accuracy_high",
    "sog_mps",
    "sog_res_mps",
    "sog_at_least",
    "cog_deg",
    "cog_res_deg",
    "heading_deg",
    "nav_status",
    "msg_type",
)
_REPORT_INDEX = tuple(PositionReport._fields.index(name) for name in _REPORT_FIELDS)
# Aid types (0..31, ITU-R M.1371-5 Table 74) as lookup tables: np.isin would sort (and, for small arrays, import
# numpy.ma on its first call: ~15 ms once a process).
_FLOATING = np.isin(np.arange(32), sorted(FLOATING_AID_TYPES))
_LARGE = np.isin(np.arange(32), sorted(_LARGE_AIDS))


def _aid_in(aid: Array, table: NDArray[np.bool_]) -> NDArray[np.bool_]:
    """Whether each aid type (NaN: none) is one of ``table``'s."""
    known = (aid >= 0.0) & (aid < 32.0)  # False for NaN; the decoder's 5 bits give no other value
    out: NDArray[np.bool_] = known & table[np.where(known, aid, 0.0).astype(np.intp)]
    return out


_KIND_CODE = {"vessel": 0, "sar": 1, "aton": 2}


def _floats(values: Sequence[object]) -> Array:
    # None (not available) becomes NaN.
    return np.array(values, dtype=np.float64)


class _Columns:
    """Equal-length arrays, one per dataclass field (first axis: rows); ``_SHAPES`` and ``_DTYPES`` give the
    trailing shape and dtype of a field when not () and float64."""

    _SHAPES: ClassVar[dict[str, tuple[int, ...]]] = {}
    _DTYPES: ClassVar[dict[str, type]] = {}

    @classmethod
    @functools.cache
    def _names(cls) -> tuple[str, ...]:
        return tuple(f.name for f in fields(cls))  # type: ignore[arg-type]  # every subclass is a dataclass

    @classmethod
    def empty(cls, n: int) -> Self:
        """``n`` rows of zeros (storage to fill)."""
        shapes, dtypes = cls._SHAPES, cls._DTYPES
        return cls(**{f: np.zeros((n, *shapes.get(f, ())), dtype=dtypes.get(f, np.float64)) for f in cls._names()})

    def take(self, rows: NDArray[np.intp]) -> Self:
        """The given rows (copies)."""
        return type(self)(**{f: getattr(self, f)[rows] for f in self._names()})

    def put(self, rows: NDArray[np.intp], values: Self) -> None:
        """Store ``values`` at ``rows``."""
        for f in self._names():
            getattr(self, f)[rows] = getattr(values, f)

    def grown(self, n: int) -> Self:
        """These rows followed by zeros up to ``n`` rows."""
        out = self.empty(n)
        out.put(np.arange(len(getattr(self, self._names()[0]))), self)
        return out


@dataclass
class _Reported(_Columns):
    """Per fix, what its report and the table say (NaN where not available): the inputs of :func:`fix_table`."""

    lat: Array
    lon: Array
    res_deg: Array
    accuracy_high: NDArray[np.bool_]
    sog: Array
    sog_res: Array
    at_least: NDArray[np.bool_]
    cog: Array
    cog_res: Array
    heading: Array
    nav: Array
    msg_type: NDArray[np.int64]
    t_lo: Array
    t_hi: Array

    _DTYPES: ClassVar[dict[str, type]] = {"accuracy_high": np.bool_, "at_least": np.bool_, "msg_type": np.int64}

    @classmethod
    def of(cls, fixes: Sequence[Fix]) -> _Reported:
        """The columns of ``fixes`` (non-empty)."""
        reports, t_lo, t_hi = zip(*fixes, strict=True)
        cols = list(zip(*reports, strict=True))
        lat, lon, res, acc, sog, sog_res, at_least, cog, cog_res, heading, nav, msg_type = (
            cols[k] for k in _REPORT_INDEX
        )
        return cls(
            lat=_floats(lat),
            lon=_floats(lon),
            res_deg=_floats(res),
            accuracy_high=np.array(acc, dtype=bool),
            sog=_floats(sog),
            sog_res=_floats(sog_res),
            at_least=np.array(at_least, dtype=bool),
            cog=_floats(cog),
            cog_res=_floats(cog_res),
            heading=_floats(heading),
            nav=_floats(nav),
            msg_type=np.array(msg_type, dtype=np.int64),
            t_lo=_floats(t_lo),
            t_hi=_floats(t_hi),
        )


@dataclass
class _Derived(_Columns):
    """Per fix, what :func:`fix_table` derives from :class:`_Reported` for given :class:`BoxParams`, whatever
    ``t_s``: ``a0``, ``s_hi_map``, ``top`` and ``afar`` are those of a fix that is not stale (a stale fix's are
    computed when it is: :func:`_speeds`); ``thr`` is the age beyond which it is stale."""

    lonlat: Array
    unit: Array
    vmax: Array
    thr: Array
    swing2: Array
    r_pos0: Array
    a0: Array
    s_hi_map: Array
    top: Array
    afar: NDArray[np.bool_]

    _SHAPES: ClassVar[dict[str, tuple[int, ...]]] = {"lonlat": (2,), "unit": (3,), "a0": (2, 2)}
    _DTYPES: ClassVar[dict[str, type]] = {"afar": np.bool_}


@dataclass
class _Stale(_Columns):
    """Per fix, the ``a0``, ``s_hi_map``, ``top`` and ``afar`` of :func:`_speeds` for the fix stale, where
    ``known`` (computed the first time a table finds it stale)."""

    a0: Array
    s_hi_map: Array
    top: Array
    afar: NDArray[np.bool_]
    known: NDArray[np.bool_]

    _SHAPES: ClassVar[dict[str, tuple[int, ...]]] = {"a0": (2, 2)}
    _DTYPES: ClassVar[dict[str, type]] = {"afar": np.bool_, "known": np.bool_}


def _speeds(
    f: _Reported,
    vmax: Array,
    stale: NDArray[np.bool_],
    p: BoxParams,
    course: tuple[Array, Array] | None = None,
) -> tuple[Array, Array, Array, NDArray[np.bool_]]:
    """Steps 1 and 2 of :func:`contact_boxes` (before the map's distortion) and the range test's speeds of the
    fixes ``f``, each stale or not: ``(a0, s_hi_map, top, afar)``. Row by row: a row's floats do not depend on
    the others. ``course``: per row a course arc ``(cog_deg, half_deg)`` from its track (:func:`track_course`;
    NaN where none) for a fix whose own COG gives no direction."""
    sog, sog_res, cog = f.sog, f.sog_res, f.cog
    aton = f.msg_type == 21  # stationary: SOG exactly 0 (no allowance), or None when adrift
    sar = f.msg_type == 9
    # 1. speed and course intervals (true m/s; degrees clockwise from North).
    known_sog = ~np.isnan(sog)
    sog0 = np.where(known_sog, sog, 0.0)
    # Speed bounds rounded outward (the lower one down, the upper one up).
    allow = np.where(aton, 0.0, add_up(add_up(sog_res, mul_up(p.sog_abs_kn, MPS_PER_KNOT)), mul_up_by(sog0, p.sog_rel)))
    s_lo = np.where(known_sog & ~stale, np.maximum(0.0, sub_down(sog0, allow)), 0.0)
    s_up = add_up(sog0, allow)
    s_hi = np.where(known_sog & ~f.at_least, s_up, np.maximum(vmax, s_up))
    s_hi = np.where(stale, np.maximum(vmax, s_hi), s_hi)
    directed = known_sog & ~np.isnan(cog) & ~stale & ~sar & (sog0 >= p.cog_min_sog_kn * MPS_PER_KNOT)
    half = np.where(directed, f.cog_res + p.cog_allowance_deg, 180.0)
    cog_used = np.where(directed, cog, 0.0)
    if course is not None:
        tracked = ~directed & ~stale & ~np.isnan(course[1])
        half = np.where(tracked, course[1], half)
        cog_used = np.where(tracked, course[0], cog_used)
        directed = directed | tracked
    theta_lo, width = course_sector(cog_used, half)
    width = np.where(directed, width, 2.0 * _TWO_PI)

    # 2. velocity box in the map, before its distortion.
    s_lo_map = mul_down_by(s_lo, SPHERE_SCALE_LO)
    s_hi_map = mul_up_by(s_hi, SPHERE_SCALE_HI)
    a0 = sector_box(s_lo_map, s_hi_map, theta_lo, width).reshape(-1, 2, 2)

    # The range test's speeds: how fast each contact may go (the class's maximum when its SOG is unknown or
    # its fix stale, 0 for an aid to navigation, else the SOG with its allowance).
    unknown = np.isnan(sog)
    top = np.where(
        unknown | stale,
        vmax,
        np.where(aton, 0.0, sog0 + sog_res + p.sog_abs_kn * MPS_PER_KNOT + p.sog_rel * sog0),
    )
    amax = p.max_speed_a_mps
    afar = ~((vmax <= amax) & unknown) & (top > amax)
    return a0, s_hi_map, top, afar


def _intervals(msg_type: NDArray[np.int64], class_b: NDArray[np.bool_], sog: Array, nav: Array) -> Array:
    """:func:`reporting_interval_s` of every fix (``class_b``: its contact's class is B; NaN: unknown)."""
    kn = sog / MPS_PER_KNOT
    slow = kn <= 3.0  # False for an unknown SOG (NaN), as is every comparison below
    moored = (nav == _NAV_AT_ANCHOR) | (nav == _NAV_MOORED)
    out: Array = np.select(
        [
            (msg_type == 21) | (msg_type == 27),
            msg_type == 9,
            class_b,
            slow & moored,
            np.isnan(kn) | (kn < 14.0),
            kn < 23.0,
        ],
        [180.0, 10.0, np.where(kn <= 2.0, 180.0, 30.0), 180.0, 10.0, 6.0],
        2.0,
    )
    return out


def _derive(f: _Reported, class_b: NDArray[np.bool_], moves: NDArray[np.bool_], p: BoxParams) -> _Derived:
    """The :class:`_Derived` of the fixes ``f``, each of a contact of class B or not, and whose aid to
    navigation (if it is one) may move (floating, not virtual)."""
    lat, lon = f.lat, f.lon
    # The checks of LocalFrame.project_deg, once for every frame.
    finite_array("lat_deg", lat)
    finite_array("lon_deg", lon)
    if np.any(np.abs(lat) > 90.0):
        raise InvalidArgumentError("lat_deg", "must lie in [-90, 90]")
    if np.any(np.abs(lon) > 180.0):
        raise InvalidArgumentError("lon_deg", "must lie in [-180, 180]")
    # The speed bound when unknown or stale and the position swing of each fix (docs/ais.md §3): a SAR
    # aircraft's, a floating aid's (a fixed or virtual one never moves), else its class's.
    aton = f.msg_type == 21
    vmax = np.where(
        f.msg_type == 9,
        p.max_speed_sar_mps,
        np.where(aton, np.where(moves, p.aton_drift_mps, 0.0), np.where(class_b, p.max_speed_b_mps, p.max_speed_a_mps)),
    )
    swing = np.where(aton & moves, p.aton_swing_m, 0.0)
    acc_m = np.where(f.accuracy_high, p.accuracy_high_m, p.accuracy_low_m)
    interval = _intervals(f.msg_type, class_b, f.sog, f.nav)
    # 3. the position radius before the map's length scale.
    res_rad = np.radians(f.res_deg)
    lon_r, lat_r = np.radians(lon), np.radians(lat)
    cos_lat = np.cos(lat_r)  # one cos of each latitude for the quantum and the unit vector
    quantum_m = np.hypot(RHO_M * res_rad, RHO_M * cos_lat * res_rad)
    # The radius' first term takes four values (accuracy flag, swing or not): each rounded once, the same floats.
    pair = 2 * f.accuracy_high.astype(np.intp) + (aton & moves)
    acc4 = np.array([p.accuracy_low_m, p.accuracy_low_m, p.accuracy_high_m, p.accuracy_high_m])
    swing4 = np.array([0.0, p.aton_swing_m, 0.0, p.aton_swing_m])
    r_gnss = mul_up(SPHERE_SCALE_HI, add_up(acc4, swing4))[pair]
    a0, s_hi_map, top, afar = _speeds(f, vmax, np.zeros(len(lat), dtype=bool), p)
    unit = np.empty((len(lat), 3))
    unit[:, 0] = cos_lat * np.cos(lon_r)
    unit[:, 1] = cos_lat * np.sin(lon_r)
    unit[:, 2] = np.sin(lat_r)
    lonlat = np.empty((len(lat), 2))
    lonlat[:, 0], lonlat[:, 1] = lon_r, lat_r
    return _Derived(
        lonlat=lonlat,
        unit=unit,
        vmax=vmax,
        thr=np.minimum(p.stale_after_s, np.maximum(p.stale_min_s, p.stale_factor * interval)),
        swing2=2.0 * (acc_m + swing),
        r_pos0=add_up(r_gnss, quantum_m),
        a0=a0,
        s_hi_map=s_hi_map,
        top=top,
        afar=afar,
    )


def _extents(kind: NDArray[np.int64], aid: Array, class_b: NDArray[np.bool_], dims: Array, p: BoxParams) -> Array:
    """:func:`contact_extent_m` of every contact (``kind`` 0 vessel, 1 SAR, 2 aid; ``aid`` its type or NaN;
    ``dims`` (C, 4) to bow, stern, port, starboard, NaN where not reported). The hypotenuse is ``math.hypot``'s
    (one call per distinct pair of lengths): the floats of :func:`contact_extent_m`."""
    sar, small_aid = kind == 1, (kind == 2) & ~_aid_in(aid, _LARGE)

    def default(b_m: float, a_m: float) -> Array:
        out: Array = np.where(sar, p.extent_sar_m, np.where(small_aid, p.extent_aton_m, np.where(class_b, b_m, a_m)))
        return out

    known = ~np.isnan(dims)
    length = np.nan_to_num(dims)  # max(bow or 0, stern or 0): a side not reported counts 0
    along = np.where(
        known[:, 0] | known[:, 1],
        np.maximum(length[:, 0], length[:, 1]),
        default(p.extent_b_along_m, p.extent_a_along_m),
    )
    across = np.where(
        known[:, 2] | known[:, 3],
        np.maximum(length[:, 2], length[:, 3]),
        default(p.extent_b_across_m, p.extent_a_across_m),
    )
    # One math.hypot per distinct (along, across) pair: np.unique of the pairs as complex numbers, over the
    # contacts with a dimension; the others take their kind's default pair (the two defaults' hypotenuse
    # where neither length is known).
    measured = known.any(axis=1)
    hyp = np.empty(len(along))
    if measured.any():
        pairs = np.empty(int(measured.sum()), dtype=np.complex128)
        pairs.real, pairs.imag = along[measured], across[measured]
        distinct, inverse = np.unique(pairs, return_inverse=True)
        hyp[measured] = np.array([math.hypot(z.real, z.imag) for z in distinct.tolist()], dtype=np.float64)[inverse]
    if not measured.all():
        category = np.where(sar, 0, np.where(small_aid, 1, np.where(class_b, 2, 3)))[~measured]
        defaults = (
            math.hypot(p.extent_sar_m, p.extent_sar_m),
            math.hypot(p.extent_aton_m, p.extent_aton_m),
            math.hypot(p.extent_b_along_m, p.extent_b_across_m),
            math.hypot(p.extent_a_along_m, p.extent_a_across_m),
        )
        hyp[~measured] = np.array(defaults)[category]
    out: Array = np.maximum(p.min_extent_m, hyp)
    return out


class FixColumns:
    """The frame-independent part of :func:`contact_boxes`, per contact, in columns: what :func:`fix_table`
    computes for every contact at every call, kept and brought up to date where contacts change.

    Contacts sit in slots (0, 1, ...: the order of :meth:`table`'s contacts), each with two rows: its fine fix,
    then its coarse one, either absent. Two levels, each computed only where out of date:

    - what the contacts say (their fixes' reports, class, kind, dimensions): :meth:`set` reads the contacts of
      the slots given (new or changed ones) into columns, a cheap vector copy, which a table may do as
      contacts are heard (while their objects are still in the processor's caches: reading 10,000 contacts
      from all over a large heap costs several times more);
    - what :func:`fix_table` derives from it for given :class:`BoxParams`, whatever the time: in
      :meth:`table`, for the slots set since (every slot for new params), vector arithmetic on the columns.

    :meth:`table` then gives the :class:`FixTable` at a time: what depends on it (which fixes are dropped or
    stale) is computed then, and a stale fix's boxes the first time it is stale (kept until it changes). Every
    float is the one :func:`fix_table` of the contacts computes (row by row: a row's floats do not depend on the
    others). A contact's object must not change behind the columns' back: whoever changes it sets its slot
    again (the table does, for every update).
    """

    def __init__(self) -> None:
        self.size = 0  # slots in use, the free ones included
        self._params: BoxParams | None = None  # of the derived columns
        # Per slot: as the contacts say, then derived (_todo: slots whose derived columns are out of date).
        self._alive = np.zeros(0, dtype=bool)
        self._mmsi = np.zeros(0, dtype=np.int64)
        self._t_last = np.zeros(0)
        self._contacts = np.zeros(0, dtype=object)
        self._class_b = np.zeros(0, dtype=bool)
        self._kind = np.zeros(0, dtype=np.int64)
        self._aid = np.zeros(0)
        self._moves = np.zeros(0, dtype=bool)
        self._dims = np.zeros((0, 4))
        self._todo = np.zeros(0, dtype=bool)
        self._extent = np.zeros(0)
        # Per row (two per slot).
        self._has = np.zeros(0, dtype=bool)
        self._reported = _Reported.empty(0)
        self._derived = _Derived.empty(0)
        self._stale = _Stale.empty(0)  # a stale fix's speeds, once it is (valid where `known`)
        # Per slot its track's fixes (TRACK_FIXES rows each, the first _track_n in use, oldest first).
        self._track_n = np.zeros(0, dtype=np.intp)
        self._track = _Reported.empty(0)

    _PER_SLOT = (
        "_alive",
        "_mmsi",
        "_t_last",
        "_contacts",
        "_class_b",
        "_kind",
        "_aid",
        "_moves",
        "_dims",
        "_todo",
        "_extent",
        "_track_n",
    )

    def _reserve(self, size: int) -> None:
        cap = len(self._alive)
        if size <= cap:
            return
        n, cap = cap, max(size, 2 * cap, 64)
        for name in self._PER_SLOT:
            old = getattr(self, name)
            new = np.zeros((cap, *old.shape[1:]), dtype=old.dtype)
            new[:n] = old
            setattr(self, name, new)
        has = np.zeros(2 * cap, dtype=bool)
        has[: 2 * n] = self._has
        self._has = has
        self._reported = self._reported.grown(2 * cap)
        self._derived = self._derived.grown(2 * cap)
        self._stale = self._stale.grown(2 * cap)
        self._track = self._track.grown(TRACK_FIXES * cap)

    def set(self, slots: NDArray[np.intp], contacts: Sequence[Contact]) -> None:
        """Read ``contacts`` into ``slots`` (one each; new slots extend :attr:`size`)."""
        if not contacts:
            return
        slots = np.asarray(slots, dtype=np.intp)
        size = max(self.size, int(slots.max()) + 1)
        self._reserve(size)
        self.size = size
        mmsi, ais_class, kind, aid_type, virtual, bow, stern, port, stbd = (
            list(map(get, contacts)) for get in _STATIC_FIELDS
        )
        code = np.array([_KIND_CODE.get(k, 0) for k in kind], dtype=np.int64)
        aid = _floats(aid_type)
        self._alive[slots] = True
        self._mmsi[slots] = mmsi
        self._contacts[slots] = np.fromiter(contacts, dtype=object, count=len(contacts))
        self._class_b[slots] = [c == "B" for c in ais_class]
        self._kind[slots] = code
        self._aid[slots] = aid
        # Floating (common.ais.records.Contact.floating) and not virtual.
        self._moves[slots] = (code == 2) & _aid_in(aid, _FLOATING) & ~np.array(virtual, dtype=bool)
        self._dims[slots] = np.stack([_floats(bow), _floats(stern), _floats(port), _floats(stbd)], axis=-1)
        self.set_fixes(slots, contacts)

    def set_fixes(self, slots: NDArray[np.intp], contacts: Sequence[Contact]) -> None:
        """Read only the fixes and the last-heard time of ``contacts``, already in ``slots`` (:meth:`set`):
        for contacts whose class, kind, aid flags and dimensions did not change since."""
        if not contacts:
            return
        slots = np.asarray(slots, dtype=np.intp)
        fine, coarse, t_last, tracks = (list(map(get, contacts)) for get in _FIX_FIELDS)
        self._todo[slots] = True
        self._t_last[slots] = t_last
        self._set_tracks(slots, tracks)
        for second, fixes in enumerate((fine, coarse)):
            at = [k for k, f in enumerate(fixes) if f is not None]
            rows = 2 * slots + second
            self._has[rows] = False
            if at:
                rows = rows[np.array(at, dtype=np.intp)]
                self._reported.put(rows, _Reported.of([fixes[k] for k in at]))
                self._has[rows] = True

    def _set_tracks(self, slots: NDArray[np.intp], tracks: Sequence[tuple[Fix, ...]]) -> None:
        """Read the tracks (:attr:`Contact.track`, its newest :data:`TRACK_FIXES`) of the contacts in ``slots``."""
        self._track_n[slots] = 0
        at = [k for k, tr in enumerate(tracks) if tr]
        if not at:
            return
        kept = [tracks[k][-TRACK_FIXES:] for k in at]
        counts = np.array([len(tr) for tr in kept], dtype=np.intp)
        rows = np.concatenate(
            [TRACK_FIXES * int(slots[k]) + np.arange(len(tr)) for k, tr in zip(at, kept, strict=True)]
        )
        self._track.put(rows, _Reported.of([fix for tr in kept for fix in tr]))
        self._track_n[slots[np.array(at, dtype=np.intp)]] = counts

    def remove(self, slots: NDArray[np.intp]) -> None:
        """Free ``slots`` (their contacts are left out of :meth:`table`); a slot never set is free already."""
        slots = np.asarray(slots, dtype=np.intp)
        slots = slots[slots < self.size]
        self._alive[slots] = False
        self._todo[slots] = False
        self._has[2 * slots] = False
        self._has[2 * slots + 1] = False
        self._contacts[slots] = None
        self._track_n[slots] = 0

    def compact(self, slots: NDArray[np.intp]) -> None:
        """Keep only ``slots``, moved to 0, 1, ... in the order given."""
        slots = np.asarray(slots, dtype=np.intp)
        for name in self._PER_SLOT:
            setattr(self, name, getattr(self, name)[slots])
        rows = np.stack([2 * slots, 2 * slots + 1], axis=-1).reshape(-1)
        self._has = self._has[rows]
        self._reported = self._reported.take(rows)
        self._derived = self._derived.take(rows)
        self._stale = self._stale.take(rows)
        self._track = self._track.take((TRACK_FIXES * slots[:, None] + np.arange(TRACK_FIXES)).reshape(-1))
        self.size = len(slots)

    def newest_s(self) -> Array:
        """Per slot: the newest possible instant of its latest fix, or without a fix the time it was last heard
        (``Contact.latest`` and ``Contact.t_last_s``); NaN for a free slot."""
        n = self.size
        t_hi = np.where(self._has[: 2 * n], self._reported.t_hi[: 2 * n], np.nan).reshape(n, 2)
        newest = np.fmax(t_hi[:, 0], t_hi[:, 1])
        out: Array = np.where(self._alive[:n], np.where(np.isnan(newest), self._t_last[:n], newest), np.nan)
        return out

    def mmsi(self) -> NDArray[np.int64]:
        """Per slot, its contact's MMSI."""
        return self._mmsi[: self.size]

    def _bring_up(self, p: BoxParams) -> None:
        """The derived columns, up to date for ``p``."""
        n = self.size
        if self._params is not p and self._params != p:
            self._params = p
            self._todo[:n] = self._alive[:n]
        slots = np.flatnonzero(self._todo[:n])
        if not slots.size:
            return
        self._extent[slots] = _extents(self._kind[slots], self._aid[slots], self._class_b[slots], self._dims[slots], p)
        rows = np.stack([2 * slots, 2 * slots + 1], axis=-1).reshape(-1)
        rows = rows[self._has[rows]]
        if rows.size:
            owner = rows >> 1
            self._derived.put(rows, _derive(self._reported.take(rows), self._class_b[owner], self._moves[owner], p))
            self._stale.known[rows] = False
        self._todo[slots] = False

    def table(self, t_s: float, params: BoxParams) -> FixTable:
        """The :class:`FixTable` at ``t_s`` of the contacts in the slots (in slot order)."""
        self._bring_up(params)
        p = params
        now = finite_float("t_s", t_s)
        n2 = 2 * self.size
        keep = self._has[:n2] & (now - self._reported.t_hi[:n2] <= p.drop_after_s)
        at = np.flatnonzero(keep)
        slot = at >> 1
        first = np.ones(len(at), dtype=bool)
        first[1:] = slot[1:] != slot[:-1]
        kept = slot[first]
        f = self._reported.take(at)
        d = self._derived.take(at)
        age = now - f.t_hi
        stale = age > d.thr
        late = np.flatnonzero(stale)
        if late.size:
            # A stale fix's speeds depend on the fix alone (not on how stale it is): computed the first cycle
            # it is stale, kept until it is read or derived again.
            cache, rows = self._stale, at[late]
            new = np.flatnonzero(~cache.known[rows])
            if new.size:
                a0, s_hi_map, top, afar = _speeds(
                    f.take(late[new]), d.vmax[late[new]], np.ones(new.size, dtype=bool), p
                )
                cache.put(
                    rows[new], _Stale(a0=a0, s_hi_map=s_hi_map, top=top, afar=afar, known=np.ones(new.size, dtype=bool))
                )
            d.a0[late], d.s_hi_map[late], d.top[late], d.afar[late] = (
                cache.a0[rows],
                cache.s_hi_map[rows],
                cache.top[rows],
                cache.afar[rows],
            )
        track_half = self._track_courses(at, f, d, stale, now=now, p=p)
        return FixTable(
            t_s=now,
            params=p,
            contacts=tuple(self._contacts[kept].tolist()),
            mmsi=self._mmsi[kept],
            extent_m=self._extent[kept],
            owner=(np.cumsum(first) - 1).astype(np.intp),
            lonlat=d.lonlat,
            unit=d.unit,
            afar=d.afar,
            top=d.top,
            lat=f.lat,
            lon=f.lon,
            sog=f.sog,
            cog=f.cog,
            heading=f.heading,
            t_lo=f.t_lo,
            t_hi=f.t_hi,
            age=age,
            stale=stale,
            a0=d.a0,
            s_hi_map=d.s_hi_map,
            swing2=d.swing2,
            r_pos0=d.r_pos0,
            track_half_deg=track_half,
        )

    def _track_courses(
        self, at: NDArray[np.intp], f: _Reported, d: _Derived, stale: NDArray[np.bool_], *, now: float, p: BoxParams
    ) -> Array:
        """For the kept rows ``at`` (their columns ``f``, ``d``, ``stale``): the course arcs from the tracks of the
        fine fixes too slow for their COG (not stale, a vessel's, SOG known and below ``cog_min_sog_kn``), their
        velocity boxes ``d.a0`` replaced where an arc is found. Returns each row's half-width (NaN: none).

        A track's fix is used only while it is not stale by its own reporting interval nor by the latest fix's
        (:func:`track_course`'s assumption then spans no longer than the COG's of a fix the boxes still use),
        and every fix used is dated no later than ``now`` (the assumption's span, from the oldest fix to the
        horizon's end, then holds every velocity the pairs and the dead reckoning involve)."""
        out = np.full(len(at), np.nan)
        if not p.track_course:
            return out
        slot = at >> 1
        sog = f.sog
        cand = np.flatnonzero(
            ((at & 1) == 0)
            & (self._track_n[slot] > 0)
            & ~stale
            & (f.t_hi <= now)
            & (f.msg_type != 9)
            & (f.msg_type != 21)
            & (f.msg_type != 27)
            & ~f.at_least
            & (np.where(np.isnan(sog), np.inf, sog) < p.cog_min_sog_kn * MPS_PER_KNOT)
        )
        if cand.size == 0:
            return out
        s = slot[cand]
        n = TRACK_FIXES + 1
        tr = self._track.take((TRACK_FIXES * s[:, None] + np.arange(TRACK_FIXES)).reshape(-1))
        present = np.arange(TRACK_FIXES) < self._track_n[s][:, None]
        class_b = np.repeat(self._class_b[s], TRACK_FIXES)
        thr = np.minimum(
            p.stale_after_s,
            np.maximum(p.stale_min_s, p.stale_factor * _intervals(tr.msg_type, class_b, tr.sog, tr.nav)),
        )
        thr = np.minimum(thr.reshape(-1, TRACK_FIXES), d.thr[cand][:, None])
        t_hi_track = tr.t_hi.reshape(-1, TRACK_FIXES)
        used = present & (now - t_hi_track <= thr) & (t_hi_track <= now)
        lonlat = np.empty((cand.size, n, 2))
        t_lo, t_hi, radius = np.empty((cand.size, n)), np.empty((cand.size, n)), np.empty((cand.size, n))
        lonlat[:, :-1, 0] = np.radians(np.where(present, tr.lon.reshape(-1, TRACK_FIXES), 0.0))
        lonlat[:, :-1, 1] = np.radians(np.where(present, tr.lat.reshape(-1, TRACK_FIXES), 0.0))
        lonlat[:, -1] = d.lonlat[cand]
        t_lo[:, :-1] = np.where(present, tr.t_lo.reshape(-1, TRACK_FIXES), 0.0)
        t_hi[:, :-1] = np.where(present, tr.t_hi.reshape(-1, TRACK_FIXES), 0.0)
        t_lo[:, -1], t_hi[:, -1] = f.t_lo[cand], f.t_hi[cand]
        # Step 3's radius (a vessel: no swing) of each track fix, the latest's from its derived columns.
        lat_t = np.where(present, tr.lat.reshape(-1, TRACK_FIXES), 0.0)
        res_rad = np.radians(np.where(present, tr.res_deg.reshape(-1, TRACK_FIXES), 0.0))
        quantum_m = np.hypot(RHO_M * res_rad, RHO_M * np.cos(np.radians(lat_t)) * res_rad)
        acc_m = np.where(tr.accuracy_high.reshape(-1, TRACK_FIXES), p.accuracy_high_m, p.accuracy_low_m)
        radius[:, :-1] = np.where(present, add_up(mul_up(SPHERE_SCALE_HI, acc_m), quantum_m), 0.0)
        radius[:, -1] = d.r_pos0[cand]
        usable = np.concatenate([used, np.ones((cand.size, 1), dtype=bool)], axis=1)
        turn = np.radians(add_up(f.cog_res[cand], p.cog_allowance_deg))
        cog, half = track_course(
            lonlat, t_lo_s=t_lo, t_hi_s=t_hi, radius_m=radius, usable=usable, vmax_mps=d.vmax[cand], turn_rad=turn
        )
        found = np.flatnonzero(~np.isnan(half))
        if found.size:
            rows = cand[found]
            d.a0[rows] = _speeds(
                f.take(rows), d.vmax[rows], np.zeros(found.size, dtype=bool), p, course=(cog[found], half[found])
            )[0]
            out[rows] = half[found]
        return out


@dataclass(frozen=True)
class FrameFixes:
    """The fixes :func:`frame_boxes` keeps in a frame (its range test), and where they are, before any box:
    what a caller needs to choose the contacts it boxes (e.g. the nearest), :meth:`boxes` then boxes them.

    Attributes:
        fixes: the :class:`FixTable` they come from.
        frame, horizon_s: as given to :func:`frame_fixes`.
        rows: (R,) the fixes kept (rows of ``fixes``), ascending: a contact's rows are adjacent.
        pos, dist: (R, 2), (R,) each one's map position and its distance from the origin.
        once: (R,) whether a row is its contact's first.
        contact: (M,) the contacts kept (indices into ``fixes.contacts``), ascending.
        latest: (M,) per contact its latest fix (an index into ``rows``).
    """

    fixes: FixTable
    frame: LocalFrame
    horizon_s: float
    rows: NDArray[np.intp]
    pos: Array
    dist: Array
    once: NDArray[np.bool_]
    contact: NDArray[np.intp]
    latest: NDArray[np.intp]

    def __len__(self) -> int:
        return len(self.contact)

    @property
    def mmsi(self) -> NDArray[np.int64]:
        """(M,) the kept contacts' MMSIs."""
        out: NDArray[np.int64] = self.fixes.mmsi[self.contact]
        return out

    @property
    def position_m(self) -> Array:
        """(M, 2) the map position of each kept contact's latest fix (:attr:`ContactBoxes.position_m`)."""
        out: Array = self.pos[self.latest]
        return out

    def boxes(self, chosen: NDArray[np.intp] | None = None) -> ContactBoxes:
        """The :func:`frame_boxes` of the kept contacts, or of those at ``chosen`` (indices into :attr:`contact`;
        boxed in ascending order): the same floats (a row's do not depend on the others)."""
        if chosen is None:
            return _boxes_of(self.fixes, self.frame, self.horizon_s, self.rows, self.pos, self.dist, self.once)
        mark = np.zeros(len(self.contact), dtype=bool)
        mark[chosen] = True
        take = np.flatnonzero(mark[np.cumsum(self.once) - 1])  # the rows of the chosen contacts
        return _boxes_of(
            self.fixes, self.frame, self.horizon_s, self.rows[take], self.pos[take], self.dist[take], self.once[take]
        )


def frame_fixes(
    fixes: FixTable,
    *,
    frame: LocalFrame,
    horizon_s: float,
    max_range_m: float | None = None,
    contacts: NDArray[np.bool_] | None = None,
) -> FrameFixes:
    """The range test of :func:`frame_boxes` (same arguments): the fixes it keeps in ``frame``, unboxed.

    Raises:
        InvalidArgumentError: naming ``horizon_s`` (non-finite, negative).
    """
    p = fixes.params
    now = fixes.t_s
    horizon = finite_float("horizon_s", horizon_s)
    if horizon < 0:
        raise InvalidArgumentError("horizon_s", f"must be >= 0, got {horizon!r}")
    max_range = p.max_range_m if max_range_m is None else max_range_m
    cand = np.arange(len(fixes.owner)) if contacts is None else np.flatnonzero(contacts[fixes.owner])
    if cand.size == 0:
        return _no_fixes(fixes, frame, horizon)
    pos_c = enu_from_lonlat(frame.origin, fixes.lonlat if contacts is None else fixes.lonlat[cand])
    # Leave out fixes beyond max_range_m of the origin (and contacts left with no fix). The range is meant
    # for vessels (up to max_speed_a_mps); a faster contact (an aircraft, a vessel reporting more) gets the
    # extra distance it can cover over the horizon and the age of its fix.
    dist_c = np.hypot(pos_c[:, 0], pos_c[:, 1])
    near = dist_c <= max_range
    beyond = np.flatnonzero(~near & fixes.afar[cand])
    if beyond.size:
        i = cand[beyond]
        span_far = horizon + np.maximum(0.0, now - fixes.t_lo[i])
        limit = np.minimum(max_range + (fixes.top[i] - p.max_speed_a_mps) * _RANGE_SCALE * span_far, _MAX_RANGE_M)
        near[beyond] = dist_c[beyond] <= limit
    if near.all():
        sel, pos, dist = cand, pos_c, dist_c
    else:
        sel, pos, dist = cand[near], pos_c[near], dist_c[near]
    if sel.size == 0:
        return _no_fixes(fixes, frame, horizon)
    owner = fixes.owner[sel]
    # A contact's rows are adjacent (fine before coarse; owner never decreases): its first row starts a run.
    once = np.ones(owner.size, dtype=bool)
    once[1:] = owner[1:] != owner[:-1]
    first, second = _runs(once)
    t_hi = fixes.t_hi[sel]
    latest = np.where(t_hi[second] > t_hi[first], second, first)
    return FrameFixes(
        fixes=fixes,
        frame=frame,
        horizon_s=horizon,
        rows=sel,
        pos=pos,
        dist=dist,
        once=once,
        contact=owner[once],
        latest=latest,
    )


def _no_fixes(fixes: FixTable, frame: LocalFrame, horizon_s: float) -> FrameFixes:
    none = np.zeros(0, dtype=np.intp)
    return FrameFixes(
        fixes=fixes,
        frame=frame,
        horizon_s=horizon_s,
        rows=none,
        pos=np.zeros((0, 2)),
        dist=np.zeros(0),
        once=np.zeros(0, dtype=bool),
        contact=none,
        latest=none,
    )


def _runs(once: NDArray[np.bool_]) -> tuple[NDArray[np.intp], NDArray[np.intp]]:
    """Per contact its first and its second row (the first again when it has one), from ``once``."""
    first = np.flatnonzero(once)
    if first.size == once.size:
        return first, first
    run = np.cumsum(once) - 1  # each row's contact among the kept ones
    second = first.copy()
    second[run[~once]] = np.flatnonzero(~once)
    return first, second


def frame_boxes(
    fixes: FixTable,
    *,
    frame: LocalFrame,
    horizon_s: float,
    max_range_m: float | None = None,
    contacts: NDArray[np.bool_] | None = None,
) -> ContactBoxes:
    """:func:`contact_boxes` in ``frame`` from the frame-independent part ``fixes`` (:func:`fix_table`): the
    same boxes, the same floats. ``max_range_m`` replaces the params' range; ``contacts`` (a mask over
    ``fixes.contacts``) the contacts to consider (the others are left out). Its range test is
    :func:`frame_fixes`.

    Raises:
        InvalidArgumentError: naming ``horizon_s`` (non-finite, negative).
    """
    return frame_fixes(fixes, frame=frame, horizon_s=horizon_s, max_range_m=max_range_m, contacts=contacts).boxes()


def _boxes_of(  # noqa: PLR0917 - private: the kept rows of FrameFixes
    fixes: FixTable,
    frame: LocalFrame,
    horizon: float,
    sel: NDArray[np.intp],
    pos: Array,
    dist: Array,
    once: NDArray[np.bool_],
) -> ContactBoxes:
    """Steps 2 to 4 of :func:`contact_boxes` for the fixes ``sel`` kept by :func:`frame_fixes` (whole contacts,
    ascending; ``pos``, ``dist``, ``once`` theirs)."""
    now = fixes.t_s
    if sel.size == 0:
        return _empty(now)
    owner = fixes.owner[sel]
    kept = owner[once]
    t_lo, t_hi = fixes.t_lo[sel], fixes.t_hi[sel]
    s_hi_map = fixes.s_hi_map[sel]
    a_rows = fixes.a0[sel]  # a copy (fancy indexing)

    # 2. the map's velocity distortion over the region the vessel can reach.
    span = np.maximum(now + horizon, t_hi) - np.minimum(now, t_lo)
    reach = dist + fixes.swing2[sel] + s_hi_map * span
    radius = reach * (1.0 + 1e-6) + 1.0
    eps, k = frame_distortion(radius, frame.origin[1])
    # No bound where the region reaches a pole: |D v - v| <= (1 + k) |v| holds anyway (|D v| <= k |v|).
    grow = mul_up(np.where(np.isfinite(eps), eps, add_up(1.0, k)), s_hi_map)
    a_rows[:, :, 0] = sub_down(a_rows[:, :, 0], grow[:, None])
    a_rows[:, :, 1] = add_up(a_rows[:, :, 1], grow[:, None])

    # 3. position box at the fix's instant.
    r_pos = add_up(mul_up(k, fixes.r_pos0[sel]), 1e-6)[:, None]
    # 4. dead reckoning over [t_s - t_hi, t_s - t_lo] (the time differences rounded outward too), both axes.
    lo, hi = _dead_reckoning(a_rows[:, :, 0], a_rows[:, :, 1], sub_down(now, t_hi)[:, None], sub_up(now, t_lo)[:, None])
    b_rows = np.empty_like(a_rows)
    b_rows[:, :, 0] = add_down(sub_down(pos, r_pos), lo)
    b_rows[:, :, 1] = add_up(add_up(pos, r_pos), hi)

    # Combine the fine and coarse fixes of each contact (the intersection of a box with itself is itself).
    first, second = _runs(once)
    if first is second:
        a, b = a_rows, b_rows
    else:
        a = meet(a_rows[first], a_rows[second])
        b = meet(b_rows[first], b_rows[second])

    # Nominal values of the latest fix.
    latest = np.where(t_hi[second] > t_hi[first], second, first)
    at = sel[latest]
    return ContactBoxes(
        t_s=now,
        mmsi=fixes.mmsi[kept],
        a=a,
        b=b,
        position_m=pos[latest],
        lat_deg=fixes.lat[at],
        lon_deg=fixes.lon[at],
        sog_mps=fixes.sog[at],
        cog_deg=fixes.cog[at],
        heading_deg=fixes.heading[at],
        age_s=fixes.age[at],
        stale=fixes.stale[sel[first]] & fixes.stale[sel[second]],
        extent_m=fixes.extent_m[kept],
        radius_m=np.maximum(radius[first], radius[second]),
    )


# Factors within these magnitudes (or zero) have products that common.intervals rounds exactly (directed).
_EXACT_MIN, _EXACT_MAX = 2.0**-400, 2.0**400


def _exact_range(x: Array) -> NDArray[np.bool_]:
    mag = np.abs(x)
    out: NDArray[np.bool_] = (mag == 0.0) | ((mag >= _EXACT_MIN) & (mag <= _EXACT_MAX))
    return out


def _dead_reckoning(a_lo: Array, a_hi: Array, d_lo: Array, d_hi: Array) -> tuple[Array, Array]:
    """``mul_bounds(a_lo, a_hi, d_lo, d_hi)`` (a (R, 2) velocity box times (R, 1) elapsed times), the same
    floats, with two corner products instead of eight where ``d_lo >= 0`` (a fix in the past): there the
    lowest corner is ``a_lo d_lo`` for ``a_lo >= 0`` and ``a_lo d_hi`` below, the highest ``a_hi d_hi`` for
    ``a_hi >= 0`` and ``a_hi d_lo`` below; directed rounding is monotone, so the rounded lowest corner is the
    lowest rounded one (what mul_bounds takes). Rows with a factor outside the magnitudes where mul_down and
    mul_up round exactly (they step one float from the nearest there) take mul_bounds itself."""
    easy = (
        (d_lo[:, 0] >= 0.0)
        & _exact_range(d_lo[:, 0])
        & _exact_range(d_hi[:, 0])
        & _exact_range(a_lo).all(axis=1)
        & _exact_range(a_hi).all(axis=1)
    )
    lo = mul_down(a_lo, np.where(a_lo >= 0.0, d_lo, d_hi))
    hi = mul_up(a_hi, np.where(a_hi >= 0.0, d_hi, d_lo))
    if not easy.all():
        hard = np.flatnonzero(~easy)
        lo[hard], hi[hard] = mul_bounds(a_lo[hard], a_hi[hard], d_lo[hard], d_hi[hard])
    return lo, hi


def fix_rows(
    contacts: Iterable[Contact] | FixTable, *, t_s: float, params: BoxParams | None = None
) -> tuple[NDArray[np.int64], Array, NDArray[np.bool_]]:
    """The fixes :func:`contact_boxes` considers at ``t_s``, frame-independent (computed once for many frames):
    per fix its contact's MMSI, its (lon, lat) in radians, and whether it may be kept beyond ``max_range_m``
    (a speed bound above a vessel's, the test of :func:`contact_boxes`). A contact with no fix within
    ``max_range_m`` of a frame's origin (great-circle distance: the map's radial distance) and none that
    may be kept beyond it is left out by :func:`contact_boxes` in that frame. ``contacts`` may be a
    :class:`FixTable` already computed (``t_s`` and ``params`` are then its own)."""
    fixes = contacts if isinstance(contacts, FixTable) else fix_table(contacts, t_s=t_s, params=params)
    return fixes.mmsi[fixes.owner], fixes.lonlat, fixes.afar


def _empty(t_s: float) -> ContactBoxes:
    z = np.zeros(0)
    return ContactBoxes(
        t_s=t_s,
        mmsi=np.zeros(0, dtype=np.int64),
        a=np.zeros((0, 2, 2)),
        b=np.zeros((0, 2, 2)),
        position_m=np.zeros((0, 2)),
        lat_deg=z,
        lon_deg=z,
        sog_mps=z,
        cog_deg=z,
        heading_deg=z,
        age_s=z,
        stale=np.zeros(0, dtype=bool),
        extent_m=z,
        radius_m=z,
    )


# ----------------------------------------------------------------------------------------------------------
# Our own boat


def _heading_arc(  # noqa: PLR0917 - private, positional like its callers' model parameters
    phi: Array, psi: Array, zeta: float, gamma_inf: float | Array, h: Array, upwind_margin: float
) -> tuple[Array, Array, NDArray[np.bool_]]:
    """Headings the controller can steer, as an arc (start relative to phi, width), and whether it may tack.

    With ``d = wrap(psi + pi - phi)`` the direction the wind comes from, relative to the line:

    - D = [phi - gamma_inf, phi + gamma_inf]: theta* of Step 4 for any e (atan is within +-pi/2).
    - The line itself may be against the wind (``|d| < zeta + h + upwind_margin``: Step 6 can fire for a
      measured wind within the allowance; ``upwind_margin``, 10 degrees by default, is the follower's
      ``reach_margin_rad`` (5 degrees: closer to the no-go zone it keeps the paper's tack rule) plus 5 for
      what is left of the vane's noise after the boat service's smoothing,
      :class:`common.filters.WindFilter`): both
      close-hauled tacks, N = [psi + pi - zeta, psi + pi + zeta], and the tack between them (Steps 10-11 turn
      the short way, through the wind). D and N overlap there; their union is one arc. The boat may tack.
    - Else, if theta* may enter the no-go zone (``|d| < zeta + gamma_inf + h``, Step 5): only the near
      tack, ``psi + pi - sign(d) zeta`` (the follower's ``reach_near_tack``, on by default: on a line
      sailable with its margin every close-hauled update takes the tack on the line's side of the wind). No
      tack through the wind: the far tack, which would point up to 150 degrees from the line, is never
      sailed on such a line.
    - Else D alone.

    Each arc is widened by h (heading noise, leeway, wind shift). Assumes the follower's default options.
    """
    d = wrap_pi(np.asarray(psi + math.pi - phi, dtype=np.float64))
    ad = np.abs(d)
    may_tack = ad < zeta + h + upwind_margin
    near = ad < zeta + gamma_inf + h
    near_tack = d - np.where(d >= 0.0, zeta, -zeta)
    lo = np.where(
        may_tack,
        np.minimum(-gamma_inf - h, d - zeta - h),
        np.where(near, np.minimum(-gamma_inf - h, near_tack - h), -gamma_inf - h),
    )
    hi = np.where(
        may_tack,
        np.maximum(gamma_inf + h, d + zeta + h),
        np.where(near, np.maximum(gamma_inf + h, near_tack + h), gamma_inf + h),
    )
    return lo, hi - lo, may_tack


@dataclass(frozen=True)
class _OwnVelocity:
    """Our boat's velocity set (map m/s): ``s (cos t, sin t) + delta (cos psi, sin psi) + g``, s in [lo, hi],
    t in [phi + start, phi + start + width], delta in [0, drift], g in [-grow, grow]^2."""

    start: Array
    width: Array
    may_tack: NDArray[np.bool_]
    v_lo_map: Array
    v_hi_map: Array
    dx: Array
    dy: Array
    grow: Array


def _own_velocity(
    *,
    phi: Array,
    psi: Array,
    v: Array,
    eps: Array,
    k: Array,
    zeta: float,
    gamma: float | Array,
    h: float,
    rel: float,
    vabs: float,
    max_speed_mps: ArrayLike | None,
    drift: float | Array,
    upwind_margin: float,
) -> _OwnVelocity:
    start, width, may_tack = _heading_arc(phi, psi, zeta, gamma, np.asarray(h), upwind_margin)
    cap = None if max_speed_mps is None else finite_array("max_speed_mps", max_speed_mps)
    with np.errstate(over="ignore", under="ignore"):
        # Speed bounds rounded outward (the lower one down, the upper one up), one step per operation.
        v_hi = fast_add_up(fast_mul_up(v, fast_add_up(1.0, rel)), vabs)
        if cap is not None:
            v_hi = np.maximum(v, np.minimum(v_hi, cap))
        v_hi = fast_add_up(v_hi, drift)
        v_lo_sail = fast_sub_down(fast_sub_down(fast_mul_down(v, fast_sub_down(1.0, rel)), vabs), drift)
        v_lo = np.where(may_tack, 0.0, np.maximum(0.0, v_lo_sail))
        # The drift segment {delta (cos psi, sin psi), delta in [0, d]}: its box, in sphere metres per second.
        dx, dy = drift * np.cos(psi) * SPHERE_SCALE_HI, drift * np.sin(psi) * SPHERE_SCALE_HI
        v_hi_map = fast_mul_up(v_hi, SPHERE_SCALE_HI)
        grow = fast_mul_up(np.where(np.isfinite(eps), eps, fast_add_up(1.0, k)), v_hi_map)
        v_lo_map = fast_mul_down(v_lo, SPHERE_SCALE_LO)
    return _OwnVelocity(start, width, may_tack, v_lo_map, v_hi_map, dx, dy, grow)


def own_support(
    directions_rad: ArrayLike,
    *,
    speed_mps: ArrayLike,
    phi_rad: ArrayLike,
    psi_rad: ArrayLike,
    zeta_rad: float = math.pi / 3,
    gamma_inf_rad: ArrayLike = math.pi / 4,
    speed_rel: float = 0.25,
    speed_abs_mps: float = 0.3,
    max_speed_mps: ArrayLike | None = None,
    heading_allowance_rad: float = math.radians(10.0),
    upwind_margin_rad: float = math.radians(10.0),
    drift_mps: ArrayLike = 0.0,
    velocity_distortion: ArrayLike = 0.0,
    length_scale: ArrayLike = 1.0,
) -> Array:
    """``min v . (cos b, sin b)`` over our boat's velocity set (map m/s), for each direction b (radians).

    The velocity set is the one :func:`own_boxes` boxes (same arguments, same model: heading arc, speeds,
    drift segment, map distortion), taken as the set itself rather than its bounding box: an arc of more than
    90 degrees has box corners (e.g. straight backwards with no cross-track motion) that no heading of the
    arc gives. Used for the Lagrangian bound on how far back along a leg the boat can get
    (:func:`common.traffic.reach.backward_m`). Exact up to a relative 1e-12 outward (rounding of cos).

    Many boats at once: the boat arguments (``speed_mps`` ... ``length_scale``) may be arrays of one shape S
    (one boat each) and ``directions_rad`` then of shape ``S + (D,)`` (or (D,)); the result is per boat and
    direction, with the same arithmetic as one boat at a time.

    Raises:
        InvalidArgumentError: naming the argument (NaN, negative speed).
    """
    b = finite_array("directions_rad", directions_rad)
    v = finite_array("speed_mps", speed_mps)
    if np.any(v < 0):
        raise InvalidArgumentError("speed_mps", f"must be >= 0, got {float(np.min(v))!r}")
    phi = finite_array("phi_rad", phi_rad)
    ov = _own_velocity(
        phi=phi,
        psi=finite_array("psi_rad", psi_rad),
        v=v,
        eps=finite_array("velocity_distortion", velocity_distortion),
        k=finite_array("length_scale", length_scale),
        zeta=finite_float("zeta_rad", zeta_rad),
        gamma=finite_array("gamma_inf_rad", gamma_inf_rad),
        h=finite_float("heading_allowance_rad", heading_allowance_rad),
        rel=finite_float("speed_rel", speed_rel),
        vabs=finite_float("speed_abs_mps", speed_abs_mps),
        max_speed_mps=max_speed_mps,
        drift=finite_array("drift_mps", drift_mps),
        upwind_margin=finite_float("upwind_margin_rad", upwind_margin_rad),
    )

    def per_boat(x: ArrayLike) -> Array:
        return np.asarray(x, dtype=np.float64)[..., None]  # the boat's value against each of its directions

    # cos(t - b) over the arc: -1 if the arc holds b + pi, else its smaller end value.
    t0 = per_boat(phi) + per_boat(ov.start)
    w = per_boat(ov.width)
    ends = np.minimum(np.cos(t0 - b), np.cos(t0 + w - b))
    opposite = (w >= _TWO_PI) | (np.remainder(b + math.pi - t0, _TWO_PI) <= w)
    c_min = np.where(opposite, -1.0, ends)
    v_lo_map, v_hi_map = per_boat(ov.v_lo_map), per_boat(ov.v_hi_map)
    sail = np.where(c_min >= 0.0, v_lo_map * c_min, v_hi_map * c_min)
    drift = np.minimum(0.0, per_boat(ov.dx) * np.cos(b) + per_boat(ov.dy) * np.sin(b))
    grow = per_boat(ov.grow) * (np.abs(np.cos(b)) + np.abs(np.sin(b)))
    out: Array = sail + drift - grow - 1e-12 * (1.0 + v_hi_map)
    return out


def own_boxes(
    *,
    m_xy_m: ArrayLike,
    speed_mps: ArrayLike,
    phi_rad: ArrayLike,
    psi_rad: ArrayLike,
    e_m: ArrayLike | None = None,
    corridor_m: float | None = None,
    zeta_rad: float = math.pi / 3,
    gamma_inf_rad: ArrayLike = math.pi / 4,
    gps_accuracy_m: float = 10.0,
    speed_rel: float = 0.25,
    speed_abs_mps: float = 0.3,
    max_speed_mps: ArrayLike | None = None,
    heading_allowance_rad: float = math.radians(10.0),
    upwind_margin_rad: float = math.radians(10.0),
    drift_mps: ArrayLike = 0.0,
    velocity_distortion: ArrayLike = 0.0,
    length_scale: ArrayLike = 1.0,
) -> tuple[Array, Array]:
    """Boxes ``([a0], [b0])`` of our boat following the line of angle phi (paper frame, Section 4).

    All arguments in the paper's frame: ``m_xy_m`` the position in the local flat frame (metres, shape
    (2,) or (N, 2)); ``phi_rad`` the line's angle and ``psi_rad`` the direction the wind blows toward
    (radians from East, CCW, in the local frame at the boat, e.g. from :func:`common.geodesy.line_frame`);
    ``speed_mps`` the speed estimated from GPS; ``e_m`` the cross-track distance (> 0 left of the line).
    Scalars or arrays of shape (N,) broadcast (``gamma_inf_rad``, ``max_speed_mps`` and ``drift_mps`` too: one
    boat per entry); returns two arrays of shape (..., 2, 2).

    Velocity: the boat's heading stays in the arc of :func:`_heading_arc` (its course along phi within
    +-gamma_inf; when the line may be against the wind (within ``heading_allowance_rad +
    upwind_margin_rad`` of the no-go zone) the close-hauled headings psi + pi +- zeta of both tacks and the
    tack between them; when only theta* may fall in the no-go zone, the near tack alone), each widened by
    ``heading_allowance_rad``; its speed in ``[v (1 - rel) - abs, v (1 + rel) + abs]`` (0 from below
    when it may tack: it stalls head to wind), capped by ``max_speed_mps``. The model is the follower's
    with its default options (:class:`common.follower.FollowerOptions`, ``reach_near_tack`` in particular).
    The hull is also carried downwind (the model's ``p0 a`` term): with ``drift_mps`` = d, the ground
    velocity is ``v (cos theta, sin theta) + delta (cos psi, sin psi)`` with delta in [0, d], and the speed
    through the water (what
    the heading arcs apply to) is within d of the GPS speed; the box is the exact sum of the two boxes.

    Two models of the motion across the line:

    - ``corridor_m=None`` (default): ``[a0]`` is the exact box of that annular sector of velocities (it
      covers the zig-zag of the tacks by its across-track width), ``[b0]`` the GPS position box. Sound with
      no assumption on the cross-track error, but the across-track spread grows as ``v sin(zeta) t``.
    - ``corridor_m=E`` (needs ``e_m``): the controller keeps the boat within E of the line (cross-track in
      ``[min(-E, e), max(E, e)]``: a boat outside the corridor heads back to the line). ``[a0]`` is only the
      along-track velocity ``[w] u`` (w the along-track component over the sector, u = (cos phi, sin phi))
      and ``[b0]`` holds the cross-track offset ``[c] n`` (n = (-sin phi, cos phi)): ``m(t) = m0 + s(t) u +
      (e(t) - e) n`` with ``s(t)/t in [w]``. Much tighter over 10 minutes; relies on the corridor holding.

    Both add the map's velocity distortion ``eps * vmax`` to ``[a0]`` and scale lengths by ``length_scale``
    and :data:`SPHERE_SCALE_HI` (true to map metres). Not covered: a leg switch within the horizon (box
    each leg and take the hull), a wind shift (psi is taken constant over the horizon).

    Raises:
        InvalidArgumentError: naming the argument (NaN, negative speed or accuracy, ``e_m`` missing with
            ``corridor_m``, shapes that do not broadcast).
    """
    m = finite_array("m_xy_m", m_xy_m, last_dims=(2,))
    v = finite_array("speed_mps", speed_mps)
    phi = finite_array("phi_rad", phi_rad)
    psi = finite_array("psi_rad", psi_rad)
    eps = finite_array("velocity_distortion", velocity_distortion)
    k = finite_array("length_scale", length_scale)
    zeta = finite_float("zeta_rad", zeta_rad)
    gamma = finite_array("gamma_inf_rad", gamma_inf_rad)
    h = finite_float("heading_allowance_rad", heading_allowance_rad)
    acc = finite_float("gps_accuracy_m", gps_accuracy_m)
    rel = finite_float("speed_rel", speed_rel)
    vabs = finite_float("speed_abs_mps", speed_abs_mps)
    drift = finite_array("drift_mps", drift_mps)
    for name, val in (
        ("drift_mps", float(np.min(drift, initial=0.0))),
        ("speed_mps", float(np.min(v, initial=0.0))),
        ("gps_accuracy_m", acc),
        ("speed_rel", rel),
        ("speed_abs_mps", vabs),
        ("heading_allowance_rad", h),
    ):
        if val < 0:
            raise InvalidArgumentError(name, f"must be >= 0, got {val!r}")
    if not 0 < zeta < math.pi / 2:
        raise InvalidArgumentError("zeta_rad", f"must lie in (0, pi/2) (tacks turn through the wind), got {zeta!r}")
    if not np.all((gamma >= 0) & (gamma < math.pi / 2)):
        raise InvalidArgumentError("gamma_inf_rad", f"must lie in [0, pi/2), got {gamma!r}")
    try:
        shape = np.broadcast_shapes(
            m.shape[:-1], v.shape, phi.shape, psi.shape, eps.shape, k.shape, gamma.shape, drift.shape
        )
    except ValueError:
        raise InvalidArgumentError(
            "m_xy_m", "shapes of m_xy_m[..., 0], speed_mps, phi_rad, psi_rad do not broadcast"
        ) from None
    mx = np.broadcast_to(m[..., 0], shape)
    my = np.broadcast_to(m[..., 1], shape)
    v, phi, psi, eps, k = (np.broadcast_to(x, shape) for x in (v, phi, psi, eps, k))

    ov = _own_velocity(
        phi=phi,
        psi=psi,
        v=v,
        eps=eps,
        k=k,
        zeta=zeta,
        gamma=gamma,
        h=h,
        rel=rel,
        vabs=vabs,
        max_speed_mps=max_speed_mps,
        drift=drift,
        upwind_margin=finite_float("upwind_margin_rad", upwind_margin_rad),
    )
    start, width = ov.start, ov.width
    dx, dy, grow = ov.dx, ov.dy, ov.grow
    v_lo_map, v_hi_map = ov.v_lo_map, ov.v_hi_map
    # Every widening and shift below rounds outward (one step per operation, common.intervals' fast_ variants);
    # the 1e-6 m and 1e-12 m/s pads cover what cos, sin and the projection's constants round (relative errors
    # of 1e-16).
    with np.errstate(over="ignore", under="ignore"):
        scale = fast_mul_up(k, SPHERE_SCALE_HI)
        r_gps = fast_add_up(fast_mul_up(scale, acc), 1e-6)
        b0 = np.empty((*shape, 2, 2))
        if corridor_m is None:
            a0 = sector_box(v_lo_map, v_hi_map, phi + start, width)
            a0[..., 0, 0] = fast_add_down(a0[..., 0, 0], np.minimum(dx, 0.0))
            a0[..., 0, 1] = fast_add_up(a0[..., 0, 1], np.maximum(dx, 0.0))
            a0[..., 1, 0] = fast_add_down(a0[..., 1, 0], np.minimum(dy, 0.0))
            a0[..., 1, 1] = fast_add_up(a0[..., 1, 1], np.maximum(dy, 0.0))
            b0[..., 0, 0], b0[..., 0, 1] = fast_sub_down(mx, r_gps), fast_add_up(mx, r_gps)
            b0[..., 1, 0], b0[..., 1, 1] = fast_sub_down(my, r_gps), fast_add_up(my, r_gps)
        else:
            corridor = finite_float("corridor_m", corridor_m)
            if corridor < 0:
                raise InvalidArgumentError("corridor_m", f"must be >= 0, got {corridor!r}")
            if e_m is None:
                raise InvalidArgumentError("e_m", "the corridor model needs the current cross-track distance")
            e = np.broadcast_to(finite_array("e_m", e_m), shape)
            rel_box = sector_box(v_lo_map, v_hi_map, start, width)  # in the line's frame: x along, y across
            along = dx * np.cos(phi) + dy * np.sin(phi)  # the drift's along-track component
            w_lo = fast_add_down(rel_box[..., 0, 0], np.minimum(along, 0.0))
            w_hi = fast_add_up(rel_box[..., 0, 1], np.maximum(along, 0.0))
            # c_lo <= 0: the larger scale gives the lower bound.
            c_lo = fast_mul_down(fast_sub_down(np.minimum(-corridor, e), e), scale)
            c_hi = fast_mul_up(fast_sub_up(np.maximum(corridor, e), e), scale)
            ux, uy = np.cos(phi), np.sin(phi)
            a0 = np.empty((*shape, 2, 2))
            for axis, comp in enumerate((ux, uy)):
                a0[..., axis, 0], a0[..., axis, 1] = fast_scale(w_lo, w_hi, comp)
            for axis, (comp, pos) in enumerate(((-uy, mx), (ux, my))):
                lo, hi = fast_scale(c_lo, c_hi, comp)
                b0[..., axis, 0] = fast_sub_down(fast_add_down(pos, lo), r_gps)
                b0[..., axis, 1] = fast_add_up(fast_add_up(pos, hi), r_gps)
            pad = (1e-12 * (1.0 + v_hi_map))[..., None]  # the rounding of cos and sin in the line's frame
            a0[..., :, 0] = fast_sub_down(a0[..., :, 0], pad)
            a0[..., :, 1] = fast_add_up(a0[..., :, 1], pad)
        a0[..., :, 0] = fast_sub_down(a0[..., :, 0], grow[..., None])
        a0[..., :, 1] = fast_add_up(a0[..., :, 1], grow[..., None])
    return a0, b0
