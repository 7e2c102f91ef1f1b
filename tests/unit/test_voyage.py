"""The offline closed loop (common.voyage) and its CLI (services.offline)."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

from common.controller import ControllerParams
from common.environment import SensorNoise, WindModel
from common.errors import InvalidArgumentError
from common.voyage import BoatMission, VoyageResult, run_voyage
from services import offline
from services.offline import plots

PSI = -math.pi / 2  # wind toward the South, from the North
STEADY = WindModel(mean_speed_mps=5.0, psi_rad=PSI)


def _line(off_deg: float, length: float = 300.0) -> tuple[tuple[float, float], tuple[float, float]]:
    phi = PSI + math.pi - math.radians(off_deg)
    return (0.0, 0.0), (length * math.cos(phi), length * math.sin(phi))


def _run(missions: list[BoatMission], **kwargs: object) -> VoyageResult:
    args: dict[str, object] = {"rng": np.random.default_rng(0), "wind": STEADY, "duration_s": 900.0}
    args.update(kwargs)
    return run_voyage(missions, **args)  # type: ignore[arg-type]


def test_a_beam_reach_is_sailed_inside_the_corridor() -> None:
    a, b = _line(90.0)
    result = _run([BoatMission(waypoints=(a, b), name="beam")], trace_period_s=0.1)
    m = result.metrics[0]
    assert m.reached_end
    assert m.legs_done == m.legs_total == 1
    assert m.in_corridor_fraction == 1.0
    assert m.max_abs_e_m < 25.0
    assert m.tacks == 0
    assert m.distance_sailed_m > 300.0
    # Speed made good toward the end: the start-to-end distance over the time taken (the boat passes b).
    assert m.vmg_mps == pytest.approx(300.0 / m.time_s, rel=0.05)
    assert 2.0 < m.mean_speed_mps < 10.0


def test_metrics_agree_with_the_trace() -> None:
    # Recompute the error statistics from a trace sampled at every control step, with the documented rule:
    # count from the first sample within r/2 plus settle_s.
    a, b = _line(110.0, 500.0)
    start = (a[0] + 120.0, a[1])  # 120 m off the line
    mission = BoatMission(waypoints=(a, b), start_xy_m=start, start_theta_rad=math.atan2(b[1] - a[1], b[0] - a[0]))
    result = _run([mission], trace_period_s=0.1, settle_s=20.0)
    e = result.trace.e_m[:, 0]
    t = result.trace.t_s
    sailing = np.isfinite(e)
    first = int(np.flatnonzero(np.abs(e) < 25.0)[0])
    counted = sailing & (t >= t[first] + 20.0 - 1e-9)
    m = result.metrics[0]
    assert m.convergence_s == pytest.approx(t[first])
    assert m.convergence_s > 5.0
    assert m.rms_e_m == pytest.approx(float(np.sqrt(np.mean(e[counted] ** 2))), rel=1e-9)
    assert m.max_abs_e_m == pytest.approx(float(np.max(np.abs(e[counted]))), rel=1e-9)
    assert m.in_corridor_fraction == pytest.approx(float(np.mean(np.abs(e[counted]) < 50.0)))
    assert m.max_abs_e_m < 100.0  # the approach from 120 m is left out
    # The trace's e is the true cross-track error: det(u, m - a) from the true position.
    u = (np.array(b) - np.array(a)) / 500.0
    k = np.flatnonzero(sailing)[::50]
    x, y = result.trace.x_m[k, 0], result.trace.y_m[k, 0]
    np.testing.assert_allclose(e[k], u[0] * (y - a[1]) - u[1] * (x - a[0]), atol=1e-9)


def test_upwind_line_is_beaten_with_tacks() -> None:
    a, b = _line(0.0, 300.0)
    heading = math.pi + PSI + math.pi / 3  # close hauled: a boat head to wind at rest never moves
    result = _run([BoatMission(waypoints=(a, b), start_theta_rad=heading)])
    m = result.metrics[0]
    assert m.reached_end
    assert m.tacks >= 3
    assert m.tacks_per_km == pytest.approx(m.tacks / (m.distance_sailed_m / 1000.0))
    assert m.distance_sailed_m > 1.5 * 300.0  # zigzag
    assert m.in_corridor_fraction > 0.95
    assert 0.5 < m.vmg_mps < m.mean_speed_mps


def test_downwind_line_counts_gybes_not_tacks() -> None:
    a, b = _line(180.0, 300.0)
    result = _run([BoatMission(waypoints=(a, b))], wind=WindModel(mean_speed_mps=5.0, psi_rad=PSI + 0.02))
    m = result.metrics[0]
    assert m.reached_end
    assert m.tacks == 0


def test_a_multi_leg_course_is_completed() -> None:
    course = ((0.0, 0.0), (250.0, 0.0), (250.0, -250.0), (0.0, -250.0))
    result = _run([BoatMission(waypoints=course, name="box")])
    m = result.metrics[0]
    assert m.reached_end
    assert m.legs_done == m.legs_total == 3
    assert set(np.unique(result.trace.leg[:, 0])) == {0, 1, 2, 3}


def test_several_boats_finish_independently_and_the_run_stops() -> None:
    missions = [BoatMission(waypoints=_line(off, 200.0), name=f"{off:.0f}") for off in (90.0, 135.0)]
    result = _run(missions, duration_s=2000.0)
    assert all(m.reached_end for m in result.metrics)
    assert result.duration_s < 2000.0  # stopped when both were done
    assert result.duration_s == pytest.approx(max(m.time_s for m in result.metrics), abs=0.11)
    assert result.trace.x_m.shape == (len(result.trace.t_s), 2)


def test_unfinished_boat_reports_the_whole_duration() -> None:
    a, b = _line(90.0, 5000.0)
    result = _run([BoatMission(waypoints=(a, b))], duration_s=60.0)
    m = result.metrics[0]
    assert not m.reached_end
    assert m.legs_done == 0
    assert m.time_s == pytest.approx(60.0)


def test_noisy_runs_are_reproducible() -> None:
    noise = SensorNoise(gps_sigma_m=3.0, compass_sigma_deg=3.0, vane_sigma_deg=5.0)
    wind = WindModel(mean_speed_mps=5.0, psi_rad=PSI, gust_sigma_mps=0.5, direction_sigma_deg=5.0)
    missions = [BoatMission(waypoints=_line(100.0, 200.0))]
    r1 = _run(missions, wind=wind, noise=noise, rng=np.random.default_rng(5))
    r2 = _run(missions, wind=wind, noise=noise, rng=np.random.default_rng(5))
    r3 = _run(missions, wind=wind, noise=noise, rng=np.random.default_rng(6))
    assert r1.metrics == r2.metrics
    np.testing.assert_array_equal(r1.trace.x_m, r2.trace.x_m)
    assert r1.metrics != r3.metrics


def test_bad_arguments_are_named() -> None:
    mission = BoatMission(waypoints=_line(90.0))
    with pytest.raises(InvalidArgumentError, match="missions"):
        run_voyage([], rng=np.random.default_rng(0))
    with pytest.raises(InvalidArgumentError, match="control_period_s"):
        run_voyage([mission], rng=np.random.default_rng(0), control_period_s=0.0)
    with pytest.raises(InvalidArgumentError, match="settle_s"):
        run_voyage([mission], rng=np.random.default_rng(0), settle_s=-1.0)
    with pytest.raises(InvalidArgumentError, match="waypoints"):
        BoatMission(waypoints=((0.0, 0.0),))
    with pytest.raises(InvalidArgumentError, match="start_speed_mps"):
        BoatMission(waypoints=_line(90.0), start_speed_mps=-1.0)


def test_vector_fields_of_figures_5_and_6() -> None:
    # A line against the wind (its origin 50 deg left of the line, inside zeta = 60 deg).
    params = ControllerParams()
    psi = math.radians(50.0) + math.pi
    es = np.linspace(-150.0, 150.0, 31).tolist()
    star5, bar5, close5 = plots.field_courses([0.0], es, psi, params, keep_close_hauled=False)
    star6, bar6, close6 = plots.field_courses([0.0], es, psi, params, keep_close_hauled=True)
    np.testing.assert_allclose(star5, star6)
    e = np.array(es)
    # theta* of Step 4 (computed here directly): phi - (2 gamma / pi) atan(e / r).
    np.testing.assert_allclose(star5[:, 0], -(2 * params.gamma_inf / math.pi) * np.arctan(e / params.r), atol=1e-12)
    # Step 6: near the line (|e| < r) the boat is always close hauled ...
    assert np.all(close6[np.abs(e) < params.r, 0])
    # ... while without it some courses there are the nominal ones (feasible theta*).
    inner = np.abs(e) < params.r
    assert np.any(~close5[inner, 0])
    # Far from the line (|e| >= r) Step 6 does nothing: both fields agree.
    np.testing.assert_allclose(bar5[~inner, 0], bar6[~inner, 0], atol=1e-12)
    # Close-hauled courses are pi + psi - q zeta with q = sign(e): the wind's origin +- zeta.
    for k in np.flatnonzero(close6[:, 0]):
        q = 1 if es[k] >= 0 else -1
        assert math.cos(bar6[k, 0] - (math.pi + psi - q * params.zeta)) == pytest.approx(1.0)


def test_offline_cli_runs_and_writes_metrics(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    status = offline.main(["--quick", "--no-plots", "--out", str(tmp_path), "--duration-s", "60"])
    assert status == 0
    out = capsys.readouterr().out
    assert "RMS |e| m" in out
    for name, _ in offline.STANDARD_LINES:
        assert name in out
    data = json.loads((tmp_path / "offline_metrics.json").read_text())
    assert len(data) == len(offline.standard_missions(quick=True))
    assert not list(tmp_path.glob("*.png"))


@pytest.mark.slow
def test_offline_plots(tmp_path: Path) -> None:
    pytest.importorskip("matplotlib")
    result = _run([BoatMission(waypoints=_line(90.0, 150.0), name="beam")], duration_s=30.0)
    for path in (
        plots.plot_trajectories(result, tmp_path / "t.png", psi_rad=PSI),
        plots.plot_cross_track(result, tmp_path / "e.png"),
        plots.plot_field(tmp_path / "f.png", psi_rad=PSI, params=ControllerParams(), keep_close_hauled=True),
    ):
        assert path.stat().st_size > 1000


@pytest.mark.slow
def test_standard_scenarios_are_all_sailed() -> None:
    missions = offline.standard_missions(quick=True)
    result = run_voyage(
        missions,
        rng=np.random.default_rng(1),
        wind=offline.standard_wind(),
        noise=offline.standard_noise(),
        duration_s=1200.0,
    )
    for m in result.metrics:
        assert m.reached_end, m
        assert m.in_corridor_fraction > 0.95, m
        assert m.vmg_mps > 0.5, m


def test_plots_degrade_without_matplotlib(monkeypatch: pytest.MonkeyPatch, tmp_path: Path) -> None:
    import sys

    monkeypatch.setitem(sys.modules, "matplotlib", None)  # import matplotlib now raises ImportError
    with pytest.raises(plots.PlotsUnavailableError, match="matplotlib is not installed"):
        plots.plot_field(tmp_path / "f.png", psi_rad=PSI, params=ControllerParams(), keep_close_hauled=True)
    written: list[str] = []
    result = _run([BoatMission(waypoints=_line(90.0, 100.0))], duration_s=5.0)
    offline.write_plots(result, tmp_path, ControllerParams(), written.append)
    assert any("plots skipped: matplotlib is not installed" in w for w in written)
    assert not list(tmp_path.glob("*.png"))


def test_offline_cli_rejects_a_bad_wind() -> None:
    with pytest.raises(SystemExit) as info:
        offline.main(["--wind-mps", "-3", "--no-plots"])
    assert info.value.code == 2
