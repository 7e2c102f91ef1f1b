"""Command-line behaviour of ``sailfleet monitor`` / ``replay`` as processes: clean stop before a router
answers (SIGTERM -> 0, page already served), clear failures for a taken HTTP port, a missing --db and a
recording that does not exist."""

from __future__ import annotations

import signal
import socket
import urllib.request
from collections.abc import Callable
from pathlib import Path

from tests.integration.conftest import ServiceProcess, free_port


def test_serves_the_page_while_waiting_for_a_router_and_stops_on_sigterm(
    start_service: Callable[..., ServiceProcess], tmp_path: Path
) -> None:
    db = tmp_path / "v.sqlite"
    proc = start_service(
        "services.monitor", "--http", "127.0.0.1:0", "--db", str(db), "--connect", f"tcp/127.0.0.1:{free_port()}"
    )
    url = proc.wait_for_line(r"monitor page at (http://\S+)", timeout_s=30).group(1)
    with urllib.request.urlopen(url, timeout=10) as resp:
        assert b"sailfleet monitor" in resp.read()
    proc.wait_for_line(r"waiting for a Zenoh router", timeout_s=30)
    assert proc.stop(signal.SIGTERM) == 0
    assert "recorder closed" in proc.output()
    assert db.is_file()


def test_http_port_in_use_exits_1(start_service: Callable[..., ServiceProcess]) -> None:
    with socket.socket() as taken:
        taken.bind(("127.0.0.1", 0))
        taken.listen()
        port = taken.getsockname()[1]
        proc = start_service(
            "services.monitor", "--http", f"127.0.0.1:{port}", "--connect", f"tcp/127.0.0.1:{free_port()}"
        )
        assert proc.wait_exit(30) == 1
    assert f"--http 127.0.0.1:{port}: cannot listen" in proc.output()


def test_usage_errors(start_service: Callable[..., ServiceProcess], tmp_path: Path) -> None:
    export = start_service("services.monitor", "--export", str(tmp_path / "out"))
    replay = start_service("services.replay", "--db", str(tmp_path / "missing.sqlite"))
    bad_http = start_service("services.monitor", "--http", "nonsense")
    assert export.wait_exit(30) == 2
    assert "--export needs --db FILE" in export.output()
    assert replay.wait_exit(30) == 2
    assert "missing.sqlite: no such file" in replay.output()
    assert bad_http.wait_exit(30) == 2
    assert "expected HOST:PORT" in bad_http.output()
