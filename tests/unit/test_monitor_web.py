"""services.monitor.web: routes, JSON answers, static files, SSE pushes, errors, closing."""

from __future__ import annotations

import http.client
import json
from collections.abc import Iterator
from typing import Any

import pytest

from common.errors import ServiceError
from services.monitor.state import FleetState
from services.monitor.web import SSE_RETRY_S, MonitorHttpServer, parse_http_address
from tests.unit.test_monitor_state import mission, snapshot, status, verdict


@pytest.fixture
def server() -> Iterator[MonitorHttpServer]:
    state = FleetState()
    srv = MonitorHttpServer(
        state, "127.0.0.1", 0, config={"tile_url": None}, extra=lambda: {"bad_input": {"x": 1}}, min_push_s=0.01
    )
    srv.start()
    try:
        yield srv
    finally:
        srv.close()


def _get(srv: MonitorHttpServer, path: str, method: str = "GET") -> tuple[int, str, bytes]:
    host, port = srv.address
    conn = http.client.HTTPConnection(host, port, timeout=10)
    try:
        conn.request(method, path)
        resp = conn.getresponse()
        return resp.status, resp.getheader("Content-Type") or "", resp.read()
    finally:
        conn.close()


def test_state_boats_track_contacts_services(server: MonitorHttpServer) -> None:
    state = server.state
    state.on_status(status("b1", t=1.0), 1.0)
    state.on_status(status("b1", t=2.0, lat=48.2501), 2.0)
    state.on_mission(mission("b1"), 3.0)
    state.on_verdict(verdict("b1"), 4.0)
    state.on_contacts(snapshot(), 5.0)
    state.on_alive("sailfleet/@v1/alive/boat/b1", "boat", "b1", True, 6.0)
    code, ctype, body = _get(server, "/api/state")
    assert (code, ctype) == (200, "application/json")
    data = json.loads(body)
    assert data["boats"]["b1"]["status"]["lat_deg"] == 48.2501
    assert data["boats"]["b1"]["mission"]["mission_id"] == "m1"
    assert data["server"]["bad_input"] == {"x": 1}
    assert data["server"]["now_s"] > 0
    assert json.loads(_get(server, "/api/boats")[2]) == {"boats": ["b1"]}
    track = json.loads(_get(server, "/api/boats/b1/track")[2])
    assert track["points"] == [[1.0, 48.25, -4.95], [2.0, 48.2501, -4.95]]
    assert json.loads(_get(server, "/api/boats/b1")[2])["verdict"]["action"] == "normal"
    assert json.loads(_get(server, "/api/contacts")[2])["contacts"][0]["mmsi"] == 228100101
    assert json.loads(_get(server, "/api/services")[2])[0]["role"] == "boat"
    # The page polls /api/state at the stream's reconnection period while the stream is down.
    assert json.loads(_get(server, "/api/config")[2]) == {"tile_url": None, "sse_retry_s": SSE_RETRY_S}


def test_static_files_and_errors(server: MonitorHttpServer) -> None:
    code, ctype, body = _get(server, "/")
    assert code == 200
    assert ctype.startswith("text/html")
    assert b"/static/app.js" in body
    assert b"http://" not in body  # nothing from the internet
    assert b"https://" not in body
    for name in ("app.js", "style.css"):
        code, _, body = _get(server, f"/static/{name}")
        assert code == 200
        assert body
        assert b"https://" not in body  # no CDN
    assert _get(server, "/static/../recorder.py")[0] == 404
    assert _get(server, "/api/boats/nope/track")[0] == 404
    assert _get(server, "/api/boats/bad$id")[0] == 404
    assert _get(server, "/nothing")[0] == 404
    assert _get(server, "/api/state", method="POST")[0] == 405
    for method in ("PUT", "DELETE", "PATCH", "OPTIONS"):
        assert _get(server, "/api/state", method=method)[0] == 405, method
    assert _get(server, "/api/state", method="BREW")[0] == 501  # not an HTTP method at all
    assert _get(server, "/healthz")[2] == b"ok\n"
    code, _, body = _get(server, "/api/state", method="HEAD")
    assert (code, body) == (200, b"")


def _events(resp: http.client.HTTPResponse, n: int) -> list[dict[str, Any]]:
    out: list[dict[str, Any]] = []
    event = ""
    while len(out) < n:
        line = resp.fp.readline().decode().rstrip("\n")
        if line.startswith("event: "):
            event = line[7:]
        elif line.startswith("data: ") and event == "state":
            out.append(json.loads(line[6:]))
    return out


def test_sse_pushes_the_state_on_change(server: MonitorHttpServer) -> None:
    host, port = server.address
    conn = http.client.HTTPConnection(host, port, timeout=10)
    try:
        conn.request("GET", "/api/events")
        resp = conn.getresponse()
        assert resp.status == 200
        assert resp.getheader("Content-Type") == "text/event-stream"
        assert resp.readline() == f"retry: {SSE_RETRY_S * 1000}\n".encode()  # what the page says it does
        (first,) = _events(resp, 1)
        assert first["boats"] == {}
        server.state.on_status(status("b9", t=5.0), 1.0)
        (second,) = _events(resp, 1)
        assert list(second["boats"]) == ["b9"]
        assert second["version"] != first["version"]
    finally:
        conn.close()


def test_close_ends_streams_and_frees_the_port() -> None:
    srv = MonitorHttpServer(FleetState(), "127.0.0.1", 0)
    srv.start()
    host, port = srv.address
    conn = http.client.HTTPConnection(host, port, timeout=10)
    conn.request("GET", "/api/events")
    resp = conn.getresponse()
    _events(resp, 1)
    srv.close()
    srv.close()  # idempotent
    assert resp.fp.read() is not None  # the stream ends (EOF) instead of hanging
    conn.close()
    again = MonitorHttpServer(FleetState(), host, port)  # the port is free again
    again.close()


def test_parse_http_address() -> None:
    assert parse_http_address("127.0.0.1:8080") == ("127.0.0.1", 8080)
    assert parse_http_address("[::1]:0") == ("::1", 0)
    for bad in ("8080", "host:", "host:99999", ":80", "h:x"):
        with pytest.raises(ServiceError, match="--http"):
            parse_http_address(bad)


def test_port_in_use_is_a_clear_error(server: MonitorHttpServer) -> None:
    host, port = server.address
    with pytest.raises(ServiceError, match=f"--http {host}:{port}: cannot listen"):
        MonitorHttpServer(FleetState(), host, port)
