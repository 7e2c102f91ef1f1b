"""A faster vessel overtaking from astern under late statuses and verdicts, in one process (common.fleet_harness).

The scenario of tests/integration/test_traffic_scenarios.py (deploy/scenarios/encounter_all.toml: among others
a 12 m/s vessel 4.5 km astern of a boat sailing 4 m/s on the vessel's track), its traffic service's options
(8 slices), with statuses and verdicts up to 10 s late and the boats' statuses every 20-30 simulated seconds
(the real services at 20-30x). Nothing is proven for that boat for minutes, so the nominal fallback decides
(docs/decisions.md §1.3). These delay seeds are those whose fallback choices brought the vessel nearest
the boat before the fallback's time slack (safety distance 23.4 m): at 290f345 seed 13 (4.0 m) and seed 20
with statuses every 30 s (27.8 m); at a0ee078 seed 23 (1.6 m; 6.6 m with statuses every 30 s) and seed 34
(39.4 m; 18.4 m with a slack of 60 s).
"""

from __future__ import annotations

from pathlib import Path

import pytest

from common.fleet_harness import run_fleet
from common.traffic import EngineParams
from services.files import load_scenario

SCENARIO = Path(__file__).resolve().parents[2] / "deploy" / "scenarios" / "encounter_all.toml"
#: Beyond the safety distance (hulls + margin), what every boat keeps: the seeds here kept 100 m or more.
KEEP_M = 25.0

pytestmark = pytest.mark.xdist_group("fleet_traffic")


@pytest.mark.parametrize(
    ("delay_seed", "status_period_s"), [(13, 20.0), (20, 30.0), (23, 20.0), (23, 30.0), (34, 20.0)]
)
def test_the_boat_overtaken_keeps_clear_of_the_vessel_under_late_inputs(
    delay_seed: int, status_period_s: float
) -> None:
    run = run_fleet(
        load_scenario(str(SCENARIO)),
        params=EngineParams(slices=8),
        max_status_delay_s=10.0,
        max_verdict_delay_s=10.0,
        status_period_s=status_period_s,
        delay_seed=delay_seed,
    )
    # The encounter was one: the boat was given evasions or anchors, and unproven ones (the fallback's).
    astern = [v for v in run.checks if v.boat_id == "astern"]
    assert any(v.action != "normal" for v in astern)
    assert any(not v.proven_safe for v in astern)
    for boat, closest in run.closest.items():
        assert closest.distance_m >= closest.safety_m + KEEP_M, (boat, closest)
    assert run.violations == []
