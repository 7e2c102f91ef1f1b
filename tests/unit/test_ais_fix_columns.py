"""The contact table's boxes columns (common.ais.boxes.FixColumns, kept from cycle to cycle and read as contacts
are heard) against the per-contact computation they replace: on random contacts of every kind and random
sequences of reports, statics, expiry and eviction, ``fix_table`` of the table, ``fix_table`` of its contacts
and the per-contact reference below give the same floats, bit for bit, and ``prune`` drops what the
reference drops."""

from __future__ import annotations

import math
from dataclasses import replace
from fractions import Fraction
from typing import Any

import numpy as np
import pyais
import pytest
from hypothesis import example, given
from hypothesis import strategies as st
from numpy.typing import NDArray

import common.ais.contacts as contacts_module
from common.ais import ContactTable, LocalFrame, TableParams
from common.ais.boxes import (
    _MAX_RANGE_M,
    _RANGE_SCALE,
    SECTOR_MANY_MIN,
    TRACK_FIXES,
    BoxParams,
    ContactBoxes,
    FixTable,
    _dead_reckoning,
    _empty,
    _mod_2pi_near,
    contact_boxes,
    contact_extent_m,
    course_sector,
    fix_table,
    frame_boxes,
    frame_fixes,
    reporting_interval_s,
    sector_box,
    track_course,
)
from common.ais.decode import MPS_PER_KNOT
from common.ais.projection import SPHERE_SCALE_HI, SPHERE_SCALE_LO, length_scale
from common.ais.records import Contact, Fix
from common.box import meet
from common.errors import InvalidArgumentError
from common.geodesy import RHO_M, enu_from_lonlat
from common.intervals import add_down, add_up, mul_bounds, mul_down, mul_up, sub_down, sub_up
from common.validate import finite_array, finite_float

_TWO_PI = 2.0 * math.pi


# ----------------------------------------------------------------------------------------------------------
# The reference: fix_table computed contact by contact and fix by fix (common.ais.boxes before its columns).


def _row_bounds(contact: Contact, msg_type: int, p: BoxParams) -> tuple[float, float]:
    if msg_type == 9:
        return p.max_speed_sar_mps, 0.0
    if msg_type == 21:
        if contact.virtual or not contact.floating:
            return 0.0, 0.0
        return p.aton_drift_mps, p.aton_swing_m
    return (p.max_speed_b_mps if contact.ais_class == "B" else p.max_speed_a_mps), 0.0


def _nan(v: float | None) -> float:
    return math.nan if v is None else v


def reference_fix_table(contacts: list[Contact], *, t_s: float, params: BoxParams) -> FixTable:
    p = params
    now = finite_float("t_s", t_s)
    chosen: list[Contact] = []
    rows: list[Fix] = []
    owners: list[int] = []
    vmax_rows: list[float] = []
    class_rows: list[str | None] = []
    swing_rows: list[float] = []
    track_rows: list[tuple[Fix, ...]] = []
    for c in contacts:
        used = False
        for fix in (c.fine, c.coarse):
            if fix is not None and now - fix.t_hi_s <= p.drop_after_s:
                track_rows.append(c.track[-TRACK_FIXES:] if fix is c.fine else ())
                rows.append(fix)
                owners.append(len(chosen))
                v_row, swing_row = _row_bounds(c, fix.report.msg_type, p)
                vmax_rows.append(v_row)
                swing_rows.append(swing_row)
                class_rows.append(c.ais_class)
                used = True
        if used:
            chosen.append(c)
    reps = [f.report for f in rows]
    lat = np.array([r.lat_deg for r in reps], dtype=np.float64)
    lon = np.array([r.lon_deg for r in reps], dtype=np.float64)
    finite_array("lat_deg", lat)
    finite_array("lon_deg", lon)
    if np.any(np.abs(lat) > 90.0):
        raise InvalidArgumentError("lat_deg", "must lie in [-90, 90]")
    res_deg = np.array([r.position_res_deg for r in reps], dtype=np.float64)
    acc_m = np.where(np.array([r.accuracy_high for r in reps], dtype=bool), p.accuracy_high_m, p.accuracy_low_m)
    sog = np.array([_nan(r.sog_mps) for r in reps], dtype=np.float64)
    sog_res = np.array([r.sog_res_mps for r in reps], dtype=np.float64)
    at_least = np.array([r.sog_at_least for r in reps], dtype=bool)
    cog = np.array([_nan(r.cog_deg) for r in reps], dtype=np.float64)
    cog_res = np.array([r.cog_res_deg for r in reps], dtype=np.float64)
    t_lo = np.array([f.t_lo_s for f in rows], dtype=np.float64)
    t_hi = np.array([f.t_hi_s for f in rows], dtype=np.float64)
    vmax = np.array(vmax_rows, dtype=np.float64)
    swing = np.array(swing_rows, dtype=np.float64)
    kind = np.array([r.msg_type for r in reps], dtype=np.int64)
    aton = kind == 21
    sar = kind == 9
    interval = np.array(
        [reporting_interval_s(k, r.msg_type, r.sog_mps, r.nav_status) for r, k in zip(reps, class_rows, strict=True)],
        dtype=np.float64,
    )
    age = now - t_hi
    stale = age > np.minimum(p.stale_after_s, np.maximum(p.stale_min_s, p.stale_factor * interval))
    known_sog = ~np.isnan(sog)
    sog0 = np.where(known_sog, sog, 0.0)
    allow = np.where(aton, 0.0, add_up(add_up(sog_res, mul_up(p.sog_abs_kn, MPS_PER_KNOT)), mul_up(p.sog_rel, sog0)))
    s_lo = np.where(known_sog & ~stale, np.maximum(0.0, sub_down(sog0, allow)), 0.0)
    s_hi = np.where(known_sog & ~at_least, add_up(sog0, allow), np.maximum(vmax, add_up(sog0, allow)))
    s_hi = np.where(stale, np.maximum(vmax, s_hi), s_hi)
    directed = known_sog & ~np.isnan(cog) & ~stale & ~sar & (sog0 >= p.cog_min_sog_kn * MPS_PER_KNOT)
    half = np.where(directed, cog_res + p.cog_allowance_deg, 180.0)
    theta_lo, width = course_sector(np.where(directed, cog, 0.0), half)
    width = np.where(directed, width, 2.0 * _TWO_PI)
    s_lo_map = mul_down(s_lo, SPHERE_SCALE_LO)
    s_hi_map = mul_up(s_hi, SPHERE_SCALE_HI)
    a0 = sector_box(s_lo_map, s_hi_map, theta_lo, width).reshape(-1, 2, 2)
    res_rad = np.radians(res_deg)
    quantum_m = np.hypot(RHO_M * res_rad, RHO_M * np.cos(np.radians(lat)) * res_rad)
    r_pos0 = add_up(mul_up(SPHERE_SCALE_HI, add_up(acc_m, swing)), quantum_m)
    # A slow vessel's course from its track, fix by fix (track_course of the fixes still fresh).
    track_half = np.full(len(rows), np.nan)
    thr = np.minimum(p.stale_after_s, np.maximum(p.stale_min_s, p.stale_factor * interval))
    for k, track in enumerate(track_rows):
        slow = (
            known_sog[k]
            and not stale[k]
            and rows[k].t_hi_s <= now
            and not at_least[k]
            and kind[k] not in (9, 21, 27)
            and sog[k] < p.cog_min_sog_kn * MPS_PER_KNOT
        )
        if not (p.track_course and slow and track):
            continue
        fresh = []
        for fix in track:
            r = fix.report
            own_thr = min(
                p.stale_after_s,
                max(
                    p.stale_min_s,
                    p.stale_factor * reporting_interval_s(class_rows[k], r.msg_type, r.sog_mps, r.nav_status),
                ),
            )
            fresh.append(now - fix.t_hi_s <= min(own_thr, float(thr[k])) and fix.t_hi_s <= now)
        entries = [*track, rows[k]]
        lonlat = np.radians([[[f.lon_deg, f.lat_deg] for f in entries]])
        radius = []
        for f in entries:
            rr = np.radians(f.report.position_res_deg)
            q = math.hypot(RHO_M * rr, RHO_M * math.cos(math.radians(f.lat_deg)) * rr)
            acc = p.accuracy_high_m if f.report.accuracy_high else p.accuracy_low_m
            radius.append(float(add_up(mul_up(SPHERE_SCALE_HI, acc), q)))
        cog_k, half_k = track_course(
            lonlat,
            t_lo_s=[[f.t_lo_s for f in entries]],
            t_hi_s=[[f.t_hi_s for f in entries]],
            radius_m=[radius],
            usable=[[*fresh, True]],
            vmax_mps=[vmax[k]],
            turn_rad=np.radians(add_up([cog_res[k]], p.cog_allowance_deg)),
        )
        if not math.isnan(half_k[0]):
            track_half[k] = half_k[0]
            t_lo_k, w_k = course_sector(cog_k, half_k)
            a0[k] = sector_box(s_lo_map[k], s_hi_map[k], t_lo_k[0], w_k[0])
    unknown = np.isnan(sog)
    top = np.where(
        unknown | stale,
        vmax,
        np.where(aton, 0.0, sog0 + sog_res + p.sog_abs_kn * MPS_PER_KNOT + p.sog_rel * sog0),
    )
    amax = p.max_speed_a_mps
    afar = ~((vmax <= amax) & unknown) & (top > amax)
    lon_r, lat_r = np.radians(lon), np.radians(lat)
    return FixTable(
        t_s=now,
        params=p,
        contacts=tuple(chosen),
        mmsi=np.array([c.mmsi for c in chosen], dtype=np.int64),
        extent_m=np.array([contact_extent_m(c, p) for c in chosen], dtype=np.float64),
        owner=np.array(owners, dtype=np.intp),
        lonlat=np.stack([lon_r, lat_r], axis=-1).reshape(-1, 2),
        unit=np.stack([np.cos(lat_r) * np.cos(lon_r), np.cos(lat_r) * np.sin(lon_r), np.sin(lat_r)], axis=-1).reshape(
            -1, 3
        ),
        afar=afar,
        top=top,
        lat=lat,
        lon=lon,
        sog=sog,
        cog=cog,
        heading=np.array([_nan(r.heading_deg) for r in reps], dtype=np.float64),
        t_lo=t_lo,
        t_hi=t_hi,
        age=age,
        stale=stale,
        a0=a0,
        s_hi_map=s_hi_map,
        swing2=2.0 * (acc_m + swing),
        r_pos0=r_pos0,
        track_half_deg=track_half,
    )


def reference_frame_boxes(
    fixes: FixTable,
    *,
    frame: LocalFrame,
    horizon_s: float,
    max_range_m: float | None = None,
    contacts: NDArray[np.bool_] | None = None,
) -> ContactBoxes:
    """frame_boxes in its per-axis, per-call form (eight corner products, np.unique of the owners, meet always)."""
    p = fixes.params
    now = fixes.t_s
    horizon = finite_float("horizon_s", horizon_s)
    if horizon < 0:
        raise InvalidArgumentError("horizon_s", f"must be >= 0, got {horizon!r}")
    max_range = p.max_range_m if max_range_m is None else max_range_m
    cand = np.arange(len(fixes.owner)) if contacts is None else np.flatnonzero(contacts[fixes.owner])
    if cand.size == 0:
        return _empty(now)
    pos_c = enu_from_lonlat(frame.origin, fixes.lonlat[cand])
    # Leave out fixes beyond max_range_m of the origin (and contacts left with no fix). The range is meant
    # for vessels (up to max_speed_a_mps); a faster contact (an aircraft, a vessel reporting more) gets the
    # extra distance it can cover over the horizon and the age of its fix.
    dist = np.hypot(pos_c[:, 0], pos_c[:, 1])
    near = dist <= max_range
    beyond = np.flatnonzero(~near & fixes.afar[cand])
    if beyond.size:
        i = cand[beyond]
        span_far = horizon + np.maximum(0.0, now - fixes.t_lo[i])
        limit = np.minimum(max_range + (fixes.top[i] - p.max_speed_a_mps) * _RANGE_SCALE * span_far, _MAX_RANGE_M)
        near[beyond] = dist[beyond] <= limit
    sel = cand[near]
    pos = pos_c[near]
    if sel.size == 0:
        return _empty(now)
    owner = fixes.owner[sel]
    kept, own = np.unique(owner, return_inverse=True)  # contacts in their order; each row's among them
    m = kept.size
    t_lo, t_hi = fixes.t_lo[sel], fixes.t_hi[sel]
    s_hi_map = fixes.s_hi_map[sel]
    a_rows = fixes.a0[sel].copy()

    # 2. the map's velocity distortion over the region the vessel can reach.
    span = np.maximum(now + horizon, t_hi) - np.minimum(now, t_lo)
    reach = np.hypot(pos[:, 0], pos[:, 1]) + fixes.swing2[sel] + s_hi_map * span
    radius = reach * (1.0 + 1e-6) + 1.0
    eps = frame.velocity_distortion(radius)
    # No bound where the region reaches a pole: |D v - v| <= (1 + k) |v| holds anyway (|D v| <= k |v|).
    grow = mul_up(np.where(np.isfinite(eps), eps, add_up(1.0, length_scale(radius))), s_hi_map)
    a_rows[:, :, 0] = sub_down(a_rows[:, :, 0], grow[:, None])
    a_rows[:, :, 1] = add_up(a_rows[:, :, 1], grow[:, None])

    # 3. position box at the fix's instant.
    k = length_scale(radius)
    r_pos = add_up(mul_up(k, fixes.r_pos0[sel]), 1e-6)
    # 4. dead reckoning over [t_s - t_hi, t_s - t_lo] (the time differences rounded outward too).
    b_rows = np.empty_like(a_rows)
    for axis in (0, 1):
        lo, hi = mul_bounds(a_rows[:, axis, 0], a_rows[:, axis, 1], sub_down(now, t_hi), sub_up(now, t_lo))
        b_rows[:, axis, 0] = add_down(sub_down(pos[:, axis], r_pos), lo)
        b_rows[:, axis, 1] = add_up(add_up(pos[:, axis], r_pos), hi)

    # Combine the fine and coarse fixes of each contact.
    first = np.full(m, -1)
    second = np.full(m, -1)
    rows_of = np.arange(own.size)
    once = np.ones(own.size, dtype=bool)
    once[1:] = own[1:] != own[:-1]  # a contact's rows are adjacent (fine before coarse)
    first[own[once]] = rows_of[once]
    second[own[~once]] = rows_of[~once]
    second = np.where(second < 0, first, second)
    a = meet(a_rows[first], a_rows[second])
    b = meet(b_rows[first], b_rows[second])

    # Nominal values of the latest fix.
    latest = np.where(t_hi[second] > t_hi[first], second, first)
    at = sel[latest]
    return ContactBoxes(
        t_s=now,
        mmsi=fixes.mmsi[kept],
        a=a,
        b=b,
        position_m=pos[latest],
        lat_deg=fixes.lat[at],
        lon_deg=fixes.lon[at],
        sog_mps=fixes.sog[at],
        cog_deg=fixes.cog[at],
        heading_deg=fixes.heading[at],
        age_s=fixes.age[at],
        stale=fixes.stale[sel[first]] & fixes.stale[sel[second]],
        extent_m=fixes.extent_m[kept],
        radius_m=np.maximum(radius[first], radius[second]),
    )


def reference_prune(table: ContactTable, t_s: float, drop_after_s: float) -> list[int]:
    gone = []
    for mmsi, c in table.items():
        fix = c.latest
        if t_s - (fix.t_hi_s if fix is not None else c.t_last_s) > drop_after_s:
            gone.append(mmsi)
    return gone


def assert_same(got: FixTable, want: FixTable) -> None:
    """Every field equal, arrays bit for bit (NaN and the sign of zeros included)."""
    for name in want.__dataclass_fields__:
        a, b = getattr(got, name), getattr(want, name)
        if isinstance(b, np.ndarray):
            assert a.dtype == b.dtype, name
            assert a.shape == b.shape, name
            assert a.tobytes() == b.tobytes(), name
        elif name == "contacts":
            assert len(a) == len(b)
            assert all(x is y for x, y in zip(a, b, strict=True)), name
        else:
            assert a == b, name


def assert_same_boxes(got: FixTable, want: FixTable) -> None:
    """frame_boxes of ``got`` and the reference of ``want`` in a few frames, ranges and contact subsets."""
    every = np.ones(len(got), dtype=bool)
    some = np.arange(len(got)) % 2 == 0
    for lat, lon, range_m, chosen in [
        (48.2, -5.0, None, None),
        (48.0, -4.0, 60_000.0, every),
        (47.5, -6.0, 30_000.0, some),
        (89.9, 0.0, None, None),
    ]:
        frame = LocalFrame.from_deg(lat, lon)
        kw: dict[str, Any] = {"frame": frame, "horizon_s": 600.0, "max_range_m": range_m, "contacts": chosen}
        a, b = frame_boxes(got, **kw), reference_frame_boxes(want, **kw)
        for name in b.__dataclass_fields__:
            x, y = getattr(a, name), getattr(b, name)
            assert np.asarray(x).tobytes() == np.asarray(y).tobytes(), name
        # The range test alone (frame_fixes), then the boxes of some of the contacts it keeps only.
        kept = frame_fixes(got, **kw)
        assert kept.mmsi.tobytes() == b.mmsi.tobytes()
        assert kept.position_m.tobytes() == b.position_m.tobytes()
        pick = np.arange(len(kept))[::-3]
        only = np.zeros(len(got), dtype=bool)
        only[kept.contact[pick]] = True
        a, b = kept.boxes(pick), reference_frame_boxes(want, **{**kw, "contacts": only})
        assert len(b) == pick.size
        for name in b.__dataclass_fields__:
            x, y = getattr(a, name), getattr(b, name)
            assert np.asarray(x).tobytes() == np.asarray(y).tobytes(), name


# ----------------------------------------------------------------------------------------------------------
# Random traffic: a few MMSIs of each kind, every report type the table keeps.

_VESSELS = [227_000_000 + k for k in range(8)]
_SAR = [111_227_001, 111_227_002]
_AIDS = [992_271_001, 992_271_002, 992_271_003]
_SPEED = st.one_of(st.none(), st.floats(0.0, 30.0), st.just(102.3), st.just(1023.0))
_COURSE = st.one_of(st.none(), st.floats(0.0, 359.9))


def _encode(fields: dict[str, Any]) -> list[str]:
    clean = {k: v for k, v in fields.items() if v is not None}
    lines: list[str] = pyais.encode_dict(clean, talker_id="AI", sentence_type="VDM")
    return lines


@st.composite
def messages(draw: st.DrawFn) -> list[str]:
    """One AIS message (its sentences) of a random kind."""
    lat = draw(st.floats(47.0, 49.5))
    lon = draw(st.floats(-6.5, -3.5))
    second = draw(st.one_of(st.integers(0, 59), st.just(60)))
    kind = draw(st.sampled_from(["A", "B", "27", "sar", "aid", "static5", "static24a", "static24b", "static19"]))
    speed, course = draw(_SPEED), draw(_COURSE)
    vessel = draw(st.sampled_from(_VESSELS))
    base = {"mmsi": vessel, "lat": lat, "lon": lon, "second": second, "accuracy": draw(st.booleans())}
    dims = {
        "to_bow": draw(st.integers(0, 300)),
        "to_stern": draw(st.integers(0, 100)),
        "to_port": draw(st.integers(0, 40)),
        "to_starboard": draw(st.integers(0, 40)),
    }
    if kind == "A":
        status = draw(st.sampled_from([0, 1, 5, 15]))
        heading = draw(st.one_of(st.none(), st.integers(0, 359)))
        msg_type = draw(st.sampled_from([1, 2, 3]))
        return _encode(
            {**base, "msg_type": msg_type, "speed": speed, "course": course, "status": status, "heading": heading}
        )
    if kind == "B":
        return _encode({**base, "msg_type": 18, "speed": speed, "course": course})
    if kind == "27":
        fields: dict[str, Any] = {"msg_type": 27, "mmsi": vessel, "lat": lat, "lon": lon, "gnss": draw(st.booleans())}
        fields |= {
            "speed": None if speed is None else min(int(speed), 62),
            "course": None if course is None else int(course),
        }
        return _encode(fields)
    if kind == "sar":
        sar = {**base, "msg_type": 9, "mmsi": draw(st.sampled_from(_SAR)), "alt": 150, "speed": speed, "course": course}
        return _encode(sar)
    if kind == "aid":
        aid = {**base, "msg_type": 21, "mmsi": draw(st.sampled_from(_AIDS)), "aid_type": draw(st.integers(0, 31))}
        aid |= {"off_position": draw(st.booleans()), "virtual_aid": draw(st.booleans())}
        return _encode(aid | (dims if draw(st.booleans()) else {}))
    if kind == "static5":
        return _encode({"msg_type": 5, "mmsi": vessel, "shipname": "SEA STAR"} | (dims if draw(st.booleans()) else {}))
    if kind == "static24a":
        return _encode({"msg_type": 24, "mmsi": vessel, "partno": 0, "shipname": "LITTLE ONE"})
    if kind == "static24b":
        return _encode({"msg_type": 24, "mmsi": vessel, "partno": 1, "ship_type": 37} | dims)
    return _encode({**base, "msg_type": 19, "speed": speed, "course": course, "shipname": "BEE"} | dims)


_STEP = st.one_of(
    st.tuples(st.just("hear"), st.lists(messages(), min_size=1, max_size=4), st.floats(0.0, 90.0)),
    st.tuples(st.just("prune"), st.floats(0.0, 900.0)),
    st.tuples(st.just("check"), st.one_of(st.floats(0.0, 60.0), st.floats(0.0, 900.0))),
)
_PARAMS = st.sampled_from(
    [BoxParams(), replace(BoxParams(), stale_factor=1.0, cog_min_sog_kn=0.5, extent_b_along_m=7.5)]
)


@given(steps=st.lists(_STEP, min_size=1, max_size=25), params=_PARAMS, chunk=st.sampled_from([0, 1, 3, 256]))
def test_the_table_columns_equal_the_per_contact_reference(
    steps: list[tuple[Any, ...]], params: BoxParams, chunk: int
) -> None:
    # Small chunks, compaction and eviction: every path of the bookkeeping runs.
    saved = contacts_module._COMPACT_MIN
    contacts_module._COMPACT_MIN = 1
    try:
        table = ContactTable(TableParams(max_contacts=6, read_chunk=chunk))
        t = 1000.0
        for step in steps:
            if step[0] == "hear":
                t += step[2]
                for sentences in step[1]:
                    for line in sentences:
                        table.ingest_line(line, t)
            elif step[0] == "prune":
                want = reference_prune(table, t + step[1], 600.0)
                assert table.prune(t + step[1], 600.0) == want
                assert not set(want) & set(table)
            else:
                at = t + step[1]
                want_ft = reference_fix_table(list(table.values()), t_s=at, params=params)
                got_ft = fix_table(table, t_s=at, params=params)
                assert_same(got_ft, want_ft)
                assert_same(fix_table(list(table.values()), t_s=at, params=params), want_ft)
                assert_same_boxes(got_ft, want_ft)
        at = t + 30.0
        assert_same(
            fix_table(table, t_s=at, params=params), reference_fix_table(list(table.values()), t_s=at, params=params)
        )
        # The table's boxes (its columns, some contacts left out) are those of the contacts themselves.
        frame = LocalFrame.from_deg(48.2, -5.0)
        some = set(list(table)[::2])
        got_boxes = table.boxes(t_s=at, frame=frame, horizon_s=600.0, params=params, only_mmsi=some)
        chosen = [c for c in table.values() if c.mmsi in some]
        want_boxes = contact_boxes(chosen, t_s=at, frame=frame, horizon_s=600.0, params=params)
        for name in want_boxes.__dataclass_fields__:
            a, b = getattr(got_boxes, name), getattr(want_boxes, name)
            assert np.asarray(a).tobytes() == np.asarray(b).tobytes(), name
    finally:
        contacts_module._COMPACT_MIN = saved


def test_the_columns_on_the_bench_traffic_equal_the_reference_fresh_and_stale() -> None:
    """10,000 contacts heard line by line (as the bench feeds them), at the cycle's time, a minute later (most
    fixes stale) and ten minutes later (all dropped)."""
    from tests.bench.bench_traffic import _nmea

    table = ContactTable()
    for line in _nmea(np.random.default_rng(11), 999.0):
        table.ingest_line(line, 1000.0)
    params = BoxParams()
    for at in (1000.0, 1061.0, 1700.0):
        got = fix_table(table, t_s=at, params=params)
        want = reference_fix_table(list(table.values()), t_s=at, params=params)
        assert_same(got, want)
    assert len(got) == 0
    assert fix_table(table, t_s=1061.0, params=params).stale.mean() > 0.9


def test_a_changed_contact_is_read_again() -> None:
    """Statics after positions (dimensions, class), a contact evicted and heard again: the columns follow."""
    table = ContactTable(TableParams(max_contacts=2))
    params = BoxParams()

    def same(at: float) -> None:
        assert_same(
            fix_table(table, t_s=at, params=params), reference_fix_table(list(table.values()), t_s=at, params=params)
        )

    a, b, c = _VESSELS[:3]
    pos = {"lat": 48.2, "lon": -5.0, "speed": 5.0, "course": 30.0, "second": 40}
    table.ingest_line(_encode({"msg_type": 1, "mmsi": a, **pos})[0], 1000.0)
    same(1000.0)
    for line in _encode({"msg_type": 5, "mmsi": a, "shipname": "S", "to_bow": 250, "to_stern": 30}):
        table.ingest_line(line, 1001.0)
    assert table[a].to_bow_m == 250
    same(1001.0)
    table.ingest_line(_encode({"msg_type": 18, "mmsi": b, **pos})[0], 1002.0)
    table.ingest_line(_encode({"msg_type": 18, "mmsi": c, **pos})[0], 1003.0)  # evicts a
    assert list(table) == [b, c]
    same(1003.0)
    table.ingest_line(_encode({"msg_type": 1, "mmsi": a, **pos})[0], 1004.0)  # a again, after c: evicts b
    assert list(table) == [c, a]
    assert table[a].to_bow_m is None
    same(1004.0)
    # A class B position report for a contact heard as class A (no static since): its class, hence its speed
    # bound, reporting interval and default hull, change with it.
    table.ingest_line(_encode({"msg_type": 18, "mmsi": a, **pos})[0], 1005.0)
    assert table[a].ais_class == "B"
    same(1005.0)
    table.ingest_line(_encode({"msg_type": 9, "mmsi": a, "alt": 100, **pos})[0], 1006.0)  # kind: a SAR aircraft
    assert table[a].kind == "sar"
    same(1006.0)


@pytest.mark.parametrize("n", [0, 1, 5])
def test_a_table_of_few_contacts(n: int) -> None:
    table = ContactTable()
    for k in range(n):
        table.ingest_line(_encode({"msg_type": 1, "mmsi": _VESSELS[k], "lat": 48.0, "lon": -5.0, "second": 1})[0], 1.0)
    params = BoxParams()
    assert_same(
        fix_table(table, t_s=2.0, params=params), reference_fix_table(list(table.values()), t_s=2.0, params=params)
    )


_FACTOR = st.one_of(
    st.floats(-1e4, 1e4),
    st.sampled_from([0.0, -0.0, 5e-324, -5e-324, 1e-200, -1e-130, 2.0**-401, 1e130, 2.0**401, -1e300]),
)


@given(
    a=st.lists(st.tuples(_FACTOR, _FACTOR), min_size=1, max_size=6),
    d=st.lists(st.tuples(_FACTOR, st.floats(0.0, 1e5)), min_size=1, max_size=6),
)
def test_dead_reckoning_is_mul_bounds(a: list[tuple[float, float]], d: list[tuple[float, float]]) -> None:
    """The two-product form of the dead reckoning gives mul_bounds' floats (zeros, signs, subnormals, huge and
    negative elapsed times included), for boxes with lower <= upper."""
    n = min(len(a), len(d))
    lo_hi = np.sort(np.array(a[:n]), axis=1)
    a_lo = np.stack([lo_hi[:, 0], lo_hi[::-1, 0]], axis=1)
    a_hi = np.stack([lo_hi[:, 1], lo_hi[::-1, 1]], axis=1)
    dd = np.array(d[:n])
    d_lo, d_hi = dd[:, :1], dd[:, :1] + dd[:, 1:]
    got = _dead_reckoning(a_lo, a_hi, d_lo, d_hi)
    want = mul_bounds(a_lo, a_hi, d_lo, d_hi)
    for x, y in zip(got, want, strict=True):
        assert x.tobytes() == y.tobytes()


# ----------------------------------------------------------------------------------------------------------
# sector_box on many arcs (a fix table's): the floats of its plain form.


def _plain_sector_box(s_lo: np.ndarray, s_hi: np.ndarray, t0: np.ndarray, w: np.ndarray) -> np.ndarray:
    """sector_box as one pass over every arc: cos and sin of every end, numpy's remainder for every axis."""
    full = w >= _TWO_PI
    t1 = t0 + w
    c0, c1, n0, n1 = np.cos(t0), np.cos(t1), np.sin(t0), np.sin(t1)

    def contains(angle: float) -> np.ndarray:
        out: np.ndarray = full | (np.remainder(angle - t0, _TWO_PI) <= w)
        return out

    cos_hi = np.where(contains(0.0), 1.0, np.maximum(c0, c1))
    cos_lo = np.where(contains(math.pi), -1.0, np.minimum(c0, c1))
    sin_hi = np.where(contains(0.5 * math.pi), 1.0, np.maximum(n0, n1))
    sin_lo = np.where(contains(1.5 * math.pi), -1.0, np.minimum(n0, n1))
    out = np.empty((*s_lo.shape, 2, 2))
    with np.errstate(over="ignore", under="ignore"):
        pad = np.nextafter(1e-12 * np.nextafter(1.0 + s_hi, np.inf), np.inf)
        for k, (lo, hi) in enumerate(((cos_lo, cos_hi), (sin_lo, sin_hi))):
            out[..., k, 0] = np.nextafter(np.nextafter(np.where(lo < 0, s_hi, s_lo) * lo, -np.inf) - pad, -np.inf)
            out[..., k, 1] = np.nextafter(np.nextafter(np.where(hi > 0, s_hi, s_lo) * hi, np.inf) + pad, np.inf)
    return out


# Angles where the axis differences land on the modulo's edges: -2 pi, 0, 2 pi (t0 = axis -+ 2 pi, axis).
_EDGES = [a + s for a in (0.0, 0.5 * math.pi, math.pi, 1.5 * math.pi) for s in (-_TWO_PI, 0.0, _TWO_PI)]
_ANGLE = st.one_of(
    st.floats(-4.0, 4.0),
    st.floats(-20.0, 20.0),
    st.sampled_from([x for e in _EDGES for x in (e, math.nextafter(e, -math.inf), math.nextafter(e, math.inf))]),
)
_WIDTH = st.one_of(
    st.floats(0.0, 7.0),
    st.sampled_from([0.0, _TWO_PI, math.nextafter(_TWO_PI, 0.0), 2.0 * _TWO_PI, math.nan]),
)


@given(
    arcs=st.lists(st.tuples(st.floats(0.0, 30.0), st.floats(0.0, 5.0), _ANGLE, _WIDTH), min_size=1, max_size=40),
    n=st.sampled_from([512, 700, 2048]),
    shuffle=st.integers(0, 2**32 - 1),
)
def test_sector_box_of_many_arcs_is_the_plain_one(
    arcs: list[tuple[float, float, float, float]], n: int, shuffle: int
) -> None:
    """Bit for bit (NaN widths, full circles, arcs whose axis differences fall on -2 pi, 0, 2 pi, ends beyond
    the near modulo's range), in arrays long enough for sector_box's many-arcs path."""
    rng = np.random.default_rng(shuffle)
    rows = np.array(arcs)[rng.integers(0, len(arcs), n)]
    s_lo, s_hi, t0, w = rows[:, 0], rows[:, 0] + rows[:, 1], rows[:, 2], rows[:, 3]
    assert t0.size >= SECTOR_MANY_MIN
    got, want = sector_box(s_lo, s_hi, t0, w), _plain_sector_box(s_lo, s_hi, t0, w)
    assert got.tobytes() == want.tobytes()
    # Two-dimensional: the same floats as row by row.
    got2 = sector_box(s_lo.reshape(2, -1), s_hi.reshape(2, -1), t0.reshape(2, -1), w.reshape(2, -1))
    assert got2.reshape(-1, 2, 2).tobytes() == want.tobytes()


@given(st.lists(st.floats(-_TWO_PI, 2.0 * _TWO_PI, exclude_max=True), min_size=1, max_size=50))
@example([-_TWO_PI, _TWO_PI, 0.0, -0.0, math.nextafter(0.0, -1.0), math.nextafter(2.0 * _TWO_PI, 0.0)])
@example([math.nextafter(_TWO_PI, 0.0), math.nextafter(-_TWO_PI, 0.0), -1e-300, 4.0 + 1.5 * math.pi])
def test_the_near_modulo_is_numpys_remainder_and_within_half_an_ulp_of_the_exact(d: list[float]) -> None:
    """_mod_2pi_near against np.remainder (the same floats, a zero's sign aside) and against exact rational
    arithmetic: the float 2 pi's exact multiple taken off, then rounded to nearest (within half an ulp)."""
    x = np.array(d)
    got, want = _mod_2pi_near(x), np.remainder(x, _TWO_PI)
    assert np.array_equal(got, want)
    two_pi = Fraction(_TWO_PI)
    for g, v in zip(got.tolist(), d, strict=True):
        exact = Fraction(v) % two_pi  # in [0, 2 pi)
        ulp = Fraction(math.ulp(g)) if g else Fraction(0)
        assert abs(Fraction(g) - exact) <= ulp / 2 or (g == _TWO_PI and exact + ulp / 2 >= two_pi)


def test_a_stale_fix_boxes_are_kept_until_the_fix_changes() -> None:
    """A stale fix's boxes, kept from the table that first found it stale, are those of the fix it has now: a
    new report (faster than the class's maximum, then slower), a class that changes (its maximum speed), an
    eviction, new params."""
    table = ContactTable(TableParams(max_contacts=2))
    params = BoxParams()
    a, b, c = _VESSELS[:3]

    def same(at: float, p: BoxParams = params) -> FixTable:
        got = fix_table(table, t_s=at, params=p)
        assert_same(got, reference_fix_table(list(table.values()), t_s=at, params=p))
        return got

    pos = {"lat": 48.2, "lon": -5.0, "course": 30.0, "second": 40}
    table.ingest_line(_encode({"msg_type": 1, "mmsi": a, "speed": 5.0, **pos})[0], 1000.0)
    assert same(1400.0).stale.all()
    slow_box = same(1450.0).a0[0].copy()  # again stale, from the kept boxes
    table.ingest_line(_encode({"msg_type": 1, "mmsi": a, "speed": 60.0, **pos})[0], 1500.0)
    fast = same(1900.0)
    assert fast.stale.all()
    assert fast.a0[0, 0, 1] > slow_box[0, 1]  # 60 kn is above the class's 25 m/s: a wider stale box
    table.ingest_line(_encode({"msg_type": 1, "mmsi": a, "speed": 5.0, **pos})[0], 2000.0)
    assert same(2400.0).a0[0].tobytes() == slow_box.tobytes()
    table.ingest_line(_encode({"msg_type": 18, "mmsi": a, "speed": 5.0, **pos})[0], 2001.0)  # now class B
    assert same(2401.0).a0[0, 0, 1] < slow_box[0, 1]
    table.ingest_line(_encode({"msg_type": 18, "mmsi": b, "speed": 5.0, **pos})[0], 2002.0)
    same(2500.0)
    table.ingest_line(_encode({"msg_type": 1, "mmsi": c, "speed": 60.0, **pos})[0], 2003.0)  # evicts a
    same(2500.0)
    same(2500.0, replace(params, max_speed_b_mps=40.0))
    same(2500.0)


def test_slow_vessels_tracks_in_the_columns_equal_the_reference() -> None:
    """Slow vessels heard every 10 s (some turning faster, one speeding up): the table's columns of their tracks,
    kept from call to call, give the reference's floats, and the slow straight ones take the track's arc."""
    table = ContactTable(TableParams(max_contacts=6))
    params = BoxParams()
    arcs = 0
    for step in range(30):
        t = 1000.0 + 10.0 * step
        for k, mmsi in enumerate(_VESSELS[:5]):
            sog_kn = 1.9 if k != 4 or step < 15 else 8.0  # the last one speeds up halfway: its track is cleared
            course = 90.0 + (40.0 * step if k == 3 else 0.0)
            north = 0.98 * 10.0 * step * math.cos(math.radians(course)) / 111_120.0
            east = 0.98 * 10.0 * step / 111_120.0 / math.cos(math.radians(48.0))
            fields = {"msg_type": 1, "mmsi": mmsi, "lat": 48.0 + 0.01 * k + north, "lon": -5.0 + east}
            fields |= {"speed": sog_kn, "course": course % 360.0, "second": int(t) % 60, "accuracy": k % 2 == 0}
            table.ingest_line(_encode(fields)[0], t)
        for at in (t, t + 25.0):
            got = fix_table(table, t_s=at, params=params)
            assert_same(got, reference_fix_table(list(table.values()), t_s=at, params=params))
            arcs += int(np.count_nonzero(~np.isnan(got.track_half_deg)))
    assert arcs > 0
    assert table[_VESSELS[4]].track == ()
    assert len(table[_VESSELS[0]].track) == TableParams().track_fixes
