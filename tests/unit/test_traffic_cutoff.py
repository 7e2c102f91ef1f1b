"""The cut-off of a group's contacts (common/traffic/cutoff.py, docs/traffic.md §3.11.c): derived per cycle
from bounds that hold, so a contact is left out only when its boxes cannot meet the group's."""

from __future__ import annotations

import dataclasses
import math
from typing import Any

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from common.ais.boxes import ContactBoxes
from common.geodesy import RHO_M
from common.traffic import EngineParams, TrafficEngine
from common.traffic import engine as engine_mod
from common.traffic.cutoff import Cutoff, gc_m, unit_vectors
from common.traffic.openwater import OpenWater
from tests.unit.test_traffic_engine import ais, mission, status


def _head_on(eng: TrafficEngine, apart_m: float) -> None:
    """Two boats without a known wind (boxed at the rated wind's 41 m/s: 25 km in the horizon) ``apart_m``
    apart sailing at each other, and a third boat 300 km away in a known wind."""
    for bid, x, course, end in (("b2", 0.0, 90.0, 40_000.0), ("b3", apart_m, 270.0, apart_m - 40_000.0)):
        eng.on_mission(mission(bid, ((x, 0.0), (end, 0.0))))
        assert eng.on_status(status(100.0, x, 0.0, boat_id=bid, heading_deg=course, cog_deg=course)) == ""
    eng.on_mission(mission("b4", ((300_000.0, 0.0), (303_000.0, 0.0))))
    assert eng.on_status(status(100.0, 300_000.0, 0.0, boat_id="b4")) == ""
    eng.on_wind("b4", 100.0, 0.0, 5.0)


@pytest.mark.parametrize("open_water", [True, False])
def test_two_boats_without_wind_30_km_apart_in_groups_of_their_own_are_each_others_contacts(open_water: bool) -> None:
    """Each boat its own group (cluster_m 10 km): a fixed 25 km cut-off left each out of the other's proofs
    and proved both lines, though their boxes meet (18 km each in the horizon)."""
    eng = TrafficEngine(EngineParams(heard_s=0.0, cluster_m=10_000.0))
    eng.open_water = open_water
    _head_on(eng, 30_000.0)
    groups, _ = eng.groups(sorted(eng.boats.values(), key=lambda b: b.boat_id))
    assert [[b.boat_id for b in g] for g in groups] == [["b2"], ["b3"], ["b4"]]
    verdicts = {v.boat_id: v for v in eng.cycle(100.0).verdicts}
    assert not all(verdicts[b].action == "normal" and verdicts[b].proven_safe for b in ("b2", "b3"))
    assert verdicts["b4"].action == "normal"
    assert verdicts["b4"].proven_safe


def test_a_boat_without_wind_against_a_fast_ship_30_km_away_is_not_proven() -> None:
    """A class A ship at 24 m/s heading for a boat without a known wind 30 km away: their boxes meet within
    the horizon (14.4 km + 18 km), so its line is not proven (a fixed 25 km range left the ship out)."""
    for open_water in (True, False):
        eng = TrafficEngine(EngineParams(heard_s=0.0))
        eng.open_water = open_water
        eng.on_mission(mission("b2", ((0.0, 0.0), (40_000.0, 0.0))))
        assert eng.on_status(status(100.0, 0.0, 0.0, boat_id="b2")) == ""
        eng.ingest_nmea(ais(244000001, 30_000.0, 0.0, 270.0, 24.0, 100.0), 100.0)
        (v,) = eng.cycle(100.0).verdicts
        assert not (v.action == "normal" and v.proven_safe), v
        assert 244000001 in v.threats
        # The same ship going away is no threat: the cut-off keeps it, the proofs clear it.
        eng2 = TrafficEngine(EngineParams(heard_s=0.0))
        eng2.open_water = open_water
        eng2.on_mission(mission("b2", ((0.0, 0.0), (40_000.0, 0.0))))
        assert eng2.on_status(status(100.0, 0.0, 0.0, boat_id="b2")) == ""
        eng2.ingest_nmea(ais(244000001, 30_000.0, 0.0, 90.0, 24.0, 100.0), 100.0)
        (v2,) = eng2.cycle(100.0).verdicts
        assert v2.action == "normal", v2
        assert v2.proven_safe, v2


def test_gc_m_equals_the_haversine_distance() -> None:
    rng = np.random.default_rng(3)
    ll = np.stack([rng.uniform(-math.pi, math.pi, 200), rng.uniform(-1.4, 1.4, 200)], axis=-1)
    got = gc_m(unit_vectors(ll[:1]), unit_vectors(ll))[0]
    lon0, lat0 = ll[0]
    dl, dp = ll[:, 0] - lon0, ll[:, 1] - lat0
    a = np.sin(dp / 2) ** 2 + math.cos(lat0) * np.cos(ll[:, 1]) * np.sin(dl / 2) ** 2
    want = 2 * RHO_M * np.arcsin(np.sqrt(a))
    assert np.allclose(got, want, rtol=1e-9, atol=0.2)


def _uncut(mp: pytest.MonkeyPatch) -> None:
    """The cycle without a cut-off: every fleet boat a candidate contact of every group (its own ``_group``
    still keeps those whose reach squares are near), every AIS contact boxed in every group."""
    of = Cutoff.of

    def uncut_of(ow: OpenWater, lat_hi_rad: float) -> Cutoff:
        return dataclasses.replace(of(ow, lat_hi_rad), radius_m=math.inf)

    mp.setattr(Cutoff, "of", staticmethod(uncut_of))


Boat = tuple[float, float, float, tuple[float, float] | None]
Ship = tuple[float, float, float, float, float]
_XY = st.floats(-45_000.0, 45_000.0)
_BOAT = st.tuples(
    _XY,
    _XY,
    st.sampled_from([0.0, 45.0, 90.0, 135.0, 180.0, 225.0, 270.0, 315.0]),
    st.none() | st.tuples(st.floats(0.0, 359.0), st.floats(2.0, 12.0)),
)
_SHIP = st.tuples(
    st.floats(-70_000.0, 70_000.0),
    st.floats(-70_000.0, 70_000.0),
    st.floats(0.0, 359.0),
    st.floats(0.0, 25.0),
    st.sampled_from([0.0, 30.0, 200.0]),
)


def _feed(eng: TrafficEngine, boats: list[Boat], ships: list[Ship], t: float) -> None:
    """Boats (some without a known wind) and AIS contacts (up to 25 m/s, some fixes old) within ~140 km."""
    for n, (x, y, course, wind) in enumerate(boats):
        bid = f"b{n + 2}"
        rad = math.radians(90.0 - course)
        if t == 100.0:
            eng.on_mission(mission(bid, ((x, y), (x + 40_000.0 * math.cos(rad), y + 40_000.0 * math.sin(rad)))))
        dx, dy = (t - 100.0) * 3.0 * math.cos(rad), (t - 100.0) * 3.0 * math.sin(rad)
        assert eng.on_status(status(t, x + dx, y + dy, boat_id=bid, heading_deg=course, cog_deg=course)) == ""
        if wind is not None:
            eng.on_wind(bid, t, *wind)
    for m, (x, y, cog, sog, age) in enumerate(ships):
        rad = math.radians(90.0 - cog)
        dx, dy = (t - 100.0) * sog * math.cos(rad), (t - 100.0) * sog * math.sin(rad)
        eng.ingest_nmea(ais(244000100 + m, x + dx, y + dy, cog, sog, t - age), t - age)


def _verdicts(eng: TrafficEngine, t: float) -> dict[str, tuple[object, ...]]:
    return {
        v.boat_id: (v.action, v.proven_safe, v.evade_course_deg, v.anchor_until, tuple(sorted(v.threats)))
        for v in eng.cycle(t).verdicts
    }


@settings(max_examples=30, deadline=None)
@given(
    boats=st.lists(_BOAT, min_size=1, max_size=6),
    ships=st.lists(_SHIP, max_size=6),
    cluster_m=st.sampled_from([8_000.0, 20_000.0, 40_000.0]),
    open_water=st.booleans(),
)
def test_the_cut_off_changes_no_verdict_of_the_cycle_without_it(
    boats: list[Boat], ships: list[Ship], cluster_m: float, open_water: bool
) -> None:
    """On random fleets among AIS traffic, over two cycles: the verdicts with the cut-off are those without
    it (every contact it left out had boxes apart from the group's boats', which the kernel proves)."""
    got = []
    for cut in (True, False):
        with pytest.MonkeyPatch.context() as mp:
            if not cut:
                _uncut(mp)
            eng = TrafficEngine(EngineParams(heard_s=0.0, cluster_m=cluster_m))
            eng.open_water = open_water
            runs = []
            for t in (100.0, 160.0):
                _feed(eng, boats, ships, t)
                runs.append(_verdicts(eng, t))
            got.append(runs)
    assert got[0] == got[1]


def test_the_uncut_cycle_keeps_every_contact() -> None:
    """The reference above really is without a cut-off: a ship 400 km away is boxed in the boat's group."""
    seen: list[int] = []
    real = getattr(engine_mod, "frame_boxes")  # noqa: B009 - the engine's own name, to spy on

    def spy(*args: Any, **kw: Any) -> ContactBoxes:
        out: ContactBoxes = real(*args, **kw)
        seen.append(int(out.mmsi.size))
        return out

    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(engine_mod, "frame_boxes", spy)
        for cut, want in ((True, 0), (False, 1)):
            if not cut:
                _uncut(mp)
            seen.clear()
            eng = TrafficEngine(EngineParams(heard_s=0.0))
            eng.on_mission(mission("b2", ((0.0, 0.0), (40_000.0, 0.0))))
            assert eng.on_status(status(100.0, 0.0, 0.0, boat_id="b2")) == ""
            eng.on_wind("b2", 100.0, 0.0, 5.0)
            eng.ingest_nmea(ais(244000001, 400_000.0, 0.0, 270.0, 10.0, 100.0), 100.0)
            eng.open_water = False
            eng.cycle(100.0)
            assert seen[-1] == want  # the group's boxes (the cycle's frame's come first)


@settings(max_examples=20, deadline=None)
@given(boats=st.lists(_BOAT, min_size=1, max_size=8), ships=st.lists(_SHIP, min_size=1, max_size=8))
def test_the_bounds_hold_the_engines_reach_squares_and_contact_boxes(boats: list[Boat], ships: list[Ship]) -> None:
    """Cutoff.half bounds the engine's own reach-square half width (``_reach_half`` from ``_reach_of``) of every
    fleet boat in a group's frame, and every AIS contact's box over the horizon (``frame_boxes``), grown by
    its safety distance at the engine's own radius, lies within E + D per axis of its first fix, its safety
    distance within the bound."""
    from common.ais.boxes import fix_table, frame_boxes
    from common.geodesy import enu_from_lonlat
    from common.traffic.openwater import window_max_s
    from common.traffic.reach import time_grid

    eng = TrafficEngine(EngineParams(heard_s=0.0))
    _feed(eng, boats, ships, 100.0)
    p = eng.params
    t = 100.0
    fleet = sorted(eng.boats.values(), key=lambda b: b.boat_id)
    grid = time_grid(p)
    frame = eng.frame_for(fleet[:1])
    ow = OpenWater.of(p, t, fleet, [eng._wind(b)[1] for b in fleet], window_max_s(grid))
    cut = Cutoff.of(ow, abs(frame.origin[1]))
    rch = eng._reach_of(fleet, frame, t)
    dts, vs, winds = (np.array([v[i] for v in rch.rows], dtype=np.float64) for i in (4, 2, 1))
    ks = np.asarray(rch.k, dtype=np.float64)
    cs = np.nextafter(np.nextafter((2.0 * p.own_extent_m + p.margin_m) * 1.00562, np.inf) * ks, np.inf)
    half = eng._reach_half(t, fleet, dts, vs, winds, ks, np.asarray(rch.eps), cs.tolist(), grid)
    assert np.all(half <= cut.half), (half, cut.half)
    # The contacts.
    fixes = fix_table(eng.table, t_s=t, params=p.box_params)
    boxes = frame_boxes(fixes, frame=frame, horizon_s=p.horizon_s)
    rho = gc_m(unit_vectors(np.array([frame.origin])), fixes.unit)[0]
    e, first, d, safety = cut._fix_extents(fixes, rho, abs(frame.origin[1]))
    pos = enu_from_lonlat(frame.origin, fixes.lonlat).reshape(-1, 2)
    own_radius = max(
        math.hypot(x, y) + v[2] * (v[4] + p.horizon_s) for (x, y), v in zip(rch.xy.tolist(), rch.rows, strict=True)
    )
    assert own_radius <= cut.own_radius_m
    s_eng = boxes.safety_m(p.own_extent_m, p.margin_m, own_radius)
    h = p.horizon_s
    for m, mmsi in enumerate(boxes.mmsi.tolist()):
        c = next(n for n, x in enumerate(fixes.mmsi.tolist()) if x == mmsi)
        rows = np.flatnonzero(fixes.owner == c)
        lo = np.minimum(boxes.b[m, :, 0], boxes.b[m, :, 0] + h * boxes.a[m, :, 0])
        hi = np.maximum(boxes.b[m, :, 1], boxes.b[m, :, 1] + h * boxes.a[m, :, 1])
        reach = np.maximum(np.abs(lo - pos[first[rows[0]]]), np.abs(hi - pos[first[rows[0]]])).max()
        assert reach <= float((e[rows] + d[rows]).max()), (reach, e[rows], d[rows])
        assert s_eng[m] <= safety[c]


def test_the_distance_bound_of_later_fixes_is_the_one_over_every_fix() -> None:
    """Cutoff._fix_extents takes the length scale of D only for a contact's later fixes (a first fix is at
    distance 0 of itself): the same floats as the formula over every fix, on contacts with one and two fixes."""
    from common.ais.boxes import fix_table
    from common.ais.projection import length_scale
    from common.traffic.cutoff import _ABS_M, _REL, _fin
    from common.traffic.openwater import window_max_s
    from common.traffic.reach import time_grid

    eng = TrafficEngine(EngineParams(heard_s=0.0))
    ships = [(x, -x / 2.0, 30.0 * n, 5.0 + n, 0.0) for n, x in enumerate(np.linspace(-60_000.0, 60_000.0, 9))]
    _feed(eng, [(0.0, 0.0, 90.0, None)], ships, 100.0)
    fixes = fix_table(eng.table, t_s=100.0, params=eng.params.box_params)
    # Every other contact gets a second fix 0.5-5 km from its first (its rows adjacent, the first first).
    rows = np.repeat(np.arange(fixes.owner.size), np.where(np.arange(fixes.owner.size) % 2 == 0, 2, 1))
    second = np.zeros(rows.size, dtype=bool)
    second[1:] = rows[1:] == rows[:-1]
    per_row = {
        f.name: getattr(fixes, f.name)[rows]
        for f in dataclasses.fields(fixes)
        if isinstance(getattr(fixes, f.name), np.ndarray)
        and getattr(fixes, f.name).shape[:1] == fixes.owner.shape
        and f.name not in ("mmsi", "extent_m")
    }
    shift = np.where(second, np.linspace(0.5e3, 5e3, rows.size) / RHO_M, 0.0)
    per_row["lonlat"] = per_row["lonlat"] + shift[:, None]
    per_row["unit"] = unit_vectors(per_row["lonlat"])
    two = dataclasses.replace(fixes, **per_row)
    assert second.any()
    assert (~second).any()
    fleet = sorted(eng.boats.values(), key=lambda b: b.boat_id)
    ow = OpenWater.of(eng.params, 100.0, fleet, [eng._wind(b)[1] for b in fleet], window_max_s(time_grid(eng.params)))
    cut = Cutoff.of(ow, 0.0)
    rho = np.linspace(1e3, 9e4, rows.size)
    _, first, d, _ = cut._fix_extents(two, rho, 0.3)
    _, once, first_ref, gc, _, _ = cut._fixed_parts(two)
    assert np.array_equal(first, first_ref)
    assert np.array_equal(once, ~second)
    rho_up = rho * (1.0 + _REL) + _ABS_M
    k_d = length_scale(_fin(rho_up + rho_up[first] + gc)) * (1.0 + _REL)
    want = np.where(first == np.arange(once.size), 0.0, k_d * gc)
    assert np.array_equal(d.view(np.int64), want.view(np.int64))
    assert (d[second] > 0.0).all()
