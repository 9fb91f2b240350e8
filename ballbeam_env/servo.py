"""The GOTECK GS-5515MG servo, as Côrte Real (2021) measured it (§2.3.1, §3.2; Fig. 34 a–e).

Command path, at physics rate::

    beam angle θ ─► pulse = 1860 µs + 10 µs/° · θ ─► Timer1 ticks of 0.5 µs ─► PWM frame hold
      (20 ms; the servo reads a pulse at its falling edge) ─► range 600–2400 µs (clipped,
      counted) ─► deadband (8 µs band, hysteresis) ─► position loop with finite stiffness
      (droop 4 °/m) and stall torque 1.47 N·m ─► no-load speed 0.28 s/60° ─► the rotor's
      reflected inertia ─► output gear ─► ±1.7° gear play ─► beam (±20° stop)

Where each flaw lives:

* frame hold, pulse resolution, range, deadband and the set-point's slewing run in MuJoCo's
  control callback: native code (:mod:`ballbeam_env.servo_kernel`, dispatched by
  :mod:`ballbeam_env.callbacks`) stepping the servo's state, which lives in the ``MjData``'s
  ``userdata`` (its parameters in the model's numeric ``ballbeam_servo``), at every physics step
  that advances time; outside frame boundaries it does one comparison, plus the set-point's
  step while it moves;
* the position loop is the model's ``servo`` actuator (a PD on the output shaft's absolute
  angle, the tendon ``horn``, clipped at the stall torque), so its stiffness gives the droop;
* the slew limit: the set-point moves at most at the no-load speed (60°/0.28 s), speeding up
  and braking at the acceleration the stall torque gives the rotor's and beam's inertia, with
  a velocity feed-forward so that the shaft follows it (no instantaneous jump, no rate clamp
  on the physics);
* the backlash is physics: the ``gear_play`` joint is free within ±1.7°; the ball's weight holds
  the beam against one flank and it crosses over when the ball crosses the centre.

The deadband rule implemented: the servo keeps a set-point ``s`` (µs). A received pulse ``p``
replaces it only when ``|p − s| > deadband_us / 2`` (4 µs); otherwise the correction is not
executed. A slowly ramped command therefore moves ``s`` in steps just over 4 µs, and a reversal
needs 8 µs: positions are held within an 8 µs band (0.8°), the source's "discretised in 8 µs
intervals" reading of the datasheet's dead band width (§2.3.1.2.1).
"""

from __future__ import annotations

import dataclasses
import math
import weakref
from dataclasses import dataclass

import mujoco
import numpy as np

from ballbeam_env import callbacks, checks, servo_kernel
from ballbeam_env.physics import BallBeamPhysics

__all__ = ["ServoParams", "ServoModel"]

# Ideal actuator: 20 times the real loop's stiffness, so the ball's load moves it by < 0.05°
# (instead of 4 °/m), critically damped. Stiffer fails: the shaft's own mode (this stiffness on
# the rotor's inertia) must stay below the bandwidth of the 2 ms constraint that locks the play.
_IDEAL_STIFFNESS = 300.0  # N·m/rad
_UNLIMITED_TORQUE = 1e3  # N·m: "no stall torque"


@dataclass(frozen=True)
class ServoParams:
    """The GS-5515MG's numbers and which of its flaws are on.

    Every flaw can be switched off on its own; :meth:`ideal` switches them all off. Checked
    when built (``ValueError`` naming the field): the numbers finite, in their ranges, the
    switches True or False.
    """

    # --- the pulse path (Côrte Real (2021) §2.3.1.1, Eq. 1, §3.2.1, firmware) ---------------------
    level_pulse_us: float = 1860.0
    """Pulse that holds the beam level, µs (firmware ``servoOffset = 1860 * 2`` ticks)."""
    us_per_deg: float = 10.0
    """Pulse width per degree of output, µs/° (Eq. 1: (2400 − 600) µs / 180°)."""
    pulse_min_us: float = 600.0
    """Shortest pulse the servo follows, µs: 0° of its travel (§2.3.1.1, tested on the bench)."""
    pulse_max_us: float = 2400.0
    """Longest pulse the servo follows, µs: 180° of its travel (§2.3.1.1)."""
    tick_us: float = 0.5
    """Timer1 resolution, µs: 16 MHz / prescaler 8 (firmware lines 139–142; OCR1A in ticks)."""
    frame_s: float = 0.020
    """PWM frame, s: ICR1 = 39999 at 0.5 µs (firmware line 139, §2.3.1.1)."""
    # --- the flaws (Côrte Real (2021) §2.3.1.2) ---------------------------------------------------
    deadband_us: float = 8.0
    """Dead band width, µs (§2.3.1.2.1, datasheet): no correction within ±deadband_us/2."""
    speed_deg_per_s: float = 60.0 / 0.28
    """No-load speed, °/s: 0.28 s/60° at 6 V (§2.3.1.2.2) ≈ 214 °/s."""
    stall_torque: float = 15.0 * 9.80665 / 100.0
    """Stall torque, N·m: 15 kgf·cm (§2.2.2) = 1.47 N·m."""
    backlash_deg: float = 1.7
    """Gear play at the beam, ± degrees: 19 mm total at 320 mm (§2.3.1.2.3, Eq. 2)."""
    droop_deg_per_m: float = 4.0
    """Output deflection per metre of ball offset under the ball's weight, °/m (§2.3.1.2.4,
    Eq. 14). With the ball's weight m g this is the position loop's stiffness."""
    rotor_inertia: float = 1.5e-3
    """Motor rotor inertia reflected to the output shaft, kg·m². Not in the datasheet: a
    130-size motor's rotor (≈ 2e-8 kg·m²) times the square of the ≈ 280:1 gear ratio that
    214 °/s at the output implies for a ≈ 10 000 rpm motor. Low trust; with the beam's
    9e-3 kg·m² it sets how fast the servo gets up to speed."""
    loop_damping: float = 0.7
    """Velocity feedback of the servo's electronics, N·m·s/rad, inside the drive (it saturates
    with it): with the droop's stiffness and the beam's inertia a damping ratio of ≈ 0.85. Not
    measured; low trust."""
    response_bandwidth: float = 30.0
    """rad/s: with ``slew=False``, the set-point follows a command through a critically damped
    second-order response of this bandwidth (the real loop's ≈ 38 rad/s), linear, without rate
    or torque limits. An instantaneous set-point would move the beam with an unbounded
    acceleration and throw the ball. Not a property of the GS-5515MG."""
    slew_accel_fraction: float = 0.6
    """Fraction of the stall-torque acceleration at which the servo's set-point speeds up and
    brakes (the rest is margin for the ball's torque). Not measured; low trust."""
    # --- switches ------------------------------------------------------------------------------
    frame_hold: bool = True
    """A command takes effect at the next 20 ms frame, when the servo has read the pulse."""
    pulse_resolution: bool = True
    """Pulses are whole Timer1 ticks of 0.5 µs."""
    deadband: bool = True
    slew: bool = True
    """Back-EMF speed limit and stall torque (off: a torque-unlimited, fast loop)."""
    backlash: bool = True
    droop: bool = True
    """Finite stiffness (off: a stiff position loop that the ball's load does not move)."""

    def __post_init__(self) -> None:
        checks.attributes(
            self,
            positive=(
                "us_per_deg",
                "tick_us",
                "frame_s",
                "speed_deg_per_s",
                "stall_torque",
                "droop_deg_per_m",
                "pulse_min_us",
                "response_bandwidth",
            ),
            non_negative=("deadband_us", "backlash_deg", "rotor_inertia", "loop_damping"),
            finite=("level_pulse_us", "pulse_max_us", "slew_accel_fraction"),
            flags=("frame_hold", "pulse_resolution", "deadband", "slew", "backlash", "droop"),
        )
        if not 0.0 < self.slew_accel_fraction <= 1.0:
            raise ValueError(
                f"ServoParams.slew_accel_fraction={self.slew_accel_fraction!r} must be in (0, 1]"
            )
        if not self.pulse_min_us < self.level_pulse_us < self.pulse_max_us:
            raise ValueError(
                f"ServoParams.level_pulse_us={self.level_pulse_us} must lie inside "
                f"pulse_min_us..pulse_max_us = {self.pulse_min_us}..{self.pulse_max_us}"
            )
        if self.backlash_deg >= 10.0:
            raise ValueError(f"ServoParams.backlash_deg={self.backlash_deg} must be below 10°")

    @classmethod
    def ideal(cls) -> ServoParams:
        """A perfect actuator: no frame hold, resolution, deadband, slew, backlash or droop."""
        return cls(
            frame_hold=False,
            pulse_resolution=False,
            deadband=False,
            slew=False,
            backlash=False,
            droop=False,
        )

    def replace(self, **changes: object) -> ServoParams:
        """A copy with some fields changed (validated again)."""
        return dataclasses.replace(self, **changes)

    # --- derived ---------------------------------------------------------------------------
    @property
    def speed(self) -> float:
        """No-load speed, rad/s."""
        return math.radians(self.speed_deg_per_s)

    def stiffness(self, ball_weight: float) -> float:
        """Position-loop stiffness, N·m/rad, that droops ``droop_deg_per_m`` under ``ball_weight``.

        The ball's torque at offset x is m g x (level beam), the droop θ_t = x · droop (Eq. 14),
        so k = m g / droop with the droop in rad/m.
        """
        return ball_weight / math.radians(self.droop_deg_per_m)

    def angle_to_pulse_us(self, theta: float) -> float:
        """Pulse width, µs, that commands beam angle ``theta`` (rad): Eq. 12 inverted."""
        return self.level_pulse_us + self.us_per_deg * math.degrees(theta)

    def pulse_to_angle(self, pulse_us: float) -> float:
        """Output angle, rad, that a pulse of ``pulse_us`` asks for (Eq. 12)."""
        return math.radians((pulse_us - self.level_pulse_us) / self.us_per_deg)


@dataclass
class ServoStats:
    """What the servo saw, for diagnostics and ``info`` (a snapshot: :attr:`ServoModel.stats`)."""

    pulses: int = 0
    """Frames read."""
    out_of_range: int = 0
    """Pulses outside pulse_min_us..pulse_max_us, clipped to the servo's travel."""
    ignored_by_deadband: int = 0
    """Frames whose correction fell inside the dead band."""
    last_out_of_range_us: float | None = None


class ServoModel:
    """The GS-5515MG attached to a :class:`BallBeamPhysics`.

    Attaching releases the physics' beam hold, sets the ``servo`` actuator's gains, the
    motor's damping and the rotor's inertia from ``params``, frees the gear play (when the
    backlash flaw is on) and writes the servo's parameters into the model (the numeric
    ``ballbeam_servo``): from then on MuJoCo's control callback (:mod:`ballbeam_env.callbacks`)
    steps the servo of every ``MjData`` of this model, its state in the data's ``userdata``.
    The servo starts at level. A copy (``copy.deepcopy``, pickle) is a servo of its own, on a
    copy of the physics; :meth:`close` switches it off.

    Parameters
    ----------
    physics : BallBeamPhysics
    params : ServoParams, optional
        Defaults to the bench's servo, every flaw on.
    """

    def __init__(self, physics: BallBeamPhysics, params: ServoParams | None = None) -> None:
        self.physics = physics
        self.params = params if params is not None else ServoParams()
        m = physics.model
        self._actuator = m.actuator("servo").id
        self._tendon = m.tendon("horn").id
        self._horn_body = m.body("horn").id
        self._play_joint = m.joint("gear_play").id
        self._closed = False
        self._finalizer: weakref.finalize | None = None
        physics.servo = self  # the physics keeps its servo alive
        self._bind()
        self._apply_params()
        self.reset()

    def _bind(self) -> None:
        """Views of the servo's parameters (the model) and state (the data); the servo counts
        as alive for the callback dispatcher until :meth:`close` or collection."""
        m, d = self.physics.model, self.physics.data
        k = servo_kernel
        numeric = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_NUMERIC, "ballbeam_servo")
        if (
            numeric < 0
            or m.numeric_adr[numeric] != 0
            or m.numeric_size[numeric] != k.N_PARAMS
            or m.nuserdata != k.N_STATE
        ):
            raise ValueError(
                f'ServoModel: the bench\'s model must declare <size nuserdata="{k.N_STATE}"/> '
                f'and, as its first numeric, <numeric name="ballbeam_servo" size="{k.N_PARAMS}"/> '
                "(the servo's state and parameters, ballbeam_env.servo_kernel)"
            )
        self._params = m.numeric_data[: k.N_PARAMS]
        self._state = d.userdata
        if not self._closed and self._finalizer is None:
            callbacks.attach()
            # Switches this model's servo off and releases the dispatcher (close() or garbage
            # collection); it holds the model, not the servo.
            self._finalizer = weakref.finalize(self, _switch_off, m)

    # --- copies -------------------------------------------------------------------------------
    def __getstate__(self) -> dict:
        """A copy (``copy.deepcopy``, pickle) is a servo of its own: the model and data come
        with the physics (their numeric and userdata carry the parameters and state)."""
        state = self.__dict__.copy()
        for view in ("_params", "_state", "_finalizer"):
            state.pop(view, None)
        return state

    def __setstate__(self, state: dict) -> None:
        self.__dict__.update(state)
        self._finalizer = None
        # In a copy of the physics, the physics may be restored after its servo: then the
        # physics binds it (BallBeamPhysics.__setstate__).
        if hasattr(self.physics, "data"):
            self._bind()

    # --- set-up --------------------------------------------------------------------------------
    def _apply_params(self) -> None:
        p, m = self.params, self.physics.model
        bench = self.physics.params
        ball_weight = bench.ball.mass * bench.gravity
        stiffness = p.stiffness(ball_weight) if p.droop else _IDEAL_STIFFNESS
        inertia = p.rotor_inertia + float(m.body("beam").inertia.max())
        if p.slew:
            torque_limit = p.stall_torque
            loop_damping = p.loop_damping
        else:
            torque_limit = _UNLIMITED_TORQUE
            # Critical damping of the loop on the beam and rotor.
            loop_damping = 2.0 * math.sqrt(stiffness * inertia)
        if not p.droop and p.slew:
            loop_damping = max(loop_damping, 2.0 * math.sqrt(stiffness * inertia))
        a = self._actuator
        m.actuator_gainprm[a, 0] = stiffness
        m.actuator_biasprm[a, :3] = (0.0, -stiffness, -loop_damping)
        m.actuator_forcelimited[a] = 1
        m.actuator_forcerange[a] = (-torque_limit, torque_limit)
        m.actuator_ctrllimited[a] = 0  # out-of-range pulses are clipped (and counted) here
        m.tendon_damping[self._tendon] = 0.0  # the speed limit is the set-point's slew
        m.body_inertia[self._horn_body] = max(p.rotor_inertia, 1e-9)
        backlash = math.radians(p.backlash_deg) if p.backlash else 0.0
        m.jnt_range[self._play_joint] = (-backlash, backlash) if p.backlash else (-1e-6, 1e-6)
        # What mj_resetData gives (and mujoco.rollout, which resets each thread's data): the
        # beam free, the play free with the backlash flaw on, as reset() sets them.
        m.eq_active0[m.equality("hold_beam").id] = 0
        m.eq_active0[m.equality("play_lock").id] = int(not p.backlash)
        self._write_params(stiffness, inertia, loop_damping)
        # Inertia changed: recompute the derived constants (constraint scaling uses them).
        # mj_setConst works on qpos0 in the data it is given: keep the caller's state.
        d = self.physics.data
        spec = mujoco.mjtState.mjSTATE_INTEGRATION
        state = mujoco.mj_stateSize(m, spec)
        saved = np.empty(state)
        mujoco.mj_getState(m, d, saved, spec)
        mujoco.mj_setConst(m, d)
        mujoco.mj_setState(m, d, saved, spec)
        mujoco.mj_forward(m, d)
        self._stiffness = stiffness

    def _write_params(self, stiffness: float, inertia: float, loop_damping: float) -> None:
        # The numbers the callback's set-point slewing uses (servo_kernel): speed, the
        # acceleration the stall torque gives the loaded shaft (with a margin for the ball's
        # torque), the velocity feed-forward gain, and the pulse path's. The magic number last:
        # from then on the callback drives this model's data.
        p, row, k = self.params, self._params, servo_kernel
        row[k.ACTUATOR] = self._actuator
        row[k.DT] = float(self.physics.model.opt.timestep)
        row[k.SPEED] = p.speed
        row[k.ACCEL] = p.slew_accel_fraction * p.stall_torque / inertia
        row[k.FEEDFORWARD] = loop_damping / stiffness
        row[k.BANDWIDTH] = p.response_bandwidth
        row[k.FRAME_S] = p.frame_s
        row[k.SLEW] = float(p.slew)
        row[k.DEADBAND] = float(p.deadband)
        row[k.DEADBAND_US] = p.deadband_us
        row[k.PULSE_MIN_US] = p.pulse_min_us
        row[k.PULSE_MAX_US] = p.pulse_max_us
        row[k.LEVEL_PULSE_US] = p.level_pulse_us
        row[k.US_PER_DEG] = p.us_per_deg
        row[k.FRAME_HOLD] = float(p.frame_hold)
        level = self._quantise(p.level_pulse_us)
        row[k.LEVEL_US] = level
        row[k.LEVEL_ANGLE] = p.pulse_to_angle(level)
        if not self._closed:
            row[k.MAGIC] = k.SERVO_MAGIC

    def set_params(self, params: ServoParams) -> None:
        """Swap in other servo numbers (domain randomisation); call :meth:`reset` after."""
        if not isinstance(params, ServoParams):
            raise ValueError(f"params={params!r} must be a ServoParams")
        self.params = params
        self._apply_params()

    def reset(self, ball_x: float | None = None) -> None:
        """Servo at level: set-point and pending pulse at ``level_pulse_us``, beam released.

        Call after :meth:`BallBeamPhysics.reset` (which restores the level keyframe).

        Parameters
        ----------
        ball_x : float, optional
            m: pose the shaft and beam at their static equilibrium under a ball resting at
            ``ball_x`` (droop m g x / k on the shaft, the gear play taken up on the ball's
            side), so that a ball placed there next does not start with a jolt.
        """
        p, physics, k = self.params, self.physics, servo_kernel
        if ball_x is not None:
            bench = physics.params
            horn = bench.ball.mass * bench.gravity * ball_x / self._stiffness
            play = 0.0
            if p.backlash and ball_x != 0.0:
                play = -math.copysign(math.radians(p.backlash_deg), ball_x)
            physics.pose_beam(horn - play, play)
        physics.release_beam()
        physics.set_play_locked(not p.backlash)
        # What the callback does with a zeroed state (after mj_resetData): level, no step
        # taken at this time yet.
        k.reset(self._params, self._state, physics.time)
        physics.data.ctrl[self._actuator] = self._state[k.RAMP]

    def close(self) -> None:
        """Switch the servo off at once (the callback leaves this model's data alone) and
        release the dispatcher: when no servo is left, the callback that was installed before
        the first one is back in MuJoCo's slot. A closed servo stays closed."""
        self._closed = True
        if self._finalizer is not None:
            self._finalizer()

    # --- commands ------------------------------------------------------------------------------
    def command_angle(self, theta: float) -> None:
        """Command a beam angle, rad, through the pulse path (as the firmware writes OCR1A).

        The pulse is ``level + 10 µs/° · θ°``, truncated to whole Timer1 ticks toward zero
        offset like the firmware's ``int(θ° · 20) + 3720``. The ±20° stop is mechanical: a
        larger angle drives the beam into it.

        Raises
        ------
        ValueError
            If ``theta`` is not finite.
        """
        if not math.isfinite(theta):
            raise ValueError(f"command_angle: theta={theta!r} must be a finite angle in rad")
        p = self.params
        offset_us = p.us_per_deg * math.degrees(theta)
        if p.pulse_resolution:
            # Within a thousandth of a tick of a whole tick counts as that tick, so an angle
            # that went through float32 (an action) keeps the pulse it was computed from.
            ticks = offset_us / p.tick_us
            offset_us = math.trunc(ticks + math.copysign(1e-3, ticks)) * p.tick_us
        self._command(p.level_pulse_us + offset_us)

    def command_pulse_us(self, us: float) -> None:
        """Command a raw pulse width, µs (whole Timer1 ticks: truncated to 0.5 µs).

        Raises
        ------
        ValueError
            If ``us`` is not finite.
        """
        if not math.isfinite(us):
            raise ValueError(f"command_pulse_us: us={us!r} must be a finite pulse width in µs")
        self._command(self._quantise(us))

    def _quantise(self, us: float) -> float:
        p = self.params
        return math.floor(us / p.tick_us) * p.tick_us if p.pulse_resolution else us

    def _command(self, pulse_us: float) -> None:
        physics, state, k = self.physics, self._state, servo_kernel
        physics.release_beam()
        # An mj_forward at this time (a set_state, a read-out) has taken this time's step
        # already, before the command: take it back, mj_step takes it again with the command.
        if state[k.LAST_TIME] == physics.data.time and k.take_back(state, physics.data.time):
            physics.data.ctrl[self._actuator] = state[k.CTRL]
        state[k.PENDING_US] = pulse_us
        if not self.params.frame_hold:
            k.read_pulse(self._params, state, pulse_us)

    @property
    def pending_pulse_us(self) -> float:
        """The pulse the servo will read at the next frame, µs."""
        return float(self._state[servo_kernel.PENDING_US])

    @property
    def setpoint_us(self) -> float:
        """The pulse width the servo is holding (after the dead band), µs."""
        return float(self._state[servo_kernel.SETPOINT_US])

    @property
    def setpoint_angle(self) -> float:
        """The output angle the servo is driving to, rad."""
        return self.params.pulse_to_angle(self.setpoint_us)

    @property
    def stats(self) -> ServoStats:
        """What the servo has seen since the last :meth:`reset` (a snapshot)."""
        row, k = self._state, servo_kernel
        last = float(row[k.LAST_OUT_OF_RANGE_US])
        return ServoStats(
            pulses=int(row[k.PULSES]),
            out_of_range=int(row[k.OUT_OF_RANGE]),
            ignored_by_deadband=int(row[k.IGNORED_BY_DEADBAND]),
            last_out_of_range_us=None if math.isnan(last) else last,
        )


def _switch_off(model: mujoco.MjModel) -> None:
    """The servo of ``model`` is off: the callback leaves its data alone from now on."""
    model.numeric_data[servo_kernel.MAGIC] = servo_kernel.BENCH_MAGIC
    callbacks.detach()
