"""What the pictures show: the front camera's framing, the ball's contrast, the bench's parts,
and the strip chart of x(t) and x_ref(t) under the videos.

Framing is measured with the camera's projection (FrameRenderer.project) and in the frame;
which part covers which pixels comes from MuJoCo's segmentation rendering (geom ids per pixel).
"""

from __future__ import annotations

import math

import mujoco
import numpy as np
import pytest

from ballbeam_env.physics import BallBeamPhysics
from ballbeam_env.rendering import FrameRenderer
from ballbeam_env.rendering.strip import BALL_COLOR, REFERENCE_COLOR, StripChart, stack_strip

W, H = 640, 480


@pytest.fixture(scope="module")
def physics() -> BallBeamPhysics:
    return BallBeamPhysics()


@pytest.fixture(scope="module")
def renderer(physics: BallBeamPhysics):
    with FrameRenderer(physics.model, W, H, "front") as r:
        yield r


@pytest.fixture(scope="module")
def segmentation(physics: BallBeamPhysics):
    """A (H, W) array of the geom id seen at each pixel (-1: none) of the front camera."""
    model = physics.model
    renderer = mujoco.Renderer(model, H, W)
    renderer.enable_segmentation_rendering()

    def render() -> np.ndarray:
        renderer.update_scene(physics.data, camera="front")
        seg = renderer.render()
        ids = seg[..., 0].copy()
        ids[seg[..., 1] != int(mujoco.mjtObj.mjOBJ_GEOM)] = -1
        return ids

    yield render
    renderer.close()


def _lab(rgb: np.ndarray) -> np.ndarray:
    """sRGB (0..255) to CIELAB (D65)."""
    c = np.asarray(rgb, dtype=float) / 255.0
    c = np.where(c <= 0.04045, c / 12.92, ((c + 0.055) / 1.055) ** 2.4)
    m = np.array([[0.4124, 0.3576, 0.1805], [0.2126, 0.7152, 0.0722], [0.0193, 0.1192, 0.9505]])
    xyz = c @ m.T / np.array([0.95047, 1.0, 1.08883])
    f = np.where(xyz > (6 / 29) ** 3, np.cbrt(xyz), xyz / (3 * (6 / 29) ** 2) + 4 / 29)
    return np.stack(
        [116 * f[..., 1] - 16, 500 * (f[..., 0] - f[..., 1]), 200 * (f[..., 1] - f[..., 2])], -1
    )


def _delta_e(a: np.ndarray, b: np.ndarray) -> float:
    """CIE76 colour difference of two mean colours: about 2.3 is just noticeable."""
    return float(np.linalg.norm(_lab(a) - _lab(b)))


# --- framing ---------------------------------------------------------------------------------


@pytest.mark.parametrize("tilt_deg", [0.0, 20.0, -20.0])
def test_beam_spans_at_least_80_percent_of_the_width(
    renderer: FrameRenderer, physics: BallBeamPhysics, tilt_deg: float
) -> None:
    """The 600 mm channel's ends, projected, are >= 80 % of the width apart, level and at the
    ±20° stops; the sensors and their brackets stay inside the frame."""
    physics.reset()
    physics.pose_beam(np.radians(tilt_deg))
    data, model = physics.data, physics.model
    beam = model.body("beam").id
    rot, origin = data.xmat[beam].reshape(3, 3), data.xpos[beam]
    web = model.geom("channel_web")
    half = float(web.size[0])
    cols = [renderer.project(data, origin + rot @ [s * half, 0, web.pos[2]])[0] for s in (-1, 1)]
    span = (cols[1] - cols[0]) / W
    assert span >= (0.80 if tilt_deg else 0.85), f"beam spans {span:.1%} of the width"
    for name in ("sensor_left", "sensor_right", "bracket_left_upright", "bracket_right_upright"):
        geom = model.geom(name)
        for s in (-1, 1):
            point = data.geom_xpos[geom.id] + data.geom_xmat[geom.id].reshape(3, 3) @ (
                [s * geom.size[0], 0, 0]
            )
            col, row = renderer.project(data, point)
            assert 0 < col < W and 0 < row < H, f"{name} leaves the frame at {tilt_deg}°"


def test_beam_measured_in_the_frame(
    renderer: FrameRenderer, physics: BallBeamPhysics, segmentation
) -> None:
    """In the rendered level frame, the channel's pixels run across >= 85 % of the columns."""
    physics.reset()
    ids = segmentation()
    channel = [physics.model.geom(n).id for n in ("channel_web", "channel_flange_left")]
    cols = np.nonzero(np.isin(ids, channel).any(axis=0))[0]
    assert (cols.max() - cols.min() + 1) / W >= 0.85


# --- the ball --------------------------------------------------------------------------------


def test_ball_large_and_in_contrast(
    renderer: FrameRenderer, physics: BallBeamPhysics, segmentation
) -> None:
    """The 30 mm ball is >= 24 px across and differs clearly in colour (CIE76 ΔE >= 40) from
    the beam and from the backdrop around it."""
    physics.reset()
    physics.place_ball(0.1)
    frame = renderer.render(physics.data).astype(float)
    ids = segmentation()
    model = physics.model
    ball = ids == model.geom("ball").id
    rows, cols = np.nonzero(ball)
    assert cols.max() - cols.min() + 1 >= 24 and rows.max() - rows.min() + 1 >= 16
    flange = ids == model.geom("channel_flange_left").id
    backdrop = ids == model.geom("backdrop").id
    near = np.zeros_like(ball)
    near[rows.min() - 25 : rows.max() + 25, cols.min() - 40 : cols.max() + 40] = True
    ball_rgb = frame[ball].mean(axis=0)
    for name, mask in (("beam", flange & near), ("backdrop", backdrop & near)):
        assert mask.sum() > 50, name
        delta = _delta_e(ball_rgb, frame[mask].mean(axis=0))
        assert delta >= 40, f"ball vs {name}: ΔE {delta:.0f}"


# --- the parts ---------------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("parts", "least"),
    [
        (("servo_case", "servo_ears"), 800),
        (("servo_label",), 150),
        (("horn_disc", "horn_arm"), 80),
        (("sensor_left_body",), 80),
        (("sensor_left_window_a", "sensor_left_window_b", "sensor_left_connector"), 10),
        (("sensor_right_body",), 80),
        (("sensor_right_window_a", "sensor_right_window_b", "sensor_right_connector"), 10),
        (("centre_bracket",), 40),
    ],
)
def test_bench_parts_visible(
    physics: BallBeamPhysics, segmentation, parts: tuple[str, ...], least: int
) -> None:
    """The servo, its label, its horn (the output turning with the beam), the two Sharp
    sensors and the bracket linking the shaft to the beam each cover pixels of the front view."""
    physics.reset()
    physics.place_ball(-0.02)
    ids = segmentation()
    seen = int(np.isin(ids, [physics.model.geom(p).id for p in parts]).sum())
    assert seen >= least, f"{parts}: {seen} px"


def test_visual_geoms_never_collide_nor_weigh(physics: BallBeamPhysics) -> None:
    """The details added for the pictures are visual only: no contacts, no mass."""
    model = physics.model
    for name in (
        "servo_ears",
        "servo_label",
        "horn_disc",
        "horn_arm",
        "sensor_left_body",
        "sensor_left_window_a",
        "sensor_right_tabs",
        "sensor_left_connector",
    ):
        geom = model.geom(name)
        assert geom.contype[0] == 0 and geom.conaffinity[0] == 0, name
        assert geom.group[0] == 2, name
    # Body masses are the BenchParams ones (tests/test_model.py checks them in detail).
    assert model.body("horn").mass[0] == pytest.approx(0.005)


# --- the strip chart -------------------------------------------------------------------------


def _square(t: float) -> float:
    return 0.1 if (t // 10) % 2 == 0 else -0.1


def test_strip_draws_the_curves_where_they_are() -> None:
    strip = StripChart(640, 120, duration=40.0, x_range=0.25)
    empty = strip.image()
    for k in range(1001):  # 0 .. 20 s
        t = 0.02 * k
        strip.add(t, 0.05 * math.sin(t), _square(t))
    image = strip.image()
    for t, x, color in ((1.5, 0.05 * math.sin(1.5), BALL_COLOR), (5.0, 0.1, REFERENCE_COLOR)):
        col, row = strip.pixel(t, x)
        patch = image[row - 1 : row + 2, col].astype(int)
        assert (np.abs(patch - color).sum(axis=1) < 10).any(), (t, x)
    # Nothing drawn beyond 20 s (the right half of the plot), and the left half changed.
    changed = np.abs(image.astype(int) - empty).sum(axis=2) > 0
    right = strip.pixel(20.5, 0.0)[0]
    assert not changed[20:, right:].any()
    assert changed[20:, :right].sum() > 2 * 300
    # The reference's step at 10 s is a vertical line from +0.1 to -0.1.
    top, bottom = strip.pixel(10.0, 0.1)[1], strip.pixel(10.0, -0.1)[1]
    col = strip.pixel(10.0, 0.0)[0]
    column = image[top : bottom + 1, col - 1 : col + 2].astype(int)
    red = (np.abs(column - REFERENCE_COLOR).sum(axis=2) < 10).any(axis=1)
    ball_row = strip.pixel(10.0, 0.05 * math.sin(10.0))[1] - top  # x's curve crosses there
    red[max(0, ball_row - 2) : ball_row + 3] = True
    assert red.all()


def test_strip_restarts_on_reset_and_pages() -> None:
    strip = StripChart(320, 80, duration=10.0, x_range=0.25)
    empty = strip.image()
    for k in range(100):
        strip.add(0.05 * k, 0.1, 0.1)
    assert not np.array_equal(strip.image(), empty)
    strip.add(0.0, 0.0, 0.0)  # time went back: a new episode, its first point drawn alone
    rows, cols = np.nonzero(np.abs(strip.image().astype(int) - empty).sum(axis=2))
    col, row = strip.pixel(0.0, 0.0)
    assert rows.size and np.abs(rows - row).max() <= 2 and np.abs(cols - col).max() <= 1
    strip.add(12.0, 0.0, 0.0)  # past the axis: a new page from 10 s
    assert strip.t0 == pytest.approx(10.0)
    first_page = StripChart(320, 80, duration=10.0, x_range=0.25)
    assert strip.pixel(12.0, 0.0) == first_page.pixel(2.0, 0.0)


def test_strip_clips_out_of_range_positions() -> None:
    strip = StripChart(320, 80, duration=10.0, x_range=0.25)
    strip.add(0.0, 1.0, -1.0)
    strip.add(1.0, 1.0, -1.0)
    assert strip.pixel(0.5, 1.0)[1] == strip.pixel(0.5, 0.25)[1]


def test_stack_strip_and_bad_input() -> None:
    frame = np.zeros((480, 640, 3), np.uint8)
    strip = StripChart(640, 120, duration=40.0, x_range=0.25)
    stacked = stack_strip(frame, strip.image())
    assert stacked.shape == (600, 640, 3)
    assert np.array_equal(stacked[480:], strip.image())
    with pytest.raises(ValueError, match="width"):
        stack_strip(frame, StripChart(320, 120, duration=40.0, x_range=0.25).image())
    for kwargs, match in (
        ({"duration": 0.0, "x_range": 0.25}, "duration"),
        ({"duration": 40.0, "x_range": float("nan")}, "x_range"),
    ):
        with pytest.raises(ValueError, match=match):
            StripChart(640, 120, **kwargs)
    with pytest.raises(ValueError, match="80 x 40"):
        StripChart(640, 20, duration=40.0, x_range=0.25)
    with pytest.raises(ValueError, match="finite"):
        strip.add(1.0, float("nan"), 0.0)
