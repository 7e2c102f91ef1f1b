"""The simulator's speed and the sensor-to-command loop latency through a real Zenoh router.

``.venv/bin/python -m tests.bench bench_fleet`` (about 2 minutes on 2 cores). Rows:

- real-time factor of the simulator, unpaced, for 10, 100 and 1,000 boats: the whole tick (model, sensor
  frames encoded, AIS, truth) published through a router, against the bare model step of the same fleet
  (the baseline: what the physics alone allows). Target: 1,000 boats at 10 Hz at least in real time (>= 1x).
- sensor-to-command latency (p50, p99) at 10, 100 and 1,000 boats at 10 Hz in real time: SensorFrames
  published by this process through a router to one ``sailfleet boat`` process serving every boat (at 1,000
  boats: four processes of 250), until that boat's ActuatorCommand for the same ``t`` comes back; against a
  raw Zenoh ping-pong through the same router (the baseline: the transport alone). Target: p99 <= 5 ms at
  100 boats.
- 1,000 boats end to end (the simulator process at 1x, four boat processes): the simulator's real-time
  factor and the share of frames answered; and the most boats one boat process serves at 10 Hz.
"""

from __future__ import annotations

import math
import os
import re
import socket
import subprocess
import sys
import tempfile
import threading
import time
from collections.abc import Callable, Iterable, Iterator
from contextlib import ExitStack, contextmanager
from pathlib import Path

import numpy as np
import zenoh

from common.keys import KeySpace
from common.scenario import Scenario, parse_scenario
from common.simcore import SimCore
from services.bus.base import (
    JSON,
    Bus,
    Handle,
    LivelinessCallback,
    QueryHandler,
    Reply,
    Sample,
    SampleCallback,
)
from services.bus.zenoh_bus import ZenohBus, zenoh_config
from services.runtime import Counters
from services.sim.service import SimService
from tests.bench.harness import Row

__all__ = ["run"]

ROOT = Path(__file__).resolve().parents[2]
KEYS = KeySpace()


def fleet_toml(n: int, *, noise: bool = True) -> str:
    """A scenario of ``n`` boats on a 300 m grid, each on a 2 km reach East, in a 5 m/s northerly."""
    lines = [
        f'name = "bench{n}"',
        "origin = { lat_deg = 48.25, lon_deg = -4.95 }",
        "seed = 7",
        "[wind]",
        "from_deg = 0.0",
        "speed_mps = 5.0",
        "gust_sigma_mps = 0.5",
        "direction_sigma_deg = 5.0",
    ]
    if noise:
        lines += ["[noise]", "gps_sigma_m = 2.0", "compass_sigma_deg = 2.0", "vane_sigma_deg = 5.0"]
    side = math.ceil(math.sqrt(n))
    for i in range(n):
        x, y = 300.0 * (i % side), 300.0 * (i // side)
        lines += [
            "[[boats]]",
            f'id = "b{i}"',
            f"mmsi = {227_000_000 + i}",
            f"start = {{ at = {{ east_m = {x}, north_m = {y} }}, heading_deg = 90.0, speed_mps = 1.0 }}",
            f"waypoints = [{{ east_m = {x}, north_m = {y} }}, {{ east_m = {x + 2000.0}, north_m = {y} }}]",
        ]
    return "\n".join(lines) + "\n"


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port: int = s.getsockname()[1]
        return port


def _wait_port(port: int, timeout_s: float = 15.0) -> None:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        try:
            with socket.create_connection(("127.0.0.1", port), timeout=0.2):
                return
        except OSError:
            time.sleep(0.05)
    raise RuntimeError(f"no router on port {port}")


@contextmanager
def _process(*args: str) -> Iterator[subprocess.Popen[bytes]]:
    proc = subprocess.Popen(
        [sys.executable, *args],
        cwd=ROOT,
        stdin=subprocess.DEVNULL,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
        env={**os.environ, "PYTHONUNBUFFERED": "1"},
    )
    try:
        yield proc
    finally:
        proc.terminate()
        try:
            proc.wait(10)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()


@contextmanager
def router() -> Iterator[str]:
    """A ``services.router`` process listening on a free loopback port; yields its endpoint, stops it after."""
    port = _free_port()
    endpoint = f"tcp/127.0.0.1:{port}"
    with _process("-m", "services.router", "--listen", endpoint):
        _wait_port(port)
        yield endpoint


def _rtf_rows(progress: Callable[[str], None], endpoint: str) -> list[Row]:
    rows: list[Row] = []
    bus = ZenohBus.open(zenoh_config(connect=[endpoint]), wait_s=10.0)
    try:
        for n, ticks in ((10, 300), (100, 150), (1000, 40)):
            scenario = parse_scenario(fleet_toml(n))
            core = SimCore(scenario)
            sensor_keys = {b: KEYS.sensors(b) for b in core.boat_ids}
            ais_key = KEYS.ais_nmea("sim")
            rudder = np.zeros(n)
            sail = np.full(n, 0.6)
            model = core.model
            for _ in range(3):  # warm-up
                model.step(core.tick_s, rudder, sail)
            start = time.perf_counter()
            for _ in range(ticks):
                model.step(core.tick_s, rudder, sail)
            bare_s = (time.perf_counter() - start) / ticks
            start = time.perf_counter()
            for _ in range(ticks):
                out = core.tick(wall_s=time.monotonic())
                for boat_id, payload in out.sensors:
                    bus.publish(sensor_keys[boat_id], payload)
                if out.nmea:
                    bus.publish(ais_key, "\r\n".join(out.nmea).encode(), encoding="text/plain")
            full_s = (time.perf_counter() - start) / ticks
            rtf, rtf_bare = core.tick_s / full_s, core.tick_s / bare_s
            progress(f"{n} boats: tick {full_s * 1e3:.2f} ms (bare model {bare_s * 1e3:.2f} ms): {rtf:.1f}x real time")
            rows.append(
                Row(
                    name=f"sim real-time factor, {n} boats at 10 Hz (tick + frames + AIS + Zenoh)",
                    value=rtf,
                    unit="x",
                    baseline_name="bare model step",
                    baseline_value=rtf_bare,
                    higher_is_better=True,
                    target=">= 1x at 1,000 boats" if n == 1000 else "",
                    target_met=(rtf >= 1.0) if n == 1000 else None,
                )
            )
    finally:
        bus.close()
    return rows


_ECHO = """
import sys, threading, zenoh
conf = zenoh.Config()
conf.insert_json5("mode", '"client"')
conf.insert_json5("connect/endpoints", '["%s"]')
s = zenoh.open(conf)
pub = s.declare_publisher("bench/@v1/pong")
sub = s.declare_subscriber("bench/@v1/ping", lambda sample: pub.put(sample.payload))
threading.Event().wait()
"""


def _pingpong_ms(endpoint: str, count: int = 300, gap_s: float = 0.01) -> tuple[float, float]:
    """Round trips of one small message through the router to an echo process and back (p50, p99 ms), one
    every ``gap_s`` (at least): the boats' frames arrive at 10 Hz, and on this VM a round trip after an idle
    gap costs 5x one sent back-to-back (measured p50 1.6 ms after 50 ms idle, 0.3 ms back-to-back: waking
    the idle threads of four hops), so a back-to-back baseline would flatter the raw transport."""
    with _process("-c", _ECHO % endpoint):
        conf = zenoh_config(connect=[endpoint])
        session = zenoh.open(conf)
        try:
            got = threading.Event()
            rtts: list[float] = []
            sub = session.declare_subscriber("bench/@v1/pong", lambda s: got.set())
            pub = session.declare_publisher("bench/@v1/ping")
            payload = b"x" * 200
            deadline = time.monotonic() + 15.0
            while not got.is_set() and time.monotonic() < deadline:  # until the echo is connected
                pub.put(payload)
                got.wait(0.1)
            for _ in range(count):
                got.clear()
                t0 = time.perf_counter()
                pub.put(payload)
                if not got.wait(1.0):
                    continue
                rtts.append(time.perf_counter() - t0)
                time.sleep(gap_s)
            sub.undeclare()  # type: ignore[no-untyped-call]
            pub.undeclare()  # type: ignore[no-untyped-call]
        finally:
            session.close()  # type: ignore[no-untyped-call]
    ms = np.array(rtts) * 1e3
    return float(np.percentile(ms, 50)), float(np.percentile(ms, 99))


class _StampingBus(Bus):
    """A bus that calls ``stamp(key, payload)`` just before each publish (to time frames as they leave)."""

    def __init__(self, inner: Bus, stamp: Callable[[str, bytes], None]) -> None:
        self._inner = inner
        self._stamp = stamp

    def publish(self, key: str, payload: bytes, *, encoding: str = JSON) -> None:
        self._stamp(key, payload)
        self._inner.publish(key, payload, encoding=encoding)

    def declare_publishers(self, keys: Iterable[str], *, encoding: str = JSON, history: int = 0) -> None:
        self._inner.declare_publishers(keys, encoding=encoding, history=history)

    def subscribe(
        self, key_expr: str, callback: SampleCallback, *, inline: bool = False, recover: bool = False
    ) -> Handle:
        return self._inner.subscribe(key_expr, callback, inline=inline, recover=recover)

    def declare_queryable(self, key_expr: str, handler: QueryHandler) -> Handle:
        return self._inner.declare_queryable(key_expr, handler)

    def get(self, selector: str, *, timeout_s: float = 1.0, payload: bytes | None = None) -> list[Reply]:
        return self._inner.get(selector, timeout_s=timeout_s, payload=payload)

    def declare_token(self, key: str) -> Handle:
        return self._inner.declare_token(key)

    def subscribe_liveliness(self, key_expr: str, callback: LivelinessCallback, *, history: bool = True) -> Handle:
        return self._inner.subscribe_liveliness(key_expr, callback, history=history)

    def alive_tokens(self, key_expr: str, *, timeout_s: float = 1.0) -> list[str]:
        return self._inner.alive_tokens(key_expr, timeout_s=timeout_s)

    def close(self) -> None:
        self._inner.close()

    @property
    def closed(self) -> bool:
        return self._inner.closed


def _t_tenths(payload: bytes) -> int:
    """The ``t`` of an encoded frame or command in tenths of a second, without a JSON parse (the fleet-sized
    run stamps 10,000 frames and commands a second in this process)."""
    start = payload.index(b'"t":') + 4
    end = payload.index(b",", start)
    return round(float(payload[start:end]) * 10)


def _loop_latency_ms(
    endpoint: str,
    n: int,
    seconds: float,
    progress: Callable[[str], None],
    *,
    spread: bool = True,
    procs: int = 1,
    sample_every: int = 1,
) -> tuple[float, float]:
    """Frames from the simulator's loop (:class:`SimService` at 1x) in this process, commands from ``procs``
    ``sailfleet boat`` processes sharing the n boats; (p50, p99) in ms of frame-published to command-received,
    over every ``sample_every``-th boat. Sampling keeps the measurement from loading what it measures: the
    command callbacks run Python on Zenoh's receiving thread and contend with the simulator's loop for the
    interpreter lock (measured at 1,000 boats, every boat timed: p50 32-264 ms; the fleet run without the
    timing answers every frame)."""
    scenario: Scenario = parse_scenario(fleet_toml(n))
    with tempfile.TemporaryDirectory() as tmp, ExitStack() as stack:
        path = Path(tmp) / "fleet.toml"
        path.write_text(fleet_toml(n))
        boat_ids = [b.id for b in scenario.boats]
        boat_procs = []
        for k in range(procs):
            ids = [a for i in boat_ids[k::procs] for a in ("--id", i)]
            boat_args = ("-m", "services.boat", *ids, "--scenario", str(path), "--connect", endpoint)
            boat_procs.append(stack.enter_context(_process(*boat_args, "--progress-s", "0")))
        bus = ZenohBus.open(zenoh_config(connect=[endpoint]), wait_s=10.0)
        try:
            deadline = time.monotonic() + 60.0
            while len(bus.alive_tokens(KEYS.all_alive("boat"), timeout_s=0.5)) < n:
                if time.monotonic() > deadline or any(p.poll() is not None for p in boat_procs):
                    raise RuntimeError("boat processes did not come up")
                time.sleep(0.1)
            sent: dict[tuple[str, int], float] = {}
            latencies: list[float] = []
            lock = threading.Lock()
            warmup_s = 1.0

            def on_command(sample: Sample) -> None:
                now = time.perf_counter()
                boat_id = sample.key.rsplit("/", 2)[-2]
                t_key = _t_tenths(sample.payload)
                with lock:
                    t0 = sent.pop((boat_id, t_key), None)
                    if t0 is not None:
                        latencies.append(now - t0)

            timed = set(boat_ids[::sample_every])
            timed_keys = {KEYS.sensors(b) for b in timed}

            def stamp(key: str, payload: bytes) -> None:
                if key in timed_keys:
                    t_key = _t_tenths(payload)
                    if t_key > 10 * warmup_s:
                        with lock:
                            sent[(key.rsplit("/", 2)[-2], t_key)] = time.perf_counter()

            # Per boat, not boat/*/command: in a session that declares the 1,000 frame publishers, a wildcard
            # subscription makes Zenoh match every command's key against all of them (SimService's comment).
            for boat_id in timed:
                bus.subscribe(KEYS.command(boat_id), on_command, inline=True)
            service = SimService(
                SimCore(scenario),
                _StampingBus(bus, stamp),
                KEYS,
                speed=1.0,
                duration_s=seconds + warmup_s,
                counters=Counters(),
                stop=threading.Event(),
                spread=spread,
                progress_s=3600.0,
            )
            service.declare_publishers()
            service.run()
            time.sleep(0.2)  # the last commands in flight
            with lock:
                lost = len(sent)
                ms = np.array(latencies) * 1e3
        finally:
            bus.close()
    how = "spread" if spread else "burst"
    progress(
        f"{n} boats at 10 Hz ({how}, {procs} boat process{'es' if procs > 1 else ''}, {len(timed)} timed): "
        f"{len(ms)} commands, {lost} missing, p50 {np.median(ms):.2f} ms"
    )
    return float(np.percentile(ms, 50)), float(np.percentile(ms, 99))


def fleet_run(endpoint: str, n: int, procs: int, sim_s: float) -> tuple[float, float]:
    """Run the simulator at 1x for ``sim_s`` simulated seconds and ``procs`` ``sailfleet boat`` processes
    sharing n boats, on this machine, through the router at ``endpoint``.
    Returns the simulator's own figures (no observer process competes for the two cores): its real-time
    factor and the commands it received per sensor frame it published (but the last tick's)."""
    scenario = parse_scenario(fleet_toml(n))
    ids = [b.id for b in scenario.boats]
    with tempfile.TemporaryDirectory() as tmp, ExitStack() as stack:
        path = Path(tmp) / "fleet.toml"
        path.write_text(fleet_toml(n))
        for k in range(procs):
            args = [a for i in ids[k::procs] for a in ("--id", i)]
            stack.enter_context(
                _process(
                    "-m", "services.boat", *args, "--scenario", str(path), "--connect", endpoint, "--progress-s", "0"
                )
            )
        bus = stack.enter_context(ZenohBus.open(zenoh_config(connect=[endpoint]), wait_s=10.0))
        deadline = time.monotonic() + 60.0
        while len(bus.alive_tokens(KEYS.all_alive("boat"), timeout_s=1.0)) < n:
            if time.monotonic() > deadline:
                raise RuntimeError("the boat processes did not come up")
            time.sleep(0.2)
        sim = subprocess.run(
            [sys.executable, "-m", "services.sim", "--scenario", str(path), "--connect", endpoint,
             "--speed", "1", "--duration", str(sim_s), "--progress-s", "3600"],
            cwd=ROOT, capture_output=True, text=True, timeout=300, check=False,
        )  # fmt: skip
    out = sim.stderr + sim.stdout
    found = re.search(
        r"real-time factor ([0-9.]+)x .*?; (\d+) commands received for (\d+) sensor frames published", out
    )
    if found is None:
        raise RuntimeError(f"the simulator did not report its run (exit {sim.returncode}): {out[-2000:]}")
    # The last tick's n frames go out just before the simulator stops: no answer to them can arrive.
    return float(found.group(1)), int(found.group(2)) / max(int(found.group(3)) - n, 1)


def _whole_fleet_rows(progress: Callable[[str], None], endpoint: str, sim_alone_rtf: float) -> list[Row]:
    """1,000 boats at 10 Hz end to end: four boat processes of 250 boats each; the simulator's real-time
    factor against the simulator alone (no boats to feed), and the share of frames answered."""
    n, procs = 1000, 4
    rtf, answered = fleet_run(endpoint, n, procs, 20.0)
    progress(f"{n} boats end to end: sim real-time factor {rtf:.2f}x, {100 * answered:.1f} % of frames answered")
    name = f"{n} boats at 10 Hz end to end (sim + {procs} boat processes + router)"
    return [
        Row(
            name=f"{name}: real-time factor",
            value=rtf,
            unit="x",
            baseline_name="sim alone, 1000 boats",
            baseline_value=sim_alone_rtf,
            higher_is_better=True,
            target=">= 0.99x",
            target_met=rtf >= 0.99,
        ),
        Row(
            name=f"{name}: commands received per frame",
            value=100 * answered,
            unit="%",
            baseline_name="every frame answered",
            baseline_value=100.0,
            higher_is_better=True,
            target=">= 99 %",
            target_met=answered >= 0.99,
        ),
    ]


def _one_process_row(progress: Callable[[str], None], endpoint: str) -> Row:
    """The most boats one ``sailfleet boat`` process serves at 10 Hz without falling behind (>= 99 % of the
    frames answered, the simulator at 1x in its own process), over a sweep in steps of 200 boats (1,000 at
    most: the whole fleet in one process)."""
    served = 0
    for n in (200, 400, 600, 800, 1000):
        rtf, answered = fleet_run(endpoint, n, 1, 6.0)
        progress(f"one boat process, {n} boats: {100 * answered:.1f} % of frames answered (sim {rtf:.2f}x)")
        if answered < 0.99 or rtf < 0.99:
            break
        served = n
    return Row(
        name="most boats one boat process serves at 10 Hz (>= 99 % answered, steps of 200)",
        value=served,
        unit="boats",
        baseline_name="per process for 1000 boats in 4 processes",
        baseline_value=250,
        higher_is_better=True,
    )


def run(progress: Callable[[str], None]) -> list[Row]:
    """Run the fleet benchmarks (about 2 minutes)."""
    rows: list[Row] = []
    with router() as endpoint:
        rows += _rtf_rows(progress, endpoint)
        alone = next(r.value for r in rows if r.name.startswith("sim real-time factor, 1000 boats"))
        rows.extend(_whole_fleet_rows(progress, endpoint, alone))
        rows.append(_one_process_row(progress, endpoint))
        base50, base99 = _pingpong_ms(endpoint)
        progress(f"raw Zenoh ping-pong, one every 10 ms: p50 {base50:.3f} ms, p99 {base99:.3f} ms")
        for n, spread, procs, every in ((10, True, 1, 1), (100, True, 1, 1), (100, False, 1, 1), (1000, True, 4, 10)):
            p50, p99 = _loop_latency_ms(endpoint, n, 4.0, progress, spread=spread, procs=procs, sample_every=every)
            how = "" if spread else ", frames in one burst per tick (--burst)"
            if procs > 1:
                how += f", {procs} boat processes, every {every}th boat timed"
            rows.append(
                Row(
                    name=f"sensor->command latency p50, {n} boats at 10 Hz{how}",
                    value=p50,
                    unit="ms",
                    baseline_name="raw Zenoh ping-pong p50 (100 Hz)",
                    baseline_value=base50,
                    higher_is_better=False,
                )
            )
            target = n == 100 and spread
            rows.append(
                Row(
                    name=f"sensor->command latency p99, {n} boats at 10 Hz{how}",
                    value=p99,
                    unit="ms",
                    baseline_name="raw Zenoh ping-pong p99 (100 Hz)",
                    baseline_value=base99,
                    higher_is_better=False,
                    target="<= 5 ms at 100 boats" if target else "",
                    target_met=(p99 <= 5.0) if target else None,
                )
            )
    return rows
