"""Step responses of Nascimento (2021)'s Quanser design on linear plants, for the reports.

:class:`StepRun` holds one step response from the middle of the beam (a linear model's here,
the MuJoCo bench's in :func:`ballbeam_apps.reports.quanser.bench_step`) with its overshoot and
2 % settling time (:func:`step_run_metrics`). :func:`linear_step` runs the paper's design
(§5.2's third pole set or §5.3's first LQR, its observer optionally) on a linear plant
r̈ = a α + κ α̈ that may differ from the paper's model: the loop is
:func:`~controllers.state_feedback.linear.closed_loop` with the plant's matrices, its response
:func:`~controllers.state_feedback.linear.simulate_step`'s. The controller itself is
:mod:`controllers.state_feedback.quanser`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from ballbeam_env.checks import choice
from ballbeam_env.metrics import step_metrics
from controllers.state_feedback.design import observer_gain, paper_reference_gain
from controllers.state_feedback.linear import closed_loop, simulate_step
from controllers.state_feedback.plants import linear_model
from controllers.state_feedback.quanser import METHODS, NASCIMENTO_LQR, NASCIMENTO_PLACE
from controllers.state_feedback.tables import (
    NASCIMENTO_OBSERVER_POLES,
    NASCIMENTO_SPEC,
    design_gain,
)

__all__ = ["StepRun", "linear_step", "step_run_metrics"]

Matrix = NDArray[np.float64]


@dataclass(frozen=True)
class StepRun:
    """One step response from the middle of the beam, on a linear model or the bench."""

    t: Matrix
    """s, sample times (the step is applied at t = 0)."""
    x: Matrix
    """m, the ball's position."""
    amplitude: float
    """m, the step."""
    overshoot: float
    """M_p, fraction (:func:`ballbeam_env.metrics.step_metrics`)."""
    settling_time: float
    """s, 2 % settling time."""
    peak_beam_angle: float = math.nan
    """rad, max |α_b| (bench runs)."""
    peak_servo_speed: float = math.nan
    """rad/s, max |θ̇| of the SRV02's shaft (bench runs)."""
    voltage_saturated: float = math.nan
    """Fraction of samples with the SRV02's drive at its ±10 V limit (bench runs)."""
    generator_clamped: int = 0
    """Samples at which the command generator met the servo's travel (bench runs)."""
    terminated: str = ""
    """Why the episode ended early, or "" (bench runs)."""


def step_run_metrics(t: Matrix, x: Matrix, amplitude: float) -> tuple[float, float]:
    """Overshoot (fraction) and 2 % settling time (s) of a step of ``amplitude`` from 0 at t[0]."""
    m = step_metrics(t, x, 0.0, amplitude, band=NASCIMENTO_SPEC.band)
    return m.overshoot, m.settling_time


def linear_step(
    method: str,
    a: float | None = None,
    kappa: float = 0.0,
    observer: bool = False,
    amplitude: float = 0.05,
    duration: float = 8.0,
    dt: float = 1e-3,
) -> StepRun:
    """Nascimento (2021)'s design (default gains) on a linear plant r̈ = a α + κ α̈, α̈ = u.

    Parameters
    ----------
    method : {"place", "lqr"}
        Nascimento (2021)'s third pole set or its Q = diag(1, 0, 1, 0), R = 0.002 LQR.
    a : float, optional
        m/s²/rad; default Nascimento (2021)'s own −7.007 (its simulation).
    kappa : float
        m/rad, the push of α̈ on the ball (0 in Nascimento (2021)).
    observer : bool
        Feed back the paper's observer (designed on its own model) instead of the true state.
    amplitude, duration, dt : float
        Step, m; record length and sample period, s.
    """
    choice("method", method, METHODS)
    A, B, C, _ = linear_model("quanser")  # noqa: N806
    design = NASCIMENTO_PLACE if method == "place" else NASCIMENTO_LQR
    K = design_gain(design, A, B)  # noqa: N806
    N = paper_reference_gain(K)  # noqa: N806
    Ap = A.copy()  # noqa: N806
    if a is not None:
        Ap[1, 2] = a
    Bp = np.array([[0.0], [kappa], [0.0], [1.0]])  # noqa: N806
    Ke = observer_gain(A, C, NASCIMENTO_OBSERVER_POLES) if observer else None  # noqa: N806
    loop = closed_loop(A, B, C, K, N, Ke, plant=(Ap, Bp))
    run = simulate_step(loop, t_end=duration, dt=dt, t_step=0.0, amplitude=amplitude)
    mp, ts = step_run_metrics(run.t, run.y, amplitude)
    return StepRun(t=run.t, x=run.y, amplitude=amplitude, overshoot=mp, settling_time=ts)
