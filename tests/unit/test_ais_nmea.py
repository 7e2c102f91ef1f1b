"""NMEA framing of AIS: checksums, tag blocks, failures by kind, multi-part assembly (interleaved, lost, expired)."""

from __future__ import annotations

import math

import pytest
from hypothesis import example, given
from hypothesis import strategies as st

from common.ais.nmea import (
    TAG_TIME_TOLERANCE_S,
    AisNmeaError,
    AisSentence,
    AisStreamDecoder,
    BadChecksumError,
    BadFramingError,
    BadPayloadError,
    FailureKind,
    NotAisError,
    OrphanFragmentError,
    TagFault,
    assemble,
    nmea_checksum,
    parse_sentence,
    parse_sentence_slow,
    tag_time_interval,
)
from common.errors import InvalidArgumentError, NmeaError

ARMOR = "0123456789:;<=>?@ABCDEFGHIJKLMNOPQRSTUVW`abcdefghijklmnopqrstuvw"
# Real sentences (gpsd sample.aivdm): a type 1, and the channel-multiplexing test of two interleaved type 5.
TYPE1 = "!AIVDM,1,1,,A,15RTgt0PAso;90TKcjM8h6g208CQ,0*4A"
MUX = [
    "!AIVDM,2,1,6,B,542M92h00001@<7;?G0PD4i@R0<tqA8tj37>220o0h:2240Ht50000000000,0*3B",
    "!AIVDM,2,1,2,A,542M92h00001@<7;?G0PD4i@R0<tqA8tj37>220o0h:2240Ht500000000000000,0*3C",
    "!AIVDM,2,2,2,A,0000002,2*24",
    "!AIVDM,2,2,6,B,00000000000,2*21",
]
TYPE5 = [
    "!AIVDM,2,1,1,A,55?MbV02;H;s<HtKR20EHE:0@T4@Dn2222222216L961O5Gf0NSQEp6ClRp8,0*1C",
    "!AIVDM,2,2,1,A,88888888880,2*25",
]


def _xor(text: str | bytes) -> int:
    data = text.encode() if isinstance(text, str) else text
    out = 0
    for byte in data:  # the independent reference: one byte at a time
        out ^= byte
    return out


def _sentence(body: str, lead: str = "!") -> str:
    return f"{lead}{body}*{_xor(body):02X}"


def _tag(fields: str) -> str:
    return f"\\{fields}*{_xor(fields):02X}\\"


def _outcome(fn: object, line: bytes) -> tuple[str, object]:
    try:
        return "ok", fn(line)  # type: ignore[operator]
    except AisNmeaError as err:
        return "err", err.kind


@given(st.binary(max_size=120))
@example(b"")
@example(b"AIVDM,1,1,,A,15RTgt0PAso;90TKcjM8h6g208CQ,0")
def test_checksum_matches_a_byte_by_byte_xor(data: bytes) -> None:
    assert nmea_checksum(data) == _xor(data)


def test_parse_a_real_sentence() -> None:
    s = parse_sentence(TYPE1)
    assert s == AisSentence(b"AI", False, 1, 1, -1, "A", b"15RTgt0PAso;90TKcjM8h6g208CQ", 0)
    assert parse_sentence(TYPE1.encode() + b"\r\n") == s
    assert parse_sentence(TYPE1.replace("VDM", "VDO")[:-2] + f"{_xor(TYPE1[1:-3].replace('VDM', 'VDO')):02X}").own


def test_a_checksum_in_mixed_case_is_read_as_hex() -> None:
    # Receivers write the checksum in upper case; the hex digits of any case mean the same number.
    hh = f"{_xor(TYPE1[1:-3]):02X}"
    assert hh.lower() != hh  # a letter in it, so that the cases can be mixed
    for mixed in (hh.lower(), hh[0].lower() + hh[1], hh[0] + hh[1].lower()):
        assert parse_sentence(TYPE1[:-2] + mixed) == parse_sentence(TYPE1)
    with pytest.raises(BadChecksumError):
        parse_sentence(TYPE1[:-2] + ("aA" if hh.upper() != "AA" else "bB"))


@pytest.mark.parametrize(
    ("line", "error", "words"),
    [
        (TYPE1[:-2] + "4B", BadChecksumError, "checksum *4B"),
        (TYPE1.replace("15RT", "15RU"), BadChecksumError, "does not match"),
        (TYPE1[1:], BadFramingError, "does not start with '!'"),
        (TYPE1[:-3], BadFramingError, "no '*'"),
        (TYPE1[:-1], BadFramingError, "two hex digits"),
        (TYPE1 + "junk", BadFramingError, "after the checksum"),
        (_sentence("AIVDM,1,1,,A,15RTgt0PAso;90TKcjM8h6g208CQ"), BadFramingError, "7 comma-separated fields"),
        (_sentence("AIVDM,0,1,,A,15RTgt0PAso;90TKcjM8h6g208CQ,0"), BadFramingError, "fragment count"),
        (_sentence("AIVDM,1,2,,A,15RTgt0PAso;90TKcjM8h6g208CQ,0"), BadFramingError, "fragment number"),
        (_sentence("AIVDM,2,1,x,A,15RTgt0PAso;90TKcjM8h6g208CQ,0"), BadFramingError, "sequential message id"),
        (_sentence("AIVDM,1,1,,Z,15RTgt0PAso;90TKcjM8h6g208CQ,0"), BadFramingError, "radio channel"),
        (_sentence("AIVDM,1,1,,A,15RTgt0PAso;90TKcjM8h6g208CQ,6"), BadFramingError, "fill bits"),
        (_sentence("AIVDM,1,1,,B,,0"), BadPayloadError, "empty payload"),
        (_sentence("AIVDM,1,1,,B,15RT~t0P,0"), BadPayloadError, "six-bit alphabet"),
        (_sentence("AIVDM,1,1,,B," + "1" * 83 + ",0"), BadPayloadError, "longer than a sentence"),
        (_sentence("GPRMC,123519,A,4807.038,N", "$"), NotAisError, "'$' sentence"),
        (_sentence("AIALR,123519,1,V,V,AIS alarm"), NotAisError, "not a VDM/VDO"),
        ("", BadFramingError, "empty line"),
        ("\\c:1700000000*00\\", BadFramingError, "does not start with '!'"),
        ("\\c:1700000000*00", BadFramingError, "never closed"),
        (_tag("c:1700000000") + TYPE1[:-2] + "4B", BadChecksumError, "checksum *4B"),
        ("!AIVDM,1,1,,A,15RTgt0PAso;90TKcjM8h6g208CQ,0*4A\u00e9", BadFramingError, "non-ASCII"),
    ],
)
def test_each_failure_has_its_kind_and_a_reason_naming_it(line: str, error: type[AisNmeaError], words: str) -> None:
    with pytest.raises(error) as info:
        parse_sentence(line)
    assert words in str(info.value)
    assert isinstance(info.value, NmeaError)
    assert isinstance(info.value, ValueError)
    assert str(info.value).startswith(info.value.kind.value)


def test_receiver_extras_after_the_checksum_are_tolerated() -> None:
    # From gpsd sample.aivdm: a receiver appended its own fields (signal strength, time) after the checksum.
    line = "!AIVDM,1,1,,B,:6TMCD1GOS60,0*5B,s36310,d-081,T59.01777335"
    assert parse_sentence(line).payload == b":6TMCD1GOS60"


def _tag_bytes(fields: bytes) -> bytes:
    return b"\\" + fields + b"*%02X\\" % _xor(fields)


@pytest.mark.parametrize(
    ("line", "kind", "words"),
    [
        # Checksum-valid tag blocks that decoding naively raises on (UnicodeDecodeError, OverflowError, ValueError).
        (_tag_bytes(b"s:\xe9ric") + TYPE1.encode(), TagFault.BAD_TAG_FIELD, "not printable ASCII"),
        (_tag_bytes(b"c:" + b"9" * 400) + TYPE1.encode(), TagFault.BAD_TAG_FIELD, "not an integer UNIX time"),
        (_tag_bytes(b"c:" + b"9" * 5000) + TYPE1.encode(), TagFault.BAD_TAG_FIELD, "not an integer UNIX time"),
        (_tag_bytes(b"s:a\x00b,c:1") + TYPE1.encode(), TagFault.BAD_TAG_FIELD, "not printable ASCII"),
        (_tag_bytes(b"c:1,c:2") + TYPE1.encode(), TagFault.BAD_TAG_FIELD, "appears twice"),
        (_tag_bytes(b"c:-5") + TYPE1.encode(), TagFault.BAD_TAG_FIELD, "not an integer"),
        (_tag_bytes(b"\xff\xfe:1") + TYPE1.encode(), TagFault.BAD_TAG_FIELD, "key:value"),
        (_tag("c:17000x0000").encode() + TYPE1.encode(), TagFault.BAD_TAG_FIELD, "c: field"),
        (_tag("c1700000000").encode() + TYPE1.encode(), TagFault.BAD_TAG_FIELD, "key:value"),
        (_tag("").encode() + TYPE1.encode(), TagFault.BAD_TAG_FIELD, "key:value"),
        (b"\\c:1700000000*00\\" + TYPE1.encode(), TagFault.BAD_TAG_CHECKSUM, "tag block checksum *00"),
        (b"\\s:\xe9*00\\" + TYPE1.encode(), TagFault.BAD_TAG_CHECKSUM, "does not match"),
        (b"\\c:1700000000*" + TYPE1.encode(), TagFault.BAD_TAG_FRAMING, "never closed"),
        (b"\\c:1700000000\\" + TYPE1.encode(), TagFault.BAD_TAG_FRAMING, "no '*'"),
        (b"\\c:1700000000*4\\" + TYPE1.encode(), TagFault.BAD_TAG_FRAMING, "two hex digits"),
    ],
)
def test_a_faulty_tag_block_is_ignored_and_counted_and_its_sentence_used(
    line: bytes, kind: TagFault, words: str
) -> None:
    s = parse_sentence(line)
    assert s.payload == b"15RTgt0PAso;90TKcjM8h6g208CQ"
    assert (s.tag_time_s, s.tag_time_res_s, s.tag_source) == (None, 0.0, None)
    assert s.tag_fault is not None
    assert s.tag_fault[0] == kind
    assert words in s.tag_fault[1]
    dec = AisStreamDecoder()
    msg = dec.feed_line(line, 1_700_000_000.5)
    assert msg is not None
    assert (msg.mmsi, msg.t_s, msg.t_res_s) == (371798000, 1_700_000_000.5, 0.0)  # the reception time
    assert dec.stats.tag_faults == {k.value: int(k == kind) for k in TagFault}
    assert dec.stats.failed == 0
    assert dec.stats.recent[-1] == (kind.value, s.tag_fault[1])
    # The same on a two-part message (the tag block on its first part).
    dec = AisStreamDecoder()
    head = line[: line.index(b"!")]
    assert dec.feed_line(head + TYPE5[0].encode(), 5.0) is None
    assert dec.feed_line(TYPE5[1], 5.0) is not None
    assert dec.stats.tag_faults[kind] == 1


def test_tag_block_time_source_and_milliseconds() -> None:
    s = parse_sentence(_tag("s:rcv7,c:1700000123") + TYPE1)
    assert (s.tag_time_s, s.tag_time_res_s, s.tag_source) == (1700000123.0, 1.0, "rcv7")
    ms = parse_sentence(_tag("c:1700000123456") + TYPE1)
    assert ms.tag_time_s == pytest.approx(1700000123.456)
    assert ms.tag_time_res_s == 0.001


def _valid_lines() -> st.SearchStrategy[str]:
    return st.builds(
        lambda talker, vd, count, seq, chan, payload, fill, extra: (
            _sentence(f"{talker}VD{vd},{count[0]},{count[1]},{seq},{chan},{payload},{fill}") + extra
        ),
        st.sampled_from(["AI", "AB", "BS", "SA"]),
        st.sampled_from("MO"),
        st.integers(1, 9).flatmap(lambda n: st.tuples(st.just(n), st.integers(1, n))),
        st.sampled_from(["", "0", "7"]),
        st.sampled_from(["", "A", "B", "1", "2"]),
        st.text(ARMOR, min_size=1, max_size=82),
        st.integers(0, 5),
        st.sampled_from(["", ",s36310,d-081"]),
    )


@given(_valid_lines(), st.integers(0, 200), st.sampled_from([None, "", "x", "*", ",", "!", "~", "\\", "0", "W"]))
def test_fast_path_agrees_with_the_field_by_field_path(line: str, where: int, edit: str | None) -> None:
    raw = line.encode()
    if edit is not None:  # mutate one character (or delete it) to reach every rejection
        i = where % len(raw)
        raw = raw[:i] + edit.encode() + raw[i + 1 :]
    fast = _outcome(parse_sentence, raw)
    slow = _outcome(lambda r: parse_sentence_slow(r.strip(), None, 0.0, None), raw)
    assert fast == slow


def test_assemble_joins_parts_and_rejects_a_wrong_set() -> None:
    parts = [parse_sentence(x) for x in TYPE5]
    msg = assemble(parts, t_rx_s=5.0)
    assert (msg.msg_type, msg.mmsi, msg.parts, msg.n_bits, msg.t_s) == (5, 351759000, 2, 424, 5.0)
    with pytest.raises(OrphanFragmentError, match="do not form one message"):
        assemble(parts[::-1])
    with pytest.raises(OrphanFragmentError):
        assemble(parts[:1])


def test_interleaved_messages_on_two_channels_both_assemble() -> None:
    dec = AisStreamDecoder()
    msgs = [m for line in MUX if (m := dec.feed_line(line, 10.0)) is not None]
    assert [(m.msg_type, m.channel, m.parts) for m in msgs] == [(5, "A", 2), (5, "B", 2)]
    assert all(m.mmsi == 271010059 for m in msgs)  # both parts carry the same vessel (pyais agrees)
    assert dec.stats.failed == 0
    assert dec.pending == 0


def test_same_slot_from_two_sources_does_not_mix() -> None:
    dec = AisStreamDecoder()
    out = []
    for line, source in ((TYPE5[0], "north"), (TYPE5[0], "south"), (TYPE5[1], "south"), (TYPE5[1], "north")):
        msg = dec.feed_line(line, 1.0, source)
        if msg is not None:
            out.append(msg.source)
    assert out == ["south", "north"]


def test_lost_fragment_expires_after_the_timeout() -> None:
    dec = AisStreamDecoder(fragment_timeout_s=3.0)
    assert dec.feed_line(TYPE5[0], 100.0) is None
    assert dec.pending == 1
    assert dec.expire(102.9) == 0
    assert dec.feed_line(TYPE1, 103.5) is not None  # any later line also triggers the expiry
    assert dec.pending == 0
    assert dec.stats.failures[FailureKind.EXPIRED_FRAGMENT] == 1
    kind, reason = dec.stats.recent[-1]
    assert kind == "expired_fragment"
    assert "1 of 2 parts" in reason
    assert "3 s" in reason
    # The second half arriving afterwards is an orphan, not a message.
    assert dec.feed_line(TYPE5[1], 104.0) is None
    assert dec.stats.failures[FailureKind.ORPHAN_FRAGMENT] == 1


def test_superseded_gap_duplicate_and_orphan_are_counted() -> None:
    dec = AisStreamDecoder()
    three = [_sentence(f"AIVDM,3,{i},4,A,{'5' * 20},0") for i in (1, 2, 3)]
    dec.feed_line(three[0], 0.0)
    dec.feed_line(three[0], 0.1)  # a new part 1: the first message can never complete
    assert dec.stats.failures[FailureKind.EXPIRED_FRAGMENT] == 1
    dec.feed_line(three[2], 0.2)  # a gap: part 3 after part 1
    assert dec.stats.failures[FailureKind.EXPIRED_FRAGMENT] == 2
    assert dec.stats.failures[FailureKind.ORPHAN_FRAGMENT] == 1
    dec.feed_line(three[1], 0.3)  # part 2 without a part 1 pending
    assert dec.stats.failures[FailureKind.ORPHAN_FRAGMENT] == 2
    ok = [dec.feed_line(x, 0.4) for x in three]
    assert ok[2] is not None
    assert ok[2].parts == 3
    assert dec.pending == 0


def test_pending_messages_are_bounded() -> None:
    dec = AisStreamDecoder(max_pending=4)
    for seq in range(6):
        dec.feed_line(_sentence(f"AIVDM,2,1,{seq},A,{'5' * 20},0"), seq / 10)
    assert dec.pending == 4
    assert dec.stats.failures[FailureKind.EXPIRED_FRAGMENT] == 2


def _times(dec: AisStreamDecoder, line: str, t_rx: float) -> tuple[float, float]:
    msg = dec.feed_line(line, t_rx)
    assert msg is not None
    assert msg.t_rx_s == t_rx
    return msg.t_s, msg.t_res_s


def test_tag_time_widens_the_reception_interval_back_within_the_tolerance() -> None:
    line = _tag("c:1700000123") + TYPE1
    dec = AisStreamDecoder()
    assert dec.tag_time_tolerance_s == TAG_TIME_TOLERANCE_S == 60.0
    # A relay that delayed the sentence by 4 s: received in [c, t_rx].
    assert _times(dec, line, 1_700_000_127.0) == (1_700_000_123.0, 4.0)
    # The receiver's clock 3 s ahead of ours: our reception time stays (never dated after it).
    assert _times(dec, line, 1_700_000_120.0) == (1_700_000_120.0, 0.0)
    assert _times(dec, line, 1_700_000_183.0) == (1_700_000_123.0, 60.0)  # the edge of the tolerance
    assert dec.stats.tag_faults == {k.value: 0 for k in TagFault}
    # Off by more: simulation seconds against UNIX time, a clock at 1970, a replay. Ignored, counted.
    for t_rx in (5.0, 1_700_000_183.5, 1_700_000_062.9, 2.0e9):
        assert _times(dec, line, t_rx) == (t_rx, 0.0)
    assert dec.stats.tag_faults[TagFault.TAG_TIME_OFF] == 4
    assert dec.stats.failed == 0
    kind, reason = dec.stats.recent[-1]
    assert kind == "tag_time_off"
    assert "tolerance 60 s" in reason
    msg = AisStreamDecoder(use_tag_time=False).feed_line(line, 1_700_000_127.0)
    assert msg is not None
    assert (msg.t_s, msg.t_rx_s, msg.t_res_s) == (1_700_000_127.0, 1_700_000_127.0, 0.0)
    # On a multi-part message the tag block usually rides on the first part only.
    parts = [_tag("c:1700000200") + TYPE5[0], TYPE5[1]]
    dec = AisStreamDecoder(tag_time_tolerance_s=2.0)
    assert dec.feed_line(parts[0], 1_700_000_201.0) is None
    assert _times(dec, parts[1], 1_700_000_201.5) == (1_700_000_200.0, 1.5)
    assert dec.feed_line(parts[0], 9.0) is None
    assert _times(dec, parts[1], 9.0) == (9.0, 0.0)
    assert dec.stats.tag_faults[TagFault.TAG_TIME_OFF] == 1
    # assemble() applies the same rule.
    got = assemble([parse_sentence(p) for p in parts], t_rx_s=1_700_000_205.0)
    assert (got.t_s, got.t_res_s) == (1_700_000_200.0, 5.0)
    got = assemble([parse_sentence(p) for p in parts], t_rx_s=1_700_000_205.0, tag_time_tolerance_s=1.0)
    assert (got.t_s, got.t_res_s) == (1_700_000_205.0, 0.0)


@given(
    st.floats(0.0, 4.0e9, allow_subnormal=False),  # our reception time
    st.floats(-1.0e4, 1.0e4),  # the tag time minus it
    st.floats(0.0, 100.0),  # the tolerance
)
def test_tag_time_interval_never_ends_after_the_reception_time(t_rx: float, off: float, tol: float) -> None:
    got = tag_time_interval(t_rx + off, t_rx, tol)
    if got is None:
        assert abs((t_rx + off) - t_rx) > tol
        return
    lo, res = got
    assert res >= 0.0
    assert lo + res >= t_rx  # the upper end is always ours, rounded up
    assert lo + res == pytest.approx(t_rx, abs=1e-6)
    assert lo <= t_rx
    assert lo <= t_rx + off or lo == t_rx


def test_unsupported_and_too_short_messages() -> None:
    dec = AisStreamDecoder()
    assert dec.feed_line(_sentence("AIVDM,1,1,,A,05RTgt0PAso;90TKcjM8h6g208CQ,0"), 0.0) is None  # type 0
    assert dec.feed_line(_sentence("AIVDM,1,1,,A,w5RTgt0PAso;90TKcjM8h6g208CQ,0"), 0.0) is None  # type 63
    assert dec.feed_line(_sentence("AIVDM,1,1,,A,15RTgt,0"), 0.0) is None  # 36 bits: no complete MMSI
    assert dec.stats.failures[FailureKind.UNSUPPORTED_TYPE] == 2
    assert dec.stats.failures[FailureKind.BAD_PAYLOAD] == 1
    assert "message type 0" in dec.stats.recent[0][1]


def test_chunks_counts_and_own_messages() -> None:
    dec = AisStreamDecoder()
    vdo = _sentence("AIVDO,1,1,,A,15RTgt0PAso;90TKcjM8h6g208CQ,0")
    chunk = "\r\n".join([TYPE1, "", "garbage", vdo, *TYPE5]) + "\r\n"
    msgs = dec.feed(chunk, 1.0)
    assert [m.msg_type for m in msgs] == [1, 1, 5]
    assert [m.own for m in msgs] == [False, True, False]
    d = dec.stats.as_dict()
    assert (d["lines"], d["sentences"], d["messages"], d["own_messages"]) == (5, 4, 3, 1)
    assert d["failures"]["bad_framing"] == 1
    assert d["by_type"] == {1: 2, 5: 1}


@given(st.lists(st.binary(max_size=90) | _valid_lines().map(str.encode), max_size=40), st.floats(-1e9, 1e9))
def test_the_stream_never_raises_on_bad_input(lines: list[bytes], t_s: float) -> None:
    dec = AisStreamDecoder()
    n_msgs = sum(dec.feed_line(line, t_s) is not None for line in lines)
    stats = dec.stats
    assert stats.lines == len(lines) == stats.sentences + stats.rejected
    assert stats.messages == n_msgs <= stats.sentences <= stats.lines
    assert all(v >= 0 for v in stats.failures.values())


def test_bad_arguments_name_themselves() -> None:
    with pytest.raises(InvalidArgumentError, match="t_s"):
        AisStreamDecoder().feed_line(TYPE1, math.nan)
    with pytest.raises(InvalidArgumentError, match="fragment_timeout_s"):
        AisStreamDecoder(fragment_timeout_s=0.0)
    with pytest.raises(InvalidArgumentError, match="max_pending"):
        AisStreamDecoder(max_pending=0)
