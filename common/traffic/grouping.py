"""The cycle's groups of boats, each proven in a flat frame of its own (docs/traffic.md §3.5, §3.11.i).

The map's distortion bounds (:mod:`common.ais.projection`: the length scale ``k`` and the velocity distortion
``eps`` of every box) grow with the distance from the frame's origin, so each group's frame is centred on it
and every boat of a group lies within ``EngineParams.cluster_m`` of that origin (the distance the one-frame
cycle allowed: 54 km off the origin an escape from an overtaking vessel was measured unprovable). Any grouping
is sound (every bound is taken at each box's own distance from its frame's origin); fewer groups are cheaper
(each boxes the contacts in its own frame and runs its own set-up and proofs), so the boats are split only
where a group would exceed that radius.

:func:`partition` works in one flat frame (the cycle's): a group whose points all lie within the radius of
their mean is kept; any other is cut in two, across its widest empty strip between points when that strip is
at least ``GAP_FRACTION`` of the radius wide (open water between two clusters of boats: a cut there splits
none of them), else across the middle of its longer side. Every group is cut at most once per round, all of a
round's groups at once (array operations, no Python step per boat). The engine then checks the radius in each
group's own frame (the cycle's frame and the group's differ by the map's distortion) and partitions again any
group beyond it (:meth:`common.traffic.TrafficEngine.groups`).

Groups that fit are not cut further, also across open water: a group's contacts are every fleet boat and AIS
contact whose boxes may meet its boats' (:mod:`common.traffic.cutoff`, docs/traffic.md §3.11.c), wherever
the groups' borders fall, so any grouping is sound; one group keeps boats near each other in one frame and one
decision order (docs/traffic.md §3.11.i).
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
from numpy.typing import NDArray

from common.ais import LocalFrame
from common.errors import InvalidArgumentError

__all__ = ["GAP_FRACTION", "frames_of", "partition"]

Array = NDArray[np.float64]

#: A group that does not fit is cut across an empty strip this fraction of the radius wide, if it has one.
GAP_FRACTION = 0.5


def partition(xy: Array, radius_m: float) -> list[NDArray[np.intp]]:
    """Groups of the points ``xy`` ((N, 2) metres in one flat frame, finite): arrays of indices into ``xy``,
    each ascending, the groups ordered by their first index; every point is in exactly one group and lies
    within ``radius_m`` of its group's mean (the Euclidean distance of the frame); a group is cut only if it
    does not fit (module docstring). Deterministic: a function of ``xy`` and ``radius_m``.

    Raises:
        InvalidArgumentError: naming ``xy`` for a wrong shape or non-finite values, ``radius_m`` when it is
            not positive and finite.
    """
    pts_all = np.asarray(xy, dtype=np.float64)
    if pts_all.ndim != 2 or pts_all.shape[1] != 2:
        raise InvalidArgumentError("xy", f"expected shape (N, 2), got {pts_all.shape}")
    if not np.isfinite(pts_all).all():
        raise InvalidArgumentError("xy", "must be finite")
    if not (np.isfinite(radius_m) and radius_m > 0.0):
        raise InvalidArgumentError("radius_m", f"must be positive and finite, got {radius_m!r}")
    gap_m = GAP_FRACTION * radius_m
    out: list[NDArray[np.intp]] = []
    # The groups of a round: `order` holds their points, group after group; `starts` where each begins.
    order = np.arange(pts_all.shape[0], dtype=np.intp)
    starts = np.zeros(1 if order.size else 0, dtype=np.intp)
    while order.size:
        sizes = np.diff(np.append(starts, order.size))
        seg = np.repeat(np.arange(starts.size), sizes)
        pts = pts_all[order]
        mean = np.add.reduceat(pts, starts, axis=0) / sizes[:, None]
        rel = pts - mean[seg]
        fits = np.maximum.reduceat(np.hypot(rel[:, 0], rel[:, 1]), starts) <= radius_m
        for s in np.flatnonzero(fits).tolist():
            out.append(np.sort(order[starts[s] : starts[s] + sizes[s]]))
        if fits.all():
            break
        # The groups to cut (each of at least two distinct points: one point fits any radius).
        keep = ~fits[seg]
        order, pts = order[keep], pts[keep]
        sizes = sizes[~fits]
        starts = np.concatenate([[0], np.cumsum(sizes)[:-1]]).astype(np.intp)
        seg = np.repeat(np.arange(starts.size), sizes)
        # The widest gap between consecutive points of a group along each axis, and its middle.
        gap = np.empty((starts.size, 2))
        at = np.zeros((starts.size, 2))
        for axis in (0, 1):
            by = np.lexsort((pts[:, axis], seg))  # by group, then by coordinate
            v = pts[by, axis]
            d = np.full(v.size, -np.inf)
            d[:-1] = v[1:] - v[:-1]
            d[starts[1:] - 1] = -np.inf  # no gap across two groups
            gap[:, axis] = np.maximum.reduceat(d, starts)
            widest = np.flatnonzero(d == gap[seg, axis])  # every group to cut has two points: a finite gap
            # The first widest gap of each group (seg is ascending: a group's first entry differs from the one
            # before; np.unique's return_index, without its first call's import of numpy.ma).
            at_seg = seg[widest]
            head = np.ones(at_seg.size, dtype=bool)
            head[1:] = at_seg[1:] != at_seg[:-1]
            first = widest[head]
            at[seg[first], axis] = 0.5 * (v[first] + v[first + 1])
        by_gap = gap.max(axis=1) >= gap_m
        lo = np.minimum.reduceat(pts, starts, axis=0)
        hi = np.maximum.reduceat(pts, starts, axis=0)
        gap_axis = np.argmax(gap, axis=1)
        long_axis = np.argmax(hi - lo, axis=1)
        axis = np.where(by_gap, gap_axis, long_axis)
        rows = np.arange(starts.size)
        cut = np.where(by_gap, at[rows, gap_axis], 0.5 * (lo[rows, long_axis] + hi[rows, long_axis]))
        # Below the cut, then at or above it: both sides hold a point (a gap's middle lies between two points,
        # the middle of a side between its ends), unless the cut rounds onto a point.
        coord = pts[np.arange(pts.shape[0]), axis[seg]]
        upper = coord >= cut[seg]
        n_upper = np.bincount(seg, weights=upper, minlength=starts.size)
        stuck = (n_upper == 0) | (n_upper == sizes)
        if stuck.any():
            # A cut within a few ulp of a point (a radius below the coordinates' resolution): halves by rank.
            by = np.lexsort((coord, seg))
            rank = np.empty(seg.size, dtype=np.intp)
            rank[by] = np.arange(seg.size) - starts[seg[by]]
            upper = np.where(stuck[seg], rank >= sizes[seg] // 2, upper)
        key = 2 * seg + upper
        by_key = np.argsort(key, kind="stable")
        order = order[by_key]
        counts = np.bincount(key, minlength=2 * starts.size)
        counts = counts[counts > 0]
        starts = np.concatenate([[0], np.cumsum(counts)[:-1]]).astype(np.intp)
    out.sort(key=lambda g: int(g[0]))
    return out


def frames_of(lat_deg: Array, lon_deg: Array, groups: Sequence[NDArray[np.intp]]) -> list[LocalFrame]:
    """The engine's ``frame_for`` of each group of boats (``groups``: indices into the positions
    ``lat_deg``, ``lon_deg``), the same floats: the groups of one size at once, each row reduced as the
    one-dimensional array of its group is (numpy's pairwise sum along a contiguous row), the elementwise
    functions per entry."""
    out: list[LocalFrame | None] = [None] * len(groups)
    sizes = np.array([g.size for g in groups], dtype=np.intp)
    for size in sorted(set(sizes.tolist())):  # np.unique's, without its first call's import of numpy.ma
        which = np.flatnonzero(sizes == size).tolist()
        if size == 0:
            raise InvalidArgumentError("groups", "a group holds no boat")
        at = np.stack([groups[k] for k in which]).reshape(len(which), size)
        lat = np.mean(lat_deg[at], axis=1)
        lon_r = np.radians(lon_deg[at])
        sin_sum, cos_sum = np.sin(lon_r).sum(axis=1), np.cos(lon_r).sum(axis=1)
        for k, la, sn, cs in zip(which, lat.tolist(), sin_sum.tolist(), cos_sum.tolist(), strict=True):
            lon = math.degrees(math.atan2(sn, cs))
            out[k] = LocalFrame.from_deg(la, max(-180.0, min(180.0, lon)))
    return [f for f in out if f is not None]
