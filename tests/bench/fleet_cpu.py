"""Where the whole fleet's CPU goes: ``.venv/bin/python -m tests.bench.fleet_cpu [N] [PROCS] [SECONDS]``.

A diagnostic, not a benchmark row: the router, PROCS ``sailfleet boat`` processes sharing N boats (default 1000
boats in 4 processes) and the simulator at 1x for SECONDS (default 12) of simulation, as
``bench_fleet.fleet_run`` runs them; prints each process's CPU (``/proc/PID/stat``, over the middle of the run),
the frames each boat process steered and superseded, the simulator's end-of-run line, and each boat process's
CPU per steered frame (over the whole run). The router's own CPU is not shown (``top`` it). docs/boat.md
quotes its numbers. Linux only (``/proc``).
"""

from __future__ import annotations

import os
import re
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from common.scenario import parse_scenario
from services.bus.zenoh_bus import ZenohBus, zenoh_config
from tests.bench.bench_fleet import KEYS, ROOT, fleet_toml, router

_TICKS_PER_S = os.sysconf("SC_CLK_TCK")


def _cpu_s(pid: int) -> float:
    """User + system CPU seconds of a process so far."""
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / _TICKS_PER_S


def _last(pattern: str, text: str) -> str:
    found = re.findall(pattern, text)
    return found[-1] if found else "0"


def main(argv: list[str]) -> int:
    n = int(argv[0]) if argv else 1000
    procs = int(argv[1]) if len(argv) > 1 else 4
    sim_s = float(argv[2]) if len(argv) > 2 else 12.0
    toml = fleet_toml(n)
    ids = [b.id for b in parse_scenario(toml).boats]
    with router() as endpoint, tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "fleet.toml"
        path.write_text(toml)
        logs = [Path(tmp) / f"boat{k}.log" for k in range(procs)]
        boats = []
        for k in range(procs):
            args = [a for i in ids[k::procs] for a in ("--id", i)]
            with logs[k].open("w") as out:
                boats.append(
                    subprocess.Popen(
                        [sys.executable, "-m", "services.boat", *args, "--scenario", str(path),
                         "--connect", endpoint, "--progress-s", "3600"],
                        cwd=ROOT, stdout=out, stderr=subprocess.STDOUT,
                    )
                )  # fmt: skip
        try:
            with ZenohBus.open(zenoh_config(connect=[endpoint]), wait_s=10.0) as bus:
                deadline = time.monotonic() + 60.0
                while len(bus.alive_tokens(KEYS.all_alive("boat"), timeout_s=1.0)) < n:
                    if time.monotonic() > deadline:
                        print("the boat processes did not come up", file=sys.stderr)
                        return 1
                    print(f"[fleet_cpu] waiting for {n} boats ...", file=sys.stderr, flush=True)
            print(f"[fleet_cpu] simulating {n} boats in {procs} processes for {sim_s:g} s ...", file=sys.stderr)
            sim_log = Path(tmp) / "sim.log"
            boats_before = [_cpu_s(b.pid) for b in boats]  # every frame they steer comes after this
            with sim_log.open("w") as out:
                sim = subprocess.Popen(
                    [sys.executable, "-m", "services.sim", "--scenario", str(path), "--connect", endpoint,
                     "--speed", "1", "--duration", str(sim_s), "--progress-s", "3600"],
                    cwd=ROOT, stdout=out, stderr=subprocess.STDOUT,
                )  # fmt: skip
            window_s = max(1.0, sim_s - 4.0)
            time.sleep(2.0)  # the simulator's start-up, outside the window
            pids = {"sim": sim.pid, **{f"boat{k}": b.pid for k, b in enumerate(boats)}}
            before = {name: _cpu_s(pid) for name, pid in pids.items()}
            started = time.monotonic()
            time.sleep(window_s)
            elapsed = time.monotonic() - started
            cpu = {name: (_cpu_s(pid) - before[name]) / elapsed for name, pid in pids.items()}
            sim.wait(120)
            boats_after = [_cpu_s(b.pid) for b in boats]
        finally:
            for b in boats:
                b.send_signal(signal.SIGINT)
            for b in boats:
                b.wait(30)
        print(_last(r"simulation finished[^\n]*", sim_log.read_text()))
        for name, share in cpu.items():
            print(f"{name}: {100 * share:.0f} % CPU over {elapsed:.1f} s")
        for k, log in enumerate(logs):
            text = log.read_text()
            steered = int(_last(r"(\d+) sensor frames steered", text))
            superseded = int(_last(r"sensor frames superseded=(\d+)", text))
            per_frame = 1e6 * (boats_after[k] - boats_before[k]) / max(steered, 1)
            print(f"boat{k}: {steered} frames steered, {superseded} superseded, {per_frame:.0f} us CPU per frame")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
