"""The compiled frame of :class:`~ballbeam_env.env.BallBeamEnv` (the UFPA bench's servo and
beam): the views and constants :mod:`ballbeam_env.frame_kernel` needs, bound once per env."""

from __future__ import annotations

import math
from typing import Any

import mujoco
import numpy as np

from ballbeam_env import frame_kernel as fk
from ballbeam_env import frame_table as ft
from ballbeam_env.native_step import MJ_STEP
from ballbeam_env.physics import _BELOW_SEAT_TOLERANCE
from ballbeam_env.rewards import tolerance
from ballbeam_env.servo import ServoModel

__all__ = ["TERMINATIONS", "CompiledFrame", "begun", "complete_windows"]

TERMINATIONS = {
    fk.ENDED_LEFT_BEAM: "ball_left_beam",
    fk.ENDED_LEFT_TRAVEL: "ball_left_sensed_travel",
}
"""``info["termination"]`` for each of the frame kernel's termination codes."""

_VALUE_AT_MARGIN = tolerance.__defaults__[0]  # type: ignore[index]
"""``rewards.tolerance``'s value at the margin, as ``rewards.reward`` uses it (its default)."""
_MODES = {"sensor": fk.OBS_SENSOR, "state": fk.OBS_STATE, "adc": fk.OBS_ADC}


class CompiledFrame:
    """One compiled call before and one after the frame's physics of ``env``."""

    def __init__(self, env: Any) -> None:
        physics, servo = env.physics, env.servo
        data = physics.data
        self._env = env
        self._data = data
        self._warnings = physics._warning_counts  # noqa: SLF001
        self._geo = fk.geometry(physics, servo._actuator, _BELOW_SEAT_TOLERANCE)  # noqa: SLF001
        self._servo = (
            data.qpos,
            data.qvel,
            data.xfrc_applied,
            data.eq_active,
            data.ctrl,
            servo._state,  # noqa: SLF001 - the servo's state in userdata
            servo._params,  # noqa: SLF001 - its parameters in the model's numeric
            self._geo,
        )
        """frame_kernel.before_frame's first arguments."""
        self._pair: tuple = ()
        self._pair_of: tuple = (None, None)
        self._body_mass = physics.model.body_mass
        self._command_of: object = None
        self._command = np.zeros(5)
        self._sharp = env.sensor_kind != "ideal"
        self._mode = _MODES[env.obs_mode]
        self._obs_shape = env.observation_space.shape
        self._weights_of: object = None
        self._weights = np.zeros(7)
        # step(): the bench's address row (frame_table), its physics and the kernel's values.
        self._ptr = np.zeros(len(ft.PTR_FIELDS), np.int64)
        self._dims = np.zeros(len(ft.DIM_FIELDS), np.int64)
        ft.fill_data(self._ptr, self._dims, self._servo, self._body_mass, self._warnings)
        self._addresses = (physics.model._address, data._address)  # noqa: SLF001
        self._out = np.zeros(fk.N_OUT)
        self._opt = physics.model.opt
        self._timestep = float(self._opt.timestep)  # read again when a frame ends elsewhere
        self.whole = self._sharp and MJ_STEP != 0
        """:meth:`step` applies: the Sharp pair, and MuJoCo's library found."""

    @staticmethod
    def applies(env: Any) -> bool:
        """The bench has the GS-5515MG's servo model (flawed or ideal), no linkage, and samples
        at the start of the frame (the UFPA bench)."""
        return (
            type(env.servo) is ServoModel and env.physics.linkage is None and env._sense_first  # noqa: SLF001
        )

    def servo_command(self) -> np.ndarray:
        """The servo's command parameters in ``frame_kernel.before_frame``'s layout."""
        params = self._env.servo.params
        if params is not self._command_of:  # set_params (randomisation) gives a new object
            self._command[:] = (
                params.us_per_deg,
                params.tick_us,
                float(bool(params.pulse_resolution)),
                params.level_pulse_us,
                float(bool(params.frame_hold)),
            )
            self._command_of = params
        return self._command

    def reward_vector(self) -> np.ndarray:
        """The env's reward weights in ``frame_kernel``'s layout (``RW_*``)."""
        weights = self._env.reward_weights
        if weights is not self._weights_of:
            self._weights[:] = (
                weights.tracking,
                weights.tilt,
                weights.smooth,
                weights.tracking_bound,
                weights.tracking_margin,
                _VALUE_AT_MARGIN,
                2.0,  # the square (frame_kernel.RW_SQUARE)
            )
            self._weights_of = weights
        return self._weights

    def before(self, value: float) -> float:
        """Command the servo with the checked action ``value`` and set the rolling resistance;
        the ball's x for the sensors, m (clamped to the end stops)."""
        env = self._env
        return fk.before_frame(
            *self._servo,
            self._data.time,
            value * env.command_limit,
            self.servo_command(),
            self._body_mass,
            env.rolling_resistance,
        )

    def begin(self, value: float) -> np.ndarray | float:
        """:meth:`before`, then what the sensors give at the frame's start (``env._sample_at``):
        the Sharp pair's windows in one compiled call with it."""
        env = self._env
        if not self._sharp:
            return env._sample_at(self.before(value))  # noqa: SLF001
        pair = self._current_pair()
        windows = self._window_buffer()
        now = self._data.time
        x, n_hist, sensor, k = fk.begin_frame(
            self._servo,
            now,
            value * env.command_limit,
            self.servo_command(),
            self._body_mass,
            env.rolling_resistance,
            windows,
            self._pair,
            pair._n_hist,  # noqa: SLF001
            pair._last_t,  # noqa: SLF001
        )
        complete_windows(pair, now, x, n_hist, sensor, k, windows)
        return windows

    def _current_pair(self) -> Any:
        """The env's Sharp pair, its arrays of this episode known to :meth:`begin` (a tuple) and
        :meth:`step` (the address row): a reset or a grown history gives new ones."""
        pair = self._env.sensors
        if pair._held is not self._pair_of[0] or pair._hist_t is not self._pair_of[1]:  # noqa: SLF001
            self._pair = _pair_arrays(pair)
            ft.fill_pair(self._ptr, self._dims, pair)
            self._pair_of = (pair._held, pair._hist_t)  # noqa: SLF001
        return pair

    def _window_buffer(self) -> np.ndarray:
        """Where the frame's windows go: they are read within the step, so one buffer serves
        every step, except where they are the observation itself (``obs_mode="adc"``), which
        must be a fresh array."""
        buffer = self._env._windows  # noqa: SLF001
        return np.empty(buffer.shape, np.uint8) if self._mode == fk.OBS_ADC else buffer

    def step(self, value: float, last_action: float) -> tuple[np.ndarray, float, float, list]:
        """The whole frame (where :attr:`whole`): :meth:`begin`, the physics and :meth:`end` in
        one compiled call (``frame_kernel.step_frame``); ``(obs, t, x_ref, values)`` with ``t``
        the time at the frame's end, ``x_ref`` the reference then and ``values``
        ``frame_kernel.end_frame``'s (as floats).

        The reference is evaluated before the physics, at the frame's end time: the data's time
        plus ``frame_skip`` timesteps, added one by one as ``mj_step`` adds them. The data's
        time is read back after it: where it differs (a warning reset the data, or the model's
        timestep was changed), the reference is evaluated again at the data's own time and the
        frame's end redone. A reference that raises does so before the frame is simulated (the
        Python path raises after it).

        MuJoCo is called outside its bindings' error handling (``native_step``): a MuJoCo
        *error* in the frame's physics (not a warning: an invalid model option, say) ends the
        process instead of raising ``mujoco.FatalError``.
        """
        env, data = self._env, self._data
        now = data.time
        t, dt = now, self._timestep
        for _ in range(env.frame_skip):
            t += dt
        x_ref = env.reference(t)
        pair = self._current_pair()
        windows = self._window_buffer()
        obs = windows if self._mode == fk.OBS_ADC else np.empty(self._obs_shape, np.float32)
        out = self._out
        fk.step_frame(
            self._ptr,
            self._dims,
            self._geo,
            self.servo_command(),
            self.reward_vector(),
            windows,
            obs,
            out,
            (MJ_STEP, *self._addresses, env.frame_skip),
            self._mode,
            now,
            value * env.command_limit,
            env.rolling_resistance,
            pair._n_hist,  # noqa: SLF001
            pair._last_t,  # noqa: SLF001
            x_ref,
            value,
            last_action,
        )
        values = out.tolist()
        if values[fk.OUT_STEPPED]:  # the common case: the history's new length recorded
            pair._n_hist, pair._last_t = int(values[fk.OUT_N_HIST]), now  # noqa: SLF001
            ended = values[fk.OUT_END :]
        else:  # the windows need the pair's own code; then the physics and the end
            complete_windows(pair, now, *begun(values), windows)
            mujoco.mj_step(env.model, data, nstep=env.frame_skip)
            obs, ended = self.end(windows, x_ref, value, last_action)
        if data.time != t:  # a warning reset the data, or the timestep changed
            self._timestep = float(self._opt.timestep)
            t = float(data.time)
            x_ref = env.reference(t)
            obs, ended = self.end(windows, x_ref, value, last_action)
        return obs, t, x_ref, ended

    def end(
        self, raw: np.ndarray | float, x_ref: float, value: float, last_action: float
    ) -> tuple[np.ndarray, tuple]:
        """(observation, ``frame_kernel.end_frame``'s values) after the frame's physics, for the
        sensors' ``raw`` (from :meth:`begin`)."""
        env = self._env
        if isinstance(raw, np.ndarray):
            windows, ideal_x = raw, math.nan
        else:
            windows, ideal_x = env._windows, float(raw)  # noqa: SLF001
        obs = raw if self._mode == fk.OBS_ADC else np.empty(self._obs_shape, np.float32)
        return obs, fk.end_frame(
            self._servo[0],
            self._servo[1],
            self._warnings,
            self._geo,
            windows,
            env.sensors.range_lut,
            ideal_x,
            self.reward_vector(),
            obs,
            self._mode,
            x_ref,
            value,
            last_action,
        )


def begun(values: list[float]) -> tuple[float, int, int, int]:
    """``frame_kernel.begin_frame``'s (x, n_hist, sensor, k) from ``step_frame``'s ``out`` (as
    floats)."""
    return (
        values[fk.OUT_X],
        int(values[fk.OUT_N_HIST]),
        int(values[fk.OUT_SENSOR]),
        int(values[fk.OUT_K]),
    )


def complete_windows(
    pair: Any, now: float, x: float, n_hist: int, sensor: int, k: int, windows: np.ndarray
) -> None:
    """After ``frame_kernel.begin_frame`` (its ``x, n_hist, sensor, k`` at time ``now``): the
    pair's history length and clock recorded, and what the kernel left to the pair's own code
    done: the position recorded and the windows filled (``n_hist`` −1), or a sensor's next
    block of random draws and the rest of the windows (``sensor`` ≥ 0)."""
    if n_hist < 0:  # not _adc_windows_into's common case: its own path
        pair._adc_windows_into(now, x, windows)  # noqa: SLF001
        return
    pair._n_hist, pair._last_t = n_hist, now  # noqa: SLF001
    if sensor >= 0:
        pair._draws(sensor, k)  # noqa: SLF001
        pair._fill(windows.reshape(-1), now, pair._runs)  # noqa: SLF001


def _pair_arrays(pair: Any) -> tuple:
    """``frame_kernel.begin_frame``'s ``pair``: the arrays of a SensorPair's episode."""
    return (
        pair._runs,  # noqa: SLF001 - the pair's history, held outputs and draws (its _fill's)
        pair._kernel_params,  # noqa: SLF001
        pair._knots,  # noqa: SLF001
        pair._hist_t,  # noqa: SLF001
        pair._hist_x,  # noqa: SLF001
        pair._held,  # noqa: SLF001
        pair._draw_base,  # noqa: SLF001
        pair._draw_normals,  # noqa: SLF001
        pair._draw_heights,  # noqa: SLF001
    )
