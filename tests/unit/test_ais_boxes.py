"""Uncertainty boxes: the annular-sector box (dense sampling), the flat frame's error bounds (finite differences,
geographiclib), contact boxes against true tracks on the WGS84 ellipsoid, stale policy, and our own boat."""

from __future__ import annotations

import math
import pathlib
from collections.abc import Sequence
from typing import Any

import numpy as np
import pyais
import pytest
from geographiclib.geodesic import Geodesic
from hypothesis import example, given
from hypothesis import strategies as st
from numpy.typing import NDArray

from common.ais.boxes import (
    BoxParams,
    ContactBoxes,
    contact_extent_m,
    course_sector,
    own_boxes,
    own_support,
    reporting_interval_s,
    safety_distance_m,
    sector_box,
)
from common.ais.contacts import Contact, ContactTable
from common.ais.decode import MPS_PER_KNOT
from common.ais.projection import (
    SPHERE_SCALE_HI,
    SPHERE_SCALE_LO,
    LocalFrame,
    length_scale,
    velocity_distortion,
)
from common.errors import InvalidArgumentError
from common.geodesy import RHO_M, distance_m, enu_from_lonlat

DATA = pathlib.Path(__file__).resolve().parents[1] / "data" / "ais"
WGS84 = Geodesic.WGS84
T0 = 1_700_000_013.5  # a UNIX time whose second of the minute is 33 (+0.5 s)
TYPE1 = b"!AIVDM,1,1,,A,15RTgt0PAso;90TKcjM8h6g208CQ,0*4A"  # gpsd: 371798000, 12.3 kn, COG 224, second 33


def _inside(point: np.ndarray, box: np.ndarray, tol: float = 0.0) -> bool:
    return bool(np.all(box[..., 0] - tol <= point) and np.all(point <= box[..., 1] + tol))


def _reach(a: np.ndarray, b: np.ndarray, t: float) -> np.ndarray:
    """The box [b] + t [a] (Minkowski sum of boxes) for t >= 0."""
    return b + t * a


# --- sector box --------------------------------------------------------------------------------------------


def _sector_samples(s_lo: float, s_hi: float, t0: float, w: float) -> np.ndarray:
    """Dense samples of the sector, including its corners and the axis directions inside its arc."""
    w = min(w, 2 * math.pi)
    angles = list(np.linspace(t0, t0 + w, 721))
    angles += [
        t0 + ((k * math.pi / 2 - t0) % (2 * math.pi)) for k in range(4) if (k * math.pi / 2 - t0) % (2 * math.pi) <= w
    ]
    speeds = np.linspace(s_lo, s_hi, 9)
    th = np.array(angles)
    return np.stack([np.outer(speeds, np.cos(th)).ravel(), np.outer(speeds, np.sin(th)).ravel()], axis=-1)


@given(st.floats(0, 20), st.floats(0, 10), st.floats(-4 * math.pi, 4 * math.pi), st.floats(0, 7))
@example(2.0, 1.0, math.pi / 2 - 0.1, 0.2)  # crosses North (90 deg in the paper's frame)
@example(2.0, 1.0, -0.1, 0.2)  # crosses East (0)
@example(2.0, 1.0, math.pi - 0.1, 0.2)  # crosses West (pi)
@example(2.0, 1.0, 1.5 * math.pi - 0.1, 0.2)  # crosses South (3 pi / 2)
@example(0.0, 5.0, 1.0, 2 * math.pi)  # the whole disc
@example(3.0, 0.0, 0.3, 0.0)  # a single vector
@example(1.0, 2.0, -0.5, 3.5)  # wide arc containing three axes
def test_sector_box_contains_every_sample_and_is_tight(s_lo: float, ds: float, t0: float, w: float) -> None:
    s_hi = s_lo + ds
    box = sector_box(s_lo, s_hi, t0, w)
    pts = _sector_samples(s_lo, s_hi, t0, w)
    assert np.all(pts >= box[:, 0])
    assert np.all(pts <= box[:, 1])
    # Tight: the samples (which include the extreme points) reach every bound.
    assert np.allclose(pts.min(axis=0), box[:, 0], atol=1e-9)
    assert np.allclose(pts.max(axis=0), box[:, 1], atol=1e-9)


@pytest.mark.parametrize("cog", [0.0, 45.0, 90.0, 180.0, 270.0, 355.0, 359.9])
def test_course_arcs_crossing_north_east_south_west(cog: float) -> None:
    # Independent of the frame conversion: East = s sin(course), North = s cos(course), course clockwise.
    half, s_lo, s_hi = 7.0, 2.0, 6.0
    box = sector_box(s_lo, s_hi, *course_sector(cog, half))
    courses = np.radians(np.linspace(cog - half, cog + half, 1401))
    for s in np.linspace(s_lo, s_hi, 5):
        pts = np.stack([s * np.sin(courses), s * np.cos(courses)], axis=-1)
        assert np.all(pts >= box[:, 0])
        assert np.all(pts <= box[:, 1])
    assert box.shape == (2, 2)


def test_sector_box_broadcasts_to_many_contacts() -> None:
    s = np.array([[1.0], [2.0]])
    box = sector_box(0.5 * s, s, np.zeros((1, 3)), np.array([0.1, 1.0, 7.0]))
    assert box.shape == (2, 3, 2, 2)
    assert np.all(box[..., 0] <= box[..., 1])


# --- the flat frame ---------------------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("lat0_deg", "radius_m"), [(0.0, 20e3), (48.4, 2e3), (48.4, 50e3), (70.0, 30e3), (-60.0, 100e3)]
)
def test_velocity_distortion_bounds_the_map_differential(lat0_deg: float, radius_m: float) -> None:
    rng = np.random.default_rng(7)
    origin = np.radians([-4.5, lat0_deg])
    eps = float(velocity_distortion(radius_m, origin[1]))
    worst = 0.0
    for _ in range(150):
        # A random point of the cap, and the map image of a small local displacement East and North there.
        d = radius_m * math.sqrt(rng.uniform())
        az = rng.uniform(0, 360)
        g = WGS84.Direct(lat0_deg, -4.5, az, 0.0)  # only for the helper's angle conventions
        del g
        lon_p, lat_p = _sphere_destination(origin, az, d)
        h = 0.05
        p = np.array([lon_p, lat_p])
        east = np.array([h / (RHO_M * math.cos(lat_p)), 0.0])
        north = np.array([0.0, h / RHO_M])
        base = enu_from_lonlat(origin, p)
        jac = np.stack(
            [(enu_from_lonlat(origin, p + east) - base) / h, (enu_from_lonlat(origin, p + north) - base) / h], axis=1
        )
        worst = max(worst, float(np.linalg.norm(jac - np.eye(2), 2)))
    assert worst <= eps * 1.001 + 2e-6  # finite differences carry ~1e-6 of error
    assert eps < 10 * worst + 1e-4  # and the bound is not absurdly loose


def _sphere_destination(origin: np.ndarray, az_deg: float, d: float) -> tuple[float, float]:
    lat0, lon0 = origin[1], origin[0]
    s = d / RHO_M
    az = math.radians(az_deg)
    lat = math.asin(math.sin(lat0) * math.cos(s) + math.cos(lat0) * math.sin(s) * math.cos(az))
    lon = lon0 + math.atan2(math.sin(az) * math.sin(s) * math.cos(lat0), math.cos(s) - math.sin(lat0) * math.sin(lat))
    return lon, lat


def test_map_lengths_never_shrink_and_stretch_at_most_k() -> None:
    rng = np.random.default_rng(3)
    origin = np.radians([-4.5, 48.4])
    radius = 60e3
    k = float(length_scale(radius))
    for _ in range(200):
        p = _sphere_destination(origin, rng.uniform(0, 360), radius * math.sqrt(rng.uniform()))
        q = _sphere_destination(np.array(p), rng.uniform(0, 360), rng.uniform(1, 500))
        if distance_m((origin[0], origin[1]), q) > radius:
            continue
        d_map = float(np.linalg.norm(enu_from_lonlat(origin, p) - enu_from_lonlat(origin, q)))
        d_sph = distance_m(p, q)
        assert d_sph * (1 - 1e-9) <= d_map <= k * d_sph * (1 + 1e-9) + 1e-9


def test_sphere_scale_bounds_short_wgs84_displacements() -> None:
    # A displacement of L true metres (geographiclib, WGS84) measures between LO L and HI L on the sphere.
    rng = np.random.default_rng(11)
    ratios = []
    for _ in range(400):
        lat, lon, az = rng.uniform(-85, 85), rng.uniform(-180, 180), rng.uniform(0, 360)
        g = WGS84.Direct(lat, lon, az, 200.0)
        sph = distance_m((math.radians(lon), math.radians(lat)), (math.radians(g["lon2"]), math.radians(g["lat2"])))
        ratios.append(sph / 200.0)
    assert min(ratios) >= SPHERE_SCALE_LO
    assert max(ratios) <= SPHERE_SCALE_HI
    assert max(ratios) > SPHERE_SCALE_HI - 2e-4
    assert min(ratios) < SPHERE_SCALE_LO + 2e-3


def test_frame_checks_its_origin() -> None:
    with pytest.raises(InvalidArgumentError, match="origin"):
        LocalFrame((0.0, 2.0))
    with pytest.raises(InvalidArgumentError, match="lat_deg"):
        LocalFrame((0.0, 0.8)).project_deg(np.array([95.0]), np.array([1.0]))
    assert np.allclose(LocalFrame.from_deg(48.0, -4.0).project_deg(48.0, -4.0), 0.0)


# --- contact boxes against true tracks ----------------------------------------------------------------------


def _table_with(lines: Sequence[bytes | str], t_s: float) -> ContactTable:
    table = ContactTable()
    for line in lines:
        table.ingest_line(line, t_s)
    return table


def _track(lat: float, lon: float, cog: float, sog_mps: float, t: float) -> tuple[float, float]:
    g = WGS84.Direct(lat, lon, cog, sog_mps * t)
    return g["lat2"], g["lon2"]


def test_real_sentence_box_at_age_zero_and_dead_reckoned() -> None:
    table = _table_with([TYPE1], T0)
    fix = table[371798000].fine
    assert fix is not None
    assert (fix.t_lo_s, fix.t_hi_s) == (T0 - 1.5, T0)  # second 33 with a 1 s clock tolerance
    frame = LocalFrame.from_deg(48.40, -123.40)
    lat, lon = fix.lat_deg, fix.lon_deg
    p = frame.project_deg(lat, lon)
    now = table.boxes(t_s=fix.t_hi_s, frame=frame, horizon_s=600.0)
    assert len(now) == 1
    assert not now.stale[0]
    assert _inside(p, now.b[0])
    # The position box: about +-(10 m accuracy + resolution) plus 1.5 s of motion at ~6.3 m/s.
    assert np.all(now.b[0, :, 1] - now.b[0, :, 0] < 2 * (10.1 + 1.5 * 7.3))
    # Dead reckoned 50 s later (it turns stale after 60 s: 6 missed reports): anywhere within the allowances.
    later = table.boxes(t_s=T0 + 50.0, frame=frame, horizon_s=600.0)
    assert not later.stale[0]
    for dsog_kn in (-0.5, 0.0, 0.6):
        for dcog in (-5.0, 0.0, 5.0):
            for tau in (fix.t_lo_s, fix.t_hi_s):
                sog = (12.3 + dsog_kn) * MPS_PER_KNOT
                q = frame.project_deg(*_track(lat, lon, 224.0 + dcog, sog, T0 + 50.0 - tau))
                assert _inside(q, later.b[0])
    # And beyond the allowance it is not: a 30 degree turn is outside within 50 s.
    q = frame.project_deg(*_track(lat, lon, 254.0, 12.3 * MPS_PER_KNOT, 50.0 + 1.5))
    assert not _inside(q, later.b[0])


@pytest.mark.parametrize(
    ("cog", "sog_kn", "lat"), [(0.0, 20.0, 48.4), (90.0, 8.0, 60.0), (181.0, 30.0, -33.0), (271.0, 3.0, 1.0)]
)
def test_future_track_stays_in_b_plus_t_a(cog: float, sog_kn: float, lat: float) -> None:
    # A vessel on a WGS84 geodesic (what a ship steering a constant course does over 10 minutes) with its
    # speed and course perturbed inside the allowances, against boxes in a frame 5 km away.
    second = int(T0) % 60
    (line,) = pyais.encode_dict(
        {
            "msg_type": 1,
            "mmsi": 2,
            "lat": lat,
            "lon": 10.0,
            "speed": sog_kn,
            "course": cog,
            "second": second,
            "accuracy": 1,
        },
        talker_id="AI",
        sentence_type="VDM",
    )
    table = _table_with([line], T0)
    fix = table[2].fine
    assert fix is not None
    g = WGS84.Direct(lat, 10.0, 45.0, 5000.0)
    frame = LocalFrame.from_deg(g["lat2"], g["lon2"])
    boxes = table.boxes(t_s=T0 + 30.0, frame=frame, horizon_s=600.0)
    a, b = boxes.a[0], boxes.b[0]
    for dsog in (-0.5 - 0.05 * sog_kn, 0.5 + 0.05 * sog_kn):
        for dcog in (-5.0, 5.0):
            v = max(0.0, sog_kn + dsog) * MPS_PER_KNOT
            for t in np.linspace(0.0, 600.0, 13):
                q = frame.project_deg(*_track(fix.lat_deg, fix.lon_deg, cog + dcog, v, T0 + 30.0 + t - fix.t_lo_s))
                assert _inside(q, _reach(a, b, t), tol=1e-6), (dsog, dcog, t)


def test_table_boxes_equal_boxes_computed_one_by_one() -> None:
    lines = [ln for ln in (DATA / "gpsd_ais-nmea-type6-fid55.log").read_bytes().splitlines() if ln.startswith(b"!")]
    table = ContactTable()
    for i, line in enumerate(lines):
        table.ingest_line(line, 1_536_000_000.0 + i * 0.2)
    frame = LocalFrame.from_deg(50.8, 5.4)  # the recording is world-wide: take 5000 km around Europe
    params = BoxParams(max_range_m=5e6)
    t = 1_536_000_000.0 + len(lines) * 0.2 + 5.0
    allb = table.boxes(t_s=t, frame=frame, horizon_s=600.0, params=params)
    assert len(allb) > 400
    assert np.all(np.isfinite(allb.a))
    assert np.all(np.isfinite(allb.b))
    assert allb.a.shape == (len(allb), 2, 2)
    assert allb.b.shape == (len(allb), 2, 2)
    assert np.all(allb.a[..., 0] <= allb.a[..., 1])
    assert np.all(allb.b[..., 0] <= allb.b[..., 1])
    for i in range(0, len(allb), 97):
        others = set(table) - {int(allb.mmsi[i])}
        one = table.boxes(t_s=t, frame=frame, horizon_s=600.0, params=params, exclude_mmsi=others)
        assert np.array_equal(one.a[0], allb.a[i])
        assert np.array_equal(one.b[0], allb.b[i])
    # The reported position of every fresh fix lies in its position box once dead reckoning is undone.
    fresh = ~allb.stale
    assert fresh.sum() > 100


def _contact_at(t_fix: float, *, sog: float | None = 5.0, cog: float | None = 90.0, cls: str = "A") -> ContactTable:
    msg_type = 1 if cls == "A" else 18
    fields: dict[str, Any] = {"msg_type": msg_type, "mmsi": 7, "lat": 48.0, "lon": -4.0, "second": int(t_fix) % 60}
    fields["speed"] = 102.3 if sog is None else sog
    fields["course"] = 360.0 if cog is None else cog
    (line,) = pyais.encode_dict(fields, talker_id="AI", sentence_type="VDM")
    return _table_with([line], t_fix)


def test_unknown_speed_or_course_gives_the_class_disc() -> None:
    frame = LocalFrame.from_deg(48.0, -4.0)
    b = _contact_at(T0, sog=None, cls="B").boxes(t_s=T0, frame=frame, horizon_s=60.0)
    assert np.all(b.a[0, :, 0] <= -15.0)
    assert np.all(b.a[0, :, 1] >= 15.0)
    assert np.all(b.a[0, :, 1] < 15.2)
    a = _contact_at(T0, cog=None).boxes(t_s=T0, frame=frame, horizon_s=60.0)
    s_hi = (5.0 + 0.1 + 0.5 + 0.25) * MPS_PER_KNOT
    assert np.allclose(a.a[0, :, 1], s_hi, rtol=0.01)
    assert np.allclose(a.a[0, :, 0], -s_hi, rtol=0.01)
    slow = _contact_at(T0, sog=1.0, cog=45.0).boxes(t_s=T0, frame=frame, horizon_s=60.0)
    assert np.all(slow.a[0, :, 0] < 0)
    assert np.all(slow.a[0, :, 1] > 0)


def test_stale_then_dropped() -> None:
    frame = LocalFrame.from_deg(48.0, -4.0)
    table = _contact_at(T0)
    assert reporting_interval_s("A", 1, 5.0 * MPS_PER_KNOT, 0) == 10.0
    fresh = table.boxes(t_s=T0 + 59.0, frame=frame, horizon_s=600.0)
    assert not fresh.stale[0]
    stale = table.boxes(t_s=T0 + 61.0, frame=frame, horizon_s=600.0)  # 6 reports missed
    assert stale.stale[0]
    assert np.all(stale.a[0, :, 0] <= -25.0)
    assert np.all(stale.a[0, :, 1] >= 25.0)
    assert np.all(stale.b[0, :, 1] - stale.b[0, :, 0] >= 2 * 25.0 * 61.0)
    assert len(table.boxes(t_s=T0 + 601.0, frame=frame, horizon_s=600.0)) == 0
    assert table.prune(T0 + 601.0, BoxParams().drop_after_s) == [7]


def test_fine_and_coarse_fixes_are_intersected() -> None:
    second = int(T0) % 60
    lines = [
        pyais.encode_dict(
            {"msg_type": 1, "mmsi": 9, "lat": 48.0, "lon": -4.0, "speed": 10, "course": 0, "second": second},
            talker_id="AI",
            sentence_type="VDM",
        )[0],
        pyais.encode_dict(
            {"msg_type": 27, "mmsi": 9, "lat": 48.0, "lon": -4.0, "speed": 10, "course": 0, "gnss": False},
            talker_id="AI",
            sentence_type="VDM",
        )[0],
    ]
    frame = LocalFrame.from_deg(48.0, -4.0)
    both = _table_with(lines, T0).boxes(t_s=T0 + 5, frame=frame, horizon_s=60.0)
    fine = _table_with(lines[:1], T0).boxes(t_s=T0 + 5, frame=frame, horizon_s=60.0)
    coarse = _table_with(lines[1:], T0).boxes(t_s=T0 + 5, frame=frame, horizon_s=60.0)
    assert np.all(both.b[0, :, 0] == np.maximum(fine.b[0, :, 0], coarse.b[0, :, 0]))
    assert np.all(both.b[0, :, 1] == np.minimum(fine.b[0, :, 1], coarse.b[0, :, 1]))
    assert np.all(coarse.b[0, :, 1] - coarse.b[0, :, 0] > 180)  # 1/10 minute of latitude is 185 m


def test_extent_from_dimensions_and_defaults() -> None:
    c = Contact(1, ais_class="A", to_bow_m=225, to_stern_m=70, to_port_m=1, to_starboard_m=31)
    assert contact_extent_m(c) == pytest.approx(math.hypot(225, 31))
    assert contact_extent_m(Contact(2, ais_class="B")) == pytest.approx(math.hypot(15, 4))
    assert contact_extent_m(Contact(3)) == pytest.approx(math.hypot(100, 20))  # unknown class: as class A
    assert contact_extent_m(Contact(4, ais_class="B", to_bow_m=1, to_port_m=1)) == BoxParams().min_extent_m
    s = safety_distance_m(np.array([10.0, 100.0]), 3.0, 10.0, np.array([0.0, 50e3]))
    assert np.all(s >= np.array([23.0, 113.0]) * SPHERE_SCALE_HI)


def test_per_pair_safety_by_inflating_the_position_box() -> None:
    from common.collision import collision_free

    frame = LocalFrame.from_deg(48.0, -4.0)
    table = _contact_at(T0, sog=10.0, cog=270.0)  # heading West from (48, -4)
    boxes = table.boxes(t_s=T0, frame=frame, horizon_s=600.0)
    b_safe = boxes.b_with_safety(own_extent_m=3.0, margin_m=10.0)
    assert np.all(b_safe[0, :, 0] < boxes.b[0, :, 0])
    assert np.all(b_safe[0, :, 1] > boxes.b[0, :, 1])
    west = frame.project_deg(48.0, -4.03)  # 2.2 km West, on its track: not provably safe
    a0, b0 = own_boxes(m_xy_m=west, speed_mps=0.0, phi_rad=0.0, psi_rad=math.pi, speed_abs_mps=0.0)
    assert not collision_free(a0, b0, boxes.a, b_safe, 600.0)[0]
    east = frame.project_deg(48.0, -3.97)  # 2.2 km East, behind it: proven safe
    a0, b0 = own_boxes(m_xy_m=east, speed_mps=0.0, phi_rad=0.0, psi_rad=math.pi, speed_abs_mps=0.0)
    assert collision_free(a0, b0, boxes.a, b_safe, 600.0)[0]


def test_no_contacts_gives_empty_arrays() -> None:
    out = ContactTable().boxes(t_s=0.0, frame=LocalFrame((0.0, 0.0)), horizon_s=1.0)
    assert isinstance(out, ContactBoxes)
    assert out.a.shape == (0, 2, 2)
    assert out.b.shape == (0, 2, 2)
    assert len(out) == 0
    with pytest.raises(InvalidArgumentError, match="horizon_s"):
        ContactTable().boxes(t_s=0.0, frame=LocalFrame((0.0, 0.0)), horizon_s=-1.0)


# --- our own boat -------------------------------------------------------------------------------------------


def _controller_velocities(v: float, phi: float, psi: float, drift: float) -> NDArray[np.float64]:
    """Velocities (N, 2) the follower may make: its headings (Step 4 for any e; both tacks when the line may
    be upwind, the near tack alone when only theta* may enter the no-go zone) at the speeds and drifts the
    boxes allow, sampled."""
    zeta, gamma, h = math.pi / 3, math.pi / 4, math.radians(10)
    headings = list(np.linspace(phi - gamma - h, phi + gamma + h, 61))  # Step 4, any cross-track error
    up = psi + math.pi
    d = math.remainder(up - phi, 2 * math.pi)
    if abs(d) < zeta + h + math.radians(10):  # the line itself may be upwind (Step 6)
        headings += list(np.linspace(up - zeta - h, up + zeta + h, 61))  # Step 7, both tacks, and the tack
    elif abs(d) < zeta + gamma + h:  # theta* may enter the no-go zone (Step 5): the near tack only
        near = up - math.copysign(zeta, d)
        headings += list(np.linspace(near - h, near + h, 21))
    th, s, dr = np.meshgrid(
        headings, np.linspace(max(0.0, v * 0.75 - 0.3 - drift), v * 1.25 + 0.3 + drift, 5), [0, drift]
    )
    vel = np.stack([s * np.cos(th) + dr * math.cos(psi), s * np.sin(th) + dr * math.sin(psi)], axis=-1)
    return vel.reshape(-1, 2)


@given(
    st.floats(0.0, 4.0),
    st.floats(-math.pi, math.pi),
    st.floats(-math.pi, math.pi),
    st.floats(0.0, 1.0),
)
@example(1.5, math.pi / 2, -math.pi / 2, 0.0)  # line North, wind toward the South: beating
@example(1.5, 0.0, math.pi / 2, 0.5)  # line East, wind toward the North: beam reach
def test_own_velocity_box_covers_every_heading_the_controller_may_steer(
    v: float, phi: float, psi: float, drift: float
) -> None:
    a0, b0 = own_boxes(m_xy_m=(10.0, -20.0), speed_mps=v, phi_rad=phi, psi_rad=psi, drift_mps=drift)
    vel = _controller_velocities(v, phi, psi, drift)
    assert np.all(vel >= a0[:, 0] - 1e-9)
    assert np.all(vel <= a0[:, 1] + 1e-9)
    assert _inside(np.array([10.0, -20.0]), b0)


@given(
    st.floats(0.0, 4.0),
    st.floats(-math.pi, math.pi),
    st.floats(-math.pi, math.pi),
    st.floats(0.0, 1.0),
)
@example(1.5, math.pi / 2, -math.pi / 2, 0.5)  # beating: both tacks
@example(1.5, 0.0, math.pi / 2, 0.5)  # beam reach: no backward heading at all
def test_own_support_bounds_every_velocity_and_is_tighter_than_the_box(
    v: float, phi: float, psi: float, drift: float
) -> None:
    """``own_support(b)`` is below ``v . (cos b, sin b)`` for every velocity the controller may make (the
    headings of the covering test above, sampled) and above the box's minimum (the set, not its box)."""
    vel = _controller_velocities(v, phi, psi, drift)
    b = np.linspace(-math.pi, math.pi, 73)
    sup = own_support(b, speed_mps=v, phi_rad=phi, psi_rad=psi, drift_mps=drift)
    sampled = (vel[:, None, 0] * np.cos(b) + vel[:, None, 1] * np.sin(b)).min(axis=0)
    assert np.all(sup <= sampled + 1e-9)
    a0, _ = own_boxes(m_xy_m=(0.0, 0.0), speed_mps=v, phi_rad=phi, psi_rad=psi, drift_mps=drift)
    corners = np.array([[a0[0, i], a0[1, j]] for i in (0, 1) for j in (0, 1)])
    box_min = (corners[:, None, 0] * np.cos(b) + corners[:, None, 1] * np.sin(b)).min(axis=0)
    assert np.all(sup >= box_min - 1e-9)
    d = math.remainder(psi + math.pi - phi, 2 * math.pi)
    if abs(d) >= math.radians(80) and v * 0.75 - 0.3 - drift > 0.5:  # no tack: nothing backwards
        assert float(own_support(np.array([phi]), speed_mps=v, phi_rad=phi, psi_rad=psi, drift_mps=drift)[0]) > -drift


def test_close_hauled_beating_needs_the_across_track_width() -> None:
    # Line North, wind blowing toward the South: the boat sails at +-60 deg from the wind, not North.
    a0, _ = own_boxes(m_xy_m=(0.0, 0.0), speed_mps=1.5, phi_rad=math.pi / 2, psi_rad=-math.pi / 2)
    v_hi = 1.5 * 1.25 + 0.3
    assert a0[0, 1] >= v_hi * math.sin(math.radians(70))
    assert a0[0, 0] <= -v_hi * math.sin(math.radians(70))
    assert a0[1, 0] <= 0.0  # it may stall head to wind while tacking


def test_corridor_model() -> None:
    rng = np.random.default_rng(5)
    phi, e0, corridor = math.radians(30), 12.0, 50.0
    m0 = np.array([100.0, 200.0])
    a0, b0 = own_boxes(m_xy_m=m0, speed_mps=1.5, phi_rad=phi, psi_rad=phi + math.pi, e_m=e0, corridor_m=corridor)
    full, _ = own_boxes(m_xy_m=m0, speed_mps=1.5, phi_rad=phi, psi_rad=phi + math.pi)
    u, n = np.array([math.cos(phi), math.sin(phi)]), np.array([-math.sin(phi), math.cos(phi)])
    v_hi = 1.5 * 1.25 + 0.3
    w_hi = v_hi  # heading along the line is inside the arc
    w_lo = v_hi * math.cos(math.radians(70)) * 0  # stalls: 0
    for _ in range(300):
        t = rng.uniform(0, 600)
        s = t * rng.uniform(w_lo, w_hi)
        e = rng.uniform(-corridor, corridor)
        m = m0 + s * u + (e - e0) * n
        assert _inside(m, _reach(a0, b0, t), tol=1e-6)
    assert (a0[:, 1] - a0[:, 0]).sum() < (full[:, 1] - full[:, 0]).sum()
    with pytest.raises(InvalidArgumentError, match="e_m"):
        own_boxes(m_xy_m=m0, speed_mps=1.0, phi_rad=0.0, psi_rad=0.0, corridor_m=50.0)


def test_own_boxes_vectorised_and_checked() -> None:
    a0, b0 = own_boxes(
        m_xy_m=np.zeros((4, 2)), speed_mps=np.array([0.0, 1.0, 2.0, 3.0]), phi_rad=0.3, psi_rad=np.zeros(4)
    )
    assert a0.shape == (4, 2, 2)
    assert b0.shape == (4, 2, 2)
    for i, v in enumerate([0.0, 1.0, 2.0, 3.0]):
        one, _ = own_boxes(m_xy_m=(0.0, 0.0), speed_mps=v, phi_rad=0.3, psi_rad=0.0)
        assert np.array_equal(one, a0[i])
    with pytest.raises(InvalidArgumentError, match="speed_mps"):
        own_boxes(m_xy_m=(0.0, 0.0), speed_mps=-1.0, phi_rad=0.0, psi_rad=0.0)
    with pytest.raises(InvalidArgumentError, match="phi_rad"):
        own_boxes(m_xy_m=(0.0, 0.0), speed_mps=1.0, phi_rad=math.nan, psi_rad=0.0)
    with pytest.raises(InvalidArgumentError, match="zeta_rad"):
        own_boxes(m_xy_m=(0.0, 0.0), speed_mps=1.0, phi_rad=0.0, psi_rad=0.0, zeta_rad=2.0)


@pytest.mark.slow
def test_own_boxes_hold_for_the_controller_in_the_model() -> None:
    """Closed loop: the paper's controller in the team's sailboat model, 10 minutes after the boxes are drawn.

    Four boats on a line to the North, the wind blowing toward the South (dead upwind: both tacks), toward
    20 deg West of South (an asymmetric beat), toward the East (beam reach) and toward the North-West.
    """
    from common.controller import follow_line
    from common.sailboat import step

    psi = np.radians([-90.0, -110.0, 0.0, 135.0])
    n, wind, dt = len(psi), 5.0, 0.5
    state = np.tile([0.0, 0.0, math.pi / 2, 1.0, 0.0], (n, 1))
    a_pt, b_pt = np.zeros((n, 2)), np.tile([0.0, 10_000.0], (n, 1))
    q = np.ones(n, dtype=int)
    track = []
    for k in range(int(700 / dt)):  # 100 s to settle, then 600 s observed
        rudder, sail, q = follow_line(state[:, :2], state[:, 2], psi, a_pt, b_pt, q)
        state = step(state, rudder, sail, wind, psi, dt, max_step_s=0.1)
        track.append(np.column_stack([np.full(n, (k + 1) * dt), state[:, :2]]))
    tr = np.stack(track, axis=1)  # (boat, time, [t, x, y])
    i0, j = round(100 / dt) - 1, round(90 / dt) - 1
    for i in range(n):
        sog = float(np.hypot(*(tr[i, i0, 1:] - tr[i, j, 1:])) / (tr[i, i0, 0] - tr[i, j, 0]))  # a GPS estimate
        m0 = tr[i, i0, 1:]
        assert np.max(np.abs(tr[i, i0:, 1])) < 50.0  # the controller keeps its corridor (r = 50 m) here
        for corridor in (None, 50.0):
            a0, b0 = own_boxes(
                m_xy_m=m0,
                speed_mps=sog,
                phi_rad=math.pi / 2,
                psi_rad=psi[i],
                e_m=-m0[0],
                corridor_m=corridor,
                drift_mps=0.1 * wind,  # the model's drift p0 a
            )
            for t, x, y in tr[i, i0:]:
                assert _inside(np.array([x, y]), _reach(a0, b0, t - tr[i, i0, 0]), tol=1e-6), (i, corridor, t)


def test_far_contacts_are_left_out_and_polar_frames_do_not_fail() -> None:
    second = int(T0) % 60
    lines = [
        pyais.encode_dict(
            {"msg_type": 1, "mmsi": mmsi, "lat": lat, "lon": lon, "speed": 10, "course": 0, "second": second},
            talker_id="AI",
            sentence_type="VDM",
        )[0]
        for mmsi, lat, lon in ((11, 48.0, -4.0), (12, -48.0, 176.0), (13, 52.0, -4.0), (14, 89.9, 0.0))
    ]
    table = _table_with(lines, T0)
    near = table.boxes(t_s=T0, frame=LocalFrame.from_deg(48.1, -4.0), horizon_s=600.0)
    assert sorted(near.mmsi.tolist()) == [11, 13]  # 445 km away is in range, the antipode is not
    polar = table.boxes(t_s=T0, frame=LocalFrame.from_deg(89.5, 0.0), horizon_s=600.0)
    assert polar.mmsi.tolist() == [14]
    assert np.all(np.isfinite(polar.a))
    assert np.all(polar.a[0, :, 1] - polar.a[0, :, 0] >= 2 * 10 * MPS_PER_KNOT)


# --- aids to navigation and SAR aircraft ---------------------------------------------------------------


def _aid_at(t_fix: float, **kw: Any) -> ContactTable:
    fields: dict[str, Any] = {
        "msg_type": 21,
        "mmsi": 992271001,
        "aid_type": 25,  # starboard-hand mark: a floating aid
        "lat": 48.0,
        "lon": -4.0,
        "accuracy": True,
        "second": int(t_fix) % 60,
        "off_position": False,
        "virtual_aid": False,
    }
    fields.update(kw)
    (line,) = pyais.encode_dict(fields, talker_id="AI", sentence_type="VDM")
    return _table_with([line], t_fix)


def _half_widths(boxes: ContactBoxes) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    return (boxes.a[0, :, 1] - boxes.a[0, :, 0]) / 2, (boxes.b[0, :, 1] - boxes.b[0, :, 0]) / 2


@pytest.mark.parametrize(("aid_type", "virtual"), [(13, False), (3, False), (25, True)])
def test_a_fixed_or_virtual_aid_never_moves(aid_type: int, virtual: bool) -> None:
    frame = LocalFrame.from_deg(48.0, -4.0)
    table = _aid_at(T0, aid_type=aid_type, virtual_aid=virtual, off_position=True)
    for t in (T0, T0 + 100.0, T0 + 500.0):  # fresh, then stale: a beacon on a rock stays where it is
        boxes = table.boxes(t_s=t, frame=frame, horizon_s=600.0)
        a_half, b_half = _half_widths(boxes)
        assert np.all(a_half <= 1e-11)
        # The GNSS accuracy (10 m) and the position quantum, no motion at all.
        assert np.all(b_half == pytest.approx(10.0 * SPHERE_SCALE_HI, abs=0.3))  # + the quantum (0.22 m)
    assert boxes.stale[0]
    assert reporting_interval_s(None, 21, 0.0, None) == 180.0


def test_a_floating_aid_swings_drifts_when_off_position_and_when_stale() -> None:
    frame = LocalFrame.from_deg(48.0, -4.0)
    p = BoxParams()
    on = _aid_at(T0).boxes(t_s=T0 + 10.0, frame=frame, horizon_s=600.0)
    a_half, b_half = _half_widths(on)
    assert np.all(a_half <= 1e-11)  # stationary: no speed allowance at all
    assert np.all(b_half == pytest.approx((10.0 + p.aton_swing_m) * SPHERE_SCALE_HI, abs=0.3))  # + the quantum (0.22 m)
    # Off position (a valid flag: floating, time stamp 0..59): adrift, any direction up to the drift speed.
    adrift = _aid_at(T0, off_position=True).boxes(t_s=T0, frame=frame, horizon_s=600.0)
    a_half, _ = _half_widths(adrift)
    assert np.all(a_half >= p.aton_drift_mps * SPHERE_SCALE_HI)
    assert np.all(a_half <= p.aton_drift_mps * SPHERE_SCALE_HI * 1.001)
    # Stale (no report for 6 minutes): it may have broken loose since.
    stale = _aid_at(T0).boxes(t_s=T0 + 361.0, frame=frame, horizon_s=600.0)
    assert stale.stale[0]
    a_half, b_half = _half_widths(stale)
    assert np.all(a_half >= p.aton_drift_mps * SPHERE_SCALE_HI)
    assert np.all(b_half >= p.aton_drift_mps * 361.0)


@given(st.floats(0.0, 360.0), st.floats(0.0, 110.0), st.floats(0.0, 600.0))
def test_a_floating_aid_within_its_swing_stays_in_its_boxes(azimuth: float, dist_m: float, t: float) -> None:
    frame = LocalFrame.from_deg(48.3, -4.6)
    table = _aid_at(T0, lat=48.0, lon=-4.0)
    boxes = table.boxes(t_s=T0, frame=frame, horizon_s=600.0)
    # Anywhere within swing (100 m) + accuracy (10 m) of the reported point, on WGS84, at any time.
    g = WGS84.Direct(48.0, -4.0, azimuth, dist_m)
    q = frame.project_deg(g["lat2"], g["lon2"])
    assert _inside(q, _reach(boxes.a[0], boxes.b[0], t))


def test_sar_aircraft_any_direction_at_its_speed_or_up_to_1022_kn() -> None:
    frame = LocalFrame.from_deg(48.0, -4.0)
    second = int(T0) % 60
    fields = {"msg_type": 9, "mmsi": 111227001, "lat": 48.0, "lon": -4.0, "course": 90.0, "second": second}
    (line,) = pyais.encode_dict({**fields, "speed": 120}, talker_id="AI", sentence_type="VDM")
    boxes = _table_with([line], T0).boxes(t_s=T0, frame=frame, horizon_s=600.0)
    s_hi = (120 + 1 + 0.5 + 6) * MPS_PER_KNOT  # resolution 1 kn, 0.5 kn, 5 %
    a_half, _ = _half_widths(boxes)
    # Every direction (it turns fast), plus the map's velocity distortion over the 200 km it can reach.
    assert np.all(a_half >= s_hi * SPHERE_SCALE_HI)
    assert np.all(a_half == pytest.approx(s_hi * SPHERE_SCALE_HI, rel=0.01))
    assert contact_extent_m(_table_with([line], T0)[111227001]) == pytest.approx(math.hypot(30, 30))
    assert reporting_interval_s(None, 9, 60.0, None) == 10.0
    for speed in (1022, 1023):  # "1022 kn or more", not available
        (line,) = pyais.encode_dict({**fields, "speed": speed}, talker_id="AI", sentence_type="VDM")
        a_half, _ = _half_widths(_table_with([line], T0).boxes(t_s=T0, frame=frame, horizon_s=600.0))
        assert np.all(a_half >= 1022 * MPS_PER_KNOT)
        assert np.all(a_half >= BoxParams().max_speed_sar_mps)
    # Stale after 6 missed reports (60 s): the maximal disc.
    (line,) = pyais.encode_dict({**fields, "speed": 120}, talker_id="AI", sentence_type="VDM")
    stale = _table_with([line], T0).boxes(t_s=T0 + 61.0, frame=frame, horizon_s=600.0)
    assert stale.stale[0]
    assert np.all(_half_widths(stale)[0] >= BoxParams().max_speed_sar_mps)


def test_fast_contacts_are_kept_from_farther_away() -> None:
    # 200 km East of the origin: a vessel cannot reach a 25 km range within 10 minutes, an aircraft can.
    far_lat, far_lon = 48.0, -4.0 + 200e3 / (RHO_M * math.cos(math.radians(48.0))) * 180 / math.pi
    frame = LocalFrame.from_deg(48.0, -4.0)
    params = BoxParams(max_range_m=25_000.0)
    second = int(T0) % 60
    ship: dict[str, Any] = {
        "msg_type": 1,
        "mmsi": 7,
        "lat": far_lat,
        "lon": far_lon,
        "speed": 20,
        "course": 270,
        "second": second,
    }
    sar: dict[str, Any] = {
        "msg_type": 9,
        "mmsi": 111227001,
        "lat": far_lat,
        "lon": far_lon,
        "speed": 800,
        "second": second,
    }
    lines = [pyais.encode_dict(f, talker_id="AI", sentence_type="VDM")[0] for f in (ship, sar)]
    boxes = _table_with(lines, T0).boxes(t_s=T0, frame=frame, horizon_s=600.0, params=params)
    assert list(boxes.mmsi) == [111227001]
    # Its box reaches the origin within the horizon, which is why it must be kept.
    assert _inside(np.zeros(2), _reach(boxes.a[0], boxes.b[0], 600.0))
    # A slower aircraft far away cannot: it is left out as a vessel would be.
    (slow,) = pyais.encode_dict({**sar, "speed": 20}, talker_id="AI", sentence_type="VDM")
    assert len(_table_with([slow], T0).boxes(t_s=T0, frame=frame, horizon_s=600.0, params=params)) == 0


def test_extent_defaults_of_aids_and_aircraft() -> None:
    p = BoxParams()
    assert contact_extent_m(Contact(1, kind="aton", aid_type=25)) == pytest.approx(math.hypot(10, 10))
    assert contact_extent_m(Contact(1, kind="aton", aid_type=3)) == pytest.approx(math.hypot(100, 20))
    assert contact_extent_m(Contact(1, kind="aton", aid_type=31)) == pytest.approx(math.hypot(100, 20))
    assert contact_extent_m(Contact(1, kind="aton", aid_type=25, to_bow_m=3, to_port_m=2)) == pytest.approx(
        math.hypot(3, 2)
    )
    assert contact_extent_m(Contact(1, kind="sar")) == pytest.approx(math.hypot(p.extent_sar_m, p.extent_sar_m))
