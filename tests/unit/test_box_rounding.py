"""Every widening and shift of a box outside the collision kernel rounds outward (docs/traffic.md §3.9).

Each site is tested against exact rational arithmetic (``fractions.Fraction``): for random floats, the float
box must contain the exact one. The first test is the counterexample that showed the need. The box
operations are :mod:`common.box`'s and the one-step rounding :mod:`common.intervals`' (tests/unit/test_intervals.py
tests the scalar operations); :mod:`common.traffic.reach` imports them (the first test below checks they are the
same functions, so testing one tests the other).
"""

from __future__ import annotations

import math
from fractions import Fraction

import numpy as np
from hypothesis import example, given
from hypothesis import strategies as st

from common import box, intervals
from common.ais import ContactTable, LocalFrame, boxes
from common.ais.encode import NmeaEncoder, VesselFix, VesselIdentity
from common.ais.projection import SPHERE_SCALE_HI, length_scale
from common.collision import collision_free
from common.intervals import sub_down, sub_up
from common.traffic import reach


def test_reach_uses_the_one_box_module() -> None:
    for name in ("affine", "grow", "meet", "point_box", "shift", "square"):
        assert getattr(reach, name) is getattr(box, name), name
    assert reach.box_hull is box.hull
    for name in ("mul_out", "prod_up", "step_up", "sum_up"):
        assert getattr(reach, name) is getattr(intervals, name), name


def test_split_safety_distance_keeps_the_verdict_of_the_whole_one() -> None:
    # Exact arithmetic: the contact starts exactly cs away and moves off, so the feasible time is [0, 0].
    cs = 115.62661376865155
    s_min = 16.08992108844601
    a0 = np.zeros((2, 2))
    b0 = np.array([[20.129205629057836] * 2, [0.0, 0.0]])
    ai = np.array([[9.0, 10.0], [0.0, 0.0]])
    bi = np.array([[135.7558193977094] * 2, [0.0, 0.0]])
    assert Fraction(bi[0, 0]) - Fraction(b0[0, 0]) == Fraction(cs)
    assert not collision_free(a0, b0, ai, bi, 120.0, cs)
    # The engine's pattern: the contact box grown by the part of cs beyond the common s_min.
    extra = reach.safety_extra(np.array([cs]), s_min)
    grown = box.grow(bi, float(extra[0]))
    assert not collision_free(a0, b0, ai, grown, 120.0, s_min)


# ------------------------------------------------------------------------------------------ the oracle

F = Fraction
# Finite floats of every magnitude the boxes meet (and beyond), plus the signed zeros.
reals = st.floats(min_value=-1e12, max_value=1e12, allow_nan=False, allow_infinity=False)
wide = st.floats(allow_nan=False, allow_infinity=False, min_value=-1e300, max_value=1e300)
nonneg = st.floats(min_value=0.0, max_value=1e12, allow_nan=False, allow_infinity=False)


def _ordered(x: float, y: float) -> tuple[float, float]:
    return (x, y) if x <= y else (y, x)


def _contains(lo: float, hi: float, exact_lo: Fraction, exact_hi: Fraction) -> bool:
    # An infinite float bound (an overflow rounded outward) holds every real.
    return (lo == -math.inf or F(lo) <= exact_lo) and (hi == math.inf or exact_hi <= F(hi))


def _box(x: tuple[float, float], y: tuple[float, float]) -> np.ndarray:
    return np.array([list(_ordered(*x)), list(_ordered(*y))], dtype=np.float64)


pairs = st.tuples(reals, reals)


@given(st.tuples(pairs, pairs), nonneg)
@example(((135.7558193977094, 135.7558193977094), (0.0, 0.0)), 99.53669268020554)
@example(((-0.0, 0.0), (1e-300, 1e-300)), 5e-324)
def test_grow_contains_the_exact_box(b: tuple[tuple[float, float], ...], r: float) -> None:
    bx = _box(*b)
    out = box.grow(bx, r)
    for k in range(2):
        assert _contains(out[k, 0], out[k, 1], F(bx[k, 0]) - F(r), F(bx[k, 1]) + F(r))


@given(st.tuples(pairs, pairs), st.tuples(pairs, pairs), st.tuples(reals, reals))
@example(((1e6, 1e6), (0.0, 0.0)), ((0.1, 0.3), (-0.0, 0.0)), (-0.1, 0.7))
@example(((0.1, 0.2), (0.3, 0.3)), ((-0.3, -0.1), (0.1, 0.7)), (-3.0, -1.0))
def test_affine_contains_the_exact_interval_product(
    b: tuple[tuple[float, float], ...], a: tuple[tuple[float, float], ...], d: tuple[float, float]
) -> None:
    box_b, box_a = _box(*b), _box(*a)
    d_lo, d_hi = _ordered(*d)
    out = box.affine(box_b, box_a, d_lo, d_hi)
    for k in range(2):
        assert _contains(out[k, 0], out[k, 1], *_exact_affine(box_b, box_a, F(d_lo), F(d_hi), k))


@given(st.tuples(pairs, pairs), st.tuples(pairs, pairs))
def test_hull_holds_both_and_meet_holds_what_both_hold(
    x: tuple[tuple[float, float], ...], y: tuple[tuple[float, float], ...]
) -> None:
    bx, by = _box(*x), _box(*y)
    h = box.hull(bx, by)
    m = box.meet(bx, by)
    for k in range(2):
        for b in (bx, by):
            assert h[k, 0] <= b[k, 0]
            assert b[k, 1] <= h[k, 1]
    overlap = all(max(bx[k, 0], by[k, 0]) <= min(bx[k, 1], by[k, 1]) for k in range(2))
    if overlap:  # the intersection, exactly
        for k in range(2):
            assert (m[k, 0], m[k, 1]) == (max(bx[k, 0], by[k, 0]), min(bx[k, 1], by[k, 1]))
    else:  # they contradict each other: whichever was right, its box is inside
        np.testing.assert_array_equal(m, h)


def test_meet_is_per_box_on_stacks_and_square_is_exact() -> None:
    x = np.array([[[0.0, 1.0], [0.0, 1.0]], [[0.0, 1.0], [0.0, 1.0]]])
    y = np.array([[[0.5, 2.0], [0.5, 2.0]], [[2.0, 3.0], [0.5, 0.7]]])  # the second pair is disjoint in x only
    m = box.meet(x, y)
    np.testing.assert_array_equal(m[0], [[0.5, 1.0], [0.5, 1.0]])
    np.testing.assert_array_equal(m[1], [[0.0, 3.0], [0.0, 1.0]])
    np.testing.assert_array_equal(box.square(0.1), [[-0.1, 0.1], [-0.1, 0.1]])


@given(reals, reals)
@example(115.62661376865155, 16.08992108844601)
def test_safety_extra_is_at_least_the_exact_difference(cs: float, s_min: float) -> None:
    cs, s_min = max(cs, s_min), min(cs, s_min)
    extra = float(reach.safety_extra(np.array([cs]), s_min)[0])
    assert F(extra) >= F(cs) - F(s_min)


def _exact_affine(b: np.ndarray, a: np.ndarray, d0: Fraction, d1: Fraction, k: int) -> tuple[Fraction, Fraction]:
    prods = [F(a[k, i]) * d for i in (0, 1) for d in (d0, d1)]
    return F(b[k, 0]) + min(prods), F(b[k, 1]) + max(prods)


@given(st.tuples(pairs, pairs), st.tuples(pairs, pairs), st.tuples(reals, reals))
@example(((1e6, 1e6), (0.0, 0.0)), ((0.1, 0.3), (-0.0, 0.0)), (0.1, 0.1))
def test_shift_contains_the_exact_interval_product(
    b: tuple[tuple[float, float], ...], a: tuple[tuple[float, float], ...], t: tuple[float, float]
) -> None:
    box_b, box_a = _box(*b), _box(*a)
    t0, t1 = _ordered(*t)
    for lo_t, hi_t in ((t0, t1), (t0, t0), (t1, t1)):
        out = box.shift(box_b, box_a, lo_t, hi_t)
        for k in range(2):
            assert _contains(out[k, 0], out[k, 1], *_exact_affine(box_b, box_a, F(lo_t), F(hi_t), k))


@given(st.floats(0, 1e10), st.floats(0, 1e10))
@example(100.3, 0.1)
@example(1.7e9 + 0.1, 0.3)
def test_elapsed_brackets_the_exact_difference(t: float, since: float) -> None:
    lo, hi = reach.elapsed(t, since)
    exact = max(F(0), F(t) - F(since))
    assert F(lo) <= exact <= F(hi)


@given(st.tuples(wide, wide), wide)
def test_sub_directed_brackets_the_exact_difference(x: tuple[float, float], y: float) -> None:
    for v in x:
        assert F(float(sub_down(v, y))) <= F(v) - F(y) <= F(float(sub_up(v, y)))


@given(st.floats(0, 1e4), st.floats(0, 100), st.floats(0, 100), st.floats(0, 1e6))
@example(10.4, 3.0, 10.0, 0.0)
def test_safety_distance_is_at_least_the_exact_one(ext: float, own: float, margin: float, radius: float) -> None:
    out = float(boxes.safety_distance_m(np.array([ext]), own, margin, np.array([radius]))[0])
    k = float(length_scale(np.array([radius]))[0])
    assert F(out) >= (F(ext) + F(own) + F(margin)) * F(SPHERE_SCALE_HI) * F(k)


@given(st.tuples(reals, reals), st.floats(0, 1e4), st.floats(1.0, 1.01))
def test_own_position_box_contains_the_exact_gps_box(m: tuple[float, float], acc: float, k: float) -> None:
    _, b0 = boxes.own_boxes(
        m_xy_m=np.array(m), speed_mps=2.0, phi_rad=0.0, psi_rad=math.pi, gps_accuracy_m=acc, length_scale=k
    )
    r = F(k) * F(SPHERE_SCALE_HI) * F(acc)
    for axis in range(2):
        assert _contains(b0[axis, 0], b0[axis, 1], F(m[axis]) - r, F(m[axis]) + r)


@given(st.tuples(pairs, pairs), st.tuples(pairs, pairs), st.floats(0, 300), st.floats(0, 300))
@example(((1e6, 1e6), (0.0, 0.0)), ((0.1, 0.3), (-0.0, 0.0)), 35.0, 0.1)
def test_window_box_at_its_start_contains_the_exact_one(
    b: tuple[tuple[float, float], ...], a: tuple[tuple[float, float], ...], t0: float, g0: float
) -> None:
    box_b, box_a = _box(*b), _box(*a)
    grid = ((g0, g0 + 100.0),)
    _, wb = reach.windows_batch([(t0, 1000.0, box_a, box_b)], grid)
    zero_in = bool(np.all(box_a[:, 0] <= 0.0) and np.all(box_a[:, 1] >= 0.0))
    d = F(0) if (g0 < t0 and zero_in) else F(g0) - F(t0)
    for k in range(2):
        lo, hi = _exact_affine(box_b, box_a, d, d, k)
        # Either the dynamic box at g0 or the static hull of the window: both contain the box at g0.
        assert _contains(wb[0, 0, k, 0], wb[0, 0, k, 1], lo, hi)


@given(st.floats(0.0, 50.0), st.floats(0.0, 359.9), st.floats(0.0, 30.0), st.floats(0.0, 300.0))
@example(10.0, 45.0, 0.30000000000000004, 100.1)
def test_contact_dead_reckoning_contains_the_exact_box(sog: float, cog: float, t_rx: float, later: float) -> None:
    # b = p -+ r + [now - t_hi, now - t_lo] [a]: the box holds the exact dead reckoning of the nominal position
    # (r = 0) over the fix's dating, whatever the time differences round to (simulation seconds).
    frame = LocalFrame.from_deg(48.25, -4.95)
    table = ContactTable()
    enc = NmeaEncoder()
    ident = VesselIdentity(mmsi=235000001, name="X", length_m=20.0, beam_m=6.0)
    for line in enc.position(ident, VesselFix(48.26, -4.94, sog, cog), t_rx):
        table.ingest_line(line, t_rx)
    now = t_rx + later
    cb = table.boxes(t_s=now, frame=frame, horizon_s=600.0)
    assert len(cb) == 1
    fix = next(iter(table.values())).latest
    assert fix is not None
    for axis in range(2):
        prods = [F(cb.a[0, axis, i]) * (F(now) - F(t)) for i in (0, 1) for t in (fix.t_lo_s, fix.t_hi_s)]
        pos = F(cb.position_m[0, axis])
        assert _contains(cb.b[0, axis, 0], cb.b[0, axis, 1], pos + min(prods), pos + max(prods))


def _exact_at(b: np.ndarray, a: np.ndarray, d: Fraction, k: int) -> tuple[Fraction, Fraction]:
    """Lower and upper bound of coordinate k of ``b + d a`` in exact arithmetic (``a`` a box, d a number)."""
    return _exact_affine(b, a, d, d, k)


@given(
    st.tuples(pairs, pairs),
    st.tuples(pairs, pairs),
    st.floats(0, 300),
    st.floats(0, 300),
    st.floats(1e-3, 300),
    st.booleans(),
)
@example(((1e6, 1e6), (0.0, 0.0)), ((0.1, 0.3), (-0.0, 0.0)), 35.0, 0.1, 119.9, False)
@example(((1e6, 1e6 + 1.0), (2e5, 2e5)), ((-0.3, 0.3), (-0.2, 0.2)), 0.1, 35.0, 85.0, True)
def test_window_holds_the_piece_at_every_instant_in_exact_arithmetic(
    b: tuple[tuple[float, float], ...],
    a: tuple[tuple[float, float], ...],
    t0: float,
    g0: float,
    length: float,
    region: bool,
) -> None:
    """The window's family ``b_w + (t - g0) a_w`` holds the piece's ``b + (t - t0) a`` for t in the window
    (after t0), the extreme corners in exact arithmetic, with or without a region that clips it."""
    box_b, box_a = _box(*b), _box(*a)
    g1 = g0 + length
    reg = None
    if region:  # a region around the piece's start, cutting it somewhere in the window (or not at all)
        reg = np.array([[box_b[0, 0] - 50.0, box_b[0, 1] + 50.0], [box_b[1, 0] - 50.0, box_b[1, 1] + 50.0]])
    wa, wb = reach.windows_batch([(t0, 1e4, box_a, box_b)], ((g0, g1),), None if reg is None else [reg])
    for t in (g0, g1, (g0 + g1) / 2.0):
        if t < t0:
            continue
        d_piece = F(t) - F(t0)
        d_win = F(t) - F(g0)
        for k in range(2):
            lo, hi = _exact_at(box_b, box_a, d_piece, k)
            if reg is not None:  # the boat is in the region while on the piece
                lo, hi = max(lo, F(reg[k, 0])), min(hi, F(reg[k, 1]))
                if lo > hi:
                    continue
            w_lo, w_hi = _exact_at(wb[0, 0], wa[0, 0], d_win, k)
            assert w_lo <= lo
            assert hi <= w_hi


@given(st.floats(0, 1e4), st.floats(0, 100), st.floats(0, 100), st.tuples(pairs, pairs))
def test_b_with_safety_contains_the_exact_widening(
    ext: float, own: float, margin: float, b: tuple[tuple[float, float], ...]
) -> None:
    box_b = _box(*b)
    cb = boxes.ContactBoxes(
        t_s=0.0,
        mmsi=np.array([1], dtype=np.int64),
        a=np.zeros((1, 2, 2)),
        b=box_b[None],
        position_m=np.zeros((1, 2)),
        lat_deg=np.zeros(1),
        lon_deg=np.zeros(1),
        sog_mps=np.zeros(1),
        cog_deg=np.zeros(1),
        heading_deg=np.zeros(1),
        age_s=np.zeros(1),
        stale=np.zeros(1, dtype=bool),
        extent_m=np.array([ext]),
        radius_m=np.zeros(1),
    )
    out = cb.b_with_safety(own, margin)[0]
    s = (F(ext) + F(own) + F(margin)) * F(SPHERE_SCALE_HI) * F(float(length_scale(np.array([0.0]))[0]))
    for k in range(2):
        assert _contains(out[k, 0], out[k, 1], F(box_b[k, 0]) - s, F(box_b[k, 1]) + s)


@given(st.tuples(reals, reals), st.floats(0, 1e4), st.floats(-1e4, 1e4), st.floats(1.0, 1.01), st.floats(0, 100))
@example((1e6, 2e5), 50.0, 12.5, 1.0000001, 10.0)
def test_corridor_offsets_contain_the_exact_ones(
    m: tuple[float, float], corridor: float, e: float, k: float, acc: float
) -> None:
    # phi = 0: the line runs East, n = (-0, 1) exactly, so the y box is m_y + [c] +- r, with
    # [c] = [min(-E, e) - e, max(E, e) - e] k SPHERE_SCALE_HI and r = k SPHERE_SCALE_HI acc.
    _, b0 = boxes.own_boxes(
        m_xy_m=np.array(m),
        speed_mps=2.0,
        phi_rad=0.0,
        psi_rad=-math.pi / 2,
        e_m=e,
        corridor_m=corridor,
        gps_accuracy_m=acc,
        length_scale=k,
    )
    scale = F(k) * F(SPHERE_SCALE_HI)
    c_lo = (min(F(-corridor), F(e)) - F(e)) * scale
    c_hi = (max(F(corridor), F(e)) - F(e)) * scale
    r = scale * F(acc)
    assert _contains(b0[1, 0], b0[1, 1], F(m[1]) + c_lo - r, F(m[1]) + c_hi + r)


@given(st.tuples(pairs, pairs), st.floats(0, 1e4))
def test_may_anchor_and_point_boxes_widen_outward(b: tuple[tuple[float, float], ...], r: float) -> None:
    box_b = _box(*b)
    _, out_b = reach.may_anchor(np.zeros((2, 2, 2)), np.stack([box_b, box_b]), r)
    pb = box.point_box(box_b[:, 0], r)
    for k in range(2):
        assert _contains(out_b[1, k, 0], out_b[1, k, 1], F(box_b[k, 0]) - F(r), F(box_b[k, 1]) + F(r))
        assert _contains(pb[k, 0], pb[k, 1], F(box_b[k, 0]) - F(r), F(box_b[k, 0]) + F(r))


@given(st.floats(0, 1e12), st.floats(0, 1e12))
@example(0.0, 1e-300)
@example(3.0000000000000004, 7.1)
def test_sector_box_of_every_direction_contains_the_exact_disc_box(s1: float, s2: float) -> None:
    # Every direction: cos and sin reach -1 and 1 exactly, so the exact box is [-hi, hi]^2.
    lo, hi = min(s1, s2), max(s1, s2)
    box = boxes.sector_box(lo, hi, 0.3, 2.0 * math.pi)
    for k in range(2):
        assert _contains(box[k, 0], box[k, 1], -F(hi), F(hi))


@given(st.floats(0, 1e6), st.floats(0, 1e6), st.floats(-10.0, 10.0), st.floats(0.0, 7.0))
@example(3.0000000000000004, 7.1, 0.3, 1.0)
@example(0.0, 1e-300, -2.0, 0.5)
def test_sector_box_contains_the_exact_products_at_the_arc_ends(s1: float, s2: float, t0: float, w: float) -> None:
    # The arc's ends: the box holds s (cos t, sin t) for s at both speed bounds, with cos and sin as numpy
    # gives them taken exactly (the pad covers their own rounding; the products and the pad round outward).
    lo, hi = min(s1, s2), max(s1, s2)
    out = boxes.sector_box(lo, hi, t0, w)
    for t in (t0, t0 + w):
        c, n = F(float(np.cos(t))), F(float(np.sin(t)))
        for s_ in (lo, hi):
            for k, comp in ((0, c), (1, n)):
                assert _contains(out[k, 0], out[k, 1], F(s_) * comp, F(s_) * comp)


@given(st.floats(0, 30.0), st.floats(0, 0.5), st.floats(0, 2.0), st.floats(0, 1.0), st.floats(1.0, 1.01))
@example(2.0, 0.1, 0.3, 0.1, 1.0000001)
@example(0.1, 0.3, 0.1, 0.7, 1.0)
def test_own_velocity_box_holds_the_exact_top_speed_downwind(
    v: float, rel: float, vabs: float, drift: float, k: float
) -> None:
    # The wind blows toward East (psi = 0) and the line runs East: heading East is in the arc, so the x upper
    # bound holds the exact top speed (v (1 + rel) + vabs) plus the downwind drift, as map speed. (The 1e-12 pad
    # hides a one-ulp slip; this catches a bound rounded or combined the wrong way.)
    a0, _ = boxes.own_boxes(
        m_xy_m=np.zeros(2),
        speed_mps=v,
        phi_rad=0.0,
        psi_rad=0.0,
        speed_rel=rel,
        speed_abs_mps=vabs,
        drift_mps=drift,
        length_scale=k,
    )
    top = (F(v) * (1 + F(rel)) + F(vabs) + F(drift)) * F(SPHERE_SCALE_HI)
    assert F(a0[0, 1]) >= top
