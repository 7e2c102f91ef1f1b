"""The traffic service's cycle at fleet scale, and its AIS ingest through Zenoh.

Rows:

1. The cycle for 1,000 boats and 10,000 AIS contacts (statuses, missions and wind known; the NMEA of every
   contact ingested), three times: the *worst case* (every boat among the contacts: all anchor, none proven,
   every anchor and escape proof runs; target <= 1 s); the *typical* cycle of issue 14 §3, "a few boats near
   traffic" (20 boats among the contacts, the other 980 in open water east of them, spread as a fleet at sea
   is: a jittered grid 20 km apart, so that no two of them can meet within the 600 s horizon; target <= 3x
   the kernel); and a *dense open-water fleet* (20 boats among the contacts, 980 at random over 200 km x
   200 km, about 6 km apart: some 280 of them must evade or anchor because of each other, so it is no "few
   boats near traffic"; reported against the same target). Rows: boxes and proofs (wall
   and CPU), end to end (AIS ingest, boxes, proofs, verdicts and snapshot encoded), and the cycle's memory
   high-water mark (tracemalloc peak, numpy buffers included, on a fresh engine with the same inputs; and the
   process's resident-set high-water mark, ``ru_maxrss``, before and after the first timed cycle). The
   cycle is timed as the baseline is: the best of three runs, each on a fresh engine fed the same inputs.
   Baseline: the raw :func:`common.collision.collision_free` of the same pairs measured in the same run
   (every boat's line box against every contact and boat, one window, k = 1), with no pre-filter, dates,
   frames or plans.
2. Sustained AIS ingest through Zenoh: a publisher process puts NMEA chunks (the simulator's way: one
   sample per tick holding many sentences) through a router to a traffic service's ingest path (queue,
   time stamping, contact table), sentences/s. Target >= 50,000/s. Baseline: the same sentences decoded
   by :meth:`common.ais.ContactTable.ingest_lines` in this process, no bus.

Run: ``python -m tests.bench bench_traffic`` (< 60 s on the team's 2-core machine).
"""

from __future__ import annotations

import math
import resource
import signal
import subprocess
import sys
import threading
import time
import tracemalloc
from collections.abc import Callable

import numpy as np

from common.ais import ContactTable
from common.ais.encode import NmeaEncoder, VesselFix, VesselIdentity
from common.ais.time_stamp import fix_second, resolve_second
from common.collision import collision_free
from common.geodesy import lonlat_from_enu
from common.keys import KeySpace
from common.messages import BoatStatus, Mission, Waypoint, encode
from common.traffic import EngineParams, TrafficEngine
from services.bus.zenoh_bus import ZenohBus, zenoh_config
from services.runtime import collector_paused, keep_freed_memory
from services.traffic.inputs import AisQueue
from services.traffic.service import ingest_resolved
from tests.bench.harness import Row, best_time_s

__all__ = ["run"]

ORIGIN = (math.radians(-4.95), math.radians(48.25))
N_BOATS = 1000
N_CONTACTS = 10_000
AREA_M = 50_000.0  # boats and contacts spread over 50 km x 50 km (one frame: within cluster_m of its centre)
N_NEAR = 20  # the typical cycle: this many boats among the contacts, the others far from them
# The typical cycle's open-water fleet: a grid this far apart (jittered by +-1 km), out of each other's reach at
# the top speed 1.6 w + 1.0 (9 m/s in the bench's 5 m/s of wind; at 15 km apart they reach each other).
SPREAD_M = 20_000.0
WORST_TARGET_S = 1.0
TYPICAL_RATIO = 3.0
INGEST_TARGET = 50_000.0
CYCLE_RUNS = 3


def _latlon(xy: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    ll = lonlat_from_enu(ORIGIN, xy)
    return np.degrees(ll[..., 1]), np.degrees(ll[..., 0])


def _fleet(rng: np.random.Generator, kind: str = "worst") -> tuple[list[BoatStatus], list[Mission]]:
    """``worst``: every boat among the contacts (all anchor); ``typical``: ``N_NEAR`` boats among them, the
    others spread over 200 km x 200 km of open water east of them (their own group frames, no contact within
    reach, a few fleet boats near each: the dense open-water fleet); ``spread``: ``N_NEAR`` boats among them,
    the others on a grid ``SPREAD_M`` apart (+-1 km) east of them, starting 100 km from the traffic's centre
    (no fleet boat within reach of another or of a contact)."""
    start = rng.uniform(-AREA_M / 2, AREA_M / 2, (N_BOATS, 2))
    if kind == "spread":
        n = N_BOATS - N_NEAR
        side = math.ceil(math.sqrt(n))
        ij = np.stack([np.arange(n) // side, np.arange(n) % side], axis=1).astype(np.float64)
        grid = np.array([100_000.0, -SPREAD_M * (side - 1) / 2]) + SPREAD_M * ij
        start[N_NEAR:] = grid + rng.uniform(-1000.0, 1000.0, (n, 2))
    if kind == "typical":
        # Open water east of the traffic: 200 km x 200 km, boats about 6 km apart.
        start[N_NEAR:] = rng.uniform((60_000.0, -100_000.0), (260_000.0, 100_000.0), (N_BOATS - N_NEAR, 2))
    course = rng.uniform(0, 2 * math.pi, N_BOATS)
    end = start + 3000.0 * np.stack([np.cos(course), np.sin(course)], axis=1)
    lat0, lon0 = _latlon(start)
    lat1, lon1 = _latlon(end)
    statuses, missions = [], []
    for i in range(N_BOATS):
        cog = float((90.0 - math.degrees(course[i])) % 360.0)
        statuses.append(
            BoatStatus(
                boat_id=f"b{i}",
                mmsi=None,
                t=1000.0,
                lat_deg=float(lat0[i]),
                lon_deg=float(lon0[i]),
                heading_deg=cog,
                sog_mps=4.0,
                cog_deg=cog,
                mode="follow",
                leg_index=0,
                cross_track_m=0.0,
                tack=1,
                anchor_until=None,
            )
        )
        missions.append(
            Mission(
                boat_id=f"b{i}",
                mission_id="m",
                waypoints=(
                    Waypoint(lat_deg=float(lat0[i]), lon_deg=float(lon0[i])),
                    Waypoint(lat_deg=float(lat1[i]), lon_deg=float(lon1[i])),
                ),
            )
        )
    return statuses, missions


def _nmea(rng: np.random.Generator, t_s: float) -> list[bytes]:
    xy = rng.uniform(-AREA_M / 2, AREA_M / 2, (N_CONTACTS, 2))
    lat, lon = _latlon(xy)
    enc = NmeaEncoder()
    lines: list[bytes] = []
    for j in range(N_CONTACTS):
        ident = VesselIdentity(mmsi=300_000_000 + j)
        fix = VesselFix(float(lat[j]), float(lon[j]), float(rng.uniform(0.5, 10.0)), float(rng.uniform(0, 360)))
        lines += [s.encode() for s in enc.position(ident, fix, t_s)]
    return lines


def _engine(statuses: list[BoatStatus], missions: list[Mission], *, batch_boats: bool = True) -> TrafficEngine:
    # A cycle of a service that has heard every contact (heard_s=0): the proofs it measures decide the verdicts.
    eng = TrafficEngine(EngineParams(heard_s=0.0), batch_boats=batch_boats)
    for st, m in zip(statuses, missions, strict=True):
        eng.on_status(st)
        eng.on_mission(m)
        eng.on_wind(st.boat_id, st.t, 0.0, 5.0)
    return eng


def _ingest(eng: TrafficEngine, lines: list[bytes]) -> None:
    for line in lines:
        second = fix_second(line)
        rx = 1000.0 if second is None else resolve_second(second, 1000.0) + 1.0
        eng.ingest_nmea_line(line, rx, "bench")


def _raw_kernel(eng: TrafficEngine, statuses: list[BoatStatus]) -> Callable[[], object]:
    """The baseline: the same pairs, dense, one window, k = 1 (the contact boxes taken from the engine's own
    table, every boat a +-60 m, +-5.3 m/s box), with no pre-filter, dates, frames or plans."""
    frame = eng.frame_for(list(eng.boats.values()))
    boxes = eng.table.boxes(t_s=1000.0, frame=frame, horizon_s=600.0)
    geo_a = np.stack([np.array([[-5.3, 5.3], [-5.3, 5.3]])] * N_BOATS)
    pos = np.stack([frame.project_deg(st.lat_deg, st.lon_deg) for st in statuses])
    geo_b = np.stack([[[x - 60, x + 60], [y - 60, y + 60]] for x, y in pos])
    ca = np.concatenate([boxes.a, geo_a])
    cb = np.concatenate([boxes.b, geo_b])
    return lambda: collision_free(geo_a[:, None], geo_b[:, None], ca[None], cb[None], 600.0, 16.0)


def _peak_mb(fn: Callable[[], object]) -> float:
    """tracemalloc's peak (numpy's buffers included) during ``fn``, MB, above what was allocated before."""
    tracemalloc.start()
    try:
        base = tracemalloc.get_traced_memory()[0]
        fn()
        return (tracemalloc.get_traced_memory()[1] - base) / 1e6
    finally:
        tracemalloc.stop()


def _rss_mb() -> float:
    """The process's resident-set high-water mark so far (``ru_maxrss``, kB on Linux), MB."""
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1e3


def _cycle_rows(progress: Callable[[str], None], kind: str) -> list[Row]:
    # The allocator as the traffic service sets it (services/traffic/service.py main).
    keep_freed_memory()
    rng = np.random.default_rng(11)
    statuses, missions = _fleet(rng, kind)
    lines = _nmea(rng, 999.0)
    progress(f"{kind}: fleet of {N_BOATS} boats, {len(lines)} AIS sentences")
    # The cycle is timed as the kernel is (the best of CYCLE_RUNS), each run on a fresh engine fed the same
    # inputs: a first cycle, every contact boxed and every proof run from nothing.
    t_cycle = cpu_cycle = t_ingest = math.inf
    rss_before = rss_after = 0.0
    for run in range(CYCLE_RUNS):
        eng = _engine(statuses, missions)
        t0 = time.perf_counter()
        _ingest(eng, lines)
        t_ingest = min(t_ingest, time.perf_counter() - t0)
        if run == 0:
            rss_before = _rss_mb()
        t0 = time.perf_counter()
        c0 = time.process_time()
        with collector_paused():  # as the traffic service runs its cycle
            result = eng.cycle(1000.0)
        t_cycle = min(t_cycle, time.perf_counter() - t0)
        cpu_cycle = min(cpu_cycle, time.process_time() - c0)
        if run == 0:
            rss_after = _rss_mb()
        progress(f"{kind} cycle {run + 1}/{CYCLE_RUNS}: {t_cycle * 1e3:.0f} ms best so far")
    t0 = time.perf_counter()
    payloads = [encode(v) for v in result.verdicts] + [encode(result.snapshot)]
    t_encode = time.perf_counter() - t0
    s = result.stats
    progress(
        f"{kind} cycle: ingest {t_ingest * 1e3:.0f} ms, proofs {t_cycle * 1e3:.0f} ms ({cpu_cycle * 1e3:.0f} ms CPU), "
        f"encode {t_encode * 1e3:.0f} ms ({len(payloads)} payloads); normal {s.normal} anchor {s.anchor} "
        f"evade {s.evade} unproven {s.unproven}, {s.pairs_unproven} unproven pairs"
    )
    raw = _raw_kernel(eng, statuses)
    t_raw = best_time_s(raw, repeat=3, min_time_s=0.0)
    n_pairs = N_BOATS * (N_CONTACTS + N_BOATS)
    # Memory: a fresh engine on the same inputs (tracemalloc slows the cycle: not the timed run).
    fresh = _engine(statuses, missions)
    _ingest(fresh, lines)
    peak = _peak_mb(lambda: fresh.cycle(1000.0))
    peak_raw = _peak_mb(raw)
    progress(
        f"{kind}: raw kernel {t_raw * 1e3:.0f} ms; peak memory cycle {peak:.0f} MB, kernel {peak_raw:.0f} MB; "
        f"process RSS high-water {rss_before:.0f} MB before the cycle, {rss_after:.0f} MB after"
    )
    label = {
        "worst": "worst case, every boat anchoring",
        "spread": f"typical, {N_NEAR} boats near traffic, {N_BOATS - N_NEAR} in open water {SPREAD_M / 1e3:g} km apart",
        "typical": (
            f"dense open-water fleet ({N_NEAR} near traffic, {N_BOATS - N_NEAR} ~6 km apart, fleet boats meeting)"
        ),
    }[kind]
    ratio = t_cycle / t_raw
    # The target is read on the wall time and, since the team's machine is shared (wall times 2-5x the CPU
    # times under other helpers' load), on the CPU time too.
    if kind == "worst":
        target, met = f"<= {WORST_TARGET_S:g} s", t_cycle <= WORST_TARGET_S
        met_cpu = cpu_cycle <= WORST_TARGET_S
    else:
        target, met = f"<= {TYPICAL_RATIO:g}x the kernel", ratio <= TYPICAL_RATIO
        met_cpu = cpu_cycle / t_raw <= TYPICAL_RATIO
    base = f"raw collision_free of the {N_BOATS} x {N_CONTACTS + N_BOATS} pairs (dense, k=1)"
    return [
        Row(
            name=f"cycle {N_BOATS} boats x {N_CONTACTS} contacts, {label} (boxes+proofs)",
            value=t_cycle * 1e3,
            unit="ms",
            baseline_name=base,
            baseline_value=t_raw * 1e3,
            higher_is_better=False,
            target=target,
            target_met=met,
        ),
        Row(
            name=f"same, CPU time ({n_pairs:,} pairs)",
            value=cpu_cycle * 1e3,
            unit="ms",
            baseline_name=base,
            baseline_value=t_raw * 1e3,
            higher_is_better=False,
            target=f"{target} (CPU)",
            target_met=met_cpu,
        ),
        Row(
            name="same, end to end (ingest+boxes+proofs+encode)",
            value=(t_ingest + t_cycle + t_encode) * 1e3,
            unit="ms",
            baseline_name=base,
            baseline_value=t_raw * 1e3,
            higher_is_better=False,
        ),
        Row(
            name="same, peak memory of the cycle (tracemalloc)",
            value=peak,
            unit="MB",
            baseline_name="the raw kernel's peak",
            baseline_value=peak_raw,
            higher_is_better=False,
        ),
        Row(
            name="same, process RSS high-water mark after the cycle (ru_maxrss)",
            value=rss_after,
            unit="MB",
            baseline_name="the same before the cycle (fleet, table, contacts loaded)",
            baseline_value=rss_before,
            higher_is_better=False,
        ),
    ]


_PUBLISHER = r"""
import sys, time
from services.bus.zenoh_bus import ZenohBus, zenoh_config
endpoint, key, n_chunks = sys.argv[1], sys.argv[2], int(sys.argv[3])
chunk = sys.stdin.buffer.read()
with ZenohBus.open(zenoh_config(connect=[endpoint]), wait_s=10.0, congestion="block") as bus:
    time.sleep(0.5)  # routes to the subscriber propagate
    for _ in range(n_chunks):
        bus.publish(key, chunk, encoding="text/plain")
    time.sleep(0.5)
"""


def _ingest_row(progress: Callable[[str], None]) -> list[Row]:
    from tests.integration.conftest import RouterProcess, free_port

    rng = np.random.default_rng(12)
    lines = _nmea(rng, 999.0)[:2000]
    chunk = b"\r\n".join(lines[:200]) + b"\r\n"  # 200 sentences per sample (about one simulator tick of 2,000 vessels)
    n_chunks = 500
    keys = KeySpace("bench")
    # Baseline: the table alone on the same sentences.
    table = ContactTable()
    t0 = time.perf_counter()
    for _ in range(25):
        table.ingest_lines(chunk.splitlines(), 1000.0)
    raw_rate = 25 * 200 / (time.perf_counter() - t0)
    router = RouterProcess(free_port())
    router.start()
    try:
        with ZenohBus.open(zenoh_config(connect=[router.endpoint]), wait_s=10.0) as bus:
            queue = AisQueue()
            from services.traffic.inputs import subscribe_zenoh_ais

            subscribe_zenoh_ais(bus, keys, queue)
            eng = TrafficEngine(EngineParams(heard_s=0.0))
            done = threading.Event()
            count = [0]
            last = [0.0]

            def consume() -> None:
                # The service's loop: drain, resolve each position's second, feed the table (runs of equal times).
                while not done.is_set() or len(queue):
                    for c in queue.drain():
                        ingest_resolved(eng, c.data, 1000.0, 1000.0, c.source)
                        count[0] += c.data.count(b"\n")
                        last[0] = time.perf_counter()
                    time.sleep(0.002)

            worker = threading.Thread(target=consume)
            worker.start()
            proc = subprocess.Popen(
                [sys.executable, "-c", _PUBLISHER, router.endpoint, keys.ais_nmea("bench"), str(n_chunks)],
                stdin=subprocess.PIPE,
            )
            assert proc.stdin is not None
            proc.stdin.write(chunk)
            proc.stdin.close()
            first = time.perf_counter()
            while queue.received == 0 and proc.poll() is None:
                time.sleep(0.001)
            first = time.perf_counter()
            proc.wait(60)
            done.set()
            worker.join(60)
            elapsed = last[0] - first  # first sample in -> last sentence in the table
    finally:
        router.send_signal(signal.SIGINT)
        router.terminate_quietly()
    rate = count[0] / elapsed if elapsed > 0 else 0.0
    progress(f"ingest via Zenoh: {count[0]} sentences in {elapsed:.2f} s ({queue.dropped} chunks dropped)")
    return [
        Row(
            name="AIS ingest through Zenoh (publisher -> router -> queue -> table)",
            value=rate,
            unit="sentences/s",
            baseline_name="ContactTable.ingest_lines in process",
            baseline_value=raw_rate,
            higher_is_better=True,
            target=f">= {INGEST_TARGET:,.0f}/s",
            target_met=rate >= INGEST_TARGET,
        )
    ]


def run(progress: Callable[[str], None]) -> list[Row]:
    """The bench's rows (module docstring)."""
    return (
        _cycle_rows(progress, "worst")
        + _cycle_rows(progress, "spread")
        + _cycle_rows(progress, "typical")
        + _ingest_row(progress)
    )
