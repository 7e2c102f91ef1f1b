"""Wire models: golden JSON, every range, NaN/inf, unknown and missing fields, errors naming the field."""

from __future__ import annotations

import itertools
import json
import math
import re
import string
from typing import Any

import pytest
from hypothesis import example, given
from hypothesis import strategies as st
from pydantic import ValidationError

from common.errors import DecodeError, MessageError
from common.messages import (
    MAX_PAYLOAD_BYTES,
    MAX_SNAPSHOT_BYTES,
    MESSAGE_TYPES,
    ActuatorCommand,
    BoatStatus,
    Contact,
    ContactBox,
    ContactSnapshot,
    Mission,
    SafetyVerdict,
    SensorFrame,
    TrafficHealth,
    Waypoint,
    WireModel,
    decode,
    encode,
    trusted,
    trusted_contacts,
)

# -- golden examples: what a sender outside the project writes, field for field -----------------------------
GOLDEN: dict[type[WireModel], str] = {
    SensorFrame: (
        '{"v":1,"boat_id":"vaimos","t":1700000000.25,"lat_deg":48.3904,"lon_deg":-4.4861,'
        '"heading_deg":271.5,"wind_from_deg":315.0,"wind_speed_mps":7.2,"sog_mps":1.4,"cog_deg":268.0}'
    ),
    ActuatorCommand: '{"v":1,"boat_id":"vaimos","t":12.5,"rudder_rad":-0.3,"sail_max_rad":0.7,"mode":"follow"}',
    BoatStatus: (
        '{"v":1,"boat_id":"b-2","mmsi":227006760,"t":100.0,"lat_deg":48.0,"lon_deg":-4.5,"heading_deg":0.0,'
        '"sog_mps":0.0,"cog_deg":359.9,"mode":"anchor","leg_index":3,"cross_track_m":-12.5,"tack":-1,'
        '"anchor_until":160.0,"wind_from_deg":270.0,"wind_speed_mps":5.5}'
    ),
    Mission: (
        '{"v":1,"boat_id":"vaimos","mission_id":"brest-1","waypoints":[{"lat_deg":48.39,"lon_deg":-4.49},'
        '{"lat_deg":48.4,"lon_deg":-4.45},{"lat_deg":48.38,"lon_deg":-4.42}],"corridor_m":30.0}'
    ),
    SafetyVerdict: (
        '{"v":1,"boat_id":"vaimos","t":1000.0,"horizon_s":600.0,"proven_safe":false,"action":"evade",'
        '"anchor_until":null,"evade_course_deg":90.0,"threats":[227006760,228237700],"valid_until":1060.0}'
    ),
    ContactSnapshot: (
        '{"v":1,"t":1000.0,"contacts":[{"mmsi":227006760,"lat_deg":48.38,"lon_deg":-4.47,"sog_mps":5.1,'
        '"cog_deg":45.0,"age_s":3.5,"box":{"origin_lat_deg":48.39,"origin_lon_deg":-4.49,"t0":1000.0,'
        '"a_mps":[[3.4,3.8],[3.4,3.8]],"b_m":[[1470.0,1500.0],[-1130.0,-1100.0]]}}]}'
    ),
}


_ID_CHARS = string.ascii_letters + string.digits + "_.-"


@pytest.mark.parametrize("model_type", MESSAGE_TYPES, ids=lambda t: t.__name__)
def test_golden_decodes_and_encodes_back_byte_for_byte(model_type: type[WireModel]) -> None:
    text = GOLDEN[model_type]
    model = decode(model_type, text.encode())
    assert encode(model) == text.encode()
    assert json.loads(encode(model)) == json.loads(text)


def test_a_status_without_the_optional_wind_is_still_version_1() -> None:
    # docs/contract.md §4: the wind fields are optional; a status of a producer that knows nothing of them decodes.
    text = GOLDEN[BoatStatus].replace(',"wind_from_deg":270.0,"wind_speed_mps":5.5', "")
    status = decode(BoatStatus, text.encode())
    assert (status.v, status.wind_from_deg, status.wind_speed_mps) == (1, None, None)
    full = decode(BoatStatus, GOLDEN[BoatStatus].encode())
    assert (full.wind_from_deg, full.wind_speed_mps) == (270.0, 5.5)


def test_golden_values_land_in_the_right_fields() -> None:
    frame = decode(SensorFrame, GOLDEN[SensorFrame].encode())
    assert (frame.boat_id, frame.t, frame.lat_deg, frame.lon_deg) == ("vaimos", 1700000000.25, 48.3904, -4.4861)
    assert (frame.heading_deg, frame.wind_from_deg, frame.wind_speed_mps) == (271.5, 315.0, 7.2)
    status = decode(BoatStatus, GOLDEN[BoatStatus].encode())
    assert (status.mmsi, status.tack, status.anchor_until, status.mode) == (227006760, -1, 160.0, "anchor")
    mission = decode(Mission, GOLDEN[Mission].encode())
    assert [w.lat_deg for w in mission.waypoints] == [48.39, 48.4, 48.38]
    verdict = decode(SafetyVerdict, GOLDEN[SafetyVerdict].encode())
    assert verdict.threats == (227006760, 228237700)
    snap = decode(ContactSnapshot, GOLDEN[ContactSnapshot].encode())
    assert snap.contacts[0].box.b_m == ((1470.0, 1500.0), (-1130.0, -1100.0))


# -- one field at a time ---------------------------------------------------------------------------------
def _golden_dict(model_type: type[WireModel]) -> dict[str, Any]:
    out: dict[str, Any] = json.loads(GOLDEN[model_type])
    return out


def _decode_with(model_type: type[WireModel], path: tuple[str | int, ...], value: Any) -> WireModel:
    data = _golden_dict(model_type)
    node: Any = data
    for part in path[:-1]:
        node = node[part]
    node[path[-1]] = value
    return decode(model_type, json.dumps(data, allow_nan=True).encode())


# (model, field path, accepted values, rejected values)
RANGES: list[tuple[type[WireModel], tuple[str | int, ...], list[Any], list[Any]]] = [
    (SensorFrame, ("lat_deg",), [-90, 90, 0.0], [-90.0001, 90.5, 91.5, "48"]),
    (SensorFrame, ("lon_deg",), [-180, 180, 12], [-180.5, 180.01, None]),
    (SensorFrame, ("heading_deg",), [0, 359.999, -0.0], [360, -0.1, 720]),
    (SensorFrame, ("wind_from_deg",), [0, 359.5], [360.0, -1]),
    (SensorFrame, ("wind_speed_mps",), [0, 35.0, 100], [-0.1, 100.5]),
    (SensorFrame, ("sog_mps",), [0, 10, 60], [-1, 60.1]),
    (SensorFrame, ("cog_deg",), [0, 359.9], [360, -5]),
    (SensorFrame, ("t",), [0, 1.7e9, 1e11], [-1, 1.7e12, "now"]),
    (
        SensorFrame,
        ("boat_id",),
        ["b1", "B_2.x-y", "a" * 64],
        ["", "a/b", "a*", "$x", "a?b", "a#b", "a b", "@v1", "-x", ".x", "a" * 65, 7, "é"],
    ),
    (ActuatorCommand, ("rudder_rad",), [-math.pi / 2, 0, math.pi / 2], [1.5708, -1.571, "0"]),
    (ActuatorCommand, ("sail_max_rad",), [0, 1.0, math.pi / 2], [-0.01, 1.571]),
    (ActuatorCommand, ("mode",), ["follow", "anchor", "evade", "hold", "done"], ["Follow", "stop", 1, None]),
    (BoatStatus, ("mmsi",), [None, 1, 227006760, 999999999], [0, 1000000000, -5, "227006760", 2.5, True]),
    (BoatStatus, ("tack",), [1, -1], [0, 2, True, 1.0, "1"]),
    (BoatStatus, ("leg_index",), [0, 5], [-1, 1.5, True]),
    (BoatStatus, ("cross_track_m",), [-1e6, 0, 1e6], [3e7]),
    (BoatStatus, ("anchor_until",), [None, 0, 100.5], [-1, "later"]),
    (BoatStatus, ("mode",), ["follow", "evade", "done"], ["Evade", "normal"]),
    (BoatStatus, ("wind_from_deg",), [None, 0, 359.5], [360.0, -1, "N", math.nan]),
    (BoatStatus, ("wind_speed_mps",), [None, 0, 35.0, 100], [-0.1, 100.5, "5"]),
    (Mission, ("corridor_m",), [0.5, 50, 10000], [0, -5, 10001]),
    (Mission, ("waypoints", 0, "lat_deg"), [-90, 90], [90.1]),
    (Mission, ("waypoints", 1, "lon_deg"), [-180, 180], [181]),
    (Mission, ("mission_id",), ["m", "2024-05-01:run.3"], ["", "a/b", "a b"]),
    (SafetyVerdict, ("horizon_s",), [0.5, 600, 86400], [0, -1, 86401]),
    (SafetyVerdict, ("proven_safe",), [True, False], [0, 1, "true", None]),
    (SafetyVerdict, ("threats",), [[], [1, 999999999]], [[0], [1000000000], ["x"], None]),
    (SafetyVerdict, ("valid_until",), [1000.0, 2000], [999.0]),
    (ContactSnapshot, ("contacts", 0, "sog_mps"), [None, 0, 52.6], [-1, 61]),
    (ContactSnapshot, ("contacts", 0, "cog_deg"), [None, 0, 359], [360]),
    (ContactSnapshot, ("contacts", 0, "age_s"), [0, 30], [-0.5]),
    (ContactSnapshot, ("contacts", 0, "mmsi"), [1, 999999999], [None, 0]),
    (
        ContactSnapshot,
        ("contacts", 0, "box", "a_mps"),
        [[[0, 0], [-1, 1]]],
        [[[1, 0], [0, 0]], [[0, 0]], [[0, 1, 2], [0, 0]]],
    ),
    (ContactSnapshot, ("contacts", 0, "box", "b_m"), [[[-5, 5], [3, 3]]], [[[0, 0], [5, -5]], "box"]),
    (ContactSnapshot, ("contacts", 0, "box", "origin_lat_deg"), [45], [95]),
]


def _case_ids() -> list[str]:
    return [f"{m.__name__}.{'.'.join(map(str, p))}" for m, p, _, _ in RANGES]


@pytest.mark.parametrize(("model_type", "path", "good", "bad"), RANGES, ids=_case_ids())
def test_field_ranges(
    model_type: type[WireModel], path: tuple[str | int, ...], good: list[Any], bad: list[Any]
) -> None:
    for value in good:
        _decode_with(model_type, path, value)
    field = str(path[-1]) if isinstance(path[-1], str) else str(path[-2])
    for value in bad:
        with pytest.raises(MessageError) as info:
            _decode_with(model_type, path, value)
        message = str(info.value)
        assert message.startswith(model_type.__name__), message
        assert field in message, (value, message)


@pytest.mark.parametrize("model_type", MESSAGE_TYPES, ids=lambda t: t.__name__)
@pytest.mark.parametrize("bad", [math.nan, math.inf, -math.inf])
def test_nan_and_inf_are_rejected_in_every_float_field(model_type: type[WireModel], bad: float) -> None:
    paths = _float_paths(_golden_dict(model_type))
    assert paths, "every message has float fields"
    for path in paths:
        with pytest.raises(MessageError, match="finite"):
            _decode_with(model_type, path, bad)


def _float_paths(node: Any, prefix: tuple[str | int, ...] = ()) -> list[tuple[str | int, ...]]:
    if isinstance(node, float):
        return [prefix]
    if isinstance(node, dict):
        return [p for k, v in node.items() for p in _float_paths(v, (*prefix, k))]
    if isinstance(node, list):
        return [p for i, v in enumerate(node) for p in _float_paths(v, (*prefix, i))]
    return []


@pytest.mark.parametrize("model_type", MESSAGE_TYPES, ids=lambda t: t.__name__)
def test_every_required_field_is_named_when_missing(model_type: type[WireModel]) -> None:
    for name, info in model_type.model_fields.items():
        if not info.is_required():
            continue
        data = _golden_dict(model_type)
        del data[name]
        with pytest.raises(MessageError) as err:
            decode(model_type, json.dumps(data).encode())
        assert str(err.value).startswith(f"{model_type.__name__}.{name}: required field is missing"), err.value


@pytest.mark.parametrize("model_type", MESSAGE_TYPES, ids=lambda t: t.__name__)
def test_unknown_fields_are_ignored_everywhere(model_type: type[WireModel]) -> None:
    data = _golden_dict(model_type)
    data["future_field"] = {"nested": [1, 2, 3]}
    data["x_debug"] = "hello"
    model = decode(model_type, json.dumps(data).encode())
    assert model == decode(model_type, GOLDEN[model_type].encode())
    assert b"future_field" not in encode(model)


def test_version_defaults_to_one_and_other_versions_are_rejected() -> None:
    data = _golden_dict(SensorFrame)
    del data["v"]
    assert decode(SensorFrame, json.dumps(data).encode()).v == 1
    for bad in (2, 0, "1", True, 1.0):
        data["v"] = bad
        with pytest.raises(MessageError, match=r"^SensorFrame\.v: "):
            decode(SensorFrame, json.dumps(data).encode())


def test_exact_error_text_for_an_out_of_range_latitude() -> None:
    data = _golden_dict(SensorFrame)
    data["lat_deg"] = 91.5
    with pytest.raises(MessageError) as info:
        decode(SensorFrame, json.dumps(data).encode())
    assert str(info.value) == "SensorFrame.lat_deg: must be <= 90 (got 91.5)"


def test_nested_error_names_the_index() -> None:
    data = _golden_dict(Mission)
    data["waypoints"][2]["lat_deg"] = 100
    with pytest.raises(MessageError, match=r"^Mission\.waypoints\[2\]\.lat_deg: must be <= 90 \(got 100\)$"):
        decode(Mission, json.dumps(data).encode())


@pytest.mark.parametrize(
    ("payload", "pattern"),
    [
        (b"", "not valid UTF-8 JSON"),
        (b"{", "not valid UTF-8 JSON"),
        (b"\xff\xfe{}", "not valid UTF-8 JSON"),
        (b'{"boat_id": "\xff"}', "not valid UTF-8 JSON"),
        (b"[1, 2]", "must be a JSON object"),
        (b'"text"', "must be a JSON object"),
        (b"null", "must be a JSON object"),
        (b'{"v":1} trailing', "not valid UTF-8 JSON"),
        (b"$GPRMC,,V*00", "not valid UTF-8 JSON"),
    ],
)
def test_garbage_is_a_message_error(payload: bytes, pattern: str) -> None:
    with pytest.raises(MessageError, match=pattern) as info:
        decode(SensorFrame, payload)
    assert isinstance(info.value, DecodeError)
    assert isinstance(info.value, ValueError)
    assert len(str(info.value)) < 300  # never echoes a whole payload back


def test_oversized_payloads_are_rejected_before_parsing() -> None:
    with pytest.raises(MessageError, match="exceeds the limit of 65536"):
        decode(SensorFrame, b" " * (MAX_PAYLOAD_BYTES + 1))
    # a snapshot may be larger, up to its own limit
    big = ContactSnapshot(t=1.0, contacts=tuple(_contact(i) for i in range(400)))
    payload = encode(big)
    assert MAX_PAYLOAD_BYTES < len(payload) < MAX_SNAPSHOT_BYTES
    assert decode(ContactSnapshot, payload) == big
    with pytest.raises(MessageError, match="exceeds"):
        decode(ContactSnapshot, b" " * (MAX_SNAPSHOT_BYTES + 1))


def test_accepts_str_bytearray_and_memoryview() -> None:
    text = GOLDEN[ActuatorCommand]
    expected = decode(ActuatorCommand, text.encode())
    assert decode(ActuatorCommand, text) == expected
    assert decode(ActuatorCommand, bytearray(text.encode())) == expected
    assert decode(ActuatorCommand, memoryview(text.encode())) == expected
    with pytest.raises(MessageError, match="expected bytes"):
        decode(ActuatorCommand, 42)  # type: ignore[arg-type]


def test_mission_rules() -> None:
    data = _golden_dict(Mission)
    data["waypoints"] = data["waypoints"][:1]
    with pytest.raises(MessageError, match=r"Mission\.waypoints: needs at least 2"):
        decode(Mission, json.dumps(data).encode())
    data = _golden_dict(Mission)
    data["waypoints"][2] = dict(data["waypoints"][1])
    with pytest.raises(MessageError, match=r"Mission\.waypoints: waypoint 2 equals waypoint 1"):
        decode(Mission, json.dumps(data).encode())
    data = _golden_dict(Mission)
    del data["corridor_m"]
    assert decode(Mission, json.dumps(data).encode()).corridor_m == 50.0


def test_safety_verdict_course_only_when_evading() -> None:
    data = _golden_dict(SafetyVerdict)
    data["evade_course_deg"] = None
    with pytest.raises(MessageError, match=r'SafetyVerdict\.evade_course_deg: required when action is "evade"'):
        decode(SafetyVerdict, json.dumps(data).encode())
    data["action"] = "anchor"
    data["anchor_until"] = 1100.0
    assert decode(SafetyVerdict, json.dumps(data).encode()).evade_course_deg is None
    data["evade_course_deg"] = 10.0
    with pytest.raises(MessageError, match=r"SafetyVerdict\.evade_course_deg: must be null unless"):
        decode(SafetyVerdict, json.dumps(data).encode())
    data["action"] = "retreat"
    with pytest.raises(MessageError, match=r"SafetyVerdict\.action: must be "):
        decode(SafetyVerdict, json.dumps(data).encode())


def test_models_are_frozen_and_hashable() -> None:
    frame = decode(SensorFrame, GOLDEN[SensorFrame].encode())
    with pytest.raises(ValueError, match="frozen"):
        frame.lat_deg = 0.0  # type: ignore[misc]
    assert hash(frame) == hash(decode(SensorFrame, GOLDEN[SensorFrame].encode()))


def test_python_construction_validates_too() -> None:
    with pytest.raises(ValueError, match="lat_deg"):
        Waypoint(lat_deg=91.0, lon_deg=0.0)
    mission = Mission(
        boat_id="b", mission_id="m", waypoints=[Waypoint(lat_deg=0, lon_deg=0), {"lat_deg": 1, "lon_deg": 1}]
    )
    assert mission.waypoints[1] == Waypoint(lat_deg=1.0, lon_deg=1.0)


def _contact(i: int) -> Contact:
    box = ContactBox(
        origin_lat_deg=48.0, origin_lon_deg=-4.5, t0=1.0, a_mps=((-1.0, 1.0), (2.0, 3.0)), b_m=((i, i + 10.0), (0, 5))
    )
    return Contact(mmsi=200000000 + i, lat_deg=48.0, lon_deg=-4.5, sog_mps=None, cog_deg=None, age_s=0.0, box=box)


# -- property: encode/decode is the identity on valid models ------------------------------------------------
_ids = st.text(alphabet=_ID_CHARS, min_size=1, max_size=64).filter(lambda s: s[0] not in ".-")
_t = st.floats(0, 1e11)
_deg = st.floats(0, 360, exclude_max=True)


def _finite(lo: float, hi: float) -> st.SearchStrategy[float]:
    return st.floats(lo, hi, allow_nan=False, allow_infinity=False)


_frames = st.builds(
    SensorFrame,
    boat_id=_ids,
    t=_t,
    lat_deg=_finite(-90, 90),
    lon_deg=_finite(-180, 180),
    heading_deg=_deg,
    wind_from_deg=_deg,
    wind_speed_mps=_finite(0, 100),
    sog_mps=_finite(0, 60),
    cog_deg=_deg,
)
_statuses = st.builds(
    BoatStatus,
    boat_id=_ids,
    mmsi=st.none() | st.integers(1, 999_999_999),
    t=_t,
    lat_deg=_finite(-90, 90),
    lon_deg=_finite(-180, 180),
    heading_deg=_deg,
    sog_mps=_finite(0, 60),
    cog_deg=_deg,
    mode=st.sampled_from(["follow", "anchor", "evade", "hold", "done"]),
    leg_index=st.integers(0, 1000),
    cross_track_m=_finite(-2e7, 2e7),
    tack=st.sampled_from([-1, 1]),
    anchor_until=st.none() | _t,
    wind_from_deg=st.none() | _deg,
    wind_speed_mps=st.none() | _finite(0, 100),
)


@given(_frames)
@example(
    SensorFrame(
        boat_id="b",
        t=0.0,
        lat_deg=-0.0,
        lon_deg=-180.0,
        heading_deg=359.99999999999994,
        wind_from_deg=0.0,
        wind_speed_mps=5e-324,
        sog_mps=0.0,
        cog_deg=1e-300,
    )
)
def test_sensor_frame_round_trip(frame: SensorFrame) -> None:
    assert decode(SensorFrame, encode(frame)) == frame


@given(_statuses)
def test_boat_status_round_trip(status: BoatStatus) -> None:
    assert decode(BoatStatus, encode(status)) == status


@given(
    st.lists(st.tuples(_finite(-90, 90), _finite(-180, 180)), min_size=2, max_size=20, unique=True), _finite(0.1, 1e4)
)
def test_mission_round_trip(points: list[tuple[float, float]], corridor_m: float) -> None:
    waypoints = tuple(Waypoint(lat_deg=a, lon_deg=b) for a, b in points)
    if any(
        abs(p.lat_deg - q.lat_deg) < 1e-9 and abs(p.lon_deg - q.lon_deg) < 1e-9
        for p, q in itertools.pairwise(waypoints)
    ):
        return  # consecutive duplicates are rejected on purpose (tested above)
    mission = Mission(boat_id="b", mission_id="m1", waypoints=waypoints, corridor_m=corridor_m)
    assert decode(Mission, encode(mission)) == mission


_commands = st.builds(
    ActuatorCommand,
    boat_id=_ids,
    t=_t,
    rudder_rad=_finite(-math.pi / 2, math.pi / 2),
    sail_max_rad=_finite(0, math.pi / 2),
    mode=st.sampled_from(["follow", "anchor", "evade", "hold", "done"]),
)


@given(st.one_of(_commands, _frames, _statuses))
def test_trusted_construction_is_the_validated_model(model: WireModel) -> None:
    """``trusted`` (a boat's per-frame command, without validation) builds the very model validation builds:
    equal, same hash, same encoding, same fields set; a copy with an update still works."""
    values = dict(model.__dict__)
    built = trusted(type(model), values)
    assert built == model
    assert hash(built) == hash(model)
    assert encode(built) == encode(model)
    assert built.model_fields_set == model.model_fields_set | {"v"}
    assert decode(type(model), encode(built)) == model
    assert built.model_copy(update={"t": 1.0}).model_dump()["t"] == 1.0


def test_trusted_contacts_are_the_validated_contacts() -> None:
    """A snapshot's contacts built in one loop (trusted_contacts) are those validation builds, box included."""
    rows = [
        (366_000_001, 37.5, -122.25, 4.5, 271.0, 3.25, ((-1.0, 2.0), (0.5, 0.75)), ((-10.0, 12.0), (3.0, 40.0)), None),
        (366_000_002, -5.0, 179.5, None, None, 0.0, ((0.0, 0.0), (0.0, 0.0)), ((1.0, 1.0), (2.0, 2.0)), "SEA STAR"),
    ]
    built = trusted_contacts(37.0, -122.0, 1000.0, rows)
    for got, (m, lat, lon, sog, cog, age, a, b, name) in zip(built, rows, strict=True):
        box = ContactBox(origin_lat_deg=37.0, origin_lon_deg=-122.0, t0=1000.0, a_mps=a, b_m=b)
        want = Contact(mmsi=m, lat_deg=lat, lon_deg=lon, sog_mps=sog, cog_deg=cog, age_s=age, box=box, name=name)
        assert got == want
        assert got.model_fields_set == want.model_fields_set | {"name"}
        assert got.box.model_fields_set == want.box.model_fields_set
        assert got.model_dump() == want.model_dump()
    # One fields-set shared by the contacts (frozen: nothing adds to it): assignment raises before touching it, a
    # copy with an update gets its own, and the others' stay as built.
    first, second = built
    with pytest.raises(ValidationError):
        first.name = "OTHER"  # type: ignore[misc]  # frozen, as the test shows
    copied = first.model_copy(update={"name": "OTHER"})
    assert copied.name == "OTHER"
    assert copied.model_fields_set is not first.model_fields_set
    assert first.model_fields_set == second.model_fields_set == set(Contact.model_fields)
    assert first.box.model_fields_set == second.box.model_fields_set == set(ContactBox.model_fields)
    assert trusted_contacts(0.0, 0.0, 0.0, []) == []


def _health(**kw: object) -> dict[str, object]:
    fields: dict[str, object] = {
        "v": 1, "service_id": "shard-0-of-1", "t": 120.0, "wall_t": 1.7e9, "time_base": "observed",
        "period_s": 60.0, "cycles": 2, "failed_cycles": 0, "last_cycle_t": 120.0, "last_cycle_wall_t": 1.7e9,
        "last_cycle_ms": 12.5, "boats": 5, "boats_without_verdict": 1, "boats_without_wind": 0, "contacts": 3,
        "stale_contacts": 1, "counters": {"bad BoatStatus": 4},
    }  # fmt: skip
    fields.update(kw)
    return fields


def test_traffic_health_round_trip_and_ranges() -> None:
    h = decode(TrafficHealth, json.dumps(_health()).encode())
    assert decode(TrafficHealth, encode(h)) == h
    assert h.counters == {"bad BoatStatus": 4}
    decode(TrafficHealth, json.dumps(_health(t=None, last_cycle_t=None, last_cycle_ms=None)).encode())
    for field, bad, text in [
        ("cycles", -1, "TrafficHealth.cycles: must be >= 0"),
        ("cycles", 1.5, "TrafficHealth.cycles: must be an integer"),
        ("time_base", "gps", "TrafficHealth.time_base"),
        ("service_id", "a/b", "TrafficHealth.service_id: must match"),
        ("period_s", 0.0, "TrafficHealth.period_s: must be > 0"),
        ("counters", {"x": -1}, "TrafficHealth.counters.x: must be >= 0"),
        ("counters", {f"k{i}": 1 for i in range(201)}, "TrafficHealth.counters: allows at most 200"),
        ("boats", True, "TrafficHealth.boats: must be an integer"),
    ]:
        with pytest.raises(MessageError, match=re.escape(text)):
            decode(TrafficHealth, json.dumps(_health(**{field: bad})).encode())
