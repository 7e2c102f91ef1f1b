"""``sailfleet demo`` end to end: router, simulator and boat processes, the live table, Ctrl-C, the metrics."""

from __future__ import annotations

import os
import re
import signal
import socket
from collections.abc import Callable
from pathlib import Path

from tests.integration.conftest import ServiceProcess, free_port, wait_for

ROOT = Path(__file__).resolve().parents[2]
SCENARIO = str(ROOT / "deploy" / "scenarios" / "three_boats.toml")


def _gone(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return True
    return False


def test_demo_runs_and_stops_cleanly_on_sigint(start_service: Callable[..., ServiceProcess], tmp_path: Path) -> None:
    listen = f"tcp/127.0.0.1:{free_port()}"
    demo = start_service(
        "services.demo",
        "--scenario",
        SCENARIO,
        "--speed",
        "10",
        "--listen",
        listen,
        "--log-dir",
        str(tmp_path),
        "--refresh-s",
        "0.5",
        "--without",  # the mechanics of the demo alone; the shore services have their own tests
        "monitor",
        "--without",
        "traffic",
    )
    # The table shows every boat following its line and moving (statuses flow through the demo's router).
    for boat in ("reach", "run", "beat"):
        demo.wait_for_line(rf"^{boat}\s+\d/2\s+follow\s+\S+\s+\S+\s+[1-9]\d*$", timeout_s=40.0)
    pids = [int(m) for m in re.findall(r"started \S+ \(pid (\d+)\)", demo.output())]
    assert len(pids) == 5  # router, 3 boats, simulator
    assert demo.stop(signal.SIGINT, timeout_s=30.0) == 0
    out = demo.output()
    assert "end of run (stopped by signal):" in out
    metrics = out[out.index("end of run") :].splitlines()
    table = metrics[2 : metrics.index("", 2)] if "" in metrics[2:] else metrics[2:]  # up to the encounter table
    rows = {line.split()[0]: line.split() for line in table if line.strip()}
    assert set(rows) >= {"reach", "run", "beat"}
    assert all(float(rows[b][2]) > 0 for b in ("reach", "run", "beat"))  # distance sailed
    assert re.search(r"^encounter events \(sim\): \d+ collisions", out, re.MULTILINE)
    wait_for(lambda: all(_gone(p) for p in pids), timeout_s=5.0, what="every child process gone")
    assert {p.name for p in tmp_path.iterdir()} == {
        "router.log",
        "sim.log",
        "boat-reach.log",
        "boat-run.log",
        "boat-beat.log",
    }
    assert "Traceback" not in out


def test_demo_refuses_a_taken_port(start_service: Callable[..., ServiceProcess], tmp_path: Path) -> None:
    with socket.socket() as taken:
        taken.bind(("127.0.0.1", 0))
        taken.listen()
        port = taken.getsockname()[1]
        demo = start_service(
            "services.demo",
            "--scenario",
            SCENARIO,
            "--listen",
            f"tcp/127.0.0.1:{port}",
            "--log-dir",
            str(tmp_path),
            "--http",
            "127.0.0.1:0",
        )
        wait_for(lambda: not demo.running, timeout_s=20.0, what="the demo to give up")
        assert demo.stop(signal.SIGINT) == 1
        assert "already in use" in demo.output()
    assert not any(tmp_path.iterdir())  # nothing was started


def test_demo_interrupted_while_starting(start_service: Callable[..., ServiceProcess], tmp_path: Path) -> None:
    demo = start_service(
        "services.demo",
        "--scenario",
        SCENARIO,
        "--listen",
        f"tcp/127.0.0.1:{free_port()}",
        "--log-dir",
        str(tmp_path),
        "--http",
        "127.0.0.1:0",
    )
    demo.wait_for_line(r"started boat-beat \(pid \d+\)", timeout_s=30.0)
    assert demo.stop(signal.SIGINT, timeout_s=30.0) == 0
    pids = [int(m) for m in re.findall(r"started \S+ \(pid (\d+)\)", demo.output())]
    assert pids
    wait_for(lambda: all(_gone(p) for p in pids), timeout_s=5.0, what="every child process gone")
    assert "end of run (stopped by signal):" in demo.output()


def test_demo_with_traffic_reports_verdicts(start_service: Callable[..., ServiceProcess], tmp_path: Path) -> None:
    """With the traffic service the demo's boats require verdicts, and the end table shows them."""
    demo = start_service(
        "services.demo",
        "--with",
        "traffic",
        "--without",
        "monitor",
        "--scenario",
        SCENARIO,
        "--speed",
        "20",
        "--listen",
        f"tcp/127.0.0.1:{free_port()}",
        "--log-dir",
        str(tmp_path),
        "--refresh-s",
        "0.5",
    )
    demo.wait_for_line(r"started traffic \(pid \d+\)", timeout_s=40.0)
    demo.wait_for_line(r"started boat-beat \(pid \d+\): .*--require-verdicts", timeout_s=5.0)
    # A boat leaves its fail-safe anchor only once a verdict has proven its course: "follow" (its line) or
    # "evade" (a proven evasive course, docs/contract.md §4) means one arrived.
    demo.wait_for_line(r"^\w+\s+\d/2\s+(follow|evade)\s+\S+\s+\S+\s+[1-9]\d*$", timeout_s=60.0)
    assert demo.stop(signal.SIGINT, timeout_s=30.0) == 0
    out = demo.output()
    tail = out[out.index("end of run") :]
    assert "traffic: anchors / evasions / unproven verdicts per boat" in tail
    assert re.search(r"^\s+beat\s+\d+ /\s+\d+ /\s+\d+$", tail, re.MULTILINE)
