"""The Quanser SRV02 rotary servo under a position loop, as it lifts the BB01's beam.

The SRV02 is a DC motor driving its load shaft through a 14:1 gearhead and 5:1 external gears
(the "high gear" configuration of the BB01 labs), powered by a VoltPAQ amplifier at gain 1 from
the DAQ's ±10 V output. Quanser's own model of it (``config_servo.m``, SRV02 user manual) is,
at the load shaft,

    J_eq θ̈ = η_g K_g η_m k_t (V − K_g k_m θ̇) / R_m − B_eq θ̇  (+ the linkage's load),

a first-order speed response θ̇/V = K/(τ s + 1) with K = 1.53 rad/(V·s) and τ = 21 ms. The
BB01 has no position controller of its own: the lab closes a PD on the encoder angle,
V = k_p (θ_cmd − θ) − k_v θ̇, clipped at the DAC's ±10 V. Here:

* the motor is MuJoCo physics on the ``servo_shaft`` joint: the armature is J_eq, the joint
  damping is B_eq plus the back-EMF's η_g η_m k_t k_m K_g²/R_m, and the ``servo`` actuator is
  the PD in torque units (gain η_g K_g η_m k_t/R_m per volt), its force range the ±10 V limit,
  so the speed limit (K · 10 V = 15.3 rad/s no-load) and the torque limit are physics, not a
  clamp. No control callback is needed: the loop is continuous, as QuaRC's 500 Hz–1 kHz one is
  next to the ball's dynamics;
* the linkage (``BenchParams.linkage``) turns the shaft's angle into the beam's, and the beam's
  and ball's weight load the shaft through it: the PD's finite stiffness droops under them;
* the encoder (4096 counts per revolution) is read by the environment's sensor model.

:class:`SRV02Params` holds Quanser's numbers; :class:`SRV02Model` attaches them to a
:class:`~ballbeam_env.physics.BallBeamPhysics` of the ``"quanser"`` preset, with the same
command interface as :class:`ballbeam_env.servo.ServoModel` (``command_angle``, ``reset``,
``set_params``, ``close``).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import mujoco
import numpy as np

from ballbeam_env import checks
from ballbeam_env.physics import BallBeamPhysics

__all__ = ["SRV02Params", "SRV02Model", "SRV02Stats"]

_OZ_IN = 0.00706155181  # N·m per oz·in (Quanser's K_OZ2N · K_IN2M)


@dataclass(frozen=True)
class SRV02Params:
    """The SRV02's numbers (Quanser ``config_servo.m``, high gear, no tachometer, VoltPAQ-X1
    at gain 1) and the position loop closed around it.

    The loop gains are designed from the nominal first-order model unless given; a copy with
    other motor numbers (domain randomisation) keeps the gains it was given, as a lab keeps its
    tuning when the motor differs from the datasheet.
    """

    armature_resistance: float = 2.6
    """R_m, Ω (config_servo ``Rm``)."""
    torque_constant: float = 1.088 * _OZ_IN
    """k_t, N·m/A: 1.088 oz·in/A = 7.68e-3 (config_servo ``kt``)."""
    back_emf_constant: float = 0.804e-3 * 60.0 / (2.0 * math.pi)
    """k_m, V·s/rad: 0.804 mV/rpm = 7.68e-3 (config_servo ``km``)."""
    gear_ratio: float = 14.0 * 5.0
    """K_g: 14:1 planetary gearhead × 5:1 external gears (120/24 teeth), high gear."""
    gear_efficiency: float = 0.90
    """η_g (config_servo ``eta_g``)."""
    motor_efficiency: float = 0.69
    """η_m (config_servo ``eta_m``)."""
    equivalent_damping: float = 15e-3
    """B_eq, N·m·s/rad: viscous friction at the load shaft, high gear (config_servo ``Beq``)."""
    rotor_inertia: float = 5.523e-5 * _OZ_IN
    """J_m, kg·m²: the motor's rotor, 5.523e-5 oz·in·s² = 3.90e-7 (no tachometer)."""
    gear_inertia: float = (
        0.005 * (0.25 * 0.0254) ** 2 / 2.0
        + 2.0 * 0.030 * (0.75 * 0.0254) ** 2 / 2.0
        + 0.083 * (1.25 * 0.0254) ** 2 / 2.0
    )
    """J_g, kg·m²: the external gears as discs (24-tooth 5 g Ø 0.5 in, two 72-tooth 30 g
    Ø 1.5 in, 120-tooth 83 g Ø 2.5 in; config_servo): 5.28e-5."""
    voltage_limit: float = 10.0
    """V, ±: the DAQ's analog output range (Quanser setup files: ``VMAX_DAC = 10``); the
    VoltPAQ-X1 at gain 1 passes it on (its own limit is 24 V)."""
    encoder_counts_per_rev: int = 4096
    """The SRV02's optical encoder: 1024 lines in quadrature (config_servo ``K_ENC``)."""
    loop_bandwidth: float = 50.0
    """ω_n, rad/s, of the position loop designed on the first-order model. The BB01 leaves the
    inner loop to the lab; 50 rad/s is ≈ 8 times the fastest design poles of Nascimento (2021)
    (−6 ± 2j), so that the beam follows the α̈ the source's controllers command (a 22 rad/s loop,
    Quanser's SRV02 lab specification of 5 % overshoot at 0.2 s peak time, destabilises the third
    pole set of Nascimento (2021): docs/quanser.md). A choice, not a specification."""
    loop_damping_ratio: float = 0.8
    """ζ of the designed position loop (≈ 1.5 % overshoot to a small step). A choice."""
    kp: float | None = None
    """Position gain, V/rad; None: ω_n² τ / K from the nominal model."""
    kv: float | None = None
    """Velocity gain, V·s/rad; None: (2 ζ ω_n τ − 1)/K from the nominal model."""
    saturation: bool = True
    """The ±``voltage_limit`` clip (the speed and torque limit). Off for ``"ideal"``."""

    def __post_init__(self) -> None:
        checks.attributes(
            self,
            positive=(
                "armature_resistance",
                "torque_constant",
                "back_emf_constant",
                "gear_ratio",
                "gear_efficiency",
                "motor_efficiency",
                "rotor_inertia",
                "voltage_limit",
                "loop_bandwidth",
                "loop_damping_ratio",
            ),
            non_negative=("equivalent_damping", "gear_inertia"),
        )
        for name in ("kp", "kv"):
            value = getattr(self, name)
            if value is not None and not math.isfinite(value):
                raise ValueError(f"SRV02Params.{name}={value!r} must be None or finite")
        if self.kp is not None and self.kp <= 0:
            raise ValueError(f"SRV02Params.kp={self.kp!r} must be positive")
        checks.positive_int("SRV02Params.encoder_counts_per_rev", self.encoder_counts_per_rev)

    @classmethod
    def ideal(cls) -> SRV02Params:
        """A stiff position loop without the SRV02's limits: no voltage clip, twice the
        bandwidth, critically damped (the shaft droops 4 times less under the beam)."""
        return cls(loop_bandwidth=100.0, loop_damping_ratio=1.0, saturation=False)

    def replace(self, **changes: object) -> SRV02Params:
        """A copy with some fields changed (validated again)."""
        return dataclasses.replace(self, **changes)

    def with_gains(self) -> SRV02Params:
        """A copy with ``kp`` and ``kv`` fixed to their designed values (see the class doc)."""
        return self.replace(kp=self.position_gain, kv=self.velocity_gain)

    # --- the motor seen from the load shaft --------------------------------------------------
    @property
    def torque_per_volt(self) -> float:
        """N·m/V at the load shaft at stall: η_g K_g η_m k_t / R_m = 0.128."""
        return (
            self.gear_efficiency
            * self.gear_ratio
            * self.motor_efficiency
            * self.torque_constant
            / self.armature_resistance
        )

    @property
    def damping(self) -> float:
        """N·m·s/rad at the load shaft: B_eq plus the back-EMF's η_g η_m k_t k_m K_g² / R_m."""
        back_emf = (
            self.gear_efficiency
            * self.motor_efficiency
            * self.torque_constant
            * self.back_emf_constant
            * self.gear_ratio**2
            / self.armature_resistance
        )
        return self.equivalent_damping + back_emf

    @property
    def inertia(self) -> float:
        """J_eq, kg·m²: η_g K_g² J_m + J_g = 1.77e-3 (the load shaft's, without the BB01)."""
        return self.gear_efficiency * self.gear_ratio**2 * self.rotor_inertia + self.gear_inertia

    @property
    def model_gain(self) -> float:
        """K, rad/(V·s): the shaft's steady speed per volt, = 1.53 (Quanser's nominal)."""
        return self.torque_per_volt / self.damping

    @property
    def time_constant(self) -> float:
        """τ, s: J_eq / damping, = 0.021 s."""
        return self.inertia / self.damping

    @property
    def no_load_speed(self) -> float:
        """rad/s at the voltage limit: K · 10 V = 15.3 rad/s (876 °/s)."""
        return self.model_gain * self.voltage_limit

    @property
    def stall_torque(self) -> float:
        """N·m at the voltage limit: 1.28."""
        return self.torque_per_volt * self.voltage_limit

    @property
    def position_gain(self) -> float:
        """k_p, V/rad: given, or ω_n² τ / K.

        The closed loop is K k_p / (τ s² + (1 + K k_v) s + K k_p).
        """
        if self.kp is not None:
            return self.kp
        return self.loop_bandwidth**2 * self.time_constant / self.model_gain

    @property
    def velocity_gain(self) -> float:
        """k_v, V·s/rad: given, or (2 ζ ω_n τ − 1)/K."""
        if self.kv is not None:
            return self.kv
        return (
            2.0 * self.loop_damping_ratio * self.loop_bandwidth * self.time_constant - 1.0
        ) / self.model_gain

    @property
    def encoder_resolution(self) -> float:
        """rad per count: 2π / 4096."""
        return 2.0 * math.pi / self.encoder_counts_per_rev


@dataclass
class SRV02Stats:
    """What the servo saw, for diagnostics."""

    commands: int = 0
    out_of_range: int = 0
    """Commands beyond the linkage's travel, clipped to it."""
    last_out_of_range: float | None = None


class SRV02Model:
    """The SRV02 and its position loop attached to a linkage bench's :class:`BallBeamPhysics`.

    Attaching releases the beam hold and writes the motor and loop numbers into the model (the
    ``servo`` actuator's gains and force range, the ``servo_shaft`` joint's armature and
    damping). The servo starts at level.

    Parameters
    ----------
    physics : BallBeamPhysics
        Of a preset with a linkage (``"quanser"``).
    params : SRV02Params, optional
        Defaults to Quanser's SRV02 with the designed loop.

    Raises
    ------
    ValueError
        If the physics has no linkage, or ``params`` is not an :class:`SRV02Params`.
    """

    def __init__(self, physics: BallBeamPhysics, params: SRV02Params | None = None) -> None:
        if physics.linkage is None:
            raise ValueError(
                f"SRV02Model needs a bench whose servo lifts the beam through a linkage; "
                f"preset {physics.params.name!r} has none (its servo is "
                f"{physics.params.servo_model!r})"
            )
        self.physics = physics
        self.stats = SRV02Stats()
        m = physics.model
        self._actuator = m.actuator("servo").id
        self._ctrl = physics.data.ctrl
        self._shaft_dof = m.jnt_dofadr[m.joint("servo_shaft").id]
        self._travel = physics.params.command_limit
        self.params = SRV02Params()
        self.set_params(params if params is not None else SRV02Params())
        physics.servo = self
        self.reset()

    # --- set-up --------------------------------------------------------------------------------
    def set_params(self, params: SRV02Params) -> None:
        """Swap in other SRV02 numbers (domain randomisation); call :meth:`reset` after."""
        if not isinstance(params, SRV02Params):
            raise ValueError(f"params={params!r} must be an SRV02Params")
        self.params = params
        m, p = self.physics.model, params
        volts_to_torque = p.torque_per_volt
        kp = volts_to_torque * p.position_gain  # N·m/rad
        kd = volts_to_torque * p.velocity_gain  # N·m·s/rad (on top of the motor's damping)
        a = self._actuator
        m.actuator_gainprm[a, 0] = kp
        m.actuator_biasprm[a, :3] = (0.0, -kp, -kd)
        m.actuator_forcelimited[a] = 1
        limit = p.stall_torque if p.saturation else 1e3  # 1 kN·m: "no limit"
        m.actuator_forcerange[a] = (-limit, limit)
        m.actuator_ctrllimited[a] = 0  # commands are clipped (and counted) in command_angle
        m.dof_armature[self._shaft_dof] = p.inertia
        m.dof_damping[self._shaft_dof] = p.damping
        # Inertia changed: recompute the derived constants, keeping the caller's state.
        d = self.physics.data
        spec = mujoco.mjtState.mjSTATE_INTEGRATION
        saved = np.empty(mujoco.mj_stateSize(m, spec))
        mujoco.mj_getState(m, d, saved, spec)
        mujoco.mj_setConst(m, d)
        mujoco.mj_setState(m, d, saved, spec)
        mujoco.mj_forward(m, d)
        self._stiffness = kp

    def reset(self, ball_x: float | None = None) -> None:
        """Servo commanded to level, beam released; call after :meth:`BallBeamPhysics.reset`.

        Parameters
        ----------
        ball_x : float, optional
            m: pose the chain at the loop's static equilibrium under the beam, the chain and a
            ball resting at ``ball_x`` (the PD droops by load torque / stiffness), so that the
            ball placed there next does not start with a jolt.
        """
        physics = self.physics
        physics.release_beam()
        self.stats = SRV02Stats()
        self._command = 0.0
        self._ctrl[self._actuator] = 0.0
        if ball_x is not None:
            droop = self.load_torque(ball_x) / self._stiffness
            physics.pose_beam(physics.linkage.beam_angle(droop))

    def load_torque(self, ball_x: float) -> float:
        """N·m: the gravity torque on the shaft at level, beam and chain at rest, ball at
        ``ball_x`` (virtual work: Σ m g ∂(−z)/∂θ, with ∂α/∂θ = d/L at level)."""
        physics = self.physics
        m, bench = physics.model, physics.params
        g, d = bench.gravity, bench.linkage.lever_arm
        gain = physics.linkage.first_order_gain
        from_pivot = -bench.pivot_offset_x  # the beam's x of a point, plus this: from the pivot
        beam = m.body("beam").id
        ball_mass = float(m.body_mass[m.body("ball").id])
        beam_moment = float(m.body_mass[beam]) * (float(m.body_ipos[beam][0]) + from_pivot)
        ball_moment = ball_mass * (ball_x + from_pivot)
        # The arm's centre of mass moves down d/2 per radian, the link's (half way between the
        # arm tip and the beam's end, both moving d per radian) by d.
        arm = float(m.body_mass[m.body("servo_gear").id]) * 0.5 * d
        link = float(m.body_mass[m.body("link").id]) * d
        return g * (gain * (beam_moment + ball_moment) + arm + link)

    def close(self) -> None:
        """Detach (nothing to release: the loop runs in MuJoCo, not in a callback)."""

    # --- commands ------------------------------------------------------------------------------
    def command_angle(self, theta: float) -> None:
        """Command the servo angle θ, rad (+ lowers the beam's +x end).

        Commands beyond the linkage's travel (±56°) are clipped to it and counted in
        :attr:`stats`.

        Raises
        ------
        ValueError
            If ``theta`` is not finite.
        """
        if not math.isfinite(theta):
            raise ValueError(f"command_angle: theta={theta!r} must be a finite angle in rad")
        self.physics.release_beam()
        self.stats.commands += 1
        limit = self._travel
        if abs(theta) > limit + 1e-12:
            self.stats.out_of_range += 1
            self.stats.last_out_of_range = theta
            theta = math.copysign(limit, theta)
        self._command = theta
        self._ctrl[self._actuator] = theta

    @property
    def setpoint_angle(self) -> float:
        """The servo angle the loop is driving to, rad."""
        return self._command

    def encoder_counts(self) -> int:
        """The encoder's count now: the shaft angle in whole counts (truncated toward −∞, as a
        quadrature counter zeroed at level holds it)."""
        return math.floor(self.physics.horn_angle() / self.params.encoder_resolution)

    def encoder_angle(self) -> float:
        """The encoder's angle now, rad (whole counts of 2π/4096)."""
        return self.encoder_counts() * self.params.encoder_resolution
