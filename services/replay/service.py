"""``sailfleet replay --db FILE [--speed X]``: republish a recorded run on Zenoh with its original timing.

Reads one run of a recording made by ``sailfleet monitor --db FILE`` (:mod:`services.recording.recorder`) and
publishes its messages, in the order they were received, on their original keys under ``--prefix`` (keys are
recorded relative to the key-space root, so a run recorded under ``sailfleet`` can be replayed under
``--prefix replay``), with the recorded payload bytes unchanged. Message ``i`` is published at wall time
``start + (rx_i - rx_0) / speed`` (``rx`` = when the monitor received it), so gaps, bursts and rates are those
of the run, scaled; ``--speed inf`` publishes as fast as possible. Deadlines are computed from the start, so
delays never accumulate.

What is republished (``--kinds``, default ``status,command,verdict,contacts``): BoatStatus, ActuatorCommand,
SafetyVerdict, ContactSnapshot. Missions are *served* instead: a queryable on ``boat/*/mission`` answers, for
each boat, the last mission recorded up to the current replay time, which is how a monitor learns missions
(it queries them). Publishing missions (``--kinds`` with ``mission``) or commands and verdicts would steer live
boats listening on the same prefix: replay a live system's recording under another ``--prefix``, or on a
router of its own.

``--start-delay-s`` (default 1 s) waits after connecting before the first message, so the router has told this
session about the subscribers already there (plain pub/sub drops what is put before that).

Exit status (docs/contract.md §3): 0 at the end of the run and on SIGINT/SIGTERM, 2 for a usage error or an
unusable recording (the file the command line names is refused), 1 for a bus failure or no router within
``--connect-wait-s``.
"""

from __future__ import annotations

import argparse
import logging
import math
import os
import threading
import time
from collections.abc import Sequence
from typing import Final

from common.errors import BusError, ConfigError, MessageError
from common.keys import KeySpace
from common.messages import Mission, decode
from services import runtime
from services.args import non_negative_arg, positive_or_inf_arg, run_arg
from services.bus.base import Bus, Query
from services.bus.keyexpr import intersects
from services.recording.recorder import (
    TABLES,
    RecordedMessage,
    RecorderError,
    latest_run,
    open_readonly,
    read_messages,
)

__all__ = ["DEFAULT_KINDS", "Replayer", "build_parser", "main"]

log = logging.getLogger("services.replay")

DEFAULT_KINDS: Final = ("status", "command", "verdict", "contacts")
_PROGRESS_S: Final = 5.0


class Replayer:
    """Publishes recorded messages on ``bus`` with their recorded timing scaled by ``1 / speed``.

    ``missions`` (receive time, Mission) are served by :meth:`on_mission_query` as of the replay position.
    """

    def __init__(
        self,
        bus: Bus,
        keys: KeySpace,
        *,
        speed: float = 1.0,
        missions: Sequence[tuple[float, Mission, bytes]] = (),
        counters: runtime.Counters | None = None,
    ) -> None:
        if not speed > 0:
            raise ConfigError(f"--speed: must be > 0, got {speed!r}")
        self.bus = bus
        self.keys = keys
        self.speed = speed
        self.counters = counters if counters is not None else runtime.Counters(log)
        self._missions = sorted(missions, key=lambda m: m[0])
        self._position_rx_s = float("-inf")  # receive time of the last message published
        self._lock = threading.Lock()
        self.published: dict[str, int] = {}

    def on_mission_query(self, query: Query) -> None:
        """Answer ``boat/*/mission`` queries: each boat's last mission recorded up to the replay position."""
        with self._lock:
            position = self._position_rx_s
        latest: dict[str, tuple[Mission, bytes]] = {}
        for rx_s, mission, raw in self._missions:
            if rx_s <= position:
                latest[mission.boat_id] = (mission, raw)
        for boat_id, (_, raw) in sorted(latest.items()):
            key = self.keys.mission(boat_id)
            try:
                if intersects(query.key_expr, key):
                    query.reply(key, raw)
            except BusError as exc:
                self.counters.count("mission reply failed", f"{key}: {exc}")

    def run(self, messages: Sequence[RecordedMessage] | list[RecordedMessage], stop: threading.Event) -> int:
        """Publish ``messages`` (receive order) paced by their ``rx_s``; return how many were published.

        Returns early when ``stop`` is set. A message whose key is not valid any more is counted and skipped.
        """
        if not messages:
            return 0
        rx0 = messages[0].rx_s
        start = time.monotonic()
        next_progress = start + _PROGRESS_S
        done = 0
        for message in messages:
            if math.isfinite(self.speed):
                delay = start + (message.rx_s - rx0) / self.speed - time.monotonic()
                if delay > 0 and stop.wait(delay):
                    break
            elif stop.is_set():
                break
            key = f"{self.keys.root}/{message.key}"
            try:
                self.bus.publish(key, message.raw)
            except BusError as exc:
                if self.bus.closed:
                    raise
                self.counters.count("replay publish failed", f"{key}: {exc}")
                continue
            with self._lock:
                self._position_rx_s = message.rx_s
            self.published[message.table] = self.published.get(message.table, 0) + 1
            done += 1
            now = time.monotonic()
            if now >= next_progress:
                next_progress = now + _PROGRESS_S
                log.info("replayed %d/%d messages (%.0f s of the recording)", done, len(messages), message.rx_s - rx0)
        return done

    def finish(self) -> None:
        """Mark the whole recording as played (queries then answer the last mission of every boat)."""
        with self._lock:
            self._position_rx_s = float("inf")


# -- command line -------------------------------------------------------------------------------------------


def _kinds(text: str) -> tuple[str, ...]:
    kinds = tuple(k.strip() for k in text.split(",") if k.strip())
    bad = [k for k in kinds if k not in TABLES]
    if bad or not kinds:
        raise argparse.ArgumentTypeError(f"expected a comma-separated subset of {','.join(TABLES)}, got {text!r}")
    return kinds


def build_parser() -> argparse.ArgumentParser:
    """The command line of ``sailfleet replay``."""
    parser = argparse.ArgumentParser(
        prog="sailfleet replay",
        description="Republish a run recorded by `sailfleet monitor --db FILE` on Zenoh with its original timing "
        "(scaled by --speed), so a monitor or any Zenoh client can watch it again. See docs/monitor.md.",
    )
    parser.add_argument("--db", required=True, metavar="FILE", help="the recording (SQLite)")
    parser.add_argument(
        "--speed", type=positive_or_inf_arg, default=1.0, help="replay speed factor (default 1; inf = no pacing)"
    )
    parser.add_argument("--run", type=run_arg, default=None, help="which recorded run (default: the last)")
    parser.add_argument("--kinds", type=_kinds, default=DEFAULT_KINDS,
                        help=f"message tables to republish (default {','.join(DEFAULT_KINDS)})")  # fmt: skip
    parser.add_argument("--start-delay-s", type=non_negative_arg, default=1.0, metavar="S",
                        help="wait after connecting, before the first message (default 1)")  # fmt: skip
    runtime.add_bus_arguments(parser)
    return parser


def _load(args: argparse.Namespace) -> tuple[int, list[RecordedMessage], list[tuple[float, Mission, bytes]]]:
    conn = open_readonly(args.db)
    try:
        run = args.run if args.run is not None else latest_run(conn)
        if run is None or conn.execute("SELECT 1 FROM runs WHERE run = ?", (run,)).fetchone() is None:
            raise RecorderError(f"--db {args.db}: no run {'recorded' if run is None else run}")
        messages = list(read_messages(conn, run=run, tables=args.kinds))
        missions: list[tuple[float, Mission, bytes]] = []
        for rx_s, raw in conn.execute("SELECT rx_s, raw FROM mission WHERE run = ? ORDER BY rx_s, id", (run,)):
            try:
                missions.append((float(rx_s), decode(Mission, raw), str(raw).encode()))
            except MessageError as exc:
                log.warning("recorded mission skipped: %s", exc)
    finally:
        conn.close()
    return run, messages, missions


def main(argv: Sequence[str] | None = None) -> int:
    """Run ``sailfleet replay``; return the exit status (see the module docstring)."""
    args = build_parser().parse_args(None if argv is None else list(argv))
    return runtime.run_service("replay", args, _serve, prepare=_prepare, logger=log)


_Loaded = tuple[int, list[RecordedMessage], list[tuple[float, Mission, bytes]]]


def _prepare(svc: runtime.Service) -> _Loaded:
    args = svc.args
    try:
        run, messages, missions = _load(args)
    except RecorderError as exc:
        # The file the command line names is refused: a usage error (docs/contract.md §3), not a failure.
        raise ConfigError(str(exc)) from None
    span = messages[-1].rx_s - messages[0].rx_s if messages else 0.0
    log.info(
        "replaying run %d of %s: %d messages over %.1f s at speed %g, %d mission(s) served",
        run, args.db, len(messages), span, args.speed, len(missions),
    )  # fmt: skip
    return run, messages, missions


def _serve(svc: runtime.Service, loaded: _Loaded) -> None:
    _, messages, missions = loaded
    args, stop = svc.args, svc.stop
    replayer = Replayer(svc.bus, svc.keys, speed=args.speed, missions=missions, counters=svc.counters)
    queryable = svc.bus.declare_queryable(svc.keys.all_boats("mission"), replayer.on_mission_query)
    svc.on_exit(queryable.close, "the mission queryable")
    svc.declare_alive("replay", f"replay-{os.getpid()}")
    if stop.wait(max(0.0, args.start_delay_s)):
        return
    started = time.monotonic()
    done = replayer.run(messages, stop)
    replayer.finish()
    log.info(
        "replay %s: %d of %d messages in %.1f s (%s)",
        "stopped" if stop.is_set() else "done", done, len(messages), time.monotonic() - started,
        ", ".join(f"{k} {n}" for k, n in sorted(replayer.published.items())) or "nothing",
    )  # fmt: skip
