"""Offscreen rendering speed: frames/s at 640 × 480 (OSMesa when headless), overlay and mp4 cost.

Run: ``python perf/render.py [--frames N] [--repeats R] [--camera front]
[--scene PATH]``. Prints one table: the ``FrameRenderer`` alone, with the reference marker,
with the text overlay, the overlay and the side-by-side composition alone, the mp4 encode cost
per frame (``VideoWriter``, libx264 ``veryfast``), and the whole pipeline render + overlay +
encode. Each case runs R times over N frames of a moving bench (beam tilting, ball rolling);
the table gives the best run (what the machine can do) and the median (what it did, on cores
shared with other work). ``--scene`` measures another copy of the scene XML (e.g. one with
changed visual settings); give it twice, e.g. ``--scene packaged --scene my_scene.xml``,
to compare two scenes under the same load. A measurement, not a test: it asserts nothing.

llvmpipe (OSMesa's rasteriser) uses one thread per core unless ``LP_NUM_THREADS`` says
otherwise; set it in the environment before running to compare.
"""

from __future__ import annotations

import argparse
import contextlib
import math
import os
import statistics
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path

from ballbeam_env.rendering import configure_gl

configure_gl()  # before mujoco is imported (ballbeam_env.physics imports it)

import mujoco  # noqa: E402
import numpy as np  # noqa: E402

from ballbeam_env.callbacks import callbacks_suspended  # noqa: E402
from ballbeam_env.physics import BallBeamPhysics  # noqa: E402
from ballbeam_env.rendering import (  # noqa: E402
    FrameRenderer,
    VideoWriter,
    overlay_info,
    side_by_side,
)

WIDTH, HEIGHT = 640, 480


class _Bench:
    """A model posed kinematically: beam angle and ball position set in qpos, no dynamics."""

    def __init__(self, scene: str | None) -> None:
        if scene is None:
            self.model = BallBeamPhysics().model
        else:
            with callbacks_suspended():
                self.model = mujoco.MjModel.from_xml_path(scene)
        self.data = mujoco.MjData(self.model)
        m = self.model
        if m.nkey:
            mujoco.mj_resetDataKeyframe(m, self.data, 0)
        self._kinematics()
        self._beam = m.jnt_qposadr[m.joint("beam_hinge").id]
        self._ball = m.jnt_qposadr[m.joint("ball_free").id]
        self._pivot = self.data.xpos[m.body("beam").id].copy()
        # The ball's seat height above the hinge axis, from the keyframe (ball at x = 0).
        self._rest_z = float(self.data.qpos[self._ball + 2] - self._pivot[2])

    def _kinematics(self) -> None:
        # Poses of bodies, geoms and sites, then of cameras and lights (mj_kinematics alone
        # leaves the cameras where they were: at the origin in a fresh MjData).
        mujoco.mj_kinematics(self.model, self.data)
        mujoco.mj_camlight(self.model, self.data)

    def pose(self, k: int) -> None:
        """Frame k of a 10°, 2 s tilt and a ±0.2 m, 3 s roll (at 50 frames/s)."""
        theta = math.radians(10.0) * math.sin(2 * math.pi * k / 100)
        x = 0.2 * math.sin(2 * math.pi * k / 150)
        # + theta lowers the +x end: the beam's x axis is (cos, 0, -sin), its z axis (sin, 0, cos).
        e_x = np.array([math.cos(theta), 0.0, -math.sin(theta)])
        e_z = np.array([math.sin(theta), 0.0, math.cos(theta)])
        self.data.qpos[self._beam] = theta
        self.data.qpos[self._ball : self._ball + 3] = self._pivot + x * e_x + self._rest_z * e_z
        self._kinematics()


class _Case:
    """One row of the table: ``run(frames)`` renders/encodes ``frames`` frames once."""

    def __init__(self, name: str, run: Callable[[int], None]) -> None:
        self.name = name
        self.run = run
        self.seconds_per_frame: list[float] = []


def _loop(step: Callable[[int], object]) -> Callable[[int], None]:
    def run(frames: int) -> None:
        for k in range(frames):
            step(k)

    return run


def _video(make_frame: Callable[[int], np.ndarray], directory: str) -> Callable[[int], None]:
    """Write an mp4 of ``frames`` frames, ffmpeg's finish (close) included."""

    def run(frames: int) -> None:
        with VideoWriter(Path(directory) / "bench.mp4", fps=50) as video:
            for k in range(frames):
                video.append(make_frame(k))

    return run


def _measure(cases: list[_Case], frames: int, repeats: int) -> None:
    """Round-robin: every repeat runs each case once, so all cases share the machine's load."""
    for case in cases:
        case.run(5)  # warm-up (GL state, ffmpeg start-up, font cache)
    for _ in range(repeats):
        for case in cases:
            start = time.perf_counter()
            case.run(frames)
            case.seconds_per_frame.append((time.perf_counter() - start) / frames)


def _gl_renderer_name() -> str:
    try:
        from OpenGL import GL

        name = GL.glGetString(GL.GL_RENDERER)  # a context is current after rendering
        return name.decode() if name else "?"
    except Exception:  # informative only
        return "?"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--frames", type=int, default=200, help="frames per run (default 200)")
    parser.add_argument("--repeats", type=int, default=5, help="runs per case (default 5)")
    parser.add_argument("--camera", default="front", help="camera name (default front)")
    parser.add_argument(
        "--scene",
        action="append",
        help="scene XML to measure instead of the packaged one ('packaged'); repeat it to "
        "compare scenes (one render row each, interleaved; the other rows use the first)",
    )
    args = parser.parse_args()
    if args.frames < 1 or args.repeats < 1:
        parser.error("--frames and --repeats must be positive")

    scenes = args.scene or ["packaged"]
    benches = [_Bench(None if scene == "packaged" else scene) for scene in scenes]
    cases: list[_Case] = []
    with contextlib.ExitStack() as stack:
        tmp = stack.enter_context(tempfile.TemporaryDirectory())
        renderers = [
            stack.enter_context(FrameRenderer(b.model, WIDTH, HEIGHT, args.camera)) for b in benches
        ]

        def plain(bench: _Bench, renderer: FrameRenderer) -> Callable[[int], np.ndarray]:
            def step(k: int) -> np.ndarray:
                bench.pose(k)
                return renderer.render(bench.data)

            return step

        for i, (other_bench, other_renderer) in enumerate(zip(benches, renderers, strict=True)):
            label = (
                "render (FrameRenderer.render)" if len(scenes) == 1 else f"render, scene {i + 1}"
            )
            cases.append(_Case(label, _loop(plain(other_bench, other_renderer))))
        bench, renderer = benches[0], renderers[0]

        def marked(k: int) -> np.ndarray:
            bench.pose(k)
            return renderer.render(bench.data, reference_x=0.15 * math.copysign(1, 50 - k % 100))

        def overlaid(k: int) -> np.ndarray:
            frame = marked(k)
            return overlay_info(frame, t=0.02 * k, controller="pd", scenario="square")

        still = plain(bench, renderer)(0)
        scratch = still.copy()
        prerendered = [plain(bench, renderer)(k) for k in range(args.frames)]
        cases += [
            _Case("render + reference marker", _loop(marked)),
            _Case("render + marker + text overlay", _loop(overlaid)),
            _Case(
                "text overlay alone",
                _loop(lambda k: overlay_info(scratch, t=0.02 * k, controller="pd")),
            ),
            _Case(
                "side_by_side, 2 panels, alone",
                _loop(lambda k: side_by_side([still, still], ["PD", "PPO"])),
            ),
            _Case("mp4 encode alone (veryfast, crf 23)", _video(lambda k: prerendered[k], tmp)),
            _Case("render + overlay + mp4 encode", _video(overlaid, tmp)),
        ]
        _measure(cases, args.frames, args.repeats)
        gl_name = _gl_renderer_name()

    print(
        f"{args.camera!r} camera, {WIDTH} x {HEIGHT}, MUJOCO_GL={os.environ.get('MUJOCO_GL')}, "
        f"GL: {gl_name}, LP_NUM_THREADS={os.environ.get('LP_NUM_THREADS', 'unset')}, "
        f"{os.cpu_count()} cores, {args.repeats} x {args.frames} frames, "
        "scenes: " + ", ".join(f"{i + 1}: {scene}" for i, scene in enumerate(scenes))
    )
    head = f"{'case':<38}{'ms/frame':>10}{'frames/s':>10}{'median f/s':>12}"
    print(head)
    print("-" * len(head))
    for case in cases:
        best, median = min(case.seconds_per_frame), statistics.median(case.seconds_per_frame)
        print(f"{case.name:<38}{best * 1e3:>10.2f}{1 / best:>10.0f}{1 / median:>12.0f}")
    sys.stdout.flush()


if __name__ == "__main__":
    main()
