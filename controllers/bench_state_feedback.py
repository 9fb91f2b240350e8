"""Seed 2's state feedback on the seed-1 bench: the ``"place"`` and ``"lqr"`` controllers.

Seed 2 designs for a chain of four integrators, states (r, ṙ, α, α̇), input u = α̈, the true
state fed back or estimated by a continuous full-order observer. The bench is not that plant:
its input is a *commanded beam angle* held for a 20 ms PWM frame, which a hobby servo (speed
214 °/s, torque-limited acceleration, dead band, gear play, droop) turns into a beam angle, and
its position readings are one frame plus one sensor period old, quantised and sometimes
invalid. This module keeps the seed's design and adapts the model, not the other way round.

Design argument: keep seed 2's α̈ input
---------------------------------------
The controller owns a *command generator*, a discrete double integrator driven by seed 2's
u = α̈, whose states are the commanded beam angle and rate (θ_c, ω_c)::

    ω_c[k] = ω_c[k−1] + T u[k],    θ_c[k] = θ_c[k−1] + T (ω_c[k−1] + ω_c[k]) / 2,

and θ_c[k] is the beam angle commanded for frame k. Why not redesign with the angle as input:

1. The seed's tunings keep their meaning. Its pole sets and its Q = diag(1, 0, 1, 0),
   R = 0.002 are defined on (r, ṙ, α, α̇) with u = α̈; with the angle as the input the model
   loses the α̇ state and neither four poles nor those weights map onto it.
2. The command is smooth, as this servo needs. A state-feedback law with the angle as input
   jumps the command by K₁ Δr at every reference step (9° and more for the square test's
   350 mm); the GS-5515MG then slews at its stall-torque acceleration and stops hard, the gear
   play slams from flank to flank, and a ball near the end of the beam is thrown off it (a
   100 rad/s² swing pushes the ball along the beam by 4 m/s², :func:`rotation_coupling`).
   Through the generator angle and rate are continuous, and it is clamped to what the servo
   can do: |u| ≤ its slewing acceleration, |ω_c| ≤ its no-load speed, |θ_c| ≤ the firmware's
   ±15° (``FirmwareParams.u_max_deg``). The servo then follows the command closely, a linear
   lag is a fair model of it, and the clamps are the anti-windup (the generator's states are
   the controller's own: the feedback always sees the command actually given).
3. The generator's states are known exactly: only the ball and the servo need estimating.

Design model (discrete, T = 20 ms, zero-order hold)
---------------------------------------------------
Continuous plant (:func:`plant_matrices`), states p = (x [m], ξ [m/s], θ_s [rad], δ [rad]),
input θ_c [rad], beam angle θ = θ_s + δ + c x::

    ẋ = ξ + κ θ̇_s,   ξ̇ = K (θ_s + δ) + K c x,   θ̇_s = (θ_c − θ_s) / τ,   δ̇ = 0

- K, m/s²/rad: ẍ = K sin θ (seed 1 Eqs. 7, 11), from the plant's
  :class:`~ballbeam_env.params.BenchParams` (``env.unwrapped.physics.params.K``).
- κ, m/rad: the push of the beam's angular acceleration on the ball riding h = 53 mm above
  the hinge, ẍ ∋ κ θ̈ (:func:`rotation_coupling`, from the same parameters); ξ = ẋ − κ θ̇_s
  keeps the model first order.
- c, rad/m: the servo's droop toward the ball (seed 1 Eq. 14), from
  :class:`~ballbeam_env.servo.ServoParams` (0 when that flaw is off).
- τ, s: the servo as a first-order lag, τ = ω_max / a_max (:func:`servo_time_constant`): the
  time its slewing acceleration a_max = f τ_stall / J (f = ``slew_accel_fraction``,
  J = rotor + beam inertia, as :class:`~ballbeam_env.servo.ServoModel` computes it) takes to
  reach the no-load speed ω_max, i.e. the mean delay of its trapezoidal move over the step
  ω_max²/a_max (9.7°) at which it just reaches full speed. 45 ms on the bench (t½ = 31 ms);
  on the simulated bench the beam's t½ after a 0.5–10° step is 22–82 ms, slower when it
  lowers the ball's side (then the beam follows the horn by the ball's weight alone).
- δ, rad: a constant angle offset, estimated, never designed for: what the backlash
  compensator leaves of the gear play, droop not in c, anything else. Without it state
  feedback leaves e = (K_θ/K_x) δ: about 45 mm per 1.7° with seed 2's third pole set.

ZOH at T: p[k+1] = Φ_p p[k] + Γ_p θ_c[k]. The control design model drops δ (not
controllable) and appends the generator, z = (x, ξ, θ_s, θ_c[k−1], ω_c[k−1]) ∈ ℝ⁵, input u::

    z[k+1] = Φ z[k] + Γ u[k]        (:func:`design_model`)

Measurement and estimator
-------------------------
The observation of call n holds windows sampled at the start of frame n, and the action it
produces drives frame n + 1; each Sharp sensor outputs the mean distance over its last burst
of LED pulses and holds it for a period. The reading is therefore D = round((T + L_s)/T)
frames older than the state the action meets, L_s the sensors' mean latency
(:func:`sensor_latency`, 37 ms; 0 with ``sensor="ideal"``): D = 3 on the bench, 1 with ideal
sensors, 0 with ``obs_mode="state"`` (the true state, now). The estimator's model
(:func:`observer_model`) appends the D − 1 past positions, w = (x, ξ, θ_s, δ, x[k−1], …,
x[k−D+1]), and reads y[n] = x[n + 1 − D]. With D ≥ 1 a prediction estimator gives the state
at the start of the next frame::

    ŵ[n+1] = Φ_a ŵ[n] + Γ_a θ_c[n] + L (y[n] − C_a ŵ[n]),      e ← (Φ_a − L C_a) e,

and with D = 0 a current estimator (correction after the time update; e ← (Φ_a − L C_a Φ_a) e)
measures (x, ẋ − κ θ̇, θ). When the reading is invalid (blind, conflicting or below range,
``obs[3] == 0``) the correction is skipped and the model predicts alone. L is placed
(:func:`~controllers.state_feedback.observer_gain`: Ackermann where poles repeat) or is the
steady-state Kalman gain (:func:`control.dlqe`).

Control law
-----------
Seed 2's reference feed (Eq. 3.26) generalised to the steady state that the reference and
the estimated offset call for::

    u = −K (ẑ − z_ss),   z_ss = (r, 0, θ_ss, θ_ss, 0),   θ_ss = −δ̂ − c r,

which is u = −K z + K₁ r for seed 2's chain (c = δ = 0, no lag). K from
:func:`~controllers.state_feedback.place_gain` (:func:`control.place`) or
:func:`control.dlqr`. u is clamped to ±a_max, the generator as above; the angle sent is
θ_c plus two static compensators of the servo's known flaws (its parameters, not the model):

- gear play (seed 1 Eq. 13, the firmware's ramp of ±β over ±30 mm, made dynamic): −β
  sat((x̂ + τ ξ̂ − u/g_b)/30 mm), g_b = m g / J_beam. At rest the ball's weight holds the beam on
  the flank on its side, β sign(x) past the horn; a horn accelerating faster than the ball's
  torque can make the beam follow (θ̈ beyond g_b x) puts it on the other flank. The position
  is led by the servo's lag so the correction arrives with the ball.
- dead band: a correction the servo would ignore (within ±4 µs of the pulse it holds) but
  larger than half of that (``deadband_push_fraction``, 0.5; ``"fast"``: 0.1) is sent as
  held pulse ± (4 µs + one tick), which it executes; otherwise the ball hunts around the
  set-point in 0.8° steps of the beam (an 8 mm limit cycle with seed 2's LQR). What stays
  ignored is a dead zone: the estimator's δ̂ absorbs the unexecuted command, and the ball
  rests up to (ignored angle) / (feedback angle per metre) off the set-point.

The estimator is fed θ_c, not the compensated angle: the compensators cancel the flaws the
model leaves out.

Tunings (:data:`TUNINGS`)
-------------------------
``tuning="seed"`` (default): seed 2's numbers, mapped to the sampled model by z = e^{sT}.

- ``place``: seed 2 §5.2's third pole set −4.5 ± 1i, −6 ± 2i (the one that meets its
  specs); the fifth pole, the servo's, stays where it is, z = e^{−T/τ}.
- ``lqr``: seed 2 Table 3's Q = diag(1, 0, 1, 0), R = 0.002, as the weights of (r, ṙ, α, α̇)
  on (x, ξ, θ_s, ω_c), 0 on θ_c; :func:`~controllers.state_feedback.dlqr_gain`
  (:func:`control.dlqr`; a sum over samples weighs both terms by 1/T against the integral:
  the same gain). Of seed 2's nine Q/R rows only two meet its specs by its own reading
  (Table 2 and Table 3, first rows); Table 3's Q is the one its script keeps
  (``Q=diag([1 0 1 0])``) and the lower overshoot (≈ 2.5 % against ≈ 6 %), so it is the default.
- estimator, both: seed 2 §5.1's observer poles −8, −8, −10, −10 for (x, ξ, θ_s, δ), z = 0 for
  the delay states (known shifts: a dead-beat predictor). Seed 2 has no Kalman filter.

``tuning="bench"``: retuned on the simulated bench (``docs/controllers.md``): the same
controller poles, the LQR of seed 2 Table 2's first row (Q = diag(1, 0, 0, 0), R = 0.002),
and a Kalman filter (:attr:`Tuning.kalman_sigma`) instead of the observer, with which the seed
tuning overshoots seed 1's square test by about 7 % (``place``) and 11 % (``lqr``), mean over
its five 350 mm steps (the designs themselves: 0 % and 4 %). The retuned ``lqr``'s 2 % on the
full bench owes much to the GS-5515MG's damping of this low-gain design: with an ideal servo
it overshoots 8–10 %, as its linear design (10 %) does.

``tuning="fast"`` (also registered as ``make_controller("lqr_fast", env)``): the bench
tuning's estimator and R (σ_δ = 5e-4 rad, each reading at its own age), Q = diag(20, 8, 0, 0),
and a *reference model* that the feedback tracks (two degrees of freedom). The model is the
noise-free design model closed by a gain ``K_ref`` placed at −10, −11, −12, −13 /s (plus the
servo's pole), its own generator clamped to ±12°; it plans the transfer from the estimate,
its α̈ u_ref is fed forward, and the feedback acts on the difference::

    u = u_ref − K (ẑ − z_ref),     z_ref ← model(z_ref, r).

A feedback gain on an estimate three frames old cannot be fast; the model can, and the
feedback only corrects around it (the firmware's ±15° kept for the corrections: a model using
them all drove the beam to its ±20° stop with the ball near the end, and threw it).

Any choice can also be overridden alone (``poles``, ``Q``, ``R``, ``estimator``,
``observer_poles``, ``kalman_sigma``, ``reference_poles``, ``reference_angle_deg``);
``scripts/closed_loop_report.py`` measures the tunings on seed 1's square test.

Every number the model needs is read from ``env.unwrapped`` when the controller is built:
change the bench's K or the servo's speed and the gains change.

Benches
-------
:class:`BenchStateFeedback` serves a bench with the GS-5515MG servo and the Sharp pair (seed
1's, ``preset="ufpa"``; servo or sensor ``"ideal"`` as well). ``make_controller("place" |
"lqr", env)`` hands any other preset to the factory registered for it
(:func:`register_preset_factory`; the module of :data:`PRESET_MODULES` is imported on first
use) and refuses a preset nobody serves with a ``ValueError`` naming it.

The estimator can be run alone (:meth:`BenchStateFeedback.observe`), e.g. on a beam held at a
fixed command.
"""

from __future__ import annotations

import importlib
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any, Literal

import control
import numpy as np
from numpy.typing import NDArray
from scipy.linalg import expm

from ballbeam_env.sensors import (
    MAX_RANGE_MM,
    SET_RANGE_MM,
    fuse_position,
    mode_filter_windows,
    readings_valid,
)
from controllers.base import Controller, register_controller
from controllers.pd_predictor import FirmwareParams
from controllers.sensor_clock import UpdateClock, window_centres_s
from controllers.state_feedback import (
    SEED2_DESIGNS,
    SEED2_OBSERVER_POLES,
    dlqr_gain,
    observer_gain,
    place_gain,
)

__all__ = [
    "BenchModel",
    "BenchStateFeedback",
    "CONTROLLER_KWARGS",
    "PRESET_FACTORIES",
    "PRESET_MODULES",
    "SUPPORTED_PRESETS",
    "TUNINGS",
    "Tuning",
    "bench_model",
    "register_preset_factory",
    "design_model",
    "observer_model",
    "plant_matrices",
    "plant_zoh",
    "rotation_coupling",
    "sensor_latency",
    "servo_time_constant",
]

Matrix = NDArray[np.float64]
Method = Literal["place", "lqr"]
Estimator = Literal["observer", "kalman"]
ReadingAge = Literal["mean", "clock"]

METHODS: tuple[str, ...] = ("place", "lqr")
ESTIMATORS: tuple[str, ...] = ("observer", "kalman")
READING_AGES: tuple[str, ...] = ("mean", "clock")
OBS_MODES: tuple[str, ...] = ("sensor", "adc", "state")
SUPPORTED_PRESETS: tuple[str, ...] = ("ufpa",)
"""Presets :class:`BenchStateFeedback` models: a GS-5515MG servo and a Sharp pair."""
CONTROLLER_KWARGS: tuple[str, ...] = (
    "tuning",
    "estimator",
    "poles",
    "Q",
    "R",
    "observer_poles",
    "kalman_sigma",
    "reference_poles",
    "reference_angle_deg",
    "deadband_push_fraction",
    "reading_age",
)
"""The keyword arguments ``make_controller("place" | "lqr", env, ...)`` accepts."""

# Index of each state in the design model z and the estimator model w.
X, V, TH_S, DELTA = 0, 1, 2, 3
"""Estimator state w: ball position, velocity, servo lag state, angle offset; delays follow."""
TH_C, OM_C = 3, 4
"""Design state z: (x, ẋ, θ_s, θ_c, ω_c): the command generator's angle and rate."""
N_DESIGN = 5
N_PLANT = 4


# --------------------------------------------------------------------------------------------
# The plant as the controller sees it
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class BenchModel:
    """The numbers of the design model, all read from one ``BallBeam-v0`` (:func:`bench_model`)."""

    K: float  # noqa: N815 - the seeds' symbol
    """m/s²/rad: ẍ = K sin θ (seed 1 Eqs. 7, 11), ``physics.params.K``."""
    kappa: float
    """κ, m/rad: the beam's angular acceleration pushes the ball along it, ẍ ∋ κ θ̈ (the ball
    rides h above the hinge; :func:`rotation_coupling`), −0.041 m/rad on the bench."""
    droop: float
    """c, rad/m: the servo's deflection toward the ball per metre of ball offset (seed 1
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
        + K x θ̇²/g with K = g/(1 + J/(m r²)) (seed 1 Eq. 11). Seed 1's Eq. 7 drops the θ̈
        term; on this bench (h = 53 mm) a 100 rad/s² swing of the servo pushes the ball by
        4 m/s² the "wrong" way, as much as 35° of tilt would. The centripetal term is dropped.
    """
    ball = bench.ball
    lever = bench.ball_rest_z + ball.inertia / (ball.mass * ball.rolling_radius)
    return -lever * bench.K / bench.gravity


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
    (``BenchParams.sensing_delay_frames``, one frame on seed 1's bench) plus the sensors'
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


def _zoh(A: Matrix, B: Matrix, T: float) -> tuple[Matrix, Matrix]:  # noqa: N803
    # Exact zero-order hold: expm of the augmented matrix [[A, B], [0, 0]] T.
    n, m = B.shape
    M = np.zeros((n + m, n + m))  # noqa: N806
    M[:n, :n], M[:n, n:] = A, B
    E = expm(M * T)  # noqa: N806
    return E[:n, :n], E[:n, n:]


def plant_zoh(model: BenchModel) -> tuple[Matrix, Matrix]:
    """The ball and servo (x, ξ, θ_s) of :func:`plant_matrices`, ZOH-discretised at T.

    Returns
    -------
    Phi_p : ndarray, shape (3, 3)
    Gamma_p : ndarray, shape (3, 1)
        p[k+1] = Φ_p p[k] + Γ_p θ_c[k], with θ_c[k] (rad) held over frame k (δ left out).
    """
    A, B = plant_matrices(model)  # noqa: N806
    return _zoh(A[:3, :3], B[:3], model.T)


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
    Phi_p, Gam_p = _zoh(A, B, model.T)  # noqa: N806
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


# --------------------------------------------------------------------------------------------
# Tunings
# --------------------------------------------------------------------------------------------


def _seed_design(key: str) -> Any:
    return next(d for d in SEED2_DESIGNS if d.key == key)


@dataclass(frozen=True)
class Tuning:
    """One set of design choices; s-plane poles are mapped by z = e^{sT} on the bench's T."""

    poles: tuple[complex, ...]
    """``place``: four controller poles for seed 2's four modes, 1/s (the servo's fifth
    stays where it is, z = e^{−T/τ})."""
    q_diag: tuple[float, ...]
    """``lqr``: state weight on (x, ξ, θ_s, ω_c) — seed 2's (r, ṙ, α, α̇); θ_c weighs 0."""
    r: float
    """``lqr``: input weight on u = α̈, (rad/s²)⁻²."""
    estimator: Estimator
    """``"observer"`` (placed poles) or ``"kalman"`` (steady-state Kalman filter)."""
    observer_poles: tuple[float, ...] = SEED2_OBSERVER_POLES
    """Observer poles for (x, ξ, θ_s, δ), 1/s; the delay states go to z = 0."""
    kalman_sigma: tuple[float, float, float, float] = (2e-3, 0.1, 3e-3, 1e-3)
    """Kalman filter standard deviations: the position reading, m (one ADC code at mid-range
    is 2.7 mm); and per frame, the random walk of ξ, m/s (large on purpose: the ball's
    velocity takes what the linear model misses — the gear play's flank flips, the servo
    lagging by gravity when it lowers the ball's side, the centripetal term), of θ_s, rad
    (the dead band's ±0.4°, over a few frames), and of δ, rad (the angle offset wanders by
    0.06° a frame: it settles in about a second)."""
    reference_poles: tuple[complex, ...] | None = None
    """Four s-plane poles, 1/s, of the *reference model* (two degrees of freedom): the design
    model closed by a gain placed there (the servo's fifth pole kept), its command generator
    clamped to ±``reference_angle_deg``; the feedback K then tracks the model's state and its
    α̈ is fed forward. ``None``: seed 2's reference feed (K alone acts on the set-point)."""
    reference_angle_deg: float = 12.0
    """°: the reference model's angle clamp (the feedback keeps the firmware's ±15° for its
    corrections around it)."""
    deadband_push_fraction: float = 0.5
    """The dead-band compensator pushes a correction past the servo's band when it is at least
    this fraction of the half band (4 µs on the bench); smaller ones are sent as they are and
    ignored by the servo. The ignored range is a dead zone of the loop: with ``"fast"``'s gain
    of 0.043° per mm of position error, 0.5 (2 µs, 0.2°) lets the ball rest up to ≈ 5 mm off
    the set-point, most of the 2 % band of a 350 mm step."""
    reading_age: ReadingAge = "mean"
    """How old the estimator takes each Sharp reading to be: ``"mean"``, the sensors' mean
    latency rounded to whole frames (D frames, :func:`sensor_latency`); ``"clock"``, its own
    age, from each unit's update clock found online (:class:`~controllers.sensor_clock.
    UpdateClock`): the reading is shifted to the nominal age D T by the estimated velocity,
    y + v̂ (age − D T), before the filter sees it. Only the Sharp pair has a clock; with
    ``sensor="ideal"`` or ``obs_mode="state"`` both are the same."""
    source: str = ""
    """Where the numbers come from."""


_SEED_PLACE = _seed_design("place-3")
_SEED_LQR = _seed_design("lqr-Q2-R0.002")
_BENCH_LQR = _seed_design("lqr-Q1-R0.002")

TUNINGS: dict[str, Tuning] = {
    "seed": Tuning(
        poles=_SEED_PLACE.poles,
        q_diag=_SEED_LQR.q_diag,
        r=_SEED_LQR.r,
        estimator="observer",
        source=(
            f"seed 2: poles {_SEED_PLACE.source}; Q, R {_SEED_LQR.source}; observer §5.1 "
            "(−8, −8, −10, −10)"
        ),
    ),
    "bench": Tuning(
        poles=_SEED_PLACE.poles,
        q_diag=_BENCH_LQR.q_diag,
        r=_BENCH_LQR.r,
        estimator="kalman",
        source=(
            f"retuned on the simulated bench: Kalman filter; poles {_SEED_PLACE.source}; "
            f"Q, R {_BENCH_LQR.source}"
        ),
    ),
    "fast": Tuning(
        poles=_SEED_PLACE.poles,
        q_diag=(20.0, 8.0, 0.0, 0.0),
        r=_BENCH_LQR.r,
        estimator="kalman",
        kalman_sigma=(2e-3, 0.1, 3e-3, 5e-4),
        reference_poles=(-10.0, -11.0, -12.0, -13.0),
        reference_angle_deg=12.0,
        deadband_push_fraction=0.1,
        reading_age="clock",
        source=(
            "retuned on the simulated bench for fast transfers (docs/controllers.md): a "
            "reference model (poles −10 … −13 /s, ±12°) tracked by the LQR Q = diag(20, 8, 0, "
            f"0), R = {_BENCH_LQR.r} (place: poles {_SEED_PLACE.source}); Kalman filter with "
            "σ_δ = 5e-4 rad, each reading at its own age (the sensors' clocks); dead-band "
            "corrections pushed from 0.4 µs"
        ),
    ),
}
"""The selectable tunings: ``"seed"`` (seed 2's numbers), ``"bench"`` (retuned) and ``"fast"``
(the bench retuning's estimator with a reference model: a two-degree-of-freedom design)."""


def _choice(name: str, value: object, allowed: Sequence[str]) -> None:
    if not isinstance(value, str) or value not in allowed:
        raise ValueError(
            f"{name}={value!r} is not valid; allowed values: {', '.join(map(repr, allowed))}"
        )


def _vector(name: str, value: object, n: int, dtype: type = float) -> NDArray[Any]:
    """``value`` as a finite 1-D array of n numbers, or a ValueError naming ``name``."""
    try:
        arr = np.asarray(value, dtype=dtype)
    except (TypeError, ValueError):
        raise ValueError(f"{name}={value!r} must be a sequence of {n} numbers") from None
    if arr.shape != (n,) or not np.all(np.isfinite(arr)):
        raise ValueError(f"{name}={value!r} must be a sequence of {n} finite numbers")
    return arr


def _s_poles(name: str, value: object, n: int) -> NDArray[np.complex128]:
    """n s-plane poles, 1/s, in the open left half-plane (a stable design), or a ValueError."""
    p = _vector(name, value, n, complex)
    if not np.all(p.real < 0.0):
        raise ValueError(f"{name}={value!r} must lie in the left half-plane (Re < 0), 1/s")
    return p


def _positive(name: str, value: object) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float, np.number)):
        raise ValueError(f"{name}={value!r} must be a positive number")
    v = float(value)
    if not (math.isfinite(v) and v > 0.0):
        raise ValueError(f"{name}={value!r} must be a positive number")
    return v


# --------------------------------------------------------------------------------------------
# The controller
# --------------------------------------------------------------------------------------------


@dataclass
class _State:
    w: Matrix | None = None
    """Estimator state ŵ, shape (4 + D,); None until the first valid reading."""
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
    frame: int = 0
    """Observations seen since the reset (the sensor clocks count time in frames)."""
    ranges_mm: tuple[float, float] | None = None
    """The previous frame's (left, right) readings, mm (``reading_age="clock"``)."""
    reading_age: float | None = None
    """s: the age of the last reading at the state time, as the clocks give it; None when they
    do not know it yet (``reading_age="clock"``)."""


class BenchStateFeedback(Controller):
    """Seed 2's pole placement or LQR, with an observer or Kalman filter, on ``BallBeam-v0``.

    Build it with ``make_controller("place", env, **kwargs)`` or
    ``make_controller("lqr", env, **kwargs)``; the module docstring derives the design. Reads
    ``obs_mode="sensor"`` (default), ``"adc"`` (runs the firmware's sensor stages itself) and
    ``"state"``.

    Parameters
    ----------
    env : gymnasium.Env
        A ``BallBeam-v0`` (wrapped or not); the model is read from ``env.unwrapped``.
    method : {"place", "lqr"}
        How K is designed: :func:`control.place` on the requested poles (Ackermann where
        they repeat), or :func:`control.dlqr` on Q, R.
    tuning : {"seed", "bench"}
        The defaults of every choice below (:data:`TUNINGS`).
    estimator : {"observer", "kalman"}, optional
        Pole-placed observer or steady-state Kalman filter; default: the tuning's.
    poles : sequence of 4 complex, optional
        ``place``: s-plane controller poles, 1/s, for seed 2's four modes; the fifth is the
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
        Design model (:func:`design_model`).
    K : ndarray, shape (1, 5)
        Feedback gain, u = −K (z − z_ss), u in rad/s².
    Phi_a, Gamma_a, C_a : ndarray
        Estimator model (:func:`observer_model`), n_w = 4 + max(D − 1, 0) states.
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
    >>> ctrl = make_controller("place", env)          # seed 2's poles, observer
    >>> obs, info = env.reset(seed=0)
    >>> action = ctrl.act(obs, info)                  # shape (1,), float32 in [-1, 1]
    """

    def __init__(
        self,
        env: Any,
        method: str = "place",
        tuning: str = "seed",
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
        _choice("method", method, METHODS)
        _choice("tuning", tuning, tuple(TUNINGS))
        t = TUNINGS[tuning]
        if estimator is None:
            estimator = t.estimator
        _choice("estimator", estimator, ESTIMATORS)
        # A choice that the method or estimator would ignore is an error, not a silent no-op.
        for name, value, applies in (
            ("poles", poles, method == "place"),
            ("Q", Q, method == "lqr"),
            ("R", R, method == "lqr"),
            ("observer_poles", observer_poles, estimator == "observer"),
            ("kalman_sigma", kalman_sigma, estimator == "kalman"),
        ):
            if value is not None and not applies:
                owner = "method" if name in ("poles", "Q", "R") else "estimator"
                need = {"poles": "'place'", "Q": "'lqr'", "R": "'lqr'"}.get(
                    name, "'observer'" if name == "observer_poles" else "'kalman'"
                )
                current = method if owner == "method" else estimator
                raise ValueError(
                    f"{name} applies only with {owner}={need}; this controller has "
                    f"{owner}={current!r}"
                )
        self.name = method
        self.method, self.tuning, self.estimator = method, tuning, estimator
        self.model = bench_model(env)
        self._servo = env.unwrapped.servo.params  # the pulse path, for the dead-band inverse
        # ADC windows are mapped with the bench's own calibration (the sensor pair's table of
        # the episode: recalibrated on a randomised bench), as the environment's readings are.
        self._sensors = env.unwrapped.sensors if self.model.obs_mode == "adc" else None
        m = self.model
        self.Phi, self.Gamma = design_model(m)
        self.Phi_a, self.Gamma_a, self.C_a = observer_model(m)

        # --- controller gain ---------------------------------------------------------------
        self.requested_poles: NDArray[np.complex128] | None = None
        self.Q: Matrix | None = None
        self.R: float | None = None
        if method == "place":
            s_poles = _s_poles("poles", t.poles if poles is None else poles, 4)
            self.s_poles = s_poles
            servo_pole = math.exp(-m.T / m.tau)
            self.requested_poles = np.append(np.exp(s_poles * m.T), servo_pole)
            self.K = place_gain(self.Phi, self.Gamma, self.requested_poles)
        else:
            q = _vector("Q", t.q_diag if Q is None else Q, 4)
            if np.any(q < 0.0):
                raise ValueError(f"Q={q.tolist()} must be weights >= 0 on (x, ξ, θ_s, ω_c)")
            r = _positive("R", t.r if R is None else R)
            self.Q = np.diag([q[0], q[1], q[2], 0.0, q[3]])  # θ_c[k−1] weighs 0
            self.R = r
            self.K, _ = dlqr_gain(self.Phi, self.Gamma, self.Q, r)

        # --- estimator gain ----------------------------------------------------------------
        # D ≥ 1: prediction estimator, error map Φ_a − L C_a; D = 0: current estimator,
        # error map Φ_a − L C_a Φ_a (module docstring).
        self.current_form = m.delay == 0
        C_err = self.C_a @ self.Phi_a if self.current_form else self.C_a  # noqa: N806
        self.requested_observer_poles: NDArray[np.complex128] | None = None
        self.kalman_sigma: tuple[float, ...] | None = None
        if estimator == "observer":
            o_poles = _s_poles(
                "observer_poles",
                t.observer_poles if observer_poles is None else observer_poles,
                N_PLANT,
            )
            n_delay = self.Phi_a.shape[0] - N_PLANT
            z_obs = np.concatenate([np.exp(o_poles * m.T), np.zeros(n_delay)])
            self.requested_observer_poles = z_obs
            self.L = observer_gain(self.Phi_a, C_err, z_obs)
        else:
            sigma = _vector(
                "kalman_sigma", t.kalman_sigma if kalman_sigma is None else kalman_sigma, 4
            )
            if not np.all(sigma > 0.0):
                raise ValueError(f"kalman_sigma={sigma.tolist()} must be 4 positive numbers")
            self.kalman_sigma = tuple(float(v) for v in sigma)
            self.L = self._kalman_gain(self.kalman_sigma)
        self._C_err = C_err

        # --- reference model (two degrees of freedom) -----------------------------------------
        ref_poles = t.reference_poles if reference_poles is None else reference_poles
        self.K_ref: Matrix | None = None
        if ref_poles is None and reference_angle_deg is not None:
            raise ValueError(
                "reference_angle_deg applies only with a reference model (reference_poles, or "
                f"tuning='fast'); this controller has tuning={tuning!r} and no reference_poles"
            )
        angle_deg = t.reference_angle_deg if reference_angle_deg is None else reference_angle_deg
        self.reference_angle = math.radians(_positive("reference_angle_deg", angle_deg))
        if self.reference_angle > m.theta_max + 1e-12:
            raise ValueError(
                f"reference_angle_deg={angle_deg!r}: allowed 0 < angle <= "
                f"{math.degrees(m.theta_max):g}° (the generator's clamp)"
            )
        if ref_poles is not None:
            s_ref = _s_poles("reference_poles", ref_poles, 4)
            self.reference_poles = s_ref
            z_ref = np.append(np.exp(s_ref * m.T), math.exp(-m.T / m.tau))
            self.K_ref = place_gain(self.Phi, self.Gamma, z_ref)
        self._Phi_p, self._Gamma_p = plant_zoh(m)
        push = deadband_push_fraction
        if push is None:
            push = t.deadband_push_fraction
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
        age = t.reading_age if reading_age is None else reading_age
        _choice("reading_age", age, READING_AGES)
        self.reading_age = age
        # The clocks need the Sharp pair's readings: sensor or ADC observations of real units.
        self._clock_windows: tuple[float, float] | None = None
        self._clocks: tuple[UpdateClock, UpdateClock] | None = None
        if age == "clock" and m.sensor_latency > 0.0:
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

    # --- Controller interface ----------------------------------------------------------------
    def reset(self) -> None:
        """Clear the estimate, the command generator and the sensor clocks (level beam, no
        estimate yet)."""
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
        s = self._s
        if theta_cmd is None:
            theta = s.theta_c
        else:
            theta = float(theta_cmd)
            if not math.isfinite(theta):
                raise ValueError(f"theta_cmd={theta_cmd!r} must be a finite angle in rad")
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
        # Backlash compensator (seed 1 Eq. 13, the firmware's ramp, made dynamic): at rest the
        # ball's weight holds the beam on the play's flank on its side, β·sign(x) lower than
        # the horn; when the horn accelerates faster than the ball's torque can make the beam
        # follow (θ̈ beyond g_b x) the beam sits on the other flank. Lead the ball by the
        # servo's lag so that the correction arrives with it.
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
        seed 2's LQR). A correction of at least ``deadband_push_fraction`` of the half band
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
        is the model itself: its response, clamps included.

        Parameters
        ----------
        x_ref : sequence of float, shape (n,)
            m: the reference of each frame, as ``info["x_ref"]`` hands it to :meth:`act`.
        x0 : float
            m: the ball's start.

        Returns
        -------
        ndarray, shape (n,)
            m: the ball's position at the end of each frame.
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
        return np.linalg.eigvals(self.Phi - self.Gamma @ self.K)

    @property
    def observer_eigenvalues(self) -> NDArray[np.complex128]:
        """Eigenvalues of the estimator's error map (Φ_a − L C_a, or Φ_a − L C_a Φ_a)."""
        return np.linalg.eigvals(self.Phi_a - self.L @ self._C_err)


# --------------------------------------------------------------------------------------------
# Factories, and the hook for other benches
# --------------------------------------------------------------------------------------------

PresetFactory = Callable[..., Controller]
"""``factory(env, method, **kwargs) -> Controller`` for one preset; method "place" or "lqr"."""

PRESET_FACTORIES: dict[str, PresetFactory] = {}
"""Controllers for presets other than :data:`SUPPORTED_PRESETS`, by preset name."""

PRESET_MODULES: dict[str, str] = {"quanser": "controllers.quanser_state_feedback"}
"""The module that registers a preset's factory (imported on first use)."""


def register_preset_factory(preset: str) -> Callable[[PresetFactory], PresetFactory]:
    """Decorator: serve ``make_controller("place" | "lqr", env)`` on the bench ``preset``.

    Parameters
    ----------
    preset : str
        A bench name (``ballbeam_env.params.PRESETS``), e.g. ``"quanser"``.

    Examples
    --------
    >>> @register_preset_factory("quanser")                        # doctest: +SKIP
    ... def _make(env, method, **kwargs):
    ...     return QuanserStateFeedback(env, method, **kwargs)
    """

    def decorate(factory: PresetFactory) -> PresetFactory:
        PRESET_FACTORIES[preset] = factory
        return factory

    return decorate


def _make(env: Any, method: str, **kwargs: Any) -> Controller:
    preset = env.unwrapped.physics.params.name
    if preset not in SUPPORTED_PRESETS:
        if preset not in PRESET_FACTORIES and preset in PRESET_MODULES:
            try:
                importlib.import_module(PRESET_MODULES[preset])
            except ImportError:
                pass
        if preset in PRESET_FACTORIES:
            return PRESET_FACTORIES[preset](env, method, **kwargs)
        served = sorted({*SUPPORTED_PRESETS, *PRESET_FACTORIES})
        raise ValueError(
            f"preset={preset!r} has no {method!r} controller; allowed values: {served}"
        )
    unknown = sorted(set(kwargs) - set(CONTROLLER_KWARGS))
    if unknown:
        raise ValueError(
            f"{method!r} controller: unknown keyword argument(s) {unknown}; allowed: "
            f"{list(CONTROLLER_KWARGS)}"
        )
    return BenchStateFeedback(env, method, **kwargs)


@register_controller("place")
def _make_place(env: Any, **kwargs: Any) -> Controller:
    return _make(env, "place", **kwargs)


@register_controller("lqr")
def _make_lqr(env: Any, **kwargs: Any) -> Controller:
    return _make(env, "lqr", **kwargs)


# The retuned LQRs under their own names, so that name-only interfaces (``ballbeam bench
# --controllers``, ``train/evaluate.py``, a residual policy's base) can ask for them.
@register_controller("lqr_bench")
def _make_lqr_bench(env: Any, **kwargs: Any) -> Controller:
    return _make(env, "lqr", **{"tuning": "bench", **kwargs})


@register_controller("lqr_fast")
def _make_lqr_fast(env: Any, **kwargs: Any) -> Controller:
    return _make(env, "lqr", **{"tuning": "fast", **kwargs})
