"""``sailfleet bridge``: a boat's NMEA 0183 instruments and actuators on the fleet's bus (docs/real-boat.md)."""

from services.bridge.service import main

__all__ = ["main"]
