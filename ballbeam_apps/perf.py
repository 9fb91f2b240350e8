"""``ballbeam perf``: how fast the bench runs, side by side in one run.

Measures, on this machine:

* environment steps/s for each observation mode on the full bench, one process, commanded by
  a damped proportional law that keeps the ball on the beam (:class:`BallHolder`: the figure
  is of env steps, an episode's reset is rare);
* the raw ``mj_step`` of the same model with the same substeps (servo gains in the model,
  callbacks suspended, ``ctrl`` written once per frame, a busy command sequence, the ball put
  back in the middle near an end): the floor;
* the servo callback's share and the sensor pipeline's share of an environment step;
* scaling over 1 and 2 processes: independent processes, and gymnasium's AsyncVectorEnv;
* offscreen render frames/s at 640 × 480 (OSMesa when there is no display);
* the native vector env (``ballbeam_env.vector``): µs per bench-step for N = 1, 8, 32, 64
  benches and 1 or 2 worker threads, against raw physics;
* PPO training throughput of whole ``ballbeam train`` runs, the native vector env against
  SB3's ``SubprocVecEnv`` (:mod:`ballbeam_apps.perf_vector`), and the learner alone over an env
  that costs nothing, with the bound it sets, if stable-baselines3 is installed.

It prints a table with the ratios against the speed targets: an environment step at most
1.3 × the raw physics (by the wall clock and by the thread's CPU time, which a busy machine
disturbs less), at least 165 × real time on one core, and 2 processes at least 1.7 × one; and
the load average at the start and at the end. A measurement, not a test: it asserts nothing.

Run: ``ballbeam perf [--seconds S] [--skip-render] [--skip-vector] [--skip-ppo] [--ppo-steps N]``.
"""

from __future__ import annotations

import argparse
import math
import os
import time
from collections.abc import Callable

import ballbeam_env  # noqa: F401 - chooses MUJOCO_GL, which mujoco reads when it is imported

# isort: split
import mujoco
import numpy as np

from ballbeam_apps.help_format import DefaultsHelpFormatter
from ballbeam_apps.perf_vector import (
    PPO_FREE,
    PPO_SUBPROC,
    PPO_VECTOR,
    BallHolder,
    measure_training,
    measure_vector,
    throughput_bound,
)
from ballbeam_env.callbacks import callbacks_suspended
from ballbeam_env.env import BallBeamEnv

__all__ = ["main", "measure_step_times", "measure_parts"]

REAL_TIME_TARGET = 165.0
"""× real time on one core: Open Ball & Beam's two-state ODE simulator's speed here."""


def _commands(n: int) -> np.ndarray:
    """A fixed, busy command sequence: a 15° sine with a 2 s period plus small steps."""
    k = np.arange(n)
    return (0.75 * np.sin(2 * np.pi * k / 100.0) + 0.1 * np.sign(np.sin(k / 7.0))).astype(
        np.float32
    )


def _env_runner(obs_mode: str, frames: int) -> tuple[Callable[[], float], Callable[[], None]]:
    """(time one block of ``frames`` env steps, close): full bench, one process."""
    env = BallBeamEnv(obs_mode=obs_mode, reference="sine")
    holder = BallHolder(1, env.dt)  # keeps the ball on the beam: env steps, seldom a reset

    def run() -> float:
        info = env.reset(seed=0)[1]
        holder.reset(np.array([info["x_fused"]]))
        start = time.perf_counter()
        for _ in range(frames):
            _, _, terminated, truncated, info = env.step(holder.one(info["x_fused"], info["x_ref"]))
            if terminated or truncated:
                info = env.reset()[1]
        return time.perf_counter() - start

    return run, env.close


def _raw_runner(frames: int) -> tuple[Callable[[], float], Callable[[], None]]:
    """(time one block of ``frames`` raw 20 ms frames, close): the same model, substeps and
    commands, callbacks suspended, the servo's gains in the model and ``ctrl`` written once per
    frame."""
    env = BallBeamEnv(reference="sine")
    model, data = env.model, env.data
    actuator = model.actuator("servo").id
    angles = [float(a) for a in _commands(frames) * env.command_limit]
    skip = env.frame_skip

    def run() -> float:
        with callbacks_suspended():
            env.physics.reset()
            env.servo.reset(ball_x=0.0)
            env.physics.place_ball(0.0)
            start = time.perf_counter()
            for angle in angles:
                data.ctrl[actuator] = angle
                mujoco.mj_step(model, data, nstep=skip)
                if abs(env.physics.ball_position()) > 0.2:
                    env.physics.place_ball(0.0)
            return time.perf_counter() - start

    return run, env.close


def measure_step_times(frames: int, rounds: int = 9) -> tuple[dict[str, float], dict[str, float]]:
    """(wall, cpu): best µs per step of the raw physics and of the env in each observation
    mode, by the wall clock and by the calling thread's CPU time (``time.thread_time``: unlike
    the wall clock it leaves out the spells when other jobs hold the core).

    The cases run in interleaved rounds (raw, sensor, adc, state, raw, ...) and each keeps its
    fastest round: a slow spell of a shared machine then hits every case alike instead of
    deciding one ratio.
    """
    runners = {"raw": _raw_runner(frames)}
    for mode in ("sensor", "adc", "state"):
        runners[mode] = _env_runner(mode, frames)
    best = dict.fromkeys(runners, math.inf)
    best_cpu = dict.fromkeys(runners, math.inf)
    for run, _ in runners.values():  # warm-up: compiled kernels, first allocations
        run()
    for _ in range(rounds):
        for name, (run, _) in runners.items():
            cpu = time.thread_time()
            best[name] = min(best[name], run())
            best_cpu[name] = min(best_cpu[name], time.thread_time() - cpu)
    for _, close in runners.values():
        close()
    return (
        {name: seconds / frames * 1e6 for name, seconds in best.items()},
        {name: seconds / frames * 1e6 for name, seconds in best_cpu.items()},
    )


def measure_parts(frames: int) -> dict[str, float]:
    """µs per step of the servo's callbacks and of the sensor pipeline (sample + process)."""
    env = BallBeamEnv(reference="sine")
    env.reset(seed=0)
    actions = _commands(frames)
    sensor_s = 0.0
    for a in actions:
        start = time.perf_counter()
        raw = env._sample()
        env._observe(raw, float(a))
        sensor_s += time.perf_counter() - start
        env.step(a[None])
    # Callbacks: the same frames stepped with and without the dispatcher.
    model, data = env.model, env.data
    skip = env.frame_skip
    with_cb = without_cb = 0.0
    for a in actions:
        env.servo.command_angle(float(a) * env.command_limit)
        start = time.perf_counter()
        mujoco.mj_step(model, data, nstep=skip)
        with_cb += time.perf_counter() - start
        with callbacks_suspended():
            start = time.perf_counter()
            mujoco.mj_step(model, data, nstep=skip)
            without_cb += time.perf_counter() - start
        if abs(env.physics.ball_position()) > 0.2:
            env.physics.place_ball(0.0)
    env.close()
    return {
        "sensor pipeline": sensor_s / frames * 1e6,
        "servo callbacks": max(with_cb - without_cb, 0.0) / frames * 1e6,
    }


def _vec_steps_per_s(n_envs: int, frames: int) -> float:
    import gymnasium as gym

    envs = gym.vector.AsyncVectorEnv(
        [lambda: gym.make("ballbeam_env:BallBeam-v0") for _ in range(n_envs)],
        autoreset_mode=gym.vector.AutoresetMode.NEXT_STEP,
    )
    envs.reset(seed=0)
    actions = _commands(frames)
    start = time.perf_counter()
    for a in actions:
        envs.step(np.full((n_envs, 1), a, dtype=np.float32))
    elapsed = time.perf_counter() - start
    envs.close()
    return n_envs * frames / elapsed


def _process_worker(frames: int) -> float:
    """One process's env steps/s on its own core (a worker of :func:`process_scaling`)."""
    env = BallBeamEnv(reference="sine")
    env.reset(seed=0)
    actions = [np.array([a], dtype=np.float32) for a in _commands(frames)]
    for a in actions[:50]:  # warm-up: caches, first-episode allocations
        env.step(a)
    start = time.perf_counter()
    for a in actions:
        _, _, terminated, truncated, _ = env.step(a)
        if terminated or truncated:
            env.reset()
    elapsed = time.perf_counter() - start
    env.close()
    return frames / elapsed


def process_scaling(n_processes: int, frames: int) -> float:
    """Aggregate env steps/s of ``n_processes`` independent processes stepping at once.

    How the environment itself scales over cores (no coordinating process, no pipes), as the
    benchmark's ``--jobs`` and any one-env-per-core set-up use it.
    """
    import multiprocessing as mp

    with mp.get_context("spawn").Pool(n_processes) as pool:
        return float(sum(pool.map(_process_worker, [frames] * n_processes)))


def measure_render(frames: int) -> float | None:
    """Frames/s of offscreen rendering at 640 × 480, or None when GL is unavailable."""
    try:
        env = BallBeamEnv(render_mode="rgb_array", width=640, height=480)
        env.reset(seed=0)
        env.render()  # create the context outside the timing
        start = time.perf_counter()
        for _ in range(frames):
            env.render()
        elapsed = time.perf_counter() - start
        env.close()
    except Exception as error:  # noqa: BLE001 - report, do not end the whole measurement
        print(f"render: unavailable ({type(error).__name__}: {error})")
        return None
    return frames / elapsed


def _print_vector(frames: int, bench_steps: int, rounds: int) -> None:
    """The native vector env's µs per bench-step against raw physics, 1 and 2 workers: the
    wall clock, and for one worker also the calling thread's CPU time (robust on a busy
    machine: the spells when other jobs hold the core are left out)."""
    raw_run, raw_close = _raw_runner(frames)
    times, cpu, cores = measure_vector(bench_steps, raw_run, frames, rounds=max(min(rounds, 5), 1))
    raw_close()
    raw_us, raw_cpu = times["raw"], cpu["raw"]
    print(
        f"\nnative vector env (ballbeam_env.vector), µs per bench-step; raw {raw_us:.1f} µs "
        f"(CPU {raw_cpu:.1f} µs)"
    )
    print(
        f"{'N':>4}  {'workers=1':>16}  {'workers=2':>16}  2 vs 1 (≥ 1.8 for N ≥ 32; cores "
        "the 2 got)  workers=1 by CPU time"
    )
    for n in (1, 8, 32, 64):
        one, two, one_cpu = times[(n, 1)], times[(n, 2)], cpu[(n, 1)]
        target = " (≤ 1.15)" if n >= 32 else ""
        print(
            f"{n:>4}  {one:>7.1f} = {one / raw_us:4.2f}×  {two:>7.1f} = {two / raw_us:4.2f}×  "
            f"{one / two:.2f} × ({cores[(n, 2)]:.2f} cores){'':>23}  "
            f"{one_cpu:>7.1f} = {one_cpu / raw_cpu:4.2f}×{target}"
        )


def _print_learner_ceiling(steps: int, raw_us: float, subproc: float | None) -> None:
    """The learner alone (``--set vec_env=free``) and the most any env path could train at:
    the learner plus the raw physics split ideally over the cores."""
    ceiling = measure_training(steps, PPO_FREE)
    if ceiling is None:
        return
    cores = os.cpu_count() or 1
    bound = throughput_bound(ceiling, raw_us, cores)
    print(f"PPO learner alone (an env that costs nothing): {ceiling:.0f} env steps/s")
    versus = f" = {bound / subproc:.2f} × SubprocVecEnv" if subproc else ""
    print(
        f"  + each env step at the raw physics ({raw_us:.1f} µs) split over {cores} cores: "
        f"at most {bound:.0f} env steps/s{versus}"
    )


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog="ballbeam perf",
        description="How fast the bench runs, side by side in one run.",
        formatter_class=DefaultsHelpFormatter,
    )
    parser.add_argument("--seconds", type=float, default=20.0, help="simulated s per round")
    parser.add_argument(
        "--rounds", type=int, default=9, help="interleaved rounds; each case keeps its best"
    )
    parser.add_argument("--skip-render", action="store_true", help="no offscreen render figure")
    parser.add_argument("--skip-ppo", action="store_true", help="no PPO training throughput")
    parser.add_argument(
        "--ppo-steps",
        type=int,
        default=16384,
        help="env steps of each PPO training run (vector env, SubprocVecEnv)",
    )
    parser.add_argument(
        "--vector-steps",
        type=int,
        default=None,
        help="bench-steps per case and round of the native vector env (default: the frames "
        "of --seconds)",
    )
    parser.add_argument("--skip-vector", action="store_true", help="no native vector env figures")
    args = parser.parse_args(argv)
    if not args.seconds > 0:
        parser.error("--seconds must be > 0")
    if args.rounds < 1:
        parser.error("--rounds must be an integer ≥ 1")
    frames = max(int(args.seconds / 0.02), 10)

    print(
        f"ballbeam perf: {frames} frames of 20 ms per case and round, best of {args.rounds} "
        "interleaved rounds; "
        f"{os.cpu_count()} cores; MUJOCO_GL={os.environ.get('MUJOCO_GL')}; "
        f"load average {os.getloadavg()[0]:.2f} (figures hold for an idle machine only)"
    )
    times, cpu = measure_step_times(frames, args.rounds)
    raw_us, raw_cpu = times["raw"], cpu["raw"]
    rows: list[tuple[str, float, str]] = []
    rows.append(("raw mj_step, 10 substeps", raw_us, f"the floor (CPU {raw_cpu:.1f} µs)"))
    for mode in ("sensor", "adc", "state"):
        us, us_cpu = times[mode], cpu[mode]
        rt = 20e3 / us
        rows.append(
            (
                f"env step, obs_mode={mode}",
                us,
                f"{us / raw_us:.2f} × raw, {rt:.0f} × real time (≥ {REAL_TIME_TARGET:.0f}); "
                f"by CPU time {us_cpu:.1f} µs = {us_cpu / raw_cpu:.2f} × raw (≤ 1.3)",
            )
        )
    parts = measure_parts(frames)
    for name, us in parts.items():
        rows.append((f"  of which {name}", us, f"{us / raw_us:.0%} of raw"))
    width = max(len(r[0]) for r in rows)
    print(f"\n{'case':<{width}}  {'µs/step':>9}  ratio")
    for name, us, note in rows:
        print(f"{name:<{width}}  {us:>9.1f}  {note}")

    # Alternating rounds, each keeping its best, as above: one slow spell must not decide it.
    one = two = 0.0
    for _ in range(3):
        one = max(one, process_scaling(1, 4 * frames))
        two = max(two, process_scaling(2, 4 * frames))
    print(
        f"\nindependent processes (best of 3 alternating rounds): 1 process {one:.0f} steps/s, "
        f"2 processes {two:.0f} steps/s = {two / one:.2f} × (≥ 1.7)"
    )
    one = _vec_steps_per_s(1, frames)
    two = _vec_steps_per_s(2, frames)
    print(
        f"vector env (AsyncVectorEnv, + the parent's pipes): 1 worker {one:.0f} steps/s, "
        f"2 workers {two:.0f} steps/s = {two / one:.2f} ×"
    )
    if not args.skip_render:
        fps = measure_render(min(frames, 300))
        if fps is not None:
            print(f"render: {fps:.0f} frames/s at 640 × 480 (≥ 100)")
    if not args.skip_vector:
        _print_vector(frames, args.vector_steps or frames, args.rounds)
    if not args.skip_ppo:
        vector = measure_training(args.ppo_steps, PPO_VECTOR)
        subproc = measure_training(args.ppo_steps, PPO_SUBPROC)
        if vector is not None:
            print(f"PPO training, vector env: {vector:.0f} env steps/s")
        if subproc is not None:
            print(f"PPO training, SubprocVecEnv: {subproc:.0f} env steps/s")
        print(f"  (ballbeam train --set {' '.join(PPO_VECTOR)}; --set {' '.join(PPO_SUBPROC)})")
        if vector and subproc:
            print(f"PPO training: vector env / SubprocVecEnv = {vector / subproc:.2f} × (≥ 7)")
        _print_learner_ceiling(args.ppo_steps, raw_us, subproc)
    print(f"load average at the end {os.getloadavg()[0]:.2f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
