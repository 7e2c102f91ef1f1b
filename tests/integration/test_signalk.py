"""Signal K against a real ``signalk-server`` (npm, installed by ``make test-signalk`` into .cache/signalk/):

- the bridge reads the boat's data from the server's WebSocket stream (``sailfleet bridge --signalk``): the
  server decodes a real recorded NMEA log (B&G Zeus² 9, tests/data/nmea) that the test sends to its UDP
  provider; every SensorFrame must match pynmea2's decoding of the same sentences (position, COG and SOG of one
  RMC; heading of one HDG; the true wind of one MWV R with the frame's own motion); the server then stops and
  starts again on the same port, and the frames come back (the bridge reconnected);
- ``sailfleet signalk`` publishes fleet boats (with and without MMSI) and traffic contacts, read back from the
  server's REST API.

Skipped when the server is not installed, unless SAILFLEET_SIGNALK_TESTS=1 (set by ``make test-signalk``):
then its absence fails.
"""

from __future__ import annotations

import json
import math
import os
import signal
import socket
import subprocess
import threading
import urllib.error
import urllib.request
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import pynmea2
import pytest

from common.keys import KeySpace
from common.messages import BoatStatus, Contact, ContactBox, ContactSnapshot, SensorFrame, decode, encode
from common.nmea0183.instruments import KNOT_MPS
from common.nmea0183.wind import true_wind
from common.signalk import boat_uuid
from services.bus.base import Sample
from services.bus.zenoh_bus import ZenohBus
from tests.integration.conftest import RouterProcess, ServiceProcess, free_port, publish_until, wait_for

ROOT = Path(__file__).resolve().parents[2]
SERVER = ROOT / ".cache" / "signalk" / "node_modules" / ".bin" / "signalk-server"
ZEUS = ROOT / "tests" / "data" / "nmea" / "bundg_zeus_9.nmea"
KEYS = KeySpace()
REQUIRED = os.environ.get("SAILFLEET_SIGNALK_TESTS") == "1"

pytestmark = [
    pytest.mark.xdist_group("signalk"),
    pytest.mark.skipif(
        not SERVER.exists() and not REQUIRED, reason="signalk-server not installed (make test-signalk installs it)"
    ),
]

# Interfaces of the server not needed here, off: fixed ports (NMEA 0183 TCP 10110, Signal K TCP 8375) that
# parallel tests would share, the app store's and the update check's network calls, plugins and web apps.
_OFF = ("appstore", "mfd_webapp", "n2k-discovery", "nmea-tcp", "tcp", "plugins", "webapps", "wasm", "playground",
        "logfiles")  # fmt: skip


class SignalKServer:
    """A real signalk-server: a temp config dir, no security (any client may send deltas: the dev setup),
    an NMEA 0183 UDP provider, random ports on loopback; stopped by the test."""

    def __init__(self, tmp: Path) -> None:
        if not SERVER.exists():
            pytest.fail(f"{SERVER} missing: run make test-signalk (it installs signalk-server)")
        self.dir = tmp / "signalk"
        self.dir.mkdir()
        self.port, self.udp_port = free_port(), _free_udp_port()
        settings = {
            "ssl": False,
            "mdns": False,
            "interfaces": dict.fromkeys(_OFF, False),
            "pipedProviders": [
                {
                    "id": "sailfleet-udp",
                    "enabled": True,
                    "pipeElements": [
                        {
                            "type": "providers/simple",
                            "options": {
                                "logging": False,
                                "type": "NMEA0183",
                                "subOptions": {"type": "udp", "port": str(self.udp_port)},
                            },
                        }
                    ],
                }
            ],
        }
        (self.dir / "settings.json").write_text(json.dumps(settings))
        (self.dir / "package.json").write_text('{"name": "sailfleet-signalk-test", "version": "0.0.0"}')
        self.proc: subprocess.Popen[bytes] | None = None
        self.log = self.dir / "server.log"

    @property
    def url(self) -> str:
        return f"ws://127.0.0.1:{self.port}"

    def start(self) -> SignalKServer:
        env = {**os.environ, "PORT": str(self.port)}
        with self.log.open("ab") as log:
            self.proc = subprocess.Popen(
                [str(SERVER), "-c", str(self.dir)], cwd=self.dir, env=env, stdout=log, stderr=subprocess.STDOUT
            )
        wait_for(self._up, 90.0, f"signalk-server answering on {self.port} (log {self.log})")
        return self

    def _up(self) -> bool:
        assert self.proc is not None
        if self.proc.poll() is not None:
            pytest.fail(f"signalk-server exited {self.proc.returncode}: {self.log.read_text()[-2000:]}")
        try:
            self.get("")
        except (OSError, urllib.error.URLError):
            return False
        return True

    def get(self, path: str) -> Any:
        with urllib.request.urlopen(f"http://127.0.0.1:{self.port}/signalk/v1/api/{path}", timeout=2.0) as r:
            return json.loads(r.read())

    def stop(self) -> None:
        if self.proc is not None and self.proc.poll() is None:
            self.proc.send_signal(signal.SIGTERM)
            try:
                self.proc.wait(10.0)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait(5.0)
        self.proc = None


def _free_udp_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        port: int = s.getsockname()[1]
        return port


@pytest.fixture
def signalk(tmp_path: Path) -> Iterator[SignalKServer]:
    server = SignalKServer(tmp_path)
    try:
        yield server.start()
    finally:
        server.stop()


# -- the boat's data in ----------------------------------------------------------------------------------------
USED = (b"RMC", b"HDG", b"MWV")
LINES = [ln for ln in ZEUS.read_bytes().splitlines() if ln[3:6] in USED]


def _expected() -> tuple[list[tuple[float, float, float, float]], list[float], list[tuple[float, float]]]:
    """pynmea2's decoding of what is sent: RMC (lat, lon, sog m/s, cog), HDG true headings, MWV R (angle, m/s)."""
    rmc, hdg, mwv = [], [], []
    for line in LINES:
        msg = pynmea2.parse(line.decode("ascii"))
        if isinstance(msg, pynmea2.RMC) and msg.status == "A":
            rmc.append((msg.latitude, msg.longitude, float(msg.spd_over_grnd) * KNOT_MPS, float(msg.true_course)))
        elif isinstance(msg, pynmea2.HDG):
            dev = float(msg.deviation or 0) * (1 if msg.dev_dir == "E" else -1)
            var = float(msg.variation or 0) * (1 if msg.var_dir == "E" else -1)
            hdg.append((float(msg.heading) + dev + var) % 360.0)
        elif isinstance(msg, pynmea2.MWV) and msg.reference == "R" and msg.status == "A":
            assert msg.wind_speed_units == "N"
            mwv.append((float(msg.wind_angle), float(msg.wind_speed) * KNOT_MPS))
    return rmc, hdg, mwv


class Sender:
    """Plays the log to the server's UDP provider, in bursts, until stopped (a live instrument bus)."""

    def __init__(self, port: int) -> None:
        self.port = port
        self.stop = threading.Event()
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.thread = threading.Thread(target=self._run, daemon=True)

    def _run(self) -> None:
        i = 0
        while not self.stop.is_set():
            for line in LINES[i : i + 10]:
                self.sock.sendto(line + b"\r\n", ("127.0.0.1", self.port))
            i = (i + 10) % len(LINES)
            self.stop.wait(0.02)  # pacing of the simulated bus (about 500 sentences/s), not a wait for a result

    def __enter__(self) -> Sender:
        self.thread.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self.stop.set()
        self.thread.join(5.0)
        self.sock.close()


def _close(a: float, b: float, tol: float) -> bool:
    return abs(a - b) <= tol


def _angle_close(a: float, b: float, tol: float) -> bool:
    return abs((a - b + 180.0) % 360.0 - 180.0) <= tol


def _check_frame(frame: SensorFrame, rmc: list[Any], hdg: list[float], mwv: list[tuple[float, float]]) -> None:
    # Signal K's knots factor may differ from 1852/3600 in the 6th digit: speeds to 1e-5 m/s.
    assert any(
        _close(frame.lat_deg, la, 1e-7) and _close(frame.lon_deg, lo, 1e-7) and _close(frame.sog_mps, s, 1e-5)
        and _angle_close(frame.cog_deg, c, 1e-6)
        for la, lo, s, c in rmc
    ), f"no RMC of the log gives {frame}"  # fmt: skip
    assert any(_angle_close(frame.heading_deg, h, 1e-6) for h in hdg), f"no HDG gives heading {frame.heading_deg}"
    winds = [true_wind(a, s, frame.heading_deg, frame.cog_deg, frame.sog_mps) for a, s in mwv]
    assert any(
        _angle_close(frame.wind_from_deg, f, 1e-4) and _close(frame.wind_speed_mps, w, 1e-4) for f, w in winds
    ), f"no MWV R gives the wind of {frame}"


class Frames:
    def __init__(self, bus: ZenohBus, boat_id: str) -> None:
        self.lock = threading.Lock()
        self.items: list[SensorFrame] = []
        bus.subscribe(KEYS.sensors(boat_id), self._on)

    def _on(self, sample: Sample) -> None:
        with self.lock:
            self.items.append(decode(SensorFrame, sample.payload))

    def count(self) -> int:
        with self.lock:
            return len(self.items)


def test_bridge_reads_the_boat_from_signalk_and_reconnects(
    signalk: SignalKServer,
    router: RouterProcess,
    zenoh_bus: Callable[[], ZenohBus],
    start_service: Callable[..., ServiceProcess],
) -> None:
    rmc, hdg, mwv = _expected()
    assert len(rmc) > 50
    assert len(hdg) > 500
    assert len(mwv) > 50
    frames = Frames(zenoh_bus(), "vaimos")
    bridge = start_service(
        "services.bridge", "--id", "vaimos", "--signalk", signalk.url, "--connect", router.endpoint,
        "--progress-s", "1",
    )  # fmt: skip
    bridge.wait_for_line(r"signalk-in connected: .* \(connection 1\)", timeout_s=20)
    with Sender(signalk.udp_port):
        wait_for(lambda: frames.count() >= 20, 30.0, "20 SensorFrames from the Signal K stream")
        signalk.stop()  # the server goes away ...
        bridge.wait_for_line(r"signalk-in: the server closed the connection|signalk-in .*failure 1", timeout_s=10)
        bridge.wait_for_line(r"stale position", timeout_s=10)
        before = frames.count()
        signalk.start()  # ... and comes back on the same port
        bridge.wait_for_line(r"signalk-in connected: .* \(connection 2\)", timeout_s=60)
        wait_for(lambda: frames.count() >= before + 10, 30.0, "frames again after the server came back")
    with frames.lock:
        items = list(frames.items)
    for frame in items:
        _check_frame(frame, rmc, hdg, mwv)
    assert bridge.stop() == 0
    assert "signalk bad delta" not in bridge.output()


# -- the fleet out -------------------------------------------------------------------------------------------------
def _status(boat_id: str, mmsi: int | None, lat: float) -> BoatStatus:
    return BoatStatus(
        boat_id=boat_id, mmsi=mmsi, t=100.0, lat_deg=lat, lon_deg=-4.5, heading_deg=90.0, sog_mps=1.5, cog_deg=80.0,
        mode="follow", leg_index=0, cross_track_m=0.0, tack=1, anchor_until=None,
    )  # fmt: skip


def test_publisher_sends_the_fleet_and_contacts_to_signalk(
    signalk: SignalKServer,
    router: RouterProcess,
    zenoh_bus: Callable[[], ZenohBus],
    start_service: Callable[..., ServiceProcess],
) -> None:
    bus = zenoh_bus()
    pub = start_service(
        "services.signalk", "--server", signalk.url, "--connect", router.endpoint, "--rate-hz", "10",
        "--progress-s", "1",
    )  # fmt: skip
    pub.wait_for_line(r"signalk-out connected", timeout_s=20)
    box = ContactBox(
        origin_lat_deg=48.2, origin_lon_deg=-4.6, t0=100.0, a_mps=((0.0, 0.0), (0.0, 0.0)), b_m=((0.0, 0.0), (0.0, 0.0))
    )
    snapshot = ContactSnapshot(
        t=100.0,
        contacts=(
            Contact(mmsi=227123456, lat_deg=48.2, lon_deg=-4.6, sog_mps=5.0, cog_deg=180.0, age_s=3.0, box=box),
            Contact(mmsi=227000001, lat_deg=0.0, lon_deg=0.0, sog_mps=None, cog_deg=None, age_s=1.0, box=box),
        ),
    )

    def get(path: str) -> Any:
        try:
            return signalk.get(path)
        except (OSError, urllib.error.URLError):
            return None

    def published() -> bool:
        bus.publish(KEYS.status("vaimos"), encode(_status("vaimos", 227000001, 48.1)))
        bus.publish(KEYS.status("nomad"), encode(_status("nomad", None, 48.3)))
        bus.publish(KEYS.contacts(), encode(snapshot))
        return all(
            get(p) is not None
            for p in (
                "vessels/urn:mrn:imo:mmsi:227000001/navigation/position",
                f"vessels/urn:mrn:signalk:uuid:{boat_uuid('nomad')}/navigation/position",
                "vessels/urn:mrn:imo:mmsi:227123456/navigation/position",
            )
        )

    publish_until(bus, KEYS.status("vaimos"), encode(_status("vaimos", 227000001, 48.1)), published, 30.0,
                  "the fleet and contacts in the server's REST API")  # fmt: skip
    vaimos = get("vessels/urn:mrn:imo:mmsi:227000001")
    assert vaimos["name"] == "vaimos"
    assert vaimos["mmsi"] == "227000001"
    assert vaimos["navigation"]["position"]["value"] == {"latitude": 48.1, "longitude": -4.5}
    assert vaimos["navigation"]["courseOverGroundTrue"]["value"] == pytest.approx(math.radians(80.0))
    assert vaimos["navigation"]["speedOverGround"]["value"] == 1.5
    # The contact with the fleet boat's MMSI is the boat itself: not sent over the boat's own position.
    assert vaimos["navigation"]["position"]["value"]["latitude"] != 0.0
    nomad = get(f"vessels/urn:mrn:signalk:uuid:{boat_uuid('nomad')}")
    assert nomad["name"] == "nomad"
    assert nomad["navigation"]["headingTrue"]["value"] == pytest.approx(math.pi / 2)
    contact = get("vessels/urn:mrn:imo:mmsi:227123456")
    assert contact["navigation"]["position"]["value"] == {"latitude": 48.2, "longitude": -4.6}
    assert contact["navigation"]["courseOverGroundTrue"]["value"] == pytest.approx(math.pi)
    bus.publish(KEYS.status("vaimos"), b"{not json")
    pub.wait_for_line(r"bad BoatStatus", timeout_s=10)
    assert pub.stop() == 0
