"""The benchmark's videos: the recorded runs rendered again offscreen, one mp4 each.

One video per controller and a side-by-side of the first two, for the scenarios that ask for
them (``Scenario.video``), with the reference marker, a time overlay and (``strip``, on by
default) a strip chart of x(t) and x_ref(t) so far under each panel.
"""

from __future__ import annotations

import contextlib
import dataclasses
import hashlib
import json
from pathlib import Path

import numpy as np

from ballbeam_apps.benchmark.cache import cache_path, load_recording
from ballbeam_apps.benchmark.config import DT, BenchmarkConfig, BenchmarkError
from ballbeam_apps.benchmark.episodes import Row, canonical
from ballbeam_apps.benchmark.scenarios import SCENARIOS
from ballbeam_apps.files import atomic_write

__all__ = ["VideoJob", "plan_videos", "strip_height", "video_done", "video_job"]


def strip_height(height: int) -> int:
    """px: the strip chart under a panel ``height`` px high: a quarter of it, at least 40 (a
    640 × 480 panel becomes 640 × 600)."""
    return max(40, height // 4)


@dataclasses.dataclass(frozen=True)
class VideoJob:
    """The videos of one scenario: one per controller and a side-by-side of the first two."""

    scenario: str
    labels: tuple[str, ...]
    recordings: tuple[str, ...]
    """Cache files of the recordings, one per label."""
    outputs: tuple[str, ...]
    """mp4 paths: one per label, then the side-by-side (if two or more labels)."""
    fps: float
    size: tuple[int, int]
    key: str
    preset: str = "veryfast"
    """x264 preset of the encoders (:class:`~ballbeam_env.rendering.VideoWriter`)."""
    strip: bool = True
    """A strip chart of x(t) and x_ref(t) so far under each panel (``--no-video-strip``)."""
    duration: float = 40.0
    """s: the strip's time axis (the scenario's episode duration)."""


def _draw_reference(frame: np.ndarray, col: float, row: float, size: int = 9) -> None:
    """A red downward triangle with its tip at (col, row): the reference, clearly visible.

    The model's own ``reference_marker`` site (moved by the renderer too) is a few pixels from
    the front camera; this draws the same position large enough to read in a video.
    """
    height, width = frame.shape[:2]
    for dy in range(size + 1):
        r = int(round(row)) - size - 3 + dy
        half = (size - dy) * 0.6
        c0, c1 = int(round(col - half)), int(round(col + half)) + 1
        if 0 <= r < height:
            frame[r, max(0, c0) : max(0, min(width, c1))] = (230, 30, 30)


def video_job(job: VideoJob, marker_dir: str) -> list[str]:
    """Worker entry point: render the recordings again, write the mp4s atomically."""
    import mujoco

    from ballbeam_env.physics import BallBeamPhysics
    from ballbeam_env.rendering import FrameRenderer, VideoWriter, overlay_info, side_by_side
    from ballbeam_env.rendering.strip import StripChart, stack_strip

    recordings = [load_recording(Path(p)) for p in job.recordings]
    if any(r is None for r in recordings):
        raise BenchmarkError(f"a recording for the {job.scenario} videos is missing; rerun")
    stride = max(1, round(1.0 / (DT * job.fps)))
    fps = 1.0 / (DT * stride)
    width, height = job.size
    physics = BallBeamPhysics()
    model = physics.model
    model.vis.global_.offwidth = max(model.vis.global_.offwidth, width)
    model.vis.global_.offheight = max(model.vis.global_.offheight, height)
    datas = [mujoco.MjData(model) for _ in recordings]
    site = model.site("reference_marker")
    beam_body, site_local = int(site.bodyid[0]), np.array(model.site_pos[site.id], dtype=float)
    n = max(r["arrays"]["t"].size for r in recordings)
    writers = [VideoWriter(path, fps, preset=job.preset) for path in job.outputs]
    travel = physics.params.sensed_travel
    # The time axis: the episode's duration, or the recordings' end if that is later (one step).
    span = max(job.duration, *(float(r["arrays"]["t"][-1]) for r in recordings))
    strips = [
        StripChart(width, strip_height(height), duration=span, x_range=travel) for _ in recordings
    ]
    drawn = [-1] * len(recordings)  # the last sample drawn on each strip
    # A recording that ended (ball lost) shows its last frame from then on: rendered once.
    last: dict[int, np.ndarray] = {}
    try:
        with FrameRenderer(model, width, height, "front") as renderer:
            for k in range(0, n, stride):
                frames = []
                for i, (label, rec, data) in enumerate(
                    zip(job.labels, recordings, datas, strict=True)
                ):
                    arrays, meta = rec["arrays"], rec["meta"]
                    j = min(k, arrays["t"].size - 1)
                    x_ref = float(arrays["x_ref"][j])
                    if j < k and i in last:
                        frame = last[i].copy()
                    else:
                        data.qpos[:] = arrays["qpos"][j]
                        mujoco.mj_forward(model, data)
                        frame = renderer.render(data, reference_x=x_ref)
                        # The reference's place on the beam (top of the marker site), pixels.
                        local = np.array([x_ref, site_local[1], site_local[2]])
                        point = data.xpos[beam_body] + data.xmat[beam_body].reshape(3, 3) @ local
                        with contextlib.suppress(ValueError):
                            _draw_reference(frame, *renderer.project(data, point))
                        if j == arrays["t"].size - 1:
                            last[i] = frame.copy()
                    extra = [f"x_ref = {x_ref * 1e3:+.0f} mm   x = {arrays['x'][j] * 1e3:+.0f} mm"]
                    if j < k or (meta.get("termination") and j == arrays["t"].size - 1):
                        extra.append("BALL LOST")
                    t_show = arrays["t"][0] + k * DT
                    overlay_info(
                        frame, t=t_show, controller=label, scenario=job.scenario, extra=extra
                    )
                    if job.strip:  # every control step since the last frame; none past the end
                        for jj in range(drawn[i] + 1, j + 1):
                            strips[i].add(arrays["t"][jj], arrays["x"][jj], arrays["x_ref"][jj])
                        drawn[i] = max(drawn[i], j)
                        frame = stack_strip(frame, strips[i].image())
                    frames.append(frame)
                for writer, frame in zip(writers, frames, strict=False):
                    writer.append(frame)
                if len(writers) > len(frames):
                    writers[-1].append(side_by_side(frames[:2]))
        done = [str(w.close()) for w in writers]
    except BaseException:
        for writer in writers:
            writer.abort()
        raise
    with atomic_write(Path(marker_dir) / f"{job.scenario}.json") as handle:
        json.dump({"key": job.key, "outputs": done}, handle)
    return done


def video_done(job: VideoJob, marker_dir: Path) -> bool:
    """Whether ``job``'s videos exist and were made from the same recordings and settings."""
    marker = marker_dir / f"{job.scenario}.json"
    try:
        data = json.loads(marker.read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return False
    return data.get("key") == job.key and all(Path(p).is_file() for p in job.outputs)


def plan_videos(config: BenchmarkConfig, rows: list[Row], cache_dir: Path) -> list[VideoJob]:
    """The video jobs of ``config``'s scenarios (the first seed of each row)."""
    jobs = []
    videos = Path(config.out) / "videos"
    for name in config.scenarios:
        scenario = SCENARIOS[name]
        if not scenario.video:
            continue
        scenario_rows = [r for r in rows if r.scenario == name]
        labels = tuple(r.label for r in scenario_rows)
        keys = tuple(r.keys[0] for r in scenario_rows)
        outputs = [str(videos / f"{label}_{name}.mp4") for label in labels]
        if len(labels) >= 2:
            outputs.append(str(videos / f"{labels[0]}_vs_{labels[1]}_{name}.mp4"))
        key = hashlib.sha256(
            canonical(
                {
                    "keys": keys,
                    "labels": labels,
                    "fps": config.video_fps,
                    "size": config.video_size,
                    "preset": config.video_preset,
                    "strip": config.video_strip,
                    "outputs": outputs,
                }
            ).encode()
        ).hexdigest()[:24]
        jobs.append(
            VideoJob(
                scenario=name,
                labels=labels,
                recordings=tuple(str(cache_path(cache_dir, k)) for k in keys),
                outputs=tuple(outputs),
                fps=config.video_fps,
                size=config.video_size,
                key=key,
                preset=config.video_preset,
                strip=config.video_strip,
                duration=config.duration_for(name),
            )
        )
    return jobs
