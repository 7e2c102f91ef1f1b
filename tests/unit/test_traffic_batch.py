"""The batched cycle gives the same verdicts as the straightforward one (each boat proven on its own).

``TrafficEngine(batch_boats=False)`` proves each boat's line, anchor and escape courses on its own, every
fleet boat of the group a contact, each anchor against the fleet's current plans: the cycle as written in
the paper's terms. The batched cycle stacks the boats, settles escape courses window by window, proves the
anchors against the fleet's starting plans and rechecks only re-planned boats, and leaves out fleet boats
beyond reach of a group. Seeded random fleets (small: a few boats meeting each other and AIS traffic, wind
known or not, several cycles so that anchored and evading boats are contacts too) must give identical
verdicts, cycle after cycle.
"""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from common.traffic import EngineParams, TrafficEngine
from common.traffic.nominal import nominal_clearance, nominal_clearance_pairs
from common.traffic.proofs import RowNames
from tests.unit.test_traffic_engine import ais, mission, status


def _feed(eng: TrafficEngine, rng_seed: int, t: float) -> None:
    rng = np.random.default_rng(rng_seed)
    n_boats = int(rng.integers(2, 7))
    spread = float(rng.choice([1500.0, 4000.0, 60_000.0]))  # 60 km: several groups, some boats out of reach
    for i in range(n_boats):
        x, y = rng.uniform(-spread, spread, 2)
        course = rng.uniform(0, 2 * np.pi)
        end = (x + 3000.0 * np.cos(course), y + 3000.0 * np.sin(course))
        cog = float((90.0 - np.degrees(course)) % 360.0)
        bid = f"b{i + 1}"
        eng.on_mission(mission(bid, ((x, y), end)))
        assert (
            eng.on_status(status(t, x, y, boat_id=bid, sog=float(rng.uniform(0.5, 5.0)), heading_deg=cog, cog_deg=cog))
            == ""
        )
        if rng.random() < 0.8:  # some boats without a known wind: boxed by the rated wind
            eng.on_wind(bid, t, float(rng.uniform(0, 360)), float(rng.uniform(2.0, 12.0)))
    for j in range(int(rng.integers(0, 12))):
        x, y = rng.uniform(-spread, spread, 2)
        eng.ingest_nmea(ais(300_000_000 + j, x, y, float(rng.uniform(0, 360)), float(rng.uniform(0, 9)), t - 1.0), t)


def _moved(eng: TrafficEngine, t: float) -> None:
    """Every boat's status again at ``t`` (the next cycle: its avoidance state and plan carry over)."""
    for boat in list(eng.boats.values()):
        st = boat.status
        eng.on_status(st.model_copy(update={"t": t}))


@pytest.mark.parametrize("seed", range(40))
def test_batched_verdicts_equal_the_per_boat_ones(seed: int) -> None:
    params = EngineParams(period_s=60.0)
    batched, reference = TrafficEngine(params), TrafficEngine(params, batch_boats=False)
    for eng in (batched, reference):
        _feed(eng, seed, 100.0)
    for k in range(3):
        t = 100.0 + 60.0 * k
        if k:
            for eng in (batched, reference):
                _moved(eng, t)
        got = batched.cycle(t)
        want = reference.cycle(t)
        assert got.verdicts == want.verdicts
        assert got.stats == want.stats


def test_the_random_fleets_exercise_every_action() -> None:
    """The comparison above is only worth something if the fleets anchor, evade and sail on."""
    seen: dict[str, int] = {}
    for seed in range(40):
        eng = TrafficEngine(EngineParams(period_s=60.0, heard_s=0.0))
        _feed(eng, seed, 100.0)
        for v in eng.cycle(100.0).verdicts:
            key = f"{v.action}/{v.proven_safe}"
            seen[key] = seen.get(key, 0) + 1
    assert {"normal/True", "anchor/True", "evade/True"} <= set(seen), seen
    # Nothing proven: the nominal fallback (an anchor or a course, both unproven).
    assert {"anchor/False", "evade/False"} & set(seen), seen


def _boxes(rng: np.random.Generator, n: int, w: int, spread_m: float) -> tuple[np.ndarray, np.ndarray]:
    centre = rng.uniform(-spread_m, spread_m, (n, 1, 2))
    vel = rng.uniform(-6.0, 6.0, (n, 1, 2))
    half_b = rng.uniform(5.0, 300.0, (n, w, 2))
    half_a = rng.uniform(0.0, 1.5, (n, w, 2))
    b = np.stack([centre - half_b, centre + half_b], axis=-1)
    a = np.stack([vel - half_a, vel + half_a], axis=-1)
    return a, b


@pytest.mark.parametrize("seed", range(4))
def test_windowed_rows_equal_the_full_matrix(seed: int, monkeypatch: pytest.MonkeyPatch) -> None:
    """Above DENSE_PAIRS the proofs run window by window through the pre-filter: ``rows`` (settled early)
    must equal ``matrix(...).all(axis=1)``, and ``matrix`` the AND of every window's collision_free_matrix."""
    from common.collision import collision_free_matrix
    from common.traffic import proofs
    from common.traffic.proofs import WindowedContacts

    monkeypatch.setattr(proofs, "DENSE_PAIRS", 20_000)  # the windowed path on small arrays
    rng = np.random.default_rng(seed)
    lengths = (60.0, 120.0, 120.0, 300.0)
    ca, cb = _boxes(rng, 400, len(lengths), 8000.0)
    oa, ob = _boxes(rng, 120, len(lengths), 8000.0)
    assert oa.shape[0] * ca.shape[0] > proofs.DENSE_PAIRS
    proof = WindowedContacts(ca, cb, lengths, 16.0, 8)
    owners = [int(c) for c in np.asarray(rng.integers(-1, 400, size=oa.shape[0]))]
    cols = np.sort(rng.choice(400, 300, replace=False)).astype(np.intp)
    full = proof.matrix(oa, ob, cols, owners)
    want = np.ones_like(full)
    for w, length in enumerate(lengths):
        want &= collision_free_matrix(oa[:, w], ob[:, w], ca[cols, w], cb[cols, w], length, 16.0, slices=8)
    for r, c in enumerate(owners):
        want[r, cols == c] = True
    assert (full == want).all()
    rows = proof.rows(oa, ob, cols, owners)
    assert (rows == full.all(axis=1)).all()
    assert 0 < rows.sum() < rows.size  # some rows proven, some not: the test can tell them apart


def test_the_per_frame_contact_prefilter_keeps_every_contact_boxes_keeps() -> None:
    """The cycle boxes a group's contacts only among those with a fix within the group's range (great-circle
    distance) or that may come from beyond it (``fix_rows``): the boxes must be those of the whole table."""
    from dataclasses import replace

    from common.ais import ContactTable, LocalFrame
    from common.ais.boxes import BoxParams, fix_rows, fix_table, frame_boxes
    from common.geodesy import distance_m
    from tests.unit.test_ais_obstacles import _line
    from tests.unit.test_traffic_engine import latlon

    rng = np.random.default_rng(5)
    table = ContactTable()
    t = 100.0
    for j in range(300):
        x, y = rng.uniform(-150_000.0, 150_000.0, 2)
        fields = {"msg_type": 1, "mmsi": 300_000_000 + j, "speed": float(rng.uniform(0, 20)), "course": 90.0}
        if j % 3 == 0:
            fields.pop("speed")  # SOG unknown
        assert table.ingest_line(_line(float(x), float(y), **fields), t)
    for j, (x, speed) in enumerate([(-90_000.0, 1022), (120_000.0, 200), (40_000.0, 90)]):  # SAR aircraft
        sar = {"msg_type": 9, "mmsi": 111_227_001 + j, "alt": 150, "speed": speed, "course": 90.0}
        assert table.ingest_line(_line(x, 0.0, **sar), t)
    params = BoxParams()
    mmsi, lonlat, afar = fix_rows(table.values(), t_s=t, params=params)
    assert afar.any()
    assert not afar.all()
    for east, north, range_m in [(0.0, 0.0, 30_000.0), (100_000.0, -50_000.0, 40_000.0), (-140_000.0, 0.0, 5_000.0)]:
        frame = LocalFrame.from_deg(*latlon(east, north))
        p = replace(params, max_range_m=range_m)
        near = distance_m(frame.origin, lonlat) <= range_m * (1.0 + 1e-9) + 1.0
        only = set(mmsi[near | afar].tolist())
        full = table.boxes(t_s=t, frame=frame, horizon_s=600.0, params=p)
        some = table.boxes(t_s=t, frame=frame, horizon_s=600.0, params=p, only_mmsi=only)
        assert len(full) < 300  # the range leaves contacts out: the comparison means something
        assert (full.mmsi == some.mmsi).all()
        assert np.array_equal(full.a, some.a)
        assert np.array_equal(full.b, some.b)
        # The cycle's way: one fix_table for every frame, each frame's range and contacts given to
        # frame_boxes: every field the same as the table's own boxes.
        fixes = fix_table(table.values(), t_s=t, params=params)
        mask = np.zeros(len(fixes), dtype=bool)
        mask[fixes.owner[near | afar]] = True
        within = fixes.within(frame.origin, range_m)  # the cycle's cheaper pre-filter: a superset
        assert (within | ~mask).all()
        assert within.sum() < len(fixes)  # it leaves contacts out too
        cycle_way = frame_boxes(fixes, frame=frame, horizon_s=600.0, max_range_m=range_m, contacts=within)
        for name in full.__dataclass_fields__:
            assert np.array_equal(getattr(full, name), getattr(cycle_way, name), equal_nan=True), name


def _feed_near_and_far(eng: TrafficEngine, rng_seed: int, t: float) -> None:
    """Boats among AIS traffic (a 6 km square) and boats in open water 100-220 km away: alone, or a few
    together (meeting each other, no contact within reach: a boat without a known wind reaches ~27 km), so the
    cycle has groups of every kind."""
    rng = np.random.default_rng(rng_seed)
    spots = [(0.0, 0.0)] + [tuple(rng.uniform((100_000.0, -100_000.0), (220_000.0, 100_000.0))) for _ in range(3)]
    n = 0
    for k, (cx, cy) in enumerate(spots):
        for _ in range(int(rng.integers(1, 4 if k else 5))):
            n += 1
            x, y = cx + rng.uniform(-3000.0, 3000.0), cy + rng.uniform(-3000.0, 3000.0)
            course = rng.uniform(0, 2 * np.pi)
            end = (x + 3000.0 * np.cos(course), y + 3000.0 * np.sin(course))
            cog = float((90.0 - np.degrees(course)) % 360.0)
            bid = f"b{n}"
            eng.on_mission(mission(bid, ((x, y), end)))
            st = status(t, x, y, boat_id=bid, sog=float(rng.uniform(0.5, 5.0)), heading_deg=cog, cog_deg=cog)
            assert eng.on_status(st) == ""
            if rng.random() < 0.8:
                eng.on_wind(bid, t, float(rng.uniform(0, 360)), float(rng.uniform(2.0, 12.0)))
    for j in range(int(rng.integers(3, 15))):
        x, y = rng.uniform(-4000.0, 4000.0, 2)
        eng.ingest_nmea(ais(300_000_000 + j, x, y, float(rng.uniform(0, 360)), float(rng.uniform(0, 9)), t - 1.0), t)


@pytest.mark.parametrize("seed", range(12))
def test_pre_filtered_cycle_equals_the_full_one_near_and_far_from_traffic(
    seed: int, monkeypatch: pytest.MonkeyPatch
) -> None:
    """Boats near and far from traffic: the cycle (each group boxes only the contacts its cut-off keeps,
    boats still on their line keep their batched plans) gives the verdicts of the straightforward cycle
    (``batch_boats=False``) and of a cycle that boxes every contact in every group's frame."""
    import dataclasses
    import math

    import common.traffic.engine as engine_module
    from common.ais.boxes import frame_boxes
    from common.traffic.cutoff import Cutoff

    params = EngineParams(period_s=60.0, heard_s=0.0)
    engines = [TrafficEngine(params), TrafficEngine(params, batch_boats=False), TrafficEngine(params)]
    for eng in engines:
        _feed_near_and_far(eng, seed, 100.0)
    of = Cutoff.of
    boxed: list[int] = []  # contacts boxed per group's frame (the cycle's frame boxes only its snapshot's)

    def counting(*args: object, **kw: object) -> object:
        out = frame_boxes(*args, **kw)  # type: ignore[arg-type]
        boxed.append(len(out))
        return out

    monkeypatch.setattr(engine_module, "frame_boxes", counting)
    for k in range(3):
        t = 100.0 + 60.0 * k
        if k:
            for eng in engines:
                _moved(eng, t)
        results = []
        for n, eng in enumerate(engines):
            if n == 2:  # every contact in every frame (the range test of frame_boxes alone decides)
                monkeypatch.setattr(
                    Cutoff, "of", staticmethod(lambda ow, lat: dataclasses.replace(of(ow, lat), radius_m=math.inf))
                )
            else:
                monkeypatch.setattr(Cutoff, "of", of)
            boxed.clear()
            results.append(eng.cycle(t))
            # Groups near the traffic and groups in open water (nothing boxed): both kinds are compared.
            assert any(boxed), boxed
            assert n == 2 or not all(boxed), boxed
        assert results[0].verdicts == results[1].verdicts == results[2].verdicts
        assert results[0].stats == results[1].stats == results[2].stats
        assert len(results[0].verdicts) == len(engines[0].boats)


def test_the_near_and_far_fleets_sail_on_and_anchor() -> None:
    """The comparison above is only worth something if those fleets both sail on and anchor."""
    seen: set[str] = set()
    for seed in range(12):
        eng = TrafficEngine(EngineParams(period_s=60.0, heard_s=0.0))
        _feed_near_and_far(eng, seed, 100.0)
        seen |= {f"{v.action}/{v.proven_safe}" for v in eng.cycle(100.0).verdicts}
    assert {"normal/True", "anchor/True"} <= seen, seen


def _clearance_broadcast(
    own_a: np.ndarray, own_b: np.ndarray, con_a: np.ndarray, con_b: np.ndarray, lengths: tuple[float, ...]
) -> np.ndarray:
    """The nominal clearance written as one broadcast over (K, C, W, 2): the reference of the pairwise one."""
    with np.errstate(all="ignore"):
        p = own_b.mean(axis=-1)[:, None] - con_b.mean(axis=-1)[None]
        v = own_a.mean(axis=-1)[:, None] - con_a.mean(axis=-1)[None]
        length = np.asarray(lengths, dtype=np.float64)
        vv = (v * v).sum(axis=-1)
        s = np.where(vv > 0.0, -(p * v).sum(axis=-1) / np.where(vv > 0.0, vv, 1.0), 0.0)
        s = np.clip(s, 0.0, length)
        d = np.hypot(*np.moveaxis(p + s[..., None] * v, -1, 0))
    d = np.where(np.isfinite(d), d, 0.0)
    return d.min(axis=(1, 2)) if d.size else np.full(own_a.shape[0], np.inf)


@pytest.mark.parametrize("seed", range(20))
def test_nominal_clearance_pairs_give_the_broadcast_floats(seed: int) -> None:
    """The batched fallback (nominal_clearance_pairs over each boat's own unproven contacts, a minimum of
    minima with the fleet part) must give the floats of the broadcast, bit for bit, non-finite boxes too."""
    rng = np.random.default_rng(seed)
    k, c, w = int(rng.integers(1, 9)), int(rng.integers(0, 12)), 7
    lengths = tuple(float(x) for x in rng.uniform(10.0, 200.0, w))

    def boxes(n: int, scale: float) -> np.ndarray:
        x = np.sort(rng.normal(0.0, scale, (n, w, 2, 2)), axis=-1)
        x[rng.random(x.shape) < 0.02] = rng.choice([np.inf, -np.inf, np.nan])
        return x

    own_a, own_b, con_a, con_b = boxes(k, 5.0), boxes(k, 3000.0), boxes(c, 5.0), boxes(c, 3000.0)
    want = _clearance_broadcast(own_a, own_b, con_a, con_b, lengths)
    np.testing.assert_array_equal(nominal_clearance(own_a, own_b, con_a, con_b, lengths), want)
    # Per trajectory a subset of the contacts: the pairwise call against the broadcast of that subset.
    subsets = [np.flatnonzero(rng.random(c) < 0.5).astype(np.intp) for _ in range(k)]
    got = nominal_clearance_pairs(
        own_a.mean(axis=-1),
        own_b.mean(axis=-1),
        con_a.mean(axis=-1),
        con_b.mean(axis=-1),
        lengths,
        np.concatenate([np.full(s.size, i, dtype=np.intp) for i, s in enumerate(subsets)]),
        np.concatenate(subsets),
        k,
    )
    for i, s in enumerate(subsets):
        ref = _clearance_broadcast(own_a[i : i + 1], own_b[i : i + 1], con_a[s], con_b[s], lengths)
        assert got[i] == ref[0] or (s.size == 0 and got[i] == np.inf), (i, got[i], ref[0])


@given(
    seed=st.integers(0, 2**32 - 1),
    rows=st.integers(0, 6),
    cols=st.integers(0, 40),
    proven=st.sampled_from([0.0, 0.5, 0.9, 1.0]),
)
def test_row_names_are_each_rows_names(seed: int, rows: int, cols: int, proven: float) -> None:
    # The threats of every row at once (RowNames) are those of the row alone (_names): ascending, each MMSI
    # once (contacts of one MMSI repeated), the columns without a nameable MMSI (-1) left out.
    rng = np.random.default_rng(seed)
    ok = rng.random((rows, cols)) < proven
    mmsi = TrafficEngine._nameable(
        [int(m) if m > 0 else None for m in rng.choice([-1, 7, 123456789, 999999999, 2**31, 0, 42], size=cols)], 0
    )
    names = RowNames.of(ok, mmsi)
    got = [names.row(r) for r in range(rows)]
    assert got == [TrafficEngine._names(~ok[r], mmsi) for r in range(rows)]
    assert all(type(m) is int for names in got for m in names)
