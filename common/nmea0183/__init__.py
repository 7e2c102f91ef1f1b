"""NMEA 0183 for a boat's own instruments and actuators (pure: no I/O, no clocks; time passed in).

- :mod:`~common.nmea0183.framing`: split and verify a sentence, encode one; the failure kinds.
- :mod:`~common.nmea0183.instruments`: RMC, GGA, VTG, HDT, HDG, HDM, MWV, MWD -> readings; the assembler that
  merges several talkers into one SensorFrame when every field is fresh.
- :mod:`~common.nmea0183.wind`: apparent <-> true wind with the boat's velocity over ground.
- :mod:`~common.nmea0183.outputs`: XTE, APB, RMB for a track-mode autopilot; the actuator board's PSFLC and its
  fail-safe; instrument sentences for the simulator.

AIS (``!AIVDM``) is :mod:`common.ais`; the wiring (serial, UDP, TCP, Zenoh) is :mod:`services.bridge`.
See docs/real-boat.md.
"""

from common.nmea0183.framing import Failure, InstrumentError, Sentence, encode_sentence, split_sentence
from common.nmea0183.instruments import FIELDS, FrameResult, InstrumentAssembler, readings
from common.nmea0183.outputs import (
    FAILSAFE_SENTENCE,
    actuator_sentence,
    autopilot_sentences,
    instrument_sentences,
    parse_actuator,
)
from common.nmea0183.wind import apparent_wind, true_wind

__all__ = [
    "FAILSAFE_SENTENCE",
    "FIELDS",
    "Failure",
    "FrameResult",
    "InstrumentAssembler",
    "InstrumentError",
    "Sentence",
    "actuator_sentence",
    "apparent_wind",
    "autopilot_sentences",
    "encode_sentence",
    "instrument_sentences",
    "parse_actuator",
    "readings",
    "split_sentence",
    "true_wind",
]
