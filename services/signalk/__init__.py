"""``sailfleet signalk``: the fleet's boats and AIS contacts published to a Signal K server (docs/real-boat.md §3)."""

from services.signalk.service import main

__all__ = ["main"]
