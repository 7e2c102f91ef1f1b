"""The batched own-boat boxes are the scalar ones, on random fleets (hypothesis): boats on any leg of
multi-leg missions, inside and outside their corridor, turning onto a new leg, with stale statuses, holding,
without a wind.

- :meth:`TrafficEngine.geometries` against :meth:`TrafficEngine.geometry`;
- :func:`common.traffic.reach.line_trajs` against :func:`common.traffic.reach.line_traj` (kept as the
  reference), and :func:`common.traffic.reach.windows_many` against :meth:`Traj.windows`;
- :func:`common.traffic.reach.evade_windows_many` against the windows of :func:`common.traffic.reach.evade_trajs`;
- :func:`common.traffic.reach.candidate_courses` against its definition written with ``wrap_pi`` throughout.

Each batched box must contain the scalar one (what soundness needs: the scalar boxes are the proven ones)
and be the same floats (what makes the batched cycle's verdicts those of the reference cycle).
"""

from __future__ import annotations

import itertools

import numpy as np
from hypothesis import given
from hypothesis import strategies as st

from common.frames import wrap_pi_unchecked
from common.traffic import EngineParams, TrafficEngine
from common.traffic.reach import (
    Traj,
    _windows_batch,
    candidate_courses,
    candidate_courses_many,
    evade_trajs,
    evade_windows_many,
    line_traj,
    line_trajs,
    time_grid,
    windows_batch,
    windows_many,
)
from tests.unit.test_traffic_engine import mission, status

Boat = tuple[float, float, float, float, int, float, float, str, float | None, float, float]

_boat = st.tuples(
    st.floats(-30_000.0, 30_000.0),  # east, m
    st.floats(-30_000.0, 30_000.0),  # north, m
    st.floats(0.0, 2 * np.pi),  # course of the first leg
    st.sampled_from([300.0, 1500.0, 3000.0, 8000.0]),  # leg length, m
    st.integers(2, 5),  # waypoints
    st.floats(0.0, 7.0),  # sog, m/s
    st.floats(-200.0, 200.0),  # cross-track error, m (corridor 50 m by default: inside and outside)
    st.sampled_from(["follow", "follow", "follow", "hold", "anchor", "done"]),
    st.one_of(st.none(), st.floats(0.0, 359.9)),  # wind from, deg (None: unknown)
    st.floats(0.0, 90.0),  # status age at the cycle, s
    st.floats(0.0, 60.0),  # seconds since the leg switch
)


def _fleet(boats: list[Boat], t: float) -> TrafficEngine:
    eng = TrafficEngine(EngineParams())
    for n, (x, y, course, leg_m, n_wps, sog, e, mode, wind, age, since) in enumerate(boats):
        bid = f"b{n}"
        pts = [(x, y)]
        for k in range(1, n_wps):
            c = course + 0.7 * k
            pts.append((pts[-1][0] + leg_m * np.cos(c), pts[-1][1] + leg_m * np.sin(c)))
        leg = n % (n_wps - 1)
        at = pts[leg]
        cog = float((90.0 - np.degrees(course)) % 360.0)
        eng.on_mission(mission(bid, tuple(pts)))
        st_t = t - age
        switch = st_t - since
        first = status(
            switch, at[0], at[1], boat_id=bid, sog=sog, cog_deg=cog, heading_deg=cog, leg_index=max(0, leg - 1)
        )
        assert eng.on_status(first) == ""
        later = status(
            st_t,
            at[0],
            at[1],
            boat_id=bid,
            sog=sog,
            cog_deg=cog,
            heading_deg=cog,
            leg_index=leg,
            cross_track_m=e,
            mode=mode,
        )
        assert eng.on_status(later) == ""
        if wind is not None:
            eng.on_wind(bid, st_t, wind, 6.0)
    eng.needs_mission()
    return eng


def _same(batched: np.ndarray, scalar: np.ndarray) -> None:
    assert np.all(batched[..., 0] <= scalar[..., 0])  # contains
    assert np.all(batched[..., 1] >= scalar[..., 1])
    assert np.array_equal(batched, scalar)  # the same floats


def _same_traj(got: Traj, want: Traj) -> None:
    assert [(pc[0], pc[1]) for pc in got.pieces] == [(pc[0], pc[1]) for pc in want.pieces]
    for pg, pw in zip(got.pieces, want.pieces, strict=True):
        _same(pg[2], pw[2])
        _same(pg[3], pw[3])
    _same(got.start, want.start)
    assert (got.regions is None) == (want.regions is None)
    for rg, rw in zip(got.regions or (), want.regions or (), strict=True):
        assert (rg is None) == (rw is None)
        if rg is not None and rw is not None:
            _same(rg, rw)


@given(st.lists(_boat, min_size=1, max_size=12), st.lists(st.sampled_from([1e-6, 0.5, 30.0, 60.0]), min_size=12))
def test_batched_lines_from_rest_are_the_scalar_ones(boats: list[Boat], rests: list[float]) -> None:
    """``line_trajs(from_rest_s=...)`` (the boats resuming from rest, batched by top speed) against
    ``line_traj(from_rest_s=...)`` one boat at a time, with and without the turn piece: the same floats."""
    t = 1000.0
    eng = _fleet(boats, t)
    fleet = sorted(eng.boats.values(), key=lambda b: b.boat_id)
    frame = eng.frame_for(fleet)
    grid = time_grid(eng.params)
    geos = eng.geometries(fleet, frame, t)
    rest = rests[: len(fleet)]
    for p in (eng.params, EngineParams(rest_turn_piece=False)):
        got = line_trajs(fleet, frame, geos, p, grid, rest)
        want = [line_traj(b, frame, g, p, grid, from_rest_s=r) for b, g, r in zip(fleet, geos, rest, strict=True)]
        for tg, tw in zip(got, want, strict=True):
            _same_traj(tg, tw)
        win_a, win_b = windows_many(got, grid)
        for n, tw in enumerate(want):
            wa, wb = tw.windows(grid)
            _same(win_a[n], wa)
            _same(win_b[n], wb)


@given(st.lists(_boat, min_size=1, max_size=12))
def test_batched_line_boxes_are_the_scalar_ones(boats: list[Boat]) -> None:
    t = 1000.0
    eng = _fleet(boats, t)
    fleet = sorted(eng.boats.values(), key=lambda b: b.boat_id)
    frame = eng.frame_for(fleet)
    p = eng.params
    grid = time_grid(p)
    geos = eng.geometries(fleet, frame, t)
    for b, g in zip(fleet, geos, strict=True):
        want = eng.geometry(b, frame, t)
        assert np.array_equal(g.xy, want.xy)
        assert (g.dt_s, g.dt_lo_s, g.k, g.eps, g.psi, g.v_max, g.heading_h, g.drift_mps, g.sog_mps) == (
            want.dt_s,
            want.dt_lo_s,
            want.k,
            want.eps,
            want.psi,
            want.v_max,
            want.heading_h,
            want.drift_mps,
            want.sog_mps,
        )
    got = line_trajs(fleet, frame, geos, p, grid)
    want_trajs = [line_traj(b, frame, g, p, grid) for b, g in zip(fleet, geos, strict=True)]
    for tg, tw in zip(got, want_trajs, strict=True):
        _same_traj(tg, tw)
    win_a, win_b = windows_many(got, grid)
    for n, tw in enumerate(want_trajs):
        wa, wb = tw.windows(grid)
        _same(win_a[n], wa)
        _same(win_b[n], wb)
    courses = [np.linspace(-np.pi, np.pi, n % 4 * 3, endpoint=False) + 0.1 * n for n in range(len(fleet))]
    winds = [6.0 if g.psi is not None else p.rated_wind_mps for g in geos]
    esc_a, esc_b = evade_windows_many(courses, got, geos, p, winds, grid)
    at = 0
    for c, tr, g, wind in zip(courses, got, geos, winds, strict=True):
        for te in evade_trajs(c, tr, g, p, wind):
            wa, wb = te.windows(grid)
            _same(esc_a[at], wa)
            _same(esc_b[at], wb)
            at += 1
    assert at == esc_a.shape[0]


def _courses_reference(phi: float, psi: float, p: EngineParams) -> list[float]:
    """candidate_courses written with wrap_pi everywhere (the definition)."""
    zeta = np.pi / 3
    limit = zeta + np.radians(p.no_go_margin_deg)
    upwind = psi + np.pi
    step = np.radians(p.evade_step_deg)
    cands = [upwind + limit, upwind - limit]
    for j in range(1, int(np.floor(np.pi / step)) + 1):
        cands += [phi + j * step, phi - j * step]
    out: list[float] = []
    for raw in sorted((wrap_pi_unchecked(c) for c in cands), key=lambda c: abs(wrap_pi_unchecked(c - phi))):
        if abs(wrap_pi_unchecked(raw - upwind)) < limit - 1e-9 or abs(wrap_pi_unchecked(raw - phi)) <= 1e-6:
            continue
        if all(abs(wrap_pi_unchecked(raw - u)) > 1e-6 for u in out):
            out.append(raw)
    return out


@given(
    st.floats(-4.0, 4.0),
    st.one_of(st.floats(-4.0, 4.0), st.sampled_from([0.0, np.pi, -np.pi, np.pi / 2])),
    st.sampled_from([5.0, 7.5, 15.0, 30.0, 45.0]),
    st.sampled_from([0.0, 5.0, 10.0]),
)
def test_candidate_courses_are_those_of_the_definition(phi: float, psi: float, step: float, margin: float) -> None:
    p = EngineParams(evade_step_deg=step, no_go_margin_deg=margin)
    assert candidate_courses(phi, psi, p).tolist() == _courses_reference(phi, psi, p)


@given(
    st.lists(
        st.tuples(
            st.one_of(st.floats(-4.0, 4.0), st.sampled_from([0.0, np.pi, -np.pi, np.pi / 2, 1e-7, -1e-7])),
            st.one_of(st.floats(-4.0, 4.0), st.sampled_from([0.0, np.pi, -np.pi, np.pi / 2, -np.pi / 2])),
        ),
        min_size=0,
        max_size=8,
    ),
    st.sampled_from([5.0, 7.5, 15.0, 30.0, 45.0, 60.0, 90.0]),
    st.sampled_from([0.0, 5.0, 10.0]),
)
def test_candidate_courses_many_are_those_of_one_boat(
    boats: list[tuple[float, float]], step: float, margin: float
) -> None:
    """The batched candidates are the floats of candidate_courses, boat by boat, in the same order."""
    p = EngineParams(evade_step_deg=step, no_go_margin_deg=margin)
    got = candidate_courses_many(np.array([b[0] for b in boats]), np.array([b[1] for b in boats]), p)
    assert len(got) == len(boats)
    for (phi, psi), courses in zip(boats, got, strict=True):
        assert courses.dtype == np.float64
        assert courses.tolist() == candidate_courses(phi, psi, p).tolist()


def _box(lo_x: float, w_x: float, lo_y: float, w_y: float) -> np.ndarray:
    return np.array([[lo_x, lo_x + w_x], [lo_y, lo_y + w_y]])


_coord = st.floats(-500.0, 500.0, allow_subnormal=False)
_width = st.floats(0.0, 100.0, allow_subnormal=False)
_vel = st.tuples(st.floats(-5.0, 5.0), st.floats(0.0, 5.0), st.floats(-5.0, 5.0), st.floats(0.0, 5.0))


@given(
    st.lists(st.sampled_from([0.0, 10.0, 35.0, 50.0, 100.0, 120.0, 300.0, 600.0]), min_size=1, max_size=4),
    st.lists(st.tuples(_vel, st.tuples(_coord, _width, _coord, _width)), min_size=1, max_size=3),
    st.lists(st.booleans(), min_size=3, max_size=3),
    st.integers(1, 3),
    st.sampled_from([0.0, 20.0, 50.0, 400.0]),
)
def test_windows_batch_is_the_hull_over_every_piece(
    cuts: list[float],
    boxes: list[tuple[tuple[float, float, float, float], tuple[float, float, float, float]]],
    bounded: list[bool],
    k: int,
    first: float,
) -> None:
    """windows_batch (each set of windows over its own pieces, the one-piece short cut) gives the floats of
    the hull over every piece in one call without the short cut, for shared piece times; pieces from
    ``first`` on (the windows before it carry the last piece)."""
    grid = ((0.0, 35.0), (35.0, 50.0), (50.0, 120.0), (120.0, 360.0), (360.0, 600.0))
    ends = sorted({first, 600.0, *(c for c in cuts if c > first)})
    pieces = []
    for n, (t0, t1) in enumerate(itertools.pairwise(ends)):
        va, vb = boxes[n % len(boxes)]
        a = np.stack([_box(va[0] + j, va[1], va[2], va[3]) for j in range(k)])
        b = np.stack([_box(vb[0], vb[1] + j, vb[2], vb[3]) for j in range(k)])
        pieces.append((t0, t1, a, b))
    regions = [
        _box(pieces[n][3][0, 0, 0] - 50.0, 400.0, pieces[n][3][0, 1, 0] - 50.0, 400.0) if bounded[n % 3] else None
        for n in range(len(pieces))
    ]
    for reg in (None, regions):
        got = windows_batch(pieces, grid, reg)
        want = _windows_batch(pieces, grid, reg, one_piece=False)
        for g, w in zip(got, want, strict=True):
            assert g.shape == w.shape
            assert np.array_equal(g, w)
            assert np.array_equal(np.signbit(g), np.signbit(w))


@given(
    lat=st.sampled_from([0.0, -0.0, 1e-300, 43.7, -12.25]),
    lon=st.sampled_from([0.0, -0.0, 7.1, -179.99]),
    a=st.tuples(st.sampled_from([0.0, -0.0, 43.6, -12.0]), st.sampled_from([0.0, -0.0, 7.0, 180.0])),
    b=st.tuples(st.sampled_from([0.0, -0.0, 43.9, -12.5]), st.sampled_from([2.0, 7.3, -179.5])),
)
def test_leg_course_is_line_frames_course_kept_or_not(
    lat: float, lon: float, a: tuple[float, float], b: tuple[float, float]
) -> None:
    # The kept course (reach.leg_course) is line_frame's phi bit for bit, asked twice (the second time from
    # the cache), signed zeros included (never looked up: -0.0 == 0.0 for the cache, not for atan2).
    from common.frames import latlon_deg_to_lonlat_rad
    from common.geodesy import line_frame
    from common.messages import Waypoint
    from common.traffic.reach import leg_course

    wa, wb = Waypoint(lat_deg=a[0], lon_deg=a[1]), Waypoint(lat_deg=b[0], lon_deg=b[1])
    m = latlon_deg_to_lonlat_rad(lat, lon)
    _, want = line_frame(
        m, latlon_deg_to_lonlat_rad(wa.lat_deg, wa.lon_deg), latlon_deg_to_lonlat_rad(wb.lat_deg, wb.lon_deg)
    )
    for _ in range(2):
        got = leg_course(lat, lon, wa, wb)
        assert np.array_equal(np.float64(got).view(np.int64), np.float64(want).view(np.int64))
    # The same leg with the other zero's sign: computed for itself.
    flipped = leg_course(-lat if lat == 0.0 else lat, lon, wa, wb)
    _, want_f = line_frame(
        latlon_deg_to_lonlat_rad(-lat if lat == 0.0 else lat, lon),
        latlon_deg_to_lonlat_rad(wa.lat_deg, wa.lon_deg),
        latlon_deg_to_lonlat_rad(wb.lat_deg, wb.lon_deg),
    )
    assert np.float64(flipped).view(np.int64) == np.float64(want_f).view(np.int64)
