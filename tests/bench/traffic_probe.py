"""Probe the traffic cycle on the bench fleets (tests/bench/bench_traffic.py): its CPU time, its profile, and
whether a change kept every decision.

Run from the repository's root:

- ``python -m tests.bench.traffic_probe time KIND``: one cycle at t = 1000 s, CPU time (``time.process_time``);
- ``python -m tests.bench.traffic_probe profile KIND [N]``: the same under cProfile, the N (45) heaviest
  functions by cumulative time;
- ``python -m tests.bench.traffic_probe dump FILE [KIND ...]``: every verdict field, the CycleStats and the
  snapshot of two cycles (t = 1000 s, then 1060 s with no new input) into FILE (pickle);
- ``python -m tests.bench.traffic_probe compare FILE [KIND ...]``: the same against FILE; prints IDENTICAL or
  the differences, exit status 1 on any.

KIND: ``worst``, ``typical`` (the dense open-water fleet) or ``spread`` (the issue's typical cycle); default
all three. A speed change is taken only if ``compare`` against a dump of the tree before it is IDENTICAL
(docs/traffic.md §3.11.h).
"""

from __future__ import annotations

import cProfile
import pickle
import pstats
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

from common.traffic import TrafficEngine
from services.runtime import collector_paused, keep_freed_memory
from tests.bench.bench_traffic import _engine, _fleet, _ingest, _nmea

KINDS = ("worst", "typical", "spread")


def _loaded(kind: str) -> TrafficEngine:
    rng = np.random.default_rng(11)
    statuses, missions = _fleet(rng, kind)
    lines = _nmea(rng, 999.0)
    eng = _engine(statuses, missions)
    _ingest(eng, lines)
    return eng


def _two_cycles(kind: str) -> list[dict[str, Any]]:
    eng = _loaded(kind)
    out = []
    for t in (1000.0, 1060.0):
        c0 = time.process_time()
        with collector_paused():  # as the traffic service runs its cycle
            r = eng.cycle(t)
        cpu = time.process_time() - c0
        print(f"{kind} t={t:g}: {cpu * 1e3:.0f} ms CPU  {r.stats}", flush=True)
        out.append(
            {
                "verdicts": [v.model_dump() for v in r.verdicts],
                "stats": r.stats,
                "snapshot": r.snapshot.model_dump(),
            }
        )
    return out


def _compare(ref: dict[str, list[dict[str, Any]]], kinds: list[str]) -> int:
    bad = 0
    for kind in kinds:
        for n, (a, b) in enumerate(zip(ref[kind], _two_cycles(kind), strict=True)):
            for part in ("stats", "snapshot"):
                if a[part] != b[part]:
                    bad += 1
                    print(f"DIFF {kind} cycle {n}: {part}")
            va, vb = a["verdicts"], b["verdicts"]
            if len(va) != len(vb):
                bad += 1
                print(f"DIFF {kind} cycle {n}: {len(va)} against {len(vb)} verdicts")
            for x, y in zip(va, vb, strict=False):
                if x != y:
                    bad += 1
                    if bad <= 10:
                        fields = {f: (x[f], y.get(f)) for f in x if x[f] != y.get(f)}
                        print(f"DIFF {kind} cycle {n} {x['boat_id']}: {fields}")
    print("IDENTICAL" if not bad else f"{bad} differences")
    return 1 if bad else 0


def main(argv: list[str]) -> int:
    """The command line (module docstring)."""
    if not argv or argv[0] not in ("time", "profile", "dump", "compare"):
        print(__doc__)
        return 2
    mode, rest = argv[0], argv[1:]
    keep_freed_memory()  # the allocator as the traffic service (and the bench) sets it
    if mode in ("time", "profile"):
        kind = rest[0] if rest else "worst"
        eng = _loaded(kind)
        prof = cProfile.Profile() if mode == "profile" else None
        c0 = time.process_time()
        if prof is not None:
            prof.enable()
        with collector_paused():  # as the traffic service runs its cycle
            r = eng.cycle(1000.0)
        if prof is not None:
            prof.disable()
        print(f"{kind}: {(time.process_time() - c0) * 1e3:.0f} ms CPU  {r.stats}")
        if prof is not None:
            pstats.Stats(prof).sort_stats("cumulative").print_stats(int(rest[1]) if len(rest) > 1 else 45)
        return 0
    if not rest:
        print(__doc__)
        return 2
    path, kinds = Path(rest[0]), rest[1:] or list(KINDS)
    if mode == "dump":
        with path.open("wb") as f:
            pickle.dump({k: _two_cycles(k) for k in kinds}, f)
        return 0
    with path.open("rb") as f:
        ref = pickle.load(f)  # a file this tool wrote (trusted)
    return _compare(ref, kinds)


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
