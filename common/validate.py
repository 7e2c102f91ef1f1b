"""Argument checks at the boundary of the pure functions.

Every check raises :class:`common.errors.InvalidArgumentError` naming the argument, so bad input never turns
into a silent NaN command or a traceback from deep inside numpy.
"""

from __future__ import annotations

import math
from collections.abc import Collection, Iterable, Mapping
from typing import Any

import numpy as np
from numpy.typing import NDArray

from common.errors import InvalidArgumentError

__all__ = [
    "check_fields",
    "finite_array",
    "finite_float",
    "finite_point",
    "float_in_range",
    "int_in_range",
    "non_negative",
    "positive",
]


def finite_float(name: str, value: object) -> float:
    """Return ``value`` as a float; raise InvalidArgumentError naming ``name`` if it is not a finite real."""
    if type(value) is float and math.isfinite(value):  # the common case first, far cheaper than the checks below
        return value
    if isinstance(value, bool) or not isinstance(value, int | float | np.floating | np.integer):
        raise InvalidArgumentError(name, f"expected a real number, got {type(value).__name__}")
    try:
        out = float(value)
    except OverflowError:  # an int beyond the float range, e.g. 10**400
        raise InvalidArgumentError(name, "too large for a float") from None
    if not math.isfinite(out):
        raise InvalidArgumentError(name, f"must be finite, got {out!r}")
    return out


def float_in_range(name: str, value: object, lo: float, hi: float) -> float:
    """Return ``value`` as a finite float in the closed range [lo, hi], or raise InvalidArgumentError."""
    out = finite_float(name, value)
    if not lo <= out <= hi:
        raise InvalidArgumentError(name, f"must lie in [{lo}, {hi}], got {out!r}")
    return out


def _real(name: str, value: object, *, allow_inf: bool) -> float:
    if not allow_inf:
        return finite_float(name, value)
    if isinstance(value, float) and math.isinf(value):
        return value
    return finite_float(name, value)


def positive(name: str, value: object, *, allow_inf: bool = False) -> float:
    """Return ``value`` as a float > 0, or raise InvalidArgumentError naming ``name``.

    NaN is always refused; +inf only with ``allow_inf`` (for an option that documents it, e.g. "inf = unpaced").
    """
    out = _real(name, value, allow_inf=allow_inf)
    if not out > 0:
        raise InvalidArgumentError(name, f"must be > 0, got {out!r}")
    return out


def non_negative(name: str, value: object, *, allow_inf: bool = False) -> float:
    """Return ``value`` as a float >= 0 (``-0.0`` becomes ``0.0``), or raise InvalidArgumentError naming ``name``.

    NaN is always refused; +inf only with ``allow_inf``.
    """
    out = _real(name, value, allow_inf=allow_inf)
    if not out >= 0:
        raise InvalidArgumentError(name, f"must be >= 0, got {out!r}")
    return out + 0.0


def int_in_range(name: str, value: object, lo: int, hi: int) -> int:
    """Return ``value`` if it is an int (not a bool) in the closed range [lo, hi], or raise InvalidArgumentError."""
    if isinstance(value, bool) or not isinstance(value, int | np.integer):
        raise InvalidArgumentError(name, f"expected an integer, got {type(value).__name__}")
    out = int(value)
    if not lo <= out <= hi:
        raise InvalidArgumentError(name, f"must lie in [{lo}, {hi}], got {out!r}")
    return out


def finite_point(name: str, value: Any) -> tuple[float, float]:
    """Return a 2-vector (tuple or array of shape (2,)) as two finite floats, or raise InvalidArgumentError."""
    try:
        first, second = value
    except (TypeError, ValueError):
        raise InvalidArgumentError(name, "expected a pair of numbers of shape (2,)") from None
    return finite_float(f"{name}[0]", first), finite_float(f"{name}[1]", second)


def finite_array(name: str, value: Any, *, last_dims: tuple[int, ...] = ()) -> NDArray[np.float64]:
    """Return ``value`` as a float64 array whose trailing shape is ``last_dims``, every entry finite.

    Raises:
        InvalidArgumentError: naming ``name``, for a wrong shape, a non-numeric entry, NaN or infinity.
    """
    try:
        arr = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError):
        raise InvalidArgumentError(name, "expected an array of real numbers") from None
    if last_dims and (arr.ndim < len(last_dims) or arr.shape[arr.ndim - len(last_dims) :] != last_dims):
        raise InvalidArgumentError(name, f"expected trailing shape {last_dims}, got shape {arr.shape}")
    if not np.all(np.isfinite(arr)):
        bad = np.argwhere(~np.isfinite(arr))[0]
        raise InvalidArgumentError(name, f"must be finite, found {arr[tuple(bad)]!r} at index {tuple(bad)}")
    return arr


def check_fields(
    obj: object,
    *,
    positive: Iterable[str] = (),
    non_negative: Iterable[str] = (),
    finite: Iterable[str] = (),
    ints: Mapping[str, tuple[int, int]] | None = None,
    allow_inf: Collection[str] = (),
    store: bool = False,
) -> None:
    """Check the named attributes of a parameter object (a dataclass's ``__post_init__``), one rule per group:

    ``positive`` (finite float > 0), ``non_negative`` (finite float >= 0), ``finite`` (any finite float),
    ``ints`` (name -> closed range ``(lo, hi)``, an int that is not a bool). A name in ``allow_inf`` may also be
    +inf (positive and non_negative only; NaN is always refused). With ``store`` each checked value is written
    back as what the check returned (a plain ``float`` or ``int``, ``-0.0`` as ``0.0``), through
    ``object.__setattr__`` so that frozen and slotted dataclasses work too: numpy scalars or ints a caller
    gave then never leak into the arithmetic.

    Groups are checked in the order above, names in the order given; relations between fields (``a <= b``)
    stay with the class, after this call.

    Raises:
        InvalidArgumentError: naming the first field that breaks its rule (the messages of :func:`positive`,
            :func:`non_negative`, :func:`finite_float`, :func:`int_in_range`).
    """
    checked: list[tuple[str, float | int]] = []
    for name in positive:
        checked.append((name, _positive(name, getattr(obj, name), allow_inf=name in allow_inf)))
    for name in non_negative:
        checked.append((name, _non_negative(name, getattr(obj, name), allow_inf=name in allow_inf)))
    for name in finite:
        checked.append((name, finite_float(name, getattr(obj, name))))
    for name, (lo, hi) in (ints or {}).items():
        checked.append((name, int_in_range(name, getattr(obj, name), lo, hi)))
    if store:
        for name, value in checked:
            object.__setattr__(obj, name, value)


# check_fields' keyword arguments shadow the checks of the same name inside it.
_positive = positive
_non_negative = non_negative
