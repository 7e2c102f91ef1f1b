"""Tight decisions that stay proofs (issue 14 §1; docs/traffic.md §3.2-3.3, docs/decisions.md):

- an anchor is lifted as soon as the line, *as resumed from rest*, is proven (``lift_anchor_early``), and only
  then; the paper's machine (anchored for the full ``anchor_s``) stays available;
- no verdict is proven safe before every contact had time to report once (``heard_s``);
- nothing proven: the candidate with enough nominal clearance rather than an anchor on a ship's track;
- the decision's choices (:func:`common.traffic.decide.decide`) on their own.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from common.avoidance import AvoidanceState
from common.messages import Action
from common.traffic import EngineParams, TrafficEngine
from common.traffic.decide import decide
from common.traffic.nominal import nominal_clearance
from common.traffic.reach import line_traj, time_grid
from tests.unit.test_traffic_engine import ais, engine, status, verdict

SHIP = 228000042


def _anchored(eng: TrafficEngine, t: float, sog: float = 0.3) -> None:
    """b1 anchored since t - 60 (until t + 540), its status at t saying so."""
    eng.on_status(status(t, sog=sog, mode="anchor", anchor_until=t + 540.0))
    eng.on_wind("b1", t, 0.0, 5.0)
    eng.boats["b1"].avoidance = AvoidanceState(mode="anchor", anchor_until=t + 540.0, next_check_s=t, clock_s=t - 60.0)


# ------------------------------------------------------------------------------------ anchor_s as a maximum


def test_an_anchor_is_lifted_when_the_resumed_line_is_proven() -> None:
    eng = engine()
    _anchored(eng, 100.0)
    eng.ingest_nmea(ais(SHIP, 0.0, 9000.0, 0.0, 5.0, 100.0), 101.0)  # far North, heading away
    v = verdict(eng, 100.0)
    assert (v.action, v.proven_safe, v.anchor_until) == ("normal", True, None)
    assert eng.boats["b1"].avoidance.mode == "normal"


def test_the_paper_keeps_the_anchor_for_its_full_time() -> None:
    eng = engine(lift_anchor_early=False)
    _anchored(eng, 100.0)
    eng.ingest_nmea(ais(SHIP, 0.0, 9000.0, 0.0, 5.0, 100.0), 101.0)
    v = verdict(eng, 100.0)
    assert (v.action, v.anchor_until) == ("anchor", 640.0)
    # At the end of the anchor time Step 1 again: normal.
    eng.on_status(status(640.0, sog=0.3, mode="anchor", anchor_until=640.0))
    eng.on_wind("b1", 640.0, 0.0, 5.0)
    eng.ingest_nmea(ais(SHIP, 0.0, 9000.0, 0.0, 5.0, 640.0), 641.0)
    assert verdict(eng, 640.0).action == "normal"


# A ship from the South crossing our line 800 m ahead about 200 s from now: a boat doing 0.3 m/s cannot get
# there within the horizon, a boat resuming its line from rest (9 m/s top speed in 5 m/s of wind) can.
CROSSING = (SHIP, 800.0, -1000.0, 0.0, 5.0)


def test_a_slow_boat_under_way_is_proven_clear_of_the_crossing_ship() -> None:
    """The premise of the next test: with the status' speed (0.3 m/s) the line is proven."""
    eng = engine()
    eng.on_status(status(100.0, sog=0.3))
    eng.ingest_nmea(ais(*CROSSING, 100.0), 101.0)
    v = verdict(eng, 100.0)
    assert (v.action, v.proven_safe) == ("normal", True)


def test_an_anchor_is_not_lifted_while_the_line_from_rest_is_not_proven() -> None:
    """The same boat and ship, the boat anchored: lifting the anchor means sailing the line from rest at up
    to its top speed, which meets the ship: the anchor stays (proven), the ship named, anchor_until kept."""
    eng = engine()
    _anchored(eng, 100.0)
    eng.ingest_nmea(ais(*CROSSING, 100.0), 101.0)
    v = verdict(eng, 100.0)
    assert (v.action, v.proven_safe, v.anchor_until) == ("anchor", True, 640.0)
    assert v.threats == (SHIP,)


def test_the_line_from_rest_holds_the_naive_line_and_reaches_farther() -> None:
    """line_traj(from_rest_s=...) against the status-speed line of an anchored boat: once the turn from rest
    is over (60 s), every window's box of the resumed line holds the naive one (it allows every speed up to
    v_max, from anywhere the turn may have left it), and reaches beyond it. (During the turn the resumed box
    is the reach from the status position, tighter across than the naive corridor.)"""
    eng = engine()
    _anchored(eng, 100.0)
    boat = eng.boats["b1"]
    frame = eng.frame_for([boat])
    g = eng.geometry(boat, frame, 100.0)
    grid = time_grid(eng.params)
    na, nb = line_traj(boat, frame, g, eng.params, grid).windows(grid)
    ra, rb = line_traj(boat, frame, g, eng.params, grid, from_rest_s=60.0).windows(grid)
    for w, (g0, g1) in enumerate(grid):
        if g0 < 60.0:
            continue
        for tau in (0.0, g1 - g0):  # positions at both ends of each window: naive within resumed
            lo_n, hi_n = (
                nb[w, :, 0] + np.minimum(na[w, :, 0] * tau, na[w, :, 1] * tau),
                nb[w, :, 1] + np.maximum(na[w, :, 0] * tau, na[w, :, 1] * tau),
            )
            lo_r, hi_r = (
                rb[w, :, 0] + np.minimum(ra[w, :, 0] * tau, ra[w, :, 1] * tau),
                rb[w, :, 1] + np.maximum(ra[w, :, 0] * tau, ra[w, :, 1] * tau),
            )
            assert (lo_r <= lo_n + 1e-9).all()
            assert (hi_r >= hi_n - 1e-9).all()
    last = len(grid) - 1
    length = grid[last][1] - grid[last][0]
    assert rb[last, 0, 1] + ra[last, 0, 1] * length > nb[last, 0, 1] + na[last, 0, 1] * length + 1000.0


# ------------------------------------------------------------------------------------------ heard window


def test_no_verdict_is_proven_before_every_contact_was_heard() -> None:
    eng = engine(heard_s=10.0)  # first input: b1's status at t = 100
    result = eng.cycle(105.0)
    (v,) = result.verdicts
    assert (v.action, v.proven_safe) == ("normal", False)
    assert result.stats.before_heard == 1
    eng.on_status(status(110.0))
    eng.on_wind("b1", 110.0, 0.0, 5.0)
    result = eng.cycle(110.0)
    (v,) = result.verdicts
    assert (v.action, v.proven_safe) == ("normal", True)
    assert result.stats.before_heard == 0


def test_the_heard_window_starts_at_the_first_ais_input_too() -> None:
    eng = TrafficEngine(EngineParams())
    eng.ingest_nmea(ais(SHIP, 0.0, 9000.0, 0.0, 5.0, 50.0), 50.0)  # heard before any status
    assert eng.first_input_t == 50.0
    assert not eng.heard(59.9)
    assert eng.heard(60.0)


def test_heard_s_is_validated() -> None:
    with pytest.raises(ValueError, match="heard_s"):
        EngineParams(heard_s=-1.0)


# ------------------------------------------------------------------------------------ nothing proven


def test_nominal_clearance_is_the_closest_approach_of_the_midpoints() -> None:
    grid_len = (100.0, 200.0)
    own_b = np.zeros((1, 2, 2, 2))
    own_b[0, 1, 0] = [100.0, 100.0]  # window 2 starts at x = 100 (1 m/s East)
    own_a = np.zeros((1, 2, 2, 2))
    own_a[0, :, 0] = [0.5, 1.5]  # mid 1 m/s East
    # A contact 50 m North of our track, passing x = 150 at t = 150 going West at 1 m/s: closest 50 m.
    con_b = np.zeros((1, 2, 2, 2))
    con_b[0, 0] = [[300.0, 300.0], [40.0, 60.0]]
    con_b[0, 1] = [[200.0, 200.0], [40.0, 60.0]]
    con_a = np.zeros((1, 2, 2, 2))
    con_a[0, :, 0] = [-1.0, -1.0]
    got = nominal_clearance(own_a, own_b, con_a, con_b, grid_len)
    assert got == pytest.approx([50.0])


def test_a_ship_bearing_down_with_nothing_proven_gives_an_unproven_course_not_an_anchor_on_its_track() -> None:
    # Head-on on our line at 12 m/s, 700 m off: neither the line, nor the anchor, nor any course is proven.
    ship = (SHIP, 700.0, 0.0, 270.0, 12.0)
    eng = engine()
    eng.ingest_nmea(ais(*ship, 100.0), 101.0)
    v = verdict(eng, 100.0)
    assert not v.proven_safe
    assert v.action == "evade"
    assert v.evade_course_deg is not None
    assert SHIP in v.threats
    # Off the ship's track (East-West): a course with a northerly or southerly component.
    assert abs(math.cos(math.radians(v.evade_course_deg))) >= math.sin(math.radians(20.0))
    # The old fallback, kept as an option: an unproven anchor, where the ship goes.
    eng = engine(nominal_fallback=False)
    eng.ingest_nmea(ais(*ship, 100.0), 101.0)
    v = verdict(eng, 100.0)
    assert (v.action, v.proven_safe) == ("anchor", False)


# ------------------------------------------------------------------------------------ decide() on its own


def _never() -> float | None:
    raise AssertionError("not to be asked")


def test_decide_prefers_a_proven_escape_only_when_asked() -> None:
    d = decide("anchor", 700.0, [1], lambda: (True, []), lambda: 0.0, prefer_escape=True)
    assert (d.action, d.proven_safe, d.evade_course_deg, d.anchor_until) == ("evade", True, 90.0, None)
    d = decide("anchor", 700.0, [1], lambda: (True, []), _never)
    assert (d.action, d.proven_safe, d.anchor_until) == ("anchor", True, 700.0)
    # Preferred but none proven: the proven anchor.
    d = decide("anchor", 700.0, [1], lambda: (True, []), lambda: None, prefer_escape=True)
    assert (d.action, d.proven_safe) == ("anchor", True)


def test_decide_falls_back_to_the_given_course_unproven_with_every_threat() -> None:
    d = decide("anchor", 700.0, [1], lambda: (False, [2]), lambda: None, fallback=lambda: ("evade", np.pi / 2))
    assert (d.action, d.proven_safe, d.evade_course_deg, d.threats) == ("evade", False, 0.0, (1, 2))
    d = decide("anchor", 700.0, [1], lambda: (False, [2]), lambda: None, fallback=lambda: ("anchor", None))
    assert (d.action, d.proven_safe, d.anchor_until, d.threats) == ("anchor", False, 700.0, (1, 2))
    d = decide("anchor", 700.0, [1], lambda: (False, [2]), lambda: None, fallback=lambda: ("normal", None))
    assert (d.action, d.proven_safe, d.anchor_until, d.threats) == ("normal", False, None, (1, 2))
    # Without a fallback: the unproven anchor. A proven line never asks for anything else.
    d = decide("anchor", 700.0, [1], lambda: (False, [2]), lambda: None)
    assert (d.action, d.proven_safe) == ("anchor", False)
    d = decide("normal", None, [], _never_proof, _never, fallback=_never_fallback)
    assert (d.action, d.proven_safe) == ("normal", True)


def _never_proof() -> tuple[bool, list[int]]:
    raise AssertionError("not to be asked")


def _never_fallback() -> tuple[Action, float | None]:
    raise AssertionError("not to be asked")


def test_the_defaults_are_the_tight_choices_and_the_paper_stays_available() -> None:
    assert not EngineParams().prefer_evasion_from_fleet
    assert EngineParams().prefer_evasion
    assert EngineParams().lift_anchor_early
    assert EngineParams().nominal_fallback
    assert EngineParams(lift_anchor_early=False).avoidance.lift_early is False


# ------------------------------------------------------------------------------------ a proven evasion first


def test_a_proven_evasion_is_preferred_to_a_proven_anchor_for_a_crossing_ship() -> None:
    # From the South at 5 m/s, crossing our line at x = 1200 m after 300 s (anchoring is proven safe).
    crossing = (SHIP, 1200.0, -1500.0, 0.0, 5.0)
    eng = engine(prefer_evasion=False)
    eng.ingest_nmea(ais(*crossing, 100.0), 101.0)
    assert (verdict(eng, 100.0).action, verdict(eng, 100.0).proven_safe) == ("anchor", True)
    eng = engine()
    eng.ingest_nmea(ais(*crossing, 100.0), 101.0)
    v = verdict(eng, 100.0)
    assert (v.action, v.proven_safe, v.threats) == ("evade", True, (SHIP,))
    assert eng.boats["b1"].evading_since_t == 100.0


def test_the_evasion_is_preferred_for_prefer_evasion_max_s_only() -> None:
    crossing = (SHIP, 1200.0, -1500.0, 0.0, 5.0)
    eng = engine(prefer_evasion_max_s=60.0)
    eng.ingest_nmea(ais(*crossing, 100.0), 101.0)
    eng.boats["b1"].evading_since_t = 30.0  # evading for 70 s already
    v = verdict(eng, 100.0)
    assert (v.action, v.proven_safe) == ("anchor", True)
    assert eng.boats["b1"].evading_since_t is None


# ------------------------------------------------------------------------ the resumed line, in the model


@pytest.mark.parametrize(("theta0", "wind_mps"), [(0.1, 5.0), (2.2, 5.0), (-2.0, 8.0)])
def test_a_boat_resuming_its_line_from_anchor_stays_in_its_resumed_line_boxes(theta0: float, wind_mps: float) -> None:
    """Closed loop (common.sailboat + the boat node): anchored for 120 s, then a normal verdict; every position
    of the next ten minutes lies in the windows of ``line_traj(from_rest_s=reaction_s + turn_from_rest_s)``
    built from the node's status at the verdict (what the engine proves before lifting an anchor)."""
    from common import sailboat
    from common.boat.node import BoatNode, NodeConfig
    from common.frames import psi_to_wind_from_deg, theta_to_compass_deg
    from common.geodesy import lonlat_from_enu as to_lonlat
    from common.messages import SafetyVerdict, SensorFrame
    from tests.unit.test_boat_node import ORIGIN as NODE_ORIGIN
    from tests.unit.test_boat_node import mission as node_mission

    legs = [(0.0, 0.0), (2000.0, 0.0), (2000.0, -1500.0)]  # East (a beam reach), then South (a run)
    node = BoatNode(NodeConfig(boat_id="b1"), node_mission(legs))
    node.on_verdict(
        SafetyVerdict(boat_id="b1", t=0.0, horizon_s=600.0, proven_safe=True, action="anchor", anchor_until=600.0,
                      evade_course_deg=None, threats=(), valid_until=600.0),
        now_s=0.0,
    )  # fmt: skip
    psi = -math.pi / 2  # wind from the North
    state = np.zeros((1, 5))
    state[0, sailboat.THETA] = theta0
    side = None
    dt = 0.25
    t_verdict = 120.0
    track: list[tuple[float, float, float]] = []
    status_at_verdict = None
    for k in range(round((t_verdict + 600.0) / dt) + 1):
        t = k * dt
        lon, lat = (math.degrees(float(x)) for x in to_lonlat(NODE_ORIGIN, state[0, :2]))
        f = SensorFrame(
            boat_id="b1", t=t, lat_deg=lat, lon_deg=lon, heading_deg=theta_to_compass_deg(float(state[0, 2])),
            wind_from_deg=psi_to_wind_from_deg(psi), wind_speed_mps=wind_mps,
            sog_mps=min(60.0, abs(float(state[0, sailboat.V]))), cog_deg=theta_to_compass_deg(float(state[0, 2])),
        )  # fmt: skip
        if t == t_verdict:
            node.on_verdict(
                SafetyVerdict(boat_id="b1", t=t, horizon_s=600.0, proven_safe=True, action="normal",
                              anchor_until=None, evade_course_deg=None, threats=(), valid_until=t + 600.0),
                now_s=t,
            )  # fmt: skip
        reaction = node.on_sensors(f, now_s=t)
        if t == t_verdict - dt:
            status_at_verdict = node.current_status()
        if t >= t_verdict:
            track.append((t - t_verdict, lat, lon))
        cmd = reaction.command
        assert cmd is not None
        side = sailboat.boom_side(state, wind_mps, psi, side)
        state = sailboat.step(state, np.array([cmd.rudder_rad]), np.array([cmd.sail_max_rad]), wind_mps, psi, dt,
                              boom_side=side)  # fmt: skip
    assert status_at_verdict is not None
    assert status_at_verdict.mode == "anchor"
    eng = TrafficEngine(EngineParams(heard_s=0.0))
    assert eng.on_status(status_at_verdict) == ""
    eng.on_mission(node_mission(legs))
    eng.on_wind("b1", status_at_verdict.t, 0.0, wind_mps)
    boat = eng.boats["b1"]
    frame = eng.frame_for([boat])
    g = eng.geometry(boat, frame, t_verdict)
    grid = time_grid(eng.params)
    p = eng.params
    wa, wb = line_traj(boat, frame, g, p, grid, from_rest_s=p.reaction_s + p.turn_from_rest_s).windows(grid)
    moved = 0.0
    for tau, lat, lon in track:
        m = frame.project_deg(lat, lon)
        held = False
        for w, (g0, g1) in enumerate(grid):
            if g0 <= tau <= g1:
                lo = wb[w, :, 0] + np.minimum(wa[w, :, 0] * (tau - g0), wa[w, :, 1] * (tau - g0))
                hi = wb[w, :, 1] + np.maximum(wa[w, :, 0] * (tau - g0), wa[w, :, 1] * (tau - g0))
                held |= bool(np.all(lo <= m) and np.all(m <= hi))
        assert held, (tau, m)
        moved = max(moved, float(np.hypot(*(m - g.xy))))
    assert moved > 1000.0  # it did resume its line (not a boat that stayed put)
