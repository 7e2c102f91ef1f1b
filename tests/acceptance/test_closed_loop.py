"""Closed-loop sailing of LineFollower in the model.

The boats are the model engineer's (common.sailboat via common.simulation.FleetSimulation, wind and sensors
from common.environment); every boat has its own LineFollower fed with its noisy readings, and is measured on
its true state. The wind blows from the North (psi = -pi/2); a line's direction is given by ``delta``, its
angle counter-clockwise from the upwind direction (0 = dead upwind, 180 = dead downwind).

Criteria (LineFollower defaults, 2 km lines, every 15 degrees, 5 and 3 m/s, with and without noise):
every boat reaches the end; after convergence |e| < r on lines outside the no-go zone (|delta| > zeta);
on upwind lines (|delta| <= zeta) |e| < 2r, progress toward b over every 2-minute window > 0, and tacks per
km of line < 1.25 x 1000 tan(zeta) / r (the ideal zig-zag between +-r/2 at zeta from the line: r/tan(zeta)
of progress per tack). Tacks are counted from the physics: the bow crosses the true wind.

Speed: the model is integrated with RK4 steps of 0.125 s (the model's default bound is 0.05 s; 0.125 s keeps
h * lambda < 1.2 at any speed these runs reach, inside RK4's stability interval), controllers run at 4 Hz.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field

import numpy as np
import pytest
from numpy.typing import NDArray

from common.controller import ControllerParams
from common.environment import SensorNoise, WindModel
from common.follower import FollowerOptions, LineFollower
from common.sailboat import THETA, BoatParams, X, Y
from common.simulation import FleetSimulation
from common.voyage import BoatMission, run_voyage

pytestmark = pytest.mark.acceptance

PSI = -math.pi / 2  # the wind blows toward the South
UPWIND = PSI + math.pi
PARAMS = ControllerParams()
R, ZETA = PARAMS.r, PARAMS.zeta
TACKS_PER_KM_LIMIT = 1.25 * 1000.0 * math.tan(ZETA) / R  # 43.3
DEFAULT = FollowerOptions()
PAPER = FollowerOptions.paper()
DT_S = 0.25
RK4_STEP_S = 0.125
SETTLE_S = 30.0
WINDOW_S = 120.0
DIRECTIONS = tuple(range(0, 360, 15))

NOISY_WIND = {
    "gust_sigma_mps": 0.5,
    "gust_tau_s": 30.0,
    "direction_sigma_deg": 5.0,
    "direction_tau_s": 600.0,
    # per-boat processes: every boat of a sweep sails its own realisation of the wind
    "local_sigma_mps": 0.3,
    "local_direction_sigma_deg": 3.0,
}
NOISY_SENSORS = SensorNoise(gps_sigma_m=2.0, gps_tau_s=60.0, compass_sigma_deg=2.0, vane_sigma_deg=5.0)


def _only(**on: bool) -> FollowerOptions:
    return dataclasses.replace(PAPER, **on)


@dataclass(frozen=True)
class Case:
    """One boat: a 2 km line at ``delta_deg`` from the upwind direction (or explicit waypoints) and a start."""

    name: str
    delta_deg: float = 0.0
    options: FollowerOptions = DEFAULT
    params: ControllerParams = PARAMS
    offset_m: float = 0.0  # start to the left (> 0) or right of the line's start
    heading_deg: float = 0.0  # start heading, relative to the line's direction
    speed_mps: float = 1.0
    length_m: float = 2000.0

    @property
    def phi(self) -> float:
        return UPWIND + math.radians(self.delta_deg)

    @property
    def upwind(self) -> bool:
        return math.cos(math.radians(self.delta_deg)) >= math.cos(ZETA) - 1e-12

    def waypoints(self) -> list[tuple[float, float]]:
        return [(0.0, 0.0), (self.length_m * math.cos(self.phi), self.length_m * math.sin(self.phi))]

    def start(self) -> tuple[float, float, float, float, float]:
        left = (-math.sin(self.phi), math.cos(self.phi))
        return (
            self.offset_m * left[0],
            self.offset_m * left[1],
            self.phi + math.radians(self.heading_deg),
            self.speed_mps,
            0.0,
        )


@dataclass
class Outcome:
    """What one boat did, on its true state, every control step until it was done."""

    case: Case
    done_s: float = math.nan
    t_s: list[float] = field(default_factory=list)
    e_m: list[float] = field(default_factory=list)
    remaining_m: list[float] = field(default_factory=list)
    z_m: list[float] = field(default_factory=list)
    tacks: int = 0

    @property
    def done(self) -> bool:
        return not math.isnan(self.done_s)

    def converged_index(self) -> int:
        """First sample SETTLE_S after the boat first came within r/2 of the line (len(e) if it never did)."""
        e = np.abs(np.array(self.e_m))
        t = np.array(self.t_s)
        inside = np.flatnonzero(e < R / 2)
        if inside.size == 0:
            return len(e)
        return int(np.searchsorted(t, t[inside[0]] + SETTLE_S))

    def after_convergence(self) -> NDArray[np.float64]:
        """|e| after convergence (inf if the boat never converged)."""
        e = np.abs(np.array(self.e_m))[self.converged_index() :]
        return e if e.size else np.array([np.inf])

    def worst_progress_m(self) -> float:
        """Smallest progress toward b over any WINDOW_S window after convergence."""
        rem = np.array(self.remaining_m)[self.converged_index() :]
        k = int(WINDOW_S / DT_S)
        if rem.size == 0:
            return -math.inf
        if rem.size <= k:
            return float(rem[0] - rem[-1])
        return float(np.min(rem[:-k] - rem[k:]))

    def tacks_per_km(self) -> float:
        return self.tacks / (self.case.length_m / 1000.0)

    def summary(self) -> str:
        e = self.after_convergence()
        return (
            f"{self.case.name}: done={self.done} t={self.done_s:.0f}s max|e|={e.max():.1f}m "
            f"tacks/km={self.tacks_per_km():.1f} worst {WINDOW_S:.0f}s progress={self.worst_progress_m():.0f}m"
        )


def sail(cases: list[Case], *, wind_mps: float, noisy: bool, seed: int, t_max_s: float) -> list[Outcome]:
    """Sail every case at once in one FleetSimulation until all are done or t_max_s."""
    n = len(cases)
    rng = np.random.default_rng(seed)
    wind = WindModel(mean_speed_mps=wind_mps, psi_rad=PSI, **(NOISY_WIND if noisy else {}))
    sim = FleetSimulation(
        n,
        BoatParams(),
        wind,
        NOISY_SENSORS if noisy else SensorNoise(),
        rng,
        state=np.array([c.start() for c in cases]),
        max_step_s=RK4_STEP_S,
    )
    followers = [LineFollower(c.waypoints(), params=c.params, options=c.options) for c in cases]
    points = [np.array(c.waypoints()) for c in cases]
    out = [Outcome(c) for c in cases]
    rudder, sail_max = np.zeros(n), np.zeros(n)
    active = np.ones(n, dtype=bool)
    side = np.zeros(n)
    # The current leg of every boat (start a, unit vector u, end b), to measure the true e and remaining.
    a = np.array([p[0] for p in points])
    b = np.array([p[1] for p in points])
    u = (b - a) / np.hypot(*(b - a).T)[:, None]
    leg = np.zeros(n, dtype=np.int64)
    rows: list[tuple[float, NDArray[np.bool_], NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]] = []
    for k in range(int(t_max_s / DT_S) + 1):
        t = k * DT_S
        truth = sim.state
        _, psi_true = sim.true_wind()
        rel = psi_true - truth[:, THETA]
        new_side = np.sign(np.sin(rel))
        tacked = active & (new_side != 0) & (side != 0) & (new_side != side) & (np.cos(rel) < 0)
        side = np.where(new_side != 0, new_side, side)
        x, y = truth[:, X], truth[:, Y]
        e = u[:, 0] * (y - a[:, 1]) - u[:, 1] * (x - a[:, 0])
        remaining = (b[:, 0] - x) * u[:, 0] + (b[:, 1] - y) * u[:, 1]
        readings = sim.readings()
        xs, ys = readings.x_m.tolist(), readings.y_m.tolist()
        thetas, psis = readings.theta_rad.tolist(), readings.psi_rad.tolist()
        z = np.zeros(n)
        was_active = active.copy()
        for i in np.flatnonzero(active).tolist():
            f = followers[i]
            s = f.update(t_s=t, m=(xs[i], ys[i]), theta_rad=thetas[i], psi_rad=psis[i])
            z[i] = f.state.z_m
            out[i].tacks += int(tacked[i])
            rudder[i], sail_max[i] = s.rudder_rad, s.sail_max_rad
            if s.done:
                out[i].done_s = t
                active[i] = False
                rudder[i], sail_max[i] = 0.0, 0.0
            elif s.leg_index != leg[i]:
                leg[i] = s.leg_index
                a[i], b[i] = points[i][leg[i]], points[i][leg[i] + 1]
                u[i] = (b[i] - a[i]) / np.hypot(*(b[i] - a[i]))
        rows.append((t, was_active, e, remaining, z))
        if not active.any():
            break
        sim.step(DT_S, rudder, sail_max)
    t_all = np.array([r[0] for r in rows])
    mask = np.array([r[1] for r in rows])
    for name, col in (("e_m", 2), ("remaining_m", 3), ("z_m", 4)):
        table = np.array([r[col] for r in rows])
        for i, o in enumerate(out):
            setattr(o, name, table[mask[:, i], i].tolist())
    for i, o in enumerate(out):
        o.t_s = t_all[mask[:, i]].tolist()
    return out


def _check_sweep(outcomes: list[Outcome]) -> list[str]:
    """The issue's criteria; returns the failures (empty when all pass)."""
    bad = []
    for o in outcomes:
        e = o.after_convergence()
        why = []
        if not o.done:
            why.append("did not reach the end")
        if o.case.upwind:
            if e.max() >= 2 * R:
                why.append("|e| >= 2r")
            if o.worst_progress_m() <= 0.0:
                why.append("no progress over a window")
            if o.tacks_per_km() >= TACKS_PER_KM_LIMIT:
                why.append(f"tacks/km >= {TACKS_PER_KM_LIMIT:.1f}")
        elif e.max() >= R:
            why.append("|e| >= r")
        if why:
            bad.append(f"{o.summary()} -- {', '.join(why)}")
    return bad


# ---------------------------------------------------------------------------------------------- the sweeps


@pytest.mark.parametrize("wind_mps", [5.0, 3.0])
def test_sweep_without_noise(wind_mps: float) -> None:
    cases = [Case(f"{d} deg", d) for d in DIRECTIONS]
    outcomes = sail(cases, wind_mps=wind_mps, noisy=False, seed=0, t_max_s=2600.0)
    assert _check_sweep(outcomes) == []
    # The criteria are not vacuous: upwind lines are beaten with tacks, reaches are not.
    by = {o.case.delta_deg: o for o in outcomes}
    assert by[0].tacks_per_km() > 20
    assert by[90].tacks == 0
    assert max(abs(x) for x in by[90].e_m[200:]) > 2.0  # the drift's bias without the integrator


@pytest.mark.parametrize("wind_mps", [5.0, 3.0])
def test_sweep_with_noise(wind_mps: float) -> None:
    """Three realisations per direction (sensor noise, gusts, wind shifts, each boat its own)."""
    seeds = (1, 2, 3)
    cases = [Case(f"{d} deg #{s}", d) for s in seeds for d in DIRECTIONS]
    outcomes = sail(cases, wind_mps=wind_mps, noisy=True, seed=int(wind_mps * 10), t_max_s=2800.0)
    assert _check_sweep(outcomes) == []


# ------------------------------------------------------------------------------------------ special starts


def test_starts_off_the_line_and_the_wrong_way() -> None:
    """500 m off the line (either side) and pointing the wrong way (opposite to the line, 1 m/s on)."""
    off = [Case(f"{d} deg, {s:+.0f} m", d, offset_m=s) for d in range(0, 360, 45) for s in (500.0, -500.0)]
    wrong = [Case(f"{d} deg, wrong way", d, heading_deg=180.0) for d in range(0, 360, 30)]
    outcomes = sail(off + wrong, wind_mps=5.0, noisy=False, seed=0, t_max_s=2200.0)
    assert _check_sweep(outcomes) == []
    for o in outcomes[: len(off)]:
        assert abs(o.e_m[0]) == pytest.approx(500.0)


def test_three_leg_mission_switches_legs() -> None:
    """A triangle (upwind, reach, run home) through run_voyage: every leg done, in order, errors bounded."""
    waypoints = ((0.0, 0.0), (0.0, 800.0), (700.0, 400.0), (0.0, 0.0))
    missions = [
        BoatMission(waypoints=waypoints, name="triangle", start_speed_mps=1.0),
        BoatMission(waypoints=waypoints, name="paper", start_speed_mps=1.0, options=PAPER),
    ]
    result = run_voyage(
        missions,
        rng=np.random.default_rng(5),
        wind=WindModel(mean_speed_mps=5.0, psi_rad=PSI),
        noise=NOISY_SENSORS,
        duration_s=1500.0,
        control_period_s=0.5,
        trace_period_s=1.0,
    )
    for m in result.metrics:
        assert m.reached_end, m
        assert m.legs_done == 3
        assert m.max_abs_e_m < 2 * R, m
    legs = result.trace.leg[:, 0]
    assert list(np.unique(legs)) == [0, 1, 2, 3]
    assert np.all(np.diff(legs) >= 0)  # legs in order, never back


# --------------------------------------------------------------------------------------------- integrator


def test_integrator_removes_the_drift_bias_and_resets() -> None:
    """Beam reach (the drift pushes the boat 9.6 m off the line in steady state): the integrator of the paper's
    Remark brings it to the line, z converging to that bias; z stays 0 while |e| > r (a start 500 m off), is
    reset on a leg switch, and stays 0 on an upwind (close-hauled) leg."""
    alpha = ControllerParams(integrator_gain=0.005)
    beam = [
        Case("beam, no integrator", 90.0, length_m=4000.0),
        Case("beam, integrator", 90.0, params=alpha, length_m=4000.0),
    ]
    far = Case("500 m off, integrator", 90.0, params=alpha, offset_m=500.0, length_m=3000.0)
    upwind = Case("upwind, integrator", 15.0, params=alpha, length_m=600.0)
    outcomes = sail([*beam, far, upwind], wind_mps=5.0, noisy=False, seed=0, t_max_s=1300.0)
    without, with_i, o_far, o_up = outcomes
    assert without.done
    assert with_i.done
    tail = slice(len(without.e_m) * 2 // 3, None)
    bias = float(np.mean(np.abs(without.e_m[tail])))
    assert 5.0 < bias < 20.0
    assert float(np.mean(np.abs(with_i.e_m[tail]))) < 0.1 * bias
    # z converges to the bias (the last sample is the update that finished the leg, where z is reset)
    assert with_i.z_m[-2] == pytest.approx(math.copysign(bias, without.e_m[-2]), rel=0.2)
    # reset while far from the line
    e_far, z_far = np.array(o_far.e_m), np.array(o_far.z_m)
    assert np.all(z_far[np.abs(e_far) > R] == 0.0)
    assert np.any(z_far != 0.0)
    # close hauled all the way up an upwind line: z forced to 0
    assert o_up.done
    assert np.all(np.array(o_up.z_m) == 0.0)
    # leg switch: a follower whose integrator is charged starts the next leg with z = 0
    f = LineFollower([(0.0, 0.0), (100.0, 0.0), (100.0, 100.0)], params=alpha)
    f.update(t_s=0.0, m=(10.0, 10.0), theta_rad=0.0, psi_rad=0.0)
    f.update(t_s=5.0, m=(20.0, 10.0), theta_rad=0.0, psi_rad=0.0)
    assert f.state.z_m > 0.0
    assert f.update(t_s=6.0, m=(101.0, 10.0), theta_rad=0.0, psi_rad=0.0).leg_switched
    assert f.state.z_m == 0.0


# ------------------------------------------------------------------------------- improvements on and off


def test_improvements_each_needed() -> None:
    """Noise-free, 5 m/s, each case with the paper's controller (every option off) and with one option on.

    - a line 62 degrees from the wind's origin, just outside the no-go zone: the paper's controller stalls
      (tacking between its nominal course and a close-hauled course 122 degrees off the line, losing all its
      speed at every tack); nearest_tack prevents it, escape_irons gets out of it;
    - a boat lying still with its bow 15 degrees off the wind: the paper's controller never moves it (slack
      cardioid sheet, no steerage way); escape_irons sheets in and bears away;
    - dead upwind: the paper's band r/2 tacks 40 times per km here (the drift steepens the track); the wider
      band fewer.
    """
    cases = [
        Case("62, paper", 62.0, PAPER),
        Case("62, nearest_tack", 62.0, _only(nearest_tack=True)),
        Case("62, escape_irons", 62.0, _only(escape_irons=True)),
        Case("62, defaults", 62.0),
        Case("15 still, paper", 15.0, PAPER, speed_mps=0.0),
        Case("15 still, escape_irons", 15.0, _only(escape_irons=True), speed_mps=0.0),
        Case("15 still, defaults", 15.0, speed_mps=0.0),
        Case("0, paper", 0.0, PAPER),
        Case("0, wide_tack_band", 0.0, _only(wide_tack_band=True)),
    ]
    o = {x.case.name: x for x in sail(cases, wind_mps=5.0, noisy=False, seed=0, t_max_s=1500.0)}
    summary = "\n".join(x.summary() for x in o.values())
    # the stall: the paper's boat never gets there, and over the whole run it does not even get closer
    assert not o["62, paper"].done, summary
    assert o["62, paper"].remaining_m[0] - o["62, paper"].remaining_m[-1] < 0.3 * 2000.0, summary
    assert o["62, paper"].tacks > 100, summary
    for name in ("62, nearest_tack", "62, escape_irons", "62, defaults"):
        assert o[name].done, summary
    assert o["62, nearest_tack"].done_s < 400.0, summary
    assert o["62, nearest_tack"].tacks <= 4, summary
    # lying still in irons
    assert not o["15 still, paper"].done, summary
    assert o["15 still, paper"].remaining_m[-1] >= 2000.0, summary  # drifted backward, never moved forward
    assert o["15 still, escape_irons"].done, summary
    assert o["15 still, defaults"].done, summary
    # tacks dead upwind
    assert o["0, wide_tack_band"].tacks_per_km() < 0.9 * o["0, paper"].tacks_per_km(), summary
    assert o["0, wide_tack_band"].done_s < o["0, paper"].done_s, summary


def test_tack_guard_needed_with_noise_on_the_edge_of_the_no_go_zone() -> None:
    """With noise, a line exactly zeta from the wind (60 degrees): the paper's course flips from one side of the
    wind to the other on successive updates and the boat never arrives; the tack guard (alone) fixes it."""
    cases = [Case(f"{d}, paper #{k}", d, PAPER) for k in range(2) for d in (60.0, 300.0)]
    cases += [Case(f"{d}, tack_guard #{k}", d, _only(tack_guard=True)) for k in range(2) for d in (60.0, 300.0)]
    outcomes = sail(cases, wind_mps=5.0, noisy=True, seed=7, t_max_s=1200.0)
    summary = "\n".join(x.summary() for x in outcomes)
    paper, guarded = outcomes[:4], outcomes[4:]
    assert sum(not o.done for o in paper) >= 3, summary
    assert max(o.worst_progress_m() for o in paper) < 0.0, summary  # every one of them loses ground at times
    assert all(o.done for o in guarded), summary
    assert max(o.done_s for o in guarded) < 600.0, summary
    assert max(o.tacks_per_km() for o in guarded) < 10, summary
