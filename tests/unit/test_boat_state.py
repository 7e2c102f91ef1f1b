"""The boat's state files (services.boat.state): round trip, atomic replacement, refusal of bad files."""

from __future__ import annotations

import json
import os
import pathlib

import pytest

from common.boat.state import AnchorRecord, BoatState
from common.errors import ConfigError
from common.messages import Mission, SafetyVerdict, Waypoint
from services.boat.state import StateFileError, StateStore


def sample_state(boat_id: str = "b1", leg: int = 2, q: int = -1) -> BoatState:
    mission = Mission(
        boat_id=boat_id,
        mission_id="m7",
        waypoints=(Waypoint(lat_deg=48.25, lon_deg=-4.95), Waypoint(lat_deg=48.26, lon_deg=-4.95)),
        corridor_m=40.0,
    )
    verdict = SafetyVerdict(
        boat_id=boat_id,
        t=100.0,
        horizon_s=600.0,
        proven_safe=False,
        action="anchor",
        anchor_until=700.0,
        evade_course_deg=None,
        threats=(228100001,),
        valid_until=220.0,
    )
    return BoatState(
        boat_id=boat_id,
        saved_t=123.5,
        mission=mission,
        follower={"leg_index": leg, "q": q, "z_m": 1.25},
        verdict=verdict,
        anchor=AnchorRecord(lat_deg=48.255, lon_deg=-4.951, line_rad=1.5, q=1),
        mode="anchor",
    )


def test_round_trip(tmp_path: pathlib.Path) -> None:
    store = StateStore(tmp_path / "state")
    assert store.load("b1") is None
    state = sample_state()
    store.save(state)
    assert store.path("b1") == tmp_path / "state" / "b1.json"
    assert store.load("b1") == state
    # saving again replaces the file and leaves no temporary file behind
    store.save(sample_state(leg=3, q=1))
    loaded = store.load("b1")
    assert loaded is not None
    assert loaded.follower == {"leg_index": 3, "q": 1, "z_m": 1.25}
    assert sorted(p.name for p in (tmp_path / "state").iterdir()) == ["b1.json"]


def test_failed_save_keeps_the_previous_file(tmp_path: pathlib.Path, monkeypatch: pytest.MonkeyPatch) -> None:
    store = StateStore(tmp_path)
    store.save(sample_state(leg=1))

    def disk_full(src: object, dst: object) -> None:
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(os, "replace", disk_full)
    with pytest.raises(OSError, match="No space"):
        store.save(sample_state(leg=2))
    monkeypatch.undo()
    loaded = store.load("b1")
    assert loaded is not None
    assert loaded.follower is not None
    assert loaded.follower["leg_index"] == 1
    assert [p.name for p in tmp_path.iterdir()] == ["b1.json"]


@pytest.mark.parametrize(
    ("content", "match"),
    [
        pytest.param(b'{"format": 1, "boat_id": "b1", "mission": {"boat_', "Invalid JSON|EOF", id="torn"),
        pytest.param(b"\x00\xff\xfe", "Invalid JSON|invalid", id="garbage"),
        pytest.param(b'{"format": 2, "boat_id": "b1"}', "format", id="newer format"),
        pytest.param(b'{"format": 1, "boat_id": "b2"}', "belongs to boat 'b2'", id="another boat"),
        pytest.param(b'{"format": 1, "boat_id": "b1", "follower": {"q": NaN}}', "follower|Invalid", id="NaN"),
        pytest.param(b'{"format": 1, "boat_id": "b1", "surprise": 1}', "surprise", id="unknown key"),
    ],
)
def test_bad_file_is_refused_naming_the_file(tmp_path: pathlib.Path, content: bytes, match: str) -> None:
    store = StateStore(tmp_path)
    store.path("b1").write_bytes(content)
    with pytest.raises(StateFileError, match=match) as info:
        store.load("b1")
    assert str(store.path("b1")) in str(info.value)
    assert isinstance(info.value, ValueError)
    bad = store.set_aside("b1")
    assert bad == tmp_path / "b1.json.bad"
    assert bad.read_bytes() == content
    assert store.load("b1") is None


def test_file_is_plain_json_naming_its_parts(tmp_path: pathlib.Path) -> None:
    store = StateStore(tmp_path, durable=False)
    store.save(sample_state())
    data = json.loads(store.path("b1").read_text())
    assert data["format"] == 1
    assert data["mission"]["mission_id"] == "m7"
    assert data["follower"]["leg_index"] == 2
    assert data["anchor"]["q"] == 1


def test_state_dir_that_is_a_file_is_a_config_error(tmp_path: pathlib.Path) -> None:
    (tmp_path / "f").write_text("x")
    with pytest.raises(ConfigError, match="state-dir"):
        StateStore(tmp_path / "f")


def test_unsafe_id_never_becomes_a_path(tmp_path: pathlib.Path) -> None:
    store = StateStore(tmp_path)
    with pytest.raises(ValueError, match="boat_id"):
        store.path("../etc/passwd")
