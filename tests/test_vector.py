"""The native vector env: bit-identical to N single envs, autoreset modes, seeds, info, errors."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.vector import AutoresetMode

import ballbeam_env  # noqa: F401 - registers the envs
from ballbeam_env.vector import BallBeamVectorEnv, BatchedHistory

N = 3


def _actions(steps: int, n: int, seed: int = 0) -> np.ndarray:
    # Beyond ±1 now and then (clipped and counted), float32 as a policy gives them.
    return np.random.default_rng(seed).uniform(-1.2, 1.2, (steps, n, 1)).astype(np.float32)


def _assert_same_info(batched: dict, single: dict, i: int, path: str = "info") -> None:
    for key, value in single.items():
        assert key in batched and batched[f"_{key}"][i], f"{path}[{key!r}] missing for bench {i}"
        if isinstance(value, dict):
            _assert_same_info(batched[key], value, i, f"{path}[{key!r}]")
        elif isinstance(value, np.ndarray):
            np.testing.assert_array_equal(batched[key][i], value)
        else:
            assert batched[key][i] == value, f"{path}[{key!r}] of bench {i}"


def _compare(env_id: str, steps: int, workers: int, **kwargs: object) -> int:
    """Step a vector env and N gym.make envs side by side (NEXT_STEP autoreset); the number of
    episode ends seen."""
    vec = gym.make_vec(
        env_id, num_envs=N, vectorization_mode="vector_entry_point", workers=workers, **kwargs
    )
    singles = [gym.make(env_id, **kwargs) for _ in range(N)]
    assert isinstance(vec.unwrapped, BallBeamVectorEnv)
    obs, info = vec.reset(seed=11)
    for i, env in enumerate(singles):
        o, inf = env.reset(seed=11 + i)
        np.testing.assert_array_equal(obs[i], o)
        _assert_same_info(info, inf, i)
    ends = 0
    done = np.zeros(N, dtype=bool)
    for t, a in enumerate(_actions(steps, N)):
        obs, rewards, terminated, truncated, info = vec.step(a)
        for i, env in enumerate(singles):
            if done[i]:  # NEXT_STEP: this step reset the bench
                o, inf = env.reset()
                r, term, trunc = 0.0, False, False
            else:
                o, r, term, trunc, inf = env.step(a[i])
            assert obs.dtype == o.dtype
            np.testing.assert_array_equal(obs[i], o, err_msg=f"step {t}, bench {i}")
            assert (rewards[i], terminated[i], truncated[i]) == (r, term, trunc)
            _assert_same_info(info, inf, i)
        done = terminated | truncated
        ends += int(done.sum())
    vec.close()
    for env in singles:
        env.close()
    return ends


@pytest.mark.parametrize("obs_mode", ["sensor", "adc", "state"])
@pytest.mark.parametrize("randomize", [False, True])
def test_bit_identical_to_single_envs(obs_mode: str, randomize: bool) -> None:
    _compare("BallBeam-v0", 120, workers=2, obs_mode=obs_mode, randomize=randomize)


def test_bit_identical_through_episode_ends_and_time_limit() -> None:
    # A short time limit and a ball placed near the end: truncations and terminations, resets.
    ends = _compare("BallBeam-v0", 90, workers=2, max_episode_steps=25, reset_noise_scale=0.22)
    assert ends >= N * 3


@pytest.mark.parametrize("obs_mode", ["sensor", "adc", "state"])
def test_quanser_bit_identical(obs_mode: str) -> None:
    _compare("BallBeamQuanser-v0", 150, workers=2, obs_mode=obs_mode, randomize=True)


def test_one_worker_equals_two() -> None:
    runs = []
    for workers in (1, 2):
        vec = BallBeamVectorEnv(4, workers=workers, randomize=True)
        assert vec.workers.count == workers
        obs = [vec.reset(seed=3)[0]]
        for a in _actions(40, 4):
            obs.append(vec.step(a)[0])
        runs.append(np.array(obs))
        vec.close()
    np.testing.assert_array_equal(runs[0], runs[1])


def test_same_step_autoreset_gives_final_obs_and_reset_obs() -> None:
    kwargs = {"max_episode_steps": 5, "reset_noise_scale": 0.1}
    vec = BallBeamVectorEnv(2, autoreset_mode="SameStep", workers=1, **kwargs)
    single = [gym.make("BallBeam-v0", **kwargs) for _ in range(2)]
    vec.reset(seed=0)
    for i, env in enumerate(single):
        env.reset(seed=i)
    for step in range(12):
        a = np.full((2, 1), 0.3, dtype=np.float32)
        obs, _, terminated, truncated, info = vec.step(a)
        for i, env in enumerate(single):
            o, _, term, trunc, inf = env.step(a[i])
            if term or trunc:
                np.testing.assert_array_equal(info["final_obs"][i], o)
                assert info["final_info"]["x"][i] == inf["x"]
                o, inf = env.reset()
            np.testing.assert_array_equal(obs[i], o, err_msg=f"step {step}")
        assert truncated.all() == ((step + 1) % 5 == 0)
    vec.close()


def test_disabled_autoreset_needs_reset_mask() -> None:
    vec = BallBeamVectorEnv(2, autoreset_mode=AutoresetMode.DISABLED, max_episode_steps=2)
    vec.reset(seed=0)
    a = np.zeros((2, 1), dtype=np.float32)
    vec.step(a)
    _, _, _, truncated, _ = vec.step(a)
    assert truncated.all()
    with pytest.raises(ValueError, match="reset_mask"):
        vec.step(a)
    vec.reset(options={"reset_mask": np.array([True, True])})
    vec.step(a)
    vec.close()


def test_per_bench_seeds_and_randomisation() -> None:
    vec = BallBeamVectorEnv(3, randomize=True, workers=1)
    obs, info = vec.reset(seed=[5, 6, 5])
    masses = info["randomization"]["ball_mass"]
    assert masses[0] == masses[2] != masses[1]
    np.testing.assert_array_equal(obs[0], obs[2])
    vec.close()


def test_bad_arguments_are_refused() -> None:
    vec = BallBeamVectorEnv(2, workers=1)
    vec.reset(seed=0)
    with pytest.raises(ValueError, match="shape"):
        vec.step(np.zeros((3, 1)))
    with pytest.raises(ValueError, match=r"actions\[1\]"):
        vec.step(np.array([[0.0], [np.nan]]))
    with pytest.raises(ValueError, match="seed"):
        vec.reset(seed=[1])
    vec.close()
    with pytest.raises(ValueError, match="workers"):
        BallBeamVectorEnv(2, workers=0)
    with pytest.raises(ValueError, match="autoreset_mode"):
        BallBeamVectorEnv(2, autoreset_mode="sometimes")
    with pytest.raises(ValueError, match="num_envs"):
        BallBeamVectorEnv(0)


def test_batched_history_matches_the_deployed_history() -> None:
    from controllers.ppo import ObservationHistory, ObsLayout

    layout = ObsLayout("state", 5, 4, append_action=True)
    singles = [ObservationHistory(layout) for _ in range(3)]
    batched = BatchedHistory(3, 4, 5, append_action=True)
    rng = np.random.default_rng(1)
    for step in range(9):
        obs = rng.normal(size=(3, 5))
        last = rng.uniform(-1, 1, 3)
        restart = np.array([step == 0, step == 5, False])
        if restart.any():
            batched.reset(restart)
            for i in np.flatnonzero(restart):
                singles[i].reset()
        out = batched.push(obs, last)
        for i, h in enumerate(singles):
            np.testing.assert_array_equal(out[i], h.push(obs[i], float(last[i])))


def test_batch_info_off_keeps_each_bench_info() -> None:
    vec = BallBeamVectorEnv(2, workers=1, batch_info=False)
    _, info = vec.reset(seed=0)
    assert info == {} and all(isinstance(d, dict) and "x" in d for d in vec.bench_infos)
    _, _, _, _, info = vec.step(np.zeros((2, 1), dtype=np.float32))
    assert info == {} and [round(d["t"], 9) for d in vec.bench_infos] == [0.04, 0.04]
    vec.close()


def test_bit_identical_over_long_episodes_with_faults_and_outside_resets() -> None:
    # A feedback law keeps the balls on the beam for hundreds of steps: the sensors' histories
    # wrap and their random draws run out and are drawn again within an episode; a sensor
    # fault is injected mid-episode and a bench is reset from outside the vector env.
    kwargs = {
        "obs_mode": "state",
        "reference": "constant",
        "randomize": True,
        "reset_noise_scale": 0.05,
    }
    vec = BallBeamVectorEnv(2, workers=2, **kwargs)
    singles = [gym.make("BallBeam-v0", **kwargs) for _ in range(2)]
    obs, _ = vec.reset(seed=0)
    for i, env in enumerate(singles):
        np.testing.assert_array_equal(obs[i], env.reset(seed=i)[0])
    ends = 0
    for t in range(520):
        if t == 200:
            for env in (vec.envs[1], singles[1].unwrapped):
                env.inject_sensor_fault("left", "obstructed", distance_mm=80.0)
        if t == 300:
            obs[0] = vec.envs[0].reset(seed=9)[0]
            np.testing.assert_array_equal(obs[0], singles[0].reset(seed=9)[0])
        a = np.clip(-(4.0 * (obs[:, 0] - obs[:, 4]) + 1.5 * obs[:, 1]), -1, 1)
        a = a.astype(np.float32)[:, None]
        obs, rewards, terminated, truncated, info = vec.step(a)
        for i, env in enumerate(singles):
            o, r, term, trunc, inf = env.step(a[i])
            np.testing.assert_array_equal(obs[i], o, err_msg=f"step {t}, bench {i}")
            assert (rewards[i], terminated[i], truncated[i]) == (r, term, trunc)
            _assert_same_info(info, inf, i)
            ends += int(term or trunc)
            if term or trunc:  # NEXT_STEP resets the bench in the next step: stop comparing it
                break
        if ends:
            break
    assert t == 519, f"an episode ended at step {t}: the law must hold the balls"
    vec.close()
    for env in singles:
        env.close()


def _side_by_side(n: int, seed: int) -> tuple[BallBeamVectorEnv, list[gym.Env]]:
    """A vector env of ``n`` benches on the sine reference and ``n`` single envs, reset alike."""
    vec = BallBeamVectorEnv(n, workers=1, reference="sine")
    singles = [gym.make("BallBeam-v0", reference="sine") for _ in range(n)]
    vec.reset(seed=seed)
    for i, env in enumerate(singles):
        env.reset(seed=seed + i)
    return vec, singles


def _step_both(
    vec: BallBeamVectorEnv, singles: list[gym.Env], a: np.ndarray
) -> tuple[np.ndarray, dict]:
    """One step of both, the same for every bench; (truncated, the batched info)."""
    obs, rewards, terminated, truncated, info = vec.step(a)
    for i, env in enumerate(singles):
        o, r, term, trunc, inf = env.step(a[i])
        np.testing.assert_array_equal(obs[i], o)
        assert (rewards[i], terminated[i], truncated[i]) == (r, term, trunc)
        _assert_same_info(info, inf, i)
    return truncated, info


def _close(vec: BallBeamVectorEnv, singles: list[gym.Env]) -> None:
    vec.close()
    for env in singles:
        env.close()


def test_a_bench_whose_physics_resets_its_data_is_the_single_envs(
    tmp_path: object, monkeypatch: pytest.MonkeyPatch
) -> None:
    """One bench's state diverges: MuJoCo warns and resets its data mid-frame. The batched frame
    evaluates the references before the physics; that bench's step must still be the single
    env's (the reference at the data's own time), and the others' untouched."""
    import warnings

    monkeypatch.chdir(tmp_path)  # MuJoCo logs its warning to ./MUJOCO_LOG.TXT
    vec, singles = _side_by_side(3, seed=5)
    a = np.full((3, 1), 0.2, np.float32)
    for _ in range(30):
        _step_both(vec, singles, a)
    vec.envs[1].data.qvel[:] = 1e30
    singles[1].unwrapped.data.qvel[:] = 1e30
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        truncated, info = _step_both(vec, singles, a)
    assert truncated.tolist() == [False, True, False]
    assert info["truncation"][1] == "physics_warning"
    _close(vec, singles)


def test_a_bench_whose_timestep_changes_is_the_single_envs() -> None:
    """The batched frame predicts each frame's end time from the timestep it knows; a bench
    whose model gets a new timestep mid-episode must still step as the single env does."""
    vec, singles = _side_by_side(2, seed=6)
    a = np.full((2, 1), 0.3, np.float32)
    for step in range(10):
        if step == 4:
            vec.envs[0].model.opt.timestep = 0.0015
            singles[0].unwrapped.model.opt.timestep = 0.0015
        _, info = _step_both(vec, singles, a)
    assert info["t"][0] < info["t"][1]  # bench 0's frames are shorter now
    # Each bench keeps its step's reference, as the single env does (render draws it).
    assert [env._x_ref for env in vec.envs] == info["x_ref"].tolist()
    assert [env.unwrapped._x_ref for env in singles] == info["x_ref"].tolist()
    vec.envs[1].frame_skip = 5
    with pytest.raises(ValueError, match="frame_skip"):
        vec.step(a)
    _close(vec, singles)
