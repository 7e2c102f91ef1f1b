"""The AIS time stamp (the UTC second of a position report, ITU-R M.1371-5) read straight from a sentence.

Pure, time passed in. The traffic service dates each chunk of received lines by the second of the position
reports it carries (docs/traffic.md): :func:`fix_second` peeks at the armoured payload without decoding it,
:func:`resolve_second` turns the second (modulo a minute) into the instant nearest to a clock's estimate.
The contact table dates its fixes from the decoded report instead (:mod:`common.ais.contacts`).
"""

from __future__ import annotations

import math

__all__ = ["fix_second", "resolve_second"]

# Bit offset of the 6-bit "time stamp" (UTC second) field: ITU-R M.1371-5, messages 1-3 (after type 6, repeat 2,
# MMSI 30, status 4, turn 8, SOG 10, accuracy 1, lon 28, lat 27, COG 12, heading 9), 18/19 (reserved 8 for
# status + turn), 9 (SAR aircraft: altitude 12, SOG 10, accuracy 1, lon 28, lat 27, COG 12) and 21 (aid to
# navigation: aid type 5, name 120, accuracy 1, lon 28, lat 27, dimensions 30, EPFD 4).
_SECOND_BIT = {"1": 137, "2": 137, "3": 137, "9": 128, "B": 133, "C": 133, "E": 253}


def fix_second(line: bytes) -> int | None:
    """The UTC second (0-59) of a one-sentence position report (types 1, 2, 3, 9, 18, 19, 21), else None.

    A cheap peek at the armoured payload (no checksum test, no decoding): the contact table does the real
    work; this only tells the service when the position was measured, modulo a minute. 60-63 ("not
    available", manual, dead reckoning, inoperative) and anything malformed give None.
    """
    start = line.find(b"!")
    if start < 0:
        return None
    fields = line[start:].split(b",")
    if len(fields) < 7 or fields[1] != b"1" or not fields[5]:
        return None
    payload = fields[5]
    bit = _SECOND_BIT.get(chr(payload[0]))
    if bit is None or len(payload) * 6 < bit + 6:
        return None
    value = 0
    for ch in payload[bit // 6 : bit // 6 + 2]:
        v = ch - 48
        if v > 40:
            v -= 8
        if not 0 <= v < 64:
            return None
        value = (value << 6) | v
    second = (value >> (12 - bit % 6 - 6)) & 0x3F
    return second if second < 60 else None


def resolve_second(second: int, t_s: float) -> float:
    """The instant ``S`` with ``S mod 60 == second`` nearest to ``t_s`` (exact when |t_s - truth| < 30 s)."""
    base = math.floor(t_s)
    s = base - ((base - second) % 60)  # the latest such second <= t_s
    return float(s + 60 if t_s - s > 30.0 else s)
