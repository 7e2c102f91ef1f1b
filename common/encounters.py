"""Encounter events: the closest point of approach (CPA) of every pair of vessels that came within a range.

What MOOS-IvP's ``uFldCollisionDetect`` gives its users, for our fleet: per pair (one of our boats with another
boat, or with an AIS contact; contacts with each other are not our business) that comes within
``encounter_m``, one event when the range starts opening again after its minimum, with the CPA's distance,
time and geometry, ranked ``collision`` / ``near_miss`` / ``encounter`` by ``collision_m`` / ``near_miss_m`` /
``encounter_m`` (docs/encounters.md).

Frame: a local flat frame, x East and y North in metres (the simulator's scenario plane, or the traffic
service's tangent plane); headings and courses are compass degrees clockwise from North in that frame.

Between two observations of a pair the relative position is taken to move on a straight segment, and the CPA
is the closest point of that segment to the origin (:func:`segment_cpa`): exact for two vessels on straight
tracks at constant speeds whatever the sampling, so an AIS-rate observation (every few seconds) does not miss a
fast crossing's minimum between two fixes.

Hysteresis (why one event per encounter): a noisy range (GNSS noise of a few metres on both vessels) jitters
around its minimum. A pair's encounter starts when the range comes within ``encounter_m`` *and* at least
``opening_m`` below the largest range since the previous event; it ends, and its event is emitted, when the
range has opened ``opening_m`` beyond the minimum (``end`` says whether it was then beyond ``encounter_m``:
``left``, the pair crossed the encounter range between two updates). A range within ``opening_m / 2``
of the true one (errors below ``opening_m / 4`` on each vessel) can neither end an encounter early nor start
a new one.

Pure: time is an argument, no I/O, no clock.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Final, Literal

import numpy as np
from numpy.typing import NDArray

from common.errors import InvalidArgumentError
from common.frames import wrap_360, wrap_lon_deg
from common.geodesy import enu_from_lonlat, lonlat_from_enu
from common.messages import EncounterEvent, EncounterVessel
from common.validate import check_fields

__all__ = [
    "DEFAULT_COLLISION_M",
    "DEFAULT_ENCOUNTER_M",
    "DEFAULT_NEAR_MISS_M",
    "DEFAULT_OPENING_M",
    "Encounter",
    "EncounterParams",
    "EncounterTracker",
    "End",
    "Fleet",
    "Passed",
    "Rank",
    "Report",
    "VesselAtCpa",
    "VesselKind",
    "fleet_from_reports",
    "latlon_in_plane",
    "passed",
    "rank",
    "relative_bearing_deg",
    "segment_cpa",
    "to_event",
]

Array = NDArray[np.float64]
Rank = Literal["collision", "near_miss", "encounter"]
Passed = Literal["ahead", "astern", "alongside"]
VesselKind = Literal["boat", "contact"]
#: Why an event was emitted: the range opened after its minimum (within the encounter range, or beyond it:
#: "left"), one of the
#: two was not observed for ``stale_s``, or the run ended (:meth:`EncounterTracker.flush`).
End = Literal["opened", "left", "lost", "ended"]

#: Antenna-to-antenna distance under which hulls may touch: half a 20 m ship's length (the simulator's default
#: traffic hull) plus a few metres of our own boat: the reference points are GNSS antennas, not hull outlines.
DEFAULT_COLLISION_M: Final = 10.0
#: A near miss: inside the traffic service's default safety distance scale (its boxes keep ~100 m of margin);
#: noteworthy, should be rare.
DEFAULT_NEAR_MISS_M: Final = 100.0
#: An encounter: within the range where avoidance is likely in play (the traffic service acts on ships a few
#: km away); the same 1 km the demo's end table used for its closest approaches.
DEFAULT_ENCOUNTER_M: Final = 1000.0
#: Opening beyond the minimum that ends an encounter: the range between two GNSS fixes with errors of up to
#: 7.5 m each jitters by less than 30 m peak to peak, so it neither ends an encounter early nor starts a new one.
DEFAULT_OPENING_M: Final = 30.0

_MAX_CHUNK: Final = 200_000  # pair distances computed per numpy block (bounded memory at fleet scale)


@dataclass(frozen=True, kw_only=True, slots=True)
class EncounterParams:
    """The ranges (metres) and timings (seconds) of the event logic (see the module docstring).

    ``watch_margin_m``: after its event a pair keeps its state (the largest range since) until it is beyond
    ``encounter_m + watch_margin_m``; it must be at least ``opening_m`` so that dropping that state never
    loses the hysteresis. Pairs are examined from that range plus twice the largest move of any vessel since
    the previous update, so that a fast crossing between two sparse samples is never missed. ``stale_s``: a
    pair one of whose vessels is not observed for that long is closed (its event emitted with
    ``end="lost"``).

    Raises:
        InvalidArgumentError: naming the argument, unless 0 < collision_m <= near_miss_m <= encounter_m,
            opening_m > 0, watch_margin_m >= opening_m and stale_s > 0.
    """

    encounter_m: float = DEFAULT_ENCOUNTER_M
    near_miss_m: float = DEFAULT_NEAR_MISS_M
    collision_m: float = DEFAULT_COLLISION_M
    opening_m: float = DEFAULT_OPENING_M
    watch_margin_m: float = 500.0
    stale_s: float = 60.0

    def __post_init__(self) -> None:
        check_fields(
            self, positive=("encounter_m", "near_miss_m", "collision_m", "opening_m", "watch_margin_m", "stale_s")
        )
        if self.near_miss_m > self.encounter_m:
            raise InvalidArgumentError("near_miss_m", f"must be <= encounter_m {self.encounter_m!r}")
        if self.collision_m > self.near_miss_m:
            raise InvalidArgumentError("collision_m", f"must be <= near_miss_m {self.near_miss_m!r}")
        # A pair dropped from the watch must have opened by opening_m, or hysteresis would be lost with it.
        if self.watch_margin_m < self.opening_m:
            raise InvalidArgumentError("watch_margin_m", f"must be >= opening_m {self.opening_m!r}")


def rank(distance_m: float, params: EncounterParams) -> Rank | None:
    """The rank of a CPA at ``distance_m``: collision, near miss, encounter, or None beyond ``encounter_m``.
    Monotone: a closer CPA never ranks lower."""
    if distance_m <= params.collision_m:
        return "collision"
    if distance_m <= params.near_miss_m:
        return "near_miss"
    if distance_m <= params.encounter_m:
        return "encounter"
    return None


def segment_cpa(d0: tuple[float, float], d1: tuple[float, float]) -> tuple[float, float]:
    """Closest point to the origin of the segment from ``d0`` to ``d1`` (relative positions, metres).

    Returns ``(s, distance_m)`` with ``s`` in [0, 1] the fraction of the segment where the minimum lies (the
    earliest such point when the segment is degenerate). For two straight tracks at constant speeds sampled at
    t0 and t1 this is the exact CPA over [t0, t1] (at t0 + s (t1 - t0)).
    """
    x0, y0 = d0
    wx, wy = d1[0] - x0, d1[1] - y0
    ww = wx * wx + wy * wy
    s = 0.0 if ww <= 0.0 else min(1.0, max(0.0, -(x0 * wx + y0 * wy) / ww))
    return s, math.hypot(x0 + s * wx, y0 + s * wy)


def relative_bearing_deg(heading_deg: float, dx_m: float, dy_m: float) -> float:
    """Bearing of the point (dx East, dy North) from a vessel heading ``heading_deg``, relative to its bow:
    degrees clockwise in [0, 360) (0 dead ahead, 90 starboard beam, 180 astern, 270 port beam)."""
    absolute = math.degrees(math.atan2(dx_m, dy_m))
    return wrap_360(absolute - heading_deg)


def passed(heading_deg: float, dx_m: float, dy_m: float, wx_mps: float, wy_mps: float) -> Passed:
    """Where the other vessel crossed this vessel's heading line: ``ahead`` (across its bow), ``astern``, or
    ``alongside`` (the relative track parallel to the heading: head-on, overtaking, or no relative motion).

    ``(dx, dy)`` is the other's position relative to this vessel (metres East/North), ``(wx, wy)`` its
    velocity relative to this vessel (m/s). As a radar's bow-crossing range, the crossing is that of the
    relative track (the line through d along w) with the heading line, in this vessel's frame at the CPA.
    """
    h = math.radians(heading_deg)
    fx, fy = math.sin(h), math.cos(h)  # forward
    along, across = dx_m * fx + dy_m * fy, dx_m * fy - dy_m * fx
    w_along, w_across = wx_mps * fx + wy_mps * fy, wx_mps * fy - wy_mps * fx
    w = math.hypot(wx_mps, wy_mps)
    if w == 0.0 or abs(w_across) <= 1e-6 * w:
        return "alongside"
    crossing_along_m = along - w_along * across / w_across
    return "ahead" if crossing_along_m >= 0.0 else "astern"


@dataclass(frozen=True, kw_only=True, slots=True)
class Fleet:
    """Every vessel observed at one time: the first ``n_boats`` are our boats, the rest AIS contacts.

    ``ids`` are unique per kind (boat ids; contacts by MMSI as text), ``xy_m`` (N, 2) positions and ``v_mps``
    (N, 2) velocities (East, North), ``heading_deg`` (N,) compass headings with NaN where unknown, ``names``
    and ``mmsis`` as known (empty / None otherwise).
    """

    ids: Sequence[str]
    n_boats: int
    xy_m: Array
    v_mps: Array
    heading_deg: Array
    names: Sequence[str] = ()
    mmsis: Sequence[int | None] = ()

    def __post_init__(self) -> None:
        n = len(self.ids)
        if not 0 <= self.n_boats <= n:
            raise InvalidArgumentError("n_boats", f"must be in [0, {n}] (got {self.n_boats!r})")
        for name, arr, shape in (
            ("xy_m", self.xy_m, (n, 2)),
            ("v_mps", self.v_mps, (n, 2)),
            ("heading_deg", self.heading_deg, (n,)),
        ):
            if np.shape(arr) != shape:
                raise InvalidArgumentError(name, f"must have shape {shape} (got {np.shape(arr)})")
        if not (np.isfinite(self.xy_m).all() and np.isfinite(self.v_mps).all()):
            raise InvalidArgumentError("xy_m", "positions and velocities must be finite")
        for name, seq in (("names", self.names), ("mmsis", self.mmsis)):
            if seq and len(seq) != n:
                raise InvalidArgumentError(name, f"must be empty or have {n} items (got {len(seq)})")
        keys = {(i < self.n_boats, x) for i, x in enumerate(self.ids)}
        if len(keys) != n:
            raise InvalidArgumentError("ids", "must be unique per kind (boats, contacts)")


@dataclass(frozen=True, kw_only=True, slots=True)
class VesselAtCpa:
    """One vessel of an encounter at its CPA: position (interpolated between the samples around it), velocity,
    heading, and the other vessel seen from it (``bearing_deg`` relative to its bow, ``other_passed``; None
    without a known heading)."""

    kind: VesselKind
    id: str
    name: str
    mmsi: int | None
    x_m: float
    y_m: float
    vx_mps: float
    vy_mps: float
    heading_deg: float | None
    bearing_deg: float | None
    other_passed: Passed | None


@dataclass(frozen=True, kw_only=True, slots=True)
class Encounter:
    """One encounter's event: ``a`` is always one of our boats (for two boats, the one with the smaller id)."""

    t_s: float  # when the event was emitted
    t_cpa_s: float
    distance_m: float
    relative_speed_mps: float
    rank: Rank
    end: End
    a: VesselAtCpa
    b: VesselAtCpa


@dataclass(frozen=True, slots=True)
class _Sample:
    t_s: float
    ia: int  # row in the fleet of that update
    ib: int
    fleet: Fleet


@dataclass(slots=True)
class _Pair:
    last: _Sample
    active: bool = False
    max_since_m: float = math.inf
    best: tuple[float, float, float, _Sample, _Sample] | None = None  # (distance, t_cpa, s, before, after)


PairKey = tuple[str, str, str]  # (boat id a, kind of b, id of b)


@dataclass
class EncounterTracker:
    """The per-pair state machine of the module docstring. Feed :meth:`update` in increasing time."""

    params: EncounterParams = field(default_factory=EncounterParams)
    _pairs: dict[PairKey, _Pair] = field(default_factory=dict)
    _t_s: float = -math.inf
    _prev: Fleet | None = None  # the previous update: the start of every pair's segment without a state
    _prev_index: dict[tuple[bool, str], int] = field(default_factory=dict)
    _prev_t: float = -math.inf

    @property
    def watched(self) -> int:
        """Pairs whose state is kept now."""
        return len(self._pairs)

    def update(self, t_s: float, fleet: Fleet) -> list[Encounter]:
        """Observe every vessel at ``t_s`` (seconds); returns the events that ended with this observation.

        Cost: one numpy pass over the (boats x vessels) ranges; Python work only for the pairs within
        ``encounter_m`` (or in an encounter, or since their event until they are beyond the watch range).

        Raises:
            InvalidArgumentError: ``t_s`` not finite or not after the previous update's.
        """
        if not math.isfinite(t_s) or t_s <= self._t_s:
            raise InvalidArgumentError("t_s", f"must be finite and after the previous update {self._t_s!r}")
        self._t_s = t_s
        p = self.params
        n = fleet.n_boats
        index = {(i < n, x): i for i, x in enumerate(fleet.ids)}
        prev, prev_index = self._prev, self._prev_index
        prow = np.array([prev_index.get((i < n, x), -1) for i, x in enumerate(fleet.ids)], dtype=np.intp)
        # A pair whose segment starts within the watch range must be examined too: its range now is at most
        # the watch range plus twice the largest move of any vessel since the previous update.
        moved = prow >= 0
        reach_m = 0.0
        if prev is not None and moved.any():
            step = np.asarray(fleet.xy_m)[moved] - np.asarray(prev.xy_m)[prow[moved]]
            reach_m = 2.0 * float(np.max(np.hypot(step[:, 0], step[:, 1])))
        ia, ib = self._near_pairs(fleet, p.encounter_m + p.watch_margin_m + reach_m)
        seg = self._segment_minima(fleet, ia, ib, prev, prow)
        rows: dict[PairKey, tuple[int, int]] = {}
        for k in np.flatnonzero(seg <= p.encounter_m).tolist():
            i, j = int(ia[k]), int(ib[k])
            rows[self._key(fleet, i, j)] = (i, j)
        for key in self._pairs.keys() - rows.keys():  # pairs with a state that are not within range now
            i_a = index.get((True, key[0]))
            i_b = index.get((key[1] == "boat", key[2]))
            if i_a is not None and i_b is not None:
                rows[key] = (i_a, i_b)
        events: list[Encounter] = []
        for key, (i, j) in rows.items():
            pair = self._pairs.get(key)
            before = None if pair is None else pair.last
            if pair is None and prev is not None:
                pi = prev_index.get((True, key[0]))
                pj = prev_index.get((key[1] == "boat", key[2]))
                if pi is not None and pj is not None:
                    before = _Sample(self._prev_t, pi, pj, prev)
            ev = self._step(key, _Sample(t_s, i, j, fleet), before)
            if ev is not None:
                events.append(ev)
        for key in [k for k, pair in self._pairs.items() if t_s - pair.last.t_s > p.stale_s]:
            pair = self._pairs.pop(key)
            if pair.active:
                events.append(self._emit(pair, t_s, "lost"))
        self._prev, self._prev_index, self._prev_t = fleet, index, t_s
        return events

    def flush(self, t_s: float) -> list[Encounter]:
        """Emit every encounter still under way (``end="ended"``), e.g. when a run stops; forget every pair."""
        events = [self._emit(pair, t_s, "ended") for pair in self._pairs.values() if pair.active]
        self._pairs.clear()
        self._prev, self._prev_index = None, {}
        return events

    # -- internals --------------------------------------------------------------------------------------
    @staticmethod
    def _key(fleet: Fleet, ia: int, ib: int) -> PairKey:
        return (fleet.ids[ia], "boat" if ib < fleet.n_boats else "contact", fleet.ids[ib])

    @staticmethod
    def _near_pairs(fleet: Fleet, watch_m: float) -> tuple[NDArray[np.intp], NDArray[np.intp]]:
        """Pairs (boat i, vessel j) within ``watch_m`` now; boat pairs once, the smaller id as ``a``."""
        n, total = fleet.n_boats, len(fleet.ids)
        empty = np.zeros(0, dtype=np.intp)
        if n == 0 or total < 2:
            return empty, empty
        xy = np.asarray(fleet.xy_m, dtype=np.float64)
        order = np.full(total, -1, dtype=np.intp)  # rank of each boat's id; -1 for contacts
        order[np.argsort(np.asarray(fleet.ids[:n], dtype=object))] = np.arange(n)
        w2 = watch_m * watch_m
        out_a, out_b = [], []
        step = max(1, _MAX_CHUNK // total)
        for lo in range(0, n, step):
            hi = min(n, lo + step)
            d = xy[None, :, :] - xy[lo:hi, None, :]
            near = (d[..., 0] ** 2 + d[..., 1] ** 2) <= w2
            # A boat pair once: from the boat whose id ranks first (this also drops a boat with itself).
            near[:, :n] &= order[None, :n] > order[lo:hi, None]
            ii, jj = np.nonzero(near)
            out_a.append(ii + lo)
            out_b.append(jj)
        return np.concatenate(out_a).astype(np.intp), np.concatenate(out_b).astype(np.intp)

    @staticmethod
    def _segment_minima(
        fleet: Fleet,
        ia: NDArray[np.intp],
        ib: NDArray[np.intp],
        prev: Fleet | None,
        prow: NDArray[np.intp],
    ) -> Array:
        """:func:`segment_cpa` of every pair from the previous update to this one, vectorised (the range now
        for pairs not both in the previous update)."""
        xy = np.asarray(fleet.xy_m, dtype=np.float64)
        d1 = xy[ib] - xy[ia]
        seg: Array = np.hypot(d1[:, 0], d1[:, 1])
        if prev is None or ia.size == 0:
            return seg
        pa, pb = prow[ia], prow[ib]
        ok = (pa >= 0) & (pb >= 0)
        pxy = np.asarray(prev.xy_m, dtype=np.float64)
        d0 = pxy[pb[ok]] - pxy[pa[ok]]
        w = d1[ok] - d0
        ww = (w * w).sum(axis=1)
        s = np.where(ww > 0.0, np.clip(-(d0 * w).sum(axis=1) / np.where(ww > 0.0, ww, 1.0), 0.0, 1.0), 0.0)
        c = d0 + s[:, None] * w
        seg[ok] = np.hypot(c[:, 0], c[:, 1])
        return seg

    def _step(self, key: PairKey, now: _Sample, before: _Sample | None) -> Encounter | None:
        p = self.params
        d_now = _rel(now)
        r_now = math.hypot(*d_now)
        prev = now if before is None else before
        s, seg_m = (0.0, r_now) if before is None else segment_cpa(_rel(before), d_now)
        t_seg = prev.t_s + s * (now.t_s - prev.t_s)
        pair = self._pairs.get(key)
        if pair is None:
            if seg_m > p.encounter_m:
                return None  # a pair out of range without a history needs no state
            pair = self._pairs[key] = _Pair(last=now)
        event = None
        if not pair.active:
            if seg_m <= p.encounter_m and seg_m <= pair.max_since_m - p.opening_m:
                pair.active, pair.best = True, (seg_m, t_seg, s, prev, now)
        elif pair.best is not None and seg_m < pair.best[0]:
            pair.best = (seg_m, t_seg, s, prev, now)
        if pair.active and pair.best is not None:
            if r_now >= pair.best[0] + p.opening_m:
                event = self._emit(pair, now.t_s, "left" if r_now > p.encounter_m else "opened")
                pair.max_since_m = r_now
        else:
            pair.max_since_m = max(pair.max_since_m, r_now)
        pair.last = now
        if not pair.active and r_now > p.encounter_m + p.watch_margin_m:
            del self._pairs[key]
        return event

    def _emit(self, pair: _Pair, t_s: float, end: End) -> Encounter:
        assert pair.best is not None
        distance, t_cpa, s, before, after = pair.best
        pair.active, pair.best = False, None
        near = before if s <= 0.5 else after  # velocities and headings of the sample nearer the CPA
        fa = _vessel(before, after, s, near, a=True)
        fb = _vessel(before, after, s, near, a=False)
        dx, dy = fb[0] - fa[0], fb[1] - fa[1]
        wx, wy = fb[2] - fa[2], fb[3] - fa[3]
        rk = rank(distance, self.params)
        assert rk is not None
        return Encounter(
            t_s=t_s,
            t_cpa_s=t_cpa,
            distance_m=distance,
            relative_speed_mps=math.hypot(wx, wy),
            rank=rk,
            end=end,
            a=_at_cpa(near, a=True, pos=fa, d=(dx, dy), w=(wx, wy)),
            b=_at_cpa(near, a=False, pos=fb, d=(-dx, -dy), w=(-wx, -wy)),
        )


def _rel(sample: _Sample) -> tuple[float, float]:
    xy = sample.fleet.xy_m
    return float(xy[sample.ib, 0] - xy[sample.ia, 0]), float(xy[sample.ib, 1] - xy[sample.ia, 1])


def _vessel(before: _Sample, after: _Sample, s: float, near: _Sample, *, a: bool) -> tuple[float, float, float, float]:
    i0 = before.ia if a else before.ib
    i1 = after.ia if a else after.ib
    p0, p1 = before.fleet.xy_m[i0], after.fleet.xy_m[i1]
    v = near.fleet.v_mps[near.ia if a else near.ib]
    return (
        float(p0[0] + s * (p1[0] - p0[0])),
        float(p0[1] + s * (p1[1] - p0[1])),
        float(v[0]),
        float(v[1]),
    )


def _at_cpa(
    near: _Sample,
    *,
    a: bool,
    pos: tuple[float, float, float, float],
    d: tuple[float, float],
    w: tuple[float, float],
) -> VesselAtCpa:
    fleet = near.fleet
    i = near.ia if a else near.ib
    h = float(fleet.heading_deg[i])
    heading = None if math.isnan(h) else wrap_360(h)
    return VesselAtCpa(
        kind="boat" if i < fleet.n_boats else "contact",
        id=fleet.ids[i],
        name=fleet.names[i] if fleet.names else "",
        mmsi=fleet.mmsis[i] if fleet.mmsis else None,
        x_m=pos[0],
        y_m=pos[1],
        vx_mps=pos[2],
        vy_mps=pos[3],
        heading_deg=heading,
        bearing_deg=None if heading is None else relative_bearing_deg(heading, *d),
        other_passed=None if heading is None else passed(heading, d[0], d[1], w[0], w[1]),
    )


def _wire_vessel(v: VesselAtCpa, latlon_deg: Callable[[float, float], tuple[float, float]]) -> EncounterVessel:
    lat, lon = latlon_deg(v.x_m, v.y_m)
    sog = math.hypot(v.vx_mps, v.vy_mps)
    # A course over ground means nothing below a few cm/s (the vessel drifts or lies at anchor).
    cog = wrap_360(math.degrees(math.atan2(v.vx_mps, v.vy_mps))) if sog > 0.05 else None
    return EncounterVessel(
        kind=v.kind,
        id=v.id,
        name=v.name[:64],
        mmsi=v.mmsi,
        lat_deg=min(90.0, max(-90.0, lat)),
        lon_deg=min(180.0, max(-180.0, lon)),
        sog_mps=sog,
        cog_deg=cog,
        heading_deg=v.heading_deg,
        bearing_deg=v.bearing_deg,
        other_passed=v.other_passed,
    )


def to_event(
    encounter: Encounter, *, source: str, latlon_deg: Callable[[float, float], tuple[float, float]]
) -> EncounterEvent:
    """The wire message of ``encounter``; ``latlon_deg(x_m, y_m)`` maps the local frame to WGS84 degrees.

    Raises:
        pydantic.ValidationError: for values outside the wire schema (e.g. times beyond its range).
    """
    return EncounterEvent(
        source=source,
        t=encounter.t_s,
        t_cpa=encounter.t_cpa_s,
        rank=encounter.rank,
        end=encounter.end,
        distance_m=encounter.distance_m,
        relative_speed_mps=encounter.relative_speed_mps,
        a=_wire_vessel(encounter.a, latlon_deg),
        b=_wire_vessel(encounter.b, latlon_deg),
    )


@dataclass(frozen=True, kw_only=True, slots=True)
class Report:
    """The latest report of one vessel as received (a boat's status, an AIS contact): WGS84 degrees, its
    time ``t_s``, course and speed over ground (None when not reported), heading (None when unknown)."""

    kind: VesselKind
    id: str
    t_s: float
    lat_deg: float
    lon_deg: float
    sog_mps: float | None
    cog_deg: float | None
    heading_deg: float | None = None
    name: str = ""
    mmsi: int | None = None


def fleet_from_reports(
    t_s: float, reports: Sequence[Report], *, origin_lonlat_rad: tuple[float, float], max_age_s: float = 60.0
) -> Fleet:
    """The fleet at ``t_s`` from the latest reports, in the tangent plane at ``origin_lonlat_rad``.

    Each position is dead-reckoned from its report's time to ``t_s`` on its reported course and speed (a
    vessel without both is taken as still); reports older than ``max_age_s`` (or from the future by more than
    that) are left out: a vessel not heard for a minute is not where it was. Boats come first, as
    :class:`Fleet` requires. The heading is the reported one, else the course when moving.
    """
    kept = sorted((r for r in reports if abs(t_s - r.t_s) <= max_age_s), key=lambda r: (r.kind != "boat", r.kind, r.id))
    n = len(kept)
    if n == 0:
        z = np.zeros((0, 2))
        return Fleet(ids=[], n_boats=0, xy_m=z, v_mps=z.copy(), heading_deg=np.zeros(0))
    ll = np.radians(np.array([[r.lon_deg, r.lat_deg] for r in kept], dtype=np.float64))
    xy = np.asarray(enu_from_lonlat(np.asarray(origin_lonlat_rad, dtype=np.float64), ll), dtype=np.float64)
    v = np.zeros((n, 2))
    heading = np.full(n, np.nan)
    for k, r in enumerate(kept):
        if r.sog_mps is not None and r.cog_deg is not None:
            c = math.radians(r.cog_deg)
            v[k] = (r.sog_mps * math.sin(c), r.sog_mps * math.cos(c))
        if r.heading_deg is not None:
            heading[k] = r.heading_deg
        elif r.cog_deg is not None and r.sog_mps is not None and r.sog_mps > 0.05:
            heading[k] = r.cog_deg
    dt = np.array([t_s - r.t_s for r in kept], dtype=np.float64)
    return Fleet(
        ids=[r.id for r in kept],
        n_boats=sum(1 for r in kept if r.kind == "boat"),
        xy_m=xy + v * dt[:, None],
        v_mps=v,
        heading_deg=heading,
        names=[r.name for r in kept],
        mmsis=[r.mmsi for r in kept],
    )


def latlon_in_plane(origin_lonlat_rad: tuple[float, float]) -> Callable[[float, float], tuple[float, float]]:
    """``(x_m, y_m) -> (lat_deg, lon_deg)`` in the tangent plane at ``origin_lonlat_rad`` (for :func:`to_event`)."""
    origin = np.asarray(origin_lonlat_rad, dtype=np.float64)

    def latlon_deg(x_m: float, y_m: float) -> tuple[float, float]:
        lon, lat = np.asarray(lonlat_from_enu(origin, np.array([x_m, y_m], dtype=np.float64))).tolist()
        return math.degrees(lat), wrap_lon_deg(math.degrees(lon))

    return latlon_deg
