"""The resumed line's box (``resume_tight``, docs/decisions.md §1.4) against the boat itself: the simulator's
model (:mod:`common.sailboat`, sensor noise included) and the boat node (:class:`common.boat.node.BoatNode`:
the paper's line-following controller, the virtual anchor, the evade course), from random starts, in lock
step as the fleet harness runs them; and the arithmetic of the bounds against exact Fraction arithmetic."""

from __future__ import annotations

import dataclasses
import itertools
import math
from fractions import Fraction

import numpy as np
import pytest

from common.messages import ActuatorCommand, BoatStatus, SafetyVerdict, SensorFrame, SimTruth, decode
from common.scenario import parse_scenario
from common.simcore import CoreOptions, SimCore
from common.traffic import EngineParams, TrafficEngine
from common.traffic.reach import Geometry, approach_rates, line_traj, line_trajs, resume_caps, strip_box, time_grid
from tests.top_speed import verdict_nodes

REGION_M = 6000.0
LINE_M = 3000.0


def _holds(a: np.ndarray, b: np.ndarray, grid: tuple[tuple[float, float], ...], tau: float, xy: np.ndarray) -> bool:
    """Whether some window's box at ``tau`` (seconds after the cycle) holds ``xy`` (exact window ends count for
    both windows, as the proofs cover closed windows)."""
    for w, (g0, g1) in enumerate(grid):
        if g0 <= tau <= g1:
            s = tau - g0
            lo = b[w, :, 0] + np.minimum(a[w, :, 0] * s, a[w, :, 1] * s)
            hi = b[w, :, 1] + np.maximum(a[w, :, 0] * s, a[w, :, 1] * s)
            if bool(np.all(lo <= xy) and np.all(xy <= hi)):
                return True
    return False


def _scenario(
    rng: np.random.Generator, wind_from_deg: float, wind_mps: float, n: int
) -> tuple[str, list[str], dict[str, tuple[float, float, float]]]:
    """n boats, each in its own region: a line of random direction, the boat started up to 250 m off it on
    either side, on a random heading at a random speed. Also, per boat, its line's start (east, north) and
    compass course (degrees)."""
    out = [
        'name = "resume"',
        "origin = { lat_deg = 48.25, lon_deg = -4.95 }",
        "duration_s = 2000.0",
        "sensor_rate_hz = 2.0",
        "seed = 5",
        "",
        "[wind]",
        f"from_deg = {wind_from_deg}",
        f"speed_mps = {wind_mps}",
        "gust_sigma_mps = 0.1",
        "gust_tau_s = 30.0",
        "direction_sigma_deg = 1.0",
        "direction_tau_s = 600.0",
        "",
        "[noise]",
        "gps_sigma_m = 1.0",
        "compass_sigma_deg = 1.0",
        "vane_sigma_deg = 2.0",
    ]
    ids = []
    lines = {}
    for i in range(n):
        course = math.radians(float(rng.uniform(0.0, 360.0)))  # compass: East = sin, North = cos
        ux, uy = math.sin(course), math.cos(course)
        ax, ay = i * REGION_M, 0.0
        along = float(rng.uniform(0.0, 300.0))
        side = float(rng.uniform(-250.0, 250.0))
        px, py = ax + along * ux - side * uy, ay + along * uy + side * ux
        boat_id = f"r{i}"
        ids.append(boat_id)
        lines[boat_id] = (ax, ay, math.degrees(course))
        out += [
            "",
            "[[boats]]",
            f'id = "{boat_id}"',
            f"mmsi = {227960000 + i}",
            f"start = {{ at = {{ east_m = {px:.1f}, north_m = {py:.1f} }}, "
            f"heading_deg = {float(rng.uniform(0.0, 360.0)):.1f}, speed_mps = {float(rng.uniform(0.0, 3.0)):.2f} }}",
            f"waypoints = [{{ east_m = {ax:.1f}, north_m = {ay:.1f} }}, "
            f"{{ east_m = {ax + LINE_M * ux:.1f}, north_m = {ay + LINE_M * uy:.1f} }}]",
            "corridor_m = 50.0",
        ]
    return "\n".join(out) + "\n", ids, lines


def _verdict(boat_id: str, t: float, action: str, course_deg: float | None = None) -> SafetyVerdict:
    return SafetyVerdict(
        boat_id=boat_id,
        t=t,
        horizon_s=600.0,
        proven_safe=True,
        action=action,
        anchor_until=None,
        evade_course_deg=course_deg,
        threats=(),
        valid_until=t + 150.0,
    )


def _run(
    seed: int, wind_from_deg: float, wind_mps: float, n: int, t0: float, p: EngineParams | None = None
) -> tuple[int, int, float, float]:
    """One simulation: every boat anchored (the stale-verdict policy) or sent on an evade course at t = 1 s
    (straight away from its line, the worst case for the reach across it, or a random one), then at ``t0``
    boxed as resuming its line from rest (the engine's boxes of its latest status) and told to follow its line
    again within ``reaction_s`` (a new line verdict every period, as the engine sends them). Every second of
    the horizon, every boat's true position must lie in its box. Returns (samples checked, boats, the largest
    lateral narrowing of the box of the window from 120 s in metres, and the smallest ratio of a boat's
    speed toward its line to the bound's rate while it is beyond a threshold E after the turn; inf if none)."""
    rng = np.random.default_rng(seed)
    text, ids, lines = _scenario(rng, wind_from_deg, wind_mps, n)
    scenario = parse_scenario(text, source="resume")
    core = SimCore(scenario, seed=seed, options=CoreOptions(speed=1.0))
    nodes = verdict_nodes(scenario, ids)
    p = p or EngineParams(heard_s=0.0)
    eng = TrafficEngine(p)
    # The line verdict as late as reaction_s allows for every third boat, at random for the others.
    delay = {b: p.reaction_s if i % 3 == 0 else float(rng.uniform(0.0, p.reaction_s)) for i, b in enumerate(ids)}
    evading = {b: i % 2 == 0 for i, b in enumerate(ids)}
    statuses: dict[str, BoatStatus] = {}
    frames: dict[str, SensorFrame] = {}
    boxes: dict[str, tuple[np.ndarray, np.ndarray]] = {}
    grid = time_grid(p)
    frame = None
    told: dict[str, float] = {}
    courses: dict[str, float] = {}
    checked = 0
    narrowed = 0.0
    tracks: dict[str, list[tuple[float, np.ndarray]]] = {b: [] for b in ids}
    geo_of: dict[str, Geometry] = {}
    while core.t_s < t0 + p.horizon_s:
        out = core.tick(wall_s=core.t_s)
        t = out.t_s
        for boat_id, payload in out.sensors:
            f = frames[boat_id] = decode(SensorFrame, payload)
            node = nodes[boat_id]
            for r in (node.on_sensors(f, t), node.tick(t)):
                if r.command is not None:
                    command: ActuatorCommand = r.command
                    core.on_command(boat_id, command.__pydantic_serializer__.to_json(command), wall_s=t)
                if r.status is not None:
                    statuses[boat_id] = r.status
        if t >= 1.0 and not told:
            for i, b in enumerate(ids):
                if evading[b]:
                    # Straight away from the line on the side the boat is on (every other evading boat).
                    st0 = nodes[b].current_status()
                    assert st0 is not None
                    away = lines[b][2] + (-90.0 if st0.cross_track_m >= 0 else 90.0)
                    courses[b] = away % 360.0 if i % 4 == 0 else float(rng.uniform(0.0, 360.0))
                    nodes[b].on_verdict(_verdict(b, t, "evade", courses[b]), t)
                told[b] = t
        if told and t < t0:
            for b in ids:  # the evasions go on until the line verdict (the engine repeats them every period)
                if evading[b] and t - told[b] >= 60.0:
                    nodes[b].on_verdict(_verdict(b, t, "evade", courses[b]), t)
                    told[b] = t
        if frame is None and t >= t0:
            for b in ids:
                assert statuses[b].mode in ("anchor", "evade"), statuses[b].mode
                eng.on_status(statuses[b])
                mission = nodes[b].mission
                assert mission is not None
                eng.on_mission(mission)
                f = frames[b]
                eng.on_wind(b, f.t, f.wind_from_deg, f.wind_speed_mps)
            fleet = [eng.boats[b] for b in ids]
            assert all(boat.mission is not None for boat in fleet)
            frame = eng.frame_for(fleet)
            geos = [eng.geometry(boat, frame, t0) for boat in fleet]
            rest = p.reaction_s + p.turn_from_rest_s
            batch = line_trajs(fleet, frame, geos, p, grid, [rest] * len(fleet))
            loose = dataclasses.replace(p, resume_tight=False)
            w120 = next(n for n, (g0, _) in enumerate(grid) if g0 == 120.0)
            for boat, g, tr in zip(fleet, geos, batch, strict=True):
                geo_of[boat.boat_id] = g
                one = line_traj(boat, frame, g, p, grid, from_rest_s=rest)
                boxes[boat.boat_id] = one.windows(grid)
                # The batched boxes are the same floats (line_trajs: tests/unit/test_line_batch.py).
                assert all(np.array_equal(x, y) for x, y in zip(tr.windows(grid), boxes[boat.boat_id], strict=True))
                wide = line_traj(boat, frame, g, loose, grid, from_rest_s=rest).windows(grid)
                width = boxes[boat.boat_id][1][w120, :, 1] - boxes[boat.boat_id][1][w120, :, 0]
                assert np.all(width <= wide[1][w120, :, 1] - wide[1][w120, :, 0] + 1e-9)
                narrowed = max(narrowed, float((wide[1][w120, :, 1] - wide[1][w120, :, 0] - width).max()))
            told = {b: t0 + delay[b] for b in ids}
        if frame is not None:
            for b in ids:
                if t >= told[b]:  # the line verdict, delivered within reaction_s, then every period
                    nodes[b].on_verdict(_verdict(b, t, "normal"), t)
                    told[b] += p.period_s
            if out.truth is not None:
                truth = decode(SimTruth, out.truth)
                tau = truth.t - t0
                for tb in truth.boats:
                    xy = np.asarray(frame.project_deg(tb.lat_deg, tb.lon_deg), dtype=np.float64).reshape(2)
                    a, bx = boxes[tb.boat_id]
                    assert _holds(a, bx, grid, tau, xy), (seed, tb.boat_id, tau, xy, statuses[tb.boat_id])
                    tracks[tb.boat_id].append((tau, xy))
                    checked += 1
    assert frame is not None
    ends = {}
    for b in ids:
        mission = nodes[b].mission
        assert mission is not None
        w0, w1 = mission.waypoints[0], mission.waypoints[1]
        ends[b] = tuple(
            np.asarray(frame.project_deg(w.lat_deg, w.lon_deg), dtype=np.float64).reshape(2) for w in (w0, w1)
        )
    return checked, len(ids), narrowed, _approach_margin(p, ends, geo_of, tracks)


def _approach_margin(
    p: EngineParams,
    ends: dict[str, tuple[np.ndarray, ...]],
    geos: dict[str, Geometry],
    tracks: dict[str, list[tuple[float, np.ndarray]]],
) -> float:
    """resume_caps' step 2 checked on the simulated tracks themselves: after the turn from rest (``reaction_s
    + turn_from_rest_s`` and the status' age), while a boat is beyond a threshold E of approach_rates on a
    side with a rate, its offset falls (left) or rises (right) at least that fast over every second. Returns
    the smallest ratio of the speed seen to the rate (>= 1 required)."""
    worst = math.inf
    for b, track in tracks.items():
        g = geos[b]
        pa, pb = ends[b]
        u = (pb - pa) / np.linalg.norm(pb - pa)
        phi = math.atan2(u[1], u[0])
        rates = approach_rates(g, p, phi, 50.0)
        turn_end = p.reaction_s + p.turn_from_rest_s + g.dt_s
        es = [(tau, float(u[0] * (xy[1] - pa[1]) - u[1] * (xy[0] - pa[0]))) for tau, xy in track]
        for (t1, e1), (t2, e2) in itertools.pairwise(es):
            if t1 < turn_end or t2 - t1 > 1.5:
                continue
            speed = (e1 - e2) / (t2 - t1)  # toward the line from the left
            for e_m, left, right in rates:
                if left > 0.0 and e1 >= 1.01 * e_m and e2 >= 1.01 * e_m:
                    worst = min(worst, speed / left)
                if right > 0.0 and e1 <= -1.01 * e_m and e2 <= -1.01 * e_m:
                    worst = min(worst, -speed / right)
    return worst


@pytest.mark.slow
@pytest.mark.parametrize(
    ("seed", "wind_from_deg", "wind_mps", "t0"),
    [(1, 0.0, 2.5, 62.0), (2, 217.0, 6.0, 95.0), (3, 95.0, 11.0, 40.0)],
)
def test_boats_resuming_their_lines_from_rest_stay_in_their_boxes(
    seed: int, wind_from_deg: float, wind_mps: float, t0: float
) -> None:
    """Lines in every direction (some into the wind: the boat tacks), the boats up to 250 m off them on
    either side, at the virtual anchor or on an evade course (some straight away from the line) when the
    cycle boxes them; the boxes (resume_tight, the default) hold every boat for the whole horizon, and they
    are narrower across than the box of before."""
    checked, n, narrowed, _ = _run(seed, wind_from_deg, wind_mps, 10, t0)
    assert checked >= n * 590
    assert narrowed >= 0.0  # never wider than before (asserted per boat in _run)


def test_a_boat_at_rest_on_its_line_is_boxed_narrower_across_it() -> None:
    """stbd_ahead_500m's case (docs/decisions.md §1.4): a boat anchored on its line East, told to resume. The
    window from 120 s is the turn's reach across the line (plus GNSS, the strip's spare), not that plus the
    corridor: about 2 x 40 m narrower North-South, its midpoint where it was; the window [50, 120] s no longer
    carries the turn's reach to its end (North-South within the turn's reach of 60 s and GNSS)."""
    from tests.unit.test_traffic_engine import engine, status

    eng = engine()
    eng.on_status(status(100.0, sog=2.6, mode="anchor"))
    eng.on_wind("b1", 100.0, 0.0, 2.5)
    boat = eng.boats["b1"]
    frame = eng.frame_for([boat])
    g = eng.geometry(boat, frame, 100.0)
    p = eng.params
    grid = time_grid(p)
    rest = p.reaction_s + p.turn_from_rest_s
    _, b = line_traj(boat, frame, g, p, grid, from_rest_s=rest).windows(grid)
    off = dataclasses.replace(p, resume_tight=False)
    _, b0 = line_traj(boat, frame, g, off, grid, from_rest_s=rest).windows(grid)
    w = next(n for n, (g0, _) in enumerate(grid) if g0 == 120.0)
    assert (b0[w, 1, 1] - b0[w, 1, 0]) - (b[w, 1, 1] - b[w, 1, 0]) > 70.0
    assert abs((b0[w, 1, 1] + b0[w, 1, 0]) - (b[w, 1, 1] + b[w, 1, 0])) < 1e-6
    reach = float(g.v_max) * 1.01 * (60.0 + g.dt_s) + 15.0
    w50 = next(n for n, (g0, _) in enumerate(grid) if g0 == 50.0)
    assert b[w50, 1, 1] - g.xy[1] < reach + 10.0


@pytest.mark.slow
@pytest.mark.xfail(strict=True, reason="resume_approach's premise: docs/decisions.md §1.4 (off by default)")
def test_resume_approach_premise_holds_on_the_simulated_tracks() -> None:
    """resume_caps step 2 (``resume_approach``) assumes the boat is on course at the evade speed floor from
    the turn's end (``reaction_s + turn_from_rest_s``). An anchored boat whose turn onto its line passes
    through the wind is stopped by the full rudder and turns in irons: 69 s from the verdict to its course
    (seed 1, r9), so its offset does not fall at the rate. The boxes still hold it there (it does not move
    while it turns), but the premise is not met: hence off by default."""
    _, _, _, margin = _run(1, 0.0, 2.5, 10, 62.0, EngineParams(heard_s=0.0, resume_approach=True))
    assert margin >= 1.0


@pytest.mark.slow
def test_a_close_reach_in_light_wind_stays_in_the_resumed_box() -> None:
    """The top speed (``v_max = boat_speed_per_wind w + boat_speed_abs_mps``, docs/decisions.md §1.6): in 3 m/s
    of wind the model sails a close reach at up to 1.5 times the wind (4.8 m/s); with the bound of 1.2 w + 0.5
    (4.3 m/s) one boat of this start (seed 7, r5) left its box after 121 s. The bound covers it now."""
    _run(7, 260.0, 3.0, 10, 55.0)


# ------------------------------------------------------------------------------------------ the arithmetic


def _geometry(**kw: object) -> Geometry:
    fields: dict[str, object] = {
        "xy": np.array([1234.5, -678.25]),
        "dt_s": 0.75,
        "dt_lo_s": 0.75,
        "k": 1.0007,
        "eps": 3e-4,
        "psi": -math.pi / 2,
        "v_max": 3.6,
        "heading_h": math.radians(10.0),
        "drift_mps": 0.25,
        "sog_mps": 2.6,
        "wind_mps": 2.5,
    }
    fields.update(kw)
    return Geometry(**fields)  # type: ignore[arg-type]


def test_resume_caps_are_sound_bounds_against_fractions() -> None:
    """Every cap is at least the exact value of the bound it rounds (Fraction arithmetic on the same float
    inputs: the offsets, the reach, and each threshold's fall of ``rate (t_k - turn_end)``), and the caps
    only narrow with time."""
    from common.ais.projection import SPHERE_SCALE_HI, SPHERE_SCALE_LO
    from common.traffic.reach import map_speed

    p = EngineParams(resume_approach=True)
    grid = time_grid(p)
    for e0, phi, psi in ((-0.4, 0.0, -math.pi / 2), (180.0, 1.1, 2.0), (-260.0, -2.5, 0.3), (0.0, 0.0, math.pi / 2)):
        g = _geometry(psi=psi)
        turn_end = 60.75
        caps = resume_caps(g, p, grid, phi, e0, 50.0, turn_end)
        assert caps[0][0] == turn_end
        assert [c[0] for c in caps[1:]] == [g0 for g0, _ in grid if g0 > turn_end]
        f = Fraction
        scale_hi = f(g.k) * f(SPHERE_SCALE_HI)
        gps = f(p.gps_accuracy_m) * scale_hi * f(math.sqrt(2.0))
        reach = f(map_speed(g.v_max, g)) * (f(g.dt_s) + f(turn_end)) + gps

        def off(e: float, up: bool, e0: float = e0, scale_hi: Fraction = scale_hi) -> Fraction:
            d = Fraction(e) - Fraction(e0)
            lo = Fraction(SPHERE_SCALE_LO)
            scale = (scale_hi if d >= 0 else lo) if up else (lo if d >= 0 else scale_hi)
            return d * scale

        hi_t = max(off(50.0, True) + gps, reach)
        lo_t = min(off(-50.0, False) - gps, -reach)
        assert f(caps[0][2]) >= hi_t
        assert f(caps[0][1]) <= lo_t
        for (_, lo0, hi0), (_, lo1, hi1) in itertools.pairwise(caps):
            assert lo1 >= lo0
            assert hi1 <= hi0
        # Each later cap against the exact bound of the float rates: the smallest over the thresholds of
        # max(threshold's offset, first cap - rate (t_k - turn_end)) (and the mirror image on the right).
        rates = approach_rates(g, p, phi, 50.0)
        for tk, lo, hi in caps[1:]:
            since = f(tk) - f(turn_end)
            bounds_hi = [f(caps[0][2])] + [
                max(off(e, True), f(caps[0][2]) - f(left) * since) for e, left, _ in rates if left > 0.0
            ]
            bounds_lo = [f(caps[0][1])] + [
                min(off(-e, False), f(caps[0][1]) + f(right) * since) for e, _, right in rates if right > 0.0
            ]
            assert f(hi) >= min(bounds_hi)
            assert f(lo) <= max(bounds_lo)
        # Off (the default): one cap, at the turn's end.
        assert resume_caps(g, EngineParams(), grid, phi, e0, 50.0, turn_end) == caps[:1]


def test_strip_box_holds_every_point_of_the_strip_in_the_box() -> None:
    """strip_box against exact corners: for random boxes, directions and offset ranges, every point ``xy + s u
    + c n`` with ``s`` over the box's along-track extent and ``c`` in the range lies in the strip's box
    (checked at the exact Fraction corners, grown by nothing)."""
    rng = np.random.default_rng(9)
    for _ in range(300):
        xy = rng.uniform(-3e6, 3e6, 2)
        phi = float(rng.uniform(-math.pi, math.pi))
        lo = xy + rng.uniform(-900.0, 0.0, 2)
        box = np.stack([lo, lo + rng.uniform(0.0, 1800.0, 2)], axis=-1)
        c_lo = float(rng.uniform(-400.0, 0.0))
        c_hi = float(rng.uniform(0.0, 400.0))
        out = strip_box(xy, phi, box, c_lo, c_hi)
        f = Fraction
        cu, su = f(math.cos(phi)), f(math.sin(phi))
        x0, y0 = f(float(xy[0])), f(float(xy[1]))
        along = [
            (f(float(bx)) - x0) * cu + (f(float(by)) - y0) * su for bx in box[0] for by in box[1]
        ]  # the extent of the box along u (cos, sin within an ulp of the true ones: covered by the spare)
        for s in (min(along), max(along)):
            for c in (f(c_lo), f(c_hi)):
                px, py = x0 + s * cu - c * su, y0 + s * su + c * cu
                assert f(float(out[0, 0])) <= px <= f(float(out[0, 1]))
                assert f(float(out[1, 0])) <= py <= f(float(out[1, 1]))


def test_the_window_hull_takes_each_piece_only_over_its_own_times() -> None:
    """windows_batch: a piece that ends inside a window adds its hull over its own times only (the pieces
    after it hold the rest); checked against the exact hull of each piece (Fraction) for a turn piece ending
    in a window and a leg piece starting there."""
    from common.traffic.reach import windows_batch

    a_turn = np.array([[-3.7, 3.7], [-3.7, 3.7]])
    b_turn = np.array([[-12.0, 12.0], [-12.0, 12.0]])
    a_leg = np.array([[-0.02, 3.9], [-0.1, 0.02]])
    b_leg = np.array([[-230.0, 230.0], [-200.0, 200.0]])
    end = 60.5
    grid = ((0.0, 35.0), (35.0, 50.0), (50.0, 120.0), (120.0, 240.0))
    a, b = windows_batch([(0.0, end, a_turn, b_turn), (end, 600.0, a_leg, b_leg)], grid)
    f = Fraction
    w = 2
    # Exact: the turn piece over [50, 60.5], the leg piece (0 in its velocity box) from its box at 60.5.
    turn_hi = f(12.0) + f(3.7) * f(end)
    leg_hi_x = f(230.0) + f(3.9) * (f(120.0) - f(end))
    assert f(float(b[0, w, 0, 1])) + f(float(a[0, w, 0, 1])) * 70 >= max(turn_hi, leg_hi_x)
    assert f(float(b[0, w, 1, 1])) + max(f(0), f(float(a[0, w, 1, 1]))) * 70 >= max(turn_hi, f(200.0) + f(0.02) * 60)
    # Not the turn's box carried over the whole window (3.7 m/s for 70 s more: 271 m across).
    assert float(b[0, w, 1, 1]) + max(0.0, float(a[0, w, 1, 1])) * 70.0 < 260.0
