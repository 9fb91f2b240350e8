"""Hyperparameters: the yml blocks keyed by environment id, ``--set`` overrides, SB3 arguments.

The files are rl-baselines3-zoo style (``ppo.yml``, ``ppo_lstm.yml``, ``sac.yml``: one block per
environment id); they ship as the resource package :data:`HYPERPARAMS_PACKAGE` (the checkout's
``train/hyperparams``). A block mixes the run's settings (:data:`RUN_KEYS`) with the
algorithm's constructor arguments (everything else).
"""

from __future__ import annotations

from collections.abc import Sequence
from importlib import resources
from pathlib import Path
from typing import Any

__all__ = [
    "ALGOS",
    "ENV_ID",
    "HYPERPARAMS_PACKAGE",
    "RUN_KEYS",
    "algo_kwargs",
    "load_hyperparams",
    "merge",
    "parse_overrides",
]

ENV_ID = "BallBeam-v0"
ALGOS = ("ppo", "ppo_lstm", "sac")
HYPERPARAMS_PACKAGE = "ballbeam_apps.training.hyperparams"
"""The installed resource package holding ``{algo}.yml``."""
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
"""Keys of a hyperparameter block that configure the run rather than the algorithm."""


def load_hyperparams(
    algo: str, env_id: str = ENV_ID, path: str | Path | None = None
) -> dict[str, Any]:
    """The hyperparameter block for ``env_id`` from ``{algo}.yml``.

    Parameters
    ----------
    algo : str
        The file's name: ``"ppo"`` (the plain policy), ``"ppo_residual"``, ``"ppo_lstm"`` or
        ``"sac"`` (``ballbeam train --config``, by default its ``--algo``).
    env_id : str
        The key in the file (a ``module:`` prefix is ignored).
    path : str or Path, optional
        A yml file, or a folder holding ``{algo}.yml``. Default: the installed resource
        ``ballbeam_apps.training.hyperparams/{algo}.yml``.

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
            resource = resources.files(HYPERPARAMS_PACKAGE).joinpath(f"{algo}.yml")
            text = resource.read_text(encoding="utf-8")
            source = f"{HYPERPARAMS_PACKAGE}/{algo}.yml"
        except FileNotFoundError as exc:
            names = sorted(
                f.name[: -len(".yml")]
                for f in resources.files(HYPERPARAMS_PACKAGE).iterdir()
                if f.name.endswith(".yml")
            )
            raise FileNotFoundError(
                f"config={algo!r}: no {HYPERPARAMS_PACKAGE}/{algo}.yml; allowed values: "
                f"{', '.join(names)}"
            ) from exc
        except ModuleNotFoundError as exc:
            raise FileNotFoundError(
                f"hyperparameters {HYPERPARAMS_PACKAGE}/{algo}.yml are not installed ({exc}); "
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


def parse_overrides(items: Sequence[str]) -> dict[str, Any]:
    """``["a.b=1", "c=[1, 2]"]`` → ``{"a": {"b": 1}, "c": [1, 2]}`` (values in YAML)."""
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


def merge(base: dict[str, Any], extra: dict[str, Any]) -> dict[str, Any]:
    """``base`` updated by ``extra``, mappings merged key by key (neither is modified)."""
    out = dict(base)
    for key, value in extra.items():
        if isinstance(value, dict) and isinstance(out.get(key), dict):
            out[key] = merge(out[key], value)
        else:
            out[key] = value
    return out


def _schedule(value: Any) -> Any:
    """``lin_3e-4`` → a linear schedule from 3e-4 to 0 (zoo style); numbers pass through."""
    if isinstance(value, str) and value.startswith("lin_"):
        start = float(value[4:])
        return lambda progress_remaining: progress_remaining * start
    return float(value) if isinstance(value, (int, float, str)) else value


def algo_kwargs(hp: dict[str, Any]) -> dict[str, Any]:
    """The algorithm's constructor arguments of a block: schedules, integers, activation."""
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
