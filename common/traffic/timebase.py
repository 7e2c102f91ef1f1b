"""The fleet's time base as the traffic service observes it (docs/traffic.md §2), pure: wall times passed in.

- :class:`ObservedClock`: the newest observed ``t``, extrapolated by the wall clock at the observed rate;
- :class:`OffClock`: statuses in a row off that clock, and when they mean the time base itself moved;
- :func:`reaction_time_s`: the reaction time the proofs assume on a time base that runs ``rate`` times real time
  (docs/traffic.md §2.3).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Final

from common.intervals import prod_up

__all__ = [
    "REACTION_HEADROOM",
    "REACTION_SHRINK",
    "ROLLBACK_PERSIST_S",
    "ROLLBACK_S",
    "ROLLBACK_WALL_S",
    "ObservedClock",
    "OffClock",
    "reaction_time_s",
]

#: Time base seconds a status may be behind the clock before it counts as the clock going back (a status a
#: minute late over a thin link is still of use: stale only after status_stale_s); the tolerance is also at
#: least ROLLBACK_WALL_S wall seconds of the observed rate (a boat process lagging in a fast simulation).
#: Statuses behind, with none on time in between, restart the time base once they come from more than half the
#: known boats (two statuses at least), or keep coming for ROLLBACK_PERSIST_S wall seconds (a new fleet smaller
#: than the old one); until then each is counted and handed to the engine as usual (docs/traffic.md §2).
ROLLBACK_S: Final = 60.0
ROLLBACK_WALL_S: Final = 5.0
ROLLBACK_PERSIST_S: Final = 10.0
#: The effective reaction time (:func:`reaction_time_s`) is set this much above what the observed rate needs and
#: lowered only once the need falls below REACTION_SHRINK of it: the measured rate jitters by a few per cent from
#: status to status, and the engine's premise (and the log line that says so) should change with the pace of the
#: time base, not with every status.
REACTION_HEADROOM: Final = 1.1
REACTION_SHRINK: Final = 0.8


def reaction_time_s(base_s: float, rate: float, wall_latency_s: float, current_s: float | None = None) -> float:
    """The reaction time the proofs assume (``EngineParams.reaction_s``) on a time base that runs at ``rate``
    seconds per wall second: at least ``base_s``, and at least ``rate x wall_latency_s`` (docs/traffic.md §2.3).

    Above ``base_s`` it is rounded up to whole seconds with REACTION_HEADROOM; ``current_s`` (the value in use) is
    kept while it covers the need and the need is not below REACTION_SHRINK of it. Never below the need: a wider
    reaction time only widens the boxes, so keeping the larger value is sound.
    """
    need = max(base_s, prod_up(rate, wall_latency_s))
    # The headroom is slack beyond the need (a product's last bit of rounding does not make 22 s into 23 s).
    target = base_s if need <= base_s else max(need, float(math.ceil(need * REACTION_HEADROOM - 1e-9)))
    if current_s is not None and need <= current_s and target >= REACTION_SHRINK * current_s:
        return current_s
    return target


class ObservedClock:
    """The fleet's time base from observations (module docstring): newest t, extrapolated by the wall clock.

    ``now(wall_s)`` = newest ``t`` + rate * min(wall_s - wall of that observation, ``extrapolate_s``).
    The rate (observed seconds per wall second) is measured between observations at least ``min_span_s``
    wall seconds apart and smoothed; it starts at 1 (real time).
    """

    def __init__(self, *, extrapolate_s: float = 2.0, min_span_s: float = 0.5) -> None:
        self.extrapolate_s = extrapolate_s
        self.min_span_s = min_span_s
        self.t_s: float | None = None
        self.wall_s = 0.0
        self.rate = 1.0
        self._ref: tuple[float, float] | None = None  # (t, wall) of the last rate sample
        self._measured = False

    def rollback_s(self) -> float:
        """How far behind the newest t an observation may be before it means the clock went back."""
        return max(ROLLBACK_S, ROLLBACK_WALL_S * self.rate)

    def behind(self, t_s: float) -> bool:
        """Whether ``t_s`` is farther behind the newest observation than :meth:`rollback_s`."""
        return self.t_s is not None and t_s < self.t_s - self.rollback_s()

    def stalled_by(self, t_s: float, wall_s: float) -> bool:
        """Whether an observation older than the newest comes while the clock has stood still (no newer one for
        longer than it extrapolates, at least a second): the fleet reports, but behind a time no boat keeps up."""
        return self.t_s is not None and t_s < self.t_s and wall_s - self.wall_s > max(self.extrapolate_s, 1.0)

    def restart(self) -> None:
        """Forget every observation (the time base went back: a restarted simulation)."""
        self.t_s, self._ref, self.rate, self._measured = None, None, 1.0, False

    def observe(self, t_s: float, wall_s: float) -> bool:
        """Take an observation time; True if it moved the clock (the newest so far). The caller restarts the
        clock on a backward jump (:meth:`behind`, :meth:`restart`)."""
        if self.t_s is not None and t_s <= self.t_s:
            return False
        self.t_s, self.wall_s = t_s, wall_s
        if self._ref is None:
            self._ref = (t_s, wall_s)
        elif wall_s - self._ref[1] >= self.min_span_s:
            rate = (t_s - self._ref[0]) / (wall_s - self._ref[1])
            if rate > 0:
                # The first measurement replaces the initial guess; later ones are smoothed (jitter).
                self.rate = rate if not self._measured else 0.5 * self.rate + 0.5 * rate
                self._measured = True
            self._ref = (t_s, wall_s)
        return True

    def now(self, wall_s: float) -> float | None:
        if self.t_s is None:
            return None
        return self.t_s + self.rate * min(max(0.0, wall_s - self.wall_s), self.extrapolate_s)


@dataclass
class OffClock:
    """Statuses in a row off the clock in one direction: how many, from which boats, since when (wall)."""

    count: int = 0
    boats: set[str] = field(default_factory=set)
    since_wall_s: float = math.inf

    def __bool__(self) -> bool:
        return self.count > 0

    def add(self, boat_id: str, wall_s: float, known_boats: int) -> bool:
        """One more: whether the time base itself moved (ROLLBACK_S) rather than one boat being off."""
        self.count += 1
        self.boats.add(boat_id)
        self.since_wall_s = min(self.since_wall_s, wall_s)
        majority = self.count >= 2 and 2 * len(self.boats) > known_boats
        return majority or wall_s - self.since_wall_s >= ROLLBACK_PERSIST_S

    def clear(self) -> None:
        self.count, self.since_wall_s = 0, math.inf
        self.boats.clear()
