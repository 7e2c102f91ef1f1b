"""Mission following: the paper's controller run leg by leg, with its integrator and a few guards of our own.

:class:`LineFollower` wraps :func:`common.controller.decide` (Section 2, Steps 2 and 4-12) with what a real
boat needs around it. Everything is pure: the time ``t_s`` is an argument and all memory is in a
:class:`FollowerState` that a restarted service passes back in.

Legs. Leg i is the line ``waypoints[i] -> waypoints[i+1]``. **A leg is done when the boat passes the line
through its end point b perpendicular to a->b**, i.e. when ``geometry.remaining_m(m, a, b) <= 0``; the next
leg starts on the same update (several at once if the boat is already past them), and the mission is done
after the last leg. Going past b (rather than coming within a radius of it) cannot be missed by a boat that
the wind pushed a few metres aside.

The integrator (the paper's Remark after Step 12): ``z <- z + alpha dt e`` and theta* uses ``e + z``, with
alpha = ``ControllerParams.integrator_gain`` (0 = off). z is forced to 0 when ``|e| > r`` (the paper says
"50 meters", which is its r), on a leg switch, and when the controller is close hauled. dt is the difference
of successive ``t_s``: 0 on the first update, 0 when time stands still or goes backwards (a clock reset), and
at most :attr:`FollowerOptions.integrator_max_dt_s` after a long gap (a service that was down must not
integrate the whole outage at once).

Improvements beyond the paper, each a :class:`FollowerOptions` flag, on by default; with all of them off
(:meth:`FollowerOptions.paper`) the follower is exactly the paper's algorithm plus leg switching. The closed
loop shows the cases that need them (tests/acceptance/test_closed_loop.py, docs/controller.md):

- ``nearest_tack``: noise-free, a line just outside the no-go zone (61-63 degrees from the wind's origin with
  zeta = 60 degrees) is never finished by the paper's controller. The drift pushes the boat a few metres left
  of the line, theta* enters the no-go zone, and Step 7 takes the close-hauled course of the tack q, which
  was set long ago (|e| has not exceeded r/2 since) and points 122 degrees away from the line: the boat tacks,
  |e| shrinks, theta* is feasible again, the boat tacks back, and it loses all its speed at every tack. With
  the option, the update that *enters* close-hauled mode from the nominal course (Step 5 only: the line
  itself is sailable) takes the tack on theta*'s side of the wind, the feasible course nearest theta*: no tack
  at all. Step 2's hysteresis keeps working afterwards (q = sign(e) beyond the band).
- ``reach_near_tack``: on a line sailable with a margin (at least ``reach_margin_rad``, 5 degrees, outside
  the no-go zone), *every* close-hauled update takes that near tack, not only the one entering close-hauled
  mode. Without it, Step 2 sets q = sign(e) once |e| passes
  the band, and a boat pushed off a reach (gusts, a wind shift toward the line) beats back on the *far* tack,
  whose course points up to 150 degrees away from the line's: it sails backwards along the leg and tacks
  through the wind twice. The near tack also heads back to the line (both close-hauled courses lie on the
  line's side of the wind), forward, without a tack; the margin keeps the far tack for lines on the edge of
  the no-go zone, where the near tack runs almost parallel to the line and the drift wins (a line 60 degrees
  off a 3 m/s wind with noise strays far without the margin and stays within 2 r with it: docs/benchmarks.md,
  "From the notes: code comments").
  It is what makes a reaching boat's motion boundable by the traffic service: its headings stay within 90
  degrees of the line's course
  (:func:`common.ais.boxes.own_boxes`, docs/traffic.md §3.1).
- ``escape_irons``: a boat that makes no progress toward b (the decrease of ``remaining_m``) faster than
  ``stall_min_vmg_mps`` over ``stall_window_s`` is stalled: the case above without ``nearest_tack``, or a
  boat lying still with its bow in the no-go zone (the rudder needs speed, the slack cardioid sheet gives no
  drive; the paper's controller never moves it). Escape: for ``escape_duration_s`` steer the close-hauled
  course of the tack with the better progress along the line, borne away by ``escape_bear_away_rad``, with
  the sheet in to ``escape_sail_max_rad`` while the bow is still in the no-go zone (a tight sheet drives
  even from a standstill); then keep that tack as q. Limitation: a boat exactly head to wind with no speed
  feels no force at all in the model, so nothing escapes that equilibrium (any wind shift does).
- ``tack_guard``: at most one tack per ``min_tack_interval_s``. With noise, a line on the edge of the no-go
  zone (60 degrees) makes the chosen course flip from one side of the wind to the other on successive
  updates (thousands of tacks, the paper's boat never arrives). A tack is a change of the side of the wind
  of the chosen course, for courses within 90 degrees of the direction the wind comes from (on close-hauled
  courses that side is -q): ``Steering.tacked``.
- ``wide_tack_band``: Step 2's hysteresis at ``tack_band_r`` r (0.6 r) instead of r/2. The paper's band gives
  40-42 tacks per km dead upwind in this model (the drift makes the track steeper than zeta), against
  1000 tan(zeta)/r = 34.6 for the ideal zig-zag; 0.6 r gives 33-35 and a faster beat, with |e| < 40 m.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, fields, replace
from typing import Any, NamedTuple, Protocol, runtime_checkable

from common.controller import ControllerParams, _decide_core, _steer_core
from common.errors import DegenerateLineError, InvalidArgumentError
from common.frames import wrap_pi_unchecked
from common.validate import finite_float, finite_point

__all__ = [
    "FLAT",
    "FlatGeometry",
    "FollowerOptions",
    "FollowerState",
    "LineFollower",
    "LineGeometry",
    "Steering",
]

_PI = math.pi


@runtime_checkable
class LineGeometry(Protocol):
    """How to measure a boat against a line: flat metres (:data:`FLAT`) or the sphere (``common.geodesy``).

    A geometry may also offer ``measure(m, a, b) -> (e_m, phi_rad, remaining_m)``, both answers in one pass
    (the same numbers as the two methods); :class:`LineFollower` uses it when present.
    """

    def line_error(self, m: Any, a: Any, b: Any) -> tuple[float, float]:
        """``(e_m, phi_rad)`` at point m for the line a->b: e > 0 left of the line, phi from East CCW."""
        ...

    def remaining_m(self, m: Any, a: Any, b: Any) -> float:
        """Signed distance in metres from m to the line through b perpendicular to a->b; > 0 while b is
        ahead, <= 0 once it is passed."""
        ...


def _xy(name: str, value: Any) -> tuple[float, float]:
    # Fast path for the usual tuple of floats; everything else through the checked path (names the argument).
    if type(value) is tuple and len(value) == 2:
        x, y = value
        if type(x) is float and type(y) is float and math.isfinite(x) and math.isfinite(y):
            return x, y
    return finite_point(name, value)


@dataclass(frozen=True, slots=True)
class FlatGeometry:
    """:class:`LineGeometry` of the local flat frame: points are ``(x_m, y_m)``, x East, y North.

    Raises InvalidArgumentError naming ``m``, ``a`` or ``b`` for a non-finite or malformed point, and
    DegenerateLineError when a == b.
    """

    def line_error(self, m: Any, a: Any, b: Any) -> tuple[float, float]:
        """Steps 1 and 3 of the paper: ``e = det(u, m - a)``, ``phi = atan2(u_y, u_x)``, u = (b - a)/|b - a|."""
        mx, my = _xy("m", m)
        ax, ay = _xy("a", a)
        bx, by = _xy("b", b)
        dx, dy = bx - ax, by - ay
        norm = _norm(dx, dy)
        return (dx * (my - ay) - dy * (mx - ax)) / norm, math.atan2(dy, dx)

    def remaining_m(self, m: Any, a: Any, b: Any) -> float:
        """``(b - m) . u``: how far the boat still is from the perpendicular to a->b through b, metres."""
        mx, my = _xy("m", m)
        ax, ay = _xy("a", a)
        bx, by = _xy("b", b)
        dx, dy = bx - ax, by - ay
        norm = _norm(dx, dy)
        return ((bx - mx) * dx + (by - my) * dy) / norm

    def measure(self, m: Any, a: Any, b: Any) -> tuple[float, float, float]:
        """``(e_m, phi_rad, remaining_m)`` in one pass (what :class:`LineFollower` needs at every update)."""
        mx, my = _xy("m", m)
        ax, ay = _xy("a", a)
        bx, by = _xy("b", b)
        dx, dy = bx - ax, by - ay
        norm = _norm(dx, dy)
        e = (dx * (my - ay) - dy * (mx - ax)) / norm
        return e, math.atan2(dy, dx), ((bx - mx) * dx + (by - my) * dy) / norm


def _norm(dx: float, dy: float) -> float:
    norm = math.sqrt(dx * dx + dy * dy)
    if norm == 0.0:
        raise DegenerateLineError("b", "coincides with a: the line a->b has no direction")
    if not math.isfinite(norm):
        raise InvalidArgumentError("b", "too far from a: the length of b - a overflows")
    return norm


FLAT = FlatGeometry()
"""The flat-frame geometry (metres); the default of :class:`LineFollower`."""


@dataclass(frozen=True, kw_only=True)
class FollowerOptions:
    """Improvements beyond the paper (module docstring), each on by default; :meth:`paper` turns all off.

    Attributes:
        escape_irons: detect a stall (no progress toward b) and escape it.
        stall_window_s: length of the window over which progress is measured, seconds (> 0).
        stall_min_vmg_mps: least speed made good toward b over the window, m/s (>= 0); below it: a stall.
        escape_duration_s: how long the escape course is held, seconds (> 0).
        escape_bear_away_rad: how far beyond the close-hauled angle the escape course lies, radians
            in [0, pi/2).
        escape_sail_max_rad: the mainsheet limit while escaping, radians in (0, pi/2]: a tight sheet
            drives the boat even from a standstill close to the wind.
        tack_guard: allow at most one tack per ``min_tack_interval_s``.
        min_tack_interval_s: least time between two tacks with the guard on, seconds (> 0).
        integrator_max_dt_s: largest dt fed to the integrator (paper's Remark), seconds (> 0); longer gaps
            between updates count as this much. Not an option of behaviour: it is a guard on dt.

    Raises:
        InvalidArgumentError: naming the field, for a value out of range.
    """

    escape_irons: bool = True
    stall_window_s: float = 60.0
    stall_min_vmg_mps: float = 0.1
    escape_duration_s: float = 30.0
    escape_bear_away_rad: float = math.radians(10.0)
    escape_sail_max_rad: float = 0.03
    tack_guard: bool = True
    min_tack_interval_s: float = 10.0
    wide_tack_band: bool = True
    tack_band_r: float = 0.6
    nearest_tack: bool = True
    reach_near_tack: bool = True
    reach_margin_rad: float = math.radians(5.0)
    integrator_max_dt_s: float = 10.0

    def __post_init__(self) -> None:
        for name in ("escape_irons", "tack_guard", "wide_tack_band", "nearest_tack", "reach_near_tack"):
            if not isinstance(getattr(self, name), bool):
                raise InvalidArgumentError(name, "expected True or False")
        limits = {
            "stall_window_s": (0.0, math.inf, False),
            "stall_min_vmg_mps": (0.0, math.inf, True),
            "escape_duration_s": (0.0, math.inf, False),
            "escape_bear_away_rad": (0.0, _PI / 2, True),
            "escape_sail_max_rad": (0.0, _PI / 2, False),
            "min_tack_interval_s": (0.0, math.inf, False),
            "tack_band_r": (0.0, 1.0, False),
            "reach_margin_rad": (0.0, _PI / 2, True),
            "integrator_max_dt_s": (0.0, math.inf, False),
        }
        for name, (lo, hi, lo_closed) in limits.items():
            value = finite_float(name, getattr(self, name))
            above = value >= lo if lo_closed else value > lo
            below = value < hi if name == "escape_bear_away_rad" else value <= hi
            if not (above and below):
                raise InvalidArgumentError(name, f"out of range, got {value!r}")
            object.__setattr__(self, name, value)

    @classmethod
    def paper(cls) -> FollowerOptions:
        """Every improvement off: the paper's controller (with its optional integrator) and leg switching."""
        return cls(
            escape_irons=False, tack_guard=False, wide_tack_band=False, nearest_tack=False, reach_near_tack=False
        )


@dataclass(frozen=True, kw_only=True)
class FollowerState:
    """Everything a :class:`LineFollower` remembers; give it back to resume after a restart.

    Attributes:
        leg_index: the leg being followed, 0-based; equal to the number of legs once the mission is done.
        q: the favoured tack of the paper (+1 or -1).
        z_m: the integrator value, metres (paper's Remark).
        t_s: time of the last update, seconds (None before the first one).
        side: side of the wind of the last upwind course (+1 left of the wind's origin, -1 right, 0 unknown).
        last_tack_t_s: time of the last tack (None: none yet).
        progress_t_s, progress_remaining_m: start of the current stall window and ``remaining_m`` then.
        escape_until_t_s: end of the escape from irons under way (None: not escaping).
        escape_q: the tack of that escape (+1/-1; 0 when not escaping).
        close_hauled: whether the last update steered a close-hauled course (``nearest_tack`` acts on the
            update that enters close-hauled mode).

    Raises:
        InvalidArgumentError: naming the field, for a value of the wrong type or out of range.
    """

    leg_index: int = 0
    q: int = 1
    z_m: float = 0.0
    t_s: float | None = None
    side: int = 0
    last_tack_t_s: float | None = None
    progress_t_s: float | None = None
    progress_remaining_m: float = 0.0
    escape_until_t_s: float | None = None
    escape_q: int = 0
    close_hauled: bool = False

    def __post_init__(self) -> None:
        if isinstance(self.leg_index, bool) or not isinstance(self.leg_index, int) or self.leg_index < 0:
            raise InvalidArgumentError("leg_index", f"must be an int >= 0, got {self.leg_index!r}")
        for name, allowed in (("q", (-1, 1)), ("side", (-1, 0, 1)), ("escape_q", (-1, 0, 1))):
            value = getattr(self, name)
            if isinstance(value, bool) or value not in allowed:
                raise InvalidArgumentError(name, f"must be one of {allowed}, got {value!r}")
            object.__setattr__(self, name, int(value))
        object.__setattr__(self, "z_m", finite_float("z_m", self.z_m))
        remaining = finite_float("progress_remaining_m", self.progress_remaining_m)
        object.__setattr__(self, "progress_remaining_m", remaining)
        for name in ("t_s", "last_tack_t_s", "progress_t_s", "escape_until_t_s"):
            value = getattr(self, name)
            if value is not None:
                object.__setattr__(self, name, finite_float(name, value))

    def as_dict(self) -> dict[str, Any]:
        """The state as plain JSON-able values (``FollowerState(**d)`` restores it)."""
        return {f.name: getattr(self, f.name) for f in fields(self)}


class Steering(NamedTuple):
    """One update's result (a named tuple: built at every frame, several times cheaper than a frozen dataclass;
    docs/benchmarks.md, "From the notes: code comments").

    Attributes:
        rudder_rad: rudder command, radians (> 0 turns clockwise); 0 once the mission is done.
        sail_max_rad: mainsheet limit, radians in [0, pi/2]; 0 (sheet in, no drive) once done.
        q: the favoured tack after this update.
        e_m: cross-track distance to the current leg, metres (> 0 left of the line).
        phi_rad: direction of the current leg, radians from East CCW.
        theta_bar_rad: the course steered to, radians in (-pi, pi].
        close_hauled: True when the course is a close-hauled one (paper Steps 5-7, or the escape/guard).
        leg_index: the leg followed (after any switch on this update).
        leg_switched: True on the update where a leg was completed.
        done: True once the last leg is completed.
        tacked: True on the update where the course changed to the other side of the wind.
    """

    rudder_rad: float
    sail_max_rad: float
    q: int
    e_m: float
    phi_rad: float
    theta_bar_rad: float
    close_hauled: bool
    leg_index: int
    leg_switched: bool
    done: bool
    tacked: bool


_DEFAULT_PARAMS = ControllerParams()
_DEFAULT_OPTIONS = FollowerOptions()


class LineFollower:
    """Follow a mission (a polyline of waypoints) with the paper's controller; pure, time passed in.

    Args:
        waypoints: at least two points in the geometry's coordinates (``(x_m, y_m)`` for :data:`FLAT`,
            ``(lon_rad, lat_rad)`` for ``common.geodesy.GEODETIC``); consecutive points must differ.
        geometry: how e, phi and the remaining distance are measured.
        params: the controller's parameters; ``integrator_gain > 0`` turns the paper's integrator on.
        options: improvements beyond the paper (:class:`FollowerOptions`).
        state: a state saved from an earlier follower of the same mission, to resume it.

    Raises:
        InvalidArgumentError: naming ``waypoints[i]`` for a bad point, ``waypoints`` for fewer than two,
            ``state`` for a leg index beyond the mission.
        DegenerateLineError: naming ``waypoints[i+1]`` when two consecutive waypoints coincide.
    """

    def __init__(
        self,
        waypoints: Sequence[tuple[float, float]],
        *,
        geometry: LineGeometry = FLAT,
        params: ControllerParams = _DEFAULT_PARAMS,
        options: FollowerOptions = _DEFAULT_OPTIONS,
        state: FollowerState | None = None,
    ) -> None:
        try:
            raw = list(waypoints)
        except TypeError:
            raise InvalidArgumentError("waypoints", "expected a sequence of points") from None
        if len(raw) < 2:
            raise InvalidArgumentError("waypoints", f"need at least two points, got {len(raw)}")
        points = [finite_point(f"waypoints[{i}]", p) for i, p in enumerate(raw)]
        for i in range(len(points) - 1):
            if points[i] == points[i + 1]:
                raise DegenerateLineError(f"waypoints[{i + 1}]", f"equals waypoints[{i}]: leg {i} has no direction")
        if not isinstance(params, ControllerParams):
            raise InvalidArgumentError("params", f"expected ControllerParams, got {type(params).__name__}")
        if not isinstance(options, FollowerOptions):
            raise InvalidArgumentError("options", f"expected FollowerOptions, got {type(options).__name__}")
        if not isinstance(geometry, LineGeometry):
            raise InvalidArgumentError("geometry", "expected a LineGeometry (line_error, remaining_m)")
        state = FollowerState() if state is None else state
        if not isinstance(state, FollowerState):
            raise InvalidArgumentError("state", f"expected FollowerState, got {type(state).__name__}")
        if state.leg_index > len(points) - 1:
            raise InvalidArgumentError("state", f"leg_index {state.leg_index} beyond the {len(points) - 1} legs")
        self._points = tuple(points)
        self._geometry = geometry
        self._measure: Callable[[Any, Any, Any], tuple[float, float, float]] | None = getattr(geometry, "measure", None)
        self._params = params
        self._options = options
        self._state = state

    @property
    def waypoints(self) -> tuple[tuple[float, float], ...]:
        """The mission's points, as given (validated floats)."""
        return self._points

    @property
    def leg_index(self) -> int:
        """The leg being followed (0-based); the number of legs once done."""
        return self._state.leg_index

    @property
    def done(self) -> bool:
        """True once the boat has passed the end of the last leg."""
        return self._state.leg_index >= len(self._points) - 1

    @property
    def state(self) -> FollowerState:
        """Everything the follower remembers (immutable): persist it, pass it to a new follower to resume."""
        return self._state

    @property
    def params(self) -> ControllerParams:
        """The controller's parameters."""
        return self._params

    @property
    def options(self) -> FollowerOptions:
        """The improvements in use."""
        return self._options

    def update(self, *, t_s: float, m: Any, theta_rad: float, psi_rad: float) -> Steering:
        """One control step at time ``t_s`` (seconds, any origin) for a boat at ``m`` heading ``theta_rad``
        with the wind blowing toward ``psi_rad`` (radians from East CCW). Returns the :class:`Steering`.

        Raises:
            InvalidArgumentError: naming the argument for a non-finite value or a malformed point; the state
                is left unchanged.
        """
        t = _real("t_s", t_s)
        theta = _real("theta_rad", theta_rad)
        psi = _real("psi_rad", psi_rad)
        st = self._state
        p = self._params
        opt = self._options
        geometry = self._geometry
        n_legs = len(self._points) - 1

        # Time: dt for the integrator; a clock that stands still or goes back restarts the time windows.
        if st.t_s is None:
            dt = 0.0
        else:
            dt = t - st.t_s
            if dt < 0.0:
                st = replace(st, last_tack_t_s=None, progress_t_s=None, escape_until_t_s=None, escape_q=0)
            dt = min(max(dt, 0.0), opt.integrator_max_dt_s)

        # Legs: a leg is done once the boat is past the perpendicular to the leg through its end point.
        leg = st.leg_index
        switched = False
        points = self._points
        measure = self._measure
        if measure is not None and leg < n_legs:
            # One pass for the usual case (no leg switch); the general loop below otherwise.
            e, phi, remaining = measure(m, points[leg], points[leg + 1])
            measured = remaining > 0.0
        else:
            e = phi = remaining = 0.0
            measured = False
        if not measured:
            while leg < n_legs:
                remaining = geometry.remaining_m(m, points[leg], points[leg + 1])
                if remaining > 0.0:
                    break
                leg += 1
                switched = True
            last = min(leg, n_legs - 1)
            e, phi = geometry.line_error(m, points[last], points[last + 1])
        # Plain floats whatever the geometry returns (numpy scalars would leak into the persisted state).
        e, phi, remaining = float(e), float(phi), float(remaining)
        if not (math.isfinite(e) and math.isfinite(phi) and math.isfinite(remaining)):
            raise InvalidArgumentError("m", "the geometry gave a non-finite distance or angle")
        if leg >= n_legs:
            self._state = replace(st, leg_index=n_legs, t_s=t, z_m=0.0, escape_until_t_s=None, escape_q=0)
            return Steering(
                rudder_rad=0.0,
                sail_max_rad=0.0,
                q=st.q,
                e_m=e,
                phi_rad=phi,
                theta_bar_rad=wrap_pi_unchecked(theta),
                close_hauled=False,
                leg_index=n_legs,
                leg_switched=switched,
                done=True,
                tacked=False,
            )

        # The integrator of the paper's Remark: reset far from the line and on a leg switch.
        z = st.z_m
        if p.integrator_gain <= 0.0 or switched or abs(e) > p.r:
            z = 0.0
        else:
            z += p.integrator_gain * dt * e

        q = st.q
        escape_until = st.escape_until_t_s
        escape_q = st.escape_q
        progress_t = st.progress_t_s
        progress_rem = st.progress_remaining_m
        if switched:
            escape_until, escape_q, progress_t = None, 0, None

        # Stall detection: progress toward b over a window.
        if opt.escape_irons and escape_until is None:
            if progress_t is None:
                progress_t, progress_rem = t, remaining
            elif t - progress_t >= opt.stall_window_s:
                made_good = progress_rem - remaining
                if made_good < opt.stall_min_vmg_mps * (t - progress_t):
                    escape_until = t + opt.escape_duration_s
                    escape_q = self._best_tack(phi, psi)
                progress_t, progress_rem = t, remaining

        if escape_until is not None and t < escape_until:
            # Escape from irons: a fixed close-hauled course, borne away, sheet in.
            q = escape_q
            theta_bar = _PI + psi - q * (p.zeta + opt.escape_bear_away_rad)
            rudder, sail = _steer_core(theta, theta_bar, psi, p)
            if math.cos(psi - theta) + math.cos(p.zeta) < 0.0:
                # Still pointing into the no-go zone: the slack cardioid sheet gives no drive and the rudder
                # needs speed, so sheet in hard until the bow is off the wind.
                sail = min(sail, opt.escape_sail_max_rad)
            close = True
            z = 0.0
        else:
            if escape_until is not None:  # the escape is over: keep its tack, measure progress afresh
                q = escape_q
                escape_until, escape_q = None, 0
                progress_t, progress_rem = t, remaining
            band = opt.tack_band_r * p.r if opt.wide_tack_band else -1.0
            rudder, sail, q, theta_bar, close = _decide_core(e, phi, theta, psi, q, p, z, band)
            if close:
                z = 0.0  # paper's Remark: the integrator is forced to 0 in close-hauled mode
                reach = opt.reach_near_tack and math.cos(psi - phi) + math.cos(p.zeta + opt.reach_margin_rad) >= 0.0
                if reach or (opt.nearest_tack and not st.close_hauled):
                    q, theta_bar, rudder, sail = self._nearest_tack(e, phi, theta, psi, q, theta_bar, rudder, sail)
            if opt.tack_guard:
                new_side = _side(theta_bar, psi)
                recent = st.last_tack_t_s is not None and t - st.last_tack_t_s < opt.min_tack_interval_s
                if new_side and st.side and new_side != st.side and recent:
                    # Too soon after the last tack: the close-hauled course on the current side instead.
                    q = -st.side
                    theta_bar = _PI + psi - q * p.zeta
                    rudder, sail = _steer_core(theta, theta_bar, psi, p)
                    close = True
                    z = 0.0

        side = _side(theta_bar, psi)
        tacked = bool(side and st.side and side != st.side)
        new_side = side or st.side
        self._state = _trusted_state(
            {
                "leg_index": leg,
                "q": q,
                "z_m": z,
                "t_s": t,
                "side": new_side,
                "last_tack_t_s": t if tacked else st.last_tack_t_s,
                "progress_t_s": progress_t if opt.escape_irons else None,
                "progress_remaining_m": progress_rem if opt.escape_irons else 0.0,
                "escape_until_t_s": escape_until,
                "escape_q": escape_q,
                "close_hauled": close,
            }
        )
        # Positional, in the field order (rudder, sail, q, e, phi, theta_bar, close, leg, switched, done, tacked).
        return Steering(rudder, sail, q, e, phi, wrap_pi_unchecked(theta_bar), close, leg, switched, False, tacked)

    def _nearest_tack(  # noqa: PLR0917 - private helper of update
        self, e: float, phi: float, theta: float, psi: float, q: int, theta_bar: float, rudder: float, sail: float
    ) -> tuple[int, float, float, float]:
        """With the line itself sailable (Step 6 off) and theta* in the no-go zone (Step 5), sail the
        close-hauled course on theta*'s side of the wind instead of the stale tack q's (see the module doc)."""
        p = self._params
        if math.cos(psi - phi) + math.cos(p.zeta) < 0.0:
            return q, theta_bar, rudder, sail  # the line is upwind: Step 6 and its tack q are the paper's
        theta_star = phi - (2.0 * p.gamma_inf / _PI) * math.atan(e / p.r)
        star_side = math.sin(theta_star - psi - _PI)  # > 0: theta* left of the wind's origin
        q_near = -1 if star_side > 0.0 else 1  # the close-hauled course pi + psi - q zeta lies on side -q
        if q_near == q:
            return q, theta_bar, rudder, sail
        theta_bar = _PI + psi - q_near * p.zeta
        rudder, sail = _steer_core(theta, theta_bar, psi, p)
        return q_near, theta_bar, rudder, sail

    def _best_tack(self, phi: float, psi: float) -> int:
        """The tack whose close-hauled course pi + psi - q zeta makes the better progress along phi."""
        zeta = self._params.zeta
        plus = math.cos(_PI + psi - zeta - phi)
        minus = math.cos(_PI + psi + zeta - phi)
        return 1 if plus >= minus else -1


def _real(name: str, value: Any) -> float:
    # The plain-float case without a call into validate (the per-update hot path); the rest checked there.
    if type(value) is float and math.isfinite(value):
        return value
    try:
        return finite_float(name, value)
    except OverflowError:  # an int beyond the float range
        raise InvalidArgumentError(name, "too large for a float") from None


def _trusted_state(values: dict[str, Any]) -> FollowerState:
    """A FollowerState holding ``values`` (every field, computed by the follower itself, so already valid):
    skips __post_init__, which costs more than the whole control step."""
    state = object.__new__(FollowerState)
    object.__setattr__(state, "__dict__", values)
    return state


def _side(course: float, psi: float) -> int:
    """Side of the wind of an upwind course: +1 left of (CCW from) the wind's origin psi + pi, -1 right, 0 for
    a course more than 90 degrees from it (downwind courses do not count for tacks)."""
    rel = course - psi - _PI
    if math.cos(rel) <= 0.0:
        return 0
    s = math.sin(rel)
    return 1 if s > 0.0 else -1 if s < 0.0 else 0
