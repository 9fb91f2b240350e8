"""The observation side of :class:`~ballbeam_env.env.BallBeamEnv`: what the sensors give at a
sample (ADC windows, the BB01's DAQ codes, or the true values when ideal) and the observation
and ``info`` readings built from it, for each ``obs_mode``."""

from __future__ import annotations

from typing import Any

import numpy as np

from ballbeam_env.sensor_kernel import STATUS_NAMES, read_windows

__all__ = ["Observations"]


class Observations:
    """Mixed into :class:`~ballbeam_env.env.BallBeamEnv` (uses its physics, servo, sensors,
    ``obs_mode``, ``sensor_kind`` and the bench's flags)."""

    physics: Any
    servo: Any
    sensors: Any
    obs_mode: str
    sensor_kind: str
    observation_space: Any
    _track: bool
    _windows: np.ndarray
    _x_ref: float

    # --- observation ---------------------------------------------------------------------------
    def _sample(self) -> np.ndarray | float | tuple[float, float]:
        """The sensors at the start of the frame: ADC windows, or the true x when ideal.

        The BB01's track: the DAQ's (code, encoder count), or the true (x, θ) when ideal.
        """
        physics = self.physics
        x = physics.ball_position()
        limit = physics.params.end_stop_x
        return self._sample_at(min(max(x, -limit), limit))  # pressed into a face: touching it

    def _sample_at(self, x: float) -> np.ndarray | float | tuple[float, float]:
        """:meth:`_sample` with the ball's x (clamped) given."""
        physics = self.physics
        if self._track:
            counts = self.servo.encoder_counts()
            if self.sensor_kind != "ideal":
                return np.array([self.sensors.code(x), counts], dtype=np.int32)
            if self.obs_mode == "adc":
                return np.array([self.sensors.ideal_code(x), counts], dtype=np.int32)
            return (x, physics.horn_angle())
        if self.sensor_kind == "ideal":
            if self.obs_mode == "adc":
                return self.sensors.ideal_windows(x)
            return x
        # The windows are read within this step (mode filter): one buffer serves every step,
        # except where they are the observation itself, which must be a fresh array.
        if self.obs_mode == "adc":
            return self.sensors.adc_windows(physics.time, x)
        return self.sensors._adc_windows_into(physics.time, x, self._windows)  # noqa: SLF001

    def _observe(
        self,
        raw: np.ndarray | float | tuple[float, float],
        last_action: float = 0.0,
    ) -> tuple[np.ndarray, dict]:
        """The observation and the readings for ``info``."""
        physics = self.physics
        x_ref = self._x_ref
        if self._track:
            if isinstance(raw, tuple):
                x_track, theta_encoder = raw
            else:
                x_track = self.sensors.position(int(raw[0]))
                theta_encoder = int(raw[1]) * self.servo.params.encoder_resolution
            readings = {"x_track": float(x_track), "theta_encoder": float(theta_encoder)}
            if self.obs_mode == "sensor":
                values = [readings["x_track"], readings["theta_encoder"], x_ref, last_action]
                return np.array(values, dtype=np.float32), readings
        elif self.sensor_kind == "ideal" and not isinstance(raw, np.ndarray):
            left_mm, right_mm = self.sensors.distances_mm(raw)
            readings = {
                "range_left": left_mm * 1e-3,
                "range_right": right_mm * 1e-3,
                "x_fused": float(raw),
                "reading_valid": 1.0,
            }
        else:
            # The firmware's mode filter, calibration, validity and fusion in one compiled call
            # (sensor_kernel; the same as the sensors module's functions, tested).
            left_mm, right_mm, status, x_fused = read_windows(raw, self.sensors.range_lut)
            readings = {
                "range_left": left_mm * 1e-3,
                "range_right": right_mm * 1e-3,
                "x_fused": x_fused,
                "reading_valid": 1.0 if status == 0 else 0.0,
            }
            if status:  # say why, as the firmware's validity logic sees it
                readings["reading_status"] = STATUS_NAMES[status]
        if self.obs_mode == "adc":
            obs = np.asarray(raw, dtype=self.observation_space.dtype)
        elif self.obs_mode == "state":
            state = (
                physics.ball_position(),
                physics.ball_velocity(),
                physics.beam_angle(),
                physics.beam_rate(),
            )
            obs = np.array([*state, x_ref], dtype=np.float32)
        else:
            obs = np.array(
                [
                    readings["range_left"],
                    readings["range_right"],
                    readings["x_fused"],
                    readings["reading_valid"],
                    x_ref,
                    last_action,
                ],
                dtype=np.float32,
            )
        return obs, readings
