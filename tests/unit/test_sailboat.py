"""The sailboat model against independent computations.

The reference below is written from the physics in a different form from common/sailboat.py: world-frame
apparent wind rotated into the boat frame, atan2 angles, the sheet rule on angles, explicit force vectors and
explicit r x F moments. The model itself uses folded per-step coefficients and no trigonometry in its stages.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import example, given
from hypothesis import strategies as st

from common import sailboat as sb
from common.errors import InvalidArgumentError
from common.sailboat import OMEGA, THETA, BoatParams, V, X, Y

P = BoatParams()


def _sgn(x: float, tie: float) -> float:
    return tie if x == 0.0 else math.copysign(1.0, x)


def reference_derivatives(
    state: tuple[float, float, float, float, float],
    rudder: float,
    sail_max: float,
    a: float,
    psi: float,
    p: BoatParams = P,
    tie_side: float = 1.0,
) -> np.ndarray:
    """One boat, scalar math, force vectors and moments written out (boat frame: i forward, j to port)."""
    _, _, th, v, om = state
    # Apparent wind in the world frame (true wind minus the hull's velocity through the water) ...
    wx_world = a * math.cos(psi) - v * math.cos(th)
    wy_world = a * math.sin(psi) - v * math.sin(th)
    # ... rotated into the boat frame by -theta.
    wx = math.cos(th) * wx_world + math.sin(th) * wy_world
    wy = -math.sin(th) * wx_world + math.cos(th) * wy_world
    w = math.hypot(wx, wy)
    psi_ap = math.atan2(wy, wx)
    if w > 0.0 and math.cos(psi_ap) + math.cos(sail_max) <= 0.0:
        delta_s = psi_ap + math.pi  # the sail weathervanes: no force
        f_sail = (0.0, 0.0)
    else:
        delta_s = -_sgn(math.sin(psi_ap), -tie_side) * sail_max
        fs = p.sail_lift * w * math.sin(delta_s - psi_ap)
        f_sail = (fs * math.sin(delta_s), -fs * math.cos(delta_s))
    # The rudder: water flows past at (-v, 0); force = p4 (flow . n) n with n the rudder's normal.
    n_r = (math.sin(rudder), -math.cos(rudder))
    flow_n = -v * n_r[0]
    f_rudder = (p.rudder_lift * flow_n * n_r[0], p.rudder_lift * flow_n * n_r[1])
    # Points of application relative to G and the z component of r x F.
    r_sail = (p.mast_m - p.sail_centre_m * math.cos(delta_s), -p.sail_centre_m * math.sin(delta_s))
    r_rudder = (-p.rudder_m, 0.0)
    moment = (r_sail[0] * f_sail[1] - r_sail[1] * f_sail[0]) + (r_rudder[0] * f_rudder[1] - r_rudder[1] * f_rudder[0])
    dv = (f_sail[0] + f_rudder[0] - p.tangential_friction * v * abs(v)) / p.mass_kg
    dom = (moment - p.angular_friction * om * abs(v)) / p.inertia_kgm2
    dx = v * math.cos(th) + p.drift * a * math.cos(psi)
    dy = v * math.sin(th) + p.drift * a * math.sin(psi)
    return np.array([dx, dy, om, dv, dom])


def _random_cases(rng: np.random.Generator, n: int) -> tuple[np.ndarray, ...]:
    state = np.column_stack(
        [
            rng.uniform(-100, 100, n),
            rng.uniform(-100, 100, n),
            rng.uniform(-4 * math.pi, 4 * math.pi, n),
            rng.uniform(-0.5, 8.0, n),
            rng.uniform(-1.0, 1.0, n),
        ]
    )
    return (
        state,
        rng.uniform(-math.pi / 2, math.pi / 2, n),
        rng.uniform(0.0, math.pi / 2, n),
        rng.uniform(0.0, 15.0, n),
        rng.uniform(-4 * math.pi, 4 * math.pi, n),
    )


def test_derivatives_match_the_independent_reference() -> None:
    rng = np.random.default_rng(1)
    state, rudder, smax, a, psi = _random_cases(rng, 3000)
    got = sb.derivatives(state, rudder, smax, a, psi)
    want = np.array(
        [reference_derivatives(tuple(state[i]), rudder[i], smax[i], a[i], psi[i]) for i in range(len(state))]
    )
    np.testing.assert_allclose(got, want, rtol=1e-9, atol=1e-9)


def test_other_parameters_match_the_reference() -> None:
    params = BoatParams(
        drift=0.05,
        tangential_friction=3.0,
        angular_friction=2000.0,
        sail_lift=500.0,
        rudder_lift=800.0,
        sail_centre_m=0.7,
        mast_m=1.3,
        rudder_m=1.6,
        mass_kg=120.0,
        inertia_kgm2=400.0,
    )
    rng = np.random.default_rng(2)
    state, rudder, smax, a, psi = _random_cases(rng, 500)
    got = sb.derivatives(state, rudder, smax, a, psi, params)
    want = np.array(
        [reference_derivatives(tuple(state[i]), rudder[i], smax[i], a[i], psi[i], params) for i in range(len(state))]
    )
    np.testing.assert_allclose(got, want, rtol=1e-9, atol=1e-9)


def test_positive_rudder_at_speed_turns_clockwise() -> None:
    # docs/contract.md §1: rudder > 0 turns the boat clockwise. No wind, so only the rudder acts.
    start = np.array([[0.0, 0.0, 0.3, 3.0, 0.0]])
    deriv = sb.derivatives(start, 0.3, 0.0, 0.0, 0.0)
    assert deriv[0, OMEGA] < 0.0
    after = sb.step(start, 0.3, 0.0, 0.0, 0.0, 5.0)
    assert after[0, OMEGA] < 0.0
    assert after[0, THETA] < 0.3
    mirrored = sb.step(start, -0.3, 0.0, 0.0, 0.0, 5.0)
    assert mirrored[0, THETA] > 0.3
    # And a boat at rest feels no rudder at all.
    assert sb.derivatives(np.zeros((1, 5)), 0.5, 0.0, 0.0, 0.0)[0, OMEGA] == 0.0


def _mirror_state(s: np.ndarray) -> np.ndarray:
    # Reflection across the x axis (East): y, theta and omega change sign.
    out = s.copy()
    out[..., Y] *= -1.0
    out[..., THETA] *= -1.0
    out[..., OMEGA] *= -1.0
    return out


@given(
    theta=st.floats(-7.0, 7.0),
    v=st.floats(0.0, 8.0),
    omega=st.floats(-1.0, 1.0),
    rudder=st.floats(-1.5, 1.5),
    smax=st.floats(0.0, math.pi / 2),
    a=st.floats(0.0, 15.0),
    psi=st.floats(-7.0, 7.0),
)
@example(theta=0.0, v=2.0, omega=0.0, rudder=0.1, smax=1.0, a=5.0, psi=0.0)  # dead downwind: boom tie
@example(theta=0.0, v=0.0, omega=0.0, rudder=0.0, smax=0.0, a=5.0, psi=math.pi)  # head to wind, sheet tight
def test_mirrored_wind_and_rudder_give_mirrored_derivatives(
    theta: float, v: float, omega: float, rudder: float, smax: float, a: float, psi: float
) -> None:
    s = np.array([[1.0, 2.0, theta, v, omega]])
    got = sb.derivatives(s, rudder, smax, a, psi, boom_side=1.0)
    mirrored = sb.derivatives(_mirror_state(s), -rudder, smax, a, -psi, boom_side=-1.0)
    want = got.copy()
    want[:, Y] *= -1.0
    want[:, OMEGA] *= -1.0  # d(theta)/dt is omega itself: its sign flips with the state
    want[:, THETA] *= -1.0
    np.testing.assert_allclose(mirrored, want, rtol=1e-9, atol=1e-9)


def test_mirrored_trajectory() -> None:
    rng = np.random.default_rng(3)
    state, rudder, smax, a, psi = _random_cases(rng, 50)
    state[:, V] = np.abs(state[:, V])
    s, m = state.copy(), _mirror_state(state)
    for _ in range(100):  # 50 s with the inputs held
        s = sb.step(s, rudder, smax, a, psi, 0.5, max_step_s=0.1)
        m = sb.step(m, -rudder, smax, a, -psi, 0.5, max_step_s=0.1)
    np.testing.assert_allclose(_mirror_state(m), s, rtol=1e-7, atol=1e-7)


def test_no_wind_decay_matches_the_closed_form() -> None:
    # a = 0, rudder 0: dv/dt = -p1 v²/m, dω/dt = -p2 ω v / J. Then v = v0 / (1 + k t) with k = p1 v0 / m, and
    # d ln ω / dt = -(p2/J) v gives ω = ω0 (1 + k t)^(-p2 m / (J p1)).
    v0, w0, t = 4.0, 0.2, 30.0
    k = P.tangential_friction * v0 / P.mass_kg
    s = sb.step(np.array([[0.0, 0.0, 1.0, v0, w0]]), 0.0, 0.5, 0.0, 0.0, t)
    assert s[0, V] == pytest.approx(v0 / (1 + k * t), rel=1e-9)
    exponent = -P.angular_friction * P.mass_kg / (P.inertia_kgm2 * P.tangential_friction)
    assert s[0, OMEGA] == pytest.approx(w0 * (1 + k * t) ** exponent, rel=1e-6)
    # theta = theta0 + ∫ω dt = theta0 + ω0 (m / p1 v0) (1 - (1 + kt)^(e+1)) / -(e+1)
    integral = w0 / k * (1 - (1 + k * t) ** (exponent + 1)) / (-(exponent + 1))
    assert s[0, THETA] == pytest.approx(1.0 + integral, rel=1e-7)


def test_kinetic_energy_decays_without_wind() -> None:
    s = np.array([[0.0, 0.0, 0.0, 3.0, 0.4], [0.0, 0.0, 2.0, 6.0, -0.3]])
    energy = []
    for _ in range(200):
        s = sb.step(s, 0.0, 0.7, 0.0, 1.0, 0.5, max_step_s=0.25)
        energy.append(0.5 * P.mass_kg * s[:, V] ** 2 + 0.5 * P.inertia_kgm2 * s[:, OMEGA] ** 2)
    e = np.array(energy)
    assert np.all(np.diff(e, axis=0) <= 1e-12)
    assert np.all(e[-1] < 0.5 * e[0])  # v = v0 / (1 + p1 v0 t / m): a slow, quadratic-drag decay


@pytest.mark.parametrize("sail_max", [0.0, 0.3, math.pi / 2])
def test_heading_into_the_wind_gives_no_drive(sail_max: float) -> None:
    psi = 0.7
    head_to_wind = psi + math.pi
    # From rest the boat stays at rest (v = 0, ω = 0) and only drifts with the wind.
    s = sb.step(np.array([[0.0, 0.0, head_to_wind, 0.0, 0.0]]), 0.0, sail_max, 5.0, psi, 100.0, max_step_s=5.0)
    assert s[0, V] == 0.0
    assert s[0, OMEGA] == 0.0
    # Under way, it slows down exactly as with no wind at all: the sail gives nothing.
    v0, t = 3.0, 60.0
    s = sb.step(np.array([[0.0, 0.0, head_to_wind, v0, 0.0]]), 0.0, sail_max, 5.0, psi, t, max_step_s=0.5)
    assert s[0, V] == pytest.approx(v0 / (1 + P.tangential_friction * v0 * t / P.mass_kg), rel=1e-9)
    assert sb.equilibrium(0.0, 5.0, sail_max)[0] == 0.0


def test_drift_moves_a_boat_at_rest_with_the_wind() -> None:
    psi, a, t = -2.0, 8.0, 50.0
    s = sb.step(np.array([[10.0, -5.0, psi + math.pi, 0.0, 0.0]]), 0.0, 0.4, a, psi, t, max_step_s=5.0)
    assert s[0, X] == pytest.approx(10.0 + P.drift * a * math.cos(psi) * t, abs=1e-9)
    assert s[0, Y] == pytest.approx(-5.0 + P.drift * a * math.sin(psi) * t, abs=1e-9)


def test_beam_reach_equilibrium_closed_form() -> None:
    # Beam reach, sheet at π/4: the boom sits at -π/4 (port), w = (-v, a) and the drive is
    # p3 (w·n) sin δs = (p3 / 2) (a - v). The yaw moment needs only a tiny rudder (drag ~1e-7 of it), so
    # p1 v² = (p3 / 2)(a - v) gives v = (-p3/2 + sqrt(p3²/4 + 2 p1 p3 a)) / (2 p1) = 4.951 m/s at a = 5.
    a = 5.0
    half = P.sail_lift / 2
    closed = (-half + math.sqrt(half**2 + 4 * P.tangential_friction * half * a)) / (2 * P.tangential_friction)
    v, rudder = sb.equilibrium(math.pi / 2, a, math.pi / 4)
    assert v == pytest.approx(closed, rel=1e-5)
    assert abs(rudder) < 1e-3


def test_heading_hold_reaches_the_equilibrium() -> None:
    # Closed loop with a proportional heading hold (rudder > 0 turns clockwise, so rudder = k sin(θ - θ_ref)).
    a, psi, twa = 5.0, 0.0, math.radians(60)
    theta_ref = psi + math.pi - twa  # the wind comes from psi + pi; the bow is twa to starboard of it
    sail_max = math.pi / 3
    s = np.array([[0.0, 0.0, theta_ref, 0.0, 0.0]])
    for _ in range(200):  # 100 s; the speed settles in seconds (τ = p8 / (p3 sin² δs) ~ 0.4 s)
        rudder = 0.5 * math.sin(s[0, THETA] - theta_ref)
        s = sb.step(s, rudder, sail_max, a, psi, 0.5, max_step_s=0.1)
    v_eq, rudder_eq = sb.equilibrium(twa, a, sail_max)
    assert s[0, V] == pytest.approx(v_eq, rel=1e-4)
    assert -rudder == pytest.approx(rudder_eq, abs=1e-4)  # mirrored: this boat has the wind to starboard
    assert abs(s[0, OMEGA]) < 1e-6


def test_equilibrium_is_a_fixed_point_of_the_reference() -> None:
    for twa_deg, smax in [(45, 0.2), (90, math.pi / 4), (135, 1.2), (170, math.pi / 2)]:
        v, rudder = sb.equilibrium(math.radians(twa_deg), 5.0, smax)
        psi = math.pi - math.radians(twa_deg)
        d = reference_derivatives((0.0, 0.0, 0.0, v, 0.0), rudder, smax, 5.0, psi)
        assert abs(d[3]) < 1e-7
        assert abs(d[4]) < 1e-9
        assert v > 1.0


def test_downwind_boom_falls_to_a_side() -> None:
    # Dead downwind the printed sign(0) would put the boom along the axis with no drive at all.
    s = np.array([[0.0, 0.0, 0.0, 1.0, 0.0]])
    for side in (1.0, -1.0):
        d = sb.derivatives(s, 0.0, 1.2, 5.0, 0.0, boom_side=side)
        ref = reference_derivatives((0.0, 0.0, 0.0, 1.0, 0.0), 0.0, 1.2, 5.0, 0.0, tie_side=side)
        np.testing.assert_allclose(d[0], ref, rtol=1e-12, atol=1e-12)
        assert d[0, V] > 0.0
        assert sb.sail_angle_rad(s, 1.2, 5.0, 0.0, boom_side=side)[0] == pytest.approx(side * 1.2)
    # Boom to starboard (+1) pushes the bow to port: the boat turns away from dead downwind.
    assert sb.derivatives(s, 0.0, 1.2, 5.0, 0.0, boom_side=1.0)[0, OMEGA] > 0.0


def test_surge_is_continuous_through_a_gybe_and_the_moment_flips() -> None:
    eps = 1e-9
    left = sb.derivatives(np.array([[0.0, 0.0, eps, 2.0, 0.0]]), 0.0, 1.0, 5.0, 0.0)
    right = sb.derivatives(np.array([[0.0, 0.0, -eps, 2.0, 0.0]]), 0.0, 1.0, 5.0, 0.0)
    assert left[0, V] == pytest.approx(right[0, V], abs=1e-6)
    assert left[0, OMEGA] == pytest.approx(-right[0, OMEGA], rel=1e-6)
    assert abs(left[0, OMEGA]) > 1e-3


def test_speed_stays_non_negative_under_random_commands() -> None:
    rng = np.random.default_rng(4)
    n = 200
    s = np.zeros((n, 5))
    s[:, THETA] = rng.uniform(-math.pi, math.pi, n)
    for _ in range(300):
        rudder, smax = rng.uniform(-0.8, 0.8, n), rng.uniform(0, math.pi / 2, n)
        s = sb.step(s, rudder, smax, rng.uniform(0, 12, n), 0.3, 0.2, max_step_s=0.2)
        assert np.all(s[:, V] >= -1e-12)


def test_sail_angle_matches_the_reference_rule() -> None:
    rng = np.random.default_rng(5)
    state, _, smax, a, psi = _random_cases(rng, 1000)
    a = np.maximum(a, 0.1)
    got = sb.sail_angle_rad(state, smax, a, psi)
    for i in range(len(state)):
        th, v = state[i, THETA], state[i, V]
        wx = a[i] * math.cos(psi[i] - th) - v
        wy = a[i] * math.sin(psi[i] - th)
        psi_ap = math.atan2(wy, wx)
        if math.cos(psi_ap) + math.cos(smax[i]) <= 0.0:
            want = math.remainder(psi_ap + math.pi, 2 * math.pi)
            assert math.cos(got[i] - want) == pytest.approx(1.0, abs=1e-12)
        else:
            assert got[i] == pytest.approx(-math.copysign(smax[i], wy), abs=1e-12)
        assert abs(got[i]) <= math.pi


def test_rk4_converges_at_fourth_order_on_a_smooth_reach() -> None:
    # A close reach with a fixed rudder: no gybe, smooth right-hand side.
    start = np.array([[0.0, 0.0, 2.0, 1.0, 0.0]])

    def run(h: float) -> np.ndarray:
        return sb.step(start, 0.05, 0.6, 5.0, 0.0, 20.0, max_step_s=h)

    exact = run(0.025)  # its error is 4096 times smaller than at 0.2 s
    e1 = np.abs(run(0.4) - exact).max()
    e2 = np.abs(run(0.2) - exact).max()
    assert e1 / e2 > 12.0  # 16 in theory
    assert e2 < 1e-3


def test_step_substeps_and_zero_dt() -> None:
    s = np.array([[0.0, 0.0, 1.0, 2.0, 0.1]])
    assert np.array_equal(sb.step(s, 0.1, 0.5, 5.0, 0.0, 0.0), s)
    one = sb.step(s, 0.1, 0.5, 5.0, 0.0, 0.1, max_step_s=0.1)
    two = sb.step(s, 0.1, 0.5, 5.0, 0.0, 0.05, max_step_s=0.05)
    two = sb.step(two, 0.1, 0.5, 5.0, 0.0, 0.05, max_step_s=0.05)
    np.testing.assert_allclose(sb.step(s, 0.1, 0.5, 5.0, 0.0, 0.1, max_step_s=0.05), two, rtol=1e-14, atol=1e-14)
    assert not np.array_equal(one, two)


def test_cos_sin_helper_matches_numpy() -> None:
    angles = np.concatenate(
        [np.linspace(-60, 60, 100_001), [math.pi, -math.pi, 0.0, -0.0, math.pi / 2, 1e-300, math.nextafter(math.pi, 0)]]
    )
    c, s = sb.cos_sin(angles)
    assert np.max(np.abs(c - np.cos(angles))) < 1e-14
    assert np.max(np.abs(s - np.sin(angles))) < 1e-14


@pytest.mark.parametrize(
    ("kwargs", "argument"),
    [
        ({"state": np.zeros((3, 4))}, "state"),
        ({"state": np.zeros(5)}, "state"),
        ({"state": np.full((2, 5), np.nan)}, "state"),
        ({"rudder_rad": np.zeros(3)}, "rudder_rad"),
        ({"rudder_rad": 2.0}, "rudder_rad"),
        ({"sail_max_rad": -0.1}, "sail_max_rad"),
        ({"sail_max_rad": 1.7}, "sail_max_rad"),
        ({"wind_speed_mps": -1.0}, "wind_speed_mps"),
        ({"psi_rad": math.inf}, "psi_rad"),
        ({"boom_side": 0.0}, "boom_side"),
    ],
)
def test_bad_arguments_are_named(kwargs: dict[str, object], argument: str) -> None:
    args: dict[str, object] = {
        "state": np.zeros((2, 5)),
        "rudder_rad": 0.0,
        "sail_max_rad": 0.5,
        "wind_speed_mps": 5.0,
        "psi_rad": 0.0,
    }
    args.update(kwargs)
    with pytest.raises(InvalidArgumentError) as info:
        sb.derivatives(**args)  # type: ignore[arg-type]
    assert info.value.argument == argument
    with pytest.raises(ValueError, match=argument):
        sb.step(dt_s=0.1, **args)  # type: ignore[arg-type]


def test_bad_step_and_params_are_named() -> None:
    with pytest.raises(InvalidArgumentError, match="dt_s"):
        sb.step(np.zeros((1, 5)), 0.0, 0.0, 5.0, 0.0, -1.0)
    with pytest.raises(InvalidArgumentError, match="max_step_s"):
        sb.step(np.zeros((1, 5)), 0.0, 0.0, 5.0, 0.0, 1.0, max_step_s=0.0)
    with pytest.raises(InvalidArgumentError, match="mass_kg"):
        BoatParams(mass_kg=0.0)
    with pytest.raises(InvalidArgumentError, match="drift"):
        BoatParams(drift=-0.1)
    with pytest.raises(InvalidArgumentError, match="sail_lift"):
        BoatParams(sail_lift=math.nan)
    with pytest.raises(InvalidArgumentError, match="true_wind_angle_rad"):
        sb.equilibrium(4.0, 5.0, 0.5)


def test_the_augmented_rk4_step_is_classical_rk4_to_fifth_order() -> None:
    # One step of the model's RK4 (stages on cos θ, sin θ) against one step of the classical RK4 on θ with the
    # reference derivatives: they are both 4th-order methods, so one step differs by O(h⁵).
    start = (0.0, 0.0, 0.4, 3.0, 0.3)

    def classical(h: float) -> np.ndarray:
        y = np.array(start)

        def f(z: np.ndarray) -> np.ndarray:
            return reference_derivatives(tuple(z), 0.2, 0.7, 6.0, 2.5)

        k1 = f(y)
        k2 = f(y + h / 2 * k1)
        k3 = f(y + h / 2 * k2)
        k4 = f(y + h * k3)
        out: np.ndarray = y + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        return out

    def ours(h: float) -> np.ndarray:
        out: np.ndarray = sb.step(np.array([start]), 0.2, 0.7, 6.0, 2.5, h, max_step_s=h)[0]
        return out

    d1 = np.abs(ours(0.2) - classical(0.2)).max()
    d2 = np.abs(ours(0.1) - classical(0.1)).max()
    assert d1 / d2 > 20.0  # 32 in theory
    assert d2 < 1e-5
