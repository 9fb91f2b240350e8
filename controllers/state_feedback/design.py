"""Gain design: pole placement, observers, LQR (continuous and sampled), reference gains.

python-control does the numerics: :func:`control.place` (Tits–Yang), falling back to
:func:`control.place_acker` when a pole repeats more often than B has columns (Nascimento
(2021)'s observer poles −8, −8, −10, −10), :func:`control.lqr` and, for sampled models,
:func:`control.dlqr`. Nascimento (2021) used Scilab's ``ppol`` and ``lqr`` (Appendix A).

Reference feed (Eq. 3.26): u = −[0 K₂ K₃ K₄] x + K₁ (r_ref − x₁) = −K x + K₁ r_ref. For the
chain of integrators the DC gain is exactly 1: K₁ = −1/(C (A − BK)⁻¹ B).
:func:`paper_reference_gain` is the paper's form, :func:`reference_gain` the general one.
"""

from __future__ import annotations

from typing import Literal

import control
import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.linalg import expm

__all__ = [
    "dlqr_gain",
    "feedback_eigenvalues",
    "lqr_gain",
    "matrix_arg",
    "observer_gain",
    "paper_reference_gain",
    "place_gain",
    "reference_gain",
    "siso_loop",
    "square_arg",
    "zoh",
]

Matrix = NDArray[np.float64]


def matrix_arg(name: str, M: ArrayLike) -> Matrix:
    """``M`` as a finite 2-D float array, or a ValueError naming ``name``."""
    arr = np.asarray(M, dtype=float)
    if arr.ndim != 2:
        raise ValueError(f"{name} must be a 2-D array, got shape {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} must be finite")
    return arr


def square_arg(name: str, M: ArrayLike) -> Matrix:
    """``M`` as a finite, square, non-empty float array, or a ValueError naming ``name``."""
    arr = matrix_arg(name, M)
    if arr.shape[0] != arr.shape[1] or arr.shape[0] == 0:
        raise ValueError(f"{name} must be square and non-empty, got shape {arr.shape}")
    return arr


def _poles(poles: ArrayLike, n: int, name: str = "poles") -> NDArray[np.complex128]:
    p = np.atleast_1d(np.asarray(poles, dtype=complex))
    if p.ndim != 1 or p.size != n:
        raise ValueError(f"{name} must list exactly {n} eigenvalues (one per state), got {p.size}")
    if not np.all(np.isfinite(p)):
        raise ValueError(f"{name} must be finite")
    # A real gain can only place a self-conjugate set: every complex pole needs its conjugate.
    tol = 1e-9 * (1.0 + np.abs(p))
    unmatched = [
        complex(z)
        for z, tz in zip(p, tol, strict=True)
        if abs(z.imag) > tz and np.min(np.abs(p - np.conj(z))) > tz
    ]
    if unmatched:
        raise ValueError(f"{name} must come in complex-conjugate pairs; unmatched: {unmatched}")
    return p


def _max_multiplicity(p: NDArray[np.complex128]) -> int:
    tol = 1e-8 * (1.0 + np.abs(p))
    return int(np.max(np.sum(np.abs(p[:, None] - p[None, :]) <= tol[:, None], axis=1)))


def _place(
    A: Matrix,
    B: Matrix,
    poles: ArrayLike,
    b_name: str,
    what: str,
) -> Matrix:
    n = A.shape[0]
    if B.shape[0] != n or B.shape[1] == 0:
        raise ValueError(f"{b_name} must have {n} rows (one per state), got shape {B.shape}")
    p = _poles(poles, n)
    if np.linalg.matrix_rank(control.ctrb(A, B)) < n:
        raise ValueError(f"{what} is not {'controllable' if b_name == 'B' else 'observable'}")
    m = np.linalg.matrix_rank(B)
    if _max_multiplicity(p) <= m:
        return np.asarray(control.place(A, B, p), dtype=float)
    if B.shape[1] == 1:
        # Tits–Yang cannot place a pole more often than rank(B); for a single input the gain
        # is unique anyway and Ackermann's formula gives it.
        return np.asarray(control.place_acker(A, B, p), dtype=float).reshape(1, n)
    raise ValueError(
        f"poles repeat a value more than rank({b_name}) = {m} times, which a multi-input "
        "design cannot place here; spread them slightly"
    )


def place_gain(A: ArrayLike, B: ArrayLike, poles: ArrayLike) -> Matrix:
    """State-feedback gain that places the closed-loop eigenvalues.

    K = place_gain(A, B, poles)

    Parameters
    ----------
    A : array_like, shape (n, n)
        Dynamics matrix.
    B : array_like, shape (n, m)
        Input matrix.
    poles : array_like, shape (n,)
        Desired eigenvalues of A − B K, 1/s; complex ones in conjugate pairs. A value may
        repeat (for single-input systems, any number of times).

    Returns
    -------
    K : ndarray, shape (m, n)
        Gain such that u = −K x gives ẋ = (A − B K) x with the eigenvalues ``poles``
        (Nascimento (2021) Eqs. 3.20–3.23; Scilab ``ppol(A, B, poles)``).

    Raises
    ------
    ValueError
        If the shapes disagree, ``poles`` is not a self-conjugate set of n values, (A, B) is
        not controllable, or a multi-input design repeats a pole more than rank(B) times.

    Notes
    -----
    Uses :func:`control.place` (Tits–Yang) and, where a pole repeats more often than B has
    independent columns, :func:`control.place_acker` (single input only).

    Examples
    --------
    >>> A, B, C, D = linear_model("quanser")
    >>> K = place_gain(A, B, [-0.5 + 1j, -0.5 - 1j, -1 + 2j, -1 - 2j])
    >>> np.round(K, 3)  # Nascimento (2021) §5.2: [-0.892 -1.07 8.25 3]
    array([[-0.892, -1.07 ,  8.25 ,  3.   ]])
    """
    A_ = square_arg("A", A)
    B_ = matrix_arg("B", B)
    return _place(A_, B_, poles, "B", "(A, B)")


def observer_gain(A: ArrayLike, C: ArrayLike, poles: ArrayLike) -> Matrix:
    """Full-order observer gain that places the estimation-error eigenvalues.

    Ke = observer_gain(A, C, poles)

    Parameters
    ----------
    A, C : array_like, shapes (n, n) and (p, n)
        Dynamics and output matrices.
    poles : array_like, shape (n,)
        Desired eigenvalues of A − Ke C, 1/s, as for :func:`place_gain` (Nascimento (2021)'s
        −8, −8, −10, −10 repeat).

    Returns
    -------
    Ke : ndarray, shape (n, p)
        Observer gain of x̂' = A x̂ + B u + Ke (y − C x̂) (Nascimento (2021) Eq. 3.31): the error
        e = x − x̂ obeys ė = (A − Ke C) e (Eq. 3.34). Designed by duality, as the paper's
        ``ppol(A', C', poles)'``.

    Raises
    ------
    ValueError
        If the shapes disagree, ``poles`` is not a self-conjugate set of n values, or (A, C)
        is not observable.
    """
    A_ = square_arg("A", A)
    C_ = matrix_arg("C", C)
    n = A_.shape[0]
    if C_.shape[1] != n or C_.shape[0] == 0:
        raise ValueError(f"C must have {n} columns (one per state), got shape {C_.shape}")
    return _place(A_.T, C_.T, poles, "C", "(A, C)").T


def _unstable_modes_pbh(
    A: Matrix, M: Matrix, stacked: Literal["h", "v"], discrete: bool = False
) -> bool:
    """PBH test on the unstable eigenvalues (Re ≥ 0, or |λ| ≥ 1 when ``discrete``)."""
    n = A.shape[0]
    eig = np.linalg.eigvals(A)
    tol = 1e-9 * max(1.0, float(np.max(np.abs(eig))))
    unstable = np.abs(eig) >= 1.0 - tol if discrete else eig.real >= -tol
    for lam in eig[unstable]:
        shifted = A - lam * np.eye(n)
        pencil = np.hstack([shifted, M]) if stacked == "h" else np.vstack([shifted, M])
        if np.linalg.matrix_rank(pencil) < n:
            return False
    return True


def lqr_gain(
    A: ArrayLike,
    B: ArrayLike,
    Q: ArrayLike,
    R: ArrayLike | float,
) -> tuple[Matrix, NDArray[np.complex128]]:
    """Linear-quadratic regulator gain and the closed-loop eigenvalues.

    K, eig = lqr_gain(A, B, Q, R)

    Parameters
    ----------
    A : array_like, shape (n, n)
        Dynamics matrix.
    B : array_like, shape (n, m)
        Input matrix.
    Q : array_like, shape (n, n)
        State weight, symmetric positive semi-definite (Nascimento (2021): diag(1, 0, 0, 0), …).
    R : array_like, shape (m, m), or float when m = 1
        Input weight, symmetric positive definite (Nascimento (2021): 0.002, 1.002, 1.502).

    Returns
    -------
    K : ndarray, shape (m, n)
        Gain minimising J = ∫₀^∞ (xᵀ Q x + uᵀ R u) dt under u = −K x (Nascimento (2021) Eq. 3.42):
        K = R⁻¹ Bᵀ P with P the stabilising solution of AᵀP + PA − PBR⁻¹BᵀP + Q = 0
        (Eqs. 3.54, 3.56). Scilab's ``-lqr(P, Q, R)`` of the paper's script.
    eig : ndarray, shape (n,), complex
        Eigenvalues of A − B K ("autovalores correspondentes", Tables 2–4), 1/s.

    Raises
    ------
    ValueError
        If the shapes disagree, Q is not symmetric PSD, R is not symmetric PD, (A, B) is not
        stabilisable or (Q, A) not detectable (then no stabilising solution exists).

    Notes
    -----
    Solved by :func:`control.lqr`.
    """
    A_, B_, Q_, R_ = _lqr_problem(A, B, Q, R, discrete=False)
    K, _, eig = control.lqr(A_, B_, Q_, R_)
    return np.asarray(K, dtype=float), np.asarray(eig, dtype=complex)


def dlqr_gain(
    Phi: ArrayLike,  # noqa: N803
    Gamma: ArrayLike,  # noqa: N803
    Q: ArrayLike,  # noqa: N803
    R: ArrayLike | float,  # noqa: N803
) -> tuple[Matrix, NDArray[np.complex128]]:
    """Discrete linear-quadratic regulator gain and the closed-loop eigenvalues.

    K, eig = dlqr_gain(Phi, Gamma, Q, R)

    The sampled counterpart of :func:`lqr_gain`, for a model x[k+1] = Φ x[k] + Γ u[k]
    (e.g. a zero-order hold at the period T).

    Parameters
    ----------
    Phi, Gamma : array_like, shapes (n, n) and (n, m)
        Transition and input matrices.
    Q, R : array_like
        Weights as for :func:`lqr_gain`.

    Returns
    -------
    K : ndarray, shape (m, n)
        Gain minimising J = Σₖ (x[k]ᵀ Q x[k] + u[k]ᵀ R u[k]) under u = −K x: K = (R + ΓᵀPΓ)⁻¹
        ΓᵀPΦ, P the stabilising solution of the discrete algebraic Riccati equation
        P = ΦᵀPΦ − ΦᵀPΓ (R + ΓᵀPΓ)⁻¹ ΓᵀPΦ + Q. A sum over samples T apart weighs both
        terms by 1/T against Nascimento (2021)'s integral (Eq. 3.42), so the same Q and R apply.
    eig : ndarray, shape (n,), complex
        Eigenvalues of Φ − Γ K (z-plane; |z| < 1).

    Raises
    ------
    ValueError
        As :func:`lqr_gain`, with stability meaning |z| < 1.

    Notes
    -----
    Solved by :func:`control.dlqr`.
    """
    A_, B_, Q_, R_ = _lqr_problem(Phi, Gamma, Q, R, discrete=True, names=("Phi", "Gamma"))
    K, _, eig = control.dlqr(A_, B_, Q_, R_)
    return np.asarray(K, dtype=float), np.asarray(eig, dtype=complex)


def _lqr_problem(
    A: ArrayLike,
    B: ArrayLike,
    Q: ArrayLike,
    R: ArrayLike | float,
    discrete: bool,
    names: tuple[str, str] = ("A", "B"),
) -> tuple[Matrix, Matrix, Matrix, Matrix]:
    """Validate an LQR problem; return (A, B, Q, R) as float arrays."""
    a_name, b_name = names
    A_ = square_arg(a_name, A)
    B_ = matrix_arg(b_name, B)
    n = A_.shape[0]
    if B_.shape[0] != n or B_.shape[1] == 0:
        raise ValueError(f"{b_name} must have {n} rows (one per state), got shape {B_.shape}")
    m = B_.shape[1]
    Q_ = square_arg("Q", Q)
    if Q_.shape != (n, n):
        raise ValueError(f"Q must have shape ({n}, {n}), got {Q_.shape}")
    if not np.allclose(Q_, Q_.T, rtol=0.0, atol=1e-12 * max(1.0, np.abs(Q_).max())):
        raise ValueError("Q must be symmetric")
    if np.min(np.linalg.eigvalsh(Q_)) < -1e-12 * max(1.0, np.abs(Q_).max()):
        raise ValueError("Q must be positive semi-definite")
    R_arr = np.asarray(R, dtype=float)
    R_ = R_arr.reshape(1, 1) if R_arr.ndim == 0 else square_arg("R", R_arr)
    if R_.shape != (m, m):
        raise ValueError(f"R must have shape ({m}, {m}) (one row per input), got {R_.shape}")
    if not np.all(np.isfinite(R_)) or not np.allclose(R_, R_.T):
        raise ValueError("R must be finite and symmetric")
    if np.min(np.linalg.eigvalsh(R_)) <= 0.0:
        raise ValueError("R must be positive definite")
    if not _unstable_modes_pbh(A_, B_, "h", discrete):
        raise ValueError(
            f"({a_name}, {b_name}) is not stabilisable: {b_name} cannot reach an unstable "
            f"mode of {a_name}"
        )
    if not _unstable_modes_pbh(A_, Q_, "v", discrete):
        raise ValueError(
            f"(Q, {a_name}) is not detectable: Q does not weigh an unstable mode of {a_name}"
        )
    return A_, B_, Q_, R_


# --------------------------------------------------------------------------------------------
# Reference feed and closed loops
# --------------------------------------------------------------------------------------------


def siso_loop(
    what: str, A: ArrayLike, B: ArrayLike, C: ArrayLike, K: ArrayLike
) -> tuple[Matrix, Matrix, Matrix, Matrix]:
    """(A, B, C, K) as float arrays of a single-input single-output loop, or a ValueError."""
    A_ = square_arg("A", A)
    n = A_.shape[0]
    B_ = matrix_arg("B", B)
    C_ = matrix_arg("C", C)
    K_ = np.asarray(K, dtype=float).reshape(1, -1)
    if B_.shape != (n, 1) or C_.shape != (1, n) or K_.shape != (1, n):
        raise ValueError(
            f"{what} needs a SISO loop: B ({n}, 1), C (1, {n}), K (1, {n}); got "
            f"B {B_.shape}, C {C_.shape}, K {K_.shape}"
        )
    return A_, B_, C_, K_


def paper_reference_gain(K: ArrayLike) -> float:
    """Reference gain of Nascimento (2021) Eq. 3.26: K₁, the gain on the first state.

    Parameters
    ----------
    K : array_like, shape (1, n) or (n,)
        State-feedback gain (single input).

    Returns
    -------
    float
        K₁: u = −[0 K₂ … Kₙ] x + K₁ (r_ref − x₁) = −K x + K₁ r_ref. The input vector of
        Eqs. 5.1/5.3/5.5 is B K₁ (e.g. [0, 0, 0, −0.892]ᵀ for the first pole set).
    """
    k = np.asarray(K, dtype=float).reshape(-1)
    if k.size == 0:
        raise ValueError("K must not be empty")
    return float(k[0])


def reference_gain(A: ArrayLike, B: ArrayLike, C: ArrayLike, K: ArrayLike) -> float:
    """Static reference gain that makes the closed loop's DC gain one.

    Parameters
    ----------
    A : array_like, shape (n, n)
    B : array_like, shape (n, 1)
    C : array_like, shape (1, n)
    K : array_like, shape (1, n)
        A stabilising state-feedback gain.

    Returns
    -------
    float
        N = −1 / (C (A − B K)⁻¹ B), so that u = −K x + N r_ref gives y → r_ref. For the paper's
        chain of integrators with y = x₁ this equals K₁ (:func:`paper_reference_gain`).

    Raises
    ------
    ValueError
        If the system is not single-input single-output, A − B K is singular, or the loop
        has no DC gain to scale.
    """
    A_, B_, C_, K_ = siso_loop("reference_gain", A, B, C, K)
    n = A_.shape[0]
    acl = A_ - B_ @ K_
    if np.linalg.matrix_rank(acl) < n:
        raise ValueError("A - B K is singular: the closed loop has a pole at 0")
    dc = float(-(C_ @ np.linalg.solve(acl, B_))[0, 0])
    if dc == 0.0:
        raise ValueError("the closed loop has zero DC gain from the input: N is undefined")
    return 1.0 / dc


def zoh(A: Matrix, B: Matrix, T: float) -> tuple[Matrix, Matrix]:  # noqa: N803
    """Exact zero-order hold of ẋ = A x + B u at the period T: (Φ, Γ) of x[k+1] = Φ x[k] + Γ u[k].

    The exponential of the augmented matrix [[A, B], [0, 0]] T.
    """
    n, m = B.shape
    M = np.zeros((n + m, n + m))  # noqa: N806
    M[:n, :n], M[:n, n:] = A, B
    E = expm(M * T)  # noqa: N806
    return E[:n, :n], E[:n, n:]


def feedback_eigenvalues(A: ArrayLike, B: ArrayLike, K: ArrayLike) -> NDArray[np.complex128]:
    """Eigenvalues of A − B K: a state-feedback loop's (B, K) or an observer's error map (Ke, C)."""
    return np.linalg.eigvals(np.asarray(A) - np.asarray(B) @ np.asarray(K))
