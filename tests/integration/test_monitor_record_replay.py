"""The monitor as a process with a real router: the recorder's rows equal what was published, a SIGKILLed
monitor keeps everything received more than a second before, SIGINT exits 0, and ``sailfleet replay``
republishes the recorded statuses (same bytes, same order) to a subscriber."""

from __future__ import annotations

import json
import signal
import threading
import time
import urllib.request
from collections.abc import Callable
from pathlib import Path
from typing import Any

from common.keys import KeySpace
from common.messages import encode
from services.bus.base import Sample
from services.bus.zenoh_bus import ZenohBus
from services.recording.recorder import latest_run, open_readonly
from tests.integration.conftest import RouterProcess, ServiceProcess, publish_until, wait_for
from tests.unit.test_monitor_state import command, snapshot, status, verdict


def _api(url: str) -> dict[str, Any]:
    with urllib.request.urlopen(url + "api/state", timeout=10) as resp:
        data: dict[str, Any] = json.loads(resp.read())
        return data


def _start_monitor(
    start: Callable[..., ServiceProcess], router: RouterProcess, keys: KeySpace, db: Path
) -> tuple[ServiceProcess, str]:
    proc = start(
        "services.monitor", "--http", "127.0.0.1:0", "--db", str(db), "--connect", router.endpoint,
        "--prefix", keys.prefix,
    )  # fmt: skip
    url = proc.wait_for_line(r"monitor page at (http://\S+)", timeout_s=30).group(1)
    proc.wait_for_line(r"monitor subscribed", timeout_s=30)
    return proc, url


def _warm_up(bus: ZenohBus, keys: KeySpace, url: str) -> dict[str, int]:
    """Publish one message of each kind (boat "warm", contacts t=1) until the monitor has them: routes are up."""

    def got(kind: str) -> bool:
        return bool(_api(url)["received"][kind] > 0)

    publish_until(bus, keys.status("warm"), encode(status("warm")), lambda: got("status"), timeout_s=30)
    publish_until(bus, keys.command("warm"), encode(command("warm")), lambda: got("command"), timeout_s=30)
    publish_until(bus, keys.safety("warm"), encode(verdict("warm")), lambda: got("verdict"), timeout_s=30)
    publish_until(bus, keys.contacts(), encode(snapshot(t=1.0)), lambda: got("contacts"), timeout_s=30)
    received: dict[str, int] = _api(url)["received"]
    return received


def test_recorder_counts_and_replay(
    router: RouterProcess,
    zenoh_bus: Callable[[], ZenohBus],
    start_service: Callable[..., ServiceProcess],
    tmp_path: Path,
) -> None:
    keys = KeySpace("rec")
    bus = zenoh_bus()
    db = tmp_path / "voyage.sqlite"
    monitor, url = _start_monitor(start_service, router, keys, db)
    warm = _warm_up(bus, keys, url)

    # Exactly these, spread over about a second so the replay has timing to reproduce.
    sent = {"status": 0, "command": 0, "verdict": 0, "contacts": 0}
    for i in range(40):
        boat_id = ("b1", "b2")[i % 2]
        bus.publish(keys.status(boat_id), encode(status(boat_id, t=10.0 + i, lon=-4.95 + i * 1e-5)))
        sent["status"] += 1
        if i % 2 == 0:
            bus.publish(keys.command(boat_id), encode(command(boat_id, t=10.0 + i)))
            sent["command"] += 1
        if i % 10 == 0:
            bus.publish(keys.safety(boat_id), encode(verdict(boat_id, t=10.0 + i)))
            bus.publish(keys.contacts(), encode(snapshot(t=10.0 + i)))
            sent["verdict"] += 1
            sent["contacts"] += 1
        time.sleep(0.025)  # pacing the publisher (the recorded timing), not waiting for a result
    expected = {k: warm[k] + n for k, n in sent.items()}
    # At least: a warm-up message still in flight when `warm` was read may be counted too (publish_until repeats
    # it); the recorded rows below are counted exactly, for b1/b2 and t >= 10 only.
    wait_for(lambda: all(_api(url)["received"][k] >= n for k, n in expected.items()), 30, "every message received")
    assert monitor.stop(signal.SIGINT) == 0

    conn = open_readonly(db)
    run = latest_run(conn)
    for table, n in sent.items():
        if table == "contacts":
            rows = conn.execute("SELECT COUNT(*) FROM contacts WHERE run = ? AND t >= 10", (run,)).fetchone()[0]
        else:
            rows = conn.execute(
                f"SELECT COUNT(*) FROM {table} WHERE run = ? AND boat_id IN ('b1', 'b2')", (run,)
            ).fetchone()[0]
        assert rows == n, table
    assert conn.execute("SELECT stopped_s IS NOT NULL FROM runs WHERE run = ?", (run,)).fetchone() == (1,)
    recorded = [r[0].encode() for r in conn.execute("SELECT raw FROM status WHERE run = ? ORDER BY rx_s, id", (run,))]
    span_s = conn.execute("SELECT MAX(rx_s) - MIN(rx_s) FROM status WHERE run = ?", (run,)).fetchone()[0]
    conn.close()
    # b1/b2 counted exactly above; the warm-up status repeats one (boat, t): recorded once (the recorder dedupes).
    assert len(recorded) == sent["status"] + 1

    # Replay: a subscriber sees the same statuses, in the same order, paced (not all at once).
    got: list[bytes] = []
    stamps: list[float] = []
    lock = threading.Lock()

    def on_status(sample: Sample) -> None:
        with lock:
            got.append(sample.payload)
            stamps.append(time.monotonic())

    listener = zenoh_bus()
    listener.subscribe(keys.all_boats("status"), on_status)
    replay = start_service(
        "services.replay", "--db", str(db), "--speed", "4", "--connect", router.endpoint, "--prefix", keys.prefix
    )
    assert replay.wait_exit(60) == 0, replay.output()
    wait_for(lambda: len(got) >= len(recorded), 10, "the replayed statuses")
    with lock:
        assert got == recorded
        replay_span_s = stamps[-1] - stamps[0]
    # The original timing scaled by 1/4 (the last 40 statuses came over about a second): never faster.
    assert replay_span_s >= 0.8 * (span_s / 4), (replay_span_s, span_s)


def test_killed_monitor_keeps_all_but_the_last_second(
    router: RouterProcess,
    zenoh_bus: Callable[[], ZenohBus],
    start_service: Callable[..., ServiceProcess],
    tmp_path: Path,
) -> None:
    keys = KeySpace("kill")
    bus = zenoh_bus()
    db = tmp_path / "voyage.sqlite"
    monitor, url = _start_monitor(start_service, router, keys, db)
    _warm_up(bus, keys, url)
    published: list[tuple[float, float]] = []  # (wall time published, t)
    for i in range(30):
        t = 100.0 + i
        bus.publish(keys.status("b1"), encode(status("b1", t=t)))
        published.append((time.monotonic(), t))
        time.sleep(0.05)  # pacing the publisher over 1.5 s
    wait_for(lambda: _api(url)["received"]["status"] >= 31, 30, "the statuses received")
    killed_at = time.monotonic()
    monitor.kill()
    conn = open_readonly(db)
    kept = {r[0] for r in conn.execute("SELECT t FROM status WHERE boat_id = 'b1'")}
    conn.close()
    old_enough = [t for at, t in published if at < killed_at - 1.0]
    assert old_enough, "the publisher was too slow for this test to mean anything"
    missing = [t for t in old_enough if t not in kept]
    assert not missing, f"statuses received more than 1 s before the kill were lost: {missing}"
