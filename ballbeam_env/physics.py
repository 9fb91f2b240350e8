"""The physics layer: the bench's MuJoCo model with named read-outs (dm_control style).

``BallBeamPhysics`` owns one ``MjModel``/``MjData`` pair and reads them by name, never by a
hard-coded index. It knows nothing of rewards, observations or episodes (that is the task,
``ballbeam_env.env``) and nothing of the servo's flaws (``ballbeam_env.servo``): with no servo
attached the beam is held kinematically by :meth:`BallBeamPhysics.set_beam_angle`.

Conventions (docs/interface.md): ``x`` is the ball's position along the beam in metres, 0 at the
middle, + toward the right sensor; ``θ`` is the beam angle in radians, + lowers the +x end, so that
ẍ ≈ +K sin θ.

What differs between benches comes from the preset and the MJCF, never from code paths named
after a bench: the beam's frame has its origin at the middle of the beam and the hinge sits at
the ``beam_hinge`` joint's ``pos`` in it (the centre on the UFPA bench, the −x end on the
BB01); the servo output shaft is the tendon ``horn`` (the UFPA bench: beam hinge + gear play; BB01:
the SRV02's load shaft); a bench whose servo lifts the beam through a linkage
(``BenchParams.linkage``) poses the chain with :class:`ballbeam_env.linkage.FourBarLinkage`.
"""

from __future__ import annotations

import copy
import functools
import importlib.resources
import math

import mujoco
import numpy as np

from ballbeam_env.callbacks import callbacks_suspended
from ballbeam_env.params import BenchParams, bench_params

__all__ = ["BallBeamPhysics", "load_model", "asset_path"]

# Below its seat by more than this (10 times the largest contact penetration seen under violent
# motion), the ball has fallen off the rails.
_BELOW_SEAT_TOLERANCE = 3e-3


def asset_path(name: str) -> str:
    """Absolute path of a packaged asset file (works from a wheel and from a checkout).

    Parameters
    ----------
    name : str
        File name inside the ``assets/`` folder, e.g. ``"scene.xml"``.
    """
    resource = importlib.resources.files("ballbeam_env.assets") / name
    if not resource.is_file():
        raise FileNotFoundError(f"asset {name!r} is not in the installed package ({resource})")
    return str(resource)


@functools.lru_cache(maxsize=8)
def _compiled(model_file: str) -> mujoco.MjModel:
    with callbacks_suspended():
        return mujoco.MjModel.from_xml_path(asset_path(model_file))


def load_model(params: BenchParams) -> mujoco.MjModel:
    """Compile the bench's scene (callbacks suspended) and return a private copy.

    The compiled model is cached per file; each caller gets its own deep copy, because servo
    gains and domain randomisation write into the model.
    """
    return copy.deepcopy(_compiled(params.model_file))


class BallBeamPhysics:
    """The ball & beam bench in MuJoCo, with read-outs in the bench's coordinates.

    Parameters
    ----------
    preset : str, default "ufpa"
        Which bench: ``"ufpa"`` is the UFPA bench of Côrte Real (2021), ``"quanser"`` the BB01 of
        Nascimento (2021). See :data:`ballbeam_env.params.PRESETS`.
    params : BenchParams, optional
        Explicit bench numbers (overrides ``preset``).

    Attributes
    ----------
    model, data : mujoco.MjModel, mujoco.MjData
    params : BenchParams
    """

    def __init__(self, preset: str = "ufpa", params: BenchParams | None = None) -> None:
        self.params = params if params is not None else bench_params(preset)
        self.servo: object | None = None
        """The attached :class:`ballbeam_env.servo.ServoModel`, if any (it sets this)."""
        self.model = load_model(self.params)
        self.data = mujoco.MjData(self.model)
        self._bind_views()
        m = self.model
        hinge = m.joint("beam_hinge").id
        self._beam_qpos = m.jnt_qposadr[hinge]
        self._beam_dof = m.jnt_dofadr[hinge]
        self._ball_qpos = m.jnt_qposadr[m.joint("ball_free").id]
        self._ball_dof = m.jnt_dofadr[m.joint("ball_free").id]
        self._hold_eq = m.equality("hold_beam").id
        self._level_key = m.key("level").id
        self._beam_body = m.body("beam").id
        self._ball_body = m.body("ball").id
        # The UFPA bench's servo drives the beam through a gear play; the BB01 has none.
        self._has_play = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, "gear_play") >= 0
        if self._has_play:
            self._play_qpos = m.jnt_qposadr[m.joint("gear_play").id]
            self._play_dof = m.jnt_dofadr[m.joint("gear_play").id]
            self._play_lock_eq = m.equality("play_lock").id
        # The servo output shaft: the joints of the tendon "horn" and their coefficients.
        tendon = m.tendon("horn").id
        wraps = range(m.tendon_adr[tendon], m.tendon_adr[tendon] + m.tendon_num[tendon])
        joints = [(int(m.wrap_objid[w]), float(m.wrap_prm[w])) for w in wraps]
        self._horn_terms = tuple(
            (int(m.jnt_qposadr[j]), int(m.jnt_dofadr[j]), coef) for j, coef in joints
        )
        # A beam lifted through a linkage: the chain's other joints, posed with its kinematics.
        self.linkage = self.params.four_bar
        if self.linkage is not None:
            self._servo_qpos, self._servo_dof = self._horn_terms[0][:2]
            self._link_qpos = m.jnt_qposadr[m.joint("link_joint").id]
            self._link_dof = m.jnt_dofadr[m.joint("link_joint").id]
        # The hinge in the beam's frame (origin: the middle of the beam, so x is measured from
        # there): the UFPA bench (0, 0, 0); the BB01 (−L/2, 0, 0).
        self._jx, jy, self._jz = (float(v) for v in m.jnt_pos[hinge])
        with callbacks_suspended():  # a user's control callback has no business with it
            self.reset()
        # The hinge axis in world coordinates (fixed: the beam's parent is static).
        self._pivot = tuple(float(v) for v in self.data.xanchor[hinge])
        self._dy = jy - self._pivot[1]

    def _bind_views(self) -> None:
        # Views into MjData's buffers (stable for its lifetime); the properties cost a call.
        self._qpos, self._qvel = self.data.qpos, self.data.qvel
        self._xfrc = self.data.xfrc_applied
        self._warning_counts = self.data.warning.number  # a view: read by has_warnings()

    # --- copies ------------------------------------------------------------------------------
    _VIEWS = ("_qpos", "_qvel", "_xfrc", "_warning_counts")

    def __getstate__(self) -> dict:
        """A copy (``copy.deepcopy``, pickle) is a bench of its own: its model and data are
        copies (the data's userdata carries the servo's state, the model its parameters), its
        servo a :class:`~ballbeam_env.servo.ServoModel` of its own."""
        servo = self.servo
        if servo is not None and not hasattr(type(servo), "__setstate__"):
            raise TypeError(
                f"cannot copy a BallBeamPhysics with a {type(servo).__name__} attached (it holds "
                "views of this physics' data, a copy would drive nothing): make a new one"
            )
        state = {key: value for key, value in self.__dict__.items() if key not in self._VIEWS}
        state.pop("model")  # the data's copy brings its own model: one model for both
        return state

    def __setstate__(self, state: dict) -> None:
        self.__dict__.update(state)
        self.model = self.data.model
        self._bind_views()
        servo = self.servo
        if servo is not None and hasattr(servo, "physics") and hasattr(servo, "_bind"):
            if getattr(servo, "_state", None) is None:  # restored before this physics
                servo._bind()

    # --- state -------------------------------------------------------------------------------
    def reset(self) -> None:
        """Back to the ``level`` keyframe: beam level and free, play locked, ball centred."""
        mujoco.mj_resetDataKeyframe(self.model, self.data, self._level_key)
        mujoco.mj_forward(self.model, self.data)

    @property
    def time(self) -> float:
        """Simulated time, s."""
        return float(self.data.time)

    @property
    def timestep(self) -> float:
        """Physics timestep, s."""
        return float(self.model.opt.timestep)

    def step(self, n: int = 1) -> None:
        """Advance ``n`` physics steps (``mj_step``, so callbacks run at physics rate)."""
        if n < 1:
            raise ValueError(f"n={n} must be a positive number of physics steps")
        mujoco.mj_step(self.model, self.data, nstep=int(n))

    def advance(self, seconds: float) -> None:
        """Advance by ``seconds`` of simulated time (rounded to whole physics steps)."""
        n = round(seconds / self.timestep)
        if not (math.isfinite(seconds) and n >= 1):
            raise ValueError(
                f"seconds={seconds!r} must be at least one timestep ({self.timestep} s)"
            )
        self.step(n)

    def forward(self) -> None:
        """Recompute derived quantities (positions, sensors) without advancing time."""
        mujoco.mj_forward(self.model, self.data)

    # --- read-outs ---------------------------------------------------------------------------
    # Read from qpos/qvel (always current; xpos and sensordata lag a step behind mj_step) through
    # cached views, with scalar math: these run several times per environment step.
    def beam_angle(self) -> float:
        """θ, rad: the beam's angle, + lowers the +x end."""
        return float(self._qpos[self._beam_qpos])

    def beam_rate(self) -> float:
        """θ̇, rad/s."""
        return float(self._qvel[self._beam_dof])

    def gear_play(self) -> float:
        """Horn angle minus beam angle, rad: where the gear play stands (0 when locked, and on
        a bench without play)."""
        if not self._has_play:
            return 0.0
        return float(self._qpos[self._play_qpos])

    def horn_angle(self) -> float:
        """The servo output shaft's angle, rad, same sign as θ (+ lowers the +x end).

        The tendon ``horn`` from qpos (its ``ten_length`` lags a step behind ``mj_step``):
        on the UFPA bench the beam angle + gear play; the BB01 the SRV02's load-shaft angle.
        """
        q = self._qpos
        angle = 0.0
        for adr, _, coef in self._horn_terms:
            angle += coef * float(q[adr])
        return angle

    def horn_rate(self) -> float:
        """The servo output shaft's angular velocity, rad/s."""
        v = self._qvel
        rate = 0.0
        for _, adr, coef in self._horn_terms:
            rate += coef * float(v[adr])
        return rate

    def _beam_axes(self, theta: float) -> tuple[np.ndarray, np.ndarray]:
        c, s = math.cos(theta), math.sin(theta)
        # Rotation about +y by θ: the beam's x axis (cos θ, 0, −sin θ) dips at +x for θ > 0.
        return np.array([c, 0.0, -s]), np.array([s, 0.0, c])

    def _ball_xyz(self) -> tuple[float, float, float]:
        """The ball centre in the beam's frame, m, as floats (the hot-path form)."""
        theta = float(self._qpos[self._beam_qpos])
        c, s = math.cos(theta), math.sin(theta)
        a = self._ball_qpos
        px, py, pz = self._qpos[a : a + 3].tolist()
        px -= self._pivot[0]
        pz -= self._pivot[2]
        # Rotate about the hinge into the beam's axes, then shift to the frame's origin.
        return c * px - s * pz + self._jx, py + self._dy, s * px + c * pz + self._jz

    def ball_in_beam_frame(self) -> np.ndarray:
        """The ball centre's (x, y, z) in the beam's frame, m: origin at the middle of the beam,
        on the hinge axis's height (the UFPA bench: on the hinge axis)."""
        return np.array(self._ball_xyz())

    def ball_position(self) -> float:
        """x, m: the ball's position along the beam, 0 at the middle, + toward the right."""
        return self._ball_xyz()[0]

    def ball_velocity(self) -> float:
        """ẋ, m/s: the ball's velocity along the beam, relative to the beam.

        d/dt[(p − o)·e_x(θ)] = ṗ·e_x − θ̇ (p − o)·e_z, since de_x/dθ = −e_z.
        """
        theta = float(self._qpos[self._beam_qpos])
        c, s = math.cos(theta), math.sin(theta)
        a, v = self._ball_qpos, self._ball_dof
        px, _, pz = self._qpos[a : a + 3].tolist()
        px -= self._pivot[0]
        pz -= self._pivot[2]
        vx, _, vz = self._qvel[v : v + 3].tolist()
        return c * vx - s * vz - float(self._qvel[self._beam_dof]) * (s * px + c * pz)

    def ball_on_beam(self) -> bool:
        """True while the ball is on the beam: between the rails, on or just above its seat.

        "Just above" allows a hop of up to one ball radius: a spinning ball that hits a sensor
        face climbs it by a few millimetres (friction turns its spin into lift) and falls back
        onto the rails. Higher than that, sideways past the contact lines, below the seat, or
        past the end stops, the ball has left the beam.
        """
        x, y, z = self._ball_xyz()
        p = self.params
        dz = z - p.ball_rest_z
        return (
            abs(y) < 0.5 * p.ball.contact_spacing
            and -_BELOW_SEAT_TOLERANCE < dz < p.ball.radius
            and abs(x) <= p.end_stop_x + _BELOW_SEAT_TOLERANCE
        )

    def ball_seated(self, tolerance: float = 1e-3) -> bool:
        """True while the ball rests on both rails (its centre within ``tolerance`` of its seat)."""
        _, y, z = self._ball_xyz()
        return abs(y) < tolerance and abs(z - self.params.ball_rest_z) < tolerance

    def has_warnings(self) -> bool:
        """Whether MuJoCo raised any warning since the last reset (cheap: for every step)."""
        return any(self._warning_counts.tolist())

    def warnings(self) -> dict[str, int]:
        """MuJoCo warnings raised since the last reset, by name (empty when all is well)."""
        counts = {}
        for i in range(int(mujoco.mjtWarning.mjNWARNING)):
            n = int(self.data.warning[i].number)
            if n:
                counts[mujoco.mjtWarning(i).name] = n
        return counts

    # --- set-up ------------------------------------------------------------------------------
    def place_ball(self, x: float, v: float = 0.0) -> None:
        """Put the ball on the rails at ``x`` (m), rolling at ``v`` (m/s) along the beam.

        The ball is seated on both rails without penetration and rolls without slipping:
        its spin is ``v / r`` about the beam's y axis, r the rolling radius, on top of the beam's
        own rotation.

        Raises
        ------
        ValueError
            If ``x`` or ``v`` is not finite, or ``|x|`` is beyond the end stops (the sensor
            faces less the ball's radius, ±``params.end_stop_x``).
        """
        if not (math.isfinite(x) and math.isfinite(v)):
            raise ValueError(f"place_ball: x={x!r} and v={v!r} must be finite numbers")
        limit = self.params.end_stop_x
        if abs(x) > limit:
            faces = "sensor faces" if self.params.end_face_x is None else "end faces"
            raise ValueError(
                f"place_ball: x={x:.4f} m is beyond the end stops; allowed |x| <= {limit:.3f} m "
                f"({faces} at ±{self.params.stop_face_x:.3f} m less the ball radius)"
            )
        self._seat_ball(x, 0.0, v)

    def _seat_ball(self, x: float, y: float, v: float) -> None:
        theta = self.beam_angle()
        w = self.beam_rate()
        c, s = math.cos(theta), math.sin(theta)  # the beam's axes e_x (c, 0, −s), e_z (s, 0, c)
        # Relative to the hinge (the beam rotates about it), from beam-frame coordinates (in
        # scalars, the operations of the vector form term by term).
        a, b = x - self._jx, self.params.ball_rest_z - self._jz
        r0 = a * c + b * s + 0.0
        r1 = a * 0.0 + b * 0.0 + (y - self._dy)
        r2 = a * -s + b * c + 0.0
        qa, da = self._ball_qpos, self._ball_dof
        px, py, pz = self._pivot
        self.data.qpos[qa : qa + 3] = (px + r0, py + r1, pz + r2)
        self.data.qpos[qa + 3 : qa + 7] = (1.0, 0.0, 0.0, 0.0)
        # Velocity of the seat point carried by the beam's rotation (ω ŷ × rel), plus rolling.
        self.data.qvel[da : da + 3] = (
            (w * r2 - 0.0 * r1) + v * c,
            (0.0 * r0 - 0.0 * r2) + v * 0.0,
            (0.0 * r1 - w * r0) + v * -s,
        )
        spin = v / self.params.ball.rolling_radius
        # Free-joint angular velocity is in the body frame; the ball's frame is the world's.
        self.data.qvel[da + 3 : da + 6] = (0.0, w + spin, 0.0)
        mujoco.mj_forward(self.model, self.data)

    def set_beam_angle(self, theta: float) -> None:
        """Hold the horn and the beam at ``theta`` (rad), until released or a servo commands.

        The hold is an equality constraint on the hinge (and the gear play locked), stiff
        enough to be kinematic for the ball. On the first call after a release the beam is
        snapped to ``theta`` at rest, carrying a ball that sits on the rails along with it;
        later calls move the hold's target and the beam follows it through the constraint, so
        a sequence of calls drives a continuous motion.

        On a linkage bench the servo shaft and the link follow the held beam through the
        closed chain.

        Raises
        ------
        ValueError
            If ``theta`` is not finite or is beyond the mechanical stop (±``tilt_limit_deg``;
            on a linkage bench ``tilt_range``, where the servo's travel puts the beam).
        """
        if not math.isfinite(theta):
            raise ValueError(f"set_beam_angle: theta={theta!r} must be a finite angle in rad")
        low, high = self.params.tilt_range
        if not low - 1e-12 <= theta <= high + 1e-12:
            if self.linkage is None:
                allowed = (
                    f"allowed |theta| <= {high:.4f} rad "
                    f"(tilt_limit_deg = {self.params.tilt_limit_deg:g}°)"
                )
            else:
                allowed = (
                    f"allowed {low:.4f} <= theta <= {high:.4f} rad "
                    f"({math.degrees(low):.3f}° to {math.degrees(high):.3f}°: the beam at the "
                    f"servo's ±{self.params.linkage.servo_travel_deg:g}° travel)"
                )
            raise ValueError(
                f"set_beam_angle: theta={theta:.4f} rad ({math.degrees(theta):.2f}°) is beyond the "
                f"mechanical stop; {allowed}"
            )
        m, d = self.model, self.data
        m.eq_data[self._hold_eq, 0] = theta
        if self._has_play:
            m.eq_data[self._play_lock_eq, 0] = 0.0
        if not d.eq_active[self._hold_eq]:
            d.eq_active[self._hold_eq] = 1
            if self._has_play:
                d.eq_active[self._play_lock_eq] = 1
            self.pose_beam(theta, 0.0)

    def pose_beam(self, theta: float, play: float = 0.0) -> None:
        """Snap the beam to ``theta`` and the gear play to ``play`` (rad), both at rest.

        A ball sitting on the beam is carried along (it keeps its place and speed along the
        beam); otherwise it stays where it is. On a linkage bench the servo shaft and the link
        are posed where the closed chain puts them. For setting up a state, not for driving
        motion.

        Raises
        ------
        ValueError
            If ``play`` is not 0 on a bench without gear play.
        """
        if not self._has_play and play != 0.0:
            raise ValueError(f"pose_beam: play={play!r}, but this bench has no gear play")
        d = self.data
        seated = self.ball_on_beam()
        x, y, _ = self.ball_in_beam_frame()
        v = self.ball_velocity()
        d.qpos[self._beam_qpos] = theta
        d.qvel[self._beam_dof] = 0.0
        if self._has_play:
            d.qpos[self._play_qpos] = play
            d.qvel[self._play_dof] = 0.0
        if self.linkage is not None:
            servo = self.linkage.servo_angle(theta)
            d.qpos[self._servo_qpos] = servo
            d.qpos[self._link_qpos] = self.linkage.link_angle(servo, theta)
            d.qvel[self._servo_dof] = 0.0
            d.qvel[self._link_dof] = 0.0
        if seated:
            self._seat_ball(float(x), float(y), v)
        else:
            mujoco.mj_forward(self.model, d)

    def apply_rolling_resistance(self, coefficient: float) -> None:
        """Set a force on the ball against its motion along the beam: c_rr · m g cos θ.

        MuJoCo's condim 3 contacts have no rolling friction (condim 6 would jam the ball on
        two rails), so rolling resistance enters as this external force, smoothed through zero
        speed over 5 mm/s. It stays in ``xfrc_applied`` until the next call.
        """
        theta = self.beam_angle()
        c, s = math.cos(theta), math.sin(theta)
        m = float(self.model.body_mass[self._ball_body])
        force = -coefficient * m * self.params.gravity * c * math.tanh(self.ball_velocity() / 5e-3)
        self._xfrc[self._ball_body, :3] = (force * c, 0.0, -force * s)

    def release_beam(self) -> None:
        """Stop holding the beam (the play stays locked until a servo unlocks it)."""
        self.data.eq_active[self._hold_eq] = 0

    @property
    def beam_held(self) -> bool:
        """Whether :meth:`set_beam_angle` is holding the beam."""
        return bool(self.data.eq_active[self._hold_eq])

    def set_play_locked(self, locked: bool) -> None:
        """Lock the gear play at 0 (no backlash) or free it within its joint range.

        Raises
        ------
        ValueError
            If asked to free the play of a bench that has none.
        """
        if not self._has_play:
            if not locked:
                raise ValueError("set_play_locked(False): this bench has no gear play")
            return
        self.data.eq_active[self._play_lock_eq] = int(bool(locked))
