"""Beyond one machine: the benchmark's episodes and training sweeps on a Ray cluster.

- :mod:`.connect`: connecting to a Ray cluster (or starting a local instance), loopback-safe;
- :mod:`.executor`: :class:`~.executor.RayExecutor`, ``ballbeam bench --ray``'s episodes as
  Ray tasks (the driver stores the recordings: the workers need no shared disk);
- :mod:`.sweep_config`, :mod:`.sweep`: ``ballbeam sweep CONFIG``, Ray Tune trials of
  ``ballbeam train`` configurations.

Ray is the optional extra ``ballbeam[cluster]``. Importing this package imports no Ray; only
``--ray`` and ``sweep`` do, so the local benchmark never needs it. ``docs/cluster.md`` says how
to start a cluster and what it costs.
"""

from ballbeam_apps.cluster.sweep import main

__all__ = ["main"]
