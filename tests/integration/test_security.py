"""Security of the fleet bus: user/password authentication, access control, TLS and mutual TLS.

Every test runs a real ``python -m services.router --config FILE`` on a random loopback port with a
configuration written by ``sailfleet acl`` (:mod:`services.acl`, random passwords) into a tmp directory, and
raw Zenoh client sessions as the services. Denied puts are dropped silently by the router, so a denial is
asserted as: a legitimate subscriber (in another session: a session delivers its own puts locally, without
the router) keeps receiving the allowed messages of the same sender, published after the forbidden ones,
and never one forbidden message. Every wait is on a condition, never a fixed sleep.
"""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
import threading
import time
from collections.abc import Callable, Generator, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import pytest
import zenoh

from services import acl as make_acl
from tests.integration.conftest import ROOT, ServiceProcess, free_port, wait_for

R = "sailfleet/@v1"
BOATS = ("b1", "b2")
_REFUSE_TIMEOUT_MS = 500


# -- fixtures ----------------------------------------------------------------------------------------------
@dataclass
class SecureRouter:
    """A router started from a generated bundle, and the bundle's files."""

    variant: str
    port: int
    paths: dict[str, Path]
    passwords: dict[str, str]
    proc: ServiceProcess
    sessions: list[zenoh.Session] = field(default_factory=list)

    def config(self, user: str, variant: str | None = None) -> zenoh.Config:
        """The generated client config of ``user`` (``variant`` default: the router's)."""
        return zenoh.Config.from_file(str(self.paths[f"{variant or self.variant}/{user}"]))

    def open(self, config: zenoh.Config) -> zenoh.Session:
        """Open a session (closed at teardown); raises zenoh.ZError when refused."""
        session = zenoh.open(config)
        self.sessions.append(session)
        return session

    def session(self, user: str) -> zenoh.Session:
        return self.open(self.config(user))

    def refused(self, config: zenoh.Config) -> bool:
        """Whether a session with ``config`` is refused (the attempt waits up to 0.5 s for the router: on
        loopback a refusal comes at once, the wait only bounds the time of a wrongly accepted session)."""
        config.insert_json5("connect/timeout_ms", str(_REFUSE_TIMEOUT_MS))
        try:
            session = zenoh.open(config)
        except zenoh.ZError:
            return True
        session.close()  # type: ignore[no-untyped-call]
        return False


def _start_router(tmp: Path, variant: make_acl.Variant, certs: Path | None) -> Generator[SecureRouter, None, None]:
    port = free_port()
    passwords = make_acl.random_passwords(make_acl.usernames(BOATS, sim=True))
    paths = make_acl.write_bundle(
        tmp / variant,
        BOATS,
        passwords,
        router_host="127.0.0.1",
        port=port,
        listen_host="127.0.0.1",
        variants=[variant, "tls"] if variant == "mtls" else [variant],  # mtls tests also use TLS-only clients
        certs_dir=str(certs) if certs is not None else "unused",
        sim=True,
    )
    proc = ServiceProcess("services.router", "--config", str(paths[f"router-{variant}"]), "--log-level", "INFO")
    router = SecureRouter(variant, port, paths, passwords, proc)
    try:
        proc.start()
        proc.wait_for_line(r"router listening on", timeout_s=20)
        yield router
    finally:
        for session in router.sessions:
            session.close()  # type: ignore[no-untyped-call]
        proc.terminate_quietly()


@pytest.fixture(scope="module")
def certs(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """CA, router and client certificates made by deploy/certs/make-certs.sh (openssl)."""
    if shutil.which("openssl") is None:
        pytest.skip("openssl is not installed")
    out = tmp_path_factory.mktemp("certs")
    users = ["boat-b1", "boat-b2", "sim"]  # the users the TLS tests connect as (each certificate costs time)
    subprocess.run(
        ["bash", str(ROOT / "deploy" / "certs" / "make-certs.sh"), str(out), *users],
        check=True,
        capture_output=True,
        timeout=60,
    )
    return out


@pytest.fixture(scope="module")
def tcp_router(tmp_path_factory: pytest.TempPathFactory) -> Iterator[SecureRouter]:
    yield from _start_router(tmp_path_factory.mktemp("acl"), "tcp", None)


@pytest.fixture(scope="module")
def tls_router(tmp_path_factory: pytest.TempPathFactory, certs: Path) -> Iterator[SecureRouter]:
    yield from _start_router(tmp_path_factory.mktemp("tls"), "tls", certs)


@pytest.fixture(scope="module")
def mtls_router(tmp_path_factory: pytest.TempPathFactory, certs: Path) -> Iterator[SecureRouter]:
    yield from _start_router(tmp_path_factory.mktemp("mtls"), "mtls", certs)


# -- helpers -----------------------------------------------------------------------------------------------
class Inbox:
    """Thread-safe record of (key, payload) samples received by one subscriber."""

    def __init__(self) -> None:
        self._lock = threading.Lock()
        self.items: list[tuple[str, bytes]] = []

    def __call__(self, sample: zenoh.Sample) -> None:
        self.add(str(sample.key_expr), sample.payload.to_bytes())

    def add(self, key: str, payload: bytes) -> None:
        with self._lock:
            self.items.append((key, payload))

    def count(self, key: str, payload: bytes | None = None) -> int:
        with self._lock:
            return sum(1 for k, p in self.items if k == key and (payload is None or p == payload))

    def keys(self) -> set[str]:
        with self._lock:
            return {k for k, _ in self.items}


def _subscribe(session: zenoh.Session, key_expr: str) -> Inbox:
    inbox = Inbox()
    session.declare_subscriber(key_expr, inbox)
    return inbox


def _rounds(publish: Callable[[], None], received: Callable[[], int], rounds: int = 5, what: str = "") -> None:
    """Publish until ``received()`` has counted ``rounds`` deliveries (routes take a moment to propagate)."""

    def attempt() -> bool:
        publish()
        return received() >= rounds

    wait_for(attempt, timeout_s=15.0, what=what or "allowed messages", interval_s=0.05)


# -- the committed demo set -----------------------------------------------------------------------------
def test_committed_demo_configs_are_the_generators_output(tmp_path: Path) -> None:
    """deploy/zenoh/acl/ is exactly what ``sailfleet acl --demo`` writes, run through the checkout's shim
    ``deploy/zenoh/acl/make_acl.py`` (no hand edits that drift)."""
    out = tmp_path / "demo"
    subprocess.run(
        [sys.executable, str(ROOT / "deploy" / "zenoh" / "acl" / "make_acl.py"), "--demo", "--sim", "--out", str(out)],
        check=True,
        capture_output=True,
        timeout=60,
    )
    committed = ROOT / "deploy" / "zenoh" / "acl"
    generated = sorted(p.relative_to(out) for p in out.rglob("*") if p.is_file())
    assert len(generated) > 10
    for rel in generated:
        assert (committed / rel).read_text() == (out / rel).read_text(), f"deploy/zenoh/acl/{rel} differs"
    # Every committed password says it is a demo one.
    for line in (committed / "credentials.txt").read_text().splitlines():
        user, password = line.split(":")
        assert password == f"demo-{user}-change-me"


def test_generator_rejects_bad_ids_and_scales_to_a_fleet() -> None:
    with pytest.raises(ValueError, match="boats"):
        make_acl.usernames(["ok", "bad/id"])
    with pytest.raises(ValueError, match="boats"):
        make_acl.usernames(["b1", "b1"])
    with pytest.raises(ValueError, match="password"):
        make_acl.credentials_text({"u": "a:b"})
    fleet = [f"boat{i:03d}" for i in range(200)]
    acl: dict[str, Any] = make_acl.access_control("sailfleet", fleet, by="usernames")
    ids = [rule["id"] for rule in acl["rules"]]
    assert len(ids) == len(set(ids))  # zenoh refuses repeated rule ids
    assert {s["id"] for s in acl["subjects"]} == set(make_acl.usernames(fleet))
    onboard: dict[str, Any] = make_acl.access_control("sailfleet", ["b1"], by="usernames", uplink_interfaces=["eth0"])
    assert {"id": "uplink", "interfaces": ["eth0"]} in onboard["subjects"]
    uplink = next(p for p in onboard["policies"] if p["subjects"] == ["uplink"])
    assert set(uplink["rules"]) == {"router-ingress", "router-egress"}
    assert not any("interfaces" in subject for subject in acl["subjects"])  # only when asked for
    # A boat's rules never name another boat's keys.
    for rule in acl["rules"]:
        if rule["id"].endswith("-routes"):  # route declarations only: never data
            assert set(rule["messages"]) == {"declare_subscriber", "declare_queryable"}
            assert rule["flows"] == ["egress"]
            continue
        if rule["id"].startswith("boat-boat007-"):
            assert all("/boat/boat007/" in k or "/boat/*/" in k or k.endswith("/boat007") for k in rule["key_exprs"])
            if "put" in rule["messages"] or "declare_subscriber" in rule["messages"]:
                assert all("/boat/boat007/" in k for k in rule["key_exprs"])


# -- authentication ----------------------------------------------------------------------------------------
def test_no_or_wrong_credentials_cannot_connect(tcp_router: SecureRouter) -> None:
    endpoint = f"tcp/127.0.0.1:{tcp_router.port}"
    anonymous = zenoh.Config()
    anonymous.insert_json5("mode", '"client"')
    anonymous.insert_json5("connect/endpoints", json.dumps([endpoint]))
    anonymous.insert_json5("scouting/multicast/enabled", "false")
    assert tcp_router.refused(anonymous), "a client without credentials opened a session"

    wrong = tcp_router.config("boat-b1")
    wrong.insert_json5("transport/auth/usrpwd/password", json.dumps("not-" + tcp_router.passwords["boat-b1"]))
    assert tcp_router.refused(wrong), "a wrong password opened a session"

    unknown = tcp_router.config("boat-b1")
    unknown.insert_json5("transport/auth/usrpwd/user", '"mallory"')
    assert tcp_router.refused(unknown), "an unknown user opened a session"

    # Another user's password does not work for this user either.
    swapped = tcp_router.config("boat-b1")
    swapped.insert_json5("transport/auth/usrpwd/password", json.dumps(tcp_router.passwords["traffic"]))
    assert tcp_router.refused(swapped)

    tcp_router.session("boat-b1")  # the right credentials open a session (zenoh.ZError otherwise)


# -- access control ----------------------------------------------------------------------------------------
def test_boat_cannot_command_another_boat_or_forge_verdicts_or_sensors(tcp_router: SecureRouter) -> None:
    b1 = tcp_router.session("boat-b1")
    traffic = tcp_router.session("traffic")
    sim = tcp_router.session("sim")
    monitor_all = _subscribe(tcp_router.session("monitor"), f"{R}/**")
    b2 = tcp_router.session("boat-b2")
    b2_command = _subscribe(b2, f"{R}/boat/b2/command")
    b2_safety = _subscribe(b2, f"{R}/boat/b2/safety")
    sim_commands = _subscribe(sim, f"{R}/boat/*/command")
    b1_sensors = _subscribe(b1, f"{R}/boat/b1/sensors")
    b1_safety = _subscribe(b1, f"{R}/boat/b1/safety")

    def forged_then_allowed() -> None:
        b1.put(f"{R}/boat/b2/command", b"forged")  # another boat's actuators
        b1.put(f"{R}/boat/b2/safety", b"forged")  # a verdict for another boat
        b1.put(f"{R}/boat/b2/status", b"forged")  # another boat's identity
        b1.put(f"{R}/boat/b2/sensors", b"forged")
        b1.put(f"{R}/boat/b2/mission", b"forged")
        b1.put(f"{R}/traffic/contacts", b"forged")
        sim.put(f"{R}/boat/b2/safety", b"forged")  # only the traffic service issues verdicts
        traffic.put(f"{R}/boat/b2/command", b"forged")  # ... and commands only come from the boat itself
        traffic.put(f"{R}/boat/b1/sensors", b"forged")  # ... and sensors only from the simulator
        b1.put(f"{R}/boat/b1/command", b"allowed")
        b1.put(f"{R}/boat/b1/status", b"allowed")
        traffic.put(f"{R}/boat/b2/safety", b"allowed")
        sim.put(f"{R}/boat/b1/sensors", b"allowed")

    def received() -> int:
        return min(
            sim_commands.count(f"{R}/boat/b1/command", b"allowed"),
            monitor_all.count(f"{R}/boat/b1/status", b"allowed"),
            b2_safety.count(f"{R}/boat/b2/safety", b"allowed"),
            b1_sensors.count(f"{R}/boat/b1/sensors", b"allowed"),
        )

    _rounds(forged_then_allowed, received, what="the allowed command, status, verdict and sensors")
    assert b2_command.count(f"{R}/boat/b2/command") == 0
    assert b2_safety.count(f"{R}/boat/b2/safety", b"forged") == 0
    assert sim_commands.count(f"{R}/boat/b2/command") == 0
    assert b1_sensors.count(f"{R}/boat/b1/sensors", b"forged") == 0
    forged_seen = {k for k, p in monitor_all.items if p == b"forged"}
    assert forged_seen == set(), f"the monitor saw forged messages on {forged_seen}"
    assert b1_safety.count(f"{R}/boat/b1/safety") == 0  # nobody sent b1 a verdict


def test_boat_cannot_read_another_boats_mission_sensors_or_verdicts(tcp_router: SecureRouter) -> None:
    b1 = tcp_router.session("boat-b1")
    spy = {topic: _subscribe(b1, f"{R}/boat/b2/{topic}") for topic in ("mission", "sensors", "safety", "command")}
    spy_all = _subscribe(b1, f"{R}/boat/*/mission")  # a wildcard is not a way around the rules
    b2 = tcp_router.session("boat-b2")
    b2_mission = _subscribe(b2, f"{R}/boat/b2/mission")
    b2_sensors = _subscribe(b2, f"{R}/boat/b2/sensors")
    b2.declare_queryable(f"{R}/boat/b2/mission", lambda query: query.reply(f"{R}/boat/b2/mission", b"mission-b2"))
    operator = tcp_router.session("operator")
    sim = tcp_router.session("sim")

    def publish() -> None:
        operator.put(f"{R}/boat/b2/mission", b"mission-b2")
        sim.put(f"{R}/boat/b2/sensors", b"sensors-b2")

    _rounds(publish, lambda: min(b2_mission.count(f"{R}/boat/b2/mission"), b2_sensors.count(f"{R}/boat/b2/sensors")))
    assert {topic: inbox.keys() for topic, inbox in spy.items()} == {t: set() for t in spy}
    assert spy_all.keys() == set()

    def answers(session: zenoh.Session, selector: str) -> list[bytes]:
        return [r.ok.payload.to_bytes() for r in session.get(selector, timeout=1.0) if r.ok is not None]

    # The shore gets b2's mission from its queryable (also with a wildcard selector); boat b1 gets nothing.
    assert wait_for(lambda: answers(operator, f"{R}/boat/b2/mission"), 10, "the operator's mission query")
    traffic = tcp_router.session("traffic")
    assert wait_for(lambda: answers(traffic, f"{R}/boat/*/mission"), 10, "traffic's wildcard mission query")
    assert answers(b1, f"{R}/boat/b2/mission") == []
    assert answers(b1, f"{R}/boat/*/mission") == []


def test_liveliness_tokens_only_for_own_identity(tcp_router: SecureRouter) -> None:
    monitor = tcp_router.session("monitor")
    b1 = tcp_router.session("boat-b1")
    # Keep the tokens referenced: a dropped token object is undeclared.
    tokens = [
        b1.liveliness().declare_token(f"{R}/alive/boat/b2"),  # pretending to be boat b2: denied
        b1.liveliness().declare_token(f"{R}/alive/traffic/fake"),
        b1.liveliness().declare_token(f"{R}/alive/boat/b1"),
    ]

    def alive() -> set[str]:
        replies = monitor.liveliness().get(f"{R}/alive/**", timeout=1.0)
        return {str(r.ok.key_expr) for r in replies if r.ok is not None}

    def own_seen() -> set[str] | None:
        seen = alive()
        return seen if f"{R}/alive/boat/b1" in seen else None

    seen = wait_for(own_seen, 10, "boat b1's own token")
    assert seen is not None
    assert f"{R}/alive/boat/b2" not in seen
    assert f"{R}/alive/traffic/fake" not in seen
    for token in tokens:
        token.undeclare()  # type: ignore[no-untyped-call]


def test_monitor_reads_everything_but_cannot_write(tcp_router: SecureRouter) -> None:
    monitor = tcp_router.session("monitor")
    everything = _subscribe(monitor, f"{R}/**")
    b2 = tcp_router.session("boat-b2")
    b2_mission = _subscribe(b2, f"{R}/boat/b2/mission")
    sim = tcp_router.session("sim")
    traffic = tcp_router.session("traffic")

    def publish() -> None:
        monitor.put(f"{R}/boat/b2/mission", b"forged")  # read-only: dropped by the router
        sim.put(f"{R}/boat/b2/sensors", b"s")
        sim.put(f"{R}/ais/nmea/sim", b"!AIVDM")
        traffic.put(f"{R}/traffic/contacts", b"c")
        b2.put(f"{R}/boat/b2/command", b"c")

    keys = [f"{R}/boat/b2/sensors", f"{R}/ais/nmea/sim", f"{R}/traffic/contacts", f"{R}/boat/b2/command"]
    _rounds(publish, lambda: min(everything.count(k) for k in keys), what="everything at the monitor")
    assert b2_mission.count(f"{R}/boat/b2/mission") == 0


# -- TLS ---------------------------------------------------------------------------------------------------
def _exchange(router: SecureRouter, publisher: zenoh.Session, subscriber: zenoh.Session) -> None:
    inbox = _subscribe(subscriber, f"{R}/boat/b1/command")
    _rounds(lambda: publisher.put(f"{R}/boat/b1/command", b"x"), lambda: inbox.count(f"{R}/boat/b1/command"), 1)


def test_tls_router_refuses_plain_tcp(tls_router: SecureRouter) -> None:
    plain = tls_router.config("boat-b1")
    plain.insert_json5("connect/endpoints", json.dumps([f"tcp/127.0.0.1:{tls_router.port}"]))
    assert tls_router.refused(plain), "the TLS router accepted a plain TCP client"
    wrong = tls_router.config("boat-b1")
    wrong.insert_json5("transport/auth/usrpwd/password", '"wrong"')
    assert tls_router.refused(wrong), "TLS does not replace the password check"
    _exchange(tls_router, tls_router.session("boat-b1"), tls_router.session("sim"))


def test_mtls_router_refuses_a_client_without_a_valid_certificate(
    mtls_router: SecureRouter, certs: Path, tmp_path: Path
) -> None:
    # TLS with the right CA but no client certificate.
    no_cert = mtls_router.config("boat-b1", "tls")
    assert mtls_router.refused(no_cert), "the mTLS router accepted a client without a certificate"
    # A certificate from another CA, with a legitimate common name.
    other = tmp_path / "other-ca"
    subprocess.run(
        ["bash", str(ROOT / "deploy" / "certs" / "make-certs.sh"), str(other), "boat-b1"],
        check=True,
        capture_output=True,
        timeout=60,
    )
    foreign = mtls_router.config("boat-b1")
    foreign.insert_json5("transport/link/tls/connect_certificate", json.dumps(str(other / "boat-b1.pem")))
    foreign.insert_json5("transport/link/tls/connect_private_key", json.dumps(str(other / "boat-b1.key")))
    assert mtls_router.refused(foreign), "the mTLS router accepted a certificate of another CA"
    mtls_router.session("boat-b1")  # a valid client certificate opens a session (zenoh.ZError otherwise)


def test_mtls_access_control_by_certificate_common_name(mtls_router: SecureRouter) -> None:
    b1 = mtls_router.session("boat-b1")
    b2 = mtls_router.session("boat-b2")
    b2_command = _subscribe(b2, f"{R}/boat/b2/command")
    sim = mtls_router.session("sim")
    commands = _subscribe(sim, f"{R}/boat/*/command")

    def publish() -> None:
        b1.put(f"{R}/boat/b2/command", b"forged")
        b1.put(f"{R}/boat/b1/command", b"allowed")

    started = time.monotonic()
    _rounds(publish, lambda: commands.count(f"{R}/boat/b1/command", b"allowed"))
    assert commands.count(f"{R}/boat/b2/command") == 0
    assert b2_command.count(f"{R}/boat/b2/command") == 0
    assert time.monotonic() - started < 15


def test_the_services_bus_adapter_works_through_the_access_control(tcp_router: SecureRouter) -> None:
    """ZenohBus publishes through declared publishers, which send only when the router has told them of a
    matching subscriber: the ACL must allow those egress declarations (a bare session.put does not need them)."""
    from services.bus.zenoh_bus import ZenohBus

    sim = ZenohBus.open(tcp_router.config("sim"), wait_s=10.0)
    boat = ZenohBus.open(tcp_router.config("boat-b1"), wait_s=10.0)
    try:
        commands = Inbox()
        sensors = Inbox()
        sim.subscribe(f"{R}/boat/*/command", lambda s: commands.add(s.key, s.payload))
        boat.subscribe(f"{R}/boat/b1/sensors", lambda s: sensors.add(s.key, s.payload))
        boat.declare_queryable(f"{R}/boat/b1/status", lambda q: q.reply(f"{R}/boat/b1/status", b"st"))

        def exchange() -> None:
            sim.publish(f"{R}/boat/b1/sensors", b"s")
            boat.publish(f"{R}/boat/b1/command", b"c")
            boat.publish(f"{R}/boat/b2/command", b"forged")

        _rounds(
            exchange,
            lambda: min(commands.count(f"{R}/boat/b1/command"), sensors.count(f"{R}/boat/b1/sensors")),
            what=f"ZenohBus delivery (so far {commands.items[-1:]}, {sensors.items[-1:]})",
        )
        assert commands.count(f"{R}/boat/b2/command") == 0
        monitor = ZenohBus.open(tcp_router.config("monitor"), wait_s=10.0)
        try:
            replies = wait_for(lambda: monitor.get(f"{R}/boat/*/status", timeout_s=1.0), 10, "a status reply")
            assert [r.payload for r in replies if r.ok] == [b"st"]
        finally:
            monitor.close()
    finally:
        boat.close()
        sim.close()


# -- each boat its own principal: boat routers at the shore ---------------------------------------------------
# The attacker controls boat b1's host: it can rewrite b1's onboard router configuration (no ACL of its own, any
# local client welcome), but it only has b1's password. What the shore router lets through is what counts.
@dataclass
class BoatRouter:
    """A router process on "boat b1's host", logged in to the shore router as ``boat-b1``."""

    endpoint: str
    proc: ServiceProcess
    sessions: list[zenoh.Session] = field(default_factory=list)

    def client(self) -> zenoh.Session:
        """A client of this router as the attacker's own local user (the attacker's own tool)."""
        config = zenoh.Config()
        config.insert_json5("mode", '"client"')
        config.insert_json5("connect/endpoints", json.dumps([self.endpoint]))
        config.insert_json5("scouting/multicast/enabled", "false")
        config.insert_json5("transport/auth/usrpwd", json.dumps({"user": "attacker", "password": "attacker"}))
        session = zenoh.open(config)
        self.sessions.append(session)
        return session

    def close(self) -> None:
        for session in self.sessions:
            session.close()  # type: ignore[no-untyped-call]
        self.proc.terminate_quietly()


def _boat_router(tmp: Path, shore: SecureRouter, boat: str, *, password: str | None = None) -> BoatRouter:
    """The attacker's onboard router: the generated onboard config of ``boat`` with its own access control
    removed and a local dictionary of the attacker's (its choice), logging in to ``shore`` with ``password``."""
    port = free_port()
    local = tmp / f"attacker-{port}.txt"
    local.write_text("attacker:attacker\n")
    config = make_acl.onboard_router_config(
        "sailfleet",
        boat,
        password if password is not None else shore.passwords[f"boat-{boat}"],
        shore=[f"tcp/127.0.0.1:{shore.port}"],
        dictionary_file=str(local),
        listen=[f"tcp/127.0.0.1:{port}"],
        uplink_interfaces=(),
    )
    del config["access_control"]
    path = tmp / f"onboard-{boat}-{port}.json5"
    path.write_text(json.dumps(config))
    proc = ServiceProcess("services.router", "--config", str(path), "--log-level", "INFO")
    router = BoatRouter(f"tcp/127.0.0.1:{port}", proc)
    try:
        proc.start()
        proc.wait_for_line(r"router listening on", timeout_s=20)
    except BaseException:
        router.close()
        raise
    return router


@pytest.fixture
def boat_router(tcp_router: SecureRouter, tmp_path: Path) -> Iterator[BoatRouter]:
    router = _boat_router(tmp_path, tcp_router, "b1")
    try:
        yield router
    finally:
        router.close()


def test_a_boat_router_cannot_put_on_another_boats_keys_nor_any_verdict(
    tcp_router: SecureRouter, boat_router: BoatRouter
) -> None:
    attacker = boat_router.client()
    monitor_all = _subscribe(tcp_router.session("monitor"), f"{R}/**")
    b2 = tcp_router.session("boat-b2")
    b2_inbox = {t: _subscribe(b2, f"{R}/boat/b2/{t}") for t in ("command", "safety", "mission", "sensors")}
    bridge_b2 = _subscribe(tcp_router.session("bridge-b2"), f"{R}/boat/b2/command")
    traffic = tcp_router.session("traffic")
    traffic_in = _subscribe(traffic, f"{R}/boat/*/sensors")
    forged = [f"{R}/boat/b2/{t}" for t in ("command", "status", "sensors", "mission", "safety")] + [
        f"{R}/boat/b1/safety",
        f"{R}/boat/b1/mission",
        f"{R}/traffic/contacts",
        f"{R}/ais/nmea/sim",
    ]

    def forged_then_allowed() -> None:
        for key in forged:
            attacker.put(key, b"forged")
        for topic in ("status", "command", "sensors"):
            attacker.put(f"{R}/boat/b1/{topic}", b"allowed")

    def received() -> int:
        return min(
            monitor_all.count(f"{R}/boat/b1/status", b"allowed"),
            monitor_all.count(f"{R}/boat/b1/command", b"allowed"),
            traffic_in.count(f"{R}/boat/b1/sensors", b"allowed"),
        )

    _rounds(forged_then_allowed, received, what="boat b1's own status, command and sensors ashore")
    assert {k for k, p in monitor_all.items if p == b"forged"} == set()
    assert {t: i.keys() for t, i in b2_inbox.items()} == {t: set() for t in b2_inbox}
    assert bridge_b2.keys() == set()
    assert traffic_in.count(f"{R}/boat/b2/sensors") == 0


def test_a_boat_router_cannot_read_another_boats_mission_nor_answer_its_queries(
    tcp_router: SecureRouter, boat_router: BoatRouter
) -> None:
    attacker = boat_router.client()
    spy = _subscribe(attacker, f"{R}/boat/b2/mission")
    spy_all = _subscribe(attacker, f"{R}/boat/*/mission")
    spy_safety = _subscribe(attacker, f"{R}/boat/b2/safety")
    # Queryables for boat b2's keys (and for every boat) declared through boat b1's router: never asked.
    attacker.declare_queryable(f"{R}/boat/b2/mission", lambda q: q.reply(f"{R}/boat/b2/mission", b"forged"))
    attacker.declare_queryable(f"{R}/boat/*/mission", lambda q: q.reply(f"{R}/boat/b2/mission", b"forged"))
    attacker.declare_queryable(f"{R}/boat/b2/status", lambda q: q.reply(f"{R}/boat/b2/status", b"forged"))
    attacker.declare_queryable(f"{R}/boat/b1/mission", lambda q: q.reply(f"{R}/boat/b1/mission", b"mission-b1"))
    b2 = tcp_router.session("boat-b2")
    b2_mission = _subscribe(b2, f"{R}/boat/b2/mission")
    b2.declare_queryable(f"{R}/boat/b2/mission", lambda q: q.reply(f"{R}/boat/b2/mission", b"mission-b2"))
    operator = tcp_router.session("operator")
    traffic = tcp_router.session("traffic")

    def publish() -> None:
        operator.put(f"{R}/boat/b2/mission", b"mission-b2")
        traffic.put(f"{R}/boat/b2/safety", b"verdict-b2")

    _rounds(publish, lambda: b2_mission.count(f"{R}/boat/b2/mission"), what="b2's mission at b2")

    def answers(session: zenoh.Session, selector: str) -> list[bytes]:
        return [r.ok.payload.to_bytes() for r in session.get(selector, timeout=1.0) if r.ok is not None]

    # b1's own queryable answers the shore (so the boat router's queryables do reach the shore)...
    assert wait_for(lambda: b"mission-b1" in answers(traffic, f"{R}/boat/*/mission"), 10, "b1's own answer")
    # ... but none of its answers for b2 ever does, with a precise or a wildcard query.
    for selector in (f"{R}/boat/b2/mission", f"{R}/boat/*/mission", f"{R}/boat/b2/status"):
        got = answers(traffic, selector)
        assert b"forged" not in got, f"{selector}: {got}"
    assert b"mission-b2" in answers(traffic, f"{R}/boat/b2/mission")
    # b2's answer never reaches boat b1 (its own forged queryable answers it locally: that stays on b1's host).
    assert b"mission-b2" not in answers(attacker, f"{R}/boat/b2/mission")
    assert b"mission-b2" not in answers(attacker, f"{R}/boat/*/mission")
    assert (spy.keys(), spy_all.keys(), spy_safety.keys()) == (set(), set(), set())


def test_a_boat_router_cannot_declare_another_boats_liveliness_or_status_cache(
    tcp_router: SecureRouter, boat_router: BoatRouter
) -> None:
    attacker = boat_router.client()
    monitor = tcp_router.session("monitor")
    # Keep the tokens referenced: a dropped token object is undeclared.
    tokens = [
        attacker.liveliness().declare_token(f"{R}/alive/boat/b2"),
        attacker.liveliness().declare_token(f"{R}/boat/b2/status/@adv/pub/forged/1/_"),  # a forged cache's token
        attacker.liveliness().declare_token(f"{R}/alive/traffic/forged"),
        attacker.liveliness().declare_token(f"{R}/alive/boat/b1"),
    ]

    def alive() -> set[str] | None:
        seen = set()
        for selector in (f"{R}/alive/**", f"{R}/boat/*/status/@adv/**"):
            seen |= {str(r.ok.key_expr) for r in monitor.liveliness().get(selector, timeout=1.0) if r.ok is not None}
        return seen if f"{R}/alive/boat/b1" in seen else None

    seen = wait_for(alive, 10, "boat b1's own token through its router")
    assert seen is not None
    assert not {f"{R}/alive/boat/b2", f"{R}/alive/traffic/forged"} & seen
    assert not any("/boat/b2/" in k for k in seen), seen
    for token in tokens:
        token.undeclare()  # type: ignore[no-untyped-call]


def test_legitimate_traffic_flows_through_the_generated_onboard_router(
    tcp_router: SecureRouter, tmp_path: Path
) -> None:
    """The generated onboard router of b1 (its ACL and its dictionary of b1's users), the boat service's bus
    through it: its status (a history publisher) reaches a recovering shore subscriber, a verdict and a mission
    from the shore reach it (recovering subscribers), and it serves its mission to the traffic service."""
    from services.bus.zenoh_bus import ZenohBus

    port = free_port()
    users = make_acl.onboard_users("b1")
    local = tmp_path / "onboard-credentials.txt"
    local.write_text(make_acl.credentials_text({u: tcp_router.passwords[u] for u in users}))
    config = make_acl.onboard_router_config(
        "sailfleet",
        "b1",
        tcp_router.passwords["boat-b1"],
        shore=[f"tcp/127.0.0.1:{tcp_router.port}"],
        dictionary_file=str(local),
        listen=[f"tcp/127.0.0.1:{port}"],
        uplink_interfaces=["lo"],  # the test's "radio": the link to the shore router is on loopback here
    )
    path = tmp_path / "onboard.json5"
    path.write_text(json.dumps(config))
    proc = ServiceProcess("services.router", "--config", str(path), "--log-level", "INFO")
    buses: list[ZenohBus] = []
    try:
        proc.start()
        proc.wait_for_line(r"router listening on", timeout_s=20)
        boat_config = tcp_router.config("boat-b1")
        boat_config.insert_json5("connect/endpoints", json.dumps([f"tcp/127.0.0.1:{port}"]))
        boat = ZenohBus.open(boat_config, wait_s=10.0)
        monitor = ZenohBus.open(tcp_router.config("monitor"), wait_s=10.0)
        traffic = ZenohBus.open(tcp_router.config("traffic"), wait_s=10.0)
        operator = ZenohBus.open(tcp_router.config("operator"), wait_s=10.0)
        buses += [boat, monitor, traffic, operator]
        statuses, aboard = Inbox(), Inbox()
        monitor.subscribe(f"{R}/boat/*/status", lambda s: statuses.add(s.key, s.payload), recover=True)
        for topic in ("safety", "mission"):
            boat.subscribe(f"{R}/boat/b1/{topic}", lambda s: aboard.add(s.key, s.payload), recover=True)
        boat.declare_queryable(f"{R}/boat/b1/mission", lambda q: q.reply(f"{R}/boat/b1/mission", b"m1"))
        boat.declare_publishers([f"{R}/boat/b1/status"], history=10)
        traffic.declare_publishers([f"{R}/boat/b1/safety"], history=4)
        operator.declare_publishers([f"{R}/boat/b1/mission"], history=4)

        def exchange() -> None:
            boat.publish(f"{R}/boat/b1/status", b"st")
            traffic.publish(f"{R}/boat/b1/safety", b"v")
            operator.publish(f"{R}/boat/b1/mission", b"m")

        _rounds(
            exchange,
            lambda: min(
                statuses.count(f"{R}/boat/b1/status"),
                aboard.count(f"{R}/boat/b1/safety"),
                aboard.count(f"{R}/boat/b1/mission"),
            ),
            what="status ashore, verdict and mission aboard",
        )
        replies = wait_for(lambda: traffic.get(f"{R}/boat/b1/mission", timeout_s=1.0), 10, "b1's mission answer")
        assert [r.payload for r in replies if r.ok] == [b"m1"]
        assert boat.missed_samples == monitor.missed_samples == 0
    finally:
        for bus in buses:
            bus.close()
        proc.terminate_quietly()


def test_revoked_boat_credentials_stop_working_after_the_router_restarts(tmp_path: Path) -> None:
    """Zenoh reads the dictionary and the ACL at start-up only (no live reload in 1.10): revoking boat b1 is
    a new bundle without it, then a restart of the shore router. b1's router, still retrying with its old
    password, is refused from then on; b2 goes on."""
    shore_gen = _start_router(tmp_path / "before", "tcp", None)
    shore = next(shore_gen)
    boat = _boat_router(tmp_path, shore, "b1")
    try:
        attacker = boat.client()
        monitor = _subscribe(shore.session("monitor"), f"{R}/boat/*/status")
        _rounds(lambda: attacker.put(f"{R}/boat/b1/status", b"before"), lambda: monitor.count(f"{R}/boat/b1/status"))
        # Revoke: the fleet without b1 (new dictionary and ACL), same port, then restart the router.
        kept = [b for b in BOATS if b != "b1"]
        passwords = {u: p for u, p in shore.passwords.items() if u in make_acl.usernames(kept, sim=True)}
        paths = make_acl.write_bundle(
            tmp_path / "after", kept, passwords, router_host="127.0.0.1", port=shore.port,
            listen_host="127.0.0.1", variants=["tcp"], sim=True,
        )  # fmt: skip
        for session in shore.sessions:
            session.close()  # type: ignore[no-untyped-call]
        shore.sessions.clear()
        shore.proc.stop()
        shore.proc = ServiceProcess("services.router", "--config", str(paths["router-tcp"]), "--log-level", "INFO")
        shore.proc.start()
        shore.proc.wait_for_line(r"router listening on", timeout_s=20)
        assert shore.refused(shore.config("boat-b1")), "b1's old credentials still open a session"
        monitor = _subscribe(shore.session("monitor"), f"{R}/boat/*/status")
        b2 = shore.session("boat-b2")

        def after() -> None:
            attacker.put(f"{R}/boat/b1/status", b"after")
            b2.put(f"{R}/boat/b2/status", b"b2")

        _rounds(
            after,
            lambda: monitor.count(f"{R}/boat/b2/status"),
            what="b2's status after the restart",
        )
        assert monitor.count(f"{R}/boat/b1/status") == 0
        # The revoked boat router keeps failing to log in (it never reached the new router).
        assert boat.proc.running
    finally:
        boat.close()
        shore.proc.terminate_quietly()  # the restarted router (the fixture generator knows the first one only)
        shore_gen.close()


def test_a_wrong_password_is_reported_as_an_authentication_refusal(tcp_router: SecureRouter) -> None:
    """Zenoh says "Unable to connect" for a wrong password as for no router; the bus adapter tells them apart
    by the router accepting the TCP connection (docs/deploy.md)."""
    from services.bus.zenoh_bus import ConnectAbortedError, ZenohBus

    wrong = tcp_router.config("traffic")
    wrong.insert_json5("transport/auth/usrpwd/password", '"wrong"')
    with pytest.raises(ConnectAbortedError, match=r"authentication refused by the Zenoh router at tcp/127\.0\.0\.1"):
        ZenohBus.open(wrong, wait_s=0.5)
    nobody = tcp_router.config("traffic")
    nobody.insert_json5("connect/endpoints", json.dumps([f"tcp/127.0.0.1:{free_port()}"]))
    with pytest.raises(ConnectAbortedError, match="no Zenoh router answered"):
        ZenohBus.open(nobody, wait_s=0.5)


# -- the ACL matrix of docs/deploy.md, cell by cell ---------------------------------------------------------------
# Every user of a generated bundle (direct clients of the shore router) against the keys of boat b1, of
# another boat (b2), of AIS and of the traffic service. docs/deploy.md's table is this data.
MATRIX_USERS = ("boat-b1", "bridge-b1", "traffic", "monitor", "operator", "sim", "ais")
MATRIX_KEYS = (
    "boat/b1/sensors", "boat/b1/command", "boat/b1/status", "boat/b1/mission", "boat/b1/safety",
    "boat/b2/sensors", "boat/b2/command", "boat/b2/status", "boat/b2/mission", "boat/b2/safety",
    "ais/nmea/x", "traffic/contacts",
)  # fmt: skip
PUT_ALLOWED = {
    "boat-b1": {"boat/b1/command", "boat/b1/status", "boat/b1/sensors"},
    "bridge-b1": {"boat/b1/sensors"},
    "traffic": {"boat/b1/safety", "boat/b2/safety", "traffic/contacts"},
    "monitor": set(),
    "operator": {"boat/b1/mission", "boat/b2/mission"},
    "sim": {"boat/b1/sensors", "boat/b2/sensors", "ais/nmea/x"},
    "ais": {"ais/nmea/x"},
}
_EVERY_BOAT_TOPIC = {f"boat/{b}/{t}" for b in BOATS for t in ("sensors", "command", "status", "mission", "safety")}
READ_ALLOWED = {
    "boat-b1": {"boat/b1/sensors", "boat/b1/mission", "boat/b1/safety"},
    "bridge-b1": {"boat/b1/command"},
    "traffic": {k for k in _EVERY_BOAT_TOPIC if not k.endswith("/command")} | {"ais/nmea/x"},
    "monitor": set(MATRIX_KEYS),
    "operator": set(MATRIX_KEYS),
    "sim": {"boat/b1/command", "boat/b2/command"},
    "ais": set(),
}
SERVE_KEYS = ("boat/b1/status", "boat/b1/mission", "boat/b2/status", "boat/b2/mission")
SERVE_ALLOWED = {u: ({"boat/b1/status", "boat/b1/mission"} if u == "boat-b1" else set()) for u in MATRIX_USERS}
ASK_ALLOWED = {
    u: (set(SERVE_KEYS) if u in ("traffic", "monitor", "operator") else set()) for u in MATRIX_USERS
}  # boats ask nothing, not even their own keys
TOKEN_KEYS = ("alive/boat/b1", "alive/boat/b2", "alive/bridge/b1", "alive/traffic/x", "alive/sim/x", "alive/ais/x")
TOKEN_ALLOWED = {
    "boat-b1": {"alive/boat/b1", "alive/bridge/b1"},  # the boat's router carries its bridge's token too
    "bridge-b1": {"alive/bridge/b1"},
    "traffic": {"alive/traffic/x"},
    "monitor": set(),
    "operator": set(),
    "sim": {"alive/sim/x"},
    "ais": set(),
}
# The natural publisher of each key (for the read cells).
_OWNER = {
    **{f"boat/{b}/{t}": f"boat-{b}" for b in BOATS for t in ("command", "status")},
    **{f"boat/{b}/sensors": "sim" for b in BOATS},
    **{f"boat/{b}/mission": "operator" for b in BOATS},
    **{f"boat/{b}/safety": "traffic" for b in BOATS},
    "ais/nmea/x": "ais",
    "traffic/contacts": "traffic",
}


def test_acl_matrix_put(tcp_router: SecureRouter) -> None:
    seen = _subscribe(tcp_router.session("monitor"), f"{R}/**")
    sessions = {u: tcp_router.session(u) for u in MATRIX_USERS}

    def publish() -> None:
        for user, session in sessions.items():
            for key in MATRIX_KEYS:
                if key not in PUT_ALLOWED[user]:
                    session.put(f"{R}/{key}", user.encode())
        for user, session in sessions.items():  # each user's allowed puts after its denied ones
            for key in PUT_ALLOWED[user]:
                session.put(f"{R}/{key}", user.encode())

    cells = [(u, k) for u in MATRIX_USERS for k in PUT_ALLOWED[u]]
    _rounds(publish, lambda: min(seen.count(f"{R}/{k}", u.encode()) for u, k in cells), 2, "every allowed put")
    got = {(u, k) for u in MATRIX_USERS for k in MATRIX_KEYS if seen.count(f"{R}/{k}", u.encode())}
    assert got == set(cells)


def test_acl_matrix_read(tcp_router: SecureRouter) -> None:
    inboxes = {(u, k): _subscribe(tcp_router.session(u), f"{R}/{k}") for u in MATRIX_USERS for k in MATRIX_KEYS}
    owners = {u: tcp_router.session(u) for u in set(_OWNER.values()) | {"boat-b2"}}

    def publish() -> None:
        for key, owner in _OWNER.items():
            owners[owner].put(f"{R}/{key}", b"m")

    cells = [(u, k) for u in MATRIX_USERS for k in READ_ALLOWED[u]]
    _rounds(publish, lambda: min(inboxes[c].count(f"{R}/{c[1]}") for c in cells), 2, "every allowed read")
    got = {c for c, inbox in inboxes.items() if inbox.keys()}
    assert got == set(cells)


def test_acl_matrix_serve_and_ask(tcp_router: SecureRouter) -> None:
    sessions = {u: tcp_router.session(u) for u in MATRIX_USERS}

    def server(key: str, user: str) -> Callable[[zenoh.Query], None]:
        def answer(query: zenoh.Query) -> None:
            query.reply(f"{R}/{key}", user.encode())

        return answer

    for user, session in sessions.items():
        for key in SERVE_KEYS:
            session.declare_queryable(f"{R}/{key}", server(key, user))

    def answers(session: zenoh.Session, key: str) -> set[bytes]:
        return {r.ok.payload.to_bytes() for r in session.get(f"{R}/{key}", timeout=1.0) if r.ok is not None}

    # Serve: who answers the monitor (allowed to ask everything).
    expected = {k: {u.encode() for u in MATRIX_USERS if k in SERVE_ALLOWED[u]} for k in SERVE_KEYS}
    monitor = tcp_router.session("monitor")
    wait_for(lambda: answers(monitor, "boat/b1/mission") >= expected["boat/b1/mission"], 10, "b1's answer")
    # The answers of users not allowed to serve come from... nobody: sessions of other modules' tests may
    # serve b2's keys (boat-b2 of this module), never as one of these users.
    for key in SERVE_KEYS:
        got = answers(monitor, key) & {u.encode() for u in MATRIX_USERS}
        assert got == expected[key], key
    # Ask: who gets boat-b1's answer (b1/status, b1/mission), from a session of its own (a session answers
    # its own queries locally, without the router).
    for user in MATRIX_USERS:
        session = tcp_router.session(user)
        for key in ("boat/b1/status", "boat/b1/mission"):
            asked = b"boat-b1" in answers(session, key)
            assert asked == (key in ASK_ALLOWED[user]), (user, key)


def test_acl_matrix_tokens(tcp_router: SecureRouter) -> None:
    monitor = tcp_router.session("monitor")

    def alive() -> set[str]:
        replies = monitor.liveliness().get(f"{R}/alive/**", timeout=1.0)
        return {str(r.ok.key_expr)[len(R) + 1 :] for r in replies if r.ok is not None}

    before = alive()
    assert not before & set(TOKEN_KEYS), before
    traffic = tcp_router.session("traffic")
    for user in MATRIX_USERS:
        session = tcp_router.session(user)
        tokens = [session.liveliness().declare_token(f"{R}/{key}") for key in TOKEN_KEYS]
        # Declared after the user's: once it is seen, the user's allowed tokens have had as long.
        tokens.append(traffic.liveliness().declare_token(f"{R}/alive/traffic/sentinel"))
        wanted = TOKEN_ALLOWED[user] | {"alive/traffic/sentinel"}

        def all_seen(wanted: set[str] = wanted) -> set[str] | None:
            got = alive()
            return got if wanted <= got else None

        seen = wait_for(all_seen, 10, f"{user}'s tokens")
        assert seen is not None
        assert seen & set(TOKEN_KEYS) == TOKEN_ALLOWED[user], user
        for token in tokens:
            token.undeclare()  # type: ignore[no-untyped-call]
        wait_for(lambda: not alive() & {*TOKEN_KEYS, "alive/traffic/sentinel"}, 10, f"{user}'s tokens gone")
