"""Which boats are boxed as resuming from rest (EngineParams.rest_from_verdicts, docs/traffic.md §3.2)."""

from __future__ import annotations

import numpy as np

from common.avoidance import AvoidanceState
from common.messages import Action, SafetyVerdict
from common.traffic import EngineParams
from common.traffic.decide import resume_time
from common.traffic.reach import line_traj, time_grid
from tests.unit.test_traffic_engine import ais, engine, status, verdict

SHIP = 228000043
# From the South, crossing our line 800 m ahead about 200 s from now: a boat doing 0.3 m/s cannot get there
# within the horizon, a boat resuming its line from rest (up to 9 m/s in 5 m/s of wind) can.
CROSSING = (SHIP, 800.0, -1000.0, 0.0, 5.0)


def _told(t: float, action: Action, anchor_until: float | None = None) -> SafetyVerdict:
    return SafetyVerdict(
        boat_id="b1",
        t=t,
        horizon_s=600.0,
        proven_safe=False,
        action=action,
        anchor_until=anchor_until,
        evade_course_deg=0.0 if action == "evade" else None,
        threats=(),
        valid_until=t + 150.0,
    )


def test_a_boat_sailing_its_line_on_an_unproven_normal_verdict_is_boxed_from_its_status() -> None:
    """The paper's machine holds the boat in ``anchor`` (its line was not proven) but it was told to sail on
    (nothing proven, enough nominal clearance): it sails its line at its status' speed, 0.3 m/s, and the ship
    is proven clear of that. With the machine's state as the premise (rest_from_verdicts=False) the boat is
    boxed as resuming from rest at up to its top speed, which meets the ship."""
    for rest_from_verdicts, proven in ((True, True), (False, False)):
        eng = engine(rest_from_verdicts=rest_from_verdicts)
        eng.on_status(status(100.0, sog=0.3))
        eng.on_wind("b1", 100.0, 0.0, 5.0)
        b = eng.boats["b1"]
        b.avoidance = AvoidanceState(mode="anchor", anchor_until=640.0, next_check_s=100.0, clock_s=40.0)
        eng.on_verdict(_told(40.0, "normal"))
        eng.ingest_nmea(ais(*CROSSING, 100.0), 101.0)
        v = verdict(eng, 100.0)
        assert (v.action == "normal" and v.proven_safe) is proven, (rest_from_verdicts, v)


def test_a_boat_told_to_resume_is_boxed_from_rest_until_it_can_have_resumed() -> None:
    """Anchored, then told to follow its line at t = 100: a status taken before 100 + reaction_s +
    turn_from_rest_s (60 s) says nothing of the speed it will make (0.3 m/s while it gets going), so the line
    is boxed from rest and the crossing ship is a threat; a status taken after that is what it sails."""
    eng = engine()
    eng.on_status(status(90.0, sog=0.3, mode="anchor", anchor_until=640.0))
    eng.on_verdict(_told(40.0, "anchor", anchor_until=640.0))
    eng.on_verdict(_told(100.0, "normal"))
    assert eng.boats["b1"].resume_t_s == 100.0
    eng.on_status(status(150.0, sog=0.3))
    eng.on_wind("b1", 150.0, 0.0, 5.0)
    eng.ingest_nmea(ais(SHIP, 800.0, -750.0, 0.0, 5.0, 150.0), 150.5)
    v = verdict(eng, 150.0)
    assert not (v.action == "normal" and v.proven_safe), v
    assert SHIP in v.threats
    # After the resumption, the status' speed bounds the boat again: proven clear.
    eng = engine()
    eng.on_verdict(_told(40.0, "anchor", anchor_until=640.0))
    eng.on_verdict(_told(100.0, "normal"))
    eng.on_status(status(161.0, sog=0.3))
    eng.on_wind("b1", 161.0, 0.0, 5.0)
    eng.ingest_nmea(ais(SHIP, 800.0, -945.0, 0.0, 5.0, 161.0), 161.5)
    v = verdict(eng, 161.0)
    assert (v.action, v.proven_safe) == ("normal", True), v


def test_resume_time() -> None:
    anchor, evade, line = _told(40.0, "anchor", 640.0), _told(40.0, "evade"), _told(40.0, "normal")
    # After an anchor, an evasion, no verdict, or with an anchored status: resumes at the verdict's t.
    assert resume_time(None, anchor, "anchor", _told(100.0, "normal")) == 100.0
    assert resume_time(None, evade, "follow", _told(100.0, "normal")) == 100.0
    assert resume_time(None, None, "follow", _told(100.0, "normal")) == 100.0
    assert resume_time(None, line, "anchor", _told(100.0, "normal")) == 100.0
    # A line verdict after a line verdict still valid keeps what was (never at rest: None).
    assert resume_time(None, line, "follow", _told(100.0, "normal")) is None
    assert resume_time(60.0, line, "follow", _told(100.0, "normal")) == 60.0
    # ... unless the previous one ran out first (the stale-verdict policy may have anchored it).
    assert resume_time(None, line, "follow", _told(200.0, "normal")) == 200.0
    # An anchor or an evasion ends it.
    assert resume_time(60.0, line, "follow", _told(100.0, "anchor", 700.0)) is None
    assert resume_time(60.0, line, "follow", _told(100.0, "evade")) is None


def _holds(a: np.ndarray, b: np.ndarray, grid: tuple[tuple[float, float], ...], tau: float, xy: np.ndarray) -> bool:
    """Whether some window's box at ``tau`` (seconds after the cycle) holds ``xy``."""
    for w, (g0, g1) in enumerate(grid):
        if g0 <= tau <= g1:
            s = tau - g0
            lo = b[w, :, 0] + np.minimum(a[w, :, 0] * s, a[w, :, 1] * s)
            hi = b[w, :, 1] + np.maximum(a[w, :, 0] * s, a[w, :, 1] * s)
            if bool(np.all(lo <= xy) and np.all(xy <= hi)):
                return True
    return False


def test_the_resumed_line_is_the_turns_reach_then_the_line_and_holds_boats_that_do_that() -> None:
    """rest_turn_piece: a boat resuming from rest is within v_max of its status position until the turn from
    rest ends (60 s), then on its line from wherever that left it. Boats that sail any course at up to v_max
    for the turn and then along the line at up to v_max stay in the boxes; the along-track reach is v_max
    times the time (not the turn's reach plus that, as with one piece)."""
    eng = engine()
    eng.on_status(status(100.0, sog=0.3, mode="anchor", anchor_until=640.0))
    eng.on_wind("b1", 100.0, 0.0, 5.0)
    boat = eng.boats["b1"]
    frame = eng.frame_for([boat])
    g = eng.geometry(boat, frame, 100.0)
    grid = time_grid(eng.params)
    a, b = line_traj(boat, frame, g, eng.params, grid, from_rest_s=60.0).windows(grid)
    one = EngineParams(heard_s=0.0, rest_turn_piece=False)
    a1, b1 = line_traj(boat, frame, g, one, grid, from_rest_s=60.0).windows(grid)
    v = g.v_max * 0.999  # true m/s near the map's origin
    rng = np.random.default_rng(3)
    for _ in range(200):
        course = rng.uniform(-np.pi, np.pi)
        turn = rng.uniform(0.0, 60.0)
        speed = rng.uniform(0.0, v)
        after = rng.uniform(0.0, v)
        for tau in np.linspace(0.0, 600.0, 61):
            d = speed * min(tau, turn)
            xy = g.xy + d * np.array([np.cos(course), np.sin(course)]) + np.array([after * max(0.0, tau - turn), 0.0])
            if xy[0] > 2900.0:  # the line ends at 3000 m, where the boat holds
                break
            assert _holds(a, b, grid, float(tau), xy), (course, turn, tau)
            assert _holds(a1, b1, grid, float(tau), xy)
    # The window from 120 s: the two pieces reach v_max (120 s + the turn's) farther along at most; one piece
    # the turn's reach (v_max 60 s) more.
    w = next(n for n, (g0, _) in enumerate(grid) if g0 == 120.0)
    reach = g.xy[0] + g.v_max * 1.01 * 120.0 + 50.0  # the status box: GNSS, one control step
    assert b[w, 0, 1] <= reach
    assert b1[w, 0, 1] > b[w, 0, 1] + 0.9 * g.v_max * 60.0


def test_a_holding_boat_stops_and_drifts_downwind_inside_its_hold_box() -> None:
    """hold_drift_from_wind: ``common.sailboat`` with the hold's actuators (rudder hard over, sheet in), from
    headings all round and speeds up to v_max, stays within ``hold_coast_m + t hold_velocity`` of its start
    for 600 s; the box is the downwind sector, much smaller than drift_mps in every direction."""
    from common import sailboat
    from common.boat.modes import hold_actuators
    from common.controller import ControllerParams
    from common.traffic.reach import Geometry, hold_velocity

    p = EngineParams()
    rudder, sail = hold_actuators(ControllerParams().rudder_max)
    for wind, psi in ((2.5, -np.pi / 2), (12.0, 0.4)):
        g = Geometry(
            xy=np.zeros(2),
            dt_s=0.0,
            dt_lo_s=0.0,
            k=1.0,
            eps=0.0,
            psi=psi,
            v_max=p.boat_speed_per_wind * wind + p.boat_speed_abs_mps,
            heading_h=np.radians(p.heading_allowance_deg),
            drift_mps=p.drift_per_wind * wind,
            sog_mps=0.0,
        )
        a = hold_velocity(g, p)
        starts = [(th, v) for th in np.linspace(-np.pi, np.pi, 12, endpoint=False) for v in (0.0, g.v_max)]
        st = np.array([[0.0, 0.0, th, v, 0.0] for th, v in starts])
        n = len(st)
        for k in range(1, 601):
            st = sailboat.step(st, np.full(n, rudder), np.full(n, sail), wind, psi, 1.0)
            lo = a[:, 0] * k - p.hold_coast_m
            hi = a[:, 1] * k + p.hold_coast_m
            assert np.all((st[:, :2] >= lo) & (st[:, :2] <= hi)), (wind, k)
        if wind < 5.0:  # downwind only: much smaller than drift_mps in every direction (above 10 m/s: larger)
            assert (a[:, 1] - a[:, 0]).sum() < 2.0 * p.drift_mps
    off = EngineParams(hold_drift_from_wind=False)
    assert np.array_equal(hold_velocity(g, off)[0], [-hold_velocity(g, off)[0, 1], hold_velocity(g, off)[0, 1]])


def test_a_verdict_far_ahead_of_every_observation_is_refused() -> None:
    """A replica's verdict dated beyond max_future_s after the newest observation is refused with a reason
    (the service counts it), and leaves the boat's verdict and resumption as they were."""
    eng = engine()
    assert eng.on_verdict(_told(40.0, "anchor", anchor_until=640.0)) == ""
    assert eng.newest_t is not None
    far = eng.newest_t + eng.params.max_future_s + 1.0
    why = eng.on_verdict(_told(far, "normal"))
    assert "max_future_s" in why
    assert f"{far!r}" in why
    b = eng.boats["b1"]
    assert b.verdict is not None
    assert b.verdict.t == 40.0
    assert b.resume_t_s is None
    # Within max_future_s it is taken (a replica's clock a little ahead).
    assert eng.on_verdict(_told(eng.newest_t + eng.params.max_future_s, "normal")) == ""
    assert eng.boats["b1"].verdict is not None
    assert eng.boats["b1"].verdict.action == "normal"
