"""stable-baselines3 ``VecEnv`` s over :class:`~ballbeam_env.vector.BallBeamVectorEnv`.

Imported only by :func:`ballbeam_env.vector.sb3_vec_env` (SB3 is the optional extra ``rl``).

* :class:`BallBeamSB3VecEnv`: the vector env (autoreset ``SAME_STEP``, what SB3 expects) as a
  ``VecEnv``. ``infos[i]`` holds only what SB3 reads (``terminal_observation``,
  ``TimeLimit.truncated``); the whole info of the last step is ``batched_info`` (batched on
  first use, the Gymnasium layout: arrays with ``_key`` masks, ``final_info`` for the benches
  that ended), each bench's own in ``vector.bench_infos``.
* :class:`HistoryVecEnv`: the batched frame stack (:class:`~ballbeam_env.vector.BatchedHistory`,
  the layout of ``controllers.ppo.ObservationHistory``); a stack's terminal observation ends
  with the episode's last frame, as SB3's ``VecFrameStack`` gives it.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium.vector import AutoresetMode
from stable_baselines3.common.vec_env import VecEnv, VecEnvWrapper, VecMonitor, VecNormalize

from ballbeam_env.vector.env import BallBeamVectorEnv
from ballbeam_env.vector.history import BatchedHistory
from ballbeam_env.vector.info import batch_infos

__all__ = ["BallBeamSB3VecEnv", "HistoryVecEnv", "base_vec_env", "sb3_vec_env"]


def _registered_limit(preset: str) -> int | None:
    env_id = "BallBeamQuanser-v0" if preset == "quanser" else "BallBeam-v0"
    return gym.spec(env_id).max_episode_steps


class BallBeamSB3VecEnv(VecEnv):
    """A :class:`BallBeamVectorEnv` (same-step autoreset) as an SB3 ``VecEnv``."""

    def __init__(self, vector: BallBeamVectorEnv) -> None:
        if vector.autoreset_mode is not AutoresetMode.SAME_STEP:
            raise ValueError("BallBeamSB3VecEnv needs a vector env with autoreset_mode=SAME_STEP")
        self.vector = vector
        super().__init__(
            vector.num_envs, vector.single_observation_space, vector.single_action_space
        )
        self.terminated = np.zeros(vector.num_envs, dtype=bool)
        """The last step's terminations (``dones`` also holds the truncations)."""
        self._actions: np.ndarray | None = None

    @property
    def batched_info(self) -> dict[str, Any]:
        """The info of the last step or reset, batched (the Gymnasium layout)."""
        return batch_infos(self.vector.bench_infos, self.num_envs)

    def reset(self) -> np.ndarray:
        seeds = [None if s is None else int(s) for s in self._seeds]
        seed = None if all(s is None for s in seeds) else seeds
        obs, info = self.vector.reset(seed=seed)
        self._reset_seeds()
        self.reset_infos = [{} for _ in range(self.num_envs)]
        return obs

    def step_async(self, actions: np.ndarray) -> None:
        self._actions = actions

    def step_wait(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, list[dict[str, Any]]]:
        obs, rewards, terminated, truncated, info = self.vector.step(self._actions)
        self.terminated = terminated
        dones = terminated | truncated
        infos: list[dict[str, Any]] = [{} for _ in range(self.num_envs)]
        if dones.any():
            bench_infos = self.vector.bench_infos
            for i in np.flatnonzero(dones):
                infos[i]["terminal_observation"] = bench_infos[i]["final_obs"]  # type: ignore[index]
                infos[i]["TimeLimit.truncated"] = bool(truncated[i] and not terminated[i])
        return obs, rewards.astype(np.float32), dones, infos

    def close(self) -> None:
        self.vector.close()

    def _indices(self, indices: Any) -> Sequence[int]:
        if indices is None:
            return range(self.num_envs)
        if isinstance(indices, int):
            return [indices]
        return list(indices)

    def get_attr(self, attr_name: str, indices: Any = None) -> list[Any]:
        return [getattr(self.vector.envs[i], attr_name) for i in self._indices(indices)]

    def set_attr(self, attr_name: str, value: Any, indices: Any = None) -> None:
        for i in self._indices(indices):
            setattr(self.vector.envs[i], attr_name, value)

    def env_method(
        self, method_name: str, *method_args: Any, indices: Any = None, **method_kwargs: Any
    ) -> list[Any]:
        envs = self.vector.envs
        return [
            getattr(envs[i], method_name)(*method_args, **method_kwargs)
            for i in self._indices(indices)
        ]

    def env_is_wrapped(self, wrapper_class: type, indices: Any = None) -> list[bool]:
        return [False for _ in self._indices(indices)]

    def get_images(self) -> Sequence[np.ndarray | None]:
        return list(self.vector.render())


def base_vec_env(venv: VecEnv) -> BallBeamSB3VecEnv:
    """The :class:`BallBeamSB3VecEnv` under SB3 wrappers."""
    while isinstance(venv, VecEnvWrapper):
        venv = venv.venv
    if not isinstance(venv, BallBeamSB3VecEnv):
        raise TypeError(f"{type(venv).__name__} does not wrap a BallBeamSB3VecEnv")
    return venv


class HistoryVecEnv(VecEnvWrapper):
    """A frame stack of ``n_stack`` frames over a (wrapped) :class:`BallBeamSB3VecEnv`.

    Each frame is the bench's observation, then its previous action (applied, clipped to
    [-1, 1]) unless ``obs_mode="sensor"``, whose observation carries it already.

    Subclasses add ``extra`` values to each frame (a residual policy's base action) through
    :meth:`_extra`, apply their own action rule in :meth:`_applied` and hear of a bench's new
    episode in :meth:`_restart`.
    """

    def __init__(self, venv: VecEnv, n_stack: int, extra: int = 0) -> None:
        self.vector = base_vec_env(venv).vector
        obs_dim = int(np.prod(self.vector.single_observation_space.shape))
        append_action = self.vector.envs[0].obs_mode != "sensor"
        self.history = BatchedHistory(venv.num_envs, n_stack, obs_dim, append_action, extra)
        space = gym.spaces.Box(-np.inf, np.inf, shape=(self.history.size,), dtype=np.float32)
        super().__init__(venv, observation_space=space)
        self._last = np.zeros(venv.num_envs)

    # --- hooks ---------------------------------------------------------------------------------
    def _applied(self, actions: np.ndarray) -> np.ndarray:
        """The actions the benches receive (float64, one per bench): the policy's, clipped."""
        return np.clip(actions, -1.0, 1.0)

    def _extra(
        self, benches: Sequence[int], obs: np.ndarray, infos: Sequence[dict[str, Any]]
    ) -> np.ndarray | None:
        """The extra values of these benches' newest frames (None: no extra values)."""
        return None

    def _restart(self, benches: Sequence[int]) -> None:
        """These benches start an episode (after reset, or after an episode's end)."""

    # --- VecEnv --------------------------------------------------------------------------------
    def reset(self) -> np.ndarray:
        obs = self.venv.reset()
        benches = range(self.num_envs)
        self._restart(benches)
        self.history.reset()
        self._last[:] = 0.0
        extra = self._extra(benches, obs, self.vector.bench_infos)  # type: ignore[arg-type]
        return self.history.push(obs, self._last, extra)

    def step_async(self, actions: np.ndarray) -> None:
        a = np.asarray(actions, dtype=np.float64).reshape(self.num_envs)
        self._last = self._applied(a)
        self.venv.step_async(self._last.astype(np.float32).reshape(self.num_envs, 1))

    def step_wait(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, list[dict[str, Any]]]:
        obs, rewards, dones, infos = self.venv.step_wait()
        bench_infos = self.vector.bench_infos
        benches = range(self.num_envs)
        if not dones.any():
            extra = self._extra(benches, obs, bench_infos)  # type: ignore[arg-type]
            return self.history.push(obs, self._last, extra), rewards, dones, infos
        ended = [int(i) for i in np.flatnonzero(dones)]
        last_frames, last_infos = obs.copy(), list(bench_infos)
        for i in ended:  # the episode's last frame, before the same-step reset
            last_frames[i] = infos[i]["terminal_observation"]
            last_infos[i] = bench_infos[i]["final_info"]  # type: ignore[index]
        stacked = self.history.push(
            last_frames, self._last, self._extra(benches, last_frames, last_infos)
        )
        for i in ended:
            infos[i]["terminal_observation"] = stacked[i].copy()
        self._restart(ended)
        self.history.reset(dones)
        reset_infos = [bench_infos[i] for i in ended]
        extra = self._extra(ended, obs[dones], reset_infos)  # type: ignore[arg-type]
        stacked[dones] = self.history.push(obs[dones], np.zeros(len(ended)), extra, mask=dones)
        self._last[dones] = 0.0
        return stacked, rewards, dones, infos


def sb3_vec_env(
    num_envs: int,
    seed: int = 0,
    *,
    frame_stack: int = 0,
    normalize: bool | dict[str, Any] = False,
    monitor: bool = True,
    workers: int | None = None,
    max_episode_steps: int | None = None,
    **env_kwargs: Any,
) -> VecEnv:
    """An SB3 ``VecEnv`` of ``num_envs`` benches in this process, seeded ``seed + i``.

    Parameters
    ----------
    num_envs : int
    seed : int
        Bench i's first reset uses seed ``seed + i`` (as SB3's ``make_vec_env``).
    frame_stack : int
        0: the observation as it is; n: the last n frames (:class:`HistoryVecEnv`).
    normalize : bool or dict
        Wrap in SB3's ``VecNormalize`` (a dict: its arguments).
    monitor : bool
        Episode returns and lengths in ``infos[i]["episode"]`` (SB3's ``VecMonitor``).
    workers : int, optional
        Threads of the vector env (default: all cores).
    max_episode_steps : int, optional
        Default: the registration's (1500; the BB01 15000).
    **env_kwargs
        :class:`~ballbeam_env.env.BallBeamEnv` arguments.
    """
    if max_episode_steps is None:
        max_episode_steps = _registered_limit(str(env_kwargs.get("preset", "ufpa")))
    vector = BallBeamVectorEnv(
        num_envs,
        workers=workers,
        max_episode_steps=max_episode_steps,
        autoreset_mode=AutoresetMode.SAME_STEP,
        batch_info=False,
        **env_kwargs,
    )
    venv: VecEnv = BallBeamSB3VecEnv(vector)
    venv.seed(int(seed))
    if monitor:
        venv = VecMonitor(venv)
    if frame_stack:
        venv = HistoryVecEnv(venv, int(frame_stack))
    if normalize:
        venv = VecNormalize(venv, **(normalize if isinstance(normalize, dict) else {}))
    return venv
