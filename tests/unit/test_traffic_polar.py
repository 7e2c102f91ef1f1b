"""The per-course (polar) top speed of an evade course after its turn (``reach.course_top_speed``,
docs/decisions.md §1.7): above every speed the boats sail on such a course (the simulator's model and the boat
node in lock step, :mod:`tests.top_speed`), never above the single top speed ``v_max``, its float operations
rounded outward (exact Fraction arithmetic), and the evade boxes built with it."""

from __future__ import annotations

import dataclasses
import math
from fractions import Fraction

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from common.intervals import prod_up, sum_up
from common.traffic import EngineParams
from common.traffic.reach import Geometry, Traj, course_top_speed, evade_trajs, evade_windows_many, time_grid
from tests.top_speed import simulate

# The option is off by default (docs/decisions.md §1.7: not verified against the wind of the cycle); on here.
POLAR = EngineParams(polar_speed=True)


def _geo(wind: float, sog: float = 0.0, psi: float = 0.3, eps: float = 0.0) -> Geometry:
    p = EngineParams()
    v_max = max(
        sum_up(prod_up(p.boat_speed_per_wind, wind), p.boat_speed_abs_mps),
        sum_up(prod_up(sog, sum_up(1.0, p.speed_rel)), p.speed_abs_mps),
    )
    return Geometry(
        xy=np.zeros(2),
        dt_s=1.0,
        dt_lo_s=1.0,
        k=1.0,
        eps=eps,
        psi=psi,
        v_max=v_max,
        heading_h=math.radians(p.heading_allowance_deg),
        drift_mps=p.drift_per_wind * wind,
        sog_mps=sog,
        wind_mps=wind,
    )


def _bound(p: EngineParams, wind: np.ndarray, off_deg: np.ndarray) -> np.ndarray:
    """course_top_speed of a boat with the status' wind ``wind`` on a course ``off_deg`` off the wind (its
    status SOG taken as 0: the SOG term only raises the bound)."""
    out = np.empty(wind.size)
    h = math.radians(p.heading_allowance_deg)
    for n, (w, off) in enumerate(zip(wind.tolist(), off_deg.tolist(), strict=True)):
        g = _geo(w)
        assert g.psi is not None
        course = g.psi + math.pi + math.radians(off)
        out[n] = course_top_speed(g, p, course - h, 2.0 * h)
    return out


@pytest.mark.slow
@pytest.mark.parametrize(
    ("seed", "wind_from_deg", "wind_mps", "gust"),
    [(21, 35.0, 0.6, 0.1), (22, 200.0, 3.0, 0.1), (23, 290.0, 8.0, 0.1), (24, 120.0, 20.0, 0.04)],
)
def test_every_speed_on_an_evade_course_after_its_turn_stays_below_the_polar_bound(
    seed: int, wind_from_deg: float, wind_mps: float, gust: float
) -> None:
    """Every sample ``turn_s`` after an evade verdict (``turn_from_rest_s`` from below the floor), whatever
    the boat's heading then: its truth over-ground and through-the-water speeds within the polar bound of the
    verdict's course for the status' wind."""
    p = POLAR
    s = simulate(seed, wind_from_deg, wind_mps, n=8, duration_s=600.0, gust=gust)
    past = (s.evade_age_s >= np.where(s.slow_at_verdict, p.turn_from_rest_s, p.turn_s)) & ~np.isnan(
        s.evade_off_wind_deg
    )
    assert past.sum() > 200
    # Courses on a reach and running were sailed (where the bound is below v_max).
    assert (s.evade_off_wind_deg[past] >= 90.0).sum() > 100
    speed = np.maximum(s.sog_mps[past], s.water_mps[past])
    bound = _bound(p, s.wind_mps[past], s.evade_off_wind_deg[past])
    worst = int((speed - bound).argmax())
    assert speed[worst] <= bound[worst], (
        seed,
        speed[worst],
        s.wind_mps[past][worst],
        s.evade_off_wind_deg[past][worst],
    )
    # The test can fail: 0.8 w + 1.0 off the close-hauled sectors (below the measured ~1.0 w) is exceeded.
    loose = dataclasses.replace(p, polar_per_wind=(1.6,) * 5 + (0.8,) * 7)
    if wind_mps >= 3.0:
        assert (speed > _bound(loose, s.wind_mps[past], s.evade_off_wind_deg[past])).any()


@given(
    wind=st.floats(0.0, 40.0),
    sog=st.floats(0.0, 60.0),
    psi=st.floats(-4.0, 4.0),
    lo=st.floats(-7.0, 7.0),
    width=st.floats(0.0, 3.0),
    eps=st.floats(0.0, 0.01),
)
def test_the_polar_speed_is_never_above_the_single_top_speed_and_rounds_up(
    wind: float, sog: float, psi: float, lo: float, width: float, eps: float
) -> None:
    p = POLAR
    g = _geo(wind, sog, psi, eps)
    v = course_top_speed(g, p, lo, width)
    assert v <= g.v_max
    # At least the exact polar speed of the touched sectors' smallest factor and the exact SOG term.
    assert Fraction(v) >= Fraction(min(p.polar_per_wind)) * Fraction(wind) + Fraction(p.boat_speed_abs_mps) or (
        v == g.v_max
    )
    assert Fraction(v) >= Fraction(sog) * (1 + Fraction(p.speed_rel)) + Fraction(p.speed_abs_mps)
    # Off, or without a wind: the single top speed.
    assert course_top_speed(g, dataclasses.replace(p, polar_speed=False), lo, width) == g.v_max
    assert course_top_speed(dataclasses.replace(g, wind_mps=None), p, lo, width) == g.v_max


@given(wind=st.floats(0.01, 40.0), off=st.floats(0.0, 180.0), eps=st.floats(0.0, 0.01))
def test_the_polar_speed_takes_the_largest_factor_of_every_sector_of_the_arc(
    wind: float, off: float, eps: float
) -> None:
    """Exact: the bound is at least ``f w + c`` (Fraction) for the factor of every heading of the arc (the
    arc's ends and 200 headings between), so a step between two sectors is covered by the larger one."""
    p = POLAR
    g = _geo(wind, 0.0, 0.3, eps)
    assert g.psi is not None
    h = math.radians(p.heading_allowance_deg)
    lo = g.psi + math.pi + math.radians(off) - h
    v = course_top_speed(g, p, lo, 2.0 * h)
    for x in np.linspace(lo, lo + 2.0 * h, 201):
        a = abs(math.degrees(math.remainder(float(x) - g.psi - math.pi, 2.0 * math.pi)))
        f = p.polar_per_wind[min(11, int(a // 15.0))]
        exact = Fraction(f) * Fraction(wind) + Fraction(p.boat_speed_abs_mps)
        assert Fraction(v) >= min(exact, Fraction(g.v_max))


def test_a_beam_reach_is_boxed_tighter_and_close_hauled_as_before() -> None:
    """The evade boxes after the turn: a beam reach's velocity box is smaller with the polar speed, the
    close-hauled course's the same; the turn's piece is unchanged; evade_windows_many gives the same floats."""
    p = POLAR
    off = dataclasses.replace(p, polar_speed=False)
    g = _geo(8.0)
    assert g.psi is not None
    up = g.psi + math.pi
    courses = np.array([up + math.radians(90.0), up + math.radians(65.0), up + math.radians(180.0)])
    line = Traj(((0.0, p.horizon_s, np.zeros((2, 2)), np.zeros((2, 2))),), np.zeros((2, 2)))
    new = evade_trajs(courses, line, g, p, 8.0)
    old = evade_trajs(courses, line, g, off, 8.0)
    width = [float((t.pieces[1][2][:, 1] - t.pieces[1][2][:, 0]).sum()) for t in new]
    width_old = [float((t.pieces[1][2][:, 1] - t.pieces[1][2][:, 0]).sum()) for t in old]
    assert width[0] < 0.85 * width_old[0]
    assert width[1] == width_old[1]
    assert width[2] < 0.9 * width_old[2]
    for a, b in zip(new, old, strict=True):
        assert np.array_equal(a.pieces[0][2], b.pieces[0][2])
        # The old single speed is tighter nowhere: each new box lies in the old one.
        assert (a.pieces[1][2][:, 0] >= b.pieces[1][2][:, 0]).all()
        assert (a.pieces[1][2][:, 1] <= b.pieces[1][2][:, 1]).all()
    grid = time_grid(p)
    wa, wb = evade_windows_many([courses], [line], [g], p, [8.0], grid)
    for j, t in enumerate(new):
        ta, tb = t.windows(grid)
        assert np.array_equal(ta, wa[j])
        assert np.array_equal(tb, wb[j])


@pytest.mark.slow
@pytest.mark.xfail(strict=True, reason="the wind of the cycle, not the sample's: docs/decisions.md §1.7, not verified")
def test_every_speed_after_the_turn_stays_below_the_polar_bound_of_the_wind_at_the_verdict() -> None:
    """The engine boxes the whole horizon with the wind of its cycle; the wind of each episode's first sample
    (the status' wind when the verdict began) stands for it. Gusts after it make the boat faster than the
    polar bound of that wind (and than ``v_max``'s ``1.6 w + 1.0`` close-hauled): why ``polar_speed`` is off."""
    p = POLAR
    for k in range(3):
        s = simulate(700 + k, float(np.random.default_rng(k).uniform(0, 360)), 20.0, n=8, gust=0.1)
        past = (s.evade_age_s >= np.where(s.slow_at_verdict, p.turn_from_rest_s, p.turn_s)) & ~np.isnan(
            s.evade_off_wind_deg
        )
        w0 = s.wind_mps.copy()
        for ep in np.unique(s.episode[s.episode >= 0]):
            m = np.flatnonzero(s.episode == ep)
            w0[m] = s.wind_mps[m[0]]
        speed = np.maximum(s.sog_mps[past], s.water_mps[past])
        assert (speed <= _bound(p, w0[past], s.evade_off_wind_deg[past])).all()
