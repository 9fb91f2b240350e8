"""The SB3 VecEnv over the native vector env: the same as SB3's DummyVecEnv of single envs."""

from __future__ import annotations

import subprocess
import sys

import gymnasium as gym
import numpy as np
import pytest

import ballbeam_env  # noqa: F401 - registers the envs
from ballbeam_env.vector import sb3_vec_env

pytest.importorskip("stable_baselines3")  # the extra "rl"; installed by ".[all]"


def _dummy(n: int, seed: int, wrap: object = None, **kwargs: object) -> object:
    from stable_baselines3.common.vec_env import DummyVecEnv

    def make() -> gym.Env:
        env = gym.make("BallBeam-v0", **kwargs)
        return wrap(env) if wrap else env

    venv = DummyVecEnv([make for _ in range(n)])
    venv.seed(seed)
    return venv


def _run_both(native: object, reference: object, steps: int) -> None:
    np.testing.assert_array_equal(native.reset(), reference.reset())
    rng = np.random.default_rng(2)
    for step in range(steps):
        a = rng.uniform(-1.1, 1.1, (native.num_envs, 1)).astype(np.float32)
        o1, r1, d1, i1 = native.step(a)
        o2, r2, d2, i2 = reference.step(a)
        np.testing.assert_array_equal(o1, o2, err_msg=f"step {step}")
        np.testing.assert_array_equal(r1, r2.astype(np.float32))
        np.testing.assert_array_equal(d1, d2)
        for i in np.flatnonzero(d1):
            np.testing.assert_array_equal(
                i1[i]["terminal_observation"], i2[i]["terminal_observation"]
            )
            assert i1[i]["TimeLimit.truncated"] == i2[i]["TimeLimit.truncated"]
    native.close()
    reference.close()


@pytest.mark.parametrize("obs_mode", ["sensor", "state"])
def test_sb3_vec_env_equals_dummy_vec_env(obs_mode: str) -> None:
    kwargs = {"obs_mode": obs_mode, "randomize": True, "reset_noise_scale": 0.2}
    native = sb3_vec_env(3, seed=4, monitor=False, max_episode_steps=30, **kwargs)
    reference = _dummy(3, 4, lambda e: gym.wrappers.TimeLimit(e.unwrapped, 30), **kwargs)
    _run_both(native, reference, 100)


@pytest.mark.parametrize("obs_mode", ["sensor", "state"])
def test_batched_frame_stack_equals_the_training_wrapper(obs_mode: str) -> None:
    from ballbeam_apps.training.wrappers import HistoryWrapper

    kwargs = {"obs_mode": obs_mode, "reset_noise_scale": 0.2}
    native = sb3_vec_env(2, seed=1, frame_stack=4, monitor=False, max_episode_steps=20, **kwargs)
    reference = _dummy(
        2, 1, lambda e: HistoryWrapper(gym.wrappers.TimeLimit(e.unwrapped, 20), 4), **kwargs
    )
    assert native.observation_space.shape == reference.observation_space.shape
    _run_both(native, reference, 60)


def test_monitor_and_normalize_wrap() -> None:
    from stable_baselines3.common.vec_env import VecNormalize

    venv = sb3_vec_env(2, seed=0, frame_stack=2, normalize=True, max_episode_steps=10)
    assert isinstance(venv, VecNormalize)
    venv.reset()
    episodes = []
    for _ in range(10):
        _, _, dones, infos = venv.step(np.zeros((2, 1), dtype=np.float32))
        episodes += [info["episode"] for info in infos if "episode" in info]
    assert dones.all() and [e["l"] for e in episodes] == [10, 10]
    venv.close()


def test_importing_the_vector_package_does_not_import_sb3(tmp_path: object) -> None:
    code = (
        "import sys, ballbeam_env.vector; "
        "print('stable_baselines3' in sys.modules or 'torch' in sys.modules)"
    )
    out = subprocess.run(
        [sys.executable, "-c", code], cwd=tmp_path, capture_output=True, text=True, check=True
    )
    assert out.stdout.strip() == "False"


def test_batched_training_reward_equals_the_wrapper() -> None:
    from ballbeam_apps.training.wrappers import TrainingRewardWrapper, training_reward_vec_env
    from ballbeam_env.vector import BallBeamVectorEnv
    from ballbeam_env.vector.sb3 import BallBeamSB3VecEnv

    weights = {"tracking": 0.3, "scale": 0.2, "precise": 0.5, "precise_scale": 0.007}
    weights |= {"terminal": 5.0, "approach": 0.4, "approach_scale": 0.05, "approach_speed": 0.2}
    kwargs = {"reset_noise_scale": 0.2, "randomize": True}
    vector = BallBeamVectorEnv(
        3, max_episode_steps=30, autoreset_mode="SameStep", workers=1, **kwargs
    )
    native = training_reward_vec_env(BallBeamSB3VecEnv(vector), **weights)
    native.seed(8)
    reference = _dummy(
        3,
        8,
        lambda e: TrainingRewardWrapper(gym.wrappers.TimeLimit(e.unwrapped, 30), **weights),
        **kwargs,
    )
    native.reset(), reference.reset()
    rng = np.random.default_rng(4)
    ends = 0
    for _ in range(80):
        a = rng.uniform(-1.2, 1.2, (3, 1)).astype(np.float32)
        _, r1, d1, _ = native.step(a)
        _, r2, d2, _ = reference.step(a)
        np.testing.assert_allclose(r1, r2, rtol=1e-6, atol=1e-7)  # float32 rewards
        np.testing.assert_array_equal(d1, d2)
        ends += int(d1.sum())
    assert ends >= 3
    native.close()
    reference.close()


@pytest.mark.parametrize("obs_mode", ["sensor", "state"])
def test_residual_frame_stack_equals_the_training_wrappers(obs_mode: str) -> None:
    from stable_baselines3.common.vec_env import DummyVecEnv

    from ballbeam_apps.training.envs import make_env_fn, make_vector_env

    kwargs = {"obs_mode": obs_mode, "reset_noise_scale": 0.2, "randomize": True}
    residual = {"base": "lqr_fast", "scale": 2.0}  # random actions lose the ball now and then
    reward = {"tracking": 0.3, "precise": 0.5, "precise_scale": 0.007}
    native, layout = make_vector_env("BallBeam-v0", kwargs, 2, 4, reward, residual, workers=1)
    assert layout.base == "lqr_fast" and native.observation_space.shape == (layout.size,)
    reference = DummyVecEnv(
        [make_env_fn("BallBeam-v0", kwargs, 4, i, reward, residual) for i in range(2)]
    )
    for venv in (native, reference):
        venv.seed(6)
    np.testing.assert_array_equal(native.reset(), reference.reset())
    rng = np.random.default_rng(7)
    ends = 0
    for step in range(150):
        a = rng.uniform(-1.0, 1.0, (2, 1)).astype(np.float32)
        o1, r1, d1, i1 = native.step(a)
        o2, r2, d2, i2 = reference.step(a)
        np.testing.assert_array_equal(o1, o2, err_msg=f"step {step}")
        np.testing.assert_allclose(r1, r2, rtol=1e-6, atol=1e-7)
        np.testing.assert_array_equal(d1, d2)
        for i in np.flatnonzero(d1):
            np.testing.assert_array_equal(
                i1[i]["terminal_observation"], i2[i]["terminal_observation"]
            )
            assert i1[i]["episode"]["l"] == i2[i]["episode"]["l"]
        ends += int(d1.sum())
    assert ends >= 1
    native.close()
    reference.close()
