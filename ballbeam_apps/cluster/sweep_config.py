"""A sweep's configuration (``ballbeam sweep CONFIG``): what every trial of ``ballbeam train``
gets, what varies, how the trials are chosen and stopped.

A YAML file (every key optional but ``space``)::

    algo: ppo                   # ballbeam train --algo
    hyperparams: null           # --hyperparams (default: the installed ones); a relative
                                # path is the configuration file's (trials run elsewhere)
    timesteps: 20000            # --timesteps of every trial
    eval_freq: 5000             # --eval-freq: the score Tune sees, once per evaluation
    max_wall: 1500              # --max-wall of every trial, s
    set: {n_envs: 1}            # --set of every trial (YAML values)
    train_args: [--vec-env, dummy]   # more ballbeam train options, as given (not those
                                # the sweep sets: --seed, --timesteps, --log-dir, ...)
    space:                      # what varies: seed, timesteps, or any --set key (a.b = nested)
      seed: {grid: [1, 2]}
      learning_rate: {loguniform: [1.0e-4, 1.0e-3]}
      policy_kwargs.net_arch: {choice: [[64, 64], [128, 128]]}
    search: grid                # grid (every combination of the grid values, `samples`
                                # times) or optuna (Ray Tune's OptunaSearch, `samples` trials)
    samples: 1
    seed: 0                     # the Optuna sampler's seed
    early_stopping:             # ASHA on the evaluation score; `false`: none
      grace_period: 1           # evaluations a trial gets before it can be stopped
      reduction_factor: 2
      max_t: 100

Distributions: ``grid``, ``choice`` (lists of values), ``uniform``, ``loguniform`` (``[low,
high]``), ``randint`` (``[low, high)``). With ``search: optuna`` a ``grid`` is a ``choice``.
The score is ``eval.csv``'s ``score`` (lower is better; :mod:`ballbeam_apps.training.evaluation`).
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import re
from pathlib import Path
from typing import Any

__all__ = ["DISTRIBUTIONS", "METRIC", "MODE", "SEARCHES", "SweepConfig", "load_sweep"]

DISTRIBUTIONS = ("grid", "choice", "uniform", "loguniform", "randint")
SEARCHES = ("grid", "optuna")
METRIC, MODE = "score", "min"
"""The column of the trials' ``eval.csv`` that Tune ranks and stops on, and its direction."""
_KEYS = (
    "algo",
    "hyperparams",
    "timesteps",
    "eval_freq",
    "max_wall",
    "set",
    "train_args",
    "space",
    "search",
    "samples",
    "seed",
    "early_stopping",
)
_STOPPING = ("grace_period", "reduction_factor", "max_t")
_SET_BY_SWEEP = {
    "--algo": "algo",
    "--hyperparams": "hyperparams",
    "--timesteps": "timesteps",
    "--eval-freq": "eval_freq",
    "--max-wall": "max_wall",
    "--set": "set",
    "--seed": "space.seed",
    "--log-dir": "--out of ballbeam sweep",
    "--run-name": "the trial's parameters",
    "--resume": "ballbeam sweep --resume",
    "--export": "best.json's best_model",
}
"""``ballbeam train`` options a sweep sets itself, and where to set them instead."""


@dataclasses.dataclass(frozen=True)
class SweepConfig:
    """A checked sweep configuration (see the module doc for each field)."""

    space: dict[str, dict[str, list[Any]]]
    algo: str = "ppo"
    hyperparams: str | None = None
    timesteps: float | None = None
    eval_freq: float | None = None
    max_wall: float | None = None
    set: dict[str, Any] = dataclasses.field(default_factory=dict)
    train_args: tuple[str, ...] = ()
    search: str = "grid"
    samples: int = 1
    seed: int = 0
    early_stopping: dict[str, float] | None = dataclasses.field(
        default_factory=lambda: {"grace_period": 1, "reduction_factor": 2, "max_t": 100}
    )
    source: str = ""

    def __post_init__(self) -> None:
        where = self.source or "the sweep configuration"
        if not isinstance(self.space, dict) or not self.space:
            raise ValueError(f"{where}: `space` must map at least one key to a distribution")
        for key, spec in self.space.items():
            if not (
                isinstance(spec, dict) and len(spec) == 1 and next(iter(spec)) in DISTRIBUTIONS
            ):
                raise ValueError(
                    f"{where}: space.{key}={spec!r} must be one of {{grid|choice: [values]}}, "
                    "{uniform|loguniform|randint: [low, high]}"
                )
            ((kind, values),) = spec.items()
            if not isinstance(values, list) or not values:
                raise ValueError(f"{where}: space.{key}.{kind} must be a non-empty list")
            if kind in ("uniform", "loguniform", "randint") and len(values) != 2:
                raise ValueError(f"{where}: space.{key}.{kind} must be [low, high]")
        if self.search not in SEARCHES:
            raise ValueError(f"{where}: search={self.search!r}; allowed: {', '.join(SEARCHES)}")
        if self.search == "grid" and any(next(iter(s)) != "grid" for s in self.space.values()):
            raise ValueError(
                f"{where}: search: grid takes only grid values; use search: optuna to sample "
                "choice, uniform, loguniform or randint"
            )
        for arg in self.train_args:
            option = arg.split("=", 1)[0]
            if option in _SET_BY_SWEEP:
                raise ValueError(
                    f"{where}: train_args: {option} is the sweep's to set; use "
                    f"{_SET_BY_SWEEP[option]} instead"
                )
        if not (isinstance(self.samples, int) and self.samples >= 1):
            raise ValueError(f"{where}: samples={self.samples!r} must be an integer >= 1")
        if self.early_stopping is not None:
            unknown = set(self.early_stopping) - set(_STOPPING)
            if unknown:
                raise ValueError(
                    f"{where}: early_stopping: unknown {sorted(unknown)}; allowed: "
                    f"{', '.join(_STOPPING)}, or false"
                )

    def param_space(self) -> dict[str, Any]:
        """The space as Ray Tune's (``tune.grid_search``, ``tune.choice`` …)."""
        from ray import tune

        space: dict[str, Any] = {}
        for key, spec in self.space.items():
            ((kind, values),) = spec.items()
            if kind == "grid":
                kind = "grid_search" if self.search == "grid" else "choice"
            if kind in ("grid_search", "choice"):
                space[key] = getattr(tune, kind)(values)
            else:
                space[key] = getattr(tune, kind)(*values)
        return space

    def train_argv(self, params: dict[str, Any], log_dir: Path, run_name: str) -> list[str]:
        """The ``ballbeam train`` arguments of the trial with ``params``."""
        params = dict(params)
        argv = ["--algo", self.algo, "--log-dir", str(log_dir), "--run-name", run_name]
        seed = params.pop("seed", None)
        timesteps = params.pop("timesteps", self.timesteps)
        for option, value in (
            ("--seed", seed),
            ("--timesteps", timesteps),
            ("--eval-freq", self.eval_freq),
            ("--max-wall", self.max_wall),
            ("--hyperparams", self.hyperparams),
        ):
            if value is not None:
                argv += [option, str(value)]
        sets = {**_flatten(self.set), **params}
        if sets:
            argv += ["--set", *(f"{k}={json.dumps(v)}" for k, v in sets.items())]
        return argv + list(self.train_args) + ["--no-progress"]


def _flatten(mapping: dict[str, Any], prefix: str = "") -> dict[str, Any]:
    out: dict[str, Any] = {}
    for key, value in mapping.items():
        if isinstance(value, dict):
            out.update(_flatten(value, f"{prefix}{key}."))
        else:
            out[f"{prefix}{key}"] = value
    return out


def run_name(params: dict[str, Any], trial_id: str = "") -> str:
    """A trial's run folder name: readable, made from its parameters and its Tune trial id
    (two trials may draw the same parameters: ``samples`` > 1, or Optuna), stable on resume."""
    text = json.dumps(params, sort_keys=True, default=str)
    slug = "_".join(f"{k.split('.')[-1]}{v}" for k, v in sorted(params.items()))
    slug = re.sub(r"[^A-Za-z0-9.+-]+", "-", slug).strip("-")[:60]
    trial = re.sub(r"[^A-Za-z0-9]+", "", trial_id)
    return f"{slug}_{hashlib.sha256(text.encode()).hexdigest()[:8]}" + (
        f"_{trial}" if trial else ""
    )


def load_sweep(path: str | Path) -> SweepConfig:
    """Read and check a sweep configuration file (``ValueError`` naming what is wrong)."""
    import yaml

    file = Path(path)
    if not file.is_file():
        raise ValueError(f"sweep configuration {str(file)!r} does not exist")
    data = yaml.safe_load(file.read_text(encoding="utf-8")) or {}
    if not isinstance(data, dict):
        raise ValueError(f"{file}: expected a mapping of {', '.join(_KEYS)}")
    unknown = sorted(set(data) - set(_KEYS))
    if unknown:
        raise ValueError(f"{file}: unknown key(s) {unknown}; allowed: {', '.join(_KEYS)}")
    if data.get("early_stopping") is False:
        data["early_stopping"] = None
    elif "early_stopping" in data:
        data["early_stopping"] = {"grace_period": 1, "reduction_factor": 2, "max_t": 100} | dict(
            data["early_stopping"] or {}
        )
    data["train_args"] = tuple(str(a) for a in data.get("train_args") or ())
    if data.get("hyperparams") is not None:
        data["hyperparams"] = _hyperparams_path(file, str(data["hyperparams"]))
    return SweepConfig(**data, source=str(file))


def _hyperparams_path(config: Path, given: str) -> str:
    """``hyperparams`` as an absolute path: a relative one is taken from the configuration
    file's folder, since each trial runs ``ballbeam train`` in a folder of its own."""
    path = Path(given).expanduser()
    if not path.is_absolute():
        path = config.resolve().parent / path
    if not path.exists():
        raise ValueError(
            f"{config}: hyperparams {given!r} does not exist (as {str(path)!r}; a relative "
            "path is taken from the configuration file's folder)"
        )
    return str(path.resolve())
