"""BallBeam-v0: registration, Gymnasium/SB3 checkers, timing, determinism, physics, bad input."""

from __future__ import annotations

import math
import pickle
import subprocess
import sys
import warnings
from typing import Any

import gymnasium as gym
import numpy as np
import pytest

import ballbeam_env  # noqa: F401 - registers the ids
from ballbeam_env.env import BallBeamEnv
from ballbeam_env.references import make_reference
from ballbeam_env.rollout import run_episode


def _rollout(env: gym.Env, seed: int, steps: int = 60) -> tuple[np.ndarray, list[float]]:
    obs, _ = env.reset(seed=seed)
    observations, rewards = [obs], []
    for k in range(steps):
        obs, reward, terminated, truncated, _ = env.step(np.array([0.3 * math.sin(k / 7)]))
        observations.append(obs)
        rewards.append(reward)
        if terminated or truncated:
            break
    return np.array(observations), rewards


def test_make_after_import_and_by_module_path(tmp_path) -> None:
    env = gym.make("BallBeam-v0")
    assert env.unwrapped.dt == pytest.approx(0.02)
    assert env.spec.max_episode_steps == 1500
    env.close()
    # "module:id" imports the package itself: run it in a fresh interpreter without the import.
    code = (
        "import gymnasium as gym; e = gym.make('ballbeam_env:BallBeam-v0'); "
        "o, _ = e.reset(seed=0); print(type(e.unwrapped).__name__, o.shape)"
    )
    # From a neutral folder: the checkout's root on sys.path would shadow the installed package.
    out = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, check=True, cwd=tmp_path
    )
    assert out.stdout.strip() == "BallBeamEnv (6,)"


def test_physics_is_exposed() -> None:
    from ballbeam_env.physics import BallBeamPhysics

    env = gym.make("BallBeam-v0")
    assert isinstance(env.unwrapped.physics, BallBeamPhysics)
    assert env.unwrapped.physics.model is env.unwrapped.model


def test_gymnasium_check_env_passes_without_warnings() -> None:
    from gymnasium.utils.env_checker import check_env

    env = gym.make("BallBeam-v0").unwrapped
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        check_env(env, skip_render_check=True)


@pytest.mark.parametrize("obs_mode", ["sensor", "state"])
def test_sb3_check_env_passes_without_warnings(obs_mode: str) -> None:
    from stable_baselines3.common.env_checker import check_env

    env = BallBeamEnv(obs_mode=obs_mode)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        check_env(env, warn=True)


def test_adc_observation_draws_sb3s_documented_shape_warning() -> None:
    from stable_baselines3.common.env_checker import check_env

    env = BallBeamEnv(obs_mode="adc")
    assert env.observation_space.shape == (2, 36)
    assert env.observation_space.dtype == np.uint8
    with pytest.warns(UserWarning):
        check_env(env, warn=True)
    assert "shape warning" in BallBeamEnv.__doc__


def test_same_seed_same_rollout_and_different_seeds_differ() -> None:
    a, ra = _rollout(gym.make("BallBeam-v0"), seed=3)
    b, rb = _rollout(gym.make("BallBeam-v0"), seed=3)
    c, _ = _rollout(gym.make("BallBeam-v0"), seed=4)
    np.testing.assert_array_equal(a, b)
    assert ra == rb
    assert not np.array_equal(a[: len(c)], c[: len(a)])


def test_randomized_benches_are_seeded_and_reported() -> None:
    env = gym.make("BallBeam-v0", randomize=True)
    _, info_a = env.reset(seed=11)
    _, info_b = env.reset(seed=11)
    _, info_c = env.reset(seed=12)
    drawn = info_a["randomization"]
    assert drawn == info_b["randomization"]
    assert drawn != info_c["randomization"]
    assert 1.2 <= drawn["backlash_deg"] <= 2.2
    assert 6.0 <= drawn["deadband_us"] <= 10.0
    assert abs(drawn["ball_mass"] / 0.110 - 1.0) <= 0.05 + 1e-12
    assert abs(drawn["speed_deg_per_s"] / (60 / 0.28) - 1.0) <= 0.15 + 1e-12
    assert 0.0283 <= drawn["sensor_period_left_s"] <= 0.0479
    # The drawn values are in force (the last reset's): the servo and the ball carry them.
    plant = env.unwrapped
    assert plant.servo.params.backlash_deg == info_c["randomization"]["backlash_deg"]
    assert plant.model.body("ball").mass[0] == info_c["randomization"]["ball_mass"]
    # Without randomisation the bench's own numbers are used and nothing is reported.
    _, info = gym.make("BallBeam-v0").reset(seed=11)
    assert info["randomization"] == {}


class _Watched:
    """A controller whose observations and actions are kept, for comparing two runs."""

    def __init__(self, controller: Any) -> None:
        self.controller, self.seen, self.actions = controller, [], []

    def reset(self) -> None:
        self.controller.reset()

    def act(self, obs: np.ndarray, info: dict[str, Any]) -> Any:
        action = self.controller.act(obs, info)
        self.seen.append(np.array(obs))
        self.actions.append(np.array(action))
        return action


@pytest.mark.parametrize("recalibrate", [True, False])
def test_randomized_bench_readings_use_the_benchs_calibration(recalibrate: bool) -> None:
    # A randomised bench is recalibrated for its drawn sensors (Randomization default); the
    # switch keeps the listing's table. The sensor readings and the PD's firmware on the raw ADC
    # windows both map codes with that table.
    from ballbeam_env import Randomization  # the public path
    from ballbeam_env.sensors import build_range_lut, calibrated_range_lut, mode_filter_windows
    from controllers import make_controller

    kwargs = {"randomize": True, "randomization": Randomization(recalibrate_sensors=recalibrate)}
    env_s = gym.make("BallBeam-v0", **kwargs)
    env_a = gym.make("BallBeam-v0", obs_mode="adc", **kwargs)
    obs_s, info_s = env_s.reset(seed=21)
    obs_a, info_a = env_a.reset(seed=21)
    assert info_s["randomization"]["recalibrate_sensors"] is recalibrate
    assert info_s["randomization"] == info_a["randomization"]
    pair = env_s.unwrapped.sensors
    own, listing = calibrated_range_lut(pair.unit_params), build_range_lut()
    assert own.tobytes() != listing.tobytes()  # the drawn units need their own table
    table = own if recalibrate else listing
    assert pair.range_lut.tobytes() == table.tobytes()
    assert env_a.unwrapped.sensors.range_lut.tobytes() == table.tobytes()
    pd_s = _Watched(make_controller("pd", env_s))
    pd_a = _Watched(make_controller("pd", env_a))
    run_s = run_episode(env_s, pd_s, seed=21, steps=150)  # 3 s of the random-step reference
    run_a = run_episode(env_a, pd_a, seed=21, steps=150)
    assert (run_s.steps, run_s.terminated) == (run_a.steps, run_a.terminated)
    for action_s, action_a in zip(pd_s.actions, pd_a.actions, strict=True):
        assert np.array_equal(action_a, action_s)  # same readings, same PD
    for seen_s, seen_a in zip(pd_s.seen, pd_a.seen, strict=True):
        codes = mode_filter_windows(seen_a)
        for sensor in (0, 1):  # the env's reading is the table at the window's mode
            assert seen_s[sensor] == np.float32(float(table[sensor, codes[sensor]]) * 1e-3)
    # Without randomisation the table is the listing's.
    gym.make("BallBeam-v0").reset(seed=21)
    assert BallBeamEnv().sensors.range_lut.tobytes() == listing.tobytes()


def test_pickle_round_trip() -> None:
    env = gym.make("BallBeam-v0", reference="sine", obs_mode="state")
    clone = pickle.loads(pickle.dumps(env))
    a, _ = _rollout(env, seed=5, steps=20)
    b, _ = _rollout(clone, seed=5, steps=20)
    np.testing.assert_array_equal(a, b)


def test_several_envs_with_different_kwargs_in_one_process() -> None:
    envs = [
        gym.make("BallBeam-v0"),
        gym.make("BallBeam-v0", servo="ideal", sensor="ideal", obs_mode="state"),
        gym.make("BallBeam-v0", obs_mode="adc", randomize=True),
    ]
    for env in envs:
        env.reset(seed=0)
    # Interleaved stepping: each env's servo is driven by its own command.
    for _k in range(50):
        for i, env in enumerate(envs):
            env.step(np.array([(-1) ** i * 0.5]))
    angles = [env.unwrapped.physics.beam_angle() for env in envs]
    assert angles[0] > 0.1 and angles[1] < -0.1 and angles[2] > 0.1
    # And the first env stepped alone gives the same as interleaved.
    alone = gym.make("BallBeam-v0")
    alone.reset(seed=0)
    for _ in range(50):
        alone.step(np.array([0.5]))
    assert alone.unwrapped.physics.beam_angle() == angles[0]


@pytest.mark.parametrize("mode", ["sync", "async"])
def test_make_vec(mode: str) -> None:
    envs = gym.make_vec("BallBeam-v0", num_envs=2, vectorization_mode=mode)
    obs, _ = envs.reset(seed=0)
    assert obs.shape == (2, 6)
    for _ in range(5):
        obs, rewards, *_ = envs.step(np.zeros((2, 1), dtype=np.float32))
    assert np.all(np.isfinite(obs)) and rewards.shape == (2,)
    envs.close()


def test_sb3_subproc_vec_env() -> None:
    from stable_baselines3.common.env_util import make_vec_env
    from stable_baselines3.common.vec_env import SubprocVecEnv

    # Worker processes start fresh (forkserver): the "module:id" form imports the package.
    venv = make_vec_env("ballbeam_env:BallBeam-v0", n_envs=2, seed=0, vec_env_cls=SubprocVecEnv)
    obs = venv.reset()
    for _ in range(5):
        obs, rewards, _, _ = venv.step(np.zeros((2, 1), dtype=np.float32))
    assert obs.shape == (2, 6) and np.all(np.isfinite(rewards))
    venv.close()


def test_ideal_bench_rolls_at_k_sin_theta() -> None:
    """Constant tilt on the ideal servo and sensor: ẍ = K sin θ within 1 % (Côrte Real (2021),
    Eq. 7)."""
    env = gym.make(
        "BallBeam-v0",
        servo="ideal",
        sensor="ideal",
        obs_mode="state",
        reference="constant",
        reset_noise_scale=0.0,
    )
    env.reset(seed=0)
    k = env.unwrapped.physics.params.K
    a = 0.6  # 12°
    for _ in range(25):  # let the beam get there (linear response, 30 rad/s)
        env.step(np.array([-a]))
    for _ in range(25):
        env.step(np.array([a]))
    env.unwrapped.physics.place_ball(-0.2)  # at rest, up the slope
    times, xs, thetas = [], [], []
    for _ in range(12):
        _, _, terminated, _, info = env.step(np.array([a]))
        assert not terminated
        times.append(info["t"])
        xs.append(info["x"])
        thetas.append(info["theta"])
    accel = 2.0 * np.polyfit(times, xs, 2)[0]
    theta = float(np.mean(thetas))
    assert theta == pytest.approx(math.radians(12.0), abs=math.radians(0.05))
    assert accel == pytest.approx(k * math.sin(theta), rel=0.01)


def test_timing_sampling_to_pulse_takes_one_frame() -> None:
    """The observation of a step holds the windows sampled at the start of its frame."""
    env = gym.make("BallBeam-v0", sensor="ideal")
    obs, info = env.reset(seed=0)
    # Reset samples at t = 0, then simulates the first frame (servo at level).
    assert info["t"] == pytest.approx(0.02)
    for _ in range(10):
        x_end_of_previous_frame = info["x"]
        obs, _, _, _, info = env.step(np.array([0.5]))
        # The reading is where the ball was when this step's frame began, not where it is now.
        assert obs[2] == pytest.approx(x_end_of_previous_frame, abs=1e-7)
        assert abs(info["x"] - x_end_of_previous_frame) > 1e-6


def test_random_steps_hold_each_drawn_set_point_for_its_drawn_time() -> None:
    """The random-step reference: set-point i (uniform in ±amplitude) from the sum of the
    first i holds (each uniform in hold_min–hold_max) until the next; read at a step's times
    and at random ones, earlier ones too (its last segment is remembered between calls)."""
    ref = make_reference("random_steps", {"amplitude": 0.1, "hold_min": 1.0, "hold_max": 2.0})
    ref.reset(np.random.default_rng(4))
    rng = np.random.default_rng(4)  # the same draws: the first block of 128 segments
    holds, values = rng.uniform(1.0, 2.0, 128), rng.uniform(-0.1, 0.1, 128)
    starts = np.concatenate([[0.0], np.cumsum(holds)])
    times = np.concatenate([np.arange(0.0, 120.0, 0.02), rng.uniform(0.0, 120.0, 2000)])
    for t in times:
        i = int(np.searchsorted(starts, t, side="right")) - 1
        assert ref(float(t)) == values[i], t
    assert 1.0 <= np.diff(starts).min() and np.diff(starts).max() <= 2.0
    assert ref(float(starts[3])) == values[3] != values[2]  # a segment starts at its time


def test_reward_is_the_sum_of_its_parts_and_in_unit_range() -> None:
    env = gym.make("BallBeam-v0")
    env.reset(seed=2)
    for k in range(100):
        _, reward, terminated, _, info = env.step(np.array([0.8 * math.sin(k / 3)]))
        parts = info["reward_tracking"] + info["reward_tilt"] + info["reward_smooth"]
        assert reward == pytest.approx(parts, abs=1e-12)
        assert 0.0 <= reward <= 1.0
        if terminated:
            break


def test_reward_parts_respond_to_what_they_measure() -> None:
    env = BallBeamEnv(reference="constant", reset_noise_scale=0.0)
    env.reset(seed=0)
    _, _, _, _, level = env.step(np.array([0.0]))
    assert level["reward_tilt"] == pytest.approx(0.1)
    assert level["reward_smooth"] == pytest.approx(0.1)
    assert level["reward_tracking"] == pytest.approx(0.8, abs=1e-3)  # ball on target
    _, _, _, _, tilted = env.step(np.array([1.0]))
    assert tilted["reward_tilt"] == pytest.approx(0.0)
    assert tilted["reward_smooth"] == pytest.approx(0.1 * (1 - 0.25))


def test_info_carries_the_spec_fields() -> None:
    env = gym.make("BallBeam-v0")
    _, info = env.reset(seed=0)
    _, _, _, _, info = env.step(np.array([0.25]))
    for key in ("x", "x_ref", "theta", "theta_cmd", "range_left", "range_right", "x_fused"):
        assert key in info
    assert info["theta_cmd"] == pytest.approx(math.radians(5.0))
    # A new episode starts with the servo commanded level, not with the last episode's command.
    _, info = env.reset(seed=1)
    assert info["theta_cmd"] == 0.0


def test_episode_ends_when_the_ball_leaves_the_sensed_travel() -> None:
    env = gym.make("BallBeam-v0")
    env.reset(seed=0)
    for _ in range(300):
        _, _, terminated, truncated, info = env.step(np.array([1.0]))
        if terminated:
            break
    assert terminated and not truncated
    assert info["termination"] == "ball_left_sensed_travel"
    assert info["x"] > 0.225


def test_out_of_range_actions_are_clipped_and_counted() -> None:
    env = gym.make("BallBeam-v0")
    env.reset(seed=0)
    _, _, _, _, info = env.step(np.array([3.0], dtype=np.float32))
    assert info["action_clipped"] == 1
    assert info["theta_cmd"] == pytest.approx(math.radians(20.0))


@pytest.mark.parametrize("bad", [np.nan, np.inf, -np.inf])
def test_non_finite_actions_are_refused(bad: float) -> None:
    env = gym.make("BallBeam-v0")
    env.reset(seed=0)
    with pytest.raises(ValueError, match="action"):
        env.step(np.array([bad]))


@pytest.mark.parametrize("env_id", ["BallBeam-v0", "BallBeamQuanser-v0"])
@pytest.mark.parametrize(
    "kwargs, name",
    [
        ({"servo": "bogus"}, "servo"),
        ({"sensor": "laser"}, "sensor"),
        ({"obs_mode": "x"}, "obs_mode"),
        ({"reference": "zigzag"}, "reference"),
        ({"reference": "square", "reference_kwargs": {"amplitude": 0.3}}, "amplitude"),
        ({"reference": "sine", "reference_kwargs": {"amplitude": 0.1, "offset": 0.2}}, "amplitude"),
        ({"reference": "square", "reference_kwargs": {"amp": 0.1}}, "allowed keys"),
        ({"render_mode": "bogus"}, "render_mode"),
        ({"camera_name": "nope"}, "camera_name"),
        ({"reset_noise_scale": 0.5}, "reset_noise_scale"),
        ({"width": 0}, "width"),
        ({"randomize": "yes"}, "randomize"),
        ({"preset": "bogus"}, "preset"),
    ],
)
def test_bad_arguments_name_themselves_and_the_allowed_values(
    env_id: str, kwargs: dict, name: str
) -> None:
    with pytest.raises(ValueError, match=name) as excinfo:
        gym.make(env_id, **kwargs)
    if name in ("servo", "sensor", "obs_mode", "reference", "preset"):
        assert "allowed" in str(excinfo.value)


def test_docstring_has_the_v5_sections() -> None:
    doc = BallBeamEnv.__doc__
    for section in (
        "## Action Space",
        "## Observation Space",
        "## Rewards",
        "## Starting State",
        "## Episode End",
        "## Arguments",
        "## Version History",
    ):
        assert section in doc
    assert "| m " in doc or "| m |" in doc  # units in the tables
