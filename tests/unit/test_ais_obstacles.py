"""Aids to navigation (type 21) and SAR aircraft (type 9) as contacts of the traffic engine: boats must be
proven clear of them, and are, when they are far enough (the boxes are neither missing nor infinite)."""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import pyais
import pytest

from common.geodesy import lonlat_from_enu
from common.messages import BoatStatus, Mission, Waypoint
from common.traffic import EngineParams, TrafficEngine

ORIGIN = (math.radians(-4.95), math.radians(48.25))
T = 100.0  # the engine's time: the boat's status, the AIS time stamps (second 40) and reception


def _latlon(east_m: float, north_m: float) -> tuple[float, float]:
    lon, lat = lonlat_from_enu(ORIGIN, np.array([east_m, north_m]))
    return math.degrees(float(lat)), math.degrees(float(lon))


def _engine(**params: Any) -> TrafficEngine:
    """One boat at the origin, 4 m/s East along a 3 km line, a northerly (a beam reach). Every contact is fed
    before the first cycle: no heard window (EngineParams.heard_s, tested in test_traffic_tight.py)."""
    params.setdefault("heard_s", 0.0)
    eng = TrafficEngine(EngineParams(**params))
    lat, lon = _latlon(0.0, 0.0)
    status = BoatStatus(
        boat_id="b1",
        mmsi=227900001,
        t=T,
        lat_deg=lat,
        lon_deg=lon,
        heading_deg=90.0,
        sog_mps=4.0,
        cog_deg=90.0,
        mode="follow",
        leg_index=0,
        cross_track_m=0.0,
        tack=1,
        anchor_until=None,
    )
    assert eng.on_status(status) == ""
    wps = tuple(Waypoint(lat_deg=_latlon(*p)[0], lon_deg=_latlon(*p)[1]) for p in ((0.0, 0.0), (3000.0, 0.0)))
    eng.on_mission(Mission(boat_id="b1", mission_id="m1", waypoints=wps))
    eng.on_wind("b1", T, 0.0, 5.0)
    return eng


def _line(east_m: float, north_m: float, **fields: Any) -> str:
    lat, lon = _latlon(east_m, north_m)
    (line,) = pyais.encode_dict(
        {"lat": lat, "lon": lon, "second": int(T) % 60, **fields}, talker_id="AI", sentence_type="VDM"
    )
    return line


def _aid(east_m: float, north_m: float, **fields: Any) -> str:
    base = {"msg_type": 21, "mmsi": 992271001, "aid_type": 13, "accuracy": True, "off_position": False}
    return _line(east_m, north_m, **{**base, **fields})


def _sar(east_m: float, north_m: float, speed_kn: float, course_deg: float) -> str:
    return _line(east_m, north_m, msg_type=9, mmsi=111227001, alt=150, speed=speed_kn, course=course_deg)


def _threats(eng: TrafficEngine, *lines: str) -> tuple[int, ...]:
    for line in lines:
        assert eng.ingest_nmea_line(line, T + 1.0)
    (v,) = eng.cycle(T).verdicts
    if not v.threats:
        assert v.action == "normal"
        assert v.proven_safe
    return v.threats


def test_a_beacon_on_our_line_is_a_threat_and_one_off_it_is_not() -> None:
    assert _threats(_engine(), _aid(1500.0, 0.0)) == (992271001,)
    assert _threats(_engine(), _aid(1500.0, 1500.0)) == ()


def test_the_aid_s_dimensions_are_its_hull() -> None:
    # 600 m North of our line: clear of a beacon (no dimensions: 14 m), not of a structure whose far end is
    # 500 m South of its antenna (our boat's across-track spread over 10 minutes covers the rest).
    small = _aid(1500.0, 600.0, aid_type=13)
    assert _threats(_engine(), small) == ()
    big = _aid(1500.0, 600.0, aid_type=3, to_bow=500, to_stern=10, to_port=10, to_starboard=10)
    assert _threats(_engine(), big) == (992271001,)


def test_a_floating_aid_swings_and_drifts_when_off_position() -> None:
    # 600 m North of our line: clear of a buoy swinging 100 m on its chain, not of one adrift at 6.5 m/s.
    on = _aid(1500.0, 600.0, aid_type=25)
    assert _threats(_engine(), on) == ()
    adrift = _aid(1500.0, 600.0, aid_type=25, off_position=True)
    assert _threats(_engine(), adrift) == (992271001,)
    # A virtual aid never drifts (there is nothing there to drift).
    assert _threats(_engine(), _aid(1500.0, 600.0, aid_type=25, off_position=True, virtual_aid=True)) == ()


@pytest.mark.parametrize(
    ("east_m", "speed_kn", "course", "threat"),
    [
        (20_000.0, 120, 270.0, True),  # 20 km East, 120 kn: within reach in any direction
        (20_000.0, 120, 90.0, True),  # flying away now, but an aircraft turns within a minute
        (-60_000.0, 120, 90.0, False),  # 60 km West: 120 kn covers 37 km in 10 minutes
        (-60_000.0, 1022, 90.0, True),  # "1022 kn or more": from farther than the engine's 25 km reach
    ],
)
def test_a_sar_aircraft_is_a_contact_at_its_speed(east_m: float, speed_kn: int, course: float, threat: bool) -> None:
    got = _threats(_engine(), _sar(east_m, 0.0, speed_kn, course))
    assert got == ((111227001,) if threat else ())
