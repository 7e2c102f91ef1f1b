"""The monitor's fleet state shared between threads: a :class:`common.fleet_view.FleetView` under one lock.

Bus callbacks (several Zenoh threads) update it, HTTP threads read it, and the SSE streams of
:mod:`services.monitor.web` wait in :meth:`FleetState.wait_change` until it changes. The aggregation itself
(tracks, restarts, which verdict wins, the JSON shapes) is pure and lives in :mod:`common.fleet_view`; this
module adds only the lock and the wake-ups.
"""

from __future__ import annotations

import threading
from typing import Any

from common.fleet_view import DEFAULT_TRACK_MAX_POINTS, ENCOUNTERS_KEPT, FleetView
from common.messages import (
    ActuatorCommand,
    BoatStatus,
    ContactSnapshot,
    EncounterEvent,
    Mission,
    SafetyVerdict,
    TrafficHealth,
)

__all__ = ["FleetState"]


class FleetState:
    """The aggregated fleet state (:class:`common.fleet_view.FleetView`); every method is thread-safe.

    Raises:
        ValueError: ``track_max_points`` < 2.
    """

    def __init__(self, *, track_max_points: int = DEFAULT_TRACK_MAX_POINTS) -> None:
        self._view = FleetView(track_max_points=track_max_points)
        self._cond = threading.Condition()

    # -- updates: each wakes the waiters of wait_change ------------------------------------------------
    def on_status(self, status: BoatStatus, rx_s: float) -> None:
        """A BoatStatus arrived at ``rx_s`` (the monitor's UNIX seconds): latest status and one track point."""
        with self._cond:
            self._view.on_status(status, rx_s)
            self._cond.notify_all()

    def on_command(self, command: ActuatorCommand, rx_s: float) -> None:
        """An ActuatorCommand arrived."""
        with self._cond:
            self._view.on_command(command, rx_s)
            self._cond.notify_all()

    def on_mission(self, mission: Mission, rx_s: float) -> None:
        """A Mission arrived (published, or answering our query); replaces the boat's current one."""
        with self._cond:
            self._view.on_mission(mission, rx_s)
            self._cond.notify_all()

    def on_verdict(self, verdict: SafetyVerdict, rx_s: float) -> None:
        """A SafetyVerdict arrived; a verdict older (by ``t``) than the one held is ignored."""
        with self._cond:
            self._view.on_verdict(verdict, rx_s)
            self._cond.notify_all()

    def on_contacts(self, snapshot: ContactSnapshot, rx_s: float) -> None:
        """A ContactSnapshot arrived; it replaces the previous one."""
        with self._cond:
            self._view.on_contacts(snapshot, rx_s)
            self._cond.notify_all()

    def on_encounter(self, event: EncounterEvent, rx_s: float) -> None:
        """An EncounterEvent arrived (from the simulator or a traffic service)."""
        with self._cond:
            self._view.on_encounter(event, rx_s)
            self._cond.notify_all()

    def on_health(self, health: TrafficHealth, rx_s: float) -> None:
        """A traffic service's TrafficHealth arrived; it replaces that service's previous one."""
        with self._cond:
            self._view.on_health(health, rx_s)
            self._cond.notify_all()

    def on_alive(self, key: str, role: str, service_id: str, alive: bool, rx_s: float) -> None:
        """A liveliness token appeared (``alive``) or disappeared on ``key``."""
        with self._cond:
            self._view.on_alive(key, role, service_id, alive, rx_s)
            self._cond.notify_all()

    # -- reads -----------------------------------------------------------------------------------------
    @property
    def version(self) -> int:
        """Incremented by every update."""
        with self._cond:
            return self._view.version

    @property
    def received(self) -> dict[str, int]:
        """Messages taken in so far, by kind (a copy)."""
        with self._cond:
            return dict(self._view.received)

    def wait_change(self, version: int, timeout_s: float) -> int:
        """Wait until :attr:`version` differs from ``version`` or ``timeout_s`` passes; return the version."""
        with self._cond:
            self._cond.wait_for(lambda: self._view.version != version, timeout=timeout_s)
            return self._view.version

    def encounters(self, limit: int = ENCOUNTERS_KEPT) -> list[dict[str, Any]]:
        """The newest ``limit`` encounter events, newest first, as JSON-ready data (plus ``rx_s``)."""
        with self._cond:
            return self._view.encounters(limit)

    def traffic_health(self) -> dict[str, dict[str, Any]]:
        """The newest TrafficHealth of every traffic service (plus ``rx_s``), by service id."""
        with self._cond:
            return self._view.traffic_health()

    def boat_ids(self) -> list[str]:
        """Every boat seen, sorted."""
        with self._cond:
            return self._view.boat_ids()

    def boats_without_mission(self) -> list[str]:
        """Boats seen (by any message) whose mission is not known yet, sorted."""
        with self._cond:
            return self._view.boats_without_mission()

    def boat(self, boat_id: str) -> dict[str, Any] | None:
        """One boat as JSON-ready data, or None if never seen."""
        with self._cond:
            return self._view.boat(boat_id)

    def track(self, boat_id: str) -> dict[str, Any] | None:
        """``{"boat_id", "epoch", "points": [[t, lat_deg, lon_deg], ...]}`` oldest first, or None."""
        with self._cond:
            return self._view.track(boat_id)

    def contacts(self) -> dict[str, Any] | None:
        """The latest ContactSnapshot as JSON-ready data (plus ``rx_s``), or None."""
        with self._cond:
            return self._view.contacts()

    def services(self) -> list[dict[str, Any]]:
        """Every liveliness token seen (alive or gone), sorted by key."""
        with self._cond:
            return self._view.services()

    def snapshot(self) -> dict[str, Any]:
        """The whole state as JSON-ready data (``/api/state`` and every SSE event; tracks not included)."""
        with self._cond:
            return self._view.snapshot()
