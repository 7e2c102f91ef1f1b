"""The contact table: updates from real traffic, static data, own ship, dating of fixes, pruning, robustness."""

from __future__ import annotations

import math
import pathlib
from typing import Any

import pyais
import pytest
from hypothesis import assume, given
from hypothesis import strategies as st

from common.ais.contacts import ContactTable, TableParams, fix_time_interval
from common.ais.decode import MPS_PER_KNOT, PositionReport
from common.ais.nmea import AisStreamDecoder, FailureKind
from common.errors import InvalidArgumentError

DATA = pathlib.Path(__file__).resolve().parents[1] / "data" / "ais"


def _lines(name: str) -> list[bytes]:
    return [ln for ln in (DATA / name).read_bytes().splitlines() if ln.strip() and not ln.startswith(b"#")]


def _enc(**fields: Any) -> list[str]:
    out: list[str] = pyais.encode_dict(fields, talker_id="AI", sentence_type="VDM")
    return out


def _report(msg_type: int = 1, t_s: float = 1000.4, second: int | None = 38, **kw: object) -> PositionReport:
    base: dict[str, object] = {
        "msg_type": msg_type,
        "mmsi": 1,
        "own": False,
        "t_s": t_s,
        "t_res_s": 0.0,
        "lat_deg": 48.0,
        "lon_deg": -4.0,
        "position_res_deg": 1 / 600_000,
        "accuracy_high": True,
        "sog_mps": 5.0,
        "sog_res_mps": 0.05,
        "sog_at_least": False,
        "cog_deg": 90.0,
        "cog_res_deg": 0.1,
        "heading_deg": None,
        "second": second,
        "nav_status": None,
        "latency_high": False,
        "repeat": 0,
        "ais_class": "A",
    }
    base.update(kw)
    return PositionReport(**base)  # type: ignore[arg-type]


def test_real_traffic_fills_the_table() -> None:
    table = ContactTable()
    lines = _lines("gpsd_ais-nmea-type6-fid55.log")
    for i, line in enumerate(lines):
        table.ingest_line(line, 1_536_000_000.0 + i * 0.5)
    with_fix = [c for c in table.values() if c.latest is not None]
    assert len(with_fix) == 873  # 795 vessels and 78 aids to navigation
    assert len(table) == 1044  # also vessels and stations heard only through static or other messages
    assert table.stats.unused == {4: 30, 6: 68, 7: 2, 8: 73, 17: 5, 20: 12, 23: 2}
    aids = [c for c in with_fix if c.kind == "aton"]
    assert len(aids) == 78
    assert sum(c.floating for c in aids) == 13
    assert sum(c.virtual for c in aids) == 20
    assert all(c.ais_class is None and c.aid_type is not None for c in aids)
    assert table.own_ship is not None
    assert table.own_ship.mmsi not in table  # our own transponder is never a contact
    named = [c for c in table.values() if c.name]
    assert len(named) > 100
    for c in with_fix:
        fix = c.latest
        assert fix is not None
        assert -90 <= fix.lat_deg <= 90
        assert -180 <= fix.lon_deg <= 180
        assert fix.t_lo_s <= fix.t_hi_s
        assert c.ais_class in {"A", "B", None}


def test_static_then_position_then_part_b() -> None:
    table = ContactTable()
    mmsi = 227006760
    for line in _enc(msg_type=24, partno=0, mmsi=mmsi, shipname="VAIMOS"):
        table.ingest_line(line, 10.0)
    c = table[mmsi]
    assert (c.name, c.ais_class, c.latest) == ("VAIMOS", "B", None)
    assert math.isinf(c.age_s(10.0))
    for line in _enc(msg_type=18, mmsi=mmsi, lat=48.3, lon=-4.5, speed=3.4, course=271.3, heading=270, second=9):
        table.ingest_line(line, 10.2)
    for line in _enc(
        msg_type=24, partno=1, mmsi=mmsi, ship_type=36, callsign="FV1234", to_bow=2, to_stern=2, to_port=1
    ):
        table.ingest_line(line, 11.0)
    c = table[mmsi]
    fix = c.latest
    assert fix is not None
    assert fix.lat_deg == pytest.approx(48.3)
    assert fix.lon_deg == pytest.approx(-4.5)
    assert fix.heading_deg == 270.0
    assert fix.sog_mps == pytest.approx(3.4 * MPS_PER_KNOT)
    assert fix.cog_deg == pytest.approx(271.3)
    assert (c.name, c.callsign, c.ship_type) == ("VAIMOS", "FV1234", 36)
    assert (c.to_bow_m, c.to_stern_m, c.to_port_m, c.to_starboard_m) == (2, 2, 1, None)
    assert c.n_static == 2
    assert c.n_positions == 1


def test_type_5_from_real_data_gives_name_and_dimensions() -> None:
    table = ContactTable()
    table.ingest_lines(
        [
            b"!AIVDM,2,1,1,A,55?MbV02;H;s<HtKR20EHE:0@T4@Dn2222222216L961O5Gf0NSQEp6ClRp8,0*1C",
            b"!AIVDM,2,2,1,A,88888888880,2*25",
        ],
        5.0,
    )
    c = table[351759000]
    assert (c.name, c.callsign, c.ship_type, c.ais_class) == ("EVER DIADEM", "3FOF8", 70, "A")
    assert (c.to_bow_m, c.to_stern_m, c.to_port_m, c.to_starboard_m) == (225, 70, 1, 31)


def test_older_fix_does_not_replace_a_newer_one_and_coarse_is_kept_apart() -> None:
    table = ContactTable()
    m = 228000001
    table.ingest(_enc(msg_type=1, mmsi=m, lat=48.1, lon=-4.1, speed=10, course=10, second=20)[0], 80.5)
    table.ingest(_enc(msg_type=1, mmsi=m, lat=48.0, lon=-4.0, speed=10, course=10, second=10)[0], 80.6)
    fine = table[m].fine
    assert fine is not None
    assert fine.lat_deg == pytest.approx(48.1)
    assert table.stats.out_of_order == 1
    table.ingest(_enc(msg_type=27, mmsi=m, lat=48.2, lon=-4.2, speed=10, course=10, gnss=False)[0], 81.0)
    c = table[m]
    assert c.fine is not None
    assert c.coarse is not None
    assert c.coarse.coarse
    assert not c.fine.coarse
    assert c.latest is c.coarse
    assert c.ais_class == "A"  # a type 27 does not forget the class


def test_position_without_fix_counts_but_creates_no_fix() -> None:
    table = ContactTable()
    table.ingest(_enc(msg_type=1, mmsi=5, lat=91, lon=181, speed=0, course=0)[0], 1.0)
    assert table[5].latest is None
    assert table.stats.no_position == 1


def test_own_ship_from_vdo() -> None:
    table = ContactTable()
    (line,) = pyais.encode_dict(
        {"msg_type": 18, "mmsi": 227900001, "lat": 48.3, "lon": -4.5}, talker_id="AI", sentence_type="VDO"
    )
    assert table.ingest_line(line, 3.0)
    assert table.own_ship is not None
    assert table.own_ship.mmsi == 227900001
    assert table.own_ship.latest is not None
    assert len(table) == 0
    assert table.stats.own_ship == 1


def test_bad_payloads_found_by_the_table_are_counted_in_the_decoder() -> None:
    table = ContactTable()
    table.ingest_lines(_lines("gpsd_ais-18-27.log"), 1.0)
    assert table.decoder.stats.failures[FailureKind.BAD_PAYLOAD] == 69
    assert "part number" in table.decoder.stats.recent[-1][1]


def test_prune_and_eviction() -> None:
    table = ContactTable(TableParams(max_contacts=3))
    for i, t in enumerate([0.0, 10.0, 20.0, 30.0]):
        table.ingest(_enc(msg_type=1, mmsi=100 + i, lat=1.0, lon=1.0, second=int(t) % 60)[0], t)
    assert sorted(table) == [101, 102, 103]  # 100 was the least recently heard
    assert table.stats.evicted == 1
    assert table.prune(t_s=625.0, drop_after_s=600.0) == [101, 102]
    assert list(table) == [103]
    with pytest.raises(InvalidArgumentError, match="drop_after_s"):
        table.prune(1.0, math.nan)


@given(st.lists(st.binary(max_size=90), max_size=30))
def test_table_never_raises_on_garbage(lines: list[bytes]) -> None:
    table = ContactTable()
    table.ingest_lines(lines, 0.0)
    table.ingest(b"\n".join(lines), 1.0)
    assert table.decoder.stats.lines >= len(lines)


# --- dating a fix ----------------------------------------------------------------------------------------


def test_fix_dated_by_its_time_stamp() -> None:
    p = TableParams()
    # Received at 1000.4 (second 40 of its minute); stamped second 38: measured in [998 - 1, 999 + 1].
    assert fix_time_interval(_report(second=38), p) == (997.0, 1000.0)
    # Stamped one second "in the future": the transmitter's clock is a little ahead of ours.
    assert fix_time_interval(_report(second=41), p) == (1000.0, 1000.4)
    # 40 s old: implausible; the reception time and the latency allowance are used instead.
    assert fix_time_interval(_report(second=0), p) == pytest.approx((998.4, 1000.4))
    assert fix_time_interval(_report(second=None), p) == pytest.approx((998.4, 1000.4))
    assert fix_time_interval(_report(second=38), TableParams(utc_time=False)) == pytest.approx((998.4, 1000.4))
    # A tag block time has one second of resolution.
    assert fix_time_interval(_report(t_s=1000.0, t_res_s=1.0, second=None), p) == (998.0, 1001.0)


def test_type_27_dated_by_its_latency_bit() -> None:
    p = TableParams()
    assert fix_time_interval(_report(msg_type=27, second=None, latency_high=False), p) == pytest.approx((995.4, 1000.4))
    assert fix_time_interval(_report(msg_type=27, second=None, latency_high=True), p) == pytest.approx((940.4, 1000.4))


@given(
    st.floats(1e6, 2e9),  # true instant of the fix, our clock
    st.floats(-1.0, 1.0),  # transmitter clock error
    st.floats(0.0, 25.0),  # delay from fix to reception
    st.sampled_from([0.0, 1.0]),  # reception time exact, or a tag block's integer second
)
def test_the_interval_contains_the_true_instant(tau: float, clock_err: float, delay: float, res: float) -> None:
    second = math.floor(tau + clock_err) % 60
    rx = tau + delay
    t_rx = math.floor(rx) if res else rx
    assume(t_rx + res >= tau)
    lo, hi = fix_time_interval(_report(t_s=t_rx, t_res_s=res, second=second), TableParams())
    assert lo - 1e-6 <= tau <= hi + 1e-6


def test_params_are_checked() -> None:
    with pytest.raises(InvalidArgumentError, match="latency_s"):
        TableParams(latency_s=-1.0)
    with pytest.raises(InvalidArgumentError, match="max_contacts"):
        TableParams(max_contacts=0)


def test_decoder_is_shared_when_given() -> None:
    dec = AisStreamDecoder(fragment_timeout_s=1.0)
    table = ContactTable(decoder=dec)
    assert table.decoder is dec


def test_sar_aircraft_and_aids_to_navigation_become_contacts() -> None:
    table = ContactTable()
    sar = _enc(msg_type=9, mmsi=111232511, alt=303, speed=42, lat=58.144, lon=-6.27884, course=154.5, second=15)
    assert table.ingest_line(sar[0], 1035.5)
    c = table[111232511]
    assert (c.kind, c.ais_class, c.fine is not None) == ("sar", None, True)
    assert c.fine is not None
    assert c.fine.sog_mps == pytest.approx(42 * MPS_PER_KNOT)
    assert (c.fine.t_lo_s, c.fine.t_hi_s) == (1034.0, 1035.5)  # dated by its time stamp (second 15)
    aid = _enc(
        msg_type=21,
        mmsi=992271001,
        aid_type=25,
        name="BUOY",
        lat=48.3,
        lon=-4.6,
        to_bow=2,
        to_stern=3,
        to_port=1,
        to_starboard=4,
        second=12,
        off_position=True,
    )
    assert table.ingest_line(aid[0], 1032.2)
    a = table[992271001]
    assert (a.kind, a.aid_type, a.floating, a.virtual, a.off_position, a.name) == (
        "aton",
        25,
        True,
        False,
        True,
        "BUOY",
    )
    assert (a.to_bow_m, a.to_stern_m, a.to_port_m, a.to_starboard_m) == (2, 3, 1, 4)
    assert a.fine is not None
    assert a.fine.sog_mps is None  # adrift
    # The next report says on position again, with dimensions not available: the latest report holds.
    back = _enc(msg_type=21, mmsi=992271001, aid_type=25, lat=48.3, lon=-4.6, second=14, off_position=False)
    assert table.ingest_line(back[0], 1034.2)
    a = table[992271001]
    assert (a.off_position, a.to_bow_m, a.name) == (False, None, "BUOY")
    assert a.fine is not None
    assert a.fine.sog_mps == 0.0
    assert table.stats.unused == {}
    assert table.stats.positions == 3


def test_a_type_27_of_the_wrong_length_is_counted_not_a_contact() -> None:
    table = ContactTable()
    good = _enc(msg_type=27, mmsi=5, lat=48.5, lon=-4.25, speed=12, course=270, gnss=False)[0]
    assert table.ingest_line(good, 1000.0)
    # 102 bits: the same message with six more bits (one character) after it.
    head, payload, tail = good.rsplit(",", 2)
    body = f"{head[1:]},{payload}0,{tail[0]}"
    checksum = 0
    for ch in body:
        checksum ^= ord(ch)
    long = f"!{body}*{checksum:02X}"
    table2 = ContactTable()
    assert not table2.ingest_line(long, 1000.0)
    assert len(table2) == 0
    assert table2.decoder.stats.failures[FailureKind.BAD_PAYLOAD] == 1
    assert "type 27 payload has 102 bits" in table2.decoder.stats.recent[-1][1]


def _tagged(fields: bytes, line: bytes) -> bytes:
    checksum = 0
    for byte in fields:
        checksum ^= byte
    return b"\\" + fields + b"*%02X\\" % checksum + line


@pytest.mark.parametrize("fields", [b"s:r\xe9cepteur", b"c:" + b"7" * 400, b"c:" + b"7" * 5000, b"c:12,c:13"])
def test_a_datagram_with_a_hostile_tag_block_updates_the_contact(fields: bytes) -> None:
    table = ContactTable()
    line = _tagged(fields, b"!AIVDM,1,1,,A,15RTgt0PAso;90TKcjM8h6g208CQ,0*4A")
    assert table.ingest(line + b"\r\n", 1_700_000_000.0) == 1
    assert 371798000 in table
    stats = table.decoder.stats
    assert sum(stats.tag_faults.values()) == 1
    assert stats.failed == 0


def test_a_tag_time_far_from_our_clock_does_not_age_the_contact() -> None:
    table = ContactTable()
    line = _tagged(b"c:1700000000", b"!AIVDM,1,1,,A,15RTgt0PAso;90TKcjM8h6g208CQ,0*4A")
    # Simulation seconds as the reception time: the receiver's UNIX time is ignored, so the contact ages and
    # is pruned on our clock (with c: taken as the time, its age would be -1.7e9 s and it would never go).
    assert table.ingest(line, 500.0) == 1
    c = table[371798000]
    assert c.fine is not None
    assert c.fine.t_hi_s <= 500.0
    assert c.age_s(600.0) == pytest.approx(100.0, abs=35.0)
    assert table.decoder.stats.tag_faults["tag_time_off"] == 1
    assert table.prune(2000.0, 600.0) == [371798000]
