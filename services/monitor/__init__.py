"""``sailfleet monitor``: the shore monitor: live web page, JSON API and voyage recorder (docs/monitor.md).

Layout: :mod:`common.fleet_view` (the fleet state aggregated from messages, pure), :mod:`services.monitor.state`
(that state under a lock, shared by the bus and HTTP threads),
:mod:`services.recording.recorder` (SQLite voyage recorder, shared), :mod:`services.monitor.web` (HTTP server, SSE,
the page in ``static/``), :mod:`services.recording.export` (GPX and GeoJSON tracks),
:mod:`services.monitor.service` (bus wiring and the command line).
"""

from __future__ import annotations

from services.monitor.service import main

__all__ = ["main"]
