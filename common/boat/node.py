"""The logic of one boat: validated messages and the current time in, what to publish out. No bus, no clock.

:class:`BoatNode` is driven by four calls, each returning a :class:`Reaction` (a command, a status, whether to
save the state):

- :meth:`BoatNode.on_sensors` for every :class:`SensorFrame`: one :class:`ActuatorCommand` with the frame's
  ``t`` (always, whatever the mode), and a :class:`BoatStatus` when one is due;
- :meth:`BoatNode.on_mission` for a :class:`Mission` put on the mission key;
- :meth:`BoatNode.on_verdict` for a :class:`SafetyVerdict`;
- :meth:`BoatNode.tick` now and then (the service calls it several times a second): detects stale sensors,
  keeps the status cadence and the periodic save.

Two clocks, on purpose (docs/boat.md):

- ``now_s``, passed to every call, is the *boat process's* monotonic wall clock. It measures what happens to
  the boat's inputs: sensor staleness (no frame for ``sensor_timeout_s``), the status cadence, the save period.
  Frames carry simulation time, which in a sped-up simulation runs faster than the wall, and which cannot
  advance at all while frames are missing: only the receiver's own clock can notice that nothing arrives.
- ``t``, the frames' time base (UNIX or simulation seconds), times everything the fleet agrees on: commands
  and statuses carry the frame's ``t``, and verdicts (``anchor_until``, ``valid_until``) are compared with the
  ``t`` of the latest frame, as the traffic service computes them on that same time base.

Modes (the wire's ``mode``; docs/boat.md): ``follow`` the mission line (or the evade course, see below),
``anchor`` the virtual anchor, ``evade`` holding a verdict's proven evasive course (docs/contract.md §4), ``hold``
rudder hard over and sheet in (no mission, stale sensors, controller error), ``done`` after the last leg (the
same actuators as hold). Priority: hold > verdict (anchor, evade) > done/follow.

Every status carries the boat's own smoothed true wind (``wind_from_deg``, ``wind_speed_mps``: the vane's
:class:`common.filters.WindFilter`, what the controller steers by), so the shore's model of this boat needs no
sensor stream.
"""

from __future__ import annotations

import dataclasses
import logging
import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, Final, Literal, NamedTuple

from common.boat.modes import AnchorParams, AnchorState, anchor_step, course_hold, hold_actuators
from common.boat.state import AnchorRecord, BoatState
from common.controller import ControllerParams
from common.errors import ConfigError, InvalidArgumentError, SailfleetError
from common.filters import WindFilter
from common.follower import FollowerOptions, FollowerState, LineFollower, Steering
from common.frames import compass_deg_to_theta, latlon_deg_to_lonlat_rad, psi_to_wind_from_deg, wrap_pi_unchecked
from common.geodesy import GEODETIC, course_rad, distance_m
from common.keys import check_id
from common.messages import MAX_WIND_MPS, ActuatorCommand, BoatStatus, Mission, SafetyVerdict, SensorFrame, trusted

__all__ = [
    "Activity",
    "BoatNode",
    "MissionRejectedError",
    "NodeConfig",
    "Reaction",
    "StalePolicy",
]

log = logging.getLogger(__name__)

Mode = Literal["follow", "anchor", "evade", "hold", "done"]
#: What the boat is doing; the wire mode is the same word.
Activity = Literal["follow", "evade", "anchor", "hold", "done"]
StalePolicy = Literal["anchor", "continue"]

_WIRE_MODE: Final[dict[str, Mode]] = {
    "follow": "follow",
    "evade": "evade",
    "anchor": "anchor",
    "hold": "hold",
    "done": "done",
}
_MAX_LEG_INDEX: Final = 1000
_MAX_CROSS_TRACK_M: Final = 2.0e7
_MAX_WIND_MPS: Final = MAX_WIND_MPS
_HALF_PI: Final = 0.5 * math.pi
_RAD_PER_DEG: Final = math.pi / 180.0
#: Closer than this to the anchor point its course is undefined (common.geodesy.MIN_LINE_M is 1 mm).
_AT_ANCHOR_M: Final = 0.01


class MissionRejectedError(ConfigError):
    """A mission that passed the wire schema but cannot be sailed (another boat's, a leg too short or too long)."""


@dataclass(frozen=True, kw_only=True)
class NodeConfig:
    """How one boat behaves; every field has the service's default.

    Attributes:
        boat_id: the boat's id (a key chunk).
        mmsi: the boat's own AIS identity for its status, or None.
        controller: controller parameters; ``r`` is replaced by each mission's ``corridor_m``.
        follower_options: the line follower's options (None: its defaults).
        sensor_timeout_s: wall seconds without a frame after which the sensors are stale (hold).
        status_period_s: wall seconds between two statuses at most (one is also sent at once on a leg switch
            or a mode change).
        save_period_s: wall seconds between two periodic saves of the state (it is also saved at once on a
            leg switch, a tack, a new mission, a new verdict and a mode change).
        require_verdicts: when True, a boat without a valid verdict (none yet, or past its ``valid_until``)
            applies ``stale_verdict_policy``; when False it simply follows its line.
        stale_verdict_policy: ``"anchor"`` (fail-safe, the default) or ``"continue"`` (keep following the line).
        anchor: shape of the virtual anchor.
        min_leg_m / max_leg_m: legs shorter or longer than this (great circle, metres) make a mission rejected.
        wind_tau_s: time constant of the wind vane's smoothing, seconds of the frames' time base
            (:class:`common.filters.WindFilter`).
    """

    boat_id: str
    mmsi: int | None = None
    controller: ControllerParams = dataclasses.field(default_factory=ControllerParams)
    follower_options: FollowerOptions | None = None
    sensor_timeout_s: float = 2.0
    status_period_s: float = 1.0
    save_period_s: float = 5.0
    require_verdicts: bool = False
    stale_verdict_policy: StalePolicy = "anchor"
    anchor: AnchorParams = dataclasses.field(default_factory=AnchorParams)
    min_leg_m: float = 1.0
    max_leg_m: float = 5_000_000.0
    wind_tau_s: float = 5.0

    def __post_init__(self) -> None:
        # The node builds its commands without validating them (BoatNode._command): the id is checked here.
        try:
            check_id("boat_id", self.boat_id)
        except InvalidArgumentError as exc:
            raise ConfigError(str(exc)) from None


class Reaction(NamedTuple):
    """What a call asks the service to do: publish ``command`` and ``status`` (when set), save when ``persist``.

    A named tuple: one is built for every frame, and it costs a quarter of a frozen dataclass."""

    command: ActuatorCommand | None = None
    status: BoatStatus | None = None
    persist: bool = False


Report = Callable[[str, str], object]

#: A verdict taken more than this after its ``t`` (the newest frame's ``t``) is reported ``late verdict``: the
#: traffic service proves its verdicts for a boat acting within ``reaction_s`` (10 s) of their ``t``.
LATE_VERDICT_S: Final = 10.0


def _collect(kind: str, detail: str) -> None:
    log.warning("%s: %s", kind, detail)


class BoatNode:
    """One boat's controller (see the module docstring). Not thread-safe: the service serialises the calls.

    Args:
        config: the boat's configuration.
        mission: the initial mission, or None (the boat holds until one arrives). Ignored when ``state``
            carries a mission: the saved mission is the newer one (it may have come from the shore).
        state: a saved state to resume from (:meth:`snapshot` of an earlier run), or None.
        report: ``report(kind, detail)`` for every problem (bad mission, controller error...); the service
            passes its rate-limited counters (:class:`services.runtime.Counters`).

    Raises:
        MissionRejectedError: when the initial mission (not a saved one) cannot be sailed.
    """

    def __init__(
        self,
        config: NodeConfig,
        mission: Mission | None = None,
        *,
        state: BoatState | None = None,
        report: Report = _collect,
    ) -> None:
        self.config = config
        self.boat_id = config.boat_id
        self._report = report
        self._mission: Mission | None = None
        self._follower: LineFollower | None = None
        self._frame: SensorFrame | None = None
        self._frame_rx_s: float | None = None
        # The vane smoothed over a few seconds for every decision (common.filters: one noisy sample must not
        # flip the tack, and the traffic service's model of this boat assumes it does not).
        self._wind = WindFilter(tau_s=config.wind_tau_s)
        self._wind_psi: float | None = None  # the filter's latest output (paper frame), for the status
        self._wind_mps: float | None = None
        self._verdict: SafetyVerdict | None = None
        self._anchor_point: tuple[float, float] | None = None  # (lat_deg, lon_deg)
        self._anchor_state: AnchorState | None = None
        self._activity: Activity = "hold"
        self._stale = False
        self._e_m = 0.0
        self._last_status_s = -math.inf
        self._last_save_s = -math.inf
        self._last_hold_s = -math.inf
        self._dirty = False
        self._status: BoatStatus | None = None
        self._line_params = config.controller
        self.resumed = False
        if state is not None and self._restore(state):
            self.resumed = True
        elif mission is not None:
            self._install(mission, None)

    # -- read-only views ---------------------------------------------------------------------------------
    @property
    def mission(self) -> Mission | None:
        """The mission being followed (what the mission queryable answers)."""
        return self._mission

    @property
    def latest_status(self) -> BoatStatus | None:
        """The latest status built (what the status queryable answers); None before the first frame."""
        return self._status

    @property
    def activity(self) -> Activity:
        """What the boat did on the latest frame or tick (``evade`` is sent as ``follow`` on the wire)."""
        return self._activity

    @property
    def mode(self) -> Mode:
        """The wire mode of :attr:`activity`."""
        return _WIRE_MODE[self._activity]

    @property
    def leg_index(self) -> int:
        """Index of the leg being followed (0 = first waypoint to second)."""
        return 0 if self._follower is None else int(self._follower.leg_index)

    @property
    def cross_track_m(self) -> float:
        """Distance to the current leg's line on the latest frame, metres, > 0 left of the line."""
        return self._e_m

    @property
    def tack(self) -> int:
        """The follower's favoured tack q (+1/-1)."""
        return 1 if self._follower is None else int(self._follower.state.q)

    @property
    def anchor_until(self) -> float | None:
        """When the anchor ends (sensor time base), or None (not anchored, or anchored for a stale verdict)."""
        if self._activity != "anchor" or self._verdict is None or self._verdict.action != "anchor":
            return None
        return self._verdict_anchor_until(self._verdict)

    @property
    def anchor_point(self) -> tuple[float, float] | None:
        """The virtual anchor's point ``(lat_deg, lon_deg)`` from the first frame at anchor on, else None."""
        return self._anchor_point

    @property
    def follower(self) -> LineFollower | None:
        """The line follower of the current mission (None without a mission)."""
        return self._follower

    @property
    def controller_params(self) -> ControllerParams:
        """The controller's parameters: the configured ones, with the current mission's corridor as ``r``."""
        return self._line_params

    # -- inputs ------------------------------------------------------------------------------------------
    def on_sensors(self, frame: SensorFrame, now_s: float) -> Reaction:
        """Steer for one frame: always one command with ``t = frame.t``; a status when due.

        A frame for another boat is reported (``"wrong boat"``) and answered with nothing. A controller error
        (e.g. degenerate geometry at a pole) is reported (``"controller error"``) and answered with a hold
        command; the next frame tries again.
        """
        if frame.boat_id != self.boat_id:
            self._report("wrong boat", f"SensorFrame for {frame.boat_id!r} on the sensors of {self.boat_id!r}")
            return Reaction()
        if self._frame is not None and frame.t < self._frame.t:
            self._report("sensor time went back", f"t {frame.t!r} after {self._frame.t!r}")
        previous = self._activity
        self._frame = frame
        self._frame_rx_s = now_s
        self._stale = False
        follower = self._follower
        leg_before, q_before = (0, 1) if follower is None else (follower.state.leg_index, follower.state.q)
        steer: Steering | None = None
        try:
            # The frame passed the wire schema (finite, in range): the frames' conversions without their checks.
            m = (frame.lon_deg * _RAD_PER_DEG, frame.lat_deg * _RAD_PER_DEG)
            theta = wrap_pi_unchecked(_HALF_PI - frame.heading_deg * _RAD_PER_DEG)
            psi_raw = wrap_pi_unchecked(_HALF_PI - (frame.wind_from_deg + 180.0) * _RAD_PER_DEG)
            psi, self._wind_mps = self._wind.update(frame.t, psi_raw, frame.wind_speed_mps)
            self._wind_psi = psi
            activity = self._select(frame.t)
            if activity == "follow" or activity == "done":  # noqa: PLR1714 - cheaper than a set per frame
                assert follower is not None
                if not follower.done:
                    steer = follower.update(t_s=frame.t, m=m, theta_rad=theta, psi_rad=psi)
                    self._e_m = steer.e_m
                    self._dirty = True
                if steer is None or steer.done:
                    activity = "done"
                    rudder, sail = hold_actuators(self.config.controller.rudder_max)
                else:
                    activity = "follow"
                    rudder, sail = steer.rudder_rad, steer.sail_max_rad
            else:
                self._update_line_error(m)
                if activity == "evade":
                    assert self._verdict is not None
                    assert self._verdict.evade_course_deg is not None
                    course = compass_deg_to_theta(self._verdict.evade_course_deg)
                    d = course_hold(course, theta, psi, self._params())
                    rudder, sail = d.rudder_rad, d.sail_max_rad
                elif activity == "anchor":
                    rudder, sail = self._anchor(frame, m, theta, psi)
                else:
                    rudder, sail = hold_actuators(self.config.controller.rudder_max)
        except (SailfleetError, ValueError, ArithmeticError) as exc:
            self._report("controller error", f"{self.boat_id} at t={frame.t!r}: {exc}")
            activity = "hold"
            rudder, sail = hold_actuators(self.config.controller.rudder_max)
        if activity not in {"anchor", "hold"}:
            # Leaving the anchor (a new verdict, its time over) forgets the point; a hold (e.g. a controller
            # error on one frame) does not.
            self._anchor_point = None
            self._anchor_state = None
        self._activity = activity
        command = self._command(frame.t, rudder, sail)
        # Saved at once: a leg switch, a tack (the course changed side of the wind) or a new favoured tack q.
        switched = steer is not None and (steer.leg_switched or steer.tacked or steer.q != q_before)
        changed = activity != previous or (follower is not None and follower.state.leg_index != leg_before)
        status = self._status_if_due(now_s, force=changed or (steer is not None and steer.leg_switched))
        persist = self._persist_due(now_s, force=changed or switched)
        return Reaction(command, status, persist)

    def on_mission(self, mission: Mission, now_s: float) -> Reaction:
        """Replace the mission: a new ``mission_id`` starts at leg 0; the same ``mission_id`` is ignored.

        Raises:
            MissionRejectedError: for another boat's mission or a leg outside [min_leg_m, max_leg_m]; the
                current mission is kept.
        """
        if self._mission is not None and mission.mission_id == self._mission.mission_id:
            log.debug("%s: mission %s again, ignored", self.boat_id, mission.mission_id)
            return Reaction()
        self._install(mission, None)
        log.info(
            "%s: new mission %s (%d waypoints, corridor %.0f m), leg 0",
            self.boat_id,
            mission.mission_id,
            len(mission.waypoints),
            mission.corridor_m,
        )
        return Reaction(status=self._status_if_due(now_s, force=True), persist=True)

    def on_verdict(self, verdict: SafetyVerdict, now_s: float) -> Reaction:
        """Take a safety verdict: the newest (by ``t``) wins; an older one is reported and ignored."""
        if verdict.boat_id != self.boat_id:
            self._report("wrong boat", f"SafetyVerdict for {verdict.boat_id!r} on the safety key of {self.boat_id!r}")
            return Reaction()
        if self._verdict is not None and verdict.t < self._verdict.t:
            self._report("old verdict", f"{self.boat_id}: verdict of t={verdict.t!r} after t={self._verdict.t!r}")
            return Reaction()
        if self._frame is not None and verdict.t < self._frame.t - LATE_VERDICT_S:
            # Obeyed all the same: it is the newest verdict there is, and the one before it is older still.
            self._report(
                "late verdict",
                f"{self.boat_id}: verdict of t={verdict.t:.1f} taken at t={self._frame.t:.1f}, more than the "
                f"{LATE_VERDICT_S:g} s its proof allows for acting on it (docs/boat.md)",
            )
        self._verdict = verdict
        return Reaction(persist=True)

    def tick(self, now_s: float) -> Reaction:
        """Periodic work: stale sensors -> hold (a hold command, repeated every status period), status, save."""
        command = None
        force = False
        rx_s = self._frame_rx_s
        if self._frame is not None and rx_s is not None and now_s - rx_s > self.config.sensor_timeout_s:
            if not self._stale:
                self._stale = True
                # Through the rate-limited report: a process of 1000 boats losing its simulator logs a few lines.
                self._report(
                    "stale sensors",
                    f"{self.boat_id}: no frame for {now_s - rx_s:.1f} s: hold (sheet in, rudder hard over)",
                )
            force = self._activity != "hold"
            self._activity = "hold"
            # The anchor point survives the outage: an anchored boat that lost its sensors for a while returns
            # to it (the traffic service expects it there), it does not re-anchor wherever it drifted to.
            if force or now_s - self._last_hold_s >= self.config.status_period_s:
                rudder, sail = hold_actuators(self.config.controller.rudder_max)
                command = self._command(self._frame.t, rudder, sail)
                self._last_hold_s = now_s
        status = self._status_if_due(now_s, force=force)
        return Reaction(command=command, status=status, persist=self._persist_due(now_s, force=force))

    # -- persistence -------------------------------------------------------------------------------------
    def snapshot(self) -> BoatState:
        """The state to save (see :mod:`services.boat.state`)."""
        follower = None
        if self._follower is not None:
            follower = self._follower.state.as_dict()
        anchor = None
        if self._anchor_point is not None and self._anchor_state is not None:
            anchor = AnchorRecord(
                lat_deg=self._anchor_point[0],
                lon_deg=self._anchor_point[1],
                line_rad=self._anchor_state.line_rad,
                q=1 if self._anchor_state.q > 0 else -1,
            )
        return BoatState(
            boat_id=self.boat_id,
            saved_t=None if self._frame is None else self._frame.t,
            mission=self._mission,
            follower=follower,
            verdict=self._verdict,
            anchor=anchor,
            mode=self.mode,
        )

    def mark_saved(self, now_s: float) -> None:
        """The service saved :meth:`snapshot` at ``now_s``: restart the save period."""
        self._last_save_s = now_s
        self._dirty = False

    # -- internals ---------------------------------------------------------------------------------------
    def _params(self) -> ControllerParams:
        # Built (and validated) once per mission in _install, not per frame.
        return self._line_params

    def _check_mission(self, mission: Mission) -> list[tuple[float, float]]:
        if mission.boat_id != self.boat_id:
            raise MissionRejectedError(f"Mission.boat_id: {mission.boat_id!r} is not this boat ({self.boat_id!r})")
        points = [latlon_deg_to_lonlat_rad(w.lat_deg, w.lon_deg) for w in mission.waypoints]
        for i in range(1, len(points)):
            leg_m = distance_m(points[i - 1], points[i])
            if not self.config.min_leg_m <= leg_m <= self.config.max_leg_m:
                raise MissionRejectedError(
                    f"Mission.waypoints[{i}]: leg {i - 1} is {leg_m:.3g} m long, outside "
                    f"[{self.config.min_leg_m:g}, {self.config.max_leg_m:g}] m"
                )
        return points

    def _install(self, mission: Mission, follower_state: FollowerState | None) -> None:
        points = self._check_mission(mission)
        options = self.config.follower_options
        params = dataclasses.replace(self.config.controller, r=mission.corridor_m)
        try:
            if options is None:
                follower = LineFollower(points, geometry=GEODETIC, params=params, state=follower_state)
            else:
                follower = LineFollower(points, geometry=GEODETIC, params=params, options=options, state=follower_state)
        except (SailfleetError, ValueError) as exc:
            raise MissionRejectedError(f"Mission {mission.mission_id}: {exc}") from None
        self._mission = mission
        self._follower = follower
        self._line_params = params
        self._e_m = 0.0
        self._dirty = True

    def _restore(self, state: BoatState) -> bool:
        """Resume from a saved state; False (reported) when its mission cannot be used any more."""
        self._verdict = state.verdict
        if state.anchor is not None:
            self._anchor_point = (state.anchor.lat_deg, state.anchor.lon_deg)
            self._anchor_state = AnchorState(line_rad=state.anchor.line_rad, q=state.anchor.q)
        if state.mission is None:
            return False
        follower_state = None
        if state.follower is not None:
            try:
                saved_fields: dict[str, Any] = dict(state.follower)
                follower_state = FollowerState(**saved_fields)
            except (TypeError, ValueError) as exc:
                self._report("bad state file", f"{self.boat_id}: follower state not restorable ({exc}); leg 0")
        try:
            self._install(state.mission, follower_state)
        except MissionRejectedError as exc:
            self._report("bad state file", f"{self.boat_id}: saved mission not usable ({exc})")
            return False
        return True

    @staticmethod
    def _verdict_anchor_until(verdict: SafetyVerdict) -> float:
        # An anchor verdict without anchor_until anchors for as long as the verdict is valid.
        return verdict.anchor_until if verdict.anchor_until is not None else verdict.valid_until

    def _select(self, t: float) -> Activity:
        """The activity for a frame at sensor time t (stale sensors are handled by :meth:`tick`)."""
        if self._follower is None:
            return "hold"
        v = self._verdict
        if v is not None and v.action == "anchor" and t < self._verdict_anchor_until(v):
            return "anchor"
        fresh = v is not None and t <= v.valid_until
        if fresh:
            assert v is not None
            if v.action == "evade":
                return "evade"
        elif self.config.require_verdicts and self.config.stale_verdict_policy == "anchor":
            return "anchor"
        return "done" if self._follower.done else "follow"

    def _update_line_error(self, m: tuple[float, float]) -> None:
        # Outside line following, the status still reports the distance to the current leg.
        if self._follower is None or self._follower.done:
            return
        points = self._follower.waypoints
        i = self.leg_index
        if i + 1 < len(points):
            self._e_m = GEODETIC.line_error(m, points[i], points[i + 1])[0]

    def _anchor(self, frame: SensorFrame, m: tuple[float, float], theta: float, psi: float) -> tuple[float, float]:
        if self._anchor_point is None:
            self._anchor_point = (frame.lat_deg, frame.lon_deg)
            self._anchor_state = None
            log.info("%s: anchoring at %.6f, %.6f (t=%.1f)", self.boat_id, frame.lat_deg, frame.lon_deg, frame.t)
            self._dirty = True
        origin = latlon_deg_to_lonlat_rad(*self._anchor_point)
        # Azimuthal equidistant coordinates around the anchor point (as common.geodesy.enu_from_lonlat, on the
        # scalar path): distance d and course beta from the origin give d (cos beta, sin beta).
        d = distance_m(origin, m)
        beta = course_rad(origin, m) if d > _AT_ANCHOR_M else 0.0
        decision, self._anchor_state = anchor_step(
            self._anchor_state, d * math.cos(beta), d * math.sin(beta), theta, psi, self.config.anchor, self._params()
        )
        return decision.rudder_rad, decision.sail_max_rad

    def _command(self, t: float, rudder: float, sail: float) -> ActuatorCommand:
        # Valid by construction, so not validated again (a command per frame): the boat id passed the schema
        # in the config, t is a validated frame's, the angles are clamped here (a NaN clamps to a bound: max()
        # keeps its first argument), the mode is one of the schema's.
        return trusted(
            ActuatorCommand,
            {
                "v": 1,
                "boat_id": self.boat_id,
                "t": t,
                "rudder_rad": float(min(_HALF_PI, max(-_HALF_PI, rudder))),
                "sail_max_rad": float(min(_HALF_PI, max(0.0, sail))),
                "mode": _WIRE_MODE[self._activity],
            },
        )

    def current_status(self) -> BoatStatus | None:
        """A status of the latest frame and the present mode (the status queryable's answer); None before a frame."""
        if self._frame is None:
            return None
        f = self._frame
        return BoatStatus(
            boat_id=self.boat_id,
            mmsi=self.config.mmsi,
            t=f.t,
            lat_deg=f.lat_deg,
            lon_deg=f.lon_deg,
            heading_deg=f.heading_deg,
            sog_mps=f.sog_mps,
            cog_deg=f.cog_deg,
            mode=self.mode,
            leg_index=min(_MAX_LEG_INDEX, self.leg_index),
            cross_track_m=min(_MAX_CROSS_TRACK_M, max(-_MAX_CROSS_TRACK_M, self._e_m)),
            tack=1 if self.tack > 0 else -1,
            anchor_until=self.anchor_until,
            **self._status_wind(),
        )

    def _status_wind(self) -> dict[str, float]:
        """The smoothed wind in wire conventions (both fields or none: before the first frame's wind)."""
        if self._wind_psi is None or self._wind_mps is None:
            return {}
        wind_from = float(psi_to_wind_from_deg(self._wind_psi))
        return {
            "wind_from_deg": 0.0 if not 0.0 <= wind_from < 360.0 else wind_from,
            "wind_speed_mps": min(_MAX_WIND_MPS, max(0.0, self._wind_mps)),
        }

    def _status_if_due(self, now_s: float, *, force: bool) -> BoatStatus | None:
        if self._frame is None:
            return None
        if not force and now_s - self._last_status_s < self.config.status_period_s:
            return None
        status = self.current_status()
        self._status = status
        self._last_status_s = now_s
        return status

    def _persist_due(self, now_s: float, *, force: bool) -> bool:
        if force:
            return True
        return self._dirty and now_s - self._last_save_s >= self.config.save_period_s
