"""common.fleet_view through services.monitor.state (its lock and wake-ups): aggregation of statuses, tracks,
missions, verdicts, contacts and liveliness.

The message factories here (``status``, ``mission``, ``verdict``, ``snapshot``, ``command``) are shared by the
other monitor tests.
"""

from __future__ import annotations

import json
import threading

import pytest
from hypothesis import given
from hypothesis import strategies as st

from common.errors import MessageError
from common.fleet_view import RESTART_BACKWARDS_S, FleetView
from common.messages import (
    ActuatorCommand,
    BoatStatus,
    Contact,
    ContactBox,
    ContactSnapshot,
    EncounterEvent,
    Mission,
    SafetyVerdict,
    Waypoint,
    decode,
    encode,
)
from services.monitor.state import FleetState


def status(boat_id: str = "b1", t: float = 1.0, lat: float = 48.25, lon: float = -4.95, **kw: object) -> BoatStatus:
    fields: dict[str, object] = {
        "boat_id": boat_id, "mmsi": 227900001, "t": t, "lat_deg": lat, "lon_deg": lon, "heading_deg": 90.0,
        "sog_mps": 1.5, "cog_deg": 91.0, "mode": "follow", "leg_index": 0, "cross_track_m": 3.5, "tack": 1,
        "anchor_until": None,
    }  # fmt: skip
    fields.update(kw)
    return BoatStatus.model_validate(fields)


def mission(boat_id: str = "b1", mission_id: str = "m1", corridor_m: float = 40.0) -> Mission:
    return Mission(
        boat_id=boat_id,
        mission_id=mission_id,
        waypoints=(Waypoint(lat_deg=48.25, lon_deg=-4.95), Waypoint(lat_deg=48.26, lon_deg=-4.94)),
        corridor_m=corridor_m,
    )


def verdict(boat_id: str = "b1", t: float = 10.0, *, safe: bool = True, threats: tuple[int, ...] = ()) -> SafetyVerdict:
    return SafetyVerdict(
        boat_id=boat_id, t=t, horizon_s=600.0, proven_safe=safe, action="normal" if safe else "anchor",
        anchor_until=None if safe else t + 60.0, evade_course_deg=None, threats=threats, valid_until=t + 90.0,
    )  # fmt: skip


def command(boat_id: str = "b1", t: float = 1.0) -> ActuatorCommand:
    return ActuatorCommand(boat_id=boat_id, t=t, rudder_rad=0.1, sail_max_rad=0.5, mode="follow")


def snapshot(
    t: float = 10.0,
    mmsis: tuple[int, ...] = (228100101,),
    *,
    names: dict[int, str] | None = None,
    positions: dict[int, tuple[float, float]] | None = None,
) -> ContactSnapshot:
    box = ContactBox(
        origin_lat_deg=48.25, origin_lon_deg=-4.95, t0=t, a_mps=((4.0, 5.0), (-0.5, 0.5)),
        b_m=((100.0, 120.0), (200.0, 215.0)),
    )  # fmt: skip
    names = names or {}
    where = positions or {}
    contacts = []
    for m in mmsis:
        lat, lon = where.get(m, (48.252, -4.948))
        contacts.append(
            Contact(mmsi=m, lat_deg=lat, lon_deg=lon, sog_mps=4.5, cog_deg=90.0, age_s=2.0, box=box, name=names.get(m))
        )
    return ContactSnapshot(t=t, contacts=tuple(contacts))


def encounter(source: str = "sim", distance_m: float = 42.0, t: float = 120.0) -> EncounterEvent:
    vessel = {"lat_deg": 48.25, "lon_deg": -4.95, "sog_mps": 2.0, "cog_deg": 90.0, "heading_deg": 90.0}
    return EncounterEvent.model_validate(
        {
            "source": source,
            "t": t,
            "t_cpa": t - 10.0,
            "rank": "collision" if distance_m <= 10 else "near_miss" if distance_m <= 100 else "encounter",
            "end": "opened",
            "distance_m": distance_m,
            "relative_speed_mps": 5.0,
            "a": {"kind": "boat", "id": "b1", "name": "b1", "mmsi": None, **vessel,
                  "bearing_deg": 10.0, "other_passed": "ahead"},
            "b": {"kind": "contact", "id": "228100101", "name": "SHIP", "mmsi": 228100101, **vessel,
                  "bearing_deg": None, "other_passed": None},
        }
    )  # fmt: skip


def test_encounters_newest_first_and_a_few_in_the_snapshot() -> None:
    state = FleetState()
    for k in range(30):
        state.on_encounter(encounter(t=100.0 + k), rx_s=float(k))
    got = state.encounters()
    assert [e["t"] for e in got[:2]] == [129.0, 128.0]
    assert len(got) == 30
    snap = state.snapshot()
    assert len(snap["encounters"]) == 20
    assert snap["encounters"][0]["rx_s"] == 29.0
    assert state.received["encounter"] == 30
    json.dumps(snap)


def test_status_builds_the_track_and_latest() -> None:
    state = FleetState()
    for i in range(5):
        state.on_status(status(t=float(i), lat=48.25 + i * 1e-4), rx_s=100.0 + i)
    track = state.track("b1")
    assert track is not None
    assert [p[0] for p in track["points"]] == [0.0, 1.0, 2.0, 3.0, 4.0]
    assert track["points"][-1][1] == pytest.approx(48.2504)
    boat = state.boat("b1")
    assert boat is not None
    assert boat["status"]["t"] == 4.0
    assert boat["status_rx_s"] == 104.0
    assert boat["track_len"] == 5
    assert state.received["status"] == 5


def test_duplicate_and_reordered_statuses_do_not_extend_the_track() -> None:
    state = FleetState()
    state.on_status(status(t=10.0), 1.0)
    state.on_status(status(t=10.0), 2.0)  # duplicate
    state.on_status(status(t=9.0), 3.0)  # reordered, less than RESTART_BACKWARDS_S back
    state.on_status(status(t=11.0), 4.0)
    track = state.track("b1")
    assert track is not None
    assert [p[0] for p in track["points"]] == [10.0, 11.0]
    assert track["epoch"] == 0
    boat = state.boat("b1")
    assert boat is not None
    assert boat["statuses"] == 4  # every status still counts and is the latest when it arrives


def test_a_new_run_restarts_the_track_and_bumps_the_epoch() -> None:
    state = FleetState()
    state.on_status(status(t=500.0), 1.0)
    state.on_status(status(t=501.0), 2.0)
    state.on_status(status(t=500.0 - RESTART_BACKWARDS_S - 1.0), 3.0)
    track = state.track("b1")
    assert track is not None
    assert track["epoch"] == 1
    assert [p[0] for p in track["points"]] == [500.0 - RESTART_BACKWARDS_S - 1.0]


def test_track_keeps_at_most_track_max_points() -> None:
    state = FleetState(track_max_points=3)
    for i in range(10):
        state.on_status(status(t=float(i)), float(i))
    track = state.track("b1")
    assert track is not None
    assert [p[0] for p in track["points"]] == [7.0, 8.0, 9.0]
    with pytest.raises(ValueError, match="track_max_points"):
        FleetState(track_max_points=1)


def test_missions_verdicts_commands_contacts_and_services() -> None:
    state = FleetState()
    state.on_mission(mission(), 1.0)
    assert state.boats_without_mission() == []
    state.on_status(status(boat_id="b2"), 1.0)
    assert state.boats_without_mission() == ["b2"]
    state.on_command(command(), 2.0)
    state.on_verdict(verdict(t=20.0, safe=False, threats=(228100101,)), 3.0)
    state.on_verdict(verdict(t=15.0), 4.0)  # older than the one held: ignored
    state.on_contacts(snapshot(), 5.0)
    state.on_alive("sailfleet/@v1/alive/boat/b1", "boat", "b1", True, 6.0)
    state.on_alive("sailfleet/@v1/alive/boat/b1", "boat", "b1", False, 7.0)
    snap = state.snapshot()
    b1 = snap["boats"]["b1"]
    assert b1["mission"]["mission_id"] == "m1"
    assert b1["mission"]["corridor_m"] == 40.0
    assert b1["command"]["rudder_rad"] == 0.1
    assert b1["verdict"]["t"] == 20.0
    assert b1["verdict"]["threats"] == [228100101]
    assert b1["verdict"]["proven_safe"] is False
    assert snap["contacts"]["contacts"][0]["box"]["a_mps"] == [[4.0, 5.0], [-0.5, 0.5]]
    assert snap["services"] == [
        {"key": "sailfleet/@v1/alive/boat/b1", "role": "boat", "id": "b1", "alive": False, "since_rx_s": 7.0}
    ]
    assert snap["received"] == {"status": 1, "command": 1, "mission": 1, "verdict": 2, "contacts": 1, "encounter": 0}
    json.dumps(snap, allow_nan=False)  # the API serves it as is


def test_the_locked_state_is_the_pure_view_and_changes_with_every_kind_of_update() -> None:
    """services.monitor.state adds only the lock and the wake-ups: the same updates give the same data."""
    view, state = FleetView(), FleetState()
    updates: list[tuple[str, tuple[object, ...]]] = [
        ("on_status", (status(t=1.0), 1.0)),
        ("on_mission", (mission(), 2.0)),
        ("on_command", (command(), 3.0)),
        ("on_verdict", (verdict(t=20.0), 4.0)),
        ("on_contacts", (snapshot(), 5.0)),
        ("on_alive", ("sailfleet/@v1/alive/boat/b1", "boat", "b1", True, 6.0)),
    ]
    for name, args in updates:
        version = state.version
        getattr(view, name)(*args)
        getattr(state, name)(*args)
        assert state.wait_change(version, timeout_s=0.0) == version + 1 == view.version, name
    assert state.snapshot() == view.snapshot()
    assert state.track("b1") == view.track("b1")
    assert state.received == view.received


def test_verdict_of_a_new_run_replaces_the_old_one() -> None:
    state = FleetState()
    state.on_verdict(verdict(t=1000.0), 1.0)
    state.on_verdict(verdict(t=10.0, safe=False), 2.0)
    boat = state.boat("b1")
    assert boat is not None
    assert boat["verdict"]["t"] == 10.0


def test_unknown_boat_reads_are_none() -> None:
    state = FleetState()
    assert state.boat("nope") is None
    assert state.track("nope") is None
    assert state.contacts() is None


def test_wait_change_wakes_on_an_update() -> None:
    state = FleetState()
    version = state.version
    got: list[int] = []
    waiter = threading.Thread(target=lambda: got.append(state.wait_change(version, timeout_s=10.0)))
    waiter.start()
    state.on_status(status(), 1.0)
    waiter.join(10.0)
    assert got == [version + 1]
    assert state.wait_change(version + 1, timeout_s=0.01) == version + 1  # no change: returns on timeout


def test_contact_names_on_the_wire_and_in_the_snapshot() -> None:
    # AIS pads a name with '@' and blanks (types 5, 24A); the wire carries it stripped, or null.
    snap = snapshot(mmsis=(228100101, 228100102, 228100103), names={228100101: "SEA STAR@@@@", 228100102: "@@@"})
    assert [c.name for c in snap.contacts] == ["SEA STAR", None, None]
    wire = json.loads(encode(snap))
    # Encoded only when known: a contact without a name carries no "name" key (the golden files stay valid).
    assert [c.get("name", "absent") for c in wire["contacts"]] == ["SEA STAR", "absent", "absent"]
    assert decode(ContactSnapshot, encode(snap)) == snap
    state = FleetState()
    state.on_contacts(snap, 1.0)
    assert [c.get("name") for c in state.snapshot()["contacts"]["contacts"]] == ["SEA STAR", None, None]


@pytest.mark.parametrize(
    ("name", "why"),
    [
        ("A" * 35, "string should have at most 34 characters"),
        ("SEA\x00STAR", "must match"),
        ("MARÉE", "must match"),
        (7, "must be a string"),
    ],
)
def test_contact_name_refused(name: object, why: str) -> None:
    wire = json.loads(encode(snapshot()))
    wire["contacts"][0]["name"] = name
    with pytest.raises(MessageError, match=r"contacts\[0\]\.name: " + why):
        decode(ContactSnapshot, json.dumps(wire))


@given(st.text(alphabet=st.characters(min_codepoint=0x21, max_codepoint=0x3F), min_size=1, max_size=20),
       st.integers(0, 20))  # fmt: skip
def test_padded_names_come_out_stripped(name: str, pad: int) -> None:
    # The AIS six-bit alphabet without '@': a name of n characters padded with '@' to the field's 20.
    padded = (name + "@" * pad)[: max(20, len(name))]
    c = Contact.model_validate({**snapshot().contacts[0].model_dump(), "name": padded})
    assert c.name == name
