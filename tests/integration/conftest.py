"""Shared fixtures of every integration test: free ports, a real router process, service processes, waiting.

Every test in tests/integration is marked ``integration`` automatically. Fixtures:

- ``free_port()`` -> a free TCP port on 127.0.0.1 (function, also importable).
- ``publish_until(bus, key, payload, condition)`` -> publish until ``condition()`` holds (routes propagate).
- ``wait_for(condition, timeout_s=10, what=...)`` -> polls ``condition()`` until it returns a truthy value
  (which is returned) or fails the test naming ``what``; never a fixed sleep.
- ``router`` -> a started :class:`RouterProcess` (``python -m services.router --listen tcp/127.0.0.1:PORT``),
  ready when a client session connects; ``router.endpoint``, ``router.stop()``, ``router.kill()``,
  ``router.restart()`` (same port). Always stopped at teardown.
- ``shared_router`` -> the same, one per test module (tests must then use their own key prefix).
- ``start_service(module, *args)`` -> a started :class:`ServiceProcess` (``python -m <module> args``);
  ``proc.wait_for_line(regex)``, ``proc.stop(signal.SIGINT) -> exit code``, ``proc.lines``.
  Every process is stopped at teardown (SIGTERM, then SIGKILL).
- ``zenoh_bus`` -> a factory of :class:`services.bus.zenoh_bus.ZenohBus` clients connected to ``router``,
  closed at teardown.
"""

from __future__ import annotations

import os
import re
import signal
import socket
import subprocess
import sys
import threading
import time
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import TypeVar

import pytest
import zenoh

from services.bus.base import Bus
from services.bus.zenoh_bus import ZenohBus, zenoh_config

__all__ = ["RouterProcess", "ServiceProcess", "client_connects", "free_port", "publish_until", "wait_for"]

ROOT = Path(__file__).resolve().parents[2]
T = TypeVar("T")


def pytest_collection_modifyitems(items: list[pytest.Item]) -> None:
    here = Path(__file__).parent
    for item in items:
        if here in Path(str(item.path)).parents:
            item.add_marker(pytest.mark.integration)


def free_port() -> int:
    """A TCP port on 127.0.0.1 that was free a moment ago (the OS picks it; parallel-safe)."""
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        port: int = s.getsockname()[1]
        return port


def poll(condition: Callable[[], T], timeout_s: float, interval_s: float = 0.02) -> T | None:
    """Poll ``condition()`` until it returns a truthy value and return it, or None after ``timeout_s`` (for
    callers that report the timeout themselves, or that wait for something that may rightly not come)."""
    deadline = time.monotonic() + timeout_s
    while True:
        value = condition()
        if value:
            return value
        if time.monotonic() >= deadline:
            return None
        time.sleep(interval_s)


def wait_for(
    condition: Callable[[], T], timeout_s: float = 10.0, what: str = "condition", interval_s: float = 0.02
) -> T:
    """Poll ``condition()`` until it returns a truthy value and return it; fail the test after ``timeout_s``."""
    value = poll(condition, timeout_s, interval_s)
    if value is None:
        pytest.fail(f"timed out after {timeout_s:g} s waiting for {what}")
    return value


def publish_until(
    bus: Bus, key: str, payload: bytes, condition: Callable[[], object], timeout_s: float = 10.0, what: str = ""
) -> None:
    """Publish ``payload`` on ``key`` until ``condition()`` is truthy: subscriptions and routes take a moment
    to propagate through a router, and a message published before that is lost (plain pub/sub)."""

    def attempt() -> bool:
        bus.publish(key, payload)
        return bool(condition())

    wait_for(attempt, timeout_s, what or f"delivery on {key}")


class ServiceProcess:
    """A ``python -m <module> <args>`` subprocess whose merged stdout/stderr lines are collected."""

    def __init__(self, module: str, *args: str, env: dict[str, str] | None = None, cwd: Path = ROOT) -> None:
        self.module = module
        self.args = list(args)
        self._env = {**os.environ, "PYTHONUNBUFFERED": "1", **(env or {})}
        self._cwd = cwd
        self.lines: list[str] = []
        self._cond = threading.Condition()
        self.proc: subprocess.Popen[str] | None = None
        self.started_at = 0.0

    def start(self) -> ServiceProcess:
        self.lines.clear()
        self.started_at = time.monotonic()
        self.proc = subprocess.Popen(
            [sys.executable, "-m", self.module, *self.args],
            stdout=subprocess.PIPE,
            stderr=subprocess.STDOUT,
            stdin=subprocess.DEVNULL,
            text=True,
            env=self._env,
            cwd=self._cwd,
        )
        self._reader = threading.Thread(target=self._read, args=(self.proc,), daemon=True)
        self._reader.start()
        return self

    def _read(self, proc: subprocess.Popen[str]) -> None:
        assert proc.stdout is not None
        with proc.stdout:  # closed at EOF, i.e. when the process is gone
            for line in proc.stdout:
                with self._cond:
                    self.lines.append(line.rstrip("\n"))
                    self._cond.notify_all()
        with self._cond:
            self._cond.notify_all()

    def _reaped(self) -> int:
        # After the exit: let the reader drain and close the pipe, so no file is left open.
        assert self.proc is not None
        code = self.proc.wait(5)
        self._reader.join(5)
        return code

    @property
    def pid(self) -> int:
        assert self.proc is not None
        return self.proc.pid

    @property
    def running(self) -> bool:
        return self.proc is not None and self.proc.poll() is None

    def output(self) -> str:
        with self._cond:
            return "\n".join(self.lines)

    def lines_now(self) -> list[str]:
        """A copy of the lines collected so far (taken under the reader thread's lock, so never half-appended)."""
        with self._cond:
            return list(self.lines)

    def wait_for_line(self, pattern: str, timeout_s: float = 10.0) -> re.Match[str]:
        """The first collected line matching ``pattern`` (regex search); fails the test on timeout or exit."""
        regex = re.compile(pattern)
        deadline = time.monotonic() + timeout_s
        with self._cond:
            seen = 0
            while True:
                for line in self.lines[seen:]:
                    found = regex.search(line)
                    if found:
                        return found
                seen = len(self.lines)
                remaining = deadline - time.monotonic()
                if remaining <= 0 or (
                    self.proc is not None and self.proc.poll() is not None and seen == len(self.lines)
                ):
                    break
                self._cond.wait(min(remaining, 0.1))
        pytest.fail(f"{self.module}: no line matching {pattern!r} within {timeout_s:g} s; output:\n{self.output()}")

    def send_signal(self, sig: int) -> None:
        if self.running:
            assert self.proc is not None
            self.proc.send_signal(sig)

    def stop(self, sig: int = signal.SIGINT, timeout_s: float = 10.0) -> int:
        """Send ``sig`` and wait for the exit; return the exit code (SIGKILL and fail the test on timeout)."""
        assert self.proc is not None, "not started"
        if self.proc.poll() is None:
            self.proc.send_signal(sig)
            try:
                self.proc.wait(timeout_s)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait(5)
                self._reaped()
                tail = "\n".join(self.output().splitlines()[-30:])
                pytest.fail(
                    f"{self.module} did not stop within {timeout_s:g} s of {signal.Signals(sig).name}; "
                    f"its last output:\n{tail}"
                )
        return self._reaped()

    def wait_exit(self, timeout_s: float = 20.0) -> int:
        """Wait for the process to exit by itself; return its exit code (fail the test on timeout)."""
        assert self.proc is not None, "not started"
        try:
            self.proc.wait(timeout_s)
        except subprocess.TimeoutExpired:
            pytest.fail(f"{self.module} still running after {timeout_s:g} s:\n{self.output()}")
        return self._reaped()

    def kill(self) -> None:
        """SIGKILL (a crash: no clean-up runs in the process)."""
        if self.proc is not None and self.proc.poll() is None:
            self.proc.kill()
        if self.proc is not None:
            self._reaped()

    def terminate_quietly(self) -> None:
        """Teardown: SIGTERM, then SIGKILL after 5 s; never fails."""
        if self.proc is None:
            return
        if self.proc.poll() is None:
            self.proc.terminate()
            try:
                self.proc.wait(5)
            except subprocess.TimeoutExpired:
                self.proc.kill()
        self._reaped()


def client_connects(endpoint: str) -> bool:
    """Whether a client session can open at ``endpoint`` now (fails at once when no router answers)."""
    config = zenoh_config(connect=[endpoint])
    config.insert_json5("connect/timeout_ms", "0")
    try:
        session = zenoh.open(config)
    except zenoh.ZError:
        return False
    session.close()  # type: ignore[no-untyped-call]
    return True


class RouterProcess(ServiceProcess):
    """``python -m services.router --listen tcp/127.0.0.1:PORT`` ready once a client session connects."""

    def __init__(self, port: int, *extra: str) -> None:
        self.port = port
        self.endpoint = f"tcp/127.0.0.1:{port}"
        super().__init__("services.router", "--listen", self.endpoint, *extra)
        self.ready_s = float("nan")

    def start(self, timeout_s: float = 15.0) -> RouterProcess:
        super().start()
        wait_for(lambda: client_connects(self.endpoint) or not self.running, timeout_s, f"router at {self.endpoint}")
        if not self.running:
            pytest.fail(f"router exited with {self.proc.returncode if self.proc else '?'}:\n{self.output()}")
        self.ready_s = time.monotonic() - self.started_at
        return self

    def restart(self) -> RouterProcess:
        """Kill (SIGKILL) and start again on the same port."""
        self.kill()
        return self.start()


@pytest.fixture(name="free_port")
def _free_port() -> Callable[[], int]:
    return free_port


@pytest.fixture(name="wait_for")
def _wait_for() -> Callable[..., object]:
    return wait_for


@pytest.fixture
def router() -> Iterator[RouterProcess]:
    proc = RouterProcess(free_port())
    try:
        yield proc.start()
    finally:
        proc.terminate_quietly()


@pytest.fixture(scope="module")
def shared_router() -> Iterator[RouterProcess]:
    """One router for a whole test module: faster, for tests that isolate themselves by key prefix."""
    proc = RouterProcess(free_port())
    try:
        yield proc.start()
    finally:
        proc.terminate_quietly()


@pytest.fixture
def start_service() -> Iterator[Callable[..., ServiceProcess]]:
    started: list[ServiceProcess] = []

    def start(module: str, *args: str, env: dict[str, str] | None = None) -> ServiceProcess:
        proc = ServiceProcess(module, *args, env=env)
        started.append(proc)
        return proc.start()

    try:
        yield start
    finally:
        for proc in started:
            proc.terminate_quietly()


@pytest.fixture
def zenoh_bus(router: RouterProcess) -> Iterator[Callable[[], ZenohBus]]:
    buses: list[ZenohBus] = []

    def connect() -> ZenohBus:
        bus = ZenohBus.open(zenoh_config(connect=[router.endpoint]), wait_s=10.0)
        buses.append(bus)
        return bus

    try:
        yield connect
    finally:
        for bus in buses:
            bus.close()
