"""The offline harness's checks against the truth (common.approaches): they must be able to fail."""

from __future__ import annotations

import math

from common.approaches import check_verdict, closest_approach
from common.messages import SafetyVerdict, SimTruth, TruthBoat, TruthTraffic
from common.traffic import EngineParams
from tests.bench.bench_encounters_decisions import SCENARIO, load, scenario_toml

P = EngineParams()
MMSI = 228000001
EXTENT_M = 10.0


def _motion(xy: tuple[float, float]) -> dict[str, float]:
    # Only the ids, t and x/y matter to the checks; the rest is a plausible still vessel.
    return {
        "lat_deg": 48.0,
        "lon_deg": -5.0,
        "x_m": xy[0],
        "y_m": xy[1],
        "vx_mps": 0.0,
        "vy_mps": 0.0,
        "sog_mps": 0.0,
        "cog_deg": 0.0,
        "heading_deg": 0.0,
    }


def _truth(t: float, boat_xy: tuple[float, float], ship_xy: tuple[float, float]) -> SimTruth:
    boat = TruthBoat(
        boat_id="b", mmsi=None, speed_mps=0.0, rudder_rad=0.0, sail_max_rad=0.0, command="fresh", **_motion(boat_xy)
    )
    ship = TruthTraffic(mmsi=MMSI, name="SHIP", **_motion(ship_xy))
    return SimTruth(
        t=t,
        origin_lat_deg=48.0,
        origin_lon_deg=-5.0,
        wind_from_deg=0.0,
        wind_speed_mps=5.0,
        boats=(boat,),
        traffic=(ship,),
    )


def _verdict(proven: bool) -> SafetyVerdict:
    return SafetyVerdict(
        boat_id="b",
        t=0.0,
        horizon_s=600.0,
        proven_safe=proven,
        action="normal",
        anchor_until=None,
        evade_course_deg=None,
        threats=(),
        valid_until=150.0,
    )


def test_a_proven_verdict_the_truth_comes_within_the_safety_distance_of_is_a_violation() -> None:
    safety_m = P.own_extent_m + P.margin_m + EXTENT_M
    truths = [_truth(float(k), (0.0, 0.0), (1000.0 - 100.0 * k, 0.0)) for k in range(11)]  # passes through us
    check = check_verdict(_verdict(True), truths, P, {MMSI: EXTENT_M})
    assert check.closest_m == 0.0
    assert check.safety_m == safety_m
    assert check.closest_m < check.safety_m  # FleetRun.violations counts it
    closest = closest_approach("b", truths, P, {MMSI: EXTENT_M})
    assert (closest.distance_m, closest.t_s, closest.to) == (0.0, 10.0, f"SHIP ({MMSI})")


def test_a_vessel_passing_clear_is_no_violation_and_its_distance_is_reported() -> None:
    truths = [_truth(float(k), (0.0, 0.0), (100.0 * k, 500.0)) for k in range(11)]
    check = check_verdict(_verdict(True), truths, P, {MMSI: EXTENT_M})
    assert check.closest_m == 500.0
    assert check.closest_m >= check.safety_m
    assert math.isfinite(closest_approach("b", truths, P, {MMSI: EXTENT_M}).distance_m)


def test_the_committed_encounter_bench_scenario_is_what_its_generator_writes() -> None:
    assert SCENARIO.read_text() == scenario_toml()
    assert len(load().boats) == 16


def test_a_verdict_is_checked_over_its_horizon_only_and_the_run_over_every_truth() -> None:
    # The ship passes through us 100 s after the verdict's horizon ends: the verdict was right, the run was not.
    after_s = P.horizon_s + 100.0
    truths = [_truth(t, (0.0, 0.0), (max(0.0, 1000.0 - t), 0.0)) for t in (0.0, P.horizon_s, after_s, 1000.0)]
    check = check_verdict(_verdict(True), truths, P, {MMSI: EXTENT_M})
    assert check.closest_m == 1000.0 - P.horizon_s
    assert check.closest_m >= check.safety_m
    closest = closest_approach("b", truths, P, {MMSI: EXTENT_M})
    assert (closest.distance_m, closest.t_s) == (0.0, 1000.0)
