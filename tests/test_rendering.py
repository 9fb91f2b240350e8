"""Offscreen rendering and video (ballbeam_env.rendering), headless through OSMesa.

tests/conftest.py sets MUJOCO_GL=osmesa before mujoco is imported when there is no display.
Frames are checked against where the camera must see things: world points are projected into
the frame with the camera's pose and field of view (FrameRenderer.project), and the ball and the
reference marker are found by differencing two frames in which only they moved.
"""

from __future__ import annotations

import gc
import math
import os
import tempfile

import imageio.v3 as iio
import numpy as np
import pytest
from conftest import assert_only_balls_changed

from ballbeam_env import rendering
from ballbeam_env.physics import BallBeamPhysics
from ballbeam_env.rendering import (
    FrameRenderer,
    RenderingUnavailableError,
    VideoWriter,
    configure_gl,
    draw_text,
    format_overlay,
    overlay_info,
    record_video,
    side_by_side,
)

W, H = 640, 480


@pytest.fixture(scope="module")
def physics() -> BallBeamPhysics:
    return BallBeamPhysics()


@pytest.fixture(scope="module")
def renderer(physics: BallBeamPhysics):
    with FrameRenderer(physics.model, W, H, "front") as r:
        yield r


def _changed(a: np.ndarray, b: np.ndarray, threshold: int = 30) -> np.ndarray:
    """Boolean (H, W): pixels whose summed RGB difference exceeds ``threshold``."""
    return np.abs(a.astype(np.int16) - b.astype(np.int16)).sum(axis=2) > threshold


def _ball_center(physics: BallBeamPhysics) -> np.ndarray:
    return physics.data.site_xpos[physics.model.site("ball_center").id].copy()


def _marker_world(physics: BallBeamPhysics) -> np.ndarray:
    m, d = physics.model, physics.data
    site = m.site(rendering.MARKER_SITE).id
    body = m.site_bodyid[site]
    return d.xpos[body] + d.xmat[body].reshape(3, 3) @ m.site_pos[site]


def _ball_radius_px(renderer: FrameRenderer, physics: BallBeamPhysics) -> float:
    centre = _ball_center(physics)
    col, _ = renderer.project(physics.data, centre)
    edge, _ = renderer.project(physics.data, centre + [physics.params.ball.radius, 0, 0])
    return abs(edge - col)


# --- frames ----------------------------------------------------------------------------------


def test_frame_is_a_real_image(renderer: FrameRenderer, physics: BallBeamPhysics) -> None:
    physics.reset()
    frame = renderer.render(physics.data)
    assert frame.shape == (H, W, 3) and frame.dtype == np.uint8
    assert frame.std() > 20  # not blank or uniform
    assert len(np.unique(frame.reshape(-1, 3), axis=0)) > 100


def test_render_leaves_the_simulation_untouched(
    renderer: FrameRenderer, physics: BallBeamPhysics
) -> None:
    physics.reset()
    physics.place_ball(0.05, v=0.1)
    physics.step(7)
    before = {k: getattr(physics.data, k).copy() for k in ("qpos", "qvel", "qacc", "site_xpos")}
    time_before = physics.data.time
    renderer.render(physics.data, reference_x=0.1)
    for key, value in before.items():
        np.testing.assert_array_equal(getattr(physics.data, key), value, err_msg=key)
    assert physics.data.time == time_before


def test_ball_seen_where_it_is(renderer: FrameRenderer, physics: BallBeamPhysics) -> None:
    """Moving the ball from -0.15 m to +0.15 m changes the frame at both places and nowhere else."""
    physics.reset()
    spots = []
    frames = []
    for x in (-0.15, 0.15):
        physics.place_ball(x)
        frames.append(renderer.render(physics.data))
        spots.append(renderer.project(physics.data, _ball_center(physics)))
    radius = _ball_radius_px(renderer, physics)
    assert 5 < radius < 40  # a 30 mm ball at about a metre: 9 px at 640 x 480
    assert_only_balls_changed(_changed(*frames), spots, radius, fraction=0.6)
    # The left spot shows the ball's amber paint in the first frame: red high, blue low.
    col, row = spots[0]
    ball = frames[0][int(row) - 2 : int(row) + 3, int(col) - 2 : int(col) + 3].reshape(-1, 3)
    ball = ball.astype(int)
    assert np.all(ball[:, 0] > 180) and np.all(ball[:, 0] - ball[:, 2] > 120)


def test_beam_in_the_middle_rows(renderer: FrameRenderer, physics: BallBeamPhysics) -> None:
    """The whole beam is in frame, near the middle rows, in its aluminium grey, against the
    background above it."""
    physics.reset()
    physics.place_ball(-0.25)  # out of the sampled span
    frame = renderer.render(physics.data)
    m = physics.model
    pivot = physics.data.xpos[m.body("beam").id]
    flange = m.geom("channel_flange_left")  # the flange facing the camera (-y)
    half_length = float(flange.size[0])
    face = pivot + [0.0, flange.pos[1] - flange.size[1], flange.pos[2]]
    ends = [renderer.project(physics.data, face + [s * half_length, 0, 0]) for s in (-1, 1)]
    for col, row in ends:
        assert 0 < col < W and H / 3 < row < 2 * H / 3  # whole beam in frame, mid-height
    row = round(ends[0][1])
    c0 = round(renderer.project(physics.data, face + [-0.10, 0, 0])[0])
    c1 = round(renderer.project(physics.data, face + [0.25, 0, 0])[0])
    beam = frame[row - 1 : row + 2, c0:c1].reshape(-1, 3).astype(int)
    # Aluminium (rgba 0.78 0.80 0.82, lit): a bright neutral grey, blue a touch above red.
    assert np.all(np.ptp(beam, axis=1) <= 25)
    assert beam.mean() > 150
    assert np.all(beam[:, 2] >= beam[:, 0])
    # And it stands out from what is behind it, 40 rows higher.
    above = frame[row - 41 : row - 38, c0:c1].reshape(-1, 3).astype(int)
    assert np.abs(beam - above).mean() > 8


def test_reference_marker_shown_where_asked_and_moves(
    renderer: FrameRenderer, physics: BallBeamPhysics
) -> None:
    physics.reset()
    physics.place_ball(-0.25)  # keep the ball away from the marker
    site = physics.model.site(rendering.MARKER_SITE).id
    hidden = renderer.render(physics.data)
    centroids = []
    for x_ref in (-0.1, 0.12):
        frame = renderer.render(physics.data, reference_x=x_ref)
        assert physics.model.site_pos[site, 0] == pytest.approx(x_ref)
        rows, cols = np.nonzero(_changed(frame, hidden))
        assert rows.size >= 2, "marker not visible"
        expected = renderer.project(physics.data, _marker_world(physics))
        centroid = (cols.mean() + 0.5, rows.mean() + 0.5)
        assert math.dist(centroid, expected) < 3.0
        # Only the marker changed: every changed pixel is near it.
        assert np.hypot(cols + 0.5 - expected[0], rows + 0.5 - expected[1]).max() < 25
        centroids.append(centroid[0])
    assert centroids[1] - centroids[0] > 100  # 0.22 m along the beam is ~135 px


def test_reference_marker_follows_a_tilted_beam(physics: BallBeamPhysics) -> None:
    """The marker rides on the beam: with the beam at 10°, it is drawn on the tilted beam."""
    physics.reset()
    physics.set_beam_angle(math.radians(10))
    physics.place_ball(-0.25)
    with FrameRenderer(physics.model, 320, 240) as small:
        hidden = small.render(physics.data)
        frame = small.render(physics.data, reference_x=0.2)
        expected = small.project(physics.data, _marker_world(physics))
    rows, cols = np.nonzero(_changed(frame, hidden, threshold=20))
    assert rows.size >= 1
    assert math.dist((cols.mean() + 0.5, rows.mean() + 0.5), expected) < 3.0
    physics.reset()


def test_hidden_marker_is_not_drawn(renderer: FrameRenderer, physics: BallBeamPhysics) -> None:
    """reference_x=None draws nothing: the frame is the same wherever the site was left."""
    physics.reset()
    site = physics.model.site(rendering.MARKER_SITE).id
    frames = []
    for x in (-0.1, 0.0, 0.15):
        physics.model.site_pos[site, 0] = x
        frames.append(renderer.render(physics.data))
    np.testing.assert_array_equal(frames[0], frames[1])
    np.testing.assert_array_equal(frames[0], frames[2])


def test_project_rejects_points_behind_the_camera(
    renderer: FrameRenderer, physics: BallBeamPhysics
) -> None:
    camera = physics.data.cam_xpos[physics.model.camera("front").id]
    with pytest.raises(ValueError, match="behind"):
        renderer.project(physics.data, camera - [0, 1.0, 0])


# --- bad input -------------------------------------------------------------------------------


def test_unknown_camera_lists_the_cameras(physics: BallBeamPhysics) -> None:
    with pytest.raises(ValueError, match="camera_name") as info:
        FrameRenderer(physics.model, camera="top")
    assert "'front'" in str(info.value) and "'perspective'" in str(info.value)


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"width": 0}, "width=0"),
        ({"height": -5}, "height=-5"),
        ({"width": 64.5}, "width"),
        ({"width": True}, "width"),
        ({"width": 1280}, "offwidth=640"),
        ({"height": 481}, "offheight=480"),
    ],
)
def test_bad_sizes(physics: BallBeamPhysics, kwargs: dict, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        FrameRenderer(physics.model, **kwargs)


def test_size_limit_message_says_how_to_raise_it(physics: BallBeamPhysics) -> None:
    with pytest.raises(ValueError) as info:
        FrameRenderer(physics.model, width=1280)
    assert '<global offwidth="1280"/>' in str(info.value)
    assert "model.vis.global_.offwidth" in str(info.value)


@pytest.mark.parametrize("x_ref", [math.nan, math.inf, 150.0, -1.0, "a"])
def test_bad_reference(renderer: FrameRenderer, physics: BallBeamPhysics, x_ref) -> None:
    with pytest.raises(ValueError, match="reference_x"):
        renderer.render(physics.data, reference_x=x_ref)


def test_data_never_forwarded(renderer: FrameRenderer, physics: BallBeamPhysics) -> None:
    import mujoco

    with pytest.raises(ValueError, match="mj_forward"):
        renderer.render(mujoco.MjData(physics.model))


def test_renderer_does_not_pickle(renderer: FrameRenderer) -> None:
    import pickle

    with pytest.raises(TypeError, match="cannot be pickled"):
        pickle.dumps(renderer)


def test_closed_renderer(physics: BallBeamPhysics) -> None:
    r = FrameRenderer(physics.model, 64, 48)
    r.close()
    r.close()  # idempotent
    assert r.closed
    with pytest.raises(RuntimeError, match="close"):
        r.render(physics.data)


def test_missing_gl_is_explained(physics: BallBeamPhysics, monkeypatch) -> None:
    import mujoco

    def no_gl(*args, **kwargs):
        raise ImportError("Unable to load OpenGL library")

    monkeypatch.setattr(mujoco, "Renderer", no_gl)
    with pytest.raises(RenderingUnavailableError) as info:
        FrameRenderer(physics.model)
    message = str(info.value)
    for needle in ("MUJOCO_GL", "apt-get install -y libosmesa6", "pip install PyOpenGL"):
        assert needle in message


# --- configure_gl ----------------------------------------------------------------------------


_GL_VARS = ("MUJOCO_GL", "PYOPENGL_PLATFORM", "DISPLAY", "WAYLAND_DISPLAY")


@pytest.fixture
def clean_env(monkeypatch):
    for name in _GL_VARS:
        monkeypatch.delenv(name, raising=False)
    return monkeypatch


def test_configure_gl_picks_osmesa_headless(clean_env) -> None:
    assert configure_gl() == "osmesa"
    assert os.environ["PYOPENGL_PLATFORM"] == "osmesa"
    assert configure_gl() == "osmesa"  # idempotent


@pytest.mark.parametrize(
    "preset",
    [
        {"MUJOCO_GL": "egl"},
        {"PYOPENGL_PLATFORM": "egl"},
        {"DISPLAY": ":0"},
        {"WAYLAND_DISPLAY": "w"},
    ],
)
def test_configure_gl_respects_existing_choices(clean_env, preset: dict) -> None:
    for name, value in preset.items():
        clean_env.setenv(name, value)
    configure_gl()
    for name in _GL_VARS:
        assert os.environ.get(name) == preset.get(name)


def test_configure_gl_warns_when_too_late(clean_env) -> None:
    clean_env.setattr(rendering.gl, "_bound_backend", lambda: "glfw")
    with pytest.warns(RuntimeWarning, match="before importing mujoco"):
        configure_gl()


# --- overlays --------------------------------------------------------------------------------


def test_text_overlay_touches_only_its_corner() -> None:
    frame = np.full((120, 200, 3), 128, dtype=np.uint8)
    out = overlay_info(frame, t=12.345, controller="pd", scenario="square")
    assert out is frame
    changed = np.nonzero((frame != 128).any(axis=2))
    assert changed[0].size > 50
    assert changed[0].max() < 60 and changed[1].max() < 120  # top-left box only
    assert (frame == 255).all(axis=2).any()  # white text
    frame = np.full((120, 200, 3), 128, dtype=np.uint8)
    draw_text(frame, "PPO", corner="bottom-right")
    rows, cols = np.nonzero((frame != 128).any(axis=2))
    assert rows.min() > 60 and cols.min() > 100


def test_overlay_text() -> None:
    assert format_overlay(t=12.345, controller="pd", scenario="square") == (
        "pd | square\nt = 12.35 s"
    )
    assert format_overlay(t=0) == "t = 0.00 s"
    with pytest.raises(ValueError, match="t="):
        format_overlay(t=math.nan)


def test_text_overlay_bad_input() -> None:
    frame = np.zeros((20, 20, 3), dtype=np.uint8)
    with pytest.raises(ValueError, match="corner"):
        draw_text(frame, "x", corner="middle")
    with pytest.raises(ValueError, match="frame"):
        draw_text(frame.astype(float), "x")
    draw_text(frame, "a long text that does not fit in twenty pixels")  # clipped, no error


def test_side_by_side_shape_separator_and_labels() -> None:
    left = np.full((H, W, 3), 10, dtype=np.uint8)
    right = np.full((H, W, 3), 200, dtype=np.uint8)
    out = side_by_side([left, right], ["PD", "PPO"], separator=4)
    assert out.shape == (H, 2 * W + 4, 3) and out.dtype == np.uint8
    assert (out[:, W : W + 4] == 255).all()  # the separator
    assert (out[H // 2 :, :W] == 10).all() and (out[H // 2 :, W + 4 :] == 200).all()
    assert (out[:40, :80] != 10).any() and (out[:40, W + 4 : W + 84] != 200).any()  # labels
    assert (left == 10).all()  # inputs untouched
    assert side_by_side([left, right[:, :320]], separator=0).shape == (H, W + 320, 3)


def test_side_by_side_bad_input() -> None:
    a = np.zeros((48, 64, 3), dtype=np.uint8)
    with pytest.raises(ValueError, match="equal heights"):
        side_by_side([a, a[:40]])
    with pytest.raises(ValueError, match="labels"):
        side_by_side([a, a], ["only one"])
    with pytest.raises(ValueError, match="at least one"):
        side_by_side([])


# --- video -----------------------------------------------------------------------------------


def _frames(n: int, h: int = 48, w: int = 64) -> list[np.ndarray]:
    ramp = np.linspace(0, 255, w, dtype=np.uint8)
    return [np.stack(np.broadcast_arrays(ramp, np.uint8(5 * k), ramp[::-1]), -1)
            * np.ones((h, 1, 1), np.uint8) for k in range(n)]  # fmt: skip


def test_video_complete_and_readable(tmp_path) -> None:
    path = tmp_path / "run.mp4"
    with VideoWriter(path, fps=50) as video:
        for frame in _frames(12):
            video.append(frame)
        assert not path.exists()  # nothing at the final name until it is complete
    assert video.frames_written == 12
    assert sorted(p.name for p in tmp_path.iterdir()) == ["run.mp4"]
    frames = list(iio.imiter(path))
    assert len(frames) == 12 and frames[0].shape == (48, 64, 3)
    props = iio.immeta(path)
    assert props["fps"] == pytest.approx(50)


def test_video_of_rendered_frames(renderer: FrameRenderer, physics: BallBeamPhysics, tmp_path):
    physics.reset()

    def frames():
        for k in range(5):
            physics.place_ball(-0.1 + 0.05 * k)
            frame = renderer.render(physics.data, reference_x=0.1)
            yield overlay_info(frame, t=0.02 * k, controller="pd", scenario="square")

    path = record_video(tmp_path / "pd_square.mp4", frames(), fps=50)
    back = list(iio.imiter(path))
    assert len(back) == 5 and back[0].shape == (H, W, 3)


def test_odd_frames_are_padded_to_even(tmp_path) -> None:
    path = record_video(tmp_path / "odd.mp4", [f[:47, :63] for f in _frames(3)], fps=10)
    assert next(iter(iio.imiter(path))).shape == (48, 64, 3)


def test_exception_leaves_nothing(tmp_path) -> None:
    path = tmp_path / "broken.mp4"
    with pytest.raises(KeyError):
        with VideoWriter(path, fps=25) as video:
            for frame in _frames(5):
                video.append(frame)
            raise KeyError("interrupted")
    assert list(tmp_path.iterdir()) == []
    assert video.closed


def test_failed_rerun_keeps_the_previous_video(tmp_path) -> None:
    path = record_video(tmp_path / "keep.mp4", _frames(4), fps=10)
    before = path.read_bytes()
    with pytest.raises(RuntimeError, match="boom"):
        with VideoWriter(path, fps=10) as video:
            video.append(_frames(1)[0])
            raise RuntimeError("boom")
    assert path.read_bytes() == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["keep.mp4"]


def test_abandoned_writer_cleans_up(tmp_path) -> None:
    video = VideoWriter(tmp_path / "lost.mp4", fps=10)
    video.append(_frames(1)[0])
    ffmpeg = video._enc.proc
    del video
    gc.collect()
    assert ffmpeg.poll() is not None  # killed
    assert list(tmp_path.iterdir()) == []


def test_no_frames_saves_nothing(tmp_path) -> None:
    with pytest.raises(RuntimeError, match="no frames"):
        with VideoWriter(tmp_path / "empty.mp4", fps=10):
            pass
    assert list(tmp_path.iterdir()) == []


def test_frame_size_must_not_change(tmp_path) -> None:
    with VideoWriter(tmp_path / "sizes.mp4", fps=10) as video:
        video.append(_frames(1)[0])
        with pytest.raises(ValueError, match="first frame"):
            video.append(_frames(1, h=50)[0])
        with pytest.raises(ValueError, match="uint8"):
            video.append(_frames(1)[0].astype(np.float32))
    assert video.frames_written == 1


@pytest.mark.parametrize("fps", [0, -25, math.nan, math.inf, "fast"])
def test_bad_fps(tmp_path, fps) -> None:
    with pytest.raises(ValueError, match="fps"):
        VideoWriter(tmp_path / "x.mp4", fps=fps)
    assert list(tmp_path.iterdir()) == []


def test_bad_paths(tmp_path) -> None:
    with pytest.raises(ValueError, match="mp4"):
        VideoWriter(tmp_path / "x.avi", fps=10)
    missing = tmp_path / "no" / "such" / "dir" / "x.mp4"
    with pytest.raises(OSError, match="does not exist") as info:
        VideoWriter(missing, fps=10)
    assert str(missing) in str(info.value)
    blocker = tmp_path / "file"
    blocker.write_text("not a directory")
    with pytest.raises(OSError, match="file"):
        VideoWriter(blocker / "x.mp4", fps=10)
    (tmp_path / "dir.mp4").mkdir()
    with pytest.raises(OSError, match="directory"):
        VideoWriter(tmp_path / "dir.mp4", fps=10)


@pytest.mark.parametrize(
    ("kwargs", "match"), [({"crf": 60}, "crf"), ({"preset": "turbo"}, "preset")]
)
def test_bad_encoder_options(tmp_path, kwargs: dict, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        VideoWriter(tmp_path / "x.mp4", fps=10, **kwargs)


def test_unwritable_directory_simulated(tmp_path, monkeypatch) -> None:
    """The same check for root, who can write anywhere: the probe file cannot be created."""

    def refuse(*args, **kwargs):
        raise PermissionError(13, "Permission denied")

    monkeypatch.setattr(tempfile, "mkstemp", refuse)
    with pytest.raises(PermissionError, match="not writable") as info:
        VideoWriter(tmp_path / "x.mp4", fps=10)
    assert str(tmp_path) in str(info.value)
