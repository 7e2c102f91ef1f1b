"""The NMEA 0183 instrument parser and assembler (common.nmea0183) on real recorded logs and on properties.

Golden data: tests/data/nmea/ (gpsd's regression logs of real devices, BSD-2-Clause; see its README.md). Oracles:
pynmea2 (an independently written decoder, dev-only) for every sentence of every log; gpsd's own decoded values
(its .chk files) and hand computation for a few; an independent complex-number computation for the wind.
"""

from __future__ import annotations

import cmath
import math
from pathlib import Path
from typing import Any

import pynmea2
import pytest
from hypothesis import example, given
from hypothesis import strategies as st

from common.errors import InvalidArgumentError
from common.nmea0183 import (
    Failure,
    InstrumentAssembler,
    InstrumentError,
    apparent_wind,
    encode_sentence,
    readings,
    split_sentence,
    true_wind,
)
from common.nmea0183.instruments import (
    KNOT_MPS,
    Course,
    Heading,
    MagneticHeading,
    Position,
    Variation,
    Wind,
    WindDirection,
)


def approx(value: object, *, abs: float | None = None) -> Any:
    """pytest.approx typed as Any, so that the reading dataclasses can hold it in comparisons."""
    return pytest.approx(value, abs=abs)


DATA = Path(__file__).resolve().parents[1] / "data" / "nmea"
LOGS = sorted(DATA.glob("*.nmea"))
ZEUS = DATA / "bundg_zeus_9.nmea"


def _lines(path: Path) -> list[str]:
    return [line.rstrip("\r\n") for line in path.read_text(encoding="ascii").splitlines() if line.strip()]


# -- framing ----------------------------------------------------------------------------------------------
def test_split_verifies_the_checksum_and_keeps_any_talker() -> None:
    s = split_sentence(b"$WIMWV,57.5,R,13.0,N,A*26\r\n")
    assert (s.talker, s.formatter, s.fields) == ("WI", "MWV", ("57.5", "R", "13.0", "N", "A"))
    with pytest.raises(InstrumentError) as bad:
        split_sentence("$WIMWV,57.5,R,13.0,N,A*27")
    assert bad.value.failure is Failure.BAD_CHECKSUM
    assert "26" in str(bad.value)  # names what the body gives
    with pytest.raises(InstrumentError) as missing:
        split_sentence("$WIMWV,57.5,R,13.0,N,A")
    assert missing.value.failure is Failure.BAD_CHECKSUM
    body = "GPHDT,4.0,T"
    assert split_sentence(f"${body}*{pynmea2.NMEASentence.checksum(body):02x}").formatter == "HDT"


@pytest.mark.parametrize(
    ("line", "failure"),
    [
        ("", Failure.BAD_FRAMING),
        ("GPHDT,4.0,T*2B", Failure.BAD_FRAMING),
        ("!AIVDM,1,1,,B,13aGhtw0R<OJf=6LgQ?Ad1FF05`L,0*24", Failure.IGNORED),
        ("$GPHDT,4.0,T*2b", Failure.BAD_CHECKSUM),  # valid hex, wrong value
        ("$GPHDT,4.0,T*ZZ", Failure.BAD_CHECKSUM),
        ("$" + "A" * 170 + "*00", Failure.BAD_FRAMING),
        ("$GPHD\x01T,4.0*00", Failure.BAD_FRAMING),
    ],
)
def test_split_names_what_is_wrong(line: str, failure: Failure) -> None:
    with pytest.raises(InstrumentError) as err:
        split_sentence(line)
    assert err.value.failure is failure


def test_a_tag_block_is_verified_and_skipped() -> None:
    tag = "s:mux1,c:1700000000"
    line = f"\\{tag}*{pynmea2.NMEASentence.checksum(tag):02X}\\$HEHDT,4.0,T*2B"
    assert split_sentence(line).fields == ("4.0", "T")
    with pytest.raises(InstrumentError) as bad:
        split_sentence(line.replace("mux1", "mux2"))
    assert bad.value.failure is Failure.BAD_CHECKSUM
    with pytest.raises(InstrumentError) as open_:
        split_sentence("\\s:mux1*00$HEHDT,4.0,T*2B")
    assert open_.value.failure is Failure.BAD_FRAMING


def test_encode_matches_an_independent_checksum() -> None:
    line = encode_sentence("PSFLC", ["0.1000", "0.5000", "follow"])
    assert line == "$PSFLC,0.1000,0.5000,follow*" + f"{pynmea2.NMEASentence.checksum('PSFLC,0.1000,0.5000,follow'):02X}"
    with pytest.raises(ValueError, match="reserved"):
        encode_sentence("PSFLC", ["a,b"])


# -- golden values (hand-checked; gpsd's decoder gives the same in test/daemon/bundg_zeus_9.log.chk) --------
def test_golden_bg_zeus_sentences() -> None:
    rmc = readings("$GPRMC,094737,A,5251.0093,N,00518.8170,E,5.6,230.5,200818,1.4,E,A*1F")
    assert rmc[0] == Variation(1.4)
    pos = rmc[1]
    assert isinstance(pos, Position)
    assert pos.lat_deg == approx(52.850155000, abs=1e-9)  # gpsd: "lat":52.850155000
    assert pos.lon_deg == approx(5.313616667, abs=1e-9)  # gpsd: "lon":5.313616667
    assert rmc[2] == Course(230.5, approx(5.6 * 1852 / 3600))
    gga = readings("$GPGGA,094736,5251.0094,N,00518.8172,E,1,12,0.60,-4,M,46.8,M,,*4B")
    assert gga == [Position(approx(52.850156667, abs=1e-9), approx(5.313620000, abs=1e-9))]
    assert readings("$SDHDG,229.8,,,1.3,E*36") == [MagneticHeading(229.8, None, 1.3)]
    assert readings("$WIMWV,57.5,R,13.0,N,A*26") == [Wind(57.5, "R", approx(13.0 * KNOT_MPS))]
    assert readings("$WIMWV,96.6,T,11.2,N,A*2E") == [Wind(96.6, "T", approx(11.2 * KNOT_MPS))]
    assert readings("$WIMWD,328.2,T,326.8,M,11.2,N,5.8,M*61") == [WindDirection(328.2, approx(11.2 * KNOT_MPS))]
    assert readings("$GPVTG,230.5,T,229.1,M,5.6,N,10.4,K,A*19") == [Course(230.5, approx(5.6 * KNOT_MPS))]
    assert readings("$HEHDT,4.0,T*2B") == [Heading(4.0)]  # Saab R4
    assert readings("$APHDM,218.634,M*39") == [MagneticHeading(218.634, None, None)]  # pypilot (gpsd log)


def test_southern_and_western_hemispheres() -> None:
    # Saab R4 log: 50 deg 12.7908' N, 8 deg 06.8796' W.
    (pos,) = readings("$GPGGA,130711,5012.790800,N,00806.879600,W,2,,,,,,,*6A")
    assert isinstance(pos, Position)
    assert pos.lat_deg == approx(50 + 12.7908 / 60)
    assert pos.lon_deg == approx(-(8 + 6.8796 / 60))
    s = encode_sentence("GPGGA", ["1", "3352.0000", "S", "15112.0000", "E", "1", "", "", "", "", "", "", "", ""])
    (south,) = readings(s)
    assert isinstance(south, Position)
    assert south.lat_deg == approx(-(33 + 52 / 60))


@pytest.mark.parametrize(
    ("line", "failure"),
    [
        ("$GPHDT,,T*1B", Failure.VOID),  # Hemisphere without a heading yet
        ("$GPGGA,,,,,,0,,,,M,,M,,*66", Failure.VOID),
        ("$GPVTG,,T,,M,,N,,K,N*2C", Failure.VOID),
        ("$GPZDA,193913.00,07,09,2018,00,00*63", Failure.IGNORED),
        ("$GPAPB,,,,,,,,,,,,,,,N*26", Failure.IGNORED),
    ],
)
def test_void_and_unused_sentences_are_not_faults(line: str, failure: Failure) -> None:
    with pytest.raises(InstrumentError) as err:
        readings(line)
    assert err.value.failure is failure


@pytest.mark.parametrize(
    "fields",
    [
        ("HDT", ["361.0", "T"]),
        ("HDT", ["abc", "T"]),
        ("HDT", ["nan", "T"]),
        ("MWV", ["10", "X", "5", "N", "A"]),
        ("MWV", ["10", "R", "5", "Q", "A"]),
        ("MWV", ["10", "R", "500", "N", "A"]),  # 257 m/s
        ("GGA", ["1", "5260.0000", "N", "00518.8172", "E", "1"]),  # 60 minutes
        ("GGA", ["1", "9100.0000", "N", "00518.8172", "E", "1"]),
        ("GGA", ["1", "5251.0094", "X", "00518.8172", "E", "1"]),
        ("RMC", ["1", "Q", "5251.0094", "N", "00518.8172", "E", "5", "5", "010100", "", ""]),
        ("RMC", ["1", "A", "5251.0094", "N", "00518.8172", "E", "-5", "5", "010100", "", ""]),
    ],
)
def test_bad_fields_are_named(fields: tuple[str, list[str]]) -> None:
    formatter, values = fields
    with pytest.raises(InstrumentError) as err:
        readings(encode_sentence("II" + formatter, values))
    assert err.value.failure is Failure.BAD_FIELD
    assert formatter in str(err.value)


# -- every sentence of every log against pynmea2 ----------------------------------------------------------
def _speed(value: object, unit: str) -> float:
    return float(str(value)) * {"N": KNOT_MPS, "M": 1.0, "K": 1 / 3.6}[unit]


def _oracle(msg: pynmea2.NMEASentence) -> list[object] | None:
    """What pynmea2 decodes, in our reading types (None: it holds no usable reading)."""
    kind = getattr(msg, "sentence_type", None)  # proprietary sentences have none
    try:
        if kind == "RMC" and msg.status == "A":
            out: list[object] = []
            if msg.mag_variation:
                out.append(Variation(float(msg.mag_variation) * (1 if msg.mag_var_dir == "E" else -1)))
            out.append(Position(approx(msg.latitude, abs=1e-9), approx(msg.longitude, abs=1e-9)))
            if msg.spd_over_grnd is not None:
                cog = float(msg.true_course) if msg.true_course is not None else None
                out.append(Course(cog, approx(float(msg.spd_over_grnd) * KNOT_MPS)))
            return out
        if kind == "GGA" and msg.gps_qual:
            return [Position(approx(msg.latitude, abs=1e-9), approx(msg.longitude, abs=1e-9))]
        if kind == "VTG" and msg.spd_over_grnd_kts is not None and msg.faa_mode != "N":
            cog = float(msg.true_track) if msg.true_track is not None else None
            return [Course(cog, approx(float(msg.spd_over_grnd_kts) * KNOT_MPS))]
        if kind == "HDT" and msg.heading is not None:
            return [Heading(float(msg.heading))]
        if kind == "HDG" and msg.heading is not None:
            dev = float(msg.deviation) * (1 if msg.dev_dir == "E" else -1) if msg.deviation else None
            var = float(msg.variation) * (1 if msg.var_dir == "E" else -1) if msg.variation else None
            return [MagneticHeading(float(msg.heading), dev, var)]
        if kind == "HDM" and msg.heading is not None:
            return [MagneticHeading(float(msg.heading), None, None)]
        if kind == "MWV" and msg.status == "A" and msg.wind_angle is not None:
            return [Wind(float(msg.wind_angle), msg.reference, approx(_speed(msg.wind_speed, msg.wind_speed_units)))]
        if kind == "MWD" and msg.direction_true is not None:
            return [WindDirection(float(msg.direction_true), approx(float(msg.wind_speed_knots) * KNOT_MPS))]
    except (TypeError, ValueError, AttributeError):
        return None
    return None


@pytest.mark.parametrize("path", LOGS, ids=lambda p: p.name)
def test_every_logged_sentence_agrees_with_pynmea2(path: Path) -> None:
    compared = 0
    for line in _lines(path):
        try:
            msg = pynmea2.parse(line, check=True)
        except (pynmea2.ParseError, pynmea2.ChecksumError, AttributeError, ValueError, TypeError):
            msg = None
        expected = _oracle(msg) if msg is not None else None
        failure: InstrumentError | None = None
        try:
            got: list[object] | None = list(readings(line))
        except InstrumentError as exc:
            failure, got = exc, None
        assert failure is None or failure.failure in (Failure.VOID, Failure.IGNORED), f"{path.name}: {line}: {failure}"
        if expected is not None:
            assert got == expected, line
            compared += 1
        elif got is not None:
            pytest.fail(f"{path.name}: we decode {got} where pynmea2 has no reading: {line}")
    assert compared > 0


def test_the_zeus_log_counts() -> None:
    """Every line of the B&G log frames and verifies: nothing is a fault; the kinds used are the expected ones."""
    assembler = InstrumentAssembler()
    for i, line in enumerate(_lines(ZEUS)):
        assembler.feed_line(line, i * 0.01)
    assert set(assembler.stats) == {"used", "ignored"}
    assert assembler.stats["used"] == sum(
        1 for line in _lines(ZEUS) if line[3:6] in {"RMC", "GGA", "VTG", "HDT", "HDG", "HDM", "MWV", "MWD"}
    )


# -- wind ----------------------------------------------------------------------------------------------------
def _true_wind_complex(awa: float, aws: float, heading: float, cog: float, sog: float) -> tuple[float, float]:
    """Independent computation in the complex plane with North as the real axis and East as the imaginary one,
    where the compass bearing b is the unit number exp(i b)."""
    air_rel = -aws * cmath.exp(1j * math.radians(heading + awa))  # the air moves away from where it comes from
    boat = sog * cmath.exp(1j * math.radians(cog))
    air = air_rel + boat
    from_ = -air
    return math.degrees(math.atan2(from_.imag, from_.real)) % 360.0, abs(air)


def _angle_diff(a: float, b: float) -> float:
    return abs((a - b + 180.0) % 360.0 - 180.0)


angles = st.floats(0.0, 359.999, allow_nan=False)
speeds = st.floats(0.0, 40.0, allow_nan=False)


@given(awa=angles, aws=speeds, heading=angles, cog=angles, sog=st.floats(0.0, 15.0))
@example(awa=0.0, aws=5.0, heading=0.0, cog=0.0, sog=5.0)  # wind from ahead at the boat's speed: calm
@example(awa=180.0, aws=5.0, heading=90.0, cog=90.0, sog=5.0)  # running at wind speed: apparent 0 ... true 10
@example(awa=90.0, aws=5.0, heading=0.0, cog=0.0, sog=0.0)
def test_true_wind_matches_an_independent_computation(
    awa: float, aws: float, heading: float, cog: float, sog: float
) -> None:
    got_from, got_speed = true_wind(awa, aws, heading, cog, sog)
    want_from, want_speed = _true_wind_complex(awa, aws, heading, cog, sog)
    assert got_speed == approx(want_speed, abs=1e-9)
    assert 0.0 <= got_from < 360.0
    if want_speed > 1e-6:
        assert _angle_diff(got_from, want_from) < 1e-6


def test_true_wind_hand_cases() -> None:
    # Beating north at 5 m/s in a 10 m/s northerly: apparent from ahead at 15 m/s.
    assert true_wind(0.0, 15.0, 0.0, 0.0, 5.0) == approx((0.0, 10.0))
    # Reaching east at 3 m/s, true wind from the north at 4 m/s: apparent 5 m/s from 36.87 deg to port of the bow
    # relative to heading 90: it comes from bearing 90 - 53.13 = 36.87, i.e. awa = 306.87.
    f, s = true_wind(360.0 - 53.130102354, 5.0, 90.0, 90.0, 3.0)
    assert _angle_diff(f, 0.0) < 1e-6
    assert s == approx(4.0)


@given(wind_from=angles, wind_speed=speeds, heading=angles, cog=angles, sog=st.floats(0.0, 15.0))
def test_apparent_wind_inverts_true_wind(
    wind_from: float, wind_speed: float, heading: float, cog: float, sog: float
) -> None:
    awa, aws = apparent_wind(wind_from, wind_speed, heading, cog, sog)
    back_from, back_speed = true_wind(awa, aws, heading, cog, sog)
    assert back_speed == approx(wind_speed, abs=1e-9)
    if wind_speed > 1e-6:
        assert _angle_diff(back_from, wind_from) < 1e-6


def test_true_wind_agrees_with_the_bg_system() -> None:
    """B&G's own true wind (MWD) against ours from its apparent wind, over the whole log.

    Not equal: B&G computes from the speed through water (VHW 6.6 kn against 5.6 kn over ground at the start:
    a current), corrects the vane for heel and upwash, and damps. Ours uses the velocity over ground. So the
    bound is loose (measured over its 60 apparent-wind sentences: direction median 8.6 deg, max 22.5;
    speed median 0.50 m/s, max 2.1); a sign error or a from/to mix-up gives
    differences near 180 deg or a boat-speed-sized speed error, which this catches.
    """
    assembler = InstrumentAssembler()
    dirs: list[float] = []
    spd: list[float] = []
    mwd: WindDirection | None = None
    for i, line in enumerate(_lines(ZEUS)):
        now = i * 0.01
        assembler.feed_line(line, now)
        if "MWD" in line:
            (reading,) = readings(line)
            assert isinstance(reading, WindDirection)
            mwd = reading
        if "MWV" in line and ",R," in line and mwd is not None:
            result = assembler.frame("b", now, 0.0)
            if result.frame is not None and result.wind_source == "MWV R":
                dirs.append(_angle_diff(result.frame.wind_from_deg, mwd.from_deg))
                spd.append(abs(result.frame.wind_speed_mps - mwd.speed_mps))
    assert len(dirs) > 50
    dirs.sort()
    spd.sort()
    assert dirs[len(dirs) // 2] < 20.0
    assert spd[len(spd) // 2] < 1.5


# -- the assembler ---------------------------------------------------------------------------------------------
RMC = encode_sentence("GPRMC", ["120000", "A", "4500.0000", "N", "00300.0000", "W", "10.0", "90.0", "010126", "", ""])
HDT = encode_sentence("HEHDT", ["80.0", "T"])
MWV_R = encode_sentence("WIMWV", ["45.0", "R", "12.0", "N", "A"])


def _fed(lines: list[tuple[str, float]], **kwargs: object) -> InstrumentAssembler:
    a = InstrumentAssembler(**kwargs)  # type: ignore[arg-type]
    for line, now in lines:
        assert a.feed_line(line, now) is None, line
    return a


def test_several_talkers_make_one_frame() -> None:
    a = _fed([(RMC, 0.0), (HDT, 0.3), (MWV_R, 0.5)])
    result = a.frame("b1", 1.0, t=1234.5)
    frame = result.frame
    assert frame is not None
    assert result.wind_source == "MWV R"
    assert (frame.boat_id, frame.t, frame.lat_deg, frame.lon_deg) == ("b1", 1234.5, 45.0, -3.0)
    assert frame.heading_deg == 80.0
    assert frame.cog_deg == 90.0
    assert frame.sog_mps == approx(10.0 * KNOT_MPS)
    want = true_wind(45.0, 12.0 * KNOT_MPS, 80.0, 90.0, 10.0 * KNOT_MPS)
    assert (frame.wind_from_deg, frame.wind_speed_mps) == approx(want)


def test_a_stale_field_stops_the_frames() -> None:
    a = _fed([(RMC, 0.0), (HDT, 0.0), (MWV_R, 0.0)], max_age_s={"heading": 0.5})
    assert a.frame("b1", 0.5, 0.0).frame is not None
    late = a.frame("b1", 0.6, 0.0)
    assert late.frame is None
    assert late.stale == ("heading", "wind")  # the apparent wind needs the heading
    assert a.frame("b1", 2.1, 0.0).stale == ("position", "velocity", "heading", "wind")
    assert InstrumentAssembler().frame("b1", 0.0, 0.0).stale == ("position", "velocity", "heading", "wind")
    a.feed_line(HDT, 0.6)
    assert a.frame("b1", 0.7, 0.0).frame is not None


def test_a_reading_stamped_after_now_is_fresh() -> None:
    a = _fed([(RMC, 5.0), (HDT, 5.0), (MWV_R, 5.0)])
    assert a.frame("b1", 4.99, 0.0).frame is not None  # the reader stamped it after the caller read its clock


def test_magnetic_heading_needs_a_variation() -> None:
    hdm = encode_sentence("APHDM", ["100.0", "M"])
    a = _fed([(RMC, 0.0), (hdm, 0.0), (MWV_R, 0.0)])
    assert a.frame("b1", 0.1, 0.0).stale == ("heading", "wind")
    with_var = _fed([(RMC, 0.0), (hdm, 0.0), (MWV_R, 0.0)], variation_deg=-2.5)
    frame = with_var.frame("b1", 0.1, 0.0).frame
    assert frame is not None
    assert frame.heading_deg == approx(97.5)
    rmc_var = encode_sentence(
        "GPRMC", ["120000", "A", "4500.0000", "N", "00300.0000", "W", "10.0", "90.0", "010126", "3.0", "E"]
    )
    from_rmc = _fed([(rmc_var, 0.0), (hdm, 0.0), (MWV_R, 0.0)], variation_deg=-2.5)
    frame = from_rmc.frame("b1", 0.1, 0.0).frame
    assert frame is not None
    assert frame.heading_deg == approx(103.0)  # the instrument's variation wins over the configured one


def test_hdg_applies_deviation_and_variation_and_hdt_wins() -> None:
    hdg = encode_sentence("HCHDG", ["358.0", "1.5", "W", "4.0", "E"])
    a = _fed([(RMC, 0.0), (hdg, 0.0), (MWV_R, 0.0)])
    assert a.heading_deg(0.1) == approx(0.5)  # 358 - 1.5 + 4, wrapped
    a.feed_line(HDT, 0.05)
    assert a.heading_deg(0.1) == 80.0


def test_wind_sources_in_order() -> None:
    mwd = encode_sentence("WIMWD", ["200.0", "T", "", "M", "10.0", "N", "5.1", "M"])
    mwv_t = encode_sentence("WIMWV", ["30.0", "T", "9.0", "N", "A"])
    a = _fed([(RMC, 0.0), (HDT, 0.0), (mwv_t, 0.0)])
    r = a.frame("b1", 0.1, 0.0)
    assert r.wind_source == "MWV T"
    assert r.frame is not None
    assert r.frame.wind_from_deg == approx(110.0)
    a.feed_line(mwd, 0.0)
    r = a.frame("b1", 0.1, 0.0)
    assert r.wind_source == "MWD"
    assert r.frame is not None
    assert r.frame.wind_from_deg == 200.0
    a.feed_line(MWV_R, 0.0)
    assert a.frame("b1", 0.1, 0.0).wind_source == "MWV R"


def test_bad_max_age_is_refused() -> None:
    with pytest.raises(InvalidArgumentError, match=r"^max_age_s\['depth'\]: not a field"):
        InstrumentAssembler(max_age_s={"depth": 1.0})
    with pytest.raises(InvalidArgumentError, match=r"^max_age_s\['heading'\]: must be finite"):
        InstrumentAssembler(max_age_s={"heading": float("nan")})
    with pytest.raises(InvalidArgumentError, match=r"^max_age_s\['heading'\]: must be > 0"):
        InstrumentAssembler(max_age_s={"heading": 0.0})


# -- hostile input ---------------------------------------------------------------------------------------------
@given(st.binary(max_size=120))
@example(b"$")
@example(b"$*00")
@example(b"$P*50")
@example(b"$GPRMC,,A,9999.9999,N,00000.0000,E,1e308,,,,*00")
@example(b"\xff\xfe$GPHDT,1,T*00")
@example(b"\\*00\\$GPHDT,1,T*00")
@example(b"\\")
def test_arbitrary_bytes_never_raise(data: bytes) -> None:
    a = InstrumentAssembler()
    result = a.feed_line(data, 0.0)
    assert result is None or isinstance(result, InstrumentError)
    a.frame("b1", 0.0, 0.0)


sentence_fields = st.lists(st.text(alphabet="0123456789.-+eEnaNAVRTMKSWE", max_size=12), max_size=14)


@given(
    formatter=st.sampled_from(["RMC", "GGA", "VTG", "HDT", "HDG", "HDM", "MWV", "MWD"]),
    fields=sentence_fields,
)
def test_well_framed_garbage_only_raises_instrument_errors(formatter: str, fields: list[str]) -> None:
    """A valid checksum over nonsense fields (the hardest case: framing passes) gives readings or a named error."""
    line = encode_sentence("II" + formatter, fields)
    a = InstrumentAssembler()
    a.feed_line(line, 0.0)
    try:
        found = readings(line)
    except InstrumentError:
        return
    for reading in found:
        for value in vars(reading).values() if hasattr(reading, "__dict__") else ():
            assert not isinstance(value, float) or math.isfinite(value)
    a.feed_line(RMC, 0.0)
    a.feed_line(HDT, 0.0)
    a.frame("b1", 0.0, 0.0)  # never raises: every stored value was range-checked


def test_corrected_heading_of_a_tiny_negative_sum_is_zero_not_360() -> None:
    # 0.3 - 0.1 - 0.2 is -2.8e-17 in floats, and -2.8e-17 % 360 is 360.0: the heading must stay in [0, 360).
    asm = InstrumentAssembler()
    asm.feed(MagneticHeading(0.3, -0.1, -0.2), 0.0)
    heading = asm.heading_deg(0.0)
    assert heading is not None
    assert 0.0 <= heading < 360.0
