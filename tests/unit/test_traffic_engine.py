"""The traffic engine: sharding, the paper's decision (normal/anchor), evasion, bad statuses, stale contacts."""

from __future__ import annotations

import math
import zlib

import attrs
import numpy as np
import pyais
import pytest
from hypothesis import example, given
from hypothesis import strategies as st

from common.ais.encode import NmeaEncoder, VesselFix, VesselIdentity
from common.errors import InvalidArgumentError
from common.geodesy import lonlat_from_enu
from common.messages import BoatStatus, Mission, SafetyVerdict, Waypoint, wire_ais_name
from common.traffic import (
    CycleCancelledError,
    EngineParams,
    TrafficEngine,
    in_shard,
    parse_shard,
    shard_of,
)

ORIGIN = (math.radians(-4.95), math.radians(48.25))
BOAT_MMSI = 227900001


def latlon(east_m: float, north_m: float) -> tuple[float, float]:
    lon, lat = lonlat_from_enu(ORIGIN, np.array([east_m, north_m]))
    return math.degrees(float(lat)), math.degrees(float(lon))


def status(
    t: float, east_m: float = 0.0, north_m: float = 0.0, *, boat_id: str = "b1", sog: float = 4.0, **kw: object
) -> BoatStatus:
    lat, lon = latlon(east_m, north_m)
    fields: dict[str, object] = {
        "boat_id": boat_id,
        "mmsi": BOAT_MMSI if boat_id == "b1" else None,
        "t": t,
        "lat_deg": lat,
        "lon_deg": lon,
        "heading_deg": 90.0,
        "sog_mps": sog,
        "cog_deg": 90.0,
        "mode": "follow",
        "leg_index": 0,
        "cross_track_m": 0.0,
        "tack": 1,
        "anchor_until": None,
    }
    fields.update(kw)
    return BoatStatus.model_validate(fields)


def mission(boat_id: str = "b1", points: tuple[tuple[float, float], ...] = ((0.0, 0.0), (3000.0, 0.0))) -> Mission:
    wps = tuple(Waypoint(lat_deg=latlon(*p)[0], lon_deg=latlon(*p)[1]) for p in points)
    return Mission(boat_id=boat_id, mission_id="m1", waypoints=wps)


def ais(mmsi: int, east_m: float, north_m: float, cog_deg: float, sog_mps: float, t_s: float) -> str:
    lat, lon = latlon(east_m, north_m)
    enc = NmeaEncoder()
    ident = VesselIdentity(mmsi=mmsi, name="X", length_m=20.0, beam_m=6.0)
    lines = enc.static(ident) + enc.position(ident, VesselFix(lat, lon, sog_mps, cog_deg), t_s)
    return "\r\n".join(lines) + "\r\n"


def engine(t: float = 100.0, **params: object) -> TrafficEngine:
    # These tests feed every contact before the first cycle: no heard window (tested on its own) unless asked.
    params.setdefault("heard_s", 0.0)
    eng = TrafficEngine(EngineParams(**params))  # type: ignore[arg-type]
    assert eng.on_status(status(t)) == ""
    eng.on_mission(mission())
    eng.on_wind("b1", t, 0.0, 5.0)  # a northerly: the line East is a beam reach
    return eng


def verdict(eng: TrafficEngine, t: float) -> SafetyVerdict:
    (v,) = eng.cycle(t).verdicts
    return v


# ------------------------------------------------------------------------------------------ sharding


def test_shards_split_by_crc32_and_are_stable() -> None:
    ids = [f"boat{i}" for i in range(200)]
    counts = [sum(in_shard(b, (i, 3)) for b in ids) for i in range(3)]
    assert sum(counts) == 200
    assert min(counts) > 40
    assert shard_of("vaimos", 5) == (zlib.crc32(b"vaimos") * 5) >> 32  # not hash(): the same in every process
    # The scenario ids split over two shards (crc % 2 would put them all on shard 0: even CRCs).
    ids2 = ["stbd", "port", "east", "south", "clear", "headon", "astern", "reach", "run", "beat"]
    assert {shard_of(b, 2) for b in ids2} == {0, 1}


@pytest.mark.parametrize("text", ["", "1", "2/2", "-1/3", "a/b", "1/0", "1/2/3"])
def test_bad_shard_is_rejected_naming_it(text: str) -> None:
    with pytest.raises(InvalidArgumentError, match="shard"):
        parse_shard(text)


def test_good_shard_parses() -> None:
    assert parse_shard("1/4") == (1, 4)


# ------------------------------------------------------------------------------------------ decisions


def test_open_sea_is_proven_safe_and_normal() -> None:
    eng = engine()
    eng.ingest_nmea(ais(228000001, 0.0, 9000.0, 0.0, 5.0, 100.0), 101.0)  # far North, heading away
    v = verdict(eng, 100.0)
    assert v.proven_safe
    assert v.action == "normal"
    assert v.threats == ()
    assert v.valid_until == pytest.approx(100.0 + 150.0)
    assert v.horizon_s == 600.0


def test_a_vessel_crossing_our_line_ahead_anchors_us_and_is_named() -> None:
    eng = engine(prefer_evasion=False)  # the anchor (a proven evasion is preferred by default)
    # From the South at 5 m/s, crossing our line at x = 1200 m after 300 s, when we get there at 4 m/s.
    eng.ingest_nmea(ais(228000002, 1200.0, -1500.0, 0.0, 5.0, 100.0), 101.0)
    v = verdict(eng, 100.0)
    assert v.action == "anchor"
    assert v.threats == (228000002,)
    assert v.anchor_until == pytest.approx(700.0)
    assert v.proven_safe  # anchoring 1200 m from its track is proven safe
    # The paper's Step 2: the anchor lasts 10 minutes whatever the next checks say.
    eng.on_status(status(160.0))
    assert verdict(eng, 160.0).action == "anchor"


def test_an_mmsi_beyond_nine_digits_is_an_obstacle_but_never_named() -> None:
    # 30 bits hold MMSIs up to 1,073,741,823; the wire schema stops at 999,999,999. Such a transmitter is still a
    # vessel: proven against, but left out of the threats and the snapshot (or every cycle would fail).
    eng = engine(prefer_evasion=False)  # the anchor (a proven evasion is preferred by default)
    lines = ais(228000002, 1200.0, -1500.0, 0.0, 5.0, 100.0).split("\r\n")
    position = pyais.decode(lines[-2])
    odd = pyais.encode_msg(attrs.evolve(position, mmsi=1_033_306_403), sentence_type="VDM")[0]  # type: ignore[call-arg]
    assert eng.ingest_nmea(odd + "\r\n", 101.0) == 1
    result = eng.cycle(100.0)
    (v,) = result.verdicts
    assert v.action == "anchor"  # as for the same vessel with a 9-digit MMSI (the test above)
    assert v.threats == ()
    assert result.snapshot.contacts == ()


def test_anchor_ends_and_the_line_is_checked_again() -> None:
    eng = engine(prefer_evasion=False)  # the anchor (a proven evasion is preferred by default)
    eng.ingest_nmea(ais(228000002, 1200.0, -1500.0, 0.0, 5.0, 100.0), 101.0)
    assert verdict(eng, 100.0).action == "anchor"
    # Ten minutes later the vessel is 3 km North of our line: resume.
    eng.on_status(status(700.0))
    eng.on_wind("b1", 700.0, 0.0, 5.0)  # a wind of ten minutes ago would count as unknown (wind_stale_s)
    eng.ingest_nmea(ais(228000002, 1200.0, 1500.0, 0.0, 5.0, 700.0), 701.0)
    v = verdict(eng, 700.0)
    assert v.action == "normal"
    assert v.proven_safe


def test_a_vessel_heading_for_us_makes_us_evade() -> None:
    eng = engine()
    eng.ingest_nmea(ais(228000003, 2500.0, 0.0, 270.0, 5.0, 100.0), 101.0)  # head-on, on our line
    v = verdict(eng, 100.0)
    assert v.action == "evade"
    assert v.proven_safe
    assert v.evade_course_deg is not None
    # Never into the wind: the no-go zone is within 60 deg (+5 margin) of North (the wind comes from North).
    off = abs((v.evade_course_deg + 180.0) % 360.0 - 180.0)
    assert off >= 65.0 - 1e-6
    assert v.threats == (228000003,)


def test_without_evasion_nothing_proven_is_said_so() -> None:
    eng = engine(evade=False)
    eng.ingest_nmea(ais(228000003, 2500.0, 0.0, 270.0, 5.0, 100.0), 101.0)
    v = verdict(eng, 100.0)
    assert v.action == "anchor"
    assert not v.proven_safe
    assert v.threats == (228000003,)


def test_overtaking_from_astern_is_a_threat_to_the_anchor_too() -> None:
    eng = engine(evade=False)
    eng.ingest_nmea(ais(228000004, -2000.0, 0.0, 90.0, 8.0, 100.0), 101.0)  # astern, faster, on our line
    v = verdict(eng, 100.0)
    # Neither the line nor the anchor is proven; both are on the vessel's track (nominally, it reaches both),
    # so the fallback takes the first (the line: ahead of the vessel for longer; docs/decisions.md §1.3).
    assert v.action in ("normal", "anchor")
    assert not v.proven_safe
    assert 228000004 in v.threats


def test_our_own_ais_report_is_no_threat() -> None:
    eng = engine()
    eng.ingest_nmea(ais(BOAT_MMSI, 0.0, 0.0, 90.0, 4.0, 100.0), 101.0)  # our own transponder, heard
    v = verdict(eng, 100.0)
    assert v.action == "normal"
    assert v.threats == ()


def test_two_fleet_boats_on_crossing_lines() -> None:
    eng = engine(prefer_evasion=False)  # the anchor (a proven evasion is preferred by default)
    eng.on_status(status(100.0, 1200.0, -1200.0, boat_id="b2", heading_deg=0.0, cog_deg=0.0))
    eng.on_mission(mission("b2", ((1200.0, -1200.0), (1200.0, 1800.0))))
    eng.on_wind("b2", 100.0, 270.0, 5.0)
    vs = {v.boat_id: v for v in eng.cycle(100.0).verdicts}
    assert set(vs) == {"b1", "b2"}
    # b1 (decided first) gives way; b2 then sees b1's anchor and is proven safe on its line.
    assert vs["b1"].action == "anchor"
    assert vs["b1"].proven_safe
    assert vs["b2"].action == "normal"
    assert vs["b1"].threats == ()  # b2 has no MMSI: it cannot be named, but it still counts


@pytest.mark.parametrize("after_calls", [0, 1, 2])
def test_a_cancelled_cycle_raises_and_returns_nothing(after_calls: int) -> None:
    """``cancelled`` is asked before the group and before each boat (b1, b2): true at any of them stops it."""
    eng = engine()
    eng.on_status(status(100.0, 1200.0, -1200.0, boat_id="b2", heading_deg=0.0, cog_deg=0.0))
    eng.on_mission(mission("b2", ((1200.0, -1200.0), (1200.0, 1800.0))))
    calls: list[int] = []

    def cancelled() -> bool:
        calls.append(1)
        return len(calls) > after_calls

    with pytest.raises(CycleCancelledError, match="cancelled"):
        eng.cycle(100.0, cancelled=cancelled)
    assert len(calls) == after_calls + 1
    assert len(eng.cycle(100.0, cancelled=lambda: False).verdicts) == 2  # a later cycle still works


def test_refined_slices_never_prove_less_than_proposition_1() -> None:
    # Every slice lies inside the horizon, so what k = 1 proves, k = 16 proves too (and sometimes more).
    rng = np.random.default_rng(5)
    lines = "".join(
        ais(228000100 + n, x, y, cog, sog, 100.0)
        for n, (x, y, cog, sog) in enumerate(rng.uniform((-4000, -4000, 0, 1), (4000, 4000, 360, 8), (40, 4)).tolist())
    )

    def unproven(k: int) -> int:
        eng = engine(slices=k)
        eng.ingest_nmea(lines, 101.0)
        return eng.cycle(100.0).stats.pairs_unproven

    coarse, fine = unproven(1), unproven(16)
    assert 0 < fine <= coarse


def test_verdicts_only_for_our_shard() -> None:
    eng = engine(shard=(shard_of("b1", 2) ^ 1, 2))
    assert eng.cycle(100.0).verdicts == ()


# ------------------------------------------------------------------------------------------ bad input


def test_status_with_nonsense_is_rejected() -> None:
    eng = engine()
    assert "moved" in eng.on_status(status(101.0, 5000.0, 0.0))  # 5 km in one second
    assert "older" in eng.on_status(status(50.0))
    assert "ahead" in eng.on_status(status(100.0 + 1e6))
    assert "0, 0" in eng.on_status(status(102.0).model_copy(update={"lat_deg": 0.0, "lon_deg": 0.0}))
    assert eng.boats["b1"].status.t == 100.0


def test_contact_without_speed_or_course_gets_the_maximal_box() -> None:
    eng = engine()
    lat, lon = latlon(5000.0, 5000.0)
    # SOG "not available" (102.3 kn) and COG "not available" (360 deg), as a real transponder may send.
    from pyais import encode_dict

    raw = encode_dict(
        {"msg_type": 1, "mmsi": 228000006, "lat": lat, "lon": lon, "speed": 102.3, "course": 360.0, "second": 40},
        talker_id="AI",
        sentence_type="VDM",
    )
    eng.ingest_nmea("\r\n".join(raw), 101.0)
    snap = eng.cycle(100.0).snapshot
    (c,) = snap.contacts
    assert c.sog_mps is None
    assert c.cog_deg is None
    a = np.asarray(c.box.a_mps)
    assert a[0, 0] <= -25.0
    assert a[0, 1] >= 25.0
    assert a[1, 0] <= -25.0
    assert a[1, 1] >= 25.0


def test_a_contact_that_stops_reporting_goes_stale_then_is_dropped() -> None:
    eng = engine()
    eng.ingest_nmea(ais(228000007, 3000.0, 3000.0, 0.0, 5.0, 100.0), 101.0)
    assert len(eng.cycle(100.0).snapshot.contacts) == 1
    eng.on_status(status(500.0))
    (c,) = eng.cycle(500.0).snapshot.contacts
    assert c.age_s > 360.0
    a = np.asarray(c.box.a_mps)
    assert a[0, 0] <= -25.0  # stale: every direction at up to the class maximum
    eng.on_status(status(800.0))
    assert eng.cycle(800.0).snapshot.contacts == ()
    assert 228000007 not in eng.table


def test_boats_without_status_for_long_are_forgotten() -> None:
    eng = engine()
    eng.on_status(status(100.0, boat_id="b2"))
    eng.on_status(status(900.0))
    assert [v.boat_id for v in eng.cycle(900.0).verdicts] == ["b1"]
    assert "b2" not in eng.boats


def test_malformed_nmea_never_raises() -> None:
    eng = engine()
    for junk in (b"", b"garbage", b"!AIVDM,1,1,,A,zzzz,0*00", "\x00\xff".encode("latin-1"), b"$GPRMC,,,*00"):
        eng.ingest_nmea(junk, 101.0)
    assert verdict(eng, 100.0).action == "normal"
    assert eng.table.decoder.stats.failed >= 3


def test_params_are_validated_naming_the_field() -> None:
    with pytest.raises(InvalidArgumentError, match="period_s"):
        EngineParams(period_s=0.0)
    with pytest.raises(InvalidArgumentError, match="slices"):
        EngineParams(slices=0)
    with pytest.raises(InvalidArgumentError, match="shard"):
        EngineParams(shard=(2, 2))
    with pytest.raises(InvalidArgumentError, match="t_s"):
        engine().cycle(math.nan)


def test_window_boxes_hold_every_sampled_trajectory() -> None:
    # Pieces starting inside windows, with and without 0 in the velocity box: sample straight-line motions
    # inside each piece and check the window boxes (and the may-anchor boxes) hold them.
    from common.traffic.reach import Traj, may_anchor, time_grid

    rng = np.random.default_rng(3)
    grid = time_grid(EngineParams())
    for _ in range(30):
        pieces = []
        for t0, t1 in ((0.0, 35.0), (35.0, 600.0), (180.0, 600.0)):
            a = np.sort(rng.uniform(-6, 6, (2, 2)), axis=1)
            b = np.sort(rng.uniform(-500, 500, (2, 2)), axis=1)
            pieces.append((t0, t1, a, b))
        traj = Traj(tuple(pieces), pieces[0][3])
        wa, wb = traj.windows(grid)
        ma, mb = may_anchor(wa, wb, 50.0)
        for t0, t1, a, b in pieces:
            v = rng.uniform(a[:, 0], a[:, 1])
            p0 = rng.uniform(b[:, 0], b[:, 1])
            for tau in np.linspace(t0, t1, 40):
                m = p0 + (tau - t0) * v
                for box_a, box_b in ((wa, wb), (ma, mb)):
                    # Windows are closed: at a boundary, the window on either side may hold the boat.
                    held = False
                    for w, (g0, g1) in enumerate(grid):
                        if not g0 <= tau <= g1:
                            continue
                        lo = box_b[w, :, 0] + np.minimum(box_a[w, :, 0] * (tau - g0), box_a[w, :, 1] * (tau - g0))
                        hi = box_b[w, :, 1] + np.maximum(box_a[w, :, 0] * (tau - g0), box_a[w, :, 1] * (tau - g0))
                        held |= bool(np.all(lo - 1e-6 <= m) and np.all(m <= hi + 1e-6))
                    assert held, (tau, m)


def test_window_boxes_with_leg_regions_hold_every_sampled_trajectory() -> None:
    # Leg pieces clipped to their strips (regions): a boat on the current leg from t = 0, and one that
    # enters a later leg at some T >= t0 at a point of b (0 in a); each is on its piece only while inside
    # the region (it switches legs when it leaves, never to come back). The window boxes must hold it.
    from common.traffic.reach import Traj, may_anchor, time_grid

    rng = np.random.default_rng(11)
    grid = time_grid(EngineParams())
    for _ in range(40):
        a0 = np.sort(rng.uniform(-6, 6, (2, 2)), axis=1)
        b0 = np.sort(rng.uniform(-50, 50, (2, 2)), axis=1)
        a1 = np.sort(rng.uniform(-6, 6, (2, 2)), axis=1)
        a1[:, 0] = np.minimum(a1[:, 0], 0.0)
        a1[:, 1] = np.maximum(a1[:, 1], 0.0)
        b1 = np.sort(rng.uniform(-50, 50, (2, 2)), axis=1) + rng.uniform(-800, 800, 2)[:, None]
        t1 = float(rng.choice([35.0, 120.0, 240.0]))
        r0 = np.stack([b0[:, 0] - rng.uniform(0, 1500, 2), b0[:, 1] + rng.uniform(0, 1500, 2)], axis=-1)
        r1 = np.stack([b1[:, 0] - rng.uniform(0, 1500, 2), b1[:, 1] + rng.uniform(0, 1500, 2)], axis=-1)
        pieces = ((0.0, 600.0, a0, b0), (t1, 600.0, a1, b1))
        traj = Traj(pieces, b0, (r0, r1))
        wa, wb = traj.windows(grid)
        ma, mb = may_anchor(wa, wb, 50.0)
        starts = [(0.0, a0, rng.uniform(b0[:, 0], b0[:, 1]), r0)]
        starts.append((float(rng.uniform(t1, 600.0)), a1, rng.uniform(b1[:, 0], b1[:, 1]), r1))
        checked = 0
        for enter, a, p0, reg in starts:
            v = rng.uniform(a[:, 0], a[:, 1])
            for tau in np.linspace(enter, 600.0, 60):
                m = p0 + (tau - enter) * v
                if not (np.all(reg[:, 0] <= m) and np.all(m <= reg[:, 1])):
                    break  # left the leg: on another piece from now on
                checked += 1
                for box_a, box_b in ((wa, wb), (ma, mb)):
                    held = False
                    for w, (g0, g1) in enumerate(grid):
                        if not g0 <= tau <= g1:
                            continue
                        lo = box_b[w, :, 0] + np.minimum(box_a[w, :, 0] * (tau - g0), box_a[w, :, 1] * (tau - g0))
                        hi = box_b[w, :, 1] + np.maximum(box_a[w, :, 0] * (tau - g0), box_a[w, :, 1] * (tau - g0))
                        held |= bool(np.all(lo - 1e-6 <= m) and np.all(m <= hi + 1e-6))
                    assert held, (enter, tau, m)
        assert checked > 0


def test_demo_like_fleet_far_from_traffic_sails_normal() -> None:
    # The default demo's layout (deploy/scenarios/demo.toml): five boats 3 km apart on 3-leg missions of
    # 1.2-1.5 km legs in a 5 m/s northerly, shipping lanes 9 and 11 km to the South. Nothing can meet
    # within 10 minutes, so every boat must be told "normal", cycle after cycle (boxes of the later legs, or
    # of the current leg carried on past its end, would spread over 3-4 km, make every fleet boat a threat to
    # every other and anchor all of them from the 2nd cycle on).
    boats = {
        "vaimos": ((0.0, 0.0), (0.0, 1200.0), (1200.0, 1200.0), (0.0, 0.0)),
        "breizh": ((3000.0, 0.0), (4500.0, 0.0), (4500.0, -1500.0), (3000.0, 0.0)),
        "iroise": ((-3000.0, 0.0), (-2200.0, 800.0), (-1400.0, 0.0), (-3000.0, 0.0)),
        "ouessant": ((0.0, -3000.0), (0.0, -4500.0), (-1000.0, -3500.0), (0.0, -3000.0)),
        "molene": ((0.0, 3000.0), (-1200.0, 3700.0), (-1200.0, 2500.0), (0.0, 3000.0)),
    }
    lanes = [(228100001 + k, -8000.0 + 4000.0 * k, -9000.0, 270.0, 7.0) for k in range(4)]
    lanes += [(228100011 + k, -8000.0 + 4000.0 * k, -11000.0, 90.0, 6.5) for k in range(4)]
    eng = TrafficEngine(EngineParams(heard_s=0.0))
    sog = 4.0
    counts = {"normal": 0, "anchor": 0, "evade": 0}
    for n, t in enumerate((65.0, 125.0, 185.0, 245.0, 305.0)):
        for k, (bid, pts) in enumerate(boats.items()):
            (x0, y0), (x1, y1) = pts[0], pts[1]
            f = sog * t / math.hypot(x1 - x0, y1 - y0)  # still on the first leg at t = 305 s
            cog = math.degrees(math.atan2(x1 - x0, y1 - y0)) % 360.0
            st = status(t, x0 + f * (x1 - x0), y0 + f * (y1 - y0), boat_id=bid, sog=sog, cog_deg=cog, heading_deg=cog)
            assert eng.on_status(st.model_copy(update={"mmsi": 227900001 + k})) == ""
            eng.on_wind(bid, t, 0.0, 5.0)
            if n == 0:
                eng.on_mission(mission(bid, pts))
            # The fleet's own class B reports are heard too (and must not count: fresh statuses win).
            eng.ingest_nmea(ais(227900001 + k, x0 + f * (x1 - x0), y0 + f * (y1 - y0), cog, sog, t - 3.0), t - 2.0)
        for mmsi, x, y, cog, speed in lanes:
            dx = speed * (t - 5.0) * (-1.0 if cog == 270.0 else 1.0)
            eng.ingest_nmea(ais(mmsi, x + dx, y, cog, speed, t - 5.0), t - 4.0)
        result = eng.cycle(t)
        assert len(result.verdicts) == 5
        for v in result.verdicts:
            counts[v.action] += 1
            assert v.action == "normal", (t, v.boat_id, v.action, v.threats)
            assert v.proven_safe
            assert v.threats == ()
    assert counts["normal"] == 25


def test_a_boat_that_just_switched_legs_is_boxed_with_its_turn() -> None:
    """A status with a new leg index starts the turn allowance: for switch_turn_s the current leg's box holds
    every position within v_max of the turn's time, and its velocity box holds 0 (docs/traffic.md §3.1)."""
    from common.traffic.reach import line_traj, time_grid

    points = ((0.0, 0.0), (1500.0, 0.0), (1500.0, 3000.0))

    def first_window(switched: bool) -> tuple[np.ndarray, np.ndarray]:
        eng = TrafficEngine(EngineParams(heard_s=0.0))
        assert eng.on_status(status(100.0, 1490.0, 0.0, leg_index=0 if switched else 1)) == ""
        eng.on_mission(mission(points=points))
        eng.on_wind("b1", 100.0, 0.0, 5.0)
        assert eng.on_status(status(101.0, 1505.0, 0.0, leg_index=1)) == ""
        boat = eng.boats["b1"]
        frame = eng.frame_for([boat])
        grid = time_grid(eng.params)
        a, b = line_traj(boat, frame, eng.geometry(boat, frame, 101.0), eng.params, grid).windows(grid)
        return a[0], b[0]

    a_turn, b_turn = first_window(True)
    _a_plain, b_plain = first_window(False)
    assert np.all(b_turn[:, 0] <= b_plain[:, 0])
    assert np.all(b_turn[:, 1] >= b_plain[:, 1])
    width_turn = b_turn[:, 1] - b_turn[:, 0]
    width_plain = b_plain[:, 1] - b_plain[:, 0]
    assert np.all(width_turn >= width_plain + 2 * 6.0 * 25.0)  # v_max >= 6 m/s in 5 m/s of wind, 25 s
    assert np.all(a_turn[:, 0] <= 0.0)
    assert np.all(a_turn[:, 1] >= 0.0)


# ------------------------------------------------------------------------------------------ the wind


def _tight(wind: bool) -> TrafficEngine:
    """A boat doing 2 m/s on a line due East, a ship 1 km ahead steaming away at 16 kn."""
    eng = TrafficEngine(EngineParams(heard_s=0.0))
    st_ = status(100.0, sog=2.0, wind_from_deg=0.0, wind_speed_mps=5.0) if wind else status(100.0, sog=2.0)
    assert eng.on_status(st_) == ""
    eng.on_mission(mission())
    eng.ingest_nmea(ais(228000009, 1000.0, 0.0, 90.0, 16.0 * 0.514444, 100.0), 100.5)
    return eng


def test_a_ship_steaming_away_ahead_is_no_threat_when_the_status_carries_the_wind() -> None:
    eng = _tight(wind=True)
    result = eng.cycle(100.0)
    (v,) = result.verdicts
    assert (v.action, v.proven_safe, v.threats) == ("normal", True, ())
    assert result.stats.without_wind == ()


def test_a_boat_without_wind_is_boxed_by_the_rated_wind_counted_and_logged(caplog: pytest.LogCaptureFixture) -> None:
    eng = _tight(wind=False)
    with caplog.at_level("WARNING", logger="common.traffic.engine"):
        result = eng.cycle(100.0)
        eng.cycle(160.0)
    assert result.stats.without_wind == ("b1",)
    # Logged once, not every cycle; the bound is that of the rated wind (1.6 x 25 + 1.0 m/s).
    lines = [r.getMessage() for r in caplog.records if "no wind known" in r.getMessage()]
    assert len(lines) == 1
    assert "41.0 m/s" in lines[0]
    # 41 m/s in any direction reaches the ship: not proven on the line (sound, not tight).
    (v,) = result.verdicts
    assert v.action != "normal"
    # Its wind arrives by status: known again.
    assert eng.on_status(status(170.0, 140.0, sog=2.0, wind_from_deg=0.0, wind_speed_mps=5.0)) == ""
    assert eng.cycle(170.0).stats.without_wind == ()


def test_the_rated_wind_bounds_what_the_boat_model_sails() -> None:
    # The premise (docs/traffic.md §3.10, tests/unit/test_traffic_top_speed.py): the boat's speed over ground
    # at wind w is at most boat_speed_per_wind w + boat_speed_abs_mps;
    # unknown wind takes the rated one, so any wind up to it is covered.
    eng = _tight(wind=False)
    (boat,) = eng.boats.values()
    frame = eng.frame_for([boat])
    g = eng.geometry(boat, frame, 100.0)
    p = eng.params
    assert g.psi is None
    for w in (0.0, 5.0, 10.0, 20.0, p.rated_wind_mps):
        assert p.boat_speed_per_wind * w + p.boat_speed_abs_mps <= g.v_max


def test_a_fresher_sensor_frame_wins_over_the_status_wind() -> None:
    eng = _tight(wind=True)
    (boat,) = eng.boats.values()
    assert eng.on_wind("b1", 105.0, 180.0, 8.0) == ""  # a southerly from the sensors, newer
    speed = boat.wind_speed_mps
    assert speed is not None
    assert speed > 5.0
    assert eng.on_status(status(103.0, 6.0, sog=2.0, wind_from_deg=0.0, wind_speed_mps=5.0)) == ""
    assert boat.wind_t_s == 105.0  # the older status wind was not taken
    assert boat.wind_speed_mps == speed
    assert eng.on_status(status(110.0, 20.0, sog=2.0, wind_from_deg=0.0, wind_speed_mps=5.0)) == ""
    assert boat.wind_t_s == 110.0  # now the status is the newer


@given(
    st.floats(allow_nan=True, allow_infinity=True),
    st.floats(allow_nan=True, allow_infinity=True),
    st.floats(allow_nan=True, allow_infinity=True),
)
@example(math.nan, 0.0, 5.0)
@example(100.0, math.nan, 5.0)
@example(100.0, 0.0, math.nan)
@example(math.inf, 0.0, 5.0)
@example(100.0, -math.inf, 5.0)
@example(100.0, 0.0, math.inf)
@example(100.0, -0.0, -0.0)
@example(1.7e308, 1.7e308, 1.7e308)
@example(100.0, 1.7e308, 100.0)
def test_on_wind_never_raises_and_keeps_the_wind_finite(t: float, wind_from: float, speed: float) -> None:
    eng = engine()
    why = eng.on_wind("b1", t, wind_from, speed)
    valid = all(math.isfinite(x) for x in (t, wind_from, speed)) and 0.0 <= speed <= 100.0
    assert (why == "") == valid
    boat = eng.boats["b1"]
    assert boat.wind_psi_rad is not None
    assert math.isfinite(boat.wind_psi_rad)
    assert boat.wind_speed_mps is not None
    assert 0.0 <= boat.wind_speed_mps <= 100.0
    eng.cycle(100.0)  # and the cycle still runs


def test_an_aid_to_navigation_with_a_long_name_is_shown_by_it_and_a_cycle_still_runs() -> None:
    # Type 21 carries 20 characters of name and up to 14 more in its extension: 34 in all on the wire.
    eng = engine()
    lat, lon = latlon(1200.0, 800.0)
    fields: dict[str, str | int | float | bytes | bool] = {"type": 21, "mmsi": 992271234, "aid_type": 1, "second": 10}
    fields |= {"name": "ABCDEFGHIJKLMNOPQRST", "name_ext": "UVWXYZ0123", "lat": lat, "lon": lon}
    lines = pyais.encode_dict(fields, sentence_type="VDM")
    assert eng.ingest_nmea("\r\n".join(lines) + "\r\n", 101.0) == 1
    result = eng.cycle(100.0)
    assert [c.name for c in result.snapshot.contacts] == ["ABCDEFGHIJKLMNOPQRSTUVWXYZ0123"]


@pytest.mark.parametrize(
    ("raw", "wire"),
    [(None, None), ("EVER DIADEM@@@@", "EVER DIADEM"), ("@@@@", None), ("X" * 35, None), ("BAD\x01NAME", None)],
)
def test_names_the_wire_cannot_carry_are_left_out(raw: str | None, wire: str | None) -> None:
    assert wire_ais_name(raw) == wire


@pytest.mark.parametrize("text", ["０/２", "1/²", "١/٢", "1/2/3", "1/", "-1/2", "1/" + "9" * 12])
def test_a_shard_takes_ascii_digits_only(text: str) -> None:
    with pytest.raises(InvalidArgumentError, match="shard"):
        parse_shard(text)
