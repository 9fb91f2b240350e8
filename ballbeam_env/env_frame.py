"""The compiled frame of :class:`~ballbeam_env.env.BallBeamEnv` (the UFPA bench's servo and
beam): the views and constants :mod:`ballbeam_env.frame_kernel` needs, bound once per env."""

from __future__ import annotations

from typing import Any

import numpy as np

from ballbeam_env.frame_kernel import after_frame, before_frame, geometry
from ballbeam_env.physics import _BELOW_SEAT_TOLERANCE
from ballbeam_env.servo import ServoModel

__all__ = ["CompiledFrame"]


class CompiledFrame:
    """One compiled call before and one after the frame's physics of ``env``."""

    def __init__(self, env: Any) -> None:
        physics, servo = env.physics, env.servo
        data = physics.data
        self._env = env
        self._data = data
        self._before = (
            data.qpos,
            data.qvel,
            data.xfrc_applied,
            data.eq_active,
            data.ctrl,
            servo._state,  # noqa: SLF001 - the servo's state in userdata
            servo._params,  # noqa: SLF001 - its parameters in the model's numeric
        )
        self._warnings = physics._warning_counts  # noqa: SLF001
        self._geo = geometry(physics, servo._actuator, _BELOW_SEAT_TOLERANCE)  # noqa: SLF001
        self._body_mass = physics.model.body_mass
        self._command_of: object = None
        self._command = np.zeros(5)

    @staticmethod
    def applies(env: Any) -> bool:
        """The bench has the GS-5515MG's servo model (flawed or ideal), no linkage, and samples
        at the start of the frame (the UFPA bench)."""
        return (
            type(env.servo) is ServoModel and env.physics.linkage is None and env._sense_first  # noqa: SLF001
        )

    def before(self, value: float) -> float:
        """Command the servo with the checked action ``value`` and set the rolling resistance;
        the ball's x for the sensors, m (clamped to the end stops)."""
        env = self._env
        params = env.servo.params
        if params is not self._command_of:  # set_params (randomisation) gives a new object
            self._command[:] = (
                params.us_per_deg,
                params.tick_us,
                float(bool(params.pulse_resolution)),
                params.level_pulse_us,
                float(bool(params.frame_hold)),
            )
            self._command_of = params
        qpos, qvel, xfrc, eq_active, ctrl, state, servo_params = self._before
        return before_frame(
            qpos,
            qvel,
            xfrc,
            eq_active,
            ctrl,
            state,
            servo_params,
            self._geo,
            self._data.time,
            value * env.command_limit,
            self._command,
            self._body_mass,
            env.rolling_resistance,
        )

    def after(self) -> tuple[float, float, float, float, bool, bool]:
        """(x, ẋ, θ, θ̇, ball on the beam, any MuJoCo warning) after the frame's physics."""
        qpos, qvel = self._before[0], self._before[1]
        return after_frame(qpos, qvel, self._warnings, self._geo)
