"""The training run's callbacks: checkpoints, the evaluation that keeps the best model, the clock.

Imported by :func:`ballbeam_apps.training.run.main` only (it needs stable-baselines3). Every
callback shares the run's settings (``run``: the dict written to ``config.json``), the policy's
observation layout and the run's wall clock (``clock["elapsed"]()``: seconds over every
session of a resumed run).
"""

from __future__ import annotations

import csv
import json
import math
import re
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
from stable_baselines3.common.callbacks import BaseCallback

from ballbeam_apps.files import atomic_write, save_atomic
from ballbeam_apps.training.cards import make_card, normalization, save_model
from ballbeam_apps.training.evaluation import (
    EvalCase,
    evaluate_cases,
    reference_scores,
    score,
    selection_cases,
)
from controllers.ppo import LearnedController, ObsLayout

__all__ = [
    "CheckpointCallback",
    "EvalCallback",
    "ProgressCallback",
    "WallClockCallback",
    "checkpoint_steps",
    "make_callbacks",
]

KEEP_CHECKPOINTS = 3
"""Complete checkpoints kept in ``checkpoints/`` (older ones are deleted)."""


def checkpoint_steps(folder: Path) -> list[int]:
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


def _append_csv(path: Path, row: dict[str, Any]) -> None:
    new = not path.is_file()
    with path.open("a", newline="", encoding="utf-8") as f:
        writer = csv.DictWriter(f, fieldnames=list(row))
        if new:
            writer.writeheader()
        writer.writerow(row)


class CheckpointCallback(BaseCallback):
    """Model + card + VecNormalize (+ replay buffer) every ``freq`` steps, the last 3 kept."""

    def __init__(
        self, run: dict[str, Any], layout: ObsLayout, clock: dict[str, Any], freq: int
    ) -> None:
        super().__init__()
        self.run, self.layout, self.clock = run, layout, clock
        self.folder = Path(run["run_dir"]) / "checkpoints"
        self.freq = max(int(freq) // run["n_envs"], 1)

    def _on_step(self) -> bool:
        if self.n_calls % self.freq == 0:
            self.save()
        return True

    def save(self) -> None:
        """Write a checkpoint now; its state file last (it marks the checkpoint complete)."""
        folder, steps = self.folder, self.model.num_timesteps
        card = make_card(self.model, self.run["algo"], self.layout, self.run)
        save_model(self.model, folder / f"model_{steps}_steps.zip", card)
        save_atomic(self.model.get_env().save, folder / f"vecnormalize_{steps}_steps.pkl")
        if getattr(self.model, "replay_buffer", None) is not None:
            buffer = folder / f"replay_buffer_{steps}_steps.pkl"
            save_atomic(self.model.save_replay_buffer, buffer)
        state = {"num_timesteps": steps, "wall_time_s": self.clock["elapsed"]()}
        with atomic_write(folder / f"state_{steps}_steps.json") as f:
            f.write(json.dumps(state))
        for old in sorted(checkpoint_steps(folder))[:-KEEP_CHECKPOINTS]:
            for file in folder.glob(f"*_{old}_steps.*"):
                file.unlink()


class ProgressCallback(BaseCallback):
    """The training's progress bar (tqdm), which also shows the evaluations as they run.

    Stable-Baselines3's own bar (``learn(progress_bar=True)``) stands still at its last count
    while a callback evaluates; this one says ``evaluating 3/9: square@sel0`` (or ``PD
    reference``) meanwhile, then goes back to ``training``.
    """

    def __init__(self) -> None:
        super().__init__()
        self.bar: Any = None

    def _on_training_start(self) -> None:
        from tqdm import tqdm

        total = int(self.locals["total_timesteps"]) - int(self.model.num_timesteps)
        self.bar = tqdm(total=max(total, 0), desc="training", unit="step", dynamic_ncols=True)

    def _on_step(self) -> bool:
        if self.bar is not None:
            self.bar.update(self.training_env.num_envs)
        return True

    def _on_training_end(self) -> None:
        if self.bar is not None:
            self.bar.close()
            self.bar = None

    def status(
        self, done: int, total: int, case: EvalCase | None, what: str = "evaluating"
    ) -> None:
        """A ``progress`` hook of :func:`~ballbeam_apps.training.evaluation.evaluate_cases`."""
        if self.bar is None:
            return
        if case is None:
            self.bar.set_description_str("training", refresh=True)
        else:
            self.bar.set_description_str(f"{what} {done + 1}/{total}: {case.name}", refresh=True)


class EvalCallback(BaseCallback):
    """Evaluate on fixed cases every ``freq`` steps; keep the best model (``best/``).

    The PD's reference scores are computed when training starts, shown on the progress bar
    (``progress``) as the evaluations are.
    """

    def __init__(
        self,
        run: dict[str, Any],
        layout: ObsLayout,
        clock: dict[str, Any],
        freq: int,
        cases: Sequence[EvalCase],
        progress: ProgressCallback | None = None,
    ) -> None:
        super().__init__()
        self.run, self.layout, self.clock = run, layout, clock
        self.run_dir = Path(run["run_dir"])
        self.freq = max(int(freq) // run["n_envs"], 1)
        self.cases = tuple(cases)
        self.progress = progress
        self.reference: dict[str, float] | None = None
        best_card = self.run_dir / "best" / "best_model.json"
        self.best = math.inf
        if best_card.is_file():  # a resumed run keeps its best
            self.best = json.loads(best_card.read_text()).get("score", math.inf)

    def _hook(self, what: str) -> Any:
        if self.progress is None:
            return None
        return lambda done, total, case: self.progress.status(done, total, case, what)

    def _on_training_start(self) -> None:
        if self.reference is None:
            self.reference = reference_scores(self.cases, self._hook("PD reference"))

    def _on_step(self) -> bool:
        if self.n_calls % self.freq == 0:
            self.evaluate()
        return True

    def evaluate(self) -> float:
        """Score the current model; log it, append a row to ``eval.csv``, keep it if best."""
        run, model, algo, layout = self.run, self.model, self.run["algo"], self.layout
        norm = normalization(model.get_env())

        def factory(env: Any) -> LearnedController:
            return LearnedController.from_model(model, algo, layout, norm, env)

        if self.reference is None:  # evaluate() called outside learn()
            self.reference = reference_scores(self.cases, self._hook("PD reference"))
        results = evaluate_cases(factory, self.cases, self._hook("evaluating"))
        value = score(results, self.reference, run["eval_settle_weight"], run["eval_settle_scope"])
        for r in results:
            self.logger.record(f"eval/{r.scenario}_mean_abs_error_mm", 1e3 * r.mean_abs_error)
            self.logger.record(f"eval/{r.scenario}_lost", int(r.lost))
        self.logger.record("eval/score", value)
        steps, wall = model.num_timesteps, self.clock["elapsed"]()
        row = {"timesteps": steps, "wall_time_s": round(wall, 1), "score": round(value, 4)}
        row.update({f"{r.scenario}_mae_mm": round(1e3 * r.mean_abs_error, 2) for r in results})
        row["lost"] = sum(r.lost for r in results)
        settling = [st["settling_time"] for r in results if not r.randomize for st in r.steps]
        # The nominal square test's worst 2 % settling, s (inf: unsettled, or no step run).
        row["settling_max_s"] = max(
            (math.inf if v is None else v for v in settling), default=math.inf
        )
        _append_csv(self.run_dir / "eval.csv", row)
        if value < self.best:
            self.best = value
            card = make_card(model, algo, layout, run)
            card.update(score=value, wall_time_s=wall, eval=[r.to_dict() for r in results])
            card["eval_reference"] = self.reference
            save_model(model, self.run_dir / "best" / "best_model.zip", card)
            save_atomic(model.get_env().save, self.run_dir / "best" / "vecnormalize.pkl")
        if self.verbose or run["verbose"]:
            nominal = [r for r in results if not r.randomize]
            maes = ", ".join(f"{r.scenario} {1e3 * r.mean_abs_error:.1f}" for r in nominal)
            randomized = [r for r in results if r.randomize]
            if randomized:
                mean = 1e3 * float(np.mean([r.mean_abs_error for r in randomized]))
                lost = sum(r.lost for r in randomized)
                maes += f"; {len(randomized)} randomised: {mean:.1f}, lost {lost}"
            print(
                f"[eval] {steps} steps, {wall:.0f} s: score {value:.3f} "
                f"(best {self.best:.3f}); mean|e| mm: {maes}",
                flush=True,
            )
        return value


class WallClockCallback(BaseCallback):
    """Log the cumulative wall time (TensorBoard ``time/``); stop at ``run["max_wall_s"]``.

    The budget counts the whole run (resumed sessions included); the check runs at the start
    of each rollout, so a run overshoots it by at most one rollout and its update.
    """

    def __init__(self, run: dict[str, Any], clock: dict[str, Any]) -> None:
        super().__init__()
        self.run, self.clock = run, clock
        self._stop = False

    def _on_rollout_end(self) -> None:
        self.logger.record("time/wall_time_s", self.clock["elapsed"]())

    def _on_step(self) -> bool:
        # SB3 ends learn() when a callback's on_step returns False; a rollout start cannot, so
        # the next step does it.
        return not self._stop

    def _on_rollout_start(self) -> None:
        run, budget = self.run, self.run.get("max_wall_s")
        if budget and self.clock["elapsed"]() >= budget and not run.get("stopped_by_wall"):
            run["stopped_by_wall"] = self.model.num_timesteps
            if run["verbose"]:
                print(
                    f"wall budget of {budget:.0f} s reached at {self.model.num_timesteps} "
                    "steps: stopping",
                    flush=True,
                )
            self._stop = True


def make_callbacks(
    run: dict[str, Any],
    layout: ObsLayout,
    clock: dict[str, Any],
    evaluate: bool = True,
    progress: bool = False,
) -> list[BaseCallback]:
    """The run's callbacks: the checkpoint callback first (its ``save()`` ends the run), the
    clock, the progress bar if ``progress`` (before the evaluation, which reports to it), and
    the evaluation unless ``evaluate`` is false."""
    callbacks: list[BaseCallback] = [
        CheckpointCallback(run, layout, clock, run["checkpoint_freq"]),
        WallClockCallback(run, clock),
    ]
    bar = ProgressCallback() if progress else None
    if bar is not None:
        callbacks.append(bar)
    if evaluate:  # the PD's reference scores cost a few seconds: only when evaluating
        cases = selection_cases(run["eval_randomized"])
        callbacks.append(EvalCallback(run, layout, clock, run["eval_freq"], cases, bar))
    return callbacks
