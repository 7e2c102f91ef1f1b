"""The decision per boat (paper Section 4 "Method for avoiding collisions", then beyond the paper).

Given what was proven, :func:`decide` picks the action: the paper's state machine
(:func:`common.avoidance.step`) says normal or anchor from the line's proof; an anchor that is not proven is
replaced by the proven escape course nearest to the line's course; if nothing is proven the verdict says so
(``proven_safe=False``) and names the threats of the line and of the anchor. The proofs are asked lazily
(callables): a boat on a proven line costs no anchor or escape proof.

Two choices beyond that (docs/traffic.md §3.3):

- ``prefer_escape``: the anchor is proven but the line is blocked only by fleet boats (two fleet boats
  anchored on each other's line wait for each other forever): a proven escape course is preferred to the
  anchor.
- ``fallback``: nothing is proven: instead of anchoring (on a ship's track, the anchor is where the ship
  goes), a candidate with enough *nominal* clearance (box midpoints of ours and of every contact's): the
  line, the anchor or an escape course; still ``proven_safe=False``, threats named.

And one between fleet boats (:func:`fleet_roles`, docs/decisions.md §1.2): two fleet boats whose lines block
each other get a give-way / stand-on pair that lasts across cycles (COLREG rules 16 and 17: one keeps out of
the way, the other keeps its course and speed), so that they stop taking turns.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence, Set
from dataclasses import dataclass

from common.frames import theta_to_compass_deg, wrap_360
from common.messages import Action, Mode, SafetyVerdict

__all__ = ["Decision", "course_compass_deg", "decide", "fleet_roles", "resume_time"]


@dataclass(frozen=True)
class Decision:
    """What one boat is told (the fields of its SafetyVerdict that the proofs decide)."""

    action: Action
    proven_safe: bool
    anchor_until: float | None
    evade_course_deg: float | None
    threats: tuple[int, ...]


def decide(
    paper_action: Action,
    anchor_until: float | None,
    line_threats: Sequence[int],
    anchor_proof: Callable[[], tuple[bool, Sequence[int]]],
    escape_course: Callable[[], float | None],
    *,
    prefer_escape: bool = False,
    fallback: Callable[[], tuple[Action, float | None]] | None = None,
) -> Decision:
    """The action for a boat whose line proof led the paper's machine to ``paper_action``.

    ``anchor_proof()`` gives (anchor proven, the threats not proven for the anchor); ``escape_course()``
    the first proven escape course (paper frame, radians), or None. ``prefer_escape``: try the escape
    courses before a proven anchor. ``fallback()``, when nothing is proven: the unproven action to take and,
    for ``"evade"``, its course (paper frame, radians); without it, an unproven anchor.
    """
    if paper_action != "anchor":
        return Decision(paper_action, True, None, None, tuple(line_threats))
    anchored, anchor_threats = anchor_proof()
    if anchored:
        course = escape_course() if prefer_escape else None
        if course is not None:
            return Decision("evade", True, None, course_compass_deg(course), tuple(line_threats))
        return Decision("anchor", True, anchor_until, None, tuple(line_threats))
    course = escape_course()
    if course is not None:
        return Decision("evade", True, None, course_compass_deg(course), tuple(line_threats))
    threats = tuple(sorted(set(line_threats) | set(anchor_threats)))
    action, course = fallback() if fallback is not None else ("anchor", None)
    if action == "evade" and course is not None:
        return Decision("evade", False, None, course_compass_deg(course), threats)
    if action == "normal":
        return Decision("normal", False, None, None, threats)
    return Decision("anchor", False, anchor_until, None, threats)


def course_compass_deg(course_rad: float) -> float:
    """A course (radians, the paper's angle) as the compass degrees a verdict carries, in [0, 360)."""
    deg = float(wrap_360(theta_to_compass_deg(course_rad)))
    return 0.0 if deg >= 360.0 else deg


def resume_time(
    resume_t_s: float | None, previous: SafetyVerdict | None, status_mode: Mode, verdict: SafetyVerdict
) -> float | None:
    """When the boat was last told to follow its line again, after ``verdict`` (docs/traffic.md §3.2).

    A line verdict after one that may have left the boat at rest or off its line (an anchor, an evasion, none
    at all: the stale-verdict policy anchors, a verdict that ran out before this one) or while its status says
    anchored starts a resumption at ``verdict.t``; a later line verdict keeps it; an anchor or an evasion ends
    it (None: the engine then boxes the boat as at rest from those).
    """
    if verdict.action != "normal":
        return None
    may_rest = (
        previous is None or previous.action != "normal" or previous.valid_until <= verdict.t or status_mode == "anchor"
    )
    return verdict.t if may_rest else resume_t_s


def fleet_roles(boat_id: str, blockers: Set[str], gives_way_to: Mapping[str, Set[str]]) -> tuple[bool, frozenset[str]]:
    """The give-way / stand-on pairs of a fleet boat whose line is blocked by the fleet boats ``blockers``.

    ``gives_way_to[x]``: the boats x gives way to (pairs made at earlier decisions, this cycle's included).
    A blocker that is in no pair with ``boat_id`` yet is a new conflict: the boat decided first stands on and
    the blocker gives way to it (the blocker, decided later or at the next cycle, sees this boat's plan: an
    anchor where it is, a box small and fixed, around which an evasion is proven more easily than around a
    line). Returns ``(stands_on, new)``: ``stands_on`` when every blocker gives way to this boat (it waits,
    at a proven anchor, rather than evading as well: two boats evading the same way keep blocking each other;
    docs/decisions.md §1.2); ``new``: the blockers that now give way to it. A blocker this boat gives way to
    leaves ``stands_on`` False (it keeps out of the way: the engine's other choices apply). Pure.
    """
    own = gives_way_to.get(boat_id, frozenset())
    new = frozenset(y for y in blockers if y not in own and boat_id not in gives_way_to.get(y, frozenset()))
    yielding = {y for y in blockers if boat_id in gives_way_to.get(y, frozenset())} | new
    return bool(blockers) and yielding == set(blockers), new
