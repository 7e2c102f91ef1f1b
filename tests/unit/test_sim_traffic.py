"""Traffic kinematics: straight lines at constant speed, compass courses mapped to East/North velocities."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from common.errors import InvalidArgumentError
from common.simtraffic import TrafficFleet, TrafficVessel


def _vessel(cog: float, sog: float, start: tuple[float, float] = (0.0, 0.0)) -> TrafficVessel:
    return TrafficVessel(mmsi=228100001, start_xy_m=start, cog_deg=cog, sog_mps=sog)


@pytest.mark.parametrize(
    ("cog", "vx", "vy"),
    [(0.0, 0.0, 2.0), (90.0, 2.0, 0.0), (180.0, 0.0, -2.0), (270.0, -2.0, 0.0), (45.0, math.sqrt(2), math.sqrt(2))],
)
def test_compass_courses(cog: float, vx: float, vy: float) -> None:
    fleet = TrafficFleet([_vessel(cog, 2.0)])
    np.testing.assert_allclose(fleet.velocities_mps[0], (vx, vy), atol=1e-12)
    np.testing.assert_allclose(fleet.positions_m(10.0)[0], (10 * vx, 10 * vy), atol=1e-9)


@given(
    cog=st.floats(0, 360, exclude_max=True),
    sog=st.floats(0, 50),
    t=st.floats(0, 1e5),
    x0=st.floats(-1e5, 1e5),
    y0=st.floats(-1e5, 1e5),
)
def test_distance_travelled_is_speed_times_time(cog: float, sog: float, t: float, x0: float, y0: float) -> None:
    fleet = TrafficFleet([_vessel(cog, sog, (x0, y0))])
    p = fleet.positions_m(t)[0]
    assert math.hypot(p[0] - x0, p[1] - y0) == pytest.approx(sog * t, rel=1e-9, abs=1e-6)
    # Heading of the displacement is the course (clockwise from North), when the vessel moves at all.
    if sog * t > 1.0:
        course = math.degrees(math.atan2(p[0] - x0, p[1] - y0)) % 360.0
        assert (course - cog + 180.0) % 360.0 - 180.0 == pytest.approx(0.0, abs=1e-6)


def test_vectorised_over_many_vessels() -> None:
    vessels = [_vessel(10.0 * i, 1.0 + i, (float(i), 0.0)) for i in range(20)]
    fleet = TrafficFleet(vessels)
    assert len(fleet) == 20
    pos = fleet.positions_m(3.0)
    assert pos.shape == (20, 2)
    for i, v in enumerate(vessels):
        single = TrafficFleet([v]).positions_m(3.0)[0]
        np.testing.assert_allclose(pos[i], single)


def test_empty_fleet() -> None:
    assert TrafficFleet([]).positions_m(5.0).shape == (0, 2)


def test_bad_time_named() -> None:
    with pytest.raises(InvalidArgumentError, match="t_s"):
        TrafficFleet([_vessel(0.0, 1.0)]).positions_m(math.nan)
