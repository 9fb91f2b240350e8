"""``ballbeam bench --ray``: the benchmark's episodes as Ray tasks.

Each episode is one task (one CPU) that runs :func:`~ballbeam_apps.benchmark.record_episode`
on a worker and returns the recording; the driver checks it and writes it into the cache
(:class:`~ballbeam_apps.benchmark.run.EpisodeExecutor`), so the workers need no shared disk
and the recordings are those of the local pool. A worker killed mid-episode (its process, or
its node) makes Ray run the task again elsewhere (:data:`RETRIES`); the driver takes one result
per episode, so none is lost or stored twice. A worker whose sources differ from the driver's
(another ``ballbeam`` installed on a node) refuses to record: its episodes would be keyed with
code they were not made by.
"""

from __future__ import annotations

import collections
import functools
import os
from collections.abc import Callable, Sequence
from typing import Any

from ballbeam_apps.benchmark.config import BenchmarkError
from ballbeam_apps.benchmark.episodes import Episode
from ballbeam_apps.cluster.connect import RayMissing, connect, import_ray

__all__ = ["IN_FLIGHT_PER_CPU", "RETRIES", "RayExecutor", "record_on_worker"]

RETRIES = 3
"""Times Ray runs an episode's task again after its worker process or node died."""
IN_FLIGHT_PER_CPU = 2
"""Tasks submitted ahead per cluster CPU: the workers never wait for the driver, and the
recordings waiting in the object store stay few (a 40 s episode's is about 0.19 MB)."""


class CodeMismatch(RuntimeError):
    """A worker's ballbeam sources are not the driver's."""


@functools.lru_cache(maxsize=1)
def _worker_code_version() -> str:
    from ballbeam_apps.benchmark.cache import code_version

    return code_version()


def record_on_worker(episode: Episode) -> tuple[dict[str, Any], dict[str, Any]]:
    """A task's body: the recording of ``episode`` and where it was made (node id, pid)."""
    from ballbeam_apps.benchmark.episodes import record_episode

    ours = _worker_code_version()
    if ours != episode.code_version:
        raise CodeMismatch(
            f"this worker's ballbeam sources (code version {ours}) are not the driver's "
            f"({episode.code_version}): install the same ballbeam on every node"
        )
    recording = record_episode(episode)
    import ray

    where = {"node": ray.get_runtime_context().get_node_id(), "pid": os.getpid()}
    return recording, where


class RayExecutor:
    """Runs the benchmark's episodes on Ray (``address``: ``host:port``, ``auto``, or None
    for a local instance on the loopback with ``num_cpus`` CPUs, default all)."""

    def __init__(
        self,
        address: str | None = None,
        *,
        num_cpus: int | None = None,
        retries: int = RETRIES,
    ) -> None:
        self.address, self.num_cpus, self.retries = address, num_cpus, retries
        self._where = f"Ray at {address}" if address else "a local Ray instance"
        self.description = self._where
        self.placements: dict[str, dict[str, Any]] = {}
        """Episode key -> the node id and worker pid whose result was taken."""
        self._owns_connection = False
        try:
            self._ray = import_ray(address)
        except RayMissing as exc:
            raise BenchmarkError(f"--ray: {exc}") from exc

    def _connect(self) -> None:
        try:
            self._owns_connection |= connect(self.address, self.num_cpus)
        except (ConnectionError, RuntimeError, ValueError) as exc:
            raise BenchmarkError(f"--ray: cannot connect to {self._where}: {exc}") from exc
        cpus = int(self._ray.cluster_resources().get("CPU", 0))
        self.description = f"{self._where} ({cpus} CPU{'' if cpus == 1 else 's'})"

    def run(
        self, episodes: Sequence[Episode], done: Callable[[Episode, dict[str, Any]], None]
    ) -> None:
        """Simulate ``episodes`` as tasks; ``done(episode, recording)`` once each, here."""
        if not episodes:
            return
        ray = self._ray
        self._connect()
        task = ray.remote(record_on_worker).options(
            num_cpus=1, max_retries=self.retries, retry_exceptions=False
        )
        window = max(1, IN_FLIGHT_PER_CPU * int(ray.cluster_resources().get("CPU", 1)))
        queue = collections.deque(episodes)
        pending: dict[Any, Episode] = {}
        try:
            while queue or pending:
                while queue and len(pending) < window:
                    episode = queue.popleft()
                    pending[task.remote(episode)] = episode
                ready, _ = ray.wait(list(pending), num_returns=1)
                for ref in ready:
                    episode = pending.pop(ref)
                    try:
                        recording, where = ray.get(ref)
                    except ray.exceptions.RayError as exc:
                        cause = getattr(exc, "cause", None) or exc
                        raise BenchmarkError(
                            f"episode {episode.label} {episode.scenario} seed {episode.seed} "
                            f"failed on {self.description}: {type(cause).__name__}: {cause}"
                        ) from exc
                    self.placements[episode.key] = where
                    done(episode, recording)
        except BaseException:
            for ref in pending:  # interrupted or failed: stop the tasks still out
                ray.cancel(ref, force=True)
            raise

    def close(self) -> None:
        """Disconnect, if this executor connected (a local instance stops)."""
        if self._owns_connection:
            self._ray.shutdown()
            self._owns_connection = False
