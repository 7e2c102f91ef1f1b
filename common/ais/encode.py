"""AIS output of the simulator: NMEA 0183 ``!AIVDM`` sentences encoded with pyais.

What each simulated vessel transmits (ITU-R M.1371-5):

- class B (fleet boats, and traffic whose scenario says ``ais_class = "B"``): message 18 (standard class B
  position report) and message 24 part A (name; 160 bits) + part B (ship type, call sign, dimensions; 168);
- class A (background traffic): message 1 (position report, "under way using engine", manoeuvre indicator 0
  "not available") and message 5 (static and voyage data, 424 bits: always two sentences, tied by a sequential
  message id 0..9; ETA "not available": month 0, day 0, hour 24, minute 60).

Fields pyais's encoder would get wrong by default are set here: its manoeuvre indicator defaults to 3 (not
used by ITU-R M.1371-5), its ETA to 00:00, and it pads every payload to a multiple of 168 bits (a 24A is 160).

Units: the wire gives speeds in m/s and courses in degrees clockwise from true North; AIS carries speed over
ground in 1/10 knot and course in 1/10 degree, so this module converts (1 kn = 1852/3600 m/s) and *rounds* to
the transmitted resolution itself (pyais truncates: 14.76 kn would be sent as 14.7). Positions are rounded to
the 1/10000 minute of the message (1/600000 degree). The radio channel alternates A/B like a real transponder.

Pure (no I/O, no clock): time comes in as ``t_s``; :class:`AisSchedule` decides which vessel is due when.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Literal

import numpy as np
from numpy.typing import NDArray
from pyais import encode_dict

from common.errors import InvalidArgumentError
from common.validate import check_fields, finite_float

__all__ = [
    "KNOTS_PER_MPS",
    "SHIP_TYPE_CARGO",
    "SHIP_TYPE_SAILING",
    "AisSchedule",
    "NmeaEncoder",
    "VesselFix",
    "VesselIdentity",
    "ais_dimensions",
    "join_lines",
    "nmea_checksum",
]

KNOTS_PER_MPS = 3600.0 / 1852.0
SHIP_TYPE_SAILING = 36  # ITU-R M.1371 table 53: "sailing"
SHIP_TYPE_CARGO = 70
_SOG_MAX_KN = 102.2  # 102.3 means "not available", 102.2 means "102.2 kn or more"
_NO_HEADING = 511
_PART_A_BITS = 160  # message 24 part A: id, repeat, MMSI, part number, name (ITU-R M.1371-5 Table 76)
_Data = dict[str, str | int | float | bytes | bool]  # what pyais.encode_dict takes


@dataclass(frozen=True, kw_only=True)
class VesselIdentity:
    """What a vessel's static AIS messages say about it.

    ``length_m``/``beam_m`` are split evenly around the antenna (bow/stern, port/starboard), whole metres
    (:func:`ais_dimensions`).
    """

    mmsi: int
    name: str = ""
    ais_class: Literal["A", "B"] = "A"
    length_m: float = 20.0
    beam_m: float = 6.0
    ship_type: int = SHIP_TYPE_CARGO
    callsign: str = ""

    def __post_init__(self) -> None:
        # A vessel's MMSI has 9 digits; an int, not a float or bool that would pass the range test.
        check_fields(self, ints={"mmsi": (100_000_000, 999_999_999)})


@dataclass(frozen=True, slots=True)
class VesselFix:
    """A vessel's state as AIS reports it: WGS84 degrees, m/s, compass degrees; heading None = unknown."""

    lat_deg: float
    lon_deg: float
    sog_mps: float
    cog_deg: float
    heading_deg: float | None = None


def nmea_checksum(body: str) -> int:
    """XOR of the characters between ``!``/``$`` and ``*`` (NMEA 0183), as an int 0..255."""
    out = 0
    for ch in body:
        out ^= ord(ch)
    return out


def join_lines(lines: Sequence[str]) -> str:
    """Lines as one text payload: each sentence ends with CR LF, as NMEA 0183 (and OpenCPN over UDP) expect."""
    return "".join(f"{line}\r\n" for line in lines)


def _sog_tenths_kn(sog_mps: float) -> float:
    kn = finite_float("sog_mps", sog_mps) * KNOTS_PER_MPS
    if kn < 0:
        raise InvalidArgumentError("sog_mps", f"must be >= 0, got {sog_mps!r}")
    return min(round(kn * 10.0) / 10.0, _SOG_MAX_KN)


def _cog_tenths_deg(cog_deg: float) -> float:
    tenths = round(finite_float("cog_deg", cog_deg) * 10.0) % 3600  # 3600 means "not available": wrap to 0
    return tenths / 10.0


def _heading(heading_deg: float | None) -> int:
    if heading_deg is None:
        return _NO_HEADING
    return round(finite_float("heading_deg", heading_deg)) % 360


def _position(fix: VesselFix) -> tuple[float, float]:
    lat = finite_float("lat_deg", fix.lat_deg)
    lon = finite_float("lon_deg", fix.lon_deg)
    if not -90.0 <= lat <= 90.0:
        raise InvalidArgumentError("lat_deg", f"must lie in [-90, 90], got {lat!r}")
    if not -180.0 <= lon <= 180.0:
        raise InvalidArgumentError("lon_deg", f"must lie in [-180, 180], got {lon!r}")
    # 1/10000 minute: round here (pyais truncates toward zero).
    return round(lat * 600_000.0) / 600_000.0, round(lon * 600_000.0) / 600_000.0


def ais_dimensions(identity: VesselIdentity) -> dict[str, int]:
    """The to_bow/to_stern/to_port/to_starboard fields (whole metres) the static reports carry.

    Each pair sums to the length (beam) rounded *up*, at least 2 m, so that each field is at least 1: a 0
    would mean "not available" (ITU-R M.1371-5 Fig. 42) and a receiver would then assume a default hull, or
    none. Rounding up never makes the hull smaller than it is, which is what a safety distance needs. Fields
    saturate at 511 m (bow, stern) and 63 m (port, starboard), the fields' "that much or more".
    """
    length = max(2, math.ceil(finite_float("length_m", identity.length_m)))
    beam = max(2, math.ceil(finite_float("beam_m", identity.beam_m)))
    return {
        "to_bow": min(511, length - length // 2),
        "to_stern": min(511, length // 2),
        "to_port": min(63, beam // 2),
        "to_starboard": min(63, beam - beam // 2),
    }


_ARMOR = "0123456789:;<=>?@ABCDEFGHIJKLMNOPQRSTUVW`abcdefghijklmnopqrstuvw"


def _with_bits(line: str, n_bits: int) -> str:
    """A one-sentence ``line`` with its payload cut to ``n_bits`` (fill bits and checksum redone): pyais pads
    every payload to 168 bits, some messages are shorter by the standard."""
    head, payload, fill_hh = line.rsplit(",", 2)
    value = 0
    for ch in payload:
        value = (value << 6) | _ARMOR.index(ch)
    have = 6 * len(payload) - int(fill_hh[0])
    bits = value >> (6 * len(payload) - have)  # the message's bits, without fill
    bits >>= have - n_bits
    chars = -(-n_bits // 6)
    fill = 6 * chars - n_bits
    bits <<= fill
    armored = "".join(_ARMOR[(bits >> (6 * (chars - 1 - i))) & 0x3F] for i in range(chars))
    body = f"{head[1:]},{armored},{fill}"
    return f"{head[0]}{body}*{nmea_checksum(body):02X}"


class NmeaEncoder:
    """Encodes position and static reports as ``!AIVDM`` sentences (a received message, as an AIS receiver
    would output it). Stateful only for the radio channel alternation and the multi-sentence message id."""

    def __init__(self, *, talker_id: str = "AI") -> None:
        self._talker = talker_id
        self._channel_b = False
        self._seq_id = 0

    def _channel(self) -> str:
        self._channel_b = not self._channel_b
        return "B" if self._channel_b else "A"

    def _encode(self, data: _Data) -> list[str]:
        channel = self._channel()
        seq_id: int | None = None
        if data["msg_type"] == 5:
            # 424 bits never fit one sentence: the parts share a sequential message id (0..9).
            seq_id = self._seq_id
            self._seq_id = (self._seq_id + 1) % 10
        lines: list[str] = encode_dict(
            data, talker_id=self._talker, sentence_type="VDM", radio_channel=channel, seq_id=seq_id
        )
        return lines

    def position(self, identity: VesselIdentity, fix: VesselFix, t_s: float) -> list[str]:
        """Message 1 (class A) or 18 (class B) for ``fix`` at time ``t_s`` (seconds; its UTC second is sent).

        Raises:
            InvalidArgumentError: a non-finite or out-of-range field, named.
        """
        lat, lon = _position(fix)
        second = math.floor(finite_float("t_s", t_s)) % 60
        common: _Data = {
            "mmsi": identity.mmsi,
            "lat": lat,
            "lon": lon,
            "speed": _sog_tenths_kn(fix.sog_mps),
            "course": _cog_tenths_deg(fix.cog_deg),
            "heading": _heading(fix.heading_deg),
            "second": second,
            "accuracy": True,
        }
        if identity.ais_class == "B":
            return self._encode({"msg_type": 18, "cs": True, "band": True, "msg22": False, **common})
        return self._encode({"msg_type": 1, "status": 0, "turn": -128, "maneuver": 0, **common})

    def static(self, identity: VesselIdentity) -> list[str]:
        """Message 24 parts A and B (class B; two one-sentence messages) or message 5 (class A; two sentences)."""
        name = identity.name.upper()[:20]
        callsign = identity.callsign.upper()[:7]
        dims = ais_dimensions(identity)
        if identity.ais_class == "B":
            part_a = [
                _with_bits(line, _PART_A_BITS)
                for line in self._encode({"msg_type": 24, "partno": 0, "mmsi": identity.mmsi, "shipname": name})
            ]
            part_b = self._encode(
                {
                    "msg_type": 24,
                    "partno": 1,
                    "mmsi": identity.mmsi,
                    "ship_type": identity.ship_type,
                    "callsign": callsign,
                    **dims,
                }
            )
            return part_a + part_b
        return self._encode(
            {
                "msg_type": 5,
                "mmsi": identity.mmsi,
                "ais_version": 0,
                "callsign": callsign,
                "shipname": name,
                "ship_type": identity.ship_type,
                "epfd": 1,  # GPS
                "draught": 0.0,
                "destination": "",
                "dte": False,
                # ETA "not available" (ITU-R M.1371-5, message 5): month 0, day 0, hour 24, minute 60.
                "month": 0,
                "day": 0,
                "hour": 24,
                "minute": 60,
                **dims,
            }
        )


class AisSchedule:
    """When each of ``n`` vessels is due to transmit, in seconds of simulation time.

    Vessel ``i`` sends its position at ``t = phase_i + k * position_period_s`` and its static data at
    ``phase_i + k * static_period_s`` (k = 0, 1, ...), with phases spread evenly over the position period so
    that a fleet does not transmit in one burst (real transponders pick their own slots, too).
    """

    def __init__(self, n: int, *, position_period_s: float, static_period_s: float) -> None:
        if n < 0:
            raise InvalidArgumentError("n", f"must be >= 0, got {n!r}")
        pos = finite_float("position_period_s", position_period_s)
        stat = finite_float("static_period_s", static_period_s)
        if pos <= 0:
            raise InvalidArgumentError("position_period_s", f"must be > 0, got {pos!r}")
        if stat <= 0:
            raise InvalidArgumentError("static_period_s", f"must be > 0, got {stat!r}")
        self._pos_period = pos
        self._static_period = stat
        phase = pos * np.arange(n, dtype=np.float64) / max(n, 1)
        self._next_pos: NDArray[np.float64] = phase.copy()
        self._next_static: NDArray[np.float64] = phase.copy()

    def due(self, t_s: float) -> tuple[NDArray[np.intp], NDArray[np.intp]]:
        """Indices of the vessels whose position report, and whose static report, fall due at or before
        ``t_s``; each report is scheduled once (missed periods are skipped, not sent in a burst)."""
        t = finite_float("t_s", t_s)
        pos = np.flatnonzero(self._next_pos <= t)
        stat = np.flatnonzero(self._next_static <= t)
        if pos.size:
            # The next slot after t on the vessel's own grid.
            k = np.floor((t - self._next_pos[pos]) / self._pos_period) + 1.0
            self._next_pos[pos] += k * self._pos_period
        if stat.size:
            k = np.floor((t - self._next_static[stat]) / self._static_period) + 1.0
            self._next_static[stat] += k * self._static_period
        return pos, stat
