"""The one angle wrap (common.frames): (-pi, pi], checked against exact rational arithmetic, with pinned edges."""

from __future__ import annotations

import math
from fractions import Fraction

import numpy as np
import pytest
from hypothesis import example, given
from hypothesis import strategies as st

from common.errors import InvalidArgumentError
from common.frames import wrap_pi, wrap_pi_array_unchecked, wrap_pi_unchecked

TWO_PI = Fraction(2.0 * math.pi)
PI = Fraction(math.pi)


def reference(angle: float) -> float:
    """IEEE remainder by the float 2 pi, exactly (round-half-even quotient), -pi folded onto +pi."""
    x = Fraction(angle)
    q = x / TWO_PI
    n = round(q)  # Fraction.__round__ rounds half to even, as IEEE remainder does
    r = x - n * TWO_PI
    if r <= -PI:
        r += TWO_PI
    out = float(r)
    return math.pi if out <= -math.pi else out


EDGES = [math.pi, -math.pi, 0.0, -0.0, 3 * math.pi, -3 * math.pi, 2 * math.pi, -2 * math.pi, 1e-300, -1e-300]


@pytest.mark.parametrize("angle", EDGES)
def test_edges(angle: float) -> None:
    out = wrap_pi_unchecked(angle)
    assert -math.pi < out <= math.pi
    assert out == reference(angle)
    assert wrap_pi(angle) == out


def test_pi_and_minus_pi_both_give_pi() -> None:
    assert wrap_pi_unchecked(math.pi) == math.pi
    assert wrap_pi_unchecked(-math.pi) == math.pi
    assert wrap_pi_array_unchecked(np.array([math.pi, -math.pi])).tolist() == [math.pi, math.pi]


def test_zero_keeps_its_value() -> None:
    assert wrap_pi_unchecked(-0.0) == 0.0
    assert wrap_pi_array_unchecked(np.array([-0.0, 0.0])).tolist() == [0.0, 0.0]


def test_nan_passes_through_unchecked_and_is_refused_checked() -> None:
    assert math.isnan(wrap_pi_unchecked(math.nan))
    assert np.isnan(wrap_pi_array_unchecked(np.array([math.nan]))).all()
    for bad in (math.nan, math.inf, -math.inf):
        with pytest.raises(InvalidArgumentError, match="angle_rad"):
            wrap_pi(bad)
        with pytest.raises(InvalidArgumentError, match="angle_rad"):
            wrap_pi(np.array([0.0, bad]))


@given(st.floats(min_value=-1e9, max_value=1e9, allow_nan=False))
@example(math.pi)
@example(-math.pi)
@example(-0.0)
@example(math.nextafter(-math.pi, 0.0))
@example(math.nextafter(-math.pi, -4.0))
@example(math.nextafter(math.pi, 4.0))
def test_scalar_is_the_exact_remainder(angle: float) -> None:
    out = wrap_pi_unchecked(angle)
    assert -math.pi < out <= math.pi
    assert out == reference(angle)


@given(st.floats(min_value=-1e6, max_value=1e6, allow_nan=False))
@example(math.nextafter(-math.pi, 0.0))
@example(math.nextafter(math.pi, 4.0))
def test_array_agrees_with_scalar_on_the_circle(angle: float) -> None:
    out = float(wrap_pi_array_unchecked(np.array([angle]))[0])
    assert -math.pi < out <= math.pi
    # angle + pi rounds once: the two differ by at most a few ulps of |angle| + pi, measured around the circle.
    diff = abs(out - wrap_pi_unchecked(angle))
    tol = 4 * math.ulp(abs(angle) + math.pi)
    assert min(diff, 2 * math.pi - diff) <= tol
