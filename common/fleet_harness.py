"""The whole fleet in one process, without a bus: simulator core, boat nodes and traffic engine in lock step.

The services' pure parts (:class:`common.simcore.SimCore`, :class:`common.boat.node.BoatNode`,
:class:`common.traffic.TrafficEngine`) wired the way the Zenoh services wire them, on one simulated
clock and as fast as the CPU allows: messages are encoded and decoded exactly as on the wire (the schema and
its validation are in the loop), but nothing is lost, late or reordered. What it is for:

- a deterministic, fast closed loop of the traffic service's decisions (the demo scenario's 25 minutes in
  about 20 seconds), for tests and for tuning (:func:`run_fleet`);
- soundness in the loop: every ``proven_safe`` verdict is checked against the simulator's truth over its
  horizon (:attr:`FleetRun.violations`), and every anchor against it (:attr:`FleetRun.unnecessary_anchors`).

Time: the simulator's ``t`` (seconds from the start) is every node's clock as well (``now_s``), so the boats'
wall-clock timeouts become simulated seconds; the traffic engine cycles every ``period_s`` of it.
"""

from __future__ import annotations

import dataclasses
import heapq
import itertools
import random
from collections.abc import Callable
from dataclasses import dataclass, field

from common.ais.boxes import BoxParams, contact_extent_m
from common.ais.contacts import Contact
from common.ais.encode import VesselIdentity, ais_dimensions
from common.approaches import Closest, EncounterBoard, VerdictCheck, check_verdict, closest_approach
from common.boat.node import BoatNode, NodeConfig
from common.messages import ActuatorCommand, BoatStatus, SafetyVerdict, SensorFrame, SimTruth, decode
from common.scenario import Scenario, TrafficSpec, mission_from_scenario
from common.simcore import CoreOptions, SimCore
from common.traffic import CycleResult, EngineParams, TrafficEngine

__all__ = ["FleetRun", "run_fleet"]


@dataclass
class FleetRun:
    """What :func:`run_fleet` saw. Distances in metres, times in simulated seconds."""

    t_end_s: float = 0.0
    legs_done: dict[str, int] = field(default_factory=dict)
    legs_total: dict[str, int] = field(default_factory=dict)
    board: EncounterBoard = field(default_factory=EncounterBoard)
    checks: list[VerdictCheck] = field(default_factory=list)
    cycles: int = 0
    verdict_actions: dict[str, int] = field(default_factory=dict)
    done_t_s: dict[str, float] = field(default_factory=dict)  # when each boat finished its last leg
    closest: dict[str, Closest] = field(default_factory=dict)
    #: Per boat, the starts of anchors and evasions it was given: (t, action). A verdict repeating the
    #: previous one's action (and, for an anchor, its anchor_until) continues it.
    starts: dict[str, list[tuple[float, str]]] = field(default_factory=dict)

    @property
    def violations(self) -> list[VerdictCheck]:
        """Verdicts that said proven_safe and yet the truth came closer than their safety distance."""
        return [c for c in self.checks if c.proven_safe and c.closest_m < c.safety_m]

    @property
    def unnecessary_anchors(self) -> list[VerdictCheck]:
        """Anchor (or evade) verdicts after which the truth shows no approach within the safety distance."""
        return [c for c in self.checks if c.action != "normal" and c.closest_m >= c.safety_m]


def _vessel_extent_m(vessel: TrafficSpec, params: BoxParams) -> float:
    """The hull radius the traffic engine gives this vessel: common.ais.boxes.contact_extent_m of the
    dimensions the simulator broadcasts for it (common.ais.encode), with the engine's box parameters (its
    default extents and ``min_extent_m``)."""
    dims = ais_dimensions(VesselIdentity(mmsi=vessel.mmsi, length_m=vessel.length_m, beam_m=vessel.beam_m))
    contact = Contact(
        vessel.mmsi,
        ais_class=vessel.ais_class,
        to_bow_m=dims["to_bow"],
        to_stern_m=dims["to_stern"],
        to_port_m=dims["to_port"],
        to_starboard_m=dims["to_starboard"],
    )
    return contact_extent_m(contact, params)


def run_fleet(
    scenario: Scenario,
    *,
    traffic: bool = True,
    params: EngineParams | None = None,
    duration_s: float | None = None,
    seed: int | None = None,
    stop_when_done: bool = True,
    obey: bool = True,
    max_status_delay_s: float = 0.0,
    max_verdict_delay_s: float = 0.0,
    delay_seed: int = 0,
    status_period_s: float = 1.0,
    on_cycle: Callable[[CycleResult, SimTruth], None] | None = None,
    progress: Callable[[str], None] | None = None,
) -> FleetRun:
    """Run ``scenario`` to its duration (or until every boat is done) and return what happened.

    With ``traffic`` the boats require verdicts (stale-verdict policy: anchor) and an engine with ``params``
    cycles every ``params.period_s``; without it the boats just follow their lines. With ``traffic`` and not
    ``obey`` the run is advisory: the engine computes its verdicts (``verdicts_obeyed=False``: the boats are
    modelled on their lines) but the boats never see them, so the run shows what keeping the line does.

    ``max_status_delay_s`` / ``max_verdict_delay_s``: each status reaches the engine, each verdict its boat,
    that many simulated seconds late at most (uniform, seeded by ``delay_seed``): what a loaded host does to
    the real services at 20x (docs/decisions.md §2), reproducibly. 0 (the default): in lock step.
    ``status_period_s``: the boats' status period in simulated seconds (the boat service's is 1 wall second:
    20 simulated seconds at 20x).

    Raises:
        ConfigError: a boat of the scenario whose mission cannot be sailed.
    """
    p = params or EngineParams()
    if traffic and not obey:
        p = dataclasses.replace(p, verdicts_obeyed=False)
    core = SimCore(scenario, seed=seed, options=CoreOptions(speed=1.0))
    nodes: dict[str, BoatNode] = {}
    run = FleetRun()
    for spec in scenario.boats:
        mission, mmsi = mission_from_scenario(scenario, spec.id)
        nodes[spec.id] = BoatNode(
            NodeConfig(boat_id=spec.id, mmsi=mmsi, require_verdicts=traffic and obey, status_period_s=status_period_s),
            mission,
        )
        run.legs_total[spec.id] = len(mission.waypoints) - 1
    engine = TrafficEngine(p) if traffic else None
    if engine is not None:
        for node in nodes.values():
            assert node.mission is not None
            engine.on_mission(node.mission)
    extents = {t.mmsi: _vessel_extent_m(t, p.box_params) for t in scenario.traffic}
    end = scenario.duration_s if duration_s is None else duration_s
    truths: list[SimTruth] = []
    pending: list[SafetyVerdict] = []
    delays = random.Random(delay_seed)
    # (due t, sequence, item): statuses for the engine and verdicts for the boats, delivered when due.
    status_queue: list[tuple[float, int, BoatStatus]] = []
    verdict_queue: list[tuple[float, int, SafetyVerdict]] = []
    sequence = itertools.count()
    last_due: dict[str, float] = {}
    last_action: dict[str, tuple[str, float | None]] = {}
    next_cycle = 5.0  # as the service: the first cycle after one AIS interval
    next_wind = 0.0
    next_progress = 0.0
    while core.t_s < end:
        out = core.tick(wall_s=core.t_s)
        t = out.t_s
        frames = {boat_id: decode(SensorFrame, payload) for boat_id, payload in out.sensors}
        for boat_id, frame in frames.items():
            node = nodes[boat_id]
            reaction = node.on_sensors(frame, t)
            for r in (reaction, node.tick(t)):
                if r.command is not None:
                    command: ActuatorCommand = r.command
                    core.on_command(boat_id, command.__pydantic_serializer__.to_json(command), wall_s=t)
                if r.status is not None and engine is not None:
                    due = t + delays.uniform(0.0, max_status_delay_s) if max_status_delay_s > 0 else t
                    # In order per boat, as one publisher's samples over Zenoh.
                    due = last_due[boat_id] = max(due, last_due.get(boat_id, due))
                    heapq.heappush(status_queue, (due, next(sequence), r.status))
        while status_queue and status_queue[0][0] <= t and engine is not None:
            engine.on_status(heapq.heappop(status_queue)[2])
        while verdict_queue and verdict_queue[0][0] <= t:
            delayed = heapq.heappop(verdict_queue)[2]
            nodes[delayed.boat_id].on_verdict(delayed, t)
        if engine is not None:
            if out.nmea:
                engine.ingest_nmea_lines([s.encode() for s in out.nmea], t)
            if t >= next_wind:
                for boat_id, frame in frames.items():
                    engine.on_wind(boat_id, frame.t, frame.wind_from_deg, frame.wind_speed_mps)
                next_wind = t + 1.0
        if out.truth is not None:
            truth = decode(SimTruth, out.truth)
            truths.append(truth)
            run.board.add_truth(truth)
        if engine is not None and t >= next_cycle:
            result = engine.cycle(t)
            run.cycles += 1
            next_cycle = result.stats.t_s + p.period_s
            for verdict in result.verdicts:
                if obey and max_verdict_delay_s > 0:
                    due = t + delays.uniform(0.0, max_verdict_delay_s)
                    heapq.heappush(verdict_queue, (due, next(sequence), verdict))
                elif obey:
                    nodes[verdict.boat_id].on_verdict(verdict, t)
                # An anchor with a new anchor_until is a new anchor (the previous one ran out and was renewed).
                key = (verdict.action, verdict.anchor_until if verdict.action == "anchor" else None)
                if verdict.action != "normal" and key != last_action.get(verdict.boat_id):
                    run.starts.setdefault(verdict.boat_id, []).append((verdict.t, verdict.action))
                last_action[verdict.boat_id] = key
                run.board.add_verdict(verdict)
                run.verdict_actions[verdict.action] = run.verdict_actions.get(verdict.action, 0) + 1
                pending.append(verdict)
            if on_cycle is not None:
                on_cycle(result, truths[-1] if truths else core.truth())
        if progress is not None and t >= next_progress:
            legs = " ".join(f"{b}:{n.leg_index}/{run.legs_total[b]}:{n.mode}" for b, n in nodes.items())
            progress(f"t={t:7.1f} s  {legs}")
            next_progress = t + 60.0
        for boat_id, node in nodes.items():
            if node.mode == "done" and boat_id not in run.done_t_s:
                run.done_t_s[boat_id] = t
        if stop_when_done and all(n.mode == "done" for n in nodes.values()):
            break
    run.t_end_s = core.t_s
    for boat_id, node in nodes.items():
        run.legs_done[boat_id] = node.leg_index if node.mode != "done" else run.legs_total[boat_id]
    run.checks = [check_verdict(v, truths, p, extents) for v in pending]
    run.closest = {b: closest_approach(b, truths, p, extents) for b in nodes}
    return run
