"""Which contacts a group of the traffic cycle must prove its boats against (docs/traffic.md §3.11.c).

A contact may be left out of a group's proofs only when none of its boxes can meet any box of the group's
boats within the horizon: then the kernel proves every pair of them anyway (their boxes are apart on an axis,
Proposition 1's test 1 or 2), and leaving it out changes no verdict. The cut-off is derived per cycle from
bounds that hold, in great-circle distances from the group's frame origin (the frame is azimuthal
equidistant: a point's map distance from the origin is its great-circle distance):

- per fleet boat ``j`` an upper bound ``H_j`` of the half width of its reach square (``xy +- H_j`` holds every
  box the engine builds for it, grown by its safety distance: :func:`common.traffic.openwater.reach_radius`
  from the fast path's per-cycle bounds, with the map's length scale and velocity distortion at ``L``, the
  radius within which the bounds are taken, and the largest |latitude| of the groups' origins);
- for a group, ``r_c`` the largest distance of its boats from its origin and ``H_c`` the largest ``H`` of
  its boats.

Two points of the map whose distances from the origin differ by ``d`` are at least ``d / sqrt 2`` apart on an
axis, so a fleet boat at ``rho_j > r_c + sqrt 2 (H_c + H_j)`` has its reach square apart from every square of
the group's boats (what ``TrafficEngine._group`` then tests with the engine's own squares). ``L`` is grown
until it exceeds that cut-off for every pair, so every boat within ``L`` is left out on the bounds above; a
boat beyond ``L`` is farther than the sum of both boats' physical reach (``H`` bounds it: ``k >= 1``, speeds
scaled to the sphere), so it cannot come near in the horizon. An AIS contact is left out when every point of
its box over the horizon, grown by its safety distance, is farther from the origin than ``r_c + sqrt 2 H_c``:
per fix the box lies within ``E_f`` per axis of the fix's map position (the position radius times the length
scale, the speed bound times ``1 + eps`` times the span from the fix to the horizon's end, the arithmetic of
:func:`common.ais.boxes.frame_boxes` bounded from above), and a contact with two fixes (whose box may be
their hull) within ``E`` plus the map distance between them of its first fix.

Every bound carries a relative margin of 1e-6 and 100 m (the dot and cross products of unit vectors are within
1e-15 of the exact ones; the projection's radial distance is the great-circle one within millimetres).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from common.ais.boxes import FixTable
from common.ais.projection import SPHERE_SCALE_HI, frame_distortion, length_scale, velocity_distortion
from common.geodesy import RHO_M
from common.traffic.openwater import OpenWater, reach_radius
from common.traffic.params import EngineParams

__all__ = ["Cutoff", "gc_m", "unit_vectors"]

Array = NDArray[np.float64]
BoolArray = NDArray[np.bool_]

_SQRT2 = math.sqrt(2.0) * (1.0 + 1e-12)
_REL = 1e-6
_ABS_M = 100.0
#: Rounds of growing ``L`` at most (it doubles each round: 100 km to beyond a quarter of the Earth in seven).
_ROUNDS = 12


def _fin(x: Array) -> Array:
    """``x`` with NaN and infinities as 1e300 (the projection's bounds take finite radii; 1e300 is beyond
    every bound: infinite)."""
    out: Array = np.nan_to_num(np.abs(x), nan=1e300, posinf=1e300)
    return out


def unit_vectors(lonlat_rad: Array) -> Array:
    """(N, 3) unit vectors of (N, 2) (longitude, latitude) radians."""
    lon, lat = lonlat_rad[:, 0], lonlat_rad[:, 1]
    out: Array = np.stack([np.cos(lat) * np.cos(lon), np.cos(lat) * np.sin(lon), np.sin(lat)], axis=-1)
    return out


def gc_m(u0: Array, u: Array) -> Array:
    """Great-circle distances (sphere metres) between the unit vectors ``u0`` ((G, 3)) and ``u`` ((N, 3)): (G, N).
    From the chord ``sqrt(2 - 2 u0 . u)``: the dot product is within a few 1e-16 of the exact one, so the
    distance within 0.2 m near 0 and far less beyond (the callers' margins are 100 m)."""
    chord = np.sqrt(np.maximum(2.0 - 2.0 * (u0 @ u.T), 0.0))
    out: Array = 2.0 * RHO_M * np.arcsin(np.minimum(chord * 0.5, 1.0))
    return out


@dataclass
class Cutoff:
    """The cycle's bounds (:meth:`of`); :meth:`fleet_near` and :meth:`ais_near` per group.

    Attributes:
        radius_m: ``L``: the bounds hold for a boat within it of a group's origin (inf: none: everything near).
        half: (N,) ``H`` per fleet boat (the cycle's fleet order), map metres.
        unit: (N, 3) the fleet boats' unit vectors.
        own_radius_m: an upper bound of the engine's ``own_radius`` of any group (the distance from the origin
            plus ``v_max (dt + horizon)`` of a fleet contact), for the AIS contacts' safety distances.
    """

    params: EngineParams
    radius_m: float
    half: Array
    unit: Array
    own_radius_m: float
    lat_hi: float
    #: The parts of :meth:`_fix_extents` that depend on the fixes alone, for the last ``fixes`` asked (a cycle
    #: asks of one table, once for the cap and once per group that needs its AIS contacts).
    _fixed: tuple[FixTable, tuple[Array, BoolArray, NDArray[np.intp], Array, NDArray[np.intp], Array]] | None = field(
        default=None, repr=False, compare=False
    )

    @classmethod
    def of(cls, ow: OpenWater, lat_hi_rad: float) -> Cutoff:
        """From the fast path's per-cycle bounds (``ow``) and the largest |latitude| of the groups' origins."""
        p = ow.params
        h = p.horizon_s
        unit = unit_vectors(np.radians(np.stack([ow.lon, ow.lat], axis=-1)).reshape(ow.lon.size, 2))
        # The engine's geometry radius beyond the boat's distance (TrafficEngine._reach_of), bounded above.
        ahead = ow.v_max * (ow.dt + h) * 1.01 + 100.0
        c_own = (2.0 * p.own_extent_m + p.margin_m) * (1.0 + 1e-12)
        radius = max(p.cluster_m, 100_000.0)
        half = np.full(ow.lon.size, np.inf)
        for _ in range(_ROUNDS):
            rad = (radius + ahead) * (1.0 + _REL) + 1.0
            k = length_scale(rad) * (1.0 + _REL)
            eps = velocity_distortion(rad, lat_hi_rad) * (1.0 + _REL) + 1e-12
            r = reach_radius(
                p, ow.dt, ow.v_max, ow.wind, ow.cross, ow.corridor, ow.later, k, eps, ow.window_s, rest_s=ow.rest
            )
            # TrafficEngine._reach_half: (R + cs) (1 + 1e-9) + 1, cs the fleet column's safety distance.
            with np.errstate(invalid="ignore", over="ignore"):
                cs = c_own * SPHERE_SCALE_HI * k * (1.0 + _REL) + 1e-9
                half = np.where(np.isfinite(r) & np.isfinite(k), ((r + cs) * (1.0 + 1e-9) + 1.0) * (1.0 + _REL), np.inf)
            top = float(half.max(initial=0.0))
            need = (p.cluster_m + _SQRT2 * 2.0 * top) * (1.0 + _REL) + 2.0 * _ABS_M
            if need <= radius or not math.isfinite(need):
                break
            radius = max(2.0 * radius, need)
        else:
            need = math.inf
        if not math.isfinite(need):
            radius = math.inf
            half = np.full(ow.lon.size, np.inf)
        own = radius + float(ahead.max(initial=0.0))
        return cls(p, radius, half, unit, own * (1.0 + _REL) + 1.0, lat_hi_rad)

    def fleet_near(self, members: Sequence[NDArray[np.intp]], origins_unit: Array) -> tuple[BoolArray, Array, Array]:
        """(G, N): per group (its boats ``members[c]``, its frame's origin ``origins_unit[c]``) the fleet boats
        that may be near one of its boats (their reach squares not provably apart), its own boats included;
        and per group ``r_c`` and ``H_c`` (for :meth:`ais_near`)."""
        n = self.unit.shape[0]
        g = len(members)
        out = np.ones((g, n), dtype=bool)
        r_all = np.full(g, np.inf)
        h_all = np.full(g, np.inf)
        if not math.isfinite(self.radius_m) or g == 0:
            return out, r_all, h_all
        rho = gc_m(origins_unit, self.unit)
        # Every group at once (the same float operations per entry as one group at a time): r_c and H_c as
        # maxima over its boats (0 for none), then each row's limit.
        sizes = np.array([m.size for m in members], dtype=np.intp)
        rows = np.repeat(np.arange(g), sizes)
        cols = np.concatenate(members) if g else np.zeros(0, dtype=np.intp)
        some = np.flatnonzero(sizes)
        if some.size:
            starts = (np.cumsum(sizes) - sizes)[some]
            r_all[some] = np.maximum(np.maximum.reduceat(rho[rows, cols], starts), 0.0)
            h_all[some] = np.maximum(np.maximum.reduceat(self.half[cols], starts), 0.0)
        r_all[sizes == 0] = 0.0
        h_all[sizes == 0] = 0.0
        with np.errstate(invalid="ignore"):
            limit = (r_all[:, None] + _SQRT2 * (h_all[:, None] + self.half[None, :])) * (1.0 + _REL) + _ABS_M
            np.logical_not(rho > limit, out=out)
        out[rows, cols] = True
        return out, r_all, h_all

    def ais_near(self, fixes: FixTable, origin: tuple[float, float], r_c: float, h_c: float) -> BoolArray:
        """(C,) the contacts of ``fixes`` whose boxes over the horizon (grown by their safety distance) may
        meet a box of a group's boats (``r_c``, ``h_c``: :meth:`fleet_near`) in a frame at ``origin`` (lon, lat
        radians)."""
        if not math.isfinite(self.radius_m + r_c + h_c):
            return np.ones(len(fixes), dtype=bool)
        low, safety = self._ais_extent(fixes, origin)
        with np.errstate(invalid="ignore"):
            limit = (r_c + _SQRT2 * (h_c + safety)) * (1.0 + _REL) + _ABS_M
            out: BoolArray = ~(low > limit)
        return out

    def ais_reach_m(self, fixes: FixTable, radius_m: float) -> float:
        """A bound, over every contact of ``fixes`` whose fixes all lie within ``radius_m`` of a group's origin,
        of how much nearer to that origin than its nearest fix its box (grown by its safety distance) reaches,
        for one test per group (:meth:`common.traffic.openwater.OpenWater.select`'s cap): a contact may be near
        a group only if a fix of it is within ``r_c + sqrt 2 H_c`` plus this."""
        if len(fixes) == 0:
            return 0.0
        if not math.isfinite(radius_m + self.radius_m):
            return math.inf
        e, _, d, safety = self._fix_extents(fixes, np.full(fixes.owner.size, radius_m), self.lat_hi)
        per_fix = e + d + safety[fixes.owner]
        out = float(per_fix.max()) * _SQRT2 * (1.0 + _REL) + _ABS_M
        return out if math.isfinite(out) else math.inf

    def _ais_extent(self, fixes: FixTable, origin: tuple[float, float]) -> tuple[Array, Array]:
        """(C,) per contact the lowest distance from the origin of its box over the horizon, ``rho_first -
        sqrt 2 (E + D)``, and its safety distance's bound."""
        lon0, lat0 = origin
        u0 = unit_vectors(np.array([[lon0, lat0]], dtype=np.float64))
        rho = gc_m(u0, fixes.unit)[0]
        e, _, d, safety = self._fix_extents(fixes, rho, abs(lat0))
        # Per contact: its first fix's distance, the largest extent plus spread over its fixes.
        starts = self._fixed_parts(fixes)[4]
        spread = np.maximum.reduceat(e + d, starts) if starts.size else np.zeros(0)
        low = np.full(len(fixes), -np.inf)
        with np.errstate(invalid="ignore"):
            low[fixes.owner[starts]] = np.where(np.isfinite(spread), rho[starts] - _SQRT2 * spread, -np.inf)
        return low, safety

    def _fix_extents(self, fixes: FixTable, rho: Array, lat_abs: float) -> tuple[Array, NDArray[np.intp], Array, Array]:
        """Per fix (distances ``rho`` from the origin): ``E_f`` (its box over the horizon within ``E_f`` per axis
        of its map position), the index of its contact's first fix, ``D_f`` (a bound on the map distance
        from that first fix), and per contact the bound of its safety distance (all map metres)."""
        rho_up = rho * (1.0 + _REL) + _ABS_M
        span, once, first, gc, starts, c = self._fixed_parts(fixes)
        with np.errstate(invalid="ignore", over="ignore"):
            # frame_boxes' radius of the region the vessel can reach, bounded above.
            radius = ((rho_up + fixes.swing2 + fixes.s_hi_map * span) * (1.0 + _REL) + 1.0) * (1.0 + _REL)
            eps, k = frame_distortion(_fin(radius), lat_abs)
            k = k * (1.0 + _REL)
            grow = np.where(np.isfinite(eps), eps * (1.0 + _REL), 1.0 + k)
            e = (k * fixes.r_pos0 + 1e-6 + fixes.s_hi_map * (1.0 + grow) * span) * (1.0 + _REL) + 1.0
            e = np.where(np.isfinite(e), e, np.inf)
            # A first fix is at its own distance 0: the length scale only for the later fixes (elementwise: the
            # same floats as over every fix).
            d = np.zeros(once.size)
            later = np.flatnonzero(~once)
            if later.size:
                k_d = length_scale(_fin(rho_up[later] + rho_up[first[later]] + gc[later])) * (1.0 + _REL)
                d[later] = k_d * gc[later]
            # safety_distance_m at the contact's radius or the engine's own radius, the larger.
            r_max = np.full(len(fixes), np.inf)
            if starts.size:
                r_max[fixes.owner[starts]] = np.maximum.reduceat(radius, starts)
            k_s = length_scale(_fin(np.maximum(r_max, self.own_radius_m))) * (1.0 + _REL)
            safety = np.where(np.isfinite(k_s) & np.isfinite(c), c * k_s + 1e-6, np.inf)
        return e, first, d, safety

    def _fixed_parts(
        self, fixes: FixTable
    ) -> tuple[Array, BoolArray, NDArray[np.intp], Array, NDArray[np.intp], Array]:
        """Per fix its span to the horizon's end, whether it is its contact's first, the index of that first
        fix and its great-circle distance from it (rounded up); the first fixes' indices; per contact the
        safety distance's factor before the length scale (:meth:`_fix_extents`)."""
        if self._fixed is not None and self._fixed[0] is fixes:
            return self._fixed[1]
        p = self.params
        now = fixes.t_s
        with np.errstate(invalid="ignore", over="ignore"):
            span = np.maximum(now + p.horizon_s, fixes.t_hi) - np.minimum(now, fixes.t_lo)
            once = np.ones(fixes.owner.size, dtype=bool)
            once[1:] = fixes.owner[1:] != fixes.owner[:-1]
            first = np.maximum.accumulate(np.where(once, np.arange(once.size), 0))
            # The map distance between two fixes: at most the length scale along the great circle between them
            # (within the larger distance plus their own of the origin) times their great-circle distance.
            chord = np.linalg.norm(fixes.unit - fixes.unit[first], axis=1)
            gc = 2.0 * RHO_M * np.arcsin(np.minimum(chord / 2.0, 1.0)) * (1.0 + _REL) + 1e-3
            starts = np.flatnonzero(once)
            c = (fixes.extent_m + p.own_extent_m + p.margin_m) * SPHERE_SCALE_HI * (1.0 + _REL)
        parts = (span, once, first, gc, starts, c)
        self._fixed = (fixes, parts)
        return parts
