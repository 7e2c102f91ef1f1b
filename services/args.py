"""argparse types for numbers and addresses on the command line, with the argument rules of :mod:`common.validate`.

One rule for every subcommand, the rule of :func:`common.validate.positive`, :func:`~common.validate.non_negative`
and :func:`~common.validate.int_in_range`: a number option is finite unless its help documents what ``inf`` means
(:data:`positive_or_inf_arg`); NaN is always refused; a number is written in ASCII (``float`` and ``int`` would
take ``'٣'`` as 3); an integer is decimal digits only. Every number type is a :class:`NumberArg`, so a test can
check that no option of any subcommand takes a bare ``int`` or ``float``. argparse names the option in its error
message, and the CLI exits 2 with it.

``HOST:PORT`` is parsed by :func:`parse_host_port` alone (an argparse type over it: :func:`host_port_arg`); port 0
only where binding to it means "any free port" (``allow_port_0``).

Standard library only (and :mod:`common.errors`, :mod:`common.limits`), so not over :mod:`common.validate`,
which needs numpy: the parsers are built before the services are imported, and ``sailfleet acl`` must run on a
host without the dependencies (deploy/zenoh/acl/make_acl.py).
"""

from __future__ import annotations

import argparse
import math
import re
from collections.abc import Callable
from typing import Final

from common.errors import InvalidArgumentError
from common.limits import SEED_MAX

__all__ = [
    "RUN_MAX",
    "FloatArg",
    "IntArg",
    "NumberArg",
    "float_arg",
    "host_port_arg",
    "int_arg",
    "non_negative_arg",
    "parse_host_port",
    "positive_arg",
    "positive_or_inf_arg",
    "run_arg",
    "seed_arg",
]

#: The largest run number a recording can hold (SQLite's INTEGER PRIMARY KEY).
RUN_MAX: Final = 2**63 - 1
_PORT_MAX: Final = 65535

# A decimal number in ASCII (what float() takes, less Unicode digits, underscores and surrounding spaces), or a
# spelling of inf/nan, which the checks then refuse or allow with their own message.
_DECIMAL: Final = re.compile(r"[+-]?(?:[0-9]+\.?[0-9]*|\.[0-9]+)(?:[eE][+-]?[0-9]+)?|[+-]?(?:inf|infinity|nan)", re.I)
_DIGITS: Final = re.compile(r"[0-9]+")


class NumberArg:
    """Base of the argparse number types: ``type=`` an instance, called with the option's text."""

    what: str

    def __repr__(self) -> str:  # argparse's usage and error texts name the type by it
        return self.what


class FloatArg(NumberArg):
    """A float in [lo, hi] ((lo, hi] with ``lo_open``), finite unless ``allow_inf`` (then +inf too; NaN never)."""

    def __init__(self, lo: float = -math.inf, hi: float = math.inf, *, lo_open: bool = False, allow_inf: bool = False):
        self.lo, self.hi, self.lo_open, self.allow_inf = lo, hi, lo_open, allow_inf
        finite = "a number" if allow_inf else "a finite number"
        if lo == -math.inf and hi == math.inf:
            self.what = finite
        elif hi == math.inf:
            self.what = f"{finite} {'>' if lo_open else '>='} {lo:g}" + (" or inf" if allow_inf else "")
        else:
            self.what = f"{finite} in {'(' if lo_open else '['}{lo:g}, {hi:g}]"

    def __call__(self, text: str) -> float:
        try:
            if not _DECIMAL.fullmatch(text):
                raise InvalidArgumentError("value", "not a decimal number")
            value = float(text)
            if math.isnan(value) or (math.isinf(value) and not (self.allow_inf and value > 0)):
                raise InvalidArgumentError("value", "not finite")
            if not ((self.lo < value) if self.lo_open else (self.lo <= value)) or not value <= self.hi:
                raise InvalidArgumentError("value", "out of range")
        except InvalidArgumentError:
            raise argparse.ArgumentTypeError(f"must be {self.what}, got {text!r}") from None
        return value + 0.0  # -0 is 0


class IntArg(NumberArg):
    """Decimal digits only (no sign, no spaces, ASCII), an integer in [lo, hi]; ``what`` names the kind."""

    def __init__(self, lo: int, hi: int, what: str = "an integer"):
        self.lo, self.hi, self.kind = lo, hi, what
        self.what = f"{what} in [{lo}, {hi}]"

    def __call__(self, text: str) -> int:
        try:
            # The length guard first: int() of more than 4300 digits raises, and nothing here needs 20.
            if len(text) > 40 or not _DIGITS.fullmatch(text):
                raise InvalidArgumentError("value", "not decimal digits")
            value = int(text)
            if not self.lo <= value <= self.hi:
                raise InvalidArgumentError("value", "out of range")
        except InvalidArgumentError:
            raise argparse.ArgumentTypeError(f"expected {self.what}, got {text!r}") from None
        return value


#: argparse type: a finite number > 0 (inf and nan refused; argparse names the option in its message).
positive_arg: Final = FloatArg(0.0, lo_open=True)
#: argparse type: a number > 0 or ``inf``, for the options whose help documents what inf means.
positive_or_inf_arg: Final = FloatArg(0.0, lo_open=True, allow_inf=True)
#: argparse type: a finite number >= 0 (inf and nan refused).
non_negative_arg: Final = FloatArg(0.0)
#: argparse type: a random seed, an integer in [0, SEED_MAX] as a scenario's ``seed``.
seed_arg: Final = IntArg(0, SEED_MAX, "a seed")
#: argparse type: the number of a recorded run (>= 1).
run_arg: Final = IntArg(1, RUN_MAX, "a run number")


def int_arg(lo: int, hi: int, what: str = "an integer") -> IntArg:
    """argparse type: decimal digits only (no sign, no spaces), an integer in [lo, hi]; ``what`` names the kind."""
    return IntArg(lo, hi, what)


def float_arg(lo: float, hi: float, *, lo_open: bool = False) -> FloatArg:
    """argparse type: a finite number in [lo, hi], or (lo, hi] with ``lo_open``."""
    return FloatArg(lo, hi, lo_open=lo_open)


def parse_host_port(name: str, text: str, *, allow_port_0: bool = False) -> tuple[str, int]:
    """``HOST:PORT`` (``[v6]:PORT`` for IPv6) -> (host, port), the port in [1, 65535] ([0, 65535] with
    ``allow_port_0``, for an address to bind where 0 means any free port).

    Raises:
        InvalidArgumentError: naming ``name`` (the option, e.g. ``--http``), for a missing host or port, a port
            that is not ASCII decimal digits or out of range, or a host with spaces.
    """
    host, sep, port = text.rpartition(":")
    host = host.strip("[]")
    lo = 0 if allow_port_0 else 1
    if (
        not sep
        or not host
        or any(c.isspace() for c in host)
        or len(port) > 5
        or not _DIGITS.fullmatch(port)
        or not lo <= int(port) <= _PORT_MAX
    ):
        free = " (0 = any free port)" if allow_port_0 else ""
        raise InvalidArgumentError(name, f"expected HOST:PORT with a port in [{lo}, {_PORT_MAX}]{free}, got {text!r}")
    return host, int(port)


def host_port_arg(*, allow_port_0: bool = False) -> Callable[[str], tuple[str, int]]:
    """argparse type over :func:`parse_host_port`: ``HOST:PORT`` -> (host, port)."""

    def parse(text: str) -> tuple[str, int]:
        try:
            return parse_host_port("value", text, allow_port_0=allow_port_0)
        except InvalidArgumentError as exc:
            raise argparse.ArgumentTypeError(exc.problem) from None

    return parse
