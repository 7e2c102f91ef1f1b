"""The traffic engine's parameters, its per-boat state and the figures of a cycle (pure data)."""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from common.ais import TableParams
from common.ais.boxes import BoxParams
from common.avoidance import AvoidanceParams, AvoidanceState
from common.errors import InvalidArgumentError
from common.filters import WindFilter
from common.messages import (
    MAX_HORIZON_S,
    BoatStatus,
    ContactSnapshot,
    Mission,
    SafetyVerdict,
)
from common.validate import check_fields

__all__ = [
    "MIN_PERIOD_S",
    "CycleResult",
    "CycleStats",
    "EngineParams",
    "FleetBoat",
]

Array = NDArray[np.float64]


#: Shortest period: statuses come about once a second, and a shorter verdict life is spent in transit.
MIN_PERIOD_S = 1.0


POLAR_SECTORS = 12  # polar_per_wind: one factor per 15 deg of the angle off the wind, 0-180 deg


@dataclass(frozen=True, kw_only=True)
class EngineParams:
    """Everything the cycle assumes (docs/traffic.md §3 justifies each default). Seconds, metres, m/s.

    Attributes:
        period_s, horizon_s, anchor_s: the paper's timing (every minute, t_max = 10 min, anchor 10 min);
            period_s >= MIN_PERIOD_S, 2 x period_s <= horizon_s <= a day, anchor_s <= a day.
        lift_anchor_early: ``anchor_s`` as a maximum (beyond the paper, docs/traffic.md §3.2): every cycle of
            an anchored boat proves its line as resumed from where it is (from rest: ``reaction_s`` then
            ``turn_from_rest_s`` anywhere within reach, then the line's model at speeds up to v_max) and lifts the
            anchor (``normal``, proven) when that is proven. False: the paper's machine (anchored for the full
            ``anchor_s``, checks while anchored change nothing).
        rest_from_verdicts: which boats are boxed as resuming from rest (docs/traffic.md §3.2): those whose status
            says anchored or whose latest verdict anchors them or sends them on an evasion, and those told to follow
            their line again for ``reaction_s + turn_from_rest_s`` after that verdict; a boat sailing its line on an
            unproven ``normal`` verdict (nothing proven, enough nominal clearance) is boxed from its status. False:
            also every boat the paper's machine holds in ``anchor``, whatever it was told, for the full time.
        rest_turn_piece: a boat resuming from rest is boxed within ``v_max`` of where it is until its turn from
            rest ends, then along its line from where the turn ended (two pieces); False: one piece, the turn's
            reach grown onto the start box and the line's speeds from the cycle on (the reach counted twice).
        resume_tight: the leg's piece of a boat resuming from rest (``rest_turn_piece``) met with the lateral
            offsets that hold it (``reach.resume_caps``, docs/decisions.md §1.4): after the turn the boat is within
            the turn's reach or the corridor across the line, not both; False: the status box, corridor
            included, grown by the reach.
        resume_approach: with ``resume_tight``, also the return to the line after the turn (``reach.resume_caps``
            step 2): on a line away from the wind the offset falls at ``v_lo sin(delta) - drift`` from the turn's
            end. Off by default: its premise (on course at the evade speed floor ``turn_from_rest_s`` after the
            verdict) fails in ``common.sailboat`` for a boat at the virtual anchor whose turn passes through the
            wind (stopped by the rudder, 69 s from the verdict to its course; docs/decisions.md §1.4).
        heard_s: no verdict is proven safe before this long has passed since the engine's first input (status
            or AIS): a ship that has not reported yet is no contact, and "proven against the contacts known"
            is no proof then. 10 s is the longest position-report interval of a class A vessel under way
            (ITU-R M.1371: 2-10 s); class B (30 s) and slow or anchored class A (3 min) are not waited for.
        nominal_fallback: when nothing is proven (line, anchor, escapes), recommend the candidate (the anchor
            or an escape course) with the largest nominal clearance (box midpoints) instead of the anchor;
            still ``proven_safe=False`` (docs/traffic.md §3.3). False: an unproven anchor.
        nominal_clear_m: the nominal clearance that is enough: the first candidate (anchor, then the courses
            nearest to the line's) with at least this much is taken, else the one with the largest.
        nominal_slack_s: the nominal clearance's time slack: our midpoints are measured against each contact's
            at the same time and up to this many seconds earlier (not before the cycle time). The midpoints
            hold our boat still for its turn (35-50 s; a line from rest until the first window after
            ``reaction_s + turn_from_rest_s``: 120 s) while it sails on at once, so it may be that much early
            on its nominal path; a candidate crossing a contact's track just ahead of it (a faster vessel from
            astern) is then not "enough" (docs/decisions.md §1.3: 90 s measured). 0: the midpoints at their
            own times only.
        nominal_start_from_status: the anchor's and the escape courses' nominal tracks start where the boat's
            status, dead-reckoned over its age and ``reaction_s``, puts it (anchored: where it is), not at the
            midpoint of the line's start box (towards the line for a boat off it). Off by default: measured in
            the real services, it made the boat meeting a vessel head-on anchor off its evasion and then
            resume into the vessel (docs/decisions.md §1.3).
        prefer_evasion_from_fleet: when the anchor is proven but the line is blocked by fleet boats only, a
            proven escape course is preferred to the anchor (two fleet boats would otherwise each wait for
            the other, docs/decisions.md §1 cause 4). Off by default: measured, the two boats then take turns
            anchoring and evading (docs/decisions.md §3).
        prefer_evasion: a proven escape course is preferred to a proven anchor (the first proven one nearest to
            the line's course): a boat that sails on around a crossing ship loses a minute or two, one that
            anchors waits until the ship has cleared its line's box (docs/decisions.md §3).
        prefer_evasion_max_s: for at most this long in a row (six periods: a crossing is cleared in about five
            here); after it a proven anchor is taken again: a line that stays blocked (a slow vessel ahead on
            it, a fleet boat) would otherwise send the boat away for good.
        fleet_roles: two fleet boats whose lines block each other get a give-way / stand-on pair that lasts
            until the give-way boat's line is proven again (:func:`common.traffic.decide.fleet_roles`; COLREG
            rules 16-17): the boat decided first stands on and, while only boats giving way to it block its
            line, waits at a proven anchor instead of evading too; the other keeps out of the way (the choices
            above). False: every boat decides alone (measured: both evade the same way, then take turns
            anchoring and evading, and neither gets past; docs/decisions.md §1.2).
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
        boat_speed_per_wind, boat_speed_abs_mps: our boats' top speed over ground is at most
            ``boat_speed_per_wind * w + boat_speed_abs_mps`` at wind w (their own measured wind, drift included).
            Measured with the simulator's model and the boat node (``python -m tests.top_speed``: line following
            with tacks, evade courses, the anchors, turns between legs and verdicts, random starts, gusts; docs/
            decisions.md §1.6): at most 1.85 w at 0.5 m/s, 1.60 w at 3, 1.56 w at 5, 1.34 w at 25 (close-hauled,
            60 deg off the wind, is the fastest course the boat holds); 1.6 w + 1.0 m/s is at least 14 % above
            every speed seen up to the rated wind.
        polar_speed, polar_per_wind: where the course is known after a turn (an evade course past ``turn_s``), the
            top speed on headings ``theta`` off the wind is ``polar_per_wind[i] * w + boat_speed_abs_mps``, the
            largest factor of every 15 deg sector ``i`` the heading arc touches (``reach.course_top_speed``;
            measured per sector in docs/decisions.md §1.7: the close-hauled factor up to 75 deg, about 1.0-1.1
            on a reach and running, with a margin); never above ``boat_speed_per_wind`` nor below the status'
            ``SOG (1 + speed_rel) + speed_abs_mps``. Twelve factors, 0-15 deg off the wind first. Off by default:
            measured against the same second's wind, exceeded against the wind of the cycle (§1.7).
        rated_wind_mps: the most wind the fleet's boats are rated to sail in (the premise of the bound for a
            boat whose wind is unknown, docs/traffic.md §3.10): such a boat is boxed in any direction at up to
            ``boat_speed_per_wind * rated_wind_mps + boat_speed_abs_mps`` (41 m/s by default), with no evade
            speed floor.
        wind_stale_s: a boat's wind older than this (before its status) counts as unknown.
        evade_min_speed_per_wind: slowest speed through the water on an evade course (at least 65 deg off
            the wind) after the turn, as a multiple of the wind speed (measured with the boat node: at least
            0.75 w once on course, docs/decisions.md §1.6; 0.6 leaves room for lulls).
        turn_s: longest time to turn onto an evade course and reach its speed, for a boat under way, plus
            ``turn_wind_m / w`` (:func:`common.traffic.reach.evade_turn_s`). Measured with the boat node: up to
            34 s for turns of 60-105 deg, but a tack onto the course takes up to 54 s at 5 m/s and turns in
            0.5-2 m/s up to 140 s (docs/decisions.md §1.6, §1.8): a premise not met by 35 s.
        turn_from_rest_s: the same for a boat slower than the evade speed, and the time an anchored boat takes
            to get going on its line (``reaction_s + turn_from_rest_s``, no wind term).
        turn_wind_m: the evade turn's light-wind term, metres (a turn at wind w may take ``turn_wind_m / w``
            seconds longer). 0 by default: ``turn_s`` 60 s + 40 m / w is still exceeded in the sweep of
            docs/decisions.md §1.8 (2 m/s: 80 s; 8 m/s from slow: 91 s) and costs the overtaken boat of
            tests/acceptance/test_fleet_astern.py its proven evasions.
        switch_turn_s: longest turn onto a new leg's heading arc at a leg switch (measured with the in-process
            fleet, common.fleet_harness: at most 15.9 s over 39 switches of turns up to 135 deg, demo and
            three_boats scenarios, seeds 1-3; 25 s leaves room for a 180 deg turn).
        reaction_s: time base seconds between the cycle's ``t`` and the boat acting on the verdict.
        anchor_radius_m: how far from its anchor point the virtual anchor may take a boat (measured in the
            simulator: at most 74 m over 10 minutes).
        drift_mps: speed of a boat holding (done, hold): drift in the wind.
        hold_drift_from_wind: a holding boat with a known wind drifts downwind only (``reach.hold_velocity``:
            ``drift_per_wind`` x wind with the line's speed allowances, the heading allowance around the wind's
            direction), after coasting to a stop within ``hold_coast_m`` (measured in ``common.sailboat``: at most
            9 m for winds up to 25 m/s, docs/decisions.md §1.1); False or no wind: ``drift_mps`` in every direction.
        drift_per_wind: the hull's downwind drift while sailing, per m/s of wind (the model's p0 = 0.1).
        evade_step_deg: spacing of the candidate courses; no_go_margin_deg: their distance from the no-go zone.
        status_stale_s: a status older than this (time base seconds) makes the boat's own AIS report
            preferred as its contact and earns the boat no verdict; statuses older than ``drop_after_s`` are
            forgotten.
        max_future_s: a status (or the clock) more than this ahead of the newest observation is rejected.
        max_jump_mps: a status implying a faster move since the previous one is rejected.
        cluster_m: boats are proven in groups, each in a flat frame centred on it, every boat within this
            distance of its group's frame origin (the map's distortion bounds grow with the distance from the
            frame's origin; :mod:`common.traffic.grouping`).
        box_params, table_params: of :mod:`common.ais`.
    """

    period_s: float = 60.0
    horizon_s: float = 600.0
    anchor_s: float = 600.0
    lift_anchor_early: bool = True
    rest_from_verdicts: bool = True
    rest_turn_piece: bool = True
    resume_tight: bool = True
    resume_approach: bool = False
    heard_s: float = 10.0
    nominal_fallback: bool = True
    nominal_clear_m: float = 100.0
    nominal_slack_s: float = 90.0
    nominal_start_from_status: bool = False
    prefer_evasion_from_fleet: bool = False
    prefer_evasion: bool = True
    prefer_evasion_max_s: float = 360.0
    fleet_roles: bool = True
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
    boat_speed_per_wind: float = 1.6
    boat_speed_abs_mps: float = 1.0
    polar_speed: bool = False
    polar_per_wind: tuple[float, ...] = (1.6, 1.6, 1.6, 1.6, 1.6, 1.3, 1.2, 1.1, 1.1, 1.2, 1.3, 1.3)
    rated_wind_mps: float = 25.0
    wind_stale_s: float = 300.0
    evade_min_speed_per_wind: float = 0.6
    turn_s: float = 35.0
    turn_from_rest_s: float = 50.0
    turn_wind_m: float = 0.0
    switch_turn_s: float = 25.0
    reaction_s: float = 10.0
    anchor_radius_m: float = 100.0
    drift_mps: float = 1.0
    hold_drift_from_wind: bool = True
    hold_coast_m: float = 20.0
    drift_per_wind: float = 0.1
    evade_step_deg: float = 15.0
    no_go_margin_deg: float = 5.0
    status_stale_s: float = 120.0
    drop_after_s: float = 600.0
    max_future_s: float = 3600.0
    max_jump_mps: float = 60.0
    cluster_m: float = 40_000.0
    box_params: BoxParams = field(default_factory=BoxParams)
    table_params: TableParams = field(default_factory=TableParams)

    def __post_init__(self) -> None:
        check_fields(
            self,
            positive=(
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
                "prefer_evasion_max_s",
            ),
            non_negative=(
                "turn_wind_m",
                "margin_m",
                "own_extent_m",
                "gps_accuracy_m",
                "speed_rel",
                "speed_abs_mps",
                "boat_speed_abs_mps",
                "heading_allowance_deg",
                "evade_min_speed_per_wind",
                "reaction_s",
                "anchor_radius_m",
                "drift_mps",
                "hold_coast_m",
                "drift_per_wind",
                "no_go_margin_deg",
                "heard_s",
                "nominal_clear_m",
                "nominal_slack_s",
            ),
            ints={"windows": (1, 60), "slices": (1, 4096)},
        )
        i, n = self.shard
        if not (isinstance(i, int) and isinstance(n, int) and 0 <= i < n):
            raise InvalidArgumentError("shard", f"expected (index, count) with 0 <= index < count, got {self.shard!r}")
        for name in (
            "lift_anchor_early",
            "rest_from_verdicts",
            "resume_tight",
            "resume_approach",
            "nominal_fallback",
            "nominal_start_from_status",
            "prefer_evasion_from_fleet",
            "prefer_evasion",
            "fleet_roles",
        ):
            if not isinstance(getattr(self, name), bool):
                raise InvalidArgumentError(name, f"expected a bool, got {getattr(self, name)!r}")
        if not isinstance(self.polar_speed, bool):
            raise InvalidArgumentError("polar_speed", f"expected a bool, got {self.polar_speed!r}")
        pol = self.polar_per_wind
        if not (
            isinstance(pol, tuple)
            and len(pol) == POLAR_SECTORS
            and all(isinstance(f, float | int) and not isinstance(f, bool) and 0.0 < f < math.inf for f in pol)
        ):
            raise InvalidArgumentError("polar_per_wind", f"expected {POLAR_SECTORS} positive factors, got {pol!r}")
        if any(f < self.evade_min_speed_per_wind for f in pol):
            raise InvalidArgumentError("polar_per_wind", "every factor must be at least evade_min_speed_per_wind")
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

    @functools.cached_property
    def avoidance(self) -> AvoidanceParams:
        """The paper's machine's timing (built once: every boat's decision asks for it)."""
        return AvoidanceParams(
            period_s=self.period_s, horizon_s=self.horizon_s, anchor_s=self.anchor_s, lift_early=self.lift_anchor_early
        )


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
    evading_since_t: float | None = None  # cycle time of the first of this boat's evade verdicts in a row (ours)
    resume_t_s: float | None = None  # the verdict that sent it back to its line after a rest (resume_time)
    gives_way_to: set[str] = field(default_factory=set)  # fleet boats it keeps out of the way of (fleet_roles)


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
    before_heard: int = 0  # verdicts left unproven: the engine's first input was less than heard_s before
    snapshot_truncated: int = 0
    without_wind: tuple[str, ...] = ()  # boats of this shard whose wind is unknown (boxed by rated_wind_mps)


@dataclass(frozen=True)
class CycleResult:
    """Verdicts (one per boat of this shard with a fresh status), the snapshot, and figures."""

    verdicts: tuple[SafetyVerdict, ...]
    snapshot: ContactSnapshot
    stats: CycleStats
