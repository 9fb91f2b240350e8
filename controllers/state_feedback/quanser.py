"""Nascimento (2021)'s state feedback on its own bench, the Quanser BB01 (``BallBeamQuanser-v0``).

The paper designs for the BB01 itself, so here its design is used as it stands: its model
(:func:`~controllers.state_feedback.linear_model` ``"quanser"``: states (r, ṙ, α, α̇), input
u = α̈, A[1, 2] = −m g/(J/R² + m) = −7.007), its gains (§5.2 pole sets, §5.3 LQR weights, both
continuous), its reference feed (Eq. 3.26, u = −K x̂ + K₁ r_ref) and its full-order observer
(§5.1, poles −8, −8, −10, −10, driven by u and the measured r, Fig. 9). Only what the bench
adds is new:

* **Conventions.** The paper's α > 0 sends the ball toward −r (r̈ = −7 α); the project's beam
  angle α_b > 0 lowers the +x end (ẍ = +g sin α_b / …). With r = x (both from the middle of
  the beam, + the same way) the paper's angle is α = −α_b, its rate −α̇_b and its input
  u = −α̈_b. Every design number stays in the paper's convention; :meth:`act` maps the
  readings in and the command out (:func:`to_paper_state`, :func:`beam_angle_command`).
* **The input u = α̈.** The bench's input is the SRV02's commanded angle, not α̈. The
  controller owns a *command generator*, a double integrator of u whose output is the
  commanded beam angle, the plant's α in the paper's Fig. 9; it is turned into a servo angle
  by the paper's Eq. 4.8, θ = (L/d) α (``linkage="paper"``, default), or by the linkage's
  exact inverse (``linkage="exact"``, :meth:`ballbeam_env.linkage.FourBarLinkage.servo_angle`).
  The generator is clamped to the beam angles the servo's ±56° travel reaches (the clamp is
  its anti-windup: the observer is fed the u the generator actually integrated).
* **Sampling.** The DAQ samples and commands every T = 2 ms (``env.unwrapped.dt``); the
  continuous observer is integrated exactly over each sample with u and y held (zero-order
  hold), and the generator integrates u exactly (piecewise-constant α̈).

``obs_mode="state"`` feeds back the true state (Eq. 3.27, no observer); ``"sensor"`` and
``"adc"`` feed back the observer's estimate from the track's reading (obs[0], or the ADC code
through the track's calibration). The encoder is not used: the paper's observer reads r alone.

The nonlinear bench departs from the paper's linear simulation through the effective rolling
radius (the ball rolls on two rods, ẍ = g sin α / (1 + 2R²/(5r²)) = 6.40 α, not 7.007 α), the
linkage's geometry, the SRV02's position loop (lag, droop, ±10 V), the track's noise and
12-bit codes and the ball's rolling resistance:
:func:`controllers.state_feedback.step_runs.linear_step` gives the linear part,
``scripts/quanser_report.py`` measures the rest and ``docs/quanser.md`` explains them.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ballbeam_env.checks import choice
from controllers.base import Controller
from controllers.state_feedback.design import (
    feedback_eigenvalues,
    lqr_gain,
    observer_gain,
    paper_reference_gain,
    place_gain,
    zoh,
)
from controllers.state_feedback.plants import linear_model
from controllers.state_feedback.registry import refuse_unknown, register_preset_factory
from controllers.state_feedback.tables import (
    NASCIMENTO_DESIGNS,
    NASCIMENTO_OBSERVER_POLES,
)

__all__ = [
    "LINKAGE_MAPS",
    "NASCIMENTO_LQR",
    "NASCIMENTO_PLACE",
    "QUANSER_KWARGS",
    "QuanserStateFeedback",
    "beam_angle_command",
    "is_quanser_env",
    "to_paper_state",
]

Matrix = NDArray[np.float64]

METHODS: tuple[str, ...] = ("place", "lqr")
OBS_MODES: tuple[str, ...] = ("sensor", "adc", "state")
LINKAGE_MAPS: tuple[str, ...] = ("paper", "exact")
"""How the commanded beam angle becomes a servo angle: Nascimento (2021)'s Eq. 4.8
θ = (L/d) α, or the linkage's exact inverse."""

NASCIMENTO_PLACE = next(d for d in NASCIMENTO_DESIGNS if d.key == "place-3")
"""Nascimento (2021) §5.2's third pole set, −4.5 ± 1i, −6 ± 2i (the one it accepts)."""
NASCIMENTO_LQR = next(d for d in NASCIMENTO_DESIGNS if d.key == "lqr-Q2-R0.002")
"""Nascimento (2021) §5.3 Table 3's first row, Q = diag(1, 0, 1, 0), R = 0.002."""


def is_quanser_env(env: Any) -> bool:
    """Whether ``env`` (wrapped or not) is a bench whose servo lifts the beam through a
    linkage with the SRV02 (``BallBeamQuanser-v0``, preset ``"quanser"``)."""
    plant = getattr(env, "unwrapped", env)
    physics = getattr(plant, "physics", None)
    return physics is not None and physics.params.servo_model == "srv02"


def to_paper_state(x: float, x_dot: float, alpha: float, alpha_dot: float) -> Matrix:
    """The bench's state in Nascimento (2021)'s convention: (r, ṙ, α, α̇) = (x, ẋ, −α_b, −α̇_b).

    Parameters
    ----------
    x, x_dot : float
        Ball position (m, from the middle, + toward the lifted end) and velocity (m/s).
    alpha, alpha_dot : float
        The bench's beam angle α_b (rad, + lowers the +x end) and rate (rad/s).
    """
    return np.array([x, x_dot, -alpha, -alpha_dot], dtype=float)


def beam_angle_command(alpha_paper: float) -> float:
    """The bench's beam angle (rad, + lowers the +x end) for Nascimento (2021)'s α (rad)."""
    return -alpha_paper


@dataclass
class _State:
    x_hat: Matrix | None = None
    """Observer estimate in the paper's convention, (r, ṙ, α, α̇); None before the first call."""
    y: float = 0.0
    """m: the last position reading (held over the next sample)."""
    alpha: float = 0.0
    """rad: the generator's angle, Nascimento (2021)'s α (the commanded beam angle, its sign)."""
    omega: float = 0.0
    """rad/s: the generator's rate."""
    u: float = 0.0
    """rad/s²: the α̈ the generator integrated over the last sample."""


class QuanserStateFeedback(Controller):
    """Nascimento (2021)'s pole placement or LQR with its observer, on ``BallBeamQuanser-v0``.

    Build it with ``make_controller("place", env)`` or ``make_controller("lqr", env)`` on a
    ``BallBeamQuanser-v0``; the module's docstring gives the design.

    Parameters
    ----------
    env : gymnasium.Env
        A ``BallBeamQuanser-v0`` (wrapped or not); T, the linkage and the travel are read
        from ``env.unwrapped``.
    method : {"place", "lqr"}
        ``place``: :func:`~controllers.state_feedback.place_gain` on ``poles``; ``lqr``:
        :func:`~controllers.state_feedback.lqr_gain` on ``Q``, ``R``; both on Nascimento (2021)'s
        continuous model.
    poles : sequence of 4 complex, optional
        1/s; default Nascimento (2021)'s third set −4.5 ± 1i, −6 ± 2i (§5.2).
    Q : sequence of 4 float, optional
        Diagonal of the state weight on (r, ṙ, α, α̇); default (1, 0, 1, 0) (§5.3 Table 3).
    R : float, optional
        Weight on u = α̈, (rad/s²)⁻²; default 0.002.
    observer_poles : sequence of 4 complex, optional
        1/s; default Nascimento (2021)'s −8, −8, −10, −10 (§5.1).
    linkage : {"paper", "exact"}
        Commanded beam angle to servo angle: Eq. 4.8, θ = (L/d) α (default), or the
        linkage's exact inverse.
    servo_feedforward : bool
        Not in the paper (default False): lead the servo command by the SRV02 position loop's
        own lag, θ_c = θ + (1 + K k_v)/(K k_p) θ̇ + τ/(K k_p) θ̈ with the generator's θ̇, θ̈ and
        the loop's numbers (``env.unwrapped.servo.params``), so that the linear loop
        K k_p/(τ s² + (1 + K k_v) s + K k_p) follows the generator without lag.

    Attributes
    ----------
    A, B, C : ndarray
        Nascimento (2021)'s model (:func:`~controllers.state_feedback.linear_model` ``"quanser"``).
    K : ndarray, shape (1, 4)
        State-feedback gain, the paper's convention (place-3: [−121.30, −87.77, 169.25, 21]).
    N : float
        Reference gain K₁ (Eq. 3.26).
    Ke : ndarray, shape (4, 1)
        Observer gain (§5.1: [36, 484, −411, −913.35]ᵀ).
    T : float
        s, the sample period.

    Raises
    ------
    ValueError
        If ``env`` is not a Quanser bench, for an unknown ``method``, ``linkage`` or
        observation mode (the message lists the allowed values), or poles or weights of the
        wrong size or sign.
    """

    def __init__(
        self,
        env: Any,
        method: str = "place",
        poles: Sequence[complex] | None = None,
        Q: Sequence[float] | None = None,  # noqa: N803
        R: float | None = None,  # noqa: N803
        observer_poles: Sequence[complex] | None = None,
        linkage: str = "paper",
        servo_feedforward: bool = False,
    ) -> None:
        if not is_quanser_env(env):
            raise ValueError("QuanserStateFeedback needs a BallBeamQuanser-v0 environment")
        choice("method", method, METHODS)
        choice("linkage", linkage, LINKAGE_MAPS)
        plant = env.unwrapped
        choice("obs_mode", plant.obs_mode, OBS_MODES)
        self.name = method
        self.method, self.linkage_map, self.obs_mode = method, linkage, plant.obs_mode
        if not isinstance(servo_feedforward, (bool, np.bool_)):
            raise ValueError(f"servo_feedforward={servo_feedforward!r} must be True or False")
        self.servo_feedforward = bool(servo_feedforward)
        sp = plant.servo.params
        stiffness = sp.model_gain * sp.position_gain  # K k_p, 1/s
        self._lead = (
            (1.0 + sp.model_gain * sp.velocity_gain) / stiffness,
            sp.time_constant / stiffness,
        )
        self._plant = plant
        self.T = float(plant.dt)
        physics = plant.physics
        self._four_bar = physics.linkage
        self.command_limit = float(plant.command_limit)
        # The generator stays within the beam angles the servo's travel reaches (Nascimento (2021)'s
        # convention: α = −α_b, so the bench's (low, high) swap and change sign).
        low, high = physics.params.tilt_range
        self.alpha_range = (-high, -low)
        """rad: the generator's clamp, the paper's α (the bench's tilt range, sign swapped)."""

        self.A, self.B, self.C, _ = linear_model("quanser")
        if method == "place":
            p = np.asarray(NASCIMENTO_PLACE.poles if poles is None else poles, dtype=complex)
            if p.shape != (4,):
                raise ValueError(f"poles must list 4 s-plane poles, got {p.size}")
            self.K = place_gain(self.A, self.B, p)
        else:
            q = np.asarray(NASCIMENTO_LQR.q_diag if Q is None else Q, dtype=float)
            if q.shape != (4,):
                raise ValueError(f"Q must list 4 weights (r, ṙ, α, α̇), got {q.size}")
            r = float(NASCIMENTO_LQR.r if R is None else R)
            if not (math.isfinite(r) and r > 0.0):
                raise ValueError(f"R={r!r} must be a positive number")
            self.K, _ = lqr_gain(self.A, self.B, np.diag(q), r)
        self.N = paper_reference_gain(self.K)
        o = np.asarray(NASCIMENTO_OBSERVER_POLES if observer_poles is None else observer_poles)
        if o.shape != (4,):
            raise ValueError(f"observer_poles must list 4 s-plane poles, got {o.size}")
        self.Ke = observer_gain(self.A, self.C, o.astype(complex))
        # The observer x̂' = (A − Ke C) x̂ + B u + Ke y, u and y held over a sample (exact).
        a_o = self.A - self.Ke @ self.C
        b_o = np.hstack([self.B, self.Ke])
        self.Phi_o, self.Gamma_o = zoh(a_o, b_o, self.T)
        self.reset()

    # --- Controller interface ----------------------------------------------------------------
    def reset(self) -> None:
        """Clear the estimate and the generator (beam commanded level, no estimate yet)."""
        self._s = _State()

    @property
    def estimate(self) -> Matrix | None:
        """x̂ = (r, ṙ, α, α̇) in Nascimento (2021)'s convention, or None before the first call."""
        return None if self._s.x_hat is None else self._s.x_hat.copy()

    @property
    def generator(self) -> tuple[float, float]:
        """(α, α̇) of the command generator, rad and rad/s, Nascimento (2021)'s convention."""
        return self._s.alpha, self._s.omega

    def _position(self, obs: np.ndarray) -> float:
        if self.obs_mode == "adc":
            return float(self._plant.sensors.position(int(obs[0])))
        return float(obs[0])

    def act(self, obs: np.ndarray, info: dict[str, Any]) -> np.ndarray:
        """One sample: estimate the state, compute u = α̈, return the servo command.

        Parameters
        ----------
        obs : ndarray
            What ``BallBeamQuanser-v0`` returned (any supported ``obs_mode``).
        info : dict
            Its ``info``; ``info["x_ref"]`` is the reference, m.

        Returns
        -------
        ndarray, shape (1,), float32
            The servo angle θ_cmd as a fraction of the servo's ±56° command range.
        """
        s = self._s
        if self.obs_mode == "state":
            x_hat = to_paper_state(*(float(v) for v in obs[:4]))
        else:
            y = self._position(obs)
            if s.x_hat is None:
                # The episode starts with the ball at rest and the beam level.
                s.x_hat = np.array([y, 0.0, 0.0, 0.0])
            else:
                s.x_hat = self.Phi_o @ s.x_hat + self.Gamma_o @ np.array([s.u, s.y])
            s.y = y
            x_hat = s.x_hat
        r_ref = float(info["x_ref"])
        u = -float(self.K[0] @ x_hat) + self.N * r_ref
        # The generator integrates u exactly over the sample; at a travel limit it stops.
        T = self.T  # noqa: N806
        omega = s.omega + T * u
        alpha = s.alpha + T * s.omega + 0.5 * T * T * u
        low, high = self.alpha_range
        if not low <= alpha <= high:
            alpha, omega = min(max(alpha, low), high), 0.0
            u = (omega - s.omega) / T  # what the generator actually did, for the observer
        s.alpha, s.omega, s.u = alpha, omega, u
        theta = self.servo_angle(beam_angle_command(alpha))
        if self.servo_feedforward:
            # The generator's rate and acceleration at the servo (the linkage's local gain).
            gain = self._local_gain(theta)
            rate, accel = beam_angle_command(omega) / gain, beam_angle_command(u) / gain
            theta += self._lead[0] * rate + self._lead[1] * accel
        action = min(max(theta / self.command_limit, -1.0), 1.0)
        return np.array([action], dtype=np.float32)

    def _local_gain(self, theta: float) -> float:
        if self.linkage_map == "exact":
            return self._four_bar.gain(theta)
        return self._four_bar.first_order_gain

    def servo_angle(self, beam_angle: float) -> float:
        """Servo angle, rad, for a bench beam angle (rad): Eq. 4.8 or the exact inverse."""
        if self.linkage_map == "exact":
            return self._four_bar.servo_angle(beam_angle)
        return beam_angle / self._four_bar.first_order_gain

    @property
    def closed_loop_eigenvalues(self) -> NDArray[np.complex128]:
        """Eigenvalues of Nascimento (2021)'s A − B K, 1/s."""
        return feedback_eigenvalues(self.A, self.B, self.K)

    @property
    def observer_eigenvalues(self) -> NDArray[np.complex128]:
        """Eigenvalues of Nascimento (2021)'s A − Ke C, 1/s."""
        return feedback_eigenvalues(self.A, self.Ke, self.C)


QUANSER_KWARGS: tuple[str, ...] = (
    "poles",
    "Q",
    "R",
    "observer_poles",
    "linkage",
    "servo_feedforward",
)
"""Keyword arguments ``make_controller("place" | "lqr", env, ...)`` takes on this bench."""


@register_preset_factory("quanser")
def _make(env: Any, method: str, **kwargs: Any) -> QuanserStateFeedback:
    refuse_unknown(f"{method!r} controller on BallBeamQuanser-v0", kwargs, QUANSER_KWARGS)
    return QuanserStateFeedback(env, method, **kwargs)
