"""Failover between routers listed in a generated client configuration file (docs/deploy.md, scale-out).

Zenoh 1.10 with ``connect/timeout_ms`` > 0 retries only the first listed endpoint: a dead first router hides a
live second one. ``make_acl.client_config`` therefore writes ``timeout_ms: 0``; these tests open sessions from
such a file, as a service started with ``--zenoh-config FILE`` does, against real router processes.
"""

from __future__ import annotations

import argparse
import json
import threading
from pathlib import Path

import zenoh

from services import acl as make_acl
from services import runtime
from services.bus.base import Sample
from tests.integration.conftest import RouterProcess, free_port, publish_until, wait_for


def _client_file(tmp_path: Path, endpoints: list[str]) -> Path:
    path = tmp_path / "client.json5"
    path.write_text(json.dumps(make_acl.client_config("monitor", None, connect=endpoints)))
    return path


def test_a_generated_client_file_skips_a_dead_first_router(tmp_path: Path) -> None:
    dead, live = free_port(), RouterProcess(free_port())
    try:
        live.start()
        path = _client_file(tmp_path, [f"tcp/127.0.0.1:{dead}", live.endpoint])
        # Zenoh alone, from the file: one attempt must reach the second router.
        session = zenoh.open(zenoh.Config.from_file(str(path)))
        try:
            assert len(list(session.info.routers_zid())) == 1
        finally:
            session.close()  # type: ignore[no-untyped-call]
        # The way a service opens it (--zenoh-config FILE, no --connect).
        args = argparse.Namespace(connect=[], zenoh_config=str(path), connect_wait_s=10.0)
        with runtime.open_bus(args) as sub, runtime.open_bus(args) as pub:
            got: list[Sample] = []
            sub.subscribe("failover/test", got.append)
            publish_until(pub, "failover/test", b"{}", lambda: got, what="a message through the second router")
    finally:
        live.terminate_quietly()


def test_a_client_moves_to_the_other_router_when_its_router_dies(tmp_path: Path) -> None:
    first, second = RouterProcess(free_port()), RouterProcess(free_port())
    try:
        second.start()
        path = _client_file(tmp_path, [first.endpoint, second.endpoint])
        args = argparse.Namespace(connect=[], zenoh_config=str(path), connect_wait_s=10.0)
        with runtime.open_bus(args) as bus:
            session = bus.session  # type: ignore[attr-defined]
            on_second = {str(z) for z in session.info.routers_zid()}
            assert len(on_second) == 1
            first.start()
            second.kill()
            moved = threading.Event()

            def on_first() -> bool:
                zids = {str(z) for z in session.info.routers_zid()}
                if zids and not zids & on_second:
                    moved.set()
                return moved.is_set()

            wait_for(on_first, 15.0, "the client to reconnect to the first router")
    finally:
        first.terminate_quietly()
        second.terminate_quietly()
