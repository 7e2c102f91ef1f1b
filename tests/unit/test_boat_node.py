"""The boat's logic with no bus (common.boat.node), then wired to the in-memory fake bus (services.boat.service).

Positions are built in metres East/North of an origin off Brest and converted with common.geodesy; the expected
commands are computed independently with the contract's follow_line_geodetic.
"""

from __future__ import annotations

import itertools
import math
import pathlib
from collections.abc import Callable
from typing import Any

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from common import sailboat
from common.boat.node import BoatNode, MissionRejectedError, NodeConfig
from common.boat.state import BoatState
from common.errors import ConfigError, DegenerateLineError
from common.filters import WindFilter
from common.follower import LineFollower
from common.frames import (
    compass_deg_to_theta,
    latlon_deg_to_lonlat_rad,
    psi_to_wind_from_deg,
    theta_to_compass_deg,
    wind_from_deg_to_psi,
)
from common.geodesy import GEODETIC, course_rad, distance_m, follow_line_geodetic, lonlat_from_enu
from common.keys import KeySpace
from common.messages import ActuatorCommand, BoatStatus, Mission, SafetyVerdict, SensorFrame, Waypoint, decode, encode
from common.scenario import mission_from_scenario
from services import runtime
from services.boat.service import BoatService, build_nodes, build_parser
from services.bus.base import Sample
from services.bus.fake import FakeNetwork
from services.files import load_scenario

ORIGIN_LATLON = (48.25, -4.95)
ORIGIN = latlon_deg_to_lonlat_rad(*ORIGIN_LATLON)
BOAT = "b1"
#: (rudder_rad, sail_max_rad) of hold and done: rudder hard over (rudder_max of the defaults), sheet in.
HOLD = (math.pi / 4, 0.0)


def latlon(east_m: float, north_m: float) -> tuple[float, float]:
    """WGS84 degrees of a point east_m/north_m metres from the origin."""
    lon, lat = lonlat_from_enu(ORIGIN, (east_m, north_m))
    return math.degrees(float(lat)), math.degrees(float(lon))


def mission(
    points_m: list[tuple[float, float]], mission_id: str = "m1", boat_id: str = BOAT, corridor_m: float = 50.0
) -> Mission:
    wps = tuple(Waypoint(lat_deg=la, lon_deg=lo) for la, lo in (latlon(*p) for p in points_m))
    return Mission(boat_id=boat_id, mission_id=mission_id, waypoints=wps, corridor_m=corridor_m)


# A 3-leg mission: North 1000 m, East 1000 m, back to the start. Wind from the West (a beam reach North).
LEGS_M = [(0.0, 0.0), (0.0, 1000.0), (1000.0, 1000.0), (0.0, 0.0)]


def frame(
    t: float, east_m: float, north_m: float, heading_deg: float = 0.0, wind_from_deg: float = 270.0, boat_id: str = BOAT
) -> SensorFrame:
    lat, lon = latlon(east_m, north_m)
    return SensorFrame(
        boat_id=boat_id,
        t=t,
        lat_deg=lat,
        lon_deg=lon,
        heading_deg=heading_deg,
        wind_from_deg=wind_from_deg,
        wind_speed_mps=5.0,
        sog_mps=1.5,
        cog_deg=heading_deg,
    )


def verdict(
    t: float,
    action: str,
    *,
    valid_s: float = 120.0,
    anchor_until: float | None = None,
    course: float | None = None,
    boat_id: str = BOAT,
) -> SafetyVerdict:
    return SafetyVerdict(
        boat_id=boat_id,
        t=t,
        horizon_s=600.0,
        proven_safe=action == "normal",
        action=action,
        anchor_until=anchor_until,
        evade_course_deg=course,
        threats=() if action == "normal" else (228100001,),
        valid_until=t + valid_s,
    )


class Reports:
    def __init__(self) -> None:
        self.kinds: list[str] = []

    def __call__(self, kind: str, detail: str) -> None:
        self.kinds.append(kind)


def make_node(m: Mission | None = None, *, reports: Reports | None = None, **config: Any) -> BoatNode:
    return BoatNode(
        NodeConfig(boat_id=BOAT, **config), mission(LEGS_M) if m is None else m, report=reports or Reports()
    )


def activity(node: BoatNode) -> str:
    """The node's activity, typed as a plain string (mypy would narrow the Literal between two calls)."""
    return node.activity


def expected_actuators(
    f: SensorFrame, a_m: tuple[float, float], b_m: tuple[float, float], q: int
) -> tuple[float, float]:
    """The docs/contract.md §2 geodetic controller, called independently of the node."""
    a = latlon_deg_to_lonlat_rad(*latlon(*a_m))
    b = latlon_deg_to_lonlat_rad(*latlon(*b_m))
    m = latlon_deg_to_lonlat_rad(f.lat_deg, f.lon_deg)
    rudder, sail, _ = follow_line_geodetic(
        compass_deg_to_theta(f.heading_deg), wind_from_deg_to_psi(f.wind_from_deg), a, b, m, q
    )
    return rudder, sail


# -- commands --------------------------------------------------------------------------------------------------
@pytest.mark.parametrize(
    ("east_m", "north_m", "heading_deg"), [(30.0, 100.0, 0.0), (-80.0, 400.0, 45.0), (5.0, 900.0, 200.0)]
)
def test_one_command_per_frame_with_the_frame_time_and_the_geodetic_controller(
    east_m: float, north_m: float, heading_deg: float
) -> None:
    node = make_node()
    f = frame(12.5, east_m, north_m, heading_deg)
    reaction = node.on_sensors(f, now_s=100.0)
    cmd = reaction.command
    assert cmd is not None
    assert (cmd.boat_id, cmd.t, cmd.mode) == (BOAT, 12.5, "follow")
    # q starts at +1; Step 2 may set it from e before steering, exactly as the pure function does.
    rudder, sail = expected_actuators(f, LEGS_M[0], LEGS_M[1], 1)
    assert cmd.rudder_rad == pytest.approx(rudder, abs=1e-12)
    assert cmd.sail_max_rad == pytest.approx(sail, abs=1e-12)
    assert node.cross_track_m == pytest.approx(-east_m, abs=0.01)  # East of a northbound line is its right side


_degrees = st.floats(0.0, 360.0, exclude_max=True, allow_nan=False)


@settings(max_examples=60, deadline=None)
@given(
    st.lists(
        st.tuples(
            st.floats(-400.0, 400.0),
            st.floats(-200.0, 1200.0),
            _degrees,
            _degrees,
            st.floats(0.0, 30.0),
            st.floats(0.05, 2.0),
        ),
        min_size=1,
        max_size=25,
    )
)
def test_commands_are_the_followers_on_the_checked_conversions(
    steps: list[tuple[float, float, float, float, float, float]],
) -> None:
    """The node converts a frame without the frames module's checks (it passed the wire schema): over a run of
    frames, its commands are exactly those of a LineFollower fed by the checked conversions and the wind filter."""
    node = make_node()
    follower = LineFollower(
        [latlon_deg_to_lonlat_rad(*latlon(*p)) for p in LEGS_M], geometry=GEODETIC, params=node.controller_params
    )
    wind = WindFilter(tau_s=node.config.wind_tau_s)
    t = 0.0
    for east_m, north_m, heading_deg, wind_from_deg, wind_mps, dt_s in steps:
        t += dt_s
        lat, lon = latlon(east_m, north_m)
        f = SensorFrame(
            boat_id=BOAT, t=t, lat_deg=lat, lon_deg=lon, heading_deg=heading_deg, wind_from_deg=wind_from_deg,
            wind_speed_mps=wind_mps, sog_mps=1.0, cog_deg=heading_deg,
        )  # fmt: skip
        cmd = node.on_sensors(f, now_s=t).command
        assert cmd is not None
        psi, _ = wind.update(t, wind_from_deg_to_psi(wind_from_deg), wind_mps)
        steer = follower.update(
            t_s=t, m=latlon_deg_to_lonlat_rad(lat, lon), theta_rad=compass_deg_to_theta(heading_deg), psi_rad=psi
        )
        if steer.done:
            assert cmd.mode == "done"
            break
        assert (cmd.rudder_rad, cmd.sail_max_rad, cmd.mode) == (steer.rudder_rad, steer.sail_max_rad, "follow")
        assert (node.leg_index, node.tack, node.cross_track_m) == (steer.leg_index, steer.q, steer.e_m)


@pytest.mark.parametrize("bad_id", ["", "b 1", "b/1", "x" * 65, "*"])
def test_a_node_refuses_an_id_that_is_not_a_key_chunk(bad_id: str) -> None:
    # Its commands are built without validation (inside the node): the id is checked once, here.
    with pytest.raises(ConfigError, match="boat_id"):
        NodeConfig(boat_id=bad_id)


def test_every_frame_gets_a_command_even_without_a_mission() -> None:
    node = BoatNode(NodeConfig(boat_id=BOAT), None, report=Reports())
    for k in range(5):
        cmd = node.on_sensors(frame(float(k), 0.0, 0.0), now_s=float(k)).command
        assert cmd is not None
        assert (cmd.t, cmd.mode, cmd.rudder_rad, cmd.sail_max_rad) == (float(k), "hold", HOLD[0], HOLD[1])


def test_frame_for_another_boat_is_reported_and_ignored() -> None:
    reports = Reports()
    node = make_node(reports=reports)
    assert node.on_sensors(frame(1.0, 0.0, 10.0, boat_id="other"), now_s=1.0).command is None
    assert reports.kinds == ["wrong boat"]
    assert node.latest_status is None


# -- status cadence -------------------------------------------------------------------------------------------
def test_status_at_first_frame_then_once_per_wall_second_whatever_the_frame_rate() -> None:
    node = make_node()
    sent: list[float] = []
    # 10 Hz frames whose simulation time runs 10x faster than the wall: the cadence follows the wall clock.
    for k in range(50):
        now = 1000.0 + 0.1 * k
        st = node.on_sensors(frame(1.0 * k, 0.0, 10.0 + k), now_s=now).status
        if st is not None:
            sent.append(now)
            assert st.t == 1.0 * k
            assert st.mode == "follow"
            assert st.leg_index == 0
    assert sent[0] == 1000.0
    gaps = [b - a for a, b in itertools.pairwise(sent)]
    assert len(sent) == 5, sent
    assert all(0.99 <= g <= 1.11 for g in gaps), sent


def test_tick_sends_status_when_frames_are_rare() -> None:
    node = make_node(sensor_timeout_s=5.0)
    node.on_sensors(frame(0.0, 0.0, 10.0), now_s=0.0)
    assert node.tick(0.5).status is None
    st = node.tick(1.0).status
    assert st is not None
    assert st.mode == "follow"


# -- legs -----------------------------------------------------------------------------------------------------
def test_leg_switch_publishes_status_at_once_and_asks_for_a_save() -> None:
    node = make_node()
    node.on_sensors(frame(0.0, 0.0, 500.0), now_s=0.0)
    node.mark_saved(0.0)
    r = node.on_sensors(frame(0.1, 0.0, 995.0), now_s=0.1)
    assert r.status is None
    assert node.leg_index == 0
    r = node.on_sensors(frame(0.2, 0.0, 1001.0), now_s=0.2)  # passed b of leg 0
    assert node.leg_index == 1
    assert r.status is not None
    assert r.status.leg_index == 1
    assert r.persist
    cmd = r.command
    assert cmd is not None
    rudder, _ = expected_actuators(frame(0.2, 0.0, 1001.0), LEGS_M[1], LEGS_M[2], node.tack)
    assert cmd.rudder_rad == pytest.approx(rudder, abs=1e-12)


def test_done_after_the_last_leg_eases_the_sheet_and_centres_the_rudder() -> None:
    node = make_node(mission([(0.0, 0.0), (0.0, 100.0)]))
    node.on_sensors(frame(0.0, 0.0, 50.0), now_s=0.0)
    r = node.on_sensors(frame(1.0, 0.0, 101.0), now_s=0.1)
    assert r.command is not None
    assert (r.command.mode, r.command.rudder_rad, r.command.sail_max_rad) == ("done", *HOLD)
    assert r.status is not None
    assert r.status.mode == "done"
    # and it stays done, whatever the position
    r = node.on_sensors(frame(2.0, 0.0, 0.0), now_s=0.2)
    assert r.command is not None
    assert r.command.mode == "done"


# -- stale sensors ----------------------------------------------------------------------------------------
def test_stale_sensors_on_the_wall_clock_give_a_hold_command() -> None:
    node = make_node()
    node.on_sensors(frame(500.0, 0.0, 10.0), now_s=10.0)
    assert node.tick(11.9).command is None
    r = node.tick(12.1)
    assert r.command is not None
    assert (r.command.mode, r.command.rudder_rad, r.command.sail_max_rad, r.command.t) == (
        "hold",
        *HOLD,
        500.0,
    )
    assert r.status is not None
    assert r.status.mode == "hold"
    assert node.tick(12.2).command is None  # repeated once per status period, not every tick
    assert node.tick(13.2).command is not None
    # sensors back: follow again, status at once (mode change)
    r = node.on_sensors(frame(530.0, 0.0, 12.0), now_s=13.3)
    assert r.command is not None
    assert r.command.mode == "follow"
    assert r.status is not None
    assert r.status.mode == "follow"


def test_fast_simulation_time_does_not_make_sensors_stale() -> None:
    # 100x simulation: frame t advances 10 s per 0.1 s of wall. Only the wall gap matters.
    node = make_node()
    for k in range(40):
        node.on_sensors(frame(10.0 * k, 0.0, 10.0 + k), now_s=0.1 * k)
        assert node.tick(0.1 * k + 0.05).command is None
    assert node.mode == "follow"


def test_controller_error_gives_hold_and_is_reported(monkeypatch: pytest.MonkeyPatch) -> None:
    reports = Reports()
    node = make_node(reports=reports)
    assert node.follower is not None

    def broken(**kwargs: Any) -> Any:
        raise DegenerateLineError("b", "coincides with a")

    monkeypatch.setattr(node.follower, "update", broken)
    r = node.on_sensors(frame(1.0, 0.0, 10.0), now_s=1.0)
    assert r.command is not None
    assert r.command.mode == "hold"
    assert (r.command.rudder_rad, r.command.sail_max_rad) == HOLD
    assert reports.kinds == ["controller error"]
    monkeypatch.undo()
    r = node.on_sensors(frame(1.1, 0.0, 11.0), now_s=1.1)
    assert r.command is not None
    assert r.command.mode == "follow"


def test_frame_at_the_pole_never_crashes() -> None:
    node = make_node()
    f = SensorFrame(boat_id=BOAT, t=1.0, lat_deg=90.0, lon_deg=0.0, heading_deg=0.0, wind_from_deg=0.0,
                    wind_speed_mps=5.0, sog_mps=0.0, cog_deg=0.0)  # fmt: skip
    r = node.on_sensors(f, now_s=1.0)
    assert r.command is not None
    assert r.command.mode in {"follow", "hold"}
    assert math.isfinite(r.command.rudder_rad)
    assert math.isfinite(r.command.sail_max_rad)


# -- verdicts ---------------------------------------------------------------------------------------------------
def test_anchor_verdict_anchors_until_anchor_until_on_the_sensor_time_base() -> None:
    node = make_node()
    node.on_sensors(frame(100.0, 0.0, 10.0), now_s=0.0)
    assert node.on_verdict(verdict(100.0, "anchor", anchor_until=700.0, valid_s=60.0), now_s=0.0).persist
    r = node.on_sensors(frame(100.1, 0.0, 10.0, heading_deg=0.0), now_s=0.1)
    assert r.command is not None
    assert r.command.mode == "anchor"
    assert r.status is not None
    assert r.status.mode == "anchor"
    assert r.status.anchor_until == 700.0
    # past valid_until (160) but before anchor_until: still anchored (the anchor is a 10-minute commitment)
    r = node.on_sensors(frame(699.0, 0.0, 10.0), now_s=0.2)
    assert r.command is not None
    assert r.command.mode == "anchor"
    r = node.on_sensors(frame(700.0, 0.0, 10.0), now_s=0.3)
    assert r.command is not None
    assert r.command.mode == "follow"
    assert node.anchor_until is None


def test_a_normal_verdict_before_anchor_until_lifts_the_anchor() -> None:
    """The traffic engine lifts an anchor as soon as the line is proven again (anchor_s as a maximum): the
    newer normal verdict wins over the anchor's anchor_until, and the boat follows its line at once."""
    node = make_node()
    node.on_sensors(frame(100.0, 0.0, 10.0), now_s=0.0)
    node.on_verdict(verdict(100.0, "anchor", anchor_until=700.0), now_s=0.0)
    r = node.on_sensors(frame(101.0, 0.0, 10.0), now_s=0.1)
    assert r.command is not None
    assert r.command.mode == "anchor"
    node.on_verdict(verdict(160.0, "normal"), now_s=0.2)
    r = node.on_sensors(frame(161.0, 0.0, 10.0), now_s=0.3)
    assert r.command is not None
    assert r.command.mode == "follow"
    assert r.status is not None
    assert r.status.mode == "follow"
    assert r.status.anchor_until is None
    assert node.anchor_until is None
    assert node.anchor_point is None  # a later anchor starts where the boat then is
    # An older anchor verdict arriving late does not re-anchor the boat.
    node.on_verdict(verdict(130.0, "anchor", anchor_until=730.0), now_s=0.4)
    r = node.on_sensors(frame(162.0, 0.0, 10.0), now_s=0.5)
    assert r.command is not None
    assert r.command.mode == "follow"


def test_anchor_point_survives_a_sensor_outage() -> None:
    node = make_node()
    node.on_verdict(verdict(0.0, "anchor", anchor_until=600.0), now_s=0.0)
    node.on_sensors(frame(1.0, 0.0, 10.0), now_s=0.0)
    point = node.anchor_point
    assert point is not None
    assert node.tick(3.0).command is not None  # stale: hold
    assert node.mode == "hold"
    r = node.on_sensors(frame(40.0, 0.0, -30.0), now_s=3.5)  # back 40 m downwind of the anchor point
    assert r.command is not None
    assert r.command.mode == "anchor"
    assert node.anchor_point == point
    node.on_verdict(verdict(41.0, "normal"), now_s=3.6)
    node.on_sensors(frame(42.0, 0.0, -30.0), now_s=3.7)
    assert node.anchor_point is None


def test_evade_holds_the_course_and_normal_returns_to_the_line() -> None:
    node = make_node()
    node.on_sensors(frame(0.0, 0.0, 10.0), now_s=0.0)
    node.on_verdict(verdict(1.0, "evade", course=90.0), now_s=0.0)
    r = node.on_sensors(frame(2.0, 0.0, 10.0, heading_deg=0.0, wind_from_deg=270.0), now_s=0.1)
    assert r.command is not None
    assert r.command.mode == "evade"  # docs/contract.md §4: a proven evasive course is reported as such
    assert node.activity == "evade"
    status = node.current_status()
    assert status is not None
    assert status.mode == "evade"
    # heading North, wanted East: turn clockwise, i.e. rudder > 0 (docs/contract.md §1), and at full rudder_max sin(90°)
    assert r.command.rudder_rad == pytest.approx(math.pi / 4)
    # on course East with the wind from the West: dead downwind, sheet fully eased
    r = node.on_sensors(frame(3.0, 0.0, 10.0, heading_deg=90.0, wind_from_deg=270.0), now_s=0.2)
    assert r.command is not None
    assert r.command.rudder_rad == pytest.approx(0.0, abs=1e-12)
    assert r.command.sail_max_rad == pytest.approx(math.pi / 2)
    node.on_verdict(verdict(4.0, "normal"), now_s=0.3)
    r = node.on_sensors(frame(4.0, 0.0, 10.0), now_s=0.4)
    assert activity(node) == "follow"
    rudder, _ = expected_actuators(frame(4.0, 0.0, 10.0), LEGS_M[0], LEGS_M[1], node.tack)
    assert r.command is not None
    assert r.command.rudder_rad == pytest.approx(rudder, abs=1e-12)


def test_status_carries_the_smoothed_wind() -> None:
    node = make_node()
    assert node.current_status() is None
    node.on_sensors(frame(0.0, 0.0, 10.0, wind_from_deg=270.0), now_s=0.0)
    status = node.current_status()
    assert status is not None
    assert status.wind_from_deg == pytest.approx(270.0, abs=1e-9)
    assert status.wind_speed_mps == pytest.approx(5.0)
    # Smoothed (common.filters.WindFilter, tau 5 s): one sample 20 deg off moves the status' wind a little.
    node.on_sensors(frame(0.1, 0.0, 10.0, wind_from_deg=290.0), now_s=0.1)
    status = node.current_status()
    assert status is not None
    assert status.wind_from_deg is not None
    assert 270.0 < status.wind_from_deg < 271.0
    # Wrapping: a northerly is reported in [0, 360).
    node2 = make_node()
    node2.on_sensors(frame(0.0, 0.0, 10.0, wind_from_deg=0.0), now_s=0.0)
    s2 = node2.current_status()
    assert s2 is not None
    assert s2.wind_from_deg is not None
    assert s2.wind_from_deg < 1e-9 or s2.wind_from_deg > 360.0 - 1e-9


def test_evade_course_in_the_no_go_zone_sails_close_hauled() -> None:
    node = make_node()
    node.on_verdict(verdict(0.0, "evade", course=10.0), now_s=0.0)  # 10° off a northerly wind
    r = node.on_sensors(frame(1.0, 0.0, 10.0, heading_deg=60.0, wind_from_deg=0.0), now_s=0.0)
    # close-hauled course nearest to 10°: zeta = 60° east of the wind, i.e. heading 60°: on course already
    assert r.command is not None
    assert r.command.rudder_rad == pytest.approx(0.0, abs=1e-9)


def test_older_verdict_is_ignored_and_reported() -> None:
    reports = Reports()
    node = make_node(reports=reports)
    node.on_verdict(verdict(10.0, "normal"), now_s=0.0)
    node.on_verdict(verdict(5.0, "anchor", anchor_until=600.0), now_s=0.0)
    assert reports.kinds == ["old verdict"]
    node.on_sensors(frame(11.0, 0.0, 10.0), now_s=0.0)
    assert node.mode == "follow"


@pytest.mark.parametrize(
    ("require", "policy", "expected_without", "expected_stale"),
    [
        (False, "anchor", "follow", "follow"),
        (True, "anchor", "anchor", "anchor"),
        (True, "continue", "follow", "follow"),
    ],
)
def test_stale_verdict_policy(require: bool, policy: str, expected_without: str, expected_stale: str) -> None:
    node = make_node(require_verdicts=require, stale_verdict_policy=policy)
    # no verdict at all
    r = node.on_sensors(frame(0.0, 0.0, 10.0), now_s=0.0)
    assert r.command is not None
    assert r.command.mode == expected_without
    # a fresh normal verdict: follow in every configuration
    node.on_verdict(verdict(1.0, "normal", valid_s=60.0), now_s=0.1)
    r = node.on_sensors(frame(2.0, 0.0, 11.0), now_s=0.2)
    assert r.command is not None
    assert r.command.mode == "follow"
    # past valid_until on the sensor time base
    r = node.on_sensors(frame(61.5, 0.0, 12.0), now_s=0.3)
    assert r.command is not None
    assert r.command.mode == expected_stale
    if expected_stale == "anchor":
        assert r.status is not None
        assert r.status.anchor_until is None  # until a fresh verdict, not a time


def test_expired_evade_without_required_verdicts_returns_to_the_line() -> None:
    node = make_node()
    node.on_verdict(verdict(0.0, "evade", course=90.0, valid_s=30.0), now_s=0.0)
    node.on_sensors(frame(10.0, 0.0, 10.0), now_s=0.0)
    assert activity(node) == "evade"
    node.on_sensors(frame(31.0, 0.0, 10.0), now_s=0.1)
    assert activity(node) == "follow"


# -- missions ---------------------------------------------------------------------------------------------------
def test_new_mission_id_restarts_at_leg_0_same_id_is_ignored() -> None:
    node = make_node()
    node.on_sensors(frame(0.0, 0.0, 1001.0), now_s=0.0)
    assert node.leg_index == 1
    # the same mission again (e.g. the shore re-sending it): nothing changes
    r = node.on_mission(mission(LEGS_M), now_s=0.1)
    assert node.leg_index == 1
    assert r.status is None
    assert not r.persist
    # a new one: leg 0 of the new mission at once
    new = mission([(0.0, 1001.0), (500.0, 1500.0), (0.0, 2000.0)], mission_id="m2")
    r = node.on_mission(new, now_s=0.2)
    assert node.mission == new
    assert node.leg_index == 0
    assert r.persist
    assert r.status is not None
    assert r.status.leg_index == 0


@pytest.mark.parametrize(
    "bad",
    [
        pytest.param(lambda: mission(LEGS_M, mission_id="x", boat_id="other"), id="another boat"),
        pytest.param(lambda: mission([(0.0, 0.0), (0.0, 0.3)], mission_id="x"), id="leg of 0.3 m"),
        pytest.param(lambda: mission([(0.0, 0.0), (0.0, 100.0), (0.0, 100.2)], mission_id="x"), id="last leg 0.2 m"),
    ],
)
def test_nonsense_mission_is_rejected_and_the_last_good_one_kept(bad: Callable[[], Mission]) -> None:
    node = make_node()
    node.on_sensors(frame(0.0, 0.0, 1001.0), now_s=0.0)
    before = node.mission
    with pytest.raises(MissionRejectedError):
        node.on_mission(bad(), now_s=0.1)
    assert node.mission == before
    assert node.leg_index == 1


def test_antipodal_leg_is_rejected() -> None:
    wps = (Waypoint(lat_deg=10.0, lon_deg=20.0), Waypoint(lat_deg=-10.0, lon_deg=-160.0))
    with pytest.raises(MissionRejectedError, match="leg 0"):
        BoatNode(NodeConfig(boat_id=BOAT), Mission(boat_id=BOAT, mission_id="anti", waypoints=wps))


# -- restart -----------------------------------------------------------------------------------------------------
def test_restart_from_snapshot_resumes_leg_tack_and_anchor() -> None:
    node = make_node()
    node.on_sensors(frame(0.0, 0.0, 1001.0), now_s=0.0)  # leg 1 (East), now 1 m past the corner
    node.on_sensors(frame(0.1, 500.0, 1040.0), now_s=0.1)  # 40 m left of leg 1: q = +1 ...
    node.on_sensors(frame(0.2, 500.0, 960.0), now_s=0.2)  # ... 40 m right: q = -1
    assert (node.leg_index, node.tack) == (1, -1)
    node.on_verdict(verdict(0.2, "anchor", anchor_until=900.0), now_s=0.2)
    node.on_sensors(frame(0.3, 500.0, 960.0), now_s=0.3)
    assert node.mode == "anchor"
    saved = BoatState.model_validate_json(node.snapshot().model_dump_json())  # through JSON, as on disk

    again = BoatNode(NodeConfig(boat_id=BOAT), mission(LEGS_M, mission_id="ignored"), state=saved)
    assert again.resumed
    assert again.mission == node.mission  # the saved mission wins over the configured one
    assert (again.leg_index, again.tack) == (1, -1)
    r = again.on_sensors(frame(0.4, 505.0, 960.0), now_s=50.0)
    assert r.command is not None
    assert r.command.mode == "anchor"
    assert saved.anchor is not None
    assert again.anchor_point == (saved.anchor.lat_deg, saved.anchor.lon_deg)


def test_periodic_save_while_following() -> None:
    node = make_node(save_period_s=5.0)
    node.on_sensors(frame(0.0, 0.0, 10.0), now_s=0.0)
    node.mark_saved(0.0)
    assert not node.on_sensors(frame(1.0, 0.0, 11.0), now_s=4.0).persist
    assert node.on_sensors(frame(2.0, 0.0, 12.0), now_s=5.1).persist


# -- the node on the fake bus (services.boat.service) ---------------------------------------------------------------
class Clock:
    def __init__(self) -> None:
        self.now = 0.0

    def __call__(self) -> float:
        return self.now


@pytest.fixture
def fleet() -> Any:
    net = FakeNetwork()
    boat_bus = net.connect()
    shore = net.connect()
    clock = Clock()
    counters = runtime.Counters(log_interval_s=0.0)
    keys = KeySpace()
    nodes = [BoatNode(NodeConfig(boat_id=i), mission(LEGS_M, boat_id=i), report=counters.count) for i in ("b1", "b2")]
    service = BoatService(boat_bus, keys, nodes, counters, clock=clock, progress_period_s=0)
    service.start()
    got: dict[str, list[Sample]] = {"command": [], "status": []}
    shore.subscribe(keys.all_boats("command"), got["command"].append)
    shore.subscribe(keys.all_boats("status"), got["status"].append)
    yield service, shore, keys, got, clock, counters
    service.close()
    boat_bus.close()
    shore.close()


def test_fake_bus_dispatches_frames_by_id_and_answers_queries(fleet: Any) -> None:
    service, shore, keys, got, _, _ = fleet
    assert not service.wildcard  # per-boat subscriptions (the router filters), one wildcard queryable per key
    assert service.wildcard_queryables
    assert shore.alive_tokens(keys.all_alive("boat")) == [keys.alive("boat", "b1"), keys.alive("boat", "b2")]
    shore.publish(keys.sensors("b2"), encode(frame(3.0, 0.0, 10.0, boat_id="b2")))
    shore.publish(keys.sensors("b1"), encode(frame(4.0, 0.0, 20.0, boat_id="b1")))
    shore.publish(keys.sensors("stranger"), encode(frame(4.0, 0.0, 20.0, boat_id="stranger")))  # not ours: ignored
    cmds = [decode(ActuatorCommand, s.payload) for s in got["command"]]
    assert [(c.boat_id, c.t) for c in cmds] == [("b2", 3.0), ("b1", 4.0)]
    assert [s.key for s in got["command"]] == [keys.command("b2"), keys.command("b1")]
    replies = shore.get(keys.status("b1"))
    assert len(replies) == 1
    assert decode(BoatStatus, replies[0].payload).t == 4.0
    replies = shore.get(keys.all_boats("status"))
    assert sorted(decode(BoatStatus, r.payload).boat_id for r in replies) == ["b1", "b2"]
    replies = shore.get(keys.mission("b2"))
    assert decode(Mission, replies[0].payload).boat_id == "b2"


def test_fake_bus_bad_input_is_counted_and_the_service_keeps_working(fleet: Any) -> None:
    service, shore, keys, got, _, counters = fleet
    good = mission([(0.0, 0.0), (100.0, 0.0)], mission_id="m-new")
    nan_frame = encode(frame(1.0, 0.0, 10.0)).replace(b'"heading_deg":0.0', b'"heading_deg":NaN')
    for payload in (b"\xff\xfe garbage", b"{not json", nan_frame, b'{"boat_id": 5}', b"[]", b" " * 70_000):
        shore.publish(keys.sensors("b1"), payload)
        shore.publish(keys.mission("b1"), payload)
        shore.publish(keys.safety("b1"), payload)
    shore.publish(keys.mission("b1"), encode(mission(LEGS_M, mission_id="other-boat", boat_id="b2")))
    shore.publish(keys.safety("b1"), encode(verdict(0.0, "normal", boat_id="b2")))
    counts = counters.snapshot()
    assert counts["bad SensorFrame"] == 6
    assert counts["bad Mission"] == 6
    assert counts["bad SafetyVerdict"] == 6
    assert counts["rejected Mission"] == 1
    assert counts["wrong boat"] == 1
    assert got["command"] == []
    assert service.nodes["b1"].mission is not None
    assert service.nodes["b1"].mission.mission_id == "m1"
    # still working: a good mission and a good frame
    shore.publish(keys.mission("b1"), encode(mission([(0.0, 0.0), (100.0, 0.0)], mission_id="m-new")))
    assert service.nodes["b1"].mission == good
    shore.publish(keys.sensors("b1"), encode(frame(5.0, 10.0, 0.0)))
    assert decode(ActuatorCommand, got["command"][-1].payload).t == 5.0


def test_fake_bus_tick_holds_stale_boats(fleet: Any) -> None:
    service, shore, keys, got, clock, _ = fleet
    shore.publish(keys.sensors("b1"), encode(frame(1.0, 0.0, 10.0)))
    clock.now = 2.5
    service.tick()
    cmd = decode(ActuatorCommand, got["command"][-1].payload)
    assert (cmd.boat_id, cmd.mode, cmd.t) == ("b1", "hold", 1.0)
    # b2 never had a frame: no command for it, no status either
    assert all(s.key != keys.command("b2") for s in got["command"])


def test_conflating_worker_steers_on_the_newest_frame_of_each_boat() -> None:
    net = FakeNetwork()
    with net.connect() as bus, net.connect() as shore:
        counters = runtime.Counters(log_interval_s=0.0)
        keys = KeySpace()
        nodes = [BoatNode(NodeConfig(boat_id=i), mission(LEGS_M, boat_id=i)) for i in ("b1", "b2")]
        service = BoatService(bus, keys, nodes, counters, progress_period_s=0, conflate=True)
        service.start()
        got: list[ActuatorCommand] = []
        shore.subscribe(keys.all_boats("command"), lambda s: got.append(decode(ActuatorCommand, s.payload)))
        for t in (1.0, 2.0, 3.0):  # the worker is "behind": three frames of b1 arrive before it runs
            shore.publish(keys.sensors("b1"), encode(frame(t, 0.0, 10.0 * t, boat_id="b1")))
        shore.publish(keys.sensors("b2"), encode(frame(5.0, 0.0, 10.0, boat_id="b2")))
        shore.publish(keys.sensors("b2"), b"garbage")  # supersedes b2's good frame, then fails to decode
        assert got == []
        assert service.process_pending() == 2
        assert [(c.boat_id, c.t) for c in got] == [("b1", 3.0)]
        assert counters.get("sensor frames superseded") == 3
        assert counters.get("bad SensorFrame") == 1
        assert service.process_pending() == 0
        shore.publish(keys.sensors("b2"), encode(frame(6.0, 0.0, 10.0, boat_id="b2")))
        assert service.process_pending() == 1
        assert [(c.boat_id, c.t) for c in got] == [("b1", 3.0), ("b2", 6.0)]
        service.close()


def test_single_boat_subscribes_without_wildcards() -> None:
    net = FakeNetwork()
    with net.connect() as bus, net.connect() as shore:
        counters = runtime.Counters()
        keys = KeySpace()
        service = BoatService(bus, keys, [make_node()], counters, progress_period_s=0)
        service.start()
        assert not service.wildcard
        got: list[Sample] = []
        shore.subscribe(keys.command(BOAT), got.append)
        shore.publish(keys.sensors(BOAT), encode(frame(7.0, 0.0, 10.0)))
        assert decode(ActuatorCommand, got[0].payload).t == 7.0
        assert shore.get(keys.status("nobody")) == []
        service.close()


# -- the node in the model (common.sailboat): anchor, hold ----------------------------------------------------------
def sail_nodes_in_model(
    nodes: list[BoatNode], theta0: list[float], v0: list[float], wind_mps: float, duration_s: float, dt_s: float = 0.25
) -> tuple[list[float], list[float]]:
    """Closed loop: each node steers its model boat from frames of the exact state (wind from the North).

    Returns each boat's largest distance from its start (metres) and its final speed through the water (m/s).
    """
    n = len(nodes)
    psi = -math.pi / 2
    state = np.zeros((n, 5))
    state[:, sailboat.THETA] = theta0
    state[:, sailboat.V] = v0
    side = None
    far = [0.0] * n
    steps = round(duration_s / dt_s)
    for k in range(steps):
        t = k * dt_s
        rudder = np.empty(n)
        sail = np.empty(n)
        lonlat = lonlat_from_enu(ORIGIN, state[:, :2])
        for i, node in enumerate(nodes):
            f = SensorFrame(
                boat_id=node.boat_id,
                t=t,
                lat_deg=math.degrees(float(lonlat[i, 1])),
                lon_deg=math.degrees(float(lonlat[i, 0])),
                heading_deg=theta_to_compass_deg(float(state[i, sailboat.THETA])),
                wind_from_deg=psi_to_wind_from_deg(psi),
                wind_speed_mps=wind_mps,
                sog_mps=min(60.0, abs(float(state[i, sailboat.V]))),
                cog_deg=theta_to_compass_deg(float(state[i, sailboat.THETA])),
            )
            cmd = node.on_sensors(f, now_s=t).command
            assert cmd is not None
            rudder[i], sail[i] = cmd.rudder_rad, cmd.sail_max_rad
        side = sailboat.boom_side(state, wind_mps, psi, side)
        state = sailboat.step(state, rudder, sail, wind_mps, psi, dt_s, boom_side=side)
        dist = np.hypot(state[:, 0], state[:, 1])
        far = [max(a, float(b)) for a, b in zip(far, dist, strict=True)]
    return far, [float(v) for v in state[:, sailboat.V]]


# Start headings every 60 degrees, offset by 0.1 rad from exactly head to wind: a boat at rest exactly head to wind
# feels no force at all in the model (no drive, no yaw moment), an equilibrium nothing can leave (any wind shift does).
STARTS = [(th, v) for th in np.linspace(-math.pi, math.pi, 6, endpoint=False) + 0.1 for v in (0.0, 2.0)]


@pytest.mark.slow
@pytest.mark.parametrize("wind_mps", [5.0, 10.0])
def test_virtual_anchor_keeps_the_model_boat_within_50_m_for_10_minutes(wind_mps: float) -> None:
    # Four starts at each wind speed (at rest and under way, headings all round), to keep the test short; the
    # full sweep (8 headings x 2 speeds x 3 winds) is in docs/boat.md.
    starts = [STARTS[i] for i in ((0, 3, 6, 9) if wind_mps == 5.0 else (1, 4, 7, 10))]
    nodes = []
    for i in range(len(starts)):
        node = BoatNode(NodeConfig(boat_id=f"a{i}"), mission(LEGS_M, boat_id=f"a{i}"))
        node.on_verdict(verdict(0.0, "anchor", anchor_until=600.0, valid_s=600.0, boat_id=f"a{i}"), now_s=0.0)
        nodes.append(node)
    far, _ = sail_nodes_in_model(nodes, [s[0] for s in starts], [s[1] for s in starts], wind_mps, 600.0)
    assert all(node.mode == "anchor" for node in nodes)
    # Without the anchor the hull alone drifts 0.1 * wind * 600 s = 300 m (5 m/s) or 600 m (10 m/s).
    assert max(far) < 50.0, far


@pytest.mark.slow
def test_hold_stops_the_model_boat_where_a_centred_rudder_or_an_eased_sheet_would_not() -> None:
    starts = STARTS[1::2]  # six headings, all with way on (3 m/s)
    nodes = [BoatNode(NodeConfig(boat_id=f"h{i}"), None) for i in range(len(starts))]  # no mission: hold
    far, v_end = sail_nodes_in_model(nodes, [s[0] for s in starts], [3.0] * len(starts), 5.0, 120.0)
    assert all(node.mode == "hold" for node in nodes)
    # Sheet in and rudder hard over: stopped within seconds, then only the hull's drift (0.5 m/s * 120 s = 60 m).
    assert max(v_end) < 0.05, v_end
    assert max(far) < 60.0 + 20.0, far

    def open_loop(rudder_rad: float, sail_max_rad: float) -> tuple[float, float]:
        state = np.zeros((len(starts), 5))
        state[:, sailboat.THETA] = [s[0] for s in starts]
        state[:, sailboat.V] = 3.0
        state = sailboat.step(state, rudder_rad, sail_max_rad, 5.0, -math.pi / 2, 120.0)
        return float(np.max(np.hypot(state[:, 0], state[:, 1]))), float(np.max(state[:, sailboat.V]))

    # The same starts with the rudder centred coast on (the hull's drag alone is tiny) ...
    far_centred, v_centred = open_loop(0.0, 0.0)
    assert far_centred > 200.0
    assert v_centred > 1.0
    # ... and with the sheet eased the boats with the wind aft run away with it.
    far_eased, v_eased = open_loop(0.0, math.pi / 2)
    assert far_eased > 300.0
    assert v_eased > 2.0


# -- the command line: missions from files, resume -------------------------------------------------------------
DEMO = "deploy/scenarios/demo.toml"


def test_scenario_offsets_become_waypoints_around_the_origin() -> None:
    scenario = load_scenario(DEMO)
    m, mmsi = mission_from_scenario(scenario, "vaimos")
    assert (m.mission_id, m.boat_id, mmsi, m.corridor_m) == ("scenario.demo.vaimos", "vaimos", 227900001, 50.0)
    # vaimos: (0, 0) -> (0, 1200 m N) -> (1200 m E, 1200 m N) -> (0, 0), around origin 48.25 N, 4.95 W
    points = [latlon_deg_to_lonlat_rad(w.lat_deg, w.lon_deg) for w in m.waypoints]
    origin = latlon_deg_to_lonlat_rad(48.25, -4.95)
    assert distance_m(origin, points[0]) == pytest.approx(0.0, abs=1e-6)
    assert distance_m(origin, points[1]) == pytest.approx(1200.0, abs=1e-6)
    assert math.degrees(course_rad(origin, points[1])) == pytest.approx(90.0, abs=1e-9)  # North
    assert distance_m(origin, points[2]) == pytest.approx(1200.0 * math.sqrt(2.0), rel=1e-4)
    with pytest.raises(ConfigError, match="no boat 'nobody'"):
        mission_from_scenario(scenario, "nobody")


def test_build_nodes_from_files_and_resume_from_the_state_dir(tmp_path: pathlib.Path) -> None:
    counters = runtime.Counters()
    own = mission([(0.0, 0.0), (0.0, 500.0)], mission_id="own", boat_id="breizh")
    (tmp_path / "own.json").write_bytes(encode(own))
    args = build_parser().parse_args(
        ["--id", "vaimos", "--id", "breizh", "--scenario", DEMO, "--mission", str(tmp_path / "own.json"),
         "--state-dir", str(tmp_path / "state"), "--require-verdicts"]
    )  # fmt: skip
    nodes, store = build_nodes(args, counters)
    assert store is not None
    by_id = {n.boat_id: n for n in nodes}
    assert by_id["breizh"].mission == own  # --mission overrides the scenario's entry
    vaimos = by_id["vaimos"]
    assert vaimos.mission is not None
    assert vaimos.mission.mission_id == "scenario.demo.vaimos"
    assert vaimos.config.require_verdicts
    assert vaimos.config.mmsi == 227900001
    # vaimos reaches leg 1 and the state is saved; a new process resumes it
    lat, lon = vaimos.mission.waypoints[1].lat_deg + 0.0001, vaimos.mission.waypoints[1].lon_deg
    f = SensorFrame(boat_id="vaimos", t=5.0, lat_deg=lat, lon_deg=lon, heading_deg=0.0, wind_from_deg=270.0,
                    wind_speed_mps=5.0, sog_mps=1.0, cog_deg=0.0)  # fmt: skip
    vaimos.on_sensors(f, now_s=0.0)
    assert activity(vaimos) == "anchor"  # --require-verdicts and no verdict yet: fail-safe
    vaimos.on_verdict(verdict(5.0, "normal", boat_id="vaimos"), now_s=0.0)
    vaimos.on_sensors(f, now_s=0.1)
    assert activity(vaimos) == "follow"
    assert vaimos.leg_index == 1
    store.save(vaimos.snapshot())
    again, _ = build_nodes(args, counters)
    assert {n.boat_id: n for n in again}["vaimos"].leg_index == 1
    # a torn state file is set aside, counted, and the boat starts afresh
    store.path("vaimos").write_bytes(b'{"format": 1, "boat_id": "vai')
    fresh, _ = build_nodes(args, counters)
    assert {n.boat_id: n for n in fresh}["vaimos"].leg_index == 0
    assert counters.get("bad state file") == 1
    assert (tmp_path / "state" / "vaimos.json.bad").exists()


@pytest.mark.parametrize(
    ("argv", "match"),
    [
        (["--scenario", DEMO], "at least one --id"),
        (["--all-boats"], "needs --scenario"),
        (["--id", "a", "--id", "b", "--mmsi", "227900001"], "one boat only"),
        (["--id", "vaimos", "--mission", "/nonexistent/m.json"], "--mission /nonexistent/m.json"),
    ],
)
def test_build_nodes_refuses_bad_command_lines(argv: list[str], match: str) -> None:
    with pytest.raises(ConfigError, match=match):
        build_nodes(build_parser().parse_args(argv), runtime.Counters())


def test_all_boats_of_a_scenario_in_one_process() -> None:
    nodes, store = build_nodes(build_parser().parse_args(["--all-boats", "--scenario", DEMO]), runtime.Counters())
    assert [n.boat_id for n in nodes] == ["vaimos", "breizh", "iroise", "ouessant", "molene"]
    assert store is None


@pytest.mark.parametrize("tau_s", [5.0, 1e-6])
def test_one_wild_vane_sample_barely_moves_the_sheet(tau_s: float) -> None:
    """Beam reach North, wind from the West at 10 Hz; one sample says the wind comes from the North. The sheet
    (Step 12's cardioid of the wind's direction) moves by ~1/50 of that jump with the 5 s smoothing; with
    (almost) none it follows the sample."""
    node = BoatNode(NodeConfig(boat_id=BOAT, wind_tau_s=tau_s), mission(LEGS_M))
    sails = []
    for k in range(60):
        wind = 0.0 if k == 50 else 270.0
        r = node.on_sensors(frame(k * 0.1, 0.0, 100.0 + k * 0.1, wind_from_deg=wind), k * 0.1)
        assert r.command is not None
        sails.append(r.command.sail_max_rad)
    jump = abs(sails[50] - sails[49])
    if tau_s > 1.0:
        assert jump < 0.05
    else:
        assert jump > 0.3
