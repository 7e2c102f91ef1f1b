"""The vectorised batch decoder against the per-line one: same fields, same counts, same table."""

from __future__ import annotations

import dataclasses
import pathlib

import numpy as np
import pyais
import pytest
from hypothesis import given
from hypothesis import strategies as st

from common.ais import ContactTable
from common.ais.batch import LINE_BYTES, fast_positions
from common.ais.decode import fine_position, position_report
from common.ais.nmea import AisStreamDecoder, parse_sentence
from common.errors import NmeaError

DATA = pathlib.Path(__file__).resolve().parents[1] / "data" / "ais"
FILES = ["gpsd_ais-18-27.log", "gpsd_ais-nmea-type6-fid55.log", "gpsd_sample.aivdm", "pyais_nmea_data_sample.txt"]


def _lines(name: str) -> list[bytes]:
    return [ln for ln in (DATA / name).read_bytes().splitlines() if ln.strip() and not ln.startswith(b"#")]


def _per_line(line: bytes) -> object:
    """What the per-line decoder makes of a line alone: the fine report of a fast-shaped message, else None."""
    decoder = AisStreamDecoder()
    msg = decoder.feed_line(line, 100.0)
    if msg is None or msg.msg_type not in {1, 2, 3, 18} or msg.own or msg.n_bits != 168:
        return None
    return position_report(msg)


def _fast(line: bytes) -> object:
    (f,) = fast_positions([line])
    return None if f is None else fine_position(f[0], False, 100.0, 0.0, *f[1:])


def _encoded(rng: np.random.Generator, n: int) -> list[bytes]:
    out = []
    for k in range(n):
        t = int(rng.choice([1, 2, 3, 18]))
        fields: dict[str, str | int | float | bytes | bool] = {
            "msg_type": t,
            "mmsi": int(rng.integers(1, 999_999_999)),
            "lat": float(rng.uniform(-90, 90)),
            "lon": float(rng.uniform(-180, 180)),
            "speed": float(rng.uniform(0, 102.3)),
            "course": float(rng.uniform(0, 360)),
            "heading": int(rng.integers(0, 512)),
            "second": int(rng.integers(0, 64)),
            "accuracy": int(rng.integers(0, 2)),
            "repeat": int(rng.integers(0, 4)),
        }
        if t != 18:
            fields["status"] = int(rng.integers(0, 16))
        out += [
            s.encode()
            for s in pyais.encode_dict(fields, talker_id="AI", sentence_type="VDM", radio_channel="AB"[k % 2])
        ]
    return out


@pytest.mark.parametrize("name", FILES)
def test_every_corpus_line_decodes_as_the_per_line_decoder_does(name: str) -> None:
    lines = _lines(name)
    fast = 0
    for line in lines:
        want, got = _per_line(line), _fast(line)
        if got is not None:
            fast += 1
            assert got == want, line
        elif want is not None:  # a 168-bit position report the batch leaves to the per-line path: it must
            # have another shape (length, channel other than A/B, lower-case hex is taken)
            assert len(line) != LINE_BYTES or not line.startswith(b"!AIVDM,1,1,,") or line[12:13] not in {b"A", b"B"}
    if name in {"gpsd_sample.aivdm", "pyais_nmea_data_sample.txt"}:
        assert fast > 0


def test_encoded_reports_of_every_fast_type_decode_identically() -> None:
    lines = _encoded(np.random.default_rng(3), 2000)
    got = [_fast(ln) for ln in lines]
    assert sum(g is not None for g in got) == len(lines)
    assert got == [_per_line(ln) for ln in lines]


@given(st.integers(0, LINE_BYTES - 1), st.integers(0, 255), st.integers(0, 1999))
def test_a_mutated_line_is_fast_only_if_the_per_line_parser_accepts_it(pos: int, byte: int, which: int) -> None:
    line = bytearray(_ENCODED[which])
    line[pos] = byte
    mutated = bytes(line)
    got = _fast(mutated)
    if got is None:
        return
    try:
        parse_sentence(mutated)
    except NmeaError as err:  # pragma: no cover - the failure this test looks for
        pytest.fail(f"batch accepted {mutated!r}, the parser says {err}")
    assert got == _per_line(mutated)


_ENCODED = _encoded(np.random.default_rng(5), 2000)


@pytest.mark.parametrize("name", FILES)
def test_batch_ingest_gives_the_same_table_and_counts_as_line_by_line(name: str) -> None:
    lines = _lines(name) + _encoded(np.random.default_rng(7), 300)
    one, batch = ContactTable(), ContactTable()
    n_one = sum(one.ingest_lines([ln], 100.0) for ln in lines)  # single lines: the per-line path
    n_batch = batch.ingest_lines(lines, 100.0)
    assert n_batch == n_one
    assert dataclasses.asdict(batch.decoder.stats) == dataclasses.asdict(one.decoder.stats)
    assert dataclasses.asdict(batch.stats) == dataclasses.asdict(one.stats)
    assert sorted(batch) == sorted(one)
    for mmsi in one:
        assert batch[mmsi] == one[mmsi], mmsi
