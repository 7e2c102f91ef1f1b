"""services.plot: the three PNGs of a recording, and a clear error without matplotlib or data."""

from __future__ import annotations

import sys
from pathlib import Path

import pytest

from common.errors import ServiceError
from common.messages import encode
from services.plot.render import PLOTS, render
from services.recording.recorder import Recorder, RecorderError
from tests.unit.test_monitor_state import mission, status, verdict

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


def _recording(db: Path) -> None:
    with Recorder(db) as rec:
        m = mission("b1")
        rec.record_mission(0.0, "boat/b1/mission", m, encode(m))
        for i in range(20):
            s = status("b1", t=float(i), lat=48.25 + i * 4e-5, lon=-4.95 + i * 4e-5, cross_track_m=float(i % 5 - 2))
            rec.record_status(1.0 + i, "boat/b1/status", s, encode(s))
            s2 = status("b2", t=float(i), lat=48.251, lon=-4.95 + i * 5e-5)
            rec.record_status(1.0 + i, "boat/b2/status", s2, encode(s2))
        for t, safe in ((0.0, True), (8.0, False), (15.0, True)):
            v = verdict("b1", t=t, safe=safe, threats=() if safe else (228100101,))
            rec.record_verdict(1.0 + t, "boat/b1/safety", v, encode(v))


@pytest.mark.slow  # matplotlib's import and three figures: seconds on a loaded machine
def test_render_writes_three_pngs(tmp_path: Path) -> None:
    db = tmp_path / "v.sqlite"
    _recording(db)
    paths = render(db, tmp_path / "plots")
    assert [p.name for p in paths] == list(PLOTS)
    for name in PLOTS:
        data = (tmp_path / "plots" / name).read_bytes()
        assert data.startswith(PNG_MAGIC), name
        assert len(data) > 5000, name  # axes, lines and labels drawn, not an empty canvas


def test_errors(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    db = tmp_path / "v.sqlite"
    Recorder(db).close()
    with pytest.raises(RecorderError, match="no BoatStatus"):
        render(db, tmp_path / "out")
    with pytest.raises(RecorderError, match="no such file"):
        render(tmp_path / "missing.sqlite", tmp_path / "out")
    monkeypatch.setitem(sys.modules, "matplotlib", None)  # as if it were not installed
    with pytest.raises(ServiceError, match=r"pip install 'sailfleet\[plot\]'"):
        render(db, tmp_path / "out")
