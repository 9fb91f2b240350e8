"""A PPO MLP policy's numbers as C: int8 weights in flash, fixed-point activations.

The network is :class:`controllers.numpy_policy.NumpyActor`'s (tanh or ReLU hidden layers, a
linear head clipped to the action space) with the observation history and the ``VecNormalize``
statistics of :class:`controllers.ppo.LearnedController`. Software floats cost the AVR
~100-150 cycles an operation, so the network runs in integers:

- the history keeps each frame's values as int16 around a centre, per value of the frame
  (``frame_q``), over the range that normalisation does not clip at any stack position;
- normalisation is one fixed-point affine map per input, ``x = (q a + b) >> 12``, to int16 in
  steps of clip/32767 of the normalised value (``(obs − mean) / std``, clipped to ±clip), or
  to int8 in steps of clip/127 (``input_bits=8``: half the first layer's multiplies);
- weights are int8 with one scale per row (symmetric, max |w| → 127); the first layer
  multiplies the int16 inputs as two bytes (two 8 × 8 hardware multiplies), the others the
  int8 activations (tanh → Q7, ReLU → steps of 8/127); sums are int32 (24 bits on the AVR);
- each neuron's sum is scaled and biased in float (one multiply-add, the scale and bias
  folded into the activation's units offline), then the activation is a table
  over [−4, 4] (tanh, 1024 steps) or a rounding clamp (ReLU).

:class:`MLPSpec` holds what is exported, from a policy (:meth:`MLPSpec.from_policy`) or from
arrays (a test's random network).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from ballbeam_apps.export_c.params_lqr import c_array

__all__ = ["MLPSpec", "mlp_definitions", "NORM_SHIFT", "TANH_RANGE"]

NORM_SHIFT = 12
"""Fractional bits of the normalisation's fixed-point gains."""
TANH_RANGE = 4.0
"""tanh's table spans [−4, 4] (tanh(4) = 0.9993: 127 in Q7) ..."""
TANH_STEPS = 1024
"""... in 1024 steps of 1/128 (1 KB of flash): the table's own error ≤ 1/256."""
RELU_RANGE = 8.0
"""A ReLU layer's outputs are int8 steps of RELU_RANGE/127 (its inputs' std units)."""


@dataclass(frozen=True)
class MLPSpec:
    """What the C network needs.

    Attributes
    ----------
    layers : list of (W, b)
        Hidden layers, W of shape (n_out, n_in).
    head : (W, b)
        The action layer, one output.
    activation : {"Tanh", "ReLU"}
    n_stack, frame_dim : int
        The history: frames of ``frame_dim`` values (the observation and, for a residual
        policy, its base action last), oldest first.
    mean, scale : ndarray (n_stack * frame_dim,) or None
        Normalisation: (x − mean) * scale, clipped to ±clip; None: inputs as they are
        (then ``clip`` bounds them).
    clip : float
    residual_scale : float
        0 for a plain policy; else the action is clip(base + scale · clip(net, ±1), ±1).
    low, high : float
        The action space's bounds the network's output is clipped to.
    """

    layers: list[tuple[np.ndarray, np.ndarray]]
    head: tuple[np.ndarray, np.ndarray]
    activation: str
    n_stack: int
    frame_dim: int
    mean: np.ndarray | None
    scale: np.ndarray | None
    clip: float
    residual_scale: float = 0.0
    low: float = -1.0
    high: float = 1.0
    input_bits: int = 16
    """The first layer's inputs: int16 (steps of clip/32767 of a standard deviation) or int8
    (clip/127: half the multiplies, the AVR's cycle budget for larger networks)."""

    @classmethod
    def from_policy(cls, policy: Any, input_bits: int = 16) -> MLPSpec:
        """The spec of a :class:`~controllers.ppo.LearnedController` on its NumPy actor."""
        actor = getattr(policy, "_actor", None)
        layout = policy.layout
        if actor is None:
            raise ValueError(
                f"export-c: policy {str(policy.path)!r} ({policy.algo}) has no NumPy MLP actor; "
                "only PPO MlpPolicy networks are exported"
            )
        if layout.obs_mode != "sensor" or layout.append_action:
            raise ValueError(
                f"export-c: the policy reads {layout.describe()}; the firmware hands the "
                "controller the sensor observation (obs_mode='sensor')"
            )
        if float(actor.low.reshape(-1)[0]) != -1.0 or float(actor.high.reshape(-1)[0]) != 1.0:
            raise ValueError("export-c: the policy's action space is not [-1, 1]")
        mean = policy._mean  # noqa: SLF001 - the frozen VecNormalize statistics
        scale = policy._scale  # noqa: SLF001
        clip = float(policy._clip)  # noqa: SLF001
        if mean is None:
            clip = 10.0
        return cls(
            layers=[(np.asarray(w), np.asarray(b)) for w, b in actor.layers],
            head=(np.asarray(actor.head[0]), np.asarray(actor.head[1])),
            activation=actor.activation_name,
            n_stack=layout.n_stack,
            frame_dim=layout.frame_dim,
            mean=None if mean is None else np.asarray(mean, dtype=float),
            scale=None if scale is None else np.asarray(scale, dtype=float),
            clip=clip,
            residual_scale=float(layout.residual_scale) if layout.base is not None else 0.0,
            input_bits=input_bits,
        )

    @property
    def input_size(self) -> int:
        return self.n_stack * self.frame_dim

    @property
    def multiply_adds(self) -> int:
        return int(sum(w.size for w, _ in self.layers) + self.head[0].size)


def _rows_int8(w: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Symmetric per-row int8 weights and their scales (w ≈ q · s)."""
    w = np.asarray(w, dtype=np.float64)
    peak = np.max(np.abs(w), axis=1)
    s = np.where(peak > 0, peak / 127.0, 1.0)
    q = np.clip(np.round(w / s[:, None]), -127, 127).astype(np.int8)
    return q, s


def _frame_ranges(spec: MLPSpec) -> tuple[np.ndarray, np.ndarray]:
    """Per frame value: the centre and half-width of the raw range normalisation passes."""
    n, k = spec.n_stack, spec.frame_dim
    if spec.mean is None:
        return np.zeros(k), np.full(k, spec.clip)
    mean = spec.mean.reshape(n, k)
    width = spec.clip / spec.scale.reshape(n, k)
    lo, hi = np.min(mean - width, axis=0), np.max(mean + width, axis=0)
    return 0.5 * (lo + hi), 0.5 * (hi - lo)


def mlp_definitions(
    policy: Any, input_bits: int = 16
) -> tuple[list[str], list[str], dict[str, Any]]:
    """(macro lines, array lines, card info) of ``ctl_params.h`` for a policy or an MLPSpec
    (``input_bits`` applies to a policy; a spec has its own)."""
    spec = policy if isinstance(policy, MLPSpec) else MLPSpec.from_policy(policy, input_bits)
    if spec.input_bits not in (8, 16):
        raise ValueError(f"export-c: input_bits={spec.input_bits!r}; allowed: 8, 16")
    if spec.activation not in ("Tanh", "ReLU"):
        raise ValueError(f"export-c: activation {spec.activation!r}; allowed: Tanh, ReLU")
    if not spec.layers:
        raise ValueError("export-c: a network without hidden layers is not supported")
    sizes = [spec.input_size] + [int(w.shape[0]) for w, _ in spec.layers]
    if int(spec.head[0].shape[0]) != 1:
        raise ValueError("export-c: the policy's action must be one value")
    if max(sizes) > 255:
        raise ValueError(f"export-c: layers of {sizes} values; at most 255 per layer")
    n, k = spec.n_stack, spec.frame_dim
    centre, half = _frame_ranges(spec)
    frame_step = half / 32767.0  # raw value per history count
    x_step = spec.clip / (32767.0 if spec.input_bits == 16 else 127.0)  # per input count
    mean = np.zeros(n * k) if spec.mean is None else spec.mean
    scale = np.ones(n * k) if spec.scale is None else spec.scale
    pos = np.arange(n * k) % k
    gain = frame_step[pos] * scale / x_step * 2.0**NORM_SHIFT
    offset = (centre[pos] - mean) * scale / x_step * 2.0**NORM_SHIFT
    limit = 2.0**31 - 1
    if np.any(np.abs(gain) * 32767 + np.abs(offset) >= limit):
        raise ValueError("export-c: the normalisation does not fit int32 fixed point")
    macros = [
        "#define CTL_HAS_MLP 1",
        f"#define MLP_N_STACK {n}",
        f"#define MLP_FRAME_DIM {k}",
        f"#define MLP_INPUTS {n * k}",
        f"#define MLP_N_LAYERS {len(spec.layers)}",
        f"#define MLP_INPUT_BITS {spec.input_bits}",
        f"#define MLP_TANH_STEPS {TANH_STEPS}",
        f"#define MLP_MAX_WIDTH {max(sizes[1:])}",
        f"#define MLP_RELU {int(spec.activation == 'ReLU')}",
        f"#define MLP_NORM_SHIFT {NORM_SHIFT}",
        f"#define MLP_RESIDUAL {int(spec.residual_scale > 0)}",
        f"#define MLP_RESIDUAL_SCALE {spec.residual_scale!r}f",
        f"#define MLP_LOW {spec.low!r}f",
        f"#define MLP_HIGH {spec.high!r}f",
    ]
    arrays = [
        c_array("MLP_FRAME_CENTRE", centre, "float"),
        c_array("MLP_FRAME_INV_STEP", 1.0 / frame_step, "float"),
        c_array("MLP_NORM_GAIN", np.round(gain), "int32_t"),
        c_array("MLP_NORM_OFFSET", np.round(offset), "int32_t"),
    ]
    # Each layer's input step: int16 normalised inputs, then int8 activations.
    in_step = x_step
    act_step = 1.0 / 127.0 if spec.activation == "Tanh" else RELU_RANGE / 127.0
    layer_desc = []
    n_layers = len(spec.layers)
    for i, (w, b) in enumerate([*spec.layers, spec.head]):
        q, s = _rows_int8(w)
        gain, bias = s * in_step, np.asarray(b, dtype=float)
        if i < n_layers and spec.activation == "Tanh":  # table steps, from its middle
            per_unit = TANH_STEPS / (2.0 * TANH_RANGE)
            gain, bias = gain * per_unit, bias * per_unit + TANH_STEPS / 2
        elif i < n_layers:  # ReLU: int8 steps of RELU_RANGE / 127, rounded
            gain, bias = gain * (127.0 / RELU_RANGE), bias * (127.0 / RELU_RANGE)
        arrays += [
            c_array(f"MLP_W{i}", q, "int8_t"),
            c_array(f"MLP_S{i}", gain, "float"),
            c_array(f"MLP_B{i}", bias, "float"),
        ]
        layer_desc.append(f"{{MLP_W{i}[0], MLP_S{i}, MLP_B{i}, {w.shape[1]}, {w.shape[0]}}}")
        in_step = act_step
    centres = (np.arange(TANH_STEPS) + 0.5 - TANH_STEPS / 2) * (2.0 * TANH_RANGE / TANH_STEPS)
    tanh_table = np.round(127.0 * np.tanh(centres))
    arrays.append(c_array("MLP_TANH", tanh_table, "int8_t"))
    macros.append(f"#define MLP_LAYER_TABLE {{{', '.join(layer_desc)}}}")
    info = {
        "inputs": n * k,
        "layers": sizes[1:] + [1],
        "multiply_adds": spec.multiply_adds,
        "activation": spec.activation,
        "weights": "int8 per row, in flash",
        "inputs_fixed_point": f"int{spec.input_bits}, {x_step:.3g} of a standard deviation",
        "residual_scale": spec.residual_scale,
    }
    return macros, arrays, info
