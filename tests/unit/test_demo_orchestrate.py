"""The demo's process handling and command line, without a router: ports, endpoints, stop order, usage errors."""

from __future__ import annotations

import socket
import threading
import time
from pathlib import Path

import pytest

from common.errors import ServiceError
from services import demo
from services.demo.orchestrate import (
    ProcessGroup,
    ServiceSpec,
    check_port_free,
    connect_endpoint,
    module_available,
    parse_tcp_endpoint,
    wait_for_port,
)
from services.runtime import LIFELINE_ENV


def test_endpoints() -> None:
    assert parse_tcp_endpoint("tcp/127.0.0.1:7447") == ("127.0.0.1", 7447)
    assert parse_tcp_endpoint("tcp/[::1]:7447") == ("::1", 7447)
    assert connect_endpoint("tcp/0.0.0.0:7447") == "tcp/127.0.0.1:7447"
    assert connect_endpoint("tcp/10.1.2.3:7000") == "tcp/10.1.2.3:7000"
    for bad in ("udp/127.0.0.1:7447", "tcp/127.0.0.1", "tcp/:7447", "tcp/h:0", "tcp/h:70000"):
        with pytest.raises(ServiceError, match="--listen"):
            parse_tcp_endpoint(bad)


def test_port_check_and_wait() -> None:
    with socket.socket() as taken:
        taken.bind(("127.0.0.1", 0))
        port = taken.getsockname()[1]
        taken.listen()
        with pytest.raises(ServiceError, match="already in use"):
            check_port_free("127.0.0.1", port)
        wait_for_port("127.0.0.1", port, timeout_s=2.0)
    with socket.socket() as free:
        free.bind(("127.0.0.1", 0))
        port = free.getsockname()[1]
    check_port_free("127.0.0.1", port)
    with pytest.raises(ServiceError, match="exited"):
        wait_for_port("127.0.0.1", port, timeout_s=5.0, alive=lambda: False)


def test_optional_modules_detected() -> None:
    assert module_available("services.sim")
    assert not module_available("services.no_such_service")
    assert not module_available("no_such_package.sub")


CHILD = """
import signal, sys, time
if sys.argv[1] == "stubborn":
    signal.signal(signal.SIGTERM, signal.SIG_IGN)
print("up", sys.argv[1], flush=True)
time.sleep(60)
"""


def test_stop_order_and_kill_after_timeout(tmp_path: Path) -> None:
    (tmp_path / "child_mod.py").write_text(CHILD)
    group = ProcessGroup(log_dir=tmp_path / "logs", env={"PYTHONPATH": str(tmp_path), "PATH": "/usr/bin:/bin"})
    router = group.start(ServiceSpec(name="router", module="child_mod", args=("polite",)))
    stubborn = group.start(ServiceSpec(name="stubborn", module="child_mod", args=("stubborn",)))
    deadline = time.monotonic() + 20.0
    while not all("up" in p.tail() for p in (router, stubborn)):
        assert time.monotonic() < deadline, "children did not start"
        time.sleep(0.05)
    start = time.monotonic()
    codes = group.stop_all(timeout_s=0.5)
    assert codes == {"stubborn": -9, "router": -15}  # SIGKILL after the timeout; the router got SIGTERM
    assert list(codes) == ["stubborn", "router"]  # the router last
    assert time.monotonic() - start < 5.0
    assert group.dead() == group.processes
    assert (tmp_path / "logs" / "stubborn.log").read_text().startswith("up stubborn")


def test_start_failure_is_a_service_error(tmp_path: Path) -> None:
    group = ProcessGroup(log_dir=tmp_path, python=str(tmp_path / "no-python"))
    with pytest.raises(ServiceError, match="cannot start x"):
        group.start(ServiceSpec(name="x", module="services.sim"))


@pytest.mark.parametrize(
    ("argv", "code"),
    [(["--listen", "udp/1.2.3.4:7447"], 2), (["--scenario", "/nonexistent.toml"], 2)],
)
def test_usage_errors_exit_2(monkeypatch: pytest.MonkeyPatch, argv: list[str], code: int) -> None:
    import services.runtime

    monkeypatch.setattr(services.runtime, "setup_logging", lambda *a, **k: None)
    assert demo.main(argv) == code


def test_bad_option_exits_2() -> None:
    with pytest.raises(SystemExit) as exc:
        demo.build_parser().parse_args(["--speed", "0"])
    assert exc.value.code == 2


def test_wait_for_port_gives_up_when_stopped() -> None:
    with socket.socket() as free:
        free.bind(("127.0.0.1", 0))
        port = free.getsockname()[1]
    stop = threading.Event()
    stop.set()
    start = time.monotonic()
    assert wait_for_port("127.0.0.1", port, timeout_s=30.0, stop=stop) is False
    assert time.monotonic() - start < 5.0


LIFELINE_CHILD = """
import os, stat, sys
print("pipe" if stat.S_ISFIFO(os.fstat(0).st_mode) else "no pipe", os.environ.get(sys.argv[1]), flush=True)
print("eof" if sys.stdin.buffer.read() == b"" else "data", flush=True)
"""


def test_children_get_a_lifeline_that_closes_with_the_group(tmp_path: Path) -> None:
    """Each child's stdin is a pipe only the demo holds, and the child is told to watch it; the child reads end
    of file once the demo lets go of it (as the kernel does when the demo dies)."""
    (tmp_path / "lifeline_mod.py").write_text(LIFELINE_CHILD)
    group = ProcessGroup(log_dir=tmp_path / "logs", env={"PYTHONPATH": str(tmp_path), "PATH": "/usr/bin:/bin"})
    first = group.start(ServiceSpec(name="first", module="lifeline_mod", args=(LIFELINE_ENV,)))
    second = group.start(ServiceSpec(name="second", module="lifeline_mod", args=(LIFELINE_ENV,)))
    deadline = time.monotonic() + 20.0
    while not all("pipe 1" in p.tail() for p in (first, second)):
        assert time.monotonic() < deadline, "children did not start"
        time.sleep(0.05)
    assert all(p.alive() for p in (first, second))  # stdin open: nothing read yet
    assert first.popen.stdin is not None
    first.popen.stdin.close()  # the second child holds no copy of the first one's write end
    assert first.popen.wait(20) == 0
    assert first.tail().splitlines() == ["pipe 1", "eof"]
    assert second.alive()
    group.stop_all(timeout_s=5.0)
    assert group.dead() == group.processes
