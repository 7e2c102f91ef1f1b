"""The paper's "Method for avoiding collisions" (Section 4) as a pure state machine; time is an argument.

The paper: take ``t_max = 10 min`` and apply every minute

- Step 1, *normal mode*: using Proposition 1, check that the current course is collision-free; if not, go to
  Step 2.
- Step 2, *anchor mode*: anchor (virtually) for 10 minutes, then go to Step 1.

Here a *check* is the verdict of :func:`common.collision.collision_free` (or its pre-filtered variants) for
the current course over ``horizon_s``, computed by the caller and passed to :func:`step` with the time it
applies to. The machine decides:

- normal mode: a proven-safe check keeps the course (next check due ``period_s`` later); a check that is
  not proven safe anchors until ``t + anchor_s``;
- anchored, before ``anchor_until``, with ``AvoidanceParams(lift_early=False)`` (the paper): checks do not
  change anything; the paper anchors for the full 10 min and checks again only afterwards (a fresh "safe"
  does not cut the anchor short, a fresh "unsafe" does not extend it: it is acted upon at the end of the
  anchor time, since the next check is due then);
- anchored, before ``anchor_until``, with ``lift_early=True`` (the default, beyond the paper): ``anchor_s``
  is a maximum. A check is due every period as under way; a proven-safe check lifts the anchor (normal mode),
  one that is not proven keeps the anchor until the same ``anchor_until`` (not extended). The check must then
  be of the course *as resumed from where the boat is anchored* (the caller's job: a boat at rest needs its
  turn from rest before it is on its course, :func:`common.traffic.reach.line_traj` ``from_rest_s``). Why:
  the paper's 10 minutes cost the full anchor time after a ship that has long passed (docs/decisions.md §1,
  cause 1: 550-620 s of delay per encounter), and a spurious anchor (a fleet boat's plan, a late status)
  then shifts the rest of the boat's run; checking again every period is the paper's own rhythm;
- anchored, at or after ``anchor_until``: the check is Step 1 again: safe resumes normal mode, not proven
  anchors for another ``anchor_s``. Without a check the boat stays anchored: nothing has been proven.

**Clock jumps.** A clock that jumps backward (GPS time fix, simulation restart) must neither release the
anchor early nor anchor for longer than ``anchor_s``. The state remembers the time of the last call
(``clock_s``); a call with an earlier time re-bases the deadlines: the anchor ends at most ``anchor_s``
after the new time (the remaining anchor time never shrinks through a backward jump, and stays bounded),
and in normal mode a check is due at once (:func:`check_due` returns True) instead of a period after a
time that now lies in the future. A forward jump simply makes the anchor end and the next check due.

Pure: no clock, no I/O. Bad arguments raise :class:`common.errors.InvalidArgumentError` naming them.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from typing import Literal

import numpy as np

from common.errors import InvalidArgumentError
from common.validate import check_fields, finite_float

__all__ = [
    "ANCHOR_S",
    "HORIZON_S",
    "PERIOD_S",
    "Action",
    "AvoidanceParams",
    "AvoidanceState",
    "check_due",
    "step",
]

Action = Literal["normal", "anchor"]
"""What the boat does: follow its course (``"normal"``) or hold position (``"anchor"``)."""

PERIOD_S = 60.0
"""The paper: apply the procedure every minute."""
HORIZON_S = 600.0
"""The paper: t_max = 10 min."""
ANCHOR_S = 600.0
"""The paper: anchor for 10 minutes."""


@dataclass(frozen=True, kw_only=True)
class AvoidanceParams:
    """Timing of the method, in seconds (defaults from the paper).

    Raises:
        InvalidArgumentError: naming the field, for a value that is not finite and > 0.
    """

    period_s: float = PERIOD_S
    horizon_s: float = HORIZON_S
    anchor_s: float = ANCHOR_S
    lift_early: bool = True
    """``anchor_s`` as a maximum: a proven check lifts the anchor before ``anchor_until`` (module docstring);
    False is the paper's machine (anchored for the full ``anchor_s``)."""

    def __post_init__(self) -> None:
        check_fields(self, positive=("period_s", "horizon_s", "anchor_s"))
        if not isinstance(self.lift_early, bool):
            raise InvalidArgumentError("lift_early", f"expected a bool, got {type(self.lift_early).__name__}")


@dataclass(frozen=True, kw_only=True)
class AvoidanceState:
    """The machine's state (restorable: plain values).

    Attributes:
        mode: ``"normal"`` or ``"anchor"``.
        anchor_until: end of the current anchor time (s, same clock as ``t_s``), None in normal mode.
        next_check_s: when the next check is due (s), None before the first check (due at once).
        clock_s: the time of the last call of :func:`step`, None before the first (detects backward jumps).
    """

    mode: Action = "normal"
    anchor_until: float | None = None
    next_check_s: float | None = None
    clock_s: float | None = None

    def __post_init__(self) -> None:
        if self.mode not in ("normal", "anchor"):
            raise InvalidArgumentError("mode", f"must be 'normal' or 'anchor', got {self.mode!r}")
        if (self.mode == "anchor") != (self.anchor_until is not None):
            raise InvalidArgumentError("anchor_until", "must be set exactly when mode is 'anchor'")
        for name in ("anchor_until", "next_check_s", "clock_s"):
            value = getattr(self, name)
            if value is not None:
                finite_float(name, value)


def check_due(state: AvoidanceState, t_s: float) -> bool:
    """Whether a new check should be computed at ``t_s``: the first one, then every period (while anchored:
    at the end of the anchor time, or every period with ``lift_early``), and at once after a backward clock
    jump. Raises InvalidArgumentError for a non-finite t_s."""
    t = finite_float("t_s", t_s)
    if state.clock_s is not None and t < state.clock_s:
        return True
    return state.next_check_s is None or t >= state.next_check_s


def step(
    state: AvoidanceState,
    t_s: float,
    proven_safe: bool | np.bool_,
    params: AvoidanceParams = AvoidanceParams(),
) -> tuple[AvoidanceState, Action, float | None]:
    """Apply one check (paper Section 4, Steps 1 and 2).

    Args:
        state: the current state (``AvoidanceState()`` at start).
        t_s: the time the check applies to, seconds (any clock, the same for every call).
        proven_safe: the verdict for the current course over ``params.horizon_s`` (True only if proven).
        params: timing.

    Returns:
        ``(new_state, action, anchor_until)``: the action to take now and, when anchored, until when.

    Raises:
        InvalidArgumentError: naming ``t_s`` (not finite, or so large that a deadline overflows) or
            ``proven_safe`` (not a bool).
    """
    t = finite_float("t_s", t_s)
    if not isinstance(proven_safe, bool | np.bool_):
        raise InvalidArgumentError("proven_safe", f"expected a bool, got {type(proven_safe).__name__}")
    if not math.isfinite(t + max(params.anchor_s, params.period_s)):
        raise InvalidArgumentError("t_s", f"too large: a deadline t_s + {params.anchor_s} overflows ({t!r})")
    anchor_until = state.anchor_until
    if anchor_until is not None and state.clock_s is not None and t < state.clock_s:
        # Backward clock jump: keep the anchor, but for at most anchor_s from the new time.
        anchor_until = min(anchor_until, t + params.anchor_s)
    if state.mode == "anchor" and anchor_until is not None and t < anchor_until:
        if params.lift_early and bool(proven_safe):
            # anchor_s as a maximum: the course (resumed from the anchor) is proven again; Step 1 from here.
            return AvoidanceState(mode="normal", next_check_s=t + params.period_s, clock_s=t), "normal", None
        if params.lift_early:
            # Not proven yet: stay anchored until the same anchor_until, check again a period later.
            nxt = min(anchor_until, t + params.period_s)
            return replace(state, anchor_until=anchor_until, next_check_s=nxt, clock_s=t), "anchor", anchor_until
        # The paper: Step 2 is still running, stay anchored for the full anchor time, whatever the check says.
        return replace(state, anchor_until=anchor_until, next_check_s=anchor_until, clock_s=t), "anchor", anchor_until
    if bool(proven_safe):
        # Step 1: the course is proven collision-free; check again one period later.
        return AvoidanceState(mode="normal", next_check_s=t + params.period_s, clock_s=t), "normal", None
    # Step 1 failed: Step 2, anchor for anchor_s, then check again (with lift_early: every period until then).
    until = t + params.anchor_s
    nxt = min(until, t + params.period_s) if params.lift_early else until
    return AvoidanceState(mode="anchor", anchor_until=until, next_check_s=nxt, clock_s=t), "anchor", until
