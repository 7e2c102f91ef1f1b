"""The demo's live progress table and its end-of-run metrics, computed from the BoatStatus stream.

Pure: the demo (``services/demo/app.py``) feeds statuses in (:meth:`FleetBoard.add`) and writes the lines the
``render_*`` functions return. Times are the statuses' own ``t`` (simulation seconds), so metrics do not depend on
how fast the demo ran.

Metrics of one boat (:class:`BoatMetrics`):

- ``distance_m``: the length of its track. Statuses carry GPS fixes with noise (metres) at up to 10 Hz while
  the boat moves ~0.2 m between fixes; summing every hop would add mostly noise. The track is therefore
  sampled: a new vertex is taken once the boat is ``min_hop_m`` (default 20 m, well above the noise) away
  from the previous vertex. This underestimates a path by at most its curvature within one hop.
- ``rms_e_m``/``max_e_m``: root mean square and maximum of the cross-track error |e| while following a line
  (mode ``follow``), time-weighted by the interval to the next status (intervals capped at ``max_gap_s`` so
  an outage does not weigh one stale sample).
- ``in_corridor_pct``: the share of that time with |e| <= the corridor half-width r.
- ``tacks``: changes of the favoured tack q (the paper's Step 2) while following.
- ``legs_done``: legs completed: the current leg index, or every leg once the boat reports ``done``.

The encounters and verdicts of the run have their own tallies, next to the other closest-approach figures:
:mod:`common.approaches`.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass, field
from typing import Protocol

__all__ = [
    "BoatMetrics",
    "BoatTrack",
    "FleetBoard",
    "StatusLike",
    "render_metrics",
    "render_progress",
]

DistanceFn = Callable[[tuple[float, float], tuple[float, float]], float]


class StatusLike(Protocol):
    """The fields of :class:`common.messages.BoatStatus` used here."""

    @property
    def boat_id(self) -> str: ...
    @property
    def t(self) -> float: ...
    @property
    def lat_deg(self) -> float: ...
    @property
    def lon_deg(self) -> float: ...
    @property
    def sog_mps(self) -> float: ...
    @property
    def mode(self) -> str: ...
    @property
    def leg_index(self) -> int: ...
    @property
    def cross_track_m(self) -> float: ...
    @property
    def tack(self) -> int: ...


def _geodesy_distance(p: tuple[float, float], q: tuple[float, float]) -> float:
    from common.geodesy import distance_m

    return float(distance_m(p, q))


@dataclass(frozen=True, kw_only=True)
class BoatMetrics:
    """End-of-run figures of one boat (see the module docstring for definitions)."""

    boat_id: str
    legs_total: int
    legs_done: int
    done: bool
    distance_m: float
    rms_e_m: float
    max_e_m: float
    in_corridor_pct: float
    tacks: int
    follow_time_s: float
    statuses: int


@dataclass
class BoatTrack:
    """Accumulates one boat's statuses. ``legs_total`` and ``corridor_m`` come from its mission."""

    boat_id: str
    legs_total: int
    corridor_m: float = 50.0
    min_hop_m: float = 20.0
    max_gap_s: float = 5.0
    distance_fn: DistanceFn = _geodesy_distance
    last: StatusLike | None = None
    statuses: int = 0
    _vertex: tuple[float, float] | None = None
    _distance_m: float = 0.0
    _follow_s: float = 0.0
    _sum_e2: float = 0.0
    _in_corridor_s: float = 0.0
    _max_e_m: float = 0.0
    _tacks: int = 0
    _done: bool = False
    _legs_seen: int = 0

    def add(self, status: StatusLike) -> None:
        """Take one status in; statuses older than the last one (reordered, duplicated) are ignored."""
        prev = self.last
        if prev is not None and status.t <= prev.t:
            return
        self.statuses += 1
        point = (math.radians(status.lon_deg), math.radians(status.lat_deg))
        if self._vertex is None:
            self._vertex = point
        else:
            hop = self.distance_fn(self._vertex, point)
            if hop >= self.min_hop_m:
                self._distance_m += hop
                self._vertex = point
        if prev is not None and prev.mode == "follow":
            # The previous status holds until this one arrives (zero-order hold), capped for outages.
            dt = min(status.t - prev.t, self.max_gap_s)
            e = abs(prev.cross_track_m)
            self._follow_s += dt
            self._sum_e2 += e * e * dt
            if e <= self.corridor_m:
                self._in_corridor_s += dt
            if status.mode == "follow" and status.tack != prev.tack and status.leg_index == prev.leg_index:
                self._tacks += 1
        if status.mode == "follow":
            self._max_e_m = max(self._max_e_m, abs(status.cross_track_m))
        self._legs_seen = max(self._legs_seen, status.leg_index)
        if status.mode == "done":
            self._done = True
        self.last = status

    @property
    def legs_done(self) -> int:
        """Legs completed so far."""
        return self.legs_total if self._done else min(self._legs_seen, self.legs_total)

    @property
    def done(self) -> bool:
        """True once the boat has reported mode ``done``."""
        return self._done

    @property
    def distance_m(self) -> float:
        """Track length so far in metres (sampled, see the module docstring)."""
        return self._distance_m

    def metrics(self) -> BoatMetrics:
        """The figures so far."""
        follow = self._follow_s
        return BoatMetrics(
            boat_id=self.boat_id,
            legs_total=self.legs_total,
            legs_done=self.legs_done,
            done=self._done,
            distance_m=self._distance_m,
            rms_e_m=math.sqrt(self._sum_e2 / follow) if follow > 0 else math.nan,
            max_e_m=self._max_e_m if self.statuses else math.nan,
            in_corridor_pct=100.0 * self._in_corridor_s / follow if follow > 0 else math.nan,
            tacks=self._tacks,
            follow_time_s=follow,
            statuses=self.statuses,
        )


@dataclass
class FleetBoard:
    """Every boat's track, in the scenario's order. Statuses of unknown boats are counted and dropped."""

    tracks: dict[str, BoatTrack] = field(default_factory=dict)
    unknown: int = 0

    @classmethod
    def for_boats(
        cls, boats: Iterable[tuple[str, int, float]], *, distance_fn: DistanceFn = _geodesy_distance
    ) -> FleetBoard:
        """A board for ``(boat_id, legs_total, corridor_m)`` triples."""
        return cls(
            tracks={b: BoatTrack(boat_id=b, legs_total=n, corridor_m=r, distance_fn=distance_fn) for b, n, r in boats}
        )

    def add(self, status: StatusLike) -> None:
        """Route one status to its boat's track."""
        track = self.tracks.get(status.boat_id)
        if track is None:
            self.unknown += 1
            return
        track.add(status)

    @property
    def all_done(self) -> bool:
        """True when every boat has reported ``done``."""
        return bool(self.tracks) and all(t.done for t in self.tracks.values())

    @property
    def sim_time_s(self) -> float:
        """The latest status time of any boat (0 before any status)."""
        return max((t.last.t for t in self.tracks.values() if t.last is not None), default=0.0)


def _fmt(x: float, spec: str) -> str:
    return "-" if math.isnan(x) else format(x, spec)


def render_progress(board: FleetBoard) -> list[str]:
    """The live table: a header, then one line per boat (leg, mode, |e|, speed, distance)."""
    width = max([4, *(len(b) for b in board.tracks)])
    lines = [
        f"t = {board.sim_time_s:8.1f} s (simulation)",
        f"{'boat':<{width}}  {'leg':>5}  {'mode':<6}  {'|e| m':>7}  {'speed m/s':>9}  {'distance m':>10}",
    ]
    for boat_id, track in board.tracks.items():
        s = track.last
        if s is None:
            lines.append(f"{boat_id:<{width}}  {'-':>5}  {'wait':<6}  {'-':>7}  {'-':>9}  {'-':>10}")
            continue
        leg = f"{min(s.leg_index + 1, track.legs_total)}/{track.legs_total}"
        lines.append(
            f"{boat_id:<{width}}  {leg:>5}  {s.mode:<6}  {abs(s.cross_track_m):7.1f}  {s.sog_mps:9.2f}  "
            f"{track.distance_m:10.0f}"
        )
    return lines


def render_metrics(metrics: Sequence[BoatMetrics]) -> list[str]:
    """The end-of-run table: one line per boat."""
    width = max([4, *(len(m.boat_id) for m in metrics)])
    lines = [
        f"{'boat':<{width}}  {'legs':>5}  {'distance m':>10}  {'RMS|e| m':>8}  {'max|e| m':>8}  "
        f"{'in corridor':>11}  {'tacks':>5}",
    ]
    for m in metrics:
        legs = f"{m.legs_done}/{m.legs_total}"
        pct = "-" if math.isnan(m.in_corridor_pct) else f"{m.in_corridor_pct:.1f} %"
        lines.append(
            f"{m.boat_id:<{width}}  {legs:>5}  {m.distance_m:10.0f}  {_fmt(m.rms_e_m, '8.1f')}  "
            f"{_fmt(m.max_e_m, '8.1f')}  {pct:>11}  {m.tacks:5d}"
        )
    return lines
