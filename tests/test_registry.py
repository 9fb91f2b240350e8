"""The controller registry: names, the factory's errors, and no controller imported up front."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import gymnasium
import pytest

import ballbeam_env  # noqa: F401 - registers BallBeam-v0
from ballbeam_apps import controller_specs
from controllers import available_controllers, make_controller
from controllers.base import (
    BUILTIN_MODULES,
    CONTROLLERS,
    POLICY_SUFFIXES,
    LinearDesign,
    is_policy_path,
)


def test_available_controllers_are_the_shipped_ones_sorted() -> None:
    names = available_controllers()
    assert isinstance(names, tuple)
    assert list(names) == sorted(names) == sorted(CONTROLLERS)
    assert {"pd", "place", "lqr", "ppo"} <= set(names)
    for module in BUILTIN_MODULES:
        assert module in sys.modules


def test_importing_the_registry_imports_no_controller_module(tmp_path: Path) -> None:
    code = (
        "import sys, controllers, controllers.base; "
        "print(sorted(m for m in sys.modules if m.startswith('controllers')))"
    )
    out = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, check=True, cwd=tmp_path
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


@pytest.mark.parametrize(
    "spec",
    [
        "runs/x/best/best_model.zip",
        f"runs{os.sep}policy",
        *(f"policy{suffix}" for suffix in POLICY_SUFFIXES),
        "POLICY.ONNX",
    ],
)
def test_a_directory_part_or_a_policy_ending_makes_a_policy_path(spec: str) -> None:
    assert is_policy_path(spec)


def test_controller_names_are_not_policy_paths(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.chdir(tmp_path)
    (tmp_path / "pd").write_text("a file named like a controller")
    (tmp_path / "weights.bin").write_text("a file no controller could be named")
    for name in (*available_controllers(), "pid"):
        assert not is_policy_path(name), name
    assert is_policy_path("weights.bin")
    assert not is_policy_path("weights.bin.missing")


def test_the_registry_and_the_specs_resolve_policy_paths_alike(
    tmp_path: Path,
) -> None:
    """One rule: ``controller_specs`` re-exports the registry's, and ``make_controller`` loads
    every policy path with the policy-loading controller (a missing file says so)."""
    assert controller_specs.is_policy_path is is_policy_path
    assert controller_specs.POLICY_SUFFIXES is POLICY_SUFFIXES
    env = gymnasium.make("BallBeam-v0")
    for suffix in POLICY_SUFFIXES:
        missing = tmp_path / f"no_such_policy{suffix}"
        with pytest.raises(FileNotFoundError, match=f"no_such_policy\\{suffix}"):
            make_controller(str(missing), env)
        with pytest.raises(FileNotFoundError, match=f"no_such_policy\\{suffix}"):
            controller_specs.build_controller(str(missing), env)
