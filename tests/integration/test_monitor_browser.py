"""The monitor's page in a real headless Chromium while boats move: a router, ``python -m services.monitor``,
and this test publishing BoatStatus (two boats sailing East), missions (answered as queryables, as boats do),
a safety verdict, AIS contact snapshots and a liveliness token.

Chromium is driven through the DevTools protocol over ``--remote-debugging-pipe`` (JSON messages separated by
NUL bytes on file descriptors 3 and 4): no websocket library, no new dependency. The test reads the page's
DOM and JavaScript state (``window.sailfleet``) twice and checks that the boats moved *on the page*, pushed by
SSE without a reload, and that missions, contacts, verdicts and services are shown; the canvas drawing must
change too. A second test puts a clustered fleet on the page (labels by AIS name, MMSI on hover, none
overlapping), then takes the push stream away: the monitor stopped (the page says what is wrong and what it
does), back (live again), and a stream the browser cannot open while /api/state answers (the page polls).

Chromium comes from Debian (``apt-get install -y chromium``, done by the CI entry point). Without it the test is
skipped with the reason, except when ``CI`` is set (then it fails: in CI it must run). With
``SAILFLEET_INSTALL_CHROMIUM=1`` the fixture installs it with apt-get first.
"""

from __future__ import annotations

import base64
import fcntl
import json
import os
import re
import select
import shutil
import signal
import subprocess
import tempfile
import threading
import time
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any, Final

import pytest

from common.keys import KeySpace
from common.messages import encode
from services.bus.base import Query
from services.bus.zenoh_bus import ZenohBus
from tests.integration.conftest import RouterProcess, ServiceProcess, wait_for
from tests.unit.test_monitor_health import health
from tests.unit.test_monitor_state import encounter, mission, snapshot, status, verdict

CHROMIUM_NAMES = ("chromium", "chromium-browser", "google-chrome")


def _find_chromium() -> str | None:
    for name in CHROMIUM_NAMES:
        path = shutil.which(name)
        if path:
            return path
    return None


@pytest.fixture(scope="module")
def chromium_path() -> str:
    path = _find_chromium()
    if path is None and os.environ.get("SAILFLEET_INSTALL_CHROMIUM") == "1":
        env = {**os.environ, "DEBIAN_FRONTEND": "noninteractive"}
        subprocess.run(["apt-get", "update", "-qq"], check=False, env=env, timeout=600)
        subprocess.run(["apt-get", "install", "-y", "-qq", "chromium"], check=False, env=env, timeout=900)
        path = _find_chromium()
    if path is None:
        reason = "chromium is not installed (apt-get install -y chromium, or set SAILFLEET_INSTALL_CHROMIUM=1)"
        if os.environ.get("CI"):
            pytest.fail(f"CI is set but {reason}")
        pytest.skip(reason)
    return path


class DevTools:
    """A headless Chromium driven over ``--remote-debugging-pipe`` (CDP JSON messages, NUL-terminated)."""

    def __init__(self, executable: str) -> None:
        self.profile = tempfile.TemporaryDirectory(prefix="sailfleet-chromium-")
        to_chrome_r, self._to_chrome_w = os.pipe()
        self._from_chrome_r, from_chrome_w = os.pipe()
        # Chromium reads commands on fd 3 and writes answers on fd 4. bash moves our pipe ends there (dash cannot
        # name fds >= 10); they
        # are first copied to fds >= 10 so that moving one onto 3 or 4 cannot overwrite the other.
        child_r = fcntl.fcntl(to_chrome_r, fcntl.F_DUPFD, 10)
        child_w = fcntl.fcntl(from_chrome_w, fcntl.F_DUPFD, 10)
        for fd in (to_chrome_r, from_chrome_w):
            os.close(fd)
        self.log_path = Path(self.profile.name) / "chromium.log"
        with self.log_path.open("wb") as log:
            self.proc = subprocess.Popen(
                [shutil.which("bash") or "/bin/bash", "-c",
                 f'exec "$0" "$@" 3<&{child_r} 4>&{child_w} {child_r}<&- {child_w}>&-', executable,
                 "--headless", "--no-sandbox", "--disable-gpu", "--disable-background-networking",
                 "--disable-component-update", "--disable-sync", "--no-first-run", "--no-default-browser-check",
                 "--disable-dev-shm-usage", "--remote-debugging-pipe", f"--user-data-dir={self.profile.name}",
                 "--window-size=1100,700", "about:blank"],
                pass_fds=(child_r, child_w), stdin=subprocess.DEVNULL, stdout=log, stderr=log,
            )  # fmt: skip
        os.close(child_r)
        os.close(child_w)
        self._next_id = 0
        self._buffer = b""
        self.session: str | None = None

    def call(self, method: str, params: dict[str, Any] | None = None, *, timeout_s: float = 30.0) -> Any:
        self._next_id += 1
        message: dict[str, Any] = {"id": self._next_id, "method": method, "params": params or {}}
        if self.session is not None and not method.startswith(("Target.", "Browser.")):
            message["sessionId"] = self.session
        os.write(self._to_chrome_w, json.dumps(message).encode() + b"\0")
        deadline = time.monotonic() + timeout_s
        while True:
            while b"\0" not in self._buffer:
                if time.monotonic() > deadline:
                    raise TimeoutError(f"no answer to {method} within {timeout_s} s")
                ready, _, _ = select.select([self._from_chrome_r], [], [], 0.5)
                if ready:
                    chunk = os.read(self._from_chrome_r, 1 << 20)
                    if not chunk:
                        raise RuntimeError(f"chromium exited ({self.proc.poll()}): {self.log_tail()}")
                    self._buffer += chunk
            raw, self._buffer = self._buffer.split(b"\0", 1)
            answer = json.loads(raw)
            if answer.get("id") == self._next_id:
                if "error" in answer:
                    raise RuntimeError(f"{method}: {answer['error']}")
                return answer.get("result", {})

    def log_tail(self) -> str:
        try:
            return " | ".join(self.log_path.read_text(errors="replace").splitlines()[-8:])
        except OSError:
            return ""

    def open(self, url: str) -> None:
        target = self.call("Target.createTarget", {"url": url})["targetId"]
        self.session = self.call("Target.attachToTarget", {"targetId": target, "flatten": True})["sessionId"]

    def open_with(self, url: str, script: str) -> None:
        """Open ``url`` in a new tab whose pages run ``script`` before their own."""
        self.open("about:blank")
        self.call("Page.enable")
        self.call("Page.addScriptToEvaluateOnNewDocument", {"source": script})
        self.call("Page.navigate", {"url": url})

    def evaluate(self, expression: str) -> Any:
        result = self.call("Runtime.evaluate", {"expression": expression, "returnByValue": True})
        if "exceptionDetails" in result:
            raise RuntimeError(f"page script failed: {result['exceptionDetails']}")
        return result["result"].get("value")

    def screenshot(self, path: Path) -> None:
        path.write_bytes(base64.b64decode(self.call("Page.captureScreenshot", {"format": "png"})["data"]))

    def close(self) -> None:
        try:
            if self.proc.poll() is None:
                self.call("Browser.close", timeout_s=5.0)
        except (RuntimeError, TimeoutError, OSError):
            pass
        try:
            self.proc.wait(10)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            self.proc.wait(5)
        os.close(self._to_chrome_w)
        os.close(self._from_chrome_r)
        self.profile.cleanup()


@pytest.fixture
def browser(chromium_path: str) -> Iterator[DevTools]:
    tools = DevTools(chromium_path)
    try:
        yield tools
    finally:
        tools.close()


# The page's view of the fleet, read from the DOM and from window.sailfleet.
PAGE_STATE = """!window.sailfleet ? JSON.stringify({ready: "0"}) : JSON.stringify({
  ready: document.body.dataset.ready,
  updates: window.sailfleet.updates,
  link: document.getElementById("link").textContent,
  boats: [...document.querySelectorAll("#boats tbody tr")].map(r => ({...r.dataset})),
  missions: Number(document.getElementById("missions-count").textContent),
  contacts: [...document.querySelectorAll("#contacts li")].map(li => Number(li.dataset.mmsi)),
  threats: [...document.querySelectorAll("#verdicts li")].map(li => [li.dataset.boat, li.dataset.threats]),
  services: [...document.querySelectorAll("#services li")].map(li => [li.dataset.key, li.dataset.alive]),
  health: [...document.querySelectorAll("#health li")].map(li => ({...li.dataset})),
  encounters: [...document.querySelectorAll("#encounters li")].map(li => ({...li.dataset, text: li.textContent})),
  tracks: Object.fromEntries([...window.sailfleet.tracks].map(([k, v]) => [k, v.points.length])),
  canvas: (u => u.length + ":" + u.slice(-64))(document.getElementById("map").toDataURL()),
})"""


class FleetPublisher:
    """Two boats sailing East at 10 Hz of simulated time, a verdict and contact snapshots, from a thread."""

    def __init__(self, bus: ZenohBus, keys: KeySpace) -> None:
        self.bus = bus
        self.keys = keys
        self.stop = threading.Event()
        self.t = 0.0
        self._thread = threading.Thread(target=self._run, daemon=True)

    def start(self) -> None:
        self._thread.start()

    def _run(self) -> None:
        while not self.stop.wait(0.1):
            self.t += 1.0
            for i, boat_id in enumerate(("b1", "b2")):
                lon = -4.95 + self.t * 2e-5
                s = status(boat_id, t=self.t, lat=48.25 + i * 0.002, lon=lon, heading_deg=90.0)
                self.bus.publish(self.keys.status(boat_id), encode(s))
            if int(self.t) % 5 == 0:
                self.bus.publish(
                    self.keys.safety("b1"), encode(verdict("b1", t=self.t, safe=False, threats=(228100101,)))
                )
                self.bus.publish(self.keys.contacts(), encode(snapshot(t=self.t, mmsis=(228100101, 228100102))))
                self.bus.publish(self.keys.traffic_health("shore1"), encode(health("shore1", cycles=int(self.t))))
                self.bus.publish(
                    self.keys.encounters("sim"), encode(encounter("sim", distance_m=42.0, t=self.t + 10.0))
                )

    def close(self) -> None:
        self.stop.set()
        self._thread.join(5)


def test_page_shows_the_fleet_moving(
    router: RouterProcess,
    zenoh_bus: Callable[[], ZenohBus],
    start_service: Callable[..., ServiceProcess],
    browser: DevTools,
    tmp_path: Path,
) -> None:
    keys = KeySpace("browser")
    bus = zenoh_bus()
    missions = {b: mission(b, f"m-{b}") for b in ("b1", "b2")}

    def answer(query: Query) -> None:  # as the boats do: the current mission of each boat asked for
        for boat_id, m in missions.items():
            query.reply(keys.mission(boat_id), encode(m))

    bus.declare_queryable(keys.all_boats("mission"), answer)
    bus.declare_token(keys.alive("boat", "b1"))
    monitor = start_service(
        "services.monitor", "--http", "127.0.0.1:0", "--db", str(tmp_path / "v.sqlite"),
        "--connect", router.endpoint, "--prefix", keys.prefix,
    )  # fmt: skip
    url = monitor.wait_for_line(r"monitor page at (http://\S+)", timeout_s=30).group(1)
    # Missions come from the queryables (at start, or by the late query for boats seen without one): the page
    # must show both either way.
    monitor.wait_for_line(r"monitor subscribed under browser/@v1", timeout_s=30)
    publisher = FleetPublisher(bus, keys)
    publisher.start()
    try:
        browser.open(url)

        def page() -> dict[str, Any]:
            data: dict[str, Any] = json.loads(browser.evaluate(PAGE_STATE))
            return data

        def full(p: dict[str, Any]) -> bool:
            return (
                p["ready"] == "1" and len(p["boats"]) == 2 and p["missions"] == 2 and len(p["contacts"]) == 2
                and p["updates"] >= 1 and p["link"] == "live" and bool(p["threats"]) and bool(p["health"])
                and bool(p["encounters"])
            )  # fmt: skip

        def shown() -> dict[str, Any] | None:
            p = page()
            return p if full(p) else None

        first = wait_for(shown, timeout_s=40, what="the page showing the fleet")
        assert first is not None
        browser.screenshot(tmp_path / "first.png")
        before = {b["boat"]: (float(b["t"]), float(b["lon"])) for b in first["boats"]}

        def moved() -> dict[str, Any] | None:
            p = page()
            now = {b["boat"]: (float(b["t"]), float(b["lon"])) for b in p["boats"]}
            ok = all(now[k][0] >= before[k][0] + 5 and now[k][1] > before[k][1] for k in before)
            return p if ok and p["updates"] >= first["updates"] + 3 else None

        second = wait_for(moved, timeout_s=40, what="the boats moving on the page (SSE pushes)")
        assert second is not None
        browser.screenshot(tmp_path / "second.png")
        assert {b["boat"]: b["stale"] for b in second["boats"]} == {"b1": "false", "b2": "false"}
    finally:
        publisher.close()
    # Silent boats turn stale on the page by themselves (no push comes when nothing changes).
    wait_for(lambda: all(b["stale"] == "true" for b in page()["boats"]), 30, "the silent boats shown stale")
    assert {b["boat"]: b["mission"] for b in second["boats"]} == {"b1": "m-b1", "b2": "m-b2"}
    assert {b["boat"]: b["mode"] for b in second["boats"]} == {"b1": "follow", "b2": "follow"}
    assert {b["boat"]: b["action"] for b in second["boats"]} == {"b1": "anchor", "b2": ""}
    assert second["threats"] == [["b1", "228100101"]]
    assert sorted(second["contacts"]) == [228100101, 228100102]
    assert len(second["health"]) == 1  # the traffic service's health panel
    panel: dict[str, str] = second["health"][0]
    assert (panel["service"], panel["boats"], panel["late"]) == ("shore1", "2", "false")
    assert int(panel["cycles"]) >= 5
    newest = second["encounters"][0]  # the encounter events, newest first
    assert (newest["source"], newest["rank"], newest["a"], newest["b"]) == ("sim", "near_miss", "b1", "228100101")
    assert newest["text"].startswith("near miss: b1 / SHIP 42 m at t ")
    assert len(second["encounters"]) > len(first["encounters"])
    assert [keys.alive("boat", "b1"), "true"] in second["services"]
    assert any(k.startswith(keys.alive("monitor", "monitor-")) for k, _ in second["services"])
    assert all(n >= 5 for n in second["tracks"].values()), second["tracks"]  # tracks grow on the page
    assert second["canvas"] != first["canvas"]  # the drawing changed as the boats moved
    assert monitor.stop(signal.SIGINT) == 0


# The map's labels as the page placed them (app.labels) and as the browser laid them out (the DOM boxes).
LABELS = """!window.sailfleet ? JSON.stringify({state: "", dom: [], panel: []}) : JSON.stringify({
  link: document.getElementById("link").textContent,
  state: document.getElementById("link").dataset.state,
  hidden: window.sailfleet.labelsHidden,
  updates: window.sailfleet.updates,
  polls: window.sailfleet.stream.polls,
  placed: window.sailfleet.labels || [],
  dom: [...document.querySelectorAll("#labels .label")].map(n => {
    const r = n.getBoundingClientRect();
    return {kind: n.dataset.kind, id: n.dataset.id, text: n.textContent, title: n.title,
            x: r.left, y: r.top, w: r.width, h: r.height};
  }),
  panel: [...document.querySelectorAll("#contacts li")].map(li => [Number(li.dataset.mmsi), li.dataset.name,
    li.title, li.textContent]),
})"""

LOST_RE: Final = r"^push stream lost at \d\d:\d\d:\d\d, retrying every 2 s; last state (\d+) s old"

# An EventSource that fails at once and for good, as the browser's does for an error answer (not a stream).
REFUSED_STREAM = """window.EventSource = class {
  static CLOSED = 2;
  constructor() {
    this.readyState = 0;
    setTimeout(() => { this.readyState = 2; if (this.onerror) this.onerror(new Event("error")); }, 50);
  }
  addEventListener() {}
  close() { this.readyState = 2; }
};"""

# A clustered fleet: four boats and eight contacts within about 15 m, so that labels placed naively overlap.
CLUSTER_BOATS = ("b1", "b2", "b3", "b4")
CLUSTER_NAMES = {228200001: "SEA STAR", 228200002: "ARMEN", 228200003: "PEN AR BED", 228200005: "KORRIGAN"}
CLUSTER_MMSIS = (228200001, 228200002, 228200003, 228200004, 228200005, 228200006, 228200007, 228200008)


def _overlap(a: dict[str, float], b: dict[str, float]) -> bool:
    return (
        a["x"] < b["x"] + b["w"] and b["x"] < a["x"] + a["w"] and a["y"] < b["y"] + b["h"] and b["y"] < a["y"] + a["h"]
    )


def test_labels_by_name_decluttered_and_stream_loss_explained(
    router: RouterProcess,
    zenoh_bus: Callable[[], ZenohBus],
    start_service: Callable[..., ServiceProcess],
    browser: DevTools,
    tmp_path: Path,
) -> None:
    keys = KeySpace("labels")
    lost_re = re.compile(LOST_RE)
    bus = zenoh_bus()
    stop = threading.Event()
    positions = {m: (48.25 + 0.00004 * (i % 3), -4.95 + 0.00005 * (i // 3)) for i, m in enumerate(CLUSTER_MMSIS)}

    def publish() -> None:
        t = 0.0
        while not stop.wait(0.2):
            t += 1.0
            for i, boat_id in enumerate(CLUSTER_BOATS):
                s = status(boat_id, t=t, lat=48.25002 + 0.00003 * i, lon=-4.94998 + 0.00002 * i, heading_deg=45.0)
                bus.publish(keys.status(boat_id), encode(s))
            snap = snapshot(t=t, mmsis=CLUSTER_MMSIS, names=CLUSTER_NAMES, positions=positions)
            bus.publish(keys.contacts(), encode(snap))

    monitor = start_service(
        "services.monitor", "--http", "127.0.0.1:0", "--connect", router.endpoint, "--prefix", keys.prefix
    )
    url = monitor.wait_for_line(r"monitor page at (http://\S+)", timeout_s=30).group(1)
    monitor.wait_for_line(r"monitor subscribed under labels/@v1", timeout_s=30)
    thread = threading.Thread(target=publish, daemon=True)
    thread.start()
    try:
        browser.open(url)

        def labels() -> dict[str, Any]:
            data: dict[str, Any] = json.loads(browser.evaluate(LABELS))
            return data

        def complete() -> dict[str, Any] | None:
            p = labels()
            boats = sorted(d["id"] for d in p["dom"] if d["kind"] == "boat")
            return p if p["state"] == "live" and boats == list(CLUSTER_BOATS) and len(p["panel"]) == 8 else None

        shown = wait_for(complete, timeout_s=40, what="the clustered fleet labelled on the page")
        assert shown is not None
        browser.screenshot(tmp_path / "labels.png")
        # No two labels overlap, as placed by the page and as laid out by the browser; the cluster hides some.
        for boxes in (shown["placed"], shown["dom"]):
            assert len(boxes) == len(shown["dom"])
            for i, a in enumerate(boxes):
                for b in boxes[i + 1 :]:
                    assert not _overlap(a, b), (a, b)
        assert shown["hidden"] >= 1, shown
        assert len(shown["dom"]) + shown["hidden"] == len(CLUSTER_BOATS) + len(CLUSTER_MMSIS), shown
        # Contacts by name when one came, by MMSI otherwise; the MMSI always on hover.
        contacts = [d for d in shown["dom"] if d["kind"] == "contact"]
        assert contacts, shown
        for d in contacts:
            mmsi = int(d["id"])
            assert d["text"] == CLUSTER_NAMES.get(mmsi, str(mmsi)), d
            assert d["title"].startswith(f"MMSI {mmsi}"), d
        assert any(int(d["id"]) in CLUSTER_NAMES for d in contacts), contacts
        for mmsi, name, title, text in shown["panel"]:
            assert (name, title) == (CLUSTER_NAMES.get(mmsi, ""), f"MMSI {mmsi}")
            assert text.startswith(f"{CLUSTER_NAMES[mmsi]} ({mmsi})" if mmsi in CLUSTER_NAMES else str(mmsi))

        # The monitor stops: the page says the push stream is lost, since when, that it retries, and how old its
        # state is; its polling of /api/state fails too, which it says.
        port = url.rsplit(":", 1)[1].strip("/")
        assert monitor.stop(signal.SIGINT) == 0

        def explained() -> dict[str, Any] | None:
            p = labels()
            m = lost_re.match(p["link"])
            return p if p["state"] == "lost" and m and int(m.group(1)) >= 3 and "unreachable" in p["link"] else None

        down = wait_for(explained, timeout_s=30, what="the page explaining the lost stream")
        assert down is not None
        assert down["link"].endswith("/api/state unreachable too: is the monitor running?"), down["link"]
        browser.screenshot(tmp_path / "lost.png")
        # A monitor back on the same address: the page is live again by itself.
        start_service("services.monitor", "--http", f"127.0.0.1:{port}", "--connect", router.endpoint,
                      "--prefix", keys.prefix)  # fmt: skip
        wait_for(lambda: labels()["state"] == "live", 30, "the page live again once the monitor is back")

        # A stream that cannot be opened (as behind a proxy that answers /api/events with an error: the browser
        # gives up on it) while /api/state answers: the page says so and keeps its state by polling.
        browser.open_with(url, REFUSED_STREAM)

        def polling() -> dict[str, Any] | None:
            p = labels()
            ok = p["state"] == "lost" and p["link"].endswith("; polling /api/state") and p["polls"] >= 2
            return p if ok and p["updates"] == 0 and len(p["panel"]) == 8 else None

        polled = wait_for(polling, timeout_s=30, what="the page polling /api/state without a stream")
        assert polled is not None
        assert lost_re.match(polled["link"]), polled["link"]
    finally:
        stop.set()
        thread.join(5)
