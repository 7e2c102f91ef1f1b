"""Zenoh's key-expression rules in pure Python: validity and intersection (tested against ``zenoh.KeyExpr``).

For code that must match keys itself (the boat and replay services, and :class:`services.bus.fake.FakeBus`).
"""

from __future__ import annotations

import functools
from typing import Final

from common.errors import BusError

__all__ = ["check_key_expr", "intersects"]

_FORBIDDEN: Final = frozenset("#?")


def check_key_expr(key_expr: str, *, concrete: bool = False) -> str:
    """Return ``key_expr`` if Zenoh would accept it as a canonical key expression, else raise BusError.

    The rules (Zenoh's key-expression RFC): non-empty '/'-separated chunks, no ``#`` or ``?``; ``*`` only as
    a whole chunk ``*``/``**`` or as the in-chunk wildcard ``$*``; ``$`` only in ``$*``; canonical form
    (no ``**/**``, no ``**/*``, no ``$*$*``). With ``concrete`` no wildcard at all is allowed (a key to put on).
    """
    if not isinstance(key_expr, str) or not key_expr:
        raise BusError(f"invalid key expression {key_expr!r}: must be a non-empty string")
    if _FORBIDDEN & set(key_expr):
        raise BusError(f"invalid key expression {key_expr!r}: '#' and '?' are forbidden")
    chunks = key_expr.split("/")
    for i, chunk in enumerate(chunks):
        if not chunk:
            raise BusError(f"invalid key expression {key_expr!r}: empty chunk (leading, trailing or double '/')")
        if chunk in {"*", "**"}:
            if concrete:
                raise BusError(f"invalid key {key_expr!r}: wildcards are not allowed here")
            if i > 0 and chunks[i - 1] == "**":
                raise BusError(f"invalid key expression {key_expr!r}: not canonical (**/{chunk})")
            continue
        rest = chunk.replace("$*", "")
        if "*" in rest or "$" in rest:
            raise BusError(f"invalid key expression {key_expr!r}: '*' and '$' only as '*', '**' or '$*'")
        if "$*" in chunk:
            if concrete:
                raise BusError(f"invalid key {key_expr!r}: wildcards are not allowed here")
            if chunk == "$*" or "$*$*" in chunk:
                raise BusError(f"invalid key expression {key_expr!r}: not canonical ({chunk})")
    return key_expr


def _chunk_intersects(a: str, b: str) -> bool:
    """Whether two single chunks (no ``**``) can match a common chunk."""
    if a == b:
        return True
    if a.startswith("@") or b.startswith("@"):
        return False  # verbatim chunks match only themselves
    if a == "*" or b == "*":
        return True
    if "$*" not in a and "$*" not in b:
        return False
    return _globs_intersect(_tokens(a), _tokens(b))


def _tokens(chunk: str) -> tuple[str | None, ...]:
    # A chunk as a sequence of literal characters, None for each '$*' (any string, possibly empty).
    out: list[str | None] = []
    parts = chunk.split("$*")
    for i, part in enumerate(parts):
        if i:
            out.append(None)
        out.extend(part)
    return tuple(out)


def _globs_intersect(p: tuple[str | None, ...], q: tuple[str | None, ...]) -> bool:
    # Is there a string matched by both globs? Walk both at once; a star may absorb the other side's
    # characters (and stars) or match nothing.
    @functools.cache
    def walk(i: int, j: int) -> bool:
        if i == len(p) and j == len(q):
            return True
        if i < len(p) and p[i] is None and walk(i + 1, j):
            return True
        if j < len(q) and q[j] is None and walk(i, j + 1):
            return True
        if i < len(p) and j < len(q):
            if p[i] is None:
                return walk(i, j + 1)
            if q[j] is None:
                return walk(i + 1, j)
            return p[i] == q[j] and walk(i + 1, j + 1)
        return False

    return walk(0, 0)


def intersects(a: str, b: str) -> bool:
    """Whether key expressions ``a`` and ``b`` share at least one key (Zenoh's ``KeyExpr.intersects``).

    ``*`` matches exactly one chunk, ``**`` zero or more, ``$*`` any part of a chunk; chunks starting with
    ``@`` are verbatim: only an identical chunk matches them (never ``*`` or ``**``). Raises BusError for
    an invalid expression.
    """
    ca = tuple(check_key_expr(a).split("/"))
    cb = tuple(check_key_expr(b).split("/"))
    return _intersects(ca, cb)


@functools.lru_cache(maxsize=4096)
def _intersects(ca: tuple[str, ...], cb: tuple[str, ...]) -> bool:
    @functools.cache
    def walk(i: int, j: int) -> bool:
        if i == len(ca) and j == len(cb):
            return True
        if i < len(ca) and ca[i] == "**":
            if walk(i + 1, j):  # ** matches no chunk
                return True
            if j < len(cb) and not cb[j].startswith("@") and walk(i, j + 1):  # ** absorbs cb[j]
                return True
        if j < len(cb) and cb[j] == "**":
            if walk(i, j + 1):
                return True
            if i < len(ca) and not ca[i].startswith("@") and walk(i + 1, j):
                return True
        if i < len(ca) and j < len(cb) and ca[i] != "**" and cb[j] != "**":
            return _chunk_intersects(ca[i], cb[j]) and walk(i + 1, j + 1)
        return False

    return walk(0, 0)
