"""The boat's steering modes other than line following: hold, done, course holding (evade), virtual anchor.

Pure functions of the paper's frame (docs/contract.md §1: radians from East, counter-clockwise; ``psi`` the direction
the wind blows **toward**; positions in metres East/North of a local origin). No clocks, no I/O.

Why these commands (measured in the model :mod:`common.sailboat`; numbers and commands in docs/boat.md):

- **hold** and **done** sheet the sail in completely (``sail_max = 0``) and put the rudder hard over
  (``rudder_max``). A boat that does not know where it is (stale sensors) cannot steer a course: every heading
  it would aim for is a guess. What it can do without knowing anything is take the power out of the sail and
  brake. With the boom on the centre line the model's sail drive (``fs sin δs``) and yaw moment
  (``fs (p5 - p6 cos δs)`` with p5 = p6) are both zero at *every* heading. The hull's own drag is tiny
  (``p1 v|v| / p8``: a boat at 3 m/s still coasts 416 m in 5 minutes with the rudder centred), but the rudder
  is a strong brake (``p4 sin² δr / p8``, 3.3 1/s at 45 degrees): the boat turns on the spot and stops within
  seconds, then drifts at ``drift * wind speed``. An *eased* sheet would be worse than useless: with the wind
  aft of the beam the eased sail drives the boat downwind at nearly the wind's speed (3 km in 10 minutes in a
  5 m/s wind). A real boat behaves alike: an eased main runs with the wind, a centred main with the helm hard
  over rounds the boat up and stops it.
- **anchor** cannot be "head to wind, sail sheeted in": that only stops the boat, and the hull then drifts
  downwind at ``drift * wind speed`` (0.5 m/s in a 5 m/s wind: 300 m in 10 minutes); a boat at rest head to
  wind is moreover in irons (no drive, no steering) for good. The virtual anchor keeps the boat *sailing*: it
  follows a short line through the anchor point, across the wind (a beam reach), and turns around at each end;
  the paper's Section 2 controller on that line (Steps 1-11) with a small incidence angle ``gamma_inf`` so that
  the course toward the line never enters the no-go zone (no tacking), and the sail trimmed by the Step 12
  cardioid *of the actual heading* rather than of the wanted course, so that the sail keeps drawing while the
  boat turns around (with the wanted course's trim it goes slack in the turn, the full rudder brakes the hull to
  a standstill and the boat is in irons). The line's attraction heads the boat up just enough to cancel the
  downwind drift.
- **evade** holds a compass course: the paper's Steps 4-12 with the line angle equal to the course and a zero
  cross-track error, so a course in the no-go zone becomes the close-hauled course (Step 7) of the nearer tack.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass, replace
from typing import Final

from common.controller import ControllerParams, Decision, decide
from common.errors import InvalidArgumentError
from common.frames import wrap_pi_unchecked
from common.validate import check_fields, finite_float

__all__ = [
    "HOLD_SAIL_RAD",
    "AnchorParams",
    "AnchorState",
    "anchor_step",
    "course_hold",
    "hold_actuators",
    "nearest_tack",
]

#: The mainsheet limit of hold and done (radians): sheet fully in, the sail carries no force.
HOLD_SAIL_RAD: Final = 0.0


def hold_actuators(rudder_max_rad: float) -> tuple[float, float]:
    """``(rudder_rad, sail_max_rad)`` of the hold and done modes: rudder hard over (a brake), sheet fully in."""
    return rudder_max_rad, HOLD_SAIL_RAD


def nearest_tack(course_rad: float, psi_rad: float, zeta_rad: float) -> int:
    """The tack q (+1/-1) whose close-hauled course ``pi + psi - q zeta`` (Step 7) is nearer to ``course_rad``."""
    plus = abs(wrap_pi_unchecked(math.pi + psi_rad - zeta_rad - course_rad))
    minus = abs(wrap_pi_unchecked(math.pi + psi_rad + zeta_rad - course_rad))
    return 1 if plus <= minus else -1


def course_hold(course_rad: float, theta_rad: float, psi_rad: float, params: ControllerParams) -> Decision:
    """Steer a constant course (radians from East, CCW): Steps 4-12 with phi = course and e = 0.

    With e = 0, Step 4 gives theta* = course; Steps 5-6 then choose the close-hauled course when the course lies
    in the no-go zone, on the tack nearer to the course (so the boat does not tack for nothing).

    Raises:
        InvalidArgumentError: naming the argument, for a non-finite angle.
    """
    course = finite_float("course_rad", course_rad)
    psi = finite_float("psi_rad", psi_rad)
    q = nearest_tack(course, psi, params.zeta)
    return decide(0.0, course, theta_rad, psi, q, params)


@dataclass(frozen=True, kw_only=True)
class AnchorParams:
    """Shape of the virtual anchor's beam-reach line (see the module docstring).

    Attributes:
        half_length_m: distance from the anchor point to each end of the line, metres (> 0).
        corridor_m: the controller's cutoff distance r on that line, metres (> 0).
        gamma_inf_rad: the controller's incidence angle on that line, radians in (0, pi/2 - zeta] for the
            default zeta: pi/8 keeps the course toward the line at least 67.5 degrees from the wind.
    """

    half_length_m: float = 25.0
    corridor_m: float = 10.0
    gamma_inf_rad: float = math.pi / 8

    def __post_init__(self) -> None:
        check_fields(self, positive=("half_length_m", "corridor_m", "gamma_inf_rad"), store=True)
        if self.gamma_inf_rad > math.pi / 2:
            raise InvalidArgumentError("gamma_inf_rad", f"must be <= pi/2, got {self.gamma_inf_rad!r}")


@dataclass(frozen=True, kw_only=True)
class AnchorState:
    """The virtual anchor's memory: the line's direction (radians from East, CCW) and the tack q."""

    line_rad: float
    q: int = 1


@functools.lru_cache(maxsize=64)
def _line_params(controller: ControllerParams, params: AnchorParams) -> ControllerParams:
    # Both are frozen (hashable): the validated parameters of the anchor line are built once, not per frame.
    return replace(controller, r=params.corridor_m, gamma_inf=params.gamma_inf_rad)


def anchor_step(  # noqa: PLR0917 - a pure step function: state, position, heading, wind, parameters
    state: AnchorState | None,
    east_m: float,
    north_m: float,
    theta_rad: float,
    psi_rad: float,
    params: AnchorParams,
    controller: ControllerParams,
) -> tuple[Decision, AnchorState]:
    """One control step of the virtual anchor at (east_m, north_m) metres from the anchor point.

    The boat follows the line through the anchor point with direction ``state.line_rad``; once it is more than
    ``half_length_m`` past the anchor point along that line it turns around, and the new direction is taken
    square to the *current* wind (so the pattern follows a wind shift at each turn). ``state`` None starts a new
    anchor: the first direction is the beam reach nearer to the boat's heading, so no tack or gybe is needed.

    Returns:
        The controller's decision (Steps 1-11 on the line, with ``r = params.corridor_m`` and ``gamma_inf =
        params.gamma_inf_rad``; ``sail_max_rad`` is the Step 12 cardioid of the actual heading) and the new
        state.

    Raises:
        InvalidArgumentError: naming the argument, for a non-finite value.
    """
    x = finite_float("east_m", east_m)
    y = finite_float("north_m", north_m)
    theta = finite_float("theta_rad", theta_rad)
    psi = finite_float("psi_rad", psi_rad)
    if state is None:
        # The two beam reaches are psi +- pi/2; pick the one within 90 degrees of the heading.
        across = psi + 0.5 * math.pi
        line = across if math.cos(theta - across) >= 0.0 else across + math.pi
        state = AnchorState(line_rad=wrap_pi_unchecked(line), q=1)
    ux, uy = math.cos(state.line_rad), math.sin(state.line_rad)
    if ux * x + uy * y > params.half_length_m:
        # Past the end: turn around, square to the present wind, keeping the sense opposite to the old one.
        across = psi + 0.5 * math.pi
        line = across if math.cos(across - state.line_rad) <= 0.0 else across + math.pi
        state = replace(state, line_rad=wrap_pi_unchecked(line))
        ux, uy = math.cos(state.line_rad), math.sin(state.line_rad)
    # Step 1 on the line through the origin with direction u: e = det(u, m).
    e = ux * y - uy * x
    decision = decide(e, state.line_rad, theta, psi, state.q, _line_params(controller, params))
    # Step 12's cardioid of the heading the boat has, not of the course it wants (module docstring).
    sail = 0.25 * math.pi * (math.cos(psi - theta) + 1.0)
    return replace(decision, sail_max_rad=sail), replace(state, q=decision.q)
