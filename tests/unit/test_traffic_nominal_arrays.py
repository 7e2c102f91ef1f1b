"""The fallback's array forms (common/traffic/nominal.py): ``dot2``, ``periodic_rows`` and ``quad_min`` give the
same floats as the broadcast, strided forms they replace, bit for bit, NaN, infinities and zeros of both signs
included (docs/traffic.md §3.11, "r-worst")."""

import numpy as np
import pytest

from common.traffic import nominal
from common.traffic.nominal import dot2, periodic_rows, quad_min

_SPECIAL = np.array([0.0, -0.0, 1.0, -1.0, 1e-310, -1e-310, 3.5, -7.25, 1e300, -1e300, np.inf, -np.inf, np.nan])


def _same(x: np.ndarray, y: np.ndarray) -> bool:
    return x.shape == y.shape and bool(np.array_equal(x.view(np.int64), y.view(np.int64)))


def _values(rng: np.random.Generator, shape: tuple[int, ...]) -> np.ndarray:
    x = rng.normal(scale=rng.choice([1.0, 1e3, 1e6]), size=shape)
    pick = rng.random(shape) < 0.2
    x[pick] = rng.choice(_SPECIAL, size=int(pick.sum()))
    return x


def _quad_min_reference(
    c: np.ndarray, b: np.ndarray, a: np.ndarray, lo: np.ndarray | float, hi: np.ndarray | float
) -> np.ndarray:
    t = np.zeros_like(a)
    np.divide(-b, a, out=t, where=a > 0.0)
    np.maximum(t, lo, out=t)
    np.minimum(t, hi, out=t)
    out: np.ndarray = a * t
    out += 2.0 * b
    out *= t
    out += c
    return out


@pytest.mark.parametrize("seed", range(8))
def test_dot2_is_the_strided_sum(seed: int) -> None:
    rng = np.random.default_rng(seed)
    x, y = _values(rng, (5, 9, 7, 2)), _values(rng, (5, 9, 7, 2))
    with np.errstate(all="ignore"):
        assert _same(dot2(x, y), x[..., 0] * y[..., 0] + x[..., 1] * y[..., 1])
        c = y[:1]  # broadcast along the leading axis, as nominal_rows_clearance's contacts
        assert _same(dot2(x, c), x[..., 0] * c[..., 0] + x[..., 1] * c[..., 1])


def test_periodic_is_the_broadcast() -> None:
    row = np.array([-0.0, -3.0, -10.5, np.nan, 0.0, 60.0, np.inf])
    for shape in ((3, 7), (2, 5, 7), (1, 7)):
        got = periodic_rows(row, shape)
        assert isinstance(got, np.ndarray)
        assert got.flags.c_contiguous
        assert not got.flags.writeable
        assert _same(got, np.broadcast_to(row, shape).copy())
    for x in (0.0, -0.0, np.array([2.5])):
        got = periodic_rows(x, (4, 3))
        assert isinstance(got, np.ndarray)
        assert _same(got, np.broadcast_to(np.asarray(x, dtype=np.float64), (4, 3)).copy())
    big = periodic_rows(row, (20_000, 7))  # a longer row than kept: the cache grows, a shorter read stays right
    assert isinstance(big, np.ndarray)
    assert _same(big, np.broadcast_to(row, (20_000, 7)).copy())
    assert _same(np.asarray(periodic_rows(row, (2, 7))), np.broadcast_to(row, (2, 7)).copy())
    whole = np.arange(6.0)
    assert periodic_rows(whole, (6,)) is whole  # (already of the shape: as it is)
    assert periodic_rows(row, (7, 3)) is row  # (not along the last axis: as it is, broadcast by numpy)


@pytest.mark.parametrize("seed", range(8))
def test_quad_min_is_the_masked_division(seed: int) -> None:
    rng = np.random.default_rng(seed)
    shape = (6, 11, 7)
    c, b, a = _values(rng, shape), _values(rng, shape), np.abs(_values(rng, shape))
    a[rng.random(shape) < 0.2] = 0.0
    lengths = np.abs(_values(rng, (7,)))
    lo = -np.abs(_values(rng, (7,)))
    with np.errstate(all="ignore"):
        for lo_, hi_ in ((0.0, lengths), (lo, 0.0), (lo, lengths), (np.broadcast_to(lo, shape).copy(), 0.0)):
            assert _same(quad_min(c, b, a, lo_, hi_), _quad_min_reference(c, b, a, lo_, hi_))


@pytest.mark.parametrize("seed", range(4))
def test_edges_apart_are_the_concatenated_edges(seed: int, monkeypatch: pytest.MonkeyPatch) -> None:
    """Many pair-windows kept (the three edges in three calls) and few (one call on their concatenation): the
    same floats, bit for bit."""
    rng = np.random.default_rng(seed)
    w = 7
    p = _values(rng, (3_000, w, 2))
    p[:2_000] *= 1e-3  # (near pairs: many pair-windows kept)
    v, c = _values(rng, (3_000, w, 2)), _values(rng, (3_000, w, 2))
    lengths = tuple(float(x) for x in rng.uniform(5.0, 60.0, size=w))
    lo = -rng.uniform(0.0, 30.0, size=w)
    with np.errstate(all="ignore"):
        monkeypatch.setattr(nominal, "_EDGES_APART", 1)
        apart = nominal.nominal_min_slack(p.copy(), v.copy(), c.copy(), lengths, lo, 50.0)
        monkeypatch.setattr(nominal, "_EDGES_APART", 10**12)
        together = nominal.nominal_min_slack(p.copy(), v.copy(), c.copy(), lengths, lo, 50.0)
    assert _same(apart, together)
    assert np.isfinite(apart).sum() > 100  # (the kept pairs' path ran)
