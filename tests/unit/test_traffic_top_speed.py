"""The engine's top speed of our boats (``boat_speed_per_wind w + boat_speed_abs_mps``, docs/decisions.md §1.6)
against the boats themselves: the simulator's model and the boat node in lock step (:mod:`tests.top_speed`:
line following with tacks, evade courses, the anchors, turns between legs and between verdicts, random
starts, gusts), in light to rated winds. Every truth over-ground speed must stay within the bound for the wind
the engine boxes the boat with (its own status' wind)."""

from __future__ import annotations

import numpy as np
import pytest

from common.traffic import EngineParams
from tests.top_speed import simulate


@pytest.mark.slow
@pytest.mark.parametrize(
    ("seed", "wind_from_deg", "wind_mps", "gust"),
    [(11, 35.0, 0.6, 0.1), (12, 200.0, 3.0, 0.1), (13, 290.0, 8.0, 0.1), (14, 120.0, 22.0, 0.04)],
)
def test_every_over_ground_speed_stays_below_the_engines_top_speed(
    seed: int, wind_from_deg: float, wind_mps: float, gust: float
) -> None:
    p = EngineParams()
    s = simulate(seed, wind_from_deg, wind_mps, n=8, duration_s=600.0, gust=gust)
    assert s.sog_mps.size >= 8 * 590
    # Every mode was sailed (the line, evasions, the anchor).
    assert {"follow", "evade", "anchor"} <= set(s.mode.tolist())
    bound = p.boat_speed_per_wind * s.wind_mps + p.boat_speed_abs_mps
    worst = int((s.sog_mps - bound).argmax())
    assert s.sog_mps[worst] <= bound[worst], (seed, s.sog_mps[worst], s.wind_mps[worst], s.mode[worst])
    # The test can fail: the bound of before (1.2 w + 0.5) is exceeded in these same runs from 3 m/s of wind.
    if wind_mps >= 3.0:
        assert (s.sog_mps > 1.2 * s.wind_mps + 0.5).any()


@pytest.mark.slow
@pytest.mark.xfail(strict=True, reason="turn_s (35 s) is exceeded by a turn through the wind: docs/decisions.md §1.6")
def test_an_evade_course_is_sailed_at_the_speed_floor_after_the_turn() -> None:
    """The evade model's premise (docs/traffic.md §3.3): on a course at least 65 deg off the wind, ``turn_s``
    after the verdict (``turn_from_rest_s`` for a boat slower than the floor then), the speed through the
    water is at least ``evade_min_speed_per_wind w``. Seed 102 at 5 m/s: a boat under way told to evade 135
    deg off the wind turns through it, stops in irons, and is at 0 m/s 36-40 s after the verdict, at 0.6 w
    only after 53 s. Once the turns are over the floor holds (at least 0.76 w in the sweeps of §1.6)."""

    p = EngineParams()
    s = simulate(102, float(np.random.default_rng(2).uniform(0.0, 360.0)), 5.0, n=8, duration_s=600.0, gust=0.1)
    on = (s.evade_off_wind_deg >= 65.0) & (s.evade_age_s >= np.where(s.slow_at_verdict, p.turn_from_rest_s, p.turn_s))
    assert on.sum() > 100
    assert (s.water_mps[on] >= p.evade_min_speed_per_wind * s.wind_mps[on]).all()
