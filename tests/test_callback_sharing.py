"""The servo's control callback shares the process with other MuJoCo code (docs/env.md,
"Sharing the process with other MuJoCo code"): other models and their callbacks, copies of a
bench, read-outs that run mj_forward, many benches at once."""

from __future__ import annotations

import copy
import gc
import json
import math
import os
import pickle
import subprocess
import sys
import threading
import warnings

import gymnasium as gym
import mujoco
import numpy as np
import pytest
from mujoco import rollout

import ballbeam_env  # noqa: F401 (registers the envs)
from ballbeam_env import callbacks, servo_kernel
from ballbeam_env.physics import BallBeamPhysics
from ballbeam_env.servo import ServoModel, ServoParams

DEG = math.pi / 180.0
DROOP_DEG_PER_M = ServoParams().droop_deg_per_m


def _bench(**servo_changes: object) -> tuple[BallBeamPhysics, ServoModel]:
    physics = BallBeamPhysics()
    physics.place_ball(0.0)
    return physics, ServoModel(physics, ServoParams().replace(**servo_changes))


def _shaft_error_deg(physics: BallBeamPhysics, commanded_deg: float) -> float:
    """The output shaft's angle less its droop under the ball (4 °/m · x) and the command."""
    droop = DROOP_DEG_PER_M * physics.ball_position()
    return physics.horn_angle() / DEG - droop - commanded_deg


# --- another model and its callback in the same process ---------------------------------------
_SCENARIO = r"""
import ctypes, json, math, sys, warnings
import mujoco, numpy as np

mode = sys.argv[1]
m = mujoco.MjModel.from_xml_string(
    '<mujoco><option timestep="0.005"/><worldbody><body><joint name="hinge" axis="0 1 0"/>'
    '<geom type="capsule" fromto="0 0 0 0 0 -0.3" size="0.02" mass="0.5"/></body></worldbody>'
    '<actuator><motor joint="hinge" gear="1"/></actuator></mujoco>')
d = mujoco.MjData(m)
d.qpos[0] = 0.4
calls = {"mine": 0, "other": 0}

def user(model, data):  # a controller of the user's own: counts calls, writes ctrl
    if data is not d:
        calls["other"] += 1
        return
    calls["mine"] += 1
    data.ctrl[0] = -2.0 * data.qpos[0] - 0.3 * data.qvel[0] + 0.5 * math.sin(3.0 * data.time)

def user_native(model_at, data_at):  # the same, as a native function pointer
    if data_at != d._address:
        calls["other"] += 1
        return
    calls["mine"] += 1
    d.ctrl[0] = -2.0 * d.qpos[0] - 0.3 * d.qvel[0] + 0.5 * math.sin(3.0 * d.time)

callback = user
if mode == "native":
    callback = ctypes.CFUNCTYPE(None, ctypes.c_void_p, ctypes.c_void_p)(user_native)
record = []

def run_user(n):
    for _ in range(n):
        mujoco.mj_step(m, d)
        record.append(float(d.qpos[0]))

out = {"errors": [], "warnings": 0}
if mode == "alone":
    mujoco.set_mjcb_control(callback)
    run_user(10 + 2 * 20 * 10 + 2 * 10)
else:
    import gymnasium as gym
    import ballbeam_env
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        if mode != "after":  # installed before the envs are made, or after
            mujoco.set_mjcb_control(callback)
        envs = [gym.make("BallBeam-v0", obs_mode="state") for _ in range(2)]
        for env in envs:
            env.reset(seed=0)
        if mode == "after":
            mujoco.set_mjcb_control(callback)
        run_user(10)
        for commanded in (10.0, -10.0):
            for _ in range(20):  # 0.4 s: the servo settles, the ball stays on
                for sign, env in zip((1.0, -1.0), envs):
                    env.step(np.array([sign * commanded / 20.0], dtype=np.float32))
                run_user(10)
            for sign, env in zip((1.0, -1.0), envs):
                physics = env.unwrapped.physics
                droop = 4.0 * physics.ball_position()
                error = math.degrees(physics.horn_angle()) - droop - sign * commanded
                out["errors"].append(error)
        envs[0].close()
        out["slot_while_one_lives"] = mujoco.get_mjcb_control() is callback
        run_user(10)
        envs[1].close()
        run_user(10)
    out["warnings"] = sum(
        issubclass(w.category, RuntimeWarning) and "mujoco.set_mjcb_control" in str(w.message)
        for w in caught
    )
    out["live"] = ballbeam_env.callbacks.control_handlers()
out["slot_is_users"] = mujoco.get_mjcb_control() is callback
out["record"] = record
out["calls"] = calls
print(json.dumps(out))
"""


@pytest.fixture(scope="module")
def scenarios(tmp_path_factory: pytest.TempPathFactory) -> dict[str, dict]:
    """The user's model and callback in a process without ballbeam ("alone") and beside two
    envs, the callback installed before they are made (Python or native), or after."""
    modes = ("alone", "before", "after", "native")
    env = dict(os.environ)
    # A neutral folder: the checkout must not shadow the installed package.
    neutral = tmp_path_factory.mktemp("neutral")
    procs = {
        mode: subprocess.Popen(
            [sys.executable, "-c", _SCENARIO, mode],
            cwd=neutral,
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
            env=env,
        )
        for mode in modes
    }
    results = {}
    for mode, proc in procs.items():
        out, err = proc.communicate(timeout=600)
        assert proc.returncode == 0, err
        results[mode] = json.loads(out.strip().splitlines()[-1])
    return results


@pytest.mark.parametrize("mode", ["before", "after", "native"])
def test_a_users_model_and_callback_behave_as_without_ballbeam(
    scenarios: dict[str, dict], mode: str
) -> None:
    alone, shared = scenarios["alone"], scenarios[mode]
    # The user's pendulum: the same trajectory, bit for bit, and its callback called at every
    # one of its steps, never for a bench's data.
    assert len(shared["record"]) == len(alone["record"]) == 430
    assert shared["record"] == alone["record"]
    assert shared["calls"] == alone["calls"] == {"mine": 430, "other": 0}
    # Meanwhile both benches' servos reached ±10° (shaft less droop, within 1°).
    assert len(shared["errors"]) == 4
    assert max(abs(e) for e in shared["errors"]) < 1.0
    # The user's callback is back in the slot once the last env is closed, not before.
    assert shared["slot_is_users"] is True
    assert shared["slot_while_one_lives"] is False
    assert shared["live"] == 0
    # Replaced while envs lived: the next env.step said so, once.
    assert shared["warnings"] == (1 if mode == "after" else 0)


# --- the servo advances only with simulated time ----------------------------------------------
def _episode(
    touch: str | None, servo: str = "gs5515mg", steps: int = 120
) -> tuple[np.ndarray, np.ndarray]:
    env = gym.make(
        "BallBeam-v0",
        servo=servo,
        obs_mode="state",
        render_mode="rgb_array",
        width=64,
        height=48,
    )
    raw = env.unwrapped
    obs, _ = env.reset(seed=3)
    observations, thetas = [obs], [raw.physics.beam_angle()]
    for i in range(steps):
        if touch == "set_state":
            raw.set_state(raw.data.qpos.copy(), raw.data.qvel.copy())
        elif touch == "mj_forward":
            mujoco.mj_forward(raw.model, raw.data)
        elif touch == "mj_kinematics":
            mujoco.mj_kinematics(raw.model, raw.data)
        elif touch == "render":
            env.render()
        action = np.array([0.5 * math.sin(i / 7.0) + 0.3 * (i % 11 == 0)], dtype=np.float32)
        obs, _, terminated, truncated, _ = env.step(action)
        if touch is not None:  # and after the step, before the next command
            mujoco.mj_forward(raw.model, raw.data)
        observations.append(obs)
        thetas.append(raw.physics.beam_angle())
        if terminated or truncated:
            break
    env.close()
    assert len(thetas) > 60
    return np.array(observations), np.array(thetas)


@pytest.fixture(scope="module")
def untouched() -> dict[str, tuple[np.ndarray, np.ndarray]]:
    return {servo: _episode(None, servo) for servo in ("gs5515mg", "ideal")}


@pytest.mark.parametrize(
    "touch, servo",
    [
        ("set_state", "gs5515mg"),
        ("mj_forward", "gs5515mg"),
        ("mj_kinematics", "gs5515mg"),
        ("render", "gs5515mg"),
        ("set_state", "ideal"),  # no frame hold: a command acts at once
    ],
)
def test_read_outs_leave_the_trajectory_bit_identical(
    untouched: dict[str, tuple[np.ndarray, np.ndarray]], touch: str, servo: str
) -> None:
    observations, thetas = _episode(touch, servo)
    assert np.array_equal(observations, untouched[servo][0])
    assert np.array_equal(thetas, untouched[servo][1])
    assert np.ptp(untouched[servo][1]) > 5 * DEG  # the servo moved the beam


def test_forwards_at_the_same_time_step_the_servo_once() -> None:
    # Two benches slewing from the same command; one gets five mj_forward before each physics
    # step. The first call at a time takes that time's step (the one mj_step would take), the
    # others do nothing: the two stay bit-identical.
    plain, touched = _bench(), _bench()
    for _, servo in (plain, touched):
        servo.command_angle(12 * DEG)
    model, data = touched[0].model, touched[0].data
    for _ in range(150):
        mujoco.mj_forward(model, data)
        after_first = data.userdata.copy()
        for _ in range(4):
            mujoco.mj_forward(model, data)
        assert np.array_equal(data.userdata, after_first, equal_nan=True)
        touched[0].step()
        plain[0].step()
    assert np.array_equal(plain[0].data.qpos, data.qpos)
    assert np.array_equal(plain[0].data.userdata, data.userdata, equal_nan=True)
    assert abs(_shaft_error_deg(plain[0], 12.0)) < 1.0


# --- many benches; close ------------------------------------------------------------------------
def test_1024_alive_100_closed_the_next_make_works() -> None:
    gc.collect()
    before = callbacks.control_handlers()
    benches = [_bench() for _ in range(1024)]
    assert callbacks.control_handlers() == before + 1024
    for _, servo in benches[:100]:
        servo.close()
    assert callbacks.control_handlers() == before + 924  # at once, without gc
    # A closed bench is left alone by the callback: its ctrl stays where it was.
    closed = benches[0][0]
    closed.data.ctrl[0] = 0.123
    closed.step(20)
    assert closed.data.ctrl[0] == 0.123
    env = gym.make("BallBeam-v0", obs_mode="state")
    env.reset(seed=0)
    for _ in range(20):
        env.step(np.array([0.5], dtype=np.float32))
    assert abs(_shaft_error_deg(env.unwrapped.physics, 10.0)) < 1.0
    env.close()
    # The live benches' servos still work.
    physics, servo = benches[-1]
    servo.command_angle(-10 * DEG)
    physics.advance(0.4)
    assert abs(_shaft_error_deg(physics, -10.0)) < 1.0
    for _, servo in benches:
        servo.close()
    assert callbacks.control_handlers() == before


def test_close_is_final_and_idempotent() -> None:
    physics, servo = _bench()
    live = callbacks.control_handlers()
    servo.close()
    servo.close()
    assert callbacks.control_handlers() == live - 1
    servo.set_params(ServoParams())  # does not switch it back on
    assert physics.model.numeric("ballbeam_servo").data[servo_kernel.MAGIC] == (
        servo_kernel.BENCH_MAGIC
    )


# --- copies -------------------------------------------------------------------------------------
@pytest.mark.parametrize(
    "how", ["deepcopy_physics", "pickle_physics", "deepcopy_servo", "pickle_servo"]
)
def test_a_copy_of_the_bench_has_a_working_servo_of_its_own(how: str) -> None:
    physics, servo = _bench()
    servo.command_angle(10 * DEG)
    physics.advance(0.4)
    live = callbacks.control_handlers()
    if how.endswith("physics"):
        duplicate = (
            copy.deepcopy(physics)
            if how.startswith("deep")
            else pickle.loads(pickle.dumps(physics))
        )
        twin_physics, twin = duplicate, duplicate.servo
    else:
        twin = copy.deepcopy(servo) if how.startswith("deep") else pickle.loads(pickle.dumps(servo))
        twin_physics = twin.physics
    assert isinstance(twin, ServoModel) and twin.physics is twin_physics
    assert twin_physics is not physics and twin_physics.servo is twin
    assert twin_physics.model is twin_physics.data.model
    assert callbacks.control_handlers() == live + 1
    # The copy carries the state: the same pending pulse, then its own commands.
    assert twin.setpoint_us == servo.setpoint_us
    twin.command_angle(-10 * DEG)
    twin_physics.advance(0.4)
    physics.advance(0.4)
    assert abs(_shaft_error_deg(twin_physics, -10.0)) < 1.0
    assert abs(_shaft_error_deg(physics, 10.0)) < 1.0
    # The read-outs are views of the copy's own data.
    assert twin_physics.beam_angle() == float(twin_physics.data.qpos[twin_physics._beam_qpos])
    twin.close()
    assert callbacks.control_handlers() == live


def test_a_physics_whose_servo_cannot_be_copied_refuses_to_be_copied() -> None:
    env = gym.make("BallBeamQuanser-v0")  # the SRV02 holds a view of the data's ctrl
    physics = env.unwrapped.physics
    with pytest.raises(TypeError, match="SRV02Model"):
        copy.deepcopy(physics)
    with pytest.raises(TypeError, match="SRV02Model"):
        pickle.dumps(physics)
    env.close()


@pytest.mark.parametrize("how", ["copy", "deepcopy", "pickle", "mj_copyData"])
def test_stepping_a_copy_of_the_data_runs_the_servo(how: str) -> None:
    physics, servo = _bench()
    servo.command_angle(10 * DEG)
    physics.advance(0.01)  # commanded, not read yet: the copy must carry the pending pulse
    if how == "copy":
        data, model = copy.copy(physics.data), physics.model
    elif how == "deepcopy":
        data = copy.deepcopy(physics.data)
        model = data.model
    elif how == "pickle":
        data = pickle.loads(pickle.dumps(physics.data))
        model = data.model
    else:
        model = physics.model
        data = mujoco.MjData(model)
        mujoco.mj_copyData(data, model, physics.data)
    mujoco.mj_step(model, data, nstep=200)
    physics.advance(0.4)
    droop = DROOP_DEG_PER_M * physics.ball_position()
    # The copy did exactly what the bench did.
    assert np.array_equal(data.qpos, physics.data.qpos)
    assert physics.horn_angle() / DEG - droop == pytest.approx(10.0, abs=1.0)


def test_mujoco_rollout_threads_carry_the_servo() -> None:
    physics, servo = _bench()
    servo.command_angle(10 * DEG)
    physics.advance(0.01)
    spec = mujoco.mjtState.mjSTATE_FULLPHYSICS
    start = np.empty(mujoco.mj_stateSize(physics.model, spec))
    mujoco.mj_getState(physics.model, physics.data, start, spec)
    warmstart = physics.data.qacc_warmstart[None, :].copy()
    # Two rollouts at once, each on its own copy of the data, from two threads (rollout
    # releases the GIL). One rollout call per data: within one call rollout may hand two
    # initial states to the same data, whose userdata then goes on from the first (docs/env.md).
    results: dict[int, np.ndarray] = {}

    def run(i: int) -> None:
        states, _ = rollout.rollout(
            physics.model,
            [copy.copy(physics.data)],
            start[None, :],
            nstep=200,
            initial_warmstart=warmstart,
        )
        results[i] = states[0, -1]

    threads = [threading.Thread(target=run, args=(i,)) for i in range(2)]
    for thread in threads:
        thread.start()
    for thread in threads:
        thread.join(timeout=120)
    physics.advance(0.4)
    final = np.empty_like(start)
    mujoco.mj_getState(physics.model, physics.data, final, spec)
    # Each thread's copy ran the servo exactly as the bench did.
    assert sorted(results) == [0, 1]
    assert np.array_equal(results[0], final)
    assert np.array_equal(results[1], final)
    assert abs(_shaft_error_deg(physics, 10.0)) < 1.0


def test_reset_data_gives_a_servo_at_level_not_none() -> None:
    physics, servo = _bench()
    servo.command_angle(10 * DEG)
    physics.advance(0.4)
    mujoco.mj_resetData(physics.model, physics.data)  # zeroes userdata
    assert not np.any(physics.data.userdata)
    physics.place_ball(0.0)
    physics.advance(0.4)
    assert physics.gear_play() != 0.0  # the model's defaults: beam and play free
    # The callback set the servo up at level from the model's parameters ...
    assert physics.data.userdata[servo_kernel.READY] == servo_kernel.SERVO_MAGIC
    assert servo.setpoint_us == ServoParams().level_pulse_us
    assert abs(_shaft_error_deg(physics, 0.0)) < 1.0
    # ... and it follows commands.
    servo.command_angle(-10 * DEG)
    physics.advance(0.4)
    assert abs(_shaft_error_deg(physics, -10.0)) < 1.0


# --- the slot -----------------------------------------------------------------------------------
def test_a_cleared_or_replaced_callback_is_put_back_with_one_warning(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    monkeypatch.setattr(callbacks._slot, "warned", False)
    env = gym.make("BallBeam-v0", obs_mode="state")
    env.reset(seed=0)
    calls = []

    def user(model: mujoco.MjModel, data: mujoco.MjData) -> None:
        calls.append(data.time)

    mujoco.set_mjcb_control(None)
    with pytest.warns(RuntimeWarning, match=r"mujoco\.set_mjcb_control"):
        env.step(np.array([0.5], dtype=np.float32))
    mujoco.set_mjcb_control(user)
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # once: no second warning
        for _ in range(19):
            env.step(np.array([0.5], dtype=np.float32))
    assert abs(_shaft_error_deg(env.unwrapped.physics, 10.0)) < 1.0
    assert calls == []  # the bench's data is the dispatcher's
    with callbacks.callbacks_suspended():  # a Python callback makes a compile fail
        other = mujoco.MjModel.from_xml_string("<mujoco/>")
    mujoco.mj_step(other, mujoco.MjData(other), nstep=3)
    assert len(calls) == 3  # chained for another model
    env.close()
    mujoco.set_mjcb_control(None)


def test_the_python_dispatcher_steps_the_servo_exactly_as_the_native_one(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    def run() -> np.ndarray:
        physics, servo = _bench()
        qpos = []
        for i in range(300):
            if i % 20 == 0:
                servo.command_angle((8.0 if i % 40 else -6.0) * DEG)
            physics.step()
            qpos.append(physics.data.qpos.copy())
        servo.close()
        return np.array(qpos)

    keep = _bench()  # a servo alive throughout: the slot stays the dispatcher's
    native = run()
    monkeypatch.setattr(callbacks._slot, "warned", True)
    mujoco.set_mjcb_control(lambda m, d: None)  # a Python callback: chained from Python
    callbacks.check_installed()
    assert mujoco.get_mjcb_control() is callbacks._python_dispatch
    python = run()
    mujoco.set_mjcb_control(None)
    callbacks.check_installed()
    assert mujoco.get_mjcb_control() is not callbacks._python_dispatch
    assert np.array_equal(native, python)
    keep[1].close()


def test_callbacks_suspended_still_suspends_the_servo() -> None:
    physics, servo = _bench()
    servo.command_angle(10 * DEG)
    installed = mujoco.get_mjcb_control()
    assert installed is not None
    with callbacks.callbacks_suspended():
        assert mujoco.get_mjcb_control() is None
        physics.advance(0.1)
        assert physics.data.ctrl[0] == 0.0  # the servo did not run
        model = mujoco.MjModel.from_xml_path(ballbeam_env.physics.asset_path("scene.xml"))
    assert model.nuserdata == servo_kernel.N_STATE
    assert mujoco.get_mjcb_control() is installed
    physics.advance(0.4)
    assert abs(_shaft_error_deg(physics, 10.0)) < 1.0


def test_reset_puts_a_cleared_callback_back_before_its_first_frame(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    monkeypatch.setattr(callbacks._slot, "warned", False)
    env = gym.make("BallBeam-v0", obs_mode="state")
    reference = gym.make("BallBeam-v0", obs_mode="state")
    first, _ = reference.reset(seed=4)
    mujoco.set_mjcb_control(None)
    with pytest.warns(RuntimeWarning, match=r"mujoco\.set_mjcb_control"):
        obs, _ = env.reset(seed=4)
    assert np.array_equal(obs, first)  # the first frame ran with the servo
    for _ in range(20):
        env.step(np.array([-0.5], dtype=np.float32))
    assert abs(_shaft_error_deg(env.unwrapped.physics, -10.0)) < 1.0
    env.close()
    reference.close()
