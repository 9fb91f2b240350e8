"""Worker threads for the vector env: each steps its share of the benches.

The compiled frames and MuJoCo's ``mj_step`` release the GIL, and the servo's control callback
is native code that needs no GIL, so while one thread simulates its benches' frames another can
run the Python around its own (references, info, episode ends). Each bench's data carries its
servo's state (``MjData.userdata``), so no state is shared between threads.
"""

from __future__ import annotations

import os
from collections.abc import Callable, Sequence
from concurrent.futures import ThreadPoolExecutor

from ballbeam_env.checks import positive_int

__all__ = ["Workers", "default_workers"]


def default_workers() -> int:
    """The cores this process may run on."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # pragma: no cover - not on Linux
        return os.cpu_count() or 1


class Workers:
    """Run ``job(i)`` for every bench index, split into ``count`` contiguous shares.

    The calling thread takes the first share; ``count - 1`` pool threads the others.
    ``count=1`` runs everything in the calling thread (one core).
    """

    def __init__(self, n_items: int, count: int | None) -> None:
        count = default_workers() if count is None else positive_int("workers", count, "(threads)")
        self.count = min(int(count), n_items)
        bounds = [round(k * n_items / self.count) for k in range(self.count + 1)]
        self.shares: list[range] = [range(a, b) for a, b in zip(bounds, bounds[1:], strict=False)]
        self._pool = ThreadPoolExecutor(self.count - 1) if self.count > 1 else None

    def run(self, job: Callable[[int], None], items: Sequence[int] | None = None) -> None:
        """``job(i)`` for each index (of ``items`` if given, else all), shares in parallel."""
        if items is None:
            shares: list[Sequence[int]] = self.shares
        else:
            wanted = set(items)
            shares = [[i for i in share if i in wanted] for share in self.shares]

        def run_share(share: Sequence[int]) -> None:
            for i in share:
                job(i)

        self.run_shares(run_share, shares)

    def run_shares(
        self, job: Callable[[Sequence[int]], None], shares: list[Sequence[int]] | None = None
    ) -> None:
        """``job(share)`` for each share (default: :attr:`shares`) in parallel, the calling
        thread taking the first."""
        if shares is None:
            shares = self.shares  # type: ignore[assignment]
        if self._pool is None:
            for share in shares:  # type: ignore[union-attr]
                job(share)
            return
        futures = [self._pool.submit(job, share) for share in shares[1:] if share]  # type: ignore[index]
        try:
            job(shares[0])  # type: ignore[index]
        finally:
            for future in futures:
                future.result()  # re-raises a worker's exception here

    def close(self) -> None:
        if self._pool is not None:
            self._pool.shutdown(wait=True)
            self._pool = None
