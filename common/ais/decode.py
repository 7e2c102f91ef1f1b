"""AIS payloads to typed reports, with every "not available" value turned into None (pyais decodes the fields).

pyais returns the raw sentinels of ITU-R M.1371-5 as numbers (latitude 91, longitude 181, SOG 102.3 kn,
COG 360, heading 511, time stamp 60..63, dimensions 0); a number that means "unknown" must never reach a
dead-reckoning formula, so this module maps each of them to None:

===============  ======================================  ==========================================
field            types 1, 2, 3, 18, 19                   type 27 (long-range broadcast)
===============  ======================================  ==========================================
latitude         1/10000 min; 91 deg = N/A; > 90 invalid  1/10 min; 91 = N/A
longitude        1/10000 min; 181 deg = N/A               1/10 min; 181 = N/A
SOG              0.1 kn; 102.3 = N/A; 102.2 = ">= 102.2"   1 kn; 63 = N/A
COG              0.1 deg; 360 = N/A, > 360 invalid        1 deg; 511 = N/A, >= 360 invalid
true heading     1 deg; 511 = N/A (>= 360 invalid)        none
time stamp       UTC second 0..59; 60 = N/A, 61..63 =     none; a latency bit: 0 = position less than
                 manual / dead reckoning / inoperative    5 s old, 1 = older (the default)
dimensions       (types 5, 19, 24B) 0 = N/A per field; 511 / 63 = "that much or more"
===============  ======================================  ==========================================

The position (0, 0) is also taken as "no position": transponders without a fix send it although the
standard has a proper N/A value, and no vessel sails at the intersection of the equator and the meridian
often enough to regret this.

Two more kinds of station send positions (ITU-R M.1371-5):

- **type 9**, SAR aircraft: SOG in whole knots (1023 = N/A, 1022 = "1022 kn or more"), COG in 0.1 degree
  (3600 = N/A), the UTC second, and an altitude (not used: an aircraft can come down within a horizon);
- **type 21**, aids to navigation: the position of a buoy, beacon, light or structure, its dimensions around
  the reference point, the aid type (20..31 are floating aids), and an off-position flag that is valid only
  for a floating aid with a time stamp 0..59. As a :class:`PositionReport` an aid is stationary (SOG 0) or,
  off position, of unknown speed (SOG None: it is adrift); :class:`AtonReport` has the rest.

Lengths: a type 27 has exactly 96 bits, or 168 (a whole slot: gpsd's sample.aivdm notes these are more
common on the air); any other length is a bad payload, never a position (at 94 or 95 bits the latency bit
would be missing). A type 9 needs 134 bits (up to its time stamp), a type 21 its 272.

Raises: :class:`common.ais.nmea.BadPayloadError` for a payload too short for the fields a report needs,
or one pyais cannot decode (e.g. a type 24 with part number 2 or 3).
"""

from __future__ import annotations

from typing import Any, NamedTuple

from pyais.bit_vector import bit_vector
from pyais.exceptions import AISBaseException
from pyais.messages import MSG_CLASS
from pyais.util import is_auxiliary_craft

from common.ais.nmea import AisMessage, BadPayloadError

__all__ = [
    "COARSE_POSITION_RES_DEG",
    "FINE_POSITION_RES_DEG",
    "FLOATING_AID_TYPES",
    "MPS_PER_KNOT",
    "POSITION_TYPES",
    "STATIC_TYPES",
    "AtonReport",
    "PositionReport",
    "StaticReport",
    "aton_position",
    "aton_report",
    "decode_fields",
    "decode_report",
    "fine_position",
    "position_report",
    "position_report_pyais",
    "static_report",
]

MPS_PER_KNOT = 1852.0 / 3600.0
"""One knot in m/s (exact: a nautical mile is 1852 m)."""

# The encoded quantum: the transmitter may round or truncate, so allow one whole quantum. Fine positions are
# computed from the exact integer; type 27 ones are pyais's, rounded to 6 decimals (half of 1e-6 deg more).
FINE_POSITION_RES_DEG = 1.0 / 600_000.0
"""Position uncertainty from the encoding of types 1-3, 18, 19 (1/10000 minute), degrees."""
COARSE_POSITION_RES_DEG = 1.0 / 600.0 + 0.5e-6
"""Position uncertainty from the encoding of type 27 (1/10 minute), degrees."""

POSITION_TYPES: frozenset[int] = frozenset({1, 2, 3, 9, 18, 19, 21, 27})
"""Message types that carry a position (used by the contact table): vessels, SAR aircraft, aids to navigation."""
FLOATING_AID_TYPES: frozenset[int] = frozenset({0, 2, 4, *range(20, 32)})
"""Aid types (type 21) that may float: 20..31 by ITU-R M.1371-5 Table 74, and those that do not say (0 not
specified, 2 RACON, which may sit on a buoy, 4 reserved)."""
STATIC_TYPES: frozenset[int] = frozenset({5, 19, 24})
"""Message types that carry a vessel's name, dimensions or ship type."""

# Bits a report needs (ITU-R M.1371-5 field tables): up to the time stamp for position reports, up to the
# dimensions for static data. A shorter payload would give truncated (wrong) values from pyais.
_POSITION_BITS = {1: 143, 2: 143, 3: 143, 9: 134, 18: 139, 19: 139, 21: 272}
_TYPE_27_BITS = (96, 168)
_STATIC_BITS = {5: 270, 19: 301, 24: 160}
_PART_B_BITS = 162
_CLASS = {1: "A", 2: "A", 3: "A", 5: "A", 18: "B", 19: "B", 24: "B"}
_FINE_SOG_RES_MPS = 0.1 * MPS_PER_KNOT
_FAST_TYPES = frozenset({1, 2, 3, 18})
_new_report = tuple.__new__
_COARSE_SOG_RES_MPS = 1.0 * MPS_PER_KNOT
_SAR_SOG_RES_MPS = 1.0 * MPS_PER_KNOT


class PositionReport(NamedTuple):
    """A position report (types 1, 2, 3, 18, 19, 27), every N/A field None.

    Units: degrees (WGS84) for lat/lon, m/s for SOG, degrees clockwise from true North for COG and
    heading, seconds for times. ``*_res_*`` are the encoding resolutions (see the module table);
    ``sog_at_least`` is True when the SOG field says "102.2 kn or more". ``second`` is the UTC second of the
    position (0..59) or None. ``latency_high`` (type 27 only) is True when the position may be more than 5 s
    old. ``ais_class`` is "A" or "B", None for type 27 (sent by both).
    """

    msg_type: int
    mmsi: int
    own: bool
    t_s: float
    t_res_s: float
    lat_deg: float | None
    lon_deg: float | None
    position_res_deg: float
    accuracy_high: bool
    sog_mps: float | None
    sog_res_mps: float
    sog_at_least: bool
    cog_deg: float | None
    cog_res_deg: float
    heading_deg: float | None
    second: int | None
    nav_status: int | None
    latency_high: bool
    repeat: int
    ais_class: str | None


class AtonReport(NamedTuple):
    """An aid-to-navigation report (type 21), every N/A field None (ITU-R M.1371-5 message 21).

    ``aid_type`` is the code 0..31 of Table 74; ``off_position`` the off-position flag where it is valid
    (a floating aid with a time stamp 0..59), else None; ``virtual`` True for a virtual aid (no physical
    object: a mark broadcast at a position, e.g. over a new wreck). Dimensions in metres around the
    reference point, as for vessels.
    """

    mmsi: int
    own: bool
    t_s: float
    t_res_s: float
    aid_type: int
    name: str | None
    lat_deg: float | None
    lon_deg: float | None
    accuracy_high: bool
    to_bow_m: int | None
    to_stern_m: int | None
    to_port_m: int | None
    to_starboard_m: int | None
    second: int | None
    off_position: bool | None
    virtual: bool
    repeat: int

    @property
    def floating(self) -> bool:
        """True when the aid may float (:data:`FLOATING_AID_TYPES`)."""
        return self.aid_type in FLOATING_AID_TYPES

    @property
    def adrift(self) -> bool:
        """True for a floating aid that says it is off its position (valid flag set)."""
        return self.floating and bool(self.off_position) and not self.virtual


class StaticReport(NamedTuple):
    """Static data (types 5, 19, 24 part A or B), every N/A field None.

    Dimensions are metres from the position reference point (the GNSS antenna) to the bow, stern, port and
    starboard; ``part`` is "A" or "B" for type 24, None otherwise; ``ship_type`` the ITU code 1..255.
    """

    msg_type: int
    mmsi: int
    own: bool
    t_s: float
    name: str | None
    callsign: str | None
    ship_type: int | None
    to_bow_m: int | None
    to_stern_m: int | None
    to_port_m: int | None
    to_starboard_m: int | None
    part: str | None
    ais_class: str | None


def decode_fields(msg: AisMessage) -> Any:
    """The pyais payload object of ``msg`` (any supported type; attribute names as in pyais).

    Raises:
        BadPayloadError: pyais cannot decode the payload; the text says why.
    """
    bits = msg.bits
    if msg.msg_type == 24:
        part = bits.get(38, 2)
        if part > 1:
            raise BadPayloadError(f"type 24 part number {part} is neither 0 (part A) nor 1 (part B)")
    try:
        return MSG_CLASS[msg.msg_type].from_vector(bits)
    except (AISBaseException, ValueError, KeyError, IndexError, TypeError) as err:
        raise BadPayloadError(f"type {msg.msg_type} payload cannot be decoded: {err}") from None


def fine_position(  # noqa: PLR0917 - the raw fields of a class A/B position report, in payload order
    t: int,
    own: bool,
    t_s: float,
    t_res_s: float,
    mmsi: int,
    repeat: int,
    status: int | None,
    speed: int,
    accuracy: int,
    lon: int,
    lat: int,
    course: int,
    heading: int,
    second: int,
) -> PositionReport:
    """A fine position report of message type ``t`` (own ship or not, dated ``t_s`` +- ``t_res_s``) from its
    raw integer fields (ITU-R M.1371-5, messages 1-3, 18 and 19). Shared by the per-line decoder and the
    batch one (:mod:`common.ais.batch`).

    ``lon``/``lat`` in 1/10000 minute (181/91 degrees = N/A), ``speed`` in 0.1 kn (1023 = N/A, 1022 = 102.2 kn
    or more), ``course`` in 0.1 degree (3600 = N/A), ``heading`` in degrees (511 = N/A), ``second`` (60..63 =
    N/A or a positioning-system mode).
    """
    lat_deg: float | None = lat / 600_000.0
    lon_deg: float | None = lon / 600_000.0
    if not (-54_000_000 <= lat <= 54_000_000 and -108_000_000 <= lon <= 108_000_000) or (lat == 0 and lon == 0):
        lat_deg = lon_deg = None
    # tuple.__new__ skips NamedTuple's Python-level __new__: the same object, built on the hot path.
    return _new_report(
        PositionReport,
        (
            t,
            mmsi,
            own,
            t_s,
            t_res_s,
            lat_deg,
            lon_deg,
            FINE_POSITION_RES_DEG,
            bool(accuracy),
            None if speed >= 1022 else speed * _FINE_SOG_RES_MPS,
            _FINE_SOG_RES_MPS,
            speed == 1022,
            None if course >= 3600 else course / 10.0,
            0.1,
            None if heading >= 360 else float(heading),
            None if second >= 60 else second,
            status,
            False,
            repeat,
            _CLASS[t],
        ),
    )


def position_report(msg: AisMessage) -> PositionReport:
    """Decode a position report (types 1, 2, 3, 9, 18, 19, 21, 27) with N/A values as None.

    The 168-bit messages 1, 2, 3 and 18 (most of the traffic) have their ten fields read straight from the
    payload's integer (the bit offsets of ITU-R M.1371-5 Annex 8): pyais's generic object construction
    costs more than the rest of the ingest. Every other position report goes through pyais. Both routes
    meet in one function of the raw fields, and the tests check them equal on every message of the corpus.

    Raises:
        BadPayloadError: not a position type, a payload too short for the fields up to the time stamp, or
            one pyais cannot decode.
    """
    t = msg.msg_type
    n_bits = 6 * len(msg.payload) - msg.fill_bits
    if n_bits == 168 and t in _FAST_TYPES:
        v = bit_vector(msg.payload, msg.fill_bits).get(0, 168)
        # Split the 168-bit integer into machine-sized pieces first: shifts of small ints are cheaper.
        hi = v >> 108  # bits 0..59
        mid = (v >> 48) & 0xFFFFFFFFFFFFFFF  # bits 60..119
        lo = v & 0xFFFFFFFFFFFF  # bits 120..167
        if t == 18:
            lon = ((hi & 0x7) << 25) | (mid >> 35)  # bits 57..84 straddle hi and mid
            lat = (mid >> 8) & 0x7FFFFFF
            return fine_position(
                msg.msg_type,
                msg.own,
                msg.t_s,
                msg.t_res_s,
                (hi >> 22) & 0x3FFFFFFF,
                (hi >> 52) & 3,
                None,
                (hi >> 4) & 0x3FF,
                (hi >> 3) & 1,
                lon - ((lon & 0x8000000) << 1),
                lat - ((lat & 0x4000000) << 1),
                ((mid & 0xFF) << 4) | (lo >> 44),
                (lo >> 35) & 0x1FF,
                (lo >> 29) & 0x3F,
            )
        lon = (mid >> 31) & 0xFFFFFFF
        lat = (mid >> 4) & 0x7FFFFFF
        return fine_position(
            msg.msg_type,
            msg.own,
            msg.t_s,
            msg.t_res_s,
            (hi >> 22) & 0x3FFFFFFF,
            (hi >> 52) & 3,
            (hi >> 18) & 0xF,
            hi & 0x3FF,
            mid >> 59,
            lon - ((lon & 0x8000000) << 1),
            lat - ((lat & 0x4000000) << 1),
            ((mid & 0xF) << 8) | (lo >> 40),
            (lo >> 31) & 0x1FF,
            (lo >> 25) & 0x3F,
        )
    return position_report_pyais(msg, n_bits)


def position_report_pyais(msg: AisMessage, n_bits: int) -> PositionReport:
    """:func:`position_report` decoded field by field through pyais (``n_bits`` the payload's length): the
    path for what the bit-level fast path does not handle, and the reference the tests hold it to."""
    t = msg.msg_type
    if t == 27:
        if n_bits not in _TYPE_27_BITS:
            raise BadPayloadError(f"type 27 payload has {n_bits} bits, a type 27 has 96 (or 168, a whole slot)")
        bits = msg.bits
        return _coarse(
            msg,
            bits.get(8, 30),
            bits.get(6, 2),
            bits.get(38, 1),
            bits.get(40, 4),
            bits.get_signed(44, 18),
            bits.get_signed(62, 17),
            bits.get(79, 6),
            bits.get(85, 9),
            bits.get(94, 1),
        )
    need = _POSITION_BITS.get(t)
    if need is None:
        raise BadPayloadError(f"type {t} is not a position report")
    if n_bits < need:
        raise BadPayloadError(f"type {t} payload has {n_bits} bits, a position report needs {need}")
    if t == 9:
        return _sar(msg)
    if t == 21:
        return aton_position(aton_report(msg))
    bits = msg.bits
    try:
        p: Any = MSG_CLASS[t].from_vector(bits)
    except (AISBaseException, ValueError, KeyError, IndexError, TypeError) as err:
        raise BadPayloadError(f"type {t} payload cannot be decoded: {err}") from None
    status = getattr(p, "status", None)
    # pyais scales the raw integers (lat/lon rounded to 1e-6 deg: less than half a 1/600000 quantum, so
    # rounding recovers the integer exactly).
    return fine_position(
        msg.msg_type,
        msg.own,
        msg.t_s,
        msg.t_res_s,
        p.mmsi,
        p.repeat,
        None if status is None else int(status),
        round(p.speed * 10),
        int(p.accuracy),
        round(p.lon * 600_000),
        round(p.lat * 600_000),
        round(p.course * 10),
        p.heading,
        p.second,
    )


def _coarse(  # noqa: PLR0917 - the raw fields of a type 27, in payload order
    msg: AisMessage,
    mmsi: int,
    repeat: int,
    accuracy: int,
    status: int,
    lon: int,
    lat: int,
    speed: int,
    course: int,
    latency: int,
) -> PositionReport:
    """A type 27 report from its raw fields (ITU-R M.1371-5 Table 86): lon/lat in 1/10 minute (181/91 deg =
    N/A), speed in knots (63 = N/A), course in degrees (511 = N/A), latency bit (1 = more than 5 s old)."""
    lat_deg: float | None = lat / 600.0
    lon_deg: float | None = lon / 600.0
    if not (-54_000 <= lat <= 54_000 and -108_000 <= lon <= 108_000) or (lat == 0 and lon == 0):
        lat_deg = lon_deg = None
    return PositionReport(
        27,
        mmsi,
        msg.own,
        msg.t_s,
        msg.t_res_s,
        lat_deg,
        lon_deg,
        COARSE_POSITION_RES_DEG,
        bool(accuracy),
        None if speed >= 63 else speed * MPS_PER_KNOT,
        _COARSE_SOG_RES_MPS,
        False,
        None if course >= 360 else float(course),
        1.0,
        None,
        None,
        status,
        bool(latency),
        repeat,
        None,
    )


def _valid_lat_lon(lat: int, lon: int) -> tuple[float | None, float | None]:
    # 1/10000 minute; 91 / 181 degrees = N/A; (0, 0) = no fix (module docstring).
    if not (-54_000_000 <= lat <= 54_000_000 and -108_000_000 <= lon <= 108_000_000) or (lat == 0 and lon == 0):
        return None, None
    return lat / 600_000.0, lon / 600_000.0


def _sar(msg: AisMessage) -> PositionReport:
    """A type 9 from its raw fields (ITU-R M.1371-5 Table 55): SOG in knots at bits 50..59, accuracy 60,
    lon 61..88, lat 89..115 (1/10000 min), COG 116..127 (0.1 degree), time stamp 128..133."""
    bits = msg.bits
    speed = bits.get(50, 10)
    course = bits.get(116, 12)
    second = bits.get(128, 6)
    lat_deg, lon_deg = _valid_lat_lon(bits.get_signed(89, 27), bits.get_signed(61, 28))
    return PositionReport(
        9,
        bits.get(8, 30),
        msg.own,
        msg.t_s,
        msg.t_res_s,
        lat_deg,
        lon_deg,
        FINE_POSITION_RES_DEG,
        bool(bits.get(60, 1)),
        None if speed >= 1022 else speed * MPS_PER_KNOT,
        _SAR_SOG_RES_MPS,
        speed == 1022,
        None if course >= 3600 else course / 10.0,
        0.1,
        None,
        None if second >= 60 else second,
        None,
        False,
        bits.get(6, 2),
        None,
    )


def aton_report(msg: AisMessage) -> AtonReport:
    """Decode an aid-to-navigation report (type 21) with N/A values as None (ITU-R M.1371-5 Table 73).

    Offsets: aid type 38..42, name 43..162 (+ an extension from bit 272, whole characters), accuracy 163,
    lon 164..191, lat 192..218, dimensions 219..248, time stamp 253..258, off-position 259, virtual 269.

    Raises:
        BadPayloadError: not a type 21, or shorter than its 272 bits.
    """
    if msg.msg_type != 21:
        raise BadPayloadError(f"type {msg.msg_type} is not an aid-to-navigation report")
    bits = msg.bits
    n_bits = len(bits)
    if n_bits < _POSITION_BITS[21]:
        raise BadPayloadError(f"type 21 payload has {n_bits} bits, an aid-to-navigation report needs 272")
    name = bits.get_str(43, 120)
    extra = (n_bits - 272) // 6 * 6
    if extra:
        name += bits.get_str(272, extra)
    second = bits.get(253, 6)
    aid_type = bits.get(38, 5)
    flag = bool(bits.get(259, 1))
    lat_deg, lon_deg = _valid_lat_lon(bits.get_signed(192, 27), bits.get_signed(164, 28))
    return AtonReport(
        bits.get(8, 30),
        msg.own,
        msg.t_s,
        msg.t_res_s,
        aid_type,
        name or None,
        lat_deg,
        lon_deg,
        bool(bits.get(163, 1)),
        *_dims(bits, 219),
        None if second >= 60 else second,
        flag if aid_type in FLOATING_AID_TYPES and second < 60 else None,
        bool(bits.get(269, 1)),
        bits.get(6, 2),
    )


def aton_position(r: AtonReport) -> PositionReport:
    """The :class:`PositionReport` of an aid: SOG 0 (stationary, exactly: no allowance is added for it by
    :mod:`common.ais.boxes`), or None when it is adrift; no course, no heading."""
    return PositionReport(
        21,
        r.mmsi,
        r.own,
        r.t_s,
        r.t_res_s,
        r.lat_deg,
        r.lon_deg,
        FINE_POSITION_RES_DEG,
        r.accuracy_high,
        None if r.adrift else 0.0,
        0.0,
        False,
        None,
        0.0,
        None,
        r.second,
        None,
        False,
        r.repeat,
        None,
    )


def _name(bits: Any, start: int, width: int) -> str | None:
    # pyais's six-bit text: '@' (0) pads the end; strip it and blanks.
    text: str = bits.get_str(start, width)
    return text or None


def _dims(bits: Any, start: int) -> tuple[int | None, int | None, int | None, int | None]:
    # to bow (9 bits), to stern (9), to port (6), to starboard (6); 0 = not available, per field.
    return (
        bits.get(start, 9) or None,
        bits.get(start + 9, 9) or None,
        bits.get(start + 18, 6) or None,
        bits.get(start + 24, 6) or None,
    )


def static_report(msg: AisMessage) -> StaticReport:
    """Decode static data (types 5, 19, 24 A/B) with N/A values as None.

    Fields are read with pyais's bit-vector primitives at the offsets of ITU-R M.1371-5 (messages 5, 19,
    24); the tests check them equal to pyais's message classes on every message of the corpus.

    Raises:
        BadPayloadError: not a static type, a payload too short for its fields, or a type 24 whose part
            number is neither 0 (A) nor 1 (B).
    """
    t = msg.msg_type
    need = _STATIC_BITS.get(t)
    if need is None:
        raise BadPayloadError(f"type {t} carries no static data")
    bits = msg.bits
    n_bits = len(bits)
    mmsi = bits.get(8, 30)
    part: str | None = None
    name = callsign = None
    ship = 0
    dims: tuple[int | None, int | None, int | None, int | None] = (None, None, None, None)
    if t == 24:
        partno = bits.get(38, 2)
        if partno > 1:
            raise BadPayloadError(f"type 24 part number {partno} is neither 0 (part A) nor 1 (part B)")
        part = "AB"[partno]
        if partno == 1:
            need = _PART_B_BITS
    if n_bits < need:
        raise BadPayloadError(f"type {t} payload has {n_bits} bits, its static data needs {need}")
    if t == 5:
        callsign, name, ship = _name(bits, 70, 42), _name(bits, 112, 120), bits.get(232, 8)
        dims = _dims(bits, 240)
    elif t == 19:
        name, ship = _name(bits, 143, 120), bits.get(263, 8)
        dims = _dims(bits, 271)
    elif part == "A":
        name = _name(bits, 40, 120)
    else:
        ship, callsign = bits.get(40, 8), _name(bits, 90, 42)
        if not is_auxiliary_craft(mmsi):  # an auxiliary craft sends its mother ship's MMSI there instead
            dims = _dims(bits, 132)
    return StaticReport(t, mmsi, msg.own, msg.t_s, name, callsign, ship or None, *dims, part, _CLASS[t])


def decode_report(msg: AisMessage) -> PositionReport | StaticReport | None:
    """The report the contact table uses from ``msg``: position (1, 2, 3, 9, 18, 19, 21, 27), static (5, 24),
    or None. For a type 21 that is its position (:func:`aton_report` has the rest).

    Type 19 carries both; this returns its position (call :func:`static_report` for the rest).

    Raises:
        BadPayloadError: as :func:`position_report` / :func:`static_report`.
    """
    t = msg.msg_type
    if t in POSITION_TYPES:
        return position_report(msg)
    if t in STATIC_TYPES:
        return static_report(msg)
    return None
