"""What is known of one vessel heard on AIS: its stored fixes (:class:`Fix`) and its record (:class:`Contact`).

Shared by the contact table (:mod:`common.ais.contacts`, which fills them) and the boxes
(:mod:`common.ais.boxes`, which read them), so that neither imports the other for its data types.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

from common.ais.decode import FLOATING_AID_TYPES, PositionReport

__all__ = ["Contact", "Fix"]


class Fix(NamedTuple):
    """One stored position of a contact: its report and the interval containing the instant it was measured.

    ``t_lo_s <= instant of the position <= t_hi_s`` (seconds). The report's fields (degrees, m/s, courses
    clockwise from true North) are also readable on the fix itself.
    """

    report: PositionReport
    t_lo_s: float
    t_hi_s: float

    @property
    def msg_type(self) -> int:
        return self.report.msg_type

    @property
    def lat_deg(self) -> float:
        lat = self.report.lat_deg  # never None: a fix is only stored with a position
        return math.nan if lat is None else lat

    @property
    def lon_deg(self) -> float:
        lon = self.report.lon_deg
        return math.nan if lon is None else lon

    @property
    def sog_mps(self) -> float | None:
        return self.report.sog_mps

    @property
    def cog_deg(self) -> float | None:
        return self.report.cog_deg

    @property
    def heading_deg(self) -> float | None:
        return self.report.heading_deg

    @property
    def t_rx_s(self) -> float:
        return self.report.t_s

    @property
    def coarse(self) -> bool:
        """True for a type 27 (1/10 minute) fix."""
        return self.report.msg_type == 27


@dataclass(slots=True)
class Contact:
    """What the table knows of one MMSI. Positions in WGS84 degrees, speeds m/s, courses degrees true.

    ``to_*_m`` are the distances from the position reference point (the GNSS antenna) to the hull's ends,
    None when not reported. ``ais_class`` is "A", "B" or None (only type 27 heard so far, or not a vessel).
    ``kind`` is "vessel", "sar" (type 9) or "aton" (type 21: then ``aid_type``, ``virtual`` and
    ``off_position`` are those of its latest report, see :class:`common.ais.decode.AtonReport`).
    ``track`` holds the fine fixes before ``fine``, oldest first, while its reports are slow: the course of a
    vessel too slow for its GNSS COG is taken from its successive positions (docs/ais.md §3, "Slow vessels").
    """

    mmsi: int
    ais_class: str | None = None
    fine: Fix | None = None
    coarse: Fix | None = None
    name: str | None = None
    callsign: str | None = None
    ship_type: int | None = None
    to_bow_m: int | None = None
    to_stern_m: int | None = None
    to_port_m: int | None = None
    to_starboard_m: int | None = None
    t_last_s: float = -math.inf
    n_positions: int = 0
    n_static: int = 0
    kind: str = "vessel"
    aid_type: int | None = None
    virtual: bool = False
    off_position: bool | None = None
    track: tuple[Fix, ...] = ()

    @property
    def floating(self) -> bool:
        """True for an aid to navigation that may float (``FLOATING_AID_TYPES``)."""
        return self.kind == "aton" and self.aid_type is not None and self.aid_type in FLOATING_AID_TYPES

    @property
    def latest(self) -> Fix | None:
        """The most recent fix (fine or coarse), None before any position."""
        fine, coarse = self.fine, self.coarse
        if fine is None:
            return coarse
        if coarse is None or fine.t_hi_s >= coarse.t_hi_s:
            return fine
        return coarse

    def age_s(self, t_s: float) -> float:
        """Seconds from the newest possible instant of the latest fix to ``t_s`` (inf without a position)."""
        fix = self.latest
        return math.inf if fix is None else t_s - fix.t_hi_s
