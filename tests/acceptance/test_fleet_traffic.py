"""The demo scenario with the traffic service in the loop, in one process (common.fleet_harness).

The real Zenoh path is covered by tests/integration (test_traffic_scenarios.py, test_demo.py); this runs the
same pure service logic deterministically and fast, so that the *rate* of anchors can be asserted: boxes that
are sound but loose (a reaching boat boxed as if it could sail backwards) make every boat anchor for boats
kilometres away, and nothing else shows it.
"""

from __future__ import annotations

from pathlib import Path

import pytest

from common.encounters import DEFAULT_ENCOUNTER_M
from common.fleet_harness import run_fleet
from services.files import load_scenario

SCENARIOS = Path(__file__).resolve().parents[2] / "deploy" / "scenarios"

pytestmark = pytest.mark.xdist_group("fleet_traffic")


def test_demo_with_traffic_finishes_every_leg_without_needless_anchors() -> None:
    run = run_fleet(load_scenario(str(SCENARIOS / "demo.toml")))
    assert run.legs_done == run.legs_total, run.legs_done
    # The demo's boats are 1.4 km or more apart and the traffic lanes 9 km south; two coasters pass 500-700 m
    # from molene and ouessant in the first minute (the demo's encounter events) and head away from the fleet.
    closest = min(a.distance_m for a in run.board.approaches.values())
    assert closest > 300.0
    coasters = {o: a.distance_m for (_, o), a in run.board.approaches.items() if "LE FOUR" in o or "BENIGUET" in o}
    assert len(coasters) == 2
    assert min(coasters.values()) < DEFAULT_ENCOUNTER_M, coasters
    total = sum(run.verdict_actions.values())
    assert run.cycles >= 15
    assert total >= 5 * 15
    # Measured: 105 of 125 verdicts normal, two 10-minute anchors (molene at t = 65 s, for vaimos 3 km away: the
    # next legs' strips allow for the turn at each waypoint; ouessant for the coaster passing it), every boat done
    # at t = 1489 s. Loose boxes made it 174 of 225 normal, several anchors per boat.
    assert run.verdict_actions.get("normal", 0) >= 0.8 * total, run.verdict_actions
    assert sum(run.board.anchors.values()) <= 3, run.board.anchors
    assert run.violations == []


def test_head_on_encounter_is_avoided_and_would_collide_without() -> None:
    scenario = load_scenario(str(SCENARIOS / "encounter_headon.toml"))
    off = run_fleet(scenario, traffic=False)
    on = run_fleet(scenario, traffic=True)
    closest_off = min(a.distance_m for a in off.board.approaches.values())
    closest_on = min(a.distance_m for a in on.board.approaches.values())
    assert closest_off < 20.0  # the scenario is a real encounter
    assert closest_on > 100.0
    assert on.verdict_actions.get("anchor", 0) + on.verdict_actions.get("evade", 0) > 0
    assert on.violations == []
