"""Jaulin's 5-state sailboat model, derived again from its physics, vectorised over N boats.

State of one boat (a row of an ``(N, 5)`` array, the columns named by :data:`STATE_COLUMNS`)::

    x_m, y_m       position of the centre of gravity G, local flat frame (x East, y North), metres
    theta_rad      heading, radians from East counter-clockwise (unwrapped: any real is accepted)
    v_mps          speed through the water along the boat's axis, m/s
    omega_radps    yaw rate d(theta)/dt, rad/s (> 0 counter-clockwise)

Inputs: the rudder angle ``rudder_rad`` (δr, > 0 turns the boat clockwise, docs/contract.md §1) and the mainsheet
limit ``sail_max_rad`` (δs_max in [0, π/2]). Environment: the true wind speed ``wind_speed_mps`` (a) and the
direction it blows **toward** ``psi_rad`` (ψ, radians from East, CCW).

Boat frame: origin G, axis i forward, axis j to port (left); angles in it are CCW from i. With
``w = (a cos(ψ-θ) - v, a sin(ψ-θ))`` the apparent wind and ``n = (sin δs, -cos δs)`` the normal of a sail (or
rudder) whose boom points aft along ``-(cos δs, sin δs)`` (δs > 0: boom to starboard)::

    sail force      F_s = p3 (w · n_s) n_s            fs = p3 (w · n_s) = p3 |w| sin(δs - ψ_ap)
    rudder force    F_r = p4 (w_r · n_r) n_r, w_r = (-v, 0)   fr = p4 v sin δr,  F_r = fr (-sin δr, cos δr)
    dx/dt = v cos θ + p0 a cos ψ          (drift: the hull is carried by the wind, p0 = 0.1)
    dy/dt = v sin θ + p0 a sin ψ
    dθ/dt = ω
    dv/dt = (fs sin δs - fr sin δr - p1 v|v|) / p8
    dω/dt = (fs (p5 - p6 cos δs) - p7 fr cos δr - p2 ω |v|) / p9

The yaw moments are the z components of r × F about G: the sail's centre of effort sits at
``(p6 - p5 cos δs, -p5 sin δs)`` (mast p6 ahead of G, centre of effort p5 aft of the mast along the boom), which
gives ``fs (p5 - p6 cos δs)``; the rudder at ``(-p7, 0)`` gives ``-p7 fr cos δr``. So δr > 0 with v > 0 gives a
negative moment: the boat turns clockwise, as the contract wants (docs/contract.md §1) (no sign flip needed).

The sheet only limits the boom: the boom is free in [-δs_max, δs_max] and the wind pushes it toward the wind's
own direction ``ψ_ap`` (a free sail weathervanes, δs = ψ_ap + π). If that feathered angle is within reach,
``cos ψ_ap + cos δs_max <= 0``, the sail flaps and fs = 0; otherwise the sheet is tight and the boom sits at
``δs = -sign(sin ψ_ap) δs_max`` on the leeward side. The tight/slack boundary is continuous (fs -> 0 there);
the only discontinuity is the gybe, where sin ψ_ap changes sign with a tight sheet (wind from astern) and the
boom jumps from one side to the other. At sin ψ_ap = 0 exactly (dead downwind) the printed formula gives
sign(0) = 0, a boom along the axis and no drive at all, which no real boom does: here the boom stays where the
caller says it was (``boom_side``, e.g. the previous side, which :class:`common.simulation.FleetSimulation`
tracks) and falls to starboard (+1) when nobody says. Head to wind, sin ψ_ap = 0 with a slack sheet: no force.

Friction: ``p1 v|v|`` and ``p2 ω|v|`` equal Jaulin's ``p1 v²`` and ``p2 ω v`` for v >= 0, and v >= 0 is
invariant (the sail never pushes backward when tight and the rudder and hull only brake), but the |v| forms stay
dissipative if a coarse step overshoots below 0. p-indices here are 0-based (Jaulin's books count from 1).

Integration: classical RK4 with a fixed step (:data:`DEFAULT_MAX_STEP_S`). The right-hand side is smooth except
at a gybe, where dω/dt jumps; in a step that straddles it ω gets an O(h · jump) error (θ, its integral,
O(h² · jump)) instead of O(h⁵), once per gybe, and there is no chattering because the sail moment pushes the
boat away from dead downwind (the discontinuity is crossed, not slid along). See docs/model.md.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields
from functools import cached_property
from typing import Any

import numpy as np
from numpy.typing import NDArray

from common.errors import InvalidArgumentError
from common.frames import wrap_pi_array_unchecked
from common.validate import check_fields, finite_array, finite_float, float_in_range

__all__ = [
    "DEFAULT_MAX_STEP_S",
    "OMEGA",
    "STATE_COLUMNS",
    "THETA",
    "BoatParams",
    "V",
    "Workspace",
    "X",
    "Y",
    "apparent_wind",
    "boom_side",
    "check_actuators",
    "cos_sin",
    "derivatives",
    "equilibrium",
    "sail_angle_rad",
    "step",
    "step_unchecked",
]

Array = NDArray[np.float64]

STATE_COLUMNS: tuple[str, ...] = ("x_m", "y_m", "theta_rad", "v_mps", "omega_radps")
X, Y, THETA, V, OMEGA = range(5)

# RK4 step bound, seconds. The fastest modes of the model are the surge response, rate
# λ_v = (p3 sin² δs_max + p4 sin² δr + 2 p1 |v|) / p8 <= 6.7 1/s (rudder within ±π/4), and the yaw damping
# λ_ω = p2 |v| / p9 (4.5 1/s at 7.5 m/s). h = 0.1 s keeps h·λ <= 0.7 in the usual winds, and in closed loop
# (the standard scenarios, 300 s, winds 5 and 12 m/s) the tracks differ by less than 5 cm from h = 0.01 s
# (docs/model.md). Faster boats (strong winds: λ_ω = 24 1/s at 40 m/s) get a smaller step from
# _STABILITY_HL: h·λ <= 2 keeps RK4 inside its stability interval (-2.78, 0) whatever the caller's bound.
DEFAULT_MAX_STEP_S = 0.1
_STABILITY_HL = 2.0

# Mainsheet and rudder ranges (radians). Tiny overshoots from floating-point rounding are clipped.
_SAIL_MAX_RAD = math.pi / 2
_RUDDER_LIMIT_RAD = math.pi / 2
_TOLERANCE_RAD = 1e-9


@dataclass(frozen=True, kw_only=True)
class BoatParams:
    """The ten coefficients p0..p9 of the model (Jaulin's p1..p10), SI units.

    Attributes:
        drift: p0, dimensionless, fraction of the true wind speed at which the hull drifts with the wind.
        tangential_friction: p1, kg/m, hull drag ``p1 v|v|`` in newtons.
        angular_friction: p2, kg·m, yaw damping moment ``p2 ω|v|`` in N·m.
        sail_lift: p3, kg/s, sail force per m/s of apparent wind normal to the sail.
        rudder_lift: p4, kg/s, rudder force per m/s of water flow normal to the rudder.
        sail_centre_m: p5, distance from the mast to the sail's centre of effort along the boom.
        mast_m: p6, distance from G forward to the mast.
        rudder_m: p7, distance from G aft to the rudder.
        mass_kg: p8, mass (with added mass) for the surge equation.
        inertia_kgm2: p9, yaw moment of inertia.

    Raises:
        InvalidArgumentError: a coefficient that is not finite, negative, or (mass, inertia) not positive.
    """

    drift: float = 0.1
    tangential_friction: float = 1.0
    angular_friction: float = 6000.0
    sail_lift: float = 1000.0
    rudder_lift: float = 2000.0
    sail_centre_m: float = 1.0
    mast_m: float = 1.0
    rudder_m: float = 2.0
    mass_kg: float = 300.0
    inertia_kgm2: float = 10000.0

    def __post_init__(self) -> None:
        check_fields(
            self,
            positive=("mass_kg", "inertia_kgm2"),
            non_negative=[f.name for f in fields(self) if f.name not in {"mass_kg", "inertia_kgm2"}],
            store=True,
        )

    def as_tuple(self) -> tuple[float, ...]:
        """(p0, ..., p9) in the order of the model's equations."""
        return self._tuple

    @cached_property
    def _tuple(self) -> tuple[float, ...]:
        return tuple(getattr(self, f.name) for f in fields(self))


# --------------------------------------------------------------------------------------------- validation


def _state(name: str, value: Any) -> Array:
    arr = finite_array(name, value, last_dims=(5,))
    if arr.ndim != 2:
        raise InvalidArgumentError(name, f"expected shape (N, 5), got {arr.shape}")
    return arr


def _per_boat(name: str, value: Any, n: int) -> Array:
    """A scalar (kept 0-d: its trigonometry is then computed once, not N times) or an array of shape (n,)."""
    arr = finite_array(name, value)
    if arr.ndim != 0 and arr.shape != (n,):
        raise InvalidArgumentError(name, f"expected a scalar or shape ({n},), got {arr.shape}")
    return arr


def _rudder(value: Any, n: int) -> Array:
    arr = _per_boat("rudder_rad", value, n)
    if np.any(np.abs(arr) > _RUDDER_LIMIT_RAD + _TOLERANCE_RAD):
        raise InvalidArgumentError("rudder_rad", "must lie in [-pi/2, pi/2]")
    return arr


def _sail_max(value: Any, n: int) -> Array:
    arr = _per_boat("sail_max_rad", value, n)
    if np.any(arr < -_TOLERANCE_RAD) or np.any(arr > _SAIL_MAX_RAD + _TOLERANCE_RAD):
        raise InvalidArgumentError("sail_max_rad", "must lie in [0, pi/2]")
    return np.clip(arr, 0.0, _SAIL_MAX_RAD)


def _wind_speed(value: Any, n: int) -> Array:
    arr = _per_boat("wind_speed_mps", value, n)
    if np.any(arr < 0.0):
        raise InvalidArgumentError("wind_speed_mps", "must be >= 0")
    return arr


def _side(value: Any, n: int) -> Array:
    if value is None:
        return np.ones(())
    arr = _per_boat("boom_side", value, n)
    if not np.all(np.abs(arr) == 1.0):
        raise InvalidArgumentError("boom_side", "every entry must be +1 (starboard) or -1 (port)")
    return arr


def check_actuators(rudder_rad: Any, sail_max_rad: Any, n_boats: int) -> tuple[Array, Array]:
    """Validate actuator commands for ``n_boats`` boats; returns both as arrays of shape (n_boats,).

    Raises:
        InvalidArgumentError: naming the argument, for a wrong shape, a non-finite value, a rudder beyond
            ±π/2 or a sail_max outside [0, π/2] (overshoots below 1e-9 rad from rounding are clipped).
    """
    shape = (n_boats,)
    return (
        np.broadcast_to(_rudder(rudder_rad, n_boats), shape).copy(),
        np.broadcast_to(_sail_max(sail_max_rad, n_boats), shape).copy(),
    )


# ------------------------------------------------------------------------------------------------- model

_TWO_PI = 2.0 * math.pi


def cos_sin(angle: Array) -> tuple[Array, Array]:
    """cos and sin of an array of angles (radians) from the half-angle tangent t = tan(α/2).

    ``cos α = (1 - t²) / (1 + t²)``, ``sin α = 2t / (1 + t²)`` after wrapping α to [-π, π] (so |t| <= 1.6e16,
    no overflow). Why: numpy 2 vectorises float64 tan with SIMD but not float64 sin/cos, which are 3-4 times
    slower and would be the largest cost of the model. Accuracy is a few ulps (absolute error < 1e-15 for
    |α| < 100; tests compare with np.cos/np.sin); near α = ±π the relative error of t is large but that of
    sin α = 2/t-ish stays an absolute few 1e-16.
    """
    wrapped = angle - np.rint(angle * (1.0 / _TWO_PI)) * _TWO_PI
    t = np.tan(0.5 * wrapped)
    t2 = t * t
    inv = 1.0 / (1.0 + t2)
    return (1.0 - t2) * inv, (2.0 * inv) * t


@dataclass(frozen=True, slots=True)
class _Coefficients:
    """Per-step constants of N boats: the inputs' trigonometry folded into the coefficients once per step.

    With S = sin δs_max, C = cos δs_max and side = -sign(w_y) the leeward side, the sail terms of the
    equations reduce to ``fs sin δs / p8 = kv g`` and ``fs (p5 - p6 cos δs) / p9 = side kw g`` where
    ``g = tight (S w_x + C |w_y|)`` (because ``w · n = side (S w_x - side C w_y)`` and ``-side w_y = |w_y|``).
    So the surge drive does not depend on the side of the boom (it is continuous through a gybe) and only the
    yaw moment flips sign there.
    """

    a_cos_psi: Array
    a_sin_psi: Array
    drift_x: Array  # p0 a cos ψ, m/s
    drift_y: Array
    sin_smax: Array
    cos_smax: Array
    kv: Array  # p3 S / p8, 1/s
    kw_neg: Array  # -p3 (p5 - p6 C) / p9, 1/(m s)
    rudder_v: Array  # p4 sin² δr / p8, 1/s: rudder drag per m/s
    rudder_w: Array  # p7 p4 sin δr cos δr / p9, 1/(m s): rudder moment per m/s
    hull_v: float  # p1 / p8, 1/m
    hull_w: float  # p2 / p9, 1/m
    tie_sign: Array  # the value taken for sign(w_y) at w_y == 0: -boom_side


def _coefficients(
    rudder: Array, sail_max: Array, a: Array, psi: Array, *, side: Array, p: tuple[float, ...]
) -> _Coefficients:
    p0, p1, p2, p3, p4, p5, p6, p7, p8, p9 = p
    cos_r, sin_r = cos_sin(rudder)
    cos_s, sin_s = cos_sin(sail_max)
    cos_p, sin_p = cos_sin(psi)
    acp, asp = a * cos_p, a * sin_p
    return _Coefficients(
        a_cos_psi=acp,
        a_sin_psi=asp,
        drift_x=p0 * acp,
        drift_y=p0 * asp,
        sin_smax=sin_s,
        cos_smax=cos_s,
        kv=(p3 / p8) * sin_s,
        kw_neg=(-p3 / p9) * (p5 - p6 * cos_s),
        rudder_v=(p4 / p8) * sin_r * sin_r,
        rudder_w=(p7 * p4 / p9) * sin_r * cos_r,
        hull_v=p1 / p8,
        hull_w=p2 / p9,
        tie_sign=-side,
    )


class Workspace:
    """Scratch arrays for integrating N boats, reused across steps (numpy's temporaries would otherwise be
    allocated and freed dozens of times per step; at N = 10,000 the heap then shrinks and grows again at every
    step and the page faults cost as much as the arithmetic).

    A workspace belongs to one caller (not thread-safe); :class:`common.simulation.FleetSimulation` keeps one.
    """

    def __init__(self, n_boats: int) -> None:
        self.n_boats = int(n_boats)
        # One block for the (N,) arrays annotated below, in their order.
        names = [k for k, t in Workspace.__annotations__.items() if t == "Array"]
        block = np.empty((len(names), self.n_boats))
        for i, name in enumerate(names):
            setattr(self, name, block[i])
        self.zero = np.empty(self.n_boats, dtype=bool)
        self.cols = (np.empty((5, self.n_boats)), np.empty((5, self.n_boats)))

    wx: Array
    wy: Array
    g: Array
    gs: Array
    t1: Array
    speed: Array
    d: Array
    c1: Array
    s1: Array
    c2: Array
    s2: Array
    v2: Array
    om2: Array
    c3: Array
    s3: Array
    v3: Array
    om3: Array
    c4: Array
    s4: Array
    v4: Array
    om4: Array
    dx1: Array
    dy1: Array
    dv1: Array
    dom1: Array
    dx2: Array
    dy2: Array
    dv2: Array
    dom2: Array
    dx3: Array
    dy3: Array
    dv3: Array
    dom3: Array
    dx4: Array
    dy4: Array
    dv4: Array
    dom4: Array
    acc: Array


def _rhs(  # noqa: PLR0917 - private hot path
    cth: Array, sth: Array, v: Array, om: Array, c: _Coefficients, w: Workspace, out: tuple[Array, Array, Array, Array]
) -> None:
    """The right-hand side of N boats from cos θ, sin θ, v, ω into ``out`` = (dx, dy, dv, dω); dθ/dt is ω.

    x and y do not enter it. Every operation writes into the workspace: see :class:`Workspace` for why.
    """
    dx, dy, dv, dom = out
    wx, wy, g, gs, t1, speed = w.wx, w.wy, w.g, w.gs, w.t1, w.speed
    # True wind rotated into the boat frame, a (cos(ψ-θ), sin(ψ-θ)), minus the boat's own speed.
    np.multiply(c.a_sin_psi, cth, out=wy)
    np.multiply(c.a_cos_psi, sth, out=t1)
    wy -= t1
    np.multiply(c.a_cos_psi, cth, out=wx)
    np.multiply(c.a_sin_psi, sth, out=t1)
    wx += t1
    wx -= v
    # g = S w_x + C |w_y| = |w| sin(δs_max + |ψ_ap|), and the sheet is tight exactly when δs_max + |ψ_ap| < π
    # (cos|ψ_ap| > -cos δs_max), i.e. when g > 0: the drive is max(g, 0), no atan2, sqrt or test needed.
    np.abs(wy, out=g)
    g *= c.cos_smax
    np.multiply(c.sin_smax, wx, out=t1)
    g += t1
    np.maximum(g, 0.0, out=g)
    # The yaw moment carries side = -sign(w_y); copysign(g, w_y) = -side g, and w_y == 0 takes boom_side.
    np.copysign(g, wy, out=gs)
    zero = np.equal(wy, 0.0, out=w.zero)
    if zero.any():  # dead downwind (or head to wind): the boom keeps the side it was given
        gs[zero] = np.broadcast_to(c.tie_sign, g.shape)[zero] * g[zero]
    np.abs(v, out=speed)
    # dv = kv g - (rudder_v + hull_v |v|) v
    np.multiply(speed, c.hull_v, out=dv)
    dv += c.rudder_v
    dv *= v
    np.multiply(c.kv, g, out=t1)
    np.subtract(t1, dv, out=dv)
    # dω = kw_neg gs - rudder_w v - hull_w ω |v|
    np.multiply(om, speed, out=dom)
    dom *= c.hull_w
    np.multiply(c.rudder_w, v, out=t1)
    dom += t1
    np.multiply(c.kw_neg, gs, out=t1)
    np.subtract(t1, dom, out=dom)
    np.multiply(v, cth, out=dx)
    dx += c.drift_x
    np.multiply(v, sth, out=dy)
    dy += c.drift_y


def _stage(base: Array, rate: Array, h: float, out: Array) -> Array:
    """out = base + h rate."""
    np.multiply(rate, h, out=out)
    out += base
    return out


def _rk4(cols: Array, h: float, c: _Coefficients, w: Workspace, out: Array) -> Array:
    """One classical RK4 step of size h (seconds) from ``cols`` (the state transposed, (5, N)) into ``out``.

    RK4 is applied to the state augmented with (cos θ, sin θ), whose equations d(cos θ)/dt = -ω sin θ and
    d(sin θ)/dt = ω cos θ are linear in them: the stages then need no trigonometry (float64 np.cos/np.sin are
    not SIMD-vectorised, and even :func:`cos_sin` costs as much as half a right-hand side). The pair is
    restarted from θ at every step, so it cannot drift; the method is still a 4th-order RK4.
    """
    v, om = cols[V], cols[OMEGA]
    c1, s1 = cos_sin(cols[THETA])
    half = 0.5 * h
    k1 = (w.dx1, w.dy1, w.dv1, w.dom1)
    _rhs(c1, s1, v, om, c, w, k1)
    # Stage 2: (cos, sin) + (h/2) ω1 (-sin, cos) and v, ω + (h/2) k1.
    np.multiply(om, half, out=w.d)
    np.multiply(w.d, s1, out=w.c2)
    np.subtract(c1, w.c2, out=w.c2)
    np.multiply(w.d, c1, out=w.s2)
    w.s2 += s1
    k2 = (w.dx2, w.dy2, w.dv2, w.dom2)
    _rhs(w.c2, w.s2, _stage(v, w.dv1, half, w.v2), _stage(om, w.dom1, half, w.om2), c, w, k2)
    # Stage 3: from stage 2's rates (its ω is om2).
    np.multiply(w.om2, half, out=w.d)
    np.multiply(w.d, w.s2, out=w.c3)
    np.subtract(c1, w.c3, out=w.c3)
    np.multiply(w.d, w.c2, out=w.s3)
    w.s3 += s1
    k3 = (w.dx3, w.dy3, w.dv3, w.dom3)
    _rhs(w.c3, w.s3, _stage(v, w.dv2, half, w.v3), _stage(om, w.dom2, half, w.om3), c, w, k3)
    # Stage 4: a full step with stage 3's rates.
    np.multiply(w.om3, h, out=w.d)
    np.multiply(w.d, w.s3, out=w.c4)
    np.subtract(c1, w.c4, out=w.c4)
    np.multiply(w.d, w.c3, out=w.s4)
    w.s4 += s1
    k4 = (w.dx4, w.dy4, w.dv4, w.dom4)
    _rhs(w.c4, w.s4, _stage(v, w.dv3, h, w.v4), _stage(om, w.dom3, h, w.om4), c, w, k4)
    # Rates of (x, y, θ, v, ω) at the four stages; dθ/dt is the stage's ω.
    rates = (
        (k1[0], k2[0], k3[0], k4[0]),
        (k1[1], k2[1], k3[1], k4[1]),
        (om, w.om2, w.om3, w.om4),
        (k1[2], k2[2], k3[2], k4[2]),
        (k1[3], k2[3], k3[3], k4[3]),
    )
    sixth = h / 6.0
    acc = w.acc
    for i, (r1, r2, r3, r4) in enumerate(rates):
        np.add(r2, r3, out=acc)
        acc *= 2.0
        acc += r1
        acc += r4
        acc *= sixth
        np.add(cols[i], acc, out=out[i])
    return out


def derivatives(  # noqa: PLR0917 - the positional order is the team's fixed interface
    state: Any,
    rudder_rad: Any,
    sail_max_rad: Any,
    wind_speed_mps: Any,
    psi_rad: Any,
    params: BoatParams = BoatParams(),
    *,
    boom_side: Any = None,
) -> Array:
    """The time derivative of the state of N boats, shape (N, 5) (m/s, m/s, rad/s, m/s², rad/s²).

    Args:
        state: shape (N, 5), columns :data:`STATE_COLUMNS`.
        rudder_rad: δr, scalar or (N,), in [-π/2, π/2]; > 0 turns clockwise.
        sail_max_rad: δs_max, scalar or (N,), in [0, π/2].
        wind_speed_mps: true wind speed a >= 0, scalar or (N,).
        psi_rad: direction the true wind blows toward, radians from East CCW, scalar or (N,).
        params: the model's coefficients.
        boom_side: the side the boom keeps when the apparent wind is exactly along the boat's axis
            (+1 starboard, -1 port), scalar or (N,); None = +1.

    Raises:
        InvalidArgumentError: naming the argument for a wrong shape, a non-finite value or a value out of range.
    """
    s = _state("state", state)
    n = s.shape[0]
    c = _coefficients(
        _rudder(rudder_rad, n),
        _sail_max(sail_max_rad, n),
        _wind_speed(wind_speed_mps, n),
        _per_boat("psi_rad", psi_rad, n),
        side=_side(boom_side, n),
        p=params.as_tuple(),
    )
    cols = np.ascontiguousarray(s.T)
    w = Workspace(n)
    out = (np.empty(n), np.empty(n), np.empty(n), np.empty(n))
    _rhs(*cos_sin(cols[THETA]), cols[V], cols[OMEGA], c, w, out)
    return np.stack((out[0], out[1], cols[OMEGA], out[2], out[3]), axis=1)


def step(  # noqa: PLR0917 - the positional order is the team's fixed interface
    state: Any,
    rudder_rad: Any,
    sail_max_rad: Any,
    wind_speed_mps: Any,
    psi_rad: Any,
    dt_s: float,
    params: BoatParams = BoatParams(),
    *,
    boom_side: Any = None,
    max_step_s: float = DEFAULT_MAX_STEP_S,
) -> Array:
    """Advance N boats by ``dt_s`` seconds with inputs and wind held constant; returns a new (N, 5) array.

    The interval is cut into ``ceil(dt_s / h)`` equal RK4 steps with ``h = min(max_step_s, 2 / λ)``, λ the
    fastest decay rate of the boats now (it only bites for boats far faster than the usual ones: see
    :data:`DEFAULT_MAX_STEP_S`). Arguments as in :func:`derivatives`; ``dt_s >= 0`` (0 returns a copy),
    ``max_step_s > 0``.

    Raises:
        InvalidArgumentError: naming the argument, as in :func:`derivatives`, or for a negative ``dt_s``.
    """
    s = _state("state", state)
    n = s.shape[0]
    dt = finite_float("dt_s", dt_s)
    if dt < 0.0:
        raise InvalidArgumentError("dt_s", f"must be >= 0, got {dt!r}")
    h_max = finite_float("max_step_s", max_step_s)
    if h_max <= 0.0:
        raise InvalidArgumentError("max_step_s", f"must be > 0, got {h_max!r}")
    return step_unchecked(
        s,
        _rudder(rudder_rad, n),
        _sail_max(sail_max_rad, n),
        _wind_speed(wind_speed_mps, n),
        _per_boat("psi_rad", psi_rad, n),
        dt,
        params,
        boom_side=_side(boom_side, n),
        max_step_s=h_max,
    )


def step_unchecked(  # noqa: PLR0917 - same order as step
    state: Array,
    rudder_rad: Array | float,
    sail_max_rad: Array | float,
    wind_speed_mps: Array | float,
    psi_rad: Array | float,
    dt_s: float,
    params: BoatParams,
    *,
    boom_side: Array | float,
    max_step_s: float,
    workspace: Workspace | None = None,
) -> Array:
    """:func:`step` without any argument check, for callers that validated everything once already
    (:class:`common.simulation.FleetSimulation` at every step). Inputs are float64 arrays of shape (N,) or
    scalars, ``state`` (N, 5), ``dt_s >= 0``, ``max_step_s > 0``, ``boom_side`` ±1; anything else is undefined.
    ``workspace``: scratch arrays for these N boats, kept by the caller between steps (see :class:`Workspace`);
    None allocates a new one.
    """
    if dt_s == 0.0:
        return state.copy()
    c = _coefficients(
        np.asarray(rudder_rad, dtype=np.float64),
        np.asarray(sail_max_rad, dtype=np.float64),
        np.asarray(wind_speed_mps, dtype=np.float64),
        np.asarray(psi_rad, dtype=np.float64),
        side=np.asarray(boom_side, dtype=np.float64),
        p=params.as_tuple(),
    )
    # Bound the step by the fastest decay rate in the fleet (module constant _STABILITY_HL).
    p = params.as_tuple()
    fastest_v = float(np.max(np.abs(state[:, V]), initial=0.0))
    lam = max(
        float(np.max(c.kv * c.sin_smax + c.rudder_v, initial=0.0)) + 2.0 * p[1] / p[8] * fastest_v,
        p[2] / p[9] * fastest_v,
    )
    h_max = min(max_step_s, _STABILITY_HL / lam) if lam > 0.0 else max_step_s
    count = max(1, math.ceil(dt_s / h_max - 1e-9))
    h = dt_s / count
    n = state.shape[0]
    w = workspace if workspace is not None and workspace.n_boats == n else Workspace(n)
    # Columns contiguous: numpy is several times faster on them than on strided views of an (N, 5) array.
    src, dst = w.cols
    src[...] = state.T
    for _ in range(count):
        _rk4(src, h, c, w, dst)
        src, dst = dst, src
    return np.ascontiguousarray(src.T)


def apparent_wind(state: Any, wind_speed_mps: Any, psi_rad: Any) -> tuple[Array, Array]:
    """Apparent wind of N boats in the boat frame: (speed m/s, direction it blows toward, rad CCW from the bow).

    ``w = (a cos(ψ-θ) - v, a sin(ψ-θ))``; the direction is ``atan2(w_y, w_x)`` in (-π, π] (0 = blowing toward
    the bow, i.e. coming from astern). Raises InvalidArgumentError like :func:`derivatives`.
    """
    s = _state("state", state)
    n = s.shape[0]
    a = _wind_speed(wind_speed_mps, n)
    rel = _per_boat("psi_rad", psi_rad, n) - s[:, THETA]
    wx = a * np.cos(rel) - s[:, V]
    wy = a * np.sin(rel)
    return np.hypot(wx, wy), np.arctan2(wy, wx)


def sail_angle_rad(state: Any, sail_max_rad: Any, wind_speed_mps: Any, psi_rad: Any, *, boom_side: Any = None) -> Array:
    """The boom angle δs actually taken by N boats, radians in (-π, π] (> 0: boom to starboard).

    Slack sheet (``cos ψ_ap + cos δs_max <= 0``): the sail weathervanes, δs = ψ_ap + π wrapped. Tight sheet:
    ``-sign(sin ψ_ap) δs_max``, with ``boom_side`` (default +1) at sin ψ_ap = 0. With no apparent wind at
    all the boom is taken as tight at ``boom_side · δs_max`` (it exerts no force either way).
    Raises InvalidArgumentError like :func:`derivatives`.
    """
    s = _state("state", state)
    n = s.shape[0]
    smax = _sail_max(sail_max_rad, n)
    side = _side(boom_side, n)
    speed, psi_ap = apparent_wind(s, wind_speed_mps, psi_rad)
    tight = (speed == 0.0) | (np.cos(psi_ap) + np.cos(smax) > 0.0)
    wy_sign = np.sign(np.sin(psi_ap))
    tight_angle = np.where(wy_sign == 0.0, side, -wy_sign) * smax
    free = wrap_pi_array_unchecked(psi_ap + math.pi)
    return np.where(tight, tight_angle, free)


def boom_side(state: Any, wind_speed_mps: Any, psi_rad: Any, previous: Any = None) -> Array:
    """The side (+1 starboard, -1 port) of each boat's boom: the leeward side, or ``previous`` when undecided.

    Undecided means the apparent wind is exactly along the boat's axis (or absent). Used to carry the side of
    the boom from one step to the next so that a boat running dead downwind keeps its boom where it was.
    Raises InvalidArgumentError like :func:`derivatives`.
    """
    s = _state("state", state)
    n = s.shape[0]
    prev = _side(previous, n)
    a = _wind_speed(wind_speed_mps, n)
    rel = _per_boat("psi_rad", psi_rad, n) - s[:, THETA]
    wy = a * np.sin(rel)
    return np.where(wy > 0.0, -1.0, np.where(wy < 0.0, 1.0, prev))


def equilibrium(
    true_wind_angle_rad: float,
    wind_speed_mps: float,
    sail_max_rad: float,
    params: BoatParams = BoatParams(),
) -> tuple[float, float]:
    """Steady straight-line sailing: the speed and rudder angle with dv/dt = 0 and dω/dt = 0 at ω = 0.

    Args:
        true_wind_angle_rad: angle between the bow and the direction the true wind comes **from**, in [0, π]
            (0 head to wind, π/2 beam reach, π dead downwind); the wind is taken on the starboard side
            (the mirror image, wind to port, has the same speed and the opposite rudder).
        wind_speed_mps: true wind speed, >= 0.
        sail_max_rad: the mainsheet limit δs_max in [0, π/2].
        params: the model's coefficients.

    Returns:
        (v_mps, rudder_rad): the fastest steady speed and the rudder that cancels the sail's yaw moment
        (``sin 2δr = 2 τ_sail / (p7 p4 v)``); (0.0, 0.0) when the sail gives no drive at any speed. The
        speed is found on a grid of 4000 speeds and refined by bisection to 1e-10 m/s.

    Raises:
        InvalidArgumentError: for an argument out of range, naming it.
    """
    twa = float_in_range("true_wind_angle_rad", true_wind_angle_rad, 0.0, math.pi)
    a = finite_float("wind_speed_mps", wind_speed_mps)
    if a < 0.0:
        raise InvalidArgumentError("wind_speed_mps", "must be >= 0")
    smax = float(_sail_max(sail_max_rad, 1))
    p = params.as_tuple()
    p4, p7, p9 = p[4], p[7], p[9]
    # Heading 0, wind blowing toward ψ = π - twa: it comes from -twa, twa clockwise from the bow (starboard).
    psi = math.pi - twa

    def residual(v: Array) -> tuple[Array, Array]:
        states = np.zeros((v.size, 5))
        states[:, V] = v
        torque = derivatives(states, 0.0, smax, a, psi, params)[:, OMEGA] * p9  # sail moment alone (ω = 0)
        with np.errstate(divide="ignore", invalid="ignore"):
            ratio = np.where(v > 0.0, 2.0 * torque / (p7 * p4 * v), np.where(torque == 0.0, 0.0, np.inf))
        feasible = np.abs(ratio) <= 1.0
        rudder = 0.5 * np.arcsin(np.clip(ratio, -1.0, 1.0))
        dv = derivatives(states, rudder, smax, a, psi, params)[:, V]
        return np.where(feasible, dv, np.nan), rudder

    v_hi = 2.0 * a + 1.0  # the drive is at most p3 (a + v) and the hull drag grows as v²: no root beyond
    grid = np.linspace(0.0, v_hi, 4001)
    dv, _ = residual(grid)
    crossing = np.flatnonzero((dv[:-1] > 0.0) & (dv[1:] <= 0.0))
    if crossing.size == 0:
        return 0.0, 0.0
    lo, hi = float(grid[crossing[-1]]), float(grid[crossing[-1] + 1])
    while hi - lo > 1e-10:
        mid = 0.5 * (lo + hi)
        if residual(np.array([mid]))[0][0] > 0.0:
            lo = mid
        else:
            hi = mid
    v_eq = 0.5 * (lo + hi)
    return v_eq, float(residual(np.array([v_eq]))[1][0])
