"""``ballbeam train`` shows its evaluations on the progress bar instead of standing still."""

from __future__ import annotations

from pathlib import Path

import pytest

from ballbeam_apps import training
from ballbeam_apps.training.callbacks import ProgressCallback
from ballbeam_apps.training.evaluation import EvalCase, evaluate_cases
from controllers import make_controller


def test_evaluate_cases_reports_each_case_then_the_end() -> None:
    cases = [EvalCase("a", "square", 1, seconds=0.4), EvalCase("b", "sine", 2, seconds=0.4)]
    calls: list[tuple[int, int, str | None]] = []
    results = evaluate_cases(
        lambda env: make_controller("pd", env),
        cases,
        lambda done, total, case: calls.append((done, total, case and case.name)),
    )
    assert [r.scenario for r in results] == ["a", "b"]
    assert calls == [(0, 2, "a"), (1, 2, "b"), (2, 2, None)]


class _Bar:
    def __init__(self) -> None:
        self.descriptions: list[str] = []

    def set_description_str(self, text: str, refresh: bool = True) -> None:
        self.descriptions.append(text)


def test_progress_bar_says_what_is_evaluated() -> None:
    progress = ProgressCallback()
    progress.status(0, 3, EvalCase("square", "square", 1))  # no bar yet: nothing happens
    progress.bar = _Bar()
    progress.status(0, 3, EvalCase("square", "square", 1))
    progress.status(1, 3, EvalCase("sine", "sine", 1), "PD reference")
    progress.status(3, 3, None)
    assert progress.bar.descriptions == [
        "evaluating 1/3: square",
        "PD reference 2/3: sine",
        "training",
    ]


def test_train_shows_the_evaluation_on_its_bar(
    tmp_path: Path, capsys: pytest.CaptureFixture
) -> None:
    """A short run with its evaluation: the bar (stderr) names the PD reference episodes, then
    each evaluation episode, then training again."""
    args = [
        "--algo", "ppo", "--n-envs", "1", "--vec-env", "dummy", "--seed", "1",
        "--log-dir", str(tmp_path), "--run-name", "bar", "--timesteps", "512",
        "--eval-freq", "512", "--checkpoint-freq", "512",
        "--set", "n_steps=256", "batch_size=128", "n_epochs=1", "frame_stack=4",
        "eval_randomized=0", "-v", "0",
    ]  # fmt: skip
    assert training.main(args) == 0
    err = capsys.readouterr().err
    for text in ("PD reference 1/3: square", "evaluating 1/3: square", "evaluating 3/3"):
        assert text in err, err[-2000:]
    assert err.rindex("training") > err.rindex("evaluating 3/3")
    assert (tmp_path / "bar" / "eval.csv").is_file()
