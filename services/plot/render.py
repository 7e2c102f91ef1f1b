"""``sailfleet plot --db FILE [--out DIR]``: PNG plots of a recorded run.

Three files in ``--out`` (default ``out/plot``):

- ``trajectories.png``: every boat's track in a local East/North frame (metres, azimuthal-equidistant tangent
  plane at the fleet's first position, :func:`common.geodesy.enu_from_lonlat`), with its mission's lines and
  their corridor (|e| <= r) shaded;
- ``cross_track.png``: the cross-track error e (m, > 0 left of the line, as reported in BoatStatus) against the
  sender's time ``t`` for each boat, with ±r of its mission;
- ``verdicts.png``: a timeline of the safety verdicts per boat: one bar per verdict from ``t`` to
  ``valid_until`` (clipped at the next verdict), green when proven safe, orange for "anchor", red for "evade",
  grey for an unsafe "normal".

matplotlib is an optional dependency (``pip install 'sailfleet[plot]'``); it is imported only here, with the
non-interactive Agg backend, and its absence is a clear error (exit 1), not a traceback.
"""

from __future__ import annotations

import argparse
import itertools
import logging
import sqlite3
from collections.abc import Sequence
from pathlib import Path
from typing import Any, Final

import numpy as np

from common.errors import SailfleetError, ServiceError
from common.frames import latlon_deg_to_lonlat_rad
from common.geodesy import enu_from_lonlat
from services import runtime
from services.args import run_arg
from services.recording.export import BoatTrack, read_tracks
from services.recording.recorder import RecorderError, latest_run, open_readonly

__all__ = ["PLOTS", "build_parser", "main", "render"]

log = logging.getLogger("services.plot")

PLOTS: Final = ("trajectories.png", "cross_track.png", "verdicts.png")
_ACTION_COLOURS: Final = {"anchor": "#f39c12", "evade": "#e74c3c", "normal": "#95a5a6"}
_SAFE_COLOUR: Final = "#27ae60"


def _pyplot() -> Any:
    try:
        import matplotlib
    except ImportError:
        raise ServiceError(
            "sailfleet plot needs matplotlib, which is not installed: pip install 'sailfleet[plot]' "
            "(or pip install matplotlib)"
        ) from None
    matplotlib.use("Agg")  # files only: no display needed
    import matplotlib.pyplot as plt

    return plt


def _enu(origin: tuple[float, float], lat_deg: Sequence[float], lon_deg: Sequence[float]) -> np.ndarray:
    lonlat = np.radians(np.column_stack([np.asarray(lon_deg, float), np.asarray(lat_deg, float)]))
    return np.asarray(enu_from_lonlat(origin, lonlat))


def _plot_trajectories(plt: Any, tracks: dict[str, BoatTrack], path: Path) -> None:
    fig, ax = plt.subplots(figsize=(9, 8))
    first = next(iter(tracks.values())).segments[0][0]
    origin = latlon_deg_to_lonlat_rad(first.lat_deg, first.lon_deg)
    for boat_id, track in tracks.items():
        colour = None
        if track.mission is not None:
            w = track.mission.waypoints
            xy = _enu(origin, [p.lat_deg for p in w], [p.lon_deg for p in w])
            (line,) = ax.plot(xy[:, 0], xy[:, 1], "--", lw=1, alpha=0.8)
            colour = line.get_color()
            # The corridor |e| <= r: a band of half-width r around each leg (flat approximation, display only).
            for a, b in itertools.pairwise(xy):
                d = b - a
                n = np.array([-d[1], d[0]]) / max(float(np.hypot(*d)), 1e-9) * track.mission.corridor_m
                band = np.array([a + n, b + n, b - n, a - n])
                ax.fill(band[:, 0], band[:, 1], color=colour, alpha=0.08, lw=0)
            ax.plot(xy[:, 0], xy[:, 1], "s", ms=4, color=colour)
        for i, seg in enumerate(track.segments):
            xy = _enu(origin, [p.lat_deg for p in seg], [p.lon_deg for p in seg])
            (line,) = ax.plot(xy[:, 0], xy[:, 1], lw=1.5, color=colour, label=boat_id if i == 0 else None)
            colour = line.get_color()
            ax.plot(xy[-1, 0], xy[-1, 1], "o", color=colour, ms=5)
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_xlabel("East (m)")
    ax.set_ylabel("North (m)")
    ax.set_title(f"Trajectories (origin {first.lat_deg:.5f}°, {first.lon_deg:.5f}°); missions dashed, corridors shaded")
    ax.grid(True, alpha=0.3)
    ax.legend(loc="best", fontsize="small")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def _plot_cross_track(plt: Any, tracks: dict[str, BoatTrack], path: Path) -> None:
    fig, ax = plt.subplots(figsize=(10, 5))
    for boat_id, track in tracks.items():
        colour = None
        for i, seg in enumerate(track.segments):
            t = [p.t for p in seg]
            e = [p.cross_track_m for p in seg]
            (line,) = ax.plot(t, e, lw=1, color=colour, label=boat_id if i == 0 else None)
            colour = line.get_color()
        if track.mission is not None:
            r = track.mission.corridor_m
            ax.axhline(r, color=colour, ls=":", lw=0.8)
            ax.axhline(-r, color=colour, ls=":", lw=0.8)
    ax.axhline(0.0, color="k", lw=0.6)
    ax.set_xlabel("t (s, sender's clock)")
    ax.set_ylabel("cross-track error e (m, > 0 left of the line)")
    ax.set_title("Cross-track error; dotted: ±r of each mission")
    ax.grid(True, alpha=0.3)
    ax.legend(loc="best", fontsize="small")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def _plot_verdicts(plt: Any, conn: sqlite3.Connection, run: int, boats: list[str], path: Path) -> int:
    rows = conn.execute(
        "SELECT boat_id, t, valid_until, proven_safe, action FROM verdict WHERE run = ? ORDER BY boat_id, t, id",
        (run,),
    ).fetchall()
    ids = sorted({*boats, *(r[0] for r in rows)})
    fig, ax = plt.subplots(figsize=(10, 1.2 + 0.5 * max(1, len(ids))))
    by_boat: dict[str, list[tuple[float, float, int, str]]] = {}
    for boat_id, t, until, safe, action in rows:
        by_boat.setdefault(boat_id, []).append((float(t), float(until), int(safe), str(action)))
    for y, boat_id in enumerate(ids):
        verdicts = by_boat.get(boat_id, [])
        for i, (t, until, safe, action) in enumerate(verdicts):
            end = min(until, verdicts[i + 1][0]) if i + 1 < len(verdicts) else until
            colour = _SAFE_COLOUR if safe else _ACTION_COLOURS.get(action, "#7f8c8d")
            ax.broken_barh([(t, max(end - t, 1e-3))], (y - 0.35, 0.7), facecolors=colour)
    ax.set_yticks(range(len(ids)), ids)
    ax.set_xlabel("t (s, sender's clock)")
    handles = [plt.Rectangle((0, 0), 1, 1, color=_SAFE_COLOUR)] + [
        plt.Rectangle((0, 0), 1, 1, color=c) for c in _ACTION_COLOURS.values()
    ]
    labels = ["proven safe", *(f"not proven safe: {a}" for a in _ACTION_COLOURS)]
    ax.legend(handles, labels, loc="upper right", fontsize="small")
    title = "Safety verdicts (t to valid_until)" if rows else "Safety verdicts: none recorded in this run"
    ax.set_title(title)
    ax.grid(True, axis="x", alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return len(rows)


def render(db: str | Path, out_dir: str | Path, *, run: int | None = None) -> list[Path]:
    """Render :data:`PLOTS` of ``run`` (default: the last) of recording ``db`` into ``out_dir``.

    Raises:
        ServiceError: matplotlib is missing.
        RecorderError: ``db`` is not a readable recording, has no such run, or no BoatStatus in it.
    """
    plt = _pyplot()
    conn = open_readonly(db)
    try:
        if run is None:
            run = latest_run(conn)
        if run is None or conn.execute("SELECT 1 FROM runs WHERE run = ?", (run,)).fetchone() is None:
            raise RecorderError(f"--db {db}: no run {'recorded' if run is None else run}")
        tracks = {b: t for b, t in read_tracks(conn, run).items() if t.segments}
        if not tracks:
            raise RecorderError(f"--db {db}: run {run} has no BoatStatus to plot")
        out = Path(out_dir)
        out.mkdir(parents=True, exist_ok=True)
        paths = [out / name for name in PLOTS]
        _plot_trajectories(plt, tracks, paths[0])
        _plot_cross_track(plt, tracks, paths[1])
        verdicts = _plot_verdicts(plt, conn, run, list(tracks), paths[2])
    finally:
        conn.close()
    log.info(
        "run %d: %d boat(s), %d status points, %d verdicts",
        run, len(tracks), sum(t.points for t in tracks.values()), verdicts,
    )  # fmt: skip
    return paths


def build_parser() -> argparse.ArgumentParser:
    """The command line of ``sailfleet plot``."""
    parser = argparse.ArgumentParser(
        prog="sailfleet plot",
        description="PNG plots of a run recorded by `sailfleet monitor --db FILE`: trajectories, cross-track "
        "error over time, safety-verdict timeline. Needs matplotlib (pip install 'sailfleet[plot]').",
    )
    parser.add_argument("--db", required=True, metavar="FILE", help="the recording (SQLite)")
    parser.add_argument("--out", default="out/plot", metavar="DIR", help="output directory (default out/plot)")
    parser.add_argument("--run", type=run_arg, default=None, help="which recorded run (default: the last)")
    parser.add_argument("--log-level", type=str.upper, choices=("DEBUG", "INFO", "WARNING", "ERROR"), default="INFO")
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Run ``sailfleet plot``: 0 when the plots are written, 2 when the ``--db`` recording is refused (no such
    file, not a recording, no such run: docs/contract.md §3), 1 when they cannot be written (message says why)."""
    args = build_parser().parse_args(None if argv is None else list(argv))
    runtime.setup_logging(args.log_level)
    try:
        paths = render(args.db, args.out, run=args.run)
    except RecorderError as exc:
        log.error("plot: %s", exc)
        return 2
    except (SailfleetError, OSError) as exc:
        log.error("plot: %s", exc)
        return 1
    for path in paths:
        log.info("wrote %s", path)
    return 0
