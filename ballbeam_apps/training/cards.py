"""Policy cards written by training: a checkpoint's card, saving a model with it, exporting.

A card (format :data:`controllers.ppo.POLICY_FORMAT`) is the JSON beside a model's ``.zip``:
what :class:`controllers.ppo.LearnedController` needs to act (algorithm, observation layout,
normalisation statistics) and what the run was (seed, steps; for an exported policy the
command, hyperparameters, versions and evaluation).
"""

from __future__ import annotations

import dataclasses
import json
import shutil
from pathlib import Path
from typing import Any

from ballbeam_apps.files import atomic_write, save_atomic, versions
from ballbeam_apps.training.evaluation import EVAL_CASES, EpisodeResult, evaluate_cases
from controllers.ppo import POLICY_FORMAT, ObsLayout

__all__ = ["VERSION_PACKAGES", "export_policy", "library_versions", "make_card", "save_model"]

VERSION_PACKAGES = (
    "ballbeam",
    "numpy",
    "torch",
    "stable_baselines3",
    "sb3_contrib",
    "gymnasium",
    "mujoco",
)
"""The packages whose versions a card and a run's ``config.json`` record (and Python's)."""


def library_versions() -> dict[str, str]:
    """Versions of Python and of the libraries a policy depends on."""
    return versions(VERSION_PACKAGES)


def normalization(vec_env: Any) -> dict[str, Any]:
    """The ``VecNormalize`` observation statistics of ``vec_env`` (``norm_obs: False`` if none)."""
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


def make_card(model: Any, algo: str, layout: ObsLayout, run: dict[str, Any]) -> dict[str, Any]:
    """The card of ``model`` now: algorithm, env, layout, normalisation, steps, seed."""
    return {
        "format": POLICY_FORMAT,
        "algo": algo,
        "env_id": run["env_id"],
        "env_kwargs": run["env_kwargs"],
        "layout": layout.to_dict(),
        "normalization": normalization(model.get_env()),
        "num_timesteps": int(model.num_timesteps),
        "seed": run["seed"],
    }


def write_card(path: Path, card: dict[str, Any]) -> None:
    """Write ``card`` as the JSON beside the model ``path`` (atomically)."""
    with atomic_write(path.with_suffix(".json")) as f:
        f.write(json.dumps(card, indent=1))


def save_model(model: Any, path: Path, card: dict[str, Any]) -> None:
    """Save ``model`` to ``path`` (``.zip``) and its card beside it, each atomically."""
    save_atomic(model.save, path)
    write_card(path, card)


def export_policy(source: Path, dest: Path, command: str | None = None) -> dict[str, Any]:
    """Copy a checkpoint (``.zip`` + card) to ``dest`` and complete its card for shipping.

    The card gets the training command, the run's total wall time, the library versions and
    the evaluation of the exported policy and of the PD on :data:`EVAL_CASES`.
    """
    from controllers import make_controller

    card = json.loads(source.with_suffix(".json").read_text(encoding="utf-8"))
    run_dir = source.parent.parent
    config_file = run_dir / "config.json"
    config = json.loads(config_file.read_text()) if config_file.is_file() else {}
    save_atomic(lambda tmp: shutil.copyfile(source, tmp), dest)
    card["training_command"] = command or config.get("command")
    card["hyperparams"] = config.get("hyperparams")
    card["versions"] = library_versions()
    card["source_checkpoint"] = str(source)
    final_card = run_dir / "final" / "final_model.json"
    if final_card.is_file():  # the whole run, beside the moment this checkpoint was taken
        final = json.loads(final_card.read_text(encoding="utf-8"))
        card["run_timesteps"] = final.get("num_timesteps")
        card["run_wall_time_s"] = final.get("wall_time_s")
    write_card(dest, card)
    scores = {}
    for name, factory in (
        ("ppo", lambda env: make_controller(str(dest), env)),
        ("pd", lambda env: make_controller("pd", env)),
    ):
        scores[name] = {r.scenario: _summary(r) for r in evaluate_cases(factory, EVAL_CASES)}
    card["evaluation"] = {"scenarios": [dataclasses.asdict(c) for c in EVAL_CASES], **scores}
    card.pop("eval", None)
    write_card(dest, card)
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
