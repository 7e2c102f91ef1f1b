"""The cycle's groups (common/traffic/grouping.py, TrafficEngine.groups): every boat within cluster_m of its
group's frame origin, every boat in exactly one group, a deterministic order; the bench's typical fleet gives
its boats near traffic one group; and the verdicts of fleets grouped that way equal the reference cycle's."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import example, given
from hypothesis import strategies as st

from common.errors import InvalidArgumentError
from common.geodesy import distance_m, lonlat_from_enu
from common.messages import BoatStatus
from common.traffic import EngineParams, TrafficEngine
from common.traffic.grouping import GAP_FRACTION, frames_of, partition
from tests.unit.test_openwater import _count_fast_path
from tests.unit.test_traffic_batch import _moved
from tests.unit.test_traffic_engine import ais, mission, status


def _check_partition(xy: np.ndarray, radius: float, groups: list[np.ndarray]) -> None:
    every = np.concatenate(groups) if groups else np.zeros(0, dtype=np.intp)
    assert np.array_equal(np.sort(every), np.arange(xy.shape[0]))  # each point in exactly one group
    assert [int(g[0]) for g in groups] == sorted(int(g[0]) for g in groups)
    for g in groups:
        assert g.size
        assert np.all(np.diff(g) > 0)
        centre = xy[g].sum(axis=0) / g.size
        far = float(np.hypot(*(xy[g] - centre).T).max())
        assert far <= radius * (1.0 + 1e-9) + 1e-9 * float(np.abs(xy[g]).max(initial=0.0)), (far, radius)


_clusters = st.lists(
    st.tuples(
        st.floats(-300_000.0, 300_000.0),
        st.floats(-300_000.0, 300_000.0),
        st.sampled_from([0.0, 10.0, 3_000.0, 30_000.0, 90_000.0]),
        st.integers(1, 40),
    ),
    min_size=0,
    max_size=6,
)


@given(clusters=_clusters, radius=st.sampled_from([1e-3, 500.0, 20_000.0, 40_000.0]), seed=st.integers(0, 2**16))
@example(clusters=[(0.0, 0.0, 0.0, 5)], radius=1e-3, seed=0)  # coincident points: one group
@example(clusters=[(1e5, 0.0, 1e-6, 30)], radius=1e-9 * 1e5, seed=0)  # spread near the coordinates' ulp
def test_partition_keeps_every_point_within_the_radius_of_its_group(
    clusters: list[tuple[float, float, float, int]], radius: float, seed: int
) -> None:
    rng = np.random.default_rng(seed)
    xy = np.concatenate(
        [np.array([[x, y]]) + rng.uniform(-s, s, (n, 2)) for x, y, s, n in clusters] or [np.zeros((0, 2))]
    )
    groups = partition(xy, radius)
    _check_partition(xy, radius, groups)
    again = partition(xy.copy(), radius)
    assert len(again) == len(groups)
    assert all(np.array_equal(a, b) for a, b in zip(again, groups, strict=True))


def test_partition_keeps_a_cluster_whole_and_cuts_across_open_water() -> None:
    """A square of boats (50 km wide: within 40 km of its middle) lying across where fixed 40 km cells would
    cut it is one group; with boats beyond a strip of open water wider than GAP_FRACTION of the radius (too
    far for one group) the cut runs along that strip; boats across a narrower strip, all within the radius of
    their mean, stay one group."""
    rng = np.random.default_rng(3)
    square = rng.uniform(-25_000.0, 25_000.0, (20, 2))
    assert [g.tolist() for g in partition(square, 40_000.0)] == [list(range(20))]
    gap = GAP_FRACTION * 40_000.0
    beyond = np.array([[25_000.0 + gap + 20_000.0, 0.0], [25_000.0 + gap + 24_000.0, 2000.0]])
    groups = partition(np.concatenate([square, beyond]), 40_000.0)
    assert [g.tolist() for g in groups] == [list(range(20)), [20, 21]]
    pair = np.array([[0.0, 0.0], [30_000.0, 0.0]])  # a 30 km strip, both 15 km from their mean: one group
    assert [g.tolist() for g in partition(pair, 40_000.0)] == [[0, 1]]


@pytest.mark.parametrize(
    ("xy", "radius"), [(np.zeros((3, 3)), 1.0), (np.array([[0.0, np.nan]]), 1.0), (np.zeros((1, 2)), 0.0)]
)
def test_partition_names_a_bad_argument(xy: np.ndarray, radius: float) -> None:
    with pytest.raises(InvalidArgumentError):
        partition(xy, radius)


def _boat(n: int, lat: float, lon: float) -> BoatStatus:
    return status(100.0, boat_id=f"b{n:03d}").model_copy(update={"lat_deg": lat, "lon_deg": lon, "mmsi": None})


@given(
    centre=st.tuples(st.floats(-75.0, 75.0), st.floats(-180.0, 180.0)),
    clusters=_clusters,
    cluster_m=st.sampled_from([5_000.0, 40_000.0, 150_000.0]),
    seed=st.integers(0, 2**16),
)
@example(centre=(0.0, 179.9), clusters=[(0.0, 0.0, 90_000.0, 30)], cluster_m=40_000.0, seed=1)  # antimeridian
@example(centre=(75.0, 0.0), clusters=[(0.0, 0.0, 90_000.0, 30), (300_000.0, 0.0, 0.0, 2)], cluster_m=40e3, seed=2)
def test_every_boat_lies_within_cluster_m_of_its_groups_frame_origin(
    centre: tuple[float, float], clusters: list[tuple[float, float, float, int]], cluster_m: float, seed: int
) -> None:
    rng = np.random.default_rng(seed)
    origin = (math.radians(centre[1]), math.radians(centre[0]))
    eng = TrafficEngine(EngineParams(cluster_m=cluster_m))
    n = 0
    for x, y, s, count in clusters:
        for dx, dy in rng.uniform(-s, s, (count, 2)) if s else np.zeros((count, 2)):
            lon, lat = lonlat_from_enu(origin, np.array([x + dx, y + dy]))
            assert eng.on_status(_boat(n, math.degrees(float(lat)), math.degrees(float(lon)))) == ""
            n += 1
    mine = sorted(eng.boats.values(), key=lambda b: b.boat_id)
    groups, frames = eng.groups(mine)
    assert sorted(b.boat_id for g in groups for b in g) == [b.boat_id for b in mine]  # exactly once each
    order = {b.boat_id: k for k, b in enumerate(mine)}
    assert [order[g[0].boat_id] for g in groups] == sorted(order[g[0].boat_id] for g in groups)
    for g, frame in zip(groups, frames, strict=True):
        assert [order[b.boat_id] for b in g] == sorted(order[b.boat_id] for b in g)
        assert frame == eng.frame_for(g)
        for b in g:
            point = (math.radians(b.status.lon_deg), math.radians(b.status.lat_deg))
            assert distance_m(frame.origin, point) <= cluster_m * (1.0 + 1e-9)
    again = eng.groups(mine)
    assert [[b.boat_id for b in g] for g in again[0]] == [[b.boat_id for b in g] for g in groups]
    assert again[1] == frames


def test_the_bench_typical_fleet_proves_its_boats_near_traffic_in_one_group(monkeypatch: pytest.MonkeyPatch) -> None:
    """The bench's "spread" fleet (tests/bench/bench_traffic.py): its 20 boats among the contacts, 50 km x 50 km
    and across four fixed 40 km cells, are one group; the 980 in open water (a grid 20 km apart) are in groups
    of their own, and the open-water fast path decides every one of them."""
    from tests.bench.bench_traffic import _engine, _fleet

    statuses, missions = _fleet(np.random.default_rng(11), "spread")
    eng = _engine(statuses, missions)
    mine = sorted(eng.boats.values(), key=lambda b: b.boat_id)
    groups, _ = eng.groups(mine)
    near = {f"b{i}" for i in range(20)}
    assert sum(1 for g in groups if near & {b.boat_id for b in g}) == 1
    assert any({b.boat_id for b in g} == near for g in groups)
    assert len(groups) < 150  # fixed 40 km cells: about 260 (154 with the grid 15 km apart)
    fast: list[str] = []
    original = TrafficEngine._open_water_verdicts

    def recording(self: TrafficEngine, *args: object) -> object:
        fast.extend(b.boat_id for b in args[1])  # type: ignore[attr-defined]
        return original(self, *args)  # type: ignore[arg-type]

    monkeypatch.setattr(TrafficEngine, "_open_water_verdicts", recording)
    eng.cycle(1000.0)
    assert {b.boat_id for b in mine} - near <= set(fast)


def _feed_across_cells(eng: TrafficEngine, rng_seed: int, t: float) -> int:
    """Boats among AIS traffic in a square up to 50 km wide (within 40 km of its middle, across where fixed
    40 km cells would cut it), meeting each other too, and a few in open water beyond a strip of open water.
    Returns how many boats are among the traffic (``b1`` on)."""
    rng = np.random.default_rng(rng_seed)
    half = float(rng.choice([3000.0, 25_000.0, 25_000.0, 25_000.0]))
    spots = [(0.0, 0.0, half)] + [(half + 60_000.0 + 45_000.0 * k, 0.0, 2000.0) for k in range(int(rng.integers(1, 3)))]
    n = 0
    among = 0
    for k, (cx, cy, s) in enumerate(spots):
        for _ in range(int(rng.integers(3, 9) if k == 0 else rng.integers(1, 3))):
            n += 1
            x, y = cx + rng.uniform(-s, s), cy + rng.uniform(-s, s)
            course = rng.uniform(0, 2 * np.pi)
            end = (x + 3000.0 * np.cos(course), y + 3000.0 * np.sin(course))
            cog = float((90.0 - np.degrees(course)) % 360.0)
            bid = f"b{n}"
            eng.on_mission(mission(bid, ((x, y), end)))
            st_ = status(t, x, y, boat_id=bid, sog=float(rng.uniform(0.5, 5.0)), heading_deg=cog, cog_deg=cog)
            assert eng.on_status(st_) == ""
            if rng.random() < 0.8:
                eng.on_wind(bid, t, float(rng.uniform(0, 360)), float(rng.uniform(2.0, 12.0)))
        among = among or n
    for j in range(int(rng.integers(3, 20))):
        x, y = rng.uniform(-half - 2000.0, half + 2000.0, 2)
        eng.ingest_nmea(ais(300_000_000 + j, x, y, float(rng.uniform(0, 360)), float(rng.uniform(0, 9)), t - 1.0), t)
    return among


@pytest.mark.parametrize("seed", range(10))
def test_verdicts_of_fleets_grouped_across_cells_equal_the_reference(seed: int) -> None:
    """Fleets whose boats near traffic span where fixed cells would cut them: the cycle with the open-water
    fast path, without it, and the straightforward one (``batch_boats=False``) give the same verdicts and
    figures, cycle after cycle."""
    params = EngineParams(period_s=60.0, heard_s=0.0)
    fast, full, reference = TrafficEngine(params), TrafficEngine(params), TrafficEngine(params, batch_boats=False)
    full.open_water = False
    for eng in (fast, full, reference):
        _feed_across_cells(eng, seed, 100.0)
    for k in range(3):
        t = 100.0 + 60.0 * k
        if k:
            for eng in (fast, full, reference):
                _moved(eng, t)
        got, want, ref = fast.cycle(t), full.cycle(t), reference.cycle(t)
        assert got.verdicts == want.verdicts == ref.verdicts
        assert got.stats == want.stats == ref.stats


def test_those_fleets_have_groups_across_cells(monkeypatch: pytest.MonkeyPatch) -> None:
    """The comparison above is only worth something if its fleets have groups among traffic that any grid of
    fixed 40 km cells would have cut (more than 40 km wide on an axis), and boats the fast path decides."""
    wide = 0
    taken = _count_fast_path(monkeypatch)
    for seed in range(10):
        eng = TrafficEngine(EngineParams(period_s=60.0, heard_s=0.0))
        _feed_across_cells(eng, seed, 100.0)
        eng.cycle(100.0)
        for g, frame in zip(*eng.groups(sorted(eng.boats.values(), key=lambda b: b.boat_id)), strict=True):
            xy = frame.project_deg(np.array([b.status.lat_deg for b in g]), np.array([b.status.lon_deg for b in g]))
            wide += bool((xy.max(axis=0) - xy.min(axis=0) > 40_000.0).any())
    assert wide >= 3, wide
    assert sum(taken) >= 5, taken


@given(seed=st.integers(0, 2**16), scale=st.sampled_from([1.0, 1e3, 1e6, 1e300]))
@example(seed=0, scale=1e300)  # products beyond the largest float: +-inf outward, as shift's
def test_window_starts_equals_grow_of_shift_per_window(seed: int, scale: float) -> None:
    """The one-group set-up's contact boxes at every window start (engine.window_starts) are, bit for bit, the
    outward-rounded ``grow(shift(b, a, g0, g0), extra)`` of each window (common/box.py, tested against exact
    arithmetic in tests/unit/test_box.py)."""
    from common.box import grow, shift
    from common.traffic.nominal import window_starts
    from common.traffic.reach import time_grid

    rng = np.random.default_rng(seed)
    m = int(rng.integers(0, 30))
    a = np.sort(rng.normal(0.0, 5.0, (m, 2, 2)), axis=-1)
    b = np.sort(rng.normal(0.0, scale, (m, 2, 2)), axis=-1)
    extra = np.abs(rng.normal(0.0, 50.0, m)) * (rng.random(m) < 0.7)
    starts = [g0 for g0, _ in time_grid(EngineParams())]
    got = window_starts(a, b, starts, extra)
    for w, g0 in enumerate(starts):
        want = grow(shift(b, a, g0, g0), extra)
        assert np.array_equal(got[:, w], want, equal_nan=True)
    with pytest.raises(InvalidArgumentError):
        window_starts(a, b, [-1.0], extra)


@pytest.mark.parametrize("seed", range(4))
def test_window_starts_on_the_bits_equal_grow_of_shift_with_both_zeros(seed: int) -> None:
    """window_starts' bit path (finite bounded inputs: the steps in place) on a cycle's number of contacts with
    exact zeros of both signs in every input (the steps across zero), bit for bit the outward-rounded
    ``grow(shift(b, a, g0, g0), extra)`` of each window; beyond its bound (1e300) the other path, the same."""
    from common.box import grow, shift
    from common.traffic import nominal
    from common.traffic.nominal import window_starts
    from common.traffic.reach import time_grid

    rng = np.random.default_rng(seed)
    m = 3000
    a = np.sort(rng.normal(0.0, 5.0, (m, 2, 2)), axis=-1)
    b = np.sort(rng.normal(0.0, 3e4, (m, 2, 2)), axis=-1)
    for x in (a, b):
        flat = x.reshape(-1)
        flat[rng.integers(0, flat.size, 400)] = 0.0
        flat[rng.integers(0, flat.size, 400)] = -0.0
    b[: m // 10] = -a[: m // 10] * 35.0  # positions that the first windows' shifts bring to zero
    extra = np.abs(rng.normal(0.0, 50.0, m)) * (rng.random(m) < 0.5)
    starts = [g0 for g0, _ in time_grid(EngineParams())]
    for scale in (1.0, 1e300):
        assert nominal._bounded(a, b * scale, np.asarray(starts), extra) == (scale == 1.0)
        got = window_starts(a, b * scale, starts, extra)
        assert got.shape == (m, len(starts), 2, 2)
        for w, g0 in enumerate(starts):
            want = grow(shift(b * scale, a, g0, g0), extra)
            assert np.array_equal(got[:, w].view(np.int64), np.ascontiguousarray(want).view(np.int64))


def test_boats_without_wind_30_km_apart_are_one_group_and_each_others_contacts() -> None:
    """Two boats without a known wind (boxed at the rated wind's 41 m/s, 25 km in the horizon) 30 km apart,
    sailing at each other, with a third boat far away (the fleet is no single frame): they are one group (both
    within cluster_m of their mean), so each is the other's contact and not both lines are proven (in groups
    of their own too: tests/unit/test_traffic_cutoff.py)."""
    eng = TrafficEngine(EngineParams(heard_s=0.0))
    for bid, x, course, end in (("b2", 0.0, 90.0, 40_000.0), ("b3", 30_000.0, 270.0, -10_000.0)):
        eng.on_mission(mission(bid, ((x, 0.0), (end, 0.0))))
        assert eng.on_status(status(100.0, x, 0.0, boat_id=bid, heading_deg=course, cog_deg=course)) == ""
    eng.on_mission(mission("b4", ((300_000.0, 0.0), (303_000.0, 0.0))))
    assert eng.on_status(status(100.0, 300_000.0, 0.0, boat_id="b4")) == ""
    eng.on_wind("b4", 100.0, 0.0, 5.0)
    groups, _ = eng.groups(sorted(eng.boats.values(), key=lambda b: b.boat_id))
    assert [[b.boat_id for b in g] for g in groups] == [["b2", "b3"], ["b4"]]
    verdicts = {v.boat_id: v for v in eng.cycle(100.0).verdicts}
    assert not all(verdicts[b].action == "normal" and verdicts[b].proven_safe for b in ("b2", "b3"))


@given(
    seed=st.integers(0, 2**16),
    sizes=st.lists(st.sampled_from([1, 2, 7, 8, 9, 15, 16, 17, 127, 128, 129, 300]), min_size=1, max_size=8),
    lon0=st.sampled_from([0.0, 179.99, -179.99, 42.5]),
)
def test_frames_of_many_groups_equal_frame_for_of_each(seed: int, sizes: list[int], lon0: float) -> None:
    # The groups' frames at once (the groups of one size in one array) give the floats of one group at a time,
    # each size on both sides of numpy's pairwise-sum blocks (8 and 128).
    rng = np.random.default_rng(seed)
    eng = TrafficEngine(EngineParams())
    n = sum(sizes)
    lat = rng.uniform(-60.0, 60.0, n)
    lon = (lon0 + rng.uniform(-0.5, 0.5, n) + 180.0) % 360.0 - 180.0
    for k in range(n):
        assert eng.on_status(_boat(k, float(lat[k]), float(lon[k]))) == ""
    mine = sorted(eng.boats.values(), key=lambda b: b.boat_id)
    perm = rng.permutation(n)
    groups = [np.sort(g) for g in np.split(perm, np.cumsum(sizes)[:-1])]
    lat_deg = np.array([b.status.lat_deg for b in mine])
    lon_deg = np.array([b.status.lon_deg for b in mine])
    got = frames_of(lat_deg, lon_deg, groups)
    assert got == [eng.frame_for([mine[i] for i in g.tolist()]) for g in groups]
