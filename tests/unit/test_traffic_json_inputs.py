"""The traffic service's decoded-JSON AIS inputs on loopback: counting, reconnecting with backoff, HTTP replies."""

from __future__ import annotations

import json
import logging
import socket
import threading
import urllib.error
import urllib.request
from collections.abc import Iterator

import pytest

from services import runtime
from services.traffic import service
from services.traffic.inputs import (
    AisCatcherHttpInput,
    AisCatcherUdpInput,
    AisQueue,
    GpsdAisInput,
    WebSocketAisInput,
)
from tests.integration.conftest import wait_for

LINE = "!AIVDM,1,1,,A,13HOI:0P0000VOHLCnHQKwvL05Ip,0*23"
GPSD_AIS = {"class": "AIS", "type": 1, "mmsi": 227006760, "scaled": False, "lat": 29_416_666, "lon": -2_833_333,
            "speed": 0, "course": 3600, "heading": 511, "second": 14}  # fmt: skip


@pytest.fixture
def counters() -> runtime.Counters:
    return runtime.Counters(logging.getLogger("test"))


class OneShotServer:
    """A TCP server on a free port that sends each accepted connection ``replies[i]`` and closes it."""

    def __init__(self, replies: list[bytes]) -> None:
        self.sock = socket.create_server(("127.0.0.1", 0))
        self.sock.settimeout(0.2)
        self.port: int = self.sock.getsockname()[1]
        self.replies = replies
        self.accepted = 0
        self.requests: list[bytes] = []
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()

    def _run(self) -> None:
        while not self._stop.is_set() and self.accepted < len(self.replies):
            try:
                conn, _ = self.sock.accept()
            except TimeoutError:
                continue
            with conn:
                conn.settimeout(2.0)
                self.requests.append(conn.recv(4096))
                conn.sendall(self.replies[self.accepted])
                self.accepted += 1

    def close(self) -> None:
        self._stop.set()
        self._thread.join(2.0)
        self.sock.close()


@pytest.fixture
def gpsd_server() -> Iterator[OneShotServer]:
    first = json.dumps({"class": "VERSION", "release": "3.22"}) + "\n" + json.dumps(GPSD_AIS) + "\n{broken\n"
    second = json.dumps({**GPSD_AIS, "mmsi": 227006761}) + "\n" + json.dumps({**GPSD_AIS, "heading": 999}) + "\n"
    server = OneShotServer([first.encode(), second.encode()])
    yield server
    server.close()


def test_gpsd_input_watches_counts_and_reconnects(gpsd_server: OneShotServer, counters: runtime.Counters) -> None:
    queue = AisQueue()
    feed = GpsdAisInput(queue, "127.0.0.1", gpsd_server.port, counters, retry_s=0.05).start()
    try:
        wait_for(lambda: feed.connects == 2 and feed.messages == 4, 10.0, "two sessions of gpsd reports")
    finally:
        feed.close()
    assert gpsd_server.requests[0] == GpsdAisInput.WATCH  # unscaled: the raw integers
    assert [c.source for c in queue.drain()] == [f"gpsd:127.0.0.1:{gpsd_server.port}"] * 2
    assert feed.unusable == 2  # the broken line and the heading of 999
    assert feed.ignored == 1  # the VERSION report
    assert counters.get("unusable gpsd message") == 2


def test_a_feed_that_is_not_there_is_retried_with_growing_delays(counters: runtime.Counters) -> None:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]  # closed again: nothing listens there
    feed = GpsdAisInput(AisQueue(), "127.0.0.1", port, counters, retry_s=0.01).start()
    try:
        wait_for(lambda: feed.failures >= 4, 10.0, "four failed connections")
    finally:
        feed.close()
    assert feed.connects == 0
    assert not feed.running


def test_websocket_input_refuses_other_urls() -> None:
    with pytest.raises(ValueError, match="--websocket"):
        WebSocketAisInput(AisQueue(), "http://example.org/")


def test_aiscatcher_udp_input_counts_bad_datagrams(counters: runtime.Counters) -> None:
    queue = AisQueue()
    feed = AisCatcherUdpInput(queue, "127.0.0.1", 0, counters, unix=lambda: 1_659_122_171.0).start()
    good = {"class": "AIS", "rxtime": "20220729191610", "nmea": [LINE], "type": 1}
    try:
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as u:
            u.sendto(json.dumps(good).encode() + b"\n" + json.dumps(good).encode(), ("127.0.0.1", feed.port))
            u.sendto(b"\xff\xfe not json", ("127.0.0.1", feed.port))
            u.sendto(json.dumps({**good, "rxtime": "20300101000000"}).encode(), ("127.0.0.1", feed.port))
        wait_for(lambda: feed.messages == 3 and feed.unusable == 1, 10.0, "four datagrams")
    finally:
        feed.close()
    chunks = queue.drain()
    assert len(chunks) == 3
    assert chunks[0].data.startswith(b"\\c:1659122170*")
    assert chunks[2].data.startswith(b"!AIVDM")  # its rxtime is years ahead: undated, counted
    assert counters.get("implausible AIS-catcher time") == 1


def test_aiscatcher_http_input_answers_and_counts(counters: runtime.Counters) -> None:
    queue = AisQueue()
    feed = AisCatcherHttpInput(queue, "127.0.0.1", 0, counters).start()
    url = f"http://127.0.0.1:{feed.port}/"
    try:
        body = {"protocol": "jsonaiscatcher", "msgs": [{"class": "AIS", "nmea": [LINE]}, {"class": "AIS"}]}
        with urllib.request.urlopen(urllib.request.Request(url, data=json.dumps(body).encode()), timeout=5.0) as r:
            assert r.status == 200
        for data, code in ((b"{", 400), (b"", 400)):
            with pytest.raises(urllib.error.HTTPError) as err:
                urllib.request.urlopen(urllib.request.Request(url, data=data), timeout=5.0)
            assert err.value.code == code
            err.value.close()
    finally:
        feed.close()
    assert len(queue.drain()) == 1
    assert (feed.posts, feed.messages, feed.unusable) == (3, 2, 3)
    assert counters.get("unusable AIS-catcher message") == 3


def test_cli_accepts_the_feeds_and_refuses_a_bad_websocket_url() -> None:
    args = service.build_parser().parse_args(
        ["--gpsd", "127.0.0.1:2947", "--websocket", "wss://stream.aisstream.io/v0/stream",
         "--websocket-subscribe", "@key.json", "--aiscatcher-udp-port", "10111", "--aiscatcher-http-port", "0"]
    )  # fmt: skip
    assert (args.gpsd, args.aiscatcher_udp_port, args.aiscatcher_http_port) == ("127.0.0.1:2947", 10111, 0)
    assert service.main(["--websocket", "http://x/", "--connect", "tcp/127.0.0.1:1"]) == 2
    assert service.main(["--gpsd", "nohost", "--connect", "tcp/127.0.0.1:1"]) == 2
    assert service.main(["--websocket-subscribe", "@/nonexistent/key", "--connect", "tcp/127.0.0.1:1"]) == 2
