"""Training's evaluation: fixed episodes (:class:`EvalCase`), their scores, the selection score.

Every controller, learned or classical, is run by :func:`ballbeam_env.rollout.run_episode` on a
fresh ``BallBeam-v0`` per episode and scored the same way (:func:`evaluate_controller`). The
training callback ranks models by :func:`score`: the mean error relative to the PD's on the
same cases, lost balls and the square test's settling.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable, Sequence
from typing import Any

import gymnasium as gym
import numpy as np

from ballbeam_apps.training.config import ENV_ID
from ballbeam_env.metrics import control_effort, reference_steps, step_metrics
from ballbeam_env.params import bench_params
from ballbeam_env.rollout import run_episode

__all__ = [
    "DEFAULT_SETTLE_WEIGHT",
    "EVAL_CASES",
    "SELECTION_SEED0",
    "SETTLE_SCOPES",
    "SETTLING_TARGET_S",
    "EpisodeResult",
    "EvalCase",
    "Rebinding",
    "check_settle_scope",
    "evaluate_cases",
    "evaluate_controller",
    "reference_scores",
    "score",
    "selection_cases",
]

DT = bench_params("ufpa").control_period
"""The environment's control period, s."""


@dataclasses.dataclass(frozen=True)
class EvalCase:
    """One fixed evaluation episode: reference, reset seed, length, randomisation.

    Not a benchmark scenario (a test run over many seeds and variants): one episode, scored by
    :func:`evaluate_controller`.
    """

    name: str
    reference: str
    seed: int
    seconds: float = 60.0
    randomize: bool = False
    reference_kwargs: dict[str, float] | None = None


EVAL_CASES = (
    EvalCase("square", "square", 1),  # Côrte Real (2021) §5.2: 20 s period, 175 mm
    EvalCase("sine", "sine", 1),  # Côrte Real (2021) §5.2: 10 s period, 200 mm
    EvalCase("random_steps", "random_steps", 1),
)
"""The evaluation tests on the full bench without randomisation (reset seed 1, 60 s each)."""

SELECTION_SEED0 = 500
"""First reset seed of the randomised benches the training callback selects on (``eval_randomized``
of them): apart from the held-out checks' 1000–1019 and 2000–2019 (``train/evaluate.py``)."""


def selection_cases(n_randomized: int) -> tuple[EvalCase, ...]:
    """The training callback's cases: :data:`EVAL_CASES`, then the same three tests on
    ``n_randomized`` randomised benches (reset seeds ``SELECTION_SEED0 + i``)."""
    if n_randomized < 0:
        raise ValueError(f"eval_randomized={n_randomized} must be an integer >= 0")
    randomized = tuple(
        EvalCase(f"{c.name}@sel{i}", c.reference, SELECTION_SEED0 + i, c.seconds, True)
        for i in range(n_randomized)
        for c in EVAL_CASES
    )
    return EVAL_CASES + randomized


@dataclasses.dataclass
class EpisodeResult:
    """What one evaluation episode measured (SI units; effort in degrees of θ_cmd)."""

    scenario: str
    """The case's name (the key of the result files)."""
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


def _transitions(
    t: np.ndarray, x: np.ndarray, x_ref: np.ndarray, cmd_deg: np.ndarray, window_s: float
) -> list[dict[str, float]]:
    """Every reference jump of at least 300 mm: settling (2 %), overshoot, effort in the window."""
    if t.size < 2:
        return []
    steps: list[dict[str, float]] = []
    for step in reference_steps(t, x_ref, min_step=0.3):
        k = step.start - 1  # x_ref jumps between samples k and k+1: applied after t[k]
        t0 = float(t[k])
        end = np.searchsorted(t, t0 + window_s)
        if end - step.start < 10:
            continue
        sl = slice(k, end)
        m = step_metrics(t[sl], x[sl], y0=step.y0, y_final=step.y_final, t0=t0)
        steps.append(
            {
                "t0": t0,
                "size": step.y_final - step.y0,
                "settling_time": _finite(m.settling_time),
                "overshoot": float(m.overshoot),
                "effort_deg": control_effort(cmd_deg[sl]),
            }
        )
    return steps


def evaluate_controller(controller: Any, case: EvalCase, window_s: float = 5.0) -> EpisodeResult:
    """Run ``controller`` for one case on a fresh ``BallBeam-v0``; score the episode.

    The error is |x − x_ref| every 20 ms after each step, over the whole episode (the reset's sample
    is not scored). A lost ball (:attr:`~ballbeam_env.rollout.Rollout.lost`: the episode terminated
    early, as the benchmark counts it) is reported with the error of the steps it lasted; a physics
    warning is reported in ``termination``, not as lost. For every reference jump of at least 300 mm
    (the square test's 350 mm steps) the 2 % settling time, overshoot and the control effort (total
    variation of θ_cmd, degrees) over ``window_s`` after it. A controller with ``rebind(env)`` is
    first bound to the episode's env (:class:`Rebinding`).
    """
    steps_total = int(round(case.seconds / DT))
    env = gym.make(
        ENV_ID,
        reference=case.reference,
        reference_kwargs=case.reference_kwargs,
        randomize=case.randomize,
        max_episode_steps=steps_total,
    )
    try:
        if callable(getattr(controller, "rebind", None)):
            controller.rebind(env)
        rollout = run_episode(env, controller, seed=case.seed, steps=steps_total)
    finally:
        env.close()
    # Why the episode ended early: the ball lost, or a physics warning (Rollout.truncation is
    # "truncated" for the time limit, the episode's planned end).
    early_truncation = rollout.truncation if rollout.truncation != "truncated" else None
    termination = rollout.termination or early_truncation
    # The samples after each step (the reset's sample first in the recording).
    t, x, x_ref = rollout["t"][1:], rollout["x"][1:], rollout["x_ref"][1:]
    cmd_deg = np.degrees(rollout["theta_cmd"][1:])
    err = x - x_ref
    return EpisodeResult(
        scenario=case.name,
        seed=case.seed,
        randomize=case.randomize,
        seconds=float(rollout.steps * DT),
        lost=rollout.lost,
        termination=termination,
        mean_abs_error=float(np.mean(np.abs(err))),
        rms_error=float(np.sqrt(np.mean(err**2))),
        effort_deg=control_effort(cmd_deg) if len(cmd_deg) else 0.0,
        steps=_transitions(t, x, x_ref, cmd_deg, window_s),
    )


class Rebinding:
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


def evaluate_cases(
    controller_factory: Callable[[Any], Any],
    cases: Sequence[EvalCase],
    progress: Callable[[int, int, EvalCase | None], None] | None = None,
) -> list[EpisodeResult]:
    """Evaluate ``controller_factory(env)`` on each case (a new controller per episode).

    A controller is built for each episode's environment because model-based controllers (the
    PD) take their constants from the plant they drive. ``progress(done, total, case)``, if
    given, is called before each case and once at the end (``case`` None): the training's
    progress bar shows it.
    """
    results = []
    for i, case in enumerate(cases):
        if progress is not None:
            progress(i, len(cases), case)
        results.append(evaluate_controller(Rebinding(controller_factory), case))
    if progress is not None:
        progress(len(cases), len(cases), None)
    return results


def reference_scores(
    cases: Sequence[EvalCase],
    progress: Callable[[int, int, EvalCase | None], None] | None = None,
    controller: str = "pd",
) -> dict[str, float]:
    """A registered controller's mean |x − x_ref| on the cases, m; the PD's (the default) is
    the yardstick of the evaluation score."""
    from controllers import make_controller

    results = evaluate_cases(lambda env: make_controller(controller, env), cases, progress)
    return {r.scenario: r.mean_abs_error for r in results}


SETTLING_TARGET_S = 1.5
"""The issue's 2 % settling target for the square test's 350 mm steps, s."""

DEFAULT_SETTLE_WEIGHT = 0.5
"""Weight of the settling term in the callback's score (run key ``eval_settle_weight``)."""

SETTLE_SCOPES = ("all", "nominal")
"""Run key ``eval_settle_scope``: which episodes' steps the settling term counts: every
evaluation episode's (``"all"``, the default), or those on the full bench without
randomisation only (``"nominal"``: the issue's criterion, the square test of Côrte Real (2021))."""


def check_settle_scope(scope: str) -> None:
    """Refuse an ``eval_settle_scope`` outside :data:`SETTLE_SCOPES`."""
    if scope not in SETTLE_SCOPES:
        raise ValueError(f"eval_settle_scope={scope!r}: allowed values: {list(SETTLE_SCOPES)}")


def score(
    results: Sequence[EpisodeResult],
    reference: dict[str, float],
    settle_weight: float = DEFAULT_SETTLE_WEIGHT,
    settle_scope: str = "all",
) -> float:
    """Lower is better: mean of mean|e| relative to the reference controller, +1 per lost ball,
    + ``settle_weight`` × the mean excess of the steps' 2 % settling time over 1.5 s as a
    fraction of the 5 s window (a step that does not settle in the window counts 5 s), over the
    episodes ``settle_scope`` names (:data:`SETTLE_SCOPES`)."""
    check_settle_scope(settle_scope)
    ratios = [r.mean_abs_error / reference[r.scenario] for r in results]
    excess = [
        max(min(st["settling_time"] or 5.0, 5.0) - SETTLING_TARGET_S, 0.0) / 5.0
        for r in results
        if settle_scope == "all" or not r.randomize
        for st in r.steps
    ]
    settle = settle_weight * float(np.mean(excess)) if excess else 0.0
    return float(np.mean(ratios) + sum(r.lost for r in results) + settle)
