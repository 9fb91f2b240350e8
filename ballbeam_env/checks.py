"""Argument checks shared by every layer: each raises ``ValueError`` naming the argument.

A bad input is refused where it enters, with the parameter's name and the allowed values, so
no error surfaces from deep inside NumPy or MuJoCo. Numbers are real numbers: ``bool``,
strings, complex numbers and arbitrary objects are refused; NumPy scalars are accepted.
"""

from __future__ import annotations

import math
import numbers
from collections.abc import Sequence
from typing import Any

import numpy as np
from numpy.typing import NDArray

__all__ = [
    "attributes",
    "choice",
    "real",
    "finite",
    "positive",
    "non_negative",
    "positive_int",
    "vector",
]


def choice(name: str, value: object, allowed: Sequence[Any]) -> Any:
    """``value`` if it is one of ``allowed`` (compared by equality, strings only as strings)."""
    if isinstance(value, str) or all(not isinstance(a, str) for a in allowed):
        try:
            if value in allowed:
                return value
        except TypeError:  # an unhashable or incomparable value
            pass
    raise ValueError(
        f"{name}={value!r} is not valid; allowed values: {', '.join(map(repr, allowed))}"
    )


def real(name: str, value: object, what: str = "a real number") -> float:
    """``value`` as a float if it is a real number (int, float, NumPy scalar; not bool)."""
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, numbers.Real):
        raise ValueError(f"{name}={value!r} must be {what}")
    return float(value)


def finite(name: str, value: object) -> float:
    """A finite real number."""
    v = real(name, value, "a finite real number")
    if not math.isfinite(v):
        raise ValueError(f"{name}={value!r} must be a finite real number")
    return v


def positive(name: str, value: object) -> float:
    """A finite real number > 0."""
    v = real(name, value, "a finite positive number")
    if not (math.isfinite(v) and v > 0.0):
        raise ValueError(f"{name}={value!r} must be a finite positive number")
    return v


def non_negative(name: str, value: object) -> float:
    """A finite real number >= 0."""
    v = real(name, value, "a finite number >= 0")
    if not (math.isfinite(v) and v >= 0.0):
        raise ValueError(f"{name}={value!r} must be a finite number >= 0")
    return v


def positive_int(name: str, value: object, unit: str = "") -> int:
    """An integer > 0 (Python or NumPy integer; not bool)."""
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, numbers.Integral) or value <= 0:
        suffix = f" {unit}" if unit else ""
        raise ValueError(f"{name}={value!r} must be a positive integer{suffix}")
    return int(value)


def vector(name: str, value: object, n: int, dtype: type = float) -> NDArray[Any]:
    """``value`` as a finite 1-D array of ``n`` numbers."""
    try:
        arr = np.asarray(value, dtype=dtype)
    except (TypeError, ValueError):
        raise ValueError(f"{name}={value!r} must be a sequence of {n} numbers") from None
    if arr.shape != (n,) or not np.all(np.isfinite(arr)):
        raise ValueError(f"{name}={value!r} must be a sequence of {n} finite numbers")
    return arr


def attributes(
    obj: object, *, positive: Sequence[str] = (), non_negative: Sequence[str] = ()
) -> None:
    """Check a parameter object's named attributes: those in ``positive`` finite and > 0, those
    in ``non_negative`` finite and >= 0; the message names ``Class.attribute``."""
    owner = type(obj).__name__
    for name in positive:
        _positive(f"{owner}.{name}", getattr(obj, name))
    for name in non_negative:
        _non_negative(f"{owner}.{name}", getattr(obj, name))


_positive, _non_negative = positive, non_negative  # the checks, under names attributes() keeps
