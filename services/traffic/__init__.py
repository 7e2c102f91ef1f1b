"""``sailfleet traffic``: the shore traffic service (AIS aggregation, collision verdicts every period).

- :mod:`common.traffic` (pure, not here): the engine, contacts + fleet statuses + time -> verdicts and a snapshot;
- :mod:`services.traffic.inputs`: AIS inputs (Zenoh ``ais/nmea/**``, UDP, an optional TCP feed);
- :mod:`services.traffic.service`: the wiring, the time base and the period timer, the command line.

See docs/traffic.md.
"""

from __future__ import annotations

from services.traffic.service import main

__all__ = ["main"]
