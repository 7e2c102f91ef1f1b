"""The service runtime: arguments, logging, counters with rate limiting, decode helper, liveliness, stop."""

from __future__ import annotations

import argparse
import faulthandler
import gc
import io
import logging
import os
import signal
import subprocess
import sys
import threading
from pathlib import Path

import pytest

from common.errors import ConfigError, InvalidArgumentError
from common.keys import KeySpace
from common.messages import ActuatorCommand, encode
from services import runtime
from services.bus.base import Sample
from services.bus.fake import FakeNetwork
from services.bus.zenoh_bus import DEFAULT_ENDPOINT, RETRY, check_endpoint, config_value, zenoh_config


def _parse(*argv: str) -> argparse.Namespace:
    parser = argparse.ArgumentParser(prog="test")
    runtime.add_bus_arguments(parser)
    return parser.parse_args(list(argv))


def test_bus_arguments_defaults() -> None:
    args = _parse()
    assert args.connect == []
    assert args.zenoh_config is None
    assert args.prefix == "sailfleet"
    assert args.log_level == "INFO"
    assert args.connect_wait_s is None
    assert runtime.keyspace(args) == KeySpace("sailfleet")


def test_bus_arguments_values() -> None:
    args = _parse(
        "--connect", "tcp/127.0.0.1:7447", "--connect", "tcp/[::1]:7448", "--zenoh-config", "c.json5",
        "--prefix", "test/run1", "--log-level", "debug", "--connect-wait-s", "2.5",
    )  # fmt: skip
    assert args.connect == ["tcp/127.0.0.1:7447", "tcp/[::1]:7448"]
    assert args.zenoh_config == "c.json5"
    assert runtime.keyspace(args).status("b") == "test/run1/@v1/boat/b/status"
    assert (args.log_level, args.connect_wait_s) == ("DEBUG", 2.5)


@pytest.mark.parametrize(
    "argv",
    [
        ["--connect", "127.0.0.1:7447"],
        ["--connect", "tcp/127.0.0.1"],
        ["--connect", "tcp/127.0.0.1:99999"],
        ["--prefix", "a/*"],
        ["--prefix", ""],
        ["--connect-wait-s", "-1"],
        ["--connect-wait-s", "nan"],
        ["--log-level", "loud"],
    ],
)
def test_bad_bus_arguments_are_usage_errors(argv: list[str], capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as info:
        _parse(*argv)
    assert info.value.code == 2
    assert argv[0] in capsys.readouterr().err


def test_logging_is_one_line_per_event_even_with_a_traceback() -> None:
    stream = io.StringIO()
    root = logging.getLogger()
    saved = (list(root.handlers), root.level)
    try:
        runtime.setup_logging("INFO", stream=stream)
        runtime.setup_logging("INFO", stream=stream)  # idempotent: no duplicate handler
        log = logging.getLogger("sailfleet.test")
        log.debug("hidden")
        log.info("first\nsecond")
        try:
            raise ValueError("boom")
        except ValueError:
            log.exception("failed")
    finally:
        root.handlers[:] = saved[0]
        root.setLevel(saved[1])
    lines = stream.getvalue().splitlines()
    assert len(lines) == 2, lines
    assert "INFO sailfleet.test: first | second" in lines[0]
    assert "ERROR sailfleet.test: failed | Traceback" in lines[1]
    assert "ValueError: boom" in lines[1]


class _Clock:
    def __init__(self) -> None:
        self.now = 1000.0

    def __call__(self) -> float:
        return self.now


def test_counters_count_everything_and_rate_limit_the_log(caplog: pytest.LogCaptureFixture) -> None:
    clock = _Clock()
    counters = runtime.Counters(logging.getLogger("sailfleet.counters"), log_interval_s=10.0, clock=clock)
    with caplog.at_level(logging.WARNING, logger="sailfleet.counters"):
        for i in range(1000):
            counters.count("bad SensorFrame", f"garbage {i}")
        counters.count("bad Mission", "x")
        assert len(caplog.records) == 2  # first of each kind only
        clock.now += 10.0
        counters.count("bad SensorFrame", "later")
        assert len(caplog.records) == 3
    assert "999 more since the last report" in caplog.records[-1].getMessage()
    assert "later" in caplog.records[-1].getMessage()
    assert counters.get("bad SensorFrame") == 1001
    assert counters.get("never") == 0
    assert counters.snapshot() == {"bad SensorFrame": 1001, "bad Mission": 1}
    assert counters.total == 1002


def test_counters_are_thread_safe() -> None:
    counters = runtime.Counters(logging.getLogger("sailfleet.quiet"), log_interval_s=1e9)
    threads = [threading.Thread(target=lambda: [counters.count("k") for _ in range(2000)]) for _ in range(4)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert counters.get("k") == 8000


def test_counters_summary(caplog: pytest.LogCaptureFixture) -> None:
    counters = runtime.Counters(logging.getLogger("sailfleet.sum"))
    with caplog.at_level(logging.INFO, logger="sailfleet.sum"):
        counters.log_summary()
        assert not caplog.records
        counters.count("b", "x")
        counters.count("a", "y")
        counters.log_summary()
    assert caplog.records[-1].getMessage() == "bad input: a=1, b=1"


def test_decode_or_count_returns_models_and_counts_garbage(caplog: pytest.LogCaptureFixture) -> None:
    counters = runtime.Counters(logging.getLogger("sailfleet.decode"))
    good = ActuatorCommand(boat_id="b1", t=1.0, rudder_rad=0.1, sail_max_rad=0.5, mode="follow")
    key = "sailfleet/@v1/boat/b1/command"
    assert runtime.decode_or_count(ActuatorCommand, Sample(key, encode(good)), counters) == good
    assert runtime.decode_or_count(ActuatorCommand, encode(good), counters) == good
    with caplog.at_level(logging.WARNING, logger="sailfleet.decode"):
        bad = encode(good).replace(b'"rudder_rad":0.1', b'"rudder_rad":9')
        assert runtime.decode_or_count(ActuatorCommand, Sample(key, bad), counters) is None
        assert runtime.decode_or_count(ActuatorCommand, b"\xff\x00", counters) is None
        assert runtime.decode_or_count(ActuatorCommand, b"{}", counters, kind="custom") is None
    assert counters.snapshot() == {"bad ActuatorCommand": 2, "custom": 1}
    message = caplog.records[0].getMessage()
    assert "ActuatorCommand.rudder_rad: must be <= " in message
    assert f"on {key}" in message


def test_declare_alive_is_visible_and_validates_ids() -> None:
    net = FakeNetwork()
    keys = KeySpace("t")
    with net.connect() as service, net.connect() as monitor:
        handle = runtime.declare_alive(service, keys, "boat", "b1")
        assert monitor.alive_tokens(keys.all_alive()) == ["t/@v1/alive/boat/b1"]
        handle.close()
        assert monitor.alive_tokens(keys.all_alive()) == []
        with pytest.raises(InvalidArgumentError, match=r"^service_id: "):
            runtime.declare_alive(service, keys, "boat", "a/b")
        with pytest.raises(InvalidArgumentError, match=r"^role: "):
            runtime.declare_alive(service, keys, "*", "b1")


def test_stop_handlers_set_the_event_and_a_second_signal_forces_exit() -> None:
    old = signal.getsignal(signal.SIGINT), signal.getsignal(signal.SIGTERM)
    exits: list[int] = []
    try:
        stop = runtime.install_stop_handlers()
        assert not stop.is_set()
        os.kill(os.getpid(), signal.SIGTERM)
        assert stop.wait(5)
        handler = signal.getsignal(signal.SIGINT)
        assert callable(handler)
        original_exit = os._exit
        os._exit = exits.append  # type: ignore[assignment]
        try:
            handler(signal.SIGINT, None)
        finally:
            os._exit = original_exit
        assert exits == [128 + signal.SIGINT]
    finally:
        faulthandler.cancel_dump_traceback_later()  # the stuck-stop watchdog the first signal armed
        signal.signal(signal.SIGINT, old[0])
        signal.signal(signal.SIGTERM, old[1])


ROOT = Path(__file__).resolve().parents[2]
STUCK = """
import time
from services import runtime
runtime.setup_logging()
stop = runtime.install_stop_handlers(stuck_stop_s=1.0)
print("ready", flush=True)
stop.wait(30)
print("stopping", flush=True)
def close_the_session_forever():
    while True:
        time.sleep(0.05)
close_the_session_forever()
"""


def test_a_service_stuck_after_the_stop_signal_dumps_its_stacks_and_exits() -> None:
    proc = subprocess.Popen(
        [sys.executable, "-c", STUCK], cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True
    )
    try:
        assert proc.stdout is not None
        assert proc.stdout.readline().strip() == "ready"
        proc.send_signal(signal.SIGINT)
        _, err = proc.communicate(timeout=20)
    finally:
        proc.kill()
    assert proc.returncode == 1
    assert "SIGINT received: stopping" in err
    assert "Timeout" in err
    assert "close_the_session_forever" in err  # the stack says where it hung


LIFELINE_CHILD = """
from services import runtime
runtime.setup_logging()
stop = runtime.install_stop_handlers()
print("ready", flush=True)
stopped = stop.wait(30)
print("stopped" if stopped else "timed out", flush=True)
"""


def test_a_child_stops_when_its_lifeline_closes() -> None:
    """The parent's end of the stdin pipe closing (its death, however it died) stops the child as a signal would."""
    env = {**os.environ, runtime.LIFELINE_ENV: "1"}
    proc = subprocess.Popen(
        [sys.executable, "-c", LIFELINE_CHILD],
        cwd=ROOT,
        env=env,
        stdin=subprocess.PIPE,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        assert proc.stdout is not None
        assert proc.stdin is not None
        assert proc.stdout.readline().strip() == "ready"
        proc.stdin.write("anything the parent writes is ignored\n")
        proc.stdin.flush()
        proc.stdin.close()  # what the kernel does when the parent dies
        proc.wait(20)
        assert proc.stderr is not None
        out, err = proc.stdout.read(), proc.stderr.read()
    finally:
        proc.kill()
        proc.wait()
        for pipe in (proc.stdout, proc.stderr):
            if pipe is not None:
                pipe.close()
    assert proc.returncode == 0
    assert out.strip() == "stopped"
    assert "the parent process is gone (stdin lifeline closed): stopping" in err


def test_a_lifeline_that_is_not_a_pipe_is_not_watched() -> None:
    # /dev/null reads as end of file at once: watching it would stop every service started without a parent pipe.
    env = {**os.environ, runtime.LIFELINE_ENV: "1"}
    proc = subprocess.Popen(
        [sys.executable, "-c", LIFELINE_CHILD],
        cwd=ROOT,
        env=env,
        stdin=subprocess.DEVNULL,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        assert proc.stdout is not None
        assert proc.stdout.readline().strip() == "ready"
        proc.send_signal(signal.SIGTERM)
        out, err = proc.communicate(timeout=20)
    finally:
        proc.kill()
        proc.wait()
    assert out.strip() == "stopped"
    assert "stdin is not a pipe: not watching the parent" in err
    assert "lifeline closed" not in err
    assert "SIGTERM received: stopping" in err


def test_watch_lifeline_sets_the_event_on_end_of_file() -> None:
    read_fd, write_fd = os.pipe()
    stop = threading.Event()
    try:
        thread = runtime.watch_lifeline(stop, stuck_stop_s=60.0, fd=read_fd)
        assert thread is not None
        assert not stop.wait(0.05)  # a live parent: nothing happens
        os.close(write_fd)
        assert stop.wait(10)
        thread.join(10)
        assert not thread.is_alive()
    finally:
        faulthandler.cancel_dump_traceback_later()
        os.close(read_fd)


def test_survive_counts_logs_the_first_traceback_and_names_the_place(caplog: pytest.LogCaptureFixture) -> None:
    counters = runtime.Counters(log_interval_s=0.0)

    def handler(x: int) -> None:
        raise ValueError(f"surprise {x}")

    guarded = runtime.guarded(handler, counters, "the test handler")
    with caplog.at_level(logging.DEBUG):
        guarded(1)  # does not raise
        guarded(2)
    assert counters.snapshot() == {"internal error in the test handler": 2}
    errors = [r for r in caplog.records if r.levelno == logging.ERROR]
    assert len(errors) == 1  # the traceback once; then the counters' (rate-limited) lines
    assert errors[0].exc_info is not None
    assert "the test handler raised (the service goes on)" in errors[0].getMessage()
    warnings = [r.getMessage() for r in caplog.records if r.levelno == logging.WARNING]
    assert any("ValueError: surprise 2 at test_runtime.py:" in w for w in warnings)
    assert guarded.__name__ == "handler"
    # Not for what must stop a service: KeyboardInterrupt and SystemExit pass through.
    with pytest.raises(KeyboardInterrupt):
        runtime.guarded(_interrupt, counters, "x")()


def _interrupt() -> None:
    raise KeyboardInterrupt


def test_stop_handlers_outside_the_main_thread_do_nothing() -> None:
    before = signal.getsignal(signal.SIGTERM)
    out: list[threading.Event] = []
    thread = threading.Thread(target=lambda: out.append(runtime.install_stop_handlers()))
    thread.start()
    thread.join()
    assert not out[0].is_set()
    assert signal.getsignal(signal.SIGTERM) is before


# -- Zenoh configuration (no network: zenoh.Config only) ---------------------------------------------------
ROOT = Path(__file__).resolve().parents[2]


def test_zenoh_config_defaults() -> None:
    config = zenoh_config()
    assert config_value(config, "mode") == "client"
    assert config_value(config, "connect/endpoints") == [DEFAULT_ENDPOINT]
    assert config_value(config, "scouting/multicast/enabled") is False
    assert config_value(config, "connect/retry") == RETRY
    config = zenoh_config(mode="router", listen=["tcp/127.0.0.1:9000"], connect=["tcp/10.0.0.1:7447"])
    assert config_value(config, "mode") == "router"
    assert config_value(config, "listen/endpoints") == ["tcp/127.0.0.1:9000"]
    assert config_value(config, "connect/endpoints") == ["tcp/10.0.0.1:7447"]


def test_zenoh_config_from_file_keeps_the_file_and_overrides_endpoints(tmp_path: Path) -> None:
    config = zenoh_config(config_file=ROOT / "deploy" / "zenoh" / "client.json5", connect=["tcp/127.0.0.1:9"])
    assert config_value(config, "mode") == "client"
    assert config_value(config, "connect/endpoints") == ["tcp/127.0.0.1:9"]
    assert config_value(config, "connect/timeout_ms") == 0  # every endpoint tried per attempt (failover)
    bare = tmp_path / "bare.json5"
    bare.write_text('{ connect: { endpoints: ["tcp/127.0.0.1:7"] } }')
    config = zenoh_config(config_file=bare)
    assert config_value(config, "mode") == "client"  # filled in: the file does not say
    assert config_value(config, "connect/retry") == RETRY
    assert config_value(config, "connect/endpoints") == ["tcp/127.0.0.1:7"]
    peer = tmp_path / "peer.json5"
    peer.write_text('{ mode: "peer", connect: { retry: { period_init_ms: 1000 } } }')
    config = zenoh_config(config_file=peer)
    assert config_value(config, "mode") == "peer"  # the file wins
    assert config_value(config, "connect/retry")["period_init_ms"] == 1000


def test_shipped_configs_use_only_zenoh_keys(tmp_path: Path) -> None:
    # zenoh.Config rejects unknown keys (the schema zenohd uses), so parsing proves the files are portable.
    router = zenoh_config(mode="router", config_file=ROOT / "deploy" / "zenoh" / "router.json5")
    assert config_value(router, "mode") == "router"
    assert config_value(router, "listen/endpoints") == ["tcp/127.0.0.1:7447"]
    assert config_value(router, "scouting/multicast/enabled") is False
    assert config_value(router, "scouting/delay") == 0
    assert config_value(router, "connect/retry") == RETRY
    bogus = tmp_path / "bogus.json5"
    bogus.write_text('{ mode: "router", listen: { endpoints: [], bogus_key: 1 } }')
    with pytest.raises(ConfigError, match=r"bogus\.json5.*unknown field `bogus_key`"):
        zenoh_config(config_file=bogus)


def test_config_errors_name_the_file(tmp_path: Path) -> None:
    with pytest.raises(ConfigError, match=r"nope\.json5.*no such file"):
        zenoh_config(config_file=tmp_path / "nope.json5")
    broken = tmp_path / "broken.json5"
    broken.write_text("{ mode: ")
    with pytest.raises(ConfigError, match=r"broken\.json5") as info:
        zenoh_config(config_file=broken)
    assert ".rs:" not in str(info.value)  # Zenoh's source locations are stripped


@pytest.mark.parametrize(
    "endpoint",
    ["tcp/127.0.0.1:7447", "tcp/localhost:1", "udp/10.0.0.1:7447", "tcp/[::1]:7447", "tls/host.example:443",
     "quic/h:1", "ws/h:80", "unixsock-stream//tmp/z.sock", "tcp/127.0.0.1:7447#iface=lo"],
)  # fmt: skip
def test_good_endpoints(endpoint: str) -> None:
    assert check_endpoint(endpoint) == endpoint
    zenoh_config(connect=[endpoint])


@pytest.mark.parametrize(
    "endpoint", ["", "127.0.0.1:7447", "tcp/127.0.0.1", "tcp/:7447", "http/h:80", "tcp/h:70000", "tcp/h:7447 x"]
)
def test_bad_endpoints(endpoint: str) -> None:
    with pytest.raises(ConfigError, match="endpoint"):
        check_endpoint(endpoint)
    with pytest.raises(ConfigError, match="endpoint"):
        zenoh_config(connect=[endpoint])


_SIGNAL_WHILE_WAITING = """
import signal, sys, threading
from services import runtime


class Guarded(threading.Event):
    # A stop event whose set() takes ``lock``, as threading.Event.set takes the lock its wait() holds.

    def __init__(self) -> None:
        super().__init__()
        self.lock = threading.Lock()

    def set(self) -> None:
        with self.lock:
            super().set()


runtime.setup_logging("INFO")
stop = Guarded()
runtime.install_stop_handlers(stop, stuck_stop_s=float(sys.argv[1]))
# The moment a loop's ``stop.wait(...)`` holds the event's lock: the signal's handler runs right here.
with stop.lock:
    signal.raise_signal(signal.SIGINT)
print("stopped" if stop.wait(10.0) else "not stopped", flush=True)
"""


def test_a_signal_while_the_main_thread_holds_the_stop_events_lock_still_stops(tmp_path: Path) -> None:
    # A handler that set the event itself would wait for that lock for ever (the stuck-stop watchdog would then
    # end the process with status 1 after its delay).
    proc = subprocess.run(
        [sys.executable, "-c", _SIGNAL_WHILE_WAITING, "3"],
        capture_output=True,
        text=True,
        timeout=60,
        cwd=Path(__file__).resolve().parents[2],
        check=False,
    )
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.strip() == "stopped"
    assert "SIGINT received: stopping" in proc.stderr


def test_keep_freed_memory_sets_glibcs_thresholds() -> None:
    # On this platform (Linux, glibc) the thresholds are set; setting them again is harmless.
    assert runtime.keep_freed_memory()
    assert runtime.keep_freed_memory()


@pytest.mark.parametrize("enabled", [True, False])
def test_collector_paused_is_off_inside_and_as_it_was_after(enabled: bool) -> None:
    """Off in the block, then as before (off stays off), also when the block raises."""
    was = gc.isenabled()
    try:
        if enabled:
            gc.enable()
        else:
            gc.disable()
        with runtime.collector_paused():
            assert not gc.isenabled()
        assert gc.isenabled() is enabled
        inside: list[bool] = []

        def fails() -> None:
            with runtime.collector_paused():
                inside.append(gc.isenabled())
                raise RuntimeError("inside")

        with pytest.raises(RuntimeError, match="inside"):
            fails()
        assert inside == [False]
        assert gc.isenabled() is enabled
    finally:
        if was:
            gc.enable()
        else:
            gc.disable()
