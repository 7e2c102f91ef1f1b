"""Property tests of the AIS parsers on hostile input: random bytes, and real sentences (tests/data/ais) mutated
byte by byte, with their checksums redone so that the mutations reach the payload decoder, and wrapped in
arbitrary tag blocks. Nothing but the project's documented errors (``AisNmeaError``) ever comes out of the
per-line API, nothing at all out of the stream decoder and the contact table, and the counters account for
every line."""

from __future__ import annotations

import pathlib

from hypothesis import example, given
from hypothesis import strategies as st

from common.ais.contacts import ContactTable
from common.ais.decode import aton_report, decode_fields, decode_report
from common.ais.nmea import (
    AisNmeaError,
    AisSentence,
    AisStreamDecoder,
    FailureKind,
    TagFault,
    nmea_checksum,
    parse_sentence,
)

DATA = pathlib.Path(__file__).resolve().parents[1] / "data" / "ais"
REAL = [
    ln
    for name in sorted(DATA.glob("*"))
    if name.suffix in {".log", ".aivdm", ".txt"}
    for ln in name.read_bytes().splitlines()
    if ln.strip() and not ln.startswith(b"#")
]
T_RX = 1_700_000_000.0


def _fix_checksum(line: bytes) -> bytes:
    """``line`` with the checksum of its sentence (after an optional tag block) redone, when it has one."""
    start = line.find(b"!")
    star = line.find(b"*", start + 1)
    if start < 0 or star < 0 or len(line) < star + 3:
        return line
    return line[: star + 1] + b"%02X" % nmea_checksum(line[start + 1 : star]) + line[star + 3 :]


def _tag_block(body: bytes, good_checksum: bool) -> bytes:
    checksum = nmea_checksum(body) if good_checksum else (nmea_checksum(body) ^ 0x5A)
    return b"\\" + body + b"*%02X\\" % checksum


_BYTE = st.integers(0, 255)
_MUTATION = st.one_of(
    st.tuples(st.just("set"), st.integers(0, 200), _BYTE),
    st.tuples(st.just("insert"), st.integers(0, 200), _BYTE),
    st.tuples(st.just("delete"), st.integers(0, 200), st.just(0)),
    st.tuples(st.just("cut"), st.integers(0, 200), st.just(0)),
)
_TAG_BODY = st.one_of(
    st.binary(max_size=40),
    st.builds(lambda d: b"c:" + d, st.binary(max_size=30)),
    st.builds(lambda n: b"c:%d" % n, st.integers(-(10**20), 10**20)),
    st.builds(lambda n: b"s:rx%d,c:%d" % (n, T_RX + n), st.integers(-100, 100)),
    st.builds(lambda k: b"c:" + b"9" * k, st.integers(0, 6000)),
)


# Built once: hypothesis labels a strategy by its contents, which for 3,000 lines is costly to redo per draw.
_REAL_LINE = st.sampled_from(REAL)
_MUTATIONS = st.lists(_MUTATION, max_size=4)
_RANDOM = st.binary(max_size=120)


@st.composite
def hostile_lines(draw: st.DrawFn) -> bytes:
    """A real line mutated (or random bytes), its checksum redone or not, maybe behind a tag block."""
    if draw(st.integers(0, 9)) == 0:
        return draw(_RANDOM)
    line = bytearray(draw(_REAL_LINE))
    for op, where, byte in draw(_MUTATIONS):
        i = where % (len(line) + 1)
        if op == "set" and i < len(line):
            line[i] = byte
        elif op == "insert":
            line.insert(i, byte)
        elif op == "delete" and i < len(line):
            del line[i]
        elif op == "cut":
            del line[i:]
    out = bytes(line)
    if draw(st.booleans()):
        out = _fix_checksum(out)
    if draw(st.integers(0, 3)) == 0:
        out = _tag_block(draw(_TAG_BODY), draw(st.booleans())) + out
    return out


def _parse(line: bytes) -> AisSentence | AisNmeaError:
    try:
        return parse_sentence(line)
    except AisNmeaError as err:
        return err


@given(hostile_lines())
@example(b"\\s:\xe9*00\\!AIVDM,1,1,,A,15RTgt0PAso;90TKcjM8h6g208CQ,0*4A")
@example(_tag_block(b"s:\xe9", True) + b"!AIVDM,1,1,,A,15RTgt0PAso;90TKcjM8h6g208CQ,0*4A")
@example(_tag_block(b"c:" + b"9" * 400, True) + b"!AIVDM,1,1,,A,15RTgt0PAso;90TKcjM8h6g208CQ,0*4A")
@example(_tag_block(b"c:" + b"9" * 5000, True) + b"!AIVDM,1,1,,A,15RTgt0PAso;90TKcjM8h6g208CQ,0*4A")
@example(b"\\" * 50)
@example(b"!" * 50)
def test_parse_sentence_raises_only_its_documented_errors(line: bytes) -> None:
    s = _parse(line)
    if isinstance(s, AisNmeaError):
        assert s.kind in set(FailureKind)
        assert str(s).startswith(s.kind.value)
        return
    assert s.payload
    assert s.tag_fault is None or (s.tag_fault[0] in set(TagFault) and s.tag_fault[1])
    if s.tag_fault is not None:
        assert (s.tag_time_s, s.tag_source) == (None, None)


@given(st.lists(hostile_lines(), max_size=20))
def test_every_line_is_counted_once_and_the_decoder_never_raises(lines: list[bytes]) -> None:
    dec = AisStreamDecoder()
    for line in lines:
        before = dec.stats.as_dict()
        msg = dec.feed_line(line, T_RX)
        after = dec.stats.as_dict()
        assert after["lines"] == before["lines"] + 1
        s = _parse(line)
        if isinstance(s, AisNmeaError):
            # Rejected before framing: exactly one failure, of the kind parse_sentence names.
            assert (after["rejected"], after["sentences"]) == (before["rejected"] + 1, before["sentences"])
            assert after["failures"][s.kind] == before["failures"][s.kind] + 1
            assert sum(after["failures"].values()) == sum(before["failures"].values()) + 1
            assert after["tag_faults"] == before["tag_faults"]
            assert msg is None
            continue
        assert (after["rejected"], after["sentences"]) == (before["rejected"], before["sentences"] + 1)
        faults = sum(after["tag_faults"].values()) - sum(before["tag_faults"].values())
        if s.tag_fault is not None:
            assert after["tag_faults"][s.tag_fault[0]] == before["tag_faults"][s.tag_fault[0]] + 1
            assert faults == 1
        else:
            assert faults <= 1  # a c: time off the tolerance, counted when the message completes
        if msg is not None:
            assert after["messages"] == before["messages"] + 1
            try:
                decode_report(msg)
                decode_fields(msg)
                if msg.msg_type == 21:
                    aton_report(msg)
            except AisNmeaError:
                pass  # a payload the decoders name as bad (documented); nothing else may come out
    stats = dec.stats
    assert stats.lines == len(lines) == stats.sentences + stats.rejected
    assert stats.messages <= stats.sentences


@given(st.lists(hostile_lines(), min_size=16, max_size=16), st.sampled_from([T_RX, 500.0]))
def test_the_contact_table_never_raises_and_counts_every_line(lines: list[bytes], t_s: float) -> None:
    table = ContactTable()
    table.ingest_lines(lines, t_s)  # the batch path (>= 16 lines) and the per-line path
    stats = table.decoder.stats
    assert stats.lines == len(lines) == stats.sentences + stats.rejected
    table.ingest(b"\r\n".join(lines), t_s + 1.0)
    for line in lines[:5]:
        table.ingest_line(line, t_s + 2.0)
    assert stats.lines == stats.sentences + stats.rejected
    for c in table.values():
        fix = c.latest
        if fix is not None:
            assert fix.t_lo_s <= fix.t_hi_s <= t_s + 2.0  # never dated after its reception
    table.prune(t_s + 10_000.0, 600.0)
    assert all(c.latest is None for c in table.values())
