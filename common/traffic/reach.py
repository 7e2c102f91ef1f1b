"""The own-boat reach model: where a fleet boat may be after the cycle time, as boxes per time window.

For each thing a boat may do (docs/traffic.md §3): *line* (following its mission, :func:`line_traj`),
*anchor* (the virtual anchor started within ``reaction_s``, :func:`anchor_traj`), *evade* on a course
(:func:`evade_trajs`), and a fleet boat as a contact that may drop anchor at any time (:func:`may_anchor`).
Trajectories are pieces ``b + (t - t0) a`` (:class:`Traj`), turned into one affine box family per window of
:func:`time_grid` by :func:`windows_batch`. Every float operation that widens or shifts a box rounds outward,
with the box operations of :mod:`common.box` and the rounding of :mod:`common.intervals` (tested against exact
Fraction arithmetic in tests/unit/test_box_rounding.py); the engine imports those (``grow``, ``shift``,
``point_box``, ``square``, ``prod_up``, ``sum_up``, ...) through this module.
"""

from __future__ import annotations

import functools
import itertools
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any, cast

import numpy as np
from numpy.typing import NDArray

from common.ais import LocalFrame
from common.ais.boxes import own_boxes, own_support, sector_box
from common.ais.projection import SPHERE_SCALE_HI, SPHERE_SCALE_LO
from common.box import affine, grow, meet, point_box, shift, square
from common.box import hull as box_hull
from common.frames import latlon_deg_to_lonlat_rad, wrap_pi_array_unchecked, wrap_pi_unchecked
from common.geodesy import distance_m, line_frame, remaining_m
from common.intervals import add_down, add_up, mul_down, mul_out, prod_up, step_down, step_up, sub_down, sub_up, sum_up
from common.intervals import fast_add_down as _sum_lo
from common.intervals import fast_add_up as _sum_hi
from common.intervals import fast_mul_down as _mul_lo
from common.intervals import fast_mul_up as _mul_hi
from common.messages import Waypoint
from common.traffic.params import EngineParams, FleetBoat

__all__ = [
    "TINY_MPS",
    "Geometry",
    "Traj",
    "affine",
    "anchor_traj",
    "approach_rates",
    "backward_m",
    "box_hull",
    "candidate_courses",
    "candidate_courses_many",
    "course_top_speed",
    "elapsed",
    "evade_trajs",
    "evade_windows_many",
    "floor_to_grid",
    "gamma_eff",
    "grow",
    "leg_course",
    "leg_region",
    "line_traj",
    "line_trajs",
    "map_speed",
    "may_anchor",
    "meet",
    "mul_out",
    "point_box",
    "prod_up",
    "resume_caps",
    "safety_extra",
    "shift",
    "square",
    "step_up",
    "strip_box",
    "sum_up",
    "time_grid",
    "windows_batch",
    "windows_many",
]

Array = NDArray[np.float64]
TINY_MPS = 1e-9
_DOWN, _UP = -np.inf, np.inf  # np.nextafter directions of the window-time differences (windows_batch)
_TWO_PI = 2.0 * math.pi  # as common.frames'


def safety_extra(cs: Array, s_min: float) -> Array:
    """``cs - s_min`` rounded up: the part of each contact's safety distance that widens its box (the kernel
    adds ``s_min`` itself with outward rounding). Rounded to nearest, the split loses up to an ulp of the
    distance, enough to prove a pair that meets exactly at the safety distance (tests/unit/test_box_rounding)."""
    return np.maximum(sub_up(cs, s_min), 0.0)


def elapsed(t_s: float, since_s: float) -> tuple[float, float]:
    """``[lo, hi]`` around the exact ``max(0, t - since)`` (a float difference of two times may round: one
    step each way bounds a round-to-nearest difference)."""
    d = t_s - since_s
    return max(0.0, step_down(d)), max(0.0, step_up(d))


_SECTOR_RAD = math.pi / 12  # the 15 deg sectors of EngineParams.polar_per_wind


def course_top_speed(g: Geometry, p: EngineParams, lo_rad: float, width_rad: float) -> float:
    """A true top speed through the water (m/s) on every heading in ``[lo_rad, lo_rad + width_rad]`` (map
    angles, ``width_rad`` < pi) once the boat sails that course (docs/decisions.md §1.7): the largest
    ``polar_per_wind`` factor of every 15 deg sector of angle off the wind that the arc touches (widened by the
    map's rotation ``eps`` and 1e-9 rad for the rounding of the angles), times the wind, plus
    ``boat_speed_abs_mps``, rounded up; at least the status' ``SOG (1 + speed_rel) + speed_abs_mps`` (a boat
    faster than its wind says) and at most ``g.v_max``. ``g.v_max`` when the option is off or the wind unknown.
    The factor is constant per sector (a step function above the measured speeds), so the maximum over the
    touched sectors bounds the speed on every heading of the arc."""
    if not p.polar_speed or g.psi is None or g.wind_mps is None:
        return g.v_max
    pad = g.eps + 1e-9
    upwind = g.psi + math.pi
    a = math.remainder(lo_rad - pad - upwind, _TWO_PI)  # the arc's start off the wind, in [-pi, pi]
    b = a + width_rad + 2.0 * pad
    # Angles off the wind of the arc [a, b] (b - a < 2 pi): |x| for x in [a, b], folded at +-pi.
    if b - a >= math.pi:
        lo_off, hi_off = 0.0, math.pi
    else:
        ends = [abs(math.remainder(a, _TWO_PI)), abs(math.remainder(b, _TWO_PI))]
        lo_off = 0.0 if a <= 0.0 <= b or a <= _TWO_PI <= b else min(ends)
        hi_off = math.pi if a <= math.pi <= b or a <= -math.pi <= b else max(ends)
    i0 = max(0, min(11, math.floor(lo_off / _SECTOR_RAD)))
    i1 = max(0, min(11, math.floor(hi_off / _SECTOR_RAD)))
    factor = max(p.polar_per_wind[i0 : i1 + 1])
    polar = sum_up(prod_up(float(factor), g.wind_mps), p.boat_speed_abs_mps)
    sog = sum_up(prod_up(g.sog_mps, sum_up(1.0, p.speed_rel)), p.speed_abs_mps)
    return min(g.v_max, max(polar, sog))


def map_speed(speed_mps: float, g: Geometry) -> float:
    """A true speed as an upper bound of the map speed: ``speed SPHERE_SCALE_HI (1 + eps) + 1e-9``, rounded up."""
    return sum_up(prod_up(speed_mps, SPHERE_SCALE_HI, sum_up(1.0, g.eps)), TINY_MPS)


@dataclass(frozen=True)
class Geometry:
    """Per-boat quantities of one cycle in the frame (scale factors cover the map's distortions)."""

    xy: Array  # (2,) map position at the status time
    dt_s: float  # cycle time - status time (>= 0), rounded up
    dt_lo_s: float  # the same rounded down
    k: float  # length scale of the map over the boat's reach
    eps: float  # velocity distortion bound
    psi: float | None
    v_max: float  # top speed over ground, true m/s
    heading_h: float
    drift_mps: float  # the hull's downwind drift (the model's p0 * wind speed)
    sog_mps: float  # of the status
    wind_mps: float | None = None  # the wind speed (None: unknown), for the speed floor of resume_caps


@dataclass(frozen=True)
class Traj:
    """A boat's possible positions after the cycle time, as pieces ``(t0, t1, a, b)``: for ``t`` in
    ``[t0, t1]`` (seconds after the cycle time) the boat is in ``b + (t - t0) a`` for one of the pieces that
    cover t (pieces may overlap: alternatives). ``start`` holds the boat during ``[0, reaction_s]`` (where an
    anchor or an evasion begins)."""

    pieces: tuple[tuple[float, float, Array, Array], ...]
    start: Array
    regions: tuple[Array | None, ...] | None = None

    def windows(self, grid: Sequence[tuple[float, float]]) -> tuple[Array, Array]:
        """Per grid window ``[g0, g1]``: ``(a, b)`` with the boat in ``b + (t - g0) a`` for t in the window.

        The hull over the pieces that overlap the window of ``(a_p, from(g0, piece))`` (each
        piece's own family written from g0, exact on the piece's times), so the hull holds the boat.
        ``regions`` (one per piece, None = unbounded): a fixed box that holds the boat for as long as it is
        on that piece (a leg's strip: corridor across, the leg's end along); each piece is clipped to it
        (:func:`windows_batch`). Shapes (W, 2, 2).
        """
        a, b = windows_batch(self.pieces, grid, self.regions)
        return a[0], b[0]


def windows_many(trajs: Sequence[Traj], grid: Sequence[tuple[float, float]]) -> tuple[Array, Array]:
    """:meth:`Traj.windows` of many trajectories, (N, W, 2, 2): those with as many pieces and regions on the
    same pieces in one :func:`windows_batch` call, each with its own piece times (the same per-trajectory
    arithmetic, vectorised)."""
    n = len(trajs)
    out_a = np.empty((n, len(grid), 2, 2))
    out_b = np.empty((n, len(grid), 2, 2))
    groups: dict[tuple[int, tuple[bool, ...] | None], list[int]] = {}
    for j, tr in enumerate(trajs):
        bounded = None if tr.regions is None else tuple(r is not None for r in tr.regions)
        groups.setdefault((len(tr.pieces), bounded), []).append(j)
    for (n_pieces, bounded), idx in groups.items():
        pieces = [
            (
                np.array([trajs[j].pieces[m][0] for j in idx], dtype=np.float64),
                np.array([trajs[j].pieces[m][1] for j in idx], dtype=np.float64),
                np.stack([trajs[j].pieces[m][2] for j in idx]),
                np.stack([trajs[j].pieces[m][3] for j in idx]),
            )
            for m in range(n_pieces)
        ]
        regions: list[Array | None] | None = None
        if bounded is not None:
            regions = [
                np.stack([cast("Array", trajs[j].regions[m]) for j in idx]) if on else None  # type: ignore[index]
                for m, on in enumerate(bounded)
            ]
        out_a[idx], out_b[idx] = windows_batch(pieces, grid, regions)
    return out_a, out_b


def windows_batch(
    pieces: Sequence[tuple[float | Array, float | Array, Array, Array]],
    grid: Sequence[tuple[float, float]],
    regions: Sequence[Array | None] | None = None,
) -> tuple[Array, Array]:
    """:func:`_windows_batch` (below), with shared piece times: each set of windows over the same pieces in
    one call on those pieces only (a turn piece and the piece after it each meet only their own windows, so
    half of the (window, piece) boxes would be computed only to be masked out). The same floats: every step
    of :func:`_windows_batch` is per window, a piece that does not overlap a window only enters it as the
    neutral element of a min or max (+-inf), and the pieces kept stay in their order."""
    if len(grid) < 2 or not all(np.ndim(pc[0]) == 0 and np.ndim(pc[1]) == 0 for pc in pieces):
        return _windows_batch(pieces, grid, regions)
    groups: dict[tuple[int, ...], list[int]] = {}
    for w, (g0, g1) in enumerate(grid):
        met = tuple(j for j, pc in enumerate(pieces) if float(pc[0]) < g1 and float(pc[1]) > g0)
        # No piece over a window (not reached): _windows_batch carries the last piece on.
        groups.setdefault(met or (len(pieces) - 1,), []).append(w)
    if len(groups) == 1 and len(next(iter(groups))) == len(pieces):
        return _windows_batch(pieces, grid, regions)
    k = max((pc[2].shape[0] if pc[2].ndim == 3 else 1) for pc in pieces)
    out_a = np.empty((k, len(grid), 2, 2))
    out_b = np.empty((k, len(grid), 2, 2))
    for met, ws in groups.items():
        # A run of windows (the usual case) as a slice: a plain copy rather than a gather.
        at: slice | list[int] = slice(ws[0], ws[-1] + 1) if ws[-1] - ws[0] + 1 == len(ws) else ws
        out_a[:, at], out_b[:, at] = _windows_batch(
            [pieces[j] for j in met], [grid[w] for w in ws], None if regions is None else [regions[j] for j in met]
        )
    return out_a, out_b


def _windows_batch(
    pieces: Sequence[tuple[float | Array, float | Array, Array, Array]],
    grid: Sequence[tuple[float, float]],
    regions: Sequence[Array | None] | None = None,
    *,
    one_piece: bool = True,
) -> tuple[Array, Array]:
    """:meth:`Traj.windows` for K trajectories with as many pieces: piece times floats (shared) or (K,) arrays
    (one each), boxes of shape (2, 2) or (K, 2, 2), regions likewise (one for all K, or one each).

    Vectorised over windows, pieces and trajectories (it runs for every trajectory of a cycle). Returns
    (K, W, 2, 2) arrays.

    **Regions** (why they are sound). A piece with a region R is a leg: the boat enters it at most once, at
    a time ``T >= t0`` and at a point of ``b`` (when ``T > t0``, 0 is in ``a``), stays in R while on it, and
    never comes back to it. Write ``B = b + (g0 - t0) a`` (the piece's box at g0).

    - *Dynamic, clipped*: if the boat is on the piece at g0 it is in ``B`` and in R, so in ``B & R``, and
      then in ``(B & R) + (t - g0) a``. If it enters within the window at T, it is in ``b & R``, inside
      ``B & R`` (``b`` is inside ``B`` since 0 is in ``a``), and then in ``(B & R) + (t - T) a``, inside
      ``(B & R) + (t - g0) a`` (0 in ``a``). ``B & R`` empty: the boat is not on the piece in this window
      (it would be in it at g0 or at its entry), so the piece is left out of the window.
    - *Static*: the boat is also in ``H & R`` for the whole window, H the hull over the window of the
      dynamic box; written as ``H & R + (t - g0) {0}``. Used when R cuts H (the leg ends within the
      window): the dynamic box would run past the leg's end for the rest of the window.

    The hull of dynamic pieces and static ones holds the boat: each piece's family lies in the hull's
    (0 joins the velocity box when a static piece is in it, and ``b`` of every piece is in the hull's).

    ``one_piece`` False: no short cut for a single piece (the reference it is tested against).
    """
    k = max((pc[2].shape[0] if pc[2].ndim == 3 else 1) for pc in pieces)
    # Piece times: one for all K trajectories, or one each ((K,) arrays): (P, K) either way.
    t0 = np.stack([np.broadcast_to(np.asarray(pc[0], dtype=np.float64), (k,)) for pc in pieces])
    t1 = np.stack([np.broadcast_to(np.asarray(pc[1], dtype=np.float64), (k,)) for pc in pieces])
    a = np.stack([np.broadcast_to(pc[2], (k, 2, 2)) for pc in pieces])  # (P, K, 2, 2)
    b = np.stack([np.broadcast_to(pc[3], (k, 2, 2)) for pc in pieces])
    g0 = np.array([g[0] for g in grid])[:, None, None]  # (W, 1, 1)
    g1 = np.array([g[1] for g in grid])[:, None, None]
    overlap = (t0[None] < g1) & (t1[None] > g0)  # (W, P, K)
    none = ~overlap.any(axis=1)  # (W, K)
    if none.any():  # not reached (the pieces cover the horizon); stay sound: carry the last piece on
        overlap[:, -1] |= none
    zero_in = np.all(a[..., 0] <= 0.0, axis=-1) & np.all(a[..., 1] >= 0.0, axis=-1)  # (P, K)
    # g0 - t0 as an interval (the float difference may round), 0 for a piece starting later with 0 in its
    # velocity box (then (t - t0) a lies inside (t - g0) a: the box is convex and contains 0, so b itself holds
    # the piece from g0, much tighter than b - (t0 - g0) a); the box at g0 is then b + [g0 - t0] a, rounded outward.
    later = (g0 < t0[None]) & zero_in[None]  # (W, P, K)
    with np.errstate(over="ignore", under="ignore"):
        diff = g0 - t0[None]
        dt_lo = np.where(later, 0.0, np.nextafter(diff, _DOWN))[..., None]
        dt_hi = np.where(later, 0.0, np.nextafter(diff, _UP))[..., None]
    bounded = regions is not None and any(r is not None for r in regions)
    if one_piece and len(pieces) == 1 and not bounded:
        # One piece and no region: the hull below is the piece's own box and velocity, and its static
        # alternative is that box's hull over the window rounded outward, never smaller than the dynamic one
        # (each bound rounded past the plain float sum the comparison takes), so never used.
        one_a = np.broadcast_to(a[0][:, None], (k, len(grid), 2, 2)).copy()
        if np.ndim(pieces[0][0]) == 0 and not (later.any(axis=-1) & ~later.all(axis=-1)).any():
            # [dt_lo, dt_hi] one pair of floats per window: affine's arithmetic, its choice of velocity bound
            # by the sign of each end made once per window rather than per entry.
            a_lo, a_hi, b_lo, b_hi = a[0][..., 0], a[0][..., 1], b[0][..., 0], b[0][..., 1]
            one_b = np.empty((k, len(grid), 2, 2))
            with np.errstate(over="ignore", under="ignore"):
                for w in range(len(grid)):
                    dl, dh = float(dt_lo[w, 0, 0, 0]), float(dt_hi[w, 0, 0, 0])
                    lo = np.minimum(_mul_lo(a_lo if dl >= 0 else a_hi, dl), _mul_lo(a_lo if dh >= 0 else a_hi, dh))
                    hi = np.maximum(_mul_hi(a_hi if dl >= 0 else a_lo, dl), _mul_hi(a_hi if dh >= 0 else a_lo, dh))
                    one_b[:, w, :, 0] = _sum_lo(b_lo, lo)
                    one_b[:, w, :, 1] = _sum_hi(b_hi, hi)
            return one_a, one_b
        return one_a, np.moveaxis(affine(b[None], a[None], dt_lo, dt_hi)[:, 0], 1, 0)
    at_g0 = affine(b[None], a[None], dt_lo, dt_hi)  # (W, P, K, 2, 2)
    lo, hi = at_g0[..., 0], at_g0[..., 1]
    av_lo = np.broadcast_to(a[None, ..., 0], lo.shape)
    av_hi = np.broadcast_to(a[None, ..., 1], hi.shape)
    span = np.nextafter(g1 - g0, _UP)[..., None]  # the window's length rounded up: (W, 1, 1, 1)
    # Per piece, the part of the window it covers, from g0 (its end min(g1, t1) minus g0, rounded up; 0 at
    # least): a piece's own hull over the window needs only the times it holds the boat, the pieces after it
    # hold the rest (they cover the horizon). (W, P, K, 1)
    with np.errstate(over="ignore", under="ignore"):
        span_p = np.maximum(np.nextafter(np.minimum(g1, t1[None]) - g0, _UP), 0.0)[..., None]
    if bounded and regions is not None:
        unbounded = np.array([[-np.inf, np.inf], [-np.inf, np.inf]])
        # One region per piece, (2, 2) for every trajectory or (K, 2, 2) one each: (P, K, 2, 2).
        reg = np.stack([np.broadcast_to(unbounded if r is None else r, (k, 2, 2)) for r in regions])
        r_lo = reg[None, ..., 0]  # (1, P, K, 2)
        r_hi = reg[None, ..., 1]
        c_lo = np.maximum(lo, r_lo)
        c_hi = np.minimum(hi, r_hi)
        # The hull over the window of the clipped dynamic box.
        with np.errstate(over="ignore", under="ignore"):
            h_lo = _sum_lo(c_lo, np.minimum(0.0, _mul_lo(av_lo, span)))
            h_hi = _sum_hi(c_hi, np.maximum(0.0, _mul_hi(av_hi, span)))
        cut = np.any((h_lo < r_lo) | (h_hi > r_hi), axis=-1, keepdims=True)  # R ends the piece in the window
        empty = np.any(c_lo > c_hi, axis=-1)  # (W, P, K): not on the piece in this window
        valid = overlap & ~empty
        # Every piece of a trajectory absent from a window cannot happen (the last piece contains its
        # waypoint box); should rounding say so, keep the unclipped pieces (the sound hull of before).
        keep_all = ~valid.any(axis=1, keepdims=True)[..., None]  # (W, 1, K, 1)
        lo = np.where(keep_all, lo, np.where(cut, np.maximum(h_lo, r_lo), c_lo))
        hi = np.where(keep_all, hi, np.where(cut, np.minimum(h_hi, r_hi), c_hi))
        av_lo = np.where(keep_all | ~cut, av_lo, 0.0)
        av_hi = np.where(keep_all | ~cut, av_hi, 0.0)
        m = np.where(keep_all, overlap[..., None], valid[..., None])
    else:
        m = np.broadcast_to(overlap[..., None], (*lo.shape[:-1], 1))
    out_b = np.stack([np.where(m, lo, np.inf).min(axis=1), np.where(m, hi, -np.inf).max(axis=1)], axis=-1)
    a_lo = np.where(m, av_lo, np.inf).min(axis=1)
    a_hi = np.where(m, av_hi, -np.inf).max(axis=1)
    out_a = np.stack([a_lo, a_hi], axis=-1)  # (W, K, 2, 2)
    # The hull applies the velocity box of one piece to the position box of another: with several pieces
    # (a leg ending, the next one starting) that can spread the window far beyond any of them. The static
    # alternative, the hull over the pieces of each one's own hull over the window (velocity 0; the static
    # case above shows it holds the boat), is used when it is smaller.
    with np.errstate(over="ignore", under="ignore"):
        s_lo = np.where(m, _sum_lo(lo, np.minimum(0.0, _mul_lo(av_lo, span))), np.inf).min(axis=1)  # (W, K, 2)
        s_hi = np.where(m, _sum_hi(hi, np.maximum(0.0, _mul_hi(av_hi, span))), -np.inf).max(axis=1)
        # Each piece over its own times only (span_p): the pieces after it hold the rest of the window. The
        # static box is that hull's, widened evenly at both ends of each axis to keep the midpoint of the hull
        # over the whole window (what the nothing-proven fallback measures, docs/decisions.md §1.4).
        own_lo = np.where(m, _sum_lo(lo, np.minimum(0.0, _mul_lo(av_lo, span_p))), np.inf).min(axis=1)
        own_hi = np.where(m, _sum_hi(hi, np.maximum(0.0, _mul_hi(av_hi, span_p))), -np.inf).max(axis=1)
    span_k = span[:, 0]  # (W, 1, 1)
    d_lo = out_b[..., 0] + np.minimum(0.0, a_lo * span_k)
    d_hi = out_b[..., 1] + np.maximum(0.0, a_hi * span_k)
    static = ((s_hi - s_lo).sum(axis=-1) < (d_hi - d_lo).sum(axis=-1) - 1e-9)[..., None]  # (W, K, 1)
    whole = np.stack([s_lo, s_hi], axis=-1)
    own = _shrunk(whole, np.stack([own_lo, own_hi], axis=-1))
    out_b = np.where(static[..., None], own, out_b)
    out_a = np.where(static[..., None], 0.0, out_a)
    return np.moveaxis(out_a, 1, 0), np.moveaxis(out_b, 1, 0)


def leg_course(lat_deg: float, lon_deg: float, a: Waypoint, b: Waypoint) -> float:
    """``line_frame(m, a, b)[1]`` of a boat at (lat, lon) on the leg a -> b: its line's course phi (paper frame,
    radians). Kept for the last few thousand legs and positions (:func:`_leg_course`): a cycle asks it for a
    boat's line boxes and again for its escape candidates."""
    args = (lat_deg, lon_deg, a.lat_deg, a.lon_deg, b.lat_deg, b.lon_deg)
    if 0.0 in args:  # -0.0 == 0.0 for the cache, not for atan2: a zero is computed, not looked up
        return _leg_course.__wrapped__(*args)
    return _leg_course(*args)


@functools.lru_cache(maxsize=8192)
def _leg_course(  # noqa: PLR0917 - a position and a leg's two ends, hashable
    lat_deg: float, lon_deg: float, a_lat_deg: float, a_lon_deg: float, b_lat_deg: float, b_lon_deg: float
) -> float:
    m = latlon_deg_to_lonlat_rad(lat_deg, lon_deg)
    _, phi = line_frame(
        m, latlon_deg_to_lonlat_rad(a_lat_deg, a_lon_deg), latlon_deg_to_lonlat_rad(b_lat_deg, b_lon_deg)
    )
    return phi


def hold_velocity(g: Geometry, p: EngineParams) -> Array:
    """Velocity box of a boat holding (``hold``, ``done``: rudder hard over, sheet in) after it has stopped.

    ``hold_drift_from_wind`` and a known wind: the hull's downwind drift, at most ``drift_per_wind w (1 +
    speed_rel) + speed_abs_mps`` toward ``psi +- heading allowance`` (measured in ``common.sailboat``: the boat
    stops within 9 m, ``hold_coast_m``, and then drifts at exactly ``p0 w`` downwind; docs/decisions.md §1.1).
    Else ``drift_mps`` in every direction."""
    if not p.hold_drift_from_wind or g.psi is None:
        return square(map_speed(p.drift_mps, g))
    s = map_speed(sum_up(prod_up(g.drift_mps, sum_up(1.0, p.speed_rel)), p.speed_abs_mps), g)
    # (-0.0 == 0.0 for the cache: a zero is computed, not looked up.)
    hold = _hold_directions.__wrapped__ if 0.0 in (g.psi, g.heading_h) else _hold_directions
    cs_min, cs_max, sn_min, sn_max = hold(g.psi, g.heading_h)
    pad = prod_up(s, sum_up(g.eps, 1e-9))  # the map's rotation of directions, and rounding
    return np.array(
        [
            [min(0.0, cs_min * s) - pad, max(0.0, cs_max * s) + pad],
            [min(0.0, sn_min * s) - pad, max(0.0, sn_max * s) + pad],
        ]
    )


@functools.lru_cache(maxsize=4096)
def _hold_directions(psi: float, h: float) -> tuple[float, float, float, float]:
    """The extreme cosines and sines over the downwind arc ``psi +- h`` (its ends and the axis directions
    within it) of :func:`hold_velocity`: one wind and allowance for many boats of a cycle (kept)."""
    angles = [psi - h, psi + h] + [
        k * math.pi / 2 for k in range(-4, 5) if abs(math.remainder(k * math.pi / 2 - psi, 2 * math.pi)) <= h
    ]
    cs = [math.cos(x) for x in angles]
    sn = [math.sin(x) for x in angles]
    return min(cs), max(cs), min(sn), max(sn)


def time_grid(p: EngineParams) -> tuple[tuple[float, float], ...]:
    """The time windows of every proof: ``[0, turn_s]`` (turns, stops), then ``windows`` equal steps up to the
    horizon. Each window is one call of the proof (its own ``t_max``): a trajectory whose velocity box changes
    (a leg switch, the end of a turn) is exact per window instead of one loose box over the horizon."""
    h = p.horizon_s
    if p.windows == 1:
        return ((0.0, h),)  # Proposition 1 over the whole horizon: one box pair per trajectory
    points = {0.0, h}
    points.update(h * k / p.windows for k in range(1, p.windows))
    for turn in (p.turn_s, p.turn_from_rest_s):
        if 0.0 < turn < h:
            points.add(turn)
    pts = sorted(points)
    return tuple(itertools.pairwise(pts))


def floor_to_grid(t: float, grid: Sequence[tuple[float, float]]) -> float:
    best = 0.0
    for g0, _ in grid:
        if g0 <= t:
            best = g0
    return best


def gamma_eff(e_m: float, corridor_m: float) -> float:
    """The largest deviation of the paper's Step 4 course ``theta* = phi - (2 gamma/pi) atan(e/r)`` from phi
    while the cross-track error stays within ``max(|e|, r)``: ``(2 gamma/pi) atan(max(|e|, r)/r)`` (gamma/2
    inside the corridor: atan(1) = pi/4), plus a hair for rounding."""
    gamma = math.pi / 4
    return min(gamma, 2.0 * gamma / math.pi * math.atan(max(abs(e_m), corridor_m) / corridor_m)) + 1e-9


def line_traj(
    boat: FleetBoat,
    frame: LocalFrame,
    g: Geometry,
    p: EngineParams,
    grid: Sequence[tuple[float, float]],
    *,
    from_rest_s: float = 0.0,
) -> Traj:
    """The boat following its mission from the cycle time on (module docstring; docs/traffic.md §3.1).

    Piece 1, ``[0, T1]``: the current leg, :func:`common.ais.own_boxes` with the corridor model (along-track
    speed from the status' SOG, cross-track within the corridor, heading within ``gamma_eff`` of the line or,
    if the line is near the wind, on either close-hauled tack), dead-reckoned from the status time.
    ``T1`` is the earliest the boat can reach the leg's end at the box's top along-track speed, rounded down
    to a window boundary. From ``T1`` on, alternatives: the leg-1 box carried on, and every later leg j
    reachable at top speed, ``W_j +- (corridor + gps) + (t - T1) [a_j]`` with ``[a_j]`` the heading sector of
    leg j at speeds ``[0, v_max]`` (0 is in it, so ``(t - T_j) [a_j]`` lies in ``(t - T1) [a_j]`` for the
    unknown arrival time ``T_j >= T1``), and after the last waypoint the holding drift.
    Without a mission or a wind: every heading at up to v_max from the status position.

    ``from_rest_s > 0``: the boat is at rest (anchored) and resumes its line within ``from_rest_s`` after the
    cycle time (the verdict's delivery, then the turn from rest): until then it is anywhere within v_max of
    the status position (the turn of a leg switch, below, lasting the status age plus ``from_rest_s``), then
    it follows the model at any speed in ``[0, v_max]`` (its status' SOG says nothing of the speed it will
    make), from a cross-track error up to that reach farther off the line (docs/traffic.md §3.2).
    """
    st = boat.status
    mission = boat.mission
    horizon = p.horizon_s
    gps = sum_up(prod_up(p.gps_accuracy_m, g.k, SPHERE_SCALE_HI), 1e-6)
    v_max_map = map_speed(g.v_max, g)
    start_any = point_box(g.xy, sum_up(gps, prod_up(v_max_map, sum_up(g.dt_s, p.reaction_s))))
    holding = st.mode in ("hold", "done")
    if holding or mission is None or g.psi is None or st.leg_index + 1 >= len(mission.waypoints):
        a = hold_velocity(g, p) if holding and mission else square(v_max_map)
        b = shift(point_box(g.xy, gps), a, g.dt_lo_s, g.dt_s)
        return Traj(((0.0, horizon, a, b),), shift(b, a, 0.0, p.reaction_s))
    wps = [latlon_deg_to_lonlat_rad(w.lat_deg, w.lon_deg) for w in mission.waypoints]
    m_ll = latlon_deg_to_lonlat_rad(st.lat_deg, st.lon_deg)
    i = st.leg_index
    phi = leg_course(st.lat_deg, st.lon_deg, mission.waypoints[i], mission.waypoints[i + 1])
    corridor_m = mission.corridor_m
    # A boat that switched to this leg less than switch_turn_s before its status may still be turning onto
    # it for r more seconds (from_rest_s: a boat at rest, still at rest during the status age and then
    # turning), anywhere within v_max r: then it follows the model from there, so it is in
    # grow(b0, v_max r) + tau hull(a0, 0) for every tau >= 0 after the status (0 joins [a0]: the model's
    # (tau - r)[a0] lies in tau hull(a0, 0)).
    turning_s = max(0.0, step_up(p.switch_turn_s - math.nextafter(st.t - boat.leg_switch_t_s, -math.inf)))
    resting = from_rest_s > 0.0
    if resting:
        turning_s = max(turning_s, step_up(g.dt_s + from_rest_s))
    turn_left_m = prod_up(map_speed(g.v_max, g), turning_s) + (1e-6 if turning_s > 0.0 else 0.0)
    # From rest: speeds [0, v_max] (speed 0 with an absolute allowance of v_max), and the Step 4 course's
    # deviation bound for a cross-track error up to turn_left_m beyond the status' (where the turn may end).
    e_model = abs(st.cross_track_m) + turn_left_m if resting else st.cross_track_m
    # The boat's own boxes, once with the corridor model and once without it (every velocity, below).
    box_args: dict[str, Any] = {
        "m_xy_m": g.xy,
        "speed_mps": 0.0 if resting else st.sog_mps,
        "phi_rad": phi,
        "psi_rad": g.psi,
        "gamma_inf_rad": gamma_eff(e_model, corridor_m),
        "gps_accuracy_m": p.gps_accuracy_m,
        "speed_rel": 0.0 if resting else p.speed_rel,
        "speed_abs_mps": g.v_max if resting else p.speed_abs_mps,
        "max_speed_mps": g.v_max,
        "heading_allowance_rad": g.heading_h,
        "drift_mps": g.drift_mps,
        "velocity_distortion": g.eps,
        "length_scale": g.k,
    }
    a0, b0 = own_boxes(e_m=st.cross_track_m, corridor_m=corridor_m, **box_args)
    b0_status = b0
    if turning_s > 0.0:
        b0 = grow(b0, turn_left_m)
        a0 = a0.copy()
        a0[:, 0] = np.minimum(a0[:, 0], 0.0)
        a0[:, 1] = np.maximum(a0[:, 1], 0.0)
    b_now = shift(b0, a0, g.dt_lo_s, g.dt_s)
    # Along-track speeds of the box: the projection of [a0] on the line's direction.
    u = np.array([math.cos(phi), math.sin(phi)])
    w_hi = float(np.maximum(a0[:, 0] * u, a0[:, 1] * u).sum()) + 1e-9
    w_lo = float(np.minimum(a0[:, 0] * u, a0[:, 1] * u).sum()) - 1e-9
    ahead = max(0.0, float(remaining_m(m_ll, wps[i], wps[i + 1])))
    # The leg's end is not reached before this (seconds after the cycle); a turn may have moved it closer.
    t_end = max(0.0, ahead - g.v_max * turning_s) / w_hi - g.dt_s
    start = meet(shift(b_now, a0, 0.0, p.reaction_s), start_any) if t_end >= p.reaction_s else start_any
    # The strip of the current leg (leg_region): from where the boat is (minus any backward progress the
    # box allows) to the line through the leg's end, within the corridor (or |e| if outside it) across.
    scale = g.k * SPHERE_SCALE_HI
    e0 = st.cross_track_m
    # Turning (turn_left_m > 0): within turn_left_m of here during the turn, then within the corridor of
    # wherever the turn left it, so across within turn_left_m more; the backward bound then runs from a
    # point up to turn_left_m away (cross-track displacements widened by as much), plus the turn itself.
    tl = turn_left_m
    c_lo = (min(-corridor_m, e0) - e0) * scale - gps - tl
    c_hi = (max(corridor_m, e0) - e0) * scale + gps + tl
    # Every velocity of the boat (the set, not its box: no corridor model) for the backward bound.
    support_args = {k: v for k, v in box_args.items() if k not in {"m_xy_m", "gps_accuracy_m"}}
    support = functools.partial(own_support, **support_args)
    back_i = tl + min(
        -min(0.0, w_lo) * (g.dt_s + horizon),
        backward_m(support, phi, c_lo - gps - tl, c_hi + gps + tl, g.dt_s + horizon),
    )
    region_i = leg_region(
        g.xy,
        phi,
        s_lo_m=-back_i - gps,
        s_hi_m=ahead * scale + gps,
        c_lo_m=c_lo,
        c_hi_m=c_hi,
    )
    if t_end >= horizon:
        traj = Traj(((0.0, horizon, a0, b_now),), start, (region_i,))
    else:
        traj = _later_legs(frame, g, p, grid, wps, i, corridor_m, ahead, t_end, (a0, b_now, start, region_i))
    if resting and p.rest_turn_piece:
        # The turn ends turning_s after the status, so no later than turning_s - dt_lo_s after the cycle.
        turn_end = step_up(float(sub_up(turning_s, g.dt_lo_s)))
        b_cycle = point_box(g.xy, sum_up(gps, prod_up(v_max_map, g.dt_s)))
        b_turned = grow(b0_status, prod_up(v_max_map, sum_up(g.dt_s, turn_end)))
        caps = resume_caps(g, p, grid, phi, st.cross_track_m, corridor_m, turn_end) if p.resume_tight else None
        return _turn_then_leg(traj, b_cycle, v_max_map, turn_end, b_turned, caps, g.xy, phi)
    return traj


def _turn_then_leg(  # noqa: PLR0917 - the turn's boxes, then the leg's lateral bounds
    traj: Traj,
    b_cycle: Array,
    v_max_map: float,
    turn_end: float,
    b_turned: Array,
    caps: Sequence[tuple[float, float, float]] | None = None,
    xy: Array | None = None,
    phi: float = 0.0,
) -> Traj:
    """A boat resuming from rest (docs/traffic.md §3.2): the current leg's piece ``b_now + t hull(a0, 0)``
    (within ``v_max r`` of the status box and moving along the leg from the start: the turn's reach counted
    twice) split in two. During the turn, ``[0, turn_end]`` after the cycle, within ``v_max`` of where it
    was at the cycle (``b_cycle``: its status position grown by ``v_max`` times the status' age): ``b_cycle +
    t [-v_max, v_max]^2``; after it, the leg's model from where it is at ``turn_end``: ``b_turned + (t -
    turn_end) hull(a0, 0)`` (``b_turned``: the status box grown by ``v_max`` times the time from the status
    to ``turn_end``; the turn ended then or before, and from its end on the velocity is in ``[a0]``), the leg's
    strip as region. The later pieces are kept: a leg switch during the turn is inside the turn's reach.

    ``caps`` (:func:`resume_caps`, ``resume_tight``): the leg's piece is cut at each ``t_k`` of caps, and from
    ``t_k`` on its box is met with the strip ``xy + s u + c n`` (u along phi, n to its left) of the box's
    along-track extent and the lateral offsets ``c`` in ``[c_lo_k, c_hi_k]``, which hold the boat from ``t_k``
    to the horizon (the corridor model keeps the cross-track offset in ``b``, so each piece's box must hold
    every offset still to come; the caps only shrink with time, docs/decisions.md §1.4)."""
    (t0, t1, a0, _), *later = traj.pieces
    assert traj.regions is not None
    assert t0 == 0.0
    if turn_end >= t1:
        return traj
    legs: list[tuple[float, float, Array, Array]] = [(turn_end, t1, a0, b_turned)]
    if caps and xy is not None:
        starts = [tk for tk, _, _ in caps if turn_end <= tk < t1]
        if starts and starts[0] == turn_end:
            ends = [*starts[1:], t1]
            legs = []
            for (tk, c_lo, c_hi), tk1 in zip((c for c in caps if turn_end <= c[0] < t1), ends, strict=True):
                d_lo, d_hi = step_down(tk - turn_end), step_up(tk - turn_end)
                box = b_turned if tk == turn_end else shift(b_turned, a0, max(0.0, d_lo), max(0.0, d_hi))
                legs.append((tk, tk1, a0, _shrunk(box, meet(box, strip_box(xy, phi, box, c_lo, c_hi)))))
    pieces = [(0.0, turn_end, square(v_max_map), b_cycle), *legs, *later]
    regions = traj.regions
    return Traj(tuple(pieces), traj.start, (None, *([regions[0]] * len(legs)), *regions[1:]))


def _shrunk(box: Array, inner: Array) -> Array:
    """``box`` shrunk by the same amount at both ends of each axis, as far as it still holds ``inner`` (a box
    inside it): its midpoint stays where it was. Sound (it holds ``inner``, which holds the boat), and the
    nothing-proven fallback, which measures box midpoints (docs/traffic.md §3.11.g), sees the nominal path it
    saw before: the strip's own midpoint is the boat's status position, the box's lies toward the line, where
    a boat told to follow its line goes (measured: the strip's midpoint took a boat of
    tests/acceptance/test_fleet_astern.py across a vessel's track, docs/decisions.md §1.4)."""
    cut = np.maximum(0.0, np.minimum(inner[..., 0] - box[..., 0], box[..., 1] - inner[..., 1]))
    lo = box[..., 0] + cut
    hi = box[..., 1] - cut
    # Rounding: a shrunk end that passed the inner box's is put back on it (the inner box is sound).
    out: Array = np.stack([np.minimum(lo, inner[..., 0]), np.maximum(hi, inner[..., 1])], axis=-1)
    return out


def strip_box(xy: Array, phi: float, box: Array, c_lo_m: float, c_hi_m: float) -> Array:
    """The box of the strip ``xy + s u + c n`` (``u = (cos phi, sin phi)``, ``n = (-sin phi, cos phi)``, map
    metres) for ``c`` in ``[c_lo, c_hi]`` and ``s`` over the along-track extent of ``box`` (its corners' ``(p -
    xy) . u``), so that it holds every point of ``box`` whose offset across lies in the range. Grown by ``1 m
    + 0.2 %`` of the strip's size: the float rounding of the corners (a few ulp of coordinates within the
    frame's 5,000 km) and the map's rotation of a short segment of the leg (``eps``, 1e-3 within 10 km)."""
    x0, y0 = float(xy[0]), float(xy[1])
    cu, su = math.cos(phi), math.sin(phi)
    xs = (float(box[0, 0]) - x0, float(box[0, 1]) - x0)
    ys = (float(box[1, 0]) - y0, float(box[1, 1]) - y0)
    along = [x * cu + y * su for x in xs for y in ys]
    s_lo, s_hi = min(along), max(along)
    pts_x = [x0 + s * cu - c * su for s in (s_lo, s_hi) for c in (c_lo_m, c_hi_m)]
    pts_y = [y0 + s * su + c * cu for s in (s_lo, s_hi) for c in (c_lo_m, c_hi_m)]
    spare = 1.0 + 0.002 * (abs(s_lo) + abs(s_hi) + abs(c_lo_m) + abs(c_hi_m))
    return np.array(
        [
            [float(sub_down(min(pts_x), spare)), float(add_up(max(pts_x), spare))],
            [float(sub_down(min(pts_y), spare)), float(add_up(max(pts_y), spare))],
        ]
    )


def _offset(e_m: float, e0_m: float, scale_lo: float, scale_hi: float, direction: int) -> float:
    """``(e - e0) s`` in map metres for the worst scale ``s`` in ``[scale_lo, scale_hi]``: an upper bound
    (``direction`` +1) or a lower one (-1), rounded that way."""
    d = e_m - e0_m
    d = step_up(d) if direction > 0 else step_down(d)
    if direction > 0:
        return float(mul_out(d, scale_hi if d >= 0 else scale_lo, 1))
    return float(mul_out(d, scale_lo if d >= 0 else scale_hi, -1))


def resume_caps(  # noqa: PLR0917 - line_traj's state of a boat resuming from rest
    g: Geometry,
    p: EngineParams,
    grid: Sequence[tuple[float, float]],
    phi: float,
    e0_m: float,
    corridor_m: float,
    turn_end: float,
) -> list[tuple[float, float, float]]:
    """The lateral offsets (map metres across the line, left positive, from the status position ``g.xy``) that
    hold a boat resuming its line from rest, from ``turn_end`` on (``resume_tight``; docs/decisions.md §1.4):
    ``[(t_k, c_lo_k, c_hi_k)]`` for ``t_k = turn_end`` and every window start after it, each range holding the
    boat from ``t_k`` to the horizon.

    Derivation (the paper's controller, Section 2, Steps 1-4; cross-track ``e`` true metres, left positive,
    ``r`` the corridor):

    1. *The side of the line.* At the turn's end the boat is within ``R = v_max (dt + turn_end)`` of where it
       was (the turn's reach), and ``gps`` more of its status position, so its offset is within ``R' = R +
       sqrt(2) gps``. From then on Step 4's course ``theta* = phi - (2 gamma/pi) atan(e/r)`` heads it back to
       the line (the corridor model, :func:`common.ais.boxes.own_boxes`): ``e`` stays in ``[min(-r, e_T),
       max(r, e_T)]``. Offsets: ``[min(-(r + e0) s - gps, -R'), max((r - e0) s + gps, R')]``, not the corridor
       *plus* the reach (the box of before: the status box, corridor included, grown by R).
    2. *The turn's direction.* While ``e >= E`` (``E >= r``: the integrator is off, Step 4 uses ``e``; the
       controller reads ``e`` within ``gps``) the heading is within ``h`` (the heading allowance) of
       ``theta*``, so at least ``delta = (2 gamma/pi) atan((E - gps)/r) - h`` toward the line, and the speed
       through the water is at least ``v_lo = evade_min_speed_per_wind w`` (the evade model's premise on a
       course outside the no-go zone once the turn from rest is over, docs/traffic.md §3.3; only when every
       heading of ``phi +- (gamma + h)`` is ``zeta + no_go_margin`` off the wind: no tack). With the downwind
       drift (at most ``drift`` toward ``psi +- h``): ``de/dt <= -(v_lo sin delta - drift_away)``, so
       ``e(t) <= max(E, e_T - rate (t - T))`` for ``t >= T`` (``e`` cannot climb back over E: at E it falls);
       the same on the right side. Each ``E`` of ``r, 1.5 r, ..., 8 r`` gives a bound; the smallest is kept.

    Map metres: lengths times ``[SPHERE_SCALE_LO, k SPHERE_SCALE_HI]`` (each bound takes its worst), rates
    less the map's rotation ``eps v_max``; every step rounded toward the looser bound."""
    gps_m = p.gps_accuracy_m
    scale_hi = prod_up(g.k, SPHERE_SCALE_HI)
    scale_lo = SPHERE_SCALE_LO
    gps = prod_up(gps_m, scale_hi, math.sqrt(2.0) * (1.0 + 1e-15))
    v_max_map = map_speed(g.v_max, g)
    reach = sum_up(prod_up(v_max_map, sum_up(g.dt_s, turn_end)), gps)
    r = corridor_m
    hi_t = max(sum_up(_offset(r, e0_m, scale_lo, scale_hi, 1), gps), reach)
    lo_t = min(float(sub_down(_offset(-r, e0_m, scale_lo, scale_hi, -1), gps)), -reach)
    out = [(turn_end, lo_t, hi_t)]
    if not p.resume_approach or g.wind_mps is None or g.psi is None:
        return out  # step 1 alone: one piece (its velocity box carries the downwind drift of a stalled hull)
    starts = [turn_end, *(g0 for g0, _ in grid if g0 > turn_end)]
    rates = approach_rates(g, p, phi, r)
    for tk in starts[1:]:
        since = max(0.0, step_down(tk - turn_end))
        hi, lo = hi_t, lo_t
        for e_m, rate_left, rate_right in rates:
            if rate_left > 0.0:
                fall = float(mul_down(rate_left, since))
                hi = min(hi, max(_offset(e_m, e0_m, scale_lo, scale_hi, 1), float(sub_up(hi_t, fall))))
            if rate_right > 0.0:
                rise = float(mul_down(rate_right, since))
                lo = max(lo, min(_offset(-e_m, e0_m, scale_lo, scale_hi, -1), float(add_down(lo_t, rise))))
        out.append((tk, lo, hi))
    return out


def approach_rates(g: Geometry, p: EngineParams, phi: float, r: float) -> list[tuple[float, float, float]]:
    """Per threshold ``E`` (true metres), the map speed (m/s, rounded down) at which the boat's offset falls
    while beyond E on the left, and rises while beyond E on the right (:func:`resume_caps` step 2); 0 for a
    side whose headings may come near the wind (Steps 5-7 may then sail close-hauled: no speed floor)."""
    assert g.psi is not None
    assert g.wind_mps is not None
    gamma = math.pi / 4
    h = g.heading_h
    upwind = g.psi + math.pi
    limit = math.pi / 3 + math.radians(p.no_go_margin_deg)

    def clear(lo: float, hi: float) -> bool:
        # The heading arc phi + [lo, hi] and the no-go zone upwind +- limit do not overlap (their centres are
        # farther apart than the two half widths; 1e-9: rounding of the angles).
        mid, half = phi + 0.5 * (lo + hi), 0.5 * (hi - lo)
        return abs(math.remainder(mid - upwind, 2.0 * math.pi)) > half + limit + 1e-9

    v_lo = float(mul_down(p.evade_min_speed_per_wind, g.wind_mps))
    # The drift's component across the line, left positive: d sin(psi' - phi) for psi' in psi +- h.
    rel = g.psi - phi
    sins = [math.sin(rel - h), math.sin(rel + h)]
    if abs(math.remainder(rel - math.pi / 2, 2.0 * math.pi)) <= h:
        sins.append(1.0)
    if abs(math.remainder(rel + math.pi / 2, 2.0 * math.pi)) <= h:
        sins.append(-1.0)
    d = sum_up(g.drift_mps, 1e-12)
    drift_left = max(0.0, prod_up(d, max(sins) + 1e-12)) if max(sins) > 0 else 0.0
    drift_right = max(0.0, prod_up(d, -min(sins) + 1e-12)) if min(sins) < 0 else 0.0
    rotation = sum_up(prod_up(g.eps, map_speed(g.v_max, g)), 1e-9)
    out = []
    for k in range(2, 17):
        e_m = 0.5 * k * r
        toward = 2.0 * gamma / math.pi * math.atan((e_m - p.gps_accuracy_m) / r)  # Step 4's turn toward the line
        delta = toward - h - 1e-9
        if delta <= 0.0:
            continue
        push = float(mul_down(v_lo, max(0.0, math.sin(delta) - 1e-12)))
        # Left of the line (e >= E) the headings are phi - [toward, gamma] +- h; right of it, phi + the same.
        left = right = 0.0
        if clear(-gamma - h, -toward + h):
            left = float(sub_down(mul_down(sub_down(push, drift_left), SPHERE_SCALE_LO), rotation))
        if clear(toward - h, gamma + h):
            right = float(sub_down(mul_down(sub_down(push, drift_right), SPHERE_SCALE_LO), rotation))
        out.append((e_m, left, right))
    return out


def _later_legs(  # noqa: PLR0917 - the state of line_traj where the current leg ends within the horizon
    frame: LocalFrame,
    g: Geometry,
    p: EngineParams,
    grid: Sequence[tuple[float, float]],
    wps: Sequence[tuple[float, float]],
    i: int,
    corridor_m: float,
    ahead: float,
    t_end: float,
    leg: tuple[Array, Array, Array, Array],
) -> Traj:
    """:func:`line_traj` once the current leg ``i`` (its ``a0``, ``b_now``, ``start`` and region in ``leg``)
    may end within the horizon: the later legs reachable, then the holding drift at the last waypoint."""
    horizon = p.horizon_s
    a0, b_now, start, region_i = leg
    scale = g.k * SPHERE_SCALE_HI
    pieces: list[tuple[float, float, Array, Array]] = [(0.0, horizon, a0, b_now)]
    regions: list[Array | None] = [region_i]
    reach = g.v_max * (g.dt_s + horizon)
    corridor = sum_up(prod_up(sum_up(corridor_m, p.gps_accuracy_m), g.k, SPHERE_SCALE_HI), 1e-6)
    # At a leg switch (and on stopping at the last waypoint) the boat turns onto the new course: for up to
    # switch_turn_s its headings are those of neither leg. It stays within v_max switch_turn_s of the switch.
    turn_m = prod_up(g.v_max, p.switch_turn_s, g.k, SPHERE_SCALE_HI)
    gamma_next = gamma_eff(0.0, corridor_m)
    dist = ahead  # distance to waypoint j along the route
    arrive = t_end  # waypoint j is not reached before this (seconds after the cycle)
    j = i + 1
    while arrive < horizon:  # waypoint i + 1 is reachable (t_end < horizon); later ones while within reach
        t_j = floor_to_grid(max(0.0, arrive), grid)
        w_xy = frame.project_rad(wps[j])
        wb = point_box(w_xy, sum_up(corridor, turn_m))
        if j + 1 >= len(wps):
            pieces.append(
                (t_j, horizon, hold_velocity(g, p), grow(wb, p.hold_coast_m) if p.hold_drift_from_wind else wb)
            )
            regions.append(None)
            break
        _, phi_j = line_frame(wps[j], wps[j], wps[j + 1])
        # Speeds [0, v_max]: own_boxes with speed 0 and an absolute allowance of v_max.
        leg_args: dict[str, Any] = {
            "speed_mps": 0.0,
            "phi_rad": phi_j,
            "psi_rad": g.psi,
            "gamma_inf_rad": gamma_next,
            "speed_rel": 0.0,
            "speed_abs_mps": g.v_max,
            "heading_allowance_rad": g.heading_h,
            "drift_mps": g.drift_mps,
            "velocity_distortion": g.eps,
            "length_scale": g.k,
        }
        aj, _ = own_boxes(m_xy_m=w_xy, gps_accuracy_m=p.gps_accuracy_m, **leg_args)
        support_j = functools.partial(own_support, **leg_args)
        leg_m = distance_m(wps[j], wps[j + 1])
        u_j = np.array([math.cos(phi_j), math.sin(phi_j)])
        wj_lo = float(np.minimum(aj[:, 0] * u_j, aj[:, 1] * u_j).sum()) - 1e-9
        # Leg j starts within `corridor` (Euclidean) of W_j, turns within `turn_m` of there, and then stays in
        # its corridor (or within `span` of the line, where the turn left it) until the line through W_j+1.
        # After the turn the velocity is in leg j's set: from a point within `span` of W_j, the Lagrangian
        # bound with cross-track displacements within +-2 span (the strip; docs/traffic.md §3.1).
        span = corridor + turn_m
        regions.append(
            leg_region(
                w_xy,
                phi_j,
                s_lo_m=-min(
                    -min(0.0, wj_lo) * (horizon - max(0.0, arrive)),
                    backward_m(support_j, phi_j, -2.0 * span, 2.0 * span, horizon - max(0.0, arrive)),
                )
                - span,
                s_hi_m=leg_m * scale + corridor,
                c_lo_m=-span,
                c_hi_m=span,
            )
        )
        pieces.append((t_j, horizon, aj, wb))
        # The next waypoint cannot be reached before: the path from within `corridor` of W_j to within
        # `corridor` of W_j+1 is at least leg - 2 corridor long (sphere metres), covered at no more than the
        # box's top speed (map speeds over-state sphere speeds by at most 1 + eps; 1 % and 20 m spare).
        top = float(math.hypot(np.abs(aj[0]).max(), np.abs(aj[1]).max())) * (1.0 + g.eps) + 1e-9
        arrive += max(0.0, 0.99 * leg_m - 2.0 * corridor - 20.0) / top
        dist += leg_m
        j += 1
        if dist > reach:
            break
    return Traj(tuple(pieces), start, tuple(regions))


def line_trajs(  # noqa: PLR0917 - line_traj's arguments, one entry per boat
    boats: Sequence[FleetBoat],
    frame: LocalFrame,
    geos: Sequence[Geometry],
    p: EngineParams,
    grid: Sequence[tuple[float, float]],
    from_rest_s: Sequence[float] | None = None,
) -> list[Traj]:
    """:func:`line_traj` of many boats: the boats on a leg with a known wind (the cycle's bulk) in one pass of
    array arithmetic over the boats, every operation the one :func:`line_traj` does for one boat, in the same
    order (so the boxes are the same floats: tests/unit/test_line_batch.py). Boats holding, without a mission
    or a wind take :func:`line_traj` itself, and so do the later legs of a boat that may reach the end of its
    leg within the horizon, unless that end is the last waypoint (then the holding piece is batched too).
    ``from_rest_s``: per boat the argument of :func:`line_traj` (boats resuming from rest are batched with
    those of the same top speed: its speed allowance is one number per pass)."""
    out: list[Traj | None] = [None] * len(boats)
    rests = [0.0] * len(boats) if from_rest_s is None else list(from_rest_s)
    batches: dict[tuple[float, float, float | None], list[int]] = {}
    for r, (boat, g) in enumerate(zip(boats, geos, strict=True)):
        st, mission = boat.status, boat.mission
        if (
            st.mode in ("hold", "done")
            or mission is None
            or g.psi is None
            or st.leg_index + 1 >= len(mission.waypoints)
        ):
            out[r] = line_traj(boat, frame, g, p, grid, from_rest_s=rests[r])
        else:
            key = (mission.corridor_m, g.heading_h, g.v_max if rests[r] > 0.0 else None)
            batches.setdefault(key, []).append(r)
    for (corridor_m, heading_h, resting), rows in batches.items():
        trajs = _line_batch(
            [boats[r] for r in rows],
            frame,
            [geos[r] for r in rows],
            p,
            grid,
            corridor_m,
            heading_h,
            [rests[r] for r in rows] if resting is not None else None,
        )
        for r, tr in zip(rows, trajs, strict=True):
            out[r] = tr
    return [tr for tr in out if tr is not None]


def _line_batch(  # noqa: PLR0917 - line_traj's steps, each over every boat of the batch
    boats: Sequence[FleetBoat],
    frame: LocalFrame,
    geos: Sequence[Geometry],
    p: EngineParams,
    grid: Sequence[tuple[float, float]],
    corridor_m: float,
    heading_h: float,
    from_rest_s: Sequence[float] | None = None,
) -> list[Traj]:
    """:func:`line_traj` of boats on a leg with a known wind, one corridor and heading allowance (same steps);
    ``from_rest_s`` (each > 0, the boats of one top speed) or None for boats under way."""
    horizon = p.horizon_s
    resting = from_rest_s is not None
    n = len(boats)
    sts = [b.status for b in boats]
    gps = [sum_up(prod_up(p.gps_accuracy_m, g.k, SPHERE_SCALE_HI), 1e-6) for g in geos]
    v_max_map = [map_speed(g.v_max, g) for g in geos]
    xy = np.array([g.xy for g in geos], dtype=np.float64).reshape(n, 2)
    start_any = _point_boxes(
        xy, [sum_up(q, prod_up(v, sum_up(g.dt_s, p.reaction_s))) for q, v, g in zip(gps, v_max_map, geos, strict=True)]
    )
    wps = [[latlon_deg_to_lonlat_rad(w.lat_deg, w.lon_deg) for w in b.mission.waypoints] for b in boats if b.mission]
    m_ll = [latlon_deg_to_lonlat_rad(st.lat_deg, st.lon_deg) for st in sts]
    legs = [st.leg_index for st in sts]
    phi = [
        leg_course(st.lat_deg, st.lon_deg, b.mission.waypoints[i], b.mission.waypoints[i + 1])
        for st, b, i in zip(sts, boats, legs, strict=True)
        if b.mission
    ]
    col = np.array
    turning_s = [
        max(0.0, step_up(p.switch_turn_s - math.nextafter(st.t - b.leg_switch_t_s, -math.inf)))
        for st, b in zip(sts, boats, strict=True)
    ]
    if from_rest_s is not None:
        turning_s = [max(ts, step_up(g.dt_s + fr)) for ts, g, fr in zip(turning_s, geos, from_rest_s, strict=True)]
    turn_left_m = [
        prod_up(map_speed(g.v_max, g), ts) + (1e-6 if ts > 0.0 else 0.0) for g, ts in zip(geos, turning_s, strict=True)
    ]
    e_model = (
        [abs(st.cross_track_m) + tl for st, tl in zip(sts, turn_left_m, strict=True)]
        if resting
        else [st.cross_track_m for st in sts]
    )
    box_args: dict[str, Any] = {
        "speed_mps": col([0.0 if resting else st.sog_mps for st in sts]),
        "phi_rad": col(phi),
        "psi_rad": col([g.psi for g in geos]),
        "gamma_inf_rad": col([gamma_eff(e, corridor_m) for e in e_model]),
        "speed_rel": 0.0 if resting else p.speed_rel,
        "speed_abs_mps": geos[0].v_max if resting else p.speed_abs_mps,
        "max_speed_mps": col([g.v_max for g in geos]),
        "heading_allowance_rad": heading_h,
        "drift_mps": col([g.drift_mps for g in geos]),
        "velocity_distortion": col([g.eps for g in geos]),
        "length_scale": col([g.k for g in geos]),
    }
    a0, b0 = own_boxes(
        m_xy_m=xy,
        gps_accuracy_m=p.gps_accuracy_m,
        e_m=col([st.cross_track_m for st in sts]),
        corridor_m=corridor_m,
        **box_args,
    )
    b0_status = b0
    turning = np.array([ts > 0.0 for ts in turning_s])
    if turning.any():
        tb = turning[:, None, None]
        b0 = np.where(tb, grow(b0, np.array(turn_left_m)), b0)
        a0 = np.where(tb, np.stack([np.minimum(a0[..., 0], 0.0), np.maximum(a0[..., 1], 0.0)], axis=-1), a0)
    b_now = affine(b0, a0, col([g.dt_lo_s for g in geos])[:, None], col([g.dt_s for g in geos])[:, None])
    u = np.array([[math.cos(f), math.sin(f)] for f in phi]).reshape(n, 2)
    w_hi = (np.maximum(a0[..., 0] * u, a0[..., 1] * u).sum(axis=-1) + 1e-9).tolist()
    w_lo = (np.minimum(a0[..., 0] * u, a0[..., 1] * u).sum(axis=-1) - 1e-9).tolist()
    ahead = [max(0.0, float(remaining_m(m, w[i], w[i + 1]))) for m, w, i in zip(m_ll, wps, legs, strict=True)]
    t_end = [
        max(0.0, a - g.v_max * ts) / wh - g.dt_s for a, g, ts, wh in zip(ahead, geos, turning_s, w_hi, strict=True)
    ]
    soon = np.array([te >= p.reaction_s for te in t_end])[:, None, None]
    start = np.where(soon, meet(affine(b_now, a0, 0.0, p.reaction_s), start_any), start_any)
    scale = [g.k * SPHERE_SCALE_HI for g in geos]
    e0 = [st.cross_track_m for st in sts]
    c_lo = [(min(-corridor_m, e) - e) * sc - q - tl for e, sc, q, tl in zip(e0, scale, gps, turn_left_m, strict=True)]
    c_hi = [(max(corridor_m, e) - e) * sc + q + tl for e, sc, q, tl in zip(e0, scale, gps, turn_left_m, strict=True)]
    span = [g.dt_s + horizon for g in geos]
    support = own_support(
        col(phi)[:, None] + _BACK_ANGLES, phi_rad=col(phi), **{k: v for k, v in box_args.items() if k != "phi_rad"}
    )
    back = _backward_from(
        support,
        col([lo - q - tl for lo, q, tl in zip(c_lo, gps, turn_left_m, strict=True)]),
        col([hi + q + tl for hi, q, tl in zip(c_hi, gps, turn_left_m, strict=True)]),
        col(span),
    ).tolist()
    back_i = [tl + min(-min(0.0, wl) * sp, bk) for tl, wl, sp, bk in zip(turn_left_m, w_lo, span, back, strict=True)]
    region = _leg_regions(
        xy,
        phi,
        [-bi - q for bi, q in zip(back_i, gps, strict=True)],
        [a * sc + q for a, sc, q in zip(ahead, scale, gps, strict=True)],
        c_lo,
        c_hi,
    )
    # The boats whose leg's end, reachable within the horizon, is the last waypoint: the holding drift there.
    last = [r for r in range(n) if t_end[r] < horizon and legs[r] + 2 >= len(wps[r])]
    end_box: dict[int, Array] = {}
    if last:
        end_xy = frame.project_rad(np.array([wps[r][legs[r] + 1] for r in last]).reshape(len(last), 2))
        radii = []
        for r in last:
            g = geos[r]
            corridor = sum_up(prod_up(sum_up(corridor_m, p.gps_accuracy_m), g.k, SPHERE_SCALE_HI), 1e-6)
            radii.append(sum_up(corridor, prod_up(g.v_max, p.switch_turn_s, g.k, SPHERE_SCALE_HI)))
        ends = _point_boxes(end_xy, radii)
        # The holding piece's box (grow is elementwise: the floats of one call per boat).
        end_box = dict(zip(last, grow(ends, p.hold_coast_m) if p.hold_drift_from_wind else ends, strict=True))
    out: list[Traj] = []
    for r in range(n):
        leg = (a0[r], b_now[r], start[r], region[r])
        if t_end[r] >= horizon:
            out.append(Traj(((0.0, horizon, a0[r], b_now[r]),), start[r], (region[r],)))
        elif r in end_box:
            t_j = floor_to_grid(max(0.0, t_end[r]), grid)
            hold = (t_j, horizon, hold_velocity(geos[r], p), end_box[r])
            out.append(Traj(((0.0, horizon, a0[r], b_now[r]), hold), start[r], (region[r], None)))
        else:
            out.append(_later_legs(frame, geos[r], p, grid, wps[r], legs[r], corridor_m, ahead[r], t_end[r], leg))
    if resting and p.rest_turn_piece:
        # line_traj's turn from rest, boat by boat (a few box operations each).
        for r, g in enumerate(geos):
            turn_end = step_up(float(sub_up(turning_s[r], g.dt_lo_s)))
            b_cycle = point_box(g.xy, sum_up(gps[r], prod_up(v_max_map[r], g.dt_s)))
            b_turned = grow(b0_status[r], prod_up(v_max_map[r], sum_up(g.dt_s, turn_end)))
            caps = resume_caps(g, p, grid, phi[r], e0[r], corridor_m, turn_end) if p.resume_tight else None
            out[r] = _turn_then_leg(out[r], b_cycle, v_max_map[r], turn_end, b_turned, caps, g.xy, phi[r])
    return out


def _point_boxes(xy: Array, r: Sequence[float]) -> Array:
    """:func:`point_box` of many points (N, 2), each with its own radius: (N, 2, 2)."""
    return grow(np.stack([xy, xy], axis=-1), np.array(r, dtype=np.float64))


def _leg_regions(  # noqa: PLR0917 - leg_region's arguments, one entry per boat
    origin_xy: Array,
    phi_rad: Sequence[float],
    s_lo_m: Sequence[float],
    s_hi_m: Sequence[float],
    c_lo_m: Sequence[float],
    c_hi_m: Sequence[float],
) -> Array:
    """:func:`leg_region` of many strips (the same arithmetic): (N, 2, 2)."""
    n = len(phi_rad)
    u = np.array([[math.cos(f), math.sin(f)] for f in phi_rad]).reshape(n, 1, 2)
    nv = np.array([[-math.sin(f), math.cos(f)] for f in phi_rad]).reshape(n, 1, 2)
    s = np.array([[a, a, b, b] for a, b in zip(s_lo_m, s_hi_m, strict=True)]).reshape(n, 4, 1)
    c = np.array([[a, b, a, b] for a, b in zip(c_lo_m, c_hi_m, strict=True)]).reshape(n, 4, 1)
    corners = origin_xy[:, None, :] + s * u + c * nv  # (N, 4, 2), in leg_region's order
    spare = np.array(
        [
            10.0 + 0.01 * (abs(a) + abs(b) + abs(c_) + abs(d))
            for a, b, c_, d in zip(s_lo_m, s_hi_m, c_lo_m, c_hi_m, strict=True)
        ]
    ).reshape(n, 1)
    out: Array = np.stack([sub_down(corners.min(axis=1), spare), add_up(corners.max(axis=1), spare)], axis=-1)
    return out


_BACK_ANGLES = np.radians(np.arange(-85.0, 85.5, 1.0))


def _backward_from(support: Array, d_lo_m: Array, d_hi_m: Array, time_s: Array) -> Array:
    """:func:`backward_m` of many boats from their supports on ``phi + _BACK_ANGLES`` (N, D): (N,)."""
    low = support / np.cos(_BACK_ANGLES)
    lam = np.tan(_BACK_ANGLES)
    t = np.maximum(0.0, time_s)[:, None]
    bounds = t * np.maximum(0.0, -low) + np.maximum(lam * d_hi_m[:, None], lam * d_lo_m[:, None])
    out: Array = bounds.min(axis=1)
    return out


def backward_m(support: Callable[[Array], Array], phi_rad: float, d_lo_m: float, d_hi_m: float, time_s: float) -> float:
    """How far back along a leg the boat can get within ``time_s``, given ``support(b)``, the minimum of
    ``v . (cos b, sin b)`` over every velocity it may have (map m/s; :func:`common.ais.boxes.own_support`), and
    that its cross-track displacement stays in ``[d_lo, d_hi]`` (the corridor, ``d_lo <= 0 <= d_hi``; map
    metres).

    Derivation (Lagrangian bound): for any lambda, ``v.u + lambda v.n >= m(lambda)`` for every v of the set,
    with ``m(lambda) = |w| support(angle of w)``, ``w = u + lambda n``. Integrating over the time on the leg,
    ``s = int v.u >= T m(lambda) - lambda int v.n >= -T max(0, -m(lambda)) - max(lambda d_hi, lambda d_lo)``.
    ``lambda = 0`` is the plain bound ``T min(0, w_lo)``; a lambda that tilts the half-plane toward the
    corridor's side of the backward headings trades the time term for a corridor term: a boat whose headings
    span less than 180 degrees (a beat: both tacks and the turn between them) cannot sail backwards for long
    inside its corridor, whatever the tacks; what is left is the downwind drift of a stalled hull. The best
    lambda over a grid of directions (1 degree) is returned."""
    one = np.array([float(d_lo_m)]), np.array([float(d_hi_m)]), np.array([float(time_s)])
    return float(_backward_from(np.asarray(support(phi_rad + _BACK_ANGLES))[None], *one)[0])


def leg_region(
    origin_xy: Array, phi_rad: float, *, s_lo_m: float, s_hi_m: float, c_lo_m: float, c_hi_m: float
) -> Array:
    """The box of the strip ``origin + s u + c n`` (``u`` along phi, ``n`` to its left, map metres) for
    ``s`` in ``[s_lo, s_hi]`` and ``c`` in ``[c_lo, c_hi]``: the bounding box of its four corners, grown by
    ``10 m + 1 %`` of the strip's size for what the flat frame does to a great-circle leg (its direction in
    the map differs from phi at the boat by the velocity distortion, 1e-3 within 10 km; its length by
    ``k - 1``), for the GPS jitter at the leg switch and for one control step past the end line."""
    # The spare (10 m at least) also covers the rounding of the corners (a few ulp of coordinates within the
    # frame's 5,000 km); the widening itself rounds outward (_leg_regions, the same arithmetic for many strips).
    region: Array = _leg_regions(np.asarray(origin_xy)[None], [phi_rad], [s_lo_m], [s_hi_m], [c_lo_m], [c_hi_m])[0]
    return region


def anchor_traj(line: Traj, g: Geometry, p: EngineParams, anchored: bool) -> Traj:
    """The virtual anchor: started where the boat is within ``reaction_s``, then within ``anchor_radius_m``
    of that point (the turn into the pattern included) for the whole horizon. A boat already anchored is
    within the radius of an unknown anchor point near it: twice the radius."""
    radius = (2.0 if anchored else 1.0) * p.anchor_radius_m
    b = grow(line.start, prod_up(radius, g.k, SPHERE_SCALE_HI))
    return Traj(((0.0, p.horizon_s, square(TINY_MPS), b),), b)


def evade_turn_s(p: EngineParams, wind_mps: float, sog_mps: float, v_lo_mps: float) -> float:
    """The longest turn onto an evade course (docs/traffic.md §3.3, docs/decisions.md §1.8): ``turn_s`` under
    way (``turn_from_rest_s`` for a boat slower than the floor ``v_lo_mps``) plus ``turn_wind_m / w``, at most
    the horizon (a longer turn is a looser box: the sum and quotient round up). In light wind the boat is slow
    and a tack through the wind slow too, so the turn takes longer while it costs little distance."""
    base = p.turn_s if sog_mps >= v_lo_mps else p.turn_from_rest_s
    if p.turn_wind_m == 0.0:
        return min(base, p.horizon_s)
    if not wind_mps > 0.0:
        return p.horizon_s
    extra = float(np.nextafter(p.turn_wind_m / wind_mps, math.inf))
    return min(sum_up(base, extra), p.horizon_s)


def evade_trajs(courses_rad: Array, line: Traj, g: Geometry, p: EngineParams, wind_mps: float) -> list[Traj]:
    """Trajectories of evade courses (K,): a turn of at most :func:`evade_turn_s` at up to v_max, then the
    course.

    Piece 1, ``[0, T]`` (T = :func:`evade_turn_s`): anywhere within ``v_max t`` of where the turn starts (the ``start``
    box of the line). Piece 2, ``[T, horizon]``: ``start + B(v_max T) + (t - T) [a_c]``, with ``[a_c]`` the
    sector of the course (+- heading allowance) at speeds through the water between
    ``evade_min_speed_per_wind`` times the wind and v_max (on a course outside the no-go zone a sailing boat
    keeps some speed; docs/traffic.md §3.3), plus the downwind drift of the hull.
    """
    v_hi = g.v_max
    v_lo = min(p.evade_min_speed_per_wind * wind_mps, v_hi)
    k = courses_rad.size
    # A boat slower than the evade speed (anchored, stalled) needs longer to get going on the new course.
    turn = evade_turn_s(p, wind_mps, g.sog_mps, v_lo)
    # After the turn the course is known: its polar top speed (docs/decisions.md §1.7), v_max during the turn.
    v_course = [course_top_speed(g, p, float(c) - g.heading_h, 2.0 * g.heading_h) for c in courses_rad]
    a = sector_box(
        np.array([float(mul_down(min(v_lo, v), SPHERE_SCALE_LO)) for v in v_course], dtype=np.float64),
        np.array([prod_up(v, SPHERE_SCALE_HI) for v in v_course], dtype=np.float64),
        courses_rad - g.heading_h,
        np.full(k, 2.0 * g.heading_h),
    )
    if g.psi is not None and g.drift_mps > 0:
        # The hull drifts downwind by up to drift_mps on top of its speed through the water.
        dx, dy = g.drift_mps * math.cos(g.psi) * SPHERE_SCALE_HI, g.drift_mps * math.sin(g.psi) * SPHERE_SCALE_HI
        # (The 1e-12 below covers the rounding of cos, sin and these products: |error| < 1e-15 drift.)
        a[:, 0, 0] = add_down(a[:, 0, 0], min(0.0, dx))
        a[:, 0, 1] = add_up(a[:, 0, 1], max(0.0, dx))
        a[:, 1, 0] = add_down(a[:, 1, 0], min(0.0, dy))
        a[:, 1, 1] = add_up(a[:, 1, 1], max(0.0, dy))
    a = grow(a, np.array([sum_up(prod_up(g.eps, v, SPHERE_SCALE_HI), 1e-12) for v in v_course]))
    v_map = map_speed(v_hi, g)
    a_turn = square(v_map)
    b_turned = grow(line.start, prod_up(v_map, turn))
    out = []
    for j in range(k):
        pieces: list[tuple[float, float, Array, Array]] = []
        if turn > 0:
            pieces.append((0.0, turn, a_turn, line.start))
        if turn < p.horizon_s:
            pieces.append((turn, p.horizon_s, a[j], b_turned))
        out.append(Traj(tuple(pieces), line.start))
    return out


def evade_windows_many(  # noqa: PLR0917 - evade_trajs' arguments, one entry per boat, and the grid
    courses_rad: Sequence[Array],
    lines: Sequence[Traj],
    geos: Sequence[Geometry],
    p: EngineParams,
    winds_mps: Sequence[float],
    grid: Sequence[tuple[float, float]],
) -> tuple[Array, Array]:
    """The windows (:meth:`Traj.windows`) of :func:`evade_trajs` of many boats (their courses, lines,
    geometries, winds), one row per course in order, (K, W, 2, 2): the same arithmetic, the velocity boxes of
    every course of every boat in one pass and the windows of every course with the same turn in one
    :func:`windows_batch` call (tests/unit/test_line_batch.py)."""
    sizes = [c.size for c in courses_rad]
    total = sum(sizes)
    out_a = np.empty((total, len(grid), 2, 2))
    out_b = np.empty((total, len(grid), 2, 2))
    if not total:
        return out_a, out_b
    per = []  # per boat: v_lo, v_hi, turn, drift (dx, dy) or None
    for g, wind in zip(geos, winds_mps, strict=True):
        v_hi = g.v_max
        v_lo = min(p.evade_min_speed_per_wind * wind, v_hi)
        turn = evade_turn_s(p, wind, g.sog_mps, v_lo)
        drift = None
        if g.psi is not None and g.drift_mps > 0:
            drift = (
                g.drift_mps * math.cos(g.psi) * SPHERE_SCALE_HI,
                g.drift_mps * math.sin(g.psi) * SPHERE_SCALE_HI,
            )
        per.append((v_lo, v_hi, turn, drift))

    def rep(values: Sequence[float]) -> Array:
        return np.repeat(np.array(values, dtype=np.float64), sizes)

    course = np.concatenate(list(courses_rad))
    # Per course: its polar top speed once turned (evade_trajs: docs/decisions.md §1.7) and the floor below it.
    rows = [(g, float(c)) for g, cs in zip(geos, courses_rad, strict=True) for c in cs]
    v_course = np.array([course_top_speed(g, p, c - g.heading_h, 2.0 * g.heading_h) for g, c in rows])
    eps_grow = np.array(
        [sum_up(prod_up(g.eps, float(v), SPHERE_SCALE_HI), 1e-12) for (g, _), v in zip(rows, v_course, strict=True)]
    )
    heading_h = rep([g.heading_h for g in geos])
    # mul_down elementwise on every course's v_lo at once (the floats of one call per course).
    v_lo_map = mul_down(np.minimum(rep([v[0] for v in per]), v_course), SPHERE_SCALE_LO)
    v_hi_map = np.array([prod_up(float(v), SPHERE_SCALE_HI) for v in v_course], dtype=np.float64)
    a = sector_box(v_lo_map, v_hi_map, course - heading_h, 2.0 * heading_h)
    drifting = rep([v[3] is not None for v in per]).astype(bool)
    if drifting.any():
        dx = rep([v[3][0] if v[3] is not None else 0.0 for v in per])
        dy = rep([v[3][1] if v[3] is not None else 0.0 for v in per])
        for axis, d in ((0, dx), (1, dy)):
            a[:, axis, 0] = np.where(drifting, add_down(a[:, axis, 0], np.minimum(0.0, d)), a[:, axis, 0])
            a[:, axis, 1] = np.where(drifting, add_up(a[:, axis, 1], np.maximum(0.0, d)), a[:, axis, 1])
    a = grow(a, eps_grow)
    # Per course: its boat's turn box, start box and box once turned (evade_trajs' pieces; square is exact,
    # grow elementwise with one radius per boat: the floats of one call per boat).
    v_map = [map_speed(v[1], g) for v, g in zip(per, geos, strict=True)]
    w = np.array(v_map, dtype=np.float64)[:, None]
    boat_turn = np.empty((len(per), 2, 2))
    boat_turn[..., 0] = -w
    boat_turn[..., 1] = w
    a_turn = np.repeat(boat_turn, sizes, axis=0)
    starts = np.stack([line.start for line in lines])
    start = np.repeat(starts, sizes, axis=0)
    radius = np.array([prod_up(vm, v[2]) for vm, v in zip(v_map, per, strict=True)], dtype=np.float64)
    turned = np.repeat(grow(starts, radius), sizes, axis=0)
    turns = rep([v[2] for v in per])
    for turn in sorted(set(turns.tolist())):
        idx = np.flatnonzero(turns == turn)
        pieces: list[tuple[float, float, Array, Array]] = []
        if turn > 0:
            pieces.append((0.0, turn, a_turn[idx], start[idx]))
        if turn < p.horizon_s:
            pieces.append((turn, p.horizon_s, a[idx], turned[idx]))
        if idx.size == total:
            return windows_batch(pieces, grid)  # one turn for every course
        out_a[idx], out_b[idx] = windows_batch(pieces, grid)
    return out_a, out_b


def may_anchor(a: Array, b: Array, radius_m: float | Array) -> tuple[Array, Array]:
    """Windows of a boat that follows ``(a, b)`` (per window, from :meth:`Traj.windows`) but may drop its
    virtual anchor at any time: ``b`` is replaced by the hull of every window start so far (where an anchored
    boat may have stopped) grown by the radius, and 0 joins each velocity box (derivation in docs/traffic.md
    §3.4: a boat anchored at ``t_a`` in window v is in ``b_v + (t_a - g0_v) a_v``, inside that hull).

    Shapes (W, 2, 2), or (N, W, 2, 2) for N boats with a radius each (N,)."""
    out_a = a.copy()
    out_a[..., 0] = np.minimum(out_a[..., 0], 0.0)
    out_a[..., 1] = np.maximum(out_a[..., 1], 0.0)
    cum = np.stack([np.minimum.accumulate(b[..., 0], axis=-2), np.maximum.accumulate(b[..., 1], axis=-2)], axis=-1)
    r = np.asarray(radius_m, dtype=np.float64)
    return out_a, grow(cum, r[:, None] if r.ndim else r)


def candidate_courses_many(phi_rad: Array, psi_rad: Array, p: EngineParams) -> list[Array]:
    """:func:`candidate_courses` of many boats (their line courses and winds, (N,) each), element for element
    the same floats in the same order (tests/unit/test_line_batch.py): the candidates of every boat as one
    (N, M) array, wrapped by :func:`wrap_pi_array_unchecked` (the floats of the scalar wrap), sorted stably by
    the same key, the same no-go and line filters. The scalar function's greedy de-duplication (a course is
    dropped when one already kept lies within 1e-6) is taken as "dropped when any earlier valid course lies
    within 1e-6" and checked: the greedy result is the one set that keeps exactly the valid courses with no
    earlier kept one within 1e-6 (each keep depends on earlier ones only), so a set passing that check is it;
    a boat whose set fails (a chain of near-equal courses) gets the scalar function."""
    phi = np.asarray(phi_rad, dtype=np.float64).reshape(-1, 1)
    psi = np.asarray(psi_rad, dtype=np.float64).reshape(-1, 1)
    n_boats = phi.shape[0]
    if not n_boats:
        return []
    zeta = math.pi / 3
    limit = zeta + math.radians(p.no_go_margin_deg)
    upwind = psi + math.pi
    step_rad = math.radians(p.evade_step_deg)
    n = math.floor(math.pi / step_rad)
    js = np.arange(1, n + 1, dtype=np.float64) * step_rad
    cands = np.empty((n_boats, 2 + 2 * n))
    cands[:, :1] = upwind + limit
    cands[:, 1:2] = upwind - limit
    cands[:, 2::2] = phi + js
    cands[:, 3::2] = phi - js
    raw = wrap_pi_array_unchecked(cands)
    key = np.abs(wrap_pi_array_unchecked(raw - phi))
    order = np.argsort(key, axis=1, kind="stable")
    raw = np.take_along_axis(raw, order, axis=1)
    key = np.take_along_axis(key, order, axis=1)
    valid = ~((np.abs(wrap_pi_array_unchecked(raw - upwind)) < limit - 1e-9) | (key <= 1e-6))
    m = raw.shape[1]
    # close[:, j, i]: course j comes before course i, is valid and lies within 1e-6 of it.
    close = np.abs(wrap_pi_array_unchecked(raw[:, :, None] - raw[:, None, :])) <= 1e-6
    close &= np.triu(np.ones((m, m), dtype=bool), k=1)[None]
    close &= valid[:, :, None]
    keep = valid & ~close.any(axis=1)
    greedy = valid & ~(close & keep[:, :, None]).any(axis=1)
    same = (greedy == keep).all(axis=1)
    return [
        raw[i][keep[i]] if same[i] else candidate_courses(float(phi[i, 0]), float(psi[i, 0]), p) for i in range(n_boats)
    ]


def candidate_courses(phi: float, psi: float, p: EngineParams) -> Array:
    """Escape courses (paper frame, radians), nearest to the line's course phi first.

    Both close-hauled courses ``psi + pi +- (zeta + margin)`` and every ``evade_step_deg`` grid course
    around phi outside the no-go zone ``|wrap(theta - psi - pi)| < zeta + margin`` (bearing away, beam
    reaches and 90 degrees off any threat are on the grid). The line's own course is left out (it was checked).
    """
    zeta = math.pi / 3
    limit = zeta + math.radians(p.no_go_margin_deg)
    upwind = psi + math.pi
    cands = [upwind + limit, upwind - limit]
    step_rad = math.radians(p.evade_step_deg)
    n = math.floor(math.pi / step_rad)
    for j in range(1, n + 1):
        cands += [phi + j * step_rad, phi - j * step_rad]
    # |wrap_pi(x)| is |remainder(x, 2 pi)| exactly (wrap_pi only folds -pi onto pi): the distances below take
    # the remainder alone (this runs for every boat that may escape, ~30 candidates each).
    rem = math.remainder
    out: list[float] = []
    for raw in sorted((wrap_pi_unchecked(c) for c in cands), key=lambda c: abs(rem(c - phi, _TWO_PI))):
        if abs(rem(raw - upwind, _TWO_PI)) < limit - 1e-9 or abs(rem(raw - phi, _TWO_PI)) <= 1e-6:
            continue  # in the no-go zone, or the line itself
        for u in out:
            if abs(rem(raw - u, _TWO_PI)) <= 1e-6:
                break  # the same course as one already kept
        else:
            out.append(raw)
    return np.array(out, dtype=np.float64)
