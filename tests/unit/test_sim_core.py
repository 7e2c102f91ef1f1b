"""SimCore without a bus: sensor frames, command handling and staleness, AIS, truth, frame conversions.

A stub model (straight-line kinematics, exact sensors) isolates the core's own logic from the sailboat model;
one test at the end runs the real FleetSimulation for determinism.
"""

from __future__ import annotations

import json
import math
from typing import Any

import numpy as np
import pytest
from geographiclib.geodesic import Geodesic
from pyais import decode as ais_decode

from common.geodesy import lonlat_from_enu
from common.messages import ActuatorCommand, SensorFrame, SimTruth, decode, encode
from common.scenario import Scenario, parse_scenario
from common.simcore import FAILSAFE_SAIL_MAX_RAD, CoreOptions, Readings, SimCore

SPHERE = Geodesic(6_371_000.0, 0.0)

SCENARIO = """
name = "core"
origin = { lat_deg = 48.25, lon_deg = -4.95 }
sensor_rate_hz = 10.0
[wind]
from_deg = 0.0
speed_mps = 5.0
[ais]
fleet_position_period_s = 10.0
fleet_static_period_s = 30.0
traffic_position_period_s = 5.0
traffic_static_period_s = 30.0
[[boats]]
id = "a"
mmsi = 227900001
start = { at = { east_m = 0.0, north_m = 0.0 }, heading_deg = 90.0, speed_mps = 2.0 }
waypoints = [{ east_m = 0.0, north_m = 0.0 }, { east_m = 100.0, north_m = 0.0 }]
[[boats]]
id = "b"
start = { at = { east_m = 20000.0, north_m = 20000.0 }, heading_deg = 0.0, speed_mps = 1.0 }
waypoints = [{ east_m = 0.0, north_m = 0.0 }, { east_m = 100.0, north_m = 0.0 }]
[[traffic]]
mmsi = 228100001
name = "SHIP A"
start = { east_m = -1000.0, north_m = 0.0 }
cog_deg = 90.0
sog_mps = 5.0
[[traffic]]
mmsi = 228100002
name = "SHIP B"
start = { east_m = 0.0, north_m = 1000.0 }
cog_deg = 180.0
sog_mps = 2.0
ais_class = "B"
"""


class StubModel:
    """Constant-velocity boats; records the actuators it was given."""

    def __init__(self, scenario: Scenario, xy: Any, theta: Any, v: Any, seed: int) -> None:
        self._state = np.column_stack([xy, theta, v, np.zeros(len(v))])
        self.rudder: list[list[float]] = []
        self.sail: list[list[float]] = []

    @property
    def state(self) -> Any:
        return self._state

    def step(self, dt_s: float, rudder_rad: Any, sail_max_rad: Any) -> None:
        self.rudder.append(list(rudder_rad))
        self.sail.append(list(sail_max_rad))
        s = self._state
        s[:, 0] += s[:, 3] * np.cos(s[:, 2]) * dt_s
        s[:, 1] += s[:, 3] * np.sin(s[:, 2]) * dt_s

    def ground_velocity_mps(self) -> tuple[Any, Any]:
        s = self._state
        return s[:, 3] * np.cos(s[:, 2]), s[:, 3] * np.sin(s[:, 2])

    def true_wind(self) -> tuple[Any, Any]:
        n = len(self._state)
        return np.full(n, 5.0), np.full(n, -math.pi / 2)

    def readings(self) -> Readings:
        s = self._state
        vx, vy = self.ground_velocity_mps()
        speed, psi = self.true_wind()
        return Readings(
            x_m=s[:, 0].copy(),
            y_m=s[:, 1].copy(),
            theta_rad=s[:, 2].copy(),
            psi_rad=psi,
            wind_speed_mps=speed,
            vx_mps=vx,
            vy_mps=vy,
        )


def make_core(**options: Any) -> tuple[SimCore, StubModel]:
    holder: list[StubModel] = []

    def factory(*args: Any) -> StubModel:
        holder.append(StubModel(*args))
        return holder[0]

    core = SimCore(parse_scenario(SCENARIO), options=CoreOptions(**options), model_factory=factory)
    return core, holder[0]


def command(boat_id: str, rudder: float = 0.1, sail: float = 0.5) -> bytes:
    return encode(ActuatorCommand(boat_id=boat_id, t=0.0, rudder_rad=rudder, sail_max_rad=sail, mode="follow"))


def test_one_frame_per_boat_per_tick_in_simulation_time() -> None:
    core, _ = make_core()
    for k in range(1, 4):
        out = core.tick(wall_s=0.0)
        assert out.t_s == pytest.approx(0.1 * k)
        assert [b for b, _ in out.sensors] == ["a", "b"]
        frames = [decode(SensorFrame, p) for _, p in out.sensors]
        assert all(f.t == pytest.approx(0.1 * k) for f in frames)


def test_positions_and_courses_against_geographiclib() -> None:
    """Boat b is 28 km from the origin: its compass heading must be the geodesic azimuth of its motion."""
    core, model = make_core()
    out = core.tick(wall_s=0.0)
    frame = decode(SensorFrame, dict(out.sensors)["b"])
    origin = (math.radians(-4.95), math.radians(48.25))
    xy = model.state[1, :2]
    lon, lat = np.degrees(lonlat_from_enu(origin, xy))
    assert (frame.lat_deg, frame.lon_deg) == pytest.approx((lat, lon), abs=1e-9)
    # Where the boat's grid velocity takes it in 100 m: the true course is the azimuth of that geodesic.
    theta = model.state[1, 2]
    ahead = np.degrees(lonlat_from_enu(origin, xy + 100.0 * np.array([math.cos(theta), math.sin(theta)])))
    azimuth = SPHERE.Inverse(lat, lon, ahead[1], ahead[0])["azi1"] % 360.0
    assert abs(((frame.heading_deg - azimuth) + 180) % 360 - 180) < 0.01
    assert abs(((frame.cog_deg - azimuth) + 180) % 360 - 180) < 0.01
    # The scenario said heading 0 (true North): the core turned the grid heading by the convergence.
    assert abs((frame.heading_deg + 180) % 360 - 180) < 0.01
    assert abs(math.degrees(theta) - 90.0) > 0.1
    # The stub's wind blows toward grid South: it comes from the true azimuth of grid North there.
    up = np.degrees(lonlat_from_enu(origin, xy + np.array([0.0, 100.0])))
    grid_north = SPHERE.Inverse(lat, lon, up[1], up[0])["azi1"] % 360.0
    assert min(grid_north, 360 - grid_north) > 0.1  # not negligible 28 km away
    assert frame.wind_from_deg == pytest.approx(grid_north, abs=0.01)
    assert frame.sog_mps == pytest.approx(1.0)


def test_failsafe_until_a_command_then_applied_then_stale() -> None:
    core, model = make_core(command_timeout_s=2.0, speed=10.0)
    core.tick(wall_s=0.0)
    assert model.rudder[-1] == [0.0, 0.0]
    assert model.sail[-1] == [FAILSAFE_SAIL_MAX_RAD] * 2
    assert core.on_command("a", command("a", 0.2, 0.3), wall_s=0.1)
    core.tick(wall_s=0.1)
    assert model.rudder[-1] == [0.2, 0.0]
    assert model.sail[-1] == [0.3, FAILSAFE_SAIL_MAX_RAD]
    assert core.command_states() == {"fresh": 1, "none": 1, "stale": 0}
    # 3 s of simulation later but only 0.1 s of wall time (a catch-up burst): still fresh.
    for _ in range(30):
        core.tick(wall_s=0.2)
    assert model.rudder[-1][0] == 0.2
    # Wall time has also passed the timeout (2 s / 10x = 0.2 s): stale, fail-safe.
    core.tick(wall_s=0.5)
    assert model.rudder[-1][0] == 0.0
    assert model.sail[-1][0] == FAILSAFE_SAIL_MAX_RAD
    assert core.command_states()["stale"] == 1


@pytest.mark.parametrize(
    ("payload", "kind"),
    [
        (b"\x00\xff garbage", "bad ActuatorCommand"),
        (
            b'{"boat_id": "a", "t": 1.0, "rudder_rad": NaN, "sail_max_rad": 0.5, "mode": "follow"}',
            "bad ActuatorCommand",
        ),
        (
            b'{"boat_id": "a", "t": 1.0, "rudder_rad": 3.0, "sail_max_rad": 0.5, "mode": "follow"}',
            "bad ActuatorCommand",
        ),
        (
            b'{"boat_id": "a", "t": 1.0, "rudder_rad": 0.1, "sail_max_rad": -0.1, "mode": "follow"}',
            "bad ActuatorCommand",
        ),
        (b'{"boat_id": "a", "t": 1.0, "rudder_rad": 0.1, "sail_max_rad": 0.5, "mode": "fly"}', "bad ActuatorCommand"),
        (b"[1, 2, 3]", "bad ActuatorCommand"),
        (
            json.dumps({"boat_id": "b", "t": 1.0, "rudder_rad": 0.1, "sail_max_rad": 0.5, "mode": "follow"}).encode(),
            "command boat_id mismatch",
        ),
    ],
)
def test_bad_commands_counted_never_applied(payload: bytes, kind: str) -> None:
    core, model = make_core()
    assert not core.on_command("a", payload, wall_s=0.0)
    core.tick(wall_s=0.0)
    assert model.rudder[-1] == [0.0, 0.0]
    assert core.bad_counts == {kind: 1}


def test_command_for_unknown_boat_counted() -> None:
    core, _ = make_core()
    assert not core.on_command("zz", command("zz"), wall_s=0.0)
    assert core.bad_counts == {"command for unknown boat": 1}


def _ais_messages(core: SimCore, seconds: float) -> list[tuple[float, dict[str, Any]]]:
    out: list[tuple[float, dict[str, Any]]] = []
    pending: list[str] = []
    for _ in range(round(seconds / core.tick_s)):
        tick = core.tick(wall_s=0.0)
        for line in tick.nmea:
            pending.append(line)
            total, index = int(line.split(",")[1]), int(line.split(",")[2])
            if index == total:
                out.append((tick.t_s, ais_decode(*pending).asdict()))
                pending = []
    assert not pending
    return out


def test_ais_message_types_and_periods() -> None:
    core, _ = make_core()
    msgs = _ais_messages(core, 30.0)
    by = {(m["mmsi"], m["msg_type"]) for _, m in msgs}
    # Boat a has an MMSI (class B: 18 + 24), boat b has none (silent); ship A class A (1 + 5), ship B class B.
    assert by == {(227900001, 18), (227900001, 24), (228100001, 1), (228100001, 5), (228100002, 18), (228100002, 24)}
    times_a = [t for t, m in msgs if m["mmsi"] == 227900001 and m["msg_type"] == 18]
    assert np.diff(times_a)[1:] == pytest.approx([10.0] * (len(times_a) - 2))
    assert len(times_a) == 4  # t = 0.1 (first tick), 10, 20, 30
    times_ship = [t for t, m in msgs if m["mmsi"] == 228100001 and m["msg_type"] == 1]
    assert np.diff(times_ship)[1:] == pytest.approx([5.0] * (len(times_ship) - 2))
    parts = sorted(m["partno"] for _, m in msgs if m["mmsi"] == 227900001 and m["msg_type"] == 24)
    assert parts == [0, 0, 1, 1]  # t = 0.1 and 30: one part A and one part B each time


def test_traffic_ais_positions_follow_the_straight_course() -> None:
    core, _ = make_core()
    origin = (math.radians(-4.95), math.radians(48.25))
    for t, m in _ais_messages(core, 30.0):
        if m["mmsi"] == 228100001 and m["msg_type"] == 1:
            lon, lat = np.degrees(lonlat_from_enu(origin, np.array([-1000.0 + 5.0 * t, 0.0])))
            assert (m["lat"], m["lon"]) == pytest.approx((lat, lon), abs=2e-6)
            assert m["speed"] == pytest.approx(round(5.0 * 3600 / 1852, 1))
            assert abs((m["course"] - 90.0 + 180) % 360 - 180) < 0.2


def test_truth_once_a_second_with_exact_state() -> None:
    core, model = make_core()
    truths = []
    for _ in range(25):
        out = core.tick(wall_s=0.0)
        if out.truth is not None:
            truths.append(decode(SimTruth, out.truth))
    assert [round(t.t, 6) for t in truths] == [1.0, 2.0]
    last = truths[-1]
    assert [b.boat_id for b in last.boats] == ["a", "b"]
    assert last.boats[0].x_m == pytest.approx(2.0 * 2.0)  # 2 m/s East for 2 s
    assert last.boats[0].command == "none"
    ship = last.traffic[0]
    assert (ship.x_m, ship.y_m) == pytest.approx((-1000.0 + 10.0, 0.0))
    assert (ship.vx_mps, ship.vy_mps) == pytest.approx((5.0, 0.0), abs=1e-12)
    assert ship.sog_mps == 5.0
    assert last.wind_speed_mps == 5.0
    assert last.wind_from_deg == pytest.approx(0.0, abs=1e-9)
    assert model.state.shape == (2, 5)


def _run_real(seed: int | None, ticks: int = 30) -> list[bytes]:
    core = SimCore(
        parse_scenario(SCENARIO.replace("[ais]", "[noise]\ngps_sigma_m = 2.0\nvane_sigma_deg = 5.0\n[ais]")), seed=seed
    )
    out: list[bytes] = []
    for k in range(ticks):
        if k == 5:
            core.on_command("a", command("a", 0.1, 0.6), wall_s=0.0)
        tick = core.tick(wall_s=0.0)
        out += [p for _, p in tick.sensors] + [line.encode() for line in tick.nmea]
        if tick.truth is not None:
            out.append(tick.truth)
    return out


def test_real_model_is_reproducible_by_seed() -> None:
    first = _run_real(None)
    assert first == _run_real(None)  # the scenario's seed, twice: identical bytes
    assert first == _run_real(0)  # --seed equal to the scenario's (0 by default)
    assert first != _run_real(42)
    frame = decode(SensorFrame, first[0])
    assert frame.boat_id == "a"
