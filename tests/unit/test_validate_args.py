"""One set of argument checks (common.validate) and the CLI types over them (services.args): no option of any
subcommand takes a bare int or float; every number option refuses nan, non-ASCII digits and (unless its help
documents it) inf, with a message naming the option; HOST:PORT is parsed by one function."""

from __future__ import annotations

import argparse
import dataclasses
import math
from collections.abc import Callable
from typing import Any

import numpy as np
import pytest
from hypothesis import example, given
from hypothesis import strategies as st

from common.errors import InvalidArgumentError
from common.validate import check_fields, int_in_range, non_negative, positive
from services.args import (
    NumberArg,
    float_arg,
    host_port_arg,
    int_arg,
    non_negative_arg,
    parse_host_port,
    positive_arg,
    positive_or_inf_arg,
)
from services.cli import SUBCOMMANDS


@pytest.mark.parametrize("bad", [0.0, -0.0, -1.0, math.nan, math.inf, -math.inf, "1", None, True])
def test_positive_refuses_and_names_the_argument(bad: object) -> None:
    with pytest.raises(InvalidArgumentError, match=r"^period_s: ") as info:
        positive("period_s", bad)
    assert info.value.argument == "period_s"


def test_positive_allows_inf_only_when_asked() -> None:
    assert positive("speed", math.inf, allow_inf=True) == math.inf
    assert positive("speed", 2, allow_inf=True) == 2.0
    for bad in (math.nan, -math.inf, 0.0):
        with pytest.raises(InvalidArgumentError, match="speed"):
            positive("speed", bad, allow_inf=True)


@given(st.floats(allow_nan=True, allow_infinity=True))
@example(-0.0)
@example(5e-324)
def test_non_negative_is_finite_and_at_least_zero(x: float) -> None:
    if math.isfinite(x) and x >= 0:
        out = non_negative("guard_s", x)
        assert out == x
        assert math.copysign(1.0, out) == 1.0  # -0.0 comes back as 0.0
    else:
        with pytest.raises(InvalidArgumentError, match="guard_s"):
            non_negative("guard_s", x)


@pytest.mark.parametrize(("value", "ok"), [(1, True), (4096, True), (0, False), (4097, False), (np.int64(3), True)])
def test_int_in_range(value: object, ok: bool) -> None:
    if ok:
        assert int_in_range("slices", value, 1, 4096) == int(value)  # type: ignore[call-overload]
    else:
        with pytest.raises(InvalidArgumentError, match=r"slices: must lie in \[1, 4096\]"):
            int_in_range("slices", value, 1, 4096)


@pytest.mark.parametrize("bad", [True, 1.0, "1", None])
def test_int_in_range_refuses_non_integers(bad: object) -> None:
    with pytest.raises(InvalidArgumentError, match="slices: expected an integer"):
        int_in_range("slices", bad, 1, 4096)


@dataclasses.dataclass(frozen=True, slots=True)
class _Params:
    period_s: float = 1.0
    margin_m: float = 0.0
    offset_m: float = -3.0
    windows: int = 5
    speed: float = 1.0

    def __post_init__(self) -> None:
        check_fields(
            self,
            positive=("period_s", "speed"),
            non_negative=("margin_m",),
            finite=("offset_m",),
            ints={"windows": (1, 60)},
            allow_inf=("speed",),
            store=True,
        )


@pytest.mark.parametrize(
    ("field", "bad", "message"),
    [
        ("period_s", 0.0, r"^period_s: must be > 0, got 0\.0$"),
        ("period_s", math.inf, r"^period_s: must be finite"),
        ("speed", math.nan, r"^speed: must be finite"),
        ("speed", -math.inf, r"^speed: must be > 0, got -inf$"),
        ("margin_m", -1.0, r"^margin_m: must be >= 0, got -1\.0$"),
        ("margin_m", math.inf, r"^margin_m: must be finite"),
        ("offset_m", math.nan, r"^offset_m: must be finite"),
        ("offset_m", "1", r"^offset_m: expected a real number, got str$"),
        ("windows", 0, r"^windows: must lie in \[1, 60\], got 0$"),
        ("windows", 2.0, r"^windows: expected an integer, got float$"),
        ("windows", True, r"^windows: expected an integer, got bool$"),
    ],
)
def test_check_fields_names_the_field(field: str, bad: object, message: str) -> None:
    with pytest.raises(InvalidArgumentError, match=message) as info:
        _Params(**{field: bad})  # type: ignore[arg-type]
    assert info.value.argument == field


def test_check_fields_stores_plain_values_in_a_frozen_slotted_dataclass() -> None:
    given: dict[str, Any] = {
        "period_s": np.float32(2.5),
        "margin_m": -0.0,
        "offset_m": np.int64(-4),
        "windows": np.int64(7),
        "speed": math.inf,
    }
    params = _Params(**given)
    assert type(params.period_s) is float
    assert params.period_s == 2.5
    assert math.copysign(1.0, params.margin_m) == 1.0  # -0.0 stored as 0.0
    assert type(params.offset_m) is float
    assert params.offset_m == -4.0
    assert type(params.windows) is int
    assert params.windows == 7
    assert params.speed == math.inf


def test_check_fields_without_store_leaves_the_values() -> None:
    @dataclasses.dataclass
    class Loose:
        a: object = 3

        def __post_init__(self) -> None:
            check_fields(self, positive=("a",))

    assert type(Loose().a) is int


@pytest.mark.parametrize("text", ["inf", "-inf", "nan", "infinity", "0", "-1", "x", "", "٣", "1_0", " 1", "0x1"])
def test_positive_arg_refuses(text: str) -> None:
    with pytest.raises(argparse.ArgumentTypeError, match=r"must be a finite number > 0, got "):
        positive_arg(text)


@pytest.mark.parametrize("text", ["inf", "nan", "-0.5", "x", "٣", "１"])
def test_non_negative_arg_refuses(text: str) -> None:
    with pytest.raises(argparse.ArgumentTypeError, match=r"must be a finite number >= 0"):
        non_negative_arg(text)


def test_number_args_accept() -> None:
    assert positive_arg("2.5") == 2.5
    assert positive_arg("1e3") == 1000.0
    assert positive_arg(".5") == 0.5
    assert non_negative_arg("0") == 0.0
    assert math.copysign(1.0, non_negative_arg("-0")) == 1.0
    assert positive_or_inf_arg("inf") == math.inf
    assert positive_or_inf_arg("Infinity") == math.inf
    for bad in ("nan", "-inf", "0", "٣"):
        with pytest.raises(argparse.ArgumentTypeError, match=r"must be a number > 0 or inf"):
            positive_or_inf_arg(bad)


def test_float_arg_bounds() -> None:
    wind = float_arg(0.0, 40.0, lo_open=True)
    assert wind("40") == 40.0
    for bad in ("0", "40.5", "inf", "nan"):
        with pytest.raises(argparse.ArgumentTypeError, match=r"must be a finite number in \(0, 40\]"):
            wind(bad)
    assert float_arg(-180.0, 180.0)("-180") == -180.0


@pytest.mark.parametrize("text", ["-1", "+1", " 1", "1.0", "٣", "１", "65536", "", "1" * 5000])
def test_int_arg_refuses(text: str) -> None:
    with pytest.raises(argparse.ArgumentTypeError, match=r"expected a UDP port in \[0, 65535\]"):
        int_arg(0, 65535, "a UDP port")(text)


# -- HOST:PORT ------------------------------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("text", "expected"),
    [("127.0.0.1:8080", ("127.0.0.1", 8080)), ("[::1]:1", ("::1", 1)), ("h:65535", ("h", 65535))],
)
def test_parse_host_port(text: str, expected: tuple[str, int]) -> None:
    assert parse_host_port("--x", text) == expected
    assert host_port_arg()(text) == expected


@pytest.mark.parametrize("text", ["h", "h:", ":80", "h:0", "h:65536", "h:٣", "h:-1", "h:+80", "h: 80", "a b:80"])
def test_parse_host_port_refuses_naming_the_option(text: str) -> None:
    with pytest.raises(InvalidArgumentError, match=r"^--udp: expected HOST:PORT with a port in \[1, 65535\]"):
        parse_host_port("--udp", text)
    with pytest.raises(argparse.ArgumentTypeError):
        host_port_arg()(text)


def test_port_0_only_where_asked() -> None:
    assert parse_host_port("--http", "127.0.0.1:0", allow_port_0=True) == ("127.0.0.1", 0)
    with pytest.raises(InvalidArgumentError, match=r"\[0, 65535\] \(0 = any free port\)"):
        parse_host_port("--http", "127.0.0.1:65536", allow_port_0=True)


@given(st.text(max_size=12))
@example("h:٣٣")
@example("h:00080")
def test_every_host_port_parser_agrees(text: str) -> None:
    """The parsers of sim --udp, sim --nmea-out, demo --listen, bridge links, monitor --http and the traffic
    inputs accept exactly what parse_host_port accepts (port 0 only for monitor --http)."""
    from common.errors import ConfigError, ServiceError
    from services.bridge.links import parse_spec
    from services.demo.orchestrate import parse_tcp_endpoint
    from services.monitor.web import parse_http_address
    from services.sim.nmea_out import nmea_out_arg
    from services.sim.service import udp_target_arg
    from services.traffic.inputs import parse_host_port as traffic_host_port

    def ok(f: Callable[[], object]) -> bool:
        try:
            f()
        except (argparse.ArgumentTypeError, InvalidArgumentError, ConfigError, ServiceError):
            return False
        return True

    expected = ok(lambda: parse_host_port("x", text))
    assert ok(lambda: udp_target_arg(text)) == expected
    assert ok(lambda: nmea_out_arg(f"b1={text}")) == expected
    assert ok(lambda: parse_tcp_endpoint(f"tcp/{text}")) == expected
    assert ok(lambda: parse_spec(f"udp:{text}")) == expected
    assert ok(lambda: parse_spec(f"tcp:{text}")) == expected
    assert ok(lambda: traffic_host_port("--tcp", text)) == expected
    assert ok(lambda: parse_http_address(text)) == ok(lambda: parse_host_port("x", text, allow_port_0=True))


# -- every subcommand's parser --------------------------------------------------------------------------------


def _parsers() -> dict[str, Callable[[], argparse.ArgumentParser]]:
    from services.acl import build_parser as acl
    from services.boat.service import build_parser as boat
    from services.bridge.service import build_parser as bridge
    from services.demo import build_parser as demo
    from services.monitor.service import build_parser as monitor
    from services.offline import build_parser as offline
    from services.plot.render import build_parser as plot
    from services.replay.service import build_parser as replay
    from services.router import build_parser as router
    from services.signalk.service import build_parser as signalk
    from services.sim.service import build_parser as sim
    from services.traffic.service import build_parser as traffic

    return {
        "acl": acl,
        "boat": boat,
        "bridge": bridge,
        "demo": demo,
        "monitor": monitor,
        "offline": offline,
        "plot": plot,
        "replay": replay,
        "router": router,
        "signalk": signalk,
        "sim": sim,
        "traffic": traffic,
    }


#: The number options whose help documents what inf means.
INF_ALLOWED = {("sim", "--speed"), ("replay", "--speed")}
#: Number options whose value is not a plain number (FIELD=SECONDS): their type calls a NumberArg inside.
COMPOSITE = {("bridge", "--max-age")}


def test_every_subcommand_has_its_parser_here() -> None:
    assert set(_parsers()) == set(SUBCOMMANDS), "a subcommand's parser is missing from this test"


def _options(name: str) -> list[argparse.Action]:
    return [a for a in _parsers()[name]()._actions if a.option_strings]


@pytest.mark.parametrize("name", sorted(SUBCOMMANDS))
def test_no_option_takes_a_bare_int_or_float(name: str) -> None:
    bare = [a.option_strings[-1] for a in _options(name) if a.type in (int, float)]
    assert not bare, f"sailfleet {name}: {bare} take a bare int/float (use a services.args type)"
    # A number default with a type that is not one of services.args: a hand-written number parser.
    hand = [
        a.option_strings[-1]
        for a in _options(name)
        if isinstance(a.default, int | float)
        and not isinstance(a.default, bool)
        and a.type is not None
        and not isinstance(a.type, NumberArg)
    ]
    assert not hand, f"sailfleet {name}: {hand} parse numbers by hand (use a services.args type)"


def _refused(parser: argparse.ArgumentParser, option: str, value: str) -> str:
    parser.exit_on_error = False
    with pytest.raises(argparse.ArgumentError) as info:
        parser.parse_known_args([f"{option}={value}"])
    return str(info.value)


@pytest.mark.parametrize("name", sorted(SUBCOMMANDS))
def test_every_number_option_refuses_nan_inf_and_foreign_digits_naming_it(name: str) -> None:
    numbers = [a for a in _options(name) if isinstance(a.type, NumberArg)]
    for action in numbers:
        option = action.option_strings[-1]
        assert action.type is not positive_or_inf_arg or (name, option) in INF_ALLOWED, option
        if (name, option) in INF_ALLOWED:
            assert "inf" in (action.help or ""), f"{name} {option} accepts inf without saying what it means"
        bad = ["nan", "NaN", "٣", "１", "1_0"] + ([] if (name, option) in INF_ALLOWED else ["inf", "-inf"])
        for value in bad:
            message = _refused(_parsers()[name](), option, value)
            assert option in message, f"sailfleet {name} {option}={value}: {message!r} does not name the option"
    for name_, option in COMPOSITE:
        if name_ == name:
            for value in ("wind=nan", "wind=inf", "wind=٣"):
                assert option in _refused(_parsers()[name](), option, value)
