"""A small seeded mutation engine for black-box fuzzing: bytes, JSON messages, NMEA sentences, TOML files.

Every function takes a :class:`random.Random` and is otherwise pure: the same seed gives the same inputs, so a
campaign is reproducible from its seed and an input's index (docs/fuzzing.md says why no fuzz framework).

Mutators are *structure aware* where the format has a gate that random bytes almost never pass:

- JSON (:func:`mutate_json`): the message is taken apart, one or more fields are deleted, retyped, pushed to
  huge or non-finite values, nested deeply or blown up, then encoded again; sometimes the encoded bytes get a
  byte-level mutation too (non-UTF-8, truncation).
- NMEA (:func:`mutate_nmea`): a sentence's fields and six-bit payload are mutated and its checksum (and its tag
  block's) is recomputed, so that most mutants get past the checksum test into the decoder; tag blocks get
  garbage fields (non-ASCII ``s:``, hundreds of digits in ``c:``, missing ``:``...).
- TOML (:func:`mutate_toml`): values are replaced by other types, huge or non-finite numbers, lines are
  deleted, duplicated or truncated.
"""

from __future__ import annotations

import json
import random
import re
from functools import reduce
from operator import xor
from typing import Any, Final

__all__ = [
    "INTERESTING_NUMBERS",
    "mutate_bytes",
    "mutate_json",
    "mutate_nmea",
    "mutate_toml",
    "nmea_checksum",
    "random_bytes",
    "random_key_chunk",
    "with_checksum",
]

#: Numbers at and beyond the edges of every range in the wire schema, plus what breaks naive float code.
INTERESTING_NUMBERS: Final[tuple[float | int, ...]] = (
    0,
    -0.0,
    1,
    -1,
    0.5,
    59.999999,
    60,
    90.0000001,
    -90.0000001,
    180.0000001,
    359.9999999999,
    360,
    -360,
    1e-320,
    5e-324,
    1e11,
    1e11 + 1,
    1.7e9,
    2**31,
    2**31 - 1,
    2**53 + 1,
    2**63,
    2**64,
    -(2**63) - 1,
    999_999_999,
    1_000_000_000,
    1e308,
    -1e308,
    1.7976931348623157e308,
    -1.7976931348623157e308,
)
#: JSON number tokens Python's json does not produce: overflowing, non-finite, malformed.
_RAW_NUMBERS: Final = (
    b"NaN",
    b"Infinity",
    b"-Infinity",
    b"1e999",
    b"-1e999",
    b"1" + b"0" * 400,
    b"-0",
    b"0x10",
    b"01",
    b"1.",
    b".5",
    b"1e",
    b"+1",
    b"9" * 5000,
)
_STRINGS: Final = (
    "",
    "nan",
    "NaN",
    "inf",
    "-inf",
    "Infinity",
    "1e999",
    "12.5",
    "true",
    "null",
    "é",
    "\u0000",
    "\ud800",
    "a/b",
    "*",
    "**",
    "$*",
    "@v2",
    "../../etc/passwd",
    "x" * 65,
    "\u202e",
    "evade",
    "anchor",
    "follow",
    "hold",
    "done",
    "normal",
)
_SPECIAL_BYTES: Final = b'\x00\xff\x80\xc3\xe9\r\n\\*,!$:"{}[]'


def random_bytes(rng: random.Random, max_len: int = 300) -> bytes:
    """Random bytes, length 0..max_len (biased short)."""
    n = min(max_len, int(rng.expovariate(1.0 / 60.0)))
    return rng.randbytes(n)


def mutate_bytes(rng: random.Random, data: bytes, rounds: int = 0) -> bytes:
    """One to four byte-level mutations of ``data`` (flip, replace, insert, delete, duplicate, truncate, repeat)."""
    out = bytearray(data)
    for _ in range(rounds or rng.randint(1, 4)):
        op = rng.randrange(9)
        pos = rng.randrange(len(out) + 1)
        if op == 0 and out:  # bit flip
            i = min(pos, len(out) - 1)
            out[i] ^= 1 << rng.randrange(8)
        elif op == 1 and out:  # byte replaced by a special one
            out[min(pos, len(out) - 1)] = rng.choice(_SPECIAL_BYTES)
        elif op == 2:  # random bytes inserted
            out[pos:pos] = rng.randbytes(rng.randint(1, 8))
        elif op == 3 and out:  # a range deleted
            del out[pos : pos + rng.randint(1, 16)]
        elif op == 4 and out:  # a range duplicated
            end = min(len(out), pos + rng.randint(1, 32))
            out[pos:pos] = out[pos:end]
        elif op == 5:  # truncated
            del out[pos:]
        elif op == 6:  # non-UTF-8 or overlong UTF-8 sequence inserted
            out[pos:pos] = rng.choice((b"\xff", b"\xc0\x80", b"\xed\xa0\x80", b"\xf8\x88\x80\x80\x80", b"\x80"))
        elif op == 7 and out and rng.random() < 0.1:  # blown up (huge payloads)
            out = out * rng.randint(2, 400)
        else:  # special byte inserted
            out[pos:pos] = bytes([rng.choice(_SPECIAL_BYTES)])
    return bytes(out)


# ------------------------------------------------------------------------------------------------ JSON


def _random_value(rng: random.Random, depth: int = 0) -> Any:
    r = rng.randrange(9)
    if r == 0:
        return rng.choice(INTERESTING_NUMBERS)
    if r == 1:
        return rng.choice(_STRINGS)
    if r == 2:
        return None
    if r == 3:
        return rng.choice((True, False))
    if r == 4 and depth < 3:
        return [_random_value(rng, depth + 1) for _ in range(rng.randint(0, 4))]
    if r == 5 and depth < 3:
        return {rng.choice(_STRINGS): _random_value(rng, depth + 1) for _ in range(rng.randint(0, 3))}
    if r == 6:
        return rng.uniform(-1e6, 1e6)
    if r == 7:
        return rng.randint(-(2**70), 2**70)
    return "".join(chr(rng.randint(32, 0x2FFF)) for _ in range(rng.randint(0, 20)))


def _mutate_value(rng: random.Random, value: Any) -> Any:
    """A value of another type, an edge, or a perturbation of ``value``."""
    r = rng.randrange(7)
    if r == 0 and isinstance(value, int | float) and not isinstance(value, bool):
        return value * rng.choice((-1, 2, 10, 1e10, 1e300, 0.5, 1.0000001))
    if r == 1 and isinstance(value, int | float) and not isinstance(value, bool):
        return float(value) + rng.choice((1e-9, -1e-9, 1.0, -1.0, 360.0, -360.0))
    if r == 2 and isinstance(value, str):
        return rng.choice((value + rng.choice(_STRINGS), value[: rng.randint(0, len(value))], value * 100))
    if r == 3 and isinstance(value, list) and value:
        value = list(value)
        i = rng.randrange(len(value))
        value[i] = _mutate_value(rng, value[i])
        return value
    if r == 4 and isinstance(value, dict) and value:
        return _mutate_dict(rng, dict(value))
    if r == 5:
        return rng.choice((str(value), [value], {"value": value}))
    return _random_value(rng)


def _mutate_dict(rng: random.Random, obj: dict[str, Any]) -> dict[str, Any]:
    for _ in range(rng.randint(1, 3)):
        op = rng.randrange(6)
        keys = list(obj)
        if op == 0 and keys:  # a field deleted
            del obj[rng.choice(keys)]
        elif op in (1, 2) and keys:  # a field retyped or pushed to an edge
            k = rng.choice(keys)
            obj[k] = _mutate_value(rng, obj[k])
        elif op == 3 and keys:  # a field set to an interesting number
            obj[rng.choice(keys)] = rng.choice(INTERESTING_NUMBERS)
        elif op == 4:  # an unknown field (must be ignored)
            obj[rng.choice(("extra", "V", "boat_id ", "__class__", "v2"))] = _random_value(rng)
        elif keys:  # two fields swapped
            a, b = rng.choice(keys), rng.choice(keys)
            obj[a], obj[b] = obj[b], obj[a]
    return obj


def _nest(rng: random.Random) -> bytes:
    depth = rng.choice((50, 200, 1000, 20_000))
    if rng.random() < 0.5:
        return b"[" * depth + b"1" + b"]" * depth
    return b'{"a":' * depth + b"1" + b"}" * depth


def _raw_number_at_field(rng: random.Random, obj: dict[str, Any]) -> bytes:
    """The encoded object with one field's value replaced by a raw number token json would never write."""
    if not obj:
        return b"{}"
    key = rng.choice(list(obj))
    marker = "\u0001MARK\u0001"
    obj = {**obj, key: marker}
    text = json.dumps(obj, separators=(",", ":")).encode()
    return text.replace(json.dumps(marker).encode(), rng.choice(_RAW_NUMBERS))


def mutate_json(rng: random.Random, seed: dict[str, Any]) -> bytes:
    """A mutant of the JSON object ``seed`` (a valid message as a dict), as bytes."""
    r = rng.random()
    if r < 0.03:
        return _nest(rng)
    if r < 0.05:  # huge payload: a valid message with a huge unknown field, or one huge string
        big = "x" * rng.choice((70_000, 1_100_000))
        return json.dumps({**seed, "pad": big} if rng.random() < 0.5 else {**seed, "boat_id": big}).encode()
    if r < 0.08:  # not an object at all
        return json.dumps(rng.choice(([seed], "text", 1, None, [], True))).encode()
    if r < 0.18:
        return _raw_number_at_field(rng, dict(seed))
    obj = _mutate_dict(rng, json.loads(json.dumps(seed)))
    try:
        out = json.dumps(obj, separators=(",", ":"), allow_nan=True, ensure_ascii=rng.random() < 0.5).encode(
            "utf-8", "surrogatepass"
        )
    except (ValueError, OverflowError):  # pragma: no cover - json refuses some values
        out = b"{}"
    if rng.random() < 0.15:
        out = mutate_bytes(rng, out)
    return out


# ------------------------------------------------------------------------------------------------ NMEA

_ARMOR: Final = bytes(range(48, 88)) + bytes(range(96, 120))
_SENTENCE_RE: Final = re.compile(rb"^(?:\\([^\\]*)\\)?([!$])([^*]*)\*([0-9A-Fa-f]{2})(.*)$", re.DOTALL)


def nmea_checksum(body: bytes) -> int:
    """XOR of the bytes of ``body`` (between ``!``/``\\`` and ``*``)."""
    return int(reduce(xor, body, 0))


def with_checksum(body: bytes, start: bytes = b"!") -> bytes:
    """``start + body + '*hh'`` with the right checksum."""
    return start + body + b"*%02X" % nmea_checksum(body)


def tag_block(body: bytes) -> bytes:
    """``\\body*hh\\`` with the right checksum."""
    return b"\\" + body + b"*%02X\\" % nmea_checksum(body)


def _garbage_tag_field(rng: random.Random) -> bytes:
    r = rng.randrange(12)
    if r == 0:  # non-ASCII source
        return b"s:" + rng.choice((b"\xff", b"r\xe9cepteur", b"\xc3\xa9", b"\x80\x80", rng.randbytes(4)))
    if r == 1:  # hundreds of digits of time
        return b"c:" + b"9" * rng.choice((20, 310, 400, 1000, 4400, 5000))
    if r == 2:
        return b"c:" + rng.choice((b"", b"-1", b"1.5", b"1e9", b"\xd9\xa1\xd9\xa2", b"0x10", b" 1", b"1_000"))
    if r == 3:  # no ':'
        return rng.choice((b"c", b"s", b"", b"garbage"))
    if r == 4:
        return b"c:" + str(rng.choice((0, 1, 10**11, 10**11 + 1, 10**13, 2**63, 2**64, 10**18))).encode()
    if r == 5:
        return rng.choice((b"g:1-2-1234", b"n:123", b"d:dest", b"t:text", b"r:1", b"x:" + rng.randbytes(3)))
    if r == 6:
        return b"s:" + rng.choice((b"", b"a" * 300, b"rx:1", b"*", b"\\"))
    if r == 7:
        return b"c:" + str(rng.randint(1_600_000_000, 1_800_000_000)).encode()
    if r == 8:
        return b"c:" + str(rng.randint(1_600_000_000_000, 1_800_000_000_000)).encode()
    if r == 9:
        return b":" + rng.randbytes(rng.randint(0, 6))
    if r == 10:
        return b"s:" + rng.randbytes(rng.randint(1, 8))
    return b"c:" + str(rng.randint(0, 10**30)).encode()


def _mutate_tag(rng: random.Random, tag: bytes | None) -> bytes:
    """A tag block (with delimiters) mostly with a right checksum, holding garbage fields."""
    fields = [f for f in (tag or b"").split(b",") if f] if tag is not None else []
    for _ in range(rng.randint(1, 3)):
        if fields and rng.random() < 0.3:
            fields.pop(rng.randrange(len(fields)))
        else:
            fields.insert(rng.randint(0, len(fields)), _garbage_tag_field(rng))
    body = b",".join(fields)
    r = rng.random()
    if r < 0.85:
        return tag_block(body)
    if r < 0.92:
        return b"\\" + body + b"*%02X\\" % (nmea_checksum(body) ^ 1)  # wrong checksum
    return rng.choice((b"\\" + body + b"\\", b"\\" + body, b"\\" + body + b"*Z\\", b"\\" + body + b"*1234\\"))


def _mutate_payload(rng: random.Random, payload: bytes) -> bytes:
    out = bytearray(payload)
    op = rng.randrange(6)
    if op == 0 and out:  # six-bit character changed (stays armoured: a new field value)
        out[rng.randrange(len(out))] = rng.choice(_ARMOR)
    elif op == 1:  # truncated: fewer bits than the type needs
        del out[rng.randint(0, len(out)) :]
    elif op == 2:  # extended
        out += bytes(rng.choice(_ARMOR) for _ in range(rng.randint(1, 60)))
    elif op == 3 and out:  # the message type changed
        out[0] = rng.choice(_ARMOR)
    elif op == 4 and out:  # a character outside the alphabet
        out[rng.randrange(len(out))] = rng.choice(b"XYZ[]^_xyz{|}~ \x00\xff")
    else:  # random armoured payload
        out = bytearray(rng.choice(_ARMOR) for _ in range(rng.randint(0, 90)))
    return bytes(out)


def _mutate_fields(rng: random.Random, body: bytes) -> bytes:
    fields = body.split(b",")
    for _ in range(rng.randint(1, 3)):
        i = rng.randrange(len(fields))
        if (len(fields) == 7 and i == 5) or (rng.random() < 0.3 and len(fields) > 5):
            fields[5] = _mutate_payload(rng, fields[5])
            continue
        r = rng.randrange(6)
        if r == 0:
            fields[i] = rng.choice((b"", b"0", b"9", b"10", b"-1", b"A", b"\xff", b"1.0", b" "))
        elif r == 1:
            fields[i] = str(rng.randint(0, 12)).encode()
        elif r == 2:
            del fields[i]
            if not fields:
                fields = [b""]
        elif r == 3:
            fields.insert(i, rng.choice((b"", b"1", b"A")))
        elif r == 4:
            fields[0] = rng.choice((b"AIVDM", b"AIVDO", b"BSVDM", b"AIVDX", b"GPRMC", b"AI", b"aivdm", b"AIVDMM"))
        else:
            fields[i] = mutate_bytes(rng, fields[i], 1)
    return b",".join(fields)


def mutate_nmea(rng: random.Random, line: bytes) -> bytes:
    """A mutant of one NMEA line; most mutants carry right checksums (sentence and tag block)."""
    m = _SENTENCE_RE.match(line.strip())
    if m is None or rng.random() < 0.05:
        return mutate_bytes(rng, line)
    tag, start, body, _hh, rest = m.groups()
    r = rng.random()
    if r < 0.3:  # tag block garbage, sentence intact
        out = _mutate_tag(rng, tag) + with_checksum(body, start) + rest
    elif r < 0.85:  # fields mutated, checksum recomputed
        new_tag = (b"\\" + tag + b"\\") if tag is not None else b""
        if tag is not None and rng.random() < 0.3:
            new_tag = _mutate_tag(rng, tag)
        out = new_tag + with_checksum(_mutate_fields(rng, body), start) + rest
    elif r < 0.92:  # receiver extras after the checksum
        out = line.strip() + rng.choice((b",-95,1234", b",", b"x", b",\xff", b",,,,", b" ,1"))
    else:  # bytes mutated after the checksum was computed: mostly a bad checksum
        out = mutate_bytes(rng, line)
    return out


def random_key_chunk(rng: random.Random) -> str:
    """A key chunk that may or may not be a valid boat id (Zenoh may refuse some: callers catch that)."""
    r = rng.random()
    if r < 0.3:
        return rng.choice(("b1", "reach", "probe", "x", "A" * 64, "A" * 65, "-x", ".x", "é", "日本", "a.b", "_"))
    alphabet = "abcXYZ019_.-~!%&'()+;=é日\u202e@"
    return "".join(rng.choice(alphabet) for _ in range(rng.randint(1, 20)))


# ------------------------------------------------------------------------------------------------ TOML

_TOML_VALUES: Final = (
    "nan",
    "inf",
    "-inf",
    "+nan",
    "1e400",
    "-1e400",
    "0",
    "-0.0",
    "-1",
    "1e308",
    "99999999999999999999999",
    "9223372036854775808",
    '"text"',
    '""',
    "true",
    "[]",
    "{}",
    "[1, 2]",
    "{ lat_deg = 91.0, lon_deg = 0.0 }",
    "{ east_m = 1e7, north_m = 0.0 }",
    "1979-05-27T07:32:00Z",
    '"\\u00e9"',
    "0x10",
    "360.0",
    "-360.0",
    "1e-320",
)
_VALUE_LINE: Final = re.compile(r"^(\s*[A-Za-z_][A-Za-z0-9_]*\s*=\s*)(.+)$")


def mutate_toml(rng: random.Random, text: str) -> bytes:
    """A mutant of a TOML file: values retyped or pushed to edges, lines deleted, duplicated, garbled."""
    lines = text.splitlines()
    for _ in range(rng.randint(1, 3)):
        if not lines:
            break
        i = rng.randrange(len(lines))
        op = rng.randrange(8)
        m = _VALUE_LINE.match(lines[i])
        if op <= 2 and m:
            lines[i] = m.group(1) + rng.choice(_TOML_VALUES)
        elif op == 3 and m:  # a number inside an inline table
            lines[i] = re.sub(r"-?\d+\.\d+", lambda _: rng.choice(_TOML_VALUES[:12]), lines[i], count=1)
        elif op == 4:
            del lines[i]
        elif op == 5:
            lines.insert(i, lines[i])
        elif op == 6 and m:  # the key misspelled (unknown keys are refused)
            lines[i] = m.group(1).replace("=", "").rstrip() + "x = " + m.group(2)
        else:
            lines[i] = lines[i][: rng.randint(0, len(lines[i]))]
    out = "\n".join(lines).encode("utf-8")
    if rng.random() < 0.1:
        out = mutate_bytes(rng, out)
    return out
