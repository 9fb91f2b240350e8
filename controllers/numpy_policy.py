"""A stable-baselines3 PPO actor evaluated in NumPy: learned policies without torch.

The benchmark only *evaluates* small MLPs, so it should not need torch (a large install) to
score the shipped policy. :func:`read_state_dict` reads the weights that ``PPO.save`` wrote
(``policy.pth`` inside the model's zip, torch's own zip-of-pickle format) with a restricted
unpickler that builds NumPy arrays and accepts nothing but tensors and ordered dicts;
:class:`NumpyActor` runs the deterministic action of SB3's ``MlpPolicy``:

    h₀ = x,  hᵢ = σ(Wᵢ hᵢ₋₁ + bᵢ),  a = clip(W_a h_n + b_a, low, high)

in float32 as torch does (σ the policy's activation, ``tanh`` by default). The actions equal
torch's within float32 rounding (tested to 1e-6).
"""

from __future__ import annotations

import io
import json
import pickle
import re
import zipfile
from collections import OrderedDict
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

__all__ = ["NumpyActor", "read_state_dict"]

_DTYPES = {
    "FloatStorage": np.float32,
    "DoubleStorage": np.float64,
    "HalfStorage": np.float16,
    "LongStorage": np.int64,
    "IntStorage": np.int32,
    "BoolStorage": np.bool_,
}
_ACTIVATIONS: dict[str, Callable[[np.ndarray], np.ndarray]] = {
    "Tanh": np.tanh,
    "ReLU": lambda h: np.maximum(h, np.float32(0.0)),
}


class _StorageType:
    def __init__(self, name: str) -> None:
        self.dtype = np.dtype(_DTYPES[name])


def _rebuild_tensor(
    storage: np.ndarray,
    offset: int,
    size: tuple[int, ...],
    stride: tuple[int, ...],
    *_: Any,
) -> np.ndarray:
    item = storage.itemsize
    view = np.lib.stride_tricks.as_strided(
        storage[offset:], shape=tuple(size), strides=tuple(s * item for s in stride)
    )
    return np.array(view)


class _TensorUnpickler(pickle.Unpickler):
    """Unpickles torch's ``data.pkl`` of a state dict; refuses every other global."""

    def __init__(self, data: bytes, archive: zipfile.ZipFile, prefix: str) -> None:
        super().__init__(io.BytesIO(data))
        self._archive, self._prefix = archive, prefix

    def find_class(self, module: str, name: str) -> Any:
        if (module, name) == ("torch._utils", "_rebuild_tensor_v2"):
            return _rebuild_tensor
        if (module, name) == ("collections", "OrderedDict"):
            return OrderedDict
        if module == "torch" and name in _DTYPES:
            return _StorageType(name)
        raise pickle.UnpicklingError(f"{module}.{name} is not part of a tensor state dict")

    def persistent_load(self, pid: Any) -> np.ndarray:
        kind, storage_type, key, _location, numel = pid
        if kind != "storage" or not isinstance(storage_type, _StorageType):
            raise pickle.UnpicklingError(f"unexpected persistent id {pid!r}")
        raw = self._archive.read(f"{self._prefix}data/{key}")
        return np.frombuffer(raw, dtype=storage_type.dtype.newbyteorder("<"), count=numel)


def read_state_dict(model_zip: str | Path, member: str = "policy.pth") -> dict[str, np.ndarray]:
    """The tensors of ``member`` (default the policy's weights) of an SB3 model zip, as arrays.

    Raises
    ------
    ValueError
        If the file is not an SB3 zip with that member, or the member holds anything but
        tensors (the message names the file).
    """
    path = Path(model_zip)
    try:
        with zipfile.ZipFile(path) as outer:
            inner_bytes = outer.read(member)
        with zipfile.ZipFile(io.BytesIO(inner_bytes)) as inner:
            pickles = [n for n in inner.namelist() if n.endswith("/data.pkl")]
            if len(pickles) != 1:
                raise ValueError(f"{member} holds {len(pickles)} data.pkl files, not one")
            prefix = pickles[0][: -len("data.pkl")]
            names = inner.namelist()
            byteorder = inner.read(f"{prefix}byteorder") if f"{prefix}byteorder" in names else b""
            byteorder = byteorder or b"little"
            if byteorder.strip() != b"little":
                raise ValueError(f"{member} is stored {byteorder!r}; only little-endian is read")
            state = _TensorUnpickler(inner.read(pickles[0]), inner, prefix).load()
    except (zipfile.BadZipFile, KeyError, pickle.UnpicklingError, EOFError, ValueError) as exc:
        raise ValueError(
            f"policy checkpoint {str(path)!r} is corrupt or not a stable-baselines3 model whose "
            f"{member} can be read without torch: {type(exc).__name__}: {exc}"
        ) from exc
    if not isinstance(state, dict):
        raise ValueError(f"policy checkpoint {str(path)!r}: {member} is not a state dict")
    return {str(k): np.asarray(v) for k, v in state.items()}


def _bound(value: Any) -> np.ndarray:
    # SB3 writes a Box's bounds into its JSON as their repr, e.g. "[-1.]".
    if isinstance(value, str):
        value = [float(v) for v in re.findall(r"[-+]?(?:\d+\.?\d*|\.\d+)(?:e[-+]?\d+)?|inf", value)]
    return np.asarray(value, dtype=np.float32)


def _model_data(model_zip: Path) -> dict[str, Any]:
    try:
        with zipfile.ZipFile(model_zip) as archive:
            return json.loads(archive.read("data"))
    except (zipfile.BadZipFile, KeyError, OSError, ValueError) as exc:
        raise ValueError(
            f"policy checkpoint {str(model_zip)!r} is corrupt or not a stable-baselines3 model: "
            f"{type(exc).__name__}: {exc}"
        ) from exc


class NumpyActor:
    """The deterministic action of an SB3 ``MlpPolicy`` (PPO, Box actions) in NumPy.

    Parameters
    ----------
    model_zip : str or Path
        A model written by ``PPO.save`` with the default ``MlpPolicy`` (an MLP actor, a
        Gaussian action distribution without state-dependent exploration).

    Raises
    ------
    ValueError
        For another policy kind (a CNN, an LSTM, gSDE, a squashed output, an unknown
        activation), naming the file and what differs.
    """

    def __init__(self, model_zip: str | Path) -> None:
        path = Path(model_zip)
        state = read_state_dict(path)
        data = _model_data(path)
        kwargs = data.get("policy_kwargs") or {}
        activation = re.search(r"\.(\w+)'>$", str(kwargs.get("activation_fn", "<'.Tanh'>")))
        name = activation.group(1) if activation else "Tanh"
        if name not in _ACTIVATIONS:
            raise ValueError(
                f"policy {str(path)!r}: activation {name!r} is not supported; allowed values: "
                f"{', '.join(sorted(_ACTIVATIONS))}"
            )
        if data.get("use_sde") or kwargs.get("squash_output"):
            raise ValueError(f"policy {str(path)!r}: gSDE / squashed outputs are not supported")
        layers = sorted(
            int(m.group(1))
            for key in state
            if (m := re.fullmatch(r"mlp_extractor\.policy_net\.(\d+)\.weight", key))
        )
        if "action_net.weight" not in state:
            raise ValueError(f"policy {str(path)!r} has no action_net: not an MlpPolicy")
        self.activation_name = name
        self._activation = _ACTIVATIONS[name]
        self.layers = [
            (
                state[f"mlp_extractor.policy_net.{i}.weight"].astype(np.float32),
                state[f"mlp_extractor.policy_net.{i}.bias"].astype(np.float32),
            )
            for i in layers
        ]
        self.head = (
            state["action_net.weight"].astype(np.float32),
            state["action_net.bias"].astype(np.float32),
        )
        space = data.get("action_space") or {}
        self.low = _bound(space.get("low", -1.0))
        self.high = _bound(space.get("high", 1.0))
        first = self.layers[0][0] if self.layers else self.head[0]
        self.input_size = int(first.shape[1])

    @property
    def multiply_adds(self) -> int:
        """Multiply-adds per action (the weights' count)."""
        return int(sum(w.size for w, _ in self.layers) + self.head[0].size)

    def __call__(self, x: np.ndarray) -> np.ndarray:
        """Actions for a batch ``x`` of shape (n, input_size), float32, clipped to the space."""
        h = np.asarray(x, dtype=np.float32)
        if h.ndim != 2 or h.shape[1] != self.input_size:
            raise ValueError(f"x has shape {h.shape}; allowed: (n, {self.input_size})")
        for w, b in self.layers:
            h = self._activation(h @ w.T + b)
        w, b = self.head
        return np.clip(h @ w.T + b, self.low, self.high)
