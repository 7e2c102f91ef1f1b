"""The traffic service's cycle: contacts + fleet statuses + a time -> one SafetyVerdict per boat and a snapshot.

No bus, no clock, no sockets: :class:`TrafficEngine` is fed validated messages and raw NMEA with their times
and asked for a :meth:`TrafficEngine.cycle` at a time ``t_s`` of the fleet's time base (docs/traffic.md §2).
Everything is in the local flat frame of the cycle (:class:`common.ais.LocalFrame` around the fleet's mean
position; x East, y North, metres) and in the paper's angles (radians from East, counter-clockwise).

**What is proven** (paper Section 4, Proposition 1, as corrected in :mod:`common.collision`). For every boat
of this shard the engine builds trajectory boxes ``m0(tau) in [b0] + tau [a0]``, ``tau in [0, horizon_s]``
after ``t_s``, for each thing the boat may do:

- *line*: following its mission (current leg inside its corridor, then the next legs if reachable within
  the horizon, then holding at the end), :func:`common.traffic.reach.line_traj`;
- *anchor*: the virtual anchor of the boat service started somewhere the boat can reach within
  ``reaction_s``, :func:`common.traffic.reach.anchor_traj`;
- *evade* on a course c: a turn of at most ``turn_s`` then course c at a speed between
  ``evade_min_speed`` and the boat's maximum, :func:`common.traffic.reach.evade_trajs`.

and tests them against every contact: AIS contacts (:mod:`common.ais` boxes) and the other fleet boats,
whose box is the hull of everything *they* may do (line and anchor, plus their evade course if their latest
verdict says so). A contact's hull radius, our hull radius and a margin give a per-contact safety distance,
applied by widening that contact's position box (exact: being within s per coordinate is ``u t + w' = 0``
for some ``w'`` in ``[w] + [-s, s]^2``).

**The decision per boat** (paper Section 4 "Method for avoiding collisions", :mod:`common.avoidance`, then
beyond the paper):

1. Step 1: the line is checked; the paper's state machine (:func:`common.avoidance.step`) turns the verdict
   into normal or anchor (anchor for at most ``anchor_s``: with ``lift_anchor_early`` an anchored boat's
   line, as resumed from rest, is checked every cycle and a proven one lifts the anchor; docs/traffic.md §3.2).
2. When the machine says anchor, the anchor box is checked too, and candidate courses (both close-hauled
   tacks, and a grid of courses outside the no-go zone, bearing away and 90 deg off included) are tested with
   the same proof: the proven one nearest to the line's course is recommended (``action="evade"``) when the
   anchor is not proven (a vessel heading for where we are), and also before a proven anchor with
   ``prefer_evasion``. If nothing is proven, the verdict says so (``proven_safe=False``, threats) and
   recommends the line, the anchor or a course with enough nominal clearance (``nominal_fallback``).
3. No verdict is proven safe before ``heard_s`` after the engine's first input (a ship not heard yet is no
   contact).

``proven_safe`` is True exactly when the recommended action's trajectory box is proven collision-free over
``horizon_s`` from ``t``; ``threats`` are the MMSIs of the contacts not proven safe for the line (plus, when
nothing is proven, those not proven for the anchor). Fleet boats without an MMSI cannot be named.

Bad input never raises here: :meth:`TrafficEngine.on_status` returns a rejection reason for implausible
statuses (the service counts it), NMEA goes through the :class:`common.ais.ContactTable`, which counts.
"""

import functools
import logging
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from common.ais import ContactTable, LocalFrame
from common.ais.boxes import ContactBoxes, fix_table, frame_boxes, frame_fixes
from common.ais.projection import SPHERE_SCALE_HI
from common.avoidance import AvoidanceState, step
from common.errors import ServiceError
from common.frames import (
    compass_deg_to_theta,
    latlon_deg_to_lonlat_rad,
    wind_from_deg_to_psi,
)
from common.geodesy import distance_m, enu_from_lonlat
from common.intervals import sub_up
from common.messages import (
    MAX_CONTACTS,
    MAX_THREATS,
    MAX_WIND_MPS,
    MMSI_MAX,
    Action,
    BoatStatus,
    Mission,
    SafetyVerdict,
    trusted,
    wire_ais_name,
)
from common.traffic.cutoff import Cutoff, unit_vectors
from common.traffic.decide import decide, fleet_roles, resume_time
from common.traffic.grouping import frames_of, partition
from common.traffic.nominal import (
    NominalChords,
    NominalContacts,
    NominalSlack,
    box_mid,
    nominal_chords,
    nominal_clearance,
    nominal_clearance_upto,
    nominal_one_clearance,
    nominal_pick,
    nominal_rows_clearance,
    nominal_slack,
    readback_courses,
    same_choice,
    window_starts,
)
from common.traffic.openwater import OpenWater, reach_radius, reach_squares_near, rest_bound_s, window_max_s
from common.traffic.params import CycleResult, CycleStats, EngineParams, FleetBoat
from common.traffic.proofs import RowNames, WindowedContacts
from common.traffic.reach import (
    TINY_MPS,
    Geometry,
    Traj,
    anchor_traj,
    candidate_courses,
    candidate_courses_many,
    elapsed,
    evade_trajs,
    evade_windows_many,
    grow,
    leg_course,
    line_traj,
    line_trajs,
    map_speed,
    may_anchor,
    point_box,
    prod_up,
    safety_extra,
    square,
    sum_up,
    time_grid,
    windows_batch,
    windows_many,
)
from common.traffic.shard import in_shard
from common.traffic.snapshot import shown, snapshot_of
from common.validate import finite_float

__all__ = [
    "CycleCancelledError",
    "TrafficEngine",
]

Array = NDArray[np.float64]
log = logging.getLogger(__name__)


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


def _normal_verdict(t: float, horizon_s: float, proven_safe: bool, valid_until: float) -> SafetyVerdict:
    """The verdict of a boat proven on its line (``normal``, no threats), validated, but for its boat_id; one
    per cycle (``valid_until`` and ``horizon_s`` are above 0: only ``t`` may be a signed zero)."""
    return _normal_verdict_of(t, math.copysign(1.0, t), horizon_s, proven_safe, valid_until)


@functools.lru_cache(maxsize=4)
def _normal_verdict_of(
    t: float, _sign: float, horizon_s: float, proven_safe: bool, valid_until: float
) -> SafetyVerdict:
    return SafetyVerdict(
        boat_id="_",
        t=t,
        horizon_s=horizon_s,
        proven_safe=proven_safe,
        action="normal",
        anchor_until=None,
        evade_course_deg=None,
        threats=(),
        valid_until=valid_until,
    )


@dataclass
class _Group:
    """One group's cycle state (:meth:`TrafficEngine._group`): its boats' geometry and lines, the contacts."""

    t: float
    grid: tuple[tuple[float, float], ...]
    geo: dict[str, Geometry]
    line: dict[str, Traj]
    line_win: dict[str, tuple[Array, Array]]
    proof: WindowedContacts
    extra: Array  # per-contact safety beyond the common one
    col: dict[str, int]  # fleet boat -> its contact column
    con_mmsi: list[int | None]
    m_ais: int
    pos: Array  # fleet boats' positions
    fleet_col: NDArray[np.intp]
    half: Array  # per fleet boat (as pos): its reach square's half width plus its safety distance
    fixed: NDArray[np.bool_]  # per contact column: a fleet boat whose plan is to stay where it is (anchored, holding)
    anchored: dict[str, tuple[Array, Array]] = field(default_factory=dict)  # plans once anchored, if foreseen
    on_line: set[str] = field(default_factory=set)  # boats whose column holds their line's plan (set_plans)
    ids: dict[int, str] = field(default_factory=dict)  # contact column -> fleet boat (filled when first needed)


@dataclass
class _Reach:
    """:meth:`TrafficEngine._reach_of`: per boat its position, ``(psi, wind, v_max, dt_lo, dt)``, and the map's
    length scale and velocity distortion over its reach from the frame's origin (2 and 1 beyond any bound)."""

    boats: Sequence[FleetBoat]
    xy: Array
    rows: list[tuple[float | None, float, float, float, float]]
    k: list[float]
    eps: list[float]


@dataclass
class _Batch:
    """The group's proofs against the AIS contacts (:meth:`TrafficEngine._batched`)."""

    ok_line: NDArray[np.bool_]  # (boats, contacts), rechecked against re-planned fleet boats
    anchor_win: dict[int, tuple[Array, Array]]
    ok_anchor_ais: dict[int, NDArray[np.bool_]]
    escape: dict[int, tuple[Array, Array, Array, NDArray[np.bool_]]]  # courses, windows a, b, proven vs AIS
    near_cols: dict[str, NDArray[np.intp]]
    ok_anchor_fleet: dict[int, NDArray[np.bool_]]  # against every fleet boat's plan at the start of the group
    changed: NDArray[np.bool_]  # per contact column: a fleet boat re-planned earlier in this cycle
    # Per boat (row), the nominal clearance of its fallback candidates against its unproven AIS contacts
    # (filled lazily, for many boats at once, by TrafficEngine._nominal_ais).
    nominal_ais: dict[int, Array] = field(default_factory=dict)
    # Per row, its candidates' box midpoints and chords (a, b, chords), and those of the AIS contacts (lazily).
    nominal_own: dict[int, tuple[Array, Array, NominalChords]] = field(default_factory=dict)
    nominal_con: NominalContacts | None = None
    nominal_cols: dict[int, NDArray[np.intp]] = field(default_factory=dict)  # per row, its unproven AIS columns
    # The fleet columns' box midpoints (a, b; (fleet boats, W, 2), by column - m_ais) for the fallback's fleet
    # part (lazily), and the columns whose plan was set since (refreshed when next read).
    nominal_fleet_mid: tuple[Array, Array] | None = None
    nominal_fleet_stale: set[int] = field(default_factory=set)
    starts: tuple[float, ...] = ()  # the windows' starts (g0 of the grid)
    mmsi: NDArray[np.int64] = field(default_factory=lambda: np.zeros(0, dtype=np.int64))  # TrafficEngine._names
    boats: Sequence[FleetBoat] = ()  # the group's boats, by row
    # The rechecks proven ahead (TrafficEngine._recheck_ahead): per row, per column re-planned before it, the
    # verdict of its line and of its anchor (None: not asked) against that column's plan; the columns
    # re-planned since the last such pass; per row and fleet boat (column - m_ais), whether it is near.
    pending: list[int] = field(default_factory=list)
    within: NDArray[np.bool_] = field(default_factory=lambda: np.zeros((0, 0), dtype=bool))
    ahead_known: NDArray[np.bool_] = field(default_factory=lambda: np.zeros((0, 0), dtype=bool))
    ahead_line: NDArray[np.bool_] = field(default_factory=lambda: np.zeros((0, 0), dtype=bool))
    ahead_anchor: NDArray[np.bool_] = field(default_factory=lambda: np.zeros((0, 0), dtype=bool))
    # Per row, its escape courses as a verdict reads them back where not the candidate's float, with their
    # windows (TrafficEngine._escape_readback).
    escape_back: dict[int, tuple[Array, Array, Array]] = field(default_factory=dict)
    # What the rechecks need (TrafficEngine._decide_boat): per row, its line and its anchor proven against
    # every AIS contact, whether its anchor is foreseen; per column, whether it has an MMSI to name; the
    # windows of every row's line then of every foreseen anchor, stacked, and per row its anchor's index (-1).
    line_ais_ok: NDArray[np.bool_] = field(default_factory=lambda: np.zeros(0, dtype=bool))
    anchor_ais_ok: NDArray[np.bool_] = field(default_factory=lambda: np.zeros(0, dtype=bool))
    has_anchor: NDArray[np.bool_] = field(default_factory=lambda: np.zeros(0, dtype=bool))
    named: NDArray[np.bool_] = field(default_factory=lambda: np.zeros(0, dtype=bool))
    own_a: Array = field(default_factory=lambda: np.zeros((0, 0, 2, 2)))
    own_b: Array = field(default_factory=lambda: np.zeros((0, 0, 2, 2)))
    anchor_at: NDArray[np.intp] = field(default_factory=lambda: np.zeros(0, dtype=np.intp))
    # Per row, the MMSIs (ascending, each once) of the AIS contacts its line, its anchor (rows that may anchor)
    # is not proven against (settled in _batched, the fleet columns are not; arrays rather than a list per row:
    # fewer objects for the collector to scan).
    line_ais_names: RowNames | None = None
    anchor_ais_names: RowNames | None = None
    anchor_row: dict[int, int] = field(default_factory=dict)  # row -> its row of anchor_ais_names (may's order)


_NO_COLS: NDArray[np.intp] = np.zeros(0, dtype=np.intp)
# The cycle groups its boats in its own frame within this fraction of cluster_m, then checks cluster_m in each
# group's frame: the two frames' distances differ by the map's distortion, 1e-3 of 40 km some 300 km away.
_GROUP_SLACK = 0.99


class TrafficEngine:
    """The traffic service's state and cycle (module docstring). Not thread-safe: one thread drives it."""

    def __init__(self, params: EngineParams | None = None, *, batch_boats: bool = True) -> None:
        """``batch_boats=False`` proves each boat's line, anchor and escapes on its own (the straightforward
        reference of the batched proofs, for tests and benchmarks; the verdicts are the same)."""
        self.params = params if params is not None else EngineParams()
        self.batch_boats = batch_boats
        # The open-water fast path (openwater.py; with the batched proofs only): False proves every boat in
        # its group (the reference the fast path is tested against).
        self.open_water = True
        self.table = ContactTable(self.params.table_params)
        self.boats: dict[str, FleetBoat] = {}
        self.newest_t: float | None = None  # newest observation time (status t, wind t)
        self.last_cycle_t: float | None = None
        self._pending_missions: dict[str, Mission] = {}
        self._without_wind: set[str] = set()  # boats logged as having no wind (logged again once they have one)
        # Per boat, the frame-independent part of its geometry at the cycle time _speeds_t (_reach_of).
        self._speeds_t: float | None = None
        self._speeds_params: EngineParams | None = None
        self._speeds: dict[
            str,
            tuple[
                BoatStatus, tuple[float | None, float | None, float], tuple[float | None, float, float, float, float]
            ],
        ] = {}
        # Time of the first input (an accepted status or any NMEA): no verdict is proven safe before heard_s
        # after it (EngineParams.heard_s: a ship not heard yet is no contact).
        self.first_input_t: float | None = None

    # -- inputs -----------------------------------------------------------------------------------------
    def _observe(self, t_s: float) -> None:
        if self.newest_t is None or t_s > self.newest_t:
            self.newest_t = t_s
        self._heard_from(t_s)

    def _heard_from(self, t_s: float) -> None:
        if self.first_input_t is None and math.isfinite(t_s):
            self.first_input_t = float(t_s)

    def heard(self, t_s: float) -> bool:
        """Whether every contact had time to report once by ``t_s``: ``heard_s`` since the first input."""
        return self.first_input_t is not None and t_s >= self.first_input_t + self.params.heard_s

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
                # about now (line_traj allows switch_turn_s for it).
                boat.leg_switch_t_s = status.t
            boat.status = status
        self._observe(status.t)
        if status.wind_from_deg is not None and status.wind_speed_mps is not None:
            # The boat's own smoothed wind (docs/contract.md §4): used unless a sensor frame is fresher (on_wind).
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

    def on_verdict(self, verdict: SafetyVerdict) -> str:
        """A verdict any replica sent (ours included): other fleet boats' evade courses shape their boxes.
        Returns '' when used (or harmlessly ignored: an unknown boat, an older verdict), else why it was
        refused, for the caller to count: a verdict more than ``max_future_s`` ahead of the newest observation
        (as a status would be) would keep its boat "in force" and its resumption from rest far ahead."""
        if self.newest_t is not None and verdict.t > self.newest_t + self.params.max_future_s:
            return (
                f"t={verdict.t!r} is more than max_future_s={self.params.max_future_s:g} s ahead of the newest "
                f"observation ({self.newest_t:.1f})"
            )
        boat = self.boats.get(verdict.boat_id)
        if boat is not None and (boat.verdict is None or verdict.t >= boat.verdict.t):
            boat.resume_t_s = resume_time(boat.resume_t_s, boat.verdict, boat.status.mode, verdict)
            boat.verdict = verdict
        return ""

    def ingest_nmea(self, data: bytes | str, t_s: float, source: str = "") -> int:
        """Feed raw NMEA (one or more lines) received at ``t_s``; returns the contacts updated. Never raises."""
        self._heard_from(t_s)
        return self.table.ingest(data, t_s, source)

    def ingest_nmea_line(self, line: bytes | str, t_s: float, source: str = "") -> bool:
        """Feed one NMEA line received at ``t_s``; True when it updated a contact. Never raises."""
        self._heard_from(t_s)
        return self.table.ingest_line(line, t_s, source)

    def ingest_nmea_lines(self, lines: list[bytes], t_s: float, source: str = "") -> int:
        """Feed NMEA lines all received at ``t_s``; returns the contacts updated. Never raises."""
        self._heard_from(t_s)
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
        takes up to a second of CPU (more on a loaded host), and a stopping service must not wait for it
        (raises :class:`CycleCancelledError`).

        ``t_s`` is raised to the newest status time if below it (boxes are dead-reckoned forward only).
        Boats are grouped (:meth:`groups`: each within ``cluster_m`` of its group's frame origin); each group
        is proven in its own flat frame (centred on it: the map's distortion bounds stay small) against every
        contact within reach. Boats are decided one after the other (group by group, by id within each); a
        boat decided earlier in the cycle is a contact of the later ones with its new plan (so two fleet boats
        meeting do not both anchor forever).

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
        frame = self.frame_for(fleet)
        fresh_mmsi = {b.status.mmsi for b in fleet if b.status.mmsi is not None}
        # The frame-independent part of the contact boxes, once for the cycle's frame and every group's.
        fixes = fix_table(self.table, t_s=t, params=p.box_params)
        fresh_arr = np.fromiter(fresh_mmsi, dtype=np.int64, count=len(fresh_mmsi))
        # The contacts in the cycle's frame (its range test): counted, and the nearest boxed for the snapshot.
        seen = frame_fixes(fixes, frame=frame, horizon_s=p.horizon_s)
        stats.contacts = len(seen) - int(np.isin(seen.mmsi, fresh_arr).sum())
        chosen = shown(seen.position_m, seen.mmsi)
        rows = np.sort(chosen)
        snapshot = snapshot_of(
            t,
            frame,
            seen.boxes(rows),
            np.searchsorted(rows, chosen),
            [
                None if (c := fixes.contacts[k]).name is None else wire_ais_name(c.name)
                for k in seen.contact[chosen].tolist()
            ],
        )
        stats.snapshot_truncated = max(0, len(seen) - MAX_CONTACTS)
        mine = list(fleet) if p.shard[1] == 1 else [b for b in fleet if in_shard(b.boat_id, p.shard)]
        stats.boats = len(mine)
        stats.without_wind = self._note_without_wind(mine)
        if not mine:
            return CycleResult((), snapshot, stats)
        stats.fleet_contacts = len(fleet)
        # One projection of every fleet boat (array arithmetic: the floats of one call per boat).
        fleet_xy = frame.project_deg(
            np.array([b.status.lat_deg for b in fleet]), np.array([b.status.lon_deg for b in fleet])
        ).reshape(len(fleet), 2)
        at = {b.boat_id: n for n, b in enumerate(fleet)}
        mine_rows = np.array([at[b.boat_id] for b in mine], dtype=np.intp)
        parts, frames = self._group_parts(mine, fleet_xy[mine_rows])
        groups = [[mine[n] for n in part.tolist()] for part in parts]
        cells = [mine_rows[part] for part in parts]  # each group's boats, rows of fleet_xy
        verdicts: list[SafetyVerdict] = []
        # The cut-off of every group's contacts, from bounds that hold this cycle (common/traffic/cutoff.py,
        # docs/traffic.md §3.11.c): the fleet boats whose reach squares may meet one of a group's boats', and
        # the AIS contacts whose boxes over the horizon may.
        ow = OpenWater.of(p, t, fleet, [self._wind(b)[1] for b in fleet], window_max_s(time_grid(p)))
        origins = np.array([f.origin for f in frames], dtype=np.float64).reshape(len(groups), 2)
        cut = Cutoff.of(ow, float(np.abs(origins[:, 1]).max()))
        near_all, r_all, h_all = cut.fleet_near(cells, unit_vectors(origins))
        # Per group: its fleet contacts, AIS boxes and the AIS columns that are not fresh fleet boats (computed
        # once, for the open-water test and the group).
        setup: dict[int, tuple[list[FleetBoat], ContactBoxes, NDArray[np.bool_]]] = {}

        def group_setup(c: int) -> tuple[list[FleetBoat], ContactBoxes, NDArray[np.bool_]]:
            if c not in setup:
                local = frames[c]
                near = [fleet[n] for n in np.flatnonzero(near_all[c]).tolist()]
                # Only the contacts whose boxes may meet the group's are boxed in this frame (all of them:
                # the same boxes without the mask's gather).
                only = cut.ais_near(fixes, local.origin, float(r_all[c]), float(h_all[c]))
                boxes = frame_boxes(fixes, frame=local, horizon_s=p.horizon_s, contacts=None if only.all() else only)
                setup[c] = (near, boxes, ~np.isin(boxes.mmsi, fresh_arr))
            return setup[c]

        def ais_of(c: int) -> tuple[ContactBoxes, NDArray[np.bool_]]:
            return group_setup(c)[1:]

        clear: list[NDArray[np.bool_]] = [np.zeros(len(group), dtype=bool) for group in groups]
        if self.open_water and self.batch_boats:
            # Boats apart from everything (openwater.py): their verdicts without the group's proofs, the
            # others' proofs as they would be with them (docs/traffic.md §3.11, "The open-water fast path").
            clear = ow.select(
                cells,
                origins,
                fleet_xy,
                fixes,
                bool(fixes.afar.any()),
                ais_of,
                (cut.ais_reach_m, near_all, r_all, h_all),
            )
        # The paper's machine on a proven line is a function of the boat's state alone: each distinct state (most
        # boats are in one) is stepped once.
        stepped: dict[AvoidanceState, tuple[AvoidanceState, Action, float | None]] = {}
        for c, group in enumerate(groups):
            if cancelled():
                raise CycleCancelledError(f"cycle at t={t:.1f} cancelled")
            fast: dict[str, tuple[AvoidanceState, Action, float | None]] = {}
            for b in (b for b, ok in zip(group, clear[c].tolist(), strict=True) if ok):
                state = stepped.get(b.avoidance)
                if state is None:
                    state = stepped[b.avoidance] = step(b.avoidance, t, True, p.avoidance)
                if state[1] == "normal":
                    fast[b.boat_id] = state
            slow = [b for b in group if b.boat_id not in fast]
            decided = {}
            if slow:
                near, local_ais, keep = group_setup(c)
                decided = {
                    v.boat_id: v for v in self._decide(t, frames[c], slow, near, local_ais, keep, stats, cancelled)
                }
            if fast:
                decided.update(self._open_water_verdicts(t, [b for b in group if b.boat_id in fast], fast, stats))
            verdicts += [decided[b.boat_id] for b in group]
        stats.verdicts = len(verdicts)
        return CycleResult(tuple(verdicts), snapshot, stats)

    def groups(
        self, mine: Sequence[FleetBoat], xy: Array | None = None
    ) -> tuple[list[list[FleetBoat]], list[LocalFrame]]:
        """The boats ``mine`` (sorted by id) in the cycle's groups, and each group's frame (docs/traffic.md
        §3.11.i): every boat within ``cluster_m`` of its group's frame origin (:meth:`frame_for` of the group),
        each boat in exactly one group, the groups in the order of their first boat, each sorted by id.

        :func:`common.traffic.grouping.partition` groups the boats in one flat frame (``xy``: their positions in
        the cycle's frame, (N, 2); None: in :meth:`frame_for` of ``mine``) within a slightly smaller radius; the
        radius is then checked in each group's own frame (distances from the origin are the great-circle ones:
        the map is azimuthal equidistant), and a group beyond it is grouped again with a smaller radius (a lone
        boat is at its own frame's origin)."""
        if not mine:
            return [], []
        if xy is None:
            xy = self.frame_for(mine).project_deg(
                np.array([b.status.lat_deg for b in mine]), np.array([b.status.lon_deg for b in mine])
            )
        parts, frames = self._group_parts(mine, np.asarray(xy, dtype=np.float64).reshape(len(mine), 2))
        return [[mine[n] for n in part.tolist()] for part in parts], frames

    def _group_parts(self, mine: Sequence[FleetBoat], xy: Array) -> tuple[list[NDArray[np.intp]], list[LocalFrame]]:
        """:meth:`groups` as positions into ``mine`` (ascending arrays), ``xy`` given."""
        p = self.params
        if not mine:
            return [], []
        lat_deg = np.array([b.status.lat_deg for b in mine], dtype=np.float64)
        lon_deg = np.array([b.status.lon_deg for b in mine], dtype=np.float64)
        lonlat = np.radians(np.stack([lon_deg, lat_deg], axis=-1).reshape(len(mine), 2))
        parts: list[NDArray[np.intp]] = []
        frames: list[LocalFrame] = []
        todo = [(np.arange(len(mine), dtype=np.intp), p.cluster_m * _GROUP_SLACK)]
        while todo:
            part, radius = todo.pop()
            found = [part[g] for g in partition(xy[part], radius)]
            local = frames_of(lat_deg, lon_deg, found)
            members = np.concatenate(found)
            origins = np.array([f.origin for f in local], dtype=np.float64).reshape(len(found), 2)
            d = enu_from_lonlat(np.repeat(origins, [g.size for g in found], axis=0), lonlat[members])
            far = np.hypot(d[:, 0], d[:, 1]) > p.cluster_m
            bounds = np.cumsum([0] + [g.size for g in found])
            for k, g in enumerate(found):
                if far[bounds[k] : bounds[k + 1]].any():
                    todo.append((g, radius * _GROUP_SLACK))
                else:
                    parts.append(g)
                    frames.append(local[k])
        by_first = sorted(range(len(parts)), key=lambda k: int(parts[k][0]))
        return [parts[k] for k in by_first], [frames[k] for k in by_first]

    def _open_water_verdicts(
        self,
        t: float,
        boats: Sequence[FleetBoat],
        states: dict[str, tuple[AvoidanceState, Action, float | None]],
        stats: CycleStats,
    ) -> dict[str, SafetyVerdict]:
        """The verdicts of boats whose line the group's proofs would prove against every contact (docs/traffic.md
        §3.11, "The open-water fast path"): what :meth:`_decide` and :meth:`_decide_boat` give and do for such a
        boat (the paper's machine on a proven line, ``normal``, no threats; the same state changes)."""
        p = self.params
        heard = self.heard(t)
        if not heard:
            stats.before_heard += len(boats)
        out = {}
        # Every such verdict is the same but for its boat: one validated, the others copies of it with their own
        # boat_id (a validated status' one: the same schema).
        same = _normal_verdict(t, p.horizon_s, heard, t + p.valid_s).__dict__
        for b in boats:
            b.avoidance, _, _ = states[b.boat_id]
            v = trusted(SafetyVerdict, {**same, "boat_id": b.boat_id})
            b.resume_t_s = resume_time(b.resume_t_s, b.verdict, b.status.mode, v)
            b.evading_since_t = None
            if p.fleet_roles:  # its line is proven: the boats it gave way to are forgotten (_stands_on)
                b.gives_way_to.clear()
            b.verdict = v
            out[b.boat_id] = v
        stats.normal += len(boats)
        stats.unproven += 0 if heard else len(boats)
        return out

    def _decide(  # noqa: PLR0917 - one group of the cycle: all of it is the cycle's state
        self,
        t: float,
        frame: LocalFrame,
        mine: Sequence[FleetBoat],
        fleet: Sequence[FleetBoat],
        ais: ContactBoxes,
        keep: NDArray[np.bool_],
        stats: CycleStats,
        cancelled: Callable[[], bool] = _NEVER,
    ) -> list[SafetyVerdict]:
        """The verdicts of ``mine`` (sorted by id) against ``ais`` (the columns ``keep``: not fresh fleet
        boats) and the fleet boats ``fleet``, in ``frame``.

        Steps: the group's contacts (:meth:`_group`), the proofs against the AIS contacts batched over every
        boat of the group (:meth:`_batched`), then each boat in turn against the fleet boats near it, whose
        plans change as boats are decided (:meth:`_decide_boat`)."""
        g = self._group(t, frame, mine, fleet, ais, keep)
        batch = self._batched(g, mine)
        stats.pairs_unproven += batch.ok_line.size - int(np.count_nonzero(batch.ok_line))
        if not self.heard(t):
            stats.before_heard += len(mine)
            log.info(
                "t=%.1f: verdicts not proven safe: %.0f s since the first input, every contact heard after %.0f s",
                t,
                t - (self.first_input_t if self.first_input_t is not None else t),
                self.params.heard_s,
            )
        verdicts: list[SafetyVerdict] = []
        for r, b in enumerate(mine):
            if cancelled():
                raise CycleCancelledError(f"cycle at t={t:.1f} cancelled at boat {b.boat_id}")
            v = self._decide_boat(g, batch, r, b)
            verdicts.append(v)
            if v.action != "evade":
                b.evading_since_t = None
            elif b.evading_since_t is None:
                b.evading_since_t = t
            b.verdict = v
            # A plan that the verdict left as it was (a boat sailing on) keeps the batched proofs against it.
            # A boat that planned its line and still does keeps the boxes _group put in its column: the same
            # arithmetic as _set_plan's, so they are not computed again.
            if b.boat_id in g.on_line and self._plans_line(b, t):
                replanned = False
            else:
                g.on_line.discard(b.boat_id)
                replanned = self._set_plan(g, b, self._escape_win(batch, r, v))
                batch.nominal_fleet_stale.add(g.col[b.boat_id])
            if replanned or not self.batch_boats:
                batch.changed[g.col[b.boat_id]] = True
                batch.pending.append(g.col[b.boat_id])
            setattr(stats, v.action, getattr(stats, v.action) + 1)
            stats.unproven += not v.proven_safe
        return verdicts

    def _group(  # noqa: PLR0917
        self,
        t: float,
        frame: LocalFrame,
        mine: Sequence[FleetBoat],
        fleet: Sequence[FleetBoat],
        ais: ContactBoxes,
        keep: NDArray[np.bool_],
    ) -> _Group:
        """A group's contacts per window: AIS (the columns ``keep``: other than fresh fleet boats), then every
        fleet boat's plan."""
        p = self.params
        mine_ids = {b.boat_id for b in mine}
        grid = time_grid(p)
        h = p.horizon_s
        if self.batch_boats:
            # Speeds, positions and length scales of every fleet boat in reach (the safety distances and the
            # bounds below need them all); the full geometry only for the boats kept.
            rch = self._reach_of(fleet, frame, t)
            own_radius = max(
                (
                    float(math.hypot(x, y)) + v[2] * (v[4] + h)
                    for (x, y), v in zip(rch.xy.tolist(), rch.rows, strict=True)
                ),
                default=0.0,
            )
            ks = rch.k
            all_pos = rch.xy
        else:
            geo = {b.boat_id: self.geometry(b, frame, t) for b in fleet}
            own_radius = self._own_radius(geo)
            ks = [geo[b.boat_id].k for b in fleet]
            all_pos = np.array([geo[b.boat_id].xy for b in fleet])
        # prod_up(c, SPHERE_SCALE_HI, k) per boat, as arrays (each product rounded up one step: the same floats).
        c_own = sum_up(2.0 * p.own_extent_m, p.margin_m)
        if c_own == 0.0:
            cs_fleet = [0.0] * len(fleet)
        else:
            cs_fleet = np.nextafter(np.nextafter(c_own * SPHERE_SCALE_HI, np.inf) * np.asarray(ks), np.inf).tolist()
        fleet_cs = dict(zip((b.boat_id for b in fleet), cs_fleet, strict=True))
        # Fleet boats near some boat of the group: only those are the group's fleet contacts, and the sequential
        # part of the cycle only looks at the columns of those near each boat. Near: their reach squares
        # (openwater.reach_radius: every box the engine builds for a boat, its line, later legs, resumption from
        # rest, anchor, escapes; grown by the boat's safety distance) are not apart on an axis. Others cannot
        # come within the safety distance of each other over the horizon (axis-aligned boxes: the Chebyshev
        # distance, not the Euclidean one, separates them; the kernel proves them).
        if self.batch_boats:
            dts, vs, winds = (np.array([v[i] for v in rch.rows], dtype=np.float64) for i in (4, 2, 1))
            eps_all = np.asarray(rch.eps, dtype=np.float64)
        else:
            dts = np.array([geo[b.boat_id].dt_s for b in fleet], dtype=np.float64)
            vs = np.array([geo[b.boat_id].v_max for b in fleet], dtype=np.float64)
            winds = np.array([self._wind(b)[1] for b in fleet], dtype=np.float64)
            eps_all = np.array([geo[b.boat_id].eps for b in fleet], dtype=np.float64)
        half_all = self._reach_half(t, fleet, dts, vs, winds, np.asarray(ks, dtype=np.float64), eps_all, cs_fleet, grid)
        ours = np.array([b.boat_id in mine_ids for b in fleet])
        if ours.all() or not self.batch_boats:
            kept = list(range(len(fleet)))
        else:
            near_any = reach_squares_near(all_pos, half_all, all_pos[ours], half_all[ours]).any(axis=1)
            kept = np.flatnonzero(ours | near_any).tolist()
        half = half_all[kept]
        if self.batch_boats:
            geo = dict(zip((fleet[n].boat_id for n in kept), self._geometries(rch, kept), strict=True))
        fleet = [fleet[n] for n in kept]
        if self.batch_boats:
            line = dict(
                zip(
                    geo_ids := [b.boat_id for b in fleet],
                    line_trajs(fleet, frame, [geo[i] for i in geo_ids], p, grid),
                    strict=True,
                )
            )
        else:
            line = {b.boat_id: line_traj(b, frame, geo[b.boat_id], p, grid) for b in fleet}
        win_a, win_b = self._windows(list(line.values()), grid)
        line_win = {i: (win_a[n], win_b[n]) for n, i in enumerate(line)}
        # A boat at rest (anchored, or told to) that follows its line again starts from rest: its line as
        # resumed (line_traj from_rest_s) is what is proven for it and what the others see as its plan. The
        # trajectory above keeps its start box (where an anchor or an evasion begins).
        rests = [(b, rest) for b in fleet if (rest := self._rest_left_s(b, t)) is not None]
        if rests and self.batch_boats:
            # Batched (line_trajs from_rest_s: the same floats as line_traj's, tests/unit/test_line_batch.py).
            rest_a, rest_b = windows_many(
                line_trajs(
                    [b for b, _ in rests], frame, [geo[b.boat_id] for b, _ in rests], p, grid, [r for _, r in rests]
                ),
                grid,
            )
            for n, (b, _) in enumerate(rests):
                line_win[b.boat_id] = (rest_a[n], rest_b[n])
        else:
            for b, rest in rests:
                line_win[b.boat_id] = line_traj(b, frame, geo[b.boat_id], p, grid, from_rest_s=rest).windows(grid)
        every = bool(keep.all())  # (no fleet boat among the AIS contacts: the arrays as they are, no gathers)
        a_ais = ais.a if every else ais.a[keep]
        b_ais = ais.b if every else ais.b[keep]
        m_ais = a_ais.shape[0]
        n_con = m_ais + len(fleet)
        ca = np.empty((n_con, len(grid), 2, 2))
        cb = np.empty((n_con, len(grid), 2, 2))
        # Each contact's velocity box in every window: its rows repeated (one pass; a broadcast assignment
        # copies four floats at a time).
        ca[:m_ais] = np.repeat(a_ais, len(grid), axis=0).reshape(m_ais, len(grid), 2, 2)
        cs = np.empty(n_con)
        safety = ais.safety_m(p.own_extent_m, p.margin_m, own_radius)
        cs[:m_ais] = safety if every else safety[keep]
        con_mmsi: list[int | None] = (ais.mmsi if every else ais.mmsi[keep]).tolist()
        col = {}
        for n, b in enumerate(fleet):
            c = col[b.boat_id] = m_ais + n
            cs[c] = fleet_cs[b.boat_id]
            con_mmsi.append(b.status.mmsi)
        # The common part of the safety distances: the smallest over every contact in reach (the boats left
        # out above included), so that it does not depend on which boats were left out.
        s_min = min(float(cs[:m_ais].min(initial=math.inf)), *fleet_cs.values()) if n_con else 0.0
        # Per-contact safety beyond the common one: widens that contact's position box (rounded up).
        extra = safety_extra(cs, s_min)
        cb[:m_ais] = window_starts(a_ais, b_ais, [g0 for g0, _ in grid], extra[:m_ais])
        # Window lengths rounded up (proofs.WindowedContacts).
        lengths = tuple(float(sub_up(g1, g0)) for g0, g1 in grid)
        proof = WindowedContacts(ca, cb, lengths, s_min, p.slices)
        pos = np.array([geo[b.boat_id].xy for b in fleet])
        fleet_col = np.array([col[f.boat_id] for f in fleet], dtype=np.intp)
        fixed = np.zeros(n_con, dtype=bool)
        for b in fleet:
            fixed[col[b.boat_id]] = self._fixed(b, t)
        g = _Group(t, grid, geo, line, line_win, proof, extra, col, con_mmsi, m_ais, pos, fleet_col, half, fixed)
        on_line = [b for b in fleet if self._plans_line(b, t)] if self.batch_boats else []
        if on_line:
            # The boats planning their lines, in one pass (the arithmetic of _set_plan for each).
            cols = [col[b.boat_id] for b in on_line]
            radius = np.array([prod_up(p.anchor_radius_m, geo[b.boat_id].k, SPHERE_SCALE_HI) for b in on_line])
            pa, pb = may_anchor(
                np.stack([line_win[b.boat_id][0] for b in on_line]),
                np.stack([line_win[b.boat_id][1] for b in on_line]),
                radius,
            )
            proof.set_plans(np.array(cols, dtype=np.intp), pa, grow(pb, extra[cols][:, None]))
        g.on_line = {b.boat_id for b in on_line}
        others = [b for b in fleet if b.boat_id not in g.on_line]
        evade_win = self._plan_windows(g, others) if self.batch_boats else {}
        for b in others:
            self._set_plan(g, b, evade_win.get(b.boat_id))
        return g

    def _reach_half(  # noqa: PLR0917 - per boat arrays of one bound
        self,
        t: float,
        fleet: Sequence[FleetBoat],
        dt_s: Array,
        v_max: Array,
        wind: Array,
        k: Array,
        eps: Array,
        cs: Sequence[float],
        grid: tuple[tuple[float, float], ...],
    ) -> Array:
        """Per fleet boat the half width of its reach square (:func:`reach_radius` from the engine's own age,
        top speed, wind, map bounds and rest at ``t`` (:func:`rest_bound_s`): every box built for it lies within
        ``xy +- R``) plus its safety distance ``cs`` (the fleet column's, each product rounded up), with a
        relative margin of 1e-9 and 1 m over the few ulp of the sums (tests/unit/test_traffic_near.py checks it
        against Fraction arithmetic)."""
        st = [b.status for b in fleet]
        r = reach_radius(
            self.params,
            dt_s,
            v_max,
            wind,
            np.array([s.cross_track_m for s in st], dtype=np.float64),
            np.array([b.mission.corridor_m if b.mission else 0.0 for b in fleet], dtype=np.float64),
            np.array(
                [
                    b.mission is not None and s.leg_index + 2 < len(b.mission.waypoints)
                    for b, s in zip(fleet, st, strict=True)
                ],
                dtype=bool,
            ),
            k,
            eps,
            window_max_s(grid),
            rest_s=rest_bound_s(self.params, t, [b.resume_t_s for b in fleet]),
        )
        out: Array = (r + np.asarray(cs, dtype=np.float64)) * (1.0 + 1e-9) + 1.0
        return out

    def _plan_windows(self, g: _Group, boats: Sequence[FleetBoat]) -> dict[str, tuple[Array, Array]]:
        """The windows :meth:`_plan` would compute for fleet boats that do not plan their line, for all of them
        at once: an anchored boat's (into ``g.anchored``, :func:`windows_many`) and an evading boat's course
        (returned, :func:`evade_windows_many`: the arithmetic of ``evade_trajs(...).windows``, so the same
        floats, tests/unit/test_line_batch.py)."""
        p = self.params
        t = g.t
        anchored: list[FleetBoat] = []
        evading: list[tuple[FleetBoat, float, float]] = []
        for b in boats:
            v = b.verdict if p.verdicts_obeyed else None
            if v is None:
                continue
            if v.action == "anchor" and (v.anchor_until or v.valid_until) > t:
                if b.boat_id not in g.anchored:
                    anchored.append(b)
            elif v.action == "evade" and v.evade_course_deg is not None and t <= v.valid_until:
                psi, wind = self._wind(b)
                # Unknown wind: no speed floor on the course (as _plan).
                evading.append((b, wind if psi is not None else 0.0, v.evade_course_deg))
        if anchored:
            wa, wb = windows_many([self._anchored_traj(g.geo[b.boat_id]) for b in anchored], g.grid)
            g.anchored.update((b.boat_id, (wa[n], wb[n])) for n, b in enumerate(anchored))
        if not evading:
            return {}
        ea, eb = evade_windows_many(
            [np.array([compass_deg_to_theta(c)]) for _, _, c in evading],
            [g.line[b.boat_id] for b, _, _ in evading],
            [g.geo[b.boat_id] for b, _, _ in evading],
            p,
            [w for _, w, _ in evading],
            g.grid,
        )
        return {b.boat_id: (ea[n], eb[n]) for n, (b, _, _) in enumerate(evading)}

    def _fixed(self, b: FleetBoat, t: float) -> bool:
        """Whether the boat's plan at ``t`` is to stay where it is (holding, done, or anchored by its verdict)."""
        v = b.verdict if self.params.verdicts_obeyed else None
        return b.status.mode in ("hold", "done") or (
            v is not None and v.action == "anchor" and (v.anchor_until or v.valid_until) > t
        )

    def _rest_left_s(self, b: FleetBoat, t: float) -> float | None:
        """``from_rest_s`` of :func:`common.traffic.reach.line_traj` for the boat's line at ``t``, or None for
        a boat under way on it (its status' SOG bounds its speed).

        ``rest_from_verdicts`` (docs/traffic.md §3.2): at rest (``reaction_s + turn_from_rest_s``) when its
        status says anchored or its latest verdict (any replica's) anchors it or sends it on an evasion; a boat
        told to follow its line again at ``resume_t_s`` (after one of those, or with no verdict before) is on
        it ``reaction_s + turn_from_rest_s`` later at the latest, so a status taken before then leaves the rest
        of that time (at least a hair: the status' age is added by line_traj); a status taken after it says
        what the boat sails. Off: :meth:`_at_rest` (also the paper's machine in ``anchor``, whatever the boat
        was told)."""
        p = self.params
        rest_s = p.reaction_s + p.turn_from_rest_s
        if not (p.rest_from_verdicts and p.verdicts_obeyed):
            return rest_s if self._at_rest(b, t) else None
        v = b.verdict
        st = b.status
        if st.mode == "anchor" or (
            v is not None and v.action in ("anchor", "evade") and (v.anchor_until or v.valid_until) > st.t
        ):
            return rest_s
        if v is not None and v.valid_until <= t:
            return rest_s  # its verdict ran out before now: its stale-verdict policy may have anchored it
        if b.resume_t_s is not None and st.t < b.resume_t_s + rest_s:
            return max(b.resume_t_s + rest_s - t, 1e-6)
        return None

    def _at_rest(self, b: FleetBoat, t: float) -> bool:
        """Whether the boat may be at rest at ``t``: its status says anchored, this engine anchored it, or its
        latest verdict (any replica's) anchors it. A boat under way is inside its resumed line too (that model
        allows every motion within reach until it is on its line), so erring this way is sound."""
        v = b.verdict if self.params.verdicts_obeyed else None
        return (
            b.status.mode == "anchor"
            or b.avoidance.mode == "anchor"
            or (v is not None and v.action == "anchor" and (v.anchor_until or v.valid_until) > b.status.t)
        )

    def _windows(self, trajs: Sequence[Traj], grid: Sequence[tuple[float, float]]) -> tuple[Array, Array]:
        if self.batch_boats:
            return windows_many(trajs, grid)
        wins = [tr.windows(grid) for tr in trajs]
        shape = (0, len(grid), 2, 2)
        if not wins:
            return np.zeros(shape), np.zeros(shape)
        return np.stack([w[0] for w in wins]), np.stack([w[1] for w in wins])

    def _anchor_win(self, g: _Group, b: FleetBoat) -> tuple[Array, Array]:
        return anchor_traj(g.line[b.boat_id], g.geo[b.boat_id], self.params, b.status.mode == "anchor").windows(g.grid)

    def _escape_win(self, batch: _Batch, r: int, v: SafetyVerdict) -> tuple[Array, Array] | None:
        """The windows of the verdict's evasion among the boat's escape candidates (:meth:`_batched`), when its
        course (as :meth:`_plan` reads it back from the verdict's compass degrees) is a candidate's, float for
        float: the same arithmetic as :meth:`_plan`'s evade_trajs (tests/unit/test_line_batch.py)."""
        if not self.batch_boats or v.action != "evade" or v.evade_course_deg is None or r not in batch.escape:
            return None
        courses, wa, wb, _ = batch.escape[r]
        course = compass_deg_to_theta(v.evade_course_deg)
        js = np.flatnonzero(courses == course)
        if js.size:
            return wa[js[0]], wb[js[0]]
        # Else the windows of the candidates' courses as read back, where they differ (_escape_readback).
        back = batch.escape_back.get(r)
        if back is None:
            return None
        js = np.flatnonzero(back[0] == course)
        return (back[1][js[0]], back[2][js[0]]) if js.size else None

    def _escape_readback(
        self, g: _Group, mine: Sequence[FleetBoat], escape: dict[int, tuple[Array, Array, Array, NDArray[np.bool_]]]
    ) -> dict[int, tuple[Array, Array, Array]]:
        """Per boat with escape candidates, the courses :meth:`_plan` reads back from a verdict's compass
        degrees (:func:`readback_courses`) that are not the candidate's float, with their windows
        (:func:`evade_windows_many`, evade_trajs' arithmetic, of the boat's line, geometry and wind), for
        every boat in one call: the evasion chosen is then planned without an evade_trajs of its own."""
        rows = [r for r in escape if escape[r][0].size]
        if not rows:
            return {}
        back = readback_courses(np.concatenate([escape[r][0] for r in rows]))
        kept, alt = [], []
        at = 0
        for r in rows:
            k = escape[r][0].size
            b = back[at : at + k]
            at += k
            b = b[b != escape[r][0]]
            if b.size:
                kept.append(r)
                alt.append(b)
        if not kept:
            return {}
        ids = [mine[r].boat_id for r in kept]
        wa, wb = evade_windows_many(
            alt,
            [g.line[i] for i in ids],
            [g.geo[i] for i in ids],
            self.params,
            [self._wind(mine[r])[1] for r in kept],
            g.grid,
        )
        out: dict[int, tuple[Array, Array, Array]] = {}
        at = 0
        for r, b in zip(kept, alt, strict=True):
            out[r] = (b, wa[at : at + b.size], wb[at : at + b.size])
            at += b.size
        return out

    def _set_plan(self, g: _Group, b: FleetBoat, evade_win: tuple[Array, Array] | None = None) -> bool:
        """Put the boat's plan (:meth:`_plan`) in its contact column; whether its boxes changed."""
        g.fixed[g.col[b.boat_id]] = self._fixed(b, g.t)
        geo = g.geo[b.boat_id]
        pa, pb = self._plan(
            b, g.line[b.boat_id], g.line_win[b.boat_id], geo, g.t, g.grid, g.anchored.get(b.boat_id), evade_win
        )
        c = g.col[b.boat_id]
        pb = grow(pb, float(g.extra[c]))
        same = np.array_equal(g.proof.a[c], pa) and np.array_equal(g.proof.b[c], pb)
        g.proof.set_plan(c, pa, pb)
        return not same

    def _batched(self, g: _Group, mine: Sequence[FleetBoat]) -> _Batch:
        """The proofs against the AIS contacts (their boxes do not change within the cycle), over every boat
        of the group at once: the line of every boat against every contact; the anchor of every boat that may
        anchor; the escape courses of those whose anchor is not proven by that alone. With ``batch_boats``
        off, the same proofs one boat at a time (the reference the batched cycle is tested against)."""
        p = self.params
        ids = [b.boat_id for b in mine]
        ais_cols = np.arange(g.m_ais, dtype=np.intp)
        per = [[r] for r in range(len(mine))] if not self.batch_boats else [list(range(len(mine)))]

        def stack(wins: Sequence[tuple[Array, Array]]) -> tuple[Array, Array]:
            return np.stack([w[0] for w in wins]), np.stack([w[1] for w in wins])

        ok_line = np.ones((len(mine), len(g.proof)), dtype=bool) if len(per) != 1 else np.zeros((0, 0), dtype=bool)
        for rows in per:
            line_a, line_b = stack([g.line_win[ids[r]] for r in rows])
            res = g.proof.matrix(line_a, line_b, None, [g.col[ids[r]] for r in rows])
            if len(per) != 1:
                ok_line[rows] = res
            else:  # every row in one call: its matrix as it is (no copy: 11 MB on the worst cycle)
                ok_line = res
        may = [r for r, b in enumerate(mine) if not ok_line[r].all() or b.avoidance.mode == "anchor"]
        if self.batch_boats and may:
            anchor_a, anchor_b, plan_a, plan_b = self._anchor_windows(g, mine, may)
            # Their plans as contacts once anchored (the later boats' rechecks), for every boat that may anchor.
            g.anchored.update((ids[r], (plan_a[n], plan_b[n])) for n, r in enumerate(may))
        else:
            anchor_trajs = [anchor_traj(g.line[ids[r]], g.geo[ids[r]], p, mine[r].status.mode == "anchor") for r in may]
            anchor_a, anchor_b = self._windows(anchor_trajs, g.grid)
        anchor_win = {r: (anchor_a[n], anchor_b[n]) for n, r in enumerate(may)}
        ok_anchor_ais: dict[int, NDArray[np.bool_]] = {}
        anchor_ais_all: dict[int, bool] = {}  # per row that may anchor: its anchor proven against every AIS contact
        anchor_ais_rows = np.ones((0, g.m_ais), dtype=bool)  # batched: those rows' verdicts, in the order of may
        for rows in [may] if self.batch_boats else [[r] for r in may]:
            if rows:
                res = anchor_ais_rows = g.proof.matrix(*stack([anchor_win[r] for r in rows]), ais_cols)
                ok_anchor_ais.update((r, res[n]) for n, r in enumerate(rows))
                anchor_ais_all.update(zip(rows, np.asarray(res.all(axis=1), dtype=bool).tolist(), strict=True))
        line_ais_all = np.asarray(ok_line[:, : g.m_ais].all(axis=1), dtype=bool)
        escape: dict[int, tuple[Array, Array, Array, NDArray[np.bool_]]] = {}
        if p.evade:
            # Those whose anchor is not proven, and (prefer_evasion_from_fleet) those whose line is blocked by
            # fleet boats only (_decide_boat tries the escapes before a proven anchor for them).
            only_fleet = (line_ais_all & ~ok_line.all(axis=1)).tolist()
            need = [
                r
                for r in may
                if not anchor_ais_all[r] or p.prefer_evasion or (p.prefer_evasion_from_fleet and only_fleet[r])
            ]
            if self.batch_boats:
                # Every boat's candidates at once (candidate_courses_many: the floats of candidate_courses).
                framed = [(r, f) for r in need if (f := self._escape_frame(mine[r])) is not None]
                got = candidate_courses_many(
                    np.array([f[0] for _, f in framed], dtype=np.float64),
                    np.array([f[1] for _, f in framed], dtype=np.float64),
                    p,
                )
                courses = dict.fromkeys(need, np.zeros(0)) | {r: c for (r, _), c in zip(framed, got, strict=True)}
            else:
                courses = {r: self._escape_courses(mine[r]) for r in need}
            need = [r for r in need if courses[r].size]
            if self.batch_boats:
                esc_a, esc_b = evade_windows_many(
                    [courses[r] for r in need],
                    [g.line[ids[r]] for r in need],
                    [g.geo[ids[r]] for r in need],
                    p,
                    [self._wind(mine[r])[1] for r in need],
                    g.grid,
                )
            else:
                trajs = {
                    r: evade_trajs(courses[r], g.line[ids[r]], g.geo[ids[r]], p, self._wind(mine[r])[1]) for r in need
                }
                esc_a, esc_b = self._windows([tr for r in need for tr in trajs[r]], g.grid)
            cands: dict[int, tuple[Array, Array, Array]] = {}
            at = 0
            for r in need:
                k = courses[r].size
                cands[r] = (courses[r], esc_a[at : at + k], esc_b[at : at + k])
                at += k
            for rows in [need] if self.batch_boats else [[r] for r in need]:
                if not rows:
                    continue
                if self.batch_boats:  # every candidate in the order of esc_a, esc_b: those arrays, not a copy
                    oa, ob = esc_a[:at], esc_b[:at]
                else:
                    oa = np.concatenate([cands[r][1] for r in rows])
                    ob = np.concatenate([cands[r][2] for r in rows])
                if self.batch_boats:
                    ok = g.proof.rows(oa, ob, ais_cols)
                else:
                    ok = np.asarray(g.proof.matrix(oa, ob, ais_cols).all(axis=1), dtype=bool)
                at = 0
                for r in rows:
                    k = cands[r][0].size
                    escape[r] = (*cands[r], np.asarray(ok[at : at + k], dtype=bool))
                    at += k
        # Per boat, the fleet columns whose reach squares are not apart from its own (_group).
        own_xy = np.array([g.geo[i].xy for i in ids], dtype=np.float64).reshape(len(ids), 2)
        own_half = g.half[np.array([g.col[i] for i in ids], dtype=np.intp) - g.m_ais]
        within = reach_squares_near(own_xy, own_half, g.pos, g.half)
        near_cols = {i: g.fleet_col[within[n]] for n, i in enumerate(ids)}
        # The anchors against every fleet boat's plan at the start: each boat in turn rechecks only the
        # columns of boats re-planned before it (_decide_boat).
        ok_anchor_fleet: dict[int, NDArray[np.bool_]] = {}
        for rows in [may] if self.batch_boats else []:
            if rows:
                res = g.proof.matrix(*stack([anchor_win[r] for r in rows]), g.fleet_col, [g.col[ids[r]] for r in rows])
                ok_anchor_fleet.update((r, res[n]) for n, r in enumerate(rows))
        changed = np.zeros(len(g.proof), dtype=bool)
        ahead = np.zeros_like(within) if self.batch_boats else np.zeros((0, 0), dtype=bool)
        escape_back = self._escape_readback(g, mine, escape) if self.batch_boats else {}
        batch = _Batch(
            ok_line,
            anchor_win,
            ok_anchor_ais,
            escape,
            near_cols,
            ok_anchor_fleet,
            changed,
            starts=tuple(float(g0) for g0, _ in g.grid),
            mmsi=self._nameable(g.con_mmsi, g.m_ais),
            boats=mine,
            within=within,
            ahead_known=ahead,
            ahead_line=ahead.copy(),
            ahead_anchor=ahead.copy(),
            escape_back=escape_back,
        )
        if self.batch_boats:
            n = len(mine)
            batch.line_ais_ok = line_ais_all
            batch.has_anchor = np.zeros(n, dtype=bool)
            batch.anchor_ais_ok = np.zeros(n, dtype=bool)
            batch.anchor_at = np.full(n, -1, dtype=np.intp)
            if may:
                batch.has_anchor[may] = True  # (ok_anchor_fleet holds exactly these)
                batch.anchor_ais_ok[may] = [anchor_ais_all[r] for r in may]
                batch.anchor_at[may] = np.arange(n, n + len(may), dtype=np.intp)
                batch.own_a = np.concatenate([line_a, anchor_a])
                batch.own_b = np.concatenate([line_b, anchor_b])
            else:
                batch.own_a, batch.own_b = line_a, line_b
            batch.named = batch.mmsi >= 0
            ais_mmsi = batch.mmsi[: g.m_ais]
            batch.line_ais_names = RowNames.of(ok_line[:, : g.m_ais], ais_mmsi)
            if may:
                batch.anchor_ais_names = RowNames.of(anchor_ais_rows, ais_mmsi)
                batch.anchor_row = {r: n for n, r in enumerate(may)}
        return batch

    #: Pairs per kernel call of :meth:`_recheck_ahead` (bounds its memory: 7 windows x 4 boxes a pair).
    AHEAD_BLOCK = 50_000

    def _recheck_ahead(self, g: _Group, batch: _Batch, r: int) -> None:
        """The rechecks of :meth:`_decide_boat` for boat ``r`` and every later one, against the plans of the
        boats re-planned since the last pass (``pending``; each boat of the group is decided once, so those
        plans stay for the rest of the group's cycle): the line, and the anchor where the batched anchor
        verdicts are used, of each later boat near such a boat, pair by pair in a few kernel calls
        (:meth:`WindowedContacts.pairs`, the arithmetic of :meth:`WindowedContacts.matrix`). A boat next to
        one decided just before it asks for a pass; the boats after it mostly find theirs done. Only the pairs
        :meth:`_decide_boat` reads are proven (:meth:`_needs`); every near pair is marked as done."""
        # (Sorted and unique as np.unique gives, without it: its first call imports numpy.ma, ~20 ms.)
        cols = np.array(sorted(set(batch.pending)), dtype=np.intp)
        batch.pending.clear()
        if cols.size == 0:
            return
        fidx = cols - g.m_ais
        rows, which = np.nonzero(batch.within[r:, fidx])
        if rows.size == 0:
            return
        rows += r
        pc_all = cols[which]
        f = fidx[which]
        need_line, need_anchor = self._needs(batch, rows, pc_all)
        po = np.concatenate([rows[need_line], batch.anchor_at[rows[need_anchor]]])
        pc = np.concatenate([pc_all[need_line], pc_all[need_anchor]])
        ok = np.empty(po.size, dtype=bool)
        for s0 in range(0, po.size, self.AHEAD_BLOCK):
            sl = slice(s0, s0 + self.AHEAD_BLOCK)
            ok[sl] = g.proof.pairs(batch.own_a[po[sl]], batch.own_b[po[sl]], g.proof.a[pc[sl]], g.proof.b[pc[sl]])
        n_line = int(np.count_nonzero(need_line))
        batch.ahead_known[rows, f] = True
        batch.ahead_line[rows[need_line], f[need_line]] = ok[:n_line]
        batch.ahead_anchor[rows[need_anchor], f[need_anchor]] = ok[n_line:]

    @staticmethod
    def _needs(
        batch: _Batch, rows: NDArray[np.intp], cols: NDArray[np.intp]
    ) -> tuple[NDArray[np.bool_], NDArray[np.bool_]]:
        """Per (row, re-planned fleet column) pair, whether :meth:`_decide_boat` reads the verdict of the row's
        line, of its anchor, against that column. A line (an anchor) already unproven against an AIS contact
        stays unproven whatever the fleet boats do, so only a column with an MMSI to name (a threat) needs its
        verdict; the fallback asks for the others it measures against (:meth:`_nominal_fleet`). ``rows``
        broadcasts against ``cols``."""
        named = batch.named[cols]
        line = batch.line_ais_ok[rows] | named
        anchor = batch.has_anchor[rows] & (batch.anchor_ais_ok[rows] | named)
        return np.asarray(line, dtype=bool), np.asarray(anchor, dtype=bool)

    def _decide_boat(self, g: _Group, batch: _Batch, r: int, b: FleetBoat) -> SafetyVerdict:
        """One boat's verdict: its line rechecked against the fleet boats re-planned earlier in the cycle, the
        paper's machine, then (:func:`common.traffic.decide.decide`) the anchor and the escapes against the
        fleet boats near it."""
        p = self.params
        t = g.t
        near = batch.near_cols[b.boat_id]
        own_col = [g.col[b.boat_id]]
        win = batch.anchor_win.get(r)
        ok_fleet = batch.ok_anchor_fleet[r][near - g.m_ais] if win is not None and self.batch_boats else None
        # Fleet boats re-planned earlier in this cycle: the line (and the anchor, should the machine ask for
        # it) is proven against their new plans, in one call; the other columns keep the batched verdicts.
        recheck = near[batch.changed[near]]
        unknown = _NO_COLS  # fleet columns whose line verdict is not asked (left False: see _needs)
        if recheck.size and self.batch_boats:
            # Proven ahead, for this boat and the later ones, against every plan re-planned since the last pass.
            f = recheck - g.m_ais
            need_line, need_anchor = self._needs(batch, np.array([r], dtype=np.intp), recheck)
            need = need_line | need_anchor if ok_fleet is not None else need_line
            if not batch.ahead_known[r, f[need]].all():
                self._recheck_ahead(g, batch, r)
            batch.ok_line[r, recheck] = batch.ahead_line[r, f] & need_line
            unknown = recheck[~need_line]
            if ok_fleet is not None:
                ok_fleet[batch.changed[near]] = batch.ahead_anchor[r, f] & need_anchor
        elif recheck.size:
            oa, ob = g.line_win[b.boat_id]
            res = g.proof.matrix(oa[None], ob[None], recheck, own_col)
            batch.ok_line[r, recheck] = res[0]
        line_ok = batch.ok_line[r]
        m_ais = g.m_ais
        if self.batch_boats:  # the AIS columns are settled in _batched (and no AIS column is fixed)
            ais_ok = bool(batch.line_ais_ok[r])
            line_all = ais_ok and bool(line_ok[m_ais:].all())
            fleet_fixed = ais_ok and bool((line_ok[m_ais:] | g.fixed[m_ais:]).all())
        else:
            ais_ok = bool(line_ok[:m_ais].all())
            line_all = bool(line_ok.all())
            fleet_fixed = bool((line_ok | g.fixed).all())
        was_anchored = b.avoidance.mode == "anchor"
        b.avoidance, paper_action, until = step(b.avoidance, t, line_all, p.avoidance)

        def anchor_proof() -> tuple[bool, list[int]]:
            if win is None:  # not foreseen (cannot happen: the machine anchors only then)
                w = self._anchor_win(g, b)
                ok_ais = g.proof.matrix(w[0][None], w[1][None], np.arange(g.m_ais, dtype=np.intp))[0]
                ok_near = g.proof.matrix(w[0][None], w[1][None], near, own_col)[0]
                proven = bool(ok_ais.all() and ok_near.all())
            elif ok_fleet is None:  # the reference: against the fleet's current plans, one boat at a time
                ok_ais = batch.ok_anchor_ais[r]
                ok_near = g.proof.matrix(win[0][None], win[1][None], near, own_col)[0]
                proven = bool(ok_ais.all() and ok_near.all())
            else:
                ok_ais, ok_near = batch.ok_anchor_ais[r], ok_fleet
                proven = bool(batch.anchor_ais_ok[r] and ok_near.all())
            if proven:
                return True, []
            at = batch.anchor_row.get(r) if ok_fleet is not None else None
            ais_names = None if at is None or batch.anchor_ais_names is None else batch.anchor_ais_names.row(at)
            bad = set(self._names(~ok_ais, batch.mmsi[: g.m_ais]) if ais_names is None else ais_names)
            bad.update(self._names(~ok_near, batch.mmsi[near]))
            return False, sorted(bad)

        def escape_course() -> float | None:
            if r not in batch.escape:
                return None
            courses, wa, wb, ok_esc = batch.escape[r]
            js = np.flatnonzero(ok_esc)  # nearest to the line's course first
            if js.size == 0:
                return None
            # Every candidate proven against the AIS contacts, against the fleet boats near, in one call.
            ok = g.proof.matrix(wa[js], wb[js], near, own_col * int(js.size)).all(axis=1)
            first = np.flatnonzero(ok)
            return float(courses[int(js[first[0]])]) if first.size else None

        def fallback() -> tuple[Action, float | None]:
            return self._nominal_choice(g, batch, r, b, unknown)

        # An evasion preferred to a proven anchor for at most prefer_evasion_max_s: a line that stays blocked
        # (a slow vessel ahead on it, a fleet boat) would otherwise send the boat away for good.
        long_evading = b.evading_since_t is not None and t - b.evading_since_t > p.prefer_evasion_max_s
        # Not for a boat that is anchored already: it waits for its line (anchor_s as a maximum) rather than
        # leave the anchor for a course (and the paper's machine keeps its anchor time).
        # (Not its status' mode: a boat without a verdict yet is anchored by its stale-verdict policy.)
        v_prev = b.verdict
        anchored_now = (was_anchored and b.evading_since_t is None) or (
            v_prev is not None and v_prev.action == "anchor" and (v_prev.anchor_until or v_prev.valid_until) > t
        )
        # Blocked only by fleet boats that stay where they are (anchored, holding; after the rechecks): an
        # evasion rather than waiting for each other. A boat under way moves off the line by itself.
        only_fleet = p.prefer_evasion_from_fleet and not line_all and fleet_fixed
        # fleet_roles (decide.fleet_roles): a stand-on boat blocked only by boats giving way to it waits; a boat
        # blocked by one it gives way to that stays where it is keeps out of its way, anchored or not (else two
        # boats anchored on each other's line wait for each other for ever).
        stands_on, gives_way = self._stands_on(g, b, line_ok, line_all, ais_ok) if p.fleet_roles else (False, False)
        if self.batch_boats:  # the AIS columns' names from _batched, the fleet columns' as they are now
            line_names = batch.line_ais_names.row(r) if batch.line_ais_names is not None else []
            fleet_names = self._names(~line_ok[m_ais:], batch.mmsi[m_ais:])
            line_threats = sorted({*line_names, *fleet_names}) if fleet_names else line_names
        else:
            line_threats = self._names(~line_ok, batch.mmsi)
        d = decide(
            paper_action,
            until,
            line_threats,
            anchor_proof,
            escape_course,
            prefer_escape=p.evade
            and not stands_on
            and (
                only_fleet
                or (gives_way and not long_evading)
                or (p.prefer_evasion and not long_evading and not anchored_now)
            ),
            fallback=fallback if p.nominal_fallback else None,
        )
        verdict = SafetyVerdict(
            boat_id=b.boat_id,
            t=t,
            horizon_s=p.horizon_s,
            # Before every contact was heard, "proven against the contacts known" is no proof.
            proven_safe=d.proven_safe and self.heard(t),
            action=d.action,
            anchor_until=d.anchor_until,
            evade_course_deg=d.evade_course_deg,
            threats=d.threats[:MAX_THREATS],
            valid_until=t + p.valid_s,
        )
        b.resume_t_s = resume_time(b.resume_t_s, v_prev, b.status.mode, verdict)
        return verdict

    def _stands_on(
        self, g: _Group, b: FleetBoat, line_ok: NDArray[np.bool_], line_all: bool, ais_ok: bool
    ) -> tuple[bool, bool]:
        """:func:`common.traffic.decide.fleet_roles` for ``b``: records the new give-way boats, and forgets the
        boats ``b`` gave way to once its line is proven again; whether ``b`` stands on (waits), and whether it
        gives way to one of the boats blocking its line that stays where it is (it keeps out of the way).
        ``line_all``: the line proven against every contact; ``ais_ok``: against the AIS contacts."""
        if line_all:
            b.gives_way_to.clear()
            return False, False
        if not ais_ok:
            # A ship blocks the line: no pair between fleet boats clears it (and the line's fleet verdicts are
            # then not all asked: _needs).
            return False, False
        if not g.ids:
            g.ids = {c: i for i, c in g.col.items()}
        cols = np.flatnonzero(~line_ok[g.m_ais :]) + g.m_ais
        blockers = {g.ids[int(c)] for c in cols}
        stands_on, new = fleet_roles(
            b.boat_id, blockers, {i: self.boats[i].gives_way_to for i in blockers | {b.boat_id}}
        )
        for i in new:
            self.boats[i].gives_way_to.add(b.boat_id)
        # Waiting is for a boat that moves out of the way: blocked by boats that stay where they are (anchored,
        # holding), the stand-on boat decides as any other (else two anchored boats would wait for each other).
        # And a boat blocked by one it gives way to that stays where it is keeps out of its way (that boat then
        # decides as any other, and an anchored boat waits for its line: so would both, for ever).
        yields_to_fixed = any(g.ids[int(c)] in b.gives_way_to and g.fixed[c] for c in cols)
        return stands_on and not bool(g.fixed[cols].all()), yields_to_fixed

    def _nominal_choice(
        self, g: _Group, batch: _Batch, r: int, b: FleetBoat, unknown: NDArray[np.intp] = _NO_COLS
    ) -> tuple[Action, float | None]:
        """Nothing proven: the first candidate (the line, the anchor, then the escape courses nearest to the
        line's) whose nominal clearance (:func:`nominal_clearance` against the contacts not proven for the line
        and the AIS contacts not proven for the anchor) is at least ``nominal_clear_m``, else the one with the
        largest; the action and, for an escape, its course (paper frame). "Enough" rather than "most": the
        course with the most clearance runs away from the line for as long as nothing is proven (measured:
        700 m off the line in 4 minutes for a ship passing 200 m off). ``unknown``: fleet columns whose line
        verdict was not asked (:meth:`_needs`), proven here if they may matter (:meth:`_nominal_fleet`)."""
        # Against the threats only (the contacts not proven for the line, the AIS contacts not proven for the
        # anchor): a contact proven clear of where we are and of where our line goes matters little for the
        # choice, and every contact of a crowded cycle costs (10,000 x 25 candidates x 7 windows: 30 ms a boat).
        if not self.batch_boats:
            cands_a, cands_b = self._candidates(g, batch, r, b)
            courses = self._courses(batch, r)
            cols = self._unproven_cols(g, batch, r, b)
            if cols.size == 0:
                return "anchor", None
            oa, ob = np.concatenate(cands_a), np.concatenate(cands_b)
            clear = nominal_clearance(oa, ob, g.proof.a[cols], g.proof.b[cols], g.proof.lengths, self._slack(g))
            return courses[nominal_pick(clear, self.params.nominal_clear_m)]
        # The AIS part (fixed within the cycle) batched over the boats likely to fall back; the fleet part
        # (columns re-planned in the cycle) here. A minimum of minima: the same floats (below nominal_clear_m:
        # nominal_clearance_upto). The columns of _unproven_cols in two parts: the AIS ones as _nominal_ais
        # kept them (settled in _batched), the fleet ones from the fleet's verdicts (a tenth of the row).
        courses = self._courses(batch, r)
        ais_cols = batch.nominal_cols.get(r)
        if ais_cols is None:
            ais_cols = self._unproven_ais_cols(g, batch, r, b)
        fleet = self._unproven_fleet_cols(g, batch, r, b)
        if ais_cols.size == 0 and fleet.size == 0:
            return "anchor", None
        if r not in batch.nominal_ais:
            self._nominal_ais(g, batch, r)
        clear = batch.nominal_ais[r]
        if fleet.size:
            return courses[self._nominal_fleet(g, batch, r, b, fleet, unknown, clear)]
        return courses[nominal_pick(clear, self.params.nominal_clear_m)]

    def _nominal_fleet(  # noqa: PLR0917
        self,
        g: _Group,
        batch: _Batch,
        r: int,
        b: FleetBoat,
        fleet: NDArray[np.intp],
        unknown: NDArray[np.intp],
        clear: Array,
    ) -> int:
        """:meth:`_nominal_choice`'s choice (an index of :meth:`_candidates`) from the clearances ``clear``
        against the AIS contacts and the fleet columns ``fleet``: those not proven for the line, and those of
        ``unknown`` (a subset, not asked), proven here for the line, as :meth:`_recheck_ahead` would have,
        when they may change the choice.

        In turn, while the choice is settled: the candidate chosen against the AIS contacts alone, against
        every column (it stands whichever count: :func:`same_choice`); the candidates with enough against the
        AIS contacts, in order (the first that keeps enough against the columns that count); every candidate
        (the largest clearance, each exact: a column counts if it lowers one)."""
        enough = self.params.nominal_clear_m
        mid_a, mid_b = batch.nominal_own[r][:2]
        k, n = mid_a.shape[0], fleet.size
        f_mid_a, f_mid_b = self._fleet_mid(g, batch)
        f_mid_a, f_mid_b = f_mid_a[fleet - g.m_ais], f_mid_b[fleet - g.m_ais]
        lengths = g.proof.lengths
        slack = nominal_slack(batch.starts, self.params.nominal_slack_s)  # (batch.starts: _slack's tuple)
        pick = nominal_pick(clear, enough)
        d_pick = nominal_one_clearance(mid_a[pick], mid_b[pick], f_mid_a, f_mid_b, lengths, slack, enough)
        if same_choice(clear, min(float(clear[pick]), float(d_pick.min())), enough):
            return pick
        # Per column: 0 not asked, 1 counts (not proven for the line), 2 proven for the line.
        state = np.ones(n, dtype=np.int8)
        state[np.searchsorted(fleet, unknown)] = 0

        def ask(todo: NDArray[np.intp]) -> None:
            la, lb = g.line_win[b.boat_id]
            asked = fleet[todo]
            ok = g.proof.pairs(
                np.repeat(la[None], todo.size, axis=0),
                np.repeat(lb[None], todo.size, axis=0),
                g.proof.a[asked],
                g.proof.b[asked],
            )
            batch.ok_line[r, asked] = ok
            state[todo] = np.where(ok, 2, 1)

        # Each candidate's row against the columns computed once: the pick's is d_pick, and the candidates with
        # enough measured first are not measured again when nothing keeps enough (a row is the same floats
        # whichever rows are computed with it, and one trajectory broadcast is a row's floats:
        # tests/unit/test_traffic_slack.py).
        known = np.zeros(k, dtype=bool)
        known[pick] = True
        d_rows = np.empty((k, n))
        d_rows[pick] = d_pick

        def rows(ks: NDArray[np.intp]) -> Array:
            new = ks[~known[ks]]
            if new.size:
                d_rows[new] = nominal_rows_clearance(mid_a, mid_b, f_mid_a, f_mid_b, lengths, new, slack, enough)
                known[new] = True
            out: Array = d_rows[ks]
            return out

        if clear[pick] >= enough:
            ks = np.flatnonzero(clear >= enough)  # (the others are below it whatever counts)
            low = rows(ks) < enough
            todo = np.flatnonzero((state == 0) & low.any(axis=0))
            if todo.size:
                ask(todo)
            kept = np.flatnonzero(~(low & (state == 1)).any(axis=1))
            if kept.size:
                return int(ks[kept[0]])
        # Nothing has enough: the largest clearance, exact.
        d = rows(np.arange(k, dtype=np.intp))
        vals = np.minimum(clear, np.where(state == 1, d, np.inf).min(axis=1, initial=np.inf))
        todo = np.flatnonzero((state == 0) & (d < np.minimum(vals, enough)[:, None]).any(axis=0))
        if todo.size:
            pick = nominal_pick(vals, enough)
            if same_choice(vals, min(float(vals[pick]), float(d[pick, todo].min())), enough):
                return pick
            ask(todo)
            vals = np.minimum(vals, np.where(state == 1, d, np.inf).min(axis=1, initial=np.inf))
        return nominal_pick(vals, enough)

    def _slack(self, g: _Group) -> NominalSlack | None:
        """The fallback's time slack for the group's windows (:class:`NominalSlack`), None without one."""
        return nominal_slack(tuple(float(g0) for g0, _ in g.grid), self.params.nominal_slack_s)

    @staticmethod
    def _fleet_mid(g: _Group, batch: _Batch) -> tuple[Array, Array]:
        """Every fleet column's box midpoints (a, b) against its current plan: the mean of each box computed once
        per plan rather than per boat falling back (the same floats: a mean over the last axis is per element)."""
        if batch.nominal_fleet_mid is None:
            batch.nominal_fleet_stale.clear()
            batch.nominal_fleet_mid = (box_mid(g.proof.a[g.m_ais :]), box_mid(g.proof.b[g.m_ais :]))
        elif len(batch.nominal_fleet_stale) == 1:  # (the common case: one boat re-planned since the last read)
            col = batch.nominal_fleet_stale.pop()
            batch.nominal_fleet_mid[0][col - g.m_ais] = box_mid(g.proof.a[col])
            batch.nominal_fleet_mid[1][col - g.m_ais] = box_mid(g.proof.b[col])
        elif batch.nominal_fleet_stale:
            cols = np.array(sorted(batch.nominal_fleet_stale), dtype=np.intp)
            batch.nominal_fleet_stale.clear()
            batch.nominal_fleet_mid[0][cols - g.m_ais] = box_mid(g.proof.a[cols])
            batch.nominal_fleet_mid[1][cols - g.m_ais] = box_mid(g.proof.b[cols])
        return batch.nominal_fleet_mid

    def _candidates(self, g: _Group, batch: _Batch, r: int, b: FleetBoat) -> tuple[list[Array], list[Array]]:
        """The fallback's candidates (:meth:`_nominal_choice`): windows a, b (each (K_i, W, 2, 2)), in the order
        of their actions (:meth:`_courses`)."""
        win = batch.anchor_win.get(r)
        if win is None:
            win = self._anchor_win(g, b)
        line_a, line_b = g.line_win[b.boat_id]
        shift = self._nominal_shift(g, b)
        cands_a, cands_b = [line_a[None], win[0][None]], [line_b[None], win[1][None] + shift]
        if r in batch.escape:
            _, wa, wb, _ = batch.escape[r]
            cands_a.append(wa)
            cands_b.append(wb + shift)
        return cands_a, cands_b

    @staticmethod
    def _courses(batch: _Batch, r: int) -> list[tuple[Action, float | None]]:
        """The actions of :meth:`_candidates`, in order: the line, the anchor, the escape courses."""
        courses: list[tuple[Action, float | None]] = [("normal", None), ("anchor", None)]
        if r in batch.escape:
            courses += [("evade", c) for c in batch.escape[r][0].tolist()]  # (Python floats: float(c)'s)
        return courses

    def _nominal_shift(self, g: _Group, b: FleetBoat) -> Array:
        """(2, 1): what moves the anchor's and the escape courses' boxes so that their midpoints start where the
        boat nominally is when it acts (``EngineParams.nominal_start_from_status``): its status position
        dead-reckoned at its status' SOG and COG (none if anchored) over the status age and ``reaction_s``.
        Their boxes start from the line's start box, sound but not centred on the boat: for a boat off its
        line it is the meet of everything within reach with the line's corridor model, so its midpoint lies
        towards the line (measured: 86 m towards a vessel's track for a boat anchored 126 m from it,
        docs/decisions.md §1.3). Zero when off or not finite."""
        p = self.params
        if not p.nominal_start_from_status:
            return np.zeros((2, 1))
        geo, st = g.geo[b.boat_id], b.status
        speed = 0.0 if st.mode == "anchor" else st.sog_mps
        theta = compass_deg_to_theta(st.cog_deg)
        lead = speed * (geo.dt_s + p.reaction_s)
        at = geo.xy + lead * np.array([math.cos(theta), math.sin(theta)])
        shift = at - box_mid(g.line[b.boat_id].start)
        if not np.isfinite(shift).all():
            return np.zeros((2, 1))
        out: Array = shift[:, None]
        return out

    @staticmethod
    def _unproven_cols(g: _Group, batch: _Batch, r: int, b: FleetBoat) -> NDArray[np.intp]:
        """The contacts not proven for the line, and the AIS contacts not proven for the anchor (own column
        out): those :meth:`_nominal_choice` measures against."""
        unproven = ~batch.ok_line[r]
        if r in batch.ok_anchor_ais:
            unproven[: g.m_ais] |= ~batch.ok_anchor_ais[r]
        unproven[g.col[b.boat_id]] = False
        return np.flatnonzero(unproven).astype(np.intp)

    @staticmethod
    def _unproven_ais_cols(g: _Group, batch: _Batch, r: int, b: FleetBoat) -> NDArray[np.intp]:
        """The AIS columns of :meth:`_unproven_cols` (those below ``g.m_ais``), without the fleet's."""
        anchor = batch.ok_anchor_ais.get(r)
        line = batch.ok_line[r, : g.m_ais]
        unproven = ~line if anchor is None else ~(line & anchor)  # (not line or not anchor)
        own = g.col[b.boat_id]
        if own < g.m_ais:
            unproven[own] = False
        return np.flatnonzero(unproven).astype(np.intp, copy=False)

    @staticmethod
    def _unproven_fleet_cols(g: _Group, batch: _Batch, r: int, b: FleetBoat) -> NDArray[np.intp]:
        """The fleet columns of :meth:`_unproven_cols` (those from ``g.m_ais``), without the AIS ones."""
        unproven = ~batch.ok_line[r, g.m_ais :]
        own = g.col[b.boat_id]
        if own >= g.m_ais:
            unproven[own - g.m_ais] = False
        out: NDArray[np.intp] = np.flatnonzero(unproven)
        out += g.m_ais
        return out

    #: Pair-windows per :meth:`_nominal_ais` block (bounds its memory: the pre-filter's arrays are per pair,
    #: :func:`nominal_clearance_pairs`' per pair-window it keeps, about a tenth).
    NOMINAL_BLOCK = 1_000_000

    def _nominal_ais(self, g: _Group, batch: _Batch, r: int) -> None:
        """:meth:`_nominal_choice`'s clearances against the AIS contacts, for boat ``r`` and every later boat
        of the group that nothing proves against the AIS contacts alone (line, anchor and every escape course
        unproven: it falls back if it anchors), in a few array calls (:func:`nominal_clearance_upto`). Their
        AIS columns are settled in :meth:`_batched` (the sequential part rechecks fleet columns only). Keeps
        each boat's candidate midpoints and chords for the fleet part."""
        # (Line and anchor unproven against the AIS contacts: _batched's per-row flags, the rows' .all() there;
        # their AIS columns are not rechecked.)
        later = batch.has_anchor[r + 1 :] & ~batch.anchor_ais_ok[r + 1 :] & ~batch.line_ais_ok[r + 1 :]
        rows = [r] + [
            q
            for q in (np.flatnonzero(later) + (r + 1)).tolist()
            if q not in batch.nominal_ais and (q not in batch.escape or not batch.escape[q][3].any())
        ]
        enough = self.params.nominal_clear_m
        slack = nominal_slack(batch.starts, self.params.nominal_slack_s)  # (batch.starts: _slack's tuple)
        if batch.nominal_con is None:  # (the AIS columns' boxes are fixed within the cycle)
            batch.nominal_con = NominalContacts(
                g.proof.a[: g.m_ais], g.proof.b[: g.m_ais], batch.starts, g.proof.lengths, slack
            )
        con = batch.nominal_con
        n_win = len(g.proof.lengths)
        block: list[tuple[int, Array, Array, NDArray[np.intp]]] = []
        size = 0

        def flush() -> None:
            nonlocal size
            if not block:
                return
            mid_a = box_mid(np.concatenate([x[1] for x in block]))
            mid_b = box_mid(np.concatenate([x[2] for x in block]))
            own = nominal_chords(mid_a, mid_b, batch.starts, g.proof.lengths)
            counts = [x[1].shape[0] for x in block]
            at = sum(counts)
            # Each candidate against its boat's columns, candidates in order: k_of ascending, c_of its columns.
            per_k = np.repeat(np.array([x[3].size for x in block], dtype=np.intp), counts)
            k_of = np.repeat(np.arange(at, dtype=np.intp), per_k)
            c_of = np.concatenate([x[3] for x, k in zip(block, counts, strict=True) for _ in range(k)])
            con.fill(c_of)
            clear = nominal_clearance_upto(
                mid_a,
                mid_b,
                con.mid_a,
                con.mid_b,
                g.proof.lengths,
                k_of,
                c_of.astype(np.intp, copy=False),
                at,
                enough,
                own,
                con.chords,
                slack,
            )
            at = 0
            for (q, _, _, _), k in zip(block, counts, strict=True):
                sl = slice(at, at + k)
                batch.nominal_ais[q] = clear[sl]
                chords = NominalChords(own.x0[sl], own.y0[sl], own.vx[sl], own.vy[sl], own.dev[sl], own.span_s)
                batch.nominal_own[q] = (mid_a[sl], mid_b[sl], chords)
                at += k
            block.clear()
            size = 0

        for q in rows:
            b = batch.boats[q]
            ca, cb = self._candidates(g, batch, q, b)
            cols = batch.nominal_cols[q] = self._unproven_ais_cols(g, batch, q, b)
            oa, ob = np.concatenate(ca), np.concatenate(cb)
            block.append((q, oa, ob, cols))
            size += oa.shape[0] * cols.size * n_win
            if size >= self.NOMINAL_BLOCK:
                flush()
        flush()

    # -- helpers ----------------------------------------------------------------------------------------
    def _forget(self, t: float) -> None:
        p = self.params
        gone = [k for k, b in self.boats.items() if t - b.status.t > p.drop_after_s]
        for boat_id in gone:
            del self.boats[boat_id]
        if gone:  # its give-way / stand-on pairs go with it (a boat of that id later is a new one)
            for b in self.boats.values():
                b.gives_way_to.difference_update(gone)
        self.table.prune(t, p.box_params.drop_after_s)

    def frame_for(self, fleet: Sequence[FleetBoat]) -> LocalFrame:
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
                p.boat_speed_per_wind * p.rated_wind_mps + p.boat_speed_abs_mps,
                p.rated_wind_mps,
            )
        for boat_id in sorted((self._without_wind - now) & {b.boat_id for b in mine}):
            log.info("boat %s: wind known again", boat_id)
        self._without_wind = (self._without_wind - {b.boat_id for b in mine}) | now
        return tuple(sorted(now))

    def geometries(self, boats: Sequence[FleetBoat], frame: LocalFrame, t: float) -> list[Geometry]:
        """:meth:`geometry` of many boats: the positions and the map's bounds in one array call each (the
        same arithmetic per boat, so the same floats: tests/unit/test_line_batch.py)."""
        return self._geometries(self._reach_of(boats, frame, t))

    def _reach_of(self, boats: Sequence[FleetBoat], frame: LocalFrame, t: float) -> _Reach:
        """The first half of :meth:`geometries`: what bounds how far each boat gets (a group's set-up needs
        it for every boat in reach, the rest only for the boats it keeps)."""
        p = self.params
        n = len(boats)
        if n:
            xy = frame.project_deg(
                np.array([b.status.lat_deg for b in boats]), np.array([b.status.lon_deg for b in boats])
            ).reshape(n, 2)
        else:
            xy = np.zeros((0, 2))
        if self._speeds_t != t or self._speeds_params is not p:  # params may be replaced between cycles
            self._speeds_t, self._speeds_params, self._speeds = t, p, {}
        rows = []
        for b in boats:
            st = b.status
            # Frame-independent, so computed once a cycle (keyed on the inputs: a status or wind replaced at
            # the same cycle time is computed again).
            key = (b.wind_psi_rad, b.wind_speed_mps, b.wind_t_s)
            hit = self._speeds.get(b.boat_id)
            if hit is None or hit[0] is not st or hit[1] != key:
                psi, wind = self._wind(b)
                v_max = max(
                    sum_up(prod_up(p.boat_speed_per_wind, wind), p.boat_speed_abs_mps),
                    sum_up(prod_up(st.sog_mps, sum_up(1.0, p.speed_rel)), p.speed_abs_mps),
                )
                hit = self._speeds[b.boat_id] = (st, key, (psi, wind, v_max, *elapsed(t, st.t)))
            rows.append(hit[2])
        # hypot(x, y) + v_max (dt + horizon) 1.01 + 100 per boat (math.hypot, then the same float operations in
        # the same order as arrays).
        hyp = np.array([math.hypot(x, y) for x, y in xy.tolist()], dtype=np.float64)
        v_dt = np.array([(v[2], v[4]) for v in rows], dtype=np.float64).reshape(n, 2)
        radius = hyp + v_dt[:, 0] * (v_dt[:, 1] + p.horizon_s) * 1.01 + 100.0
        ks = frame.length_scale(radius).tolist()
        epss = frame.velocity_distortion(radius).tolist()
        for n, (k, eps) in enumerate(zip(ks, epss, strict=True)):
            if not (math.isfinite(k) and math.isfinite(eps)):
                ks[n], epss[n] = 2.0, 1.0  # beyond any bound: the whole disc (sound, useless)
        return _Reach(boats, xy, rows, ks, epss)

    def _geometries(self, r: _Reach, keep: Sequence[int] | None = None) -> list[Geometry]:
        """The second half of :meth:`geometries`, for the boats ``keep`` (indices into ``r``; all if None)."""
        p = self.params
        heading_h = math.radians(p.heading_allowance_deg)
        out = []
        for n in range(len(r.boats)) if keep is None else keep:
            psi, wind, v_max, dt_lo, dt = r.rows[n]
            k, eps = r.k[n], r.eps[n]
            out.append(
                Geometry(
                    xy=r.xy[n],
                    dt_s=dt,
                    dt_lo_s=dt_lo,
                    k=k,
                    eps=eps,
                    psi=psi,
                    v_max=v_max,
                    heading_h=heading_h,
                    drift_mps=p.drift_per_wind * wind,
                    sog_mps=r.boats[n].status.sog_mps,
                    wind_mps=None if psi is None else wind,
                )
            )
        return out

    def geometry(self, boat: FleetBoat, frame: LocalFrame, t: float) -> Geometry:
        p = self.params
        st = boat.status
        xy = frame.project_deg(st.lat_deg, st.lon_deg)
        psi, wind = self._wind(boat)
        v_max = max(
            sum_up(prod_up(p.boat_speed_per_wind, wind), p.boat_speed_abs_mps),
            sum_up(prod_up(st.sog_mps, sum_up(1.0, p.speed_rel)), p.speed_abs_mps),
        )
        dt_lo, dt = elapsed(t, st.t)
        radius = float(math.hypot(xy[0], xy[1])) + v_max * (dt + p.horizon_s) * 1.01 + 100.0
        k = float(frame.length_scale(radius))
        eps = float(frame.velocity_distortion(radius))
        if not (math.isfinite(k) and math.isfinite(eps)):
            k, eps = 2.0, 1.0  # beyond any bound: the whole disc (sound, useless)
        return Geometry(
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
            wind_mps=None if psi is None else wind,
        )

    def _own_radius(self, geo: dict[str, Geometry]) -> float:
        h = self.params.horizon_s
        return max((float(math.hypot(*g.xy)) + g.v_max * (g.dt_s + h) for g in geo.values()), default=0.0)

    def _plan(  # noqa: PLR0917
        self,
        boat: FleetBoat,
        line: Traj,
        line_win: tuple[Array, Array],
        g: Geometry,
        t: float,
        grid: Sequence[tuple[float, float]],
        anchored: tuple[Array, Array] | None = None,
        evade_win: tuple[Array, Array] | None = None,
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
        radius = prod_up(p.anchor_radius_m, g.k, SPHERE_SCALE_HI)
        v = boat.verdict if p.verdicts_obeyed else None
        if self._plans_line(boat, t):
            return may_anchor(*line_win, radius)
        assert v is not None  # (a boat without an obeyed verdict plans its line)
        if v.action == "anchor" and (v.anchor_until or v.valid_until) > t:
            return anchored if anchored is not None else self._anchored_traj(g).windows(grid)
        if v.action == "evade" and v.evade_course_deg is not None and t <= v.valid_until:
            psi, wind = self._wind(boat)
            # Unknown wind: no speed floor on the course (rated_wind_mps bounds the speed from above only).
            wind = wind if psi is not None else 0.0
            if evade_win is not None:  # the windows of this very course, computed for the escape proofs
                a, b = evade_win
            else:
                course = np.array([compass_deg_to_theta(v.evade_course_deg)])
                a, b = evade_trajs(course, line, g, p, wind)[0].windows(grid)
        else:
            a, b = line_win
        return may_anchor(a, b, radius)

    def _plans_line(self, boat: FleetBoat, t: float) -> bool:
        """Whether :meth:`_plan` gives the boat's line (no anchored or evading verdict in force at ``t``)."""
        v = boat.verdict if self.params.verdicts_obeyed else None
        if v is None:
            return True
        anchored = v.action == "anchor" and (v.anchor_until or v.valid_until) > t
        evading = v.action == "evade" and v.evade_course_deg is not None and t <= v.valid_until
        return not (anchored or evading)

    def _anchor_windows(
        self, g: _Group, mine: Sequence[FleetBoat], rows: Sequence[int]
    ) -> tuple[Array, Array, Array, Array]:
        """The windows of :func:`common.traffic.reach.anchor_traj` and of :meth:`_anchored_traj` of the boats
        ``rows``, as :func:`windows_many` gives them (both one piece over the horizon: one
        :func:`windows_batch` call each), their boxes widened as arrays (elementwise: the floats of one call per
        boat)."""
        p = self.params
        geos = [g.geo[mine[r].boat_id] for r in rows]
        n = len(rows)
        still = np.repeat(square(TINY_MPS)[None], n, axis=0)
        starts = np.stack([g.line[mine[r].boat_id].start for r in rows])
        radius = np.array(
            [
                prod_up((2.0 if mine[r].status.mode == "anchor" else 1.0) * p.anchor_radius_m, x.k, SPHERE_SCALE_HI)
                for r, x in zip(rows, geos, strict=True)
            ],
            dtype=np.float64,
        )
        anchor_a, anchor_b = windows_batch([(0.0, p.horizon_s, still, grow(starts, radius))], g.grid)
        # _anchored_traj: within twice the anchor radius of where it is (point_box, then grow).
        xy = np.array([x.xy for x in geos], dtype=np.float64).reshape(n, 2)
        points = np.stack([xy, xy], axis=-1)
        gps = np.array(
            [
                sum_up(prod_up(p.gps_accuracy_m, x.k, SPHERE_SCALE_HI), prod_up(map_speed(x.v_max, x), x.dt_s))
                for x in geos
            ],
            dtype=np.float64,
        )
        twice = np.array([2.0 * prod_up(p.anchor_radius_m, x.k, SPHERE_SCALE_HI) for x in geos], dtype=np.float64)
        plan_a, plan_b = windows_batch([(0.0, p.horizon_s, still, grow(grow(points, gps), twice))], g.grid)
        return anchor_a, anchor_b, plan_a, plan_b

    def _anchored_traj(self, g: Geometry) -> Traj:
        """An anchored fleet boat as a contact: within twice the anchor radius of where it is."""
        p = self.params
        radius = prod_up(p.anchor_radius_m, g.k, SPHERE_SCALE_HI)
        gps = sum_up(prod_up(p.gps_accuracy_m, g.k, SPHERE_SCALE_HI), prod_up(map_speed(g.v_max, g), g.dt_s))
        here = grow(point_box(g.xy, gps), 2.0 * radius)
        return Traj(((0.0, p.horizon_s, square(TINY_MPS), here),), here)

    def _escape_frame(self, boat: FleetBoat) -> tuple[float, float] | None:
        """``(phi, psi)``: the line's course and the wind of the boat's escape candidates; None (no candidates)
        without a known wind or a next waypoint."""
        psi, _ = self._wind(boat)
        st = boat.status
        if psi is None or boat.mission is None or st.leg_index + 1 >= len(boat.mission.waypoints):
            return None
        wps = boat.mission.waypoints
        return leg_course(st.lat_deg, st.lon_deg, wps[st.leg_index], wps[st.leg_index + 1]), psi

    def _escape_courses(self, boat: FleetBoat) -> Array:
        """The candidate escape courses (paper frame, nearest to the line's course first); none without a
        known wind or a next waypoint."""
        frame = self._escape_frame(boat)
        return np.zeros(0) if frame is None else candidate_courses(*frame, self.params)

    @staticmethod
    def _names(mask: NDArray[np.bool_], mmsi: NDArray[np.int64]) -> list[int]:
        """The MMSIs of the columns of ``mask``, ascending, each once; ``mmsi`` per column from
        :meth:`_nameable` (-1: none to name)."""
        got = mmsi[mask]
        return sorted(set(got[got >= 0].tolist()))

    @staticmethod
    def _nameable(mmsi: Sequence[int | None], m_ais: int) -> NDArray[np.int64]:
        """Per contact column its MMSI, -1 where there is none to name: an MMSI the wire cannot carry (30 bits
        hold up to 1,073,741,823; the schema stops at 9 digits) stays an obstacle in every proof but is not
        named. The first ``m_ais`` (AIS contacts) are all numbers."""
        out = np.empty(len(mmsi), dtype=np.int64)
        out[:m_ais] = np.asarray(mmsi[:m_ais], dtype=np.int64).reshape(m_ais)
        out[m_ais:] = [-1 if m is None else m for m in mmsi[m_ais:]]
        out[(out < 1) | (out > MMSI_MAX)] = -1
        return out
