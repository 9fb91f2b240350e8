"""Training and evaluating learned policies on ``BallBeam-v0`` (issue 7).

``main(argv)`` is the entry point of ``train/ppo.py`` and of ``ballbeam train``: stable-baselines3
PPO (``--algo ppo``, a frame stack of past observations and actions), RecurrentPPO from
sb3-contrib (``--algo ppo_lstm``) or SAC (``--algo sac``) on the full bench with domain
randomisation, ``SubprocVecEnv`` over the cores, ``VecNormalize``, seeded, with TensorBoard
logs, checkpoints and ``--resume``, a progress bar, and an evaluation callback on fixed
scenarios (:data:`EVAL_SCENARIOS`) that keeps the best model. Hyperparameters come from
``ppo.yml`` / ``ppo_lstm.yml`` / ``sac.yml`` keyed by environment id (rl-baselines3-zoo style),
installed as the resource package ``ballbeam_env.hyperparams`` (the checkout's
``train/hyperparams``), or from an explicit ``--hyperparams PATH``.

``evaluate_main(argv)`` (``train/evaluate.py``) runs controllers (``pd``, ``ppo``, checkpoint
paths) over the issue's scenarios and prints the comparison table.

A run directory (``--log-dir``/``--run-name``) holds::

    config.json                 the resolved hyperparameters and the command
    tb/                         TensorBoard logs
    checkpoints/model_<N>_steps.{zip,json}, vecnormalize_<N>_steps.pkl (+ replay buffer, SAC)
    best/best_model.{zip,json}  the best model by the evaluation callback, with its card
    eval.csv                    every evaluation: steps, wall time, scores
    final/final_model.{zip,json}

Every ``.zip`` has its policy card (``.json``, see :mod:`controllers.ppo`) beside it, so that
``make_controller(path, env)`` can load any of them.
"""

from __future__ import annotations

import argparse
import csv
import dataclasses
import json
import math
import os
import platform
import re
import shlex
import shutil
import sys
import time
from collections.abc import Callable, Sequence
from importlib import resources
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

from ballbeam_env.metrics import control_effort, step_metrics
from ballbeam_env.references import Reference, make_reference
from controllers.ppo import POLICY_FORMAT, LearnedController, ObservationHistory, ObsLayout

__all__ = [
    "EVAL_SCENARIOS",
    "EpisodeResult",
    "HistoryWrapper",
    "MixedReference",
    "Scenario",
    "evaluate_controller",
    "evaluate_main",
    "evaluate_scenarios",
    "load_hyperparams",
    "main",
]

ENV_ID = "BallBeam-v0"
ALGOS = ("ppo", "ppo_lstm", "sac")
# Keys of a hyperparameter block that configure the run rather than the algorithm.
RUN_KEYS = (
    "n_envs",
    "n_timesteps",
    "policy",
    "normalize",
    "frame_stack",
    "env_kwargs",
    "eval_freq",
    "eval_randomized",
    "eval_settle_weight",
    "eval_settle_scope",
    "checkpoint_freq",
    "vec_env",
    "reward",
    "residual",
)


# ---------------------------------------------------------------------------------------------
# Memory: the frame stack
# ---------------------------------------------------------------------------------------------


class HistoryWrapper(gym.Wrapper):
    """Give a policy the last ``n_stack`` observations and actions (a frame stack).

    The stack is built by :class:`controllers.ppo.ObservationHistory`, the code the deployed
    controller uses, so training and deployment see the same input. With ``base="pd"`` the
    policy is a *residual* on seed 1's PD: each frame also holds the PD's action for it, and
    the environment receives ``clip(a_pd + residual_scale · a, ±1)``
    (:meth:`controllers.ppo.ObsLayout.apply`, as deployed). The PD is rebuilt for each
    episode's plant, as :func:`evaluate_scenarios` builds it.
    """

    def __init__(
        self, env: gym.Env, n_stack: int, base: str | None = None, residual_scale: float = 0.0
    ) -> None:
        super().__init__(env)
        self.layout = ObsLayout.for_env(env, n_stack, base, residual_scale)
        self.history = ObservationHistory(self.layout)
        self.observation_space = gym.spaces.Box(
            -np.inf, np.inf, shape=(self.layout.size,), dtype=np.float32
        )
        self._base: Any = None
        self._base_action: float | None = None

    def _base_act(self, obs: np.ndarray, info: dict) -> float | None:
        if self._base is None:
            return None
        return float(np.asarray(self._base.act(obs, info), dtype=np.float64).reshape(-1)[0])

    def reset(self, **kwargs: Any) -> tuple[np.ndarray, dict]:
        obs, info = self.env.reset(**kwargs)
        self.history.reset()
        self._base = self.layout.make_base(self.env)
        self._base_action = self._base_act(obs, info)
        return self.history.push(obs, 0.0, self._base_action), info

    def step(self, action: np.ndarray) -> tuple[np.ndarray, float, bool, bool, dict]:
        value = self.layout.apply(
            self._base_action, float(np.asarray(action, dtype=np.float64).reshape(-1)[0])
        )
        applied = np.array([value], dtype=np.float32)
        obs, reward, terminated, truncated, info = self.env.step(applied)
        self._base_action = self._base_act(obs, info)
        return self.history.push(obs, value, self._base_action), reward, terminated, truncated, info


class TrainingRewardWrapper(gym.Wrapper):
    """A training reward aligned with the evaluation's mean |x − x_ref| (optional).

    ``tracking · (1 − min(|e|/scale, 1)) + precise · exp(−|e|/precise_scale)
    + tilt · (1 − a²) + smooth · (1 − (Δa/2)²)``, and ``− terminal`` once when the ball is
    lost (the episode terminates). The environment's own tracking term is a
    Gaussian of 5 mm + 100 mm: nearly flat beyond ~150 mm, so the first half of a 350 mm step
    earns almost nothing either way; a linear term rewards every millimetre gained, and the
    optional sharp term (``precise``, e.g. 0.2 over 20 mm) pays for squeezing the limit cycle
    that backlash and deadband cause near the target. The evaluation never sees this reward.

    Parameters
    ----------
    env : gymnasium.Env
    tracking : float
        Weight of the linear tracking term.
    scale : float
        Error (m) at which the linear term reaches 0.
    tilt, smooth : float
        Weights of the tilt and command-change costs (as the environment's).
    precise : float
        Weight of the sharp term (0 = off).
    precise_scale : float
        Its e-folding error, m.
    terminal : float
        Penalty for losing the ball (0 = only the lost future reward).
    """

    def __init__(
        self,
        env: gym.Env,
        tracking: float = 0.8,
        scale: float = 0.2,
        tilt: float = 0.1,
        smooth: float = 0.1,
        precise: float = 0.0,
        precise_scale: float = 0.02,
        terminal: float = 0.0,
    ) -> None:
        super().__init__(env)
        if scale <= 0 or precise_scale <= 0:
            raise ValueError(
                f"TrainingRewardWrapper: scale={scale} and precise_scale={precise_scale} must "
                "be > 0 (m)"
            )
        self.weights = (float(tracking), float(scale), float(tilt), float(smooth))
        self.precise = (float(precise), float(precise_scale))
        self.terminal = float(terminal)
        self._last = 0.0

    def reset(self, **kwargs: Any) -> tuple[np.ndarray, dict]:
        self._last = 0.0
        return self.env.reset(**kwargs)

    def step(self, action: np.ndarray) -> tuple[np.ndarray, float, bool, bool, dict]:
        obs, _, terminated, truncated, info = self.env.step(action)
        tracking, scale, tilt, smooth = self.weights
        a = float(np.clip(np.asarray(action, dtype=np.float64).reshape(-1)[0], -1.0, 1.0))
        error = abs(info["x"] - info["x_ref"])
        reward = tracking * (1.0 - min(error / scale, 1.0))
        if self.precise[0]:
            reward += self.precise[0] * math.exp(-error / self.precise[1])
        reward += tilt * (1.0 - a * a) + smooth * (1.0 - (0.5 * (a - self._last)) ** 2)
        if terminated:
            reward -= self.terminal
        self._last = a
        return obs, reward, terminated, truncated, info


# ---------------------------------------------------------------------------------------------
# Training references
# ---------------------------------------------------------------------------------------------


class MixedReference(Reference):
    """A training reference that draws a wave per episode: random steps, square or sine.

    Each episode picks ``random_steps`` (held 1.5–6 s), a square wave or a sine with a random
    amplitude, period and phase, so the policy meets steps of every size and moving targets.
    The evaluation's exact tests (seed 1's 20 s / 175 mm square and 10 s / 200 mm sine) are
    only a point inside these ranges.
    """

    name = "mixed"

    def __init__(
        self,
        weights: tuple[float, float, float] = (0.5, 0.25, 0.25),
        amplitude: tuple[float, float] = (0.05, 0.2),
        square_period: tuple[float, float] = (6.0, 24.0),
        sine_period: tuple[float, float] = (4.0, 16.0),
    ) -> None:
        total = float(sum(weights))
        self.weights = np.asarray(weights, dtype=float) / total
        self.amplitude = amplitude
        self.square_period = square_period
        self.sine_period = sine_period
        self._steps = make_reference("random_steps", {"hold_min": 1.5, "hold_max": 6.0})
        self._wave: Reference = self._steps
        self._t0 = 0.0

    def reset(self, rng: np.random.Generator) -> None:
        kind = int(rng.choice(3, p=self.weights))
        if kind == 0:
            self._steps.reset(rng)
            self._wave, self._t0 = self._steps, 0.0
            return
        name, period = ("square", self.square_period) if kind == 1 else ("sine", self.sine_period)
        p = float(rng.uniform(*period))
        self._wave = make_reference(
            name, {"amplitude": float(rng.uniform(*self.amplitude)), "period": p}
        )
        self._t0 = float(rng.uniform(0.0, p))

    def __call__(self, t: float) -> float:
        return self._wave(t + self._t0)

    def describe(self) -> dict[str, float | str]:
        return {"name": self.name}


def _env_kwargs(kwargs: dict[str, Any]) -> dict[str, Any]:
    """Turn the yml's ``env_kwargs`` into ``gymnasium.make`` arguments: ``reference: mixed``,
    and ``randomization`` given as a mapping of :class:`~ballbeam_env.env.Randomization`'s
    fields (ranges as two-element lists), e.g. ``--set
    env_kwargs.randomization.recalibrate_sensors=false``."""
    out = dict(kwargs)
    if out.get("reference") == "mixed":
        out["reference"] = MixedReference(**(out.pop("reference_kwargs", None) or {}))
    if isinstance(out.get("randomization"), dict):
        from ballbeam_env.env import Randomization

        fields = {f.name for f in dataclasses.fields(Randomization)}
        given = out["randomization"]
        unknown = sorted(set(given) - fields)
        if unknown:
            raise ValueError(
                f"env_kwargs.randomization: unknown field(s) {unknown}; allowed: {sorted(fields)}"
            )
        out["randomization"] = Randomization(
            **{k: tuple(v) if isinstance(v, list) else v for k, v in given.items()}
        )
    return out


def _worker_id(env_id: str) -> str:
    # Subprocesses start fresh: only the module-prefixed id imports (and registers) the package.
    return env_id if ":" in env_id else f"ballbeam_env:{env_id}"


def _make_env_fn(
    env_id: str,
    env_kwargs: dict[str, Any],
    n_stack: int,
    rank: int,
    reward: dict[str, float] | None = None,
    residual: dict[str, Any] | None = None,
) -> Callable[[], gym.Env]:
    def make() -> gym.Env:
        import torch
        from stable_baselines3.common.monitor import Monitor

        torch.set_num_threads(1)
        env = gym.make(_worker_id(env_id), **_env_kwargs(env_kwargs))
        if reward:
            env = TrainingRewardWrapper(env, **reward)
        env = Monitor(env)
        if residual:
            return HistoryWrapper(
                env, max(n_stack, 1), residual["base"], float(residual.get("scale", 0.5))
            )
        return HistoryWrapper(env, n_stack) if n_stack > 0 else env

    return make


# ---------------------------------------------------------------------------------------------
# Hyperparameters
# ---------------------------------------------------------------------------------------------


def load_hyperparams(
    algo: str, env_id: str = ENV_ID, path: str | Path | None = None
) -> dict[str, Any]:
    """The hyperparameter block for ``env_id`` from ``{algo}.yml``.

    Parameters
    ----------
    algo : str
        ``"ppo"``, ``"ppo_lstm"`` or ``"sac"``.
    env_id : str
        The key in the file (a ``module:`` prefix is ignored).
    path : str or Path, optional
        A yml file, or a folder holding ``{algo}.yml``. Default: the installed resource
        ``ballbeam_env.hyperparams/{algo}.yml``.

    Raises
    ------
    FileNotFoundError
        If the file does not exist (named).
    KeyError
        If the file has no block for ``env_id`` (the keys it has are listed).
    """
    import yaml

    if path is None:
        try:
            resource = resources.files("ballbeam_env.hyperparams").joinpath(f"{algo}.yml")
            text = resource.read_text(encoding="utf-8")
            source = f"ballbeam_env.hyperparams/{algo}.yml"
        except (ModuleNotFoundError, FileNotFoundError) as exc:
            raise FileNotFoundError(
                f"hyperparameters ballbeam_env.hyperparams/{algo}.yml are not installed ({exc}); "
                "pass --hyperparams train/hyperparams from a checkout"
            ) from exc
    else:
        file = Path(path)
        if file.is_dir():
            file = file / f"{algo}.yml"
        if not file.is_file():
            raise FileNotFoundError(f"hyperparameter file {str(file)!r} does not exist")
        text, source = file.read_text(encoding="utf-8"), str(file)
    data = yaml.safe_load(text) or {}
    key = env_id.split(":")[-1]
    if key not in data:
        raise KeyError(f"{source} has no block for {key!r}; it has {sorted(data)}")
    block = dict(data[key])
    block["_source"] = source
    return block


def _parse_overrides(items: Sequence[str]) -> dict[str, Any]:
    import yaml

    out: dict[str, Any] = {}
    for item in items:
        if "=" not in item:
            raise SystemExit(f"--set {item!r}: expected key=value (value in YAML)")
        key, value = item.split("=", 1)
        target = out
        *parents, leaf = key.split(".")
        for parent in parents:
            target = target.setdefault(parent, {})
        target[leaf] = yaml.safe_load(value)
    return out


def _merge(base: dict[str, Any], extra: dict[str, Any]) -> dict[str, Any]:
    out = dict(base)
    for key, value in extra.items():
        if isinstance(value, dict) and isinstance(out.get(key), dict):
            out[key] = _merge(out[key], value)
        else:
            out[key] = value
    return out


def _schedule(value: Any) -> Any:
    """``lin_3e-4`` → a linear schedule from 3e-4 to 0 (zoo style); numbers pass through."""
    if isinstance(value, str) and value.startswith("lin_"):
        start = float(value[4:])
        return lambda progress_remaining: progress_remaining * start
    return float(value) if isinstance(value, (int, float, str)) else value


def _algo_kwargs(hp: dict[str, Any]) -> dict[str, Any]:
    import torch

    kwargs = {k: v for k, v in hp.items() if k not in RUN_KEYS and not k.startswith("_")}
    for key in ("learning_rate", "clip_range"):
        if key in kwargs:
            kwargs[key] = _schedule(kwargs[key])
    for key in ("buffer_size", "learning_starts", "n_steps", "batch_size", "n_epochs"):
        if key in kwargs:
            kwargs[key] = int(kwargs[key])
    policy_kwargs = dict(kwargs.get("policy_kwargs") or {})
    activation = policy_kwargs.get("activation_fn")
    if isinstance(activation, str):
        acts = {"tanh": torch.nn.Tanh, "relu": torch.nn.ReLU, "elu": torch.nn.ELU}
        policy_kwargs["activation_fn"] = acts[activation.lower()]
    if policy_kwargs:
        kwargs["policy_kwargs"] = policy_kwargs
    return kwargs


# ---------------------------------------------------------------------------------------------
# Evaluation: one code path for every controller
# ---------------------------------------------------------------------------------------------


@dataclasses.dataclass(frozen=True)
class Scenario:
    """A fixed evaluation episode: reference, reset seed, length, randomisation."""

    name: str
    reference: str
    seed: int
    seconds: float = 60.0
    randomize: bool = False
    reference_kwargs: dict[str, float] | None = None


EVAL_SCENARIOS = (
    Scenario("square", "square", 1),  # seed 1 §5.2: 20 s period, 175 mm
    Scenario("sine", "sine", 1),  # seed 1 §5.2: 10 s period, 200 mm
    Scenario("random_steps", "random_steps", 1),
)
"""The issue's tests on the full bench without randomisation (reset seed 1, 60 s each)."""

SELECTION_SEED0 = 500
"""First reset seed of the randomised benches the training callback selects on (``eval_randomized``
of them): apart from the held-out checks' 1000–1019 and 2000–2019 (``train/evaluate.py``)."""


def selection_scenarios(n_randomized: int) -> tuple[Scenario, ...]:
    """The training callback's scenarios: :data:`EVAL_SCENARIOS`, then the same three tests on
    ``n_randomized`` randomised benches (reset seeds ``SELECTION_SEED0 + i``)."""
    if n_randomized < 0:
        raise ValueError(f"eval_randomized={n_randomized} must be an integer >= 0")
    randomized = tuple(
        Scenario(f"{s.name}@sel{i}", s.reference, SELECTION_SEED0 + i, s.seconds, True)
        for i in range(n_randomized)
        for s in EVAL_SCENARIOS
    )
    return EVAL_SCENARIOS + randomized


@dataclasses.dataclass
class EpisodeResult:
    """What one evaluation episode measured (SI units; effort in degrees of θ_cmd)."""

    scenario: str
    seed: int
    randomize: bool
    seconds: float
    lost: bool
    termination: str | None
    mean_abs_error: float
    rms_error: float
    effort_deg: float
    steps: list[dict[str, float]]
    """Square-wave transitions: t0, size, settling (2 %), overshoot, effort over 5 s."""

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)


def _finite(value: float) -> float | None:
    return float(value) if math.isfinite(value) else None


def evaluate_controller(
    controller: Any, scenario: Scenario, window_s: float = 5.0
) -> EpisodeResult:
    """Run ``controller`` for one scenario on a fresh ``BallBeam-v0``; score the episode.

    The error is |x − x_ref| every 20 ms over the whole episode; a lost ball (the episode
    ends early) is reported with the error of the steps it lasted. For every reference jump
    of at least 300 mm (the square test's 350 mm steps) the 2 % settling time, overshoot and
    the control effort (total variation of θ_cmd, degrees) over ``window_s`` after it.
    """
    steps_total = int(round(scenario.seconds / 0.02))
    env = gym.make(
        ENV_ID,
        reference=scenario.reference,
        reference_kwargs=scenario.reference_kwargs,
        randomize=scenario.randomize,
        max_episode_steps=steps_total,
    )
    try:
        if callable(getattr(controller, "rebind", None)):
            controller.rebind(env)
        obs, info = env.reset(seed=scenario.seed)
        controller.reset()
        t, x, x_ref, theta_cmd = [], [], [], []
        termination = None
        for _ in range(steps_total):
            action = controller.act(obs, info)
            obs, _, terminated, truncated, info = env.step(action)
            t.append(info["t"])
            x.append(info["x"])
            x_ref.append(info["x_ref"])
            theta_cmd.append(info["theta_cmd"])
            if terminated or truncated:
                termination = info.get("termination") or info.get("truncation")
                break
    finally:
        env.close()
    t_a, x_a, r_a = np.array(t), np.array(x), np.array(x_ref)
    cmd_deg = np.degrees(np.array(theta_cmd))
    err = x_a - r_a
    lost = termination is not None and termination != "TimeLimit"
    steps: list[dict[str, float]] = []
    jumps = np.nonzero(np.abs(np.diff(r_a)) >= 0.3)[0]
    for k in jumps:
        t0 = float(t_a[k])  # x_ref jumps between samples k and k+1: applied after t[k]
        end = np.searchsorted(t_a, t0 + window_s)
        if end - (k + 1) < 10:
            continue
        sl = slice(k, end)
        m = step_metrics(t_a[sl], x_a[sl], y0=float(r_a[k]), y_final=float(r_a[k + 1]), t0=t0)
        steps.append(
            {
                "t0": t0,
                "size": float(r_a[k + 1] - r_a[k]),
                "settling_time": _finite(m.settling_time),
                "overshoot": float(m.overshoot),
                "effort_deg": control_effort(cmd_deg[sl]),
            }
        )
    return EpisodeResult(
        scenario=scenario.name,
        seed=scenario.seed,
        randomize=scenario.randomize,
        seconds=float(len(t) * 0.02),
        lost=lost,
        termination=termination,
        mean_abs_error=float(np.mean(np.abs(err))),
        rms_error=float(np.sqrt(np.mean(err**2))),
        effort_deg=control_effort(cmd_deg) if len(cmd_deg) else 0.0,
        steps=steps,
    )


class _Rebinding:
    """Build a controller per episode environment from a factory ``f(env)``."""

    def __init__(self, factory: Callable[[Any], Any]) -> None:
        self.factory = factory
        self.inner: Any = None

    def rebind(self, env: Any) -> None:
        self.inner = self.factory(env)

    def reset(self) -> None:
        self.inner.reset()

    def act(self, obs: np.ndarray, info: dict[str, Any]) -> np.ndarray:
        return self.inner.act(obs, info)


def evaluate_scenarios(
    controller_factory: Callable[[Any], Any], scenarios: Sequence[Scenario]
) -> list[EpisodeResult]:
    """Evaluate ``controller_factory(env)`` on each scenario (a new controller per episode).

    A controller is built for each episode's environment because model-based controllers (the
    PD) take their constants from the plant they drive.
    """
    results = []
    for scenario in scenarios:
        results.append(evaluate_controller(_Rebinding(controller_factory), scenario))
    return results


SETTLING_TARGET_S = 1.5
"""The issue's 2 % settling target for the square test's 350 mm steps, s."""


DEFAULT_SETTLE_WEIGHT = 0.5
"""Weight of the settling term in the callback's score (run key ``eval_settle_weight``)."""

SETTLE_SCOPES = ("all", "nominal")
"""Run key ``eval_settle_scope``: which episodes' steps the settling term counts: every
evaluation episode's (``"all"``, the default), or those on the full bench without
randomisation only (``"nominal"``: the issue's criterion, seed 1's square test)."""


def _check_settle_scope(scope: str) -> None:
    if scope not in SETTLE_SCOPES:
        raise ValueError(f"eval_settle_scope={scope!r}: allowed values: {list(SETTLE_SCOPES)}")


def _score(
    results: Sequence[EpisodeResult],
    reference: dict[str, float],
    settle_weight: float = DEFAULT_SETTLE_WEIGHT,
    settle_scope: str = "all",
) -> float:
    """Lower is better: mean of mean|e| relative to the reference controller, +1 per lost ball,
    + ``settle_weight`` × the mean excess of the steps' 2 % settling time over 1.5 s as a
    fraction of the 5 s window (a step that does not settle in the window counts 5 s), over the
    episodes ``settle_scope`` names (:data:`SETTLE_SCOPES`)."""
    _check_settle_scope(settle_scope)
    ratios = [r.mean_abs_error / reference[r.scenario] for r in results]
    excess = [
        max(min(st["settling_time"] or 5.0, 5.0) - SETTLING_TARGET_S, 0.0) / 5.0
        for r in results
        if settle_scope == "all" or not r.randomize
        for st in r.steps
    ]
    settle = settle_weight * float(np.mean(excess)) if excess else 0.0
    return float(np.mean(ratios) + sum(r.lost for r in results) + settle)


# ---------------------------------------------------------------------------------------------
# Callbacks
# ---------------------------------------------------------------------------------------------


def _normalization(vec_env: Any) -> dict[str, Any]:
    from stable_baselines3.common.vec_env import VecNormalize

    if not isinstance(vec_env, VecNormalize) or not vec_env.norm_obs:
        return {"norm_obs": False}
    return {
        "norm_obs": True,
        "obs_mean": vec_env.obs_rms.mean.astype(float).tolist(),
        "obs_var": vec_env.obs_rms.var.astype(float).tolist(),
        "clip_obs": float(vec_env.clip_obs),
        "epsilon": float(vec_env.epsilon),
    }


def _card(model: Any, algo: str, layout: ObsLayout, run: dict[str, Any]) -> dict[str, Any]:
    return {
        "format": POLICY_FORMAT,
        "algo": algo,
        "env_id": run["env_id"],
        "env_kwargs": run["env_kwargs"],
        "layout": layout.to_dict(),
        "normalization": _normalization(model.get_env()),
        "num_timesteps": int(model.num_timesteps),
        "seed": run["seed"],
    }


def _write_text_atomic(path: Path, text: str) -> None:
    """Write ``text`` to ``path`` through a temporary file and a rename (never half a file)."""
    tmp = path.with_name(f".{path.name}.tmp")
    tmp.write_text(text, encoding="utf-8")
    os.replace(tmp, path)


def _save_atomic(save: Callable[[str], None], path: Path) -> None:
    """Call ``save(temporary path)`` (an SB3 ``save``), then rename it to ``path``."""
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.tmp")
    save(str(tmp))
    os.replace(tmp, path)


def _save_model(model: Any, path: Path, card: dict[str, Any]) -> None:
    """Save ``model`` to ``path`` (``.zip``) and its card beside it, each atomically."""
    _save_atomic(model.save, path)
    _write_text_atomic(path.with_suffix(".json"), json.dumps(card, indent=1))


def _make_callbacks(
    run: dict[str, Any], layout: ObsLayout, clock: dict[str, Any], evaluate: bool = True
) -> list:
    from stable_baselines3.common.callbacks import BaseCallback

    run_dir = Path(run["run_dir"])
    algo = run["algo"]
    n_envs = run["n_envs"]

    class CheckpointCallback(BaseCallback):
        """Model + card + VecNormalize (+ replay buffer) every ``freq`` steps, last 3 kept."""

        def __init__(self, freq: int) -> None:
            super().__init__()
            self.freq = max(int(freq) // n_envs, 1)

        def _on_step(self) -> bool:
            if self.n_calls % self.freq == 0:
                self.save()
            return True

        def save(self) -> None:
            folder = run_dir / "checkpoints"
            steps = self.model.num_timesteps
            _save_model(
                self.model,
                folder / f"model_{steps}_steps.zip",
                _card(self.model, algo, layout, run),
            )
            env = self.model.get_env()
            _save_atomic(env.save, folder / f"vecnormalize_{steps}_steps.pkl")
            if hasattr(self.model, "replay_buffer") and self.model.replay_buffer is not None:
                buffer = folder / f"replay_buffer_{steps}_steps.pkl"
                _save_atomic(self.model.save_replay_buffer, buffer)
            state = {"num_timesteps": steps, "wall_time_s": clock["elapsed"]()}
            _write_text_atomic(folder / f"state_{steps}_steps.json", json.dumps(state))
            for old in sorted(_checkpoint_steps(folder))[:-3]:
                for f in folder.glob(f"*_{old}_steps.*"):
                    f.unlink()

    class ScenarioEvalCallback(BaseCallback):
        """Evaluate on the fixed scenarios every ``freq`` steps; keep the best model."""

        def __init__(self, freq: int, scenarios: Sequence[Scenario]) -> None:
            super().__init__()
            self.freq = max(int(freq) // n_envs, 1)
            self.scenarios = tuple(scenarios)
            self.reference = _reference_scores(self.scenarios)
            best_card = run_dir / "best" / "best_model.json"
            self.best = math.inf
            if best_card.is_file():  # a resumed run keeps its best
                self.best = json.loads(best_card.read_text()).get("score", math.inf)

        def _on_step(self) -> bool:
            if self.n_calls % self.freq == 0:
                self.evaluate()
            return True

        def evaluate(self) -> float:
            norm = _normalization(self.model.get_env())
            model = self.model

            def factory(env: Any) -> LearnedController:
                return LearnedController.from_model(model, algo, layout, norm, env)

            results = evaluate_scenarios(factory, self.scenarios)
            score = _score(
                results, self.reference, run["eval_settle_weight"], run["eval_settle_scope"]
            )
            for r in results:
                self.logger.record(f"eval/{r.scenario}_mean_abs_error_mm", 1e3 * r.mean_abs_error)
                self.logger.record(f"eval/{r.scenario}_lost", int(r.lost))
            self.logger.record("eval/score", score)
            steps, wall = self.model.num_timesteps, clock["elapsed"]()
            row = {"timesteps": steps, "wall_time_s": round(wall, 1), "score": round(score, 4)}
            row.update({f"{r.scenario}_mae_mm": round(1e3 * r.mean_abs_error, 2) for r in results})
            row["lost"] = sum(r.lost for r in results)
            settling = [st["settling_time"] for r in results if not r.randomize for st in r.steps]
            # The nominal square test's worst 2 % settling, s (inf: unsettled, or no step run).
            row["settling_max_s"] = max(
                (math.inf if v is None else v for v in settling), default=math.inf
            )
            _append_csv(run_dir / "eval.csv", row)
            if score < self.best:
                self.best = score
                card = _card(model, algo, layout, run)
                card.update(score=score, wall_time_s=wall, eval=[r.to_dict() for r in results])
                card["eval_reference"] = self.reference
                _save_model(model, run_dir / "best" / "best_model.zip", card)
                _save_atomic(model.get_env().save, run_dir / "best" / "vecnormalize.pkl")
            if self.verbose or run["verbose"]:
                nominal = [r for r in results if not r.randomize]
                maes = ", ".join(f"{r.scenario} {1e3 * r.mean_abs_error:.1f}" for r in nominal)
                randomized = [r for r in results if r.randomize]
                if randomized:
                    mean = 1e3 * float(np.mean([r.mean_abs_error for r in randomized]))
                    lost = sum(r.lost for r in randomized)
                    maes += f"; {len(randomized)} randomised: {mean:.1f}, lost {lost}"
                print(
                    f"[eval] {steps} steps, {wall:.0f} s: score {score:.3f} "
                    f"(best {self.best:.3f}); mean|e| mm: {maes}",
                    flush=True,
                )
            return score

    class WallClockCallback(BaseCallback):
        """Log the cumulative wall time (TensorBoard ``time/``); stop at ``max_wall_s``.

        The budget counts the whole run (resumed sessions included); the check runs at the
        end of each rollout, so a run overshoots it by at most one rollout and its update.
        """

        def _on_rollout_end(self) -> None:
            self.logger.record("time/wall_time_s", clock["elapsed"]())

        def _on_step(self) -> bool:
            return True

        def _on_rollout_start(self) -> None:
            budget = run.get("max_wall_s")
            if budget and clock["elapsed"]() >= budget and not run.get("stopped_by_wall"):
                run["stopped_by_wall"] = self.model.num_timesteps
                if run["verbose"]:
                    print(
                        f"wall budget of {budget:.0f} s reached at {self.model.num_timesteps} "
                        "steps: stopping",
                        flush=True,
                    )
                # SB3 ends learn() when a callback's on_step returns False; a rollout start
                # cannot, so the next on_step does it.
                self.model._ballbeam_stop = True  # noqa: SLF001

        def on_step(self) -> bool:
            super().on_step()
            return not getattr(self.model, "_ballbeam_stop", False)

    callbacks = [CheckpointCallback(run["checkpoint_freq"]), WallClockCallback()]
    if evaluate:  # the PD's reference scores cost a few seconds: only when evaluating
        scenarios = selection_scenarios(run["eval_randomized"])
        callbacks.append(ScenarioEvalCallback(run["eval_freq"], scenarios))
    return callbacks


def _reference_scores(scenarios: Sequence[Scenario]) -> dict[str, float]:
    """The PD's mean |x − x_ref| on the scenarios: the yardstick of the evaluation score."""
    from controllers import make_controller

    results = evaluate_scenarios(lambda env: make_controller("pd", env), scenarios)
    return {r.scenario: r.mean_abs_error for r in results}


def _append_csv(path: Path, row: dict[str, Any]) -> None:
    new = not path.is_file()
    with path.open("a", newline="", encoding="utf-8") as f:
        writer = csv.DictWriter(f, fieldnames=list(row))
        if new:
            writer.writeheader()
        writer.writerow(row)


def _checkpoint_steps(folder: Path) -> list[int]:
    """The step counts of the complete checkpoints in ``folder``.

    A checkpoint is complete once its state file exists: it is written last, after the model,
    its normalisation statistics (and replay buffer), so a run killed in the middle of a save
    resumes from the previous checkpoint.
    """
    steps = []
    for f in folder.glob("state_*_steps.json"):
        match = re.fullmatch(r"state_(\d+)_steps\.json", f.name)
        if match and (folder / f"model_{match.group(1)}_steps.zip").is_file():
            steps.append(int(match.group(1)))
    return steps


# ---------------------------------------------------------------------------------------------
# Training entry point
# ---------------------------------------------------------------------------------------------


def library_versions() -> dict[str, str]:
    """Versions of the libraries a policy depends on."""
    import importlib.metadata as md

    out = {"python": platform.python_version()}
    for name in ("ballbeam", "numpy", "torch", "stable_baselines3", "sb3_contrib", "gymnasium"):
        try:
            out[name] = md.version(name)
        except md.PackageNotFoundError:
            out[name] = "not installed"
    out["mujoco"] = md.version("mujoco")
    return out


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="ballbeam train",
        description="Train a policy on BallBeam-v0 (full bench, domain randomisation).",
    )
    p.add_argument("--algo", choices=ALGOS, default="ppo", help="ppo (frame stack), ppo_lstm, sac")
    p.add_argument("--env", default=ENV_ID, help="environment id (the hyperparameter key)")
    p.add_argument(
        "--hyperparams",
        default=None,
        help="a yml file or a folder with {algo}.yml (default: the installed "
        "ballbeam_env.hyperparams)",
    )
    p.add_argument(
        "--set",
        nargs="*",
        default=[],
        metavar="KEY=VALUE",
        help="override hyperparameters, values in YAML (e.g. n_timesteps=2e6 gamma=0.99 "
        "env_kwargs.randomize=false)",
    )
    p.add_argument("--timesteps", type=float, default=None, help="total steps (n_timesteps)")
    p.add_argument("--n-envs", type=int, default=None, help="parallel environments (n_envs)")
    p.add_argument("--vec-env", choices=("subproc", "dummy"), default=None)
    p.add_argument("--seed", type=int, default=1)
    p.add_argument("--log-dir", default="runs", help="parent folder of the run directory")
    p.add_argument("--run-name", default=None, help="default: {algo}_seed{seed}")
    p.add_argument("--resume", action="store_true", help="continue from the last checkpoint")
    p.add_argument("--eval-freq", type=float, default=None, help="steps between evaluations")
    p.add_argument("--checkpoint-freq", type=float, default=None, help="steps between saves")
    p.add_argument(
        "--max-wall",
        type=float,
        default=None,
        metavar="SECONDS",
        help="stop training once the run's wall time reaches SECONDS (checked per rollout)",
    )
    p.add_argument("--no-eval", action="store_true", help="no evaluation callback (smoke tests)")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.add_argument(
        "--export",
        default=None,
        metavar="PATH.zip",
        help="after training, write the best model and its card (command, seed, steps, wall "
        "time, versions, scores) to PATH.zip / PATH.json",
    )
    p.add_argument("-v", "--verbose", type=int, default=1)
    return p


def main(argv: Sequence[str] | None = None) -> int:
    """Train a policy; ``argv`` are the arguments after ``ballbeam train`` (see ``--help``)."""
    import torch
    from stable_baselines3.common.utils import set_random_seed
    from stable_baselines3.common.vec_env import DummyVecEnv, SubprocVecEnv, VecNormalize

    args = build_parser().parse_args(list(argv) if argv is not None else None)
    torch.set_num_threads(1)
    command = "ballbeam train " + " ".join(
        shlex.quote(a) for a in (argv if argv is not None else sys.argv[1:])
    )

    hp = load_hyperparams(args.algo, args.env, args.hyperparams)
    hp = _merge(hp, _parse_overrides(args.set))
    if args.timesteps is not None:
        hp["n_timesteps"] = args.timesteps
    if args.n_envs is not None:
        hp["n_envs"] = args.n_envs
    if args.vec_env is not None:
        hp["vec_env"] = args.vec_env
    if args.eval_freq is not None:
        hp["eval_freq"] = args.eval_freq
    if args.checkpoint_freq is not None:
        hp["checkpoint_freq"] = args.checkpoint_freq
    n_timesteps = int(float(hp.get("n_timesteps", 1e6)))
    n_envs = int(hp.get("n_envs", 2))
    n_stack = int(hp.get("frame_stack", 1))
    env_kwargs = dict(hp.get("env_kwargs") or {})
    run_dir = Path(args.log_dir) / (args.run_name or f"{args.algo}_seed{args.seed}")
    run = {
        "algo": args.algo,
        "env_id": args.env.split(":")[-1],
        "env_kwargs": env_kwargs,
        "seed": args.seed,
        "n_envs": n_envs,
        "run_dir": str(run_dir),
        "eval_freq": int(float(hp.get("eval_freq", 100_000))),
        "eval_randomized": int(hp.get("eval_randomized", 0)),
        "eval_settle_weight": float(hp.get("eval_settle_weight", DEFAULT_SETTLE_WEIGHT)),
        "eval_settle_scope": str(hp.get("eval_settle_scope", "all")),
        "checkpoint_freq": int(float(hp.get("checkpoint_freq", 200_000))),
        "verbose": args.verbose,
        "max_wall_s": args.max_wall,
    }
    _check_settle_scope(run["eval_settle_scope"])  # before any training, not at the first eval

    checkpoint = None
    previous_wall = 0.0
    if args.resume:
        steps = _checkpoint_steps(run_dir / "checkpoints")
        if not steps:
            raise SystemExit(f"--resume: no checkpoint in {str(run_dir / 'checkpoints')!r}")
        checkpoint = max(steps)
        state_file = run_dir / "checkpoints" / f"state_{checkpoint}_steps.json"
        if state_file.is_file():
            previous_wall = float(json.loads(state_file.read_text())["wall_time_s"])
    elif (run_dir / "checkpoints").is_dir() and _checkpoint_steps(run_dir / "checkpoints"):
        raise SystemExit(
            f"{str(run_dir)!r} already holds checkpoints: pass --resume to continue it, or "
            "another --run-name"
        )
    run_dir.mkdir(parents=True, exist_ok=True)
    config = {"command": command, "hyperparams": hp, "run": run, "versions": library_versions()}
    _write_text_atomic(run_dir / "config.json", json.dumps(config, indent=1, default=str))

    set_random_seed(args.seed)
    reward = hp.get("reward") or None
    residual = hp.get("residual") or None
    fns = [_make_env_fn(args.env, env_kwargs, n_stack, i, reward, residual) for i in range(n_envs)]
    if hp.get("vec_env", "subproc") == "subproc" and n_envs > 1:
        raw = SubprocVecEnv(fns, start_method="forkserver")
    else:
        raw = DummyVecEnv(fns)
    probe = fns[0]()  # the layout as the workers see it
    layout = probe.layout if isinstance(probe, HistoryWrapper) else ObsLayout.for_env(probe, 1)
    probe.close()

    algo_cls = _algorithm_class(args.algo)
    t_start = time.perf_counter()
    clock = {"elapsed": lambda: previous_wall + time.perf_counter() - t_start}
    if checkpoint is not None:
        folder = run_dir / "checkpoints"
        venv = VecNormalize.load(str(folder / f"vecnormalize_{checkpoint}_steps.pkl"), raw)
        venv.training = True
        model = algo_cls.load(str(folder / f"model_{checkpoint}_steps.zip"), env=venv, device="cpu")
        buffer = folder / f"replay_buffer_{checkpoint}_steps.pkl"
        if buffer.is_file() and hasattr(model, "load_replay_buffer"):
            model.load_replay_buffer(str(buffer))
        if args.verbose:
            print(f"resuming {str(run_dir)!r} from {checkpoint} steps", flush=True)
    else:
        normalize = hp.get("normalize", True)
        norm_kwargs = normalize if isinstance(normalize, dict) else {}
        if normalize:
            norm_kwargs.setdefault("gamma", float(hp.get("gamma", 0.99)))
            venv = VecNormalize(raw, **norm_kwargs)
        else:
            venv = raw
        model = algo_cls(
            hp.get("policy", "MlpPolicy"),
            venv,
            seed=args.seed,
            device="cpu",
            verbose=0,
            tensorboard_log=str(run_dir / "tb"),
            **_algo_kwargs(hp),
        )
    callbacks = _make_callbacks(run, layout, clock, evaluate=not args.no_eval)
    remaining = n_timesteps - int(model.num_timesteps)
    if remaining > 0:
        model.learn(
            total_timesteps=remaining,
            callback=callbacks,
            tb_log_name=args.algo,
            reset_num_timesteps=checkpoint is None,
            progress_bar=not args.no_progress,
        )
    callbacks[0].save()  # a final checkpoint, so that --resume with more steps continues it
    final = run_dir / "final" / "final_model.zip"
    card = _card(model, args.algo, layout, run)
    card["wall_time_s"] = clock["elapsed"]()
    _save_model(model, final, card)
    _save_atomic(model.get_env().save, run_dir / "final" / "vecnormalize.pkl")
    wall = clock["elapsed"]()
    if args.verbose:
        rate = (model.num_timesteps - (checkpoint or 0)) / max(time.perf_counter() - t_start, 1e-9)
        print(
            f"trained {model.num_timesteps} steps, {wall:.0f} s wall in total "
            f"({rate:.0f} steps/s this session); run dir {str(run_dir)!r}",
            flush=True,
        )
    venv.close()
    if args.export:
        best = run_dir / "best" / "best_model.zip"
        export_policy(best if best.is_file() else final, Path(args.export), command=command)
    return 0


def _algorithm_class(algo: str) -> type:
    if algo == "ppo_lstm":
        from sb3_contrib import RecurrentPPO

        return RecurrentPPO
    import stable_baselines3

    return {"ppo": stable_baselines3.PPO, "sac": stable_baselines3.SAC}[algo]


def export_policy(source: Path, dest: Path, command: str | None = None) -> dict[str, Any]:
    """Copy a checkpoint (``.zip`` + card) to ``dest`` and complete its card for shipping.

    The card gets the training command, the run's total wall time, the library versions and
    the evaluation of the exported policy and of the PD on :data:`EVAL_SCENARIOS`.
    """
    from controllers import make_controller

    card = json.loads(source.with_suffix(".json").read_text(encoding="utf-8"))
    run_dir = source.parent.parent
    config_file = run_dir / "config.json"
    config = json.loads(config_file.read_text()) if config_file.is_file() else {}
    dest.parent.mkdir(parents=True, exist_ok=True)
    tmp = dest.with_name(f".{dest.name}.tmp")
    shutil.copyfile(source, tmp)
    os.replace(tmp, dest)
    card["training_command"] = command or config.get("command")
    card["hyperparams"] = config.get("hyperparams")
    card["versions"] = library_versions()
    card["source_checkpoint"] = str(source)
    final_card = run_dir / "final" / "final_model.json"
    if final_card.is_file():  # the whole run, beside the moment this checkpoint was taken
        final = json.loads(final_card.read_text(encoding="utf-8"))
        card["run_timesteps"] = final.get("num_timesteps")
        card["run_wall_time_s"] = final.get("wall_time_s")
    _write_text_atomic(dest.with_suffix(".json"), json.dumps(card, indent=1))
    scores = {}
    for name, factory in (
        ("ppo", lambda env: make_controller(str(dest), env)),
        ("pd", lambda env: make_controller("pd", env)),
    ):
        scores[name] = {
            r.scenario: _summary(r) for r in evaluate_scenarios(factory, EVAL_SCENARIOS)
        }
    card["evaluation"] = {"scenarios": [dataclasses.asdict(s) for s in EVAL_SCENARIOS], **scores}
    card.pop("eval", None)
    _write_text_atomic(dest.with_suffix(".json"), json.dumps(card, indent=1))
    return card


def _summary(r: EpisodeResult) -> dict[str, Any]:
    out: dict[str, Any] = {
        "mean_abs_error_m": round(r.mean_abs_error, 5),
        "lost": r.lost,
        "effort_deg": round(r.effort_deg, 1),
    }
    if r.steps:
        first = r.steps[0]
        out["first_step"] = {k: (round(v, 4) if v is not None else None) for k, v in first.items()}
    return out


# ---------------------------------------------------------------------------------------------
# Evaluation entry point: the comparison table
# ---------------------------------------------------------------------------------------------


def _controller_factory(name: str) -> Callable[[Any], Any]:
    from controllers import make_controller

    return lambda env: make_controller(name, env)


def evaluate_main(argv: Sequence[str] | None = None) -> int:
    """Print the PPO-vs-PD table on the issue's scenarios (``train/evaluate.py``)."""
    p = argparse.ArgumentParser(
        prog="train/evaluate.py", description="Compare controllers on BallBeam-v0."
    )
    p.add_argument(
        "--controllers",
        default="pd,ppo",
        help="registered names (pd, place, lqr, lqr_bench, lqr_fast, ppo) or checkpoint .zip paths",
    )
    p.add_argument("--scenarios", default="square,sine,random_steps")
    p.add_argument("--seeds", default="1", help="reset seeds for random_steps, e.g. 1,2,3")
    p.add_argument("--seconds", type=float, default=60.0)
    p.add_argument("--randomized", type=int, default=0, help="also N randomised benches")
    p.add_argument("--randomized-seed0", type=int, default=1000)
    p.add_argument("--json", default=None, help="write all results to this file")
    args = p.parse_args(list(argv) if argv is not None else None)
    import torch

    torch.set_num_threads(1)

    names = [c for c in args.controllers.split(",") if c]
    kinds = [s for s in args.scenarios.split(",") if s]
    seeds = [int(s) for s in args.seeds.split(",") if s]
    nominal = []
    for kind in kinds:
        for seed in seeds if kind == "random_steps" else seeds[:1]:
            label = kind if kind != "random_steps" or len(seeds) == 1 else f"{kind}#{seed}"
            nominal.append(Scenario(label, kind, seed, args.seconds))
    randomized = [
        Scenario(f"{kind}@rand{i}", kind, args.randomized_seed0 + i, args.seconds, True)
        for i in range(args.randomized)
        for kind in kinds
    ]
    results: dict[str, list[EpisodeResult]] = {}
    for name in names:
        t0 = time.perf_counter()
        results[name] = evaluate_scenarios(_controller_factory(name), nominal + randomized)
        print(f"# {name}: {time.perf_counter() - t0:.0f} s", file=sys.stderr, flush=True)
    print(_table(names, results, nominal, randomized))
    if args.json:
        data = {n: [r.to_dict() for r in rs] for n, rs in results.items()}
        _write_text_atomic(Path(args.json), json.dumps(data, indent=1))
    return 0


def _table(
    names: Sequence[str],
    results: dict[str, list[EpisodeResult]],
    nominal: Sequence[Scenario],
    randomized: Sequence[Scenario],
) -> str:
    lines = ["## Full bench (no randomisation): mean |x − x_ref| (mm), balls lost", ""]
    head = "| scenario | " + " | ".join(names) + " |"
    if len(names) > 1:
        head += " " + " | ".join(f"{n} vs {names[0]}" for n in names[1:]) + " |"
    lines += [head, "|" + "---|" * (head.count("|") - 1)]
    by = {n: {r.scenario: r for r in rs} for n, rs in results.items()}
    for s in nominal:
        cells = [f"{1e3 * by[n][s.name].mean_abs_error:.1f}" for n in names]
        cells = [
            c + (" LOST" if by[n][s.name].lost else "") for c, n in zip(cells, names, strict=True)
        ]
        base = by[names[0]][s.name].mean_abs_error
        rel = [f"{100 * (by[n][s.name].mean_abs_error / base - 1):+.0f} %" for n in names[1:]]
        lines.append(f"| {s.name} | " + " | ".join(cells + rel) + " |")
    squares = [s for s in nominal if s.reference == "square"]
    if squares:
        lines += ["", "## Square test, 350 mm steps (2 % band = 7 mm)", ""]
        lines += [
            "| controller | step t0 (s) | settling 2 % (s) | overshoot (%) | effort (° TV, 5 s) |",
            "|---|---|---|---|---|",
        ]
        for n in names:
            for st in by[n][squares[0].name].steps:
                ts = st["settling_time"]
                lines.append(
                    f"| {n} | {st['t0']:.1f} | {'∞' if ts is None else f'{ts:.2f}'} | "
                    f"{100 * st['overshoot']:.1f} | {st['effort_deg']:.0f} |"
                )
    if randomized:
        lines += ["", f"## {len(randomized)} randomised episodes", ""]
        lines += ["| controller | mean of mean |e| (mm) | worst (mm) | lost | wins vs first |"]
        lines += ["|---|---|---|---|---|"]
        for n in names:
            rs = [by[n][s.name] for s in randomized]
            maes = np.array([r.mean_abs_error for r in rs])
            wins = sum(
                by[n][s.name].mean_abs_error < by[names[0]][s.name].mean_abs_error
                for s in randomized
            )
            lines.append(
                f"| {n} | {1e3 * maes.mean():.1f} | {1e3 * maes.max():.1f} | "
                f"{sum(r.lost for r in rs)} | {wins}/{len(rs)} |"
            )
    return "\n".join(lines)
