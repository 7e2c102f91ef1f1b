"""Boxes: the one box type of the collision proofs, and its operations, rounded outward.

A **box** (:data:`Box`) is a float64 array of shape ``(..., 2, 2)`` in the layout of docs/contract.md §2:
``[..., k, 0]`` is the lower and ``[..., k, 1]`` the upper bound of coordinate k (0 = x East, 1 = y North),
``[[x_lo, x_hi], [y_lo, y_hi]]``; leading dimensions are boats, contacts, windows. Velocity boxes ``[a]`` are
in m/s, position boxes ``[b]`` in metres. Per coordinate a box is an interval of :mod:`common.intervals`
(``Interval.from_box(box)`` gives that view, shape ``(..., 2)``, with the checked operations); the functions
here are the unchecked array forms the cycle's hot paths use: no validation, finite bounds, one step outward
per float operation (the ``fast_`` variants of :mod:`common.intervals`: within half an ulp, one step bounds
it), so every box they return contains the exact real box of the operation. Call them inside
``np.errstate(over="ignore", under="ignore")`` where bounds may overflow (the results stay sound).

- :func:`grow`, :func:`point_box`: widening by a radius (lower bound down, upper up);
- :func:`affine`, :func:`shift`: ``[b] + [d_lo, d_hi] [a]``, where a box trajectory ``b + t a`` is over a
  time interval (the paper's Section 4 interval product, then the sum);
- :func:`hull`, :func:`meet`, :func:`square`: exact (min, max and negation never round).

tests/unit/test_box_rounding.py checks each against exact ``fractions.Fraction`` arithmetic.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from common.intervals import fast_add_down, fast_add_up, fast_mul_down, fast_mul_up

__all__ = ["Box", "affine", "grow", "hull", "meet", "point_box", "shift", "square"]

Box = NDArray[np.float64]
"""A box array, shape ``(..., 2, 2)``: ``[..., k, 0]`` lower, ``[..., k, 1]`` upper bound of coordinate k."""


def hull(*boxes: Box) -> Box:
    """The smallest box holding every one of ``boxes`` (shapes broadcast against the first's)."""
    out = boxes[0].copy()
    for b in boxes[1:]:
        out[..., 0] = np.minimum(out[..., 0], b[..., 0])
        out[..., 1] = np.maximum(out[..., 1], b[..., 1])
    return out


def meet(x: Box, y: Box) -> Box:
    """The intersection of two sound boxes of the same quantity (each holds it, so their intersection does).

    Where the two are disjoint in some coordinate (rounding at the edge, or reports that contradict each
    other, one of them wrong) the box is the hull of both in every coordinate instead: it holds whichever
    one was right.
    """
    lo = np.maximum(x[..., 0], y[..., 0])
    hi = np.minimum(x[..., 1], y[..., 1])
    empty = np.any(lo > hi, axis=-1, keepdims=True)
    lo = np.where(empty, np.minimum(x[..., 0], y[..., 0]), lo)
    hi = np.where(empty, np.maximum(x[..., 1], y[..., 1]), hi)
    out: Box = np.stack([lo, hi], axis=-1)
    return out


def grow(box: Box, r: float | ArrayLike) -> Box:
    """``box`` widened by ``r >= 0`` on every side, rounded outward; ``r`` scalar or one per box (``...``)."""
    out = box.copy()
    r_arr = np.asarray(r, dtype=np.float64)
    rr = r_arr[..., None] if r_arr.ndim else r_arr
    with np.errstate(over="ignore", under="ignore"):
        out[..., 0] = fast_add_down(box[..., 0], -rr)
        out[..., 1] = fast_add_up(box[..., 1], rr)
    return out


def point_box(xy: ArrayLike, r: float) -> Box:
    """The box of every point within ``r >= 0`` (per coordinate) of the point ``xy`` (shape (2,)), outward."""
    p = np.asarray(xy, dtype=np.float64)
    return grow(np.array([[p[0], p[0]], [p[1], p[1]]]), r)


def square(half_width: float) -> Box:
    """``[-w, w]^2``: the velocity box of every direction at up to ``w`` m/s (exact)."""
    return np.array([[-half_width, half_width], [-half_width, half_width]])


def affine(b: Box, a: Box, d_lo: ArrayLike, d_hi: ArrayLike) -> Box:
    """``[b] + [d_lo, d_hi] * [a]`` (interval product, ``d_lo <= d_hi``), rounded outward.

    Two products per bound instead of four corners: ``f(d) = min(a_lo d, a_hi d)`` is concave in d (the
    minimum of two linear functions), so its minimum over ``[d_lo, d_hi]`` is at an end point, where it is
    ``a_lo d`` for ``d >= 0`` and ``a_hi d`` otherwise (likewise the maximum, of a convex function).
    """
    dl = np.asarray(d_lo, dtype=np.float64)
    dh = np.asarray(d_hi, dtype=np.float64)
    a_lo, a_hi = a[..., 0], a[..., 1]
    with np.errstate(over="ignore", under="ignore"):
        lo = np.minimum(
            fast_mul_down(np.where(dl >= 0, a_lo, a_hi), dl), fast_mul_down(np.where(dh >= 0, a_lo, a_hi), dh)
        )
        hi = np.maximum(fast_mul_up(np.where(dl >= 0, a_hi, a_lo), dl), fast_mul_up(np.where(dh >= 0, a_hi, a_lo), dh))
        out: Box = np.stack([fast_add_down(b[..., 0], lo), fast_add_up(b[..., 1], hi)], axis=-1)
    return out


def shift(b: Box, a: Box, t0: float, t1: float) -> Box:
    """``[b] + [t0, t1] * [a]`` (interval product; ``t0 <= t1``), rounded outward: where the box trajectory
    ``b + t a`` is at some t in ``[t0, t1]``. A point in time (``t0 == t1``) takes one product per bound."""
    if t0 != t1:
        return affine(b, a, t0, t1)
    lo_a, hi_a = (a[..., 0], a[..., 1]) if t0 >= 0 else (a[..., 1], a[..., 0])
    with np.errstate(over="ignore", under="ignore"):
        out: Box = np.stack(
            np.broadcast_arrays(
                fast_add_down(b[..., 0], fast_mul_down(lo_a, t0)), fast_add_up(b[..., 1], fast_mul_up(hi_a, t0))
            ),
            axis=-1,
        )
    return out
