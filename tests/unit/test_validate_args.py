"""One set of argument checks (common.validate) and the CLI number types over them (services.args): every
subcommand refuses nan and inf for its number options, except the options whose help documents inf."""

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
from services.args import int_arg, non_negative_arg, positive_arg, positive_or_inf_arg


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


@pytest.mark.parametrize("text", ["inf", "-inf", "nan", "infinity", "0", "-1", "x", ""])
def test_positive_arg_refuses(text: str) -> None:
    with pytest.raises(argparse.ArgumentTypeError):
        positive_arg(text)


@pytest.mark.parametrize("text", ["inf", "nan", "-0.5", "x"])
def test_non_negative_arg_refuses(text: str) -> None:
    with pytest.raises(argparse.ArgumentTypeError):
        non_negative_arg(text)


def test_number_args_accept() -> None:
    assert positive_arg("2.5") == 2.5
    assert non_negative_arg("0") == 0.0
    assert non_negative_arg("-0") == 0.0
    assert positive_or_inf_arg("inf") == math.inf
    with pytest.raises(argparse.ArgumentTypeError):
        positive_or_inf_arg("nan")


@pytest.mark.parametrize("text", ["-1", "+1", " 1", "1.0", "٣", "65536", ""])
def test_int_arg_refuses(text: str) -> None:
    with pytest.raises(argparse.ArgumentTypeError, match=r"expected a UDP port in \[0, 65535\]"):
        int_arg(0, 65535, "a UDP port")(text)


def _parsers() -> dict[str, Callable[[], argparse.ArgumentParser]]:
    from services.boat.service import build_parser as boat
    from services.bridge.service import build_parser as bridge
    from services.demo import build_parser as demo
    from services.offline import build_parser as offline
    from services.replay.service import build_parser as replay
    from services.signalk.service import build_parser as signalk
    from services.sim.service import build_parser as sim
    from services.traffic.service import build_parser as traffic

    return {
        "boat": boat,
        "bridge": bridge,
        "demo": demo,
        "offline": offline,
        "replay": replay,
        "signalk": signalk,
        "sim": sim,
        "traffic": traffic,
    }


#: The number options whose help documents what inf means.
INF_ALLOWED = {("sim", "--speed"), ("replay", "--speed")}


@pytest.mark.parametrize("name", sorted(_parsers()))
def test_every_number_option_refuses_nan_and_inf_unless_documented(name: str) -> None:
    parser = _parsers()[name]()
    checked = 0
    for action in parser._actions:
        if action.type not in (positive_arg, non_negative_arg, positive_or_inf_arg) or not action.option_strings:
            continue
        option = action.option_strings[-1]
        checked += 1
        assert action.type is not positive_or_inf_arg or (name, option) in INF_ALLOWED, option
        if (name, option) in INF_ALLOWED:
            assert "inf" in (action.help or ""), f"{name} {option} accepts inf without saying what it means"
        for bad in ("nan", "inf") if (name, option) not in INF_ALLOWED else ("nan",):
            with pytest.raises(argparse.ArgumentTypeError):
                action.type(bad)
    assert checked > 0, f"{name}: no number options found"
