"""The voyage recorder: every status, command, mission, verdict, contact snapshot, encounter event and
liveliness change of a run, in one SQLite database (schema below and in docs/monitor.md).

Writes go through a queue to one writer thread that owns the connection: bus callbacks (Zenoh threads) only
append a tuple, never touch SQLite. The writer inserts whatever has arrived in one transaction and commits
at least every ``commit_interval_s`` (default 0.25 s) while rows are pending, so a monitor killed with
SIGKILL loses at most the rows received in the last ``commit_interval_s`` + ``_WAIT_S`` (< 1 s). The database
runs in WAL mode (readers, e.g. ``sailfleet plot`` or ``replay``, never block the writer) with
``synchronous=NORMAL``: a committed transaction survives a crash of the process; only a power loss may lose
the last commits (never corrupt the file).

Schema (version :data:`SCHEMA_VERSION`): one table per message kind with its key fields as columns and the
payload exactly as received (``raw``, UTF-8 JSON) so that ``sailfleet replay`` republishes the same bytes.
Every row has ``run`` (the ``runs`` row of the monitor process that recorded it), ``rx_s`` (UNIX seconds
when the monitor received it: the timing replay reproduces) and ``key`` (the key *relative to* the key-space
root ``{prefix}/@v1/``, e.g. ``boat/b1/status``, so a replay can use another prefix). ``t`` is the sender's
clock (UNIX epoch or simulation time, docs/contract.md §1).

Statuses and verdicts are recorded once per ``(boat, t)``: the monitor subscribes with recovery (statuses a
boat published during a link cut arrive when the link is back, docs/deploy.md), and a recovered sample may
also reach the monitor live, or twice through two routers; a second copy is counted in
:attr:`Recorder.duplicates`, not written. The memory of what was seen is bounded: the last
:data:`DEDUPE_WINDOW` times per boat and table (about 70 minutes of statuses at one a second).
"""

from __future__ import annotations

import collections
import json
import logging
import queue
import sqlite3
import threading
import time
from collections.abc import Callable, Iterator, Sequence
from contextlib import closing, contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Final

from common.errors import ConfigError, ServiceError
from common.messages import ActuatorCommand, BoatStatus, ContactSnapshot, EncounterEvent, Mission, SafetyVerdict

__all__ = [
    "SCHEMA",
    "SCHEMA_VERSION",
    "TABLES",
    "RecordedMessage",
    "Recorder",
    "RecorderError",
    "latest_run",
    "open_readonly",
    "read_messages",
    "table_counts",
]

log = logging.getLogger(__name__)

SCHEMA_VERSION: Final = 1
#: The message tables (``alive`` and ``runs`` are bookkeeping, not republished by replay).
TABLES: Final = ("status", "command", "mission", "verdict", "contacts", "encounter")

SCHEMA: Final = """
CREATE TABLE IF NOT EXISTS meta (
    name  TEXT PRIMARY KEY,
    value TEXT NOT NULL
);
CREATE TABLE IF NOT EXISTS runs (
    run        INTEGER PRIMARY KEY,
    started_s  REAL NOT NULL,          -- UNIX seconds
    stopped_s  REAL,                   -- UNIX seconds, NULL while running or after a crash
    prefix     TEXT NOT NULL,          -- the key-space prefix recorded (keys below are relative to it)
    note       TEXT NOT NULL DEFAULT ''
);
CREATE TABLE IF NOT EXISTS status (
    id INTEGER PRIMARY KEY, run INTEGER NOT NULL, rx_s REAL NOT NULL, key TEXT NOT NULL,
    boat_id TEXT NOT NULL, mmsi INTEGER, t REAL NOT NULL, lat_deg REAL NOT NULL, lon_deg REAL NOT NULL,
    heading_deg REAL NOT NULL, sog_mps REAL NOT NULL, cog_deg REAL NOT NULL, mode TEXT NOT NULL,
    leg_index INTEGER NOT NULL, cross_track_m REAL NOT NULL, tack INTEGER NOT NULL, anchor_until REAL,
    raw TEXT NOT NULL
);
CREATE INDEX IF NOT EXISTS status_boat_t ON status (run, boat_id, t);
CREATE TABLE IF NOT EXISTS command (
    id INTEGER PRIMARY KEY, run INTEGER NOT NULL, rx_s REAL NOT NULL, key TEXT NOT NULL,
    boat_id TEXT NOT NULL, t REAL NOT NULL, rudder_rad REAL NOT NULL, sail_max_rad REAL NOT NULL,
    mode TEXT NOT NULL, raw TEXT NOT NULL
);
CREATE INDEX IF NOT EXISTS command_boat_t ON command (run, boat_id, t);
CREATE TABLE IF NOT EXISTS mission (
    id INTEGER PRIMARY KEY, run INTEGER NOT NULL, rx_s REAL NOT NULL, key TEXT NOT NULL,
    boat_id TEXT NOT NULL, mission_id TEXT NOT NULL, corridor_m REAL NOT NULL, n_waypoints INTEGER NOT NULL,
    source TEXT NOT NULL,              -- 'put' (published) or 'query' (answer to the monitor's query)
    raw TEXT NOT NULL
);
CREATE TABLE IF NOT EXISTS verdict (
    id INTEGER PRIMARY KEY, run INTEGER NOT NULL, rx_s REAL NOT NULL, key TEXT NOT NULL,
    boat_id TEXT NOT NULL, t REAL NOT NULL, horizon_s REAL NOT NULL, proven_safe INTEGER NOT NULL,
    action TEXT NOT NULL, anchor_until REAL, evade_course_deg REAL, n_threats INTEGER NOT NULL,
    threats TEXT NOT NULL,             -- JSON array of MMSI
    valid_until REAL NOT NULL, raw TEXT NOT NULL
);
CREATE INDEX IF NOT EXISTS verdict_boat_t ON verdict (run, boat_id, t);
CREATE TABLE IF NOT EXISTS contacts (
    id INTEGER PRIMARY KEY, run INTEGER NOT NULL, rx_s REAL NOT NULL, key TEXT NOT NULL,
    t REAL NOT NULL, n_contacts INTEGER NOT NULL, raw TEXT NOT NULL
);
CREATE TABLE IF NOT EXISTS encounter (
    id INTEGER PRIMARY KEY, run INTEGER NOT NULL, rx_s REAL NOT NULL, key TEXT NOT NULL,
    source TEXT NOT NULL,              -- 'sim' (the simulator's truth) or 'traffic' (AIS and statuses)
    t REAL NOT NULL, t_cpa REAL NOT NULL, rank TEXT NOT NULL, ended_by TEXT NOT NULL,
    distance_m REAL NOT NULL, relative_speed_mps REAL NOT NULL,
    a_id TEXT NOT NULL,                -- always one of our boats
    b_kind TEXT NOT NULL, b_id TEXT NOT NULL,
    a_bearing_deg REAL, a_other_passed TEXT, raw TEXT NOT NULL
);
CREATE INDEX IF NOT EXISTS encounter_t ON encounter (run, t);
CREATE TABLE IF NOT EXISTS alive (
    id INTEGER PRIMARY KEY, run INTEGER NOT NULL, rx_s REAL NOT NULL, key TEXT NOT NULL,
    role TEXT NOT NULL, service_id TEXT NOT NULL, alive INTEGER NOT NULL
);
"""

_INSERT: Final = {
    "status": "INSERT INTO status (run, rx_s, key, boat_id, mmsi, t, lat_deg, lon_deg, heading_deg, sog_mps, "
    "cog_deg, mode, leg_index, cross_track_m, tack, anchor_until, raw) VALUES (?,?,?,?,?,?,?,?,?,?,?,?,?,?,?,?,?)",
    "command": "INSERT INTO command (run, rx_s, key, boat_id, t, rudder_rad, sail_max_rad, mode, raw) "
    "VALUES (?,?,?,?,?,?,?,?,?)",
    "mission": "INSERT INTO mission (run, rx_s, key, boat_id, mission_id, corridor_m, n_waypoints, source, raw) "
    "VALUES (?,?,?,?,?,?,?,?,?)",
    "verdict": "INSERT INTO verdict (run, rx_s, key, boat_id, t, horizon_s, proven_safe, action, anchor_until, "
    "evade_course_deg, n_threats, threats, valid_until, raw) VALUES (?,?,?,?,?,?,?,?,?,?,?,?,?,?)",
    "contacts": "INSERT INTO contacts (run, rx_s, key, t, n_contacts, raw) VALUES (?,?,?,?,?,?)",
    "encounter": "INSERT INTO encounter (run, rx_s, key, source, t, t_cpa, rank, ended_by, distance_m, "
    "relative_speed_mps, a_id, b_kind, b_id, a_bearing_deg, a_other_passed, raw) "
    "VALUES (?,?,?,?,?,?,?,?,?,?,?,?,?,?,?,?)",
    "alive": "INSERT INTO alive (run, rx_s, key, role, service_id, alive) VALUES (?,?,?,?,?,?)",
}

#: Longest wait of the writer for a new row before it commits what is pending (seconds).
_WAIT_S: Final = 0.25
#: Rows drained between two looks at the clock (the commit deadline) under a flood.
_MAX_BATCH: Final = 1000
#: Rows queued beyond this are dropped and counted (a writer that cannot keep up must not eat the memory).
DEFAULT_MAX_QUEUE: Final = 200_000
#: Times remembered per boat and table for de-duplication (module docstring).
DEDUPE_WINDOW: Final = 4096


class _Recent:
    """The last ``window`` keys seen per boat: ``first(boat, t)`` is True once per pair (thread-safe)."""

    def __init__(self, window: int) -> None:
        self._window = window
        self._seen: dict[str, tuple[set[float], collections.deque[float]]] = {}
        self._lock = threading.Lock()

    def first(self, boat_id: str, t: float) -> bool:
        with self._lock:
            entry = self._seen.get(boat_id)
            if entry is None:
                entry = self._seen[boat_id] = (set(), collections.deque())
            seen, order = entry
            if t in seen:
                return False
            seen.add(t)
            order.append(t)
            if len(order) > self._window:
                seen.discard(order.popleft())
            return True


class RecorderError(ServiceError):
    """The database cannot be opened or written (bad path, not a sailfleet recording, newer schema)."""


@dataclass(frozen=True, slots=True)
class RecordedMessage:
    """One recorded message as replay needs it: when it was received, its relative key, its exact payload."""

    table: str
    rx_s: float
    key: str
    raw: bytes


def _connect(path: str | Path, *, readonly: bool = False) -> sqlite3.Connection:
    try:
        if readonly:
            if not Path(path).is_file():
                raise RecorderError(f"--db {path}: no such file")
            conn = sqlite3.connect(f"file:{Path(path).resolve()}?mode=ro", uri=True, timeout=10.0)
        else:
            conn = sqlite3.connect(str(path), timeout=10.0, isolation_level=None)
    except sqlite3.Error as exc:
        raise RecorderError(f"--db {path}: {exc}") from None
    return conn


def _check_schema(conn: sqlite3.Connection, path: str | Path) -> None:
    try:
        row = conn.execute("SELECT value FROM meta WHERE name = 'schema_version'").fetchone()
    except sqlite3.DatabaseError as exc:
        raise RecorderError(f"--db {path}: not a sailfleet recording ({exc})") from None
    if row is None:
        raise RecorderError(f"--db {path}: not a sailfleet recording (no schema_version)")
    if int(row[0]) != SCHEMA_VERSION:
        raise RecorderError(f"--db {path}: schema version {row[0]}, this program reads {SCHEMA_VERSION}")


def open_readonly(path: str | Path) -> sqlite3.Connection:
    """Open a recording for reading (safe while a monitor still writes it).

    Raises:
        RecorderError: the file does not exist, is not SQLite or not a sailfleet recording of this schema.
    """
    conn = _connect(path, readonly=True)
    try:
        _check_schema(conn, path)
    except RecorderError:
        conn.close()
        raise
    return conn


def latest_run(conn: sqlite3.Connection) -> int | None:
    """The number of the last run recorded in ``conn`` (None for an empty recording)."""
    row = conn.execute("SELECT MAX(run) FROM runs").fetchone()
    return None if row is None or row[0] is None else int(row[0])


def table_counts(conn: sqlite3.Connection, run: int | None = None) -> dict[str, int]:
    """Rows per table (every message table plus ``alive``), of one run or of all runs."""
    out: dict[str, int] = {}
    present = {row[0] for row in conn.execute("SELECT name FROM sqlite_master WHERE type = 'table'")}
    for table in (*TABLES, "alive"):
        if table not in present:  # a recording made before the table existed
            out[table] = 0
            continue
        if run is None:
            row = conn.execute(f"SELECT COUNT(*) FROM {table}").fetchone()
        else:
            row = conn.execute(f"SELECT COUNT(*) FROM {table} WHERE run = ?", (run,)).fetchone()
        out[table] = int(row[0])
    return out


def read_messages(
    conn: sqlite3.Connection, *, run: int, tables: Sequence[str] = ("status", "command", "verdict", "contacts")
) -> Iterator[RecordedMessage]:
    """The messages of ``run`` from ``tables`` in the order they were received (``rx_s``, then row id).

    Raises:
        ConfigError: for a table name that is not one of :data:`TABLES`.
    """
    bad = [t for t in tables if t not in TABLES]
    if bad:
        raise ConfigError(f"unknown message table(s) {bad}; choose from {list(TABLES)}")
    if not tables:
        return
    union = " UNION ALL ".join(f"SELECT '{t}' AS tbl, rx_s, id, key, raw FROM {t} WHERE run = :run" for t in tables)
    for table, rx_s, _id, key, raw in conn.execute(f"{union} ORDER BY rx_s, tbl, id", {"run": run}):
        yield RecordedMessage(table=str(table), rx_s=float(rx_s), key=str(key), raw=str(raw).encode())


@contextmanager
def _transaction(conn: sqlite3.Connection) -> Iterator[None]:
    conn.execute("BEGIN")
    try:
        yield
    except BaseException:
        conn.execute("ROLLBACK")
        raise
    conn.execute("COMMIT")


class Recorder:
    """Records messages into the SQLite database ``path`` (created if missing) from a writer thread.

    ``record_*`` methods are thread-safe and never block or raise for a full queue (the row is dropped and
    counted in :attr:`dropped`). Use :meth:`close` (or the context manager) to flush and close: it commits
    every queued row and marks the run as stopped.

    Args:
        path: the database file.
        prefix: the key-space prefix recorded (stored in ``runs.prefix``).
        commit_interval_s: at most this long between a row's arrival and its commit, plus ``_WAIT_S``.
        clock: UNIX seconds (injectable for tests); used for ``runs`` only, rows carry their own ``rx_s``.

    Raises:
        RecorderError: the file cannot be created or opened as a recording of this schema.
    """

    def __init__(
        self,
        path: str | Path,
        *,
        prefix: str = "sailfleet",
        commit_interval_s: float = 0.25,
        max_queue: int = DEFAULT_MAX_QUEUE,
        clock: Callable[[], float] = time.time,
        note: str = "",
    ) -> None:
        if not commit_interval_s > 0:
            raise RecorderError(f"commit_interval_s must be > 0, got {commit_interval_s!r}")
        self.path = Path(path)
        self.commit_interval_s = commit_interval_s
        self._clock = clock
        self._queue: queue.Queue[tuple[str, tuple[Any, ...]] | None] = queue.Queue(maxsize=max_queue)
        self.dropped = 0
        #: Statuses and verdicts not written because one of the same (boat, t) already was.
        self.duplicates = 0
        self._recent = {"status": _Recent(DEDUPE_WINDOW), "verdict": _Recent(DEDUPE_WINDOW)}
        self.written = 0
        self.commits = 0
        self._closed = False
        self._lock = threading.Lock()
        self._failed: BaseException | None = None
        # The schema and the run row are written here, in the caller's thread, so errors surface at start.
        try:
            with closing(_connect(self.path)) as conn:
                conn.execute("PRAGMA journal_mode=WAL")
                conn.executescript(SCHEMA)  # every statement is IF NOT EXISTS: opening a recording again is fine
                with _transaction(conn):
                    row = conn.execute("SELECT value FROM meta WHERE name = 'schema_version'").fetchone()
                    if row is None:
                        conn.execute("INSERT INTO meta VALUES ('schema_version', ?)", (str(SCHEMA_VERSION),))
                        conn.execute("INSERT INTO meta VALUES ('created_s', ?)", (repr(clock()),))
                    elif int(row[0]) != SCHEMA_VERSION:
                        raise RecorderError(
                            f"--db {path}: schema version {row[0]}, this program writes {SCHEMA_VERSION}"
                        )
                    cur = conn.execute(
                        "INSERT INTO runs (started_s, prefix, note) VALUES (?, ?, ?)", (clock(), prefix, note)
                    )
                    self.run = int(cur.lastrowid or 0)
        except sqlite3.DatabaseError as exc:
            raise RecorderError(f"--db {path}: {exc}") from None
        self._thread = threading.Thread(target=self._write_loop, name="recorder", daemon=True)
        self._thread.start()

    def __enter__(self) -> Recorder:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    # -- producers (any thread) ------------------------------------------------------------------------
    def _put(self, table: str, row: tuple[Any, ...]) -> None:
        if self._closed:
            return
        try:
            self._queue.put_nowait((table, (self.run, *row)))
        except queue.Full:
            with self._lock:
                self.dropped += 1

    def _first(self, table: str, boat_id: str, t: float) -> bool:
        if self._recent[table].first(boat_id, t):
            return True
        with self._lock:
            self.duplicates += 1
        return False

    def record_status(self, rx_s: float, key: str, status: BoatStatus, raw: bytes) -> None:
        """Queue one BoatStatus received at ``rx_s`` (UNIX s) on the relative ``key`` with its payload (once
        per boat and ``t``)."""
        s = status
        if not self._first("status", s.boat_id, s.t):
            return
        self._put(
            "status",
            (rx_s, key, s.boat_id, s.mmsi, s.t, s.lat_deg, s.lon_deg, s.heading_deg, s.sog_mps, s.cog_deg, s.mode,
             s.leg_index, s.cross_track_m, s.tack, s.anchor_until, raw.decode()),
        )  # fmt: skip

    def record_command(self, rx_s: float, key: str, command: ActuatorCommand, raw: bytes) -> None:
        """Queue one ActuatorCommand."""
        c = command
        self._put("command", (rx_s, key, c.boat_id, c.t, c.rudder_rad, c.sail_max_rad, c.mode, raw.decode()))

    def record_mission(self, rx_s: float, key: str, mission: Mission, raw: bytes, *, source: str = "put") -> None:
        """Queue one Mission (``source``: ``put`` when published, ``query`` when answering our query)."""
        m = mission
        self._put("mission", (rx_s, key, m.boat_id, m.mission_id, m.corridor_m, len(m.waypoints), source, raw.decode()))

    def record_verdict(self, rx_s: float, key: str, verdict: SafetyVerdict, raw: bytes) -> None:
        """Queue one SafetyVerdict (once per boat and ``t``)."""
        v = verdict
        if not self._first("verdict", v.boat_id, v.t):
            return
        self._put(
            "verdict",
            (rx_s, key, v.boat_id, v.t, v.horizon_s, int(v.proven_safe), v.action, v.anchor_until, v.evade_course_deg,
             len(v.threats), json.dumps(list(v.threats)), v.valid_until, raw.decode()),
        )  # fmt: skip

    def record_contacts(self, rx_s: float, key: str, snapshot: ContactSnapshot, raw: bytes) -> None:
        """Queue one ContactSnapshot."""
        self._put("contacts", (rx_s, key, snapshot.t, len(snapshot.contacts), raw.decode()))

    def record_encounter(self, rx_s: float, key: str, event: EncounterEvent, raw: bytes) -> None:
        """Queue one EncounterEvent."""
        e = event
        row = (rx_s, key, e.source, e.t, e.t_cpa, e.rank, e.end, e.distance_m, e.relative_speed_mps, e.a.id)
        self._put("encounter", (*row, e.b.kind, e.b.id, e.a.bearing_deg, e.a.other_passed, raw.decode()))

    def record_alive(self, rx_s: float, key: str, role: str, service_id: str, alive: bool) -> None:
        """Queue one liveliness change."""
        self._put("alive", (rx_s, key, role, service_id, int(alive)))

    # -- the writer thread -----------------------------------------------------------------------------
    def _write_loop(self) -> None:
        conn = _connect(self.path)
        try:
            conn.execute("PRAGMA journal_mode=WAL")
            conn.execute("PRAGMA synchronous=NORMAL")
            pending: dict[str, list[tuple[Any, ...]]] = {}
            first_pending_s: float | None = None
            stopping = False
            while True:
                timeout = _WAIT_S
                if first_pending_s is not None:
                    timeout = max(0.0, min(timeout, first_pending_s + self.commit_interval_s - time.monotonic()))
                try:
                    item = self._queue.get(timeout=timeout)
                except queue.Empty:
                    item = ("", ())
                batch = 0
                while True:
                    if item is None:
                        stopping = True
                    elif item[0]:
                        pending.setdefault(item[0], []).append(item[1])
                        batch += 1
                        if first_pending_s is None:
                            first_pending_s = time.monotonic()
                    # Under a continuous flood the queue never empties: stop draining to commit on time.
                    if stopping:
                        break
                    if (
                        batch % _MAX_BATCH == 0
                        and first_pending_s is not None
                        and time.monotonic() - first_pending_s >= self.commit_interval_s
                    ):
                        break
                    try:
                        item = self._queue.get_nowait()
                    except queue.Empty:
                        break
                due = first_pending_s is not None and time.monotonic() - first_pending_s >= self.commit_interval_s
                if pending and (due or stopping):
                    self._flush(conn, pending)
                    pending = {}
                    first_pending_s = None
                if stopping:
                    return
        except BaseException as exc:
            self._failed = exc
            log.exception("recorder: writing %s failed; recording stopped", self.path)
        finally:
            conn.close()

    def _flush(self, conn: sqlite3.Connection, pending: dict[str, list[tuple[Any, ...]]]) -> None:
        with _transaction(conn):
            for table, rows in pending.items():
                conn.executemany(_INSERT[table], rows)
        n = sum(len(r) for r in pending.values())
        with self._lock:
            self.written += n
            self.commits += 1

    # -- closing -----------------------------------------------------------------------------------------
    def close(self, timeout_s: float = 10.0) -> None:
        """Commit every queued row, mark the run stopped and stop the writer. Idempotent."""
        if self._closed:
            return
        self._closed = True
        self._queue.put(None)
        self._thread.join(timeout_s)
        if self._thread.is_alive():
            log.error("recorder: the writer did not finish within %.0f s", timeout_s)
            return
        try:
            with closing(_connect(self.path)) as conn:
                conn.execute("UPDATE runs SET stopped_s = ? WHERE run = ?", (self._clock(), self.run))
        except sqlite3.Error as exc:
            log.warning("recorder: cannot mark run %d stopped: %s", self.run, exc)
        if self.dropped:
            log.warning("recorder: %d rows dropped (queue full)", self.dropped)

    @property
    def failed(self) -> BaseException | None:
        """The exception that stopped the writer, if any."""
        return self._failed
