"""collision_free (docs/contract.md §2), its sliced variant and the pre-filter: soundness, exactness, tightness.

Independent oracles used here:
- the exact collision condition in rational arithmetic (fractions.Fraction): for fixed t the reachable
  relative position is exactly ``[u- t + w_s-, u+ t + w_s+]`` per coordinate, so a collision is possible iff
  four linear inequalities in t have a common solution in [0, t_max] (derivation in docs/collision.md);
- Proposition 1 (corrected) evaluated in rational arithmetic, to check that slices=1 is exactly it;
- constructed collisions and sampled points (no formula at all): a case that comes within the safety
  distance must never be reported as proven safe.
"""

from __future__ import annotations

import math
from fractions import Fraction

import numpy as np
import pytest
from hypothesis import example, given
from hypothesis import strategies as st

import common.collision as collision
from common.collision import (
    DEFAULT_SLICES,
    collision_free,
    collision_free_matrix,
    collision_free_sliced,
    unproven_pairs,
)
from common.errors import InvalidArgumentError

T = 600.0
Box = np.ndarray


def box(x_lo: float, x_hi: float, y_lo: float, y_hi: float) -> Box:
    return np.array([[x_lo, x_hi], [y_lo, y_hi]], dtype=np.float64)


def pt(x: float, y: float) -> Box:
    return box(x, x, y, y)


# ------------------------------------------------------------------------------------------ oracles


def exact_possible(a0: Box, b0: Box, ai: Box, bi: Box, t_max: float, s: float) -> bool:
    """Whether some values in the boxes and some t in [0, t_max] give |dx| <= s and |dy| <= s (exact)."""
    lo, hi = Fraction(0), Fraction(t_max)
    fs = Fraction(s)
    for k in range(2):
        u_lo = Fraction(float(a0[k, 0])) - Fraction(float(ai[k, 1]))
        u_hi = Fraction(float(a0[k, 1])) - Fraction(float(ai[k, 0]))
        w_lo = Fraction(float(b0[k, 0])) - Fraction(float(bi[k, 1])) - fs
        w_hi = Fraction(float(b0[k, 1])) - Fraction(float(bi[k, 0])) + fs
        # u_lo t + w_lo <= 0 and -(u_hi t + w_hi) <= 0, each as alpha t <= beta.
        for alpha, beta in ((u_lo, -w_lo), (-u_hi, w_hi)):
            if alpha > 0:
                hi = min(hi, beta / alpha)
            elif alpha < 0:
                lo = max(lo, beta / alpha)
            elif beta < 0:
                return False
    return lo <= hi


def exact_possible_vec(a0: Box, b0: Box, ai: Box, bi: Box, t_max: float, s: float) -> np.ndarray:
    """The same condition in float64 for statistics only (near-ties may be misclassified)."""
    n = a0.shape[0]
    lo, hi, ok = np.zeros(n), np.full(n, t_max), np.ones(n, dtype=bool)
    for k in range(2):
        u_lo, u_hi = a0[:, k, 0] - ai[:, k, 1], a0[:, k, 1] - ai[:, k, 0]
        w_lo, w_hi = b0[:, k, 0] - bi[:, k, 1] - s, b0[:, k, 1] - bi[:, k, 0] + s
        for alpha, beta in ((u_lo, -w_lo), (-u_hi, w_hi)):
            with np.errstate(divide="ignore", invalid="ignore"):
                r = beta / alpha
            hi = np.where(alpha > 0, np.minimum(hi, r), hi)
            lo = np.where(alpha < 0, np.maximum(lo, r), lo)
            ok &= ~((alpha == 0) & (beta < 0))
    return ok & (lo <= hi)


def frac_interval_mul(a: tuple[Fraction, Fraction], b: tuple[Fraction, Fraction]) -> tuple[Fraction, Fraction]:
    c = [x * y for x in a for y in b]
    return min(c), max(c)


def prop1_exact(a0: Box, b0: Box, ai: Box, bi: Box, t_max: float, s: float) -> bool:
    """Corrected Proposition 1 (with the inflated position box) in exact rational arithmetic."""
    f = [[Fraction(float(v)) for v in row] for row in (a0[0], a0[1], b0[0], b0[1], ai[0], ai[1], bi[0], bi[1])]
    fs, ft = Fraction(s), Fraction(t_max)
    u = [(f[0][0] - f[4][1], f[0][1] - f[4][0]), (f[1][0] - f[5][1], f[1][1] - f[5][0])]
    w = [(f[2][0] - f[6][1] - fs, f[2][1] - f[6][0] + fs), (f[3][0] - f[7][1] - fs, f[3][1] - f[7][0] + fs)]
    for k in range(2):
        ut = frac_interval_mul(u[k], (Fraction(0), ft))
        if not ut[0] + w[k][0] <= 0 <= ut[1] + w[k][1]:
            return True
    p = frac_interval_mul(u[1], w[0])
    q = frac_interval_mul(u[0], w[1])
    return not p[0] - q[1] <= 0 <= p[1] - q[0]


def printed_prop1(a0: Box, b0: Box, ai: Box, bi: Box, t_max: float) -> bool:
    """Proposition 1 exactly as printed (lines 1-2 use [b^i] - [b^0]): shown unsound below."""
    for k in range(2):
        u = (a0[k, 0] - ai[k, 1], a0[k, 1] - ai[k, 0])
        lo = min(0.0, u[0] * t_max) + bi[k, 0] - b0[k, 1]
        hi = max(0.0, u[1] * t_max) + bi[k, 1] - b0[k, 0]
        if not lo <= 0 <= hi:
            return True
    return False


def cf(quads: Box | list[Box], t_max: float, s: float, *, slices: int = 1) -> np.ndarray:
    """collision_free on a stacked (a0, b0, ai, bi) quadruple."""
    return collision_free(quads[0], quads[1], quads[2], quads[3], t_max, s, slices=slices)


def one(quads: Box, i: int) -> tuple[Box, Box, Box, Box]:
    return quads[0, i], quads[1, i], quads[2, i], quads[3, i]


def random_boxes(rng: np.random.Generator, n: int, *, pos_m: float, vel_mps: float, pw: float, vw: float) -> Box:
    """n random (a0, b0, ai, bi) quadruples, shape (4, n, 2, 2); a quarter of the boxes have zero width."""
    scale = np.array([vel_mps, pos_m, vel_mps, pos_m])[:, None, None]
    centre = rng.normal(0.0, 1.0, (4, n, 2)) * scale
    width = rng.uniform(0.0, 1.0, (4, n, 2)) * np.array([vw, pw, vw, pw])[:, None, None]
    width *= rng.random((4, n, 1)) > 0.25
    lo = centre - width * rng.random(centre.shape)
    hi = centre + width * rng.random(centre.shape)
    return np.stack([lo, hi], axis=-1)


def encounters(rng: np.random.Generator, n: int, *, pw: tuple[float, float], vw: tuple[float, float]) -> Box:
    """Close encounters: the nominal relative track passes 0..1500 m from us around t in [-200, 800] s."""
    tc = rng.uniform(-200, 800, n)
    miss = rng.uniform(0, 1500, n)
    speed = rng.uniform(1, 15, n)
    ang = rng.uniform(0, 2 * np.pi, n)
    u = np.stack([np.cos(ang), np.sin(ang)], -1) * speed[:, None]
    w = -u * tc[:, None] + np.stack([-np.sin(ang), np.cos(ang)], -1) * miss[:, None]
    a0 = rng.normal(0, 5, (n, 2))
    b0 = rng.uniform(-1e4, 1e4, (n, 2))
    centres = np.stack([a0, b0, a0 - u, b0 - w])
    hv, hp = rng.uniform(*vw, (n, 1)), rng.uniform(*pw, (n, 1))
    half = np.stack([hv, hp, hv, hp])
    return np.stack([centres - half, centres + half], axis=-1)


# ------------------------------------------------------------------------------------------ hand-made cases

HAND_CASES = [
    # name, a0, b0, ai, bi, safety, expected
    ("head-on", pt(5, 0), pt(0, 0), pt(-5, 0), pt(3000, 0), 0.0, False),
    ("head-on, passing 100 m abeam, s=50", pt(5, 0), pt(0, 0), pt(-5, 0), pt(3000, 100), 50.0, True),
    ("head-on, passing 100 m abeam, s=100 (touching)", pt(5, 0), pt(0, 0), pt(-5, 0), pt(3000, 100), 100.0, False),
    ("head-on, meeting after t_max", pt(1, 0), pt(0, 0), pt(-1, 0), pt(1300, 0), 0.0, True),
    ("head-on, meeting exactly at t_max", pt(1, 0), pt(0, 0), pt(-1, 0), pt(1200, 0), 0.0, False),
    ("sailing into a stationary contact", pt(1, 0), pt(0, 0), pt(0, 0), pt(100, 0), 0.0, False),
    ("diverging", pt(-1, 0), pt(0, 0), pt(2, 0), pt(100, 0), 0.0, True),
    ("crossing, hit at t=600", pt(5, 0), pt(0, 0), pt(0, 5), pt(3000, -3000), 0.0, False),
    ("crossing, miss (test 3)", pt(5, 0), pt(0, 0), pt(0, 5), pt(3000, -2000), 0.0, True),
    ("overtaking 1 m abeam, s=5", pt(2, 0), pt(0, 0), pt(1, 0), pt(100, 1), 5.0, False),
    ("overtaking 10 m abeam, s=5", pt(2, 0), pt(0, 0), pt(1, 0), pt(100, 10), 5.0, True),
    ("parallel same speed 1 m apart, s=0", pt(1, 0), pt(0, 0), pt(1, 0), pt(0, 1), 0.0, True),
    ("parallel same speed 1 m apart, s=5", pt(1, 0), pt(0, 0), pt(1, 0), pt(0, 1), 5.0, False),
    ("stationary 100 m apart, s=99", pt(0, 0), pt(0, 0), pt(0, 0), pt(100, 0), 99.0, True),
    ("stationary 100 m apart, s=100", pt(0, 0), pt(0, 0), pt(0, 0), pt(100, 0), 100.0, False),
    ("stationary, boxes overlapping now", pt(0, 0), box(0, 10, 0, 10), pt(0, 0), box(10, 20, 10, 20), 0.0, False),
    ("stationary, boxes 1 m apart", pt(0, 0), box(0, 10, 0, 10), pt(0, 0), box(11, 20, 0, 10), 0.0, True),
    ("uncertain speed may reach", box(0, 1, 0, 0), pt(0, 0), pt(0, 0), pt(500, 0), 0.0, False),
    ("uncertain speed cannot reach", box(0, 0.8, 0, 0), pt(0, 0), pt(0, 0), pt(500, 0), 0.0, True),
]


@pytest.mark.parametrize(("name", "a0", "b0", "ai", "bi", "s", "expected"), HAND_CASES, ids=[c[0] for c in HAND_CASES])
def test_hand_made_cases(name: str, a0: Box, b0: Box, ai: Box, bi: Box, s: float, expected: bool) -> None:
    for k in (1, 2, 8):
        got = collision_free(a0, b0, ai, bi, T, s, slices=k)
        assert got.shape == ()
        assert bool(got) is expected, (name, k)
    assert exact_possible(a0, b0, ai, bi, T, s) is not expected  # the oracle agrees on every case
    # Swapping the roles of the two boats changes nothing.
    assert bool(collision_free(ai, bi, a0, b0, T, s)) is expected


def test_printed_proposition_is_unsound() -> None:
    """The printed lines 1-2 use [b^i] - [b^0]: they test the encounter backward in time and call a boat
    sailing straight into a stationary contact 100 m ahead collision-free."""
    a0, b0, ai, bi = pt(1, 0), pt(0, 0), pt(0, 0), pt(100, 0)
    assert printed_prop1(a0, b0, ai, bi, T) is True  # the printed statement: "safe"
    assert exact_possible(a0, b0, ai, bi, T, 0.0)  # the collision at t = 100 s
    assert not collision_free(a0, b0, ai, bi, T)


def test_third_test_must_use_the_inflated_box() -> None:
    """Overtaking 1 m abeam with s = 5: d(t) = (t - 100, -1). With the position box NOT inflated, line 3 gives
    u_y w_x - u_x w_y = 0 - 1 * (-1) = 1, i.e. "safe"; inflating w_y to [-6, 4] makes 0 reachable."""
    a0, b0, ai, bi = pt(2, 0), pt(0, 0), pt(1, 0), pt(100, 1)
    u_x, u_y, w_x, w_y = 1.0, 0.0, -100.0, -1.0
    assert u_y * w_x - u_x * w_y != 0  # the uninflated test 3 would prove it
    assert exact_possible(a0, b0, ai, bi, T, 5.0)
    assert not collision_free(a0, b0, ai, bi, T, 5.0)


# ------------------------------------------------------------------------------------------ exactness


def test_one_slice_is_exactly_proposition_1() -> None:
    rng = np.random.default_rng(11)
    quads = random_boxes(rng, 3000, pos_m=150.0, vel_mps=2.0, pw=100.0, vw=1.0)
    for s in (0.0, 25.0):
        got = cf(quads, T, s)
        want = np.array([prop1_exact(*one(quads, i), T, s) for i in range(quads.shape[1])])
        assert 0.05 < want.mean() < 0.95  # both verdicts occur
        np.testing.assert_array_equal(got, want)


@given(
    st.lists(st.floats(-20, 20, allow_nan=False), min_size=8, max_size=8),
    st.lists(st.floats(-3000, 3000, allow_nan=False), min_size=8, max_size=8),
    st.floats(0, 200),
    st.sampled_from([1, 3, 8]),
)
@example([1.0] * 2 + [0.0] * 6, [0.0] * 4 + [100.0] * 2 + [0.0] * 2, 0.0, 1)  # stationary contact ahead
@example([1.0, 1.0, 0, 0, -1.0, -1.0, 0, 0], [0.0] * 4 + [1200.0] * 2 + [0.0] * 2, 0.0, 1)  # meet at t_max
@example([-0.0, 0.0, 0, 0, 0, 0, 0, 0], [-0.0, 0.0, 0, 0, 5.0, 5.0, 0, 0], 5.0, 8)  # touching, -0.0
def test_never_proves_a_possible_collision(vel: list[float], pos: list[float], s: float, k: int) -> None:
    def mk(v: list[float]) -> Box:
        return box(min(v[0], v[1]), max(v[0], v[1]), min(v[2], v[3]), max(v[2], v[3]))

    a0, ai = mk(vel[:4]), mk(vel[4:])
    b0, bi = mk(pos[:4]), mk(pos[4:])
    if bool(collision_free(a0, b0, ai, bi, T, s, slices=k)):
        assert not exact_possible(a0, b0, ai, bi, T, s)


def test_sound_against_the_exact_oracle() -> None:
    rng = np.random.default_rng(12)
    quads = random_boxes(rng, 2000, pos_m=200.0, vel_mps=3.0, pw=60.0, vw=0.8)
    quads[:, :500] = np.round(quads[:, :500])  # integers: exact ties (touching boxes) occur
    for s in (0.0, 30.0):
        possible = np.array([exact_possible(*one(quads, i), T, s) for i in range(quads.shape[1])])
        assert 0.05 < possible.mean() < 0.95
        for k in (1, DEFAULT_SLICES, 64):
            proven = cf(quads, T, s, slices=k)
            assert not np.any(proven & possible), (s, k)


# ------------------------------------------------------------------------------------------ soundness in bulk


@pytest.mark.slow
def test_a_million_constructed_collisions_are_never_proven() -> None:
    """Build pairs that DO come within s: pick values, a time t* and an offset e with |e| <= s, set
    bi = (a0 - ai) t* + b0 + e, then put boxes around the values. None may be proven collision-free."""
    rng = np.random.default_rng(13)
    n = 300_000
    s = rng.choice([0.0, 10.0, 50.0], n)
    a0, ai = rng.normal(0, 5, (n, 2)), rng.normal(0, 5, (n, 2))
    b0 = rng.uniform(-1e5, 1e5, (n, 2))
    t_star = rng.uniform(0, T, n)
    t_star[: n // 10] = T  # at the very end of the horizon
    t_star[n // 10 : n // 5] = 0.0  # at the very start
    e = rng.uniform(-1, 1, (n, 2)) * s[:, None] * 0.999
    bi = (a0 - ai) * t_star[:, None] + b0 + e
    vals = np.stack([a0, b0, ai, bi])
    # Boxes that contain the values: random widths (some zero, then widened by the float error of bi).
    width = rng.uniform(0, 1, (4, n, 2, 2)) * rng.choice([0.0, 0.01, 1.0, 30.0], (4, n, 1, 1))
    slack = 1e-9 * (1.0 + np.abs(vals))[..., None] * np.array([-1.0, 1.0])
    boxes = vals[..., None] + width * np.array([-1.0, 1.0]) + slack
    for k in (1, DEFAULT_SLICES):
        proven = collision_free(boxes[0], boxes[1], boxes[2], boxes[3], T, 0.0, slices=k)
        # s varies per pair: run each value of s on its own subset.
        for s_val in (10.0, 50.0):
            sel = s == s_val
            proven[sel] = cf([b[sel] for b in boxes], T, s_val, slices=k)
        assert not proven.any(), np.flatnonzero(proven)[:5]


@pytest.mark.slow
def test_exact_touching_cases_with_integers_are_never_proven() -> None:
    """Zero-width boxes with small integers: the distance reaches exactly s (|e| = s), exactly at t* (also
    t* = 0 and t* = t_max). Everything is exact in float64, so a single rounding slip would show."""
    rng = np.random.default_rng(14)
    n = 200_000
    s = rng.integers(0, 50, n).astype(float)
    a0, ai = rng.integers(-10, 11, (n, 2)).astype(float), rng.integers(-10, 11, (n, 2)).astype(float)
    b0 = rng.integers(-(10**6), 10**6, (n, 2)).astype(float)
    t_star = rng.integers(0, 601, n).astype(float)
    e = rng.choice([-1.0, 1.0], (n, 2)) * s[:, None]
    e[:, 1] *= rng.random(n) < 0.5  # one coordinate exactly at s, the other anywhere up to s
    bi = (a0 - ai) * t_star[:, None] + b0 + e
    boxes = [np.repeat(v[..., None], 2, axis=-1) for v in (a0, b0, ai, bi)]
    for k in (1, 4, DEFAULT_SLICES):
        for s_val in np.unique(s):
            sel = s == s_val
            proven = cf([b[sel] for b in boxes], 600.0, float(s_val), slices=k)
            assert not proven.any(), (k, s_val)


@pytest.mark.slow
def test_sampled_points_inside_the_boxes() -> None:
    """Random pairs in a crowded area; sample values in the boxes and times in [0, t_max]: every pair where
    a sample comes within s must be reported not proven safe."""
    rng = np.random.default_rng(15)
    n, samples, s = 200_000, 6, 40.0
    quads = random_boxes(rng, n, pos_m=300.0, vel_mps=3.0, pw=150.0, vw=1.0)
    proven = {k: cf(quads, T, s, slices=k) for k in (1, DEFAULT_SLICES)}
    hit = np.zeros(n, dtype=bool)
    for _ in range(samples):
        v = quads[..., 0] + (quads[..., 1] - quads[..., 0]) * rng.random(quads.shape[:-1])
        t = rng.uniform(0, T, (n, 1))
        d = (v[0] - v[2]) * t + (v[1] - v[3])
        hit |= np.all(np.abs(d) <= s, axis=-1)
    assert hit.sum() > 1000  # the test exercises real collisions
    for k, p in proven.items():
        assert not np.any(p & hit), k


# ------------------------------------------------------------------------------------------ slicing, tightness


@pytest.mark.slow
def test_slices_refine_monotonically() -> None:
    rng = np.random.default_rng(16)
    quads = encounters(rng, 50_000, pw=(20, 300), vw=(0.2, 1.5))
    previous = cf(quads, T, 50.0, slices=1)
    for k in (2, 4, 8, 16):
        current = cf(quads, T, 50.0, slices=k)
        assert not np.any(previous & ~current), k  # a dyadic refinement never loses a proof
        previous = current


@pytest.mark.slow
def test_tightness_of_one_and_default_slices() -> None:
    """Fraction of truly safe pairs (exact oracle) that are proven safe, on close encounters."""
    rng = np.random.default_rng(17)
    lines = []
    for label, pw, vw, floor in (("moderate", (5, 50), (0.05, 0.5), 0.999), ("large", (50, 500), (0.5, 2.0), 0.97)):
        quads = encounters(rng, 100_000, pw=pw, vw=vw)
        safe = ~exact_possible_vec(quads[0], quads[1], quads[2], quads[3], T, 50.0)
        fractions = {}
        for k in (1, DEFAULT_SLICES):
            proven = cf(quads, T, 50.0, slices=k)
            fractions[k] = float((proven & safe).sum() / safe.sum())
        lines.append(f"{label}: k=1 {fractions[1]:.4f}, k={DEFAULT_SLICES} {fractions[DEFAULT_SLICES]:.4f}")
        assert fractions[DEFAULT_SLICES] >= fractions[1] >= floor, (label, fractions)
    print("tightness (proven / truly safe):", "; ".join(lines))


# ------------------------------------------------------------------------------------------ shapes and blocks


def test_broadcasting_matches_pairwise_loop() -> None:
    rng = np.random.default_rng(18)
    own = random_boxes(rng, 7, pos_m=400.0, vel_mps=3.0, pw=50.0, vw=1.0)[:2]
    con = random_boxes(rng, 9, pos_m=400.0, vel_mps=3.0, pw=50.0, vw=1.0)[2:]
    grid = collision_free(own[0][:, None], own[1][:, None], con[0][None], con[1][None], T, 20.0)
    assert grid.shape == (7, 9)
    for i in range(7):
        for j in range(9):
            assert grid[i, j] == collision_free(own[0][i], own[1][i], con[0][j], con[1][j], T, 20.0)
    # a0 shared by all, b0 per own boat, contacts along a third axis.
    three = collision_free(own[0][0], own[1][:, None, None], con[0][None, None], con[1][None, None], T, 20.0)
    assert three.shape == (7, 1, 9)
    same = collision_free(own[0][0], own[1][:, None], con[0][None], con[1][None], T, 20.0)
    np.testing.assert_array_equal(three[:, 0], same)
    empty = collision_free(np.zeros((0, 2, 2)), own[1][0], con[0][0], con[1][0], T)
    assert empty.shape == (0,)
    assert empty.dtype == np.bool_


def test_block_and_compression_paths_agree(monkeypatch: pytest.MonkeyPatch) -> None:
    rng = np.random.default_rng(19)
    own = random_boxes(rng, 20, pos_m=200.0, vel_mps=3.0, pw=50.0, vw=1.0)[:2]
    con = random_boxes(rng, 100, pos_m=200.0, vel_mps=3.0, pw=50.0, vw=1.0)[2:]
    args = (own[0][:, None], own[1][:, None], con[0][None], con[1][None], T, 30.0)
    reference = collision_free(*args, slices=3)
    assert 0.05 < reference.mean() < 0.99
    for block, test3, compress in (
        (7, 3, 4),
        (7, 5, 10**9),
        (1, 1, 1),
        (50, 20, 1),
        (10**6, 10**6, 4),
        (333, 1, 10**9),
    ):
        monkeypatch.setattr(collision, "_BLOCK_PAIRS", block)
        monkeypatch.setattr(collision, "_TEST3_PAIRS", test3)
        monkeypatch.setattr(collision, "_COMPRESS_RATIO", compress)
        np.testing.assert_array_equal(collision_free(*args, slices=3), reference)


def test_huge_magnitudes_stay_sound_and_quiet() -> None:
    """No overflow warning (pytest turns warnings into errors) and no unsound True near overflow."""
    big = 1e307
    # Stationary, astronomically far apart: proven (tests 1/2 need no product).
    assert collision_free(pt(0, 0), pt(0, 0), pt(0, 0), pt(big, 0), T)
    # Speeds near the float limit: the products overflow; a collision is possible, so never proven.
    a0, b0, ai, bi = box(-big, big, -big, big), pt(0, 0), pt(0, 0), pt(1e300, 1e300)
    assert not collision_free(a0, b0, ai, bi, T)
    assert not collision_free(box(1.7e308, 1.7e308, 0, 0), pt(-1.7e308, 0), pt(0, 0), pt(0, 0), T, 1.0)
    assert collision_free(box(1e300, 1e300, 0, 0), pt(1e300, 0), pt(0, 0), pt(0, 0), T)  # x only grows
    # Overflowing bounds become infinite (sound, possibly loose): no warning, a bool result.
    assert collision_free(box(1e308, 1e308, 0, 0), pt(1e308, 0), pt(0, 0), pt(0, 0), T).dtype == np.bool_
    tiny = 5e-324
    assert not collision_free(pt(tiny, 0), pt(0, 0), pt(0, 0), pt(tiny * 600, 0), T)
    assert not collision_free(pt(0, 0), pt(0, 0), pt(0, 0), pt(tiny, 0), T, tiny)


_FMAX = 1.7976931348623157e308
_any_float = st.floats(-_FMAX, _FMAX, allow_nan=False, allow_infinity=False)


def _sorted_box(v: list[float]) -> Box:
    return box(min(v[0], v[1]), max(v[0], v[1]), min(v[2], v[3]), max(v[2], v[3]))


@given(st.lists(_any_float, min_size=16, max_size=16), st.floats(0.0, _FMAX), st.floats(1e-300, _FMAX))
@example([1.7e308] * 4 + [0.0] * 4 + [-1.7e308] * 4 + [0.0] * 4, 1.0, 600.0)  # |a0| + |ai| overflows
@example([0.0] * 4 + [1.7e308] * 4 + [0.0] * 4 + [-1.7e308] * 4, 1.0, 600.0)  # |b0| + |bi| overflows
@example([-0.0] * 16, 0.0, 1e-300)
@example([_FMAX, _FMAX, -_FMAX, -_FMAX] * 4, _FMAX, _FMAX)
def test_finite_inputs_near_the_float_maximum_never_raise_and_stay_sound(
    values: list[float], s: float, t_max: float
) -> None:
    """Any finite input is answered (test 3's margin once raised OverflowError from math.fsum), soundly."""
    a0, b0, ai, bi = (_sorted_box(values[i : i + 4]) for i in range(0, 16, 4))
    for slices in (1, 8):
        ok = bool(collision_free(a0, b0, ai, bi, t_max, s, slices=slices))
        assert not (ok and exact_possible(a0, b0, ai, bi, t_max, s))


@pytest.mark.parametrize("bad", [math.nan, math.inf, -math.inf])
def test_non_finite_inputs_are_refused_naming_the_argument(bad: float) -> None:
    with pytest.raises(InvalidArgumentError, match="b0"):
        collision_free(pt(0, 0), pt(bad, 0), pt(0, 0), pt(1, 0), T)
    with pytest.raises(InvalidArgumentError, match="safety_m"):
        collision_free(pt(0, 0), pt(0, 0), pt(0, 0), pt(1, 0), T, bad)


# ------------------------------------------------------------------------------------------ pre-filter


def spread(rng: np.random.Generator, n: int, size_m: float, *, vmax: float = 10.0) -> tuple[Box, Box]:
    p = rng.uniform(0, size_m, (n, 2))
    v = rng.uniform(0, vmax, (n, 1)) * np.stack([np.cos(h := rng.uniform(0, 2 * np.pi, n)), np.sin(h)], -1)
    pw, vw = rng.uniform(10, 50, (n, 1)), rng.uniform(0.2, 1.0, (n, 1))
    return np.stack([v - vw, v + vw], -1), np.stack([p - pw, p + pw], -1)


def dense(own_a: Box, own_b: Box, con_a: Box, con_b: Box, s: float, k: int) -> np.ndarray:
    return collision_free(own_a[:, None], own_b[:, None], con_a[None], con_b[None], T, s, slices=k)


@pytest.mark.parametrize("k", [1, DEFAULT_SLICES])
def test_prefilter_equals_the_full_check(k: int) -> None:
    rng = np.random.default_rng(20)
    own_a, own_b = spread(rng, 150, 40_000.0)
    con_a, con_b = spread(rng, 1500, 40_000.0)
    con_a[:5] *= 30.0  # a few oversized reachable boxes (fast or very uncertain contacts)
    own_a[:2] *= 30.0
    con_b[5:8] = [[[-1e9, 1e9], [-1e9, 1e9]]]  # position unknown: must be a candidate of every boat
    matrix = collision_free_matrix(own_a, own_b, con_a, con_b, T, 50.0, slices=k)
    np.testing.assert_array_equal(matrix, dense(own_a, own_b, con_a, con_b, 50.0, k))
    assert 0 < (~matrix).sum() < matrix.size // 10
    assert not matrix[:, 5:8].any()


def test_prefilter_on_touching_lattice() -> None:
    """Stationary square boxes on a lattice, neighbours touching exactly (collision at distance 0): the
    grid cells must not separate touching boxes."""
    i, j = np.meshgrid(np.arange(30.0), np.arange(30.0), indexing="ij")
    lo = np.stack([i.ravel() * 10.0, j.ravel() * 10.0], -1)
    b = np.stack([lo, lo + 10.0], -1)
    a = np.zeros_like(b)
    for s in (0.0, 5.0):
        matrix = collision_free_matrix(a[::2], b[::2], a[1::2], b[1::2], T, s)
        np.testing.assert_array_equal(matrix, dense(a[::2], b[::2], a[1::2], b[1::2], s, DEFAULT_SLICES))
        assert (~matrix).sum() > 400  # every box touches its lattice neighbours


def test_prefilter_clustered_falls_back_and_agrees() -> None:
    rng = np.random.default_rng(21)
    own_a, own_b = spread(rng, 60, 2_000.0)
    con_a, con_b = spread(rng, 200, 2_000.0)
    np.testing.assert_array_equal(
        collision_free_matrix(own_a, own_b, con_a, con_b, T, 20.0), dense(own_a, own_b, con_a, con_b, 20.0, 8)
    )


def test_unproven_pairs_sorted_and_edges() -> None:
    rng = np.random.default_rng(22)
    own_a, own_b = spread(rng, 80, 20_000.0)
    con_a, con_b = spread(rng, 400, 20_000.0)
    rows, cols = unproven_pairs(own_a, own_b, con_a, con_b, T, 100.0)
    assert rows.dtype == np.intp
    assert rows.size > 0
    assert np.all(np.diff(rows * 1000 + cols) > 0)
    want = np.argwhere(~dense(own_a, own_b, con_a, con_b, 100.0, DEFAULT_SLICES))
    np.testing.assert_array_equal(np.stack([rows, cols], -1), want)
    none_r, none_c = unproven_pairs(own_a[:0], own_b[:0], con_a, con_b, T)
    assert none_r.size == none_c.size == 0
    assert collision_free_matrix(own_a, own_b, con_a[:0], con_b[:0], T).shape == (80, 0)


# ------------------------------------------------------------------------------------------ validation

GOOD = pt(0, 0)


@pytest.mark.parametrize(
    ("kwargs", "argument", "match"),
    [
        ({"a0": np.zeros((2, 3))}, "a0", "trailing shape"),
        ({"b0": [[0, 1], [math.nan, 1]]}, "b0", "finite"),
        ({"ai": [[0, math.inf], [0, 1]]}, "ai", "finite"),
        ({"bi": [[2, 1], [0, 1]]}, "bi", "exceeds upper bound"),
        ({"bi": "far"}, "bi", "real numbers"),
        ({"a0": np.zeros((3, 2, 2)), "b0": np.zeros((4, 2, 2))}, "b0", "broadcast"),
        ({"ai": np.zeros((3, 2, 2)), "a0": np.zeros((4, 2, 2))}, "ai", "broadcast"),
        ({"t_max": 0.0}, "t_max", "> 0"),
        ({"t_max": -1.0}, "t_max", "> 0"),
        ({"t_max": math.inf}, "t_max", "finite"),
        ({"t_max": math.nan}, "t_max", "finite"),
        ({"safety_m": -1.0}, "safety_m", ">= 0"),
        ({"safety_m": math.nan}, "safety_m", "finite"),
        ({"slices": 0}, "slices", r"\[1, 4096\]"),
        ({"slices": 5000}, "slices", r"\[1, 4096\]"),
        ({"slices": 2.0}, "slices", "integer"),
        ({"slices": True}, "slices", "integer"),
    ],
)
def test_bad_arguments_are_named(kwargs: dict[str, object], argument: str, match: str) -> None:
    args: dict[str, object] = {"a0": GOOD, "b0": GOOD, "ai": GOOD, "bi": GOOD, "t_max": T, "safety_m": 0.0}
    args.update(kwargs)
    with pytest.raises(InvalidArgumentError, match=match) as err:
        collision_free(**args)  # type: ignore[arg-type]
    assert err.value.argument == argument
    assert isinstance(err.value, ValueError)


def test_fleet_shapes_are_validated() -> None:
    good = np.zeros((3, 2, 2))
    with pytest.raises(InvalidArgumentError) as err:
        unproven_pairs(good, np.zeros((4, 2, 2)), good, good, T)
    assert err.value.argument == "own_b"
    with pytest.raises(InvalidArgumentError) as err:
        collision_free_matrix(good, good, np.zeros((3, 1, 2, 2)), np.zeros((3, 1, 2, 2)), T)
    assert err.value.argument == "contact_a"
    with pytest.raises(InvalidArgumentError) as err:
        unproven_pairs(good, good, good, good, T, slices=0)
    assert err.value.argument == "slices"


def test_sliced_default_and_contract_default() -> None:
    # collision_free is Proposition 1 (one slice) unless asked; collision_free_sliced uses DEFAULT_SLICES.
    rng = np.random.default_rng(23)
    quads = encounters(rng, 20_000, pw=(50, 500), vw=(0.5, 2.0))
    np.testing.assert_array_equal(cf(quads, T, 50.0), cf(quads, T, 50.0, slices=1))
    sliced = collision_free_sliced(quads[0], quads[1], quads[2], quads[3], T, 50.0)
    np.testing.assert_array_equal(sliced, cf(quads, T, 50.0, slices=DEFAULT_SLICES))
    assert (sliced & ~cf(quads, T, 50.0)).any()
