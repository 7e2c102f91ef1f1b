"""Decoded AIS in JSON (gpsd, AIS-catcher, aisstream) back to NMEA sentences for the contact table (pure).

Three ecosystems hand out AIS already decoded:

- **gpsd** (``?WATCH={"enable":true,"json":true,"scaled":false}``): objects of class ``"AIS"`` with the
  fields of its AIVDM documentation; unscaled, the numbers are the raw integers of ITU-R M.1371-5 (position in
  1/10000 minute, SOG in 0.1 kn, COG in 0.1 degree). No time of reception.
- **AIS-catcher** (``-o 5`` JSON over UDP, or ``-H`` HTTP POST with a ``"msgs"`` list): the same field names,
  scaled (in single precision), plus the received sentences themselves in ``"nmea"`` (used as they are) and
  the reception time ``"rxtime"`` (``YYYYMMDDhhmmss`` UTC) or ``"rxuxtime"`` (UNIX seconds).
- **aisstream.io** (WebSocket): ``{"MessageType": "PositionReport", "MetaData": {"time_utc": ...},
  "Message": {"PositionReport": {"UserID": ..., "Latitude": ..., ...}}}``: decoded, scaled, no NMEA.

Each message becomes the NMEA sentence(s) that carry exactly the fields used downstream (the sentences the
transmitter sent, when the JSON has them; otherwise an encoding of the decoded fields with every other field
"not available"), so that every feed goes through the one decoder and dating of
:mod:`common.ais.contacts`: the same "not available" rules, the same checks of lengths and ranges, the same
UTC-second dating. Scaled values are turned back into the integers they were decoded from by rounding
(exact: a value printed with 6 decimals is within 5e-7 degrees of ``raw / 600000``, less than half a
quantum); a value outside its field's range makes the message unusable, named in the error.

**Dating** (the sound rule of the tag block ``c:``). A feed's own time stamp (AIS-catcher's reception time,
aisstream's ``time_utc``) is only used when it is plausible against our reception time ``rx_s`` (UNIX
seconds, passed in): not more than ``ahead_s`` after it (clocks disagree by that much at most; a later
stamp is clamped to ``rx_s``, still an upper bound of the fix instant) and not more than ``max_delay_s``
before it (an older stamp is a wrong clock more often than a late message, and would age the contact out).
A plausible stamp goes into the sentences' tag block as ``c:`` (milliseconds when finer than a second);
otherwise there is none and the contact table dates the message by our reception time, which is always
after the fix. Either way the time stamp field (the UTC second of the fix) then resolves the fix instant.

Raises nothing on bad input: :func:`gpsd_to_nmea`, :func:`aiscatcher_to_nmea` and :func:`aisstream_to_nmea`
return a :class:`JsonLines` with the sentences or the reason the message was unusable.
"""

from __future__ import annotations

import calendar
import math
import re
from collections.abc import Mapping, Sequence
from datetime import UTC, datetime
from typing import Any, Final, NamedTuple

from common.ais.nmea import nmea_checksum
from common.errors import DecodeError

__all__ = [
    "AHEAD_S",
    "MAX_DELAY_S",
    "JsonAisError",
    "JsonLines",
    "aiscatcher_to_nmea",
    "aisstream_to_nmea",
    "checked_time",
    "encode_payload",
    "gpsd_to_nmea",
    "sentences",
]

AHEAD_S: Final = 2.0
"""Most a feed's time stamp may be after our reception time (NTP-synchronised clocks on both ends)."""
MAX_DELAY_S: Final = 60.0
"""Most a feed's time stamp may be before our reception time (the feed's own delay plus clock error)."""

_PAYLOAD_CHARS_PER_SENTENCE: Final = 60  # 14 + 60 + 5 = 79 characters: within NMEA's 82 with CR LF
_MAX_TAG_TIME_S: Final = 1e11  # the year 5138: a c: value this large would be read as milliseconds
_SOURCE_RE = re.compile(r"[^A-Za-z0-9_.\-]")


class JsonAisError(DecodeError):
    """A decoded AIS message in JSON that cannot become a sentence; the text names the field."""


class JsonLines(NamedTuple):
    """The outcome of one JSON message: the NMEA lines to feed (possibly none) and why not, if unusable.

    ``ignored`` is True for a well-formed message of no use to the contact table (another class of gpsd
    report, a message type that carries no position or static data): not an error. ``time_problem`` names a
    feed time stamp that was present but implausible (the lines are then undated).
    """

    lines: tuple[bytes, ...] = ()
    problem: str | None = None
    ignored: bool = False
    time_problem: str | None = None


# --------------------------------------------------------------------------- payload layout (ITU-R M.1371-5)

# (field, width in bits, kind): "u" unsigned, "s" two's complement, "t" six-bit text. Field names are gpsd's.
_Field = tuple[str, int, str]
_HEAD: tuple[_Field, ...] = (("type", 6, "u"), ("repeat", 2, "u"), ("mmsi", 30, "u"))
_FINE_POS: tuple[_Field, ...] = (("speed", 10, "u"), ("accuracy", 1, "u"), ("lon", 28, "s"), ("lat", 27, "s"))
_DIMS: tuple[_Field, ...] = (("to_bow", 9, "u"), ("to_stern", 9, "u"), ("to_port", 6, "u"), ("to_starboard", 6, "u"))
_CLASS_A: tuple[_Field, ...] = (
    *_HEAD, ("status", 4, "u"), ("turn", 8, "s"), *_FINE_POS, ("course", 12, "u"), ("heading", 9, "u"),
    ("second", 6, "u"), ("maneuver", 2, "u"), ("spare", 3, "u"), ("raim", 1, "u"), ("radio", 19, "u"),
)  # fmt: skip
_LAYOUTS: Final[dict[int | str, tuple[_Field, ...]]] = {
    1: _CLASS_A,
    2: _CLASS_A,
    3: _CLASS_A,
    5: (
        *_HEAD, ("ais_version", 2, "u"), ("imo", 30, "u"), ("callsign", 42, "t"), ("shipname", 120, "t"),
        ("shiptype", 8, "u"), *_DIMS, ("epfd", 4, "u"), ("month", 4, "u"), ("day", 5, "u"), ("hour", 5, "u"),
        ("minute", 6, "u"), ("draught", 8, "u"), ("destination", 120, "t"), ("dte", 1, "u"), ("spare", 1, "u"),
    ),
    9: (
        *_HEAD, ("alt", 12, "u"), *_FINE_POS, ("course", 12, "u"), ("second", 6, "u"), ("regional", 8, "u"),
        ("dte", 1, "u"), ("spare", 3, "u"), ("assigned", 1, "u"), ("raim", 1, "u"), ("radio", 20, "u"),
    ),
    18: (
        *_HEAD, ("reserved", 8, "u"), *_FINE_POS, ("course", 12, "u"), ("heading", 9, "u"), ("second", 6, "u"),
        ("regional", 2, "u"), ("cs", 1, "u"), ("display", 1, "u"), ("dsc", 1, "u"), ("band", 1, "u"),
        ("msg22", 1, "u"), ("assigned", 1, "u"), ("raim", 1, "u"), ("radio", 20, "u"),
    ),
    19: (
        *_HEAD, ("reserved", 8, "u"), *_FINE_POS, ("course", 12, "u"), ("heading", 9, "u"), ("second", 6, "u"),
        ("regional", 4, "u"), ("shipname", 120, "t"), ("shiptype", 8, "u"), *_DIMS, ("epfd", 4, "u"),
        ("raim", 1, "u"), ("dte", 1, "u"), ("assigned", 1, "u"), ("spare", 4, "u"),
    ),
    21: (
        *_HEAD, ("aid_type", 5, "u"), ("name", 120, "t"), ("accuracy", 1, "u"), ("lon", 28, "s"),
        ("lat", 27, "s"), *_DIMS, ("epfd", 4, "u"), ("second", 6, "u"), ("off_position", 1, "u"),
        ("regional", 8, "u"), ("raim", 1, "u"), ("virtual_aid", 1, "u"), ("assigned", 1, "u"), ("spare", 1, "u"),
    ),
    "24A": (*_HEAD, ("partno", 2, "u"), ("shipname", 120, "t")),
    "24B": (
        *_HEAD, ("partno", 2, "u"), ("shiptype", 8, "u"), ("vendorid", 18, "t"), ("model", 4, "u"),
        ("serial", 20, "u"), ("callsign", 42, "t"), *_DIMS, ("spare", 6, "u"),
    ),
    27: (
        *_HEAD, ("accuracy", 1, "u"), ("raim", 1, "u"), ("status", 4, "u"), ("lon", 18, "s"), ("lat", 17, "s"),
        ("speed", 6, "u"), ("course", 9, "u"), ("gnss", 1, "u"), ("spare", 1, "u"),
    ),
}  # fmt: skip

# "Not available" values of fields a JSON message may leave out (ITU-R M.1371-5; 0 elsewhere).
_FINE_NA: Final = {"lon": 181 * 600_000, "lat": 91 * 600_000, "speed": 1023, "course": 3600, "heading": 511}
_NA: Final[dict[int | str, dict[str, int]]] = {
    1: {**_FINE_NA, "status": 15, "turn": -128, "second": 60},
    5: {"hour": 24, "minute": 60},
    9: {**_FINE_NA, "alt": 4095, "second": 60},
    18: {**_FINE_NA, "second": 60},
    19: {**_FINE_NA, "second": 60},
    21: {"lon": 181 * 600_000, "lat": 91 * 600_000, "second": 60},
    # The latency bit (gpsd and pyais call it "gnss") defaults to 1: "more than 5 s old" (Table 86).
    27: {"lon": 181 * 600, "lat": 91 * 600, "speed": 63, "course": 511, "gnss": 1, "status": 15},
}
_NA[2] = _NA[3] = _NA[1]
_SIXBIT_TEXT: Final = "@ABCDEFGHIJKLMNOPQRSTUVWXYZ[\\]^_ !\"#$%&'()*+,-./0123456789:;<=>?"
_TEXT_VALUE: Final = {ch: i for i, ch in enumerate(_SIXBIT_TEXT)}


def _layout_key(fields: Mapping[str, Any]) -> int | str:
    t = fields.get("type")
    if t == 24:
        return "24B" if fields.get("partno") == 1 else "24A"
    if not isinstance(t, int) or t not in _LAYOUTS:
        raise JsonAisError(f"message type {t!r} is not one the contact table uses")
    return t


def _text_bits(value: object, width: int, name: str) -> int:
    if not isinstance(value, str):
        raise JsonAisError(f"field {name!r} must be a string, got {type(value).__name__}")
    n = width // 6
    # Characters outside the six-bit alphabet become '?': names and call signs do not bear on safety.
    text = value.upper()[:n].ljust(n, "@")
    out = 0
    for ch in text:
        out = (out << 6) | _TEXT_VALUE.get(ch, 15)
    return out


def encode_payload(fields: Mapping[str, Any]) -> tuple[bytes, int]:
    """The armoured six-bit payload and fill bits of one message given by its raw integer fields.

    ``fields`` uses gpsd's unscaled names (``type``, ``mmsi``, ``lat`` in 1/10000 minute, ...); a missing
    field is "not available" (or 0 where the standard has no such value); booleans count as 0/1.

    Raises:
        JsonAisError: a type without a layout here, a field of the wrong type or outside its width.
    """
    key = _layout_key(fields)
    na = _NA.get(key, {})
    acc = 0
    n_bits = 0
    for name, width, kind in _LAYOUTS[key]:
        value = fields.get(name)
        if kind == "t":
            bits = _text_bits("" if value is None else value, width, name)
        else:
            if value is None:
                value = na.get(name, 0)
            if not isinstance(value, int):
                raise JsonAisError(f"field {name!r} must be an integer, got {value!r:.40}")
            lo, hi = (-(1 << (width - 1)), (1 << (width - 1)) - 1) if kind == "s" else (0, (1 << width) - 1)
            if not lo <= value <= hi:
                raise JsonAisError(f"field {name!r} = {value} is outside [{lo}, {hi}] ({width} bits)")
            bits = value & ((1 << width) - 1)
        acc = (acc << width) | bits
        n_bits += width
    fill = (-n_bits) % 6
    acc <<= fill
    chars = bytearray()
    for i in range((n_bits + fill) // 6 - 1, -1, -1):
        v = (acc >> (6 * i)) & 0x3F
        chars.append(v + 48 if v < 40 else v + 56)
    return bytes(chars), fill


def _tag_block(source: str | None, time_s: float | None, time_res_s: float) -> bytes:
    items = []
    if source:
        items.append("s:" + _SOURCE_RE.sub("_", source)[:32])
    if time_s is not None and 0.0 <= time_s < _MAX_TAG_TIME_S:
        # Milliseconds only where the decoder reads them as such (a c: value above 1e11 is milliseconds).
        ms = time_res_s < 1.0 and time_s * 1000.0 > 1e11
        items.append(f"c:{math.floor(time_s * 1000.0)}" if ms else f"c:{math.floor(time_s)}")
    if not items:
        return b""
    body = ",".join(items).encode("ascii")
    return b"\\" + body + b"*%02X\\" % nmea_checksum(body)


def sentences(
    payload: bytes,
    fill: int,
    *,
    seq_id: int = 0,
    channel: str = "",
    source: str | None = None,
    time_s: float | None = None,
    time_res_s: float = 1.0,
) -> tuple[bytes, ...]:
    """``!AIVDM`` sentence(s) carrying ``payload`` (split in parts of 60 characters, ``seq_id`` 0..9 for a
    multi-part message), each led by a tag block with ``s:source`` and ``c:time_s`` when given (seconds when
    ``time_res_s >= 1``, else milliseconds, rounded down: the tag's interval contains ``time_s``)."""
    parts = [payload[i : i + _PAYLOAD_CHARS_PER_SENTENCE] for i in range(0, len(payload), _PAYLOAD_CHARS_PER_SENTENCE)]
    tag = _tag_block(source, time_s, time_res_s)
    seq = str(seq_id % 10).encode() if len(parts) > 1 else b""
    ch = channel.encode("ascii") if channel in {"A", "B", "1", "2"} else b""
    out = []
    for i, part in enumerate(parts, 1):
        body = b"AIVDM,%d,%d,%s,%s,%s,%d" % (len(parts), i, seq, ch, part, fill if i == len(parts) else 0)
        out.append(tag + b"!" + body + b"*%02X" % nmea_checksum(body))
    return tuple(out)


def checked_time(feed_s: float | None, rx_s: float) -> tuple[float | None, str | None]:
    """A feed's time stamp made safe to date a message received at ``rx_s`` (module docstring, "Dating").

    Returns ``(time, None)`` with ``time <= rx_s`` when plausible, ``(None, why)`` when not, ``(None, None)``
    without a stamp.
    """
    if feed_s is None:
        return None, None
    if not math.isfinite(feed_s) or feed_s > rx_s + AHEAD_S:
        return None, f"feed time {feed_s:.3f} is more than {AHEAD_S:g} s after its reception at {rx_s:.3f}"
    if feed_s < rx_s - MAX_DELAY_S:
        return None, f"feed time {feed_s:.3f} is more than {MAX_DELAY_S:g} s before its reception at {rx_s:.3f}"
    return min(feed_s, rx_s), None


# --------------------------------------------------------------------------- field access


def _number(value: object, name: str) -> float | None:
    if value is None:
        return None
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise JsonAisError(f"field {name!r} must be a number, got {value!r:.40}")
    x = float(value)
    if not math.isfinite(x) or abs(x) > 1e12:
        raise JsonAisError(f"field {name!r} = {value!r:.40} is not a finite number of a plausible size")
    return x


def _scaled(value: object, name: str, scale: float) -> int | None:
    x = _number(value, name)
    return None if x is None else round(x * scale)


def _raw_int(value: object, name: str) -> int | None:
    if value is None or isinstance(value, bool):
        return None if value is None else int(value)
    if isinstance(value, int):
        return value
    if isinstance(value, float) and value.is_integer() and abs(value) < 1e12:
        return int(value)
    raise JsonAisError(f"field {name!r} must be an integer, got {value!r:.40}")


def _flag(value: object) -> int | None:
    return None if value is None else int(bool(value))


def _text(value: object, name: str) -> str | None:
    if value is None:
        return None
    if not isinstance(value, str):
        raise JsonAisError(f"field {name!r} must be a string, got {value!r:.40}")
    return value


_FLAGS: Final = frozenset({"accuracy", "raim", "cs", "display", "dsc", "band", "msg22", "assigned", "dte",
                           "off_position", "virtual_aid", "gnss"})  # fmt: skip
_TEXTS: Final = frozenset({"shipname", "callsign", "destination", "name", "vendorid"})
_INTS: Final = frozenset({"type", "repeat", "mmsi", "status", "heading", "second", "maneuver", "radio", "reserved",
                          "regional", "shiptype", "to_bow", "to_stern", "to_port", "to_starboard", "epfd",
                          "ais_version", "imo", "alt", "aid_type", "partno", "model", "serial"})  # fmt: skip


def _gpsd_fields(obj: Mapping[str, Any]) -> list[dict[str, Any]]:
    """gpsd-style fields (scaled or not) -> raw fields of one or two messages (gpsd joins the parts of a 24)."""
    t = _raw_int(obj.get("type"), "type")
    if t is None:
        raise JsonAisError("no message 'type'")
    raw: dict[str, Any] = {}
    for name in _INTS:
        value = obj.get(name)
        if name == "status" and isinstance(value, str):
            continue  # scaled type 27: gpsd spells the navigational status out; not used downstream
        v = _raw_int(value, name)
        if v is not None:
            raw[name] = v
    for name in _FLAGS:
        v = _flag(obj.get(name))
        if v is not None:
            raw[name] = v
    for name in _TEXTS:
        s = _text(obj.get(name), name)
        if s is not None:
            raw[name] = s
    scaled = obj.get("scaled") is True
    coarse = t == 27
    for name, fine_scale, coarse_scale in (("lat", 600_000.0, 600.0), ("lon", 600_000.0, 600.0)):
        v = obj.get(name)
        if v is not None:
            raw[name] = _scaled(v, name, coarse_scale if coarse else fine_scale) if scaled else _raw_int(v, name)
    for name, scale in (("speed", 1.0 if t in {9, 27} else 10.0), ("course", 1.0 if coarse else 10.0)):
        v = obj.get(name)
        if v is not None:
            raw[name] = _scaled(v, name, scale) if scaled else _raw_int(v, name)
    turn = obj.get("turn")
    if isinstance(turn, int) and not isinstance(turn, bool) and not scaled:
        raw["turn"] = turn  # scaled, it is degrees a minute or a word ("fastleft"): not used downstream
    if t == 5:
        draught = obj.get("draught")
        if draught is not None:
            raw["draught"] = _scaled(draught, "draught", 10.0) if scaled else _raw_int(draught, "draught")
    if t != 24:
        return [raw]
    # gpsd reports the two parts of a type 24 joined (unless split24): part A has the name, B the rest.
    partno = raw.get("partno")
    out = []
    if partno in {None, 0} and "shipname" in raw:
        out.append({**raw, "partno": 0})
    if partno in {None, 1} and any(k in raw for k in ("shiptype", "callsign", "to_bow", "to_stern")):
        b = {k: v for k, v in raw.items() if k != "shipname"}
        out.append({**b, "partno": 1})
    if not out:
        raise JsonAisError("type 24 with neither a name (part A) nor ship type, call sign or dimensions (part B)")
    return out


def _encode_all(
    messages: Sequence[Mapping[str, Any]],
    seq_id: int,
    *,
    channel: str,
    source: str | None,
    time_s: float | None,
    time_res_s: float,
) -> tuple[bytes, ...]:
    lines: list[bytes] = []
    for i, fields in enumerate(messages):
        payload, fill = encode_payload(fields)
        lines += sentences(
            payload, fill, seq_id=seq_id + i, channel=channel, source=source, time_s=time_s, time_res_s=time_res_s
        )
    return tuple(lines)


def _position_or_static(t: object) -> bool:
    return isinstance(t, int) and (t in _LAYOUTS or t == 24)


def gpsd_to_nmea(obj: object, *, seq_id: int = 0, source: str | None = None) -> JsonLines:
    """One gpsd JSON report -> sentences. Reports of another class (VERSION, TPV, ...) and AIS types that carry
    no position or static data are ``ignored``; gpsd gives no reception time, so the lines are undated."""
    if not isinstance(obj, dict):
        return JsonLines(problem=f"a gpsd report must be a JSON object, got {type(obj).__name__}")
    if obj.get("class") != "AIS":
        return JsonLines(ignored=True)
    if not _position_or_static(obj.get("type")):
        return JsonLines(ignored=True) if isinstance(obj.get("type"), int) else JsonLines(problem="no message 'type'")
    try:
        lines = _encode_all(_gpsd_fields(obj), seq_id, channel="", source=source, time_s=None, time_res_s=1.0)
    except JsonAisError as exc:
        return JsonLines(problem=str(exc))
    return JsonLines(lines)


_NMEA_LINE = re.compile(rb"^(\\[^\\]{0,200}\\)?[!$][A-Z]{2}VD[MO],")


def _rxtime(obj: Mapping[str, Any]) -> tuple[float | None, float]:
    ux = obj.get("rxuxtime")
    if isinstance(ux, int | float) and not isinstance(ux, bool) and math.isfinite(ux):
        return float(ux), 1.0
    rx = obj.get("rxtime")
    if isinstance(rx, str) and len(rx) == 14 and rx.isdigit():
        try:
            when = datetime.strptime(rx, "%Y%m%d%H%M%S").replace(tzinfo=UTC)
        except ValueError:
            return None, 1.0
        return float(calendar.timegm(when.utctimetuple())), 1.0
    return None, 1.0


def aiscatcher_to_nmea(obj: object, rx_s: float, *, seq_id: int = 0, source: str | None = None) -> JsonLines:
    """One AIS-catcher JSON message (``-o 5`` style) received at ``rx_s`` (UNIX seconds) -> sentences.

    The received sentences in ``"nmea"`` are used as they are (the payload as the transmitter sent it); a
    message without them is unusable (see the comment below). A plausible ``rxtime``/``rxuxtime`` goes into
    a tag block ``c:`` (sentences that have a tag block keep theirs).
    """
    if not isinstance(obj, dict):
        return JsonLines(problem=f"an AIS-catcher message must be a JSON object, got {type(obj).__name__}")
    if obj.get("class", "AIS") != "AIS":
        return JsonLines(ignored=True)
    stamp, res = _rxtime(obj)
    time_s, time_problem = checked_time(stamp, rx_s)
    nmea = obj.get("nmea")
    if isinstance(nmea, list) and nmea and all(isinstance(x, str) for x in nmea):
        raw_lines = [x.strip().encode("ascii", "replace") for x in nmea]
        if all(_NMEA_LINE.match(x) for x in raw_lines):
            tag = _tag_block(source, time_s, res)
            lines = tuple(x if x.startswith(b"\\") else tag + x for x in raw_lines)
            return JsonLines(lines, time_problem=time_problem)
    t = obj.get("type")
    if isinstance(t, int) and not isinstance(t, bool) and not _position_or_static(t):
        return JsonLines(ignored=True, time_problem=time_problem)
    # Its decoded fields are not a substitute: AIS-catcher prints single-precision floats (the documented
    # example has lat 60.148106 for the transmitted 36088863 / 600000 = 60.148105), up to 2 quanta of
    # 1/10000 minute off, more than the contact table's position resolution allows for.
    return JsonLines(
        problem="no AIS sentences in 'nmea' (decoded fields alone are single-precision: not precise enough)",
        time_problem=time_problem,
    )


# aisstream's message names (its OpenAPI models) -> ITU message types; the fields are its Go decoder's.
_AISSTREAM_TYPES: Final = {
    "PositionReport": None,  # 1, 2 or 3: from MessageID
    "StandardClassBPositionReport": 18,
    "ExtendedClassBPositionReport": 19,
    "LongRangeAisBroadcastMessage": 27,
    "ShipStaticData": 5,
    "StaticDataReport": 24,
    "StandardSearchAndRescueAircraftReport": 9,
    "AidsToNavigationReport": 21,
}
_TIME_UTC = re.compile(r"^(\d{4})-(\d\d)-(\d\d)[ T](\d\d):(\d\d):(\d\d)(?:\.(\d{1,9}))?(?: ?(?:\+0000|Z))?(?: UTC)?$")


def _time_utc(text: object) -> float | None:
    """aisstream's ``time_utc`` (Go's time format, e.g. ``2026-01-19 02:41:51.011109855 +0000 UTC``) in UNIX s."""
    if not isinstance(text, str):
        return None
    m = _TIME_UTC.match(text.strip())
    if m is None:
        return None
    y, mo, d, h, mi, s = (int(g) for g in m.groups()[:6])
    try:
        base = calendar.timegm(datetime(y, mo, d, h, mi, s, tzinfo=UTC).utctimetuple())
    except ValueError:
        return None
    frac = m.group(7)
    return base + (int(frac) / 10 ** len(frac) if frac else 0.0)


def _dims(obj: Mapping[str, Any], raw: dict[str, Any]) -> None:
    dim = obj.get("Dimension")
    if isinstance(dim, dict):
        for key, name in (("A", "to_bow"), ("B", "to_stern"), ("C", "to_port"), ("D", "to_starboard")):
            v = _raw_int(dim.get(key), name)
            if v is not None:
                raw[name] = v


def _aisstream_fields(kind: str, body: Mapping[str, Any]) -> list[dict[str, Any]]:
    t = _AISSTREAM_TYPES[kind]
    if t is None:
        t = _raw_int(body.get("MessageID"), "MessageID")
        if t not in {1, 2, 3}:
            raise JsonAisError(f"PositionReport with MessageID {t!r}, not 1, 2 or 3")
    mmsi = _raw_int(body.get("UserID"), "UserID")
    if mmsi is None:
        raise JsonAisError("no 'UserID' (MMSI)")
    raw: dict[str, Any] = {"type": t, "mmsi": mmsi}
    for key, name in (("RepeatIndicator", "repeat"), ("NavigationalStatus", "status"), ("TrueHeading", "heading"),
                      ("Timestamp", "second"), ("Type", "aid_type" if t == 21 else "shiptype"),
                      ("ImoNumber", "imo"), ("Altitude", "alt"), ("FixType", "epfd"), ("Fixtype", "epfd")):  # fmt: skip
        v = _raw_int(body.get(key), key)
        if v is not None:
            raw[name] = v
    for key, name in (("PositionAccuracy", "accuracy"), ("Raim", "raim"), ("PositionLatency", "gnss"),
                      ("OffPosition", "off_position"), ("VirtualAtoN", "virtual_aid"), ("Dte", "dte")):  # fmt: skip
        v = _flag(body.get(key))
        if v is not None:
            raw[name] = v
    for key, name in (("Name", "name" if t == 21 else "shipname"), ("CallSign", "callsign"),
                      ("Destination", "destination")):  # fmt: skip
        s = _text(body.get(key), key)
        if s is not None:
            raw[name] = s
    coarse = t == 27
    for key, name in (("Latitude", "lat"), ("Longitude", "lon")):
        v = _scaled(body.get(key), key, 600.0 if coarse else 600_000.0)
        if v is not None:
            raw[name] = v
    sog = _scaled(body.get("Sog"), "Sog", 1.0 if t in {9, 27} else 10.0)
    if sog is not None:
        raw["speed"] = sog
    cog = _scaled(body.get("Cog"), "Cog", 1.0 if coarse else 10.0)
    if cog is not None:
        raw["course"] = cog
    rot = body.get("RateOfTurn")
    if isinstance(rot, int) and not isinstance(rot, bool) and -128 <= rot <= 127:
        raw["turn"] = rot
    _dims(body, raw)
    if t == 5:
        draught = _scaled(body.get("MaximumStaticDraught"), "MaximumStaticDraught", 10.0)
        if draught is not None:
            raw["draught"] = draught
    if t != 24:
        return [raw]
    out = []
    report_a, report_b = body.get("ReportA"), body.get("ReportB")
    if isinstance(report_a, dict) and report_a.get("Valid") is True:
        part_name = _text(report_a.get("Name"), "ReportA.Name")
        out.append({**raw, "partno": 0, "shipname": part_name or ""})
    if isinstance(report_b, dict) and report_b.get("Valid") is True:
        b: dict[str, Any] = {**raw, "partno": 1}
        ship = _raw_int(report_b.get("ShipType"), "ReportB.ShipType")
        if ship is not None:
            b["shiptype"] = ship
        call = _text(report_b.get("CallSign"), "ReportB.CallSign")
        if call is not None:
            b["callsign"] = call
        _dims(report_b, b)
        out.append(b)
    if not out:
        raise JsonAisError("StaticDataReport with neither a valid ReportA nor a valid ReportB")
    return out


def aisstream_to_nmea(obj: object, rx_s: float, *, seq_id: int = 0, source: str | None = None) -> JsonLines:
    """One aisstream.io WebSocket message received at ``rx_s`` (UNIX seconds) -> sentences.

    ``MetaData.time_utc``, when plausible, dates them (tag block ``c:``, milliseconds). Messages of other
    types are ``ignored``; one whose ``Valid`` is false is a problem (the service could not decode it).
    """
    if not isinstance(obj, dict):
        return JsonLines(problem=f"an aisstream message must be a JSON object, got {type(obj).__name__}")
    if "error" in obj and "MessageType" not in obj:
        return JsonLines(problem=f"the server reports an error: {str(obj['error'])[:80]!r}")
    kind = obj.get("MessageType")
    if not isinstance(kind, str):
        return JsonLines(problem="no 'MessageType'")
    if kind not in _AISSTREAM_TYPES:
        return JsonLines(ignored=True)
    message = obj.get("Message")
    body = message.get(kind) if isinstance(message, dict) else None
    if not isinstance(body, dict):
        return JsonLines(problem=f"no 'Message.{kind}' object")
    meta = obj.get("MetaData")
    stamp = _time_utc(meta.get("time_utc")) if isinstance(meta, dict) else None
    time_s, time_problem = checked_time(stamp, rx_s)
    if body.get("Valid") is False:
        return JsonLines(problem=f"{kind} marked not valid by the server", time_problem=time_problem)
    try:
        lines = _encode_all(
            _aisstream_fields(kind, body), seq_id, channel="", source=source, time_s=time_s, time_res_s=0.001
        )
    except JsonAisError as exc:
        return JsonLines(problem=str(exc), time_problem=time_problem)
    return JsonLines(lines, time_problem=time_problem)
