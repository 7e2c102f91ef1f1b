"""The paper's normal/anchor method (Section 4) as a pure state machine."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from common.avoidance import ANCHOR_S, PERIOD_S, AvoidanceParams, AvoidanceState, check_due, step
from common.errors import InvalidArgumentError

#: The paper's machine: anchored for the full anchor time, checks while anchored change nothing.
PAPER = AvoidanceParams(lift_early=False)


def test_safe_check_keeps_the_course_and_schedules_the_next() -> None:
    state = AvoidanceState()
    assert check_due(state, 0.0)
    state, action, until = step(state, 100.0, True)
    assert (action, until) == ("normal", None)
    assert state.mode == "normal"
    assert state.next_check_s == 100.0 + PERIOD_S
    assert not check_due(state, 159.9)
    assert check_due(state, 160.0)


def test_unsafe_check_anchors_for_ten_minutes() -> None:
    state, action, until = step(AvoidanceState(), 100.0, False, PAPER)
    assert (action, until) == ("anchor", 100.0 + ANCHOR_S)
    assert state.mode == "anchor"
    assert state.anchor_until == 700.0
    assert not check_due(state, 699.0)
    assert check_due(state, 700.0)


@pytest.mark.parametrize("verdict", [True, False])
def test_checks_while_anchored_change_nothing(verdict: bool) -> None:
    anchored, _, _ = step(AvoidanceState(), 0.0, False, PAPER)
    state = anchored
    for t in (60.0, 300.0, 599.999):
        state, action, until = step(state, t, verdict, PAPER)
        assert (action, until) == ("anchor", 600.0)
        assert (state.mode, state.anchor_until, state.next_check_s) == ("anchor", 600.0, 600.0)
        assert state.clock_s == t


def test_end_of_anchor_time_is_step_1_again() -> None:
    anchored, _, _ = step(AvoidanceState(), 0.0, False, PAPER)
    resumed, action, until = step(anchored, 600.0, True, PAPER)
    assert (action, until, resumed.mode) == ("normal", None, "normal")
    again, action, until = step(anchored, 600.0, False, PAPER)
    assert (action, until) == ("anchor", 1200.0)
    assert again.anchor_until == 1200.0


def test_without_a_check_the_boat_stays_anchored() -> None:
    anchored, _, _ = step(AvoidanceState(), 0.0, False)
    # Long after anchor_until nothing has been proven: the state is still anchored, and a check is due.
    assert anchored.mode == "anchor"
    assert check_due(anchored, 5000.0)


def test_backward_clock_jump_never_releases_early_nor_anchors_too_long() -> None:
    anchored, _, _ = step(AvoidanceState(), 1000.0, False, PAPER)  # anchored until 1600
    state, action, until = step(anchored, 1300.0, True, PAPER)
    assert (action, until) == ("anchor", 1600.0)
    # The clock jumps back by 800 s: the anchor lasts at most anchor_s from now (not until 1600)...
    state, action, until = step(state, 500.0, True, PAPER)
    assert (action, until) == ("anchor", 1100.0)
    # ...and the remaining time (600 s) is not shorter than before the jump (300 s).
    state, action, _ = step(state, 1099.0, True, PAPER)
    assert action == "anchor"
    state, action, _ = step(state, 1100.0, True, PAPER)
    assert action == "normal"


def test_backward_jump_in_normal_mode_checks_at_once() -> None:
    state, _, _ = step(AvoidanceState(), 5000.0, True)  # next check due at 5060
    assert not check_due(state, 5030.0)
    # The clock jumps back to t = 100: the check is due now, not 4960 s later...
    assert check_due(state, 100.0)
    state, action, _ = step(state, 100.0, True)
    assert action == "normal"
    # ...and then every period on the new clock.
    assert not check_due(state, 159.0)
    assert check_due(state, 160.0)


def test_forward_jump_ends_the_anchor() -> None:
    anchored, _, _ = step(AvoidanceState(), 0.0, False, PAPER)
    state, action, until = step(anchored, 10_000.0, False, PAPER)
    assert (action, until) == ("anchor", 10_600.0)
    state, action, _ = step(state, 10_600.0, np.bool_(True), PAPER)
    assert action == "normal"


def test_paper_procedure_over_an_hour() -> None:
    """A check every minute; the contact makes the course unprovable from minute 5 to minute 17."""
    state = AvoidanceState()
    actions = []
    for minute in range(60):
        t = 60.0 * minute
        assert check_due(state, t) or state.mode == "anchor"  # a check every minute in normal mode
        state, action, _ = step(state, t, not 5 <= minute <= 17, PAPER)
        actions.append(action)
    # Anchored at minute 5 for 10 min (5..14), check at 15 still unsafe: again 15..24, then normal.
    assert actions[:5] == ["normal"] * 5
    assert actions[5:25] == ["anchor"] * 20
    assert actions[25:] == ["normal"] * 35


@given(st.lists(st.tuples(st.floats(-2000, 2000), st.booleans()), min_size=1, max_size=40), st.booleans())
def test_invariants_under_any_clock(events: list[tuple[float, bool]], lift_early: bool) -> None:
    state, t = AvoidanceState(), 10_000.0
    params = AvoidanceParams(lift_early=lift_early)
    for dt, verdict in events:
        t += dt
        before = state
        state, action, until = step(state, t, verdict, params)
        assert action == state.mode
        if action == "anchor":
            if before.mode == "anchor" and before.anchor_until is not None and t >= (before.clock_s or -math.inf):
                # A check while anchored never extends the anchor before its end (either machine).
                assert until is not None
                assert until == before.anchor_until or t >= before.anchor_until
            assert until == state.anchor_until
            assert until is not None
            assert 0.0 < until - t <= params.anchor_s + 1e-9  # (t + anchor_s) - t may round up
        else:
            assert until is None
            assert verdict  # normal only after a proven-safe check...
            if before.mode == "anchor" and not lift_early:  # ...and, anchored, only once the anchor time is over
                assert before.anchor_until is not None
                assert t >= min(before.anchor_until, t + params.anchor_s)


@pytest.mark.parametrize(
    ("call", "argument"),
    [
        (lambda: step(AvoidanceState(), math.nan, True), "t_s"),
        (lambda: step(AvoidanceState(), math.inf, True), "t_s"),
        (lambda: step(AvoidanceState(), 0.0, 1), "proven_safe"),  # type: ignore[arg-type]
        (lambda: step(AvoidanceState(), 0.0, None), "proven_safe"),  # type: ignore[arg-type]
        (lambda: check_due(AvoidanceState(), math.nan), "t_s"),
        (lambda: AvoidanceParams(period_s=0.0), "period_s"),
        (lambda: AvoidanceParams(anchor_s=-1.0), "anchor_s"),
        (lambda: AvoidanceParams(horizon_s=math.inf), "horizon_s"),
        (lambda: AvoidanceParams(lift_early=1), "lift_early"),  # type: ignore[arg-type]
        (lambda: AvoidanceState(mode="anchor"), "anchor_until"),
        (lambda: AvoidanceState(mode="evade"), "mode"),  # type: ignore[arg-type]
        (lambda: AvoidanceState(next_check_s=math.nan), "next_check_s"),
    ],
)
def test_bad_arguments_are_named(call: object, argument: str) -> None:
    with pytest.raises(InvalidArgumentError) as err:
        call()  # type: ignore[operator]
    assert err.value.argument == argument


def test_custom_timing() -> None:
    params = AvoidanceParams(period_s=10.0, anchor_s=30.0, horizon_s=120.0)
    state, action, until = step(AvoidanceState(), 0.0, False, params)
    assert (action, until) == ("anchor", 30.0)
    state, action, _ = step(state, 30.0, True, params)
    assert action == "normal"
    assert state.next_check_s == 40.0


def test_lift_early_a_proven_check_lifts_the_anchor_before_its_end() -> None:
    """anchor_s as a maximum (the default): anchored at t = 0 until 600, a proven check at 120 lifts it."""
    state, action, until = step(AvoidanceState(), 0.0, False)
    assert (action, until) == ("anchor", 600.0)
    # Checked every period while anchored, not only at the end.
    assert not check_due(state, 59.0)
    assert check_due(state, 60.0)
    state, action, until = step(state, 60.0, False)
    assert (action, until, state.next_check_s) == ("anchor", 600.0, 120.0)  # not extended
    state, action, until = step(state, 120.0, True)
    assert (action, until, state.mode, state.next_check_s) == ("normal", None, "normal", 180.0)
    # The paper's machine, same checks: anchored until 600.
    paper, _, _ = step(AvoidanceState(), 0.0, False, PAPER)
    paper, _, _ = step(paper, 60.0, False, PAPER)
    paper, action, until = step(paper, 120.0, True, PAPER)
    assert (action, until) == ("anchor", 600.0)


def test_lift_early_checks_never_past_the_anchor_end() -> None:
    params = AvoidanceParams(period_s=60.0, anchor_s=90.0)
    state, _, _ = step(AvoidanceState(), 0.0, False, params)
    state, _, _ = step(state, 60.0, False, params)
    assert state.next_check_s == 90.0  # the anchor's end, not 120
    state, action, until = step(state, 90.0, False, params)
    assert (action, until) == ("anchor", 180.0)  # Step 1 failed at the end: a new anchor time


def test_lift_early_paper_procedure_over_an_hour() -> None:
    """The hour of test_paper_procedure_over_an_hour with anchor_s as a maximum: normal again at minute 18."""
    state = AvoidanceState()
    actions = []
    for minute in range(60):
        t = 60.0 * minute
        assert check_due(state, t)  # a check every minute, anchored or not
        state, action, _ = step(state, t, not 5 <= minute <= 17)
        actions.append(action)
    assert actions[:5] == ["normal"] * 5
    assert actions[5:18] == ["anchor"] * 13
    assert actions[18:] == ["normal"] * 42
