"""The engine's top speed of our boats (``boat_speed_per_wind w + boat_speed_abs_mps``, docs/decisions.md §1.6)
against the boats themselves: the simulator's model and the boat node in lock step (:mod:`tests.top_speed`:
line following with tacks, evade courses, the anchors, turns between legs and between verdicts, random
starts, gusts), in light to rated winds. Every truth over-ground speed must stay within the bound for the wind
the engine boxes the boat with (its own status' wind)."""

from __future__ import annotations

from fractions import Fraction

import numpy as np
import pytest

from common.traffic import EngineParams
from common.traffic.reach import evade_turn_s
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
@pytest.mark.xfail(
    strict=True,
    reason="evade_turn_s (35 s at the defaults) is exceeded by a turn through the wind: docs/decisions.md §1.8",
)
def test_an_evade_course_is_sailed_at_the_speed_floor_after_the_turn() -> None:
    """The evade model's premise (docs/traffic.md §3.3): on a course at least 65 deg off the wind,
    :func:`evade_turn_s` after the verdict (for the status' wind then and ``turn_from_rest_s`` as its base for
    a boat slower than the floor then), the speed through the water is at least ``evade_min_speed_per_wind w``.
    Seed 102 at 5 m/s: a boat under way told to evade 135 deg off the wind turns through it, stops in irons,
    and is at 0 m/s 36-40 s after the verdict, at 0.6 w only after 53 s (docs/decisions.md §1.6, §1.8); it
    passes with ``turn_s=60, turn_wind_m=40`` (the last assertion checks that the 35 s turn fails)."""

    p = EngineParams()
    s = simulate(102, float(np.random.default_rng(2).uniform(0.0, 360.0)), 5.0, n=8, duration_s=600.0, gust=0.1)
    turn = np.full(s.wind_mps.shape, np.inf)
    for ep in np.unique(s.episode[s.episode >= 0]):
        m = s.episode == ep
        w0 = float(s.wind_mps[m][0])  # the status' wind at the verdict's first sample
        v_lo = p.evade_min_speed_per_wind * w0
        turn[m] = evade_turn_s(p, w0, 0.0 if s.slow_at_verdict[m][0] else v_lo, v_lo)
    on = (s.evade_off_wind_deg >= 65.0) & (s.evade_age_s >= turn)
    assert on.sum() > 100
    assert (s.water_mps[on] >= p.evade_min_speed_per_wind * s.wind_mps[on]).all()
    old = (s.evade_off_wind_deg >= 65.0) & (s.evade_age_s >= np.where(s.slow_at_verdict, 50.0, 35.0))
    assert (s.water_mps[old] < p.evade_min_speed_per_wind * s.wind_mps[old]).any()


def test_the_evade_turn_time_rounds_up() -> None:
    """:func:`evade_turn_s` against exact arithmetic: never below ``base + turn_wind_m / w``, capped at the
    horizon, the horizon for a wind of 0."""
    p = EngineParams(turn_s=60.0, turn_wind_m=40.0)
    for w in (0.3, 0.5, 1.0, 1.0 / 3.0, 2.7, 5.0, 7.1, 25.0):
        for sog, v_lo in ((1.0, 0.5), (0.0, 0.5)):
            base = p.turn_s if sog >= v_lo else p.turn_from_rest_s
            exact = min(Fraction(base) + Fraction(p.turn_wind_m) / Fraction(w), Fraction(p.horizon_s))
            got = evade_turn_s(p, w, sog, v_lo)
            assert exact <= Fraction(got) <= exact + Fraction(1e-9)
    assert evade_turn_s(p, 0.0, 1.0, 0.0) == p.horizon_s
    assert evade_turn_s(p, 0.01, 1.0, 0.0) == p.horizon_s
