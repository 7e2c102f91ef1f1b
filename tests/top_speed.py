"""Our boats' over-ground speed as the simulator's model and the boat node make it (docs/decisions.md §1.6).

The model (:mod:`common.sailboat`, sensor noise, gusts and wind shifts of :mod:`common.simcore`) and the boat node
(:class:`common.boat.node.BoatNode`: the paper's line follower with its tacks, the evade course, the virtual
anchor, the stale-verdict anchor, turns between legs and between verdicts) in lock step, as the fleet harness
runs them. Each boat gets a mission of three legs in random directions (some upwind: it tacks) and, at random
times, random verdicts (follow the line, evade on a random course, anchor, or none: the stale-verdict anchor),
so every actuator law and every switch between two of them is sailed from random starts.

Each second every boat's truth over-ground speed (hull speed plus the drift, :class:`common.messages.TruthBoat`
``sog_mps``) is taken with the wind the traffic engine would box it with (its latest status' wind, the boat's
own filtered measurement, docs/traffic.md §3.10) and with the true wind.

``python -m tests.top_speed`` measures many runs and prints the ratios by wind (the table of §1.6);
``python -m tests.top_speed --polar GUST WIND...`` the largest speed per sector of an evade course (§1.7).
"""

from __future__ import annotations

import math
import sys
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from common.boat.node import BoatNode, NodeConfig
from common.messages import ActuatorCommand, BoatStatus, SafetyVerdict, SensorFrame, SimTruth, decode
from common.scenario import Scenario, mission_from_scenario, parse_scenario
from common.simcore import CoreOptions, SimCore

REGION_M = 8000.0
LEG_M = 1500.0


@dataclass(frozen=True)
class Samples:
    """One row per boat and second: the engine's wind (the status'), the true wind, the truth over-ground
    speed, the node's mode, and the speed the boat's status reported (its SOG)."""

    wind_mps: np.ndarray
    true_wind_mps: np.ndarray
    sog_mps: np.ndarray
    mode: np.ndarray
    status_sog_mps: np.ndarray
    water_mps: np.ndarray  # truth speed through the water (the model's v)
    evade_age_s: np.ndarray  # seconds since the evade verdict in force began (nan: none in force)
    evade_off_wind_deg: np.ndarray  # its course's angle from where the wind comes from (nan: none)
    slow_at_verdict: np.ndarray  # the boat's status SOG was below 0.6 w when that evade verdict began
    course_err_deg: np.ndarray  # truth heading minus that verdict's course, degrees in [0, 180] (nan: none)
    episode: np.ndarray  # an id per (boat, evade verdict) (-1: none)
    # Per episode: the shorter turn from the status' heading at the verdict onto its course passes through
    # the direction the wind comes from (a tack).
    tack: dict[int, bool] = field(default_factory=dict)


def _scenario(rng: np.random.Generator, wind_from_deg: float, wind_mps: float, n: int, gust: float) -> str:
    out = [
        'name = "top_speed"',
        "origin = { lat_deg = 48.25, lon_deg = -4.95 }",
        "duration_s = 4000.0",
        "sensor_rate_hz = 2.0",
        "seed = 5",
        "",
        "[wind]",
        f"from_deg = {wind_from_deg}",
        f"speed_mps = {wind_mps}",
        f"gust_sigma_mps = {gust * wind_mps:.4f}",
        "gust_tau_s = 30.0",
        "direction_sigma_deg = 3.0",
        "direction_tau_s = 300.0",
        "",
        "[noise]",
        "gps_sigma_m = 1.0",
        "compass_sigma_deg = 1.0",
        "vane_sigma_deg = 2.0",
    ]
    for i in range(n):
        x, y = i * REGION_M, 0.0
        wps = [(x, y)]
        course = float(rng.uniform(0.0, 2.0 * math.pi))
        for _ in range(3):
            x, y = x + LEG_M * math.sin(course), y + LEG_M * math.cos(course)
            wps.append((x, y))
            course += float(rng.uniform(math.pi / 4, 3 * math.pi / 4)) * (1 if rng.random() < 0.5 else -1)
        side = float(rng.uniform(-200.0, 200.0))
        px, py = wps[0][0] + side, wps[0][1] + float(rng.uniform(-200.0, 200.0))
        points = ", ".join(f"{{ east_m = {a:.1f}, north_m = {b:.1f} }}" for a, b in wps)
        out += [
            "",
            "[[boats]]",
            f'id = "s{i}"',
            f"mmsi = {227970000 + i}",
            f"start = {{ at = {{ east_m = {px:.1f}, north_m = {py:.1f} }}, "
            f"heading_deg = {float(rng.uniform(0.0, 360.0)):.1f}, "
            f"speed_mps = {min(20.0, float(rng.uniform(0.0, 1.0)) * wind_mps):.2f} }}",
            f"waypoints = [{points}]",
            "corridor_m = 50.0",
        ]
    return "\n".join(out) + "\n"


def _verdict(boat_id: str, t: float, action: str, course_deg: float | None) -> SafetyVerdict:
    return SafetyVerdict(
        boat_id=boat_id,
        t=t,
        horizon_s=600.0,
        proven_safe=True,
        action=action,
        anchor_until=t + 600.0 if action == "anchor" else None,
        evade_course_deg=course_deg,
        threats=(),
        valid_until=t + 150.0,
    )


def _through_wind(heading_deg: float, course_deg: float, wind_from_deg: float) -> bool:
    turn = (course_deg - heading_deg + 180.0) % 360.0 - 180.0  # the shorter turn, signed
    to_wind = (wind_from_deg - heading_deg + 180.0) % 360.0 - 180.0
    return (0.0 < to_wind < turn) or (turn < to_wind < 0.0)


def verdict_nodes(scenario: Scenario, ids: Sequence[str]) -> dict[str, BoatNode]:
    """A boat node per id of ``scenario`` that needs verdicts (stale-verdict policy) and reports every second."""
    nodes = {}
    for b in ids:
        mission, mmsi = mission_from_scenario(scenario, b)
        nodes[b] = BoatNode(NodeConfig(boat_id=b, mmsi=mmsi, require_verdicts=True, status_period_s=1.0), mission)
    return nodes


def simulate(
    seed: int, wind_from_deg: float, wind_mps: float, n: int = 8, duration_s: float = 600.0, gust: float = 0.04
) -> Samples:
    """``n`` boats for ``duration_s`` in a mean wind ``wind_mps`` (gusts of sigma ``gust`` x the wind): see the
    module docstring. Verdicts switch every 20-150 s (a verdict switching course mid-way, from the anchor to the
    line, ...); a boat without a verdict for a while anchors by its stale-verdict policy."""
    rng = np.random.default_rng(seed)
    scenario = parse_scenario(_scenario(rng, wind_from_deg, wind_mps, n, gust), source="top_speed")
    core = SimCore(scenario, seed=seed, options=CoreOptions(speed=1.0, encounters=None))
    ids = [f"s{i}" for i in range(n)]
    nodes = verdict_nodes(scenario, ids)
    # Per boat: the next switch time and the verdict in force (action, course), re-sent every 60 s.
    switch = {b: float(rng.uniform(0.0, 60.0)) for b in ids}
    current: dict[str, tuple[str, float | None] | None] = dict.fromkeys(ids)
    sent = dict.fromkeys(ids, -math.inf)
    statuses: dict[str, BoatStatus] = {}
    rows: list[tuple[float, float, float, str, float, float, float, float, bool, float, int]] = []
    evade_since: dict[str, tuple[float, float, bool, float, int] | None] = dict.fromkeys(ids)
    episodes = 0
    tack: dict[int, bool] = {}
    while core.t_s < duration_s:
        out = core.tick(wall_s=core.t_s)
        t = out.t_s
        for boat_id, payload in out.sensors:
            f = decode(SensorFrame, payload)
            node = nodes[boat_id]
            for r in (node.on_sensors(f, t), node.tick(t)):
                if r.command is not None:
                    command: ActuatorCommand = r.command
                    core.on_command(boat_id, command.__pydantic_serializer__.to_json(command), wall_s=t)
                if r.status is not None:
                    statuses[boat_id] = r.status
        for b in ids:
            if t >= switch[b]:
                u = rng.random()
                if u < 0.4:
                    current[b] = ("normal", None)
                elif u < 0.75:
                    current[b] = ("evade", float(rng.uniform(0.0, 360.0)))
                elif u < 0.9:
                    current[b] = ("anchor", None)
                else:
                    current[b] = None  # no more verdicts: the stale-verdict anchor after valid_until
                switch[b] = t + float(rng.uniform(20.0, 150.0))
                sent[b] = -math.inf
                c = current[b]
                st = statuses.get(b)
                if c is not None and c[0] == "evade" and st is not None and st.wind_from_deg is not None:
                    assert c[1] is not None
                    assert st.wind_speed_mps is not None
                    off = abs((c[1] - st.wind_from_deg + 180.0) % 360.0 - 180.0)
                    evade_since[b] = (t, off, st.sog_mps < 0.6 * st.wind_speed_mps, c[1], episodes)
                    tack[episodes] = _through_wind(st.heading_deg, c[1], st.wind_from_deg)
                    episodes += 1
                else:
                    evade_since[b] = None
            c = current[b]
            if c is not None and t - sent[b] >= 60.0:
                nodes[b].on_verdict(_verdict(b, t, c[0], c[1]), t)
                sent[b] = t
        if out.truth is not None and t >= 1.0:
            truth = decode(SimTruth, out.truth)
            for tb in truth.boats:
                st = statuses.get(tb.boat_id)
                if st is None or st.wind_speed_mps is None:
                    continue
                ev = evade_since[tb.boat_id]
                if ev is None:
                    since, off, slow, err, ep = math.nan, math.nan, False, math.nan, -1
                else:
                    since, off, slow, ep = t - ev[0], ev[1], ev[2], ev[4]
                    err = abs((tb.heading_deg - ev[3] + 180.0) % 360.0 - 180.0)
                rows.append(
                    (
                        st.wind_speed_mps,
                        truth.wind_speed_mps,
                        tb.sog_mps,
                        st.mode,
                        st.sog_mps,
                        tb.speed_mps,
                        since,
                        off,
                        slow,
                        err,
                        ep,
                    )
                )
    cols = list(zip(*rows, strict=True))
    return Samples(
        wind_mps=np.array(cols[0], dtype=np.float64),
        true_wind_mps=np.array(cols[1], dtype=np.float64),
        sog_mps=np.array(cols[2], dtype=np.float64),
        mode=np.array(cols[3]),
        status_sog_mps=np.array(cols[4], dtype=np.float64),
        water_mps=np.array(cols[5], dtype=np.float64),
        evade_age_s=np.array(cols[6], dtype=np.float64),
        evade_off_wind_deg=np.array(cols[7], dtype=np.float64),
        slow_at_verdict=np.array(cols[8], dtype=bool),
        course_err_deg=np.array(cols[9], dtype=np.float64),
        episode=np.array(cols[10], dtype=np.int64),
        tack=tack,
    )


def turn_needed_s(s: Samples, floor_per_wind: float = 0.6, heading_deg: float = 10.0) -> list[tuple[float, bool]]:
    """Per evade verdict on a course at least 65 deg off the wind: the turn time the evade model needs (the age
    of its last sample off the model: heading beyond ``heading_deg`` of the course, or slower through the water
    than ``floor_per_wind`` w), and whether the boat was slower than 0.6 w at the verdict (``turn_from_rest_s``
    applies). A verdict cut off before the boat is on course counts its length (a lower bound)."""
    out = []
    for ep in np.unique(s.episode[s.episode >= 0]):
        m = s.episode == ep
        if s.evade_off_wind_deg[m][0] < 65.0:
            continue
        bad = (s.course_err_deg[m] > heading_deg) | (s.water_mps[m] < floor_per_wind * s.wind_mps[m])
        out.append((float(s.evade_age_s[m][bad].max()) if bad.any() else 0.0, bool(s.slow_at_verdict[m][0])))
    return out


def polar_factors(samples: list[Samples], boat_speed_abs_mps: float = 1.0) -> list[tuple[float, int]]:
    """Per 15 deg sector of an evade verdict's course off the wind (its status' wind at the verdict, 12 sectors
    from 0-15 deg): the largest ``(max(SOG, speed through the water) - boat_speed_abs_mps) / w`` (w the status'
    wind) over every sample ``turn_s`` (35 s) after the verdict, ``turn_from_rest_s`` (50 s) for a boat slower
    than 0.6 w then, whatever its heading, and the sample count (docs/decisions.md §1.7; -inf: no sample)."""
    out: list[tuple[float, int]] = [(-math.inf, 0)] * 12
    for s in samples:
        past = (s.evade_age_s >= np.where(s.slow_at_verdict, 50.0, 35.0)) & ~np.isnan(s.evade_off_wind_deg)
        sector = np.minimum((s.evade_off_wind_deg[past] // 15.0).astype(int), 11)
        need = (np.maximum(s.sog_mps[past], s.water_mps[past]) - boat_speed_abs_mps) / s.wind_mps[past]
        for i in range(12):
            q = sector == i
            if q.any():
                out[i] = (max(out[i][0], float(need[q].max())), out[i][1] + int(q.sum()))
    return out


def _polar_main(argv: list[str]) -> None:
    """``--polar GUST WIND...``: :func:`polar_factors` over 6 runs per wind (seeds 500-505), one row."""
    gust = float(argv[0]) if argv else 0.1
    winds = [float(a) for a in argv[1:]] or [0.5, 1.0, 2.0, 3.0, 5.0, 7.0, 10.0, 15.0, 20.0, 25.0]
    acc: list[Samples] = []
    for w in winds:
        for k in range(6):
            print(f"[top_speed] polar: wind {w:g} m/s, run {k + 1}/6 ...", file=sys.stderr, flush=True)
            acc.append(simulate(500 + k, float(np.random.default_rng(k + 7).uniform(0, 360)), w, n=8, gust=gust))
    print("| off the wind | " + " | ".join(f"{15 * i}-{15 * i + 15} deg" for i in range(12)) + " |")
    print("|---" * 13 + "|")
    print("| (v - 1.0) / w (n) | " + " | ".join(f"{f:.2f} ({n})" for f, n in polar_factors(acc)) + " |")


def _main(argv: list[str]) -> None:
    """Many runs per wind; prints, per mean wind, the largest truth SOG over the engine's wind and over the
    true wind, and the slowest speed through the water on an evade course (at least 65 deg off the wind)
    ``turn_s`` after its verdict (``turn_from_rest_s`` for a boat slower than 0.6 w then), with progress on
    stderr. ``argv``: the gust sigma (a fraction of the wind), then the winds."""
    gust = float(argv[0]) if argv else 0.04
    winds = [float(a) for a in argv[1:]] or [0.5, 1.0, 2.0, 3.0, 5.0, 7.0, 10.0, 15.0, 20.0, 25.0]
    runs = 4
    print(f"gust sigma {gust:g} x wind; {runs} runs x 8 boats x 600 s per wind")
    print(
        "| mean wind m/s | samples | max SOG m/s | max SOG / engine w | max SOG / true w | min evade v / w (n) "
        "| turn needed under way / from slow s |"
    )
    print("|---|---|---|---|---|---|---|")
    for w in winds:
        acc: list[Samples] = []
        for k in range(runs):
            print(f"[top_speed] wind {w:g} m/s, run {k + 1}/{runs} ...", file=sys.stderr, flush=True)
            psi = float(np.random.default_rng(k).uniform(0, 360))
            acc.append(simulate(100 + k, psi, w, n=8, duration_s=600.0, gust=gust))
        ws = np.concatenate([s.wind_mps for s in acc])
        tw = np.concatenate([s.true_wind_mps for s in acc])
        sog = np.concatenate([s.sog_mps for s in acc])
        water = np.concatenate([s.water_mps for s in acc])
        age = np.concatenate([s.evade_age_s for s in acc])
        off = np.concatenate([s.evade_off_wind_deg for s in acc])
        slow = np.concatenate([s.slow_at_verdict for s in acc])
        on = (off >= 65.0) & (age >= np.where(slow, 50.0, 35.0))
        turns = [turn_needed_s(x) for x in acc]
        way = max((t for tt in turns for t, sl in tt if not sl), default=0.0)
        rest = max((t for tt in turns for t, sl in tt if sl), default=0.0)
        floor = f"{(water[on] / ws[on]).min():.3f} ({int(on.sum())})" if on.any() else "-"
        print(
            f"| {w:g} | {sog.size} | {sog.max():.2f} | {(sog / ws).max():.3f} | {(sog / tw).max():.3f} | {floor} "
            f"| {way:.0f} / {rest:.0f} |",
            flush=True,
        )


if __name__ == "__main__":
    if sys.argv[1:2] == ["--polar"]:
        _polar_main(sys.argv[2:])
    else:
        _main(sys.argv[1:])
