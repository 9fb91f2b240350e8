"""Measure the bench PD's return on the registered BallBeam-v0, the basis of its threshold.

Run: ``python scripts/reward_threshold.py [--episodes 20]``. Prints the mean, spread and the
per-step mean of the firmware PD's episode return (30 s, random steps, full bench). The
registration's ``reward_threshold`` is this mean, rounded down to 10: an agent "solves" the
task when it does as well as the bench's own controller (see docs/env.md).
"""

from __future__ import annotations

import argparse

import gymnasium as gym
import numpy as np

import ballbeam_env  # noqa: F401 - registers the ids
from ballbeam_env.rollout import run_episode
from controllers import make_controller


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--episodes", type=int, default=20)
    args = parser.parse_args(argv)
    env = gym.make("BallBeam-v0")
    controller = make_controller("pd", env)
    returns, lengths = [], []
    for seed in range(args.episodes):
        rollout = run_episode(env, controller, seed=seed)
        returns.append(sum(rollout["reward"].tolist()))  # summed in step order
        lengths.append(rollout.steps)
    r = np.array(returns)
    print(
        f"PD return over {args.episodes} episodes: mean {r.mean():.1f}, std {r.std():.1f}, "
        f"min {r.min():.1f}, max {r.max():.1f}; steps {np.mean(lengths):.0f} "
        f"(max {env.spec.max_episode_steps}); per step {r.mean() / np.mean(lengths):.3f}"
    )
    print(f"threshold (mean rounded down to 10): {10 * np.floor(r.mean() / 10):.0f}")


if __name__ == "__main__":
    main()
