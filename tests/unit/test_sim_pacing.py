"""common.pacing: deadlines from the anchor (no drift), catch-up, bounded lag with counted slips, real-time factor."""

from __future__ import annotations

import math

import pytest

from common.errors import InvalidArgumentError
from common.pacing import PacingClock


class FakeClock:
    def __init__(self) -> None:
        self.t = 100.0


def test_on_time_ticks_wait_for_their_deadline() -> None:
    clock = FakeClock()
    pace = PacingClock(speed=20.0, tick_s=0.1, start_s=clock.t)
    assert pace.wait_s(clock.t) == pytest.approx(0.0)  # tick 0 is due at once
    pace.tick_done()
    assert pace.wait_s(clock.t) == pytest.approx(0.005)  # 0.1 s of simulation at 20x
    clock.t += 0.005
    assert pace.wait_s(clock.t) == pytest.approx(0.0, abs=1e-12)


def test_no_drift_when_sleeps_overshoot() -> None:
    """Every sleep overshoots by 30 %, yet after 1000 ticks the schedule is where the anchor says."""
    clock = FakeClock()
    pace = PacingClock(speed=1.0, tick_s=0.1, start_s=clock.t)
    for _ in range(1000):
        w = pace.wait_s(clock.t)
        if w > 0:
            clock.t += w * 1.3
        pace.tick_done()
    # 1000 ticks of 0.1 s: the wall time spent is 100 s plus at most one overshoot, not 130 s.
    assert clock.t - 100.0 == pytest.approx(99.9, abs=0.05)
    assert pace.real_time_factor(clock.t) == pytest.approx(1.0, rel=1e-3)
    assert pace.slips == 0


def test_catch_up_runs_due_ticks_back_to_back() -> None:
    clock = FakeClock()
    pace = PacingClock(speed=1.0, tick_s=0.1, start_s=clock.t, max_lag_s=1.0)
    pace.tick_done()
    clock.t += 0.55  # a stall: ticks 1..5 are now due
    due = 0
    while pace.wait_s(clock.t) <= 0:
        pace.tick_done()
        due += 1
    assert due == 5
    assert pace.slips == 0


def test_long_stall_slips_the_schedule_and_counts_it() -> None:
    clock = FakeClock()
    pace = PacingClock(speed=10.0, tick_s=0.1, start_s=clock.t, max_lag_s=0.5)
    pace.tick_done()
    clock.t += 3.0  # 30 s of simulation behind: far more than the allowed lag
    assert pace.wait_s(clock.t) == pytest.approx(-0.5)
    assert pace.slips == 1
    assert pace.slipped_s == pytest.approx(3.0 - 0.01 - 0.5)
    burst = 0
    while pace.wait_s(clock.t) <= 0:
        pace.tick_done()
        burst += 1
    assert burst == 51  # only max_lag_s worth of ticks (0.5 s at 10x = 5 s of simulation), plus the due one
    assert pace.real_time_factor(clock.t) < 10.0


def test_unpaced() -> None:
    clock = FakeClock()
    pace = PacingClock(speed=math.inf, tick_s=0.1, start_s=clock.t)
    for _ in range(10):
        assert pace.wait_s(clock.t) == 0.0
        pace.tick_done()
    assert pace.lag_s(clock.t) == 0.0
    assert pace.sim_time_s == pytest.approx(1.0)


@pytest.mark.parametrize(
    ("name", "kwargs"),
    [
        ("speed", {"speed": 0.0}),
        ("speed", {"speed": math.nan}),
        ("tick_s", {"tick_s": -1.0}),
        ("max_lag_s", {"max_lag_s": 0.0}),
        ("start_s", {"start_s": math.nan}),
    ],
)
def test_bad_arguments_named(name: str, kwargs: dict[str, float]) -> None:
    args: dict[str, float] = {"speed": 1.0, "tick_s": 0.1, "max_lag_s": 1.0, "start_s": 100.0, **kwargs}
    with pytest.raises(InvalidArgumentError, match=name):
        PacingClock(**args)
