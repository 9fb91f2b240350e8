"""Many benches per process: a native Gymnasium vector env and an SB3 ``VecEnv`` over it.

``gymnasium.make_vec("BallBeam-v0", num_envs=N, vectorization_mode="vector_entry_point",
**env_kwargs)`` returns a :class:`BallBeamVectorEnv`; :func:`sb3_vec_env` wraps one as a
stable-baselines3 ``VecEnv`` (SB3 is imported only when it is called: the light install has no
torch). See docs/vector.md.
"""

from __future__ import annotations

from typing import Any

from ballbeam_env.vector.env import AUTORESET_MODES, BallBeamVectorEnv
from ballbeam_env.vector.history import BatchedHistory

__all__ = ["AUTORESET_MODES", "BallBeamVectorEnv", "BatchedHistory", "sb3_vec_env"]


def sb3_vec_env(num_envs: int, seed: int = 0, **kwargs: Any) -> Any:
    """A stable-baselines3 ``VecEnv`` over a :class:`BallBeamVectorEnv` of ``num_envs`` benches.

    See :func:`ballbeam_env.vector.sb3.sb3_vec_env` for the options (frame stack,
    normalisation, workers); the other keywords are the env's.
    """
    from ballbeam_env.vector.sb3 import sb3_vec_env as build

    return build(num_envs, seed, **kwargs)
