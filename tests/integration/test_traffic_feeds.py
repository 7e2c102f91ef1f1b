"""The traffic service's AIS feeds against their real counterparts: gpsd, a WebSocket server (the websockets
library's), AIS-catcher's JSON over UDP and HTTP, and a base-station network's tag-blocked ``!BSVDM`` over TCP.

Each test runs a real router and a real ``sailfleet traffic`` process; the contacts of the recorded corpus
must reach its ContactSnapshot (``traffic/contacts``) at the positions pyais decodes from the same sentences,
through a peer that goes away and comes back; what the feed could not use is counted in the service's log.
"""

from __future__ import annotations

import contextlib
import json
import math
import re
import shutil
import signal
import socket
import subprocess
import threading
import time
import urllib.error
import urllib.request
from collections.abc import Callable, Iterator
from datetime import UTC, datetime
from functools import partial
from pathlib import Path
from typing import Any

import attrs
import pyais
import pytest

from common.ais.nmea import nmea_checksum
from common.keys import KeySpace
from common.messages import ContactSnapshot, decode, encode
from services.bus.base import Sample
from services.bus.zenoh_bus import ZenohBus, zenoh_config
from tests.integration.conftest import ROOT, RouterProcess, ServiceProcess, free_port, wait_for
from tests.unit.test_ais_json_reports import as_aisstream
from tests.unit.test_traffic_engine import status

DATA = ROOT / "tests" / "data" / "ais"
CORPUS = sorted(p for p in DATA.iterdir() if p.suffix in {".log", ".aivdm", ".txt"})
GPSD = shutil.which("gpsd") or ("/usr/sbin/gpsd" if Path("/usr/sbin/gpsd").exists() else "")


# The boat sits where the corpus is densest (the Dutch coast): the service leaves contacts beyond 500 km of the
# fleet out of its snapshot (BoxParams.max_range_m), so only those within 400 km are expected.
BOAT_LAT_DEG, BOAT_LON_DEG = 52.0, 5.0
NEAR_M = 400_000.0


def _distance_m(lat_deg: float, lon_deg: float) -> float:
    north = math.radians(lat_deg - BOAT_LAT_DEG)
    east = math.radians(lon_deg - BOAT_LON_DEG) * math.cos(math.radians(BOAT_LAT_DEG))
    return 6_371_000.0 * math.hypot(north, east)


def position_lines() -> list[tuple[bytes, Any]]:
    """One-sentence position reports (types 1-3, 18) of the corpus within 400 km of the boat and of an MMSI heard
    only once among them (so that the expected latest position is unambiguous), with pyais's decoding."""
    found: dict[int, list[tuple[bytes, Any]]] = {}
    for raw in (ln for path in CORPUS for ln in path.read_bytes().splitlines()):
        line = raw.strip()
        if not line.startswith(b"!AIVDM,1,1,"):
            continue
        try:
            msg = pyais.decode(line)
        except Exception:
            continue
        if msg.msg_type in {1, 2, 3, 18}:
            found.setdefault(msg.mmsi, []).append((line, msg))
    out = []
    for items in found.values():
        line, msg = items[0]
        valid = abs(msg.lat) <= 90 and abs(msg.lon) <= 180 and (msg.lat, msg.lon) != (0.0, 0.0)
        if len(items) == 1 and valid and _distance_m(msg.lat, msg.lon) <= NEAR_M:
            out.append((line, msg))
    assert len(out) > 200
    return out


class Shore:
    """A boat that keeps reporting (wall time) and the snapshots of the traffic service under test."""

    def __init__(self, bus: ZenohBus, keys: KeySpace) -> None:
        self.bus, self.keys = bus, keys
        self._lock = threading.Lock()
        self.latest: ContactSnapshot | None = None
        self._stop = threading.Event()
        bus.subscribe(keys.contacts(), self._on_snapshot)
        self._thread = threading.Thread(target=self._report, daemon=True)
        self._thread.start()

    def _report(self) -> None:
        while not self._stop.is_set():
            with contextlib.suppress(Exception):
                self.bus.publish(
                    self.keys.status("b1"), encode(status(time.time(), lat_deg=BOAT_LAT_DEG, lon_deg=BOAT_LON_DEG))
                )
            self._stop.wait(0.5)

    def _on_snapshot(self, sample: Sample) -> None:
        snap = decode(ContactSnapshot, sample.payload)
        with self._lock:
            self.latest = snap

    def contacts(self) -> dict[int, Any]:
        with self._lock:
            snap = self.latest
        return {} if snap is None else {c.mmsi: c for c in snap.contacts}

    def wait_for_contacts(self, expected: list[tuple[bytes, Any]], what: str, timeout_s: float = 30.0) -> None:
        mmsis = {m.mmsi for _, m in expected}
        try:
            wait_for(lambda: mmsis <= set(self.contacts()), timeout_s, what)
        except BaseException:
            missing = mmsis - set(self.contacts())
            pytest.fail(f"{what}: {len(missing)} of {len(mmsis)} contacts missing, e.g. {sorted(missing)[:5]}")
        got = self.contacts()
        for _, msg in expected:
            c = got[msg.mmsi]
            assert abs(c.lat_deg - msg.lat) <= 1e-6, (msg, c)
            assert abs(c.lon_deg - msg.lon) <= 1e-6, (msg, c)
            if msg.speed < 102.2:
                assert c.sog_mps == pytest.approx(msg.speed * 1852.0 / 3600.0, abs=1e-9), (msg, c)
            if msg.course < 360.0 and msg.speed >= 0.5:
                assert c.cog_deg == pytest.approx(msg.course, abs=1e-6), (msg, c)

    def close(self) -> None:
        self._stop.set()
        self._thread.join(2.0)


@pytest.fixture
def shore(router: RouterProcess) -> Iterator[Callable[[str], Shore]]:
    made: list[tuple[ZenohBus, Shore]] = []

    def make(prefix: str) -> Shore:
        bus = ZenohBus.open(zenoh_config(connect=[router.endpoint]), wait_s=10.0)
        s = Shore(bus, KeySpace(prefix))
        made.append((bus, s))
        return s

    try:
        yield make
    finally:
        for bus, s in made:
            s.close()
            bus.close()


def traffic(
    start_service: Callable[..., ServiceProcess], router: RouterProcess, prefix: str, *args: str
) -> ServiceProcess:
    svc = start_service(
        "services.traffic", "--connect", router.endpoint, "--prefix", prefix, "--time-base", "wall",
        "--warmup-s", "0", "--period-s", "1", *args,
    )  # fmt: skip
    svc.wait_for_line("traffic service .* up", timeout_s=30.0)
    return svc


def _assert_dated(watch: Shore, sent_s: float, delayed: set[int], on_arrival: set[int]) -> None:
    """Ages at the snapshot's time, less the time since sending: a message stamped 45 s back by its feed, its fix
    made then, is at least 43 s old (the stamp widens the reception interval back, so its UTC second is
    believed although older than the table's 30 s window); one dated on arrival at most 32 s (a recorded
    second within the window, else the arrival)."""
    snap = watch.latest
    assert snap is not None
    since = snap.t - sent_s
    ages = {c.mmsi: c.age_s - since for c in snap.contacts}
    assert all(ages[m] >= 43.0 for m in delayed), {m: ages[m] for m in delayed}
    assert all(ages[m] <= 32.0 for m in on_arrival), {m: ages[m] for m in on_arrival}


def _stop(svc: ServiceProcess) -> str:
    assert svc.stop(signal.SIGINT) == 0, svc.output()
    return svc.output()


# ----------------------------------------------------------------------------------------------------- gpsd


class _Watcher:
    """A client of gpsd's JSON stream that counts what it reported."""

    def __init__(self, sock: socket.socket) -> None:
        self.sock = sock
        self.data = b""
        sock.sendall(b'?WATCH={"enable":true,"json":true};\n')
        sock.settimeout(0.1)

    def reported(self, n: int) -> bool:
        return self.poll(b'"class":"AIS"') >= n

    def poll(self, marker: bytes) -> int:
        with contextlib.suppress(TimeoutError):
            self.data += self.sock.recv(65_536)
        return self.data.count(marker)


class Gpsd:
    """A real gpsd reading AIS from a UDP port, serving JSON on a TCP port (both random), stopped by the test."""

    def __init__(self, tmp: Path) -> None:
        assert GPSD
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
            s.bind(("127.0.0.1", 0))
            self.udp_port: int = s.getsockname()[1]
        self.port = free_port()
        self.control = tmp / "gpsd.sock"
        self.proc: subprocess.Popen[bytes] | None = None

    def start(self) -> Gpsd:
        self.proc = subprocess.Popen(
            [GPSD, "-N", "-n", "-S", str(self.port), "-F", str(self.control), f"udp://127.0.0.1:{self.udp_port}"],
            stdout=subprocess.DEVNULL,
            stderr=subprocess.DEVNULL,
        )

        def listening() -> bool:
            with contextlib.suppress(OSError), socket.create_connection(("127.0.0.1", self.port), timeout=0.5):
                return True
            return False

        wait_for(listening, 15.0, f"gpsd listening on {self.port}")
        return self

    def send(self, lines: list[bytes], batch: int = 10) -> None:
        """Send ``lines`` as datagrams, ``batch`` at a time, each batch once gpsd has reported the previous one to
        a watcher of its own: gpsd drops datagrams sent faster than it reads them (535 of 814 in one burst)."""
        with socket.create_connection(("127.0.0.1", self.port), timeout=5.0) as sock:
            watcher = _Watcher(sock)
            wait_for(lambda: watcher.poll(b'"class":"WATCH"') > 0, 10.0, "gpsd's WATCH reply")
            with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as u:
                for i in range(0, len(lines), batch):
                    for line in lines[i : i + batch]:
                        u.sendto(line + b"\r\n", ("127.0.0.1", self.udp_port))
                    done = min(i + batch, len(lines))
                    wait_for(partial(watcher.reported, done), 10.0, f"gpsd reporting {done} messages")

    def stop(self) -> None:
        if self.proc is not None and self.proc.poll() is None:
            self.proc.terminate()
            try:
                self.proc.wait(5.0)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait(5.0)
        self.proc = None


@pytest.mark.skipif(not GPSD, reason="gpsd is not installed (make test installs the Debian package)")
def test_gpsd_feeds_contacts_and_is_reconnected_after_it_restarts(
    router: RouterProcess, start_service: Callable[..., ServiceProcess], shore: Callable[[str], Shore], tmp_path: Path
) -> None:
    lines = position_lines()
    first, second = lines[: len(lines) // 2], lines[len(lines) // 2 :]
    gpsd = Gpsd(tmp_path).start()
    try:
        watch = shore("gpsd")
        svc = traffic(start_service, router, "gpsd", "--gpsd", f"127.0.0.1:{gpsd.port}")
        svc.wait_for_line(r"gpsd feed connected: .* \(connection 1\)", timeout_s=15.0)
        gpsd.send([ln for ln, _ in first])
        watch.wait_for_contacts(first, "the first half of the log through gpsd")
        gpsd.stop()  # the peer goes away ...
        svc.wait_for_line(r"gpsd .* (closed the connection|Connection refused)", timeout_s=15.0)
        gpsd.start()  # ... and comes back on the same port: the input reconnects (backoff of at most 2 s here)
        svc.wait_for_line(r"gpsd feed connected: .* \(connection 2\)", timeout_s=20.0)
        gpsd.send([ln for ln, _ in second])
        watch.wait_for_contacts(second, "the second half of the log through the restarted gpsd")
        assert svc.running
        out = _stop(svc)
        assert "failed cycle" not in out
    finally:
        gpsd.stop()


# ---------------------------------------------------------------------------------------------- WebSocket


def _go_time(t: float) -> str:
    """aisstream's ``time_utc`` format (Go's time.String())."""
    when = datetime.fromtimestamp(t, UTC)
    return when.strftime("%Y-%m-%d %H:%M:%S.") + f"{when.microsecond:06d}000 +0000 UTC"


def test_websocket_feed_of_decoded_messages_reconnects_and_counts_what_it_cannot_use(
    router: RouterProcess, start_service: Callable[..., ServiceProcess], shore: Callable[[str], Shore]
) -> None:
    from websockets.sync.server import ServerConnection, serve

    lines = position_lines()
    first, second = lines[: len(lines) // 2], lines[len(lines) // 2 :]
    subscriptions: list[str] = []
    done = threading.Event()
    connections = 0
    sent_at: list[float] = []
    delayed = {m.mmsi for _, m in second[1::2]}

    def handler(conn: ServerConnection) -> None:
        nonlocal connections
        connections += 1
        subscriptions.append(str(conn.recv(timeout=5.0)))
        batch = first if connections == 1 else second
        now = time.time()
        sent_at.append(now)
        for i, (_, msg) in enumerate(batch):
            # Second connection: every other message stamped 45 s back, the first one 30 s ahead (implausible).
            stamp = now - 45.0 if msg.mmsi in delayed else now + 30.0 if connections == 2 and i == 0 else now
            sent = _measured_at(msg, stamp) if msg.mmsi in delayed else msg
            conn.send(json.dumps(as_aisstream(sent, _go_time(stamp))))
        if connections == 1:
            conn.send("{not json")
            conn.send(json.dumps({"MessageType": "PositionReport", "Message": {"PositionReport": {"Valid": False}}}))
            conn.send(json.dumps({"MessageType": "UnknownMessage", "Message": {}}))  # ignored, not counted
            conn.close()  # the peer goes away
            return
        done.wait(60.0)

    port = free_port()
    server = serve(handler, "127.0.0.1", port)
    thread = threading.Thread(target=server.serve_forever, daemon=True)
    thread.start()
    try:
        watch = shore("ws")
        subscribe = '{"APIKey": "test", "BoundingBoxes": [[[-90, -180], [90, 180]]]}'
        svc = traffic(
            start_service, router, "ws", "--websocket", f"ws://127.0.0.1:{port}/v0/stream",
            "--websocket-subscribe", subscribe,
        )  # fmt: skip
        watch.wait_for_contacts(first, "the first connection's messages")
        svc.wait_for_line(r"WebSocket feed connected: .* \(connection 2\)", timeout_s=20.0)
        watch.wait_for_contacts(second, "the second connection's messages")
        assert subscriptions == [subscribe, subscribe]
        _assert_dated(watch, sent_at[1], delayed, {m.mmsi for _, m in second} - delayed)
        done.set()
        out = _stop(svc)
        assert re.search(r"unusable WebSocket message=2\b", out), out
        assert re.search(r"implausible WebSocket time=1\b", out), out
    finally:
        done.set()
        server.shutdown()
        thread.join(5.0)


# -------------------------------------------------------------------------------------------- AIS-catcher


def _aiscatcher(line: bytes, msg: Any, rx_s: float) -> dict[str, Any]:
    """What AIS-catcher -o 5 sends for one received sentence (its documented layout)."""
    rxtime = datetime.fromtimestamp(rx_s, UTC).strftime("%Y%m%d%H%M%S")
    return {"class": "AIS", "device": "AIS-catcher", "rxtime": rxtime, "scaled": True, "channel": "A",
            "nmea": [line.decode()], "signalpower": -40.0, "ppm": 0.0, "type": msg.msg_type, "mmsi": msg.mmsi,
            "lat": msg.lat, "lon": msg.lon}  # fmt: skip


def test_aiscatcher_json_over_udp_and_http_post(
    router: RouterProcess, start_service: Callable[..., ServiceProcess], shore: Callable[[str], Shore]
) -> None:
    lines = position_lines()
    over_udp, over_http = lines[: len(lines) // 2], lines[len(lines) // 2 :]
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        udp_port = s.getsockname()[1]
    http_port = free_port()
    watch = shore("catcher")
    svc = traffic(
        start_service, router, "catcher", "--aiscatcher-udp-port", str(udp_port),
        "--aiscatcher-http-port", str(http_port),
    )  # fmt: skip
    svc.wait_for_line("AIS-catcher JSON over HTTP POST on port", timeout_s=10.0)
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as u:
        for line, msg in over_udp:
            u.sendto(json.dumps(_aiscatcher(line, msg, time.time())).encode(), ("127.0.0.1", udp_port))
        u.sendto(b"{not json", ("127.0.0.1", udp_port))
    watch.wait_for_contacts(over_udp, "AIS-catcher messages over UDP")
    body: dict[str, Any] = {"protocol": "jsonaiscatcher", "encodetime": "20260101000000", "stationid": "test",
            "msgs": [_aiscatcher(line, msg, time.time()) for line, msg in over_http]}  # fmt: skip
    body["msgs"].append({"class": "AIS", "type": 1, "mmsi": 1, "lat": 1.0, "lon": 1.0})  # no "nmea": unusable
    url = f"http://127.0.0.1:{http_port}/"
    request = urllib.request.Request(url, data=json.dumps(body).encode(), headers={"Content-Type": "application/json"})
    with urllib.request.urlopen(request, timeout=10.0) as reply:
        assert reply.status == 200
    with pytest.raises(urllib.error.HTTPError) as bad:
        urllib.request.urlopen(urllib.request.Request(url, data=b"[1, 2"), timeout=10.0)
    assert bad.value.code == 400
    bad.value.close()
    watch.wait_for_contacts(over_http, "AIS-catcher messages over HTTP POST")
    out = _stop(svc)
    assert re.search(r"unusable AIS-catcher message=3\b", out), out


# ------------------------------------------------------------------------------- base-station network (TCP)


def _measured_at(msg: Any, t_s: float) -> Any:
    """``msg`` with its UTC second that of ``t_s``: a late message's fix was made when its feed says it arrived
    there, so the table, which dates a fix by that second, gets a sentence as a real late feed sends it."""
    return attrs.evolve(msg, second=int(t_s) % 60)


def _line(msg: Any) -> bytes:
    return pyais.encode_msg(msg, sentence_type="VDM")[0].encode()


def _bs(line: bytes, source: str, c_s: float | None) -> bytes:
    """``line`` as a base station network relays it: talker BS, a tag block with ``s:`` and ``c:``."""
    body = b"BS" + line[3 : line.rindex(b"*")]
    sentence = b"!" + body + b"*%02X" % nmea_checksum(body)
    tag = f"s:{source}" + ("" if c_s is None else f",c:{int(c_s)}")
    return b"\\" + tag.encode() + b"*%02X\\" % nmea_checksum(tag.encode()) + sentence


def test_base_station_network_over_tcp_with_tag_blocks_reconnects(
    router: RouterProcess, start_service: Callable[..., ServiceProcess], shore: Callable[[str], Shore]
) -> None:
    lines = position_lines()
    first, second = lines[: len(lines) // 2], lines[len(lines) // 2 :]
    listener = socket.create_server(("127.0.0.1", 0))
    port = listener.getsockname()[1]
    listener.settimeout(0.5)
    done = threading.Event()
    served: list[float] = []
    delayed = {m.mmsi for _, m in second[::2]}

    def serve() -> None:
        while not done.is_set() and len(served) < 2:
            try:
                conn, _ = listener.accept()
            except TimeoutError:
                continue
            with conn:
                now = time.time()
                if not served:
                    payload = [_bs(ln, "2573305", now) for ln, _ in first]
                    payload.append(_bs(first[0][0], "2573305", now)[:-2] + b"00")  # a bad checksum
                else:
                    # Every other line dated 45 s ago by its tag block: those contacts must be that old.
                    payload = [
                        _bs(_line(_measured_at(m, now - 45.0)), "2573105", now - 45.0)
                        if m.mmsi in delayed
                        else _bs(ln, "2573105", None)
                        for ln, m in second
                    ]
                conn.sendall(b"\r\n".join(payload) + b"\r\n")
                served.append(now)
                if len(served) == 2:
                    done.wait(60.0)
            # leaving the block closes the connection: the peer goes away

    thread = threading.Thread(target=serve, daemon=True)
    thread.start()
    try:
        watch = shore("bs")
        svc = traffic(start_service, router, "bs", "--tcp", f"127.0.0.1:{port}")
        watch.wait_for_contacts(first, "the first connection's lines")
        wait_for(lambda: len(served) == 2, 20.0, "the feed reconnecting")
        watch.wait_for_contacts(second, "the second connection's lines")
        _assert_dated(watch, served[1], delayed, {m.mmsi for _, m in second} - delayed)
        done.set()
        out = _stop(svc)
        assert out.count("AIS feed connected") >= 2, out
        assert re.search(r"'bad_checksum': [1-9]", out), out
    finally:
        done.set()
        thread.join(5.0)
        listener.close()
