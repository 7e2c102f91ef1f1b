"""Sentences the bridge writes: track-mode autopilot (XTE, APB, RMB), the actuator board's PSFLC, instruments.

Autopilot (NMEA 0183 v4.11 field layouts), for the leg ``leg_index`` of the mission, from waypoint
``WP<i>`` (origin) to ``WP<i+1>`` (destination), with the boat at its status position:

- ``$GPXTE,A,A,<|e| nm>,<L|R steer>,N,<mode>``
- ``$GPAPB,A,A,<|e| nm>,<L|R steer>,N,<arrival circle A/V>,<perpendicular passed A/V>,<bearing origin->dest>,T,
  <dest id>,<bearing position->dest>,T,<heading to steer>,T,<mode>``
- ``$GPRMB,A,<|e| nm>,<L|R steer>,<origin id>,<dest id>,<dest lat>,N|S,<dest lon>,E|W,<range nm>,<bearing T>,
  <closing speed kn>,<arrival A/V>,<mode>``

``e`` is the boat's cross-track error (BoatStatus ``cross_track_m``, > 0 when the boat is left of the line),
so the steer direction is R when ``e > 0``. Bearings are great-circle initial courses in degrees true
(:func:`common.geodesy.course_rad`); the heading to steer is the bearing to the destination (a pilot in track mode
steers its own heading from XTE; this field is for pilots that only follow a heading). Arrival: within the
mission's corridor half-width ``r`` of the destination, or past the line through it perpendicular to the leg.
When the boat is not following its line (mode anchor, hold, done) every status field is ``V`` (data not valid):
a pilot in track mode must not keep steering a line the boat has left; it alarms and the actuator board (or the
crew) takes over.

Actuator board, proprietary (manufacturer code ``SFL``, sentence ``C``)::

    $PSFLC,<rudder_rad>,<sail_max_rad>,<mode>*hh

rudder in radians, > 0 turns the boat clockwise (docs/contract.md §1), 4 decimals, in [-pi/2, pi/2]; sail_max the
mainsheet limit in [0, pi/2]; mode an ActuatorCommand mode, or ``failsafe`` for :data:`FAILSAFE_SENTENCE`
(rudder 0, sail eased to pi/2), which the bridge sends when no command came for its watchdog time.
"""

from __future__ import annotations

import math
from typing import Final, NamedTuple

from common.errors import DegenerateLineError, InvalidArgumentError
from common.frames import latlon_deg_to_lonlat_rad, theta_to_compass_deg, wrap_360
from common.geodesy import course_rad, distance_m, remaining_m
from common.messages import BoatStatus, Mission
from common.nmea0183.framing import Failure, InstrumentError, encode_sentence, split_sentence
from common.nmea0183.instruments import KNOT_MPS
from common.nmea0183.wind import apparent_wind
from common.validate import finite_float

__all__ = [
    "ACTUATOR_ADDRESS",
    "FAILSAFE_MODE",
    "FAILSAFE_SENTENCE",
    "METRES_PER_NM",
    "ActuatorSentence",
    "actuator_sentence",
    "autopilot_sentences",
    "instrument_sentences",
    "parse_actuator",
    "utc_fields",
]

METRES_PER_NM: Final = 1852.0
ACTUATOR_ADDRESS: Final = "PSFLC"
FAILSAFE_MODE: Final = "failsafe"
_MODES: Final = ("follow", "anchor", "hold", "done", "evade", FAILSAFE_MODE)


def _fmt_lat(lat_deg: float) -> tuple[str, str]:
    a = abs(lat_deg)
    d = int(a)
    m = (a - d) * 60.0
    if round(m, 4) >= 60.0:
        d, m = d + 1, 0.0
    return f"{d:02d}{m:07.4f}", "N" if lat_deg >= 0 else "S"


def _fmt_lon(lon_deg: float) -> tuple[str, str]:
    a = abs(lon_deg)
    d = int(a)
    m = (a - d) * 60.0
    if round(m, 4) >= 60.0:
        d, m = d + 1, 0.0
    return f"{d:03d}{m:07.4f}", "E" if lon_deg >= 0 else "W"


def _deg(x: float, spec: str = "05.1f") -> str:
    # Wrapped first, then formatted: 359.96 printed at one decimal would read 360.0, which is 000.0.
    out = format(wrap_360(x), spec)
    return format(0.0, spec) if float(out) >= 360.0 else out


def _bearing_deg(p: tuple[float, float], q: tuple[float, float], fallback: float) -> float:
    try:
        return float(theta_to_compass_deg(course_rad(p, q)))
    except DegenerateLineError:
        return fallback


def autopilot_sentences(status: BoatStatus, mission: Mission, *, talker: str = "GP") -> list[str]:
    """XTE, APB and RMB for the boat's current leg (see the module docstring); [] when no leg is left."""
    i = status.leg_index
    if i + 1 >= len(mission.waypoints):
        return []
    a_wp, b_wp = mission.waypoints[i], mission.waypoints[i + 1]
    a = latlon_deg_to_lonlat_rad(a_wp.lat_deg, a_wp.lon_deg)
    b = latlon_deg_to_lonlat_rad(b_wp.lat_deg, b_wp.lon_deg)
    m = latlon_deg_to_lonlat_rad(status.lat_deg, status.lon_deg)
    valid = "A" if status.mode == "follow" else "V"
    xte_nm = f"{min(abs(status.cross_track_m) / METRES_PER_NM, 999.99):.3f}"
    steer = "R" if status.cross_track_m > 0 else "L"
    leg_bearing = _bearing_deg(a, b, status.cog_deg)
    to_dest = _bearing_deg(m, b, leg_bearing)
    range_m = distance_m(m, b)
    passed = remaining_m(m, a, b) <= 0.0
    arrived = "A" if range_m <= mission.corridor_m or passed else "V"
    closing_kn = status.sog_mps * math.cos(math.radians(status.cog_deg - to_dest)) / KNOT_MPS
    origin, dest = f"WP{i}", f"WP{i + 1}"
    lat, ns = _fmt_lat(b_wp.lat_deg)
    lon, ew = _fmt_lon(b_wp.lon_deg)
    mode = "A" if valid == "A" else "N"
    return [
        encode_sentence(f"{talker}XTE", [valid, valid, xte_nm, steer, "N", mode]),
        encode_sentence(
            f"{talker}APB",
            [
                valid,
                valid,
                xte_nm,
                steer,
                "N",
                arrived,
                "A" if passed else "V",
                _deg(leg_bearing),
                "T",
                dest,
                _deg(to_dest),
                "T",
                _deg(to_dest),
                "T",
                mode,
            ],
        ),
        encode_sentence(
            f"{talker}RMB",
            [
                valid,
                xte_nm,
                steer,
                origin,
                dest,
                lat,
                ns,
                lon,
                ew,
                f"{min(range_m / METRES_PER_NM, 9999.9):.3f}",
                _deg(to_dest),
                f"{closing_kn:.2f}",
                arrived,
                mode,
            ],
        ),
    ]


def actuator_sentence(rudder_rad: float, sail_max_rad: float, mode: str) -> str:
    """``$PSFLC,<rudder_rad>,<sail_max_rad>,<mode>*hh`` (values clamped to their ranges, 4 decimals).

    Raises:
        InvalidArgumentError: naming the argument, for a non-finite value or an unknown mode.
    """
    rudder = max(-math.pi / 2, min(math.pi / 2, finite_float("rudder_rad", rudder_rad)))
    sail = max(0.0, min(math.pi / 2, finite_float("sail_max_rad", sail_max_rad)))
    if mode not in _MODES:
        raise InvalidArgumentError("mode", f"must be one of {', '.join(_MODES)}, got {mode!r}")
    return encode_sentence(ACTUATOR_ADDRESS, [f"{rudder:.4f}", f"{sail:.4f}", mode])


#: Sent when no command came within the watchdog time: rudder centred, sheet eased (the boat slows and drifts
#: downwind instead of sailing on with a stale helm). The board must apply the same on its own timeout.
FAILSAFE_SENTENCE: Final = actuator_sentence(0.0, math.pi / 2, FAILSAFE_MODE)


class ActuatorSentence(NamedTuple):
    rudder_rad: float
    sail_max_rad: float
    mode: str


def parse_actuator(line: bytes | str) -> ActuatorSentence:
    """Decode a ``$PSFLC`` sentence (what the actuator board does). Raises InstrumentError."""
    s = split_sentence(line)
    if s.address != ACTUATOR_ADDRESS or len(s.fields) != 3:
        raise InstrumentError(Failure.IGNORED, f"{s.address} is not a 3-field {ACTUATOR_ADDRESS}")
    try:
        rudder, sail = float(s.fields[0]), float(s.fields[1])
    except ValueError:
        raise InstrumentError(Failure.BAD_FIELD, f"{s.address} rudder or sail: {s.fields[:2]!r}") from None
    if not (abs(rudder) <= math.pi / 2 + 1e-4 and -1e-9 <= sail <= math.pi / 2 + 1e-4) or s.fields[2] not in _MODES:
        raise InstrumentError(Failure.BAD_FIELD, f"{s.address} out of range: {s.fields!r}")
    return ActuatorSentence(rudder, sail, s.fields[2])


def utc_fields(t_s: float) -> tuple[str, str]:
    """hhmmss.ss and ddmmyy of a UNIX time (proleptic Gregorian, no leap seconds)."""
    days, sec = divmod(t_s, 86_400.0)
    h, rest = divmod(sec, 3600.0)
    mi, s = divmod(rest, 60.0)
    # Civil date from days since 1970-01-01 (Howard Hinnant's days_from_civil inverse).
    z = int(days) + 719_468
    era = z // 146_097
    doe = z - era * 146_097
    yoe = (doe - doe // 1460 + doe // 36_524 - doe // 146_096) // 365
    doy = doe - (365 * yoe + yoe // 4 - yoe // 100)
    mp = (5 * doy + 2) // 153
    d = doy - (153 * mp + 2) // 5 + 1
    month = mp + 3 if mp < 10 else mp - 9
    year = yoe + era * 400 + (1 if month <= 2 else 0)
    return f"{int(h):02d}{int(mi):02d}{s:05.2f}", f"{d:02d}{month:02d}{year % 100:02d}"


def instrument_sentences(
    *,
    t_s: float,
    lat_deg: float,
    lon_deg: float,
    heading_deg: float,
    cog_deg: float,
    sog_mps: float,
    wind_from_deg: float,
    wind_speed_mps: float,
) -> list[str]:
    """What a boat's instruments would send for this state: ``$GPRMC`` (position, SOG, COG at UNIX time ``t_s``),
    ``$HEHDT`` (true heading) and ``$WIMWV`` with reference R (the apparent wind a masthead unit would read,
    :func:`common.nmea0183.wind.apparent_wind`, in knots). The simulator plays a boat's instruments with it."""
    hms, date = utc_fields(t_s)
    lat, ns = _fmt_lat(lat_deg)
    lon, ew = _fmt_lon(lon_deg)
    awa, aws = apparent_wind(wind_from_deg, wind_speed_mps, heading_deg, cog_deg, sog_mps)
    return [
        encode_sentence(
            "GPRMC",
            [hms, "A", lat, ns, lon, ew, f"{sog_mps / KNOT_MPS:.3f}", _deg(cog_deg, ".2f"), date, "", "", "A"],
        ),
        encode_sentence("HEHDT", [_deg(heading_deg, ".2f"), "T"]),
        encode_sentence("WIMWV", [_deg(awa, ".2f"), "R", f"{aws / KNOT_MPS:.3f}", "N", "A"]),
    ]
