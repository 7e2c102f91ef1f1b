"""The traffic engine, pure (no bus, no clock): contacts + fleet statuses + a time -> verdicts and a snapshot.

- :mod:`common.traffic.shard`: which shard serves which boat;
- :mod:`common.traffic.params`: the engine's parameters, per-boat state, cycle figures;
- :mod:`common.traffic.reach`: the own-boat reach model (line, anchor, evade trajectories and their boxes);
- :mod:`common.traffic.openwater`, :mod:`common.traffic.proofs`: the open-water fast path; the windowed proofs;
- :mod:`common.traffic.grouping`, :mod:`common.traffic.cutoff`: the cycle's groups and their contact cut-off;
- :mod:`common.traffic.decide`: the decision policy; :mod:`common.traffic.nominal`: the fallback's arithmetic;
- :mod:`common.traffic.engine`: :class:`TrafficEngine`, the fleet state, the cycle and the decision per boat;
- :mod:`common.traffic.timebase`: the fleet's time base as the service observes it, and the proofs' reaction time.

The service (:mod:`services.traffic.service`) wires it to the bus, the time base and the period timer.
"""

from common.traffic.engine import CycleCancelledError, TrafficEngine
from common.traffic.params import MIN_PERIOD_S, CycleResult, CycleStats, EngineParams, FleetBoat
from common.traffic.shard import in_shard, parse_shard, shard_of

__all__ = [
    "MIN_PERIOD_S",
    "CycleCancelledError",
    "CycleResult",
    "CycleStats",
    "EngineParams",
    "FleetBoat",
    "TrafficEngine",
    "in_shard",
    "parse_shard",
    "shard_of",
]
