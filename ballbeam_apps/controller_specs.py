"""A controller for an env from a spec string: a registered name or a policy file.

The benchmark and training's evaluation name controllers the same way: ``"pd"``, ``"lqr"``,
``"ppo"``, ``"ppo_residual"`` (the shipped policies) ... as registered in :mod:`controllers`,
or the path of a policy checkpoint (``runs/x/best/best_model.zip``), loaded by the
policy-loading controller (``"ppo"``). A learned policy also decides the observation it
sees: its card's ``obs_mode`` (:func:`controller_env_overrides`); everything else about the
env is the caller's.
"""

from __future__ import annotations

import functools
import inspect
from collections.abc import Callable
from pathlib import Path
from typing import Any

from controllers.base import POLICY_SUFFIXES, is_policy_path

__all__ = [
    "ControllerSpecError",
    "POLICY_KWARGS",
    "POLICY_SUFFIXES",
    "build_controller",
    "controller_env_overrides",
    "is_policy_path",
    "policy_file",
    "registered_controllers",
]

POLICY_KWARGS = ("path", "policy", "policy_path", "model_path", "checkpoint")
"""Keyword names a policy-loading factory may take the file by (the first in its signature)."""
ENV_SETTINGS = frozenset({"obs_mode"})
"""The env settings a controller may choose; the plant itself is the same for every one."""


class ControllerSpecError(ValueError):
    """A spec that names no usable controller (the message says why and what would do)."""


def registered_controllers() -> dict[str, Callable[..., Any]]:
    """The controller registry with the built-in controllers loaded: name -> factory."""
    from controllers import CONTROLLERS
    from controllers.base import available_controllers

    available_controllers()  # loads the shipped controllers into the registry
    return dict(CONTROLLERS)


def build_controller(spec: str, env: Any) -> Any:
    """The controller ``spec`` for ``env``: ``make_controller`` by name, or a policy file loaded.

    Raises
    ------
    ControllerSpecError
        A policy file, but no installed factory can load it.
    ValueError
        An unknown name (from ``make_controller``; the message lists the known ones).
    """
    from controllers import make_controller

    registry = registered_controllers()
    if not is_policy_path(spec) or spec in registry:  # a factory may be registered by a path
        return make_controller(spec, env)
    factory = registry.get("ppo")
    if factory is None:
        raise ControllerSpecError(
            f"controller {spec!r} is a policy file, but no policy-loading controller ('ppo', "
            "controllers/ppo.py) is installed"
        )
    try:
        parameters = inspect.signature(factory).parameters
    except (TypeError, ValueError):  # pragma: no cover - builtins
        parameters = {}
    name = next((p for p in POLICY_KWARGS if p in parameters), None)
    if name is None:
        raise ControllerSpecError(
            f"controller {spec!r} is a policy file, but the 'ppo' factory takes none of the "
            f"keywords {', '.join(POLICY_KWARGS)} to load it from"
        )
    return make_controller("ppo", env, **{name: spec})


def policy_file(spec: str) -> Path | None:
    """The policy file a controller loads: the shipped one for ``"ppo"`` and
    ``"ppo_residual"``, ``spec`` for a path."""
    if is_policy_path(spec):
        return Path(spec)
    from controllers.ppo import SHIPPED_POLICIES, default_policy_path

    if spec in SHIPPED_POLICIES:
        return default_policy_path(spec)
    return None


@functools.lru_cache(maxsize=16)
def _policy_obs_mode(path: str) -> str | None:
    """The ``obs_mode`` a policy was trained on, from its JSON card (None: no card)."""
    from controllers.ppo import load_policy_card

    try:
        card = load_policy_card(path)
    except FileNotFoundError:
        return None
    except ValueError as exc:
        raise ControllerSpecError(f"policy {path!r}: {exc}") from exc
    layout = card.get("layout") or {}
    mode = layout.get("obs_mode") if isinstance(layout, dict) else None
    return str(mode) if mode else None


def controller_env_overrides(spec: str) -> dict[str, Any]:
    """Env settings the controller ``spec`` needs: ``factory.env_kwargs``, or a policy's card.

    A learned policy sees the observation it was trained on (``obs_mode`` of its card); the
    plant (servo, sensors, reference) stays the same for every controller.

    Raises
    ------
    ControllerSpecError
        The controller asks for a setting other than :data:`ENV_SETTINGS`, or its policy card
        is unreadable.
    """
    policy = policy_file(spec)
    name = "ppo" if is_policy_path(spec) else spec
    factory = registered_controllers().get(name)
    overrides = dict(getattr(factory, "env_kwargs", None) or {})
    if policy is not None and policy.is_file():
        mode = _policy_obs_mode(str(policy.resolve()))
        if mode is not None:
            overrides["obs_mode"] = mode
    unknown = set(overrides) - ENV_SETTINGS
    if unknown:
        raise ControllerSpecError(
            f"controller {name!r} asks for environment settings {sorted(unknown)}; a controller "
            f"may choose only {sorted(ENV_SETTINGS)} (the plant itself must be equal)"
        )
    return overrides
