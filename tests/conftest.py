"""Test-session set-up: headless OpenGL for MuJoCo, chosen before anything imports mujoco.

The same rule as ``ballbeam_env.rendering.configure_gl`` (kept separate so that test collection
does not depend on the package importing): OSMesa when neither ``MUJOCO_GL`` nor
``PYOPENGL_PLATFORM`` is set and there is no display.

Also the helpers several test modules share (``from conftest import ...``); they import the
package lazily, after the GL choice above.
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from typing import Any

if not any(os.environ.get(name, "").strip() for name in ("MUJOCO_GL", "PYOPENGL_PLATFORM")):
    if not any(os.environ.get(name, "").strip() for name in ("DISPLAY", "WAYLAND_DISPLAY")):
        os.environ["MUJOCO_GL"] = "osmesa"
        os.environ["PYOPENGL_PLATFORM"] = "osmesa"


def valid_env_kwargs(preset: str = "ufpa") -> Any:
    """A Hypothesis strategy of valid ``gymnasium.make`` keyword arguments for a preset's env:
    its own servo and sensor or the ideal ones, any observation mode and named reference,
    randomised or not, any initial position range within the sensed travel."""
    from hypothesis import strategies as st

    from ballbeam_env.params import bench_params
    from ballbeam_env.references import REFERENCE_NAMES

    bench = bench_params(preset)
    return st.fixed_dictionaries(
        {
            "servo": st.sampled_from([bench.servo_model, "ideal"]),
            "sensor": st.sampled_from([bench.sensor_model, "ideal"]),
            "obs_mode": st.sampled_from(["sensor", "adc", "state"]),
            "reference": st.sampled_from(REFERENCE_NAMES),
            "randomize": st.booleans(),
            "reset_noise_scale": st.floats(0.0, bench.sensed_travel),
        }
    )


def assert_only_balls_changed(
    changed: Any, spots: Sequence[tuple[float, float]], radius: float, fraction: float
) -> None:
    """Two frames that differ only by where the ball is: ``changed`` (an (H, W) bool mask of
    the pixels that differ) is set over more than ``fraction`` of the ball's disc at each spot
    (pixel coordinates of its centre, ``radius`` px, 2 px of margin) and nowhere else."""
    import numpy as np

    height, width = changed.shape
    rows, cols = np.mgrid[0:height, 0:width]
    near = np.zeros((height, width), dtype=bool)
    for col, row in spots:
        disc = (cols + 0.5 - col) ** 2 + (rows + 0.5 - row) ** 2 <= (radius + 2) ** 2
        near |= disc
        # The ball's disc is (nearly) all changed: it is drawn there in one frame, not the other.
        assert changed[disc].mean() > fraction
    assert changed[~near].sum() == 0
