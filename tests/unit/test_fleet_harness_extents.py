"""The offline fleet harness measures approaches with the engine's own hull sizes (EngineParams.box_params)."""

from __future__ import annotations

import dataclasses
from pathlib import Path

from common.ais.boxes import BoxParams
from common.fleet_harness import run_fleet
from common.traffic import EngineParams
from services.files import load_scenario

SCENARIO = Path(__file__).resolve().parents[2] / "deploy" / "scenarios" / "encounter_headon.toml"


def _closest_safety_m(params: EngineParams) -> float:
    run = run_fleet(load_scenario(str(SCENARIO)), traffic=False, params=params, duration_s=20.0)
    (closest,) = run.closest.values()
    return closest.safety_m


def test_safety_distance_follows_the_engines_minimum_hull_radius() -> None:
    p = EngineParams()
    big = dataclasses.replace(p, box_params=BoxParams(min_extent_m=400.0))
    # The scenario's only traffic vessel is a ship smaller than 400 m: its radius becomes the minimum.
    assert _closest_safety_m(big) == p.own_extent_m + p.margin_m + 400.0
    assert _closest_safety_m(p) < p.own_extent_m + p.margin_m + 400.0
