"""End-of-run figures of the traffic service for the demo: anchors per boat and the closest approach of every
encounter, from the verdicts and the simulator's truth (``sim/truth``, an extension key for tools).

Pure: feed :meth:`EncounterBoard.add_truth` and :meth:`EncounterBoard.add_verdict`, read
:meth:`EncounterBoard.render`. Distances are metres in the simulator's local plane (``x_m``/``y_m`` of the
truth), between reference points (GNSS antennas).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from common.messages import SafetyVerdict, SimTruth

__all__ = ["Approach", "EncounterBoard"]


@dataclass
class Approach:
    """The closest approach of one boat to one other vessel or boat so far."""

    distance_m: float = math.inf
    t_s: float = math.nan


@dataclass
class EncounterBoard:
    """Accumulates the truth and the verdicts of a run. ``near_m``: approaches reported when closer."""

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
        others += [(f"{v.name or 'vessel'} ({v.mmsi})", v.x_m, v.y_m) for v in truth.traffic]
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
        """The table: per boat its anchors, evasions, unproven verdicts; then every approach within near_m (when
        truth snapshots were added: the demo counts the simulator's encounter events instead)."""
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
