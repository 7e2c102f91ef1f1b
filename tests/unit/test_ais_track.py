"""The course of a slow contact from its track (common.ais.boxes.track_course, docs/ais.md §3 "Slow vessels").

- the true course of a simulated slow vessel (on the sphere, straight or turning within the COG allowance,
  position noise within its accuracy, any dating within its interval) lies in the arc, and its true velocity
  in the velocity box, at every point of the horizon's assumption;
- each rounding site of the pair arithmetic (track_pair_bounds) against exact rational arithmetic;
- hostile tracks (duplicates, time going backwards, jumps, the poles and the antimeridian, huge times) never
  raise, and give either the square of every direction or a box inside it;
- the contact table keeps a contact's track while it is slow, and only then.
"""

from __future__ import annotations

import math
from dataclasses import replace
from fractions import Fraction

import numpy as np
import pyais
import pytest
from hypothesis import example, given
from hypothesis import strategies as st

from common.ais import ContactTable, LocalFrame, TableParams
from common.ais.boxes import (
    TRACK_FIXES,
    BoxParams,
    contact_boxes,
    fix_table,
    track_course,
    track_pair_bounds,
)
from common.ais.decode import MPS_PER_KNOT, PositionReport
from common.ais.projection import SPHERE_SCALE_HI, SPHERE_SCALE_LO, frame_distortion
from common.ais.records import Contact, Fix
from common.geodesy import RHO_M, lonlat_from_enu

F = Fraction
_QUANTUM_DEG = 1.0 / 600_000.0  # 1/10000 minute: the fine position's resolution
_SOG_RES = 0.1 * MPS_PER_KNOT


def _report(
    t_s: float, lon_deg: float, lat_deg: float, *, sog: float | None, accuracy_high: bool = True
) -> PositionReport:
    return PositionReport(
        msg_type=1,
        mmsi=227_000_001,
        own=False,
        t_s=t_s,
        t_res_s=0.0,
        lat_deg=lat_deg,
        lon_deg=lon_deg,
        position_res_deg=_QUANTUM_DEG,
        accuracy_high=accuracy_high,
        sog_mps=sog,
        sog_res_mps=_SOG_RES,
        sog_at_least=False,
        cog_deg=123.4,  # noise at this speed: the boxes must not use it
        cog_res_deg=0.1,
        heading_deg=None,
        second=None,
        nav_status=0,
        latency_high=False,
        repeat=0,
        ais_class="A",
    )


def _quantized(deg: float) -> float:
    return round(deg / _QUANTUM_DEG) * _QUANTUM_DEG


def _angle_off(a_deg: float, b_deg: float) -> float:
    """The angle between two compass courses, degrees in [0, 180]."""
    return abs((a_deg - b_deg + 180.0) % 360.0 - 180.0)


# ------------------------------------------------------------------------------ a simulated slow vessel

_H_DEG = BoxParams().cog_allowance_deg + 0.1  # the COG's allowance: res + cog_allowance_deg


@st.composite
def slow_vessels(draw: st.DrawFn) -> dict[str, object]:
    """A slow vessel's true track on the sphere and its reports (the model's assumptions hold)."""
    lat0 = draw(st.floats(-70.0, 70.0))
    lon0 = draw(st.floats(-180.0, 180.0))
    # The reported SOG (the true speed + at most 0.05 m/s, rounded) stays below 2 kn (1.029 m/s): at 2 kn the
    # COG is trusted instead, and a vessel reporting that is outside this premise and inside the COG's.
    speed = draw(st.floats(0.2, 0.95))
    course = draw(st.floats(0.0, 360.0, exclude_max=True))
    turning = draw(st.booleans())
    n = draw(st.integers(2, TRACK_FIXES + 1))
    accuracy_high = draw(st.booleans())
    acc = 10.0 if accuracy_high else 30.0
    # Course within +-h of c at every segment (a margin of 0.05 deg for the segments' own great circles).
    offsets = [draw(st.floats(-_H_DEG + 0.05, _H_DEG - 0.05)) if turning else 0.0 for _ in range(n)]
    interval = 10.0
    pos = np.radians([lon0, lat0])
    fixes = []
    for k in range(n):
        t = 1000.0 + interval * k
        noise_r = draw(st.floats(0.0, acc * 0.999))
        noise_a = draw(st.floats(0.0, 2.0 * math.pi))
        seen = lonlat_from_enu(pos, [noise_r * math.cos(noise_a), noise_r * math.sin(noise_a)])
        lon, lat = (_quantized(math.degrees(float(v))) for v in seen)
        early, late = draw(st.floats(0.0, 2.0)), draw(st.floats(0.0, 2.0))
        # Reported SOG within its allowance of the true speed (GNSS noise 0.1 kn).
        sog = max(0.0, round((speed + draw(st.floats(-0.05, 0.05))) / _SOG_RES) * _SOG_RES)
        fixes.append(Fix(_report(t + late, lon, lat, sog=sog, accuracy_high=accuracy_high), t - early, t + late))
        if k < n - 1:  # on along the course of this segment, in its own local frame
            c = math.radians(course + offsets[k])
            step = speed * interval
            pos = lonlat_from_enu(pos, [step * math.sin(c), step * math.cos(c)])
    age = draw(st.floats(0.0, 9.0))
    return {
        "fixes": fixes,
        "true_lonlat": pos,
        "speed": speed,
        "course": course,
        "t_s": fixes[-1].t_hi_s + age,
    }


def _contact(fixes: list[Fix]) -> Contact:
    return Contact(227_000_001, ais_class="A", fine=fixes[-1], track=tuple(fixes[:-1]), t_last_s=fixes[-1].t_rx_s)


@given(slow_vessels())
def test_the_true_course_and_velocity_of_a_slow_vessel_lie_in_the_track_arc_and_box(v: dict[str, object]) -> None:
    fixes: list[Fix] = v["fixes"]  # type: ignore[assignment]
    course, speed = float(v["course"]), float(v["speed"])  # type: ignore[arg-type]
    t_s = float(v["t_s"])  # type: ignore[arg-type]
    origin = np.asarray(v["true_lonlat"], dtype=np.float64)
    contact = _contact(fixes)
    table = fix_table([contact], t_s=t_s)
    boxes = contact_boxes([contact], t_s=t_s, frame=LocalFrame((float(origin[0]), float(origin[1]))), horizon_s=600.0)
    a = boxes.a[0]
    # Every course the assumption allows from now on (c +- h), at the true speed: inside the velocity box.
    for u in np.linspace(-_H_DEG, _H_DEG, 9):
        c = math.radians(course + u)
        vel = (speed * math.sin(c), speed * math.cos(c))
        assert a[0, 0] <= vel[0] <= a[0, 1]
        assert a[1, 0] <= vel[1] <= a[1, 1]
    half = float(table.track_half_deg[0])
    if not math.isnan(half):
        assert 0.0 < half < 180.0
        # The box is inside the square of every direction at the same speeds.
        square = contact_boxes(
            [contact],
            t_s=t_s,
            frame=LocalFrame((float(origin[0]), float(origin[1]))),
            horizon_s=600.0,
            params=replace(BoxParams(), track_course=False),
        ).a[0]
        assert np.all(a[:, 0] >= square[:, 0])
        assert np.all(a[:, 1] <= square[:, 1])


@given(slow_vessels())
def test_track_course_holds_every_course_of_the_assumption(v: dict[str, object]) -> None:
    fixes: list[Fix] = v["fixes"]  # type: ignore[assignment]
    course = float(v["course"])  # type: ignore[arg-type]
    n = len(fixes)
    radius = [
        SPHERE_SCALE_HI * (10.0 if f.report.accuracy_high else 30.0)
        + math.hypot(RHO_M, RHO_M * math.cos(math.radians(f.lat_deg))) * math.radians(_QUANTUM_DEG)
        for f in fixes
    ]
    cog, half = track_course(
        np.radians([[[f.lon_deg, f.lat_deg] for f in fixes]]),
        t_lo_s=[[f.t_lo_s for f in fixes]],
        t_hi_s=[[f.t_hi_s for f in fixes]],
        radius_m=[radius],
        usable=[[True] * n],
        vmax_mps=[25.0],
        turn_rad=[math.radians(_H_DEG)],
    )
    if not math.isnan(half[0]):
        for u in (-_H_DEG, 0.0, _H_DEG):
            assert _angle_off(float(cog[0]), course + u) <= float(half[0])


def test_a_slow_vessel_on_a_straight_line_gets_a_sector_instead_of_the_square() -> None:
    """The encounter bench's vessel: 0.98 m/s East, class A every 10 s, DGNSS: 60 s of track make the square
    [-1.345, 1.345]^2 m/s a sector about 35 deg either side of East."""
    origin = np.radians([-4.5, 48.3])
    fixes = []
    for k in range(7):
        t = 10.0 * k
        lon, lat = (_quantized(math.degrees(float(x))) for x in lonlat_from_enu(origin, [400.0 + 0.98 * t, 0.0]))
        fixes.append(Fix(_report(t, lon, lat, sog=0.98), t - 2.0, t))
    frame = LocalFrame((float(origin[0]), float(origin[1])))
    on = contact_boxes([_contact(fixes)], t_s=65.0, frame=frame, horizon_s=600.0).a[0]
    off = contact_boxes(
        [_contact(fixes)], t_s=65.0, frame=frame, horizon_s=600.0, params=replace(BoxParams(), track_course=False)
    ).a[0]
    np.testing.assert_allclose(off, [[-1.345, 1.345], [-1.345, 1.345]], atol=1e-3)
    assert 0.45 < on[0, 0] < 0.55
    assert on[0, 1] == off[0, 1]
    assert -0.85 < on[1, 0] < -0.7
    assert 0.7 < on[1, 1] < 0.85
    # 61 s later the oldest fixes are stale (class A under way: 60 s): fewer fixes, a wider arc.
    later = fix_table([_contact(fixes)], t_s=fixes[-1].t_hi_s + 30.0)
    now = fix_table([_contact(fixes)], t_s=65.0)
    assert later.track_half_deg[0] > now.track_half_deg[0] or math.isnan(later.track_half_deg[0])
    # A stale fix, or a vessel above cog_min_sog_kn, takes no arc from the track.
    assert math.isnan(fix_table([_contact(fixes)], t_s=200.0).track_half_deg[0])
    fast = [f._replace(report=f.report._replace(sog_mps=3.0)) for f in fixes]
    assert math.isnan(fix_table([_contact(fast)], t_s=65.0).track_half_deg[0])


# --------------------------------------------------------------------------- rounding against Fraction

_pos = st.floats(0.0, 1e4, allow_nan=False)
_len = st.floats(-2e4, 2e4, allow_nan=False)


@given(
    dx=_len,
    dy=_len,
    t_lo=st.floats(-1e7, 1e7),
    dt=st.floats(0.0, 1e3),
    r_i=_pos,
    r_j=_pos,
    vmax=st.floats(0.0, 600.0),
    turn=st.floats(0.0, 0.5),
    lat=st.floats(-1.5, 1.5),
)
@example(dx=60.0, dy=0.0, t_lo=0.0, dt=60.0, r_i=10.241, r_j=10.241, vmax=25.0, turn=0.089, lat=0.843)
@example(dx=3e-310, dy=0.0, t_lo=0.1, dt=0.2, r_i=0.0, r_j=0.0, vmax=0.0, turn=0.0, lat=0.0)
def test_track_pair_bounds_round_outward(
    dx: float, dy: float, t_lo: float, dt: float, r_i: float, r_j: float, vmax: float, turn: float, lat: float
) -> None:
    t_hi = t_lo + dt
    b = track_pair_bounds(
        [[dx, dy]],
        t_lo_i_s=[t_lo],
        t_hi_j_s=[t_hi],
        radius_i_m=[r_i],
        radius_j_m=[r_j],
        vmax_mps=[vmax],
        turn_rad=[turn],
        lat_j_rad=[lat],
    )
    span, reach, k, eps = float(b.span_s[0]), float(b.reach_m[0]), float(b.scale[0]), float(b.distortion[0])
    error, dist, ratio = float(b.error_m[0]), float(b.dist_m[0]), float(b.ratio[0])
    eta, half = float(b.eta_rad[0]), float(b.half_rad[0])
    assert F(span) >= F(t_hi) - F(t_lo)
    assert F(reach) >= F(vmax) * F(SPHERE_SCALE_HI) * F(span) + F(r_i) + F(r_j)
    # The scale and distortion are frame_distortion's over (at least) the reach.
    want_eps, want_k = frame_distortion(reach, lat)
    assert k >= float(want_k)
    assert eps >= float(want_eps) or math.isinf(eps)
    assert F(error) >= F(k) * (F(r_i) + F(r_j)) + F(1e-6)
    assert F(dist) ** 2 <= F(dx) ** 2 + F(dy) ** 2
    if dist > 0.0:
        assert F(ratio) >= F(error) / F(dist)
    if math.isfinite(eps):
        aniso = math.asin((SPHERE_SCALE_HI - SPHERE_SCALE_LO) / (SPHERE_SCALE_HI + SPHERE_SCALE_LO))
        assert F(eta) >= F(float(np.arcsin(min(eps, 1.0)))) + F(aniso)
        assert F(half) >= F(float(np.arcsin(min(ratio, 1.0)))) + 2 * F(turn) + F(eta) + F(1e-12)
    if b.good[0]:
        assert dist > error
        assert half < math.pi
        assert eps < 1.0
        assert F(dist) <= F(k) * F(reach) + F(error) + F(1e-9)


# ------------------------------------------------------------------------------------- hostile tracks

_times = st.one_of(st.floats(-1e9, 1e9), st.sampled_from([0.0, 1000.0, 1000.0, 1e15, -1e15]))
_lats = st.one_of(st.floats(-90.0, 90.0), st.sampled_from([-90.0, 90.0, 0.0, 48.3, 48.3001]))
_lons = st.one_of(st.floats(-180.0, 180.0), st.sampled_from([-180.0, 180.0, 179.99999, -4.5, 0.0]))


@st.composite
def hostile_fixes(draw: st.DrawFn) -> list[Fix]:
    pool = []
    for _ in range(draw(st.integers(1, 4))):
        t = draw(_times)
        lo, hi = t - draw(st.floats(0.0, 100.0)), t + draw(st.floats(0.0, 100.0))
        sog = draw(st.one_of(st.none(), st.floats(0.0, 1.02), st.floats(0.0, 100.0)))
        rep = _report(hi, draw(_lons), draw(_lats), sog=sog, accuracy_high=draw(st.booleans()))
        pool.append(Fix(rep, lo, hi))
    # Duplicates, any order, jumps between far points: drawn from the pool.
    return draw(st.lists(st.sampled_from(pool), min_size=1, max_size=TRACK_FIXES + 3))


@given(hostile_fixes(), st.floats(-1e9, 1e9), st.booleans())
@example([Fix(_report(10.0, -4.5, 48.3, sog=0.5), 9.0, 10.0)] * 5, 12.0, True)
def test_hostile_tracks_never_raise_and_fall_back_to_the_square(fixes: list[Fix], dt: float, at_latest: bool) -> None:
    contact = _contact(fixes)
    latest = fixes[-1]
    t_s = latest.t_hi_s + (abs(dt) % 400.0 if at_latest else dt)
    origin = (math.radians(latest.lon_deg), math.radians(max(-89.0, min(89.0, latest.lat_deg))))
    frame = LocalFrame(origin)
    table = fix_table([contact], t_s=t_s)
    got = contact_boxes([contact], t_s=t_s, frame=frame, horizon_s=600.0)
    square = contact_boxes(
        [contact], t_s=t_s, frame=frame, horizon_s=600.0, params=replace(BoxParams(), track_course=False)
    )
    assert len(got) == len(square)
    if len(got) and (len(table.track_half_deg) == 0 or math.isnan(table.track_half_deg[0])):
        assert got.a.tobytes() == square.a.tobytes()
        assert got.b.tobytes() == square.b.tobytes()
    elif len(got):
        assert np.all(got.a[..., 0] >= square.a[..., 0])
        assert np.all(got.a[..., 1] <= square.a[..., 1])


def _line(mmsi: int, lat: float, lon: float, sog_kn: float | None, second: int, msg_type: int = 1) -> str:
    fields: dict[str, str | int | float | bytes | bool] = {
        "msg_type": msg_type,
        "mmsi": mmsi,
        "lat": lat,
        "lon": lon,
        "second": second,
    }
    fields["speed"] = 102.3 if sog_kn is None else sog_kn  # 1023: "not available"
    lines: list[str] = pyais.encode_dict(fields, talker_id="AI", sentence_type="VDM")
    return lines[0]


@given(
    st.lists(
        st.tuples(st.floats(-1e6, 1e6), _lats, _lons, st.one_of(st.none(), st.floats(0.0, 3.0)), st.integers(0, 60)),
        min_size=1,
        max_size=30,
    ),
    st.floats(-1e6, 1e6),
)
def test_hostile_report_sequences_through_the_table_never_raise(
    reports: list[tuple[float, float, float, float | None, int]], at: float
) -> None:
    table = ContactTable()
    for t, lat, lon, sog, second in reports:
        table.ingest_line(_line(227_000_002, lat, lon, sog, second), t)
    contact = table.get(227_000_002)
    latest = None if contact is None else contact.latest
    if contact is not None and latest is not None:  # (0, 0) is "no position": such reports make no fix
        assert len(contact.track) <= TableParams().track_fixes
        frame = LocalFrame((math.radians(latest.lon_deg), math.radians(max(-89.0, min(89.0, latest.lat_deg)))))
        table.boxes(t_s=at, frame=frame, horizon_s=600.0)


# ----------------------------------------------------------------------------------- the table's track


def test_the_table_keeps_the_track_while_slow() -> None:
    table = ContactTable(TableParams(track_fixes=3))
    m = 227_000_003
    for k in range(5):
        table.ingest_line(_line(m, 48.0, -5.0 + 1e-4 * k, 1.5, (10 * k) % 60), 1000.0 + 10.0 * k)
    track = table[m].track
    assert len(track) == 3  # at most track_fixes, the newest, oldest first
    assert [f.t_rx_s for f in track] == [1010.0, 1020.0, 1030.0]
    fine = table[m].fine
    assert fine is not None
    assert fine.t_rx_s == 1040.0
    # An older report (a second receiver) changes nothing; a type 27 leaves the fine track alone.
    table.ingest_line(_line(m, 48.0, -5.0, 1.5, 5), 1005.0)
    table.ingest_line(_line(m, 48.0, -5.0, 1.0, 0, msg_type=27), 1041.0)
    assert table[m].track == track
    # Fast, or SOG not available: the track is cleared; slow again: it starts anew.
    table.ingest_line(_line(m, 48.0, -5.0, 5.0, 50), 1050.0)
    assert table[m].track == ()
    table.ingest_line(_line(m, 48.0, -5.0, 1.0, 0), 1060.0)
    assert len(table[m].track) == 1  # the fine fix it replaced joins, fast or not: a position is a position
    table.ingest_line(_line(m, 48.0, -5.0, 1.0, 10), 1070.0)
    assert len(table[m].track) == 2
    table.ingest_line(_line(m, 48.0, -5.0, None, 20), 1080.0)
    assert table[m].track == ()
    # None kept with track_fixes=0.
    none = ContactTable(TableParams(track_fixes=0))
    for k in range(3):
        none.ingest_line(_line(m, 48.0, -5.0, 1.0, k), 1000.0 + k)
    assert none[m].track == ()


@pytest.mark.parametrize("course", [0.0, 37.0, 90.0, 181.0, 300.0])
@pytest.mark.parametrize("side", [-1.0, 1.0])
def test_the_worst_case_track_still_holds_the_far_edge_of_the_assumption(course: float, side: float) -> None:
    """Two fixes a minute apart, the vessel on ``c + side h`` between them and its noise as far across as the
    accuracy allows, so that the reported direction is ``asin(2 r / |D|)`` beyond ``c + side h``: the course
    ``c - side h`` from now on, allowed by the assumption, is still in the arc (nearly on its edge: without
    the arc's ``2 h``, or without ``asin(R / |D|)``, it is not)."""
    h = _H_DEG
    acc = 10.0
    noise = acc - 2.0 * 0.2  # within the accuracy once quantized (the quantum is 0.19 m here)
    origin = np.radians([-4.5, 48.3])
    c_past = math.radians(course + side * h * 0.999)
    d = 0.5 * 60.0
    along = np.array([math.sin(c_past), math.cos(c_past)])
    across = side * np.array([math.cos(c_past), -math.sin(c_past)])  # turns D further from c
    p_i = -noise * across
    p_j = d * along + noise * across
    fixes = []
    for t, p in ((0.0, p_i), (60.0, p_j)):
        lon, lat = (_quantized(math.degrees(float(x))) for x in lonlat_from_enu(origin, p))
        fixes.append(Fix(_report(t, lon, lat, sog=0.5), t, t))
    radius = [
        SPHERE_SCALE_HI * acc
        + math.hypot(RHO_M, RHO_M * math.cos(math.radians(f.lat_deg))) * math.radians(_QUANTUM_DEG)
        for f in fixes
    ]
    cog, half = track_course(
        np.radians([[[f.lon_deg, f.lat_deg] for f in fixes]]),
        t_lo_s=[[f.t_lo_s for f in fixes]],
        t_hi_s=[[f.t_hi_s for f in fixes]],
        radius_m=[radius],
        usable=[[True, True]],
        vmax_mps=[25.0],
        turn_rad=[math.radians(h)],
    )
    off = _angle_off(float(cog[0]), course - side * h)
    assert off <= float(half[0])
    assert off > float(half[0]) - 4.0  # the worst case: within a few degrees of the arc's edge
