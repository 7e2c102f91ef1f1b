"""A boat's NMEA 0183 instruments -> readings -> one consistent SensorFrame (pure; time passed in).

Sentences used (field layouts per NMEA 0183 v4.11; any talker id):

=======  =========================================================  ===========================================
RMC      time, status A/V, lat, N/S, lon, E/W, SOG kn, COG T, date,  position, velocity, magnetic variation
         variation, E/W[, mode]
GGA      time, lat, N/S, lon, E/W, quality (0 = no fix), ...          position
VTG      COG T, T, COG M, M, SOG kn, N, SOG km/h, K[, mode]           velocity (mode N = not valid)
HDT      heading, T                                                   true heading
HDG      sensor heading, deviation, E/W, variation, E/W               magnetic heading with its corrections
HDM      heading, M                                                   magnetic heading (deviation corrected)
MWV      angle, R/T, speed, K/M/N/S, status A/V                       wind relative to the bow: R apparent, T true
MWD      dir T, T, dir M, M, speed kn, N, speed m/s, M                true wind direction ("from") and speed
=======  =========================================================  ===========================================

Conversions to the wire conventions (docs/contract.md §1): speeds knots -> m/s (1 kn = 1852/3600 m/s), km/h and mph
likewise; true heading = magnetic + variation (East positive), and a compass sensor's reading (HDG) first gets its
deviation (East positive): ``true = sensor + deviation + variation``; wind "from" in degrees true.

:class:`InstrumentAssembler` merges the readings of every talker: it keeps each field's latest value with the
time it was received (``now_s``, the caller's monotonic clock), and :meth:`InstrumentAssembler.frame` builds a
SensorFrame only when every field is fresh (age <= its maximum age). Field by field, the source used is:

- position: the latest RMC or GGA fix; velocity: the latest RMC or VTG;
- heading: HDT when fresh; otherwise HDG (with its deviation, and its variation or the latest RMC's or the
  configured one), otherwise HDM with a variation; a magnetic heading without any variation is not used;
- wind: the apparent wind (MWV R) turned into true wind with the boat's velocity over ground
  (:func:`common.nmea0183.wind.true_wind`) when fresh, since it is what the controller's wind model means;
  otherwise MWD; otherwise MWV T (its angle is relative to the bow, so it needs the heading).

Failures are never raised by the assembler: :meth:`InstrumentAssembler.feed_line` returns the
:class:`~common.nmea0183.framing.Failure` (or None) and counts it in :attr:`InstrumentAssembler.stats`.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Final

from pydantic import ValidationError

from common.errors import InvalidArgumentError, MessageError
from common.frames import wrap_360
from common.messages import MAX_SPEED_MPS, MAX_WIND_MPS, SensorFrame
from common.nmea0183.framing import Failure, InstrumentError, Sentence, split_sentence
from common.nmea0183.wind import true_wind
from common.validate import positive

__all__ = [
    "DEFAULT_MAX_AGE_S",
    "FIELDS",
    "KNOT_MPS",
    "Course",
    "FrameResult",
    "Heading",
    "InstrumentAssembler",
    "MagneticHeading",
    "Position",
    "Reading",
    "Variation",
    "Wind",
    "WindDirection",
    "readings",
]

KNOT_MPS: Final = 1852.0 / 3600.0
_SPEED_UNITS: Final = {"N": KNOT_MPS, "M": 1.0, "K": 1000.0 / 3600.0, "S": 1609.344 / 3600.0}
#: The fields a SensorFrame needs; each must be fresh for a frame to be published.
FIELDS: Final = ("position", "velocity", "heading", "wind")
#: Default maximum age of every field (seconds): the boat service's stale-sensor timeout (``--sensor-timeout-s``),
#: so that a 1 Hz GPS may miss one fix without stopping the frames.
DEFAULT_MAX_AGE_S: Final = 2.0
#: How long a magnetic variation from an RMC or HDG stays usable (seconds): it changes over years, but a
#: receiver that stops sending it may have lost its almanac.
VARIATION_MAX_AGE_S: Final = 3600.0


@dataclass(frozen=True, slots=True)
class Position:
    lat_deg: float
    lon_deg: float


@dataclass(frozen=True, slots=True)
class Course:
    """Velocity over ground; ``cog_deg`` None when the receiver sends no course (at rest)."""

    cog_deg: float | None
    sog_mps: float


@dataclass(frozen=True, slots=True)
class Heading:
    """True heading (HDT)."""

    heading_deg: float


@dataclass(frozen=True, slots=True)
class MagneticHeading:
    """A magnetic heading: ``deviation_deg`` None for HDM (already corrected); ``variation_deg`` None if not sent."""

    heading_deg: float
    deviation_deg: float | None
    variation_deg: float | None


@dataclass(frozen=True, slots=True)
class Variation:
    """Magnetic variation (East positive) from an RMC."""

    variation_deg: float


@dataclass(frozen=True, slots=True)
class Wind:
    """MWV: angle clockwise from the bow; ``reference`` ``"R"`` (apparent) or ``"T"`` (true, relative to the bow)."""

    angle_deg: float
    reference: str
    speed_mps: float


@dataclass(frozen=True, slots=True)
class WindDirection:
    """MWD: the true wind's direction (from, degrees true) and speed."""

    from_deg: float
    speed_mps: float


Reading = Position | Course | Heading | MagneticHeading | Variation | Wind | WindDirection


# -- fields --------------------------------------------------------------------------------------------------
def _field(s: Sentence, i: int) -> str:
    return s.fields[i] if i < len(s.fields) else ""


def _bad(s: Sentence, what: str, value: str) -> InstrumentError:
    return InstrumentError(Failure.BAD_FIELD, f"{s.address} {what}: {value[:20]!r}")


def _void(s: Sentence, why: str) -> InstrumentError:
    return InstrumentError(Failure.VOID, f"{s.address}: {why}")


def _number(s: Sentence, i: int, what: str) -> float | None:
    text = _field(s, i)
    if text == "":
        return None
    try:
        value = float(text)
    except ValueError:
        raise _bad(s, what, text) from None
    if not math.isfinite(value) or "_" in text or text.strip() != text:
        raise _bad(s, what, text)
    return value


def _angle(s: Sentence, i: int, what: str) -> float | None:
    value = _number(s, i, what)
    if value is None:
        return None
    if not 0.0 <= value <= 360.0:
        raise _bad(s, what, _field(s, i))
    return 0.0 if value == 360.0 else value


def _speed(s: Sentence, i: int, unit: str, what: str, limit: float) -> float | None:
    value = _number(s, i, what)
    if value is None:
        return None
    factor = _SPEED_UNITS.get(unit)
    if factor is None:
        raise _bad(s, f"{what} unit", unit)
    mps = value * factor
    if not 0.0 <= mps <= limit:
        raise _bad(s, what, _field(s, i))
    return mps


def _signed(s: Sentence, i: int, what: str, east: str = "E", west: str = "W") -> float | None:
    value = _number(s, i, what)
    if value is None:
        return None
    hemi = _field(s, i + 1)
    if hemi not in (east, west) or not 0.0 <= value <= 180.0:
        raise _bad(s, what, f"{_field(s, i)},{hemi}")
    return value if hemi == east else -value


def _coordinate(s: Sentence, i: int, degree_digits: int, what: str) -> float | None:
    """``ddmm.mmmm`` (latitude, 2 degree digits) or ``dddmm.mmmm`` (longitude, 3) followed by the hemisphere."""
    text, hemi = _field(s, i), _field(s, i + 1)
    if text == "" and hemi == "":
        return None
    head = text.split(".", 1)[0]
    if len(head) < degree_digits + 2 or not head.isdigit():
        raise _bad(s, what, f"{text},{hemi}")
    degrees = int(head[:-2])
    minutes = _number(s, i, what)
    assert minutes is not None  # text is not empty
    minutes -= degrees * 100
    limit, pos, neg = (90, "N", "S") if degree_digits == 2 else (180, "E", "W")
    if not 0.0 <= minutes < 60.0 or hemi not in (pos, neg):
        raise _bad(s, what, f"{text},{hemi}")
    value = degrees + minutes / 60.0
    if value > limit:
        raise _bad(s, what, f"{text},{hemi}")
    return value if hemi == pos else -value


def _position(s: Sentence, i: int) -> Position | None:
    lat = _coordinate(s, i, 2, "latitude")
    lon = _coordinate(s, i + 2, 3, "longitude")
    if lat is None or lon is None:
        return None
    return Position(lat, lon)


# -- sentences -----------------------------------------------------------------------------------------------
def _rmc(s: Sentence) -> list[Reading]:
    status = _field(s, 1)
    if status not in ("A", "V"):
        raise _bad(s, "status", status)
    out: list[Reading] = []
    var = _signed(s, 9, "variation")
    if var is not None:
        out.append(Variation(var))
    if status == "V" or _field(s, 11) == "N":
        if out:
            return out
        raise _void(s, "status V (no fix)")
    pos = _position(s, 2)
    if pos is None:
        raise _void(s, "empty position")
    out.append(pos)
    sog = _speed(s, 6, "N", "speed over ground", MAX_SPEED_MPS)
    if sog is not None:
        out.append(Course(_angle(s, 7, "course over ground"), sog))
    return out


def _gga(s: Sentence) -> list[Reading]:
    quality = _field(s, 5)
    if quality in ("", "0"):
        raise _void(s, "fix quality 0 (no fix)")
    if not quality.isdigit():
        raise _bad(s, "fix quality", quality)
    pos = _position(s, 1)
    if pos is None:
        raise _void(s, "empty position")
    return [pos]


def _vtg(s: Sentence) -> list[Reading]:
    if _field(s, 8) == "N":
        raise _void(s, "mode N (not valid)")
    sog = _speed(s, 4, "N", "speed over ground", MAX_SPEED_MPS)
    if sog is None:
        sog = _speed(s, 6, "K", "speed over ground", MAX_SPEED_MPS)
    if sog is None:
        raise _void(s, "no speed")
    return [Course(_angle(s, 0, "course over ground"), sog)]


def _hdt(s: Sentence) -> list[Reading]:
    heading = _angle(s, 0, "heading")
    if heading is None:
        raise _void(s, "empty heading")
    return [Heading(heading)]


def _hdg(s: Sentence) -> list[Reading]:
    heading = _angle(s, 0, "heading")
    if heading is None:
        raise _void(s, "empty heading")
    return [MagneticHeading(heading, _signed(s, 1, "deviation"), _signed(s, 3, "variation"))]


def _hdm(s: Sentence) -> list[Reading]:
    heading = _angle(s, 0, "heading")
    if heading is None:
        raise _void(s, "empty heading")
    return [MagneticHeading(heading, None, None)]


def _mwv(s: Sentence) -> list[Reading]:
    reference, status = _field(s, 1), _field(s, 4)
    if reference not in ("R", "T"):
        raise _bad(s, "reference", reference)
    if status != "A":
        raise _void(s, f"status {status!r}")
    angle = _angle(s, 0, "wind angle")
    speed = _speed(s, 2, _field(s, 3), "wind speed", MAX_WIND_MPS)
    if angle is None or speed is None:
        raise _void(s, "empty wind")
    return [Wind(angle, reference, speed)]


def _mwd(s: Sentence) -> list[Reading]:
    direction = _angle(s, 0, "wind direction")
    # Knots first: both are sent to 0.1, and 0.1 kn is the finer step.
    speed = _speed(s, 4, "N", "wind speed", MAX_WIND_MPS)
    if speed is None:
        speed = _speed(s, 6, "M", "wind speed", MAX_WIND_MPS)
    if direction is None or speed is None:
        raise _void(s, "empty true wind direction or speed")
    return [WindDirection(direction, speed)]


_DECODERS = {"RMC": _rmc, "GGA": _gga, "VTG": _vtg, "HDT": _hdt, "HDG": _hdg, "HDM": _hdm, "MWV": _mwv, "MWD": _mwd}


def readings(line: bytes | str) -> list[Reading]:
    """The readings of one sentence (at least one).

    Raises:
        InstrumentError: its ``failure`` says why no reading came out (bad checksum, framing or field; void data;
        a sentence not used here), the text names the sentence and field.
    """
    s = split_sentence(line)
    decoder = _DECODERS.get(s.formatter) if s.talker != "P" else None
    if decoder is None:
        raise InstrumentError(Failure.IGNORED, f"{s.address} not used")
    return decoder(s)


# -- assembly -----------------------------------------------------------------------------------------------
@dataclass(frozen=True, slots=True)
class FrameResult:
    """What :meth:`InstrumentAssembler.frame` found: a frame, or the fields that were stale or missing."""

    frame: SensorFrame | None
    stale: tuple[str, ...]
    wind_source: str | None = None


@dataclass
class InstrumentAssembler:
    """Latest value and reception time of every reading; frames built when every field is fresh.

    Args:
        max_age_s: per field of :data:`FIELDS`, the oldest reading (seconds) still used; missing keys default
            to :data:`DEFAULT_MAX_AGE_S`.
        variation_deg: magnetic variation (East positive) to use when no instrument sends one, or None.

    Raises:
        InvalidArgumentError: naming ``max_age_s[FIELD]`` for an unknown field or an age that is not a finite
            number > 0.
    """

    max_age_s: Mapping[str, float] = field(default_factory=dict)
    variation_deg: float | None = None
    #: Lines by outcome: ``used``, or a :class:`~common.nmea0183.framing.Failure` value.
    stats: dict[str, int] = field(default_factory=dict, init=False)
    _latest: dict[str, tuple[Reading, float]] = field(default_factory=dict, init=False, repr=False)

    def __post_init__(self) -> None:
        ages = dict.fromkeys(FIELDS, DEFAULT_MAX_AGE_S)
        for name, age in self.max_age_s.items():
            if name not in FIELDS:
                raise InvalidArgumentError(f"max_age_s[{name!r}]", f"not a field; the fields are {', '.join(FIELDS)}")
            ages[name] = positive(f"max_age_s[{name!r}]", age)
        self._ages = ages

    def feed_line(self, line: bytes | str, now_s: float) -> InstrumentError | None:
        """Take one line received at ``now_s``; return why it gave nothing (never raises), None if used."""
        try:
            found = readings(line)
        except InstrumentError as exc:
            self.stats[exc.failure.value] = self.stats.get(exc.failure.value, 0) + 1
            return exc
        for reading in found:
            self.feed(reading, now_s)
        self.stats["used"] = self.stats.get("used", 0) + 1
        return None

    def feed(self, reading: Reading, now_s: float) -> None:
        """Store a reading received at ``now_s`` (seconds, the caller's monotonic clock)."""
        key = type(reading).__name__
        if isinstance(reading, Wind):
            key = f"Wind{reading.reference}"
        self._latest[key] = (reading, now_s)

    def _fresh(self, key: str, max_age_s: float, now_s: float) -> Reading | None:
        entry = self._latest.get(key)
        # A reading stamped after now_s is fresh: the reader thread may stamp one between the caller's clock
        # reading and this call.
        if entry is None or now_s - entry[1] > max_age_s:
            return None
        return entry[0]

    def _variation(self, own: float | None, now_s: float) -> float | None:
        if own is not None:
            return own
        rmc = self._fresh("Variation", VARIATION_MAX_AGE_S, now_s)
        if isinstance(rmc, Variation):
            return rmc.variation_deg
        return self.variation_deg

    def heading_deg(self, now_s: float) -> float | None:
        """The true heading known at ``now_s`` (HDT, else HDG/HDM corrected), or None."""
        age = self._ages["heading"]
        hdt = self._fresh("Heading", age, now_s)
        if isinstance(hdt, Heading):
            return hdt.heading_deg
        mag = self._fresh("MagneticHeading", age, now_s)
        if not isinstance(mag, MagneticHeading):
            return None
        var = self._variation(mag.variation_deg, now_s)
        if var is None:
            return None
        return wrap_360(mag.heading_deg + (mag.deviation_deg or 0.0) + var)

    def frame(self, boat_id: str, now_s: float, t: float) -> FrameResult:
        """A SensorFrame of ``boat_id`` at time ``t`` (seconds, the frame's time base) if every field is fresh at
        ``now_s`` (the clock of :meth:`feed`); otherwise the stale or missing fields, in :data:`FIELDS` order.

        Raises:
            MessageError: ``boat_id`` is not a valid id of the wire schema (the caller checks it once, at start).
        """
        stale: list[str] = []
        pos = self._fresh("Position", self._ages["position"], now_s)
        course = self._fresh("Course", self._ages["velocity"], now_s)
        heading = self.heading_deg(now_s)
        if not isinstance(pos, Position):
            stale.append("position")
        if not isinstance(course, Course):
            stale.append("velocity")
        if heading is None:
            stale.append("heading")
        wind: tuple[float, float] | None = None
        source = None
        wind_age = self._ages["wind"]
        if heading is not None and isinstance(course, Course):
            cog = course.cog_deg if course.cog_deg is not None else heading
            apparent = self._fresh("WindR", wind_age, now_s)
            if isinstance(apparent, Wind):
                wind = true_wind(apparent.angle_deg, apparent.speed_mps, heading, cog, course.sog_mps)
                source = "MWV R"
        if wind is None:
            mwd = self._fresh("WindDirection", wind_age, now_s)
            if isinstance(mwd, WindDirection):
                wind, source = (mwd.from_deg, mwd.speed_mps), "MWD"
        if wind is None and heading is not None:
            rel = self._fresh("WindT", wind_age, now_s)
            if isinstance(rel, Wind):
                wind, source = (wrap_360(heading + rel.angle_deg), rel.speed_mps), "MWV T"
        if wind is None:
            stale.append("wind")
        if stale:
            return FrameResult(None, tuple(stale))
        assert isinstance(pos, Position)
        assert isinstance(course, Course)
        assert heading is not None
        assert wind is not None
        cog = course.cog_deg if course.cog_deg is not None else heading
        values = {
            "boat_id": boat_id,
            "t": float(t),
            "lat_deg": pos.lat_deg,
            "lon_deg": pos.lon_deg,
            "heading_deg": wrap_360(heading),
            "wind_from_deg": wrap_360(wind[0]),
            "wind_speed_mps": min(wind[1], MAX_WIND_MPS),
            "sog_mps": course.sog_mps,
            "cog_deg": wrap_360(cog),
        }
        # Validated although every value was range-checked when parsed: at 10 Hz the 5 us cost nothing, and a
        # combination the schema refuses must never reach the boat.
        try:
            frame = SensorFrame.model_validate(values)
        except ValidationError as exc:
            raise MessageError(f"SensorFrame from the instruments refused: {exc}") from None
        return FrameResult(frame, (), source)
