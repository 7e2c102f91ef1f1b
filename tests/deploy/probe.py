"""A passive Zenoh observer for the deployment tests: one JSON line per sample on stdout.

``python -m tests.deploy.probe --connect ENDPOINT [--zenoh-config FILE] [--recover] --key KEYEXPR [--key ...]``

``--recover``: subscribe through the bus seam with recovery (``Bus.subscribe(..., recover=True)``), as the
monitor's recorder does: it then also prints what history publishers published while it could not hear them.

Each line is ``{"w": wall time (UNIX s), "k": key, ...}`` plus, for JSON payloads, the fields the tests
look at (``t``, ``mode``, ``leg_index``, ``action``, ``valid_until``, ``boat_id``). Prints ``probe ready``
once subscribed; stops on SIGINT/SIGTERM and closes its session. It runs inside a network namespace
(``ip netns exec``), where the test process cannot reach the routers itself.
"""

from __future__ import annotations

import argparse
import json
import sys
import threading
import time

import zenoh

from services import runtime
from services.bus.base import Sample
from services.bus.zenoh_bus import ZenohBus, zenoh_config

__all__ = ["main"]

_FIELDS = ("t", "mode", "leg_index", "action", "valid_until", "boat_id", "anchor_until")


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="probe")
    parser.add_argument("--connect", action="append", default=[])
    parser.add_argument("--zenoh-config", default=None)
    parser.add_argument("--key", action="append", required=True)
    parser.add_argument("--recover", action="store_true")
    args = parser.parse_args(argv)
    stop = runtime.install_stop_handlers()
    lock = threading.Lock()

    def emit(key: str, payload: bytes) -> None:
        line: dict[str, object] = {"w": time.time(), "k": key}
        try:
            body = json.loads(payload)
        except ValueError:
            body = None
        if isinstance(body, dict):
            line.update({f: body[f] for f in _FIELDS if f in body})
        with lock:
            sys.stdout.write(json.dumps(line) + "\n")
            sys.stdout.flush()

    config = zenoh_config(connect=args.connect, config_file=args.zenoh_config)
    if args.recover:
        with ZenohBus.open(config, stop=stop) as bus:

            def on_sample(sample: Sample) -> None:
                emit(sample.key, sample.payload)

            for key in args.key:
                bus.subscribe(key, on_sample, recover=True)
            sys.stdout.write("probe ready\n")
            sys.stdout.flush()
            stop.wait()
            sys.stdout.write(f"probe missed {bus.missed_samples}\n")
        return 0

    def on_zsample(sample: zenoh.Sample) -> None:
        emit(str(sample.key_expr), sample.payload.to_bytes())

    config.insert_json5("connect/timeout_ms", "-1")  # wait for the router (it may start after us)
    with zenoh.open(config) as session:
        subscribers = [session.declare_subscriber(key, on_zsample) for key in args.key]
        sys.stdout.write("probe ready\n")
        sys.stdout.flush()
        stop.wait()
        for subscriber in subscribers:
            subscriber.undeclare()  # type: ignore[no-untyped-call]
    return 0


if __name__ == "__main__":
    sys.exit(main())
