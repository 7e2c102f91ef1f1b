"""Valid inputs the mutators start from: wire messages built from :mod:`common.messages`, real AIS recordings
(``tests/data/ais``) plus simulator sentences with tag blocks, the scenario files of ``deploy/scenarios``."""

from __future__ import annotations

import json
import random
from functools import cache
from pathlib import Path
from typing import Any, Final

from common.ais.encode import NmeaEncoder, VesselFix, VesselIdentity
from common.messages import (
    ActuatorCommand,
    BoatStatus,
    Contact,
    ContactBox,
    ContactSnapshot,
    Mission,
    SafetyVerdict,
    SensorFrame,
    Waypoint,
    WireModel,
    encode,
)
from tests.fuzz.mutate import tag_block

__all__ = ["AIS_DATA", "ROOT", "SCENARIOS", "message_seeds", "nmea_seeds", "scenario_seeds"]

ROOT: Final = Path(__file__).resolve().parents[2]
AIS_DATA: Final = ROOT / "tests" / "data" / "ais"
SCENARIOS: Final = ROOT / "deploy" / "scenarios"
LAT0, LON0 = 48.25, -4.95
#: UNIX time of the tag blocks of the simulated seed sentences (c:), near the harness's time base.
TAG_TIME_S: Final = 1_700_000_000.0


def _dict(model: WireModel) -> dict[str, Any]:
    out: dict[str, Any] = json.loads(encode(model))
    return out


def sensor_frame(boat_id: str, t: float, **kw: Any) -> SensorFrame:
    fields: dict[str, Any] = {
        "boat_id": boat_id,
        "t": t,
        "lat_deg": LAT0,
        "lon_deg": LON0,
        "heading_deg": 90.0,
        "wind_from_deg": 0.0,
        "wind_speed_mps": 5.0,
        "sog_mps": 1.5,
        "cog_deg": 90.0,
    }
    return SensorFrame.model_validate({**fields, **kw})


def boat_status(boat_id: str, t: float, **kw: Any) -> BoatStatus:
    fields: dict[str, Any] = {
        "boat_id": boat_id,
        "mmsi": 227900099,
        "t": t,
        "lat_deg": LAT0,
        "lon_deg": LON0,
        "heading_deg": 90.0,
        "sog_mps": 1.5,
        "cog_deg": 90.0,
        "mode": "follow",
        "leg_index": 0,
        "cross_track_m": 0.0,
        "tack": 1,
        "anchor_until": None,
    }
    return BoatStatus.model_validate({**fields, **kw})


def mission(boat_id: str, mission_id: str = "fz1") -> Mission:
    wps = (Waypoint(lat_deg=LAT0, lon_deg=LON0), Waypoint(lat_deg=LAT0, lon_deg=LON0 + 0.02))
    return Mission(boat_id=boat_id, mission_id=mission_id, waypoints=wps)


@cache
def message_seeds(boat_id: str) -> dict[str, list[dict[str, Any]]]:
    """Valid messages of every type for ``boat_id``, as JSON objects, by model name."""
    t = TAG_TIME_S  # the fleet's time: a plain valid message is current, only mutated times are off
    box = ContactBox(
        origin_lat_deg=LAT0,
        origin_lon_deg=LON0,
        t0=t,
        a_mps=((-1.0, 1.0), (2.0, 3.0)),
        b_m=((-10.0, 10.0), (100.0, 120.0)),
    )
    contact = Contact(mmsi=228000001, lat_deg=LAT0, lon_deg=LON0, sog_mps=3.0, cog_deg=10.0, age_s=2.0, box=box)
    return {
        "SensorFrame": [_dict(sensor_frame(boat_id, t)), _dict(sensor_frame(boat_id, t + 0.5, wind_speed_mps=0.0))],
        "BoatStatus": [
            _dict(boat_status(boat_id, t)),
            _dict(boat_status(boat_id, t, mode="anchor", anchor_until=t + 600.0, mmsi=None)),
        ],
        "Mission": [_dict(mission(boat_id)), {**_dict(mission(boat_id, "fz.2:x")), "corridor_m": 20.0}],
        "SafetyVerdict": [
            _dict(
                SafetyVerdict(
                    boat_id=boat_id,
                    t=t,
                    horizon_s=600.0,
                    proven_safe=True,
                    action="normal",
                    anchor_until=None,
                    evade_course_deg=None,
                    threats=(),
                    valid_until=t + 120.0,
                )
            ),
            _dict(
                SafetyVerdict(
                    boat_id=boat_id,
                    t=t,
                    horizon_s=600.0,
                    proven_safe=False,
                    action="evade",
                    anchor_until=None,
                    evade_course_deg=45.0,
                    threats=(228000001,),
                    valid_until=t + 120.0,
                )
            ),
        ],
        "ActuatorCommand": [
            _dict(ActuatorCommand(boat_id=boat_id, t=t, rudder_rad=0.1, sail_max_rad=0.5, mode="follow")),
            _dict(ActuatorCommand(boat_id=boat_id, t=t, rudder_rad=-0.7, sail_max_rad=0.0, mode="anchor")),
        ],
        "ContactSnapshot": [_dict(ContactSnapshot(t=t, contacts=(contact,))), _dict(ContactSnapshot(t=t, contacts=()))],
    }


def _recorded_lines() -> list[bytes]:
    lines: list[bytes] = []
    for path in sorted(AIS_DATA.iterdir()):
        if path.suffix not in {".log", ".aivdm", ".txt"}:
            continue
        for line in path.read_bytes().splitlines():
            if line.strip() and not line.startswith(b"#"):
                lines.append(line.strip())
    return lines


def _simulated_lines() -> list[bytes]:
    rng = random.Random(13)
    enc = NmeaEncoder()
    out: list[bytes] = []
    for i in range(40):
        ident = VesselIdentity(mmsi=228000000 + i, name=f"FZ{i}", length_m=20.0, beam_m=6.0)
        fix = VesselFix(LAT0 + rng.uniform(-0.05, 0.05), LON0 + rng.uniform(-0.05, 0.05), 4.0, rng.uniform(0, 359))
        for line in [*enc.static(ident), *enc.position(ident, fix, 1000.0 + i)]:
            raw = line.encode("ascii")
            if i % 2:  # a tag block as shore receivers add them: source and UNIX time of reception
                raw = tag_block(b"s:rx%d,c:%d" % (i, TAG_TIME_S + i)) + raw
            out.append(raw)
    return out


@cache
def nmea_seeds() -> tuple[bytes, ...]:
    """Real recorded AIS lines (tests/data/ais, malformed ones included) and simulated ones with tag blocks."""
    return tuple(_recorded_lines() + _simulated_lines())


@cache
def scenario_seeds() -> tuple[tuple[str, str], ...]:
    """(file name, text) of every scenario in deploy/scenarios."""
    return tuple((p.name, p.read_text(encoding="utf-8")) for p in sorted(SCENARIOS.glob("*.toml")))
