"""The open-water fast path (common/traffic/openwater.py): the same verdicts as the full cycle, a reach bound
that holds every box the engine builds, and a grid test that never calls overlapping boxes apart."""

from __future__ import annotations

from fractions import Fraction

import numpy as np
import pytest

import common.traffic.engine as engine_module
import common.traffic.openwater as openwater_module
from common.ais.boxes import ContactBoxes
from common.ais.projection import SPHERE_SCALE_HI
from common.messages import encode
from common.traffic import EngineParams, TrafficEngine
from common.traffic.openwater import OpenWater, overlapping, reach_radius, rest_bound_s, window_max_s
from common.traffic.reach import (
    anchor_traj,
    candidate_courses,
    evade_trajs,
    line_traj,
    may_anchor,
    time_grid,
)
from tests.unit.test_traffic_batch import _moved
from tests.unit.test_traffic_engine import ais, mission, status


def _feed(eng: TrafficEngine, rng_seed: int, t: float) -> None:
    """Boats among AIS traffic (near each other too) and boats in open water 90-100 km apart, some of those
    with a neighbour within reach; missions of one to three legs; winds known or not."""
    rng = np.random.default_rng(rng_seed)
    # 95 km apart: boats within cluster_m of one mean share a group (docs/traffic.md §3.11.i), and a group's
    # fleet contacts are every boat whose reach square may meet its boats' (common/traffic/cutoff.py): a boat
    # without a known wind (41 m/s) and with later legs reaches ~63 km, so 70 km apart the squares of such boats
    # overlap and the square test (sound, loose) clears few of them.
    spots = [(0.0, 0.0)] + [(95_000.0 * (1 + k % 4), 95_000.0 * (k // 4)) for k in range(int(rng.integers(3, 9)))]
    n = 0
    for k, (cx, cy) in enumerate(spots):
        for _ in range(int(rng.integers(1, 4 if k else 5))):
            n += 1
            x, y = cx + rng.uniform(-2500.0, 2500.0), cy + rng.uniform(-2500.0, 2500.0)
            legs = int(rng.integers(1, 4))
            pts = [(x, y)]
            for _ in range(legs):
                course = rng.uniform(0, 2 * np.pi)
                px, py = pts[-1]
                pts.append((px + 2000.0 * np.cos(course), py + 2000.0 * np.sin(course)))
            dx, dy = pts[1][0] - x, pts[1][1] - y
            cog = float((90.0 - np.degrees(np.arctan2(dy, dx))) % 360.0)
            bid = f"b{n}"
            eng.on_mission(mission(bid, tuple(pts)))
            st = status(t - float(rng.uniform(0.0, 20.0)), x, y, boat_id=bid, sog=float(rng.uniform(0.5, 5.0)))
            assert eng.on_status(st.model_copy(update={"heading_deg": cog, "cog_deg": cog})) == ""
            if rng.random() < 0.8:
                eng.on_wind(bid, t, float(rng.uniform(0, 360)), float(rng.uniform(2.0, 12.0)))
    for j in range(int(rng.integers(3, 15))):
        x, y = rng.uniform(-4000.0, 4000.0, 2)
        eng.ingest_nmea(ais(300_000_000 + j, x, y, float(rng.uniform(0, 360)), float(rng.uniform(0, 9)), t - 1.0), t)


def _count_fast_path(monkeypatch: pytest.MonkeyPatch) -> list[int]:
    """Record, per call of the open-water pass, how many boats it decided."""
    taken: list[int] = []
    original = TrafficEngine._open_water_verdicts

    def counting(self: TrafficEngine, *args: object) -> object:
        taken.append(len(args[1]))  # type: ignore[arg-type]
        return original(self, *args)  # type: ignore[arg-type]

    monkeypatch.setattr(engine_module.TrafficEngine, "_open_water_verdicts", counting)
    return taken


# Each pair in one pass, each pair group by group, or every group on a grid.
@pytest.mark.parametrize("pairs", [(openwater_module.PAIRS_MAX, openwater_module.PAIRS_BATCH), (10**9, 0), (0, 0)])
@pytest.mark.parametrize("seed", range(16))
def test_fast_path_verdicts_equal_the_full_path(
    seed: int, pairs: tuple[int, int], monkeypatch: pytest.MonkeyPatch
) -> None:
    """The cycle with the fast path, without it (every boat proven in its group) and the straightforward one
    (``batch_boats=False``): the same verdicts (encoded the same too), cycle after cycle, and the same figures
    as without it."""
    monkeypatch.setattr(openwater_module, "PAIRS_MAX", pairs[0])
    monkeypatch.setattr(openwater_module, "PAIRS_BATCH", pairs[1])
    params = EngineParams(period_s=60.0, heard_s=0.0)
    fast, full, reference = TrafficEngine(params), TrafficEngine(params), TrafficEngine(params, batch_boats=False)
    full.open_water = False
    for eng in (fast, full, reference):
        _feed(eng, seed, 100.0)
    taken = _count_fast_path(monkeypatch)
    for k in range(3):
        t = 100.0 + 60.0 * k
        if k:
            for eng in (fast, full, reference):
                _moved(eng, t)
        taken.clear()
        got, want, ref = fast.cycle(t), full.cycle(t), reference.cycle(t)
        assert got.verdicts == want.verdicts
        assert [encode(v) for v in got.verdicts] == [encode(v) for v in want.verdicts]
        assert got.stats == want.stats
        assert got.verdicts == ref.verdicts
        assert sum(taken) < len(fast.boats)  # the boats among the traffic take the full path


def test_the_fast_path_is_taken(monkeypatch: pytest.MonkeyPatch) -> None:
    """The comparison above is only worth something if the fast path decides boats in those fleets."""
    taken = _count_fast_path(monkeypatch)
    for seed in range(16):
        eng = TrafficEngine(EngineParams(period_s=60.0, heard_s=0.0))
        _feed(eng, seed, 100.0)
        eng.cycle(100.0)
    assert sum(taken) >= 8, taken


def _boxes_of(wa: np.ndarray, wb: np.ndarray, grid: tuple[tuple[float, float], ...]) -> tuple[np.ndarray, np.ndarray]:
    """Every position of window families (..., W, 2, 2): per window the hull of b and b + L a."""
    lengths = np.array([g1 - g0 for g0, g1 in grid])[:, None]
    lo = np.minimum(wb[..., 0], wb[..., 0] + lengths * wa[..., 0])
    hi = np.maximum(wb[..., 1], wb[..., 1] + lengths * wa[..., 1])
    return lo, hi


@pytest.mark.parametrize("seed", range(30))
def test_reach_radius_holds_every_box_of_a_boat(seed: int) -> None:
    """Every box the engine builds for a fleet boat (its line as it sails and as resumed from rest, its
    anchor and anchored boxes, its escape courses, the "may anchor" plan of each) lies within xy +- R."""
    rng = np.random.default_rng(seed)
    p = EngineParams()
    eng = TrafficEngine(p)
    grid = time_grid(p)
    t = 1000.0
    for n in range(6):
        bid = f"b{n}"
        x, y = rng.uniform(-40_000.0, 40_000.0, 2)
        pts = [(x, y)]
        for _ in range(int(rng.integers(1, 5))):
            c = rng.uniform(0, 2 * np.pi)
            leg = float(rng.choice([300.0, 1500.0, 6000.0]))
            pts.append((pts[-1][0] + leg * np.cos(c), pts[-1][1] + leg * np.sin(c)))
        eng.on_mission(mission(bid, tuple(pts)))
        mode = str(rng.choice(["follow", "follow", "anchor", "hold"]))
        st = status(t - float(rng.uniform(0.0, 100.0)), x, y, boat_id=bid, sog=float(rng.uniform(0.0, 6.0)))
        st = st.model_copy(update={"mode": mode, "cross_track_m": float(rng.uniform(-80.0, 80.0))})
        assert eng.on_status(st) == ""
        if rng.random() < 0.8:
            eng.on_wind(bid, st.t, float(rng.uniform(0, 360)), float(rng.uniform(0.0, 15.0)))
        boat = eng.boats[bid]
        if rng.random() < 0.5:
            boat.leg_switch_t_s = st.t - float(rng.uniform(0.0, 20.0))
    eng.needs_mission()
    frame = eng.frame_for(list(eng.boats.values()))
    for boat in eng.boats.values():
        g = eng.geometry(boat, frame, t)
        psi, wind = eng._wind(boat)
        st = boat.status
        legs_after = boat.mission is not None and st.leg_index + 2 < len(boat.mission.waypoints)
        r = float(
            reach_radius(
                p,
                np.array([g.dt_s]),
                np.array([g.v_max]),
                np.array([wind]),
                np.array([st.cross_track_m]),
                np.array([boat.mission.corridor_m if boat.mission else 0.0]),
                np.array([legs_after]),
                np.array([g.k]),
                np.array([g.eps]),
                window_max_s(grid),
            )[0]
        )
        radius = p.anchor_radius_m * g.k * SPHERE_SCALE_HI
        families = []
        for rest in (0.0, p.reaction_s + p.turn_from_rest_s, 1e-6):
            line = line_traj(boat, frame, g, p, grid, from_rest_s=rest)
            wa, wb = line.windows(grid)
            families += [(wa, wb), may_anchor(wa, wb, radius)]
            for anchored in (False, True):
                families.append(anchor_traj(line, g, p, anchored).windows(grid))
            if psi is not None:
                for tr in evade_trajs(candidate_courses(0.3, psi, p), line, g, p, wind):
                    ea, eb = tr.windows(grid)
                    families += [(ea, eb), may_anchor(ea, eb, radius)]
        families.append(eng._anchored_traj(g).windows(grid))
        for wa, wb in families:
            lo, hi = _boxes_of(wa, wb, grid)
            assert (lo >= g.xy - r).all(), (boat.boat_id, r, lo.min(), g.xy)
            assert (hi <= g.xy + r).all(), (boat.boat_id, r, hi.max(), g.xy)


def test_reach_radius_is_above_its_formula_in_exact_arithmetic() -> None:
    """The float R is at least the bound's formula evaluated exactly (Fraction), margins left out."""
    p = EngineParams()
    rng = np.random.default_rng(3)
    n = 200
    dt, v, wind = rng.uniform(0, 120, n), rng.uniform(0.5, 31.0, n), rng.uniform(0, 25, n)
    e, corridor, later = rng.uniform(-100, 100, n), rng.uniform(10, 200, n), rng.random(n) < 0.5
    k, eps = 1.0 + rng.uniform(0, 1e-3, n), rng.uniform(0, 1e-2, n)
    w = 120.0
    rest = np.where(rng.random(n) < 0.5, rng.uniform(0, 3000, n), 0.0)
    got = reach_radius(p, dt, v, wind, e, corridor, later, k, eps, w, rest_s=rest)
    resume = [None if rest[i] == 0.0 else 1000.0 + float(rest[i]) for i in range(n)]
    rest_hi = rest_bound_s(p, 1000.0, resume)
    F = Fraction
    for i in range(n):
        base = F(p.reaction_s) + F(p.turn_from_rest_s)
        ahead = resume[i]
        assert F(rest_hi[i]) >= base + (F(ahead) - 1000 if ahead is not None else 0)
        drift = F(p.drift_per_wind) * F(wind[i])
        vv = max(F(v[i]) + drift, F(p.drift_mps)) * F(SPHERE_SCALE_HI) * (1 + F(eps[i]))
        turning = max(F(dt[i]) + max(F(rest[i]), base), F(p.switch_turn_s))
        t = F(p.horizon_s) + F(dt[i]) + turning + F(p.switch_turn_s) + F(w) + 1
        if later[i]:
            t += F(p.horizon_s) + F(w)
        extent = 3 * F(p.gps_accuracy_m) + abs(F(e[i])) + 2 * F(corridor[i]) + 2 * F(p.anchor_radius_m) + 20
        exact = F(k[i]) * vv * t + F(k[i]) * F(SPHERE_SCALE_HI) * extent + F(p.hold_coast_m) + 20
        assert F(got[i]) >= exact


@pytest.mark.parametrize("seed", range(20))
def test_overlapping_never_calls_overlapping_boxes_apart(seed: int) -> None:
    """Against the exact test (a common point) on random boxes, with and without an own obstacle."""
    rng = np.random.default_rng(seed)
    n, m = 60, 80
    size = float(rng.choice([200.0, 2000.0, 20_000.0]))
    q_c = rng.uniform(-30_000, 30_000, (n, 2))
    q_h = rng.uniform(1.0, size, (n, 1))
    o_c = rng.uniform(-40_000, 40_000, (m, 2))
    o_h = rng.uniform(1.0, size, (m, 2))
    q_lo, q_hi = q_c - q_h, q_c + q_h
    o_lo, o_hi = o_c - o_h, o_c + o_h
    exact: np.ndarray = np.all((q_lo[:, None] <= o_hi[None]) & (q_hi[:, None] >= o_lo[None]), axis=-1)
    got = overlapping(q_lo, q_hi, o_lo, o_hi)
    assert (got | ~exact.any(axis=1)).all()
    if size <= 2000.0:
        assert (~got).any()  # some are clear
    # The queries among the obstacles, each one's own left out.
    all_lo, all_hi = np.concatenate([q_lo, o_lo]), np.concatenate([q_hi, o_hi])
    own = np.arange(n)
    got = overlapping(q_lo, q_hi, all_lo, all_hi, own=own)
    ex: np.ndarray = np.all((q_lo[:, None] <= all_hi[None]) & (q_hi[:, None] >= all_lo[None]), axis=-1)
    ex[own, own] = False
    assert (got | ~ex.any(axis=1)).all()
    # Infinite and NaN obstacles touch everything.
    inf_lo = np.array([[-np.inf, -np.inf]])
    assert overlapping(q_lo, q_hi, inf_lo, -inf_lo).all()
    assert overlapping(q_lo, q_hi, np.full((1, 2), np.nan), np.full((1, 2), np.nan)).all()


def _resuming_far_ahead(skew_s: float, cluster_m: float, **kw: bool) -> TrafficEngine:
    """b1 East from 0; b2 14 km East of it, at rest, sent back to its line by a replica's verdict dated
    ``skew_s`` after the cycle (a replica whose clock runs ahead): the engine boxes b2 as resuming from rest
    within ``resume_t_s + reaction_s + turn_from_rest_s - t`` (anywhere within reach until then)."""
    from common.messages import SafetyVerdict

    eng = TrafficEngine(EngineParams(heard_s=0.0, cluster_m=cluster_m), **kw)
    t = 1000.0
    assert eng.on_status(status(t, sog=3.0)) == ""
    eng.on_mission(mission())
    eng.on_wind("b1", t, 0.0, 5.0)
    assert eng.on_status(status(t, 14_000.0, 0.0, boat_id="b2", sog=0.0)) == ""
    eng.on_mission(mission("b2", ((14_000.0, 0.0), (17_000.0, 0.0))))
    eng.on_wind("b2", t, 0.0, 5.0)
    for tv, action in ((t - 300.0, "anchor"), (t + skew_s, "normal")):
        eng.on_verdict(
            SafetyVerdict(
                boat_id="b2", t=tv, horizon_s=600.0, proven_safe=True, action=action,
                anchor_until=tv + 600.0 if action == "anchor" else None, evade_course_deg=None, threats=(),
                valid_until=tv + 150.0,
            )
        )  # fmt: skip
    return eng


@pytest.mark.parametrize("cluster_m", [40_000.0, 5_000.0])  # one group (the fast path), a group each (the near filter)
@pytest.mark.parametrize("skew_s", [0.0, 3000.0])
def test_a_resumption_dated_after_the_cycle_is_within_the_reach(skew_s: float, cluster_m: float) -> None:
    """R holds the line resumed from rest however long the rest (a verdict dated after the cycle time): the
    fast path and the near filter (which every cycle's near columns use, the straightforward one's too) keep
    b2 as a contact of b1."""
    fast = _resuming_far_ahead(skew_s, cluster_m)
    full = _resuming_far_ahead(skew_s, cluster_m)
    full.open_water = False
    reference = _resuming_far_ahead(skew_s, cluster_m, batch_boats=False)
    want = reference.cycle(1000.0).verdicts
    assert fast.cycle(1000.0).verdicts == want
    assert full.cycle(1000.0).verdicts == want
    if skew_s:  # b2's reach covers b1's line and anchor: nothing is proven for b1
        assert {v.boat_id: (v.action, v.proven_safe) for v in want}["b1"] == ("normal", False)


def _near_ais_everywhere(
    ow: OpenWater,
    local: tuple[ContactBoxes, np.ndarray],
    xy: np.ndarray,
    r: np.ndarray,
    near_xy: np.ndarray,
    near_j: np.ndarray,
) -> np.ndarray:
    """OpenWater._near_ais growing every column (no pre-filter): the reference."""
    p = ow.params
    ais, keep = local
    m_keep = np.flatnonzero(keep)
    if m_keep.size == 0:
        return np.zeros(xy.shape[0], dtype=bool)
    a, b = ais.a[m_keep], ais.b[m_keep]
    h = p.horizon_s
    own_r = float((np.hypot(near_xy[:, 0], near_xy[:, 1]) + ow.v_max[near_j] * (ow.dt[near_j] + h)).max())
    with np.errstate(invalid="ignore", over="ignore"):
        lo = np.minimum(b[..., 0], b[..., 0] + h * a[..., 0])
        hi = np.maximum(b[..., 1], b[..., 1] + h * a[..., 1])
        safety = ais.safety_m(p.own_extent_m, p.margin_m, own_r * (1.0 + 1e-9) + 1.0)[m_keep]
        grow = safety * (1.0 + 1e-9) + 1e-6 + 0.5 + 1e-9 * (np.abs(lo) + np.abs(hi)).max(axis=1)
        q_half = (r + 0.5)[:, None]
        return overlapping(xy - q_half, xy + q_half, lo - grow[:, None], hi + grow[:, None])


def _pre_filter_case(seed: int) -> tuple[np.ndarray, np.ndarray]:
    """``(got, want)``: OpenWater._near_ais and its reference on random columns and queries (seeded)."""
    rng = np.random.default_rng(seed)
    n, m = int(rng.integers(1, 6)), int(rng.choice([0, 1, 3, 10, 400]))
    spread = float(rng.choice([2e3, 5e4, 5e5]))
    xy = rng.uniform(-spread, spread, (n, 2))
    r = rng.uniform(10.0, float(rng.choice([500.0, 8000.0, 3e5])), n)
    lo_b = rng.uniform(-spread, spread, (m, 2))
    b = np.stack([lo_b, lo_b + rng.uniform(0.0, 2000.0, (m, 2))], axis=-1)
    v = float(rng.choice([0.0, 0.2, 10.0]))
    lo_a = rng.uniform(-v, v / 2, (m, 2))
    a = np.stack([lo_a, lo_a + rng.uniform(0.0, v, (m, 2))], axis=-1)
    # Most columns around a query's edge, within a few cells (500 m or more) of it, on either side.
    edge = rng.random(m) < 0.8
    if edge.any():
        q = rng.integers(0, n, m)
        side = rng.choice([-1.0, 1.0], (m, 2))
        at = xy[q] + side * (r[q, None] + rng.uniform(-200.0, 1500.0, (m, 2)))
        b[edge] = b[edge] - b[edge, :, :1] + at[edge, :, None]
    if m and rng.random() < 0.3:
        b[int(rng.integers(0, m)), 0, 0] = np.nan
    ais = ContactBoxes(
        t_s=0.0,
        mmsi=np.arange(m, dtype=np.int64) + 1,
        a=a,
        b=b,
        position_m=b.mean(axis=-1),
        lat_deg=np.zeros(m),
        lon_deg=np.zeros(m),
        sog_mps=np.zeros(m),
        cog_deg=np.zeros(m),
        heading_deg=np.zeros(m),
        age_s=np.zeros(m),
        stale=np.zeros(m, dtype=bool),
        extent_m=rng.choice([2.0, 10.0, 400.0], m),
        radius_m=rng.uniform(0.0, float(rng.choice([500.0, 1e5, 3e6])), m),
    )
    keep = rng.random(m) < 0.9
    p = EngineParams()
    k = 3
    ow = OpenWater(
        params=p,
        t=0.0,
        lat=np.zeros(k),
        lon=np.zeros(k),
        dt=rng.uniform(0.0, 30.0, k),
        v_max=rng.uniform(1.0, 8.0, k),
        wind=np.zeros(k),
        cross=np.zeros(k),
        corridor=np.zeros(k),
        later=np.zeros(k, dtype=bool),
        rest=np.zeros(k),
        window_s=60.0,
    )
    near_xy = rng.uniform(-spread, spread, (k, 2))
    near_j = np.arange(k)
    got = ow._near_ais((ais, keep), xy, r, near_xy, near_j)
    return got, _near_ais_everywhere(ow, (ais, keep), xy, r, near_xy, near_j)


@pytest.mark.parametrize("seed", range(300))
def test_the_ais_pre_filter_keeps_every_answer(seed: int) -> None:
    """_near_ais grows only the columns that may reach the queries' grid: the same answers as growing every
    one (columns near, far, around the grid's edge, NaN, large and small; queries of every size)."""
    got, want = _pre_filter_case(seed)
    assert (got == want).all()


def test_the_ais_pre_filter_cases_answer_both_ways() -> None:
    """The comparison above is only worth something if queries come out near and apart."""
    answers = {bool(x) for seed in range(20) for x in _pre_filter_case(seed)[1]}
    assert answers == {True, False}


def test_the_ais_answer_without_the_grid_is_taken_and_left(monkeypatch: pytest.MonkeyPatch) -> None:
    """The comparison above covers _near_ais' answer when every query meets a column's box before its growth
    (no grid laid: openwater.MEET_PAIRS) only if its cases have such queries, and others."""
    laid = []
    near_grid = openwater_module._near_grid

    def counted(*args: np.ndarray | float) -> np.ndarray | None:
        laid.append(True)
        return near_grid(*args)  # type: ignore[arg-type]

    monkeypatch.setattr(openwater_module, "_near_grid", counted)
    without = 0
    for seed in range(300):
        before = len(laid)
        got, want = _pre_filter_case(seed)
        assert (got == want).all()
        without += len(laid) == before and got.size > 0 and bool(got.all())
    assert without >= 10, without
    assert len(laid) >= 100, len(laid)
