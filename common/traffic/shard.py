"""Which traffic-service shard serves which boat (docs/traffic.md: ``--shard I/N``)."""

from __future__ import annotations

import zlib

from common.errors import InvalidArgumentError

__all__ = ["in_shard", "parse_shard", "shard_of"]


def shard_of(boat_id: str, count: int) -> int:
    """The shard (0..count-1) of a boat: ``(crc32(id) * count) >> 32``, CRC-32 of its UTF-8 id.

    CRC-32 and not Python's ``hash()``: the latter is salted per process (PYTHONHASHSEED), so two replicas
    would disagree on who serves which boat. The *high* bits of the CRC pick the shard (multiply-shift range
    reduction), not ``crc % count``: the low bits of CRC-32 are poorly mixed for short ASCII ids (measured:
    10 of our 10 scenario boat ids have an even CRC, so ``% 2`` put every boat on shard 0).
    """
    if count < 1:
        raise InvalidArgumentError("count", f"must be >= 1, got {count!r}")
    return (zlib.crc32(boat_id.encode("utf-8")) * count) >> 32


def in_shard(boat_id: str, shard: tuple[int, int]) -> bool:
    """Whether ``boat_id`` belongs to ``shard = (index, count)``."""
    return shard_of(boat_id, shard[1]) == shard[0]


def parse_shard(text: str) -> tuple[int, int]:
    """``"I/N"`` -> ``(I, N)`` with ``0 <= I < N``.

    Raises:
        InvalidArgumentError: naming ``shard`` for anything else.
    """
    index, sep, count = text.partition("/")
    # ASCII digits only: str.isdigit also takes other scripts' digits and superscripts, which int() may refuse.
    if not sep or not all(part.isascii() and part.isdigit() and len(part) <= 9 for part in (index, count)):
        raise InvalidArgumentError("shard", f"expected I/N with integers 0 <= I < N, got {text!r}")
    i, n = int(index), int(count)
    if not 0 <= i < n:
        raise InvalidArgumentError("shard", f"expected 0 <= I < N, got {text!r}")
    return i, n
