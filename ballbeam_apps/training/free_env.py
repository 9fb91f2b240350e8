"""``--vec-env free``: a ``VecEnv`` whose steps cost nothing, to time the learner alone.

It hands back the same observation (the training env's shape) at every step, no reward and no
episode end. A run over it is ``ballbeam train``'s learner as it is, the policy's calls, the
rollout buffer, the advantage estimate and the updates, with nothing of an env's: the
ceiling of any env path's training throughput (``ballbeam perf`` prints it). The policy it
trains has learned nothing.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from gymnasium import spaces
from stable_baselines3.common.vec_env import VecEnv

__all__ = ["FreeVecEnv"]


class FreeVecEnv(VecEnv):
    """``num_envs`` envs of the given spaces whose steps cost nothing (a fixed observation)."""

    def __init__(self, num_envs: int, observation_space: spaces.Box, action_space: spaces.Box):
        super().__init__(num_envs, observation_space, action_space)
        shape = (num_envs, *observation_space.shape)
        self._obs = np.random.default_rng(0).normal(size=shape).astype(observation_space.dtype)
        self._rewards = np.zeros(num_envs, np.float32)
        self._dones = np.zeros(num_envs, bool)

    def reset(self) -> np.ndarray:
        return self._obs.copy()

    def step_async(self, actions: np.ndarray) -> None:
        pass

    def step_wait(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, list[dict[str, Any]]]:
        infos: list[dict[str, Any]] = [{} for _ in range(self.num_envs)]
        return self._obs.copy(), self._rewards.copy(), self._dones.copy(), infos

    def close(self) -> None:
        pass

    def get_attr(self, attr_name: str, indices: Any = None) -> list[Any]:
        return [None] * len(self._get_indices(indices))

    def set_attr(self, attr_name: str, value: Any, indices: Any = None) -> None:
        pass

    def env_method(
        self, method_name: str, *method_args: Any, indices: Any = None, **method_kwargs: Any
    ) -> list[Any]:
        return [None] * len(self._get_indices(indices))

    def env_is_wrapped(self, wrapper_class: type, indices: Any = None) -> list[bool]:
        return [False] * len(self._get_indices(indices))
