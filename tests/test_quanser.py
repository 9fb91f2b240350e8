"""Nascimento (2021)'s bench in MuJoCo: the Quanser BB01 preset and ``BallBeamQuanser-v0``.

Physics (the ball's acceleration on the two-rod track, the linkage, x from the middle, signs),
the compiled model against the preset, the Gymnasium checker, determinism, rendering, bad input
(the checks tests/test_env.py and tests/test_hardening.py run for ``BallBeam-v0``, here over
both ids), and Nascimento (2021)'s controllers on the bench against its specifications
(§5.2–5.3).
"""

from __future__ import annotations

import math
import warnings

import gymnasium as gym
import mujoco
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import ballbeam_env  # noqa: F401 - registers the ids
from ballbeam_apps.reports.quanser import bench_step
from ballbeam_env.env import BallBeamEnv
from ballbeam_env.linkage import FourBarLinkage
from ballbeam_env.params import bench_params
from ballbeam_env.physics import BallBeamPhysics
from ballbeam_env.references import REFERENCE_NAMES
from ballbeam_env.rendering import FrameRenderer
from ballbeam_env.rollout import run_episode
from ballbeam_env.srv02 import SRV02Model
from controllers import make_controller
from controllers.state_feedback import (
    NASCIMENTO_LQR,
    NASCIMENTO_PLACE,
    NASCIMENTO_PRINTED_OBSERVER_GAIN,
    NASCIMENTO_SPEC,
    QUANSER_BB01,
    QuanserStateFeedback,
    bench_linear_model,
    linear_model,
    linear_step,
    to_paper_state,
)

QUANSER = "BallBeamQuanser-v0"
IDS = ("BallBeam-v0", QUANSER)
BENCH = bench_params("quanser")


@pytest.fixture(scope="module")
def physics() -> BallBeamPhysics:
    return BallBeamPhysics(preset="quanser")


def _half_unit(printed: str) -> float:
    """Half a unit of the last printed digit of a number as the paper prints it."""
    digits = printed.split(".")[1] if "." in printed else ""
    return 0.5 * 10.0 ** (-len(digits))


# --- the preset and the compiled model -------------------------------------------------------


def test_preset_takes_nascimentos_numbers_and_the_model_carries_them(
    physics: BallBeamPhysics,
) -> None:
    # Nascimento (2021)'s script numbers (controllers.state_feedback.QUANSER_BB01) are the preset's.
    assert BENCH.ball.radius == QUANSER_BB01.radius
    assert BENCH.ball.mass == QUANSER_BB01.mass
    assert BENCH.gravity == QUANSER_BB01.gravity
    assert BENCH.beam.length == QUANSER_BB01.beam_length
    assert BENCH.linkage.lever_arm == QUANSER_BB01.lever_arm
    m = physics.model
    assert m.geom("ball").size[0] == pytest.approx(BENCH.ball.radius, abs=1e-12)
    assert m.body("ball").mass[0] == pytest.approx(BENCH.ball.mass, abs=1e-12)
    assert m.opt.timestep == pytest.approx(BENCH.timestep)
    np.testing.assert_allclose(m.opt.gravity, [0.0, 0.0, -BENCH.gravity])
    # The rails: the preset's radius, spacing and height.
    beam = BENCH.beam
    for name, side in (("rail_rod", -1.0), ("rail_strip", 1.0)):
        g = m.geom(name)
        assert g.size[0] == pytest.approx(beam.rail_radius, abs=1e-12)
        np.testing.assert_allclose(
            g.pos, [0.0, side * beam.rail_spacing / 2, beam.rail_axis_height]
        )
    # The chain: pivot at x = −L/2, link joint at +L/2, servo shaft d in from it and ℓ below.
    L, d, ell = beam.length, BENCH.linkage.lever_arm, BENCH.linkage.link_length  # noqa: N806
    y = BENCH.linkage.servo_offset_y
    np.testing.assert_allclose(m.jnt_pos[m.joint("beam_hinge").id], [-L / 2, 0.0, 0.0])
    np.testing.assert_allclose(m.body("servo_gear").pos, [L / 2 - d, y, -ell])
    np.testing.assert_allclose(m.body("link").pos, [d, 0.0, 0.0])
    link = m.equality("linkage")
    np.testing.assert_allclose(link.data[:6], [0.0, 0.0, ell, L / 2, y, 0.0], atol=1e-12)
    np.testing.assert_allclose(m.jnt_range[m.joint("beam_hinge").id], BENCH.tilt_range)
    for name, side in (("end_left_face", -1.0), ("end_right_face", 1.0)):
        assert m.site(name).pos[0] == pytest.approx(side * BENCH.end_face_x)


def test_every_model_element_is_named_and_names_are_unique(physics: BallBeamPhysics) -> None:
    m = physics.model
    kinds = {
        mujoco.mjtObj.mjOBJ_BODY: (m.nbody, 1),  # the world body is unnamed by MuJoCo's rule
        mujoco.mjtObj.mjOBJ_JOINT: (m.njnt, 0),
        mujoco.mjtObj.mjOBJ_GEOM: (m.ngeom, 0),
        mujoco.mjtObj.mjOBJ_SITE: (m.nsite, 0),
        mujoco.mjtObj.mjOBJ_EQUALITY: (m.neq, 0),
        mujoco.mjtObj.mjOBJ_ACTUATOR: (m.nu, 0),
        mujoco.mjtObj.mjOBJ_TENDON: (m.ntendon, 0),
        mujoco.mjtObj.mjOBJ_SENSOR: (m.nsensor, 0),
        mujoco.mjtObj.mjOBJ_CAMERA: (m.ncam, 0),
        mujoco.mjtObj.mjOBJ_LIGHT: (m.nlight, 0),
    }
    for kind, (count, first) in kinds.items():
        names = [mujoco.mj_id2name(m, kind, i) for i in range(first, count)]
        assert all(names), (kind, names)
        assert len(set(names)) == len(names), (kind, names)
    assert m.nbody >= 6 and m.ngeom >= 15  # the whole bench, not an empty model


# --- the ball on the two-rod track -----------------------------------------------------------


def test_rolling_radius_is_stated_by_the_rods_geometry(physics: BallBeamPhysics) -> None:
    """r = √(R² − (c/2)²), c the spacing of the contact points: each contact lies on the line
    from the ball's centre to a rod's axis, R from the centre, so c = s R/(R + ρ) for rods of
    radius ρ whose axes are s apart. The BB01 (s = 15.875 mm, ρ = 3.175 mm, R = 12.7 mm):
    c = R, r = R √3/2 = 11.0 mm."""
    m = physics.model
    R = float(m.geom("ball").size[0])  # noqa: N806
    rho = float(m.geom("rail_rod").size[0])
    s = float(m.geom("rail_strip").pos[1] - m.geom("rail_rod").pos[1])
    c = s * R / (R + rho)
    r = math.sqrt(R * R - c * c / 4.0)
    assert BENCH.ball.contact_spacing == pytest.approx(c, rel=1e-12)
    assert BENCH.ball.rolling_radius == pytest.approx(r, rel=1e-12)
    assert r == pytest.approx(R * math.sqrt(3.0) / 2.0, rel=1e-9)
    # And the ball sits on the rods: its seat is where both contacts touch.
    physics.reset()
    physics.place_ball(0.0)
    physics.step(50)
    assert physics.ball_seated(tolerance=1e-4)


@pytest.mark.parametrize("alpha", [-0.045, -0.02, -0.006, 0.008, 0.025, 0.048])
def test_held_beam_ball_accelerates_at_g_sin_alpha_over_the_rolling_ratio(alpha: float) -> None:
    """ẍ = g sin α / (1 + 2R²/(5r²)) within 1 % for r the rolling radius on the rods; the paper's
    flat-track model (r = R: 5g/7) overstates it by 9 %."""
    p = BallBeamPhysics(preset="quanser")
    p.set_beam_angle(alpha)
    p.place_ball(-0.08 if alpha > 0 else 0.08)
    p.step(10)  # let the contacts take the load
    times, xs, angles = [], [], []
    for _ in range(20):
        p.step(10)
        times.append(p.time)
        xs.append(p.ball_position())
        angles.append(p.beam_angle())
    assert p.ball_seated(tolerance=2e-4)
    accel = 2.0 * np.polyfit(times, xs, 2)[0]
    a = float(np.mean(angles))
    assert a == pytest.approx(alpha, abs=1e-4)  # the hold is stiff
    R, r = BENCH.ball.radius, BENCH.ball.rolling_radius  # noqa: N806
    expected = BENCH.gravity * math.sin(a) / (1.0 + 2.0 * R * R / (5.0 * r * r))
    assert accel == pytest.approx(expected, rel=0.01)
    paper = -QUANSER_BB01.a * math.sin(a)  # Nascimento (2021)'s 7.007 m/s²/rad, the bench's sign
    assert abs(accel) < 0.93 * abs(paper)


# --- the linkage -----------------------------------------------------------------------------


def test_linkage_is_eq_4_8_to_first_order_and_the_real_geometry_beyond() -> None:
    four_bar = BENCH.four_bar
    gain = BENCH.linkage.lever_arm / BENCH.beam.length
    assert four_bar.first_order_gain == pytest.approx(gain, rel=1e-15)
    assert four_bar.gain(0.0) == pytest.approx(gain, rel=1e-7)
    # First order: the departure from (d/L) θ shrinks at least as θ² (halving θ divides it by
    # 4 or more: the θ³ term leads at these angles, the θ² one is small), so it is o(θ).
    dev = [abs(four_bar.beam_angle(t) - gain * t) for t in (0.02, 0.01, 0.005)]
    assert dev[0] / dev[1] > 3.9 and dev[1] / dev[2] > 3.9
    assert dev[2] / (gain * 0.005) < 1e-4
    # Beyond: at the servo's ±56° the geometry gives 15–21 % less tilt than Eq. 4.8.
    travel = math.radians(BENCH.linkage.servo_travel_deg)
    for theta in (-travel, travel):
        alpha = four_bar.beam_angle(theta)
        assert 0.10 < 1.0 - alpha / (gain * theta) < 0.25
        assert four_bar.servo_angle(alpha) == pytest.approx(theta, abs=1e-12)


def test_linkage_closes_the_loop_length_and_refuses_impossible_geometry() -> None:
    fb = BENCH.four_bar
    L, d, ell = fb.beam_length, fb.lever_arm, fb.link_length  # noqa: N806
    for theta in np.linspace(-1.0, 1.0, 9):
        alpha = fb.beam_angle(float(theta))
        tip = np.array([L - d + d * math.cos(theta), -ell - d * math.sin(theta)])
        end = np.array([L * math.cos(alpha), -L * math.sin(alpha)])
        assert np.linalg.norm(end - tip) == pytest.approx(ell, abs=1e-12)
    with pytest.raises(ValueError, match="lever_arm"):
        FourBarLinkage(0.4, -0.02, 0.1)
    with pytest.raises(ValueError, match="shorter than the link"):
        FourBarLinkage(0.4, 0.2, 0.1)


@pytest.mark.parametrize("theta_deg", [-50.0, -20.0, 30.0, 50.0])
def test_mujoco_chain_follows_the_linkage_not_eq_4_8(theta_deg: float) -> None:
    """The SRV02 holds the shaft; the beam sits where the closed chain puts it."""
    p = BallBeamPhysics(preset="quanser")
    servo = SRV02Model(p)
    theta = math.radians(theta_deg)
    p.pose_beam(BENCH.four_bar.beam_angle(theta))
    servo.command_angle(theta)
    p.step(100)
    horn, alpha = p.horn_angle(), p.beam_angle()
    assert abs(horn - theta) < math.radians(1.0)  # the loop droops a little under the beam
    assert alpha == pytest.approx(BENCH.four_bar.beam_angle(horn), abs=5e-5)
    linear = BENCH.four_bar.first_order_gain * horn
    assert abs(alpha - linear) > 5 * 5e-5  # Eq. 4.8 is off by much more than that


def test_mujoco_chain_slope_at_level_is_d_over_l() -> None:
    p = BallBeamPhysics(preset="quanser")
    servo = SRV02Model(p)
    readings = []
    for theta in (-0.02, 0.02):
        p.pose_beam(BENCH.four_bar.beam_angle(theta))
        servo.command_angle(theta)
        p.step(100)
        readings.append((p.horn_angle(), p.beam_angle()))
    (h0, a0), (h1, a1) = readings
    assert (a1 - a0) / (h1 - h0) == pytest.approx(BENCH.four_bar.first_order_gain, rel=0.01)


# --- coordinates and signs -------------------------------------------------------------------


@pytest.mark.parametrize("alpha, x", [(0.0, 0.0), (0.03, 0.1), (-0.04, -0.15)])
def test_x_is_measured_from_the_middle_of_the_beam(alpha: float, x: float) -> None:
    p = BallBeamPhysics(preset="quanser")
    p.set_beam_angle(alpha)
    p.place_ball(x)
    m, d = p.model, p.data
    pivot = d.xanchor[m.joint("beam_hinge").id]
    ball = d.xpos[m.body("ball").id]
    e_x = np.array([math.cos(alpha), 0.0, -math.sin(alpha)])
    # Along the beam from the pivot (its −x end) the ball is L/2 + x away.
    assert float((ball - pivot) @ e_x) == pytest.approx(BENCH.beam.length / 2 + x, abs=1e-9)
    assert p.ball_position() == pytest.approx(x, abs=1e-9)
    # The end stops are symmetric about the middle.
    left = d.site_xpos[m.site("end_left_face").id] - pivot
    right = d.site_xpos[m.site("end_right_face").id] - pivot
    assert float(left @ e_x + right @ e_x) / 2 == pytest.approx(BENCH.beam.length / 2, abs=1e-9)


def test_positive_servo_angle_lowers_the_plus_x_end_and_the_ball_rolls_there() -> None:
    p = BallBeamPhysics(preset="quanser")
    servo = SRV02Model(p)
    end = p.model.site("end_right_face").id
    p.forward()
    level_z = float(p.data.site_xpos[end][2])
    servo.command_angle(0.5)
    p.place_ball(0.0)
    p.step(150)
    assert p.horn_angle() > 0.45 and p.beam_angle() > 0.02
    assert float(p.data.site_xpos[end][2]) < level_z - 0.005
    assert p.ball_velocity() > 0.0 and p.ball_position() > 0.0


def test_action_is_a_fraction_of_the_servos_command_range() -> None:
    env = gym.make(QUANSER, reference="constant", reset_noise_scale=0.0)
    plant = env.unwrapped
    assert plant.command_limit == pytest.approx(math.radians(BENCH.linkage.servo_travel_deg))
    assert env.action_space.shape == (1,) and env.action_space.high[0] == 1.0
    env.reset(seed=0)
    for _ in range(150):  # 0.3 s
        _, _, terminated, _, info = env.step(np.array([0.5], dtype=np.float32))
        assert not terminated
    assert info["theta_cmd"] == pytest.approx(0.5 * plant.command_limit)
    assert info["servo_angle"] == pytest.approx(0.5 * plant.command_limit, abs=math.radians(1.0))
    assert info["theta"] == pytest.approx(BENCH.four_bar.beam_angle(info["servo_angle"]), abs=1e-4)
    assert info["x"] > 0.0  # θ > 0 lowers the +x end


# --- the environment -------------------------------------------------------------------------


def test_registration_defaults_are_the_bb01s() -> None:
    env = gym.make(QUANSER)
    plant = env.unwrapped
    assert plant.physics.params.name == "quanser"
    assert (plant.servo_kind, plant.sensor_kind) == ("srv02", "track")
    assert plant.dt == pytest.approx(BENCH.control_period)
    assert env.spec.max_episode_steps * plant.dt == pytest.approx(30.0)
    obs, _ = env.reset(seed=0)
    assert obs.shape == (4,) and env.observation_space.contains(obs)


@pytest.mark.parametrize("obs_mode", ["sensor", "adc"])
def test_gymnasium_check_env_passes_without_warnings(obs_mode: str) -> None:
    from gymnasium.utils.env_checker import check_env

    env = gym.make(QUANSER, obs_mode=obs_mode).unwrapped
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        check_env(env, skip_render_check=True)


def test_gymnasium_check_env_passes_in_state_mode_with_only_the_unbounded_box_warning() -> None:
    """``obs_mode="state"`` is an unbounded Box on both benches (as ``BallBeam-v0``), which
    the checker warns about and nothing else."""
    from gymnasium.utils.env_checker import check_env

    env = gym.make(QUANSER, obs_mode="state").unwrapped
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        check_env(env, skip_render_check=True)
    messages = [str(w.message) for w in caught]
    assert messages and all("infinity" in m for m in messages), messages


def _rollout(env: gym.Env, seed: int, steps: int = 200) -> np.ndarray:
    obs, _ = env.reset(seed=seed)
    observations = [obs]
    for k in range(steps):
        obs, _, terminated, truncated, _ = env.step(np.array([0.3 * math.sin(k / 20)]))
        observations.append(obs)
        if terminated or truncated:
            break
    return np.array(observations)


@pytest.mark.parametrize("env_id", IDS)
def test_same_seed_same_rollout_and_different_seeds_differ(env_id: str) -> None:
    a = _rollout(gym.make(env_id), seed=3)
    b = _rollout(gym.make(env_id), seed=3)
    c = _rollout(gym.make(env_id), seed=4)
    np.testing.assert_array_equal(a, b)
    assert not np.array_equal(a[: len(c)], c[: len(a)])


def test_quanser_randomisation_is_seeded_and_reported() -> None:
    env = gym.make(QUANSER, randomize=True)
    _, info_a = env.reset(seed=11)
    _, info_b = env.reset(seed=11)
    _, info_c = env.reset(seed=12)
    assert info_a["randomization"] == info_b["randomization"] != info_c["randomization"]
    drawn = info_c["randomization"]
    assert abs(drawn["ball_mass"] / BENCH.ball.mass - 1.0) <= 0.05 + 1e-12
    assert env.unwrapped.servo.params.motor_efficiency == drawn["motor_efficiency"]


def test_render_a_frame_of_the_quanser_scene() -> None:
    env = gym.make(QUANSER, render_mode="rgb_array", width=320, height=240)
    env.reset(seed=0)
    before = env.unwrapped.data.qpos.copy()
    frame = env.render()
    assert frame.shape == (240, 320, 3) and frame.dtype == np.uint8
    assert frame.std() > 20 and len(np.unique(frame.reshape(-1, 3), axis=0)) > 100
    np.testing.assert_array_equal(env.unwrapped.data.qpos, before)
    env.close()


def test_the_ball_is_drawn_where_it_is_on_the_quanser_scene(physics: BallBeamPhysics) -> None:
    width, height = 640, 480
    with FrameRenderer(physics.model, width, height, "front") as renderer:
        physics.reset()
        frames, spots = [], []
        for x in (-0.12, 0.12):
            physics.place_ball(x)
            frames.append(renderer.render(physics.data))
            centre = physics.data.xpos[physics.model.body("ball").id].copy()
            spots.append(renderer.project(physics.data, centre))
        edge = renderer.project(physics.data, centre + [BENCH.ball.radius, 0.0, 0.0])
    radius = abs(edge[0] - spots[1][0])
    assert 2 < radius < 30
    changed = np.abs(frames[0].astype(int) - frames[1].astype(int)).sum(axis=2) > 30
    rows, cols = np.mgrid[0:height, 0:width]
    near = np.zeros((height, width), dtype=bool)
    for col, row in spots:
        disc = (cols + 0.5 - col) ** 2 + (rows + 0.5 - row) ** 2 <= (radius + 2) ** 2
        near |= disc
        assert changed[disc].mean() > 0.5
    assert changed[~near].sum() == 0


# --- bad input, over both ids (the general bad-argument table: tests/test_env.py) -----------


@pytest.mark.parametrize(
    "env_id, kwargs, allowed",
    [
        (QUANSER, {"servo": "gs5515mg"}, "'srv02'"),
        (QUANSER, {"sensor": "sharp"}, "'track'"),
        ("BallBeam-v0", {"servo": "srv02"}, "'gs5515mg'"),
        ("BallBeam-v0", {"sensor": "track"}, "'sharp'"),
    ],
)
def test_the_other_benchs_servo_and_sensor_are_refused(
    env_id: str, kwargs: dict, allowed: str
) -> None:
    with pytest.raises(ValueError, match=next(iter(kwargs))) as excinfo:
        gym.make(env_id, **kwargs)
    assert allowed in str(excinfo.value) and "'ideal'" in str(excinfo.value)


@pytest.mark.parametrize("env_id", IDS)
@pytest.mark.parametrize("bad", [np.nan, np.inf, -np.inf])
def test_non_finite_actions_are_refused_and_leave_the_state_untouched(
    env_id: str, bad: float
) -> None:
    env = gym.make(env_id).unwrapped
    env.reset(seed=0)
    env.step(np.array([0.2]))
    qpos, t = env.data.qpos.copy(), env.data.time
    with pytest.raises(ValueError, match="action"):
        env.step(np.array([bad]))
    np.testing.assert_array_equal(env.data.qpos, qpos)
    assert env.data.time == t
    env.step(np.array([0.0]))


@pytest.mark.parametrize("env_id", IDS)
@pytest.mark.parametrize("shape", [(2,), (1, 1), (0,)], ids=["two", "matrix", "empty"])
def test_wrong_action_shapes_are_refused(env_id: str, shape: tuple) -> None:
    env = gym.make(env_id).unwrapped
    env.reset(seed=0)
    with pytest.raises(ValueError, match="shape"):
        env.step(np.zeros(shape))


@pytest.mark.parametrize("env_id", IDS)
def test_out_of_range_actions_are_clipped_to_the_full_scale_and_counted(env_id: str) -> None:
    env = gym.make(env_id)
    env.reset(seed=0)
    _, _, _, _, info = env.step(np.array([-3.0], dtype=np.float32))
    assert info["action_clipped"] == 1
    assert info["theta_cmd"] == pytest.approx(-env.unwrapped.command_limit)


def test_sensor_faults_are_refused_on_the_track() -> None:
    env = gym.make(QUANSER).unwrapped
    env.reset(seed=0)
    with pytest.raises(ValueError, match="track"):
        env.inject_sensor_fault("left", "stuck")


_SETTINGS = settings(
    max_examples=15,
    deadline=None,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture],
)


@_SETTINGS
@given(
    kwargs=st.fixed_dictionaries(
        {
            "servo": st.sampled_from(["srv02", "ideal"]),
            "sensor": st.sampled_from(["track", "ideal"]),
            "obs_mode": st.sampled_from(["sensor", "adc", "state"]),
            "reference": st.sampled_from(REFERENCE_NAMES),
            "randomize": st.booleans(),
            "reset_noise_scale": st.floats(0.0, BENCH.sensed_travel),
        }
    ),
    seed=st.integers(0, 2**32 - 1),
    actions=st.lists(
        st.one_of(st.floats(-1.0, 1.0), st.floats(-1e6, 1e6), st.sampled_from([1e300, -1e300])),
        min_size=1,
        max_size=60,
    ),
)
def test_every_valid_quanser_configuration_steps_finite_and_warning_free(
    kwargs: dict, seed: int, actions: list[float]
) -> None:
    env = BallBeamEnv(preset="quanser", **kwargs)
    obs, info = env.reset(seed=seed)
    assert env.observation_space.contains(obs)
    for a in actions:
        obs, reward, terminated, truncated, info = env.step(np.array([a]))
        assert env.observation_space.contains(obs), (obs, info)
        assert math.isfinite(reward) and 0.0 <= reward <= 1.0
        assert "truncation" not in info, info
        if terminated or truncated:
            env.reset()


@_SETTINGS
@given(
    kwargs=st.one_of(
        st.fixed_dictionaries(
            {"reset_noise_scale": st.floats(BENCH.sensed_travel + 1e-4, 1e9) | st.just(math.inf)}
        ),
        st.fixed_dictionaries(
            {
                "reference": st.sampled_from(["square", "sine", "triangle", "sawtooth"]),
                "reference_kwargs": st.fixed_dictionaries(
                    {"amplitude": st.floats(BENCH.sensed_travel + 1e-4, 10.0)}
                ),
            }
        ),
        st.fixed_dictionaries(
            {"servo": st.text(max_size=8).filter(lambda s: s not in ("srv02", "ideal"))}
        ),
        st.fixed_dictionaries(
            {"sensor": st.text(max_size=8).filter(lambda s: s not in ("track", "ideal"))}
        ),
    )
)
def test_every_invalid_quanser_configuration_is_refused_naming_the_argument(kwargs: dict) -> None:
    with pytest.raises(ValueError) as excinfo:
        gym.make(QUANSER, **kwargs)
    named = list(kwargs)[-1]
    if named == "reference_kwargs":
        named = next(iter(kwargs["reference_kwargs"]))
    assert named in str(excinfo.value)


# --- Nascimento (2021)'s controllers on its bench ---------------------------------------------


def test_controllers_use_nascimentos_own_gains_and_observer() -> None:
    env = gym.make(QUANSER)
    place = make_controller("place", env)
    assert isinstance(place, QuanserStateFeedback)
    for value, printed in zip(place.K[0], NASCIMENTO_PLACE.printed_gain, strict=True):
        assert value == pytest.approx(float(printed), abs=_half_unit(printed))
    assert place.N == place.K[0, 0]  # Eq. 3.26: K₁
    for value, printed in zip(place.Ke[:, 0], NASCIMENTO_PRINTED_OBSERVER_GAIN, strict=True):
        assert value == pytest.approx(float(printed), abs=_half_unit(printed))
    lqr = make_controller("lqr", env)
    key = lambda z: (round(z.real, 1), z.imag)  # noqa: E731
    printed = sorted((complex(e) for e in NASCIMENTO_LQR.printed_eigenvalues), key=key)
    got = sorted(lqr.closed_loop_eigenvalues, key=key)
    for value, ref in zip(got, printed, strict=True):
        assert abs(value - ref) < 0.01 * math.sqrt(2)  # Table 3 prints two decimals
    assert place.T == pytest.approx(env.unwrapped.dt)


def test_linear_model_keeps_nascimentos_sign_and_the_controller_maps_it() -> None:
    A, _, _, _ = linear_model("quanser")  # noqa: N806
    assert A[1, 2] == pytest.approx(QUANSER_BB01.a) and A[1, 2] < 0  # r̈ = −7 α (the paper)
    np.testing.assert_array_equal(to_paper_state(0.1, 0.2, 0.03, 0.4), [0.1, 0.2, -0.03, -0.4])
    # The bench's sign is the opposite: a positive beam angle rolls the ball to +x.
    a_bench, _ = bench_linear_model(BENCH)
    assert a_bench < 0  # in Nascimento (2021)'s sign, like A[1, 2]
    # Asked to go to −x, the controller lowers the −x end (θ < 0) and the ball goes there.
    env = gym.make(
        QUANSER,
        obs_mode="state",
        reference="constant",
        reference_kwargs={"value": -0.05},
        reset_noise_scale=0.0,
    )
    run = run_episode(env, make_controller("place", env), seed=0, steps=500)  # 1 s
    assert run["action"][0] < 0.0
    assert run["x"][-1] < -0.02


@pytest.mark.parametrize(
    "kwargs, name",
    [
        ({"tuning": "paper"}, "tuning"),
        ({"linkage": "bogus"}, "linkage"),
        ({"poles": [-1, -2]}, "poles"),
        ({"R": -1.0}, "R"),
        ({"observer_poles": [-8.0]}, "observer_poles"),
        ({"servo_feedforward": "yes"}, "servo_feedforward"),
    ],
)
def test_controller_bad_arguments_name_themselves(kwargs: dict, name: str) -> None:
    env = gym.make(QUANSER)
    method = "lqr" if name == "R" else "place"
    with pytest.raises(ValueError, match=name):
        make_controller(method, env, **kwargs)


def test_controller_reads_the_raw_daq_codes_as_it_reads_the_calibrated_track() -> None:
    """``obs_mode="adc"``: the controller applies the track's calibration itself; the loop is
    the ``"sensor"`` loop up to the float32 rounding of the latter's observation."""
    sensor = bench_step("place", duration=2.0)
    adc = bench_step("place", duration=2.0, env_kwargs={"obs_mode": "adc"})
    np.testing.assert_allclose(adc.x, sensor.x, atol=1e-5)
    assert abs(sensor.x[-1]) > 0.04  # and the ball did move


def test_quanser_controller_refuses_another_bench() -> None:
    with pytest.raises(ValueError, match="BallBeamQuanser-v0"):
        QuanserStateFeedback(gym.make("BallBeam-v0"))


@pytest.mark.parametrize("method", ["place", "lqr"])
def test_bench_physics_is_the_linear_model_with_the_rolling_radius_and_alpha_ddot(
    method: str,
) -> None:
    """With the flaws off (stiff servo, true state, no rolling resistance) the MuJoCo bench's
    step is the linear plant r̈ = a α + κ α̈ with the effective rolling radius in a, not the paper's
    r̈ = −7 α: what remains is the linkage's geometry, the servo's 20 ms lag and the
    centripetal term, 0.1 pp and 0.01 s here (tolerances 0.5 pp and 0.05 s, a tenth of the
    departures they separate)."""
    a, kappa = bench_linear_model(BENCH)
    bench = bench_step(
        method,
        rolling_resistance=0.0,
        env_kwargs={"servo": "ideal", "sensor": "ideal", "obs_mode": "state"},
    )
    model = linear_step(method, a=a, kappa=kappa)
    paper = linear_step(method)
    assert bench.overshoot == pytest.approx(model.overshoot, abs=0.005)
    assert bench.settling_time == pytest.approx(model.settling_time, abs=0.05)
    # Nascimento (2021)'s own model is further off, by the rolling radius and κ.
    assert abs(bench.settling_time - paper.settling_time) > 0.05
    # The paper's observer models α as the double integral of u: the servo's lag and Eq. 4.8's
    # error corrupt its estimate. Fed forward and inverted exactly, the observer loop is the
    # linear one with the observer (measured within 0.15 pp and 0.01 s).
    observed = bench_step(
        method,
        rolling_resistance=0.0,
        env_kwargs={"servo": "ideal", "sensor": "ideal", "obs_mode": "sensor"},
        controller_kwargs={"linkage": "exact", "servo_feedforward": True},
    )
    model = linear_step(method, a=a, kappa=kappa, observer=True)
    assert observed.overshoot == pytest.approx(model.overshoot, abs=0.005)
    assert observed.settling_time == pytest.approx(model.settling_time, abs=0.05)


# Margins of the specification test: on the bench as registered the specs hold with at least
# this much to spare. Measured (scripts/quanser_report.py, docs/quanser.md): place 0.8–1.1 %,
# 1.75 s; lqr 4.0–4.7 %, 1.79–1.90 s, over the track's noise seeds and the handbook's range of
# the ball's rolling resistance (0.0005–0.001). 3 pp and 1 s hold 2.3 pp and 1.1 s above the
# worst of those: a regression must cost more than that to pass unseen, and a bench whose
# result leaves less room than this is too close to the specs to trust.
OVERSHOOT_MARGIN = 0.03
SETTLING_MARGIN = 1.0


@pytest.mark.parametrize("rolling_resistance", [None, 0.0005], ids=["preset", "handbook-low"])
@pytest.mark.parametrize("method", ["place", "lqr"])
def test_nascimentos_designs_keep_its_specs_on_the_mujoco_bench(
    method: str, rolling_resistance: float | None
) -> None:
    """Nascimento (2021)'s third pole set and its Q = diag(1, 0, 1, 0), R = 0.002 LQR, observer in
    the
    loop, a 0.05 m step from the middle: overshoot < 10 % and 2 % settling < 4 s (§5.2–5.3),
    with the margins above."""
    run = bench_step(method, 0.05, duration=8.0, rolling_resistance=rolling_resistance)
    assert not run.terminated
    assert run.overshoot < NASCIMENTO_SPEC.overshoot - OVERSHOOT_MARGIN
    assert run.settling_time < NASCIMENTO_SPEC.settling_time - SETTLING_MARGIN
    # The servo stays inside its limits for this step: the result is the loop's, not a clamp's.
    assert run.generator_clamped == 0 and run.voltage_saturated == 0.0
    assert run.peak_beam_angle < min(abs(v) for v in BENCH.tilt_range)
    # And the ball really went there: within the 2 % band at the end.
    assert abs(run.x[-1] - 0.05) <= NASCIMENTO_SPEC.band * 0.05


def test_reward_threshold_is_not_reached_by_doing_nothing() -> None:
    env = gym.make(QUANSER)
    threshold = env.spec.reward_threshold
    for seed in range(3):
        run = run_episode(env, lambda obs, info: np.zeros(1, dtype=np.float32), seed=seed)
        assert run.terminated or run.truncated
        assert float(np.sum(run["reward"])) < threshold
