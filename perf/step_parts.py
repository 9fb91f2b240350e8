"""Where an env step's time goes beyond the physics, and how the physics alone scales on threads.

Run: ``python perf/step_parts.py [--frames N] [--rounds R]``. It prints

* one ``BallBeam-v0`` step (``obs_mode="sensor"``, the full bench) timed piece by piece (the
  split path, ``_begin_frame``, ``mj_step``, ``_end_frame``, which ``env.step`` runs as one
  compiled call where it can; that whole call is timed beside it): the workload's command
  (``ballbeam perf``'s :class:`~ballbeam_apps.perf_vector.BallHolder`), the
  action check and the frame before the physics, the physics with the servo's callbacks, the
  frame after it (reference, compiled reading and reward, the info dict), and raw ``mj_step``
  of the same substeps with the callbacks suspended beside it;
* the vector env's compiled physics loop (``batch_kernel.physics``, no Python, no GIL) over
  64 benches on one thread and split over two: what ``workers=2`` could give at most.

Each case keeps its best round. A measurement, not a test: it asserts nothing.
"""

from __future__ import annotations

import argparse
import threading
import time

import mujoco
import numpy as np

from ballbeam_apps.perf import _raw_runner
from ballbeam_apps.perf_vector import BallHolder
from ballbeam_env.env import BallBeamEnv
from ballbeam_env.vector import BallBeamVectorEnv
from ballbeam_env.vector import batch_kernel as bk


def step_pieces(frames: int) -> dict[str, float]:
    """µs per step of each piece of an env step, over ``frames`` steps."""
    env = BallBeamEnv(reference="sine")
    holder = BallHolder(1, env.dt)
    info = env.reset(seed=0)[1]
    holder.reset(np.array([info["x_fused"]]))
    clock = time.perf_counter_ns
    parts = dict.fromkeys(("command", "before the physics", "physics", "after the physics"), 0)
    for _ in range(frames):
        t0 = clock()
        a = holder.one(info["x_fused"], info["x_ref"])
        t1 = clock()
        value = env._begin_frame(env.checked_action(a))  # noqa: SLF001 - env.step's own pieces
        t2 = clock()
        mujoco.mj_step(env.model, env.data, nstep=env.frame_skip)
        t3 = clock()
        _, _, terminated, truncated, info = env._end_frame(value)  # noqa: SLF001
        t4 = clock()
        for name, dt in zip(parts, (t1 - t0, t2 - t1, t3 - t2, t4 - t3), strict=True):
            parts[name] += dt
        if terminated or truncated:
            info = env.reset()[1]
    env.close()
    return {name: ns / frames / 1e3 for name, ns in parts.items()}


def whole_steps(frames: int) -> float:
    """µs per ``env.step`` as it runs (the whole frame in one compiled call), the same
    workload, each call timed on its own."""
    env = BallBeamEnv(reference="sine")
    holder = BallHolder(1, env.dt)
    info = env.reset(seed=0)[1]
    holder.reset(np.array([info["x_fused"]]))
    clock, total = time.perf_counter_ns, 0
    for _ in range(frames):
        a = holder.one(info["x_fused"], info["x_ref"])
        t0 = clock()
        _, _, terminated, truncated, info = env.step(a)
        total += clock() - t0
        if terminated or truncated:
            info = env.reset()[1]
    env.close()
    return total / frames / 1e3


def physics_threads(n: int, frames: int) -> tuple[float, float]:
    """µs per bench-step of ``batch_kernel.physics`` over ``n`` benches: (1 thread, 2 threads)."""
    vec = BallBeamVectorEnv(n, workers=1, reference="sine")
    vec.reset(seed=0)
    batch = vec._batch  # noqa: SLF001 - the batch's address tables
    benches = np.arange(n, dtype=np.int64)
    halves = (benches[: n // 2], benches[n // 2 :])

    def physics(share: np.ndarray) -> None:
        for _ in range(frames):
            bk.physics(share, batch.model_addresses, batch.data_addresses, batch.frame_skip)

    start = time.perf_counter()
    physics(benches)
    one = time.perf_counter() - start
    threads = [threading.Thread(target=physics, args=(half,)) for half in halves]
    start = time.perf_counter()
    for thread in threads:
        thread.start()
    for thread in threads:
        thread.join()
    two = time.perf_counter() - start
    vec.close()
    scale = 1e6 / (n * frames)
    return one * scale, two * scale


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--frames", type=int, default=3000, help="env steps per round")
    parser.add_argument("--rounds", type=int, default=3, help="rounds; each case keeps its best")
    args = parser.parse_args()
    raw_run, raw_close = _raw_runner(args.frames)
    best: dict[str, float] = {}
    one = two = float("inf")
    for _ in range(args.rounds):
        pieces = step_pieces(args.frames)
        pieces["raw mj_step (callbacks suspended)"] = raw_run() / args.frames * 1e6
        pieces["whole"] = whole_steps(args.frames)
        for name, us in pieces.items():
            best[name] = min(best.get(name, us), us)
        o, t = physics_threads(64, max(args.frames // 20, 10))
        one, two = min(one, o), min(two, t)
    raw_close()
    raw = best.pop("raw mj_step (callbacks suspended)")
    whole = best.pop("whole")
    print(f"BallBeam-v0 step, µs (best of {args.rounds} rounds of {args.frames} steps):")
    for name, us in best.items():
        print(f"  {name:<20} {us:7.1f}")
    around = best["before the physics"] + best["after the physics"]
    ratio = best["physics"] / raw
    print(f"  {'raw mj_step':<20} {raw:7.1f}   (the physics with callbacks: {ratio:.2f} × raw)")
    print(
        f"  the pieces' step: {best['physics'] + around:.1f} µs = "
        f"{(best['physics'] + around) / raw:.2f} × raw ({around:.1f} µs around the physics)"
    )
    print(
        f"  env.step as it runs (the whole frame in one compiled call), timed per call: "
        f"{whole:.1f} µs = {whole / raw:.2f} × raw"
    )
    print(
        f"batch_kernel.physics, 64 benches: 1 thread {one:.1f}, 2 threads {two:.1f} µs per "
        f"bench-step = {one / two:.2f} ×"
    )


if __name__ == "__main__":
    main()
