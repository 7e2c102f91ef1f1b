"""The line-following controller of the sailboat robot Vaimos (Jaulin & Le Bars, Section 2), flat Earth.

Frame (docs/contract.md §1): positions in metres, x East, y North; angles in radians from East, counter-clockwise;
``theta`` the heading, ``psi`` the direction the wind blows **toward**; rudder > 0 turns the boat clockwise
(theta decreases); the sail command is the mainsheet limit ``sail_max`` in [0, pi/2].

The algorithm, each step re-derived because the printed paper lost signs (see docs/controller.md)::

    1   e      = det(u, m - a),  u = (b - a)/|b - a|,  det(u, v) = u1 v2 - u2 v1     (> 0: m left of a->b)
    2   if |e| > r/2: q = sign(e)                                  (hysteresis of the favoured tack)
    3   phi    = atan2(u2, u1)       (Python order: atan2(y, x); the angle of b - a from East)
    4   theta* = phi - (2 gamma_inf / pi) atan((e + z)/r)          (z = 0 unless the integrator runs)
    5-6 close-hauled if cos(psi - theta*) + cos(zeta) < 0  or  (|e| < r and cos(psi - phi) + cos(zeta) < 0)
    7   then theta_bar = pi + psi - q zeta
    8   else theta_bar = theta*
    10  if cos(theta - theta_bar) >= 0: rudder = rudder_max sin(theta - theta_bar)
    11  else rudder = rudder_max sign(sin(theta - theta_bar)),  sign(0) := +1
    12  sail_max = (pi/2) (cos(psi - theta_bar) + 1)/2

Why q = +1 must pick ``pi + psi - zeta`` (Step 7): the wind comes from ``psi + pi``; the two close-hauled
headings are ``psi + pi -+ zeta``. With q = +1 the boat was last seen more than r/2 left of the line (e > 0), so
it must head to the right of the upwind direction, i.e. the smaller angle ``psi + pi - zeta``; then the
velocity's component along the right normal of the line is positive and e decreases. Step 2 keeps q = +1 until
e < -r/2, so the boat keeps this tack 25 m (r/2) past the line, as the paper's text says.

``sign(0)`` in Step 11 happens only when theta - theta_bar is exactly pi (the boat points exactly opposite to
the wanted course). We turn clockwise (+rudder_max) rather than returning a zero rudder, which would keep the
boat on the wrong course in a noise-free model.

Two paths give the same numbers (a property test checks it): a scalar path using :mod:`math` only (a few
microseconds per call), and a numpy path for N boats at once.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, overload

import numpy as np
from numpy.typing import ArrayLike, NDArray

from common.errors import DegenerateLineError, InvalidArgumentError
from common.frames import wrap_pi_unchecked
from common.validate import finite_array, finite_float

__all__ = ["ControllerParams", "Decision", "decide", "follow_line", "line_error", "steer"]

Array = NDArray[np.float64]
IntArray = NDArray[np.int64]

_PI = math.pi
_HALF_PI = 0.5 * math.pi
_QUARTER_PI = 0.25 * math.pi
_TWO_PI = 2.0 * math.pi

# Types that the scalar fast path takes as they are (bool is deliberately absent: True is not a number here).
_REALS = frozenset({float, int, np.float64})
_INTS = frozenset({int, np.int64})


@dataclass(frozen=True, kw_only=True)
class ControllerParams:
    """Parameters of the controller (the paper's Section 2 values are the defaults, docs/contract.md §2).

    Attributes:
        r: cutoff distance in metres (> 0): the boat should stay within r of the line; also the hysteresis
            half-width r/2 of Step 2 and the radius of the keep-close-hauled band of Step 6.
        rudder_max: largest rudder angle in radians, in (0, pi/2].
        gamma_inf: incidence angle far from the line in radians, in (0, pi/2].
        zeta: close-hauled angle in radians, in (0, pi): headings within zeta of the wind's origin are
            not sailable.
        integrator_gain: alpha of the paper's Remark in 1/s (>= 0); 0 switches the integrator off. Used by
            :class:`common.follower.LineFollower`; :func:`follow_line` is stateless and never integrates.

    Raises:
        InvalidArgumentError: naming the field, for a value that is not finite or out of range.
    """

    r: float = 50.0
    rudder_max: float = math.pi / 4
    gamma_inf: float = math.pi / 4
    zeta: float = math.pi / 3
    integrator_gain: float = 0.0

    def __post_init__(self) -> None:
        r = finite_float("r", self.r)
        if r <= 0.0:
            raise InvalidArgumentError("r", f"must be > 0 metres, got {r!r}")
        rudder_max = finite_float("rudder_max", self.rudder_max)
        if not 0.0 < rudder_max <= _HALF_PI:
            raise InvalidArgumentError("rudder_max", f"must lie in (0, pi/2], got {rudder_max!r}")
        gamma_inf = finite_float("gamma_inf", self.gamma_inf)
        if not 0.0 < gamma_inf <= _HALF_PI:
            raise InvalidArgumentError("gamma_inf", f"must lie in (0, pi/2], got {gamma_inf!r}")
        zeta = finite_float("zeta", self.zeta)
        if not 0.0 < zeta < _PI:
            raise InvalidArgumentError("zeta", f"must lie in (0, pi), got {zeta!r}")
        gain = finite_float("integrator_gain", self.integrator_gain)
        if gain < 0.0:
            raise InvalidArgumentError("integrator_gain", f"must be >= 0 per second, got {gain!r}")
        # Store plain floats so that numpy scalars or ints given by a caller never leak into the arithmetic.
        for name, value in (
            ("r", r),
            ("rudder_max", rudder_max),
            ("gamma_inf", gamma_inf),
            ("zeta", zeta),
            ("integrator_gain", gain),
        ):
            object.__setattr__(self, name, value)


_DEFAULT_PARAMS = ControllerParams()


@dataclass(frozen=True, slots=True)
class Decision:
    """What the controller decided for one boat.

    Attributes:
        rudder_rad: rudder angle in radians, in [-rudder_max, rudder_max]; > 0 turns clockwise.
        sail_max_rad: mainsheet limit in radians, in [0, pi/2].
        q: the favoured tack after Step 2, +1 or -1.
        theta_bar_rad: the course the boat steers to (Step 7 or 8), radians from East CCW, in (-pi, pi].
        close_hauled: True when Steps 5-6 chose the close-hauled course.
    """

    rudder_rad: float
    sail_max_rad: float
    q: int
    theta_bar_rad: float
    close_hauled: bool


def _decide_core(  # noqa: PLR0917 - private hot path, positional for speed
    e: float, phi: float, theta: float, psi: float, q: int, p: ControllerParams, z: float, band: float = -1.0
) -> tuple[float, float, int, float, bool]:
    """Steps 2 and 4-12 on validated floats; returns (rudder, sail_max, q, theta_bar (unwrapped), close).

    ``band`` is the hysteresis half-width of Step 2 in metres; negative means the paper's r/2.
    """
    r = p.r
    half = 0.5 * r if band < 0.0 else band
    # Step 2: far enough from the line (beyond r/2), the favoured tack follows the side we are on.
    if e > half:
        q = 1
    elif e < -half:
        q = -1
    # Step 4 (with the Remark's integrator): the nominal course, attracted to the line.
    theta_star = phi - (2.0 * p.gamma_inf / _PI) * math.atan((e + z) / r)
    cos_zeta = math.cos(p.zeta)
    # Steps 5-6: theta* inside the no-go zone, or the line itself upwind and we are near it (keep close hauled).
    close = math.cos(psi - theta_star) + cos_zeta < 0.0 or (abs(e) < r and math.cos(psi - phi) + cos_zeta < 0.0)
    # Step 7 / 8.
    theta_bar = _PI + psi - q * p.zeta if close else theta_star
    # Steps 10-11: four-quarter rudder; proportional when heading within 90 degrees, bang-bang otherwise.
    # Step 12: the cardioid: 0 wind ahead, pi/4 wind abeam, pi/2 wind astern.
    rudder, sail = _steer_core(theta, theta_bar, psi, p)
    return rudder, sail, q, theta_bar, close


def _steer_core(theta: float, theta_bar: float, psi: float, p: ControllerParams) -> tuple[float, float]:
    """Steps 10-12 on floats: (rudder, sail_max) that steer heading theta to the course theta_bar."""
    d = theta - theta_bar
    s = math.sin(d)
    if math.cos(d) >= 0.0:  # noqa: SIM108 - keeps the paper's two steps apart
        rudder = p.rudder_max * s
    else:  # sign(0) := +1, see the module docstring
        rudder = p.rudder_max if s >= 0.0 else -p.rudder_max
    return rudder, _QUARTER_PI * (math.cos(psi - theta_bar) + 1.0)


def steer(
    theta_rad: float, theta_bar_rad: float, psi_rad: float, params: ControllerParams = _DEFAULT_PARAMS
) -> tuple[float, float]:
    """Steps 10-12 alone: ``(rudder_rad, sail_max_rad)`` steering heading theta to a chosen course theta_bar.

    For callers that choose the course themselves (the follower's tack guard and escape from irons); the
    four-quarter rudder and the cardioid sheet are exactly those of :func:`decide`.

    Raises:
        InvalidArgumentError: naming the argument, for a non-finite value.
    """
    return _steer_core(
        finite_float("theta_rad", theta_rad),
        finite_float("theta_bar_rad", theta_bar_rad),
        finite_float("psi_rad", psi_rad),
        params,
    )


def _check_q(q: object) -> int:
    if isinstance(q, bool) or not isinstance(q, int | float | np.integer | np.floating):
        raise InvalidArgumentError("q", f"expected +1 or -1, got {type(q).__name__}")
    if q == 1:
        return 1
    if q == -1:
        return -1
    raise InvalidArgumentError("q", f"must be +1 or -1, got {q!r}")


def decide(  # noqa: PLR0917 - positional in the paper's order, as follow_line (docs/contract.md §2)
    e_m: float,
    phi_rad: float,
    theta_rad: float,
    psi_rad: float,
    q: int,
    params: ControllerParams = _DEFAULT_PARAMS,
    z_m: float = 0.0,
) -> Decision:
    """Steps 2 and 4-12 of the paper's algorithm for one boat, given the line error and the line angle.

    Shared by the flat (:func:`follow_line`) and the geodetic controller, which compute ``e`` and ``phi``
    differently (Steps 1 and 3).

    Args:
        e_m: cross-track distance in metres, > 0 when the boat is left of a->b.
        phi_rad: angle of the line a->b in radians from East, counter-clockwise.
        theta_rad: heading in radians from East, counter-clockwise.
        psi_rad: direction the wind blows toward, radians from East, counter-clockwise.
        q: the favoured tack before Step 2, +1 or -1.
        params: the controller's parameters.
        z_m: integrator value in metres (the paper's Remark): theta* uses e + z. 0 without the integrator.

    Raises:
        InvalidArgumentError: naming the argument, for a non-finite number or a q other than +1/-1.
    """
    e = finite_float("e_m", e_m)
    phi = finite_float("phi_rad", phi_rad)
    theta = finite_float("theta_rad", theta_rad)
    psi = finite_float("psi_rad", psi_rad)
    z = finite_float("z_m", z_m)
    qq = _check_q(q)
    rudder, sail, q_out, theta_bar, close = _decide_core(e, phi, theta, psi, qq, params, z)
    return Decision(
        rudder_rad=rudder, sail_max_rad=sail, q=q_out, theta_bar_rad=wrap_pi_unchecked(theta_bar), close_hauled=close
    )


def _line_error_scalar(  # noqa: PLR0917 - private hot path
    mx: float, my: float, ax: float, ay: float, bx: float, by: float
) -> tuple[float, float]:
    """Steps 1 and 3 on floats already known finite; raises for a degenerate or overflowing line."""
    dx = bx - ax
    dy = by - ay
    # sqrt(dx^2 + dy^2) rather than hypot: the batch path uses the same expression (same rounding).
    norm = math.sqrt(dx * dx + dy * dy)
    if norm == 0.0:  # a == b, or |b - a| < 1e-154 m whose square underflows: no usable direction either way
        raise DegenerateLineError("b", "coincides with a: the line a->b has no direction")
    if not math.isfinite(norm):
        raise InvalidArgumentError("b", "too far from a: the length of b - a overflows")
    # Step 1: det(u, m - a) with u = (b - a)/|b - a|; dividing once at the end keeps batch and scalar identical.
    e = (dx * (my - ay) - dy * (mx - ax)) / norm
    if not math.isfinite(e):
        raise InvalidArgumentError("m", "too far from the line: the cross-track distance overflows")
    # Step 3: the angle of b - a from East; Python's atan2 takes (y, x), the paper's atan2(u1, u2) is misleading.
    return e, math.atan2(dy, dx)


def line_error(m: ArrayLike, a: ArrayLike, b: ArrayLike) -> tuple[float, float]:
    """Steps 1 and 3 for one boat: ``(e_m, phi_rad)`` of point m for the line a->b in the flat frame.

    e_m is the signed distance in metres from m to the line (> 0 left of a->b); phi_rad the angle of b - a
    from East, counter-clockwise, in (-pi, pi].

    Raises:
        InvalidArgumentError: naming the argument for a non-finite value or a shape other than (2,).
        DegenerateLineError: if a == b.
    """
    mx, my = _point("m", m)
    ax, ay = _point("a", a)
    bx, by = _point("b", b)
    return _line_error_scalar(mx, my, ax, ay, bx, by)


def _point(name: str, value: Any) -> tuple[float, float]:
    arr = finite_array(name, value, last_dims=(2,))
    if arr.ndim != 1:
        raise InvalidArgumentError(name, f"expected shape (2,), got shape {arr.shape}")
    return float(arr[0]), float(arr[1])


def _follow_line_scalar(  # noqa: PLR0917 - private hot path
    mx: float,
    my: float,
    theta: float,
    psi: float,
    ax: float,
    ay: float,
    bx: float,
    by: float,
    q: int,
    params: ControllerParams,
) -> tuple[float, float, int]:
    e, phi = _line_error_scalar(mx, my, ax, ay, bx, by)
    rudder, sail, q_out, _, _ = _decide_core(e, phi, theta, psi, q, params, 0.0)
    return rudder, sail, q_out


def _finite(name: str, value: Any, *, point: bool) -> Array:
    """``value`` as float64 with shape (), (N,) or (2,), (N, 2); every entry finite, or InvalidArgumentError."""
    if isinstance(value, np.ndarray) and value.dtype == np.float64:
        arr = value
    else:
        try:
            arr = np.asarray(value, dtype=np.float64)
        except (TypeError, ValueError, OverflowError):
            raise InvalidArgumentError(name, "expected an array of real numbers (float64)") from None
    if point and (arr.ndim not in {1, 2} or arr.shape[-1] != 2):
        raise InvalidArgumentError(name, f"expected shape (2,) or (N, 2), got shape {arr.shape}")
    if not point and arr.ndim > 1:
        raise InvalidArgumentError(name, f"expected shape () or (N,), got shape {arr.shape}")
    # One summing pass: NaN and inf propagate into the sum. A finite array whose sum overflows takes the slow,
    # exact check, which also names the first bad entry.
    with np.errstate(over="ignore", invalid="ignore"):
        total = float(np.sum(arr))
    if not math.isfinite(total):
        finite_array(name, arr)
    return arr


def _q_array(q: Any) -> IntArray:
    if isinstance(q, bool):
        raise InvalidArgumentError("q", "expected +1 or -1, got bool")
    try:
        arr = np.asarray(q)
    except (TypeError, ValueError):
        raise InvalidArgumentError("q", "expected +1/-1 or an array of them") from None
    if arr.dtype == np.bool_ or not (np.issubdtype(arr.dtype, np.integer) or np.issubdtype(arr.dtype, np.floating)):
        raise InvalidArgumentError("q", f"expected +1/-1 values, got dtype {arr.dtype}")
    if arr.ndim > 1:
        raise InvalidArgumentError("q", f"expected shape () or (N,), got shape {arr.shape}")
    ok = np.abs(arr) == 1
    if np.all(ok):
        return arr.astype(np.int64, copy=False)
    bad = tuple(np.argwhere(~ok)[0]) if arr.ndim else ()
    where = f" at index {bad}" if arr.ndim else ""
    raise InvalidArgumentError("q", f"must be +1 or -1, got {arr[bad]!r}{where}")


def _follow_line_general(  # noqa: PLR0917 - mirrors follow_line
    m: Any, theta: Any, psi: Any, a: Any, b: Any, q: Any, params: ControllerParams
) -> tuple[Any, Any, Any]:
    """Validate everything with names, then run the scalar core or the numpy batch."""
    if not isinstance(params, ControllerParams):
        raise InvalidArgumentError("params", f"expected ControllerParams, got {type(params).__name__}")
    m_arr = _finite("m", m, point=True)
    a_arr = _finite("a", a, point=True)
    b_arr = _finite("b", b, point=True)
    theta_arr = _finite("theta", theta, point=False)
    psi_arr = _finite("psi", psi, point=False)
    q_arr = _q_array(q)
    sizes: dict[str, int] = {}
    for name, arr, point in (
        ("m", m_arr, True),
        ("a", a_arr, True),
        ("b", b_arr, True),
        ("theta", theta_arr, False),
        ("psi", psi_arr, False),
        ("q", q_arr, False),
    ):
        if arr.ndim == (2 if point else 1):
            sizes[name] = int(arr.shape[0])
    if not sizes:
        return _follow_line_scalar(
            float(m_arr[0]),
            float(m_arr[1]),
            float(theta_arr),
            float(psi_arr),
            float(a_arr[0]),
            float(a_arr[1]),
            float(b_arr[0]),
            float(b_arr[1]),
            int(q_arr),
            params,
        )
    first_name, n = next(iter(sizes.items()))
    for name, size in sizes.items():
        if size != n:
            raise InvalidArgumentError(name, f"has {size} boats but {first_name} has {n}")
    if "a" in sizes or "b" in sizes:
        zero = np.flatnonzero((a_arr[..., 0] == b_arr[..., 0]) & (a_arr[..., 1] == b_arr[..., 1]))
        if zero.size:
            raise DegenerateLineError("b", f"coincides with a at index {int(zero[0])}: the line has no direction")
    elif a_arr[0] == b_arr[0] and a_arr[1] == b_arr[1]:
        raise DegenerateLineError("b", "coincides with a: the line a->b has no direction")
    rudder = np.empty(n)
    sail = np.empty(n)
    q_out = np.empty(n, dtype=np.int64)
    # Work through blocks that keep every temporary in the CPU cache: about twice as fast as one pass at
    # N = 100 000, where each temporary (800 kB) would stream through main memory.
    step = _BLOCK
    for i in range(0, n, step):
        j = min(n, i + step)
        _follow_line_block(
            m_arr[i:j] if "m" in sizes else m_arr,
            theta_arr[i:j] if "theta" in sizes else theta_arr,
            psi_arr[i:j] if "psi" in sizes else psi_arr,
            a_arr[i:j] if "a" in sizes else a_arr,
            b_arr[i:j] if "b" in sizes else b_arr,
            q_arr[i:j] if "q" in sizes else q_arr,
            params,
            (rudder[i:j], sail[i:j], q_out[i:j]),
        )
    return rudder, sail, q_out


_BLOCK = 8192


def _follow_line_block(  # noqa: PLR0917 - private, positional for speed
    m: Array,
    theta: Array,
    psi: Array,
    a: Array,
    b: Array,
    q: IntArray,
    p: ControllerParams,
    out: tuple[Array, Array, IntArray],
) -> None:
    """The steps of :func:`_decide_core`, elementwise on a block of boats, in half-angle form; writes ``out``.

    With t = tan(x/2): cos x = (1 - t^2)/(1 + t^2) and sin x = 2t/(1 + t^2). numpy's float64 ``tan`` is SIMD
    (about 2 ns per element on this machine) while ``sin``/``cos`` call libm (about 23 ns), hence:

    - Steps 5-6: cos x + cos(zeta) < 0  <=>  t^2 > (1 + cos zeta)/(1 - cos zeta) = cot^2(zeta/2).
    - Steps 10-11: cos d >= 0 <=> |t| <= 1, where the rudder is rudder_max 2t/(1 + t^2); for |t| > 1 it is
      rudder_max sign(t). Both are rudder_max 2u/(1 + u^2) with u = clip(t, -1, 1): one formula, no branch.
    - Step 12 on the nominal course: (pi/4)(1 + cos x) = (pi/2)/(1 + t^2) with t from Step 5; on the
      close-hauled course psi - theta_bar = q zeta - pi, so the sail is (pi/4)(1 - cos zeta).

    Choices between two values use exact 0/1 blends (``s*x + (1-s)*y``) rather than ``np.where``, which is
    slow on mixed masks. The results differ from the scalar path by rounding only (a property test bounds it).
    """
    rudder_out, sail_out, q_out = out
    dx = b[..., 0] - a[..., 0]
    dy = b[..., 1] - a[..., 1]
    with np.errstate(over="ignore", invalid="ignore"):
        norm = np.sqrt(dx * dx + dy * dy)
    if np.any(norm == 0.0):  # a == b was rejected before; this is |b - a| < 1e-154 m, whose square underflows
        raise DegenerateLineError("b", "so close to a that the line a->b has no usable direction")
    with np.errstate(over="ignore", invalid="ignore"):
        e = (dx * (m[..., 1] - a[..., 1]) - dy * (m[..., 0] - a[..., 0])) / norm  # Step 1
        total = float(np.sum(e))
    if not math.isfinite(total) and not np.all(np.isfinite(e)):
        if not np.all(np.isfinite(norm)):
            raise InvalidArgumentError("b", "too far from a: the length of b - a overflows")
        raise InvalidArgumentError("m", "too far from the line: the cross-track distance overflows")
    phi = np.arctan2(dy, dx)  # Step 3, atan2(y, x); scalar-shaped when the line is shared
    r = p.r
    cos_zeta = math.cos(p.zeta)
    cot2_half_zeta = (1.0 + cos_zeta) / (1.0 - cos_zeta)
    # Step 2: q = sign(e) where |e| > r/2 (exact arithmetic on the values -1, 0, 1).
    abs_e = np.abs(e)
    far = abs_e > 0.5 * r
    q_new = q + far * (np.sign(e) - q)
    # Step 4, halved: theta*/2.
    half_star = 0.5 * phi - (p.gamma_inf / _PI) * np.arctan(e / r)
    half_psi = 0.5 * psi
    # Steps 5-6.
    t_star = np.tan(half_psi - half_star)
    t_star2 = t_star * t_star
    t_line = np.tan(half_psi - 0.5 * phi)
    close = (t_star2 > cot2_half_zeta) | ((abs_e < r) & (t_line * t_line > cot2_half_zeta))
    sel = close.astype(np.float64)
    keep = 1.0 - sel
    # Steps 7-8, halved: theta_bar/2 = pi/2 + psi/2 - q zeta/2 when close hauled.
    half_bar = sel * ((0.5 * _PI + half_psi) - q_new * (0.5 * p.zeta)) + keep * half_star
    # Steps 10-11.
    u = np.clip(np.tan(0.5 * theta - half_bar), -1.0, 1.0)
    # 2u/(1 + u^2) can round one ulp above 1 near |u| = 1: clip to the range the scalar path (sin) respects.
    np.clip((2.0 * p.rudder_max) * u / (1.0 + u * u), -p.rudder_max, p.rudder_max, out=rudder_out)
    # Step 12.
    np.add(sel * (_QUARTER_PI * (1.0 - cos_zeta)), keep * (_HALF_PI / (1.0 + t_star2)), out=sail_out)
    q_out[...] = q_new


@overload
def follow_line(
    m: tuple[float, float],
    theta: float,
    psi: float,
    a: tuple[float, float],
    b: tuple[float, float],
    q: int,
    params: ControllerParams = ...,
) -> tuple[float, float, int]: ...
@overload
def follow_line(
    m: ArrayLike,
    theta: ArrayLike,
    psi: ArrayLike,
    a: ArrayLike,
    b: ArrayLike,
    q: ArrayLike,
    params: ControllerParams = ...,
) -> tuple[Any, Any, Any]: ...
def follow_line(  # noqa: PLR0917 - docs/contract.md §2
    m: Any,
    theta: Any,
    psi: Any,
    a: Any,
    b: Any,
    q: Any,
    params: ControllerParams = _DEFAULT_PARAMS,
) -> tuple[Any, Any, Any]:
    """One call of the paper's Section 2 controller: ``rudder, sail_max, q = follow_line(m, theta, psi, a, b, q)``.

    docs/contract.md §2. Pure: the tack variable q is passed in and returned; nothing is remembered between calls.

    Args:
        m: boat position (x East, y North) in metres: shape (2,) or (N, 2).
        theta: heading, radians from East counter-clockwise: a float or shape (N,).
        psi: direction the wind blows toward, radians from East counter-clockwise: a float or shape (N,).
        a, b: the line a->b to follow, metres: shape (2,) (shared by every boat) or (N, 2).
        q: the favoured tack, +1 or -1: an int or shape (N,).
        params: controller parameters; the integrator (``integrator_gain``) needs state and is ignored here.

    Returns:
        ``(rudder_rad, sail_max_rad, q)``: floats and an int when every input is scalar-shaped, arrays of
        shape (N,) (float64, float64, int64) as soon as one argument carries N boats. rudder > 0 turns the
        boat clockwise, rudder in [-rudder_max, rudder_max]; sail_max in [0, pi/2].

    Raises:
        InvalidArgumentError: naming the argument, for NaN/inf, a wrong shape, mismatched N, q not in {-1, +1}.
        DegenerateLineError: naming ``b``, when a == b (for any boat).
    """
    # Fast path for plain scalars (the per-boat service loop): math only, minimal checks. Anything unusual,
    # including every error, goes through the general path, which names the offending argument.
    try:
        mx, my = m
        ax, ay = a
        bx, by = b
        fast = (
            type(mx) in _REALS
            and type(my) in _REALS
            and type(ax) in _REALS
            and type(ay) in _REALS
            and type(bx) in _REALS
            and type(by) in _REALS
            and type(theta) in _REALS
            and type(psi) in _REALS
            and type(q) in _INTS
            and q in (1, -1)
            and type(params) is ControllerParams
            and math.isfinite(mx)
            and math.isfinite(my)
            and math.isfinite(ax)
            and math.isfinite(ay)
            and math.isfinite(bx)
            and math.isfinite(by)
            and math.isfinite(theta)
            and math.isfinite(psi)
        )
    except (TypeError, ValueError, OverflowError):  # not a pair, or an int too large for a float
        fast = False
    if fast:
        return _follow_line_scalar(
            float(mx),
            float(my),
            float(theta),
            float(psi),
            float(ax),
            float(ay),
            float(bx),
            float(by),
            int(q),
            params,
        )
    return _follow_line_general(m, theta, psi, a, b, q, params)
