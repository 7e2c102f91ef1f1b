"""services.recording.recorder: schema, writer thread (batches, commit latency), runs, reading back."""

from __future__ import annotations

import sqlite3
import time
from pathlib import Path

import pytest

from common.messages import encode
from services.recording.recorder import (
    DEDUPE_WINDOW,
    SCHEMA_VERSION,
    TABLES,
    Recorder,
    RecorderError,
    latest_run,
    open_readonly,
    read_messages,
    table_counts,
)
from tests.unit.test_monitor_state import command, mission, snapshot, status, verdict

EXPECTED_COLUMNS = {
    "status": {"id", "run", "rx_s", "key", "boat_id", "mmsi", "t", "lat_deg", "lon_deg", "heading_deg", "sog_mps",
               "cog_deg", "mode", "leg_index", "cross_track_m", "tack", "anchor_until", "raw"},
    "command": {"id", "run", "rx_s", "key", "boat_id", "t", "rudder_rad", "sail_max_rad", "mode", "raw"},
    "mission": {"id", "run", "rx_s", "key", "boat_id", "mission_id", "corridor_m", "n_waypoints", "source", "raw"},
    "verdict": {"id", "run", "rx_s", "key", "boat_id", "t", "horizon_s", "proven_safe", "action", "anchor_until",
                "evade_course_deg", "n_threats", "threats", "valid_until", "raw"},
    "contacts": {"id", "run", "rx_s", "key", "t", "n_contacts", "raw"},
    "encounter": {"id", "run", "rx_s", "key", "source", "t", "t_cpa", "rank", "ended_by", "distance_m",
                  "relative_speed_mps", "a_id", "b_kind", "b_id", "a_bearing_deg", "a_other_passed", "raw"},
    "alive": {"id", "run", "rx_s", "key", "role", "service_id", "alive"},
    "runs": {"run", "started_s", "stopped_s", "prefix", "note"},
    "meta": {"name", "value"},
}  # fmt: skip


def _fill(rec: Recorder, n: int) -> None:
    for i in range(n):
        s = status(t=float(i), lat=48.25 + i * 1e-5)
        rec.record_status(1000.0 + i, "boat/b1/status", s, encode(s))
    c = command()
    rec.record_command(1000.5, "boat/b1/command", c, encode(c))
    m = mission()
    rec.record_mission(999.0, "boat/b1/mission", m, encode(m), source="query")
    v = verdict(safe=False, threats=(228100101, 228100102))
    rec.record_verdict(1001.5, "boat/b1/safety", v, encode(v))
    sn = snapshot(mmsis=(228100101, 228100102, 228100103))
    rec.record_contacts(1002.5, "traffic/contacts", sn, encode(sn))
    rec.record_alive(998.0, "alive/boat/b1", "boat", "b1", True)


def test_schema_columns_and_wal(tmp_path: Path) -> None:
    db = tmp_path / "v.sqlite"
    Recorder(db).close()
    conn = sqlite3.connect(db)
    for table, columns in EXPECTED_COLUMNS.items():
        got = {row[1] for row in conn.execute(f"PRAGMA table_info({table})")}
        assert got == columns, table
    assert conn.execute("PRAGMA journal_mode").fetchone()[0] == "wal"
    assert conn.execute("SELECT value FROM meta WHERE name='schema_version'").fetchone()[0] == str(SCHEMA_VERSION)
    conn.close()


def test_rows_and_key_fields(tmp_path: Path) -> None:
    db = tmp_path / "v.sqlite"
    with Recorder(db, prefix="fleet") as rec:
        _fill(rec, 7)
    assert rec.written == 12
    assert rec.dropped == 0
    conn = open_readonly(db)
    assert table_counts(conn) == {
        "status": 7, "command": 1, "mission": 1, "verdict": 1, "contacts": 1, "encounter": 0, "alive": 1,
    }  # fmt: skip
    row = conn.execute("SELECT boat_id, t, lat_deg, mode, tack, raw FROM status ORDER BY id DESC LIMIT 1").fetchone()
    assert row[:5] == ("b1", 6.0, pytest.approx(48.25006), "follow", 1)
    assert row[5].encode() == encode(status(t=6.0, lat=48.25 + 6 * 1e-5))
    v = conn.execute("SELECT proven_safe, action, n_threats, threats FROM verdict").fetchone()
    assert v == (0, "anchor", 2, "[228100101, 228100102]")
    assert conn.execute("SELECT n_contacts FROM contacts").fetchone() == (3,)
    assert conn.execute("SELECT source, n_waypoints FROM mission").fetchone() == ("query", 2)
    assert conn.execute("SELECT prefix, stopped_s IS NOT NULL FROM runs").fetchone() == ("fleet", 1)
    conn.close()


def test_commits_within_a_second_without_close(tmp_path: Path) -> None:
    """A killed monitor loses at most the last second: rows are visible to another reader before close()."""
    db = tmp_path / "v.sqlite"
    rec = Recorder(db, commit_interval_s=0.25)
    try:
        s = status()
        start = time.monotonic()
        rec.record_status(1.0, "boat/b1/status", s, encode(s))
        conn = open_readonly(db)
        deadline = start + 5.0
        while table_counts(conn)["status"] < 1 and time.monotonic() < deadline:
            time.sleep(0.02)
        latency = time.monotonic() - start
        conn.close()
        assert latency < 1.0, f"row committed after {latency:.2f} s"
    finally:
        rec.close()


def test_runs_append_and_read_messages_in_receive_order(tmp_path: Path) -> None:
    db = tmp_path / "v.sqlite"
    with Recorder(db) as rec:
        _fill(rec, 2)
    with Recorder(db) as rec2:
        _fill(rec2, 3)
    assert rec2.run == rec.run + 1
    conn = open_readonly(db)
    assert latest_run(conn) == rec2.run
    assert table_counts(conn, rec.run)["status"] == 2
    assert table_counts(conn, rec2.run)["status"] == 3
    messages = list(read_messages(conn, run=rec2.run))
    assert [m.rx_s for m in messages] == sorted(m.rx_s for m in messages)
    assert [m.table for m in messages] == ["status", "command", "status", "verdict", "status", "contacts"]
    assert messages[1].key == "boat/b1/command"
    assert messages[1].raw == encode(command())
    with pytest.raises(ValueError, match="unknown message table"):
        list(read_messages(conn, run=1, tables=("nope",)))
    conn.close()


def test_queue_full_drops_and_counts(tmp_path: Path) -> None:
    rec = Recorder(tmp_path / "v.sqlite", max_queue=1)
    for i in range(2000):
        s = status(t=float(i))
        rec.record_status(1.0, "boat/b1/status", s, encode(s))
    rec.close()
    assert rec.dropped > 0
    assert rec.written + rec.dropped == 2000


def test_statuses_and_verdicts_are_recorded_once_per_boat_and_time(tmp_path: Path) -> None:
    db = tmp_path / "v.sqlite"
    with Recorder(db) as rec:
        for t in (1.0, 2.0, 1.0, 3.0, 2.0):  # a recovered sample arriving again
            for boat in ("b1", "b2"):
                s = status(boat_id=boat, t=t)
                rec.record_status(10.0 + t, f"boat/{boat}/status", s, encode(s))
        for t in (10.0, 10.0, 20.0):
            v = verdict(t=t)
            rec.record_verdict(t, "boat/b1/safety", v, encode(v))
        c = command()  # commands are not de-duplicated (never recovered)
        rec.record_command(1.0, "boat/b1/command", c, encode(c))
        rec.record_command(1.0, "boat/b1/command", c, encode(c))
    assert rec.duplicates == 4 + 1
    conn = open_readonly(db)
    rows = conn.execute("SELECT boat_id, t FROM status ORDER BY boat_id, t").fetchall()
    assert rows == [("b1", 1.0), ("b1", 2.0), ("b1", 3.0), ("b2", 1.0), ("b2", 2.0), ("b2", 3.0)]
    assert table_counts(conn)["verdict"] == 2
    assert table_counts(conn)["command"] == 2
    conn.close()


def test_the_dedupe_memory_is_bounded(tmp_path: Path) -> None:
    with Recorder(tmp_path / "v.sqlite") as rec:
        for i in range(DEDUPE_WINDOW + 1):
            s = status(t=float(i))
            rec.record_status(1.0, "boat/b1/status", s, encode(s))
        old = status(t=0.0)  # forgotten: beyond the window
        rec.record_status(1.0, "boat/b1/status", old, encode(old))
        recent = status(t=float(DEDUPE_WINDOW))
        rec.record_status(1.0, "boat/b1/status", recent, encode(recent))
    assert rec.duplicates == 1
    assert rec.written == DEDUPE_WINDOW + 2


def test_bad_files(tmp_path: Path) -> None:
    with pytest.raises(RecorderError, match="no such file"):
        open_readonly(tmp_path / "missing.sqlite")
    junk = tmp_path / "junk.sqlite"
    junk.write_bytes(b"this is not sqlite at all" * 100)
    with pytest.raises(RecorderError, match=r"junk\.sqlite"):
        open_readonly(junk)
    with pytest.raises(RecorderError, match=r"junk\.sqlite"):
        Recorder(junk)
    other = tmp_path / "other.sqlite"
    sqlite3.connect(other).execute("CREATE TABLE x (y)").connection.close()
    with pytest.raises(RecorderError, match="not a sailfleet recording"):
        open_readonly(other)
    with pytest.raises(RecorderError, match="commit_interval_s"):
        Recorder(tmp_path / "v.sqlite", commit_interval_s=0.0)


def test_tables_constant_matches_schema() -> None:
    assert set(TABLES) <= set(EXPECTED_COLUMNS)


def test_encounter_events_are_recorded_with_their_key_fields(tmp_path: Path) -> None:
    from tests.unit.test_monitor_state import encounter

    db = tmp_path / "v.sqlite"
    with Recorder(db) as rec:
        for source, d in (("sim", 4.0), ("traffic", 80.0)):
            e = encounter(source=source, distance_m=d)
            rec.record_encounter(1000.0 + d, f"encounters/{source}", e, encode(e))
    conn = open_readonly(db)
    rows = conn.execute(
        "SELECT source, rank, ended_by, distance_m, a_id, b_kind, b_id, a_other_passed, raw FROM encounter ORDER BY id"
    ).fetchall()
    assert [r[:8] for r in rows] == [
        ("sim", "collision", "opened", 4.0, "b1", "contact", "228100101", "ahead"),
        ("traffic", "near_miss", "opened", 80.0, "b1", "contact", "228100101", "ahead"),
    ]
    assert rows[0][8].encode() == encode(encounter(source="sim", distance_m=4.0))
    (msg,) = [m for m in read_messages(conn, run=1, tables=("encounter",)) if m.key == "encounters/sim"]
    assert msg.raw == encode(encounter(source="sim", distance_m=4.0))
    conn.close()


def test_an_older_recording_without_the_encounter_table_still_counts(tmp_path: Path) -> None:
    db = tmp_path / "v.sqlite"
    Recorder(db).close()
    conn = sqlite3.connect(db)
    conn.execute("DROP TABLE encounter")
    conn.commit()
    conn.close()
    ro = open_readonly(db)
    assert table_counts(ro)["encounter"] == 0
    ro.close()
