"""GPX 1.1 and GeoJSON tracks per boat from a voyage recording (``sailfleet monitor --db FILE --export DIR``).

For every boat of the run, ``DIR/<boat_id>.gpx`` and ``DIR/<boat_id>.geojson``:

- **GPX 1.1** (http://www.topografix.com/GPX/1/1, the schema OpenCPN and QGIS read): the boat's latest mission
  as a ``<rte>`` (one ``<rtept>`` per waypoint), then one ``<trk>`` with one ``<trkseg>`` per continuous piece
  of track (a new segment when the sender's clock ``t`` goes back: a new run of the same boat id). Each
  ``<trkpt lat lon>`` has ``<time>`` (ISO 8601 UTC) only when ``t`` is a UNIX time (after 2000-01-01);
  simulation times (seconds since the start) are not dates, so they go, with heading, speed over ground,
  course, cross-track error and mode, into ``<extensions>`` under the namespace :data:`SAILFLEET_NS`
  (allowed by GPX 1.1's ``extensionsType``; readers that do not know it ignore it).
- **GeoJSON** (RFC 7946): a FeatureCollection with one ``MultiLineString`` feature per boat (one line per
  segment, positions ``[lon, lat]`` in WGS84 degrees, as RFC 7946 §3.1.1 orders them) whose properties hold
  ``boat_id``, ``mmsi``, ``kind: "track"``, the per-point times ``t`` (same nesting as the coordinates),
  ``t_start``/``t_end``/``points``; and the mission as a ``LineString`` feature (``kind: "mission"``,
  ``mission_id``, ``corridor_m``).

Element order inside ``<gpx>``, ``<rte>``, ``<trk>`` and ``<trkpt>`` follows the schema's sequences
(metadata, rte, trk; name before rtept/trkseg; time before extensions), which strict validators check.
"""

from __future__ import annotations

import json
import sqlite3
import xml.etree.ElementTree as ET
from dataclasses import dataclass, field
from datetime import UTC, datetime
from pathlib import Path
from typing import Any, Final

from common.errors import MessageError
from common.messages import Mission, decode
from services.recording.recorder import RecorderError, latest_run, open_readonly

__all__ = [
    "GPX_NS",
    "SAILFLEET_NS",
    "BoatTrack",
    "TrackPoint",
    "export_tracks",
    "read_tracks",
    "to_geojson",
    "to_gpx",
]

GPX_NS: Final = "http://www.topografix.com/GPX/1/1"
SAILFLEET_NS: Final = "https://sailfleet.invalid/gpx/1"
_XSI: Final = "http://www.w3.org/2001/XMLSchema-instance"
_SCHEMA_LOCATION: Final = f"{GPX_NS} http://www.topografix.com/GPX/1/1/gpx.xsd"
#: ``t`` at or after this (2000-01-01T00:00:00Z) is a UNIX time; before it, simulation seconds.
_EPOCH_FLOOR_S: Final = 946_684_800.0


@dataclass(frozen=True, slots=True)
class TrackPoint:
    """One recorded BoatStatus reduced to what a track needs (wire units: degrees, m/s, metres)."""

    t: float
    lat_deg: float
    lon_deg: float
    heading_deg: float
    sog_mps: float
    cog_deg: float
    cross_track_m: float
    mode: str


@dataclass
class BoatTrack:
    """A boat's track as segments (lists of points in receive order) and its latest recorded mission."""

    boat_id: str
    mmsi: int | None = None
    segments: list[list[TrackPoint]] = field(default_factory=list)
    mission: Mission | None = None

    @property
    def points(self) -> int:
        return sum(len(s) for s in self.segments)


def read_tracks(conn: sqlite3.Connection, run: int | None = None) -> dict[str, BoatTrack]:
    """Every boat's track of ``run`` (default: the last run) from an open recording, by boat id (sorted).

    A point whose ``t`` is not after the previous one is a duplicate or reordered status, dropped, unless ``t``
    went back by more than 5 s: then a new segment starts (a new run of the same boat id).
    """
    if run is None:
        run = latest_run(conn)
        if run is None:
            return {}
    tracks: dict[str, BoatTrack] = {}
    rows = conn.execute(
        "SELECT boat_id, mmsi, t, lat_deg, lon_deg, heading_deg, sog_mps, cog_deg, cross_track_m, mode "
        "FROM status WHERE run = ? ORDER BY boat_id, rx_s, id",
        (run,),
    )
    for boat_id, mmsi, t, lat, lon, hdg, sog, cog, e, mode in rows:
        track = tracks.get(boat_id)
        if track is None:
            track = tracks[boat_id] = BoatTrack(boat_id=boat_id)
        if mmsi is not None:
            track.mmsi = int(mmsi)
        point = TrackPoint(t, lat, lon, hdg, sog, cog, e, mode)
        if not track.segments:
            track.segments.append([point])
            continue
        last = track.segments[-1][-1]
        if t < last.t - 5.0:
            track.segments.append([point])
        elif t > last.t:
            track.segments[-1].append(point)
    for boat_id, raw in conn.execute(
        "SELECT boat_id, raw FROM mission WHERE run = ? ORDER BY rx_s, id", (run,)
    ).fetchall():
        if boat_id in tracks:
            try:
                tracks[boat_id].mission = decode(Mission, raw)
            except MessageError:
                continue  # recorded valid; a schema change since would land here
    return dict(sorted(tracks.items()))


def _num(x: float) -> str:
    return repr(float(x))


def _iso(t: float) -> str:
    return datetime.fromtimestamp(t, tz=UTC).isoformat(timespec="milliseconds").replace("+00:00", "Z")


def to_gpx(track: BoatTrack, *, creator: str = "sailfleet monitor") -> str:
    """The GPX 1.1 document of one boat (see the module docstring), as UTF-8 XML text."""
    ET.register_namespace("", GPX_NS)
    ET.register_namespace("sf", SAILFLEET_NS)
    ET.register_namespace("xsi", _XSI)
    g = f"{{{GPX_NS}}}"
    s = f"{{{SAILFLEET_NS}}}"
    root = ET.Element(f"{g}gpx", {"version": "1.1", "creator": creator, f"{{{_XSI}}}schemaLocation": _SCHEMA_LOCATION})
    meta = ET.SubElement(root, f"{g}metadata")
    ET.SubElement(meta, f"{g}name").text = f"sailfleet {track.boat_id}"
    ET.SubElement(meta, f"{g}desc").text = (
        f"track of boat {track.boat_id}" + (f" (MMSI {track.mmsi})" if track.mmsi else "") + " recorded by sailfleet"
    )
    if track.mission is not None:
        rte = ET.SubElement(root, f"{g}rte")
        ET.SubElement(rte, f"{g}name").text = f"{track.boat_id} mission {track.mission.mission_id}"
        ET.SubElement(rte, f"{g}desc").text = f"corridor r = {track.mission.corridor_m:g} m"
        for i, w in enumerate(track.mission.waypoints):
            pt = ET.SubElement(rte, f"{g}rtept", {"lat": _num(w.lat_deg), "lon": _num(w.lon_deg)})
            ET.SubElement(pt, f"{g}name").text = f"WP{i}"
    trk = ET.SubElement(root, f"{g}trk")
    ET.SubElement(trk, f"{g}name").text = track.boat_id
    for segment in track.segments:
        seg = ET.SubElement(trk, f"{g}trkseg")
        for p in segment:
            pt = ET.SubElement(seg, f"{g}trkpt", {"lat": _num(p.lat_deg), "lon": _num(p.lon_deg)})
            if p.t >= _EPOCH_FLOOR_S:
                ET.SubElement(pt, f"{g}time").text = _iso(p.t)
            ext = ET.SubElement(pt, f"{g}extensions")
            for name, value in (
                ("t_s", _num(p.t)),
                ("heading_deg", _num(p.heading_deg)),
                ("sog_mps", _num(p.sog_mps)),
                ("cog_deg", _num(p.cog_deg)),
                ("cross_track_m", _num(p.cross_track_m)),
                ("mode", p.mode),
            ):
                ET.SubElement(ext, f"{s}{name}").text = value
    ET.indent(root, space=" ")
    return '<?xml version="1.0" encoding="UTF-8"?>\n' + ET.tostring(root, encoding="unicode") + "\n"


def to_geojson(track: BoatTrack) -> dict[str, Any]:
    """The GeoJSON FeatureCollection of one boat (see the module docstring)."""
    features: list[dict[str, Any]] = []
    if track.segments:
        times = [[p.t for p in seg] for seg in track.segments]
        features.append(
            {
                "type": "Feature",
                "geometry": {
                    "type": "MultiLineString",
                    "coordinates": [[[p.lon_deg, p.lat_deg] for p in seg] for seg in track.segments],
                },
                "properties": {
                    "kind": "track",
                    "boat_id": track.boat_id,
                    "mmsi": track.mmsi,
                    "points": track.points,
                    "t_start": track.segments[0][0].t,
                    "t_end": track.segments[-1][-1].t,
                    "t": times,
                },
            }
        )
    if track.mission is not None:
        features.append(
            {
                "type": "Feature",
                "geometry": {
                    "type": "LineString",
                    "coordinates": [[w.lon_deg, w.lat_deg] for w in track.mission.waypoints],
                },
                "properties": {
                    "kind": "mission",
                    "boat_id": track.boat_id,
                    "mission_id": track.mission.mission_id,
                    "corridor_m": track.mission.corridor_m,
                },
            }
        )
    return {"type": "FeatureCollection", "features": features}


def export_tracks(db: str | Path, out_dir: str | Path, *, run: int | None = None) -> list[Path]:
    """Write ``<boat_id>.gpx`` and ``<boat_id>.geojson`` for every boat of ``run`` (default: last) into
    ``out_dir`` (created). Returns the files written. Boat ids are safe file names (common.keys.ID_PATTERN).

    Raises:
        RecorderError: ``db`` is not a readable sailfleet recording, or ``run`` is not in it.
        OSError: ``out_dir`` cannot be written.
    """
    conn = open_readonly(db)
    try:
        if run is not None and conn.execute("SELECT 1 FROM runs WHERE run = ?", (run,)).fetchone() is None:
            raise RecorderError(f"--db {db}: no run {run}")
        tracks = read_tracks(conn, run)
    finally:
        conn.close()
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    written: list[Path] = []
    for boat_id, track in tracks.items():
        gpx = out / f"{boat_id}.gpx"
        gpx.write_text(to_gpx(track), encoding="utf-8")
        geo = out / f"{boat_id}.geojson"
        geo.write_text(json.dumps(to_geojson(track), separators=(",", ":"), allow_nan=False) + "\n", encoding="utf-8")
        written += [gpx, geo]
    return written
