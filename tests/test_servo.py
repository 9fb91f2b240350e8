"""The GS-5515MG model against the flaws Côrte Real (2021) measured (§2.3.1.2, Eqs. 13–15)."""

from __future__ import annotations

import gc
import math

import mujoco
import numpy as np
import pytest

from ballbeam_env import callbacks, servo_kernel
from ballbeam_env.physics import BallBeamPhysics
from ballbeam_env.servo import ServoModel, ServoParams

DEG = math.pi / 180.0


def _bench(x: float = 0.0, **servo_changes: object) -> tuple[BallBeamPhysics, ServoModel]:
    physics = BallBeamPhysics()
    physics.place_ball(x)
    servo = ServoModel(physics, ServoParams().replace(**servo_changes))
    return physics, servo


def _record(physics: BallBeamPhysics, duration: float) -> tuple[np.ndarray, np.ndarray]:
    """Step for ``duration`` seconds, recording time and horn angle at every physics step."""
    t, horn = [], []
    for _ in range(round(duration / physics.timestep)):
        physics.step()
        t.append(physics.time)
        horn.append(physics.horn_angle())
    return np.array(t), np.array(horn)


def test_a_15_degree_step_slews_at_214_deg_per_s_and_settles() -> None:
    physics, servo = _bench()
    physics.advance(0.06)
    t0 = physics.time
    servo.command_angle(15 * DEG)
    t, horn = _record(physics, 0.4)
    horn_deg = horn / DEG
    # Speed over the middle of the move (20 % to 80 % of the step).
    i20, i80 = np.argmax(horn_deg > 3.0), np.argmax(horn_deg > 12.0)
    speed = (horn_deg[i80] - horn_deg[i20]) / (t[i80] - t[i20])
    assert speed == pytest.approx(60.0 / 0.28, rel=0.10)
    # It cannot get there faster than the no-load speed allows (15° at 214 °/s = 70 ms).
    assert t[np.argmax(horn_deg > 14.0)] - t0 > 0.070
    # Settled within 1° of 15° after 0.4 s; the ball (rolling from the centre) adds droop of
    # 4 °/m · x, which is taken out.
    droop_deg = 4.0 * physics.ball_position()
    assert horn_deg[-1] - droop_deg == pytest.approx(15.0, abs=1.0)
    assert np.ptp(horn_deg[-50:]) < 0.2


def test_start_is_physical_no_infinite_acceleration() -> None:
    # Without backlash, so that the beam's knocks in the gear play do not jolt the shaft.
    physics, servo = _bench(backlash=False)
    physics.advance(0.06)
    servo.command_angle(15 * DEG)
    # Wait for the pulse to be read, then look at the first 10 ms of motion.
    t, horn = _record(physics, 0.04)
    moving = np.nonzero(np.abs(horn) > 1e-4)[0]
    start = moving[0]
    rate = np.diff(horn) / np.diff(t)
    # The stall torque accelerates the beam and rotor at most τ/I ≈ 140 rad/s²: the shaft
    # needs more than 10 ms to reach 150 °/s.
    inertia = ServoParams().rotor_inertia + physics.model.body("beam").inertia.max()
    alpha_max = ServoParams().stall_torque / inertia
    assert np.max(np.abs(np.diff(rate[start:]) / np.diff(t[start:-1]))) < 1.3 * alpha_max
    assert np.all(np.abs(rate[start : start + 10]) < 150 * DEG)


def _correction(correction_deg: float) -> float:
    """Horn angle gained by a correction after a 5° move, against an identical twin servo."""
    twins = [_bench(), _bench()]
    for physics, servo in twins:
        servo.command_angle(5 * DEG)
        physics.advance(0.4)
    twins[0][1].command_angle((5 + correction_deg) * DEG)
    twins[1][1].command_angle(5 * DEG)
    for physics, _ in twins:
        physics.advance(0.2)
    return twins[0][0].horn_angle() - twins[1][0].horn_angle()


def test_deadband_ignores_a_small_correction() -> None:
    assert abs(_correction(0.3)) < 0.1 * DEG


def test_deadband_executes_a_2_degree_correction() -> None:
    assert _correction(2.0) == pytest.approx(2 * DEG, abs=0.5 * DEG)


def test_deadband_rule_is_a_4_microsecond_hysteresis() -> None:
    physics, servo = _bench()
    level = ServoParams().level_pulse_us
    for pulse, expected in [
        (level + 4.0, level),  # within ±4 µs: not executed
        (level + 4.5, level + 4.5),  # just outside: executed
        (level + 1.0, level + 4.5),  # back by 3.5 µs: still within the band
        (level + 0.0, level + 0.0),  # back by 4 µs and a tick: executed
    ]:
        servo.command_pulse_us(pulse)
        physics.advance(0.02)
        assert servo.setpoint_us == expected


def test_a_command_mid_frame_waits_for_the_next_boundary() -> None:
    physics, servo = _bench()
    frame = ServoParams().frame_s
    physics.advance(0.01)  # the middle of the first frame
    servo.command_angle(10 * DEG)
    target_before = physics.data.ctrl[0]
    while physics.time < frame - 1e-9:
        physics.step()
        assert physics.data.ctrl[0] == target_before, f"acted on at t={physics.time:.3f}"
        assert abs(physics.horn_angle()) < 1e-4
    # After the boundary (and the pulse's width, when the servo has read it) it moves.
    physics.advance(0.006)
    assert physics.data.ctrl[0] != target_before
    assert servo.setpoint_angle == pytest.approx(10 * DEG)


def test_without_frame_hold_a_command_acts_at_once() -> None:
    physics, servo = _bench(frame_hold=False)
    physics.advance(0.01)
    servo.command_angle(10 * DEG)
    assert servo.setpoint_angle == pytest.approx(10 * DEG)


def test_pulse_resolution_is_half_a_microsecond() -> None:
    physics, servo = _bench(deadband=False, frame_hold=False)
    servo.command_pulse_us(1900.3)
    assert servo.setpoint_us == 1900.0
    servo.command_pulse_us(1900.7)
    assert servo.setpoint_us == 1900.5
    # The firmware's truncation: θ° · 20 ticks, toward zero.
    servo.command_angle(-0.07 * DEG)  # −1.4 ticks → −1 tick
    assert servo.setpoint_us == pytest.approx(1860.0 - 0.5)


def test_out_of_range_pulses_are_clipped_and_counted() -> None:
    physics, servo = _bench()
    servo.command_pulse_us(2600.0)
    physics.advance(0.025)
    assert servo.stats.pulses >= 1
    assert servo.stats.out_of_range == servo.stats.pulses  # every frame carried it
    assert servo.stats.last_out_of_range_us == 2600.0
    assert servo.setpoint_us == ServoParams().pulse_max_us
    # The ±20° stop is mechanical: the servo drives the beam into it, it is not clipped.
    physics.advance(1.5)
    assert physics.beam_angle() == pytest.approx(20 * DEG, abs=0.1 * DEG)


@pytest.mark.parametrize("x", [0.15])
def test_backlash_and_droop_put_the_beam_on_the_balls_side(x: float) -> None:
    angles = {}
    for sign in (1.0, -1.0):
        physics, servo = _bench(sign * x)
        servo.command_angle(0.0)
        physics.advance(0.2)
        angles[sign] = physics.beam_angle()
        # Eq. 15: θ = θ_s + θ_f + θ_t; each on the ball's side. The play is horn − beam, so
        # a beam pushed down on the ball's side leaves it at the opposite flank.
        assert np.sign(angles[sign]) == sign
        assert physics.gear_play() == pytest.approx(-sign * 1.7 * DEG, abs=0.05 * DEG)
        assert np.sign(physics.horn_angle()) == sign  # the droop, 4 °/m · x
    expected = 2 * (1.7 + x * 4.0)  # 4.6°
    assert (angles[1.0] - angles[-1.0]) / DEG == pytest.approx(expected, abs=0.6)


def test_backlash_crosses_over_when_the_ball_crosses_the_centre() -> None:
    physics, servo = _bench(-0.1)
    servo.command_angle(0.0)
    physics.advance(0.1)
    assert physics.gear_play() > 1.5 * DEG  # ball on the −x side: beam at θ < horn
    physics.place_ball(-0.05, v=0.6)
    crossed = False
    for _ in range(round(0.4 / physics.timestep)):
        physics.step()
        if physics.ball_position() > 0.05:
            crossed = True
            break
    assert crossed
    physics.advance(0.1)
    assert physics.gear_play() < -1.5 * DEG


def test_ideal_servo_has_no_flaws() -> None:
    physics = BallBeamPhysics()
    physics.place_ball(0.2)
    servo = ServoModel(physics, ServoParams.ideal())
    servo.command_angle(0.0)
    physics.advance(0.1)
    assert abs(physics.beam_angle()) < 0.05 * DEG  # no backlash, no droop (real: 2.5°)
    servo.command_angle(10.03 * DEG)  # acts at once, not quantised, no deadband
    assert servo.setpoint_angle == pytest.approx(10.03 * DEG)
    # No slew limit: a linear, critically damped response at 30 rad/s (63 % of the way in
    # about 72 ms, 99 % in 220 ms), not the real servo's 214 °/s ramp.
    physics.advance(0.06)
    expected = 1.0 - math.exp(-1.8) * (1.0 + 1.8)  # 1 − e^(−ωt)(1 + ωt) at ωt = 1.8
    assert physics.beam_angle() == pytest.approx(expected * 10.03 * DEG, abs=0.3 * DEG)
    physics.advance(0.24)
    assert physics.beam_angle() == pytest.approx(10.03 * DEG, abs=0.05 * DEG)


def test_each_flaw_switches_off_on_its_own() -> None:
    # Droop off: the ball's weight does not move the shaft.
    physics, servo = _bench(0.2, droop=False, backlash=False)
    servo.command_angle(0.0)
    physics.advance(0.1)
    assert abs(physics.horn_angle()) < 0.05 * DEG
    # Backlash off: the beam follows the shaft.
    physics, servo = _bench(0.2, backlash=False)
    servo.command_angle(0.0)
    physics.advance(0.1)
    assert abs(physics.gear_play()) < 1e-3 * DEG
    assert physics.horn_angle() == pytest.approx(0.2 * 4.0 * DEG, rel=0.15)


def test_two_servos_in_one_process_step_independently() -> None:
    fast_physics, fast = _bench()
    slow_physics, slow = _bench(speed_deg_per_s=100.0)
    fast.command_angle(10 * DEG)
    slow.command_angle(-10 * DEG)
    for _ in range(round(0.06 / fast_physics.timestep)):
        fast_physics.step()
        slow_physics.step()
    # Each servo drove its own beam, at its own speed.
    assert fast_physics.horn_angle() > 5 * DEG
    assert slow_physics.horn_angle() < 0
    assert abs(slow_physics.horn_angle()) < 0.75 * fast_physics.horn_angle()
    # Alone, the same slow servo gives the same trajectory: no cross-talk between them.
    alone_physics, alone = _bench(speed_deg_per_s=100.0)
    alone.command_angle(-10 * DEG)
    alone_physics.advance(0.06)
    assert alone_physics.horn_angle() == slow_physics.horn_angle()


def test_a_model_compiled_after_a_servo_was_attached_works() -> None:
    _, servo = _bench()
    assert mujoco.get_mjcb_control() is not None
    from ballbeam_env.physics import _compiled

    _compiled.cache_clear()
    physics = BallBeamPhysics()  # a real compile, with the dispatcher installed
    second = ServoModel(physics)
    second.command_angle(5 * DEG)
    physics.advance(0.3)
    assert physics.horn_angle() > 4 * DEG
    servo.close()


def test_forgotten_servos_are_collected_and_unregistered() -> None:
    gc.collect()
    before = callbacks.control_handlers()
    for _ in range(3):
        _bench()
    gc.collect()
    assert callbacks.control_handlers() == before


@pytest.mark.parametrize("bad", [math.nan, math.inf, -math.inf])
def test_non_finite_commands_are_refused(bad: float) -> None:
    _, servo = _bench()
    with pytest.raises(ValueError, match="theta"):
        servo.command_angle(bad)
    with pytest.raises(ValueError, match="us"):
        servo.command_pulse_us(bad)


@pytest.mark.parametrize(
    "field, value",
    [
        ("speed_deg_per_s", -1.0),
        ("deadband_us", -8.0),
        ("stall_torque", 0.0),
        ("tick_us", math.nan),
    ],
)
def test_invalid_params_name_the_field(field: str, value: float) -> None:
    with pytest.raises(ValueError, match=field):
        ServoParams().replace(**{field: value})


# --- the native control callback ------------------------------------------------------------
def test_the_native_callback_runs_exactly_the_servo_step_on_this_datas_clock() -> None:
    # The same bench twice, the same commands: one stepped by MuJoCo through the native
    # dispatcher, the other with callbacks suspended and the servo's step (servo_kernel.control,
    # its Python form) called by hand before each mj_step, at that data's time, on the
    # parameters in the model's numeric and the state in the data's userdata. They must agree
    # bit for bit: the dispatcher recognised the bench, found its parameters and state, read
    # the right clock and wrote the right ctrl entry, at every physics step.
    native_physics, native = _bench(0.1)
    manual_physics, manual = _bench(0.1)
    model, data = manual_physics.model, manual_physics.data
    actuator = model.actuator("servo").id
    params = model.numeric("ballbeam_servo").data
    state = data.userdata
    assert params[servo_kernel.MAGIC] == servo_kernel.SERVO_MAGIC
    assert state.size == servo_kernel.N_STATE
    step = servo_kernel.control.py_func
    for i in range(400):
        if i % 25 == 0:
            angle = (12.0 if i % 50 == 0 else -7.5) * DEG
            native.command_angle(angle)
            manual.command_angle(angle)
        native_physics.step()
        with callbacks.callbacks_suspended():
            if step(params, state, data.time):
                data.ctrl[actuator] = state[servo_kernel.CTRL]
            mujoco.mj_step(model, data)
    assert native.stats.pulses == manual.stats.pulses > 0
    assert np.array_equal(native_physics.data.qpos, data.qpos)
    assert np.array_equal(native_physics.data.ctrl, data.ctrl)


def test_a_data_without_a_servo_is_left_alone_by_the_callback() -> None:
    physics, servo = _bench()
    servo.command_angle(10 * DEG)
    # Another model with an actuator, and a bench whose servo was never attached: the
    # callback recognises neither as a bench with a servo.
    with callbacks.callbacks_suspended():
        other = mujoco.MjModel.from_xml_string(
            '<mujoco><worldbody><body><joint name="j"/><geom size="0.1"/></body></worldbody>'
            '<actuator><motor joint="j"/></actuator></mujoco>'
        )
    bare = BallBeamPhysics()  # the same MJCF, no ServoModel: its servo parameters are 0
    for model in (other, bare.model):
        stranger = mujoco.MjData(model)
        stranger.ctrl[:] = 0.123
        mujoco.mj_step(model, stranger, nstep=50)
        assert np.all(stranger.ctrl == 0.123)
        assert not np.any(stranger.userdata)
    physics.advance(0.1)  # meanwhile the bench with a servo moves
    assert physics.horn_angle() > 3 * DEG
