"""``sailfleet monitor``: the shore monitor: live web page, JSON API and voyage recorder (docs/monitor.md).

Layout: :mod:`services.monitor.state` (the fleet state aggregated from messages, no I/O),
:mod:`services.recording.recorder` (SQLite voyage recorder, shared), :mod:`services.monitor.web` (HTTP server, SSE,
the page in ``static/``), :mod:`services.recording.export` (GPX and GeoJSON tracks),
:mod:`services.monitor.service` (bus wiring and the command line).
"""

from __future__ import annotations

from services.monitor.service import main

__all__ = ["main"]
