"""Scenario files: the boats, their missions, the wind, the noise and the AIS traffic of a simulation.

Scenarios are TOML (``deploy/scenarios/*.toml``); :func:`parse_scenario` takes the text (this module does no
I/O) and returns a validated, frozen :class:`Scenario`, or raises :class:`common.errors.ConfigError` whose
message names the key that is wrong (``boats[2].waypoints[0].lat_deg: ...``).

Points are given either geodetically (``{lat_deg, lon_deg}``) or as offsets from the scenario's origin in
metres (``{east_m, north_m}``); both are wire conventions (degrees, compass courses, wind "from").
"""

from __future__ import annotations

import math
import re
import tomllib
from typing import Annotated, Literal, Self

from pydantic import BaseModel, ConfigDict, Discriminator, Field, Tag, ValidationError, model_validator

from common.errors import ConfigError
from common.frames import latlon_deg_to_lonlat_rad, lonlat_rad_to_latlon_deg
from common.geodesy import lonlat_from_enu
from common.keys import ID_PATTERN
from common.limits import SEED_MAX
from common.messages import Mission, Waypoint

__all__ = [
    "AisSettings",
    "BoatSpec",
    "GeoPoint",
    "NoiseSettings",
    "OffsetPoint",
    "Point",
    "Scenario",
    "StartPose",
    "TrafficSpec",
    "WindSettings",
    "mission_from_scenario",
    "parse_scenario",
]

Mmsi = Annotated[int, Field(ge=100_000_000, le=999_999_999)]
Course = Annotated[float, Field(ge=0.0, lt=360.0)]


class _Model(BaseModel):
    # Scenario files are written by people: reject unknown keys so that a typo ("corridor" for "corridor_m")
    # is reported instead of silently ignored.
    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False)


class GeoPoint(_Model):
    """A point given in WGS84 degrees."""

    lat_deg: Annotated[float, Field(ge=-90.0, le=90.0)]
    lon_deg: Annotated[float, Field(ge=-180.0, le=180.0)]


class OffsetPoint(_Model):
    """A point given in metres East and North of the scenario's origin (local tangent plane)."""

    east_m: Annotated[float, Field(ge=-1e6, le=1e6)]
    north_m: Annotated[float, Field(ge=-1e6, le=1e6)]


def _point_kind(value: object) -> str:
    # A callable discriminator keeps error messages about the form the user meant, not about both forms.
    if isinstance(value, dict):
        return "offset" if ("east_m" in value or "north_m" in value) else "geo"
    return "offset" if isinstance(value, OffsetPoint) else "geo"


Point = Annotated[
    Annotated[GeoPoint, Tag("geo")] | Annotated[OffsetPoint, Tag("offset")],
    Discriminator(_point_kind),
]


class StartPose(_Model):
    """Where and how a boat starts: a point, a compass heading (degrees) and a speed (m/s)."""

    at: Point
    heading_deg: Course = 0.0
    speed_mps: Annotated[float, Field(ge=0.0, le=20.0)] = 0.0


class BoatSpec(_Model):
    """One boat of the fleet: identity, start, mission (waypoints followed leg by leg) and size."""

    id: Annotated[str, Field(pattern=ID_PATTERN)]  # a key chunk of boat/{id}/...: common.keys.check_id's rule
    mmsi: Mmsi | None = None
    start: StartPose
    waypoints: Annotated[tuple[Point, ...], Field(min_length=2, max_length=1000)]
    corridor_m: Annotated[float, Field(gt=0.0, le=10_000.0)] = 50.0
    length_m: Annotated[float, Field(gt=0.0, le=100.0)] = 3.65  # Vaimos is 3.65 m long
    beam_m: Annotated[float, Field(gt=0.0, le=30.0)] = 1.0


class TrafficSpec(_Model):
    """A background vessel on a straight course at constant speed, reported over AIS."""

    mmsi: Mmsi
    name: Annotated[str, Field(max_length=20)] = ""
    start: Point
    cog_deg: Course
    sog_mps: Annotated[float, Field(ge=0.0, le=50.0)]
    ais_class: Literal["A", "B"] = "A"
    length_m: Annotated[float, Field(gt=0.0, le=500.0)] = 20.0
    beam_m: Annotated[float, Field(gt=0.0, le=80.0)] = 6.0


class WindSettings(_Model):
    """Mean true wind (direction it comes from, degrees; speed m/s) and its variability."""

    from_deg: Course
    speed_mps: Annotated[float, Field(ge=0.0, le=40.0)]
    gust_sigma_mps: Annotated[float, Field(ge=0.0, le=20.0)] = 0.0
    gust_tau_s: Annotated[float, Field(gt=0.0)] = 30.0
    direction_sigma_deg: Annotated[float, Field(ge=0.0, le=90.0)] = 0.0
    direction_tau_s: Annotated[float, Field(gt=0.0)] = 600.0


class NoiseSettings(_Model):
    """Sensor noise standard deviations; zero means exact readings."""

    gps_sigma_m: Annotated[float, Field(ge=0.0, le=100.0)] = 0.0
    compass_sigma_deg: Annotated[float, Field(ge=0.0, le=45.0)] = 0.0
    vane_sigma_deg: Annotated[float, Field(ge=0.0, le=90.0)] = 0.0


class AisSettings(_Model):
    """How often the simulator emits AIS sentences, in seconds of simulation time."""

    fleet_position_period_s: Annotated[float, Field(gt=0.0)] = 30.0  # class B at sea: every 30 s
    fleet_static_period_s: Annotated[float, Field(gt=0.0)] = 360.0  # static data every 6 min
    traffic_position_period_s: Annotated[float, Field(gt=0.0)] = 10.0  # class A under way: 2-10 s
    traffic_static_period_s: Annotated[float, Field(gt=0.0)] = 360.0
    udp_target: Annotated[str | None, Field(pattern=r"^[A-Za-z0-9_.:-]+:[0-9]{1,5}$")] = None


class Scenario(_Model):
    """A whole simulation. ``origin`` anchors the local frame and the ``{east_m, north_m}`` points."""

    name: Annotated[str, Field(min_length=1, max_length=100)]
    description: str = ""
    origin: GeoPoint
    duration_s: Annotated[float, Field(gt=0.0, le=30 * 86_400.0)] = 3600.0
    sensor_rate_hz: Annotated[float, Field(gt=0.0, le=100.0)] = 10.0
    seed: Annotated[int, Field(ge=0, le=SEED_MAX)] = 0
    wind: WindSettings
    noise: NoiseSettings = NoiseSettings()
    ais: AisSettings = AisSettings()
    boats: Annotated[tuple[BoatSpec, ...], Field(min_length=1, max_length=100_000)]
    traffic: tuple[TrafficSpec, ...] = ()

    @model_validator(mode="after")
    def _unique_identities(self) -> Self:
        ids = [b.id for b in self.boats]
        dup = {i for i in ids if ids.count(i) > 1} if len(set(ids)) != len(ids) else set()
        if dup:
            raise ValueError(f"boat ids must be unique, repeated: {sorted(dup)}")
        mmsis = [b.mmsi for b in self.boats if b.mmsi is not None] + [t.mmsi for t in self.traffic]
        if len(set(mmsis)) != len(mmsis):
            repeated = sorted({m for m in mmsis if mmsis.count(m) > 1})
            raise ValueError(f"MMSIs must be unique across boats and traffic, repeated: {repeated}")
        return self


def _location(loc: tuple[int | str, ...]) -> str:
    out = ""
    for part in loc:
        out += f"[{part}]" if isinstance(part, int) else (f".{part}" if out else str(part))
    return out or "(top level)"


def parse_scenario(text: str, *, source: str = "<scenario>") -> Scenario:
    """Parse and validate a scenario from TOML text.

    Args:
        text: the TOML document.
        source: a name for messages (usually the file path).

    Raises:
        ConfigError: for a TOML syntax error (with its line) or any invalid value; the message names the
            source and the key, e.g. ``demo.toml: boats[1].waypoints: ...``.
    """
    try:
        raw = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"{source}: not valid TOML: {exc}") from None
    try:
        scenario = Scenario.model_validate(raw)
    except ValidationError as exc:
        problems = "; ".join(f"{_location(err['loc'])}: {err['msg']}" for err in exc.errors()[:10])
        raise ConfigError(f"{source}: {problems}") from None
    if not math.isfinite(scenario.duration_s):
        raise ConfigError(f"{source}: duration_s must be finite")
    return scenario


def _safe_chunk(text: str) -> str:
    return re.sub(r"[^A-Za-z0-9_.:-]", "_", text) or "_"


def mission_from_scenario(scenario: Scenario, boat_id: str) -> tuple[Mission, int | None]:
    """The mission (and MMSI) of ``boat_id`` in a scenario; offset points are converted around its origin.

    Offsets ``{east_m, north_m}`` are azimuthal-equidistant coordinates around the scenario's origin
    (:func:`common.geodesy.lonlat_from_enu`). The mission id is ``scenario.<name>.<id>``: the same file gives
    the same id, so restarting with it never resets a mission in progress.

    Raises:
        ConfigError: if the scenario has no boat ``boat_id`` or its mission fails the wire schema.
    """
    spec = next((b for b in scenario.boats if b.id == boat_id), None)
    if spec is None:
        known = ", ".join(b.id for b in scenario.boats[:20])
        raise ConfigError(f"scenario {scenario.name!r} has no boat {boat_id!r} (boats: {known})")
    origin = latlon_deg_to_lonlat_rad(scenario.origin.lat_deg, scenario.origin.lon_deg)
    waypoints: list[Waypoint] = []
    for point in spec.waypoints:
        if isinstance(point, GeoPoint):
            waypoints.append(Waypoint(lat_deg=point.lat_deg, lon_deg=point.lon_deg))
        else:
            lonlat = lonlat_from_enu(origin, (point.east_m, point.north_m))
            lat, lon = lonlat_rad_to_latlon_deg(float(lonlat[0]), float(lonlat[1]))
            waypoints.append(Waypoint(lat_deg=lat, lon_deg=lon))
    mission_id = f"scenario.{_safe_chunk(scenario.name)}.{boat_id}"[:128]
    try:
        mission = Mission(
            boat_id=boat_id, mission_id=mission_id, waypoints=tuple(waypoints), corridor_m=spec.corridor_m
        )
    except ValueError as exc:
        raise ConfigError(f"scenario {scenario.name!r}, boat {boat_id!r}: {exc}") from None
    return mission, spec.mmsi
