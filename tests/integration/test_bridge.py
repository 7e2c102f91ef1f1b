"""``sailfleet bridge`` as a real process: a real recorded instrument log over a pseudo-terminal (pyserial) and
over UDP, the actuator board's sentences and watchdog, the autopilot's sentences, and a closed loop in which the
simulator plays a boat's instruments as NMEA (``sim --nmea-out``) to the bridge and the boat service steers it."""

from __future__ import annotations

import math
import os
import signal
import socket
import threading
from collections.abc import Callable, Iterator
from pathlib import Path

import pynmea2
import pytest

from common.keys import KeySpace
from common.messages import ActuatorCommand, BoatStatus, Mission, SensorFrame, Waypoint, decode, encode
from common.nmea0183 import parse_actuator
from services.bus.base import Sample
from services.bus.zenoh_bus import ZenohBus
from tests.integration.conftest import RouterProcess, ServiceProcess, free_port, publish_until, wait_for

ROOT = Path(__file__).resolve().parents[2]
ZEUS = ROOT / "tests" / "data" / "nmea" / "bundg_zeus_9.nmea"
KEYS = KeySpace()
BAD_LINES = [
    b"$WIMWV,57.5,R,13.0,N,A*27\r\n",
    b"$GPGGA,094736,52XX.0094,N,00518.8172,E,1,12*00\r\n",
    b"\xff\xfe garbage\r\n",
]


class Frames:
    def __init__(self, bus: ZenohBus, boat_id: str) -> None:
        self.lock = threading.Lock()
        self.items: list[SensorFrame] = []
        self.statuses: list[BoatStatus] = []
        bus.subscribe(KEYS.sensors(boat_id), self._on_frame)
        bus.subscribe(KEYS.status(boat_id), self._on_status)

    def _on_frame(self, sample: Sample) -> None:
        with self.lock:
            self.items.append(decode(SensorFrame, sample.payload))

    def _on_status(self, sample: Sample) -> None:
        with self.lock:
            self.statuses.append(decode(BoatStatus, sample.payload))

    def count(self) -> int:
        with self.lock:
            return len(self.items)


class Player:
    """Writes the recorded log, line by line in small bursts, to ``write`` until stopped (a live instrument bus)."""

    def __init__(self, write: Callable[[bytes], object], *, extra: list[bytes] | None = None) -> None:
        self.lines = [line + b"\r\n" for line in ZEUS.read_bytes().splitlines() if line.strip()]
        self.write = write
        self.extra = extra or []
        self.stop = threading.Event()
        self.thread = threading.Thread(target=self._run, daemon=True)

    def _run(self) -> None:
        i = burst = 0
        while not self.stop.is_set():
            # Bad lines now and then: the first bursts may reach a UDP port before the bridge has bound it.
            extra = self.extra if burst % 25 == 5 else []
            try:
                self.write(b"".join(self.lines[i : i + 20] + extra))
            except OSError:
                return  # the reader went away (a TCP client that stopped): the bus goes quiet
            i = (i + 20) % len(self.lines)
            burst += 1
            self.stop.wait(0.02)  # pacing of the simulated bus (about 1000 sentences/s), not a wait for a result

    def __enter__(self) -> Player:
        self.thread.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self.stop.set()
        self.thread.join(timeout=5)


class Lines:
    """Lines read from a file descriptor or a UDP socket on a thread of its own."""

    def __init__(self, read: Callable[[], bytes]) -> None:
        self.read = read
        self.lock = threading.Lock()
        self.items: list[str] = []
        self.stop = threading.Event()
        self.thread = threading.Thread(target=self._run, daemon=True)
        self.thread.start()

    def _run(self) -> None:
        pending = b""
        while not self.stop.is_set():
            try:
                data = self.read()
            except (OSError, TimeoutError):
                continue
            *lines, pending = (pending + data).split(b"\n")
            with self.lock:
                self.items += [line.decode("ascii", "replace").strip() for line in lines if line.strip()]

    def matching(self, prefix: str) -> list[str]:
        with self.lock:
            return [line for line in self.items if line.startswith(prefix)]

    def close(self) -> None:
        self.stop.set()
        self.thread.join(timeout=5)


@pytest.fixture
def pty() -> Iterator[tuple[int, str]]:
    master, slave = os.openpty()
    try:
        yield master, os.ttyname(slave)
    finally:
        os.close(master)
        os.close(slave)


def _bridge(start_service: Callable[..., ServiceProcess], router: RouterProcess, *args: str) -> ServiceProcess:
    proc = start_service("services.bridge", "--connect", router.endpoint, "--progress-s", "1", *args)
    proc.wait_for_line(r"bridge \S+: instruments from", timeout_s=20)
    return proc


def _udp_listener(port: int) -> tuple[socket.socket, Lines]:
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.bind(("127.0.0.1", port))
    sock.settimeout(0.2)
    return sock, Lines(lambda: sock.recv(65_536))


def test_serial_over_a_pty_frames_actuator_watchdog_and_stop(
    router: RouterProcess,
    start_service: Callable[..., ServiceProcess],
    zenoh_bus: Callable[[], ZenohBus],
    pty: tuple[int, str],
) -> None:
    """The B&G Zeus log through a pseudo-terminal that pyserial opens as the port, both ways."""
    master, device = pty
    bus = zenoh_bus()
    frames = Frames(bus, "b1")
    bridge = _bridge(
        start_service, router, "--id", "b1", "--nmea", f"serial:{device}:38400", "--actuator-out", f"serial:{device}"
    )
    out = Lines(lambda: os.read(master, 4096))
    try:
        with Player(lambda data: os.write(master, data), extra=BAD_LINES):
            wait_for(lambda: frames.count() >= 10, timeout_s=15, what="SensorFrames from the pty")
            with frames.lock:
                frame = frames.items[-1]
            # IJsselmeer, 52 deg 51' N, 5 deg 18' E (the log's header); the log's speeds and wind.
            assert frame.boat_id == "b1"
            assert 52.84 < frame.lat_deg < 52.86
            assert 5.30 < frame.lon_deg < 5.32
            assert 0.0 <= frame.sog_mps < 5.0
            assert 0.0 < frame.wind_speed_mps < 15.0
            bridge.wait_for_line(r"nmea bad checksum #1", timeout_s=5)
            bridge.wait_for_line(r"nmea bad field #1|nmea bad framing #1", timeout_s=5)

            # Before any command: the fail-safe; then the commands; then, 2 s after the last, the fail-safe again.
            wait_for(lambda: out.matching("$PSFLC"), timeout_s=5, what="actuator sentences")
            assert parse_actuator(out.matching("$PSFLC")[0]).mode == "failsafe"
            cmd = ActuatorCommand(boat_id="b1", t=1.0, rudder_rad=-0.25, sail_max_rad=0.6, mode="follow")
            publish_until(
                bus,
                KEYS.command("b1"),
                encode(cmd),
                lambda: any(parse_actuator(s).mode == "follow" for s in out.matching("$PSFLC")),
            )
            follow = next(parse_actuator(s) for s in out.matching("$PSFLC") if parse_actuator(s).mode == "follow")
            assert follow == (-0.25, 0.6, "follow")
            n = len(out.matching("$PSFLC"))
            bridge.wait_for_line(r"no command for 2\.0 s: actuators fail-safe", timeout_s=6)
            wait_for(
                lambda: parse_actuator(out.matching("$PSFLC")[-1]).mode == "failsafe",
                timeout_s=3,
                what="fail-safe after the watchdog",
            )
            assert len(out.matching("$PSFLC")) > n
        # The instruments stop: no more frames, counted and logged once (#1 was before the first sentence).
        bridge.wait_for_line(r"stale position #2", timeout_s=6)
        stopped_at = frames.count()
        bridge.wait_for_line(r"progress: frames \d+ published / \d+ skipped \(stale: heading, position", timeout_s=5)
        assert frames.count() <= stopped_at + 1
        assert bridge.stop(signal.SIGINT) == 0
    finally:
        out.close()
    assert "Traceback" not in bridge.output()


def test_udp_source_and_autopilot_output(
    router: RouterProcess, start_service: Callable[..., ServiceProcess], zenoh_bus: Callable[[], ZenohBus]
) -> None:
    """The same log as UDP datagrams in; XTE, APB and RMB out as UDP datagrams, from the boat's status and mission."""
    bus = zenoh_bus()
    frames = Frames(bus, "b2")
    in_port, out_port = free_port(), free_port()
    listener, out = _udp_listener(out_port)
    bridge = _bridge(
        start_service,
        router,
        "--id",
        "b2",
        "--nmea",
        f"udp:127.0.0.1:{in_port}",
        "--autopilot-out",
        f"udp:127.0.0.1:{out_port}",
        "--autopilot-rate-hz",
        "5",
    )
    sender = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    try:
        with Player(lambda data: sender.sendto(data, ("127.0.0.1", in_port)), extra=BAD_LINES):
            wait_for(lambda: frames.count() >= 10, timeout_s=15, what="SensorFrames from UDP")
            wait_for(lambda: bus.alive_tokens(KEYS.alive("bridge", "b2")), what="the liveliness token")
            bridge.wait_for_line(r"nmea bad checksum #1", timeout_s=5)
            mission = Mission(
                boat_id="b2",
                mission_id="ijssel",
                waypoints=(Waypoint(lat_deg=52.85, lon_deg=5.30), Waypoint(lat_deg=52.80, lon_deg=5.25)),
            )
            status = BoatStatus(
                boat_id="b2",
                mmsi=None,
                t=1.0,
                lat_deg=52.8496,
                lon_deg=5.3036,
                heading_deg=230.0,
                sog_mps=2.9,
                cog_deg=230.5,
                mode="follow",
                leg_index=0,
                cross_track_m=-120.0,
                tack=1,
                anchor_until=None,
            )

            def valid_apb() -> list[str]:
                bus.publish(KEYS.status("b2"), encode(status))  # with the mission, until routes are up
                return [s for s in out.matching("$GPAPB") if s.startswith("$GPAPB,A,A")]

            publish_until(bus, KEYS.mission("b2"), encode(mission), lambda: bool(valid_apb()))
            apb = pynmea2.parse(valid_apb()[-1], check=True)
            assert (apb.dir_steer, apb.dest_waypoint_id) == ("L", "WP1")  # right of the line: steer left
            assert float(apb.cross_track_err_mag) == pytest.approx(120 / 1852, abs=5e-4)
            assert 200.0 < float(apb.bearing_to_dest) < 240.0  # south-west leg
            rmb = pynmea2.parse(out.matching("$GPRMB")[-1], check=True)
            assert (rmb.status, rmb.dest_lat, rmb.dest_lon) == ("A", "5248.0000", "00515.0000")
            assert pynmea2.parse(out.matching("$GPXTE")[-1], check=True).correction_dir == "L"
        assert bridge.stop(signal.SIGTERM) == 0
        wait_for(lambda: not bus.alive_tokens(KEYS.alive("bridge", "b2")), what="the token gone after the stop")
    finally:
        sender.close()
        out.close()
        listener.close()
    assert "Traceback" not in bridge.output()


def test_closed_loop_sim_plays_the_instruments(
    router: RouterProcess, start_service: Callable[..., ServiceProcess], zenoh_bus: Callable[[], ZenohBus]
) -> None:
    """sim --nmea-out -> UDP -> bridge -> boat/vaimos/sensors -> boat service -> command -> sim (and the board)."""
    bus = zenoh_bus()
    frames = Frames(bus, "vaimos")
    nmea_port, board_port = free_port(), free_port()
    listener, board = _udp_listener(board_port)
    scenario = str(ROOT / "deploy" / "scenarios" / "one_boat.toml")
    try:
        bridge = _bridge(
            start_service,
            router,
            "--id",
            "vaimos",
            "--nmea",
            f"udp:127.0.0.1:{nmea_port}",
            "--actuator-out",
            f"udp:127.0.0.1:{board_port}",
            "--rate-hz",
            "20",
        )
        boat = start_service("services.boat", "--id", "vaimos", "--scenario", scenario, "--connect", router.endpoint)
        boat.wait_for_line("boat service up", timeout_s=20)
        sim = start_service(
            "services.sim",
            "--scenario",
            scenario,
            "--speed",
            "5",
            "--connect",
            router.endpoint,
            "--nmea-out",
            f"vaimos=127.0.0.1:{nmea_port}",
            "--progress-s",
            "1",
        )
        wait_for(lambda: frames.count() >= 20, timeout_s=20, what="frames made by the bridge from the sim's NMEA")
        sim.wait_for_line(r"commands fresh 1", timeout_s=10)

        def sailed() -> BoatStatus | None:
            with frames.lock:
                last = frames.statuses[-1] if frames.statuses else None
            first = frames.items[0]
            if last is None or last.mode != "follow":
                return None
            east_m = (last.lon_deg - first.lon_deg) * 111_320.0 * math.cos(math.radians(first.lat_deg))
            return last if east_m > 100.0 else None

        last = wait_for(sailed, timeout_s=60, what="the boat sailing 100 m along its first leg on NMEA instruments")
        assert isinstance(last, BoatStatus)
        with frames.lock:
            followed = [s for s in frames.statuses if s.mode == "follow"]
        # The boat starts on its line (a beam reach): it stays near it (measured: max |e| 7.4 m).
        assert max(abs(s.cross_track_m) for s in followed) < 30.0
        assert last.leg_index == 0
        wait_for(lambda: any(parse_actuator(s).mode == "follow" for s in board.matching("$PSFLC")), timeout_s=5)
        with frames.lock:
            wind = [f.wind_from_deg for f in frames.items[-50:]]
        # The scenario's steady northerly, through apparent wind and back.
        assert all(min(w, 360.0 - w) < 10.0 for w in wind)
        assert sim.stop(signal.SIGINT) == 0
        assert boat.stop(signal.SIGINT) == 0
        assert bridge.stop(signal.SIGINT) == 0
    finally:
        board.close()
        listener.close()


def _serve_once(server: socket.socket, stop: threading.Event) -> None:
    """Accept one instrument-server client and play the log to it until ``stop`` or the client goes."""
    server.settimeout(0.2)
    while not stop.is_set():
        try:
            conn, _ = server.accept()
        except TimeoutError:
            continue
        with conn, Player(conn.sendall) as player:
            stop.wait()
            player.stop.set()
        return


def test_tcp_client_reconnects_when_the_server_comes_back(
    router: RouterProcess, start_service: Callable[..., ServiceProcess], zenoh_bus: Callable[[], ZenohBus]
) -> None:
    """A TCP instrument server (a multiplexer) that goes away and comes back on the same port."""
    bus = zenoh_bus()
    frames = Frames(bus, "b3")
    port = free_port()

    def server() -> tuple[socket.socket, threading.Event, threading.Thread]:
        sock = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
        sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        sock.bind(("127.0.0.1", port))
        sock.listen(1)
        stop = threading.Event()
        thread = threading.Thread(target=_serve_once, args=(sock, stop), daemon=True)
        thread.start()
        return sock, stop, thread

    sock, stop, thread = server()
    bridge = _bridge(start_service, router, "--id", "b3", "--nmea", f"tcp:127.0.0.1:{port}")
    try:
        wait_for(lambda: frames.count() >= 5, timeout_s=15, what="frames over TCP")
        stop.set()
        thread.join(timeout=5)
        sock.close()
        bridge.wait_for_line(r"tcp:127\.0\.0\.1:\d+: lost \(closed by the peer\)", timeout_s=5)
        bridge.wait_for_line(r"stale position #2", timeout_s=6)
        before = frames.count()
        sock, stop, thread = server()
        bridge.wait_for_line(r"tcp:127\.0\.0\.1:\d+: open again", timeout_s=10)
        wait_for(lambda: frames.count() >= before + 5, timeout_s=10, what="frames after the server came back")
        assert bridge.stop(signal.SIGTERM) == 0
    finally:
        stop.set()
        thread.join(timeout=5)
        sock.close()
    assert "Traceback" not in bridge.output()
