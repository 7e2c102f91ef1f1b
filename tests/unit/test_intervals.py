"""Outward-rounded interval arithmetic against exact rational arithmetic (fractions.Fraction)."""

from __future__ import annotations

import math
from fractions import Fraction

import numpy as np
import pytest
from hypothesis import example, given
from hypothesis import strategies as st

from common.errors import InvalidArgumentError
from common.intervals import (
    Interval,
    add,
    add_down,
    add_up,
    contains_zero,
    fast_add_down,
    fast_add_up,
    fast_div_up,
    fast_mul_down,
    fast_mul_up,
    fast_scale,
    fast_sub_down,
    fast_sub_up,
    hull,
    intersection,
    mul,
    mul_bounds,
    mul_down,
    mul_down_by,
    mul_out,
    mul_up,
    mul_up_by,
    neg,
    next_down,
    next_up,
    overlaps,
    prod_up,
    step_down,
    step_up,
    sub,
    sum_up,
)

MAX = float(np.finfo(np.float64).max)
TINY = 5e-324  # smallest subnormal
INF = math.inf

# Every finite float, subnormals and the largest magnitudes included.
finite = st.floats(allow_nan=False, allow_infinity=False)
# Magnitudes where TwoProduct is reliable, so the product bounds are the tightest floats.
moderate = st.floats(min_value=-1e140, max_value=1e140, allow_nan=False).filter(lambda x: x == 0 or abs(x) > 1e-140)


def pair(x: float, y: float) -> Interval:
    return Interval(min(x, y), max(x, y))


def largest_float_below(q: Fraction) -> float:
    """The largest float (or -inf) <= q, exact."""
    if q >= Fraction(MAX):
        return MAX
    if q < -Fraction(MAX):
        return -INF
    x = float(q)
    while Fraction(x) > q:
        x = math.nextafter(x, -INF)
    while Fraction(math.nextafter(x, INF)) <= q:
        x = math.nextafter(x, INF)
    return x


def smallest_float_above(q: Fraction) -> float:
    return -largest_float_below(-q)


def check_enclosure(result: Interval, exact_lo: Fraction, exact_hi: Fraction, *, tight: bool) -> None:
    lo, hi = float(result.lo), float(result.hi)
    assert lo == -INF or Fraction(lo) <= exact_lo, (lo, exact_lo)
    assert hi == INF or Fraction(hi) >= exact_hi, (hi, exact_hi)
    if tight:
        # The exactly directed-rounded bound: the tightest float enclosure (infinite only on overflow).
        assert lo == largest_float_below(exact_lo)
        assert hi == smallest_float_above(exact_hi)


# ------------------------------------------------------------------------------------------ arithmetic


@given(finite, finite, finite, finite)
@example(0.0, -0.0, -0.0, 0.0)
@example(MAX, MAX, MAX, MAX)  # overflow: [MAX, inf]
@example(-MAX, -MAX, -MAX, -MAX)
@example(TINY, TINY, -TINY, TINY)
@example(0.1, 0.2, 0.3, 0.7)
@example(1e308, 1.5e308, -1e-320, 3.0)
def test_add_sub_enclose_and_are_tight(x1: float, x2: float, y1: float, y2: float) -> None:
    a, b = pair(x1, x2), pair(y1, y2)
    alo, ahi, blo, bhi = (Fraction(float(v)) for v in (a.lo, a.hi, b.lo, b.hi))
    check_enclosure(add(a, b), alo + blo, ahi + bhi, tight=True)
    check_enclosure(sub(a, b), alo - bhi, ahi - blo, tight=True)
    check_enclosure(a + b, alo + blo, ahi + bhi, tight=True)
    check_enclosure(a - b, alo - bhi, ahi - blo, tight=True)


@given(finite, finite, finite, finite)
@example(0.0, 0.0, -MAX, MAX)
@example(-0.0, 0.0, 1.0, 2.0)
@example(TINY, TINY, 0.5, 0.5)  # underflow: the exact 2.5e-324 is not a float
@example(1e-200, 1e-200, 1e-200, 1e-200)
@example(MAX, MAX, 2.0, 2.0)  # overflow
@example(1e300, 1e300, -1e300, -1e300)
@example(2.0, 3.0, -1.0, 2.0)
def test_mul_encloses_every_corner(x1: float, x2: float, y1: float, y2: float) -> None:
    a, b = pair(x1, x2), pair(y1, y2)
    corners = [Fraction(float(p)) * Fraction(float(q)) for p in (a.lo, a.hi) for q in (b.lo, b.hi)]
    check_enclosure(mul(a, b), min(corners), max(corners), tight=False)
    # Never looser than one float outward of the tightest bound.
    r = mul(a, b)
    lo_best, hi_best = largest_float_below(min(corners)), smallest_float_above(max(corners))
    assert float(r.lo) in (lo_best, math.nextafter(lo_best, -INF))
    assert float(r.hi) in (hi_best, math.nextafter(hi_best, INF))


@given(moderate, moderate, moderate, moderate)
@example(3.0, 3.0, 7.0, 7.0)
@example(0.1, 0.1, 0.1, 0.1)
def test_mul_is_tight_at_moderate_magnitudes(x1: float, x2: float, y1: float, y2: float) -> None:
    a, b = pair(x1, x2), pair(y1, y2)
    corners = [Fraction(float(p)) * Fraction(float(q)) for p in (a.lo, a.hi) for q in (b.lo, b.hi)]
    check_enclosure(a * b, min(corners), max(corners), tight=True)


@given(finite, finite, finite, finite, st.floats(0, 1), st.floats(0, 1))
def test_points_inside_map_inside(x1: float, x2: float, y1: float, y2: float, fa: float, fb: float) -> None:
    """The fundamental theorem: x in [a], y in [b] implies x op y in [a] op [b], for points strictly inside."""
    a, b = pair(x1, x2), pair(y1, y2)
    alo, ahi, blo, bhi = (Fraction(float(v)) for v in (a.lo, a.hi, b.lo, b.hi))
    x = alo + (ahi - alo) * Fraction(fa)
    y = blo + (bhi - blo) * Fraction(fb)
    for result, value in ((a + b, x + y), (a - b, x - y), (a * b, x * y)):
        assert float(result.lo) == -INF or Fraction(float(result.lo)) <= value
        assert float(result.hi) == INF or Fraction(float(result.hi)) >= value


def test_paper_example_is_exact() -> None:
    # Section 4: [2, 3] * [-1, 2] + [3, 4] = [-3, 6] + [3, 4] = [0, 10]; exact operations are not widened.
    r = Interval(2, 3) * Interval(-1, 2) + Interval(3, 4)
    assert (float(r.lo), float(r.hi)) == (0.0, 10.0)


def test_inexact_sum_is_widened_outward() -> None:
    r = Interval(0.1) + Interval(0.2)
    assert Fraction(float(r.lo)) < Fraction(0.1) + Fraction(0.2) < Fraction(float(r.hi))
    assert float(r.hi) == math.nextafter(float(r.lo), INF)  # one float wide: the tightest enclosure


@pytest.mark.parametrize(
    ("a", "b", "expected"),
    [
        ((0.0, 0.0), (-INF, INF), (0.0, 0.0)),  # 0 * inf := 0: intervals are sets of reals
        ((-0.0, 0.0), (-INF, INF), (0.0, 0.0)),
        ((0.0, 1.0), (-INF, INF), (-INF, INF)),
        ((1.0, 2.0), (3.0, INF), (3.0, INF)),
        ((-INF, -1.0), (-INF, -1.0), (1.0, INF)),
        ((-INF, 2.0), (0.0, 0.0), (0.0, 0.0)),
        ((-2.0, 3.0), (-INF, 0.0), (-INF, INF)),
        ((MAX, MAX), (2.0, 2.0), (MAX, INF)),  # overflow: the lower bound stays finite and below
    ],
)
def test_mul_infinities(a: tuple[float, float], b: tuple[float, float], expected: tuple[float, float]) -> None:
    r = Interval(*a) * Interval(*b)
    assert (float(r.lo), float(r.hi)) == expected
    r2 = Interval(*b) * Interval(*a)
    assert (float(r2.lo), float(r2.hi)) == expected


def test_add_infinities_and_zero() -> None:
    r = Interval(-INF, 5.0) + Interval(1.0, 2.0)
    assert (float(r.lo), float(r.hi)) == (-INF, 7.0)
    r = Interval(0.0) + Interval(-0.0)
    assert (float(r.lo), float(r.hi)) == (0.0, 0.0)
    r = Interval(-INF, INF) - Interval(-INF, INF)
    assert (float(r.lo), float(r.hi)) == (-INF, INF)
    r = Interval(MAX) + Interval(MAX)
    assert (float(r.lo), float(r.hi)) == (MAX, INF)
    r = Interval(-MAX) - Interval(MAX)  # overflows downward: the upper bound stays finite and above
    assert (float(r.lo), float(r.hi)) == (-INF, -MAX)


def test_scalars_and_broadcasting() -> None:
    a = Interval(np.array([[1.0], [2.0]]), np.array([[3.0], [4.0]]))
    b = Interval(np.array([0.0, 10.0, -1.0]), np.array([0.0, 20.0, 1.0]))
    r = a * b
    assert r.shape == (2, 3)
    np.testing.assert_array_equal(r.lo, [[0.0, 10.0, -3.0], [0.0, 20.0, -4.0]])
    np.testing.assert_array_equal(r.hi, [[0.0, 60.0, 3.0], [0.0, 80.0, 4.0]])
    s = 2.0 * a - 1.0
    np.testing.assert_array_equal(s.lo, [[1.0], [3.0]])
    np.testing.assert_array_equal(s.hi, [[5.0], [7.0]])
    n = neg(a)
    np.testing.assert_array_equal(n.lo, [[-3.0], [-4.0]])
    assert (1.0 + a)[0].shape == (1,)
    np.testing.assert_array_equal((5.0 - a).hi, [[4.0], [3.0]])


def test_directed_helpers_against_fractions() -> None:
    rng = np.random.default_rng(7)
    bits = rng.integers(0, 2**63, size=3000, dtype=np.uint64).view(np.float64)
    special = np.array([0.0, -0.0, TINY, -TINY, 2.2250738585072014e-308, MAX, -MAX, 1.0, 0.1, 3.0, 1e-310])
    x = np.concatenate([bits[np.isfinite(bits)], special])
    y = np.concatenate([rng.permutation(x[: x.size - special.size]), special[::-1]])
    with np.errstate(all="ignore"):
        results = (add_down(x, y), add_up(x, y), mul_down(x, y), mul_up(x, y))
    for i in range(x.size):
        s = Fraction(float(x[i])) + Fraction(float(y[i]))
        p = Fraction(float(x[i])) * Fraction(float(y[i]))
        for value, exact, below in ((results[0][i], s, True), (results[1][i], s, False)):
            assert value == largest_float_below(exact) if below else value == smallest_float_above(exact)
        lo, hi = float(results[2][i]), float(results[3][i])
        assert lo == -INF or Fraction(lo) <= p
        assert hi == INF or Fraction(hi) >= p


def test_next_down_up() -> None:
    np.testing.assert_array_equal(next_down([0.0, INF, 1.0]), [-TINY, MAX, math.nextafter(1.0, -INF)])
    np.testing.assert_array_equal(next_up([-0.0, -INF, -1.0]), [TINY, -MAX, math.nextafter(-1.0, INF)])


@given(*(st.floats(-100, 100) for _ in range(4)))
@example(0.0, 0.0, -1.0, 2.0)
@example(-3.0, -1.0, -2.0, -1.0)
def test_mul_bounds_is_the_range_of_products(a1: float, a2: float, b1: float, b2: float) -> None:
    alo, ahi, blo, bhi = min(a1, a2), max(a1, a2), min(b1, b2), max(b1, b2)
    lo, hi = mul_bounds(alo, ahi, blo, bhi)
    grid = np.outer(np.linspace(alo, ahi, 41), np.linspace(blo, bhi, 41))
    assert lo <= grid.min() + 1e-9
    assert grid.max() <= hi + 1e-9
    assert lo == pytest.approx(grid.min(), abs=1e-9)
    assert hi == pytest.approx(grid.max(), abs=1e-9)


@given(finite, finite, finite, finite)
@example(0.1, 0.2, 0.3, 0.7)
@example(-1e300, 1e300, 1e10, 1e10)  # overflow both ways
@example(TINY, TINY, 0.5, 0.5)
def test_mul_bounds_encloses_the_exact_product_like_mul(x1: float, x2: float, y1: float, y2: float) -> None:
    (a0, a1), (b0, b1) = sorted((x1, x2)), sorted((y1, y2))
    with np.errstate(all="ignore"):
        lo, hi = mul_bounds(np.array([a0]), np.array([a1]), b0, b1)
    corners = [Fraction(p) * Fraction(q) for p in (a0, a1) for q in (b0, b1)]
    check_enclosure(Interval(lo[0], hi[0]), min(corners), max(corners), tight=False)
    r = mul(Interval(a0, a1), Interval(b0, b1))
    assert (float(lo[0]), float(hi[0])) == (float(r.lo), float(r.hi))


# ------------------------------------------------------------------------------ one step outward (fast)


def _below(value: float, exact: Fraction) -> bool:
    return value == -INF or Fraction(value) <= exact


def _above(value: float, exact: Fraction) -> bool:
    return value == INF or Fraction(value) >= exact


def _one_step_looser(value: float, tight: float, toward: float) -> bool:
    # The fast variants step once from round-to-nearest: at most one float beyond the tightest bound.
    return value in (tight, math.nextafter(tight, toward), math.nextafter(math.nextafter(tight, toward), toward))


@given(finite, finite)
@example(0.1, 0.2)
@example(MAX, MAX)  # the sum overflows: the lower bound steps back from inf
@example(-MAX, -MAX)
@example(TINY, -TINY)
@example(1.0, 2.0**-60)
def test_fast_sums_and_differences_enclose_the_exact_ones(x: float, y: float) -> None:
    with np.errstate(all="ignore"):
        lo_s, hi_s = float(fast_add_down(x, y)), float(fast_add_up(x, y))
        lo_d, hi_d = float(fast_sub_down(x, y)), float(fast_sub_up(x, y))
    s, d = Fraction(x) + Fraction(y), Fraction(x) - Fraction(y)
    assert _below(lo_s, s)
    assert _above(hi_s, s)
    assert _below(lo_d, d)
    assert _above(hi_d, d)
    if abs(s) < Fraction(MAX):
        assert _one_step_looser(lo_s, largest_float_below(s), -INF)
        assert _one_step_looser(hi_s, smallest_float_above(s), INF)


@given(finite, finite)
@example(0.1, 0.3)
@example(MAX, 2.0)
@example(-MAX, 2.0)
@example(TINY, 0.5)  # underflow: the exact product is half a subnormal
@example(-TINY, 0.5)
@example(1e-200, 1e-200)
def test_fast_products_enclose_the_exact_one(x: float, y: float) -> None:
    with np.errstate(all="ignore"):
        lo, hi = float(fast_mul_down(x, y)), float(fast_mul_up(x, y))
        out_lo, out_hi = float(mul_out(x, y, -1)), float(mul_out(x, y, 1))
    p = Fraction(x) * Fraction(y)
    assert _below(lo, p)
    assert _above(hi, p)
    assert (out_lo, out_hi) == (lo, hi)


@given(finite, finite.filter(lambda y: y != 0.0))
@example(1.0, 3.0)
@example(35.0, 120.0)
@example(MAX, 0.5)  # overflow: +inf is an upper bound
@example(TINY, 3.0)  # underflow
def test_fast_div_up_bounds_the_exact_quotient(x: float, y: float) -> None:
    with np.errstate(all="ignore"):
        q = float(fast_div_up(x, y))
    assert _above(q, Fraction(x) / Fraction(y))


@given(finite, finite, finite)
@example(1.0, 3.0, -0.1)
@example(-MAX, MAX, 2.0)
@example(-1.0, 2.0, 0.0)
def test_fast_scale_encloses_the_exact_interval_times_a_real(x1: float, x2: float, c: float) -> None:
    lo_in, hi_in = sorted((x1, x2))
    with np.errstate(all="ignore"):
        lo, hi = fast_scale(lo_in, hi_in, c)
    ends = [Fraction(lo_in) * Fraction(c), Fraction(hi_in) * Fraction(c)]
    assert _below(float(lo), min(ends))
    assert _above(float(hi), max(ends))


@given(finite, finite)
@example(100.3, 0.1)
@example(TINY, -TINY)
def test_scalar_steps_bound_one_rounded_operation(x: float, y: float) -> None:
    # x - y rounded to nearest, then one step each way: around the exact difference.
    d = x - y
    if math.isinf(d):
        return
    exact = Fraction(x) - Fraction(y)
    assert _below(step_down(d), exact)
    assert _above(step_up(d), exact)


@given(st.lists(st.floats(0, 1e300), min_size=1, max_size=6))
@example([0.1, 0.2, 0.3])
@example([1e300, 1e300])  # overflow: +inf is an upper bound
@example([TINY, 0.5, 0.5])
@example([6.088303039599161e16, 2.9526998297717313e291, 0.0])  # overflow, then a zero factor: 0, not NaN
def test_sum_up_and_prod_up_bound_the_exact_chains(xs: list[float]) -> None:
    exact_p, exact_s = Fraction(1), Fraction(0)
    for x in xs:
        exact_p *= Fraction(x)
        exact_s += Fraction(x)
    assert _above(prod_up(*xs), exact_p)
    assert _above(sum_up(*xs), exact_s)


@given(st.lists(finite, min_size=1, max_size=6))
@example([0.1, -0.3, 0.2])
def test_sum_up_bounds_sums_of_any_sign(xs: list[float]) -> None:
    exact = sum((Fraction(x) for x in xs), Fraction(0))
    total = sum_up(*xs)
    assert not math.isnan(total)
    assert _above(total, exact)


# ------------------------------------------------------------------------------------------ set operations


def test_hull_intersection_overlaps_contains_zero() -> None:
    a = Interval([0.0, 5.0, -1.0], [1.0, 6.0, 1.0])
    b = Interval([1.0, 7.0, 0.0], [2.0, 8.0, 0.0])
    h = hull(a, b)
    np.testing.assert_array_equal(h.lo, [0.0, 5.0, -1.0])
    np.testing.assert_array_equal(h.hi, [2.0, 8.0, 1.0])
    np.testing.assert_array_equal(overlaps(a, b), [True, False, True])  # touching at 1.0 counts
    np.testing.assert_array_equal(contains_zero(a), [True, False, True])
    np.testing.assert_array_equal(contains_zero(Interval(-0.0, -0.0)), True)
    i = intersection(a[np.array([0, 2])], b[np.array([0, 2])])
    np.testing.assert_array_equal(i.lo, [1.0, 0.0])
    np.testing.assert_array_equal(i.hi, [1.0, 0.0])
    with pytest.raises(InvalidArgumentError, match="empty intersection at index \\(1,\\)") as err:
        intersection(a, b)
    assert err.value.argument == "b"


# ------------------------------------------------------------------------------------------ validation


@pytest.mark.parametrize(
    ("lo", "hi", "match"),
    [
        (math.nan, 1.0, "lower bound is NaN"),
        (0.0, [1.0, math.nan], "upper bound is NaN at index \\(1,\\)"),
        (2.0, 1.0, "lower bound 2.0 exceeds upper bound 1.0"),
        (INF, INF, "empty interval"),
        (-INF, -INF, "empty interval"),
        ([1.0, 2.0], [1.0, 2.0, 3.0], "do not broadcast"),
        ("x", 1.0, "expected an array of real numbers"),
    ],
)
def test_constructor_rejects_bad_bounds(lo: object, hi: object, match: str) -> None:
    with pytest.raises(InvalidArgumentError, match=match) as err:
        Interval(lo, hi, name="speed")  # type: ignore[arg-type]
    assert err.value.argument == "speed"
    assert isinstance(err.value, ValueError)


def test_operands_are_validated_and_named() -> None:
    with pytest.raises(InvalidArgumentError) as err:
        add(Interval(1.0), math.nan)
    assert err.value.argument == "b"
    with pytest.raises(InvalidArgumentError) as err:
        mul(Interval([1.0, 2.0]), Interval([1.0, 2.0, 3.0]))
    assert err.value.argument == "b"
    with pytest.raises(InvalidArgumentError) as err:
        Interval.from_box([1.0, 2.0, 3.0], name="box_m")
    assert err.value.argument == "box_m"


def test_from_box_to_box_and_immutability() -> None:
    box = np.array([[[0.0, 1.0], [2.0, 3.0]]])
    a = Interval.from_box(box)
    assert a.shape == (1, 2)
    np.testing.assert_array_equal(a.to_box(), box)
    with pytest.raises(ValueError, match="read-only"):
        a.lo[0, 0] = 5.0
    with pytest.raises(AttributeError):
        a.lo = np.zeros(1)  # type: ignore[misc]
    assert repr(Interval(1.0, 2.0)) == "Interval([1.0, 2.0])"


# -- the one-step rounding on the floats' bits (intervals._outward, arrays of FAST_STEP_MIN entries or more) --
_TINY, _NORMAL, _BIG = 5e-324, 2.2250738585072014e-308, 1.7976931348623157e308
_EDGES = np.array([0.0, -0.0, _TINY, -_TINY, _NORMAL, -_NORMAL, 1.0, -1.0, _BIG, -_BIG, np.inf, -np.inf, np.nan])


def _same_bits(a: np.ndarray, b: np.ndarray) -> bool:
    return bool(np.all((a.view(np.int64) == b.view(np.int64)) | (np.isnan(a) & np.isnan(b))))


@given(seed=st.integers(0, 2**32 - 1), edge=st.sampled_from([None, *range(len(_EDGES))]))
@example(seed=0, edge=1)  # -0.0 (crosses the sign going up)
@example(seed=0, edge=0)  # +0.0 (crosses it going down)
@example(seed=0, edge=10)  # +inf
def test_next_up_and_down_of_large_arrays_are_numpys_nextafter_bit_for_bit(seed: int, edge: int | None) -> None:
    from common.intervals import FAST_STEP_MIN

    rng = np.random.default_rng(seed)
    n = FAST_STEP_MIN + int(rng.integers(0, 3000))
    kind = seed % 3
    if kind == 0:  # any bit pattern: NaNs, infinities, subnormals, both zeros
        x = rng.integers(np.iinfo(np.int64).min, np.iinfo(np.int64).max, n, dtype=np.int64).view(np.float64)
    elif kind == 1:  # finite values of every magnitude (the bit path)
        x = rng.normal(size=n) * np.exp2(rng.integers(-1074, 1000, n).astype(np.float64))
    else:  # coordinates and speeds (the engine's)
        x = rng.normal(0.0, 1e5, n)
    if edge is not None:
        x[int(rng.integers(0, n))] = _EDGES[edge]
    with np.errstate(all="ignore"):
        assert _same_bits(next_up(x), np.nextafter(x, np.inf))
        assert _same_bits(next_down(x), np.nextafter(x, -np.inf))


@given(seed=st.integers(0, 2**32 - 1))
def test_fast_variants_of_large_arrays_step_as_numpys_nextafter(seed: int) -> None:
    from common.intervals import (
        FAST_STEP_MIN,
        fast_add_down,
        fast_add_up,
        fast_div_up,
        fast_mul_down,
        fast_mul_up,
        fast_scale,
        fast_sub_down,
        fast_sub_up,
        mul_out,
    )

    rng = np.random.default_rng(seed)
    n = FAST_STEP_MIN + int(rng.integers(0, 3000))
    x, y = rng.normal(0.0, 1e4, n), rng.normal(0.0, 10.0, n)
    y[int(rng.integers(0, n))] = -x[0]  # an exact zero (+0.0: crosses the sign going down)
    up, down = np.inf, -np.inf
    with np.errstate(all="ignore"):
        pairs = [
            (fast_add_down(x, y), np.nextafter(x + y, down)),
            (fast_add_up(x, y), np.nextafter(x + y, up)),
            (fast_sub_down(x, y), np.nextafter(x - y, down)),
            (fast_sub_up(x, y), np.nextafter(x - y, up)),
            (fast_mul_down(x, y), np.nextafter(x * y, down)),
            (fast_mul_up(x, y), np.nextafter(x * y, up)),
            (fast_div_up(x, y), np.nextafter(x / y, up)),
            (mul_out(x, y, -1), np.nextafter(x * y, down)),
            (mul_out(x, y, 1), np.nextafter(x * y, up)),
            (fast_scale(x, x + 1.0, -2.5)[0], np.nextafter(np.minimum(x * -2.5, (x + 1.0) * -2.5), down)),
            (fast_scale(x, x + 1.0, -2.5)[1], np.nextafter(np.maximum(x * -2.5, (x + 1.0) * -2.5), up)),
        ]
    for got, want in pairs:
        assert _same_bits(got, want)


_ENTRY = st.one_of(
    moderate,
    finite,
    st.sampled_from([0.0, -0.0, TINY, -TINY, 2.0**-960, 2.0**-1000, 2.0**994, 2.0**996, MAX, INF, -INF, math.nan]),
)
_FACTOR = st.one_of(
    moderate,
    st.sampled_from([0.0, -0.0, 1.0000000000000002, 0.99330562, 1.0067, -3.0, 2.0**-500, 2.0**600, TINY, MAX, INF]),
)


@given(st.lists(_ENTRY, min_size=1, max_size=40), _FACTOR, st.sampled_from([1, 3000]))
@example([0.0, -0.0, 3.0], -2.0, 1)  # zero products are +0.0, as mul_up's
@example([1e-300, 5.0], 1e-300, 1)  # a product below the trusted magnitudes: mul_up itself
def test_mul_by_one_float_is_mul_down_and_mul_up_and_holds_the_exact_product(
    xs: list[float], c: float, reps: int
) -> None:
    """mul_down_by and mul_up_by (one factor split once, the magnitudes checked once) give mul_down's and
    mul_up's floats, bit for bit, on arrays short and long (the bit-stepping path), and those bound the exact
    rational product (tightly where the magnitudes are trusted)."""
    x = np.array(xs * reps)
    with np.errstate(all="ignore"):
        lo, hi = mul_down_by(x, c), mul_up_by(x, c)
        want_lo, want_hi = mul_down(x, c), mul_up(x, c)
    assert lo.tobytes() == want_lo.tobytes()
    assert hi.tobytes() == want_hi.tobytes()
    for v, a, b in zip(xs, lo.tolist(), hi.tolist(), strict=False):
        if not (math.isfinite(v) and math.isfinite(c)):
            continue
        exact = Fraction(v) * Fraction(c)
        assert a == -INF or Fraction(a) <= exact
        assert b == INF or Fraction(b) >= exact
        if max(abs(v), abs(c)) < 2.0**990 and (v == 0.0 or c == 0.0 or 2.0**-900 < abs(v * c) < 2.0**900):
            assert a == largest_float_below(exact)
            assert b == smallest_float_above(exact)


_FINITE_EDGES = _EDGES[np.isfinite(_EDGES)]


@given(seed=st.integers(0, 2**32 - 1), size=st.sampled_from([1, 7, 2048, 5000]))
@example(seed=0, size=1)
def test_the_in_place_step_of_finite_arrays_is_numpys_nextafter_bit_for_bit(seed: int, size: int) -> None:
    """intervals.outward_finite_in_place (window_starts' steps): numpy's nextafter toward +-inf, bit for bit, on
    finite values of every magnitude, both zeros, the subnormals' and the normals' edges and the largest float
    (stepped up to +inf, as nextafter does), written into the array it is given."""
    from common.intervals import outward_finite_in_place

    rng = np.random.default_rng(seed)
    x = rng.normal(size=size) * np.exp2(rng.integers(-1074, 1000, size).astype(np.float64))
    x[rng.integers(0, size, max(1, size // 10))] = rng.choice(_FINITE_EDGES, max(1, size // 10))
    for toward in (np.inf, -np.inf):
        with np.errstate(all="ignore"):
            want = np.nextafter(x, toward)
        work = x.copy()
        got = outward_finite_in_place(work, toward)
        assert got is work
        assert _same_bits(got, want)
