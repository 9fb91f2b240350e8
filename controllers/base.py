"""The one controller interface (safe-control-gym style) and the factory.

Every controller has ``reset()`` (start of an episode) and ``act(obs, info) -> action``, where
``obs``/``info`` are what ``BallBeam-v0`` returned (``info`` carries ``x_ref``) and ``action`` is
the environment's ``Box(-1, 1, (1,))``. Controllers take their models from the plant they are
built for (``env.unwrapped``: its bench, servo and sensor parameters), never from retyped
constants.
"""

from __future__ import annotations

import importlib
import os
import re
from abc import ABC, abstractmethod
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any, Protocol, runtime_checkable

import numpy as np

__all__ = [
    "BUILTIN_MODULES",
    "C_LIBRARY_PREFIX",
    "CONTROLLERS",
    "Controller",
    "LinearDesign",
    "POLICY_SUFFIXES",
    "available_controllers",
    "is_policy_path",
    "make_controller",
    "register_controller",
]


class Controller(ABC):
    """A controller for ``BallBeam-v0``."""

    name: str = "controller"

    @abstractmethod
    def reset(self) -> None:
        """Start an episode: clear every internal state (filters, memories)."""

    @abstractmethod
    def act(self, obs: np.ndarray, info: dict[str, Any]) -> np.ndarray:
        """The action, shape (1,) float32 in [-1, 1], for the observation ``obs``."""


@runtime_checkable
class LinearDesign(Protocol):
    """A controller designed on a linear model: it can say what its design promises.

    Reports and tests put the design's response beside the simulated one (what is lost to
    the sensors, the servo and the gears); ``isinstance(controller, LinearDesign)`` tells
    whether a controller offers it.
    """

    def linear_response(self, x_ref: Sequence[float], x0: float = 0.0) -> np.ndarray:
        """The design model's closed loop driven by a reference, from the ball at rest at ``x0``.

        Parameters
        ----------
        x_ref : sequence of float, shape (n,)
            m: the reference of each frame, as ``info["x_ref"]`` hands it to ``act``.
        x0 : float
            m: the ball's start.

        Returns
        -------
        ndarray, shape (n,)
            m: the ball's position at the end of each frame.
        """
        ...


CONTROLLERS: dict[str, Callable[..., Controller]] = {}
"""Factories by name; each takes ``(env, **kwargs)``."""

BUILTIN_MODULES: tuple[str, ...] = (
    "controllers.firmware.pd",
    "controllers.state_feedback",
    "controllers.ppo",  # imports torch only when a policy is loaded
)
"""The modules whose import registers the shipped controllers. They are named, not imported,
here: the registry sits below every controller module, none of which it imports statically."""


def register_controller(
    name: str,
) -> Callable[[Callable[..., Controller]], Callable[..., Controller]]:
    """Decorator: make a controller factory available to :func:`make_controller`."""

    def decorate(factory: Callable[..., Controller]) -> Callable[..., Controller]:
        CONTROLLERS[name] = factory
        return factory

    return decorate


C_LIBRARY_PREFIX = "c:"
"""``c:DIR`` names the C controller exported into DIR (``controllers.c_library``)."""

POLICY_SUFFIXES: tuple[str, ...] = (".zip", ".pt", ".pth", ".onnx", ".pkl")
"""File endings that make a spec a policy file rather than a controller name."""


def is_policy_path(spec: str) -> bool:
    """Whether ``spec`` is a policy file's path rather than a registered controller's name.

    A path has a directory part, one of :data:`POLICY_SUFFIXES` (any case), or names an
    existing file that no controller could be called (not a bare identifier). The one rule for
    :func:`make_controller` and ``ballbeam_apps.controller_specs``.
    """
    spec = str(spec)
    if spec.startswith(C_LIBRARY_PREFIX):
        return False
    return (
        os.sep in spec
        or "/" in spec
        or spec.lower().endswith(POLICY_SUFFIXES)
        or (Path(spec).is_file() and not re.fullmatch(r"[A-Za-z_][\w-]*", spec))
    )


def make_controller(name: str, env: Any, **kwargs: Any) -> Controller:
    """Build the controller ``name`` for ``env`` (a ``BallBeam-v0``, wrapped or not).

    Parameters
    ----------
    name : str
        ``"pd"`` (the firmware of Côrte Real (2021)), ``"place"``, ``"lqr"`` (the designs of
        Nascimento (2021) on the bench), ``"ppo"`` (the shipped plain policy), ``"ppo_residual"``
        (the shipped residual on ``lqr_fast``), or a path to a policy
        file (:func:`is_policy_path`), loaded by ``"ppo"``, or ``"c:DIR"``, the C controller
        exported into DIR (``ballbeam export-c``, :mod:`controllers.c_library`);
        :func:`available_controllers` lists the names.
    env : gymnasium.Env
    **kwargs
        Passed to the controller (e.g. ``Kp=0.5`` for ``"pd"``).

    Raises
    ------
    ValueError
        For an unknown name; the message lists the known ones.
    """
    if str(name).startswith(C_LIBRARY_PREFIX):
        c_library = importlib.import_module("controllers.c_library")
        return c_library.make_c_controller(env, str(name), **kwargs)
    _load_builtin()
    if name not in CONTROLLERS and "ppo" in CONTROLLERS and is_policy_path(name):
        # A path to a learned policy checkpoint (its JSON card beside it): see controllers.ppo.
        return CONTROLLERS["ppo"](env, path=name, **kwargs)
    if name not in CONTROLLERS:
        raise ValueError(
            f"controller={name!r} is not known; allowed values: {', '.join(sorted(CONTROLLERS))}"
        )
    return CONTROLLERS[name](env, **kwargs)


def available_controllers() -> tuple[str, ...]:
    """The names :func:`make_controller` knows, sorted (the shipped controllers loaded)."""
    _load_builtin()
    return tuple(sorted(CONTROLLERS))


def _load_builtin() -> None:
    # Importing the modules registers their controllers; done lazily so that importing
    # ``controllers`` stays cheap (no torch unless the PPO controller is asked for).
    for module in BUILTIN_MODULES:
        importlib.import_module(module)
