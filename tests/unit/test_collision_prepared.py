"""common.collision.PreparedContacts and its use by common.traffic.proofs.WindowedContacts: the contact side
computed once and updated column by column gives the verdicts of the fresh calls, bit for bit.

The oracle is the public kernel itself (:func:`collision_free`, :func:`unproven_pairs`), whose soundness and
exactness tests/unit/test_collision.py holds against rational arithmetic: a prepared call must give the same
booleans, and its kept features must be the same floats as features computed afresh from the current boxes.
"""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st
from numpy.typing import NDArray

import common.collision as collision
from common.collision import PreparedContacts, collision_free, unproven_calls, unproven_pairs
from common.errors import InvalidArgumentError
from common.traffic import proofs
from common.traffic.proofs import WindowedContacts

Array = NDArray[np.float64]


def boxes(rng: np.random.Generator, shape: tuple[int, ...], scale: float) -> Array:
    """Random boxes (*shape, 2, 2): integer-valued corners half the time (touching cases, exact ties), some
    degenerate (points), some of huge magnitude (the margin of test 3 follows the columns asked)."""
    lo = rng.normal(0.0, scale, (*shape, 2))
    width = rng.exponential(scale / 4, (*shape, 2))
    if rng.random() < 0.5:
        lo, width = np.round(lo), np.round(width)
    width[rng.random(width.shape) < 0.2] = 0.0
    out = np.stack([lo, lo + width], axis=-1)
    if rng.random() < 0.2 and out.size:
        out.reshape(-1, 2, 2)[rng.integers(out.size // 4)] *= 1e150
    return out


def bits(arr: Array) -> NDArray[np.int64]:
    """The float bits (distinguishes -0.0 from 0.0, unlike ==)."""
    return np.ascontiguousarray(arr).view(np.int64)


def assert_same_features(prep: PreparedContacts, a: Array, b: Array) -> None:
    fresh = PreparedContacts(a, b, prep.t_max, prep.safety_m, slices=prep.slices)
    for kept, new in zip(prep._con, fresh._con, strict=True):
        assert np.array_equal(bits(kept), bits(new))
    assert np.array_equal(prep._vel_max, fresh._vel_max)
    assert np.array_equal(prep._pos_max, fresh._pos_max)
    if prep._reach is not None:
        reach = collision._reach(fresh._con)
        assert all(np.array_equal(bits(x), bits(y)) for x, y in zip(prep._reach, reach, strict=True))


def random_cols(rng: np.random.Generator, m: int) -> NDArray[np.intp]:
    kind = rng.integers(4)
    if kind == 0:  # every column
        return np.arange(m, dtype=np.intp)
    if kind == 1:  # a contiguous range (viewed, not gathered)
        start = int(rng.integers(m))
        return np.arange(start, int(rng.integers(start, m)) + 1, dtype=np.intp)
    if kind == 2:  # sorted subset
        return np.flatnonzero(rng.random(m) < 0.5).astype(np.intp)
    return rng.permutation(m)[: int(rng.integers(m + 1))].astype(np.intp)  # any order


@given(
    seed=st.integers(0, 2**32 - 1),
    lead=st.sampled_from([(), (1,), (3,)]),
    n=st.integers(1, 5),
    m=st.integers(1, 9),
    slices=st.sampled_from([1, 2, 8]),
    safety=st.sampled_from([0.0, 0.5, 16.0, 1e-300]),
    t_max=st.sampled_from([1.0, 60.0, 600.0, 1e-3]),
)
def test_prepared_equals_fresh_under_updates(
    seed: int, lead: tuple[int, ...], n: int, m: int, slices: int, safety: float, t_max: float
) -> None:
    rng = np.random.default_rng(seed)
    scale = float(rng.choice([1.0, 100.0, 5000.0]))
    ca, cb = boxes(rng, (*lead, m), scale / 100), boxes(rng, (*lead, m), scale)
    prep = PreparedContacts(ca, cb, t_max, safety, slices=slices)
    for _ in range(4):
        oa, ob = boxes(rng, (*lead, n), scale / 100), boxes(rng, (*lead, n), scale)
        cols = random_cols(rng, m)
        want = collision_free(
            oa[..., :, None, :, :], ob[..., :, None, :, :], ca[..., None, cols, :, :], cb[..., None, cols, :, :],
            t_max, safety, slices=slices,
        )  # fmt: skip
        assert np.array_equal(prep.free(oa, ob, cols), want)
        want_all = collision_free(
            oa[..., :, None, :, :], ob[..., :, None, :, :], ca[..., None, :, :, :], cb[..., None, :, :, :],
            t_max, safety, slices=slices,
        )  # fmt: skip
        assert np.array_equal(prep.free(oa, ob), want_all)
        # The kernel on the near pairs only: the same verdicts, found directly or through the grid.
        assert np.array_equal(prep.free_near(oa, ob, cols), want)
        assert np.array_equal(prep.free_near(oa, ob), want_all)
        old_direct, old_ratio = collision._NEAR_DIRECT_PAIRS, collision._DENSE_RATIO
        collision._NEAR_DIRECT_PAIRS = 0
        try:
            assert np.array_equal(prep.free_near(oa, ob, cols), want)
            collision._DENSE_RATIO = 0  # the near pairs gathered however many they are
            assert np.array_equal(prep.free_near(oa, ob, cols), want)
            collision._DENSE_RATIO = 10**9  # the broadcast kernel as soon as a pair is near
            assert np.array_equal(prep.free_near(oa, ob, cols), want)
        finally:
            collision._NEAR_DIRECT_PAIRS, collision._DENSE_RATIO = old_direct, old_ratio
        pc = rng.integers(m, size=n).astype(np.intp)
        want_pairs = collision_free(oa, ob, ca[..., pc, :, :], cb[..., pc, :, :], t_max, safety, slices=slices)
        assert np.array_equal(prep.free_pairs(oa, ob, pc), want_pairs)
        if not lead:
            got = prep.unproven(oa, ob, cols)
            ref = unproven_pairs(oa, ob, ca[cols], cb[cols], t_max, safety, slices=slices)
            assert all(np.array_equal(x, y) for x, y in zip(got, ref, strict=True))
        # A random plan column update: only those columns recomputed, the same floats as afresh.
        upd = rng.permutation(m)[: int(rng.integers(1, m + 1))].astype(np.intp)
        ca[..., upd, :, :] = boxes(rng, (*lead, upd.size), scale / 100)
        cb[..., upd, :, :] = boxes(rng, (*lead, upd.size), scale)
        prep.update(upd, ca[..., upd, :, :], cb[..., upd, :, :])
        assert_same_features(prep, ca, cb)


@given(
    seed=st.integers(0, 2**32 - 1),
    n=st.integers(1, 8),
    m=st.integers(1, 30),
    calls=st.integers(1, 4),
    slices=st.sampled_from([1, 3]),
)
def test_calls_sharing_one_grid_equal_their_own_calls(seed: int, n: int, m: int, calls: int, slices: int) -> None:
    # unproven_calls lists each call's pairs from the grid of the hull of every call's reach boxes: the pairs
    # (and their order) of each prepared call on its own, whatever the calls' lengths, boxes and columns.
    rng = np.random.default_rng(seed)
    scale = float(rng.choice([1.0, 100.0, 5000.0]))
    preps, owns = [], []
    for _ in range(calls):
        t_max = float(rng.choice([1.0, 60.0, 600.0]))
        safety = float(rng.choice([0.0, 0.5, 16.0]))
        preps.append(
            PreparedContacts(boxes(rng, (m,), scale / 100), boxes(rng, (m,), scale), t_max, safety, slices=slices)
        )
        owns.append((boxes(rng, (n,), scale / 100), boxes(rng, (n,), scale)))
    cols = None if rng.random() < 0.3 else random_cols(rng, m)
    got = unproven_calls([(prep, oa, ob) for prep, (oa, ob) in zip(preps, owns, strict=True)], cols)
    assert len(got) == calls
    for prep, (oa, ob), (rows, pos) in zip(preps, owns, got, strict=True):
        want = prep.unproven(oa, ob, cols)
        assert np.array_equal(rows, want[0])
        assert np.array_equal(pos, want[1])
        assert rows.dtype == pos.dtype == np.intp


def test_prepared_contacts_sharing_their_buffers() -> None:
    # Prepared objects used one after the other may share the kernel's buffers (scratch_of): each call's verdicts
    # are those of a fresh call; objects of another slice count keep their own.
    rng = np.random.default_rng(12)
    ca, cb = boxes(rng, (40,), 1.0), boxes(rng, (40,), 100.0)
    first = PreparedContacts(ca, cb, 60.0, 4.0, slices=2)
    second = PreparedContacts(ca[::-1], cb[::-1], 120.0, 1.0, slices=2, scratch_of=first)
    other = PreparedContacts(ca, cb, 60.0, 4.0, slices=3, scratch_of=first)
    assert second._scratch() is first._scratch()
    assert other._scratch() is not first._scratch()
    for _ in range(3):
        oa, ob = boxes(rng, (9,), 1.0), boxes(rng, (9,), 100.0)
        for prep, a, b in ((first, ca, cb), (second, ca[::-1], cb[::-1]), (other, ca, cb)):
            want = collision_free(
                oa[:, None], ob[:, None], a[None], b[None], prep.t_max, prep.safety_m, slices=prep.slices
            )
            assert np.array_equal(prep.free(oa, ob), want)
            ref = unproven_pairs(oa, ob, a, b, prep.t_max, prep.safety_m, slices=prep.slices)
            got = prep.unproven(oa, ob)
            assert np.array_equal(got[0], ref[0])
            assert np.array_equal(got[1], ref[1])


def test_calls_sharing_one_grid_need_one_shape() -> None:
    prep = PreparedContacts(np.zeros((3, 2, 2)), np.zeros((3, 2, 2)), 60.0)
    other = PreparedContacts(np.zeros((4, 2, 2)), np.zeros((4, 2, 2)), 60.0)
    own = np.zeros((2, 2, 2))
    assert unproven_calls([]) == []
    with pytest.raises(InvalidArgumentError, match="calls"):
        unproven_calls([(prep, own, own), (other, own, own)])


def test_contiguous_and_gathered_columns_agree() -> None:
    rng = np.random.default_rng(5)
    ca, cb = boxes(rng, (2, 40), 1.0), boxes(rng, (2, 40), 100.0)
    oa, ob = boxes(rng, (2, 6), 1.0), boxes(rng, (2, 6), 100.0)
    prep = PreparedContacts(ca, cb, 60.0, 4.0, slices=8)
    view = prep.free(oa, ob, np.arange(5, 30))
    gather = prep.free(oa, ob, np.concatenate([np.arange(5, 29), [29]])[::-1])[..., ::-1]
    assert np.array_equal(view, gather)
    assert prep.free(oa, ob, np.zeros(0, dtype=np.intp)).shape == (2, 6, 0)


def test_large_calls_run_in_blocks(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(collision, "_BLOCK_PAIRS", 64)
    monkeypatch.setattr(collision, "_TEST3_PAIRS", 16)
    rng = np.random.default_rng(9)
    ca, cb = boxes(rng, (3, 50), 1.0), boxes(rng, (3, 50), 50.0)
    oa, ob = boxes(rng, (3, 7), 1.0), boxes(rng, (3, 7), 50.0)
    prep = PreparedContacts(ca, cb, 60.0, 2.0, slices=2)
    want = collision_free(oa[:, :, None], ob[:, :, None], ca[:, None], cb[:, None], 60.0, 2.0, slices=2)
    assert np.array_equal(prep.free(oa, ob), want)


def test_bad_arguments_are_named() -> None:
    ca = np.zeros((3, 2, 2))
    prep = PreparedContacts(ca, ca, 60.0)
    with pytest.raises(InvalidArgumentError, match="cols"):
        prep.free(np.zeros((1, 2, 2)), np.zeros((1, 2, 2)), np.array([3]))
    with pytest.raises(InvalidArgumentError, match="cols"):
        prep.free(np.zeros((1, 2, 2)), np.zeros((1, 2, 2)), np.array([0.5]))
    with pytest.raises(InvalidArgumentError, match="own_a"):
        prep.free(np.zeros((1, 1, 2, 2)), np.zeros((1, 1, 2, 2)))
    with pytest.raises(InvalidArgumentError, match="own_a"):
        prep.free_pairs(np.zeros((2, 2, 2)), np.zeros((2, 2, 2)), np.array([0]))
    with pytest.raises(InvalidArgumentError, match="own_b"):
        prep.free(np.zeros((1, 2, 2)), np.full((1, 2, 2), np.inf))
    with pytest.raises(InvalidArgumentError, match="a"):
        prep.update(np.array([0, 1]), np.zeros((1, 2, 2)), np.zeros((1, 2, 2)))
    with pytest.raises(InvalidArgumentError, match="b"):
        PreparedContacts(np.zeros((3, 2, 2)), np.zeros((2, 2, 2)), 60.0)
    with pytest.raises(InvalidArgumentError, match="a"):
        PreparedContacts(np.zeros((2, 2)), np.zeros((2, 2)), 60.0)
    with pytest.raises(InvalidArgumentError, match="t_max"):
        PreparedContacts(ca, ca, 0.0)
    with pytest.raises(InvalidArgumentError, match="a"):
        PreparedContacts(np.zeros((2, 3, 2, 2)), np.zeros((2, 3, 2, 2)), 60.0).unproven(
            np.zeros((1, 2, 2)), np.zeros((1, 2, 2))
        )


# ------------------------------------------------------------------------------ WindowedContacts


def fresh_matrix(proof: WindowedContacts, oa: Array, ob: Array, cols: NDArray[np.intp]) -> NDArray[np.bool_]:
    """The verdicts as computed before the prepared side: one collision_free per window, every pair."""
    ok = np.ones((oa.shape[0], cols.size), dtype=bool)
    for w, length in enumerate(proof.lengths):
        ok &= collision_free(
            oa[:, None, w], ob[:, None, w], proof.a[None, cols, w], proof.b[None, cols, w], length,
            proof.safety_m, slices=proof.slices,
        )  # fmt: skip
    return ok


def assert_rows_bracketed(
    proof: WindowedContacts,
    oa: Array,
    ob: Array,
    cols: NDArray[np.intp],
    rows: NDArray[np.bool_],
    all_rows: NDArray[np.bool_],
    owners: list[int] | None = None,
) -> None:
    """``rows`` (WindowedContacts.rows) proves every row the whole matrix proves (``all_rows``), and no row
    that a fresh call on that row alone, window by window, leaves unproven. Test 3's margin is formed from the
    largest magnitudes of the rows in the call: rows() drops the rows already failed before each window, so its
    margin may be smaller than the matrix's (a row may be proven there and not in the matrix), never smaller than
    the row's own (a subset's maxima hold each of its rows), which is the sound bound for that row."""
    assert not (all_rows & ~rows).any(), "a row the matrix proves is not proven by rows()"
    for i in np.flatnonzero(rows & ~all_rows).tolist():
        alone = np.ones(cols.size, dtype=bool)
        for w, length in enumerate(proof.lengths):
            alone &= collision_free(
                oa[i : i + 1, None, w], ob[i : i + 1, None, w], proof.a[None, cols, w], proof.b[None, cols, w],
                length, proof.safety_m, slices=proof.slices,
            )[0]  # fmt: skip
        if owners is not None and owners[i] >= 0:
            alone |= cols == owners[i]  # a boat is no threat to itself
        assert alone.all(), f"row {i} proven by rows() but not on its own"


@given(
    seed=st.integers(0, 2**32 - 1),
    windowed=st.booleans(),
    always=st.booleans(),
    grid=st.booleans(),
    near=st.booleans(),
)
def test_windowed_contacts_follow_their_plans(seed: int, windowed: bool, always: bool, grid: bool, near: bool) -> None:
    rng = np.random.default_rng(seed)
    m, n, w = int(rng.integers(1, 12)), int(rng.integers(1, 6)), int(rng.integers(1, 4))
    lengths = tuple(float(x) for x in rng.choice([10.0, 60.0, 120.0], size=w))
    proof = WindowedContacts(boxes(rng, (m, w), 1.0), boxes(rng, (m, w), 300.0), lengths, 8.0, 8)
    if always:  # the prepared sides from the first call on, whatever its columns
        proof._worth_preparing = lambda cols: True  # type: ignore[method-assign]
    dense_limit = 0 if windowed else proofs.DENSE_PAIRS
    for _ in range(3):
        oa, ob = boxes(rng, (n, w), 1.0), boxes(rng, (n, w), 300.0)
        cols = random_cols(rng, m)
        old, proofs.DENSE_PAIRS = proofs.DENSE_PAIRS, dense_limit
        old_rows, old_near = proofs.ROWS_DENSE_PAIRS, proofs.NEAR_PAIRS
        if grid:  # rows() through the grid, else (few rows) on every pair of each window
            proofs.ROWS_DENSE_PAIRS = 0
        # The dense matrix on the near pairs only (free_near), or on every pair (free).
        proofs.NEAR_PAIRS = 0 if near else 10**9
        try:
            got = proof.matrix(oa, ob, cols)
            rows = proof.rows(oa, ob, cols)
        finally:
            proofs.DENSE_PAIRS, proofs.ROWS_DENSE_PAIRS, proofs.NEAR_PAIRS = old, old_rows, old_near
        # The dense path (every window rescaled to one length) against its fresh form, the windowed one
        # against one fresh call per window.
        ref = (
            fresh_matrix(proof, oa, ob, cols)
            if windowed
            else proof._dense_against(oa, ob, proof.a[cols], proof.b[cols])
        )
        assert np.array_equal(got, ref)
        assert_rows_bracketed(proof, oa, ob, cols, rows, np.asarray(ref.all(axis=1), dtype=bool))
        # Plans change between the calls, one column or many.
        if rng.random() < 0.5:
            c = int(rng.integers(m))
            proof.set_plan(c, boxes(rng, (w,), 1.0), boxes(rng, (w,), 300.0))
        else:
            cs = rng.permutation(m)[: int(rng.integers(1, m + 1))].astype(np.intp)
            proof.set_plans(cs, boxes(rng, (cs.size, w), 1.0), boxes(rng, (cs.size, w), 300.0))


@given(seed=st.integers(0, 2**32 - 1), grid=st.booleans())
def test_windowed_rows_with_repeated_trajectories(seed: int, grid: bool) -> None:
    # rows() proves each run of equal consecutive rows (boxes and owner) once: the verdicts of every row, runs of
    # equal boxes with different owners (a boat is no threat to itself) and equal boxes apart included; through
    # the grid or (few rows) on every pair of the window, the same verdicts.
    rng = np.random.default_rng(seed)
    m, w = int(rng.integers(1, 12)), int(rng.integers(1, 4))
    lengths = tuple(float(x) for x in rng.choice([10.0, 60.0, 120.0], size=w))
    proof = WindowedContacts(boxes(rng, (m, w), 1.0), boxes(rng, (m, w), 300.0), lengths, 8.0, 8)
    base_a, base_b = boxes(rng, (4, w), 1.0), boxes(rng, (4, w), 300.0)
    pick = np.sort(rng.integers(0, 4, int(rng.integers(1, 12))))
    if rng.random() < 0.5:
        pick = rng.permutation(pick)
    oa, ob = base_a[pick].copy(), base_b[pick].copy()
    if rng.random() < 0.5:  # some windows equal across the rows, others not (a shared turn, then courses)
        oa[:, 0], ob[:, 0] = base_a[0, 0], base_b[0, 0]
    owners = rng.integers(-1, m, pick.size).tolist() if rng.random() < 0.5 else None
    cols = random_cols(rng, m)
    old, proofs.DENSE_PAIRS = proofs.DENSE_PAIRS, 0  # the windowed path
    old_rows = proofs.ROWS_DENSE_PAIRS
    if grid:
        proofs.ROWS_DENSE_PAIRS = 0
    try:
        got = proof.rows(oa, ob, cols, owners)
        want = np.asarray(proof.matrix(oa, ob, cols, owners).all(axis=1), dtype=bool)
    finally:
        proofs.DENSE_PAIRS, proofs.ROWS_DENSE_PAIRS = old, old_rows
    assert_rows_bracketed(proof, oa, ob, cols, got, want, owners)


# ------------------------------------------------------------------------------ the pre-filter's grid


def reach_boxes(rng: np.random.Generator, n: int) -> tuple[Array, Array]:
    """Random reach boxes (2, n): touching integer lattices, points, a few wide or huge or infinite ones."""
    scale = float(rng.choice([1.0, 1e3, 1e300]))
    lo = rng.normal(0.0, scale, (2, n))
    width = rng.exponential(scale / 10, (2, n))
    if rng.random() < 0.3:  # equal widths: h is every box's width, overlaps of almost h are frequent
        width[:] = scale / 10
    if rng.random() < 0.5:
        lo, width = np.round(lo), np.round(width)
    width[rng.random(width.shape) < 0.2] = 0.0
    width[rng.random(width.shape) < 0.05] *= 100.0
    hi = lo + width
    if rng.random() < 0.2:
        lo[rng.random(lo.shape) < 0.05] = -np.inf
    if rng.random() < 0.2:
        hi[rng.random(hi.shape) < 0.05] = np.inf
    return lo, hi


@given(seed=st.integers(0, 2**32 - 1), n=st.integers(0, 40), m=st.integers(0, 60))
def test_grid_lists_exactly_the_meeting_pairs(seed: int, n: int, m: int) -> None:
    rng = np.random.default_rng(seed)
    o_lo, o_hi = reach_boxes(rng, n)
    c_lo, c_hi = reach_boxes(rng, m)
    with np.errstate(over="ignore", invalid="ignore"):
        cand_o, cand_c = collision._grid_candidates(o_lo, o_hi, c_lo, c_hi)
    meet = np.all((o_lo[:, :, None] <= c_hi[:, None]) & (c_lo[:, None] <= o_hi[:, :, None]), axis=0)
    got = set(zip(cand_o.tolist(), cand_c.tolist(), strict=True))
    assert len(got) == cand_o.size  # no pair twice
    assert got == set(zip(*(x.tolist() for x in np.nonzero(meet)), strict=True))


@given(seed=st.integers(0, 2**32 - 1), n=st.integers(1, 40), m=st.integers(1, 60), block=st.integers(1, 7))
def test_grid_in_small_blocks_lists_the_same_pairs(seed: int, n: int, m: int, block: int) -> None:
    # The grid's pairs and the meeting test run in blocks of _MEET_BLOCK candidates (whole rows of cells): any
    # block size gives the meeting pairs, in the order of one block.
    rng = np.random.default_rng(seed)
    o_lo, o_hi = reach_boxes(rng, n)
    c_lo, c_hi = reach_boxes(rng, m)
    with np.errstate(over="ignore", invalid="ignore"):
        whole = collision._grid_candidates(o_lo, o_hi, c_lo, c_hi)
        old, collision._MEET_BLOCK = collision._MEET_BLOCK, block
        try:
            blocked = collision._grid_candidates(o_lo, o_hi, c_lo, c_hi)
        finally:
            collision._MEET_BLOCK = old
    assert np.array_equal(whole[0], blocked[0])
    assert np.array_equal(whole[1], blocked[1])


@given(seed=st.integers(0, 2**32 - 1), n=st.integers(1, 30), m=st.integers(1, 40))
def test_grid_meeting_test_with_nan_and_signed_zeros(seed: int, n: int, m: int) -> None:
    # The meeting test compares negated upper corners: a NaN bound meets nothing, -0.0 meets 0.0, as the
    # direct comparisons decide.
    rng = np.random.default_rng(seed)
    o_lo, o_hi = reach_boxes(rng, n)
    c_lo, c_hi = reach_boxes(rng, m)
    for arr in (o_lo, o_hi, c_lo, c_hi):
        arr[rng.random(arr.shape) < 0.05] = np.nan
        zero = rng.random(arr.shape) < 0.1
        arr[zero] = rng.choice([0.0, -0.0], size=int(zero.sum()))
    with np.errstate(over="ignore", invalid="ignore"):
        cand_o, cand_c = collision._grid_candidates(o_lo, o_hi, c_lo, c_hi)
        meet = np.all((o_lo[:, :, None] <= c_hi[:, None]) & (c_lo[:, None] <= o_hi[:, :, None]), axis=0)
    got = set(zip(cand_o.tolist(), cand_c.tolist(), strict=True))
    assert len(got) == cand_o.size
    assert got == set(zip(*(x.tolist() for x in np.nonzero(meet)), strict=True))


def test_grid_near_the_float_maximum() -> None:
    # The lower corners span a finite extent, but o_hi - origin overflows for our second box: its searched
    # range must still reach the contact it meets (the range is clipped in floats, before the integer cast).
    e = 1e307
    o_lo = np.array([[-8.5 * e, 8.5 * e], [0.0, 0.0]])
    o_hi = np.array([[-6.5 * e, 10.5 * e], [1.0, 1.0]])
    c_lo = np.array([[-8.5 * e, 9.0 * e], [0.0, 0.0]])
    c_hi = np.array([[-6.5 * e, 11.0 * e], [0.5, 0.5]])
    with np.errstate(over="ignore", invalid="ignore"):
        assert not np.isfinite(o_hi[0, 1] - o_lo[0, 0])
        cand_o, cand_c = collision._grid_candidates(o_lo, o_hi, c_lo, c_hi)
    assert set(zip(cand_o.tolist(), cand_c.tolist(), strict=True)) == {(0, 0), (1, 1)}


@pytest.mark.parametrize("offset", [0.0, 0.25, 0.5, 0.999, 1.0])
def test_grid_finds_a_contact_a_full_width_below(offset: float) -> None:
    # Every box as wide as the widest (h = 10): a contact whose lower corner is almost h below ours still
    # meets our box, and lies R + 1 cells below at most.
    o_lo = np.array([[0.0, 40.0], [0.0, 40.0]])
    c_lo = np.array([[-10.0 + offset, 40.0 - 10.0 + offset], [-10.0 + offset, 40.0]])
    cand_o, cand_c = collision._grid_candidates(o_lo, o_lo + 10.0, c_lo, c_lo + 10.0)
    assert set(zip(cand_o.tolist(), cand_c.tolist(), strict=True)) == {(0, 0), (1, 1)}


def test_windowed_contacts_refuse_direct_writes() -> None:
    # A write past set_plan(s) would leave the prepared sides stale: it fails instead.
    proof = WindowedContacts(np.zeros((3, 2, 2, 2)), np.zeros((3, 2, 2, 2)), (60.0, 60.0), 8.0, 8)
    with pytest.raises(ValueError, match="read-only"):
        proof.a[0] = 1.0
    with pytest.raises(ValueError, match="read-only"):
        proof.b[1, 0, 0, 0] = 1.0
    proof.set_plan(0, np.ones((2, 2, 2)), np.ones((2, 2, 2)))
    proof.set_plans(np.array([1, 2]), np.ones((2, 2, 2, 2)), np.ones((2, 2, 2, 2)))
    assert proof.a.sum() == 24.0
    assert not proof.a.flags.writeable
