"""The offline closed loop: N boats, each with its own :class:`common.follower.LineFollower`, in the model.

No Zenoh and no clocks: :func:`run_voyage` steps a :class:`common.simulation.FleetSimulation` (the model is
vectorised over the boats; the followers are per-boat Python objects) at the controller period, feeds each
follower its boat's **noisy** readings, and measures each boat on its **true** state.

Metrics (per boat, :class:`VoyageMetrics`), sampled at every control step:

- cross-track error ``e``: the true signed distance to the line of the leg the follower is on.
  **Convergence phase**: on each leg, the approach lasts until the boat first comes within ``r/2`` of that
  leg's line (the hysteresis band of the paper's Step 2), and the ``settle_s`` seconds after that (default
  20 s) are the transient of turning onto the line (at a corner too: a new leg starts at the old end point,
  already within r/2, and the turn is that transient). Those samples are left out of ``rms_e_m``,
  ``max_abs_e_m`` and ``in_corridor_fraction``; ``convergence_s`` is the time at which the first leg's
  approach ended (its first sample within r/2; 0 for a boat that starts on the line).
- ``in_corridor_fraction``: share of the counted samples with ``|e| < r`` (the paper's corridor).
- tacks and gybes: from the physics, not from the controller's intent: the side of the boat the true wind
  comes from changes (sign of sin(ψ - θ)); with the wind forward of the beam (cos(ψ - θ) < 0, the bow passed
  through the wind) it is a tack, otherwise a gybe. ``tacks_per_km`` divides by the distance sailed over
  ground.
- ``vmg_mps``: mean speed made good along the course, ``(s_end - s_start) / time_s``, where s is the
  progress along the polyline: the lengths of the legs before the current one plus the projection of the
  position on the current leg's direction from its start point. On one line this is the speed made good
  toward its end; on a closed course (start = end) it still measures the progress around it.
- ``reached_end`` / ``legs_done`` / ``time_s``: the follower's ``done``; the time at which it said so, or the
  whole duration for a boat that did not finish.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from common.controller import ControllerParams
from common.environment import SensorNoise, WindModel
from common.errors import InvalidArgumentError
from common.follower import FollowerOptions, LineFollower
from common.sailboat import THETA, BoatParams, V, X, Y
from common.simulation import FleetSimulation
from common.validate import check_fields, finite_float, finite_point

__all__ = ["BoatMission", "VoyageMetrics", "VoyageResult", "VoyageTrace", "run_voyage"]

Array = NDArray[np.float64]


@dataclass(frozen=True, kw_only=True)
class BoatMission:
    """One boat of a voyage: its waypoints (the legs it follows), its start and its controller.

    Attributes:
        waypoints: at least two (x_m, y_m) points, local ENU metres.
        name: a label for tables and plots.
        start_xy_m: where the boat starts; default the first waypoint.
        start_theta_rad: its initial heading (radians from East CCW); default the first leg's direction.
        start_speed_mps: its initial speed through the water, >= 0.
        params: the controller's parameters (r is also the corridor of the metrics).
        options: the follower's improvements beyond the paper.

    Raises:
        InvalidArgumentError: naming the field, for fewer than two waypoints or a non-finite value.
    """

    waypoints: tuple[tuple[float, float], ...]
    name: str = ""
    start_xy_m: tuple[float, float] | None = None
    start_theta_rad: float | None = None
    start_speed_mps: float = 0.0
    params: ControllerParams = field(default_factory=ControllerParams)
    options: FollowerOptions = field(default_factory=FollowerOptions)

    def __post_init__(self) -> None:
        points = tuple(finite_point(f"waypoints[{i}]", p) for i, p in enumerate(self.waypoints))
        if len(points) < 2:
            raise InvalidArgumentError("waypoints", f"need at least two points, got {len(points)}")
        object.__setattr__(self, "waypoints", points)
        if self.start_xy_m is not None:
            object.__setattr__(self, "start_xy_m", finite_point("start_xy_m", self.start_xy_m))
        if self.start_theta_rad is not None:
            object.__setattr__(self, "start_theta_rad", finite_float("start_theta_rad", self.start_theta_rad))
        check_fields(self, non_negative=("start_speed_mps",), store=True)

    def initial_state(self) -> tuple[float, float, float, float, float]:
        """(x_m, y_m, theta_rad, v_mps, omega_radps) at the start."""
        x, y = self.start_xy_m if self.start_xy_m is not None else self.waypoints[0]
        (ax, ay), (bx, by) = self.waypoints[0], self.waypoints[1]
        theta = self.start_theta_rad if self.start_theta_rad is not None else math.atan2(by - ay, bx - ax)
        return x, y, theta, float(self.start_speed_mps), 0.0


@dataclass(frozen=True, slots=True)
class VoyageTrace:
    """Samples every ``trace_period_s``: ``t_s`` (T,), and (T, N) arrays per boat.

    x_m, y_m, theta_rad, v_mps: the true state; e_m: the true cross-track error to the current leg (NaN once
    the boat is done); q: the follower's tack variable; leg: the leg index (= number of legs once done).
    """

    t_s: Array
    x_m: Array
    y_m: Array
    theta_rad: Array
    v_mps: Array
    e_m: Array
    q: NDArray[np.int64]
    leg: NDArray[np.int64]


@dataclass(frozen=True, slots=True)
class VoyageMetrics:
    """How one boat sailed (module docstring defines each number). Lengths in metres, times in seconds."""

    name: str
    rms_e_m: float
    max_abs_e_m: float
    in_corridor_fraction: float
    convergence_s: float
    tacks: int
    gybes: int
    tacks_per_km: float
    distance_sailed_m: float
    vmg_mps: float
    mean_speed_mps: float
    reached_end: bool
    legs_done: int
    legs_total: int
    time_s: float


@dataclass(frozen=True, slots=True)
class VoyageResult:
    """The missions sailed, their trace and their metrics (one per boat, in the missions' order)."""

    missions: tuple[BoatMission, ...]
    trace: VoyageTrace
    metrics: tuple[VoyageMetrics, ...]
    duration_s: float


class _Legs:
    """Per-boat geometry of the legs as arrays: the current leg's start, unit direction and the last point."""

    def __init__(self, missions: Sequence[BoatMission]) -> None:
        n = len(missions)
        self.count = np.array([len(m.waypoints) - 1 for m in missions])
        longest = int(self.count.max())
        self.a = np.zeros((n, longest, 2))
        self.u = np.zeros((n, longest, 2))
        for i, m in enumerate(missions):
            pts = np.array(m.waypoints, dtype=np.float64)
            d = np.diff(pts, axis=0)
            length = np.hypot(d[:, 0], d[:, 1])
            if np.any(length == 0.0):
                raise InvalidArgumentError(f"missions[{i}].waypoints", "two consecutive waypoints coincide")
            self.a[i, : len(d)] = pts[:-1]
            self.u[i, : len(d)] = d / length[:, None]
        # Course length before each leg, for the progress along the polyline.
        self.before = np.zeros((n, longest))
        for i, m in enumerate(missions):
            d = np.diff(np.array(m.waypoints, dtype=np.float64), axis=0)
            self.before[i, : len(d)] = np.concatenate([[0.0], np.cumsum(np.hypot(d[:, 0], d[:, 1]))[:-1]])

    def progress(self, x: Array, y: Array, leg: NDArray[np.int64]) -> Array:
        """Progress along each boat's polyline at its current leg: course length before it + (m - a) · u."""
        rows = np.arange(x.shape[0])
        k = np.minimum(leg, self.count - 1)
        a, u = self.a[rows, k], self.u[rows, k]
        s: Array = self.before[rows, k] + u[:, 0] * (x - a[:, 0]) + u[:, 1] * (y - a[:, 1])
        return s

    def cross_track(self, x: Array, y: Array, leg: NDArray[np.int64]) -> Array:
        """True e = det(u, m - a) of each boat to its current leg (the paper's Step 1)."""
        rows = np.arange(x.shape[0])
        k = np.minimum(leg, self.count - 1)
        a, u = self.a[rows, k], self.u[rows, k]
        e: Array = u[:, 0] * (y - a[:, 1]) - u[:, 1] * (x - a[:, 0])
        return e


def run_voyage(
    missions: Sequence[BoatMission],
    *,
    rng: np.random.Generator,
    wind: WindModel | None = None,
    noise: SensorNoise | None = None,
    boat_params: BoatParams | Sequence[BoatParams] | None = None,
    duration_s: float = 3600.0,
    control_period_s: float = 0.1,
    trace_period_s: float = 1.0,
    progress: Callable[[str], None] | None = None,
    progress_period_s: float = 300.0,
    settle_s: float = 20.0,
) -> VoyageResult:
    """Sail every mission at once in the model; stop when all are done or after ``duration_s`` seconds.

    Args:
        missions: one :class:`BoatMission` per boat (at least one).
        rng: the only source of randomness (wind, sensors).
        wind: the wind (default: 5 m/s blowing toward East, steady).
        noise: sensor errors (default: none).
        boat_params: the model's coefficients, one for all or one per boat (default :class:`BoatParams`).
        duration_s: longest simulated time, seconds (> 0).
        control_period_s: the controllers' period, seconds (> 0): read sensors, update, hold the command.
        trace_period_s: sampling period of the trace, seconds (>= control_period_s is sensible).
        progress: called with a one-line message every ``progress_period_s`` of simulated time.
        progress_period_s: seconds of simulated time between progress messages.
        settle_s: seconds after a leg's approach that the error statistics also leave out (>= 0).

    Raises:
        InvalidArgumentError: naming the argument, for an empty mission list or a bad number.
    """
    if len(missions) == 0:
        raise InvalidArgumentError("missions", "need at least one mission")
    for i, m in enumerate(missions):
        if not isinstance(m, BoatMission):
            raise InvalidArgumentError(f"missions[{i}]", f"expected a BoatMission, got {type(m).__name__}")
    duration = finite_float("duration_s", duration_s)
    period = finite_float("control_period_s", control_period_s)
    trace_period = finite_float("trace_period_s", trace_period_s)
    report_period = finite_float("progress_period_s", progress_period_s)
    settle = finite_float("settle_s", settle_s)
    if settle < 0.0:
        raise InvalidArgumentError("settle_s", f"must be >= 0, got {settle!r}")
    for name, value in (
        ("duration_s", duration),
        ("control_period_s", period),
        ("trace_period_s", trace_period),
        ("progress_period_s", report_period),
    ):
        if value <= 0.0:
            raise InvalidArgumentError(name, f"must be > 0, got {value!r}")

    n = len(missions)
    sim = FleetSimulation(
        n,
        BoatParams() if boat_params is None else boat_params,
        WindModel() if wind is None else wind,
        SensorNoise() if noise is None else noise,
        rng,
        state=np.array([m.initial_state() for m in missions], dtype=np.float64),
    )
    followers = [LineFollower(m.waypoints, params=m.params, options=m.options) for m in missions]
    legs = _Legs(missions)
    r_m = np.array([m.params.r for m in missions])

    rudder = np.zeros(n)
    sail = np.zeros(n)
    q = np.array([f.state.q for f in followers], dtype=np.int64)
    leg = np.zeros(n, dtype=np.int64)
    active = np.ones(n, dtype=bool)
    done_t = np.full(n, np.nan)
    done_xy = np.full((n, 2), np.nan)  # true position when the follower said done (a done boat drifts on)
    done_leg = np.zeros(n, dtype=np.int64)

    # Accumulators of the metrics.
    counted = np.zeros(n)
    sum_e2 = np.zeros(n)
    max_e = np.zeros(n)
    inside = np.zeros(n)
    converged = np.zeros(n, dtype=bool)  # came within r/2 of the current leg's line
    count_from = np.full(n, np.inf)  # time from which the current leg's samples count
    convergence_s = np.full(n, np.nan)
    tacks = np.zeros(n, dtype=np.int64)
    gybes = np.zeros(n, dtype=np.int64)
    distance = np.zeros(n)
    speed_sum = np.zeros(n)
    speed_count = np.zeros(n)
    wind_side = np.zeros(n)
    start_state = sim.state
    s_start = legs.progress(start_state[:, X], start_state[:, Y], np.zeros(n, dtype=np.int64))
    last_xy = start_state[:, [X, Y]].copy()

    trace_rows: list[tuple[float, Array, Array, Array, Array, Array, NDArray[np.int64], NDArray[np.int64]]] = []
    next_trace = 0.0
    next_report = report_period
    step_index = 0
    t = 0.0
    while True:
        t = step_index * period  # a product, not a running sum: no drift of the clock over long voyages
        truth = sim.state
        x, y = truth[:, X], truth[:, Y]

        # Metrics on the true state, for the boats still sailing (before this step's commands).
        e = legs.cross_track(x, y, leg)
        abs_e = np.abs(e)
        newly = active & ~converged & (abs_e < 0.5 * r_m)
        first_leg = newly & (leg == 0) & np.isnan(convergence_s)
        convergence_s[first_leg] = t
        converged |= newly
        count_from[newly] = t + settle
        counting = active & converged & (t >= count_from - 1e-9)
        counted += counting
        sum_e2 += np.where(counting, e * e, 0.0)
        max_e = np.where(counting, np.maximum(max_e, abs_e), max_e)
        inside += counting & (abs_e < r_m)
        step_xy = truth[:, [X, Y]]
        distance += np.where(active, np.hypot(*(step_xy - last_xy).T), 0.0)
        last_xy = step_xy
        speed_sum += np.where(active, truth[:, V], 0.0)
        speed_count += active
        _, psi_now = sim.true_wind()
        rel = psi_now - truth[:, THETA]
        side = np.sign(np.sin(rel))
        flipped = active & (side != 0.0) & (wind_side != 0.0) & (side != wind_side)
        upwind = np.cos(rel) < 0.0
        tacks += flipped & upwind
        gybes += flipped & ~upwind
        wind_side = np.where(side != 0.0, side, wind_side)

        final = not active.any() or t >= duration - 1e-9
        if t >= next_trace - 1e-9 or final:  # the last sample always: the trace ends where the run ends
            trace_rows.append((t, x.copy(), y.copy(), truth[:, THETA].copy(), truth[:, V].copy(),
                               np.where(active, e, np.nan), q.copy(), leg.copy()))  # fmt: skip
            next_trace += trace_period
        if progress is not None and t >= next_report - 1e-9:
            progress(f"t = {t:7.0f} s: {int((~active).sum())}/{n} boats done")
            next_report += report_period
        if final:
            break

        # Controllers: each follower on its boat's noisy readings.
        readings = sim.readings()
        xs, ys = readings.x_m.tolist(), readings.y_m.tolist()
        thetas, psis = readings.theta_rad.tolist(), readings.psi_rad.tolist()
        for i in np.flatnonzero(active).tolist():
            steering = followers[i].update(t_s=t, m=(xs[i], ys[i]), theta_rad=thetas[i], psi_rad=psis[i])
            rudder[i] = steering.rudder_rad
            sail[i] = steering.sail_max_rad
            q[i] = steering.q
            if steering.leg_index != leg[i]:
                converged[i] = False  # a new line: its own approach phase
                count_from[i] = math.inf
            leg[i] = steering.leg_index
            if steering.done:
                active[i] = False
                done_t[i] = t
                done_xy[i] = x[i], y[i]
                done_leg[i] = legs.count[i] - 1  # measured on the last leg, at the moment it was passed
                rudder[i] = 0.0
                sail[i] = 0.0  # sheet in along the axis: no drive, the boat stops (model: fs sin 0 = 0)
        sim.step(period, rudder, sail)
        step_index += 1

    end_state = sim.state
    end_xy = np.where(np.isnan(done_xy), end_state[:, [X, Y]], done_xy)
    s_end = legs.progress(end_xy[:, 0], end_xy[:, 1], np.where(np.isnan(done_t), leg, done_leg))
    time_taken = np.where(np.isnan(done_t), t, done_t)
    metrics = []
    for i, m in enumerate(missions):
        c = counted[i]
        km = distance[i] / 1000.0
        metrics.append(
            VoyageMetrics(
                name=m.name or f"boat {i}",
                rms_e_m=math.sqrt(sum_e2[i] / c) if c else math.nan,
                max_abs_e_m=float(max_e[i]) if c else math.nan,
                in_corridor_fraction=float(inside[i] / c) if c else math.nan,
                convergence_s=float(convergence_s[i]),
                tacks=int(tacks[i]),
                gybes=int(gybes[i]),
                tacks_per_km=float(tacks[i] / km) if km > 0 else math.nan,
                distance_sailed_m=float(distance[i]),
                vmg_mps=float((s_end[i] - s_start[i]) / time_taken[i]) if time_taken[i] > 0 else math.nan,
                mean_speed_mps=float(speed_sum[i] / speed_count[i]) if speed_count[i] else math.nan,
                reached_end=bool(followers[i].done),
                legs_done=int(min(leg[i], legs.count[i])),
                legs_total=int(legs.count[i]),
                time_s=float(time_taken[i]),
            )
        )
    columns = list(zip(*trace_rows, strict=True))
    trace = VoyageTrace(
        t_s=np.array(columns[0], dtype=np.float64),
        x_m=np.array(columns[1]),
        y_m=np.array(columns[2]),
        theta_rad=np.array(columns[3]),
        v_mps=np.array(columns[4]),
        e_m=np.array(columns[5]),
        q=np.array(columns[6], dtype=np.int64),
        leg=np.array(columns[7], dtype=np.int64),
    )
    return VoyageResult(missions=tuple(missions), trace=trace, metrics=tuple(metrics), duration_s=t)
