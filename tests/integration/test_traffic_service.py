"""The traffic service as a process on real Zenoh: bad input of every kind, UDP, shards and a replica stopping."""

from __future__ import annotations

import itertools
import signal
import socket
import threading
from collections.abc import Callable

import pytest

from common.keys import KeySpace
from common.messages import BoatStatus, ContactSnapshot, SafetyVerdict, decode, encode
from common.traffic import shard_of
from services.bus.base import TEXT, Sample
from services.bus.zenoh_bus import ZenohBus
from tests.integration.conftest import ROOT, RouterProcess, ServiceProcess, publish_until, wait_for
from tests.unit.test_traffic_engine import ais, status

DATA = ROOT / "tests" / "data" / "ais"
CORPUS = sorted(p for p in DATA.iterdir() if p.suffix in {".log", ".aivdm", ".txt"})


def _udp_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        port: int = s.getsockname()[1]
        return port


class Listener:
    """Collects verdicts and snapshots of one prefix."""

    def __init__(self, bus: ZenohBus, keys: KeySpace) -> None:
        self.verdicts: list[SafetyVerdict] = []
        self.snapshots: list[ContactSnapshot] = []
        self._lock = threading.Lock()
        bus.subscribe(keys.all_boats("safety"), self._on_verdict)
        bus.subscribe(keys.contacts(), self._on_snapshot)

    def _on_verdict(self, sample: Sample) -> None:
        with self._lock:
            self.verdicts.append(decode(SafetyVerdict, sample.payload))

    def _on_snapshot(self, sample: Sample) -> None:
        with self._lock:
            self.snapshots.append(decode(ContactSnapshot, sample.payload))

    def cycled_since(self, t: float) -> Callable[[], bool]:
        def check() -> bool:
            with self._lock:
                return bool(self.snapshots) and self.snapshots[-1].t >= t

        return check

    def of(self, boat_id: str) -> list[SafetyVerdict]:
        with self._lock:
            return [v for v in self.verdicts if v.boat_id == boat_id]


def test_bad_input_over_zenoh_and_udp_never_stops_the_service(
    router: RouterProcess, start_service: Callable[..., ServiceProcess], zenoh_bus: Callable[[], ZenohBus]
) -> None:
    keys = KeySpace("bad")
    udp = _udp_port()
    svc = start_service(
        "services.traffic", "--connect", router.endpoint, "--prefix", "bad", "--udp-port", str(udp),
        "--warmup-s", "0", "--period-s", "10",
    )  # fmt: skip
    svc.wait_for_line("traffic service .* up", timeout_s=30.0)
    bus = zenoh_bus()
    got = Listener(bus, keys)
    # The time base starts with a boat's status (at sea: UNIX time).
    t0 = 1.7e9
    publish_until(bus, keys.status("b1"), encode(status(t0)), lambda: got.of("b1"), timeout_s=20.0)
    # Every recorded file, malformed lines included, over Zenoh (in chunks) and over UDP (one datagram each).
    sent = 0
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as sock:
        for path in CORPUS:
            lines = path.read_bytes().splitlines()
            for i in range(0, len(lines), 50):
                bus.publish(keys.ais_nmea(path.stem.replace(".", "_")), b"\r\n".join(lines[i : i + 50]), encoding=TEXT)
            for line in lines:
                sock.sendto(line + b"\r\n", ("127.0.0.1", udp))
                sent += 1
    # Garbage of other kinds: binary, an oversized datagram, a status that is not JSON, nonsense values.
    bus.publish(keys.ais_nmea("junk"), bytes(range(256)) * 10, encoding=TEXT)
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as sock:
        sock.sendto(b"!AIVDM," * 9000, ("127.0.0.1", udp))
    bus.publish(keys.status("b1"), b"{not json")
    bus.publish(keys.status("b1"), encode(status(t0 + 1.0, 50_000.0, 0.0)))  # 50 km in one second
    # A contact near our boat that stops reporting: heard, then stale, then dropped.
    bus.publish(keys.ais_nmea("rx"), ais(228000009, 2000.0, 2000.0, 0.0, 3.0, t0).encode(), encoding=TEXT)
    for k in range(1, 100):
        t = t0 + 10.0 * k
        bus.publish(keys.status("b1"), encode(status(t)))
        if got.snapshots and got.snapshots[-1].t >= t0 + 700.0:
            break
        wait_for(got.cycled_since(t - 10.0), 20.0, f"a cycle near t={t}")
    assert svc.running, svc.output()
    ages = {s.t: [c.age_s for c in s.contacts if c.mmsi == 228000009] for s in got.snapshots}
    heard = [t for t, a in ages.items() if a]
    assert heard, "the contact was never in a snapshot"
    assert max(a for t in heard for a in ages[t]) > 360.0  # kept while stale (maximal box) ...
    assert not ages[max(ages)]  # ... and dropped after 10 minutes
    assert svc.stop(signal.SIGINT) == 0
    out = svc.output()
    assert "bad BoatStatus" in out
    assert "implausible BoatStatus" in out
    assert "failed cycle" not in out
    assert "'bad_checksum'" in out  # the decoder's counters are logged at exit
    assert sent > 3000


@pytest.mark.slow
def test_two_replicas_split_the_fleet_and_a_stopped_one_is_noticed(
    router: RouterProcess, start_service: Callable[..., ServiceProcess], zenoh_bus: Callable[[], ZenohBus]
) -> None:
    keys = KeySpace("shards")
    scenario = str(ROOT / "deploy" / "scenarios" / "three_boats.toml")
    common = ["--connect", router.endpoint, "--prefix", "shards"]
    bus = zenoh_bus()
    got = Listener(bus, keys)
    modes: dict[str, list[tuple[float, str]]] = {}
    lock = threading.Lock()

    def on_status(sample: Sample) -> None:
        st = decode(BoatStatus, sample.payload)
        with lock:
            modes.setdefault(st.boat_id, []).append((st.t, st.mode))

    bus.subscribe(keys.all_boats("status"), on_status)
    boats = start_service("services.boat", "--all-boats", "--scenario", scenario, "--require-verdicts", *common)
    replicas = [start_service("services.traffic", "--shard", f"{i}/2", *common) for i in range(2)]
    boats.wait_for_line("boat service up", timeout_s=30.0)
    for r in replicas:
        r.wait_for_line("traffic service .* up", timeout_s=30.0)
    sim = start_service("services.sim", "--scenario", scenario, "--speed", "20", "--duration", "900", *common)
    ids = ["reach", "run", "beat"]
    served = {b: shard_of(b, 2) for b in ids}
    assert set(served.values()) == {0, 1}
    wait_for(lambda: all(len(got.of(b)) >= 3 for b in ids), 60.0, "three verdicts for every boat")
    # Exactly one replica per boat: one verdict per period, never two for the same cycle.
    for b in ids:
        times = sorted(v.t for v in got.of(b))
        assert all(t2 - t1 > 30.0 for t1, t2 in itertools.pairwise(times)), (b, times)
    # Stop the replica of shard 1: its boats get no verdict any more and fall back (anchor), the others go on.
    replicas[1].stop(signal.SIGINT)
    replicas[0].wait_for_line("replica shard-1-of-2 stopped", timeout_s=10.0)
    stopped_at = max(v.t for b in ids for v in got.of(b))
    orphans = [b for b in ids if served[b] == 1]
    kept = [b for b in ids if served[b] == 0]

    def fallen_back() -> bool:
        with lock:
            return all(any(t > stopped_at + 150.0 and m == "anchor" for t, m in modes.get(b, [])) for b in orphans)

    wait_for(fallen_back, 40.0, "the orphaned boats anchoring by their stale-verdict policy")
    for b in orphans:
        assert max(v.t for v in got.of(b)) <= stopped_at + 1.0
    for b in kept:
        assert max(v.t for v in got.of(b)) > stopped_at + 60.0
    sim.stop(signal.SIGINT)
    assert replicas[0].stop(signal.SIGINT) == 0
