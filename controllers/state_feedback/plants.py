"""The plants the state feedback is designed for, linearised.

Nascimento (2021) models the ball on the beam with the states x = (r, ṙ, α, α̇) — ball
position, m; its velocity, m/s; beam angle, rad; its rate, rad/s — and the beam's angular
acceleration u = α̈ (rad/s²) as input (Eq. 4.12): ẋ = A x + B u, y = C x, a chain of four
integrators r'''' = a u with a = −m g / (J/R² + m) (≈ −7 m/s²/rad, Eq. 4.14). Its α > 0 pushes
the ball toward −r; the project's beams have ẍ = +K sin θ (θ > 0 lowers the +x end), so the
UFPA bench's model (:func:`linear_model` ``"ufpa"``) has a = +K.

Also here: the push of the beam's angular acceleration on a ball riding above the hinge
(:func:`rotation_coupling`, the UFPA bench) and the Quanser bench's linearised ball dynamics
with its rolling radius on the rods (:func:`bench_linear_model`).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ballbeam_env.params import bench_params

__all__ = [
    "LINEAR_MODEL_PRESETS",
    "QUANSER_BB01",
    "QuanserBB01Params",
    "bench_linear_model",
    "linear_model",
    "rotation_coupling",
]

Matrix = NDArray[np.float64]


@dataclass(frozen=True)
class QuanserBB01Params:
    """Nascimento (2021)'s ball & beam (Quanser BB01 numbers), as its Scilab script has them.

    Table 1 (§4) and the Appendix A script differ on two values; the script is what produced
    every number the paper prints (A = −7 in Eq. 4.14, the gains of §5.1–5.2, Tables 2–4), so
    the defaults follow the script and Table 1's values are kept beside them.
    """

    mass: float = 0.064
    """m, kg: ball mass (Table 1; script ``m=0.064``)."""
    radius: float = 0.0127
    """R, m: ball radius (Table 1; script ``R= 0.0127``)."""
    lever_arm: float = 0.0254
    """d, m: servo lever arm of Eq. 4.8, α = (d/L) θ (Table 1; script ``d=0.0254``). Does
    not enter A: the model's input is the beam's α̈, not the servo angle θ."""
    gravity: float = 9.81
    """g, m/s² (Table 1; script ``g=9.81``)."""
    beam_length: float = 0.4255
    """L, m: beam length as the script has it (``L=0.4255``). Enters only Eq. 4.8."""
    table1_beam_length: float = 0.4225
    """L, m, as Table 1 prints it (differs from the script's 0.4255)."""
    table1_inertia: float = 9.99e-6
    """J, kg·m², as Table 1 prints it. The script computes J = 2mR²/5 = 4.13e-6 instead; with
    Table 1's J the A entry would be −4.99, not the −7 of Eq. 4.14."""

    @property
    def inertia(self) -> float:
        """J, kg·m²: solid sphere, 2 m R² / 5 (Eq. 4.3; script ``J=(2/5)*m*R^2``)."""
        return 0.4 * self.mass * self.radius**2

    @property
    def a(self) -> float:
        """A[1, 2], m/s²/rad: −m g/(J/R² + m) (Eq. 4.12, script ``K=-m*g/(((J/R^2)+m))``).

        = −5g/7 = −7.0071 for a solid sphere; Eq. 4.14 prints it as −7.
        """
        m, r = self.mass, self.radius
        return -m * self.gravity / (self.inertia / r**2 + m)


QUANSER_BB01 = QuanserBB01Params()

LINEAR_MODEL_PRESETS: tuple[str, ...] = ("quanser", "ufpa")


def _chain_model(a: float) -> tuple[Matrix, Matrix, Matrix, Matrix]:
    A = np.array(
        [[0.0, 1.0, 0.0, 0.0], [0.0, 0.0, a, 0.0], [0.0, 0.0, 0.0, 1.0], [0.0, 0.0, 0.0, 0.0]]
    )
    B = np.array([[0.0], [0.0], [0.0], [1.0]])
    C = np.array([[1.0, 0.0, 0.0, 0.0]])
    D = np.zeros((1, 1))
    return A, B, C, D


def linear_model(preset: str = "quanser") -> tuple[Matrix, Matrix, Matrix, Matrix]:
    """Linear ball & beam model in Nascimento (2021)'s state-space form.

    Parameters
    ----------
    preset : {"quanser", "ufpa"}
        ``"quanser"``: Nascimento (2021)'s model exactly as its script has it (Eq. 4.12 with
        :data:`QUANSER_BB01`): states (r, ṙ, α, α̇), input α̈, output r, A[1, 2] =
        −m g/(J/R² + m) = −7.007 (the paper's own sign: α > 0 accelerates the ball toward −r).
        ``"ufpa"``: the UFPA bench, same structure with states (x, ẋ, θ, θ̇), input θ̈,
        output x and A[1, 2] = +K = ``bench_params("ufpa").K`` (6.70 m/s²/rad: the
        linearisation of ẍ = K sin θ, θ > 0 lowering the +x end).

    Returns
    -------
    A : ndarray, shape (4, 4)
        Dynamics matrix, 1/s (and m/s²/rad in A[1, 2]).
    B : ndarray, shape (4, 1)
        Input matrix: u = α̈ (rad/s²) drives the last state.
    C : ndarray, shape (1, 4)
        Output matrix: y = r (m).
    D : ndarray, shape (1, 1)
        Zero feedthrough.

    Raises
    ------
    ValueError
        If ``preset`` is not one of :data:`LINEAR_MODEL_PRESETS`.
    """
    if preset == "quanser":
        return _chain_model(QUANSER_BB01.a)
    if preset == "ufpa":
        # K comes from the bench's geometry (params.py, Côrte Real (2021) Eq. 11), not retyped.
        return _chain_model(bench_params("ufpa").K)
    raise ValueError(
        f"preset={preset!r} is not a known linear model; allowed values: "
        f"{list(LINEAR_MODEL_PRESETS)}"
    )


def _ball_lever(bench: Any) -> float:
    """m: h + J/(m r), the lever through which the beam's angular acceleration drives the ball
    (h the ball's centre above the hinge axis; J, m, r its inertia, mass and rolling radius)."""
    ball = bench.ball
    return bench.ball_rest_z + ball.inertia / (ball.mass * ball.rolling_radius)


def rotation_coupling(bench: Any) -> float:
    """κ, m/rad: how the beam's angular acceleration moves the ball along the beam.

    Parameters
    ----------
    bench : BenchParams
        ``env.unwrapped.physics.params``.

    Returns
    -------
    float
        κ = −(h + J/(m r)) K / g. The Lagrangian of a ball (mass m, inertia J, rolling radius
        r on the two rails) whose centre rides h above the hinge axis of a beam at angle θ,

            L = ½ m ((ẋ + h θ̇)² + x² θ̇²) + ½ J (ẋ/r + θ̇)² + m g (x sin θ − h cos θ),

        gives (m + J/r²) ẍ + (m h + J/r) θ̈ = m g sin θ + m x θ̇², i.e. ẍ = K sin θ + κ θ̈
        + K x θ̇²/g with K = g/(1 + J/(m r²)) (Côrte Real (2021) Eq. 11). Its Eq. 7 drops the
        θ̈ term; on this bench (h = 53 mm) a 100 rad/s² swing of the servo pushes the ball by
        4 m/s² the "wrong" way, as much as 35° of tilt would. The centripetal term is dropped.
    """
    return -_ball_lever(bench) * bench.K / bench.gravity


def bench_linear_model(bench: Any) -> tuple[float, float]:
    """The BB01's linearised ball dynamics in Nascimento (2021)'s convention, r̈ = a α + κ α̈.

    Parameters
    ----------
    bench : BenchParams
        ``bench_params("quanser")`` (or ``env.unwrapped.physics.params``).

    Returns
    -------
    a : float
        m/s²/rad: −g / (1 + 2R²/(5r²)), r the rolling radius on the two rods (−6.40;
        Nascimento (2021)'s flat track has r = R: −5g/7 = −7.007).
    kappa : float
        m/rad: (h + J/(m r)) / (1 + 2R²/(5r²)), h the ball's centre above the pivot axis: the
        beam's angular acceleration pushes the ball along it (the Lagrangian of
        :func:`rotation_coupling`, in Nascimento (2021)'s sign), +0.026.
        Nascimento (2021)'s Lagrangian puts the ball on the pivot's axis (h = 0) and drops J α̈/r.
    """
    ratio = bench.rolling_radius_ratio
    return -bench.gravity / ratio, _ball_lever(bench) / ratio
