"""argparse types for numbers on the command line, over the argument checks of :mod:`common.validate`.

One rule for every subcommand: a number option is finite unless its help documents what ``inf`` means
(:func:`positive_or_inf_arg`); NaN is always refused. argparse names the option in its error message, and the
CLI exits 2 with it. Light on purpose (no Zenoh): the parsers are built before the services are imported.
"""

from __future__ import annotations

import argparse
from collections.abc import Callable

from common.errors import InvalidArgumentError
from common.validate import int_in_range, non_negative, positive

__all__ = ["int_arg", "non_negative_arg", "positive_arg", "positive_or_inf_arg"]


def _number(text: str) -> float:
    try:
        return float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number, got {text!r}") from None


def positive_arg(text: str) -> float:
    """argparse type: a finite number > 0 (inf and nan refused; argparse names the option in its message)."""
    try:
        return positive("value", _number(text))
    except InvalidArgumentError as exc:
        raise argparse.ArgumentTypeError(f"must be a finite number > 0, got {text!r}") from exc


def positive_or_inf_arg(text: str) -> float:
    """argparse type: a number > 0 or ``inf``, for the options whose help documents what inf means."""
    try:
        return positive("value", _number(text), allow_inf=True)
    except InvalidArgumentError as exc:
        raise argparse.ArgumentTypeError(f"must be a number > 0 or inf, got {text!r}") from exc


def non_negative_arg(text: str) -> float:
    """argparse type: a finite number >= 0 (inf and nan refused)."""
    try:
        return non_negative("value", _number(text))
    except InvalidArgumentError as exc:
        raise argparse.ArgumentTypeError(f"must be a finite number >= 0, got {text!r}") from exc


def int_arg(lo: int, hi: int, what: str = "an integer") -> Callable[[str], int]:
    """argparse type: decimal digits only (no sign, no spaces), an integer in [lo, hi]; ``what`` names the kind."""

    def parse(text: str) -> int:
        try:
            if not (text.isascii() and text.isdigit()):
                raise InvalidArgumentError("value", "not decimal digits")
            return int_in_range("value", int(text), lo, hi)
        except InvalidArgumentError:
            raise argparse.ArgumentTypeError(f"expected {what} in [{lo}, {hi}], got {text!r}") from None

    return parse
