"""The one controller interface (safe-control-gym style) and the factory.

Every controller has ``reset()`` (start of an episode) and ``act(obs, info) -> action``, where
``obs``/``info`` are what ``BallBeam-v0`` returned (``info`` carries ``x_ref``) and ``action`` is
the environment's ``Box(-1, 1, (1,))``. Controllers take their models from the plant they are
built for (``env.unwrapped``: its bench, servo and sensor parameters), never from retyped
constants.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Callable
from typing import Any

import numpy as np

__all__ = ["Controller", "make_controller", "register_controller", "CONTROLLERS"]


class Controller(ABC):
    """A controller for ``BallBeam-v0``."""

    name: str = "controller"

    @abstractmethod
    def reset(self) -> None:
        """Start an episode: clear every internal state (filters, memories)."""

    @abstractmethod
    def act(self, obs: np.ndarray, info: dict[str, Any]) -> np.ndarray:
        """The action, shape (1,) float32 in [-1, 1], for the observation ``obs``."""


CONTROLLERS: dict[str, Callable[..., Controller]] = {}
"""Factories by name; each takes ``(env, **kwargs)``."""


def register_controller(
    name: str,
) -> Callable[[Callable[..., Controller]], Callable[..., Controller]]:
    """Decorator: make a controller factory available to :func:`make_controller`."""

    def decorate(factory: Callable[..., Controller]) -> Callable[..., Controller]:
        CONTROLLERS[name] = factory
        return factory

    return decorate


def make_controller(name: str, env: Any, **kwargs: Any) -> Controller:
    """Build the controller ``name`` for ``env`` (a ``BallBeam-v0``, wrapped or not).

    Parameters
    ----------
    name : str
        ``"pd"`` (seed 1's firmware), ``"place"``, ``"lqr"`` (seed 2's designs on the bench),
        ``"ppo"`` (the shipped policy), or a path to a policy file.
    env : gymnasium.Env
    **kwargs
        Passed to the controller (e.g. ``tuning="seed"``).

    Raises
    ------
    ValueError
        For an unknown name; the message lists the known ones.
    """
    _load_builtin()
    if name not in CONTROLLERS and str(name).endswith(".zip"):
        # A path to a learned policy checkpoint (its JSON card beside it): see controllers.ppo.
        return CONTROLLERS["ppo"](env, path=name, **kwargs)
    if name not in CONTROLLERS:
        raise ValueError(
            f"controller={name!r} is not known; allowed values: {', '.join(sorted(CONTROLLERS))}"
        )
    return CONTROLLERS[name](env, **kwargs)


def _load_builtin() -> None:
    # Importing the modules registers their controllers; done lazily so that importing
    # ``controllers`` stays cheap (no torch unless the PPO controller is asked for).
    from controllers import (  # noqa: F401
        pd_predictor,
        ppo,  # imports torch only when a policy is loaded
        state_feedback,
    )
