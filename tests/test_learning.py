"""Learned policies: smoke training and resume, the shipped policy, bad checkpoints.

CI-sized: a few hundred training steps, short rollouts. The long-training performance is not
asserted here; it is the measured table of docs/learning.md.
"""

from __future__ import annotations

import dataclasses
import json
import shutil
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

import ballbeam_env  # noqa: F401 - registers the ids
from ballbeam_apps import training
from ballbeam_apps.training import compare, envs, evaluation
from ballbeam_env.env import Randomization
from ballbeam_env.rollout import run_episode
from controllers import make_controller
from controllers.ppo import (
    SHIPPED_POLICIES,
    LearnedController,
    ObservationHistory,
    ObsLayout,
    default_policy_path,
    load_policy_card,
)


@pytest.fixture(scope="module")
def env() -> gym.Env:
    e = gym.make("BallBeam-v0")
    yield e
    e.close()


@pytest.fixture(scope="module")
def shipped(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A private copy of the shipped policy and its card (tests may damage copies)."""
    src = default_policy_path()
    assert src.is_file(), f"the shipped policy {src} is missing"
    folder = tmp_path_factory.mktemp("shipped")
    shutil.copy(src, folder / src.name)
    shutil.copy(src.with_suffix(".json"), folder / src.with_suffix(".json").name)
    return folder / src.name


# --- hyperparameters -----------------------------------------------------------------------


@pytest.mark.parametrize("algo", ["ppo", "ppo_residual", "ppo_lstm", "sac"])
def test_hyperparams_are_installed_and_keyed_by_env_id(algo: str) -> None:
    hp = training.load_hyperparams(algo)
    assert hp["env_kwargs"]["randomize"] is True
    assert int(float(hp["n_timesteps"])) > 0
    assert training.load_hyperparams(algo, "ballbeam_env:BallBeam-v0")["policy"] == hp["policy"]
    with pytest.raises(KeyError, match="Nope-v0"):
        training.load_hyperparams(algo, "Nope-v0")


def test_explicit_hyperparams_path_missing_is_named(tmp_path: Path) -> None:
    with pytest.raises(FileNotFoundError, match="nothere"):
        training.load_hyperparams("ppo", path=tmp_path / "nothere.yml")


# --- smoke training and resume -------------------------------------------------------------


def test_smoke_training_writes_checkpoint_and_resumes(
    tmp_path: Path, capsys: pytest.CaptureFixture
) -> None:
    common = [
        "--algo", "ppo", "--n-envs", "1", "--vec-env", "dummy", "--seed", "3",
        "--log-dir", str(tmp_path), "--run-name", "smoke", "--no-eval", "--no-progress",
        "--checkpoint-freq", "1024", "--set", "n_steps=512", "batch_size=128", "n_epochs=1",
        "frame_stack=4", "-v", "0",
    ]  # fmt: skip
    assert training.main([*common, "--timesteps", "2048"]) == 0
    folder = tmp_path / "smoke" / "checkpoints"
    for steps in (1024, 2048):
        assert (folder / f"model_{steps}_steps.zip").is_file()
        assert (folder / f"model_{steps}_steps.json").is_file()
        assert (folder / f"vecnormalize_{steps}_steps.pkl").is_file()
    assert (tmp_path / "smoke" / "tb").is_dir()
    first = json.loads((folder / "state_2048_steps.json").read_text())
    # Starting again over existing checkpoints without --resume is refused.
    with pytest.raises(SystemExit, match="--resume"):
        training.main([*common, "--timesteps", "4096"])
    capsys.readouterr()
    assert training.main([*common, "--timesteps", "4096", "--resume", "-v", "1"]) == 0
    # The start line says what runs: algorithm, configuration, steps, where it resumes, the folder.
    start = capsys.readouterr().out.splitlines()[0]
    assert start.startswith("ballbeam train: ppo on BallBeam-v0 (the installed")
    assert "1 envs, seed 3), 4096 steps; from 2048 steps in" in start and "smoke" in start
    card = json.loads((tmp_path / "smoke" / "final" / "final_model.json").read_text())
    assert card["num_timesteps"] == 4096  # continued from 2048, not restarted
    assert card["layout"]["n_stack"] == 4
    state = json.loads((folder / "state_4096_steps.json").read_text())
    # The wall time of the resumed run includes the first session's.
    assert state["wall_time_s"] > first["wall_time_s"] > 0
    # Resuming a run that has reached its steps trains nothing and leaves its checkpoint.
    assert training.main([*common, "--timesteps", "4096", "--resume"]) == 0
    assert json.loads((folder / "state_4096_steps.json").read_text()) == state
    # Any checkpoint loads as a controller by path.
    e = gym.make("BallBeam-v0")
    ctrl = make_controller(str(tmp_path / "smoke" / "final" / "final_model.zip"), e)
    obs, info = e.reset(seed=0)
    action = ctrl.act(obs, info)
    assert action.shape == (1,) and np.isfinite(action).all()
    e.close()


def test_the_plain_configuration_trains_bit_for_bit_again(tmp_path: Path) -> None:
    """The shipped `ppo`'s claim in small: its configuration on the native vector env, run
    twice with one RNG seed, gives the same weights to the bit, on one worker thread or two
    (the threads step disjoint benches, so their order cannot matter)."""
    from controllers.numpy_policy import read_state_dict

    def train(name: str, workers: int, seed: int = 7) -> dict[str, np.ndarray]:
        args = [
            "--config", "ppo", "--seed", str(seed), "--log-dir", str(tmp_path), "--run-name", name,
            "--no-eval", "--no-progress", "--timesteps", "2048", "--workers", str(workers),
            "--set", "n_envs=8", "n_steps=128", "batch_size=256", "n_epochs=2", "-v", "0",
        ]  # fmt: skip
        assert training.main(args) == 0
        return read_state_dict(tmp_path / name / "final" / "final_model.zip")

    first, again, two_threads = train("a", 1), train("b", 1), train("c", 2)
    assert set(first) == set(again) == set(two_threads)
    for key in first:
        np.testing.assert_array_equal(first[key], again[key], err_msg=key)
        np.testing.assert_array_equal(first[key], two_threads[key], err_msg=key)
    # The RNG seed does reach the weights (the equality above is not that of constants).
    other = train("d", 1, seed=8)
    assert any(not np.array_equal(first[k], other[k]) for k in first)


def test_free_env_times_the_learner_alone(tmp_path: Path) -> None:
    """``--vec-env free``: the plain configuration's learner over an env that costs nothing
    (a fixed observation of the training env's shape, no reward, no episode end) runs the
    whole schedule, reports its rate and trains a policy of the real env's layout."""
    from ballbeam_apps.training.free_env import FreeVecEnv
    from controllers.numpy_policy import read_state_dict

    args = [
        "--config", "ppo", "--seed", "3", "--log-dir", str(tmp_path), "--run-name", "free",
        "--no-eval", "--no-progress", "--timesteps", "1024", "--vec-env", "free",
        "--set", "n_envs=4", "n_steps=128", "batch_size=256", "n_epochs=1",
    ]  # fmt: skip
    assert training.main(args) == 0
    config = json.loads((tmp_path / "free" / "config.json").read_text())
    assert config["run"]["vec_env"] == "free"
    weights = read_state_dict(tmp_path / "free" / "final" / "final_model.zip")
    first = next(v for k, v in weights.items() if k.endswith("policy_net.0.weight"))
    layout = envs.make_env_fn("BallBeam-v0", {}, 16, 0)()
    assert first.shape[1] == layout.observation_space.shape[0] == 96  # 16 frames of 6
    layout.close()
    free = FreeVecEnv(3, layout.observation_space, layout.action_space)
    obs = free.reset()
    step = free.step(np.zeros((3, 1), np.float32))
    np.testing.assert_array_equal(step[0], obs)  # the same observation at every step
    assert not step[1].any() and not step[2].any() and step[3] == [{}, {}, {}]


def test_resume_without_checkpoint_names_the_folder(tmp_path: Path) -> None:
    with pytest.raises(SystemExit, match=r"no checkpoint in .*empty.*checkpoints"):
        training.main(["--log-dir", str(tmp_path), "--run-name", "empty", "--resume"])


def test_wall_budget_stops_training(tmp_path: Path) -> None:
    args = [
        "--n-envs", "1", "--vec-env", "dummy", "--log-dir", str(tmp_path), "--run-name", "wall",
        "--no-eval", "--no-progress", "--timesteps", "1e6", "--max-wall", "1e-6",
        "--set", "n_steps=256", "batch_size=64", "n_epochs=1", "frame_stack=2", "-v", "0",
    ]  # fmt: skip
    assert training.main(args) == 0
    card = json.loads((tmp_path / "wall" / "final" / "final_model.json").read_text())
    # The budget is spent before the first rollout starts (the run's clock includes the
    # setup), so the first step of that rollout is the last: 1 step of the 1e6 asked for.
    assert card["num_timesteps"] == 1


@pytest.mark.parametrize(
    "base, controller, kwargs",
    [
        ("pd", "pd", {}),
        ("lqr_bench", "lqr", {"tuning": "bench"}),
        ("lqr_fast", "lqr", {"tuning": "fast"}),
    ],
)
def test_residual_with_zero_policy_is_its_base(base: str, controller: str, kwargs: dict) -> None:
    """A residual policy that outputs 0 drives the bench exactly as its base controller does."""
    wrapped = training.HistoryWrapper(gym.make("BallBeam-v0"), 4, base=base, residual_scale=0.5)
    obs, _ = wrapped.reset(seed=3)
    assert obs.shape == (4 * 7,)  # 6 sensor values + the base's action, per frame
    plain = gym.make("BallBeam-v0")
    pd = make_controller(controller, plain, **kwargs)
    o, info = plain.reset(seed=3)
    pd.reset()
    for _ in range(300):
        a_pd = pd.act(o, info)
        assert obs[-1] == pytest.approx(float(a_pd[0]), abs=1e-7)  # the frame's base action
        obs, _, _, _, wi = wrapped.step(np.zeros(1, dtype=np.float32))
        o, _, _, _, info = plain.step(a_pd)
        assert wi["x"] == info["x"] and wi["theta_cmd"] == info["theta_cmd"]
    # A full positive residual adds residual_scale to the PD's command (clipped to ±1).
    layout = wrapped.layout
    assert layout.apply(0.3, 1.0) == pytest.approx(0.8)
    assert layout.apply(0.9, 1.0) == 1.0 and layout.apply(None, -3.0) == -1.0
    wrapped.close()
    plain.close()


# --- training reward and references --------------------------------------------------------


def test_training_reward_is_one_on_target_and_linear_off_it() -> None:
    e = training.TrainingRewardWrapper(
        gym.make("BallBeam-v0", reference="constant", reference_kwargs={"value": 0.0}),
        tracking=0.6, scale=0.2, precise=0.2, precise_scale=0.02, tilt=0.1, smooth=0.1,
    )  # fmt: skip
    e.reset(seed=0)
    _, reward, _, _, info = e.step(np.zeros(1, dtype=np.float32))
    err = abs(info["x"] - info["x_ref"])
    expected = 0.6 * (1 - min(err / 0.2, 1)) + 0.2 * np.exp(-err / 0.02) + 0.1 + 0.1
    assert reward == pytest.approx(expected, rel=1e-9)
    assert err > 0  # the ball starts off the target (reset noise), so both terms are < 1
    assert reward < 1.0
    # Losing the ball costs `terminal` once: full tilt rolls the ball off the sensed travel.
    lossy = training.TrainingRewardWrapper(gym.make("BallBeam-v0"), terminal=20.0)
    lossy.reset(seed=0)
    for _ in range(500):
        _, reward, terminated, truncated, info = lossy.step(np.ones(1, dtype=np.float32))
        if terminated or truncated:
            break
    assert terminated and info["termination"] in ("ball_left_sensed_travel", "ball_left_beam")
    assert -20.0 <= reward < -19.0  # the penalty + at most the step's own reward (>= 0, < 1)
    lossy.close()
    with pytest.raises(ValueError, match="precise_scale"):
        training.TrainingRewardWrapper(gym.make("BallBeam-v0"), precise_scale=0.0)
    e.close()


def test_the_approach_term_charges_the_error_rate_near_the_target() -> None:
    weights = {"tracking": 0.0, "tilt": 0.0, "smooth": 0.0}
    approach = {"approach": 0.4, "approach_scale": 0.05, "approach_speed": 0.1}
    env = training.TrainingRewardWrapper(
        gym.make("BallBeam-v0", reference="constant", reference_kwargs={"value": 0.0}),
        **weights, **approach,
    )  # fmt: skip
    env.reset(seed=0)
    _, first, _, _, info = env.step(np.full(1, 0.15, dtype=np.float32))
    assert first == 0.0  # no ė on an episode's first step
    rates, penalties = [], []
    for _ in range(40):  # the tilt rolls the ball off the target ever faster
        e0, t0 = info["x"] - info["x_ref"], info["t"]
        _, reward, terminated, truncated, info = env.step(np.full(1, 0.15, dtype=np.float32))
        assert not (terminated or truncated)
        e, rate = info["x"] - info["x_ref"], abs(info["x"] - info["x_ref"] - e0) / (info["t"] - t0)
        expected = -0.4 * np.exp(-abs(e) / 0.05) * min(rate / 0.1, 1.0)
        assert reward == pytest.approx(expected, rel=1e-9, abs=1e-12)
        rates.append(rate)
        penalties.append(-reward)
    # The ball accelerates from rest: the charge first grows with ė, then fades with |e|.
    assert rates[0] < 0.1 < max(rates) and max(penalties) > 0.1 > penalties[-1]
    env.reset(seed=0)  # a new episode's first step again costs nothing
    assert env.step(np.full(1, 0.15, dtype=np.float32))[1] == 0.0
    env.close()
    with pytest.raises(ValueError, match="approach_speed=0"):
        training.TrainingRewardWrapper(gym.make("BallBeam-v0"), approach_speed=0.0)


def test_mixed_reference_draws_each_kind_within_the_travel() -> None:
    ref = training.MixedReference()
    rng = np.random.default_rng(0)
    kinds = set()
    for _ in range(60):
        ref.reset(rng)
        kinds.add(type(ref._wave).__name__)
        values = np.array([ref(t) for t in np.arange(0.0, 30.0, 0.02)])
        assert np.abs(values).max() <= 0.225
    assert len(kinds) == 3, kinds


def test_an_unknown_config_lists_the_installed_ones() -> None:
    with pytest.raises(FileNotFoundError, match="config='nope'.*ppo, ppo_lstm, ppo_residual"):
        training.load_hyperparams("nope")


# --- the shipped policy --------------------------------------------------------------------


@pytest.mark.parametrize("name", sorted(SHIPPED_POLICIES))
def test_shipped_policy_is_small_and_documented(name: str) -> None:
    path = default_policy_path(name)
    card = load_policy_card(path)
    size = path.stat().st_size + path.with_suffix(".json").stat().st_size
    assert size < 1_000_000
    for key in ("training_command", "seed", "num_timesteps", "wall_time_s", "versions"):
        assert key in card, key
    assert card["evaluation"]["ppo"]["square"]["lost"] is False
    # `ppo` is a plain network, `ppo_residual` a correction on lqr_fast.
    assert card["layout"]["base"] == {"ppo": None, "ppo_residual": "lqr_fast"}[name]


def test_plain_policy_has_nothing_classical_inside(env: gym.Env) -> None:
    """What runs at deployment for `ppo`: the frame stack, the frozen normalisation and the
    network; no base controller, and its actions are the network's alone."""
    ctrl = make_controller("ppo", env)
    assert ctrl.layout.base is None and ctrl.base is None
    assert ctrl.layout.residual_scale == 0.0
    residual = make_controller("ppo_residual", env)
    assert residual.name == "ppo_residual" and residual.layout.base == "lqr_fast"
    assert residual.base is not None


def test_unknown_shipped_policy_is_refused() -> None:
    with pytest.raises(ValueError, match="name='ppo_big'.*'ppo', 'ppo_residual'"):
        default_policy_path("ppo_big")


class _Recorder:
    """A controller that records what it saw and did (for a replay)."""

    def __init__(self, ctrl: LearnedController) -> None:
        self.ctrl = ctrl
        self.observations: list[tuple[np.ndarray, dict]] = []
        self.actions: list[np.ndarray] = []

    def reset(self) -> None:
        self.ctrl.reset()

    def act(self, obs: np.ndarray, info: dict) -> np.ndarray:
        a = self.ctrl.act(obs, info)
        self.observations.append((obs.copy(), dict(info)))
        self.actions.append(a.copy())
        return a


def _rollout(ctrl: LearnedController, env: gym.Env, steps: int) -> tuple[list, list]:
    recorder = _Recorder(ctrl)
    run_episode(env, recorder, seed=5, steps=steps)
    return recorder.observations, recorder.actions


def test_shipped_policy_acts_deterministically(env: gym.Env) -> None:
    ctrl = make_controller("ppo", env)
    observations, actions = _rollout(ctrl, env, 80)
    acts = np.array(actions)
    assert acts.shape == (80, 1) and acts.dtype == np.float32
    assert np.isfinite(acts).all() and (np.abs(acts) <= 1.0).all()
    # Same observation sequence -> same actions, after reset() cleared the memory.
    ctrl.reset()
    replay = np.array([ctrl.act(o, i) for o, i in observations])
    np.testing.assert_array_equal(replay, acts)
    # reset() clears the memory: the first action equals a fresh controller's.
    fresh = make_controller("ppo", env)
    o0, i0 = observations[0]
    ctrl.reset()
    np.testing.assert_array_equal(ctrl.act(o0, i0), fresh.act(o0, i0))


def test_fast_ppo_path_equals_sb3_predict(env: gym.Env) -> None:
    ctrl = make_controller("ppo", env, backend="torch")
    assert ctrl.algo == "ppo"
    rng = np.random.default_rng(0)
    size = ctrl.model.observation_space.shape[0]
    # Normalised observations as the policy sees them, beyond the clip range too (clipped
    # actions must agree as well).
    batch = rng.normal(0.0, 3.0, size=(200, size)).astype(np.float32)
    for row in batch:
        expected, _ = ctrl.model.predict(row[None, :], deterministic=True)
        np.testing.assert_array_equal(ctrl._ppo_action(row[None, :]), expected)


def test_memory_is_cleared_by_reset() -> None:
    layout = ObsLayout("sensor", 6, 3, False)
    history = ObservationHistory(layout)
    first = history.push(np.arange(6, dtype=np.float32), 0.0)
    np.testing.assert_array_equal(first, np.tile(np.arange(6), 3))
    second = history.push(np.ones(6, dtype=np.float32), 0.0)
    np.testing.assert_array_equal(second[-6:], np.ones(6))
    np.testing.assert_array_equal(second[:6], np.arange(6))
    history.reset()
    again = history.push(np.arange(6, dtype=np.float32), 0.0)
    np.testing.assert_array_equal(again, first)


@pytest.mark.parametrize("name", sorted(SHIPPED_POLICIES))
def test_shipped_policy_keeps_the_ball_for_10_s_of_the_square_test(name: str) -> None:
    result = training.evaluate_controller(
        make_controller_rebinding(name), training.EvalCase("square", "square", 1, seconds=10.0)
    )
    assert not result.lost
    assert result.seconds == pytest.approx(10.0)
    assert result.mean_abs_error < 0.1


def test_residual_policy_lands_the_square_steps_within_the_target() -> None:
    """The target on the square test of Côrte Real (2021) (reset seed 1, the evaluation's): the
    first three 350 mm steps (at 10, 20 and 30 s) settle within 2 % in 1.5 s (measured 1.30,
    1.32 and 1.42 s; all five: 1.29-1.42 s) and over the 35 s the mean |e| is at least 25 %
    below the PD's."""
    scenario = training.EvalCase("square", "square", 1, seconds=35.0)
    ppo = training.evaluate_controller(make_controller_rebinding("ppo_residual"), scenario)
    pd = training.evaluate_controller(
        evaluation.Rebinding(lambda e: make_controller("pd", e)), scenario
    )
    assert not ppo.lost and not pd.lost
    big = [st for st in ppo.steps if abs(st["size"]) > 0.3]
    assert len(big) == 3
    for st in big:
        assert st["settling_time"] is not None and st["settling_time"] <= 1.5, st
    assert ppo.mean_abs_error <= 0.75 * pd.mean_abs_error


def make_controller_rebinding(name: str) -> evaluation.Rebinding:
    return evaluation.Rebinding(lambda e: make_controller(name, e))


def test_controller_accepts_path_keyword(env: gym.Env, shipped: Path) -> None:
    ctrl = make_controller("ppo", env, path=shipped)
    assert ctrl.path == shipped
    ctrl2 = make_controller(str(shipped), env)
    obs, info = env.reset(seed=2)
    np.testing.assert_array_equal(ctrl.act(obs, info), ctrl2.act(obs, info))


# --- bad input -----------------------------------------------------------------------------


def test_missing_checkpoint_is_named(env: gym.Env, tmp_path: Path) -> None:
    missing = tmp_path / "no_such_policy.zip"
    with pytest.raises(FileNotFoundError, match="no_such_policy.zip"):
        make_controller(str(missing), env)


def test_missing_card_is_named(env: gym.Env, shipped: Path, tmp_path: Path) -> None:
    lone = tmp_path / "lonely.zip"
    shutil.copy(shipped, lone)
    with pytest.raises(FileNotFoundError, match="lonely.json"):
        make_controller("ppo", env, path=lone)


def test_corrupt_checkpoint_is_named(env: gym.Env, shipped: Path, tmp_path: Path) -> None:
    bad = tmp_path / "broken.zip"
    bad.write_bytes(b"this is not a zip file" * 10)
    shutil.copy(shipped.with_suffix(".json"), tmp_path / "broken.json")
    with pytest.raises(ValueError, match="broken.zip.*corrupt"):
        make_controller(str(bad), env)
    # A truncated real checkpoint, too.
    cut = tmp_path / "cut.zip"
    cut.write_bytes(shipped.read_bytes()[: shipped.stat().st_size // 2])
    shutil.copy(shipped.with_suffix(".json"), tmp_path / "cut.json")
    with pytest.raises(ValueError, match="cut.zip"):
        make_controller(str(cut), env)
    # And a card that is not JSON.
    (tmp_path / "garbled.json").write_text("{not json")
    shutil.copy(shipped, tmp_path / "garbled.zip")
    with pytest.raises(ValueError, match="garbled.json"):
        make_controller(str(tmp_path / "garbled.zip"), env)


def test_other_obs_mode_is_refused(shipped: Path) -> None:
    e = gym.make("BallBeam-v0", obs_mode="state")
    with pytest.raises(ValueError, match=r"another observation layout.*'sensor'.*'state'"):
        make_controller(str(shipped), e)
    e.close()


def test_other_stack_size_is_refused(env: gym.Env, shipped: Path, tmp_path: Path) -> None:
    card = json.loads(shipped.with_suffix(".json").read_text())
    n_stack = card["layout"]["n_stack"]
    # A card claiming another stack size than the model was trained with.
    extra = 2 * ObsLayout.from_dict(card["layout"]).frame_dim
    card["layout"]["n_stack"] = n_stack + 2
    card["normalization"]["obs_mean"] += [0.0] * extra
    card["normalization"]["obs_var"] += [1.0] * extra
    shutil.copy(shipped, tmp_path / "restacked.zip")
    (tmp_path / "restacked.json").write_text(json.dumps(card))
    with pytest.raises(ValueError, match=f"restacked.zip.*n_stack={n_stack + 2}"):
        make_controller(str(tmp_path / "restacked.zip"), env)
    # A caller expecting another stack size.
    with pytest.raises(ValueError, match=f"n_stack={n_stack}"):
        make_controller(str(shipped), env, n_stack=n_stack + 1)


def test_unknown_card_format_is_refused(env: gym.Env, shipped: Path, tmp_path: Path) -> None:
    card = json.loads(shipped.with_suffix(".json").read_text())
    card["format"] = "something-else/9"
    shutil.copy(shipped, tmp_path / "alien.zip")
    (tmp_path / "alien.json").write_text(json.dumps(card))
    with pytest.raises(ValueError, match="alien.json.*something-else/9"):
        make_controller(str(tmp_path / "alien.zip"), env)


def test_an_unknown_residual_base_is_refused_naming_the_choices() -> None:
    with pytest.raises(ValueError, match="base='mpc'.*'pd', 'lqr_bench', 'lqr_fast'"):
        ObsLayout("sensor", 6, 3, False, base="mpc", residual_scale=0.5)


def test_env_kwargs_take_the_randomization_as_a_mapping() -> None:
    # The yml (or --set env_kwargs.randomization.recalibrate_sensors=false) can describe the
    # randomised benches, e.g. miscalibrated ones.
    kwargs = envs.env_kwargs(
        {"randomize": True, "randomization": {"recalibrate_sensors": False, "deadband_us": [7, 9]}}
    )
    r = kwargs["randomization"]
    assert isinstance(r, Randomization)
    assert r.recalibrate_sensors is False and r.deadband_us == (7, 9)
    assert r.backlash_deg == Randomization().backlash_deg  # the rest keeps its defaults
    env = gym.make("BallBeam-v0", **kwargs)
    _, info = env.reset(seed=4)
    assert info["randomization"]["recalibrate_sensors"] is False
    assert 7 <= info["randomization"]["deadband_us"] <= 9
    env.close()
    with pytest.raises(ValueError, match="unknown field.*'gain'"):
        envs.env_kwargs({"randomization": {"gain": 1.0}})


def test_the_callback_selects_on_randomised_benches_apart_from_the_held_out_ones() -> None:
    scenarios = training.selection_cases(3)
    assert scenarios[:3] == training.EVAL_CASES
    randomized = scenarios[3:]
    assert len(randomized) == 9 and all(s.randomize for s in randomized)
    seeds = {s.seed for s in randomized}
    assert seeds == {500, 501, 502}
    # train/evaluate.py's held-out benches (reset seeds 1000-1019, 2000-2019) are never used.
    assert not seeds & set(range(1000, 1020)) and not seeds & set(range(2000, 2020))
    assert training.selection_cases(0) == training.EVAL_CASES
    with pytest.raises(ValueError, match="eval_randomized=-1"):
        training.selection_cases(-1)


def test_the_score_weighs_settling_by_eval_settle_weight() -> None:
    """score = mean(mean|e| / reference) + lost balls + w · mean(excess of the 2 % settling time
    over 1.5 s, as a fraction of the 5 s window; unsettled counts 5 s)."""

    def result(name: str, mae: float, settling: list[float | None], lost: bool = False):
        steps = [{"t0": 0.0, "size": 0.35, "settling_time": ts} for ts in settling]
        return training.EpisodeResult(
            scenario=name, seed=1, randomize=False, seconds=60.0, lost=lost, termination=None,
            mean_abs_error=mae, rms_error=mae, effort_deg=0.0, steps=steps,
        )  # fmt: skip

    reference = {"square": 0.04, "sine": 0.08}
    results = [result("square", 0.02, [1.0, 2.5, None]), result("sine", 0.04, [], lost=True)]
    ratios = (0.02 / 0.04 + 0.04 / 0.08) / 2
    excess = (0.0 + 1.0 / 5.0 + 3.5 / 5.0) / 3  # 1.0 s settles in time; None counts 5 s
    assert evaluation.score(results, reference) == pytest.approx(ratios + 1 + 0.5 * excess)
    assert evaluation.score(results, reference, 2.0) == pytest.approx(ratios + 1 + 2.0 * excess)
    assert evaluation.DEFAULT_SETTLE_WEIGHT == 0.5
    # eval_settle_scope="nominal": a randomised episode's steps do not count toward settling.
    randomised = dataclasses.replace(result("square", 0.02, [None, None]), randomize=True)
    reference_r = {**reference}
    both = [*results, randomised]
    ratios_r = (0.02 / 0.04 + 0.04 / 0.08 + 0.02 / 0.04) / 3
    excess_all = (0.0 + 1.0 / 5.0 + 3.5 / 5.0 + 3.5 / 5.0 + 3.5 / 5.0) / 5
    assert evaluation.score(both, reference_r, 2.0) == pytest.approx(
        ratios_r + 1 + 2.0 * excess_all
    )
    assert evaluation.score(both, reference_r, 2.0, "nominal") == pytest.approx(
        ratios_r + 1 + 2.0 * excess
    )
    with pytest.raises(ValueError, match="eval_settle_scope"):
        evaluation.score(results, reference, 2.0, "square")


def test_evaluate_takes_a_residual_base_by_name(tmp_path: Path) -> None:
    """``train/evaluate.py --controllers lqr_fast``: the base controllers by their layout names."""
    env = gym.make("BallBeam-v0")
    ctrl = compare.controller_factory("lqr_fast")(env)
    assert (ctrl.method, ctrl.tuning) == ("lqr", "fast") and ctrl.K_ref is not None
    out = tmp_path / "eval.json"
    args = ["--controllers", "lqr_fast,pd", "--scenarios", "square", "--seconds", "1"]
    assert training.evaluate_main([*args, "--json", str(out)]) == 0
    data = json.loads(out.read_text())
    assert set(data) == {"lqr_fast", "pd"}
    assert data["lqr_fast"][0]["seconds"] == pytest.approx(1.0)
    env.close()
