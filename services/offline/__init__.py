"""``sailfleet offline``: the standard scenarios sailed in the model, without Zenoh; metrics and plots.

The scenario set (seeded, with wind variability and sensor noise): one boat per line, every line starting at
the origin at a different angle to the wind, a 5 m/s wind from the North (ψ = -π/2, blowing South):

=============  ======================================================  =====================
name           line direction (angle from the wind's origin)          what it exercises
=============  ======================================================  =====================
upwind         0°: straight into the wind                              Step 6, tacking
close reach    75°                                                     direct course near the no-go zone
beam reach     90°                                                     direct course
broad reach    135°                                                    direct course
downwind       180°                                                    gybes
course         a triangle: beam reach, upwind (45°), run               legs, all of the above
=============  ======================================================  =====================

Each boat starts at rest 80 m from the start of its first line on the windward side (so the approach can
be seen and is a free course), heading along the line, or close hauled when the line lies in the no-go zone
(a boat head to wind at rest has no force at all in the model and would never move). The run stops when
every boat is done or at the time limit, prints a metrics table (defined in :mod:`common.voyage`), writes
``offline_metrics.json`` and, unless ``--no-plots``, the figures into ``--out``: ``trajectories.png``,
``cross_track.png`` and ``field_fig5.png`` / ``field_fig6.png`` (the paper's vector fields, from the
controller's own code).
"""

from __future__ import annotations

import argparse
import json
import logging
import math
import sys
import time
from dataclasses import asdict
from pathlib import Path
from typing import Any

import numpy as np

from common.controller import ControllerParams
from common.environment import SensorNoise, WindModel
from common.frames import psi_to_wind_from_deg
from common.voyage import BoatMission, VoyageMetrics, VoyageResult, run_voyage
from services.args import float_arg, positive_arg, seed_arg

__all__ = [
    "STANDARD_LINES",
    "build_parser",
    "main",
    "standard_missions",
    "standard_noise",
    "standard_wind",
    "write_plots",
]

_LOG = logging.getLogger("sailfleet.offline")

PSI_RAD = -math.pi / 2  # the wind blows toward the South: it comes from the North
START_OFFSET_M = 80.0
# (name, angle of the line from the direction the wind comes from, degrees)
STANDARD_LINES: tuple[tuple[str, float], ...] = (
    ("upwind", 0.0),
    ("close reach", 75.0),
    ("beam reach", 90.0),
    ("broad reach", 135.0),
    ("downwind", 180.0),
)


def standard_wind(speed_mps: float = 5.0, *, noisy: bool = True) -> WindModel:
    """The scenarios' wind: ``speed_mps`` from the North, gusts of 0.5 m/s (20 s) and a 5° wander (5 min)."""
    if not noisy:
        return WindModel(mean_speed_mps=speed_mps, psi_rad=PSI_RAD)
    return WindModel(
        mean_speed_mps=speed_mps,
        psi_rad=PSI_RAD,
        gust_sigma_mps=0.1 * speed_mps,
        gust_tau_s=20.0,
        direction_sigma_deg=5.0,
        direction_tau_s=300.0,
    )


def standard_noise(*, noisy: bool = True) -> SensorNoise:
    """GPS 3 m (correlated over 60 s), compass 3°, vane 5°, anemometer 0.3 m/s, GPS velocity 0.1 m/s."""
    if not noisy:
        return SensorNoise()
    return SensorNoise(
        gps_sigma_m=3.0,
        gps_tau_s=60.0,
        compass_sigma_deg=3.0,
        vane_sigma_deg=5.0,
        anemometer_sigma_mps=0.3,
        velocity_sigma_mps=0.1,
    )


def _start(waypoints: tuple[tuple[float, float], ...], params: ControllerParams) -> tuple[tuple[float, float], float]:
    (ax, ay), (bx, by) = waypoints[0], waypoints[1]
    phi = math.atan2(by - ay, bx - ax)
    wind_from = PSI_RAD + math.pi
    # START_OFFSET_M from a on the windward side of the line (the right side for a line straight upwind):
    # the approach is then a free course, not a beat to the line.
    left = math.sin(wind_from - phi) > 1e-9
    side = 1.0 if left else -1.0
    start = (ax - side * START_OFFSET_M * math.sin(phi), ay + side * START_OFFSET_M * math.cos(phi))
    in_no_go = math.cos(phi - wind_from) > math.cos(params.zeta + math.radians(5.0))
    # Close hauled on the tack q = sign(e) (Step 7: theta_bar = pi + psi - q zeta) when the line is not sailable.
    heading = math.pi + PSI_RAD - side * params.zeta if in_no_go else phi
    return start, heading


def standard_missions(*, quick: bool = False, params: ControllerParams | None = None) -> tuple[BoatMission, ...]:
    """The scenario set of the module docstring; ``quick`` shortens every line (400 m instead of 1000 m)."""
    p = ControllerParams() if params is None else params
    length = 400.0 if quick else 1000.0
    wind_from = PSI_RAD + math.pi
    missions = []
    for name, off_deg in STANDARD_LINES:
        phi = wind_from - math.radians(off_deg)
        waypoints = ((0.0, 0.0), (length * math.cos(phi), length * math.sin(phi)))
        start, heading = _start(waypoints, p)
        missions.append(
            BoatMission(waypoints=waypoints, name=name, start_xy_m=start, start_theta_rad=heading, params=p)
        )
    side = 0.6 * length
    triangle = ((0.0, 0.0), (side, 0.0), (0.0, side), (0.0, 0.0))
    start, heading = _start(triangle, p)
    missions.append(BoatMission(waypoints=triangle, name="course", start_xy_m=start, start_theta_rad=heading, params=p))
    return tuple(missions)


def _fmt(x: float, digits: int = 1) -> str:
    return "-" if not math.isfinite(x) else f"{x:.{digits}f}"


def metrics_table(metrics: tuple[VoyageMetrics, ...]) -> str:
    """The per-line metrics as a fixed-width text table."""
    header = (
        "line",
        "result",
        "time s",
        "RMS |e| m",
        "max |e| m",
        "in corridor",
        "tacks",
        "tacks/km",
        "gybes",
        "VMG m/s",
        "speed m/s",
    )
    rows = [
        (
            m.name,
            "done" if m.reached_end else f"{m.legs_done}/{m.legs_total} legs",
            _fmt(m.time_s, 0),
            _fmt(m.rms_e_m),
            _fmt(m.max_abs_e_m),
            "-" if not math.isfinite(m.in_corridor_fraction) else f"{100 * m.in_corridor_fraction:.1f} %",
            str(m.tacks),
            _fmt(m.tacks_per_km),
            str(m.gybes),
            _fmt(m.vmg_mps, 2),
            _fmt(m.mean_speed_mps, 2),
        )
        for m in metrics
    ]
    widths = [max(len(h), *(len(r[i]) for r in rows)) for i, h in enumerate(header)]
    lines = ["  ".join(h.ljust(w) for h, w in zip(header, widths, strict=True))]
    lines.append("  ".join("-" * w for w in widths))
    lines += ["  ".join(c.ljust(w) for c, w in zip(r, widths, strict=True)) for r in rows]
    return "\n".join(lines)


def write_plots(result: VoyageResult, out: Path, params: ControllerParams, write: Any) -> None:
    """The run's plots (trajectories, cross-track, the paper's Figures 5 and 6) into ``out``, each path told
    through ``write``; without matplotlib one line says they were skipped."""
    from services.offline import plots

    try:
        paths = [
            plots.plot_trajectories(result, out / "trajectories.png", psi_rad=PSI_RAD),
            plots.plot_cross_track(result, out / "cross_track.png"),
        ]
        # The paper's Figures 5 and 6: a line against the wind (the wind comes from 50° left of it, inside
        # zeta = 60°), so that Step 6 changes the field near the line.
        psi_fig = math.radians(50.0) + math.pi
        for name, keep in (("field_fig5.png", False), ("field_fig6.png", True)):
            paths.append(plots.plot_field(out / name, psi_rad=psi_fig, params=params, keep_close_hauled=keep))
    except plots.PlotsUnavailableError as exc:
        write(f"plots skipped: {exc}\n")
        return
    for path in paths:
        write(f"plot: {path}\n")


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="sailfleet offline",
        description="Sail the standard scenarios in the model (no Zenoh): progress, a metrics table, plots.",
    )
    parser.add_argument("--out", type=Path, default=Path("out"), help="directory for plots and metrics (default out)")
    parser.add_argument("--seed", type=seed_arg, default=1, help="random seed of wind and sensors (default 1)")
    parser.add_argument("--no-plots", action="store_true", help="do not draw plots (no matplotlib needed)")
    parser.add_argument("--quick", action="store_true", help="shorter lines (400 m): a few seconds")
    parser.add_argument(
        "--wind-mps", type=float_arg(0.0, 40.0, lo_open=True), default=5.0, help="mean wind speed, m/s, in (0, 40] (5)"
    )
    parser.add_argument("--no-noise", action="store_true", help="steady wind and exact sensors")
    parser.add_argument("--duration-s", type=positive_arg, default=None, help="time limit in simulated seconds")
    return parser


def main(argv: list[str] | None = None) -> int:
    """Run the scenario set; return 0, or 2 for bad arguments."""
    args = build_parser().parse_args(argv)
    write = sys.stdout.write
    params = ControllerParams()
    missions = standard_missions(quick=args.quick, params=params)
    noisy = not args.no_noise
    wind = standard_wind(args.wind_mps, noisy=noisy)
    noise = standard_noise(noisy=noisy)
    duration = args.duration_s if args.duration_s is not None else (1200.0 if args.quick else 2400.0)
    write(
        f"sailfleet offline: {len(missions)} boats, wind {args.wind_mps:g} m/s from "
        f"{psi_to_wind_from_deg(PSI_RAD):03.0f} deg, {'with' if noisy else 'without'} noise, seed {args.seed}, "
        f"time limit {duration:g} s\n"
    )
    sys.stdout.flush()
    start_wall = time.perf_counter()

    def progress(message: str) -> None:
        write(f"  {message} ({time.perf_counter() - start_wall:.1f} s wall)\n")
        sys.stdout.flush()

    result = run_voyage(
        missions,
        rng=np.random.default_rng(args.seed),
        wind=wind,
        noise=noise,
        duration_s=duration,
        progress=progress,
        progress_period_s=120.0,
    )
    write(f"sailed {result.duration_s:.0f} s of simulated time in {time.perf_counter() - start_wall:.1f} s\n\n")
    write(metrics_table(result.metrics) + "\n\n")
    out: Path = args.out
    out.mkdir(parents=True, exist_ok=True)
    (out / "offline_metrics.json").write_text(json.dumps([asdict(m) for m in result.metrics], indent=2) + "\n")
    write(f"metrics: {out / 'offline_metrics.json'}\n")
    if not args.no_plots:
        write_plots(result, out, params, write)
    _LOG.debug("offline run done")
    return 0
