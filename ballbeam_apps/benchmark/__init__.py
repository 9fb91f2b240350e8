"""``ballbeam bench``: the headless benchmark of the bench's controllers.

Runs every controller on every scenario for a few seeds, scores the runs, and writes into
``--out`` (default ``results/``):

- ``benchmark.md`` (the tables), ``benchmark.csv`` (the same rows), ``benchmark.json`` (rows,
  per-episode and per-step metrics and the run's configuration), ``episodes.csv`` and
  ``steps.csv``;
- ``plots/<scenario>.png``: the layout of Côrte Real (2021) Figs. 42-43 - reference, the
  theoretical response of ``G_mf`` (Eq. 22) and each controller's ball position, with the tilt
  commands below; a bar chart of what each flaw costs, and the spread over randomised benches;
- ``videos/<controller>_<scenario>.mp4`` and ``videos/<a>_vs_<b>_<scenario>.mp4``, rendered
  offscreen (OSMesa) from the recorded runs, with the reference marker and a time overlay.

Scenarios (:data:`SCENARIOS`): the square and sine tests of Côrte Real (2021) §5.2, random
set-points, a tap on the ball at rest, the bench's flaws switched off one at a time, and
randomised benches. ``docs/benchmark.md`` says what each scenario and metric means.

Every episode's recording is cached in ``DIR/.cache/episodes`` under a hash of everything that
determines it (:mod:`~ballbeam_apps.benchmark.cache`), written atomically, so that an
interrupted run leaves no half-written file and a rerun resumes where it stopped; a damaged
cached file is simulated again; ``--force`` recomputes. Episodes run in ``--jobs`` spawned
processes.

Modules: :mod:`.scenarios`, :mod:`.config`, :mod:`.episodes` (plan, run), :mod:`.cache`,
:mod:`.scoring`, :mod:`.report` (tables), :mod:`.plots`, :mod:`.video`, :mod:`.run`,
:mod:`.cli`.

Usage: ``ballbeam bench [options]`` or ``python -m ballbeam_apps.benchmark [options]``.
"""

from ballbeam_apps.benchmark.cli import build_parser, main
from ballbeam_apps.benchmark.config import (
    DEFAULT_CONTROLLERS,
    DT,
    BenchmarkConfig,
    BenchmarkError,
)
from ballbeam_apps.benchmark.episodes import Episode, plan_episodes, record_episode
from ballbeam_apps.benchmark.run import run_benchmark
from ballbeam_apps.benchmark.scenarios import (
    DEFAULT_SCENARIOS,
    SCENARIO_NAMES,
    SCENARIOS,
    Scenario,
    flaw_variants,
)
from ballbeam_apps.benchmark.scoring import episode_metrics

__all__ = [
    "BenchmarkConfig",
    "BenchmarkError",
    "DEFAULT_CONTROLLERS",
    "DEFAULT_SCENARIOS",
    "DT",
    "Episode",
    "SCENARIOS",
    "SCENARIO_NAMES",
    "Scenario",
    "build_parser",
    "episode_metrics",
    "flaw_variants",
    "main",
    "plan_episodes",
    "record_episode",
    "run_benchmark",
]
