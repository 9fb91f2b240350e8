"""What Ray costs and gains the benchmark: episodes/s on one node and on two, Ray's overhead
per episode, and a randomised evaluation's wall time (docs/cluster.md).

On this machine, side by side in one run: the same episodes (``robust``, the square test on
randomised benches) recorded in this process, then as Ray tasks on a one-node cluster (one CPU)
and on a two-node cluster (a second node of one CPU joined), both on 127.0.0.1 only
(``ray.cluster_utils.Cluster``); then ``ballbeam bench --randomized N --ray`` on the two
nodes. Ray's overhead per episode is measured directly (tasks that only return
arrays of a recording's shapes, on one CPU) and as the one-node time per episode minus the
in-process one (the best of a run before and after). The machine's
load average is printed: on a shared machine the figures are only comparable within one run.

    python scripts/cluster_perf.py [--episodes 40] [--duration 40] [--benches 1000]
"""

from __future__ import annotations

import argparse
import json
import os
import tempfile
import time
from pathlib import Path
from typing import Any

os.environ.setdefault("RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER", "0")  # the loopback, before Ray
# One thread, as in the benchmark's workers (worker_init) and Ray's (OMP_NUM_THREADS=1): the
# in-process baseline must not be slowed by a BLAS thread pool fighting for the cores.
for _name in ("OMP_NUM_THREADS", "MKL_NUM_THREADS", "OPENBLAS_NUM_THREADS"):
    os.environ.setdefault(_name, "1")


def _episodes(controller: str, n: int, duration: float) -> list[Any]:
    from ballbeam_apps.benchmark import BenchmarkConfig, plan_episodes

    config = BenchmarkConfig(
        controllers=(controller,), scenarios=("robust",), episodes={"robust": n}, duration=duration
    )
    episodes, _ = plan_episodes(config)
    return list(episodes.values())


def _in_process(episodes: list[Any]) -> float:
    from ballbeam_apps.benchmark import record_episode

    record_episode(episodes[0])  # warm: imports, compiled kernels
    start = time.perf_counter()
    for episode in episodes:
        record_episode(episode)
    return time.perf_counter() - start


def _task_overhead(recording: dict[str, Any], n: int) -> float:
    """s per task of Ray alone: tasks that only return arrays of a recording's shapes."""
    import numpy as np
    import ray

    shapes = {k: (v.shape, v.dtype.str) for k, v in recording["arrays"].items()}

    @ray.remote(num_cpus=1)
    def payload(shapes: dict[str, Any]) -> dict[str, Any]:
        return {k: np.zeros(shape, dtype) for k, (shape, dtype) in shapes.items()}

    ray.get([payload.remote(shapes) for _ in range(4)])  # warm
    start = time.perf_counter()
    ray.get([payload.remote(shapes) for _ in range(n)])
    return (time.perf_counter() - start) / n


def _on_ray(episodes: list[Any]) -> float:
    from ballbeam_apps.cluster.executor import RayExecutor

    executor = RayExecutor()
    executor.run(episodes[:2], lambda ep, rec: None)  # warm the workers
    start = time.perf_counter()
    executor.run(episodes, lambda ep, rec: None)
    return time.perf_counter() - start


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--episodes", type=int, default=40, help="episodes per throughput run")
    parser.add_argument("--duration", type=float, default=40.0, help="s per episode")
    parser.add_argument("--benches", type=int, default=1000, help="randomised evaluation size")
    parser.add_argument("--controller", default="pd")
    parser.add_argument("--json", type=Path, default=None, help="also write the figures here")
    args = parser.parse_args()

    import ray
    from ray.cluster_utils import Cluster

    from ballbeam_apps.benchmark import BenchmarkConfig, run_benchmark
    from ballbeam_apps.cluster.executor import RayExecutor

    figures: dict[str, Any] = {"load_before": os.getloadavg(), "cpu_count": os.cpu_count()}
    episodes = _episodes(args.controller, args.episodes, args.duration)
    local = _in_process(episodes)
    from ballbeam_apps.benchmark import record_episode

    recording = record_episode(episodes[0])
    node = {"num_cpus": 1, "node_ip_address": "127.0.0.1"}
    cluster = Cluster(
        initialize_head=True,
        head_node_args={**node, "include_dashboard": False},
        enable_token_auth=False,
    )
    try:
        ray.init(address=cluster.address, _node_ip_address="127.0.0.1", include_dashboard=False)
        one = _on_ray(episodes)
        task = _task_overhead(recording, 200)
        local = min(local, _in_process(episodes))  # before and after: the less disturbed
        cluster.add_node(**node)
        cluster.wait_for_nodes()
        two = _on_ray(episodes)
        n = len(episodes)
        figures.update(
            episodes=n,
            episode_duration_s=args.duration,
            in_process_episodes_per_s=n / local,
            one_node_episodes_per_s=n / one,
            two_nodes_episodes_per_s=n / two,
            speedup_two_over_one=one / two,
            ray_time_minus_in_process_per_episode_ms=1e3 * (one - local) / n,
            ray_task_overhead_ms=1e3 * task,
        )
        if args.benches:
            with tempfile.TemporaryDirectory() as out:
                config = BenchmarkConfig(
                    controllers=(args.controller,),
                    scenarios=("robust",),
                    episodes={"robust": args.benches},
                    out=Path(out),
                    video=False,
                    progress=False,
                )
                results = run_benchmark(config, executor=RayExecutor())
            figures.update(
                randomized_benches=args.benches,
                randomized_wall_s=results["meta"]["wall_s"],
                randomized_losses=results["randomized"][0]["losses"],
            )
    finally:
        ray.shutdown()
        cluster.shutdown()
    figures["load_after"] = os.getloadavg()
    for key, value in figures.items():
        print(f"{key:>40}: {value:.4g}" if isinstance(value, float) else f"{key:>40}: {value}")
    if args.json:
        args.json.write_text(json.dumps(figures, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
