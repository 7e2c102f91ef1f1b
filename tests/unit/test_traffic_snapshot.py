"""The traffic cycle's contact snapshot, built without validating each contact again (common.traffic.snapshot):
on random boxes and tables it is the snapshot the validated construction builds (the per-contact reference
below), equal and encoded byte for byte the same, and a valid model (its dump validates back to it)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st
from pydantic import ValidationError

from common.ais import ContactTable, LocalFrame
from common.ais.boxes import ContactBoxes, fix_table, frame_boxes
from common.frames import wrap_lon_deg
from common.messages import (
    MAX_CONTACTS,
    MMSI_MAX,
    Contact,
    ContactBox,
    ContactSnapshot,
    decode,
    encode,
    wire_ais_name,
)
from common.traffic.snapshot import snapshot, wire_boxes
from tests.unit.test_ais_fix_columns import _encode


def reference_snapshot(
    t: float, frame: LocalFrame, ais: ContactBoxes, table: ContactTable
) -> tuple[ContactSnapshot, int]:
    """Contact by contact, every model validated."""
    n = len(ais)
    order = np.argsort(np.hypot(ais.position_m[:, 0], ais.position_m[:, 1])) if n else np.zeros(0, dtype=int)
    ids = np.asarray(ais.mmsi, dtype=np.int64)[order] if n else np.zeros(0, dtype=np.int64)
    order = order[(ids >= 1) & (ids <= MMSI_MAX)]
    chosen = order[:MAX_CONTACTS]
    lat0, lon0 = math.degrees(frame.origin[1]), math.degrees(frame.origin[0])
    lon0 = wrap_lon_deg(lon0)
    contacts = []
    for j in chosen:
        sog = float(ais.sog_mps[j])
        cog = float(ais.cog_deg[j])
        a = np.clip(ais.a[j], -1000.0, 1000.0)
        b = np.clip(ais.b[j], -2.0e7, 2.0e7)
        contacts.append(
            Contact(
                mmsi=int(ais.mmsi[j]),
                lat_deg=float(ais.lat_deg[j]),
                lon_deg=float(ais.lon_deg[j]),
                sog_mps=None if math.isnan(sog) or sog > 60.0 else sog,
                cog_deg=None if math.isnan(cog) or not 0.0 <= cog < 360.0 else cog,
                age_s=float(min(max(ais.age_s[j], 0.0), 86_400.0)),
                name=wire_ais_name(table[m].name) if (m := int(ais.mmsi[j])) in table else None,
                box=ContactBox(
                    origin_lat_deg=lat0,
                    origin_lon_deg=lon0,
                    t0=t,
                    a_mps=((float(a[0, 0]), float(a[0, 1])), (float(a[1, 0]), float(a[1, 1]))),
                    b_m=((float(b[0, 0]), float(b[0, 1])), (float(b[1, 0]), float(b[1, 1]))),
                ),
            )
        )
    return ContactSnapshot(t=t, contacts=tuple(contacts)), max(0, n - MAX_CONTACTS)


def _boxes(rng: np.random.Generator, n: int, t: float) -> ContactBoxes:
    """Random boxes of n contacts with every edge the snapshot handles: MMSIs the wire cannot carry, unknown
    and out-of-range SOG and COG, negative and huge ages, boxes beyond the schema's limits, signed zeros."""
    mmsi = rng.choice([0, 1, 2, 227_000_000, MMSI_MAX, MMSI_MAX + 1, 1_073_741_823], n) + rng.integers(0, 3, n)
    lo_a, lo_b = rng.uniform(-2000.0, 50.0, (n, 2)), rng.uniform(-3e7, 1e4, (n, 2))
    a = np.stack([lo_a, lo_a + rng.choice([0.0, 1.0, 3000.0], (n, 2))], axis=-1)
    b = np.stack([lo_b, lo_b + rng.choice([0.0, 5.0, 4e7], (n, 2))], axis=-1)
    a[rng.random((n, 2)) < 0.05] = -0.0  # both bounds of a coordinate
    sog = rng.choice([np.nan, 0.0, -0.0, 3.2, 59.99, 60.0, 61.0, 525.0], n)
    cog = rng.choice([np.nan, 0.0, 359.9, 360.0, 511.0 / 1.4], n)
    age = rng.choice([-3.0, -0.0, 0.0, 12.5, 86_400.0, 1e6], n)
    return ContactBoxes(
        t_s=t,
        mmsi=mmsi.astype(np.int64),
        a=a,
        b=b,
        position_m=rng.uniform(-1e5, 1e5, (n, 2)),
        lat_deg=rng.uniform(-90.0, 90.0, n),
        lon_deg=rng.uniform(-180.0, 180.0, n),
        sog_mps=sog,
        cog_deg=cog,
        heading_deg=np.full(n, np.nan),
        age_s=age,
        stale=np.zeros(n, dtype=bool),
        extent_m=np.full(n, 10.0),
        radius_m=np.zeros(n),
    )


def _table(rng: np.random.Generator, mmsi: np.ndarray) -> ContactTable:
    """Names for some of the MMSIs: plain, padded, too long, none."""
    table = ContactTable()
    for m in sorted(set(mmsi.tolist())):
        if 1 <= m <= MMSI_MAX and rng.random() < 0.6:
            name = str(rng.choice(["SEA STAR", "X@@@@", "  ", "A" * 20]))
            for line in _encode({"msg_type": 5, "mmsi": m, "shipname": name}):
                table.ingest_line(line, 1.0)
    return table


def assert_same_snapshot(got: tuple[ContactSnapshot, int], want: tuple[ContactSnapshot, int]) -> None:
    assert got[1] == want[1]
    assert got[0] == want[0]
    assert encode(got[0]) == encode(want[0])
    # A valid model: its dump validates back to it, and its encoding decodes to it.
    assert ContactSnapshot.model_validate(got[0].model_dump()) == got[0]
    assert decode(ContactSnapshot, encode(got[0])) == got[0]


@given(seed=st.integers(0, 2**32 - 1), n=st.sampled_from([0, 1, 2, 7, 60]), lat=st.floats(-89.0, 89.0))
def test_the_snapshot_is_the_validated_one(seed: int, n: int, lat: float) -> None:
    rng = np.random.default_rng(seed)
    t = float(rng.uniform(0.0, 1e9))
    frame = LocalFrame.from_deg(lat, float(rng.uniform(-180.0, 180.0)))
    ais = _boxes(rng, n, t)
    table = _table(rng, ais.mmsi)
    assert_same_snapshot(snapshot(t, frame, ais, table), reference_snapshot(t, frame, ais, table))


def test_more_contacts_than_the_wire_carries() -> None:
    rng = np.random.default_rng(3)
    ais = _boxes(rng, 2 * MAX_CONTACTS + 50, 500.0)
    table = _table(rng, ais.mmsi[:300])
    frame = LocalFrame.from_deg(48.2, -5.0)
    got = snapshot(500.0, frame, ais, table)
    assert got[1] == MAX_CONTACTS + 50
    assert len(got[0].contacts) == MAX_CONTACTS
    assert_same_snapshot(got, reference_snapshot(500.0, frame, ais, table))


@pytest.mark.parametrize(("field", "n"), [("lat_deg", 40), ("age_s", 40), ("a", 40), ("t", 40), ("t", 0)])
def test_a_value_the_schema_refuses_raises_as_the_validated_build(field: str, n: int) -> None:
    """The boxes never hold such values; if they did, the snapshot would fail as validation does (not carry
    them unchecked)."""
    rng = np.random.default_rng(4)
    ais = _boxes(rng, n, 500.0)
    ais.mmsi[:] = np.arange(1, n + 1)
    t = 500.0
    if field == "t":
        t = -1.0
    elif field == "a":
        ais.a[5, 1] = [3.0, 2.0]  # lower above upper
    else:
        getattr(ais, field)[7] = np.nan
    frame = LocalFrame.from_deg(48.2, -5.0)
    with pytest.raises(ValidationError):
        reference_snapshot(t, frame, ais, ContactTable())
    with pytest.raises(ValidationError):
        snapshot(t, frame, ais, ContactTable())


@pytest.mark.parametrize(("seed", "n"), [(0, 0), (1, 40), (2, MAX_CONTACTS + 120)])
def test_the_cycle_boxes_only_the_contacts_it_shows(seed: int, n: int) -> None:
    """The cycle boxes only the contacts its snapshot shows (FrameFixes.boxes): the snapshot, the contacts
    counted and those left out are those of every contact boxed in the cycle's frame (frame_boxes), named as
    the table names them. Contacts beyond the range, named ones and fleet boats' own AIS among them."""
    from tests.unit.test_traffic_engine import BOAT_MMSI, ais, engine, status

    rng = np.random.default_rng(seed)
    t = 100.0
    eng = engine(t)
    assert eng.on_status(status(t, 500.0, 0.0, boat_id="b2")) == ""
    lines = []
    for j in range(n):
        far = rng.random() < 0.1  # some beyond max_range_m (500 km by default)
        x, y = rng.uniform(-900_000.0, 900_000.0, 2) if far else rng.uniform(-20_000.0, 20_000.0, 2)
        mmsi = BOAT_MMSI if j == 3 else 300_000_000 + j
        lines.append(ais(mmsi, float(x), float(y), float(rng.uniform(0, 360)), float(rng.uniform(0, 9)), t - 1.0))
    eng.ingest_nmea("".join(lines), t)
    got = eng.cycle(t)
    fixes = fix_table(eng.table, t_s=t, params=eng.params.box_params)
    frame = eng.frame_for(sorted(eng.boats.values(), key=lambda b: b.boat_id))
    every = frame_boxes(fixes, frame=frame, horizon_s=eng.params.horizon_s)
    want, left_out = snapshot(t, frame, every, eng.table)
    assert got.snapshot == want
    assert encode(got.snapshot) == encode(want)
    assert got.stats.snapshot_truncated == left_out == max(0, len(every) - MAX_CONTACTS)
    assert got.stats.contacts == sum(int(m) != BOAT_MMSI for m in every.mmsi)
    if n:
        assert 0 < len(every) < len(eng.table)  # some beyond the range
        assert any(c.name for c in got.snapshot.contacts)


def test_wire_boxes_are_the_boxes_bounds_as_python_floats() -> None:
    boxes = np.array([[[-0.0, 1.5], [2.0, 3.0]], [[-1e-300, 0.0], [-7.25, np.nextafter(-7.25, 0.0)]]])
    got = list(wire_boxes(boxes))
    want = [tuple(tuple(float(v) for v in row) for row in box) for box in boxes.tolist()]
    assert got == want
    assert all(type(v) is float for box in got for row in box for v in row)
    assert math.copysign(1.0, got[0][0][0]) == -1.0  # the sign of a zero kept
    assert list(wire_boxes(np.zeros((0, 2, 2)))) == []
