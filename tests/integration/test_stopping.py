"""Stopping, many times in a row: every service and the demo exit 0 within a bound on SIGINT and
SIGTERM at any moment (while starting, once running, with the router gone), and the demo's children never
outlive it, even when it is SIGKILLed (their stdin lifeline closes; docs/deploy.md, "Stopping")."""

from __future__ import annotations

import contextlib
import os
import re
import signal
import time
from collections.abc import Callable, Iterator
from pathlib import Path

import pytest

from tests.integration.conftest import RouterProcess, ServiceProcess, free_port, wait_for

ROOT = Path(__file__).resolve().parents[2]
SCENARIO = str(ROOT / "deploy" / "scenarios" / "three_boats.toml")
#: What a stop may take, signal to exit: a stop takes about a second on two loaded cores.
STOP_BOUND_S = 5.0
#: How long a start may take: not what is tested here, and Python imports alone took tens of seconds in a full
#: `-n 2` run at a load average of 18 on two cores.
READY_S = 90.0

pytestmark = pytest.mark.slow


def _alive(pid: int) -> bool:
    """True while ``pid`` runs (a zombie, dead but not yet reaped by its new parent, counts as gone)."""
    try:
        with open(f"/proc/{pid}/stat", encoding="ascii") as f:
            return f.read().rpartition(")")[2].split()[0] != "Z"
    except FileNotFoundError:
        return False


def _children(demo: ServiceProcess) -> dict[str, int]:
    return {n: int(p) for n, p in re.findall(r"started (\S+) \(pid (\d+)\)", demo.output())}


def _stop_within(proc: ServiceProcess, sig: int, bound_s: float = STOP_BOUND_S) -> tuple[int, float]:
    start = time.monotonic()
    code = proc.stop(sig, timeout_s=bound_s)  # fails the test (and kills it) beyond the bound
    return code, time.monotonic() - start


@pytest.fixture
def demo_runner(tmp_path: Path) -> Iterator[Callable[..., ServiceProcess]]:
    started: list[ServiceProcess] = []

    def start(run: int, *extra: str) -> ServiceProcess:
        proc = ServiceProcess(
            "services.demo", "--scenario", SCENARIO, "--speed", "10", "--listen", f"tcp/127.0.0.1:{free_port()}",
            "--log-dir", str(tmp_path / f"run{run}"), "--refresh-s", "0.5", "--http", "127.0.0.1:0", *extra,
        )  # fmt: skip
        started.append(proc)
        return proc.start()

    try:
        yield start
    finally:
        for proc in started:
            proc.terminate_quietly()
            for pid in _children(proc).values():  # never leave a child behind, whatever failed
                if _alive(pid):
                    with contextlib.suppress(ProcessLookupError):
                        os.kill(pid, signal.SIGKILL)


def test_the_demo_stops_within_the_bound_again_and_again(demo_runner: Callable[..., ServiceProcess]) -> None:
    """Ten demos, each stopped at another moment (router up, boats starting, simulation running) by SIGINT or
    SIGTERM: each exits 0 within STOP_BOUND_S and leaves no child running."""
    moments = [
        r"started router \(pid",  # while the router starts
        r"started boat-beat \(pid",  # while the boats start and announce themselves
        r"started sim \(pid",  # the simulator importing
        r"^beat\s+\d/2\s+\S+",  # the live table: every service up
    ]
    worst_s = 0.0
    for run in range(10):
        # Runs 4 and 9 with the shore services too (monitor and traffic), the others without (faster to start).
        shore = () if run % 5 == 4 else ("--without", "monitor", "--without", "traffic")
        demo = demo_runner(run, *shore)
        demo.wait_for_line(moments[run % len(moments)], timeout_s=READY_S)
        sig = signal.SIGINT if run % 2 == 0 else signal.SIGTERM
        code, took_s = _stop_within(demo, sig)
        worst_s = max(worst_s, took_s)
        assert code == 0, f"run {run}: exit {code}\n{demo.output()}"
        left = list(_children(demo).values())
        wait_for(lambda: not any(_alive(p) for p in left), 5.0, f"run {run}: every child gone")  # noqa: B023
        assert "Traceback" not in demo.output()
    print(f"worst demo stop: {worst_s:.2f} s")  # shown with -s, for the record


def test_the_demos_children_stop_when_the_demo_is_killed(demo_runner: Callable[..., ServiceProcess]) -> None:
    """SIGKILL leaves the demo no time to stop anything: its children notice their lifeline close and stop."""
    demo = demo_runner(0, "--with", "monitor", "--with", "traffic")
    demo.wait_for_line(r"^beat\s+\d/2\s+\S+", timeout_s=READY_S)
    pids = _children(demo)
    assert set(pids) >= {"router", "boat-reach", "boat-run", "boat-beat", "monitor", "traffic", "sim"}
    assert all(_alive(p) for p in pids.values())
    demo.kill()
    wait_for(lambda: not any(_alive(p) for p in pids.values()), 15.0, "every child of the killed demo gone")
    log_dir = Path(demo.args[demo.args.index("--log-dir") + 1])
    for name in pids:
        text = (log_dir / f"{name}.log").read_text(errors="replace")
        assert "stdin lifeline closed" in text, f"{name} did not stop by its lifeline:\n{text[-2000:]}"


SERVICES: dict[str, tuple[tuple[str, ...], str]] = {
    # name -> (arguments after the module, the line that says it is up)
    "boat": (("--id", "reach", "--scenario", SCENARIO), r"boat service up"),
    "sim": (("--scenario", SCENARIO, "--speed", "10"), r"simulating 'three_boats'"),
    "traffic": ((), r"traffic service \S+ up"),
    "monitor": (("--http", "127.0.0.1:0"), r"monitor subscribed under"),
}


@pytest.mark.parametrize("name", sorted(SERVICES))
def test_each_service_stops_within_the_bound_again_and_again(
    name: str, start_service: Callable[..., ServiceProcess], shared_router: RouterProcess
) -> None:
    """Stopped while starting (SIGTERM before its handlers exist ends it by default: -15 is a clean stop too)
    and once up (SIGINT and SIGTERM), each service exits within STOP_BOUND_S, every time."""
    args, ready = SERVICES[name]
    prefix = f"stop{name}"
    for cycle in range(4):
        proc = start_service(
            f"services.{name}", *args, "--connect", shared_router.endpoint, "--prefix", prefix, "--log-level", "INFO"
        )
        if cycle == 0:
            code, _ = _stop_within(proc, signal.SIGTERM)  # at once: importing, or waiting for the router
            assert code in (0, -signal.SIGTERM), proc.output()
            continue
        proc.wait_for_line(ready, timeout_s=READY_S)
        code, _ = _stop_within(proc, signal.SIGINT if cycle % 2 else signal.SIGTERM)
        assert code == 0, proc.output()
        assert "Traceback" not in proc.output()


def test_services_stop_within_the_bound_with_the_router_gone(start_service: Callable[..., ServiceProcess]) -> None:
    """A router that vanishes (SIGKILL) under running services: each still stops at once, cleanly."""
    router = RouterProcess(free_port()).start()
    try:
        procs = {
            name: start_service(f"services.{name}", *args, "--connect", router.endpoint, "--prefix", "gone")
            for name, (args, _) in SERVICES.items()
        }
        for name, proc in procs.items():
            proc.wait_for_line(SERVICES[name][1], timeout_s=READY_S)
        router.kill()
        for i, (name, proc) in enumerate(procs.items()):
            code, _ = _stop_within(proc, signal.SIGINT if i % 2 else signal.SIGTERM)
            assert code == 0, f"{name}: exit {code}\n{proc.output()}"
    finally:
        router.terminate_quietly()


def test_the_router_stops_within_the_bound_again_and_again() -> None:
    for cycle in range(4):
        router = RouterProcess(free_port()).start()
        try:
            code, _ = _stop_within(router, signal.SIGINT if cycle % 2 else signal.SIGTERM)
            assert code == 0, router.output()
        finally:
            router.terminate_quietly()
