"""The fleet boats a group keeps as contacts, and each boat's near columns (TrafficEngine._group, _batched):
reach squares (openwater.reach_radius, grown by the safety distance) apart on an axis, so every fleet boat left
out is one the kernel proves; the batched cycle gives the straightforward one's verdicts."""

from __future__ import annotations

import logging
from fractions import Fraction

import numpy as np
import pytest

from common.traffic import EngineParams, TrafficEngine, openwater
from common.traffic.openwater import reach_radius, reach_squares_near, window_max_s
from common.traffic.reach import time_grid
from tests.unit.test_openwater import _feed
from tests.unit.test_traffic_batch import _moved


@pytest.mark.parametrize("seed", [20, 50, 52, 66, 89])
def test_batched_keeps_every_fleet_boat_it_cannot_prove(seed: int, caplog: pytest.LogCaptureFixture) -> None:
    """Fleets of test_openwater's generator where a Euclidean bound from the group's top speed left out fleet
    boats whose boxes (axis-aligned squares at 41 m/s without wind, a line's later legs) do meet a group
    boat's: seed 50 cycle 2 and seed 89 cycle 2 proved a line ``normal`` that the reference cannot prove (it
    anchors). The batched verdicts equal the reference's, cycle after cycle."""
    caplog.set_level(logging.ERROR)
    params = EngineParams(period_s=60.0, heard_s=0.0)
    fast, reference = TrafficEngine(params), TrafficEngine(params, batch_boats=False)
    fast.open_water = False  # the group's own filter, every boat proven in its group
    for eng in (fast, reference):
        _feed(eng, seed, 100.0)
    for k in range(3):
        t = 100.0 + 60.0 * k
        if k:
            for eng in (fast, reference):
                _moved(eng, t)
        got, want = fast.cycle(t), reference.cycle(t)
        assert got.verdicts == want.verdicts, (seed, k)
        assert got.stats == want.stats


def test_reach_squares_apart_only_when_exactly_apart() -> None:
    """Against exact (Fraction) arithmetic: squares called apart are separated on an axis by more than the sum
    of their half widths, near the threshold and far from the origin (where the float difference rounds)."""
    rng = np.random.default_rng(5)
    n, m = 80, 90
    for scale in (1e4, 1e6, 2e7):
        a = rng.uniform(-scale, scale, (n, 2))
        ha = rng.uniform(0.0, 40_000.0, n)
        hb = rng.uniform(0.0, 40_000.0, m)
        # Some centres just beyond the sum of the half widths from a centre of a, on one axis or both.
        pick = rng.integers(0, n, m)
        gap = ha[pick] + hb + rng.uniform(-2.0, 2.0, m)
        sign = rng.choice([-1.0, 1.0], (m, 2))
        b = a[pick] + sign * np.stack([gap, rng.uniform(0.0, 1.0, m) * gap], axis=1)
        b[::3] = rng.uniform(-scale, scale, (len(b[::3]), 2))
        near = reach_squares_near(a, ha, b, hb)
        assert near.shape == (n, m)
        F = Fraction
        for i, j in zip(*np.nonzero(~near), strict=True):
            need = F(ha[i]) + F(hb[j])
            assert abs(F(a[i, 0]) - F(b[j, 0])) > need or abs(F(a[i, 1]) - F(b[j, 1])) > need
        assert (~near).any()
        assert near[pick, np.arange(m)].any()
    inf = np.array([np.inf])
    assert reach_squares_near(np.zeros((1, 2)), inf, np.full((1, 2), 1e9), np.zeros(1)).all()
    assert reach_squares_near(np.zeros((1, 2)), np.zeros(1), np.full((1, 2), np.nan), np.zeros(1)).all()


@pytest.mark.parametrize("block", [1, 7, 90, 32768])
def test_reach_squares_in_blocks_of_rows_are_one_formula(block: int, monkeypatch: pytest.MonkeyPatch) -> None:
    # Computed a block of rows at a time, per coordinate: entry for entry |a - b| > (ha + hb) (1 + 1e-9) + 1 on
    # either axis (NaN and infinite centres or widths: near), whatever the block size.
    monkeypatch.setattr(openwater, "_NEAR_BLOCK", block)
    rng = np.random.default_rng(8)
    a, b = rng.uniform(-5e4, 5e4, (37, 2)), rng.uniform(-5e4, 5e4, (23, 2))
    ha, hb = rng.uniform(0.0, 3e4, 37), rng.uniform(0.0, 3e4, 23)
    a[3, 0], b[4, 1], ha[5], hb[6], a[7, 1] = np.nan, np.inf, np.inf, np.nan, -np.inf
    with np.errstate(invalid="ignore", over="ignore"):
        d = np.abs(a[:, None, :] - b[None, :, :])
        need = (ha[:, None] + hb[None, :]) * (1.0 + 1e-9) + 1.0
        want = ~((d[..., 0] > need) | (d[..., 1] > need))
    assert np.array_equal(reach_squares_near(a, ha, b, hb), want)
    assert (~want).any()
    assert reach_squares_near(a[:0], ha[:0], b, hb).shape == (0, 23)
    assert reach_squares_near(a, ha, b[:0], hb[:0]).shape == (37, 0)


def test_reach_half_is_above_the_radius_plus_the_safety_exactly(caplog: pytest.LogCaptureFixture) -> None:
    """TrafficEngine._reach_half: at least reach_radius + the safety distance (Fraction arithmetic)."""
    caplog.set_level(logging.ERROR)
    eng = TrafficEngine(EngineParams(period_s=60.0, heard_s=0.0))
    _feed(eng, 3, 100.0)
    fleet = list(eng.boats.values())
    rng = np.random.default_rng(1)
    n = len(fleet)
    dt, v, wind = rng.uniform(0, 100, n), rng.uniform(0.5, 31.0, n), rng.uniform(0, 25, n)
    k, eps = 1.0 + rng.uniform(0, 1e-3, n), rng.uniform(0, 1e-2, n)
    cs = rng.uniform(0.0, 60.0, n).tolist()
    grid = time_grid(eng.params)
    got = eng._reach_half(100.0, fleet, dt, v, wind, k, eps, cs, grid)
    st = [b.status for b in fleet]
    r = reach_radius(
        eng.params,
        dt,
        v,
        wind,
        np.array([s.cross_track_m for s in st]),
        np.array([b.mission.corridor_m if b.mission else 0.0 for b in fleet]),
        np.array(
            [
                b.mission is not None and s.leg_index + 2 < len(b.mission.waypoints)
                for b, s in zip(fleet, st, strict=True)
            ]
        ),
        k,
        eps,
        window_max_s(grid),
    )
    for i in range(n):
        assert Fraction(got[i]) >= Fraction(r[i]) + Fraction(cs[i])
