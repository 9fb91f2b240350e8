"""A PPO MLP policy's numbers as C: integer weights in flash, integer arithmetic throughout.

The network is :class:`controllers.numpy_policy.NumpyActor`'s (tanh or ReLU hidden layers, a
linear head clipped to the action space) with the observation history and the ``VecNormalize``
statistics of :class:`controllers.ppo.LearnedController`. Software floats cost the AVR
~100-150 cycles an operation, so a step runs in integers but for the newest frame's
quantisation and the head's output:

- the history keeps each frame value as an int16 count, ``v = centre + q · step``, over the
  range that normalisation does not clip at any stack position (``frame_q``);
- normalisation is folded into the first layer: ``x = clip((v − mean) · scale, ±clip)`` is
  affine in ``q`` between two bounds, so the C clamps each count to its position's bounds and
  the first layer's weights and biases absorb the affine map (exact up to the rounding of the
  bounds, half a count);
- weights have one scale per row (symmetric) and are stored offset to unsigned, so the AVR's
  unsigned ``mul`` needs no sign handling; the offsets' cross terms are one sum of the inputs
  per layer and a constant per row. The first layer's are int16 (max |w| → 32767, + 32768):
  its weights on a value's 16 nearly equal frames may cancel (large of both signs, a small
  sum), and int8 rounding then changes the value's gain (by 5 % on the shipped ``ppo``); its
  sum is Σ w x / 256, from four byte products a multiply-add. The layers after it are int8
  (max |w| → 127, + 128) on Q7 activations;
- each neuron's sum becomes its table index in integers: ``((sum + c) >> shift) · m >> 16``
  (the row's scale as a 16-bit multiplier ``m`` with its own ``shift``, 8-16 counts of the
  shifted sum per table step), then tanh from a 1024-step table over [−4, 4] (Q7, offset to
  unsigned), or ReLU as a clamp to int8 steps of 8/127;
- the head's sum is scaled to the action in float (one multiply-add a step).

:class:`MLPSpec` holds what is exported, from a policy (:meth:`MLPSpec.from_policy`) or from
arrays.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from ballbeam_apps.export_c.params_lqr import c_array

__all__ = ["MLPSpec", "mlp_definitions", "TANH_RANGE", "TANH_STEPS"]

TANH_RANGE = 4.0
"""tanh's table spans [−4, 4] (tanh(4) = 0.9993: 127 in Q7) ..."""
TANH_STEPS = 1024
"""... in 1024 steps of 1/128 (1 KB of flash): the table's own error ≤ 1/256."""
RELU_RANGE = 8.0
"""A ReLU layer's outputs are int8 steps of RELU_RANGE/127 (its inputs' std units)."""
FIRST_LAYER_MAX_INPUTS = 128
"""The first layer's sums of byte products fit 24 bits (on the AVR) up to 128 inputs."""
COUNTS_PER_STEP = 8.0
"""A neuron's shifted sum has 8-16 counts per step of its table (or ReLU step): its
truncation and its 16-bit multiplier's rounding each move the index by ≤ 1/8 step."""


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

    @classmethod
    def from_policy(cls, policy: Any) -> MLPSpec:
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
        )

    @property
    def input_size(self) -> int:
        return self.n_stack * self.frame_dim

    @property
    def multiply_adds(self) -> int:
        return int(sum(w.size for w, _ in self.layers) + self.head[0].size)


def _rows_int(w: np.ndarray, top: int = 127) -> tuple[np.ndarray, np.ndarray]:
    """Symmetric per-row integer weights in ±``top`` and their scales (w ≈ q · s)."""
    w = np.asarray(w, dtype=np.float64)
    peak = np.max(np.abs(w), axis=1)
    s = np.where(peak > 0, peak / float(top), 1.0)
    q = np.clip(np.round(w / s[:, None]), -top, top).astype(np.int64)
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


def _folded_inputs(spec: MLPSpec) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The first layer on history counts: per input the normalised value ``a · q + b`` of a
    count ``q``, and the counts' bounds where normalisation clips (``lo``, ``hi``)."""
    n, k = spec.n_stack, spec.frame_dim
    centre, half = _frame_ranges(spec)
    step = half / 32767.0  # raw value per history count
    mean = np.zeros(n * k) if spec.mean is None else spec.mean
    scale = np.ones(n * k) if spec.scale is None else spec.scale
    pos = np.arange(n * k) % k
    a = step[pos] * scale
    b = (centre[pos] - mean) * scale
    lo = np.clip(np.round((-spec.clip - b) / a), -32767, 32767)
    hi = np.clip(np.round((spec.clip - b) / a), -32767, 32767)
    return a, b, lo, hi


def _cross_int8(q: np.ndarray, offset: int) -> np.ndarray:
    """The int8 rows' cross terms: Σ q x = Σ u xu − 128 Σ xu − offset Σ u + n 128 offset,
    u = q + 128, xu = x + offset; the C subtracts 128 Σ xu, the rest is the row's constant."""
    return -offset * (q + 128).sum(axis=1) + q.shape[1] * 128 * offset


def _cross_int16(q: np.ndarray) -> np.ndarray:
    """The first layer's (int16 weights ``q`` on counts, both stored + 32768): its sum is
    Σ q x / 256 = Σ u xu / 256 − 128 Σ xu − 128 Σ u + n 2^22. The C's Σ u xu / 256 drops
    each low-byte product's low byte (< 1 each): n / 2, their mean, is added back.
    The C subtracts 128 Σ xu, the rest is the row's constant."""
    n_in = q.shape[1]
    return -128 * (q + 32768).sum(axis=1) + n_in * 2**22 + n_in // 2


def _neurons(
    q: np.ndarray,
    s: np.ndarray,
    bias: np.ndarray,
    in_step: float,
    hidden: str | None,
    cross: np.ndarray,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Per row: the constant ``c`` added to the unsigned sum (bias and the offsets' cross
    terms), the shift and the 16-bit multiplier of the table index (``hidden`` None: the
    head, whose constant holds the cross terms only); ``in_step``: the inputs' value per
    count of the sum, per unit of ``s``."""
    if hidden is None:
        return cross, np.zeros(q.shape[0]), np.zeros(q.shape[0])
    per_unit = TANH_STEPS / (2.0 * TANH_RANGE) if hidden == "Tanh" else 127.0 / RELU_RANGE
    g = s * in_step * per_unit  # table (or ReLU) steps per count of the sum
    if np.any(g >= 1.0):
        raise ValueError("export-c: a weight row moves its neuron by a whole step per count")
    rounding = 0.0 if hidden == "Tanh" else 0.5  # tanh: the step's index; ReLU: rounded
    c = cross + np.round((bias * per_unit + rounding) / g)
    shift = np.maximum(0, np.floor(np.log2(1.0 / (COUNTS_PER_STEP * g)))).astype(int)
    m = np.round(g * 2.0 ** (16 + shift))
    if np.any(m > 65535):
        raise ValueError("export-c: a weight row's scale does not fit a 16-bit multiplier")
    return c, shift, m


def mlp_definitions(policy: Any) -> tuple[list[str], list[str], dict[str, Any]]:
    """(macro lines, array lines, card info) of ``ctl_params.h`` for a policy controller."""
    spec = MLPSpec.from_policy(policy)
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
    a, b, lo, hi = _folded_inputs(spec)
    macros = [
        "#define CTL_HAS_MLP 1",
        f"#define MLP_N_STACK {n}",
        f"#define MLP_FRAME_DIM {k}",
        f"#define MLP_INPUTS {n * k}",
        f"#define MLP_N_LAYERS {len(spec.layers)}",
        f"#define MLP_TANH_STEPS {TANH_STEPS}",
        f"#define MLP_MAX_WIDTH {max(sizes[1:])}",
        f"#define MLP_RELU {int(spec.activation == 'ReLU')}",
        f"#define MLP_RESIDUAL {int(spec.residual_scale > 0)}",
        f"#define MLP_RESIDUAL_SCALE {spec.residual_scale!r}f",
        f"#define MLP_LOW {spec.low!r}f",
        f"#define MLP_HIGH {spec.high!r}f",
    ]
    arrays = [
        c_array("MLP_FRAME_CENTRE", centre, "float"),
        c_array("MLP_FRAME_INV_STEP", 32767.0 / half, "float"),
        c_array("MLP_X_LO", lo, "int16_t"),
        c_array("MLP_X_HI", hi, "int16_t"),
    ]
    # The first layer on the counts (the normalisation folded in), then int8 activations.
    w0, b0 = (np.asarray(v, dtype=np.float64) for v in spec.layers[0])
    folded = [(w0 * a[None, :], b0 + w0 @ b)] + [
        (np.asarray(w, dtype=np.float64), np.asarray(bb, dtype=np.float64))
        for w, bb in [*spec.layers[1:], spec.head]
    ]
    if n * k > FIRST_LAYER_MAX_INPUTS:
        raise ValueError(
            f"export-c: {n * k} inputs; the first layer's int16 sums hold at most "
            f"{FIRST_LAYER_MAX_INPUTS}"
        )
    act_step = 1.0 / 127.0 if spec.activation == "Tanh" else RELU_RANGE / 127.0
    layer_desc = []
    limit = 2.0**31 - 2.0**30
    for i, (w, bias) in enumerate(folded):
        hidden = spec.activation if i < len(spec.layers) else None
        if i == 0:  # int16 weights on the counts, the sum in units of 256
            q, s = _rows_int(w, 32767)
            c, shift, m = _neurons(q, s, bias, 256.0, hidden, _cross_int16(q))
            weights = c_array("MLP_W0", q + 32768, "uint16_t")
        else:  # int8 weights on the Q7 activations
            q, s = _rows_int(w)
            c, shift, m = _neurons(q, s, bias, act_step, hidden, _cross_int8(q, 128))
            weights = c_array(f"MLP_W{i}", q + 128, "uint8_t")
        if np.any(np.abs(c) >= limit):
            raise ValueError(f"export-c: layer {i}'s biases do not fit its 32-bit sums")
        arrays += [weights, c_array(f"MLP_C{i}", c, "int32_t")]
        if hidden is None:
            arrays += [
                f"#define MLP_HEAD_SCALE {float(s[0] * act_step)!r}f",
                f"#define MLP_HEAD_BIAS {float(bias[0])!r}f",
            ]
            layer_desc.append(f"{{MLP_W{i}[0], MLP_C{i}, 0, 0, {w.shape[1]}, {w.shape[0]}}}")
        else:
            arrays += [
                c_array(f"MLP_SH{i}", shift, "uint8_t"),
                c_array(f"MLP_M{i}", m, "uint16_t"),
            ]
            cast = "(const uint8_t *)" if i == 0 else ""
            layer_desc.append(
                f"{{{cast}MLP_W{i}[0], MLP_C{i}, MLP_SH{i}, MLP_M{i}, {w.shape[1]}, {w.shape[0]}}}"
            )
    centres = (np.arange(TANH_STEPS) + 0.5 - TANH_STEPS / 2) * (2.0 * TANH_RANGE / TANH_STEPS)
    arrays.append(c_array("MLP_TANH", 128 + np.round(127.0 * np.tanh(centres)), "uint8_t"))
    macros.append(f"#define MLP_LAYER_TABLE {{{', '.join(layer_desc)}}}")
    info = {
        "inputs": n * k,
        "layers": sizes[1:] + [1],
        "multiply_adds": spec.multiply_adds,
        "activation": spec.activation,
        "weights": "int16 per row in the first layer, int8 per row after it, in flash",
        "inputs_fixed_point": "int16 history counts, normalisation folded into layer 0",
        "residual_scale": spec.residual_scale,
    }
    return macros, arrays, info


def residual_budget(spec: MLPSpec) -> str:
    """Why a residual policy (an LQR and a network) does not fit the ATmega328P, in numbers."""
    macs = spec.multiply_adds
    first = int(spec.layers[0][0].size)
    cycles = math.ceil((30 * first + 11 * (macs - first)) / 1000)
    return (
        f"a residual policy is lqr_fast and a network of {macs} multiply-adds: lqr_fast's "
        "worst step alone takes 144 909 of the 160 000 cycles a step may take and its update "
        f"clocks ~800 of the 1 536 bytes of RAM, and the network adds ~{cycles} k cycles "
        f"(~30 a multiply-add in its int16 first layer, ~11 after it), {2 * first} bytes of "
        "first-layer weights and its history and activations (the residual of 11 328 "
        "multiply-adds, with an int8 first layer, measured 382 983 cycles and 1 739 bytes); "
        "export a plain policy (no base controller)"
    )
