"""Seed 1's PD design steps (UFPA 2021, §4.2), as functions.

The bench's plant, linearised, is the double integrator G_p(s) = K/s² with ẍ = K θ
(seed 1 Eq. 7, K = 6.70 m/s²/rad from :attr:`ballbeam_env.params.BenchParams.K`). Seed 1 closes
it with a PD *without the error derivative* (Fig. 31): u = Kp (x_r − x) − Kd ẋ, so

    G_mf(s) = X/X_r = K Kp / (s² + K Kd s + K Kp)                                     (Eq. 18)

and matching it to the normalised second-order system ωn²/(s² + 2ξωn s + ωn²) (Eq. 19) gives

    K Kp = ωn²,    K Kd = 2 ξ ωn.

The specifications (§4.2.1: overshoot M_p < 1 %, 2 % settling t_s < 3 s) bound (ξ, ωn) through
Eqs. 20–21; the seed picks ξ = 0.87, ωn = 1.74 rad/s, rounds the gains to Kp = Kd = 0.45 and
writes G_mf = 3/(s² + 3s + 3) (Eq. 22: 6.7 · 0.45 = 3.015 rounded to 3).

The derivative is filtered, K_D s/(N K_D s + 1) (Eq. 24, N the firmware's ``fd``), and
discretised by pole-zero mapping (Eq. 25): pole z = exp(−T/(N K_D)), the firmware's
``kd = pow(e, - T / (Kd * fd))`` (Appendix A line 85).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import control
import numpy as np

from ballbeam_env.params import bench_params

__all__ = [
    "PDSpec",
    "SEED1_DESIGN",
    "SEED1_SPEC",
    "Seed1PDDesign",
    "closed_loop_tf",
    "damping_bound",
    "derivative_filter_pole",
    "derivative_filter_tf",
    "natural_frequency_bound",
    "pd_gains",
]


@dataclass(frozen=True)
class PDSpec:
    """Performance specification of seed 1 §4.2.1."""

    overshoot: float = 0.01
    """M_p, fraction: "sobressinal M_p < 1 %" (§4.2.1)."""
    settling_time: float = 3.0
    """t_s, s: "t_s^2% < 3 s" (§4.2.1)."""
    band: float = 0.02
    """m_s, fraction: the 2 % settling criterion of t_s (§4.2.1, Eq. 21)."""


@dataclass(frozen=True)
class Seed1PDDesign:
    """The values seed 1 chose and printed (§4.2.4, §4.2.6, Appendix A).

    These are the seed's rounded numbers, kept as printed; :func:`pd_gains` recomputes the
    gains from ``zeta`` and ``wn`` (0.4519 each with the bench's K).
    """

    zeta: float = 0.87
    """ξ, dimensionless (§4.2.4)."""
    wn: float = 1.74
    """ωn, rad/s (§4.2.4)."""
    Kp: float = 0.45
    """K_P, rad/m (§4.2.4, firmware ``Kp``)."""
    Kd: float = 0.45
    """K_D, rad·s/m (§4.2.4, firmware ``Kd``)."""
    fd: float = 0.12
    """N of Eq. 24: derivative filter constant, the filter's time constant being N·K_D
    (0.054 s here). Firmware line 84 ``fd = 0.12``; the text gives the typical range 0.05 to
    0.17 (§4.2.6)."""


SEED1_SPEC = PDSpec()
SEED1_DESIGN = Seed1PDDesign()


def _bench_K() -> float:
    # K is derived once, in params.py, from the ball and channel geometry (seed 1 Eq. 11).
    return bench_params("ufpa").K


def _positive(name: str, value: float) -> float:
    v = float(value)
    if not (math.isfinite(v) and v > 0.0):
        raise ValueError(f"{name}={value!r} must be a finite positive number")
    return v


def damping_bound(overshoot: float) -> float:
    """Least damping ratio that keeps the overshoot below a bound (seed 1 Eq. 20).

    Parameters
    ----------
    overshoot : float
        Maximum overshoot M_p as a fraction of the step, 0 < M_p < 1 (0.01 for 1 %).

    Returns
    -------
    float
        ξ_min = √( ln(M_p)² / (π² + ln(M_p)²) ): an underdamped second-order system
        overshoots by exp(−ξπ/√(1 − ξ²)), which is < M_p exactly when ξ > ξ_min.

    Raises
    ------
    ValueError
        If ``overshoot`` is not in (0, 1).
    """
    mp = float(overshoot)
    if not 0.0 < mp < 1.0:
        raise ValueError(f"overshoot={overshoot!r} must lie in (0, 1) (a fraction, 0.01 = 1 %)")
    ln2 = math.log(mp) ** 2
    return math.sqrt(ln2 / (math.pi**2 + ln2))


def natural_frequency_bound(zeta: float, settling_time: float, band: float = 0.02) -> float:
    """Least natural frequency that settles within a time, given the damping (seed 1 Eq. 21).

    Parameters
    ----------
    zeta : float
        Damping ratio ξ, 0 < ξ < 1 (the bound rests on the underdamped envelope).
    settling_time : float
        Settling time t_s, s, > 0.
    band : float, optional
        Settling criterion m_s as a fraction, 0 < m_s < 1 (default 0.02, the 2 % of §4.2.1).

    Returns
    -------
    float
        ωn_min = −ln(m_s)/(ξ t_s), rad/s: the envelope exp(−ξωn t) of the response has fallen
        to m_s by t_s when ωn > ωn_min.

    Raises
    ------
    ValueError
        If an argument is out of range (the message names it).
    """
    z = float(zeta)
    if not 0.0 < z < 1.0:
        raise ValueError(f"zeta={zeta!r} must lie in (0, 1): Eq. 21 is the underdamped envelope")
    ts = _positive("settling_time", settling_time)
    b = float(band)
    if not 0.0 < b < 1.0:
        raise ValueError(f"band={band!r} must lie in (0, 1) (a fraction, 0.02 = 2 %)")
    return -math.log(b) / (z * ts)


def pd_gains(zeta: float, wn: float, K: float | None = None) -> tuple[float, float]:
    """PD gains that give the closed loop a chosen (ξ, ωn) (seed 1 Eqs. 18–19).

    Parameters
    ----------
    zeta : float
        Damping ratio ξ, > 0.
    wn : float
        Natural frequency ωn, rad/s, > 0.
    K : float, optional
        Plant gain of ẍ = K θ, m/s²/rad. Default: the seed-1 bench's
        ``bench_params("ufpa").K`` (6.70).

    Returns
    -------
    Kp : float
        Proportional gain, rad/m: K Kp = ωn².
    Kd : float
        Derivative gain (on the measured velocity, not the error), rad·s/m: K Kd = 2ξωn.

    Raises
    ------
    ValueError
        If an argument is not positive (the message names it).
    """
    z = _positive("zeta", zeta)
    w = _positive("wn", wn)
    k = _bench_K() if K is None else _positive("K", K)
    return w**2 / k, 2.0 * z * w / k


def closed_loop_tf(Kp: float, Kd: float, K: float | None = None) -> control.TransferFunction:
    """Closed loop of the PD without error derivative on K/s² (seed 1 Eq. 18).

    Parameters
    ----------
    Kp : float
        Proportional gain, rad/m, > 0.
    Kd : float
        Derivative gain, rad·s/m, ≥ 0.
    K : float, optional
        Plant gain, m/s²/rad. Default ``bench_params("ufpa").K``.

    Returns
    -------
    control.TransferFunction
        G_mf(s) = X(s)/X_r(s) = K Kp / (s² + K Kd s + K Kp), continuous time. With the seed's
        Kp = Kd = 0.45 and K = 6.7 this is 3.015/(s² + 3.015 s + 3.015), which the seed rounds
        to 3/(s² + 3s + 3) (Eq. 22).

    Raises
    ------
    ValueError
        If ``Kp`` ≤ 0, ``Kd`` < 0 or ``K`` ≤ 0.
    """
    kp = _positive("Kp", Kp)
    kd = float(Kd)
    if not (math.isfinite(kd) and kd >= 0.0):
        raise ValueError(f"Kd={Kd!r} must be a finite non-negative number")
    k = _bench_K() if K is None else _positive("K", K)
    return control.tf([k * kp], [1.0, k * kd, k * kp])


def derivative_filter_pole(T: float, Kd: float, fd: float) -> float:
    """Pole of the pole-zero-mapped derivative filter (seed 1 Eq. 25, firmware line 85).

    Parameters
    ----------
    T : float
        Sampling period, s (the bench's 20 ms, §4.2.5).
    Kd : float
        Derivative gain K_D, rad·s/m, > 0.
    fd : float
        Filter constant N of Eq. 24 (firmware ``fd``), > 0.

    Returns
    -------
    float
        z_p = exp(−T/(K_D N)): the continuous pole s = −1/(N K_D) of
        K_D s/(N K_D s + 1) (Eq. 24) mapped by z = e^{sT}. The firmware's ``kd``.

    Raises
    ------
    ValueError
        If an argument is not positive (the message names it).
    """
    t = _positive("T", T)
    kd = _positive("Kd", Kd)
    n = _positive("fd", fd)
    return math.exp(-t / (kd * n))


def derivative_filter_tf(T: float, Kd: float, fd: float) -> control.TransferFunction:
    """Discrete derivative filter of seed 1 Eq. 25.

    Parameters
    ----------
    T, Kd, fd : float
        As in :func:`derivative_filter_pole`.

    Returns
    -------
    control.TransferFunction
        G_cd(z) = (z − 1) / (N (z − exp(−T/(N K_D)))), sampling time T. It is the firmware's
        recursion ``ud[0] = (xp[0] - xp[1]) / fd + kd * ud[1]`` (Appendix A line 280).
        Its high-frequency gain is 1/N, as Eq. 24's; at low frequency it differentiates with
        gain T/(N(1 − z_p)), which tends to K_D when T ≪ N K_D (0.54 for K_D = 0.45 at the
        bench's T = 20 ms, N K_D = 54 ms). The firmware multiplies by nothing else: K_D
        enters only through the pole.
    """
    p = derivative_filter_pole(T, Kd, fd)
    n = float(fd)
    return control.tf([1.0, -1.0], [n, -n * p], float(T))


def theory_response(t: np.ndarray, x_ref: np.ndarray) -> np.ndarray:
    """The theoretical ball position: G_mf (Côrte Real (2021) Eq. 22) driven by the reference.

    G_mf is :func:`closed_loop_tf` with the chosen gains on the bench's K. The reference is
    piecewise constant over each control period (the environment holds it for the frame), so
    G_mf is discretised with a zero-order hold at the recording's step: exact at the samples,
    with each reference step at its own sample (a linear interpolation of the input would put
    it half a period early). Zero initial state: the ball at rest in the middle.
    """
    t = np.asarray(t, dtype=float)
    u = np.asarray(x_ref, dtype=float)
    if t.size < 2:
        return np.zeros_like(u)
    dt = float(np.median(np.diff(t)))
    g_mf = closed_loop_tf(SEED1_DESIGN.Kp, SEED1_DESIGN.Kd)
    discrete = control.sample_system(g_mf, dt, method="zoh")
    response = control.forced_response(discrete, T=np.arange(t.size) * dt, U=u)
    return np.asarray(response.outputs, dtype=float).reshape(-1)
