"""The cycle's contact snapshot (docs/traffic.md §3.11): which AIS contacts it shows, and the wire model of them.

Pure: boxes in, a :class:`common.messages.ContactSnapshot` out. The cycle (:meth:`TrafficEngine.cycle
<common.traffic.engine.TrafficEngine.cycle>`) picks the contacts with :func:`shown` from the range test of its
frame, boxes only those and builds the snapshot with :func:`snapshot_of`; :func:`snapshot` does both from boxes
of every contact (the same snapshot: tests/unit/test_traffic_snapshot.py).

The models are built from the boxes' arrays at once, without validating each contact again
(:func:`common.messages.trusted_contacts`, docs/traffic.md §3.11): every value is checked array-wide against
the schema's ranges here, and the first contact is validated (it checks what all share: the frame's origin and
the time). Should a check fail (it cannot, with boxes the engine built), every contact is validated, which
raises as the schema says.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Iterator, Sequence

import numpy as np
from numpy.typing import NDArray

from common.ais import ContactTable, LocalFrame
from common.ais.boxes import ContactBoxes
from common.frames import wrap_lon_deg
from common.messages import (
    MAX_CONTACTS,
    MMSI_MAX,
    Contact,
    ContactBox,
    ContactSnapshot,
    trusted_contacts,
    wire_ais_name,
)

__all__ = ["shown", "snapshot", "snapshot_of", "wire_boxes"]

Array = NDArray[np.float64]
Interval2 = tuple[tuple[float, float], tuple[float, float]]


def shown(position_m: Array, mmsi: NDArray[np.int64]) -> NDArray[np.intp]:
    """The contacts a snapshot shows (indices, in its order): at most MAX_CONTACTS, the nearest to the frame's
    origin first, only those whose MMSI the schema can carry (the others are still proven against)."""
    if not len(mmsi):
        return np.zeros(0, dtype=np.intp)
    order = np.argsort(np.hypot(position_m[:, 0], position_m[:, 1]))
    ids = np.asarray(mmsi, dtype=np.int64)[order]
    out: NDArray[np.intp] = order[(ids >= 1) & (ids <= MMSI_MAX)][:MAX_CONTACTS]
    return out


def snapshot(t: float, frame: LocalFrame, ais: ContactBoxes, table: ContactTable) -> tuple[ContactSnapshot, int]:
    """Every AIS contact of ``ais`` with its box and, when ``table`` heard its name, that name (at most
    MAX_CONTACTS: the nearest to the frame's origin first), and how many were left out."""
    chosen = shown(ais.position_m, ais.mmsi)
    heard = [table.get(m) for m in ais.mmsi[chosen].tolist()]
    names = [None if c is None else wire_ais_name(c.name) for c in heard]
    return snapshot_of(t, frame, ais, chosen, names), max(0, len(ais) - MAX_CONTACTS)


def wire_boxes(boxes: Array) -> Iterator[Interval2]:
    """(K, 2, 2) boxes as the wire's ``((lower_x, upper_x), (lower_y, upper_y))`` of Python floats, one at a time:
    one list per bound (a column of the (K, 4) rows), zipped."""
    lo_x, hi_x, lo_y, hi_y = np.asarray(boxes, dtype=np.float64).reshape(-1, 4).T.tolist()
    return zip(zip(lo_x, hi_x, strict=True), zip(lo_y, hi_y, strict=True), strict=True)


def snapshot_of(
    t: float, frame: LocalFrame, ais: ContactBoxes, chosen: NDArray[np.intp], names: Sequence[str | None]
) -> ContactSnapshot:
    """The snapshot of the contacts ``chosen`` (rows of ``ais``, in that order) named ``names`` (module
    docstring: how it is built without validating each contact)."""
    lat0, lon0 = math.degrees(frame.origin[1]), math.degrees(frame.origin[0])
    lon0 = wrap_lon_deg(lon0)
    sog, cog = ais.sog_mps[chosen], ais.cog_deg[chosen]
    no_sog = np.isnan(sog) | (sog > 60.0)
    no_cog = np.isnan(cog) | ~((cog >= 0.0) & (cog < 360.0))
    age = ais.age_s[chosen]
    age = np.where(age < 0.0, 0.0, age)  # min(max(age, 0), 86,400) as Python's min and max take it
    age = np.where(age > 86_400.0, 86_400.0, age)
    a = np.clip(ais.a[chosen], -1000.0, 1000.0)
    b = np.clip(ais.b[chosen], -2.0e7, 2.0e7)
    lat, lon = ais.lat_deg[chosen], ais.lon_deg[chosen]
    valid = bool(
        np.isfinite(lat).all()
        and np.isfinite(lon).all()
        and (np.abs(lat) <= 90.0).all()
        and (np.abs(lon) <= 180.0).all()
        and (sog[~no_sog] >= 0.0).all()
        and np.isfinite(age).all()
        and np.isfinite(a).all()
        and np.isfinite(b).all()
        and (a[..., 0] <= a[..., 1]).all()
        and (b[..., 0] <= b[..., 1]).all()
    )
    # None where the schema has no value, set in the columns as Python objects (no Python test per contact).
    sog_wire, cog_wire = sog.astype(object), cog.astype(object)
    sog_wire[no_sog] = None
    cog_wire[no_cog] = None
    rows = zip(
        ais.mmsi[chosen].tolist(),
        lat.tolist(),
        lon.tolist(),
        sog_wire.tolist(),
        cog_wire.tolist(),
        age.tolist(),
        wire_boxes(a),
        wire_boxes(b),
        names,
        strict=True,
    )
    contacts = [
        Contact(
            mmsi=m,
            lat_deg=la,
            lon_deg=lo,
            sog_mps=s,
            cog_deg=c,
            age_s=age_s,
            box=ContactBox(origin_lat_deg=lat0, origin_lon_deg=lon0, t0=t, a_mps=a_mps, b_m=b_m),
            name=name,
        )
        for m, la, lo, s, c, age_s, a_mps, b_m, name in (rows if not valid else itertools.islice(rows, 1))
    ]
    if valid:
        contacts += trusted_contacts(lat0, lon0, t, rows)
    # Validated: it checks t (with no contact too) and takes the contacts as they are (model instances).
    return ContactSnapshot(t=t, contacts=tuple(contacts))
