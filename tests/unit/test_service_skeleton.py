"""The service skeleton (runtime.run_service) and typed subscriptions (Bus.subscribe_model), on the fake bus:
exit status of every path, clean-up order, the liveliness token's life, and what reaches a typed handler."""

from __future__ import annotations

import argparse
import logging
import threading
from collections.abc import Callable, Iterator
from typing import Any

import pytest

from common.errors import BusError, ConfigError, InvalidArgumentError, ServiceError
from common.messages import SensorFrame, encode
from services import runtime
from services.bus.base import Bus, Sample
from services.bus.fake import FakeBus, FakeNetwork
from services.bus.zenoh_bus import ConnectAbortedError

log = logging.getLogger("test.skeleton")


def _frame(boat_id: str = "b1", t: float = 1.0) -> SensorFrame:
    return SensorFrame(
        boat_id=boat_id, t=t, lat_deg=45.0, lon_deg=-3.0, heading_deg=90.0, sog_mps=1.0, cog_deg=90.0,
        wind_from_deg=0.0, wind_speed_mps=5.0,
    )  # fmt: skip


# -- typed subscriptions ------------------------------------------------------------------------------------
class _Got:
    def __init__(self) -> None:
        self.items: list[tuple[SensorFrame, Sample]] = []

    def __call__(self, frame: SensorFrame, sample: Sample) -> None:
        self.items.append((frame, sample))


def test_a_typed_handler_gets_the_model_and_the_sample() -> None:
    net = FakeNetwork()
    bus, pub = net.connect(), net.connect()
    counters = runtime.Counters(log)
    got = _Got()
    bus.subscribe_model("fleet/boat/*/sensors", SensorFrame, got, counters=counters)
    pub.publish("fleet/boat/b1/sensors", encode(_frame()))
    assert len(got.items) == 1
    frame, sample = got.items[0]
    assert isinstance(frame, SensorFrame)
    assert frame == _frame()
    assert sample.key == "fleet/boat/b1/sensors"
    assert sample.payload == encode(_frame())
    assert counters.total == 0


def test_a_refused_payload_is_counted_with_the_field_and_the_key_named(caplog: pytest.LogCaptureFixture) -> None:
    net = FakeNetwork()
    bus, pub = net.connect(), net.connect()
    counters = runtime.Counters(log, log_interval_s=0.0)
    got = _Got()
    bus.subscribe_model("fleet/boat/*/sensors", SensorFrame, got, counters=counters)
    bad = encode(_frame()).replace(b'"sog_mps":1.0', b'"sog_mps":"fast"')
    assert bad != encode(_frame())
    with caplog.at_level(logging.WARNING, logger="test.skeleton"):
        pub.publish("fleet/boat/b1/sensors", bad)
        pub.publish("fleet/boat/b1/sensors", b"{not json")
    assert got.items == []
    assert counters.snapshot() == {"bad SensorFrame": 2}
    lines = [r.getMessage() for r in caplog.records if r.name == "test.skeleton"]
    assert any("sog_mps" in line and "fleet/boat/b1/sensors" in line for line in lines), lines
    # The next valid message is handled.
    pub.publish("fleet/boat/b1/sensors", encode(_frame()))
    assert len(got.items) == 1


def test_a_delete_is_counted_and_never_reaches_the_handler(caplog: pytest.LogCaptureFixture) -> None:
    net = FakeNetwork()
    bus, pub = net.connect(), net.connect()
    counters = runtime.Counters(log)
    got = _Got()
    bus.subscribe_model("fleet/boat/*/sensors", SensorFrame, got, counters=counters, kind="odd frame")
    with caplog.at_level(logging.WARNING, logger="test.skeleton"):
        pub.delete("fleet/boat/b1/sensors")
    assert got.items == []
    assert counters.snapshot() == {"odd frame": 1}
    assert "odd frame #1: delete on fleet/boat/b1/sensors" in caplog.text


def test_a_handler_that_raises_is_counted_and_the_next_message_is_handled() -> None:
    net = FakeNetwork()
    bus, pub = net.connect(), net.connect()
    counters = runtime.Counters(log)
    seen: list[float] = []

    def handler(frame: SensorFrame, sample: Sample) -> None:
        seen.append(frame.t)
        if frame.t == 1.0:
            raise ZeroDivisionError("injected")

    bus.subscribe_model("fleet/boat/*/sensors", SensorFrame, handler, counters=counters)
    pub.publish("fleet/boat/b1/sensors", encode(_frame(t=1.0)))
    pub.publish("fleet/boat/b1/sensors", encode(_frame(t=2.0)))
    assert seen == [1.0, 2.0]
    assert counters.snapshot() == {"internal error in the SensorFrame handler": 1}


def test_decode_or_count_refuses_a_delete_sample_like_the_subscription() -> None:
    counters = runtime.Counters(log)
    assert runtime.decode_or_count(SensorFrame, Sample("k/x", b"", kind="delete"), counters) is None
    assert runtime.decode_or_count(SensorFrame, Sample("k/x", encode(_frame())), counters) == _frame()
    assert counters.snapshot() == {"bad SensorFrame": 1}


# -- the skeleton -------------------------------------------------------------------------------------------
@pytest.fixture(autouse=True)
def _restore_root_logging() -> Iterator[None]:
    # run_service sets the root logger up (stderr); put pytest's handlers back afterwards.
    root = logging.getLogger()
    handlers, level = list(root.handlers), root.level
    try:
        yield
    finally:
        root.handlers[:] = handlers
        root.setLevel(level)


def _args(*argv: str) -> argparse.Namespace:
    parser = argparse.ArgumentParser(prog="test")
    runtime.add_bus_arguments(parser)
    return parser.parse_args(list(argv))


def _run(
    serve: Callable[[runtime.Service, object], int | None],
    *,
    prepare: Callable[[runtime.Service], object] | None = None,
    connect: Callable[[runtime.Service, object], Bus] | None = None,
    args: argparse.Namespace | None = None,
) -> int:
    net = FakeNetwork()
    return runtime.run_service(
        "svc",
        args if args is not None else _args(),
        serve,
        prepare=prepare,
        connect=connect if connect is not None else (lambda svc, p: net.connect()),
        logger=log,
        install_signals=False,
    )


def _raise(exc: BaseException) -> Callable[..., Any]:
    def go(*_: object) -> Any:
        raise exc

    return go


@pytest.mark.parametrize(
    ("exc", "status"),
    [
        (ConfigError("--scenario x.toml: no such file"), 2),
        (InvalidArgumentError("--id", "not an id"), 2),
        (ValueError("--speed: bad"), 2),
        (FileNotFoundError(2, "No such file or directory"), 2),
        (ServiceError("--http 127.0.0.1:1: cannot listen"), 1),
    ],
)
def test_what_prepare_refuses_gives_the_exit_status_and_names_it(
    exc: Exception, status: int, capsys: pytest.CaptureFixture[str]
) -> None:
    served: list[bool] = []
    assert _run(lambda svc, p: served.append(True), prepare=_raise(exc)) == status
    assert served == []  # never connected
    assert f"svc cannot start: {exc}" in capsys.readouterr().err


def test_a_bad_prefix_is_a_usage_error(capsys: pytest.CaptureFixture[str]) -> None:
    args = argparse.Namespace(prefix="bad prefix!", log_level="INFO")
    assert _run(lambda svc, p: None, args=args) == 2
    assert "svc cannot start" in capsys.readouterr().err


def test_no_router_within_the_wait_exits_1_and_a_stop_while_waiting_exits_0(
    capsys: pytest.CaptureFixture[str],
) -> None:
    def timed_out(svc: runtime.Service, p: object) -> Bus:
        raise ConnectAbortedError("no Zenoh router answered within 0.5 s: connection refused")

    assert _run(lambda svc, p: None, connect=timed_out) == 1
    assert "no Zenoh router answered within 0.5 s" in capsys.readouterr().err

    def stopped(svc: runtime.Service, p: object) -> Bus:
        svc.stop.set()
        raise ConnectAbortedError("stopped before a Zenoh router answered")

    assert _run(lambda svc, p: None, connect=stopped) == 0


def test_a_refused_zenoh_config_exits_2_and_a_bus_refusal_1() -> None:
    assert _run(lambda svc, p: None, connect=_raise(ConfigError("--zenoh-config z.json5: bad"))) == 2
    assert _run(lambda svc, p: None, connect=_raise(BusError("zenoh refused the configuration"))) == 1


@pytest.mark.parametrize(
    ("serve", "status"),
    [
        (lambda svc, p: None, 0),
        (lambda svc, p: 3, 3),
        (_raise(BusError("session closed")), 1),
        (_raise(ServiceError("a required peer is missing")), 1),
    ],
)
def test_the_exit_status_of_serve(serve: Callable[[runtime.Service, object], int | None], status: int) -> None:
    assert _run(serve) == status


def test_a_bug_in_serve_propagates_after_the_clean_up() -> None:
    closed: list[str] = []

    def prepare(svc: runtime.Service) -> None:
        svc.on_exit(lambda: closed.append("prepared"))

    with pytest.raises(ZeroDivisionError):
        _run(_raise(ZeroDivisionError("bug")), prepare=prepare)
    assert closed == ["prepared"]


def test_clean_up_order_token_and_bus(capsys: pytest.CaptureFixture[str]) -> None:
    net = FakeNetwork()
    watcher = net.connect()
    events: list[str] = []
    buses: list[FakeBus] = []

    def connect(svc: runtime.Service, p: object) -> Bus:
        bus = net.connect()
        buses.append(bus)
        return bus

    def prepare(svc: runtime.Service) -> str:
        svc.on_exit(lambda: events.append(f"prepare's clean-up, bus closed: {buses[0].closed}"))
        return "ready"

    def serve(svc: runtime.Service, prepared: object) -> None:
        assert prepared == "ready"
        svc.declare_alive("svc", "s1")
        assert watcher.alive_tokens(svc.keys.all_alive()) == [svc.keys.alive("svc", "s1")]
        svc.on_exit(lambda: events.append(f"serve's clean-up, bus closed: {buses[0].closed}"))
        svc.on_exit(_raise(OSError("disk gone")), "the failing one")
        svc.counters.count("bad SensorFrame", "x")

    status = runtime.run_service(
        "svc", _args(), serve, prepare=prepare, connect=connect, logger=log, install_signals=False
    )
    assert status == 0
    assert events == ["serve's clean-up, bus closed: False", "prepare's clean-up, bus closed: True"]
    assert watcher.alive_tokens("**") == []  # the token is gone
    err = capsys.readouterr().err
    assert "closing the failing one failed: OSError: disk gone" in err  # logged; the others still ran
    assert "bad input: bad SensorFrame=1" in err  # the summary, once at the end


def test_bad_input_log_interval_comes_from_the_option() -> None:
    args = _args()
    args.bad_input_log_s = 0.0

    def serve(svc: runtime.Service, p: object) -> None:
        assert svc.counters.log_interval_s == 0.0

    assert _run(serve, args=args) == 0


def test_every_survives_a_failing_step_and_ends_on_a_bus_error() -> None:
    calls: list[int] = []

    def serve(svc: runtime.Service, p: object) -> None:
        def step() -> None:
            calls.append(len(calls))
            if len(calls) == 1:
                raise KeyError("injected")
            if len(calls) == 3:
                raise BusError("gone")

        svc.every(0.001, step, what="the test loop")
        pytest.fail("every() returned without a stop")

    counters: list[runtime.Counters] = []

    def prepare(svc: runtime.Service) -> None:
        counters.append(svc.counters)

    assert _run(serve, prepare=prepare) == 1
    assert calls == [0, 1, 2]
    assert counters[0].snapshot() == {"internal error in the test loop": 1}


def test_every_returns_when_stopped() -> None:
    def serve(svc: runtime.Service, p: object) -> None:
        threading.Timer(0.05, svc.stop.set).start()
        svc.every(0.01, lambda: None)

    assert _run(serve) == 0


def test_no_bus_before_connecting() -> None:
    def prepare(svc: runtime.Service) -> None:
        with pytest.raises(BusError, match="no bus before"):
            _ = svc.bus

    assert _run(lambda svc, p: None, prepare=prepare) == 0
