"""The traffic service's cycle: contacts + fleet statuses + a time -> one SafetyVerdict per boat and a snapshot.

No bus, no clock, no sockets: :class:`TrafficEngine` is fed validated messages and raw NMEA with their times
and asked for a :meth:`TrafficEngine.cycle` at a time ``t_s`` of the fleet's time base (docs/traffic.md §2).
Everything is in the local flat frame of the cycle (:class:`common.ais.LocalFrame` around the fleet's mean
position; x East, y North, metres) and in the paper's angles (radians from East, counter-clockwise).

**What is proven** (paper Section 4, Proposition 1, as corrected in :mod:`common.collision`). For every boat
of this shard the engine builds trajectory boxes ``m0(tau) in [b0] + tau [a0]``, ``tau in [0, horizon_s]``
after ``t_s``, for each thing the boat may do:

- *line*: following its mission (current leg inside its corridor, then the next legs if reachable within
  the horizon, then holding at the end), :func:`_line_boxes`;
- *anchor*: the virtual anchor of the boat service started somewhere the boat can reach within
  ``reaction_s``, :func:`_anchor_boxes`;
- *evade* on a course c: a turn of at most ``turn_s`` then course c at a speed between
  ``evade_min_speed`` and the boat's maximum, :func:`_evade_boxes`.

and tests them against every contact: AIS contacts (:mod:`common.ais` boxes) and the other fleet boats,
whose box is the hull of everything *they* may do (line and anchor, plus their evade course if their latest
verdict says so). A contact's hull radius, our hull radius and a margin give a per-contact safety distance,
applied by widening that contact's position box (exact: being within s per coordinate is ``u t + w' = 0``
for some ``w'`` in ``[w] + [-s, s]^2``).

**The decision per boat** (paper Section 4 "Method for avoiding collisions", :mod:`common.avoidance`, then
beyond the paper):

1. Step 1: the line is checked; the paper's state machine (:func:`common.avoidance.step`) turns the verdict
   into normal or anchor (anchor for ``anchor_s``, then check again).
2. When the machine says anchor, the anchor box is checked too. A vessel heading for where we are (head-on
   on our line, overtaking from astern) makes anchoring unprovable as well: then candidate courses (both
   close-hauled tacks, and a grid of courses outside the no-go zone, bearing away and 90 deg off included)
   are tested with the same proof and the proven one nearest to the line's course is recommended
   (``action="evade"``). If nothing is proven, the verdict says so: anchor, ``proven_safe=False``, threats.

``proven_safe`` is True exactly when the recommended action's trajectory box is proven collision-free over
``horizon_s`` from ``t``; ``threats`` are the MMSIs of the contacts not proven safe for the line (plus, when
nothing is proven, those not proven for the anchor). Fleet boats without an MMSI cannot be named.

Bad input never raises here: :meth:`TrafficEngine.on_status` returns a rejection reason for implausible
statuses (the service counts it), NMEA goes through the :class:`common.ais.ContactTable`, which counts.
"""

from __future__ import annotations

import functools
import itertools
import logging
import math
import zlib
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np
from numpy.typing import NDArray

from common.ais import ContactTable, LocalFrame, TableParams
from common.ais.boxes import BoxParams, ContactBoxes, own_boxes, own_support, sector_box
from common.ais.projection import SPHERE_SCALE_HI, SPHERE_SCALE_LO
from common.avoidance import AvoidanceParams, AvoidanceState, step
from common.collision import collision_free, collision_free_matrix
from common.errors import InvalidArgumentError, ServiceError
from common.filters import WindFilter
from common.frames import (
    compass_deg_to_theta,
    latlon_deg_to_lonlat_rad,
    theta_to_compass_deg,
    wind_from_deg_to_psi,
    wrap_360,
)
from common.geodesy import distance_m, line_frame, remaining_m
from common.intervals import add_down, add_up, mul_down, sub_down, sub_up
from common.messages import (
    MAX_CONTACTS,
    MAX_HORIZON_S,
    MAX_THREATS,
    MAX_WIND_MPS,
    MMSI_MAX,
    Action,
    BoatStatus,
    Contact,
    ContactBox,
    ContactSnapshot,
    Mission,
    SafetyVerdict,
)
from common.validate import finite_float

__all__ = [
    "MIN_PERIOD_S",
    "CycleCancelledError",
    "CycleResult",
    "CycleStats",
    "EngineParams",
    "FleetBoat",
    "TrafficEngine",
    "in_shard",
    "parse_shard",
    "shard_of",
]

log = logging.getLogger(__name__)

Array = NDArray[np.float64]
_TINY_MPS = 1e-9


# ------------------------------------------------------------------------------------------------ sharding


def shard_of(boat_id: str, count: int) -> int:
    """The shard (0..count-1) of a boat: ``(crc32(id) * count) >> 32``, CRC-32 of its UTF-8 id.

    CRC-32 and not Python's ``hash()``: the latter is salted per process (PYTHONHASHSEED), so two replicas
    would disagree on who serves which boat. The *high* bits of the CRC pick the shard (multiply-shift range
    reduction), not ``crc % count``: the low bits of CRC-32 are poorly mixed for short ASCII ids (measured:
    10 of our 10 scenario boat ids have an even CRC, so ``% 2`` put every boat on shard 0).
    """
    if count < 1:
        raise InvalidArgumentError("count", f"must be >= 1, got {count!r}")
    return (zlib.crc32(boat_id.encode("utf-8")) * count) >> 32


def in_shard(boat_id: str, shard: tuple[int, int]) -> bool:
    """Whether ``boat_id`` belongs to ``shard = (index, count)``."""
    return shard_of(boat_id, shard[1]) == shard[0]


def parse_shard(text: str) -> tuple[int, int]:
    """``"I/N"`` -> ``(I, N)`` with ``0 <= I < N``.

    Raises:
        InvalidArgumentError: naming ``shard`` for anything else.
    """
    index, sep, count = text.partition("/")
    if not sep or not index.isdigit() or not count.isdigit():
        raise InvalidArgumentError("shard", f"expected I/N with integers 0 <= I < N, got {text!r}")
    i, n = int(index), int(count)
    if not 0 <= i < n:
        raise InvalidArgumentError("shard", f"expected 0 <= I < N, got {text!r}")
    return i, n


# ------------------------------------------------------------------------------------------------ parameters


#: Shortest period: statuses come about once a second, and a shorter verdict life is spent in transit.
MIN_PERIOD_S = 1.0


@dataclass(frozen=True, kw_only=True)
class EngineParams:
    """Everything the cycle assumes (docs/traffic.md §3 justifies each default). Seconds, metres, m/s.

    Attributes:
        period_s, horizon_s, anchor_s: the paper's timing (every minute, t_max = 10 min, anchor 10 min);
            period_s >= MIN_PERIOD_S, 2 x period_s <= horizon_s <= a day, anchor_s <= a day.
        valid_periods: ``valid_until = t + valid_periods * period_s`` (capped at the horizon): the next
            verdict is due one period later; 2.5 periods survive one lost or late cycle plus the time-base
            jitter before a boat falls back to its stale-verdict policy, and stay well inside the horizon.
        slices: time slices of the proof in each window (1 = Proposition 1 exactly; more = tighter, still
            sound).
        windows: the horizon is proven in this many equal windows (plus a first one of ``turn_s``), each
            with its own boxes (leg switches, turns: exact per window rather than one loose box).
        evade: test escape courses when anchoring cannot be proven (beyond the paper).
        verdicts_obeyed: the boats act on the verdicts (False for an advisory service: another fleet boat is
            then a contact that follows its line, whatever its verdict says).
        shard: ``(index, count)``: verdicts only for the boats of this shard (every contact is still used).
        margin_m: clearance kept beyond the two hulls.
        own_extent_m: our hull's radius around its GNSS antenna (Vaimos: 3.65 m long).
        gps_accuracy_m: our boats' position error bound.
        speed_rel, speed_abs_mps: allowance on our speed along the line (SOG of the status).
        heading_allowance_deg: our heading noise, leeway and wind shifts, added to every heading arc.
        boat_speed_per_wind: our boats' top speed over ground as a multiple of the wind speed (plus 0.5 m/s);
            the simulator's model makes 1.05 running and 1.09 on a beam reach (drift included), so 1.2 (6.5
            m/s in 5 m/s of wind) leaves room for gusts.
        rated_wind_mps: the most wind the fleet's boats are rated to sail in (the premise of the bound for a
            boat whose wind is unknown, docs/traffic.md §3.10): such a boat is boxed in any direction at up to
            ``boat_speed_per_wind * rated_wind_mps + 0.5`` (30.5 m/s by default), with no evade speed floor.
        wind_stale_s: a boat's wind older than this (before its status) counts as unknown.
        evade_min_speed_per_wind: slowest speed through the water on an evade course (at least 65 deg off
            the wind) after the turn, as a multiple of the wind speed (the model sails at 0.86 of it 45 deg
            off the wind and faster elsewhere; 0.6 leaves room for lulls).
        turn_s: longest time to turn onto an evade course and reach its speed (measured in the simulator:
            up to 34 s for turns of 60-105 deg under way).
        turn_from_rest_s: the same for a boat slower than the evade speed (anchored: measured up to 34 s).
        switch_turn_s: longest turn onto a new leg's heading arc at a leg switch (measured with the in-process
            fleet, services.offline.fleet: at most 15.9 s over 39 switches of turns up to 135 deg, demo and
            three_boats scenarios, seeds 1-3; 25 s leaves room for a 180 deg turn).
        reaction_s: time base seconds between the cycle's ``t`` and the boat acting on the verdict.
        anchor_radius_m: how far from its anchor point the virtual anchor may take a boat (measured in the
            simulator: at most 74 m over 10 minutes).
        drift_mps: speed of a boat holding (done, hold): drift in the wind.
        drift_per_wind: the hull's downwind drift while sailing, per m/s of wind (the model's p0 = 0.1).
        evade_step_deg: spacing of the candidate courses; no_go_margin_deg: their distance from the no-go zone.
        status_stale_s: a status older than this (time base seconds) makes the boat's own AIS report
            preferred as its contact and earns the boat no verdict; statuses older than ``drop_after_s`` are
            forgotten.
        max_future_s: a status (or the clock) more than this ahead of the newest observation is rejected.
        max_jump_mps: a status implying a faster move since the previous one is rejected.
        cluster_m: boats are proven in groups of this cell size, each in a flat frame centred on it (the
            map's distortion bounds grow with the distance from the frame's origin).
        reach_m: contacts farther than this from a group are left out of its proofs (a class A vessel at
            25 m/s covers 15 km in 10 minutes, our boats 4 km).
        box_params, table_params: of :mod:`common.ais`.
    """

    period_s: float = 60.0
    horizon_s: float = 600.0
    anchor_s: float = 600.0
    valid_periods: float = 2.5
    slices: int = 1
    windows: int = 5
    evade: bool = True
    verdicts_obeyed: bool = True
    shard: tuple[int, int] = (0, 1)
    margin_m: float = 10.0
    own_extent_m: float = 3.0
    gps_accuracy_m: float = 10.0
    speed_rel: float = 0.25
    speed_abs_mps: float = 0.3
    heading_allowance_deg: float = 10.0
    boat_speed_per_wind: float = 1.2
    rated_wind_mps: float = 25.0
    wind_stale_s: float = 300.0
    evade_min_speed_per_wind: float = 0.6
    turn_s: float = 35.0
    turn_from_rest_s: float = 50.0
    switch_turn_s: float = 25.0
    reaction_s: float = 10.0
    anchor_radius_m: float = 100.0
    drift_mps: float = 1.0
    drift_per_wind: float = 0.1
    evade_step_deg: float = 15.0
    no_go_margin_deg: float = 5.0
    status_stale_s: float = 120.0
    drop_after_s: float = 600.0
    max_future_s: float = 3600.0
    max_jump_mps: float = 60.0
    cluster_m: float = 40_000.0
    reach_m: float = 25_000.0
    box_params: BoxParams = field(default_factory=BoxParams)
    table_params: TableParams = field(default_factory=TableParams)

    def __post_init__(self) -> None:
        for name in (
            "period_s",
            "horizon_s",
            "anchor_s",
            "valid_periods",
            "boat_speed_per_wind",
            "rated_wind_mps",
            "wind_stale_s",
            "turn_s",
            "turn_from_rest_s",
            "switch_turn_s",
            "evade_step_deg",
            "status_stale_s",
            "drop_after_s",
            "max_future_s",
            "max_jump_mps",
            "cluster_m",
            "reach_m",
        ):
            if finite_float(name, getattr(self, name)) <= 0:
                raise InvalidArgumentError(name, f"must be > 0, got {getattr(self, name)!r}")
        for name in (
            "margin_m",
            "own_extent_m",
            "gps_accuracy_m",
            "speed_rel",
            "speed_abs_mps",
            "heading_allowance_deg",
            "evade_min_speed_per_wind",
            "reaction_s",
            "anchor_radius_m",
            "drift_mps",
            "drift_per_wind",
            "no_go_margin_deg",
        ):
            if finite_float(name, getattr(self, name)) < 0:
                raise InvalidArgumentError(name, f"must be >= 0, got {getattr(self, name)!r}")
        if isinstance(self.windows, bool) or not isinstance(self.windows, int) or not 1 <= self.windows <= 60:
            raise InvalidArgumentError("windows", f"must be an integer in [1, 60], got {self.windows!r}")
        if isinstance(self.slices, bool) or not isinstance(self.slices, int) or not 1 <= self.slices <= 4096:
            raise InvalidArgumentError("slices", f"must be an integer in [1, 4096], got {self.slices!r}")
        i, n = self.shard
        if not (isinstance(i, int) and isinstance(n, int) and 0 <= i < n):
            raise InvalidArgumentError("shard", f"expected (index, count) with 0 <= index < count, got {self.shard!r}")
        if self.evade_min_speed_per_wind >= self.boat_speed_per_wind:
            raise InvalidArgumentError("evade_min_speed_per_wind", "must be below boat_speed_per_wind")
        self._check_timing()

    def _check_timing(self) -> None:
        """The timing rules of docs/traffic.md §2.1: every verdict fits the wire schema, and each stays valid until
        the next one is due, with one lost cycle to spare."""
        if self.period_s < MIN_PERIOD_S:
            raise InvalidArgumentError("period_s", f"must be >= {MIN_PERIOD_S:g} s, got {self.period_s!r}")
        for name in ("horizon_s", "anchor_s"):
            if getattr(self, name) > MAX_HORIZON_S:
                # SafetyVerdict.horizon_s is at most a day; anchor_until = t + anchor_s must stay a plausible time.
                raise InvalidArgumentError(name, f"must be <= {MAX_HORIZON_S:g} s (a day), got {getattr(self, name)!r}")
        if self.valid_periods < 2.0:
            raise InvalidArgumentError("valid_periods", f"must be >= 2 (one lost cycle), got {self.valid_periods!r}")
        if self.horizon_s < 2.0 * self.period_s:
            # valid_s = min(valid_periods * period_s, horizon_s) must outlast the next cycle and one lost one.
            raise InvalidArgumentError(
                "horizon_s",
                f"must be >= 2 x period_s = {2.0 * self.period_s:g} s, got {self.horizon_s!r}: a verdict is valid "
                "for at most the horizon, and must outlast the next period and one lost cycle",
            )

    @property
    def valid_s(self) -> float:
        """How long after ``t`` a verdict may be used: ``min(valid_periods * period_s, horizon_s)``."""
        return min(self.valid_periods * self.period_s, self.horizon_s)

    @property
    def avoidance(self) -> AvoidanceParams:
        return AvoidanceParams(period_s=self.period_s, horizon_s=self.horizon_s, anchor_s=self.anchor_s)


# ------------------------------------------------------------------------------------------------ state


@dataclass
class FleetBoat:
    """What the engine knows of one fleet boat (its latest status, mission, wind, verdict, avoidance state)."""

    boat_id: str
    status: BoatStatus
    mission: Mission | None = None
    wind_psi_rad: float | None = None  # direction the wind blows toward, paper frame
    wind_speed_mps: float | None = None
    wind_t_s: float = -math.inf
    wind_filter: WindFilter = field(default_factory=lambda: WindFilter(tau_s=30.0, reset_after_s=300.0))
    verdict: SafetyVerdict | None = None  # the latest verdict any replica sent this boat
    avoidance: AvoidanceState = field(default_factory=AvoidanceState)
    leg_switch_t_s: float = -math.inf  # status time at which a new leg index was first seen


@dataclass
class CycleStats:
    """Figures of one cycle (for logs and the bench)."""

    t_s: float = 0.0
    boats: int = 0
    verdicts: int = 0
    contacts: int = 0
    fleet_contacts: int = 0
    pairs_unproven: int = 0
    normal: int = 0
    anchor: int = 0
    evade: int = 0
    unproven: int = 0
    snapshot_truncated: int = 0
    without_wind: tuple[str, ...] = ()  # boats of this shard whose wind is unknown (boxed by rated_wind_mps)


@dataclass(frozen=True)
class CycleResult:
    """Verdicts (one per boat of this shard with a fresh status), the snapshot, and figures."""

    verdicts: tuple[SafetyVerdict, ...]
    snapshot: ContactSnapshot
    stats: CycleStats


# ------------------------------------------------------------------------------------------------ boxes


def _hull(*boxes: Array) -> Array:
    out = boxes[0].copy()
    for b in boxes[1:]:
        out[..., 0] = np.minimum(out[..., 0], b[..., 0])
        out[..., 1] = np.maximum(out[..., 1], b[..., 1])
    return out


def _grow(box: Array, r: float | Array) -> Array:
    """``box`` widened by ``r >= 0`` on every side, rounded outward (the lower bound down, the upper up)."""
    out = box.copy()
    r_arr = np.asarray(r, dtype=np.float64)
    rr = r_arr[..., None] if r_arr.ndim else r_arr
    with np.errstate(over="ignore", under="ignore"):
        out[..., 0] = _sum_lo(box[..., 0], -rr)
        out[..., 1] = _sum_hi(box[..., 1], rr)
    return out


def _up(x: float) -> float:
    """A float above the exact result of the one round-to-nearest operation that gave ``x``."""
    return math.nextafter(x, math.inf)


def _prod_up(*factors: float) -> float:
    """An upper bound of the exact product of non-negative floats (each product rounded up)."""
    out = factors[0]
    for f in factors[1:]:
        out = _up(out * f)
    return out


def _sum_up(*terms: float) -> float:
    """An upper bound of the exact sum of floats (each sum rounded up)."""
    out = terms[0]
    for x in terms[1:]:
        out = _up(out + x)
    return out


def _safety_extra(cs: Array, s_min: float) -> Array:
    """``cs - s_min`` rounded up: the part of each contact's safety distance that widens its box (the kernel
    adds ``s_min`` itself with outward rounding). Rounded to nearest, the split loses up to an ulp of the
    distance, enough to prove a pair that meets exactly at the safety distance (tests/unit/test_box_rounding)."""
    return np.maximum(sub_up(cs, s_min), 0.0)


# Outward rounding on the cycle's hot paths (_affine, _shift, _windows_batch: thousands of calls on small
# arrays): one round-to-nearest operation is within half an ulp of its exact result, so one step outward
# (np.nextafter) bounds it; one ulp looser than common.intervals' exact directed rounding and several times
# cheaper (one ufunc, no error-free transformation). Overflow stays sound (a lower bound of +inf steps back to
# the largest float, an upper one stays +inf). The bounds here are finite (collision_free refuses others).
_DOWN, _UP = -np.inf, np.inf


def _sum_lo(x: Array | float, y: Array | float) -> Array:
    out: Array = np.nextafter(np.add(x, y), _DOWN)
    return out


def _sum_hi(x: Array | float, y: Array | float) -> Array:
    out: Array = np.nextafter(np.add(x, y), _UP)
    return out


def _mul_lo(x: Array | float, y: Array | float) -> Array:
    out: Array = np.nextafter(np.multiply(x, y), _DOWN)
    return out


def _mul_hi(x: Array | float, y: Array | float) -> Array:
    out: Array = np.nextafter(np.multiply(x, y), _UP)
    return out


def _affine(b: Array, a: Array, d_lo: Array | float, d_hi: Array | float) -> Array:
    """``[b] + [d_lo, d_hi] * [a]`` (interval product, ``d_lo <= d_hi``), rounded outward; boxes (..., 2).

    Two products per bound instead of four corners: ``f(d) = min(a_lo d, a_hi d)`` is concave in d (the
    minimum of two linear functions), so its minimum over ``[d_lo, d_hi]`` is at an end point, where it is
    ``a_lo d`` for ``d >= 0`` and ``a_hi d`` otherwise (likewise the maximum, of a convex function).
    """
    dl = np.asarray(d_lo, dtype=np.float64)
    dh = np.asarray(d_hi, dtype=np.float64)
    a_lo, a_hi = a[..., 0], a[..., 1]
    with np.errstate(over="ignore", under="ignore"):
        lo = np.minimum(_mul_lo(np.where(dl >= 0, a_lo, a_hi), dl), _mul_lo(np.where(dh >= 0, a_lo, a_hi), dh))
        hi = np.maximum(_mul_hi(np.where(dl >= 0, a_hi, a_lo), dl), _mul_hi(np.where(dh >= 0, a_hi, a_lo), dh))
        out: Array = np.stack([_sum_lo(b[..., 0], lo), _sum_hi(b[..., 1], hi)], axis=-1)
    return out


def _shift(b: Array, a: Array, t0: float, t1: float) -> Array:
    """``[b] + [t0, t1] * [a]`` (interval product; t0 <= t1), rounded outward: where a box trajectory is at
    some t in [t0, t1]."""
    if t0 != t1:
        return _affine(b, a, t0, t1)
    lo_a, hi_a = (a[..., 0], a[..., 1]) if t0 >= 0 else (a[..., 1], a[..., 0])  # a point in time: one product
    with np.errstate(over="ignore", under="ignore"):
        out: Array = np.stack(
            np.broadcast_arrays(_sum_lo(b[..., 0], _mul_lo(lo_a, t0)), _sum_hi(b[..., 1], _mul_hi(hi_a, t0))), axis=-1
        )
    return out


def _elapsed(t_s: float, since_s: float) -> tuple[float, float]:
    """``[lo, hi]`` around the exact ``max(0, t - since)`` (a float difference of two times may round: one
    step each way bounds a round-to-nearest difference)."""
    d = t_s - since_s
    return max(0.0, math.nextafter(d, -math.inf)), max(0.0, math.nextafter(d, math.inf))


_DENSE_PAIRS = 20_000  # below this many (own x contact) pairs, one dense call over every window is cheaper


def _mul_out(x: Array, f: Array, direction: int) -> Array:
    """``x * f`` rounded outward (down for direction -1, up for +1): the scaled bound stays a bound.

    One round-to-nearest product is within half an ulp of the exact one, so one step outward bounds it
    (overflow included: a lower bound of +inf steps back to the largest float); cheaper than the exact
    directed rounding of :func:`common.intervals.mul_down` on the cycle's largest arrays, one ulp looser.
    The velocity bounds here are finite (no ``0 * inf``)."""
    with np.errstate(over="ignore", under="ignore"):
        out: Array = np.nextafter(x * f, direction * np.inf)
    return out


def _v_map(speed_mps: float, g: _Geometry) -> float:
    """A true speed as an upper bound of the map speed: ``speed SPHERE_SCALE_HI (1 + eps) + 1e-9``, rounded up."""
    return _sum_up(_prod_up(speed_mps, SPHERE_SCALE_HI, _sum_up(1.0, g.eps)), _TINY_MPS)


def _square(speed_mps: float) -> Array:
    """The velocity box of every direction at up to ``speed_mps``."""
    return np.array([[-speed_mps, speed_mps], [-speed_mps, speed_mps]])


@dataclass(frozen=True)
class _Geometry:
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


@dataclass(frozen=True)
class _Traj:
    """A boat's possible positions after the cycle time, as pieces ``(t0, t1, a, b)``: for ``t`` in
    ``[t0, t1]`` (seconds after the cycle time) the boat is in ``b + (t - t0) a`` for one of the pieces that
    cover t (pieces may overlap: alternatives). ``start`` holds the boat during ``[0, reaction_s]`` (where an
    anchor or an evasion begins)."""

    pieces: tuple[tuple[float, float, Array, Array], ...]
    start: Array
    regions: tuple[Array | None, ...] | None = None

    def windows(self, grid: Sequence[tuple[float, float]]) -> tuple[Array, Array]:
        """Per grid window ``[g0, g1]``: ``(a, b)`` with the boat in ``b + (t - g0) a`` for t in the window.

        The hull over the pieces that overlap the window of ``(a_p, from(g0, piece))`` (:func:`_from`: each
        piece's own family written from g0, exact on the piece's times), so the hull holds the boat.
        ``regions`` (one per piece, None = unbounded): a fixed box that holds the boat for as long as it is
        on that piece (a leg's strip: corridor across, the leg's end along); each piece is clipped to it
        (:func:`_windows_batch`). Shapes (W, 2, 2).
        """
        a, b = _windows_batch(self.pieces, grid, self.regions)
        return a[0], b[0]


def _windows_batch(
    pieces: Sequence[tuple[float, float, Array, Array]],
    grid: Sequence[tuple[float, float]],
    regions: Sequence[Array | None] | None = None,
) -> tuple[Array, Array]:
    """:meth:`_Traj.windows` for K trajectories sharing piece times: boxes of shape (2, 2) or (K, 2, 2).

    Vectorised over windows, pieces and trajectories (it runs for every trajectory of a cycle). Returns
    (K, W, 2, 2) arrays.

    **Regions** (why they are sound). A piece with a region R is a leg: the boat enters it at most once, at
    a time ``T >= t0`` and at a point of ``b`` (when ``T > t0``, 0 is in ``a``), stays in R while on it, and
    never comes back to it. Write ``B = b + (g0 - t0) a`` (the piece's box at g0, :func:`_from`).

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
    """
    t0 = np.array([pc[0] for pc in pieces])
    t1 = np.array([pc[1] for pc in pieces])
    k = max((pc[2].shape[0] if pc[2].ndim == 3 else 1) for pc in pieces)
    a = np.stack([np.broadcast_to(pc[2], (k, 2, 2)) for pc in pieces])  # (P, K, 2, 2)
    b = np.stack([np.broadcast_to(pc[3], (k, 2, 2)) for pc in pieces])
    g0 = np.array([g[0] for g in grid])[:, None]  # (W, 1)
    g1 = np.array([g[1] for g in grid])[:, None]
    overlap = (t0[None] < g1) & (t1[None] > g0)  # (W, P)
    none = ~overlap.any(axis=1)
    if none.any():  # not reached (the pieces cover the horizon); stay sound: carry the last piece on
        overlap[none, -1] = True
    zero_in = np.all(a[..., 0] <= 0.0, axis=-1) & np.all(a[..., 1] >= 0.0, axis=-1)  # (P, K)
    # g0 - t0 as an interval (the float difference may round), 0 for a piece starting later with 0 in its
    # velocity box (_from); the box at g0 is then b + [g0 - t0] a, rounded outward.
    later = np.broadcast_to((g0 < t0[None])[..., None], (len(grid), len(pieces), k)) & zero_in[None]  # (W, P, K)
    with np.errstate(over="ignore", under="ignore"):
        diff = g0 - t0[None]
        dt_lo = np.where(later, 0.0, np.broadcast_to(np.nextafter(diff, _DOWN)[..., None], later.shape))[..., None]
        dt_hi = np.where(later, 0.0, np.broadcast_to(np.nextafter(diff, _UP)[..., None], later.shape))[..., None]
    at_g0 = _affine(b[None], a[None], dt_lo, dt_hi)  # (W, P, K, 2, 2)
    lo, hi = at_g0[..., 0], at_g0[..., 1]
    av_lo = np.broadcast_to(a[None, ..., 0], lo.shape)
    av_hi = np.broadcast_to(a[None, ..., 1], hi.shape)
    if regions is not None and any(r is not None for r in regions):
        unbounded = np.array([[-np.inf, np.inf], [-np.inf, np.inf]])
        reg = np.stack([unbounded if r is None else r for r in regions])  # (P, 2, 2)
        r_lo = reg[None, :, None, :, 0]  # (1, P, 1, 2)
        r_hi = reg[None, :, None, :, 1]
        c_lo = np.maximum(lo, r_lo)
        c_hi = np.minimum(hi, r_hi)
        length = np.nextafter(g1 - g0, _UP)[:, :, None, None]  # (W, 1, 1, 1)
        # The hull over the window of the clipped dynamic box.
        with np.errstate(over="ignore", under="ignore"):
            h_lo = _sum_lo(c_lo, np.minimum(0.0, _mul_lo(av_lo, length)))
            h_hi = _sum_hi(c_hi, np.maximum(0.0, _mul_hi(av_hi, length)))
        cut = np.any((h_lo < r_lo) | (h_hi > r_hi), axis=-1, keepdims=True)  # R ends the piece in the window
        empty = np.any(c_lo > c_hi, axis=-1)  # (W, P, K): not on the piece in this window
        valid = overlap[:, :, None] & ~empty
        # Every piece of a trajectory absent from a window cannot happen (the last piece contains its
        # waypoint box); should rounding say so, keep the unclipped pieces (the sound hull of before).
        keep_all = ~valid.any(axis=1, keepdims=True)[..., None]  # (W, 1, K, 1)
        lo = np.where(keep_all, lo, np.where(cut, np.maximum(h_lo, r_lo), c_lo))
        hi = np.where(keep_all, hi, np.where(cut, np.minimum(h_hi, r_hi), c_hi))
        av_lo = np.where(keep_all | ~cut, av_lo, 0.0)
        av_hi = np.where(keep_all | ~cut, av_hi, 0.0)
        m = np.where(keep_all, overlap[:, :, None, None], valid[..., None])
    else:
        m = np.broadcast_to(overlap[:, :, None, None], (*lo.shape[:-1], 1))
    out_b = np.stack([np.where(m, lo, np.inf).min(axis=1), np.where(m, hi, -np.inf).max(axis=1)], axis=-1)
    a_lo = np.where(m, av_lo, np.inf).min(axis=1)
    a_hi = np.where(m, av_hi, -np.inf).max(axis=1)
    out_a = np.stack([a_lo, a_hi], axis=-1)  # (W, K, 2, 2)
    # The hull applies the velocity box of one piece to the position box of another: with several pieces
    # (a leg ending, the next one starting) that can spread the window far beyond any of them. The static
    # alternative, the hull over the pieces of each one's own hull over the window (velocity 0; the static
    # case above shows it holds the boat), is used when it is smaller.
    span = np.nextafter(g1 - g0, _UP)[:, :, None, None]  # (W, 1, 1, 1)
    with np.errstate(over="ignore", under="ignore"):
        s_lo = np.where(m, _sum_lo(lo, np.minimum(0.0, _mul_lo(av_lo, span))), np.inf).min(axis=1)  # (W, K, 2)
        s_hi = np.where(m, _sum_hi(hi, np.maximum(0.0, _mul_hi(av_hi, span))), -np.inf).max(axis=1)
    span_k = span[:, 0]  # (W, 1, 1)
    d_lo = out_b[..., 0] + np.minimum(0.0, a_lo * span_k)
    d_hi = out_b[..., 1] + np.maximum(0.0, a_hi * span_k)
    static = ((s_hi - s_lo).sum(axis=-1) < (d_hi - d_lo).sum(axis=-1) - 1e-9)[..., None]  # (W, K, 1)
    out_b = np.where(static[..., None], np.stack([s_lo, s_hi], axis=-1), out_b)
    out_a = np.where(static[..., None], 0.0, out_a)
    return np.moveaxis(out_a, 1, 0), np.moveaxis(out_b, 1, 0)


def _from(g0: float, t0: float, a: Array, b: Array) -> Array:
    """The box at ``g0`` of the family ``b + (t - t0) a`` (valid for t >= t0) written as ``b' + (t - g0) a``.

    For ``t0 <= g0``: ``b + (g0 - t0) a``. For ``t0 > g0`` (a piece starting inside the window):
    ``b - (t0 - g0) a`` in general, but just ``b`` when 0 is in ``a`` (then ``(t - t0) a`` lies inside
    ``(t - g0) a``: the box is convex and contains 0), which is much tighter.
    """
    if t0 > g0 and bool(np.all(a[..., 0] <= 0.0)) and bool(np.all(a[..., 1] >= 0.0)):
        return b
    return _affine(b, a, sub_down(g0, t0), sub_up(g0, t0))


def _grid(p: EngineParams) -> tuple[tuple[float, float], ...]:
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


def _floor_to_grid(t: float, grid: Sequence[tuple[float, float]]) -> float:
    best = 0.0
    for g0, _ in grid:
        if g0 <= t:
            best = g0
    return best


def _gamma_eff(e_m: float, corridor_m: float) -> float:
    """The largest deviation of the paper's Step 4 course ``theta* = phi - (2 gamma/pi) atan(e/r)`` from phi
    while the cross-track error stays within ``max(|e|, r)``: ``(2 gamma/pi) atan(max(|e|, r)/r)`` (gamma/2
    inside the corridor: atan(1) = pi/4), plus a hair for rounding."""
    gamma = math.pi / 4
    return min(gamma, 2.0 * gamma / math.pi * math.atan(max(abs(e_m), corridor_m) / corridor_m)) + 1e-9


def _point_box(xy: Array, r: float) -> Array:
    return _grow(np.array([[xy[0], xy[0]], [xy[1], xy[1]]]), r)


def _line_traj(
    boat: FleetBoat, frame: LocalFrame, g: _Geometry, p: EngineParams, grid: Sequence[tuple[float, float]]
) -> _Traj:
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
    """
    st = boat.status
    mission = boat.mission
    horizon = p.horizon_s
    gps = _sum_up(_prod_up(p.gps_accuracy_m, g.k, SPHERE_SCALE_HI), 1e-6)
    v_max_map = _v_map(g.v_max, g)
    start_any = _point_box(g.xy, _sum_up(gps, _prod_up(v_max_map, _sum_up(g.dt_s, p.reaction_s))))
    holding = st.mode in ("hold", "done")
    if holding or mission is None or g.psi is None or st.leg_index + 1 >= len(mission.waypoints):
        speed = _v_map(p.drift_mps, g) if holding and mission else v_max_map
        a = _square(speed)
        b = _shift(_point_box(g.xy, gps), a, g.dt_lo_s, g.dt_s)
        return _Traj(((0.0, horizon, a, b),), _shift(b, a, 0.0, p.reaction_s))
    wps = [latlon_deg_to_lonlat_rad(w.lat_deg, w.lon_deg) for w in mission.waypoints]
    m_ll = latlon_deg_to_lonlat_rad(st.lat_deg, st.lon_deg)
    i = st.leg_index
    _, phi = line_frame(m_ll, wps[i], wps[i + 1])
    corridor_m = mission.corridor_m
    # The boat's own boxes, once with the corridor model and once without it (every velocity, below).
    box_args: dict[str, Any] = {
        "m_xy_m": g.xy,
        "speed_mps": st.sog_mps,
        "phi_rad": phi,
        "psi_rad": g.psi,
        "gamma_inf_rad": _gamma_eff(st.cross_track_m, corridor_m),
        "gps_accuracy_m": p.gps_accuracy_m,
        "speed_rel": p.speed_rel,
        "speed_abs_mps": p.speed_abs_mps,
        "max_speed_mps": g.v_max,
        "heading_allowance_rad": g.heading_h,
        "drift_mps": g.drift_mps,
        "velocity_distortion": g.eps,
        "length_scale": g.k,
    }
    a0, b0 = own_boxes(e_m=st.cross_track_m, corridor_m=corridor_m, **box_args)
    # A boat that switched to this leg less than switch_turn_s before its status may still be turning onto
    # it for r more seconds, anywhere within v_max r: then it follows the model from there, so it is in
    # grow(b0, v_max r) + tau hull(a0, 0) for every tau >= 0 after the status (0 joins [a0]: the model's
    # (tau - r)[a0] lies in tau hull(a0, 0)).
    turning_s = max(0.0, _up(p.switch_turn_s - math.nextafter(st.t - boat.leg_switch_t_s, -math.inf)))
    turn_left_m = _prod_up(_v_map(g.v_max, g), turning_s) + (1e-6 if turning_s > 0.0 else 0.0)
    if turning_s > 0.0:
        b0 = _grow(b0, turn_left_m)
        a0 = a0.copy()
        a0[:, 0] = np.minimum(a0[:, 0], 0.0)
        a0[:, 1] = np.maximum(a0[:, 1], 0.0)
    b_now = _shift(b0, a0, g.dt_lo_s, g.dt_s)
    # Along-track speeds of the box: the projection of [a0] on the line's direction.
    u = np.array([math.cos(phi), math.sin(phi)])
    w_hi = float(np.maximum(a0[:, 0] * u, a0[:, 1] * u).sum()) + 1e-9
    w_lo = float(np.minimum(a0[:, 0] * u, a0[:, 1] * u).sum()) - 1e-9
    ahead = max(0.0, float(remaining_m(m_ll, wps[i], wps[i + 1])))
    # The leg's end is not reached before this (seconds after the cycle); a turn may have moved it closer.
    t_end = max(0.0, ahead - g.v_max * turning_s) / w_hi - g.dt_s
    start = _meet(_shift(b_now, a0, 0.0, p.reaction_s), start_any) if t_end >= p.reaction_s else start_any
    # The strip of the current leg (_leg_region): from where the boat is (minus any backward progress the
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
        _backward_m(support, phi, c_lo - gps - tl, c_hi + gps + tl, g.dt_s + horizon),
    )
    region_i = _leg_region(
        g.xy,
        phi,
        s_lo_m=-back_i - gps,
        s_hi_m=ahead * scale + gps,
        c_lo_m=c_lo,
        c_hi_m=c_hi,
    )
    if t_end >= horizon:
        return _Traj(((0.0, horizon, a0, b_now),), start, (region_i,))
    pieces: list[tuple[float, float, Array, Array]] = [(0.0, horizon, a0, b_now)]
    regions: list[Array | None] = [region_i]
    reach = g.v_max * (g.dt_s + horizon)
    corridor = _sum_up(_prod_up(_sum_up(corridor_m, p.gps_accuracy_m), g.k, SPHERE_SCALE_HI), 1e-6)
    # At a leg switch (and on stopping at the last waypoint) the boat turns onto the new course: for up to
    # switch_turn_s its headings are those of neither leg. It stays within v_max switch_turn_s of the switch.
    turn_m = _prod_up(g.v_max, p.switch_turn_s, g.k, SPHERE_SCALE_HI)
    gamma_next = _gamma_eff(0.0, corridor_m)
    dist = ahead  # distance to waypoint j along the route
    arrive = t_end  # waypoint j is not reached before this (seconds after the cycle)
    j = i + 1
    while arrive < horizon:  # waypoint i + 1 is reachable (t_end < horizon); later ones while within reach
        t_j = _floor_to_grid(max(0.0, arrive), grid)
        w_xy = frame.project_rad(wps[j])
        wb = _point_box(w_xy, _sum_up(corridor, turn_m))
        if j + 1 >= len(wps):
            pieces.append((t_j, horizon, _square(_v_map(p.drift_mps, g)), wb))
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
            _leg_region(
                w_xy,
                phi_j,
                s_lo_m=-min(
                    -min(0.0, wj_lo) * (horizon - max(0.0, arrive)),
                    _backward_m(support_j, phi_j, -2.0 * span, 2.0 * span, horizon - max(0.0, arrive)),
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
    return _Traj(tuple(pieces), start, tuple(regions))


def _backward_m(
    support: Callable[[Array], Array], phi_rad: float, d_lo_m: float, d_hi_m: float, time_s: float
) -> float:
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
    angles = np.radians(np.arange(-85.0, 85.5, 1.0))
    low = np.asarray(support(phi_rad + angles)) / np.cos(angles)  # m(lambda) for lambda = tan(angle)
    lam = np.tan(angles)
    t = max(0.0, time_s)
    bounds = t * np.maximum(0.0, -low) + np.maximum(lam * d_hi_m, lam * d_lo_m)
    return float(bounds.min())


def _leg_region(
    origin_xy: Array, phi_rad: float, *, s_lo_m: float, s_hi_m: float, c_lo_m: float, c_hi_m: float
) -> Array:
    """The box of the strip ``origin + s u + c n`` (``u`` along phi, ``n`` to its left, map metres) for
    ``s`` in ``[s_lo, s_hi]`` and ``c`` in ``[c_lo, c_hi]``: the bounding box of its four corners, grown by
    ``10 m + 1 %`` of the strip's size for what the flat frame does to a great-circle leg (its direction in
    the map differs from phi at the boat by the velocity distortion, 1e-3 within 10 km; its length by
    ``k - 1``), for the GPS jitter at the leg switch and for one control step past the end line."""
    u = np.array([math.cos(phi_rad), math.sin(phi_rad)])
    n = np.array([-math.sin(phi_rad), math.cos(phi_rad)])
    corners = np.array([origin_xy + s * u + c * n for s in (s_lo_m, s_hi_m) for c in (c_lo_m, c_hi_m)])
    spare = 10.0 + 0.01 * (abs(s_lo_m) + abs(s_hi_m) + abs(c_lo_m) + abs(c_hi_m))
    # The spare (10 m at least) also covers the rounding of the corners (a few ulp of coordinates within the
    # frame's 5,000 km); the widening itself rounds outward.
    out: Array = np.stack([sub_down(corners.min(axis=0), spare), add_up(corners.max(axis=0), spare)], axis=-1)
    return out


def _meet(x: Array, y: Array) -> Array:
    """Intersection of two sound boxes of the same quantity (their hull if rounding made them disjoint)."""
    lo = np.maximum(x[..., 0], y[..., 0])
    hi = np.minimum(x[..., 1], y[..., 1])
    bad = lo > hi
    lo = np.where(bad, np.minimum(x[..., 0], y[..., 0]), lo)
    hi = np.where(bad, np.maximum(x[..., 1], y[..., 1]), hi)
    out: Array = np.stack([lo, hi], axis=-1)
    return out


def _anchor_traj(line: _Traj, g: _Geometry, p: EngineParams, anchored: bool) -> _Traj:
    """The virtual anchor: started where the boat is within ``reaction_s``, then within ``anchor_radius_m``
    of that point (the turn into the pattern included) for the whole horizon. A boat already anchored is
    within the radius of an unknown anchor point near it: twice the radius."""
    radius = (2.0 if anchored else 1.0) * p.anchor_radius_m
    b = _grow(line.start, _prod_up(radius, g.k, SPHERE_SCALE_HI))
    return _Traj(((0.0, p.horizon_s, _square(_TINY_MPS), b),), b)


def _evade_trajs(courses_rad: Array, line: _Traj, g: _Geometry, p: EngineParams, wind_mps: float) -> list[_Traj]:
    """Trajectories of evade courses (K,): a turn of at most ``turn_s`` at up to v_max, then the course.

    Piece 1, ``[0, T]`` (T = turn_s): anywhere within ``v_max t`` of where the turn starts (the ``start``
    box of the line). Piece 2, ``[T, horizon]``: ``start + B(v_max T) + (t - T) [a_c]``, with ``[a_c]`` the
    sector of the course (+- heading allowance) at speeds through the water between
    ``evade_min_speed_per_wind`` times the wind and v_max (on a course outside the no-go zone a sailing boat
    keeps some speed; docs/traffic.md §3.3), plus the downwind drift of the hull.
    """
    v_hi = g.v_max
    v_lo = min(p.evade_min_speed_per_wind * wind_mps, v_hi)
    k = courses_rad.size
    # A boat slower than the evade speed (anchored, stalled) needs longer to get going on the new course.
    turn = min(p.turn_s if g.sog_mps >= v_lo else p.turn_from_rest_s, p.horizon_s)
    a = sector_box(
        np.full(k, float(mul_down(v_lo, SPHERE_SCALE_LO))),
        np.full(k, _prod_up(v_hi, SPHERE_SCALE_HI)),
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
    a = _grow(a, _sum_up(_prod_up(g.eps, v_hi, SPHERE_SCALE_HI), 1e-12))
    v_map = _v_map(v_hi, g)
    a_turn = _square(v_map)
    b_turned = _grow(line.start, _prod_up(v_map, turn))
    out = []
    for j in range(k):
        pieces: list[tuple[float, float, Array, Array]] = []
        if turn > 0:
            pieces.append((0.0, turn, a_turn, line.start))
        if turn < p.horizon_s:
            pieces.append((turn, p.horizon_s, a[j], b_turned))
        out.append(_Traj(tuple(pieces), line.start))
    return out


def _may_anchor(a: Array, b: Array, radius_m: float) -> tuple[Array, Array]:
    """Windows of a boat that follows ``(a, b)`` (per window, from :meth:`_Traj.windows`) but may drop its
    virtual anchor at any time: ``b`` is replaced by the hull of every window start so far (where an anchored
    boat may have stopped) grown by the radius, and 0 joins each velocity box (derivation in docs/traffic.md
    §3.4: a boat anchored at ``t_a`` in window v is in ``b_v + (t_a - g0_v) a_v``, inside that hull)."""
    out_a = a.copy()
    out_a[..., 0] = np.minimum(out_a[..., 0], 0.0)
    out_a[..., 1] = np.maximum(out_a[..., 1], 0.0)
    out_b = np.empty_like(b)
    cum = b[0].copy()
    for w in range(b.shape[0]):
        cum = _hull(cum, b[w])
        out_b[w] = _grow(cum, radius_m)
    return out_a, out_b


def _wrap(angle: float) -> float:
    return math.remainder(angle, 2.0 * math.pi)


def _candidate_courses(phi: float, psi: float, p: EngineParams) -> Array:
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
    out: list[float] = []
    for raw in sorted((_wrap(c) for c in cands), key=lambda c: abs(_wrap(c - phi))):
        if abs(_wrap(raw - upwind)) < limit - 1e-9 or abs(_wrap(raw - phi)) <= 1e-6:
            continue  # in the no-go zone, or the line itself
        if all(abs(_wrap(raw - u)) > 1e-6 for u in out):
            out.append(raw)
    return np.array(out, dtype=np.float64)


def _plausible(status: BoatStatus, previous: BoatStatus | None, newest_t: float | None, p: EngineParams) -> str:
    """'' if the status is usable, else why not (beyond the schema: times, jumps, dead fixes)."""
    if newest_t is not None and status.t > newest_t + p.max_future_s:
        return f"t={status.t!r} is {status.t - newest_t:.0f} s ahead of the newest observation"
    if status.lat_deg == 0.0 and status.lon_deg == 0.0:
        return "position 0, 0 (no GNSS fix)"
    if abs(status.lat_deg) > 85.0:
        return f"latitude {status.lat_deg!r} beyond 85 deg (no flat frame there)"
    if status.anchor_until is not None and status.anchor_until < status.t - 86_400.0:
        return f"anchor_until={status.anchor_until!r} a day before t"
    if previous is not None:
        if status.t < previous.t:
            return f"older than the previous status (t={status.t!r} < {previous.t!r})"
        dt = status.t - previous.t
        jump = distance_m(
            latlon_deg_to_lonlat_rad(previous.lat_deg, previous.lon_deg),
            latlon_deg_to_lonlat_rad(status.lat_deg, status.lon_deg),
        )
        if jump > p.max_jump_mps * dt + 5.0 * p.gps_accuracy_m:
            return f"moved {jump:.0f} m in {dt:.1f} s since the previous status"
    return ""


class CycleCancelledError(ServiceError):
    """:meth:`TrafficEngine.cycle` gave up because its ``cancelled()`` turned true (the service is stopping).

    The boats decided before that point have had their avoidance state advanced; nothing is returned, so use
    it only to stop."""


_NEVER: Callable[[], bool] = lambda: False  # noqa: E731 - the default of cycle(cancelled=...)


class TrafficEngine:
    """The traffic service's state and cycle (module docstring). Not thread-safe: one thread drives it."""

    def __init__(self, params: EngineParams | None = None) -> None:
        self.params = params if params is not None else EngineParams()
        self.table = ContactTable(self.params.table_params)
        self.boats: dict[str, FleetBoat] = {}
        self.newest_t: float | None = None  # newest observation time (status t, wind t)
        self.last_cycle_t: float | None = None
        self._pending_missions: dict[str, Mission] = {}
        self._without_wind: set[str] = set()  # boats logged as having no wind (logged again once they have one)

    # -- inputs -----------------------------------------------------------------------------------------
    def _observe(self, t_s: float) -> None:
        if self.newest_t is None or t_s > self.newest_t:
            self.newest_t = t_s

    def on_status(self, status: BoatStatus) -> str:
        """Take a validated BoatStatus; return '' if used, else the reason it was rejected (to be counted)."""
        boat = self.boats.get(status.boat_id)
        why = _plausible(status, boat.status if boat is not None else None, self.newest_t, self.params)
        if why:
            return why
        if boat is None:
            self.boats[status.boat_id] = FleetBoat(boat_id=status.boat_id, status=status)
        else:
            if status.leg_index != boat.status.leg_index:
                # The boat service sends a status at once on a leg switch: the turn onto the new leg starts
                # about now (_line_traj allows switch_turn_s for it).
                boat.leg_switch_t_s = status.t
            boat.status = status
        self._observe(status.t)
        if status.wind_from_deg is not None and status.wind_speed_mps is not None:
            # The boat's own smoothed wind (CONTRACT §4): used unless a sensor frame is fresher (on_wind).
            self.on_wind(status.boat_id, status.t, status.wind_from_deg, status.wind_speed_mps)
        return ""

    def on_mission(self, mission: Mission) -> None:
        """Take a boat's mission (from its queryable or a put); kept until replaced."""
        boat = self.boats.get(mission.boat_id)
        if boat is not None:
            boat.mission = mission
        else:
            self._pending_missions[mission.boat_id] = mission

    def on_wind(self, boat_id: str, t_s: float, wind_from_deg: float, wind_speed_mps: float) -> str:
        """The wind a boat measures (wire conventions: degrees true it comes from, m/s), from a SensorFrame or
        its BoatStatus, whichever is newer. Never raises: returns '' when used (or harmlessly ignored: an
        unknown boat, a wind older than the boat's latest), else what was wrong (NaN, infinity, a speed
        outside [0, MAX_WIND_MPS]), for the caller to count."""
        for name, value in (("t_s", t_s), ("wind_from_deg", wind_from_deg), ("wind_speed_mps", wind_speed_mps)):
            if not isinstance(value, (int, float)) or not math.isfinite(value):
                return f"{name}={value!r} is not a finite number"
        if not 0.0 <= wind_speed_mps <= MAX_WIND_MPS:
            return f"wind_speed_mps={wind_speed_mps!r} outside [0, {MAX_WIND_MPS:g}]"
        boat = self.boats.get(boat_id)
        if boat is None or t_s < boat.wind_t_s:
            return ""
        # Smoothed over a minute (common.filters.WindFilter): a boat's next ten minutes are boxed from this
        # wind, and one noisy vane sample would swing its heading arcs by the vane's noise.
        boat.wind_psi_rad, boat.wind_speed_mps = boat.wind_filter.update(
            float(t_s), wind_from_deg_to_psi(float(wind_from_deg)), float(wind_speed_mps)
        )
        boat.wind_t_s = float(t_s)
        return ""

    def on_verdict(self, verdict: SafetyVerdict) -> None:
        """A verdict any replica sent (ours included): other fleet boats' evade courses shape their boxes."""
        boat = self.boats.get(verdict.boat_id)
        if boat is not None and (boat.verdict is None or verdict.t >= boat.verdict.t):
            boat.verdict = verdict

    def ingest_nmea(self, data: bytes | str, t_s: float, source: str = "") -> int:
        """Feed raw NMEA (one or more lines) received at ``t_s``; returns the contacts updated. Never raises."""
        return self.table.ingest(data, t_s, source)

    def ingest_nmea_line(self, line: bytes | str, t_s: float, source: str = "") -> bool:
        """Feed one NMEA line received at ``t_s``; True when it updated a contact. Never raises."""
        return self.table.ingest_line(line, t_s, source)

    def ingest_nmea_lines(self, lines: list[bytes], t_s: float, source: str = "") -> int:
        """Feed NMEA lines all received at ``t_s``; returns the contacts updated. Never raises."""
        return self.table.ingest_lines(lines, t_s, source)

    def needs_mission(self) -> list[str]:
        """Boats of this shard (or any: fleet contacts need missions too) without a known mission."""
        pending = self._pending_missions
        out = []
        for boat_id, boat in self.boats.items():
            if boat.mission is None:
                if boat_id in pending:
                    boat.mission = pending.pop(boat_id)
                else:
                    out.append(boat_id)
        return out

    # -- the cycle --------------------------------------------------------------------------------------
    def cycle(self, t_s: float, *, cancelled: Callable[[], bool] = _NEVER) -> CycleResult:
        """Verdicts for every boat of this shard with a fresh status, and the contact snapshot, at ``t_s``.

        ``cancelled`` is asked before each group of boats and each boat's decision: a cycle of 1,000 boats
        takes 10 s or more, and a stopping service must not wait for it (raises :class:`CycleCancelledError`).

        ``t_s`` is raised to the newest status time if below it (boxes are dead-reckoned forward only).
        Boats are grouped in cells of ``cluster_m``; each group is proven in its own flat frame (centred on
        it: the map's distortion bounds stay small) against every contact within reach. Boats are decided
        one after the other (sorted by id); a boat decided earlier in the cycle is a contact of the later
        ones with its new plan (so two fleet boats meeting do not both anchor forever).

        Raises:
            InvalidArgumentError: naming ``t_s`` when it is not finite.
        """
        p = self.params
        t = finite_float("t_s", t_s)
        self._forget(t)
        fleet = sorted((b for b in self.boats.values() if t - b.status.t <= p.status_stale_s), key=lambda b: b.boat_id)
        if fleet:
            t = max(t, *(b.status.t for b in fleet))
        self.last_cycle_t = t
        self.needs_mission()
        stats = CycleStats(t_s=t)
        frame = self._frame(fleet)
        fresh_mmsi = {b.status.mmsi for b in fleet if b.status.mmsi is not None}
        ais = self.table.boxes(t_s=t, frame=frame, horizon_s=p.horizon_s, params=p.box_params)
        stats.contacts = int(sum(int(m) not in fresh_mmsi for m in ais.mmsi))
        snapshot, stats.snapshot_truncated = self._snapshot(t, frame, ais)
        mine = [b for b in fleet if in_shard(b.boat_id, p.shard)]
        stats.boats = len(mine)
        stats.without_wind = self._note_without_wind(mine)
        if not mine:
            return CycleResult((), snapshot, stats)
        stats.fleet_contacts = len(fleet)
        # Cells of cluster_m in the global frame; each is proven in a frame of its own.
        xy = {b.boat_id: frame.project_deg(b.status.lat_deg, b.status.lon_deg) for b in fleet}
        cells: dict[tuple[int, int], list[FleetBoat]] = {}
        if max(float(np.hypot(*xy[b.boat_id])) for b in mine) <= p.cluster_m:
            cells[(0, 0)] = list(mine)  # all close to the frame's origin: one group, one frame
        else:
            for b in mine:
                key = (int(xy[b.boat_id][0] // p.cluster_m), int(xy[b.boat_id][1] // p.cluster_m))
                cells.setdefault(key, []).append(b)
        verdicts: list[SafetyVerdict] = []
        for group in cells.values():
            if cancelled():
                raise CycleCancelledError(f"cycle at t={t:.1f} cancelled")
            local = self._frame(group)
            centre = np.mean([xy[b.boat_id] for b in group], axis=0)
            spread = max(float(np.hypot(*(xy[b.boat_id] - centre))) for b in group)
            reach = spread + p.reach_m
            near = [b for b in fleet if float(np.hypot(*(xy[b.boat_id] - centre))) <= reach + spread]
            box_params = replace(p.box_params, max_range_m=min(p.box_params.max_range_m, reach + spread))
            local_ais = self.table.boxes(t_s=t, frame=local, horizon_s=p.horizon_s, params=box_params)
            verdicts += self._decide(t, local, group, near, local_ais, fresh_mmsi, stats, cancelled)
        stats.verdicts = len(verdicts)
        return CycleResult(tuple(verdicts), snapshot, stats)

    def _decide(  # noqa: PLR0917 - one group of the cycle: all of it is the cycle's state
        self,
        t: float,
        frame: LocalFrame,
        mine: Sequence[FleetBoat],
        fleet: Sequence[FleetBoat],
        ais: ContactBoxes,
        fresh_mmsi: set[int],
        stats: CycleStats,
        cancelled: Callable[[], bool] = _NEVER,
    ) -> list[SafetyVerdict]:
        """The verdicts of ``mine`` (sorted by id) against ``ais`` and the fleet boats ``fleet``, in ``frame``."""
        p = self.params
        keep = np.array([int(m) not in fresh_mmsi for m in ais.mmsi], dtype=bool)
        grid = _grid(p)
        starts = np.array([g0 for g0, _ in grid])
        # Window lengths rounded up: proving a window's boxes over a little more time is sound (both sides
        # follow their affine families), proving them over less would leave an instant unproven. Likewise the
        # dense call's rescaling covers [0, L0 * scale] with scale >= L_w / L0.
        lengths = [float(sub_up(g1, g0)) for g0, g1 in grid]
        base_len = max(lengths)
        scales = np.array([_up(length / base_len) for length in lengths])
        geo = {b.boat_id: self._geometry(b, frame, t) for b in fleet}
        line = {b.boat_id: _line_traj(b, frame, geo[b.boat_id], p, grid) for b in fleet}
        # Contacts per window (M, W, 2, 2): AIS (other than fresh fleet boats), then every fleet boat's plan.
        a_ais = ais.a[keep]
        b_ais = ais.b[keep]
        m_ais = a_ais.shape[0]
        n_con = m_ais + len(fleet)
        ca = np.empty((n_con, len(grid), 2, 2))
        cb = np.empty((n_con, len(grid), 2, 2))
        ca[:m_ais] = a_ais[:, None]
        for w, g0 in enumerate(starts):
            cb[:m_ais, w] = _shift(b_ais, a_ais, float(g0), float(g0))
        cs = np.empty(n_con)
        cs[:m_ais] = ais.safety_m(p.own_extent_m, p.margin_m, self._own_radius(geo))[keep]
        con_mmsi: list[int | None] = [int(m) for m in ais.mmsi[keep]]
        col = {}
        for n, b in enumerate(fleet):
            c = col[b.boat_id] = m_ais + n
            cs[c] = _prod_up(_sum_up(2.0 * p.own_extent_m, p.margin_m), SPHERE_SCALE_HI, geo[b.boat_id].k)
            con_mmsi.append(b.status.mmsi)
        s_min = float(cs.min()) if n_con else 0.0
        # Per-contact safety beyond the common one: widens that contact's position box (rounded up).
        extra = _safety_extra(cs, s_min)

        def set_plan(b: FleetBoat) -> None:
            pa, pb = self._plan(b, line[b.boat_id], geo[b.boat_id], t, grid)
            c = col[b.boat_id]
            ca[c] = pa
            cb[c] = _grow(pb, float(extra[c]))

        for b in fleet:
            set_plan(b)
        cb[:m_ais] = _grow(cb[:m_ais], extra[:m_ais, None])

        def proven(
            own: Sequence[tuple[Array, Array]], owners: Sequence[str], cols: NDArray[np.intp] | None = None
        ) -> NDArray[np.bool_]:
            """(len(own), contacts): proven collision-free in every window; own = per-window (a, b) boxes."""
            idx = np.arange(n_con) if cols is None else cols
            ok = np.ones((len(own), idx.size), dtype=bool)
            if idx.size == 0 or not own:
                return ok
            oa = np.stack([x[0] for x in own])
            ob = np.stack([x[1] for x in own])
            if len(own) * idx.size <= _DENSE_PAIRS:
                # Few pairs: every window in one dense call. Window w's time [0, L_w] is rescaled to [0, L0]
                # (velocities times L_w / L0, rounded outward): the same set of positions, one t_max.
                scale = scales[None, :, None]
                sa = np.empty_like(oa)
                sa[..., 0], sa[..., 1] = _mul_out(oa[..., 0], scale, -1), _mul_out(oa[..., 1], scale, 1)
                sc = np.empty((idx.size, *ca.shape[1:]))
                sc[..., 0], sc[..., 1] = _mul_out(ca[idx, ..., 0], scale, -1), _mul_out(ca[idx, ..., 1], scale, 1)
                res = collision_free(
                    np.moveaxis(sa, 1, 0)[:, :, None],
                    np.moveaxis(ob, 1, 0)[:, :, None],
                    np.moveaxis(sc, 1, 0)[:, None],
                    np.moveaxis(cb[idx], 1, 0)[:, None],
                    base_len,
                    s_min,
                    slices=p.slices,
                )
                ok &= res.all(axis=0)
            else:
                for w, length in enumerate(lengths):
                    ok &= collision_free_matrix(
                        oa[:, w], ob[:, w], ca[idx, w], cb[idx, w], length, s_min, slices=p.slices
                    )
            # A boat is no threat to itself (its own AIS reports are already out: fresh fleet MMSIs are).
            where = {int(c): j for j, c in enumerate(idx)}
            for r, bid in enumerate(owners):
                j = where.get(col[bid])
                if j is not None:
                    ok[r, j] = True
            return ok

        ids = [b.boat_id for b in mine]
        line_win = {i: line[i].windows(grid) for i in ids}
        ok_line = proven([line_win[i] for i in ids], ids)
        stats.pairs_unproven += int((~ok_line).sum())
        ais_cols = np.arange(m_ais, dtype=np.intp)
        # Fleet boats near each of ours (others cannot meet it within the horizon): the sequential part of
        # the cycle only looks at those columns.
        pos = np.array([geo[b.boat_id].xy for b in fleet])
        far = max(g.v_max for g in geo.values()) * (p.horizon_s + max(g.dt_s for g in geo.values()))
        near_m = 2.0 * (far + 2.0 * p.anchor_radius_m + p.reaction_s * 10.0) + 1000.0
        fleet_col = np.array([col[f.boat_id] for f in fleet], dtype=np.intp)
        near_cols: dict[str, NDArray[np.intp]] = {}
        for b in mine:
            d = np.hypot(*(pos - geo[b.boat_id].xy).T)
            near_cols[b.boat_id] = fleet_col[d <= near_m]
        # Batched against the AIS contacts (their boxes do not change within the cycle): the anchor of every
        # boat that may anchor, and the escape courses of those whose anchor is not proven by that alone.
        may = [r for r, b in enumerate(mine) if not ok_line[r].all() or b.avoidance.mode == "anchor"]
        anchor_win = {
            r: _anchor_traj(line[ids[r]], geo[ids[r]], p, mine[r].status.mode == "anchor").windows(grid) for r in may
        }
        res = proven([anchor_win[r] for r in may], [ids[r] for r in may], ais_cols)
        ok_anchor_ais = {r: res[n] for n, r in enumerate(may)}
        escape: dict[int, tuple[Array, list[tuple[Array, Array]], NDArray[np.bool_]]] = {}
        if p.evade:
            need = [r for r in may if not ok_anchor_ais[r].all()]
            cands = {r: self._escapes(mine[r], line[ids[r]], geo[ids[r]], grid) for r in need}
            flat = [w for r in need for w in cands[r][1]]
            if flat:
                res = proven(flat, [ids[r] for r in need for _ in cands[r][1]], ais_cols)
                at = 0
                for r in need:
                    k = len(cands[r][1])
                    escape[r] = (cands[r][0], cands[r][1], np.asarray(res[at : at + k].all(axis=1), dtype=bool))
                    at += k
        changed: set[int] = set()  # fleet columns re-planned earlier in this cycle
        verdicts: list[SafetyVerdict] = []
        for r, b in enumerate(mine):
            if cancelled():
                raise CycleCancelledError(f"cycle at t={t:.1f} cancelled at boat {b.boat_id}")
            near = near_cols[b.boat_id]
            recheck = np.array([c for c in near if c in changed], dtype=np.intp)
            if recheck.size:
                ok_line[r, recheck] = proven([line_win[b.boat_id]], [b.boat_id], recheck)[0]
            line_ok = ok_line[r]
            b.avoidance, paper_action, until = step(b.avoidance, t, bool(line_ok.all()), p.avoidance)
            action: Action = paper_action
            threats = self._names(~line_ok, con_mmsi)
            proven_safe = action == "normal"
            course_deg: float | None = None
            if action == "anchor":
                win = anchor_win.get(r)
                if win is None:  # not foreseen above (cannot happen: the machine anchors only then)
                    win = _anchor_traj(line[b.boat_id], geo[b.boat_id], p, b.status.mode == "anchor").windows(grid)
                    ok_ais = proven([win], [b.boat_id], ais_cols)[0]
                else:
                    ok_ais = ok_anchor_ais[r]
                ok_fleet = proven([win], [b.boat_id], near)[0]
                if ok_ais.all() and ok_fleet.all():
                    proven_safe = True
                else:
                    course = None
                    if r in escape:
                        courses, trajs, ok_esc = escape[r]
                        for j in np.flatnonzero(ok_esc):  # nearest to the line's course first
                            if proven([trajs[int(j)]], [b.boat_id], near)[0].all():
                                course = float(courses[int(j)])
                                break
                    if course is not None:
                        action, until, proven_safe = "evade", None, True
                        course_deg = float(wrap_360(theta_to_compass_deg(course)))
                        course_deg = 0.0 if course_deg >= 360.0 else course_deg
                    else:
                        bad = set(self._names(~ok_ais, con_mmsi[:m_ais]))
                        bad |= set(self._names(~ok_fleet, [con_mmsi[int(j)] for j in near]))
                        threats = sorted(set(threats) | bad)
            v = SafetyVerdict(
                boat_id=b.boat_id,
                t=t,
                horizon_s=p.horizon_s,
                proven_safe=proven_safe,
                action=action,
                anchor_until=until if action == "anchor" else None,
                evade_course_deg=course_deg,
                threats=tuple(threats[:MAX_THREATS]),
                valid_until=t + p.valid_s,
            )
            verdicts.append(v)
            b.verdict = v
            set_plan(b)
            changed.add(col[b.boat_id])
            setattr(stats, action, getattr(stats, action) + 1)
            stats.unproven += not proven_safe
        return verdicts

    # -- helpers ----------------------------------------------------------------------------------------
    def _forget(self, t: float) -> None:
        p = self.params
        for boat_id in [k for k, b in self.boats.items() if t - b.status.t > p.drop_after_s]:
            del self.boats[boat_id]
        self.table.prune(t, p.box_params.drop_after_s)

    def _frame(self, fleet: Sequence[FleetBoat]) -> LocalFrame:
        if fleet:
            lat = float(np.mean([b.status.lat_deg for b in fleet]))
            # Mean of unit vectors: longitudes near the antimeridian average correctly.
            lon_r = np.radians([b.status.lon_deg for b in fleet])
            lon = math.degrees(math.atan2(float(np.sin(lon_r).sum()), float(np.cos(lon_r).sum())))
            return LocalFrame.from_deg(lat, max(-180.0, min(180.0, lon)))
        fix = next((c.latest for c in self.table.values() if c.latest is not None), None)
        if fix is not None:
            return LocalFrame.from_deg(fix.lat_deg, fix.lon_deg)
        return LocalFrame.from_deg(0.0, 0.0)

    def _wind(self, boat: FleetBoat) -> tuple[float | None, float]:
        """``(psi, speed)`` of the boat's own wind, or ``(None, rated_wind_mps)`` when it is unknown or stale
        (docs/traffic.md §3.10: another boat's wind is no bound on this one's, a default speed no bound at all;
        the bound the engine can stand on is the wind the boats are rated to sail in)."""
        p = self.params
        if (
            boat.wind_psi_rad is not None
            and boat.wind_speed_mps is not None
            and boat.status.t - boat.wind_t_s <= p.wind_stale_s
        ):
            return boat.wind_psi_rad, boat.wind_speed_mps
        return None, p.rated_wind_mps

    def wind_known(self, boat: FleetBoat) -> bool:
        """Whether the boat's own wind is known and fresh (else it is boxed by ``rated_wind_mps``)."""
        return self._wind(boat)[0] is not None

    def _note_without_wind(self, mine: Sequence[FleetBoat]) -> tuple[str, ...]:
        """The boats of this shard without a known wind; logs each once when it loses (and gains) one."""
        p = self.params
        now = {b.boat_id for b in mine if not self.wind_known(b)}
        for boat_id in sorted(now - self._without_wind):
            log.warning(
                "boat %s: no wind known (no SensorFrame, no wind in its BoatStatus, or older than %.0f s): "
                "boxed in any direction at up to %.1f m/s (the rated %.0f m/s of wind)",
                boat_id,
                p.wind_stale_s,
                p.boat_speed_per_wind * p.rated_wind_mps + 0.5,
                p.rated_wind_mps,
            )
        for boat_id in sorted((self._without_wind - now) & {b.boat_id for b in mine}):
            log.info("boat %s: wind known again", boat_id)
        self._without_wind = (self._without_wind - {b.boat_id for b in mine}) | now
        return tuple(sorted(now))

    def _geometry(self, boat: FleetBoat, frame: LocalFrame, t: float) -> _Geometry:
        p = self.params
        st = boat.status
        xy = frame.project_deg(st.lat_deg, st.lon_deg)
        psi, wind = self._wind(boat)
        v_max = max(
            _sum_up(_prod_up(p.boat_speed_per_wind, wind), 0.5),
            _sum_up(_prod_up(st.sog_mps, _sum_up(1.0, p.speed_rel)), p.speed_abs_mps),
        )
        dt_lo, dt = _elapsed(t, st.t)
        radius = float(math.hypot(xy[0], xy[1])) + v_max * (dt + p.horizon_s) * 1.01 + 100.0
        k = float(frame.length_scale(radius))
        eps = float(frame.velocity_distortion(radius))
        if not (math.isfinite(k) and math.isfinite(eps)):
            k, eps = 2.0, 1.0  # beyond any bound: the whole disc (sound, useless)
        return _Geometry(
            xy=xy,
            dt_s=dt,
            dt_lo_s=dt_lo,
            k=k,
            eps=eps,
            psi=psi,
            v_max=v_max,
            heading_h=math.radians(p.heading_allowance_deg),
            drift_mps=p.drift_per_wind * wind,
            sog_mps=st.sog_mps,
        )

    def _own_radius(self, geo: dict[str, _Geometry]) -> float:
        h = self.params.horizon_s
        return max((float(math.hypot(*g.xy)) + g.v_max * (g.dt_s + h) for g in geo.values()), default=0.0)

    def _plan(
        self, boat: FleetBoat, line: _Traj, g: _Geometry, t: float, grid: Sequence[tuple[float, float]]
    ) -> tuple[Array, Array]:
        """A fleet boat as a contact, per window (docs/traffic.md §3.4): what its latest verdict makes it do.

        - anchored (``anchor_until`` after t): within twice the anchor radius of where it is;
        - evading (a verdict still valid): its course, and it may drop anchor at any time;
        - otherwise (normal, no verdict, stale verdict): its line, and it may drop anchor at any time (a boat
          whose verdicts stop anchors by its stale-verdict policy).
        Each later decision of that boat is proven against this boat's plan at that time, and each decision
        of this boat against that boat's plan: so every pair's current plans were proven compatible by the
        one that decided last (docs/traffic.md §3.4; replicas deciding in the same instant are the exception).
        """
        p = self.params
        v_map = _v_map(g.v_max, g)
        radius = _prod_up(p.anchor_radius_m, g.k, SPHERE_SCALE_HI)
        v = boat.verdict if p.verdicts_obeyed else None
        if v is not None and v.action == "anchor" and (v.anchor_until or v.valid_until) > t:
            gps = _sum_up(_prod_up(p.gps_accuracy_m, g.k, SPHERE_SCALE_HI), _prod_up(v_map, g.dt_s))
            here = _grow(_point_box(g.xy, gps), 2.0 * radius)
            return _Traj(((0.0, p.horizon_s, _square(_TINY_MPS), here),), here).windows(grid)
        if v is not None and v.action == "evade" and v.evade_course_deg is not None and t <= v.valid_until:
            psi, wind = self._wind(boat)
            # Unknown wind: no speed floor on the course (rated_wind_mps bounds the speed from above only).
            wind = wind if psi is not None else 0.0
            course = np.array([compass_deg_to_theta(v.evade_course_deg)])
            a, b = _evade_trajs(course, line, g, p, wind)[0].windows(grid)
        else:
            a, b = line.windows(grid)
        return _may_anchor(a, b, radius)

    def _escapes(
        self, boat: FleetBoat, line: _Traj, g: _Geometry, grid: Sequence[tuple[float, float]]
    ) -> tuple[Array, list[tuple[Array, Array]]]:
        """The candidate escape courses (paper frame, nearest to the line's course first) and their windows."""
        psi, wind = self._wind(boat)
        st = boat.status
        if psi is None or boat.mission is None or st.leg_index + 1 >= len(boat.mission.waypoints):
            return np.zeros(0), []
        wps = boat.mission.waypoints
        a_ll = latlon_deg_to_lonlat_rad(wps[st.leg_index].lat_deg, wps[st.leg_index].lon_deg)
        b_ll = latlon_deg_to_lonlat_rad(wps[st.leg_index + 1].lat_deg, wps[st.leg_index + 1].lon_deg)
        _, phi = line_frame(latlon_deg_to_lonlat_rad(st.lat_deg, st.lon_deg), a_ll, b_ll)
        courses = _candidate_courses(phi, psi, self.params)
        if courses.size == 0:
            return courses, []
        trajs = _evade_trajs(courses, line, g, self.params, wind)
        # Every candidate shares the piece times: one vectorised window computation for all of them.
        pieces = [(t0, t1, np.stack([tr.pieces[n][2] for tr in trajs]), np.stack([tr.pieces[n][3] for tr in trajs]))
                  for n, (t0, t1, _, _) in enumerate(trajs[0].pieces)]  # fmt: skip
        wa, wb = _windows_batch(pieces, grid)
        return courses, [(wa[j], wb[j]) for j in range(courses.size)]

    @staticmethod
    def _names(mask: NDArray[np.bool_], mmsi: Sequence[int | None]) -> list[int]:
        # An MMSI the wire cannot carry (30 bits hold up to 1,073,741,823; the schema stops at 9 digits) stays
        # an obstacle in every proof but is not named.
        return sorted({m for j in np.flatnonzero(mask) if (m := mmsi[int(j)]) is not None and 1 <= m <= MMSI_MAX})

    @staticmethod
    def _snapshot(t: float, frame: LocalFrame, ais: ContactBoxes) -> tuple[ContactSnapshot, int]:
        """Every AIS contact with its box (at most MAX_CONTACTS: the nearest to the frame's origin first)."""
        n = len(ais)
        order = np.argsort(np.hypot(ais.position_m[:, 0], ais.position_m[:, 1])) if n else np.zeros(0, dtype=int)
        # Only contacts whose MMSI the schema can carry are shown (see _names); they are still proven against.
        ids = np.asarray(ais.mmsi, dtype=np.int64)[order] if n else np.zeros(0, dtype=np.int64)
        order = order[(ids >= 1) & (ids <= MMSI_MAX)]
        chosen = order[:MAX_CONTACTS]
        lat0, lon0 = math.degrees(frame.origin[1]), math.degrees(frame.origin[0])
        lon0 = (lon0 + 180.0) % 360.0 - 180.0
        contacts = []
        for j in chosen:
            sog = float(ais.sog_mps[j])
            cog = float(ais.cog_deg[j])
            a = np.clip(ais.a[j], -1000.0, 1000.0)
            b = np.clip(ais.b[j], -2.0e7, 2.0e7)
            contacts.append(
                Contact(
                    mmsi=int(ais.mmsi[j]),
                    lat_deg=float(ais.lat_deg[j]),
                    lon_deg=float(ais.lon_deg[j]),
                    sog_mps=None if math.isnan(sog) or sog > 60.0 else sog,
                    cog_deg=None if math.isnan(cog) or not 0.0 <= cog < 360.0 else cog,
                    age_s=float(min(max(ais.age_s[j], 0.0), 86_400.0)),
                    box=ContactBox(
                        origin_lat_deg=lat0,
                        origin_lon_deg=lon0,
                        t0=t,
                        a_mps=((float(a[0, 0]), float(a[0, 1])), (float(a[1, 0]), float(a[1, 1]))),
                        b_m=((float(b[0, 0]), float(b[0, 1])), (float(b[1, 0]), float(b[1, 1]))),
                    ),
                )
            )
        return ContactSnapshot(t=t, contacts=tuple(contacts)), max(0, n - MAX_CONTACTS)
