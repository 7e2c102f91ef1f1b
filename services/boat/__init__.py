"""``sailfleet boat``: the controller service of one boat or many (see :mod:`services.boat.service`, docs/boat.md).

Layout: :mod:`common.boat.node` (the boat's logic, no bus), :mod:`common.boat.modes` (hold, anchor, evade
steering), :mod:`services.boat.state` (state files for restart), :mod:`services.boat.service` (bus wiring, CLI).
"""

from __future__ import annotations

from services.boat.service import main

__all__ = ["main"]
