"""Argument checks shared by every layer: each raises ``ValueError`` naming the argument.

A bad input is refused where it enters, with the parameter's name and the allowed values, so
no error surfaces from deep inside NumPy or MuJoCo. Numbers are real numbers: ``bool``,
strings, complex numbers and arbitrary objects are refused; NumPy scalars are accepted.
"""

from __future__ import annotations

import math
import numbers
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
from numpy.typing import NDArray

__all__ = [
    "attributes",
    "choice",
    "flag",
    "mapping",
    "real",
    "real_array",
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


def real_array(name: str, value: object, what: str) -> NDArray[np.float64]:
    """``value`` as a float64 array if it is a real number or an array of real numbers.

    Accepted: Python ints and floats, NumPy integer and floating scalars and arrays, lists of
    them. Refused (``ValueError``, the message saying ``what`` is wanted): None, bools, strings,
    bytes, complex numbers, and anything NumPy holds as another dtype (objects, ragged lists).
    NaN and infinities pass: the caller decides what they mean.
    """
    if type(value) is np.ndarray and value.dtype.kind == "f":  # the common case, fast
        return value.astype(np.float64, copy=False)
    if value is None or isinstance(
        value, (bool, np.bool_, str, bytes, complex, np.complexfloating)
    ):
        raise ValueError(f"{name}={value!r} must be {what}")
    try:
        arr = np.asarray(value)
    except (TypeError, ValueError):  # a ragged list, an object NumPy cannot hold
        raise ValueError(f"{name}={value!r} must be {what}") from None
    if arr.dtype.kind not in "iuf":
        raise ValueError(f"{name}={value!r} ({arr.dtype} values) must be {what}")
    return arr.astype(np.float64, copy=False)


def flag(name: str, value: object) -> bool:
    """``value`` if it is True or False (a Python or NumPy bool; not 0, 1 or a string)."""
    if not isinstance(value, (bool, np.bool_)):
        raise ValueError(f"{name}={value!r} must be True or False")
    return bool(value)


def mapping(name: str, value: object) -> dict[str, Any]:
    """``value`` as a dict if it is None (an empty dict) or a mapping with string keys."""
    if value is None:
        return {}
    if not isinstance(value, Mapping) or not all(isinstance(k, str) for k in value):
        raise ValueError(
            f"{name}={value!r} must be None or a mapping of parameter names to values "
            "(a dict such as {'amplitude': 0.1})"
        )
    return dict(value)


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
    obj: object,
    *,
    positive: Sequence[str] = (),
    non_negative: Sequence[str] = (),
    finite: Sequence[str] = (),
    flags: Sequence[str] = (),
) -> None:
    """Check a parameter object's named attributes: those in ``positive`` finite and > 0, those
    in ``non_negative`` finite and >= 0, those in ``finite`` finite, those in ``flags`` True or
    False; the message names ``Class.attribute``."""
    owner = type(obj).__name__
    for names, check in (
        (positive, _positive),
        (non_negative, _non_negative),
        (finite, _finite),
        (flags, flag),
    ):
        for name in names:
            check(f"{owner}.{name}", getattr(obj, name))


# The checks, under names attributes() keeps (its keyword arguments shadow them).
_positive, _non_negative, _finite = positive, non_negative, finite
