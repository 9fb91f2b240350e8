"""The one episode loop: recording layout, episode ends, probes, and equality with a hand loop."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import ballbeam_env  # noqa: F401
from ballbeam_env.rollout import SAMPLE_FIELDS, run_episode


def _sine_action(obs: np.ndarray, info: dict) -> np.ndarray:
    return np.array([0.3 * np.sin(info["t"] * 3.0)], dtype=np.float32)


def test_recording_equals_a_hand_written_loop_bit_for_bit() -> None:
    env = gym.make("BallBeam-v0", reference="square")
    rollout = run_episode(env, _sine_action, seed=3, steps=60, record_qpos=True)
    obs, info = env.reset(seed=3)
    xs, rewards = [info["x"]], []
    for _ in range(60):
        obs, r, terminated, truncated, info = env.step(_sine_action(obs, info))
        xs.append(info["x"])
        rewards.append(r)
    env.close()
    assert rollout.steps == 60 and not rollout.terminated and not rollout.truncated
    np.testing.assert_array_equal(rollout["x"], np.array(xs))
    np.testing.assert_array_equal(rollout["reward"], np.array(rewards))
    assert all(rollout[name].shape == (61,) for name in SAMPLE_FIELDS)
    assert rollout["qpos"].shape[0] == 61 and rollout["action"].shape == (60,)
    # t: the reset's sample, then one per 20 ms frame.
    np.testing.assert_allclose(np.diff(rollout["t"]), 0.02, atol=1e-9)


def test_a_lost_ball_ends_the_episode_and_says_why() -> None:
    env = gym.make("BallBeam-v0", reference="constant")
    rollout = run_episode(env, lambda obs, info: np.ones(1, dtype=np.float32), seed=0, steps=500)
    env.close()
    # Full tilt lowers the +x end: the ball rolls off well within 10 s (K sin 20° ≈ 2.3 m/s²).
    assert rollout.lost and rollout.steps < 500
    assert rollout.termination in ("ball_left_sensed_travel", "ball_left_beam")
    assert rollout["x"][-1] > 0.225
    assert rollout["action"].size == rollout["x"].size - 1


def test_probes_and_the_hook_before_each_action_see_the_plant() -> None:
    env = gym.make("BallBeam-v0", reference="constant")
    seen: list[int] = []

    def hook(k: int, plant, info: dict) -> None:
        seen.append(k)
        if k == 10:  # a tap on the ball
            plant.physics.place_ball(plant.physics.ball_position(), -0.3)

    rollout = run_episode(
        env,
        lambda obs, info: np.zeros(1, dtype=np.float32),
        seed=1,
        steps=20,
        probes={"v": lambda plant: plant.physics.ball_velocity()},
        before_act=hook,
    )
    env.close()
    assert seen == list(range(20))
    assert rollout["v"].shape == (21,)
    assert rollout["v"][11] < -0.2  # the tap's -0.3 m/s, a frame of rolling later


def test_a_policy_without_the_interface_is_refused() -> None:
    env = gym.make("BallBeam-v0")
    with pytest.raises(TypeError, match="policy="):
        run_episode(env, 42, steps=1)
    with pytest.raises(ValueError, match="steps="):
        run_episode(env, _sine_action, steps=-1)
    env.close()
