"""NMEA 0183 framing of AIS sentences: checksum, tag blocks, multi-part assembly, failures counted by kind.

Two APIs (both pure: the caller passes the bytes and the time of reception ``t_s``, seconds):

- per line, :func:`parse_sentence` and :func:`assemble`: raise an :class:`AisNmeaError` subclass
  (a :class:`common.errors.NmeaError`, hence a ``ValueError``) whose ``kind`` and text name the problem;
- per stream, :class:`AisStreamDecoder`: never raises on bad input. It counts every failure by
  :class:`FailureKind` in :attr:`AisStreamDecoder.stats` and keeps the last few reasons for diagnostics.

Sentence layout (IEC 61162-1 / NMEA 0183; AIS encapsulation per ITU-R M.1371 Annex 8 and IEC 61162-1
Annex H)::

    [\\tag-block*hh\\]!ccVDM,<count>,<number>,<seq id>,<channel>,<payload>,<fill bits>*hh[,receiver extras]

- ``VDM`` is a message received from another station, ``VDO`` one from our own transponder (own ship).
- The checksum ``hh`` is the XOR of every byte strictly between ``!`` and ``*``, as two hex digits.
- A tag block (NMEA 4.x) has its own checksum over the bytes between ``\\`` and ``*``; of its fields we use
  ``c:`` (UNIX time of reception, integer seconds, or milliseconds when > 1e11) and ``s:`` (source). A tag
  block is metadata *about* a sentence that carries its own checksum: any fault in it (checksum, framing, a
  field that is not printable ASCII, a ``c:`` that is not a time) makes the decoder ignore the tag block and
  count a :class:`TagFault`, never drop the sentence (gpsd and pyais decode these too). Its ``c:`` is used
  only within ``tag_time_tolerance_s`` of the reception time (:class:`AisStreamDecoder`).
- Some receivers append their own comma-separated fields after the checksum (signal level, time...): they
  are tolerated and ignored; anything else after the checksum is bad framing.
- A message longer than one sentence is sent as ``count`` sentences sharing ``seq id`` and ``channel``,
  numbered 1..count, in order. Sentences of different messages may interleave (other seq ids, other channel,
  other talker, other source): each (source, talker, sentence type, channel, seq id) has its own slot.

Why our own framing rather than pyais's streams: pyais does not verify checksums unless asked (and then
raises), drops out-of-order fragments silently, and cannot tell which failures happened; it is used here for
what it does well, turning a payload into fields (:mod:`common.ais.decode`).
"""

from __future__ import annotations

import enum
import math
import re
import struct
from collections import deque
from collections.abc import Iterable, Iterator, Sequence
from dataclasses import dataclass, field
from functools import reduce
from operator import xor
from typing import Any, NamedTuple

from pyais.bit_vector import bit_vector
from pyais.messages import MSG_CLASS

from common.ais.batch import FastPosition, fast_positions
from common.errors import InvalidArgumentError, NmeaError
from common.validate import finite_float

__all__ = [
    "SUPPORTED_TYPES",
    "TAG_TIME_TOLERANCE_S",
    "AisMessage",
    "AisNmeaError",
    "AisSentence",
    "AisStreamDecoder",
    "BadChecksumError",
    "BadFramingError",
    "BadPayloadError",
    "DecoderStats",
    "ExpiredFragmentError",
    "FailureKind",
    "NotAisError",
    "OrphanFragmentError",
    "TagFault",
    "UnsupportedTypeError",
    "assemble",
    "nmea_checksum",
    "parse_sentence",
    "parse_sentence_slow",
    "tag_time_interval",
]


class FailureKind(enum.StrEnum):
    """Why a line or a message was not used. ``NOT_AIS`` is an ignored sentence (e.g. ``$GPRMC``), not a fault."""

    BAD_CHECKSUM = "bad_checksum"
    BAD_FRAMING = "bad_framing"
    BAD_PAYLOAD = "bad_payload"
    ORPHAN_FRAGMENT = "orphan_fragment"
    EXPIRED_FRAGMENT = "expired_fragment"
    UNSUPPORTED_TYPE = "unsupported_type"
    NOT_AIS = "not_ais"


class TagFault(enum.StrEnum):
    """Why a tag block was ignored. The sentence it preceded is still used: these are counted apart from the
    failures (:attr:`DecoderStats.tag_faults`), since no line or message is lost by them."""

    BAD_TAG_CHECKSUM = "bad_tag_checksum"
    BAD_TAG_FRAMING = "bad_tag_framing"
    BAD_TAG_FIELD = "bad_tag_field"
    TAG_TIME_OFF = "tag_time_off"


class AisNmeaError(NmeaError):
    """A sentence or message that cannot be used; ``kind`` says why, the text names the field at fault."""

    kind: FailureKind = FailureKind.BAD_FRAMING

    def __init__(self, reason: str) -> None:
        self.reason = reason
        super().__init__(f"{self.kind.value}: {reason}")


class BadChecksumError(AisNmeaError):
    """The sentence's (or its tag block's) checksum does not match the XOR of its bytes."""

    kind = FailureKind.BAD_CHECKSUM


class BadFramingError(AisNmeaError):
    """The line is not a well-formed NMEA sentence (delimiters, field count, field syntax)."""

    kind = FailureKind.BAD_FRAMING


class BadPayloadError(AisNmeaError):
    """The six-bit payload is empty, has invalid characters, or is too short for its message type."""

    kind = FailureKind.BAD_PAYLOAD


class OrphanFragmentError(AisNmeaError):
    """A fragment of a multi-part message arrived without its predecessors (or twice)."""

    kind = FailureKind.ORPHAN_FRAGMENT


class ExpiredFragmentError(AisNmeaError):
    """A multi-part message never completed: its pending parts expired or were superseded."""

    kind = FailureKind.EXPIRED_FRAGMENT


class UnsupportedTypeError(AisNmeaError):
    """The AIS message type is not defined by ITU-R M.1371 or not decodable by pyais (0, 29..63)."""

    kind = FailureKind.UNSUPPORTED_TYPE


class NotAisError(AisNmeaError):
    """A valid NMEA sentence that is not ``VDM``/``VDO`` (GNSS, alarms...): ignored, not a fault."""

    kind = FailureKind.NOT_AIS


# Message types pyais decodes, minus 0 (not defined by ITU-R M.1371; pyais maps it onto type 1).
SUPPORTED_TYPES: frozenset[int] = frozenset(t for t in MSG_CLASS if t != 0)

# Six-bit armouring: '0'..'W' are 0..39 and '`'..'w' are 40..63 (ITU-R M.1371 Annex 8, Table 47).
_ARMOR_CHARS = bytes(range(48, 88)) + bytes(range(96, 120))
_SIXBIT = [0] * 256
for _i, _c in enumerate(_ARMOR_CHARS):
    _SIXBIT[_c] = _i
_HEX = frozenset(b"0123456789ABCDEFabcdef")
_DIGIT = {ord(str(i)): i for i in range(10)}
_CHANNELS = frozenset(b"ABCD12")
_AIS_KINDS = frozenset((b"VDM", b"VDO"))
_CHANNEL_NAME = {bytes([c]): chr(c) for c in _CHANNELS} | {b"": ""}
# Every pair of hex digits in any mix of cases ("aA" too: a checksum is compared, never a spelling).
_HEXVAL = {bytes((hi, lo)): int(bytes((hi, lo)), 16) for hi in _HEX for lo in _HEX}
_FAST = re.compile(
    rb"!([A-Z]{2})VD([MO]),([1-9]),([1-9]),([0-9]?),([ABCD12]?),([0-W`-w]{0,82}),([0-5])\*([0-9A-Fa-f]{2})(?:,[^\r\n]*)?\Z"
)
_MAX_PAYLOAD_CHARS = 82  # a sentence is at most 82 characters, so is its payload
_MIN_MESSAGE_BITS = 38  # message id, repeat indicator and MMSI: anything shorter identifies nobody
_EPOCH_MS_THRESHOLD = 1e11  # a c: value above this is milliseconds (1e11 s is the year 5138)
_MAX_TIME_DIGITS = 16  # UNIX milliseconds have 13 digits until the year 2286; more is no time (and no float)
_TAG_KEY = re.compile(rb"[A-Za-z]{1,8}\Z")
_PRINTABLE = bytes(range(0x20, 0x7F))
_INF = float("inf")
TAG_TIME_TOLERANCE_S = 60.0
"""Most a tag block's ``c:`` may differ from the reception time and still be used (docs/ais.md §1)."""
_WORDS = {n: struct.Struct(f"<{n}Q").unpack for n in range(1, 12)}


def nmea_checksum(body: bytes) -> int:
    """XOR of every byte of ``body`` (the text strictly between ``!``/``$``/``\\`` and ``*``), 0..255."""
    n = (len(body) + 7) >> 3
    if n == 0:
        return 0
    if n >= 12:
        return int(reduce(xor, body, 0))
    # XOR eight bytes at a time in machine words, then fold the word: several times faster than a byte loop
    # (docs/benchmarks.md, "From the notes: code comments").
    word: int = reduce(xor, _WORDS[n](body + b"\0" * ((n << 3) - len(body))))
    word ^= word >> 32
    word ^= word >> 16
    word ^= word >> 8
    return word & 0xFF


def _show(raw: bytes, limit: int = 40) -> str:
    text = raw.decode("ascii", "backslashreplace")
    return text if len(text) <= limit else text[:limit] + "..."


class AisSentence(NamedTuple):
    """One framed, checksum-verified ``VDM``/``VDO`` sentence (not yet assembled or decoded).

    ``seq_id`` is -1 when the field is empty. ``tag_time_s`` is the tag block's ``c:`` time (UNIX seconds),
    ``tag_time_res_s`` its resolution (1 s, or 0.001 s for milliseconds); both None/0 without one.
    ``tag_fault`` is ``(kind, reason)`` when a tag block was there but ignored (then every ``tag_*`` field is
    None/0), else None.
    """

    talker: bytes
    own: bool
    total: int
    number: int
    seq_id: int
    channel: str
    payload: bytes
    fill_bits: int
    tag_time_s: float | None = None
    tag_time_res_s: float = 0.0
    tag_source: str | None = None
    tag_fault: tuple[TagFault, str] | None = None


class _TagBlockError(Exception):
    def __init__(self, kind: TagFault, reason: str) -> None:
        self.kind = kind
        self.reason = reason
        super().__init__(reason)


def _parse_tag_block(tag: bytes) -> tuple[float | None, float, str | None]:
    """``(c: time, its resolution, s: source)`` of the text between the two backslashes.

    Raises:
        _TagBlockError: naming the fault (never anything else, whatever the bytes).
    """
    star = tag.rfind(b"*")
    if star < 0:
        raise _TagBlockError(TagFault.BAD_TAG_FRAMING, f"tag block '{_show(tag)}' has no '*' checksum delimiter")
    hh = tag[star + 1 :]
    if len(hh) != 2 or not _HEX.issuperset(hh):
        raise _TagBlockError(TagFault.BAD_TAG_FRAMING, f"tag block checksum '{_show(hh)}' is not two hex digits")
    body = tag[:star]
    computed = nmea_checksum(body)
    if computed != int(hh, 16):
        raise _TagBlockError(
            TagFault.BAD_TAG_CHECKSUM,
            f"tag block checksum *{hh.decode('ascii')} does not match its bytes (*{computed:02X})",
        )
    time_s: float | None = None
    res_s = 0.0
    source: str | None = None
    seen: set[bytes] = set()
    for item in body.split(b","):
        key, sep, value = item.partition(b":")
        if not sep or _TAG_KEY.match(key) is None:
            raise _TagBlockError(
                TagFault.BAD_TAG_FIELD, f"tag block field '{_show(item)}' is not of the form key:value"
            )
        if value.translate(None, _PRINTABLE):
            raise _TagBlockError(
                TagFault.BAD_TAG_FIELD,
                f"tag block field '{key.decode('ascii')}:' holds bytes that are not printable ASCII",
            )
        if key in seen:
            raise _TagBlockError(TagFault.BAD_TAG_FIELD, f"tag block field '{key.decode('ascii')}:' appears twice")
        seen.add(key)
        if key == b"c":
            if not value.isdigit() or len(value) > _MAX_TIME_DIGITS:
                raise _TagBlockError(
                    TagFault.BAD_TAG_FIELD, f"tag block c: field '{_show(value)}' is not an integer UNIX time"
                )
            stamp = int(value)
            if stamp > _EPOCH_MS_THRESHOLD:
                time_s, res_s = stamp / 1000.0, 0.001
            else:
                time_s, res_s = float(stamp), 1.0
        elif key == b"s":
            source = value.decode("ascii")
    return time_s, res_s, source


def parse_sentence(line: bytes | str) -> AisSentence:
    """Frame and verify one NMEA line (with an optional NMEA 4.x tag block) as an AIS sentence.

    Returns:
        the sentence's fields; the payload is checked for valid six-bit characters but not decoded. A faulty
        tag block raises nothing: it is ignored and named in ``tag_fault``.

    Raises:
        BadFramingError: missing ``!``/``*``, wrong field count, malformed count/number/seq id/channel/fill
            field, non-ASCII bytes, or characters after the checksum that are not receiver extras.
        BadChecksumError: the sentence's checksum does not match.
        BadPayloadError: an empty payload or one with characters outside the six-bit alphabet.
        NotAisError: a valid sentence that is not VDM/VDO.
    """
    if isinstance(line, str):
        try:
            raw = line.encode("ascii")
        except UnicodeEncodeError:
            raise BadFramingError("line contains non-ASCII characters") from None
    else:
        raw = line
    raw = raw.strip()
    if not raw:
        raise BadFramingError("empty line")
    tag_time_s: float | None = None
    tag_res_s = 0.0
    tag_source: str | None = None
    tag_fault: tuple[TagFault, str] | None = None
    if raw[0] == 0x5C:  # '\' opens a tag block
        end = raw.find(b"\\", 1)
        if end < 0:
            # The sentence (if any) still carries its own checksum: use it, without the tag block.
            end = raw.find(b"!") - 1
            if end < 0:
                raise BadFramingError("tag block opened with '\\' is never closed")
            tag_fault = (TagFault.BAD_TAG_FRAMING, "tag block opened with '\\' is never closed")
        else:
            try:
                tag_time_s, tag_res_s, tag_source = _parse_tag_block(raw[1:end])
            except _TagBlockError as err:
                tag_fault = (err.kind, err.reason)
        raw = raw[end + 1 :]
    m = _FAST.match(raw)
    if m is not None:
        # Fast path: one regular expression checks the syntax of every field; the checksum and the
        # fragment number (<= count) are all that is left. Anything it rejects goes to parse_sentence_slow, which
        # finds and names the problem.
        talker, vd, f_count, f_number, f_seq, f_channel, payload, f_fill, hh = m.groups()
        count = f_count[0] - 48
        number = f_number[0] - 48
        if number <= count and nmea_checksum(raw[1 : m.end(8)]) == _HEXVAL[hh]:
            if not payload:
                raise BadPayloadError(f"VD{vd.decode()} sentence with an empty payload")
            return AisSentence(
                talker,
                vd == b"O",
                count,
                number,
                f_seq[0] - 48 if f_seq else -1,
                _CHANNEL_NAME[f_channel],
                payload,
                f_fill[0] - 48,
                tag_time_s,
                tag_res_s,
                tag_source,
                tag_fault,
            )
    return parse_sentence_slow(raw, tag_time_s, tag_res_s, tag_source, tag_fault)


def parse_sentence_slow(
    raw: bytes,
    tag_time_s: float | None,
    tag_res_s: float,
    tag_source: str | None,
    tag_fault: tuple[TagFault, str] | None = None,
) -> AisSentence:
    """The field-by-field checks of :func:`parse_sentence`, raising the error that names the problem.

    ``raw`` is the sentence after its tag block (stripped), the tag fields as :func:`parse_sentence` read them.
    :func:`parse_sentence` takes this path for whatever its fast path does not accept; public so that the
    tests can hold the two paths to the same outcome on any input."""
    if not raw or raw[0] != 0x21:  # '!' starts an encapsulated sentence
        if raw[:1] == b"$":
            raise NotAisError(f"'{_show(raw[:6])}' is a '$' sentence, not AIS encapsulation")
        raise BadFramingError(f"sentence does not start with '!': '{_show(raw, 20)}'")
    star = raw.find(b"*")
    if star < 0:
        raise BadFramingError("no '*' checksum delimiter")
    hh = raw[star + 1 : star + 3]
    if len(hh) != 2 or not _HEX.issuperset(hh):
        raise BadFramingError(f"checksum '{_show(raw[star : star + 3])}' is not '*' and two hex digits")
    if len(raw) > star + 3 and raw[star + 3] != 0x2C:  # only ',receiver,extras' may follow the checksum
        raise BadFramingError(f"unexpected characters after the checksum: '{_show(raw[star + 3 :], 20)}'")
    body = raw[1:star]
    if not body.isascii():
        raise BadFramingError("sentence contains non-ASCII bytes")
    computed = nmea_checksum(body)
    if computed != int(hh, 16):
        raise BadChecksumError(f"checksum *{hh.decode()} does not match the sentence's bytes (*{computed:02X})")
    fields = body.split(b",")
    head = fields[0]
    kind = head[2:]
    if len(head) != 5 or kind not in _AIS_KINDS:
        raise NotAisError(f"'{_show(head)}' is not a VDM/VDO sentence")
    if len(fields) != 7:
        raise BadFramingError(f"{head.decode()} needs 7 comma-separated fields, got {len(fields)}")
    _, f_count, f_number, f_seq, f_channel, payload, f_fill = fields
    count = _DIGIT.get(f_count[0], 0) if len(f_count) == 1 else 0
    if count < 1:
        raise BadFramingError(f"fragment count '{_show(f_count)}' is not a digit 1..9")
    number = _DIGIT.get(f_number[0], 0) if len(f_number) == 1 else 0
    if not 1 <= number <= count:
        raise BadFramingError(f"fragment number '{_show(f_number)}' is not a digit 1..{count}")
    if not f_seq:
        seq_id = -1
    elif len(f_seq) == 1 and f_seq[0] in _DIGIT:
        seq_id = _DIGIT[f_seq[0]]
    else:
        raise BadFramingError(f"sequential message id '{_show(f_seq)}' is not empty or a digit 0..9")
    if len(f_channel) > 1 or (f_channel and f_channel[0] not in _CHANNELS):
        raise BadFramingError(f"radio channel '{_show(f_channel)}' is not empty, A, B, C, D, 1 or 2")
    fill = _DIGIT.get(f_fill[0], 9) if len(f_fill) == 1 else 9
    if fill > 5:
        raise BadFramingError(f"fill bits '{_show(f_fill)}' is not a digit 0..5")
    if not payload:
        raise BadPayloadError(f"{kind.decode()} sentence with an empty payload")
    if len(payload) > _MAX_PAYLOAD_CHARS:
        raise BadPayloadError(f"payload of {len(payload)} characters is longer than a sentence can be")
    stray = payload.translate(None, _ARMOR_CHARS)
    if stray:
        raise BadPayloadError(f"payload contains characters outside the six-bit alphabet: {_show(stray[:5])!r}")
    return AisSentence(
        head[:2],
        kind == b"VDO",
        count,
        number,
        seq_id,
        f_channel.decode("ascii"),
        payload,
        fill,
        tag_time_s,
        tag_res_s,
        tag_source,
        tag_fault,
    )


class AisMessage(NamedTuple):
    """One complete AIS message (one or more sentences assembled), not yet decoded into fields.

    Attributes:
        msg_type: the AIS message id (first six bits of the payload).
        own: True for ``VDO`` (our own transponder), False for ``VDM``.
        payload, fill_bits: the six-bit payload of all parts joined, and the fill bits of the last part.
        t_s, t_res_s: the message was received in ``[t_s, t_s + t_res_s]`` (seconds, the caller's clock):
            ``[t_rx_s, t_rx_s]``, or ``[c, t_rx_s]`` when a tag block's ``c:`` time is earlier than the
            reception time by at most the tolerance (:func:`tag_time_interval`).
        t_rx_s: the reception time passed by the caller for the last part.
        channel, talker, source: as framed; ``source`` is the caller's source name.
        parts: how many sentences made the message.
    """

    msg_type: int
    own: bool
    payload: bytes
    fill_bits: int
    t_s: float
    t_res_s: float
    t_rx_s: float
    channel: str
    talker: bytes
    source: str
    parts: int

    @property
    def bits(self) -> Any:
        """The payload as a (new) pyais bit vector."""
        return bit_vector(self.payload, self.fill_bits)

    @property
    def n_bits(self) -> int:
        """Number of payload bits (six per character, minus the fill bits)."""
        return 6 * len(self.payload) - self.fill_bits

    @property
    def mmsi(self) -> int:
        """The MMSI of the sender (bits 8..37)."""
        return int(self.bits.get(8, 30))

    def __repr__(self) -> str:
        return f"AisMessage(type={self.msg_type}, mmsi={self.mmsi}, own={self.own}, t_s={self.t_s}, parts={self.parts})"


def tag_time_interval(tag_time_s: float, t_rx_s: float, tolerance_s: float) -> tuple[float, float] | None:
    """``(t_s, t_res_s)`` of a message whose tag block says ``c:`` = ``tag_time_s``, received at ``t_rx_s``;
    None when the two differ by more than ``tolerance_s`` (the tag time is then ignored).

    The reception time the caller passes is on the fleet's time base (the boats' positions are dated on it)
    and, by the caller's contract, not earlier than the true reception; the receiver's clock is another
    clock. So ``c:`` only ever moves the *lower* end of the reception interval back (a relay that delayed
    the sentence): ``[min(c, t_rx), t_rx]``. Dating from it can only widen a fix's interval, never shift it
    past the truth. Beyond the tolerance the two clocks are not one time base (simulation seconds against
    UNIX time, an unset receiver clock, a time-zone or milliseconds mix-up, a replayed recording) and
    ``c:`` says nothing about our clock.
    """
    if not -tolerance_s <= tag_time_s - t_rx_s <= tolerance_s:
        return None
    lo = min(tag_time_s, t_rx_s)
    res = t_rx_s - lo
    while lo + res < t_rx_s:  # the upper end rounds up to the reception time, never below it
        res = math.nextafter(res, _INF)
    return lo, res


def _message(
    parts: list[AisSentence] | tuple[AisSentence, ...],
    t_rx_s: float,
    source: str,
    tag_tolerance_s: float | None,
) -> tuple[AisMessage, str | None]:
    """The message of ``parts`` and, when a tag time was there but off by more than ``tag_tolerance_s``
    (None: tag times unused), the reason it was ignored."""
    first = parts[0]
    payload = first.payload if len(parts) == 1 else b"".join(p.payload for p in parts)
    fill = parts[-1].fill_bits
    n_bits = 6 * len(payload) - fill
    if n_bits < _MIN_MESSAGE_BITS:
        raise BadPayloadError(f"payload of {n_bits} bits is too short to hold a message id and an MMSI")
    msg_type = _SIXBIT[payload[0]]
    if msg_type not in SUPPORTED_TYPES:
        raise UnsupportedTypeError(f"message type {msg_type} is not defined by ITU-R M.1371 / pyais")
    t_s, res_s = t_rx_s, 0.0
    off: str | None = None
    if tag_tolerance_s is not None:
        tag = next((p.tag_time_s for p in parts if p.tag_time_s is not None), None)
        if tag is not None:
            got = tag_time_interval(tag, t_rx_s, tag_tolerance_s)
            if got is None:
                off = _tag_off_reason(tag, t_rx_s, tag_tolerance_s)
            else:
                t_s, res_s = got
    msg = AisMessage(
        msg_type, first.own, payload, fill, t_s, res_s, t_rx_s, first.channel, first.talker, source, len(parts)
    )
    return msg, off


def _tag_off_reason(tag_s: float, t_rx_s: float, tolerance_s: float) -> str:
    off = tag_s - t_rx_s
    return f"tag block c: time {tag_s:.3f} is {off:+.3g} s from the reception time (tolerance {tolerance_s:g} s)"


def assemble(
    sentences: Iterable[AisSentence],
    *,
    t_rx_s: float = 0.0,
    source: str = "",
    use_tag_time: bool = True,
    tag_time_tolerance_s: float = TAG_TIME_TOLERANCE_S,
) -> AisMessage:
    """Join the sentences of one message (all its parts, in order) into an :class:`AisMessage`.

    A tag block time is used as :func:`tag_time_interval` says (ignored beyond ``tag_time_tolerance_s``).

    Raises:
        OrphanFragmentError: the parts are not 1..count of one message (missing, repeated, mixed seq ids).
        BadPayloadError: the joined payload is too short to identify a sender.
        UnsupportedTypeError: the message type is 0 or beyond what pyais decodes.
    """
    parts = tuple(sentences)
    if not parts:
        raise OrphanFragmentError("no sentence given")
    first = parts[0]
    numbers = [p.number for p in parts]
    if numbers != list(range(1, first.total + 1)) or any(
        (p.total, p.seq_id, p.channel, p.talker, p.own)
        != (first.total, first.seq_id, first.channel, first.talker, first.own)
        for p in parts
    ):
        raise OrphanFragmentError(
            f"parts {numbers} of a {first.total}-part message (seq id {first.seq_id}) do not form one message"
        )
    tol = finite_float("tag_time_tolerance_s", tag_time_tolerance_s) if use_tag_time else None
    return _message(parts, finite_float("t_rx_s", t_rx_s), source, tol)[0]


@dataclass
class DecoderStats:
    """Counters of an :class:`AisStreamDecoder` (monotonic; read them, diff them, never reset in place).

    Every line is either framed (``sentences``) or ``rejected`` with one failure of its kind:
    ``lines == sentences + rejected``. ``failures`` has one entry per :class:`FailureKind` (``not_ais`` counts
    ignored sentences; assembly and payload failures of framed sentences count there too). ``tag_faults``
    has one per :class:`TagFault`: tag blocks ignored, their sentences used. ``by_type`` counts complete
    messages by AIS type. ``recent`` keeps the last failures and tag faults as ``(kind, reason)``.
    """

    lines: int = 0
    sentences: int = 0
    rejected: int = 0
    messages: int = 0
    own_messages: int = 0
    failures: dict[str, int] = field(default_factory=lambda: {k.value: 0 for k in FailureKind})
    tag_faults: dict[str, int] = field(default_factory=lambda: {k.value: 0 for k in TagFault})
    by_type: dict[int, int] = field(default_factory=dict)
    recent: deque[tuple[str, str]] = field(default_factory=lambda: deque(maxlen=32))

    @property
    def failed(self) -> int:
        """Total failures (every kind except ``not_ais``)."""
        return sum(v for k, v in self.failures.items() if k != FailureKind.NOT_AIS)

    def as_dict(self) -> dict[str, Any]:
        """Plain counters for a status message or a log line."""
        return {
            "lines": self.lines,
            "sentences": self.sentences,
            "messages": self.messages,
            "own_messages": self.own_messages,
            "rejected": self.rejected,
            "failures": dict(self.failures),
            "tag_faults": dict(self.tag_faults),
            "by_type": dict(sorted(self.by_type.items())),
        }


class _Pending:
    __slots__ = ("deadline_s", "parts")

    def __init__(self, first: AisSentence, deadline_s: float) -> None:
        self.parts = [first]
        self.deadline_s = deadline_s


_Key = tuple[str, bytes, bool, str, int]


class AisStreamDecoder:
    """Turns a stream of NMEA lines into :class:`AisMessage` objects; never raises on bad input.

    Multi-part messages are assembled per (source, talker, VDM/VDO, channel, seq id) slot, so interleaved
    messages do not disturb each other. A part that does not continue its slot (a gap, a repeat, a part > 1
    with no part 1) is an *orphan*; the slot it interrupted can never complete and is *expired* at once. A
    slot whose parts stop coming expires ``fragment_timeout_s`` after its first part (checked as lines
    arrive and by :meth:`expire`): the parts of one AIS message go out in consecutive radio slots (26.7 ms
    apart), so a few seconds covers receiver buffering and network jitter while keeping lost halves from
    piling up; ``max_pending`` bounds the slots a hostile feed can open.

    Args:
        fragment_timeout_s: seconds after its first part at which an incomplete message expires (> 0).
        max_pending: most incomplete messages kept at once; the oldest expires beyond it (>= 1).
        use_tag_time: let a tag block's ``c:`` time (the receiver's clock) widen a message's reception
            interval back to it (:func:`tag_time_interval`).
        tag_time_tolerance_s: a ``c:`` farther than this from the reception time is ignored and counted
            (``tag_time_off``): 60 s by default (docs/ais.md §1 says why).
    """

    def __init__(
        self,
        *,
        fragment_timeout_s: float = 3.0,
        max_pending: int = 256,
        use_tag_time: bool = True,
        tag_time_tolerance_s: float = TAG_TIME_TOLERANCE_S,
    ) -> None:
        timeout = finite_float("fragment_timeout_s", fragment_timeout_s)
        if timeout <= 0:
            raise InvalidArgumentError("fragment_timeout_s", f"must be > 0, got {timeout!r}")
        if isinstance(max_pending, bool) or not isinstance(max_pending, int) or max_pending < 1:
            raise InvalidArgumentError("max_pending", f"must be an integer >= 1, got {max_pending!r}")
        self.fragment_timeout_s = timeout
        self.max_pending = max_pending
        self.use_tag_time = bool(use_tag_time)
        tol = finite_float("tag_time_tolerance_s", tag_time_tolerance_s)
        if tol < 0:
            raise InvalidArgumentError("tag_time_tolerance_s", f"must be >= 0, got {tol!r}")
        self.tag_time_tolerance_s = tol
        self.stats = DecoderStats()
        self._pending: dict[_Key, _Pending] = {}
        self._next_deadline_s = float("inf")

    @property
    def pending(self) -> int:
        """Number of incomplete multi-part messages waiting for their next part."""
        return len(self._pending)

    def count_failure(self, kind: FailureKind, reason: str) -> None:
        """Count a failure found downstream (e.g. a payload the contact table could not decode)."""
        self.stats.failures[kind] += 1
        self.stats.recent.append((kind.value, reason))

    _fail = count_failure

    def _tag_fault(self, kind: TagFault, reason: str) -> None:
        self.stats.tag_faults[kind] += 1
        self.stats.recent.append((kind.value, reason))

    def feed_line(self, line: bytes | str, t_s: float, source: str = "") -> AisMessage | None:
        """Consume one line received at ``t_s`` (seconds); return the message it completes, if any.

        Bad input is counted in :attr:`stats` (never raised). Raises InvalidArgumentError only for a
        non-finite ``t_s`` (a caller bug, not bad input).
        """
        if type(t_s) is not float or not -_INF < t_s < _INF:
            t_s = finite_float("t_s", t_s)
        stats = self.stats
        stats.lines += 1
        if self._pending and t_s >= self._next_deadline_s:
            self.expire(t_s)
        try:
            sentence = parse_sentence(line)
        except AisNmeaError as err:
            stats.rejected += 1
            self._fail(err.kind, err.reason)
            return None
        stats.sentences += 1
        if sentence.tag_fault is not None:
            self._tag_fault(*sentence.tag_fault)
        payload = sentence.payload
        msg_type = _SIXBIT[payload[0]]
        if (
            sentence.total == 1
            and msg_type in SUPPORTED_TYPES
            and 6 * len(payload) - sentence.fill_bits >= _MIN_MESSAGE_BITS
        ):
            # The common case (one sentence, a known type) without the generic assembly below.
            tag_time = sentence.tag_time_s
            t_msg, t_res = t_s, 0.0
            if tag_time is not None and self.use_tag_time:
                tol = self.tag_time_tolerance_s
                got = tag_time_interval(tag_time, t_s, tol)
                if got is None:
                    self._tag_fault(TagFault.TAG_TIME_OFF, _tag_off_reason(tag_time, t_s, tol))
                else:
                    t_msg, t_res = got
            msg = AisMessage(
                msg_type,
                sentence.own,
                payload,
                sentence.fill_bits,
                t_msg,
                t_res,
                t_s,
                sentence.channel,
                sentence.talker,
                source,
                1,
            )
        else:
            if sentence.total == 1:
                parts: list[AisSentence] = [sentence]
            else:
                done = self._add_fragment(sentence, t_s, source)
                if done is None:
                    return None
                parts = done
            try:
                msg, off = _message(parts, t_s, source, self.tag_time_tolerance_s if self.use_tag_time else None)
            except AisNmeaError as err:
                self._fail(err.kind, err.reason)
                return None
            if off is not None:
                self._tag_fault(TagFault.TAG_TIME_OFF, off)
        stats.messages += 1
        if msg.own:
            stats.own_messages += 1
        by_type = stats.by_type
        by_type[msg.msg_type] = by_type.get(msg.msg_type, 0) + 1
        return msg

    def feed_lines(
        self, lines: Sequence[bytes | str], t_s: float, source: str = ""
    ) -> list[AisMessage | FastPosition | None]:
        """:meth:`feed_line` for each line, all received at ``t_s``, with the commonest shape (a 47-byte
        ``!AIVDM`` one-sentence position report, :mod:`common.ais.batch`) framed and decoded for all lines in
        one vectorised pass. Returns per line, in order: the :class:`AisMessage` it completes, the raw
        fields of a fast position report (a plain ``tuple``, message type first, for
        :func:`common.ais.decode.fine_position`), or None. Counted in :attr:`stats` exactly as feed_line
        counts (the fast lines are one-sentence VDM messages of a supported type).
        """
        if type(t_s) is not float or not -_INF < t_s < _INF:
            t_s = finite_float("t_s", t_s)
        fast = fast_positions(lines)
        stats = self.stats
        by_type = stats.by_type
        feed = self.feed_line
        out: list[AisMessage | FastPosition | None] = []
        append = out.append
        for line, f in zip(lines, fast, strict=True):
            if f is None:
                append(feed(line, t_s, source))
                continue
            stats.lines += 1
            if self._pending and t_s >= self._next_deadline_s:
                self.expire(t_s)
            stats.sentences += 1
            stats.messages += 1
            by_type[f[0]] = by_type.get(f[0], 0) + 1
            append(f)
        return out

    def feed(self, data: bytes | str, t_s: float, source: str = "") -> list[AisMessage]:
        """Consume a chunk of one or more lines (e.g. one Zenoh sample) received at ``t_s``; return messages."""
        out: list[AisMessage] = []
        for line in data.splitlines():
            if line.strip():
                msg = self.feed_line(line, t_s, source)
                if msg is not None:
                    out.append(msg)
        return out

    def iter_lines(self, lines: Iterable[bytes | str], t_s: float, source: str = "") -> Iterator[AisMessage]:
        """Feed each line (all received at ``t_s``) and yield the messages as they complete."""
        for line in lines:
            msg = self.feed_line(line, t_s, source)
            if msg is not None:
                yield msg

    def _add_fragment(self, s: AisSentence, t_s: float, source: str) -> list[AisSentence] | None:
        key: _Key = (source, s.talker, s.own, s.channel, s.seq_id)
        pending = self._pending
        slot = pending.get(key)
        where = f"seq id {s.seq_id if s.seq_id >= 0 else '(none)'}, channel {s.channel or '(none)'}"
        if s.number == 1:
            if slot is not None:
                self._fail(
                    FailureKind.EXPIRED_FRAGMENT,
                    f"{len(slot.parts)} of {slot.parts[0].total} parts ({where}) superseded by a new part 1",
                )
            elif len(pending) >= self.max_pending:
                oldest = min(pending, key=lambda k: pending[k].deadline_s)
                del pending[oldest]
                self._fail(FailureKind.EXPIRED_FRAGMENT, f"more than {self.max_pending} incomplete messages pending")
            deadline = t_s + self.fragment_timeout_s
            pending[key] = _Pending(s, deadline)
            self._next_deadline_s = min(self._next_deadline_s, deadline)
            return None
        if slot is None:
            self._fail(FailureKind.ORPHAN_FRAGMENT, f"part {s.number} of {s.total} ({where}) without part 1")
            return None
        have = len(slot.parts)
        if s.total != slot.parts[0].total or s.number != have + 1:
            del pending[key]
            self._fail(
                FailureKind.EXPIRED_FRAGMENT,
                f"{have} of {slot.parts[0].total} parts ({where}) interrupted by part {s.number} of {s.total}",
            )
            self._fail(
                FailureKind.ORPHAN_FRAGMENT,
                f"part {s.number} of {s.total} ({where}) does not continue parts 1..{have}",
            )
            return None
        slot.parts.append(s)
        if s.number < s.total:
            return None
        del pending[key]
        return slot.parts

    def expire(self, t_s: float) -> int:
        """Expire incomplete messages whose deadline is before ``t_s``; return how many expired (counted)."""
        now = finite_float("t_s", t_s)
        expired = [k for k, slot in self._pending.items() if slot.deadline_s <= now]
        for key in expired:
            slot = self._pending.pop(key)
            self._fail(
                FailureKind.EXPIRED_FRAGMENT,
                f"{len(slot.parts)} of {slot.parts[0].total} parts (seq id {key[4]}, channel {key[3] or '(none)'}) "
                f"still incomplete {self.fragment_timeout_s:g} s after the first",
            )
        self._next_deadline_s = min((s.deadline_s for s in self._pending.values()), default=float("inf"))
        return len(expired)
