"""``sailfleet signalk``: the fleet's boats and the traffic contacts as Signal K vessels, for chart plotters.

Subscribes to every boat's ``boat/*/status`` and to ``traffic/contacts``, turns them into Signal K deltas
(:func:`common.signalk.status_delta`, :func:`common.signalk.contact_delta`) and sends them over one WebSocket to
a Signal K server (``ws://HOST:PORT/signalk/v1/stream?subscribe=none``), which keeps them in its vessel tree
and passes them to every chart plotter connected to it. The latest delta of each vessel is kept and sent every
``1 / --rate-hz`` seconds, so a burst of statuses costs one delta per vessel and a server that is away costs
memory for one delta per vessel, sent when it is back (reconnecting with backoff). A contact with the MMSI of a
fleet boat is not sent again: the boat's own status is the better source.

Bad input on the bus is counted (``bad BoatStatus``, ``bad ContactSnapshot``) and never stops the service;
liveliness token ``alive/signalk/{--id}``; SIGINT/SIGTERM stop it (exit 0).
"""

from __future__ import annotations

import argparse
import json
import logging
import threading
import time
from collections.abc import Callable
from typing import Any

from common.errors import ConfigError
from common.keys import KeySpace, check_id
from common.messages import BoatStatus, ContactSnapshot
from common.signalk import contact_delta, status_delta
from services import runtime
from services.args import positive_arg
from services.bus.base import Bus, Sample
from services.files import at_file_arg
from services.signalk_client import SignalKConnection, stream_url

__all__ = ["SignalKPublisher", "build_parser", "main"]

log = logging.getLogger("services.signalk")


class SignalKPublisher:
    """Latest delta per vessel from the bus callbacks; :meth:`flush` sends them (thread-safe)."""

    def __init__(
        self, bus: Bus, keys: KeySpace, counters: runtime.Counters, *, wall: Callable[[], float] = time.time
    ) -> None:
        self.bus, self.keys, self.counters, self.wall = bus, keys, counters, wall
        self._lock = threading.Lock()
        self._pending: dict[str, dict[str, Any]] = {}
        self._fleet_mmsi: dict[str, int] = {}
        self.sent = 0
        self.unsent = 0

    def subscribe(self) -> None:
        """Raises BusError."""
        c = self.counters
        self.bus.subscribe_model(self.keys.all_boats("status"), BoatStatus, self.on_status, counters=c)
        self.bus.subscribe_model(self.keys.contacts(), ContactSnapshot, self.on_contacts, counters=c)

    def on_status(self, status: BoatStatus, sample: Sample) -> None:
        # Dated by this clock: a status's t is the fleet's time base, which may be a simulation's.
        delta = status_delta(status, self.wall())
        with self._lock:
            if status.mmsi is not None:
                self._fleet_mmsi[status.boat_id] = status.mmsi
            self._pending[delta["context"]] = delta

    def on_contacts(self, snapshot: ContactSnapshot, sample: Sample) -> None:
        now = self.wall()
        with self._lock:
            fleet = set(self._fleet_mmsi.values())
            for contact in snapshot.contacts:
                if contact.mmsi not in fleet:
                    delta = contact_delta(contact, now)
                    self._pending[delta["context"]] = delta

    def flush(self, send: Callable[[str], bool]) -> int:
        """Send every pending delta; those that could not be sent stay pending (unless newer ones replace them)."""
        with self._lock:
            pending, self._pending = self._pending, {}
        done = 0
        for context, delta in pending.items():
            if send(json.dumps(delta, separators=(",", ":"))):
                done += 1
                continue
            with self._lock:
                self._pending.setdefault(context, delta)
        self.sent += done
        return done

    def progress(self) -> str:
        with self._lock:
            waiting = len(self._pending)
        return f"deltas sent {self.sent}, waiting {waiting}, bad input {self.counters.total}"


def _url(text: str) -> str:
    try:
        return stream_url(text, "subscribe=none")
    except ConfigError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="sailfleet signalk", description="Publish the fleet's boats and AIS contacts to a Signal K server."
    )
    parser.add_argument("--server", required=True, type=_url, metavar="URL", help="the Signal K server: ws://HOST:PORT")
    parser.add_argument("--token", type=at_file_arg, metavar="@FILE", default=None, help="access token (security on)")
    parser.add_argument("--id", default="signalk", help="this service's id (its liveliness token)")
    parser.add_argument("--rate-hz", type=positive_arg, default=1.0, metavar="HZ", help="deltas per vessel per second")
    parser.add_argument("--progress-s", type=positive_arg, default=10.0, metavar="S", help="seconds between progress")
    runtime.add_bus_arguments(parser)
    return parser


def main(argv: list[str] | None = None) -> int:
    """Run until SIGINT/SIGTERM; exit 0, 2 for bad usage, 1 if the bus fails."""
    return runtime.run_service("signalk", build_parser().parse_args(argv), _serve, prepare=_prepare, logger=log)


def _prepare(svc: runtime.Service) -> str:
    return check_id("--id", svc.args.id)


def _serve(svc: runtime.Service, service_id: str) -> None:
    args = svc.args
    # Replies of the server to our deltas (none normally) and other messages are not data here.
    connection = SignalKConnection(args.server, "signalk-out", lambda _text, _now: None, token=args.token)
    svc.on_exit(connection.close, "the Signal K connection")
    publisher = SignalKPublisher(svc.bus, svc.keys, svc.counters)
    publisher.subscribe()
    svc.declare_alive("signalk", service_id)
    connection.start()
    log.info("signalk %s: fleet and contacts to %s at %g Hz per vessel", service_id, args.server, args.rate_hz)
    next_progress = time.monotonic() + args.progress_s

    def step() -> None:
        nonlocal next_progress
        if connection.connected:
            publisher.flush(connection.send)
        if time.monotonic() >= next_progress:
            log.info("progress: %s", publisher.progress())
            next_progress = time.monotonic() + args.progress_s

    svc.every(1.0 / args.rate_hz, step)
    log.info("signalk %s stopped: %s", service_id, publisher.progress())
