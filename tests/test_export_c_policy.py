"""``ballbeam export-c`` of a plain learned policy: the network in integers on the Uno.

The policies are written here, in the card format a training run writes (a stable-baselines3
``PPO`` zip whose ``policy.pth`` holds the actor's tensors, the JSON card beside it), with
random weights and ``VecNormalize``-like statistics: 16 stacked frames of the 6-value sensor
observation, the actor 96-32-32-1 tanh, the architecture of the shipped plain policy. The C
is checked against the Python controller that ``make_controller`` builds from the same file,
and on the AVR with avr-size and simavr; so is the shipped ``ppo``, on its own episode.
"""

from __future__ import annotations

import json
import struct
import subprocess
import sys
import zipfile
from pathlib import Path

import numpy as np
import pytest
from test_export_c import (
    CYCLE_BUDGET,
    FLASH_BUDGET,
    RAM_BUDGET,
    _avr_equals_host,
    _avr_size,
    _frames,
    _replay,
    _simavr,
    _tools,
)

import ballbeam_env  # noqa: F401
from ballbeam_apps.export_c import export_c
from controllers.ppo import POLICY_FORMAT, ObsLayout

ACTION_TOLERANCE = 0.01
"""|Δa| allowed between the C and the Python policy on the same observations: 4 Timer1 ticks
(0.0025 each), 0.5 % of the action's range. Its sources are the int8 weights after the first
layer (a row's step is 1/254 of its largest weight), the Q7 activations (±1/254) and the tanh
table (steps of 1/128 of the pre-activation); the first layer's int16 weights add ~1e-4.
Measured worst over an episode: 0.0083 for the shipped ``ppo`` on its own square episode (0.0054 and
0.0062 for earlier trained policies of its shape),
0.0039 for the random network here, 0.0078 for the cancelling one (int8 first-layer weights:
0.044, 0.0041, 0.022)."""

GAIN_TOLERANCE = 0.01
"""The least-squares slope of the C's action error against the Python's action, allowed: a
change of the policy's gain. int8 first-layer weights that cancel over the frames gave 5 % on
the shipped ``ppo`` (its square score 18 % worse) and 3 % on the cancelling network here; the
int16 weights give 0.2-0.6 %."""


# --- a policy file without torch: torch's zip-of-pickle format, written by hand --------------


def _pickle_state(tensors: dict[str, np.ndarray]) -> bytes:
    """``data.pkl`` of a torch state dict (protocol 2) of float32 tensors, storages "0".."."""

    def text(s: str) -> bytes:
        raw = s.encode()
        return b"X" + struct.pack("<I", len(raw)) + raw

    def ints(values: tuple[int, ...]) -> bytes:
        return b"(" + b"".join(b"J" + struct.pack("<i", v) for v in values) + b"t"

    ordered_dict = b"ccollections\nOrderedDict\n)R"
    out = bytearray(b"\x80\x02" + ordered_dict)
    for i, (name, arr) in enumerate(tensors.items()):
        strides = tuple(s // arr.itemsize for s in arr.strides)
        out += text(name) + b"ctorch._utils\n_rebuild_tensor_v2\n("
        out += b"(" + text("storage") + b"ctorch\nFloatStorage\n" + text(str(i)) + text("cpu")
        out += b"J" + struct.pack("<i", arr.size) + b"tQ"
        out += b"J" + struct.pack("<i", 0) + ints(arr.shape) + ints(strides)
        out += b"\x89" + ordered_dict + b"tRs"
    return bytes(out + b".")


def write_policy(
    path: Path,
    layers: list[tuple[np.ndarray, np.ndarray]],
    head: tuple[np.ndarray, np.ndarray],
    layout: ObsLayout,
    mean: np.ndarray,
    var: np.ndarray,
    clip: float = 10.0,
) -> Path:
    """A PPO ``MlpPolicy`` zip (tanh actor ``layers`` and ``head``) and its card at ``path``."""
    tensors: dict[str, np.ndarray] = {}
    for i, (w, b) in enumerate(layers):
        tensors[f"mlp_extractor.policy_net.{2 * i}.weight"] = np.ascontiguousarray(w, "<f4")
        tensors[f"mlp_extractor.policy_net.{2 * i}.bias"] = np.ascontiguousarray(b, "<f4")
    tensors["action_net.weight"] = np.ascontiguousarray(head[0], "<f4")
    tensors["action_net.bias"] = np.ascontiguousarray(head[1], "<f4")
    inner = path.with_suffix(".pth.tmp")
    with zipfile.ZipFile(inner, "w") as z:
        z.writestr("archive/data.pkl", _pickle_state(tensors))
        z.writestr("archive/byteorder", "little")
        for i, arr in enumerate(tensors.values()):
            z.writestr(f"archive/data/{i}", arr.tobytes())
    data = {"action_space": {"low": [-1.0], "high": [1.0]}, "use_sde": False}
    with zipfile.ZipFile(path, "w") as z:
        z.writestr("data", json.dumps(data))
        z.write(inner, "policy.pth")
    inner.unlink()
    norm = {"norm_obs": True, "obs_mean": list(map(float, mean)),
            "obs_var": list(map(float, var)), "clip_obs": clip, "epsilon": 1e-8}  # fmt: skip
    card = {"format": POLICY_FORMAT, "algo": "ppo", "env_id": "BallBeam-v0",
            "layout": layout.to_dict(), "normalization": norm}  # fmt: skip
    path.with_suffix(".json").write_text(json.dumps(card), encoding="utf-8")
    return path


def random_policy(
    path: Path,
    seed: int = 1,
    base: str | None = None,
    residual_scale: float = 0.0,
    cancelling: float = 0.0,
) -> Path:
    """A random tanh actor [32, 32] on 16 stacked sensor observations (with, for a residual
    policy, the base's action as a 7th value a frame), statistics like a trained policy's
    (the validity flag's variance ~1e-6, as a run on valid readings gives). ``cancelling``
    adds to the first layer weights ``cancelling`` times larger whose sum over a value's 16
    frames is zero, as a trained policy's may be: on nearly equal frames they cancel."""
    rng = np.random.default_rng(seed)
    layout = ObsLayout("sensor", 6, 16, append_action=False, base=base,
                       residual_scale=residual_scale)  # fmt: skip
    frame_mean = [0.264, 0.264, 0.0006, 1.0, 0.0005, -0.0003, 0.0][: layout.frame_dim]
    frame_std = [0.063, 0.063, 0.092, 1e-3, 0.1, 0.19, 0.3][: layout.frame_dim]
    drift = 1.0 + 0.02 * rng.standard_normal((layout.n_stack, layout.frame_dim))
    mean = np.tile(frame_mean, layout.n_stack)
    std = np.tile(frame_std, layout.n_stack) * drift.reshape(-1)
    layers, n_in = [], layout.size
    for n_out in (32, 32):
        w = rng.normal(0.0, 1.0 / np.sqrt(n_in), (n_out, n_in))
        if not layers and cancelling:
            shape = (n_out, layout.n_stack, layout.frame_dim)
            z = rng.normal(0.0, cancelling / np.sqrt(n_in), shape)
            w += (z - z.mean(axis=1, keepdims=True)).reshape(n_out, n_in)
        layers.append((w, rng.normal(0.0, 0.1, n_out)))
        n_in = n_out
    head = (rng.normal(0.0, 0.5 / np.sqrt(n_in), (1, n_in)), np.array([0.02]))
    return write_policy(path, layers, head, layout, mean, std**2)


# --- the tests -----------------------------------------------------------------------------


@pytest.fixture(scope="module")
def plain(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path]:
    """A random plain policy file and its export (by the command line, from a neutral cwd)."""
    _tools()
    root = tmp_path_factory.mktemp("plain")
    policy = random_policy(root / "plain.zip")
    run = subprocess.run(
        [sys.executable, "-m", "ballbeam_apps.cli", "export-c", "--controller", str(policy),
         "--out", "c"],
        cwd=root, capture_output=True, text=True, check=True,
    )  # fmt: skip
    assert "make -C c host" in run.stdout
    return policy, root / "c"


def _assert_acts_as_python(policy: str, folder: Path, controller: str = "lqr_fast") -> None:
    """Over a whole episode of observations (``controller``'s on the square test) the C
    policy's actions are the Python policy's within the tolerance, with its gain."""
    subprocess.run(["make", "-C", str(folder), "host"], check=True, capture_output=True)
    frames = _frames(controller)
    assert len(frames) == 1500
    recorded = np.array([a for _, _, a in frames])
    python = _replay(policy, frames) + recorded
    c = _replay(f"c:{folder}", frames) + recorded
    assert np.ptp(python) > 0.5  # the policy's actions span the range: a real check
    assert np.max(np.abs(c - python)) <= ACTION_TOLERANCE
    assert abs(np.polyfit(python, c - python, 1)[0]) <= GAIN_TOLERANCE


def test_plain_policy_acts_as_the_python_within_its_quantisation(plain):
    """lqr_fast's observations keep the ball on the beam whatever the random policy does."""
    policy, folder = plain
    card = json.loads((folder / "controller.json").read_text())
    assert card["parts"] == ["mlp"]
    assert card["mlp"]["layers"] == [32, 32, 1]
    _assert_acts_as_python(str(policy), folder)


def test_cancelling_first_layer_keeps_its_gain(tmp_path):
    """First-layer weights 8 times larger whose sums over a value's frames are zero: on the
    nearly equal frames they cancel, and per-row int8 rounding of them changed the network's
    gain by 3 % (|Δa| 0.022); the int16 first layer keeps both within tolerance."""
    _tools()
    policy = random_policy(tmp_path / "cancelling.zip", cancelling=8.0)
    _assert_acts_as_python(str(policy), export_c(str(policy), tmp_path / "c"))


def test_shipped_ppo_acts_as_the_python_within_its_quantisation(tmp_path):
    """The shipped policy on its own square episode (its first-layer weights cancel over the
    frames: ~25 % of their absolute sum is left)."""
    _tools()
    _assert_acts_as_python("ppo", export_c("ppo", tmp_path / "c"), controller="ppo")


def test_plain_policy_fits_the_uno(plain, tmp_path):
    """The whole firmware with the network: flash, RAM, the cycle budget in simavr, and the
    AVR's assembly dot products compute what the host's C does."""
    _, folder = plain
    subprocess.run(["make", "-C", str(folder), "avr"], check=True, capture_output=True)
    size = _avr_size(folder / "build" / "controller.elf")
    assert size[".text"] + size[".data"] <= FLASH_BUDGET
    assert size[".data"] + size[".bss"] <= RAM_BUDGET
    worst, _, actions = _simavr(folder)
    assert worst <= CYCLE_BUDGET
    _avr_equals_host(folder, tmp_path, actions)


def test_residual_policy_is_refused_with_what_does_not_fit(tmp_path):
    policy = random_policy(tmp_path / "residual.zip", base="lqr_fast", residual_scale=0.05)
    with pytest.raises(ValueError, match="does not fit the ATmega328P.*cycles.*RAM"):
        export_c(str(policy), tmp_path / "refused")
    assert not (tmp_path / "refused").exists()


def test_residual_policy_over_budget_host_library_within_its_quantisation(tmp_path):
    """``--over-budget`` writes it anyway (the host library): with lqr_fast in binary64 (exact)
    the residual's network moves the action by ≤ 0.05 × ACTION_TOLERANCE."""
    _tools()
    policy = random_policy(tmp_path / "residual.zip", base="lqr_fast", residual_scale=0.05)
    folder = export_c(str(policy), tmp_path / "c", over_budget=True)
    subprocess.run(
        ["make", "-C", str(folder), "host", "REAL=double"], check=True, capture_output=True
    )
    frames = _frames(str(policy))
    assert len(frames) == 1500
    assert np.max(np.abs(_replay(f"c:{folder}", frames))) <= 0.05 * ACTION_TOLERANCE
