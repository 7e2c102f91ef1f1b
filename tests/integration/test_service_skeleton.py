"""The service skeleton (runtime.run_service) on a real router, in this process: it connects, the service's
token is alive while it serves and gone when it ends, a typed subscription hands it models and counts what it
refuses, and a stop gives exit status 0."""

from __future__ import annotations

import argparse
import logging
import threading
from collections.abc import Callable, Iterator

import pytest

from common.messages import ActuatorCommand, encode
from services import runtime
from services.bus.base import Sample
from services.bus.zenoh_bus import ZenohBus
from tests.integration.conftest import RouterProcess, publish_until, wait_for

log = logging.getLogger("test.skeleton")


@pytest.fixture(autouse=True)
def _restore_root_logging() -> Iterator[None]:
    # run_service sets the root logger up (stderr); put pytest's handlers back afterwards.
    root = logging.getLogger()
    handlers, level = list(root.handlers), root.level
    try:
        yield
    finally:
        root.handlers[:] = handlers
        root.setLevel(level)


def test_a_service_on_a_real_router(router: RouterProcess, zenoh_bus: Callable[[], ZenohBus]) -> None:
    parser = argparse.ArgumentParser(prog="skel")
    runtime.add_bus_arguments(parser)
    args = parser.parse_args(["--connect", router.endpoint, "--connect-wait-s", "30", "--prefix", "skel"])
    watcher = zenoh_bus()
    got: list[ActuatorCommand] = []
    counters: list[runtime.Counters] = []

    def serve(svc: runtime.Service, prepared: None) -> None:
        counters.append(svc.counters)
        key = svc.keys.command("b1")

        def on_command(command: ActuatorCommand, sample: Sample) -> None:
            assert sample.key == key
            got.append(command)

        svc.bus.subscribe_model(svc.keys.all_boats("command"), ActuatorCommand, on_command, counters=svc.counters)
        svc.declare_alive("skel", "s1")
        alive = svc.keys.all_alive("skel")
        wait_for(lambda: watcher.alive_tokens(alive) == [svc.keys.alive("skel", "s1")], what="the token")
        command = ActuatorCommand(boat_id="b1", t=1.0, rudder_rad=0.1, sail_max_rad=0.3, mode="follow")
        publish_until(watcher, key, encode(command), lambda: got, what="a typed command")
        watcher.publish(key, b"[]")
        wait_for(lambda: svc.counters.get("bad ActuatorCommand") == 1, what="the refused command counted")
        threading.Timer(0.05, svc.stop.set).start()  # as a signal would
        runtime.wait_until_stopped(svc.stop, poll_s=0.02)

    status = runtime.run_service("skel", args, serve, logger=log, install_signals=False)
    assert status == 0
    assert [c.boat_id for c in got][:1] == ["b1"]
    assert counters[0].snapshot() == {"bad ActuatorCommand": 1}
    wait_for(lambda: watcher.alive_tokens("skel/**") == [], what="the token gone with the service")
