"""LineFollower: legs, the paper's integrator, restorable state, and each improvement with and without."""

from __future__ import annotations

import dataclasses
import itertools
import json
import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from common.controller import ControllerParams, decide, follow_line, line_error
from common.errors import DegenerateLineError, InvalidArgumentError
from common.follower import FLAT, FollowerOptions, FollowerState, LineFollower, LineGeometry, Steering

P = ControllerParams()
PAPER = FollowerOptions.paper()
ZETA = P.zeta
# Wind blowing toward the South (from the North): psi = -pi/2, upwind is North.
PSI_N = -math.pi / 2


def _only(**on: bool) -> FollowerOptions:
    """The paper plus the named options."""
    return dataclasses.replace(PAPER, **on)


# ------------------------------------------------------------------------------------------------ geometry


def test_flat_geometry_matches_the_controller_and_the_protocol() -> None:
    assert isinstance(FLAT, LineGeometry)
    m, a, b = (12.0, -7.0), (1.0, 2.0), (40.0, 30.0)
    assert FLAT.line_error(m, a, b) == pytest.approx(line_error(m, a, b), abs=1e-12)
    e, phi, rem = FLAT.measure(m, a, b)
    assert (e, phi) == pytest.approx(FLAT.line_error(m, a, b))
    assert rem == pytest.approx(FLAT.remaining_m(m, a, b))


@pytest.mark.parametrize(("x", "want"), [(0.0, 100.0), (60.0, 40.0), (100.0, 0.0), (130.0, -30.0)])
def test_remaining_is_the_distance_to_the_perpendicular_through_b(x: float, want: float) -> None:
    # Independent of the lateral offset: the perpendicular through b is the line x = 100 here.
    for y in (-80.0, 0.0, 35.0):
        assert FLAT.remaining_m((x, y), (0.0, 0.0), (100.0, 0.0)) == pytest.approx(want)


def test_geodetic_geometry_satisfies_the_protocol() -> None:
    geodesy = pytest.importorskip("common.geodesy")
    assert isinstance(geodesy.GEODETIC, LineGeometry)


def test_flat_geometry_errors_name_the_argument() -> None:
    with pytest.raises(InvalidArgumentError) as info:
        FLAT.line_error((math.nan, 0.0), (0.0, 0.0), (1.0, 0.0))
    assert info.value.argument.startswith("m")
    with pytest.raises(DegenerateLineError):
        FLAT.remaining_m((0.0, 0.0), (1.0, 1.0), (1.0, 1.0))


# ---------------------------------------------------------------------------------------------------- legs


def _step(f: LineFollower, t: float, m: tuple[float, float], theta: float = 0.0, psi: float = 0.0) -> Steering:
    return f.update(t_s=t, m=m, theta_rad=theta, psi_rad=psi)


def test_legs_switch_past_the_perpendicular_through_b() -> None:
    f = LineFollower([(0.0, 0.0), (100.0, 0.0), (100.0, 100.0), (0.0, 100.0)])
    s = _step(f, 0.0, (50.0, 3.0))
    assert (s.leg_index, s.leg_switched, s.done) == (0, False, False)
    s = _step(f, 1.0, (99.999, 20.0))
    assert (s.leg_index, s.leg_switched) == (0, False)
    s = _step(f, 2.0, (100.0, -20.0))  # remaining == 0: the leg is done, wherever the boat is across it
    assert (s.leg_index, s.leg_switched) == (1, True)
    assert s.phi_rad == pytest.approx(math.pi / 2)
    assert s.e_m == pytest.approx(0.0)
    s = _step(f, 3.0, (101.0, 10.0))
    assert (s.leg_index, s.leg_switched) == (1, False)
    assert f.leg_index == 1
    # Already past legs 1 and 2 at once: both are done, and so is the mission.
    s = _step(f, 4.0, (-5.0, 150.0))
    assert s.done
    assert s.leg_switched
    assert s.leg_index == 3
    assert (s.rudder_rad, s.sail_max_rad) == (0.0, 0.0)
    assert f.done
    again = _step(f, 5.0, (-6.0, 150.0))
    assert again.done
    assert not again.leg_switched


def test_a_done_follower_stays_done_after_a_restart() -> None:
    f = LineFollower([(0.0, 0.0), (10.0, 0.0)])
    _step(f, 0.0, (20.0, 0.0))
    g = LineFollower(f.waypoints, state=f.state)
    assert g.done
    assert _step(g, 1.0, (0.0, 0.0)).done


# ---------------------------------------------------------------------------------- paper equivalence


@given(
    st.lists(
        st.tuples(st.floats(-300, 2300), st.floats(-200, 200), st.floats(-4, 4), st.floats(-4, 4), st.floats(0.01, 5)),
        min_size=1,
        max_size=40,
    )
)
def test_paper_options_are_exactly_follow_line(updates: list[tuple[float, float, float, float, float]]) -> None:
    """With every improvement off and no integrator, each update is the stateless contract function with q
    carried along: the paper's algorithm, reachable as it is."""
    a, b = (0.0, 0.0), (2000.0, 500.0)
    f = LineFollower([a, b], options=PAPER)
    q, t = 1, 0.0
    for x, y, theta, psi, dt in updates:
        t += dt
        if FLAT.remaining_m((x, y), a, b) <= 0.0:
            break
        s = f.update(t_s=t, m=(x, y), theta_rad=theta, psi_rad=psi)
        rudder, sail, q = follow_line((x, y), theta, psi, a, b, q)
        assert (s.rudder_rad, s.sail_max_rad, s.q) == (rudder, sail, q)


# -------------------------------------------------------------------------------------------- integrator


def test_integrator_accumulates_alpha_dt_e_and_feeds_theta_star() -> None:
    params = ControllerParams(integrator_gain=0.01)
    f = LineFollower([(0.0, 0.0), (1e5, 0.0)], params=params, options=PAPER)
    psi = 0.0  # wind from the West, blowing East along the line: never close hauled
    z = 0.0
    for k, t in enumerate([0.0, 1.0, 3.0, 3.5, 10.0]):
        s = _step(f, t, (10.0 * k, 10.0), psi=psi)
        dt = 0.0 if k == 0 else t - [0.0, 1.0, 3.0, 3.5, 10.0][k - 1]
        z += 0.01 * dt * 10.0
        assert f.state.z_m == pytest.approx(z)
        want = decide(10.0, 0.0, 0.0, psi, 1, params, z_m=z)
        assert s.theta_bar_rad == pytest.approx(want.theta_bar_rad)
        assert not s.close_hauled
    assert z == pytest.approx(1.0)  # the paper's example: 10 m for 100 s (here 10 s at alpha 0.01) -> 1 m


def test_integrator_resets_far_away_on_leg_switch_and_close_hauled() -> None:
    params = ControllerParams(integrator_gain=0.01)
    f = LineFollower([(0.0, 0.0), (1000.0, 0.0), (1000.0, 1000.0)], params=params, options=PAPER)
    _step(f, 0.0, (0.0, 20.0))
    _step(f, 10.0, (10.0, 20.0))
    assert f.state.z_m == pytest.approx(2.0)
    _step(f, 11.0, (20.0, 50.5))  # |e| > r (the paper's 50 m)
    assert f.state.z_m == 0.0
    _step(f, 21.0, (30.0, 20.0))
    assert f.state.z_m == pytest.approx(2.0)
    s = _step(f, 31.0, (1000.0, 20.0))  # leg switch
    assert s.leg_switched
    assert f.state.z_m == 0.0
    # Leg 1 runs North; with the wind from the North it is upwind: close hauled, z forced to 0.
    s = _step(f, 41.0, (1000.0 - 10.0, 100.0), psi=PSI_N)
    assert s.close_hauled
    assert f.state.z_m == 0.0


@pytest.mark.parametrize(("t2", "want_z"), [(100.0, 0.0), (99.0, 0.0), (110.0, 1.0), (1e6, 1.0)])
def test_integrator_dt_first_zero_backwards_and_capped(t2: float, want_z: float) -> None:
    """dt is 0 on the first update, 0 when the clock stands still or goes back, at most integrator_max_dt_s."""
    params = ControllerParams(integrator_gain=0.01)
    f = LineFollower([(0.0, 0.0), (1e5, 0.0)], params=params, options=PAPER)  # max dt 10 s
    _step(f, 100.0, (0.0, 10.0))
    assert f.state.z_m == 0.0
    _step(f, t2, (1.0, 10.0))
    assert f.state.z_m == pytest.approx(want_z)


# ------------------------------------------------------------------------------------------------ state


def _upwind_run(f: LineFollower, n: int, seed: int) -> list[Steering]:
    rng = np.random.default_rng(seed)
    out = []
    for k in range(n):
        m = (float(rng.uniform(-60, 60)), 20.0 * k + float(rng.uniform(-5, 5)))
        out.append(f.update(t_s=2.0 * k, m=m, theta_rad=float(rng.uniform(-3, 3)), psi_rad=PSI_N))
    return out


def test_state_restores_a_follower_exactly() -> None:
    waypoints = [(0.0, 0.0), (0.0, 3000.0)]
    whole = LineFollower(waypoints, params=ControllerParams(integrator_gain=0.001))
    first = _upwind_run(whole, 200, seed=3)
    saved = json.loads(json.dumps(whole.state.as_dict()))  # what a service writes to disk and reads back
    rest = _upwind_run(whole, 60, seed=4)
    resumed = LineFollower(waypoints, params=ControllerParams(integrator_gain=0.001), state=FollowerState(**saved))
    assert resumed.state == FollowerState(**saved)
    # the same next updates (times continue from the saved t_s)
    rng = np.random.default_rng(4)
    for k, want in enumerate(rest):
        m = (float(rng.uniform(-60, 60)), 20.0 * k + float(rng.uniform(-5, 5)))
        got = resumed.update(t_s=2.0 * (k + 200), m=m, theta_rad=float(rng.uniform(-3, 3)), psi_rad=PSI_N)
        assert got == want
    assert any(s.tacked for s in first)


def test_restart_resumes_leg_and_tack() -> None:
    f = LineFollower([(0.0, 0.0), (0.0, 100.0), (100.0, 100.0)])
    _step(f, 0.0, (40.0, 50.0), psi=PSI_N)  # right... of a North line x > 0 means e < 0
    _step(f, 1.0, (0.0, 101.0), psi=PSI_N)
    g = LineFollower(f.waypoints, state=f.state)
    assert (g.leg_index, g.state.q) == (f.leg_index, f.state.q) == (1, -1)


@pytest.mark.parametrize(
    ("field", "value"),
    [("leg_index", -1), ("leg_index", True), ("q", 0), ("q", 2), ("side", 3), ("z_m", math.nan), ("t_s", math.inf),
     ("escape_q", 5), ("progress_remaining_m", math.nan)],
)  # fmt: skip
def test_follower_state_validation(field: str, value: object) -> None:
    with pytest.raises(InvalidArgumentError) as info:
        FollowerState(**{field: value})  # type: ignore[arg-type]
    assert info.value.argument == field


def test_state_beyond_the_mission_is_rejected() -> None:
    with pytest.raises(InvalidArgumentError) as info:
        LineFollower([(0.0, 0.0), (1.0, 0.0)], state=FollowerState(leg_index=2))
    assert info.value.argument == "state"


# ----------------------------------------------------------------------------------------------- tacks


def test_tacked_is_true_on_the_update_where_the_close_hauled_side_flips() -> None:
    """Dead-upwind line (North, wind from the North): crossing from e = +40 to e = -40 changes q and the tack."""
    f = LineFollower([(0.0, 0.0), (0.0, 5000.0)], options=PAPER)
    s1 = _step(f, 0.0, (-40.0, 10.0), theta=math.pi / 2, psi=PSI_N)  # left of a North line: x < 0
    assert (s1.q, s1.close_hauled, s1.tacked) == (1, True, False)
    assert s1.theta_bar_rad == pytest.approx(math.pi / 2 - ZETA)  # starboard... heading East of North
    s2 = _step(f, 1.0, (-10.0, 20.0), theta=math.pi / 2, psi=PSI_N)
    assert not s2.tacked
    s3 = _step(f, 2.0, (40.0, 30.0), theta=math.pi / 2, psi=PSI_N)
    assert (s3.q, s3.tacked) == (-1, True)
    assert s3.theta_bar_rad == pytest.approx(math.pi / 2 + ZETA)
    assert not _step(f, 3.0, (41.0, 40.0), theta=math.pi / 2, psi=PSI_N).tacked


@pytest.mark.parametrize("guard", [False, True])
def test_tack_guard_limits_tacks_per_interval(guard: bool) -> None:
    """Positions jumping across the line every second (a noisy fix): a tack on every update without the guard,
    at most one per min_tack_interval_s (10 s) with it."""
    f = LineFollower([(0.0, 0.0), (0.0, 5000.0)], options=_only(tack_guard=guard))
    tacks = [
        _step(f, float(k), (40.0 if k % 2 else -40.0, 10.0 * k), theta=math.pi / 2, psi=PSI_N).tacked for k in range(60)
    ]
    times = [k for k, tk in enumerate(tacks) if tk]
    if guard:
        assert len(times) <= 6
        assert all(b - a >= 10 for a, b in itertools.pairwise(times))
    else:
        assert len(times) == 59


@pytest.mark.parametrize("wide", [False, True])
def test_wide_tack_band_moves_the_hysteresis(wide: bool) -> None:
    f = LineFollower([(0.0, 0.0), (0.0, 5000.0)], options=_only(wide_tack_band=wide))
    _step(f, 0.0, (40.0, 0.0), psi=PSI_N)  # right of the line: q = -1
    s = _step(f, 1.0, (-27.0, 10.0), psi=PSI_N)  # 27 m left: beyond r/2 = 25, inside 0.6 r = 30
    assert s.q == (-1 if wide else 1)
    assert _step(f, 2.0, (-31.0, 20.0), psi=PSI_N).q == 1


# ------------------------------------------------------------------------------------------ nearest tack


@pytest.mark.parametrize("nearest", [False, True])
def test_nearest_tack_when_theta_star_enters_the_no_go_zone(nearest: bool) -> None:
    """A line 62 degrees from the wind's origin (sailable), the boat 5 m left of it with a stale q = +1: theta*
    (61 degrees off) falls into the no-go zone. The paper's Step 7 takes q = +1, a course 122 degrees from the
    line (going backwards); the option takes the close-hauled course on theta*'s side, 2 degrees off it."""
    phi = math.pi / 2 + math.radians(62)
    u = (math.cos(phi), math.sin(phi))
    left = (-u[1], u[0])
    f = LineFollower([(0.0, 0.0), (2000 * u[0], 2000 * u[1])], options=_only(nearest_tack=nearest))
    s0 = _step(f, 0.0, (100 * u[0], 100 * u[1]), theta=phi, psi=PSI_N)
    assert not s0.close_hauled
    assert s0.q == 1
    m = (200 * u[0] + 5 * left[0], 200 * u[1] + 5 * left[1])
    s = _step(f, 1.0, m, theta=phi, psi=PSI_N)
    assert s.e_m == pytest.approx(5.0)
    assert s.close_hauled
    off = math.degrees(abs(math.remainder(s.theta_bar_rad - phi, 2 * math.pi)))
    if nearest:
        assert s.q == -1
        assert off == pytest.approx(2.0)
        assert not s.tacked
        assert math.sin(s.theta_bar_rad - phi) < 0  # toward the line
    else:
        assert s.q == 1
        assert off == pytest.approx(122.0)
        assert s.tacked


@pytest.mark.parametrize("reach", [False, True])
def test_reach_near_tack_never_takes_the_far_tack_on_a_sailable_line(reach: bool) -> None:
    """A reach 80 degrees from the wind's origin; the boat 48 m to leeward of it (beyond the tack band):
    theta* (22 degrees off the line, toward the wind) is in the no-go zone. Entering close-hauled mode takes
    the near tack (nearest_tack); on the next update Step 2 sets q = sign(e), the *far* tack, 140 degrees
    from the line (backwards), unless reach_near_tack keeps the near one, 20 degrees off, still closing on
    the line."""
    phi = math.pi / 2 + math.radians(80)
    u = (math.cos(phi), math.sin(phi))
    left = (-u[1], u[0])
    f = LineFollower([(0.0, 0.0), (4000 * u[0], 4000 * u[1])], options=_only(nearest_tack=True, reach_near_tack=reach))
    _step(f, 0.0, (100 * u[0], 100 * u[1]), theta=phi, psi=PSI_N)
    offs = []
    for k in range(1, 4):
        m = (200 * u[0] + 48 * left[0] + k * u[0], 200 * u[1] + 48 * left[1] + k * u[1])
        s = _step(f, float(k), m, theta=phi, psi=PSI_N)
        assert s.close_hauled
        offs.append(abs(math.degrees(math.remainder(s.theta_bar_rad - phi, 2 * math.pi))))
    assert offs[0] == pytest.approx(20.0)  # entering: the near tack either way
    if reach:
        assert offs[1:] == pytest.approx([20.0, 20.0])
    else:
        assert offs[1] == pytest.approx(140.0)


# --------------------------------------------------------------------------------------------- irons


@pytest.mark.parametrize("escape", [False, True])
def test_escape_from_irons(escape: bool) -> None:
    """A boat lying still, bow 15 degrees off the wind on an upwind line: no progress for stall_window_s ->
    escape: a fixed close-hauled course 10 degrees below the edge of the no-go zone, sheet in while the bow is in
    the no-go zone, for escape_duration_s; then the paper's steering resumes with the escape's tack."""
    opts = _only(escape_irons=escape)
    f = LineFollower([(0.0, 0.0), (0.0 + 500 * math.cos(1.8), 500 * math.sin(1.8))], options=opts)
    heading = math.pi / 2 + math.radians(15)
    steer = [_step(f, 0.5 * k, (0.0, 0.0), theta=heading, psi=PSI_N) for k in range(200)]  # 100 s
    escaping = [
        k for k, s in enumerate(steer) if abs(s.sail_max_rad - opts.escape_sail_max_rad) < 1e-12 and s.close_hauled
    ]
    if not escape:
        assert not escaping
        assert all(s.sail_max_rad == pytest.approx((math.pi / 4) * (1 - math.cos(ZETA))) for s in steer)
        return
    assert escaping[0] == 120  # t = 60 s: the first full window without progress
    assert escaping[-1] == 179  # held for 30 s
    esc = steer[120]
    q = esc.q
    assert esc.theta_bar_rad == pytest.approx(
        math.remainder(math.pi + PSI_N - q * (ZETA + math.radians(10)), 2 * math.pi)
    )
    assert steer[180].q == q  # the paper's steering again, keeping the escape's tack
    assert not math.isclose(steer[180].sail_max_rad, opts.escape_sail_max_rad)
    # The escape is part of the state: a restart in the middle of it continues it.
    f2 = LineFollower(f.waypoints, options=opts)
    for k in range(130):
        _step(f2, 0.5 * k, (0.0, 0.0), theta=heading, psi=PSI_N)
    g = LineFollower(f.waypoints, options=opts, state=f2.state)
    assert _step(g, 65.0, (0.0, 0.0), theta=heading, psi=PSI_N).sail_max_rad == opts.escape_sail_max_rad


def test_best_escape_tack_makes_progress() -> None:
    """The escape tack is the close-hauled course nearer the line's direction."""
    phi = math.pi / 2 + math.radians(15)  # line 15 degrees left of upwind: the left tack (q = -1) is 45 degrees off
    f = LineFollower([(0.0, 0.0), (100 * math.cos(phi), 100 * math.sin(phi))], options=_only(escape_irons=True))
    s = None
    for k in range(130):
        s = _step(f, 0.5 * k, (0.0, 0.0), theta=math.pi / 2, psi=PSI_N)
    assert s is not None
    assert s.q == -1
    assert math.cos(s.theta_bar_rad - phi) > math.cos(ZETA + math.radians(10) + math.radians(15)) - 1e-9


# ------------------------------------------------------------------------------------------------ options


def test_option_defaults_and_paper() -> None:
    d = FollowerOptions()
    assert d.escape_irons
    assert d.tack_guard
    assert d.wide_tack_band
    assert d.nearest_tack
    p = FollowerOptions.paper()
    assert [p.escape_irons, p.tack_guard, p.wide_tack_band, p.nearest_tack] == [False] * 4


@pytest.mark.parametrize(
    ("field", "value"),
    [("escape_irons", 1), ("stall_window_s", 0.0), ("stall_min_vmg_mps", -1.0), ("escape_duration_s", math.nan),
     ("escape_bear_away_rad", math.pi / 2), ("escape_sail_max_rad", 0.0), ("min_tack_interval_s", -1.0),
     ("tack_band_r", 1.5), ("integrator_max_dt_s", 0.0)],
)  # fmt: skip
def test_option_validation(field: str, value: object) -> None:
    with pytest.raises(InvalidArgumentError) as info:
        FollowerOptions(**{field: value})  # type: ignore[arg-type]
    assert info.value.argument == field


# -------------------------------------------------------------------------------------------- bad input


def test_bad_waypoints() -> None:
    with pytest.raises(InvalidArgumentError) as info:
        LineFollower([(0.0, 0.0)])
    assert info.value.argument == "waypoints"
    with pytest.raises(DegenerateLineError) as info2:
        LineFollower([(0.0, 0.0), (1.0, 1.0), (1.0, 1.0)])
    assert info2.value.argument == "waypoints[2]"
    with pytest.raises(InvalidArgumentError) as info:
        LineFollower([(0.0, 0.0), (math.nan, 1.0)])
    assert info.value.argument.startswith("waypoints[1]")


@pytest.mark.parametrize(
    ("kwargs", "name"),
    [({"t_s": math.nan}, "t_s"), ({"theta_rad": math.inf}, "theta_rad"), ({"psi_rad": "x"}, "psi_rad"),
     ({"m": (1.0, math.nan)}, "m"), ({"m": (1.0, 2.0, 3.0)}, "m")],
)  # fmt: skip
def test_bad_update_names_the_argument_and_keeps_the_state(kwargs: dict[str, object], name: str) -> None:
    f = LineFollower([(0.0, 0.0), (100.0, 0.0)])
    _step(f, 0.0, (1.0, 1.0))
    before = f.state
    args: dict[str, object] = {"t_s": 1.0, "m": (2.0, 1.0), "theta_rad": 0.0, "psi_rad": 0.0}
    args.update(kwargs)
    with pytest.raises(InvalidArgumentError) as info:
        f.update(**args)  # type: ignore[arg-type]
    assert info.value.argument.startswith(name)
    assert f.state == before
