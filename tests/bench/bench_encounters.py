"""Cost of one encounter-tracker update (common.encounters): its numbers are in docs/benchmarks.md,
"From the notes: encounter events".

``python -m tests.bench bench_encounters``. Fleets: the demo's size, 100 boats with 100 contacts, and 1,000
boats with 100 contacts spread uniformly over 25 km x 25 km, plus 1,000 boats on a 300 m grid (every boat
within 1 km of some 40 others: the worst case, all pairs in an encounter). Baseline: the raw (boats x vessels)
squared-range matrix in numpy, the pass every update makes anyway. Seeded: the same fleets on every run.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from common.encounters import EncounterTracker, Fleet
from tests.bench.harness import Row, best_time_s

__all__ = ["run"]


def _fleets(n: int, m: int, xy: np.ndarray, v: np.ndarray, steps: int) -> list[Fleet]:
    ids = [f"b{i}" for i in range(n)] + [str(200_000_000 + j) for j in range(m)]
    heading = np.degrees(np.arctan2(v[:, 0], v[:, 1])) % 360.0
    return [Fleet(ids=ids, n_boats=n, xy_m=xy + v * k, v_mps=v, heading_deg=heading) for k in range(steps)]


def _case(name: str, n: int, m: int, xy: np.ndarray, v: np.ndarray, progress: Callable[[str], None]) -> Row:
    progress(name)
    fleets = _fleets(n, m, xy, v, 20)
    tracker = EncounterTracker()
    clock = iter(range(1, 10**9))

    def update() -> None:
        # One second of simulation per update, on a fleet that keeps moving (cycling through 20 snapshots).
        t = next(clock)
        tracker.update(float(t), fleets[t % len(fleets)])

    for _ in range(len(fleets)):  # fill the pair states first: the steady state is what is measured
        update()
    per_update_s = best_time_s(update, repeat=3, min_time_s=0.2)
    a = xy[:n]

    def kernel() -> None:
        d = xy[None, :, :] - a[:, None, :]
        _ = (d[..., 0] ** 2 + d[..., 1] ** 2) <= 1500.0**2

    kernel_s = best_time_s(kernel, repeat=3, min_time_s=0.2)
    return Row(
        name=f"encounters: one update, {name} ({tracker.watched} pairs in state)",
        value=per_update_s * 1e3,
        unit="ms",
        baseline_name="numpy range matrix",
        baseline_value=kernel_s * 1e3,
        higher_is_better=False,
    )


def run(progress: Callable[[str], None]) -> list[Row]:
    rng = np.random.default_rng(14)
    rows = []
    for n, m in ((5, 20), (100, 100), (1000, 100)):
        xy = rng.uniform(-12_500.0, 12_500.0, (n + m, 2))
        v = rng.uniform(-3.0, 3.0, (n + m, 2))
        rows.append(_case(f"{n} boats + {m} contacts over 25 km", n, m, xy, v, progress))
    grid = np.array([[300.0 * (i % 32), 300.0 * (i // 32)] for i in range(1000)])
    rows.append(_case("1000 boats on a 300 m grid", 1000, 0, grid, np.tile([2.0, 0.0], (1000, 1)), progress))
    return rows
