"""The end of a ``BallBeamEnv`` step: the info, the reward's terms and the episode's end, from
the Python frame's values or from the compiled frame's (``frame_kernel.end_frame``, one call;
``ballbeam_env.vector`` batches it and hands each bench its row).

A mixin of :class:`ballbeam_env.env.BallBeamEnv`: it reads the env's state (``physics``,
``reference``, ``command_limit``, ``sensor_kind``, ``render_mode`` …) and sets the state the
next step needs (``_last_action``, ``_theta_cmd``, ``_x_ref``).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from ballbeam_env.env_frame import TERMINATIONS
from ballbeam_env.frame_kernel import ENDED_LEFT_BEAM, ENDED_LEFT_TRAVEL
from ballbeam_env.sensor_kernel import STATUS_NAMES

__all__ = ["StepResults"]


class StepResults:
    """The step's result (see the module docstring); attributes are the env's."""

    physics: Any
    data: Any
    reference: Any
    command_limit: float
    sensor_kind: str
    render_mode: str | None
    _compiled: Any
    _obs_raw: Any
    _x_ref: float
    _last_action: float
    _theta_cmd: float
    _action_clipped: Any

    def _end_compiled_frame(
        self, value: float
    ) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        """:meth:`_end_frame` of the compiled frame (the UFPA bench, no linkage, sampled at the
        frame's start): the read-outs, reading, observation, reward and termination in one
        compiled call (``CompiledFrame.end``); the same values and the same info, key for key."""
        raw, self._obs_raw = self._obs_raw, None
        t = float(self.data.time)
        x_ref = self._x_ref = self.reference(t)
        obs, out = self._compiled.end(raw, x_ref, value, self._last_action)  # type: ignore[union-attr]
        return self._compiled_result(obs, t, x_ref, value, out)

    def _compiled_result(
        self, obs: np.ndarray, t: float, x_ref: float, value: float, out: Sequence[Any]
    ) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        """The step's result from ``frame_kernel.end_frame``'s values ``out`` (its tuple, or a
        row of them as floats: ``ballbeam_env.vector`` batches the kernel): the env's state for
        the next step, the info, the episode's end."""
        x, theta, range_left, range_right, x_fused, valid, status = out[:7]
        tracking, tilt, smooth, total, ended, warned = out[7:]
        self._last_action = value
        theta_cmd = self._theta_cmd = value * self.command_limit
        # The readings (range_left ... reading_status) as _observe gives them; _last_readings
        # is only read by a reset's info, which makes its own.
        info: dict[str, Any] = {
            "t": t,
            "x": x,
            "x_ref": x_ref,
            "theta": theta,
            "theta_cmd": theta_cmd,
            "action_clipped": self._action_clipped,
            "range_left": range_left,
            "range_right": range_right,
            "x_fused": x_fused,
            "reading_valid": valid,
        }
        if status:  # say why, as the firmware's validity logic sees it
            info["reading_status"] = STATUS_NAMES[int(status)]
        if self.sensor_kind != "ideal":
            self._add_sensor_faults(info)
        info["reward_tracking"] = tracking
        info["reward_tilt"] = tilt
        info["reward_smooth"] = smooth
        terminated = bool(ended)
        if terminated:
            info["termination"] = TERMINATIONS[ended]
        truncated = self._truncation(info, warned)
        if self.render_mode == "human":
            self.render()
        return obs, total, terminated, truncated, info

    def _episode_end(
        self, info: dict[str, Any], x: float, on_beam: bool, warned: bool
    ) -> tuple[bool, bool]:
        """(terminated, truncated), saying why in ``info``."""
        terminated = False
        if not on_beam:
            terminated, info["termination"] = True, TERMINATIONS[ENDED_LEFT_BEAM]
        elif abs(x) > self.physics.params.sensed_travel:
            terminated, info["termination"] = True, TERMINATIONS[ENDED_LEFT_TRAVEL]
        return terminated, self._truncation(info, warned)

    def _truncation(self, info: dict[str, Any], warned: bool) -> bool:
        """Whether MuJoCo's warnings truncate the episode, saying so in ``info``."""
        if warned:
            info["truncation"] = "physics_warning"
            info["physics_warnings"] = self.physics.warnings()
        return bool(warned)
