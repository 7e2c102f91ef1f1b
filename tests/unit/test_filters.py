from __future__ import annotations

import math

import numpy as np
import pytest

from common.errors import InvalidArgumentError
from common.filters import WindFilter


def test_directions_average_as_vectors_across_north() -> None:
    f = WindFilter(tau_s=5.0)
    for k in range(200):
        psi = math.radians(359.0 if k % 2 else 1.0)  # +-1 degree around 0: the scalar mean would be 180
        out, _ = f.update(k * 0.1, psi, 5.0)
    assert abs(math.degrees(out)) < 0.2


def test_noise_is_reduced_and_a_shift_is_followed() -> None:
    rng = np.random.default_rng(1)
    f = WindFilter(tau_s=5.0)
    errors = []
    for k in range(3000):  # 300 s at 10 Hz, 5 degrees of vane noise
        truth = math.radians(30.0) if k >= 1500 else 0.0
        psi, _ = f.update(k * 0.1, truth + math.radians(5.0) * rng.standard_normal(), 5.0)
        if k > 200 and not 1500 <= k < 1800:  # settled, away from the step's 30 s
            errors.append(math.degrees(math.remainder(psi - truth, 2 * math.pi)))
    assert np.std(errors) < 1.0  # raw: 5 degrees
    assert abs(np.mean(errors)) < 0.5


def test_time_going_back_or_a_long_gap_restarts_the_filter() -> None:
    f = WindFilter(tau_s=5.0, reset_after_s=60.0)
    f.update(100.0, 0.0, 5.0)
    assert f.update(101.0, 1.0, 5.0)[0] < 0.5  # smoothed
    assert f.update(50.0, 1.0, 7.0) == (1.0, 7.0)  # a new simulation: afresh
    assert f.update(500.0, -1.0, 3.0) == (-1.0, 3.0)  # after a gap: afresh


@pytest.mark.parametrize(("name", "args"), [("psi_rad", (0.0, math.nan, 1.0)), ("speed_mps", (0.0, 0.0, -1.0))])
def test_bad_samples_are_rejected_by_name(name: str, args: tuple[float, float, float]) -> None:
    with pytest.raises(InvalidArgumentError, match=name):
        WindFilter().update(*args)
