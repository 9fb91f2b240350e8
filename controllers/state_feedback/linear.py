"""Linear closed loops of a state-feedback design and their exact step responses.

:func:`closed_loop` builds the loop from the reference to (y, u), the true state fed back
(Nascimento (2021) Eq. 3.27) or its full-order observer's estimate (Eq. 3.31, Fig. 9);
:func:`simulate_step` samples its step response exactly (a zero-order hold of a constant input
is exact); :func:`observer_error_settling` times an observer's error decay.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import control
import numpy as np
from numpy.typing import ArrayLike, NDArray

from ballbeam_env.metrics import step_metrics
from controllers.state_feedback.design import matrix_arg, siso_loop, square_arg

__all__ = ["StepSimulation", "closed_loop", "observer_error_settling", "simulate_step"]

Matrix = NDArray[np.float64]


def closed_loop(
    A: ArrayLike,
    B: ArrayLike,
    C: ArrayLike,
    K: ArrayLike,
    N: float,
    Ke: ArrayLike | None = None,
    plant: tuple[ArrayLike, ArrayLike] | None = None,
) -> control.StateSpace:
    """Closed loop from the reference to (y, u), with or without a full-order observer.

    Parameters
    ----------
    A, B, C : array_like, shapes (n, n), (n, 1), (1, n)
        The model the design uses (and the plant, unless ``plant`` is given).
    K : array_like, shape (1, n)
        State-feedback gain.
    N : float
        Reference gain (:func:`paper_reference_gain` or :func:`reference_gain`).
    Ke : array_like, shape (n, 1), optional
        Observer gain. Without it the loop feeds back the true state (Nascimento (2021) Eq. 3.27):
        ẋ = (A − BK) x + B N r. With it (Eq. 3.31, Fig. 9) the controller uses the estimate,
        u = −K x̂ + N r, and the state is (x, x̂):
        ẋ = A x − B K x̂ + B N r,  x̂' = Ke C x + (A − BK − Ke C) x̂ + B N r.
        Its eigenvalues are those of A − BK and A − Ke C (separation, Eq. 3.39).
    plant : (array_like, array_like), optional
        ``(Ap, Bp)``, shapes (n, n), (n, 1): the plant the loop drives when it is not the
        model (a model mismatch; same state and measurement y = C x). The plant's rows become
        ẋ = Ap x − Bp K x + Bp N r (true state) or ẋ = Ap x − Bp K x̂ + Bp N r (observer); the
        observer keeps the model A, B. Default: the model itself.

    Returns
    -------
    control.StateSpace
        Input r_ref (m); outputs y = r (m) and u (rad/s²); n or 2n states.
    """
    A_, B_, C_, K_ = siso_loop("closed_loop", A, B, C, K)
    n = A_.shape[0]
    if not math.isfinite(float(N)):
        raise ValueError(f"N={N!r} must be finite")
    if plant is None:
        Ap, Bp = A_, B_  # noqa: N806
    else:
        Ap, Bp, _, _ = siso_loop("closed_loop's plant", plant[0], plant[1], C_, K_)  # noqa: N806
    if Ke is None:
        a_cl = Ap - Bp @ K_
        b_cl = Bp * N
        c_cl = np.vstack([C_, -K_])
        d_cl = np.array([[0.0], [N]])
    else:
        Ke_ = np.asarray(Ke, dtype=float).reshape(-1, 1)
        if Ke_.shape != (n, 1):
            raise ValueError(f"Ke must have shape ({n}, 1), got {Ke_.shape}")
        a_cl = np.block([[Ap, -Bp @ K_], [Ke_ @ C_, A_ - B_ @ K_ - Ke_ @ C_]])
        b_cl = np.vstack([Bp * N, B_ * N])
        c_cl = np.block([[C_, np.zeros((1, n))], [np.zeros((1, n)), -K_]])
        d_cl = np.array([[0.0], [N]])
    return control.ss(a_cl, b_cl, c_cl, d_cl)


@dataclass(frozen=True)
class StepSimulation:
    """A simulated step response."""

    t: Matrix
    """Time, s, shape (n,)."""
    y: Matrix
    """Output y = r, m, shape (n,)."""
    u: Matrix
    """Control u = α̈, rad/s², shape (n,)."""
    t_step: float
    """Time the step is applied, s."""
    amplitude: float
    """Step size, m."""


def simulate_step(
    sys: control.StateSpace,
    t_end: float = 20.0,
    dt: float = 1e-3,
    t_step: float = 1.0,
    amplitude: float = 1.0,
) -> StepSimulation:
    """Exact sampled step response of a loop at rest, the step applied at ``t_step``.

    Parameters
    ----------
    sys : control.StateSpace
        Continuous loop, input r_ref, outputs (y, u) (:func:`closed_loop`).
    t_end : float
        End of the record, s.
    dt : float
        Sample period, s.
    t_step : float
        When the reference steps from 0 to ``amplitude``, s (Nascimento (2021)'s figures: 1 s).
    amplitude : float
        Step size, m.

    Returns
    -------
    StepSimulation
        Samples on t = 0, dt, …, t_end. Before ``t_step`` the loop is at rest (zero state
        and input); after it the input is constant, for which the zero-order-hold
        discretisation used by :func:`control.forced_response` is exact.
    """
    if not (dt > 0.0 and t_end > t_step >= 0.0):
        raise ValueError(f"need dt > 0 and 0 <= t_step < t_end; got {dt=}, {t_step=}, {t_end=}")
    n = int(round(t_end / dt)) + 1
    t = np.arange(n) * dt
    k_step = int(round(t_step / dt))
    if abs(k_step * dt - t_step) > 1e-9 * dt:
        # The step must fall on a sample for the record to be exact.
        raise ValueError(f"t_step={t_step} must be a multiple of dt={dt}")
    after = np.arange(n) >= k_step
    y = np.zeros(n)
    u = np.zeros(n)
    tt = t[after] - t[k_step]
    resp = control.forced_response(sys, T=tt, U=np.full(tt.size, float(amplitude)))
    out = np.atleast_2d(resp.outputs)
    y[after] = out[0]
    u[after] = out[1]
    return StepSimulation(t=t, y=y, u=u, t_step=float(t_step), amplitude=float(amplitude))


def observer_error_settling(
    A: ArrayLike,
    C: ArrayLike,
    Ke: ArrayLike,
    e0: ArrayLike,
    band: float = 0.02,
    t_end: float = 5.0,
    dt: float = 1e-3,
) -> float:
    """Time for the observer's position error to stay within a band of its initial size.

    Parameters
    ----------
    A, C : array_like, shapes (n, n), (1, n)
    Ke : array_like, shape (n, 1)
    e0 : array_like, shape (n,)
        Initial estimation error x(0) − x̂(0); C e0 must be non-zero.
    band : float
        Fraction of |C e0|.
    t_end, dt : float
        Record length and sample period, s.

    Returns
    -------
    float
        Last time |C e(t)| > band · |C e0|, s, for ė = (A − Ke C) e (Nascimento (2021)
        Eq. 3.34, Fig. 11).
    """
    A_ = square_arg("A", A)
    C_ = matrix_arg("C", C)
    Ke_ = np.asarray(Ke, dtype=float).reshape(-1, 1)
    x0 = np.asarray(e0, dtype=float).reshape(-1)
    y0 = float((C_ @ x0)[0])
    if y0 == 0.0:
        raise ValueError("e0 must have a non-zero output error C e0")
    n = A_.shape[0]
    t = np.arange(int(round(t_end / dt)) + 1) * dt
    err = control.ss(A_ - Ke_ @ C_, np.zeros((n, 1)), C_, np.zeros((1, 1)))
    e = np.atleast_1d(np.squeeze(control.initial_response(err, T=t, X0=x0).outputs))
    # The error goes from y0 to 0: a "step" from y0 to 0 in step_metrics' terms.
    return step_metrics(t, e, y0=y0, y_final=0.0, band=band).settling_time
