"""Demo table and metrics from a synthetic BoatStatus stream with known answers."""

from __future__ import annotations

import math
from dataclasses import dataclass

import pytest

from common.demo_table import BoatTrack, FleetBoard, render_metrics, render_progress

R = 6_371_000.0


@dataclass(frozen=True)
class S:
    boat_id: str
    t: float
    lat_deg: float
    lon_deg: float
    sog_mps: float = 1.0
    mode: str = "follow"
    leg_index: int = 0
    cross_track_m: float = 0.0
    tack: int = 1


def flat(p: tuple[float, float], q: tuple[float, float]) -> float:
    # Equator: lon radians * R are metres East; an independent oracle for these tests.
    return math.hypot((q[0] - p[0]) * R, (q[1] - p[1]) * R)


def east(x_m: float) -> float:
    return math.degrees(x_m / R)


def test_distance_is_sampled_above_noise() -> None:
    track = BoatTrack(boat_id="a", legs_total=1, distance_fn=flat)
    # 1 m/s due East for 100 s at 10 Hz, with +-3 m of alternating "GPS noise" North.
    for k in range(1001):
        noise = 3.0 if k % 2 else -3.0
        track.add(S("a", k * 0.1, math.degrees(noise / R), east(k * 0.1)))
    # Summing every hop would give about 600 m; the sampled track is close to the true 100 m.
    assert track.distance_m == pytest.approx(100.0, abs=20.0)


def test_rms_max_and_corridor_time_weighted() -> None:
    track = BoatTrack(boat_id="a", legs_total=3, corridor_m=50.0, distance_fn=flat)
    # |e| = 10 m for 30 s, then 100 m for 10 s (outside the 50 m corridor), then a last sample.
    t = 0.0
    for _ in range(30):
        track.add(S("a", t, 0.0, 0.0, cross_track_m=-10.0))
        t += 1.0
    for _ in range(10):
        track.add(S("a", t, 0.0, 0.0, cross_track_m=100.0))
        t += 1.0
    track.add(S("a", t, 0.0, 0.0, cross_track_m=0.0))
    m = track.metrics()
    assert m.follow_time_s == pytest.approx(40.0)
    assert m.rms_e_m == pytest.approx(math.sqrt((30 * 100 + 10 * 10_000) / 40))
    assert m.max_e_m == pytest.approx(100.0)
    assert m.in_corridor_pct == pytest.approx(75.0)


def test_gaps_are_capped() -> None:
    track = BoatTrack(boat_id="a", legs_total=1, max_gap_s=5.0, distance_fn=flat)
    track.add(S("a", 0.0, 0.0, 0.0, cross_track_m=60.0))
    track.add(S("a", 1000.0, 0.0, 0.0, cross_track_m=0.0))
    assert track.metrics().follow_time_s == pytest.approx(5.0)


def test_tacks_legs_and_done() -> None:
    track = BoatTrack(boat_id="a", legs_total=3, distance_fn=flat)
    seq = [(0, 1), (0, -1), (0, 1), (1, 1), (1, -1), (2, -1)]  # 3 tack changes within legs
    for k, (leg, q) in enumerate(seq):
        track.add(S("a", float(k), 0.0, 0.0, leg_index=leg, tack=q))
    assert track.metrics().tacks == 3
    assert track.legs_done == 2
    done_before = track.done
    track.add(S("a", 10.0, 0.0, 0.0, leg_index=2, mode="done"))
    assert (done_before, track.done) == (False, True)
    assert track.metrics().legs_done == 3


def test_stale_and_duplicate_statuses_ignored() -> None:
    track = BoatTrack(boat_id="a", legs_total=1, distance_fn=flat)
    track.add(S("a", 5.0, 0.0, 0.0))
    track.add(S("a", 5.0, 0.0, east(1000.0)))
    track.add(S("a", 4.0, 0.0, east(1000.0)))
    assert track.statuses == 1
    assert track.distance_m == 0.0


def test_board_routes_and_counts_unknown() -> None:
    board = FleetBoard.for_boats([("a", 2, 50.0), ("b", 3, 50.0)], distance_fn=flat)
    board.add(S("a", 1.0, 0.0, 0.0, mode="done"))
    board.add(S("zz", 1.0, 0.0, 0.0))
    assert board.unknown == 1
    done_before = board.all_done
    board.add(S("b", 2.0, 0.0, 0.0, mode="done"))
    assert (done_before, board.all_done) == (False, True)
    assert board.sim_time_s == 2.0


def test_render_progress_lines() -> None:
    board = FleetBoard.for_boats([("vaimos", 3, 50.0), ("breizh", 3, 50.0)], distance_fn=flat)
    board.add(S("vaimos", 12.5, 0.0, 0.0, sog_mps=1.234, leg_index=1, cross_track_m=-7.25))
    lines = render_progress(board)
    assert len(lines) == 4
    assert "12.5" in lines[0]
    row = lines[2].split()
    assert row == ["vaimos", "2/3", "follow", "7.2", "1.23", "0"]
    assert lines[3].split()[:3] == ["breizh", "-", "wait"]


def test_render_metrics_lines() -> None:
    track = BoatTrack(boat_id="vaimos", legs_total=3, distance_fn=flat)
    track.add(S("vaimos", 0.0, 0.0, 0.0, cross_track_m=4.0))
    track.add(S("vaimos", 10.0, 0.0, east(500.0), cross_track_m=4.0, mode="done", leg_index=2))
    lines = render_metrics([track.metrics(), BoatTrack(boat_id="x", legs_total=2, distance_fn=flat).metrics()])
    assert lines[1].split() == ["vaimos", "3/3", "500", "4.0", "4.0", "100.0", "%", "0"]
    assert lines[2].split()[:4] == ["x", "0/2", "0", "-"]


def test_encounter_tally_counts_by_rank_per_boat_and_keeps_the_closest() -> None:
    from common.approaches import EncounterTally
    from common.messages import EncounterEvent

    def event(source: str, a: str, b: str, kind: str, d: float, t: float) -> EncounterEvent:
        v = {
            "lat_deg": 48.0,
            "lon_deg": -5.0,
            "sog_mps": 2.0,
            "cog_deg": None,
            "heading_deg": None,
            "bearing_deg": None,
            "other_passed": None,
        }
        rank = "collision" if d <= 10 else "near_miss" if d <= 100 else "encounter"
        return EncounterEvent.model_validate({
            "source": source, "t": t + 5, "t_cpa": t, "rank": rank, "end": "opened", "distance_m": d,
            "relative_speed_mps": 1.0,
            "a": {"kind": "boat", "id": a, "name": a, "mmsi": None, **v},
            "b": {"kind": kind, "id": b, "name": "SHIP" if kind == "contact" else b, "mmsi": None, **v},
        })  # fmt: skip

    tally = EncounterTally(source="sim")
    tally.add(event("sim", "b1", "228000001", "contact", 450.0, 100.0))
    tally.add(event("sim", "b1", "b2", "boat", 60.0, 200.0))
    tally.add(event("sim", "b2", "228000001", "contact", 5.0, 300.0))
    tally.add(event("traffic", "b1", "228000001", "contact", 1.0, 300.0))  # another source: not counted
    assert tally.counts == {"collision": 1, "near_miss": 1, "encounter": 1}
    assert tally.per_boat["b1"] == {"collision": 0, "near_miss": 1, "encounter": 1}
    assert tally.per_boat["b2"] == {"collision": 1, "near_miss": 1, "encounter": 0}
    assert tally.closest["b1"] == (60.0, "b2", 200.0)
    assert tally.closest["b2"] == (5.0, "SHIP (228000001)", 300.0)
    lines = tally.render(["b1", "b2", "b3"])
    assert lines[0] == "encounter events (sim): 1 collisions, 1 near misses, 1 encounters"
    assert lines[2].split()[:4] == ["b1", "0", "1", "1"]
    assert "60.0 m to b2 at t=200 s" in lines[2]
    assert lines[4].split() == ["b3", "0", "0", "0", "-"]
