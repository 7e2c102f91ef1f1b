"""Black-box fuzzing of every service: real processes, a real Zenoh router on loopback, mutated real data.

A :class:`Campaign` starts a router and the four services (traffic, boat, simulator, monitor; each under a key
prefix of its own so that what one receives is known), replays the regression corpus (``tests/fuzz/corpus``)
first, then sends seeded mutants on every input each service has:

- traffic: UDP datagrams, lines on the TCP feed it connects to (the harness is the feed), ``ais/nmea/**``,
  ``boat/{id}/status`` (ids known and made up), ``boat/{id}/sensors``, ``boat/{id}/safety``, ``boat/*/mission``,
  liveliness tokens ``alive/boat/*`` and ``alive/traffic/*``, and replies to its mission queries;
- boat: ``boat/{id}/sensors``, ``mission``, ``safety``, and queries to its status and mission queryables;
- simulator: ``boat/{id}/command`` of its boats;
- monitor: ``boat/*/status|command|mission|safety``, ``traffic/contacts``, liveliness ``alive/**``, replies to
  its mission queries, and raw HTTP requests;
- files: mutated scenario TOML for ``sim --scenario`` and ``boat --scenario``, mutated Mission JSON for
  ``boat --mission`` (each a process of its own: exit 2 and an error line, never a traceback).

Oracle (docs/fuzzing.md): every service is alive after the campaign and still does its job (a liveness probe
per service), stops with exit 0 on SIGINT, and logs bad-input counters that are non-zero for the kinds sent.
A service that dies is a crash: its traceback's last frame is the signature; for a new signature the last
inputs are bisected (restarting the service) down to one reproducer, which is saved as a corpus file.
"""

from __future__ import annotations

import ast
import collections
import contextlib
import hashlib
import json
import random
import re
import signal
import socket
import subprocess
import sys
import tempfile
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Final

from common.errors import BusError, MessageError
from common.keys import KeySpace
from common.messages import (
    ActuatorCommand,
    BoatStatus,
    ContactSnapshot,
    Mission,
    SafetyVerdict,
    SensorFrame,
    WireModel,
    decode,
    encode,
)
from services.bus.base import TEXT, Handle, Query, Sample
from services.bus.zenoh_bus import ZenohBus, zenoh_config
from tests.fuzz import mutate as mu
from tests.fuzz import seeds
from tests.integration.conftest import RouterProcess, ServiceProcess, free_port

__all__ = ["CORPUS_DIR", "Campaign", "CampaignReport", "Crash", "Input", "load_corpus", "save_input"]

CORPUS_DIR: Final = Path(__file__).resolve().parent / "corpus"
ROOT: Final = seeds.ROOT
THREE_BOATS: Final = seeds.SCENARIOS / "three_boats.toml"
MODELS: Final[dict[str, type[WireModel]]] = {
    m.__name__: m for m in (SensorFrame, BoatStatus, Mission, SafetyVerdict, ActuatorCommand, ContactSnapshot)
}
_SUMMARY_RE: Final = re.compile(r"bad input: (.*)$")
_AIS_RE: Final = re.compile(r"AIS: (\{.*\})\s*$")
_RECENT = 4096  # inputs remembered per service for triage: more than a traffic period (1 s) of them
_NMEA_CHANNELS: Final = (".udp", ".tcp", ".ais")
#: The traffic service's time base: the probe boat's status times are UNIX seconds (a fleet at sea), so that
#: the tag blocks of the seed sentences (c: near this) are plausible and only mutated ones are far off.
TIME_BASE_S: Final = seeds.TAG_TIME_S
_T0: Final = time.monotonic()


#: How long the traffic probe waits for a verdict for a boat of its own after a campaign.
PROBE_S = 90.0


def fleet_time_s() -> float:
    """The probe boats' clock: TIME_BASE_S at the import of this module, then real time."""
    return TIME_BASE_S + (time.monotonic() - _T0)


def _poll(condition: Callable[[], object], timeout_s: float, interval_s: float = 0.02) -> bool:
    """Whether ``condition()`` became true within ``timeout_s`` (polled; no fixed wait)."""
    deadline = time.monotonic() + timeout_s
    while True:
        if condition():
            return True
        if time.monotonic() >= deadline:
            return False
        time.sleep(interval_s)


@dataclass(frozen=True)
class Input:
    """One input: the channel it goes to (``service.channel``), its key or path detail, and its bytes."""

    channel: str
    payload: bytes
    key: str = ""

    @property
    def target(self) -> str:
        return self.channel.split(".", 1)[0]


@dataclass
class ChannelStats:
    sent: int = 0
    invalid: int = 0  # rejected by the harness's own decode with the channel's model: the service must count it
    invalid_last: int = 0  # the same, since the service's last start (its stop summary counts only those)
    lines_last: int = 0  # NMEA channels: non-empty lines sent since the service's last start
    refused: int = 0  # the transport would not take it (a key Zenoh refuses, a socket error)
    disabled: bool = False


@dataclass
class Crash:
    target: str
    exit_code: int | None
    signature: str
    tail: str
    reproducer: Input | None = None
    saved: Path | None = None
    during: str = "campaign"
    #: "crash" (the process died) or "failed cycles" (alive, but every cycle fails: no verdicts for anyone)
    kind: str = "crash"


def crash_signature(output: str) -> str:
    """``ExceptionType at file:line`` of the last traceback in ``output`` (one-line logs join with ``|``)."""
    text = output.replace(" | ", "\n")
    tb = text.rfind("Traceback (most recent call last)")
    if tb < 0:
        return "exit without a traceback"
    lines = [ln.strip() for ln in text[tb:].splitlines()[1:] if ln.strip()]
    frames = [ln for ln in lines if ln.startswith("File ")]
    exc = next(
        (ln for ln in lines if not ln.startswith("File ") and re.match(r"^[A-Za-z_][\w.]*(Error|Exception)", ln)), ""
    )
    where = ""
    if frames:
        m = re.match(r'File "([^"]+)", line (\d+), in (\S+)', frames[-1])
        if m:
            where = f"{Path(m.group(1)).name}:{m.group(2)} ({m.group(3)})"
    return f"{exc.split(':')[0] or '?'} at {where or '?'}"


# ----------------------------------------------------------------------------------------------- corpus


def save_input(directory: Path, item: Input, note: str = "") -> Path:
    """Write ``item`` as a corpus file: ``# channel:``/``# key:``/``# note:`` header lines, ``--``, raw bytes."""
    directory.mkdir(parents=True, exist_ok=True)
    digest = hashlib.sha256(item.channel.encode() + item.key.encode() + item.payload).hexdigest()[:10]
    path = directory / f"{item.channel}-{digest}.in"
    head = f"# channel: {item.channel}\n# key: {item.key}\n# note: {note.replace(chr(10), ' ')}\n--\n"
    path.write_bytes(head.encode("utf-8", "backslashreplace") + item.payload)
    return path


def load_corpus(directory: Path = CORPUS_DIR) -> list[tuple[Path, Input]]:
    """Every corpus file of ``directory`` (sorted by name)."""
    out: list[tuple[Path, Input]] = []
    for path in sorted(directory.glob("*.in")):
        raw = path.read_bytes()
        head, sep, payload = raw.partition(b"\n--\n")
        if not sep:
            raise ValueError(f"{path}: no '--' line after the header")
        fields = {}
        for line in head.decode("utf-8").splitlines():
            name, _, value = line.lstrip("# ").partition(":")
            fields[name.strip()] = value.strip()
        out.append((path, Input(fields["channel"], payload, fields.get("key", ""))))
    return out


# ------------------------------------------------------------------------------------------------ targets


@dataclass
class Channel:
    """An input of a service: how to make a mutant, how to send it, what model the service decodes it with."""

    name: str
    weight: float
    make: Callable[[random.Random], Input]
    send: Callable[[Input], None]
    model: str | None = None  # the wire model the service decodes this input with
    stats: ChannelStats = field(default_factory=ChannelStats)


class Target:
    """One service process under fuzz (a subclass per service)."""

    name = "?"
    up_line = ""
    can_sicken = False  # whether sick() can ever be true (else nothing waits for it)

    def __init__(self, campaign: Campaign) -> None:
        self.c = campaign
        self.keys = KeySpace(f"fz-{self.name}")
        self.proc: ServiceProcess | None = None
        self.recent: collections.deque[Input] = collections.deque(maxlen=_RECENT)
        self.channels: list[Channel] = []
        self.restarts = 0
        self.campaign_restarts = 0  # restarts after a crash during the campaign (not corpus, not bisection)
        self.stop_s = float("nan")
        self.exit_code: int | None = None
        self.counters: dict[str, int] = {}
        self.ais: dict[str, Any] = {}
        self.probe_result = "not run"
        self.outputs: list[str] = []  # output of earlier (crashed) processes

    # -- process ------------------------------------------------------------------------------------
    def args(self) -> list[str]:
        raise NotImplementedError

    def start(self) -> None:
        for ch in self.channels:
            ch.stats.invalid_last = ch.stats.lines_last = 0
        self.proc = ServiceProcess(f"services.{self.name}", *self.args())
        self.c.processes.append(self.proc)
        self.proc.start()

    def wait_up(self) -> None:
        assert self.proc is not None
        self.proc.wait_for_line(self.up_line, timeout_s=60.0)
        self.prepare()

    def prepare(self) -> None:
        """After a (re)start: what the service needs before it processes inputs (e.g. a time base)."""

    def restart(self) -> None:
        assert self.proc is not None
        self.outputs.append(self.proc.output())
        self.proc.terminate_quietly()
        self.restarts += 1
        self.start()
        self.wait_up()

    @property
    def running(self) -> bool:
        return self.proc is not None and self.proc.running

    def probe(self) -> str:
        """'' if the service still does its job, else what it failed to do."""
        return ""

    def sick(self) -> str:
        """'' unless the (running) service's log says it stopped doing its job; else the cause's signature."""
        return ""

    def close(self) -> None:
        """Release what the target holds in the harness (sockets, threads)."""

    def send(self, item: Input) -> None:
        for ch in self.channels:
            if ch.name == item.channel:
                ch.send(item)
                return
        raise ValueError(f"no channel {item.channel!r} for {self.name}")

    # -- helpers for channels -------------------------------------------------------------------------
    def _json_channel(
        self, topic: str, model: str, weight: float, boat_ids: tuple[str, ...], key: str | None = None
    ) -> Channel:
        """Mutants of ``model`` messages on ``boat/{id}/{topic}`` (or on ``key``); one in ten goes on the key of
        another boat than its ``boat_id``, one in ten is sent unmutated."""
        name = f"{self.name}.{topic}"

        def make(rng: random.Random) -> Input:
            boat = rng.choice(boat_ids)
            seed = rng.choice(seeds.message_seeds(boat)[model])
            payload = mu.mutate_json(rng, seed) if rng.random() < 0.9 else json.dumps(seed).encode()
            where = boat if rng.random() < 0.9 else rng.choice(boat_ids)
            return Input(name, payload, key or self.keys.boat(topic, where))  # type: ignore[arg-type]

        return Channel(name, weight, make, self.c.publish, model)


class TrafficTarget(Target):
    name = "traffic"
    up_line = r"traffic service .* up"
    can_sicken = True
    boats = ("probe", "fz1", "fz2")

    def __init__(self, campaign: Campaign) -> None:
        super().__init__(campaign)
        self.udp_port = 0
        self.tcp = _FeedServer()
        self.verdicts: dict[str, float] = {}
        self._lock = threading.Lock()
        self.t0 = time.monotonic()
        c = campaign
        self.channels = [
            Channel("traffic.udp", 3.0, self._nmea("traffic.udp", lines=5), self._send_udp),
            Channel("traffic.tcp", 2.0, self._nmea("traffic.tcp", lines=3), self._send_tcp),
            Channel("traffic.ais", 2.0, self._nmea("traffic.ais", lines=8), c.publish_text),
            self._json_channel("status", "BoatStatus", 2.0, self.boats),
            Channel("traffic.status-key", 0.5, self._status_on_random_key, c.publish, None),
            self._json_channel("sensors", "SensorFrame", 1.0, self.boats),
            self._json_channel("safety", "SafetyVerdict", 1.0, self.boats),
            self._json_channel("mission", "Mission", 1.0, self.boats),
            Channel("traffic.alive", 0.05, self._token, c.token),
            Channel("traffic.mission-reply", 0.0, self._token, c.publish, "Mission"),  # sent by a queryable
        ]

    def args(self) -> list[str]:
        return [
            "--connect", self.c.router.endpoint, "--prefix", self.keys.prefix, "--udp-port", "0",
            "--tcp", f"127.0.0.1:{self.tcp.port}", "--period-s", "1", "--warmup-s", "0", "--id", "fz",
        ]  # fmt: skip

    def _nmea(self, name: str, lines: int) -> Callable[[random.Random], Input]:
        corpus = seeds.nmea_seeds()

        def make(rng: random.Random) -> Input:
            if rng.random() < 0.03:
                return Input(name, mu.random_bytes(rng, 2000 if name != "traffic.tcp" else 300))
            n = rng.randint(1, lines)
            out = []
            for _ in range(n):
                line = rng.choice(corpus)
                out.append(mu.mutate_nmea(rng, line) if rng.random() < 0.85 else line)
            payload = b"\r\n".join(out) + rng.choice((b"\r\n", b"\n", b""))
            if name == "traffic.tcp" and not payload.endswith(b"\n"):
                payload += b"\n"  # the feed is line-based: keep the line boundaries ours
            return Input(name, payload, self.keys.ais_nmea(rng.choice(("rx1", "rx2", "sim"))))

        return make

    def _status_on_random_key(self, rng: random.Random) -> Input:
        boat = mu.random_key_chunk(rng)
        seed = seeds.message_seeds(rng.choice(self.boats))["BoatStatus"][0]
        return Input("traffic.status-key", json.dumps(seed).encode(), f"{self.keys.root}/boat/{boat}/status")

    def _token(self, rng: random.Random) -> Input:
        role = rng.choice(("boat", "boat", "traffic"))
        return Input("traffic.alive", b"", f"{self.keys.root}/alive/{role}/{mu.random_key_chunk(rng)}")

    def _send_udp(self, item: Input) -> None:
        self.c.udp.sendto(item.payload[:65_000], ("127.0.0.1", self.udp_port))

    def start(self) -> None:
        self.tcp.reset()
        super().start()

    def _send_tcp(self, item: Input) -> None:
        self.tcp.send(item.payload)

    def wait_up(self) -> None:
        assert self.proc is not None
        m = self.proc.wait_for_line(r"traffic service .* up.*UDP 127\.0\.0\.1:(\d+)", timeout_s=60.0)
        self.udp_port = int(m.group(1))
        self.prepare()

    def on_verdict(self, sample: Sample) -> None:
        with contextlib.suppress(MessageError):
            v = decode(SafetyVerdict, sample.payload)
            with self._lock:
                self.verdicts[v.boat_id] = v.t

    def probe_status(self, boat_id: str = "probe") -> bytes:
        return encode(seeds.boat_status(boat_id, fleet_time_s()))

    def prepare(self) -> None:
        # The time base starts with a BoatStatus: AIS heard before it is dropped (and counted).
        with self._lock:
            self.verdicts.pop("probe", None)
        ok = _poll(lambda: self._publish_probe("probe") or "probe" in self.verdicts, 30.0, 0.2)
        if not ok and self.running:
            raise RuntimeError("traffic: no verdict for the probe boat after its start")
        self.tcp.wait_connected(10.0)

    def _publish_probe(self, boat_id: str) -> bool:
        with contextlib.suppress(BusError):
            self.c.bus.publish(self.keys.status(boat_id), self.probe_status(boat_id))
        return False

    def sick(self) -> str:
        out = self.proc.output() if self.proc is not None else ""
        return crash_signature(out) if "failed cycle #" in out else ""

    def keep_time_base(self) -> None:
        self._publish_probe("probe")

    def probe(self) -> str:
        # A boat of its own on the probe's clock: the engine refuses a status far ahead of the newest one it used.
        # The bound allows for a loaded machine: the campaign leaves hundreds of made-up boats in the fleet (each
        # boxed and proven until its status is stale) and may have moved the time base, which the probe's clock
        # then restarts (docs/traffic.md §2); the poll ends as soon as the verdict comes.
        ok = _poll(lambda: self._publish_probe("final") or "final" in self.verdicts, PROBE_S, 0.2)
        if not ok:
            return f"no SafetyVerdict for a valid boat within {PROBE_S:g} s"
        tokens = self.c.bus.alive_tokens(self.keys.alive("traffic", "fz"), timeout_s=2.0)
        return "" if tokens else "liveliness token alive/traffic/fz gone"

    def close(self) -> None:
        self.tcp.close()


class BoatTarget(Target):
    name = "boat"
    up_line = r"boat service up"
    boats = ("reach",)

    def __init__(self, campaign: Campaign) -> None:
        super().__init__(campaign)
        self.commands: list[float] = []
        self._lock = threading.Lock()
        c = campaign
        self.channels = [
            self._json_channel("sensors", "SensorFrame", 4.0, self.boats),
            self._json_channel("mission", "Mission", 1.0, self.boats),
            self._json_channel("safety", "SafetyVerdict", 1.0, self.boats),
            Channel("boat.query", 0.02, self._query, c.query),
        ]

    def args(self) -> list[str]:
        return ["--connect", self.c.router.endpoint, "--prefix", self.keys.prefix, "--id", "reach",
                "--scenario", str(THREE_BOATS), "--progress-s", "0"]  # fmt: skip

    def _query(self, rng: random.Random) -> Input:
        topic = rng.choice(("status", "mission"))
        params = rng.choice(("", "?", "?a=b", "?" + "x" * 2000, "?;;;", "?_time=[..]", "?é=\u202e"))
        payload = mu.random_bytes(rng, 200) if rng.random() < 0.5 else b""
        return Input("boat.query", payload, self.keys.boat(topic, "reach") + params)  # type: ignore[arg-type]

    def on_command(self, sample: Sample) -> None:
        with contextlib.suppress(MessageError):
            cmd = decode(ActuatorCommand, sample.payload)
            with self._lock:
                self.commands.append(cmd.t)

    def probe(self) -> str:
        t = 2e10 + time.monotonic()  # beyond any frame time the fuzz sent but the schema's limit
        frame = encode(seeds.sensor_frame("reach", t))

        def answered() -> bool:
            self.c.bus.publish(self.keys.sensors("reach"), frame)
            with self._lock:
                return t in self.commands

        return "" if _poll(answered, 20.0, 0.2) else "no ActuatorCommand for a valid SensorFrame within 20 s"


class SimTarget(Target):
    name = "sim"
    up_line = r"simulating 'three_boats'"
    boats = ("reach", "run", "beat")

    def __init__(self, campaign: Campaign) -> None:
        super().__init__(campaign)
        self.frames = 0
        self.channels = [self._json_channel("command", "ActuatorCommand", 2.0, self.boats)]

    def args(self) -> list[str]:
        return ["--connect", self.c.router.endpoint, "--prefix", self.keys.prefix, "--scenario", str(THREE_BOATS),
                "--duration", "1e7", "--progress-s", "3600"]  # fmt: skip

    def on_frame(self, sample: Sample) -> None:
        self.frames += 1

    def probe(self) -> str:
        seen = self.frames
        return "" if _poll(lambda: self.frames > seen + 5, 10.0) else "no new SensorFrame within 10 s"


class MonitorTarget(Target):
    name = "monitor"
    up_line = r"monitor subscribed under"
    boats = ("b1", "b2")

    def __init__(self, campaign: Campaign) -> None:
        super().__init__(campaign)
        self.http_port = 0
        self.http_status: collections.Counter[str] = collections.Counter()
        k, c = self.keys, campaign
        self.channels = [
            self._json_channel("status", "BoatStatus", 1.0, self.boats),
            self._json_channel("command", "ActuatorCommand", 1.0, self.boats),
            self._json_channel("mission", "Mission", 1.0, self.boats),
            self._json_channel("safety", "SafetyVerdict", 1.0, self.boats),
            self._json_channel("contacts", "ContactSnapshot", 1.0, self.boats, k.contacts()),
            Channel("monitor.alive", 0.05, self._token, c.token),
            Channel("monitor.http", 0.1, self._http, self._send_http),
            Channel("monitor.mission-reply", 0.0, self._token, c.publish, "Mission"),  # sent by a queryable
        ]

    def args(self) -> list[str]:
        return ["--connect", self.c.router.endpoint, "--prefix", self.keys.prefix, "--http", "127.0.0.1:0"]

    def wait_up(self) -> None:
        assert self.proc is not None
        m = self.proc.wait_for_line(r"monitor page at http://127\.0\.0\.1:(\d+)", timeout_s=60.0)
        self.http_port = int(m.group(1))
        self.proc.wait_for_line(self.up_line, timeout_s=60.0)

    def _token(self, rng: random.Random) -> Input:
        role = rng.choice(("boat", "traffic", "sim", "monitor", mu.random_key_chunk(rng)))
        return Input("monitor.alive", b"", f"{self.keys.root}/alive/{role}/{mu.random_key_chunk(rng)}")

    def _http(self, rng: random.Random) -> Input:
        paths = ["/", "/api/state", "/api/boats", "/api/boats/b1", "/api/boats/b1/track", "/api/contacts",
                 "/api/services", "/api/config", "/healthz", "/static/app.js", "/static/../service.py",
                 "/static/%2e%2e/web.py", "/api/boats/" + "x" * 70, "/api/boats/%ff", "/%00", "//",
                 "/api/events"]  # fmt: skip
        r = rng.random()
        if r < 0.2:
            return Input("monitor.http", mu.random_bytes(rng, 3000))
        method = rng.choice(("GET", "GET", "HEAD", "POST", "PUT", "DELETE", "OPTIONS", "BREW", "G\xe9T", ""))
        path = rng.choice(paths)
        if rng.random() < 0.3:
            path = mu.mutate_bytes(rng, path.encode()).decode("latin-1")
        version = rng.choice(("HTTP/1.1", "HTTP/1.0", "HTTP/2", "HTTP/9.9", "", "HTTP/1.1 extra"))
        headers = ["Host: 127.0.0.1", "Connection: close"]
        body = b""
        if rng.random() < 0.3:
            body = mu.random_bytes(rng, 500)
            headers.append(f"Content-Length: {rng.choice((len(body), 0, -1, 10**20, 'abc'))}")
        if rng.random() < 0.1:
            headers.append("X-Long: " + "a" * rng.choice((100, 70_000)))
        if rng.random() < 0.1:
            headers = headers * 200
        req = f"{method} {path} {version}\r\n" + "".join(h + "\r\n" for h in headers) + "\r\n"
        return Input("monitor.http", req.encode("latin-1", "replace") + body)

    def _send_http(self, item: Input) -> None:
        status = "no answer"
        try:
            with socket.create_connection(("127.0.0.1", self.http_port), timeout=2.0) as s:
                s.sendall(item.payload)
                with contextlib.suppress(OSError):
                    s.shutdown(socket.SHUT_WR)
                head = s.recv(64)
                m = re.match(rb"HTTP/1\.[01] (\d\d\d)", head)
                status = m.group(1).decode() if m else ("closed" if not head else "not HTTP")
        except OSError as exc:
            status = f"socket error ({type(exc).__name__})"
        self.http_status[status] += 1
        if status == "500":  # the server's answer to a request that failed inside it (501: unknown method)
            self.c.findings.append(f"monitor answered 500 to {item.payload[:120]!r}")

    def probe(self) -> str:
        for path in ("/", "/api/state"):
            try:
                with socket.create_connection(("127.0.0.1", self.http_port), timeout=5.0) as s:
                    s.sendall(f"GET {path} HTTP/1.1\r\nHost: x\r\nConnection: close\r\n\r\n".encode())
                    head = s.recv(64)
            except OSError as exc:
                return f"GET {path}: {exc}"
            if not head.startswith((b"HTTP/1.0 200", b"HTTP/1.1 200")):
                return f"GET {path}: {head[:40]!r}"
        return ""


class _FeedServer:
    """The TCP AIS feed the traffic service connects to (``--tcp``): the harness writes lines to it."""

    def __init__(self) -> None:
        self._srv = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
        self._srv.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        self._srv.bind(("127.0.0.1", 0))
        self._srv.listen(4)
        self._srv.settimeout(0.2)
        self.port: int = self._srv.getsockname()[1]
        self._conn: socket.socket | None = None
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._accept, daemon=True, name="fuzz-feed")
        self._thread.start()
        self.errors = 0

    def _accept(self) -> None:
        while not self._stop.is_set():
            try:
                conn, _ = self._srv.accept()
            except TimeoutError:
                continue
            except OSError:
                return
            old, self._conn = self._conn, conn
            if old is not None:
                old.close()

    def reset(self) -> None:
        """Forget the current connection (its service is being restarted): wait_connected waits for the next."""
        conn, self._conn = self._conn, None
        if conn is not None:
            conn.close()

    def wait_connected(self, timeout_s: float) -> bool:
        return _poll(lambda: self._conn is not None, timeout_s)

    def send(self, data: bytes) -> None:
        conn = self._conn
        if conn is None:
            self.errors += 1
            return
        try:
            conn.sendall(data)
        except OSError:  # the service went away (a crash, a restart): it connects again
            self.errors += 1
            if self._conn is conn:
                self._conn = None
            conn.close()

    def close(self) -> None:
        self._stop.set()
        self._thread.join(2.0)
        if self._conn is not None:
            self._conn.close()
        self._srv.close()


# ------------------------------------------------------------------------------------------------ files


@dataclass
class FileStats:
    runs: int = 0
    exit2: int = 0
    accepted: int = 0  # valid after mutation: the service went on to connect (exit 0 or 1 here, no router)
    bad: list[str] = field(default_factory=list)  # tracebacks, other exit codes, silent exit 2
    messages: list[str] = field(default_factory=list)  # a sample of the error lines


class FileFuzzer:
    """Mutated scenario and mission files, each given to a fresh ``sim`` or ``boat`` process."""

    def __init__(self, workdir: Path, rng: random.Random) -> None:
        self.dir = workdir
        self.rng = rng
        self.stats: dict[str, FileStats] = collections.defaultdict(FileStats)
        self._dead_port = free_port()  # nothing listens there: a valid file ends in "no router answered"

    def one(self) -> None:
        rng = self.rng
        kind = rng.choice(("sim.scenario", "boat.scenario", "boat.mission"))
        if kind == "boat.mission":
            seed = seeds.message_seeds("reach")["Mission"][rng.randrange(2)]
            data = mu.mutate_json(rng, seed)
            path = self.dir / "mission.json"
        else:
            name, text = rng.choice(seeds.scenario_seeds())
            data = mu.mutate_toml(rng, text)
            path = self.dir / f"scenario-{name}"
        path.write_bytes(data)
        self.check(kind, path, data)

    def check(self, kind: str, path: Path, data: bytes) -> None:
        common = ["--connect", f"tcp/127.0.0.1:{self._dead_port}", "--connect-wait-s", "0.3"]
        if kind == "sim.scenario":
            cmd = ["services.sim", "--scenario", str(path), *common]
        elif kind == "boat.scenario":
            cmd = ["services.boat", "--all-boats", "--scenario", str(path), *common]
        else:
            cmd = ["services.boat", "--id", "reach", "--mission", str(path), *common]
        try:
            done = subprocess.run(
                [sys.executable, "-m", *cmd], capture_output=True, text=True, timeout=60, cwd=ROOT, check=False
            )
        except subprocess.TimeoutExpired:
            self.stats[kind].bad.append(f"{kind}: no exit within 60 s for {data[:200]!r}")
            return
        st = self.stats[kind]
        st.runs += 1
        out = done.stdout + done.stderr
        errors = [ln for ln in out.splitlines() if " ERROR " in ln]
        if "Traceback" in out or done.returncode not in (0, 1, 2):
            st.bad.append(f"{kind}: exit {done.returncode}, {crash_signature(out)}; input {data[:300]!r}")
        elif done.returncode == 2:
            st.exit2 += 1
            if not errors:
                st.bad.append(f"{kind}: exit 2 without an error line; input {data[:300]!r}")
            elif path.name not in errors[-1]:
                st.bad.append(f"{kind}: the error does not name the file: {errors[-1][-200:]}")
            elif len(st.messages) < 8:
                st.messages.append(errors[-1].split(": ", 1)[-1][:200])
        else:
            st.accepted += 1


# ------------------------------------------------------------------------------------------------ campaign


@dataclass
class CampaignReport:
    seed: int
    inputs: int
    duration_s: float
    by_channel: dict[str, ChannelStats]
    crashes: list[Crash]
    targets: dict[str, Target]
    files: dict[str, FileStats]
    corpus_replayed: int
    findings: list[str]

    @property
    def failures(self) -> list[str]:
        """What violates the oracle (empty: the campaign passed)."""
        out = [
            f"{c.target} crashed ({c.during}): {c.signature}"
            if c.kind == "crash"
            else f"{c.target}: cycles fail after an input ({c.during}): {c.signature}"
            for c in self.crashes
        ]
        for t in self.targets.values():
            if t.probe_result:
                out.append(f"{t.name}: liveness probe failed: {t.probe_result}")
            if t.exit_code != 0:
                out.append(f"{t.name}: exit {t.exit_code} on SIGINT (after {t.stop_s:.1f} s)")
        for kind, st in self.files.items():
            out += [f"files {kind}: {b}" for b in st.bad[:5]]
        out += self.missing_counters()
        out += self.findings
        return out

    def missing_counters(self) -> list[str]:
        """Bad-input kinds sent (invalid by the schema) that the service's stop summary does not count."""
        out = []
        for name, st in self.by_channel.items():
            target = self.targets[name.split(".")[0]]
            kind = _COUNTER_OF.get(name)
            if kind is None or st.invalid_last == 0 or st.disabled or target.exit_code != 0:
                continue
            if not any(k.startswith(kind) for k in target.counters):
                out.append(f"{target.name}: {st.invalid_last} invalid inputs on {name}, no {kind!r} in its summary")
        return out

    def table(self) -> str:
        rows = [
            "invalid: by the harness's own decode (in parentheses: since the service's last start, which is what its "
            "stop summary counts)",
            f"{'channel':<22} {'sent':>9} {'invalid':>18} {'counted by service':>40}",
        ]
        for name, st in sorted(self.by_channel.items()):
            target = self.targets[name.split(".")[0]]
            kind = _COUNTER_OF.get(name)
            counted = ""
            if kind is not None:
                n = sum(v for k, v in target.counters.items() if k.startswith(kind))
                counted = f"{kind}={n}"
            elif name.endswith(_NMEA_CHANNELS):
                sent_lines = sum(c.stats.lines_last for c in target.channels if c.name.endswith(_NMEA_CHANNELS))
                counted = f"AIS lines {target.ais.get('lines', '?')} of {sent_lines} (3 inputs)"
            flag = " (disabled after crashes)" if st.disabled else ""
            invalid = f"{st.invalid} ({st.invalid_last})" if st.invalid != st.invalid_last else str(st.invalid)
            rows.append(f"{name:<22} {st.sent:>9} {invalid:>18} {counted:>40}{flag}")
        rows.append("")
        for t in self.targets.values():
            rows.append(
                f"{t.name:<8} restarts {t.restarts}, probe {'ok' if not t.probe_result else t.probe_result}, "
                f"SIGINT -> exit {t.exit_code} in {t.stop_s:.1f} s; counters {t.counters}"
            )
            if t.ais:
                rows.append(f"         AIS decoder: lines {t.ais.get('lines')}, failures {t.ais.get('failures')}")
            if isinstance(t, MonitorTarget):
                rows.append(f"         HTTP answers: {dict(t.http_status)}")
        for kind, fst in sorted(self.files.items()):
            rows.append(
                f"files {kind:<14} runs {fst.runs}, exit 2 {fst.exit2}, still valid {fst.accepted}, bad {len(fst.bad)}"
            )
            rows += [f"         e.g. {m}" for m in fst.messages[:3]]
        rows.append(f"crashes: {len(self.crashes)}")
        for c in self.crashes:
            saved = f" -> {c.saved}" if c.saved else ""
            rep = f"; reproducer {c.reproducer.channel} {c.reproducer.payload[:100]!r}" if c.reproducer else ""
            what = f"exit {c.exit_code}" if c.kind == "crash" else "alive, every cycle fails"
            rows.append(f"  {c.target} ({c.during}): {c.signature}, {what}{rep}{saved}")
        rows.append(
            f"total {self.inputs} inputs in {self.duration_s:.1f} s "
            f"({self.inputs / max(self.duration_s, 1e-9):.0f}/s), "
            f"seed {self.seed}, corpus replayed {self.corpus_replayed}"
        )
        return "\n".join(rows)


# Which counter kind of the service's stop summary an invalid input of a channel must show up in.
_COUNTER_OF: Final = {
    "traffic.status": "bad BoatStatus",
    "traffic.mission": "bad Mission",
    "traffic.safety": "bad SafetyVerdict",
    "boat.sensors": "bad SensorFrame",
    "boat.mission": "bad Mission",
    "boat.safety": "bad SafetyVerdict",
    "sim.command": "bad ActuatorCommand",
    "monitor.status": "bad BoatStatus",
    "monitor.command": "bad ActuatorCommand",
    "monitor.mission": "bad Mission",
    "monitor.safety": "bad SafetyVerdict",
    "monitor.contacts": "bad ContactSnapshot",
}


class Campaign:
    """One fuzz campaign (module docstring). ``inputs``/``max_s``: whichever ends first.

    ``rate``: inputs per second over the bus and socket channels (the services must keep up: a flood that
    fills the queues measures the drop policy, not the parsers). ``files``: how many mutated files.
    ``triage``: bisect a new crash down to one input (restarts the service a few times).
    ``exclude``: a predicate on inputs not to send (e.g. known crashers, to measure the rest before a fix).
    """

    def __init__(
        self,
        *,
        seed: int = 13,
        inputs: int = 20_000,
        max_s: float = 30.0,
        rate: float = 3000.0,
        files: int = 10,
        progress_every: int = 10_000,
        triage: bool = True,
        max_restarts: int = 3,
        save_dir: Path | None = None,
        corpus_dir: Path = CORPUS_DIR,
        exclude: Callable[[Input], bool] | None = None,
        only: frozenset[str] | None = None,
        log_dir: Path | None = None,
        log: Callable[[str], None] = print,
    ) -> None:
        self.seed = seed
        self.inputs = inputs
        self.max_s = max_s
        self.rate = rate
        self.files_n = files
        self.progress_every = progress_every
        self.triage_on = triage
        self.max_restarts = max_restarts
        self.save_dir = save_dir
        self.corpus_dir = corpus_dir
        self.exclude = exclude
        self.only = only
        self.log_dir = log_dir
        self.log = log
        self.processes: list[ServiceProcess] = []
        self.crashes: list[Crash] = []
        self.findings: list[str] = []
        self._tokens: collections.deque[Handle] = collections.deque()
        self._signatures: set[str] = set()
        #: Set it (e.g. from a SIGINT handler) to end the campaign early: the probes, stops and report still run.
        self.stop = threading.Event()

    # -- transports (used by the channels) ----------------------------------------------------------------
    def publish(self, item: Input) -> None:
        self.bus.publish(item.key, item.payload)

    def publish_text(self, item: Input) -> None:
        self.bus.publish(item.key, item.payload, encoding=TEXT)

    def token(self, item: Input) -> None:
        self._tokens.append(self.bus.declare_token(item.key))
        while len(self._tokens) > 20:
            self._tokens.popleft().close()

    def query(self, item: Input) -> None:
        self.bus.get(item.key, timeout_s=0.5, payload=item.payload or None)

    def _on_mission_query(self, prefix: str) -> Callable[[Query], None]:
        # A queryable of our own on boat/*/mission: the traffic service and the monitor ask it for missions,
        # and get mutants back (one more input of theirs).
        target_name = prefix.removeprefix("fz-")
        rng = random.Random(self.seed + 7)
        stats = self.queries[target_name]
        seeds_ok = {*TrafficTarget.boats, *MonitorTarget.boats}

        def handler(query: Query) -> None:
            boat = query.key_expr.split("/")[-2]
            boat = boat if boat in seeds_ok else "fz1"
            payload = mu.mutate_json(rng, rng.choice(seeds.message_seeds(boat)["Mission"]))
            key = f"{prefix}/@v1/boat/{boat}/mission"
            with contextlib.suppress(Exception):
                query.reply(key, payload)
                stats.sent += 1
                # Replayed (bisection, corpus) as a put on the same key, which the service also reads.
                self.targets[target_name].recent.append(Input(f"{target_name}.mission-reply", payload, key))

        return handler

    # -- the run -------------------------------------------------------------------------------------------
    def run(self) -> CampaignReport:
        started = time.monotonic()
        self.router = RouterProcess(free_port())
        self.processes.append(self.router)
        self.udp = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.targets: dict[str, Target] = {}
        self.queries = {"traffic": ChannelStats(), "monitor": ChannelStats()}
        stop_files = threading.Event()
        file_thread: threading.Thread | None = None
        self.files: FileFuzzer | None = None
        tmp = tempfile.TemporaryDirectory(prefix="sailfleet-fuzz-")
        sent_total = 0
        corpus_n = 0
        try:
            self.router.start()
            self.bus = ZenohBus.open(zenoh_config(connect=[self.router.endpoint]), wait_s=20.0, congestion="block")
            kinds: tuple[type[Target], ...] = (TrafficTarget, BoatTarget, SimTarget, MonitorTarget)
            for cls in kinds:
                new = cls(self)
                self.targets[new.name] = new
            self._listen()
            for t in self.targets.values():
                t.start()
            for t in self.targets.values():
                t.wait_up()
            self.log(f"fuzz: router and 4 services up after {time.monotonic() - started:.1f} s")
            self.files = FileFuzzer(Path(tmp.name), random.Random(self.seed + 1))
            if self.files_n:
                file_thread = threading.Thread(target=self._run_files, args=(stop_files,), daemon=True)
                file_thread.start()
            corpus_n = self._replay_corpus()
            sent_total = self._fuzz(started)
            stop_files.set()
            if file_thread is not None:
                file_thread.join(120.0)
            self._finish()
        finally:
            stop_files.set()
            for t in self.targets.values():
                t.close()
            with contextlib.suppress(Exception):
                while self._tokens:
                    self._tokens.popleft().close()
            with contextlib.suppress(Exception):
                self.bus.close()
            for p in reversed(self.processes):
                p.terminate_quietly()
            self.udp.close()
            tmp.cleanup()
        by_channel = {ch.name: ch.stats for t in self.targets.values() for ch in t.channels}
        for name, st in self.queries.items():
            st.sent += by_channel[f"{name}.mission-reply"].sent  # replayed from the corpus or in a bisection
            by_channel[f"{name}.mission-reply"] = st
        return CampaignReport(
            seed=self.seed,
            inputs=sent_total + corpus_n + sum(s.sent for s in self.queries.values()) + self._file_runs(),
            duration_s=time.monotonic() - started,
            by_channel=by_channel,
            crashes=self.crashes,
            targets=self.targets,
            files=dict(self.files.stats) if self.files else {},
            corpus_replayed=corpus_n,
            findings=self.findings,
        )

    def _file_runs(self) -> int:
        return sum(s.runs for s in self.files.stats.values()) if self.files else 0

    def _listen(self) -> None:
        tr = self.targets["traffic"]
        bo = self.targets["boat"]
        si = self.targets["sim"]
        assert isinstance(tr, TrafficTarget)
        assert isinstance(bo, BoatTarget)
        assert isinstance(si, SimTarget)
        self.bus.subscribe(tr.keys.all_boats("safety"), tr.on_verdict)
        self.bus.subscribe(bo.keys.command("reach"), bo.on_command)
        self.bus.subscribe(si.keys.sensors("reach"), si.on_frame)
        for prefix in ("fz-traffic", "fz-monitor"):
            self.bus.declare_queryable(f"{prefix}/@v1/boat/*/mission", self._on_mission_query(prefix))

    def _run_files(self, stop: threading.Event) -> None:
        assert self.files is not None
        while not stop.is_set() and not self.stop.is_set() and self._file_runs() < self.files_n:
            self.files.one()

    def _replay_corpus(self) -> int:
        """Send every corpus input, one service at a time; attribute a death to the input that caused it."""
        entries = load_corpus(self.corpus_dir)
        if not entries:
            return 0
        self.log(f"fuzz: replaying {len(entries)} corpus inputs")
        by_target: dict[str, list[tuple[Path, Input]]] = collections.defaultdict(list)
        for path, item in entries:
            by_target[item.target].append((path, item))
        for name, items in by_target.items():
            target = self.targets[name]
            for _path, item in items:
                self._send(target, item)
            if self._dies(target) or self._sickens(target):
                # One at a time to say which ones kill it (or make its cycles fail).
                self._restart_after(target, "corpus", None, record=False)
                for path, item in items:
                    self._send(target, item)
                    if self._dies(target):
                        self._record(target, "corpus", item, path)
                        self._restart_after(target, "corpus", None, record=False)
                    elif self._sickens(target):
                        self._record_sick(target, "corpus", item, path)
                        self._restart_after(target, "corpus", None, record=False)
        return len(entries)

    def _send(self, target: Target, item: Input) -> bool:
        for ch in target.channels:
            if ch.name == item.channel:
                try:
                    ch.send(item)
                except (BusError, OSError, ValueError):
                    ch.stats.refused += 1
                    return False
                target.recent.append(item)
                return True
        raise ValueError(f"corpus input for an unknown channel {item.channel!r}")

    def _fuzz(self, started: float) -> int:
        rng = random.Random(self.seed)
        channels = [
            (t, ch)
            for t in self.targets.values()
            for ch in t.channels
            if ch.weight > 0 and (self.only is None or t.name in self.only)
        ]
        weights = [ch.weight for _, ch in channels]
        tr = self.targets["traffic"]
        assert isinstance(tr, TrafficTarget)
        begin = time.monotonic()
        deadline = started + self.max_s
        sent = 0
        last_report = begin
        next_keep = begin
        while sent < self.inputs and time.monotonic() < deadline and not self.stop.is_set():
            target, ch = rng.choices(channels, weights)[0]
            if ch.stats.disabled:
                if all(c.stats.disabled for _, c in channels):
                    break
                continue
            item = ch.make(rng)
            if self.exclude is not None and self.exclude(item):
                continue
            if ch.model is not None:
                try:
                    decode(MODELS[ch.model], item.payload)
                except MessageError:
                    ch.stats.invalid += 1
                    ch.stats.invalid_last += 1
            if self._send(target, item):
                ch.stats.sent += 1
                if item.channel.endswith(_NMEA_CHANNELS):
                    ch.stats.lines_last += sum(1 for ln in item.payload[:65_000].splitlines() if ln.strip())
            sent += 1
            if sent % 200 == 0:
                now = time.monotonic()
                if now >= next_keep:  # keep the traffic service's time base moving
                    tr.keep_time_base()
                    next_keep = now + 0.5
                ahead = sent / self.rate - (now - begin)
                if ahead < -1.0:  # behind (a restart, a bisection): catch up by at most a second's worth
                    begin = now - sent / self.rate - 1.0
                if ahead > 0:
                    time.sleep(ahead)  # pacing the sender, not waiting for a result
                for t in self.targets.values():
                    if not t.running:
                        self._crashed(t)
                    elif t.sick():
                        self._sickened(t)
            if sent % self.progress_every == 0:
                now = time.monotonic()
                per_target = collections.Counter(
                    {t.name: sum(c.stats.sent for c in t.channels) for t in self.targets.values()}
                )
                self.log(
                    f"fuzz: {sent} inputs ({', '.join(f'{k} {v}' for k, v in per_target.items())}), "
                    f"{self.progress_every / max(now - last_report, 1e-9):.0f}/s, crashes {len(self.crashes)}, "
                    f"files {self._file_runs()}, {now - started:.0f} s"
                )
                last_report = now
        for t in self.targets.values():
            # The last inputs may still be in a queue: give each service a moment, then check once more.
            if self._dies(t, 1.0):
                self._crashed(t)
        return sent

    @staticmethod
    def _dies(target: Target, within_s: float = 1.5) -> bool:
        return _poll(lambda: not target.running, within_s)

    @staticmethod
    def _sickens(target: Target, within_s: float = 3.5) -> bool:
        # A traffic cycle every second (--period-s 1): a poisoned engine fails the next one.
        return target.can_sicken and _poll(target.sick, within_s)

    def _crashed(self, target: Target) -> None:
        crash = self._record(target, "campaign", None, None)
        if crash.signature not in self._signatures and self.triage_on:
            self._signatures.add(crash.signature)
            crash.reproducer = self._bisect(target, list(target.recent), lambda: self._dies(target))
            if crash.reproducer is not None and self.save_dir is not None:
                crash.saved = save_input(self.save_dir, crash.reproducer, crash.signature)
        self._signatures.add(crash.signature)
        self._restart_after(target, "campaign", crash, record=False)

    def _sickened(self, target: Target) -> None:
        """The service is alive but its cycles fail: find the input (as for a crash), then restart it."""
        crash = self._record_sick(target, "campaign", None, None)
        # Bisected once per campaign even when the corpus showed the same exception: another input may cause it.
        if "campaign " + crash.signature not in self._signatures and self.triage_on:
            self._signatures.add("campaign " + crash.signature)
            crash.reproducer = self._bisect(target, list(target.recent), lambda: self._sickens(target))
            if crash.reproducer is not None and self.save_dir is not None:
                crash.saved = save_input(self.save_dir, crash.reproducer, "every cycle fails: " + crash.signature)
        self._signatures.add(crash.signature)
        self._restart_after(target, "campaign", crash, record=False)

    def _record_sick(self, target: Target, during: str, item: Input | None, path: Path | None) -> Crash:
        assert target.proc is not None
        out = target.proc.output()
        tail = "\n".join(out.replace(" | ", "\n").splitlines()[-25:])
        crash = Crash(target.name, None, target.sick(), tail, item, path, during, kind="failed cycles")
        self.crashes.append(crash)
        if during == "corpus":
            self._signatures.add(crash.signature)
        self.log(f"fuzz: FAILED CYCLES of {target.name} ({during}): {crash.signature}")
        return crash

    def _record(self, target: Target, during: str, item: Input | None, path: Path | None) -> Crash:
        assert target.proc is not None
        target.proc.wait_exit(10.0)
        out = target.proc.output()
        code = target.proc.proc.returncode if target.proc.proc is not None else None
        tail = "\n".join(out.replace(" | ", "\n").splitlines()[-25:])
        crash = Crash(target.name, code, crash_signature(out), tail, item, path, during)
        self.crashes.append(crash)
        if during == "corpus":  # known from the corpus: no bisection when the campaign finds it again
            self._signatures.add(crash.signature)
        self.log(f"fuzz: CRASH of {target.name} ({during}): {crash.signature}, exit {code}")
        return crash

    def _restart_after(self, target: Target, during: str, crash: Crash | None, *, record: bool = True) -> None:
        if record and target.proc is not None and not target.running:
            self._record(target, during, None, None)
        if during == "campaign":
            target.campaign_restarts += 1
        if target.campaign_restarts > self.max_restarts:
            for ch in target.channels:
                ch.stats.disabled = True
            self.log(f"fuzz: {target.name} crashed {target.campaign_restarts} times: its inputs are no longer sent")
            target.restart()  # still probed and stopped at the end
            return
        target.restart()

    def _bisect(self, target: Target, items: list[Input], bad: Callable[[], bool]) -> Input | None:
        """Restart ``target`` and replay halves of ``items`` until one input alone makes ``bad()`` true (None: no
        single input does; the newer half is tried first)."""
        self.log(f"fuzz: bisecting {len(items)} inputs for {target.name}")
        while len(items) > 1 and not self.stop.is_set():
            newer = items[len(items) // 2 :]
            target.restart()
            for item in newer:
                self._send(target, item)
            items = newer if bad() else items[: len(items) // 2]
        if len(items) != 1:
            return None
        target.restart()
        self._send(target, items[0])
        return items[0] if bad() else None

    def _finish(self) -> None:
        for t in self.targets.values():
            if not t.running:
                self._crashed(t)
            t.probe_result = t.probe() if t.running else "not running"
        for t in self.targets.values():
            assert t.proc is not None
            began = time.monotonic()
            t.proc.send_signal(signal.SIGINT)
            try:
                assert t.proc.proc is not None
                t.proc.proc.wait(20.0)
            except subprocess.TimeoutExpired:
                self.findings.append(f"{t.name} did not stop within 20 s of SIGINT")
            t.stop_s = time.monotonic() - began
            t.proc.terminate_quietly()
            t.exit_code = t.proc.proc.returncode if t.proc.proc is not None else None
            t.counters, t.ais = parse_summary(t.proc.output())
            if t.counters.get("failed cycle"):
                self.findings.append(f"{t.name}: {t.counters['failed cycle']} failed cycles (see its log)")
            if self.log_dir is not None:
                self.log_dir.mkdir(parents=True, exist_ok=True)
                path = self.log_dir / f"{t.name}.log"
                path.write_text("\n\n".join([*t.outputs, t.proc.output()]), encoding="utf-8")


def parse_summary(output: str) -> tuple[dict[str, int], dict[str, Any]]:
    """The bad-input counters (``bad input: k=n, ...``) and the AIS decoder's stats logged at stop."""
    counters: dict[str, int] = {}
    ais: dict[str, Any] = {}
    for line in output.splitlines():
        m = _SUMMARY_RE.search(line)
        if m:
            for part in re.split(r", (?=[^,=]+=\d+(?:,|$))", m.group(1)):
                name, _, n = part.rpartition("=")
                if n.isdigit():
                    counters[name] = int(n)
        m = _AIS_RE.search(line)
        if m:
            with contextlib.suppress(ValueError, SyntaxError):
                ais = ast.literal_eval(m.group(1))
    return counters, ais


def known_crasher(item: Input) -> bool:
    """Whether ``item`` holds a tag block with a non-ASCII ``s:`` or a ``c:`` of more than 300 digits (a traffic
    service without its guard dies), a ``c:`` time more than a day off the time base (the contact's box becomes
    infinite and every cycle fails), or is a valid BoatStatus an hour or more older than the time base, or ahead
    of it (the observed clock resets, or runs ahead of the fleet and stops): docs/fuzzing.md, "The corpus".
    Lets a campaign measure everything else on code without those guards (``--skip-known``)."""
    if item.channel in ("traffic.status", "traffic.status-key"):
        # A valid status more than an hour older than the time base resets the observed clock; cycles then
        # fail (infinite boxes of the boats still dated on the old clock) or run at every loop.
        # A valid status up to an hour ahead (the engine's max_future_s) moves the clock there: the real boats'
        # statuses are then older than the clock, which stops until real time catches up (no cycle, no verdict).
        try:
            t = decode(BoatStatus, item.payload).t
        except MessageError:
            return False
        return not fleet_time_s() - 3600.0 <= t <= fleet_time_s() + 5.0
    if not item.channel.endswith(_NMEA_CHANNELS):
        return False
    for raw in item.payload.splitlines():
        line = raw.strip()
        if not line.startswith(b"\\"):
            continue
        end = line.find(b"\\", 1)
        tag = line[1:end] if end > 0 else b""
        star = tag.rfind(b"*")  # as the parser splits it: the last '*' opens the checksum
        for f in (tag[:star] if star >= 0 else tag).split(b","):
            if f.startswith(b"s:") and not f.isascii():
                return True
            if f.startswith(b"c:") and len(f) > 2 + 300:
                return True
            if f.startswith(b"c:") and f[2:].isdigit():
                stamp = int(f[2:])
                stamp_s = stamp / 1000.0 if stamp > 1e11 else stamp
                if abs(stamp_s - TIME_BASE_S) > 86_400.0:
                    return True
    return False
