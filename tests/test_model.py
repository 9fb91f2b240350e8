"""Model hygiene: the MJCF compiles from the installed package, every element is named, and the
compiled numbers are the dataclass numbers (one source of truth)."""

from __future__ import annotations

import math
from pathlib import Path

import mujoco
import numpy as np
import pytest

from ballbeam_env.params import bench_params
from ballbeam_env.physics import BallBeamPhysics, _compiled, asset_path, load_model

P = bench_params("ufpa")


@pytest.fixture(scope="module")
def model() -> mujoco.MjModel:
    return load_model(P)


def test_assets_come_from_the_installed_package(tmp_path: Path, monkeypatch) -> None:
    monkeypatch.chdir(tmp_path)  # nothing may depend on the working directory
    path = Path(asset_path("scene.xml"))
    assert path.is_absolute() and path.is_file()
    assert (path.parent / "ballbeam.xml").is_file()
    assert (path.parent / "README.md").is_file()
    BallBeamPhysics()


def test_unknown_asset_is_a_clear_error() -> None:
    with pytest.raises(FileNotFoundError, match="nope.xml"):
        asset_path("nope.xml")


def test_compiler_uses_radians_and_autolimits() -> None:
    text = Path(asset_path("ballbeam.xml")).read_text()
    assert '<compiler angle="radian" autolimits="true"/>' in text


# Each kind of named element: the model's count of it and its first index that has a name.
_NAMED = {
    "body": ("nbody", 1),  # body 0 is the world
    **{kind: (f"n{kind}", 0) for kind in ("geom", "site", "sensor", "tendon", "light", "mesh")},
    **{"joint": ("njnt", 0), "actuator": ("nu", 0), "equality": ("neq", 0)},
    **{"camera": ("ncam", 0), "material": ("nmat", 0), "key": ("nkey", 0)},
}


@pytest.mark.parametrize("kind", sorted(_NAMED))
def test_every_element_is_named_uniquely(model: mujoco.MjModel, kind: str) -> None:
    count_attr, first = _NAMED[kind]
    obj = getattr(mujoco.mjtObj, f"mjOBJ_{kind.upper()}")
    count = getattr(model, count_attr)
    assert count > first, f"the model has no {kind}"
    names = [mujoco.mj_id2name(model, obj, i) for i in range(first, count)]
    assert all(names), f"unnamed {kind}: indices {[i for i, n in enumerate(names) if not n]}"
    assert len(set(names)) == len(names)


def test_ball_matches_the_dataclass(model: mujoco.MjModel) -> None:
    ball = model.geom("ball")
    assert ball.type[0] == mujoco.mjtGeom.mjGEOM_SPHERE
    assert ball.size[0] == pytest.approx(P.ball.radius)
    assert model.body("ball").mass[0] == pytest.approx(P.ball.mass)
    # A solid sphere: J = 2 m R² / 5 about every axis (Côrte Real (2021) §3.1.2).
    np.testing.assert_allclose(model.body("ball").inertia, [P.ball.inertia] * 3, rtol=1e-9)
    assert ball.condim[0] == 3  # condim 4/6 jams a ball on two rails


def test_rails_give_the_measured_contact_spacing(model: mujoco.MjModel) -> None:
    left, right = model.geom("rail_left"), model.geom("rail_right")
    assert left.size[0] == pytest.approx(P.beam.rail_radius)
    y_left, y_right = left.pos[1], right.pos[1]
    assert y_left == pytest.approx(-P.rail_offset_y, abs=1e-9)
    assert y_right == pytest.approx(P.rail_offset_y, abs=1e-9)
    assert left.pos[2] == pytest.approx(P.rail_axis_z, abs=1e-9)
    # Contact points: on the line from the seated ball's centre to each rail axis, R from the
    # centre. Their spacing is W = 11 mm (Côrte Real (2021) §3.1.4), computed from the compiled
    # geometry.
    centre = np.array([0.0, P.ball_rest_z])
    points = []
    for y in (y_left, y_right):
        axis = np.array([y, left.pos[2]])
        u = (axis - centre) / np.linalg.norm(axis - centre)
        assert np.linalg.norm(axis - centre) == pytest.approx(P.ball.radius + left.size[0])
        points.append(centre + P.ball.radius * u)
    assert points[1][0] - points[0][0] == pytest.approx(P.ball.contact_spacing, abs=1e-9)
    # The rails run between the two sensor faces.
    assert 2 * left.size[1] == pytest.approx(2 * P.sensor_face_x, abs=1e-9)


def test_channel_mass_and_length_from_dimensions_and_density(model: mujoco.MjModel) -> None:
    names = ("channel_web", "channel_flange_left", "channel_flange_right")
    volume = sum(8.0 * np.prod(model.geom(n).size) for n in names)
    assert volume * P.beam.density == pytest.approx(P.beam.mass, rel=1e-9)
    assert 2 * model.geom("channel_web").size[0] == pytest.approx(P.beam.length)
    assert 2 * model.geom("channel_web").size[1] == pytest.approx(P.beam.width)
    flange = model.geom("channel_flange_left")
    assert 2 * flange.size[2] + 2 * model.geom("channel_web").size[2] == pytest.approx(
        P.beam.height
    )
    assert 2 * flange.size[1] == pytest.approx(P.beam.wall)


def test_beam_body_mass_is_the_sum_of_its_parts(model: mujoco.MjModel) -> None:
    expected = (
        P.beam.mass
        + P.beam.centre_bracket_mass
        + 2 * P.beam.sensor_bracket_mass
        + 2 * P.beam.sensor_mass
    )
    assert model.body("beam").mass[0] == pytest.approx(expected, rel=1e-9)
    # Its inertia about the hinge is dominated by the channel (m L²/12 ≈ 3e-3 kg·m²) and the
    # two sensor ends (≈ 2 · 0.033 kg · 0.3² m² ≈ 6e-3 kg·m²).
    assert 7e-3 < model.body("beam").inertia.max() < 1.2e-2


def test_sensor_faces_at_305_mm_facing_inward(model: mujoco.MjModel) -> None:
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    for name, sign in (("sensor_left_face", -1.0), ("sensor_right_face", 1.0)):
        site = model.site(name)
        assert site.pos[0] == pytest.approx(sign * P.sensor_face_x)
        assert site.pos[2] == pytest.approx(P.ball_rest_z, abs=1e-9)
        z_axis = data.site(name).xmat.reshape(3, 3)[:, 2]
        np.testing.assert_allclose(z_axis, [-sign, 0.0, 0.0], atol=1e-12)
        # The sensor body's face (the end stop) is the site's plane.
        box = model.geom(name.removesuffix("_face"))
        assert box.pos[0] - sign * box.size[0] == pytest.approx(sign * P.sensor_face_x)


def test_joints_and_limits(model: mujoco.MjModel) -> None:
    hinge = model.joint("beam_hinge")
    assert hinge.type[0] == mujoco.mjtJoint.mjJNT_HINGE
    np.testing.assert_allclose(hinge.axis, [0.0, 1.0, 0.0])
    assert bool(hinge.limited[0])
    np.testing.assert_allclose(hinge.range, [-P.tilt_limit, P.tilt_limit], rtol=1e-12)
    play = model.joint("gear_play")
    assert play.type[0] == mujoco.mjtJoint.mjJNT_HINGE
    assert play.bodyid[0] == model.body("horn").id
    assert model.body("horn").parentid[0] == model.body("beam").id
    assert bool(play.limited[0])
    # The servo's gear play: ±1.7° at the beam (Côrte Real (2021) §2.3.1.2.3, Eq. 2: atan(9.5/320)).
    assert play.range[1] == pytest.approx(math.radians(1.7), rel=1e-6)
    assert math.degrees(math.atan(9.5 / 320)) == pytest.approx(1.7, abs=0.005)


def test_options_match_the_dataclass(model: mujoco.MjModel) -> None:
    assert model.opt.timestep == pytest.approx(P.timestep)
    np.testing.assert_allclose(model.opt.gravity, [0.0, 0.0, -P.gravity])
    assert P.frame_skip * P.timestep == pytest.approx(0.020)  # the 20 ms PWM frame
    assert model.body("chassis").pos[2] == pytest.approx(P.pivot_height)


def test_level_keyframe_seats_the_ball_in_the_middle(model: mujoco.MjModel) -> None:
    data = mujoco.MjData(model)
    mujoco.mj_resetDataKeyframe(model, data, model.key("level").id)
    ball_qpos = model.jnt_qposadr[model.joint("ball_free").id]
    np.testing.assert_allclose(
        data.qpos[ball_qpos : ball_qpos + 3], [0.0, 0.0, P.pivot_height + P.ball_rest_z]
    )
    assert data.qpos[model.jnt_qposadr[model.joint("beam_hinge").id]] == 0.0


def test_offscreen_settings_for_software_rendering(model: mujoco.MjModel) -> None:
    assert model.vis.quality.shadowsize == 0
    assert model.vis.quality.offsamples == 0
    assert all(not model.light_castshadow[i] for i in range(model.nlight))
    assert np.all(model.mat_reflectance == 0)
    assert model.vis.global_.offwidth >= 640 and model.vis.global_.offheight >= 480


def test_compiling_while_a_callback_is_installed_works() -> None:
    def noop(m: mujoco.MjModel, d: mujoco.MjData) -> None:
        pass

    _compiled.cache_clear()  # force a real compile below, not a copy of the cached model
    mujoco.set_mjcb_control(noop)
    try:
        physics = BallBeamPhysics()  # compiles with the callback suspended
        physics.step(5)
        assert mujoco.get_mjcb_control() is noop
    finally:
        mujoco.set_mjcb_control(None)
