"""``sailfleet boat``: the controller service of one boat, or of many boats in one process.

Wiring (keys of docs/contract.md §4 under ``--prefix``):

- subscribes to ``boat/{id}/sensors``, ``boat/{id}/mission`` and ``boat/{id}/safety`` of each boat, one
  subscription per boat and key, with inline callbacks (:meth:`services.bus.base.Bus.subscribe`): the router
  then sends a process only its own boats' messages, and Zenoh routes each key through a cached route. One
  ``boat/*/sensors`` subscription per process is dearer per frame (docs/benchmarks.md, "From the notes: the
  boat service"): every process receives every boat's frames, and Zenoh matches each one's key against the
  whole session's declarations (it caches routes only for declared keys);
- publishes ``boat/{id}/command`` (one ActuatorCommand per SensorFrame) and ``boat/{id}/status``;
- answers queries on ``boat/{id}/status`` (the latest status) and ``boat/{id}/mission`` (the current mission),
  with one ``boat/*/...`` queryable per key when it serves more than one boat;
- holds the liveliness token ``alive/boat/{id}`` for each boat.

Bus callbacks run on Zenoh threads; each boat's :class:`common.boat.node.BoatNode` has its own lock, so a
boat's frames, missions, verdicts and ticks are serialised while boats run independently. The main thread
ticks every node (stale sensors, status cadence), writes the state files asked for and logs progress, until
SIGINT/SIGTERM; then it saves every boat's state, closes the Zenoh session and exits 0.

Exit status: 0 on a signal (also before a router answered), 1 when the bus fails or no router answered within
``--connect-wait-s``, 2 for a usage or configuration error (bad --scenario/--mission file, unknown id).
"""

from __future__ import annotations

import argparse
import logging
import threading
import time
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Final, TypeVar

from common.boat.node import BoatNode, MissionRejectedError, NodeConfig, Reaction
from common.controller import ControllerParams
from common.errors import BusError, ConfigError, MessageError, SailfleetError
from common.keys import KeySpace, check_id
from common.messages import MMSI_MAX, Mission, SafetyVerdict, SensorFrame, WireModel, decode, encode
from common.scenario import mission_from_scenario
from services import runtime
from services.args import int_arg, non_negative_arg, positive_arg
from services.boat.state import StateFileError, StateStore
from services.bus.base import Bus, Handle, Inbox, Query, Sample, decode_sample
from services.bus.keyexpr import intersects
from services.files import load_scenario

__all__ = ["BoatService", "build_parser", "main"]

log = logging.getLogger("services.boat")
M = TypeVar("M", bound=WireModel)

#: Main-loop period (wall seconds): how quickly stale sensors are noticed and state files written.
TICK_S: Final = 0.1
#: Statuses a boat keeps for the shore's recovering subscribers (the monitor's recorder): 300 at the default
#: one a second is 5 minutes of link cut, 2.5 times the 120 s cut the fault test makes, including the extra
#: statuses of leg switches. Bounded memory: about 600 bytes per cached status (payload 250-300 bytes plus
#: Zenoh's sample), 180 KB per boat (docs/benchmarks.md, "From the notes: messaging").
#: A longer cut loses the oldest statuses, counted as missed ashore.
STATUS_HISTORY: Final = 300
#: The most statuses ``--status-history`` keeps per boat: a day at one a second.
STATUS_HISTORY_MAX: Final = 86_400
#: The conflate worker yields the interpreter lock at least this often (seconds of work).
_YIELD_EVERY_S: Final = 0.001
#: Above this many frames a second the process is loaded: the worker then waits _COALESCE_S after each batch.
_COALESCE_RATE_HZ: Final = 1500.0
#: How long a loaded worker lets frames gather before its next batch (seconds).
_COALESCE_S: Final = 0.005
#: Beyond this many boats the progress log is one summary line instead of one line per boat.
_PER_BOAT_LOG_MAX: Final = 50


# -- missions from files ------------------------------------------------------------------------------------
def _read(path: str, what: str) -> bytes:
    try:
        return Path(path).read_bytes()
    except OSError as exc:
        raise ConfigError(f"{what} {path}: {exc.strerror}") from None


def load_mission(path: str) -> Mission:
    """Read a Mission JSON file (the wire schema). Raises ConfigError naming the file and field."""
    try:
        return decode(Mission, _read(path, "--mission"))
    except MessageError as exc:
        raise ConfigError(f"--mission {path}: {exc}") from None


# -- the service --------------------------------------------------------------------------------------------
@dataclass
class _Boat:
    node: BoatNode
    lock: threading.Lock
    command_key: str
    status_key: str
    mission_key: str


class BoatService:
    """The boats of one process on one bus (see the module docstring).

    Args:
        bus: the bus (Zenoh, or the fake in unit tests).
        keys: the key space.
        nodes: the boats' logic, one node per boat id.
        counters: bad-input and error counters (rate-limited logging).
        store: where state files are written, or None (no persistence).
        clock: the monotonic wall clock in seconds (injectable for tests).
        progress_period_s: wall seconds between progress log lines (0: never).
        wildcard: subscribe with ``boat/*/...`` once instead of per boat (default False; see the module docstring).
        conflate: receive frames in an inbox (:meth:`services.bus.base.Bus.inbox`) that a worker
            (:meth:`run_worker`) empties in batches, steering on each boat's *newest* frame; a frame superseded
            before the worker took it is counted (``"sensor frames superseded"``) and dropped: an overloaded
            process then answers recent frames rather than every frame ever later. ``main`` uses it for more
            than one boat. False: each frame is steered in the bus callback (one boat: a command for every
            frame).
    """

    def __init__(
        self,
        bus: Bus,
        keys: KeySpace,
        nodes: Iterable[BoatNode],
        counters: runtime.Counters,
        *,
        store: StateStore | None = None,
        clock: Callable[[], float] = time.monotonic,
        progress_period_s: float = 10.0,
        wildcard: bool | None = None,
        conflate: bool = False,
        status_history: int = 0,
    ) -> None:
        self.bus = bus
        # Statuses kept for recovering subscribers ashore (docs/deploy.md, faults): 0 = plain pub/sub.
        self.status_history = status_history
        self.keys = keys
        self.counters = counters
        self.store = store
        self.clock = clock
        self.progress_period_s = progress_period_s
        self._boats: dict[str, _Boat] = {}
        for node in nodes:
            self._boats[node.boat_id] = _Boat(
                node=node,
                lock=threading.Lock(),
                command_key=keys.command(node.boat_id),
                status_key=keys.status(node.boat_id),
                mission_key=keys.mission(node.boat_id),
            )
        if not self._boats:
            raise ConfigError("no boat to run (give --id)")
        self.wildcard = bool(wildcard)
        # Queries are rare: one wildcard queryable per key serves every boat of a many-boat process.
        self.wildcard_queryables = len(self._boats) > 1 if wildcard is None else wildcard
        self._handles: list[Handle] = []
        self._pending_lock = threading.Lock()
        self._pending: set[str] = set()
        self._last_progress_s = clock()
        self._boat_root = f"{keys.root}/boat/"
        self.frames = 0  # frames handled, for the progress line and benchmarks
        self.conflate = conflate
        self._inbox: Inbox | None = None
        # One lock around every publish: Zenoh publishers must not be used and undeclared (the bus's publisher
        # cache evicts) from two threads at once.
        self._publish_lock = threading.Lock()

    @property
    def nodes(self) -> dict[str, BoatNode]:
        """The nodes by boat id (read them under no lock only in tests)."""
        return {i: b.node for i, b in self._boats.items()}

    # -- declaration ----------------------------------------------------------------------------------------
    def start(self) -> None:
        """Declare subscribers, queryables and liveliness tokens. Raises BusError if the bus refuses."""
        if self.conflate:
            sensors = [self.keys.all_boats("sensors")] if self.wildcard else [self.keys.sensors(i) for i in self._boats]
            self._inbox = self.bus.inbox(sensors)
        else:
            self._subscribe("sensors", SensorFrame, self.on_sensors)
        # Missions and verdicts with recovery: one sent while the shore link was cut arrives when it is back (an
        # expired verdict is then ignored by the node like any other).
        self._subscribe("mission", Mission, self.on_mission, recover=True)
        self._subscribe("safety", SafetyVerdict, self.on_safety, recover=True)
        on_status_query = runtime.guarded(self.on_status_query, self.counters, "the status query handler")
        on_mission_query = runtime.guarded(self.on_mission_query, self.counters, "the mission query handler")
        if self.wildcard_queryables:
            self._handles.append(self.bus.declare_queryable(self.keys.all_boats("status"), on_status_query))
            self._handles.append(self.bus.declare_queryable(self.keys.all_boats("mission"), on_mission_query))
        else:
            for b in self._boats.values():
                self._handles.append(self.bus.declare_queryable(b.status_key, on_status_query))
                self._handles.append(self.bus.declare_queryable(b.mission_key, on_mission_query))
        for boat_id in self._boats:
            self._handles.append(runtime.declare_alive(self.bus, self.keys, "boat", boat_id))
        # Now rather than on each boat's first frame: a process of 250 boats would declare 500 publishers in
        # the middle of its first frames, which would then arrive late, in one burst (docs/benchmarks.md, "From
        # the notes: the boat service").
        self.bus.declare_publishers([b.command_key for b in self._boats.values()])
        self.bus.declare_publishers([b.status_key for b in self._boats.values()], history=self.status_history)

    def _subscribe(
        self, topic: str, model: type[M], handler: Callable[[M, Sample], None], *, recover: bool = False
    ) -> None:
        # Inline: each callback decodes and applies one message (a frame: steers) in well under a millisecond.
        # Typed (Bus.subscribe_model): a refused payload or a delete is counted as "bad <Model>", and an
        # exception while handling one message is counted and logged; the next one is handled.
        if self.wildcard:
            key_exprs = [self.keys.all_boats(topic)]  # type: ignore[arg-type]
        else:
            key_exprs = [self.keys.boat(topic, boat_id) for boat_id in self._boats]  # type: ignore[arg-type]
        for key_expr in key_exprs:
            self._handles.append(
                self.bus.subscribe_model(key_expr, model, handler, counters=self.counters,
                                         what=f"the {topic} handler", inline=True, recover=recover)
            )  # fmt: skip

    def close(self) -> None:
        """Save every boat's state and undeclare everything (the bus itself is closed by its owner)."""
        if self._inbox is not None:
            try:
                self._inbox.close()
            except BusError as exc:
                log.debug("undeclare: %s", exc)
            self._inbox = None
        for handle in reversed(self._handles):
            try:
                handle.close()
            except BusError as exc:
                log.debug("undeclare: %s", exc)
        self._handles.clear()
        if self.store is not None:
            with self._pending_lock:
                self._pending.update(self._boats)
            self.flush_saves(self.clock())

    # -- callbacks (Zenoh threads) ----------------------------------------------------------------------------
    def _boat_of(self, key: str, topic: str) -> _Boat | None:
        suffix = "/" + topic
        if key.startswith(self._boat_root) and key.endswith(suffix):
            boat = self._boats.get(key[len(self._boat_root) : -len(suffix)])
            if boat is not None:
                return boat
            return None  # another process's boat (wildcard subscription): not ours, not an error
        self.counters.count(f"{topic} on a bad key", key[:200])
        return None

    def on_sensors(self, frame: SensorFrame, sample: Sample) -> None:
        """Bus handler of the sensors keys (without ``conflate``): steer and publish the command (and a
        status when due)."""
        boat = self._boat_of(sample.key, "sensors")
        if boat is not None:
            self._steer(boat, frame, self.clock())

    def _steer(self, boat: _Boat, frame: SensorFrame, arrived_s: float) -> None:
        with boat.lock:
            reaction = boat.node.on_sensors(frame, arrived_s)
            self._apply(boat, reaction)
        self.frames += 1

    def process_pending(self, *, wait_s: float = 0.0) -> int:
        """Steer every boat with a frame in the inbox (conflate mode), on its newest frame; wait up to ``wait_s``
        seconds for one. Returns the number of frames steered."""
        if self._inbox is None:
            return 0
        newest: dict[str, tuple[_Boat, Sample]] = {}
        superseded = 0
        for sample in self._inbox.take(wait_s):
            boat = self._boat_of(sample.key, "sensors")
            if boat is None:
                continue
            if boat.node.boat_id in newest:
                superseded += 1
            newest[boat.node.boat_id] = (boat, sample)
        for _ in range(superseded):
            self.counters.count("sensor frames superseded", "the worker is behind: steering on the newest frames")
        arrived_s = self.clock()
        yielded_s = time.perf_counter()
        for boat, sample in newest.values():
            try:
                frame = decode_sample(SensorFrame, sample, self.counters)
                if frame is not None:
                    self._steer(boat, frame, arrived_s)
            except Exception as exc:  # never let one frame stop the worker (the node itself never raises)
                runtime.survive(self.counters, "the sensors handler", exc, log)
            # Yield the GIL every millisecond of work: Zenoh's receiving thread, which queues the next frames,
            # would otherwise wait up to the interpreter's switch interval (5 ms) for each sample while this
            # loop runs; yielding after every boat costs a thread hand-off per frame (docs/benchmarks.md,
            # "From the notes: the boat service").
            now = time.perf_counter()
            if now - yielded_s >= _YIELD_EVERY_S:
                time.sleep(0)
                yielded_s = time.perf_counter()
        return len(newest)

    def run_worker(self, stop: threading.Event) -> None:
        """The conflate worker: steer the inbox's frames until ``stop`` is set.

        While the process steers more than :data:`_COALESCE_RATE_HZ` frames a second (measured over the last
        second), it lets frames gather for :data:`_COALESCE_S` after each batch: a batch runs with the CPU
        caches warm (the same controller code is cheaper per frame back to back than with other processes
        running between frames: docs/benchmarks.md, "From the notes: the boat service"), at the price of up
        to that much latency. Below that rate (100 boats at 10 Hz), frames are steered as they come.
        """
        window_start = time.perf_counter()
        window_frames = 0
        loaded = False
        while not stop.is_set():
            try:
                window_frames += self.process_pending(wait_s=0.1)
            except Exception as exc:  # a batch that fails as a whole (not one frame): the next batch is taken
                if self.bus.closed:
                    return
                runtime.survive(self.counters, "the conflate worker", exc, log)
                stop.wait(0.1)  # a failure that repeats at once must not spin
            now = time.perf_counter()
            if now - window_start >= 1.0:
                loaded = window_frames > _COALESCE_RATE_HZ * (now - window_start)
                window_start, window_frames = now, 0
            if loaded:
                time.sleep(_COALESCE_S)

    def on_mission(self, mission: Mission, sample: Sample) -> None:
        """Bus handler of the mission keys: a valid new mission replaces the current one (new id -> leg 0)."""
        boat = self._boat_of(sample.key, "mission")
        if boat is None:
            return
        with boat.lock:
            try:
                reaction = boat.node.on_mission(mission, self.clock())
            except MissionRejectedError as exc:
                self.counters.count("rejected Mission", f"{exc} on {sample.key}; the current mission is kept")
                return
            self._apply(boat, reaction)

    def on_safety(self, verdict: SafetyVerdict, sample: Sample) -> None:
        """Bus handler of the safety keys: the newest verdict steers the next frames."""
        boat = self._boat_of(sample.key, "safety")
        if boat is None:
            return
        with boat.lock:
            self._apply(boat, boat.node.on_verdict(verdict, self.clock()))

    def _matching(self, key_expr: str, topic: str) -> list[_Boat]:
        if "*" not in key_expr:
            boat = self._boats.get(key_expr[len(self._boat_root) : -len(topic) - 1])
            return [boat] if boat is not None and key_expr.startswith(self._boat_root) else []
        try:
            return [b for i, b in self._boats.items() if intersects(key_expr, self.keys.boat(topic, i))]  # type: ignore[arg-type]
        except BusError:
            return []

    def on_status_query(self, query: Query) -> None:
        """Queryable of the status keys: the latest status of every boat of ours the query names."""
        self._answer(query, "status")

    def on_mission_query(self, query: Query) -> None:
        """Queryable of the mission keys: the current mission of every boat of ours the query names."""
        self._answer(query, "mission")

    def _answer(self, query: Query, topic: str) -> None:
        boats = self._matching(query.key_expr, topic)
        answered = False
        for boat in boats:
            with boat.lock:
                model: WireModel | None = boat.node.current_status() if topic == "status" else boat.node.mission
            if model is not None:
                key = boat.status_key if topic == "status" else boat.mission_key
                query.reply(key, encode(model))
                answered = True
        if not answered and len(boats) == 1:
            what = "no sensor frame received yet" if topic == "status" else "no mission"
            query.reply_err(f"{boats[0].node.boat_id}: {what}".encode())

    # -- outputs ------------------------------------------------------------------------------------------
    def _apply(self, boat: _Boat, reaction: Reaction) -> None:
        # Called with boat.lock held: a boat's messages leave in the order they were decided.
        if reaction.command is not None:
            self._publish(boat.command_key, reaction.command)
        if reaction.status is not None:
            self._publish(boat.status_key, reaction.status)
        if reaction.persist and self.store is not None:
            with self._pending_lock:
                self._pending.add(boat.node.boat_id)

    def _publish(self, key: str, model: WireModel) -> None:
        payload = encode(model)
        try:
            with self._publish_lock:
                self.bus.publish(key, payload)
        except Exception as exc:  # BusError, or anything the transport raises: counted, the boat goes on
            self.counters.count("publish failed", f"{key}: {type(exc).__name__}: {exc}")

    # -- main loop ----------------------------------------------------------------------------------------
    def tick(self, now_s: float | None = None) -> None:
        """Tick every boat (stale sensors, status cadence), write the state files asked for, log progress."""
        now = self.clock() if now_s is None else now_s
        for boat in self._boats.values():
            try:
                with boat.lock:
                    self._apply(boat, boat.node.tick(now))
            except Exception as exc:  # the node never raises; this keeps the main loop alive if it ever did
                runtime.survive(self.counters, "the tick", exc, log)
        self.flush_saves(now)
        if self.progress_period_s > 0 and now - self._last_progress_s >= self.progress_period_s:
            self._last_progress_s = now
            try:
                self.log_progress()
            except Exception as exc:
                runtime.survive(self.counters, "the progress log", exc, log)

    def flush_saves(self, now_s: float) -> None:
        """Write the state of every boat whose node asked for it (atomic files; errors counted, not raised)."""
        if self.store is None:
            return
        with self._pending_lock:
            pending, self._pending = self._pending, set()
        for boat_id in sorted(pending):
            boat = self._boats[boat_id]
            try:
                with boat.lock:
                    state = boat.node.snapshot()
                    boat.node.mark_saved(now_s)
                self.store.save(state)
            except OSError as exc:
                self.counters.count("state save failed", f"{self.store.path(boat_id)}: {exc}")
            except Exception as exc:  # one boat's state that cannot be saved must not stop the others' saves
                runtime.survive(self.counters, "the state save", exc, log)

    def log_progress(self) -> None:
        """One INFO line per boat (leg, |e|, mode), or a summary beyond 50 boats."""
        if len(self._boats) <= _PER_BOAT_LOG_MAX:
            for boat_id, boat in self._boats.items():
                with boat.lock:
                    node = boat.node
                    legs = 0 if node.mission is None else len(node.mission.waypoints) - 1
                    log.info(
                        "%s: mode %s, leg %d/%d, |e| %.1f m, tack %+d",
                        boat_id,
                        node.activity,
                        min(node.leg_index + 1, legs),
                        legs,
                        abs(node.cross_track_m),
                        node.tack,
                    )
            return
        modes: dict[str, int] = {}
        worst = 0.0
        for boat in self._boats.values():
            with boat.lock:
                modes[boat.node.activity] = modes.get(boat.node.activity, 0) + 1
                worst = max(worst, abs(boat.node.cross_track_m))
        summary = ", ".join(f"{m} {n}" for m, n in sorted(modes.items()))
        log.info("%d boats: %s; max |e| %.1f m; %d frames", len(self._boats), summary, worst, self.frames)

    def run(self, stop: threading.Event, *, tick_s: float = TICK_S) -> None:
        """Tick until ``stop`` is set (SIGINT/SIGTERM); with ``conflate``, also run the worker thread."""
        worker = None
        if self.conflate:
            worker = threading.Thread(target=self.run_worker, args=(stop,), name="boat-worker", daemon=True)
            worker.start()
        try:
            while not stop.wait(tick_s):
                try:
                    self.tick()
                except BusError:
                    raise
                except Exception as exc:  # tick() guards each step; this is the last line of defence
                    runtime.survive(self.counters, "the main loop", exc, log)
        finally:
            stop.set()
            if worker is not None:
                worker.join(5.0)


# -- command line -------------------------------------------------------------------------------------------


def _boat_id(text: str) -> str:
    try:
        return check_id("--id", text)
    except ValueError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None


def build_parser() -> argparse.ArgumentParser:
    """The command line of ``sailfleet boat`` (docs/contract.md §3)."""
    parser = argparse.ArgumentParser(
        prog="sailfleet boat",
        description="The controller service of one boat (or of several in one process): sensors in, actuator "
        "commands and status out, missions and safety verdicts obeyed. See docs/boat.md.",
    )
    parser.add_argument("--id", dest="ids", metavar="ID", action="append", type=_boat_id, default=[],
                        help="boat id (repeatable: several boats in this process)")  # fmt: skip
    parser.add_argument("--all-boats", action="store_true", help="run every boat of --scenario in this process")
    parser.add_argument("--scenario", metavar="FILE", help="scenario TOML: each boat's mission and MMSI")
    parser.add_argument("--mission", metavar="FILE", action="append", default=[],
                        help="Mission JSON (repeatable; applies to its boat_id; overrides --scenario)")  # fmt: skip
    parser.add_argument("--mmsi", type=int_arg(1, MMSI_MAX, "an MMSI"), default=None,
                        help="the boat's MMSI (one boat only; else from --scenario)")  # fmt: skip
    parser.add_argument("--state-dir", metavar="DIR", default=None,
                        help="keep each boat's state in DIR/<id>.json and resume from it on restart")  # fmt: skip
    parser.add_argument("--reset-state", action="store_true", help="ignore saved state files (start afresh)")
    parser.add_argument("--no-fsync", action="store_true", help="do not fsync state files (large simulations)")
    parser.add_argument("--require-verdicts", action="store_true",
                        help="apply --stale-verdict-policy while no valid safety verdict is known")  # fmt: skip
    parser.add_argument("--stale-verdict-policy", choices=("anchor", "continue"), default="anchor",
                        help="with --require-verdicts: anchor (fail-safe, default) or continue the line")  # fmt: skip
    parser.add_argument("--sensor-timeout-s", type=positive_arg, default=2.0,
                        help="wall seconds without a sensor frame before holding (default 2)")  # fmt: skip
    parser.add_argument("--status-period-s", type=positive_arg, default=1.0, help="status at least this often (1 s)")
    parser.add_argument(
        "--status-history",
        type=int_arg(0, STATUS_HISTORY_MAX, "a number of statuses"),
        default=STATUS_HISTORY,
        metavar="N",
        help=f"statuses kept per boat for the shore to recover after a link cut, 0 = none "
        f"(default {STATUS_HISTORY}: over 4 minutes at one a second)",
    )
    parser.add_argument("--save-period-s", type=positive_arg, default=5.0, help="periodic state save (default 5 s)")
    parser.add_argument("--progress-s", type=non_negative_arg, default=10.0, help="progress log period, 0 = off (10 s)")
    parser.add_argument("--bad-input-log-s", type=non_negative_arg, default=10.0,
                        help="log a kind of bad input at most once per S s (default 10; 0: all)")  # fmt: skip
    parser.add_argument("--integrator-gain", type=non_negative_arg, default=0.0,
                        help="the paper's integrator alpha in 1/s (default 0: off)")  # fmt: skip
    runtime.add_bus_arguments(parser)
    return parser


def build_nodes(args: argparse.Namespace, counters: runtime.Counters) -> tuple[list[BoatNode], StateStore | None]:
    """The nodes the command line asks for, with their missions and saved states.

    Raises:
        ConfigError: a bad or missing file, an id absent from the scenario, a mission for no boat given.
    """
    scenario = load_scenario(args.scenario) if args.scenario else None
    keys = runtime.keyspace(args)
    ids: list[str] = list(dict.fromkeys(args.ids))
    if args.all_boats:
        if scenario is None:
            raise ConfigError("--all-boats needs --scenario")
        ids += [b.id for b in scenario.boats if b.id not in ids]
    if not ids:
        raise ConfigError("give at least one --id (or --all-boats with --scenario)")
    if args.mmsi is not None and len(ids) != 1:
        raise ConfigError("--mmsi applies to one boat only")
    missions: dict[str, Mission] = {}
    mmsis: dict[str, int | None] = {}
    if scenario is not None:
        for boat_id in ids:
            missions[boat_id], mmsis[boat_id] = mission_from_scenario(scenario, boat_id)
    for path in args.mission:
        mission = load_mission(path)
        if mission.boat_id not in ids:
            raise ConfigError(f"--mission {path}: for boat {mission.boat_id!r}, not one of {ids}")
        missions[mission.boat_id] = mission
    store = StateStore(args.state_dir, durable=not args.no_fsync) if args.state_dir else None
    try:
        controller = ControllerParams(integrator_gain=args.integrator_gain)
    except SailfleetError as exc:
        raise ConfigError(f"--integrator-gain: {exc}") from None
    nodes: list[BoatNode] = []
    for boat_id in ids:
        config = NodeConfig(
            boat_id=boat_id,
            mmsi=args.mmsi if args.mmsi is not None else mmsis.get(boat_id),
            controller=controller,
            sensor_timeout_s=args.sensor_timeout_s,
            status_period_s=args.status_period_s,
            save_period_s=args.save_period_s,
            require_verdicts=args.require_verdicts,
            stale_verdict_policy=args.stale_verdict_policy,
        )
        state = None
        if store is not None and not args.reset_state:
            try:
                state = store.load(boat_id)
            except StateFileError as exc:
                counters.count("bad state file", f"{exc}; set aside, starting afresh")
                store.set_aside(boat_id)
        try:
            node = BoatNode(config, missions.get(boat_id), state=state, report=counters.count)
        except MissionRejectedError as exc:
            raise ConfigError(f"boat {boat_id}: {exc}") from None
        if node.resumed:
            assert node.mission is not None
            log.info(
                "%s: resumed mission %s at leg %d, tack %+d from %s",
                boat_id,
                node.mission.mission_id,
                node.leg_index,
                node.tack,
                store.path(boat_id) if store is not None else "?",
            )
        elif node.mission is None:
            log.warning("%s: no mission yet: holding until one is put on %s", boat_id, keys.mission(boat_id))
        nodes.append(node)
    return nodes, store


def main(argv: Sequence[str] | None = None) -> int:
    """Run ``sailfleet boat``; returns the exit status (see the module docstring)."""
    args = build_parser().parse_args(None if argv is None else list(argv))
    return runtime.run_service("boat", args, _serve, prepare=_prepare, logger=log)


def _prepare(svc: runtime.Service) -> tuple[list[BoatNode], StateStore | None]:
    return build_nodes(svc.args, svc.counters)


def _serve(svc: runtime.Service, prepared: tuple[list[BoatNode], StateStore | None]) -> None:
    nodes, store = prepared
    # One boat: steer in the bus callback (a command for every frame, one Python thread busy). Many boats: the
    # conflating worker (newest frame per boat when the process falls behind; docs/boat.md).
    service = BoatService(
        svc.bus,
        svc.keys,
        nodes,
        svc.counters,
        store=store,
        progress_period_s=svc.args.progress_s,
        conflate=len(nodes) > 1,
        status_history=max(0, svc.args.status_history),
    )
    # Saves every boat's state and undeclares (the tokens included: BoatService declares one per boat).
    svc.on_exit(service.close, "the boat service")
    service.start()
    log.info(
        "boat service up: %s (%s subscriptions)",
        ", ".join(n.boat_id for n in nodes[:10]) + (f" and {len(nodes) - 10} more" if len(nodes) > 10 else ""),
        "wildcard" if service.wildcard else "per-boat",
    )
    service.run(svc.stop)
    log.info("boat service stopped: %d sensor frames steered", service.frames)
