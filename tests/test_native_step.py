"""``mj_step`` called from compiled code (ballbeam_env.native_step) is ``mujoco.mj_step``."""

from __future__ import annotations

import mujoco
import numpy as np

from ballbeam_env import native_step
from ballbeam_env.env import BallBeamEnv


def test_the_compiled_call_steps_as_the_bindings_do() -> None:
    """Two copies of a bench driven alike, one by ``mujoco.mj_step``, one by the compiled
    call: the servo's callback runs in both (the same library), and every state bit agrees."""
    assert native_step.MJ_STEP != 0
    bindings, compiled = BallBeamEnv(), BallBeamEnv()
    bindings.reset(seed=2)
    compiled.reset(seed=2)
    values = np.concatenate([np.full(25, 0.8), np.random.default_rng(0).uniform(-1.0, 1.0, 15)])
    tilt = 0.0
    for value in values:
        bindings._begin_frame(float(value))
        compiled._begin_frame(float(value))
        mujoco.mj_step(bindings.model, bindings.data, nstep=bindings.frame_skip)
        native_step.physics(
            native_step.MJ_STEP,
            compiled.model._address,
            compiled.data._address,
            compiled.frame_skip,
        )
        assert compiled.data.time == bindings.data.time
        np.testing.assert_array_equal(compiled.data.qpos, bindings.data.qpos)
        np.testing.assert_array_equal(compiled.data.qvel, bindings.data.qvel)
        np.testing.assert_array_equal(compiled.data.userdata, bindings.data.userdata)
        tilt = max(tilt, compiled.physics.beam_angle())
    # The servo turned the beam toward the 16° command (0.28 rad): its callback ran; a frozen
    # servo would have passed the equalities above too.
    assert tilt > 0.2
    bindings.close()
    compiled.close()
