"""The flat controller (paper Section 2) against independent computations, and batch == scalar."""

from __future__ import annotations

import math
from fractions import Fraction
from typing import Any

import numpy as np
import pytest
from hypothesis import example, given
from hypothesis import strategies as st

from common.controller import ControllerParams, Decision, decide, follow_line, line_error
from common.errors import DegenerateLineError, InvalidArgumentError

P = ControllerParams()
R, ZETA, GAMMA, RMAX = P.r, P.zeta, P.gamma_inf, P.rudder_max

coords = st.floats(-5_000.0, 5_000.0, allow_nan=False, allow_infinity=False)
angles = st.floats(-20.0, 20.0, allow_nan=False, allow_infinity=False)
tacks = st.sampled_from([-1, 1])


def _theta_bar(e: float, phi: float, psi: float, q: int, theta: float = 0.0) -> Decision:
    return decide(e, phi, theta, psi, q, P)


# ------------------------------------------------------------------------------------------ Steps 1 and 3


@given(
    st.integers(-1000, 1000),
    st.integers(-1000, 1000),
    st.integers(-1000, 1000),
    st.integers(-1000, 1000),
    st.integers(-1000, 1000),
    st.integers(-1000, 1000),
)
def test_e_is_the_signed_distance_to_the_line(ax: int, ay: int, bx: int, by: int, mx: int, my: int) -> None:
    """Step 1 against exact arithmetic: e^2 |b-a|^2 = ((m-a) . n)^2 with n = (-(by-ay), bx-ax) the left normal."""
    if (ax, ay) == (bx, by):
        return
    e, _ = line_error((mx, my), (ax, ay), (bx, by))
    dx, dy = Fraction(bx - ax), Fraction(by - ay)
    proj = (mx - ax) * -dy + (my - ay) * dx  # (m - a) . n, n the left normal (not normalised)
    exact = float(proj) / math.sqrt(float(dx * dx + dy * dy))
    assert e == pytest.approx(exact, rel=1e-12, abs=1e-9)
    # Left of a->b means a counter-clockwise turn a -> b -> m: the sign of the cross product.
    cross = (bx - ax) * (my - ay) - (by - ay) * (mx - ax)
    assert (e > 0) == (cross > 0)
    assert (e < 0) == (cross < 0)


@pytest.mark.parametrize(
    ("b", "phi"),
    [((1.0, 0.0), 0.0), ((0.0, 1.0), math.pi / 2), ((-1.0, 0.0), math.pi), ((0.0, -1.0), -math.pi / 2),
     ((1.0, 1.0), math.pi / 4), ((-3.0, -3.0), -3 * math.pi / 4)],
)  # fmt: skip
def test_phi_is_the_angle_from_east(b: tuple[float, float], phi: float) -> None:
    """Step 3: the printed ``atan2(u1, u2)`` would give pi/2 for an East line; the angle from East is 0."""
    _, got = line_error((5.0, 5.0), (0.0, 0.0), b)
    assert got == pytest.approx(phi, abs=1e-15)


def test_left_of_an_east_line_is_north() -> None:
    e, _ = line_error((30.0, 7.0), (0.0, 0.0), (100.0, 0.0))
    assert e == pytest.approx(7.0)
    e, _ = line_error((30.0, -7.0), (0.0, 0.0), (100.0, 0.0))
    assert e == pytest.approx(-7.0)


# ------------------------------------------------------------------------------------------------ Step 2


def test_hysteresis_sequence() -> None:
    """q changes only beyond r/2 = 25 m and keeps its value 25 m past the line (paper, Step 2)."""
    es = [0.0, 10.0, 25.0, 25.1, 10.0, -10.0, -25.0, -25.1, -10.0, 10.0, 24.9, 30.0]
    want = [-1, -1, -1, 1, 1, 1, 1, -1, -1, -1, -1, 1]
    q = -1
    got = []
    for e in es:
        q = decide(e, 0.0, 0.0, math.pi, q, P).q
        got.append(q)
    assert got == want


def test_hysteresis_through_follow_line() -> None:
    q = 1
    for y, want in [(20.0, 1), (-20.0, 1), (-26.0, -1), (0.0, -1), (26.0, 1)]:
        _, _, q = follow_line((0.0, y), 0.0, math.pi, (-100.0, 0.0), (100.0, 0.0), q)
        assert q == want
        assert type(q) is int


# ------------------------------------------------------------------------------------------------ Step 4


@pytest.mark.parametrize(
    ("e", "offset"),
    [(0.0, 0.0), (R, -GAMMA / 2), (-R, GAMMA / 2), (1e9, -GAMMA), (-1e9, GAMMA)],
)
def test_nominal_course(e: float, offset: float) -> None:
    """theta* = phi - (2 gamma/pi) atan(e/r): phi on the line, phi -+ gamma/2 at e = +-r, phi -+ gamma far away.

    The paper's text writes phi +- gamma_inf for e = +-inf; the formula gives phi -+ gamma_inf (a boat left of
    the line, e > 0, turns right toward it). Wind from astern so that theta_bar = theta*.
    """
    phi = 0.3
    d = _theta_bar(e, phi, psi=phi, q=1)
    assert not d.close_hauled
    assert d.theta_bar_rad == pytest.approx(phi + offset, abs=1e-7)


def test_integrator_value_shifts_the_nominal_course() -> None:
    """The Remark: theta* uses e + z; z alone (e = 0) pulls the course like an offset of the line."""
    with_z = decide(0.0, 0.0, 0.0, 0.0, 1, P, z_m=R)
    shifted = decide(R, 0.0, 0.0, 0.0, -1, P)
    assert with_z.theta_bar_rad == pytest.approx(shifted.theta_bar_rad)
    assert with_z.q == 1  # Step 2 looks at e only, not e + z


# ---------------------------------------------------------------------------------------------- Steps 5-8


def _no_go(psi: float, course: float) -> bool:
    """Independent test by angles: the course lies less than zeta from the direction the wind comes from."""
    upwind = psi + math.pi
    diff = abs(math.remainder(course - upwind, 2 * math.pi))
    return diff < ZETA


@given(st.floats(-math.pi, math.pi), st.floats(-math.pi, math.pi), st.floats(-400.0, 400.0), tacks)
def test_close_hauled_condition(phi: float, psi: float, e: float, q: int) -> None:
    """Steps 5-6 against angle arithmetic: close hauled iff theta* in the no-go zone, or |e| < r and the
    line itself in it (the printed ``cos(psi phi)`` lost its minus)."""
    theta_star = phi - (2 * GAMMA / math.pi) * math.atan(e / R)
    d = _theta_bar(e, phi, psi, q)
    want = _no_go(psi, theta_star) or (abs(e) < R and _no_go(psi, phi))
    margin = min(
        abs(abs(math.remainder(theta_star - psi - math.pi, 2 * math.pi)) - ZETA),
        abs(abs(math.remainder(phi - psi - math.pi, 2 * math.pi)) - ZETA),
    )
    if margin > 1e-9:  # away from the boundary (rounding decides on it)
        assert d.close_hauled == want
    if not d.close_hauled:
        assert math.cos(d.theta_bar_rad - theta_star) == pytest.approx(1.0)


@given(st.floats(-math.pi, math.pi), st.floats(-0.99, 0.99))
def test_close_hauled_tack_heads_back_to_the_line(psi: float, frac: float) -> None:
    """Step 7's sign, numerically: for a line in the no-go zone, a boat left of it (e > r/2, q -> +1) steers
    theta_bar = pi + psi - zeta, whose velocity reduces e (de/dt = v sin(theta - phi), derived from Step 1),
    and symmetrically on the right. The course is exactly on the edge of the no-go zone."""
    phi = psi + math.pi + frac * ZETA  # a line less than zeta from the upwind direction
    for e, side in ((30.0, 1), (-30.0, -1)):
        d = _theta_bar(e, phi, psi, q=-side)
        assert d.q == side
        assert d.close_hauled
        assert side * math.sin(d.theta_bar_rad - phi) < 0.0  # e moves toward 0
        assert math.cos(psi - d.theta_bar_rad) + math.cos(ZETA) == pytest.approx(0.0, abs=1e-12)
        # One tack is zeta - |alpha| off the line, the other zeta + |alpha| (alpha = frac zeta, the line's angle
        # to the upwind direction): with zeta = 60 degrees the second one loses ground along the line when
        # |alpha| > 30 degrees, so only the pair is guaranteed to make progress, not each tack.
        off = abs(math.remainder(d.theta_bar_rad - phi, 2 * math.pi))
        alpha = abs(frac) * ZETA
        assert min(abs(off - (ZETA - alpha)), abs(off - (ZETA + alpha))) < 1e-9
    assert math.cos(ZETA - abs(frac) * ZETA) > 0.0


def test_tack_is_kept_25_m_past_the_line() -> None:
    """Paper, Step 7: with q = +1 the boat keeps its tack after crossing the line until e < -r/2."""
    psi = -math.pi / 2  # wind blows toward the South: the line to the North is dead upwind
    phi = math.pi / 2
    q = 1
    for e in (10.0, 0.0, -10.0, -24.0):
        d = _theta_bar(e, phi, psi, q)
        q = d.q
        assert q == 1
        assert d.close_hauled
        assert d.theta_bar_rad == pytest.approx(math.pi / 2 - ZETA)  # heading East of North: to the right
        assert math.sin(d.theta_bar_rad - phi) < 0  # e keeps decreasing
    d = _theta_bar(-26.0, phi, psi, q)
    assert d.q == -1
    assert d.theta_bar_rad == pytest.approx(math.pi / 2 + ZETA)


def test_keep_close_hauled_only_within_r() -> None:
    """Step 6: a line at 70 degrees from the wind's origin is sailable (theta* feasible on the line for
    zeta = 60 degrees) ... and a dead-upwind line forces close hauled only while |e| < r."""
    psi = -math.pi / 2
    assert not _theta_bar(0.0, math.pi / 2 + math.radians(70), psi, 1).close_hauled
    # Dead upwind and far away: theta* = phi - gamma_inf (45 deg off) is in the no-go zone as well.
    assert _theta_bar(1e4, math.pi / 2, psi, 1).close_hauled
    # A line 50 degrees off the upwind direction and e = -2r: theta* = phi + 35 degrees is 85 degrees from the
    # wind's origin, sailable, and |e| > r: the nominal course.
    phi = math.pi / 2 + math.radians(50)
    d = _theta_bar(-2 * R, phi, psi, -1)
    assert not d.close_hauled
    assert _theta_bar(-0.5 * R, phi, psi, -1).close_hauled


# -------------------------------------------------------------------------------------------- Steps 10-11


@pytest.mark.parametrize("delta_deg", [-179.0, -135.0, -91.0, -89.0, -45.0, -10.0, 0.0, 10.0, 45.0, 89.0, 91.0,
                                       135.0, 179.0])  # fmt: skip
def test_four_quarter_rudder(delta_deg: float) -> None:
    """Proportional rudder_max sin(theta - theta_bar) within 90 degrees, bang-bang beyond; rudder > 0 when
    theta > theta_bar, i.e. turning clockwise (docs/contract.md §1) brings theta down to theta_bar."""
    theta_bar = 0.7  # wind astern, e = 0: theta_bar = phi
    theta = theta_bar + math.radians(delta_deg)
    d = decide(0.0, theta_bar, theta, theta_bar, 1, P)
    assert d.theta_bar_rad == pytest.approx(theta_bar)
    delta = math.radians(delta_deg)
    want = RMAX * math.sin(delta) if abs(delta_deg) <= 90 else math.copysign(RMAX, delta)
    assert d.rudder_rad == pytest.approx(want, abs=1e-12)
    assert np.sign(d.rudder_rad) == np.sign(delta)


def test_exactly_opposite_course_turns_clockwise() -> None:
    """theta - theta_bar = +-pi: sin is +-1.2e-16, never 0 in floating point, so sign(0) never happens; the
    convention sign(0) := +1 is there for completeness. The rudder is full either way, never 0."""
    for delta in (math.pi, -math.pi):
        d = decide(0.0, 0.0, delta, 0.0, 1, P)
        assert abs(d.rudder_rad) == RMAX
        rudder, _, _ = follow_line((0.0, 0.0), delta, 0.0, (0.0, 0.0), (1.0, 0.0), 1)
        assert rudder == d.rudder_rad


# ------------------------------------------------------------------------------------------------ Step 12


@pytest.mark.parametrize(
    ("relative", "want"),
    [(math.pi, 0.0), (-math.pi, 0.0), (math.pi / 2, math.pi / 4), (-math.pi / 2, math.pi / 4), (0.0, math.pi / 2)],
)
def test_sail_cardioid_endpoints(relative: float, want: float) -> None:
    """Wind ahead (psi - theta_bar = +-pi) 0, abeam pi/4 (the text says pi/2: it is the formula's value for wind
    astern, psi = theta_bar), astern pi/2."""
    theta_bar = 0.2
    psi = theta_bar + relative
    zeta = 1e-4  # a tiny no-go zone: only the exact wind-ahead course is close hauled, zeta away from it
    d = decide(0.0, theta_bar, theta_bar, psi, 1, ControllerParams(zeta=zeta))
    assert d.close_hauled == (abs(relative) == math.pi)
    assert math.cos(d.theta_bar_rad - theta_bar) == pytest.approx(1.0, abs=zeta**2)
    assert d.sail_max_rad == pytest.approx(want, abs=1e-8)


def test_sail_close_hauled_value() -> None:
    d = decide(0.0, math.pi / 2, math.pi / 2, -math.pi / 2, 1, P)
    assert d.close_hauled
    assert d.sail_max_rad == pytest.approx((math.pi / 4) * (1 - math.cos(ZETA)))


# ------------------------------------------------------------------------------------------ batch == scalar


def _margins(m, theta, psi, a, b, q) -> float:
    """Distance of the scalar decision to the nearest decision boundary (Steps 2, 5, 6): where rounding may flip
    a branch, the two paths may legitimately disagree."""
    e, phi = line_error(m, a, b)
    theta_star = phi - (2 * GAMMA / math.pi) * math.atan(e / R)
    cz = math.cos(ZETA)
    return min(
        abs(abs(e) - R / 2),
        abs(abs(e) - R),
        abs(math.cos(psi - theta_star) + cz),
        abs(math.cos(psi - phi) + cz),
    )


@given(
    st.lists(st.tuples(coords, coords, angles, angles, coords, coords, coords, coords, tacks), min_size=1, max_size=20)
)
@example([(0.0, 25.0, 0.0, math.pi, -100.0, 0.0, 100.0, 0.0, -1)])  # on the hysteresis boundary
@example([(0.0, 0.0, math.pi, 0.0, 0.0, 0.0, 1.0, 0.0, 1)])  # exactly opposite course
@example([(-0.0, -0.0, -0.0, -0.0, 0.0, 0.0, 0.0, 1.0, 1)])
@example([(0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0, -1), (1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 2e-276, -1)])  # underflow
def test_batch_equals_scalar(rows: list[tuple[float, float, float, float, float, float, float, float, int]]) -> None:
    def usable(r: tuple[float, ...]) -> bool:
        try:
            line_error((r[0], r[1]), (r[4], r[5]), (r[6], r[7]))
        except DegenerateLineError:  # a == b, or so close that |b - a|^2 underflows
            return False
        return True

    rows = [r for r in rows if usable(r)]
    if not rows:
        return
    arr = np.array(rows, dtype=np.float64)
    m, theta, psi, a, b, q = arr[:, 0:2], arr[:, 2], arr[:, 3], arr[:, 4:6], arr[:, 6:8], arr[:, 8].astype(int)
    rudder, sail, q_out = follow_line(m, theta, psi, a, b, q)
    assert rudder.shape == sail.shape == q_out.shape == (len(rows),)
    assert q_out.dtype == np.int64
    for i, (mx, my, th, ps, ax, ay, bx, by, qq) in enumerate(rows):
        r1, s1, q1 = follow_line((mx, my), th, ps, (ax, ay), (bx, by), qq)
        if _margins((mx, my), th, ps, (ax, ay), (bx, by), qq) < 1e-9:
            continue
        assert q1 == q_out[i]
        # the rudder's quarter switch is continuous, so no margin is needed for it
        assert r1 == pytest.approx(rudder[i], abs=1e-12)
        assert s1 == pytest.approx(sail[i], abs=1e-12)


def test_batch_equals_scalar_near_the_line() -> None:
    """Dense sampling where the decisions happen: |e| up to 3r, every line direction, every heading; the batch
    (half-angle formulas) and the scalar path (the paper's sin/cos) agree away from decision boundaries."""
    rng = np.random.default_rng(11)
    n = 4000
    phi = rng.uniform(-math.pi, math.pi, n)
    along = rng.uniform(-100, 300, n)
    across = rng.uniform(-3 * R, 3 * R, n)
    a = rng.uniform(-1000, 1000, (n, 2))
    u = np.stack([np.cos(phi), np.sin(phi)], axis=1)
    normal = np.stack([-u[:, 1], u[:, 0]], axis=1)
    b = a + 200.0 * u
    m = a + along[:, None] * u + across[:, None] * normal
    theta = rng.uniform(-math.pi, math.pi, n)
    psi = rng.uniform(-math.pi, math.pi, n)
    q = rng.choice([-1, 1], n)
    rudder, sail, q_out = follow_line(m, theta, psi, a, b, q)
    checked = 0
    for i in range(n):
        args = (tuple(m[i]), float(theta[i]), float(psi[i]), tuple(a[i]), tuple(b[i]), int(q[i]))
        if _margins(*args) < 1e-9:
            continue
        checked += 1
        r1, s1, q1 = follow_line(*args)
        assert (r1, s1, q1) == pytest.approx((rudder[i], sail[i], q_out[i]), abs=1e-12)
    assert checked > 0.99 * n


def test_batch_with_shared_line_and_wind() -> None:
    """a, b of shape (2,) and a scalar psi broadcast to every boat; results equal the per-boat loop."""
    rng = np.random.default_rng(7)
    n = 500
    m = rng.uniform(-300, 300, (n, 2))
    theta = rng.uniform(-4, 4, n)
    q = rng.choice([-1, 1], n)
    rudder, sail, q_out = follow_line(m, theta, 2.0, (0.0, 0.0), (50.0, 80.0), q)
    for i in range(n):
        r1, s1, q1 = follow_line(tuple(m[i]), float(theta[i]), 2.0, (0.0, 0.0), (50.0, 80.0), int(q[i]))
        assert (r1, s1, q1) == pytest.approx((rudder[i], sail[i], q_out[i]), abs=1e-12)


def test_batch_of_one_and_empty_batch() -> None:
    r, s, q = follow_line(np.array([[0.0, 30.0]]), 0.0, 1.0, (0.0, 0.0), (1.0, 0.0), 1)
    assert r.shape == s.shape == q.shape == (1,)
    assert q[0] == 1
    r, s, q = follow_line(np.zeros((0, 2)), np.zeros(0), 1.0, (0.0, 0.0), (1.0, 0.0), 1)
    assert r.shape == (0,)


def test_scalar_types_and_array_shape_2_inputs() -> None:
    out = follow_line(np.array([3.0, 40.0]), np.float64(0.1), 1, [0, 0], np.array([10.0, 0.0]), np.int64(-1))
    assert [type(x) for x in out] == [float, float, int]
    assert out == follow_line((3.0, 40.0), 0.1, 1.0, (0.0, 0.0), (10.0, 0.0), -1)
    # 0-d arrays are scalars too
    out0 = follow_line((3.0, 40.0), np.array(0.1), np.array(1.0), (0.0, 0.0), (10.0, 0.0), np.array(-1))
    assert out0 == out
    assert type(out0[2]) is int


def test_pure_no_state_and_inputs_untouched() -> None:
    m = np.array([[1.0, 2.0], [30.0, -40.0]])
    theta = np.array([0.5, -2.0])
    q = np.array([1, -1])
    copies = (m.copy(), theta.copy(), q.copy())
    first = follow_line(m, theta, 0.3, (0.0, 0.0), (1.0, 1.0), q)
    second = follow_line(m, theta, 0.3, (0.0, 0.0), (1.0, 1.0), q)
    for x, y in zip(first, second, strict=True):
        np.testing.assert_array_equal(x, y)
    for x, y in zip((m, theta, q), copies, strict=True):
        np.testing.assert_array_equal(x, y)


def test_follow_line_matches_decide() -> None:
    m, a, b = (120.0, -35.0), (10.0, 20.0), (400.0, 300.0)
    e, phi = line_error(m, a, b)
    for theta in np.linspace(-3, 3, 13):
        for psi in np.linspace(-3, 3, 13):
            d = decide(e, phi, float(theta), float(psi), 1, P)
            assert follow_line(m, float(theta), float(psi), a, b, 1) == (d.rudder_rad, d.sail_max_rad, d.q)


@given(
    st.tuples(st.floats(-1e300, 1e300), st.floats(-1e300, 1e300)),
    st.floats(-1e6, 1e6),
    st.floats(-1e6, 1e6),
    st.tuples(st.floats(-1e300, 1e300), st.floats(-1e300, 1e300)),
    st.tuples(st.floats(-1e300, 1e300), st.floats(-1e300, 1e300)),
)
@example((1e300, 1e300), 0.0, 0.0, (-1e300, -1e300), (1e300, -1e300))
def test_never_a_nan_command(m, theta, psi, a, b) -> None:
    """Any finite input gives a finite command within range, or a named InvalidArgumentError."""
    names: list[str] = []
    for args in ((m, theta, psi, a, b, 1), (np.array([m]), np.array([theta]), psi, np.array([a]), np.array([b]), 1)):
        try:
            rudder, sail, q = follow_line(*args)
        except InvalidArgumentError as exc:
            names.append(exc.argument)
            continue
        assert np.all(np.abs(rudder) <= RMAX)
        assert np.all((sail >= 0) & (sail <= math.pi / 2))
        assert np.all(np.abs(q) == 1)
    assert set(names) <= {"m", "a", "b"}


# --------------------------------------------------------------------------------------------- bad input


@pytest.mark.parametrize("batch", [False, True])
def test_line_too_short_for_a_direction(batch: bool) -> None:
    """|b - a| = 1e-200 m: its square underflows; a DegenerateLineError, never a division by zero."""
    m = np.array([[1.0, 1.0], [2.0, 2.0]]) if batch else (1.0, 1.0)
    b = np.array([[0.0, 1e-200], [0.0, 1.0]]) if batch else (0.0, 1e-200)
    with pytest.raises(DegenerateLineError):
        follow_line(m, 0.0, 0.0, (0.0, 0.0), b, 1)


@pytest.mark.parametrize("batch", [False, True])
def test_degenerate_line(batch: bool) -> None:
    m = np.array([[1.0, 1.0], [2.0, 2.0]]) if batch else (1.0, 1.0)
    a = np.array([[0.0, 0.0], [5.0, 5.0]]) if batch else (5.0, 5.0)
    with pytest.raises(DegenerateLineError) as info:
        follow_line(m, 0.0, 0.0, a, (5.0, 5.0), 1)
    assert info.value.argument == "b"
    assert isinstance(info.value, ValueError)
    with pytest.raises(DegenerateLineError):
        line_error((0.0, 0.0), (1.0, 1.0), (1.0, 1.0))


@pytest.mark.parametrize("bad", [math.nan, math.inf, -math.inf])
@pytest.mark.parametrize("name", ["m", "theta", "psi", "a", "b"])
@pytest.mark.parametrize("batch", [False, True])
def test_non_finite_input_names_the_argument(bad: float, name: str, batch: bool) -> None:
    args: dict[str, Any] = {"m": (1.0, 2.0), "theta": 0.1, "psi": 0.2, "a": (0.0, 0.0), "b": (10.0, 0.0)}
    if batch:
        args["theta"] = np.array([0.1, 0.2, 0.3])
    value = args[name]
    if isinstance(value, tuple):
        args[name] = (value[0], bad)
    elif isinstance(value, np.ndarray):
        value = value.copy()
        value[2] = bad
        args[name] = value
    else:
        args[name] = bad
    with pytest.raises(InvalidArgumentError) as info:
        follow_line(args["m"], args["theta"], args["psi"], args["a"], args["b"], 1)
    assert info.value.argument.startswith(name)


@pytest.mark.parametrize("name", ["m", "theta", "psi", "a", "b"])
def test_int_too_large_for_a_float_names_the_argument(name: str) -> None:
    args: dict[str, Any] = {"m": (1, 2), "theta": 0, "psi": 1, "a": (0, 0), "b": (10, 0), "q": 1}
    args[name] = (10**400, 0) if isinstance(args[name], tuple) else 10**400
    with pytest.raises(InvalidArgumentError) as info:
        follow_line(**args)
    assert info.value.argument.startswith(name)
    assert follow_line(**{**args, name: (3, 4) if isinstance(args[name], tuple) else 2}) is not None


@pytest.mark.parametrize("q", [0, 2, -2, 0.5, True, "1", None, math.nan, np.array([1, 0]), np.array([[1]])])
def test_bad_q(q: Any) -> None:
    m = np.zeros((2, 2)) if isinstance(q, np.ndarray) and q.ndim == 1 else (0.0, 0.0)
    with pytest.raises(InvalidArgumentError) as info:
        follow_line(m, 0.0, 0.0, (0.0, 0.0), (1.0, 0.0), q)
    assert info.value.argument == "q"


@pytest.mark.parametrize(
    ("kwargs", "name"),
    [
        ({"m": (1.0, 2.0, 3.0)}, "m"),
        ({"m": np.zeros((3, 3))}, "m"),
        ({"m": np.zeros((2, 2, 2))}, "m"),
        ({"a": "ab"}, "a"),
        ({"theta": np.zeros((3, 1))}, "theta"),
        ({"m": np.zeros((3, 2)), "theta": np.zeros(4)}, "theta"),
        ({"m": np.zeros((3, 2)), "q": np.ones(2, dtype=int)}, "q"),
        ({"psi": [0.0, "x"]}, "psi"),
    ],
)
def test_bad_shapes_name_the_argument(kwargs: dict[str, object], name: str) -> None:
    args: dict[str, Any] = {"m": (1.0, 2.0), "theta": 0.1, "psi": 0.2, "a": (0.0, 0.0), "b": (10.0, 0.0), "q": 1}
    args.update(kwargs)
    with pytest.raises(InvalidArgumentError) as info:
        follow_line(**args)
    assert info.value.argument == name


def test_decide_rejects_bad_values() -> None:
    with pytest.raises(InvalidArgumentError) as info:
        decide(math.nan, 0.0, 0.0, 0.0, 1, P)
    assert info.value.argument == "e_m"
    with pytest.raises(InvalidArgumentError) as info:
        decide(0.0, 0.0, 0.0, 0.0, 0, P)
    assert info.value.argument == "q"
    with pytest.raises(InvalidArgumentError) as info:
        decide(0.0, 0.0, 0.0, 0.0, 1, P, z_m=math.inf)
    assert info.value.argument == "z_m"


@pytest.mark.parametrize(
    ("field", "value"),
    [("r", 0.0), ("r", -1.0), ("r", math.nan), ("rudder_max", 0.0), ("rudder_max", 2.0), ("gamma_inf", 0.0),
     ("gamma_inf", 1.7), ("zeta", 0.0), ("zeta", math.pi), ("integrator_gain", -0.1), ("integrator_gain", math.inf)],
)  # fmt: skip
def test_params_validation(field: str, value: float) -> None:
    with pytest.raises(InvalidArgumentError) as info:
        ControllerParams(**{field: value})
    assert info.value.argument == field


def test_params_defaults_are_the_papers() -> None:
    paper = ControllerParams(r=50.0, rudder_max=math.pi / 4, gamma_inf=math.pi / 4, zeta=math.pi / 3)
    assert paper == P
    assert P.integrator_gain == 0.0
