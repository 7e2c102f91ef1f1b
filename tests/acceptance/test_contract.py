"""Contract acceptance: the outside contract (docs/contract.md §2-§4) used as an outside program would.

§2 Python API: ``follow_line`` is checked against an independent re-implementation of the paper's algorithm
(written here from its definitions, corrected signs), ``cross_track_m``/``follow_line_geodetic`` against exact
spherical values and the flat controller, ``collision_free`` against dense sampling of the boxes (soundness)
and two encounters that the *printed* Proposition 1 declares safe.

§3 command line: the ``sailfleet`` console script and ``python -m services.<name>``, ``--help`` of every
subcommand, the documented options (in the help text and accepted by the parsers).

§4 key space and payloads: a real router process, boat and simulator processes, and a raw zenoh-python session
(not the project's bus): SensorFrame in, ActuatorCommand out, BoatStatus, the status and mission queryables,
liveliness tokens, unknown fields ignored, missing fields rejected without a crash, ``--prefix``,
``--connect`` (repeatable) and ``--zenoh-config``.
"""

from __future__ import annotations

import concurrent.futures
import inspect
import json
import math
import os
import re
import subprocess
import sys
import threading
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import zenoh

from tests.integration.conftest import ROOT, RouterProcess, ServiceProcess, free_port, wait_for

pytestmark = pytest.mark.acceptance

PI = math.pi
RHO_M = 6_371_000.0
VENV_BIN = Path(sys.executable).parent
MODES = {"follow", "anchor", "evade", "hold", "done"}


# ============================================================================================ §2 controller
def paper_follow_line(
    m: tuple[float, float],
    theta: float,
    psi: float,
    a: tuple[float, float],
    b: tuple[float, float],
    q: int,
    r: float = 50.0,
    rudder_max: float = PI / 4,
    gamma_inf: float = PI / 4,
    zeta: float = PI / 3,
) -> tuple[float, float, int, float]:
    """Independent scalar re-implementation of the paper's Section 2 algorithm (corrected signs).

    Returns (rudder, sail_max, q, margin): ``margin`` is the smallest distance of any switching quantity to its
    threshold, so that callers can keep away from the boundaries where two correct codes may disagree.
    """
    ux, uy = b[0] - a[0], b[1] - a[1]
    n = math.hypot(ux, uy)
    ux, uy = ux / n, uy / n
    e = ux * (m[1] - a[1]) - uy * (m[0] - a[0])
    margins = [abs(abs(e) - r / 2) / r, abs(abs(e) - r) / r]
    if abs(e) > r / 2:
        q = 1 if e > 0 else -1
    phi = math.atan2(b[1] - a[1], b[0] - a[0])
    theta_star = phi - 2 * gamma_inf / PI * math.atan(e / r)
    c1 = math.cos(psi - theta_star) + math.cos(zeta)
    c2 = math.cos(psi - phi) + math.cos(zeta)
    margins += [abs(c1), abs(c2)]
    close = c1 < 0 or (abs(e) < r and c2 < 0)
    theta_bar = PI + psi - q * zeta if close else theta_star
    d = theta - theta_bar
    margins.append(abs(math.cos(d)))
    if math.cos(d) >= 0:
        rudder = rudder_max * math.sin(d)
    else:
        margins.append(abs(math.sin(d)))
        rudder = rudder_max * (1.0 if math.sin(d) >= 0 else -1.0)
    sail = PI / 2 * (math.cos(psi - theta_bar) + 1) / 2
    return rudder, sail, q, min(margins)


def random_cases(rng: np.random.Generator, n: int) -> list[tuple[Any, ...]]:
    """n random controller inputs kept away from every switching boundary (margin > 1e-6)."""
    out: list[tuple[Any, ...]] = []
    while len(out) < n:
        a = tuple(rng.uniform(-500, 500, 2))
        b = tuple(np.asarray(a) + rng.uniform(-400, 400, 2))
        if math.dist(a, b) < 1.0:
            continue
        m = tuple(rng.uniform(-600, 600, 2) * rng.choice([0.05, 0.2, 1.0]))
        theta, psi = rng.uniform(-4, 4, 2)
        q = int(rng.choice([-1, 1]))
        *_, margin = paper_follow_line(m, theta, psi, a, b, q)
        if margin > 1e-6:
            out.append((m, float(theta), float(psi), a, b, q))
    return out


def test_controller_params_defaults() -> None:
    from common.controller import ControllerParams

    p = ControllerParams()
    assert p.r == 50.0
    assert p.rudder_max == pytest.approx(PI / 4, abs=1e-15)
    assert p.gamma_inf == pytest.approx(PI / 4, abs=1e-15)
    assert p.zeta == pytest.approx(PI / 3, abs=1e-15)
    assert p.integrator_gain == 0.0
    # Keyword construction of every field (the names are part of the contract).
    p2 = ControllerParams(r=30.0, rudder_max=0.5, gamma_inf=0.6, zeta=1.0, integrator_gain=0.01)
    assert (p2.r, p2.rudder_max, p2.gamma_inf, p2.zeta, p2.integrator_gain) == (30.0, 0.5, 0.6, 1.0, 0.01)


def test_follow_line_hand_computed_beam_reach() -> None:
    """m 10 m left of an eastward line, heading East, wind blowing toward the South (from the North)."""
    from common.controller import ControllerParams, follow_line

    rudder, sail, q = follow_line((0.0, 10.0), 0.0, -PI / 2, (0.0, 0.0), (100.0, 0.0), 1, ControllerParams())
    theta_star = -0.5 * math.atan(10.0 / 50.0)  # phi - (2 gamma/pi) atan(e/r), e = +10 (left of the line)
    assert rudder == pytest.approx((PI / 4) * math.sin(-theta_star), rel=1e-12)  # > 0: turn clockwise (right)
    assert rudder > 0
    assert sail == pytest.approx((PI / 4) * (math.cos(-PI / 2 - theta_star) + 1), rel=1e-12)
    assert q == 1
    # Far right of the line (e = -40 < -r/2): the hysteresis sets q = -1.
    assert follow_line((0.0, -40.0), 0.0, -PI / 2, (0.0, 0.0), (100.0, 0.0), 1)[2] == -1


def test_follow_line_close_hauled_picks_the_tack() -> None:
    """Line dead upwind (wind from the North, line northward): close hauled at pi + psi - q zeta."""
    from common.controller import follow_line

    psi = -PI / 2
    for q in (1, -1):
        theta_bar = PI + psi - q * PI / 3
        rudder, sail, q_out = follow_line((0.0, 0.0), theta_bar, psi, (0.0, 0.0), (0.0, 100.0), q)
        assert q_out == q
        assert rudder == pytest.approx(0.0, abs=1e-12)  # already on the close-hauled course
        assert sail == pytest.approx((PI / 4) * (1 + math.cos(psi - theta_bar)), rel=1e-12)


def test_follow_line_matches_independent_implementation_scalar() -> None:
    from common.controller import ControllerParams, follow_line

    rng = np.random.default_rng(20261213)
    params = ControllerParams()
    for m, theta, psi, a, b, q in random_cases(rng, 400):
        want = paper_follow_line(m, theta, psi, a, b, q)
        got = follow_line(m, theta, psi, a, b, q, params)
        assert isinstance(got[0], float)
        assert isinstance(got[1], float)
        assert got[0] == pytest.approx(want[0], abs=1e-9), (m, theta, psi, a, b, q)
        assert got[1] == pytest.approx(want[1], abs=1e-9), (m, theta, psi, a, b, q)
        assert int(got[2]) == want[2]
        assert got[2] == want[2]


def test_follow_line_input_forms_and_batches() -> None:
    from common.controller import ControllerParams, follow_line

    rng = np.random.default_rng(7)
    cases = random_cases(rng, 64)
    params = ControllerParams()
    want = np.array([paper_follow_line(*c)[:3] for c in cases])
    # Arrays of shape (2,) per boat give the same floats as tuples, and an int-like q.
    for (m, theta, psi, a, b, q), w in zip(cases[:10], want[:10], strict=True):
        out = follow_line(np.array(m), theta, psi, np.array(a), np.array(b), q, params)
        assert np.ndim(out[0]) == 0
        assert np.ndim(out[1]) == 0
        assert np.ndim(out[2]) == 0
        assert float(out[0]) == pytest.approx(w[0], abs=1e-9)
        assert float(out[1]) == pytest.approx(w[1], abs=1e-9)
        assert int(out[2]) == out[2] == w[2]
        assert isinstance(out[2], int | np.integer)
    # Batch: (N, 2) points, (N,) angles and tacks.
    m_b = np.array([c[0] for c in cases])
    th_b = np.array([c[1] for c in cases])
    psi_b = np.array([c[2] for c in cases])
    a_b = np.array([c[3] for c in cases])
    b_b = np.array([c[4] for c in cases])
    q_b = np.array([c[5] for c in cases])
    copies = [x.copy() for x in (m_b, th_b, psi_b, a_b, b_b, q_b)]
    rudder, sail, q_out = follow_line(m_b, th_b, psi_b, a_b, b_b, q_b, params)
    for arr in (rudder, sail, q_out):
        assert isinstance(arr, np.ndarray)
        assert arr.shape == (len(cases),)
    np.testing.assert_allclose(rudder, want[:, 0], atol=1e-7)
    np.testing.assert_allclose(sail, want[:, 1], atol=1e-7)
    np.testing.assert_array_equal(q_out, want[:, 2])
    # Pure: inputs untouched, the same call gives the same result.
    for before, after in zip(copies, (m_b, th_b, psi_b, a_b, b_b, q_b), strict=True):
        np.testing.assert_array_equal(before, after)
    again = follow_line(m_b, th_b, psi_b, a_b, b_b, q_b, params)
    for x, y in zip((rudder, sail, q_out), again, strict=True):
        np.testing.assert_array_equal(x, y)
    # Batch of boats on one shared line a, b of shape (2,), and a scalar q for all.
    line_a, line_b = (0.0, 0.0), (300.0, 100.0)
    shared = [(c[0], c[1], c[2], line_a, line_b, 1) for c in cases]
    keep = [i for i, c in enumerate(shared) if paper_follow_line(*c)[3] > 1e-6]
    want_s = np.array([paper_follow_line(*shared[i])[:3] for i in keep])
    r_s, s_s, q_s = follow_line(m_b[keep], th_b[keep], psi_b[keep], np.array(line_a), np.array(line_b), 1)
    assert r_s.shape == (len(keep),)
    np.testing.assert_allclose(r_s, want_s[:, 0], atol=1e-7)
    np.testing.assert_allclose(s_s, want_s[:, 1], atol=1e-7)
    np.testing.assert_array_equal(q_s, want_s[:, 2])


def test_follow_line_pure_scalar() -> None:
    from common.controller import follow_line

    m, a, b = [0.0, 30.0], [0.0, 0.0], [100.0, 0.0]
    first = follow_line(m, 0.3, 1.0, a, b, -1)
    assert first == follow_line(m, 0.3, 1.0, a, b, -1)
    assert (m, a, b) == ([0.0, 30.0], [0.0, 0.0], [100.0, 0.0])
    assert first[2] == 1  # e = 30 > r/2: q follows the side


# ============================================================================================ §2 geodesy
def test_cross_track_sign_and_value_on_the_equator() -> None:
    from common.geodesy import cross_track_m

    a, b = (0.0, 0.0), (0.001, 0.0)  # eastward along the equator, (lon_rad, lat_rad)
    for lat in (1e-6, 1e-4, 0.01):
        e = cross_track_m((0.0005, lat), a, b)  # m north of the line: left of a->b
        assert isinstance(e, float)
        assert e > 0
        assert e == pytest.approx(RHO_M * lat, rel=1e-9)
        assert cross_track_m((0.0005, -lat), a, b) == pytest.approx(-RHO_M * lat, rel=1e-9)
    # The other direction: b->a westward, north is now on the right.
    assert cross_track_m((0.0005, 1e-4), b, a) == pytest.approx(-RHO_M * 1e-4, rel=1e-9)
    # A northward meridian line: a point East of it is on the right (e < 0), exact distance rho * dlon.
    assert cross_track_m((1e-4, 0.0), (0.0, 0.0), (0.0, 0.001)) == pytest.approx(-RHO_M * 1e-4, rel=1e-9)
    # Away from the equator: a line along the meridian lon = 0.1 at 45 degrees North; m West of it (left).
    lat0 = math.radians(45.0)
    e = cross_track_m((0.1 - 1e-5, lat0), (0.1, lat0 - 1e-3), (0.1, lat0 + 1e-3))
    # distance to a meridian: rho * asin(cos(lat) sin(dlon))
    assert e == pytest.approx(RHO_M * math.asin(math.cos(lat0) * math.sin(1e-5)), rel=1e-6)


def test_follow_line_geodetic_argument_order_and_flat_limit() -> None:
    from common.controller import ControllerParams, follow_line
    from common.geodesy import follow_line_geodetic

    params = ControllerParams()
    a, b = (0.0, 0.0), (0.001, 0.0)  # 6.4 km eastward along the equator
    rng = np.random.default_rng(3)
    flat_a, flat_b = (0.0, 0.0), (0.001 * RHO_M, 0.0)
    n = 0
    while n < 40:
        x_m, y_m = rng.uniform(500, 5000), rng.uniform(-120, 120)
        theta, psi = rng.uniform(-PI, PI, 2)
        q = int(rng.choice([-1, 1]))
        flat = paper_follow_line((x_m, y_m), theta, psi, flat_a, flat_b, q)
        if flat[3] < 1e-4:
            continue
        n += 1
        m = (x_m / RHO_M, y_m / RHO_M)
        got = follow_line_geodetic(theta, psi, a, b, m, q, params)
        assert got[0] == pytest.approx(flat[0], abs=1e-6)
        assert got[1] == pytest.approx(flat[1], abs=1e-6)
        assert got[2] == flat[2]
        assert follow_line((x_m, y_m), theta, psi, flat_a, flat_b, q, params)[2] == got[2]
    # Default params, and a batch of (N, 2) boats gives (N,) arrays.
    ms = np.array([[0.0002, 2e-6], [0.0004, -5e-6], [0.0006, 1e-7]])
    rud, sail, qs = follow_line_geodetic(np.zeros(3), np.full(3, -PI / 2), a, b, ms, np.array([1, 1, -1]))
    assert rud.shape == sail.shape == qs.shape == (3,)
    for i in range(3):
        one = follow_line_geodetic(0.0, -PI / 2, a, b, tuple(ms[i]), int([1, 1, -1][i]))
        assert one[0] == pytest.approx(rud[i], abs=1e-12)
        assert one[2] == qs[i]


# ============================================================================================ §2 collision
def box(lo: tuple[float, float], hi: tuple[float, float] | None = None) -> np.ndarray:
    """A (2, 2) box [[x_lo, x_hi], [y_lo, y_hi]]; a point when hi is None (degenerate box)."""
    hi = lo if hi is None else hi
    return np.array([[lo[0], hi[0]], [lo[1], hi[1]]], dtype=np.float64)


def test_collision_free_signature() -> None:
    from common.collision import collision_free

    sig = inspect.signature(collision_free)
    names = list(sig.parameters)[:6]
    assert names == ["a0", "b0", "ai", "bi", "t_max", "safety_m"]
    assert sig.parameters["safety_m"].default == 0.0


def test_collision_free_basic_verdicts() -> None:
    from common.collision import collision_free

    # Head-on along the x axis: they meet at t = 100 s. (The printed test 1, with [bi] - [b0], is satisfied
    # here and would call this safe.)
    head_on = collision_free(box((1, 0)), box((-100, 0)), box((-1, 0)), box((100, 0)), 200.0)
    assert np.shape(head_on) == ()
    assert not bool(head_on)
    # Same head-on, boxes with some uncertainty, and a safety distance.
    assert not bool(
        collision_free(box((0.9, -0.1), (1.1, 0.1)), box((-101, -1), (-99, 1)), box((-1, 0)), box((100, 0)), 200.0, 5.0)
    )
    # Well separated: parallel courses 1 km apart, same speed.
    assert bool(collision_free(box((1, 0)), box((0, 0)), box((1, 0)), box((0, 1000)), 600.0))
    assert bool(collision_free(box((1, 0)), box((0, 0)), box((1, 0)), box((0, 1000)), 600.0, safety_m=10.0))
    # Separating: moving apart from 200 m, never closer.
    assert bool(collision_free(box((-1, 0)), box((-100, 0)), box((1, 0)), box((100, 0)), 600.0))
    # Passing 5 m abeam with a 10 m safety: within safety_m per coordinate, a collision. The printed test 3
    # (with the un-inflated position box) is satisfied here and would call this safe.
    assert not bool(collision_free(box((1, 0)), box((-100, 0)), box((-1, 0)), box((100, 5)), 200.0, 10.0))
    # ... and 30 m abeam with the same safety is proven safe.
    assert bool(collision_free(box((1, 0)), box((-100, 0)), box((-1, 0)), box((100, 30)), 200.0, 10.0))
    # Collision after the horizon: not a collision within [0, t_max].
    assert bool(collision_free(box((1, 0)), box((-1000, 0)), box((-1, 0)), box((1000, 0)), 100.0))


def test_collision_free_broadcasting_and_degenerate_boxes() -> None:
    from common.collision import collision_free

    own_b = np.stack([box((-100, 0)), box((-100, 500)), box((0, -2000))])  # (N=3, 2, 2), degenerate (lo == hi)
    own_a = np.stack([box((1, 0))] * 3)
    con_b = np.stack([box((100, 0)), box((100, 2000)), box((50, 0), (60, 10)), box((100, 500))])  # (M=4, 2, 2)
    con_a = np.stack([box((-1, 0)), box((-1, 0)), box((0, 0)), box((-1, 0))])
    out = collision_free(own_a[:, None], own_b[:, None], con_a[None, :], con_b[None, :], 200.0)
    assert isinstance(out, np.ndarray)
    assert out.dtype == np.bool_
    assert out.shape == (3, 4)
    for i in range(3):
        for j in range(4):
            one = collision_free(own_a[i], own_b[i], con_a[j], con_b[j], 200.0)
            assert bool(one) == bool(out[i, j]), (i, j)
    assert not out[0, 0]  # head-on
    assert not out[1, 3]  # head-on on y = 500
    assert out[0, 1]  # 2 km apart in y
    assert out[2, 0]  # far south
    # safety_m by keyword, broadcast against one contact: (N, 1) with ai, bi of shape (2, 2).
    out2 = collision_free(own_a[:, None], own_b[:, None], con_a[0], con_b[0], 200.0, safety_m=1.0)
    assert out2.shape == (3, 1)


def test_collision_free_is_sound_on_sampled_boxes() -> None:
    """Where collision_free says True, no sampled choice of values in the boxes comes within safety_m."""
    from common.collision import collision_free

    rng = np.random.default_rng(99)
    n, t_max, s = 400, 120.0, 8.0

    def boxes(centre_scale: float, half_scale: float, size: int) -> np.ndarray:
        c = rng.uniform(-centre_scale, centre_scale, (size, 2))
        h = rng.uniform(0, half_scale, (size, 2)) * rng.choice([0.0, 1.0], (size, 1))  # some degenerate
        return np.stack([c - h, c + h], axis=-1)

    a0, ai = boxes(3.0, 0.5, n), boxes(3.0, 0.5, n)
    b0, bi = boxes(250.0, 20.0, n), boxes(250.0, 20.0, n)
    ok = collision_free(a0, b0, ai, bi, t_max, s)
    assert ok.shape == (n,)
    assert 0.05 < ok.mean() < 0.98  # the sample has both verdicts, else it tests nothing
    t = np.linspace(0.0, t_max, 241)
    k = 32
    min_gap = np.full(n, np.inf)
    for _ in range(k):
        pick = [
            lo + (hi - lo) * rng.choice([0.0, 1.0, rng.uniform()], (n, 2))
            for lo, hi in ((x[..., 0], x[..., 1]) for x in (a0, b0, ai, bi))
        ]
        va, pa, vc, pc = pick
        d = (va - vc)[:, None, :] * t[None, :, None] + (pa - pc)[:, None, :]  # (n, T, 2)
        gap = np.max(np.abs(d), axis=-1).min(axis=-1)  # Chebyshev distance: per coordinate
        min_gap = np.minimum(min_gap, gap)
    assert np.all(min_gap[ok] > s)
    # And it is not vacuous: some pairs that do come within s exist and are all reported unsafe.
    assert np.any(min_gap <= s)


# ============================================================================================ §3 command line
SUBCOMMANDS = ("router", "boat", "sim", "traffic", "monitor", "demo", "acl")
ZENOH_CLIENTS = ("router", "boat", "sim", "traffic", "monitor")
OPTIONS: dict[str, tuple[str, ...]] = {
    "router": ("--listen", "--config"),
    "boat": ("--id",),
    "sim": ("--scenario", "--speed", "--duration", "--seed"),
    "traffic": ("--period-s", "--horizon-s", "--udp-port", "--shard"),
    "monitor": ("--http", "--db"),
    "demo": ("--scenario", "--speed", "--duration", "--listen"),
    "acl": ("--boats", "--out", "--sim", "--demo", "--prefix"),
}


def _run(cmd: list[str]) -> subprocess.CompletedProcess[str]:
    return subprocess.run(cmd, capture_output=True, text=True, timeout=60, cwd="/", env={**os.environ}, check=False)


def test_console_script_and_help_of_every_subcommand() -> None:
    """``sailfleet --help``, ``sailfleet <sub> --help`` and ``python -m services.<sub> --help`` (run from /)."""
    script = VENV_BIN / "sailfleet"
    assert script.is_file()
    assert os.access(script, os.X_OK)
    cmds: dict[tuple[str, str], list[str]] = {("script", ""): [str(script), "--help"]}
    for sub in SUBCOMMANDS:
        cmds["script", sub] = [str(script), sub, "--help"]
        cmds["module", sub] = [sys.executable, "-m", f"services.{sub}", "--help"]
    with concurrent.futures.ThreadPoolExecutor(2) as pool:
        futures = {k: pool.submit(_run, v) for k, v in cmds.items()}
        results = {k: f.result() for k, f in futures.items()}
    problems: list[str] = []
    top = results["script", ""]
    if top.returncode != 0:
        problems.append(f"sailfleet --help exited {top.returncode}: {top.stderr}")
    for sub in SUBCOMMANDS:
        if not re.search(rf"^\s+{sub}\b", top.stdout, re.M):
            problems.append(f"{sub} missing from sailfleet --help")
        for how in ("script", "module"):
            res = results[how, sub]
            if res.returncode != 0 or "usage:" not in res.stdout:
                problems.append(f"{how} {sub} --help exited {res.returncode}: {res.stderr[-500:]}")
                continue
            wanted = OPTIONS[sub] + (("--connect", "--zenoh-config", "--prefix") if sub in ZENOH_CLIENTS else ())
            for opt in wanted:
                if not re.search(rf"(^|[\s,\[]){re.escape(opt)}\b", res.stdout):
                    problems.append(f"{how} {sub} --help lacks {opt}")
    assert not problems, "\n".join(problems)


def _parser(sub: str) -> Any:
    import importlib

    names = {
        "router": "services.router",
        "boat": "services.boat.service",
        "sim": "services.sim.service",
        "traffic": "services.traffic.service",
        "monitor": "services.monitor.service",
        "demo": "services.demo",
    }
    return importlib.import_module(names[sub]).build_parser()


@pytest.mark.parametrize("sub", ZENOH_CLIENTS)
def test_bus_options_parse(sub: str, tmp_path: Path) -> None:
    config = tmp_path / "z.json5"
    config.write_text('{ mode: "client" }\n')
    required = ["--scenario", "x.toml"] if sub == "sim" else []
    args = _parser(sub).parse_args(
        [
            *required,
            "--connect",
            "tcp/127.0.0.1:7001",
            "--connect",
            "tcp/127.0.0.1:7002",
            "--zenoh-config",
            str(config),
            "--prefix",
            "other/fleet",
        ]
    )
    assert args.connect == ["tcp/127.0.0.1:7001", "tcp/127.0.0.1:7002"]
    assert str(getattr(args, "zenoh_config", None) or getattr(args, "config", None)) == str(config)
    assert args.prefix == "other/fleet"
    default = _parser(sub).parse_args(required)
    assert default.prefix == "sailfleet"


def test_documented_options_parse() -> None:
    boat = _parser("boat").parse_args(["--id", "b1", "--id", "b2"])
    assert boat.ids == ["b1", "b2"]
    sim = _parser("sim").parse_args(["--scenario", "f.toml", "--speed", "5", "--duration", "30", "--seed", "4"])
    assert (sim.scenario, float(sim.speed), float(sim.duration), int(sim.seed)) == ("f.toml", 5.0, 30.0, 4)
    traffic = _parser("traffic").parse_args(
        ["--period-s", "30", "--horizon-s", "300", "--udp-port", "10110", "--shard", "1/3"]
    )
    assert float(traffic.period_s) == 30.0
    assert float(traffic.horizon_s) == 300.0
    assert int(traffic.udp_port) == 10110
    router = _parser("router").parse_args(["--listen", "tcp/127.0.0.1:7447", "--config", "r.json5"])
    assert "tcp/127.0.0.1:7447" in router.listen
    monitor = _parser("monitor").parse_args(["--http", "127.0.0.1:8080", "--db", "v.sqlite"])
    assert monitor.db == "v.sqlite"
    demo = _parser("demo").parse_args(
        ["--scenario", "s.toml", "--speed", "10", "--duration", "60", "--listen", "tcp/127.0.0.1:7450"]
    )
    assert demo.listen == "tcp/127.0.0.1:7450"
    assert float(demo.speed) == 10.0


# ============================================================================================ §4 key space
SCENARIO = """
name = "contract"
origin = { lat_deg = 48.25, lon_deg = -4.95 }
duration_s = 600.0
sensor_rate_hz = 5.0
seed = 1

[wind]
from_deg = 0.0
speed_mps = 5.0

[[boats]]
id = "acc1"
mmsi = 227900011
start = { at = { east_m = 0.0, north_m = 0.0 }, heading_deg = 90.0 }
waypoints = [{ east_m = 0.0, north_m = 0.0 }, { east_m = 400.0, north_m = 0.0 }, { east_m = 400.0, north_m = 300.0 }]

[[boats]]
id = "acc2"
mmsi = 227900012
start = { at = { east_m = 0.0, north_m = 50.0 }, heading_deg = 90.0 }
waypoints = [{ east_m = 0.0, north_m = 50.0 }, { east_m = 400.0, north_m = 50.0 }]
"""
ORIGIN_LAT, ORIGIN_LON = 48.25, -4.95


class RawClient:
    """A raw zenoh-python client session that records what arrives on the keys it subscribes to."""

    def __init__(self, endpoint: str) -> None:
        conf = zenoh.Config()
        conf.insert_json5("mode", '"client"')
        conf.insert_json5("connect/endpoints", json.dumps([endpoint]))
        self.session = zenoh.open(conf)
        self.lock = threading.Lock()
        self.samples: dict[str, list[tuple[str, bytes, str]]] = {}
        self.subs: list[Any] = []

    def subscribe(self, key: str) -> None:
        self.samples[key] = []

        def on_sample(sample: zenoh.Sample, key: str = key) -> None:
            with self.lock:
                self.samples[key].append((str(sample.key_expr), sample.payload.to_bytes(), str(sample.encoding)))

        self.subs.append(self.session.declare_subscriber(key, on_sample))

    def received(self, key: str) -> list[tuple[str, bytes, str]]:
        with self.lock:
            return list(self.samples[key])

    def put_json(self, key: str, obj: dict[str, Any]) -> None:
        self.session.put(key, json.dumps(obj).encode(), encoding=zenoh.Encoding.APPLICATION_JSON)

    def get(self, selector: str, timeout_s: float = 3.0) -> list[tuple[bool, str, bytes, str]]:
        out = []
        for reply in self.session.get(selector, timeout=timeout_s):
            if reply.ok is not None:
                s = reply.ok
                out.append((True, str(s.key_expr), s.payload.to_bytes(), str(s.encoding)))
            else:
                err = reply.err
                assert err is not None
                out.append((False, "", err.payload.to_bytes(), str(err.encoding)))
        return out

    def alive(self, key: str, timeout_s: float = 2.0) -> list[str]:
        replies = self.session.liveliness().get(key, timeout=timeout_s)
        return [str(r.ok.key_expr) for r in replies if r.ok is not None]

    def close(self) -> None:
        for sub in self.subs:
            sub.undeclare()
        self.session.close()  # type: ignore[no-untyped-call]


def frame(boat_id: str, t: float, **extra: Any) -> dict[str, Any]:
    return {
        "v": 1,
        "boat_id": boat_id,
        "t": t,
        "lat_deg": ORIGIN_LAT + 0.00005,
        "lon_deg": ORIGIN_LON + 0.001,
        "heading_deg": 90.0,
        "wind_from_deg": 0.0,
        "wind_speed_mps": 5.0,
        "sog_mps": 1.5,
        "cog_deg": 90.0,
        **extra,
    }


@pytest.fixture(scope="module")
def scenario_file(tmp_path_factory: pytest.TempPathFactory) -> Path:
    path = tmp_path_factory.mktemp("contract") / "contract.toml"
    path.write_text(SCENARIO)
    return path


@pytest.fixture(scope="module")
def router() -> Iterator[RouterProcess]:
    proc = RouterProcess(free_port())
    try:
        yield proc.start()
    finally:
        proc.terminate_quietly()


@pytest.fixture
def processes() -> Iterator[Callable[..., ServiceProcess]]:
    started: list[ServiceProcess] = []

    def start(module: str, *args: str) -> ServiceProcess:
        proc = ServiceProcess(module, *args, cwd=ROOT)
        started.append(proc)
        return proc.start()

    try:
        yield start
    finally:
        for proc in started:
            proc.terminate_quietly()


@pytest.fixture
def raw(router: RouterProcess) -> Iterator[RawClient]:
    client = RawClient(router.endpoint)
    try:
        yield client
    finally:
        client.close()


def _commands(raw: RawClient, key: str) -> list[dict[str, Any]]:
    return [json.loads(p) for _, p, _ in raw.received(key)]


def _command_for(raw: RawClient, key: str, t: float) -> dict[str, Any] | None:
    return next((c for c in _commands(raw, key) if c.get("t") == t), None)


def test_boat_keys_and_payloads(
    router: RouterProcess, raw: RawClient, processes: Callable[..., ServiceProcess], scenario_file: Path
) -> None:
    dead = f"tcp/127.0.0.1:{free_port()}"  # nothing listens there: --connect is repeatable, any router will do
    boat = processes(
        "services.boat", "--id", "acc1", "--scenario", str(scenario_file), "--connect", dead,
        "--connect", router.endpoint, "--status-period-s", "0.2", "--sensor-timeout-s", "30",
    )  # fmt: skip
    base = "sailfleet/@v1/boat/acc1"
    raw.subscribe(f"{base}/command")
    raw.subscribe(f"{base}/status")
    wait_for(lambda: raw.alive("sailfleet/@v1/alive/boat/acc1") or not boat.running, 20.0, "the boat's token")
    assert boat.running, boat.output()
    assert raw.alive("sailfleet/@v1/alive/boat/acc1") == ["sailfleet/@v1/alive/boat/acc1"]
    assert "sailfleet/@v1/alive/boat/acc1" in raw.alive("sailfleet/@v1/alive/**")

    # SensorFrame in (raw zenoh put, application/json) -> ActuatorCommand out.
    t = [100.0]

    def send_and_get() -> dict[str, Any] | None:
        t[0] += 0.2
        raw.put_json(f"{base}/sensors", frame("acc1", t[0]))
        return _command_for(raw, f"{base}/command", t[0]) or next(iter(_commands(raw, f"{base}/command")), None)

    wait_for(send_and_get, 15.0, "an ActuatorCommand")
    key, payload, encoding = raw.received(f"{base}/command")[0]
    assert key == f"{base}/command"
    assert encoding.startswith("application/json"), encoding
    cmd = json.loads(payload)
    assert set(cmd) >= {"v", "boat_id", "t", "rudder_rad", "sail_max_rad", "mode"}, cmd
    assert cmd["v"] == 1
    assert cmd["boat_id"] == "acc1"
    assert cmd["mode"] in MODES
    assert isinstance(cmd["rudder_rad"], float)
    assert isinstance(cmd["sail_max_rad"], float)
    assert abs(cmd["rudder_rad"]) <= PI / 2
    assert 0.0 <= cmd["sail_max_rad"] <= PI / 2
    t_first = t[0]
    echoed = wait_for(lambda: _command_for(raw, f"{base}/command", t_first), 5.0, "the command of the frame's t")
    assert echoed is not None
    assert echoed["t"] == t_first  # a command carries the t of the frame it answers
    # End to end through the wire frames (compass degrees, wind from): 5.6 m left of an eastward leg, heading
    # East, wind from the North (abeam). The paper's controller turns clockwise: rudder > 0 (docs/contract.md §1).
    e_m = math.radians(0.00005) * RHO_M
    want = paper_follow_line((0.0, e_m), 0.0, -PI / 2, (-100.0, 0.0), (300.0, 0.0), 1)
    assert echoed["mode"] == "follow"
    assert echoed["rudder_rad"] > 0
    assert echoed["rudder_rad"] == pytest.approx(want[0], abs=0.01)
    assert echoed["sail_max_rad"] == pytest.approx(want[1], abs=0.02)

    # BoatStatus stream with every contract field.
    def status_seen() -> list[tuple[str, bytes, str]]:
        t[0] += 0.2
        raw.put_json(f"{base}/sensors", frame("acc1", t[0]))
        return raw.received(f"{base}/status")

    key, payload, encoding = wait_for(status_seen, 10.0, "a BoatStatus")[0]
    assert key == f"{base}/status"
    assert encoding.startswith("application/json")
    status = json.loads(payload)
    fields = {"boat_id", "mmsi", "t", "lat_deg", "lon_deg", "heading_deg", "sog_mps", "cog_deg", "mode",
              "leg_index", "cross_track_m", "tack", "anchor_until"}  # fmt: skip
    assert set(status) >= fields | {"v"}, sorted(fields - set(status))
    assert status["v"] == 1
    assert status["boat_id"] == "acc1"
    assert status["mmsi"] == 227900011
    assert status["mode"] in MODES
    assert status["tack"] in (-1, 1)
    assert isinstance(status["leg_index"], int)
    assert status["lat_deg"] == pytest.approx(ORIGIN_LAT + 0.00005, abs=1e-6)
    assert status["lon_deg"] == pytest.approx(ORIGIN_LON + 0.001, abs=1e-6)
    assert 0.0 <= status["heading_deg"] < 360.0
    assert 0.0 <= status["cog_deg"] < 360.0
    assert status["mode"] == "follow"  # a mission from the scenario, fresh sensors, no verdict required
    # The frame is 0.00005 deg (5.6 m) north of the first leg, which runs East: left of the line, e > 0.
    assert status["cross_track_m"] == pytest.approx(0.00005 * PI / 180 * RHO_M, abs=0.5)
    # Optional (docs/contract.md §4): the boat's own smoothed true wind, here the frames' steady northerly of 5 m/s.
    assert 0.0 <= status["wind_from_deg"] < 360.0
    assert abs((status["wind_from_deg"] + 180.0) % 360.0 - 180.0) < 1e-6
    assert status["wind_speed_mps"] == pytest.approx(5.0)

    # Queryables: the latest status and the current mission.
    replies = raw.get(f"{base}/status")
    assert len(replies) == 1, replies
    assert replies[0][0], replies
    assert replies[0][1] == f"{base}/status"
    assert replies[0][3].startswith("application/json")
    assert set(json.loads(replies[0][2])) >= fields
    replies = raw.get(f"{base}/mission")
    assert len(replies) == 1, replies
    assert replies[0][0], replies
    mission = json.loads(replies[0][2])
    assert mission["v"] == 1
    assert mission["boat_id"] == "acc1"
    assert isinstance(mission["mission_id"], str)
    assert len(mission["waypoints"]) == 3
    assert set(mission["waypoints"][0]) >= {"lat_deg", "lon_deg"}
    assert mission["waypoints"][0]["lat_deg"] == pytest.approx(ORIGIN_LAT, abs=1e-9)
    assert mission["waypoints"][1]["lon_deg"] > ORIGIN_LON  # 400 m East
    assert mission["corridor_m"] == 50.0

    # Unknown extra fields are ignored: the frame is steered.
    t[0] += 0.2
    t_extra = t[0]
    raw.put_json(f"{base}/sensors", frame("acc1", t_extra, extra_field={"x": 1}, hdop=0.9))
    wait_for(lambda: _command_for(raw, f"{base}/command", t_extra), 5.0, "the command of a frame with extras")
    # A frame missing a required field is rejected (no command for it) and the boat goes on.
    t[0] += 0.2
    t_bad = t[0]
    bad = frame("acc1", t_bad)
    del bad["wind_speed_mps"]
    raw.put_json(f"{base}/sensors", bad)
    t[0] += 0.2
    t_range = t[0]
    raw.put_json(f"{base}/sensors", frame("acc1", t_range, lat_deg=91.0))  # out of range: rejected too
    raw.session.put(f"{base}/sensors", b"not json at all", encoding=zenoh.Encoding.APPLICATION_JSON)
    t[0] += 0.2
    t_after = t[0]
    raw.put_json(f"{base}/sensors", frame("acc1", t_after))
    wait_for(lambda: _command_for(raw, f"{base}/command", t_after), 5.0, "the command after a bad frame")
    assert _command_for(raw, f"{base}/command", t_bad) is None
    assert _command_for(raw, f"{base}/command", t_range) is None
    assert boat.running

    # A Mission put on the mission key replaces the current one (the queryable answers it); corridor_m defaults.
    new = {"v": 1, "boat_id": "acc1", "mission_id": "contract-m2", "unknown": True,
           "waypoints": [{"lat_deg": ORIGIN_LAT, "lon_deg": ORIGIN_LON},
                         {"lat_deg": ORIGIN_LAT + 0.003, "lon_deg": ORIGIN_LON}]}  # fmt: skip

    def mission_replaced() -> bool:
        raw.put_json(f"{base}/mission", new)
        got = raw.get(f"{base}/mission", 1.0)
        return bool(got) and got[0][0] and json.loads(got[0][2])["mission_id"] == "contract-m2"

    wait_for(mission_replaced, 10.0, "the new mission")
    current = json.loads(raw.get(f"{base}/mission")[0][2])
    assert current["corridor_m"] == 50.0
    assert len(current["waypoints"]) == 2
    # A mission missing a required field is rejected: the current one stays.
    raw.put_json(f"{base}/mission", {"v": 1, "boat_id": "acc1", "mission_id": "contract-m3"})
    t[0] += 0.2
    raw.put_json(f"{base}/sensors", frame("acc1", t[0]))
    t_last = t[0]
    wait_for(lambda: _command_for(raw, f"{base}/command", t_last), 5.0, "a command after the bad mission")
    assert json.loads(raw.get(f"{base}/mission")[0][2])["mission_id"] == "contract-m2"
    assert boat.running

    # A SafetyVerdict from outside (the traffic service's role): anchor until t + 100 on the frames' time base.
    t_verdict = t[0]
    verdict = {"v": 1, "boat_id": "acc1", "t": t_verdict, "horizon_s": 600.0, "proven_safe": False,
               "action": "anchor", "anchor_until": t_verdict + 100.0, "evade_course_deg": None,
               "threats": [227000001], "valid_until": t_verdict + 100.0}  # fmt: skip

    def anchored() -> bool:
        raw.put_json(f"{base}/safety", verdict)
        t[0] += 0.2
        raw.put_json(f"{base}/sensors", frame("acc1", t[0]))
        t_now = t[0]
        got = wait_for(lambda: _command_for(raw, f"{base}/command", t_now), 5.0, "a command")
        return got is not None and got["mode"] == "anchor"

    wait_for(anchored, 10.0, "anchor mode after an anchor verdict")
    status_now = json.loads(raw.get(f"{base}/status")[0][2])
    assert status_now["mode"] == "anchor"
    assert status_now["anchor_until"] == pytest.approx(t_verdict + 100.0)

    # A newer verdict with a proven evasive course: mode "evade" in the commands and the status (docs/contract.md §4).
    t_evade = t[0] + 0.1
    evade = {"v": 1, "boat_id": "acc1", "t": t_evade, "horizon_s": 600.0, "proven_safe": True,
             "action": "evade", "anchor_until": None, "evade_course_deg": 135.0, "threats": [227000001],
             "valid_until": t_evade + 100.0}  # fmt: skip

    def evading() -> bool:
        raw.put_json(f"{base}/safety", evade)
        t[0] += 0.2
        raw.put_json(f"{base}/sensors", frame("acc1", t[0]))
        t_now = t[0]
        got = wait_for(lambda: _command_for(raw, f"{base}/command", t_now), 5.0, "a command")
        return got is not None and got["mode"] == "evade"

    wait_for(evading, 10.0, "evade mode after an evade verdict")
    status_now = json.loads(raw.get(f"{base}/status")[0][2])
    assert status_now["mode"] == "evade"
    assert status_now["anchor_until"] is None
    assert boat.stop() == 0


def test_prefix_zenoh_config_and_a_mission_from_outside(
    router: RouterProcess, raw: RawClient, processes: Callable[..., ServiceProcess], tmp_path: Path
) -> None:
    """``boat --id X --zenoh-config F --prefix P``, no mission file: it holds, then follows a Mission put on P."""
    config = tmp_path / "client.json5"
    config.write_text(f'{{ mode: "client", connect: {{ endpoints: ["{router.endpoint}"] }} }}\n')
    prefix = "contract-test/fleet"
    boat = processes(
        "services.boat", "--id", "acc2", "--zenoh-config", str(config), "--prefix", prefix, "--sensor-timeout-s", "30"
    )
    mine = f"{prefix}/@v1/boat/acc2"
    raw.subscribe(f"{mine}/command")
    raw.subscribe("sailfleet/@v1/boat/acc2/command")
    wait_for(lambda: raw.alive(f"{prefix}/@v1/alive/boat/acc2") or not boat.running, 20.0, "the boat's token")
    assert boat.running, boat.output()
    assert raw.alive("sailfleet/@v1/alive/boat/acc2", 0.5) == []
    t = [50.0]

    def command_of_next_frame() -> dict[str, Any] | None:
        t[0] += 0.2
        raw.put_json(f"{mine}/sensors", frame("acc2", t[0]))
        raw.put_json("sailfleet/@v1/boat/acc2/sensors", frame("acc2", t[0] + 1000.0))
        return _command_for(raw, f"{mine}/command", t[0])

    cmd = wait_for(command_of_next_frame, 15.0, "a command under the prefix")
    assert cmd is not None
    assert cmd["boat_id"] == "acc2"
    assert cmd["mode"] == "hold"  # no mission yet
    assert all(c["t"] < 1000.0 for c in _commands(raw, f"{mine}/command"))  # only frames under its prefix
    assert raw.received("sailfleet/@v1/boat/acc2/command") == []
    # A Mission from outside (put on the mission key, no corridor_m: 50 m) and the boat follows it.
    mission = {
        "v": 1,
        "boat_id": "acc2",
        "mission_id": "outside-1",
        "waypoints": [
            {"lat_deg": ORIGIN_LAT, "lon_deg": ORIGIN_LON},
            {"lat_deg": ORIGIN_LAT, "lon_deg": ORIGIN_LON + 0.01},
        ],
    }

    def following() -> bool:
        raw.put_json(f"{mine}/mission", mission)
        got = command_of_next_frame()
        return got is not None and got["mode"] == "follow"

    wait_for(following, 15.0, "follow mode after a Mission put from outside")
    replies = raw.get(f"{mine}/mission")
    assert len(replies) == 1
    assert replies[0][0]
    assert json.loads(replies[0][2])["mission_id"] == "outside-1"
    assert json.loads(replies[0][2])["corridor_m"] == 50.0
    assert raw.get("sailfleet/@v1/boat/acc2/mission", 0.5) == []
    assert boat.stop() == 0


def test_simulator_sensor_frames(
    router: RouterProcess, raw: RawClient, processes: Callable[..., ServiceProcess], scenario_file: Path
) -> None:
    prefix = "contract-sim"
    key = f"{prefix}/@v1/boat/acc1/sensors"
    raw.subscribe(key)
    raw.subscribe(f"{prefix}/@v1/ais/nmea/**")
    sim = processes(
        "services.sim", "--scenario", str(scenario_file), "--speed", "10", "--duration", "300", "--seed", "3",
        "--connect", router.endpoint, "--prefix", prefix,
    )  # fmt: skip
    wait_for(lambda: len(raw.received(key)) >= 3 or not sim.running, 20.0, "SensorFrames from the simulator")
    assert sim.running, sim.output()
    samples = raw.received(key)
    assert raw.alive(f"{prefix}/@v1/alive/sim/**"), "the simulator has no liveliness token"
    got_key, payload, encoding = samples[-1]
    assert got_key == key
    assert encoding.startswith("application/json")
    f = json.loads(payload)
    fields = {"boat_id", "t", "lat_deg", "lon_deg", "heading_deg", "wind_from_deg", "wind_speed_mps", "sog_mps",
              "cog_deg"}  # fmt: skip
    assert set(f) >= fields | {"v"}
    assert f["v"] == 1
    assert f["boat_id"] == "acc1"
    assert f["lat_deg"] == pytest.approx(ORIGIN_LAT, abs=0.01)
    assert f["lon_deg"] == pytest.approx(ORIGIN_LON, abs=0.01)
    assert 0.0 <= f["heading_deg"] < 360.0
    assert 0.0 <= f["cog_deg"] < 360.0
    assert 0.0 <= f["wind_from_deg"] < 360.0
    # The wind of the scenario blows from the North (0 deg), 5 m/s; a little noise may be added.
    assert min(f["wind_from_deg"], 360.0 - f["wind_from_deg"]) < 20.0
    assert f["wind_speed_mps"] == pytest.approx(5.0, abs=2.0)
    # The fleet boats have an MMSI: the simulator sends their AIS as raw NMEA text on ais/nmea/{source}.
    ais = f"{prefix}/@v1/ais/nmea/**"
    wait_for(lambda: raw.received(ais), 20.0, "AIS NMEA from the simulator")
    nmea_key, text, nmea_encoding = raw.received(ais)[0]
    assert nmea_key.startswith(f"{prefix}/@v1/ais/nmea/")
    assert nmea_encoding.startswith("text/plain")
    lines = text.decode("ascii").split()
    assert lines
    assert all(re.fullmatch(r"!AIVD[MO],.*\*[0-9A-F]{2}", line) for line in lines), lines
    assert sim.stop() == 0
