"""NMEA 0183 sentence framing: split a line into talker, formatter and fields, verify its checksum; encode one.

Layout (IEC 61162-1 / NMEA 0183 v4.11 §5.3)::

    $<talker 2><formatter 3>,<field>,<field>,...*hh<CR><LF>      e.g. $GPRMC,...*1F
    $P<maker 3><...>,<field>,...*hh                             proprietary, e.g. $PSFLC,...*hh

- ``hh`` is the XOR of every byte strictly between ``$`` and ``*`` as two hex digits (either case accepted on
  input, upper case on output). A sentence without one is refused: an instrument bus is noisy, and a line
  without a checksum cannot be told from a corrupted one. (The standard makes it optional for a few old
  sentences; every instrument in the recorded logs of tests/data/nmea/ sends it.)
- A sentence is at most 82 characters including ``$`` and CR LF; we accept up to :data:`MAX_LINE_CHARS`
  (real devices exceed the limit: the Skytraq PX1172RH log of tests/data/nmea/ has 103-character ``$PSTI``
  sentences) and refuse longer ones.
- An NMEA 4 tag block before the sentence (``\\s:mux1,c:1700000000*hh\\$GPRMC,...``, added by some
  multiplexers) is verified (its own checksum, over the bytes between ``\\`` and ``*``) and skipped: the
  bridge times readings by their reception, not by the tag's ``c:``.
- The talker (``GP``, ``II``, ``HC``, ``WI``, ``SD``, ...) is never used to choose a decoder: any talker may send
  any sentence, and the assembler merges them (docs/real-boat.md).

Pure: no I/O, no clocks. The checksum is the one of :mod:`common.ais.nmea` (same definition).
"""

from __future__ import annotations

import enum
from collections.abc import Sequence
from typing import NamedTuple

from common.ais.nmea import nmea_checksum
from common.errors import InvalidArgumentError, NmeaError

__all__ = [
    "MAX_LINE_CHARS",
    "Failure",
    "InstrumentError",
    "Sentence",
    "checksum",
    "encode_sentence",
    "split_sentence",
]

#: Longest line accepted (characters, without CR LF): the standard's 82 plus room for devices that exceed it.
MAX_LINE_CHARS = 160


class Failure(enum.StrEnum):
    """Why a line gave no reading. The first three are faults (counted as bad input); the last two are not."""

    BAD_CHECKSUM = "bad checksum"
    BAD_FRAMING = "bad framing"
    BAD_FIELD = "bad field"
    #: The instrument says its data is invalid (status V, fix quality 0) or sends empty fields: not a fault.
    VOID = "void"
    #: A well-formed sentence we do not use (GSV, DBT, AIS...): not a fault.
    IGNORED = "ignored"


class InstrumentError(NmeaError):
    """A line that gives no reading; ``failure`` says why and the text names the sentence and field."""

    def __init__(self, failure: Failure, reason: str) -> None:
        self.failure = failure
        self.reason = reason
        super().__init__(f"{failure.value}: {reason}")


class Sentence(NamedTuple):
    """A framed, checksum-verified sentence. ``formatter`` is e.g. ``"RMC"`` (``"SFLC"`` for ``$PSFLC``)."""

    talker: str  # two letters; "P" for a proprietary sentence
    formatter: str
    fields: tuple[str, ...]

    @property
    def address(self) -> str:
        """``talker + formatter``, e.g. ``GPRMC`` or ``PSFLC``."""
        return self.talker + self.formatter


def checksum(body: str) -> int:
    """XOR of the characters of ``body`` (the text between ``$`` and ``*``), 0..255. ``body`` must be ASCII."""
    return nmea_checksum(body.encode("ascii"))


def _show(text: str, limit: int = 48) -> str:
    return text if len(text) <= limit else text[:limit] + "..."


def _skip_tag_block(text: str) -> str:
    end = text.find("\\", 1)
    star = text.rfind("*", 1, end)
    if end < 0 or star < 0 or end - star != 3 or end > MAX_LINE_CHARS:
        raise InstrumentError(Failure.BAD_FRAMING, f"unterminated or malformed tag block in {_show(text)!r}")
    body, given = text[1:star], text[star + 1 : end]
    if not body.isascii() or any(c not in "0123456789abcdefABCDEF" for c in given):
        raise InstrumentError(Failure.BAD_CHECKSUM, f"malformed tag block checksum in {_show(text)!r}")
    if int(given, 16) != checksum(body):
        raise InstrumentError(Failure.BAD_CHECKSUM, f"tag block checksum {given.upper()} in {_show(text)!r}")
    return text[end + 1 :]


def split_sentence(line: bytes | str) -> Sentence:
    """Frame one line (CR LF optional) into a :class:`Sentence`.

    Raises:
        InstrumentError: ``BAD_FRAMING`` (not ASCII, no ``$``, too long, bad address), ``BAD_CHECKSUM``
        (missing, malformed or wrong checksum), ``IGNORED`` (an ``!`` encapsulated sentence, i.e. AIS).
    """
    if isinstance(line, bytes | bytearray | memoryview):
        try:
            text = bytes(line).decode("ascii")
        except UnicodeDecodeError:
            raise InstrumentError(Failure.BAD_FRAMING, "not ASCII") from None
    else:
        text = line
    text = text.strip("\r\n\x00 ")
    if text.startswith("\\"):
        text = _skip_tag_block(text)
    if len(text) > MAX_LINE_CHARS:
        raise InstrumentError(Failure.BAD_FRAMING, f"{len(text)} characters (at most {MAX_LINE_CHARS})")
    if text.startswith("!"):
        raise InstrumentError(Failure.IGNORED, f"encapsulated sentence {_show(text, 12)} (AIS)")
    if not text.startswith("$"):
        raise InstrumentError(Failure.BAD_FRAMING, f"does not start with '$': {_show(text)!r}")
    if not text.isascii() or not text.isprintable():
        raise InstrumentError(Failure.BAD_FRAMING, f"control or non-ASCII characters in {_show(text)!r}")
    star = text.rfind("*")
    if star < 0:
        raise InstrumentError(Failure.BAD_CHECKSUM, f"no checksum in {_show(text)!r}")
    body, given = text[1:star], text[star + 1 :]
    if len(given) != 2 or any(c not in "0123456789abcdefABCDEF" for c in given):
        raise InstrumentError(Failure.BAD_CHECKSUM, f"malformed checksum {given[:8]!r} in {_show(text)!r}")
    expected = checksum(body)
    if int(given, 16) != expected:
        raise InstrumentError(
            Failure.BAD_CHECKSUM, f"checksum {given.upper()} but the body gives {expected:02X}: {_show(text)!r}"
        )
    if "$" in body or "*" in body or "!" in body:
        raise InstrumentError(Failure.BAD_FRAMING, f"reserved character inside {_show(text)!r}")
    address, *fields = body.split(",")
    if not address or not all("A" <= c <= "Z" or "0" <= c <= "9" for c in address):
        raise InstrumentError(Failure.BAD_FRAMING, f"bad address {address[:12]!r}")
    if address.startswith("P") and len(address) >= 2:
        return Sentence("P", address[1:], tuple(fields))
    if len(address) != 5 or not address.isalpha():
        raise InstrumentError(Failure.BAD_FRAMING, f"bad address {address[:12]!r} (talker + 3 letters)")
    return Sentence(address[:2], address[2:], tuple(fields))


def encode_sentence(address: str, fields: Sequence[str]) -> str:
    """``$<address>,<fields...>*hh`` (no CR LF). ``address`` is e.g. ``GPAPB`` or ``PSFLC``.

    Raises:
        InvalidArgumentError: naming ``address`` or ``fields[i]``, for a character reserved by NMEA 0183
            (``$ * ! , \\r \\n``) or non-ASCII text.
    """
    for i, f in enumerate((address, *fields)):
        if not f.isascii() or any(c in f for c in "$*!,\r\n\\^~"):
            name = "address" if i == 0 else f"fields[{i - 1}]"
            raise InvalidArgumentError(name, f"NMEA field {f!r} holds a reserved or non-ASCII character")
    body = ",".join((address, *fields))
    return f"${body}*{checksum(body):02X}"
