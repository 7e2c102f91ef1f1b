"""The one set of angle wraps (common.frames): wrap_pi* in (-pi, pi], wrap_360 in [0, 360), wrap_lon_deg in
[-180, 180); each checked against exact rational arithmetic, the array forms equal to the scalar ones, and the
modules that wrap angles (geodesy, sailboat, instruments, encounters) landing in the same ranges."""

from __future__ import annotations

import math
from fractions import Fraction

import numpy as np
import pytest
from hypothesis import example, given
from hypothesis import strategies as st

from common import geodesy
from common.errors import InvalidArgumentError
from common.frames import wrap_360, wrap_lon_deg, wrap_pi, wrap_pi_array_unchecked, wrap_pi_unchecked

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


@given(st.floats(min_value=-1e12, max_value=1e12, allow_nan=False))
@example(math.pi)
@example(-math.pi)
@example(-0.0)
@example(-5e-324)
@example(2 * math.pi)
@example(-2 * math.pi)
@example(math.nextafter(-math.pi, 0.0))
@example(math.nextafter(-math.pi, -4.0))
@example(math.nextafter(math.pi, 4.0))
def test_array_equals_scalar(angle: float) -> None:
    out = float(wrap_pi_array_unchecked(np.array([angle]))[0])
    assert -math.pi < out <= math.pi
    assert out == wrap_pi_unchecked(angle)  # the same float: both are the exact remainder


def test_array_keeps_nan_and_shape() -> None:
    out = wrap_pi_array_unchecked(np.array([[math.nan, 4.0], [-4.0, math.pi]]))
    assert out.shape == (2, 2)
    assert math.isnan(out[0, 0])
    assert out[1, 1] == math.pi


# -- degrees ----------------------------------------------------------------------------------------------


def reference_360(deg: float) -> float:
    """The exact floor-modulo by 360, rounded once to a float; a result that rounds up to 360 is 0."""
    x = Fraction(deg)
    out = float(x - 360 * math.floor(x / 360))
    return 0.0 if out >= 360.0 else out


TINY_NEGATIVES = [-5e-324, -1e-300, -1e-14, math.nextafter(0.0, -1.0), math.nextafter(-360.0, 0.0)]


@given(st.floats(min_value=-1e12, max_value=1e12, allow_nan=False))
@example(-0.0)
@example(360.0)
@example(-360.0)
@example(720.0)
@example(math.nextafter(360.0, 0.0))
@example(-5e-324)
@example(-1e-300)
@example(-1e-14)
@example(math.nextafter(-360.0, 0.0))
def test_wrap_360_is_the_exact_modulo(deg: float) -> None:
    out = wrap_360(deg)
    assert 0.0 <= out < 360.0
    assert math.copysign(1.0, out) == 1.0  # never -0.0
    assert out == reference_360(deg)
    assert float(wrap_360(np.array([deg]))[0]) == out


@pytest.mark.parametrize("deg", TINY_NEGATIVES)
def test_wrap_360_of_a_tiny_negative_is_below_360(deg: float) -> None:
    # Python's % gives exactly 360.0 for these: the bug the one wrap exists to avoid.
    assert wrap_360(deg) < 360.0
    assert wrap_360(np.array([deg]))[0] < 360.0


@given(st.floats(min_value=-1e6, max_value=1e6, allow_nan=False))
@example(180.0)
@example(-180.0)
@example(-0.0)
@example(math.nextafter(-180.0, -200.0))
@example(math.nextafter(180.0, 0.0))
@example(540.0)
@example(-540.0)
def test_wrap_lon_deg_range_and_congruence(lon: float) -> None:
    out = wrap_lon_deg(lon)
    assert -180.0 <= out < 180.0
    assert math.copysign(1.0, out) == 1.0 or out != 0.0
    if -180.0 <= lon < 180.0:
        assert out == lon  # a longitude in range comes back to the last bit
    # the same point of the circle as wrap_360 gives (lon + 180 rounds once)
    diff = abs((out + 180.0) - wrap_360(lon + 180.0))
    assert min(diff, 360.0 - diff) <= 2 * math.ulp(abs(lon) + 360.0)
    assert float(wrap_lon_deg(np.array([lon]))[0]) == out


def test_non_finite_degrees_are_refused_naming_the_argument() -> None:
    for bad in (math.nan, math.inf, -math.inf):
        with pytest.raises(InvalidArgumentError, match="angle_deg"):
            wrap_360(bad)
        with pytest.raises(InvalidArgumentError, match="lon_deg"):
            wrap_lon_deg(bad)
        with pytest.raises(InvalidArgumentError, match="lon_deg"):
            wrap_lon_deg(np.array([0.0, bad]))


@given(st.floats(min_value=-1e4, max_value=1e4, allow_nan=False))
@example(math.pi)
@example(-math.pi)
@example(-1e-300)
def test_radian_and_degree_wraps_agree(angle: float) -> None:
    # The same direction: wrap_pi then degrees, against degrees then wrap_360.
    a = math.degrees(wrap_pi(angle)) % 360.0
    b = wrap_360(math.degrees(angle))
    diff = abs(a - b)
    assert min(diff, 360.0 - diff) <= 1e-9 * max(1.0, abs(math.degrees(angle)))


# -- the modules that wrap angles land in the documented ranges --------------------------------------------

_lon = st.floats(min_value=-math.pi, max_value=math.pi)
_lat = st.floats(min_value=-1.5, max_value=1.5)


@given(_lon, _lat, _lon, _lat)
@example(0.0, 0.0, math.pi, 0.0)
@example(0.0, 0.0, -math.pi, 0.0)
@example(math.pi, 0.5, -math.pi, -0.5)
def test_grid_convergence_scalar_and_array_share_the_range(
    o_lon: float, o_lat: float, p_lon: float, p_lat: float
) -> None:
    scalar = geodesy.grid_convergence_rad((o_lon, o_lat), (p_lon, p_lat))
    batch = np.asarray(geodesy.grid_convergence_rad(np.array([[o_lon, o_lat]]), np.array([[p_lon, p_lat]])))
    assert isinstance(scalar, float)
    assert -math.pi < scalar <= math.pi
    assert -math.pi < float(batch[0]) <= math.pi
    diff = abs(float(batch[0]) - scalar)
    assert min(diff, 2 * math.pi - diff) <= 1e-9


@given(st.floats(min_value=-math.pi, max_value=math.pi), st.floats(min_value=0.1, max_value=20.0))
@example(0.0, 5.0)
@example(math.pi, 5.0)
@example(-math.pi, 5.0)
def test_free_sail_angle_in_range(psi: float, wind: float) -> None:
    from common.sailboat import sail_angle_rad

    state = np.array([[0.0, 0.0, 0.0, 0.0, 0.0]])
    # sail_max 1.5 rad: the sheet is slack for most apparent winds, so the wrapped weathervane angle is taken
    out = sail_angle_rad(state, 1.5, wind, psi)
    assert -math.pi < float(out[0]) <= math.pi


@pytest.mark.parametrize("deg", TINY_NEGATIVES)
def test_instruments_and_encounters_wrap_tiny_negatives(deg: float) -> None:
    from common.encounters import relative_bearing_deg
    from common.nmea0183.wind import apparent_wind, true_wind

    assert 0.0 <= relative_bearing_deg(-deg, 0.0, 1.0) < 360.0  # dead ahead of a heading just above 0
    assert 0.0 <= true_wind(0.0, 5.0, deg, deg, 0.0)[0] < 360.0
    assert 0.0 <= apparent_wind(deg, 5.0, 0.0, 0.0, 0.0)[0] < 360.0
