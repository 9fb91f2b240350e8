"""The UFPA bench as the state feedback sees it: its numbers and its sampled models.

:func:`bench_model` reads every number the design needs from one ``BallBeam-v0`` (the bench's
K, the servo's lag and limits, the sensors' latency, the reading's age in frames);
:func:`plant_matrices` is the continuous plant, states (x, ξ, θ_s, δ), input the commanded
angle θ_c; :func:`design_model` the sampled control design model with the command generator,
z = (x, ξ, θ_s, θ_c[k−1], ω_c[k−1]), input u = α̈; :func:`observer_model` the estimator's model
with the reading's delay states. ``docs/controllers.md`` derives the design.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from controllers.firmware.params import FirmwareParams
from controllers.state_feedback.design import zoh
from controllers.state_feedback.plants import rotation_coupling

__all__ = [
    "BenchModel",
    "OBS_MODES",
    "SUPPORTED_PRESETS",
    "bench_model",
    "design_model",
    "observer_model",
    "plant_matrices",
    "plant_zoh",
    "sensor_latency",
    "servo_time_constant",
]

Matrix = NDArray[np.float64]

OBS_MODES: tuple[str, ...] = ("sensor", "adc", "state")
SUPPORTED_PRESETS: tuple[str, ...] = ("ufpa",)
"""Presets :class:`~controllers.state_feedback.BenchStateFeedback` models: a GS-5515MG servo
and a Sharp pair."""

# Index of each state in the design model z and the estimator model w.
X, V, TH_S, DELTA = 0, 1, 2, 3
"""Estimator state w: ball position, velocity, servo lag state, angle offset; delays follow."""
TH_C, OM_C = 3, 4
"""Design state z: (x, ẋ, θ_s, θ_c, ω_c): the command generator's angle and rate."""
N_DESIGN = 5
N_PLANT = 4


@dataclass(frozen=True)
class BenchModel:
    """The numbers of the design model, all read from one ``BallBeam-v0`` (:func:`bench_model`)."""

    K: float  # noqa: N815 - the sources' symbol
    """m/s²/rad: ẍ = K sin θ (Côrte Real (2021) Eqs. 7, 11), ``physics.params.K``."""
    kappa: float
    """κ, m/rad: the beam's angular acceleration pushes the ball along it, ẍ ∋ κ θ̈ (the ball
    rides h above the hinge; :func:`rotation_coupling`), −0.041 m/rad on the bench."""
    droop: float
    """c, rad/m: the servo's deflection toward the ball per metre of ball offset (Côrte Real (2021)
    Eq. 14), from ``ServoParams.droop_deg_per_m``; 0 when the droop flaw is off."""
    backlash: float
    """β, rad: the gear play at the beam, from ``ServoParams.backlash_deg`` (0 when off)."""
    backlash_band: float
    """m: the compensator's ramp, ±β reached at ±this ball offset (the firmware's ``bB``)."""
    ball_torque_gain: float
    """g_b, rad/s²/m: the beam's angular acceleration per metre of ball offset under the ball's
    weight alone, m g / J_beam: the play's flank flips where the horn's acceleration is g_b x."""
    tau: float
    """τ, s: the servo's first-order lag (:func:`servo_time_constant`)."""
    T: float  # noqa: N815
    """s: control period, ``env.unwrapped.dt`` (20 ms)."""
    delay: int
    """D, frames: how much older the position reading is than the state the action meets."""
    sensor_latency: float
    """L_s, s: the sensors' mean latency (:func:`sensor_latency`), 0 for ideal sensors."""
    theta_max: float
    """rad: the command generator's angle clamp, the firmware's ±uMax (15°)."""
    rate_max: float
    """rad/s: the generator's rate clamp, the servo's no-load speed (214 °/s)."""
    accel_max: float
    """rad/s²: the generator's acceleration clamp, the servo's slewing acceleration."""
    command_limit: float
    """rad: the action's full scale, ``env.unwrapped.command_limit`` (20°)."""
    obs_mode: str
    """The observation the controller reads: ``"sensor"``, ``"adc"`` or ``"state"``."""
    preset: str = "ufpa"
    """The bench (``physics.params.name``)."""
    deadband_us: float = 0.0
    """µs: the servo's dead band, which the dead-band compensator works around (0: off)."""


def servo_time_constant(servo_params: Any, load_inertia: float) -> tuple[float, float]:
    """First-order lag of the servo, and its slewing acceleration, from its parameters.

    Parameters
    ----------
    servo_params : ServoParams
        The servo's numbers (``env.unwrapped.servo.params``).
    load_inertia : float
        kg·m²: the beam's inertia about the hinge (``model.body("beam").inertia.max()``).

    Returns
    -------
    tau : float
        s. With the slew flaw on: τ = ω_max / a_max, where ω_max is the no-load speed and
        a_max = f τ_stall / (J_rotor + J_beam) the acceleration at which the servo's set-point
        speeds up and brakes (f = ``slew_accel_fraction``), exactly as
        :class:`~ballbeam_env.servo.ServoModel` computes it: the mean delay of a trapezoidal
        move of ω_max²/a_max. With ``slew=False``: 2/ω_b, the mean delay of the critically
        damped response at ``response_bandwidth`` ω_b.
    accel : float
        rad/s²: a_max (with ``slew=False``, ω_b² × 1 rad, i.e. no practical limit).
    """
    sp = servo_params
    if sp.slew:
        accel = sp.slew_accel_fraction * sp.stall_torque / (sp.rotor_inertia + load_inertia)
        return sp.speed / accel, accel
    return 2.0 / sp.response_bandwidth, sp.response_bandwidth**2


def sensor_latency(sensor_params: Any) -> float:
    """Mean age of a Sharp sensor's reading when the ADC samples it, s.

    Parameters
    ----------
    sensor_params : SensorParams
        ``env.unwrapped.sensors.params``.

    Returns
    -------
    float
        L_s = P (3/2 − (t_first + (n − 1) Δt / 2) / P_ref): an update outputs the mean of the
        ball's distance over its burst of n LED pulses (the first t_first after the previous
        update, Δt apart, timed on a sensor of period P_ref and scaled by P/P_ref), so at the
        update the reading is P − (burst centre) old; it is then held for a period, adding
        P/2 on average. P is the mean of the two sensors' periods (the fused position blends
        or alternates them). 37 ms for the bench's sensors.
    """
    s = sensor_params
    period = 0.5 * (s.period_left_s + s.period_right_s)
    return period * (1.5 - s.burst_centre_fraction)


def bench_model(env: Any) -> BenchModel:
    """Read the design model's numbers from a ``BallBeam-v0`` (wrapped or not).

    Parameters
    ----------
    env : gymnasium.Env

    Returns
    -------
    BenchModel

    Raises
    ------
    ValueError
        If the bench is not one this model describes (``preset``: a GS-5515MG servo and a
        Sharp pair, :data:`SUPPORTED_PRESETS`) or the observation mode is not one this
        controller reads.

    Notes
    -----
    The reading's age: the firmware's sampling-to-pulse delay
    (``BenchParams.sensing_delay_frames``, one frame on Côrte Real (2021)'s bench) plus the sensors'
    latency, D = max(1, round((f T + L_s)/T)) frames in the sensor modes (3 on the bench), 0 for
    ``obs_mode="state"`` (the true state at the instant the action starts to act).
    """
    plant = env.unwrapped
    bench = plant.physics.params
    if bench.name not in SUPPORTED_PRESETS or (bench.servo_model, bench.sensor_model) != (
        "gs5515mg",
        "sharp",
    ):
        raise ValueError(
            f"preset={bench.name!r} is not modelled by BenchStateFeedback (it needs the "
            f"GS-5515MG servo and the Sharp pair); allowed values: {list(SUPPORTED_PRESETS)}"
        )
    if plant.obs_mode not in OBS_MODES:
        raise ValueError(
            f"obs_mode={plant.obs_mode!r} is not supported; allowed values: {list(OBS_MODES)}"
        )
    servo = plant.servo.params
    beam_inertia = float(plant.physics.model.body("beam").inertia.max())
    tau, accel = servo_time_constant(servo, beam_inertia)
    T = float(plant.dt)  # noqa: N806
    if plant.obs_mode == "state":
        latency, delay = 0.0, 0
    else:
        latency = 0.0 if plant.sensor_kind == "ideal" else sensor_latency(plant.sensors.params)
        delay = max(1, round((bench.sensing_delay_frames * T + latency) / T))
    theta_max = min(math.radians(FirmwareParams().u_max_deg), plant.command_limit)
    return BenchModel(
        K=float(bench.K),
        kappa=rotation_coupling(bench),
        droop=math.radians(servo.droop_deg_per_m) if servo.droop else 0.0,
        backlash=math.radians(servo.backlash_deg) if servo.backlash else 0.0,
        backlash_band=FirmwareParams().backlash_band_mm * 1e-3,
        ball_torque_gain=bench.ball.mass * bench.gravity / beam_inertia,
        tau=tau,
        T=T,
        delay=delay,
        sensor_latency=latency,
        theta_max=theta_max,
        rate_max=servo.speed,
        accel_max=accel,
        command_limit=float(plant.command_limit),
        obs_mode=plant.obs_mode,
        preset=bench.name,
        deadband_us=float(servo.deadband_us) if servo.deadband else 0.0,
    )


def plant_matrices(model: BenchModel) -> tuple[Matrix, Matrix]:
    """Continuous plant of the design model, states (x, ξ, θ_s, δ), input θ_c.

    ξ = ẋ − κ θ̇_s is the ball's velocity less the push of the beam's rotation
    (:func:`rotation_coupling`), so that ẍ = K θ + κ θ̈ becomes first order in θ̇_s::

        ẋ = ξ + κ (θ_c − θ_s)/τ,   ξ̇ = K (θ_s + δ) + K c x,   θ̇_s = (θ_c − θ_s)/τ,   δ̇ = 0

    Parameters
    ----------
    model : BenchModel
        K (m/s²/rad), κ (m/rad), c (rad/m), τ (s).

    Returns
    -------
    A : ndarray, shape (4, 4)
        [[0, 1, −κ/τ, 0], [K c, 0, K, K], [0, 0, −1/τ, 0], [0, 0, 0, 0]].
    B : ndarray, shape (4, 1)
        [κ/τ, 0, 1/τ, 0]ᵀ.
    """
    K, c, tau, kappa = model.K, model.droop, model.tau, model.kappa  # noqa: N806
    A = np.array(  # noqa: N806
        [
            [0.0, 1.0, -kappa / tau, 0.0],
            [K * c, 0.0, K, K],
            [0.0, 0.0, -1.0 / tau, 0.0],
            [0.0] * 4,
        ]
    )
    B = np.array([[kappa / tau], [0.0], [1.0 / tau], [0.0]])  # noqa: N806
    return A, B


def plant_zoh(model: BenchModel) -> tuple[Matrix, Matrix]:
    """The ball and servo (x, ξ, θ_s) of :func:`plant_matrices`, ZOH-discretised at T.

    Returns
    -------
    Phi_p : ndarray, shape (3, 3)
    Gamma_p : ndarray, shape (3, 1)
        p[k+1] = Φ_p p[k] + Γ_p θ_c[k], with θ_c[k] (rad) held over frame k (δ left out).
    """
    A, B = plant_matrices(model)  # noqa: N806
    return zoh(A[:3, :3], B[:3], model.T)


def design_model(model: BenchModel) -> tuple[Matrix, Matrix]:
    """Discrete control design model, z = (x, ξ, θ_s, θ_c[k−1], ω_c[k−1]), input u = α̈.

    The plant (x, ẋ, θ_s) is ZOH-discretised at T with the command θ_c[k] held over frame k;
    the generator gives θ_c[k] = θ_c[k−1] + T ω_c[k−1] + T²/2 u[k] and ω_c[k] = ω_c[k−1] +
    T u[k], so u[k] reaches the plant within the frame it is computed for::

        z[k+1] = Φ z[k] + Γ u[k]

    Parameters
    ----------
    model : BenchModel

    Returns
    -------
    Phi : ndarray, shape (5, 5)
    Gamma : ndarray, shape (5, 1)
        Units: u in rad/s²; z in m, m/s, rad, rad, rad/s (ξ = ẋ − κ θ̇_s,
        :func:`plant_matrices`).
    """
    Phi_p, Gam_p = plant_zoh(model)  # noqa: N806
    T = model.T  # noqa: N806
    gen_phi = np.array([[1.0, T], [0.0, 1.0]])
    gen_gam = np.array([[0.5 * T * T], [T]])
    Phi = np.zeros((N_DESIGN, N_DESIGN))  # noqa: N806
    Phi[:3, :3] = Phi_p
    Phi[:3, 3:] = Gam_p @ gen_phi[:1, :]  # θ_c[k] = [1, T] (θ_c, ω_c)[k−1] + T²/2 u
    Phi[3:, 3:] = gen_phi
    Gamma = np.zeros((N_DESIGN, 1))  # noqa: N806
    Gamma[:3] = Gam_p * gen_gam[0, 0]
    Gamma[3:] = gen_gam
    return Phi, Gamma


def observer_model(model: BenchModel) -> tuple[Matrix, Matrix, Matrix]:
    """Discrete estimator model, w = (x, ẋ, θ_s, δ, x[k−1], …, x[k−D+1]), input θ_c[k].

    The reading of call n is y[n] = x[n + 1 − D]: D frames older than the state w[n + 1] the
    action meets. With D ≥ 1 it is a component of w[n] (x itself for D = 1, else the oldest
    of the D − 1 delay states), and a prediction estimator gives ŵ[n + 1] from it; with D = 0
    (``obs_mode="state"``) it measures w[n + 1] itself and a current estimator is used.

    Parameters
    ----------
    model : BenchModel
        The plant's numbers; ``delay`` (D, frames) sets the number of delay states.

    Returns
    -------
    Phi_a : ndarray, shape (4 + m, 4 + m), m = max(D − 1, 0)
        ZOH of :func:`plant_matrices` at T, and the shift register of past positions.
    Gamma_a : ndarray, shape (4 + m, 1)
    C_a : ndarray, shape (1, 4 + m), or (3, 4) for ``obs_mode="state"``
        Sensor modes: y = x[k − D + 1] of w[k]. ``"state"``: y = (x, ẋ, θ) with the measured
        beam angle θ = θ_s + δ.
    """
    A, B = plant_matrices(model)  # noqa: N806
    Phi_p, Gam_p = zoh(A, B, model.T)  # noqa: N806
    m = max(model.delay - 1, 0)
    n = N_PLANT + m
    Phi = np.zeros((n, n))  # noqa: N806
    Phi[:N_PLANT, :N_PLANT] = Phi_p
    if m:
        Phi[N_PLANT, X] = 1.0
        for i in range(1, m):
            Phi[N_PLANT + i, N_PLANT + i - 1] = 1.0
    Gamma = np.zeros((n, 1))  # noqa: N806
    Gamma[:N_PLANT] = Gam_p
    if model.delay:
        C = np.zeros((1, n))  # noqa: N806
        C[0, n - 1 if m else X] = 1.0
    else:
        # The measured beam angle includes the droop c x (the backlash is compensated).
        C = np.array([[1.0, 0, 0, 0], [0, 1.0, 0, 0], [model.droop, 0, 1.0, 1.0]])  # noqa: N806
    return Phi, Gamma, C
