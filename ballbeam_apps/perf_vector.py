"""``ballbeam perf``'s figures of many benches per process: the native vector env and PPO training.

* Wall time per bench-step of :class:`ballbeam_env.vector.BallBeamVectorEnv` for N benches and
  1 or 2 worker threads, in rounds interleaved with the raw ``mj_step`` of the same substeps
  (each case keeps its best round), as ratios to raw.
* PPO training throughput, the wall clock of whole ``ballbeam train`` runs (rollouts and
  learner) of the shipped plain policy's configuration (``ppo.yml``),
  once over the native vector env and once over SB3's ``SubprocVecEnv``, in the same run; and
  once over an env that costs nothing (the learner alone), with the bound it sets.
"""

from __future__ import annotations

import math
import re
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable

import numpy as np

__all__ = [
    "PPO_FREE",
    "PPO_SUBPROC",
    "PPO_VECTOR",
    "measure_training",
    "measure_vector",
    "throughput_bound",
]

PPO_VECTOR = ("vec_env=vector",)
"""``--set`` of the vector-env run: the shipped plain policy's ``ppo.yml`` as it is (32 benches
× 256 steps = 8 192 samples per rollout, minibatches of 2 048, 5 epochs)."""
PPO_SUBPROC = ("vec_env=subproc", "n_envs=4", "n_steps=2048")
"""``--set`` of the ``SubprocVecEnv`` run: the same configuration on 4 worker processes (more
do not help on 2 cores) × 2 048 steps, so that the rollouts and the learner's work per sample
are the vector run's; only the path of the env steps differs."""


PPO_FREE = ("vec_env=free",)
"""``--set`` of the learner alone: the vector run's configuration over an env that costs nothing
(``ballbeam_apps.training.free_env``), the ceiling of any env path's throughput."""


def throughput_bound(ceiling: float, raw_us: float, cores: int) -> float:
    """Env steps/s of PPO training at most: the learner alone at ``ceiling`` steps/s, plus each
    env step costing only the raw physics ``raw_us`` µs split ideally over ``cores`` cores.

    The learner and the env steps take turns (PPO collects a rollout, then updates), so
    their times per env step add: ``1 / (1 / ceiling + raw_us / cores)``.
    """
    return 1.0 / (1.0 / ceiling + raw_us * 1e-6 / cores)


class BallHolder:
    """The perf workload's commands: a damped proportional law on the Sharp pair's fused reading
    toward half the reference (−0.8 per m of error − 2.0 per m/s of its smoothed rate), for a
    batch of benches.

    It keeps the ball rolling across the middle of the beam (the env's ±200 mm sine reference
    halved: no episode ended in 1 500 steps of 16 benches), so that the figures time env steps,
    as a training run makes them once its policy holds the ball. An open-loop command sequence
    loses the ball every ~40 steps, and an episode's reset (0.6–0.9 ms) would then be a sixth
    of the figure; the full reference, which this law overshoots at its peaks, lost it about
    every 300 bench-steps.
    """

    KP, KD, SMOOTHING, TARGET = 0.8, 2.0, 0.2, 0.5

    def __init__(self, n: int, dt: float) -> None:
        self.dt = dt
        self.prev = np.zeros(n)
        self.rate = np.zeros(n)
        self._one = (0.0, 0.0)  # (prev, rate) of :meth:`one`
        self._one_out = np.zeros(1, np.float32)

    def reset(self, x: np.ndarray) -> None:
        self.prev[:] = x
        self.rate[:] = 0.0
        self._one = (float(self.prev[0]), 0.0)

    def __call__(self, x: np.ndarray, x_ref: np.ndarray) -> np.ndarray:
        """Commands (N, 1), float32, for the readings ``x`` and references ``x_ref`` (m)."""
        x = np.asarray(x, dtype=np.float64)
        self.rate += self.SMOOTHING * ((x - self.prev) / self.dt - self.rate)
        self.prev[:] = x
        a = np.clip(-(self.KP * (x - self.TARGET * x_ref) + self.KD * self.rate), -1.0, 1.0)
        return a.astype(np.float32).reshape(-1, 1)

    def one(self, x: float, x_ref: float) -> np.ndarray:
        """The command (1,), float32, of a single bench, in scalar arithmetic (in the timed
        loop a batch's NumPy calls would cost more than the env's own Python), in one array
        that each call rewrites."""
        prev, rate = self._one
        rate += self.SMOOTHING * ((x - prev) / self.dt - rate)
        self._one = (x, rate)
        a = -(self.KP * (x - self.TARGET * x_ref) + self.KD * rate)
        self._one_out[0] = min(max(a, -1.0), 1.0)
        return self._one_out


def _vector_runner(
    n: int, workers: int, steps: int
) -> tuple[Callable[[], tuple[float, float, float]], Callable]:
    from ballbeam_env.vector import BallBeamVectorEnv

    vec = BallBeamVectorEnv(n, workers=workers, reference="sine")
    holder = BallHolder(n, vec.envs[0].dt)

    def run() -> tuple[float, float, float]:
        obs, _ = vec.reset(seed=0)
        holder.reset(obs[:, 2])
        start, cpu, process = time.perf_counter(), time.thread_time(), time.process_time()
        for _ in range(steps):
            # sensor observations: [2] the fused reading, [4] the reference. NEXT_STEP
            # autoreset: a lost ball is reset in the next step.
            obs = vec.step(holder(obs[:, 2], obs[:, 4]))[0]
        wall = time.perf_counter() - start
        return wall, time.thread_time() - cpu, time.process_time() - process

    return run, vec.close


def measure_vector(
    bench_steps: int,
    raw: Callable[[], float],
    raw_frames: int,
    sizes: tuple[int, ...] = (1, 8, 32, 64),
    workers: tuple[int, ...] = (1, 2),
    rounds: int = 3,
) -> tuple[dict[tuple[int, int] | str, float], dict[tuple[int, int] | str, float]]:
    """(wall, cpu, cores): µs per bench-step of the vector env for each (N, workers), and
    ``"raw"``: µs per frame of ``raw()`` (which times ``raw_frames`` raw frames), rounds
    interleaved, best kept. ``cpu`` is the calling thread's CPU time (``time.thread_time``):
    with one worker all the work, and unlike the wall clock it leaves out the spells when other
    jobs hold the core. ``cores``: the process's CPU time over the wall clock in the best round
    (how many cores the workers got).

    Each case runs about ``bench_steps`` bench-steps per round (``bench_steps // N`` vector
    steps, at least 10)."""

    def raw_run() -> tuple[float, float, float]:
        cpu = time.thread_time()
        wall = raw()
        cpu = time.thread_time() - cpu
        return wall, cpu, cpu

    Runner = Callable[[], tuple[float, float, float]]
    runners: dict[tuple[int, int] | str, tuple[Runner, Callable, int]]
    runners = {"raw": (raw_run, lambda: None, raw_frames)}
    for n in sizes:
        steps = max(bench_steps // n, 10)
        for w in workers:
            run, close = _vector_runner(n, w, steps)
            runners[(n, w)] = (run, close, n * steps)
    wall = dict.fromkeys(runners, math.inf)
    cpu = dict.fromkeys(runners, math.inf)
    cores = dict.fromkeys(runners, 0.0)
    for run, _, _ in runners.values():  # warm-up
        run()
    for _ in range(rounds):
        for key, (run, _, _) in runners.items():
            w, c, p = run()
            if w < wall[key]:
                cores[key] = p / w
            wall[key], cpu[key] = min(wall[key], w), min(cpu[key], c)
    for _, close, _ in runners.values():
        close()
    scale = {key: 1e6 / runners[key][2] for key in runners}
    return (
        {key: wall[key] * scale[key] for key in runners},
        {key: cpu[key] * scale[key] for key in runners},
        cores,
    )


_RATE = re.compile(r"(\d+) steps/s in learn")


def measure_training(total_steps: int, overrides: tuple[str, ...]) -> float | None:
    """Env steps/s of one ``ballbeam train --algo ppo`` run with ``--set overrides``: the wall
    clock of its ``learn()`` (rollouts and learner, as the run reports it; the set-up before
    and the saves after are left out); None if SB3 is not installed or the run fails (its
    output is printed)."""
    try:
        import stable_baselines3  # noqa: F401
    except ImportError:
        print("PPO training: stable-baselines3/torch not installed (pip install '.[rl]')")
        return None
    with tempfile.TemporaryDirectory() as folder:
        command = [
            sys.executable,
            "-m",
            "ballbeam_apps.cli",
            "train",
            "--algo",
            "ppo",
            "--timesteps",
            str(int(total_steps)),
            "--no-eval",
            "--no-progress",
            "--log-dir",
            folder,
            "--run-name",
            "perf",
            "--set",
            *overrides,
        ]
        out = subprocess.run(command, capture_output=True, text=True, cwd=folder, check=False)
    match = _RATE.search(out.stdout)
    if out.returncode != 0 or match is None:
        print(f"PPO training ({' '.join(overrides)}) failed:\n{out.stdout}\n{out.stderr}")
        return None
    return float(match.group(1))
