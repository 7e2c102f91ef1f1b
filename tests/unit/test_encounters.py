"""Encounter events (common/encounters.py): CPA against exact and dense computations, the event logic."""

from __future__ import annotations

import math
from fractions import Fraction

import numpy as np
import pytest
from hypothesis import example, given
from hypothesis import strategies as st

from common import encounters as enc
from common.encounters import EncounterParams, EncounterTracker, Fleet, passed, rank, relative_bearing_deg
from common.errors import InvalidArgumentError
from common.messages import EncounterEvent, decode, encode


def _fleet(
    t: float, tracks: list[tuple[str, bool, tuple[float, float], tuple[float, float]]], noise: np.ndarray | None = None
) -> Fleet:
    """Vessels on straight tracks p(t) = p0 + v t; boats first, as Fleet requires."""
    tracks = sorted(tracks, key=lambda tr: not tr[1])
    xy = np.array([[p[0] + v[0] * t, p[1] + v[1] * t] for _, _, p, v in tracks], dtype=float)
    if noise is not None:
        xy = xy + noise
    v = np.array([v for *_, v in tracks], dtype=float)
    heading = np.degrees(np.arctan2(v[:, 0], v[:, 1])) % 360.0
    return Fleet(
        ids=[i for i, *_ in tracks],
        n_boats=sum(1 for tr in tracks if tr[1]),
        xy_m=xy,
        v_mps=v,
        heading_deg=heading,
    )


def _exact_cpa(p: tuple[Fraction, Fraction], w: tuple[Fraction, Fraction], t0: Fraction, t1: Fraction) -> Fraction:
    """Squared CPA distance of d(t) = p + w t over [t0, t1], in exact arithmetic."""
    ww = w[0] * w[0] + w[1] * w[1]
    t = t0 if ww == 0 else min(t1, max(t0, -(p[0] * w[0] + p[1] * w[1]) / ww))
    x, y = p[0] + w[0] * t, p[1] + w[1] * t
    return x * x + y * y


coord = st.floats(-5000, 5000, allow_nan=False)
speed = st.floats(-30, 30, allow_nan=False)


@given(px=coord, py=coord, wx=speed, wy=speed, dt=st.floats(0.1, 100))
@example(px=100.0, py=0.0, wx=0.0, wy=0.0, dt=1.0)  # no relative motion
@example(px=0.0, py=0.0, wx=1.0, wy=1.0, dt=1.0)  # collision at t0
@example(px=-10.0, py=0.0, wx=20.0, wy=0.0, dt=1.0)  # passes through the origin mid-segment
def test_segment_cpa_is_the_exact_cpa_of_two_straight_tracks(
    px: float, py: float, wx: float, wy: float, dt: float
) -> None:
    d0, d1 = (px, py), (px + wx * dt, py + wy * dt)
    s, dist = enu_segment = enc.segment_cpa(d0, d1)
    assert 0.0 <= s <= 1.0
    fx = (Fraction(d1[0]) - Fraction(d0[0]), Fraction(d1[1]) - Fraction(d0[1]))
    exact = math.sqrt(float(_exact_cpa((Fraction(d0[0]), Fraction(d0[1])), fx, Fraction(0), Fraction(1))))
    assert dist == pytest.approx(exact, rel=1e-9, abs=1e-6), enu_segment


def test_tracker_cpa_matches_dense_sampling_of_a_crossing() -> None:
    # Boat north at 2 m/s, ship west at 8 m/s, sampled every 5 s (an AIS rate): the CPA lies between samples.
    tracks = [("b1", True, (0.0, -600.0), (0.0, 2.0)), ("228000001", False, (1500.0, 130.0), (-8.0, 0.0))]
    tracker = EncounterTracker()
    events = []
    for k in range(81):
        events += tracker.update(5.0 * k, _fleet(5.0 * k, tracks))
    assert len(events) == 1
    ev = events[0]
    t = np.linspace(0, 400, 400_001)
    d = np.hypot((1500 - 8 * t) - 0.0, 130.0 - (-600 + 2 * t))
    assert ev.distance_m == pytest.approx(d.min(), abs=1e-3)
    assert ev.t_cpa_s == pytest.approx(t[d.argmin()], abs=2e-3)
    assert ev.rank == "near_miss" if d.min() <= 100 else "encounter"
    assert ev.a.id == "b1"
    assert ev.b.kind == "contact"
    # The ship crossed ahead of the boat's bow: it reached x=0 at t=187.5 s, when the boat was at y=-225 < 130.
    assert ev.a.other_passed == "ahead"
    # and the boat crossed astern of the ship, which was heading west.
    assert ev.b.other_passed == "astern"


def test_passed_and_bearing_geometry() -> None:
    # Heading North; the other 100 m to the East moving West: crosses our heading line 0 m... ahead of us.
    assert passed(0.0, 100.0, 50.0, -5.0, 0.0) == "ahead"
    assert passed(0.0, 100.0, -50.0, -5.0, 0.0) == "astern"
    assert passed(0.0, 30.0, 0.0, 0.0, -4.0) == "alongside"  # head-on, passing to starboard
    assert relative_bearing_deg(0.0, 100.0, 0.0) == pytest.approx(90.0)
    assert relative_bearing_deg(90.0, 0.0, 100.0) == pytest.approx(270.0)
    assert 0.0 <= relative_bearing_deg(359.9999999999, 0.0, 1.0) < 360.0


@given(d=st.floats(0, 5000), e=st.floats(0, 5000))
def test_rank_is_monotone_in_distance(d: float, e: float) -> None:
    order = {"collision": 0, "near_miss": 1, "encounter": 2, None: 3}
    p = EncounterParams()
    lo, hi = sorted((d, e))
    assert order[rank(lo, p)] <= order[rank(hi, p)]


@given(
    miss=st.floats(0, 1500),
    angle=st.floats(0, 2 * math.pi),
    rel_speed=st.floats(0.5, 15),
    noise_m=st.floats(0, 7.4),
    seed=st.integers(0, 2**32 - 1),
    dt=st.sampled_from([1.0, 5.0]),
)
@example(miss=1000.0, angle=0.0, rel_speed=1.0, noise_m=7.4, seed=1, dt=1.0)  # at the encounter range's edge
@example(miss=0.0, angle=1.0, rel_speed=3.0, noise_m=0.0, seed=1, dt=1.0)
def test_one_event_per_encounter_despite_jitter(
    miss: float, angle: float, rel_speed: float, noise_m: float, seed: int, dt: float
) -> None:
    """Straight tracks with position errors below opening_m / 4 on each vessel: exactly one event when the
    true CPA is within the encounter range by more than the noise, none when beyond it by more."""
    rng = np.random.default_rng(seed)
    c, s = math.cos(angle), math.sin(angle)
    v = (rel_speed * c, rel_speed * s)
    p0 = (-v[0] * 300 - miss * s, -v[1] * 300 + miss * c)  # CPA at t = 300 s, distance miss
    tracks = [("b1", True, (0.0, 0.0), (0.0, 0.0)), ("b2", True, p0, v)]
    tracker = EncounterTracker()
    events = []
    steps = round(600 / dt)
    for k in range(1, steps + 1):
        t = k * dt
        noise = rng.uniform(-1, 1, size=(2, 2)) * noise_m / math.sqrt(2)
        events += tracker.update(t, _fleet(t, tracks, noise))
    events += tracker.flush(600.0 + dt)
    if miss <= 1000.0 - 2 * noise_m:
        assert len(events) == 1, events
        assert abs(events[0].distance_m - miss) <= 2 * noise_m + 1e-6
        assert abs(events[0].t_cpa_s - 300.0) <= 600.0
    elif miss > 1000.0 + 2 * noise_m:
        assert events == []
    else:
        assert len(events) <= 1


@given(x=coord, y=coord, vx=speed, vy=speed)
def test_a_boat_pair_gives_the_same_event_whatever_the_ids(x: float, y: float, vx: float, vy: float) -> None:
    def run(first: str, second: str) -> list[enc.Encounter]:
        tracks = [(first, True, (0.0, 0.0), (1.0, 0.0)), (second, True, (x, y), (vx, vy))]
        tracker = EncounterTracker()
        out = []
        for k in range(200):
            out += tracker.update(float(k * 5), _fleet(float(k * 5), tracks))
        return out + tracker.flush(1000.0)

    one, two = run("a", "b"), run("b", "a")
    assert len(one) == len(two)
    for e1, e2 in zip(one, two, strict=True):
        assert e1.distance_m == pytest.approx(e2.distance_m, abs=1e-9)
        assert e1.t_cpa_s == pytest.approx(e2.t_cpa_s, abs=1e-9)
        assert e1.a.id == "a"
        assert e2.a.id == "a"
        assert (e1.a.x_m, e1.b.x_m) == pytest.approx((e2.b.x_m, e2.a.x_m), abs=1e-9)


def test_a_pair_that_closes_again_is_a_second_encounter_and_a_lost_vessel_ends_one() -> None:
    tracker = EncounterTracker()

    def fleet(r: float) -> Fleet:
        return Fleet(
            ids=["b1", "1"],
            n_boats=1,
            xy_m=np.array([[0.0, 0.0], [r, 0.0]]),
            v_mps=np.zeros((2, 2)),
            heading_deg=np.zeros(2),
        )

    events = []
    for t, r in enumerate([900, 500, 300, 305, 330, 400, 310, 200, 250]):
        events += tracker.update(float(t), fleet(float(r)))
    assert [round(e.distance_m) for e in events] == [300, 200]
    assert [e.end for e in events] == ["opened", "opened"]
    tracker.update(9.0, fleet(150.0))
    alone = Fleet(ids=["b1"], n_boats=1, xy_m=np.zeros((1, 2)), v_mps=np.zeros((1, 2)), heading_deg=np.zeros(1))
    assert tracker.update(10.0, alone) == []
    lost = tracker.update(100.0, alone)
    assert [(e.end, round(e.distance_m)) for e in lost] == [("lost", 150)]


def test_event_wire_round_trip_and_argument_checks() -> None:
    tracks = [("b1", True, (0.0, 0.0), (0.0, 1.0)), ("228000001", False, (50.0, 100.0), (0.0, -1.0))]
    tracker = EncounterTracker()
    events = []
    for k in range(1, 200):
        events += tracker.update(float(k), _fleet(float(k), tracks))
    assert len(events) == 1
    msg = enc.to_event(events[0], source="sim", latlon_deg=lambda x, y: (48.0 + y / 111e3, -5.0 + x / 74e3))
    assert msg.rank == "near_miss"
    assert msg.distance_m == pytest.approx(50.0)
    assert msg.a.other_passed == "alongside"
    assert msg.a.bearing_deg == pytest.approx(90.0)
    assert decode(EncounterEvent, encode(msg)) == msg
    with pytest.raises(InvalidArgumentError, match="collision_m"):
        EncounterParams(collision_m=200.0)
    with pytest.raises(InvalidArgumentError, match="t_s"):
        tracker.update(1.0, _fleet(1.0, tracks))
    with pytest.raises(InvalidArgumentError, match="ids"):
        Fleet(ids=["a", "a"], n_boats=2, xy_m=np.zeros((2, 2)), v_mps=np.zeros((2, 2)), heading_deg=np.zeros(2))


def test_a_fast_crossing_between_two_sparse_samples_is_found() -> None:
    """A ship at 60 m/s seen once a minute passes 500 m from a still boat between two samples, both 1.87 km
    away (beyond the watch range): the segment between them still gives the exact CPA."""
    tracks = [("b1", True, (0.0, 0.0), (0.0, 0.0)), ("228000001", False, (500.0, -1800.0), (0.0, 60.0))]
    tracker = EncounterTracker()
    events = []
    for k in range(4):
        events += tracker.update(60.0 * k, _fleet(60.0 * k, tracks))
    assert len(events) == 1
    assert events[0].distance_m == pytest.approx(500.0)
    assert events[0].t_cpa_s == pytest.approx(30.0)
    assert events[0].end == "left"
