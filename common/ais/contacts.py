"""The contact table: the latest AIS knowledge of every vessel heard, keyed by MMSI (pure; time passed in).

What a contact keeps (every "not available" value is None, see :mod:`common.ais.decode`):

- its **fixes**: the latest fine position (types 1, 2, 3, 18, 19: 1/10000 min) and the latest coarse one
  (type 27: 1/10 min), each with SOG/COG, heading, accuracy flag, resolutions and the interval
  ``[t_lo_s, t_hi_s]`` that contains the instant the position was measured. Both are kept because a coarse
  report two seconds after a fine one must not erase the fine one: the boxes of the two are intersected.
- its **static data**: name, call sign, ship type, dimensions from the reference point to bow, stern, port
  and starboard (types 5, 19, 24 A/B), class A or B.
- its **kind**: ``"vessel"``, ``"sar"`` (a SAR aircraft, type 9) or ``"aton"`` (an aid to navigation, type
  21: its aid type, virtual and off-position flags and dimensions come with every report). Both become
  contacts with fixes like a vessel: the boxes (:mod:`common.ais.boxes`) treat them by kind.

When was the position measured? Types 1-3, 18 and 19 carry the UTC second of the fix. With
``utc_time=True`` (reception times are UTC seconds, or simulation seconds with AIS time stamps encoded from
the same clock, as the simulator does) the fix instant is the latest time S <= reception (+ tolerance) with
``S mod 60 == second``, kept if it is at most ``second_window_s`` old: ``[S - tol, min(S + 1 + tol, rx)]``
(the transmitter's clock may differ from ours by ``clock_tolerance_s``). Otherwise (no time stamp, an
implausible one, or untrusted clocks) the fix is assumed at most ``latency_s`` older than its reception:
``[rx - latency_s, rx]``. Type 27 has no time stamp but a latency bit: at most 5 s old, or (bit set, the
default) at most ``long_range_latency_s``. ``rx`` includes the resolution of a tag block ``c:`` time.

Own-ship messages (``!AIVDO``) update :attr:`ContactTable.own_ship`, never the contacts.
"""

from __future__ import annotations

import math
import sys
from collections.abc import Container, Iterable, Iterator, Mapping
from dataclasses import dataclass, field

import numpy as np

from common.ais.boxes import TRACK_FIXES, BoxParams, ContactBoxes, FixColumns, fix_table, frame_boxes
from common.ais.decode import (
    MPS_PER_KNOT,
    POSITION_TYPES,
    AtonReport,
    PositionReport,
    StaticReport,
    aton_position,
    aton_report,
    fine_position,
    position_report,
    static_report,
)
from common.ais.nmea import TAG_TIME_TOLERANCE_S, AisMessage, AisNmeaError, AisStreamDecoder
from common.ais.projection import LocalFrame
from common.ais.records import Contact, Fix
from common.validate import check_fields, finite_float

__all__ = [
    "Contact",
    "ContactTable",
    "Fix",
    "TableParams",
    "TableStats",
    "fix_time_interval",
]

_STATIC_ONLY = frozenset({5, 24})
_BATCH_MIN = 16  # below this the vectorised pass costs more than it saves
_COMPACT_MIN = 1024  # free slots kept before the columns are compacted (when more than half are free)
_SHORT_LATENCY_S = 5.0  # ITU-R M.1371-5 Table 86: latency bit 0 = "less than 5 seconds"


@dataclass(frozen=True, kw_only=True)
class TableParams:
    """How the table dates fixes and how much it keeps. Times in seconds.

    Attributes:
        utc_time: reception times and AIS time stamps come from one clock (UTC, or the simulator's).
        second_window_s: oldest fix age (from its time stamp) still believed; older ones are implausible.
        clock_tolerance_s: disagreement allowed between the transmitter's clock and ours.
        latency_s: most a position without a usable time stamp may be older than its reception.
        long_range_latency_s: the same for a type 27 with its latency bit set ("more than 5 s").
        max_contacts: the least recently heard contact is forgotten beyond this many.
        fragment_timeout_s, tag_time_tolerance_s: of the table's own stream decoder (see
            :class:`AisStreamDecoder`).
        track_fixes: how many earlier fine fixes a contact keeps (:attr:`Contact.track`) while its reports
            give a SOG below ``track_below_sog_kn``; 0 keeps none. A faster (or unknown) SOG clears the track.
        track_below_sog_kn: the SOG below which the track is kept: at least the boxes'
            ``BoxParams.cog_min_sog_kn`` (below which the boxes take the course from the track).
        read_chunk: changed contacts read into the boxes' columns at once while ingesting (their objects
            still in the processor's caches: ~1-3 us per contact, several times less than reading them all
            at the cycle); 0 reads only when the columns are used (ingest as fast as without columns, the
            cycle reading every contact changed since the last).
    """

    utc_time: bool = True
    second_window_s: float = 30.0
    clock_tolerance_s: float = 1.0
    latency_s: float = 2.0
    long_range_latency_s: float = 60.0
    max_contacts: int = 10_000
    fragment_timeout_s: float = 3.0
    tag_time_tolerance_s: float = TAG_TIME_TOLERANCE_S
    read_chunk: int = 256
    track_fixes: int = TRACK_FIXES
    track_below_sog_kn: float = 2.0

    def __post_init__(self) -> None:
        check_fields(
            self,
            non_negative=(
                "second_window_s",
                "clock_tolerance_s",
                "latency_s",
                "long_range_latency_s",
                "tag_time_tolerance_s",
                "track_below_sog_kn",
            ),
            ints={
                "max_contacts": (1, sys.maxsize),
                "read_chunk": (0, sys.maxsize),
                "track_fixes": (0, TRACK_FIXES),
            },
        )


_new_fix = tuple.__new__  # Fix((r, lo, hi)) without NamedTuple's Python-level __new__ (hot path)


def fix_time_interval(report: PositionReport, params: TableParams) -> tuple[float, float]:
    """``(t_lo_s, t_hi_s)`` containing the instant the position of ``report`` was measured (module docstring)."""
    rx_lo = report.t_s
    rx_hi = report.t_s + report.t_res_s
    if report.msg_type == 27:
        latency = params.long_range_latency_s if report.latency_high else _SHORT_LATENCY_S
        return rx_lo - latency, rx_hi
    second = report.second
    if second is not None and params.utc_time:
        tol = params.clock_tolerance_s
        top = math.floor(rx_hi + tol)
        s = top - ((top - second) % 60)  # the latest integer second <= rx + tol with s mod 60 == second
        if rx_lo - s <= params.second_window_s:
            hi = s + 1.0 + tol
            return s - tol, hi if hi < rx_hi else rx_hi
    return rx_lo - params.latency_s, rx_hi


@dataclass
class TableStats:
    """Counters of a :class:`ContactTable` (decoding failures are in ``decoder.stats``)."""

    positions: int = 0
    statics: int = 0
    own_ship: int = 0
    no_position: int = 0
    out_of_order: int = 0
    unused: dict[int, int] = field(default_factory=dict)
    evicted: int = 0
    dropped: int = 0


class ContactTable(Mapping[int, Contact]):
    """Contacts by MMSI, updated from AIS lines or messages. Never raises on bad input: it counts.

    A read-only mapping ``mmsi -> Contact``; :attr:`own_ship` holds what our transponder reports (VDO).
    """

    def __init__(self, params: TableParams | None = None, *, decoder: AisStreamDecoder | None = None) -> None:
        self.params = params if params is not None else TableParams()
        self.decoder = (
            decoder
            if decoder is not None
            else AisStreamDecoder(
                fragment_timeout_s=self.params.fragment_timeout_s,
                tag_time_tolerance_s=self.params.tag_time_tolerance_s,
            )
        )
        self.stats = TableStats()
        self.own_ship: Contact | None = None
        self._contacts: dict[int, Contact] = {}
        # The boxes' columns of every contact, kept from cycle to cycle (common.ais.boxes.FixColumns): each
        # contact has a slot, in the order of _contacts (a new one takes the next; a removed one frees its
        # own); a contact changed since they were last read is in _dirty, a freed slot in _gone. They are
        # read every read_chunk changed contacts (and when used): the contacts just heard are still in the
        # processor's caches, where reading them costs a fraction of reading 10,000 from all over the heap.
        self._chunk = self.params.read_chunk or sys.maxsize
        self._track_n = self.params.track_fixes
        self._track_sog = self.params.track_below_sog_kn * MPS_PER_KNOT
        self._columns = FixColumns()
        self._slots: dict[int, int] = {}
        self._next_slot = 0
        self._dirty: dict[int, Contact] = {}
        self._gone: list[int] = []
        # Of the changed contacts, those whose class, kind, aid flags or dimensions may have changed too (new
        # ones included): the others' fixes only are read (about half the cost).
        self._restatic: set[int] = set()

    # Mapping protocol
    def __getitem__(self, mmsi: int) -> Contact:
        return self._contacts[mmsi]

    def __iter__(self) -> Iterator[int]:
        return iter(self._contacts)

    def __len__(self) -> int:
        return len(self._contacts)

    # Ingest
    def ingest_line(self, line: bytes | str, t_s: float, source: str = "") -> bool:
        """Feed one NMEA line received at ``t_s`` (seconds); True when it updated a contact or own ship."""
        msg = self.decoder.feed_line(line, t_s, source)
        return msg is not None and self.update(msg)

    def ingest_lines(self, lines: Iterable[bytes | str], t_s: float, source: str = "") -> int:
        """Feed lines all received at ``t_s``; return how many updated a contact or own ship.

        Batches of at least 16 lines go through :meth:`AisStreamDecoder.feed_lines` (the commonest position
        reports decoded in one vectorised pass, cheaper per sentence: docs/benchmarks.md, "From the notes: code
        comments"), smaller ones line by line.
        """
        batch = lines if isinstance(lines, list) else list(lines)
        update = self.update
        n = 0
        if len(batch) < _BATCH_MIN:
            feed = self.decoder.feed_line
            for line in batch:
                msg = feed(line, t_s, source)
                if msg is not None and update(msg):
                    n += 1
            return n
        apply = self._apply_position
        dirty, chunk = self._dirty, self._chunk
        for item in self.decoder.feed_lines(batch, t_s, source):
            if item is None:
                continue
            if type(item) is tuple:  # a fast position report: one-sentence AIVDM (not own ship), no tag time
                if apply(fine_position(item[0], False, float(t_s), 0.0, *item[1:])):
                    n += 1
                if len(dirty) >= chunk:
                    self._read()
            elif update(item):  # type: ignore[arg-type]  # an AisMessage (a NamedTuple, not a plain tuple)
                n += 1
        return n

    def ingest(self, data: bytes | str, t_s: float, source: str = "") -> int:
        """Feed a chunk of one or more lines (e.g. one Zenoh sample's payload); return the updates."""
        return self.ingest_lines((ln for ln in data.splitlines() if ln.strip()), t_s, source)

    def update(self, msg: AisMessage) -> bool:
        """Apply one decoded-framing message; True when a contact (or own ship) changed. Counts failures."""
        changed = self._update(msg)
        if len(self._dirty) >= self._chunk:
            self._read()
        return changed

    def _update(self, msg: AisMessage) -> bool:
        t = msg.msg_type
        try:
            if t == 21:
                return self._apply_aton(msg)
            if t in POSITION_TYPES:
                changed = self._apply_position(position_report(msg))
                if t == 19 and msg.n_bits >= 301:
                    self._apply_static(static_report(msg))
                return changed
            if t in _STATIC_ONLY:
                return self._apply_static(static_report(msg))
        except AisNmeaError as err:
            self.decoder.count_failure(err.kind, err.reason)
            return False
        unused = self.stats.unused
        unused[t] = unused.get(t, 0) + 1
        return False

    def _apply_aton(self, msg: AisMessage) -> bool:
        r: AtonReport = aton_report(msg)
        changed = self._apply_position(aton_position(r))
        c = self._contact(r.mmsi, r.own, r.t_s)
        self._restatic.add(r.mmsi)
        c.kind, c.aid_type, c.virtual, c.off_position = "aton", r.aid_type, r.virtual, r.off_position
        c.ais_class = None
        if r.name is not None:
            c.name = r.name
        # Every type 21 carries its dimensions (0 = not available, per field): the latest report holds.
        c.to_bow_m, c.to_stern_m, c.to_port_m, c.to_starboard_m = (
            r.to_bow_m,
            r.to_stern_m,
            r.to_port_m,
            r.to_starboard_m,
        )
        c.n_static += 1
        return changed

    def _contact(self, mmsi: int, own: bool, t_s: float) -> Contact:
        if own:
            if self.own_ship is None or self.own_ship.mmsi != mmsi:
                self.own_ship = Contact(mmsi)
            c = self.own_ship
        else:
            c_opt = self._contacts.get(mmsi)
            if c_opt is None:
                if len(self._contacts) >= self.params.max_contacts:
                    oldest = min(self._contacts.values(), key=lambda k: k.t_last_s)
                    self._remove(oldest.mmsi)
                    self.stats.evicted += 1
                c_opt = self._contacts[mmsi] = Contact(mmsi)
                self._slots[mmsi] = self._next_slot
                self._next_slot += 1
                self._restatic.add(mmsi)
            c = self._dirty[mmsi] = c_opt  # whatever the caller changes in it next
        if t_s > c.t_last_s:  # noqa: PLR1730 - the builtin max() costs more on this hot path
            c.t_last_s = t_s
        return c

    def _apply_position(self, r: PositionReport) -> bool:
        stats = self.stats
        if r.own:
            stats.own_ship += 1
        if r.lat_deg is None or r.lon_deg is None:
            stats.no_position += 1
            self._contact(r.mmsi, r.own, r.t_s)
            return False
        t_lo, t_hi = fix_time_interval(r, self.params)
        fix = _new_fix(Fix, (r, t_lo, t_hi))
        c = self._contact(r.mmsi, r.own, r.t_s)
        ais_class = r.ais_class
        if ais_class is not None and ais_class != c.ais_class:
            c.ais_class = ais_class
            self._restatic.add(r.mmsi)
        kind = "sar" if r.msg_type == 9 else c.kind if r.msg_type == 21 else "vessel"
        if kind != c.kind:
            c.kind = kind
            self._restatic.add(r.mmsi)
        old = c.coarse if r.msg_type == 27 else c.fine
        if old is not None and old.t_hi_s > t_hi:
            stats.out_of_order += 1  # an older fix (a slow path, a second receiver): keep the newer one
            return False
        if r.msg_type == 27:
            c.coarse = fix
        else:
            # The track (Contact.track): the fine fix this one replaces joins it while the SOG is slow.
            sog = r.sog_mps
            if old is not None and sog is not None and sog < self._track_sog and self._track_n and kind == "vessel":
                c.track = (*c.track, old)[-self._track_n :]
            elif c.track:
                c.track = ()
            c.fine = fix
        c.n_positions += 1
        if not r.own:
            stats.positions += 1
        return True

    def _apply_static(self, r: StaticReport) -> bool:
        c = self._contact(r.mmsi, r.own, r.t_s)
        self._restatic.add(r.mmsi)
        if r.ais_class is not None:
            c.ais_class = r.ais_class
        if r.name is not None:
            c.name = r.name
        if r.callsign is not None:
            c.callsign = r.callsign
        if r.ship_type is not None:
            c.ship_type = r.ship_type
        if r.part != "A":  # part A has no dimensions; elsewhere a 0 (None) is a fresh "not available"
            c.to_bow_m, c.to_stern_m = r.to_bow_m, r.to_stern_m
            c.to_port_m, c.to_starboard_m = r.to_port_m, r.to_starboard_m
        c.n_static += 1
        self.stats.statics += 1
        return True

    # Maintenance and output
    def _remove(self, mmsi: int) -> None:
        del self._contacts[mmsi]
        self._gone.append(self._slots.pop(mmsi))
        self._dirty.pop(mmsi, None)
        self._restatic.discard(mmsi)

    def fix_columns(self) -> FixColumns:
        """The boxes' columns of every contact (:class:`common.ais.boxes.FixColumns`), up to date: what changed
        since they were last read is read. :func:`common.ais.boxes.fix_table` of the table uses them."""
        self._read()
        return self._columns

    def _read(self) -> None:
        cols = self._columns
        if self._gone:
            cols.remove(np.array(self._gone, dtype=np.intp))
            self._gone.clear()
        dirty, restatic = self._dirty, self._restatic
        if dirty:
            slots = self._slots
            every = [m for m in dirty if m in restatic]
            cols.set(np.array([slots[m] for m in every], dtype=np.intp), [dirty[m] for m in every])
            fixes = [m for m in dirty if m not in restatic]
            cols.set_fixes(np.array([slots[m] for m in fixes], dtype=np.intp), [dirty[m] for m in fixes])
            dirty.clear()
        restatic.clear()
        free = self._next_slot - len(self._contacts)
        if free > _COMPACT_MIN and 2 * free > self._next_slot:
            cols.compact(np.array([self._slots[m] for m in self._contacts], dtype=np.intp))
            self._renumber()

    def _renumber(self) -> None:
        self._slots = {m: k for k, m in enumerate(self._contacts)}
        self._next_slot = len(self._contacts)

    def prune(self, t_s: float, drop_after_s: float) -> list[int]:
        """Forget contacts whose latest fix (or, without one, latest message) is older than ``drop_after_s``.

        Returns the MMSIs dropped. Also expires incomplete multi-part messages of the decoder.
        """
        now = finite_float("t_s", t_s)
        limit = finite_float("drop_after_s", drop_after_s)
        cols = self.fix_columns()
        gone: list[int] = cols.mmsi()[now - cols.newest_s() > limit].tolist()
        for mmsi in gone:
            self._remove(mmsi)
        self.stats.dropped += len(gone)
        self.decoder.expire(now)
        return gone

    def boxes(
        self,
        *,
        t_s: float,
        frame: LocalFrame,
        horizon_s: float,
        params: BoxParams | None = None,
        exclude_mmsi: Iterable[int] = (),
        only_mmsi: Container[int] | None = None,
    ) -> ContactBoxes:
        """Uncertainty boxes of every contact with a position at ``t_s``: see :func:`common.ais.boxes.contact_boxes`.

        ``only_mmsi``: if given, the contacts to consider (the others are left out)."""
        fixes = fix_table(self, t_s=t_s, params=params)
        skip = set(exclude_mmsi)
        chosen = None
        if skip or only_mmsi is not None:
            chosen = np.array(
                [m not in skip and (only_mmsi is None or m in only_mmsi) for m in fixes.mmsi.tolist()], dtype=bool
            )
        return frame_boxes(fixes, frame=frame, horizon_s=horizon_s, contacts=chosen)
