"""The PD design steps of Côrte Real (2021), §4.2, as functions, and G_mf's linear theory.

The bench's plant, linearised, is the double integrator G_p(s) = K/s² with ẍ = K θ
(Eq. 7, K = 6.70 m/s²/rad from :attr:`ballbeam_env.params.BenchParams.K`). The thesis closes
it with a PD *without the error derivative* (Fig. 31): u = Kp (x_r − x) − Kd ẋ, so

    G_mf(s) = X/X_r = K Kp / (s² + K Kd s + K Kp)                                     (Eq. 18)

and matching it to the normalised second-order system ωn²/(s² + 2ξωn s + ωn²) (Eq. 19) gives

    K Kp = ωn²,    K Kd = 2 ξ ωn.

The specifications (§4.2.1: overshoot M_p < 1 %, 2 % settling t_s < 3 s) bound (ξ, ωn) through
Eqs. 20–21; the thesis picks ξ = 0.87, ωn = 1.74 rad/s, rounds the gains to Kp = Kd = 0.45 and
writes G_mf = 3/(s² + 3s + 3) (Eq. 22: 6.7 · 0.45 = 3.015 rounded to 3).

The derivative is filtered, K_D s/(N K_D s + 1) (Eq. 24, N the firmware's ``fd``), and
discretised by pole-zero mapping (Eq. 25): pole z = exp(−T/(N K_D)), the firmware's
``kd = pow(e, - T / (Kd * fd))`` (Appendix A line 85).

The linear theory the measurements are held against is here once: :func:`g_mf` (Eq. 22 with
the firmware's gains), :func:`theory_response` (its response to a sampled reference, the curve
beside the measurements of Figs. 42–43) and :func:`theory_frequency` (its gain and lag at a
period), both for the benchmark's theory rows; :func:`sampled_response` is the sampling they and
the ``"pd"`` controller's design curve share.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import control
import numpy as np

from ballbeam_env.checks import non_negative, positive, real
from ballbeam_env.params import bench_params

__all__ = [
    "PDSpec",
    "FIRMWARE_DESIGN",
    "FIRMWARE_SPEC",
    "PDDesign",
    "closed_loop_tf",
    "g_mf",
    "sampled_response",
    "theory_frequency",
    "theory_response",
    "damping_bound",
    "derivative_filter_pole",
    "derivative_filter_tf",
    "natural_frequency_bound",
    "pd_gains",
]


@dataclass(frozen=True)
class PDSpec:
    """Performance specification of Côrte Real (2021) §4.2.1."""

    overshoot: float = 0.01
    """M_p, fraction: "sobressinal M_p < 1 %" (§4.2.1)."""
    settling_time: float = 3.0
    """t_s, s: "t_s^2% < 3 s" (§4.2.1)."""
    band: float = 0.02
    """m_s, fraction: the 2 % settling criterion of t_s (§4.2.1, Eq. 21)."""


@dataclass(frozen=True)
class PDDesign:
    """The values Côrte Real (2021) chose and printed (§4.2.4, §4.2.6, Appendix A).

    These are the thesis' rounded numbers, kept as printed; :func:`pd_gains` recomputes the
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


FIRMWARE_SPEC = PDSpec()
"""The specification the firmware's PD was designed to."""
FIRMWARE_DESIGN = PDDesign()
"""The design the firmware runs (its ``Kp``, ``Kd``, ``fd``, lines 82–84 of the listing)."""


def _bench_K() -> float:
    # K is derived once, in params.py, from the ball and channel geometry (Eq. 11).
    return bench_params("ufpa").K


def damping_bound(overshoot: float) -> float:
    """Least damping ratio that keeps the overshoot below a bound (Eq. 20).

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
    mp = real("overshoot", overshoot)
    if not 0.0 < mp < 1.0:
        raise ValueError(f"overshoot={overshoot!r} must lie in (0, 1) (a fraction, 0.01 = 1 %)")
    ln2 = math.log(mp) ** 2
    return math.sqrt(ln2 / (math.pi**2 + ln2))


def natural_frequency_bound(zeta: float, settling_time: float, band: float = 0.02) -> float:
    """Least natural frequency that settles within a time, given the damping (Eq. 21).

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
    z = real("zeta", zeta)
    if not 0.0 < z < 1.0:
        raise ValueError(f"zeta={zeta!r} must lie in (0, 1): Eq. 21 is the underdamped envelope")
    ts = positive("settling_time", settling_time)
    b = real("band", band)
    if not 0.0 < b < 1.0:
        raise ValueError(f"band={band!r} must lie in (0, 1) (a fraction, 0.02 = 2 %)")
    return -math.log(b) / (z * ts)


def pd_gains(zeta: float, wn: float, K: float | None = None) -> tuple[float, float]:
    """PD gains that give the closed loop a chosen (ξ, ωn) (Eqs. 18–19).

    Parameters
    ----------
    zeta : float
        Damping ratio ξ, > 0.
    wn : float
        Natural frequency ωn, rad/s, > 0.
    K : float, optional
        Plant gain of ẍ = K θ, m/s²/rad. Default: the UFPA bench's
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
    z = positive("zeta", zeta)
    w = positive("wn", wn)
    k = _bench_K() if K is None else positive("K", K)
    return w**2 / k, 2.0 * z * w / k


def closed_loop_tf(Kp: float, Kd: float, K: float | None = None) -> control.TransferFunction:
    """Closed loop of the PD without error derivative on K/s² (Eq. 18).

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
        G_mf(s) = X(s)/X_r(s) = K Kp / (s² + K Kd s + K Kp), continuous time. With the chosen
        Kp = Kd = 0.45 and K = 6.7 this is 3.015/(s² + 3.015 s + 3.015), which the thesis rounds
        to 3/(s² + 3s + 3) (Eq. 22).

    Raises
    ------
    ValueError
        If ``Kp`` ≤ 0, ``Kd`` < 0 or ``K`` ≤ 0.
    """
    kp = positive("Kp", Kp)
    kd = non_negative("Kd", Kd)
    k = _bench_K() if K is None else positive("K", K)
    return control.tf([k * kp], [1.0, k * kd, k * kp])


def derivative_filter_pole(T: float, Kd: float, fd: float) -> float:
    """Pole of the pole-zero-mapped derivative filter (Eq. 25, firmware line 85).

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
    t = positive("T", T)
    kd = positive("Kd", Kd)
    n = positive("fd", fd)
    return math.exp(-t / (kd * n))


def derivative_filter_tf(T: float, Kd: float, fd: float) -> control.TransferFunction:
    """Discrete derivative filter of Eq. 25.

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


def g_mf() -> control.TransferFunction:
    """G_mf of Eq. 22: the firmware's gains (:data:`FIRMWARE_DESIGN`) on the bench's K."""
    return closed_loop_tf(FIRMWARE_DESIGN.Kp, FIRMWARE_DESIGN.Kd)


def sampled_response(g: control.TransferFunction, u: np.ndarray, dt: float) -> np.ndarray:
    """A continuous system driven from rest by an input held over each period ``dt``.

    ``g`` is discretised with a zero-order hold at ``dt``: exact at the samples for an input
    that is piecewise constant over each period, as the environment holds its reference over
    a frame, with each input step at its own sample (a linear interpolation of the input would
    put it half a period early).

    Parameters
    ----------
    g : control.TransferFunction
        Continuous time, one input, one output.
    u : ndarray, shape (n,)
        The input at the samples ``k dt``, n ≥ 2.
    dt : float
        Sampling period, s, > 0.

    Returns
    -------
    ndarray, shape (n,)
        The output at the samples, the first from the zero initial state.
    """
    u = np.asarray(u, dtype=float)
    if u.ndim != 1 or u.size < 2:
        raise ValueError(f"u has shape {u.shape}; allowed: (n,) with n >= 2 samples")
    discrete = control.sample_system(g, positive("dt", dt), method="zoh")
    response = control.forced_response(discrete, T=np.arange(u.size) * dt, U=u)
    return np.asarray(response.outputs, dtype=float).reshape(-1)


def theory_response(t: np.ndarray, x_ref: np.ndarray) -> np.ndarray:
    """The theoretical ball position: G_mf (Eq. 22) driven by a sampled reference.

    The curve Côrte Real (2021) plots beside its measurements (Figs. 42–43): :func:`g_mf`
    through :func:`sampled_response` at the recording's step (the median of ``diff(t)``), from
    zero initial state, the ball at rest in the middle as the benchmark's scenarios start it.

    Parameters
    ----------
    t : ndarray, shape (n,)
        s: the sample times, evenly spaced.
    x_ref : ndarray, shape (n,)
        m: the reference at the samples, held until the next.

    Returns
    -------
    ndarray, shape (n,)
        m: the ball's position at the samples (zeros if fewer than two samples).

    Raises
    ------
    ValueError
        If ``t`` and ``x_ref`` differ in length.
    """
    t = np.asarray(t, dtype=float)
    u = np.asarray(x_ref, dtype=float)
    if t.size < 2:
        return np.zeros_like(u)
    if u.size != t.size:
        raise ValueError(f"x_ref has {u.size} samples and t has {t.size}; they must match")
    dt = float(np.median(np.diff(t)))
    return sampled_response(g_mf(), u, dt)


def theory_frequency(period: float) -> tuple[float, float]:
    """|G_mf(jω)| and the phase lag −∠G_mf(jω), degrees, at ω = 2π/period (``period`` in s)."""
    value = complex(control.evalfr(g_mf(), 2j * math.pi / positive("period", period)))
    return abs(value), -math.degrees(math.atan2(value.imag, value.real))
