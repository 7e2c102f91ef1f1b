"""Closest approaches of a run, for its end-of-run tables and its soundness checks. Pure: figures are fed in and
read out; distances are metres, times the messages' own ``t`` (seconds).

Three tallies, which differ in what they are fed and what they are for:

- :class:`EncounterTally`: the simulator's :class:`~common.messages.EncounterEvent` s (``encounters/sim``, whose
  closest point of approach the simulator computed from its exact positions: docs/encounters.md), counted by
  rank, in all and per boat, with each boat's closest approach. The demo's end table: the demo reads the bus,
  where the events are and the truth is only an extension key.
- :class:`EncounterBoard`: the simulator's truth snapshots (``sim/truth``) and the traffic service's verdicts:
  per boat its anchor and evade starts and unproven verdicts, and the closest approach of every pair, centre to
  centre between reference points (GNSS antennas) in the simulator's local plane (``x_m``/``y_m``). The offline
  fleet's table (``common/fleet_harness.py``, which holds the truth in-process) and the demo's verdict counts.
- :func:`closest_approach` and :func:`check_verdict`: not a distance but the margin to the *safety distance*
  the traffic engine proves (our hull + margin + the other hull, :class:`~common.traffic.EngineParams`), over
  a whole run or over one verdict's horizon: what tells whether a ``proven_safe`` verdict was sound
  (``FleetRun.violations``) or an anchor unnecessary. The nearest vessel by margin is not always the nearest by
  distance (a ship's hull is larger than a boat's), and a verdict's check needs the truths within its horizon,
  so these scan the run's list of truths instead of reading the board's minima per pair.

Vessels are labelled ``"NAME (MMSI)"`` (``"vessel (MMSI)"`` without a name) in all three.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Final

from common.messages import EncounterEvent, SafetyVerdict, SimTruth

if TYPE_CHECKING:
    from common.traffic.params import EngineParams

__all__ = [
    "RANKS",
    "Approach",
    "Closest",
    "EncounterBoard",
    "EncounterTally",
    "VerdictCheck",
    "check_verdict",
    "closest_approach",
]

#: Encounter ranks, worst first.
RANKS: Final = ("collision", "near_miss", "encounter")


def _vessel_label(name: str | None, mmsi: int | str) -> str:
    return f"{name or 'vessel'} ({mmsi})"


@dataclass
class Approach:
    """The closest approach of one boat to one other vessel or boat so far."""

    distance_m: float = math.inf
    t_s: float = math.nan


@dataclass
class EncounterBoard:
    """Accumulates the truth and the verdicts of a run (see the module docstring). ``near_m``: approaches reported
    when closer."""

    near_m: float = 1000.0
    approaches: dict[tuple[str, str], Approach] = field(default_factory=dict)
    anchors: dict[str, int] = field(default_factory=dict)
    evasions: dict[str, int] = field(default_factory=dict)
    unproven: dict[str, int] = field(default_factory=dict)
    truths: int = 0
    _last_action: dict[str, str] = field(default_factory=dict)

    def add_truth(self, truth: SimTruth) -> None:
        """One truth snapshot: update the closest approach of every boat to every vessel and other boat."""
        self.truths += 1
        others = [(f"boat {b.boat_id}", b.x_m, b.y_m) for b in truth.boats]
        others += [(_vessel_label(v.name, v.mmsi), v.x_m, v.y_m) for v in truth.traffic]
        for b in truth.boats:
            for name, x, y in others:
                if name == f"boat {b.boat_id}":
                    continue
                d = math.hypot(b.x_m - x, b.y_m - y)
                key = (b.boat_id, name)
                best = self.approaches.get(key)
                if best is None:
                    best = self.approaches[key] = Approach()
                if d < best.distance_m:
                    best.distance_m, best.t_s = d, truth.t

    def add_verdict(self, verdict: SafetyVerdict) -> None:
        """One verdict: counts anchor and evade *starts* (a change of action), and unproven verdicts."""
        b = verdict.boat_id
        previous = self._last_action.get(b, "normal")
        if verdict.action == "anchor" and previous != "anchor":
            self.anchors[b] = self.anchors.get(b, 0) + 1
        if verdict.action == "evade" and previous != "evade":
            self.evasions[b] = self.evasions.get(b, 0) + 1
        if not verdict.proven_safe:
            self.unproven[b] = self.unproven.get(b, 0) + 1
        self._last_action[b] = verdict.action

    def render(self) -> list[str]:
        """The table: per boat its anchors, evasions, unproven verdicts; then every approach within near_m (only
        when truth snapshots are added: the demo counts the simulator's encounter events instead)."""
        boats = sorted({b for b, _ in self.approaches} | set(self._last_action))
        lines = ["traffic: anchors / evasions / unproven verdicts per boat"]
        lines += [
            f"  {b:<16} {self.anchors.get(b, 0):>3} / {self.evasions.get(b, 0):>3} / {self.unproven.get(b, 0):>3}"
            for b in boats
        ]
        if not self.truths:
            return lines
        close = sorted(
            ((b, o, a) for (b, o), a in self.approaches.items() if a.distance_m <= self.near_m),
            key=lambda item: item[2].distance_m,
        )
        lines.append(f"closest approaches within {self.near_m:g} m (simulator truth):")
        if not close:
            lines.append("  none")
        seen: set[frozenset[str]] = set()
        for b, other, a in close:
            pair = frozenset({f"boat {b}", other})
            if pair in seen:
                continue  # a boat-boat pair is listed once
            seen.add(pair)
            lines.append(f"  {b:<16} {other:<32} {a.distance_m:8.1f} m at t={a.t_s:.0f} s")
        return lines


@dataclass
class EncounterTally:
    """Counts the EncounterEvents of one ``source`` (others are ignored) by rank, in all and per boat, and keeps
    each boat's closest approach ``(distance_m, other vessel, t_cpa)``. A boat-boat event counts for both."""

    source: str = "sim"
    counts: dict[str, int] = field(default_factory=lambda: dict.fromkeys(RANKS, 0))
    per_boat: dict[str, dict[str, int]] = field(default_factory=dict)
    closest: dict[str, tuple[float, str, float]] = field(default_factory=dict)

    def add(self, event: EncounterEvent) -> None:
        """Count one event."""
        if event.source != self.source:
            return
        self.counts[event.rank] += 1
        other = event.b.id if event.b.kind == "boat" else _vessel_label(event.b.name, event.b.id)
        sides = [(event.a.id, other)]
        if event.b.kind == "boat":
            sides.append((event.b.id, event.a.id))
        for boat, seen in sides:
            counts = self.per_boat.setdefault(boat, dict.fromkeys(RANKS, 0))
            counts[event.rank] += 1
            best = self.closest.get(boat)
            if best is None or event.distance_m < best[0]:
                self.closest[boat] = (event.distance_m, seen, event.t_cpa)

    def render(self, boat_ids: Sequence[str] = ()) -> list[str]:
        """The table: the totals, then per boat (``boat_ids`` first, in their order, then any other) its
        collisions / near misses / encounters and its closest approach."""
        c = self.counts
        lines = [
            f"encounter events ({self.source}): {c['collision']} collisions, {c['near_miss']} near misses, "
            f"{c['encounter']} encounters",
        ]
        boats = [*boat_ids, *sorted(set(self.per_boat) - set(boat_ids))]
        width = max([4, *(len(b) for b in boats)])
        lines.append(f"  {'boat':<{width}}  {'coll.':>5}  {'near':>4}  {'enc.':>4}  closest approach")
        for b in boats:
            n = self.per_boat.get(b, dict.fromkeys(RANKS, 0))
            best = self.closest.get(b)
            where = "-" if best is None else f"{best[0]:.1f} m to {best[1]} at t={best[2]:.0f} s"
            lines.append(f"  {b:<{width}}  {n['collision']:>5}  {n['near_miss']:>4}  {n['encounter']:>4}  {where}")
        return lines


@dataclass(frozen=True)
class VerdictCheck:
    """One verdict against the truth over its horizon: the closest the boat came to any other vessel."""

    boat_id: str
    t_s: float
    action: str
    proven_safe: bool
    closest_m: float  # over [t, t + horizon] (or to the end of the run), centre to centre
    closest_to: str
    safety_m: float  # the distance the proof kept from that vessel (hulls + margin)


@dataclass(frozen=True)
class Closest:
    """A boat's closest approach over a whole run (truth every second): the vessel nearest to its safety distance."""

    distance_m: float  # centre to centre
    to: str
    safety_m: float
    t_s: float


def _safety_m(params: EngineParams, other_extent_m: float) -> float:
    # Our hull + margin + the other hull (a fleet boat: our own extent): the per-contact distance proven.
    return params.own_extent_m + params.margin_m + other_extent_m


def _nearest_by_margin(
    boat_id: str,
    truths: Sequence[SimTruth],
    p: EngineParams,
    extents: Mapping[int, float],
    *,
    t0_s: float = -math.inf,
    t1_s: float = math.inf,
) -> Closest:
    """The approach of ``boat_id`` nearest to its safety distance in the truths with ``t0_s <= t <= t1_s``."""
    best = Closest(math.inf, "", math.inf, math.nan)
    best_margin_m = math.inf  # kept apart: inf - inf is NaN, and no distance compares below NaN
    for truth in truths:
        if truth.t < t0_s or truth.t > t1_s:
            continue
        me = next(b for b in truth.boats if b.boat_id == boat_id)
        others = [(f"boat {b.boat_id}", b.x_m, b.y_m, p.own_extent_m) for b in truth.boats if b.boat_id != boat_id]
        others += [(_vessel_label(v.name, v.mmsi), v.x_m, v.y_m, extents[v.mmsi]) for v in truth.traffic]
        for name, x, y, extent in others:
            d = math.hypot(me.x_m - x, me.y_m - y)
            s = _safety_m(p, extent)
            if d - s < best_margin_m:
                best, best_margin_m = Closest(d, name, s, truth.t), d - s
    return best


def closest_approach(
    boat_id: str, truths: Sequence[SimTruth], p: EngineParams, extents: Mapping[int, float]
) -> Closest:
    """The boat's approach nearest to its safety distance over all of ``truths``. ``extents``: each traffic
    vessel's hull radius by MMSI (as the traffic engine sees it); a fleet boat's is ``p.own_extent_m``."""
    return _nearest_by_margin(boat_id, truths, p, extents)


def check_verdict(
    verdict: SafetyVerdict, truths: Sequence[SimTruth], p: EngineParams, extents: Mapping[int, float]
) -> VerdictCheck:
    """The verdict's boat against the truth over ``[verdict.t, verdict.t + p.horizon_s]``: the approach nearest
    to its safety distance (``closest_m < safety_m`` under a ``proven_safe`` verdict is a violation)."""
    near = _nearest_by_margin(verdict.boat_id, truths, p, extents, t0_s=verdict.t, t1_s=verdict.t + p.horizon_s)
    return VerdictCheck(
        boat_id=verdict.boat_id,
        t_s=verdict.t,
        action=verdict.action,
        proven_safe=verdict.proven_safe,
        closest_m=near.distance_m,
        closest_to=near.to,
        safety_m=near.safety_m,
    )
