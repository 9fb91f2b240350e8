"""The training environment's wrappers: the frame stack (plain or residual) and the reward.

:class:`HistoryWrapper` builds its input with :class:`controllers.ppo.ObservationHistory`, the
code the deployed controller runs, so training and deployment see the same input;
:class:`TrainingRewardWrapper` is an optional reward aligned with the evaluation's error.
"""

from __future__ import annotations

import dataclasses
from typing import Any

import gymnasium as gym
import numpy as np

from controllers.ppo import ObservationHistory, ObsLayout

__all__ = [
    "HistoryWrapper",
    "TrainingReward",
    "TrainingRewardWrapper",
    "residual_history_vec_env",
    "training_reward_vec_env",
]


class HistoryWrapper(gym.Wrapper):
    """Give a policy the last ``n_stack`` observations and actions (a frame stack).

    The stack is built by :class:`controllers.ppo.ObservationHistory`, the code the deployed
    controller uses, so training and deployment see the same input. With ``base`` (e.g.
    ``"pd"``, the firmware PD of Côrte Real (2021)) the policy is a *residual* on that
    controller: each frame also holds the base's action for it, and the environment receives
    ``clip(a_base + residual_scale · a, ±1)`` (:meth:`controllers.ppo.ObsLayout.apply`, as
    deployed). The base is rebuilt for each episode's plant, as the evaluation builds it.
    """

    def __init__(
        self, env: gym.Env, n_stack: int, base: str | None = None, residual_scale: float = 0.0
    ) -> None:
        super().__init__(env)
        self.layout = ObsLayout.for_env(env, n_stack, base, residual_scale)
        self.history = ObservationHistory(self.layout)
        self.observation_space = gym.spaces.Box(
            -np.inf, np.inf, shape=(self.layout.size,), dtype=np.float32
        )
        self._base: Any = None
        self._base_action: float | None = None

    def _base_act(self, obs: np.ndarray, info: dict) -> float | None:
        if self._base is None:
            return None
        return float(np.asarray(self._base.act(obs, info), dtype=np.float64).reshape(-1)[0])

    def reset(self, **kwargs: Any) -> tuple[np.ndarray, dict]:
        obs, info = self.env.reset(**kwargs)
        self.history.reset()
        self._base = self.layout.make_base(self.env)
        self._base_action = self._base_act(obs, info)
        return self.history.push(obs, 0.0, self._base_action), info

    def step(self, action: np.ndarray) -> tuple[np.ndarray, float, bool, bool, dict]:
        value = self.layout.apply(
            self._base_action, float(np.asarray(action, dtype=np.float64).reshape(-1)[0])
        )
        applied = np.array([value], dtype=np.float32)
        obs, reward, terminated, truncated, info = self.env.step(applied)
        self._base_action = self._base_act(obs, info)
        return self.history.push(obs, value, self._base_action), reward, terminated, truncated, info


class TrainingRewardWrapper(gym.Wrapper):
    """A training reward aligned with the evaluation's mean |x − x_ref| (optional).

    ``tracking · (1 − min(|e|/scale, 1)) + precise · exp(−|e|/precise_scale)
    − approach · exp(−|e|/approach_scale) · min(|ė|/approach_speed, 1)
    + tilt · (1 − a²) + smooth · (1 − (Δa/2)²)``, and ``− terminal`` once when the ball is
    lost (the episode terminates). The environment's own tracking term is a
    Gaussian of 5 mm + 100 mm: nearly flat beyond ~150 mm, so the first half of a 350 mm step
    earns almost nothing either way; a linear term rewards every millimetre gained, and the
    optional sharp term (``precise``, e.g. 0.2 over 20 mm) pays for squeezing the limit cycle
    that backlash and deadband cause near the target. The optional approach term charges the
    rate of the error ė = d(x − x_ref)/dt (over the last step, 0 on an episode's first) near
    the target: a ball that arrives fast overshoots and leaves the settling band again, which
    an error-only reward charges too little to outweigh a quicker arrival. Where the reference
    moves (a sine) it charges the speed relative to the reference, not the ball's own. The
    evaluation never sees this reward.

    Parameters
    ----------
    env : gymnasium.Env
    **weights
        The fields of :class:`TrainingReward`:
    tracking : float
        Weight of the linear tracking term.
    scale : float
        Error (m) at which the linear term reaches 0.
    tilt, smooth : float
        Weights of the tilt and command-change costs (as the environment's).
    precise : float
        Weight of the sharp term (0 = off).
    precise_scale : float
        Its e-folding error, m.
    terminal : float
        Penalty for losing the ball (0 = only the lost future reward).
    approach : float
        Weight of the approach term (0 = off).
    approach_scale : float
        Its e-folding error, m: where near the target ė is charged.
    approach_speed : float
        |ė|, m/s, at which the charge is full.
    """

    def __init__(self, env: gym.Env, **weights: float) -> None:
        super().__init__(env)
        self.rule = TrainingReward(**weights)
        self._last = 0.0
        self._e: tuple[float, float] | None = None  # (t, x − x_ref) of the last step

    def reset(self, **kwargs: Any) -> tuple[np.ndarray, dict]:
        self._last, self._e = 0.0, None
        return self.env.reset(**kwargs)

    def step(self, action: np.ndarray) -> tuple[np.ndarray, float, bool, bool, dict]:
        obs, _, terminated, truncated, info = self.env.step(action)
        a = float(np.clip(np.asarray(action, dtype=np.float64).reshape(-1)[0], -1.0, 1.0))
        e, t = info["x"] - info["x_ref"], info["t"]
        rate = 0.0 if self._e is None else abs(e - self._e[1]) / (t - self._e[0])
        reward = float(self.rule(a, self._last, abs(e), terminated, rate))
        self._last, self._e = a, (t, e)
        return obs, reward, terminated, truncated, info


@dataclasses.dataclass(frozen=True)
class TrainingReward:
    """The weights of :class:`TrainingRewardWrapper`'s reward (its parameters) and the reward
    itself, for one bench (floats) or a batch (arrays)."""

    tracking: float = 0.8
    scale: float = 0.2
    tilt: float = 0.1
    smooth: float = 0.1
    precise: float = 0.0
    precise_scale: float = 0.02
    terminal: float = 0.0
    approach: float = 0.0
    approach_scale: float = 0.02
    approach_speed: float = 0.1

    def __post_init__(self) -> None:
        lengths = {
            "scale": self.scale,
            "precise_scale": self.precise_scale,
            "approach_scale": self.approach_scale,
            "approach_speed": self.approach_speed,
        }
        bad = [f"{name}={value}" for name, value in lengths.items() if not value > 0]
        if bad:
            raise ValueError(
                f"TrainingRewardWrapper: {', '.join(bad)} must be > 0 "
                "(scale, precise_scale, approach_scale in m; approach_speed in m/s)"
            )

    def __call__(self, a: Any, last: Any, error: Any, terminated: Any, rate: Any = 0.0) -> Any:
        """The reward of actions ``a`` (clipped) after ``last``, |x − x_ref| = ``error``, m,
        changing at |ė| = ``rate``, m/s."""
        reward = self.tracking * (1.0 - np.minimum(error / self.scale, 1.0))
        if self.precise:
            reward = reward + self.precise * np.exp(-error / self.precise_scale)
        if self.approach:
            near = np.exp(-error / self.approach_scale)
            reward = reward - self.approach * near * np.minimum(rate / self.approach_speed, 1.0)
        reward = reward + self.tilt * (1.0 - a * a) + self.smooth * (1.0 - (0.5 * (a - last)) ** 2)
        return reward - self.terminal * np.asarray(terminated, dtype=float)


def training_reward_vec_env(venv: Any, **weights: float) -> Any:
    """:class:`TrainingRewardWrapper`'s reward for a whole batch: an SB3 ``VecEnvWrapper`` over
    a :class:`ballbeam_env.vector.sb3.BallBeamSB3VecEnv` (it reads the batched info)."""
    from stable_baselines3.common.vec_env import VecEnvWrapper

    from ballbeam_env.vector.sb3 import base_vec_env

    class TrainingRewardVecEnv(VecEnvWrapper):
        def __init__(self) -> None:
            super().__init__(venv)
            self.rule = TrainingReward(**weights)
            self.base = base_vec_env(venv)
            self._a = np.zeros(venv.num_envs)
            self._last = np.zeros(venv.num_envs)
            # (t, x − x_ref) of each bench's last step; NaN after a reset (ė counts 0 then)
            self._t = np.full(venv.num_envs, np.nan)
            self._e = np.zeros(venv.num_envs)

        def reset(self) -> np.ndarray:
            self._last[:] = 0.0
            self._t[:] = np.nan
            return self.venv.reset()

        def step_async(self, actions: np.ndarray) -> None:
            self._a = np.clip(np.asarray(actions, dtype=np.float64).reshape(-1), -1.0, 1.0)
            self.venv.step_async(actions)

        def step_wait(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, list[dict]]:
            obs, _, dones, infos = self.venv.step_wait()
            # The step's own x, x_ref (an ended bench's info is its reset's, with final_info).
            steps = [
                info["final_info"] if done else info
                for info, done in zip(self.base.vector.bench_infos, dones.tolist(), strict=True)
            ]
            x = np.array([info["x"] for info in steps])
            x_ref = np.array([info["x_ref"] for info in steps])
            t = np.array([info["t"] for info in steps])
            e = x - x_ref
            fresh = np.isnan(self._t)
            rate = np.abs(e - self._e) / np.where(fresh, 1.0, t - self._t)
            rate[fresh] = 0.0
            reward = self.rule(self._a, self._last, np.abs(e), self.base.terminated, rate)
            self._last = np.where(dones, 0.0, self._a)
            self._t, self._e = np.where(dones, np.nan, t), e
            return obs, reward.astype(np.float32), dones, infos

    return TrainingRewardVecEnv()


def residual_history_vec_env(venv: Any, layout: ObsLayout) -> Any:
    """:class:`HistoryWrapper`'s residual frame stack for a whole batch (an SB3 ``VecEnv``
    over a :class:`ballbeam_env.vector.sb3.BallBeamSB3VecEnv`): each bench's base controller
    (rebuilt for each episode's plant) acts on the bench's own observation and info; the
    frames, the applied actions and the terminal observations are :class:`HistoryWrapper`'s."""
    from ballbeam_env.vector.sb3 import HistoryVecEnv

    class ResidualHistoryVecEnv(HistoryVecEnv):
        def __init__(self) -> None:
            super().__init__(venv, layout.n_stack, extra=1)
            self.layout = layout
            self._bases: list[Any] = [None] * venv.num_envs
            self._base_actions = np.zeros(venv.num_envs)

        def _applied(self, actions: np.ndarray) -> np.ndarray:
            base, apply = self._base_actions.tolist(), self.layout.apply
            return np.array([apply(b, a) for b, a in zip(base, actions.tolist(), strict=True)])

        def _restart(self, benches: Any) -> None:
            for i in benches:
                self._bases[i] = self.layout.make_base(self.vector.envs[i])

        def _extra(self, benches: Any, obs: np.ndarray, infos: Any) -> np.ndarray:
            out = np.empty(len(benches))
            for row, (i, info) in enumerate(zip(benches, infos, strict=True)):
                action = self._bases[i].act(obs[row], info)
                out[row] = float(np.asarray(action, dtype=np.float64).reshape(-1)[0])
            self._base_actions[list(benches)] = out
            return out

    return ResidualHistoryVecEnv()
