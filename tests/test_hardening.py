"""Hostile inputs (property-based), a CI-sized soak, and the physics watchdog."""

from __future__ import annotations

import math
import resource
import warnings

import gymnasium as gym
import mujoco
import numpy as np
import pytest
from conftest import valid_env_kwargs
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import ballbeam_env  # noqa: F401 - registers the ids
from ballbeam_env.env import BallBeamEnv
from ballbeam_env.references import REFERENCE_NAMES

# Building an env compiles nothing (the model is cached) but attaches a servo and sensors:
# ~5 ms. Keep example counts modest so the whole file stays well under a minute.
_SETTINGS = settings(
    max_examples=25,
    deadline=None,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture],
)

valid_kwargs = valid_env_kwargs("ufpa")

# Actions: anything finite, including far outside [-1, 1] and float extremes.
finite_actions = st.lists(
    st.one_of(
        st.floats(-1.0, 1.0),
        st.floats(-1e6, 1e6),
        st.sampled_from([-1.0, 1.0, 0.0, 1.0000001, -1.0000001, 1e300, -1e300, 5e-324]),
    ),
    min_size=1,
    max_size=60,
)


@_SETTINGS
@given(kwargs=valid_kwargs, seed=st.integers(0, 2**32 - 1), actions=finite_actions)
def test_every_valid_configuration_steps_finite_and_warning_free(
    kwargs: dict, seed: int, actions: list[float]
) -> None:
    env = BallBeamEnv(**kwargs)
    obs, info = env.reset(seed=seed)
    assert env.observation_space.contains(obs)
    clipped = 0
    for a in actions:
        obs, reward, terminated, truncated, info = env.step(np.array([a]))
        clipped += not -1.0 <= a <= 1.0
        assert env.observation_space.contains(obs), (obs, info)
        assert math.isfinite(reward) and 0.0 <= reward <= 1.0
        assert all(math.isfinite(v) for v in info.values() if isinstance(v, float))
        assert "truncation" not in info, info  # no MuJoCo warning on any valid input
        assert env.physics.warnings() == {}
        if terminated or truncated:
            obs, info = env.reset()
            clipped = 0
    assert info["action_clipped"] == clipped


non_finite = st.sampled_from([math.nan, math.inf, -math.inf])


@_SETTINGS
@given(prefix=st.lists(st.floats(-1, 1), max_size=5), bad=non_finite)
def test_non_finite_actions_are_refused_and_leave_the_state_untouched(
    prefix: list[float], bad: float
) -> None:
    env = BallBeamEnv()
    env.reset(seed=0)
    for a in prefix:
        env.step(np.array([a]))
    before = env.data.qpos.copy(), env.data.time
    with pytest.raises(ValueError, match="action"):
        env.step(np.array([bad]))
    np.testing.assert_array_equal(env.data.qpos, before[0])
    assert env.data.time == before[1]
    env.step(np.array([0.0]))  # and the env is still usable


@pytest.mark.parametrize(
    "shape", [(), (2,), (1, 1), (0,)], ids=["scalar", "two", "matrix", "empty"]
)
def test_wrong_action_shapes_are_refused(shape: tuple) -> None:
    env = BallBeamEnv()
    env.reset(seed=0)
    action = np.zeros(shape)
    if shape == ():  # a bare scalar is one value: accepted like Gymnasium's Box would
        env.step(action)
        return
    with pytest.raises(ValueError, match="shape"):
        env.step(action)


bad_kwargs = st.one_of(
    st.fixed_dictionaries(
        {"servo": st.text(max_size=8).filter(lambda s: s not in ("gs5515mg", "ideal"))}
    ),
    st.fixed_dictionaries(
        {"sensor": st.text(max_size=8).filter(lambda s: s not in ("sharp", "ideal"))}
    ),
    st.fixed_dictionaries(
        {"obs_mode": st.text(max_size=8).filter(lambda s: s not in ("sensor", "adc", "state"))}
    ),
    st.fixed_dictionaries(
        {"reference": st.text(max_size=12).filter(lambda s: s not in REFERENCE_NAMES)}
    ),
    st.fixed_dictionaries(
        {
            "reference": st.sampled_from(["square", "sine", "triangle", "sawtooth"]),
            "reference_kwargs": st.fixed_dictionaries(
                {"amplitude": st.floats(0.2251, 10.0) | st.just(math.nan)}
            ),
        }
    ),
    st.fixed_dictionaries(
        {
            "reference": st.just("square"),
            "reference_kwargs": st.fixed_dictionaries({"period": st.floats(-10, 0)}),
        }
    ),
    st.fixed_dictionaries(
        {"reset_noise_scale": st.floats(0.2251, 1e9) | st.floats(-1e9, -1e-9) | st.just(math.inf)}
    ),
    st.fixed_dictionaries({"width": st.integers(-100, 0)}),
    st.fixed_dictionaries({"randomize": st.sampled_from(["yes", 1, None])}),
)


@_SETTINGS
@given(kwargs=bad_kwargs)
def test_every_invalid_configuration_is_refused_naming_the_argument(kwargs: dict) -> None:
    with pytest.raises(ValueError) as excinfo:
        BallBeamEnv(**kwargs)
    message = str(excinfo.value)
    named = list(kwargs)[-1]
    if named == "reference_kwargs":
        named = next(iter(kwargs["reference_kwargs"]))
    assert named in message, message


def test_watchdog_truncates_on_a_physics_warning(tmp_path, monkeypatch) -> None:
    monkeypatch.chdir(tmp_path)  # MuJoCo logs its warning to ./MUJOCO_LOG.TXT
    env = BallBeamEnv()
    env.reset(seed=0)
    # Corrupt the state the way a diverging simulation would: MuJoCo detects the bad
    # acceleration, warns and resets its data; the episode must not go on as if nothing
    # happened.
    env.data.qvel[:] = 1e30
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        _, _, _, truncated, info = env.step(np.array([0.0]))
    assert truncated
    assert info["truncation"] == "physics_warning"
    assert info["physics_warnings"]
    # A new episode starts clean.
    env.reset(seed=1)
    _, _, _, truncated, info = env.step(np.array([0.0]))
    assert not truncated and env.physics.warnings() == {}


def _rss_mib() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def test_ci_sized_soak_no_warnings_no_growth() -> None:
    """20 000 random steps across randomised resets (the full soak: scripts/soak.py, which also
    prints the step rate per chunk: speed is measured there, not asserted here)."""
    env = gym.make("BallBeam-v0", randomize=True)
    rng = np.random.default_rng(0)
    env.reset(seed=0)
    steps, resets, chunk = 20_000, 0, 5_000
    rss = [_rss_mib()]
    for k in range(steps):
        obs, reward, terminated, truncated, info = env.step(rng.uniform(-1.2, 1.2, size=1))
        assert np.all(np.isfinite(obs)) and math.isfinite(reward)
        assert "truncation" not in info or info["truncation"] != "physics_warning", info
        if terminated or truncated:
            env.reset()
            resets += 1
        if (k + 1) % chunk == 0:
            rss.append(_rss_mib())
    assert resets > 10  # random actions lose the ball often: resets were exercised
    # No memory growth: peak RSS after the first chunk grows by less than 20 MiB.
    assert rss[-1] - rss[1] < 20.0


def test_mujoco_version_is_recent_enough() -> None:
    major, minor = (int(v) for v in mujoco.__version__.split(".")[:2])
    assert (major, minor) >= (3, 2)


# --- the UFPA bench's sensor pathologies, on purpose ----------------------------------------------


def _hold_ball(env: BallBeamEnv, x: float, steps: int) -> dict:
    """Keep the ball still at x (re-seated every frame) and return the last info."""
    info: dict = {}
    for _ in range(steps):
        env.physics.set_beam_angle(0.0)
        env.physics.place_ball(x)
        _, _, _, _, info = env.step(np.array([0.0]))
    return info


def test_ball_in_a_sensors_blind_zone_invalidates_or_folds_back() -> None:
    env = BallBeamEnv(reference="constant")
    env.reset(seed=0)
    # 60 mm from the right face, the output's fold-back peak: the firmware maps it to its
    # 65 mm floor and drops control (lines 203–204, 216–217).
    info = _hold_ball(env, 0.23, 10)
    assert info["reading_valid"] == 0.0
    assert info["reading_status"] == "too_close"
    assert info["x_fused"] == 0.0  # the firmware's xt = 0 on an invalid cycle
    # Closer still, the output falls again: a valid-looking reading of a ball farther away.
    info = _hold_ball(env, 0.26, 10)
    assert info["reading_valid"] == 1.0
    assert info["x_fused"] < 0.23


def test_an_obstacle_before_a_sensor_conflicts_with_the_other_reading() -> None:
    env = BallBeamEnv(reference="constant")
    env.reset(seed=0)
    info = _hold_ball(env, -0.12, 10)  # 170 mm from the left face
    assert info["reading_valid"] == 1.0
    env.inject_sensor_fault("right", "obstructed", distance_mm=150.0)
    info = _hold_ball(env, -0.12, 10)
    assert info["sensor_faults"] == {"right": "obstructed"}
    assert info["reading_valid"] == 0.0 and info["reading_status"] == "conflict"
    env.reset(seed=0)  # faults end with the episode
    info = _hold_ball(env, -0.12, 10)
    assert "sensor_faults" not in info and info["reading_valid"] == 1.0


def test_a_stuck_sensor_stops_updating_and_info_says_so() -> None:
    env = BallBeamEnv(reference="constant")
    env.reset(seed=0)
    _hold_ball(env, -0.10, 10)
    env.inject_sensor_fault("left", "stuck")
    frozen = None
    for x in np.linspace(-0.10, 0.0, 15):  # the ball moves 100 mm away from the left sensor
        info = _hold_ball(env, float(x), 1)
        frozen = info["range_left"] if frozen is None else frozen
        assert info["range_left"] == frozen
        assert info["sensor_faults"] == {"left": "stuck"}
    assert info["range_right"] < 0.30  # the right sensor still follows the ball


def test_the_firmware_validity_logic_reacts_to_a_conflict_as_on_the_bench() -> None:
    from controllers.pd_predictor import FirmwareLoop

    env = BallBeamEnv(obs_mode="adc", reference="constant")
    env.reset(seed=0)
    loop = FirmwareLoop()  # the bench's own: control engages after 50 valid cycles
    reports = []
    for k in range(140):
        if k == 70:
            env.inject_sensor_fault("right", "obstructed", distance_mm=150.0)
        if k == 80:
            env.inject_sensor_fault("right", None)
        env.physics.set_beam_angle(0.0)
        env.physics.place_ball(-0.12)
        obs, *_ = env.step(np.array([0.0]))
        reports.append(loop.step(obs[0], obs[1]))
    control = np.array([r.control for r in reports])
    first_on = int(np.argmax(control))
    assert 50 <= first_on <= 60  # 51 valid cycles after power-on (validCount starts at −1)
    assert control[first_on:70].all()
    assert not control[72:82].any()  # the conflict dropped control
    back = 80 + int(np.argmax(control[80:]))
    assert 48 <= back - 80 <= 56  # and it returned after 50 valid cycles, not before


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"sensor": "middle", "kind": "stuck"}, "sensor"),
        ({"sensor": "left", "kind": "melted"}, "kind"),
        ({"sensor": "left", "kind": "obstructed"}, "distance_mm"),
        ({"sensor": "left", "kind": "obstructed", "distance_mm": -5.0}, "distance_mm"),
    ],
)
def test_bad_fault_requests_are_refused(kwargs: dict, match: str) -> None:
    env = BallBeamEnv()
    env.reset(seed=0)
    with pytest.raises(ValueError, match=match):
        env.inject_sensor_fault(**kwargs)


def test_faults_need_real_sensors() -> None:
    env = BallBeamEnv(sensor="ideal")
    env.reset(seed=0)
    with pytest.raises(ValueError, match="sharp"):
        env.inject_sensor_fault("left", "stuck")
