"""Response metrics shared by the design study and the benchmark.

Step-response metrics (overshoot, settling, rise and peak time, steady-state error) follow the
definitions Nascimento (2021) §5.2 quotes from Ogata (2010), Fig. 12:

- *maximum overshoot* ``M_p``: the largest excursion of the response past its final value,
  as a fraction of the step;
- *settling time* ``t_s``: the time after which the response enters a band around the final
  value (Nascimento (2021): "normally 2 % to 5 %"; Côrte Real (2021) §4.2.1 uses 2 %) and stays
  there.

Settling is measured as the **last** time the signal is outside the band, not the first time it
is inside, so a noisy signal that wanders back out later is charged for it. Every function takes
sampled arrays (any, possibly non-uniform, strictly increasing time grid) and is vectorised with
NumPy; nothing here simulates.

Tracking metrics (:func:`iae`, :func:`rms_error`, :func:`control_effort`) score a whole run
against its reference, as the benchmark needs for the square and sine tests of Côrte Real (2021)
(§5.2).
:func:`reference_steps` cuts a piecewise-constant reference (a square wave, random set-points)
into the steps that :func:`step_metrics` scores one by one; :func:`oscillation_amplitude` and
:func:`sine_fit` measure a residual ripple and a tracked sine's amplitude and phase.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.integrate import trapezoid

__all__ = [
    "ReferenceStep",
    "SineFit",
    "StepMetrics",
    "control_effort",
    "iae",
    "oscillation_amplitude",
    "reference_steps",
    "rms_error",
    "sine_fit",
    "step_metrics",
]


@dataclass(frozen=True)
class StepMetrics:
    """Metrics of one step response.

    All times are measured from the instant the step is applied (``t0`` of
    :func:`step_metrics`), in seconds.
    """

    overshoot: float
    """M_p, dimensionless: max over t ≥ t0 of (y − y_final)/(y_final − y0), or 0 if the
    response never passes its final value (0.1 means 10 %)."""
    settling_time: float
    """t_s, s: after this time |y − y_final| ≤ band·|y_final − y0| for the rest of the record.
    ``math.inf`` if the last sample is still outside the band; 0 if no sample after t0 is."""
    rise_time: float
    """t_r, s: from the first 10 % crossing to the first 90 % crossing of the commanded step
    y_final − y0 (python-control's ``step_info`` takes the same 10–90 % but of the value the
    response reaches); ``math.inf`` if 90 % is never reached."""
    peak_time: float
    """t_p, s: time of the largest normalised value (y − y0)/(y_final − y0)."""
    steady_state_error: float
    """e_ss, units of y: y_final minus the mean of y over the last ``tail`` fraction of the
    record after t0 (the mean, so that noise averages out)."""


def _as_time(t: ArrayLike) -> NDArray[np.float64]:
    t_arr = np.asarray(t, dtype=float)
    if t_arr.ndim != 1 or t_arr.size < 2:
        raise ValueError(f"t must be a 1-D array of at least 2 samples, got shape {t_arr.shape}")
    if not np.all(np.isfinite(t_arr)):
        raise ValueError("t must be finite")
    if not np.all(np.diff(t_arr) > 0.0):
        raise ValueError("t must be strictly increasing")
    return t_arr


def _as_signal(name: str, y: ArrayLike, n: int) -> NDArray[np.float64]:
    y_arr = np.asarray(y, dtype=float)
    if y_arr.shape != (n,):
        raise ValueError(f"{name} must have the shape of t, ({n},), got {y_arr.shape}")
    if not np.all(np.isfinite(y_arr)):
        raise ValueError(f"{name} must be finite")
    return y_arr


def _as_reference(y_ref: ArrayLike, n: int) -> NDArray[np.float64]:
    r = np.asarray(y_ref, dtype=float)
    if r.ndim == 0:
        r = np.full(n, float(r))
    return _as_signal("y_ref", r, n)


def _first_crossing(t: NDArray[np.float64], z: NDArray[np.float64], level: float) -> float:
    """Time at which ``z`` first reaches ``level`` (linear interpolation), inf if never."""
    above = np.nonzero(z >= level)[0]
    if above.size == 0:
        return math.inf
    k = int(above[0])
    if k == 0:
        return float(t[0])
    # z[k-1] < level <= z[k]: interpolate inside the sample interval.
    frac = (level - z[k - 1]) / (z[k] - z[k - 1])
    return float(t[k - 1] + frac * (t[k] - t[k - 1]))


def step_metrics(
    t: ArrayLike,
    y: ArrayLike,
    y0: float,
    y_final: float,
    band: float = 0.02,
    t0: float = 0.0,
    tail: float = 0.1,
) -> StepMetrics:
    """Overshoot, settling, rise and peak time and steady-state error of a step response.

    The response is normalised as ``z = (y − y0)/(y_final − y0)``, so that a step of either
    sign, from any level, is scored the same way. Only samples with ``t ≥ t0`` are used.

    Parameters
    ----------
    t : array_like, shape (n,)
        Sample times, s, strictly increasing (need not be uniform).
    y : array_like, shape (n,)
        The response, any unit.
    y0 : float
        Level before the step (units of ``y``).
    y_final : float
        Level the step commands (the reference after the step), units of ``y``. Must differ
        from ``y0``.
    band : float, optional
        Half-width of the settling band as a fraction of the step, 0 < band < 1
        (default 0.02, the 2 % criterion of Côrte Real (2021) §4.2.1; Nascimento (2021) §5.2 says 2
        % to 5 %).
    t0 : float, optional
        Time the step is applied, s (default 0). The figures of Nascimento (2021) apply it at 1 s.
        All returned times are measured from ``t0``.
    tail : float, optional
        Fraction of the record after ``t0`` averaged for the steady-state error, 0 < tail ≤ 1.

    Returns
    -------
    StepMetrics
        ``overshoot`` M_p = max(0, max z − 1); ``settling_time`` the last time |z − 1| > band
        (interpolated to where |z − 1| falls to ``band`` inside the next sample interval);
        ``rise_time`` from z = 0.1 to z = 0.9 (first crossings); ``peak_time`` at max z;
        ``steady_state_error`` = y_final − mean(y over the tail).

    Raises
    ------
    ValueError
        If ``t`` is not 1-D strictly increasing, ``y`` has another shape, ``y_final == y0``,
        ``band`` or ``tail`` is out of range, or fewer than two samples lie at or after ``t0``.

    Notes
    -----
    For an underdamped second-order system ωn²/(s² + 2ξωn s + ωn²) these give
    M_p = exp(−ξπ/√(1 − ξ²)) and t_p = π/(ωn√(1 − ξ²)) (Côrte Real (2021) Eqs. 19–20);
    ``tests/test_metrics.py`` checks them against the analytic solution.

    Examples
    --------
    >>> import numpy as np
    >>> t = np.linspace(0.0, 10.0, 10001)
    >>> m = step_metrics(t, 1.0 - np.exp(-t), y0=0.0, y_final=1.0)
    >>> round(m.settling_time, 3)  # −ln(0.02)
    3.912
    """
    t_arr = _as_time(t)
    y_arr = _as_signal("y", y, t_arr.size)
    y0 = float(y0)
    y_final = float(y_final)
    if not (math.isfinite(y0) and math.isfinite(y_final)):
        raise ValueError(f"y0={y0} and y_final={y_final} must be finite")
    step = y_final - y0
    if step == 0.0:
        raise ValueError(f"y_final={y_final} must differ from y0={y0}: there is no step")
    if not 0.0 < band < 1.0:
        raise ValueError(f"band={band} must lie in (0, 1) (a fraction of the step)")
    if not 0.0 < tail <= 1.0:
        raise ValueError(f"tail={tail} must lie in (0, 1]")
    after = t_arr >= t0
    if np.count_nonzero(after) < 2:
        raise ValueError(f"t0={t0} leaves fewer than two samples of t after the step")

    ts = t_arr[after] - t0
    z = (y_arr[after] - y0) / step

    k_peak = int(np.argmax(z))
    overshoot = max(0.0, float(z[k_peak]) - 1.0)
    peak_time = float(ts[k_peak])

    dev = np.abs(z - 1.0)
    outside = np.nonzero(dev > band)[0]
    if outside.size == 0:
        settling_time = 0.0
    elif outside[-1] == ts.size - 1:
        # Still outside at the end of the record: it has not settled (yet).
        settling_time = math.inf
    else:
        k = int(outside[-1])
        # dev[k] > band ≥ dev[k+1]: the signal re-enters the band for good in this interval.
        frac = (dev[k] - band) / (dev[k] - dev[k + 1])
        settling_time = float(ts[k] + frac * (ts[k + 1] - ts[k]))

    t10 = _first_crossing(ts, z, 0.1)
    t90 = _first_crossing(ts, z, 0.9)
    rise_time = t90 - t10 if math.isfinite(t90) else math.inf

    tail_start = ts[-1] * (1.0 - tail)
    steady = y_arr[after][ts >= tail_start]
    steady_state_error = y_final - float(np.mean(steady))

    return StepMetrics(
        overshoot=overshoot,
        settling_time=settling_time,
        rise_time=rise_time,
        peak_time=peak_time,
        steady_state_error=steady_state_error,
    )


def iae(t: ArrayLike, y: ArrayLike, y_ref: ArrayLike) -> float:
    """Integral of the absolute tracking error.

    Parameters
    ----------
    t : array_like, shape (n,)
        Sample times, s, strictly increasing.
    y : array_like, shape (n,)
        Controlled output (e.g. ball position, m).
    y_ref : array_like, shape (n,) or scalar
        Reference, units of ``y``.

    Returns
    -------
    float
        IAE = ∫ |y_ref − y| dt (trapezoidal rule), units of y · s.
    """
    t_arr = _as_time(t)
    e = _as_reference(y_ref, t_arr.size) - _as_signal("y", y, t_arr.size)
    return float(trapezoid(np.abs(e), t_arr))


def rms_error(t: ArrayLike, y: ArrayLike, y_ref: ArrayLike) -> float:
    """Root-mean-square tracking error, time-weighted.

    Parameters
    ----------
    t : array_like, shape (n,)
        Sample times, s, strictly increasing (time weighting makes non-uniform grids fair).
    y : array_like, shape (n,)
        Controlled output.
    y_ref : array_like, shape (n,) or scalar
        Reference, units of ``y``.

    Returns
    -------
    float
        √( ∫ (y_ref − y)² dt / (t[-1] − t[0]) ), units of y.
    """
    t_arr = _as_time(t)
    e = _as_reference(y_ref, t_arr.size) - _as_signal("y", y, t_arr.size)
    return float(np.sqrt(trapezoid(e**2, t_arr) / (t_arr[-1] - t_arr[0])))


def control_effort(u: ArrayLike) -> float:
    """Total variation of the control signal.

    Parameters
    ----------
    u : array_like, shape (n,) or (n, m)
        Control sequence, one row per sample (e.g. the commanded beam angle, rad, or the
        environment's action).

    Returns
    -------
    float
        TV(u) = Σ_k Σ_j |u[k+1, j] − u[k, j]|, units of u. It measures how much the actuator
        is moved (servo wear, chatter), not how far it is held from zero.

    Raises
    ------
    ValueError
        If ``u`` is not 1-D or 2-D, has fewer than one sample, or is not finite.
    """
    u_arr = np.asarray(u, dtype=float)
    if u_arr.ndim not in (1, 2) or u_arr.shape[0] < 1:
        raise ValueError(f"u must have shape (n,) or (n, m) with n ≥ 1, got {u_arr.shape}")
    if not np.all(np.isfinite(u_arr)):
        raise ValueError("u must be finite")
    return float(np.sum(np.abs(np.diff(u_arr, axis=0))))


@dataclass(frozen=True)
class ReferenceStep:
    """One step of a piecewise-constant reference: samples ``start:stop`` hold ``y_final``."""

    start: int
    """Index of the first sample at the new level (the step is applied at ``t[start]``)."""
    stop: int
    """One past the last sample before the reference next changes (or the record's end)."""
    t0: float
    """Time of ``t[start]``, s."""
    y0: float
    """Level before the step (the previous reference, or the given initial level)."""
    y_final: float
    """Level the step commands."""


def reference_steps(
    t: ArrayLike,
    y_ref: ArrayLike,
    y_initial: float | None = None,
    min_step: float = 0.0,
) -> list[ReferenceStep]:
    """Cut a piecewise-constant reference into its steps.

    A step starts at every sample whose reference differs from the previous sample's; the
    first sample is a step too when ``y_initial`` (e.g. where the output starts) is given and
    differs from it. Each step runs until the next change. A square wave of period P is so cut
    into its half-periods (the square test of Côrte Real (2021): four steps in two periods).

    Parameters
    ----------
    t : array_like, shape (n,)
        Sample times, s, strictly increasing.
    y_ref : array_like, shape (n,)
        The reference, piecewise constant (a sine gives a step per sample: use
        :func:`sine_fit` for it instead).
    y_initial : float, optional
        Level before the first sample, e.g. the output's initial value. None: the first
        segment is not a step.
    min_step : float, optional
        Steps smaller than this in magnitude (units of ``y_ref``) are not returned: too small
        to score against a 2 % band. The step before one still ends where it starts (its final
        value would otherwise be wrong from there on).

    Returns
    -------
    list of ReferenceStep
        In time order. ``y0`` of each is the reference level before it (``y_initial`` for a
        first-sample step).

    Raises
    ------
    ValueError
        Bad ``t``/``y_ref`` (see :func:`iae`), a non-finite ``y_initial`` or a negative
        ``min_step``.

    Examples
    --------
    >>> t = np.arange(0.0, 4.0, 0.5)
    >>> [(s.start, s.stop, s.y0, s.y_final) for s in reference_steps(t, t >= 2.0)]
    [(4, 8, 0.0, 1.0)]
    """
    t_arr = _as_time(t)
    r = _as_signal("y_ref", y_ref, t_arr.size)
    if not (math.isfinite(min_step) and min_step >= 0.0):
        raise ValueError(f"min_step={min_step!r} must be a finite number >= 0")
    changes = (np.nonzero(np.diff(r) != 0.0)[0] + 1).tolist()
    starts: list[tuple[int, float]] = []  # (index, level before)
    if y_initial is not None:
        y_initial = float(y_initial)
        if not math.isfinite(y_initial):
            raise ValueError(f"y_initial={y_initial!r} must be finite")
        if r[0] != y_initial:
            starts.append((0, y_initial))
    starts.extend((k, float(r[k - 1])) for k in changes)
    steps = []
    for i, (k, before) in enumerate(starts):
        if abs(r[k] - before) < min_step:
            continue
        stop = starts[i + 1][0] if i + 1 < len(starts) else t_arr.size
        steps.append(ReferenceStep(k, stop, float(t_arr[k]), before, float(r[k])))
    return steps


def oscillation_amplitude(y: ArrayLike) -> float:
    """Half the peak-to-peak excursion of ``y``: the amplitude of a ripple or limit cycle.

    Parameters
    ----------
    y : array_like, shape (n,), n ≥ 1
        The signal over the window of interest (e.g. the last part of a hold, after the
        response has settled).

    Returns
    -------
    float
        (max y − min y) / 2, units of y; 0 for a constant signal.
    """
    y_arr = np.asarray(y, dtype=float)
    if y_arr.ndim != 1 or y_arr.size < 1:
        raise ValueError(f"y must be a 1-D array of at least one sample, got {y_arr.shape}")
    if not np.all(np.isfinite(y_arr)):
        raise ValueError("y must be finite")
    return 0.5 * float(y_arr.max() - y_arr.min())


@dataclass(frozen=True)
class SineFit:
    """Least-squares fit ``y ≈ offset + amplitude · sin(2π t / period + phase)``."""

    amplitude: float
    """Amplitude, units of y (≥ 0)."""
    phase: float
    """Phase, rad, in (−π, π]."""
    offset: float
    """Mean level, units of y."""
    residual: NDArray[np.float64]
    """y minus the fit, per sample."""


def sine_fit(t: ArrayLike, y: ArrayLike, period: float) -> SineFit:
    """Fit the fundamental of a known period to ``y`` by linear least squares.

    Fitting both the reference and the response over whole periods gives the tracking's
    amplitude ratio (``fit_y.amplitude / fit_ref.amplitude``) and phase lag
    (``fit_ref.phase − fit_y.phase``), to compare with |G(jω)| and −∠G(jω) of a model.

    Parameters
    ----------
    t : array_like, shape (n,)
        Sample times, s, strictly increasing; at least 3 samples.
    y : array_like, shape (n,)
        The signal.
    period : float
        Period of the fundamental, s, > 0.

    Returns
    -------
    SineFit
    """
    t_arr = _as_time(t)
    y_arr = _as_signal("y", y, t_arr.size)
    if not (math.isfinite(period) and period > 0.0):
        raise ValueError(f"period={period!r} must be a finite number of seconds > 0")
    if t_arr.size < 3:
        raise ValueError("sine_fit needs at least 3 samples")
    w = 2.0 * math.pi / period
    basis = np.column_stack([np.sin(w * t_arr), np.cos(w * t_arr), np.ones_like(t_arr)])
    (a, b, c), *_ = np.linalg.lstsq(basis, y_arr, rcond=None)
    # a sin + b cos = A sin(wt + φ) with A cos φ = a, A sin φ = b.
    return SineFit(
        amplitude=float(math.hypot(a, b)),
        phase=float(math.atan2(b, a)),
        offset=float(c),
        residual=y_arr - basis @ np.array([a, b, c]),
    )
