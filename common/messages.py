"""The wire schema: pydantic models of every message of docs/contract.md §4, and their one encoder/decoder.

Every payload is compact UTF-8 JSON (``application/json``) of one of these models. Conventions are the
wire conventions of docs/contract.md §1 (degrees clockwise from true North in [0, 360), wind *from*, m/s, radians
for actuators, ``t`` in seconds); conversion to the paper's frame is defined in :mod:`common.frames`.

Rules shared by every model:

- ``"v": 1`` is the schema version. A payload without ``v`` is read as version 1 (older or hand-written
  senders); any other value is rejected, so a future ``v: 2`` sender is counted as bad input, not misread.
- Unknown fields are ignored (forward compatibility); missing required fields, wrong types, NaN, infinity and
  out-of-range values are rejected. Numbers are strict: ``"12.5"`` (a string) or ``true`` is not a number.
- Models are frozen (hashable, safe to share between threads).
- Time fields (``t``, ``anchor_until``, ``valid_until``, ``t0``) are seconds on the sender's clock (UNIX
  epoch, or simulation time) in [0, 1e11]: the upper bound catches milliseconds sent as seconds.

:func:`decode` turns bytes into a model or raises :class:`common.errors.MessageError` whose text names the
model and field, e.g. ``SensorFrame.lat_deg: must be <= 90 (got 91.5)``. :func:`encode` is its inverse:
``decode(type(m), encode(m)) == m`` for every valid model ``m``.

The contact box (:class:`ContactBox`) carries the uncertainty of a contact's straight-line trajectory
``m(t) = a * (t - t0) + b`` in a local flat frame (metres, x East, y North, tangent at ``origin``), in the
box layout of docs/contract.md §2: ``a_mps[k] = (lower, upper)`` of the velocity component k (0 East, 1 North) in
m/s, ``b_m[k] = (lower, upper)`` of the position component k at time ``t0``, in metres. Each box carries its
own frame origin and time base, so it can be read alone (the monitor draws it, a boat checks it against its
own box) without knowing how the traffic service chose its frames.
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from typing import Annotated, Any, ClassVar, Final, Literal, TypeVar

from pydantic import (
    BaseModel,
    BeforeValidator,
    ConfigDict,
    Field,
    StrictBool,
    StrictFloat,
    ValidationError,
    field_validator,
)
from pydantic import ValidationInfo as _ValidationInfo

from common.errors import MessageError
from common.keys import ID_PATTERN

__all__ = [
    "ACTIONS",
    "MAX_AIS_NAME_CHARS",
    "MAX_HEALTH_KINDS",
    "MAX_PAYLOAD_BYTES",
    "MAX_SNAPSHOT_BYTES",
    "MESSAGE_TYPES",
    "MODES",
    "SCHEMA_VERSION",
    "TIME_BASES",
    "TRUTH_MAX_BYTES",
    "ActuatorCommand",
    "BoatStatus",
    "Contact",
    "ContactBox",
    "ContactSnapshot",
    "EncounterEvent",
    "EncounterVessel",
    "Interval2",
    "Mission",
    "SafetyVerdict",
    "SensorFrame",
    "SimTruth",
    "TrafficHealth",
    "TruthBoat",
    "TruthTraffic",
    "Waypoint",
    "WireModel",
    "WirePart",
    "decode",
    "encode",
    "trusted",
    "trusted_contacts",
    "wire_ais_name",
]

SCHEMA_VERSION: Final = 1
#: Largest payload :func:`decode` reads for most messages (bytes); a flood of huge payloads costs nothing.
MAX_PAYLOAD_BYTES: Final = 64 * 1024
#: ContactSnapshot may be larger: a busy harbour has hundreds of contacts of about 350 bytes each.
MAX_SNAPSHOT_BYTES: Final = 1024 * 1024

MAX_T_S: Final = 1e11
MAX_SPEED_MPS: Final = 60.0  # AIS reports at most 102.2 kn = 52.6 m/s; a sailboat far less
MAX_WIND_MPS: Final = 100.0  # beyond any recorded surface wind
MAX_CROSS_TRACK_M: Final = 2.0e7  # half the Earth's circumference
MAX_CORRIDOR_M: Final = 10_000.0
MAX_HORIZON_S: Final = 86_400.0
MAX_AGE_S: Final = 86_400.0
MAX_WAYPOINTS: Final = 1000
MAX_CONTACTS: Final = 2000
MAX_THREATS: Final = 2000
MAX_LEG_INDEX: Final = MAX_WAYPOINTS
MAX_BOX_SPEED_MPS: Final = 1000.0
MAX_BOX_POS_M: Final = 2.0e7
MMSI_MAX: Final = 999_999_999
MAX_HEALTH_KINDS: Final = 200  # counter kinds in a TrafficHealth (a service counts a few dozen)
MAX_FLEET: Final = 1_000_000

MODES: Final = ("follow", "anchor", "evade", "hold", "done")
ACTIONS: Final = ("normal", "anchor", "evade")

TIME_BASES: Final = ("observed", "wall")

#: "evade": sailing a proven evasive course (a verdict's ``evade_course_deg``); docs/contract.md §4.
Mode = Literal["follow", "anchor", "evade", "hold", "done"]
Action = Literal["normal", "anchor", "evade"]

# Strict scalars: JSON numbers only (ints are accepted as floats), never strings or booleans.
Time = Annotated[StrictFloat, Field(ge=0.0, le=MAX_T_S)]
LatDeg = Annotated[StrictFloat, Field(ge=-90.0, le=90.0)]
LonDeg = Annotated[StrictFloat, Field(ge=-180.0, le=180.0)]
CompassDeg = Annotated[StrictFloat, Field(ge=0.0, lt=360.0)]
SpeedMps = Annotated[StrictFloat, Field(ge=0.0, le=MAX_SPEED_MPS)]
WindMps = Annotated[StrictFloat, Field(ge=0.0, le=MAX_WIND_MPS)]
BoatId = Annotated[str, Field(strict=True, pattern=ID_PATTERN)]
Mmsi = Annotated[int, Field(strict=True, ge=1, le=MMSI_MAX)]
BoxSpeed = Annotated[StrictFloat, Field(ge=-MAX_BOX_SPEED_MPS, le=MAX_BOX_SPEED_MPS)]
BoxPos = Annotated[StrictFloat, Field(ge=-MAX_BOX_POS_M, le=MAX_BOX_POS_M)]


def _exact_int(value: object) -> object:
    # Literal[1] alone would accept true and 1.0 (lax mode); a version or tack is an exact JSON integer.
    if isinstance(value, bool) or not isinstance(value, int):
        raise ValueError(f"must be an integer, not {type(value).__name__}")
    return value


Version = Annotated[Literal[1], BeforeValidator(_exact_int)]
Tack = Annotated[Literal[-1, 1], BeforeValidator(_exact_int)]
#: ((lower_x, upper_x), (lower_y, upper_y)): docs/contract.md §2's (2, 2) box, row k = coordinate (0 East, 1 North).
Interval2 = tuple[tuple[float, float], tuple[float, float]]


class WirePart(BaseModel):
    """Base of every wire model: frozen, unknown fields ignored, NaN and infinity rejected."""

    model_config = ConfigDict(extra="ignore", frozen=True, allow_inf_nan=False)


class WireModel(WirePart):
    """Base of every top-level message: adds the schema version ``v`` and the payload size limit."""

    #: Largest accepted payload in bytes for this message type (see :func:`decode`).
    max_payload_bytes: ClassVar[int] = MAX_PAYLOAD_BYTES

    v: Version = 1


class SensorFrame(WireModel):
    """One reading of a boat's sensors: GPS fix, compass, wind vane and anemometer, GPS velocity."""

    boat_id: BoatId
    t: Time
    lat_deg: LatDeg
    lon_deg: LonDeg
    heading_deg: CompassDeg
    wind_from_deg: CompassDeg
    wind_speed_mps: WindMps
    sog_mps: SpeedMps
    cog_deg: CompassDeg


class ActuatorCommand(WireModel):
    """What a boat's controller asks of its actuators (docs/contract.md §1: rudder > 0 turns clockwise)."""

    boat_id: BoatId
    t: Time
    rudder_rad: Annotated[StrictFloat, Field(ge=-math.pi / 2, le=math.pi / 2)]
    sail_max_rad: Annotated[StrictFloat, Field(ge=0.0, le=math.pi / 2)]
    mode: Mode


class BoatStatus(WireModel):
    """A boat's state for the shore: position, motion, mission progress (``tack`` is the paper's q).

    ``wind_from_deg``, ``wind_speed_mps`` (optional, docs/contract.md §4, same ranges as :class:`SensorFrame`'s): the
    boat's own smoothed true wind at ``t``, so that the shore needs no sensor stream; a consumer uses them only
    when both are given.
    """

    boat_id: BoatId
    mmsi: Mmsi | None
    t: Time
    lat_deg: LatDeg
    lon_deg: LonDeg
    heading_deg: CompassDeg
    sog_mps: SpeedMps
    cog_deg: CompassDeg
    mode: Mode
    leg_index: Annotated[int, Field(strict=True, ge=0, le=MAX_LEG_INDEX)]
    cross_track_m: Annotated[StrictFloat, Field(ge=-MAX_CROSS_TRACK_M, le=MAX_CROSS_TRACK_M)]
    tack: Tack
    anchor_until: Time | None
    wind_from_deg: CompassDeg | None = None
    wind_speed_mps: WindMps | None = None


class Waypoint(WirePart):
    """A point of a mission, WGS84 degrees."""

    lat_deg: LatDeg
    lon_deg: LonDeg


class Mission(WireModel):
    """The line-following mission of one boat: legs between consecutive waypoints, corridor half-width r."""

    boat_id: BoatId
    mission_id: Annotated[str, Field(strict=True, pattern=r"^[A-Za-z0-9_][A-Za-z0-9_.:-]{0,127}$")]
    waypoints: Annotated[tuple[Waypoint, ...], Field(min_length=2, max_length=MAX_WAYPOINTS)]
    corridor_m: Annotated[StrictFloat, Field(gt=0.0, le=MAX_CORRIDOR_M)] = 50.0

    @field_validator("waypoints")
    @classmethod
    def _legs_have_length(cls, waypoints: tuple[Waypoint, ...]) -> tuple[Waypoint, ...]:
        # A leg whose ends coincide has no direction (common.errors.DegenerateLineError downstream).
        for i in range(1, len(waypoints)):
            p, q = waypoints[i - 1], waypoints[i]
            if abs(p.lat_deg - q.lat_deg) < 1e-9 and abs(p.lon_deg - q.lon_deg) < 1e-9:
                raise ValueError(f"waypoint {i} equals waypoint {i - 1} (a leg needs two distinct points)")
        return waypoints


class SafetyVerdict(WireModel):
    """The traffic service's verdict for one boat over ``horizon_s`` seconds from ``t``.

    ``evade_course_deg`` is given exactly when ``action == "evade"``; ``threats`` lists the MMSI of the
    contacts that could not be proven safe; the verdict must not be used after ``valid_until``.
    """

    boat_id: BoatId
    t: Time
    horizon_s: Annotated[StrictFloat, Field(gt=0.0, le=MAX_HORIZON_S)]
    proven_safe: StrictBool
    action: Action
    anchor_until: Time | None
    evade_course_deg: CompassDeg | None
    threats: Annotated[tuple[Mmsi, ...], Field(max_length=MAX_THREATS)]
    valid_until: Time

    @field_validator("evade_course_deg")
    @classmethod
    def _course_only_when_evading(cls, course: float | None, info: _ValidationInfo) -> float | None:
        action = info.data.get("action")
        if action is None:  # action itself failed validation; that error is reported instead
            return course
        if action == "evade" and course is None:
            raise ValueError('required when action is "evade"')
        if action != "evade" and course is not None:
            raise ValueError(f'must be null unless action is "evade" (action is "{action}")')
        return course

    @field_validator("valid_until")
    @classmethod
    def _valid_after_t(cls, valid_until: float, info: _ValidationInfo) -> float:
        t = info.data.get("t")
        if t is not None and valid_until < t:
            raise ValueError(f"must be >= t ({t!r})")
        return valid_until


class ContactBox(WirePart):
    """Uncertainty of a contact's trajectory m(t) = a (t - t0) + b in a local flat frame (see module doc).

    ``a_mps``/``b_m`` are ((lower_x, upper_x), (lower_y, upper_y)) with lower <= upper, x East, y North, in
    m/s and metres; the frame is tangent to the sphere at (``origin_lat_deg``, ``origin_lon_deg``).
    ``numpy.asarray(box.a_mps)`` is the (2, 2) array of docs/contract.md §2.
    """

    origin_lat_deg: LatDeg
    origin_lon_deg: LonDeg
    t0: Time
    a_mps: tuple[tuple[BoxSpeed, BoxSpeed], tuple[BoxSpeed, BoxSpeed]]
    b_m: tuple[tuple[BoxPos, BoxPos], tuple[BoxPos, BoxPos]]

    @field_validator("a_mps", "b_m")
    @classmethod
    def _ordered(cls, box: Interval2) -> Interval2:
        for k, (lo, hi) in enumerate(box):
            if lo > hi:
                raise ValueError(f"row {k} (0 East, 1 North): lower bound {lo!r} > upper bound {hi!r}")
        return box


#: AIS carries a vessel name in 20 six-bit characters (ITU-R M.1371, types 5 and 24A); an aid to navigation's
#: name (type 21) has up to 14 more in its extension.
MAX_AIS_NAME_CHARS: Final = 34


def _ais_name(value: object) -> object:
    # AIS pads a name with '@' (six-bit 0) and blanks; a name of padding only is no name.
    if isinstance(value, str):
        value = value.rstrip("@ ").strip()
        return value or None
    return value


def wire_ais_name(value: str | None) -> str | None:
    """``value`` as the wire's ``Contact.name`` takes it (padding stripped), or None when it cannot be one: what a
    decoder read from a malformed report must not make the snapshot that carries it fail."""
    if value is None:
        return None
    name = value.rstrip("@ ").strip()
    ok = 0 < len(name) <= MAX_AIS_NAME_CHARS and all(" " <= ch <= "~" for ch in name)
    return name if ok else None


#: Printable ASCII only: the AIS six-bit alphabet is a subset, and a page or a log shows it as it is.
AisName = Annotated[
    Annotated[str, Field(strict=True, max_length=MAX_AIS_NAME_CHARS, pattern=r"^[\x20-\x7e]+$")] | None,
    BeforeValidator(_ais_name),
]


class Contact(WirePart):
    """One AIS contact as the traffic service sees it; ``sog_mps``/``cog_deg`` are null when not reported.

    ``name`` is the vessel name of its static reports (types 5, 24A), null until one came: padding '@' and
    blanks stripped, printable ASCII, at most :data:`MAX_AIS_NAME_CHARS` characters.
    """

    mmsi: Mmsi
    lat_deg: LatDeg
    lon_deg: LonDeg
    sog_mps: SpeedMps | None
    cog_deg: CompassDeg | None
    age_s: Annotated[StrictFloat, Field(ge=0.0, le=MAX_AGE_S)]
    box: ContactBox
    # Left out of the encoding while unknown: a contact without a name encodes as its other fields only.
    name: Annotated[AisName, Field(exclude_if=lambda v: v is None)] = None


class ContactSnapshot(WireModel):
    """Every contact the traffic service tracks at time ``t``, with their uncertainty boxes."""

    max_payload_bytes: ClassVar[int] = MAX_SNAPSHOT_BYTES

    t: Time
    contacts: Annotated[tuple[Contact, ...], Field(max_length=MAX_CONTACTS)]


Count = Annotated[int, Field(strict=True, ge=0)]
FleetCount = Annotated[int, Field(strict=True, ge=0, le=MAX_FLEET)]


class TrafficHealth(WireModel):
    """How one traffic service is doing (an extension key, ``traffic/health/{service_id}``; docs/traffic.md §7).

    Published after every cycle and every few wall seconds between cycles, so that a service that stopped
    cycling is visible. ``t`` is its time base now (null before the first observation), ``wall_t`` the UNIX
    time of publication. ``boats`` are the known boats of its shard; ``boats_without_verdict`` those of them
    without a verdict valid at ``t``; ``boats_without_wind`` those of them with no wind known; ``contacts`` the
    AIS contacts tracked, ``stale_contacts`` those whose newest fix is older than a minute (boxed as any course
    at top speed). ``counters`` are its bad-input and failure counters by kind since start. Optional:
    ``last_cycle_delay_s``, time base seconds from the newest cycle's ``t`` to its publication, and
    ``late_cycles``, runs of a cycle whose verdicts came out later than half of ``reaction_s``, and
    ``reaction_s``, the reaction time the newest cycle's proofs assumed: at least the configured one, more on a
    fast time base (docs/traffic.md §2.3).
    """

    service_id: Annotated[str, Field(strict=True, pattern=ID_PATTERN)]
    t: Time | None
    wall_t: Time
    time_base: Literal["observed", "wall"]
    period_s: Annotated[StrictFloat, Field(gt=0.0, le=MAX_HORIZON_S)]
    cycles: Count
    failed_cycles: Count
    last_cycle_t: Time | None
    last_cycle_wall_t: Time | None
    last_cycle_ms: Annotated[StrictFloat, Field(ge=0.0)] | None
    boats: FleetCount
    boats_without_verdict: FleetCount
    boats_without_wind: FleetCount
    contacts: FleetCount
    stale_contacts: FleetCount
    counters: Annotated[dict[Annotated[str, Field(max_length=200)], Count], Field(max_length=MAX_HEALTH_KINDS)]
    # Optional (a reader of an older service gets the defaults; an older reader ignores them).
    late_cycles: Count = 0
    last_cycle_delay_s: Annotated[StrictFloat, Field(ge=0.0, le=MAX_T_S)] | None = None
    reaction_s: Annotated[StrictFloat, Field(ge=0.0, le=MAX_T_S)] | None = None


class EncounterVessel(WirePart):
    """One vessel of an encounter at its closest point of approach (docs/encounters.md).

    ``id`` is the boat id (``kind == "boat"``) or the MMSI as text (``"contact"``); the position is the
    reference point (GNSS antenna) at the CPA; ``bearing_deg`` is the other vessel's bearing relative to this
    one's bow (clockwise, 0 dead ahead) and ``other_passed`` where the other crossed this one's heading line
    (``ahead`` of the bow, ``astern``, or ``alongside``); both null without a known heading.
    """

    kind: Literal["boat", "contact"]
    id: BoatId
    name: Annotated[str, Field(strict=True, max_length=64)]
    mmsi: Mmsi | None
    lat_deg: LatDeg
    lon_deg: LonDeg
    sog_mps: Annotated[StrictFloat, Field(ge=0.0, le=MAX_BOX_SPEED_MPS)]
    cog_deg: CompassDeg | None
    heading_deg: CompassDeg | None
    bearing_deg: CompassDeg | None
    other_passed: Literal["ahead", "astern", "alongside"] | None


class EncounterEvent(WireModel):
    """The closest point of approach of one encounter (an extension key ``encounters/{source}``).

    ``source`` says who computed it: ``sim`` from the simulator's truth, ``traffic`` from AIS and statuses.
    ``t`` is when the event was emitted (the range had opened again, or the pair left ``encounter_m``: ``end``),
    ``t_cpa`` the time of the CPA, ``distance_m`` its distance between reference points, ``rank`` collision /
    near miss / encounter by the emitter's configured distances. ``a`` is always one of our boats.
    """

    source: Annotated[str, Field(strict=True, pattern=ID_PATTERN)]
    t: Time
    t_cpa: Time
    rank: Literal["collision", "near_miss", "encounter"]
    end: Literal["opened", "left", "lost", "ended"]
    distance_m: Annotated[StrictFloat, Field(ge=0.0, le=MAX_CROSS_TRACK_M)]
    relative_speed_mps: Annotated[StrictFloat, Field(ge=0.0, le=2 * MAX_BOX_SPEED_MPS)]
    a: EncounterVessel
    b: EncounterVessel


# -- the simulator's ground truth: an extension key for tests and tools (not docs/contract.md §4) ---------------
# Key: ``{prefix}/@v1/sim/truth`` (:meth:`common.keys.KeySpace.truth`), JSON (``application/json``), one
# :class:`SimTruth` per second of simulation time (every ``truth_period_s``). It is **not** part of docs/contract.md
# §4: only test harnesses, the bench and visualisers read it (e.g. the traffic-service tests check their safety
# verdicts against the real trajectories). Services that sail must never use it.
#
# Conventions are the wire conventions (docs/contract.md §1) plus the scenario's local frame: ``x_m``/``y_m`` are
# metres East/North of the scenario origin in its azimuthal-equidistant tangent plane (:func:`common.geodesy.
# enu_from_lonlat`), ``vx_mps``/``vy_mps`` the velocity over ground in that plane (the frame's grid axes);
# ``cog_deg``/``heading_deg`` are degrees clockwise from the *true* North at the vessel (corrected for the plane's
# meridian convergence). Boats report their exact state (no sensor noise) and the actuators applied; traffic vessels
# report their straight-line state.

#: Truth payloads grow with the fleet (about 330 bytes per boat): allow 100,000 boats.
TRUTH_MAX_BYTES: Final = 64 * 1024 * 1024


class _TruthVessel(WirePart):
    lat_deg: float
    lon_deg: float
    x_m: float
    y_m: float
    vx_mps: float
    vy_mps: float
    sog_mps: float
    cog_deg: CompassDeg
    heading_deg: CompassDeg


class TruthBoat(_TruthVessel):
    """A fleet boat: exact state, the actuators applied during the last tick and why."""

    boat_id: str
    mmsi: int | None
    speed_mps: float  # through the water, along the hull (the model's v)
    rudder_rad: float
    sail_max_rad: float
    command: Literal["fresh", "none", "stale"]


class TruthTraffic(_TruthVessel):
    """A background vessel on its straight course."""

    mmsi: int
    name: str


class SimTruth(WireModel):
    """Everything the simulator knows at simulation time ``t`` (seconds from the start of the run)."""

    max_payload_bytes: ClassVar[int] = TRUTH_MAX_BYTES

    t: StrictFloat
    origin_lat_deg: float
    origin_lon_deg: float
    wind_from_deg: CompassDeg
    wind_speed_mps: float
    boats: tuple[TruthBoat, ...]
    traffic: tuple[TruthTraffic, ...]


#: The top-level messages of docs/contract.md §4 (Waypoint, Contact and ContactBox only occur inside them).
MESSAGE_TYPES: Final = (SensorFrame, ActuatorCommand, BoatStatus, Mission, SafetyVerdict, ContactSnapshot)

M = TypeVar("M", bound=WireModel)
P = TypeVar("P", bound=WirePart)


def encode(model: WireModel) -> bytes:
    """Compact UTF-8 JSON of ``model`` (every field, ``v`` included); floats round-trip exactly."""
    return model.__pydantic_serializer__.to_json(model)


# The slots pydantic's BaseModel keeps every model's state in, set through their descriptors: BaseModel's
# __setattr__ refuses (the models are frozen), and the descriptors cost less than object.__setattr__ by name.
_set_dict = BaseModel.__dict__["__dict__"].__set__
_set_fields = BaseModel.__dict__["__pydantic_fields_set__"].__set__
_set_extra = BaseModel.__dict__["__pydantic_extra__"].__set__
_set_private = BaseModel.__dict__["__pydantic_private__"].__set__
_new = object.__new__  # BaseModel's (no model here defines __new__)


def trusted(model_type: type[P], values: dict[str, Any]) -> P:
    """A ``model_type`` (a message or a part of one) holding ``values`` as they are, without validation: for
    messages a service computed itself from validated inputs, on a per-frame path (a boat's command costs a
    third of its validated build: docs/benchmarks.md, "From the notes: the boat service"; the contact snapshot
    of the traffic cycle, 2,000 contacts, a tenth).

    ``values`` must name every field of the model (``v`` included) with a value that validation would keep
    unchanged: the caller guarantees it (tests check ``trusted(T, d) == T(**d)`` and the same encoding). It is
    what pydantic's ``model_construct`` does, without the defaults and aliases it looks up at every call.
    ``values`` becomes the model's own (not copied).
    """
    model = _new(model_type)
    _set_dict(model, values)
    _set_fields(model, set(values))
    _set_extra(model, None)
    _set_private(model, None)
    return model


_CONTACT_FIELDS: Final = frozenset(("mmsi", "lat_deg", "lon_deg", "sog_mps", "cog_deg", "age_s", "box", "name"))
_BOX_FIELDS: Final = frozenset(("origin_lat_deg", "origin_lon_deg", "t0", "a_mps", "b_m"))


def trusted_contacts(
    origin_lat_deg: float,
    origin_lon_deg: float,
    t0: float,
    rows: Iterable[tuple[int, float, float, float | None, float | None, float, Interval2, Interval2, str | None]],
) -> list[Contact]:
    """``trusted(Contact, ...)`` of every row ``(mmsi, lat_deg, lon_deg, sog_mps, cog_deg, age_s, a_mps, b_m,
    name)``, each with its ``trusted(ContactBox, ...)`` in the frame at ``origin_*`` and ``t0``: the same models
    (the same fields, the same caller's guarantee), a snapshot's thousands in one loop without a call each.

    The contacts share one fields-set (every field of a Contact), their boxes another: the models are frozen,
    so pydantic never adds to it (assignment raises first; a copy copies it), and it holds every field already.
    A set per model cost a fifth to a third of the loop's time."""
    new, set_dict, set_fields, set_extra, set_private = _new, _set_dict, _set_fields, _set_extra, _set_private
    contact_fields, box_fields = set(_CONTACT_FIELDS), set(_BOX_FIELDS)
    out: list[Contact] = []
    append = out.append
    for mmsi, lat, lon, sog, cog, age, a_mps, b_m, name in rows:
        box = new(ContactBox)
        set_dict(
            box,
            {"origin_lat_deg": origin_lat_deg, "origin_lon_deg": origin_lon_deg, "t0": t0, "a_mps": a_mps, "b_m": b_m},
        )
        set_fields(box, box_fields)
        set_extra(box, None)
        set_private(box, None)
        contact = new(Contact)
        set_dict(
            contact,
            {
                "mmsi": mmsi,
                "lat_deg": lat,
                "lon_deg": lon,
                "sog_mps": sog,
                "cog_deg": cog,
                "age_s": age,
                "box": box,
                "name": name,
            },
        )
        set_fields(contact, contact_fields)
        set_extra(contact, None)
        set_private(contact, None)
        append(contact)
    return out


def decode(model_type: type[M], payload: bytes | bytearray | memoryview | str) -> M:
    """Validate ``payload`` (UTF-8 JSON) as ``model_type``.

    Raises:
        MessageError: for an oversized payload (more than ``model_type.max_payload_bytes``), bytes that are
            not UTF-8 JSON, a payload that is not a JSON object, or any field that is missing, of the wrong
            type, NaN/infinite or out of range. The text names the model and the first bad field, e.g.
            ``SensorFrame.lat_deg: must be <= 90 (got 91.5)``, plus how many other problems were found.
    """
    name = model_type.__name__
    if isinstance(payload, memoryview | bytearray):
        payload = bytes(payload)
    elif not isinstance(payload, bytes | str):
        raise MessageError(f"{name}: expected bytes, got {type(payload).__name__}")
    size = len(payload)
    if size > model_type.max_payload_bytes:
        raise MessageError(f"{name}: payload of {size} bytes exceeds the limit of {model_type.max_payload_bytes}")
    try:
        return model_type.model_validate_json(payload)
    except ValidationError as exc:
        raise MessageError(_describe(name, exc)) from None


def _describe(name: str, exc: ValidationError) -> str:
    errors = exc.errors(include_url=False)
    first = errors[0]
    loc = _loc(first["loc"])
    where = f"{name}.{loc}" if loc else name
    text = f"{where}: {_problem(first)}"
    if first["type"] not in {"missing", "json_invalid"} and "input" in first:
        text += f" (got {_short(first['input'])})"
    if len(errors) > 1:
        text += f"; and {len(errors) - 1} more problem(s)"
    return text


def _loc(loc: tuple[int | str, ...]) -> str:
    out = ""
    for part in loc:
        out += f"[{part}]" if isinstance(part, int) else (f".{part}" if out else str(part))
    return out


def _num(value: object) -> str:
    if isinstance(value, float) and value.is_integer():
        return str(int(value))
    return repr(value)


def _short(value: object, limit: int = 60) -> str:
    text = repr(value)
    return text if len(text) <= limit else text[: limit - 3] + "..."


_TYPE_NAMES: Final = {
    "float_type": "must be a number",
    "int_type": "must be an integer",
    "int_from_float": "must be an integer",
    "string_type": "must be a string",
    "bool_type": "must be true or false",
    "finite_number": "must be a finite number (no NaN or infinity)",
    "model_type": "must be a JSON object",
    "model_attributes_type": "must be a JSON object",
    "dict_type": "must be a JSON object",
    "tuple_type": "must be a JSON array",
    "list_type": "must be a JSON array",
    "missing": "required field is missing",
    "none_required": "must be null",
}


def _problem(err: Any) -> str:
    kind: str = err["type"]
    ctx: dict[str, Any] = err.get("ctx") or {}
    if kind in _TYPE_NAMES:
        return _TYPE_NAMES[kind]
    if kind == "json_invalid":
        return f"not valid UTF-8 JSON ({ctx.get('error', err['msg'])})"
    bounds = {"less_than_equal": "<=", "less_than": "<", "greater_than_equal": ">=", "greater_than": ">"}
    if kind in bounds:
        limit = next(iter(ctx.values()))
        return f"must be {bounds[kind]} {_num(limit)}"
    if kind == "literal_error":
        return f"must be {ctx.get('expected')}"
    if kind == "too_short":
        return f"needs at least {ctx.get('min_length')} item(s)"
    if kind == "too_long":
        return f"allows at most {ctx.get('max_length')} item(s)"
    if kind == "string_pattern_mismatch":
        return f"must match {ctx.get('pattern')}"
    if kind == "value_error":
        return str(ctx.get("error", err["msg"]))
    return str(err["msg"]).lower()
