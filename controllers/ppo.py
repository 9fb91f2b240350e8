"""Learned controllers: a stable-baselines3 policy (PPO, RecurrentPPO, SAC) on ``BallBeam-v0``.

``make_controller("ppo", env)`` loads the plain policy shipped in ``controllers/policies/`` (a
network from the observation history to the action, nothing classical inside);
``make_controller("ppo_residual", env)`` the shipped residual (±1° on ``lqr_fast``). A path
(``make_controller("runs/x/best/best_model.zip", env)`` or ``make_controller("ppo", env,
path=...)``) loads any checkpoint written by training (``ballbeam train``).

A checkpoint is two files side by side:

- ``NAME.zip``: the stable-baselines3 model (``Algorithm.save``);
- ``NAME.json``: its *policy card* (format :data:`POLICY_FORMAT`): the algorithm, the observation
  layout it was trained on (:class:`ObsLayout`), the ``VecNormalize`` observation statistics
  (mean, variance, clip, epsilon) and, for a shipped policy, the training command, seed, steps,
  wall time, library versions and evaluation scores.

The environment's sensor observation is delayed and sampled (see ``BallBeamEnv``), so the
policies see a *history*: the last ``n_stack`` observations (each of which already ends with
the previous action; with ``obs_mode="state"`` the previous action is appended). The
controller keeps that history itself (:class:`ObservationHistory`, the same code the training
wrapper uses) and, for a recurrent policy, the LSTM state; :meth:`LearnedController.reset`
clears both. Normalisation is applied here exactly as ``VecNormalize`` does in training
(``clip((obs − mean)/sqrt(var + eps), ±clip_obs)``), with frozen statistics.

A PPO policy acts in NumPy (:mod:`controllers.numpy_policy`, ``backend="numpy"``, the
default): evaluating the shipped policy needs neither torch nor stable-baselines3, and its
actions equal torch's within float32 rounding. ``backend="torch"`` runs stable-baselines3's own
``predict``; RecurrentPPO and SAC always do. torch and stable-baselines3 are imported only then.
"""

from __future__ import annotations

import json
import math
import zipfile
from dataclasses import asdict, dataclass
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np

from ballbeam_env.checks import choice
from controllers.base import Controller, register_controller
from controllers.numpy_policy import NumpyActor

__all__ = [
    "DEFAULT_POLICY",
    "POLICY_FORMAT",
    "SHIPPED_POLICIES",
    "LearnedController",
    "ObsLayout",
    "ObservationHistory",
    "algorithm_class",
    "card_path",
    "default_policy_path",
    "load_policy_card",
]

POLICY_FORMAT = "ballbeam-policy/1"
"""Version tag of the JSON policy card; a card with another tag is refused."""
SHIPPED_POLICIES: dict[str, str] = {"ppo": "ppo.zip", "ppo_residual": "ppo_residual.zip"}
"""The shipped policies in ``controllers/policies/``, by controller name: ``ppo`` the plain
policy, ``ppo_residual`` the residual on ``lqr_fast`` (each with its card beside it)."""
DEFAULT_POLICY = SHIPPED_POLICIES["ppo"]
"""File name of the shipped policy ``make_controller("ppo", env)`` loads."""
ALGORITHMS = ("ppo", "ppo_lstm", "sac")
BACKENDS = ("numpy", "torch")
"""How a PPO policy computes its action: in NumPy (default) or through stable-baselines3."""
BASE_CONTROLLERS: tuple[str, ...] = ("pd", "lqr_bench", "lqr_fast")
"""A residual policy's base controllers, by their registered names (``make_controller``):
``"pd"``: the firmware PD of Côrte Real (2021); ``"lqr_bench"``: the LQR of Nascimento (2021)
retuned for the UFPA bench (an integrator on x; docs/controllers.md); ``"lqr_fast"``: the same
with a reference model that it tracks (``tuning="fast"``, a two-degree-of-freedom design)."""


@dataclass(frozen=True)
class ObsLayout:
    """What a policy's input vector is made of: the environment's observation, stacked.

    Attributes
    ----------
    obs_mode : str
        The environment's ``obs_mode`` (``"sensor"``, ``"state"`` or ``"adc"``).
    obs_dim : int
        Number of values of one environment observation (flattened: 6, 5 or 72).
    n_stack : int
        Number of past frames in the input (1 = the current observation only).
    append_action : bool
        Whether the previous action is appended to each frame (``obs_mode="sensor"`` already
        carries it as its last entry, so it is not appended there).
    base : str or None
        A residual policy's base controller (one of :data:`BASE_CONTROLLERS`): its action for
        the frame is appended to each frame, and the applied action is
        ``clip(base + residual_scale · policy, ±1)``.
        ``None``: the policy's action is applied as it is.
    residual_scale : float
        The policy's authority around the base, in action units (1 = the full ±20°).
    """

    obs_mode: str
    obs_dim: int
    n_stack: int
    append_action: bool
    base: str | None = None
    residual_scale: float = 0.0

    def __post_init__(self) -> None:
        if self.n_stack < 1 or self.obs_dim < 1:
            raise ValueError(f"ObsLayout needs n_stack >= 1 and obs_dim >= 1, got {self}")
        if self.base is not None and self.base not in BASE_CONTROLLERS:
            raise ValueError(
                f"ObsLayout base={self.base!r}; allowed values: None, "
                + ", ".join(repr(name) for name in BASE_CONTROLLERS)
            )
        if self.base is not None and not 0.0 < self.residual_scale <= 2.0:
            raise ValueError(
                f"ObsLayout residual_scale={self.residual_scale}: allowed 0 < scale <= 2 "
                "(action units) for a residual policy"
            )

    @property
    def frame_dim(self) -> int:
        """Values per stacked frame."""
        return self.obs_dim + int(self.append_action) + int(self.base is not None)

    @property
    def size(self) -> int:
        """Length of the policy's input vector."""
        return self.n_stack * self.frame_dim

    @classmethod
    def for_env(
        cls, env: Any, n_stack: int, base: str | None = None, residual_scale: float = 0.0
    ) -> ObsLayout:
        """The layout for ``env`` (a ``BallBeam-v0``, wrapped or not) with ``n_stack`` frames."""
        plant = env.unwrapped
        obs_mode = str(plant.obs_mode)
        obs_dim = int(np.prod(plant.observation_space.shape))
        return cls(
            obs_mode,
            obs_dim,
            int(n_stack),
            append_action=obs_mode != "sensor",
            base=base,
            residual_scale=float(residual_scale) if base is not None else 0.0,
        )

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> ObsLayout:
        return cls(
            obs_mode=str(data["obs_mode"]),
            obs_dim=int(data["obs_dim"]),
            n_stack=int(data["n_stack"]),
            append_action=bool(data["append_action"]),
            base=data.get("base"),
            residual_scale=float(data.get("residual_scale", 0.0)),
        )

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)

    def describe(self) -> str:
        extra = " + previous action" if self.append_action else ""
        if self.base is not None:
            extra += f" + the {self.base} action (residual ×{self.residual_scale:g})"
        return (
            f"obs_mode={self.obs_mode!r}, {self.obs_dim} values{extra} per frame, "
            f"n_stack={self.n_stack} ({self.size} inputs)"
        )

    def make_base(self, env: Any) -> Controller | None:
        """The base controller of a residual policy, built for ``env`` (``None`` if none)."""
        if self.base is None:
            return None
        from controllers.base import make_controller

        return make_controller(self.base, env)

    def apply(self, base_action: float | None, policy_action: float) -> float:
        """The action sent to the environment: the policy's, or base + scale · policy."""
        if base_action is None:
            return float(np.clip(policy_action, -1.0, 1.0))
        a = float(np.clip(policy_action, -1.0, 1.0))
        return float(np.clip(base_action + self.residual_scale * a, -1.0, 1.0))


class ObservationHistory:
    """The last ``n_stack`` frames (observation, previous action), oldest first, flattened.

    At the first frame of an episode the history is filled with copies of that frame, so the
    policy never sees an artificial zero past (a zero distance would read as a ball touching a
    sensor).
    """

    def __init__(self, layout: ObsLayout) -> None:
        self.layout = layout
        self._buffer = np.zeros((layout.n_stack, layout.frame_dim), dtype=np.float32)
        self._empty = True

    def reset(self) -> None:
        """Forget the past: the next :meth:`push` starts a new episode."""
        self._empty = True

    def push(
        self, obs: np.ndarray, last_action: float, base_action: float | None = None
    ) -> np.ndarray:
        """Add the newest observation; return the stacked input, shape ``(layout.size,)``.

        ``last_action`` is appended when the layout says so; ``base_action`` (a residual
        policy's base controller's action for this frame) is the frame's last value.
        """
        flat = np.asarray(obs, dtype=np.float32).reshape(-1)
        layout = self.layout
        if flat.size != layout.obs_dim:
            raise ValueError(
                f"observation has {flat.size} values; the policy's layout expects "
                f"{layout.obs_dim} ({layout.describe()})"
            )
        buffer = self._buffer
        if not self._empty:
            buffer[:-1] = buffer[1:]
        buffer[-1, : layout.obs_dim] = flat
        if layout.append_action:
            buffer[-1, layout.obs_dim] = last_action
        if layout.base is not None:
            if base_action is None:
                raise ValueError(f"{layout.describe()}: push() needs the base action")
            buffer[-1, -1] = base_action
        if self._empty:
            buffer[:-1] = buffer[-1]
            self._empty = False
        return buffer.reshape(-1).copy()


def default_policy_path(name: str = "ppo") -> Path:
    """Path of the shipped policy ``name`` (:data:`SHIPPED_POLICIES`), inside the installed
    ``controllers`` package."""
    file = SHIPPED_POLICIES[choice("name", name, tuple(SHIPPED_POLICIES))]
    return Path(str(resources.files("controllers") / "policies" / file))


def card_path(model_path: str | Path) -> Path:
    """The JSON policy card beside a model file: ``NAME.zip`` → ``NAME.json``."""
    path = Path(model_path)
    return path.with_suffix(".json")


def load_policy_card(model_path: str | Path) -> dict[str, Any]:
    """Read and check the policy card of ``model_path``.

    Raises
    ------
    FileNotFoundError
        If the model or its card is missing (the message names the file).
    ValueError
        If the card is not valid JSON, has another format tag, or lacks a field.
    """
    model = Path(model_path)
    if not model.is_file():
        raise FileNotFoundError(f"policy checkpoint {str(model)!r} does not exist")
    card_file = card_path(model)
    if not card_file.is_file():
        raise FileNotFoundError(
            f"policy card {str(card_file)!r} (the JSON beside {str(model)!r} with its observation "
            "layout and normalisation) does not exist"
        )
    try:
        card = json.loads(card_file.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise ValueError(f"policy card {str(card_file)!r} is not readable JSON: {exc}") from exc
    if not isinstance(card, dict) or card.get("format") != POLICY_FORMAT:
        found = card.get("format") if isinstance(card, dict) else type(card).__name__
        raise ValueError(
            f"policy card {str(card_file)!r} has format {found!r}; expected {POLICY_FORMAT!r}"
        )
    for key in ("algo", "layout", "normalization"):
        if key not in card:
            raise ValueError(f"policy card {str(card_file)!r} lacks the field {key!r}")
    if card["algo"] not in ALGORITHMS:
        raise ValueError(
            f"policy card {str(card_file)!r}: algo={card['algo']!r}; allowed: {ALGORITHMS}"
        )
    return card


def algorithm_class(algo: str) -> type:
    """The stable-baselines3 (or sb3-contrib) class of ``algo`` (one of ``ALGORITHMS``)."""
    if algo == "ppo_lstm":
        from sb3_contrib import RecurrentPPO

        return RecurrentPPO
    import stable_baselines3

    return {"ppo": stable_baselines3.PPO, "sac": stable_baselines3.SAC}[algo]


def _load_model(algo: str, path: Path) -> Any:
    import torch

    torch.set_num_threads(1)
    cls = algorithm_class(algo)
    # The schedules are pickled closures; they are not needed to act and may not unpickle
    # under another Python, so they are replaced.
    custom = {"learning_rate": 0.0, "lr_schedule": lambda _: 0.0, "clip_range": lambda _: 0.0}
    try:
        return cls.load(str(path), device="cpu", custom_objects=custom)
    except (
        zipfile.BadZipFile,
        EOFError,
        KeyError,
        ValueError,
        RuntimeError,
        OSError,
        AssertionError,  # stable-baselines3's "No data found in the saved file"
    ) as exc:
        raise ValueError(
            f"policy checkpoint {str(path)!r} is corrupt or not a stable-baselines3 "
            f"{cls.__name__} model: {type(exc).__name__}: {exc}"
        ) from exc


class LearnedController(Controller):
    """A trained stable-baselines3 policy acting deterministically on ``BallBeam-v0``.

    Parameters
    ----------
    env : gymnasium.Env
        The environment it will drive; its observation layout must match the checkpoint's.
    path : str or Path, optional
        The model file (``.zip``, with its ``.json`` card beside it). Default: the shipped
        policy, :func:`default_policy_path`.
    n_stack : int, optional
        If given, the stack size the caller expects; a checkpoint with another is refused.
    backend : {"numpy", "torch"}
        How a PPO policy computes its action (:data:`BACKENDS`); other algorithms use torch.

    Raises
    ------
    FileNotFoundError
        Missing model or card (the message names the file).
    ValueError
        Corrupt model or card (named), or an observation layout that differs from the
        environment's or from the model's input size (both layouts are in the message).
    """

    name = "ppo"

    def __init__(
        self,
        env: Any,
        path: str | Path | None = None,
        n_stack: int | None = None,
        backend: str = "numpy",
    ):
        self.backend = choice("backend", backend, BACKENDS)
        self.path = Path(path) if path is not None else default_policy_path()
        card = load_policy_card(self.path)
        self.card = card
        self.algo = str(card["algo"])
        try:
            layout = ObsLayout.from_dict(card["layout"])
        except (KeyError, TypeError, ValueError) as exc:
            raise ValueError(
                f"policy card {str(card_path(self.path))!r} has a malformed layout: {exc}"
            ) from exc
        expected = ObsLayout.for_env(env, layout.n_stack, layout.base, layout.residual_scale)
        if layout != expected:
            raise ValueError(
                f"policy {str(self.path)!r} was trained for another observation layout: "
                f"{layout.describe()}; this environment gives {expected.describe()}"
            )
        if n_stack is not None and int(n_stack) != layout.n_stack:
            raise ValueError(
                f"policy {str(self.path)!r} was trained with n_stack={layout.n_stack}; "
                f"n_stack={n_stack} was asked for"
            )
        self.layout = layout
        self._mean, self._scale, self._clip = _normalizer(card, self.path, layout)
        self._actor: NumpyActor | None = None
        if self.algo == "ppo" and self.backend == "numpy":
            self._actor = NumpyActor(self.path)
            model, shape = None, (self._actor.input_size,)
        else:
            model = _load_model(self.algo, self.path)
            shape = tuple(model.observation_space.shape)
        if shape != (layout.size,):
            raise ValueError(
                f"policy {str(self.path)!r}: the model takes inputs of shape {shape} but its card "
                f"describes {layout.describe()}: the card belongs to another observation layout"
            )
        self.model = model
        self.history = ObservationHistory(layout)
        self.base = layout.make_base(env)
        self.reset()

    @classmethod
    def from_model(
        cls,
        model: Any,
        algo: str,
        layout: ObsLayout,
        normalization: dict[str, Any],
        env: Any = None,
    ) -> LearnedController:
        """Wrap an in-memory model (training evaluates its current model this way).

        ``env`` is needed for a residual policy (its base controller is built for it).
        """
        self = cls.__new__(cls)
        self.path = Path("<in-memory>")
        self.card = {"algo": algo, "layout": layout.to_dict(), "normalization": normalization}
        self.algo, self.layout, self.model = algo, layout, model
        self.backend, self._actor = "torch", None
        self._mean, self._scale, self._clip = _normalizer(self.card, self.path, layout)
        self.history = ObservationHistory(layout)
        if layout.base is not None and env is None:
            raise ValueError(f"{layout.describe()}: from_model() needs env for the base")
        self.base = layout.make_base(env) if env is not None else None
        self.reset()
        return self

    def reset(self) -> None:
        self.history.reset()
        if self.base is not None:
            self.base.reset()
        self._last_action = 0.0
        self._state: Any = None
        self._episode_start = np.ones((1,), dtype=bool)

    def act(self, obs: np.ndarray, info: dict[str, Any]) -> np.ndarray:
        base = None
        if self.base is not None:
            base = float(np.asarray(self.base.act(obs, info), dtype=np.float64).reshape(-1)[0])
        stacked = self.history.push(obs, self._last_action, base)
        if self._mean is not None:
            stacked = np.clip((stacked - self._mean) * self._scale, -self._clip, self._clip)
        stacked = stacked.astype(np.float32)[None, :]
        if self.algo == "ppo_lstm":
            action, self._state = self.model.predict(
                stacked, state=self._state, episode_start=self._episode_start, deterministic=True
            )
            self._episode_start = np.zeros((1,), dtype=bool)
        elif self._actor is not None:
            action = self._actor(stacked)
        elif self.algo == "ppo":
            action = self._ppo_action(stacked)
        else:
            action, _ = self.model.predict(stacked, deterministic=True)
        value = self.layout.apply(base, float(np.asarray(action, dtype=np.float64).reshape(-1)[0]))
        self._last_action = value
        return np.array([value], dtype=np.float32)

    def _ppo_action(self, stacked: np.ndarray) -> np.ndarray:
        """``model.predict(stacked, deterministic=True)`` for a PPO policy, without its
        per-call checks and conversions (2–3 × faster): the Gaussian's mean, clipped to the
        action space as ``predict`` clips it (tested equal)."""
        import torch

        policy = self.model.policy
        with torch.inference_mode():
            action = policy._predict(torch.as_tensor(stacked), deterministic=True)  # noqa: SLF001
        space = policy.action_space
        return np.clip(action.numpy(), space.low, space.high)


def _normalizer(
    card: dict[str, Any], path: Path, layout: ObsLayout
) -> tuple[np.ndarray | None, np.ndarray | None, float]:
    norm = card["normalization"]
    if not norm or not norm.get("norm_obs", False):
        return None, None, math.inf
    try:
        mean = np.asarray(norm["obs_mean"], dtype=np.float64)
        var = np.asarray(norm["obs_var"], dtype=np.float64)
        clip = float(norm["clip_obs"])
        eps = float(norm["epsilon"])
    except (KeyError, TypeError, ValueError) as exc:
        raise ValueError(
            f"policy card {str(card_path(path))!r} has malformed normalisation statistics: {exc}"
        ) from exc
    if mean.shape != (layout.size,) or var.shape != (layout.size,):
        raise ValueError(
            f"policy card {str(card_path(path))!r}: normalisation statistics of shape "
            f"{mean.shape} do not fit {layout.describe()}: they belong to another layout"
        )
    return mean, 1.0 / np.sqrt(var + eps), clip


@register_controller("ppo")
def _make_ppo(env: Any, path: str | Path | None = None, **kwargs: Any) -> LearnedController:
    return LearnedController(env, path=path, **kwargs)


@register_controller("ppo_residual")
def _make_ppo_residual(
    env: Any, path: str | Path | None = None, **kwargs: Any
) -> LearnedController:
    ctrl = LearnedController(env, path=path or default_policy_path("ppo_residual"), **kwargs)
    ctrl.name = "ppo_residual"
    return ctrl
