"""One rule for each kind of value, wherever it is checked: a boat id is :func:`common.keys.check_id`'s rule in the
scenario loader, the boat node and the ACL generator; an MMSI, a seed and a start speed use common.validate."""

from __future__ import annotations

import math

import pytest
from hypothesis import example, given
from hypothesis import strategies as st

from common.ais.encode import VesselIdentity
from common.boat.node import NodeConfig
from common.errors import ConfigError, InvalidArgumentError
from common.keys import check_id
from common.limits import SEED_MAX
from common.scenario import parse_scenario
from common.voyage import BoatMission
from services.acl import usernames
from tests.unit.test_scenario import MINIMAL


def _accepted(check: object, value: str) -> bool:
    try:
        check(value)  # type: ignore[operator]
    except ValueError:
        return False
    return True


def _scenario_with_id(boat_id: str) -> None:
    parse_scenario(MINIMAL.replace('id = "b1"', f"id = {boat_id!r}".replace("'", '"'), 1))


_ids = st.text(alphabet="ab9_.-/ *é", min_size=0, max_size=6) | st.sampled_from(["x" * 64, "x" * 65])


@given(_ids)
@example(".hidden")
@example("-dash")
@example("ok.b-1")
@example("")
def test_every_id_check_is_check_id(boat_id: str) -> None:
    expected = _accepted(lambda v: check_id("id", v), boat_id)
    # TOML strings cannot hold every character the strategy draws unescaped: those are not ids anyway.
    if '"' not in boat_id and "\\" not in boat_id:
        assert _accepted(_scenario_with_id, boat_id) == expected, "scenario"
    assert _accepted(lambda v: NodeConfig(boat_id=v), boat_id) == expected, "boat node"
    assert _accepted(lambda v: usernames([v]), boat_id) == expected, "acl"


def test_node_config_names_the_field() -> None:
    with pytest.raises(ConfigError, match=r"^boat_id: must be 1-64"):
        NodeConfig(boat_id="-x")


@pytest.mark.parametrize("bad", [227000001.0, True, 99_999_999, 1_000_000_000, "227000001"])
def test_vessel_identity_mmsi_is_a_nine_digit_int(bad: object) -> None:
    with pytest.raises(InvalidArgumentError, match=r"^mmsi: "):
        VesselIdentity(mmsi=bad)  # type: ignore[arg-type]
    assert VesselIdentity(mmsi=227000001).mmsi == 227000001


@pytest.mark.parametrize(("seed", "ok"), [(0, True), (SEED_MAX, True), (-1, False), (SEED_MAX + 1, False)])
def test_scenario_seed_range(seed: int, ok: bool) -> None:
    text = MINIMAL.replace('name = "t"', f'name = "t"\nseed = {seed}', 1)
    if ok:
        assert parse_scenario(text).seed == seed
    else:
        with pytest.raises(ConfigError, match="seed"):
            parse_scenario(text)


@pytest.mark.parametrize("bad", [-1.0, math.nan, math.inf])
def test_boat_mission_start_speed(bad: float) -> None:
    with pytest.raises(InvalidArgumentError, match=r"^start_speed_mps: "):
        BoatMission(waypoints=((0.0, 0.0), (100.0, 0.0)), start_speed_mps=bad)
