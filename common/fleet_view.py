"""The live fleet state of the monitor, aggregated from validated messages. Pure: no bus, no HTTP, no SQLite, no
lock, no clock.

:class:`FleetView` keeps, per boat, the latest :class:`~common.messages.BoatStatus` and its track, the latest
command, mission and safety verdict; the latest :class:`~common.messages.ContactSnapshot`; the services
whose liveliness tokens are alive; each traffic service's newest :class:`~common.messages.TrafficHealth`; and
the newest :data:`ENCOUNTERS_KEPT` :class:`~common.messages.EncounterEvent` s (docs/encounters.md).
Every change bumps :attr:`FleetView.version`.

Not thread-safe: the monitor's :class:`services.monitor.state.FleetState` holds one under a lock, updated by
bus callbacks (several Zenoh threads) and read by HTTP threads, and wakes the SSE streams of
:mod:`services.monitor.web` on every change.

Tracks: one point ``(t, lat_deg, lon_deg)`` per status whose ``t`` is later than the previous point's. A
status whose ``t`` is more than :data:`RESTART_BACKWARDS_S` *earlier* than the last point is a new run of the
same boat id (a restarted simulation, a replay): the track restarts and ``track_epoch`` is incremented, so a
page knows to fetch the track again. Smaller steps back (reordered messages) are ignored for the track.
Each track keeps at most ``track_max_points`` points (the oldest are dropped).

Times: ``t`` fields are the senders' clocks (docs/contract.md §1); ``rx_s`` arguments are the monitor's wall clock
(UNIX seconds) when a message arrived, passed in by the caller.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass, field
from typing import Any, Final

from common.messages import (
    ActuatorCommand,
    BoatStatus,
    ContactSnapshot,
    EncounterEvent,
    Mission,
    SafetyVerdict,
    TrafficHealth,
)

__all__ = [
    "DEFAULT_TRACK_MAX_POINTS",
    "ENCOUNTERS_IN_SNAPSHOT",
    "ENCOUNTERS_KEPT",
    "RESTART_BACKWARDS_S",
    "BoatView",
    "FleetView",
    "ServiceView",
]

#: Points kept per boat track: 6 hours of 1 Hz statuses.
DEFAULT_TRACK_MAX_POINTS: Final = 21_600
#: A status this many seconds older than the track's last point starts a new track (new run).
RESTART_BACKWARDS_S: Final = 5.0
#: Encounter events kept (newest), and how many of them every state snapshot (each SSE push) carries.
ENCOUNTERS_KEPT: Final = 1000
ENCOUNTERS_IN_SNAPSHOT: Final = 20


@dataclass
class BoatView:
    """What the monitor knows of one boat."""

    boat_id: str
    track_max_points: int = DEFAULT_TRACK_MAX_POINTS
    status: BoatStatus | None = None
    status_rx_s: float | None = None
    command: ActuatorCommand | None = None
    mission: Mission | None = None
    verdict: SafetyVerdict | None = None
    verdict_rx_s: float | None = None
    track_epoch: int = 0
    statuses: int = 0
    track: deque[tuple[float, float, float]] = field(default_factory=deque)

    def __post_init__(self) -> None:
        self.track = deque(self.track, maxlen=self.track_max_points)

    def add_status(self, status: BoatStatus, rx_s: float) -> None:
        self.status, self.status_rx_s = status, rx_s
        self.statuses += 1
        if self.track:
            last_t = self.track[-1][0]
            if status.t < last_t - RESTART_BACKWARDS_S:
                self.track.clear()
                self.track_epoch += 1
            elif status.t <= last_t:
                return
        self.track.append((status.t, status.lat_deg, status.lon_deg))

    def to_json(self) -> dict[str, Any]:
        return {
            "boat_id": self.boat_id,
            "status": None if self.status is None else self.status.model_dump(mode="json"),
            "status_rx_s": self.status_rx_s,
            "command": None if self.command is None else self.command.model_dump(mode="json"),
            "mission": None if self.mission is None else self.mission.model_dump(mode="json"),
            "verdict": None if self.verdict is None else self.verdict.model_dump(mode="json"),
            "verdict_rx_s": self.verdict_rx_s,
            "track_epoch": self.track_epoch,
            "track_len": len(self.track),
            "statuses": self.statuses,
        }


@dataclass
class ServiceView:
    """One liveliness token seen: ``alive`` False once it disappeared (kept so the page shows it gone)."""

    key: str
    role: str
    service_id: str
    alive: bool
    since_rx_s: float

    def to_json(self) -> dict[str, Any]:
        return {
            "key": self.key,
            "role": self.role,
            "id": self.service_id,
            "alive": self.alive,
            "since_rx_s": self.since_rx_s,
        }


class FleetView:
    """The aggregated fleet state (see the module docstring)."""

    def __init__(self, *, track_max_points: int = DEFAULT_TRACK_MAX_POINTS) -> None:
        if track_max_points < 2:
            raise ValueError(f"track_max_points: must be >= 2, got {track_max_points!r}")
        self.track_max_points = track_max_points
        self._boats: dict[str, BoatView] = {}
        self._contacts: ContactSnapshot | None = None
        self._contacts_rx_s: float | None = None
        self._services: dict[str, ServiceView] = {}
        self._health: dict[str, tuple[TrafficHealth, float]] = {}  # service id -> (newest health, rx_s)
        self._encounters: deque[tuple[EncounterEvent, float]] = deque(maxlen=ENCOUNTERS_KEPT)
        self._version = 0
        self.received: dict[str, int] = {
            "status": 0,
            "command": 0,
            "mission": 0,
            "verdict": 0,
            "contacts": 0,
            "encounter": 0,
        }

    # -- updates ---------------------------------------------------------------------------------------
    def _boat(self, boat_id: str) -> BoatView:
        view = self._boats.get(boat_id)
        if view is None:
            view = self._boats[boat_id] = BoatView(boat_id, track_max_points=self.track_max_points)
        return view

    def _changed(self, kind: str | None) -> None:
        if kind is not None:
            self.received[kind] += 1
        self._version += 1

    def on_status(self, status: BoatStatus, rx_s: float) -> None:
        """A BoatStatus arrived at ``rx_s``: latest status and one track point."""
        self._boat(status.boat_id).add_status(status, rx_s)
        self._changed("status")

    def on_command(self, command: ActuatorCommand, rx_s: float) -> None:
        """An ActuatorCommand arrived."""
        view = self._boat(command.boat_id)
        view.command = command
        self._changed("command")

    def on_mission(self, mission: Mission, rx_s: float) -> None:
        """A Mission arrived (published, or answering our query); replaces the boat's current one."""
        view = self._boat(mission.boat_id)
        view.mission = mission
        self._changed("mission")

    def on_verdict(self, verdict: SafetyVerdict, rx_s: float) -> None:
        """A SafetyVerdict arrived; a verdict older (by ``t``) than the one held is ignored."""
        view = self._boat(verdict.boat_id)
        if view.verdict is not None and verdict.t < view.verdict.t - RESTART_BACKWARDS_S:
            view.verdict = None  # a new run: the old verdict is meaningless
        if view.verdict is None or verdict.t >= view.verdict.t:
            view.verdict, view.verdict_rx_s = verdict, rx_s
        self._changed("verdict")

    def on_contacts(self, snapshot: ContactSnapshot, rx_s: float) -> None:
        """A ContactSnapshot arrived; it replaces the previous one."""
        self._contacts, self._contacts_rx_s = snapshot, rx_s
        self._changed("contacts")

    def on_encounter(self, event: EncounterEvent, rx_s: float) -> None:
        """An EncounterEvent arrived (from the simulator or a traffic service)."""
        self._encounters.append((event, rx_s))
        self._changed("encounter")

    def encounters(self, limit: int = ENCOUNTERS_KEPT) -> list[dict[str, Any]]:
        """The newest ``limit`` encounter events, newest first, as JSON-ready data (plus ``rx_s``)."""
        newest = list(self._encounters)[-limit:] if limit > 0 else []
        return [{**e.model_dump(mode="json"), "rx_s": rx} for e, rx in reversed(newest)]

    def on_health(self, health: TrafficHealth, rx_s: float) -> None:
        """A traffic service's TrafficHealth arrived; it replaces that service's previous one."""
        self._health[health.service_id] = (health, rx_s)
        self._changed(None)

    def traffic_health(self) -> dict[str, dict[str, Any]]:
        """The newest TrafficHealth of every traffic service (plus ``rx_s``), by service id."""
        return {k: {**h.model_dump(mode="json"), "rx_s": rx} for k, (h, rx) in sorted(self._health.items())}

    def on_alive(self, key: str, role: str, service_id: str, alive: bool, rx_s: float) -> None:
        """A liveliness token appeared (``alive``) or disappeared on ``key``."""
        self._services[key] = ServiceView(key, role, service_id, alive, rx_s)
        self._changed(None)

    # -- reads -----------------------------------------------------------------------------------------
    @property
    def version(self) -> int:
        """Incremented by every update."""
        return self._version

    def boat_ids(self) -> list[str]:
        """Every boat seen, sorted."""
        return sorted(self._boats)

    def boats_without_mission(self) -> list[str]:
        """Boats seen (by any message) whose mission is not known yet, sorted."""
        return sorted(b for b, v in self._boats.items() if v.mission is None)

    def boat(self, boat_id: str) -> dict[str, Any] | None:
        """One boat as JSON-ready data, or None if never seen."""
        view = self._boats.get(boat_id)
        return None if view is None else view.to_json()

    def track(self, boat_id: str) -> dict[str, Any] | None:
        """``{"boat_id", "epoch", "points": [[t, lat_deg, lon_deg], ...]}`` oldest first, or None."""
        view = self._boats.get(boat_id)
        if view is None:
            return None
        return {"boat_id": boat_id, "epoch": view.track_epoch, "points": [list(p) for p in view.track]}

    def contacts(self) -> dict[str, Any] | None:
        """The latest ContactSnapshot as JSON-ready data (plus ``rx_s``), or None."""
        if self._contacts is None:
            return None
        return {**self._contacts.model_dump(mode="json"), "rx_s": self._contacts_rx_s}

    def services(self) -> list[dict[str, Any]]:
        """Every liveliness token seen (alive or gone), sorted by key."""
        return [self._services[k].to_json() for k in sorted(self._services)]

    def snapshot(self) -> dict[str, Any]:
        """The whole state as JSON-ready data (``/api/state`` and every SSE event; tracks not included)."""
        return {
            "version": self._version,
            "boats": {b: self._boats[b].to_json() for b in sorted(self._boats)},
            "contacts": self.contacts(),
            "services": self.services(),
            "traffic_health": self.traffic_health(),
            "encounters": self.encounters(ENCOUNTERS_IN_SNAPSHOT),
            "received": dict(self.received),
        }
