"""Proofs that straight-line trajectories stay apart, by interval analysis (paper Section 4, Proposition 1).

Our boat moves as ``m0(t) = a0 * t + b0`` and a contact as ``mi(t) = ai * t + bi`` for ``t`` in
``[0, t_max]`` seconds, where each vector is only known to lie in a box (``a*`` velocities in m/s, ``b*``
positions in metres, local flat frame, x East, y North). A pair is *collision-free with safety s* when no
choice of values in the boxes and no ``t`` brings the two within ``s`` of each other per coordinate
(``|dx| <= s and |dy| <= s`` is a collision). The functions return True only where that is **proven**.

Proposition 1, corrected (derivation in ``docs/collision.md``): with the relative motion
``d(t) = m0(t) - mi(t) = u t + w``, ``[u] = [a0] - [ai]``, ``[w] = [b0] - [bi]`` and the inflated position
box ``[w_s] = [w] + [-s, s]^2`` (being within s of each other is exactly ``u t + w' = 0`` for some ``w'`` in
``[w_s]``), the pair is collision-free if any of

1. ``0 not in [u_x] * [0, t_max] + [w_s,x]``
2. ``0 not in [u_y] * [0, t_max] + [w_s,y]``
3. ``0 not in [u_y] * [w_s,x] - [u_x] * [w_s,y]``   (t eliminated from the two equations)

holds. The printed proposition uses ``[b^i] - [b^0]`` in lines 1 and 2, i.e. ``-[w]``: it tests the time-reversed
encounter ``t in [-t_max, 0]`` and declares a boat on a collision course safe. Line 3 must use the *inflated* box.

Beyond the paper:

- **slices** (``slices=k``): ``[0, t_max]`` is cut into k equal slices and tests 1 and 2 are applied on each
  slice (test 3 does not depend on t). ``k = 1`` is exactly Proposition 1; a pair is then missed only when the
  sets of times at which x, respectively y, can be close are disjoint but less than ``t_max / k`` apart.
- **pre-filter** (:func:`unproven_pairs`, :func:`collision_free_matrix`): a spatial grid over the boxes
  reachable in ``[0, t_max]`` so that only nearby pairs are tested; the verdict equals the full check.

Floating point (sound, outward rounded): tests 1 and 2 are evaluated in the closed form
``[u] * [t0, t1] + [w_s] = [min_t (t u- + w_s-), max_t (t u+ + w_s+)]`` over the slice end points, and each
bound splits into one quantity of our boat and one of the contact, e.g. ``t u_x- + w_s,x- = (t a0_x- + b0_x-)
- (t ai_x+ + bi_x+ + s)``. Those per-boat quantities are computed once with directed rounding
(:mod:`common.intervals`: the lower one rounded down, the upper one rounded up), and the per-pair work is an
exact float comparison. Test 3 is evaluated per pair in round to nearest and proven only with a margin
``tau >= 2 E`` where E bounds the rounding error of every corner product (see :func:`_test3_margin`).

Every function raises :class:`common.errors.InvalidArgumentError` (a ValueError) naming the argument for a
wrong shape, a non-finite entry, a lower bound above its upper bound, ``t_max <= 0``, ``safety_m < 0`` or a bad
``slices``.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Iterator, Sequence
from typing import Any, NamedTuple

import numpy as np
from numpy.typing import ArrayLike, NDArray

from common.errors import InvalidArgumentError
from common.intervals import add_down, add_up, prod_up, sum_up
from common.validate import finite_array, finite_float

__all__ = [
    "DEFAULT_SLICES",
    "MAX_SLICES",
    "PreparedContacts",
    "collision_free",
    "collision_free_matrix",
    "collision_free_sliced",
    "unproven_calls",
    "unproven_pairs",
]

Array = NDArray[np.float64]
BoolArray = NDArray[np.bool_]
IndexArray = NDArray[np.intp]

DEFAULT_SLICES = 8
"""Slices used by :func:`collision_free_sliced` and the pre-filtered functions (tightness in docs/collision.md)."""
MAX_SLICES = 4096
_BLOCK_PAIRS = 131072  # pairs per block of tests 1 and 2 (bool work, cheap): large blocks, little Python overhead
_BOOL_BUDGET = 2**20  # (slices + 1) x block pairs: a block's bool buffers stay near 2 MiB each
_TEST3_PAIRS = 8192  # pairs per sub-block of test 3: its eight float buffers (1 MiB) stay in the L2 cache
_COMPRESS_RATIO = 4  # test 3 on a gathered subset when at most 1/4 of a block survives tests 1 and 2
_DENSE_RATIO = 4  # the pre-filter falls back to the broadcast kernel when over 1/4 of all pairs are candidates


# --------------------------------------------------------------------------------------------- validation


def _box(name: str, value: ArrayLike) -> Array:
    arr = finite_array(name, value, last_dims=(2, 2))
    bad = arr[..., 0] > arr[..., 1]
    if bad.any():
        idx = tuple(int(i) for i in np.argwhere(bad)[0])
        raise InvalidArgumentError(
            name, f"lower bound {arr[(*idx, 0)]!r} exceeds upper bound {arr[(*idx, 1)]!r} at index {(*idx, 0)}"
        )
    return arr


def _lead(arr: Array) -> tuple[int, ...]:
    return tuple(arr.shape[:-2])


def _broadcast(names: tuple[str, str], first: tuple[int, ...], second: tuple[int, ...]) -> tuple[int, ...]:
    try:
        return tuple(np.broadcast_shapes(first, second))
    except ValueError:
        raise InvalidArgumentError(
            names[1], f"leading dimensions {second} do not broadcast against {names[0]}'s {first}"
        ) from None


def _horizon(t_max: object, safety_m: object, slices: object) -> tuple[float, float, int]:
    t = finite_float("t_max", t_max)
    if t <= 0.0:
        raise InvalidArgumentError("t_max", f"must be > 0 seconds, got {t!r}")
    s = finite_float("safety_m", safety_m)
    if s < 0.0:
        raise InvalidArgumentError("safety_m", f"must be >= 0 metres, got {s!r}")
    if isinstance(slices, bool) or not isinstance(slices, int | np.integer):
        raise InvalidArgumentError("slices", f"expected an integer, got {type(slices).__name__}")
    k = int(slices)
    if not 1 <= k <= MAX_SLICES:
        raise InvalidArgumentError("slices", f"must lie in [1, {MAX_SLICES}], got {k}")
    return t, s + 0.0, k  # + 0.0 turns -0.0 into 0.0


# ---------------------------------------------------------------------------------- per-boat precomputation


class _Side(NamedTuple):
    """Per-boat quantities of one side; every array has the feature axes first, then the boat axes.

    lo, hi: (2, k+1, *boats): bounds of the position at the slice end points t_j, per coordinate, rounded
        outward (for contacts already widened by the safety distance).
    vel: (2, 2, *boats): velocity box [coordinate, lower/upper] (as given).
    pos: (2, 2, *boats): position box at t = 0 (for contacts widened by the safety distance, rounded outward).
    """

    lo: Array
    hi: Array
    vel: Array
    pos: Array


def _times(t_max: float, slices: int) -> Array:
    # Any increasing float sequence from exactly 0 to exactly t_max covers [0, t_max]: the slices share
    # their end points, so the rounding of the interior points cannot leave a gap.
    t = np.linspace(0.0, t_max, slices + 1)
    t[0], t[-1] = 0.0, t_max
    return t


_WIDEN_REL = 2.0**-50  # 4 u: relative widening of an affine bound t a + c (two roundings, and the widening's own)
_WIDEN_ABS = 2.0**-1072  # covers the at most half-subnormal error of an underflowing product


def _affine_bound(t: Array, a: Array, c: Array, direction: float, *, out: Array) -> None:
    """Write into ``out`` a float bound of ``t a + c`` (exact reals): below for ``direction = -1``, above for +1.

    The cheap sound scheme (``np.nextafter`` costs ~10 ns per entry, this ~3 ns): with ``p = fl(t a)`` and
    ``v = fl(p + c)``, round to nearest gives ``|t a + c - v| <= u (|p| + |v|) + 2^-1075`` (u = 2^-53, each
    rounding error bounded by u times the rounded value). Moving v outward by ``4 u (|p| + |v|) + 2^-1072``
    covers that error and the rounding of the widening itself. A non-finite result (overflow) becomes the
    infinite bound, which is sound.
    """
    with np.errstate(over="ignore", invalid="ignore"):
        p = np.multiply(t, a)
        v = np.add(p, c)
        margin = np.abs(p, out=p)  # in place: few large temporaries (each fresh one costs page faults)
        margin += np.abs(v, out=out)
        margin *= _WIDEN_REL
        margin += _WIDEN_ABS
        if direction < 0:
            np.subtract(v, margin, out=out)
        else:
            np.add(v, margin, out=out)
    bad = ~np.isfinite(out)
    if bad.any():
        out[bad] = direction * np.inf


def _side(a: Array, b: Array, *, times: Array, safety_m: float, lead: tuple[int, ...], ndim: int) -> _Side:
    """Features of boats with velocity boxes ``a`` and position boxes ``b`` (both (*, 2, 2)), broadcast to ``lead``.

    Position bounds at t_j: lower ``t a- + b- - s`` rounded down, upper ``t a+ + b+ + s`` rounded up (s = 0 for
    our boat), so that ``own.lo <= contact.hi`` holds in floats whenever it holds in exact arithmetic. At
    ``t_0 = 0`` the bound is ``b -+ s`` with exact directed rounding (tight for pinned cases).
    """
    pad = (1,) * (ndim - len(lead))
    # C order with the boat axes last: every per-boat and per-pair loop then runs over contiguous memory
    # (numpy's inner loop would otherwise run over an axis of length 2, ten times slower).
    # The box axes first (np.moveaxis's transposition, without its per-call argument handling).
    axes = (len(lead), len(lead) + 1, *range(len(lead)))
    vel = np.ascontiguousarray((a if a.shape == (*lead, 2, 2) else np.broadcast_to(a, (*lead, 2, 2))).transpose(axes))
    pos = np.ascontiguousarray((b if b.shape == (*lead, 2, 2) else np.broadcast_to(b, (*lead, 2, 2))).transpose(axes))
    vel = vel.reshape((2, 2, *pad, *lead))
    pos = pos.reshape((2, 2, *pad, *lead))
    if safety_m > 0.0:
        pos = np.stack([add_down(pos[:, 0], -safety_m), add_up(pos[:, 1], safety_m)], axis=1)
    pos = np.ascontiguousarray(pos)
    boats = math.prod(lead)
    lo = np.empty((2, times.size, boats))
    hi = np.empty((2, times.size, boats))
    vel_flat = vel.reshape((2, 2, boats))
    pos_flat = pos.reshape((2, 2, boats))
    lo[:, 0] = pos_flat[:, 0]
    hi[:, 0] = pos_flat[:, 1]
    if times.size > 1:
        t = times[1:].reshape((1, -1, 1))
        # Blocks of boats: the temporaries stay small and cache-resident (fresh large ones cost page faults).
        for start in range(0, boats, _TEST3_PAIRS):
            cut = slice(start, min(start + _TEST3_PAIRS, boats))
            _affine_bound(t, vel_flat[:, 0, None, cut], pos_flat[:, 0, None, cut], -1.0, out=lo[:, 1:, cut])
            _affine_bound(t, vel_flat[:, 1, None, cut], pos_flat[:, 1, None, cut], 1.0, out=hi[:, 1:, cut])
    shape = (2, times.size, *pad, *lead)
    return _Side(lo=lo.reshape(shape), hi=hi.reshape(shape), vel=vel, pos=pos)


def _test3_margin(own: _Side, con: _Side) -> float:
    """The margin tau that makes test 3, evaluated in round to nearest, sound.

    Per pair, ``U = a0 - ai`` and ``W = b0 - c`` (c the inflated contact box) are real numbers formed from the
    float inputs, and each corner product ``p = U W`` is computed as ``fl(fl(U) fl(W))``, so
    ``|p_hat - p| <= |p| ((1 + u)^3 - 1) + 2^-1075`` with ``u = 2^-53`` (the 2^-1075 covers underflow of the
    product; subtraction never underflows inexactly). With ``|U| <= Umax = max|a0| + max|ai|`` and
    ``|W| <= Wmax = max|b0| + max|c|`` every corner error is at most ``E = 3.000001 u Umax Wmax + 2^-1075``,
    the lower (upper) bound of ``[U_y][W_x]`` and ``[U_x][W_y]`` is off by at most E, and the difference of two
    such bounds by at most 2E. Since rounding is monotone, ``fl(x - y) > tau`` implies ``x - y > tau``; with
    ``tau >= 2E`` the exact difference is then > 0 and 0 is outside the exact interval. tau is rounded up.
    Returns ``inf`` (test 3 disabled, still sound) when the magnitudes could overflow.
    """
    return _margin(
        float(np.max(np.abs(own.vel), initial=0.0)),
        float(np.max(np.abs(own.pos), initial=0.0)),
        float(np.max(np.abs(con.vel), initial=0.0)),
        float(np.max(np.abs(con.pos), initial=0.0)),
    )


def _margin(own_vel: float, own_pos: float, con_vel: float, con_pos: float) -> float:
    """:func:`_test3_margin` from the largest magnitudes of the four feature arrays."""
    # Sums rounded up (round to nearest, one step up); an overflow gives inf and disables test 3. Not
    # math.fsum: it raises OverflowError for finite terms whose sum overflows (1.7e308 + 1.7e308).
    u_max = sum_up(own_vel, con_vel)
    w_max = sum_up(own_pos, con_pos)
    bound = prod_up(u_max, w_max)
    if not bound < 2.0**1000:
        return math.inf
    # 2 * 3.000001 u = 6.000002 * 2^-53 < 2^-50: the extra factor 8/6 absorbs the rounding of this formula.
    return sum_up(bound * 2.0**-50, 2.0**-1070)


# ------------------------------------------------------------------------------------------- the kernel


def _block_pairs(slices: int) -> int:
    return max(_TEST3_PAIRS, min(_BLOCK_PAIRS, _BOOL_BUDGET // (slices + 1)))


class _Work:
    """Scratch buffers reused by every block of one call.

    Fresh temporaries above glibc's mmap threshold (128 KiB) cost page faults on every block, which made
    the kernel ten times slower; with ``out=`` into these buffers a block stays in the cache.
    """

    def __init__(self, slices: int) -> None:
        self._f = np.empty((8, 2 * _TEST3_PAIRS))
        self._b = np.empty((4, 2 * (slices + 1) * _block_pairs(slices)), dtype=np.bool_)

    def floats(self, shape: tuple[int, ...]) -> list[Array]:
        size = math.prod(shape)
        return [self._f[i, :size].reshape(shape) for i in range(8)]

    def bools(self, shape: tuple[int, ...]) -> list[BoolArray]:
        size = math.prod(shape)
        return [self._b[i, :size].reshape(shape) for i in range(4)]


def _test3(ov: Array, op: Array, cv: Array, cp: Array, *, tau: float, work: _Work) -> BoolArray:
    """Proposition 1 line 3 on broadcastable per-pair views: True where ``0 not in [u_y][w_x] - [u_x][w_y]``."""
    shape = (2, *np.broadcast_shapes(ov.shape[2:], cv.shape[2:]))
    u_lo, u_hi, w_lo, w_hi, p1, p2, p3, p4 = work.floats(shape)
    with np.errstate(over="ignore", invalid="ignore", under="ignore"):
        # Relative velocity u = a0 - ai and inflated relative position w = b0 - c, per coordinate (rows x, y).
        np.subtract(ov[:, 0, ...], cv[:, 1, ...], out=u_lo)
        np.subtract(ov[:, 1, ...], cv[:, 0, ...], out=u_hi)
        np.subtract(op[:, 0, ...], cp[:, 1, ...], out=w_lo)
        np.subtract(op[:, 1, ...], cp[:, 0, ...], out=w_hi)
        # Row 0 is [u_y][w_x], row 1 is [u_x][w_y]: u reversed against w.
        ur_lo, ur_hi = u_lo[::-1], u_hi[::-1]
        np.multiply(ur_lo, w_lo, out=p1)
        np.multiply(ur_lo, w_hi, out=p2)
        np.multiply(ur_hi, w_lo, out=p3)
        np.multiply(ur_hi, w_hi, out=p4)
        lo = np.minimum(p1, p2, out=u_lo)  # u is no longer needed: reuse its buffers
        np.minimum(lo, np.minimum(p3, p4, out=u_hi), out=lo)
        hi = np.maximum(p1, p2, out=p1)
        np.maximum(hi, np.maximum(p3, p4, out=p3), out=hi)
        # 0 not in P - Q  <=>  P- > Q+  or  Q- > P+  (a NaN compares False: not proven).
        diff = w_lo
        # Index with [i, ...] so that a single pair (0-d block) still gives array views, not scalars.
        np.subtract(lo[0, ...], hi[1, ...], out=diff[0, ...])
        np.subtract(lo[1, ...], hi[0, ...], out=diff[1, ...])
        out: BoolArray = np.greater(diff[0, ...], tau) | np.greater(diff[1, ...], tau)
    return out


def _survivors(mask: BoolArray) -> tuple[IndexArray, ...]:
    """Indices of the True entries per axis (flatnonzero is several times faster than nonzero in 2-D)."""
    flat = np.flatnonzero(mask)
    if mask.ndim == 1:
        return (flat,)
    return tuple(np.unravel_index(flat, mask.shape))


def _gather(arr: Array, idx: tuple[IndexArray, ...]) -> Array:
    """The per-pair values of a side array (features, features, *boats) at the pairs ``idx``: each boat axis
    is indexed by the pairs' coordinate, or by 0 where this side is broadcast along it."""
    zeros = np.zeros_like(idx[0])
    sel: tuple[Any, ...] = tuple(zeros if arr.shape[2 + i] == 1 else idx[i] for i in range(len(idx)))
    out: Array = arr[(slice(None), slice(None), *sel)]
    return out


def _possible_on(o_lo: Array, o_hi: Array, c_lo: Array, c_hi: Array, *, work: _Work) -> BoolArray:
    """Tests 1 and 2 on the slices between consecutive end points: True where some slice is not excluded by
    either coordinate. Arrays (2, end points, *pairs) broadcasting; the result lives in ``work``."""
    shape = np.broadcast_shapes(o_lo.shape, c_lo.shape)  # (2, k+1, *block)
    k = shape[1] - 1
    below, above, _, _ = work.bools(shape)
    np.less_equal(o_lo, c_hi, out=below)  # the lower end of d(t_j) is <= 0 (coordinate, end point)
    np.greater_equal(o_hi, c_lo, out=above)  # the upper end of d(t_j) is >= 0
    # On [t_j, t_j+1] the hull of d is the hull of its two end values (d is affine in t, t >= 0).
    _, _, per_coord, tmp = work.bools((2, k, *shape[2:]))
    np.logical_or(below[:, :-1], below[:, 1:], out=per_coord)
    np.logical_or(above[:, :-1], above[:, 1:], out=tmp)
    np.logical_and(per_coord, tmp, out=per_coord)
    per_slice = np.logical_and(per_coord[0, ...], per_coord[1, ...], out=tmp[0, ...])  # (k, *block)
    if k == 1:
        first: BoolArray = per_slice[0, ...]
        return first
    out: BoolArray = np.logical_or.reduce(per_slice, axis=0)
    return out


def _possible(own: _Side, con: _Side, work: _Work) -> BoolArray:
    """Tests 1 and 2: True where neither proves the pair, on the whole horizon nor on every slice.

    The whole horizon [0, t_max] is tested first (its end points are the first and last slice ends), then
    the slices only for the pairs it leaves: most pairs are far apart and cost one coarse test. A pair is
    thus proven if Proposition 1 proves it on [0, t_max] or slice by slice, so slicing never loses a proof.
    """
    k = own.lo.shape[1] - 1
    coarse = _possible_on(own.lo[:, ::k], own.hi[:, ::k], con.lo[:, ::k], con.hi[:, ::k], work=work)
    if k == 1:
        return coarse
    n = int(np.count_nonzero(coarse))
    if n == 0:
        return coarse
    coarse = coarse.copy()  # the slice test below reuses the work buffers
    if n * _COMPRESS_RATIO <= coarse.size:
        idx = _survivors(coarse)
        fine = _possible_on(*(_gather(arr, idx) for arr in (own.lo, own.hi, con.lo, con.hi)), work=work)
        coarse[idx] = fine
        return coarse
    coarse &= _possible_on(own.lo, own.hi, con.lo, con.hi, work=work)
    return coarse


def _kernel(own: _Side, con: _Side, tau: float, work: _Work) -> BoolArray:
    """Proven collision-free, for one block of broadcastable per-pair views (at most a block of pairs)."""
    possible = _possible(own, con, work)
    proven: BoolArray = np.logical_not(possible, out=np.empty(possible.shape, dtype=np.bool_))
    n = int(np.count_nonzero(possible))
    if n == 0 or tau == math.inf:
        return proven
    if n * _COMPRESS_RATIO <= possible.size:
        # Few survivors: gather them and run test 3 only there.
        idx = _survivors(possible)
        ov, op, cv, cp = (_gather(arr, idx) for arr in (own.vel, own.pos, con.vel, con.pos))
        found = np.empty(n, dtype=np.bool_)
        for start in range(0, n, _TEST3_PAIRS):
            cut = slice(start, min(start + _TEST3_PAIRS, n))
            found[cut] = _test3(ov[..., cut], op[..., cut], cv[..., cut], cp[..., cut], tau=tau, work=work)
        proven[idx] = found
        return proven
    for key in _blocks(possible.shape, _TEST3_PAIRS):
        o, c = _view(own, key), _view(con, key)
        proven[key] |= _test3(o.vel, o.pos, c.vel, c.pos, tau=tau, work=work)
    return proven


def _blocks(shape: tuple[int, ...], target: int) -> Iterator[tuple[slice, ...]]:
    """Keys (slices along the leading axes, keeping dimensions) that tile ``shape`` in blocks of at most
    ``target`` pairs: whole rows when they fit, otherwise each row cut recursively."""
    if not shape:
        yield ()
        return
    inner = math.prod(shape[1:])
    if inner <= target or len(shape) == 1:
        rows = max(1, target // max(inner, 1))
        for start in range(0, shape[0], rows):
            yield (slice(start, min(start + rows, shape[0])),)
        return
    for i in range(shape[0]):
        for rest in _blocks(shape[1:], target):
            yield (slice(i, i + 1), *rest)


def _view(side: _Side, key: tuple[slice, ...]) -> _Side:
    def cut(arr: Array) -> Array:
        boats = arr.shape[2:]
        full = tuple(slice(None) if boats[i] == 1 else key[i] for i in range(len(key)))
        return arr[(slice(None), slice(None), *full)]

    return _Side(lo=cut(side.lo), hi=cut(side.hi), vel=cut(side.vel), pos=cut(side.pos))


# ------------------------------------------------------------------------------------------- public API


def collision_free(  # noqa: PLR0917 (docs/contract.md §2 fixes six positional arguments)
    a0: ArrayLike,
    b0: ArrayLike,
    ai: ArrayLike,
    bi: ArrayLike,
    t_max: float,
    safety_m: float = 0.0,
    *,
    slices: int = 1,
) -> BoolArray:
    """True where it is proven that the two boats never come within ``safety_m`` (per coordinate) in [0, t_max].

    docs/contract.md §2. Trajectories ``m0(t) = a0 t + b0`` (our boat) and ``mi(t) = ai t + bi`` (a contact).

    Args:
        a0, b0, ai, bi: boxes, float arrays of shape (..., 2, 2): ``[..., k, 0]`` lower and ``[..., k, 1]``
            upper bound of coordinate k (0 = x East, 1 = y North); m/s for ``a*``, metres for ``b*``. The
            leading dimensions broadcast (``(N, 1, 2, 2)`` against ``(1, M, 2, 2)`` gives ``(N, M)``).
        t_max: horizon in seconds, > 0.
        safety_m: safety distance in metres, >= 0; ``|dx| <= safety_m and |dy| <= safety_m`` is a collision.
        slices: number of equal time slices for tests 1 and 2; 1 (the default) is Proposition 1 exactly.

    Returns:
        A bool array of the broadcast leading shape (0-d for single boxes): True = proven collision-free,
        False = not proven (a collision may or may not be possible).

    Raises:
        InvalidArgumentError: naming the argument, for a wrong shape, leading dimensions that do not
            broadcast, a non-finite entry, a lower bound above its upper bound, ``t_max <= 0``,
            ``safety_m < 0``, or ``slices`` not an integer in [1, MAX_SLICES].
    """
    a0_b, b0_b, ai_b, bi_b = _box("a0", a0), _box("b0", b0), _box("ai", ai), _box("bi", bi)
    t, s, k = _horizon(t_max, safety_m, slices)
    own_lead = _broadcast(("a0", "b0"), _lead(a0_b), _lead(b0_b))
    con_lead = _broadcast(("ai", "bi"), _lead(ai_b), _lead(bi_b))
    shape = _broadcast(("a0/b0", "ai"), own_lead, con_lead)
    out = np.empty(shape, dtype=np.bool_)
    if out.size == 0:
        return out
    times = _times(t, k)
    own = _side(a0_b, b0_b, times=times, safety_m=0.0, lead=own_lead, ndim=len(shape))
    con = _side(ai_b, bi_b, times=times, safety_m=s, lead=con_lead, ndim=len(shape))
    tau = _test3_margin(own, con)
    work = _Work(k)
    for key in _blocks(shape, _block_pairs(k)):
        out[key] = _kernel(_view(own, key), _view(con, key), tau, work)
    return out


def collision_free_sliced(  # noqa: PLR0917 (docs/contract.md §2 fixes six positional arguments)
    a0: ArrayLike,
    b0: ArrayLike,
    ai: ArrayLike,
    bi: ArrayLike,
    t_max: float,
    safety_m: float = 0.0,
    *,
    slices: int = DEFAULT_SLICES,
) -> BoolArray:
    """:func:`collision_free` with ``slices`` time slices (default :data:`DEFAULT_SLICES`): tighter, still sound.

    Same arguments, result and errors as :func:`collision_free`.
    """
    return collision_free(a0, b0, ai, bi, t_max, safety_m, slices=slices)


def _fleet_boxes(name_a: str, a: ArrayLike, name_b: str, b: ArrayLike) -> tuple[Array, Array]:
    a_b, b_b = _box(name_a, a), _box(name_b, b)
    for name, arr in ((name_a, a_b), (name_b, b_b)):
        if arr.ndim != 3:
            raise InvalidArgumentError(name, f"expected shape (n, 2, 2), got {arr.shape}")
    if a_b.shape != b_b.shape:
        raise InvalidArgumentError(name_b, f"shape {b_b.shape} differs from {name_a}'s {a_b.shape}")
    return a_b, b_b


def _reach(side: _Side) -> tuple[Array, Array]:
    """Boxes (2, n) enclosing every position of each boat over [0, t_max] (contacts: widened by s)."""
    return side.lo.min(axis=1), side.hi.max(axis=1)


_INDEX_SPAN = 2.0**30  # at most this many grid cells per coordinate: keeps cell-index rounding below 2^-22


def _grid_candidates(o_lo: Array, o_hi: Array, c_lo: Array, c_hi: Array) -> tuple[IndexArray, IndexArray]:
    """Every (own, contact) pair whose reach boxes may meet; a superset of the meeting pairs (sound).

    h is the largest width of a regular box; the contacts are indexed by the cell of their lower corner
    (:func:`_grid_pairs`), and each regular box of ours is tested against the contacts in the cells its
    meeting contacts' lower corners can lie in. Boxes wider than h (the widest width, or twice the 99th
    percentile's when that is smaller) or with infinite bounds are tested against every box of the other side.
    """
    n, m = o_lo.shape[1], c_lo.shape[1]
    empty = np.empty(0, dtype=np.intp)
    if n == 0 or m == 0:
        return empty, empty
    with np.errstate(invalid="ignore", over="ignore"):
        o_w = np.max(o_hi - o_lo, axis=0)
        c_w = np.max(c_hi - c_lo, axis=0)
    o_ok = np.isfinite(o_w) & np.all(np.isfinite(o_lo), axis=0)
    c_ok = np.isfinite(c_w) & np.all(np.isfinite(c_lo), axis=0)
    widths = np.concatenate([o_w[o_ok], c_w[c_ok]])
    h = 0.0
    if widths.size:
        # Size the cells by the widest box, unless a few outliers would make every cell huge.
        # Twice the width of rank ceil(0.99 (n - 1)) (the upper neighbour of the interpolated 99th percentile;
        # one partition, several times cheaper than np.quantile): any h is sound, it only sizes the cells.
        rank = math.ceil(0.99 * (widths.size - 1))
        h = min(float(widths.max()), 2.0 * float(np.partition(widths, rank)[rank]))
    o_reg = o_ok & (o_w <= h)
    c_reg = c_ok & (c_w <= h)
    parts_o: list[IndexArray] = []
    parts_c: list[IndexArray] = []
    o_idx = np.flatnonzero(o_reg)
    c_idx = np.flatnonzero(c_reg)
    if o_idx.size and c_idx.size:
        lows = np.concatenate([o_lo[:, o_idx], c_lo[:, c_idx]], axis=1)
        origin = lows.min(axis=1)
        with np.errstate(over="ignore"):
            extent = float(np.max(lows.max(axis=1) - origin))
        if math.isfinite(extent):
            # The grid's pairs block by block, each kept only where the boxes meet (small temporaries).
            for block in _grid_pairs(o_lo, o_hi, c_lo, o_idx=o_idx, c_idx=c_idx, origin=origin, h=h, extent=extent):
                met_o, met_c = _meeting(o_lo, o_hi, c_lo, c_hi, cand=block)
                parts_o.append(met_o)
                parts_c.append(met_c)
        else:  # absurd magnitudes: no grid, every regular pair is a candidate
            o_reg[:] = False
    # Oversized (or unindexable) boxes: our oversized boxes against every contact, then our regular boxes
    # against the oversized contacts, so that no pair is listed twice.
    big_o = np.flatnonzero(~o_reg)
    big: list[tuple[IndexArray, IndexArray]] = []
    if big_o.size:
        big.append((np.repeat(big_o, m), np.tile(np.arange(m, dtype=np.intp), big_o.size)))
    big_c = np.flatnonzero(~c_reg)
    reg_o = np.flatnonzero(o_reg)
    if big_c.size and reg_o.size:
        big.append((np.repeat(reg_o, big_c.size), np.tile(big_c, reg_o.size)))
    for cand in big:
        met_o, met_c = _meeting(o_lo, o_hi, c_lo, c_hi, cand=cand)
        parts_o.append(met_o)
        parts_c.append(met_c)
    if not parts_o:
        return empty, empty
    return np.concatenate(parts_o).astype(np.intp, copy=False), np.concatenate(parts_c).astype(np.intp, copy=False)


def _meeting(
    o_lo: Array, o_hi: Array, c_lo: Array, c_hi: Array, *, cand: tuple[IndexArray, IndexArray]
) -> tuple[IndexArray, IndexArray]:
    """The pairs among ``(cand_o, cand_c)`` whose boxes ``[o_lo, o_hi]`` and ``[c_lo, c_hi]`` ((2, n), (2, m))
    meet, in their order (float comparisons, exact; a NaN meets nothing)."""
    cand_o, cand_c = cand
    # Gather whole rows per candidate with np.take (several times faster than column gathers or fancy
    # indexing): ours (x_lo, y_lo, -x_hi, -y_hi), theirs (x_hi, y_hi, -x_lo, -y_lo), so that the boxes meet
    # iff each of our four is <= its counterpart (negation is exact; a NaN meets nothing either way): one
    # comparison of contiguous rows, its four bytes read as one word.
    # In blocks of candidates: the gathered rows stay in the cache (fresh large temporaries cost page faults).
    o_rows = np.ascontiguousarray(np.concatenate([o_lo, -o_hi]).T)
    c_rows = np.ascontiguousarray(np.concatenate([c_hi, -c_lo]).T)
    both = np.empty(cand_o.size, dtype=np.bool_)
    o_box = np.empty((min(cand_o.size, _MEET_BLOCK), 4))
    c_box = np.empty_like(o_box)
    le = np.empty(o_box.shape, dtype=np.bool_)
    for start in range(0, cand_o.size, _MEET_BLOCK):
        cut = slice(start, min(start + _MEET_BLOCK, cand_o.size))
        k = cut.stop - start
        np.take(o_rows, cand_o[cut], axis=0, out=o_box[:k])
        np.take(c_rows, cand_c[cut], axis=0, out=c_box[:k])
        np.less_equal(o_box[:k], c_box[:k], out=le[:k])
        np.equal(le[:k].view(np.uint32)[:, 0], _ALL_FOUR, out=both[cut])
    return cand_o[both], cand_c[both]


_MEET_BLOCK = 16384  # candidates per block of the meeting test (two 512 KiB float buffers)


_ALL_FOUR = np.frombuffer(np.ones(4, dtype=np.bool_).tobytes(), dtype=np.uint32)[0]  # four True bytes as one word


_CELL_SPLIT = 4  # cells per width h: the cells searched span ~2 h per coordinate rather than 3 h with cells of h


def _grid_pairs(
    o_lo: Array,
    o_hi: Array,
    c_lo: Array,
    *,
    o_idx: IndexArray,
    c_idx: IndexArray,
    origin: Array,
    h: float,
    extent: float,
) -> Iterator[tuple[IndexArray, IndexArray]]:
    """The (own, contact) pairs of regular boxes ``o_idx`` x ``c_idx`` whose lower contact corner lies in the cells
    searched for our box, in blocks: a superset of the pairs whose boxes meet (sound).

    Cell index ``f(x) = floor(fl(fl(x - origin) / g))`` per coordinate, with ``g >= (1 + 2^-20) h / R``
    (R = _CELL_SPLIT) and at most 2^30 cells per coordinate, so that every evaluation is within 2^-22 cell of
    the exact ``(x - origin) / g``. A contact meeting our box has ``c_lo <= o_hi`` (so ``f(c_lo) <=
    f(o_hi)``: f is monotone, rounding being monotone) and ``c_lo >= o_lo - w_c >= o_lo - h (1 + 2^-52)``
    (its width at most the rounded width h, with the rounding of the width), that is less than R cells
    below, so ``f(c_lo) >= f(o_lo) - R - 1`` with the two evaluations' errors. Our box searches the cells
    ``[f(o_lo) - R - 1, f(o_hi)]`` in each coordinate: one contiguous key range per column of cells.
    """
    # h / R first: g stays finite (an infinite g would make inf / g a NaN).
    g = max(h / _CELL_SPLIT * (1.0 + 2.0**-20), extent / _INDEX_SPAN, 1e-300)
    with np.errstate(over="ignore"):
        c_cell = np.floor((c_lo[:, c_idx] - origin[:, None]) / g).astype(np.int64)  # within [0, 2^30]
        first = np.floor((o_lo[:, o_idx] - origin[:, None]) / g) - (_CELL_SPLIT + 1)
        last = np.floor((o_hi[:, o_idx] - origin[:, None]) / g)  # +inf where o_hi - origin overflows
    # No contact lies beyond [0, top]: the ranges searched are clipped to it, in floats (before the cast to
    # integers, which an infinite bound would not survive).
    top = c_cell.max(axis=1)
    o_first = np.clip(first, 0.0, top[:, None].astype(np.float64)).astype(np.int64)
    o_last = np.clip(last, -1.0, top[:, None].astype(np.float64)).astype(np.int64)
    stride = int(top[1]) + 1
    c_key = c_cell[0] * stride + c_cell[1]
    order = np.argsort(c_key)  # the order inside a cell does not matter
    sorted_key = c_key[order]
    # One row per (own box, column of cells x): the key range [x * stride + y_first, x * stride + y_last].
    n_x = np.maximum(o_last[0] - o_first[0] + 1, 0)
    n_x[o_last[1] < o_first[1]] = 0  # an empty y range
    rows = np.repeat(np.arange(o_idx.size), n_x)
    x = o_first[0, rows] + (np.arange(rows.size) - np.repeat(np.cumsum(n_x) - n_x, n_x))
    start = np.searchsorted(sorted_key, x * stride + o_first[1, rows], side="left")
    count = np.searchsorted(sorted_key, x * stride + o_last[1, rows], side="right") - start
    # The pairs in blocks of about _MEET_BLOCK (whole rows: a row longer than that is one block).
    if rows.size == 0:
        return
    ends = np.cumsum(count)
    cuts = np.searchsorted(ends, np.arange(_MEET_BLOCK, int(ends[-1]), _MEET_BLOCK), side="left") + 1
    cuts = cuts[np.concatenate([[True], cuts[1:] != cuts[:-1]])] if cuts.size else cuts  # (ascending: unique)
    bounds = [0, *cuts[cuts < rows.size].tolist(), rows.size]
    for r0, r1 in itertools.pairwise(bounds):
        cnt = count[r0:r1]
        total = int(cnt.sum())
        if total == 0:
            continue
        rep_own = np.repeat(o_idx[rows[r0:r1]], cnt)
        offset = np.repeat(start[r0:r1] - (np.cumsum(cnt) - cnt), cnt)
        rep_con = np.take(c_idx, np.take(order, np.arange(total) + offset))
        yield rep_own.astype(np.intp, copy=False), rep_con.astype(np.intp, copy=False)


#: :meth:`PreparedContacts.free_near`: up to this many (own, contact) pairs, the pairs whose hull boxes meet
#: are found by comparing every pair (a few passes over bytes) rather than through the grid (whose set-up over
#: ~10,000 contacts costs ~1.7 ms, several times the comparisons of 20 boxes against them).
_NEAR_DIRECT_PAIRS = 1_000_000


def _near_pairs(o_lo: Array, o_hi: Array, c_lo: Array, c_hi: Array) -> tuple[IndexArray, IndexArray]:
    """Every (own, contact) pair whose boxes ``[o_lo, o_hi]`` ((2, n)) and ``[c_lo, c_hi]`` ((2, m)) meet: the
    comparisons of :func:`_meeting` on every pair (a NaN meets nothing)."""
    meet = np.less_equal(o_lo[0][:, None], c_hi[0][None, :])
    meet &= np.greater_equal(o_hi[0][:, None], c_lo[0][None, :])
    meet &= np.less_equal(o_lo[1][:, None], c_hi[1][None, :])
    meet &= np.greater_equal(o_hi[1][:, None], c_lo[1][None, :])
    flat = np.flatnonzero(meet)
    m = meet.shape[1]
    rows = flat // m
    return rows.astype(np.intp, copy=False), (flat - rows * m).astype(np.intp, copy=False)


def _take(side: _Side, idx: IndexArray) -> _Side:
    return _Side(*(np.take(arr, idx, axis=-1) for arr in side))


def unproven_pairs(  # noqa: PLR0917 (docs/contract.md §2 fixes six positional arguments)
    own_a: ArrayLike,
    own_b: ArrayLike,
    contact_a: ArrayLike,
    contact_b: ArrayLike,
    t_max: float,
    safety_m: float = 0.0,
    *,
    slices: int = DEFAULT_SLICES,
) -> tuple[IndexArray, IndexArray]:
    """The (own, contact) index pairs NOT proven collision-free, computing only pairs that can come near.

    Same test as :func:`collision_free` with ``slices`` for every own box (N, 2, 2) against every contact
    box (M, 2, 2), but pairs whose reachable boxes over [0, t_max] (inflated by ``safety_m``) cannot meet are
    skipped through a spatial grid: they are proven by that alone (our boat is inside its reachable box
    at every t, the contact inside its own, and being within ``safety_m`` per coordinate needs the inflated
    boxes to meet). Pairs so skipped are also proven by test 1 or 2 (their end-point bounds are the
    reachable box), so the verdict is identical to the full check; the cost grows with the number of
    nearby pairs, not with N x M.

    Args:
        own_a, own_b: velocity (m/s) and position (m) boxes of our boats, shape (N, 2, 2), layout as in
            :func:`collision_free`.
        contact_a, contact_b: the same for the contacts, shape (M, 2, 2).
        t_max, safety_m, slices: as in :func:`collision_free`.

    Returns:
        ``(own_index, contact_index)``: two intp arrays of equal length, sorted by own then contact index.

    Raises:
        InvalidArgumentError: as :func:`collision_free`, and for shapes other than (n, 2, 2) or velocity
            and position boxes of one side with different n.
    """
    oa, ob = _fleet_boxes("own_a", own_a, "own_b", own_b)
    ca, cb = _fleet_boxes("contact_a", contact_a, "contact_b", contact_b)
    t, s, k = _horizon(t_max, safety_m, slices)
    times = _times(t, k)
    own = _side(oa, ob, times=times, safety_m=0.0, lead=(oa.shape[0],), ndim=1)
    con = _side(ca, cb, times=times, safety_m=s, lead=(ca.shape[0],), ndim=1)
    con_max = (float(np.max(np.abs(con.vel), initial=0.0)), float(np.max(np.abs(con.pos), initial=0.0)))
    return _unproven(own, con, _reach(con), con_max, _Work(k))


def _unproven(
    own: _Side, con: _Side, con_reach: tuple[Array, Array], con_max: tuple[float, float], work: _Work
) -> tuple[IndexArray, IndexArray]:
    """:func:`unproven_pairs` on the features of both sides (1-D boat axes), the contacts' reach boxes and
    their largest velocity and position magnitudes (:func:`_margin`)."""
    o_lo, o_hi = _reach(own)
    c_lo, c_hi = con_reach
    return _unproven_among(own, con, _grid_candidates(o_lo, o_hi, c_lo, c_hi), con_max, work)


def _unproven_among(
    own: _Side, con: _Side, cand: tuple[IndexArray, IndexArray], con_max: tuple[float, float], work: _Work
) -> tuple[IndexArray, IndexArray]:
    """:func:`_unproven` given its candidates: exactly the pairs whose reach boxes meet (any order, each once)."""
    cand_o, cand_c = cand
    if cand_o.size == 0:
        return cand_o, cand_c
    tau = _margin(float(np.max(np.abs(own.vel), initial=0.0)), float(np.max(np.abs(own.pos), initial=0.0)), *con_max)
    k = own.lo.shape[1] - 1
    n, m = own.lo.shape[-1], con.lo.shape[-1]
    if cand_o.size * _DENSE_RATIO > n * m:
        # Most pairs are near each other: the broadcast kernel (no gathers) is faster; same verdict.
        own2 = _Side(*(arr[..., None] for arr in own))
        con2 = _Side(*(arr[..., None, :] for arr in con))
        proven = np.empty((n, m), dtype=np.bool_)
        for key in _blocks((n, m), _block_pairs(k)):
            proven[key] = _kernel(_view(own2, key), _view(con2, key), tau, work)
        rows, cols = np.nonzero(~proven)
        return rows.astype(np.intp, copy=False), cols.astype(np.intp, copy=False)
    bad = np.empty(cand_o.size, dtype=np.bool_)
    block = _block_pairs(k)
    for start in range(0, cand_o.size, block):
        stop = min(start + block, cand_o.size)
        bad[start:stop] = ~_kernel(_take(own, cand_o[start:stop]), _take(con, cand_c[start:stop]), tau, work)
    # Sorted by (own, contact) through one integer key per pair (each pair is listed once, so the keys are
    # distinct: the order of np.lexsort, at a fraction of its cost; n m < 2^63 for any array in memory).
    pair = np.sort(cand_o[bad].astype(np.int64) * m + cand_c[bad])
    res_o = (pair // m).astype(np.intp, copy=False)
    return res_o, (pair - res_o * m).astype(np.intp, copy=False)


def collision_free_matrix(  # noqa: PLR0917 (docs/contract.md §2 fixes six positional arguments)
    own_a: ArrayLike,
    own_b: ArrayLike,
    contact_a: ArrayLike,
    contact_b: ArrayLike,
    t_max: float,
    safety_m: float = 0.0,
    *,
    slices: int = DEFAULT_SLICES,
) -> BoolArray:
    """The (N, M) verdict of :func:`unproven_pairs` as a matrix: True = proven collision-free.

    Equal to ``collision_free(own_a[:, None], own_b[:, None], contact_a[None], contact_b[None], t_max,
    safety_m, slices=slices)`` but computed only on nearby pairs. Arguments and errors as
    :func:`unproven_pairs`.
    """
    oa, _ = _fleet_boxes("own_a", own_a, "own_b", own_b)
    ca, _ = _fleet_boxes("contact_a", contact_a, "contact_b", contact_b)
    out = np.ones((oa.shape[0], ca.shape[0]), dtype=np.bool_)
    rows, cols = unproven_pairs(own_a, own_b, contact_a, contact_b, t_max, safety_m, slices=slices)
    out[rows, cols] = False
    return out


# ------------------------------------------------------------------------------------- prepared contacts


def _col_max(arr: Array) -> Array:
    """Per boat (the last axis), the largest magnitude over every other axis of a side array."""
    out: Array = np.abs(arr).reshape((-1, arr.shape[-1])).max(axis=0, initial=0.0)
    return out


def _max_of(col_max: Array, key: slice | IndexArray) -> float:
    return float(np.max(col_max[key], initial=0.0))


def _select(arr: Array, key: slice | IndexArray) -> Array:
    """The boats ``key`` of the last axis: a view for a slice, a gather otherwise."""
    if isinstance(key, slice):
        return arr[..., key]
    out: Array = np.take(arr, key, axis=-1)
    return out


class PreparedContacts:
    """The contact side of :func:`collision_free` computed once, for many calls against the same contacts.

    Every call of :func:`collision_free` computes both sides' features (``_Side``: the directed-rounded
    position bounds at the slice end points, the inflated position box) before the pairwise tests. For the
    contacts those depend only on the contact's boxes, ``t_max``, ``safety_m`` and ``slices``, so they are
    computed here once per contact, kept, and gathered (or, for a contiguous range of columns, viewed) for
    each call; :meth:`update` recomputes only the columns whose boxes change. The features are computed by
    the same elementwise arithmetic, so every verdict is the one :func:`collision_free` gives (the same
    floats are compared); the margin of test 3 is formed from per-contact maxima of the columns asked, the
    same float as over the gathered arrays.

    Args:
        a, b: the contacts' velocity (m/s) and position (m) boxes, shape ``(*L, M, 2, 2)``: M contacts (the
            columns) and leading dimensions L (time windows, say) that an own box array must share.
        t_max, safety_m, slices: as in :func:`collision_free`.

    Not thread-safe: the scratch buffers of the kernel are kept with the object, or shared with the prepared
    object ``scratch_of`` (one set of buffers for several prepared objects used one after the other: each
    buffer's pages are touched once, the first time, and a cycle's fresh pages cost page faults).

    Raises:
        InvalidArgumentError: as :func:`collision_free`, and for ``a``, ``b`` of different shapes or without
            a contact axis.
    """

    def __init__(
        self,
        a: ArrayLike,
        b: ArrayLike,
        t_max: float,
        safety_m: float = 0.0,
        *,
        slices: int = 1,
        scratch_of: PreparedContacts | None = None,
    ) -> None:
        a_b, b_b = _box("a", a), _box("b", b)
        if a_b.ndim < 3:
            raise InvalidArgumentError("a", f"expected shape (..., m, 2, 2), got {a_b.shape}")
        if a_b.shape != b_b.shape:
            raise InvalidArgumentError("b", f"shape {b_b.shape} differs from a's {a_b.shape}")
        self.t_max, self.safety_m, self.slices = _horizon(t_max, safety_m, slices)
        self.lead: tuple[int, ...] = tuple(a_b.shape[:-3])
        self.size = int(a_b.shape[-3])
        self._times = _times(self.t_max, self.slices)
        self._con = self._features(a_b, b_b)
        self._vel_max = _col_max(self._con.vel)
        self._pos_max = _col_max(self._con.pos)
        self._reach: tuple[Array, Array] | None = None
        self._work: _Work | None = None
        self._scratch_of = scratch_of if scratch_of is not None and scratch_of.slices == self.slices else None

    def __len__(self) -> int:
        return self.size

    def _features(self, a: Array, b: Array) -> _Side:
        lead = tuple(a.shape[:-2])
        side = _side(a, b, times=self._times, safety_m=self.safety_m, lead=lead, ndim=len(lead))
        # vel (and pos without safety) may be views of the caller's arrays (update writes into them): kept
        # as own copies where they are (arrays _side made afresh are owned already).
        vel = np.array(side.vel) if np.may_share_memory(side.vel, a) else side.vel
        pos = np.array(side.pos) if np.may_share_memory(side.pos, b) else side.pos
        return side._replace(vel=vel, pos=pos)

    def _scratch(self) -> _Work:
        if self._work is None:
            self._work = self._scratch_of._scratch() if self._scratch_of is not None else _Work(self.slices)
        return self._work

    def _key(self, cols: ArrayLike | None) -> slice | IndexArray:
        """``cols`` as a slice where it is a contiguous increasing range (views, no gathers), else indices."""
        if cols is None:
            return slice(None)
        idx = np.asarray(cols)
        if idx.ndim != 1 or not (idx.size == 0 or np.issubdtype(idx.dtype, np.integer)):
            raise InvalidArgumentError("cols", f"expected a 1-D integer array, got shape {idx.shape} {idx.dtype}")
        idx = idx.astype(np.intp, copy=False)
        if idx.size == 0:
            return idx
        first, last = int(idx[0]), int(idx[-1])
        if int(idx.min()) < 0 or int(idx.max()) >= self.size:
            raise InvalidArgumentError("cols", f"entries must lie in [0, {self.size}), got {idx.min()}..{idx.max()}")
        if last - first == idx.size - 1 and (idx.size == 1 or bool(np.all(np.diff(idx) == 1))):
            return slice(first, last + 1)
        return idx

    def _own(self, own_a: ArrayLike, own_b: ArrayLike, extra: tuple[int, ...]) -> tuple[Array, Array]:
        oa, ob = _box("own_a", own_a), _box("own_b", own_b)
        if oa.shape != ob.shape:
            raise InvalidArgumentError("own_b", f"shape {ob.shape} differs from own_a's {oa.shape}")
        if oa.ndim != len(self.lead) + 3 or tuple(oa.shape[: len(self.lead)]) != self.lead:
            raise InvalidArgumentError(
                "own_a", f"expected shape ({', '.join(map(str, (*self.lead, 'n')))}, 2, 2), got {oa.shape}"
            )
        if extra and oa.shape[-3] != extra[0]:
            raise InvalidArgumentError("own_a", f"expected {extra[0]} boxes (one per column), got {oa.shape[-3]}")
        return oa, ob

    def update(self, cols: ArrayLike, a: ArrayLike, b: ArrayLike) -> None:
        """Replace the boxes of contacts ``cols`` (distinct column indices), ``a``, ``b`` of shape
        ``(*L, len(cols), 2, 2)``: only those columns' features are computed again."""
        idx = np.asarray(cols)
        key = self._key(idx)
        a_b, b_b = _box("a", a), _box("b", b)
        n = idx.size
        if a_b.shape != (*self.lead, n, 2, 2) or b_b.shape != a_b.shape:
            raise InvalidArgumentError("a", f"expected shape {(*self.lead, n, 2, 2)}, got {a_b.shape} and {b_b.shape}")
        if n == 0:
            return
        new = self._features(a_b, b_b)
        for old, arr in zip(self._con, new, strict=True):
            old[..., key] = arr
        self._vel_max[key] = _col_max(new.vel)
        self._pos_max[key] = _col_max(new.pos)
        if self._reach is not None:
            lo, hi = _reach(new)
            self._reach[0][..., key] = lo
            self._reach[1][..., key] = hi

    def free(self, own_a: ArrayLike, own_b: ArrayLike, cols: ArrayLike | None = None) -> BoolArray:
        """``(*L, N, len(cols))``: own boxes ``(*L, N, 2, 2)`` against the contacts ``cols`` (all by default),
        equal to ``collision_free(own_a[..., :, None, :, :], own_b[..., :, None, :, :], a[..., None, cols, :,
        :], b[..., None, cols, :, :], t_max, safety_m, slices=slices)``."""
        key = self._key(cols)
        oa, ob = self._own(own_a, own_b, ())
        n = oa.shape[-3]
        m = _count(key, self.size)
        out = np.empty((*self.lead, n, m), dtype=np.bool_)
        if out.size == 0:
            return out
        own = _side(
            oa[..., None, :, :],
            ob[..., None, :, :],
            times=self._times,
            safety_m=0.0,
            lead=(*self.lead, n, 1),
            ndim=len(self.lead) + 2,
        )
        con = _Side(*(_select(arr, key)[..., None, :] for arr in self._con))
        return self._run(own, con, key, out)

    def free_pairs(self, own_a: ArrayLike, own_b: ArrayLike, cols: ArrayLike) -> BoolArray:
        """``(*L, P)``: own box ``p`` (``own_a[..., p, :, :]``, shape ``(*L, P, 2, 2)``) against contact
        ``cols[p]``, equal to ``collision_free(own_a, own_b, a[..., cols, :, :], b[..., cols, :, :], t_max,
        safety_m, slices=slices)``."""
        idx = np.asarray(cols)
        key = self._key(idx)
        oa, ob = self._own(own_a, own_b, (idx.size,))
        out = np.empty((*self.lead, idx.size), dtype=np.bool_)
        if out.size == 0:
            return out
        own = _side(oa, ob, times=self._times, safety_m=0.0, lead=(*self.lead, idx.size), ndim=len(self.lead) + 1)
        con = _Side(*(_select(arr, key) for arr in self._con))
        return self._run(own, con, key, out)

    def free_near(self, own_a: ArrayLike, own_b: ArrayLike, cols: ArrayLike | None = None) -> BoolArray:
        """:meth:`free`, bit for bit, with the kernel run only on the pairs whose reach boxes meet.

        The spatial grid (:func:`_grid_candidates`) lists the pairs whose reach boxes meet in the hull over
        the leading positions (the windows), each position keeps those meeting there (:func:`_meeting`, as
        :func:`unproven_calls` does), and the kernel proves these on the gathered features of :meth:`free`
        with the margin of test 3 of :meth:`free` (formed over every own box and every column asked, not the
        candidates): the same floats compared, pair by pair. A pair left out has reach boxes apart in some
        coordinate, so both end points of tests 1 and 2 on [0, t_max] exclude it: the kernel proves it too.
        For many pairs of which few are near (the spread fleet's group: 0.2 % of its 1.4 million line pairs
        meet), much cheaper than the broadcast kernel.
        """
        key = self._key(cols)
        oa, ob = self._own(own_a, own_b, ())
        n = oa.shape[-3]
        colidx = np.arange(self.size, dtype=np.intp)[key]
        m = colidx.size
        out = np.ones((*self.lead, n, m), dtype=np.bool_)
        if out.size == 0:
            return out
        own = _side(oa, ob, times=self._times, safety_m=0.0, lead=(*self.lead, n), ndim=len(self.lead) + 1)
        tau = _margin(
            float(np.max(np.abs(own.vel), initial=0.0)),
            float(np.max(np.abs(own.pos), initial=0.0)),
            _max_of(self._vel_max, key),
            _max_of(self._pos_max, key),
        )
        if self._reach is None:
            self._reach = _reach(self._con)
        places = math.prod(self.lead)
        # The leading positions and the boats on one axis (views: both sides' arrays are C-contiguous), so
        # that the near pairs of every position are gathered and proven together.
        own_f = _Side(*(arr.reshape((*arr.shape[:2], places * n)) for arr in own))
        con_f = _Side(*(arr.reshape((*arr.shape[:2], places * self.size)) for arr in self._con))
        o_lo, o_hi = own.lo.min(axis=1).reshape((2, places, n)), own.hi.max(axis=1).reshape((2, places, n))
        c_lo = self._reach[0].reshape((2, places, self.size))[..., key]
        c_hi = self._reach[1].reshape((2, places, self.size))[..., key]
        hull = (
            np.fmin.reduce(o_lo, axis=1),
            np.fmax.reduce(o_hi, axis=1),
            np.fmin.reduce(c_lo, axis=1),
            np.fmax.reduce(c_hi, axis=1),
        )
        cand_o, cand_c = _near_pairs(*hull) if n * m <= _NEAR_DIRECT_PAIRS else _grid_candidates(*hull)
        # Per position, the hull's pairs whose boxes meet there (the comparisons of _meeting, a NaN meets
        # nothing), on the gathered bounds: (2, places, pairs).
        met = np.less_equal(o_lo[:, :, cand_o], c_hi[:, :, cand_c]).all(axis=0)
        met &= np.greater_equal(o_hi[:, :, cand_o], c_lo[:, :, cand_c]).all(axis=0)
        at, pair = np.nonzero(met)
        if at.size * _DENSE_RATIO > out.size:
            # Most pairs are near each other: the broadcast kernel (no gathers) is faster; same verdict.
            con = _Side(*(_select(arr, key)[..., None, :] for arr in self._con))
            return self._run(_Side(*(arr[..., None] for arr in own)), con, key, out)
        rows, pos = cand_o[pair], cand_c[pair]
        own_at = at * n + rows
        con_at = at * self.size + colidx[pos]
        flat = out.reshape((places, n, m))
        work = self._scratch()
        block = _block_pairs(self.slices)
        for start in range(0, at.size, block):
            cut = slice(start, start + block)
            proven = _kernel(_take(own_f, own_at[cut]), _take(con_f, con_at[cut]), tau, work)
            flat[at[cut], rows[cut], pos[cut]] = proven
        return out

    def _run(self, own: _Side, con: _Side, key: slice | IndexArray, out: BoolArray) -> BoolArray:
        tau = _margin(
            float(np.max(np.abs(own.vel), initial=0.0)),
            float(np.max(np.abs(own.pos), initial=0.0)),
            _max_of(self._vel_max, key),
            _max_of(self._pos_max, key),
        )
        work = self._scratch()
        if out.size <= _block_pairs(self.slices):
            # One block (the usual case): the whole sides, without the per-block views.
            out[...] = _kernel(own, con, tau, work)
            return out
        for block in _blocks(out.shape, _block_pairs(self.slices)):
            out[block] = _kernel(_view(own, block), _view(con, block), tau, work)
        return out

    def unproven(
        self, own_a: ArrayLike, own_b: ArrayLike, cols: ArrayLike | None = None
    ) -> tuple[IndexArray, IndexArray]:
        """:func:`unproven_pairs` of own boxes (N, 2, 2) against the contacts ``cols`` (all by default; the
        contacts must have no leading dimensions): ``(own_index, position in cols)``, sorted."""
        return _unproven(*self._sides(own_a, own_b, cols), self._scratch())

    def _sides(
        self, own_a: ArrayLike, own_b: ArrayLike, cols: ArrayLike | None
    ) -> tuple[_Side, _Side, tuple[Array, Array], tuple[float, float]]:
        """:meth:`unproven`'s arguments of :func:`_unproven`: both sides, the contacts' reach boxes and maxima."""
        if self.lead:
            raise InvalidArgumentError(
                "a", f"unproven needs contacts of shape (m, 2, 2), not {(*self.lead, self.size)}"
            )
        key = self._key(cols)
        oa, ob = self._own(own_a, own_b, ())
        if self._reach is None:
            self._reach = _reach(self._con)
        own = _side(oa, ob, times=self._times, safety_m=0.0, lead=(oa.shape[0],), ndim=1)
        con = _Side(*(_select(arr, key) for arr in self._con))
        reach = (_select(self._reach[0], key), _select(self._reach[1], key))
        con_max = (_max_of(self._vel_max, key), _max_of(self._pos_max, key))
        return own, con, reach, con_max


def unproven_calls(
    calls: Sequence[tuple[PreparedContacts, ArrayLike, ArrayLike]], cols: ArrayLike | None = None
) -> list[tuple[IndexArray, IndexArray]]:
    """``[prep.unproven(own_a, own_b, cols) for prep, own_a, own_b in calls]`` (the same pairs, each list
    sorted), with one spatial grid for all the calls rather than one each: calls on the same boats and
    contacts (a trajectory's windows against the contacts' windows, say) have near pairs in common.

    The grid lists the pairs whose reach boxes meet in the hull over every call (``fmin``/``fmax`` of the
    reach bounds, exact: a NaN bound is passed over, and the pairs of a call where it stands meet nothing
    there anyway); a pair meeting in one call meets in the hull, so each call's pairs are exactly those of
    the hull's that meet in that call (the same float comparisons as :func:`_grid_candidates`' last step),
    then proven by the same kernel. Every call's contacts must have no leading dimensions and the same
    number of columns, and every call the same number of own boxes.
    """
    parts = [prep._sides(own_a, own_b, cols) for prep, own_a, own_b in calls]
    if not parts:
        return []
    sizes = {(own.lo.shape[-1], con.lo.shape[-1]) for own, con, _, _ in parts}
    if len(sizes) != 1:
        raise InvalidArgumentError("calls", f"expected one number of own boxes and of contacts, got {sorted(sizes)}")
    o_reach = [_reach(own) for own, _, _, _ in parts]
    hull_o = (np.fmin.reduce([lo for lo, _ in o_reach]), np.fmax.reduce([hi for _, hi in o_reach]))
    hull_c = (np.fmin.reduce([r[0] for _, _, r, _ in parts]), np.fmax.reduce([r[1] for _, _, r, _ in parts]))
    cand = _grid_candidates(*hull_o, *hull_c)
    out = []
    for (prep, _, _), (own, con, reach, con_max), (o_lo, o_hi) in zip(calls, parts, o_reach, strict=True):
        got_o, got_c = _meeting(o_lo, o_hi, *reach, cand=cand)
        out.append(_unproven_among(own, con, (got_o, got_c), con_max, prep._scratch()))
    return out


def _count(key: slice | IndexArray, size: int) -> int:
    if isinstance(key, slice):
        return len(range(*key.indices(size)))
    return int(key.size)
