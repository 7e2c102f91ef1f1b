"""The evade turn time against the boats (docs/decisions.md §1.8): per mean wind, every evade verdict at least
65 deg off the wind in ``RUNS`` runs of :func:`tests.top_speed.simulate` (8 boats x 600 s, gusts 10 %), the
turn it needed (:func:`tests.top_speed.turn_needed_s`' measure) against :func:`common.traffic.reach.evade_turn_s`
for the status' wind at the verdict, under way and from slow. Run from the repository's root:
``.venv/bin/python -m tests.turn_sweep RUNS TURN_S TURN_WIND_M WIND ...``; progress on stderr."""

from __future__ import annotations

import sys

import numpy as np

from common.traffic import EngineParams
from common.traffic.reach import evade_turn_s
from tests.top_speed import simulate


def _row(x: np.ndarray) -> str:
    if not len(x):
        return "-"
    return (
        f"n={len(x)} max {x[:, 0].max():.0f} p90 {np.percentile(x[:, 0], 90):.0f} allowed {x[:, 1].min():.0f}-"
        f"{x[:, 1].max():.0f} max needed/allowed {(x[:, 0] / x[:, 1]).max():.2f} over {(x[:, 0] > x[:, 1]).sum()}"
    )


def _main(argv: list[str]) -> None:
    runs, turn_s, turn_wind_m = int(argv[0]), float(argv[1]), float(argv[2])
    p = EngineParams(turn_s=turn_s, turn_wind_m=turn_wind_m)
    print("| mean wind m/s | under way | under way, tack | from slow | from slow, tack |\n|---|---|---|---|---|")
    for w in (float(a) for a in argv[3:]):
        rows = []
        for k in range(runs):
            print(f"[turn_sweep] wind {w:g} m/s, run {k + 1}/{runs} ...", file=sys.stderr, flush=True)
            psi = float(np.random.default_rng(1000 + k).uniform(0, 360))
            s = simulate(300 + k, psi, w, n=8, duration_s=600.0, gust=0.1)
            for ep in np.unique(s.episode[s.episode >= 0]):
                m = s.episode == ep
                if s.evade_off_wind_deg[m][0] < 65.0:
                    continue
                bad = (s.course_err_deg[m] > 10.0) | (s.water_mps[m] < 0.6 * s.wind_mps[m])
                need = float(s.evade_age_s[m][bad].max()) if bad.any() else 0.0
                w0, slow = float(s.wind_mps[m][0]), bool(s.slow_at_verdict[m][0])
                v_lo = p.evade_min_speed_per_wind * w0
                allowed = evade_turn_s(p, w0, 0.0 if slow else v_lo, v_lo)
                rows.append((need, allowed, float(slow), float(s.tack[int(ep)])))
        r = np.array(rows)
        cells = [_row(r[(r[:, 2] == sl) & (r[:, 3] == tk)]) for sl in (0, 1) for tk in (0, 1)]
        print(f"| {w:g} | " + " | ".join(cells) + " |", flush=True)


if __name__ == "__main__":
    _main(sys.argv[1:])
