"""``sailfleet sim --nmea-out ID=HOST:PORT``: a boat's instruments played as NMEA 0183 over UDP.

For a boat named here the simulator does not publish SensorFrames on Zenoh: it sends, every tick, the sentences
its instruments would (``$GPRMC``, ``$HEHDT``, ``$WIMWV`` apparent wind; :func:`common.nmea0183.instrument_sentences`)
to a ``sailfleet bridge --nmea udp:HOST:PORT``, which turns them back into frames: the closed loop of a real boat.
The sentences' UTC time is the simulation time counted from 1970-01-01.
"""

from __future__ import annotations

import argparse

from common.messages import SensorFrame, decode
from common.nmea0183 import instrument_sentences

__all__ = ["frame_sentences", "nmea_out_arg"]


def nmea_out_arg(text: str) -> tuple[str, str, int]:
    """``ID=HOST:PORT`` -> (id, host, port) for argparse."""
    boat_id, _, target = text.partition("=")
    host, _, port = target.rpartition(":")
    if not boat_id or not host or not port.isdigit() or not 0 < int(port) < 65536:
        raise argparse.ArgumentTypeError(f"expected ID=HOST:PORT, got {text!r}")
    return boat_id, host.strip("[]"), int(port)


def frame_sentences(payload: bytes) -> list[str]:
    """The instrument sentences of one encoded SensorFrame."""
    f = decode(SensorFrame, payload)
    return instrument_sentences(
        t_s=f.t,
        lat_deg=f.lat_deg,
        lon_deg=f.lon_deg,
        heading_deg=f.heading_deg,
        cog_deg=f.cog_deg,
        sog_mps=f.sog_mps,
        wind_from_deg=f.wind_from_deg,
        wind_speed_mps=f.wind_speed_mps,
    )
