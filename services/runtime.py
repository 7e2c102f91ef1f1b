"""What every service shares: bus arguments, logging, the stop event, bad-input counters, liveliness.

A service's ``main`` is :func:`run_service` around two functions of its own (see docs/messaging.md)::

    def main(argv: list[str] | None = None) -> int:
        args = build_parser().parse_args(argv)            # runtime.add_bus_arguments(parser) in it
        return runtime.run_service("boat", args, serve, prepare=prepare, logger=log)

    def prepare(svc: runtime.Service) -> Mission:          # no bus yet: options and files (refused: exit 2)
        return load_mission(svc.args.mission)

    def serve(svc: runtime.Service, mission: Mission) -> None:   # connected; return (or stop) = exit 0
        def on_sensors(frame: SensorFrame, sample: Sample) -> None:   # a Zenoh thread: keep it short
            ...                                           # only valid frames come here
        svc.bus.subscribe_model(svc.keys.sensors("b1"), SensorFrame, on_sensors, counters=svc.counters)
        svc.declare_alive("boat", "b1")                   # closed by the skeleton, before the bus
        runtime.wait_until_stopped(svc.stop)

A refused payload or a delete is counted as ``bad SensorFrame`` (rate-limited log naming the field and the
key) and never reaches the handler; an exception in the handler is counted as an internal error.
"""

from __future__ import annotations

import argparse
import contextlib
import ctypes
import faulthandler
import gc
import logging
import os
import signal
import stat
import sys
import threading
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from types import FrameType
from typing import Final, Protocol, TypeVar, cast

from common import encounters as enc
from common.encounters import EncounterParams
from common.errors import BusError, ConfigError, InvalidArgumentError, MessageError, SailfleetError, ServiceError
from common.keys import DEFAULT_PREFIX, KeySpace, check_id, check_prefix
from common.messages import WireModel, decode
from services.args import non_negative_arg, positive_arg
from services.bus.base import Bus, Handle, Sample, decode_sample, guarded, survive
from services.bus.zenoh_bus import (
    DEFAULT_ENDPOINT,
    ConnectAbortedError,
    ZenohBus,
    check_endpoint,
    config_value,
    zenoh_config,
)

__all__ = [
    "DEFAULT_ENDPOINT",
    "LIFELINE_ENV",
    "LOG_FORMAT",
    "STUCK_STOP_S",
    "ConnectAbortedError",
    "Counters",
    "Reconnecting",
    "Service",
    "add_bus_arguments",
    "add_encounter_arguments",
    "collector_paused",
    "connect_aborted",
    "declare_alive",
    "decode_or_count",
    "encounter_params",
    "guarded",
    "install_stop_handlers",
    "keep_freed_memory",
    "keyspace",
    "open_bus",
    "reconnect_forever",
    "run_service",
    "setup_logging",
    "survive",
    "wait_until_stopped",
    "watch_lifeline",
]

log = logging.getLogger(__name__)

LOG_FORMAT: Final = "%(asctime)s.%(msecs)03d %(levelname)s %(name)s: %(message)s"
_LOG_LEVELS: Final = ("DEBUG", "INFO", "WARNING", "ERROR")
#: Seconds after a stop signal after which a service still running dumps its threads' stacks and exits with
#: status 1 (faulthandler); a clean stop takes under a second.
STUCK_STOP_S: Final = 8.0
M = TypeVar("M", bound=WireModel)


# -- command line -------------------------------------------------------------------------------------------
def _endpoint_arg(text: str) -> str:
    try:
        return check_endpoint(text)
    except SailfleetError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None


def _prefix_arg(text: str) -> str:
    try:
        return check_prefix(text)
    except InvalidArgumentError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None


def add_bus_arguments(parser: argparse.ArgumentParser) -> None:
    """Add the options of docs/contract.md §3 every Zenoh service takes, plus logging.

    ``--connect ENDPOINT`` (repeatable; default ``tcp/127.0.0.1:7447`` when no config file is given),
    ``--zenoh-config FILE`` (a Zenoh JSON5 config; ``--connect`` overrides its endpoints), ``--prefix``
    (default ``sailfleet``), ``--connect-wait-s S`` (give up if no router answers within S seconds; default:
    wait until stopped), ``--log-level``.
    """
    group = parser.add_argument_group("messaging")
    group.add_argument(
        "--connect",
        metavar="ENDPOINT",
        action="append",
        type=_endpoint_arg,
        default=[],
        help=f"Zenoh router to connect to (repeatable; default {DEFAULT_ENDPOINT})",
    )
    group.add_argument("--zenoh-config", metavar="FILE", default=None, help="a Zenoh JSON5 configuration file")
    group.add_argument(
        "--prefix", type=_prefix_arg, default=DEFAULT_PREFIX, help=f"key space prefix (default {DEFAULT_PREFIX})"
    )
    group.add_argument(
        "--connect-wait-s",
        metavar="S",
        type=non_negative_arg,
        default=None,
        help="give up when no router answers within S seconds (default: wait until stopped)",
    )
    group.add_argument(
        "--log-level", type=str.upper, choices=_LOG_LEVELS, default="INFO", help="logging level (default INFO)"
    )


def keyspace(args: argparse.Namespace) -> KeySpace:
    """The key space selected by ``--prefix``."""
    return KeySpace(getattr(args, "prefix", DEFAULT_PREFIX))


def open_bus(args: argparse.Namespace, *, stop: threading.Event | None = None) -> Bus:
    """Open a Zenoh client session from the bus arguments; waits (logging) until a router answers.

    Raises:
        ConnectAbortedError: ``stop`` was set, or ``--connect-wait-s`` expired, before a router answered.
        ConfigError: a bad ``--zenoh-config`` file or endpoint (the message names it).
        BusError: Zenoh refused the configuration.
    """
    connect: list[str] = list(getattr(args, "connect", None) or [])
    config_file = getattr(args, "zenoh_config", None)
    config = zenoh_config(connect=connect, config_file=config_file)
    # docs/contract.md §3: --connect is repeatable and any one router must do. With connect/timeout_ms > 0, zenoh 1.10
    # keeps retrying the FIRST endpoint until the timeout and never tries the next one, so a dead first endpoint
    # makes a live second one unreachable (docs/messaging.md §8). Timeout 0 tries every endpoint once per attempt;
    # ZenohBus.open then retries the whole list (every 0.1 s). A file's own timeout is kept unless several
    # endpoints are in use (given by --connect or listed in the file).
    endpoints = config_value(config, "connect/endpoints")
    several = isinstance(endpoints, list) and len(endpoints) > 1
    if config_value(config, "connect/timeout_ms") is None or several:
        config.insert_json5("connect/timeout_ms", "0")
    where = ", ".join(connect) if connect else (f"the endpoints of {config_file}" if config_file else DEFAULT_ENDPOINT)
    return ZenohBus.open(config, stop=stop, wait_s=getattr(args, "connect_wait_s", None), describe=where)


def connect_aborted(exc: ConnectAbortedError, stop: threading.Event | None, logger: logging.Logger) -> int:
    """The exit status of a service whose :func:`open_bus` gave up (docs/contract.md §3): 0 when it was stopped
    (SIGINT/SIGTERM while waiting: a clean stop), 1 when ``--connect-wait-s`` ran out (it could not start)."""
    if stop is not None and stop.is_set():
        logger.info("%s", exc)
        return 0
    logger.error("%s", exc)
    return 1


# -- logging ------------------------------------------------------------------------------------------------
class _OneLineFormatter(logging.Formatter):
    """Every record on one line: tracebacks and multi-line messages are joined with `` | ``."""

    def format(self, record: logging.LogRecord) -> str:
        return super().format(record).replace("\r", "").replace("\n", " | ")


#: keep_freed_memory's glibc thresholds: arrays below this come from the heap rather than their own mapping,
#: and the heap is given back to the system only when this much is free at its top.
MMAP_THRESHOLD_BYTES: Final = 64 << 20
TRIM_THRESHOLD_BYTES: Final = 256 << 20
_M_TRIM_THRESHOLD, _M_MMAP_THRESHOLD = -1, -3  # glibc's mallopt parameters (malloc.h)


def keep_freed_memory() -> bool:
    """Have glibc's malloc keep freed memory for the next allocation (``mallopt``): arrays below
    :data:`MMAP_THRESHOLD_BYTES` from the heap, which is trimmed only above :data:`TRIM_THRESHOLD_BYTES` free.

    By default every array over 128 KiB gets a fresh mapping, unmapped when freed, so each of the traffic cycle's
    large temporaries costs its page faults again (measured: ~6,000 a cycle of the bench's spread fleet, ~12 ms
    of its ~85 ms CPU; docs/benchmarks.md). The cost: the process keeps its high-water mark (a cycle's own peak,
    reached again at every cycle). True when set; False without glibc (nothing changed)."""
    try:
        libc = ctypes.CDLL("libc.so.6")
        mallopt = libc.mallopt
    except (OSError, AttributeError):
        return False
    mallopt.argtypes = (ctypes.c_int, ctypes.c_int)
    mallopt.restype = ctypes.c_int
    return bool(mallopt(_M_MMAP_THRESHOLD, MMAP_THRESHOLD_BYTES)) and bool(
        mallopt(_M_TRIM_THRESHOLD, TRIM_THRESHOLD_BYTES)
    )


@contextlib.contextmanager
def collector_paused() -> Iterator[None]:
    """Python's cyclic garbage collector off for the block, then as it was (off stays off), on every exit.

    For the traffic cycle: it allocates tens of thousands of containers that live until it returns (the
    snapshot's models and box tuples, the verdicts, per-group lists) and makes no reference cycles, so the
    collector's passes over them during the cycle free nothing (measured: ~40 passes, ~6 ms of the bench's
    spread cycle; docs/traffic.md §3.11.m). A process-wide switch, so the service's wiring sets it, not the
    pure engine; what the block frees still goes by reference counts."""
    was = gc.isenabled()
    gc.disable()
    try:
        yield
    finally:
        if was:
            gc.enable()


def setup_logging(level: str | int = "INFO", *, stream: object = None) -> None:
    """Log to stderr (or ``stream``), one line per event: ``time level logger: message``.

    Replaces the root logger's handlers, so calling it twice does not duplicate lines.
    """
    handler = logging.StreamHandler(sys.stderr if stream is None else stream)  # type: ignore[arg-type]
    handler.setFormatter(_OneLineFormatter(LOG_FORMAT, datefmt="%Y-%m-%dT%H:%M:%S"))
    root = logging.getLogger()
    for old in list(root.handlers):
        root.removeHandler(old)
    root.addHandler(handler)
    root.setLevel(level)


# -- stopping -----------------------------------------------------------------------------------------------
#: Environment variable a parent (``sailfleet demo``) sets to "1" when a child's stdin is a pipe whose other end
#: only the parent holds: the child then stops itself when that pipe closes, i.e. when the parent is gone,
#: however it ended (SIGKILL included: the kernel closes a dead process's files). See docs/deploy.md.
LIFELINE_ENV: Final = "SAILFLEET_STDIN_LIFELINE"


def _begin_stop(event: threading.Event, reason: str, stuck_stop_s: float) -> None:
    log.info("%s: stopping", reason)
    # A clean stop takes well under a second (a few with a thousand state files to write). One stuck anyway
    # (in the transport, say) prints every thread's stack to stderr after STUCK_STOP_S and exits with status
    # 1: the log says where it hung, and the service stops anyway. faulthandler's watchdog is a C thread: it
    # fires even if the GIL is held.
    faulthandler.dump_traceback_later(stuck_stop_s, exit=True)
    event.set()


def _watch_lifeline(event: threading.Event, stuck_stop_s: float, fd: int = 0) -> None:
    # Blocks in read() until the parent's end of the pipe closes (EOF) or fails; what it reads is ignored.
    while True:
        try:
            if not os.read(fd, 4096):
                break
        except InterruptedError:
            continue
        except OSError:
            break
    if not event.is_set():
        _begin_stop(event, "the parent process is gone (stdin lifeline closed)", stuck_stop_s)


def watch_lifeline(
    stop: threading.Event, *, stuck_stop_s: float = STUCK_STOP_S, fd: int = 0
) -> threading.Thread | None:
    """Stop (set ``stop``, arm the stuck-stop watchdog) when the pipe on ``fd`` (stdin) reaches end of file.

    For children of ``sailfleet demo``, whose stdin is a pipe only the demo writes to: when the demo dies, even
    by SIGKILL, the kernel closes its end and the child stops as if it had been sent SIGTERM. Returns the
    (daemon) watching thread, or None when ``fd`` is not a pipe (a terminal or ``/dev/null`` says nothing
    about a parent: nothing is watched).
    """
    try:
        is_pipe = stat.S_ISFIFO(os.fstat(fd).st_mode)
    except OSError:
        is_pipe = False
    if not is_pipe:
        log.warning("%s is set but stdin is not a pipe: not watching the parent", LIFELINE_ENV)
        return None
    thread = threading.Thread(target=_watch_lifeline, args=(stop, stuck_stop_s, fd), name="stdin-lifeline", daemon=True)
    thread.start()
    return thread


#: What the stop-signal thread acts on: the event and stuck-stop delay of the newest install_stop_handlers.
_SIGNAL_TARGET: list[tuple[threading.Event, float]] = []
_SIGNAL_PIPE: list[int] = []
_SIGNAL_PIPE_LOCK = threading.Lock()


def _signal_pipe() -> int:
    """The write end of the process's stop-signal pipe, made (with its reading thread) on first use.

    Signal handlers write the signal's number into it and a thread of its own sets the stop event. Why not
    ``event.set()`` in the handler: Python runs a handler in the main thread between two bytecodes, possibly
    while that thread holds the event's internal lock (inside ``stop.wait(...)``, which every loop calls), and
    the handler would then wait for that lock for ever. A pipe write takes no Python lock.
    """
    with _SIGNAL_PIPE_LOCK:
        if not _SIGNAL_PIPE:
            read_fd, write_fd = os.pipe()
            os.set_blocking(write_fd, False)
            threading.Thread(target=_on_signal_pipe, args=(read_fd,), name="stop-signal", daemon=True).start()
            _SIGNAL_PIPE.append(write_fd)
        return _SIGNAL_PIPE[0]


def _on_signal_pipe(read_fd: int) -> None:
    while True:
        try:
            data = os.read(read_fd, 1)
        except InterruptedError:
            continue
        if not data:
            return
        event, stuck_stop_s = _SIGNAL_TARGET[0]
        if not event.is_set():
            _begin_stop(event, f"{signal.Signals(data[0]).name} received", stuck_stop_s)


def install_stop_handlers(
    stop: threading.Event | None = None, *, stuck_stop_s: float = STUCK_STOP_S
) -> threading.Event:
    """Make SIGINT and SIGTERM set ``stop`` (a new event if None) and return it.

    A second signal while stopping forces the exit at once (``os._exit(128 + signal)``), for a service
    stuck in shutdown; a service still running ``stuck_stop_s`` seconds (default :data:`STUCK_STOP_S`) after
    the first signal prints every thread's stack to stderr and exits with status 1. With :data:`LIFELINE_ENV`
    set to "1" (``sailfleet demo`` does it for its children), the end of stdin stops the service the same way
    (:func:`watch_lifeline`). Outside the main thread (where Python cannot install handlers) nothing is
    installed and the event is returned as is.
    """
    event = threading.Event() if stop is None else stop
    if threading.current_thread() is not threading.main_thread():
        log.debug("not the main thread: SIGINT/SIGTERM handlers not installed")
        return event

    signalled: list[int] = []
    write_fd = _signal_pipe()
    _SIGNAL_TARGET[:] = [(event, stuck_stop_s)]

    def on_signal(signum: int, frame: FrameType | None) -> None:
        # Only a pipe write here (see _signal_pipe): no Python lock may be taken in a signal handler.
        if signalled or event.is_set():  # is_set() reads a flag: no lock
            os.write(2, f"second {signal.Signals(signum).name} while stopping: forcing exit\n".encode())
            os._exit(128 + signum)
        signalled.append(signum)
        with contextlib.suppress(OSError):  # a full pipe already holds a signal to act on
            os.write(write_fd, bytes([signum]))

    signal.signal(signal.SIGINT, on_signal)
    signal.signal(signal.SIGTERM, on_signal)
    if os.environ.get(LIFELINE_ENV) == "1":
        watch_lifeline(event, stuck_stop_s=stuck_stop_s)
    return event


def wait_until_stopped(stop: threading.Event, poll_s: float = 0.5) -> None:
    """Block the main thread until ``stop`` is set, waking every ``poll_s`` seconds.

    Not ``stop.wait()``: Python runs signal handlers in the main thread only, and an untimed wait is
    interrupted only by a signal delivered to that very thread; a process with Zenoh has many other threads,
    any of which may receive SIGINT, and then the handler (which sets ``stop``) waits for the main thread's
    next bytecode. Waking up now and then bounds that delay.
    """
    while not stop.wait(poll_s):
        pass


# -- bad input ----------------------------------------------------------------------------------------------
@dataclass
class _Kind:
    count: int = 0
    last_log_s: float = float("-inf")
    suppressed: int = 0


class Counters:
    """Thread-safe counters of bad input by kind, logged with rate limiting.

    The first event of a kind is logged at once (WARNING); later ones at most once per ``log_interval_s``
    per kind, with the number suppressed since the last line, so a flood of garbage costs a few log lines.
    ``clock`` (seconds, monotonic) is injectable for tests.
    """

    def __init__(
        self,
        logger: logging.Logger | None = None,
        *,
        log_interval_s: float = 10.0,
        clock: Callable[[], float] = time.monotonic,
    ) -> None:
        self._log = logger if logger is not None else log
        self._interval_s = log_interval_s
        self._clock = clock
        self._lock = threading.Lock()
        self._kinds: dict[str, _Kind] = {}

    @property
    def log_interval_s(self) -> float:
        """The least time between two log lines of one kind, seconds (the constructor's ``log_interval_s``)."""
        return self._interval_s

    def count(self, kind: str, detail: str = "") -> int:
        """Count one event of ``kind`` (e.g. ``"bad SensorFrame"``) and maybe log ``detail``; return its count."""
        now = self._clock()
        with self._lock:
            entry = self._kinds.setdefault(kind, _Kind())
            entry.count += 1
            total = entry.count
            if now - entry.last_log_s < self._interval_s:
                entry.suppressed += 1
                return total
            suppressed, entry.suppressed, entry.last_log_s = entry.suppressed, 0, now
        more = f" ({suppressed} more since the last report)" if suppressed else ""
        self._log.warning("%s #%d: %s%s", kind, total, detail or "-", more)
        return total

    def get(self, kind: str) -> int:
        """How many events of ``kind`` were counted."""
        with self._lock:
            entry = self._kinds.get(kind)
            return 0 if entry is None else entry.count

    def snapshot(self) -> dict[str, int]:
        """Counts by kind, a copy."""
        with self._lock:
            return {k: v.count for k, v in self._kinds.items()}

    @property
    def total(self) -> int:
        """Events counted over all kinds."""
        with self._lock:
            return sum(v.count for v in self._kinds.values())

    def log_summary(self) -> None:
        """Log every count once (INFO), e.g. when the service stops."""
        counts = self.snapshot()
        if counts:
            self._log.info("bad input: %s", ", ".join(f"{k}={n}" for k, n in sorted(counts.items())))


def decode_or_count(model_type: type[M], message: Sample | bytes, counters: Counters, *, kind: str = "") -> M | None:
    """Decode a sample (or bytes) into ``model_type``; on failure count it under ``kind`` (default
    ``"bad <Model>"``), log the reason naming the field and the key (rate-limited), and return None; a
    delete sample is refused the same way (:func:`services.bus.base.decode_sample`). Never raises for bad input.
    For subscriptions, :meth:`services.bus.base.Bus.subscribe_model` does this before the handler runs.
    """
    if isinstance(message, Sample):
        return decode_sample(model_type, message, counters, kind=kind)
    try:
        return decode(model_type, message)
    except MessageError as exc:
        counters.count(kind or f"bad {model_type.__name__}", str(exc))
        return None


class Reconnecting(Protocol):
    """What :func:`reconnect_forever` keeps up to date on the input that owns the connection."""

    failures: int  # connections that failed
    messages: int  # messages taken so far: a connection that added some resets the backoff


def reconnect_forever(
    owner: Reconnecting,
    session: Callable[[], None],
    stop: threading.Event,
    *,
    retry_s: float,
    max_retry_s: float,
    describe: str,
    logger: logging.Logger,
) -> None:
    """Run ``session`` (one connection: it returns when the peer goes away, raises to be retried) until ``stop``.

    Between two connections it waits ``retry_s``, doubling up to ``max_retry_s``, back to ``retry_s`` after a
    connection that delivered messages. Every failure is counted on ``owner``; the first and every tenth are
    logged (``describe``: what is connected to). Any exception of one connection is retried, never the end of
    the input.
    """
    delay = retry_s
    while not stop.is_set():
        before = owner.messages
        try:
            session()
        except Exception as exc:
            if stop.is_set():
                return
            owner.failures += 1
            if owner.failures == 1 or owner.failures % 10 == 0:
                logger.warning("%s: %s (failure %d, retrying in %.1f s)", describe, exc or type(exc).__name__,
                               owner.failures, delay)  # fmt: skip
        if owner.messages > before:
            delay = retry_s
        if stop.wait(delay):
            return
        delay = min(max_retry_s, delay * 2.0)


def declare_alive(bus: Bus, keys: KeySpace, role: str, service_id: str) -> Handle:
    """Declare the liveliness token ``{root}/alive/{role}/{service_id}`` of a running service.

    Raises:
        InvalidArgumentError: ``role`` or ``service_id`` is not a safe key chunk.
    """
    check_id("role", role)
    check_id("service_id", service_id)
    return bus.declare_token(keys.alive(role, service_id))


# -- the service skeleton -----------------------------------------------------------------------------------
T = TypeVar("T")


class Service:
    """What :func:`run_service` hands a service's ``prepare`` and ``serve``: its parsed arguments, key space,
    stop event, bad-input counters and logger; in ``serve`` also the connected :attr:`bus`.

    What is declared or opened through it is undone by the skeleton whatever happens, last first:
    :meth:`declare_alive`'s tokens and :meth:`on_exit`'s callbacks registered in ``serve`` before the bus
    closes, those registered in ``prepare`` after it.
    """

    def __init__(
        self, name: str, args: argparse.Namespace, stop: threading.Event, counters: Counters, logger: logging.Logger
    ) -> None:
        self.name = name
        self.args = args
        self.keys = keyspace(args)
        self.stop = stop
        self.counters = counters
        self.log = logger
        self._bus: Bus | None = None
        self._exits: list[tuple[str, Callable[[], None]]] = []

    @property
    def bus(self) -> Bus:
        """The connected bus (in ``serve``). Raises BusError before :func:`run_service` has connected."""
        if self._bus is None:
            raise BusError(f"{self.name}: no bus before the service is connected")
        return self._bus

    def on_exit(self, callback: Callable[[], None], what: str = "") -> None:
        """Call ``callback()`` when the service ends (last registered, first called); an exception it raises is
        logged, and the other callbacks still run."""
        self._exits.append((what or getattr(callback, "__qualname__", "a clean-up"), callback))

    def declare_alive(self, role: str, service_id: str) -> Handle:
        """Declare the liveliness token ``alive/{role}/{service_id}`` (:func:`declare_alive`) now: call it once
        the service answers (subscribed, publishers declared). It is closed before the bus is (a goodbye the
        others see at once, not when the session's end reaches them)."""
        token = declare_alive(self.bus, self.keys, role, service_id)
        self.on_exit(token.close, f"the token alive/{role}/{service_id}")
        return token

    def every(self, period_s: float, step: Callable[[], object], *, what: str = "the main loop") -> None:
        """Call ``step()`` every ``period_s`` seconds until stopped. An exception it raises is counted and logged
        (:func:`survive`) and the loop goes on, except a BusError: the bus is gone, the service ends (exit 1)."""
        while not self.stop.wait(period_s):
            try:
                step()
            except BusError:
                raise
            except Exception as exc:
                survive(self.counters, what, exc, self.log)

    def _unwind(self, depth: int) -> None:
        while len(self._exits) > depth:
            what, callback = self._exits.pop()
            try:
                callback()
            except Exception as exc:
                self.log.warning("%s: closing %s failed: %s: %s", self.name, what, type(exc).__name__, exc)


def _connect(service: Service, _prepared: object) -> Bus:
    return open_bus(service.args, stop=service.stop)


def run_service(
    name: str,
    args: argparse.Namespace,
    serve: Callable[[Service, T], int | None],
    *,
    prepare: Callable[[Service], T] | None = None,
    logger: logging.Logger,
    connect: Callable[[Service, T], Bus] = _connect,
    install_signals: bool = True,
) -> int:
    """The ``main`` of every service: logging, stop signals, counters, the bus, the liveliness token, clean-up
    and the exit status of docs/contract.md §3, in one place.

    In order: logging at ``--log-level``; SIGINT/SIGTERM handlers (:func:`install_stop_handlers`); the
    counters (rate-limited by ``--bad-input-log-s`` when the parser has it); ``prepare(service)`` checks the
    options and loads the files (no bus yet) and returns what ``serve`` needs; ``connect`` opens the bus
    (:func:`open_bus`: waits for a router, logging, until stopped or ``--connect-wait-s``); ``serve(service,
    prepared)`` subscribes, declares its token (:meth:`Service.declare_alive`) and runs until stopped or done.
    Then the clean-ups (:meth:`Service.on_exit`), the bus closed, the bad-input summary logged.

    Exit status (returned; ``serve`` may return another one):

    - 0: ``serve`` returned (stopped by a signal, or done), or a signal came while waiting for a router;
    - 2: a usage error, the message naming the option or file: ``prepare`` raised a SailfleetError (not a
      ServiceError), a ValueError or an OSError, or the Zenoh configuration file was refused (ConfigError);
    - 1: it cannot do its job: ``prepare`` raised a ServiceError (a port in use), no router answered within
      ``--connect-wait-s``, the bus refused to open or failed (BusError), ``serve`` raised a ServiceError.

    argparse itself exits 2 for an option it refuses, before this runs. ``install_signals`` False (tests
    running a service in a thread) leaves the signal handlers alone.
    """
    setup_logging(args.log_level)
    stop = install_stop_handlers() if install_signals else threading.Event()
    interval_s = getattr(args, "bad_input_log_s", None)
    counters = Counters(logger) if interval_s is None else Counters(logger, log_interval_s=max(0.0, interval_s))
    try:
        service = Service(name, args, stop, counters, logger)
    except (SailfleetError, ValueError) as exc:  # --prefix
        logger.error("%s cannot start: %s", name, exc)
        return 2
    try:
        try:
            prepared = prepare(service) if prepare is not None else cast("T", None)
        except ServiceError as exc:
            logger.error("%s cannot start: %s", name, exc)
            return 1
        except (SailfleetError, ValueError, OSError) as exc:
            logger.error("%s cannot start: %s", name, exc)
            return 2
        depth = len(service._exits)
        try:
            bus = connect(service, prepared)
        except ConnectAbortedError as exc:
            return connect_aborted(exc, stop, logger)
        except ConfigError as exc:
            logger.error("%s cannot start: %s", name, exc)
            return 2
        except SailfleetError as exc:
            logger.error("%s cannot start: %s", name, exc)
            return 1
        with bus:
            service._bus = bus
            try:
                status = serve(service, prepared)
            except BusError as exc:
                logger.error("bus failure: %s", exc)
                return 1
            except ServiceError as exc:
                logger.error("%s: %s", name, exc)
                return 1
            finally:
                service._unwind(depth)
        return 0 if status is None else status
    finally:
        service._unwind(0)
        counters.log_summary()


def add_encounter_arguments(parser: argparse.ArgumentParser) -> None:
    """The ranges of the encounter events (docs/encounters.md), for the services that compute them."""
    group = parser.add_argument_group("encounter events (docs/encounters.md)")
    for flag, default, what in (
        ("--encounter-m", enc.DEFAULT_ENCOUNTER_M, "pairs whose CPA is within this range are an encounter"),
        ("--near-miss-m", enc.DEFAULT_NEAR_MISS_M, "an encounter at most this close is a near miss"),
        ("--collision-m", enc.DEFAULT_COLLISION_M, "an encounter at most this close is a collision"),
    ):
        group.add_argument(flag, type=positive_arg, default=default, metavar="M", help=f"{what} (default {default:g})")


def encounter_params(args: argparse.Namespace) -> EncounterParams:
    """The :class:`common.encounters.EncounterParams` of the parsed arguments.

    Raises:
        InvalidArgumentError: naming the option whose value breaks collision <= near miss <= encounter.
    """
    return EncounterParams(encounter_m=args.encounter_m, near_miss_m=args.near_miss_m, collision_m=args.collision_m)
