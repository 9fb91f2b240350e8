"""Nascimento (2021)'s state feedback on the UFPA bench: :class:`BenchStateFeedback`.

The paper designs for a chain of four integrators with input u = α̈; the bench's input is a
commanded beam angle held for a 20 ms frame, turned into a beam angle by a hobby servo, and its
readings are old, quantised and sometimes invalid. The controller keeps the paper's design and
adapts the model: a command generator (a double integrator of u, clamped to what the servo can
do) produces the commanded angle; the sampled design model is in
:mod:`~controllers.state_feedback.bench_model`, the estimator in
:mod:`~controllers.state_feedback.estimator`, the tunings in
:mod:`~controllers.state_feedback.tunings`. The control law is the paper's reference feed
(Eq. 3.26) about the steady state the reference and the estimated angle offset call for, with
an optional reference model (two degrees of freedom) and two static compensators of the
servo's gear play and dead band. ``docs/controllers.md`` derives the design.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ballbeam_env.checks import choice, positive, vector
from controllers.base import Controller
from controllers.sensor_clock import UpdateClock
from controllers.state_feedback.bench_model import (
    DELTA,
    OM_C,
    TH_C,
    TH_S,
    V,
    X,
    bench_model,
    design_model,
    plant_zoh,
)
from controllers.state_feedback.design import dlqr_gain, feedback_eigenvalues, place_gain
from controllers.state_feedback.estimator import BenchEstimator
from controllers.state_feedback.tunings import (
    ESTIMATORS,
    METHODS,
    READING_AGES,
    TUNINGS,
    Tuning,
    s_plane_poles,
)

__all__ = ["BenchStateFeedback"]

Matrix = NDArray[np.float64]


@dataclass
class _State:
    theta_c: float = 0.0
    """rad: the angle sent last call (after the action's float32 rounding)."""
    omega_c: float = 0.0
    """rad/s: the generator's rate."""
    z_ref: Matrix | None = None
    """The reference model's state (x, ξ, θ_s, θ_c, ω_c), shape (5,); None until the first
    valid reading (or without a reference model)."""
    u: float = 0.0
    """rad/s²: the last α̈."""
    setpoint_us: float | None = None
    """µs: the pulse the servo holds, as the dead-band compensator models it."""


def _refuse_ignored(method: str, estimator: str, given: Sequence[tuple[str, object, bool]]) -> None:
    # A choice that the method or estimator would ignore is an error, not a silent no-op.
    for name, value, applies in given:
        if value is not None and not applies:
            owner = "method" if name in ("poles", "Q", "R") else "estimator"
            need = {"poles": "'place'", "Q": "'lqr'", "R": "'lqr'"}.get(
                name, "'observer'" if name == "observer_poles" else "'kalman'"
            )
            current = method if owner == "method" else estimator
            raise ValueError(
                f"{name} applies only with {owner}={need}; this controller has {owner}={current!r}"
            )


class BenchStateFeedback(Controller):
    """Nascimento (2021)'s pole placement or LQR, with an observer or Kalman filter, on the bench.

    Build it with ``make_controller("place", env, **kwargs)`` or
    ``make_controller("lqr", env, **kwargs)``; ``docs/controllers.md`` derives the design. Reads
    ``obs_mode="sensor"`` (default), ``"adc"`` (runs the firmware's sensor stages itself) and
    ``"state"``.

    Parameters
    ----------
    env : gymnasium.Env
        A ``BallBeam-v0`` (wrapped or not); the model is read from ``env.unwrapped``.
    method : {"place", "lqr"}
        How K is designed: :func:`control.place` on the requested poles (Ackermann where
        they repeat), or :func:`control.dlqr` on Q, R.
    tuning : {"paper", "bench", "fast"}
        The defaults of every choice below (:data:`TUNINGS`).
    estimator : {"observer", "kalman"}, optional
        Pole-placed observer or steady-state Kalman filter; default: the tuning's.
    poles : sequence of 4 complex, optional
        ``place``: s-plane controller poles, 1/s, for the paper's four modes; the fifth is the
        servo's own, e^{−T/τ}. Overrides the tuning.
    Q : sequence of 4 float, optional
        ``lqr``: diagonal of the state weight on (x, ξ, θ_s, ω_c). Overrides the tuning.
    R : float, optional
        ``lqr``: the weight on u = α̈, (rad/s²)⁻². Overrides the tuning.
    observer_poles : sequence of 4 complex, optional
        ``observer``: s-plane poles, 1/s, for (x, ξ, θ_s, δ). Overrides the tuning.
    kalman_sigma : sequence of 4 float, optional
        ``kalman``: standard deviations (reading m; per frame ξ m/s, θ_s rad, δ rad), see
        :attr:`Tuning.kalman_sigma`. Overrides the tuning.
    reference_poles : sequence of 4 complex, optional
        s-plane poles, 1/s, of a reference model that the feedback tracks
        (:attr:`Tuning.reference_poles`); overrides the tuning's (``"fast"``: −10 … −13).
    reference_angle_deg : float, optional
        °: the reference model's angle clamp, 0 < angle ≤ the firmware's 15°; only with a
        reference model. Overrides the tuning.
    deadband_push_fraction : float, optional
        0 < fraction ≤ 1: the smallest correction, as a fraction of the servo's half dead
        band, that the dead-band compensator pushes past the band
        (:attr:`Tuning.deadband_push_fraction`). Overrides the tuning.
    reading_age : {"mean", "clock"}, optional
        How old each Sharp reading is taken to be (:attr:`Tuning.reading_age`). Overrides the
        tuning.

    Attributes
    ----------
    model : BenchModel
        The plant's numbers.
    Phi, Gamma : ndarray, shapes (5, 5), (5, 1)
        Design model (:func:`~controllers.state_feedback.bench_model.design_model`).
    K : ndarray, shape (1, 5)
        Feedback gain, u = −K (z − z_ss), u in rad/s².
    Phi_a, Gamma_a, C_a : ndarray
        Estimator model (:class:`~controllers.state_feedback.estimator.BenchEstimator`),
        n_w = 4 + max(D − 1, 0) states.
    L : ndarray, shape (n_w, p)
        Estimator gain (prediction form for D ≥ 1, current form for D = 0).
    requested_poles : ndarray, shape (5,), complex, or None
        ``place``: the z-plane eigenvalues requested for Φ − Γ K.
    requested_observer_poles : ndarray, shape (n_w,), complex, or None
        ``observer``: the z-plane eigenvalues requested for the estimator's error map.
    K_ref : ndarray, shape (1, 5), or None
        The reference model's gain (:func:`~controllers.state_feedback.place_gain` on
        ``reference_poles`` and the servo's e^{−T/τ}); None without a reference model.
    reference_angle : float
        rad: the reference model's angle clamp.

    Raises
    ------
    ValueError
        For an unknown ``method``, ``tuning`` or ``estimator`` (the message names it and
        lists the allowed values), an unsupported observation mode, or poles, weights or
        noise levels of the wrong size or sign.

    Examples
    --------
    >>> import gymnasium, ballbeam_env
    >>> from controllers import make_controller
    >>> env = gymnasium.make("BallBeam-v0", reference="square")
    >>> ctrl = make_controller("place", env)          # Nascimento (2021)'s poles, observer
    >>> obs, info = env.reset(seed=0)
    >>> action = ctrl.act(obs, info)                  # shape (1,), float32 in [-1, 1]
    """

    def __init__(
        self,
        env: Any,
        method: str = "place",
        tuning: str = "paper",
        estimator: str | None = None,
        poles: Sequence[complex] | None = None,
        Q: Sequence[float] | None = None,  # noqa: N803
        R: float | None = None,  # noqa: N803
        observer_poles: Sequence[complex] | None = None,
        kalman_sigma: Sequence[float] | None = None,
        reference_poles: Sequence[complex] | None = None,
        reference_angle_deg: float | None = None,
        deadband_push_fraction: float | None = None,
        reading_age: str | None = None,
    ) -> None:
        choice("method", method, METHODS)
        choice("tuning", tuning, tuple(TUNINGS))
        t = TUNINGS[tuning]
        if estimator is None:
            estimator = t.estimator
        choice("estimator", estimator, ESTIMATORS)
        _refuse_ignored(
            method,
            estimator,
            (
                ("poles", poles, method == "place"),
                ("Q", Q, method == "lqr"),
                ("R", R, method == "lqr"),
                ("observer_poles", observer_poles, estimator == "observer"),
                ("kalman_sigma", kalman_sigma, estimator == "kalman"),
            ),
        )
        age = t.reading_age if reading_age is None else reading_age
        choice("reading_age", age, READING_AGES)
        self.name = method
        self.method, self.tuning, self.estimator = method, tuning, estimator
        self.reading_age = age
        self.model = m = bench_model(env)
        self._servo = env.unwrapped.servo.params  # the pulse path, for the dead-band inverse
        self.Phi, self.Gamma = design_model(m)
        self._design_gain(t, poles, Q, R)
        est = self._estimator = BenchEstimator(
            env,
            m,
            estimator,
            t.observer_poles if observer_poles is None else observer_poles,
            t.kalman_sigma if kalman_sigma is None else kalman_sigma,
            age,
        )
        self.Phi_a, self.Gamma_a, self.C_a, self.L = est.Phi_a, est.Gamma_a, est.C_a, est.L
        self.current_form = est.current_form
        self.requested_observer_poles = est.requested_observer_poles
        self.kalman_sigma = est.kalman_sigma
        self._reference_model(t, reference_poles, reference_angle_deg)
        push = (
            t.deadband_push_fraction if deadband_push_fraction is None else deadband_push_fraction
        )
        if (
            isinstance(push, bool)
            or not isinstance(push, (int, float, np.number))
            or not (0.0 < float(push) <= 1.0)
        ):
            raise ValueError(
                f"deadband_push_fraction={push!r}: allowed 0 < fraction <= 1 (of the servo's "
                "half dead band)"
            )
        self.deadband_push_fraction = float(push)
        self.reset()

    def _design_gain(
        self,
        t: Tuning,
        poles: Sequence[complex] | None,
        Q: Sequence[float] | None,  # noqa: N803
        R: float | None,  # noqa: N803
    ) -> None:
        """K: ``place`` on the s-plane poles and the servo's own, or ``lqr`` on Q, R."""
        m = self.model
        self.requested_poles: NDArray[np.complex128] | None = None
        self.Q: Matrix | None = None
        self.R: float | None = None
        if self.method == "place":
            s_poles = s_plane_poles("poles", t.poles if poles is None else poles, 4)
            self.s_poles = s_poles
            servo_pole = math.exp(-m.T / m.tau)
            self.requested_poles = np.append(np.exp(s_poles * m.T), servo_pole)
            self.K = place_gain(self.Phi, self.Gamma, self.requested_poles)
        else:
            q = vector("Q", t.q_diag if Q is None else Q, 4)
            if np.any(q < 0.0):
                raise ValueError(f"Q={q.tolist()} must be weights >= 0 on (x, ξ, θ_s, ω_c)")
            r = positive("R", t.r if R is None else R)
            self.Q = np.diag([q[0], q[1], q[2], 0.0, q[3]])  # θ_c[k−1] weighs 0
            self.R = r
            self.K, _ = dlqr_gain(self.Phi, self.Gamma, self.Q, r)

    def _reference_model(
        self,
        t: Tuning,
        reference_poles: Sequence[complex] | None,
        reference_angle_deg: float | None,
    ) -> None:
        """K_ref and the angle clamp of the reference model (two degrees of freedom), if any."""
        m = self.model
        ref_poles = t.reference_poles if reference_poles is None else reference_poles
        self.K_ref: Matrix | None = None
        if ref_poles is None and reference_angle_deg is not None:
            raise ValueError(
                "reference_angle_deg applies only with a reference model (reference_poles, or "
                f"tuning='fast'); this controller has tuning={self.tuning!r} and no "
                "reference_poles"
            )
        angle_deg = t.reference_angle_deg if reference_angle_deg is None else reference_angle_deg
        self.reference_angle = math.radians(positive("reference_angle_deg", angle_deg))
        if self.reference_angle > m.theta_max + 1e-12:
            raise ValueError(
                f"reference_angle_deg={angle_deg!r}: allowed 0 < angle <= "
                f"{math.degrees(m.theta_max):g}° (the generator's clamp)"
            )
        if ref_poles is not None:
            s_ref = s_plane_poles("reference_poles", ref_poles, 4)
            self.reference_poles = s_ref
            z_ref = np.append(np.exp(s_ref * m.T), math.exp(-m.T / m.tau))
            self.K_ref = place_gain(self.Phi, self.Gamma, z_ref)
        self._Phi_p, self._Gamma_p = plant_zoh(m)

    # --- Controller interface ----------------------------------------------------------------
    def reset(self) -> None:
        """Clear the estimate, the command generator and the sensor clocks (level beam, no
        estimate yet)."""
        self._s = _State()
        self._estimator.reset()

    @property
    def clocks(self) -> tuple[UpdateClock, UpdateClock] | None:
        """The (left, right) sensor clocks (``reading_age="clock"`` on the Sharp pair), or
        None."""
        return self._estimator.clocks

    @property
    def reading_age_s(self) -> float | None:
        """s: the last reading's age at the state time by the clocks (None if unknown)."""
        return self._estimator.reading_age_s

    @property
    def estimate(self) -> Matrix | None:
        """ŵ = (x̂, v̂, θ̂_s, δ̂, delays…), or None before the first valid reading."""
        return self._estimator.estimate

    def observe(self, obs: np.ndarray, theta_cmd: float | None = None) -> Matrix | None:
        """Advance the estimator by one frame (what :meth:`act` does before its control law).

        Parameters
        ----------
        obs : ndarray
            An observation of ``BallBeam-v0`` (the controller's ``obs_mode``): windows
            sampled at the start of frame n.
        theta_cmd : float, optional
            rad: the beam angle commanded for frame n, i.e. sent with the ``step`` that returned
            ``obs`` (0 for the observation of ``reset``: the servo at level). Default: the
            command generator's last angle θ_c (what :meth:`act` sent, before its
            compensators).

        Returns
        -------
        ndarray, shape (n_w,), or None
            ŵ = (x̂ [m], ξ̂ [m/s], θ̂_s [rad], δ̂ [rad], x̂[n], …, x̂[n−D+2]) at the start of frame
            n + 1 (the instant the next command starts to act, the ``info`` of the same
            ``step``), with ξ = ẋ − κ θ̇_s; None while no valid reading has arrived.

        Raises
        ------
        ValueError
            If ``theta_cmd`` is not a finite angle.
        """
        if theta_cmd is None:
            theta = self._s.theta_c
        else:
            theta = float(theta_cmd)
            if not math.isfinite(theta):
                raise ValueError(f"theta_cmd={theta_cmd!r} must be a finite angle in rad")
        return self._estimator.update(obs, theta)

    def act(self, obs: np.ndarray, info: dict[str, Any]) -> np.ndarray:
        """One frame: update the estimate with ``obs``, return the action for the next frame.

        Parameters
        ----------
        obs : ndarray
            The observation ``BallBeam-v0`` returned (any supported ``obs_mode``).
        info : dict
            Its ``info``; ``info["x_ref"]`` is the reference, m.

        Returns
        -------
        ndarray, shape (1,), float32
            The commanded beam angle (θ_c plus the compensators) as a fraction of
            ``command_limit`` (±20°); 0 (level) until the first valid reading.
        """
        s, m = self._s, self.model
        # s.w estimates the state at the start of the frame the action will drive.
        w = self.observe(obs)
        if w is None:  # nothing known yet: hold the beam level
            return np.zeros(1, dtype=np.float32)
        r = float(info["x_ref"])
        theta_ss = -w[DELTA] - m.droop * r
        z_hat = np.array([w[X], w[V], w[TH_S], s.theta_c, s.omega_c], dtype=float)
        if self.K_ref is None:
            z_target, u_ff = np.array([r, 0.0, theta_ss, theta_ss, 0.0]), 0.0
        else:
            if s.z_ref is None:  # the model starts where the estimate is
                s.z_ref = z_hat.copy()
            z_target = s.z_ref
            u_ff, s.z_ref = self._reference_step(s.z_ref, r, theta_ss)
        u = u_ff - float(self.K[0] @ (z_hat - z_target))
        theta, omega, u = self._generator(s.theta_c, s.omega_c, u, m.theta_max)
        # Backlash compensator (Côrte Real (2021) Eq. 13, the firmware's ramp, made dynamic):
        # at rest the ball's weight holds the beam on the play's flank on its side, β·sign(x)
        # lower than the horn; when the horn accelerates faster than the ball's torque can make
        # the beam follow (θ̈ beyond g_b x) the beam sits on the other flank. Lead the ball by
        # the servo's lag so that the correction arrives with it.
        x_lead = w[X] + m.tau * w[V] - u / m.ball_torque_gain
        comp = -m.backlash * min(max(x_lead / m.backlash_band, -1.0), 1.0) if m.backlash else 0.0
        sent = min(max(theta + comp, -m.command_limit), m.command_limit)
        sent = self._deadband_compensate(sent)
        action = np.float32(sent / m.command_limit)
        s.theta_c = theta
        s.omega_c, s.u = omega, u
        return np.array([action], dtype=np.float32)

    def _generator(
        self, theta: float, omega: float, u: float, angle_max: float
    ) -> tuple[float, float, float]:
        """One frame of the command generator: (θ_c, ω_c) driven by α̈ = u, clamped.

        |u| ≤ a_max, |ω_c| ≤ ω_max, |θ_c| ≤ ``angle_max`` (the rate stops at the clamp).
        Returns the new angle (rad), rate (rad/s) and the α̈ applied (rad/s², after clamping).
        """
        m = self.model
        u = min(max(u, -m.accel_max), m.accel_max)
        omega_new = min(max(omega + m.T * u, -m.rate_max), m.rate_max)
        theta_new = theta + 0.5 * m.T * (omega + omega_new)
        if abs(theta_new) > angle_max:
            theta_new, omega_new = math.copysign(angle_max, theta_new), 0.0
        return theta_new, omega_new, u

    def _reference_step(self, z_ref: Matrix, r: float, theta_ss: float) -> tuple[float, Matrix]:
        """Advance the reference model one frame toward the set-point ``r``.

        The model is the design model (x, ξ, θ_s, θ_c, ω_c) closed by ``K_ref`` about the
        steady state z_ss = (r, 0, θ_ss, θ_ss, 0), with its own command generator clamped to
        ±``reference_angle``; it has no noise, delay or flaw, so it can be fast where the
        feedback on the delayed estimate could not. Returns the α̈ it applied (fed forward,
        rad/s²: (ω_c[k] − ω_c[k−1])/T, the clamps included) and its next state.
        """
        m = self.model
        z_ss = np.array([r, 0.0, theta_ss, theta_ss, 0.0])
        u = -float(self.K_ref[0] @ (z_ref - z_ss))
        theta, omega, _ = self._generator(z_ref[TH_C], z_ref[OM_C], u, self.reference_angle)
        u_applied = (omega - z_ref[OM_C]) / m.T
        p_ss = z_ss[:3]
        p = self._Phi_p @ (z_ref[:3] - p_ss) + self._Gamma_p[:, 0] * (theta - theta_ss) + p_ss
        return u_applied, np.array([p[0], p[1], p[2], theta, omega])

    def _pulse_us(self, theta: float) -> float:
        # The environment's pulse path: level + 10 µs/° θ, truncated to whole Timer1 ticks.
        sp = self._servo
        offset = sp.us_per_deg * math.degrees(theta)
        if sp.pulse_resolution:
            ticks = offset / sp.tick_us
            offset = math.trunc(ticks + math.copysign(1e-3, ticks)) * sp.tick_us
        return sp.level_pulse_us + offset

    def _deadband_compensate(self, theta: float) -> float:
        """Dead-band inverse: push a correction the servo would ignore just past its band.

        The GS-5515MG executes a pulse only if it differs from the one it holds by more than
        half its dead band (4 µs, 0.4°), so a slowly varying command moves the beam in
        0.4–0.8° jumps and the ball hunts around the set-point (an 8 mm limit cycle with
        the paper's LQR). A correction of at least ``deadband_push_fraction`` of the half band
        (default 0.5, a quarter band: the half-way point of the ignored range; ``"fast"``:
        0.1, 0.4 µs) is sent as held pulse ± (half band + one tick), which the servo does
        execute; smaller ones are sent as they are (and ignored, as by the servo).
        """
        if self.model.deadband_us <= 0.0:
            return theta
        sp = self._servo
        s = self._s
        held = sp.level_pulse_us if s.setpoint_us is None else s.setpoint_us
        pulse = self._pulse_us(theta)
        half = 0.5 * sp.deadband_us
        change = pulse - held
        if abs(change) > half:
            s.setpoint_us = pulse
        elif abs(change) >= self.deadband_push_fraction * half:
            step = half + (sp.tick_us if sp.pulse_resolution else 1e-3 * half)
            s.setpoint_us = held + math.copysign(step, change)
            theta = sp.pulse_to_angle(s.setpoint_us)
        return theta

    # --- the design's own response and eigenvalues (for tests and reports) -------------------
    def linear_response(self, x_ref: Sequence[float], x0: float = 0.0) -> Matrix:
        """The design model's closed loop driven by a reference: what the design promises.

        z[k+1] = Φ z[k] + Γ u[k], u[k] = −K (z[k] − z_ss(r[k])) (the control law of
        :meth:`act` with a perfect estimate, no offset δ and no clamps), from the ball at rest
        at ``x0`` with the servo level. With a reference model the plant tracking it exactly
        is the model itself: its response, clamps included. Arguments and result as
        :meth:`controllers.base.LinearDesign.linear_response` (m, one value per frame).
        """
        r = np.asarray(x_ref, dtype=float)
        A_cl = self.Phi - self.Gamma @ self.K  # noqa: N806
        z = np.array([x0, 0.0, 0.0, 0.0, 0.0])
        out = np.empty(r.size)
        for k, rk in enumerate(r):
            th = -self.model.droop * rk
            if self.K_ref is not None:
                # Tracked exactly, the plant is the reference model (clamps included).
                _, z = self._reference_step(z, rk, th)
            else:
                z_ss = np.array([rk, 0.0, th, th, 0.0])
                z = A_cl @ z + (self.Gamma @ self.K @ z_ss)
            out[k] = z[X]
        return out

    # --- the design's eigenvalues (for tests and reports) ------------------------------------
    @property
    def closed_loop_eigenvalues(self) -> NDArray[np.complex128]:
        """Eigenvalues of Φ − Γ K (z-plane), shape (5,)."""
        return feedback_eigenvalues(self.Phi, self.Gamma, self.K)

    @property
    def observer_eigenvalues(self) -> NDArray[np.complex128]:
        """Eigenvalues of the estimator's error map (Φ_a − L C_a, or Φ_a − L C_a Φ_a)."""
        return self._estimator.observer_eigenvalues
