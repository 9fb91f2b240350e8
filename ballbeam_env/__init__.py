"""ballbeam: a faithful MuJoCo simulation of the UFPA ball & beam bench and its flaws.

Importing the package registers the Gymnasium environments (``BallBeam-v0``, the UFPA bench of
Côrte Real (2021); ``BallBeamQuanser-v0``, the Quanser BB01 of Nascimento (2021)) and, on a
machine without a display, selects OSMesa for offscreen rendering unless ``MUJOCO_GL`` is
already set (this only works if ``mujoco`` was not imported before). :class:`Randomization`
(the domain randomisation ranges of ``randomize=True``) is exported here.
"""

from __future__ import annotations

import importlib.metadata
import os

if not os.environ.get("MUJOCO_GL") and not (
    os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")
):
    os.environ["MUJOCO_GL"] = "osmesa"
    os.environ.setdefault("PYOPENGL_PLATFORM", "osmesa")

from gymnasium.envs.registration import register  # noqa: E402

from ballbeam_env import kernel_cache  # noqa: E402

kernel_cache.refresh()  # before any kernel loads its cache: a stale one is removed

from ballbeam_env.randomization import Randomization  # noqa: E402

__all__ = ["Randomization", "__version__"]

try:  # the installed distribution's version: pyproject.toml is its one source
    __version__ = importlib.metadata.version("ballbeam")
except importlib.metadata.PackageNotFoundError:  # pragma: no cover - a bare source tree
    __version__ = "unknown"

# 30 s episodes (1500 frames of 20 ms). The threshold: see docs/env.md ("reward threshold").
register(
    id="BallBeam-v0",
    entry_point="ballbeam_env.env:BallBeamEnv",
    vector_entry_point="ballbeam_env.vector:BallBeamVectorEnv",
    max_episode_steps=1500,
    reward_threshold=1280.0,
)

# The Quanser BB01 of Nascimento (2021): the same class, preset "quanser" with its own servo and
# sensor. 30 s episodes (15000 samples of 2 ms). The threshold is the mean return of that
# study's pole placement over 20 episodes, rounded down to 10 (scripts/quanser_report.py;
# docs/quanser.md, "reward threshold").
register(
    id="BallBeamQuanser-v0",
    entry_point="ballbeam_env.env:BallBeamEnv",
    vector_entry_point="ballbeam_env.vector:BallBeamVectorEnv",
    kwargs={"preset": "quanser", "servo": "srv02", "sensor": "track"},
    max_episode_steps=15000,
    reward_threshold=13830.0,
)
