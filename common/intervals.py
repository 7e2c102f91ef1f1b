"""Interval arithmetic on numpy arrays with outward rounding (paper Section 4, the interval operations).

An :class:`Interval` holds two float64 arrays of the same shape, ``lo`` and ``hi``; entry ``i`` stands for the
set of reals ``{x : lo[i] <= x <= hi[i]}``. Bounds may be infinite (``-inf`` lower, ``+inf`` upper: unbounded),
but the set is never empty: ``lo <= hi``, ``lo < +inf``, ``hi > -inf``, and no NaN.

The paper's operations (Section 4)::

    [x-, x+] + [y-, y+] = [x- + y-, x+ + y+]
    [x-, x+] - [y-, y+] = [x- - y+, x+ - y-]
    [x-, x+] * [y-, y+] = [min(x-y-, x+y-, x-y+, x+y+), max(...)]

are evaluated in floating point with *outward rounding*: every computed lower bound is rounded toward
``-inf`` and every upper bound toward ``+inf``, so the result always contains the exact real result (the
fundamental theorem of interval analysis survives floating point).

The rounding scheme (numpy has no rounding-mode control): compute each bound with numpy (round to nearest)
together with its exact rounding error by an error-free transformation (Knuth's TwoSum for sums, Dekker's
TwoProduct for products), and step the bound one float outward with ``np.nextafter`` only when the error
points outward. The result is the exactly directed-rounded bound (the tightest float bound), and results
that are exact stay exact: ``[2, 3] * [-1, 2] + [3, 4] = [0, 10]`` as in the paper. Where the error-free
transformation is not reliable (products of magnitude below 2**-960 or above 2**1000, overflow), the bound
is stepped outward unconditionally: round to nearest is within half an ulp, so one step is still sound.

Overflow stays sound: a finite result too large to represent rounds to ``inf`` and the outward step of a
lower bound turns it back into the largest finite float, which is below the exact value; an upper bound
stays ``+inf``. Underflow stays sound: the outward step from a (possibly flushed) tiny result crosses the
subnormal range by one subnormal, which covers the at most half-subnormal absolute error.

**Zero times infinity.** Intervals are sets of reals; an infinite bound means "unbounded", it is not a
member. So ``[0, 0] * [-inf, inf] = {0 * y : y real} = [0, 0]``, and a corner product ``0 * (+-inf)`` is
taken as ``0`` (IEEE would give NaN). ``[0, 1] * [-inf, inf] = [-inf, inf]`` and ``[1, 2] * [3, inf] =
[3, inf]`` follow from the other corners.

The scalar helpers :func:`add_down`, :func:`add_up`, :func:`sub_down`, :func:`sub_up`, :func:`mul_down`,
:func:`mul_up`, :func:`next_down`, :func:`next_up` expose the same directed rounding on plain arrays, and
:func:`mul_bounds` the interval product on raw bound arrays; :mod:`common.collision` uses them for its
per-boat precomputations, :mod:`common.ais.boxes` and the traffic engine for every widening and shift of a box.

**One step outward (the fast variants).** One round-to-nearest operation is within half an ulp of its exact
result, so the float one step outward (``nextafter``) bounds it: :func:`fast_add_down`, :func:`fast_add_up`,
:func:`fast_sub_down`, :func:`fast_sub_up`, :func:`fast_mul_down`, :func:`fast_mul_up`, :func:`fast_div_up`,
:func:`mul_out`, :func:`fast_scale` on arrays, and :func:`step_down`, :func:`step_up`, :func:`sum_up`,
:func:`prod_up` on Python floats. They are one ulp looser than the exact directed rounding (a result that is
exact still moves) and several times cheaper (one ufunc, no error-free transformation, no validation), for the
per-boat hot paths called thousands of times a cycle on small arrays (docs/traffic.md §3.9). Overflow stays
sound (a lower bound that rounded to ``+inf`` steps back to the largest float, an upper one stays ``+inf``), and
so does underflow (one subnormal outward covers the half-subnormal error). The array variants do not enter
``np.errstate`` (it costs more than the operation): call them inside ``np.errstate(over="ignore",
under="ignore")`` where bounds may overflow or underflow, or numpy warns (the result is sound either way).
Unlike the exact helpers they do not define ``0 * inf`` (their operands are finite) and take float arrays or
Python floats, not any array-like (the operators stay numpy's; a list would concatenate). :mod:`common.box`
builds the box operations (grow, shift, hull, meet) on them.

Everything here raises :class:`common.errors.InvalidArgumentError` (a ValueError) naming the argument for
NaN bounds, a lower bound above its upper bound, an empty interval, or shapes that do not broadcast.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from common.errors import InvalidArgumentError

__all__ = [
    "Interval",
    "add",
    "add_down",
    "add_up",
    "contains_zero",
    "fast_add_down",
    "fast_add_up",
    "fast_div_up",
    "fast_mul_down",
    "fast_mul_up",
    "fast_scale",
    "fast_sub_down",
    "fast_sub_up",
    "hull",
    "intersection",
    "mul",
    "mul_bounds",
    "mul_down",
    "mul_down_by",
    "mul_out",
    "mul_up",
    "mul_up_by",
    "neg",
    "next_down",
    "next_up",
    "outward_finite_in_place",
    "overlaps",
    "prod_up",
    "step_down",
    "step_up",
    "sub",
    "sub_down",
    "sub_up",
    "sum_up",
]

Array = NDArray[np.float64]


def _step(x: Array, toward: float) -> Array:
    # Stepping from the largest float to infinity (or across the subnormals) is intended, not an error.
    with np.errstate(over="ignore", under="ignore"):
        return _outward(x, toward)


def next_down(x: ArrayLike) -> Array:
    """The next float toward ``-inf`` of every entry (``+inf`` gives the largest finite float)."""
    return _step(np.asarray(x, dtype=np.float64), -np.inf)


def next_up(x: ArrayLike) -> Array:
    """The next float toward ``+inf`` of every entry (``-inf`` gives the most negative finite float)."""
    return _step(np.asarray(x, dtype=np.float64), np.inf)


def _two_sum(x: Array, y: Array) -> tuple[Array, Array]:
    # Knuth's TwoSum: s = fl(x + y) and e with x + y = s + e exactly, for finite x, y when s does not
    # overflow (addition is exact in the subnormal range, so underflow cannot break it). e is NaN otherwise.
    with np.errstate(over="ignore", invalid="ignore"):
        s = x + y
        y_virtual = s - x
        x_virtual = s - y_virtual
        e = (x - x_virtual) + (y - y_virtual)
    return s, e


def add_down(x: ArrayLike, y: ArrayLike) -> Array:
    """The largest float ``<= x + y`` (exact real sum) for every entry: directed rounding toward ``-inf``.

    When ``x + y`` overflows the result is the largest finite float (still below the exact sum).
    Operands must not be opposite infinities (the sum is undefined).
    """
    xa = np.asarray(x, dtype=np.float64)
    ya = np.asarray(y, dtype=np.float64)
    s, e = _two_sum(xa, ya)
    # e >= 0: s is already below (or at) the exact sum. e < 0 or e NaN (overflow): step down once.
    keep = (e >= 0.0) | np.isinf(xa) | np.isinf(ya)
    return np.where(keep, s, _step(s, -np.inf))


def add_up(x: ArrayLike, y: ArrayLike) -> Array:
    """The smallest float ``>= x + y`` (exact real sum) for every entry; see :func:`add_down`."""
    xa = np.asarray(x, dtype=np.float64)
    ya = np.asarray(y, dtype=np.float64)
    s, e = _two_sum(xa, ya)
    keep = (e <= 0.0) | np.isinf(xa) | np.isinf(ya)
    return np.where(keep, s, _step(s, np.inf))


def sub_down(x: ArrayLike, y: ArrayLike) -> Array:
    """The largest float ``<= x - y`` (exact real difference) for every entry (negation is exact)."""
    return add_down(x, -np.asarray(y, dtype=np.float64))


def sub_up(x: ArrayLike, y: ArrayLike) -> Array:
    """The smallest float ``>= x - y`` (exact real difference) for every entry; see :func:`add_down`."""
    return add_up(x, -np.asarray(y, dtype=np.float64))


_SPLIT = 134217729.0  # 2**27 + 1, Veltkamp's splitting constant for float64
_SPLIT_MAX = 2.0**995  # above this the splitting product may overflow
_PROD_MIN = 2.0**-960  # below this the low-order partial products may underflow (inexact)
_PROD_MAX = 2.0**1000


def _product(x: Array, y: Array) -> tuple[Array, Array, NDArray[np.bool_]]:
    """``(p, e, exact)``: p = fl(x*y) with 0 * inf := 0, e the exact error x*y - p where it is reliable.

    Dekker's TwoProduct (Veltkamp splitting) gives x*y = p + e exactly when nothing overflows or
    underflows; outside the safe magnitudes e is set to NaN so the caller widens by one ulp instead.
    """
    zero = (x == 0.0) | (y == 0.0)
    exact = zero | np.isinf(x) | np.isinf(y)
    with np.errstate(over="ignore", invalid="ignore", under="ignore"):
        p = np.where(zero, 0.0, x * y)
        cx = _SPLIT * x
        x_hi = cx - (cx - x)
        x_lo = x - x_hi
        cy = _SPLIT * y
        y_hi = cy - (cy - y)
        y_lo = y - y_hi
        e = (((x_hi * y_hi - p) + x_hi * y_lo) + x_lo * y_hi) + x_lo * y_lo
        mag = np.abs(p)
        reliable = (np.abs(x) < _SPLIT_MAX) & (np.abs(y) < _SPLIT_MAX) & (mag >= _PROD_MIN) & (mag <= _PROD_MAX)
    e = np.where(exact, 0.0, np.where(reliable, e, np.nan))
    return p, e, exact


def mul_down(x: ArrayLike, y: ArrayLike) -> Array:
    """The largest float ``<= x * y`` (exact real product, with ``0 * inf = 0``) for every entry.

    Tight (directed rounding) for products of magnitude in [2**-960, 2**1000]; outside, one ulp below
    the round-to-nearest product (still a sound bound, possibly one float looser).
    """
    p, e, _ = _product(np.asarray(x, dtype=np.float64), np.asarray(y, dtype=np.float64))
    return np.where(e >= 0.0, p, _step(p, -np.inf))


def mul_up(x: ArrayLike, y: ArrayLike) -> Array:
    """The smallest float ``>= x * y`` (exact real product, with ``0 * inf = 0``); see :func:`mul_down`."""
    p, e, _ = _product(np.asarray(x, dtype=np.float64), np.asarray(y, dtype=np.float64))
    return np.where(e <= 0.0, p, _step(p, np.inf))


def _split(c: float) -> tuple[float, float]:
    # Veltkamp's split of one float, as _product splits every entry: c = hi + lo exactly, 26 bits each.
    cc = _SPLIT * c
    hi = cc - (cc - c)
    return hi, c - hi


def _scaled(x: Array, c: float) -> tuple[Array, Array] | None:
    """``(p, e)`` for ``x * c`` as :func:`_product` gives them (``p`` rounded, ``+0.0`` for a zero product of a
    zero factor; ``e`` its exact error), with ``c`` split once; None where :func:`_product` would not trust
    its error (a factor or product outside its magnitudes, a non-finite entry): the caller then takes it."""
    if not (math.isfinite(c) and abs(c) < _SPLIT_MAX) or x.size == 0:
        return None
    mag = np.abs(x)
    top = float(mag.max())
    least = float(np.min(mag, where=mag > 0.0, initial=math.inf))
    # Products are monotone in |x|: the nonzero ones lie within the rounded extremes' (a margin of 2 each).
    if c == 0.0 or not (
        top < _SPLIT_MAX and top * abs(c) <= _PROD_MAX / 2 and (least == math.inf or least * abs(c) >= 2 * _PROD_MIN)
    ):
        return None
    c_hi, c_lo = _split(c)
    p = x * c + 0.0  # a zero product is +0.0, as _product's (the other floats are unchanged by + 0.0)
    cx = _SPLIT * x
    x_hi = cx - (cx - x)
    x_lo = x - x_hi
    e = (((x_hi * c_hi - p) + x_hi * c_lo) + x_lo * c_hi) + x_lo * c_lo
    return p, e


def mul_down_by(x: Array, c: float) -> Array:
    """:func:`mul_down` of a float64 array and one float, the same floats (the exact directed rounding is
    unique): ``c`` split once, and the magnitudes checked once for the whole array instead of per entry (arrays
    that :func:`mul_down` would not round exactly, or with a non-finite entry, take it)."""
    got = _scaled(x, c)
    if got is None:
        return mul_down(x, c)
    p, e = got
    with np.errstate(over="ignore", under="ignore"):
        return np.where(e >= 0.0, p, _outward(p, -np.inf))


def mul_up_by(x: Array, c: float) -> Array:
    """:func:`mul_up` of a float64 array and one float, the same floats (see :func:`mul_down_by`)."""
    got = _scaled(x, c)
    if got is None:
        return mul_up(x, c)
    p, e = got
    with np.errstate(over="ignore", under="ignore"):
        return np.where(e <= 0.0, p, _outward(p, np.inf))


def mul_bounds(a_lo: ArrayLike, a_hi: ArrayLike, b_lo: ArrayLike, b_hi: ArrayLike) -> tuple[Array, Array]:
    """``[a_lo, a_hi] * [b_lo, b_hi]`` on raw bound arrays (the paper's rule: min and max of the 4 corner
    products), each corner rounded with :func:`mul_down` / :func:`mul_up`: the result contains the exact real
    product. The unchecked form of :func:`mul`, for bounds that are valid by construction; broadcasts."""
    corners = [(x, y) for x in (a_lo, a_hi) for y in (b_lo, b_hi)]
    lo: Array = np.minimum.reduce(np.broadcast_arrays(*(mul_down(x, y) for x, y in corners)))
    hi: Array = np.maximum.reduce(np.broadcast_arrays(*(mul_up(x, y) for x, y in corners)))
    return lo, hi


# ---------------------------------------------------------------------------------------------------------
# One step outward (module docstring): np.nextafter of one round-to-nearest result.

_DOWN, _UP = -np.inf, np.inf
#: From this many entries on, the step is taken on the floats' bits (:func:`_outward`): numpy's nextafter
#: costs ~10-14 ns an entry, ten times an add; below it, its one call is cheaper than the few passes.
FAST_STEP_MIN = 2048
_NEG_ZERO_BITS = np.iinfo(np.int64).min


def _outward(x: Array | float, toward: float) -> Array:
    """``np.nextafter(x, toward)`` for ``toward`` = +-inf, bit for bit (tests/unit/test_intervals.py).

    A float64's bits, read as an int64, are ordered as the floats are for one sign and reversed for the
    other, so the next float toward +inf is ``bits + 1`` for ``+0.0 <= x`` and ``bits - 1`` for ``x <= -0.0``
    (``bits >> 63 | 1`` is that +-1), the next toward -inf the opposite; finite x only, and not the zero that
    crosses the sign (``-0.0`` up, ``+0.0`` down: the smallest subnormal of the other sign); arrays with an
    infinity or a NaN take numpy's nextafter."""
    if type(x) is not np.ndarray or x.dtype != np.float64 or x.size < FAST_STEP_MIN or abs(toward) != np.inf:
        return np.nextafter(x, toward)
    if not np.isfinite(x).all():
        return np.nextafter(x, toward)
    b = x.view(np.int64)
    step = (b >> 63) | 1
    if toward > 0:
        out, cross, to = b + step, _NEG_ZERO_BITS, 1  # -0.0 up: the smallest subnormal, bits 1
    else:
        out, cross, to = b - step, 0, _NEG_ZERO_BITS + 1  # +0.0 down: its negative
    at = b == cross
    if at.any():
        out[at] = to
    return out.view(np.float64)


_INT64_MAX = np.iinfo(np.int64).max


def outward_finite_in_place(x: Array, toward: float) -> Array:
    """``np.nextafter(x, toward)`` for ``toward`` = +-inf, bit for bit, written into ``x`` (returned): for a
    writeable contiguous float64 array whose entries the caller knows to be finite (e.g. sums and products of
    finite inputs bounded far below the largest float), the bit step of :func:`_outward` without its checks
    and temporaries (tests/unit/test_intervals.py). An infinity or a NaN in ``x`` gives a wrong result."""
    b = x.view(np.int64)
    step = b >> 63
    step |= 1  # +-1: the next float away from zero is one step along the bits' sign
    if toward > 0:
        b += step
        wrapped = b == _INT64_MAX  # -0.0 up: the smallest subnormal (bits 1), not the wrapped bits
        if wrapped.any():
            b[wrapped] = 1
    else:
        b -= step
        wrapped = b == -1  # +0.0 down: the smallest negative subnormal
        if wrapped.any():
            b[wrapped] = _NEG_ZERO_BITS + 1
    return x


def fast_add_down(x: Array | float, y: Array | float) -> Array:
    """A float ``<= x + y`` (exact real sum): the rounded sum one step down (one ulp looser than :func:`add_down`)."""
    out: Array = _outward(x + y, _DOWN)
    return out


def fast_add_up(x: Array | float, y: Array | float) -> Array:
    """A float ``>= x + y`` (exact real sum): the rounded sum one step up (see :func:`fast_add_down`)."""
    out: Array = _outward(x + y, _UP)
    return out


def fast_sub_down(x: Array | float, y: Array | float) -> Array:
    """A float ``<= x - y`` (exact real difference), one step below the rounded difference."""
    out: Array = _outward(x - y, _DOWN)
    return out


def fast_sub_up(x: Array | float, y: Array | float) -> Array:
    """A float ``>= x - y`` (exact real difference), one step above the rounded difference."""
    out: Array = _outward(x - y, _UP)
    return out


def fast_mul_down(x: Array | float, y: Array | float) -> Array:
    """A float ``<= x * y`` (exact real product of finite floats), one step below the rounded product."""
    out: Array = _outward(x * y, _DOWN)
    return out


def fast_mul_up(x: Array | float, y: Array | float) -> Array:
    """A float ``>= x * y`` (exact real product of finite floats), one step above the rounded product."""
    out: Array = _outward(x * y, _UP)
    return out


def fast_div_up(x: Array | float, y: Array | float) -> Array:
    """A float ``>= x / y`` (exact real quotient of finite floats, ``y != 0``), one step above the rounded one."""
    out: Array = _outward(x / y, _UP)
    return out


def mul_out(x: Array | float, f: Array | float, direction: int) -> Array:
    """``x * f`` rounded outward one step: down for ``direction`` -1 (``x`` a lower bound), up for +1 (an
    upper bound), so a scaled bound stays a bound (:func:`fast_mul_down`, :func:`fast_mul_up`)."""
    out: Array = _outward(x * f, direction * np.inf)
    return out


def fast_scale(lo: Array | float, hi: Array | float, c: Array | float) -> tuple[Array, Array]:
    """``[lo, hi] * c`` for a real (point) ``c`` of any sign, rounded outward one step: ``(lower, upper)``."""
    p, q = lo * c, hi * c
    return _outward(np.minimum(p, q), _DOWN), _outward(np.maximum(p, q), _UP)


def step_down(x: float) -> float:
    """The float below ``x``: below the exact result of the one round-to-nearest operation that gave ``x``."""
    return math.nextafter(x, -math.inf)


def step_up(x: float) -> float:
    """The float above ``x``: above the exact result of the one round-to-nearest operation that gave ``x``."""
    return math.nextafter(x, math.inf)


def sum_up(*terms: float) -> float:
    """An upper bound of the exact sum of floats, left to right (each partial sum rounded up one step)."""
    out = terms[0]
    for x in terms[1:]:
        out = math.nextafter(out + x, math.inf)
    return out


def prod_up(*factors: float) -> float:
    """An upper bound of the exact product of **non-negative** floats (each partial product rounded up one
    step; with a negative factor the running upper bound would turn into a lower one). A zero factor gives 0
    (exact) even when the partial product before it overflowed to ``inf``."""
    if 0.0 in factors:
        return 0.0
    out = factors[0]
    for f in factors[1:]:
        out = math.nextafter(out * f, math.inf)
    return out


def _as_bounds(name: str, value: ArrayLike) -> Array:
    try:
        arr = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError):
        raise InvalidArgumentError(name, "expected an array of real numbers") from None
    return arr


def _first_index(mask: NDArray[np.bool_]) -> tuple[int, ...]:
    return tuple(int(i) for i in np.argwhere(mask)[0])


class Interval:
    """An array of closed real intervals ``[lo, hi]`` (float64, read-only), with outward-rounded arithmetic.

    Args:
        lo: lower bounds (any array-like of reals; ``-inf`` allowed).
        hi: upper bounds, broadcast against ``lo``; omitted means the point interval ``[lo, lo]``.
        name: the argument name used in error messages.

    Raises:
        InvalidArgumentError: naming ``name``, for non-numeric input, NaN, ``lo > hi``, an empty interval
            (``lo = +inf`` or ``hi = -inf``), or shapes of ``lo`` and ``hi`` that do not broadcast.

    Operators ``+``, ``-`` (binary and unary) and ``*`` accept another Interval or a real array-like (taken
    as point intervals) and broadcast like numpy.
    """

    __slots__ = ("_hi", "_lo")
    _lo: Array
    _hi: Array

    def __init__(self, lo: ArrayLike, hi: ArrayLike | None = None, *, name: str = "interval") -> None:
        lo_a = _as_bounds(name, lo)
        hi_a = lo_a if hi is None else _as_bounds(name, hi)
        try:
            lo_b, hi_b = np.broadcast_arrays(lo_a, hi_a)
        except ValueError:
            raise InvalidArgumentError(
                name, f"lower bounds of shape {lo_a.shape} and upper bounds of shape {hi_a.shape} do not broadcast"
            ) from None
        for label, arr in (("lower", lo_b), ("upper", hi_b)):
            nan = np.isnan(arr)
            if nan.any():
                raise InvalidArgumentError(name, f"{label} bound is NaN at index {_first_index(nan)}")
        bad = lo_b > hi_b
        if bad.any():
            i = _first_index(bad)
            raise InvalidArgumentError(
                name, f"lower bound {float(lo_b[i])!r} exceeds upper bound {float(hi_b[i])!r} at index {i}"
            )
        empty = (lo_b == np.inf) | (hi_b == -np.inf)
        if empty.any():
            raise InvalidArgumentError(name, f"empty interval (a bound of +inf/-inf) at index {_first_index(empty)}")
        self._set(lo_b, hi_b)

    def _set(self, lo: Array, hi: Array) -> None:
        lo_c = np.array(lo, dtype=np.float64)  # own contiguous copies, then freeze them
        hi_c = np.array(hi, dtype=np.float64)
        lo_c.setflags(write=False)
        hi_c.setflags(write=False)
        object.__setattr__(self, "_lo", lo_c)
        object.__setattr__(self, "_hi", hi_c)

    @classmethod
    def _trusted(cls, lo: Array, hi: Array) -> Interval:
        # Results of the sound operations below satisfy the invariants by construction: skip validation.
        out = cls.__new__(cls)
        out._set(*np.broadcast_arrays(lo, hi))
        return out

    @classmethod
    def from_box(cls, box: ArrayLike, *, name: str = "box") -> Interval:
        """The interval of a box array of shape ``(..., 2)``: ``[..., 0]`` lower, ``[..., 1]`` upper bound."""
        arr = _as_bounds(name, box)
        if arr.ndim < 1 or arr.shape[-1] != 2:
            raise InvalidArgumentError(name, f"expected a trailing dimension of 2 (lower, upper), got {arr.shape}")
        return cls(arr[..., 0], arr[..., 1], name=name)

    @property
    def lo(self) -> Array:
        """Lower bounds (read-only float64 array)."""
        return self._lo

    @property
    def hi(self) -> Array:
        """Upper bounds (read-only float64 array)."""
        return self._hi

    @property
    def shape(self) -> tuple[int, ...]:
        return tuple(self._lo.shape)

    def to_box(self) -> Array:
        """The box array of shape ``(..., 2)`` (a new writable array)."""
        return np.stack([self._lo, self._hi], axis=-1)

    def __getitem__(self, key: Any) -> Interval:
        return Interval._trusted(self._lo[key], self._hi[key])

    def __repr__(self) -> str:
        if self._lo.ndim == 0:
            return f"Interval([{float(self._lo)!r}, {float(self._hi)!r}])"
        return f"Interval(lo={self._lo!r}, hi={self._hi!r})"

    def __setattr__(self, key: str, value: object) -> None:
        raise AttributeError("Interval is immutable")

    def __add__(self, other: Interval | ArrayLike) -> Interval:
        return add(self, other)

    def __radd__(self, other: ArrayLike) -> Interval:
        return add(other, self)

    def __sub__(self, other: Interval | ArrayLike) -> Interval:
        return sub(self, other)

    def __rsub__(self, other: ArrayLike) -> Interval:
        return sub(other, self)

    def __mul__(self, other: Interval | ArrayLike) -> Interval:
        return mul(self, other)

    def __rmul__(self, other: ArrayLike) -> Interval:
        return mul(other, self)

    def __neg__(self) -> Interval:
        return neg(self)


def _coerce(value: Interval | ArrayLike, name: str) -> Interval:
    if isinstance(value, Interval):
        return value
    return Interval(value, name=name)


def _check_broadcast(a: Interval, b: Interval) -> None:
    try:
        np.broadcast_shapes(a.shape, b.shape)
    except ValueError:
        raise InvalidArgumentError("b", f"shape {b.shape} does not broadcast against {a.shape}") from None


def neg(a: Interval | ArrayLike) -> Interval:
    """``-[a] = [-a+, -a-]`` (exact: negation never rounds)."""
    ia = _coerce(a, "a")
    return Interval._trusted(-ia.hi, -ia.lo)


def add(a: Interval | ArrayLike, b: Interval | ArrayLike) -> Interval:
    """``[a] + [b] = [a- + b-, a+ + b+]``, outward rounded. Real array-likes are point intervals."""
    ia, ib = _coerce(a, "a"), _coerce(b, "b")
    _check_broadcast(ia, ib)
    return Interval._trusted(add_down(ia.lo, ib.lo), add_up(ia.hi, ib.hi))


def sub(a: Interval | ArrayLike, b: Interval | ArrayLike) -> Interval:
    """``[a] - [b] = [a- - b+, a+ - b-]``, outward rounded (negation is exact, so this is ``a + (-b)``)."""
    ia, ib = _coerce(a, "a"), _coerce(b, "b")
    _check_broadcast(ia, ib)
    return Interval._trusted(add_down(ia.lo, -ib.hi), add_up(ia.hi, -ib.lo))


def mul(a: Interval | ArrayLike, b: Interval | ArrayLike) -> Interval:
    """``[a] * [b]`` = hull of the four corner products, outward rounded; ``0 * inf`` corners count as 0."""
    ia, ib = _coerce(a, "a"), _coerce(b, "b")
    _check_broadcast(ia, ib)
    return Interval._trusted(*mul_bounds(ia.lo, ia.hi, ib.lo, ib.hi))


def contains_zero(a: Interval) -> NDArray[np.bool_]:
    """``0 in [a]`` for every entry (``-0.0`` counts as zero)."""
    return (a.lo <= 0.0) & (a.hi >= 0.0)


def hull(a: Interval | ArrayLike, b: Interval | ArrayLike) -> Interval:
    """The smallest interval containing both (exact: min/max never round)."""
    ia, ib = _coerce(a, "a"), _coerce(b, "b")
    _check_broadcast(ia, ib)
    return Interval._trusted(np.minimum(ia.lo, ib.lo), np.maximum(ia.hi, ib.hi))


def overlaps(a: Interval | ArrayLike, b: Interval | ArrayLike) -> NDArray[np.bool_]:
    """Whether the intersection of ``[a]`` and ``[b]`` is non-empty, for every entry (touching counts)."""
    ia, ib = _coerce(a, "a"), _coerce(b, "b")
    _check_broadcast(ia, ib)
    return (ia.lo <= ib.hi) & (ib.lo <= ia.hi)


def intersection(a: Interval | ArrayLike, b: Interval | ArrayLike) -> Interval:
    """``[a] ∩ [b] = [max(a-, b-), min(a+, b+)]`` (exact).

    Raises:
        InvalidArgumentError: naming ``b`` when some entry of the intersection is empty; test with
            :func:`overlaps` first to mask such entries.
    """
    ia, ib = _coerce(a, "a"), _coerce(b, "b")
    _check_broadcast(ia, ib)
    lo = np.maximum(ia.lo, ib.lo)
    hi = np.minimum(ia.hi, ib.hi)
    empty = lo > hi
    if empty.any():
        raise InvalidArgumentError("b", f"does not meet a: empty intersection at index {_first_index(empty)}")
    return Interval._trusted(lo, hi)
