"""common.ais.time_stamp: the UTC second peeked from a sentence agrees with pyais's decoding; its resolution."""

from __future__ import annotations

from pathlib import Path

import pytest
from hypothesis import example, given
from hypothesis import strategies as st

from common.ais.decode import POSITION_TYPES, position_report
from common.ais.nmea import AisNmeaError, AisStreamDecoder
from common.ais.time_stamp import fix_second, resolve_second


def test_the_utc_second_peek_agrees_with_pyais_on_the_recorded_corpus() -> None:
    data = Path(__file__).resolve().parents[1] / "data" / "ais"
    checked = 0
    for path in sorted(data.glob("*")):
        if path.suffix not in {".log", ".aivdm", ".txt"}:
            continue
        for line in path.read_bytes().splitlines():
            decoder = AisStreamDecoder()
            msg = decoder.feed_line(line, 0.0)
            peek = fix_second(line)
            if msg is None or msg.msg_type not in POSITION_TYPES or msg.msg_type == 27 or b",1,1," not in line:
                continue
            try:
                second = position_report(msg).second
            except AisNmeaError:
                continue
            assert peek == second, line
            checked += 1
    assert checked > 500


@pytest.mark.parametrize(("second", "t_s", "expected"), [(5, 125.0, 125.0), (5, 150.0, 125.0), (59, 121.0, 119.0)])
def test_a_second_resolves_to_the_nearest_instant(second: int, t_s: float, expected: float) -> None:
    assert resolve_second(second, t_s) == expected


@given(truth_s=st.integers(-(10**9), 10**9), offset_s=st.floats(-29.999, 29.999))
@example(truth_s=0, offset_s=-29.999).via("the window's edges")
@example(truth_s=59, offset_s=29.999).via("the window's edges")
def test_a_second_resolves_exactly_within_half_a_minute_of_the_truth(truth_s: int, offset_s: float) -> None:
    assert resolve_second(truth_s % 60, truth_s + offset_s) == truth_s


@given(st.binary(max_size=120) | st.builds(lambda tail: b"!AIVDM,1,1,,A," + tail, st.binary(max_size=60)))
def test_the_peek_never_raises_and_gives_a_second_or_none(line: bytes) -> None:
    second = fix_second(line)
    assert second is None or 0 <= second < 60
