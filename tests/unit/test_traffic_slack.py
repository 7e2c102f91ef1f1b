"""The nominal fallback's time slack (common.traffic.engine.NominalSlack, docs/decisions.md §1.3).

The clearance with a slack is a minimum over a rectangle (time in the window, how much earlier the contact
is): checked against a dense grid of that rectangle; the pre-filter's bound still holds with the chords
grown for it, and the broadcast forms give the gathered pairs' floats.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
from hypothesis import given
from hypothesis import strategies as st

from common.traffic.nominal import (
    nominal_chords,
    nominal_clearance_pairs,
    nominal_clearance_upto,
    nominal_far,
    nominal_min_slack,
    nominal_one_clearance,
    nominal_pair_clearance,
    nominal_pick,
    nominal_rows_clearance,
    nominal_slack,
    slack_chords,
)
from tests.unit.test_traffic_nominal import LENGTHS, STARTS, _cases


def test_no_slack_is_none_and_the_slack_never_reaches_before_the_cycle() -> None:
    assert nominal_slack(STARTS, 0.0) is None
    slack = nominal_slack(STARTS, 60.0)
    assert slack is not None
    np.testing.assert_array_equal(slack.lo, [-0.0, -30.0, -60.0, -60.0, -60.0, -60.0])


@given(seed=st.integers(0, 2**32 - 1), slack_s=st.sampled_from([1.0, 35.0, 60.0, 120.0]))
def test_the_clearance_is_the_minimum_over_the_rectangle(seed: int, slack_s: float) -> None:
    rng = np.random.default_rng(seed)
    n, lengths, starts = 60, (35.0, 15.0, 70.0), (0.0, 35.0, 50.0)
    p = rng.normal(0.0, 300.0, (n, 3, 2))
    v = rng.normal(0.0, 8.0, (n, 3, 2))
    c = rng.normal(0.0, 8.0, (n, 3, 2))
    v[rng.random(n) < 0.2] = 0.0  # still relative motion: the d = 0 edge alone
    c[rng.random(n) < 0.2] = 0.0  # a still contact: no slack at all
    par = rng.random(n) < 0.2
    c[par] = 0.5 * v[par]  # parallel: no single point inside
    slack = nominal_slack(starts, slack_s)
    assert slack is not None
    got = nominal_min_slack(p.copy(), v.copy(), c.copy(), lengths, slack.lo)
    best = np.full(n, np.inf)
    bound = np.zeros(n)
    for w, length in enumerate(lengths):
        s = np.linspace(0.0, length, 81)
        d = np.linspace(float(slack.lo[w]), 0.0, 81)
        ss, dd = np.meshgrid(s, d)
        q = p[:, w, None, None] + ss[None, ..., None] * v[:, w, None, None] - dd[None, ..., None] * c[:, w, None, None]
        best = np.minimum(best, np.hypot(q[..., 0], q[..., 1]).min(axis=(1, 2)))
        # Every point of the rectangle is within half a grid step (each way) of a grid point.
        step = np.hypot(v[:, w, 0], v[:, w, 1]) * (s[1] - s[0]) + np.hypot(c[:, w, 0], c[:, w, 1]) * abs(d[1] - d[0])
        bound = np.maximum(bound, step / 2.0)
    assert (got <= best + 1e-9 * (1.0 + best)).all()
    assert (got >= best - bound - 1e-9).all()
    # With the slack, never more than the midpoints at their own times.
    zero = np.zeros((1, 3, 2))
    plain = nominal_pair_clearance(v, p, zero, zero, lengths, np.arange(n), np.zeros(n, dtype=np.intp))
    assert (got <= plain + 1e-9 * (1.0 + plain)).all()


def test_a_faster_vessel_from_astern_is_near_a_track_it_crosses_just_ahead_of() -> None:
    """The case of docs/decisions.md §1.3: our boat's midpoint still for 120 s (a line from rest), then on its
    line 120 m across a track a 12 m/s vessel sails 600 m astern of us: at their own times the vessel is past
    (nothing within 180 m); 60 s of slack sees us reach the track just ahead of it."""
    lengths, starts = (120.0, 120.0), (0.0, 120.0)
    own_b = np.array([[[0.0, 0.0], [220.0, 120.0]]])
    own_a = np.array([[[0.0, 0.0], [3.9, 0.0]]])
    con_b = np.array([[[-520.0, 190.0], [920.0, 170.0]]])
    con_a = np.array([[[12.0, -0.2], [12.0, -0.2]]])
    k_of, c_of = np.array([0]), np.array([0])
    plain = nominal_pair_clearance(own_a, own_b, con_a, con_b, lengths, k_of, c_of)
    slack = nominal_slack(starts, 60.0)
    slacked = nominal_pair_clearance(own_a, own_b, con_a, con_b, lengths, k_of, c_of, slack)
    assert plain[0] > 150.0
    assert slacked[0] < 100.0


def _every_pair(k: int, c: int) -> tuple[np.ndarray, np.ndarray]:
    """The (own, contact) rows of every pair of ``k`` trajectories and ``c`` contacts, own-major."""
    return np.repeat(np.arange(k, dtype=np.intp), c), np.tile(np.arange(c, dtype=np.intp), k)


@given(_cases(), st.sampled_from([10.0, 60.0, 300.0]))
def test_left_out_pairs_have_enough_with_the_slack_and_the_pick_is_the_same(
    case: tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, float], slack_s: float
) -> None:
    own_a, own_b, con_a, con_b, enough = case
    slack = nominal_slack(STARTS, slack_s)
    k, c = own_a.shape[0], con_a.shape[0]
    k_of, c_of = _every_pair(k, c)
    per_pair = nominal_pair_clearance(own_a, own_b, con_a, con_b, LENGTHS, k_of, c_of, slack)
    own = nominal_chords(own_a, own_b, STARTS, LENGTHS)
    con = slack_chords(nominal_chords(con_a, con_b, STARTS, LENGTHS), con_a, slack)
    far = nominal_far(own, con, k_of, c_of, enough, slack)
    assert (per_pair[far] >= enough).all()
    # The contacts' run over the slack as slack_chords keeps it, or computed per pair: the same pairs.
    assert con.run is not None
    np.testing.assert_array_equal(nominal_far(own, replace(con, run=None), k_of, c_of, enough, slack), far)
    full = nominal_clearance_pairs(own_a, own_b, con_a, con_b, LENGTHS, k_of, c_of, k, slack)
    upto = nominal_clearance_upto(own_a, own_b, con_a, con_b, LENGTHS, k_of, c_of, k, enough, own, con, slack)
    below = full < enough
    np.testing.assert_array_equal(upto[below], full[below])
    assert (upto[~below] >= enough).all()
    assert nominal_pick(upto, enough) == nominal_pick(full, enough)
    for i in range(k):
        np.testing.assert_array_equal(
            nominal_one_clearance(own_a[i], own_b[i], con_a, con_b, LENGTHS, slack), per_pair[i * c : (i + 1) * c]
        )
    ks = np.arange(k, dtype=np.intp)
    np.testing.assert_array_equal(
        nominal_rows_clearance(own_a, own_b, con_a, con_b, LENGTHS, ks, slack), per_pair.reshape(k, c)
    )


@given(_cases(), st.sampled_from([10.0, 60.0, 300.0]))
def test_a_bar_leaves_the_values_below_it_exact_and_the_others_at_least_it(
    case: tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, float], slack_s: float
) -> None:
    """``enough_m`` (the fallback's bar): the windows it leaves out cannot bring a pair below it."""
    own_a, own_b, con_a, con_b, enough = case
    slack = nominal_slack(STARTS, slack_s)
    k, c = own_a.shape[0], con_a.shape[0]
    k_of, c_of = _every_pair(k, c)
    full = nominal_pair_clearance(own_a, own_b, con_a, con_b, LENGTHS, k_of, c_of, slack)
    barred = nominal_pair_clearance(own_a, own_b, con_a, con_b, LENGTHS, k_of, c_of, slack, enough)
    below = full < enough
    np.testing.assert_array_equal(barred[below], full[below])
    assert (barred[~below] >= enough).all()
    ks = np.arange(k, dtype=np.intp)
    rows = nominal_rows_clearance(own_a, own_b, con_a, con_b, LENGTHS, ks, slack, enough)
    np.testing.assert_array_equal(rows, barred.reshape(k, c))
    # Some rows on their own: the same floats as among every row (the fallback keeps rows once computed).
    some = ks[1::2] if k > 1 else ks
    np.testing.assert_array_equal(
        nominal_rows_clearance(own_a, own_b, con_a, con_b, LENGTHS, some, slack, enough), rows[some]
    )
    for i in range(k):
        one = nominal_one_clearance(own_a[i], own_b[i], con_a, con_b, LENGTHS, slack, enough)
        np.testing.assert_array_equal(one, barred[i * c : (i + 1) * c])


def test_a_bar_does_not_leave_out_a_contact_that_comes_near_only_with_the_slack() -> None:
    """The astern case above with a bar of 100 m: the window at its own times is 180 m off, less than the bar
    plus the vessel's run over the slack (12 m/s for 60 s), so it is computed and found near."""
    lengths, starts = (120.0, 120.0), (0.0, 120.0)
    own_b = np.array([[[0.0, 0.0], [220.0, 120.0]]])
    own_a = np.array([[[0.0, 0.0], [3.9, 0.0]]])
    con_b = np.array([[[-520.0, 190.0], [920.0, 170.0]]])
    con_a = np.array([[[12.0, -0.2], [12.0, -0.2]]])
    k_of, c_of = np.array([0]), np.array([0])
    slack = nominal_slack(starts, 60.0)
    full = nominal_pair_clearance(own_a, own_b, con_a, con_b, lengths, k_of, c_of, slack)
    barred = nominal_pair_clearance(own_a, own_b, con_a, con_b, lengths, k_of, c_of, slack, 100.0)
    np.testing.assert_array_equal(barred, full)
    assert barred[0] < 100.0
