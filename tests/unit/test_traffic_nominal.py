"""The nominal fallback's shortcuts choose what the full computation chooses (docs/traffic.md §3.11.g).

- :func:`nominal_far` (a chord bound) only clears pairs whose full :func:`nominal_pair_clearance` is at least
  ``nominal_clear_m``; :func:`nominal_clearance_upto` is exact below it and at least it elsewhere, so
  :func:`nominal_pick` picks the same;
- :func:`same_choice` is only true when every admissible clearance vector picks the same;
- the batched cycle, whose fallback asks the line verdicts of re-planned fleet boats only when they may change
  its choice, gives the verdicts of the per-boat reference on crowded fleets (boats among each other and AIS
  traffic, nothing proven: the fallback with fleet columns).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from common.frames import compass_deg_to_theta
from common.traffic import EngineParams, TrafficEngine
from common.traffic.decide import course_compass_deg
from common.traffic.nominal import (
    NOMINAL_BOUND_M,
    NominalContacts,
    box_mid,
    nominal_chords,
    nominal_clearance_pairs,
    nominal_clearance_upto,
    nominal_far,
    nominal_min,
    nominal_one_clearance,
    nominal_pair_clearance,
    nominal_pick,
    nominal_rows_clearance,
    nominal_slack,
    readback_courses,
    same_choice,
    slack_chords,
)
from tests.unit.test_traffic_engine import ais, mission, status

LENGTHS = (30.0, 90.0, 120.0, 120.0, 120.0, 120.0)
STARTS = (0.0, 30.0, 120.0, 240.0, 360.0, 480.0)


def _trajectories(rng: np.random.Generator, n: int, spread_m: float) -> tuple[np.ndarray, np.ndarray]:
    """Midpoints (n, W, 2) of box families: roughly linear tracks with a kink, as the engine's candidates."""
    w = len(LENGTHS)
    start = rng.uniform(-spread_m, spread_m, (n, 1, 2))
    vel = rng.uniform(-8.0, 8.0, (n, 1, 2)) + rng.normal(0.0, 1.0, (n, w, 2))
    t0 = np.asarray(STARTS)[None, :, None]
    mid_b = start + t0 * vel + rng.normal(0.0, 20.0, (n, w, 2))
    return vel, mid_b


@st.composite
def _cases(draw: st.DrawFn) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, float]:
    seed = draw(st.integers(0, 2**32 - 1))
    rng = np.random.default_rng(seed)
    k, c = draw(st.integers(1, 12)), draw(st.integers(1, 20))
    spread = draw(st.sampled_from([300.0, 3000.0, 30_000.0]))
    enough = draw(st.sampled_from([0.0, 50.0, 100.0, 400.0]))
    own_a, own_b = _trajectories(rng, k, spread)
    con_a, con_b = _trajectories(rng, c, spread)
    if draw(st.booleans()):  # straight tracks (no deviation from their chords): the bound at its tightest
        t0 = np.asarray(STARTS)[None, :, None]
        own_a[:] = own_a[:, :1]
        own_b[:] = own_b[:, :1] + t0 * own_a[:, :1]
        con_a[:] = con_a[:, :1]
        con_b[:] = con_b[:, :1] + t0 * con_a[:, :1]
    # Contacts keeping just under or over enough_m from a candidate (same velocity, an offset).
    for j in range(c):
        if rng.random() < 0.3:
            i = int(rng.integers(k))
            angle = rng.uniform(0.0, 2.0 * np.pi)
            gap = enough + rng.choice([-30.0, -1.5, -0.9, -0.3, -1e-9, 0.0, 1e-9, 0.3, 0.9, 1.5, 30.0])
            con_a[j] = own_a[i]
            con_b[j] = own_b[i] + max(gap, 0.0) * np.array([np.cos(angle), np.sin(angle)])
    # Contacts that pass exactly about enough_m from a candidate in some window: the bound's edge.
    for j in range(c):
        if rng.random() < 0.4:
            i = int(rng.integers(k))
            angle = rng.uniform(0.0, 2.0 * np.pi)
            off = (enough + rng.choice([-1e-9, 0.0, 1e-9, 0.5, 1.0, 2.0])) * np.array([np.cos(angle), np.sin(angle)])
            con_b[j] = own_b[i] + off
            con_a[j] = own_a[i]
    if draw(st.booleans()):  # non-finite and out-of-range midpoints: never left out
        bad = rng.random(con_b.shape) < 0.05
        con_b[bad] = rng.choice([np.nan, np.inf, -np.inf, 10 * NOMINAL_BOUND_M])
    return own_a, own_b, con_a, con_b, enough


@given(_cases())
def test_left_out_pairs_have_enough_and_the_pick_is_the_same(
    case: tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, float],
) -> None:
    own_a, own_b, con_a, con_b, enough = case
    k, c = own_a.shape[0], con_a.shape[0]
    k_of = np.repeat(np.arange(k, dtype=np.intp), c)
    c_of = np.tile(np.arange(c, dtype=np.intp), k)
    per_pair = nominal_pair_clearance(own_a, own_b, con_a, con_b, LENGTHS, k_of, c_of)
    own = nominal_chords(own_a, own_b, STARTS, LENGTHS)
    con = nominal_chords(con_a, con_b, STARTS, LENGTHS)
    far = nominal_far(own, con, k_of, c_of, enough)
    assert (per_pair[far] >= enough).all()
    full = nominal_clearance_pairs(own_a, own_b, con_a, con_b, LENGTHS, k_of, c_of, k)
    upto = nominal_clearance_upto(own_a, own_b, con_a, con_b, LENGTHS, k_of, c_of, k, enough, own, con)
    below = full < enough
    np.testing.assert_array_equal(upto[below], full[below])
    assert (upto[~below] >= enough).all()
    assert nominal_pick(upto, enough) == nominal_pick(full, enough)
    # One trajectory broadcast against every contact: the floats of the gathered pairs.
    for i in range(k):
        np.testing.assert_array_equal(
            nominal_one_clearance(own_a[i], own_b[i], con_a, con_b, LENGTHS), per_pair[i * c : (i + 1) * c]
        )


def test_the_bound_leaves_out_most_pairs_of_spread_traffic() -> None:
    """The pre-filter is only worth something if it clears pairs: tracks kilometres apart."""
    rng = np.random.default_rng(3)
    own_a, own_b = _trajectories(rng, 27, 20_000.0)
    con_a, con_b = _trajectories(rng, 60, 20_000.0)
    k_of = np.repeat(np.arange(27, dtype=np.intp), 60)
    c_of = np.tile(np.arange(60, dtype=np.intp), 27)
    own = nominal_chords(own_a, own_b, STARTS, LENGTHS)
    con = nominal_chords(con_a, con_b, STARTS, LENGTHS)
    assert nominal_far(own, con, k_of, c_of, 100.0).mean() > 0.5


@given(
    st.lists(st.sampled_from([0.0, 20.0, 20.5, 50.0, 50.5, 99.0, 99.5, 100.0, 150.0, np.inf]), min_size=1, max_size=8),
    st.sampled_from([0.0, 20.0, 20.5, 50.0, 50.5, 99.0, 99.5, 100.0, 150.0]),
    st.integers(0, 2**32 - 1),
)
@settings(max_examples=400)
def test_same_choice_holds_for_every_clearance_it_allows(upper_list: list[float], floor: float, seed: int) -> None:
    """Whenever same_choice says so, every c <= upper with c[k] >= floor picks k (checked on random such c)."""
    enough = 100.0
    upper = np.array(upper_list)
    k = nominal_pick(upper, enough)
    floor = min(floor, float(upper[k]))
    if not same_choice(upper, floor, enough):
        return
    rng = np.random.default_rng(seed)
    values = np.array([0.0, 20.0, 50.0, 99.0, 100.0, 101.0, 150.0, floor, np.nextafter(floor, np.inf)])
    for _ in range(100):
        # Each entry at its upper bound, or anything below it (ties with the floor included).
        c = np.where(rng.random(upper.size) < 0.5, upper, np.minimum(upper, rng.choice(values, upper.size)))
        c[k] = rng.choice([floor, float(upper[k]), min(max(float(rng.choice(values)), floor), float(upper[k]))])
        assert nominal_pick(c, enough) == k, (upper, floor, c)


def _crowd(eng: TrafficEngine, seed: int, t: float) -> None:
    """Boats close together among AIS traffic (most lines and anchors unproven), a few with an MMSI."""
    rng = np.random.default_rng(seed)
    spread = float(rng.choice([800.0, 1500.0, 2500.0]))
    for i in range(int(rng.integers(5, 10))):
        x, y = rng.uniform(-spread, spread, 2)
        course = rng.uniform(0, 2 * np.pi)
        end = (x + 3000.0 * np.cos(course), y + 3000.0 * np.sin(course))
        cog = float((90.0 - np.degrees(course)) % 360.0)
        bid = f"b{i + 1}"
        eng.on_mission(mission(bid, ((x, y), end)))
        kw: dict[str, object] = {"mmsi": 200_000_000 + i} if i % 3 == 2 else {}
        st_ = status(t, x, y, boat_id=bid, sog=float(rng.uniform(1.0, 5.0)), heading_deg=cog, cog_deg=cog, **kw)
        assert eng.on_status(st_) == ""
        eng.on_wind(bid, t, float(rng.uniform(0, 360)), float(rng.uniform(3.0, 10.0)))
    for j in range(int(rng.integers(8, 25))):
        x, y = rng.uniform(-spread, spread, 2)
        eng.ingest_nmea(ais(300_000_000 + j, x, y, float(rng.uniform(0, 360)), float(rng.uniform(1, 9)), t - 1.0), t)


@pytest.mark.parametrize("seed", range(24))
def test_crowded_batched_fallback_equals_the_per_boat_one(seed: int) -> None:
    params = EngineParams(period_s=60.0, heard_s=0.0)
    batched, reference = TrafficEngine(params), TrafficEngine(params, batch_boats=False)
    for eng in (batched, reference):
        _crowd(eng, seed, 100.0)
    for k in range(2):
        t = 100.0 + 60.0 * k
        if k:
            for eng in (batched, reference):
                for boat in list(eng.boats.values()):
                    eng.on_status(boat.status.model_copy(update={"t": t}))
        got = batched.cycle(t)
        want = reference.cycle(t)
        assert got.verdicts == want.verdicts
        assert got.stats == want.stats


def test_the_crowds_fall_back_with_fleet_columns_not_asked(monkeypatch: pytest.MonkeyPatch) -> None:
    """The comparison above is only worth something if its fallbacks meet unasked fleet columns, settle some
    choices without them and ask for others."""
    seen = {"unknown": 0, "asked": 0, "fallback": 0}
    original = TrafficEngine._nominal_fleet
    from common.traffic.proofs import WindowedContacts

    pairs = WindowedContacts.pairs

    def spy(self: TrafficEngine, *args: object) -> int:
        seen["fallback"] += 1
        seen["unknown"] += int(np.asarray(args[5]).size > 0)
        return original(self, *args)  # type: ignore[arg-type]

    def spy_pairs(self: WindowedContacts, *args: np.ndarray) -> np.ndarray:
        import inspect

        if any(f.function == "ask" for f in inspect.stack()[1:3]):
            seen["asked"] += 1
        return pairs(self, *args)

    monkeypatch.setattr(TrafficEngine, "_nominal_fleet", spy)
    monkeypatch.setattr(WindowedContacts, "pairs", spy_pairs)
    for seed in range(24):
        eng = TrafficEngine(EngineParams(period_s=60.0, heard_s=0.0))
        _crowd(eng, seed, 100.0)
        eng.cycle(100.0)
    assert seen["fallback"] > 20, seen
    assert seen["unknown"] > 5, seen
    assert seen["asked"] > 0, seen


@given(st.lists(st.floats(-math.pi, math.pi, allow_nan=False), min_size=1, max_size=50))
def test_courses_read_back_as_arrays_give_the_scalar_floats(courses: list[float]) -> None:
    """An evading boat's plan takes the windows batched for its course as the verdict reads it back
    (TrafficEngine._escape_readback): only worth it if the array read-back is the scalar one, float for float."""
    edges = [math.pi, -math.pi, 0.0, -0.0, math.pi / 2, -math.pi / 2, 1e-17, -1e-17, math.nextafter(math.pi, 0.0)]
    values = np.array(courses + edges)
    want = np.array([compass_deg_to_theta(course_compass_deg(float(c))) for c in values])
    np.testing.assert_array_equal(readback_courses(values), want)


def test_the_fleet_midpoints_kept_are_those_of_the_current_plans(monkeypatch: pytest.MonkeyPatch) -> None:
    """The fallback's fleet midpoints, kept per plan (TrafficEngine._fleet_mid), are the very floats of the
    current plans' box means whenever read, also after boats were re-planned."""
    original = TrafficEngine._fleet_mid
    seen = {"reads": 0, "refreshed": 0}

    def spy(g: Any, batch: Any) -> tuple[np.ndarray, np.ndarray]:
        seen["refreshed"] += bool(batch.nominal_fleet_mid is not None and batch.nominal_fleet_stale)
        mid_a, mid_b = original(g, batch)
        seen["reads"] += 1
        assert np.array_equal(mid_a, g.proof.a[g.m_ais :].mean(axis=-1), equal_nan=True)
        assert np.array_equal(mid_b, g.proof.b[g.m_ais :].mean(axis=-1), equal_nan=True)
        return mid_a, mid_b

    monkeypatch.setattr(TrafficEngine, "_fleet_mid", staticmethod(spy))
    for seed in range(24):
        eng = TrafficEngine(EngineParams(period_s=60.0, heard_s=0.0))
        _crowd(eng, seed, 100.0)
        eng.cycle(100.0)
    assert seen["reads"] > 20, seen
    assert seen["refreshed"] > 5, seen


@given(seed=st.integers(0, 2**32 - 1), k=st.integers(1, 8), c=st.integers(1, 12), w=st.integers(1, 7))
def test_rows_broadcast_are_the_gathered_pairs_floats(seed: int, k: int, c: int, w: int) -> None:
    rng = np.random.default_rng(seed)
    own_a, own_b = rng.normal(0.0, 5.0, (k, w, 2)), rng.normal(0.0, 3000.0, (k, w, 2))
    con_a, con_b = rng.normal(0.0, 5.0, (c, w, 2)), rng.normal(0.0, 3000.0, (c, w, 2))
    for arr in (own_a, own_b, con_a, con_b):
        arr[rng.random(arr.shape) < 0.03] = rng.choice([np.nan, np.inf, -np.inf, 0.0, -0.0])
    own_a[rng.random(k) < 0.2] = 0.0  # still boats: no velocity, t = 0
    lengths = tuple(float(x) for x in rng.uniform(10.0, 120.0, w))
    ks = np.sort(rng.choice(k, size=int(rng.integers(1, k + 1)), replace=False)).astype(np.intp)
    got = nominal_rows_clearance(own_a, own_b, con_a, con_b, lengths, ks)
    want = nominal_pair_clearance(
        own_a, own_b, con_a, con_b, lengths, np.repeat(ks, c), np.tile(np.arange(c, dtype=np.intp), ks.size)
    ).reshape(ks.size, c)
    assert got.shape == (ks.size, c)
    assert np.array_equal(got, want)


@settings(max_examples=200, deadline=None)
@given(
    st.lists(
        st.one_of(st.floats(allow_nan=True, allow_infinity=True), st.sampled_from([0.0, -0.0, 1e308, -1e308, 5e-324])),
        min_size=2,
        max_size=40,
    )
)
def test_box_midpoints_are_the_means_floats(values: list[float]) -> None:
    x = np.asarray(values[: len(values) // 2 * 2], dtype=np.float64).reshape(-1, 1, 2)
    x = np.concatenate([x, x[::-1]], axis=1)  # (n, 2, 2): two windows, the second of other boxes
    with np.errstate(all="ignore"):
        got, want = box_mid(x), x.mean(axis=-1)
    assert np.array_equal(got, want, equal_nan=True)
    assert np.array_equal(np.signbit(got), np.signbit(want))


def _reference_min(px: np.ndarray, py: np.ndarray, vx: np.ndarray, vy: np.ndarray, lengths: Any) -> np.ndarray:
    """nominal_min written plainly (np.clip, ndarray.min): what its fewer array calls must equal."""
    with np.errstate(all="ignore"):
        vv = vx * vx + vy * vy
        t = np.zeros_like(vv)
        np.divide(-(px * vx + py * vy), vv, out=t, where=vv > 0.0)
        t = np.clip(t, 0.0, np.asarray(lengths, dtype=np.float64))
        d = np.hypot(px + vx * t, py + vy * t)
    d[~np.isfinite(d)] = 0.0
    out: np.ndarray = d.min(axis=1)
    return out


@settings(max_examples=300, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), p=st.integers(1, 30), w=st.integers(1, 7), as_list=st.booleans())
def test_nominal_min_is_the_plain_formulas_floats(seed: int, p: int, w: int, as_list: bool) -> None:
    rng = np.random.default_rng(seed)
    args = [rng.normal(0.0, rng.choice([1e-3, 5.0, 3000.0, 1e300]), (p, w)) for _ in range(4)]
    for arr in args:
        arr[rng.random(arr.shape) < 0.05] = rng.choice([np.nan, np.inf, -np.inf, 0.0, -0.0, 5e-324])
    args[2][rng.random(p) < 0.2] = 0.0  # no relative velocity in x
    lengths = [float(x) for x in rng.uniform(10.0, 120.0, w)]
    px, py, vx, vy = args
    want = _reference_min(px.copy(), py.copy(), vx.copy(), vy.copy(), lengths)
    got = nominal_min(px.copy(), py.copy(), vx.copy(), vy.copy(), lengths if as_list else tuple(lengths))
    assert np.array_equal(got, want)
    assert np.array_equal(np.signbit(got), np.signbit(want))


@given(st.lists(st.sampled_from([0.0, 50.0, 99.9, 100.0, 150.0, np.inf, -np.inf, np.nan]), min_size=1, max_size=12))
def test_the_pick_is_the_first_with_enough_else_the_first_largest(values: list[float]) -> None:
    clear = np.asarray(values)
    enough = [i for i, v in enumerate(values) if v >= 100.0]
    assert nominal_pick(clear, 100.0) == (enough[0] if enough else int(np.argmax(clear)))


@given(seed=st.integers(0, 2**32 - 1), k=st.integers(1, 8), c=st.integers(1, 12), w=st.integers(1, 7))
def test_pairs_gathered_by_rows_are_the_coordinate_gathers_floats(seed: int, k: int, c: int, w: int) -> None:
    rng = np.random.default_rng(seed)
    own_a, own_b = rng.normal(0.0, 5.0, (k, w, 2)), rng.normal(0.0, 3000.0, (k, w, 2))
    con_a, con_b = rng.normal(0.0, 5.0, (c, w, 2)), rng.normal(0.0, 3000.0, (c, w, 2))
    for arr in (own_a, own_b, con_a, con_b):
        arr[rng.random(arr.shape) < 0.03] = rng.choice([np.nan, np.inf, -np.inf, 0.0, -0.0])
    lengths = tuple(float(x) for x in rng.uniform(10.0, 120.0, w))
    n = int(rng.integers(1, 3 * k * c))
    k_of = np.sort(rng.integers(0, k, n)).astype(np.intp)
    c_of = rng.integers(0, c, n).astype(np.intp)
    with np.errstate(all="ignore"):
        want = _reference_min(
            own_b[k_of, :, 0] - con_b[c_of, :, 0],
            own_b[k_of, :, 1] - con_b[c_of, :, 1],
            own_a[k_of, :, 0] - con_a[c_of, :, 0],
            own_a[k_of, :, 1] - con_a[c_of, :, 1],
            lengths,
        )
    assert np.array_equal(nominal_pair_clearance(own_a, own_b, con_a, con_b, lengths, k_of, c_of), want)


def test_the_ais_columns_measured_are_the_unproven_ones_below_m_ais(monkeypatch: pytest.MonkeyPatch) -> None:
    """TrafficEngine._unproven_ais_cols (the batched AIS part) reads only the AIS half of a boat's row: the
    very columns of _unproven_cols below m_ais."""
    original = TrafficEngine._unproven_ais_cols
    seen = {"calls": 0, "cols": 0}

    def spy(g: Any, batch: Any, r: int, b: Any) -> np.ndarray:
        got = original(g, batch, r, b)
        full = TrafficEngine._unproven_cols(g, batch, r, b)
        np.testing.assert_array_equal(got, full[full < g.m_ais])
        seen["calls"] += 1
        seen["cols"] += got.size
        return got

    monkeypatch.setattr(TrafficEngine, "_unproven_ais_cols", staticmethod(spy))
    for seed in range(24):
        eng = TrafficEngine(EngineParams(period_s=60.0, heard_s=0.0))
        _crowd(eng, seed, 100.0)
        eng.cycle(100.0)
    assert seen["calls"] > 20, seen
    assert seen["cols"] > 20, seen


def test_the_fleet_columns_measured_are_the_unproven_ones_from_m_ais(monkeypatch: pytest.MonkeyPatch) -> None:
    """The batched fallback measures against _unproven_cols in two parts: the fleet columns from the fleet half
    of the row (TrafficEngine._unproven_fleet_cols) and the AIS columns _nominal_ais kept, which are still
    those of the row when the boat falls back (settled in _batched)."""
    original = TrafficEngine._unproven_fleet_cols
    seen = {"calls": 0, "cols": 0, "kept": 0}

    def spy(g: Any, batch: Any, r: int, b: Any) -> np.ndarray:
        got = original(g, batch, r, b)
        full = TrafficEngine._unproven_cols(g, batch, r, b)
        np.testing.assert_array_equal(got, full[full >= g.m_ais])
        assert got.dtype == np.intp
        kept = batch.nominal_cols.get(r)
        if kept is not None:
            np.testing.assert_array_equal(kept, full[full < g.m_ais])
            seen["kept"] += 1
        seen["calls"] += 1
        seen["cols"] += got.size
        return got

    monkeypatch.setattr(TrafficEngine, "_unproven_fleet_cols", staticmethod(spy))
    for seed in range(24):
        eng = TrafficEngine(EngineParams(period_s=60.0, heard_s=0.0))
        _crowd(eng, seed, 100.0)
        eng.cycle(100.0)
    assert seen["calls"] > 20, seen
    assert seen["cols"] > 20, seen
    assert seen["kept"] > 20, seen


def _same_bits(x: np.ndarray, y: np.ndarray) -> bool:
    return x.shape == y.shape and np.array_equal(x.view(np.int64), y.view(np.int64))


@given(
    seed=st.integers(0, 2**32 - 1),
    m=st.integers(1, 40),
    slack_s=st.sampled_from([0.0, 20.0, 60.0]),
    bad=st.booleans(),
    asks=st.lists(st.lists(st.integers(0, 39), max_size=12), max_size=5),
)
def test_contacts_computed_on_demand_are_the_whole_tables_floats(
    seed: int, m: int, slack_s: float, bad: bool, asks: list[list[int]]
) -> None:
    """NominalContacts computes a contact's midpoints and chords when first asked, a few at a time: each row the
    very bits of the whole table computed at once (box_mid, nominal_chords, slack_chords), whatever was asked
    before, in any order, with repeats; non-finite and huge boxes (no chord bound) included."""
    rng = np.random.default_rng(seed)
    mid_a, mid_b = _trajectories(rng, m, 20_000.0)
    half_a, half_b = rng.uniform(0.0, 2.0, mid_a.shape), rng.uniform(0.0, 300.0, mid_b.shape)
    a = np.stack([mid_a - half_a, mid_a + half_a], axis=-1)
    b = np.stack([mid_b - half_b, mid_b + half_b], axis=-1)
    if bad:
        b[rng.random(b.shape) < 0.05] = rng.choice([np.nan, np.inf, -np.inf, 10 * NOMINAL_BOUND_M])
    slack = nominal_slack(STARTS, slack_s)
    want_a, want_b = box_mid(a), box_mid(b)
    want = slack_chords(nominal_chords(want_a, want_b, STARTS, LENGTHS), want_a, slack)
    con = NominalContacts(a, b, STARTS, LENGTHS, slack)
    assert con.chords.span_s == want.span_s
    done: set[int] = set()
    for ask in [*asks, list(range(m))]:
        cols = np.array([c for c in ask if c < m], dtype=np.intp)
        con.fill(cols)
        done.update(cols.tolist())
        rows = np.array(sorted(done), dtype=np.intp)
        assert _same_bits(con.mid_a[rows], want_a[rows])
        assert _same_bits(con.mid_b[rows], want_b[rows])
        names = ("x0", "y0", "vx", "vy", "dev") + (("run",) if slack is not None else ())
        for name in names:
            assert _same_bits(getattr(con.chords, name)[rows], getattr(want, name)[rows]), name
    assert con.chords.run_cap_s == want.run_cap_s


def test_the_rows_measured_ahead_are_those_unproven_against_the_ais_contacts(monkeypatch: pytest.MonkeyPatch) -> None:
    """TrafficEngine._nominal_ais measures ahead the later rows whose line, anchor and escape courses are all
    unproven against the AIS contacts, read from _batched's per-row flags: the rows of the verdicts themselves."""
    original = TrafficEngine._nominal_ais
    seen = {"calls": 0, "ahead": 0}

    def spy(self: TrafficEngine, g: Any, batch: Any, r: int) -> None:
        want = {r} | {
            q
            for q in range(r + 1, len(batch.boats))
            if q not in batch.nominal_ais
            and q in batch.ok_anchor_ais
            and not batch.ok_anchor_ais[q].all()
            and not batch.ok_line[q, : g.m_ais].all()
            and (q not in batch.escape or not batch.escape[q][3].any())
        }
        before = set(batch.nominal_ais)
        original(self, g, batch, r)
        assert set(batch.nominal_ais) - before == want
        seen["calls"] += 1
        seen["ahead"] += len(want) - 1

    monkeypatch.setattr(TrafficEngine, "_nominal_ais", spy)
    for seed in range(24):
        eng = TrafficEngine(EngineParams(period_s=60.0, heard_s=0.0))
        _crowd(eng, seed, 100.0)
        eng.cycle(100.0)
    assert seen["calls"] > 5, seen
    assert seen["ahead"] > 5, seen


def _chords_plain(mid_a: np.ndarray, mid_b: np.ndarray, starts: tuple[float, ...], lengths: tuple[float, ...]) -> Any:
    """nominal_chords' formulas window by window, each end point's distance and maximum one row at a time."""
    n = mid_a.shape[0]
    g0, span = np.asarray(starts), np.asarray(lengths)
    tau0 = g0 - g0[0]
    tau1 = tau0 + span
    last = float(tau1[-1])
    with np.errstate(all="ignore"):
        ends = mid_b + mid_a * span[:, None]
        x0, y0 = mid_b[:, 0, 0].copy(), mid_b[:, 0, 1].copy()
        vx = (ends[:, -1, 0] - x0) / last if last > 0.0 else np.zeros(n)
        vy = (ends[:, -1, 1] - y0) / last if last > 0.0 else np.zeros(n)
        dev = np.zeros(n)
        for pts, tau in ((mid_b, tau0), (ends, tau1)):
            ex = pts[..., 0] - (x0[:, None] + tau[None] * vx[:, None])
            ey = pts[..., 1] - (y0[:, None] + tau[None] * vy[:, None])
            np.maximum(dev, np.hypot(ex, ey).max(axis=1), out=dev)
        size = np.maximum(np.abs(mid_b).max(axis=(1, 2)), np.abs(ends).max(axis=(1, 2)))
    usable = (size <= NOMINAL_BOUND_M) & np.isfinite(dev)
    return x0, y0, vx, vy, np.where(usable, dev, np.inf)


@given(seed=st.integers(0, 2**32 - 1), n=st.integers(1, 30), bad=st.booleans(), still=st.booleans())
def test_chords_are_the_window_by_window_formulas_floats(seed: int, n: int, bad: bool, still: bool) -> None:
    """nominal_chords computes every window's end points at once, trajectories last: the very bits of the
    formulas window by window (non-finite, huge and still midpoints included; one window of no length)."""
    rng = np.random.default_rng(seed)
    mid_a, mid_b = _trajectories(rng, n, 30_000.0)
    if still:
        mid_a[rng.random(n) < 0.5] = 0.0
    if bad:
        for arr in (mid_a, mid_b):
            arr[rng.random(arr.shape) < 0.04] = rng.choice([np.nan, np.inf, -np.inf, -0.0, 10 * NOMINAL_BOUND_M])
    for starts, lengths in ((STARTS, LENGTHS), ((5.0,), (0.0,)), ((0.0,), (60.0,))):
        w = len(starts)
        got = nominal_chords(mid_a[:, :w], mid_b[:, :w], starts, lengths)
        want = _chords_plain(mid_a[:, :w], mid_b[:, :w], starts, lengths)
        for name, x in zip(("x0", "y0", "vx", "vy", "dev"), want, strict=True):
            assert _same_bits(getattr(got, name), x), name
        # The slack's growth of dev (slack_chords): the largest velocity offset along each contact's row.
        slack = nominal_slack(starts, 45.0)
        assert slack is not None
        with np.errstate(all="ignore"):
            off = np.hypot(mid_a[:, :w, 0] - got.vx[:, None], mid_a[:, :w, 1] - got.vy[:, None]).max(axis=1)
            dev = got.dev + slack.cap_s * off
        dev[~np.isfinite(dev)] = np.inf
        assert _same_bits(slack_chords(got, mid_a[:, :w], slack).dev, dev)
