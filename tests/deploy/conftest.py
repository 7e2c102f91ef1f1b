"""Fixtures of the deployment tests: network namespaces as hosts, and the fleet topology of compose.yaml on them.

Hosts are Linux network namespaces named ``sfd<pid><random>-<host>`` (unique per run, so parallel runs never
collide). Their ``eth0`` is one end of a veth pair whose other end sits on a bridge ``br0`` inside a
namespace of our own (``sfd...-lan``): the machine's own network namespace, its interfaces and its routes
are never touched (every ``ip`` command runs with ``-n NS``, and veth pairs are created inside the lan
namespace with their peer moved straight into the host namespace). Addresses are 10.77.0.x/24 on that
private bridge only. Everything is removed at teardown (processes of a namespace, then the namespace);
namespaces left by a run that died (its pid is gone) are removed at the next start.

The fleet (:class:`Fleet`, module fixture ``fleet``)::

    10.77.0.2  router    shore Zenoh router, usrpwd + access control (a `sailfleet acl` bundle)
    10.77.0.3  traffic   traffic service (user traffic)
    10.77.0.4  monitor   monitor service (user monitor)
    10.77.0.5  shore     probe: what reaches the shore (user monitor)
    10.77.0.1N boat-bN   onboard router (connects to the shore router as user router) + the boat's own
                         simulator (its sensors and actuators: onboard) + boat service + probe, all on
                         the onboard router at 127.0.0.1

Needs root and iproute2 (``ip``); skipped otherwise, with the reason.
"""

from __future__ import annotations

import contextlib
import json
import os
import re
import secrets
import shutil
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, TypeVar

import pytest

from services import acl as make_acl
from tests.integration.conftest import ServiceProcess, wait_for

__all__ = ["Fleet", "Host", "NsProcess", "Probe", "Topology", "netns_unavailable"]

T = TypeVar("T")
PREFIX = "sfd"
SUBNET = "10.77.0"
R = "sailfleet/@v1"
#: Simulation seconds per wall second in the fleet, and the traffic period in simulation seconds.
SPEED = 5.0
PERIOD_S = 10.0


def netns_unavailable() -> str | None:
    """Why namespace tests cannot run here (None when they can)."""
    if os.geteuid() != 0:
        return "needs root (network namespaces)"
    if shutil.which("ip") is None:
        return "needs iproute2 ('ip'): apt-get install -y iproute2"
    return None


def _ip(*args: str, ns: str | None = None, check: bool = True) -> subprocess.CompletedProcess[str]:
    cmd = ["ip", *(["-n", ns] if ns else []), *args]
    done = subprocess.run(cmd, capture_output=True, text=True, timeout=20, check=False)
    if check and done.returncode != 0:
        raise RuntimeError(f"{' '.join(cmd)}: {done.stderr.strip()}")
    return done


def _namespaces() -> list[str]:
    out = _ip("netns", "list").stdout
    return [line.split()[0] for line in out.splitlines() if line.strip()]


def _delete_namespace(ns: str) -> None:
    # Only processes inside our own namespace: they are ours.
    pids = _ip("netns", "pids", ns, check=False).stdout.split()
    for pid in pids:
        with contextlib.suppress(ProcessLookupError, ValueError):
            os.kill(int(pid), signal.SIGKILL)
    _ip("netns", "del", ns, check=False)


def _remove_stale() -> None:
    """Namespaces of earlier runs whose process is gone (a crashed or killed test run)."""
    for ns in _namespaces():
        found = re.fullmatch(rf"{PREFIX}(\d+)x[0-9a-f]+-.+", ns)
        if found is None:
            continue
        try:
            os.kill(int(found.group(1)), 0)
        except ProcessLookupError:
            _delete_namespace(ns)
        except PermissionError:
            pass


@dataclass
class Host:
    name: str
    ns: str
    address: str


class Topology:
    """Namespaces on a private bridge (module docstring). ``with Topology() as topo: topo.add_host(...)``."""

    def __init__(self) -> None:
        self.run = f"{PREFIX}{os.getpid()}x{secrets.token_hex(2)}"
        self.lan = f"{self.run}-lan"
        self.hosts: dict[str, Host] = {}
        self._created: list[str] = []

    def __enter__(self) -> Topology:
        _remove_stale()
        _ip("netns", "add", self.lan)
        self._created.append(self.lan)
        _ip("link", "set", "lo", "up", ns=self.lan)
        _ip("link", "add", "br0", "type", "bridge", ns=self.lan)
        _ip("link", "set", "br0", "up", ns=self.lan)
        return self

    def __exit__(self, *exc: object) -> None:
        self.destroy()

    def add_host(self, name: str, octet: int) -> Host:
        ns = f"{self.run}-{name}"
        _ip("netns", "add", ns)
        self._created.append(ns)
        _ip("link", "set", "lo", "up", ns=ns)
        port = f"v{octet}"
        # Created inside the lan namespace, its peer moved into the host namespace at once.
        _ip("link", "add", port, "type", "veth", "peer", "name", "eth0", "netns", ns, ns=self.lan)
        _ip("link", "set", port, "master", "br0", ns=self.lan)
        _ip("link", "set", port, "up", ns=self.lan)
        address = f"{SUBNET}.{octet}"
        _ip("addr", "add", f"{address}/24", "dev", "eth0", ns=ns)
        _ip("link", "set", "eth0", "up", ns=ns)
        host = Host(name, ns, address)
        self.hosts[name] = host
        return host

    def cut(self, name: str) -> None:
        """Take the host's only link down (its processes keep running, its loopback keeps working)."""
        _ip("link", "set", "eth0", "down", ns=self.hosts[name].ns)

    def restore(self, name: str) -> None:
        _ip("link", "set", "eth0", "up", ns=self.hosts[name].ns)

    def destroy(self) -> None:
        for ns in reversed(self._created):
            _delete_namespace(ns)
        self._created.clear()

    def exists(self) -> list[str]:
        """Our namespaces that still exist."""
        return [ns for ns in _namespaces() if ns.startswith(self.run + "-")]


class NsProcess(ServiceProcess):
    """``ip netns exec NS python -m MODULE ARGS`` with its output collected (see ServiceProcess)."""

    def __init__(self, host: Host, module: str, *args: str) -> None:
        super().__init__(module, *args)
        self.host = host
        self.started_wall = 0.0

    def start(self) -> NsProcess:
        self.lines.clear()
        self.started_at = time.monotonic()
        self.started_wall = time.time()
        self.proc = subprocess.Popen(
            ["ip", "netns", "exec", self.host.ns, sys.executable, "-m", self.module, *self.args],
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


class Probe(NsProcess):
    """A ``tests.deploy.probe`` process; :meth:`events` parses its JSON lines."""

    def events(self, suffix: str = "", *, since: float = 0.0, boat: str | None = None) -> list[dict[str, Any]]:
        lines = self.lines_now()
        out = []
        for line in lines:
            if not line.startswith("{"):
                continue
            event = json.loads(line)
            key = event["k"]
            if event["w"] >= since and key.endswith(suffix) and (boat is None or f"/boat/{boat}/" in key):
                out.append(event)
        return out


@dataclass
class Fleet:
    """The running topology: hosts, processes, probes, and how to restart each service."""

    topo: Topology
    tmp: Path
    boats: tuple[str, ...]
    passwords: dict[str, str]
    bundle: dict[str, Path]
    procs: dict[str, NsProcess] = field(default_factory=dict)
    probes: dict[str, Probe] = field(default_factory=dict)
    up_s: float = float("nan")

    @property
    def voyage_db(self) -> Path:
        """The monitor's recording (``--db``)."""
        return self.tmp / "voyage.sqlite"

    @property
    def router_endpoint(self) -> str:
        return f"tcp/{self.topo.hosts['router'].address}:7447"

    def start(self, name: str) -> NsProcess:
        """(Re)start the process ``name`` with its original command line."""
        old = self.procs[name]
        new = NsProcess(old.host, old.module, *old.args)
        self.procs[name] = new
        return new.start()

    def report(self, tail: int = 8) -> str:
        """The last lines of every process (for failure messages)."""
        parts = []
        for name, proc in [*self.procs.items(), *self.probes.items()]:
            lines = proc.lines_now()
            state = "running" if proc.running else f"exited {proc.proc.returncode if proc.proc else '?'}"
            parts.append(f"--- {name} ({state}, {len(lines)} lines)\n" + "\n".join(lines[-tail:]))
        return "\n".join(parts)

    def wait(self, condition: Callable[[], T | None], timeout_s: float, what: str) -> T:
        """wait_for (until ``condition()`` is truthy, returned), failing with the tail of every process's output."""
        try:
            value = wait_for(condition, timeout_s, what, interval_s=0.2)
        except pytest.fail.Exception:
            pytest.fail(f"timed out after {timeout_s:g} s waiting for {what}\n{self.report()}")
        assert value is not None
        return value

    def verdict_seen_by_all(self, since: float) -> dict[str, float] | None:
        """Wall time of the first verdict after ``since`` at each boat (its onboard probe), or None."""
        first: dict[str, float] = {}
        for b in self.boats:
            events = self.probes[b].events("/safety", since=since)
            if not events:
                return None
            first[b] = events[0]["w"]
        return first

    def statuses(self, where: str, boat: str, since: float = 0.0) -> list[dict[str, Any]]:
        return self.probes[where].events("/status", since=since, boat=boat)


def _scenario(boat: str, index: int) -> str:
    east = 5000.0 * index  # boats far apart: their verdicts are "normal" (proven safe even with v_max boxes)
    return f"""# one boat of the deployment test fleet: its simulator runs onboard
name = "deploy_{boat}"
origin = {{ lat_deg = 48.25, lon_deg = -4.95 }}
duration_s = 36000.0
sensor_rate_hz = 2.0
seed = {index + 1}

[wind]
from_deg = 0.0
speed_mps = 5.0
gust_sigma_mps = 0.2
gust_tau_s = 30.0
direction_sigma_deg = 1.0
direction_tau_s = 600.0

[noise]
gps_sigma_m = 0.5
compass_sigma_deg = 0.5
vane_sigma_deg = 1.0

[ais]
fleet_position_period_s = 10.0
fleet_static_period_s = 60.0
traffic_position_period_s = 5.0
traffic_static_period_s = 60.0

[[boats]]
id = "{boat}"
mmsi = {227950000 + index}
start = {{ at = {{ east_m = {east}, north_m = 0.0 }}, heading_deg = 90.0, speed_mps = 1.5 }}
waypoints = [{{ east_m = {east}, north_m = 0.0 }}, {{ east_m = {east + 50.0}, north_m = 0.0 }}, \
{{ east_m = {east + 50.0}, north_m = -400.0 }}, {{ east_m = {east + 450.0}, north_m = -400.0 }}]
"""


def _onboard_router_config(fleet: Fleet, boat: str, path: Path, shore: str) -> Path:
    """The onboard router of ``boat``, as generated (``make_acl.onboard_router_config``): it logs in to the
    shore router as ``boat-{boat}`` (the boat's own principal), its local services log in with a dictionary of
    this boat's users only, it listens on the boat's loopback only; its link to the shore (eth0) is trusted
    as a router link (``uplink_interfaces``: the shore presents no user name to the connector)."""
    # The generated onboard dictionary plus the test's observer (the onboard probe logs in as monitor).
    dictionary = path.with_suffix(".credentials.txt")
    observer = f"monitor:{fleet.passwords['monitor']}\n"
    dictionary.write_text(fleet.bundle[f"onboard-credentials/{boat}"].read_text() + observer)
    config = make_acl.onboard_router_config(
        "sailfleet", boat, fleet.passwords[f"boat-{boat}"], shore=[shore], dictionary_file=str(dictionary), sim=True
    )
    path.write_text(json.dumps(config, indent=2))
    return path


@contextlib.contextmanager
def running_fleet(tmp: Path, boats: tuple[str, ...] = ("b1", "b2"), *, monitor: bool = True) -> Iterator[Fleet]:
    """Build the namespaces, start every service, wait until verdicts reach every boat; tear all down."""
    with Topology() as topo:
        passwords = make_acl.random_passwords(make_acl.usernames(boats, sim=True))
        shore_ip = f"{SUBNET}.2"
        bundle = make_acl.write_bundle(
            tmp / "acl", boats, passwords, router_host=shore_ip, listen_host=shore_ip, variants=["tcp"], sim=True
        )
        fleet = Fleet(topo, tmp, boats, passwords, bundle)
        try:
            _start_fleet(fleet, monitor=monitor)
            yield fleet
        finally:
            for proc in [*fleet.probes.values(), *fleet.procs.values()]:
                proc.terminate_quietly()


def _start_fleet(fleet: Fleet, *, monitor: bool) -> None:
    topo, tmp, bundle = fleet.topo, fleet.tmp, fleet.bundle
    router = topo.add_host("router", 2)
    traffic = topo.add_host("traffic", 3)
    shore = topo.add_host("shore", 5)
    mon = topo.add_host("monitor", 4) if monitor else None
    endpoint = fleet.router_endpoint

    def add(name: str, proc: NsProcess) -> NsProcess:
        fleet.procs[name] = proc
        return proc.start()

    add("router", NsProcess(router, "services.router", "--config", str(bundle["router-tcp"])))
    # An onboard router started while the shore router is not yet listening never connects to it later:
    # `sailfleet router` forces connect/timeout_ms 0 ("try once"; -1 would retry in the background). So the
    # shore router first (docs/deploy.md; the fix belongs in services/router).
    fleet.procs["router"].wait_for_line(r"router listening on", timeout_s=60)
    fleet.probes["shore"] = Probe(
        shore,
        "tests.deploy.probe",
        "--connect",
        endpoint,
        "--zenoh-config",
        str(bundle["tcp/monitor"]),
        "--key",
        f"{R}/boat/*/status",
        "--key",
        f"{R}/boat/*/safety",
    )
    fleet.probes["shore"].start()
    # The same statuses through a recovering subscriber (as the monitor's recorder subscribes).
    fleet.probes["shore-recover"] = Probe(
        shore,
        "tests.deploy.probe",
        "--connect",
        endpoint,
        "--zenoh-config",
        str(bundle["tcp/monitor"]),
        "--recover",
        "--key",
        f"{R}/boat/*/status",
    )
    fleet.probes["shore-recover"].start()
    common = ["--connect", endpoint, "--connect-wait-s", "120"]
    add(
        "traffic",
        NsProcess(
            traffic,
            "services.traffic",
            *common,
            "--zenoh-config",
            str(bundle["tcp/traffic"]),
            "--period-s",
            str(PERIOD_S),
            "--horizon-s",
            "60",
            "--anchor-s",
            "60",
        ),
    )
    if mon is not None:
        add(
            "monitor",
            NsProcess(
                mon,
                "services.monitor",
                *common,
                "--zenoh-config",
                str(bundle["tcp/monitor"]),
                "--http",
                "127.0.0.1:0",
                "--db",
                str(fleet.voyage_db),
            ),
        )
    for index, b in enumerate(fleet.boats):
        host = topo.add_host(f"boat-{b}", 11 + index)
        scenario = tmp / f"{b}.toml"
        scenario.write_text(_scenario(b, index))
        onboard = _onboard_router_config(fleet, b, tmp / f"onboard-{b}.json5", endpoint)
        local = ["--connect", "tcp/127.0.0.1:7447", "--connect-wait-s", "120"]
        add(f"router-{b}", NsProcess(host, "services.router", "--config", str(onboard)))
        fleet.probes[b] = Probe(
            host,
            "tests.deploy.probe",
            "--connect",
            "tcp/127.0.0.1:7447",
            "--zenoh-config",
            str(bundle["tcp/monitor"]),
            *(arg for topic in ("command", "status", "safety") for arg in ("--key", f"{R}/boat/{b}/{topic}")),
        )
        fleet.probes[b].start()
        add(
            f"sim-{b}",
            NsProcess(
                host,
                "services.sim",
                *local,
                "--zenoh-config",
                str(bundle["tcp/sim"]),
                "--scenario",
                str(scenario),
                "--speed",
                str(SPEED),
                "--command-timeout-s",
                "20",
                "--progress-s",
                "30",
            ),
        )
        add(
            f"boat-{b}",
            NsProcess(
                host,
                "services.boat",
                *local,
                "--zenoh-config",
                str(bundle[f"tcp/boat-{b}"]),
                "--id",
                b,
                "--scenario",
                str(scenario),
                "--state-dir",
                str(tmp / f"state-{b}"),
                "--no-fsync",
                "--require-verdicts",
                "--stale-verdict-policy",
                "anchor",
                "--progress-s",
                "30",
            ),
        )
    started = time.time()
    first = fleet.wait(
        lambda: fleet.verdict_seen_by_all(started), float(os.environ.get("SFD_UP_S", "90")), "a verdict at every boat"
    )
    fleet.wait(lambda: all(fleet.statuses("shore", b) for b in fleet.boats), 30, "every boat's status ashore")
    fleet.up_s = max(first.values()) - started


@pytest.fixture(scope="module")
def fleet(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Fleet]:
    reason = netns_unavailable()
    if reason:
        pytest.skip(reason)
    with running_fleet(tmp_path_factory.mktemp("fleet")) as running:
        yield running


@pytest.fixture
def topology() -> Iterator[Topology]:
    reason = netns_unavailable()
    if reason:
        pytest.skip(reason)
    with Topology() as topo:
        yield topo
