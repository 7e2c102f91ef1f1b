"""Decoding real AIS recordings (tests/data/ais, gpsd and pyais corpora): counts against pyais, golden values
from gpsd's own comments, "not available" values as None, and our direct field reads against pyais's classes."""

from __future__ import annotations

import collections
import pathlib
import re
from typing import Any

import pyais
import pytest
from hypothesis import given
from hypothesis import strategies as st
from pyais.messages import MSG_CLASS

from common.ais.decode import (
    FLOATING_AID_TYPES,
    MPS_PER_KNOT,
    aton_report,
    decode_fields,
    decode_report,
    position_report,
    position_report_pyais,
    static_report,
)
from common.ais.nmea import AisMessage, AisNmeaError, AisStreamDecoder, BadPayloadError, FailureKind

DATA = pathlib.Path(__file__).resolve().parents[1] / "data" / "ais"
FILES = ["gpsd_ais-nmea-type6-fid55.log", "gpsd_sample.aivdm", "gpsd_ais-18-27.log", "pyais_nmea_data_sample.txt"]


def _lines(name: str) -> list[bytes]:
    return [ln for ln in (DATA / name).read_bytes().splitlines() if ln.strip() and not ln.startswith(b"#")]


def _ours(lines: list[bytes], t_end_s: float = 100.0) -> tuple[collections.Counter[int], AisStreamDecoder]:
    dec = AisStreamDecoder()
    counts: collections.Counter[int] = collections.Counter()
    for i, line in enumerate(lines):
        msg = dec.feed_line(line, i * 0.01)
        if msg is None:
            continue
        try:
            decode_fields(msg)
        except BadPayloadError:
            continue
        counts[msg.msg_type] += 1
    dec.expire(t_end_s)
    return counts, dec


def _pyais(lines: list[bytes]) -> collections.Counter[int]:
    counts: collections.Counter[int] = collections.Counter()
    for msg in pyais.IterMessages(lines):
        try:
            counts[msg.decode().msg_type] += 1
        except Exception:
            continue
    return counts


def _messages(name: str) -> list[AisMessage]:
    return list(AisStreamDecoder().iter_lines(_lines(name), 1.0e9))


def test_file_with_every_kind_of_traffic_decodes_completely() -> None:
    ours, dec = _ours(_lines("gpsd_ais-nmea-type6-fid55.log"))
    assert ours == _pyais(_lines("gpsd_ais-nmea-type6-fid55.log"))
    assert sum(ours.values()) == 1326  # README: 1480 lines assemble into 1326 messages
    assert set(ours) == {1, 2, 3, 4, 5, 6, 7, 8, 17, 18, 19, 20, 21, 23, 24, 27}
    assert dec.stats.failed == 0
    assert dec.stats.own_messages == 4  # !AIVDO/!BSVDO: two single-sentence, two two-part messages


def test_gpsd_sample_matches_pyais_except_what_we_reject_on_purpose() -> None:
    lines = _lines("gpsd_sample.aivdm")
    junk = [ln for ln in lines if ln.endswith(b"\\x0d\\x0a")]
    assert len(junk) == 2  # a type 21 pair with the text "\x0d\x0a" written after the checksum
    ours, dec = _ours(lines)
    theirs = _pyais(lines)
    assert ours - theirs == collections.Counter()
    assert theirs - ours == collections.Counter({21: 1})  # pyais ignores characters after the checksum
    assert ours == _pyais([ln for ln in lines if ln not in junk])
    assert set(ours) == set(range(1, 28))  # every message type 1..27
    # Three bad framings (the junk pair, and a fragment without its '!'), nothing else.
    assert {k: v for k, v in dec.stats.failures.items() if v} == {"bad_framing": 3}


def test_nonstandard_part_numbers_are_bad_payloads() -> None:
    lines = _lines("gpsd_ais-18-27.log")
    ours, _ = _ours(lines)
    assert ours == _pyais(lines) == collections.Counter({18: 69, 24: 69, 27: 69})
    bad = [m for m in _messages("gpsd_ais-18-27.log") if m.msg_type == 24 and m.bits.get(38, 2) > 1]
    assert len(bad) == 69
    with pytest.raises(BadPayloadError, match=r"part number [23] is neither 0"):
        static_report(bad[0])


def test_empty_payloads_and_unfinished_type_5_are_counted() -> None:
    lines = _lines("pyais_nmea_data_sample.txt")
    ours, dec = _ours(lines, t_end_s=1e6)
    assert ours == _pyais(lines)
    f = dec.stats.failures
    assert f[FailureKind.BAD_PAYLOAD] == 100  # README: 100 lines with an empty payload
    assert f[FailureKind.EXPIRED_FRAGMENT] == 20  # and 20 first halves of type 5 that never complete
    assert dec.pending == 0
    assert dec.stats.failed == 120


# --- golden values from the comments of gpsd's sample.aivdm ----------------------------------------------

_KEYS = {
    "userid": "mmsi",
    "mmsi": "mmsi",
    "messageid": "type",
    "messagetype": "type",
    "sog": "sog",
    "speedoverground": "sog_tenths",
    "longitude": "lon",
    "latitude": "lat",
    "cog": "cog",
    "courseoverground": "cog_tenths",
    "trueheading": "heading",
    "name": "name",
    "dima": "a",
    "dimb": "b",
    "dimc": "c",
    "dimd": "d",
}


def _golden() -> list[tuple[list[bytes], dict[str, str]]]:
    """(sentences, expected fields) for every sentence of sample.aivdm followed by a field dump."""
    out: list[tuple[list[bytes], dict[str, str]]] = []
    group: list[bytes] = []
    fields: dict[str, str] = {}
    for raw in (DATA / "gpsd_sample.aivdm").read_bytes().splitlines():
        line = raw.decode("ascii", "replace")
        if line.startswith("!"):
            if fields:
                out.append((group, fields))
                group, fields = [], {}
            group.append(raw)
            continue
        m = re.match(r"#\s+([A-Za-z][A-Za-z0-9 ]*?):\s+(.*?)\s*$", line)
        if m and group:
            key = _KEYS.get(m[1].replace(" ", "").lower())
            if key:
                fields[key] = m[2]
        elif not line.startswith("#") or "Type" in line:
            if fields:
                out.append((group, fields))
            group, fields = [], {}
    return out


GOLDEN_POSITIONS = [(g, f) for g, f in _golden() if f.get("type") in {"1", "2", "3", "18", "19"}]


def test_golden_set_is_large_enough() -> None:
    assert len(GOLDEN_POSITIONS) == 8
    assert {f["type"] for _, f in GOLDEN_POSITIONS} == {"1", "2", "3", "18", "19"}


@pytest.mark.parametrize(("sentences", "expected"), GOLDEN_POSITIONS, ids=lambda v: str(v)[:40])
def test_position_reports_match_gpsd_comments(sentences: list[bytes], expected: dict[str, str]) -> None:
    dec = AisStreamDecoder()
    msgs = [m for s in sentences if (m := dec.feed_line(s, 0.0)) is not None]
    assert len(msgs) == 1
    r = position_report(msgs[0])
    assert r.msg_type == int(expected["type"])
    assert r.mmsi == int(expected["mmsi"])
    assert r.lat_deg == pytest.approx(float(expected["lat"]), abs=1e-6)
    assert r.lon_deg == pytest.approx(float(expected["lon"]), abs=1e-6)
    sog_kn = float(expected["sog"]) if "sog" in expected else float(expected["sog_tenths"]) / 10
    assert r.sog_mps == pytest.approx(sog_kn * MPS_PER_KNOT, abs=1e-9)
    cog = float(expected["cog"]) if "cog" in expected else float(expected["cog_tenths"]) / 10
    assert r.cog_deg == pytest.approx(cog, abs=1e-9)
    if int(expected["heading"]) == 511:
        assert r.heading_deg is None
    else:
        assert r.heading_deg == float(expected["heading"])


def test_static_golden_values_type_5_and_19() -> None:
    by_type = {f["type"]: (g, f) for g, f in _golden() if f.get("type") in {"5", "19"}}
    for t, (sentences, expected) in by_type.items():
        dec = AisStreamDecoder()
        (msg,) = [m for s in sentences if (m := dec.feed_line(s, 0.0)) is not None]
        r = static_report(msg)
        assert r.mmsi == int(expected["mmsi"]), t
        assert r.name == expected["name"].strip()
        assert (r.to_bow_m, r.to_stern_m, r.to_port_m, r.to_starboard_m) == tuple(int(expected[k]) for k in "abcd")


# --- "not available" values ------------------------------------------------------------------------------


def _encode(**fields: Any) -> AisMessage:
    (line,) = pyais.encode_dict(fields, talker_id="AI", sentence_type="VDM")
    msg = AisStreamDecoder().feed_line(line, 50.0)
    assert msg is not None
    return msg


@pytest.mark.parametrize("msg_type", [1, 2, 3, 18])
def test_position_sentinels_become_none(msg_type: int) -> None:
    r = position_report(
        _encode(msg_type=msg_type, mmsi=227000001, lat=91, lon=181, speed=102.3, course=360, heading=511, second=60)
    )
    assert (r.lat_deg, r.lon_deg, r.sog_mps, r.cog_deg, r.heading_deg, r.second) == (None,) * 6
    assert not r.sog_at_least
    r = position_report(_encode(msg_type=msg_type, mmsi=1, lat=10, lon=20, speed=102.2, course=359.9, second=63))
    assert r.sog_at_least
    assert r.sog_mps is None  # "102.2 kn or more" is no speed to dead-reckon with
    assert r.cog_deg == pytest.approx(359.9)
    assert r.second is None  # 63 = positioning system inoperative
    assert position_report(_encode(msg_type=msg_type, mmsi=1, lat=0, lon=0)).lat_deg is None  # no fix


def test_type_27_sentinels_and_latency() -> None:
    r = position_report(_encode(msg_type=27, mmsi=5, lat=91, lon=181, speed=63, course=511, gnss=True))
    assert (r.lat_deg, r.lon_deg, r.sog_mps, r.cog_deg) == (None, None, None, None)
    assert r.latency_high
    r = position_report(_encode(msg_type=27, mmsi=5, lat=48.5, lon=-4.25, speed=12, course=270, gnss=False))
    assert (r.lat_deg, r.lon_deg, r.cog_deg) == (48.5, -4.25, 270.0)
    assert r.sog_mps == pytest.approx(12 * MPS_PER_KNOT)
    assert r.position_res_deg > 1 / 600
    assert r.cog_res_deg == 1.0
    assert not r.latency_high
    assert r.ais_class is None


def test_dimensions_zero_is_not_available() -> None:
    r = static_report(_encode(msg_type=24, partno=1, mmsi=227000002, ship_type=36, to_bow=0, to_stern=8, to_port=2))
    assert (r.to_bow_m, r.to_stern_m, r.to_port_m, r.to_starboard_m) == (None, 8, 2, None)
    assert (r.part, r.ship_type, r.ais_class) == ("B", 36, "B")
    aux = static_report(_encode(msg_type=24, partno=1, mmsi=982270001, ship_type=36, mothership_mmsi=227000002))
    assert aux.to_bow_m is None  # an auxiliary craft sends its mother ship's MMSI in place of dimensions
    a = static_report(_encode(msg_type=24, partno=0, mmsi=227000002, shipname="VAIMOS"))
    assert (a.part, a.name) == ("A", "VAIMOS")


def test_short_payloads_are_bad_payloads_not_wrong_numbers() -> None:
    full = _encode(msg_type=1, mmsi=1, lat=10, lon=20)
    short = full._replace(payload=full.payload[:20], fill_bits=0)  # 120 bits: the course is cut
    with pytest.raises(BadPayloadError, match="120 bits, a position report needs 143"):
        position_report(short)
    with pytest.raises(BadPayloadError, match="carries no static data"):
        static_report(full)
    with pytest.raises(BadPayloadError, match="not a position report"):
        position_report(_encode(msg_type=24, partno=0, mmsi=1, shipname="X"))
    assert decode_report(_encode(msg_type=4, mmsi=1)) is None


# --- our direct reads of the hot types against pyais's message classes ------------------------------------


def _corpus() -> list[AisMessage]:
    return [m for name in FILES for m in _messages(name)]


def test_fast_position_path_equals_the_pyais_path_on_the_whole_corpus() -> None:
    hot = [m for m in _corpus() if m.msg_type in {1, 2, 3, 18} and m.n_bits == 168]
    assert len(hot) > 1500
    for m in hot:
        assert position_report(m) == position_report_pyais(m, m.n_bits)


def test_type_27_and_static_reads_equal_pyais_fields_on_the_whole_corpus() -> None:
    n: collections.Counter[int] = collections.Counter()
    for m in _corpus():
        if m.msg_type not in {5, 19, 24, 27}:
            continue
        try:
            p: Any = MSG_CLASS[m.msg_type].from_vector(m.bits)
        except Exception:
            continue
        if m.msg_type == 27:
            r = position_report(m)
            assert r.mmsi == p.mmsi
            assert r.lat_deg is None or r.lat_deg == pytest.approx(p.lat, abs=1e-6)
            assert r.lon_deg is None or r.lon_deg == pytest.approx(p.lon, abs=1e-6)
            assert (r.sog_mps is None) == (p.speed == 63)
            assert r.sog_mps is None or r.sog_mps == pytest.approx(p.speed * MPS_PER_KNOT)
            assert r.cog_deg is None or r.cog_deg == p.course
            assert (r.latency_high, r.nav_status, r.accuracy_high) == (p.gnss, int(p.status), p.accuracy)
        else:
            s = static_report(m)
            assert s.mmsi == p.mmsi
            assert s.name == (getattr(p, "shipname", "") or None)
            if m.msg_type != 19:
                assert s.callsign == (getattr(p, "callsign", "") or None)
            # pyais folds reserved ship-type codes into one enum member; compare with the raw 8 bits.
            raw_type = m.bits.get({5: 232, 19: 263, 24: 40}[m.msg_type], 8) if s.part != "A" else 0
            assert s.ship_type == (raw_type or None)
            for k in ("to_bow", "to_stern", "to_port", "to_starboard"):
                assert getattr(s, k + "_m") == (getattr(p, k, 0) or None)
        n[m.msg_type] += 1
    assert n[5] >= 130
    assert n[24] >= 130
    assert n[27] >= 70
    assert n[19] >= 2


@given(
    st.integers(1, 999_999_999),
    st.floats(-90, 90),
    st.floats(-180, 180),
    st.integers(0, 1023),
    st.integers(0, 4095),
    st.integers(0, 511),
    st.integers(0, 63),
    st.sampled_from([1, 2, 3, 18]),
)
def test_fast_path_equals_pyais_on_encoded_reports(
    mmsi: int, lat: float, lon: float, speed: int, course: int, heading: int, second: int, msg_type: int
) -> None:
    msg = _encode(
        msg_type=msg_type,
        mmsi=mmsi,
        lat=lat,
        lon=lon,
        speed=speed / 10,
        course=course / 10,
        heading=heading,
        second=second,
    )
    try:
        expected = position_report_pyais(msg, msg.n_bits)
    except AisNmeaError:
        return
    assert position_report(msg) == expected


# --- type 27 lengths, SAR aircraft (9), aids to navigation (21) -----------------------------------------

_ARMOR = "0123456789:;<=>?@ABCDEFGHIJKLMNOPQRSTUVW`abcdefghijklmnopqrstuvw"


def _resized(msg: AisMessage, n_bits: int) -> AisMessage:
    """``msg`` with its payload cut (or padded with zero bits) to ``n_bits``."""
    have = msg.n_bits
    value = 0
    for ch in msg.payload.decode():
        value = (value << 6) | _ARMOR.index(ch)
    value >>= msg.fill_bits
    value = value >> (have - n_bits) if n_bits <= have else value << (n_bits - have)
    chars = -(-n_bits // 6)
    fill = 6 * chars - n_bits
    value <<= fill
    payload = "".join(_ARMOR[(value >> (6 * (chars - 1 - i))) & 0x3F] for i in range(chars)).encode()
    return msg._replace(payload=payload, fill_bits=fill)


@pytest.mark.parametrize("n_bits", [38, 60, 93, 94, 95, 97, 100, 120, 150, 167, 169, 200])
def test_type_27_of_any_other_length_than_96_or_168_is_a_bad_payload(n_bits: int) -> None:
    msg = _resized(_encode(msg_type=27, mmsi=5, lat=48.5, lon=-4.25, speed=12, course=270, gnss=False), n_bits)
    assert msg.n_bits == n_bits
    with pytest.raises(BadPayloadError, match=f"type 27 payload has {n_bits} bits, a type 27 has 96"):
        position_report(msg)


def test_type_27_of_96_and_168_bits_decode_the_same() -> None:
    msg = _encode(msg_type=27, mmsi=5, lat=48.5, lon=-4.25, speed=12, course=270, gnss=False)
    assert msg.n_bits == 96
    r96 = position_report(msg)
    r168 = position_report(_resized(msg, 168))  # a whole slot (gpsd's sample.aivdm has one)
    assert r96 == r168
    assert not r96.latency_high  # bit 94 read, not defaulted
    # At 95 bits the latency bit would be there but the message is still not a type 27.
    with pytest.raises(BadPayloadError):
        position_report(_resized(msg, 95))


def test_sar_aircraft_report_and_its_sentinels() -> None:
    r = position_report(
        _encode(msg_type=9, mmsi=111232511, alt=303, speed=42, lat=58.144, lon=-6.27884, course=154.5, second=15)
    )
    assert (r.msg_type, r.mmsi, r.second, r.ais_class, r.heading_deg) == (9, 111232511, 15, None, None)
    assert r.sog_mps == pytest.approx(42 * MPS_PER_KNOT)
    assert r.sog_res_mps == pytest.approx(MPS_PER_KNOT)  # whole knots
    assert r.lat_deg == pytest.approx(58.144, abs=1e-6)
    assert r.cog_deg == 154.5
    fast = position_report(_encode(msg_type=9, mmsi=111000001, speed=1022, lat=1, lon=2, course=360, second=60))
    assert fast.sog_at_least
    assert (fast.sog_mps, fast.cog_deg, fast.second) == (None, None, None)  # 1022 = "1022 kn or more"
    na = position_report(_encode(msg_type=9, mmsi=111000001, speed=1023, lat=91, lon=181))
    assert (na.sog_mps, na.sog_at_least, na.lat_deg, na.lon_deg) == (None, False, None, None)
    assert decode_report(_resized(_encode(msg_type=9, mmsi=1, lat=1, lon=2), 168)) is not None
    with pytest.raises(BadPayloadError, match="needs 134"):
        position_report(_resized(_encode(msg_type=9, mmsi=1, lat=1, lon=2), 133))


def _aton(**kw: Any) -> AisMessage:
    fields: dict[str, Any] = {
        "msg_type": 21,
        "mmsi": 992271001,
        "aid_type": 25,
        "name": "BUOY",
        "lat": 48.3,
        "lon": -4.6,
        "accuracy": True,
        "to_bow": 2,
        "to_stern": 3,
        "to_port": 1,
        "to_starboard": 4,
        "second": 12,
        "off_position": False,
        "virtual_aid": False,
    }
    fields.update(kw)
    return _encode(**fields)


def test_aid_to_navigation_report_flags_and_position() -> None:
    a = aton_report(_aton())
    assert (a.mmsi, a.aid_type, a.name, a.second, a.virtual) == (992271001, 25, "BUOY", 12, False)
    assert (a.to_bow_m, a.to_stern_m, a.to_port_m, a.to_starboard_m) == (2, 3, 1, 4)
    assert (a.floating, a.off_position, a.adrift) == (True, False, False)
    r = position_report(_aton())
    assert (r.msg_type, r.sog_mps, r.sog_res_mps, r.cog_deg, r.second) == (21, 0.0, 0.0, None, 12)
    assert r.lat_deg == pytest.approx(48.3, abs=1e-6)
    # Off position: adrift, speed unknown.
    adrift = _aton(off_position=True)
    assert aton_report(adrift).adrift
    assert position_report(adrift).sog_mps is None
    # The flag is valid only for a floating aid with a time stamp 0..59.
    assert aton_report(_aton(off_position=True, second=61)).off_position is None
    assert position_report(_aton(off_position=True, second=61)).sog_mps == 0.0
    fixed = aton_report(_aton(aid_type=13, off_position=True))
    assert (fixed.floating, fixed.off_position, fixed.adrift) == (False, None, False)
    assert not aton_report(_aton(off_position=True, virtual_aid=True)).adrift  # a virtual aid cannot drift
    assert aton_report(_aton(aid_type=0)).floating  # unspecified: may float
    with pytest.raises(BadPayloadError, match="needs 272"):
        aton_report(_resized(_aton(), 271))
    with pytest.raises(BadPayloadError, match="not an aid-to-navigation"):
        aton_report(_encode(msg_type=1, mmsi=1, lat=1, lon=2))


def test_sar_and_aton_reads_equal_pyais_fields_on_the_whole_corpus() -> None:
    n: collections.Counter[int] = collections.Counter()
    for m in _corpus():
        if m.msg_type not in {9, 21}:
            continue
        p: Any = MSG_CLASS[m.msg_type].from_vector(m.bits)
        r = position_report(m)
        assert r.mmsi == p.mmsi
        assert r.lat_deg is None or r.lat_deg == pytest.approx(p.lat, abs=1e-6)
        assert r.lon_deg is None or r.lon_deg == pytest.approx(p.lon, abs=1e-6)
        assert r.second == (p.second if p.second < 60 else None)
        assert r.accuracy_high == p.accuracy
        if m.msg_type == 9:
            assert (r.sog_mps is None) == (p.speed >= 1022)
            assert r.sog_mps is None or r.sog_mps == pytest.approx(p.speed * MPS_PER_KNOT)
            assert r.cog_deg is None or r.cog_deg == pytest.approx(p.course)
        else:
            a = aton_report(m)
            assert a.aid_type == int(p.aid_type)
            assert a.virtual == p.virtual_aid
            assert a.name is None or p.full_name.startswith(a.name)
            for k in ("to_bow", "to_stern", "to_port", "to_starboard"):
                assert getattr(a, k + "_m") == (getattr(p, k) or None)
            assert (a.off_position is not None) == (a.floating and p.second < 60)
            assert a.off_position is None or a.off_position == p.off_position
        n[m.msg_type] += 1
    assert n[9] >= 2
    assert n[21] >= 130


@given(
    st.integers(1, 999_999_999),
    st.floats(-90, 90),
    st.floats(-180, 180),
    st.integers(0, 1023),
    st.integers(0, 3600),
    st.integers(0, 63),
    st.integers(0, 31),
    st.booleans(),
    st.booleans(),
)
def test_sar_and_aton_reads_equal_pyais_on_encoded_reports(
    mmsi: int, lat: float, lon: float, speed: int, course: int, second: int, aid: int, off: bool, virtual: bool
) -> None:
    sar = _encode(msg_type=9, mmsi=mmsi, lat=lat, lon=lon, speed=speed, course=course / 10, second=second, alt=50)
    p: Any = MSG_CLASS[9].from_vector(sar.bits)
    r = position_report(sar)
    assert r.sog_mps == (None if p.speed >= 1022 else pytest.approx(p.speed * MPS_PER_KNOT))
    assert r.cog_deg == (None if p.course >= 360 else pytest.approx(p.course))
    assert r.second == (None if p.second >= 60 else p.second)
    assert r.lat_deg is None or r.lat_deg == pytest.approx(p.lat, abs=1e-6)
    msg = _aton(mmsi=mmsi, lat=lat, lon=lon, second=second, aid_type=aid, off_position=off, virtual_aid=virtual)
    q: Any = MSG_CLASS[21].from_vector(msg.bits)
    a = aton_report(msg)
    assert (a.mmsi, a.aid_type, a.virtual) == (q.mmsi, int(q.aid_type), q.virtual_aid)
    assert a.lon_deg is None or a.lon_deg == pytest.approx(q.lon, abs=1e-6)
    assert a.adrift == (aid in FLOATING_AID_TYPES and second < 60 and off and not virtual)
