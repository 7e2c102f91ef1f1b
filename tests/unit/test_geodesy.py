"""common.geodesy against independent computations: geographiclib (Karney's geodesics), finite differences,
closed-form spherical cases, and the flat controller of Section 2 in a local tangent frame.

The oracle for cross-track distances is geographiclib's ``Geodesic(6371000, 0)``, a sphere of the contract's
radius; it never calls common.geodesy. ``Geodesic.WGS84`` measures how far the spherical model is from the
ellipsoid (documented in docs/geodesy.md; asserted here only as a bound).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import pytest
from geographiclib.geodesic import Geodesic
from hypothesis import example, given
from hypothesis import strategies as st

from common.controller import ControllerParams, decide, follow_line
from common.errors import DegenerateLineError, InvalidArgumentError
from common.geodesy import (
    GEODETIC,
    MIN_LINE_M,
    RHO_M,
    course_rad,
    cross_track_m,
    destination,
    distance_m,
    enu_from_lonlat,
    enu_rotation,
    follow_line_geodetic,
    grid_convergence_rad,
    line_frame,
    lonlat_from_enu,
    remaining_m,
    to_ecef,
)

SPHERE = Geodesic(RHO_M, 0.0)
WGS84 = Geodesic.WGS84
HALF_PI = math.pi / 2

LonLat = tuple[float, float]


# ----------------------------------------------------------------------------------------------------------
# Independent oracles (geographiclib only; degrees, azimuths clockwise from North)


def _ll(p: LonLat) -> tuple[float, float]:
    """(lon_rad, lat_rad) -> (lat_deg, lon_deg), geographiclib's argument order."""
    return math.degrees(p[1]), math.degrees(p[0])


def _rad(lat_deg: float, lon_deg: float) -> LonLat:
    return math.radians(lon_deg), math.radians(lat_deg)


def oracle_cross_track(geod: Geodesic, m: LonLat, a: LonLat, b: LonLat) -> tuple[float, dict[str, float]]:
    """Signed distance from m to the geodesic through a and b (> 0 left), and the foot point (a Position dict).

    The intercept method: move along the geodesic a->b until the geodesic to m leaves it at a right angle.
    The along-track correction uses the spherical right-triangle relation tan(x) = tan(d) cos(A): exact on the
    sphere (one or two iterations), a contraction on the ellipsoid.
    """
    line = geod.InverseLine(*_ll(a), *_ll(b))
    s = 0.0
    for _ in range(200):
        foot = line.Position(s)
        inv = geod.Inverse(foot["lat2"], foot["lon2"], *_ll(m))
        d, rel = inv["s12"], math.radians(inv["azi1"] - foot["azi2"])
        step = RHO_M * math.atan2(math.sin(d / RHO_M) * math.cos(rel), math.cos(d / RHO_M))
        s += step
        if abs(step) < 1e-7:
            break
    else:  # pragma: no cover - the oracle itself failed
        raise AssertionError("intercept iteration did not converge")
    # m is left of the line when its azimuth from the foot is the line's azimuth minus 90 degrees.
    return math.copysign(d, -math.sin(rel)), foot


def sphere_case(
    lat_deg: float, lon_deg: float, azi_deg: float, length_m: float, along: float, off_m: float
) -> tuple[LonLat, LonLat, LonLat]:
    """a, b (length_m apart, initial azimuth azi_deg) and m, off_m to the left of the point at along*length_m.

    Built with geographiclib on the sphere, so on the sphere the exact cross-track distance of m is off_m.
    """
    line = SPHERE.Line(lat_deg, lon_deg, azi_deg)
    end = line.Position(length_m)
    foot = line.Position(along * length_m)
    side = SPHERE.Direct(foot["lat2"], foot["lon2"], foot["azi2"] - 90.0, off_m)
    return _rad(lat_deg, lon_deg), _rad(end["lat2"], end["lon2"]), _rad(side["lat2"], side["lon2"])


def chord_phi(m: LonLat, a: LonLat, b: LonLat) -> float:
    """The paper's Step 5 as printed (with its matrix separators restored): atan2 of M (b - a)."""
    lx, ly = m
    M = np.array(
        [
            [-math.sin(lx), math.cos(lx), 0.0],
            [-math.cos(lx) * math.sin(ly), -math.sin(lx) * math.sin(ly), math.cos(ly)],
        ]
    )
    v = M @ (to_ecef(b) - to_ecef(a))
    return math.atan2(v[1], v[0])  # Python order (y, x): the angle from East


def ang_diff(x: float, y: float) -> float:
    return abs(math.remainder(x - y, 2 * math.pi))


# Strategies: latitudes up to 70 degrees for a, lines from 1 to 1000 km, m up to a line length off the line.
lat70 = st.floats(-70.0, 70.0)
lon180 = st.floats(-180.0, 180.0)
azimuth = st.floats(-180.0, 180.0)
log_length = st.floats(3.0, 6.0)
along = st.floats(-0.5, 1.5)
off_fraction = st.floats(-1.0, 1.0)


# ----------------------------------------------------------------------------------------------------------
# Eq. (1), J, R, M


def test_to_ecef_known_values() -> None:
    np.testing.assert_allclose(to_ecef((0.0, 0.0)), [RHO_M, 0.0, 0.0], atol=1e-9)
    np.testing.assert_allclose(to_ecef((HALF_PI, 0.0)), [0.0, RHO_M, 0.0], atol=1e-9)
    np.testing.assert_allclose(to_ecef((1.234, HALF_PI)), [0.0, 0.0, RHO_M], atol=1e-9)
    np.testing.assert_allclose(to_ecef((math.pi, -HALF_PI / 3)), [-RHO_M * math.sqrt(3) / 2, 0, -RHO_M / 2], atol=1e-6)
    batch = to_ecef(np.array([[0.1, 0.2], [-3.0, 1.5]]))
    assert batch.shape == (2, 3)
    np.testing.assert_allclose(np.linalg.norm(batch, axis=1), RHO_M, rtol=1e-15)


@given(st.floats(-math.pi, math.pi), st.floats(-1.5, 1.5))
@example(0.0, 0.0)
@example(-0.0, -0.0)
@example(math.pi, 1.5)
def test_rotation_is_the_normalised_jacobian(lon: float, lat: float) -> None:
    """R = J with normalised columns, J from central differences of eq. (1) in (lon, lat, rho)."""
    h = 1e-6
    d_lon = (to_ecef((lon + h, lat)) - to_ecef((lon - h, lat))) / (2 * h)
    d_lat = (to_ecef((lon, lat + h)) - to_ecef((lon, lat - h))) / (2 * h)
    d_rho = to_ecef((lon, lat)) / RHO_M  # eq. (1) is linear in rho
    J = np.column_stack([d_lon, d_lat, d_rho])
    R_num = J / np.linalg.norm(J, axis=0)
    R = enu_rotation((lon, lat))
    np.testing.assert_allclose(R, R_num, atol=1e-8)
    np.testing.assert_allclose(R.T @ R, np.eye(3), atol=1e-15)
    assert np.linalg.det(R) == pytest.approx(1.0)  # (E, N, U) is right-handed
    # The third column is the radial unit vector (the paper's J lost the separator before it).
    np.testing.assert_allclose(R[:, 2], to_ecef((lon, lat)) / RHO_M, atol=1e-15)
    # The paper's M (restored): rows E^T and N^T at the point.
    M = np.array(
        [
            [-math.sin(lon), math.cos(lon), 0.0],
            [-math.cos(lon) * math.sin(lat), -math.sin(lon) * math.sin(lat), math.cos(lat)],
        ]
    )
    np.testing.assert_allclose(R.T[:2], M, atol=1e-15)


# ----------------------------------------------------------------------------------------------------------
# Step 2: the cross-track distance


def test_printed_normal_is_not_a_unit_vector() -> None:
    """The paper's n = a^b/(|a||b|) has norm sin(aob): its e is the true one times sin(aob) (docs §2)."""
    a, b, m = sphere_case(45.0, 10.0, 30.0, 1000.0, 0.5, 100.0)
    A, B, Mv = to_ecef(a), to_ecef(b), to_ecef(m)
    n_printed = np.cross(A, B) / (np.linalg.norm(A) * np.linalg.norm(B))
    sin_aob = math.sin(1000.0 / RHO_M)
    assert np.linalg.norm(n_printed) == pytest.approx(sin_aob, rel=1e-6)
    e_printed = float(Mv @ n_printed)
    assert e_printed == pytest.approx(100.0 * sin_aob, rel=1e-6)  # 1.6 cm instead of 100 m
    assert cross_track_m(m, a, b) == pytest.approx(100.0, rel=1e-9)
    # With the unit normal, m^T n is rho sin(delta) (we return the arc rho delta: 4e-11 relative apart here).
    # The naive cross product of two nearly equal ECEF vectors loses about eps/sin(aob) of its direction,
    # i.e. up to rho eps/sin(aob) ~ 1e-5 m here; common.geodesy avoids that cancellation (docs §2).
    n_unit = np.cross(A, B) / np.linalg.norm(np.cross(A, B))
    assert float(Mv @ n_unit) == pytest.approx(RHO_M * math.sin(100.0 / RHO_M), abs=2e-5)


@pytest.mark.parametrize("along_frac", [0.0, 1.0, 0.5, -3.0, 7.0])
def test_point_on_the_great_circle_gives_zero(along_frac: float) -> None:
    a, b, m = sphere_case(37.0, -122.0, 250.0, 5000.0, along_frac, 0.0)
    assert abs(cross_track_m(m, a, b)) < 1e-6
    assert cross_track_m(a, a, b) == pytest.approx(0.0, abs=1e-9)
    assert cross_track_m(b, a, b) == pytest.approx(0.0, abs=1e-9)


@pytest.mark.parametrize("lat", [0.0, -0.0, 1e-9, 0.3, -0.7, 1.5])
@pytest.mark.parametrize("lon", [0.0, 2.0, math.pi, -math.pi])
def test_equator_lines(lat: float, lon: float) -> None:
    """Eastward along the equator the distance is rho * lat, positive North (on the left)."""
    a, b = (lon - 0.01, 0.0), (lon + 0.02, -0.0)
    assert cross_track_m((lon, lat), a, b) == pytest.approx(RHO_M * lat, rel=1e-12, abs=1e-9)
    assert cross_track_m((lon, lat), b, a) == pytest.approx(-RHO_M * lat, rel=1e-12, abs=1e-9)


def test_poles_of_an_equator_line() -> None:
    a, b = (0.0, 0.0), (0.001, 0.0)
    assert cross_track_m((2.0, HALF_PI), a, b) == pytest.approx(RHO_M * HALF_PI, rel=1e-15)
    assert cross_track_m((-1.0, -HALF_PI), a, b) == pytest.approx(-RHO_M * HALF_PI, rel=1e-15)


def test_meridian_line_and_sides() -> None:
    """Northward along the Greenwich meridian: East is on the right (e < 0); rho asin(cos(lat) sin(dlon))."""
    a, b = (0.0, 0.1), (0.0, 0.2)
    for dlon, lat in [(0.01, 0.0), (0.2, 0.7), (-0.3, -1.0)]:
        expected = -RHO_M * math.asin(math.cos(lat) * math.sin(dlon))
        assert cross_track_m((dlon, lat), a, b) == pytest.approx(expected, rel=1e-12)
    # A line over the North pole (lon 0 northward, then down lon pi): the great circle is the meridian 0/pi.
    over_pole = ((0.0, 1.4), (math.pi, 1.4))
    assert cross_track_m((HALF_PI, 1.0), *over_pole) == pytest.approx(-RHO_M * math.asin(math.cos(1.0)), rel=1e-12)


@given(lat70, lon180, azimuth, log_length, along, off_fraction)
@example(10.0, 179.9, 90.0, 5.0, 0.5, 0.1)  # across the antimeridian, eastward
@example(-60.0, -179.95, -80.0, 4.0, 0.7, -0.3)  # across it westward
@example(70.0, 180.0, 0.0, 6.0, 1.5, 1.0)  # 1000 km toward the pole, m beyond b
@example(0.0, -0.0, -0.0, 3.0, -0.0, -0.0)  # on the line at a
@example(-0.0, 0.0, 180.0, 3.0, 0.0, 1e-9)
def test_cross_track_matches_geographiclib_sphere(
    lat: float, lon: float, azi: float, log_len: float, s: float, off: float
) -> None:
    length = 10.0**log_len
    off_m = off * length
    a, b, m = sphere_case(lat, lon, azi, length, s, off_m)
    ref, _ = oracle_cross_track(SPHERE, m, a, b)
    assert ref == pytest.approx(off_m, rel=1e-9, abs=1e-6)  # the oracle agrees with the construction
    e = cross_track_m(m, a, b)
    # The brief asks for 0.5 %; on the sphere the two agree to rounding (micrometres), sign included.
    assert abs(e - ref) <= 1e-9 * abs(ref) + 1e-6
    assert abs(e - ref) <= 0.005 * abs(ref) + 1e-6
    if abs(ref) > 1e-6:
        assert math.copysign(1.0, e) == math.copysign(1.0, ref)


@given(lat70, lon180, azimuth, log_length, along, off_fraction)
@example(0.0, 20.0, 90.0, 5.0, 0.5, 0.5)  # East-West line on the equator: the largest radius ratio
@example(10.0, 179.9, 90.0, 6.0, 0.5, 0.1)
def test_cross_track_vs_wgs84_ellipsoid(
    lat: float, lon: float, azi: float, log_len: float, s: float, off: float
) -> None:
    """The sphere against the ellipsoid (same lon/lat read as geodetic): a model error, bounded not removed.

    Two parts (docs/geodesy.md §4): the ratio of rho to the ellipsoid's radius of curvature across the line,
    within [-0.45 %, +0.57 %] (a (1 - e^2) = 6 335 439 m on the equator to a / sqrt(1 - e^2) = 6 399 594 m at
    the poles), and the different shape of the line through the same a and b: the great circle lies up to
    about 1.25e-3 L^2/rho from the geodesic for points between -L/2 and 1.5 L along it (1.9 m for 100 km,
    195 m for 1000 km; measured by tests/bench/bench_geodesy.py).
    """
    length = 10.0**log_len
    a, b, m = sphere_case(lat, lon, azi, length, s, off * length)
    ref, _ = oracle_cross_track(WGS84, m, a, b)
    e = cross_track_m(m, a, b)
    assert abs(e - ref) <= 0.0058 * abs(ref) + 2e-3 * length**2 / RHO_M + 1e-6


def test_oracle_agrees_with_dense_sampling() -> None:
    """The intercept oracle is itself checked against a brute-force minimum over the geodesic (WGS84)."""
    a, b, m = sphere_case(48.0, -4.5, 200.0, 50_000.0, 0.3, 2_000.0)
    ref, foot = oracle_cross_track(WGS84, m, a, b)
    line = WGS84.InverseLine(*_ll(a), *_ll(b))
    center = foot["s12"]  # the foot's arc length from a along the line
    best = min(
        WGS84.Inverse(p["lat2"], p["lon2"], *_ll(m))["s12"]
        for p in (line.Position(s) for s in np.linspace(center - 100.0, center + 100.0, 2001))
    )
    assert abs(ref) == pytest.approx(best, abs=1e-3)
    assert ref > 0  # m was put on the left


# ----------------------------------------------------------------------------------------------------------
# Step 5: the line angle phi


@pytest.mark.parametrize(
    ("a", "b", "m", "phi"),
    [
        ((0.0, 0.0), (0.0, 0.01), (0.0, 0.005), HALF_PI),  # due North along a meridian
        ((0.3, -0.2), (0.3, -0.25), (0.3, -0.21), -HALF_PI),  # due South
        ((0.0, 0.0), (0.01, 0.0), (0.004, 0.0), 0.0),  # due East on the equator
        ((0.0, 0.0), (-0.01, 0.0), (-0.004, 0.0), math.pi),  # due West
        ((0.0, 0.0), (0.01, 0.0), (0.004, 0.6), 0.0),  # off an equator line: its parallels run East
        ((math.pi, 0.0), (-math.pi + 0.01, 0.0), (-math.pi, 0.0), 0.0),  # East across the antimeridian
    ],
)
def test_phi_known_values(a: LonLat, b: LonLat, m: LonLat, phi: float) -> None:
    assert ang_diff(line_frame(m, a, b)[1], phi) < 1e-12


def test_phi_north_east_and_off_a_meridian() -> None:
    # A great circle leaving the equator with azimuth 45 degrees has course pi/4 there.
    a, b, _ = sphere_case(0.0, 0.0, 45.0, 10_000.0, 0.0, 0.0)
    assert ang_diff(line_frame(a, a, b)[1], math.pi / 4) < 1e-12
    # Off the Greenwich meridian (northward line), at (10 deg E, 45 deg N): n = -E(lon 0) = (0, -1, 0), so
    # phi = atan2(-n.E_m, n.N_m) = atan2(cos 10, sin 45 sin 10): slightly East of North.
    lon, lat = math.radians(10.0), math.radians(45.0)
    expected = math.atan2(math.cos(lon), math.sin(lat) * math.sin(lon))
    assert ang_diff(line_frame((lon, lat), (0.0, 0.1), (0.0, 0.2))[1], expected) < 1e-12


@given(lat70, lon180, azimuth, log_length, along, off_fraction)
@example(10.0, 179.9, 90.0, 5.0, 0.5, 0.1)
@example(-0.0, -180.0, -0.0, 3.0, 0.0, 0.0)
@example(0.0, 15.0, 51.0, 4.5, 0.0, 5.960464477539063e-08)  # m 2 mm off the line
def test_phi_is_the_course_at_the_foot_carried_to_m(
    lat: float, lon: float, azi: float, log_len: float, s: float, off: float
) -> None:
    """phi at m = the great circle's azimuth at the foot point, carried along the perpendicular (geographiclib).

    Along the perpendicular geodesic foot->m the carried direction keeps its angle (90 degrees) with it: its
    azimuth at m is azi2(foot->m) + 90 for m on the left, - 90 on the right.
    """
    length = 10.0**log_len
    a, b, m = sphere_case(lat, lon, azi, length, s, off * length)
    _, foot = oracle_cross_track(SPHERE, m, a, b)
    phi = line_frame(m, a, b)[1]
    d = abs(off * length)
    # The oracle's two ways, each with its own error: the perpendicular's azimuth from Inverse over d metres
    # is good to geographiclib's ~15 nm over d (useless at millimetres); the foot's azimuth differs from the
    # carried one by the transport over d, at most d tan(70 deg) / rho.
    if d < 0.2:
        expected_azi = foot["azi2"]
        tol = 1e-7 + 3.0 * d / RHO_M
    else:
        perp = SPHERE.Inverse(foot["lat2"], foot["lon2"], *_ll(m))
        expected_azi = perp["azi2"] + math.copysign(90.0, off)
        tol = 1e-7 + 2e-8 / d
    assert ang_diff(phi, math.radians(90.0 - expected_azi)) < tol


@given(lat70, lon180, st.floats(-math.pi, math.pi), log_length, along, off_fraction)
@example(0.0, 179.9, 0.0, 6.0, 1.5, 1.0)
def test_chord_phi_differs_by_the_derived_term(
    lat: float, lon: float, course: float, log_len: float, s: float, off: float
) -> None:
    """The paper's chord angle = our phi - atan(sin(delta) tan(sigma - L/2)) (docs §3): 0 on the line."""
    length = 10.0**log_len
    a = _rad(lat, lon)
    b = destination(a, course, length)
    foot = destination(a, course, s * length)
    m = destination(foot, line_frame(foot, a, b)[1] + HALF_PI, off * length)
    e, phi = line_frame(m, a, b)
    predicted = phi - math.atan(math.sin(e / RHO_M) * math.tan((s * length - length / 2) / RHO_M))
    assert ang_diff(chord_phi(m, a, b), predicted) < 1e-9
    assert ang_diff(chord_phi(foot, a, b), line_frame(foot, a, b)[1]) < 1e-9


# ----------------------------------------------------------------------------------------------------------
# Why phi is the parallel direction: de/dt = v sin(theta - phi)


@given(lat70, lon180, st.floats(-math.pi, math.pi), log_length, along, off_fraction, st.floats(-math.pi, math.pi))
@example(89.0, 0.0, 0.0, 6.0, 0.5, 0.9, 1.0)
def test_cross_track_rate_is_the_flat_one(
    lat: float, lon: float, course: float, log_len: float, s: float, off: float, theta: float
) -> None:
    """Moving 1 m at heading theta (East-North frame at m) changes e by sin(theta - phi) metres."""
    length = 10.0**log_len
    a = _rad(lat, lon)
    b = destination(a, course, length)
    m = destination(destination(a, course, s * length), course + HALF_PI, 0.9 * off * length)
    e0, phi = line_frame(m, a, b)
    h = 0.5
    e_plus = cross_track_m(destination(m, theta, h), a, b)
    e_minus = cross_track_m(destination(m, theta, -h), a, b)
    assert (e_plus - e_minus) / (2 * h) == pytest.approx(math.sin(theta - phi), abs=1e-6)
    del e0


# ----------------------------------------------------------------------------------------------------------
# remaining_m


@given(lat70, lon180, azimuth, log_length, st.floats(-0.5, 1.5), off_fraction)
@example(10.0, 179.9, 90.0, 5.0, 1.0, 0.0)
@example(0.0, -0.0, -0.0, 3.0, 1.2, -0.0)
def test_remaining_matches_geographiclib(
    lat: float, lon: float, azi: float, log_len: float, s: float, off: float
) -> None:
    """Signed distance to the geodesic through b perpendicular to a->b: > 0 before b, < 0 after."""
    length = 10.0**log_len
    a, b, m = sphere_case(lat, lon, azi, length, s, off * length)
    for geod, rel_tol in ((SPHERE, 1e-9), (WGS84, 0.0058)):
        line = geod.InverseLine(*_ll(a), *_ll(b))
        azi_b = line.Position(line.s13)["azi2"]
        # The perpendicular through b pointing to the left of the travel direction: a is on its left.
        perp_end = geod.Direct(*_ll(b), azi_b - 90.0, 1000.0)
        ref, _ = oracle_cross_track(geod, m, b, _rad(perp_end["lat2"], perp_end["lon2"]))
        rem = remaining_m(m, a, b)
        # Shape of the perpendicular (WGS84): same bound as for the cross-track test.
        # On WGS84 the perpendicular is pinned at b only, and the sphere's right angle is not the ellipsoid's
        # (same lon/lat, scales M/rho North and N/rho East differ by up to 0.67 %: each direction turns by up
        # to 3.4e-3 rad, the angle between two of them by up to 6.7e-3 rad).
        slack = 1e-6 if geod is SPHERE else 2e-3 * length**2 / RHO_M + 0.007 * abs(off) * length
        assert abs(rem - ref) <= rel_tol * abs(ref) + slack
    if geod is WGS84 and abs((1.0 - s) * length) > 1e-3:
        assert math.copysign(1.0, rem) == math.copysign(1.0, 1.0 - s)


@given(lat70, lon180, azimuth, log_length, st.floats(-0.5, 1.5), off_fraction)
@example(10.0, 179.9, 90.0, 5.0, 1.0, 0.0)
def test_measure_is_line_error_and_remaining_in_one_pass(
    lat: float, lon: float, azi: float, log_len: float, s: float, off: float
) -> None:
    """GEODETIC.measure (the follower's per-frame call, with the line's vectors cached) gives exactly the floats
    of line_error and remaining_m, on first use of a line and from the cache."""
    a, b, m = sphere_case(lat, lon, azi, 10.0**log_len, s, off * 10.0**log_len)
    expected = (*GEODETIC.line_error(m, a, b), GEODETIC.remaining_m(m, a, b))
    assert GEODETIC.measure(m, a, b) == expected
    assert GEODETIC.measure(m, a, b) == expected
    assert GEODETIC.measure(np.array(m), list(a), b) == expected  # the checked path, same numbers


def test_measure_raises_as_the_two_calls_do() -> None:
    a = _rad(45.0, 7.0)
    with pytest.raises(DegenerateLineError, match="b"):
        GEODETIC.measure(a, a, a)
    with pytest.raises(InvalidArgumentError, match="m"):
        GEODETIC.measure((math.nan, 0.1), a, _rad(45.1, 7.0))


@pytest.mark.parametrize(
    "bad_m", [(math.nan, 0.8), (0.1, math.inf), (0.1, 1.6), (7.0, 0.8), (0.1, 0.8, 0.0), ("0.1", 0.8), (0.1,)]
)
def test_a_cached_line_still_checks_the_point(bad_m: tuple[object, ...]) -> None:
    """Once a line is cached only m is checked on the per-frame path: a bad m must still raise, naming m."""
    a, b = _rad(45.0, 7.0), _rad(45.1, 7.0)
    GEODETIC.measure(_rad(45.05, 7.01), a, b)  # the line is now cached
    with pytest.raises(InvalidArgumentError, match="m"):
        GEODETIC.measure(bad_m, a, b)


def test_remaining_known_values() -> None:
    a, b, _ = sphere_case(45.0, 7.0, 123.0, 20_000.0, 0.0, 0.0)
    assert remaining_m(a, a, b) == pytest.approx(20_000.0, rel=1e-12)
    assert remaining_m(b, a, b) == pytest.approx(0.0, abs=1e-8)
    _, _, beyond = sphere_case(45.0, 7.0, 123.0, 20_000.0, 1.25, 300.0)
    # 5 km past b and 300 m to the side: the right spherical triangle gives rho asin(sin(5 km) cos(300 m)).
    expected = -RHO_M * math.asin(math.sin(5_000.0 / RHO_M) * math.cos(300.0 / RHO_M))
    assert remaining_m(beyond, a, b) == pytest.approx(expected, rel=1e-12)
    assert GEODETIC.remaining_m(beyond, a, b) == remaining_m(beyond, a, b)


# ----------------------------------------------------------------------------------------------------------
# Properties and edge cases


edge_lon = st.sampled_from([0.0, -0.0, math.pi, -math.pi, 1e-300, -1.0]) | st.floats(-math.pi, math.pi)
edge_lat = st.sampled_from([0.0, -0.0, HALF_PI - 1e-9, -HALF_PI + 1e-9, 1.5, -1.5]) | st.floats(-1.5, 1.5)
points = st.tuples(edge_lon, edge_lat)


def _chord_m(a: LonLat, b: LonLat) -> float:
    """rho sin(aob), the quantity the degeneracy threshold MIN_LINE_M applies to."""
    return RHO_M * math.sin(distance_m(a, b) / RHO_M)


@given(points, points, points, st.floats(-math.pi, math.pi))
@example((-0.0, -0.0), (math.pi, 0.0), (math.pi / 2, 0.0), -0.0)  # a at lon -0, b on the antimeridian
@example((math.pi, 0.1), (-math.pi, 0.2), (math.pi, 0.15), math.pi)  # lon +pi and -pi are one meridian
@example((0.0, HALF_PI - 1e-9), (1.0, 1.0), (2.0, 1.5), 0.5)  # near the pole
def test_properties(m: LonLat, a: LonLat, b: LonLat, shift: float) -> None:
    chord = _chord_m(a, b)
    if chord < 0.99 * MIN_LINE_M:
        with pytest.raises(DegenerateLineError):
            cross_track_m(m, a, b)
        return
    if chord < 1.0:  # usable but ill-conditioned far away (direction known to ~eps rho/chord): finite only
        if chord > 1.01 * MIN_LINE_M:
            assert math.isfinite(cross_track_m(m, a, b))
        return
    e, phi = line_frame(m, a, b)
    assert math.isfinite(e)
    assert -math.pi <= phi <= math.pi
    assert e == cross_track_m(m, a, b)
    assert abs(e) <= RHO_M * HALF_PI
    assert abs(e) <= distance_m(m, a) + 1e-6
    # Reversing the line flips the sign; mirroring in the equator flips it too.
    assert cross_track_m(m, b, a) == pytest.approx(-e, abs=1e-6)

    def mirror(p: LonLat) -> LonLat:
        return p[0], -p[1]

    assert cross_track_m(mirror(m), mirror(a), mirror(b)) == pytest.approx(-e, abs=1e-6)

    # A rotation about the polar axis changes nothing; nor does a longitude written 2 pi further.
    def sh(p: LonLat) -> LonLat:
        return math.remainder(p[0] + shift, 2 * math.pi), p[1]

    assert cross_track_m(sh(m), sh(a), sh(b)) == pytest.approx(e, abs=1e-6)
    wrapped = (m[0] + 2 * math.pi if m[0] <= 0 else m[0] - 2 * math.pi, m[1])
    assert cross_track_m(wrapped, a, b) == pytest.approx(e, abs=1e-6)
    # Batch path == scalar path.
    batch_e, batch_phi = np.asarray(line_frame(np.array([m, m]), np.array(a), np.array([b, b])))
    np.testing.assert_allclose(batch_e, [e, e], rtol=1e-12, atol=1e-6)
    if abs(abs(e) - RHO_M * HALF_PI) > 1.0:  # phi is undefined at the poles of the great circle
        assert ang_diff(float(batch_phi[0]), phi) < 1e-9
    assert float(np.asarray(remaining_m(np.array([m]), a, b))[0]) == pytest.approx(
        remaining_m(m, a, b), rel=1e-12, abs=1e-6
    )


def test_batch_shapes() -> None:
    rng = np.random.default_rng(7)
    m = np.column_stack([rng.uniform(-0.01, 0.01, 50), rng.uniform(0.5, 0.51, 50)])
    a, b = (0.0, 0.5), (0.005, 0.505)
    e = cross_track_m(m, a, b)
    assert isinstance(e, np.ndarray)
    assert e.shape == (50,)
    np.testing.assert_allclose(e, [cross_track_m(tuple(p), a, b) for p in m], rtol=1e-12, atol=1e-9)
    assert isinstance(cross_track_m(np.array([0.001, 0.5]), a, b), float)
    d = distance_m(m, a)
    assert isinstance(d, np.ndarray)
    np.testing.assert_allclose(d, [distance_m(tuple(p), a) for p in m], rtol=1e-12)


# ----------------------------------------------------------------------------------------------------------
# Distances, courses, destination, local frames


@given(lat70, lon180, azimuth, st.floats(0.0, 2.0e7))
@example(0.0, 0.0, 90.0, math.pi * RHO_M - 0.5)  # nearly antipodal
@example(0.0, 180.0, 0.0, 1e-3)
def test_distance_course_destination_vs_geographiclib(lat: float, lon: float, azi: float, dist: float) -> None:
    p = _rad(lat, lon)
    ref = SPHERE.Direct(lat, lon, azi, dist)
    q = _rad(ref["lat2"], ref["lon2"])
    assert distance_m(p, q) == pytest.approx(ref["s12"], rel=1e-11, abs=1e-6)
    theta = math.radians(90.0 - azi)
    got = destination(p, theta, dist)
    assert distance_m(got, q) < 1e-6
    assert -math.pi <= got[0] <= math.pi
    if 1.0 < dist < math.pi * RHO_M - 1.0:
        assert ang_diff(course_rad(p, q), theta) < 1e-7


@given(lat70, lon180, st.floats(-math.pi, math.pi), st.floats(0.0, 200_000.0))
@example(0.0, 180.0, 0.0, 0.0)
@example(89.999, -180.0, 1.0, 150_000.0)  # across the pole
def test_enu_round_trip_and_exact_radius(lat: float, lon: float, beta: float, dist: float) -> None:
    origin = _rad(lat, lon)
    p = destination(origin, beta, dist)
    xy = enu_from_lonlat(origin, p)
    assert math.hypot(*xy) == pytest.approx(dist, rel=1e-12, abs=1e-6)  # distances from the origin are exact
    if dist > 1e-3:
        assert ang_diff(math.atan2(xy[1], xy[0]), beta) * dist < 1e-8  # so are the courses (to 10 nm)
    back = lonlat_from_enu(origin, xy)
    assert distance_m(tuple(back), p) < 1e-6


def test_enu_distortion_bound() -> None:
    """Distances between two points within R of the origin: 1 <= flat/true <= c/sin(c), c = R/rho (docs §5)."""
    rng = np.random.default_rng(11)
    origin = (0.2, 0.8)
    for radius in (10_000.0, 100_000.0):
        xy = rng.uniform(-1.0, 1.0, (400, 2)) * radius / math.sqrt(2)
        ll = lonlat_from_enu(origin, xy)
        flat = np.hypot(*(xy[:200] - xy[200:]).T)
        true = distance_m(ll[:200], ll[200:])
        rel = np.abs(flat / true - 1.0)
        c = radius / RHO_M
        assert rel.max() <= c / math.sin(c) - 1.0  # ~ c^2/6, the largest stretch across the radius
        assert rel.max() > c**2 / 600  # the bound is not vacuous


def test_enu_frame_at_origin_is_east_north() -> None:
    origin = (-2.0, 0.9)
    east = enu_from_lonlat(origin, destination(origin, 0.0, 10.0))
    north = enu_from_lonlat(origin, destination(origin, HALF_PI, 10.0))
    np.testing.assert_allclose(east, [10.0, 0.0], atol=1e-8)
    np.testing.assert_allclose(north, [0.0, 10.0], atol=1e-8)
    np.testing.assert_allclose(enu_from_lonlat(origin, origin), [0.0, 0.0], atol=0.0)


@given(lat70, lon180, st.floats(-math.pi, math.pi), st.floats(0.0, 200_000.0), st.floats(-math.pi, math.pi))
@example(45.0, 0.0, 0.0, 100_000.0, HALF_PI)  # 100 km East at 45 N: true North is 0.9 deg West of grid North
@example(-0.0, 180.0, 1.0, 0.0, 0.0)
@example(60.0, 0.0, 2.0, 166_090.0, 0.0)  # found by hypothesis: beyond c^2, within c^2 sec^2(lat)
def test_grid_convergence(lat: float, lon: float, beta: float, dist: float, theta: float) -> None:
    """A short step at true course theta appears in the origin's grid at theta + gamma (docs §5)."""
    origin = _rad(lat, lon)
    p = destination(origin, beta, dist)
    gamma = grid_convergence_rad(origin, p)
    step = 0.1
    xy = enu_from_lonlat(origin, np.array([destination(p, theta, -step), destination(p, theta, step)]))
    theta_grid = math.atan2(*(xy[1] - xy[0])[::-1])
    c = dist / RHO_M
    non_conformal = 0.5 * (c / math.sin(c) - 1.0) * 1.01 if c > 0 else 0.0
    assert ang_diff(theta_grid, theta + gamma) <= non_conformal + 1e-7
    if dist > 1.0:  # the size quoted in the docstring
        expected = c * math.tan(origin[1]) * math.cos(beta)
        # First order in d/rho; the second-order term grows as sec^2(lat) (a sweep to 70 deg, 200 km gives at
        # most 0.49 c^2 sec^2(lat); c^2 alone failed at 60 N, 166 km).
        second = c * c / math.cos(origin[1]) ** 2
        assert gamma == pytest.approx(expected, rel=0.05, abs=second)
        assert abs(gamma - expected) <= 0.6 * second
    batch = np.asarray(grid_convergence_rad(origin, np.array([p, origin])))
    np.testing.assert_allclose(batch, [gamma, 0.0], atol=1e-12)


# ----------------------------------------------------------------------------------------------------------
# (1) The geodetic controller against the flat controller in the tangent frame at m


def _tolerances(e: float, far_m: float) -> tuple[float, float]:
    """Bounds on |e_geo - e_flat| (m) and |phi_geo - phi_flat| (rad) in the azimuthal equidistant frame at m.

    Derived in docs/geodesy.md §6: that frame is the gnomonic one (where the great circle is exactly the straight
    line at distance rho tan(delta), direction phi) with each point pulled toward m by c/tan(c) ~ 1 - c^2/3.
    To first order e_flat/e_geo - 1 = alpha beta/(3 rho^2) and phi_flat - phi_geo = e (alpha + beta)/(3 rho^2),
    alpha and beta the along-track positions of a and b from the foot of m, both at most far_m in size. The 5 %
    margin covers the second-order terms (measured: the first bound is reached to 0.14 % at the midpoint).
    """
    k = 1.05 / (3 * RHO_M**2)
    return k * abs(e) * far_m**2 + 1e-7, k * abs(e) * 2 * far_m + 1e-9


def _close(d1: Any, d2: tuple[float, float, int], tol: float) -> bool:
    return bool(d1[2] == d2[2] and abs(d1[0] - d2[0]) <= tol and abs(d1[1] - d2[1]) <= tol)


@given(
    st.floats(-80.0, 80.0),
    lon180,
    st.floats(-math.pi, math.pi),
    st.floats(1.0, 5.0),  # lines of 10 m to 100 km
    st.floats(-0.2, 1.2),
    st.floats(-2000.0, 2000.0) | st.floats(-60.0, 60.0),
    st.floats(-math.pi, math.pi),
    st.floats(-math.pi, math.pi),
    st.sampled_from([1, -1]),
)
@example(0.0, 179.99, 0.0, 5.0, 0.5, 30.0, 0.0, 1.0, 1)  # across the antimeridian
@example(-0.0, -0.0, -0.0, 1.0, -0.0, -0.0, -0.0, -0.0, -1)
@example(80.0, 0.0, HALF_PI, 5.0, 1.2, -2000.0, 3.0, -2.0, 1)
def test_geodetic_controller_agrees_with_flat(
    lat: float,
    lon: float,
    course: float,
    log_len: float,
    s: float,
    off_m: float,
    theta: float,
    psi: float,
    q: int,
) -> None:
    length = 10.0**log_len
    a = _rad(lat, lon)
    b = destination(a, course, length)
    m = destination(destination(a, course, s * length), course + HALF_PI, off_m)
    params = ControllerParams()
    geo = follow_line_geodetic(theta, psi, a, b, m, q, params)
    # The flat controller in the azimuthal equidistant frame at m: there the headings are the same numbers.
    xy = enu_from_lonlat(m, np.array([a, b]))
    flat = follow_line((0.0, 0.0), theta, psi, tuple(xy[0]), tuple(xy[1]), q, params)
    e_geo, phi_geo = line_frame(m, a, b)
    e_flat = float(xy[0, 0] * xy[1, 1] - xy[0, 1] * xy[1, 0]) / float(np.hypot(*(xy[1] - xy[0])))
    phi_flat = math.atan2(xy[1, 1] - xy[0, 1], xy[1, 0] - xy[0, 0])
    far = max(distance_m(m, a), distance_m(m, b))
    tol_e, tol_phi = _tolerances(e_geo, far)
    assert abs(e_geo - e_flat) <= tol_e
    assert ang_diff(phi_geo, phi_flat) <= tol_phi
    # theta_bar moves by at most dphi + (2 gamma/pi) de r/(r^2 + e^2); rudder and sail by rudder_max or pi/4
    # times that (both are 1-Lipschitz in theta_bar up to those factors, away from the switches).
    r = params.r
    d_theta_bar = tol_phi + (2 * params.gamma_inf / math.pi) * tol_e * r / (r * r + (abs(e_geo) - tol_e) ** 2)
    tol = max(params.rudder_max, math.pi / 4) * d_theta_bar + 1e-12
    if _close(geo, flat, tol):
        return
    # Otherwise the case sits on a switch of the algorithm (|e| = r/2 or r, the no-go boundary, theta - theta_bar
    # = pi): some flat input within the bounds must give the geodetic answer.
    candidates = (
        decide(e_flat + de, phi_flat + dp, theta, psi, q, params)
        for de in (-tol_e, 0.0, tol_e)
        for dp in (-tol_phi, 0.0, tol_phi)
    )
    assert any(_close(geo, (c.rudder_rad, c.sail_max_rad, c.q), 2 * tol) for c in candidates), (geo, flat)


def test_follow_line_geodetic_batch_and_scalar() -> None:
    rng = np.random.default_rng(3)
    n = 20
    a, b = (0.1, 0.7), (0.1005, 0.7004)
    m = np.column_stack([0.1 + rng.uniform(-1e-4, 6e-4, n), 0.7 + rng.uniform(-1e-4, 5e-4, n)])
    theta = rng.uniform(-math.pi, math.pi, n)
    psi = rng.uniform(-math.pi, math.pi, n)
    q = rng.choice([-1, 1], n)
    rudder, sail, q_out = follow_line_geodetic(theta, psi, a, b, m, q)
    assert rudder.shape == sail.shape == q_out.shape == (n,)
    assert q_out.dtype == np.int64
    for i in range(n):
        one = follow_line_geodetic(float(theta[i]), float(psi[i]), a, b, tuple(m[i]), int(q[i]))
        assert one == pytest.approx((rudder[i], sail[i], q_out[i]), rel=1e-9, abs=1e-9)
        assert one[2] == q_out[i]
        e, phi = GEODETIC.line_error(tuple(m[i]), a, b)
        d = decide(e, phi, float(theta[i]), float(psi[i]), int(q[i]), ControllerParams())
        assert one == (d.rudder_rad, d.sail_max_rad, d.q)


def test_follow_line_geodetic_known_case() -> None:
    """Far left of a northward line with the wind from the West: head for the line at gamma_inf, q = +1."""
    a, b = (0.0, 0.0), (0.0, 0.01)
    m = (-2000.0 / RHO_M, 0.005)  # 2 km West: left of a northward line
    rudder, sail, q = follow_line_geodetic(HALF_PI, 0.0, a, b, m, -1)
    assert q == 1
    # theta* = pi/2 - (2/pi)(pi/4) atan(40) ~ pi/2 - 0.7729; heading North: rudder = sin(0.7729) pi/4 > 0.
    # Exactly: e = -rho asin(cos(lat) sin(lon)), phi = atan2(cos(lon), sin(lat) sin(lon)) (see above).
    lon, lat = m
    e = -RHO_M * math.asin(math.cos(lat) * math.sin(lon))
    phi = math.atan2(math.cos(lon), math.sin(lat) * math.sin(lon))
    assert e == pytest.approx(2000.0, rel=1e-4)
    assert phi == pytest.approx(HALF_PI, abs=1e-5)
    theta_star = phi - 0.5 * math.atan(e / 50.0)
    assert rudder == pytest.approx(math.pi / 4 * math.sin(HALF_PI - theta_star), rel=1e-6)
    assert sail == pytest.approx(math.pi / 4 * (math.cos(0.0 - theta_star) + 1.0), rel=1e-6)


def test_geodetic_geometry_drives_the_line_follower() -> None:
    """GEODETIC is a LineGeometry: a kinematic boat follows a lon/lat mission across the antimeridian.

    Boat: 2 m/s along its heading, rudder > 0 turns it clockwise at 0.5 rad/s per rad (docs/contract.md §1), moved
    along great circles with ``destination``; wind blowing toward the East (beam reach on the North/South legs).
    """
    from common.follower import LineFollower, LineGeometry

    geometry: LineGeometry = GEODETIC
    assert isinstance(geometry, LineGeometry)
    lat0 = math.radians(60.0)
    waypoints = [(math.radians(179.98), lat0), (math.radians(-179.99), lat0 + 1500.0 / RHO_M)]
    waypoints.append((waypoints[1][0], waypoints[1][1] + 1500.0 / RHO_M))
    follower = LineFollower(waypoints, geometry=GEODETIC)
    m, theta, dt = destination(waypoints[0], -HALF_PI, 120.0), HALF_PI, 1.0  # 120 m South of the start
    worst_e_m = 0.0
    for step in range(4000):
        steer = follower.update(t_s=step * dt, m=m, theta_rad=theta, psi_rad=0.0)
        if steer.done:
            break
        if step > 300:  # after the approach
            worst_e_m = max(worst_e_m, abs(steer.e_m))
        theta -= 0.5 * steer.rudder_rad * dt
        m = destination(m, theta, 2.0 * dt)
    else:
        raise AssertionError(f"mission not done, leg {follower.leg_index}, at {m}")
    assert follower.leg_index == 2
    assert worst_e_m < ControllerParams().r / 2
    assert remaining_m(m, waypoints[1], waypoints[2]) <= 0.0


# ----------------------------------------------------------------------------------------------------------
# Bad input


@pytest.mark.parametrize(
    ("m", "a", "b", "name"),
    [
        ((math.nan, 0.0), (0.0, 0.0), (0.0, 0.1), "m[0]"),
        ((0.0, 0.0), (0.0, math.inf), (0.0, 0.1), "a[1]"),
        ((0.0, 0.0), (0.0, 0.0), (0.0, 1.6), "b[1]"),
        ((0.0, -2.0), (0.0, 0.0), (0.0, 0.1), "m[1]"),
        ((7.0, 0.0), (0.0, 0.0), (0.0, 0.1), "m[0]"),
        ((0.0, 45.0), (0.0, 0.0), (0.0, 0.1), "m[1]"),
        ((0.0, 0.0, 0.0), (0.0, 0.0), (0.0, 0.1), "m"),
        ((0.0, 0.0), "ab", (0.0, 0.1), "a"),
        ((0.0, 0.0), (0.0, 0.0), (0.0, None), "b[1]"),
        (np.array([[0.0, 0.0], [0.0, np.nan]]), (0.0, 0.0), (0.0, 0.1), "m"),
        (np.array([[0.0, 0.0], [0.0, 2.0]]), (0.0, 0.0), (0.0, 0.1), "m[1, 1]"),
        (np.zeros((3, 2)), np.zeros((2, 2)), (0.0, 0.1), "m"),
    ],
)
def test_bad_points_name_the_argument(m: Any, a: Any, b: Any, name: str) -> None:
    for fn in (cross_track_m, line_frame, remaining_m):
        with pytest.raises(InvalidArgumentError) as info:
            fn(m, a, b)
        assert info.value.argument == name
        assert isinstance(info.value, ValueError)


@pytest.mark.parametrize(
    "b",
    [
        (0.3, 0.4),  # a == b
        (0.3 + 1e-11, 0.4),  # closer than MIN_LINE_M
        (0.3 - math.pi, -0.4),  # antipodal
        (0.3 + math.pi, -0.4 + 1e-12),  # nearly antipodal
    ],
)
def test_degenerate_lines(b: LonLat) -> None:
    a = (0.3, 0.4)
    for fn in (cross_track_m, line_frame, remaining_m):
        with pytest.raises(DegenerateLineError) as info:
            fn((0.0, 0.0), a, b)
        assert info.value.argument == "b"
    with pytest.raises(DegenerateLineError):
        follow_line_geodetic(0.0, 0.0, a, b, (0.0, 0.0), 1)
    with pytest.raises(DegenerateLineError, match="index"):
        cross_track_m(np.zeros((2, 2)), np.array([a, a]), np.array([(0.0, 0.0), b]))
    # Just above the threshold the line works.
    short = (a[0], a[1] + 2 * MIN_LINE_M / RHO_M)
    assert cross_track_m((a[0] + 1e-7, a[1]), a, short) < 0


def test_controller_arguments_are_named() -> None:
    a, b, m = (0.0, 0.0), (0.0, 0.01), (0.0, 0.005)
    cases: list[tuple[dict[str, Any], str]] = [
        ({"theta": math.nan}, "theta"),
        ({"psi": math.inf}, "psi"),
        ({"q": 0}, "q"),
        ({"q": True}, "q"),
        ({"m": (0.0, 9.0)}, "m[1]"),
        ({"theta": np.zeros(3), "m": np.zeros((2, 2))}, "theta"),
    ]
    for kwargs, name in cases:
        args: dict[str, Any] = {"theta": 0.0, "psi": 1.0, "a": a, "b": b, "m": m, "q": 1} | kwargs
        with pytest.raises(InvalidArgumentError) as info:
            follow_line_geodetic(**args)
        assert info.value.argument == name


def test_other_functions_reject_bad_input() -> None:
    with pytest.raises(InvalidArgumentError, match="theta_rad"):
        destination((0.0, 0.0), math.nan, 1.0)
    with pytest.raises(InvalidArgumentError, match="distance_m"):
        destination((0.0, 0.0), 0.0, math.inf)
    with pytest.raises(InvalidArgumentError, match="xy_m"):
        lonlat_from_enu((0.0, 0.0), (1.0, math.nan))
    with pytest.raises(InvalidArgumentError, match="points"):
        enu_from_lonlat((0.0, 0.0), (math.pi, 0.0))  # the antipode
    with pytest.raises(DegenerateLineError, match="q"):
        course_rad((0.1, 0.1), (0.1, 0.1))
    with pytest.raises(InvalidArgumentError, match="lonlat"):
        enu_rotation(np.zeros((2, 2)))
    with pytest.raises(InvalidArgumentError, match="shapes do not broadcast"):
        distance_m(np.zeros((3, 2)), np.zeros((4, 2)))
