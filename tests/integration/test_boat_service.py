"""The boat service as a process (``python -m services.boat``) over a real Zenoh router on a random loopback port.

Fed SensorFrames by the test: it answers with commands and status queries, survives every kind of bad input on
its sensors, mission and safety keys (and still works after), holds on stale sensors, resumes its leg and tack
from its state directory after a SIGKILL, and exits 0 quickly on SIGTERM.
"""

from __future__ import annotations

import json
import math
import pathlib
import re
import signal
import threading
import time
from collections.abc import Callable
from typing import Any

import pytest

from common.frames import latlon_deg_to_lonlat_rad
from common.geodesy import lonlat_from_enu
from common.keys import KeySpace
from common.messages import ActuatorCommand, BoatStatus, Mission, SafetyVerdict, SensorFrame, Waypoint, decode, encode
from services.boat.state import StateStore
from services.bus.base import Sample
from tests.integration.conftest import RouterProcess, ServiceProcess, poll, wait_for

KEYS = KeySpace()
BOAT = "b1"
ORIGIN = latlon_deg_to_lonlat_rad(48.25, -4.95)
LEGS_M = [(0.0, 0.0), (0.0, 1000.0), (1000.0, 1000.0), (0.0, 0.0)]


def latlon(east_m: float, north_m: float) -> tuple[float, float]:
    lon, lat = lonlat_from_enu(ORIGIN, (east_m, north_m))
    return math.degrees(float(lat)), math.degrees(float(lon))


def mission_json(mission_id: str = "m1", points_m: list[tuple[float, float]] = LEGS_M, boat_id: str = BOAT) -> bytes:
    wps = tuple(Waypoint(lat_deg=la, lon_deg=lo) for la, lo in (latlon(*p) for p in points_m))
    return encode(Mission(boat_id=boat_id, mission_id=mission_id, waypoints=wps))


def frame(t: float, east_m: float, north_m: float, heading_deg: float = 0.0) -> bytes:
    lat, lon = latlon(east_m, north_m)
    return encode(
        SensorFrame(
            boat_id=BOAT,
            t=t,
            lat_deg=lat,
            lon_deg=lon,
            heading_deg=heading_deg,
            wind_from_deg=270.0,
            wind_speed_mps=5.0,
            sog_mps=1.5,
            cog_deg=heading_deg,
        )
    )


class Commands:
    """Collects the boat's commands (a Zenoh thread appends)."""

    def __init__(self) -> None:
        self._lock = threading.Lock()
        self.items: list[ActuatorCommand] = []

    def __call__(self, sample: Sample) -> None:
        with self._lock:
            self.items.append(decode(ActuatorCommand, sample.payload))

    def find(self, pred: Callable[[ActuatorCommand], bool]) -> ActuatorCommand | None:
        """The first (oldest) command matching ``pred``: for a frame's t, the direct answer to that frame (a
        later hold command for stale sensors carries the same t)."""
        with self._lock:
            return next((c for c in self.items if pred(c)), None)


def start_boat(start_service: Callable[..., ServiceProcess], router: RouterProcess, *args: str) -> ServiceProcess:
    proc = start_service(
        "services.boat",
        "--id",
        BOAT,
        "--connect",
        router.endpoint,
        "--progress-s",
        "1",
        "--bad-input-log-s",
        "0",
        *args,
    )
    proc.wait_for_line("boat service up", timeout_s=20)
    return proc


def steer(bus: Any, commands: Commands, t: float, east_m: float, north_m: float) -> ActuatorCommand:
    """Publish a frame until its command comes back (the first ones may precede the route's propagation)."""

    def answered() -> ActuatorCommand | None:
        bus.publish(KEYS.sensors(BOAT), frame(t, east_m, north_m))
        found: ActuatorCommand | None = wait_quick(lambda: commands.find(lambda c: c.t == t))
        return found

    found = wait_for(answered, timeout_s=10, what=f"the command for t={t}")
    assert found is not None
    return found


def wait_quick(cond: Callable[[], Any], timeout_s: float = 0.3) -> Any:
    return poll(cond, timeout_s, interval_s=0.01)


def query_one(bus: Any, key: str) -> bytes:
    """The payload of the single good reply to ``key`` (retried: under load one get may come back empty)."""

    def ask() -> list[Any]:
        return [r for r in bus.get(key, timeout_s=2.0) if r.ok]

    ok = wait_for(ask, timeout_s=15, what=f"a reply from {key}")
    assert len(ok) == 1, ok
    payload: bytes = ok[0].payload
    return payload


def put_until_logged(bus: Any, proc: ServiceProcess, key: str, payload: bytes, pattern: str) -> None:
    """Put ``payload`` on ``key`` until the boat logs a line matching ``pattern`` (regex)."""
    burst_until_logged(bus, proc, key, [payload], pattern)


def burst_until_logged(bus: Any, proc: ServiceProcess, key: str, payloads: list[bytes], pattern: str) -> None:
    """Put ``payloads`` on ``key``, one after the other, until the boat logs a line matching ``pattern``."""
    regex = re.compile(pattern)

    def logged() -> bool:
        for payload in payloads:
            bus.publish(key, payload)
        return bool(wait_quick(lambda: any(regex.search(line) for line in list(proc.lines)), timeout_s=0.5))

    wait_for(logged, timeout_s=15, what=f"the boat to log {pattern!r}")


def status_of(bus: Any) -> BoatStatus:
    return decode(BoatStatus, query_one(bus, KEYS.status(BOAT)))


BAD_PAYLOADS = [
    b"\xff\xfe\x00 garbage",
    b"{not json",
    b'{"boat_id": "b1", "t": NaN}',
    b'{"boat_id": 17, "t": "soon", "waypoints": 3}',
    b"[1, 2, 3]",
    b"{" + b'"pad": "' + b"x" * 70_000 + b'"}',
]


def test_commands_status_bad_input_stale_and_sigterm(
    router: RouterProcess,
    start_service: Callable[..., ServiceProcess],
    zenoh_bus: Callable[[], Any],
    tmp_path: pathlib.Path,
) -> None:
    mission_file = tmp_path / "m1.json"
    mission_file.write_bytes(mission_json())
    proc = start_boat(start_service, router, "--mission", str(mission_file), "--sensor-timeout-s", "0.5")
    bus = zenoh_bus()
    commands = Commands()
    bus.subscribe(KEYS.command(BOAT), commands)
    assert wait_for(lambda: bus.alive_tokens(KEYS.alive("boat", BOAT)), what="the liveliness token")

    cmd = steer(bus, commands, 10.0, 20.0, 100.0)
    assert cmd.mode == "follow"
    assert cmd.rudder_rad != 0.0
    st = status_of(bus)
    assert (st.t, st.leg_index, st.mode) == (10.0, 0, "follow")
    assert st.cross_track_m == pytest.approx(-20.0, abs=0.1)

    # every kind of bad input on every subscribed key
    verdict_for_other = SafetyVerdict(
        boat_id="other", t=1.0, horizon_s=600.0, proven_safe=True, action="normal", anchor_until=None,
        evade_course_deg=None, threats=(), valid_until=100.0,
    )  # fmt: skip
    la, lo = latlon(0.0, 0.0)
    point = {"lat_deg": la, "lon_deg": lo}
    a_equals_b = json.dumps({"v": 1, "boat_id": BOAT, "mission_id": "ab", "waypoints": [point, point]}).encode()
    tiny_leg = mission_json("tiny", [(0.0, 0.0), (0.0, 0.2)])  # passes the schema, refused by the boat
    # Plain puts are best effort: a burst with 70 kB payloads may overflow a transmission queue on a loaded
    # machine, and everything put while it is full is dropped (in a full parallel run, e.g., the mission's 70 kB
    # payload and all six safety payloads after it). So each key's burst is put again until its kind is
    # logged, and so is each of the single payloads below.
    for key, kind in (
        (KEYS.sensors(BOAT), "bad SensorFrame"),
        (KEYS.mission(BOAT), "bad Mission"),
        (KEYS.safety(BOAT), "bad SafetyVerdict"),
    ):
        burst_until_logged(bus, proc, key, BAD_PAYLOADS, kind)
    for key, payload, kind in (
        (KEYS.mission(BOAT), a_equals_b, "bad Mission.*waypoint 1 equals waypoint 0"),
        (KEYS.mission(BOAT), tiny_leg, "rejected Mission.*leg 0 is 0.2 m long"),
        (KEYS.mission(BOAT), mission_json("theirs", boat_id="other"), "rejected Mission.*'other' is not this boat"),
        (KEYS.safety(BOAT), encode(verdict_for_other), "wrong boat.*SafetyVerdict for 'other'"),
    ):
        put_until_logged(bus, proc, key, payload, kind)

    # still working, still on its last good mission
    cmd = steer(bus, commands, 11.0, 20.0, 110.0)
    assert cmd.mode == "follow"
    assert decode(Mission, query_one(bus, KEYS.mission(BOAT))).mission_id == "m1"
    assert proc.running

    # stale sensors: a hold command within the timeout (0.5 s of the boat's wall clock)
    hold = wait_for(
        lambda: commands.find(lambda c: c.mode == "hold" and c.t == 11.0), timeout_s=5, what="a hold command"
    )
    assert hold is not None
    assert (hold.t, hold.rudder_rad, hold.sail_max_rad) == (11.0, math.pi / 4, 0.0)
    proc.wait_for_line(r"b1: mode hold, leg 1/3", timeout_s=5)  # progress line (leg counted from 1)

    started = time.monotonic()
    assert proc.stop(signal.SIGTERM, timeout_s=10) == 0
    # Typically 0.3-1 s (docs/boat.md); the bound leaves room for a machine loaded by parallel tests.
    assert time.monotonic() - started < 8.0


def test_killed_boat_resumes_leg_and_tack_from_its_state_dir(
    router: RouterProcess,
    start_service: Callable[..., ServiceProcess],
    zenoh_bus: Callable[[], Any],
    tmp_path: pathlib.Path,
) -> None:
    mission_file = tmp_path / "m1.json"
    mission_file.write_bytes(mission_json())
    state_dir = tmp_path / "state"
    args = ("--mission", str(mission_file), "--state-dir", str(state_dir))
    proc = start_boat(start_service, router, *args)
    bus = zenoh_bus()
    commands = Commands()
    bus.subscribe(KEYS.command(BOAT), commands)
    steer(bus, commands, 1.0, 0.0, 500.0)
    steer(bus, commands, 2.0, 0.0, 1001.0)  # past the end of leg 0: leg 1 (East)
    steer(bus, commands, 3.0, 500.0, 1040.0)  # 40 m left of leg 1: q = +1
    steer(bus, commands, 4.0, 500.0, 960.0)  # 40 m right: q = -1 (a tack: saved at once)
    store = StateStore(state_dir)

    def saved() -> bool:
        state = store.load(BOAT)
        return (
            state is not None
            and state.follower is not None
            and (state.follower["leg_index"], state.follower["q"]) == (1, -1)
        )

    wait_for(saved, timeout_s=5, what="the state file with leg 1 and tack -1")
    proc.kill()  # SIGKILL: no clean-up, no final save

    again = start_boat(start_service, router, *args)
    again.wait_for_line(r"b1: resumed mission m1 at leg 1, tack -1", timeout_s=5)
    steer(bus, commands, 5.0, 510.0, 980.0)  # 20 m right of leg 1: inside r/2, q stays -1
    st = status_of(bus)
    assert (st.leg_index, st.tack, st.mode) == (1, -1, "follow")
    assert again.stop(signal.SIGTERM) == 0
