"""The open-water fast path of the traffic cycle: boats nothing can come near (docs/traffic.md §3.11,
"The open-water fast path").

A boat of a cycle's group whose every possible box over the horizon is apart from every box of every
contact of that group (AIS contacts and fleet boats, whatever they are told) by more than the safety distance
on an axis has its line proven by the kernel against all of them (Proposition 1, test 1 or 2 on the window's
hull), so the paper's machine gives it ``normal`` (proven when every contact was heard), and no other boat's
proof depends on its plan. :meth:`OpenWater.select` finds such boats from a bound per fleet boat instead of
its trajectories: the *reach square* ``xy +- R`` (map metres, in the group's frame) holding every box the
engine builds for it (its line as it sails or resumed from rest, its later legs and the holding drift, its
anchor, anchored and escape boxes, and a fleet boat's "may anchor" plan of each: :func:`reach_radius`),
tested against the other fleet boats' reach squares and against the AIS contacts' boxes over the horizon, each
grown by its safety distance.

The bound, map metres (``V`` bounds every component of every velocity box, ``k`` and ``eps`` are the map's
length scale and velocity distortion over the boat's reach, each taken at least as large as the engine's):

    R = k V T + k SPHERE_SCALE_HI (3 gps + |e| + 2 corridor + 2 anchor_radius + 20) + hold_coast + 2 W V_hold + 20
    T = horizon + dt + max(dt + rest, switch_turn) + switch_turn + W + 1
        (+ horizon + W when the mission has a leg after the current leg's end)
    rest = reaction + turn_from_rest + max(0, resume_t - t)
    V = max(v_max + drift, drift_mps) SPHERE_SCALE_HI (1 + eps)

with ``dt`` the status' age, ``W`` the longest proof window, ``e`` the cross-track error and ``rest`` a bound
on the engine's ``from_rest_s`` (``TrafficEngine._rest_left_s``: a verdict sending the boat back to its line
may be dated after the cycle, a replica's clock ahead of ours, and the boat is anywhere within reach until
``resume_t + reaction + turn_from_rest``). ``T`` covers the
longest chain of the line model: resumed from rest (the turn from rest after the status' age, then the leg
from a start box grown by that turn: the age counted twice) or a leg switch's turn; the turn at the leg's end
(the waypoint box is grown by ``v_max switch_turn``); one window more for the hull of two pieces (the leg's end
reachable anywhere within a window); the later legs (up to ``v_max (dt + horizon)`` along the route, then their
pieces over the horizon). The holding drift is slower than ``V``, so its piece stays inside ``k V T`` but for
the window it may start early. Every bound carries a relative margin of 1e-9 (the float operations round a few
ulp); tests/unit/test_openwater.py checks R against every box of random boats and against the formula in
exact (Fraction) arithmetic.

The verdicts are the engine's own (the same fields and state changes: tests compare the cycle with and
without the fast path on random fleets, and ``python -m tests.bench.traffic_probe compare`` on the bench
fleets). The fleet and AIS tests are superset tests: a pair of squares is apart only if some axis separates
them by more than both safety distances plus 1 m; :func:`overlapping`'s grid never calls boxes with a common
point apart (a common point's cell index lies within both boxes' index ranges: the float operations are
monotone).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import NDArray

from common.ais.boxes import ContactBoxes, safety_distance_m
from common.ais.projection import SPHERE_SCALE_HI, length_scale, velocity_distortion
from common.geodesy import RHO_M, enu_from_lonlat
from common.traffic.params import EngineParams, FleetBoat

if TYPE_CHECKING:
    from common.ais.boxes import FixTable

__all__ = ["OpenWater", "overlapping", "reach_radius", "reach_squares_near", "rest_bound_s", "window_max_s"]

Array = NDArray[np.float64]
BoolArray = NDArray[np.bool_]

#: Grid cells per axis at most (a wider area gets coarser cells).
MAX_CELLS = 512
#: The grid's cell size (metres) at least: small against a reach square's half width (~8 km at 9 m/s).
CELL_M = 500.0
_SQRT2 = math.sqrt(2.0) * (1.0 + 1e-12)
_REL = 1e-9  # relative margin on each bound (far beyond the few ulp their float operations round)
#: A group whose candidates and fleet contacts make more pairs than this tests them on a grid (overlapping).
PAIRS_MAX = 20_000
#: The groups with at most this many pairs are tested in one pass (gathered; more are cheaper broadcast).
PAIRS_BATCH = 2_000
#: OpenWater._near_ais first tests its queries against the columns' boxes as they are when there are at most
#: this many (query, column) pairs: when every query meets one, the grid is not laid.
MEET_PAIRS = 200_000


def overlapping(
    q_lo: Array, q_hi: Array, o_lo: Array, o_hi: Array, *, own: NDArray[np.intp] | None = None, cell_m: float = CELL_M
) -> BoolArray:
    """(N,): whether query box n (``q_lo[n]``, ``q_hi[n]``, (N, 2)) may share a point with some obstacle box
    (``o_lo``, ``o_hi``, (M, 2)) other than obstacle ``own[n]`` (-1 or None: none is its own; an own
    obstacle must hold the query box). True when unsure: a coarse grid over the queries' area (one count per
    cell of the obstacles covering it, a summed-area table), so a query is False only if no cell it touches
    is touched by another obstacle. Infinite or NaN bounds: the whole area (NaN queries: True)."""
    n = q_lo.shape[0]
    out = np.ones(n, dtype=bool)
    if n == 0:
        return out
    ok_q = np.isfinite(q_lo).all(axis=1) & np.isfinite(q_hi).all(axis=1)
    if not ok_q.any():
        return out
    origin = q_lo[ok_q].min(axis=0)
    top = q_hi[ok_q].max(axis=0)
    cell = max(cell_m, float((top - origin).max()) / (MAX_CELLS - 2))
    shape = np.floor((top - origin) / cell).astype(np.intp) + 1  # cells per axis, the queries' area

    def index(x: Array) -> NDArray[np.intp]:
        # Clipped to the area: an obstacle beyond it touches no query there (the clip keeps the order).
        with np.errstate(invalid="ignore"):
            f = np.floor((np.nan_to_num(x, nan=-np.inf) - origin) / cell)
        out: NDArray[np.intp] = np.clip(f, -1, shape).astype(np.intp)
        return out

    with np.errstate(invalid="ignore"):
        o_nan: BoolArray = ~np.all(np.less_equal(o_lo, o_hi), axis=1)  # a NaN obstacle may be anywhere
    olo = np.where(o_nan[:, None], -np.inf, o_lo)
    ohi = np.where(o_nan[:, None], np.inf, o_hi)
    i0, i1 = index(olo), index(ohi)
    inside = (i1 >= 0).all(axis=1) & (i0 < shape).all(axis=1)
    i0 = np.clip(i0[inside], 0, shape - 1)
    i1 = np.clip(i1[inside], 0, shape - 1)
    diff = np.zeros((shape[0] + 1, shape[1] + 1), dtype=np.int64)
    np.add.at(diff, (i0[:, 0], i0[:, 1]), 1)
    np.add.at(diff, (i1[:, 0] + 1, i0[:, 1]), -1)
    np.add.at(diff, (i0[:, 0], i1[:, 1] + 1), -1)
    np.add.at(diff, (i1[:, 0] + 1, i1[:, 1] + 1), 1)
    cover = diff.cumsum(axis=0).cumsum(axis=1)[: shape[0], : shape[1]]
    sat = np.zeros((shape[0] + 1, shape[1] + 1), dtype=np.int64)
    sat[1:, 1:] = cover.cumsum(axis=0).cumsum(axis=1)
    qi = np.flatnonzero(ok_q)
    a0 = np.clip(index(q_lo[qi]), 0, shape - 1)
    a1 = np.clip(index(q_hi[qi]), 0, shape - 1)
    total = sat[a1[:, 0] + 1, a1[:, 1] + 1] - sat[a0[:, 0], a1[:, 1] + 1] - sat[a1[:, 0] + 1, a0[:, 1]]
    total += sat[a0[:, 0], a0[:, 1]]
    if own is not None:
        # The own obstacle holds the query box: it covers every cell the query touches, once.
        mine = np.asarray(own, dtype=np.intp)[qi] >= 0
        total -= np.where(mine, (a1[:, 0] - a0[:, 0] + 1) * (a1[:, 1] - a0[:, 1] + 1), 0)
    out[qi] = total > 0
    return out


def reach_radius(  # noqa: PLR0917 - one bound, its inputs per boat
    p: EngineParams,
    dt_s: Array,
    v_max_mps: Array,
    wind_mps: Array,
    cross_track_m: Array,
    corridor_m: Array,
    later_legs: BoolArray,
    k: Array,
    eps: Array,
    window_s: float,
    *,
    rest_s: Array | None = None,
) -> Array:
    """R per boat (module docstring), map metres; every input an upper bound of the engine's own (the age,
    the top speed, the scale factors, the rest: :func:`rest_bound_s`; None: ``reaction + turn_from_rest``)
    or its value. Non-finite k or eps: infinite."""
    s_hi = SPHERE_SCALE_HI * (1.0 + _REL)
    h = p.horizon_s
    up = 1.0 + _REL
    drift = p.drift_per_wind * wind_mps
    v = np.maximum(v_max_mps + drift, p.drift_mps) * s_hi * (1.0 + eps) * up + 1e-6
    v_hold = (
        np.maximum(p.drift_per_wind * wind_mps * (1.0 + p.speed_rel) + p.speed_abs_mps, p.drift_mps)
        * s_hi
        * (1.0 + eps)
        * 1.001
        + 0.01
    )
    # The longest turn before the model's leg (from rest after the status' age, or a leg switch's), the turn at
    # the leg's end, one window for the hull of two pieces, a second around for the later legs.
    rest = (
        p.reaction_s + p.turn_from_rest_s if rest_s is None else np.maximum(rest_s, p.reaction_s + p.turn_from_rest_s)
    )
    turning = np.maximum(dt_s + rest, p.switch_turn_s)
    t = h + dt_s + turning + p.switch_turn_s + window_s + 1.0 + np.where(later_legs, h + window_s, 0.0)
    extent = 3.0 * p.gps_accuracy_m + np.abs(cross_track_m) + 2.0 * corridor_m + 2.0 * p.anchor_radius_m + 20.0
    r = k * v * t * up + k * s_hi * extent * up + p.hold_coast_m + 2.0 * window_s * v_hold + 20.0
    out: Array = np.where(np.isfinite(k) & np.isfinite(eps), r, np.inf)
    return out


def rest_bound_s(p: EngineParams, t: float, resume_t_s: Sequence[float | None]) -> Array:
    """Per boat an upper bound of the engine's ``from_rest_s`` at ``t`` (``TrafficEngine._rest_left_s``: at
    most ``reaction + turn_from_rest`` after ``resume_t_s``, which a replica's verdict may date after ``t``),
    each sum rounded up."""
    resume = np.array([np.nan if r is None else r for r in resume_t_s], dtype=np.float64).reshape(len(resume_t_s))
    ahead = np.nan_to_num(np.maximum(resume - t, 0.0), nan=0.0)
    out: Array = (p.reaction_s + p.turn_from_rest_s + ahead) * (1.0 + _REL) + 1e-6
    return out


def reach_squares_near(a_xy: Array, a_half: Array, b_xy: Array, b_half: Array) -> BoolArray:
    """(N, M): whether the squares ``a_xy[n] +- a_half[n]`` and ``b_xy[m] +- b_half[m]`` ((N, 2), (N,), (M, 2),
    (M,)) may share a point: False only when an axis separates their centres by more than the sum of the half
    widths with a relative margin of 1e-9 and 1 m (over the rounding of the difference and the sum). Squares
    apart are boxes apart on that axis, the kernel's test 1 or 2 (Proposition 1). NaN or infinite: near."""
    n, m = a_xy.shape[0], b_xy.shape[0]
    out: BoolArray = np.empty((n, m), dtype=bool)
    rows = max(1, _NEAR_BLOCK // max(m, 1))
    with np.errstate(invalid="ignore", over="ignore"):
        # Per coordinate on contiguous rows, a block of rows at a time (cache-sized temporaries): the float
        # operations of |a - b| > (ha + hb) (1 + rel) + 1 per entry, in that order.
        for start in range(0, n, rows):
            cut = slice(start, min(start + rows, n))
            need = np.add.outer(a_half[cut], b_half)
            need *= 1.0 + _REL
            need += 1.0
            d = np.subtract.outer(a_xy[cut, 0], b_xy[:, 0])
            apart = np.abs(d, out=d) > need
            d = np.subtract.outer(a_xy[cut, 1], b_xy[:, 1], out=d)
            apart |= np.abs(d, out=d) > need
            np.logical_not(apart, out=out[cut])
    return out


_NEAR_BLOCK = 32768  # entries per block of reach_squares_near (a few 256 KiB buffers)


@dataclass
class OpenWater:
    """The fast path's per-cycle state: per fleet boat (in the cycle's fleet order) what bounds its reach,
    frame-independent (:meth:`of`); :meth:`select` then tests every group's boats, each in its group's frame."""

    params: EngineParams
    t: float
    lat: Array
    lon: Array
    dt: Array  # status age, rounded up
    v_max: Array  # upper bounds of the engine's top speeds (true m/s)
    wind: Array  # the wind speed the engine boxes each boat with
    cross: Array
    corridor: Array
    later: BoolArray
    rest: Array  # rest_bound_s
    window_s: float

    @classmethod
    def of(
        cls, p: EngineParams, t: float, fleet: Sequence[FleetBoat], winds: Sequence[float], window_s: float
    ) -> OpenWater:
        """``winds``: per boat the wind speed of :meth:`TrafficEngine._wind` (its own, or the rated one)."""
        st = [b.status for b in fleet]
        wind = np.array(winds, dtype=np.float64)
        sog = np.array([s.sog_mps for s in st], dtype=np.float64)
        # The engine's v_max (each sum and product rounded up one step) and status age, bounded from above.
        v_max = np.maximum(
            p.boat_speed_per_wind * wind + p.boat_speed_abs_mps, sog * (1.0 + p.speed_rel) + p.speed_abs_mps
        )
        v_max = v_max * (1.0 + _REL) + 1e-9
        dt = np.maximum(0.0, t - np.array([s.t for s in st], dtype=np.float64)) * (1.0 + _REL) + 1e-9
        corridor = np.array([b.mission.corridor_m if b.mission else 0.0 for b in fleet], dtype=np.float64)
        later = np.array(
            [
                b.mission is not None and s.leg_index + 2 < len(b.mission.waypoints)
                for b, s in zip(fleet, st, strict=True)
            ],
            dtype=bool,
        )
        return cls(
            params=p,
            t=t,
            lat=np.array([s.lat_deg for s in st], dtype=np.float64),
            lon=np.array([s.lon_deg for s in st], dtype=np.float64),
            dt=dt,
            v_max=v_max,
            wind=wind,
            cross=np.array([s.cross_track_m for s in st], dtype=np.float64),
            corridor=corridor,
            later=later,
            rest=rest_bound_s(p, t, [b.resume_t_s for b in fleet]),
            window_s=window_s,
        )

    def select(  # noqa: PLR0917 - one vectorised pass over every group of the cycle
        self,
        cells: Sequence[NDArray[np.intp]],
        origins: Array,
        fleet_xy: Array,
        fixes: FixTable,
        any_afar: bool,
        ais_of: Callable[[int], tuple[ContactBoxes, BoolArray]],
        cut: tuple[Callable[[FixTable, float], float], BoolArray, Array, Array],
    ) -> list[BoolArray]:
        """Per group (``cells[c]``: its boats, indices into the cycle's fleet; ``origins[c]``: its frame's origin,
        lon/lat radians; ``fleet_xy``: every fleet boat in the cycle's frame), per boat whether it is apart from
        every contact of its group. ``cut``: the cycle's cut-off (``common.traffic.cutoff.Cutoff``, which builds
        on this module, so passed in: its ``ais_reach_m`` and its ``fleet_near`` of the groups): a group's fleet
        contacts are those the engine's (the same set; the engine's ``_group`` keeps a subset of it); its AIS
        columns come from ``ais_of(c)`` (the engine's own boxes and kept mask) unless no fix of ``fixes`` can be
        near it and none may come from beyond the boxes' range (``any_afar``): a cap around every fix, one test
        per group."""
        p = self.params
        n_cells = len(cells)
        sizes = np.array([c.size for c in cells], dtype=np.intp)
        members = np.concatenate(cells) if n_cells else np.zeros(0, dtype=np.intp)
        starts = np.concatenate([[0], np.cumsum(sizes)[:-1]]).astype(np.intp)
        ais_reach_of, near, r_group, h_group = cut
        fixes_unit = fixes.unit
        near = near.copy()
        near[np.repeat(np.arange(n_cells), sizes), members] = True  # a group's boats: among its rows (cutoff's)
        pc, pj = np.nonzero(near)  # pair rows (group, fleet boat), by group
        lonlat = np.radians(np.stack([self.lon[pj], self.lat[pj]], axis=-1))
        xy = enu_from_lonlat(origins[pc], lonlat).reshape(pc.size, 2)
        radius = (np.hypot(xy[:, 0], xy[:, 1]) + self.v_max[pj] * (self.dt[pj] + p.horizon_s) * 1.01 + 100.0) * (
            1.0 + _REL
        ) + 1.0
        k = length_scale(radius) * (1.0 + 1e-5)
        # velocity_distortion grows with the origin's |latitude|: the largest of the groups' bounds them all.
        lat_hi = float(np.abs(origins[:, 1]).max()) if n_cells else 0.0
        eps = velocity_distortion(radius * (1.0 + 1e-5), lat_hi) * (1.0 + 1e-6) + 1e-12
        r = reach_radius(
            p,
            self.dt[pj],
            self.v_max[pj],
            self.wind[pj],
            self.cross[pj],
            self.corridor[pj],
            self.later[pj],
            k,
            eps,
            self.window_s,
            rest_s=self.rest[pj],
        )
        c_own = 2.0 * p.own_extent_m + p.margin_m
        k_safe = length_scale(np.hypot(xy[:, 0], xy[:, 1]) + 10.0 * np.minimum(r, 1e7) + 1000.0) * (1.0 + 1e-5)
        # Beyond the map's bounds (k_safe infinite) the whole plane, also with no safety distance (0 x inf).
        with np.errstate(invalid="ignore"):
            safety = np.where(np.isfinite(k_safe), c_own * SPHERE_SCALE_HI * k_safe * (1.0 + _REL), np.inf)
        half = r + safety + 1e-6 + 0.5
        bounds = np.searchsorted(pc, np.arange(n_cells + 1))
        n_rows = bounds[1:] - bounds[:-1]
        group_of = np.repeat(np.arange(n_cells), sizes)  # per member, its group
        # Every group's boats among its pair rows at once: the rows are sorted by (group, fleet boat), and so
        # are the members of each group.
        n_fleet = fleet_xy.shape[0]
        at_all = np.searchsorted(pc * n_fleet + pj, group_of * n_fleet + members)
        ok_all = np.isfinite(r[at_all])
        n_ok = np.add.reduceat(ok_all.astype(np.intp), starts)  # per group, its candidates
        # Every pair (candidate, fleet contact of its group) apart on an axis: each pair where a group has few
        # (the groups with very few in one pass, the others one by one); on a grid (overlapping) where it has
        # many.
        pairs = n_ok * n_rows
        cand = np.flatnonzero(ok_all & (pairs <= PAIRS_BATCH)[group_of])
        if cand.size:
            qa, g = at_all[cand], group_of[cand]
            counts = n_rows[g]  # >= 1: the candidate's own row is among them
            first = np.cumsum(counts) - counts
            pa = np.repeat(qa, counts)
            pb = np.repeat(bounds[g] - first, counts) + np.arange(pa.size)
            need = half[pa] + half[pb]
            with np.errstate(invalid="ignore"):
                apart = (np.abs(xy[pa, 0] - xy[pb, 0]) > need) | (np.abs(xy[pa, 1] - xy[pb, 1]) > need)
            apart |= pa == pb  # the boat itself
            ok_all[cand] = np.logical_and.reduceat(apart, first)
        out: list[BoolArray] = np.split(ok_all, starts[1:].tolist())
        for c in np.flatnonzero((pairs > PAIRS_BATCH) & (n_ok > 0)).tolist():
            lo, hi = int(bounds[c]), int(bounds[c + 1])
            ok = out[c]
            q = np.flatnonzero(ok)
            qa = at_all[starts[c] + q]
            if pairs[c] <= PAIRS_MAX:
                dx = np.abs(xy[qa, None, 0] - xy[None, lo:hi, 0])
                dy = np.abs(xy[qa, None, 1] - xy[None, lo:hi, 1])
                need = half[qa, None] + half[None, lo:hi]
                with np.errstate(invalid="ignore"):
                    apart = (dx > need) | (dy > need)
                apart[np.arange(q.size), qa - lo] = True  # the boat itself
                ok[q] = apart.all(axis=1)
            else:
                with np.errstate(invalid="ignore"):
                    f_lo, f_hi = xy[lo:hi] - half[lo:hi, None], xy[lo:hi] + half[lo:hi, None]
                ok[q] = ~overlapping(f_lo[qa - lo], f_hi[qa - lo], f_lo, f_hi, own=qa - lo)
        # The fix cap: every fix within `cap` (radians) of `cc`.
        cap_ok = fixes_unit.shape[0] > 0 and not any_afar
        if cap_ok:
            cc = fixes_unit.sum(axis=0)
            norm = float(np.linalg.norm(cc))
            cap_ok = norm > 1e-6 and math.isfinite(norm)  # fixes all around the globe: no cap, every group asks
        if cap_ok:
            cc = cc / norm
            cap = float(np.arccos(np.clip(fixes_unit @ cc, -1.0, 1.0)).max()) + 1e-6
            # Every fix within `cap` of `cc`, every group's origin within `spot` of it: every fix within their
            # sum of every origin, and the contacts' reach toward an origin bounded at that distance.
            lon_o, lat_o = origins[:, 0], origins[:, 1]
            u_o = np.stack([np.cos(lat_o) * np.cos(lon_o), np.cos(lat_o) * np.sin(lon_o), np.sin(lat_o)], axis=-1)
            spot = float(np.arccos(np.clip(u_o @ cc, -1.0, 1.0)).max()) + 1e-6
            ais_reach = ais_reach_of(fixes, ((spot + cap) * RHO_M) * (1.0 + 1e-6) + 1000.0)
        if fixes_unit.shape[0] == 0:
            return out
        for c in np.flatnonzero(np.logical_or.reduceat(ok_all, starts)).tolist():
            # The group's AIS contacts, unless the fix cap is beyond its range.
            lo, hi = int(bounds[c]), int(bounds[c + 1])
            ok = out[c]
            lon0, lat0 = origins[c]
            u0 = np.array([math.cos(lat0) * math.cos(lon0), math.cos(lat0) * math.sin(lon0), math.sin(lat0)])
            if cap_ok:
                angle = math.acos(max(-1.0, min(1.0, float(u0 @ cc))))
                # cutoff.Cutoff.ais_near keeps a contact only with a fix within this of the origin.
                rng = (r_group[c] + _SQRT2 * h_group[c]) * (1.0 + 1e-6) + 100.0 + ais_reach
                rng = rng * (1.0 + 1e-6) + 1000.0
                if math.isfinite(rng) and angle - cap > rng / RHO_M + 1e-6:
                    continue
            q = np.flatnonzero(ok)
            at = at_all[starts[c] + q]
            rows_c = np.arange(lo, hi)
            ok[q] = ~self._near_ais(ais_of(c), xy[at], r[at], xy[rows_c], pj[rows_c])
        return out

    def _near_ais(
        self, local: tuple[ContactBoxes, BoolArray], xy: Array, r: Array, near_xy: Array, near_j: NDArray[np.intp]
    ) -> BoolArray:
        """(N,): whether the square ``xy[n] +- r[n]`` may come within the safety distance of an AIS column
        (``local``: the group's contact boxes and kept mask) over the horizon."""
        p = self.params
        ais, keep = local
        m_keep = np.flatnonzero(keep)
        if m_keep.size == 0:
            return np.zeros(xy.shape[0], dtype=bool)
        # Every column kept (no fleet boat among them): the arrays themselves, no gathers.
        a, b = (ais.a, ais.b) if m_keep.size == keep.size else (ais.a[m_keep], ais.b[m_keep])
        h = p.horizon_s
        own_r = float((np.hypot(near_xy[:, 0], near_xy[:, 1]) + self.v_max[near_j] * (self.dt[near_j] + h)).max())
        own_r = own_r * (1.0 + _REL) + 1.0
        q_half = (r + 0.5)[:, None]
        q_lo, q_hi = xy - q_half, xy + q_half
        with np.errstate(invalid="ignore", over="ignore"):
            lo = np.minimum(b[..., 0], b[..., 0] + h * a[..., 0])
            hi = np.maximum(b[..., 1], b[..., 1] + h * a[..., 1])
            if xy.shape[0] * m_keep.size <= MEET_PAIRS and _every_query_meets(q_lo, q_hi, lo, hi):
                # A query meeting a column's box over the horizon before its growth (grown by a safety
                # distance >= 0, or NaN: anywhere) is near on the grid below whatever the rest: the point they
                # share lies in a cell of both. Among traffic every query is: the answer without the grid.
                return np.ones(xy.shape[0], dtype=bool)
            # Only the columns that may reach the queries' grid are grown by their own safety distance: a column
            # apart from it by more than the largest growth covers none of its cells (overlapping leaves it out:
            # the same answer). The safety distance is monotone in the extent and the radius but for a few ulp
            # (and a step of 1e-9 relative at 637 m, length_scale's): the bound carries 1e-6 and a metre more.
            ext_hi = float(ais.extent_m[m_keep].max()) + p.own_extent_m + p.margin_m
            k_hi = float(length_scale(max(float(ais.radius_m[m_keep].max()), own_r))[()])
            safety_hi = ext_hi * SPHERE_SCALE_HI * k_hi * (1.0 + 1e-6) + 1.0
            span_hi = float(np.abs(lo).max() + np.abs(hi).max())
            near = _near_grid(q_lo, q_hi, lo, hi, safety_hi, span_hi)
            if near is not None:
                m_keep, lo, hi = m_keep[near], lo[near], hi[near]
            safety = safety_distance_m(
                ais.extent_m[m_keep], p.own_extent_m, p.margin_m, np.maximum(ais.radius_m[m_keep], own_r)
            )
            grow = safety * (1.0 + _REL) + 1e-6 + 0.5 + _REL * (np.abs(lo) + np.abs(hi)).max(axis=1)
            lo = lo - grow[:, None]
            hi = hi + grow[:, None]
            return overlapping(q_lo, q_hi, lo, hi)


def _every_query_meets(q_lo: Array, q_hi: Array, lo: Array, hi: Array) -> bool:
    """Whether every query box (``q_lo[n]``, ``q_hi[n]``) shares a point with some box (``lo[m]``, ``hi[m]``),
    asked query by query up to the first that does not (NaN bounds meet nothing here)."""
    return all(bool(((q_lo[n] <= hi) & (lo <= q_hi[n])).all(axis=1).any()) for n in range(q_lo.shape[0]))


def _near_grid(  # noqa: PLR0917 - one bound, its inputs
    q_lo: Array, q_hi: Array, lo: Array, hi: Array, safety_hi: float, span_hi: float
) -> BoolArray | None:
    """The columns ``lo``, ``hi`` (before their growth) that may touch the grid :func:`overlapping` lays over the
    queries ``q_lo``, ``q_hi`` once grown as :meth:`OpenWater._near_ais` grows them (``safety_hi``, ``span_hi``:
    upper bounds of every column's safety distance and span), with two cells to spare each side; None (every
    column) when the queries or the bound are not finite."""
    ok_q = np.isfinite(q_lo).all(axis=1) & np.isfinite(q_hi).all(axis=1)
    if not ok_q.any():
        return None
    origin, top = q_lo[ok_q].min(axis=0), q_hi[ok_q].max(axis=0)
    cell = max(CELL_M, float((top - origin).max()) / (MAX_CELLS - 2))
    grow = safety_hi * (1.0 + _REL) + 1e-6 + 0.5 + _REL * span_hi + 2.0 * cell
    if not math.isfinite(grow):
        return None
    with np.errstate(invalid="ignore", over="ignore"):
        apart = ((hi + grow) < origin).any(axis=1) | ((lo - grow) > top).any(axis=1)
        # NaN bounds (and a lower above its upper) stay: overlapping takes such a column anywhere.
        out: BoolArray = ~(apart & (lo <= hi).all(axis=1))
    return out


def window_max_s(grid: Sequence[tuple[float, float]]) -> float:
    """The longest window of the proofs' time grid."""
    return max((g1 - g0 for g0, g1 in grid), default=0.0) + 1e-6
