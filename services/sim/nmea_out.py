"""``sailfleet sim --nmea-out ID=HOST:PORT``: a boat's instruments played as NMEA 0183 over UDP.

For a boat named here the simulator does not publish SensorFrames on Zenoh: it sends, every tick, the sentences
its instruments would (``$GPRMC``, ``$HEHDT``, ``$WIMWV`` apparent wind; :func:`common.nmea0183.instrument_sentences`)
to a ``sailfleet bridge --nmea udp:HOST:PORT``, which turns them back into frames: the closed loop of a real boat.
The sentences' UTC time is the simulation time counted from 1970-01-01.
"""

from __future__ import annotations

import argparse

from common.errors import InvalidArgumentError
from common.keys import check_id
from common.messages import SensorFrame, decode
from common.nmea0183 import instrument_sentences
from services.args import parse_host_port

__all__ = ["frame_sentences", "nmea_out_arg"]


def nmea_out_arg(text: str) -> tuple[str, str, int]:
    """``ID=HOST:PORT`` -> (id, host, port) for argparse: a boat id (:func:`common.keys.check_id`) and an
    address of :func:`services.args.parse_host_port` (port in [1, 65535])."""
    boat_id, _, target = text.partition("=")
    try:
        check_id("ID", boat_id)
        host, port = parse_host_port("HOST:PORT", target)
    except InvalidArgumentError as exc:
        raise argparse.ArgumentTypeError(f"expected ID=HOST:PORT, got {text!r} ({exc})") from None
    return boat_id, host, port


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
