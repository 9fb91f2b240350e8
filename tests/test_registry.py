"""The controller registry: names, the factory's errors, and no controller imported up front."""

from __future__ import annotations

import subprocess
import sys

import gymnasium
import pytest

import ballbeam_env  # noqa: F401 - registers BallBeam-v0
from controllers import available_controllers, make_controller
from controllers.base import BUILTIN_MODULES, CONTROLLERS, LinearDesign


def test_available_controllers_are_the_shipped_ones_sorted() -> None:
    names = available_controllers()
    assert isinstance(names, tuple)
    assert list(names) == sorted(names) == sorted(CONTROLLERS)
    assert {"pd", "place", "lqr", "ppo"} <= set(names)
    for module in BUILTIN_MODULES:
        assert module in sys.modules


def test_importing_the_registry_imports_no_controller_module() -> None:
    code = (
        "import sys, controllers, controllers.base; "
        "print(sorted(m for m in sys.modules if m.startswith('controllers')))"
    )
    out = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, check=True
    ).stdout
    assert out.strip() == "['controllers', 'controllers.base']"


def test_unknown_name_lists_the_known_ones() -> None:
    env = gymnasium.make("BallBeam-v0")
    with pytest.raises(ValueError, match="controller='pid' is not known") as info:
        make_controller("pid", env)
    for name in available_controllers():
        assert name in str(info.value)


def test_linear_design_marks_the_controllers_with_a_design_curve() -> None:
    env = gymnasium.make("BallBeam-v0")
    pd = make_controller("pd", env)
    assert isinstance(pd, LinearDesign)
    assert pd.linear_response([0.1, 0.1], 0.0).shape == (2,)
    assert not isinstance(make_controller("ppo", env), LinearDesign)
