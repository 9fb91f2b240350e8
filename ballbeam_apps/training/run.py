"""``ballbeam train`` (``train/ppo.py``): train a learned policy on ``BallBeam-v0``.

stable-baselines3 PPO (``--algo ppo``, a frame stack of past observations and actions),
RecurrentPPO from sb3-contrib (``--algo ppo_lstm``) or SAC (``--algo sac``) on the full bench
with domain randomisation, the native vector env over the cores (``ballbeam_env.vector``;
``--vec-env subproc``: SB3's ``SubprocVecEnv``), ``VecNormalize``, seeded, with
TensorBoard logs, checkpoints and ``--resume``, a progress bar, and an evaluation callback on
fixed cases that keeps the best model. Hyperparameters: :mod:`ballbeam_apps.training.config`.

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
import json
import shlex
import sys
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from ballbeam_apps.files import atomic_write, save_atomic
from ballbeam_apps.help_format import DefaultsHelpFormatter
from ballbeam_apps.training.cards import export_policy, library_versions, make_card, save_model
from ballbeam_apps.training.config import (
    ALGOS,
    ENV_ID,
    algo_kwargs,
    load_hyperparams,
    merge,
    parse_overrides,
)
from ballbeam_apps.training.envs import make_env_fn, make_vector_env
from ballbeam_apps.training.evaluation import DEFAULT_SETTLE_WEIGHT, check_settle_scope
from ballbeam_apps.training.wrappers import HistoryWrapper
from controllers.ppo import ObsLayout, algorithm_class

__all__ = ["VEC_ENVS", "build_parser", "main"]

VEC_ENVS = ("vector", "subproc", "dummy", "free")


def build_parser() -> argparse.ArgumentParser:
    """The options of ``ballbeam train``."""
    p = argparse.ArgumentParser(
        prog="ballbeam train",
        description="Train a policy on BallBeam-v0 (full bench, domain randomisation).",
        formatter_class=DefaultsHelpFormatter,
    )
    p.add_argument("--algo", choices=ALGOS, default="ppo", help="ppo (frame stack), ppo_lstm, sac")
    p.add_argument("--env", default=ENV_ID, help="environment id (the hyperparameter key)")
    p.add_argument(
        "--hyperparams",
        default=None,
        help="a yml file or a folder with {config}.yml (default: the installed "
        "ballbeam_apps.training.hyperparams)",
    )
    p.add_argument(
        "--config",
        default=None,
        metavar="NAME",
        help="which {NAME}.yml: ppo (the plain policy), ppo_residual (the residual on "
        "lqr_fast), ppo_lstm, sac (default: the --algo's name)",
    )
    p.add_argument(
        "--set",
        nargs="*",
        default=[],
        metavar="KEY=VALUE",
        help="override hyperparameters, values in YAML (e.g. n_timesteps=2e6 gamma=0.99 "
        "env_kwargs.randomize=false)",
    )
    p.add_argument(
        "--timesteps", type=float, default=None, help="total steps (default: the yml's n_timesteps)"
    )
    p.add_argument(
        "--n-envs", type=int, default=None, help="parallel environments (default: the yml's n_envs)"
    )
    p.add_argument(
        "--vec-env",
        choices=VEC_ENVS,
        default=None,
        help="vector: all benches in this process (ballbeam_env.vector, threads); subproc: "
        "SB3's SubprocVecEnv of single envs; dummy: SB3's DummyVecEnv; free: an env that "
        "costs nothing and teaches nothing, to time the learner alone (default: the yml's "
        "vec_env, else vector)",
    )
    p.add_argument(
        "--workers",
        type=int,
        default=None,
        help="threads of the vector env (default: all cores)",
    )
    p.add_argument("--seed", type=int, default=1, help="RNG seed of the run")
    p.add_argument("--log-dir", default="runs", help="parent folder of the run directory")
    p.add_argument("--run-name", default=None, help="default: {config}_seed{seed}")
    p.add_argument("--resume", action="store_true", help="continue from the last checkpoint")
    p.add_argument(
        "--eval-freq",
        type=float,
        default=None,
        help="steps between evaluations (default: the yml's eval_freq)",
    )
    p.add_argument(
        "--checkpoint-freq",
        type=float,
        default=None,
        help="steps between saves (default: the yml's checkpoint_freq)",
    )
    p.add_argument(
        "--max-wall",
        type=float,
        default=None,
        metavar="SECONDS",
        help="stop training once the run's wall time reaches SECONDS (checked per rollout; "
        "default: no limit)",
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
    p.add_argument("-v", "--verbose", type=int, default=1, help="0: silent; 1: start and end lines")
    return p


def _hyperparams(args: argparse.Namespace) -> dict[str, Any]:
    """The yml block, ``--set`` overrides, then the options that name a hyperparameter."""
    config = args.config or args.algo
    hp = merge(load_hyperparams(config, args.env, args.hyperparams), parse_overrides(args.set))
    for option, key in (
        ("timesteps", "n_timesteps"),
        ("n_envs", "n_envs"),
        ("vec_env", "vec_env"),
        ("eval_freq", "eval_freq"),
        ("checkpoint_freq", "checkpoint_freq"),
    ):
        if getattr(args, option) is not None:
            hp[key] = getattr(args, option)
    return hp


def _run_settings(args: argparse.Namespace, hp: dict[str, Any], run_dir: Path) -> dict[str, Any]:
    """What the callbacks and the cards need of the run (written to ``config.json``)."""
    run = {
        "algo": args.algo,
        "env_id": args.env.split(":")[-1],
        "env_kwargs": dict(hp.get("env_kwargs") or {}),
        "seed": args.seed,
        "n_envs": int(hp.get("n_envs", 2)),
        "vec_env": vec_env_kind(hp),
        "run_dir": str(run_dir),
        "eval_freq": int(float(hp.get("eval_freq", 100_000))),
        "eval_randomized": int(hp.get("eval_randomized", 0)),
        "eval_settle_weight": float(hp.get("eval_settle_weight", DEFAULT_SETTLE_WEIGHT)),
        "eval_settle_scope": str(hp.get("eval_settle_scope", "all")),
        "checkpoint_freq": int(float(hp.get("checkpoint_freq", 200_000))),
        "verbose": args.verbose,
        "max_wall_s": args.max_wall,
    }
    check_settle_scope(run["eval_settle_scope"])  # before any training, not at the first eval
    return run


def _resume_point(args: argparse.Namespace, run_dir: Path) -> tuple[int | None, float]:
    """(checkpoint to resume from or None, the wall time the run had spent by then)."""
    from ballbeam_apps.training.callbacks import checkpoint_steps

    folder = run_dir / "checkpoints"
    if not args.resume:
        if folder.is_dir() and checkpoint_steps(folder):
            raise SystemExit(
                f"{str(run_dir)!r} already holds checkpoints: pass --resume to continue it, or "
                "another --run-name"
            )
        return None, 0.0
    steps = checkpoint_steps(folder)
    if not steps:
        raise SystemExit(f"--resume: no checkpoint in {str(folder)!r}")
    checkpoint = max(steps)
    state_file = folder / f"state_{checkpoint}_steps.json"
    previous_wall = 0.0
    if state_file.is_file():
        previous_wall = float(json.loads(state_file.read_text())["wall_time_s"])
    return checkpoint, previous_wall


def vec_env_kind(hp: dict[str, Any]) -> str:
    """The vector env a run uses: the yml's or the option's ``vec_env``, else ``vector``."""
    kind = hp.get("vec_env") or "vector"
    if kind not in VEC_ENVS:
        raise SystemExit(f"vec_env={kind!r}; allowed: {', '.join(VEC_ENVS)}")
    return kind


def _vec_env(
    args: argparse.Namespace, hp: dict[str, Any], run: dict[str, Any]
) -> tuple[Any, ObsLayout]:
    """The raw vector env of the training workers and the policy's observation layout."""
    from stable_baselines3.common.vec_env import DummyVecEnv, SubprocVecEnv

    n_envs, n_stack = run["n_envs"], int(hp.get("frame_stack", 1))
    reward = hp.get("reward") or None
    residual = hp.get("residual") or None
    if run["vec_env"] == "vector":
        workers = getattr(args, "workers", None)
        return make_vector_env(
            args.env, run["env_kwargs"], n_envs, n_stack, reward, residual, workers
        )
    fns = [
        make_env_fn(args.env, run["env_kwargs"], n_stack, i, reward, residual)
        for i in range(n_envs)
    ]
    probe = fns[0]()  # the layout as the workers see it
    layout = probe.layout if isinstance(probe, HistoryWrapper) else ObsLayout.for_env(probe, 1)
    if run["vec_env"] == "free":  # the learner alone (ballbeam perf)
        from ballbeam_apps.training.free_env import FreeVecEnv

        raw = FreeVecEnv(n_envs, probe.observation_space, probe.action_space)
    elif run["vec_env"] == "subproc" and n_envs > 1:
        raw = SubprocVecEnv(fns, start_method="forkserver")
    else:
        raw = DummyVecEnv(fns)
    probe.close()
    return raw, layout


def _model(
    args: argparse.Namespace,
    hp: dict[str, Any],
    raw: Any,
    run_dir: Path,
    checkpoint: int | None,
) -> tuple[Any, Any]:
    """(model, its VecNormalize-wrapped env): loaded from ``checkpoint``, or new."""
    from stable_baselines3.common.vec_env import VecNormalize

    algo_cls = algorithm_class(args.algo)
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
        return model, venv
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
        **algo_kwargs(hp),
    )
    return model, venv


def main(argv: Sequence[str] | None = None) -> int:
    """Train a policy; ``argv`` are the arguments after ``ballbeam train`` (see ``--help``)."""
    import torch
    from stable_baselines3.common.utils import set_random_seed

    from ballbeam_apps.training.callbacks import make_callbacks

    args = build_parser().parse_args(list(argv) if argv is not None else None)
    torch.set_num_threads(1)
    command = "ballbeam train " + " ".join(
        shlex.quote(a) for a in (argv if argv is not None else sys.argv[1:])
    )
    hp = _hyperparams(args)
    n_timesteps = int(float(hp.get("n_timesteps", 1e6)))
    run_dir = Path(args.log_dir) / (args.run_name or f"{args.config or args.algo}_seed{args.seed}")
    run = _run_settings(args, hp, run_dir)
    checkpoint, previous_wall = _resume_point(args, run_dir)
    run_dir.mkdir(parents=True, exist_ok=True)
    config = {"command": command, "hyperparams": hp, "run": run, "versions": library_versions()}
    with atomic_write(run_dir / "config.json") as f:
        f.write(json.dumps(config, indent=1, default=str))

    if args.verbose:
        source = args.hyperparams or "the installed ballbeam_apps.training.hyperparams"
        budget = f", wall budget {args.max_wall:.0f} s" if args.max_wall else ""
        start = f"from {checkpoint} steps" if checkpoint is not None else "new run"
        print(
            f"ballbeam train: {args.algo} on {run['env_id']} ({source}, {run['n_envs']} envs, "
            f"seed {args.seed}), {n_timesteps} steps{budget}; {start} in {str(run_dir)!r}; "
            f"vec env: {run['vec_env']}",
            flush=True,
        )
    set_random_seed(args.seed)
    raw, layout = _vec_env(args, hp, run)
    t_start = time.perf_counter()
    clock = {"elapsed": lambda: previous_wall + time.perf_counter() - t_start}
    model, venv = _model(args, hp, raw, run_dir, checkpoint)
    # Our own progress bar (not SB3's): it shows the evaluations too.
    callbacks = make_callbacks(
        run, layout, clock, evaluate=not args.no_eval, progress=not args.no_progress
    )
    remaining = n_timesteps - int(model.num_timesteps)
    learn_start, learned_from = time.perf_counter(), int(model.num_timesteps)
    if remaining > 0:
        model.learn(
            total_timesteps=remaining,
            callback=callbacks,
            tb_log_name=args.algo,
            reset_num_timesteps=checkpoint is None,
            progress_bar=False,
        )
    learn_s = time.perf_counter() - learn_start
    learn_rate = (model.num_timesteps - learned_from) / max(learn_s, 1e-9)
    if remaining > 0:  # a final checkpoint, so that --resume with more steps continues it
        callbacks[0].save()  # (a run resumed at its end has its checkpoint already)
    final = run_dir / "final" / "final_model.zip"
    card = make_card(model, args.algo, layout, run)
    card["wall_time_s"] = clock["elapsed"]()
    save_model(model, final, card)
    save_atomic(model.get_env().save, run_dir / "final" / "vecnormalize.pkl")
    wall = clock["elapsed"]()
    if args.verbose:
        rate = (model.num_timesteps - (checkpoint or 0)) / max(time.perf_counter() - t_start, 1e-9)
        print(
            f"trained {model.num_timesteps} steps, {wall:.0f} s wall in total "
            f"({rate:.0f} steps/s this session, {learn_rate:.0f} steps/s in learn: rollouts and "
            f"updates); run dir {str(run_dir)!r}",
            flush=True,
        )
    venv.close()
    if args.export:
        best = run_dir / "best" / "best_model.zip"
        export_policy(best if best.is_file() else final, Path(args.export), command=command)
    return 0
