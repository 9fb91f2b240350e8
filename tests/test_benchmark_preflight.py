"""``ballbeam bench`` checks OpenGL before simulating anything: one line naming the fix, exit 2."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

from ballbeam_env.rendering import gl_problem


def test_this_machine_can_render() -> None:
    assert gl_problem() is None  # OSMesa (tests/conftest.py chooses it without a display)


def test_without_opengl_the_benchmark_stops_before_simulating(tmp_path: Path) -> None:
    # GLFW without a display: a context is made, but no GL loads into it.
    env = {k: v for k, v in os.environ.items() if k not in ("DISPLAY", "WAYLAND_DISPLAY")}
    env.update(MUJOCO_GL="glfw", PYOPENGL_PLATFORM="")
    out = tmp_path / "results"
    run = subprocess.run(
        [sys.executable, "-c", "import sys; from ballbeam_apps.cli import main; sys.exit(main())",
         "bench", "--controllers", "pd", "--scenarios", "square", "--seeds", "1",
         "--duration", "1", "--out", str(out), "--no-progress"],
        cwd=tmp_path, env=env, capture_output=True, text=True, timeout=300,
    )  # fmt: skip
    assert run.returncode == 2
    lines = [line for line in run.stderr.splitlines() if line.strip()]
    assert len(lines) == 1, run.stderr
    assert lines[0].startswith("ballbeam bench: error: no OpenGL context")
    assert "MUJOCO_GL=osmesa" in lines[0] and lines[0].endswith("or run with --no-video")
    # Nothing was simulated.
    episodes = out / ".cache" / "episodes"
    assert not episodes.is_dir() or not any(episodes.iterdir())
