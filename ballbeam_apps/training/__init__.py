"""Training and evaluating learned policies on ``BallBeam-v0``.

``main(argv)`` is ``ballbeam train`` and ``train/ppo.py`` (:mod:`.run`);
``evaluate_main(argv)`` is ``train/evaluate.py`` (:mod:`.compare`). The modules, each one job:

- :mod:`.config`: the yml hyperparameters (resource package ``ballbeam_apps.training.hyperparams``,
  the checkout's ``train/hyperparams``), ``--set`` overrides, the algorithm's arguments;
- :mod:`.wrappers`: the frame stack (plain or residual on a classical controller), the reward;
- :mod:`.envs`: the mixed training reference, ``env_kwargs``, the workers' env factories;
- :mod:`.free_env`: ``--vec-env free``, an env that costs nothing, to time the learner alone;
- :mod:`.evaluation`: the fixed evaluation cases, one episode's scores (through
  :func:`ballbeam_env.rollout.run_episode`), the selection score;
- :mod:`.cards`: policy cards, saving a model with its card, exporting a policy;
- :mod:`.callbacks`: checkpoints, the evaluation that keeps the best model, the wall clock;
- :mod:`.run`: ``ballbeam train``'s options and the training run;
- :mod:`.compare`: the comparison tables of ``train/evaluate.py``.

Importing this package does not import torch or stable-baselines3; training does.
"""

from ballbeam_apps.training.compare import evaluate_main
from ballbeam_apps.training.config import load_hyperparams
from ballbeam_apps.training.envs import MixedReference
from ballbeam_apps.training.evaluation import (
    EVAL_CASES,
    EpisodeResult,
    EvalCase,
    evaluate_cases,
    evaluate_controller,
    selection_cases,
)
from ballbeam_apps.training.run import main
from ballbeam_apps.training.wrappers import HistoryWrapper, TrainingRewardWrapper

__all__ = [
    "EVAL_CASES",
    "EpisodeResult",
    "EvalCase",
    "HistoryWrapper",
    "MixedReference",
    "TrainingRewardWrapper",
    "evaluate_cases",
    "evaluate_controller",
    "evaluate_main",
    "load_hyperparams",
    "main",
    "selection_cases",
]
