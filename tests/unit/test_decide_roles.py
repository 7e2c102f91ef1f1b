"""Give-way / stand-on pairs between fleet boats (``EngineParams.fleet_roles``, docs/decisions.md §1.2):
:func:`common.traffic.decide.fleet_roles` on its own, then two fleet boats meeting head-on in the engine."""

from __future__ import annotations

import pytest

from common.messages import SafetyVerdict
from common.traffic import TrafficEngine
from common.traffic.decide import fleet_roles
from tests.unit.test_traffic_engine import engine, mission, status

# ------------------------------------------------------------------------------------------- the rule alone


def test_a_new_conflict_makes_the_boat_decided_first_stand_on() -> None:
    assert fleet_roles("a", {"b", "c"}, {}) == (True, frozenset({"b", "c"}))


def test_a_boat_blocked_only_by_boats_giving_way_to_it_stands_on() -> None:
    assert fleet_roles("a", {"b"}, {"b": {"a"}}) == (True, frozenset())


def test_a_boat_giving_way_does_not_stand_on_and_makes_no_pair() -> None:
    assert fleet_roles("b", {"a"}, {"b": {"a"}}) == (False, frozenset())


def test_giving_way_to_one_blocker_is_not_standing_on_for_the_others() -> None:
    stands_on, new = fleet_roles("b", {"a", "c"}, {"b": {"a"}})
    assert not stands_on
    assert new == {"c"}  # c is a new conflict: c gives way to b


def test_no_blocker_no_role() -> None:
    assert fleet_roles("a", set(), {"a": {"b"}}) == (False, frozenset())


# ------------------------------------------------------------------------------------------- in the engine


def _head_on(**params: object) -> TrafficEngine:
    """b1 East along y = 0 from 0, b2 on the same line from 2000 m West, both at 2.5 m/s in a northerly (beam
    reaches); b2 was sent South on an evasion a minute ago, and may drop anchor where it is, on b1's line.
    2000 m: b2's evasion box (9 m/s top speed in 5 m/s of wind, docs/decisions.md §1.6) stays clear of b1's
    anchor (from 1500 m it reaches it, and b1 evades instead: sound, not this test's case)."""
    eng = engine(100.0, **params)
    eng.on_status(status(100.0, sog=2.5))
    eng.on_status(status(100.0, 2000.0, 0.0, boat_id="b2", sog=2.5, heading_deg=270.0, cog_deg=270.0))
    eng.on_mission(mission("b2", ((2000.0, 0.0), (-1500.0, 0.0))))
    eng.on_wind("b2", 100.0, 0.0, 5.0)
    eng.boats["b2"].verdict = SafetyVerdict(
        boat_id="b2", t=40.0, horizon_s=600.0, proven_safe=True, action="evade", anchor_until=None,
        evade_course_deg=180.0, threats=(), valid_until=190.0,
    )  # fmt: skip
    eng.boats["b2"].evading_since_t = 40.0
    return eng


def test_head_on_fleet_boats_one_waits_the_other_keeps_out_of_the_way() -> None:
    eng = _head_on()
    vs = {v.boat_id: v for v in eng.cycle(100.0).verdicts}
    # b1, decided first, stands on: it waits at a proven anchor instead of the preferred evasion ...
    assert (vs["b1"].action, vs["b1"].proven_safe) == ("anchor", True)
    # ... and b2, whose line b1's anchor blocks, gives way: a proven evasion.
    assert (vs["b2"].action, vs["b2"].proven_safe) == ("evade", True)
    assert eng.boats["b2"].gives_way_to == {"b1"}
    assert eng.boats["b1"].gives_way_to == set()


def test_without_roles_the_first_boat_evades_too() -> None:
    eng = _head_on(fleet_roles=False)
    vs = {v.boat_id: v for v in eng.cycle(100.0).verdicts}
    assert (vs["b1"].action, vs["b1"].proven_safe) == ("evade", True)
    assert eng.boats["b2"].gives_way_to == set()


def test_the_stand_on_boat_does_not_wait_for_a_boat_that_stays_where_it_is() -> None:
    """b2 anchored on b1's line (a fixed plan): waiting for it could last for ever, so b1 decides as any
    boat (the preferred evasion)."""
    eng = _head_on()
    eng.boats["b2"].verdict = eng.boats["b2"].verdict.model_copy(  # type: ignore[union-attr]
        update={"action": "anchor", "evade_course_deg": None, "anchor_until": 640.0}
    )
    eng.boats["b2"].gives_way_to.add("b1")
    vs = {v.boat_id: v for v in eng.cycle(100.0).verdicts}
    assert (vs["b1"].action, vs["b1"].proven_safe) == ("evade", True)


def test_the_give_way_boat_forgets_its_pair_once_its_line_is_proven() -> None:
    eng = _head_on()
    eng.cycle(100.0)
    assert eng.boats["b2"].gives_way_to == {"b1"}
    # b1 is gone (forgotten: no status for long): b2's line is proven again.
    del eng.boats["b1"]
    assert eng.on_status(status(160.0, 1400.0, 0.0, boat_id="b2", sog=2.5, heading_deg=270.0, cog_deg=270.0)) == ""
    eng.on_wind("b2", 160.0, 0.0, 5.0)
    vs = {v.boat_id: v for v in eng.cycle(160.0).verdicts}
    assert (vs["b2"].action, vs["b2"].proven_safe) == ("normal", True)
    assert eng.boats["b2"].gives_way_to == set()


@pytest.mark.parametrize("value", [1, "yes", None])
def test_fleet_roles_must_be_a_bool(value: object) -> None:
    from common.errors import InvalidArgumentError
    from common.traffic import EngineParams

    with pytest.raises(InvalidArgumentError, match="fleet_roles"):
        EngineParams(fleet_roles=value)  # type: ignore[arg-type]


def test_two_boats_anchored_on_each_others_line_do_not_wait_for_each_other() -> None:
    """Both anchored (their verdicts and statuses: the traffic service back after an outage, the stale-verdict
    policy anchored them) on each other's line: b1, decided first, stands on; b2 gives way to it, so it keeps
    out of the way (a proven evasion) rather than staying at its anchor, where both would wait for ever."""
    eng = engine(100.0)
    assert eng.on_status(status(100.0, sog=0.0, mode="anchor")) == ""
    assert eng.on_status(status(100.0, 1500.0, 0.0, boat_id="b2", sog=0.0, heading_deg=270.0, mode="anchor")) == ""
    eng.on_mission(mission("b2", ((1500.0, 0.0), (-1500.0, 0.0))))
    eng.on_wind("b2", 100.0, 0.0, 5.0)
    for b in ("b1", "b2"):
        eng.boats[b].verdict = SafetyVerdict(
            boat_id=b, t=40.0, horizon_s=600.0, proven_safe=True, action="anchor", anchor_until=640.0,
            evade_course_deg=None, threats=(), valid_until=190.0,
        )  # fmt: skip
    for t in (100.0, 160.0):
        vs = {v.boat_id: v for v in eng.cycle(t).verdicts}
        assert eng.boats["b2"].gives_way_to == {"b1"}
        assert (vs["b2"].action, vs["b2"].proven_safe) == ("evade", True), t


def test_a_forgotten_boat_leaves_no_pair_behind() -> None:
    """b2 gave way to b1; b1 is forgotten (no status for drop_after_s) while b2, stale, is not decided (so
    its line is not proven again): the pair goes with b1, and a boat b1 coming back later starts afresh."""
    eng = _head_on()
    eng.cycle(100.0)
    assert eng.boats["b2"].gives_way_to == {"b1"}
    t = 100.0 + eng.params.drop_after_s + 1.0
    assert eng.on_status(status(t - 200.0, 1400.0, 0.0, boat_id="b2", sog=2.5, heading_deg=270.0)) == ""
    eng.cycle(t)
    assert "b1" not in eng.boats
    assert eng.boats["b2"].gives_way_to == set()
