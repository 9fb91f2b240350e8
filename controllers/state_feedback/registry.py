"""The registered state feedback: ``"place"``, ``"lqr"``, ``"lqr_bench"``, ``"lqr_fast"``.

``make_controller("place" | "lqr", env)`` builds :class:`~controllers.state_feedback.
BenchStateFeedback` on the UFPA bench (``preset="ufpa"``) and hands any other preset to the
factory registered for it (:func:`register_preset_factory`; the module of
:data:`PRESET_MODULES` is imported on first use); a preset nobody serves is refused with a
``ValueError`` naming it. ``"lqr_bench"`` and ``"lqr_fast"`` are the LQR with the bench
retunings, for name-only interfaces (``ballbeam bench --controllers``, a residual policy's base).
"""

from __future__ import annotations

import importlib
from collections.abc import Callable
from typing import Any

from controllers.base import Controller, register_controller
from controllers.state_feedback.bench_controller import BenchStateFeedback
from controllers.state_feedback.bench_model import SUPPORTED_PRESETS

__all__ = [
    "CONTROLLER_KWARGS",
    "PRESET_FACTORIES",
    "PRESET_MODULES",
    "refuse_unknown",
    "register_preset_factory",
]

CONTROLLER_KWARGS: tuple[str, ...] = (
    "tuning",
    "estimator",
    "poles",
    "Q",
    "R",
    "observer_poles",
    "kalman_sigma",
    "reference_poles",
    "reference_angle_deg",
    "deadband_push_fraction",
    "reading_age",
)
"""The keyword arguments ``make_controller("place" | "lqr", env, ...)`` accepts on the UFPA
bench."""

PresetFactory = Callable[..., Controller]
"""``factory(env, method, **kwargs) -> Controller`` for one preset; method "place" or "lqr"."""

PRESET_FACTORIES: dict[str, PresetFactory] = {}
"""Controllers for presets other than :data:`SUPPORTED_PRESETS`, by preset name."""

PRESET_MODULES: dict[str, str] = {"quanser": "controllers.state_feedback.quanser"}
"""The module that registers a preset's factory (imported on first use)."""


def refuse_unknown(what: str, kwargs: dict[str, Any], allowed: tuple[str, ...]) -> None:
    """Refuse keyword arguments a controller does not take, naming them and the allowed ones."""
    unknown = sorted(set(kwargs) - set(allowed))
    if unknown:
        raise ValueError(f"{what}: unknown keyword argument(s) {unknown}; allowed: {list(allowed)}")


def register_preset_factory(preset: str) -> Callable[[PresetFactory], PresetFactory]:
    """Decorator: serve ``make_controller("place" | "lqr", env)`` on the bench ``preset``.

    Parameters
    ----------
    preset : str
        A bench name (``ballbeam_env.params.PRESETS``), e.g. ``"quanser"``.

    Examples
    --------
    >>> @register_preset_factory("quanser")                        # doctest: +SKIP
    ... def _make(env, method, **kwargs):
    ...     return QuanserStateFeedback(env, method, **kwargs)
    """

    def decorate(factory: PresetFactory) -> PresetFactory:
        PRESET_FACTORIES[preset] = factory
        return factory

    return decorate


def _make(env: Any, method: str, **kwargs: Any) -> Controller:
    preset = env.unwrapped.physics.params.name
    if preset not in SUPPORTED_PRESETS:
        if preset not in PRESET_FACTORIES and preset in PRESET_MODULES:
            try:
                importlib.import_module(PRESET_MODULES[preset])
            except ImportError:
                pass
        if preset in PRESET_FACTORIES:
            return PRESET_FACTORIES[preset](env, method, **kwargs)
        served = sorted({*SUPPORTED_PRESETS, *PRESET_FACTORIES})
        raise ValueError(
            f"preset={preset!r} has no {method!r} controller; allowed values: {served}"
        )
    refuse_unknown(f"{method!r} controller", kwargs, CONTROLLER_KWARGS)
    return BenchStateFeedback(env, method, **kwargs)


@register_controller("place")
def _make_place(env: Any, **kwargs: Any) -> Controller:
    return _make(env, "place", **kwargs)


@register_controller("lqr")
def _make_lqr(env: Any, **kwargs: Any) -> Controller:
    return _make(env, "lqr", **kwargs)


def _ufpa_only(name: str, env: Any) -> None:
    """Refuse a retuning of the UFPA bench's LQR on another bench, naming what serves it."""
    preset = env.unwrapped.physics.params.name
    if preset not in SUPPORTED_PRESETS:
        spec = getattr(env.unwrapped, "spec", None)
        this = f"{spec.id}, preset={preset!r}" if spec is not None else f"preset={preset!r}"
        served = (
            "'place' and 'lqr' (Nascimento (2021)'s designs) serve it"
            if preset in PRESET_FACTORIES or preset in PRESET_MODULES
            else "no state feedback serves it"
        )
        raise ValueError(
            f"controller={name!r} is the LQR retuned for the UFPA bench (BallBeam-v0, "
            f"preset='ufpa'), not for this env ({this}): {served}"
        )


@register_controller("lqr_bench")
def _make_lqr_bench(env: Any, **kwargs: Any) -> Controller:
    _ufpa_only("lqr_bench", env)
    return _make(env, "lqr", **{"tuning": "bench", **kwargs})


@register_controller("lqr_fast")
def _make_lqr_fast(env: Any, **kwargs: Any) -> Controller:
    _ufpa_only("lqr_fast", env)
    return _make(env, "lqr", **{"tuning": "fast", **kwargs})
