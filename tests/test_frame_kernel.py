"""The compiled frame (ballbeam_env.frame_kernel) is bit-identical to the Python it stands for."""

from __future__ import annotations

import warnings

import numpy as np
import pytest

from ballbeam_env.env import BallBeamEnv


def _run(env: BallBeamEnv, actions: np.ndarray) -> list:
    out = [env.reset(seed=5)]
    for a in actions:
        step = env.step(a)
        out.append(step)
        if step[2] or step[3]:
            out.append(env.reset())
    return out


def _same(a: object, b: object) -> None:
    if isinstance(a, dict):
        assert a.keys() == b.keys()
        for key in a:
            _same(a[key], b[key])
    elif isinstance(a, (tuple, list)):
        assert len(a) == len(b)
        for x, y in zip(a, b, strict=True):
            _same(x, y)
    elif isinstance(a, np.ndarray):
        np.testing.assert_array_equal(a, b)
        assert a.dtype == b.dtype
    else:
        assert a == b or (a != a and b != b), (a, b)  # NaN equals NaN here


@pytest.mark.parametrize("obs_mode", ["sensor", "adc", "state"])
@pytest.mark.parametrize("randomize", [False, True])
@pytest.mark.parametrize(
    ("servo", "sensor"), [("gs5515mg", "sharp"), ("ideal", "sharp"), ("gs5515mg", "ideal")]
)
def test_compiled_frame_equals_python(
    obs_mode: str, randomize: bool, servo: str, sensor: str
) -> None:
    kwargs = {"obs_mode": obs_mode, "randomize": randomize, "servo": servo, "sensor": sensor}
    compiled, python = BallBeamEnv(**kwargs), BallBeamEnv(**kwargs)
    assert compiled._compiled is not None
    python._compiled = None  # the Python path
    actions = np.random.default_rng(3).uniform(-1.3, 1.3, (250, 1)).astype(np.float32)
    _same(_run(compiled, actions), _run(python, actions))
    compiled.close()
    python.close()


@pytest.mark.parametrize("obs_mode", ["sensor", "adc"])
def test_a_step_whose_physics_resets_the_data_is_the_pythons(
    obs_mode: str, tmp_path: object, monkeypatch: pytest.MonkeyPatch
) -> None:
    """A diverging state makes MuJoCo warn and reset the data mid-frame (its time too): the
    whole compiled frame, which evaluates the reference before the physics at the frame's
    expected end, must notice and give the Python path's step (the reference at the data's
    own time)."""
    monkeypatch.chdir(tmp_path)  # MuJoCo logs its warning to ./MUJOCO_LOG.TXT
    kwargs = {"obs_mode": obs_mode, "reference": "sine"}
    compiled, python = BallBeamEnv(**kwargs), BallBeamEnv(**kwargs)
    python._compiled = None
    assert compiled._compiled.whole
    steps = []
    for env in (compiled, python):
        env.reset(seed=3)
        for _ in range(30):  # away from t = 0, where the reset data's time would restart
            env.step(np.array([0.2], np.float32))
        env.data.qvel[:] = 1e30
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            steps.append(env.step(np.array([0.2], np.float32)))
    _same(steps[0], steps[1])
    info = steps[0][4]
    assert steps[0][3] and info["truncation"] == "physics_warning"
    assert info["t"] == compiled.data.time < 0.6  # the data's own time, not the frame's end
    compiled.close()
    python.close()


def test_a_changed_timestep_is_followed_as_the_python_path_follows_it() -> None:
    """The whole compiled frame predicts the frame's end time from the timestep it knows; when
    the model's timestep (or the env's frame_skip) is changed mid-episode, its steps must still
    be the Python path's (the reference and ``info["t"]`` at the data's own time)."""
    kwargs = {"reference": "sine"}
    compiled, python = BallBeamEnv(**kwargs), BallBeamEnv(**kwargs)
    python._compiled = None
    runs = []
    for env in (compiled, python):
        env.reset(seed=4)
        steps = [env.step(np.array([0.3], np.float32)) for _ in range(5)]
        env.model.opt.timestep = 0.0015
        steps += [env.step(np.array([0.3], np.float32)) for _ in range(5)]
        env.frame_skip = 4  # and fewer substeps
        steps += [env.step(np.array([0.3], np.float32)) for _ in range(3)]
        runs.append(steps)
    _same(runs[0], runs[1])
    # The reset simulates one frame: 6 frames of 20 ms, 5 of 15 ms, then 3 of 6 ms.
    assert runs[0][-1][4]["t"] == pytest.approx(6 * 0.02 + 5 * 0.015 + 3 * 0.006)
    compiled.close()
    python.close()


def test_the_bb01_keeps_the_python_path() -> None:
    env = BallBeamEnv(preset="quanser")
    assert env._compiled is None
    env.close()
