"""The bench controller's state estimator: an observer or Kalman filter on delayed readings.

The observation of call n holds windows sampled at the start of frame n; the reading is D
frames older than the state the next action meets (:func:`~controllers.state_feedback.
bench_model.bench_model`). :class:`BenchEstimator` runs the estimator model of
:func:`~controllers.state_feedback.bench_model.observer_model`: a prediction estimator for
D ≥ 1, a current estimator for D = 0 (``obs_mode="state"``); an invalid reading skips the
correction. Its gain is placed (Nascimento (2021) §5.1's poles) or the steady-state Kalman
gain (:func:`control.dlqe`). With ``reading_age="clock"`` each Sharp unit's update clock
(:class:`~controllers.sensor_clock.UpdateClock`) gives every reading its own age, and the
reading is shifted to the model's age by the estimated velocity.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import control
import numpy as np
from numpy.typing import NDArray

from ballbeam_env.checks import vector
from ballbeam_env.sensors import (
    MAX_RANGE_MM,
    SET_RANGE_MM,
    fuse_position,
    mode_filter_windows,
    readings_valid,
)
from controllers.sensor_clock import UpdateClock, window_centres_s
from controllers.state_feedback.bench_model import (
    DELTA,
    N_PLANT,
    TH_S,
    BenchModel,
    V,
    X,
    observer_model,
)
from controllers.state_feedback.design import feedback_eigenvalues, observer_gain
from controllers.state_feedback.tunings import s_plane_poles

__all__ = ["BenchEstimator"]

Matrix = NDArray[np.float64]


@dataclass
class _State:
    w: Matrix | None = None
    """Estimator state ŵ, shape (4 + D,); None until the first valid reading."""
    frame: int = 0
    """Observations seen since the reset (the sensor clocks count time in frames)."""
    ranges_mm: tuple[float, float] | None = None
    """The previous frame's (left, right) readings, mm (``reading_age="clock"``)."""
    reading_age: float | None = None
    """s: the age of the last reading at the state time, as the clocks give it; None when they
    do not know it yet (``reading_age="clock"``)."""


class BenchEstimator:
    """Estimate w = (x, ξ, θ_s, δ, x[k−1], …) of the UFPA bench from its readings.

    Parameters
    ----------
    env : gymnasium.Env
        The ``BallBeam-v0`` the model was read from (its sensor pair: ADC calibration, clocks).
    model : BenchModel
    estimator : {"observer", "kalman"}
    observer_poles : sequence of 4 complex
        ``observer``: s-plane poles, 1/s, for (x, ξ, θ_s, δ); the delay states go to z = 0.
    kalman_sigma : sequence of 4 float
        ``kalman``: standard deviations (reading m; per frame ξ m/s, θ_s rad, δ rad).
    reading_age : {"mean", "clock"}
        ``"clock"``: each Sharp reading at its own age (only with the Sharp pair's readings).

    Attributes
    ----------
    Phi_a, Gamma_a, C_a : ndarray
        Estimator model (:func:`~controllers.state_feedback.bench_model.observer_model`).
    L : ndarray, shape (n_w, p)
        Estimator gain (prediction form for D ≥ 1, current form for D = 0).
    requested_observer_poles : ndarray or None
        ``observer``: the z-plane eigenvalues requested for the error map.
    kalman_sigma : tuple of float or None
    """

    def __init__(
        self,
        env: Any,
        model: BenchModel,
        estimator: str,
        observer_poles: Sequence[complex],
        kalman_sigma: Sequence[float],
        reading_age: str,
    ) -> None:
        m = self.model = model
        # ADC windows are mapped with the bench's own calibration (the sensor pair's table of
        # the episode: recalibrated on a randomised bench), as the environment's readings are.
        self._sensors = env.unwrapped.sensors if m.obs_mode == "adc" else None
        self.Phi_a, self.Gamma_a, self.C_a = observer_model(m)
        # D ≥ 1: prediction estimator, error map Φ_a − L C_a; D = 0: current estimator,
        # error map Φ_a − L C_a Φ_a.
        self.current_form = m.delay == 0
        C_err = self.C_a @ self.Phi_a if self.current_form else self.C_a  # noqa: N806
        self.requested_observer_poles: NDArray[np.complex128] | None = None
        self.kalman_sigma: tuple[float, ...] | None = None
        if estimator == "observer":
            o_poles = s_plane_poles("observer_poles", observer_poles, N_PLANT)
            n_delay = self.Phi_a.shape[0] - N_PLANT
            z_obs = np.concatenate([np.exp(o_poles * m.T), np.zeros(n_delay)])
            self.requested_observer_poles = z_obs
            self.L = observer_gain(self.Phi_a, C_err, z_obs)
        else:
            sigma = vector("kalman_sigma", kalman_sigma, 4)
            if not np.all(sigma > 0.0):
                raise ValueError(f"kalman_sigma={sigma.tolist()} must be 4 positive numbers")
            self.kalman_sigma = tuple(float(v) for v in sigma)
            self.L = self._kalman_gain(self.kalman_sigma)
        self._C_err = C_err
        # The clocks need the Sharp pair's readings: sensor or ADC observations of real units.
        self._clock_windows: tuple[float, float] | None = None
        self._clocks: tuple[UpdateClock, UpdateClock] | None = None
        if reading_age == "clock" and m.sensor_latency > 0.0:
            sp = env.unwrapped.sensors.params  # the nominal units: datasheet range and timing
            self._clock_windows = window_centres_s(sp)
            periods = (
                sp.period_nominal_s - sp.period_spread_s,
                sp.period_nominal_s + sp.period_spread_s,
            )
            self._clocks = (UpdateClock(*periods), UpdateClock(*periods))
            self._burst_centre = sp.burst_centre_fraction
        self.reset()

    def _kalman_gain(self, sigma: Sequence[float]) -> Matrix:
        s_y, s_v, s_th, s_d = sigma
        n = self.Phi_a.shape[0]
        G = np.zeros((n, 3))  # noqa: N806
        G[V, 0] = G[TH_S, 1] = G[DELTA, 2] = 1.0
        Qn = np.diag([s_v**2, s_th**2, s_d**2])  # noqa: N806
        if not self.current_form:
            Rn = np.array([[s_y**2]])  # noqa: N806
            L, _, _ = control.dlqe(self.Phi_a, G, self.C_a, Qn, Rn)  # noqa: N806
            return np.asarray(L, dtype=float)
        # State mode: x, ẋ, θ are the simulator's own, exact up to float32 rounding; the
        # small noise keeps the Riccati equation well posed.
        Rn = np.diag([s_y**2, s_v**2, s_th**2]) * 1e-2  # noqa: N806
        _, P, _ = control.dlqe(self.Phi_a, G, self.C_a, Qn, Rn)  # noqa: N806
        # dlqe's P is the a-priori covariance; the current-form gain is P Cᵀ (C P Cᵀ + R)⁻¹.
        S = self.C_a @ P @ self.C_a.T + Rn  # noqa: N806
        return np.asarray(np.linalg.solve(S, self.C_a @ P).T, dtype=float)

    def reset(self) -> None:
        """Forget the estimate and the sensor clocks (a new episode)."""
        self._s = _State()
        for clock in self._clocks or ():
            clock.reset()

    @property
    def clocks(self) -> tuple[UpdateClock, UpdateClock] | None:
        """The (left, right) sensor clocks (``reading_age="clock"`` on the Sharp pair), or
        None."""
        return self._clocks

    @property
    def reading_age_s(self) -> float | None:
        """s: the last reading's age at the state time by the clocks (None if unknown)."""
        return self._s.reading_age

    @property
    def estimate(self) -> Matrix | None:
        """ŵ = (x̂, v̂, θ̂_s, δ̂, delays…), or None before the first valid reading."""
        return None if self._s.w is None else self._s.w.copy()

    def _measurement(self, obs: np.ndarray) -> tuple[Matrix | None, bool]:
        mode = self.model.obs_mode
        if mode == "state":
            # ξ = ẋ − κ θ̇ (the beam's rate stands in for the lag state's).
            xi = float(obs[1]) - self.model.kappa * float(obs[3])
            return np.array([obs[0], xi, obs[2]], dtype=float), True
        if mode == "adc":
            left, right = self._ranges_mm(obs)
            if not readings_valid(left, right):
                return None, False
            return np.array([fuse_position(left, right)]), True
        if obs[3] < 0.5:
            return None, False
        return np.array([float(obs[2])]), True

    def _ranges_mm(self, obs: np.ndarray) -> tuple[float, float]:
        """(left, right) readings, mm: the observation's, or the firmware's from ADC windows."""
        if self.model.obs_mode == "adc":
            codes = mode_filter_windows(np.asarray(obs))
            lut = self._sensors.range_lut
            return float(lut[0, codes[0]]), float(lut[1, codes[1]])
        return float(obs[0]) * 1e3, float(obs[1]) * 1e3

    def _velocity(self, w: Matrix, theta: float) -> float:
        """m/s: the ball's estimated ẋ = ξ + κ θ̇_s, θ̇_s = (θ_c − θ_s)/τ."""
        m = self.model
        return float(w[V] + m.kappa * (theta - w[TH_S]) / m.tau)

    def _clocked_age(self, obs: np.ndarray) -> float | None:
        """Feed the clocks this frame's readings; return the fused reading's age, s, at the
        state time (the start of the next frame), or None while a clock it needs is unknown.

        Frame n's windows are sampled at n T (T the frame): a sensor whose reading changed
        updated in (n T − T + c, n T + c], c its window's centre. Its last update u, period P
        and burst centre β P give the reading's content time u − P + β P. The fused reading is
        the nearer sensor's, or both weighted as the firmware weighs them (both beyond
        ``SET_RANGE_MM``).
        """
        s, T = self._s, self.model.T  # noqa: N806
        ranges = self._ranges_mm(obs)
        n = s.frame
        s.frame += 1
        ages = []
        for i, clock in enumerate(self._clocks):
            b = n * T + self._clock_windows[i]
            if s.ranges_mm is not None and ranges[i] != s.ranges_mm[i]:
                clock.add_change(b - T, b)
            last = clock.last_update(b)
            if last is None:
                ages.append(None)
            else:
                update_s, period_s = last
                content_s = update_s - period_s + self._burst_centre * period_s
                ages.append((n + 1) * T - content_s)
        s.ranges_mm = ranges
        left, right = ranges
        if left > SET_RANGE_MM and right > SET_RANGE_MM:  # the firmware's blend (line 240)
            w_left = (MAX_RANGE_MM - left) / (2 * MAX_RANGE_MM - left - right)
            parts = ((w_left, ages[0]), (1.0 - w_left, ages[1]))
        else:
            parts = ((1.0, ages[0] if left < right else ages[1]),)
        if any(age is None for _, age in parts):
            return None
        return sum(weight * age for weight, age in parts)

    def _initial_estimate(self, y: Matrix, theta: float) -> Matrix:
        # The ball at rest with the servo settled at the command θ (the environment's reset:
        # level): x from the reading, no speed, the offset unknown (0) — with the state
        # observation the measured angle gives it.
        w = np.zeros(self.Phi_a.shape[0])
        w[X] = y[0]
        w[TH_S] = theta
        if self.current_form:
            w[V] = y[1]
            w[DELTA] = y[2] - theta - self.model.droop * y[0]
        else:
            w[N_PLANT:] = y[0]
        return w

    def update(self, obs: np.ndarray, theta: float) -> Matrix | None:
        """Advance the estimate by one frame: ``obs`` read, ``theta`` (rad) commanded for it.

        Returns ŵ at the start of the next frame (a copy), or None while no valid reading has
        arrived.
        """
        s = self._s
        y, valid = self._measurement(obs)
        if self._clocks is not None:
            s.reading_age = self._clocked_age(obs)
            if valid and s.w is not None and s.reading_age is not None:
                # Shift the reading to the age the model reads it at, D frames, by the
                # estimated velocity ẋ = ξ + κ θ̇_s (θ̇_s = (θ_c − θ_s)/τ).
                m = self.model
                y = y + self._velocity(s.w, theta) * (s.reading_age - m.delay * m.T)
        if s.w is None:
            if not valid:  # nothing known yet
                return None
            w0 = self._initial_estimate(y, theta)
            s.w = w0 if self.current_form else self.Phi_a @ w0 + self.Gamma_a[:, 0] * theta
        elif self.current_form:
            w = self.Phi_a @ s.w + self.Gamma_a[:, 0] * theta
            s.w = w + self.L @ (y - self.C_a @ w)
        else:
            # Prediction estimator: ŵ[n+1] = Φ ŵ[n] + Γ θ_c + L (y[n] − C ŵ[n]).
            w = self.Phi_a @ s.w + self.Gamma_a[:, 0] * theta
            if valid:
                w = w + self.L @ (y - self.C_a @ s.w)
            s.w = w
        return s.w.copy()

    @property
    def observer_eigenvalues(self) -> NDArray[np.complex128]:
        """Eigenvalues of the estimator's error map (Φ_a − L C_a, or Φ_a − L C_a Φ_a)."""
        return feedback_eigenvalues(self.Phi_a, self.L, self._C_err)
