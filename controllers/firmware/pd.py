"""The ``"pd"`` controller: the firmware's PD driving ``BallBeam-v0``."""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np

from controllers.base import Controller, register_controller
from controllers.firmware.loop import FirmwareLoop
from controllers.firmware.params import PD_TUNABLES, FirmwareParams

__all__ = ["PDController"]


class PDController(Controller):
    """The firmware's PD + estimator + predictor driving ``BallBeam-v0``.

    The firmware's algorithm, following the environment's ``x_ref`` (``info["x_ref"]``)
    instead of its own reference generator, and engaged from the first step: on the bench a
    person holds the ball until the 50-cycle validity wait ends; here the wait is one cycle
    (``valid_limit = 1``), so an invalid reading drops control for that cycle only, as the
    firmware's validity logic would, and it returns at the next valid one.

    - ``obs_mode="adc"``: the whole firmware loop (:class:`FirmwareLoop`) on the raw windows,
      with the calibration table of the environment's sensor pair (``sensors.range_lut``: a
      randomised bench is recalibrated unless ``Randomization.recalibrate_sensors`` is off).
    - ``obs_mode="sensor"``: the environment already ran the mode filter, the mapping, the
      validity logic and the handover with the same code (:mod:`ballbeam_env.sensors`), so the
      controller starts at the position reading (``x_fused``, ``reading_valid``) with
      :class:`PDPredictor`.
    - ``obs_mode="state"``: :class:`PDPredictor` on the true position (no sensor stages).

    The pulse maps back to the action: θ_cmd = servoOut / (20 ticks/°), a = θ_cmd / 20°.
    The firmware's servo offset and K are the plant's (``env.unwrapped``'s servo and bench).

    Parameters
    ----------
    env : gymnasium.Env
        A ``BallBeam-v0`` on the UFPA bench (``preset="ufpa"``: the GS-5515MG's pulse path).
    **tunables
        Interpreter tunables (``Kp``, ``Kd``, ``fd``, ``ke``, ``d``, ``n``, ``bM``, ``bB``,
        ``tR``, :data:`PD_TUNABLES`): the listing's values by default, validated to the
        interpreter's ranges. The reference's (``xr``, ``wave``, ``peak``, ``period``) and the
        servo's ``offset`` are not taken: the controller follows the environment's ``x_ref``
        and the plant's level pulse.

    Raises
    ------
    ValueError
        For another preset, a tunable it does not take (the message lists those it takes), or
        a value out of the interpreter's range.
    """

    name = "pd"

    PREROLL_CYCLES = 50
    """The bench's validity wait (firmware ``validLimit``): a person holds the ball still while
    the firmware runs 50 cycles with control off, which fills the moving average, the estimator
    and the predictor with the held position. The controller replays that on its first
    observation before it acts, so it engages from the first step without a start-up kick from
    empty filters."""

    def __init__(self, env: Any, **tunables: float) -> None:
        plant = env.unwrapped
        preset = plant.physics.params.name
        if plant.physics.params.servo_model != "gs5515mg":
            raise ValueError(
                f"preset={preset!r}: the pd controller drives the GS-5515MG's pulse path of "
                "the UFPA bench of Côrte Real (2021); allowed values: ['ufpa']"
            )
        unknown = sorted(set(tunables) - set(PD_TUNABLES))
        if unknown:
            raise ValueError(
                f"pd controller: tunable(s) {unknown} not accepted; allowed: {list(PD_TUNABLES)}"
            )
        servo = plant.servo.params
        self.obs_mode = plant.obs_mode
        params = FirmwareParams(
            servo_offset_us=int(round(servo.level_pulse_us)), valid_limit=1
        ).with_tunables(**tunables)
        self._ticks_per_deg = servo.us_per_deg / servo.tick_us
        self._command_limit = plant.command_limit
        self._plant_K = float(plant.physics.params.K)
        self._dt = float(plant.dt)
        # The firmware is calibrated for the bench's units: the sensor pair's table of this
        # episode (the UFPA units' or a randomised bench's recalibrated one), read at each act.
        self._sensors = plant.sensors if self.obs_mode == "adc" else None
        self.loop = FirmwareLoop(params)
        self.reset()

    def linear_response(self, x_ref: Sequence[float], x0: float = 0.0) -> np.ndarray:
        """G_mf (Eq. 22 of Côrte Real (2021)) driven by the reference, from rest at ``x0``.

        :meth:`controllers.base.LinearDesign.linear_response` for this controller:
        K Kp / (s² + K Kd s + K Kp) (:func:`controllers.pd_design.closed_loop_tf` with the
        controller's Kp, Kd and the plant's K) through
        :func:`controllers.pd_design.sampled_response` at the frame period; the ball's
        position at the end of each frame, m, one per reference sample.
        """
        # Imported here: python-control is slow to import and only the design curve needs it.
        from controllers.pd_design import closed_loop_tf, sampled_response

        r = np.asarray(x_ref, dtype=float)
        if r.size == 0:
            return np.empty(0)
        p = self.loop.params
        g = closed_loop_tf(p.Kp, p.Kd, self._plant_K)
        # One more sample gives the end of the last frame; its input is never seen (G_mf is
        # strictly proper), so 0 serves.
        return x0 + sampled_response(g, np.append(r - x0, 0.0), self._dt)[1:]

    def reset(self) -> None:
        self.loop.reset()
        self._engaged = False

    def _reading(self, obs: np.ndarray) -> tuple[float, bool]:
        """The position reading xt (m, 0 when invalid) and its validity from an observation."""
        if self.obs_mode == "adc":  # only for the pre-roll: the loop judges validity itself
            return self.loop.reading(obs[0], obs[1]), True
        if self.obs_mode == "sensor":
            valid = bool(obs[3] > 0.5)
            return (float(obs[2]) if valid else 0.0), valid
        return float(obs[0]), True

    def act(self, obs: np.ndarray, info: dict[str, Any]) -> np.ndarray:
        x_ref = float(info["x_ref"])
        core = self.loop.core
        if self._sensors is not None:
            self.loop.range_lut = self._sensors.range_lut
        if not self._engaged:
            xt, _ = self._reading(obs)
            for _ in range(self.PREROLL_CYCLES):
                core.step(xt, x_ref, False)
            self.loop.engage()
            self._engaged = True
        if self.obs_mode == "adc":
            servo_out = self.loop.step(obs[0], obs[1], x_ref=x_ref).servo_out
        else:
            xt, valid = self._reading(obs)
            core.step(xt, x_ref, valid)
            servo_out = core.servo_out
        theta_cmd = math.radians(servo_out / self._ticks_per_deg)
        return np.array([theta_cmd / self._command_limit], dtype=np.float32)


@register_controller("pd")
def _make_pd(env: Any, **tunables: float) -> PDController:
    return PDController(env, **tunables)
