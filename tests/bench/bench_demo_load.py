"""The real demo on an idle and on a loaded machine: do the traffic decisions depend on the host's load?

``python -m tests.bench bench_demo_load`` (issue 14 §1; the measurements of docs/decisions.md §2). The demo as
a user runs it, without the monitor (``sailfleet demo --without monitor --http 127.0.0.1:0 --listen
tcp/127.0.0.1:PORT --log-dir DIR --log-level INFO``, the default scenario at 20x, ending when every boat is
done), once with no load of ours and once with a CPU hog on each of the two cores (``python3 -c "while True:
pass"``, killed by pid after the run); same scenario, same seed. A recorder on the demo's router counts per boat
the anchors and evasions started and the unproven verdicts (:class:`common.approaches.EncounterBoard`, as the
demo's end table does), the time of its first ``done`` status, and how far the simulation (``sim/truth``) was
past a verdict's ``t`` when the verdict arrived, against the reaction time its proofs assumed (the traffic
service's health, ``reaction_s``: at least 10 s, more on a fast time base); the traffic log gives the ``verdict
late`` count (docs/traffic.md §2.3).

Target (issue 14): the same decisions within one anchor per boat. Each run takes 70-150 wall seconds; the
whole module about 3-5 minutes. Not part of ``make test``: it measures the machine as much as the code.
"""

from __future__ import annotations

import math
import os
import re
import shutil
import subprocess
import sys
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

from common.approaches import EncounterBoard
from common.errors import SailfleetError
from common.keys import KeySpace
from common.messages import BoatStatus, SafetyVerdict, SimTruth, TrafficHealth, decode
from services.bus.base import Sample
from services.demo.orchestrate import wait_for_port
from tests.bench.harness import Row
from tests.integration.conftest import free_port

__all__ = ["DemoRun", "Recorder", "run", "run_demo"]

ROOT = Path(__file__).resolve().parents[2]
HOGS = 2
#: Wall seconds a demo may take before it is stopped (its own guard is 2 x 150 s + 60 s).
RUN_TIMEOUT_S = 420.0
PROGRESS_EVERY_S = 15.0
_LATE = re.compile(r"verdict late #(\d+)")
#: The boats' own count (common.boat.node.LATE_VERDICT_S), in the summary each boat process logs at exit.
_TAKEN_LATE = re.compile(r"late verdict=(\d+)")


@dataclass
class Recorder:
    """What the bench sees of one demo run on its router (callbacks on Zenoh threads, hence the lock)."""

    board: EncounterBoard = field(default_factory=EncounterBoard)
    done_t: dict[str, float] = field(default_factory=dict)
    legs: dict[str, int] = field(default_factory=dict)
    sim_t: float = 0.0
    first_truth: tuple[float, float] | None = None  # (t, wall monotonic)
    last_truth: tuple[float, float] | None = None
    arrival_lag_s: list[float] = field(default_factory=list)
    # The reaction time of the traffic service's proofs by cycle t (its health after the cycle), and the proven
    # verdicts' (t, arrival lag): those later than their cycle's reaction time broke the proof's premise.
    reaction_of: dict[float, float] = field(default_factory=dict)
    proven_at: list[tuple[float, float]] = field(default_factory=list)
    lock: threading.Lock = field(default_factory=threading.Lock)

    def on_health(self, sample: Sample) -> None:
        try:
            h = decode(TrafficHealth, sample.payload)
        except SailfleetError:
            return
        if h.reaction_s is not None and h.last_cycle_t is not None:
            with self.lock:
                self.reaction_of[h.last_cycle_t] = h.reaction_s

    def beyond_reaction(self) -> int:
        """Proven verdicts that arrived later after their t than their cycle's reaction time (10 s when the
        health did not say: a service without the field)."""
        with self.lock:
            return sum(lag > self.reaction_of.get(t, 10.0) for t, lag in self.proven_at)

    def on_truth(self, sample: Sample) -> None:
        try:
            truth = decode(SimTruth, sample.payload)
        except SailfleetError:
            return
        with self.lock:
            wall = time.monotonic()
            if self.first_truth is None:
                self.first_truth = (truth.t, wall)
            self.sim_t = max(self.sim_t, truth.t)
            self.last_truth = (truth.t, wall)

    def on_status(self, sample: Sample) -> None:
        try:
            st = decode(BoatStatus, sample.payload)
        except SailfleetError:
            return
        with self.lock:
            self.legs[st.boat_id] = max(self.legs.get(st.boat_id, 0), st.leg_index)
            if st.mode == "done" and st.boat_id not in self.done_t:
                self.done_t[st.boat_id] = st.t

    def on_verdict(self, sample: Sample) -> None:
        try:
            v = decode(SafetyVerdict, sample.payload)
        except SailfleetError:
            return
        with self.lock:
            self.board.add_verdict(v)
            if self.sim_t > 0.0:
                self.arrival_lag_s.append(self.sim_t - v.t)
                if v.proven_safe:
                    self.proven_at.append((v.t, self.sim_t - v.t))


@dataclass(frozen=True)
class DemoRun:
    """One demo run's figures per boat and in all."""

    label: str
    hogs: int
    boats: tuple[str, ...]
    anchors: dict[str, int]
    evasions: dict[str, int]
    unproven: dict[str, int]
    done_t: dict[str, float]
    end_t: float
    wall_s: float
    sim_factor: float
    lag_p90_s: float
    lag_max_s: float
    proven_lag_max_s: float
    proven_beyond_reaction: int
    reactions_s: tuple[float, ...]
    late_cycles: int
    taken_late: int
    exit_code: int | None
    log_dir: Path


def _sailfleet() -> list[str]:
    script = Path(sys.executable).parent / "sailfleet"
    return [str(script)] if script.exists() else [sys.executable, "-m", "services.cli"]


def _quantile(xs: list[float], q: float) -> float:
    if not xs:
        return math.nan
    s = sorted(xs)
    return s[min(len(s) - 1, int(q * len(s)))]


def run_demo(label: str, hogs: int, progress: Callable[[str], None], *, seed: int | None = None) -> DemoRun:
    """Run the demo once (module docstring), with ``hogs`` busy loops beside it; every process started here is
    stopped here."""
    from services.bus.zenoh_bus import ZenohBus, zenoh_config

    port = free_port()
    log_dir = ROOT / "out" / "bench_demo_load" / label  # the newest run's logs, beside out/bench.json
    shutil.rmtree(log_dir, ignore_errors=True)
    log_dir.mkdir(parents=True)
    cmd = [
        *_sailfleet(),
        "demo",
        "--without",
        "monitor",
        "--http",
        "127.0.0.1:0",
        "--listen",
        f"tcp/127.0.0.1:{port}",
        "--log-dir",
        str(log_dir),
        "--log-level",
        "INFO",
        *(("--seed", str(seed)) if seed is not None else ()),
    ]
    hog_procs = [subprocess.Popen(["python3", "-c", "while True: pass"]) for _ in range(hogs)]
    rec = Recorder()
    keys = KeySpace("sailfleet")
    started = time.monotonic()
    demo_out = (log_dir / "demo.out").open("wb")
    demo = subprocess.Popen(cmd, cwd=ROOT, stdout=demo_out, stderr=subprocess.STDOUT, start_new_session=True)
    bus = None
    try:
        wait_for_port("127.0.0.1", port, timeout_s=30.0, alive=lambda: demo.poll() is None)
        bus = ZenohBus.open(zenoh_config(connect=[f"tcp/127.0.0.1:{port}"]), wait_s=15.0)
        bus.subscribe(keys.truth(), rec.on_truth)
        bus.subscribe(keys.all_boats("status"), rec.on_status)
        bus.subscribe(keys.all_boats("safety"), rec.on_verdict)
        bus.subscribe(keys.all_traffic_health(), rec.on_health)
        next_report = started + PROGRESS_EVERY_S
        while demo.poll() is None:
            now = time.monotonic()
            if now - started > RUN_TIMEOUT_S:
                progress(f"{label}: still running after {RUN_TIMEOUT_S:.0f} s, stopping it")
                demo.terminate()
                demo.wait(timeout=60.0)
                break
            if now >= next_report:
                with rec.lock:
                    progress(
                        f"{label}: {now - started:5.0f} s wall, simulation t = {rec.sim_t:6.0f} s, "
                        f"{len(rec.done_t)} boats done, {sum(rec.board.anchors.values())} anchors"
                    )
                next_report = now + PROGRESS_EVERY_S
            time.sleep(0.2)
    finally:
        if demo.poll() is None:
            demo.terminate()
            try:
                demo.wait(timeout=60.0)
            except subprocess.TimeoutExpired:
                os.killpg(demo.pid, 9)
                demo.wait()
        demo_out.close()
        if bus is not None:
            bus.close()
        for h in hog_procs:
            h.kill()
            h.wait()
    wall_s = time.monotonic() - started
    traffic_log = (log_dir / "traffic.log").read_text(errors="replace") if (log_dir / "traffic.log").exists() else ""
    late = max((int(m.group(1)) for m in _LATE.finditer(traffic_log)), default=0)
    taken_late = sum(
        max((int(m.group(1)) for m in _TAKEN_LATE.finditer(f.read_text(errors="replace"))), default=0)
        for f in log_dir.glob("boat-*.log")
    )
    boats = tuple(sorted(rec.legs))
    factor = math.nan
    if rec.last_truth is not None and rec.first_truth is not None:
        (t0, wall0), (t1, wall1) = rec.first_truth, rec.last_truth
        factor = (t1 - t0) / max(wall1 - wall0, 1e-9)
    return DemoRun(
        label=label,
        hogs=hogs,
        boats=boats,
        anchors={b: rec.board.anchors.get(b, 0) for b in boats},
        evasions={b: rec.board.evasions.get(b, 0) for b in boats},
        unproven={b: rec.board.unproven.get(b, 0) for b in boats},
        done_t=dict(rec.done_t),
        end_t=rec.sim_t,
        wall_s=wall_s,
        sim_factor=factor,
        lag_p90_s=_quantile(rec.arrival_lag_s, 0.9),
        lag_max_s=max(rec.arrival_lag_s, default=math.nan),
        proven_lag_max_s=max((lag for _, lag in rec.proven_at), default=math.nan),
        proven_beyond_reaction=rec.beyond_reaction(),
        reactions_s=tuple(sorted(set(rec.reaction_of.values()))),
        late_cycles=late,
        taken_late=taken_late,
        exit_code=demo.returncode,
        log_dir=log_dir,
    )


def describe(r: DemoRun) -> list[str]:
    """A text table of one run (printed as progress)."""
    lines = [
        f"{r.label} ({r.hogs} hogs): {r.wall_s:.0f} s wall, simulation to t = {r.end_t:.0f} s at ~{r.sim_factor:.1f}x, "
        f"verdict arrival after its t p90 {r.lag_p90_s:.1f} s / max {r.lag_max_s:.1f} s (proven ones: max "
        f"{r.proven_lag_max_s:.1f} s, {r.proven_beyond_reaction} beyond the proofs' reaction time, which was "
        f"{', '.join(f'{x:g}' for x in r.reactions_s) or '?'} s), "
        f"'verdict late' {r.late_cycles}, taken late by the boats {r.taken_late}, demo exit {r.exit_code}, "
        f"logs in {r.log_dir}",
        "  boat       anchors evasions unproven  done at t",
    ]
    for b in r.boats:
        done = r.done_t.get(b)
        lines.append(
            f"  {b:<10} {r.anchors[b]:7d} {r.evasions[b]:8d} {r.unproven[b]:8d}  "
            + ("not done" if done is None else f"{done:7.0f} s")
        )
    return lines


def run(progress: Callable[[str], None]) -> list[Row]:
    runs = []
    for label, hogs in (("idle", 0), ("loaded", HOGS)):
        progress(f"{label}: the demo with {hogs} CPU hogs beside it")
        r = run_demo(label, hogs, progress)
        for line in describe(r):
            progress(line)
        runs.append(r)
    idle, loaded = runs
    boats = sorted(set(idle.boats) | set(loaded.boats))
    rows: list[Row] = []
    agree = 0
    for b in boats:
        a_idle, a_load = idle.anchors.get(b, 0), loaded.anchors.get(b, 0)
        ok = abs(a_idle - a_load) <= 1
        agree += ok
        rows.append(
            Row(
                name=f"demo, {HOGS} CPU hogs: {b} anchors (evasions / unproven {loaded.evasions.get(b, 0)} / "
                f"{loaded.unproven.get(b, 0)}, idle {idle.evasions.get(b, 0)} / {idle.unproven.get(b, 0)})",
                value=float(a_load),
                unit="anchors",
                baseline_name="idle run, same seed",
                baseline_value=float(a_idle),
                higher_is_better=False,
                target="within 1 of idle",
                target_met=ok,
            )
        )
        rows.append(
            Row(
                name=f"demo, {HOGS} CPU hogs: {b} done at",
                value=loaded.done_t.get(b, math.nan),
                unit="s (sim)",
                baseline_name="idle run, same seed",
                baseline_value=idle.done_t.get(b, math.nan),
                higher_is_better=False,
            )
        )
    rows += [
        Row(
            name=f"demo, {HOGS} CPU hogs: boats whose anchors agree with the idle run within one",
            value=float(agree),
            unit="boats",
            baseline_name="boats",
            baseline_value=float(len(boats)),
            higher_is_better=True,
            target="all",
            target_met=agree == len(boats),
        ),
        Row(
            name=f"demo, {HOGS} CPU hogs: verdict arrival after its t, max (p90 {loaded.lag_p90_s:.1f} s)",
            value=loaded.lag_max_s,
            unit="s (sim)",
            baseline_name=f"idle run (p90 {idle.lag_p90_s:.1f} s)",
            baseline_value=idle.lag_max_s,
            higher_is_better=False,
        ),
        Row(
            name=f"demo, {HOGS} CPU hogs: arrival after its t of the verdicts sent as proven, max (reaction_s "
            f"{'/'.join(f'{x:g}' for x in loaded.reactions_s) or '?'} s)",
            value=loaded.proven_lag_max_s,
            unit="s (sim)",
            baseline_name="idle run",
            baseline_value=idle.proven_lag_max_s,
            higher_is_better=False,
        ),
        Row(
            name=f"demo, {HOGS} CPU hogs: verdicts sent as proven that arrived later than the reaction time of "
            "their proofs",
            value=float(loaded.proven_beyond_reaction),
            unit="verdicts",
            baseline_name="idle run",
            baseline_value=float(idle.proven_beyond_reaction),
            higher_is_better=False,
            target="0",
            target_met=loaded.proven_beyond_reaction == 0 and idle.proven_beyond_reaction == 0,
        ),
        Row(
            name=f"demo, {HOGS} CPU hogs: cycles found late ('verdict late')",
            value=float(loaded.late_cycles),
            unit="runs",
            baseline_name="idle run",
            baseline_value=float(idle.late_cycles),
            higher_is_better=False,
        ),
        Row(
            name=f"demo, {HOGS} CPU hogs: verdicts taken late by the boats (> 10 s after their t, boats' clocks)",
            value=float(loaded.taken_late),
            unit="verdicts",
            baseline_name="idle run",
            baseline_value=float(idle.taken_late),
            higher_is_better=False,
        ),
        Row(
            name=f"demo, {HOGS} CPU hogs: simulation speed",
            value=loaded.sim_factor,
            unit="x",
            baseline_name="idle run",
            baseline_value=idle.sim_factor,
            higher_is_better=True,
        ),
    ]
    return rows
