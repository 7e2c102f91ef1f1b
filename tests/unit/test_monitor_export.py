"""services.recording.export: GPX 1.1 (XML parse, namespace, schema order) and GeoJSON (RFC 7946 structure)."""

from __future__ import annotations

import json
import tempfile
import xml.etree.ElementTree as ET
from pathlib import Path

import pytest

from common.messages import encode
from services.recording.export import GPX_NS, SAILFLEET_NS, BoatTrack, export_tracks, read_tracks, to_geojson, to_gpx
from services.recording.recorder import Recorder, RecorderError, open_readonly
from tests.unit.test_monitor_state import mission, status

G = f"{{{GPX_NS}}}"
# GPX 1.1 xsd sequences (only the elements we write): children must appear in this order.
GPX_ORDER = ["metadata", "wpt", "rte", "trk", "extensions"]
TRKPT_ORDER = ["ele", "time", "name", "extensions"]


def _record(db: Path, points: list[tuple[str, float, float, float]], *, with_mission: bool = True) -> None:
    with Recorder(db) as rec:
        if with_mission:
            m = mission("b1")
            rec.record_mission(0.5, "boat/b1/mission", m, encode(m))
        for i, (boat_id, t, lat, lon) in enumerate(points):
            s = status(boat_id, t=t, lat=lat, lon=lon)
            rec.record_status(1.0 + i, f"boat/{boat_id}/status", s, encode(s))


def _order_ok(children: list[str], order: list[str]) -> bool:
    ranks = [order.index(c) for c in children]
    return ranks == sorted(ranks)


def test_gpx_is_valid_1_1_with_route_segments_and_extensions(tmp_path: Path) -> None:
    db = tmp_path / "v.sqlite"
    pts = [
        ("b1", 11.0, 48.25, -4.95),
        ("b1", 12.0, 48.2501, -4.9499),
        ("b1", 12.0, 48.0, -4.0),  # duplicate t
        ("b1", 13.0, 48.2502, -4.9498),
        ("b1", 1.0, 48.26, -4.96),
        ("b1", 2.0, 48.2601, -4.9599),
    ]  # new run
    _record(db, pts)  # fmt: skip
    written = export_tracks(db, tmp_path / "out")
    assert [p.name for p in written] == ["b1.gpx", "b1.geojson"]
    root = ET.parse(written[0]).getroot()
    assert root.tag == f"{G}gpx"
    assert root.get("version") == "1.1"
    assert root.get("creator")
    assert _order_ok([c.tag.removeprefix(G) for c in root], GPX_ORDER)
    rte = root.find(f"{G}rte")
    assert rte is not None
    assert [(float(p.get("lat", "nan")), float(p.get("lon", "nan"))) for p in rte.findall(f"{G}rtept")] == [
        (48.25, -4.95),
        (48.26, -4.94),
    ]
    segs = root.findall(f"{G}trk/{G}trkseg")
    assert [len(s.findall(f"{G}trkpt")) for s in segs] == [3, 2]
    first = segs[0].findall(f"{G}trkpt")
    assert [(float(p.get("lat", "nan")), float(p.get("lon", "nan"))) for p in first] == [
        (48.25, -4.95), (48.2501, -4.9499), (48.2502, -4.9498)
    ]  # fmt: skip
    for p in root.iter(f"{G}trkpt"):
        assert -90 <= float(p.get("lat", "nan")) <= 90
        assert _order_ok([c.tag.removeprefix(G) for c in p], TRKPT_ORDER)
        assert p.find(f"{G}time") is None  # simulation seconds are not dates
        ext = p.find(f"{G}extensions")
        assert ext is not None
        assert ext.find(f"{{{SAILFLEET_NS}}}mode") is not None
    assert first[1].findtext(f"{G}extensions/{{{SAILFLEET_NS}}}t_s") == "12.0"


def test_gpx_time_for_unix_times() -> None:
    track = read_tracks_from([("b1", 1_797_000_000.5, 48.25, -4.95)])
    root = ET.fromstring(to_gpx(track["b1"]))
    assert root.findtext(f"{G}trk/{G}trkseg/{G}trkpt/{G}time") == "2026-12-11T14:40:00.500Z"


def read_tracks_from(points: list[tuple[str, float, float, float]]) -> dict[str, BoatTrack]:
    with tempfile.TemporaryDirectory() as d:
        db = Path(d) / "v.sqlite"
        _record(db, points, with_mission=False)
        conn = open_readonly(db)
        try:
            return read_tracks(conn)
        finally:
            conn.close()


def test_geojson_structure(tmp_path: Path) -> None:
    db = tmp_path / "v.sqlite"
    _record(db, [("b1", 1.0, 48.25, -4.95), ("b1", 2.0, 48.2501, -4.9499), ("b2", 1.0, 48.3, -4.8)])
    written = export_tracks(db, tmp_path / "out")
    assert sorted(p.name for p in written) == ["b1.geojson", "b1.gpx", "b2.geojson", "b2.gpx"]
    doc = json.loads((tmp_path / "out" / "b1.geojson").read_text())
    assert doc["type"] == "FeatureCollection"
    track, route = doc["features"]
    assert track["type"] == "Feature"
    assert track["geometry"]["type"] == "MultiLineString"
    assert track["geometry"]["coordinates"] == [[[-4.95, 48.25], [-4.9499, 48.2501]]]  # [lon, lat] (RFC 7946)
    props = track["properties"]
    assert props["kind"] == "track"
    assert props["boat_id"] == "b1"
    assert props["t"] == [[1.0, 2.0]]
    assert props["points"] == 2
    assert (props["t_start"], props["t_end"]) == (1.0, 2.0)
    assert route["geometry"] == {"type": "LineString", "coordinates": [[-4.95, 48.25], [-4.94, 48.26]]}
    assert route["properties"]["corridor_m"] == 40.0
    doc2 = json.loads((tmp_path / "out" / "b2.geojson").read_text())
    assert [f["properties"]["kind"] for f in doc2["features"]] == ["track"]  # no mission recorded for b2
    for feature in doc["features"] + doc2["features"]:
        assert set(feature) == {"type", "geometry", "properties"}


def test_empty_and_bad(tmp_path: Path) -> None:
    db = tmp_path / "v.sqlite"
    Recorder(db).close()
    assert export_tracks(db, tmp_path / "out") == []
    with pytest.raises(RecorderError, match="no run 7"):
        export_tracks(db, tmp_path / "out", run=7)
    with pytest.raises(RecorderError, match="no such file"):
        export_tracks(tmp_path / "nope.sqlite", tmp_path / "out")
    assert to_geojson(read_tracks_from([("b1", 1.0, 48.25, -4.95)])["b1"])["features"][0]["properties"]["points"] == 1
