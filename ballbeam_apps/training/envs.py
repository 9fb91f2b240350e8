"""The training environments: the mixed training reference, ``env_kwargs`` and env factories."""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from typing import Any

import gymnasium as gym
import numpy as np

from ballbeam_apps.training.wrappers import (
    HistoryWrapper,
    TrainingRewardWrapper,
    residual_history_vec_env,
    training_reward_vec_env,
)
from ballbeam_env.references import Reference, make_reference
from controllers.ppo import ObsLayout

__all__ = ["MixedReference", "env_kwargs", "make_env_fn", "make_vector_env", "worker_id"]


class MixedReference(Reference):
    """A training reference that draws a wave per episode: random steps, square or sine.

    Each episode picks ``random_steps`` (held 1.5–6 s), a square wave or a sine with a random
    amplitude, period and phase, so the policy meets steps of every size and moving targets.
    The evaluation's exact tests (the 20 s / 175 mm square and 10 s / 200 mm sine of
    Côrte Real (2021)) are only a point inside these ranges.
    """

    name = "mixed"

    def __init__(
        self,
        weights: tuple[float, float, float] = (0.5, 0.25, 0.25),
        amplitude: tuple[float, float] = (0.05, 0.2),
        square_period: tuple[float, float] = (6.0, 24.0),
        sine_period: tuple[float, float] = (4.0, 16.0),
    ) -> None:
        total = float(sum(weights))
        self.weights = np.asarray(weights, dtype=float) / total
        self.amplitude = amplitude
        self.square_period = square_period
        self.sine_period = sine_period
        self._steps = make_reference("random_steps", {"hold_min": 1.5, "hold_max": 6.0})
        self._wave: Reference = self._steps
        self._t0 = 0.0

    def reset(self, rng: np.random.Generator) -> None:
        kind = int(rng.choice(3, p=self.weights))
        if kind == 0:
            self._steps.reset(rng)
            self._wave, self._t0 = self._steps, 0.0
            return
        name, period = ("square", self.square_period) if kind == 1 else ("sine", self.sine_period)
        p = float(rng.uniform(*period))
        self._wave = make_reference(
            name, {"amplitude": float(rng.uniform(*self.amplitude)), "period": p}
        )
        self._t0 = float(rng.uniform(0.0, p))

    def __call__(self, t: float) -> float:
        return self._wave(t + self._t0)

    def describe(self) -> dict[str, float | str]:
        return {"name": self.name}


def env_kwargs(kwargs: dict[str, Any]) -> dict[str, Any]:
    """Turn the yml's ``env_kwargs`` into ``gymnasium.make`` arguments: ``reference: mixed``,
    and ``randomization`` given as a mapping of :class:`~ballbeam_env.Randomization`'s
    fields (ranges as two-element lists), e.g. ``--set
    env_kwargs.randomization.recalibrate_sensors=false``."""
    out = dict(kwargs)
    if out.get("reference") == "mixed":
        out["reference"] = MixedReference(**(out.pop("reference_kwargs", None) or {}))
    if isinstance(out.get("randomization"), dict):
        from ballbeam_env.env import Randomization

        fields = {f.name for f in dataclasses.fields(Randomization)}
        given = out["randomization"]
        unknown = sorted(set(given) - fields)
        if unknown:
            raise ValueError(
                f"env_kwargs.randomization: unknown field(s) {unknown}; allowed: {sorted(fields)}"
            )
        out["randomization"] = Randomization(
            **{k: tuple(v) if isinstance(v, list) else v for k, v in given.items()}
        )
    return out


def worker_id(env_id: str) -> str:
    # Subprocesses start fresh: only the module-prefixed id imports (and registers) the package.
    return env_id if ":" in env_id else f"ballbeam_env:{env_id}"


def make_env_fn(
    env_id: str,
    kwargs: dict[str, Any],
    n_stack: int,
    rank: int,
    reward: dict[str, float] | None = None,
    residual: dict[str, Any] | None = None,
) -> Callable[[], gym.Env]:
    """A factory of one training env (``rank``: its index among the vector env's workers):
    the optional training reward, SB3's ``Monitor``, then the frame stack (residual or not)."""

    def make() -> gym.Env:
        import torch
        from stable_baselines3.common.monitor import Monitor

        torch.set_num_threads(1)
        env = gym.make(worker_id(env_id), **env_kwargs(kwargs))
        if reward:
            env = TrainingRewardWrapper(env, **reward)
        env = Monitor(env)
        if residual:
            return HistoryWrapper(
                env, max(n_stack, 1), residual["base"], float(residual.get("scale", 0.5))
            )
        return HistoryWrapper(env, n_stack) if n_stack > 0 else env

    return make


def make_vector_env(
    env_id: str,
    kwargs: dict[str, Any],
    n_envs: int,
    n_stack: int,
    reward: dict[str, float] | None = None,
    residual: dict[str, Any] | None = None,
    workers: int | None = None,
) -> tuple[Any, Any]:
    """(SB3 VecEnv, the policy's observation layout) of ``n_envs`` benches in this process
    (ballbeam_env.vector): the optional training reward, ``VecMonitor``, then the batched frame
    stack (residual or not); the same order and the same numbers as :func:`make_env_fn`'s
    wrappers (not seeded here: the algorithm seeds it, bench i with seed + i, as SB3 seeds
    its vector envs)."""
    from stable_baselines3.common.vec_env import VecMonitor

    import ballbeam_env  # noqa: F401 - registers the ids
    from ballbeam_env.vector import BallBeamVectorEnv
    from ballbeam_env.vector.sb3 import BallBeamSB3VecEnv, HistoryVecEnv

    spec = gym.spec(env_id.split(":")[-1])
    if spec.vector_entry_point is None:
        raise ValueError(f"{env_id!r} has no native vector env: use --vec-env subproc")
    vector = BallBeamVectorEnv(
        n_envs,
        workers=workers,
        max_episode_steps=spec.max_episode_steps,
        autoreset_mode="SameStep",
        batch_info=False,
        **{**spec.kwargs, **env_kwargs(kwargs)},
    )
    venv: Any = BallBeamSB3VecEnv(vector)
    if reward:
        venv = training_reward_vec_env(venv, **reward)
    venv = VecMonitor(venv)
    bench = vector.envs[0]
    if residual:
        scale = float(residual.get("scale", 0.5))
        layout = ObsLayout.for_env(bench, max(n_stack, 1), residual["base"], scale)
        return residual_history_vec_env(venv, layout), layout
    if n_stack > 0:
        return HistoryVecEnv(venv, n_stack), ObsLayout.for_env(bench, n_stack)
    return venv, ObsLayout.for_env(bench, 1)
