"""The fleet as containers (deploy/Containerfile) with podman, on the namespace topology: `make test-deploy` only.

Runs only with ``SAILFLEET_DEPLOY_TESTS=1`` (slow: a debootstrap base image, a podman build with pip, then
the services), as root with podman, runc and debootstrap installed. Following docs/messaging.md §8 and
docs/deploy.md §6: ``CONTAINERS_CONF`` points to a config of our own with ``runtime = "runc"`` and raised
``default_ulimits``; no registry is used (the base image is ``debootstrap --variant=minbase bookworm`` piped
into ``podman import``); ``podman build --network host`` (no podman bridge: it would change the machine's own network
namespace); each container joins one of our namespaces with ``--network ns:/run/netns/NAME``.

Cleans up its containers, the test image and the namespaces; the base image is kept as a cache
(``SAILFLEET_DEPLOY_CLEAN_BASE=1`` removes it too).
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import time
import tomllib
from collections.abc import Iterator
from pathlib import Path

import pytest

from services import acl as make_acl
from tests.deploy.conftest import Probe, R, Topology, netns_unavailable
from tests.integration.conftest import ROOT, poll

# The first test also builds the base image (debootstrap, up to 20 minutes: the subprocess timeouts below) and
# the image: beyond the suite's default 300 s per test on a loaded machine (measured: 5 min was not enough).
pytestmark = [pytest.mark.slow, pytest.mark.timeout(2400)]

BASE_IMAGE = "localhost/sailfleet-base:bookworm"
_CONTAINERS_CONF = """[containers]
default_ulimits = ["nofile=20000:20000", "nproc=20000:20000"]

[engine]
runtime = "runc"
"""


def _unavailable() -> str | None:
    if os.environ.get("SAILFLEET_DEPLOY_TESTS") != "1":
        return "container tests run only with SAILFLEET_DEPLOY_TESTS=1 (make test-deploy)"
    reason = netns_unavailable()
    if reason:
        return reason
    missing = [tool for tool in ("podman", "runc", "debootstrap") if shutil.which(tool) is None]
    if missing:
        return f"needs {', '.join(missing)}: apt-get install -y podman runc debootstrap"
    return None


class Podman:
    def __init__(self, conf: Path) -> None:
        self.env = {**os.environ, "CONTAINERS_CONF": str(conf)}
        self.containers: list[str] = []

    def run(self, *args: str, timeout_s: float = 120.0, check: bool = True) -> subprocess.CompletedProcess[str]:
        done = subprocess.run(
            ["podman", *args], capture_output=True, text=True, env=self.env, timeout=timeout_s, check=False
        )
        if check and done.returncode != 0:
            pytest.fail(
                f"podman {' '.join(args)} failed ({done.returncode}):\n{done.stdout[-3000:]}{done.stderr[-3000:]}"
            )
        return done

    def start(self, name: str, ns: str, image: str, *args: str, volume: Path) -> None:
        self.containers.append(name)
        self.run(
            "run", "-d", "--name", name, "--network", f"ns:/run/netns/{ns}",
            "-v", f"{volume}:/run/sailfleet:ro", image, *args,
        )  # fmt: skip

    def logs(self, name: str) -> str:
        return self.run("logs", name, check=False).stdout[-2000:]

    def cleanup(self) -> None:
        """Remove our containers; retried, because `rm -f` of a container that is exiting at that moment can
        fail, and a container left behind would take the next run's name."""
        for _ in range(5):
            listed = self.run("ps", "-a", "--format", "{{.Names}}", check=False).stdout.split()
            left = [name for name in self.containers if name in listed]
            if not left:
                break
            self.run("rm", "-f", "-t", "2", *left, check=False)
        self.containers.clear()


def _base_image(podman: Podman, tmp: Path) -> None:
    if podman.run("image", "exists", BASE_IMAGE, check=False).returncode == 0:
        return
    rootfs = tmp / "rootfs"
    subprocess.run(
        ["debootstrap", "--variant=minbase", "--include=python3,python3-venv", "bookworm", str(rootfs),
         "http://deb.debian.org/debian"],
        check=True, capture_output=True, timeout=1200,
    )  # fmt: skip
    with subprocess.Popen(["tar", "-C", str(rootfs), "-c", "."], stdout=subprocess.PIPE) as tar:
        # The context manager closes our end of the pipe (an unclosed one fails the run under -W error).
        subprocess.run(["podman", "import", "-", BASE_IMAGE], stdin=tar.stdout, env=podman.env, check=True, timeout=600)
    assert tar.returncode == 0
    shutil.rmtree(rootfs, ignore_errors=True)


@pytest.fixture(scope="module")
def podman(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Podman]:
    reason = _unavailable()
    if reason:
        pytest.skip(reason)
    tmp = tmp_path_factory.mktemp("podman")
    conf = tmp / "containers.conf"
    conf.write_text(_CONTAINERS_CONF)
    pod = Podman(conf)
    try:
        yield pod
    finally:
        pod.cleanup()
        if os.environ.get("SAILFLEET_DEPLOY_CLEAN_BASE") == "1":
            pod.run("rmi", "-f", BASE_IMAGE, check=False)


@pytest.fixture(scope="module")
def image(podman: Podman, tmp_path_factory: pytest.TempPathFactory) -> Iterator[str]:
    _base_image(podman, tmp_path_factory.mktemp("base"))
    tag = f"localhost/sailfleet:test-{os.getpid()}"
    started = time.monotonic()
    # The wheels come through this host's own pip (its index and certificates), the build needs no network.
    # The same list the Containerfile installs: pyproject.toml's [project] dependencies.
    wheels = tmp_path_factory.mktemp("wheels")
    with (ROOT / "pyproject.toml").open("rb") as f:
        dependencies = tomllib.load(f)["project"]["dependencies"]
    subprocess.run(
        [sys.executable, "-m", "pip", "download", "-q", "-d", str(wheels),
         "-c", str(ROOT / "deploy" / "constraints.txt"), *dependencies],
        check=True, capture_output=True, timeout=600,
    )  # fmt: skip
    podman.run(
        "build", "--network", "host", "-v", f"{wheels}:/wheels:ro", "-f", str(ROOT / "deploy" / "Containerfile"),
        "--build-arg", f"BASE={BASE_IMAGE}", "-t", tag, str(ROOT),
        timeout_s=1500,
    )  # fmt: skip
    print(f"[deploy] podman build: {time.monotonic() - started:.1f} s")
    try:
        yield tag
    finally:
        podman.run("rmi", "-f", tag, check=False)


def test_image_runs_every_subcommand(podman: Podman, image: str) -> None:
    # bridge imports pyserial, signalk and the bridge's Signal K link websockets: the image has every dependency.
    for sub in ("router", "boat", "sim", "traffic", "monitor", "bridge", "signalk", "acl"):
        done = podman.run("run", "--rm", "--network", "none", image, sub, "--help")
        assert f"sailfleet {sub}" in done.stdout, done.stdout
    podman.run("run", "--rm", "--network", "none", "--entrypoint", "/opt/sailfleet/bin/python", image, "-c",
               "import serial, websockets, zenoh")  # fmt: skip
    # The demo credentials are not baked into the image (mount the dictionary at run time).
    done = podman.run("run", "--rm", "--network", "none", "--entrypoint", "ls", image, "deploy/zenoh/acl", check=False)
    assert "credentials.txt" not in done.stdout
    assert "router.json5" in done.stdout


def test_fleet_in_containers_on_the_namespace_topology(podman: Podman, image: str, tmp_path: Path) -> None:
    boats = ("reach", "run", "beat")  # deploy/scenarios/three_boats.toml
    shore_ip = "10.77.0.2"
    passwords = make_acl.random_passwords(make_acl.usernames(boats, sim=True))
    acl = tmp_path / "acl"
    make_acl.write_bundle(
        acl, boats, passwords, router_host=shore_ip, listen_host=shore_ip, variants=["tcp"],
        dictionary_file="/run/sailfleet/credentials.txt", sim=True,
    )  # fmt: skip
    for path in [acl, *acl.rglob("*")]:
        os.chown(path, 7447, 7447)  # the image's service user
    with Topology() as topo:
        hosts = {name: topo.add_host(name, octet) for name, octet in (("router", 2), ("traffic", 3), ("sim", 6))}
        for i, b in enumerate(boats):
            hosts[b] = topo.add_host(f"boat-{b}", 11 + i)
        probe_host = topo.add_host("shore", 5)
        run = topo.run
        endpoint = f"tcp/{shore_ip}:7447"
        client = ["--connect", endpoint]
        podman.start(f"{run}-router", hosts["router"].ns, image, "router", "--config", "/run/sailfleet/router.json5",
                     volume=acl)  # fmt: skip
        podman.start(f"{run}-traffic", hosts["traffic"].ns, image, "traffic", *client,
                     "--zenoh-config", "/run/sailfleet/clients/traffic.json5", "--period-s", "10",
                     volume=acl)  # fmt: skip
        podman.start(f"{run}-sim", hosts["sim"].ns, image, "sim", *client,
                     "--zenoh-config", "/run/sailfleet/clients/sim.json5",
                     "--scenario", "deploy/scenarios/three_boats.toml", "--speed", "5", volume=acl)  # fmt: skip
        for b in boats:
            podman.start(f"{run}-boat-{b}", hosts[b].ns, image, "boat", *client, "--id", b,
                         "--zenoh-config", f"/run/sailfleet/clients/boat-{b}.json5",
                         "--scenario", "deploy/scenarios/three_boats.toml", "--require-verdicts",
                         volume=acl)  # fmt: skip
        probe = Probe(probe_host, "tests.deploy.probe", "--connect", endpoint, "--zenoh-config",
                      str(acl / "clients" / "monitor.json5"), "--key", f"{R}/boat/*/status",
                      "--key", f"{R}/boat/*/safety")  # fmt: skip
        probe.start()
        try:
            started = time.monotonic()

            def seen() -> set[tuple[str, str]]:
                return {(e["k"].split("/")[3], e["k"].rsplit("/", 1)[1]) for e in probe.events()}

            def all_seen() -> bool:
                return all((b, topic) in seen() for b in boats for topic in ("status", "safety"))

            if poll(all_seen, 120.0, interval_s=0.5) is None:
                logs = "\n".join(f"--- {name}\n{podman.logs(name)}" for name in podman.containers)
                pytest.fail(f"containers: not every boat's status and verdict seen ({sorted(seen())}):\n{logs}")
            print(f"[deploy] containers: statuses and verdicts of {len(boats)} boats after "
                  f"{time.monotonic() - started:.1f} s")  # fmt: skip
        finally:
            probe.terminate_quietly()
            podman.cleanup()
