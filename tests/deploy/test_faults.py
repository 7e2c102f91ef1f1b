"""Fault tests on the namespace topology of the fleet (tests/deploy/conftest.py): each prints what it measured.

One fleet per module (building it costs about 10-20 s of this machine): the tests run in file order on it
and each leaves the fleet healthy for the next. ``xdist_group`` keeps them on one worker when pytest runs
with ``--dist loadgroup``. Times are wall seconds; the simulators run at SPEED x, the traffic period is
PERIOD_S simulation seconds (PERIOD_S / SPEED wall seconds), a verdict is valid for 2.5 periods.

Measured numbers go to stdout (``-s`` shows them) and to the junit report (``record_property``).
"""

from __future__ import annotations

import json
import os
import time
from collections.abc import Callable

import pytest

from services.recording.recorder import open_readonly
from tests.deploy.conftest import PERIOD_S, SPEED, Fleet
from tests.integration.conftest import poll

pytestmark = [pytest.mark.slow, pytest.mark.xdist_group("sailfleet-netns")]

PERIOD_WALL_S = PERIOD_S / SPEED
Record = Callable[[str, object], None]


def _report(record: Record, name: str, value: float) -> None:
    print(f"[deploy] {name} = {value:.2f}")  # the measured numbers of docs/deploy.md
    record(name, round(value, 3))


def _fresh_verdicts(fleet: Fleet, since: float, timeout_s: float, what: str) -> dict[str, float]:
    return fleet.wait(lambda: fleet.verdict_seen_by_all(since), timeout_s, what)


def _mode_since(fleet: Fleet, boat: str, mode: str, since: float, *, stale: bool | None = None) -> float | None:
    """Wall time of the first status of ``boat`` (onboard) in ``mode`` after ``since``; ``stale`` True: only an
    anchor for a stale verdict (anchor_until null), False: only an anchor ordered by a verdict."""
    for event in fleet.statuses(boat, boat, since):
        if event.get("mode") != mode:
            continue
        if stale is True and event.get("anchor_until") is not None:
            continue
        if stale is False and event.get("anchor_until") is None:
            continue
        return float(event["w"])
    return None


def _ashore(fleet: Fleet, boat: str, since: float, timeout_s: float) -> list[dict[str, object]]:
    def found() -> list[dict[str, object]]:
        return fleet.statuses("shore", boat, since)

    return fleet.wait(found, timeout_s, f"a status of {boat} ashore")


def _wait_mode(fleet: Fleet, boat: str, since: float, timeout_s: float, *, stale: bool) -> float:
    """stale True: the first anchor for a stale verdict; False: the first status obeying a verdict again."""

    def found() -> float | None:
        if stale:
            return _mode_since(fleet, boat, "anchor", since, stale=True)
        return _mode_since(fleet, boat, "follow", since) or _mode_since(fleet, boat, "anchor", since, stale=False)

    return fleet.wait(found, timeout_s, f"{boat} {'anchored for a stale verdict' if stale else 'obeying verdicts'}")


def test_fleet_is_up_through_the_secured_shore_router(fleet: Fleet, record_property: Record) -> None:
    """Every boat receives verdicts via its onboard router from the shore, every status reaches the shore."""
    _report(record_property, "fleet_first_verdict_s", fleet.up_s)
    since = time.time()
    _fresh_verdicts(fleet, since, 30, "verdicts at every boat")
    for b in fleet.boats:
        _ashore(fleet, b, since, 15)
        # Commands reach the boat's actuators (the onboard simulator), at the sensor rate.
        assert fleet.probes[b].events("/command", since=since - 5.0)
    if "monitor" in fleet.procs:
        fleet.procs["monitor"].wait_for_line(r"monitor page at", timeout_s=5)
        assert fleet.procs["monitor"].running


def test_shore_router_restart(fleet: Fleet, record_property: Record) -> None:
    """The shore router is killed and restarted: time until every boat has a fresh verdict again."""
    killed = time.time()
    fleet.procs["router"].kill()
    router = fleet.start("router")
    router.wait_for_line(r"router listening on", timeout_s=60)
    ready = time.time()
    first = _fresh_verdicts(fleet, ready, 60, "verdicts at every boat after the router restart")
    back_s = max(first.values()) - killed
    _report(record_property, "router_restart_ready_s", ready - killed)
    _report(record_property, "router_restart_verdicts_s", back_s)
    _report(record_property, "router_restart_verdicts_after_ready_s", max(first.values()) - ready)
    # Loose bound: router start-up on a loaded machine + reconnection (0.1-0.5 s retries) + one period.
    assert back_s < 45.0
    for b in fleet.boats:
        _ashore(fleet, b, ready, 20)


def test_traffic_killed_then_restarted(fleet: Fleet, record_property: Record) -> None:
    """Without the traffic service the boats fall back to their stale-verdict policy (anchor); a restarted
    service rebuilds its contact table from the statuses and issues verdicts within about one period."""
    killed = time.time()
    fleet.procs["traffic"].kill()
    anchored = {b: _wait_mode(fleet, b, killed, 60, stale=True) for b in fleet.boats}
    fallback_s = max(anchored.values()) - killed
    _report(record_property, "traffic_killed_to_policy_s", fallback_s)
    # A verdict is valid for 2.5 periods after its t: the fallback comes within that (plus the status period).
    assert fallback_s < 2.5 * PERIOD_WALL_S + 10.0
    for b in fleet.boats:  # no verdict arrived meanwhile
        assert not fleet.probes[b].events("/safety", since=killed + 1.0)

    traffic = fleet.start("traffic")
    traffic.wait_for_line(r"traffic service .* up", timeout_s=60)
    up = time.time()
    first = _fresh_verdicts(fleet, up, 60, "verdicts from the restarted traffic service")
    rebuilt_s = max(first.values()) - up
    _report(record_property, "traffic_restart_process_to_verdicts_s", max(first.values()) - traffic.started_wall)
    _report(record_property, "traffic_restart_up_to_verdicts_s", rebuilt_s)
    # Within one period of its "up" line (plus the time to hear every boat's status once, 1 s, and slack).
    assert rebuilt_s < PERIOD_WALL_S + 8.0
    for b in fleet.boats:
        _wait_mode(fleet, b, up, 30, stale=False)


def _recorded(fleet: Fleet, boat: str) -> list[float]:
    """The ``t`` of every status row of ``boat`` in the monitor's recording (all runs), in row order."""
    if not fleet.voyage_db.exists():
        return []
    conn = open_readonly(fleet.voyage_db)
    try:
        return [float(t) for (t,) in conn.execute("SELECT t FROM status WHERE boat_id = ? ORDER BY id", (boat,))]
    finally:
        conn.close()


def _measure_cut_statuses(fleet: Fleet, record: Record, boat: str, cut: float, restored: float, tag: str) -> None:
    """What the shore got of the statuses ``boat`` published during its cut: through a plain subscriber (the
    ``shore`` probe), a recovering one (``shore-recover``) and the monitor's recorder (``--db``)."""
    onboard_t = {e["t"] for e in fleet.statuses(boat, boat, cut) if e["w"] <= restored}
    assert onboard_t, "the boat published no status during the cut"

    def recovered() -> bool:
        got = {e["t"] for e in fleet.statuses("shore-recover", boat)}
        return onboard_t <= got and onboard_t <= set(_recorded(fleet, boat))

    # Recovery runs when the boat's router is back: its next status shows the gap, the cache is queried at once.
    wait_s = 60.0
    poll(recovered, wait_s, interval_s=0.2)
    recovered_s = time.time() - restored
    plain_t = {e["t"] for e in fleet.statuses("shore", boat, cut)}
    rec_events = [e["t"] for e in fleet.statuses("shore-recover", boat)]
    recorded = _recorded(fleet, boat)
    published_t = {e["t"] for e in fleet.statuses(boat, boat)}  # everything the onboard probe saw
    lost = len(onboard_t - set(rec_events))
    _report(record, f"{tag}_statuses_onboard", len(onboard_t))
    _report(record, f"{tag}_statuses_lost_plain", len(onboard_t - plain_t))
    _report(record, f"{tag}_statuses_lost_recovering", lost)
    _report(record, f"{tag}_statuses_lost_recorder", len(onboard_t - set(recorded)))
    _report(record, f"{tag}_duplicates_recovering", len(rec_events) - len(set(rec_events)))
    _report(record, f"{tag}_duplicates_recorder", len(recorded) - len(set(recorded)))
    _report(record, f"{tag}_recovered_after_s", recovered_s)
    for b in fleet.boats:
        rows = set(_recorded(fleet, b))
        mine = {e["t"] for e in fleet.statuses(b, b)}
        print(f"[deploy] {tag}: {b} published {len(mine)} statuses seen onboard, recorder has {len(rows)} rows, "
              f"{len(mine - rows)} of the onboard ones missing")  # fmt: skip
    assert lost == 0, f"{lost} statuses of the cut never reached the recovering subscriber"
    assert not onboard_t - set(recorded), "statuses of the cut missing from the recording"
    assert len(recorded) == len(set(recorded)), "duplicate status rows in the recording"
    assert len(rec_events) == len(set(rec_events)), "a recovered status was delivered twice"
    assert published_t  # the onboard probe works (the comparison above is not vacuous)


def _cut_link(fleet: Fleet, boat: str, seconds: float) -> tuple[float, float, float]:
    """Cut ``boat``'s shore link for ``seconds``; return (cut, stale policy time, restored) wall times."""
    cut = time.time()
    fleet.topo.cut(f"boat-{boat}")
    try:
        stale = _wait_mode(fleet, boat, cut, 25, stale=True)
        deadline = cut + seconds
        fleet.wait(lambda: time.time() >= deadline, seconds + 5.0, "the end of the cut")
    finally:
        fleet.topo.restore(f"boat-{boat}")
    return cut, stale, time.time()


def test_boat_link_to_shore_cut_for_15_s(fleet: Fleet, record_property: Record) -> None:
    """Boat b1 loses its shore link for 15 s: it keeps sailing onboard (commands keep reaching its actuators),
    applies its stale-verdict policy, and reports again once the link is back; every status it published
    during the cut reaches the shore's recovering subscribers and the recorder, once."""
    boat, other = fleet.boats[0], fleet.boats[1]
    cut, stale, restored = _cut_link(fleet, boat, 15.0)
    commands = fleet.probes[boat].events("/command", since=cut)
    during = [e for e in commands if e["w"] <= restored]
    rate = len(during) / (restored - cut)
    _report(record_property, "link_cut_commands_per_s_onboard", rate)
    _report(record_property, "link_cut_to_stale_policy_s", stale - cut)
    # Sensors 2 Hz of simulation time at SPEED x: a command per frame, even while cut off from the shore.
    assert rate > 0.5 * 2.0 * SPEED
    assert stale - cut < 2.5 * PERIOD_WALL_S + 10.0
    # The other boat was not affected: it kept receiving verdicts during the cut.
    assert [e for e in fleet.probes[other].events("/safety", since=cut) if e["w"] < restored]

    back = _ashore(fleet, boat, restored, 60)
    back_s = float(back[0]["w"]) - restored  # type: ignore[arg-type]
    _report(record_property, "link_restored_to_status_ashore_s", back_s)
    verdict = fleet.wait(lambda: fleet.probes[boat].events("/safety", since=restored), 60, f"a verdict at {boat}")
    _report(record_property, "link_restored_to_verdict_s", verdict[0]["w"] - restored)
    assert back_s < 30.0
    _measure_cut_statuses(fleet, record_property, boat, cut, restored, "link_cut_15s")


def test_boat_service_killed_and_restarted_resumes_its_mission(fleet: Fleet, record_property: Record) -> None:
    boat = fleet.boats[1]
    state_file = fleet.tmp / f"state-{boat}" / f"{boat}.json"
    fleet.wait(state_file.exists, 30, f"{boat}'s state file")
    killed = time.time()
    fleet.procs[f"boat-{boat}"].kill()
    saved = json.loads(state_file.read_text())
    restarted = fleet.start(f"boat-{boat}")
    first = fleet.wait(lambda: fleet.probes[boat].events("/command", since=restarted.started_wall), 60, "a command")
    _report(record_property, "boat_restart_to_first_command_s", first[0]["w"] - restarted.started_wall)
    _report(record_property, "boat_kill_to_first_command_s", first[0]["w"] - killed)
    status = fleet.wait(lambda: fleet.statuses(boat, boat, restarted.started_wall), 30, "a status after restart")
    leg_saved = _leg_of(saved)
    print(f"[deploy] boat restart: saved leg {leg_saved}, resumed leg {status[0].get('leg_index')}")
    # It resumes from its saved state: the same leg or a later one, never the start of the mission again.
    assert status[0].get("leg_index") is not None
    assert status[0]["leg_index"] >= leg_saved


def _leg_of(state: dict[str, object]) -> int:
    """The leg index in a boat state file (services/boat/state.py), wherever the follower keeps it."""
    stack: list[object] = [state]
    while stack:
        item = stack.pop()
        if isinstance(item, dict):
            if isinstance(item.get("leg_index"), int):
                return int(item["leg_index"])
            stack.extend(item.values())
    raise AssertionError(f"no leg_index in the state file: {state}")


@pytest.mark.skipif(
    os.environ.get("SAILFLEET_DEPLOY_TESTS") != "1",
    reason="2 minutes long: make test-deploy (SAILFLEET_DEPLOY_TESTS=1)",
)
def test_boat_link_to_shore_cut_for_120_s(fleet: Fleet, record_property: Record) -> None:
    """A cut much longer than Zenoh's 10 s lease (the sessions across it are closed and opened again): still
    no status lost for the recovering subscribers, none twice in the recording."""
    boat = fleet.boats[0]
    cut, _stale, restored = _cut_link(fleet, boat, 120.0)
    _ashore(fleet, boat, restored, 60)
    _measure_cut_statuses(fleet, record_property, boat, cut, restored, "link_cut_120s")
