"""The PPO actor in NumPy: torch's actions, without torch, reading nothing but tensors."""

from __future__ import annotations

import io
import pickle
import re
import subprocess
import sys
import zipfile
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

import ballbeam_env  # noqa: F401
from ballbeam_env.rollout import run_episode
from controllers import make_controller
from controllers.numpy_policy import NumpyActor, read_state_dict
from controllers.ppo import SHIPPED_POLICIES, default_policy_path

SHIPPED = default_policy_path()


@pytest.mark.parametrize("name", sorted(SHIPPED_POLICIES))
def test_actions_equal_torchs_within_float32_rounding(name: str) -> None:
    pytest.importorskip("stable_baselines3")  # the reference: only with the training extra
    import torch
    from stable_baselines3 import PPO

    path = default_policy_path(name)
    model = PPO.load(str(path), device="cpu", custom_objects={"lr_schedule": lambda _: 0.0})
    actor = NumpyActor(path)
    # Inputs as normalised observations are, and beyond their clip.
    x = np.random.default_rng(0).normal(0.0, 3.0, size=(2000, actor.input_size)).astype(np.float32)
    with torch.inference_mode():
        expected = model.policy._predict(torch.as_tensor(x), deterministic=True).numpy()
    expected = np.clip(expected, -1.0, 1.0)
    got = actor(x)
    assert got.shape == expected.shape == (2000, 1)
    np.testing.assert_allclose(got, expected, rtol=0.0, atol=1e-6)
    # The clip to the action space, as predict's: a head pushed past +1 gives exactly +1.
    w, b = actor.head
    actor.head = (w, b + np.float32(10.0))
    np.testing.assert_array_equal(actor(x[:10]), np.ones((10, 1), dtype=np.float32))


def test_a_plain_policy_of_the_unos_size_acts_as_torchs(tmp_path: Path) -> None:
    """A plain policy (no base controller): actor 96-32-32-1 beside a wider critic, freshly
    initialised, as PPO trains it; the NumPy actor reads the actor's layers only."""
    pytest.importorskip("stable_baselines3")
    import torch
    from stable_baselines3 import PPO

    class Stack(gym.Env):  # only the spaces matter: 16 frames of the 6-value sensor observation
        observation_space = gym.spaces.Box(-np.inf, np.inf, (96,), np.float32)
        action_space = gym.spaces.Box(-1.0, 1.0, (1,), np.float32)

    arch = {"net_arch": {"pi": [32, 32], "vf": [128, 128]}, "activation_fn": torch.nn.Tanh}
    model = PPO("MlpPolicy", Stack(), policy_kwargs=arch, seed=3, device="cpu")
    model.save(tmp_path / "plain.zip")
    actor = NumpyActor(tmp_path / "plain.zip")
    assert actor.input_size == 96
    assert actor.multiply_adds == 96 * 32 + 32 * 32 + 32  # 4128: the Uno's budget is ~8000
    x = np.random.default_rng(1).normal(0.0, 3.0, size=(500, 96)).astype(np.float32)
    with torch.inference_mode():
        expected = model.policy._predict(torch.as_tensor(x), deterministic=True).numpy()
    np.testing.assert_allclose(actor(x), np.clip(expected, -1.0, 1.0), rtol=0.0, atol=1e-6)


def test_an_episode_scores_as_the_torch_path_does() -> None:
    pytest.importorskip("stable_baselines3")
    runs = {}
    for backend in ("numpy", "torch"):
        env = gym.make("BallBeam-v0", reference="square", max_episode_steps=750)
        runs[backend] = run_episode(env, make_controller("ppo", env, backend=backend), seed=1)
        env.close()
    a, b = runs["numpy"], runs["torch"]
    assert a.steps == b.steps == 750
    # The actions differ at most by float32 rounding, which may move a pulse by a tick where
    # an action lands on a quantisation boundary: the scores agree within 1 %.
    assert np.max(np.abs(a["action"][:50] - b["action"][:50])) < 1e-5
    err_a = np.mean(np.abs(a["x"] - a["x_ref"]))
    err_b = np.mean(np.abs(b["x"] - b["x_ref"]))
    assert err_a == pytest.approx(err_b, rel=0.01)


def test_the_shipped_policy_acts_without_torch(tmp_path: Path) -> None:
    # A fresh interpreter in which torch and stable-baselines3 cannot be imported.
    code = (
        "import sys\n"
        "class Block:\n"
        "    def find_spec(self, name, path=None, target=None):\n"
        "        if name.split('.')[0] in ('torch', 'stable_baselines3', 'sb3_contrib'):\n"
        "            raise ModuleNotFoundError(f'blocked: {name}')\n"
        "sys.meta_path.insert(0, Block())\n"
        "import gymnasium as gym, numpy as np, ballbeam_env\n"
        "from ballbeam_env.rollout import run_episode\n"
        "from controllers import make_controller\n"
        "env = gym.make('BallBeam-v0', reference='square', max_episode_steps=100)\n"
        "run = run_episode(env, make_controller('ppo', env), seed=0)\n"
        "assert run.steps == 100 and np.isfinite(run['action']).all()\n"
        "assert 'torch' not in sys.modules and 'stable_baselines3' not in sys.modules\n"
        "print('ok')\n"
    )
    out = subprocess.run(
        [sys.executable, "-c", code], cwd=tmp_path, capture_output=True, text=True, timeout=300
    )
    assert out.returncode == 0, out.stderr[-2000:]
    assert out.stdout.strip().endswith("ok")


@pytest.mark.parametrize(("name", "width"), [("ppo", 32), ("ppo_residual", 64)])
def test_the_weights_read_are_the_mlp_of_the_card(name: str, width: int) -> None:
    """The actor of each shipped card: `ppo` 96-32-32-1 (4 128 multiply-adds, the Uno's size),
    `ppo_residual` 112-64-64-1 (its frames carry the base's action too)."""
    path = default_policy_path(name)
    state = read_state_dict(path)
    actor = NumpyActor(path)
    assert actor.activation_name == "Tanh"
    assert [w.shape for w, _ in actor.layers] == [(width, actor.input_size), (width, width)]
    assert actor.head[0].shape == (1, width)
    np.testing.assert_array_equal(actor.layers[1][0], state["mlp_extractor.policy_net.2.weight"])
    assert actor.multiply_adds == width * actor.input_size + width * width + width
    if name == "ppo":
        assert actor.input_size == 96 and actor.multiply_adds == 4128


def _with_policy_pth(tmp_path: Path, data_pkl: bytes) -> Path:
    """A copy of the shipped zip whose policy.pth holds ``data_pkl``."""
    inner = io.BytesIO()
    with zipfile.ZipFile(inner, "w") as z:
        z.writestr("archive/data.pkl", data_pkl)
        z.writestr("archive/byteorder", "little")
    target = tmp_path / "evil.zip"
    with zipfile.ZipFile(SHIPPED) as src, zipfile.ZipFile(target, "w") as dst:
        for item in src.infolist():
            dst.writestr(
                item, inner.getvalue() if item.filename == "policy.pth" else src.read(item)
            )
    return target


class _Evil:
    def __reduce__(self):  # noqa: ANN204
        return (print, ("pwned",))


def test_nothing_but_tensors_is_unpickled(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    path = _with_policy_pth(tmp_path, pickle.dumps({"w": _Evil()}))
    # Named as the pickle names it (Ray's progress bars, when loaded, replace builtins.print).
    name = re.escape(f"{print.__module__}.{print.__qualname__}")
    with pytest.raises(ValueError, match=rf"evil.zip.*{name} is not part of a tensor"):
        read_state_dict(path)
    assert "pwned" not in capsys.readouterr().out


def test_a_corrupt_checkpoint_is_named(tmp_path: Path) -> None:
    broken = tmp_path / "broken.zip"
    broken.write_bytes(b"not a zip")
    with pytest.raises(ValueError, match="broken.zip.*corrupt"):
        NumpyActor(broken)
    with pytest.raises(ValueError, match="backend='jax'.*'numpy', 'torch'"):
        make_controller("ppo", gym.make("BallBeam-v0"), backend="jax")
