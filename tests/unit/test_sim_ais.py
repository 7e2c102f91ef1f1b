"""AIS sentences of the simulator: decoded back with pyais, fields compared, checksums recomputed by hand."""

from __future__ import annotations

import math
import re
from typing import Any

import pytest
from hypothesis import example, given
from hypothesis import strategies as st
from pyais import decode

from common.ais.encode import (
    KNOTS_PER_MPS,
    SHIP_TYPE_SAILING,
    AisSchedule,
    NmeaEncoder,
    VesselFix,
    VesselIdentity,
    ais_dimensions,
    join_lines,
    nmea_checksum,
)
from common.errors import InvalidArgumentError

SENTENCE = re.compile(r"^!AIVDM,(\d),(\d),(\d?),([AB]),([0-?@-W`-w]+),([0-5])\*([0-9A-F]{2})$")


def _bits(lines: list[str]) -> int:
    """Payload bits of a message (six per character of every part, minus the last part's fill bits)."""
    fields = [line.split(",") for line in lines]
    return sum(6 * len(f[5]) for f in fields) - int(fields[-1][6][0])


BOAT = VesselIdentity(
    mmsi=227900001,
    name="Vaimos",
    ais_class="B",
    length_m=3.65,
    beam_m=1.0,
    ship_type=SHIP_TYPE_SAILING,
    callsign="FV1234",
)
SHIP = VesselIdentity(mmsi=228100002, name="ARMORIQUE", ais_class="A", length_m=20.0, beam_m=5.7, callsign="FAB12")


def _check_framing(lines: list[str]) -> None:
    for line in lines:
        m = SENTENCE.match(line)
        assert m, line
        body = line[1 : line.index("*")]
        # Independent checksum: XOR of every byte between '!' and '*'.
        xor = 0
        for byte in body.encode("ascii"):
            xor ^= byte
        assert int(m.group(7), 16) == xor == nmea_checksum(body)


def test_checksum_of_a_known_sentence() -> None:
    # A real sentence from the shared gpsd corpus.
    line = "!AIVDM,1,1,,A,15RTgt0PAso;90TKcjM8h6g208CQ,0*4A"
    assert nmea_checksum(line[1:-3]) == 0x4A


def test_class_b_position_decodes_back() -> None:
    fix = VesselFix(lat_deg=48.2512345, lon_deg=-4.9512345, sog_mps=1.5, cog_deg=123.46, heading_deg=119.6)
    lines = NmeaEncoder().position(BOAT, fix, t_s=125.7)
    _check_framing(lines)
    assert len(lines) == 1
    msg: dict[str, Any] = decode(*lines).asdict()
    assert msg["msg_type"] == 18
    assert msg["mmsi"] == 227900001
    assert msg["lat"] == pytest.approx(48.2512345, abs=1 / 600_000)
    assert msg["lon"] == pytest.approx(-4.9512345, abs=1 / 600_000)
    assert msg["speed"] == pytest.approx(round(1.5 * 3600 / 1852, 1))
    assert msg["course"] == pytest.approx(123.5)  # rounded, not truncated
    assert msg["heading"] == 120
    assert msg["second"] == 5  # 125.7 s -> second 5 of the minute
    assert msg["cs"] is True


def test_class_a_position_decodes_back() -> None:
    fix = VesselFix(lat_deg=-33.5, lon_deg=151.25, sog_mps=7.55, cog_deg=359.97, heading_deg=None)
    lines = NmeaEncoder().position(SHIP, fix, t_s=59.99)
    _check_framing(lines)
    msg: dict[str, Any] = decode(*lines).asdict()
    assert msg["msg_type"] == 1
    assert msg["mmsi"] == 228100002
    assert msg["speed"] == pytest.approx(round(7.55 * KNOTS_PER_MPS, 1))
    assert msg["course"] == 0.0  # 359.97 rounds to 360.0, which AIS must send as 0
    assert msg["heading"] == 511  # not available
    assert msg["second"] == 59
    assert int(msg["status"]) == 0
    assert int(msg["maneuver"]) == 0  # "not available" (3 is not used by ITU-R M.1371-5)
    assert _bits(lines) == 168


def test_class_b_static_is_24a_and_24b() -> None:
    lines = NmeaEncoder().static(BOAT)
    _check_framing(lines)
    assert len(lines) == 2
    a: dict[str, Any] = decode(lines[0]).asdict()
    b: dict[str, Any] = decode(lines[1]).asdict()
    assert (a["msg_type"], a["partno"], a["shipname"]) == (24, 0, "VAIMOS")
    assert (_bits(lines[:1]), _bits(lines[1:])) == (160, 168)  # ITU-R M.1371-5 Table 76: A 160, B 168
    assert (b["msg_type"], b["partno"], b["mmsi"]) == (24, 1, 227900001)
    assert int(b["ship_type"]) == SHIP_TYPE_SAILING
    assert b["callsign"] == "FV1234"
    assert (b["to_bow"], b["to_stern"]) == (2, 2)  # 3.65 m rounds up to 4
    assert (b["to_port"], b["to_starboard"]) == (1, 1)  # 1 m: each side at least 1 (0 is "not available")


def test_class_a_static_is_two_sentence_type_5_with_sequence_ids() -> None:
    enc = NmeaEncoder()
    first = enc.static(SHIP)
    second = enc.static(SHIP)
    _check_framing(first + second)
    assert [line.split(",")[1:4] for line in first] == [["2", "1", "0"], ["2", "2", "0"]]
    assert [line.split(",")[3] for line in second] == ["1", "1"]
    msg: dict[str, Any] = decode(*first).asdict()
    assert msg["msg_type"] == 5
    assert msg["shipname"] == "ARMORIQUE"
    assert msg["callsign"] == "FAB12"
    assert msg["to_bow"] + msg["to_stern"] == 20
    assert msg["to_port"] + msg["to_starboard"] == 6
    # ETA not available: month 0, day 0, hour 24, minute 60.
    assert (msg["month"], msg["day"], msg["hour"], msg["minute"]) == (0, 0, 24, 60)
    assert _bits(first) == 424


@given(st.floats(0.01, 600.0), st.floats(0.01, 100.0))
@example(1.0, 1.0)
@example(2.0, 0.5)
@example(600.0, 100.0)
def test_dimensions_cover_the_hull_and_are_never_not_available(length: float, beam: float) -> None:
    ident = VesselIdentity(mmsi=227900003, ais_class="B", length_m=length, beam_m=beam)
    lines = NmeaEncoder().static(ident)
    _check_framing(lines)
    b: dict[str, Any] = decode(lines[1]).asdict()
    assert _bits(lines[1:]) == 168
    dims = ais_dimensions(ident)
    assert dims == {k: b[k] for k in ("to_bow", "to_stern", "to_port", "to_starboard")}
    assert all(v >= 1 for v in dims.values())
    # Below the fields' saturation (1022 m, 126 m) each pair sums to the size rounded up, at least 2.
    assert b["to_bow"] + b["to_stern"] == max(2, math.ceil(length)) >= length
    assert b["to_port"] + b["to_starboard"] == max(2, math.ceil(beam)) >= beam
    assert abs(b["to_port"] - b["to_starboard"]) <= 1


def test_channels_alternate() -> None:
    enc = NmeaEncoder()
    fix = VesselFix(lat_deg=0.0, lon_deg=0.0, sog_mps=0.0, cog_deg=0.0)
    channels = [enc.position(BOAT, fix, t_s=0.0)[0].split(",")[4] for _ in range(4)]
    assert channels == ["B", "A", "B", "A"]


@given(
    lat=st.floats(-90, 90),
    lon=st.floats(-180, 180),
    sog=st.floats(0, 50),
    cog=st.floats(0, 360, exclude_max=True),
    cls=st.sampled_from(["A", "B"]),
)
@example(lat=-0.0, lon=-0.0, sog=0.0, cog=0.0, cls="A")
@example(lat=90.0, lon=-180.0, sog=52.58, cog=359.95, cls="B")
def test_position_round_trip_property(lat: float, lon: float, sog: float, cog: float, cls: str) -> None:
    ident = BOAT if cls == "B" else SHIP
    lines = NmeaEncoder().position(ident, VesselFix(lat_deg=lat, lon_deg=lon, sog_mps=sog, cog_deg=cog), t_s=0.0)
    _check_framing(lines)
    msg: dict[str, Any] = decode(*lines).asdict()
    assert msg["lat"] == pytest.approx(lat, abs=1.01 / 600_000)
    assert msg["lon"] == pytest.approx(lon, abs=1.01 / 600_000)
    assert msg["speed"] == pytest.approx(min(sog * KNOTS_PER_MPS, 102.2), abs=0.051)
    diff = (msg["course"] - cog + 180.0) % 360.0 - 180.0
    assert abs(diff) <= 0.051


@pytest.mark.parametrize(
    ("field", "fix"),
    [
        ("lat_deg", VesselFix(lat_deg=91.0, lon_deg=0.0, sog_mps=0.0, cog_deg=0.0)),
        ("lon_deg", VesselFix(lat_deg=0.0, lon_deg=math.nan, sog_mps=0.0, cog_deg=0.0)),
        ("sog_mps", VesselFix(lat_deg=0.0, lon_deg=0.0, sog_mps=-1.0, cog_deg=0.0)),
        ("cog_deg", VesselFix(lat_deg=0.0, lon_deg=0.0, sog_mps=0.0, cog_deg=math.inf)),
    ],
)
def test_bad_fix_names_the_field(field: str, fix: VesselFix) -> None:
    with pytest.raises(InvalidArgumentError, match=field):
        NmeaEncoder().position(SHIP, fix, t_s=0.0)


def test_bad_mmsi_rejected() -> None:
    with pytest.raises(InvalidArgumentError, match="mmsi"):
        VesselIdentity(mmsi=1234)


def test_join_lines_ends_every_sentence_with_crlf() -> None:
    assert join_lines(["!a", "!b"]) == "!a\r\n!b\r\n"
    assert join_lines([]) == ""


def test_schedule_spreads_and_repeats() -> None:
    sched = AisSchedule(4, position_period_s=10.0, static_period_s=60.0)
    seen: list[tuple[float, int]] = []
    statics: list[tuple[float, int]] = []
    for k in range(301):
        t = k * 0.1
        pos, stat = sched.due(t)
        seen += [(round(t, 1), int(i)) for i in pos]
        statics += [(round(t, 1), int(i)) for i in stat]
    # Phases 0, 2.5, 5, 7.5 s; then every 10 s.
    assert [t for t, i in seen if i == 1] == [2.5, 12.5, 22.5]
    assert [t for t, i in seen if i == 0] == [0.0, 10.0, 20.0, 30.0]
    assert sorted(i for _, i in statics) == [0, 1, 2, 3]


def test_schedule_skips_missed_periods() -> None:
    sched = AisSchedule(1, position_period_s=10.0, static_period_s=100.0)
    assert list(sched.due(0.0)[0]) == [0]
    assert list(sched.due(95.0)[0]) == [0]  # one report, not nine
    assert list(sched.due(99.0)[0]) == []
    assert list(sched.due(100.0)[0]) == [0]


def test_schedule_rejects_bad_periods() -> None:
    with pytest.raises(InvalidArgumentError, match="position_period_s"):
        AisSchedule(1, position_period_s=0.0, static_period_s=1.0)
