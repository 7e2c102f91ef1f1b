"""Encounter scenarios over real Zenoh: simulator + boats + traffic service, checked against the simulator's truth.

One simulation holds every encounter (deploy/scenarios/encounter_all.toml, 20 km apart): crossings from
starboard and from port ahead of us, two fleet boats on crossing lines, a vessel passing well clear, a
vessel heading straight for us on our line, one overtaking from astern. Run twice with the same seed:

- avoidance on: the boats obey the verdicts; no pair ever comes within its safety distance (truth);
- avoidance off: the boats ignore them (three advisory traffic services publish on ``traffic/advice``: the
  paper's Proposition 1 over the whole horizon, and 5 windows with k = 1 and k = 8 slices); every encounter
  but the clear one comes within the safety distance. The advisory
  verdicts measure the unnecessary-anchor rate (an anchor start where the truth shows no approach within the
  safety distance over the horizon, the boat sailing on).

Soundness in the loop, both runs: every verdict that said ``proven_safe`` for what the boat actually did
(any action when it obeys, ``normal`` when it ignores the verdicts) is checked against the truth over its
horizon: no approach within the safety distance.
"""

from __future__ import annotations

import collections
import json
import math
import signal
import threading
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pytest

from common.keys import KeySpace
from common.messages import EncounterEvent, SafetyVerdict, SimTruth, decode
from services.bus.base import Sample
from services.bus.zenoh_bus import ZenohBus, zenoh_config
from tests.integration.conftest import ROOT, RouterProcess, ServiceProcess, wait_for

SCENARIO = str(ROOT / "deploy" / "scenarios" / "encounter_all.toml")
SPEED = "30"
PREFIX = "enc"
MARGIN_M = 10.0  # the traffic service's default --margin-m
OWN_EXTENT_M = 3.0  # and --own-extent-m
# Traffic vessels: 20 m x 6 m split evenly around the antenna (services/sim/ais_out.py): hull radius hypot(10, 3).
VESSEL_SAFETY_M = math.hypot(10.0, 3.0) + OWN_EXTENT_M + MARGIN_M
BOAT_SAFETY_M = 2.0 * OWN_EXTENT_M + MARGIN_M
ENCOUNTERS = {"stbd": 228200101, "port": 228200102, "headon": 228200106, "astern": 228200107}
OUT = Path(__file__).resolve().parents[2] / "out" / "traffic"


@dataclass
class Run:
    """What a run recorded: the truth every simulated second and the verdicts by sender."""

    truth: list[SimTruth] = field(default_factory=list)
    verdicts: dict[str, list[SafetyVerdict]] = field(default_factory=lambda: collections.defaultdict(list))
    events: list[EncounterEvent] = field(default_factory=list)
    lock: threading.Lock = field(default_factory=threading.Lock)

    def arrays(self) -> tuple[np.ndarray, list[str], np.ndarray, list[int], np.ndarray]:
        truth = sorted(self.truth, key=lambda s: s.t)
        t = np.array([s.t for s in truth])
        boats = [b.boat_id for b in truth[0].boats]
        pos_b = np.array([[[b.x_m, b.y_m] for b in s.boats] for s in truth])
        vessels = [v.mmsi for v in truth[0].traffic]
        pos_v = np.array([[[v.x_m, v.y_m] for v in s.traffic] for s in truth])
        return t, boats, pos_b, vessels, pos_v


def _simulate(
    router: RouterProcess, start_service: Callable[..., ServiceProcess], *, obey: bool, traffic: list[list[str]]
) -> Run:
    keys = KeySpace(PREFIX)
    common = ["--connect", router.endpoint, "--prefix", PREFIX]
    run = Run()
    with ZenohBus.open(zenoh_config(connect=[router.endpoint]), wait_s=10.0) as bus:

        def on_truth(sample: Sample) -> None:
            truth = decode(SimTruth, sample.payload)
            with run.lock:
                run.truth.append(truth)

        def on_verdict(sender: str) -> Callable[[Sample], None]:
            def callback(sample: Sample) -> None:
                v = decode(SafetyVerdict, sample.payload)
                name = sender or sample.key.split("/")[-2]
                with run.lock:
                    run.verdicts[name].append(v)

            return callback

        def on_event(sample: Sample) -> None:
            event = decode(EncounterEvent, sample.payload)
            with run.lock:
                run.events.append(event)

        bus.subscribe(keys.truth(), on_truth)
        bus.subscribe(keys.all_encounters(), on_event)
        bus.subscribe(keys.all_boats("safety"), on_verdict("safety"))
        bus.subscribe(f"{keys.root}/traffic/advice/*/*", on_verdict(""))
        boat_args = ["--all-boats", "--scenario", SCENARIO, "--no-fsync", *common]
        if obey:
            # Obey every verdict; until the first one arrives, sail on (no verdict is not a threat).
            boat_args += ["--require-verdicts", "--stale-verdict-policy", "continue"]
        boats = start_service("services.boat", *boat_args)
        services = [start_service("services.traffic", *extra, *common) for extra in traffic]
        boats.wait_for_line("boat service up", timeout_s=30.0)
        for svc in services:
            svc.wait_for_line("traffic service .* up", timeout_s=30.0)
        sim = start_service("services.sim", "--scenario", SCENARIO, "--speed", SPEED, *common)
        assert sim.wait_exit(timeout_s=90.0) == 0, sim.output()
        wait_for(lambda: len(run.truth) >= 700, 10.0, "the truth of the whole run")
        for svc in services:
            assert svc.stop(signal.SIGINT) == 0, svc.output()
            assert "failed cycle" not in svc.output()
        boats.stop(signal.SIGINT)
    return run


def _min_distances(run: Run, t0: float, t1: float, boat: str) -> tuple[float, float]:
    """Closest approach of ``boat`` to any vessel and to any other boat in [t0, t1] (truth, metres)."""
    t, boats, pos_b, _, pos_v = run.arrays()
    k = (t >= t0) & (t <= t1)
    i = boats.index(boat)
    if not k.any():
        return math.inf, math.inf
    dv = np.hypot(*(pos_b[k, i, None, :] - pos_v[k]).transpose(2, 0, 1)).min(initial=math.inf)
    db = np.hypot(*(pos_b[k, i, None, :] - pos_b[k]).transpose(2, 0, 1))
    db[:, i] = math.inf
    return float(dv), float(db.min(initial=math.inf))


def _violations(run: Run, verdicts: list[SafetyVerdict], executed: Callable[[SafetyVerdict], bool]) -> list[str]:
    bad = []
    for v in verdicts:
        if v.proven_safe and executed(v):
            dv, db = _min_distances(run, v.t, v.t + v.horizon_s, v.boat_id)
            if dv < VESSEL_SAFETY_M or db < BOAT_SAFETY_M:
                bad.append(f"{v.boat_id} t={v.t:.0f} {v.action}: vessel {dv:.1f} m, boat {db:.1f} m")
    return bad


def _anchor_starts(verdicts: list[SafetyVerdict]) -> list[SafetyVerdict]:
    by: dict[str, list[SafetyVerdict]] = collections.defaultdict(list)
    for v in sorted(verdicts, key=lambda v: v.t):
        by[v.boat_id].append(v)
    out = []
    for seq in by.values():
        for n, v in enumerate(seq):
            if v.action != "normal" and (n == 0 or seq[n - 1].action == "normal"):
                out.append(v)
    return out


def _record(name: str, data: dict[str, object]) -> None:
    OUT.mkdir(parents=True, exist_ok=True)
    (OUT / f"{name}.json").write_text(json.dumps(data, indent=2, default=str))


@pytest.mark.slow
def test_with_avoidance_no_pair_comes_within_the_safety_distance(
    router: RouterProcess, start_service: Callable[..., ServiceProcess]
) -> None:
    run = _simulate(router, start_service, obey=True, traffic=[["--slices", "8"]])
    verdicts = run.verdicts["safety"]
    _, boats, _, _, _ = run.arrays()
    closest = {b: _min_distances(run, 0.0, math.inf, b) for b in boats}
    by_boat = collections.defaultdict(list)
    for v in verdicts:
        by_boat[v.boat_id].append(v.action)
    _record("avoidance_on", {"closest_m": closest, "actions": by_boat, "verdicts": len(verdicts)})
    for boat, (dv, db) in closest.items():
        assert dv >= VESSEL_SAFETY_M, f"{boat} came within {dv:.1f} m of a vessel"
        assert db >= BOAT_SAFETY_M, f"{boat} came within {db:.1f} m of another boat"
    # Every boat got a verdict every period (60 s of the 720 s run: about 11), from the one service.
    assert all(len(a) >= 9 for a in by_boat.values()), by_boat
    assert set(by_boat) == set(boats)
    # What the encounters asked for: way given to the crossings (a proven evasion is preferred to a proven
    # anchor, EngineParams.prefer_evasion), evasion for the vessels heading for us, the clear one left alone,
    # one fleet boat giving way to the other.
    for boat in ("stbd", "port"):
        assert {"anchor", "evade"} & set(by_boat[boat]), by_boat[boat]
    for boat in ("headon", "astern"):
        assert "evade" in by_boat[boat], by_boat[boat]
    assert set(by_boat["clear"]) == {"normal"}
    assert {"anchor", "evade"} & (set(by_boat["east"]) | set(by_boat["south"]))
    assert _violations(run, verdicts, lambda v: True) == []


@pytest.mark.slow
def test_without_avoidance_the_encounters_are_close_and_proofs_hold(
    router: RouterProcess, start_service: Callable[..., ServiceProcess]
) -> None:
    run = _simulate(
        router,
        start_service,
        obey=False,
        traffic=[
            ["--advisory", "--id", "paper", "--slices", "1", "--windows", "1"],
            ["--advisory", "--id", "k1", "--slices", "1"],
            ["--advisory", "--id", "k8", "--slices", "8"],
        ],
    )
    t, boats, _, _, _ = run.arrays()
    closest = {b: _min_distances(run, 0.0, math.inf, b) for b in boats}
    for boat in ENCOUNTERS:
        assert closest[boat][0] < VESSEL_SAFETY_M, f"{boat}: closest {closest[boat][0]:.1f} m, expected a close call"
    assert closest["east"][1] < BOAT_SAFETY_M
    assert closest["clear"][0] > 1000.0
    # Encounter events (docs/encounters.md): the simulator's CPA of each close call agrees with the truth
    # sampled every second (the events' segments can only find a closer point), and every traffic service
    # (each is shard 0 here) saw it too, from AIS and the statuses, as a near miss at worst.
    sim_events = {(e.a.id, e.b.id): e for e in run.events if e.source == "sim"}
    for boat, mmsi in ENCOUNTERS.items():
        e = sim_events[(boat, str(mmsi))]
        assert closest[boat][0] - 5.0 <= e.distance_m <= closest[boat][0] + 1e-6, (boat, e.distance_m)
        assert e.rank in {"collision", "near_miss"}, (boat, e.rank)
        seen = [x for x in run.events if x.source == "traffic" and (x.a.id, x.b.id) == (boat, str(mmsi))]
        assert seen, f"{boat}: no traffic encounter event"
        assert min(x.distance_m for x in seen) < 100.0, (boat, [x.distance_m for x in seen])
    assert not [e for e in run.events if e.source == "sim" and e.a.id == "clear"]
    rates: dict[str, dict[str, object]] = {}
    for k in ("paper", "k1", "k8"):
        verdicts = run.verdicts[k]
        assert verdicts, f"no advisory verdicts from {k}"
        # The boats sail on: only "normal" verdicts describe what they did.
        assert _violations(run, verdicts, lambda v: v.action == "normal") == [], k
        starts = _anchor_starts(verdicts)
        unnecessary = []
        for v in starts:
            dv, db = _min_distances(run, v.t, v.t + v.horizon_s, v.boat_id)  # truth after t_end is not known
            if dv >= VESSEL_SAFETY_M and db >= BOAT_SAFETY_M:
                unnecessary.append(v)
        rates[k] = {
            "anchor_starts": len(starts),
            "unnecessary": len(unnecessary),
            "rate": len(unnecessary) / len(starts) if starts else 0.0,
            "boats": sorted(v.boat_id for v in unnecessary),
            "run_end_s": float(t[-1]),
        }
    # Measured, not asserted (docs/traffic.md §5): each service's anchors last ten minutes, so the two
    # sequences of checks differ after the first anchor and the counts are not comparable check by check.
    events = [(e.source, e.a.id, e.b.id, e.rank, round(e.distance_m, 1)) for e in run.events]
    _record("avoidance_off", {"closest_m": closest, "unnecessary_anchors": rates, "encounter_events": events})
