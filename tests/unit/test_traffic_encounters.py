"""The demo's end-of-run figures: anchors per boat, closest approaches from the truth."""

from __future__ import annotations

from common.approaches import EncounterBoard
from common.messages import SafetyVerdict, SimTruth, TruthBoat, TruthTraffic


def _truth(t: float, boat_x: float, vessel_x: float) -> SimTruth:
    common = {"lat_deg": 48.0, "lon_deg": -5.0, "y_m": 0.0, "vx_mps": 1.0, "vy_mps": 0.0, "sog_mps": 1.0}
    return SimTruth(
        t=t,
        origin_lat_deg=48.0,
        origin_lon_deg=-5.0,
        wind_from_deg=0.0,
        wind_speed_mps=5.0,
        boats=(
            TruthBoat(
                boat_id="b1",
                mmsi=None,
                x_m=boat_x,
                cog_deg=90.0,
                heading_deg=90.0,
                speed_mps=1.0,
                rudder_rad=0.0,
                sail_max_rad=0.5,
                command="fresh",
                **common,
            ),
        ),
        traffic=(TruthTraffic(mmsi=228000001, name="SHIP", x_m=vessel_x, cog_deg=270.0, heading_deg=270.0, **common),),
    )


def _verdict(t: float, action: str) -> SafetyVerdict:
    return SafetyVerdict.model_validate(
        {
            "boat_id": "b1",
            "t": t,
            "horizon_s": 600.0,
            "proven_safe": action != "anchor",
            "action": action,
            "anchor_until": t + 600.0 if action == "anchor" else None,
            "evade_course_deg": 180.0 if action == "evade" else None,
            "threats": [],
            "valid_until": t + 150.0,
        }
    )


def test_counts_anchor_starts_and_finds_the_closest_approach() -> None:
    board = EncounterBoard(near_m=500.0)
    for k, (bx, vx) in enumerate([(0.0, 900.0), (100.0, 500.0), (200.0, 260.0), (300.0, 100.0)]):
        board.add_truth(_truth(float(k), bx, vx))
    for t, action in [(0, "normal"), (60, "anchor"), (120, "anchor"), (180, "evade"), (240, "normal"), (300, "anchor")]:
        board.add_verdict(_verdict(float(t), action))
    assert board.anchors == {"b1": 2}
    assert board.evasions == {"b1": 1}
    assert board.unproven == {"b1": 3}
    text = "\n".join(board.render())
    assert "SHIP (228000001)" in text
    assert "60.0 m at t=2 s" in text
