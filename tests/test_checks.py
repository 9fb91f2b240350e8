"""The shared argument checks: real numbers only, the argument's name in every message."""

from __future__ import annotations

import math
import types

import numpy as np
import pytest

from ballbeam_env import checks


@pytest.mark.parametrize("bad", ["0.5", 0.5 + 1j, True, None, object(), [1.0]])
def test_real_refuses_what_is_not_a_real_number(bad: object) -> None:
    with pytest.raises(ValueError, match=r"^gain="):
        checks.real("gain", bad)


def test_numpy_scalars_are_real_numbers() -> None:
    assert checks.positive("gain", np.float32(0.5)) == 0.5
    assert checks.positive_int("n", np.int64(3)) == 3
    assert checks.finite("x", np.float64(-2.0)) == -2.0


@pytest.mark.parametrize(
    ("fn", "bad"),
    [
        (checks.positive, 0.0),
        (checks.positive, float("inf")),
        (checks.non_negative, -1e-9),
        (checks.finite, float("nan")),
        (checks.positive_int, 0),
        (checks.positive_int, 2.0),
    ],
)
def test_ranges(fn, bad: object) -> None:
    with pytest.raises(ValueError, match=r"^v="):
        fn("v", bad)


def test_choice_lists_the_allowed_values() -> None:
    assert checks.choice("mode", "adc", ("sensor", "adc")) == "adc"
    with pytest.raises(ValueError, match=r"mode='x'.*'sensor', 'adc'"):
        checks.choice("mode", "x", ("sensor", "adc"))
    with pytest.raises(ValueError, match="mode="):
        checks.choice("mode", ["adc"], ("sensor", "adc"))


def test_vector_shape_and_finiteness() -> None:
    np.testing.assert_array_equal(checks.vector("p", [1, 2], 2), [1.0, 2.0])
    for bad in ([1.0], [1.0, np.nan], "ab"):
        with pytest.raises(ValueError, match="p="):
            checks.vector("p", bad, 2)


def test_attributes_names_the_class_and_the_attribute() -> None:
    class Params:
        gain = 2.0
        delay = 0.0
        lag = -1.0

    checks.attributes(Params(), positive=("gain",), non_negative=("delay",))
    with pytest.raises(ValueError, match=r"^Params\.delay=0\.0 must be a finite positive number"):
        checks.attributes(Params(), positive=("gain", "delay"))
    with pytest.raises(ValueError, match=r"^Params\.lag=-1\.0 must be a finite number >= 0"):
        checks.attributes(Params(), non_negative=("delay", "lag"))


@pytest.mark.parametrize(
    "bad",
    ["0.5", b"1", 0.5 + 1j, True, np.bool_(True), None, object(), ["0.5"], [[1.0], [1.0, 2.0]]],
    ids=repr,
)
def test_real_array_refuses_what_is_not_real_numbers(bad: object) -> None:
    with pytest.raises(ValueError, match=r"^a=.*must be real"):
        checks.real_array("a", bad, "real")


def test_real_array_accepts_numbers_and_numeric_arrays_as_float64() -> None:
    for good, expected in [
        (0.5, 0.5),
        (np.float32(0.25), 0.25),
        (np.int64(2), 2.0),
        ([1, 2.5], [1.0, 2.5]),
        (np.array([0.5], dtype=np.float32), [0.5]),
        (np.array([3], dtype=np.uint8), [3.0]),
        (math.nan, math.nan),  # non-finite values are the caller's to judge
    ]:
        arr = checks.real_array("a", good, "real")
        assert arr.dtype == np.float64
        np.testing.assert_array_equal(arr, expected)


def test_flag_and_mapping() -> None:
    assert checks.flag("on", np.bool_(False)) is False
    for bad in (0, 1, "yes", None):
        with pytest.raises(ValueError, match=r"^on=.*True or False"):
            checks.flag("on", bad)
    assert checks.mapping("kw", None) == {}
    assert checks.mapping("kw", types.MappingProxyType({"a": 1})) == {"a": 1}
    for bad in ([("a", 1)], "a", 1.0, {1: 2}):
        with pytest.raises(ValueError, match=r"^kw=.*mapping"):
            checks.mapping("kw", bad)


def test_attributes_checks_finite_numbers_and_flags() -> None:
    class Params:
        level = -3.0
        top = math.inf
        on = True
        off = "no"

    checks.attributes(Params(), finite=("level",), flags=("on",))
    with pytest.raises(ValueError, match=r"^Params\.top=inf must be a finite real number"):
        checks.attributes(Params(), finite=("level", "top"))
    with pytest.raises(ValueError, match=r"^Params\.off='no' must be True or False"):
        checks.attributes(Params(), flags=("on", "off"))
