"""No option set may silently produce no verdicts, the loop fails safe, and the health key.

Each case is reproduced on the in-memory bus with a hand-driven wall clock; the property at the end
draws command lines from the whole option space: either they are refused naming the option, or verdicts arrive
within warmup + 2 periods of the first status and keep arriving.
"""

from __future__ import annotations

import contextlib
import io
import itertools
import logging
import math
from collections.abc import Callable, Iterator

import pytest
from hypothesis import event, given, note
from hypothesis import strategies as st

from common.errors import InvalidArgumentError
from common.messages import MAX_HORIZON_S, SafetyVerdict, TrafficHealth, decode, encode
from common.traffic import EngineParams, TrafficEngine, in_shard
from common.traffic.timebase import ObservedClock
from services import runtime
from services.bus import Sample
from services.bus.fake import FakeNetwork
from services.traffic.service import (
    HEALTH_EVERY_S,
    TrafficService,
    build_parser,
    check_service_options,
    configure,
    main,
)
from tests.unit.test_traffic_engine import ais, status
from tests.unit.test_traffic_service import KEYS, Fleet, Wall

UNIX0 = 1.7e9


def make(
    net: FakeNetwork,
    wall: Wall,
    *,
    engine: TrafficEngine | None = None,
    unix: Callable[[], float] | None = None,
    **options: object,
) -> TrafficService:
    svc = TrafficService(
        net.connect(),
        KEYS,
        engine if engine is not None else TrafficEngine(EngineParams()),
        runtime.Counters(),
        service_id="s0",
        wall=wall,
        unix=unix if unix is not None else (lambda: UNIX0 + wall.now),
        **options,  # type: ignore[arg-type]
    )
    svc.start()
    return svc


def run(
    fleet: Fleet, svc: TrafficService, wall: Wall, times: list[float], wall_step_s: float = 1.0, loops: int = 1
) -> list[float]:
    """Report at each time of ``times`` (one wall step apart) and step the service ``loops`` times, evenly over
    the wall step (the real loop steps every 20 ms); the times a cycle ran."""
    fired = []
    for t in times:
        fleet.report(t)
        for _ in range(loops):
            wall.now += wall_step_s / loops
            if svc.step() is not None:
                fired.append(t)
    return fired


@pytest.fixture
def net() -> FakeNetwork:
    return FakeNetwork()


@pytest.fixture
def root_logging() -> Iterator[None]:
    """main() replaces the root logger's handlers (runtime.setup_logging): put them back afterwards, so that
    later tests do not log to this test's closed capture stream."""
    root = logging.getLogger()
    handlers, level = list(root.handlers), root.level
    try:
        yield
    finally:
        for h in list(root.handlers):
            root.removeHandler(h)
        for h in handlers:
            root.addHandler(h)
        root.setLevel(level)


# ------------------------------------------------------------- the time base and the schedule (docs/traffic.md §2)


def test_a_period_shorter_than_half_the_warmup_still_cycles(net: FakeNetwork) -> None:
    # --period-s 2 with the default --warmup-s 5: a first cycle rescheduled at every step would never run.
    wall = Wall()
    fleet = Fleet(net, ["b1"])
    params = EngineParams(period_s=2.0, horizon_s=600.0)
    svc = make(net, wall, engine=TrafficEngine(params), warmup_s=5.0)
    fired = run(fleet, svc, wall, [100.0 + k for k in range(20)], loops=50)
    assert fired, "no cycle"
    assert fired[0] <= 100.0 + 5.0 + 2 * 2.0
    assert all(b - a <= 2.0 + 1e-9 for a, b in itertools.pairwise(fired))
    assert fleet.verdicts["b1"]


def test_a_warmup_beyond_two_periods_still_cycles(net: FakeNetwork) -> None:
    wall = Wall()
    fleet = Fleet(net, ["b1"])
    svc = make(net, wall, engine=TrafficEngine(EngineParams(period_s=10.0, horizon_s=600.0)), warmup_s=25.0)
    fired = run(fleet, svc, wall, [100.0 + k for k in range(60)], loops=10)
    assert fired[:4] == [125.0, 135.0, 145.0, 155.0]


def test_wall_time_base_with_simulation_time_boats_is_counted_and_named(
    net: FakeNetwork, caplog: pytest.LogCaptureFixture
) -> None:
    wall = Wall()
    fleet = Fleet(net, ["b1"])
    svc = make(net, wall, time_base="wall")
    with caplog.at_level(logging.WARNING, logger="services"):
        run(fleet, svc, wall, [100.0 + k for k in range(10)])
    assert svc.counters.get("BoatStatus far from the wall clock") == 10
    assert "boat b1 t is -1700000901 s from the wall clock" in caplog.text
    assert svc.health().counters["BoatStatus far from the wall clock"] == 10


def test_wall_time_base_with_boats_on_the_wall_clock_cycles(net: FakeNetwork) -> None:
    wall = Wall()
    fleet = Fleet(net, ["b1"])
    svc = make(net, wall, time_base="wall", warmup_s=5.0)
    fired = run(fleet, svc, wall, [UNIX0 + wall.now + 1.0 + k for k in range(130)])
    assert len(fired) >= 2
    # Nothing wrong with the time base; the fleet's statuses carry no wind (counted, docs/traffic.md §3.10).
    assert {k: n for k, n in svc.counters.snapshot().items() if k != "boat without wind"} == {}


@pytest.mark.parametrize("back_s", [100.0, 500.0, 3000.0])
def test_a_restarted_simulation_restarts_the_time_base(
    net: FakeNetwork, back_s: float, caplog: pytest.LogCaptureFixture
) -> None:
    # The clock goes back by less than an hour: without a restart of the time base, no cycle would run until
    # the new time passed the old one.
    wall = Wall()
    fleet = Fleet(net, ["b1"])
    params = EngineParams(period_s=10.0, horizon_s=600.0)
    svc = make(net, wall, engine=TrafficEngine(params), warmup_s=5.0)
    old_end = 4000.0
    run(fleet, svc, wall, [old_end - 100.0 + k for k in range(101)])
    before = len(fleet.verdicts["b1"])
    assert before >= 9
    restart_t = old_end - back_s
    with caplog.at_level(logging.WARNING, logger="services"):
        fired = run(fleet, svc, wall, [restart_t + k for k in range(30)])
    assert svc.counters.get("time base restarted") == 1
    assert svc.counters.get("late BoatStatus") == 1  # the first status behind: one straggler is not a restart
    assert "the observed time went back" in caplog.text
    assert fired
    assert fired[0] <= restart_t + 1.0 + 5.0 + 2 * 10.0
    new = fleet.verdicts["b1"][before:]
    assert new
    assert all(v.t < old_end - back_s + 30.0 for v in new)


def test_one_late_status_is_not_a_restart(net: FakeNetwork) -> None:
    wall = Wall()
    fleet = Fleet(net, ["b1", "b2"])
    svc = make(net, wall, warmup_s=0.0)
    run(fleet, svc, wall, [1000.0 + k for k in range(5)])
    fleet.bus.publish(KEYS.status("b2"), fleet_status(900.0, "b2"))
    run(fleet, svc, wall, [1005.0 + k for k in range(5)])
    assert svc.counters.get("late BoatStatus") == 1
    assert svc.counters.get("time base restarted") == 0
    assert svc.clock.t_s == 1009.0


def test_a_boat_with_a_clock_behind_the_fleets_does_not_restart_it(net: FakeNetwork) -> None:
    # b3's clock is an hour behind the others': its statuses, twice in a row between the others', are late ones.
    wall = Wall()
    fleet = Fleet(net, ["b1", "b2"])
    svc = make(net, wall, warmup_s=0.0)
    for k in range(30):
        fleet.report(5000.0 + k)
        for _ in range(2):
            fleet.bus.publish(KEYS.status("b3"), fleet_status(5000.0 + k - 3600.0, "b3"))
        wall.now += 1.0
        svc.step()
    assert svc.counters.get("late BoatStatus") == 60
    assert svc.counters.get("time base restarted") == 0
    assert len(fleet.verdicts["b1"]) >= 1


def test_a_new_fleet_smaller_than_the_old_one_restarts_the_time_base(net: FakeNetwork) -> None:
    wall = Wall()
    fleet = Fleet(net, ["b1", "b2", "b3"])
    svc = make(net, wall, engine=TrafficEngine(EngineParams(period_s=10.0, horizon_s=600.0)), warmup_s=5.0)
    run(fleet, svc, wall, [2000.0 + k for k in range(30)])
    new = Fleet(net, ["n1"])  # one boat of a new simulation: never a majority of the three known
    fired = run(new, svc, wall, [10.0 + k for k in range(40)])
    assert svc.counters.get("time base restarted") == 1
    assert svc.counters.get("late BoatStatus") == 10  # 10 wall seconds of them
    assert fired
    assert fired[0] <= 10.0 + 10.0 + 5.0 + 2 * 10.0
    assert new.verdicts["n1"]


def fleet_status(t: float, boat_id: str) -> bytes:
    return encode(status(t, 0.0, 1000.0, boat_id=boat_id))


def test_the_wall_clock_stepped_back_restarts_the_timer(net: FakeNetwork) -> None:
    wall = Wall()
    offset = [UNIX0]
    fleet = Fleet(net, ["b1"])
    engine = TrafficEngine(EngineParams(period_s=10.0, horizon_s=600.0))
    svc = make(net, wall, engine=engine, time_base="wall", warmup_s=0.0, unix=lambda: offset[0] + wall.now)
    run(fleet, svc, wall, [offset[0] + wall.now + 1.0 + k for k in range(30)])
    n = len(fleet.verdicts["b1"])
    offset[0] -= 600.0  # NTP steps the host clock back ten minutes
    fired = run(fleet, svc, wall, [offset[0] + wall.now + 1.0 + k for k in range(25)])
    assert svc.counters.get("time base restarted") == 1
    assert fired
    assert len(fleet.verdicts["b1"]) > n


@pytest.mark.parametrize(
    ("argv", "option"),
    [
        (["--period-s", "1e9"], "--horizon-s"),  # one verdict, then nothing: valid for the horizon only
        (["--period-s", "60", "--horizon-s", "30"], "--horizon-s"),  # horizon below the period: gaps
        (["--period-s", "60", "--horizon-s", "100"], "--horizon-s"),  # no lost cycle survived
        (["--horizon-s", "100000", "--period-s", "60"], "--horizon-s"),  # every verdict fails the schema
        (["--anchor-s", "1e12"], "--anchor-s"),  # anchor_until past the schema's limit
        (["--period-s", "0.5", "--horizon-s", "600"], "--period-s"),
        (["--warmup-s", "1e9"], "--warmup-s"),
        (["--extrapolate-s", "1e6"], "--extrapolate-s"),
        (["--ais-guard-s", "100"], "--ais-guard-s"),
    ],
)
@pytest.mark.usefixtures("root_logging")
def test_options_that_would_silence_the_service_are_refused_naming_the_option(
    argv: list[str], option: str, capsys: pytest.CaptureFixture[str]
) -> None:
    args = build_parser().parse_args(argv)
    with pytest.raises(InvalidArgumentError):
        configure(args)
    assert main([*argv, "--log-level", "ERROR"]) == 2
    err = capsys.readouterr().err
    assert "traffic cannot start" in err
    assert option in err


def test_the_timing_rules_of_engine_params() -> None:
    EngineParams(period_s=1.0, horizon_s=2.0)
    EngineParams(period_s=43_200.0, horizon_s=MAX_HORIZON_S, anchor_s=MAX_HORIZON_S)
    for kw, name in [
        ({"period_s": 0.999}, "period_s"),
        ({"period_s": 301.0}, "horizon_s"),  # the default horizon is 600
        ({"horizon_s": math.nextafter(MAX_HORIZON_S, math.inf)}, "horizon_s"),
        ({"anchor_s": 86_401.0}, "anchor_s"),
        ({"valid_periods": 1.5}, "valid_periods"),
    ]:
        with pytest.raises(InvalidArgumentError) as err:
            EngineParams(**kw)  # type: ignore[arg-type]
        assert err.value.argument == name
    with pytest.raises(InvalidArgumentError, match="time_base"):
        check_service_options(time_base="gps", warmup_s=0.0, extrapolate_s=0.0, ais_guard_s=0.0)
    for bad in (-1.0, 61.0, math.nan, math.inf):
        with pytest.raises(InvalidArgumentError) as err:
            check_service_options(
                time_base="observed", warmup_s=0.0, extrapolate_s=0.0, ais_guard_s=0.0, wall_latency_s=bad
            )
        assert err.value.argument == "wall_latency_s"


def test_the_observed_clock_tolerance_grows_with_the_rate() -> None:
    clock = ObservedClock()
    for k in range(6):
        clock.observe(20.0 * k, float(k))
    assert clock.rollback_s() == pytest.approx(100.0)  # 5 wall seconds at 20x
    assert not clock.behind(0.0)
    assert clock.behind(-0.1)
    slow = ObservedClock()
    slow.observe(1000.0, 0.0)
    assert slow.rollback_s() == 60.0  # at 1x: a status a minute late is not the clock going back


# ------------------------------------------------------------------------------------- the loop fails safe


class RaisingEngine(TrafficEngine):
    """An engine with bugs in its inputs: AIS ingest always raises, one status in ten raises."""

    def ingest_nmea_lines(self, lines: object, t_s: float, source: str = "") -> int:
        raise RuntimeError("ingest bug")

    def ingest_nmea(self, data: bytes | str, t_s: float, source: str = "") -> int:
        raise RuntimeError("ingest bug")

    def on_status(self, status: object) -> str:
        self.calls = getattr(self, "calls", 0) + 1
        if self.calls % 10 == 3:
            raise ValueError("status bug")
        return super().on_status(status)  # type: ignore[arg-type]


def test_an_engine_raising_from_its_inputs_is_counted_and_survived(
    net: FakeNetwork, caplog: pytest.LogCaptureFixture
) -> None:
    wall = Wall()
    fleet = Fleet(net, ["b1"])
    svc = make(net, wall, engine=RaisingEngine(EngineParams(period_s=10.0, horizon_s=600.0)), warmup_s=0.0)
    fired = []
    with caplog.at_level(logging.WARNING, logger="services"):
        for k in range(40):
            fleet.report(100.0 + k)
            fleet.bus.publish(KEYS.ais_nmea("rx1"), ais(366000001, 500.0, 500.0, 0.0, 1.0, 100.0 + k).encode())
            wall.now += 1.0
            if svc.step() is not None:
                fired.append(100.0 + k)
    assert svc.counters.get("drain failed (AIS)") == 40
    assert svc.counters.get("drain failed (status)") == 4
    assert "RuntimeError: ingest bug" in caplog.text
    assert len(fired) == 4
    assert len(fleet.verdicts["b1"]) == 4
    assert "drain failed (AIS)" in svc.health().counters


def test_the_loop_survives_a_step_that_raises(net: FakeNetwork) -> None:
    import threading

    stop = threading.Event()
    wall = Wall()
    svc = make(net, wall)
    calls = [0]

    def broken() -> None:
        calls[0] += 1
        wall.now += 1.0
        if calls[0] >= 3:
            stop.set()
        raise KeyError("loop bug")

    health = _health_of(net)
    svc.step = broken  # type: ignore[method-assign]
    svc.run(stop)
    assert svc.counters.get("drain failed (loop)") == 3
    assert health  # published although no step got that far
    assert health[-1].counters["drain failed (loop)"] >= 1


# ------------------------------------------------------------------------------------------------ health


def _health_of(net: FakeNetwork) -> list[TrafficHealth]:
    got: list[TrafficHealth] = []
    net.connect().subscribe(KEYS.all_traffic_health(), lambda s: got.append(decode(TrafficHealth, s.payload)))
    return got


def test_health_after_every_cycle_and_every_few_wall_seconds(net: FakeNetwork) -> None:
    wall = Wall()
    health = _health_of(net)
    fleet = Fleet(net, ["b1", "b2"])
    svc = make(net, wall, engine=TrafficEngine(EngineParams(period_s=10.0, horizon_s=600.0)), warmup_s=0.0)
    svc.step()
    assert len(health) == 1
    assert health[0].t is None
    assert health[0].boats == 0
    for _ in range(10):  # no input at all: still one every HEALTH_EVERY_S
        wall.now += 0.5
        svc.step()
    assert len(health) == 1 + int(10 * 0.5 / HEALTH_EVERY_S)
    fired = run(fleet, svc, wall, [100.0 + k for k in range(21)], wall_step_s=0.25)
    assert len(fired) == 3
    last = health[-1]
    assert (last.service_id, last.time_base, last.period_s) == ("s0", "observed", 10.0)
    assert last.cycles == 3
    assert last.failed_cycles == 0
    assert last.last_cycle_t == pytest.approx(120.0, abs=2.0)
    assert last.last_cycle_ms is not None
    assert last.last_cycle_wall_t is not None
    assert (last.boats, last.boats_without_verdict, last.boats_without_wind) == (2, 0, 2)
    assert decode(TrafficHealth, encode(last)) == last


def test_a_boat_without_a_verdict_for_two_periods_is_warned_about(
    net: FakeNetwork, caplog: pytest.LogCaptureFixture
) -> None:
    class Failing(TrafficEngine):
        def cycle(self, t_s: float, **kw: object) -> object:  # type: ignore[override]
            raise RuntimeError("cycle bug")

    wall = Wall()
    health = _health_of(net)
    fleet = Fleet(net, ["b1"])
    svc = make(net, wall, engine=Failing(EngineParams(period_s=10.0, horizon_s=600.0)), warmup_s=5.0)
    with caplog.at_level(logging.WARNING, logger="services.traffic"):
        run(fleet, svc, wall, [100.0 + k for k in range(40)])
    warnings = [r.getMessage() for r in caplog.records if "has had no verdict" in r.getMessage()]
    assert len(warnings) == 1
    assert warnings[0].startswith("boat b1 has had no verdict for")
    assert health[-1].boats_without_verdict == 1
    assert health[-1].failed_cycles >= 3


def test_health_counts_contacts_and_stale_ones(net: FakeNetwork) -> None:
    wall = Wall()
    fleet = Fleet(net, ["b1"])
    svc = make(net, wall, warmup_s=0.0)
    fleet.report(100.0)
    fleet.bus.publish(KEYS.ais_nmea("rx1"), ais(366000001, 500.0, 500.0, 0.0, 1.0, 100.0).encode())
    svc.step()
    assert (svc.health().contacts, svc.health().stale_contacts) == (1, 0)
    run(fleet, svc, wall, [101.0 + 10.0 * k for k in range(10)])
    assert (svc.health().contacts, svc.health().stale_contacts) == (1, 1)


# ---------------------------------------------------------------------------------- the option space

# Command lines from the whole space the parser accepts (and a little beyond it, which it must refuse).
_seconds = st.one_of(
    st.sampled_from(["0", "0.5", "1", "2", "2.5", "5", "10", "60", "300", "3600", "43200", "86400", "1e9", "-1"]),
    st.floats(min_value=0.0, max_value=100_000.0, allow_nan=False).map(lambda x: f"{x:.6g}"),
)


def _num(x: float) -> str:
    return f"{x:.6g}"


@st.composite
def command_lines(draw: st.DrawFn) -> list[str]:
    argv: list[str] = []
    if draw(st.integers(0, 3)) == 0:  # anything, mostly refused
        options = ("--period-s", "--horizon-s", "--anchor-s", "--warmup-s", "--extrapolate-s", "--ais-guard-s")
        for option in (*options, "--wall-latency-s"):
            if draw(st.booleans()):
                argv += [option, draw(_seconds)]
    else:  # near and at the edges of the accepted region
        period = draw(st.one_of(st.sampled_from([1.0, 2.0, 2.5, 60.0, 43_200.0]), st.floats(1.0, 43_200.0)))
        factor = draw(st.one_of(st.sampled_from([2.0, 2.5, 10.0, 1000.0]), st.floats(2.0, 30.0), st.just(1.999)))
        horizon = min(period * factor, 86_400.0)
        argv += ["--period-s", _num(period), "--horizon-s", _num(horizon)]
        argv += ["--anchor-s", draw(st.sampled_from(["1", "60", "600", "86400"]))]
        argv += ["--warmup-s", _num(draw(st.one_of(st.sampled_from([0.0, 5.0, 3600.0]), st.floats(0.0, 3600.0))))]
        argv += ["--extrapolate-s", draw(st.sampled_from(["0", "2", "60"]))]
        argv += ["--ais-guard-s", draw(st.sampled_from(["0", "5", "30"]))]
        argv += ["--wall-latency-s", draw(st.sampled_from(["0", "1", "2.5", "60"]))]
    if draw(st.booleans()):
        argv += ["--time-base", draw(st.sampled_from(["observed", "wall"]))]
    if draw(st.booleans()):
        argv += ["--slices", str(draw(st.sampled_from([1, 2, 8, 64, 4096])))]
    if draw(st.booleans()):
        argv += ["--windows", str(draw(st.integers(1, 60)))]
    if draw(st.booleans()):
        n = draw(st.integers(1, 4))
        argv += ["--shard", f"{draw(st.integers(0, n - 1))}/{n}"]
    for flag in ("--no-evade", "--advisory", "--no-wind-from-sensors"):
        if draw(st.booleans()):
            argv.append(flag)
    for option in ("--margin-m", "--own-extent-m"):
        if draw(st.booleans()):
            argv += [option, draw(st.sampled_from(["0", "10", "1000", "1e6"]))]
    return argv


@given(argv=command_lines(), speed=st.sampled_from([1.0, 20.0]))
def test_every_accepted_option_set_gives_verdicts(argv: list[str], speed: float) -> None:
    """Refused at start naming an option, or verdicts within warmup + 2 periods that keep arriving."""
    note(f"argv={argv} speed={speed}")
    err = io.StringIO()
    try:
        with contextlib.redirect_stderr(err):
            args = build_parser().parse_args(argv)
    except SystemExit:
        assert "error: argument --" in err.getvalue()  # argparse names the option ("argument --period-s: ...")
        event("refused by the parser")
        return
    try:
        params, options = configure(args)
    except InvalidArgumentError as exc:
        refused: InvalidArgumentError | None = exc
    else:
        refused = None
    if refused is not None:
        names = {"period_s", "horizon_s", "anchor_s", "warmup_s", "extrapolate_s", "ais_guard_s", "wall_latency_s"}
        assert refused.argument in names, refused
        event("refused by the parameter checks")
        return
    event("ran")
    net = FakeNetwork()
    wall = Wall()
    wall_mode = options["time_base"] == "wall"
    speed = 1.0 if wall_mode else speed
    period, warmup = params.period_s, options["warmup_s"]
    boats = [b for b in (f"boat{i}" for i in range(40)) if in_shard(b, params.shard)][:2]
    fleet = Fleet(net, boats)
    received: dict[str, list[SafetyVerdict]] = {b: [] for b in boats}

    def on_verdict(sample: Sample) -> None:
        v = decode(SafetyVerdict, sample.payload)
        received[v.boat_id].append(v)

    net.connect().subscribe(
        f"{KEYS.root}/traffic/advice/*/*" if args.advisory else KEYS.all_boats("safety"), on_verdict
    )
    svc = TrafficService(
        net.connect(),
        KEYS,
        TrafficEngine(params),
        runtime.Counters(),
        service_id="s0",
        wall=wall,
        unix=lambda: UNIX0 + wall.now,
        **options,
    )
    svc.start()
    # Statuses through the warmup in at most 100 s steps (fresher than status_stale_s), landing on its end;
    # then three per period (at most 100 s apart) for five periods. The boats hold still: every status is
    # plausible whatever the step.
    t0 = UNIX0 + wall.now if wall_mode else 5000.0
    n_warm = math.ceil(warmup / 100.0)
    fine = min(period / 3.0, 100.0)
    times = [t0 + warmup * j / n_warm for j in range(n_warm)] if n_warm else []
    times += [t0 + warmup + i * fine for i in range(math.ceil(5.0 * period / fine) + 1)]
    first: float | None = None
    previous = t0
    for k, t in enumerate(times):
        if wall_mode:
            wall.now = t - UNIX0
        else:
            wall.now += (t - previous) / speed
        previous = t
        for n, b in enumerate(boats):
            fleet.bus.publish(KEYS.status(b), encode(status(t, 0.0, 1000.0 * n, boat_id=b, sog=0.0)))
        if k % 10 == 0:
            fleet.bus.publish(KEYS.ais_nmea("rx1"), ais(366000001, 3000.0, 3000.0, 180.0, 3.0, t).encode())
        svc.step()
        for _ in range(2):  # the loop runs between statuses too (every 20 ms)
            wall.now += 0.02
            svc.step()
        if first is None and all(received[b] for b in boats):
            first = t
        if first is not None:
            for b in boats:
                assert received[b][-1].valid_until >= t, f"{b}: verdict expired at t={t} ({received[b][-1]})"
    assert first is not None, f"no verdict by t0 + {times[-1] - t0:g} s; counters {svc.counters.snapshot()}"
    assert first - t0 <= warmup + 2.0 * period + fine
    assert not {k for k in svc.counters.snapshot() if k.startswith(("drain failed", "failed cycle"))}


def test_bogus_statuses_that_restart_the_time_base_do_not_shut_the_fleet_out(net: FakeNetwork) -> None:
    # The fuzz campaign's sequence (tests/fuzz/corpus/sequences): two made-up boats report times far behind
    # the fleet's, a majority of the boats then known, so the time base restarts on the second one's clock; the
    # real boats, now far ahead of it, restart it again and get verdicts.
    wall = Wall()
    fleet = Fleet(net, ["b1"])
    svc = make(net, wall, engine=TrafficEngine(EngineParams(period_s=10.0, horizon_s=600.0)), warmup_s=0.0)
    run(fleet, svc, wall, [UNIX0 + k for k in range(20)])
    fleet.bus.publish(KEYS.status("fz2"), fleet_status(UNIX0 + 20.0 - 200.0, "fz2"))
    fleet.bus.publish(KEYS.status("fz1"), fleet_status(656_694.0, "fz1"))
    wall.now += 1.0
    svc.step()
    assert svc.counters.get("time base restarted") == 1
    n = len(fleet.verdicts["b1"])
    fired = run(fleet, svc, wall, [UNIX0 + 21.0 + k for k in range(30)])
    assert svc.counters.get("time base restarted") == 2
    assert svc.counters.get("early BoatStatus") == 1  # one, then the second restarted it
    assert fired
    assert fired[0] <= UNIX0 + 21.0 + 2 * 10.0
    assert len(fleet.verdicts["b1"]) > n


def test_one_boat_with_a_clock_ahead_of_the_fleets_does_not_restart_it(net: FakeNetwork) -> None:
    wall = Wall()
    fleet = Fleet(net, ["b1", "b2"])
    svc = make(net, wall, warmup_s=0.0)
    for k in range(30):
        fleet.report(5000.0 + k)
        fleet.bus.publish(KEYS.status("b3"), fleet_status(5000.0 + k + 7200.0, "b3"))
        wall.now += 1.0
        svc.step()
    assert svc.counters.get("early BoatStatus") == 30
    assert svc.counters.get("time base restarted") == 0
    assert len(fleet.verdicts["b1"]) >= 1


def test_one_status_far_ahead_that_stalls_the_clock_is_outlived(net: FakeNetwork) -> None:
    # The long fuzz campaign's finding: a status half an hour ahead (within what the engine accepts) moves the
    # clock and, by its jump, the measured rate; the fleet's statuses are then behind by less than the rate's
    # tolerance, so they neither move the clock nor restart it: no cycle would run again, and nothing is said.
    wall = Wall()
    fleet = Fleet(net, ["b1"])
    svc = make(net, wall, engine=TrafficEngine(EngineParams(period_s=10.0, horizon_s=600.0)), warmup_s=0.0)
    run(fleet, svc, wall, [5000.0 + k for k in range(20)])
    fleet.bus.publish(KEYS.status("fz"), fleet_status(5020.0 + 1800.0, "fz"))
    wall.now += 1.0
    svc.step()
    assert svc.clock.behind(5021.0) is False  # within the tolerance the bogus jump made
    n = len(fleet.verdicts["b1"])
    fired = run(fleet, svc, wall, [5021.0 + k for k in range(40)])
    assert svc.counters.get("time base restarted") == 1
    assert fired
    assert fired[0] <= 5021.0 + 10.0 + 2 * 10.0 + 2.0  # the persistence rule, then two periods
    assert len(fleet.verdicts["b1"]) > n
