"""Signal K deltas (pure; time passed in): the boat's own data in, the fleet and its contacts out.

Signal K (https://signalk.org, specification v1) carries a vessel's data as **deltas**, JSON objects
``{"context": "vessels.<urn>", "updates": [{"timestamp": ..., "values": [{"path": ..., "value": ...}]}]}``,
in SI units with angles in radians. A server's WebSocket stream (``/signalk/v1/stream?subscribe=self``) first
sends a hello ``{"name": ..., "version": ..., "self": "vessels.<urn>"}``, then deltas.

In (:class:`DeltaReader`): each delta becomes readings of :mod:`common.nmea0183.instruments`, so that the
bridge's one assembler (fields' freshness, the stale rule, apparent to true wind with the boat's velocity) makes
the SensorFrames exactly as from NMEA 0183. Paths used and their readings:

=============================================================  ===============================================
``navigation.position`` ``{latitude, longitude}`` (degrees)      Position
``navigation.courseOverGroundTrue`` (rad) + ``speedOverGround``  Course (a speed alone: Course without a course)
``navigation.headingTrue`` (rad)                                 Heading
``navigation.headingMagnetic`` (rad)                             MagneticHeading (corrected for deviation)
``navigation.magneticVariation`` (rad, East > 0)                 Variation
``environment.wind.angleApparent`` (rad, -pi..pi, starboard > 0)  Wind R (apparent, relative to the bow)
  + ``speedApparent`` (m/s)
``environment.wind.angleTrueGround`` + ``speedOverGround``        Wind T (true over ground, relative to the bow)
``environment.wind.angleTrueWater`` + ``speedTrue``               Wind T (true through water, if no ground one)
``environment.wind.directionTrue`` (rad, "from") + ``speedTrue``  WindDirection
=============================================================  ===============================================

A reading made of two paths (a course and a speed, an angle and a speed) needs both: they usually arrive in the
same delta (one NMEA sentence on the server's side), otherwise the other half is used when it is at most
``pair_max_age_s`` old. A ``null`` value is "not available": that half is forgotten and the field ages, as void
NMEA data does. Readings are dated on reception (the caller's ``now_s``), not by the delta's ``timestamp``:
the stale rule is on the bridge's own monotonic clock, whatever the server's clock says.

Out (:func:`status_delta`, :func:`contact_delta`): a BoatStatus or a Contact as a delta for a chart plotter, with
the context ``vessels.urn:mrn:imo:mmsi:<mmsi>`` when the vessel has an MMSI, else
``vessels.urn:mrn:signalk:uuid:<uuid>`` with a UUID derived from the boat id (:func:`boat_uuid`: the same boat
is the same vessel after a restart).
"""

from __future__ import annotations

import json
import math
import uuid
from dataclasses import dataclass, field
from datetime import UTC, datetime
from typing import Any, Final

from common.frames import wrap_360
from common.messages import MAX_SPEED_MPS, MAX_WIND_MPS, BoatStatus, Contact
from common.nmea0183.instruments import (
    Course,
    Heading,
    MagneticHeading,
    Position,
    Reading,
    Variation,
    Wind,
    WindDirection,
)

__all__ = [
    "BOAT_UUID_NAMESPACE",
    "MAX_DELTA_BYTES",
    "DeltaReader",
    "DeltaResult",
    "boat_uuid",
    "contact_delta",
    "iso_timestamp",
    "status_delta",
    "vessel_context",
]

#: Deltas longer than this are refused (a self subscription's deltas are a few hundred bytes).
MAX_DELTA_BYTES: Final = 1 << 20
#: Namespace of :func:`boat_uuid` (a UUID5 of this name: fixed forever, so a boat keeps its vessel URN).
BOAT_UUID_NAMESPACE: Final = uuid.uuid5(uuid.NAMESPACE_URL, "https://sailfleet.invalid/signalk/boat")
_TWO_PI: Final = 2.0 * math.pi


@dataclass(frozen=True, slots=True)
class DeltaResult:
    """What one message gave: readings, the reasons of values refused (bad input), whether it was ignored."""

    readings: tuple[Reading, ...] = ()
    bad: tuple[str, ...] = ()
    ignored: bool = False


class _BadValueError(ValueError):
    pass


def _number(path: str, value: object) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise _BadValueError(f"{path}: expected a number, got {type(value).__name__}")
    out = float(value)
    if not math.isfinite(out):
        raise _BadValueError(f"{path}: not finite")
    return out


def _angle_deg(path: str, value: object) -> float:
    """Radians in [-2 pi, 2 pi] (Signal K sends [0, 2 pi) or (-pi, pi]) to compass degrees in [0, 360)."""
    rad = _number(path, value)
    if not -_TWO_PI <= rad <= _TWO_PI:
        raise _BadValueError(f"{path}: {rad!r} rad out of [-2 pi, 2 pi]")
    return wrap_360(math.degrees(rad))


def _signed_deg(path: str, value: object) -> float:
    rad = _number(path, value)
    if not -math.pi <= rad <= math.pi:
        raise _BadValueError(f"{path}: {rad!r} rad out of [-pi, pi]")
    return math.degrees(rad)


def _speed(path: str, value: object, limit: float) -> float:
    mps = _number(path, value)
    if not 0.0 <= mps <= limit:
        raise _BadValueError(f"{path}: {mps!r} m/s out of [0, {limit:g}]")
    return mps


def _position(path: str, value: object) -> Position:
    if not isinstance(value, dict):
        raise _BadValueError(f"{path}: expected an object {{latitude, longitude}}, got {type(value).__name__}")
    lat = _number(f"{path}.latitude", value.get("latitude"))
    lon = _number(f"{path}.longitude", value.get("longitude"))
    if not -90.0 <= lat <= 90.0:
        raise _BadValueError(f"{path}.latitude: {lat!r} out of [-90, 90]")
    if not -180.0 <= lon <= 180.0:
        raise _BadValueError(f"{path}.longitude: {lon!r} out of [-180, 180]")
    return Position(lat, lon)


# Paths that are halves of a pair: path -> (converter).
_HALVES: Final = {
    "navigation.courseOverGroundTrue": _angle_deg,
    "navigation.speedOverGround": lambda p, v: _speed(p, v, MAX_SPEED_MPS),
    "environment.wind.angleApparent": _angle_deg,
    "environment.wind.speedApparent": lambda p, v: _speed(p, v, MAX_WIND_MPS),
    "environment.wind.angleTrueGround": _angle_deg,
    "environment.wind.speedOverGround": lambda p, v: _speed(p, v, MAX_WIND_MPS),
    "environment.wind.angleTrueWater": _angle_deg,
    "environment.wind.speedTrue": lambda p, v: _speed(p, v, MAX_WIND_MPS),
    "environment.wind.directionTrue": _angle_deg,
}
_SINGLES: Final = ("navigation.position", "navigation.headingTrue", "navigation.headingMagnetic")
_VARIATION: Final = "navigation.magneticVariation"
#: The paths this reader uses.
PATHS: Final = (*_SINGLES, _VARIATION, *_HALVES)


@dataclass
class DeltaReader:
    """Signal K messages of one vessel (the server's ``self``) -> readings. Never raises.

    Args:
        pair_max_age_s: how old the other half of a pair (course and speed, angle and speed) may be.
    """

    pair_max_age_s: float = 2.0
    #: The vessel's context, from the server's hello (``vessels.urn:...``); None until then.
    self_context: str | None = None
    _halves: dict[str, tuple[float, float]] = field(default_factory=dict, init=False, repr=False)

    def feed_text(self, text: str | bytes, now_s: float) -> DeltaResult:
        """One WebSocket message received at ``now_s`` (the caller's monotonic seconds)."""
        if len(text) > MAX_DELTA_BYTES:
            return DeltaResult(bad=(f"message longer than {MAX_DELTA_BYTES} bytes",))
        try:
            obj = json.loads(text)
        except (ValueError, RecursionError) as exc:
            return DeltaResult(bad=(f"not JSON: {str(exc)[:80]}",))
        return self.feed(obj, now_s)

    def _ours(self, context: object) -> bool:
        if context is None or context == "vessels.self":
            return True
        if self.self_context is None:
            # Before the hello: a self subscription sends only the vessel's own deltas.
            return isinstance(context, str) and context.startswith("vessels.")
        return context == self.self_context

    def feed(self, obj: object, now_s: float) -> DeltaResult:
        """One decoded JSON message received at ``now_s``."""
        if not isinstance(obj, dict):
            return DeltaResult(bad=(f"expected a JSON object, got {type(obj).__name__}",))
        if "updates" not in obj:
            own = obj.get("self")
            if isinstance(own, str) and "version" in obj:  # the hello
                self.self_context = own if own.startswith("vessels.") else f"vessels.{own}"
                return DeltaResult()
            if "requestId" in obj or "errorMessage" in obj or "state" in obj:
                return DeltaResult(ignored=True)  # a reply to a request of another client: not data
            return DeltaResult(bad=("neither a hello nor a delta (no 'updates')",))
        updates, context = obj.get("updates"), obj.get("context")
        if context is not None and not isinstance(context, str):
            return DeltaResult(bad=(f"context: expected a string, got {type(context).__name__}",))
        if not isinstance(updates, list):
            return DeltaResult(bad=(f"updates: expected a list, got {type(updates).__name__}",))
        if not self._ours(context):
            return DeltaResult(ignored=True)
        out: list[Reading] = []
        bad: list[str] = []
        for update in updates:
            if not isinstance(update, dict):
                bad.append(f"update: expected an object, got {type(update).__name__}")
                continue
            values = update.get("values", [])
            if not isinstance(values, list):
                bad.append(f"values: expected a list, got {type(values).__name__}")
                continue
            changed: set[str] = set()
            for item in values:
                if not isinstance(item, dict) or not isinstance(item.get("path"), str):
                    bad.append("value: expected an object with a string 'path'")
                    continue
                path, value = item["path"], item.get("value")
                try:
                    reading = self._value(path, value, now_s, changed)
                except _BadValueError as exc:
                    bad.append(str(exc))
                    continue
                if reading is not None:
                    out.append(reading)
            out.extend(self._pairs(changed, now_s))
        return DeltaResult(tuple(out), tuple(bad))

    def _value(self, path: str, value: object, now_s: float, changed: set[str]) -> Reading | None:
        if path in _HALVES:
            if value is None:
                self._halves.pop(path, None)
            else:
                # Converted before it counts as changed: a refused half must not re-date the other, older one.
                self._halves[path] = (_HALVES[path](path, value), now_s)
            changed.add(path)
            return None
        if value is None:
            return None
        if path == "navigation.position":
            return _position(path, value)
        if path == "navigation.headingTrue":
            return Heading(_angle_deg(path, value))
        if path == "navigation.headingMagnetic":
            return MagneticHeading(_angle_deg(path, value), None, None)
        if path == _VARIATION:
            return Variation(_signed_deg(path, value))
        return None

    def _half(self, path: str, now_s: float) -> float | None:
        entry = self._halves.get(path)
        if entry is None or abs(now_s - entry[1]) > self.pair_max_age_s:
            return None
        return entry[0]

    def _pairs(self, changed: set[str], now_s: float) -> list[Reading]:
        out: list[Reading] = []
        if changed & {"navigation.courseOverGroundTrue", "navigation.speedOverGround"}:
            sog = self._half("navigation.speedOverGround", now_s)
            if sog is not None:
                out.append(Course(self._half("navigation.courseOverGroundTrue", now_s), sog))
        pairs = (
            ("environment.wind.angleApparent", "environment.wind.speedApparent", "R"),
            ("environment.wind.angleTrueGround", "environment.wind.speedOverGround", "T"),
        )
        for angle_path, speed_path, reference in pairs:
            if changed & {angle_path, speed_path}:
                angle, speed = self._half(angle_path, now_s), self._half(speed_path, now_s)
                if angle is not None and speed is not None:
                    out.append(Wind(angle, reference, speed))
        water = ("environment.wind.angleTrueWater", "environment.wind.speedTrue")
        if changed & set(water) and self._half("environment.wind.angleTrueGround", now_s) is None:
            angle, speed = self._half(water[0], now_s), self._half(water[1], now_s)
            if angle is not None and speed is not None:
                out.append(Wind(angle, "T", speed))
        if changed & {"environment.wind.directionTrue", "environment.wind.speedTrue"}:
            direction = self._half("environment.wind.directionTrue", now_s)
            speed = self._half("environment.wind.speedTrue", now_s)
            if direction is not None and speed is not None:
                out.append(WindDirection(direction, speed))
        return out


# -- out ------------------------------------------------------------------------------------------------------
def boat_uuid(boat_id: str) -> str:
    """A UUID fixed by the boat id (UUID5 in :data:`BOAT_UUID_NAMESPACE`)."""
    return str(uuid.uuid5(BOAT_UUID_NAMESPACE, boat_id))


def vessel_context(mmsi: int | None, boat_id: str | None = None) -> str:
    """``vessels.urn:mrn:imo:mmsi:<mmsi>``, else ``vessels.urn:mrn:signalk:uuid:<boat_uuid(boat_id)>``."""
    if mmsi is not None:
        return f"vessels.urn:mrn:imo:mmsi:{mmsi:09d}"
    if boat_id is None:
        raise ValueError("a vessel needs an MMSI or a boat id")
    return f"vessels.urn:mrn:signalk:uuid:{boat_uuid(boat_id)}"


def iso_timestamp(unix_s: float) -> str:
    """UNIX seconds as Signal K's timestamp (ISO 8601, UTC, milliseconds)."""
    stamp = datetime.fromtimestamp(unix_s, UTC)
    return stamp.strftime("%Y-%m-%dT%H:%M:%S.") + f"{stamp.microsecond // 1000:03d}Z"


def _delta(context: str, unix_s: float, values: list[dict[str, Any]], source: str) -> dict[str, Any]:
    return {
        "context": context,
        "updates": [{"source": {"label": source}, "timestamp": iso_timestamp(unix_s), "values": values}],
    }


def _motion(lat_deg: float, lon_deg: float, cog_deg: float | None, sog_mps: float | None) -> list[dict[str, Any]]:
    values: list[dict[str, Any]] = [
        {"path": "navigation.position", "value": {"latitude": lat_deg, "longitude": lon_deg}}
    ]
    if cog_deg is not None:
        values.append({"path": "navigation.courseOverGroundTrue", "value": math.radians(cog_deg)})
    if sog_mps is not None:
        values.append({"path": "navigation.speedOverGround", "value": sog_mps})
    return values


def status_delta(status: BoatStatus, unix_s: float, source: str = "sailfleet") -> dict[str, Any]:
    """A fleet boat as a vessel: position, course and speed over ground, true heading, name (its id), MMSI.

    ``unix_s``: the UNIX time of the status (the delta's timestamp; a status's ``t`` may be a simulation time).
    """
    values = _motion(status.lat_deg, status.lon_deg, status.cog_deg, status.sog_mps)
    values.append({"path": "navigation.headingTrue", "value": math.radians(status.heading_deg)})
    identity: dict[str, Any] = {"name": status.boat_id}
    if status.mmsi is not None:
        identity["mmsi"] = f"{status.mmsi:09d}"
    values.append({"path": "", "value": identity})
    return _delta(vessel_context(status.mmsi, status.boat_id), unix_s, values, source)


def contact_delta(contact: Contact, unix_s: float, source: str = "sailfleet.traffic") -> dict[str, Any]:
    """An AIS contact as a vessel; ``unix_s`` the snapshot's UNIX time (the fix is ``age_s`` older)."""
    values = _motion(contact.lat_deg, contact.lon_deg, contact.cog_deg, contact.sog_mps)
    values.append({"path": "", "value": {"mmsi": f"{contact.mmsi:09d}"}})
    return _delta(vessel_context(contact.mmsi), unix_s - contact.age_s, values, source)
