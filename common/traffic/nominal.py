"""The nominal fallback's arithmetic (docs/decisions.md §1.3, docs/traffic.md §3.6): when no action is proven,
the clearance of each candidate between box midpoints, batched over boats, contacts and windows.

Plain floats, no outward rounding: nothing here is a proof. A verdict built on it says ``proven_safe=False``.
"""

import functools
import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from common.errors import InvalidArgumentError
from common.frames import (
    wrap_360,
    wrap_pi_array_unchecked,
)
from common.intervals import fast_add_down, fast_add_up, fast_mul_down, fast_mul_up, outward_finite_in_place

__all__ = [
    "NOMINAL_BOUND_M",
    "NOMINAL_SLACK_M",
    "NominalChords",
    "NominalContacts",
    "NominalSlack",
    "box_mid",
    "dot2",
    "nominal_chords",
    "nominal_clearance",
    "nominal_clearance_pairs",
    "nominal_clearance_upto",
    "nominal_far",
    "nominal_far_slack",
    "nominal_min",
    "nominal_min_slack",
    "nominal_one_clearance",
    "nominal_pair_clearance",
    "nominal_pick",
    "nominal_rows_clearance",
    "nominal_slack",
    "periodic_rows",
    "quad_min",
    "readback_courses",
    "same_choice",
    "slack_chords",
    "window_starts",
]

Array = NDArray[np.float64]


@dataclass(frozen=True)
class NominalChords:
    """Per trajectory, its box midpoints per window (those of :func:`nominal_clearance_pairs`) as one line
    ``(x0, y0) + tau (vx, vy)``, ``tau`` the time since the first window's start, within ``dev`` of every
    window's midpoint segment (inf: no bound, the trajectory is never left out); ``span_s`` is the largest
    ``tau`` of a window's end. ``run`` (contacts, :func:`slack_chords`): per trajectory ``|(vx, vy)| run_cap_s``,
    how far its chord goes over the slack (None: not computed)."""

    x0: Array
    y0: Array
    vx: Array
    vy: Array
    dev: Array
    span_s: float
    run: Array | None = None
    run_cap_s: float = 0.0


def box_mid(x: Array) -> Array:
    """``x.mean(axis=-1)`` of boxes (..., 2): the same floats (the mean's sum starts from 0.0, which only turns a
    sum of -0.0 into 0.0; then one division: tests/unit/test_traffic_nominal.py) at half the cost (no
    reduction over an axis of two)."""
    out: Array = x[..., 0] + x[..., 1]
    out += 0.0
    out /= 2.0
    return out


@dataclass(frozen=True)
class NominalSlack:
    """The nominal clearance's time slack (``EngineParams.nominal_slack_s``, docs/decisions.md §1.3): in window
    w our midpoint at ``tau`` is compared with the contact's at ``tau + d`` for every ``d`` in ``[lo[w], 0]``,
    ``lo[w] = -min(slack_s, g_w)`` (``g_w`` the window's start after the cycle time: no contact position before
    the cycle time is used). Why: the midpoints hold our boat where it is for the whole of its turn (an
    evasion's ``turn_s`` or ``turn_from_rest_s``, a line from rest until the first window after ``reaction_s +
    turn_from_rest_s``: 35-120 s) and move it at the middle of its speed range afterwards, while the boat sails
    on at once (4-7 m/s within 10-20 s of the verdict, measured in the simulator); so it may reach each point
    of its nominal path that much *earlier*, when the contact was that much earlier on its own track. Against a
    faster vessel from astern that is the difference between crossing its track after it passed and just
    ahead of it."""

    lo: Array  # (W,), each <= 0
    cap_s: float  # slack_s


@functools.lru_cache(maxsize=64)
def nominal_slack(starts_s: tuple[float, ...], slack_s: float) -> NominalSlack | None:
    """:class:`NominalSlack` of ``slack_s`` seconds for windows starting ``starts_s`` after the cycle time;
    None for none (the midpoints at their own times)."""
    if not slack_s > 0.0:
        return None
    lo = -np.minimum(slack_s, np.maximum(np.asarray(starts_s, dtype=np.float64), 0.0))
    lo.setflags(write=False)
    return NominalSlack(lo, float(slack_s))


def slack_chords(con: NominalChords, con_mid_a: Array, slack: NominalSlack | None) -> NominalChords:
    """The contacts' chords (:func:`nominal_chords`) with ``dev`` grown for ``slack``, so that
    :func:`nominal_far` with it stays a lower bound of the clearance with that slack: a window's midpoint
    carried back ``d`` seconds (before the window's start) at its own velocity is within ``dev + |d| |a_w -
    chord velocity|`` of the chord at that time, ``|d|`` at most ``cap_s``."""
    if slack is None or con.dev.size == 0:
        return con
    with np.errstate(all="ignore"):
        # Windows first, contacts last: the maximum over the windows elementwise across the contacts (the same
        # floats as along each contact's row: a maximum is exact, NaN kept).
        mid_t = np.ascontiguousarray(con_mid_a.transpose(2, 1, 0))  # (2, W, N)
        off = np.maximum.reduce(np.hypot(mid_t[0] - con.vx, mid_t[1] - con.vy), axis=0)
        dev = con.dev + slack.cap_s * off
        # Per contact, what nominal_far_slack takes per pair (the same floats, gathered rather than computed
        # per pair).
        run = np.hypot(con.vx, con.vy)
        run *= slack.cap_s
    dev[~np.isfinite(dev)] = np.inf
    return NominalChords(con.x0, con.y0, con.vx, con.vy, dev, con.span_s, run, slack.cap_s)


def nominal_clearance(  # noqa: PLR0917
    own_a: Array,
    own_b: Array,
    con_a: Array,
    con_b: Array,
    lengths: Sequence[float],
    slack: NominalSlack | None = None,
) -> Array:
    """(K,): per trajectory, the smallest distance over every window and contact between the *midpoints* of
    the boxes: ``mid(b_w) + s mid(a_w)`` for s in ``[0, L_w]``, own (K, W, 2, 2) against contacts (C, W, 2, 2).

    A heuristic, not a proof (the midpoint is where the model expects a vessel, not where it must be): used
    only to choose among unproven candidates. ``slack``: our midpoints against the contacts' at their times
    and up to the slack earlier (:class:`NominalSlack`)."""
    k, c = own_a.shape[0], con_a.shape[0]
    return nominal_clearance_pairs(
        box_mid(own_a),
        box_mid(own_b),
        box_mid(con_a),
        box_mid(con_b),
        lengths,
        np.repeat(np.arange(k, dtype=np.intp), c),
        np.tile(np.arange(c, dtype=np.intp), k),
        k,
        slack,
    )


def nominal_clearance_pairs(  # noqa: PLR0917
    own_mid_a: Array,
    own_mid_b: Array,
    con_mid_a: Array,
    con_mid_b: Array,
    lengths: Sequence[float],
    k_of: NDArray[np.intp],
    c_of: NDArray[np.intp],
    n_own: int,
    slack: NominalSlack | None = None,
    enough_m: float | None = None,
) -> Array:
    """(n_own,): :func:`nominal_clearance` over given (trajectory ``k_of[i]``, contact ``c_of[i]``) pairs only,
    from the boxes' midpoints (own (K, W, 2), contacts (C, W, 2)); ``k_of`` ascending. The same float
    operations element by element (a sum of two terms, each product rounded, is the same float in either
    order), so the same floats as :func:`nominal_clearance` of each trajectory against its contacts; a
    trajectory without a pair: inf. One coordinate at a time, on contiguous arrays
    (tests/unit/test_traffic_batch.py)."""
    out = np.full(n_own, np.inf)
    if k_of.size == 0:
        return out
    per_pair = nominal_pair_clearance(own_mid_a, own_mid_b, con_mid_a, con_mid_b, lengths, k_of, c_of, slack, enough_m)
    starts = np.flatnonzero(np.r_[True, k_of[1:] != k_of[:-1]])
    out[k_of[starts]] = np.minimum.reduceat(per_pair, starts)
    return out


def nominal_pair_clearance(  # noqa: PLR0917
    own_mid_a: Array,
    own_mid_b: Array,
    con_mid_a: Array,
    con_mid_b: Array,
    lengths: Sequence[float],
    k_of: NDArray[np.intp],
    c_of: NDArray[np.intp],
    slack: NominalSlack | None = None,
    enough_m: float | None = None,
) -> Array:
    """(P,): :func:`nominal_clearance_pairs` of each pair on its own (its minimum over the windows).
    ``enough_m`` (with a slack): only as far as the choice needs it (:func:`nominal_min_slack`)."""
    with np.errstate(all="ignore"):
        # (P, W, 2): whole rows gathered (a quarter of the strided gathers' time), differences in place.
        db = own_mid_b.take(k_of, axis=0)
        db -= con_mid_b.take(c_of, axis=0)
        ca = con_mid_a.take(c_of, axis=0)
        da = own_mid_a.take(k_of, axis=0)
        da -= ca
        if slack is not None:
            return nominal_min_slack(db, da, ca, lengths, slack.lo, enough_m)
        return nominal_min(db[..., 0], db[..., 1], da[..., 0], da[..., 1], lengths)


def nominal_rows_clearance(  # noqa: PLR0917
    own_mid_a: Array,
    own_mid_b: Array,
    con_mid_a: Array,
    con_mid_b: Array,
    lengths: Sequence[float],
    ks: NDArray[np.intp],
    slack: NominalSlack | None = None,
    enough_m: float | None = None,
) -> Array:
    """(K, C): :func:`nominal_pair_clearance` of every pair (trajectory ``ks[i]``, contact j), row i: the same
    float operations on the same operands, broadcast rather than gathered (tests/unit/test_traffic_nominal.py)."""
    k, c = ks.size, con_mid_a.shape[0]
    with np.errstate(all="ignore"):
        # (K * C, W, 2): both coordinates in one gather and one difference, the same differences.
        db = (own_mid_b[ks, None] - con_mid_b[None]).reshape(k * c, -1, 2)
        da = (own_mid_a[ks, None] - con_mid_a[None]).reshape(k * c, -1, 2)
        if slack is not None:  # (K, C, W, 2) against the contacts' velocities (1, C, W, 2): not copied
            w = con_mid_a.shape[1]
            return nominal_min_slack(
                db.reshape(k, c, w, 2), da.reshape(k, c, w, 2), con_mid_a[None], lengths, slack.lo, enough_m
            )
        per_pair = nominal_min(db[..., 0], db[..., 1], da[..., 0], da[..., 1], lengths)
    return per_pair.reshape(k, c)


def nominal_one_clearance(  # noqa: PLR0917
    own_mid_a: Array,
    own_mid_b: Array,
    con_mid_a: Array,
    con_mid_b: Array,
    lengths: Sequence[float],
    slack: NominalSlack | None = None,
    enough_m: float | None = None,
) -> Array:
    """(C,): :func:`nominal_pair_clearance` of one trajectory (midpoints (W, 2)) against each contact
    (C, W, 2): the same float operations, broadcast rather than gathered."""
    with np.errstate(all="ignore"):
        db = own_mid_b[None] - con_mid_b  # (C, W, 2): both coordinates in one call, the same differences
        da = own_mid_a[None] - con_mid_a
        if slack is not None:
            return nominal_min_slack(db, da, con_mid_a, lengths, slack.lo, enough_m)
        return nominal_min(db[..., 0], db[..., 1], da[..., 0], da[..., 1], lengths)


@functools.lru_cache(maxsize=64)
def _lengths_row(lengths: tuple[float, ...]) -> Array:
    """A group's window lengths as the (read-only) array :func:`nominal_min` clips to, made once per tuple."""
    out = np.asarray(lengths, dtype=np.float64)
    out.setflags(write=False)
    return out


@functools.lru_cache(maxsize=64)
def _square_max(lengths: tuple[float, ...]) -> float:
    """``max(1, max(L_w**2))`` of a group's window lengths (:func:`nominal_min_slack`'s bound), once per tuple."""
    length = _lengths_row(lengths)
    return max(1.0, float(np.max(length * length)))


def _closest_s(px: Array, py: Array, vx: Array, vy: Array, hi: Array | float) -> Array:
    """Per pair, the time in ``[0, hi]`` at which ``p + s v`` comes closest to 0 (0 for ``v = 0``; NaN kept):
    the unconstrained minimum ``-p.v / v.v``, clipped as a maximum then a minimum."""
    vv = vx * vx
    vv += vy * vy
    pv = px * vx
    pv += py * vy
    np.negative(pv, out=pv)
    t = np.zeros_like(vv)
    np.divide(pv, vv, out=t, where=vv > 0.0)
    np.maximum(t, 0.0, out=t)
    np.minimum(t, hi, out=t)
    return t


def nominal_min(px: Array, py: Array, vx: Array, vy: Array, lengths: Sequence[float]) -> Array:
    """Per pair (rows of (P, W)), the smallest distance of ``p + s v`` from 0 over ``s`` in ``[0, L_w]`` and the
    windows (0 where it is not finite); consumes its arguments. Called per boat falling back, so in few array
    calls: the clip as a maximum then a minimum (the same floats, NaN kept: tests/unit/test_traffic_nominal.py),
    the lengths' array made once per group."""
    hi = _lengths_row(lengths) if isinstance(lengths, tuple) else np.asarray(lengths, dtype=np.float64)
    with np.errstate(all="ignore"):
        t = _closest_s(px, py, vx, vy, hi)
        vx *= t
        vx += px
        vy *= t
        vy += py
        d = np.hypot(vx, vy)
    d[~np.isfinite(d)] = 0.0  # a box without a finite midpoint: no clearance known
    per_pair: Array = np.minimum.reduce(d, axis=1)
    return per_pair


#: :func:`periodic_rows`'s rows repeated, per row's bytes (a few per cycle: 0.0, a group's lengths and slack).
_PERIODIC: dict[bytes, Array] = {}
_PERIOD_MAX = 64  # (a group's windows: 7 on the bench; longer rows are broadcast as they are)


def periodic_rows(x: Array | float, shape: tuple[int, ...]) -> Array | float:
    """``x`` (a float, or a row broadcast along the last axis) as a read-only C-contiguous array of ``shape``,
    every element the same float as the broadcast's: a view of one repeated row kept per value. Why: numpy's
    maximum, minimum and comparisons with a scalar or a short row broadcast are four to five times slower than
    with a whole array (measured on the fallback's (K, C, W) shapes, docs/traffic.md §3.11, "r-worst").
    Anything else is returned as it is."""
    row = np.asarray(x, dtype=np.float64)
    if row.ndim > 1 or not shape or row.shape == shape:
        return x
    w, n = row.size, math.prod(shape)
    if w == 0 or w > _PERIOD_MAX or n == 0 or (w != 1 and shape[-1] != w):
        return x
    key = row.tobytes()
    tiled = _PERIODIC.get(key)
    if tiled is None or tiled.size < n:
        if len(_PERIODIC) >= 64:
            _PERIODIC.clear()
        reps = -(-max(n, 4096) // w)
        tiled = np.tile(row.reshape(-1), reps + reps // 4)
        tiled.setflags(write=False)
        _PERIODIC[key] = tiled
    return tiled[:n].reshape(shape)


def quad_min(c: Array, b: Array, a: Array, lo: Array | float, hi: Array | float) -> Array:
    """The smallest ``c + 2 b t + a t**2`` (``a >= 0``, the squared length of ``p + t u``: ``c = |p|**2``, ``b =
    p.u``, ``a = |u|**2``) over ``t`` in ``[lo, hi]``, elementwise."""
    # The quotient everywhere, then 0 where ``a`` is not positive: the same floats as a division only where it
    # is, at under half the cost; the bounds as arrays of ``a``'s shape (:func:`periodic_rows`).
    t = np.divide(-b, a)
    np.copyto(t, 0.0, where=~(a > 0.0))
    np.maximum(t, periodic_rows(lo, t.shape), out=t)
    np.minimum(t, periodic_rows(hi, t.shape), out=t)
    out: Array = a * t
    out += 2.0 * b
    out *= t
    out += c
    return out


def dot2(x: Array, y: Array) -> Array:
    """``x[..., 0] * y[..., 0] + x[..., 1] * y[..., 1]`` (shapes broadcast): the same floats, the products in
    one call on the whole arrays."""
    q = x * y
    out: Array = np.add(q[..., 0], q[..., 1])
    return out


def nominal_min_slack(  # noqa: PLR0917
    p: Array, v: Array, c: Array, lengths: Sequence[float], lo: Array, enough_m: float | Array | None = None
) -> Array:
    """:func:`nominal_min` with a time slack (:class:`NominalSlack`): per pair (rows of (P, W, 2): ``p`` the
    midpoints' difference at the window's start, ``v`` their velocities' difference, ``c`` the contact's
    velocity; ``lo`` (W,), each <= 0: :class:`NominalSlack`), the smallest ``|p + s v - d c|`` over ``s`` in
    ``[0, L_w]``, ``d`` in ``[lo_w, 0]`` and the windows (0 where it is not finite). The minimum of a convex
    function over that rectangle: 0 where ``p + s v - d c`` vanishes inside it, else on one of its four edges,
    each a segment's closest approach, from the six dot products of ``p``, ``v`` and ``u = -c`` (a heuristic's
    floats: the squares' rounding, some ulps of ``|p|**2``, is far below what the choice tells apart;
    tests/unit/test_traffic_slack.py).

    ``enough_m``: only as far as the fallback's choice needs it (:func:`nominal_clearance_upto`): exact where
    it is below ``enough_m``, at least ``enough_m`` where it is. A pair-window whose edge ``d = 0`` (the
    midpoints at their own times, computed first as below) is at least ``enough_m + NOMINAL_SLACK_M + |lo_w|
    |c|`` away is at least ``enough_m`` away over the whole rectangle (the contact moves at most ``|lo_w| |c|``
    in ``|lo_w|`` seconds): it is left out (inf) rather than computed; every coordinate and velocity times
    time at most ``NOMINAL_BOUND_M`` there, so the floats' errors are far below the margin. An array
    ``enough_m`` (P, 1): a bar per pair. Leading axes beyond the pair's broadcast (``c`` of shape (1, C, W, 2)
    against ``p``, ``v`` of (K, C, W, 2): (K, C) out)."""
    length = _lengths_row(lengths) if isinstance(lengths, tuple) else np.asarray(lengths, dtype=np.float64)
    px, py, vx, vy = p[..., 0], p[..., 1], v[..., 0], v[..., 1]
    cx, cy = c[..., 0], c[..., 1]
    with np.errstate(all="ignore"):
        # Each dot product as one product of the (..., 2) arrays, then the sum of its two halves: the same
        # floats as ``px * px + py * py`` (each product rounded, then one sum in that order), one array call
        # fewer and none on strided halves (docs/traffic.md §3.11, "r-worst").
        pp, pv, vv = dot2(p, p), dot2(p, v), dot2(v, v)
        d2 = quad_min(pp, pv, vv, 0.0, length)  # d = 0: the midpoints at their own times
        skip: NDArray[np.bool_] | None = None
        if enough_m is not None and d2.size:
            uu = dot2(c, c)  # |u|**2 (u = -c)
            reach = np.sqrt(uu)
            reach *= periodic_rows(lo, reach.shape)
            np.negative(reach, out=reach)  # (times -lo: the same floats)
            reach += enough_m + NOMINAL_SLACK_M
            reach *= reach
            skip = d2 >= reach
            big = NOMINAL_BOUND_M * NOMINAL_BOUND_M
            len2 = _square_max(lengths) if isinstance(lengths, tuple) else max(1.0, float(np.max(length * length)))
            lo2 = max(1.0, float(np.max(lo * lo)))
            if not (pp.max() <= big and vv.max() * len2 <= big and uu.max() * lo2 <= big):  # (NaN: checked)
                skip &= (pp <= big) & (vv * (length * length) <= big) & (uu <= big) & (uu * (lo * lo) <= big)
            shape = d2.shape
            idx = np.flatnonzero(~skip)
            if idx.size == 0:  # (every pair-window left out: the minimum of infs; the common case per boat)
                per_all: Array = np.full(shape[:-1], np.inf)
                return per_all
            d_all = np.full(shape, np.inf)
            # The windows kept, gathered by flat index (rows of p, v and c: c's leading axes may be 1s).
            win = idx % shape[-1]
            lo, length = lo[win], length[win]
            pr = p.reshape(-1, 2).take(idx, axis=0)
            vr = v.reshape(-1, 2).take(idx, axis=0)
            cf = c.reshape(-1, 2)
            cr = cf.take(idx if c.shape == p.shape else idx % cf.shape[0], axis=0)
            px, py, vx, vy, cx, cy = pr[:, 0], pr[:, 1], vr[:, 0], vr[:, 1], cr[:, 0], cr[:, 1]
            pp, pv, vv, d2 = (x.reshape(-1).take(idx) for x in (pp, pv, vv, d2))
        ux, uy = -cx, -cy  # p + s v + d u
        if ux.shape != px.shape:  # (every edge's arrays of the pairs' shape: quad_min's out)
            ux, uy = np.broadcast_to(ux, px.shape), np.broadcast_to(uy, px.shape)
        pu = px * ux + py * uy
        uu = ux * ux + uy * uy
        uv = ux * vx + uy * vy
        if skip is not None and lo.size >= _EDGES_APART:
            # Many pair-windows kept: the three edges apart, without concatenating their operands (the same
            # operations element by element, their minimum in the same order as the reduction below).
            e2 = quad_min(pp + lo * (2.0 * pu + lo * uu), pv + lo * uv, vv, 0.0, length)  # d = lo
            np.minimum(e2, quad_min(pp, pu, uu, lo, 0.0), out=e2)  # s = 0
            np.minimum(e2, quad_min(pp + length * (2.0 * pv + length * vv), pu + length * uv, uu, lo, 0.0), out=e2)
            np.minimum(d2, e2, out=d2)
        elif skip is not None:
            # The other three edges in one quad_min call (1-D: the same operations element by element; a
            # minimum is exact and NaN anywhere stays NaN, as edge by edge).
            zero = np.zeros_like(lo)
            e2 = quad_min(
                np.concatenate((pp + lo * (2.0 * pu + lo * uu), pp, pp + length * (2.0 * pv + length * vv))),
                np.concatenate((pv + lo * uv, pu, pu + length * uv)),
                np.concatenate((vv, uu, uu)),
                np.concatenate((zero, lo, lo)),
                np.concatenate((length, zero, zero)),
            )
            np.minimum(d2, np.minimum.reduce(e2.reshape(3, -1), axis=0), out=d2)
        else:
            np.minimum(d2, quad_min(pp + lo * (2.0 * pu + lo * uu), pv + lo * uv, vv, 0.0, length), out=d2)  # d=lo
            np.minimum(d2, quad_min(pp, pu, uu, lo, 0.0), out=d2)  # s = 0
            np.minimum(d2, quad_min(pp + length * (2.0 * pv + length * vv), pu + length * uv, uu, lo, 0.0), out=d2)
        # Inside: p + s v + d u = 0 solved by Cramer's rule (v, u not parallel).
        det = vx * uy - vy * ux
        s_in = (py * ux - px * uy) / det
        d_in = (px * vy - py * vx) / det
        inside = (det != 0.0) & (s_in >= 0.0) & (s_in <= length) & (d_in >= lo) & (d_in <= 0.0)
        np.maximum(d2, 0.0, out=d2)
        d = np.sqrt(d2)
    d[inside] = 0.0
    d[~np.isfinite(d)] = 0.0  # a box without a finite midpoint: no clearance known
    if skip is not None:
        d_all.reshape(-1)[idx] = d
        d = d_all
    per_pair: Array = np.minimum.reduce(d, axis=-1)
    return per_pair


#: :func:`nominal_min_slack`: from this many pair-windows kept, the three edges in three calls (their
#: concatenation costs more than the calls' overhead saves).
_EDGES_APART = 4096


#: The nominal fallback's pre-filter (:func:`nominal_far`): a pair is left out when its lower bound clears
#: ``nominal_clear_m`` by this much. Every coordinate, window end and velocity times window length used is
#: at most ``NOMINAL_BOUND_M`` (else the trajectory gets no bound), so the float errors of the bound and of
#: :func:`nominal_clearance_pairs`' own arithmetic are some ulps of 1e6 m: below 1e-6 m, far below the slack.
NOMINAL_SLACK_M = 1.0
NOMINAL_BOUND_M = 1.0e6


def nominal_chords(mid_a: Array, mid_b: Array, starts_s: Sequence[float], lengths: Sequence[float]) -> NominalChords:
    """:class:`NominalChords` of trajectories given by their box midpoints (N, W, 2) per window starting at
    ``starts_s`` (the grid's ``g0``) of ``lengths``: the chord from the first window's start to the last one's
    end, ``dev`` the largest distance of a window's end point (``s = 0`` and ``s = L_w``) from it.

    Why ``dev`` bounds every point: in window w the midpoint is ``mid_b + s mid_a``, s in ``[0, L_w]``, at
    ``tau = g0_w - g0_0 + s``; its difference from the chord is affine in s, so its length (convex) is
    largest at an end of the window."""
    n = mid_a.shape[0]
    g0 = np.asarray(starts_s, dtype=np.float64)
    span = np.asarray(lengths, dtype=np.float64)
    tau0 = g0 - g0[0]
    tau1 = tau0 + span
    last = float(tau1[-1]) if tau1.size else 0.0
    if n == 0 or g0.size == 0:
        empty = np.zeros(n)
        return NominalChords(empty, empty, empty, empty, np.full(n, np.inf), _chord_span(starts_s, lengths, n))
    with np.errstate(all="ignore"):
        ends = mid_b + mid_a * span[:, None]  # (N, W, 2): each window's midpoint at s = L_w
        x0 = np.ascontiguousarray(mid_b[:, 0, 0])
        y0 = np.ascontiguousarray(mid_b[:, 0, 1])
        if last > 0.0:
            vx = (ends[:, -1, 0] - x0) / last
            vy = (ends[:, -1, 1] - y0) / last
        else:
            vx, vy = np.zeros(n), np.zeros(n)
        # Both end points of every window at once, trajectories last: (2, 2W, N), its maxima over the windows
        # elementwise across the trajectories rather than reductions along a short inner axis (the same
        # floats: every operation is per element, a maximum exact, NaN kept).
        pts = np.ascontiguousarray(np.concatenate((mid_b, ends), axis=1).transpose(2, 1, 0))
        tau = np.concatenate((tau0, tau1))[:, None]
        ex = pts[0] - (x0 + tau * vx)
        ey = pts[1] - (y0 + tau * vy)
        dev = np.maximum(np.maximum.reduce(np.hypot(ex, ey), axis=0), 0.0)
        np.abs(pts, out=pts)
        size = np.maximum.reduce(pts.reshape(-1, n), axis=0)
    usable = (size <= NOMINAL_BOUND_M) & np.isfinite(dev)  # (NaN fails the first: never usable)
    return NominalChords(x0, y0, vx, vy, np.where(usable, dev, np.inf), _chord_span(starts_s, lengths, n))


def _chord_span(starts_s: Sequence[float], lengths: Sequence[float], n: int) -> float:
    """:attr:`NominalChords.span_s` of :func:`nominal_chords` of ``n`` trajectories on these windows."""
    g0 = np.asarray(starts_s, dtype=np.float64)
    tau1 = g0 - g0[0] + np.asarray(lengths, dtype=np.float64) if g0.size else np.zeros(0)
    if n == 0 or g0.size == 0:
        return max(float(tau1[-1]) if tau1.size else 0.0, 0.0)
    return max(float(np.max(tau1)), 0.0)


class NominalContacts:
    """The contacts' box midpoints (``mid_a``, ``mid_b``: (M, W, 2)) and chords (:func:`slack_chords` of
    :func:`nominal_chords`) that :func:`nominal_clearance_upto` measures candidates against, computed only for
    the columns asked (:meth:`fill`), once each: a group's fallback measures its boats against the contacts
    not proven for them, a small part of the group's (measured: 1,217 of 10,000 on the bench's spread cycle).
    Every operation of both is per contact (elementwise, or a maximum over its own windows), so a row's floats
    are those of the whole table's (tests/unit/test_traffic_nominal.py). Rows never asked are undefined."""

    def __init__(
        self, a: Array, b: Array, starts_s: Sequence[float], lengths: Sequence[float], slack: NominalSlack | None
    ) -> None:
        m, w = a.shape[0], a.shape[1]
        self._a, self._b = a, b  # (M, W, 2, 2), not copied: fixed while this is used
        self._starts, self._lengths, self._slack = tuple(starts_s), tuple(lengths), slack
        self.mid_a = np.empty((m, w, 2))
        self.mid_b = np.empty((m, w, 2))
        run = np.empty(m) if slack is not None else None
        cap_s = slack.cap_s if slack is not None else 0.0
        self.chords = NominalChords(
            np.empty(m),
            np.empty(m),
            np.empty(m),
            np.empty(m),
            np.empty(m),
            _chord_span(starts_s, lengths, m),
            run,
            cap_s,
        )
        self._done = np.zeros(m, dtype=bool)

    def fill(self, cols: NDArray[np.intp]) -> None:
        """Computes the rows of ``cols`` (any order, repeats allowed) not computed yet."""
        need = np.zeros(self._done.size, dtype=bool)
        need[cols] = True
        need &= ~self._done
        new = np.flatnonzero(need)
        if new.size == 0:
            return
        mid_a, mid_b = box_mid(self._a[new]), box_mid(self._b[new])
        ch = slack_chords(nominal_chords(mid_a, mid_b, self._starts, self._lengths), mid_a, self._slack)
        self.mid_a[new], self.mid_b[new] = mid_a, mid_b
        c = self.chords
        c.x0[new], c.y0[new], c.vx[new], c.vy[new], c.dev[new] = ch.x0, ch.y0, ch.vx, ch.vy, ch.dev
        if c.run is not None and ch.run is not None:
            c.run[new] = ch.run
        self._done[new] = True


def nominal_far(  # noqa: PLR0917
    own: NominalChords,
    con: NominalChords,
    k_of: NDArray[np.intp],
    c_of: NDArray[np.intp],
    enough_m: float,
    slack: NominalSlack | None = None,
) -> NDArray[np.bool_]:
    """(P,): pairs (trajectory ``k_of[i]``, contact ``c_of[i]``) whose :func:`nominal_clearance_pairs`
    clearance is at least ``enough_m`` for sure: the chords' closest approach over ``[0, span_s]`` less both
    ``dev`` is at least ``enough_m + NOMINAL_SLACK_M``.

    Why that bounds the clearance from below: at any time of any window, own and contact midpoints are
    within ``dev`` of their chords (:func:`nominal_chords`), so their distance is at least the chords'
    distance then, less both ``dev``; the chords' distance is at least their closest approach over every
    time of the windows. The float arithmetic of both sides errs by far less than the slack (its comment).

    With ``slack`` (``con`` from :func:`slack_chords`): the chords' closest approach with the contact's chord
    up to ``cap_s`` earlier (:func:`nominal_min_slack` of the chords, every ``d`` in ``[-cap_s, 0]``: a
    larger set than the slack's, so a lower bound)."""
    if slack is not None:
        return nominal_far_slack(own, con, k_of, c_of, enough_m, slack)
    with np.errstate(all="ignore"):
        px = own.x0[k_of] - con.x0[c_of]
        py = own.y0[k_of] - con.y0[c_of]
        vx = own.vx[k_of] - con.vx[c_of]
        vy = own.vy[k_of] - con.vy[c_of]
        t = _closest_s(px, py, vx, vy, max(own.span_s, con.span_s))
        vx *= t
        px += vx
        vy *= t
        py += vy
        px *= px
        py *= py
        px += py  # the squared closest approach
        reach = own.dev[k_of] + con.dev[c_of]
        reach += enough_m + NOMINAL_SLACK_M
        far = np.isfinite(reach) & (reach > 0.0)
        reach *= reach
        far &= px >= reach  # NaN: not far
    return far


def nominal_far_slack(  # noqa: PLR0917
    own: NominalChords,
    con: NominalChords,
    k_of: NDArray[np.intp],
    c_of: NDArray[np.intp],
    enough_m: float,
    slack: NominalSlack,
) -> NDArray[np.bool_]:
    """:func:`nominal_far` with a slack. Most pairs are far at their own times by more than the contact's run
    over the slack (``cap_s |chord velocity|``): far whatever the slack (the chords' closest approach with the
    slack is at least the one at their own times less that run), found from the chords' closest approach at
    their own times (as :func:`nominal_far`, on contiguous columns); the rectangle's edges
    (:func:`nominal_min_slack`) only for the others. A finite ``reach`` holds both chords usable (each
    coordinate at most ``NOMINAL_BOUND_M``): the floats' errors are far below ``NOMINAL_SLACK_M``."""
    span = max(own.span_s, con.span_s)
    with np.errstate(all="ignore"):
        reach = own.dev[k_of] + con.dev[c_of]
        reach += enough_m + NOMINAL_SLACK_M
        may = np.isfinite(reach) & (reach > 0.0)
        cvx, cvy = con.vx[c_of], con.vy[c_of]
        px = own.x0[k_of] - con.x0[c_of]
        py = own.y0[k_of] - con.y0[c_of]
        vx = own.vx[k_of] - cvx
        vy = own.vy[k_of] - cvy
        t = _closest_s(px, py, vx, vy, span)
        qx = vx * t
        qx += px
        qy = vy * t
        qy += py
        qx *= qx
        qy *= qy
        qx += qy  # the squared closest approach at their own times
        if con.run is not None and con.run_cap_s == slack.cap_s:
            run = con.run[c_of]  # (slack_chords: the same floats per contact)
        else:
            run = np.hypot(cvx, cvy)
            run *= slack.cap_s
        run += reach
        run *= run
        far = may & (qx >= run)  # NaN: not far
        rest = np.flatnonzero(may & ~far)
        if rest.size:
            rx, ry, sx, sy = px[rest], py[rest], vx[rest], vy[rest]
            cv = np.stack([cvx[rest], cvy[rest]], axis=-1)[:, None]  # (R, 1, 2)
            p = np.stack([rx, ry], axis=-1)[:, None]
            v = np.stack([sx, sy], axis=-1)[:, None]
            lo = np.array([-slack.cap_s])
            d = nominal_min_slack(p, v, cv, (span,), lo)
            finite = np.isfinite(rx)
            for x in (ry, sx, sy):
                finite &= np.isfinite(x)
            d[~finite] = -np.inf
            far[rest] = d >= reach[rest]
    return far


def nominal_clearance_upto(  # noqa: PLR0917
    own_mid_a: Array,
    own_mid_b: Array,
    con_mid_a: Array,
    con_mid_b: Array,
    lengths: Sequence[float],
    k_of: NDArray[np.intp],
    c_of: NDArray[np.intp],
    n_own: int,
    enough_m: float,
    own: NominalChords,
    con: NominalChords,
    slack: NominalSlack | None = None,
) -> Array:
    """:func:`nominal_clearance_pairs` as far as the fallback's choice needs it: exact where it is below
    ``enough_m``, at least ``enough_m`` where it is (the pairs :func:`nominal_far` clears left out). The first
    candidate with ``enough_m`` and, when there is none, every value are the same, so :meth:`_nominal_choice`
    chooses the same (a minimum of such values keeps both properties: tests/unit/test_traffic_nominal.py).
    ``slack``: as :func:`nominal_clearance`; ``con``'s ``dev`` must then cover it (:func:`slack_chords`)."""
    keep = ~nominal_far(own, con, k_of, c_of, enough_m, slack)
    return nominal_clearance_pairs(
        own_mid_a, own_mid_b, con_mid_a, con_mid_b, lengths, k_of[keep], c_of[keep], n_own, slack, enough_m
    )


def window_starts(a: Array, b: Array, starts_s: Sequence[float], extra_m: Array) -> Array:
    """(M, W, 2, 2): per contact and window w, ``grow(shift(b, a, starts_s[w], starts_s[w]), extra_m)`` (the
    position box at the window's start widened by the contact's extra safety distance, rounded outward), every
    window at once with the same float operations (tests/unit/test_traffic_grouping.py: equal bit for bit).
    ``a``, ``b``: (M, 2, 2); ``starts_s`` >= 0 (a time grid's window starts); ``extra_m``: (M,), >= 0.

    Finite inputs bounded far below the largest float (every contact of a cycle) take the bit path: on a
    (W, M, 2, 2) array, the windows' axis first (each operation one pass over contiguous memory, not one per
    window), with the lower bounds negated so that every step is upward: ``nextafter(x, -inf)`` is
    ``-nextafter(-x, inf)``, and ``(-x) t``, ``(-x) + (-y)`` are the negations of ``x t``, ``x + y`` but for
    the sign of an exact zero, which the step after each makes the same; each step on the bits in place
    (intervals.outward_finite_in_place: no sum or product can overflow there). The result is a view of that
    layout with the axes of the others (the group's set-up copies it into its contact array)."""
    t = np.asarray(starts_s, dtype=np.float64)
    if (t < 0.0).any():
        raise InvalidArgumentError("starts_s", "window starts must be >= 0")
    r = np.asarray(extra_m, dtype=np.float64)
    if _bounded(a, b, t, r):
        m = a.shape[0]
        x = np.empty((t.size, m, 2, 2))
        np.multiply(t[:, None, None, None], a * _LOWER_NEGATED, out=x)
        outward_finite_in_place(x, np.inf)
        x += b * _LOWER_NEGATED
        outward_finite_in_place(x, np.inf)
        x += np.repeat(r, 4).reshape(m, 2, 2)  # -(lo - r) = -lo + r; hi + r
        outward_finite_in_place(x, np.inf)
        np.negative(x[..., 0], out=x[..., 0])
        out: Array = x.swapaxes(0, 1)
        return out
    tw = t[None, :, None]
    rw = r[:, None, None]
    out = np.empty((a.shape[0], t.size, 2, 2))
    with np.errstate(over="ignore", under="ignore"):
        out[..., 0] = fast_add_down(fast_add_down(b[:, None, :, 0], fast_mul_down(a[:, None, :, 0], tw)), -rw)
        out[..., 1] = fast_add_up(fast_add_up(b[:, None, :, 1], fast_mul_up(a[:, None, :, 1], tw)), rw)
    return out


#: window_starts' bit path: the inputs' magnitudes bound every sum and product it forms (at most
#: |b| + |a| t + |r|, each a few steps more) below this, far from overflowing.
_BOUNDED = 2.0**1000
_LOWER_NEGATED = np.array([-1.0, 1.0])  # times a (M, 2, 2) box: its lower bounds negated (exact)


def _bounded(a: Array, b: Array, t: Array, r: Array) -> bool:
    """Whether the inputs of :func:`window_starts` are finite with ``max|a| max t + max|b| + max|r|`` below
    ``_BOUNDED`` (a NaN or an infinity makes that sum NaN or infinite: it is not below)."""
    if a.size == 0 or t.size == 0:
        return False
    a_max, b_max, r_max = (float(np.abs(x).max(initial=0.0)) for x in (a, b, r))
    with np.errstate(over="ignore", invalid="ignore"):
        big = a_max * float(t.max()) + b_max + r_max
    return big < _BOUNDED


def readback_courses(courses_rad: Array) -> Array:
    """The courses (paper frame) a verdict gives back: each one's compass degrees as
    :func:`common.traffic.decide.decide` writes them, read back with :func:`compass_deg_to_theta`; the scalar
    functions' float operations as arrays (``math.degrees`` and ``math.radians`` are one product by the same
    constant; the wraps' array forms are theirs: tests/unit/test_traffic_nominal.py). A course that is not
    finite reads back as NaN (equal to nothing)."""
    finite = np.isfinite(courses_rad)
    deg = wrap_360(wrap_360(90.0 - np.where(finite, courses_rad, 0.0) * (180.0 / math.pi)))
    deg = np.where(deg >= 360.0, 0.0, deg)
    out: Array = np.where(finite, wrap_pi_array_unchecked(math.pi / 2 - deg * (math.pi / 180.0)), np.nan)
    return out


def nominal_pick(clear: Array, enough_m: float) -> int:
    """The fallback's choice among candidates of clearances ``clear``: the first with ``enough_m``, else the
    first with the largest."""
    enough = clear >= enough_m
    first = int(enough.argmax())  # (the first True, if any)
    return first if enough[first] else int(np.argmax(clear))


def same_choice(upper: Array, floor: float, enough_m: float) -> bool:
    """Whether :func:`nominal_pick` gives ``k = nominal_pick(upper)`` for every clearance vector ``c`` with
    ``c <= upper`` (elementwise: each a minimum over ``upper``'s contacts and some others) and ``c[k] >=
    floor``.

    With enough in ``upper[k]``: every candidate before k is below ``enough_m`` in ``upper``, so in ``c``; k
    stays chosen if ``floor`` is enough. Without: nothing has enough in ``c`` either, and k stays the first
    largest if ``floor`` is above every earlier ``upper`` and not below any later one."""
    k = nominal_pick(upper, enough_m)
    if upper[k] >= enough_m:
        return bool(floor >= enough_m)
    return bool((upper[:k] < floor).all() and (upper[k + 1 :] <= floor).all())
