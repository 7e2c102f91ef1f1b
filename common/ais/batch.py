"""Vectorised framing and decoding of the commonest AIS line, for a batch of lines at once.

Almost all of a busy feed (a simulator tick, a receiver's burst) is one shape of line: ``!AIVDM,1,1,,A,`` or
``,B,``, a 28-character payload (168 bits: a class A position report, types 1-3, or a class B one, type 18),
fill 0, ``*HH``: 47 bytes. For those, :func:`fast_positions` checks everything :func:`common.ais.nmea.
parse_sentence` would (the exact syntax, the checksum, the six-bit alphabet) and reads the same raw fields as
:func:`common.ais.decode.position_report`, with numpy over all of them, instead of one regular expression,
one checksum loop and one integer decode per line in Python: framing and decoding are most of the ingest's
cost per sentence (docs/benchmarks.md, "From the notes: code comments").

Every other line (tag blocks, AIVDO, multipart, other types, other lengths, anything malformed) is left to
the per-line path, which names what is wrong. The result is per line, in order, so that the caller keeps the
order of updates. ``tests/unit/test_ais_batch.py`` checks the fields equal to the per-line decoder's on
every line of the recorded corpus and on mutated lines.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from numpy.typing import NDArray

__all__ = ["LINE_BYTES", "FastPosition", "fast_positions"]

LINE_BYTES = 47
_PREFIX = b"!AIVDM,1,1,,"
_PAYLOAD = slice(14, 42)
#: (type, mmsi, repeat, status or None, speed, accuracy, lon, lat, course, heading, second): the raw integer
#: fields of :func:`common.ais.decode.fine_position`, in payload order.
FastPosition = tuple[int, int, int, int | None, int, int, int, int, int, int, int]

_HEX = np.full(256, -1, dtype=np.int16)
for _i, _c in enumerate(b"0123456789ABCDEF"):
    _HEX[_c] = _i
for _i, _c in enumerate(b"abcdef"):
    _HEX[_c] = 10 + _i
# Six-bit armouring (ITU-R M.1371 / IEC 61162-1): '0'..'W' -> 0..39, '`'..'w' -> 40..63; else invalid.
_SIX = np.full(256, -1, dtype=np.int16)
for _c in range(48, 88):
    _SIX[_c] = _c - 48
for _c in range(96, 120):
    _SIX[_c] = _c - 56
_SHIFT10 = (6 * np.arange(9, -1, -1)).astype(np.uint64)
_SHIFT8 = (6 * np.arange(7, -1, -1)).astype(np.uint64)


def _signed(x: NDArray[np.int64], sign_bit: int) -> NDArray[np.int64]:
    out: NDArray[np.int64] = x - ((x & sign_bit) << 1)
    return out


def fast_positions(lines: Sequence[bytes | str]) -> list[FastPosition | None]:
    """Per line: the raw fields of a well-formed one-sentence ``AIVDM`` position report of 168 bits (types 1,
    2, 3, 18; channel A or B; fill 0), or None for any other line (to be decoded one by one).

    Lines are taken as given (no stripping: a line with surrounding blanks is simply not fast). ``str``
    lines are never fast.
    """
    out: list[FastPosition | None] = [None] * len(lines)
    idx = [i for i, ln in enumerate(lines) if type(ln) is bytes and len(ln) == LINE_BYTES and ln[:12] == _PREFIX]
    if not idx:
        return out
    joined = b"".join([lines[i] for i in idx])  # type: ignore[misc]  # bytes only, checked above
    a = np.frombuffer(joined, dtype=np.uint8).reshape(len(idx), LINE_BYTES)
    ch = a[:, 12]
    ok = ((ch == 65) | (ch == 66)) & (a[:, 13] == 44) & (a[:, 42] == 44) & (a[:, 43] == 48) & (a[:, 44] == 42)
    hex_digits = _HEX[a[:, 45:47]]
    ok &= (hex_digits >= 0).all(axis=1)
    # The checksum covers the bytes strictly between '!' and '*'.
    ok &= np.bitwise_xor.reduce(a[:, 1:44], axis=1).astype(np.int16) == hex_digits[:, 0] * 16 + hex_digits[:, 1]
    six = _SIX[a[:, _PAYLOAD]]
    ok &= (six >= 0).all(axis=1)
    msg_type = six[:, 0]
    ok &= (msg_type == 1) | (msg_type == 2) | (msg_type == 3) | (msg_type == 18)
    if not ok.any():
        return out
    v = six[ok].astype(np.uint64)
    # The 168-bit integer as three pieces, as in position_report: bits 0..59, 60..119, 120..167.
    hi = np.bitwise_or.reduce(v[:, 0:10] << _SHIFT10, axis=1).astype(np.int64)
    mid = np.bitwise_or.reduce(v[:, 10:20] << _SHIFT10, axis=1).astype(np.int64)
    lo = np.bitwise_or.reduce(v[:, 20:28] << _SHIFT8, axis=1).astype(np.int64)
    t = msg_type[ok].astype(np.int64)
    b = t == 18
    # ITU-R M.1371-5 Annex 8, the same offsets as common.ais.decode.position_report (class A | class B).
    mmsi = (hi >> 22) & 0x3FFFFFFF
    repeat = (hi >> 52) & 3
    status = (hi >> 18) & 0xF
    speed = np.where(b, (hi >> 4) & 0x3FF, hi & 0x3FF)
    accuracy = np.where(b, (hi >> 3) & 1, mid >> 59)
    lon = _signed(np.where(b, ((hi & 0x7) << 25) | (mid >> 35), (mid >> 31) & 0xFFFFFFF), 0x8000000)
    lat = _signed(np.where(b, (mid >> 8) & 0x7FFFFFF, (mid >> 4) & 0x7FFFFFF), 0x4000000)
    course = np.where(b, ((mid & 0xFF) << 4) | (lo >> 44), ((mid & 0xF) << 8) | (lo >> 40))
    heading = np.where(b, (lo >> 35) & 0x1FF, (lo >> 31) & 0x1FF)
    second = np.where(b, (lo >> 29) & 0x3F, (lo >> 25) & 0x3F)
    rows = zip(
        t.tolist(),
        mmsi.tolist(),
        repeat.tolist(),
        [None if x else s for x, s in zip(b.tolist(), status.tolist(), strict=True)],
        speed.tolist(),
        accuracy.tolist(),
        lon.tolist(),
        lat.tolist(),
        course.tolist(),
        heading.tolist(),
        second.tolist(),
        strict=True,
    )
    for i, row in zip(np.asarray(idx)[ok].tolist(), rows, strict=True):
        out[i] = row
    return out
