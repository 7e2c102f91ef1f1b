"""Decoded AIS JSON (gpsd, AIS-catcher, aisstream) back to sentences: the real corpus round trip, dating, fuzz."""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import pyais
import pytest
from hypothesis import example, given
from hypothesis import strategies as st

from common.ais import json_reports as jr
from common.ais.contacts import ContactTable, TableParams
from common.ais.nmea import AisStreamDecoder, parse_sentence
from common.errors import DecodeError

DATA = Path(__file__).resolve().parents[1] / "data" / "ais"
CORPUS = sorted(p for p in DATA.iterdir() if p.suffix in {".log", ".aivdm", ".txt"})
USED = {1, 2, 3, 5, 9, 18, 19, 21, 24, 27}
# Fields compared after the round trip, by message type (pyais's names).
POSITION = ("mmsi", "repeat", "lat", "lon", "speed", "course", "accuracy")
COMPARED: dict[int, tuple[str, ...]] = {
    1: (*POSITION, "heading", "second", "status"),
    18: (*POSITION, "heading", "second"),
    19: (*POSITION, "heading", "second", "shipname", "ship_type", "to_bow", "to_stern", "to_port", "to_starboard"),
    27: (*POSITION, "gnss", "status"),
    5: ("mmsi", "callsign", "shipname", "ship_type", "to_bow", "to_stern", "to_port", "to_starboard", "draught"),
    9: (*POSITION, "second", "alt"),
    21: (
        "mmsi",
        "lat",
        "lon",
        "accuracy",
        "aid_type",
        "to_bow",
        "to_stern",
        "to_port",
        "to_starboard",
        "second",
        "off_position",
        "virtual_aid",
    ),
}
COMPARED[2] = COMPARED[3] = COMPARED[1]
RX_S = 1_767_225_600.0  # 2026-01-01T00:00:00Z


def _corpus_messages() -> list[tuple[list[bytes], Any]]:
    """(sentences, pyais message) of every complete message of a used type in the corpus that pyais decodes."""
    out = []
    decoder = AisStreamDecoder()
    for path in CORPUS:
        parts: list[bytes] = []
        for raw in path.read_bytes().splitlines():
            line = raw.strip()
            if not line.startswith((b"!", b"\\")):
                continue
            try:
                s = parse_sentence(line)
            except DecodeError:
                parts = []
                continue
            parts = [*parts, line] if s.number > 1 else [line]
            if s.number != s.total:
                continue
            msg = decoder.feed(b"\n".join(parts), 0.0)
            if not msg or msg[0].msg_type not in USED:
                continue
            bits = msg[0].n_bits
            if msg[0].msg_type == 27 and bits != 96:
                continue  # wrong-length type 27: not a message the round trip is about
            try:
                decoded = pyais.decode(*parts)
            except Exception:
                continue
            out.append((parts, decoded))
    return out


MESSAGES = _corpus_messages()


def _plain(value: Any) -> Any:
    return value.value if hasattr(value, "value") else value


def as_gpsd(msg: Any) -> dict[str, Any]:
    """What gpsd (scaled) reports for ``msg``: pyais's names, ``type`` for ``msg_type``, ``shiptype``."""
    d = {k: _plain(v) for k, v in msg.asdict().items()}
    d["type"] = d.pop("msg_type")
    if "ship_type" in d:
        d["shiptype"] = d.pop("ship_type")
    d.update({"class": "AIS", "device": "udp://127.0.0.1:1", "scaled": True})
    d.pop("turn", None)
    return d


def as_aisstream(msg: Any, time_utc: str = "2026-01-01 00:00:00.5 +0000 UTC") -> dict[str, Any]:
    """The aisstream.io message for ``msg`` (its model names, scaled values)."""
    d = {k: _plain(v) for k, v in msg.asdict().items()}
    t = d["msg_type"]
    kind = {1: "PositionReport", 2: "PositionReport", 3: "PositionReport", 5: "ShipStaticData",
            9: "StandardSearchAndRescueAircraftReport", 18: "StandardClassBPositionReport",
            19: "ExtendedClassBPositionReport", 21: "AidsToNavigationReport", 24: "StaticDataReport",
            27: "LongRangeAisBroadcastMessage"}[t]  # fmt: skip
    body: dict[str, Any] = {"MessageID": t, "RepeatIndicator": d["repeat"], "UserID": d["mmsi"], "Valid": True}
    names = {"lat": "Latitude", "lon": "Longitude", "speed": "Sog", "course": "Cog", "heading": "TrueHeading",
             "second": "Timestamp", "status": "NavigationalStatus", "accuracy": "PositionAccuracy", "raim": "Raim",
             "gnss": "PositionLatency", "callsign": "CallSign", "destination": "Destination", "imo": "ImoNumber",
             "alt": "Altitude", "off_position": "OffPosition", "virtual_aid": "VirtualAtoN", "epfd": "FixType",
             "draught": "MaximumStaticDraught"}  # fmt: skip
    for k, name in names.items():
        if k in d:
            body[name] = d[k]
    if t == 21:
        body["Name"], body["Type"] = d["name"], d["aid_type"]
    elif "shipname" in d and t != 24:
        body["Name"] = d["shipname"]
    if "ship_type" in d and t != 24:
        body["Type"] = d["ship_type"]
    if "to_bow" in d:
        dim = {"A": d["to_bow"], "B": d["to_stern"], "C": d["to_port"], "D": d["to_starboard"]}
        body["Dimension"] = dim
    if t == 24:
        if d["partno"] == 0:
            body["ReportA"] = {"Valid": True, "Name": d["shipname"]}
            body["ReportB"] = {"Valid": False}
        else:
            body["ReportA"] = {"Valid": False}
            body["ReportB"] = {"Valid": True, "ShipType": d["ship_type"], "CallSign": d["callsign"],
                               "Dimension": body.pop("Dimension", {})}  # fmt: skip
    return {"MessageType": kind, "MetaData": {"MMSI": d["mmsi"], "time_utc": time_utc}, "Message": {kind: body}}


def _same(original: Any, lines: tuple[bytes, ...]) -> None:
    bodies = [ln[ln.index(b"!") :] for ln in lines]
    again = pyais.decode(*bodies[-2:]) if len(bodies) > 1 and b",2,2," in bodies[-1] else pyais.decode(bodies[0])
    a, b = original.asdict(), again.asdict()
    t = a["msg_type"]
    fields: tuple[str, ...]
    if t == 24:
        fields = ("mmsi", "partno", "shipname") if a["partno"] == 0 else ("mmsi", "ship_type", "callsign", "to_bow")
    else:
        fields = COMPARED[t]
    for f in fields:
        assert _plain(b[f]) == _plain(a[f]), (f, a, b, lines)


def test_the_corpus_has_every_used_type() -> None:
    assert {m.msg_type for _, m in MESSAGES} == USED
    assert len(MESSAGES) > 500


@pytest.mark.parametrize("form", ["scaled", "unscaled"])
def test_gpsd_reports_of_the_corpus_give_back_the_transmitted_fields(form: str) -> None:
    done = 0
    for _, msg in MESSAGES:
        obj = as_gpsd(msg)
        if form == "unscaled":  # the raw integers, as gpsd sends them with "scaled":false
            obj["scaled"] = False
            coarse = obj["type"] == 27
            for k in ("lat", "lon"):
                if k in obj:
                    obj[k] = round(obj[k] * (600.0 if coarse else 600_000.0))
            if "speed" in obj:
                obj["speed"] = round(obj["speed"] * (1 if obj["type"] in {9, 27} else 10))
            if "course" in obj:
                obj["course"] = round(obj["course"] * (1 if coarse else 10))
            if "draught" in obj:
                obj["draught"] = round(obj["draught"] * 10)
        out = jr.gpsd_to_nmea(obj)
        assert out.problem is None, (out.problem, obj)
        _same(msg, out.lines)
        done += 1
    assert done == len(MESSAGES)


def test_gpsd_position_reports_date_and_place_contacts_as_the_sentences_do() -> None:
    direct = ContactTable(TableParams())
    via_json = ContactTable(TableParams())
    for parts, msg in MESSAGES:
        if msg.msg_type not in {1, 2, 3, 18, 19, 27} or b"VDO," in parts[0]:
            continue  # gpsd's JSON does not tell our own ship's reports (VDO) from others
        direct.ingest(b"\n".join(parts), RX_S)
        via_json.ingest(b"\n".join(jr.gpsd_to_nmea(as_gpsd(msg)).lines), RX_S)
    assert len(direct) > 300
    assert set(direct) == set(via_json)
    for mmsi, c in direct.items():
        d = via_json[mmsi]
        assert (c.fine is None) == (d.fine is None)
        assert (c.coarse is None) == (d.coarse is None)
        for f, g in ((c.fine, d.fine), (c.coarse, d.coarse)):
            if f is not None and g is not None:
                assert f.report._replace(repeat=0) == g.report._replace(repeat=0)
                assert (f.t_lo_s, f.t_hi_s) == (g.t_lo_s, g.t_hi_s)


def test_gpsd_joined_type_24_becomes_both_parts_and_other_classes_are_ignored() -> None:
    joined = {"class": "AIS", "type": 24, "repeat": 0, "mmsi": 271041815, "scaled": True, "shipname": "PROGUY",
              "shiptype": 60, "vendorid": "1D00014", "model": 12, "serial": 199796, "callsign": "TC6163",
              "to_bow": 0, "to_stern": 15, "to_port": 0, "to_starboard": 5}  # fmt: skip
    out = jr.gpsd_to_nmea(joined)
    a, b = (pyais.decode(ln).asdict() for ln in out.lines)
    assert (a["partno"], a["shipname"]) == (0, "PROGUY")
    assert (b["partno"], b["ship_type"], b["callsign"], b["to_stern"], b["to_starboard"]) == (1, 60, "TC6163", 15, 5)
    assert jr.gpsd_to_nmea({"class": "TPV", "lat": 1.0}).ignored
    assert jr.gpsd_to_nmea({"class": "AIS", "type": 8, "mmsi": 1}).ignored
    bad = jr.gpsd_to_nmea({"class": "AIS", "type": 1, "mmsi": 1, "scaled": False, "lat": 10**12})
    assert bad.problem is not None
    assert "'lat'" in bad.problem


def test_aisstream_messages_of_the_corpus_give_back_the_transmitted_fields_and_are_dated() -> None:
    for _, msg in MESSAGES:
        out = jr.aisstream_to_nmea(as_aisstream(msg), RX_S + 1.0)
        assert out.problem is None, (out.problem, msg)
        assert out.time_problem is None
        _same(msg, out.lines)
        # time_utc 00:00:00.5 -> c: in milliseconds, on every part
        assert all(ln.startswith(b"\\c:1767225600500*") for ln in out.lines), out.lines
        assert parse_sentence(out.lines[0]).tag_time_s == pytest.approx(RX_S + 0.5)


def test_an_implausible_feed_time_is_dropped_and_named() -> None:
    _, msg = next(m for m in MESSAGES if m[1].msg_type == 1)
    ahead = jr.aisstream_to_nmea(as_aisstream(msg, "2026-01-01 00:00:10 +0000 UTC"), RX_S)
    assert ahead.time_problem is not None
    assert "after its reception" in ahead.time_problem
    assert ahead.lines
    assert parse_sentence(ahead.lines[0]).tag_time_s is None
    old = jr.aisstream_to_nmea(as_aisstream(msg, "2025-12-31 23:58:00 +0000 UTC"), RX_S)
    assert old.time_problem is not None
    assert "before its reception" in old.time_problem
    # A stamp slightly after our reception (clocks 1 s apart) is clamped to the reception: still an upper bound.
    assert jr.checked_time(RX_S + 1.0, RX_S) == (RX_S, None)
    assert jr.checked_time(RX_S - 30.0, RX_S) == (RX_S - 30.0, None)
    assert jr.checked_time(None, RX_S) == (None, None)
    assert jr.checked_time(math.nan, RX_S)[0] is None


def test_aiscatcher_uses_its_sentences_and_dates_them_by_rxtime() -> None:
    # AIS-catcher's documented example (-o 5), received one second after its rxtime.
    text = (
        '{"class":"AIS","device":"AIS-catcher","rxtime":"20220729191610","scaled":true,"channel":"B",'
        '"nmea":["!AIVDM,1,1,,B,33L=LN051HQj3HhRJd7q1W=`0000,0*03"],"signalpower":-44.0,"ppm":0.000000,'
        '"type":3,"repeat":0,"mmsi":230907000,"status":0,"turn":18,"speed":8.800000,"accuracy":true,'
        '"lon":24.915239,"lat":60.148106,"course":231.000000,"heading":230,"second":52,"maneuver":0,'
        '"raim":false,"radio":0}'
    )
    rx = 1659122170.0 + 1.0
    out = jr.aiscatcher_to_nmea(json.loads(text), rx, source="catcher-1")
    assert out.problem is None
    assert out.time_problem is None
    (line,) = out.lines
    assert line.endswith(b"!AIVDM,1,1,,B,33L=LN051HQj3HhRJd7q1W=`0000,0*03")
    s = parse_sentence(line)
    assert (s.tag_time_s, s.tag_time_res_s, s.tag_source) == (1659122170.0, 1.0, "catcher-1")
    # Without the sentences: unusable (its single-precision decoded position is a quantum off here).
    no_nmea = {k: v for k, v in json.loads(text).items() if k != "nmea"}
    again = jr.aiscatcher_to_nmea(no_nmea, rx)
    assert again.problem is not None
    assert "'nmea'" in again.problem
    assert not again.lines
    assert jr.aiscatcher_to_nmea({**no_nmea, "type": 4}, rx).ignored
    late = jr.aiscatcher_to_nmea({**json.loads(text), "rxtime": "20220729191700"}, rx)
    assert late.time_problem is not None
    assert late.lines[0].startswith(b"!AIVDM")


def test_payload_ranges_name_the_field() -> None:
    with pytest.raises(jr.JsonAisError, match="'heading'"):
        jr.encode_payload({"type": 1, "mmsi": 1, "heading": 512})
    with pytest.raises(jr.JsonAisError, match="'mmsi'"):
        jr.encode_payload({"type": 1, "mmsi": -1})
    with pytest.raises(jr.JsonAisError, match="type 4"):
        jr.encode_payload({"type": 4, "mmsi": 1})
    payload, fill = jr.encode_payload({"type": 1, "mmsi": 1})
    assert (len(payload) * 6 - fill, fill) == (168, 0)
    decoded = pyais.decode(jr.sentences(payload, fill)[0]).asdict()
    assert (decoded["lat"], decoded["lon"], decoded["heading"], decoded["second"]) == (91.0, 181.0, 511, 60)


def test_long_payloads_are_split_into_parts_the_decoder_joins() -> None:
    _, msg = next(m for m in MESSAGES if m[1].msg_type == 5)
    out = jr.gpsd_to_nmea(as_gpsd(msg), seq_id=7)
    assert len(out.lines) == 2
    assert all(len(ln) <= 80 for ln in out.lines)
    assert b",2,1,7,," in out.lines[0]
    table = ContactTable()
    table.ingest(b"\n".join(out.lines), RX_S)
    assert table[msg.mmsi].name == msg.shipname


JSON = st.recursive(
    st.none() | st.booleans() | st.integers() | st.floats() | st.text(max_size=20),
    lambda inner: st.lists(inner, max_size=4) | st.dictionaries(st.text(max_size=12), inner, max_size=5),
    max_leaves=20,
)
GPSD_KEYS = ["class", "type", "mmsi", "scaled", "lat", "lon", "speed", "course", "heading", "second", "status",
             "shipname", "partno", "turn", "draught", "to_bow", "callsign", "gnss", "accuracy"]  # fmt: skip
VALUES = st.one_of(JSON, st.sampled_from(["AIS", 1, 5, 18, 24, 27, 21, 9, True, 1e300, -1, 2**40]))
GPSD_LIKE = st.dictionaries(st.sampled_from(GPSD_KEYS), VALUES, max_size=12)
STREAM_KINDS = [*jr._AISSTREAM_TYPES, "Other"]
STREAM_KEYS = ["MessageID", "UserID", "Latitude", "Longitude", "Sog", "Cog", "TrueHeading", "Timestamp", "Valid",
               "ReportA", "ReportB", "Dimension", "Name", "RateOfTurn", "NavigationalStatus"]  # fmt: skip


@st.composite
def aisstream_like(draw: st.DrawFn) -> object:
    kind = draw(st.sampled_from(STREAM_KINDS))
    body = draw(st.dictionaries(st.sampled_from(STREAM_KEYS), VALUES, max_size=10))
    meta = draw(st.one_of(JSON, st.just({"time_utc": "2026-01-01 00:00:00.25 +0000 UTC"})))
    return draw(st.sampled_from([{"MessageType": kind, "MetaData": meta, "Message": {kind: body}}, body, kind]))


def _check(out: jr.JsonLines) -> None:
    assert isinstance(out, jr.JsonLines)
    assert not (out.lines and out.problem)
    for line in out.lines:
        assert len(line) <= 200
        line.decode("ascii")


@given(obj=st.one_of(JSON, GPSD_LIKE, aisstream_like()), rx_s=st.floats(allow_nan=True, allow_infinity=True))
@example(obj={"class": "AIS", "type": 1, "mmsi": 1, "lat": math.inf, "scaled": True}, rx_s=0.0)
@example(obj={"class": "AIS", "type": 27, "mmsi": 1, "lat": 1e300, "scaled": True}, rx_s=0.0)
@example(obj={"class": "AIS", "type": 24, "mmsi": 1}, rx_s=0.0)
@example(obj={"nmea": ["!AIVDM,1,1,,A,\\", 3]}, rx_s=0.0)
@example(obj={"MessageType": "PositionReport", "MetaData": {"time_utc": "2026-13-45 99:00:00 UTC"}}, rx_s=0.0)
def test_arbitrary_json_never_raises(obj: object, rx_s: float) -> None:
    _check(jr.gpsd_to_nmea(obj))
    _check(jr.aiscatcher_to_nmea(obj, rx_s))
    _check(jr.aisstream_to_nmea(obj, rx_s))
    if isinstance(obj, dict):
        _check(jr.aiscatcher_to_nmea({**obj, "nmea": obj.get("nmea", ["!AIVDM,1,1,,A,1,0*00"])}, rx_s))


@given(st.text(max_size=30), st.floats(), st.sampled_from([1.0, 0.001]))
@example("", 1e11, 1.0)
def test_any_tag_block_built_here_parses(source: str, time_s: float, res: float) -> None:
    payload, fill = jr.encode_payload({"type": 1, "mmsi": 211000000})
    if not math.isfinite(time_s) or abs(time_s) > 1e12:
        time_s = RX_S
    (line,) = jr.sentences(payload, fill, source=source or None, time_s=abs(time_s), time_res_s=res)
    s = parse_sentence(line)
    if abs(time_s) >= 1e11:  # the year 5138 on: no c: is written (the decoder would read it as milliseconds)
        assert s.tag_time_s is None
        return
    assert s.tag_time_s is not None
    assert s.tag_time_s <= abs(time_s) < s.tag_time_s + s.tag_time_res_s


def test_exports() -> None:
    assert set(jr.__all__) <= set(dir(jr))
