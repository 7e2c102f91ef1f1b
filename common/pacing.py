"""Pacing of simulation time by the wall clock, with catch-up and a bounded lag.

Tick ``k`` (simulation time ``k * tick_s``) is due at wall time ``anchor + k * tick_s / speed``. The deadline is
computed from the anchor every time, never by adding up sleeps, so jitter and slow ticks do not accumulate:
the simulation never drifts from the wall clock. When a tick runs late the loop catches up by running the
due ticks back to back.

If the loop falls behind by more than ``max_lag_s`` of wall time (the machine cannot keep up with the asked
speed, or it was stopped for a while) the schedule *slips*: the anchor moves forward so that the lag is
``max_lag_s`` again. Without this a long stall would be followed by a sprint of simulation time in which the
boats' controllers, running at wall-clock pace, could not follow. Slips are counted (``slips``, ``slipped_s``)
so the service can log a warning; the achieved real-time factor (simulation seconds per wall second) is
reported by :meth:`PacingClock.real_time_factor`.

``speed = inf`` means unpaced: every tick is due at once (benchmarks).

Pure: the wall time is an argument (``now_s``, monotonic seconds) of every call that needs it; the simulator
service reads its clock and passes it in, tests pass the times they choose.
"""

from __future__ import annotations

import math

from common.validate import finite_float, positive

__all__ = ["PacingClock"]


class PacingClock:
    """Decides when the next simulation tick is due.

    Args:
        speed: simulation seconds per wall second (> 0; ``math.inf`` = as fast as possible).
        tick_s: simulation seconds per tick (> 0).
        start_s: the wall time (monotonic seconds) at which tick 0 is due.
        max_lag_s: wall seconds the loop may fall behind before the schedule slips (> 0).

    Raises:
        InvalidArgumentError: a non-positive or non-finite argument, named.
    """

    def __init__(self, *, speed: float, tick_s: float, start_s: float, max_lag_s: float = 1.0) -> None:
        self.speed = positive("speed", speed, allow_inf=True)  # inf: unpaced
        self.tick_s = positive("tick_s", tick_s)
        self.max_lag_s = positive("max_lag_s", max_lag_s)
        self._start = finite_float("start_s", start_s)
        self._anchor = self._start
        self.ticks = 0
        self.slips = 0
        self.slipped_s = 0.0

    @property
    def sim_time_s(self) -> float:
        """Simulation time of the ticks done so far."""
        return self.ticks * self.tick_s

    def _deadline(self, k: int) -> float:
        return self._anchor + k * self.tick_s / self.speed

    def wait_s(self, now_s: float) -> float:
        """Wall seconds from ``now_s`` until the next tick is due (<= 0: due now). Slips the schedule if too far
        behind."""
        if math.isinf(self.speed):
            return 0.0
        late = now_s - self._deadline(self.ticks)
        if late > self.max_lag_s:
            shift = late - self.max_lag_s
            self._anchor += shift
            self.slips += 1
            self.slipped_s += shift
            late = self.max_lag_s
        return -late

    def next_deadline_s(self) -> float:
        """Wall time (on the clock of ``start_s``) at which the next tick is due; ``-inf`` when unpaced."""
        if math.isinf(self.speed):
            return -math.inf
        return self._deadline(self.ticks)

    def lag_s(self, now_s: float) -> float:
        """Wall seconds the next tick is overdue at ``now_s`` (0 when on time)."""
        if math.isinf(self.speed):
            return 0.0
        return max(0.0, now_s - self._deadline(self.ticks))

    def tick_done(self) -> None:
        """Record that one more tick has been simulated."""
        self.ticks += 1

    def elapsed_wall_s(self, now_s: float) -> float:
        """Wall seconds from ``start_s`` to ``now_s``."""
        return now_s - self._start

    def real_time_factor(self, now_s: float) -> float:
        """Achieved simulation seconds per wall second from ``start_s`` to ``now_s`` (0 before any wall time
        passed)."""
        wall = self.elapsed_wall_s(now_s)
        return self.sim_time_s / wall if wall > 0 else 0.0
