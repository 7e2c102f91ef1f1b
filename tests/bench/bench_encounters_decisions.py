"""How much the traffic service's decisions cost the boats: the encounter benchmark of issue 14 §1.

``python -m tests.bench bench_encounters_decisions``. One simulation holds every encounter
(deploy/scenarios/encounter_bench.toml, written by :func:`scenario_toml`; each encounter in its own region
20 km wide), sailed three times in the offline fleet harness (common.fleet_harness, no Zenoh) with the
same seed:

- **no traffic service**: the boats follow their lines (the ships still sail; they do not touch the boats
  in the model). This is the baseline of every row: the time each boat takes to finish its line.
- **obeyed**: the traffic service's verdicts are obeyed (stale-verdict policy: anchor). Measured: collisions
  (the truth within the safety distance, must be 0), proven-safe verdicts the truth violates (0), closest
  approach, delay (finish time minus the baseline's), anchors and evasions given (starts).
- **advisory**: the verdicts are computed but not obeyed (``verdicts_obeyed=False``): the boats keep their
  lines. An anchor or evasion given to a boat in the obeyed run is **unnecessary** when this run's closest
  approach of that boat stays above the safety distance: keeping the line would have been safe.

Speeds are our boats' (about 2.5 m/s on a beam reach in the scenario's 2.5 m/s northerly) against ships at
5-10 m/s; each ship is aimed at the point of the boat's line the boat reaches at about t = 280 s (plus an
offset for the near misses by design), so the ships are about 2 km away at the start, within one horizon.
Targets (reported, not tuned to): unnecessary anchors or evasions <= 10 % of those given, median delay per
encounter <= 120 s.
"""

from __future__ import annotations

import dataclasses
import json
import math
import statistics
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from common.fleet_harness import FleetRun, run_fleet
from common.scenario import Scenario, parse_scenario
from common.traffic import EngineParams
from tests.bench.harness import Row

__all__ = ["ENCOUNTERS", "Outcome", "measure", "run", "scenario_toml"]

SCENARIO = Path(__file__).resolve().parents[2] / "deploy" / "scenarios" / "encounter_bench.toml"
REGION_M = 20_000.0
LINE_M = 1500.0
MEET_M = 700.0  # where on the line the ships are aimed
BOAT_MPS = 2.5  # nominal boat speed for aiming (measured about 2.5 m/s on this beam reach)
MEET_S = MEET_M / BOAT_MPS
DURATION_S = 1300.0
SEED = 7
SHIP_BASE_MMSI = 228300000
BOAT_BASE_MMSI = 227950000

# A ship: (compass course deg, speed m/s, aim offset east m, aim offset north m, aim time s) relative to the
# meeting point and time; length 20 m x 6 m unless said (the simulator's default hull).
Ship = tuple[float, float, float, float, float]
# A fleet boat besides the region's own: (start east, start north, end east, end north) relative to the region.
Boat = tuple[float, float, float, float]


@dataclass(frozen=True)
class Encounter:
    name: str
    what: str
    ships: tuple[Ship, ...] = ()
    more_boats: tuple[Boat, ...] = ()


def _random_ships(seed: int, n: int) -> tuple[Ship, ...]:
    rng = np.random.default_rng(seed)
    ships = []
    for _ in range(n):
        along = float(rng.uniform(-500.0, 600.0))  # aim point along our line, from the meeting point
        ships.append(
            (
                float(round(rng.uniform(0.0, 360.0), 1)),
                float(round(rng.uniform(5.0, 10.0), 2)),
                round(along, 1),
                float(round(rng.uniform(-300.0, 300.0), 1)),
                round(MEET_S + along / BOAT_MPS + float(rng.uniform(-60.0, 60.0)), 1),
            )
        )
    return tuple(ships)


ENCOUNTERS: tuple[Encounter, ...] = (
    Encounter("headon", "a ship on our line, head-on, 6 m/s", ((270.0, 6.0, 0.0, 0.0, MEET_S),)),
    Encounter("headon_200m", "head-on, passing 200 m to starboard, 6 m/s", ((270.0, 6.0, 0.0, -200.0, MEET_S),)),
    Encounter("stbd_90", "crossing from starboard at 90 deg, 8 m/s", ((0.0, 8.0, 0.0, 0.0, MEET_S),)),
    Encounter("port_90", "crossing from port at 90 deg, 8 m/s", ((180.0, 8.0, 0.0, 0.0, MEET_S),)),
    Encounter(
        "stbd_45", "crossing from starboard ahead (45 deg off the bow), 7 m/s", ((315.0, 7.0, 0.0, 0.0, MEET_S),)
    ),
    Encounter(
        "port_135",
        "crossing from port abaft the beam (135 deg off the bow), 10 m/s",
        ((135.0, 10.0, 0.0, 0.0, MEET_S),),
    ),
    Encounter(
        "stbd_ahead_500m",
        "crossing from starboard, passing 500 m ahead of us, 8 m/s",
        ((0.0, 8.0, 0.0, 0.0, MEET_S - 500.0 / BOAT_MPS),),
    ),
    Encounter(
        "overtaken", "a 10 m/s ship overtaking us from astern, 15 m off our line", ((90.0, 10.0, 0.0, -15.0, MEET_S),)
    ),
    Encounter("overtaking", "we overtake a 1 m/s vessel on our line", ((90.0, 1.0, 0.0, 0.0, MEET_S),)),
    Encounter(
        "two_ships",
        "head-on (6 m/s) and crossing from starboard (8 m/s) 60 s later",
        ((270.0, 6.0, 0.0, 0.0, MEET_S), (0.0, 8.0, 150.0, 0.0, MEET_S + 60.0)),
    ),
    Encounter(
        "three_ships",
        "from starboard at 60 deg (7 m/s), from port at 120 deg (9 m/s), head-on 100 m off (5 m/s)",
        (
            (330.0, 7.0, 0.0, 0.0, MEET_S),
            (210.0, 9.0, 100.0, 0.0, MEET_S + 40.0),
            (270.0, 5.0, -100.0, 100.0, MEET_S - 40.0),
        ),
    ),
    Encounter(
        "fleet_cross",
        "a fleet boat running South across our line",
        more_boats=((MEET_M, MEET_M * 1.05, MEET_M, -800.0),),
    ),
    Encounter(
        "fleet_headon",
        "a fleet boat on our line the other way",
        more_boats=((2 * MEET_M, 0.0, 2 * MEET_M - LINE_M, 0.0),),
    ),
    Encounter("random", "five ships at 5-10 m/s on random courses near our line (seed 14)", _random_ships(14, 5)),
)


def scenario_toml() -> str:
    """deploy/scenarios/encounter_bench.toml: every encounter of :data:`ENCOUNTERS`, one region each."""
    out = [
        "# The encounter benchmark (tests/bench/bench_encounters_decisions.py writes this file: scenario_toml()).",
        "# Every encounter in its own region 20 km wide; our boats sail East on a beam reach (about 2.5 m/s),",
        "# each ship is aimed at the point of the line the boat reaches at about t = 280 s.",
        'name = "encounter_bench"',
        'description = "the encounter benchmark: head-on, crossings at several angles, overtaking, two and three '
        'ships, fleet boats, random traffic"',
        "origin = { lat_deg = 48.25, lon_deg = -4.95 }",
        f"duration_s = {DURATION_S}",
        "sensor_rate_hz = 2.0",
        f"seed = {SEED}",
        "",
        "[wind]",
        "from_deg = 0.0            # a northerly: lines East are beam reaches",
        "speed_mps = 2.5",
        "gust_sigma_mps = 0.1",
        "gust_tau_s = 30.0",
        "direction_sigma_deg = 1.0",
        "direction_tau_s = 600.0",
        "",
        "[noise]",
        "gps_sigma_m = 1.0",
        "compass_sigma_deg = 1.0",
        "vane_sigma_deg = 2.0",
        "",
        "[ais]",
        "fleet_position_period_s = 30.0",
        "fleet_static_period_s = 60.0",
        "traffic_position_period_s = 10.0",
        "traffic_static_period_s = 60.0",
    ]
    boat_n = ship_n = 0

    def boat(boat_id: str, x0: float, y0: float, x1: float, y1: float) -> None:
        nonlocal boat_n
        boat_n += 1
        heading = math.degrees(math.atan2(x1 - x0, y1 - y0)) % 360.0
        out.extend(
            [
                "",
                "[[boats]]",
                f'id = "{boat_id}"',
                f"mmsi = {BOAT_BASE_MMSI + boat_n}",
                f"start = {{ at = {{ east_m = {x0:.1f}, north_m = {y0:.1f} }}, heading_deg = {heading:.1f}, "
                f"speed_mps = {BOAT_MPS} }}",
                f"waypoints = [{{ east_m = {x0:.1f}, north_m = {y0:.1f} }}, "
                f"{{ east_m = {x1:.1f}, north_m = {y1:.1f} }}]",
                "corridor_m = 50.0",
            ]
        )

    for k, enc in enumerate(ENCOUNTERS):
        x = k * REGION_M
        boat(enc.name, x, 0.0, x + LINE_M, 0.0)
        for j, (bx0, by0, bx1, by1) in enumerate(enc.more_boats):
            boat(f"{enc.name}_{j + 2}", x + bx0, by0, x + bx1, by1)
        for j, (cog, sog, dx, dy, t_aim) in enumerate(enc.ships):
            ship_n += 1
            ax, ay = x + MEET_M + dx, dy
            c = math.radians(cog)
            sx, sy = ax - sog * t_aim * math.sin(c), ay - sog * t_aim * math.cos(c)
            out.extend(
                [
                    "",
                    "[[traffic]]",
                    f"mmsi = {SHIP_BASE_MMSI + ship_n}",
                    f'name = "{enc.name.upper()} {j + 1}"',
                    f"start = {{ east_m = {sx:.1f}, north_m = {sy:.1f} }}",
                    f"cog_deg = {cog}",
                    f"sog_mps = {sog}",
                    'ais_class = "A"',
                    "length_m = 20.0",
                    "beam_m = 6.0",
                ]
            )
    return "\n".join(out) + "\n"


def load() -> Scenario:
    return parse_scenario(SCENARIO.read_text(), source=str(SCENARIO))


@dataclass(frozen=True)
class Outcome:
    """One encounter's numbers (distances in m, times in s); ``delay_s`` is inf when a boat did not finish."""

    name: str
    boats: tuple[str, ...]
    collisions: int
    violations: int
    closest_m: float
    closest_to: str
    safety_m: float
    advisory_closest_m: float
    finish_s: float
    baseline_finish_s: float
    delay_s: float
    anchors: int
    evasions: int
    unnecessary: int


def _finish(run: FleetRun, boat_id: str) -> float:
    return run.done_t_s.get(boat_id, math.inf)


def measure(
    scenario: Scenario, progress: Callable[[str], None], params: EngineParams | None = None
) -> tuple[list[Outcome], dict[str, FleetRun], dict[str, float]]:
    """The three runs of the module docstring and each encounter's :class:`Outcome`; also the wall times.
    ``params``: the engine's (default ``EngineParams()``; the advisory run gets ``verdicts_obeyed=False``)."""
    runs: dict[str, FleetRun] = {}
    wall: dict[str, float] = {}
    for name, kwargs in (
        ("baseline", {"traffic": False}),
        ("obeyed", {"traffic": True}),
        ("advisory", {"traffic": True, "obey": False}),
    ):
        progress(f"{name} run ...")
        start = time.perf_counter()
        runs[name] = run_fleet(scenario, seed=SEED, duration_s=DURATION_S, params=params, **kwargs)  # type: ignore[arg-type]
        wall[name] = time.perf_counter() - start
        progress(f"{name} run: {runs[name].t_end_s:.0f} s simulated in {wall[name]:.1f} s")
    base, obeyed, advisory = runs["baseline"], runs["obeyed"], runs["advisory"]
    outcomes = []
    for enc in ENCOUNTERS:
        boats = (enc.name, *(f"{enc.name}_{j + 2}" for j in range(len(enc.more_boats))))
        near = min((obeyed.closest[b] for b in boats), key=lambda c: c.distance_m - c.safety_m)
        anchors = evasions = unnecessary = 0
        for b in boats:
            starts = obeyed.starts.get(b, [])
            anchors += sum(1 for _, a in starts if a == "anchor")
            evasions += sum(1 for _, a in starts if a == "evade")
            adv = advisory.closest[b]
            if adv.distance_m >= adv.safety_m:
                unnecessary += len(starts)
        delays = [_finish(obeyed, b) - _finish(base, b) for b in boats]
        outcomes.append(
            Outcome(
                name=enc.name,
                boats=boats,
                collisions=sum(1 for b in boats if obeyed.closest[b].distance_m < obeyed.closest[b].safety_m),
                violations=sum(1 for c in obeyed.violations if c.boat_id in boats)
                + sum(1 for c in advisory.violations if c.boat_id in boats and c.action == "normal"),
                closest_m=near.distance_m,
                closest_to=near.to,
                safety_m=near.safety_m,
                advisory_closest_m=min(advisory.closest[b].distance_m for b in boats),
                finish_s=max(_finish(obeyed, b) for b in boats),
                baseline_finish_s=max(_finish(base, b) for b in boats),
                delay_s=max(delays),
                anchors=anchors,
                evasions=evasions,
                unnecessary=unnecessary,
            )
        )
    return outcomes, runs, wall


def table(outcomes: list[Outcome]) -> str:
    """The per-encounter outcomes as a Markdown table (docs/decisions.md)."""
    lines = [
        "| encounter | collisions | violated | closest m (safety) | advisory closest m | finish s | no-traffic s "
        "| delay s | anchors | evasions | unnecessary |",
        "|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for o in outcomes:
        lines.append(
            f"| {o.name} | {o.collisions} | {o.violations} | {o.closest_m:.0f} ({o.safety_m:.1f}, {o.closest_to}) "
            f"| {o.advisory_closest_m:.0f} | {o.finish_s:.0f} | {o.baseline_finish_s:.0f} | {o.delay_s:.0f} "
            f"| {o.anchors} | {o.evasions} | {o.unnecessary} |"
        )
    return "\n".join(lines)


def rows(outcomes: list[Outcome], runs: dict[str, FleetRun]) -> list[Row]:
    given = sum(o.anchors + o.evasions for o in outcomes)
    unnecessary = sum(o.unnecessary for o in outcomes)
    delays = [o.delay_s for o in outcomes]
    median_delay = statistics.median(delays)
    collisions_advisory = sum(1 for c in runs["advisory"].closest.values() if c.distance_m < c.safety_m)
    checked = sum(1 for c in runs["obeyed"].checks if c.proven_safe)
    out = [
        Row(
            name=f"encounter bench: median finish time of {len(outcomes)} encounters (delay = value - baseline)",
            value=statistics.median(o.finish_s for o in outcomes),
            unit="s",
            baseline_name="same, no traffic service",
            baseline_value=statistics.median(o.baseline_finish_s for o in outcomes),
            higher_is_better=False,
            target=f"median delay <= 120 s (is {median_delay:.0f} s)",
            target_met=median_delay <= 120.0,
        ),
        Row(
            name="encounter bench: unnecessary anchors + evasions (advisory run keeps the safety distance)",
            value=float(unnecessary),
            unit="count",
            baseline_name="anchors + evasions given",
            baseline_value=float(given),
            higher_is_better=False,
            target=f"<= 10 % of given (is {100.0 * unnecessary / given if given else 0.0:.1f} %)",
            target_met=unnecessary <= 0.1 * given,
        ),
        Row(
            name="encounter bench: boats within the safety distance (collisions), verdicts obeyed",
            value=float(sum(o.collisions for o in outcomes)),
            unit="boats",
            baseline_name="same, verdicts not obeyed",
            baseline_value=float(collisions_advisory),
            higher_is_better=False,
            target="0",
            target_met=sum(o.collisions for o in outcomes) == 0,
        ),
        Row(
            name="encounter bench: proven-safe verdicts violated by the truth",
            value=float(sum(o.violations for o in outcomes)),
            unit="verdicts",
            baseline_name="proven-safe verdicts checked (obeyed run)",
            baseline_value=float(checked),
            higher_is_better=False,
            target="0",
            target_met=sum(o.violations for o in outcomes) == 0,
        ),
    ]
    done = sum(1 for o in outcomes if math.isfinite(o.finish_s))
    out.append(
        Row(
            name=f"encounter bench: encounters whose boats all finished by t = {DURATION_S:.0f} s",
            value=float(done),
            unit="encounters",
            baseline_name="encounters",
            baseline_value=float(len(outcomes)),
            higher_is_better=True,
            target=f"all (overtaking: docs/decisions.md §1.2, §1.5; not done: "
            f"{', '.join(o.name for o in outcomes if not math.isfinite(o.finish_s)) or 'none'})",
            target_met=done == len(outcomes),
        )
    )
    for o in outcomes:
        out.append(
            Row(
                name=(
                    f"encounter {o.name}: finish time ({o.anchors} anchors, {o.evasions} evasions, "
                    f"{o.unnecessary} unnecessary; closest {o.closest_m:.0f} m, kept line {o.advisory_closest_m:.0f} m)"
                ),
                value=o.finish_s,
                unit="s",
                baseline_name="no traffic service",
                baseline_value=o.baseline_finish_s,
                higher_is_better=False,
                target="delay <= 120 s",
                target_met=o.delay_s <= 120.0,
            )
        )
    return out


def run(progress: Callable[[str], None]) -> list[Row]:
    outcomes, runs, _ = measure(load(), progress)
    return rows(outcomes, runs)


if __name__ == "__main__":
    # ``python -m tests.bench.bench_encounters_decisions [--write-scenario]``: the Markdown table of
    # docs/decisions.md; --write-scenario regenerates deploy/scenarios/encounter_bench.toml first.
    # --set NAME=true|false|NUMBER: an engine option, an integer kept one (e.g. --set lift_anchor_early=false).
    if "--write-scenario" in sys.argv:
        SCENARIO.write_text(scenario_toml())

    def _value(text: str) -> object:
        if text.lower() in {"true", "false"}:
            return text.lower() == "true"
        return int(text) if text.lstrip("-").isdigit() else float(text)

    options: dict[str, object] = {
        k: _value(v)
        for flag, arg in zip(sys.argv, sys.argv[1:], strict=False)
        if flag == "--set"
        for k, v in [arg.split("=", 1)]
    }
    params = dataclasses.replace(EngineParams(), **options) if options else None  # type: ignore[arg-type]
    results, fleet_runs, walls = measure(load(), lambda m: print(m, file=sys.stderr, flush=True), params)
    print(table(results))
    print("wall s: " + ", ".join(f"{k} {v:.1f}" for k, v in walls.items()))
    # Every verdict against the truth, and the anchor/evasion starts, for a closer look.
    dump = {
        name: {
            "checks": [dataclasses.asdict(c) for c in r.checks],
            "starts": r.starts,
            "done_t_s": r.done_t_s,
            "closest": {b: dataclasses.asdict(c) for b, c in r.closest.items()},
        }
        for name, r in fleet_runs.items()
    }
    Path("out").mkdir(exist_ok=True)
    Path("out/encounter_bench.json").write_text(json.dumps(dump, indent=1, default=str))
    print("verdicts: out/encounter_bench.json")
