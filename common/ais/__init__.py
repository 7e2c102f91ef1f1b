"""AIS for the collision check: NMEA decoding, the contact table, and uncertainty boxes (pure, time passed in).

- :mod:`common.ais.nmea`: framing, checksums, tag blocks, multi-part assembly, failures counted by kind;
- :mod:`common.ais.decode`: payloads to typed reports (pyais), "not available" values as None;
- :mod:`common.ais.contacts`: the contact table keyed by MMSI, fixes dated from the AIS time stamp;
- :mod:`common.ais.projection`: the local flat frame and the bounds on its errors;
- :mod:`common.ais.boxes`: the boxes ``[a_i]``, ``[b_i]`` of contacts and ``[a_0]``, ``[b_0]`` of our boat
  (the paper's Section 4), in the layout of docs/contract.md §2.

Typical use (the traffic service)::

    table = ContactTable()
    table.ingest(sample_payload, t_s=now_s, source="receiver-1")      # never raises on bad input
    frame = LocalFrame(origin=(lon_rad, lat_rad))
    boxes = table.boxes(t_s=now_s, frame=frame, horizon_s=600.0)
    a0, b0 = own_boxes(m_xy_m=frame.project_rad(boat_lonlat), speed_mps=v, phi_rad=phi, psi_rad=psi)
"""

from __future__ import annotations

from common.ais.boxes import BoxParams, ContactBoxes, contact_boxes, own_boxes, safety_distance_m, sector_box
from common.ais.contacts import Contact, ContactTable, Fix, TableParams
from common.ais.decode import PositionReport, StaticReport, decode_report
from common.ais.nmea import AisMessage, AisStreamDecoder, FailureKind, parse_sentence
from common.ais.projection import LocalFrame

__all__ = [
    "AisMessage",
    "AisStreamDecoder",
    "BoxParams",
    "Contact",
    "ContactBoxes",
    "ContactTable",
    "FailureKind",
    "Fix",
    "LocalFrame",
    "PositionReport",
    "StaticReport",
    "TableParams",
    "contact_boxes",
    "decode_report",
    "own_boxes",
    "parse_sentence",
    "safety_distance_m",
    "sector_box",
]
