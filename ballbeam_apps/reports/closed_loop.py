"""Côrte Real (2021)'s square test on ``BallBeam-v0``, and the estimators on a held beam.

Côrte Real (2021) §5.2: square reference, period 20 s, amplitude 175 mm (the environment's
``"square"`` reference with those keyword arguments). :func:`run_square` runs one controller
through it (restarting after a lost ball, the test's timeline kept); :class:`SquareRun` scores
it: IAE, mean and late errors, and per set-point change the settling time in the 2 % band
(7 mm, Côrte Real (2021) §4.2.1's criterion) and the 5 % band (the wide end of Nascimento
(2021) §5.2's "2 % to 5 %") and the overshoot (:func:`ballbeam_env.metrics.step_metrics`).
:func:`held_beam_errors` measures an estimator on a beam held at a fixed angle.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import gymnasium
import numpy as np

import ballbeam_env  # noqa: F401 - registers BallBeam-v0
from ballbeam_env.metrics import iae, reference_steps, step_metrics
from ballbeam_env.rollout import run_episode
from controllers import make_controller

__all__ = ["SQUARE_TEST", "HeldBeam", "SquareRun", "StepScore", "held_beam_errors", "run_square"]

SQUARE_TEST: dict[str, Any] = {
    "reference": "square",
    "reference_kwargs": {"amplitude": 0.175, "period": 20.0},
}
"""Côrte Real (2021) §5.2's square test (Fig. 42): period 20 s, amplitude 175 mm."""


@dataclass
class StepScore:
    """One set-point change of the square test."""

    t0: float
    """s: the time of the change."""
    settling_2: float
    """s after the change: settled within 2 % of the step (inf: not before the next change)."""
    settling_5: float
    """s after the change: settled within 5 % of the step."""
    overshoot: float
    """Fraction of the step."""


@dataclass
class SquareRun:
    """One controller's square test."""

    name: str
    t: np.ndarray
    """s, time at the start of each frame, shape (n,)."""
    x: np.ndarray
    """m, ball position at the end of each frame, shape (n,)."""
    x_ref: np.ndarray
    """m, reference the frame's action was computed for, shape (n,)."""
    theta_cmd: np.ndarray
    """rad, commanded beam angle, shape (n,)."""
    x_design: np.ndarray | None = None
    """m, the controller's linear design on the same reference from the same start, (n,)."""
    losses: int = 0
    """Episodes that ended before the test did (ball off the beam or the sensed travel)."""
    terminations: list[str] = field(default_factory=list)

    @property
    def mean_abs_error(self) -> float:
        """m."""
        return float(np.mean(np.abs(self.x - self.x_ref)))

    @property
    def iae(self) -> float:
        """m·s."""
        return iae(self.t, self.x, self.x_ref)

    @property
    def design_iae(self) -> float:
        """m·s: the IAE of the linear design's response (nan without one)."""
        if self.x_design is None:
            return math.nan
        return iae(self.t, self.x_design, self.x_ref)

    def design_run(self) -> SquareRun | None:
        """The linear design's response as a run of its own (None without one)."""
        if self.x_design is None:
            return None
        return SquareRun(self.name + " (design)", self.t, self.x_design, self.x_ref, self.theta_cmd)

    def late_hold_error(self, after: float = 5.0) -> float:
        """m: the largest |x − x_ref| from ``after`` s into each hold to its end.

        Holds shorter than ``after`` (the run's last frame opens a new one) are skipped.
        """
        changes = [step.start for step in reference_steps(self.t, self.x_ref)]
        bounds = [0, *changes, self.t.size]
        dt = float(np.median(np.diff(self.t)))
        skip = int(round(after / dt))
        worst = 0.0
        for a, b in zip(bounds[:-1], bounds[1:], strict=True):
            if b - a > skip:
                worst = max(
                    worst, float(np.max(np.abs(self.x[a + skip : b] - self.x_ref[a + skip : b])))
                )
        return worst

    @property
    def max_abs_x(self) -> float:
        """m."""
        return float(np.max(np.abs(self.x)))

    def steps(self) -> list[StepScore]:
        """One :class:`StepScore` per set-point change, in order.

        Each step is scored from its change to the next one (from the sample before the
        change, so that t0 is the change); settling is ``inf`` if the ball is still outside
        the band when the next change comes.
        """
        out = []
        for step in reference_steps(self.t, self.x_ref):
            if step.stop - step.start < 2:
                continue
            k = step.start - 1  # the sample before the change: t0 is the change
            args = (self.t[k : step.stop], self.x[k : step.stop])
            kw = {"y0": step.y0, "y_final": step.y_final, "t0": float(self.t[k])}
            m2 = step_metrics(*args, band=0.02, **kw)
            m5 = step_metrics(*args, band=0.05, **kw)
            out.append(StepScore(kw["t0"], m2.settling_time, m5.settling_time, m2.overshoot))
        return out


def run_square(
    name: str,
    duration: float = 60.0,
    seed: int = 0,
    env_kwargs: dict[str, Any] | None = None,
    max_restarts: int = 5,
    **controller_kwargs: Any,
) -> SquareRun:
    """Run one controller through the square test on ``BallBeam-v0``.

    Parameters
    ----------
    name : str
        Controller for :func:`controllers.make_controller`.
    duration : float
        s of the test (60 s: three periods).
    seed : int
        ``env.reset(seed=...)`` of the first episode (the ball's start and the sensors'
        phases); a restart after a loss uses ``seed + restarts``.
    env_kwargs : dict, optional
        Extra keyword arguments of ``gymnasium.make`` (default: the full bench).
    max_restarts : int
        How many lost balls to restart from before giving up.
    **controller_kwargs
        Passed to the controller (``tuning=...``).

    Returns
    -------
    SquareRun
        The record; a restart resumes the reference where it was (the environment's clock
        restarts, so the reference is shifted to keep the test's timeline). ``x_design`` is
        the controller's ``linear_response`` to the recorded reference from the first
        episode's start (None if the controller has none).
    """
    kwargs = {**SQUARE_TEST, **(env_kwargs or {})}
    dt_env = gymnasium.make("BallBeam-v0", **kwargs).unwrapped.dt
    n_total = int(round(duration / dt_env))
    env = gymnasium.make("BallBeam-v0", max_episode_steps=n_total, **kwargs)
    ctrl = first_ctrl = make_controller(name, env, **controller_kwargs)
    t: list[float] = []
    x: list[float] = []
    xr: list[float] = []
    th: list[float] = []
    x_start = math.nan
    losses, reasons = 0, []
    while len(t) < n_total:
        offset = len(t) * dt_env
        if offset:
            # Keep the test's timeline after a restart: the square wave continues.
            base = kwargs["reference_kwargs"]
            period, amp = base["period"], base["amplitude"]
            env = gymnasium.make(
                "BallBeam-v0",
                max_episode_steps=n_total - len(t),
                **{
                    **kwargs,
                    "reference": _shifted_square(amp, period, offset),
                    "reference_kwargs": None,
                },
            )
            ctrl = make_controller(name, env, **controller_kwargs)
        run = run_episode(env, ctrl, seed=seed + losses, steps=n_total - len(t))
        if not offset:
            x_start = float(run["x"][0])
        # Each frame: its start time, the ball at its end, the reference its action was for.
        t.extend((offset + run["t"][1:] - dt_env).tolist())
        x.extend(run["x"][1:].tolist())
        xr.extend(run["x_ref"][:-1].tolist())
        th.extend(run["theta_cmd"][1:].tolist())
        if run.terminated or (run.truncated and len(t) < n_total):
            losses += 1
            info = run.last_info
            reasons.append(str(info.get("termination", info.get("truncation"))))
        if losses > max_restarts:
            break
    x_ref_arr = np.asarray(xr)
    linear = getattr(first_ctrl, "linear_response", None)
    return SquareRun(
        name=name,
        t=np.asarray(t),
        x=np.asarray(x),
        x_ref=x_ref_arr,
        theta_cmd=np.asarray(th),
        x_design=None if linear is None else linear(x_ref_arr, x_start),
        losses=losses,
        terminations=reasons,
    )


def _shifted_square(amplitude: float, period: float, offset: float) -> Any:
    def ref(t: float) -> float:
        phase = ((t + offset) % period) / period
        return amplitude if phase < 0.5 else -amplitude

    return ref


@dataclass
class HeldBeam:
    """The estimation errors of one held-beam run (:func:`held_beam_errors`), per frame."""

    x_error: np.ndarray
    """m: x̂ − x."""
    v_error: np.ndarray
    """m/s: ξ̂ − ẋ (the beam does not move: ξ = ẋ)."""
    offset: np.ndarray
    """rad: the estimated angle offset δ̂."""


def held_beam_errors(
    sensor: str,
    tuning: str,
    tilt_deg: float = 1.0,
    start_frame: int = 25,
    seed: int = 0,
    frames: int = 300,
) -> HeldBeam:
    """``place``'s estimator (:meth:`~controllers.state_feedback.BenchStateFeedback.observe`) on
    a beam held at ``tilt_deg``.

    The ideal servo holds the angle (on the GS-5515MG a held command does not hold the beam:
    the gear play changes flank as the ball crosses the middle, the droop follows the ball, so
    the true angle would be unknown); the ball starts at rest at −180 mm and the estimator from
    ``start_frame``, with the ball already rolling (a velocity error).

    Returns
    -------
    HeldBeam
        One entry per frame from ``start_frame`` to ``frames`` or until the ball leaves.
    """
    env = gymnasium.make(
        "BallBeam-v0", servo="ideal", sensor=sensor, reference="constant", reset_noise_scale=0.0
    )
    plant = env.unwrapped
    ctrl = make_controller("place", env, tuning=tuning)
    theta = math.radians(tilt_deg)
    action = np.array([theta / plant.command_limit], dtype=np.float32)
    ex: list[float] = []
    ev: list[float] = []
    delta: list[float] = []

    def place_ball(k: int, plant: Any, info: dict[str, Any]) -> None:
        if k == 0:
            plant.physics.place_ball(-0.18)

    k = 0

    def hold(obs: np.ndarray, info: dict[str, Any]) -> np.ndarray:
        # Before step k: obs and info are what step k − 1 returned (the reset's at k = 0).
        nonlocal k
        if k > start_frame:
            w = ctrl.observe(obs, theta)
            if w is None:
                raise RuntimeError(f"no estimate {k - 1} frames into the hold")
            ex.append(w[0] - info["x"])
            ev.append(w[1] - plant.physics.ball_velocity())
            delta.append(w[3])
        k += 1
        return action

    # One step more than ``frames``: the last frame's observation is read before that step.
    run_episode(env, hold, seed=seed, steps=frames + 1, before_act=place_ball)
    return HeldBeam(np.asarray(ex), np.asarray(ev), np.asarray(delta))
