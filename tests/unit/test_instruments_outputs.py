"""Sentences the bridge writes (common.nmea0183.outputs), read back by pynmea2 (an independent decoder)."""

from __future__ import annotations

import datetime as dt
import math

import pynmea2
import pytest
from geographiclib.geodesic import Geodesic
from hypothesis import given
from hypothesis import strategies as st

from common.errors import NmeaError
from common.messages import BoatStatus, Mission, Waypoint
from common.nmea0183 import (
    FAILSAFE_SENTENCE,
    InstrumentAssembler,
    actuator_sentence,
    autopilot_sentences,
    instrument_sentences,
    parse_actuator,
)
from common.nmea0183.instruments import KNOT_MPS
from common.nmea0183.outputs import utc_fields

MISSION = Mission(
    boat_id="b1",
    mission_id="m1",
    waypoints=(
        Waypoint(lat_deg=47.0, lon_deg=-3.0),
        Waypoint(lat_deg=47.05, lon_deg=-3.0),
        Waypoint(lat_deg=47.05, lon_deg=-2.9),
    ),
    corridor_m=50.0,
)


def _status(**kw: object) -> BoatStatus:
    values: dict[str, object] = {
        "boat_id": "b1",
        "mmsi": None,
        "t": 100.0,
        "lat_deg": 47.01,
        "lon_deg": -3.001,
        "heading_deg": 10.0,
        "sog_mps": 2.0,
        "cog_deg": 5.0,
        "mode": "follow",
        "leg_index": 0,
        "cross_track_m": 75.9,
        "tack": 1,
        "anchor_until": None,
    }
    values.update(kw)
    return BoatStatus.model_validate(values)


def test_track_mode_sentences_read_back_independently() -> None:
    xte, apb, rmb = (pynmea2.parse(s, check=True) for s in autopilot_sentences(_status(), MISSION))
    # West of a northbound line is its left: e > 0, steer right.
    assert (xte.warning_flag, xte.lock_flag, xte.correction_dir, xte.dist_units) == ("A", "A", "R", "N")
    assert float(xte.cross_track_err_dist) == pytest.approx(75.9 / 1852, abs=5e-4)
    assert (apb.status_gen, apb.dir_steer, apb.dest_waypoint_id) == ("A", "R", "WP1")
    assert float(apb.bearing_to_dest) == pytest.approx(0.0, abs=0.05) or float(apb.bearing_to_dest) == 360.0
    inverse = Geodesic.WGS84.Inverse(47.01, -3.001, 47.05, -3.0)
    assert float(apb.bearing_pres_dest) == pytest.approx(inverse["azi1"] % 360.0, abs=0.3)  # sphere vs ellipsoid
    assert (rmb.status, rmb.origin_waypoint_id, rmb.dest_waypoint_id, rmb.arrival_alarm) == ("A", "WP0", "WP1", "V")
    assert (rmb.dest_lat, rmb.dest_lat_dir, rmb.dest_lon, rmb.dest_lon_dir) == ("4703.0000", "N", "00300.0000", "W")
    assert float(rmb.dest_range) == pytest.approx(inverse["s12"] / 1852, rel=5e-3)
    assert float(rmb.dest_velocity) == pytest.approx(
        2.0 * math.cos(math.radians(5.0 - inverse["azi1"])) / KNOT_MPS, abs=0.02
    )


def test_track_mode_steers_left_right_of_the_line_and_arrives() -> None:
    (xte, *_) = autopilot_sentences(_status(cross_track_m=-10.0, lon_deg=-2.999), MISSION)
    assert pynmea2.parse(xte).correction_dir == "L"
    near = autopilot_sentences(_status(lat_deg=47.0498, lon_deg=-3.0), MISSION)
    assert pynmea2.parse(near[1]).arr_circle_entered == "A"
    passed = autopilot_sentences(_status(lat_deg=47.051, lon_deg=-3.0), MISSION)
    assert pynmea2.parse(passed[1]).perp_passed == "A"
    second = autopilot_sentences(_status(leg_index=1, lat_deg=47.05, lon_deg=-2.95), MISSION)
    apb = pynmea2.parse(second[1])
    assert apb.dest_waypoint_id == "WP2"
    assert 85.0 < float(apb.bearing_to_dest) < 95.0  # eastbound leg
    assert autopilot_sentences(_status(leg_index=2, mode="done"), MISSION) == []


@pytest.mark.parametrize("mode", ["anchor", "hold", "done"])
def test_not_following_the_line_marks_the_sentences_invalid(mode: str) -> None:
    for line in autopilot_sentences(_status(mode=mode), MISSION):
        assert pynmea2.parse(line, check=True).data[0] == "V"


def test_actuator_sentence_round_trip_and_failsafe() -> None:
    line = actuator_sentence(-0.3, 0.7854, "follow")
    assert line.startswith("$PSFLC,-0.3000,0.7854,follow*")
    assert parse_actuator(line) == (-0.3, 0.7854, "follow")
    assert pynmea2.parse(line, check=True).data[1:] == ["-0.3000", "0.7854", "follow"]  # the checksum agrees
    assert parse_actuator(FAILSAFE_SENTENCE) == (0.0, round(math.pi / 2, 4), "failsafe")
    assert parse_actuator(actuator_sentence(9.0, -1.0, "hold"))[:2] == (round(math.pi / 2, 4), 0.0)  # clamped
    with pytest.raises(ValueError, match="mode"):
        actuator_sentence(0.0, 0.0, "sideways")
    with pytest.raises(ValueError, match="nan"):
        actuator_sentence(float("nan"), 0.0, "follow")
    with pytest.raises(NmeaError):
        parse_actuator("$PSFLC,abc,0,follow*" + f"{pynmea2.NMEASentence.checksum('PSFLC,abc,0,follow'):02X}")


@given(st.floats(0.0, 4e9))
def test_utc_fields_match_datetime(t: float) -> None:
    hms, date = utc_fields(t)
    d = dt.datetime.fromtimestamp(t, tz=dt.UTC)
    assert date == d.strftime("%d%m%y")
    assert hms[:4] == d.strftime("%H%M")
    assert float(hms[4:]) == pytest.approx(d.second + d.microsecond / 1e6, abs=0.006) or hms[4:] == "60.00"


angles = st.floats(0.0, 359.99)


@given(
    lat=st.floats(-80.0, 80.0),
    lon=st.floats(-179.9, 179.9),
    heading=angles,
    cog=angles,
    sog=st.floats(0.0, 10.0),
    wind_from=angles,
    wind_speed=st.floats(0.5, 30.0),
)
def test_instrument_sentences_decode_back_to_the_frame(
    lat: float, lon: float, heading: float, cog: float, sog: float, wind_from: float, wind_speed: float
) -> None:
    """What the simulator plays, the bridge's assembler decodes back (to the sentences' resolution)."""
    lines = instrument_sentences(
        t_s=1_700_000_000.0,
        lat_deg=lat,
        lon_deg=lon,
        heading_deg=heading,
        cog_deg=cog,
        sog_mps=sog,
        wind_from_deg=wind_from,
        wind_speed_mps=wind_speed,
    )
    for line in lines:
        pynmea2.parse(line, check=True)
    a = InstrumentAssembler()
    for line in lines:
        assert a.feed_line(line, 0.0) is None
    frame = a.frame("b1", 0.0, 0.0).frame
    assert frame is not None
    assert frame.lat_deg == pytest.approx(lat, abs=1e-6)
    assert frame.lon_deg == pytest.approx(lon, abs=1e-6)
    assert abs((frame.heading_deg - heading + 180) % 360 - 180) < 0.006
    assert frame.sog_mps == pytest.approx(sog, abs=1e-3)
    assert frame.wind_speed_mps == pytest.approx(wind_speed, abs=0.02)
    assert abs((frame.wind_from_deg - wind_from + 180) % 360 - 180) < 0.1 + 2.0 / wind_speed


def test_sim_nmea_out_option_and_frame_sentences() -> None:
    import argparse

    from common.messages import SensorFrame, encode
    from services.sim.nmea_out import frame_sentences, nmea_out_arg

    assert nmea_out_arg("vaimos=127.0.0.1:10111") == ("vaimos", "127.0.0.1", 10111)
    for bad in ("vaimos", "=h:1", "v=h:0", "v=h:port"):
        with pytest.raises(argparse.ArgumentTypeError):
            nmea_out_arg(bad)
    frame = SensorFrame(
        boat_id="vaimos",
        t=12.5,
        lat_deg=48.25,
        lon_deg=-4.95,
        heading_deg=90.0,
        wind_from_deg=0.0,
        wind_speed_mps=5.0,
        sog_mps=2.0,
        cog_deg=95.0,
    )
    rmc, hdt, mwv = (pynmea2.parse(s, check=True) for s in frame_sentences(encode(frame)))
    assert (rmc.timestamp.second, rmc.datestamp.year) == (12, 1970)  # simulation time counted from the epoch
    assert float(hdt.heading) == 90.0
    assert mwv.reference == "R"
    # A northerly on a boat heading east at 2 m/s: the apparent wind comes from forward of the beam, to port.
    assert 270.0 < float(mwv.wind_angle) < 360.0
